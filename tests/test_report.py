"""The report (`python -m crawler report`): FE numbers from the shipped assets, simulated gaits with the
analytic TEST law, a missing asset reported instead of crashing, and provenance of every FE input."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from crawler.robot.params import LatticeParams
from crawler.report.build import ReportOptions, build_report
from crawler.report.fe import (ASSETS, GLOBAL_COMPRESSION_LOW, GLOBAL_SWITCHING, ROBOT_SWITCHING,
                               MissingAsset, Provenance, fe_reference, force_controlled_work_bar,
                               global_switching_section, nudging_section, robot_switch_work, switch_work)
from crawler.report.section import missing_section, rel_err
from crawler.robot.testing import AnalyticTestLaw

LAW = AnalyticTestLaw()
SMALL = ReportOptions(n_cycles=1, sweep_compressions=(0.05, 0.06), sweep_force_factors=(1.5,), sweep_cycles=1,
                      timesteps=(1e-3, 2e-3), reference_timestep=5e-4,
                      convergence_ramps=(0.5, 1.0, 2.0), convergence_extra_ramps=(), workers=1)


def _assets_without(root: Path, name: str) -> Path:
    """A copy of assets/ (symlinks) without assets/fe/<name>."""
    assets = root / "assets"
    (assets / "fe").mkdir(parents=True)
    for item in ASSETS.iterdir():
        if item.name != "fe":
            (assets / item.name).symlink_to(item)
    for item in (ASSETS / "fe").iterdir():
        if item.name != name:
            (assets / "fe" / item.name).symlink_to(item)
    return assets


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    out = root / "out"
    report = build_report(out, law=LAW, assets=_assets_without(root, "energy"), options=SMALL, log=lambda line: None)
    return out, report


def test_report_writes_json_html_and_every_figure(built):
    out, report = built
    assert json.loads((out / "report.json").read_text()) == report
    page = (out / "index.html").read_text()
    figures = [f for sec in report["sections"].values() for f in sec["figures"]]
    assert {"fe_landscape.png", "fe_nudging.png", "fe_active.png", "sim_crawl.png", "sim_scene.png", "sim_energy.png",
            "sim_vs_fe.png", "sim_sweep.png", "sim_accuracy.png", "sim_quasi_static.png"} <= set(figures)
    for name in figures:
        assert (out / name).stat().st_size > 1000
        assert f'src="{name}"' in page
    failed = [m for m in report["missing"] if "energy.json" not in m]
    assert failed == []


def test_missing_energy_asset_is_a_section_naming_its_build_command(built):
    out, report = built
    section = report["sections"]["fe_energy"]
    manifest = json.loads((ASSETS / "fe" / "MANIFEST.json").read_text())["entries"]["energy"]["command"]
    assert section["numbers"] == {} and section["figures"] == []
    assert any("missing asset" in m and "energy.json" in m and manifest in m for m in section["missing"])
    assert manifest in (out / "index.html").read_text()
    assert report["fe_energy_ratio_local_to_global_round_trip"] is None


def test_fe_numbers_are_the_assets_and_name_their_commands(built):
    _, report = built
    landscape = json.loads((ASSETS / "fe" / "landscape_sliding" / "landscape.json").read_text())
    design = json.loads((ASSETS / "robot_design.json").read_text())
    manifest = json.loads((ASSETS / "fe" / "MANIFEST.json").read_text())["entries"]
    sec = report["sections"]["fe_landscape"]
    assert sec["numbers"]["B1_eps"] == landscape["B1"]["eps"]
    assert any(manifest["landscape_sliding"]["command"] in s for s in sec["sources"])
    nudging = report["sections"]["fe_nudging"]
    gamma = design["checks"]["switching"]["force_control"]["ES1"]["gamma"] - design["checks"]["rest"]["gamma"]
    assert nudging["numbers"]["fe_stride_robot"] == pytest.approx(1e3 * gamma * LatticeParams().length, rel=1e-12)
    assert any(manifest["robot_design"]["command"] in s for s in nudging["sources"])


def test_local_gait_strides_the_test_laws_sheared_gamma_times_H(built):
    _, report = built
    lattice = LatticeParams()
    stride = 1e3 * LAW.sheared_gamma(lattice.compression) * lattice.length
    force, displacement = report["gaits"]["local_force_control"], report["gaits"]["local"]
    assert force["switches_ok"] and displacement["switches_ok"]
    assert force["stride_mm"] == pytest.approx(stride, rel=0.01)
    # the displacement-controlled gait's shear overshoots at its 0.5 s ramp; slowed down it strides the same
    assert displacement["quasi_static_stride_mm"] == pytest.approx(stride, rel=0.01)
    assert report["sections"]["sim_scene"]["numbers"]["gamma_after_stroke_1"] == pytest.approx(
        LAW.sheared_gamma(lattice.compression), abs=2e-3)


def test_sweep_grid_and_best_point_come_from_its_rows(built):
    _, report = built
    sweep = report["sections"]["sim_sweep"]
    assert sweep["numbers"]["points"] == len(SMALL.sweep_compressions) * len(SMALL.sweep_force_factors)
    rows = sweep["tables"][0]["rows"]
    ok = [r for r in rows if r[4] == "ok" and r[5] is True]
    assert sweep["numbers"]["points_switching"] == len(ok) > 0
    assert sweep["numbers"]["best_cost_of_transport"] == min(r[8] for r in ok)


def test_sweep_forces_are_multiples_of_the_laws_switching_forces(built):
    _, report = built
    sweep = report["sections"]["sim_sweep"]
    lattice = LatticeParams()
    force = LAW.switch_force_bar(lattice.compression) * lattice.energy_scale / (2 * lattice.hole_radius)
    assert sweep["numbers"]["law_forward_switching_force"] == pytest.approx(force, rel=1e-4)
    assert sweep["numbers"]["law_return_switching_force"] == pytest.approx(-force, rel=1e-4)
    for compression, k, push, pull, *_ in sweep["tables"][0]["rows"]:
        # the analytic law's forward and return forces are equal and opposite; computed, to round-off
        assert push == pytest.approx(pull, rel=1e-12) and pull == pytest.approx(k * force, rel=1e-4)


RULES = ("positive_per_step", "per_phase", "net")


def test_gait_records_hold_the_issue_keys_consistently(built):
    """Every gait block: energy per cycle by the three rules (ordered), the quasi-static limit, FE in the same mode,
    their errors, the stride and steps outside the law's domain."""
    _, report = built
    gaits = report["gaits"]
    assert set(gaits) == {"local", "local_force_control", "global", "global_force_control"}
    for key, record in gaits.items():
        energy = record["energy_per_cycle_J"]
        assert set(energy) == set(RULES) and energy["net"] <= energy["per_phase"] <= energy["positive_per_step"]
        for name in ("stride_mm", "quasi_static_limit_J", "fe_same_mode_J", "energy_rel_err_vs_fe",
                     "stride_rel_err_vs_fe", "steps_outside_domain", "dynamic_excess_J", "failure_reason"):
            assert name in record, (key, name)
        assert record["energy_rel_err_vs_fe"] == pytest.approx(rel_err(record["quasi_static_limit_J"],
                                                                       record["fe_same_mode_J"]))
        study = record["quasi_static_study"]
        assert set(SMALL.convergence_ramps) <= set(study["ramps_s"]) and study["ramps_s"] == sorted(study["ramps_s"])
        own = record["gait"]["params"]["bellow_ramp" if key.startswith("local") else "ramp_up"]
        k = study["ramps_s"].index(own)
        assert record["dynamic_excess_J"]["per_phase"] == pytest.approx(study["energy_J"]["per_phase"][k]
                                                                        - record["quasi_static_limit_J"])
    assert gaits["local"]["control"] == "displacement" and gaits["local_force_control"]["control"] == "force"


