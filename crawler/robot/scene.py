"""A MuJoCo scene of the crawler driven by a reduced lattice force law.

    scene = CrawlerScene(SceneParams(), law)
    data = scene.make_data()                  # reset to the "home" keyframe
    with scene.lattice():                     # installs the compiled mjcb_passive
        mujoco.mj_step(scene.model, data, nstep=100)
    scene.ledger(data).balance_error          # J

The lattice force is applied inside every physics step by the compiled
callback (crawler.robot.callback) for any mjData of `scene.model`, including
`mujoco.rollout` threads. `step_reference` is the per-substep pure-Python path
(numpy law, qfrc_applied) kept as the tested reference.

State is read by name, resolved to indices once here: `scene.qpos(data,
"glide_top")`, or `data.joint("glide_top").qpos`.

Global-gait scenes add the robot's shear bias (CompressionParams.shear_bias_force
F_b, a constant force pair between the fixtures) to the lattice potential:
`scene.law` is then the given law plus -F_b u_s, i.e. w - (F_b H / E) gamma,
so the ledger's lattice elastic energy and work include the bias's (conservative)
work and `rest_state` and the home pose account for it.
"""

from __future__ import annotations

import weakref
from contextlib import AbstractContextManager
from dataclasses import dataclass

import mujoco
import numpy as np

from crawler.robot.callback import LatticeCallback, lattice_callback
from crawler.robot.coupling import LatticeCoupling
from crawler.robot.law import LatticeLaw
from crawler.robot.states import rest_state
from crawler.robot.ledger import USERDATA, USERDATA_SIZE, EnergyLedger
from crawler.robot.mjcf import HOME_KEY, HomePose, SceneContent, scene_mjcf
from crawler.robot.params import SceneParams
from fe_surrogate.law.kernel import cached_closure


@dataclass(frozen=True)
class JointIndex:
    """Where a (slide) joint lives in qpos and in the dof arrays."""

    qpos: int
    dof: int


_SETTLE_TIME = 0.3  # (s) for the pressed pads to settle on the worktop (contact time constant ~ms)
_BIASED: dict[tuple[LatticeLaw, float], LatticeLaw] = {}  # (base law, bias) -> biased law, one kernel each
_BASE: dict[LatticeLaw, tuple[LatticeLaw, float]] = {}  # biased law -> (base law, bias)


def shear_biased(law: LatticeLaw, bias: float) -> LatticeLaw:
    """`law` with the linear shear tilt w - bias * gamma (bias dimensionless: F_b H / E).

    A constant force pair F_b between the fixtures along x does work F_b du_s, so its
    potential is -F_b u_s = -E (F_b H / E) gamma. Tilts add: the tilt of a tilted law is
    its base law tilted by the sum (a total of 0 gives the base law back). Cached per
    (base law, total tilt), so scenes of one law and bias share one kernel, hence one
    compiled callback.
    """
    base, bias0 = _BASE.get(law, (law, 0.0))
    bias = bias0 + float(bias)
    if bias == 0.0:
        return base
    key = (base, float(bias))
    if key not in _BIASED:
        kernel, evaluate, beta = base.kernel, base.evaluate, float(bias)

        def biased_kernel(eps, gamma, dbar, out):
            outside = kernel(eps, gamma, dbar, out)
            out[0] -= beta * gamma
            out[2] -= beta
            return outside

        biased_kernel = cached_closure(biased_kernel, "shear-biased kernel", kernel._uuid, beta)

        def biased_evaluate(eps, gamma, dbar):
            w, w_eps, w_gamma, w_dbar, outside = evaluate(eps, gamma, dbar)
            return w - beta * np.asarray(gamma), w_eps, w_gamma - beta, w_dbar, outside

        # the tilt -beta gamma is linear: the Hessian is the base law's
        biased = LatticeLaw(f"{base.name} + shear bias {beta:.3g}", biased_evaluate, biased_kernel, base.hessian)
        _BIASED[key] = biased
        _BASE[biased] = key
    return _BIASED[key]


def base_law(law: LatticeLaw) -> LatticeLaw:
    """The law without the shear tilt `shear_biased` added (the law itself when it has none)."""
    return _BASE.get(law, (law, 0.0))[0]


