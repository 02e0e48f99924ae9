"""Fault suite (issue: reliability under faults): outputs that are devices, symlinked tables and zero
counts give clear errors or the right file, never a runaway read, a replaced symlink or a crash."""
from __future__ import annotations

import fcntl
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from crawler.cli import main
from crawler.experiments.sweep import SweepError, results_path, run_sweep
from crawler.experiments.sweep_spec import SweepSpec

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.faults


def square(point):
    return {"y": point["x"] ** 2}


def test_results_path_refuses_devices_folders_and_empty_names(tmp_path):
    for bad, needle in (("/dev/full", "not a regular file"), ("/dev/null", "not a regular file"),
                        (str(tmp_path), "not a regular file"), ("", "empty")):
        with pytest.raises(ValueError, match=needle):
            results_path(bad)
    assert results_path(tmp_path / "new.csv") == (tmp_path / "new.csv").resolve()


def test_sweep_into_an_endless_device_is_refused_before_reading_it():
    """/dev/full reads as endless zeros: the table must never be read from it (and no lock left in /dev)."""
    lock = Path("/dev/full.lock")
    lock.unlink(missing_ok=True)
    with pytest.raises(ValueError, match="not a regular file"):
        run_sweep(SweepSpec(grid={"x": [1.0]}), square, "/dev/full", workers=1, progress=None)
    assert not lock.exists()