def test_headline_ratios_are_like_for_like_and_stated_first(built):
    out, report = built
    gaits = report["gaits"]
    local, force, glob = gaits["local"], gaits["local_force_control"], gaits["global"]
    assert report["energy_ratio_local_to_global"] == pytest.approx(local["quasi_static_limit_J"] / glob["quasi_static_limit_J"])
    assert report["energy_ratio_local_to_global_force_control"] == pytest.approx(
        force["quasi_static_limit_J"] / glob["quasi_static_limit_J"])
    assert report["energy_ratio_local_to_global_from_B1"] == pytest.approx(
        local["quasi_static_limit_J"] / (glob["quasi_static_limit_J"] - glob["below_operating_point_J"]))
    assert glob["below_operating_point_J"] > 0  # the baseline law's loading up to its B1
    assert "equal stride" in report["energy_ratio_definition"] and "per_phase" in report["energy_ratio_definition"]
    assert list(report["sections"])[0] == "headline"
    assert report["headline"][0].startswith("energy_ratio_local_to_global = ")
    # equal stride: the global gait's FE stride is the local gait's FE stride
    assert glob["fe_stride_mm"] == pytest.approx(local["fe_stride_mm"], rel=1e-9)
    fe_local = json.loads((ASSETS / ROBOT_SWITCHING).read_text())["fe"]["work_bar"]
    assert local["fe_same_mode_J"] == pytest.approx(fe_local["energy_difference"] * LatticeParams().energy_scale, rel=2e-3)
    assert report["fe_energy_ratio_local_to_global"] == pytest.approx(local["fe_same_mode_J"] / glob["fe_same_mode_J"])


