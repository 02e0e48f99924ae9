"""The baseline landscape procedure (docs/physics.md) on a coarse mesh, and its
golden numbers and mesh convergence on the default mesh (slow)."""
import json

import numpy as np
import pytest

from fe_surrogate.studies.landscape import (LandscapeOptions, Tracer, first_critical_point, run_landscape,
                                    trace_fundamental, work_energy_mismatch)
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.cli import main
from fe_surrogate.fem.model import LatticeModel, ModelSpec

COARSE = ModelSpec.default(order=2, level=1, arc_factor=2)


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    """The coarse landscape, run through the command line."""
    out = tmp_path_factory.mktemp("landscape")
    assert main(["landscape", "--bc", "sliding", "--order", "2", "--level", "1", "--arc-factor", "2",
                 "--out", str(out)]) == 0
    return json.loads((out / "landscape.json").read_text()), out


def test_outputs_hold_the_documented_contract(coarse):
    result, out = coarse
    on_disk = json.loads((out / "landscape.json").read_text())
    assert on_disk["bc"] == "sliding"
    assert {"order", "elements", "dofs"} <= set(on_disk["mesh"])
    assert on_disk["material"]["mu_MPa"] == pytest.approx(0.024)
    assert {"eps", "sigma", "kind", "mode"} <= set(on_disk["B1"])
    assert set(on_disk["sheared"]["samples"]) == {"0.06", "0.08", "0.0814", "0.1"}
    for s in on_disk["sheared"]["samples"].values():
        assert {"gamma", "sigma", "stable"} <= set(s)
    sym = on_disk["symmetric"]
    assert sym["stable_from_eps"] is not None
    # samples exist where the isolated branch does
    wanted = {f"{e:g}" for e in LandscapeOptions().symmetric_samples if e >= sym["lowest_eps"]}
    assert wanted and set(sym["samples"]) == wanted
    for s in sym["samples"].values():
        assert {"sigma", "hole_closure_mm", "stable"} <= set(s)
    assert set(on_disk["contact_eps"]) == {"fundamental", "sheared_pos", "sheared_neg", "symmetric"}
    assert on_disk["wall_time_s"] > 0
    with np.load(out / "branches.npz") as npz:
        for name in ("fundamental", "sheared_pos", "sheared_neg", "symmetric"):
            assert npz[f"{name}/stable"].dtype == bool
            assert npz[f"{name}/eps"].size == npz[f"{name}/n_negative"].size > 3
    assert (out / "bifurcation.png").stat().st_size > 10_000
    assert (out / "shapes_stable.png").stat().st_size > 10_000


def test_b1_is_a_supercritical_sheared_pitchfork(coarse):
    b1 = coarse[0]["B1"]
    assert b1["kind"] == "bp" and b1["mode"] == "sheared"
    lo, hi = b1["bracket_eps"]
    assert lo < b1["eps"] < hi
    # supercritical: both sheared half-branches exist above B1 and are stable there
    for s in coarse[0]["sheared"]["samples"].values():
        assert s["stable"] and s["gamma"] > 0


def test_sheared_branches_are_mirror_images(coarse):
    pos = coarse[0]["sheared"]["samples"]
    neg = coarse[0]["sheared"]["mirror_branch_samples"]
    for key in pos:
        assert neg[key]["gamma"] == pytest.approx(-pos[key]["gamma"], abs=1e-9)
        assert neg[key]["sigma"] == pytest.approx(pos[key]["sigma"], rel=1e-9)
    assert coarse[0]["checks"]["sheared_mirror_gamma_sum"] < 1e-9


