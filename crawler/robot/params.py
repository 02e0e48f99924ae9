"""Typed parameters of the crawler robot and its MuJoCo scenes.

Units: SI, and the force law's groups eps, gamma, delta_bar, w, as the `crawler`
package docstring states them (`energy_scale`, `hole_force_scale`).

Frame: the lattice lies flat on the worktop (plane z = 0). x is the shear
direction (along the glides), y the lattice height direction (compression
axis, from the bottom fixture to the top one), z up; the lattice's
out-of-plane depth is along z.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field, fields

from fe_surrogate.law.force_law import ASSETS_DIR

# Reference lattice geometry, scale 1, in metres.
_LATTICE_SIZE_1 = 50.2e-3  # L = H = 4a (m)
_HOLE_SPACING_1 = 12.55e-3  # a (m)
_HOLE_RADIUS_1 = 5.46e-3  # r (m)
_HOLES_FULL_EQUIVALENT = 12  # 3x3 full holes + 6 half holes on the vertical edges
MODES_ASSET = ASSETS_DIR / "fe" / "modes" / "modes.json"  # python -m fe_surrogate modes
STANDARD_GRAVITY = 9.81  # (m/s^2), along -z in every scene

GAITS = ("local", "global")
INTEGRATORS = ("Euler", "implicitfast", "RK4")


def _require_positive(obj, non_negative: tuple[str, ...] = (), signed: tuple[str, ...] = ()) -> None:
    """Raise ValueError for any non-finite or non-positive number field (fields in
    `non_negative`, e.g. dampings, may also be 0; fields in `signed` need only be finite)."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, float | int) and not isinstance(value, bool):
            if f.name in signed:
                if not math.isfinite(value):
                    raise ValueError(f"{type(obj).__name__}.{f.name} must be a finite number, got {value!r}")
            elif f.name in non_negative:
                if not math.isfinite(value) or value < 0.0:
                    raise ValueError(f"{type(obj).__name__}.{f.name} must be a finite number >= 0, got {value!r}")
            elif not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{type(obj).__name__}.{f.name} must be a positive finite number, got {value!r}")


def largest_stable_step(stiffness: float, damping: float, mass: float, implicit_damping: bool) -> float:
    """Largest time step (s) at which MuJoCo's step of a spring-damper m x'' = -k x - c x' is stable.

    Semi-implicit Euler (velocity first, position with the new velocity), the stiffness k (N/m)
    explicit, the damping c (N s/m) explicit (actuator bias terms with "Euler"; also the bound used
    for RK4, whose stability region contains Euler's on both axes) or implicit (joint damping with
    Euler and implicitfast, actuator velocity terms with implicitfast). With a = k/m and g = c/m the
    step matrix's eigenvalues lie in the unit circle iff h^2 a + 2 h g < 4 (explicit) or
    h^2 a < 4 + 2 h g (implicit); the bound is the positive root (inf for an undamped implicit mass
    without stiffness).
    """
    a, g = stiffness / mass, damping / mass
    if a == 0.0:
        return math.inf if implicit_damping or g == 0.0 else 2.0 / g
    root = math.sqrt(g * g + 4.0 * a)
    return (root + g) / a if implicit_damping else (root - g) / a


@functools.lru_cache(maxsize=None)
def fe_dynamics(design: str = "robot") -> dict:
    """The robot-layer block (`sim_parameters`) of one design in the shipped FE modal study
    assets/fe/modes/modes.json (`python -m fe_surrogate modes`), with the elastomer record."""
    record = json.loads(MODES_ASSET.read_text())
    if design not in record["designs"]:
        raise ValueError(f"no FE dynamics of design {design!r} in {MODES_ASSET} (have {sorted(record['designs'])})")
    return {**record["designs"][design]["sim_parameters"], "elastomer": record["elastomer"]}


_FROM_FE = ("delta_mass_fraction", "top_mass_fraction", "bottom_mass_fraction", "compression_mass_fraction",
            "compression_damping")


