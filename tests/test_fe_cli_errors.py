"""User errors of the FE command line: one line on stderr, exit code 2, before any expensive work."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fe_surrogate.cli import main
from fe_surrogate.fem.model import LatticeModel

ROOT = Path(__file__).resolve().parents[1]

BAD = [
    (["landscape", "--out", "{tmp}/o", "--order", "5"], "--order"),
    (["landscape", "--out", "{tmp}/o", "--level", "0"], "--level"),
    (["landscape", "--out", "{tmp}/o", "--level", "100000"], "--level"),
    (["landscape", "--out", "{tmp}/o", "--level", "x"], "--level"),
    (["landscape", "--out", "{tmp}/o", "--level", "1", "--arc-factor", "3"], "arc_factor"),
    (["active", "--out", "{tmp}/o", "--eps", "5"], "--eps"),
    (["active", "--out", "{tmp}/o", "--eps", "nan"], "--eps"),
    (["global", "--out", "{tmp}/o", "--eps-low", "0.09", "--eps-high", "0.05"], "global"),
    (["landscape", "--out", ""], "--out"),
    (["landscape", "--out", "/dev/null"], "not a folder"),
    (["landscape", "--out", "{tmp}/file/sub"], "cannot create"),
    (["cusp", "--out", "{tmp}/file"], "not a folder"),
    (["bench", "--json", "/dev/full"], "not a regular file"),
    (["bench", "--json", "{tmp}"], "not a regular file"),
    (["fit", "--design", "all", "--work", "{tmp}/w"], "one design at a time"),
    (["fit", "--design", "robot", "--candidate", "bspline3:x"], "--candidate"),
    (["fit", "--design", "robot", "--report", "/dev/null"], "--report"),
]


@pytest.mark.faults
@pytest.mark.parametrize("argv, needle", BAD)
def test_user_errors_are_one_line_and_exit_2(argv, needle, tmp_path, capsys, monkeypatch):
    def no_model(*_, **__):
        raise AssertionError("an FE model was built before the user error was found")

    monkeypatch.setattr(LatticeModel, "__init__", no_model)
    (tmp_path / "file").write_text("x")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code = _exit_code(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err


def _exit_code(argv: list[str]) -> int:
    """main's return value, or the code of the SystemExit argparse raises."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.faults
def test_debug_shows_the_traceback():
    proc = subprocess.run([sys.executable, "-m", "fe_surrogate", "--debug", "landscape", "--out", ""],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" in proc.stderr and "--out must name a folder" in proc.stderr


@pytest.mark.faults
def test_console_error_from_a_subprocess_is_one_line():
    proc = subprocess.run([sys.executable, "-m", "fe_surrogate", "active", "--out", "/dev/null"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [
        "python -m fe_surrogate active: error: --out /dev/null: exists and is not a folder"]
