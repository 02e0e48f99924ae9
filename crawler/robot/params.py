"""Typed parameters of the crawler robot and its MuJoCo scenes.

Units are SI throughout the robot layer (MuJoCo): m, kg, s, N, J. The FE layer
works in mm/MPa; the only quantities crossing the boundary are the
dimensionless reduced coordinates of the force law (eps = u_a/H,
gamma = u_s/H, delta_bar = delta/(2r)) and the dimensionless energy
w = W/(mu L^2 depth).

Frame: the lattice lies flat on the worktop (plane z = 0). x is the shear
direction (along the glides), y the lattice height direction (compression
axis, from the bottom fixture to the top one), z up; the lattice's
out-of-plane depth is along z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

# Reference lattice geometry (docs/physics.md), scale 1, in metres.
_LATTICE_SIZE_1 = 50.2e-3  # L = H = 4a (m)
_HOLE_SPACING_1 = 12.55e-3  # a (m)
_HOLE_RADIUS_1 = 5.46e-3  # r (m)
_HOLES_FULL_EQUIVALENT = 12  # 3x3 full holes + 6 half holes on the vertical edges
STANDARD_GRAVITY = 9.81  # (m/s^2), along -z in every scene

GAITS = ("local", "global")
INTEGRATORS = ("Euler", "implicitfast")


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


@dataclass(frozen=True)
class LatticeParams:
    """The elastomer lattice as the robot sees it.

    Attributes:
        scale: in-plane scale factor of the reference lattice (L = H = 50.2 mm at 1).
        depth: out-of-plane depth (m).
        shear_modulus: mu (Pa).
        density: elastomer density (kg/m^3), silicone elastomers are 1050-1200.
        compression: eps = u_a/H applied once by the glide spacing (dimensionless).
        shear_damping: viscous damping on the shear displacement u_s = x_top - x_bottom
            (N s/m, >= 0; 0 gives an undamped, energy-conserving lattice); the lattice's
            own (material) damping, not a tuning knob.
        delta_damping: viscous damping on the hole opening delta (N s/m, >= 0).
        compression_damping: viscous damping on the compressive displacement u_a (N s/m, >= 0).
        delta_mass_fraction: effective (modal) mass of the delta coordinate as a
            fraction of the lattice mass, so that 1/2 m_delta (d delta/dt)^2 is the
            kinetic energy of the hole-opening mode. Default 0.02: the solid in the
            central cell is ~4.6% of the lattice mass and moves at about half the
            opening rate on average, which weights it by ~1/4 to 1/2.
    """

    scale: float = 2.5
    depth: float = 0.1
    shear_modulus: float = 24e3
    density: float = 1100.0
    compression: float = 0.06
    shear_damping: float = 2.0
    delta_damping: float = 1.0
    compression_damping: float = 2.0
    delta_mass_fraction: float = 0.02

    def __post_init__(self) -> None:
        _require_positive(self, non_negative=("shear_damping", "delta_damping", "compression_damping"))
        if self.compression >= 0.5:
            raise ValueError(f"LatticeParams.compression must be below 0.5, got {self.compression}")
        if self.delta_mass_fraction >= 1.0:
            raise ValueError(f"LatticeParams.delta_mass_fraction must be below 1, got {self.delta_mass_fraction}")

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


@dataclass(frozen=True)
class BellowParams:
    """The central-hole bellow acting on delta (the active-nudging force pair).

    The command is the force demand F in newtons, within
    [-close_force, open_force]; positive opens the hole (pushes its top and
    bottom points apart), negative closes it (vacuum). The applied force follows
    dF/dt = (F_demand - F)/time_constant (MuJoCo dyntype="filter").
    """

    open_force: float = 10.0
    close_force: float = 10.0
    time_constant: float = 0.05

    def __post_init__(self) -> None:
        _require_positive(self)


@dataclass(frozen=True)
class CompressionParams:
    """The global gait's hardware: the compression servo and the shear bias.

    Compression servo: a y-slide (`compress`) between the top carriage and the top
    fixture, so the top fixture moves along y relative to its carriage while the
    carriage, its glide and its pad do not (a pressed pad is never dragged across
    the worktop). Its coordinate q is the extra compressive displacement of the
    top fixture (m, positive compresses, eps = eps0 + q/H). The servo is a
    position servo, force (N) = stiffness (q_target - q) - damping dq/dt; the
    damping is the slide's joint damping, which MuJoCo's Euler and implicitfast
    integrators treat implicitly, so a stiff servo stays stable at the default
    time step (SceneParams checks it). Quasi-static tracking error: the lattice's
    compressive force / stiffness (about 1 um per N at the default 1e6 N/m,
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
        stiffness: servo stiffness kp (N/m).
        damping: servo damping (N s/m), the compress slide's joint damping, >= 0.
            Default 190: damping ratio 0.1 for the default masses (transients
            decay in ~10 ms).
        command_time_constant: time constant of the target filter (s); default
            0.1, five env steps at the default time step and frame skip (a
            commanded step in eps reaches the stiff servo smoothed over ~0.1 s).
        min_compression, max_compression: range of eps the servo can command.
        shear_bias_force: the bias force pair (N, either sign, 0 for none).
            Default 3e-3 N, 1e-5 of the lattice force scale mu L depth (301 N at
            scale 2.5): it sets the buckling direction while shifting rest shears
            by less than ~1e-5 / (d^2 w / d gamma^2).
    """

    rail_mass: float = 0.2
    stiffness: float = 1e6
    damping: float = 190.0
    command_time_constant: float = 0.1
    min_compression: float = 1e-3
    max_compression: float = 0.12
    shear_bias_force: float = 3e-3

    def __post_init__(self) -> None:
        _require_positive(self, non_negative=("damping",), signed=("shear_bias_force",))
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
    Each fixture also carries half the lattice mass (lumped rigid translation);
    the delta coordinate carries LatticeParams.delta_mass. The pads hang from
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
        gait's top glide also carries the compression slide (compression_slide_mass)."""
        return self.fixture_mass + self.carriage_mass + 0.5 * self.lattice.mass

    @property
    def compression_slide_mass(self) -> float:
        """Mass moving along y with the global gait's compress slide (kg): the top
        fixture, its half of the lattice and the servo's slide (not the carriage or pad)."""
        return self.fixture_mass + 0.5 * self.lattice.mass + self.compression_drive.rail_mass


@dataclass(frozen=True)
class SceneParams:
    """One MuJoCo scene of the robot.

    Attributes:
        robot: the robot.
        gait: "local" (active nudging: pads and the central bellow) or "global"
            (pads and the compression drive; the central bellow is absent).
        timestep: physics time step (s).
        integrator: "Euler" (default) or "implicitfast" (the energy ledger
            books each step's forces against the centred displacement
            h (v_k + v_k+1) / 2, so it closes for both; see crawler.robot.ledger).
        contact_time_constant: solref time constant of the pad-worktop contact
            (s), at least twice the time step.
        contact_impedance: solimp impedance of the pad-worktop contact, in (0, 1);
            close to 1 makes the contact stiff.
        friction_impedance_ratio: MuJoCo impratio, the ratio of the friction to the
            normal constraint impedance of the pad-worktop contacts (elliptic cones),
            >= 1. MuJoCo friction is regularized: a pressed pad under a tangential
            load F below its capacity mu f_n creeps at a speed ~ F times the friction
            softness, which this ratio divides. Default 1000: creep below 3.2e-4 mm/s
            at 90% of the capacity (0.97 mm/s with pyramidal cones at 1); sliding
            above the capacity is unchanged. Measured in tests/test_stress_env.py.
    """

    robot: RobotParams = field(default_factory=RobotParams)
    gait: str = "local"
    timestep: float = 1e-3  # (s)
    integrator: str = "Euler"
    contact_time_constant: float = 2e-3  # (s)
    contact_impedance: float = 0.99
    friction_impedance_ratio: float = 1000.0

    def __post_init__(self) -> None:
        if self.gait not in GAITS:
            raise ValueError(f"SceneParams.gait must be one of {GAITS}, got {self.gait!r}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"SceneParams.integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        if not (math.isfinite(self.timestep) and self.timestep > 0.0):
            raise ValueError(f"SceneParams.timestep must be positive, got {self.timestep}")
        if not self.contact_time_constant >= 2.0 * self.timestep:
            raise ValueError(
                f"SceneParams.contact_time_constant ({self.contact_time_constant} s) must be at least "
                f"twice the time step ({self.timestep} s)"
            )
        pad = self.robot.pad
        if self.timestep * math.sqrt(pad.stiffness / pad.mass) > 1.0 or self.timestep * pad.damping / pad.mass > 1.0:
            raise ValueError(
                "SceneParams.timestep too large for the pad bellows (explicit actuator): need "
                "timestep * sqrt(stiffness/mass) <= 1 and timestep * damping/mass <= 1"
            )
        if self.gait == "global":
            drive, h = self.robot.compression_drive, self.timestep
            mass = self.robot.compression_slide_mass
            if h * h * drive.stiffness / mass >= 4.0 + 2.0 * h * drive.damping / mass:
                raise ValueError(
                    "SceneParams.timestep too large for the compression servo (stiffness explicit, damping "
                    "implicit): need timestep^2 stiffness/mass < 4 + 2 timestep damping/mass"
                )
        if not 0.0 < self.contact_impedance < 1.0:
            raise ValueError(f"SceneParams.contact_impedance must be in (0, 1), got {self.contact_impedance}")
        if not (math.isfinite(self.friction_impedance_ratio) and self.friction_impedance_ratio >= 1.0):
            raise ValueError(
                f"SceneParams.friction_impedance_ratio must be a finite number >= 1, got {self.friction_impedance_ratio!r}"
            )