@dataclass(frozen=True)
class LatticeParams:
    """The elastomer lattice as the robot sees it.

    Masses on the lattice coordinates and the compression damping come from the FE modal
    study assets/fe/modes/modes.json (`python -m fe_surrogate modes`, design `dynamics_design`)
    wherever a field is left at None, the shear and opening dampings from its loss model; the
    docstring of each says how. The elastomer's
    density and loss factor are the study's (Ecoflex 00-30 datasheet density 1.07 g/cm^3;
    hysteretic loss factor tan delta_m = 0.1, zeta = tan delta_m / 2, see
    fe_surrogate/dynamics/elastomer.py).

    Attributes:
        scale: in-plane scale factor of the reference lattice (L = H = 50.2 mm at 1).
        depth: out-of-plane depth (m).
        shear_modulus: mu (Pa).
        density: elastomer density (kg/m^3); default the FE study's.
        loss_factor: hysteretic loss factor tan delta_m of the elastomer; default the FE study's.
        compression: eps = u_a/H applied once by the glide spacing (dimensionless).
        dynamics_design: design whose FE modal study supplies the defaults ("robot", "baseline").
        shear_damping, delta_damping: the lattice's damping on u_s = x_top - x_bottom and on the hole
            opening delta. None (default): the elastomer's hysteretic loss (loss_factor) as the
            damping matrix on (u_s, delta) that gives every mode of the lattice's linearization about
            the current state the loss model's damping ratio loss_factor / 2, from the law's Hessian
            and the masses MuJoCo moves with the two coordinates (crawler.robot.coupling). A number
            (N s/m, >= 0): a constant viscous damping on that coordinate instead (0: undamped).
        compression_damping: viscous damping on u_a (N s/m, >= 0). Default: the loss model's
            equivalent viscous damping at the FE stances, tan delta_m sqrt(k_aa m_aa) with the Guyan
            mass m_aa on u_a (geometric mean over the stances; scales as tan delta_m sqrt(mu rho) L
            depth). u_a only moves in the global gait, where the servo holds it (its own damping is
            hardware).
        delta_mass_fraction: effective mass of the delta coordinate over the lattice mass; default
            the FE mode-matched value: the law's static opening stiffness over omega_hole^2 of the FE
            hole-opening mode (the Guyan shape alone misses the cells' internal motion the mode carries).
        top_mass_fraction, bottom_mass_fraction: lattice mass moving with the top (bottom) fixture
            along x while the other is held, over the lattice mass: the diagonal of the consistent
            kinetic energy in (x_top, x_bottom) from the Guyan shear shape (the cross term is dropped;
            exact for the gaits' one-pad-held strokes, in which one fixture is held).
        compression_mass_fraction: Guyan mass on u_a over the lattice mass.
    """

    scale: float = 2.5
    depth: float = 0.1
    shear_modulus: float = 24e3
    density: float | None = None
    loss_factor: float | None = None
    compression: float = 0.06
    dynamics_design: str = "robot"
    shear_damping: float | None = None
    delta_damping: float | None = None
    compression_damping: float | None = None
    delta_mass_fraction: float | None = None
    top_mass_fraction: float | None = None
    bottom_mass_fraction: float | None = None
    compression_mass_fraction: float | None = None

    def __post_init__(self) -> None:
        if any(getattr(self, n) is None for n in (*_FROM_FE, "density", "loss_factor")):
            fe = fe_dynamics(self.dynamics_design)
            for name, value in (("density", fe["density_kg_m3"]), ("loss_factor", fe["loss_factor"])):
                if getattr(self, name) is None:
                    object.__setattr__(self, name, float(value))
            unit = self.loss_factor * math.sqrt(self.shear_modulus * self.density) * self.length * self.depth
            derived = {"compression_damping": fe["damping_bar"]["compression"] * unit,
                       "delta_mass_fraction": fe["mass_fractions"]["delta"],
                       "top_mass_fraction": fe["mass_fractions"]["top_share"],
                       "bottom_mass_fraction": fe["mass_fractions"]["bottom_share"],
                       "compression_mass_fraction": fe["mass_fractions"]["compression"]}
            for name in _FROM_FE:
                if getattr(self, name) is None:
                    object.__setattr__(self, name, float(derived[name]))
        _require_positive(self, non_negative=("shear_damping", "delta_damping", "compression_damping", "loss_factor"))
        if self.compression >= 0.5:
            raise ValueError(f"LatticeParams.compression must be below 0.5, got {self.compression}")
        for name in ("delta_mass_fraction", "top_mass_fraction", "bottom_mass_fraction", "compression_mass_fraction"):
            if getattr(self, name) >= 1.0:
                raise ValueError(f"LatticeParams.{name} must be below 1, got {getattr(self, name)}")

    @property
    def length(self) -> float:
        """L = H, the undeformed side of the lattice (m)."""
        return _LATTICE_SIZE_1 * self.scale

    @property
    def hole_spacing(self) -> float:
        """a (m)."""
        return _HOLE_SPACING_1 * self.scale

    @property
    def hole_radius(self) -> float:
        """r (m); delta_bar = delta / (2 r)."""
        return _HOLE_RADIUS_1 * self.scale

    @property
    def solid_fraction(self) -> float:
        """Area fraction of elastomer in the L x H block (dimensionless)."""
        holes = _HOLES_FULL_EQUIVALENT * math.pi * self.hole_radius**2
        return 1.0 - holes / self.length**2

    @property
    def mass(self) -> float:
        """Lattice mass (kg)."""
        return self.density * self.solid_fraction * self.length**2 * self.depth

    @property
    def delta_mass(self) -> float:
        """Effective mass of the delta coordinate (kg)."""
        return self.delta_mass_fraction * self.mass

    @property
    def top_mass(self) -> float:
        """Lattice mass moving with the top fixture along x, the bottom held (kg)."""
        return self.top_mass_fraction * self.mass

    @property
    def bottom_mass(self) -> float:
        """Lattice mass moving with the bottom fixture along x, the top held (kg)."""
        return self.bottom_mass_fraction * self.mass

    @property
    def compression_mass(self) -> float:
        """Lattice mass moving with u_a, the compression of the top edge (kg)."""
        return self.compression_mass_fraction * self.mass

    @property
    def energy_scale(self) -> float:
        """mu L^2 depth (J): the lattice strain energy is W = energy_scale * w."""
        return self.shear_modulus * self.length**2 * self.depth

    @property
    def hole_force_scale(self) -> float:
        """Bellow force (N) per unit dimensionless hole force f = dw/ddelta_bar: mu L^2 depth / (2 r)
        (f > 0 opens the hole)."""
        return self.energy_scale / (2.0 * self.hole_radius)

    @property
    def compressed_height(self) -> float:
        """Distance between the fixtures' lattice edges, H (1 - eps) (m)."""
        return self.length * (1.0 - self.compression)


