"""Stress tests of the reduced force law (issue 7): evaluation far outside its domain, at the
box boundary and at NaN, through `ForceLaw` and its numba kernel; and damaged files
(truncated anywhere, bit flips, type confusion, absurd nesting) beyond the cases in
test_force_law.py. Every bad file must give a ForceLawFormatError naming the file;
every finite state a finite, flagged result or a clear ValueError."""

import json
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fe_surrogate.law.force_law import (
    SATURATION_FRACTION,
    BSpline3Basis,
    Domain,
    ForceLaw,
    ForceLawFormatError,
    OutOfDomainWarning,
)
from fe_surrogate.law.kernel import make_kernel

LO, HI = (0.0, -0.3, -0.5), (0.1, 0.3, 0.5)
STIFFNESS = (1.0, 2.0, 3.0)


@pytest.fixture(scope="module")
def law():
    """A random (not fitted) bspline3 law: its values are arbitrary but its evaluation contract is not."""
    basis = BSpline3Basis(LO, (0.05, 0.1, 0.25), (2, 6, 4))
    coefficients = np.random.default_rng(7).normal(size=basis.coefficient_shape)
    return ForceLaw(basis, coefficients, Domain(LO, HI), False, STIFFNESS, {"design": "stress"})


@pytest.fixture(scope="module")
def kernel(law):
    return make_kernel(law)


def _quiet(law, *x):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        return law.evaluate(*x)


# --------------------------------------------------------------------------- evaluation


@pytest.mark.parametrize("distance", [1e3, 1e50, 1e100])
def test_far_outside_is_flagged_finite_and_dominated_by_the_restoring_spring(law, kernel, distance):
    """|d| up to 1e100 box widths: finite, flagged, gradient = bounded term + k (d - phi(d)) (module docstring)."""
    direction = np.array([1.0, -2.0, 0.5]) / math.sqrt(5.25)
    x = 0.5 * (np.array(LO) + np.array(HI)) + distance * direction
    v = _quiet(law, *x)
    d = x - np.clip(x, LO, HI)
    assert v.outside is True and all(math.isfinite(c) for c in v[:4])
    spring = np.array(STIFFNESS) * d
    bounded = np.array(v[1:4]) - spring
    assert np.abs(bounded).max() < 1e3  # the saturated Taylor terms: O(|coefficients| / spacing)
    length = SATURATION_FRACTION * (np.array(HI) - np.array(LO))
    assert v.w == pytest.approx(np.array(STIFFNESS) @ (0.5 * d * d - length * np.abs(d)), rel=1e-6)
    out = np.zeros(4)
    assert kernel(*x, out) and np.allclose(out, v[:4], rtol=1e-12, atol=1e-9)


def test_overflowing_extension_raises_clearly_and_the_kernel_reports_non_finite(law, kernel):
    """Beyond ~1e150 box widths the spring energy (~ k d^2 / 2) overflows float64: a clear error, no silent inf."""
    for x in [(1e200, 0.0, 0.0), (0.0, -1e300, 0.0), (0.05, 0.0, 1.7e308)]:
        with pytest.raises(ValueError, match="overflows"):
            _quiet(law, *x)
        with pytest.raises(ValueError, match="overflows"):
            _quiet(law, np.array([0.05, x[0]]), np.array([0.0, x[1]]), np.array([0.0, x[2]]))
        out = np.zeros(4)
        kernel(*x, out)
        assert not np.isfinite(out).all()  # the crawler callback counts and skips these (tested in the env stress tests)


def test_hessian_far_outside_is_finite_with_the_spring_on_the_diagonal(law):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        hess = law.hessian(1e6, 0.0, 0.0)
        with pytest.raises(ValueError, match="non-finite"):
            law.hessian(np.nan, 0.0, 0.0)
    assert np.isfinite(hess).all() and hess[0, 0] == pytest.approx(STIFFNESS[0], rel=1e-9)


def test_boundary_states_are_inside_and_continuous(law, kernel):
    """Every corner and face centre of the closed box is inside; one ulp out is flagged, same value."""
    lo, hi = np.array(LO), np.array(HI)
    corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T
    centres = np.array([np.where(np.arange(3) == a, face[a], 0.5 * (lo + hi)) for a in range(3) for face in (lo, hi)])
    out = np.zeros(4)
    for x in np.concatenate([corners, centres]):
        inside = law.evaluate(*x.tolist())
        assert inside.outside is False and kernel(*x, out) == 0
        np.testing.assert_allclose(out, inside[:4], rtol=1e-12, atol=1e-12)
        beyond = np.where(x == hi, np.nextafter(hi, np.inf), np.where(x == lo, np.nextafter(lo, -np.inf), x))
        past = _quiet(law, *beyond.tolist())
        assert past.outside is True
        np.testing.assert_allclose(past[:4], inside[:4], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_kernel_rejects_non_finite_states(kernel, bad):
    out = np.zeros(4)
    for x in [(bad, 0.0, 0.0), (0.0, bad, 0.0), (0.0, 0.0, bad)]:
        with pytest.raises(ValueError, match="non-finite"):
            kernel(*x, out)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.tuples(*[st.floats(-1e120, 1e120, allow_nan=False)] * 3))
def test_any_finite_state_gives_a_finite_flagged_result_matching_the_kernel(law, kernel, x):
    v = _quiet(law, *x)
    inside = all(lo <= c <= hi for c, lo, hi in zip(x, LO, HI))
    assert v.outside is (not inside) and all(math.isfinite(c) for c in v[:4])
    out = np.zeros(4)
    assert bool(kernel(*x, out)) is v.outside
    np.testing.assert_allclose(out, v[:4], rtol=1e-10, atol=1e-10 * (1.0 + abs(v.w)))