def test_the_global_gait_runs_the_baseline_law_at_the_equal_stride_compression(built):
    _, report = built
    glob = report["gaits"]["global"]
    params = glob["gait"]["params"]
    assert params["compression_low"] == GLOBAL_COMPRESSION_LOW and 0.05 < params["compression_high"] < 0.06
    assert glob["switches_ok"] and glob["steps_outside_domain"] == 0
    assert abs(glob["stride_rel_err_vs_fe"]) < 0.01


def test_provenance_names_manifest_commands_and_falls_back_to_the_path(tmp_path):
    (tmp_path / "fe").mkdir()
    (tmp_path / "fe" / "MANIFEST.json").write_text(json.dumps(
        {"entries": {"a": {"files": ["a/a.json", "../b.json"], "command": "make a"}}}))
    prov = Provenance(tmp_path)
    assert prov.command("fe/a/a.json") == "`make a`"
    assert prov.command("b.json") == "`make a`"
    assert prov.command("fe/c.json") == "source: assets/fe/c.json"
    with pytest.raises(FileNotFoundError, match="make a"):
        prov.json("fe/a/a.json")


def test_switch_work_without_a_snap_is_the_energy_change_and_with_one_dissipates():
    states = {n: {"F_n_N_per_m": 0.0, "delta_mm": 0.0, "energy_J_per_m": 0.0} for n in
              ("EP1", "NB1", "ES0", "ES1", "NLP1", "EP0")}
    states["NB1"] = states["ES0"] = {"F_n_N_per_m": 2.0, "delta_mm": 1.0, "energy_J_per_m": 0.3}
    assert switch_work(states)["forward_J_per_m"] == pytest.approx(0.3)
    active = json.loads((ASSETS / "fe" / "active" / "active.json").read_text())["spread_pair"]
    work = switch_work(active)
    assert work["forward_J_per_m"] > active["ES0"]["energy_J_per_m"] - active["EP1"]["energy_J_per_m"] > 0
    assert work["return_J_per_m"] > active["EP0"]["energy_J_per_m"] - active["ES1"]["energy_J_per_m"]
    del states["ES1"]["energy_J_per_m"]
    assert switch_work(states) is None