@dataclass(frozen=True)
class PadParams:
    """A friction pad and the pneumatic bellow that presses it on the worktop.

    The bellow command is the inflation fraction c in [0, 1]; its state p
    follows dp/dt = (c - p)/time_constant (MuJoCo dyntype="filter") and sets
    the bellow's free extension z_free = stroke (1 - 2 p) (m, up from the
    pad's rest on the worktop). The bellow acts on the pad's vertical slide
    as a spring-damper towards z_free, its force (positive up) clipped to
    [-press_force, lift_force]:

        F = clip(stiffness (z_free - z) - damping dz/dt, -press_force, lift_force)

    Deflated (p = 0) the pad hangs `stroke` above the worktop; inflated (p = 1)
    the free extension is `stroke` below the worktop, so the pressed pad pushes
    with the full press_force. The filling time constant, not a force step,
    sets how fast the pad lands.

    Attributes:
        length, width, thickness: pad box size along x, y, z (m).
        mass: moving mass of the pad and bellow plate (kg).
        friction: pad-worktop Coulomb friction coefficient.
        press_force: most downward force, when pressed (N).
        lift_force: most upward force (N); must exceed the pad weight.
        stroke: lift of the deflated pad above the worktop (m).
        stiffness: axial stiffness of the bellow about its free extension (N/m);
            stiffness * stroke must reach press_force.
        damping: axial damping of the bellow (N s/m).
        time_constant: pneumatic filling time constant (s).
    """

    length: float = 0.12
    width: float = 0.02
    thickness: float = 0.005
    mass: float = 0.02
    friction: float = 0.8
    press_force: float = 10.0
    lift_force: float = 2.0
    stroke: float = 0.003
    stiffness: float = 5e3
    damping: float = 10.0
    time_constant: float = 0.05

    def __post_init__(self) -> None:
        _require_positive(self)
        weight = self.mass * STANDARD_GRAVITY
        if self.lift_force <= weight:
            raise ValueError(f"PadParams.lift_force ({self.lift_force} N) must exceed the pad weight ({weight:.3g} N)")
        if self.stiffness * self.stroke < self.press_force:
            raise ValueError(
                f"PadParams.stiffness * stroke ({self.stiffness * self.stroke:.3g} N) must reach press_force "
                f"({self.press_force} N), or the pressed pad never presses with its full force"
            )


