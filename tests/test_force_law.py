"""Evaluator, outside extension, file format and compiled kernel of the reduced force law."""

import dataclasses
import json
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from fe_surrogate.law import force_law
from fe_surrogate.law.fit import fit
from fe_surrogate.law.force_law import Domain, ForceLaw, ForceLawFormatError, OutOfDomainWarning
from test_force_fit import HI, LO, box_options, make_samples, uniform_states

REPO = Path(__file__).resolve().parent.parent
WIDTH = HI - LO


@pytest.fixture(scope="module")
def spline_law():
    return fit(make_samples(4000, 1), box_options(n_intervals=(5, 6, 4)), metadata={"design": "synthetic"})


@pytest.fixture(scope="module")
def asym_law():
    return fit(make_samples(4000, 2, skew=0.3), box_options(n_intervals=(4, 5, 3), symmetric_in_gamma=False))


@pytest.fixture(scope="module")
def poly_law():
    return fit(make_samples(3000, 3), box_options(family="poly", degree=5))


@pytest.fixture(params=["spline_law", "asym_law", "poly_law"])
def law(request):
    return request.getfixturevalue(request.param)


def fresh(law):
    """An equal law that has not warned yet."""
    return ForceLaw.from_json(law.to_json())


def value_and_grad(law, x):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        v = law.evaluate(x[:, 0], x[:, 1], x[:, 2])
    return v.w, np.stack(v[1:4], axis=1)


def fd_gradient(f, x, h):
    """Central differences of f (n,) -> (n, ...) along each axis: (n, 3, ...)."""
    cols = []
    for a in range(3):
        step = np.zeros(3)
        step[a] = h[a]
        cols.append((f(x + step) - f(x - step)) / (2 * h[a]))
    return np.stack(cols, axis=1)


def outside_states(n, seed, margin=0.3):
    x = uniform_states(n, seed, lo=LO - margin * WIDTH, hi=HI + margin * WIDTH)
    return x[np.any((x < LO) | (x > HI), axis=1)]


# --------------------------------------------------------------------------- derivatives


@pytest.mark.parametrize("where", ["inside", "outside"])
def test_gradient_is_the_derivative_of_w(law, where):
    x = uniform_states(200, 30, lo=LO + 0.01 * WIDTH, hi=HI - 0.01 * WIDTH) if where == "inside" \
        else outside_states(400, 31)
    w, grad = value_and_grad(law, x)
    fd = fd_gradient(lambda y: value_and_grad(law, y)[0], x, 1e-6 * WIDTH)
    assert np.max(np.abs(fd - grad)) < 1e-7 * np.abs(grad).max()


@pytest.mark.parametrize("where", ["inside", "outside"])
def test_hessian_is_the_derivative_of_the_gradient(law, where):
    x = uniform_states(200, 32, lo=LO + 0.01 * WIDTH, hi=HI - 0.01 * WIDTH) if where == "inside" \
        else outside_states(400, 33)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        hess = law.hessian(x[:, 0], x[:, 1], x[:, 2])
    fd = fd_gradient(lambda y: value_and_grad(law, y)[1], x, 1e-6 * WIDTH)  # fd[n, i, j] = d grad_j / dx_i
    assert np.max(np.abs(fd - hess)) < 1e-6 * np.abs(hess).max()
    assert np.array_equal(hess, np.swapaxes(hess, -1, -2))


@pytest.mark.parametrize("name", ["spline_law", "asym_law"])
def test_spline_is_c2_across_knots(request, name):
    law = request.getfixturevalue(name)
    rng = np.random.default_rng(34)
    for axis in range(3):
        knots = law.basis.knots(axis)[1:-1]
        x = LO + WIDTH * rng.random((len(knots), 3))
        x[:, axis] = knots
        delta = np.zeros(3)
        delta[axis] = 1e-9 * law.basis.spacing[axis]
        below, above = law.hessian(*(x - delta).T), law.hessian(*(x + delta).T)
        assert np.max(np.abs(below - above)) < 1e-6 * np.abs(below).max(), axis
        # the two sides lie on different spans, so this compares two different cubic pieces
        span = lambda y: np.floor((y[:, axis] - law.basis.origin[axis]) / law.basis.spacing[axis])
        assert np.all(span(x + delta) - span(x - delta) == 1)


