"""`python -m crawler bench` runs and writes its numbers (speed is not asserted)."""

import json

import mujoco

from crawler.cli import main


def test_bench_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--steps", "200", "--frame-skip", "10", "--repeats", "1", "--json", str(out)]) == 0
    numbers = json.loads(out.read_text())
    for key in ("bare_step_us", "lattice_step_us", "reference_step_us", "lattice_ratio", "sim_seconds_per_wall_second",
                "law_eval_us", "law_eval_ratio"):
        assert numbers[key] > 0.0, key
    assert numbers["frame_skip"] == 10 and numbers["nstep"] == 200
    assert "compiled lattice callback" in capsys.readouterr().out
    assert mujoco.get_mjcb_passive() is None
