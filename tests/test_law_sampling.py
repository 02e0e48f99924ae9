"""FE sampling of the reduced potential (coarse mesh, small grid)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from fe_surrogate.studies.design import baseline_design
from fe_surrogate.law.sampling import SamplingOptions, branch_checks, loading_path, refine_index, sample
from fe_surrogate.law.sampling.rest import rest_samples, rest_strains
from fe_surrogate.law.sampling.sheet import _compression_continuity
from fe_surrogate.fem.model import ModelSpec

SPEC = ModelSpec.default(bc="bonded", order=2, level=1, arc_factor=2)
OPTIONS = SamplingOptions(eps_max=0.08, n_eps=3, delta_bar_range=(-0.3, 0.1), n_delta=3, gamma_max=0.2,
                          n_gamma=3, ds_max=0.6, workers=2)


@pytest.fixture(scope="module")
def sampled(tmp_path_factory):
    folder = tmp_path_factory.mktemp("law_samples")
    return folder, sample(SPEC, baseline_design(SPEC), OPTIONS, folder, log=lambda s: None)


def test_every_grid_node_is_sampled(sampled):
    _, s = sampled
    on = s.metadata["diagnostics"]["n_on_grid"]
    assert on == 3 * 3 * 3 + 3 * 3  # delta lines + gamma lines (the delta lines start at their grid hits)
    e, g, d = np.meshgrid(OPTIONS.eps_grid, OPTIONS.gamma_grid, OPTIONS.delta_bar_grid, indexing="ij")
    want = {tuple(np.round(p, 9)) for p in np.stack([e, g, d], -1).reshape(-1, 3)}
    got = {tuple(np.round(p, 9)) for p in s.points}
    assert want <= got


def test_undeformed_state_has_zero_energy_and_force(sampled):
    _, s = sampled
    origin = np.flatnonzero(np.all(np.abs(s.points) < 1e-12, axis=1))
    assert origin.size >= 1
    assert np.all(np.abs(s.w[origin]) < 1e-14)
    assert np.all(np.abs(s.grad[origin]) < 1e-10)


def test_reactions_are_the_gradient_along_lines(sampled):
    """Work of the recorded reactions along every delta line equals the change of w (docs/physics.md)."""
    _, s = sampled
    assert s.metadata["diagnostics"]["work_energy_rel_mismatch_max"] < 1e-4
    checked = 0
    for e in OPTIONS.eps_grid[1:]:
        for g in OPTIONS.gamma_grid:
            line = np.flatnonzero((np.abs(s.eps - e) < 1e-12) & (np.abs(s.gamma - g) < 1e-12))
            d, w, dw = s.delta_bar[line], s.w[line], s.grad[line, 2]
            d, first = np.unique(d, return_index=True)  # the gamma line holds the line's start too
            w, dw = w[first], dw[first]
            if len(d) < 6:
                continue
            work = CubicSpline(d, dw).integrate(d[0], d[-1])
            assert work == pytest.approx(w[-1] - w[0], rel=1e-3, abs=1e-7 * np.abs(w).max())  # spline quadrature
            checked += 1
    assert checked >= 4


def test_compression_reaction_is_compressive(sampled):
    _, s = sampled
    loaded = (s.eps > 0) & (s.gamma == 0) & s.stable
    assert loaded.any() and np.all(s.w[loaded] > 0)
    assert np.all(s.grad[(s.eps > 0) & (s.gamma == 0) & (np.abs(s.delta_bar) < 1e-12), 0] > 0)


def test_rerun_skips_finished_chunks_and_recomputes_a_missing_one(sampled):
    folder, s = sampled
    lines = []
    again = sample(SPEC, baseline_design(SPEC), replace(OPTIONS, workers=1), folder, log=lines.append)
    assert any("9 tasks, 9 already done" in ln for ln in lines)
    assert np.array_equal(again.w, s.w) and np.array_equal(again.grad, s.grad)
    chunk = sorted(folder.glob("delta_*.npz"))[4]
    chunk.unlink()
    lines = []
    redo = sample(SPEC, baseline_design(SPEC), replace(OPTIONS, workers=1), folder, log=lines.append)
    assert any("9 tasks, 8 already done" in ln for ln in lines)
    assert chunk.exists()
    np.testing.assert_allclose(np.sort(redo.w), np.sort(s.w), rtol=1e-10, atol=1e-16)


def test_folder_of_another_plan_is_refused(sampled):
    folder, _ = sampled
    with pytest.raises(ValueError, match="another plan"):
        sample(SPEC, baseline_design(SPEC), replace(OPTIONS, n_gamma=4, workers=1), folder, log=lambda s: None)


def test_sheared_state_lies_on_the_sampled_sheet():
    rec = branch_checks(SPEC, baseline_design(SPEC), OPTIONS, (0.08,), log=lambda s: None)
    sheared = [r for r in rec if r["state"] == "sheared"]
    assert len(sheared) == 1
    r = sheared[0]
    assert r["same_sheet"] and r["rel_displacement_difference"] < 1e-8
    assert r["eps"] == pytest.approx(0.08) and r["gamma"] > 0.05 and r["n_negative_all_controlled"] == 0


def test_refinement_lines_add_opening_lines_on_the_loading_sheet(sampled):
    """Refinement lines reuse the grid's chunks, add one opening line per (grid eps in range, gamma),
    continue their gamma line's sheet, and are recomputed when the refinement changes."""
    folder, s = sampled
    refined = replace(OPTIONS, refine_gamma=(0.05, 0.15), refine_eps=(0.04, 0.08), workers=1)
    lines = []
    r = sample(SPEC, baseline_design(SPEC), refined, folder, log=lines.append)
    assert any("9 tasks, 9 already done" in ln for ln in lines)  # the grid's delta lines
    assert any("[refinement lines] 4 tasks, 0 already done" in ln for ln in lines)
    assert r.metadata["diagnostics"]["refinement_lines"] == {"tasks": 4, "usable": 4}
    new = np.isclose(r.gamma, 0.05, atol=1e-12) | np.isclose(r.gamma, 0.15, atol=1e-12)
    assert set(np.round(r.eps[new], 9)) == {0.04, 0.08} and not np.any(new[: len(s)])
    assert len(r) > len(s) and np.array_equal(r.w[: len(s)], s.w)  # the grid's samples come first, unchanged
    # The opening line at eps = 0.08, gamma = 0.05: its reactions integrate to its energy change.
    line = np.flatnonzero((np.abs(r.eps - 0.08) < 1e-12) & np.isclose(r.gamma, 0.05, atol=1e-12))
    d, first = np.unique(r.delta_bar[line], return_index=True)
    assert d.size >= 6
    work = CubicSpline(d, r.grad[line, 2][first]).integrate(d[0], d[-1])
    assert work == pytest.approx(r.w[line][first][-1] - r.w[line][first][0], rel=1e-3)
    lines = []
    moved = sample(SPEC, baseline_design(SPEC), replace(refined, refine_gamma=(0.05, 0.125)), folder, log=lines.append)
    assert any("[refinement lines] 4 tasks, 2 already done" in ln for ln in lines)  # 0.15 -> 0.125 recomputed
    assert np.any(np.isclose(moved.gamma, 0.125)) and not np.any(np.isclose(moved.gamma, 0.15))