def test_importing_the_report_does_not_import_the_fe_stack():
    code = ("import sys, crawler.report.build, crawler.report.figures; "
            "print(sorted(m for m in sys.modules if m.startswith('fe_surrogate')))")
    found = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           cwd=Path(__file__).resolve().parents[1]).stdout
    # the contract of docs/architecture.md: the evaluator, its bases, its kernel and the law's equilibrium solver,
    # and the stdlib-only output-path checks and locks
    assert set(eval(found)) <= {"fe_surrogate", "fe_surrogate.law", "fe_surrogate.law.force_law", "fe_surrogate.law.basis",
                                "fe_surrogate.law.kernel", "fe_surrogate.law.equilibrium", "fe_surrogate.numerics",
                                "fe_surrogate.numerics.paths"}


def test_the_force_controlled_global_gait_holds_a_compression_its_load_ramp_reaches(built):
    """The baseline law's load ripples on its post-buckling plateau: the force-controlled global gait is compressed to
    a compression a load ramp holds (its law cycle reaches it), crawls there, and matches FE (same compressions) in
    stride and in energy (the FE's load rises along its whole path up to there: its cycle is the displacement one)."""
    _, report = built
    rec = report["gaits"]["global_force_control"]
    params = rec["gait"]["params"]
    assert params["servo_control"] == "force" and 0 < params["load_low"] < params["load_high"]
    assert rec["switches_ok"] and rec["steps_outside_domain"] == 0 and rec["stride_mm"] > 0
    assert abs(rec["stride_rel_err_vs_fe"]) < 0.01 and abs(rec["energy_rel_err_vs_fe"]) < 0.03
    assert rec["fe_same_mode_J_by_rule"]["net"] == pytest.approx(0.0, abs=1e-9)  # no FE snap below eps = 0.0836
    assert rec["energy_law_qs_per_cycle_J"] == pytest.approx(rec["fe_same_mode_J"], rel=0.03)