def test_scalar_fast_path_equals_vectorised_path(spline_law):
    x = uniform_states(50, 35)
    vec = spline_law.evaluate(*x.T)
    for n, state in enumerate(x):
        one = spline_law.evaluate(*map(float, state))
        assert isinstance(one.w, float) and isinstance(one.outside, bool)
        for a, b in zip(one[:4], vec[:4]):
            assert abs(a - b[n]) <= 1e-15 * max(1.0, abs(b).max())


def test_broadcasting_and_scalar_outputs(spline_law):
    v = spline_law.evaluate(np.array([[0.01], [0.05]]), np.array([-0.1, 0.0, 0.1]), 0.02)
    assert all(np.shape(part) == (2, 3) for part in v)
    assert v.outside.dtype == bool
    assert spline_law.hessian(np.array([[0.01], [0.05]]), np.array([-0.1, 0.0, 0.1]), 0.02).shape == (2, 3, 3, 3)
    s = spline_law.evaluate(np.float64(0.05), np.array(0.0), 0.02)
    assert all(isinstance(part, float) for part in s[:4]) and s.outside is False
    assert s.w == v.w[1, 1] and spline_law.hessian(0.05, 0.0, 0.02).shape == (3, 3)


def test_non_finite_input_raises(law):
    for bad in [(np.nan, 0.0, 0.0), (0.0, np.inf, 0.0), (np.zeros(3), 0.0, np.array([0.0, np.nan, 0.0]))]:
        with pytest.raises(ValueError, match="non-finite"):
            law.evaluate(*bad)
        with pytest.raises(ValueError, match="non-finite"):
            law.hessian(*bad)


# --------------------------------------------------------------------------- outside the domain


def test_single_axis_exit_is_the_documented_extension(spline_law):
    law, k = spline_law, np.array(spline_law.outside_stiffness)
    p = np.array([HI[0], 0.1, 0.05])
    dist = 0.03
    length = force_law.SATURATION_FRACTION * WIDTH[0]
    phi, dphi = length * np.tanh(dist / length), 1.0 - np.tanh(dist / length) ** 2
    psi = 0.5 * dist**2 - length**2 * np.log(np.cosh(dist / length))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        out = law.evaluate(p[0] + dist, p[1], p[2])
        hess_out = law.hessian(p[0] + dist, p[1], p[2])
    at_p, hess_p = law.evaluate(*p), law.hessian(*p)
    assert out.outside and not at_p.outside
    assert out.w == pytest.approx(at_p.w + at_p.dw_deps * phi + k[0] * psi, rel=1e-13)
    expected = [at_p.dw_deps * dphi + k[0] * (dist - phi), at_p.dw_dgamma + hess_p[0, 1] * phi,
                at_p.dw_ddelta_bar + hess_p[0, 2] * phi]
    np.testing.assert_allclose(out[1:4], expected, rtol=1e-12)
    ddphi = -2.0 * np.tanh(dist / length) * dphi / length
    assert hess_out[0, 0] == pytest.approx(at_p.dw_deps * ddphi + k[0] * np.tanh(dist / length) ** 2, rel=1e-12)