# --------------------------------------------------------------------------- damaged files


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0, exclude_max=True))
def test_truncated_anywhere_is_a_format_error_naming_the_file(law, tmp_path_factory, cut):
    text = json.dumps(law.to_json(), indent=1)
    path = tmp_path_factory.mktemp("cut") / "cut_law.json"
    path.write_text(text[: int(cut * len(text))])
    with pytest.raises(ForceLawFormatError, match="cut_law.json"):
        ForceLaw.load(path)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(position=st.floats(0.0, 1.0, exclude_max=True), byte=st.integers(0, 255))
def test_a_changed_byte_gives_a_format_error_or_a_valid_law(law, tmp_path_factory, position, byte):
    """One corrupted byte anywhere: either a clear format error or a law that passes every check
    (e.g. a changed digit of a coefficient), never another exception or an unchecked law."""
    raw = bytearray(json.dumps(law.to_json(), indent=1).encode())
    raw[int(position * len(raw))] = byte
    path = tmp_path_factory.mktemp("flip") / "flipped.json"
    path.write_bytes(bytes(raw))
    try:
        loaded = ForceLaw.load(path)
    except ForceLawFormatError as exc:
        assert "flipped.json" in str(exc)
        return
    assert loaded.coefficients.shape == law.coefficients.shape and np.isfinite(loaded.coefficients).all()


def _edit(law, edit):
    data = law.to_json()
    edit(data)
    return data


@pytest.mark.parametrize("name, edit", [
    ("version true", lambda d: d.update(version=True)),  # True == 1 in Python
    ("version string", lambda d: d.update(version="1")),
    ("version float", lambda d: d.update(version=1.0)),
    ("version negative", lambda d: d.update(version=-1)),
    ("fractional n_intervals", lambda d: d["basis"].update(n_intervals=[2.5, 6, 4])),
    ("string spacing", lambda d: d["basis"].update(spacing=[0.05, 0.1, "0.25"])),
    ("bool origin", lambda d: d["basis"].update(origin=[False, -0.3, -0.5])),
    ("huge n_intervals", lambda d: d["basis"].update(n_intervals=[2, 6, 10**9])),
    ("negative shape", lambda d: d["coefficients"].update(shape=[-5, -9, -7])),
    ("ragged values", lambda d: d["coefficients"].update(values=[[1.0, 2.0], [3.0]])),
    ("string values", lambda d: d["coefficients"].update(values=["a"] * 315)),
    ("coefficients null", lambda d: d.update(coefficients=None)),
    ("domain list", lambda d: d.update(domain=[])),
    ("inverted box", lambda d: d["domain"].update(lo=list(HI), hi=list(LO))),
    ("four-axis box", lambda d: d["domain"].update(lo=[*LO, 0.0])),
    ("infinite stiffness", lambda d: d.update(outside_stiffness=[1.0, float("inf"), 1.0])),
    ("zero stiffness", lambda d: d.update(outside_stiffness=[1.0, 0.0, 1.0])),
    ("axes string", lambda d: d.update(axes="eps")),
    ("family list", lambda d: d.update(family=["bspline3"])),
    ("2-D occupancy", lambda d: d["domain"].update(occupancy={"shape": [2, 2], "cells": [1, 1, 1, 1]})),
    ("empty occupancy", lambda d: d["domain"].update(occupancy={"shape": [0, 0, 0], "cells": []})),
    ("metadata nan", lambda d: d["metadata"].update(error=float("nan"))),
])  # fmt: skip
def test_type_confused_fields_are_format_errors(law, tmp_path, name, edit):
    path = tmp_path / "confused.json"
    path.write_text(json.dumps(_edit(law, edit)))
    with pytest.raises(ForceLawFormatError, match="confused.json"):
        ForceLaw.load(path)


@pytest.mark.parametrize("content", [b"", b"   \n", b"\xef\xbb\xbf{}", b"null", b"1e999", b'"crawler-force-law"',
                                     b"[" * 100_000 + b"]" * 100_000, b'{"format": "crawler-force-law"}'])
def test_empty_scalar_and_absurdly_nested_files_are_format_errors(tmp_path, content):
    path = tmp_path / "odd.json"
    path.write_bytes(content)
    with pytest.raises(ForceLawFormatError, match="odd.json"):
        ForceLaw.load(path)


def test_a_directory_is_not_a_law(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ForceLaw.load(tmp_path)


def test_the_robot_layer_surfaces_the_same_errors(law, tmp_path):
    """crawler.robot.law.LatticeLaw.load and the env's law= keyword pass format errors through unchanged."""
    from envs.laws import resolve_law

    path = tmp_path / "half.json"
    path.write_text(json.dumps(law.to_json())[:100])
    with pytest.raises(ForceLawFormatError, match="half.json"):
        resolve_law(str(path))
    good = law.save(tmp_path / "good.json")
    loaded = resolve_law(good)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        ref = law.evaluate(np.array([0.05, 9.0]), np.array([0.1, 0.0]), np.array([0.0, -3.0]))
        got = loaded.evaluate(np.array([0.05, 9.0]), np.array([0.1, 0.0]), np.array([0.0, -3.0]))
    for a, b in zip(got, ref):
        assert np.array_equal(a, b)
