"""The report (`python -m crawler report`): FE numbers from the shipped assets, simulated gaits with the
analytic TEST law, a missing asset reported instead of crashing, and provenance of every FE input."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from crawler.robot.params import LatticeParams
from crawler.report.build import ReportOptions, build_report
from crawler.report.fe import (ASSETS, GLOBAL_COMPRESSION_HIGH, GLOBAL_COMPRESSION_LOW, GLOBAL_SWITCHING, ROBOT_SWITCHING,
                               MissingAsset, Provenance, fe_reference, force_controlled_work_bar,
                               global_switching_section, nudging_section, robot_switch_work, switch_work)
from crawler.report.section import missing_section, rel_err
from crawler.robot.testing import AnalyticTestLaw

LAW = AnalyticTestLaw()
SMALL = ReportOptions(n_cycles=1, sweep_compressions=(0.05, 0.06), sweep_force_factors=(1.5,), sweep_cycles=1,
                      timesteps=(5e-4, 1e-3), reference_timestep=2.5e-4, accuracy_hold=1.0, accuracy_ramp=0.5,
                      dynamics_ramps=(0.5, 1.0), workers=1)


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
            "sim_vs_fe.png", "sim_sweep.png", "sim_accuracy.png", "sim_dynamics.png"} <= set(figures)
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


def test_gait_records_hold_the_issue_keys_consistently(built):
    _, report = built
    gaits = report["gaits"]
    for record in gaits.values():
        for key in ("stride_mm", "energy_per_cycle_J", "cost_of_transport", "stride_rel_err_vs_fe",
                    "energy_rel_err_vs_fe", "energy_law_qs_per_cycle_J", "energy_rel_err_vs_law",
                    "energy_net_law_qs_per_cycle_J"):
            assert key in record
        assert record["energy_per_cycle_J"] == pytest.approx(sum(record["energy_per_cycle_J_by_actuator"].values()))
    local = gaits["local"]
    assert local["stride_rel_err_vs_fe"] == pytest.approx(rel_err(local["stride_mm"], local["fe_stride_mm"]))
    ratio = local["energy_per_cycle_J"] / gaits["global"]["energy_per_cycle_J"]
    assert report["energy_ratio_local_to_global"] == pytest.approx(ratio)


def test_local_gait_strides_the_test_laws_sheared_gamma_times_H(built):
    _, report = built
    lattice = LatticeParams()
    stride = 1e3 * LAW.sheared_gamma(lattice.compression) * lattice.length
    assert report["gaits"]["local"]["switches_ok"]
    assert report["gaits"]["local"]["stride_mm"] == pytest.approx(stride, rel=0.01)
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


def test_law_stride_is_reported_beside_the_fe_stride(built):
    """stride_law_mm: the law's gamma change symmetric -> sheared x H (the TEST law's symmetric state has
    gamma = 0), so the errors of the fit and of the dynamics show apart;
    the FE stride is the design record's, whatever the law."""
    _, report = built
    lattice = LatticeParams()
    local = report["gaits"]["local"]
    assert local["stride_law_mm"] == pytest.approx(1e3 * LAW.sheared_gamma(lattice.compression) * lattice.length,
                                                   rel=1e-6)
    assert local["stride_rel_err_vs_law"] == pytest.approx(rel_err(local["stride_mm"], local["stride_law_mm"]))
    assert local["law_stride_rel_err_vs_fe"] == pytest.approx(rel_err(local["stride_law_mm"], local["fe_stride_mm"]))
    assert local["fe_stride_mm"] == report["sections"]["fe_nudging"]["numbers"]["fe_stride_robot"]
    compare = report["sections"]["sim_vs_fe"]["numbers"]
    assert compare["local_push_force"] == compare["local_pull_force"] == 6.0  # the TEST law keeps LocalGait()


def test_law_energy_is_the_laws_quasi_static_cycle_at_the_gaits_own_drive(built):
    """energy_law_qs_per_cycle_J: local, the TEST law's force-controlled cycle at the gait's 6 N push and pull
    (crawler.robot.states.force_controlled_cycle); global, the baseline law's loading work w_high - w_low."""
    from crawler.robot.force_cycle import force_controlled_cycle
    from crawler.robot.global_switching import global_switching
    from envs.laws import resolve_law

    _, report = built
    lattice, gaits = LatticeParams(), report["gaits"]
    newtons, joules = lattice.hole_force_scale, lattice.energy_scale
    cycle = force_controlled_cycle(LAW.lattice_law(), lattice.compression, 6.0 / newtons, -6.0 / newtons)
    local, glob = gaits["local"], gaits["global"]
    assert local["energy_law_qs_per_cycle_J"] == pytest.approx(cycle.work_positive * joules, rel=1e-9)
    assert local["energy_net_law_qs_per_cycle_J"] == pytest.approx(cycle.work_net * joules, rel=1e-9)
    switch = global_switching(resolve_law("baseline"), GLOBAL_COMPRESSION_LOW, GLOBAL_COMPRESSION_HIGH)
    assert glob["energy_law_qs_per_cycle_J"] == pytest.approx(switch.work * joules, rel=1e-9)
    assert glob["energy_net_law_qs_per_cycle_J"] is None
    for record in (local, glob):
        drive = record["energy_per_cycle_J_by_actuator"]["drive"]
        assert record["energy_rel_err_vs_law"] == pytest.approx(rel_err(drive, record["energy_law_qs_per_cycle_J"]))
    compare = report["sections"]["sim_vs_fe"]
    assert compare["numbers"]["local_energy_law_qs_per_cycle_J"] == local["energy_law_qs_per_cycle_J"]
    assert any("POSITIVE drive work" in n for n in compare["notes"])
    assert any("force_controlled_cycle" in n for n in compare["notes"])