@pytest.mark.parametrize("kw, match", [
    (dict(refine_gamma=(0.1,)), "off the gamma grid"), (dict(refine_gamma=(0.25,)), "off the gamma grid"),
    (dict(refine_gamma=(0.05, 0.05)), "distinct"), (dict(refine_eps=(0.05, 0.02)), "refine_eps"),
    (dict(refine_eps=(0.0, 0.2)), "refine_eps"),
    (dict(n_eps=1), "n_eps"), (dict(delta_bar_range=(0.2, 0.1)), "delta_bar_range"),
    (dict(gamma_max=0.0), "gamma_max"), (dict(ds=1.0, ds_max=0.5), "ds"), (dict(workers=0), "workers"),
    (dict(eps_max=0.5), "eps_max"),
])
def test_bad_options_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        replace(OPTIONS, **kw) if "refine" in next(iter(kw)) else SamplingOptions(**kw)


def test_the_robot_design_gets_its_refinement_lines():
    from fe_surrogate.law.pipeline import DESIGN_SAMPLING, PipelineOptions

    robot, baseline = PipelineOptions.for_design("robot"), PipelineOptions.for_design("baseline")
    assert robot.sampling.refine_gamma == DESIGN_SAMPLING["robot"]["refine_gamma"] and baseline.sampling.refine_gamma == ()
    assert robot.sampling.plan() == baseline.sampling.plan()  # same grid: the refinement is not part of the plan
    assert baseline.sampling.compression_continuity and not robot.sampling.compression_continuity
    lines = robot.sampling.refine_lines()
    assert sorted({i for i, _ in lines.values()}) == [4, 5, 6, 7, 8]  # eps = 0.04 ... 0.08
    assert len(lines) == 5 * len(robot.sampling.refine_gamma)
    assert all(index == refine_index(i, g) for index, (i, g) in lines.items())
    assert PipelineOptions.for_design("robot", candidate=("bspline3", 12)).candidate == ("bspline3", 12)