BELLOW_CONTROLS = ("force", "displacement")  # BellowParams.control


@dataclass(frozen=True)
class BellowParams:
    """The central-hole bellow acting on delta (the active-nudging force pair).

    Two control modes (`control`):

    * "force" (default; a pneumatic bellow under a prescribed pressure): the command is
      the force demand F in newtons, within [-close_force, open_force]; positive opens
      the hole (pushes its top and bottom points apart), negative closes it (vacuum).
      The applied force follows dF/dt = (F_demand - F)/time_constant (MuJoCo
      dyntype="filter").
    * "displacement" (a prescribed plate stroke): the command is the target hole
      opening delta (m, the `delta` joint's position; delta_bar = delta / (2r)),
      filtered the same way, tracked by a position servo of `stiffness` (N/m) and
      `damping` (N s/m), its force clipped to [-close_force, open_force]. Quasi-static
      tracking error: the lattice's hole force / stiffness (55 um per N at the default).

    Attributes:
        open_force, close_force: force limits (N, > 0).
        time_constant: command filter time constant (s, > 0).
        control: "force" or "displacement".
        stiffness: displacement servo stiffness (N/m, > 0); with the default 2e4 and
            the hole's modal mass (~0.019 kg) h^2 k / m = 1 at h = 1 ms (explicit, < 4).
        damping: displacement servo damping (N s/m, >= 0; explicit: h damping / m < 1).
    """

    open_force: float = 10.0
    close_force: float = 10.0
    time_constant: float = 0.05
    control: str = "force"
    stiffness: float = 2e4
    damping: float = 5.0

    def __post_init__(self) -> None:
        _require_positive(self, non_negative=("damping",))
        if self.control not in BELLOW_CONTROLS:
            raise ValueError(f"BellowParams.control must be one of {BELLOW_CONTROLS}, got {self.control!r}")


SERVO_CONTROLS = ("displacement", "force")  # CompressionParams.control


