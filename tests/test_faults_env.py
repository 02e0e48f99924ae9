"""Fault suite, env side: a closed env, physics options changed behind the env's back and unknown
reset options raise clear errors instead of giving silently wrong energies or a misleading failure."""
from __future__ import annotations

import numpy as np
import pytest

from crawler.robot.testing import AnalyticTestLaw
from envs.crawler_v0 import CrawlerEnv

pytestmark = pytest.mark.faults


@pytest.fixture
def env():
    env = CrawlerEnv(law=AnalyticTestLaw().lattice_law())
    env.reset(seed=0)
    yield env
    env.close()


def test_step_and_reset_after_close_raise(env):
    env.step(np.zeros(3))
    env.close()
    env.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(3))
    with pytest.raises(RuntimeError, match="closed"):
        env.reset()


@pytest.mark.parametrize("field, value", [("timestep", 4e-3), ("timestep", 2e-2), ("integrator", 1)])  # 2x, 10x the default step
def test_a_changed_model_option_is_refused_at_the_next_step(env, field, value):
    """Changing model.opt after make gave 0 J energies (2x step) or no switching (10x) with no flag."""
    setattr(env.unwrapped.model.opt, field, value)
    with pytest.raises(RuntimeError, match=f"model.opt was changed outside the env \\({field}"):
        env.step(np.zeros(3))


def test_a_changed_shared_model_is_refused_by_every_env_on_it(env):
    other = CrawlerEnv(law=AnalyticTestLaw().lattice_law())
    try:
        assert other.model is env.model  # envs of equal options share the compiled model
        env.model.opt.timestep *= 2
        for e in (env, other):
            with pytest.raises(RuntimeError, match="timestep"):
                e.step(np.zeros(3))
    finally:
        env.model.opt.timestep /= 2
        other.close()


def test_unknown_reset_options_are_refused(env):
    with pytest.raises(ValueError, match="no reset options.*'noise'"):
        env.reset(options={"noise": 0.1})
    env.reset(options={})  # empty is fine
    env.reset(options=None)


def test_a_changed_gravity_is_refused_at_the_next_reset(env):
    env.unwrapped.model.opt.gravity[2] = -1.0
    try:
        with pytest.raises(RuntimeError, match="gravity"):
            env.reset()
    finally:
        env.unwrapped.model.opt.gravity[2] = -9.81
