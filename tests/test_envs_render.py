"""The lattice sketch (envs.sketch) against its analytic construction, and rgb_array
rendering in a fresh process (the OpenGL platform is fixed per process)."""

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from crawler.robot.params import LatticeParams
from envs.sketch import ARC_SEGMENTS, lattice_segments

LATTICE = LatticeParams()
L, A, R = LATTICE.length, LATTICE.hole_spacing, LATTICE.hole_radius
ROOT = Path(__file__).resolve().parents[1]


def _hole(segments, k):
    """Boundary points of full hole k (row-major over i, j = 1..3)."""
    return segments[k * ARC_SEGMENTS : (k + 1) * ARC_SEGMENTS, 0]


def test_undeformed_sketch_has_circular_holes_and_square_outline():
    segments = lattice_segments(LATTICE, 0.0, 0.0, 0.0)
    for k in range(9):
        i, j = divmod(k, 3)
        radius = np.linalg.norm(_hole(segments, k) - [(i + 1) * A, (j + 1) * A], axis=1)
        np.testing.assert_allclose(radius, R, rtol=1e-12)
    np.testing.assert_allclose(segments[-2:].reshape(-1, 2), [[0, 0], [L, 0], [0, L], [L, L]], atol=1e-15)


@pytest.mark.parametrize("eps, gamma, dbar", [(0.06, 0.15, 0.09), (0.08, -0.1, -0.3)])
def test_sketch_is_exact_in_the_reduced_coordinates(eps, gamma, dbar):
    segments = lattice_segments(LATTICE, eps, gamma, dbar)
    top = segments[-1]  # the top edge
    np.testing.assert_allclose(top, [[gamma * L, (1 - eps) * L], [L + gamma * L, (1 - eps) * L]], rtol=1e-12)
    central = _hole(segments, 4)  # i = j = 2; theta = pi/2 and 3pi/2 are the top and bottom points
    opening = np.linalg.norm(central[ARC_SEGMENTS // 4] - central[3 * ARC_SEGMENTS // 4])
    assert opening == pytest.approx(2 * R * (1 + dbar), rel=1e-12)
    ends = segments[[9 * ARC_SEGMENTS, 9 * ARC_SEGMENTS + 2 * ARC_SEGMENTS // 2 + 2]]  # left edge: starts at (0, 0)
    assert ends[0, 0] == pytest.approx([0.0, 0.0], abs=1e-15)


def test_rgb_array_shows_the_deformed_lattice():
    script = textwrap.dedent(
        """
        import numpy as np
        from crawler.robot.testing import AnalyticTestLaw
        from envs.crawler_v0 import CrawlerEnv
        env = CrawlerEnv(law=AnalyticTestLaw(), render_mode="rgb_array", width=320, height=240)
        env.reset(seed=0)
        first = env.render()
        for _ in range(150):
            env.step(np.array([10.0, 1.0, 0.0], np.float32))
        second = env.render()
        env.close()
        orange = lambda img: int(np.sum((img[..., 0] > 150) & (img[..., 1] < 140) & (img[..., 2] < 110)))
        print(first.shape, first.dtype, orange(first), orange(second), int(np.abs(first.astype(int) - second).sum()))
        """
    )
    environment = {**os.environ, "PYTHONPATH": str(ROOT)}
    environment.pop("MUJOCO_GL", None)  # the env must pick its offscreen default itself
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=environment, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    shape, dtype, lattice_first, lattice_second, change = out.stdout.strip().rsplit("\n", 1)[-1].split(") ")[0] + ")", *out.stdout.split(") ")[1].split()
    assert shape == "(240, 320, 3)" and dtype == "uint8"
    assert int(lattice_first) > 100 and int(lattice_second) > 100  # the outline is drawn
    assert int(change) > 0  # and follows the lattice as it shears