@dataclass(frozen=True)
class CompressionParams:
    """The global gait's hardware: the compression servo and the shear bias.

    Compression servo: a y-slide (`compress`) between the top carriage and the top
    fixture, so the top fixture moves along y relative to its carriage while the
    carriage, its glide and its pad do not (a pressed pad is never dragged across
    the worktop). Its coordinate q is the extra compressive displacement of the
    top fixture (m, positive compresses, eps = eps0 + q/H). Two control modes (`control`):
    "displacement" (default; a prescribed compression) and "force" (a prescribed
    compressive load, e.g. a pneumatic cylinder: the command is the load P in N, > 0
    compresses, within [0, max_force]; the applied force follows
    dF/dt = (P - F)/command_time_constant, MuJoCo dyntype="filter", and the slide keeps its
    joint damping). In displacement control the servo is a
    position servo, force (N) = stiffness (q_target - q) - damping dq/dt; the
    damping is the slide's joint damping, which MuJoCo's Euler and implicitfast
    integrators treat implicitly, so a stiff servo stays stable at the default
    time step (SceneParams checks it). Quasi-static tracking error: the lattice's
    compressive force / stiffness (1.25 um per N at the default 8e5 N/m,
    against a 7.5 mm stroke for eps 0.02 -> 0.08).

    Shear bias: a constant force pair between the fixtures along x,
    +shear_bias_force on the top fixture and -shear_bias_force on the bottom one
    (e.g. a pre-tensioned constant-force spring; mathematically the same as a
    small odd imperfection of the lattice). It breaks the mirror symmetry of a
    lattice whose force law is even in gamma, so that compression past the
    buckling point B1 shears it towards sign(shear_bias_force) instead of leaving
    it on the unstable gamma = 0 branch. It is conservative, potential
    -shear_bias_force * u_s (J), added to the lattice potential by
    crawler.robot.scene (so the energy ledger books it with the lattice elastic
    energy; per stroke its work is shear_bias_force * |delta u_s|, about 60 uJ
    at the default for a 20 mm shear, and zero over a cycle).

    Attributes:
        rail_mass: moving mass of the servo's slide, which carries the top fixture
            (kg); it moves with the fixture along x and y.
        stiffness: servo stiffness kp (N/m). Default 8e5: stable up to a 2.24 ms
            time step with Euler (1e6 stops at 1.98 ms, below the 2 ms default step);
            the baseline law's global gait then strides 0.04 % less (servo compliance).
        damping: servo damping (N s/m), the compress slide's joint damping, >= 0.
            Default 190: damping ratio 0.12 for the default masses (transients
            decay in ~10 ms).
        command_time_constant: time constant of the target filter (s); default
            0.1, five env steps at the default time step and frame skip (a
            commanded step in eps reaches the stiff servo smoothed over ~0.1 s).
        min_compression, max_compression: range of eps the servo can command.
        shear_bias_force: the bias force pair (N, either sign, 0 for none).
            Default 3e-3 N, 1e-5 of the lattice force scale mu L depth (301 N at
            scale 2.5): it sets the buckling direction while shifting rest shears
            by less than ~1e-5 / (d^2 w / d gamma^2).
        control: "displacement" or "force" (SERVO_CONTROLS).
        max_force: force control's largest load command (N, > 0); default 30 N, twice
            the baseline lattice's load on its post-buckling plateau at scale 2.5 (~14 N).
    """

    rail_mass: float = 0.2
    stiffness: float = 8e5
    damping: float = 190.0
    command_time_constant: float = 0.1
    min_compression: float = 1e-3
    max_compression: float = 0.12
    shear_bias_force: float = 3e-3
    control: str = "displacement"
    max_force: float = 30.0

    def __post_init__(self) -> None:
        _require_positive(self, non_negative=("damping",), signed=("shear_bias_force",))
        if self.control not in SERVO_CONTROLS:
            raise ValueError(f"CompressionParams.control must be one of {SERVO_CONTROLS}, got {self.control!r}")
        if self.min_compression >= self.max_compression:
            raise ValueError("CompressionParams.min_compression must be below max_compression")


