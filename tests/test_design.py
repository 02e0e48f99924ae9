"""The robot's lattice design: nudges relative to the bonded cusp, landscape checks, saved record.

Default test: the options are checked. Slow tests (CI runs them): one design
on the order-3, level-1 mesh (2.4k DOFs; its symmetric branch folds just above
eps = 0.0502, so the cusp's nudge mode is taken at eps = 0.06, as in
test_cusp); the mirror design (shear_sign = -1) shears the other way; the
default mesh.
"""

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from fe_surrogate.studies.cusp import CuspOptions
from fe_surrogate.studies.design import DESIGN_FORMAT, Design, DesignOptions, load_design, run_design, save_design
from fe_surrogate.fem.mesh import lattice_mesh
from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.studies.nudge import antisymmetric_fraction

HOLE_DIAMETER = 2 * 5.46  # mm
SMALL = ModelSpec.default(bc="bonded", order=3, level=1, arc_factor=2)
# Golden bonded cusp of the small case (run_cusp, mode at eps = 0.06): the sliding one is at -0.1367 mm.
GOLDEN_SMALL_CUSP = {"eta_cusp": 3.65656, "hole_closure_mm": -0.196725, "eps_cusp": 0.0444610}


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("design")
    options = DesignOptions(cusp=CuspOptions(mode_eps=0.06, past_cusp=False, ds=0.2, ds_max=1.5))
    return run_design(SMALL, options, out), out, options


@pytest.mark.slow  # the small-mesh design (bonded cusp and nudged paths) runs (about 95 s on 2 cores)
def test_cusp_is_the_bonded_one(small):
    record, _, _ = small
    cusp = record["cusp"]
    assert cusp["bc"] == "bonded"
    assert cusp["eta_cusp"] == pytest.approx(GOLDEN_SMALL_CUSP["eta_cusp"], rel=2e-5)
    assert cusp["hole_closure_mm"] == pytest.approx(GOLDEN_SMALL_CUSP["hole_closure_mm"], rel=2e-5)
    assert cusp["eps_cusp"] == pytest.approx(GOLDEN_SMALL_CUSP["eps_cusp"], abs=2e-6)


@pytest.mark.slow  # the small-mesh design (bonded cusp and nudged paths) runs (about 95 s on 2 cores)
def test_nudge_amplitudes_are_as_designed(small):
    record, out, options = small
    sym, bias = record["design"]["symmetric_nudge"], record["design"]["bias_nudge"]
    cusp = record["cusp"]
    assert sym["eta"] == pytest.approx(1.25 * cusp["eta_cusp"], rel=1e-14)
    assert sym["closure_mm"] == pytest.approx(1.25 * cusp["hole_closure_mm"], rel=1e-12)
    assert sym["closure_pct"] == pytest.approx(100 * sym["closure_mm"] / HOLE_DIAMETER, rel=1e-12)
    assert bias["eta"] == pytest.approx(0.05 * sym["eta"], rel=1e-14)
    assert abs(bias["closure_mm"]) < 1e-9 * abs(sym["closure_mm"])  # antisymmetric: the hole's height stays
    assert bias["top_edge_shift_mm"] > 0  # oriented for gamma > 0
    design = load_design(out / "robot_design.json")
    mesh = lattice_mesh(SMALL.geometry, SMALL.mesh)
    assert antisymmetric_fraction(mesh, design.nudges[0].field) < 1e-9
    assert antisymmetric_fraction(mesh, design.nudges[1].field) == pytest.approx(1.0, abs=1e-9)
    assert not design.is_mirror_symmetric()


@pytest.mark.slow  # the small-mesh design (bonded cusp and nudged paths) runs (about 95 s on 2 cores)
def test_natural_path_is_symmetric_and_stable(small):
    nat = small[0]["checks"]["natural_path"]
    assert nat["passed"]
    assert nat["critical_points"] == [] and nat["all_stable"]
    assert nat["eps_end"] == pytest.approx(0.1, abs=1e-12) and nat["stop_reason"] == "lam_max"
    assert nat["max_abs_gamma"] < 0.02
    assert nat["hole_closure_end_mm"] < -0.3 * HOLE_DIAMETER  # the polarized mode: the hole squashed


@pytest.mark.slow  # the small-mesh design (bonded cusp and nudged paths) runs (about 95 s on 2 cores)
def test_rests_symmetric_at_eps_rest(small):
    rest = small[0]["checks"]["rest"]
    assert rest["passed"] and rest["n_negative"] == 0 and rest["F_n"] == 0.0
    assert rest["eps"] == pytest.approx(0.06, abs=1e-12)
    assert 0 < rest["gamma"] < 0.005  # the bias leans it slightly the designed way
    assert rest["hole_closure_pct"] < -20


