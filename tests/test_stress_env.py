"""Stress tests of Crawler-v0 and its scene (issue 7), with the analytic TEST law
(crawler.robot.testing.AnalyticTestLaw) unless said otherwise.

* seeded fuzzing with random and adversarial action sequences (1e5 env steps by
  default, at frame_skip 1 to keep it cheap; 1e6 at the default frame_skip under
  `slow`): observations, rewards and the energy ledger stay finite, rewards are the
  sum of their terms, out-of-range actions are clipped exactly as documented, and
  every step outside the law's validity domain is flagged in info (recomputed from
  the observed states); the same on the shipped fitted laws (Crawler-v0 with the robot
  law, CrawlerGlobal-v0 with the baseline law: 1e4 steps each, 1e5 under `slow`);
* invalid input of any shape and dtype raises ValueError, never half-applies;
* long holds at the actuator limits (bellow fully open or closed, both pads on or
  both off): finite, stable, and at the analytic static equilibrium;
* a time step too large for the lattice's stiffness: the instability is detected,
  reported in info and terminates, with finite outputs;
* an unactuated, undamped lattice conserves its mechanical energy (symplectic
  Euler: a bounded O(h omega) oscillation, no drift).
"""

import dataclasses
import inspect
import math

import gymnasium
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from crawler.robot.params import LatticeParams, RobotParams, SceneParams
from crawler.robot.scene import CrawlerScene
from crawler.robot.testing import AnalyticTestLaw
from envs import lease
from envs.crawler_v0 import CrawlerEnv
from fe_surrogate.law.force_law import ASSETS_DIR, ForceLaw

LAW = AnalyticTestLaw()
DEFAULT_STEPS = 100_000  # env steps of the default fuzzing run (issue 7)
SLOW_STEPS = 1_000_000