def shear_tilt(law: LatticeLaw) -> float:
    """The tilt `shear_biased` added to `law` (dimensionless; 0 when it has none)."""
    return _BASE.get(law, (law, 0.0))[1]


def _pressed_pad_heights(params: SceneParams, home: HomePose) -> tuple[float, float]:
    """Static slide positions (top, bottom) of the pressed pads on the worktop (m), by settling the home pose.

    Only the pads move: without the lattice callback nothing acts on the glides or delta.
    """
    model = mujoco.MjModel.from_xml_string(*scene_mjcf(params, home, USERDATA_SIZE))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(HOME_KEY).id)
    if mujoco.get_mjcb_passive() is not None:
        raise RuntimeError("build scenes with no mjcb_passive callback installed")
    mujoco.mj_step(model, data, round(_SETTLE_TIME / model.opt.timestep))
    heights = [data.joint(name).qpos[0] for name in ("pad_top", "pad_bottom")]
    speeds = [data.joint(name).qvel[0] for name in ("pad_top", "pad_bottom")]
    if max(abs(v) for v in speeds) > 1e-6:
        raise RuntimeError(f"pressed pads did not settle: heights {heights} m, speeds {speeds} m/s")
    return float(heights[0]), float(heights[1])


class CrawlerScene:
    """The compiled model of one scene, its lattice coupling and named indices.

    Args:
        params: the scene (robot, gait, time step...).
        law: the force law; fitted laws via `LatticeLaw.load`, or
            `crawler.robot.testing.AnalyticTestLaw().lattice_law()` in tests. Global-gait
            scenes apply it with the robot's shear bias (`shear_biased`).
        xml: MJCF to compile instead of the generated one (None: generated), e.g. an edited
            copy of a scene's `xml`; it must keep the generated joints, actuators, the `home`
            keyframe and the userdata size.
        content: what the generated MJCF includes (crawler.robot.mjcf.SceneContent: visual geoms,
            pad contacts, the compression servo); the pads' rest heights are always settled on the
            full scene.
    Attributes:
        model: the MjModel.
        xml, assets: the MJCF it was compiled from (`MjModel.from_xml_string(xml, assets)`).
        home: the lattice rest state of the home keyframe.
        coupling: reduced coordinates and lattice forces (crawler.robot.coupling).
        joints: JointIndex by joint name; actuators: index by actuator name.
    """

    def __init__(self, params: SceneParams, law: LatticeLaw, xml: str | None = None,
                 content: SceneContent = SceneContent()) -> None:
        self.params = params
        self.content = content
        lattice = params.robot.lattice
        if params.gait == "global":
            bias = params.robot.compression_drive.shear_bias_force * lattice.length / lattice.energy_scale
            law = shear_biased(law, bias)
        self.law = law
        gamma, dbar = rest_state(law, lattice.compression)
        # the compressive force at rest, dW/du_a = (E / H) dw/deps (N)
        load = float(law.evaluate(lattice.compression, gamma, dbar)[1]) * lattice.energy_scale / lattice.length
        guess = HomePose(gamma=gamma, delta_bar=dbar)  # settling moves only the pads
        top, bottom = _pressed_pad_heights(params, guess)
        self.home = HomePose(gamma=gamma, delta_bar=dbar, pad_top=top, pad_bottom=bottom, compression_load=load)
        self.xml, self.assets = scene_mjcf(params, self.home, USERDATA_SIZE, content)
        if xml is not None:  # a user's edit of a generated scene (its includes resolve to the generated files)
            self.xml = xml
        self.model = mujoco.MjModel.from_xml_string(self.xml, self.assets)
        self.coupling = LatticeCoupling.from_model(self.model, params.robot.lattice)
        self.joints = {
            self.model.joint(j).name: JointIndex(int(self.model.jnt_qposadr[j]), int(self.model.jnt_dofadr[j]))
            for j in range(self.model.njnt)
        }
        self.actuator_names = tuple(self.model.actuator(i).name for i in range(self.model.nu))
        self.actuators = {name: i for i, name in enumerate(self.actuator_names)}
        self._home_key = self.model.key(HOME_KEY).id
        self._callback: LatticeCallback = lattice_callback(law.kernel, self.model)
        self._callback.register(self.model, self.coupling)
        weakref.finalize(self, self._callback.unregister, self.model)
        self._u_nonfinite = USERDATA["nonfinite_evaluations"]

    # -- data and stepping -------------------------------------------------------------
    def make_data(self) -> mujoco.MjData:
        """A new MjData at the home keyframe (ledger not started)."""
        data = mujoco.MjData(self.model)
        self.reset(data)
        return data

    def reset(self, data: mujoco.MjData) -> None:
        """Reset `data` to the home keyframe; clears the ledger."""
        mujoco.mj_resetDataKeyframe(self.model, data, self._home_key)

    def lattice(self) -> AbstractContextManager:
        """Context manager installing the compiled lattice callback (process-global)."""
        return self._callback.installed()

    def step(self, data: mujoco.MjData, nstep: int = 1) -> None:
        """`nstep` physics steps with the lattice applied inside each step.

        Raises:
            FloatingPointError: the force law returned non-finite values.
        """
        with self._callback.installed():
            mujoco.mj_step(self.model, data, nstep)
        if data.userdata[self._u_nonfinite] > 0.0:
            raise FloatingPointError(f"force law {self.law.name!r} returned non-finite values; lattice forces skipped")

    def step_reference(self, data: mujoco.MjData, nstep: int = 1) -> None:
        """Reference path: per substep, numpy law -> qfrc_applied -> mj_step(m, d, 1).

        Leaves qfrc_applied zero afterwards. Does not update the energy ledger.

        Raises:
            RuntimeError: a passive callback is installed (the lattice would act twice).
            FloatingPointError: the force law returned non-finite values.
        """
        if mujoco.get_mjcb_passive() is not None:
            raise RuntimeError("step_reference must run without an mjcb_passive callback installed")
        for _ in range(nstep):
            r = self.coupling.reduced(data.qpos)
            _, w_eps, w_gamma, w_dbar, _ = self.law.evaluate(r[0], r[1], r[2])
            gradient = np.array([w_eps, w_gamma, w_dbar], dtype=float)
            if not np.all(np.isfinite(gradient)):
                raise FloatingPointError(f"force law {self.law.name!r} returned non-finite values at r={r}")
            hessian = np.asarray(self.law.hessian(r[0], r[1], r[2]), dtype=float)
            elastic, damping = self.coupling.generalized_force(gradient, data.qvel, hessian)
            data.qfrc_applied[:] = elastic + damping
            mujoco.mj_step(self.model, data)
        data.qfrc_applied[:] = 0.0

    # -- readouts ----------------------------------------------------------------------
    def qpos(self, data: mujoco.MjData, joint: str) -> float:
        """Position of a slide joint (m)."""
        return float(data.qpos[self.joints[joint].qpos])

    def qvel(self, data: mujoco.MjData, joint: str) -> float:
        """Velocity of a slide joint (m/s)."""
        return float(data.qvel[self.joints[joint].dof])

    def reduced(self, data: mujoco.MjData) -> np.ndarray:
        """(eps, gamma, delta_bar) of the lattice in `data`."""
        return self.coupling.reduced(data.qpos)

    def elastic_energy(self, data: mujoco.MjData) -> float:
        """Lattice strain energy W (J)."""
        r = self.reduced(data)
        return self.coupling.energy_scale * float(self.law.evaluate(r[0], r[1], r[2])[0])

    def ledger(self, data: mujoco.MjData) -> EnergyLedger:
        """The energy ledger up to the current state of `data`.

        Raises:
            FloatingPointError: the force law returned non-finite values during the run.
        """
        ledger = EnergyLedger.from_userdata(self._callback.userdata(self.model, data), self.actuator_names)
        if ledger.nonfinite_evaluations:
            raise FloatingPointError(f"force law {self.law.name!r} returned non-finite values during the run")
        return ledger

    def warnings(self, data: mujoco.MjData) -> dict[str, int]:
        """MuJoCo warnings raised so far in `data`, by name (empty when clean)."""
        return {
            mujoco.mjtWarning(i).name: int(data.warning[i].number)
            for i in range(len(data.warning))
            if data.warning[i].number
        }