def test_bad_design_and_bc_are_refused(tmp_path):
    fine = ModelSpec.default(bc="bonded", order=2, level=2, arc_factor=2)
    with pytest.raises(ValueError, match="lives on"):
        sample(SPEC, baseline_design(fine), OPTIONS, tmp_path, log=lambda s: None)
    with pytest.raises(ValueError, match="bonded"):
        sample(ModelSpec.default(bc="sliding", order=2, level=1, arc_factor=2), baseline_design(SPEC), OPTIONS,
               tmp_path, log=lambda s: None)


def test_a_failing_line_loses_no_finished_line_and_a_rerun_completes(tmp_path, monkeypatch):
    """One delta line fails: the others are saved, the stage says which failed, a rerun redoes only it."""
    import fe_surrogate.law.sampling.tasks as ls

    options = replace(OPTIONS, n_eps=2, workers=1)
    real = ls._run_task

    def flaky(kind, index, *args):
        if kind == "delta" and index == options.n_gamma + 1:
            raise RuntimeError("simulated Newton failure")
        return real(kind, index, *args)

    monkeypatch.setattr(ls, "_run_task", flaky)
    with pytest.raises(RuntimeError, match=r"(?s)1 of 6 line tasks failed.*delta task 4: RuntimeError: simulated"):
        sample(SPEC, baseline_design(SPEC), options, tmp_path, log=lambda s: None)
    saved = sorted(p.name for p in tmp_path.glob("delta_*.npz"))
    assert len(saved) == 5 and "delta_00004.npz" not in saved
    rerun_calls = []
    monkeypatch.setattr(ls, "_run_task", lambda kind, index, *a: rerun_calls.append((kind, index)) or real(kind, index, *a))
    s = sample(SPEC, baseline_design(SPEC), options, tmp_path, log=lambda s: None)
    assert rerun_calls == [("delta", options.n_gamma + 1)]
    assert s.metadata["diagnostics"]["n_on_grid"] == 2 * 3 * 3 + 2 * 3  # as in test_every_grid_node_is_sampled


def test_loading_path_keeps_the_stable_part_before_the_first_fold():
    """A line that folds back over swept controls (another sheet): nothing past the fold counts."""
    #          start  up    up  unstable  up   fold back (other sheet)  up again
    values = [0.0, 0.1, 0.2, 0.25, 0.28, 0.15, 0.12, 0.3]
    stable = [True, True, True, False, True, True, True, True]
    keep = loading_path(values, stable, increasing=True)
    assert keep.tolist() == [True, True, True, False, True, False, False, False]
    down = loading_path([0.0, -0.1, -0.05, -0.2], [True, True, True, True], increasing=False)
    assert down.tolist() == [True, True, False, False]
    assert not loading_path([0.0, 0.1], [False, False], increasing=True).any()