def test_spring_stiffness_rises_from_zero_at_the_face_to_k(spline_law):
    """The spring's stiffness k_i tanh^2(d / l_i): no jump to k_i at the face, k_i far out (module docstring)."""
    k, length = np.array(spline_law.outside_stiffness), force_law.SATURATION_FRACTION * WIDTH
    p = np.array([0.5 * (LO[0] + HI[0]), 0.1, HI[2]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        near, far = (spline_law.hessian(*(p + [0.0, 0.0, dist]))[2, 2] for dist in (1e-9, 100.0 * length[2]))
    assert abs(near) < 1e-6 * k[2]
    assert far == pytest.approx(k[2], rel=1e-9)


@pytest.mark.parametrize("name", ["spline_law", "poly_law"])
def test_extension_is_c1_at_the_box_and_between_outside_regions(request, name):
    law = request.getfixturevalue(name)
    rng = np.random.default_rng(36)
    eta = 1e-10
    for axis in range(3):
        for face, sign in ((LO, -1.0), (HI, 1.0)):
            # across the box face, and across a face plane while already outside in another axis
            other = (axis + 1) % 3
            for shift in (0.0, 0.05 * WIDTH[other]):
                x = LO + WIDTH * rng.random((20, 3))
                x[:, axis] = face[axis]
                x[:, other] = HI[other] + shift if shift else x[:, other]
                step = np.zeros(3)
                step[axis] = sign * eta * WIDTH[axis]
                (w_in, g_in), (w_out, g_out) = value_and_grad(law, x - step), value_and_grad(law, x + step)
                assert np.max(np.abs(w_out - w_in)) < 1e-9 * np.abs(w_in).max()
                assert np.max(np.abs(g_out - g_in)) < 1e-7 * np.abs(g_in).max()


def test_extension_forces_are_a_bounded_term_plus_the_restoring_spring(spline_law):
    k = np.array(spline_law.outside_stiffness)
    # corner region (all three axes crossed), where an unsaturated multilinear extension grows fastest
    direction = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    bounded = []
    for t in (1.0, 10.0, 100.0, 1000.0):
        x = HI * 0.5 + t * direction
        w, g = value_and_grad(spline_law, x[None])
        d = x - np.clip(x, LO, HI)
        bounded.append(np.linalg.norm(g[0] - k * d))  # the Taylor terms and k phi(d), |phi| <= l
        assert w[0] > 0.5 * (k * d) @ d - k @ (force_law.SATURATION_FRACTION * WIDTH * np.abs(d)) - 1.0
    assert max(bounded) < 2 * bounded[0] and max(bounded) < 10 * np.abs(value_and_grad(spline_law, LO[None])[1]).max()


def test_outside_is_flagged_and_warns_once(spline_law):
    law = fresh(spline_law)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        inside = law.evaluate(*uniform_states(100, 37).T)
        assert not inside.outside.any() and not record
        out = law.evaluate(np.array([0.0, HI[0] + 0.01]), 0.0, 0.0)
        law.evaluate(LO[0] - 0.01, 0.0, 0.0)
        law.hessian(0.0, HI[1] + 0.1, 0.0)
    assert out.outside.tolist() == [False, True]
    assert [r.category for r in record] == [OutOfDomainWarning]
    assert "outside its validity domain" in str(record[0].message)


def test_empty_occupancy_cell_is_flagged_but_evaluated_as_the_spline(spline_law):
    occupancy = np.ones((4, 4, 4), bool)
    occupancy[3, 2, 1] = False  # eps in the top quarter, gamma in [0, 0.125), delta_bar in [-0.15, 0)
    holed = dataclasses.replace(spline_law, domain=Domain(spline_law.domain.lo, spline_law.domain.hi, occupancy))
    state = (LO[0] + 0.9 * WIDTH[0], 0.06, -0.07)
    with pytest.warns(OutOfDomainWarning):
        v = holed.evaluate(*state)
    vec = holed.evaluate(*(np.array([s, s]) for s in state))
    ref = spline_law.evaluate(*state)
    assert v.outside and vec.outside.all() and not ref.outside
    assert v[:4] == ref[:4] and vec.w[0] == pytest.approx(ref.w, rel=1e-15)
    assert not holed.evaluate(LO[0] + 0.9 * WIDTH[0], -0.06, -0.07).outside


# --------------------------------------------------------------------------- file format


def test_file_round_trip_is_exact(law, tmp_path):
    path = law.save(tmp_path / "law.json")
    back = ForceLaw.load(path)
    assert back.family == law.family and back.symmetric_in_gamma == law.symmetric_in_gamma
    assert np.array_equal(back.coefficients, law.coefficients) and back.metadata == law.metadata
    assert back.domain.lo == law.domain.lo and back.domain.hi == law.domain.hi
    assert np.array_equal(back.domain.occupancy, law.domain.occupancy)
    assert back.outside_stiffness == law.outside_stiffness and back.basis.to_json() == law.basis.to_json()
    x = np.concatenate([uniform_states(100, 38), outside_states(100, 39)])
    for a, b in zip(value_and_grad(back, x), value_and_grad(law, x)):
        assert np.array_equal(a, b)
    assert json.loads(path.read_text())["format"] == "crawler-force-law"


def _edited(tmp_path, law, edit, name):
    data = law.to_json()
    edit(data)
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_bad_files_raise_format_errors_naming_the_file(spline_law, tmp_path):
    good = spline_law.save(tmp_path / "good.json")
    text = good.read_text()
    cases = {
        "garbage.json": b"\x89PNG\r\n\x1a\n\x00\xff",
        "truncated.json": text[: len(text) // 2].encode(),
        "foreign.json": json.dumps({"format": "geojson", "version": 1}).encode(),
        "list.json": b"[1, 2, 3]",
    }
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
    edits = {
        "version2.json": lambda d: d.update(version=2),
        "nodomain.json": lambda d: d.pop("domain"),
        "count.json": lambda d: d["coefficients"]["values"].pop(),
        "nan.json": lambda d: d["coefficients"]["values"].__setitem__(0, float("nan")),
        "family.json": lambda d: d.update(family="rbf"),
        "asymmetric.json": lambda d: d["coefficients"]["values"].__setitem__(0, 1.0),
        "occupancy.json": lambda d: d["domain"]["occupancy"]["cells"].pop(),
    }
    for name, edit in edits.items():
        _edited(tmp_path, spline_law, edit, name)
    for name in [*cases, *edits]:
        with pytest.raises(ForceLawFormatError, match=re.escape(name)) as info:
            ForceLaw.load(tmp_path / name)
        if name == "version2.json":
            assert "supports version 1" in str(info.value)
        if name == "foreign.json":
            assert "not a crawler force-law file" in str(info.value)
    assert issubclass(ForceLawFormatError, ValueError)


def test_named_laws_resolve_to_assets(spline_law, tmp_path, monkeypatch):
    monkeypatch.setattr(force_law, "ASSETS_DIR", tmp_path)
    with pytest.raises(FileNotFoundError, match="fe_surrogate fit --design baseline"):
        ForceLaw.load("baseline")
    spline_law.save(tmp_path / "force_law_robot.json")
    assert np.array_equal(ForceLaw.load("robot").coefficients, spline_law.coefficients)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ForceLaw.load(tmp_path / "missing.json")
    assert force_law.ASSETS_DIR != REPO / "assets"  # monkeypatched; the real default:
    monkeypatch.undo()
    assert force_law.ASSETS_DIR == REPO / "assets"


def test_construction_is_validated_and_the_law_immutable(spline_law):
    basis, coef, domain = spline_law.basis, spline_law.coefficients, spline_law.domain
    with pytest.raises(ValueError, match="shape"):
        ForceLaw(basis, coef[:-1], domain, True, (1.0, 1.0, 1.0))
    bad = coef.copy()
    bad[0, 0, 0] = np.inf
    with pytest.raises(ValueError, match="finite"):
        ForceLaw(basis, bad, domain, True, (1.0, 1.0, 1.0))
    bad[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match="symmetric"):
        ForceLaw(basis, bad, domain, True, (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="support"):
        ForceLaw(basis, coef, Domain(LO, HI + 0.1), True, (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="positive"):
        ForceLaw(basis, coef, domain, True, (1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="JSON"):
        ForceLaw(basis, coef, domain, True, (1.0, 1.0, 1.0), {"bad": object()})
    with pytest.raises(ValueError):
        spline_law.coefficients[0, 0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        spline_law.symmetric_in_gamma = False


# --------------------------------------------------------------------------- robot-side contract

_BLOCKER = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split('.')[0] in ('scipy', 'numba') or (
                name.startswith('fe_surrogate.') and name not in ('fe_surrogate.law', 'fe_surrogate.law.basis', 'fe_surrogate.law.force_law')):
            raise ImportError('blocked import of ' + name)
sys.meta_path.insert(0, Block())
"""


def _run_blocked(code, tmp_path):
    script = tmp_path / "blocked.py"
    script.write_text(_BLOCKER + code)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, env=env,
                          timeout=60)


def test_force_law_imports_and_evaluates_without_scipy(spline_law, tmp_path):
    path = spline_law.save(tmp_path / "law.json")
    result = _run_blocked(
        "from fe_surrogate.law.force_law import ForceLaw\n"
        f"v = ForceLaw.load({str(path)!r}).evaluate(0.05, 0.1, 0.02)\n"
        "print(repr(v.w))\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'numba', 'fe_surrogate')))\n",
        tmp_path)
    assert result.returncode == 0, result.stderr
    w, modules = result.stdout.strip().splitlines()
    assert float(w) == spline_law.evaluate(0.05, 0.1, 0.02).w
    assert modules == "['fe_surrogate', 'fe_surrogate.law', 'fe_surrogate.law.basis', 'fe_surrogate.law.force_law']"
    blocked = _run_blocked("import scipy.sparse\n", tmp_path)  # the blocker does block
    assert blocked.returncode != 0 and "blocked import of scipy" in blocked.stderr


@pytest.mark.parametrize("name", ["spline_law", "asym_law"])
def test_numba_kernel_matches_evaluate(request, name):
    """The compiled kernel: w and gradient as `evaluate`, and with JET_SIZE outputs the Hessian as
    `hessian` (inside, outside and across the box's faces and corners)."""
    from fe_surrogate.law.kernel import JET_SIZE, make_kernel
    law = request.getfixturevalue(name)
    occupancy = np.ones((3, 4, 5), bool)
    occupancy[1, 2, 3] = occupancy[2, 0, 0] = False
    law = dataclasses.replace(law, domain=Domain(law.domain.lo, law.domain.hi, occupancy))
    kernel = make_kernel(law)
    x = uniform_states(3000, 40, lo=LO - 0.2 * WIDTH, hi=HI + 0.2 * WIDTH)
    x[:5] = [LO, HI, [0, 0, 0], [HI[0], 0, LO[2]], [0.05, HI[1], 0]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        v = law.evaluate(*x.T)
        hess = law.hessian(*x.T)[:, [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
    ref = np.stack(v[:4], axis=1)
    got, flags = np.empty_like(ref), np.empty(len(x), bool)
    jet = np.empty((len(x), JET_SIZE))
    for n, state in enumerate(x):
        flags[n] = kernel(state[0], state[1], state[2], got[n])
        assert kernel(state[0], state[1], state[2], jet[n]) == flags[n]
    assert np.max(np.abs(got - ref)) < 1e-12 * np.abs(ref).max()
    assert np.array_equal(jet[:, :4], got)  # the fused pass adds the Hessian, the gradient unchanged
    assert np.max(np.abs(jet[:, 4:] - hess)) < 1e-12 * np.abs(hess).max()
    assert np.array_equal(flags, v.outside) and 0 < flags.mean() < 1
    with pytest.raises(ValueError, match="non-finite"):
        kernel(np.nan, 0.0, 0.0, got[0])


def test_kernel_needs_the_spline_family(poly_law):
    from fe_surrogate.law.kernel import make_kernel
    with pytest.raises(ValueError, match="bspline3"):
        make_kernel(poly_law)