def _actions(kind: str, n: int, low: np.ndarray, high: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """n actions of one adversarial family (float64, shape (n, 3))."""
    span = high - low
    if kind == "uniform":
        return rng.uniform(low, high, (n, 3))
    if kind == "out_of_range":  # up to one span beyond either bound, and a few astronomically far
        a = rng.uniform(low - span, high + span, (n, 3))
        far = rng.random(n) < 0.01
        a[far] = rng.choice([-1e300, 1e300], (far.sum(), 3))
        return a
    if kind == "bang_bang":  # the extremes, switching every step
        corners = rng.integers(0, 2, (n, 3)).astype(float)
        return low + corners * span
    if kind == "sticky":  # extremes held for random durations (up to 2000 steps)
        a = np.empty((n, 3))
        at = 0
        while at < n:
            length = int(rng.integers(1, 2000))
            a[at : at + length] = low + rng.integers(0, 2, 3) * span
            at += length
        return a
    raise ValueError(kind)


KINDS = ("uniform", "out_of_range", "bang_bang", "sticky")


def _fuzz(env: CrawlerEnv, n_steps: int, seed: int, inside=None) -> dict:
    """Run n_steps env steps over all KINDS; check every step; return counters.

    inside: None, or a function (m, 3) (eps, gamma, delta_bar) -> (m,) bool, the law's validity domain
    recomputed independently of the env: every step's info["law_outside_domain"] is checked against
    it from the states at the step's start and end (the observations). At frame_skip 1 with the
    Euler integrator these are the only states the law is evaluated at in the step, so the flag
    must equal "start or end outside", step by step; at a larger frame_skip the substeps in
    between are not observed and every step starting or ending outside must be flagged.
    """
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low.astype(float), env.action_space.high.astype(float)
    scene, ctrl = env.scene, env.data.ctrl
    index = [scene.actuators[n] for n in (env._drive, "pad_top", "pad_bottom")]
    reduced = [env.obs_names.index(n) for n in ("eps", "gamma", "delta_bar")]
    counts = {"terminated": 0, "clipped": 0, "outside": 0}
    per_kind = n_steps // len(KINDS)
    states = np.empty((len(KINDS) * per_kind, 2, 3))  # per step: reduced coordinates at its start, at its end
    flags, ended = np.zeros(len(states), dtype=bool), np.zeros(len(states), dtype=bool)
    obs, _ = env.reset(seed=seed)
    k = 0
    for kind in KINDS:
        for action in _actions(kind, per_kind, low, high, rng):
            states[k, 0] = obs[reduced]
            obs, reward, terminated, truncated, info = env.step(action)
            states[k, 1] = obs[reduced]
            flags[k], ended[k] = info["law_outside_domain"], terminated
            k += 1
            assert np.isfinite(obs).all() and math.isfinite(reward), info["instability"]
            assert reward == info["reward_forward"] + info["reward_drive_energy"] + info["reward_pad_energy"]
            clipped = np.clip(action, low, high)
            assert info["action_clipped"] is bool(np.any(clipped != action))
            assert ctrl[index[1]] == clipped[1] and ctrl[index[2]] == clipped[2]
            counts["clipped"] += info["action_clipped"]
            counts["outside"] += info["law_outside_domain"]
            if terminated:
                assert info["instability"]
                counts["terminated"] += 1
                obs, _ = env.reset()
            else:
                assert info["instability"] == "" and not truncated
    ledger = info["ledger"]
    values = [ledger.balance_error, ledger.elastic_energy, ledger.kinetic_energy, ledger.dissipated,
              *ledger.actuator_work_positive, *ledger.actuator_work_net]
    assert all(math.isfinite(v) for v in values)
    assert ledger.dissipated >= 0.0 and np.all(ledger.actuator_work_positive >= 0.0)
    if inside is not None:
        out = ~inside(states.reshape(-1, 3)).reshape(-1, 2).all(axis=1)  # the start or the end outside
        checked = ~ended  # a terminated step may return the last finite observation instead of its end
        missed = np.flatnonzero(checked & out & ~flags)
        assert missed.size == 0, f"{missed.size} steps outside the domain not flagged, first {missed[:5]}"
        if env.frame_skip == 1 and env.options.scene.integrator == "Euler":
            extra = np.flatnonzero(checked & flags & ~out)
            assert extra.size == 0, f"{extra.size} steps flagged with every evaluated state inside, first {extra[:5]}"
        counts["recomputed_outside"] = int(np.sum(out & checked))
    return counts


def _test_law_box(points: np.ndarray) -> np.ndarray:
    """Inside the analytic TEST law's validity box (its eps_range, gamma_range, dbar_range)."""
    lo = np.array([LAW.eps_range[0], LAW.gamma_range[0], LAW.dbar_range[0]])
    hi = np.array([LAW.eps_range[1], LAW.gamma_range[1], LAW.dbar_range[1]])
    return np.all((points >= lo) & (points <= hi), axis=1)


@pytest.mark.timeout(300)
def test_fuzzed_actions_never_produce_non_finite_numbers():
    env = CrawlerEnv(law=LAW, frame_skip=1)
    counts = _fuzz(env, DEFAULT_STEPS, seed=1, inside=_test_law_box)
    env.close()
    # the analytic law is stiff enough and the actuators bounded: nothing ever goes unstable (nor leaves
    # the law's box: the fitted-law fuzz below is the one that exercises the domain flag)
    assert counts["terminated"] == 0
    assert counts["clipped"] > DEFAULT_STEPS // 8  # the out_of_range family exercised clipping


@pytest.mark.timeout(120)
def test_fuzzed_global_gait_never_produces_non_finite_numbers():
    env = CrawlerEnv(law=LAW, gait="global", frame_skip=5)
    counts = _fuzz(env, 20_000, seed=2, inside=_test_law_box)
    env.close()
    assert counts["terminated"] == 0


# The shipped fitted laws on the registered envs. CrawlerGlobal-v0's servo reaches eps 0.12, the top of
# the baseline law's box; a servo range to 0.16 drives it outside as well.
FITTED_ENVS = {
    "local-robot": ("Crawler-v0", "robot", {}),
    "global-baseline": ("CrawlerGlobal-v0", "baseline", {"robot": RobotParams(
        compression_drive=dataclasses.replace(RobotParams().compression_drive, max_compression=0.16))}),
}
FITTED_STEPS, FITTED_SLOW_STEPS = 10_000, 100_000


def _fuzz_fitted(key: str, n_steps: int, frame_skip: int = 1) -> dict:
    env_id, law, kwargs = FITTED_ENVS[key]
    env = gymnasium.make(env_id, frame_skip=frame_skip, **kwargs).unwrapped
    domain = ForceLaw.load(ASSETS_DIR / f"force_law_{law}.json").domain  # box and occupancy, numpy
    try:
        counts = _fuzz(env, n_steps, seed=4, inside=domain.contains)
    finally:
        env.close()
    print(key, counts)
    assert counts["recomputed_outside"] > n_steps // 100  # the fuzz left the law's domain often
    return counts


@pytest.mark.timeout(1800)
@pytest.mark.parametrize("key, n_steps", [pytest.param(k, FITTED_STEPS, marks=pytest.mark.faults) for k in sorted(FITTED_ENVS)]
                         + [pytest.param(k, FITTED_SLOW_STEPS, marks=pytest.mark.slow) for k in sorted(FITTED_ENVS)])
def test_fuzzed_fitted_law_envs_flag_every_step_outside_the_law(key, n_steps):
    _fuzz_fitted(key, n_steps)


@pytest.mark.faults
@pytest.mark.timeout(120)
def test_at_the_default_frame_skip_every_step_that_starts_or_ends_outside_is_flagged():
    _fuzz_fitted("local-robot", 1000, frame_skip=inspect.signature(CrawlerEnv).parameters["frame_skip"].default)


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.parametrize("gait", ["local", "global"])
def test_a_million_fuzzed_steps_at_the_default_frame_skip(gait):
    env = CrawlerEnv(law=LAW, gait=gait)
    counts = _fuzz(env, SLOW_STEPS // 2, seed=3, inside=_test_law_box)
    env.close()
    assert counts["terminated"] == 0


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(dtype=st.sampled_from([np.float64, np.float32, np.int64, np.complex128, np.bool_, np.uint8]),
                  shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)))