@dataclass(frozen=True)
class RobotParams:
    """The crawler robot: lattice, fixtures on glides, pads, bellows.

    Attributes:
        fixture_mass: mass of each rigid fixture bonded to a lattice edge (kg).
        carriage_mass: mass of each glide carriage (kg).
        fixture_width: fixture bar size along y (m), visual only.
        glide_damping: viscous damping of each glide along x (N s/m, >= 0).
    Fixture, carriage, pad and rail masses are the hardware's (chosen defaults of the
    rig, not identified). Each fixture also carries its share of the lattice mass
    (LatticeParams.top_mass, bottom_mass; from FE) and the delta coordinate carries
    LatticeParams.delta_mass. glide_damping is hardware (the glides' viscous friction),
    as are the pad bellows' and the compression servo's dampings. The pads hang from
    the carriages (the global gait's compression slide sits between the top
    carriage and the top fixture).
    """

    lattice: LatticeParams = field(default_factory=LatticeParams)
    pad: PadParams = field(default_factory=PadParams)
    bellow: BellowParams = field(default_factory=BellowParams)
    compression_drive: CompressionParams = field(default_factory=CompressionParams)
    fixture_mass: float = 0.2
    carriage_mass: float = 0.1
    fixture_width: float = 0.02
    glide_damping: float = 0.5

    def __post_init__(self) -> None:
        _require_positive(self, non_negative=("glide_damping",))
        eps = self.lattice.compression
        drive = self.compression_drive
        if not drive.min_compression <= eps <= drive.max_compression:
            raise ValueError(
                f"lattice compression {eps} outside the compression drive's range "
                f"[{drive.min_compression}, {drive.max_compression}]"
            )

    @property
    def fixture_body_mass(self) -> float:
        """Mass moving with each fixture along x, without its pad (kg); the global
        gait's top glide also carries the compression slide (compression_slide_mass). This is the
        bottom fixture's body; the top one is top_body_mass plus its carriage."""
        return self.fixture_mass + self.carriage_mass + self.lattice.bottom_mass

    @property
    def top_body_mass(self) -> float:
        """Mass of the top fixture body (kg): the fixture and its share of the lattice mass."""
        return self.fixture_mass + self.lattice.top_mass

    @property
    def compression_slide_mass(self) -> float:
        """Mass moving along y with the global gait's compress slide (kg): the top fixture body
        (top_body_mass; MuJoCo gives a body one mass for x and y, so the lattice share is the
        x one, not LatticeParams.compression_mass) and the servo's slide (not the carriage or pad)."""
        return self.top_body_mass + self.compression_drive.rail_mass