def test_compression_continuity_keeps_each_column_within_the_range_below():
    """Opening lines of one shear at rising strain: where the line at a lower strain folded early (kept only
    down to -0.25), the lines above keep only that range; a row without kept samples does not restrict,
    and another shear's column is its own."""
    opening = np.array([-0.7, -0.5, -0.3, -0.2, 0.0, 0.2])
    kept_rows = {0: [1, 1, 1, 1, 1, 1], 1: [0, 0, 0, 1, 1, 1], 2: [0, 0, 0, 0, 0, 0], 3: [1, 1, 1, 1, 1, 1],
                 4: [1, 1, 1, 1, 1, 0]}
    n_shears = 2  # task index = row * n_shears + column, as the grid's delta lines
    results, masks = {}, {}
    for row, kept in kept_rows.items():
        for column in range(n_shears):
            index = row * n_shears + column
            results[index] = {"columns": {"delta_bar": opening}}
            masks[index] = np.array(kept if column == 0 else [1] * 6, dtype=bool)
    _compression_continuity(results, masks, lambda i: (i % n_shears, i // n_shears))
    got = {row: masks[row * n_shears].astype(int).tolist() for row in kept_rows}
    assert got == {0: [1, 1, 1, 1, 1, 1], 1: [0, 0, 0, 1, 1, 1], 2: [0] * 6, 3: [0, 0, 0, 1, 1, 1],
                   4: [0, 0, 0, 1, 1, 0]}
    assert all(masks[row * n_shears + 1].all() for row in kept_rows)  # the other shear is untouched


def test_returned_stable_samples_are_single_valued(sampled):
    """No two stable samples at the same state disagree (one sheet), and none were dropped silently."""
    _, s = sampled
    assert s.metadata["diagnostics"]["stable_samples_off_the_loading_sheet"] >= 0
    st = s.subset(s.stable)
    keys = np.round(st.points, 9)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    for k in np.flatnonzero(counts > 1):
        w = st.w[inverse == k]
        assert np.ptp(w) <= 1e-9 * max(np.abs(w).max(), 1e-12)


def test_rest_curve_samples_are_free_equilibria_through_the_named_state(tmp_path):
    """The rest curve through the sheared state (its coordinates from the sheet check) is sampled at
    strains off the grid; every sample is a free equilibrium (shear and hole reactions zero, the
    compressive one positive), the curve passes through the named state, and a named state the
    released seed does not land on gives no samples. The cache is reused, and refused for other states."""
    design, options = baseline_design(SPEC), replace(OPTIONS, eps_max=0.12, n_eps=4)  # 0.08 inside the range
    sheared = next(r for r in branch_checks(SPEC, design, options, (0.08,), log=lambda s: None)
                   if r["state"] == "sheared")
    state = {"name": "sheared", **{k: sheared[k] for k in ("eps", "gamma", "delta_bar")}}
    plan = {"model": {"m": 1}, "design": {"d": 1}, "sampling": options.plan()}
    lines = []
    got = rest_samples(SPEC, design, options, [state], 0.01, tmp_path, plan, lines.append)
    assert got is not None and got[1] is None  # on the grid's sheet: no shear lines
    rest = got[0]
    assert np.allclose(rest.eps, rest_strains(options.eps_max, 0.01)[-len(rest):])  # 0.005, 0.015, ...
    assert rest.stable.all() and (rest.grad[:, 0] > 0).all()
    assert np.abs(rest.grad[:, 1:]).max() < 1e-6 * rest.grad[:, 0].min()
    at = CubicSpline(rest.eps, np.stack([rest.gamma, rest.delta_bar], axis=1))(state["eps"])
    assert at == pytest.approx([state["gamma"], state["delta_bar"]], abs=2e-4)
    again = rest_samples(SPEC, design, options, [state], 0.01, tmp_path, plan, lines.append)
    assert np.array_equal(again[0].w, rest.w) and "samples from" in lines[-1]
    with_paths = rest_samples(SPEC, design, options, [state], 0.01, tmp_path, plan, lines.append, path_load=0.02)[0]
    on_paths = np.abs(with_paths.grad[:, 2]) > 1e-6 * with_paths.grad[:, 0].max()  # the hole loaded
    assert on_paths.sum() == len(with_paths) - len(rest) > 0
    assert np.array_equal(with_paths.w[~on_paths], rest.w)  # the rest states, then the paths
    assert np.unique(with_paths.eps[on_paths]) == pytest.approx([0.075, 0.085])  # the strains next to 0.08
    assert np.abs(with_paths.grad[:, 1]).max() < 1e-6 * with_paths.grad[:, 0].min()  # shear free on the paths
    hole_force = with_paths.grad[on_paths, 2] / (2 * SPEC.geometry.r) * SPEC.geometry.width  # F_n/(mu L)
    assert np.abs(hole_force).max() <= 0.02 + 1e-9
    wrong = {**state, "name": "misnamed", "gamma": state["gamma"] + 0.02}
    assert rest_samples(SPEC, design, options, [wrong], 0.01, tmp_path, plan, lines.append) is None
    assert any("misnamed" in s and "lands" in s for s in lines)


def test_rest_strains_avoid_the_validation_strains():
    eps = rest_strains(0.12, 0.005)
    assert eps[0] == pytest.approx(0.0025) and eps[-1] < 0.12 and len(eps) == 24
    for compared in (0.03, 0.05, 0.06, 0.08, 0.0845, 0.1):
        assert np.abs(eps - compared).min() > 1e-3
    with pytest.raises(ValueError, match="step"):
        rest_strains(0.12, 0.0)