def test_any_array_is_either_a_valid_action_or_a_clear_error(action):
    env = _shared_env()
    before = env.data.ctrl.copy()
    valid = action.shape == (3,) and action.dtype != np.complex128 and np.isfinite(action.astype(np.float64)).all()
    if valid:
        obs, *_ = env.step(action)
        assert np.isfinite(obs).all()
    else:
        with pytest.raises(ValueError, match="action"):
            env.step(action)
        if action.shape != (3,):
            np.testing.assert_array_equal(env.data.ctrl, before)  # rejected before anything was written


_ENV: list[CrawlerEnv] = []


def _shared_env() -> CrawlerEnv:
    """One env for the hypothesis test (examples must not pay for construction)."""
    if not _ENV:
        _ENV.append(CrawlerEnv(law=LAW, frame_skip=1))
        _ENV[0].reset(seed=0)
    return _ENV[0]


@pytest.fixture(scope="module", autouse=True)
def _close_shared_env():
    yield
    while _ENV:
        _ENV.pop().close()


@pytest.mark.parametrize("timestep, match", [(0.01, "contact_time_constant"), (1.0, "contact_time_constant"),
                                             (math.inf, "timestep"), (math.nan, "timestep"), (-1e-3, "timestep"),
                                             (0.0, "timestep")])
def test_huge_or_meaningless_time_steps_raise(timestep, match):
    with pytest.raises(ValueError, match=match):
        CrawlerEnv(law=LAW, timestep=timestep)


@pytest.mark.timeout(60)
def test_a_time_step_too_large_for_the_lattice_stiffness_is_detected_and_terminates():
    """A lattice 1e4 times stiffer: omega h ~ 50 at the default 1 ms, explicit Euler blows up."""
    stiff = RobotParams(lattice=LatticeParams(shear_modulus=24e3 * 1e4))
    env = CrawlerEnv(law=LAW, robot=stiff, reset_noise_scale=1e-4)
    env.reset(seed=0)
    for k in range(200):
        obs, reward, terminated, _, info = env.step(np.array([10.0, 1.0, 0.0]))
        assert np.isfinite(obs).all() and math.isfinite(reward)
        ledger = info["ledger"]
        assert math.isfinite(ledger.balance_error) and np.isfinite(ledger.actuator_work_positive).all()
        if terminated:
            break
    env.close()
    assert terminated and info["instability"], f"no instability reported after {k + 1} steps"
    assert k < 10


# --------------------------------------------------------------------------- long holds


def _hold(env: CrawlerEnv, action, seconds: float) -> tuple[np.ndarray, dict]:
    env.reset(seed=0)
    for _ in range(round(seconds / env.dt)):
        obs, reward, terminated, _, info = env.step(np.asarray(action, dtype=float))
        assert not terminated, info["instability"]
        assert np.isfinite(obs).all() and math.isfinite(reward)
    return obs, info


@pytest.fixture(scope="module")
def hold_env():
    env = CrawlerEnv(law=LAW)
    yield env
    env.close()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("force", [10.0, -10.0, 0.0])