def test_cli_sweep_into_a_device_is_one_line_exit_2():
    proc = subprocess.run([sys.executable, "-m", "crawler", "sweep", "--grid", "compression=0.06", "--out",
                           "/dev/full", "--serial"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "not a regular file" in proc.stderr
    assert not Path("/dev/full.lock").exists()


def square_and_cube(point):
    return {"y": point["x"] ** 2, "z": point["x"] ** 3}


def test_a_symlinked_table_stays_a_symlink_and_shares_its_lock(tmp_path):
    table, link = tmp_path / "table.csv", tmp_path / "link.csv"
    run_sweep(SweepSpec(grid={"x": [1.0]}), square, table, workers=1, progress=None)
    link.symlink_to(table)
    # a new metric column: the table is rewritten (temporary file + os.replace) through the link
    rows = run_sweep(SweepSpec(grid={"x": [1.0, 2.0]}), square_and_cube, link, workers=1, progress=None)
    assert [r["y"] for r in rows] == [1.0, 4.0] and rows[1]["z"] == 8.0
    assert link.is_symlink() and link.resolve() == table.resolve()
    assert "8.0" in table.read_text()
    with open(tmp_path / "table.csv.lock", "a") as handle:  # what a sweep writing the table itself holds
        fcntl.flock(handle, fcntl.LOCK_EX)
        with pytest.raises(SweepError, match="another sweep"):  # a sweep through the link must see it
            run_sweep(SweepSpec(grid={"x": [3.0]}), square, link, workers=1, progress=None)


@pytest.mark.parametrize("argv, needle", [
    (["bench", "--steps", "0"], "--steps"),
    (["bench", "--frame-skip", "0"], "--frame-skip"),
    (["bench", "--repeats", "-1"], "--repeats"),
    (["bench", "--timestep", "nan"], "--timestep"),
    (["stability", "--duration", "0"], "--duration"),
    (["accuracy", "--timesteps", "1e-3", "0"], "--timesteps"),
    (["report", "--cycles", "0", "--out", "x"], "--cycles"),
])
def test_zero_counts_and_steps_are_user_errors(argv, needle, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_a_report_whose_sections_fail_exits_1_and_names_them(tmp_path, monkeypatch, capsys):
    """`crawler report` printed 'wrote index.html' and exited 0 with every simulated section failed."""
    import crawler.report.build as build

    def broken(*_, **__):
        raise RuntimeError("no gait on this law")

    for name in ("gait_sections", "sweep_section", "accuracy_section"):
        monkeypatch.setattr(build, name, broken)
    assert main(["report", "--out", str(tmp_path / "r"), "--law", "test", "--no-render"]) == 1
    err = capsys.readouterr().err
    assert "3 section(s) failed: sim_gaits, sim_sweep, sim_accuracy" in err and "--allow-partial" in err
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert report["failed_sections"] == ["sim_gaits", "sim_sweep", "sim_accuracy"]
    assert main(["report", "--out", str(tmp_path / "p"), "--law", "test", "--no-render", "--allow-partial"]) == 0
    assert "kept (--allow-partial)" in capsys.readouterr().err


@pytest.mark.parametrize("factor, value", [(1e3, None), (None, 1e300), (None, float("nan"))])
def test_a_corrupt_law_coefficient_is_refused_at_load_naming_it(tmp_path, factor, value):
    """One coefficient at 1e300, or x1e3, loaded quietly and showed up later as a Newton failure or a
    different trajectory."""
    from fe_surrogate.law.force_law import ASSETS_DIR, ForceLaw, ForceLawFormatError

    data = json.loads((ASSETS_DIR / "force_law_robot.json").read_text())
    values = data["coefficients"]["values"]
    k = max(range(len(values)), key=lambda i: abs(values[i]))  # x1e3 takes the largest far past the bound
    values[k] = values[k] * factor if factor is not None else value
    path = tmp_path / "law.json"
    path.write_text(json.dumps(data, allow_nan=True))
    shape = data["coefficients"]["shape"]
    index = [int(i) for i in __import__("numpy").unravel_index(k, shape)]
    with pytest.raises(ForceLawFormatError, match=rf"law.json: .*coefficient {re.escape(str(index))} = "):
        ForceLaw.load(path)
    ForceLaw.load(ASSETS_DIR / "force_law_robot.json")  # the shipped law passes


# -- the one output-path rule both command lines share (fe_surrogate.numerics.paths) ----------------
def test_output_paths_resolve_symlinks_and_refuse_devices_empty_names_and_wrong_kinds(tmp_path):
    from fe_surrogate.numerics.paths import OutputPathError, output_file, output_folder

    (tmp_path / "file").write_text("x")
    (tmp_path / "dir").mkdir()
    (tmp_path / "to_dir").symlink_to(tmp_path / "dir")
    (tmp_path / "to_file").symlink_to(tmp_path / "file")
    (tmp_path / "to_null").symlink_to("/dev/null")
    assert output_folder(tmp_path / "to_dir") == (tmp_path / "dir").resolve()
    assert output_file(tmp_path / "to_file") == (tmp_path / "file").resolve()
    made = output_file(tmp_path / "new" / "deeper" / "t.csv", "--json")
    assert made.parent.is_dir() and not made.exists()  # the folder is made, the file is left to the writer
    bad = [(output_file, "", "--out must name a file, got an empty string"),
           (output_file, "/dev/full", "exists and is not a regular file"),
           (output_file, tmp_path / "to_null", "exists and is not a regular file"),
           (output_file, tmp_path / "dir", "it is a folder, not a regular file"),
           (output_file, tmp_path / "file" / "t.csv", "cannot write there"),
           (output_folder, " ", "--out must name a folder, got an empty string"),
           (output_folder, "/dev/full", "exists and is not a folder"),
           (output_folder, tmp_path / "file", "exists and is not a folder"),
           (output_folder, tmp_path / "file" / "sub", "cannot write there (cannot create the folder")]
    for check, path, needle in bad:
        with pytest.raises(OutputPathError, match=re.escape(needle)) as caught:
            check(path)
        assert "\n" not in str(caught.value) and str(caught.value).startswith("--out")
    assert issubclass(OutputPathError, ValueError)


@pytest.mark.parametrize("fe_argv, crawler_argv", [
    (["bench", "--json", "/dev/full"], ["bench", "--json", "/dev/full", "--steps", "1"]),
    (["landscape", "--out", "/dev/full"], ["report", "--out", "/dev/full", "--law", "test"]),
])
def test_both_command_lines_give_the_same_one_line_output_error_before_any_work(fe_argv, crawler_argv, capsys):
    from fe_surrogate.cli import main as fe_main

    assert fe_main(fe_argv) == 2
    fe_err = capsys.readouterr().err.strip()
    assert main(crawler_argv) == 2
    crawler_err = capsys.readouterr().err.strip()
    assert len(fe_err.splitlines()) == 1 and len(crawler_err.splitlines()) == 1
    reason = fe_err.split(": error: ", 1)[1]
    assert reason in crawler_err, (fe_err, crawler_err)


# -- two reports into one folder (they interleaved silently) -----------------------------------------
def _wait_for_lock(lock: Path, proc: subprocess.Popen, timeout: float = 180.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if lock.exists() and lock.read_text().strip() == str(proc.pid):
            return
        time.sleep(0.05)
    raise AssertionError(f"the first report (pid {proc.pid}, exit {proc.poll()}) never took {lock}")


def test_a_second_report_into_a_running_reports_folder_stops_at_once_and_a_killed_ones_lock_is_taken_over(
        tmp_path, capsys):
    """Two real `crawler report` runs into one folder: the second stops (exit 2, one line naming the
    first's pid), also through a symlink; the first killed with SIGKILL leaves a stale lock, taken over."""
    folder, link = tmp_path / "r", tmp_path / "link"
    link.symlink_to(folder, target_is_directory=True)
    first = subprocess.Popen([sys.executable, "-m", "crawler", "report", "--out", str(folder), "--law", "test",
                              "--no-render", "--workers", "1"], cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    lock = folder / ".report.lock"  # crawler.report.build.LOCK_NAME (docs/cli.md)
    try:
        _wait_for_lock(lock, first)
        for out in (folder, link):  # the lock is on the folder's real path
            assert main(["report", "--out", str(out), "--law", "test", "--no-render"]) == 2
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1 and f"another report (pid {first.pid}) is writing" in err, err
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=60)
    assert lock.read_text().strip() == str(first.pid)  # left behind by the killed report: a stale lock
    from crawler.report.build import LOCK_NAME, report_lock

    assert lock.name == LOCK_NAME
    with report_lock(folder.resolve()):
        assert lock.read_text().strip() == str(os.getpid())
    assert not lock.exists()
