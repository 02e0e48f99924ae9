"""Fitting machinery of the reduced force law, verified on a synthetic lattice-like potential."""

import dataclasses
import warnings

import numpy as np
import pytest

from fe_surrogate.law.fit import (CVRecord, FitOptions, ForceSamples, cross_validate, fit, format_cv_table,
                                   k_fold_errors)
from fe_surrogate.law.force_law import OutOfDomainWarning

# Synthetic "lattice-like" potential: stiff in eps and delta_bar, a double well
# in gamma whose wells open beyond eps_c(delta_bar) = EPS_C + KAPPA delta_bar
# (pitchfork), plus non-polynomial couplings; w(0) = 0, grad w(0) = 0, even in gamma.
A, B, C, D, E, EPS_C, KAPPA, F, K, G = 1.0, 1.0, 1.5, 0.4, 0.2, 0.04, 0.1, 0.02, 6.0, 0.5
LO = np.array([-0.02, -0.25, -0.3])
HI = np.array([0.12, 0.25, 0.3])


def potential(x: np.ndarray, skew: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """w and grad w at states x (n, 3); ``skew`` adds the gamma-odd term skew * eps^2 * gamma."""
    e, g, d = x[:, 0], x[:, 1], x[:, 2]
    ecrit = EPS_C + KAPPA * d
    w = (A / 2 * e**2 + E * e * d + D / 2 * d**2 + B / 2 * (ecrit - e) * g**2 + C / 4 * g**4
         + F * (1 - np.cos(K * g)) * np.exp(e) + G * (np.exp(e) - 1 - e) * np.sin(d) + skew * e**2 * g)
    we = (A * e + E * d - B / 2 * g**2 + F * (1 - np.cos(K * g)) * np.exp(e) + G * (np.exp(e) - 1) * np.sin(d)
          + 2 * skew * e * g)
    wg = B * (ecrit - e) * g + C * g**3 + F * K * np.sin(K * g) * np.exp(e) + skew * e**2
    wd = E * e + D * d + B * KAPPA / 2 * g**2 + G * (np.exp(e) - 1 - e) * np.cos(d)
    return w, np.stack([we, wg, wd], axis=1)


def uniform_states(n: int, seed: int, lo=LO, hi=HI) -> np.ndarray:
    return lo + (hi - lo) * np.random.default_rng(seed).random((n, 3))


def make_samples(n: int, seed: int, skew: float = 0.0, points: np.ndarray | None = None) -> ForceSamples:
    x = uniform_states(n, seed) if points is None else points
    w, g = potential(x, skew)
    return ForceSamples(x[:, 0], x[:, 1], x[:, 2], w, g, np.ones(len(x), bool), {"design": "synthetic"})


def box_options(**kw) -> FitOptions:
    """Options with the exact synthetic box (so the grid is the same for every sample set)."""
    return FitOptions(box=(tuple(LO), tuple(HI)), **kw)


def held_out_errors(law, n=4000, seed=123, skew=0.0):
    x = uniform_states(n, seed)
    w, g = potential(x, skew)
    v = law.evaluate(x[:, 0], x[:, 1], x[:, 2])
    grad = np.stack(v[1:4], axis=1)
    return (np.sqrt(np.mean((v.w - w) ** 2)) / np.sqrt(np.mean(w**2)),
            np.sqrt(np.mean((grad - g) ** 2)) / np.sqrt(np.mean(g**2)))


def test_spline_fit_converges_at_interpolation_rates():
    """Held-out errors fall like h^4 (values) and h^3 (gradients) when the grid is halved."""
    errors = []
    for m, n in [(4, 4000), (8, 12000)]:
        errors.append(held_out_errors(fit(make_samples(n, seed=m), box_options(n_intervals=m, smoothing=1e-12))))
    (w4, g4), (w8, g8) = errors
    assert np.log2(w4 / w8) > 3.5, errors  # h^4 ideal
    assert np.log2(g4 / g8) > 2.6, errors  # h^3 ideal
    assert w8 < 5e-5 and g8 < 5e-4


def test_spline_reproduces_tensor_cubics_exactly():
    """Per-axis cubics (even in gamma) lie in the spline space: the fit is exact to round-off."""
    def cubic(x):
        e, g, d = x.T
        w = e**2 * (1 + d) + 3 * g**2 * (1 - e * d) + d**2 * (2 - d) + e**3 * g**2 * d**3
        grad = np.stack([2 * e * (1 + d) - 3 * g**2 * d + 3 * e**2 * g**2 * d**3,
                         6 * g * (1 - e * d) + 2 * e**3 * g * d**3,
                         e**2 - 3 * g**2 * e + 4 * d - 3 * d**2 + 3 * e**3 * g**2 * d**2], axis=1)
        return w, grad
    x = uniform_states(1500, 5)
    w, g = cubic(x)
    law = fit(ForceSamples(*x.T, w, g, np.ones(len(x), bool)), box_options(n_intervals=(3, 4, 5), smoothing=0.0))
    xt = uniform_states(500, 6)
    wt, gt = cubic(xt)
    v = law.evaluate(*xt.T)
    assert np.max(np.abs(v.w - wt)) < 1e-12 * np.abs(wt).max()
    assert np.max(np.abs(np.stack(v[1:4], axis=1) - gt)) < 1e-11 * np.abs(gt).max()


def test_poly_recovers_a_polynomial_in_its_space_exactly():
    """Degree-3 polynomial in (eps, gamma^2, delta_bar) with zero value and gradient at 0."""
    def poly(x):
        e, g, d = x.T
        q = g**2
        w = e**2 + 2 * e * d + q + 0.5 * e * q - d**3 + q * q * d
        grad = np.stack([2 * e + 2 * d + 0.5 * q, 2 * g * (1 + 0.5 * e + 2 * q * d), 2 * e - 3 * d**2 + q * q], axis=1)
        return w, grad
    x = uniform_states(400, 7)
    law = fit(ForceSamples(*x.T, *poly(x), np.ones(len(x), bool)), box_options(family="poly", degree=3, smoothing=0,
                                                                                  occupancy_cells=None))
    xt = uniform_states(300, 8)
    wt, gt = poly(xt)
    v = law.evaluate(*xt.T)
    assert np.max(np.abs(v.w - wt)) < 1e-12 * np.abs(wt).max()
    assert np.max(np.abs(np.stack(v[1:4], axis=1) - gt)) < 1e-11 * np.abs(gt).max()


@pytest.mark.parametrize("options", [box_options(n_intervals=5), box_options(family="poly", degree=5)],
                         ids=["bspline3", "poly"])
def test_origin_constraints_hold_exactly_against_inconsistent_data(options):
    samples = make_samples(3000, 11)
    shifted = dataclasses.replace(samples, w=samples.w + 0.01, grad=samples.grad + 0.02)  # data say w(0) != 0
    law = fit(shifted, options)
    v = law.evaluate(0.0, 0.0, 0.0)
    scale = np.abs(shifted.grad).max()
    assert abs(v.w) < 1e-15 * scale
    assert max(abs(v.dw_deps), abs(v.dw_dgamma), abs(v.dw_ddelta_bar)) < 1e-13 * scale
    free = fit(shifted, dataclasses.replace(options, impose_origin=False)).evaluate(0.0, 0.0, 0.0)
    assert abs(free.w) > 1e-3  # without the constraint the offset is fitted: the test can fail


@pytest.mark.parametrize("options", [box_options(n_intervals=(4, 5, 4)), box_options(family="poly", degree=4)],
                         ids=["bspline3", "poly"])
def test_gamma_symmetry_holds_to_round_off(options):
    samples = make_samples(3000, 12, skew=0.3)  # data are not even in gamma
    law = fit(samples, options)
    x = uniform_states(500, 13)
    v, m = law.evaluate(*x.T), law.evaluate(x[:, 0], -x[:, 1], x[:, 2])
    scale_w, scale_g = np.abs(v.w).max(), np.abs(v.dw_dgamma).max()
    assert np.max(np.abs(v.w - m.w)) < 1e-14 * scale_w
    assert np.max(np.abs(v.dw_dgamma + m.dw_dgamma)) < 1e-13 * scale_g
    assert np.max(np.abs(v.dw_deps - m.dw_deps)) < 1e-13 * np.abs(v.dw_deps).max()


def test_asymmetric_fit_captures_gamma_odd_terms():
    samples = make_samples(6000, 14, skew=0.3)
    asym = fit(samples, box_options(n_intervals=6, symmetric_in_gamma=False))
    sym = fit(samples, box_options(n_intervals=6))
    assert held_out_errors(asym, skew=0.3)[1] < 1e-3
    assert held_out_errors(sym, skew=0.3)[1] > 1e-2  # a symmetric law cannot represent skew * eps^2 gamma


def test_only_stable_samples_enter_the_fit():
    samples = make_samples(2000, 15)
    unstable = np.zeros(len(samples), bool)
    unstable[::7] = True
    garbage = samples.w.copy()
    garbage[unstable] = 1e3
    mixed = dataclasses.replace(samples, w=garbage, stable=~unstable)
    opts = box_options(n_intervals=4)
    assert np.array_equal(fit(mixed, opts).coefficients, fit(samples.subset(~unstable), opts).coefficients)


def test_a_weight_counts_as_that_many_copies_of_a_sample():
    """Weight k on a sample gives the fit that k copies of it give: its rows scale by sqrt(k). (Compared
    on energies alone and without smoothing: the copies would also change the sample count and RMS
    scales that normalise the terms, which the weights by design leave as the samples set them.)"""
    samples = make_samples(800, 16, skew=0.0)
    near = make_samples(40, 17)
    off = dataclasses.replace(near, w=near.w * 1.3, grad=near.grad * 1.3)  # data of another potential
    opts = box_options(n_intervals=4, smoothing=0.0, gradient_weight=0.0)
    weighted = samples.joined(dataclasses.replace(off, weight=np.full(len(off), 3.0)))
    copies = samples.joined(off).joined(off).joined(off)
    expected = fit(copies, opts).coefficients
    assert fit(weighted, opts).coefficients == pytest.approx(expected, rel=0, abs=1e-10 * np.abs(expected).max())
    # the heavier the off-potential samples, the closer the fit follows them
    errs = []
    for k in (1.0, 100.0):
        law = fit(samples.joined(dataclasses.replace(off, weight=np.full(len(off), k))), box_options(n_intervals=4))
        errs.append(np.abs(law.evaluate(off.eps, off.gamma, off.delta_bar).w - off.w).max())
    assert errs[1] < errs[0] / 2
    with pytest.raises(ValueError, match="weight"):
        dataclasses.replace(off, weight=np.zeros(len(off)))
    with pytest.raises(ValueError, match="weight"):
        dataclasses.replace(off, weight=np.ones(3))


def test_fixed_samples_are_trained_on_and_never_held_out():
    samples, fixed = make_samples(2000, 18), make_samples(50, 19)
    opts = box_options(n_intervals=5)
    plain = cross_validate(samples, [("bspline3", 5)], holdout_fraction=0.25, options=opts, verbose=False)[0]
    with_fixed = cross_validate(samples, [("bspline3", 5)], holdout_fraction=0.25, options=opts, verbose=False,
                                fixed=fixed)[0]
    assert with_fixed.n_holdout == plain.n_holdout == 500  # the split of `samples` is unchanged
    assert with_fixed.force_rms != plain.force_rms  # the fits differ: the fixed samples are trained on
    folds = k_fold_errors(samples, opts, k=4, fixed=fixed)
    assert folds["n"] == 2000


def test_direct_and_lsqr_solvers_agree():
    samples = make_samples(2000, 16)
    direct = fit(samples, box_options(n_intervals=4, smoothing=1e-6))
    lsqr = fit(samples, box_options(n_intervals=4, smoothing=1e-6, solver="lsqr"))
    x = uniform_states(200, 17)
    a, b = direct.evaluate(*x.T), lsqr.evaluate(*x.T)
    assert np.max(np.abs(a.w - b.w)) < 1e-8 * np.abs(a.w).max()


def test_smoothing_bridges_an_unsampled_region_and_occupancy_marks_it():
    x = uniform_states(6000, 18)
    hole = np.all(np.abs(x - [0.05, 0.0, 0.1]) < [0.03, 0.1, 0.12], axis=1)  # even in gamma: mirrors cannot fill it
    samples = make_samples(0, 0, points=x[~hole])
    with pytest.raises(ValueError, match="underdetermined"):
        fit(samples, box_options(n_intervals=12, smoothing=0.0))
    law = fit(samples, box_options(n_intervals=12, smoothing=1e-6, occupancy_cells=(14, 10, 10)))
    with pytest.warns(OutOfDomainWarning):
        centre = law.evaluate(0.05, 0.07, 0.1)
    assert centre.outside  # in the box, but in an empty occupancy cell
    w_true, _ = potential(np.array([[0.05, 0.07, 0.1]]))
    assert abs(centre.w - w_true[0]) < 2e-3 * np.abs(samples.w).max()  # smooth bridge, no wild values
    assert not law.evaluate(0.0, 0.0, 0.0).outside


def test_fit_records_metadata_and_training_errors():
    law = fit(make_samples(2000, 19), box_options(n_intervals=4), metadata={"mesh": "Q3 8x8"})
    meta = law.metadata
    assert meta["design"] == "synthetic" and meta["mesh"] == "Q3 8x8"
    fit_info = meta["fit"]
    assert fit_info["n_used"] == 2000 and fit_info["n_coefficients"] == 7**3
    assert fit_info["options"]["n_intervals"] == [4, 4, 4] and "created" in fit_info and "command" in fit_info
    assert 0 < fit_info["training_errors"]["energy_rms"] < 1e-2
    k = np.array(law.outside_stiffness)
    x = np.stack(np.meshgrid(*[np.linspace(LO[a], HI[a], 9) for a in range(3)], indexing="ij"), -1).reshape(-1, 3)
    diag = np.abs(np.diagonal(law.hessian(*x.T), axis1=-2, axis2=-1)).max(axis=0)
    np.testing.assert_allclose(k, np.maximum(diag, fit_info["force_scale"] / (HI - LO)), rtol=1e-12)


def test_cross_validate_table(capsys):
    records = cross_validate(make_samples(3000, 20), [("bspline3", 3), ("bspline3", 6), ("poly", 4)],
                             holdout_fraction=0.25, seed=1, options=box_options(), n_scalar=20, n_batch=2000)
    assert [r.family for r in records] == ["bspline3", "bspline3", "poly"]
    assert [r.n_coeffs for r in records] == [6**3, 9**3, 35]
    assert all(isinstance(r, CVRecord) and r.n_holdout == 750 for r in records)
    assert records[1].energy_rms < records[0].energy_rms / 8 and max(records[1].force_rms) < max(records[0].force_rms)
    assert all(r.energy_max >= r.energy_rms > 0 and r.us_scalar > 0 and r.us_batched > 0 for r in records)
    out = capsys.readouterr().out
    assert out.strip() == format_cv_table(records) and "E rms" in out


def test_k_fold_holds_every_sample_out_once_and_finds_a_corrupted_one():
    samples = make_samples(3000, 20)
    grad = samples.grad.copy()
    bad = 1234
    grad[bad, 0] += 0.5 * np.sqrt(np.mean(grad**2))  # one sample off the potential by half the force scale
    corrupted = dataclasses.replace(samples, grad=grad)
    clean = k_fold_errors(samples, box_options(n_intervals=6), k=4, seed=3)
    got = k_fold_errors(corrupted, box_options(n_intervals=6), k=4, seed=3)
    assert clean["n"] == got["n"] == 3000 and clean["k"] == 4
    assert max(clean["force_max"]) < 0.03 and clean["n_above"] == 0  # a smooth potential is followed everywhere
    # held out, the corrupted sample is predicted by its neighbours: its error is the corruption
    assert got["worst"][0]["state"] == pytest.approx(samples.points[bad].tolist(), abs=1e-15)
    assert got["worst"][0]["force_error"][0] == pytest.approx(0.5, rel=0.1) and got["n_above"] >= 1
    with pytest.raises(ValueError, match="k must be"):
        k_fold_errors(samples, box_options(), k=1)


def test_fit_options_are_checked():
    for bad in [dict(family="rbf"), dict(n_intervals=0), dict(n_intervals=(3, 3)), dict(degree=0),
                dict(smoothing=-1.0), dict(gradient_weight=np.nan), dict(box=((0, 0, 0), (0, 1, 1))),
                dict(occupancy_cells=(4, 4)), dict(occupancy_min_samples=0), dict(solver="cg")]:
        with pytest.raises(ValueError):
            FitOptions(**bad)
    assert FitOptions(n_intervals=5).n_intervals == (5, 5, 5)
    samples = make_samples(500, 21)
    with pytest.raises(ValueError, match="origin"):
        fit(samples, FitOptions(box=((0.01, -0.25, -0.3), (0.12, 0.25, 0.3))))
    with pytest.raises(ValueError, match="symmetric"):
        fit(samples, FitOptions(box=((-0.02, -0.2, -0.3), (0.12, 0.25, 0.3))))
    with pytest.raises(ValueError, match="no stable"):
        fit(dataclasses.replace(samples, stable=np.zeros(len(samples), bool)), FitOptions())


def test_samples_round_trip_and_validation(tmp_path):
    samples = make_samples(300, 22)
    samples = dataclasses.replace(samples, stable=np.arange(300) % 3 > 0)
    path = samples.save(tmp_path / "samples.npz")
    back = ForceSamples.load(path)
    for name in ("eps", "gamma", "delta_bar", "w", "grad", "stable", "weight"):
        assert np.array_equal(getattr(back, name), getattr(samples, name)), name
    weighted = dataclasses.replace(samples, weight=np.linspace(1.0, 2.0, 300))
    assert np.array_equal(ForceSamples.load(weighted.save(tmp_path / "weighted.npz")).weight, weighted.weight)
    assert back.metadata == samples.metadata
    with pytest.raises(ValueError, match="non-finite"):
        dataclasses.replace(samples, w=np.where(np.arange(300) == 5, np.nan, samples.w))
    with pytest.raises(ValueError, match="shape"):
        dataclasses.replace(samples, grad=samples.grad[:, :2])
    with pytest.raises(ValueError, match="boolean"):
        dataclasses.replace(samples, stable=np.ones(300))
    bad = tmp_path / "bad.npz"
    bad.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ValueError, match="bad.npz"):
        ForceSamples.load(bad)


def test_evaluating_outside_the_training_box_warns():
    train = make_samples(1500, 23, points=uniform_states(1500, 23, lo=LO * 0.5, hi=HI * 0.5))
    law = fit(train, FitOptions(n_intervals=3))
    with warnings.catch_warnings():
        warnings.simplefilter("error", OutOfDomainWarning)
        with pytest.raises(OutOfDomainWarning):
            law.evaluate(HI[0], 0.0, 0.0)
