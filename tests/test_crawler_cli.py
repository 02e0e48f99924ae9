"""The `crawler` command line: `bench` runs and writes its numbers (speed is not asserted); every
kind of bad input gives one line on stderr and exit status 2 (a traceback only with --debug);
Ctrl-C during a sweep keeps the finished rows, removes the lock and exits 130."""

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import mujoco
import pytest

from crawler.cli import main
from crawler.experiments.sweep import ResultsTable


def test_bench_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    fe = tmp_path / "fe.json"
    fe.write_text(json.dumps({"fe_in_the_loop_speedup": 8700.0, "force_rms_rel": 1e-3, "stride_rel_err": 0.3}))
    assert main(["bench", "--steps", "200", "--frame-skip", "10", "--repeats", "1", "--sweep-points", "0",
                 "--fe-record", str(fe), "--json", str(out)]) == 0
    numbers = json.loads(out.read_text())
    for key in ("bare_step_us", "lattice_step_us", "reference_step_us", "lattice_ratio", "sim_seconds_per_wall_second",
                "law_eval_us", "law_eval_ratio", "env_step_us", "env_physics_us", "default_timestep_s"):
        assert numbers[key] > 0.0, key
    assert numbers["frame_skip"] == 10 and numbers["nstep"] == 200 and numbers["sweep"] is None
    assert set(numbers["content_step_us"]) == {"no_visuals", "no_top_pad_contact", "no_contacts"}
    assert numbers["fe_in_the_loop_speedup"] == 8700.0 and numbers["fe_in_the_loop"]["stride_rel_err"] == 0.3
    assert "compiled lattice callback" in capsys.readouterr().out
    assert mujoco.get_mjcb_passive() is None


def test_accuracy_writes_the_table_and_json(tmp_path, capsys):
    out = tmp_path / "accuracy.json"
    argv = ["accuracy", "--law", "test", "--gaits", "local", "--timesteps", "1e-3", "2e-3", "--integrators", "Euler",
            "--reference-timestep", "5e-4", "--repeats", "1", "--json", str(out)]
    assert main(argv) == 0
    (case,) = json.loads(out.read_text())["cases"]
    assert case["name"] == "local" and [row["run"]["timestep"] for row in case["rows"]] == [1e-3, 2e-3]
    assert all(abs(row["stride_error"]) < 5e-3 and abs(row["energy_error"]) < 5e-3 for row in case["rows"])
    assert "fastest setting with stride and energy within 0.5% on every case" in capsys.readouterr().out
    assert mujoco.get_mjcb_passive() is None


# -- bad input: one line on stderr, exit status 2, no traceback ----------------------------------

ROOT = Path(__file__).resolve().parents[1]