@pytest.mark.slow
def test_cli_report_with_the_test_law(tmp_path):
    from crawler.cli import main

    assert main(["report", "--out", str(tmp_path), "--law", "test", "--workers", "1"]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["gaits"]["local"]["switches_ok"]
    assert [m for m in report["missing"] if "energy.json" not in m] == []


def test_bar_figures_leave_out_non_finite_values(tmp_path):
    """A gait that does not advance has an infinite cost of transport, a missing FE value is NaN: neither
    draws a bar (an infinite height made matplotlib warn, and the report's gait sections fail)."""
    from crawler.report.figures import grouped_bars

    panels = [("cost of transport", {"local": {"simulated": 2.0, "FE": math.nan}, "global": {"simulated": math.inf}})]
    assert grouped_bars(tmp_path / "bars.png", panels, "bars").stat().st_size > 1000




def test_robot_switch_work_is_work_bar_times_mu_L2_depth(tmp_path):
    """w = W/(mu L^2) per depth -> W (J) = w x 24e3 Pa x (2.5 x 50.2 mm)^2 x 0.1 m = w x 37.8006 J."""
    (tmp_path / "fe" / "robot_switching").mkdir(parents=True)
    mu, L, two_r = 0.024, 50.2, 10.92  # MPa, mm, mm
    x, f = [-1.0, 0.0, 1.0, 1.5, 2.0, 3.0], [-1.0, 0.0, 2.0, -0.5, 0.0, 2.0]  # mm, N/mm
    states = {"EP1": (0.0, 0.0), "NB1": (1.0, 2.0), "NLP1": (1.5, -0.5), "ES1": (2.0, 0.0), "ES0": (3.0, 2.0),
              "EP0": (-0.5, -0.5)}
    record = {"key": {"spec": {"geometry": {"a": 12.55, "n_cols": 3, "r": two_r / 2}, "material": {"mu": mu}}},
              "fe": {"eps_active": 0.06, "work_bar": {"forward": 2e-5, "return": 1e-6},
                     "_curves": {"active": {"up": {"delta": x, "F_n": f}}},
                     "states": {k: {"delta_bar": d / two_r, "F_bar": F / (mu * L)} for k, (d, F) in states.items()}}}
    (tmp_path / ROBOT_SWITCHING).write_text(json.dumps(record))
    work = robot_switch_work(Provenance(tmp_path), LatticeParams())
    assert LatticeParams().energy_scale == pytest.approx(37.8006, rel=1e-6)
    assert work["forward_J"] == pytest.approx(2e-5 * 37.8006, rel=1e-6)
    assert work["return_J"] == pytest.approx(1e-6 * 37.8006, rel=1e-6)
    assert work["cycle_J"] == pytest.approx(21e-6 * 37.8006, rel=1e-6)
    # force control (test_force_controlled_switch_work_pays_the_snaps): 6.125 N mm/mm per depth
    assert work["force_control_cycle_J"] == pytest.approx(6.125 / (mu * L**2) * 37.8006, rel=1e-6)
    record["key"]["spec"]["geometry"]["a"] = 10.0  # an FE width that is not the lattice's L
    (tmp_path / ROBOT_SWITCHING).write_text(json.dumps(record))
    with pytest.raises(ValueError, match="FE width"):
        robot_switch_work(Provenance(tmp_path), LatticeParams())


def test_missing_robot_switching_asset_is_a_note(tmp_path):
    assets = _assets_without(tmp_path, "robot_switching")
    lattice = LatticeParams()
    sec = nudging_section(Provenance(assets), tmp_path, lattice)
    assert "switch_work_cycle_robot" not in sec.numbers and "fe_stride_robot" in sec.numbers
    assert any("missing asset" in n and "robot_fe_reference.json" in n and "--design robot" in n for n in sec.notes)
    ref = fe_reference({"fe_nudging": sec}, lattice)
    assert "local" not in ref["energy_J"] and any("n/a" in n for n in ref["notes"])


def test_force_controlled_switch_work_pays_the_snaps():
    """A piecewise-linear F(delta) path with known integrals (mu = L = 2r = 1: w = F delta)."""
    x, f = [-1.0, 0.0, 1.0, 1.5, 2.0, 3.0], [-1.0, 0.0, 2.0, -0.5, 0.0, 2.0]
    states = {"EP1": (0.0, 0.0), "NB1": (1.0, 2.0), "NLP1": (1.5, -0.5), "ES1": (2.0, 0.0), "ES0": (3.0, 2.0),
              "EP0": (-0.5, -0.5)}
    fe = {"_curves": {"active": {"up": {"delta": x, "F_n": f}}},
          "states": {k: {"delta_bar": d, "F_bar": F} for k, (d, F) in states.items()}}
    work = force_controlled_work_bar(fe, width_mm=1.0, two_r_mm=1.0, mu=1.0)
    # forward: int_0^1 F = 1, snap 2 x (3 - 1) = 4; return: int_2^1.5 F = 0.125, snap -0.5 x (-0.5 - 1.5) = 1
    assert work == pytest.approx({"forward": 5.0, "return": 1.125, "cycle": 6.125}, rel=1e-12)
    fe["_curves"]["active"]["up"]["delta"] = x[::-1]
    with pytest.raises(ValueError, match="single-valued"):
        force_controlled_work_bar(fe, width_mm=1.0, two_r_mm=1.0, mu=1.0)


def test_the_shipped_robot_switching_gives_a_force_controlled_cycle_above_the_displacement_controlled_one():
    work = robot_switch_work(Provenance(ASSETS), LatticeParams())
    assert work["force_control_cycle_J"] > 3 * work["cycle_J"] > 0
    assert work["force_control_cycle_J"] == pytest.approx(0.01228, rel=1e-3)


def test_missing_global_switching_asset_is_a_note(tmp_path):
    assets = _assets_without(tmp_path, "global_switching")
    with pytest.raises(MissingAsset, match="--eps-low 0.03 --eps-high 0.0845"):
        global_switching_section(Provenance(assets), LatticeParams())
    ref = fe_reference({"fe_global": missing_section("fe_global", "global", "missing asset")}, LatticeParams())
    assert "global" not in ref["stride_mm"] and "global" not in ref["energy_J"]
    assert any("global gait" in n and "n/a" in n for n in ref["notes"])


def test_global_switching_at_other_compressions_is_not_compared(tmp_path):
    record = json.loads((ASSETS / GLOBAL_SWITCHING).read_text())
    lattice = LatticeParams()
    sec = global_switching_section(Provenance(ASSETS), lattice)
    ref = fe_reference({"fe_global": sec}, lattice)  # no design record: the global gait's numbers still come
    assert ref["stride_mm"]["global"] == sec.numbers["fe_stride_robot"][0]
    assert ref["energy_J"]["global"] == pytest.approx(record["work_bar"]["total"] * lattice.energy_scale, rel=1e-12)
    record["eps_low"] = 0.02
    (tmp_path / GLOBAL_SWITCHING).parent.mkdir(parents=True)
    (tmp_path / GLOBAL_SWITCHING).write_text(json.dumps(record))
    sec = global_switching_section(Provenance(tmp_path), lattice)
    assert sec.numbers["matches_global_gait"][0] is False and any("not the global gait's" in n for n in sec.notes)
    ref = fe_reference({"fe_global": sec}, lattice)
    assert "global" not in ref["stride_mm"] and any("n/a" in n and "0.02" in n for n in ref["notes"])


# -- the page in a browser ------------------------------------------------------------------------

CHROMIUM = ("chromium-headless-shell", "chromium", "chromium-browser")


def _chromium() -> str | None:
    import shutil

    return next((found for name in CHROMIUM if (found := shutil.which(name))), None)


def test_headline_states_the_energy_comparison_first(built):
    out, report = built
    page = (out / "index.html").read_text()
    ratio = report["energy_ratio_local_to_global"]
    assert page.index('id="headline"') < page.index("<ul>") < page.index('<h2 id=')  # before the contents
    assert ratio > 0
    assert f"the local gait needs {ratio:.3g}x the global gait&#x27;s drive energy" in page
    assert 'src="sim_energy.png"' in page.split('id="headline"')[1].split("</section>")[0]
    assert page.count("vs FE") >= 2  # the accuracy table beside the figure


def test_report_page_in_a_headless_browser(built):
    """No broken image, no console error, the headline within the first 1280 x 800 viewport; the
    screenshot of that first screen is kept (report folder and out/ci/ for CI)."""
    executable = _chromium()
    if executable is None:
        if os.environ.get("CI"):
            pytest.fail("no Chromium on the CI machine (.ci/run installs chromium-headless-shell)")
        pytest.skip("no Chromium binary (apt-get install chromium-headless-shell)")
    playwright = pytest.importorskip("playwright.sync_api")  # the `report` extra; CI installs it
    out, report = built
    errors = []
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto((out / "index.html").as_uri())
        page.wait_for_load_state("load")
        images = page.evaluate("Array.from(document.images).map(i => [i.getAttribute('src'), i.complete, i.naturalWidth])")
        box = page.locator("#headline .result").bounding_box()
        figure = page.locator("#headline img").bounding_box()
        shot = out / "report_first_screen.png"
        page.screenshot(path=str(shot))
        browser.close()
    artefacts = Path(__file__).resolve().parents[1] / "out" / "ci"
    artefacts.mkdir(parents=True, exist_ok=True)
    (artefacts / shot.name).write_bytes(shot.read_bytes())
    assert errors == []
    assert len(images) == 1 + sum(len(s["figures"]) for s in report["sections"].values())  # + the headline's
    assert all(complete and width > 0 for _, complete, width in images), images
    assert box is not None and box["y"] + box["height"] <= 800
    assert figure is not None and figure["y"] < 800  # the figure starts on the first screen


def test_headline_without_a_comparison_says_why():
    from crawler.report.section import energy_headline

    headline = energy_headline({"gaits": {}, "energy_ratio_local_to_global": None, "missing": ["missing asset: X"]})
    assert headline.sentence == "No energy comparison in this run: missing asset: X." and headline.figure is None


def test_sweep_map_colour_bars_sit_beside_their_maps_without_offset_text(tmp_path, monkeypatch):
    """Each colour bar spans its map's height (tight_layout had offset it) and shows plain numbers even
    when the values differ only at round-off (an offset text overlapped the bar's top)."""
    import matplotlib.pyplot as plt

    from crawler.report import figures

    kept = []
    monkeypatch.setattr(plt, "close", kept.append)
    x, y = np.array([0.05, 0.06, 0.07]), np.array([0.75, 1.25])
    flat = np.array([[0.8066011, np.nan, 0.8066012], [0.8066013, 0.8066011, np.nan]])
    figures.sweep_maps(tmp_path / "map.png", x, y, [("speed", flat), ("energy", 2 * flat)], (0.06, 1.25), "x", "y", "t")
    fig = kept[-1]
    fig.canvas.draw()
    maps, bars = fig.axes[:2], fig.axes[2:]
    for ax, bar in zip(maps, bars):
        a, b = ax.get_position(), bar.get_position()
        assert abs(a.y0 - b.y0) < 0.02 and abs(a.y1 - b.y1) < 0.02 and b.x0 > a.x1
        assert bar.yaxis.get_offset_text().get_text() == ""
        low, high = bar.get_ylim()
        assert high - low >= 0.019 * 0.8066  # widened to 2 % of the value
    labels = [t for ax in fig.axes for t in ax.get_xticklabels() + ax.get_yticklabels() if t.get_text()]
    boxes = [t.get_window_extent() for t in labels]
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    plt.close(fig)


def test_run_time_section_reads_a_bench_record(tmp_path):
    """With a `crawler bench --json` record, the run-time-against-error section reports its step costs,
    sweep figures and FE-in-the-loop speed-up (missing ones as None)."""
    from crawler.report.runs import BENCH_ROWS, _bench_rows
    from crawler.report.section import Section

    record = {"repeats": 5, "bare_step_us": 6.0, "lattice_step_us": 6.5, "lattice_ratio": 1.08, "env_overhead_us": 7.0,
              "sim_seconds_per_wall_second": 150.0, "default_timestep_s": 1e-3, "fe_in_the_loop_speedup": None,
              "sweep": {"parallel_efficiency": 0.9, "worker_start_s": 1.5}}
    path = tmp_path / "bench.json"
    path.write_text(json.dumps(record))
    sec = Section("sim_accuracy", "Run time against error")
    _bench_rows(sec, str(path))
    numbers = sec.as_dict()["numbers"]
    assert numbers["bench_lattice_ratio"] == 1.08 and numbers["bench_parallel_efficiency"] == 0.9
    assert numbers["bench_fe_in_the_loop_speedup"] is None
    assert len(sec.data["tables"][0]["rows"]) == len(BENCH_ROWS) + 2


def test_run_time_section_has_the_shipped_fe_in_the_loop_row(built):
    """The run-time-against-error table carries the shipped FE-in-the-loop record as a row, its speed-up
    and the law's errors against FE as numbers, and names the record's command."""
    from crawler.experiments.bench import FE_IN_THE_LOOP

    _, report = built
    record = json.loads((ASSETS / FE_IN_THE_LOOP).read_text())
    manifest = json.loads((ASSETS / "fe" / "MANIFEST.json").read_text())["entries"]
    sec = report["sections"]["sim_accuracy"]
    numbers = sec["numbers"]
    assert numbers["fe_in_the_loop_speedup"] == record["fe_in_the_loop_speedup"]
    assert numbers["fe_in_the_loop_stride_rel_err"] == record["stride_rel_err"]
    (row,) = [r for r in sec["tables"][0]["rows"] if r[1] == "Euler, FE in the loop"]
    assert row[7] == pytest.approx(record["timestep_s"] / (1e-6 * record["fe_step_us"]), rel=1e-12)
    assert row[8] == pytest.approx(numbers["cycle_duration"] * 1e-6 * record["fe_step_us"] / record["timestep_s"])
    assert any(manifest["fe_in_the_loop"]["command"] in s for s in sec["sources"])
