"""Memory layouts shared by the in-step lattice callback, and the energy ledger record.

Two flat float64 layouts:

* CONSTANTS: one row per registered model, written once by Python
  (`crawler.robot.callback`) and read by the compiled callback: sizes, time step,
  the lattice coupling (crawler.robot.coupling), diagonal mass, dof damping and
  roles, actuator transmissions.
* USERDATA: `mjData.userdata` of every scene, owned by the callback: the
  energy ledger accumulated inside the physics step, plus the state it needs
  (the current step's force sums, the last evaluation's velocity and lattice
  forces). Being part of mjData it is per
  simulation, so rollout threads each keep their own.

Ledger convention. Works are in J, positive when done on the robot. Over a
physics step from state k (velocity v_k) to state k+1 (v_{k+1}), a force
category X (lattice elastic, lattice damping, joint damping, contact and limit
constraint, gravity, each actuator) is booked as

    work_X = F_X . h (v_k + v_{k+1}) / 2,

F_X the force the integrator applied over the step, h the time step:

* Euler, implicit, implicitfast (one force evaluation per step, at state k):
  F_X = the force at state k; MuJoCo treats joint damping implicitly, so
  F_joint_damping = -D v_{k+1};
* RK4 (evaluations at the four stage states s = 1..4, weights
  b = (1/6, 1/3, 1/3, 1/6)): F_X = sum_s b_s F_X(stage s), joint damping
  -D v_s explicit at each stage.

Each integrator updates v_{k+1} = v_k + h M^-1 sum_X F_X (M the constant
diagonal mass matrix), so sum_X work_X = 1/2 v_{k+1} M v_{k+1} - 1/2 v_k M v_k
exactly: the kinetic energy closes to round-off, and `balance_error` is only
the quadrature error of the elastic work against the change of W (O(h^2)).
For Euler h (v_k + v_{k+1})/2 is the centred displacement (q_{k+1} - q_{k-1})/2
(the force at q_k acts from the half step before to the half step after); the
forward displacement q_{k+1} - q_k = h v_{k+1} would instead over-book each
step by 1/2 (v_{k+1} - v_k) M (v_{k+1} - v_k), which stiff or ringing dofs (the
compression servo, pads landing) turn into ~2% of the actuation work per cycle.
The implicit integrators may also treat affine actuator velocity terms (the
pad bellows' damping) implicitly, which the ledger (actuator force at state k)
does not follow; on the test-law gait cycles this moves the balance by less
than 1e-8 J.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NV_MAX = 8  # most dofs a crawler scene may have
NU_MAX = 4  # most actuators a crawler scene may have

# dof roles for splitting constraint work
ROLE_NONE = 0.0  # no contact acts on it (delta)
ROLE_TANGENTIAL = 1.0  # glides and the compression slide: contact friction
ROLE_NORMAL = 2.0  # pad slides: contact normal force and stroke limits

RK4_WEIGHTS = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)  # MuJoCo's RK4 tableau B, stages 1..4

# rows of the per-step force sums (USERDATA "step_force"), each (NV_MAX,) by dof, in N
STEP_ELASTIC, STEP_LATTICE_DAMPING, STEP_JOINT_DAMPING, STEP_CONSTRAINT, STEP_BIAS, STEP_ACTUATOR = range(6)
STEP_ROWS = 6  # STEP_ACTUATOR holds actuator_force x gear per actuator (first nu entries)


def _offsets(fields: tuple[tuple[str, int], ...]) -> tuple[dict[str, int], int]:
    offsets, at = {}, 0
    for name, size in fields:
        offsets[name] = at
        at += size
    return offsets, at


CONSTANTS, CONSTANTS_SIZE = _offsets(
    (
        ("nv", 1),
        ("nu", 1),
        ("timestep", 1),  # h (s)
        ("energy_scale", 1),  # E = mu L^2 depth (J)
        ("offset", 3),  # r0
        ("jacobian", 3 * NV_MAX),  # A, row-major (3, nv) in a (3, NV_MAX) block, 1/m
        ("damping", 3),  # c_bar, constant part (N s m)
        ("modal_mass", 3),  # masses of the hysteretic damping (kg), crawler.robot.coupling
        ("scales", 3),  # s = (H, H, 2r) (m)
        ("loss_factor", 1),  # eta of the hysteretic damping
        ("mass", NV_MAX),  # diagonal of the (constant, diagonal) mass matrix (kg)
        ("dof_damping", NV_MAX),  # MuJoCo joint damping D (N s/m)
        ("dof_role", NV_MAX),  # ROLE_*
        ("actuator_dof", NU_MAX),  # dof of each actuator's joint transmission
        ("actuator_gear", NU_MAX),  # gear of each actuator
    )
)

# Accumulators, cleared whenever the ledger (re)starts; contiguous.
ACCUMULATORS = (
    "steps",
    "outside_evaluations",
    "nonfinite_evaluations",
    "work_lattice_elastic",
    "work_lattice_damping",
    "work_joint_damping",
    "work_friction",
    "work_normal",
    "work_gravity",
    "work_other_constraint",
)

USERDATA, USERDATA_SIZE = _offsets(
    (
        ("status", 1),  # 0: not started, 1: running
        ("book_only", 1),  # set by a reader: the next callback books the ledger and applies no force
        ("time_prev", 1),  # mjData.time at the last callback (s)
        ("stage", 1),  # force evaluations so far in the current step (RK4: its stage 1..4)
        ("outside_now", 1),  # 1 if the last law evaluation was outside its domain
        ("elastic_energy", 1),  # W at the last callback's state (J)
        ("kinetic_energy", 1),  # KE at the last callback's state (J)
        ("elastic_energy_start", 1),
        ("kinetic_energy_start", 1),
        *((name, 1) for name in ACCUMULATORS),
        ("actuator_work_positive", NU_MAX),
        ("actuator_work_net", NU_MAX),
        ("step_force", STEP_ROWS * NV_MAX),  # weighted force sums of the current step, rows STEP_* (N)
        ("qvel_start", NV_MAX),  # v_k at the current step's start state (m/s)
        ("qvel_prev", NV_MAX),  # velocity at the last evaluation (m/s)
        ("force_elastic_prev", NV_MAX),  # lattice elastic force at the last evaluation (N)
        ("force_damping_prev", NV_MAX),  # lattice damping force at the last evaluation (N)
    )
)
ACCUMULATOR_SLICE = (USERDATA[ACCUMULATORS[0]], USERDATA["qvel_start"])  # [start, stop) cleared on restart


@dataclass(frozen=True)
class EnergyLedger:
    """Energy of a crawler simulation since its ledger started (J).

    Works are done ON the robot (positive feeds energy in). Actuator works are
    per actuator in `actuator_names` order; "positive" sums only the substeps
    in which the actuator did positive work (what a pump must supply),
    "net" sums all. Dissipation terms are works, hence <= 0.

    Attributes:
        actuator_names: names of the scene's actuators.
        actuator_work_positive, actuator_work_net: per actuator (J).
        work_friction: pad-worktop friction on the glides (J, <= 0 when sliding).
        work_normal: contact normal force and stroke limits on the pad slides (J).
        work_joint_damping: glide and pad slide damping (J, <= 0).
        work_lattice_damping: lattice viscous damping (J, <= 0).
        work_gravity: gravity on the pads (J).
        work_lattice_elastic: -grad W booked as above, minus the elastic energy change
            up to the quadrature error (J).
        work_other_constraint: constraint work on dofs without a contact role (J, 0).
        elastic_energy, elastic_energy_start: lattice strain energy W now and at the start (J).
        kinetic_energy, kinetic_energy_start: kinetic energy now and at the start (J).
        steps: physics steps accumulated.
        outside_evaluations: law evaluations outside its validity domain.
        outside_now: whether the latest evaluation was outside.
        nonfinite_evaluations: evaluations that returned non-finite values (forces skipped).
    """

    actuator_names: tuple[str, ...]
    actuator_work_positive: np.ndarray
    actuator_work_net: np.ndarray
    work_friction: float
    work_normal: float
    work_joint_damping: float
    work_lattice_damping: float
    work_gravity: float
    work_lattice_elastic: float
    work_other_constraint: float
    elastic_energy: float
    elastic_energy_start: float
    kinetic_energy: float
    kinetic_energy_start: float
    steps: int
    outside_evaluations: int
    outside_now: bool
    nonfinite_evaluations: int

    @classmethod
    def from_userdata(cls, userdata: np.ndarray, actuator_names: tuple[str, ...]) -> EnergyLedger:
        """Read a ledger from a (finalised) userdata vector."""
        nu = len(actuator_names)
        u = USERDATA
        scalar = {name: float(userdata[u[name]]) for name in ACCUMULATORS}
        return cls(
            actuator_names=actuator_names,
            actuator_work_positive=userdata[u["actuator_work_positive"] : u["actuator_work_positive"] + nu].copy(),
            actuator_work_net=userdata[u["actuator_work_net"] : u["actuator_work_net"] + nu].copy(),
            work_friction=scalar["work_friction"],
            work_normal=scalar["work_normal"],
            work_joint_damping=scalar["work_joint_damping"],
            work_lattice_damping=scalar["work_lattice_damping"],
            work_gravity=scalar["work_gravity"],
            work_lattice_elastic=scalar["work_lattice_elastic"],
            work_other_constraint=scalar["work_other_constraint"],
            elastic_energy=float(userdata[u["elastic_energy"]]),
            elastic_energy_start=float(userdata[u["elastic_energy_start"]]),
            kinetic_energy=float(userdata[u["kinetic_energy"]]),
            kinetic_energy_start=float(userdata[u["kinetic_energy_start"]]),
            steps=int(scalar["steps"]),
            outside_evaluations=int(scalar["outside_evaluations"]),
            outside_now=bool(userdata[u["outside_now"]]),
            nonfinite_evaluations=int(scalar["nonfinite_evaluations"]),
        )

    def actuator(self, name: str) -> tuple[float, float]:
        """(positive work, net work) of one actuator (J)."""
        i = self.actuator_names.index(name)
        return float(self.actuator_work_positive[i]), float(self.actuator_work_net[i])

    def _select(self, values: np.ndarray, pads: bool) -> float:
        return float(sum(v for n, v in zip(self.actuator_names, values, strict=True) if n.startswith("pad_") == pads))

    @property
    def pad_work_positive(self) -> float:
        """Positive work of the pad bellows (J)."""
        return self._select(self.actuator_work_positive, pads=True)

    @property
    def pad_work_net(self) -> float:
        return self._select(self.actuator_work_net, pads=True)

    @property
    def drive_work_positive(self) -> float:
        """Positive work of the switching drive (central bellow or compression servo) (J)."""
        return self._select(self.actuator_work_positive, pads=False)

    @property
    def drive_work_net(self) -> float:
        return self._select(self.actuator_work_net, pads=False)

    @property
    def actuation_work_positive(self) -> float:
        """Positive work of all actuators (J)."""
        return float(np.sum(self.actuator_work_positive))

    @property
    def actuation_work_net(self) -> float:
        return float(np.sum(self.actuator_work_net))

    @property
    def dissipated(self) -> float:
        """Energy dissipated by friction and damping (J, >= 0)."""
        return -(self.work_friction + self.work_joint_damping + self.work_lattice_damping)

    @property
    def balance_error(self) -> float:
        """External work minus the change of elastic and kinetic energy (J).

        External work: actuators, friction, normal forces, damping, gravity and
        other constraints. The kinetic part closes exactly (module docstring),
        so it is the quadrature error of the elastic work, O(h^2).
        """
        external = (
            self.actuation_work_net
            + self.work_friction
            + self.work_normal
            + self.work_joint_damping
            + self.work_lattice_damping
            + self.work_gravity
            + self.work_other_constraint
        )
        change = (self.elastic_energy - self.elastic_energy_start) + (self.kinetic_energy - self.kinetic_energy_start)
        return external - change