def test_bellow_held_at_its_limit_with_both_pads_on_settles_the_hole(hold_env, force):
    """60 s at the bellow limit, both pads pressed: stable, finite, and the hole at its static
    equilibrium E/(2r) dw/ddbar = F (the hole mode is damped within ~0.1 s)."""
    env = hold_env
    obs, info = _hold(env, [force, 1.0, 1.0], 60.0)
    lattice = env.options.scene.robot.lattice
    eps, gamma, dbar = env.scene.reduced(env.data)
    w_dbar = float(LAW.evaluate(eps, gamma, dbar)[3])
    hole_force = lattice.energy_scale / (2.0 * lattice.hole_radius) * w_dbar
    assert hole_force == pytest.approx(force, rel=1e-4, abs=1e-9)
    assert obs[14] == pytest.approx(force, abs=1e-9)
    ledger = info["ledger"]
    assert abs(ledger.balance_error) < 1e-3 * ledger.kinetic_energy_start + 2e-4  # J; Euler discretisation


@pytest.mark.timeout(60)
@pytest.mark.parametrize("force", [10.0, -10.0])
def test_pressed_pads_hold_the_fixtures_against_the_bellow_at_its_limit(hold_env, force):
    """60 s at the bellow limit, both pads pressed: the ~2 N shear it puts on each fixture is a
    quarter of the pads' static capacity, so the lattice must not walk into its sheared well
    (regularized friction creep below 1e-3 mm/s moves a fixture < 0.06 mm, gamma < 5e-4)."""
    _hold(hold_env, [force, 1.0, 1.0], 60.0)
    assert abs(hold_env.scene.reduced(hold_env.data)[1]) < 1e-3


# --------------------------------------------------------------------------- pad creep

PAD_LOAD_SETTLE = 0.5  # (s) after the tangential load is applied, before the creep is measured
PAD_LOAD_WINDOW = 1.0  # (s) over which the creep speed is measured
# Creep speed (m/s) a pressed pad may show below its static capacity: 1e-3 mm/s moves a fixture
# 5 um over a 5 s hold of the gait (3e-4 of the test law's 18.6 mm stride) and 0.06 mm over the
# 60 s holds above. The contact (elliptic cones, impratio 1000) measures 1.7e-4 at 50% and
# 3.1e-4 mm/s at 90% of the capacity; pyramidal cones at impratio 1 gave 0.29 and 0.97 mm/s.
PAD_CREEP_LIMIT = 1e-6


@pytest.fixture(scope="module")
def pad_scene() -> CrawlerScene:
    with lease.suspended():  # scenes are built with no passive callback installed (envs may hold it)
        return CrawlerScene(SceneParams(), LAW.lattice_law())


def _pad_normal_forces(scene: CrawlerScene, data: mujoco.MjData) -> dict[str, float]:
    """Total contact normal force (N) on each pad geom."""
    force, total = np.zeros(6), {"pad_top": 0.0, "pad_bottom": 0.0}
    for i in range(data.ncon):
        mujoco.mj_contactForce(scene.model, data, i, force)
        for name in total:
            if scene.model.geom(name).id in (data.contact[i].geom1, data.contact[i].geom2):
                total[name] += force[0]
    return total


def _loaded_pads(scene: CrawlerScene, fraction: float) -> dict[str, tuple[float, float, float]]:
    """Both pads pressed (home) and the lattice off, so each fixture rides only on its glide and
    pad; a constant x force of `fraction` times the pad's static capacity mu f_n on each glide
    (+x on top, -x on bottom). Per glide: (load F in N, mean speed over the window in m/s along
    F, speed at its end in m/s along F)."""
    with lease.suspended():  # the lattice off, even while a module env holds the callback
        assert mujoco.get_mjcb_passive() is None
        return _load_pads(scene, fraction)


def _load_pads(scene: CrawlerScene, fraction: float) -> dict[str, tuple[float, float, float]]:
    model, data = scene.model, scene.make_data()
    mujoco.mj_forward(model, data)
    normal = _pad_normal_forces(scene, data)
    mu = scene.params.robot.pad.friction
    loads = {"top": fraction * mu * normal["pad_top"], "bottom": -fraction * mu * normal["pad_bottom"]}
    for side, load in loads.items():
        data.qfrc_applied[scene.joints[f"glide_{side}"].dof] = load
    mujoco.mj_step(model, data, round(PAD_LOAD_SETTLE / model.opt.timestep))
    start = {side: scene.qpos(data, f"glide_{side}") for side in loads}
    mujoco.mj_step(model, data, round(PAD_LOAD_WINDOW / model.opt.timestep))
    assert not scene.warnings(data)
    return {
        side: (abs(load), (scene.qpos(data, f"glide_{side}") - start[side]) / PAD_LOAD_WINDOW * np.sign(load),
               scene.qvel(data, f"glide_{side}") * np.sign(load))
        for side, load in loads.items()
    }


