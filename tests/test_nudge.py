"""Passive modal nudging: the Nudge record, nudged geometries and the two-parameter lattice.

FE parts on the small order-2, level-1 mesh (1.1k DOFs).
"""

import json

import numpy as np
import pytest

from fe_surrogate.fem.assembly import Assembler
from fe_surrogate.fem.bcs import point_opening
from fe_surrogate.continuation import continuation
from fe_surrogate.studies.landscape import LandscapeOptions, Tracer, first_critical_point, trace_fundamental
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.fem.model import LatticeModel, ModelSpec
from fe_surrogate.studies.nudge import Nudge, NudgeFamily, antisymmetric_fraction, field_from_states, nudged_mesh


@pytest.fixture(scope="module")
def model():
    return LatticeModel(ModelSpec.default(order=2, level=1, arc_factor=2))


@pytest.fixture(scope="module")
def baseline(model):
    """Fundamental path to eps = 0.06 (B1 on it) on the small mesh."""
    opts = LandscapeOptions(eps_max=0.06, homotopy_eps=0.06, sheared_samples=(0.03,), symmetric_samples=(0.03,))
    tracer = Tracer(model, opts, lambda s: None)
    fundamental, problem = trace_fundamental(tracer)
    return fundamental, problem, tracer


def fields(model, baseline):
    """(symmetric equilibrium at eps = 0.03, B1 mode) as nodal fields (2N,)."""
    fundamental, problem, _ = baseline
    (p,) = [q for q in fundamental.points("target") if abs(q.lam - 0.03 * model.height) < 1e-9]
    b1 = first_critical_point(fundamental)
    return problem.displacement(p.x, p.lam), problem.space.T @ b1.null_vector


def test_nudge_record_normalises_and_reports_the_hole_closure(model, baseline, tmp_path):
    u_sym, _ = fields(model, baseline)
    nudge = Nudge.from_displacement("fundamental", u_sym, model.mesh, eta=2.0, source_eps=0.03)
    assert np.linalg.norm(nudge.field) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(nudge.field.ravel() * np.linalg.norm(u_sym), u_sym, rtol=0, atol=1e-12)
    # closure = eta * (u_bar_y(top) - u_bar_y(bottom)) of the central hole; % of 2r = 10.92 mm
    expected = 2.0 * point_opening(model.mesh).value(u_sym) / np.linalg.norm(u_sym)
    assert nudge.closure_mm == pytest.approx(expected, rel=1e-12)
    assert nudge.closure_mm < 0  # a compressed lattice squashes the central hole
    assert nudge.closure_pct == pytest.approx(100 * expected / (2 * 5.46), rel=1e-12)
    assert nudge.with_closure(-0.1).closure_mm == pytest.approx(-0.1, rel=1e-12)
    # moving the nodes by the nudge changes the hole's height by closure_mm
    moved = nudge.apply(model.mesh)
    top, bottom = point_opening(model.mesh).top_node, point_opening(model.mesh).bottom_node
    height = lambda m: m.nodes[top, 1] - m.nodes[bottom, 1]  # noqa: E731
    assert height(moved) - height(model.mesh) == pytest.approx(nudge.closure_mm, rel=1e-12)
    nudge.save(tmp_path / "nudge")
    back = Nudge.load(tmp_path / "nudge")
    assert back.summary() == nudge.summary()
    np.testing.assert_array_equal(back.field, nudge.field)
    summary = json.loads((tmp_path / "nudge.json").read_text())
    assert summary["mesh"]["dofs"] == model.mesh.n_dofs and summary["eta_unit"] == "mm"


def test_bad_nudges_are_rejected(model):
    with pytest.raises(ValueError, match="DOFs"):
        Nudge.from_displacement("x", np.ones(10), model.mesh)
    with pytest.raises(ValueError, match="zero"):
        Nudge.from_displacement("x", np.zeros(model.mesh.n_dofs), model.mesh)
    with pytest.raises(ValueError, match="unit norm"):
        Nudge("x", None, 1.0, {}, -0.01, 10.92, np.ones((4, 2)))
    other = Nudge("x", None, 1.0, {}, -0.01, 10.92, np.full((4, 2), np.sqrt(1 / 8)))
    with pytest.raises(ValueError, match="another mesh"):
        other.apply(model.mesh)


