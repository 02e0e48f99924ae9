"""Active modal nudging (docs/physics.md): switching by a force pair in the central hole.

At fixed compression u_a = eps H (top edge free to shear), a pair of equal and
opposite vertical forces F_n (N/mm, positive pushes the hole open) acts on the
central hole; delta (mm) is its work-conjugate opening. Procedure
(`trace_active`):

1. EP1: the symmetric ("polarized") state at eps with F_n = 0, reached by the
   landscape's homotopy (closing pair, compress, release) and checked stable.
2. delta control from EP1 inside the mirror-symmetric subspace, both ways
   (stability from the full tangent); NB1 is the first symmetry-breaking
   bifurcation (antisymmetric null vector) with delta increasing.
3. branch switching at NB1 onto the sheared path (the half with gamma > 0),
   traced under delta control; its limit points in delta are where delta
   control snaps (`displacement_limit_points`): NDLP2 on the return from ES1;
   NDLP1 on the way out if NB1 is supercritical in delta. If the sheared
   path leaves NB1 delta-unstable (NB1 subcritical in delta too, as on the
   baseline lattice at eps = 0.0814), delta control snaps at NB1 itself and
   NDLP1 is recorded at NB1.
4. the same path read as force control: ES0 (sheared, F_n = F_n(NB1)) and
   ES1 (sheared, F_n = 0) are the force-stable sheared states at those
   forces; NLP1 is the force limit point met reversing F_n from ES1 (a
   force-controlled continuation); EP0 is the force-stable symmetric state at
   F_n(NLP1). NB1 is re-detected by a force-controlled continuation from EP1.

Stability: ``n_negative_force`` is the inertia of the tangent with F_n
prescribed (the opening DOF free), ``n_negative_delta`` with delta
prescribed. A named state's ``stable`` is its force-control stability
(delta-control for NDLP1/NDLP2, the points named by delta control); at a
critical point it is the stability of the path by which the switching
sequence reaches it (so True throughout a correct result).

Control authority (`control_authority`, `bonded` BCs with u_s controlled):
u_s is mirror-odd, the polarized mode mirror-even. A top-edge horizontal
force F_s = dE/du_s therefore drives the antisymmetric (sheared) coordinate
only: continuation in u_s through the symmetric fundamental state at
u_s = 0 joins the two sheared modes (F_s = 0 at both, a snap between them
under force control), while every symmetric state has F_s = 0 by symmetry
and the polarized one lies on a separate, isolated u_s-path; the horizontal
force does no work on the hole-closure coordinate and cannot select it.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

from fe_surrogate.fem.bcs import LatticeBC  # noqa: E402
from fe_surrogate.continuation import Branch, ContinuationOptions, SpecialPoint  # noqa: E402
from fe_surrogate.continuation.arclength import start_point  # noqa: E402
from fe_surrogate.continuation.problem import resolve  # noqa: E402
from fe_surrogate.studies.figures import STABLE_COLOUR, UNSTABLE_COLOUR, deformed_shapes, plot_branches  # noqa: E402
from fe_surrogate.numerics.jsonio import write_json
from fe_surrogate.studies.landscape import check_path_resolution, LandscapeOptions, Tracer, find_symmetric_state, trace_fundamental  # noqa: E402
from fe_surrogate.fem.lattice_problem import LatticeProblem, LatticeState  # noqa: E402
from fe_surrogate.numerics.linalg import SingularMatrixError, factorize  # noqa: E402
from fe_surrogate.fem.model import LatticeModel, ModelSpec  # noqa: E402

Log = Callable[[str], None]
OPENINGS = ("point", "spread")
NAMED_STATES = ("EP1", "NB1", "ES0", "ES1", "NLP1", "EP0", "NDLP1", "NDLP2")


@dataclass(frozen=True)
class ActiveOptions:
    """Options of the active-nudging analysis.

    eps: fixed compression u_a/H. openings: force pairs analysed ("point":
    top/bottom points; "spread": over +-half_angle_deg arcs, deg).
    delta_span: the delta-controlled paths stay within delta_EP1 +- delta_span
    times the hole diameter 2r. ds, ds_max: arclength steps (RMS nodal
    displacement, mm). newton_rtol: corrector tolerance relative to mu L
    (N/mm). max_steps: per traced path. authority_gamma: |u_s|/H range of
    the control-authority paths (0 skips them).
    """

    eps: float = 0.0814
    openings: tuple[str, ...] = OPENINGS
    half_angle_deg: float = 15.0
    delta_span: float = 1.0
    ds: float = 0.05
    ds_max: float = 0.2
    newton_rtol: float = 1e-9
    max_steps: int = 400
    authority_gamma: float = 0.3

    def __post_init__(self):
        if not 0 < self.eps < 0.3:
            raise ValueError(f"eps must lie in (0, 0.3), got {self.eps}")
        if not self.openings or any(o not in OPENINGS for o in self.openings):
            raise ValueError(f"openings must be a non-empty subset of {OPENINGS}, got {self.openings}")
        if not 0 < self.half_angle_deg < 90:
            raise ValueError(f"half_angle_deg must lie in (0, 90), got {self.half_angle_deg}")
        if not self.delta_span > 0:
            raise ValueError(f"delta_span must be > 0, got {self.delta_span}")
        check_path_resolution(self.ds, self.ds_max, self.newton_rtol, self.max_steps)
        if not 0 <= self.authority_gamma < 1:
            raise ValueError(f"authority_gamma must lie in [0, 1), got {self.authority_gamma}")

    def landscape_options(self) -> LandscapeOptions:
        """Options of the homotopy to EP1 (released at eps itself)."""
        return LandscapeOptions(eps_max=self.eps, sheared_samples=(self.eps,),
                                symmetric_samples=(self.eps,), homotopy_eps=self.eps, ds=0.1,
                                ds_max=0.4, newton_rtol=self.newton_rtol, max_steps=self.max_steps)


# -- moving states between boundary conditions ------------------------------------------

def restrict(bc: LatticeBC, u: np.ndarray, controls: dict[str, float]) -> np.ndarray:
    """Reduced vector q with T q + sum_c controls[c] G_c = u (u must satisfy the BC's constraints)."""
    space = bc.space
    r = np.asarray(u, dtype=float) - space.expand(np.zeros(space.n_red), controls)
    T = space.T
    q = spla.spsolve((T.T @ T).tocsc(), T.T @ r)
    miss = np.linalg.norm(T @ q - r)
    if miss > 1e-9 * max(np.linalg.norm(r), 1.0):
        raise ValueError(f"the displacement violates the constraints of this BC (misfit {miss:.3g} mm)")
    return q


def _same_opening(a, b) -> bool:
    return (a is not None and b is not None and np.array_equal(a.dofs, b.dofs)
            and np.array_equal(a.coeffs, b.coeffs))


def transfer(src: LatticeProblem, q: np.ndarray, lam: float, bc: LatticeBC, parameter: str, *,
             symmetric: bool = False) -> tuple[LatticeProblem, np.ndarray, float]:
    """The equilibrium (q, lam) of src as a state of another BC on the same model.

    Controls of `bc` take the values they have in the displacement (u_a from
    src, u_s, delta); its load F_n takes src's F_n reading, which needs the
    same opening functional unless F_n = 0. Returns (problem, q, lam) with
    `parameter` as continuation parameter.
    """
    u = src.displacement(q, lam)
    r = src.readouts(q, lam)
    values = {"u_a": src.state_at(lam).controls["u_a"], "u_s": bc.shear_displacement(u)}
    if bc.opening is not None:
        values["delta"] = bc.opening.value(u)
    controls = {c: values[c] for c in bc.space.controls}
    if bc.loads and r["F_n"] != 0.0 and not _same_opening(src.bc.opening, bc.opening):
        raise ValueError("F_n != 0 can only be transferred between BCs with the same opening functional")
    loads = {n: r["F_n"] for n in bc.loads}
    problem = LatticeProblem(src.assembler, bc, parameter, LatticeState(controls, loads),
                             symmetric=symmetric, stop_on_contact=src.stop_on_contact)
    return problem, restrict(bc, u, controls), problem.state.value(parameter)


def n_negative(problem: LatticeProblem, q: np.ndarray, lam: float) -> int:
    """Negative eigenvalues of the problem's tangent dR/dq (-1 if singular or unknown)."""
    _, J, _ = problem.linearize(q, lam)
    try:
        n = factorize(J, symmetric=True).n_negative
    except SingularMatrixError:
        return -1
    return -1 if n is None else int(n)


# -- records -------------------------------------------------------------------------------

@dataclass(frozen=True)
class NamedState:
    """One named equilibrium of the active path (units: N/mm, mm, N = J/m)."""

    name: str
    u: np.ndarray = field(repr=False)
    F_n: float
    delta: float
    gamma: float
    energy: float
    hole_closure_mm: float
    n_negative_force: int
    n_negative_delta: int
    stable: bool
    critical: str  # "", "force" (force-control critical point) or "delta"
    path: str  # "symmetric" or "sheared"
    s: float  # arclength position on the delta-controlled path of that name (nan if none)

    def record(self, mu: float, width: float) -> dict:
        return {"F_n_N_per_m": self.F_n * 1e3, "F_n_bar": self.F_n / (mu * width),
                "delta_mm": self.delta, "gamma": self.gamma, "stable": self.stable,
                "n_negative_force": self.n_negative_force, "n_negative_delta": self.n_negative_delta,
                "critical": self.critical or None, "path": self.path,
                "s_on_path": None if np.isnan(self.s) else self.s,
                "energy_J_per_m": self.energy, "hole_closure_mm": self.hole_closure_mm}


@dataclass(frozen=True)
class ActivePath:
    """The traced paths of one force pair and its named states.

    branches: "symmetric_up"/"symmetric_down" (delta control from EP1,
    symmetric subspace), "sheared" (delta control from NB1), "force_up"
    (F_n control from EP1 through NB1), "force_down" (F_n control from ES1
    to NLP1). problems: the problem of each branch. columns: per branch, the
    monitor columns plus "n_negative_force" and "n_negative_delta".
    """

    opening: str
    eps: float
    branches: dict[str, Branch]
    problems: dict[str, LatticeProblem]
    columns: dict[str, dict[str, np.ndarray]]
    states: dict[str, NamedState]
    checks: dict


class StopWhen:
    """A problem whose branches also end where ``test(problem, q, lam)`` is true (reason `reason`).

    Delegates everything else to `problem`.
    """

    def __init__(self, problem: LatticeProblem, test: Callable, reason: str):
        self._problem, self._test, self._reason = problem, test, reason

    def __getattr__(self, name):
        return getattr(self._problem, name)

    def stop(self, q, lam):
        reason = self._problem.stop(q, lam)
        if reason is not None:
            return reason
        return self._reason if self._test(self._problem, q, lam) else None


def _turned(value: Callable, sign: float, margin: float) -> Callable:
    """Test: ``sign * value`` has fallen below its running maximum by more than margin."""
    extreme = [-np.inf]

    def test(problem, q, lam) -> bool:
        v = sign * value(problem, q, lam)
        extreme[0] = max(extreme[0], v)
        return extreme[0] - v > margin

    return test


def _parameter(problem, q, lam) -> float:
    return lam


def force_reading(problem, q, lam) -> float:
    return problem.readouts(q, lam)["F_n"]


# -- the procedure -------------------------------------------------------------------------

def symmetric_state(tracer: Tracer) -> tuple[LatticeProblem, np.ndarray, float]:
    """EP1: the stable symmetric state at the tracer's homotopy strain with F_n = 0."""
    fundamental, _ = trace_fundamental(tracer)
    model = tracer.model
    load_bc = model.boundary(opening="point", opening_mode="load")
    u_a = tracer.options.homotopy_eps * model.height
    problem = model.problem("F_n", LatticeState({"u_a": u_a}, {"F_n": 0.0}), bc=load_bc, symmetric=True)
    q, how = find_symmetric_state(tracer, fundamental, problem.with_parameter(
        "u_a", LatticeState({"u_a": 0.0}, {"F_n": 0.0})))
    tracer.log(f"EP1 found by {how}")
    n = n_negative(problem, q, 0.0)
    if n != 0:
        raise RuntimeError(f"the symmetric state at eps = {tracer.options.homotopy_eps:g} is unstable "
                           f"({n} negative eigenvalues): it is not EP1 (below the branch's B2?)")
    return problem, q, 0.0


def _state(name, problem, q, lam, *, force_problem, delta_problem, stable_from=None, critical="",
           path="", s=np.nan) -> NamedState:
    r = problem.readouts(q, lam)
    nf = n_negative(*transfer(problem, q, lam, force_problem.bc, "F_n"))
    nd = n_negative(*transfer(problem, q, lam, delta_problem.bc, "delta"))
    stable = (nf == 0 if critical != "delta" else nd == 0) if stable_from is None else stable_from == 0
    return NamedState(name, problem.displacement(q, lam), r["F_n"], r["delta"], r["gamma"], r["energy"],
                      r["hole_closure_mm"], nf, nd, bool(stable), critical, path, float(s))


def _crossings(branch: Branch, key: str, value: float) -> list[int]:
    """Rows k with branch.monitor[key] - value changing sign between k and k + 1."""
    f = branch.monitor[key] - value
    return [int(k) for k in np.nonzero(f[:-1] * f[1:] <= 0)[0] if f[k] != f[k + 1]]


def _land_force(branch: Branch, problem: LatticeProblem, k: int, F: float, force_problem: LatticeProblem,
                options: ContinuationOptions) -> tuple[LatticeProblem, np.ndarray, float, float]:
    """Equilibrium under force control at F_n = F from the branch's rows k, k + 1 (and its s)."""
    f = branch.monitor["F_n"]
    w = (F - f[k]) / (f[k + 1] - f[k])
    x = (1 - w) * branch.x[k] + w * branch.x[k + 1]
    lam = (1 - w) * branch.lam[k] + w * branch.lam[k + 1]
    fp, q, _ = transfer(problem, x, lam, force_problem.bc, "F_n", symmetric=force_problem.symmetric)
    fp = fp.with_parameter("F_n", fp.state.with_value("F_n", F))
    point = start_point(resolve(fp, options.theta), q, F, options)
    return fp, point.x, F, float((1 - w) * branch.s[k] + w * branch.s[k + 1])


def _stable_force_landing(name, branch, problem, F, force_problem, delta_problem, options, path):
    """The force-stable state at F_n = F on the branch (first in traversal order)."""
    tried = []
    for k in _crossings(branch, "F_n", F):
        try:
            fp, q, lam, s = _land_force(branch, problem, k, F, force_problem, options)
        except RuntimeError as exc:  # e.g. at a bifurcation point, where the force tangent is singular
            tried.append(f"rows {k}-{k + 1}: {exc}")
            continue
        st = _state(name, fp, q, lam, force_problem=force_problem, delta_problem=delta_problem, path=path, s=s)
        if st.n_negative_force == 0:
            return st
        tried.append(f"s = {s:.4g}: {st.n_negative_force} negative")
    raise RuntimeError(f"{name}: no force-stable state at F_n = {F:.6g} N/mm on the {path} path "
                       f"(crossings {tried or 'none'})")


def displacement_limit_points(sheared: Branch, s_es1: float) -> tuple[SpecialPoint | None, SpecialPoint]:
    """NDLP1 and NDLP2 on the delta-controlled sheared path (row 0: NB1; ES1 at arclength s_es1).

    NDLP2: the first limit point in delta met from ES1 in the direction in
    which F_n decreases (the return). NDLP1: where the delta-controlled path
    from EP1 loses stability, the first limit point after NB1 if the sheared
    path leaves NB1 delta-stable (NB1 supercritical in delta); None if it
    leaves NB1 delta-unstable: delta control then snaps at NB1 itself.
    """
    k = int(np.clip(np.searchsorted(sheared.s, s_es1) - 1, 0, len(sheared) - 2))
    f = sheared.monitor["F_n"]
    backwards = f[k + 1] > f[k]  # F_n grows with s at ES1: the return runs to smaller s
    folds = sheared.points("fold")
    ahead = [p for p in folds if (p.s < s_es1 if backwards else p.s > s_es1)]
    if not ahead:
        raise RuntimeError("no limit point in delta on the return from ES1 (NDLP2)")
    ndlp2 = ahead[-1] if backwards else ahead[0]
    if sheared.n_negative[1] != 0:
        return None, ndlp2
    first = folds[0]
    if first is ndlp2:
        raise RuntimeError("the sheared path leaves NB1 delta-stable but has no limit point before NDLP2")
    return first, ndlp2


def _columns(branch: Branch, problem: LatticeProblem, force_bc: LatticeBC, delta_bc: LatticeBC) -> dict:
    cols = {k: np.asarray(v) for k, v in branch.monitor.items()}
    cols.update(lam=branch.lam, s=branch.s)
    nf, nd = [], []
    for x, lam in zip(branch.x, branch.lam):
        nf.append(n_negative(*transfer(problem, x, lam, force_bc, "F_n")))
        nd.append(n_negative(*transfer(problem, x, lam, delta_bc, "delta")))
    cols["n_negative_force"], cols["n_negative_delta"] = np.array(nf), np.array(nd)
    cols["stable"] = cols["n_negative_force"] == 0
    return cols


def trace_active(tracer: Tracer, ep1: tuple[LatticeProblem, np.ndarray, float], opening: str,
                 options: ActiveOptions) -> ActivePath:
    """Active-nudging paths and named states of one force pair (module docstring)."""
    model, log = tracer.model, tracer.log
    geo, mu = model.spec.geometry, model.spec.material.mu
    kw = dict(opening=opening, half_angle_deg=options.half_angle_deg)
    delta_bc = model.boundary(opening_mode="control", **kw)
    force_bc = model.boundary(opening_mode="load", **kw)
    sym_d, q0, d0 = transfer(*ep1, delta_bc, "delta", symmetric=True)
    free_d = sym_d.with_parameter("delta", sym_d.state, symmetric=False)
    span = options.delta_span * 2 * geo.r
    base = tracer.options_for(ds=options.ds, ds_max=options.ds_max, max_steps=options.max_steps,
                              lam_min=d0 - span, lam_max=d0 + span, targets=())
    name = f"{opening} pair"
    # up to just past the first maximum of F_n (NB1 comes before it)
    f_unit = mu * geo.width * 1e-3  # a force scale: F_n/(mu L) = 1e-3
    up = tracer.trace(f"{name}: symmetric, delta up", StopWhen(sym_d, _turned(force_reading, 1.0, f_unit), "past the F_n maximum"),
                      q0, d0, base)
    down = tracer.trace(f"{name}: symmetric, delta down", sym_d, q0, d0, replace(base, ds=-options.ds))
    nb = [p for p in up.points("bp") if sym_d.symmetry_of(p.null_vector) == "antisymmetric"]
    if not nb:
        raise RuntimeError(f"{name}: no symmetry-breaking bifurcation with delta increasing from EP1 "
                           f"(up to delta = {up.lam[-1]:.4g} mm, stopped: {up.stop_reason})")
    nb1 = nb[0]
    # the sheared path, until F_n exceeds F_n(NB1) by half (past ES0)
    F_b = sym_d.readouts(nb1.x, nb1.lam)["F_n"]
    if F_b <= 0:
        raise RuntimeError(f"{name}: NB1 at F_n = {F_b:.4g} N/mm <= 0; the pair must push the hole open")
    a, b = tracer.switch(f"{name}: sheared from NB1", StopWhen(
        free_d, lambda p, q, lam: p.readouts(q, lam)["F_n"] > 1.5 * F_b, "past ES0"), nb1, base)
    sheared = a if np.nanmean(a.monitor["gamma"][1:]) > 0 else b

    fsym = LatticeProblem(model.assembler, force_bc, "F_n",
                          LatticeState({"u_a": sym_d.state.controls["u_a"]}, {"F_n": 0.0}), symmetric=True)
    ffree = fsym.with_parameter("F_n", fsym.state, symmetric=False)
    ctx = dict(force_problem=fsym, delta_problem=sym_d)
    states = {}
    fp0, qf0, _ = transfer(sym_d, q0, d0, force_bc, "F_n", symmetric=True)
    states["EP1"] = _state("EP1", fp0, qf0, 0.0, path="symmetric", s=0.0, **ctx)
    states["NB1"] = _state("NB1", sym_d, nb1.x, nb1.lam, stable_from=nb1.n_negative_before, critical="force",
                           path="symmetric", s=nb1.s, **ctx)
    F_nb1 = states["NB1"].F_n
    states["ES0"] = _stable_force_landing("ES0", sheared, free_d, F_nb1, ffree, sym_d, base, "sheared")
    states["ES1"] = _stable_force_landing("ES1", sheared, free_d, 0.0, ffree, sym_d, base, "sheared")
    ndlp1, ndlp2 = displacement_limit_points(sheared, states["ES1"].s)
    if ndlp1 is None:
        states["NDLP1"] = replace(states["NB1"], name="NDLP1", critical="delta",
                                  stable=bool(nb1.n_negative_before == 0))
    else:
        states["NDLP1"] = _state("NDLP1", free_d, ndlp1.x, ndlp1.lam, stable_from=ndlp1.n_negative_before,
                                 critical="delta", path="sheared", s=ndlp1.s, **ctx)
    states["NDLP2"] = _state("NDLP2", free_d, ndlp2.x, ndlp2.lam, stable_from=ndlp2.n_negative_after,
                             critical="delta", path="sheared", s=ndlp2.s, **ctx)

    # force control: from EP1 up through NB1; from ES1 down through NLP1
    f_scale = abs(F_nb1)
    force_opts = replace(base, lam_min=-np.inf, lam_max=1.5 * F_nb1, ds=options.ds)
    f_up = tracer.trace(f"{name}: force control from EP1", StopWhen(fsym, _turned(_parameter, 1.0, 0.05 * f_scale), "turned"), qf0, 0.0,
                        force_opts)
    es1 = states["ES1"]
    qes1 = restrict(force_bc, es1.u, fsym.state.controls)
    f_down = tracer.trace(f"{name}: force control from ES1", StopWhen(ffree, _turned(_parameter, -1.0, 0.05 * f_scale), "turned"), qes1, 0.0,
                          replace(force_opts, ds=-options.ds, lam_max=np.inf))
    nlp = f_down.points("fold")
    if not nlp:
        raise RuntimeError(f"{name}: no force limit point reversing F_n from ES1 (stopped: {f_down.stop_reason})")
    nlp1 = nlp[0]
    states["NLP1"] = _state("NLP1", ffree, nlp1.x, nlp1.lam, stable_from=nlp1.n_negative_before,
                            critical="force", path="sheared", s=np.nan, **ctx)
    states["EP0"] = _stable_force_landing("EP0", down, sym_d, states["NLP1"].F_n, fsym, sym_d, base, "symmetric")

    nb_force = [p for p in f_up.points("bp") if fsym.symmetry_of(p.null_vector) == "antisymmetric"]
    checks = {"NB1_force_control": None}
    if nb_force:
        r = fsym.readouts(nb_force[0].x, nb_force[0].lam)
        checks["NB1_force_control"] = {
            "F_n_rel_diff": abs(r["F_n"] - F_nb1) / f_scale,
            "delta_diff_mm": abs(r["delta"] - states["NB1"].delta)}
    checks["ES1_gamma"] = es1.gamma
    branches = {"symmetric_up": up, "symmetric_down": down, "sheared": sheared,
                "force_up": f_up, "force_down": f_down}
    problems = {"symmetric_up": sym_d, "symmetric_down": sym_d, "sheared": free_d,
                "force_up": fsym, "force_down": ffree}
    columns = {k: _columns(b, problems[k], force_bc, delta_bc) for k, b in branches.items()}
    log(f"[{name}] " + ", ".join(f"{k}: F_n = {v.F_n * 1e3:.2f} N/m, delta = {v.delta:.3f} mm, "
                                 f"gamma = {v.gamma:.3f}" for k, v in states.items()))
    return ActivePath(opening, options.eps, branches, problems, columns,
                      {k: states[k] for k in NAMED_STATES}, checks)


# -- control authority of a top-edge horizontal force ------------------------------------

def control_authority(spec: ModelSpec, options: ActiveOptions, log: Log) -> dict:
    """u_s-controlled paths under `bonded` BCs at eps (module docstring).

    From the symmetric state at u_s = 0, u_s is traced both ways to
    +-authority_gamma H. Returned: the equilibria of the free top edge on
    that path (zeros of F_s = dE/du_s, N/mm, with their free-shear
    stability), the largest |F_s| between the two sheared ones (the force a
    horizontal actuator needs to switch them), and the polarized symmetric
    state at the same eps for comparison (hole closure, mm).
    """
    model = LatticeModel(replace(spec, bc="bonded"))
    tracer = Tracer(model, options.landscape_options(), log)
    H, u_a = model.height, options.eps * model.height
    ctrl, free = model.boundary(shear="controlled"), model.boundary(shear="free")
    comp = model.problem("u_a", LatticeState({"u_a": 0.0, "u_s": 0.0}), bc=ctrl, symmetric=True)
    c = tracer.trace("bonded: compress at u_s = 0", comp, model.zero_state(ctrl), 0.0,
                     tracer.options_for(lam_max=u_a))
    shear = comp.with_parameter("u_s", LatticeState({"u_a": u_a, "u_s": 0.0}), symmetric=False)
    u_max = options.authority_gamma * H
    opts = tracer.options_for(lam_min=-u_max, lam_max=u_max, ds=options.ds, ds_max=options.ds_max,
                              max_steps=options.max_steps)
    pos = tracer.trace("bonded: u_s up", shear, c.x[-1], 0.0, opts)
    neg = tracer.trace("bonded: u_s down", shear, c.x[-1], 0.0, replace(opts, ds=-options.ds))
    rows = [(x, lam) for x, lam in zip(neg.x[::-1], neg.lam[::-1])] + list(zip(pos.x[1:], pos.lam[1:]))
    F_s, closure, nfree = [], [], []
    for x, lam in rows:
        u = shear.displacement(x, lam)
        F_s.append(ctrl.space.reaction("u_s", model.assembler.internal_force(u)))
        closure.append(ctrl.central_hole_distance_change(u))
        nfree.append(n_negative(*transfer(shear, x, lam, free, "u_a")))
    gamma = np.array([lam for _, lam in rows]) / H
    F_s, closure, nfree = np.array(F_s), np.array(closure), np.array(nfree)
    zeros = []
    for k in np.nonzero(F_s[:-1] * F_s[1:] <= 0)[0]:
        if F_s[k] == F_s[k + 1]:
            continue
        w = F_s[k] / (F_s[k] - F_s[k + 1])
        j = k if w < 0.5 else k + 1
        zeros.append({"gamma": float(gamma[k] + w * (gamma[k + 1] - gamma[k])),
                      "hole_closure_mm": float(closure[k] + w * (closure[k + 1] - closure[k])),
                      "stable_free_shear": bool(nfree[j] == 0)})
    stable_zeros = [z for z in zeros if z["stable_free_shear"] and abs(z["gamma"]) > 1e-6]
    between = np.zeros_like(gamma, dtype=bool)
    if len(stable_zeros) >= 2:
        lo, hi = min(z["gamma"] for z in stable_zeros), max(z["gamma"] for z in stable_zeros)
        between = (gamma >= lo) & (gamma <= hi)
    ep1 = symmetric_state(tracer)
    polarized = ep1[0].readouts(ep1[1], ep1[2])["hole_closure_mm"]
    mu_L = model.spec.material.mu * model.width
    return {
        "bc": "bonded, u_s controlled", "eps": options.eps,
        "F_s_zeros": zeros,
        "switching_force_N_per_m": float(np.abs(F_s[between]).max() * 1e3) if between.any() else None,
        "switching_force_bar": float(np.abs(F_s[between]).max() / mu_L) if between.any() else None,
        "path_hole_closure_range_mm": [float(closure.min()), float(closure.max())],
        "polarized_hole_closure_mm": float(polarized),
        "reaches_polarized_state": bool(any(abs(z["hole_closure_mm"] - polarized) < 0.05 * 2 * model.spec.geometry.r
                                            for z in zeros)),
        "explanation": ("u_s is mirror-odd and the polarized mode mirror-even: the top-edge force F_s "
                        "does work only on the antisymmetric (shear) coordinate. The u_s path through the "
                        "symmetric unpolarized state at u_s = 0 joins the two sheared modes (F_s = 0 at "
                        "both; force control snaps between them past the largest |F_s|), while the "
                        "polarized state is an isolated equilibrium with F_s = 0 by symmetry that no "
                        "u_s path from the sheared modes passes through."),
        "_columns": {"gamma": gamma, "F_s": F_s, "hole_closure_mm": closure,
                     "stable": nfree == 0},
    }


# -- outputs ----------------------------------------------------------------------------------

SNAPS_FORCE = (("NB1", "ES0"), ("NLP1", "EP0"))


def _delta_snap_target(path: ActivePath, name: str) -> tuple[float, float, float] | None:
    """(delta, F_n, gamma) of the delta-stable state at the delta of a delta-control snap point."""
    st = path.states[name]
    other = "sheared" if name == "NDLP1" else "symmetric_up"
    cols = path.columns[other]
    d, f, g, nd = cols["delta"], cols["F_n"], cols["gamma"], cols["n_negative_delta"]
    for k in range(len(d) - 1):
        if (d[k] - st.delta) * (d[k + 1] - st.delta) < 0 and nd[k] == 0 and nd[k + 1] == 0:
            w = (st.delta - d[k]) / (d[k + 1] - d[k])
            return st.delta, f[k] + w * (f[k + 1] - f[k]), g[k] + w * (g[k + 1] - g[k])
    return None


def active_figure(out: Path, path: ActivePath, mu_L: float, title: str) -> Path:
    """F_n against delta and against gamma; force-control stability coloured; snaps as arrows."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    tables = {k: {**v, "F_bar": v["F_n"] / mu_L} for k, v in path.columns.items()
              if k in ("symmetric_up", "symmetric_down", "sheared")}
    for ax, xkey, xlabel in ((axes[0], "delta", r"$\delta$ (mm)"), (axes[1], "gamma", r"$\gamma = u_s/H$")):
        plot_branches(ax, tables, xkey, "F_bar")
        for name, st in path.states.items():
            ax.plot(getattr(st, xkey), st.F_n / mu_L, "ko", ms=4, zorder=5)
            ax.annotate(name, (getattr(st, xkey), st.F_n / mu_L), xytext=(4, 4), textcoords="offset points",
                        fontsize=8)
        for a, b in SNAPS_FORCE:
            sa, sb = path.states[a], path.states[b]
            ax.annotate("", (getattr(sb, xkey), sb.F_n / mu_L), (getattr(sa, xkey), sa.F_n / mu_L),
                        arrowprops=dict(arrowstyle="->", color="crimson", lw=1.2))
        for name in ("NDLP1", "NDLP2"):
            target = _delta_snap_target(path, name)
            st = path.states[name]
            if target is not None:
                end = target[0] if xkey == "delta" else target[2]
                ax.annotate("", (end, target[1] / mu_L), (getattr(st, xkey), st.F_n / mu_L),
                            arrowprops=dict(arrowstyle="->", color="seagreen", lw=1.2, ls="--"))
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(r"$F_n/(\mu L)$")
        ax.grid(alpha=0.3)
    axes[0].plot([], [], color=STABLE_COLOUR, label="stable (force control)")
    axes[0].plot([], [], color=UNSTABLE_COLOUR, ls="--", label="unstable (force control)")
    axes[0].plot([], [], color="crimson", label="snap, force control")
    axes[0].plot([], [], color="seagreen", ls="--", label="snap, delta control")
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def authority_figure(out: Path, authority: dict, mu_L: float) -> Path:
    cols = authority["_columns"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    table = {"u_s path": {"gamma": cols["gamma"], "F_bar": cols["F_s"] / mu_L,
                          "closure": cols["hole_closure_mm"], "stable": cols["stable"]}}
    plot_branches(axes[0], table, "gamma", "F_bar")
    plot_branches(axes[1], table, "gamma", "closure")
    axes[1].axhline(authority["polarized_hole_closure_mm"], color="crimson", ls=":",
                    label="polarized symmetric state")
    axes[1].legend(fontsize=8)
    axes[0].set_ylabel(r"$F_s/(\mu L)$")
    axes[1].set_ylabel("central hole closure (mm)")
    for ax in axes:
        ax.set_xlabel(r"$\gamma = u_s/H$")
        ax.grid(alpha=0.3)
    fig.suptitle(f"top-edge shear control, bonded, eps = {authority['eps']:g} (colour: free-shear stability)")
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def run_active(spec: ModelSpec, options: ActiveOptions = ActiveOptions(), out: Path | None = None,
               log: Log = lambda s: None) -> dict:
    """Active nudging for each force pair (+ control authority); writes active.json, npz, figures to out."""
    t0 = time.perf_counter()
    model = LatticeModel(spec)
    tracer = Tracer(model, options.landscape_options(), log)
    mu, L = spec.material.mu, model.width
    ep1 = symmetric_state(tracer)
    paths = {o: trace_active(tracer, ep1, o, options) for o in options.openings}
    result = {**model.describe(), "eps": options.eps, "half_angle_deg": options.half_angle_deg}
    for o, p in paths.items():
        result[f"{o}_pair"] = {k: s.record(mu, L) for k, s in p.states.items()} | {"checks": p.checks}
    authority = control_authority(spec, options, log) if options.authority_gamma > 0 else None
    if authority is not None:
        result["control_authority"] = {k: v for k, v in authority.items() if not k.startswith("_")}
    result["options"] = asdict(options)
    result["wall_time_s"] = time.perf_counter() - t0
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "active.json", result)
        np.savez_compressed(out / "active_paths.npz", **{f"{o}/{b}/{c}": v for o, p in paths.items()
                                                         for b, t in p.columns.items() for c, v in t.items()})
        for o, p in paths.items():
            active_figure(out / f"active_{o}.png", p, mu * L,
                          f"active nudging, {o} pair, {spec.bc}, eps = {options.eps:g}, {model.mesh.n_dofs} DOFs")
            deformed_shapes(out / f"shapes_{o}.png", model.mesh,
                            {k: s.u for k, s in p.states.items() if k not in ("NDLP1",) or s.path == "sheared"},
                            f"named states, {o} pair")
        if authority is not None:
            authority_figure(out / "authority.png", authority, mu * L)
    log(f"active nudging done in {result['wall_time_s']:.1f} s")
    return result

