"""Active modal nudging: named states, their order and stability, force vs delta control.

Default tests: options and the restrict/transfer round trip. Slow (CI runs them): the traced path.
"""
import numpy as np
import pytest

from fe_surrogate.studies.active import (ActiveOptions, NAMED_STATES, restrict, symmetric_state, trace_active,
                                 transfer)
from fe_surrogate.studies.landscape import Tracer
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.fem.model import LatticeModel, ModelSpec

# 2.4k DOFs: the coarsest mesh on which EP1 is stable at eps = 0.0814 (order 2 level 1 has B2 at 0.098)
SMALL = dict(order=3, level=1, arc_factor=2)


@pytest.mark.parametrize("kw", [dict(eps=0.0), dict(openings=()), dict(openings=("ring",)),
                                dict(half_angle_deg=90.0), dict(ds=0.3, ds_max=0.2), dict(max_steps=5),
                                dict(authority_gamma=1.5), dict(delta_span=0.0)])
def test_options_rejected(kw):
    with pytest.raises(ValueError):
        ActiveOptions(**kw)


def test_restrict_and_transfer_round_trip():
    model = LatticeModel(ModelSpec.default(order=2, level=1, arc_factor=2))
    load = model.boundary(opening="point", opening_mode="load")
    ctrl = model.boundary(opening="point", opening_mode="control")
    p = model.problem("u_a", LatticeState({"u_a": 1.0}, {"F_n": 0.0}), bc=load)
    q = np.random.default_rng(0).standard_normal(load.space.n_red) * 0.01
    u = p.displacement(q, 1.0)
    np.testing.assert_allclose(restrict(load, u, {"u_a": 1.0}), q, atol=1e-12)
    p2, q2, lam2 = transfer(p, q, 1.0, ctrl, "delta")
    np.testing.assert_allclose(p2.displacement(q2, lam2), u, atol=1e-12)
    assert lam2 == pytest.approx(ctrl.opening.value(u), abs=1e-14)
    with pytest.raises(ValueError, match="violates"):
        restrict(ctrl, u + 1e-3, {"u_a": 1.0, "delta": lam2})


@pytest.fixture(scope="module")
def active_path():
    model = LatticeModel(ModelSpec.default(**SMALL))
    opts = ActiveOptions(openings=("point",), authority_gamma=0.0)
    tracer = Tracer(model, opts.landscape_options(), lambda s: None)
    return trace_active(tracer, symmetric_state(tracer), "point", opts)


@pytest.mark.slow  # the active path on the small mesh is traced (about 60 s on 2 cores)
def test_named_states_order_and_stability(active_path):
    st = active_path.states
    assert tuple(st) == NAMED_STATES
    # force-control stable equilibria, mirror-symmetric or sheared (gamma > 0 half)
    for name in ("EP1", "ES0", "ES1", "EP0"):
        assert st[name].n_negative_force == 0, name
    for name in ("EP1", "EP0", "NB1"):
        assert abs(st[name].gamma) < 1e-9
    for name in ("ES0", "ES1", "NLP1", "NDLP2"):
        assert st[name].gamma > 0.1
    assert all(s.stable for s in st.values())
    # forces: EP0 = NLP1 < 0 = EP1 = ES1 < NB1 = ES0 (N/mm)
    assert st["EP1"].F_n == 0.0 and st["ES1"].F_n == 0.0
    assert st["ES0"].F_n == pytest.approx(st["NB1"].F_n, rel=1e-12)
    assert st["EP0"].F_n == pytest.approx(st["NLP1"].F_n, rel=1e-12)
    assert st["NLP1"].F_n < st["NDLP2"].F_n < 0 < st["NB1"].F_n
    # the symmetric path: EP0 < EP1 < NB1 in delta; the sheared path (s from NB1): NDLP2 < ES1 < ES0
    assert st["EP0"].delta < st["EP1"].delta < st["NB1"].delta
    assert st["NDLP2"].s < st["ES1"].s < st["ES0"].s
    # on the baseline NB1 is subcritical in delta too: delta control snaps at NB1
    assert active_path.states["NDLP1"].path in ("symmetric", "sheared")


@pytest.mark.slow  # the active path on the small mesh is traced (about 60 s on 2 cores)
def test_force_and_delta_control_agree(active_path):
    st, checks = active_path.states, active_path.checks
    # NB1 detected by force-controlled continuation = NB1 on the delta-controlled path
    assert checks["NB1_force_control"]["F_n_rel_diff"] < 1e-6
    assert checks["NB1_force_control"]["delta_diff_mm"] < 1e-6
    # force-landed ES1 and ES0 lie on the delta-controlled sheared path
    sheared = active_path.columns["sheared"]
    for name in ("ES1", "ES0"):
        d = np.interp(st[name].s, sheared["s"], sheared["delta"])
        assert d == pytest.approx(st[name].delta, abs=2e-2)
    # the force limit point NLP1 is the minimum of F_n on the delta-controlled sheared path
    f = sheared["F_n"]
    assert f.min() == pytest.approx(st["NLP1"].F_n, rel=1e-2)
    assert f.min() >= st["NLP1"].F_n - 1e-9
    # stability under the two controls: NDLP2 is where delta control loses stability, NLP1 force control
    nd, nf = sheared["n_negative_delta"], sheared["n_negative_force"]
    between = (sheared["s"] > st["NDLP2"].s) & (sheared["s"] < st["ES1"].s)
    assert np.all(nd[between] == 0)
    k = np.argmin(np.abs(sheared["F_n"] - st["NLP1"].F_n) + 1e9 * ~between)
    assert nf[between & (sheared["s"] < sheared["s"][k] - 1e-3)].min() >= 1