def test_symmetric_nudge_keeps_the_mirror_symmetry_and_a_sheared_one_breaks_it(model, baseline):
    u_sym, u_b1 = fields(model, baseline)
    sym = Nudge.from_displacement("fundamental", u_sym, model.mesh, eta=5.0)
    shear = Nudge.from_displacement("B1_mode", u_b1, model.mesh, eta=5.0)
    assert antisymmetric_fraction(model.mesh, sym.field) < 1e-12
    assert antisymmetric_fraction(model.mesh, shear.field) > 1 - 1e-9
    sym.apply(model.mesh).mirror_nodes()  # raises if the nudged node cloud is not mirror symmetric
    with pytest.raises(ValueError, match="not mirror symmetric"):
        shear.apply(model.mesh).mirror_nodes()
    with pytest.raises(ValueError, match="not mirror-symmetric"):
        NudgeFamily(model, shear.field).mirror  # noqa: B018
    combined = nudged_mesh(model.mesh, [sym, shear])
    np.testing.assert_allclose(combined.nodes, model.mesh.nodes + sym.displacement() + shear.displacement(),
                               rtol=0, atol=1e-12)


def test_a_sheared_nudge_biases_the_lattice_to_one_side(model, baseline):
    """Compressed to eps = 0.06 the B1-mode-nudged lattice shears the way of the nudge, stably,
    without a bifurcation (the pitchfork is unfolded); the baseline stays unsheared."""
    fundamental, _, tracer = baseline
    b1_eps = first_critical_point(fundamental).lam / model.height
    _, u_b1 = fields(model, baseline)
    mode = Nudge.from_displacement("B1_mode", u_b1, model.mesh)
    mode_shear = u_b1[model.boundary().u_s_dof]
    family = NudgeFamily(model, mode.field)
    options = tracer.options_for(lam_max=0.06 * model.height, targets=())
    gammas = {}
    for eta in (-1.0, 1.0):
        problem = family.problem_at(eta)
        branch = continuation(problem, model.zero_state(), 0.0, options)
        assert branch.stop_reason == "lam_max"
        assert not branch.points("bp") and np.all(branch.n_negative == 0)
        gammas[eta] = branch.monitor["gamma"][-1]
    assert np.sign(gammas[1.0]) == np.sign(mode_shear) == -np.sign(gammas[-1.0])
    assert min(abs(g) for g in gammas.values()) > 0.02
    assert gammas[1.0] == pytest.approx(-gammas[-1.0], rel=1e-6)  # mirror images
    assert b1_eps < 0.06


def test_family_matches_a_model_built_on_the_nudged_mesh(model, baseline):
    u_sym, _ = fields(model, baseline)
    nudge = Nudge.from_displacement("fundamental", u_sym, model.mesh, eta=3.0)
    family = NudgeFamily(model, nudge.field)
    fresh = LatticeModel(model.spec, mesh=nudge.apply(model.mesh))
    problem = fresh.problem("u_a", LatticeState({"u_a": 0.0}))
    q = 0.002 * np.random.default_rng(0).standard_normal(model.zero_state().size)
    R1, J1, Rl1 = family.linearize(q, 1.0, 3.0)
    R2, J2, Rl2 = problem.linearize(q, 1.0)
    scale = abs(J2).max()
    assert abs(J1 - J2).max() <= 1e-13 * scale
    np.testing.assert_allclose(R1, R2, rtol=0, atol=1e-13 * np.abs(R2).max())
    np.testing.assert_allclose(Rl1, Rl2, rtol=0, atol=1e-13 * np.abs(Rl2).max())
    assert family.problem_at(3.0).assembler.nnz == Assembler(fresh.mesh, model.spec.material).nnz
    with pytest.raises(ValueError, match="same elements"):
        model.assembler.with_mesh(LatticeModel(ModelSpec.default(order=2, level=2, arc_factor=2)).mesh)


def test_field_from_states(tmp_path):
    np.savez(tmp_path / "states.npz", **{"symmetric@eps=0.0502": np.arange(4.0)})
    np.testing.assert_array_equal(field_from_states(tmp_path / "states.npz"), np.arange(4.0))
    with pytest.raises(KeyError, match="available"):
        field_from_states(tmp_path / "states.npz", "nope")
