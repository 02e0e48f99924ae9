"""Every script in examples/ runs to completion in a fresh process (CI's smoke test of the examples)
and writes its figure. Slow: each compiles a force law's kernel, the PPO example trains ~2 min."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted(p.name for p in (ROOT / "examples").glob("[0-9]*.py"))
FIGURES = {"01_env_loop.py": "last_info.txt", "02_gait_energy.py": "energy_per_cycle.png",
           "03_sweep.py": "sweep_maps.png", "04_force_law.py": "landscape.png", "05_ppo.py": "learning_curve.png"}


def test_there_are_five_examples_each_with_its_output():
    assert EXAMPLES == sorted(FIGURES)


@pytest.mark.slow
@pytest.mark.parametrize("example", EXAMPLES)
def test_example_runs(example, tmp_path):
    environment = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    environment["PYTHONPATH"] = str(ROOT)
    out = subprocess.run([sys.executable, str(ROOT / "examples" / example), "--out", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, env=environment, timeout=1200)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    assert (tmp_path / FIGURES[example]).stat().st_size > 0