def test_dynamics_study_reruns_each_gait_per_ramp_time_against_the_law(built):
    """One row per gait and ramp time; the local gait's excess over the law's positive work splits exactly into the
    extra dissipation (net - law net) and the extra work pushed back ((positive - net) - law's)."""
    _, report = built
    sec = report["sections"]["sim_dynamics"]
    rows = sec["tables"][0]["rows"]
    assert [(r[0], r[1]) for r in rows] == [(g, ramp) for g in ("local", "global") for ramp in SMALL.dynamics_ramps]
    local = report["gaits"]["local"]
    law_positive, law_net = local["energy_law_qs_per_cycle_J"], local["energy_net_law_qs_per_cycle_J"]
    for gait, ramp, period, positive, net, err, extra_net, extra_back, stride, *_ in rows:
        assert err == pytest.approx(rel_err(positive, report["gaits"][gait]["energy_law_qs_per_cycle_J"]))
        if gait == "local":
            assert positive - law_positive == pytest.approx(extra_net + extra_back, rel=1e-9)
            assert extra_net == pytest.approx(net - law_net)
        else:
            assert extra_net is None and extra_back is None
    # the local gait at its own ramp time is the report's local gait
    same = next(r for r in rows if r[0] == "local" and r[1] == local["gait"]["params"]["bellow_ramp"])
    assert same[3] == pytest.approx(local["energy_per_cycle_J_by_actuator"]["drive"], rel=1e-9)
    assert sec["series"]["global"]["ramp_s"] == list(SMALL.dynamics_ramps)
    assert sec["numbers"]["local_energy_law_qs_per_cycle"] == law_positive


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
    assert set(eval(found)) <= {"fe_surrogate", "fe_surrogate.law", "fe_surrogate.law.force_law"}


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


def test_local_fe_energy_is_the_shipped_switch_work_against_the_bellow_work(built):
    _, report = built
    work_bar = json.loads((ASSETS / ROBOT_SWITCHING).read_text())["fe"]["work_bar"]
    fe_energy = (work_bar["forward"] + work_bar["return"]) * LatticeParams().energy_scale
    nudging = report["sections"]["fe_nudging"]
    assert nudging["numbers"]["switch_work_cycle_robot"] == pytest.approx(fe_energy, rel=1e-12)
    manifest = json.loads((ASSETS / "fe" / "MANIFEST.json").read_text())["entries"]["robot_switching"]
    assert any(manifest["command"] in s for s in nudging["sources"])
    local = report["gaits"]["local"]
    assert local["fe_energy_per_cycle_J"] == pytest.approx(fe_energy, rel=1e-12)
    drive = local["energy_per_cycle_J_by_actuator"]["drive"]
    assert local["energy_rel_err_vs_fe"] == pytest.approx(rel_err(drive, fe_energy))
    assert any("BELLOW" in n for n in report["sections"]["sim_vs_fe"]["notes"])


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


def test_global_gait_is_compared_with_the_fe_and_the_laws_global_switch(built):
    """The global gait (baseline law) against the shipped FE global switching at the same compressions:
    stride |gamma_high - gamma_low| H, energy = the FE loading work w mu L^2 depth; and the law's own stride."""
    _, report = built
    record = json.loads((ASSETS / GLOBAL_SWITCHING).read_text())
    assert (record["eps_low"], record["eps_high"]) == (GLOBAL_COMPRESSION_LOW, GLOBAL_COMPRESSION_HIGH)
    lattice = LatticeParams()
    glob = report["gaits"]["global"]
    assert glob["fe_stride_mm"] == pytest.approx(1e3 * record["stride_gamma"] * lattice.length, rel=1e-12)
    assert glob["fe_energy_per_cycle_J"] == pytest.approx(record["work_bar"]["total"] * lattice.energy_scale, rel=1e-12)
    assert glob["stride_law_mm"] == pytest.approx(glob["fe_stride_mm"], rel=0.02)  # the baseline law's fit
    assert glob["law_stride_rel_err_vs_fe"] == pytest.approx(rel_err(glob["stride_law_mm"], glob["fe_stride_mm"]))
    drive = glob["energy_per_cycle_J_by_actuator"]["drive"]
    assert glob["energy_rel_err_vs_fe"] == pytest.approx(rel_err(drive, glob["fe_energy_per_cycle_J"]))
    section = report["sections"]["fe_global"]
    manifest = json.loads((ASSETS / "fe" / "MANIFEST.json").read_text())["entries"]["global_switching"]
    assert any(manifest["command"] in src for src in section["sources"])
    assert section["numbers"]["reversible"] is True and section["numbers"]["matches_global_gait"] is True
    notes = report["sections"]["sim_vs_fe"]["notes"]
    assert any("compression servo" in n for n in notes) and any("global_switching" in n for n in notes)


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