def _one_line_error(argv, capsys, *expected):
    """main(argv) exits 2 with one stderr line `crawler <command>: error: ...` holding `expected`."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"crawler {argv[0]}: error: "), err
    assert "Traceback" not in err
    for text in expected:
        assert text in err, err
    return err


def test_missing_spec_file(tmp_path, capsys):
    _one_line_error(["sweep", str(tmp_path / "nope.json"), "--serial"], capsys, "nope.json: no such file")


def test_malformed_json_spec(tmp_path, capsys):
    spec = tmp_path / "spec.json"
    spec.write_text('{"grid": {"period_s": [6, 8]')
    _one_line_error(["sweep", str(spec), "--serial"], capsys, "spec.json is not valid JSON", "line 1 column")


def test_malformed_spec_structure(tmp_path, capsys):
    spec = tmp_path / "spec.json"
    spec.write_text('{"grid": {"period_s": 6}}')
    _one_line_error(["sweep", str(spec), "--serial"], capsys, "spec.json", "'period_s' must be a list of values")


def test_range_without_a_count(tmp_path, capsys):
    _one_line_error(["sweep", "--grid", "compression=0.06:0.07", "--out", str(tmp_path / "r.csv")], capsys,
                    "--grid 'compression=0.06:0.07': a range needs a count", "compression=0.06:0.07:3")


def test_unknown_parameter_lists_the_valid_ones_and_the_closest(tmp_path, capsys):
    err = _one_line_error(["sweep", "--grid", "period=6,8", "--out", str(tmp_path / "r.csv")], capsys,
                          "unknown parameter 'period'", "did you mean 'period_s'?", "valid parameters: ")
    assert "bellow_push_N" in err and "compression" in err
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.parametrize("out, reason", [("file.txt/r.csv", "Not a directory"), ("folder", "is a folder")])
def test_unwritable_out(tmp_path, capsys, out, reason):
    (tmp_path / "file.txt").write_text("")
    (tmp_path / "folder").mkdir()
    _one_line_error(["sweep", "--grid", "period_s=6,8", "--out", str(tmp_path / out)], capsys,
                    "--out", "cannot write there", reason)


@pytest.mark.parametrize("content, reason", [(None, "does not exist"), ("{not json", "corrupt or truncated"),
                                             ('{"format": "other"}', "")])
def test_missing_or_bad_law_file(tmp_path, capsys, content, reason):
    law = tmp_path / "law.json"
    if content is not None:
        law.write_text(content)
    _one_line_error(["report", "--law", str(law), "--out", str(tmp_path / "report")], capsys, f"--law {law}", reason)
    _one_line_error(["sweep", "--grid", "period_s=6,8", "--fixed", f"law={law}", "--out", str(tmp_path / "r.csv")],
                    capsys, f"law {law}", reason)


def test_debug_shows_the_traceback(tmp_path):
    out = subprocess.run([sys.executable, "-m", "crawler", "sweep", "--debug", str(tmp_path / "nope.json")],
                         capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 1 and "Traceback" in out.stderr and "no such file" in out.stderr


def test_usage_errors_are_one_line_too(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "--bogus"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1 and "unrecognized arguments: --bogus" in err


def test_crawler_console_script_is_declared_and_answers_help():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["crawler"] == "crawler.cli:main" and scripts["fe-surrogate"] == "fe_surrogate.cli:main"
    installed = Path(sys.executable).with_name("crawler")  # present after `pip install -e .`
    command = [str(installed)] if installed.exists() else [sys.executable, "-m", "crawler"]
    out = subprocess.run(command + ["--help"], capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0 and out.stdout.startswith("usage: crawler") and "sweep" in out.stdout


# -- Ctrl-C ----------------------------------------------------------------------------------------


def test_ctrl_c_keeps_the_rows_removes_the_lock_and_exits_130(tmp_path):
    out, log = tmp_path / "r.csv", tmp_path / "calls"
    xs = [i / 10 for i in range(300)]  # 45 s of points: never all finished before the signal, even on a loaded machine
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}
    process = subprocess.Popen(
        [sys.executable, "-m", "crawler", "sweep", "--grid", "x=" + ",".join(map(str, xs)), "--fixed", f"log={log}",
         "--serial", "--quiet", "--out", str(out), "--evaluator", "test_sweep:slow"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while (not log.exists() or len(log.read_text().split()) < 3) and process.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.02)
    process.send_signal(signal.SIGINT)
    stderr = process.communicate(timeout=60)[1]
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr and stderr.count("\n") == 1
    kept = ResultsTable.open(out).rows
    assert 3 <= len(kept) < len(xs) and f"interrupted; {len(kept)} finished rows kept in {out}" in stderr
    assert all(row["status"] == "ok" for row in kept.values())
    assert not Path(str(out) + ".lock").exists()


def test_accuracy_bad_input_is_refused_before_any_run(tmp_path, capsys):
    _one_line_error(["accuracy", "--timesteps", "3e-4"], capsys, "time step 0.0003 s does not divide env_step 0.02 s")
    _one_line_error(["accuracy", "--global-law", str(tmp_path / "nope.json")], capsys, "--global-law", "nope.json")
    (tmp_path / "file.txt").write_text("")
    _one_line_error(["accuracy", "--json", str(tmp_path / "file.txt" / "a.json")], capsys, "--json", "cannot write there")