@dataclass(frozen=True)
class SceneParams:
    """One MuJoCo scene of the robot.

    Attributes:
        robot: the robot.
        gait: "local" (active nudging: pads and the central bellow) or "global"
            (pads and the compression drive; the central bellow is absent).
        timestep: physics time step (s). Default 2 ms: the fastest setting whose
            stride and energy per cycle of the shipped gaits are within 0.5 % of a
            converged small-step run (docs/physics.md, "Time step and accuracy").
        integrator: "Euler" (default), "implicitfast" or "RK4" (the energy ledger
            books each step's forces against the centred displacement
            h (v_k + v_k+1) / 2, RK4's with its stage weights, so it closes for
            all three; see crawler.robot.ledger).
        contact_time_constant: solref time constant of the pad-worktop contact
            (s), at least twice the time step (MuJoCo would clamp it to 2 h).
            Default 4 ms, twice the default step; a smaller step keeps it, so the
            contact's physics does not change with the step.
        contact_damping_ratio: solref damping ratio of the pad-worktop contact
            (> 0; 1 is critical damping).
        contact_impedance: solimp impedance of the pad-worktop contact, in (0, 1);
            close to 1 makes the contact stiff. It is constant (solimp dmin = dmax),
            so solimp's width, midpoint and power have no effect and stay fixed.
        friction_impedance_ratio: MuJoCo impratio, the ratio of the friction to the
            normal constraint impedance of the pad-worktop contacts (elliptic cones),
            >= 1. MuJoCo friction is regularized: a pressed pad under a tangential
            load F below its capacity mu f_n creeps at a speed ~ F times the friction
            softness, which this ratio divides. Default 1000: creep below 3.2e-4 mm/s
            at 90% of the capacity (0.97 mm/s with pyramidal cones at 1); sliding
            above the capacity is unchanged. Measured in tests/test_stress_env.py.
        solver_iterations: most iterations of MuJoCo's constraint solver per step
            (integer >= 1; MuJoCo's default 100).
        solver_tolerance: the solver's early-termination tolerance (>= 0, 0: run
            every iteration; MuJoCo's default 1e-8).
        noslip_iterations: iterations of MuJoCo's noslip post-solver (integer >= 0,
            default 0: off; measured, it does not stop the pads' creep with
            elliptic cones, see assets/crawler_scene.xml).
    """

    robot: RobotParams = field(default_factory=RobotParams)
    gait: str = "local"
    timestep: float = 2e-3  # (s)
    integrator: str = "Euler"
    contact_time_constant: float = 4e-3  # (s)
    contact_damping_ratio: float = 1.0
    contact_impedance: float = 0.99
    friction_impedance_ratio: float = 1000.0
    solver_iterations: int = 100
    solver_tolerance: float = 1e-8
    noslip_iterations: int = 0

    def __post_init__(self) -> None:
        if self.gait not in GAITS:
            raise ValueError(f"SceneParams.gait must be one of {GAITS}, got {self.gait!r}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"SceneParams.integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        _require_positive(self, non_negative=("solver_tolerance", "noslip_iterations"))
        for name, least in (("solver_iterations", 1), ("noslip_iterations", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"SceneParams.{name} must be an integer >= {least}, got {value!r}")
        h = self.timestep
        if not self.contact_time_constant >= 2.0 * h:
            raise ValueError(
                f"SceneParams: timestep {h:g} s needs contact_time_constant >= {2.0 * h:g} s (twice the step), got "
                f"{self.contact_time_constant:g} s: pass contact_time_constant={2.0 * h:g} (a softer contact) or a "
                f"timestep <= {0.5 * self.contact_time_constant:g} s"
            )
        implicit = self.integrator != "RK4"  # Euler and implicitfast integrate joint damping implicitly
        pad = self.robot.pad
        most = largest_stable_step(pad.stiffness, pad.damping, pad.mass, self.integrator == "implicitfast")
        if h >= most:
            raise ValueError(
                f"SceneParams: timestep {h:g} s too large for the pad bellows (stiffness explicit, damping "
                f"{'implicit' if self.integrator == 'implicitfast' else 'explicit'} with {self.integrator}): need "
                f"timestep < {most:.4g} s, or a softer or lighter-damped bellow (PadParams.stiffness, damping, mass)"
                + ("" if self.integrator == "implicitfast" else ", or integrator='implicitfast'")
            )
        bellow, m_delta = self.robot.bellow, self.robot.lattice.delta_mass
        if self.gait == "local" and bellow.control == "displacement":
            most = largest_stable_step(bellow.stiffness, bellow.damping, m_delta, self.integrator == "implicitfast")
            if h >= most:
                raise ValueError(
                    f"SceneParams: timestep {h:g} s too large for the displacement-controlled bellow (explicit "
                    f"servo): need timestep < {most:.4g} s, or a softer servo (BellowParams.stiffness, damping)"
                )
        if self.gait == "global" and self.robot.compression_drive.control == "displacement":
            drive, mass = self.robot.compression_drive, self.robot.compression_slide_mass
            most = largest_stable_step(drive.stiffness, drive.damping, mass, implicit)
            if h >= most:
                stiffest = (4.0 * mass + (2.0 if implicit else -2.0) * h * drive.damping) / (h * h)
                raise ValueError(
                    f"SceneParams: timestep {h:g} s too large for the compression servo (stiffness explicit, damping "
                    f"{'implicit' if implicit else 'explicit'} with {self.integrator}): need timestep < {most:.4g} s, "
                    f"or CompressionParams.stiffness < {stiffest:.4g} N/m at this step (it is {drive.stiffness:g})"
                )
        if not 0.0 < self.contact_impedance < 1.0:
            raise ValueError(f"SceneParams.contact_impedance must be in (0, 1), got {self.contact_impedance}")
        if not (math.isfinite(self.friction_impedance_ratio) and self.friction_impedance_ratio >= 1.0):
            raise ValueError(
                f"SceneParams.friction_impedance_ratio must be a finite number >= 1, got {self.friction_impedance_ratio!r}"
            )
