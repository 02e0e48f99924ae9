"""Memory layouts shared by the in-step lattice callback, and the energy ledger record.

Two flat float64 layouts:

* CONSTANTS: one row per registered model, written once by Python
  (`crawler.callback`) and read by the compiled callback: sizes, time step,
  the lattice coupling (crawler.coupling), diagonal mass, dof damping and
  roles, actuator transmissions.
* USERDATA: `mjData.userdata` of every scene, owned by the callback: the
  energy ledger accumulated inside the physics step, plus the state it needs
  (previous positions and lattice forces). Being part of mjData it is per
  simulation, so rollout threads each keep their own.

Ledger convention (exact for the Euler integrator with implicit joint
damping): over a step from q_k to q_{k+1} = q_k + h v_{k+1}, a force f_k
held during the step does work f_k . (q_{k+1} - q_k); joint damping acts as
-D v_{k+1}. Works are in J, positive when done on the robot.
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
        ("damping", 3),  # c_bar (N s m)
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
        ("time_prev", 1),  # mjData.time at the last callback (s)
        ("outside_now", 1),  # 1 if the last law evaluation was outside its domain
        ("elastic_energy", 1),  # W at the last callback's state (J)
        ("kinetic_energy", 1),  # KE at the last callback's state (J)
        ("elastic_energy_start", 1),
        ("kinetic_energy_start", 1),
        *((name, 1) for name in ACCUMULATORS),
        ("actuator_work_positive", NU_MAX),
        ("actuator_work_net", NU_MAX),
        ("qpos_prev", NV_MAX),
        ("force_elastic_prev", NV_MAX),
        ("force_damping_prev", NV_MAX),
        ("scratch", 4),  # kernel output (w, dw/deps, dw/dgamma, dw/ddbar)
    )
)
ACCUMULATOR_SLICE = (USERDATA[ACCUMULATORS[0]], USERDATA["qpos_prev"])  # [start, stop) cleared on restart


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
        work_lattice_elastic: -sum grad W . dq, minus the elastic energy change
            up to the time-discretisation error (J).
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
        other constraints. Zero for an exact integrator; for Euler it is the
        time-discretisation error.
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