@pytest.mark.parametrize("fraction", [0.5, 0.9])
def test_pressed_pads_do_not_creep_below_their_static_capacity(pad_scene, fraction):
    for side, (load, speed, _) in _loaded_pads(pad_scene, fraction).items():
        assert load > 0.5 * fraction * pad_scene.params.robot.pad.press_force  # the pad is really pressed
        assert abs(speed) < PAD_CREEP_LIMIT, f"{side} pad creeps at {speed * 1e3:.3g} mm/s under {fraction:.0%} of capacity"


@pytest.mark.parametrize("timestep", [2.5e-4, 1e-3])
def test_pressed_pads_slide_with_coulomb_friction_above_their_static_capacity(timestep):
    """At 110% of mu f_n the fixture slides from rest under the net force 0.1 mu f_n against
    kinetic friction mu f_n and glide damping c: M dv/dt = F - mu f_n - c v, so
    v(t) = (F - mu f_n)/c (1 - exp(-c t / M)) with M the mass moving along the glide.
    At 0.25 ms this holds to 2% (measured 0.5%). At the default 1 ms the sliding pad hops (its
    contact is on in about a third of the steps, pyramidal cones or elliptic, any impratio), so
    the mean friction is below mu f_n and the fixture slides faster (2.2x): a time-step
    artifact, bounded here from one side only (friction never exceeds Coulomb's)."""
    with lease.suspended():
        scene = CrawlerScene(SceneParams(timestep=timestep), LAW.lattice_law())
    model, data = scene.model, scene.make_data()
    mass_matrix = np.zeros((model.nv, model.nv))
    mujoco.mj_forward(model, data)
    mujoco.mj_fullM(model, data, mass_matrix)
    c, fraction = scene.params.robot.glide_damping, 1.1
    t = PAD_LOAD_SETTLE + PAD_LOAD_WINDOW
    for side, (load, speed, velocity) in _loaded_pads(scene, fraction).items():
        dof = scene.joints[f"glide_{side}"].dof
        excess = load * (1.0 - 1.0 / fraction)  # F - mu f_n
        expected = excess / c * (1.0 - math.exp(-c * t / mass_matrix[dof, dof]))
        assert speed > 1e3 * PAD_CREEP_LIMIT
        if timestep <= 2.5e-4:
            assert velocity == pytest.approx(expected, rel=0.02), side
        else:
            assert velocity > 0.98 * expected, side


@pytest.mark.parametrize("ratio", [0.5, 0.0, -1.0, math.nan, math.inf])
def test_friction_impedance_ratio_below_one_or_not_finite_is_rejected(ratio):
    with pytest.raises(ValueError, match="friction_impedance_ratio"):
        SceneParams(friction_impedance_ratio=ratio)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("force", [10.0, -10.0])
def test_bellow_held_at_its_limit_with_both_pads_off_keeps_the_centre_of_mass(hold_env, force):
    """Pads lifted: only internal lattice forces and glide damping act along x, on two equal
    fixture masses, so the centre x_c stays at 0 while the lattice snaps and rests."""
    obs, info = _hold(hold_env, [force, 0.0, 0.0], 60.0)
    assert abs(info["x_position"]) < 1e-9
    assert obs[12] > 0.5 * hold_env.options.scene.robot.pad.stroke and obs[13] > 0.5 * hold_env.options.scene.robot.pad.stroke
    assert max(abs(obs[2]), abs(obs[3]), abs(obs[7])) < 1e-6  # settled
    eps, gamma, dbar = hold_env.scene.reduced(hold_env.data)
    _, _, w_gamma, _, _ = LAW.evaluate(eps, gamma, dbar)
    assert abs(float(w_gamma)) < 1e-8  # free shear: at equilibrium in gamma too
    if force > 0:  # opening snaps it into the sheared well
        assert info["lattice_mode"].value == "sheared_right"


# --------------------------------------------------------------------------- energy conservation


