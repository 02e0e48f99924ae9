"""Actuation energy: quadrature against analytic integrals, work = strain-energy change, convergence."""
import numpy as np
import pytest

from fe_surrogate.studies.actuation_energy import (EnergyOptions, PathSegment, global_actuation, path_work,
                                           run_energy)
from fe_surrogate.fem.model import LatticeModel, ModelSpec

SMALL = dict(order=3, level=1, arc_factor=2)


def _segment(t, u, F):
    return PathSegment(t, u, F, np.zeros_like(t))


def test_work_of_a_path_through_a_limit_point():
    # u(t) = sin t on [0, pi]: the control goes out and back (a limit point at t = pi/2).
    t = np.linspace(0.0, np.pi, 41)
    u = np.sin(t)
    # F = u: net work int u du = 0; positive work = the outward half, 1/2
    seg = _segment(t, u, u.copy())
    assert path_work(seg) == pytest.approx(0.0, abs=1e-7)
    assert path_work(seg, positive_only=True) == pytest.approx(0.5, rel=1e-6)
    # F = 1 + u: net int (1 + u) du = 0 as well; F = cos t: int cos^2 t dt = pi/2
    assert path_work(_segment(t, u, np.cos(t))) == pytest.approx(np.pi / 2, rel=1e-6)


def test_quadrature_converges_with_path_resolution():
    # u = t^2/2, F = e^t on [0, 2]: int F du = int t e^t dt = e^2 + 1
    exact = np.exp(2.0) + 1.0
    errors = []
    for n in (9, 17, 33):
        t = np.linspace(0.0, 2.0, n)
        errors.append(abs(path_work(_segment(t, 0.5 * t**2, np.exp(t))) - exact))
    assert errors[2] < errors[1] < errors[0]
    assert errors[2] < 1e-5 * exact
    assert errors[0] / errors[2] > 50  # better than second order


def test_positive_work_converges_at_the_splines_order_through_sign_changes():
    # u = sin t, F = cos t + 0.3 on [0, 3]: F du/dt = (cos t + 0.3) cos t changes sign at
    # t = pi/2 (du/dt = 0) and at t = arccos(-0.3) (F = 0), between the path points.
    t1, t2 = np.pi / 2, np.arccos(-0.3)

    def primitive(t):  # of (cos t + 0.3) cos t
        return 0.5 * t + 0.25 * np.sin(2 * t) + 0.3 * np.sin(t)

    exact = (primitive(t1) - primitive(0.0)) + (primitive(3.0) - primitive(t2))  # the positive parts
    for n in (21, 40):  # without the split at the roots: 1.1e-5 relative at n = 21 (the kink's error)
        t = np.linspace(0.0, 3.0, n)
        work = path_work(_segment(t, np.sin(t), np.cos(t) + 0.3), positive_only=True)
        assert work == pytest.approx(exact, rel=1e-6)


@pytest.mark.parametrize("kw", [dict(target_shear=0.0), dict(opening="ring"), dict(ds=1.0, ds_max=0.5),
                                dict(eps_max=0.5), dict(convergence_rtol=2.0)])
def test_options_rejected(kw):
    with pytest.raises(ValueError):
        EnergyOptions(**kw)


def test_segment_rejected():
    with pytest.raises(ValueError, match="increase"):
        _segment(np.array([0.0, 1.0, 1.0]), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="3 points"):
        _segment(np.array([0.0, 1.0]), np.zeros(2), np.zeros(2))


def test_global_work_equals_strain_energy_change():
    model = LatticeModel(ModelSpec.default(**SMALL))
    g = global_actuation(model, EnergyOptions(), lambda s: None)
    assert g["work"] > 0
    assert g["eps_star"] > g["eps_B1"]
    assert g["mismatch"] < 1e-5  # docs/physics.md, energy checks
    seg = g["segment"]
    assert np.all(np.diff(seg.u) > 0)  # compression increases monotonically from B1


@pytest.mark.slow
def test_energy_comparison_small_mesh():
    r = run_energy(ModelSpec.default(**SMALL), EnergyOptions())
    for k in ("global_J_per_m", "local_forward_J_per_m", "local_return_J_per_m"):
        assert r[k] > 0, k
    assert r["ratio_forward"] < 1  # local actuation is cheaper
    assert r["checks"]["converged"]
    assert max(r["checks"]["halved_step_rel_change"].values()) < 1e-3
    assert max(r["checks"]["work_vs_energy_rel_mismatch"].values()) < 1e-5
    # the return is the positive work on the same delta-controlled sheared path (F_n <= 0 there)
    assert r["checks"]["net_work_J_per_m"]["local_return"] == pytest.approx(r["local_return_J_per_m"], rel=1e-3)