@pytest.mark.slow  # the small-mesh design (bonded cusp and nudged paths) runs (about 95 s on 2 cores)
def test_force_pair_switches_to_the_designed_shear_and_back(small):
    sw = small[0]["checks"]["switching"]
    assert sw["passed"] and small[0]["passed"]
    dc, fc = sw["delta_control"], sw["force_control"]
    assert dc["reaches_designed_shear"] and dc["reversible"] and dc["critical_points_before"] == []
    assert dc["max_designed_gamma"] > 0.1
    nb1, es0, nlp1, ep0 = fc["NB1"], fc["ES0"], fc["NLP1"], fc["EP0"]
    assert nb1["F_bar"] > 0 and es0["F_bar"] == pytest.approx(nb1["F_bar"], rel=1e-12)
    assert es0["gamma"] > 0.05 and es0["delta_mm"] > nb1["delta_mm"]
    assert nlp1["F_bar"] < nb1["F_bar"] and not nlp1["path_end"]
    assert ep0["F_bar"] == pytest.approx(nlp1["F_bar"], rel=1e-12) and abs(ep0["gamma"]) < 0.02
    if fc["bistable_at_rest"]:
        assert fc["ES1"]["gamma"] > 0.05 and fc["ES1"]["F_bar"] == 0.0
    # N/m = 1e3 N/mm; F_bar = F_n/(mu L), mu L = 0.024 MPa x 50.2 mm
    assert nb1["F_n_N_per_m"] / nb1["F_bar"] == pytest.approx(1e3 * 0.024 * 50.2, rel=1e-12)


@pytest.mark.slow  # the small-mesh design (bonded cusp and nudged paths) runs (about 95 s on 2 cores)
def test_outputs_and_round_trip(small):
    record, out, _ = small
    for name in ("robot_design.json", "robot_design.npz", "robot_design.png", "robot_design_shapes.png",
                 "robot_design_cusp/cusp.json"):
        assert (out / name).is_file(), name
    design = load_design(out / "robot_design.npz")
    assert design.spec == SMALL and design.name == "robot_design"
    assert [n.eta for n in design.nudges] == [record["design"]["symmetric_nudge"]["eta"],
                                              record["design"]["bias_nudge"]["eta"]]
    assert design.checks == record["checks"] and design.cusp == record["cusp"]
    base = lattice_mesh(SMALL.geometry, SMALL.mesh)
    expected = base.nodes + sum(n.eta * n.field for n in design.nudges)
    np.testing.assert_array_equal(design.mesh().nodes, expected)
    model = design.model(replace(SMALL, bc="sliding"))  # another BC on the same geometry is fine
    assert model.spec.bc == "sliding" and model.mesh.n_dofs == 2384
    again = out / "again" / "robot_design"
    save_design(design, again)
    copy = load_design(again)
    for a, b in zip(copy.nudges, design.nudges):
        assert a.eta == b.eta and a.mode == b.mode
        np.testing.assert_array_equal(a.field, b.field)


@pytest.mark.slow  # the small-mesh design (bonded cusp and nudged paths) runs (about 95 s on 2 cores)
def test_corrupt_or_foreign_files_are_refused(small, tmp_path):
    _, out, _ = small
    for suffix in (".json", ".npz"):
        shutil.copy(out / f"robot_design{suffix}", tmp_path / f"d{suffix}")
    with pytest.raises(ValueError, match="no such design file"):
        load_design(tmp_path / "missing.json")
    header = json.loads((tmp_path / "d.json").read_text())
    # a cusp record is JSON but not a design
    shutil.copy(out / "robot_design_cusp" / "cusp.json", tmp_path / "c.json")
    shutil.copy(tmp_path / "d.npz", tmp_path / "c.npz")
    with pytest.raises(ValueError, match="not a lattice design"):
        load_design(tmp_path / "c")
    (tmp_path / "c.json").write_text("{truncated")
    with pytest.raises(ValueError, match="invalid JSON"):
        load_design(tmp_path / "c")
    (tmp_path / "d.json").write_text(json.dumps({**header, "version": 99}))
    with pytest.raises(ValueError, match="version 99"):
        load_design(tmp_path / "d")
    (tmp_path / "d.json").write_text(json.dumps(header))
    raw = bytearray((tmp_path / "d.npz").read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    (tmp_path / "d.npz").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="SHA-256"):
        load_design(tmp_path / "d")
    design = load_design(out / "robot_design")
    with pytest.raises(ValueError, match="lives on geometry"):
        design.model(ModelSpec.default(bc="bonded", order=3, level=2, arc_factor=2))


def test_options_are_checked():
    for bad in (dict(cusp_factor=1.0), dict(bias_fraction=-0.1), dict(shear_sign=0), dict(eps_rest=0.12),
                dict(symmetric_gamma_max=0.1, sheared_gamma_min=0.05), dict(name="robot design")):
        with pytest.raises(ValueError):
            DesignOptions(**bad)
    with pytest.raises(ValueError, match="shape"):
        Design("d", SMALL, (), np.zeros((3, 3)))


@pytest.mark.slow
def test_mirror_design_shears_the_other_way(small, tmp_path):
    _, out, options = small
    record = run_design(SMALL, replace(options, shear_sign=-1, cusp_from=str(out / "robot_design_cusp")), tmp_path)
    assert record["passed"]
    assert record["checks"]["rest"]["gamma"] < 0
    assert record["checks"]["switching"]["force_control"]["ES0"]["gamma"] < -0.05
    assert record["design"]["bias_nudge"]["top_edge_shift_mm"] < 0


@pytest.mark.slow
def test_default_mesh_design(tmp_path):
    record = run_design(ModelSpec.default(bc="bonded"), DesignOptions(), tmp_path)
    assert record["passed"]
    assert record["checks"]["switching"]["force_control"]["ES0"]["gamma"] > 0.05