def _undamped_scene(timestep: float) -> CrawlerScene:
    lattice = LatticeParams(shear_damping=0.0, delta_damping=0.0, compression_damping=0.0)
    with lease.suspended():  # scenes are built with no passive callback installed (envs may hold it)
        return CrawlerScene(SceneParams(robot=RobotParams(lattice=lattice, glide_damping=0.0), timestep=timestep), LAW.lattice_law())


def _energy_trace(timestep: float, duration: float) -> tuple[np.ndarray, float, object]:
    """Mechanical energy of the lattice subsystem (W + glide and delta kinetic energy, J) minus
    the rest energy, every 10 ms over `duration` s after a kick; pads lifted, nothing actuated."""
    scene = _undamped_scene(timestep)
    model, data = scene.model, scene.make_data()
    data.ctrl[scene.actuators["pad_top"]] = data.ctrl[scene.actuators["pad_bottom"]] = 0.0
    scene.step(data, round(0.5 / timestep))  # lift the pads (they are decoupled from the lattice dofs)
    rest = scene.elastic_energy(data)
    dofs = [scene.joints[j].dof for j in ("glide_top", "glide_bottom", "delta")]
    data.qvel[dofs] = (0.05, 0.0, 0.05)  # m/s
    data.time += 1.0  # a time jump restarts the ledger at the kicked state
    mass_matrix = np.zeros((model.nv, model.nv))
    mujoco.mj_forward(model, data)
    mujoco.mj_fullM(model, data, mass_matrix)
    mass = np.diag(mass_matrix)[dofs]
    chunk = round(0.01 / timestep)
    energy = []
    for _ in range(round(duration / 0.01)):
        scene.step(data, chunk)
        energy.append(scene.elastic_energy(data) - rest + 0.5 * float(mass @ data.qvel[dofs] ** 2))
    assert not scene.warnings(data)
    return np.array(energy), rest, scene.ledger(data)


@pytest.fixture(scope="module")
def energy_traces():
    return {h: _energy_trace(h, 100.0 if h == 1e-3 else 25.0) for h in (1e-3, 2.5e-4)}


@pytest.mark.timeout(60)
def test_undamped_lattice_conserves_energy_without_drift(energy_traces):
    """100 s (1e5 steps) at the default 1 ms: the energy oscillates by < 3% (symplectic Euler,
    O(omega h) with omega h ~ 0.5 for the hole mode) and its 10 s means drift by < 1e-4."""
    energy, _, ledger = energy_traces[1e-3]
    e0 = energy[:1000].mean()
    assert np.abs(energy - e0).max() < 0.03 * e0
    assert abs(energy[-1000:].mean() - e0) < 1e-4 * e0
    # no friction acts (pads lifted); the lifted pads' bellows do ~1e-7 J on the (decoupled) pad slides
    # (~1e-4 of the kick's ~1 mJ with the FE lattice masses); the ledger closes to the same discretisation error
    assert abs(ledger.work_friction) < 1e-12 and abs(ledger.actuation_work_net) < 2e-4 * e0
    assert abs(ledger.balance_error) < 0.03 * e0


def test_energy_oscillation_is_first_order_in_the_time_step(energy_traces):
    """Quartering h quarters the oscillation amplitude (first-order symplectic integrator)."""
    spread = {h: np.ptp(e) / e.mean() for h, (e, _, _) in energy_traces.items()}
    ratio = spread[1e-3] / spread[2.5e-4]
    assert 3.0 < ratio < 5.0, spread


# --------------------------------------------------------------------------- stability map


@pytest.mark.timeout(120)
def test_default_time_step_sits_well_inside_the_euler_stability_limit():
    """Bisection (crawler.experiments.stability) on the default scene: Euler is stable to > 2x the default 1 ms,
    and the bracket is tight (the run just above it reports why it failed)."""
    from crawler.experiments.stability import StabilityOptions, largest_stable_timestep

    with lease.suspended():
        scene = CrawlerScene(SceneParams(), LAW.lattice_law())
    row = largest_stable_timestep(scene, "Euler", StabilityOptions(duration=0.5, rtol=0.1))
    assert row.stable >= 2.0 * scene.params.timestep and row.unstable <= 1.1 * row.stable * 1.0001
    assert row.reason and scene.model.opt.timestep == scene.params.timestep  # model restored
    with pytest.raises(ValueError, match="integrator"):
        largest_stable_timestep(scene, "Verlet")
