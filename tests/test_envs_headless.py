"""The env on a machine without a display: `check_env` with every default (render checks
included) passes, and render_mode="human" raises a clear error instead of GLFW ending the
process. Each runs in a fresh process with DISPLAY, WAYLAND_DISPLAY and MUJOCO_GL unset."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _headless(script: str) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    environment["PYTHONPATH"] = str(ROOT)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True,
                          env=environment, timeout=600, cwd=ROOT)


def test_check_env_with_defaults_passes_without_a_display():
    out = _headless(
        """
        import gymnasium as gym
        from gymnasium.utils.env_checker import check_env
        import envs
        env = gym.make("Crawler-v0")
        check_env(env.unwrapped)
        print("modes", env.unwrapped.metadata["render_modes"])
        """
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "modes ['rgb_array', 'depth_array']" in out.stdout
    assert "GLFW" not in out.stderr


def test_human_mode_without_a_display_raises_a_clear_error():
    """Refused in the constructor (before the scene is built) and by the window renderer itself,
    before GLFW is initialised: the process lives on."""
    out = _headless(
        """
        from crawler.robot.testing import AnalyticTestLaw
        from envs.crawler_v0 import CrawlerEnv
        from envs.rendering import NoDisplayError, WindowRenderer
        for make in (lambda: CrawlerEnv(law=AnalyticTestLaw(), render_mode="human"),
                     lambda: WindowRenderer(None, None, {})):
            try:
                make()
            except NoDisplayError as exc:
                print("refused:", exc)
        print("alive")
        """
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.count('refused: render_mode="human" needs a display') == 2
    assert out.stdout.endswith("alive\n")


def test_render_without_a_render_mode_returns_none_and_opens_nothing():
    from crawler.robot.testing import AnalyticTestLaw
    from envs.crawler_v0 import CrawlerEnv

    env = CrawlerEnv(law=AnalyticTestLaw())
    env.reset(seed=0)
    assert env.render() is None and env._renderer is None
    env.close()