def test_symmetric_branch_is_isolated_squashes_the_hole_and_stabilises_at_b2(coarse):
    result = coarse[0]
    sym = result["symmetric"]
    b1_eps = result["B1"]["eps"]
    # isolated: it turns (fold) above zero compression, beyond B1 here
    assert sym["lowest_eps"] > 0.5 * b1_eps
    assert sym["lowest_eps"] < sym["stable_from_eps"]
    assert sym["B2"]["kind"] == "bp"
    with np.load(coarse[1] / "branches.npz") as npz:
        assert npz["fundamental/eps"][-1] == pytest.approx(0.1)
        fundamental_closure = npz["fundamental/hole_closure_mm"][-1]
    s = sym["samples"]["0.1"]
    assert s["stable"]
    # the central hole is squashed vertically by more than 10 % of its diameter,
    # unlike on the fundamental path
    assert s["hole_closure_mm"] < min(0.0, fundamental_closure) - 0.1 * 2 * 5.46
    # below B2 the symmetric state is unstable, beyond it stable
    below = [v for k, v in sym["samples"].items() if float(k) < sym["stable_from_eps"]]
    above = [v for k, v in sym["samples"].items() if float(k) > sym["stable_from_eps"]]
    assert all(not v["stable"] for v in below) and all(v["stable"] for v in above)


def test_work_of_compression_equals_strain_energy_change_on_sheared_branches(coarse):
    checks = coarse[0]["checks"]["work_energy_rel_mismatch"]
    assert checks["sheared_pos"] < 1e-6
    assert checks["sheared_neg"] < 1e-6


def test_work_energy_check_converges_with_path_resolution():
    model = LatticeModel(COARSE)
    mismatch = []
    for ds_max in (0.4, 0.05):
        opts = LandscapeOptions(eps_max=0.07, sheared_samples=(), symmetric_samples=(),
                                homotopy_eps=0.07, ds=min(0.1, ds_max), ds_max=ds_max)
        branch, _ = trace_fundamental(Tracer(model, opts, lambda s: None))
        f_a = branch.monitor["sigma"] * model.width * model.spec.material.mu
        mismatch.append(work_energy_mismatch(branch, f_a))
    assert mismatch[1] < 1e-5
    assert mismatch[1] < mismatch[0]


def test_fundamental_path_retraces_itself():
    model = LatticeModel(COARSE)
    H = model.height
    opts = LandscapeOptions(eps_max=0.04, sheared_samples=(), symmetric_samples=(), homotopy_eps=0.04)
    tracer = Tracer(model, opts, lambda s: None)
    problem = model.problem("u_a", LatticeState({"u_a": 0.0}), symmetric=True)
    targets = (0.01 * H, 0.02 * H, 0.03 * H)
    forward = tracer.trace("fwd", problem, model.zero_state(), 0.0, tracer.options_for(targets=targets))
    backward = tracer.trace("back", problem, forward.x[-1], forward.lam[-1],
                            tracer.options_for(targets=targets, ds=-0.15))
    assert backward.stop_reason == "lam_min" and backward.lam[-1] == 0.0
    assert np.abs(backward.x[-1]).max() < 1e-9
    fw = {round(p.lam, 9): p.x for p in forward.points("target")}
    bw = {round(p.lam, 9): p.x for p in backward.points("target")}
    assert set(fw) == set(bw) and len(fw) == 3
    for lam, x in fw.items():
        assert np.abs(bw[lam] - x).max() < 1e-8 * np.abs(x).max()


def test_command_line_rejects_bad_arguments(capsys, tmp_path):
    with pytest.raises(SystemExit):
        main(["landscape", "--bc", "glued", "--out", "x"])
    with pytest.raises(SystemExit):
        main(["landscape", "--bc", "sliding"])  # --out is required
    assert "--out" in capsys.readouterr().err
    assert main(["landscape", "--level", "1", "--arc-factor", "3", "--out", str(tmp_path / "x")]) == 2
    assert "arc_factor" in capsys.readouterr().err


def test_bad_options_are_rejected():
    with pytest.raises(ValueError, match="eps_max"):
        LandscapeOptions(eps_max=0.0)
    with pytest.raises(ValueError, match="sheared_samples"):
        LandscapeOptions(sheared_samples=(0.2,))
    with pytest.raises(ValueError, match="homotopy_pairs"):
        LandscapeOptions(homotopy_pairs=())
    with pytest.raises(ValueError, match="bc"):
        ModelSpec(bc="glued")


def _b1_eps(spec: ModelSpec) -> float:
    model = LatticeModel(spec)
    opts = LandscapeOptions(eps_max=0.07, sheared_samples=(), symmetric_samples=(), homotopy_eps=0.07)
    branch, problem = trace_fundamental(Tracer(model, opts, lambda s: None))
    return first_critical_point(branch).lam / model.height


@pytest.mark.slow
def test_b1_converges_under_mesh_refinement():
    """Order-3 meshes, levels 1-3: the eps_B1 differences shrink by at least 2x per level."""
    eps = [_b1_eps(ModelSpec.default(order=3, level=level, arc_factor=2)) for level in (1, 2, 3)]
    d1, d2 = abs(eps[0] - eps[1]), abs(eps[1] - eps[2])
    assert d2 < 0.5 * d1
    default = _b1_eps(ModelSpec.default())
    assert abs(default / eps[2] - 1) < 0.005  # the default mesh is within 0.5 % of a finer one


# Golden numbers of the default mesh (order 3, level 2, arc_factor 3: 13184 DOFs),
# recorded by `python -m fe_surrogate landscape --bc sliding --out out/landscape`
# on 2026-12-13.
GOLDEN_SLIDING = {"B1_eps": 0.0416930565, "B1_sigma": 0.0463194984, "gamma_0.08": 0.1901895819,
                  "B2_eps": 0.0497268329, "closure_0.0502": -2.5765413047}


@pytest.mark.slow
def test_default_mesh_landscape_matches_golden_numbers(tmp_path):
    result = run_landscape(ModelSpec.default(), LandscapeOptions(), out=tmp_path)
    rel = 1e-6
    assert result["B1"]["eps"] == pytest.approx(GOLDEN_SLIDING["B1_eps"], rel=rel)
    assert result["B1"]["sigma"] == pytest.approx(GOLDEN_SLIDING["B1_sigma"], rel=rel)
    assert result["sheared"]["samples"]["0.08"]["gamma"] == pytest.approx(GOLDEN_SLIDING["gamma_0.08"], rel=rel)
    assert result["symmetric"]["stable_from_eps"] == pytest.approx(GOLDEN_SLIDING["B2_eps"], rel=rel)
    assert result["symmetric"]["samples"]["0.0502"]["hole_closure_mm"] == pytest.approx(
        GOLDEN_SLIDING["closure_0.0502"], rel=1e-5)


@pytest.mark.slow
def test_bonded_landscape_has_the_same_structure(tmp_path):
    """Bonded BCs (order-3 coarse mesh: on the order-2 one the bonded symmetric
    branch is not yet stable at eps = 0.1): the same three kinds of branch."""
    spec = ModelSpec.default(bc="bonded", order=3, level=1, arc_factor=2)
    result = run_landscape(spec, LandscapeOptions(), out=tmp_path)
    assert result["B1"]["mode"] == "sheared"
    assert result["symmetric"]["stable_from_eps"] is not None
    pos, neg = result["sheared"]["samples"], result["sheared"]["mirror_branch_samples"]
    for key in pos:
        assert neg[key]["gamma"] == pytest.approx(-pos[key]["gamma"], abs=1e-9)


def test_deflation_finds_symmetric_states_off_the_fundamental_path():
    """Deflated Newton from the fundamental state finds other symmetric equilibria
    at fixed compression: each a converged, mirror-symmetric, distinct solution."""
    from fe_surrogate.studies.landscape import deflated_symmetric_states

    model = LatticeModel(COARSE)
    opts = LandscapeOptions()
    tracer = Tracer(model, opts, lambda s: None)
    fundamental, _ = trace_fundamental(tracer)
    u_h = opts.homotopy_eps * model.height
    q_fund = next(p.x for p in fundamental.points("target") if abs(p.lam - u_h) < 1e-9)
    bc = model.boundary(opening="point", opening_mode="load")
    problem = model.problem("u_a", LatticeState({"u_a": u_h}, {"F_n": 0.0}), bc=bc, symmetric=True)
    found = deflated_symmetric_states(problem, q_fund, u_h, tracer.base.newton)
    assert found
    scale = 1e-9 * model.spec.material.mu * model.width
    for q in found:
        assert np.linalg.norm(problem.residual(q, u_h)) < 10 * scale
        assert np.linalg.norm(q - problem.mirror(q)) < 1e-8 * np.linalg.norm(q)
        assert np.linalg.norm(q - q_fund) > 1e-3 * np.linalg.norm(q_fund)
