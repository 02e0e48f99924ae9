"""The robot's lattice: a passively nudged design, checked by its landscape (docs/physics.md).

Design (`run_design`, for the spec's BCs; the robot's are `bonded`):

1. the cusp of the symmetric-mode nudge for these BCs and this mesh
   (`cusp.run_cusp`, or an earlier run's folder): eta_cusp and the unit mode;
2. the symmetric nudge at ``cusp_factor`` times the cusp amplitude (beyond
   the cusp the symmetric mode is the natural response to compression);
3. a shear bias: the baseline lattice's B1 mode (antisymmetric critical mode
   of its fundamental path, unit norm), oriented so that the top edge moves
   by ``shear_sign`` in x, at ``bias_fraction`` times the symmetric eta. It
   breaks the mirror symmetry so the lattice always shears the same way; it
   does not change the central hole's height (antisymmetric field).

Checks on the nudged lattice, all in the full space (the bias breaks the
mirror symmetry), with free shear and stability from the inertia:

* natural path: compression from eps = 0 to eps_max (or contact) is stable
  throughout, has no bifurcation or limit point and stays symmetric
  (|gamma| <= symmetric_gamma_max, a sheared state has |gamma| ~ 0.1);
* rest: at eps_rest with F_n = 0 (no force pair) the state on that path is
  stable and symmetric (the rest state EP1);
* switching by the spread force pair (+-half_angle_deg arcs) from EP1 at
  eps_rest: the delta-controlled path (delta up from EP1) reaches a sheared
  state with gamma of the designed sign (sign * gamma >= sheared_gamma_min);
  it is delta-stable with no limit point or bifurcation up to there, so
  reversing delta retraces it back to EP1. Read as force control (F_n the
  bellow's force): the forward switching force F_sw (the first limit point
  in F_n, where EP1's path loses force stability; named NB1 as in
  `fe_surrogate.studies.active`, though the bias turns that pitchfork into a limit
  point), the sheared state ES0
  at F_sw it snaps to, the sheared state ES1 at F_n = 0 if it is stable
  there (bistable: the return then needs a closing force), the return force
  F_ret (the limit point bounding ES0's stable segment on the release
  side, NLP1) and the symmetric state EP0 at F_ret on EP1's stable segment
  it snaps back to (then, released, it rests in EP1).

Units: mm, N/mm (force per unit depth; N/m in records ``*_N_per_m``),
F_bar = F_n/(mu L), gamma = u_s/H, eps = u_a/H. The nudge's eta is in mm on
the mesh it refers to; its mesh-independent measure is the change of the
central hole's top-to-bottom distance (mm, % of 2r).

Output (`save_design`, `load_design`): ``<name>.npz`` (the unit nudge fields
and the baseline nodes, plain float arrays) and ``<name>.json`` (format tag,
version, model spec, nudges, cusp, checks, the npz's SHA-256), plus a figure
``<name>.png`` and the cusp run in ``<name>_cusp/`` (unless reused).
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from fe_surrogate.studies.active import StopWhen, force_reading, n_negative, transfer
from fe_surrogate.continuation import Branch
from fe_surrogate.studies.cusp import CuspOptions, run_cusp
from fe_surrogate.studies.figures import deformed_shapes, plot_branches, plt
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.numerics.jsonio import write_json
from fe_surrogate.studies.landscape import check_path_resolution, LandscapeOptions, Tracer, contact_eps, first_critical_point, trace_fundamental
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.fem.material import NeoHookean
from fe_surrogate.fem.mesh import Mesh, MeshOptions, lattice_mesh
from fe_surrogate.fem.model import LatticeModel, ModelSpec
from fe_surrogate.studies.nudge import SYMMETRY_TOL, Nudge, antisymmetric_fraction, nudged_mesh

__all__ = ["DESIGN_FORMAT", "DESIGN_VERSION", "Design", "DesignOptions", "load_design", "run_design",
           "save_design"]

Log = Callable[[str], None]
DESIGN_FORMAT = "crawler-lattice-design"
DESIGN_VERSION = 1
_NODE_TOL = 1e-9  # mm: the mesher must reproduce the baseline nodes the fields refer to


@dataclass(frozen=True)
class DesignOptions:
    """Settings of the design procedure (module docstring).

    name: names the output files (an identifier).
    cusp_factor: symmetric nudge amplitude over the cusp's (> 1: beyond it).
    bias_fraction: shear-bias eta over the symmetric eta (>= 0).
    shear_sign: +1 or -1, the designed sign of gamma in the sheared mode.
    eps_rest: compression of the rest state (the robot's glide spacing).
    eps_max: end of the natural-path check.
    half_angle_deg: arcs of the spread force pair (deg).
    symmetric_gamma_max: |gamma| up to which a state counts as symmetric.
    sheared_gamma_min: |gamma| from which a state counts as sheared.
    delta_span: the active paths stay within delta_EP1 +- delta_span * 2r.
    ds, ds_max: arclength steps of the active paths (RMS nodal displacement, mm).
    newton_rtol: corrector tolerance relative to mu L (N/mm).
    max_steps: per traced path.
    cusp: options of the cusp run; cusp_from: folder of an earlier `run_cusp`
        with the same spec (cusp.json, nudge.npz/.json) to reuse instead.
    """

    name: str = "robot_design"
    cusp_factor: float = 1.25
    bias_fraction: float = 0.05
    shear_sign: int = 1
    eps_rest: float = 0.06
    eps_max: float = 0.1
    half_angle_deg: float = 15.0
    symmetric_gamma_max: float = 0.02
    sheared_gamma_min: float = 0.05
    delta_span: float = 1.0
    ds: float = 0.05
    ds_max: float = 0.2
    newton_rtol: float = 1e-9
    max_steps: int = 400
    cusp: CuspOptions = field(default_factory=lambda: CuspOptions(past_cusp=False))
    cusp_from: str | None = None

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise ValueError(f"name must be an identifier (it names files), got {self.name!r}")
        if not (math.isfinite(self.cusp_factor) and self.cusp_factor > 1):
            raise ValueError(f"cusp_factor must be > 1 (a nudge beyond the cusp), got {self.cusp_factor}")
        if not (math.isfinite(self.bias_fraction) and 0 <= self.bias_fraction < 1):
            raise ValueError(f"bias_fraction must lie in [0, 1), got {self.bias_fraction}")
        if self.shear_sign not in (1, -1):
            raise ValueError(f"shear_sign must be +1 or -1, got {self.shear_sign!r}")
        if not 0 < self.eps_rest < self.eps_max < 0.5:
            raise ValueError(f"need 0 < eps_rest < eps_max < 0.5, got {self.eps_rest}, {self.eps_max}")
        if not 0 < self.half_angle_deg < 90:
            raise ValueError(f"half_angle_deg must lie in (0, 90), got {self.half_angle_deg}")
        if not 0 < self.symmetric_gamma_max < self.sheared_gamma_min:
            raise ValueError(f"need 0 < symmetric_gamma_max < sheared_gamma_min, got "
                             f"{self.symmetric_gamma_max}, {self.sheared_gamma_min}")
        if not self.delta_span > 0:
            raise ValueError(f"delta_span must be > 0, got {self.delta_span}")
        check_path_resolution(self.ds, self.ds_max, self.newton_rtol, self.max_steps)

    def landscape_options(self) -> LandscapeOptions:
        return LandscapeOptions(eps_max=self.eps_max, sheared_samples=(self.eps_rest,),
                                symmetric_samples=(self.eps_rest,), homotopy_eps=self.eps_rest,
                                newton_rtol=self.newton_rtol, max_steps=self.max_steps)


# -- the design record -------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Design:
    """A nudged lattice: the baseline mesh of ``spec`` moved by the sum of the nudges.

    name: label (names the files); spec: the model it was designed on (its
    mesh options fix the mesh the unit fields live on; bc the BCs of the
    design); nudges: the imperfections (`Nudge`, eta in mm on that mesh);
    baseline_nodes: (N, 2) nodes of the un-nudged mesh (mm), to check that the
    mesher still reproduces them; cusp: the cusp record the symmetric nudge is
    relative to; checks: the landscape checks (module docstring).
    """

    name: str
    spec: ModelSpec
    nudges: tuple[Nudge, ...]
    baseline_nodes: np.ndarray = field(repr=False)
    cusp: dict = field(default_factory=dict, repr=False)
    checks: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        nodes = np.array(self.baseline_nodes, dtype=float)
        if nodes.ndim != 2 or nodes.shape[1] != 2 or not np.all(np.isfinite(nodes)):
            raise ValueError(f"Design.baseline_nodes must be finite with shape (N, 2), got {nodes.shape}")
        nudges = tuple(self.nudges)
        for n in nudges:
            if not isinstance(n, Nudge) or n.field.shape != nodes.shape:
                raise ValueError("Design.nudges must be Nudge records on the baseline mesh's nodes")
        nodes.setflags(write=False)
        object.__setattr__(self, "baseline_nodes", nodes)
        object.__setattr__(self, "nudges", nudges)

    def mesh(self) -> Mesh:
        """The nudged mesh (ValueError if the mesher no longer reproduces the baseline nodes)."""
        base = lattice_mesh(self.spec.geometry, self.spec.mesh)
        if base.nodes.shape != self.baseline_nodes.shape or \
                not np.allclose(base.nodes, self.baseline_nodes, rtol=0.0, atol=_NODE_TOL):
            raise ValueError(f"design {self.name!r}: the mesh built from its mesh options differs from the "
                             "baseline nodes it was designed on (mesher changed?)")
        return nudged_mesh(base, self.nudges)

    def model(self, spec: ModelSpec | None = None) -> LatticeModel:
        """The FE model of the nudged lattice; spec (default: the design's) may change the BCs
        or the material but must have the design's geometry and mesh options."""
        spec = self.spec if spec is None else spec
        if spec.geometry != self.spec.geometry or spec.mesh != self.spec.mesh:
            raise ValueError(f"design {self.name!r} lives on geometry {self.spec.geometry} and mesh "
                             f"{self.spec.mesh}, not {spec.geometry} / {spec.mesh}")
        return LatticeModel(spec, mesh=self.mesh())

    def is_mirror_symmetric(self) -> bool:
        """True when every nudge field is mirror-symmetric about x = L/2 (the robot's bias is not).

        The fields are judged on the un-nudged mesh: the nudged mesh of a biased
        design is itself not mirror-symmetric, so its nodes have no mirror images."""
        mesh = lattice_mesh(self.spec.geometry, self.spec.mesh)
        return all(n.eta == 0 or antisymmetric_fraction(mesh, n.field) <= SYMMETRY_TOL for n in self.nudges)

    def displacement(self) -> np.ndarray:
        """Sum of the nudges' displacements (N, 2), mm."""
        return sum((n.displacement() for n in self.nudges), np.zeros_like(self.baseline_nodes))

    def describe(self) -> dict:
        return {"name": self.name, "bc": self.spec.bc,
                "nudge": [n.summary() for n in self.nudges] if self.nudges else "none"}


def baseline_design(spec: ModelSpec) -> Design:
    """The un-nudged lattice of ``spec`` as a design (name "baseline")."""
    return Design("baseline", spec, (), lattice_mesh(spec.geometry, spec.mesh).nodes)


def _spec_record(spec: ModelSpec) -> dict:
    return {"bc": spec.bc, "geometry": asdict(spec.geometry), "mesh_options": asdict(spec.mesh),
            "material": {"mu_MPa": spec.material.mu, "nu": spec.material.nu}}


def _spec_from_record(d: dict) -> ModelSpec:
    return ModelSpec(geometry=LatticeGeometry(**d["geometry"]), mesh=MeshOptions(**d["mesh_options"]),
                     material=NeoHookean(mu=d["material"]["mu_MPa"], nu=d["material"]["nu"]), bc=d["bc"])


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _base(path) -> Path:
    p = Path(path)
    return p.with_suffix("") if p.suffix in (".json", ".npz") else p


def save_design(design: Design, path, extra: dict | None = None) -> tuple[Path, Path]:
    """Write ``path.npz`` (arrays ``baseline_nodes``, ``nudge_<i>``) and ``path.json`` (header)."""
    base = _base(path)
    base.parent.mkdir(parents=True, exist_ok=True)
    npz, header = base.with_suffix(".npz"), base.with_suffix(".json")
    np.savez_compressed(npz, baseline_nodes=design.baseline_nodes,
                        **{f"nudge_{i}": n.field for i, n in enumerate(design.nudges)})
    record = {"format": DESIGN_FORMAT, "version": DESIGN_VERSION, "name": design.name,
              "arrays": {"file": npz.name, "sha256": _sha256(npz),
                         "baseline_nodes": "(N, 2) mm, the un-nudged mesh",
                         "nudge_<i>": "(N, 2) unit-norm field of nudges[i]; x = x0 + sum_i eta_i field_i"},
              "model": _spec_record(design.spec),
              "nudges": [{**n.summary(), "array": f"nudge_{i}"} for i, n in enumerate(design.nudges)],
              "cusp": design.cusp, "checks": design.checks, **(extra or {})}
    write_json(header, record)
    return npz, header


def load_design(path) -> Design:
    """The design saved by `save_design` at path (``.json``, ``.npz`` or the common base).

    Raises ValueError with the reason for a file that is missing, not a design
    of this format and version, or whose arrays are corrupt or do not match
    the header.
    """
    base = _base(path)
    header, npz = base.with_suffix(".json"), base.with_suffix(".npz")
    for p in (header, npz):
        if not p.is_file():
            raise ValueError(f"{p}: no such design file (a design is a .json header plus a .npz)")
    try:
        d = json.loads(header.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{header}: not a lattice design header (invalid JSON: {exc})") from None
    if not isinstance(d, dict) or d.get("format") != DESIGN_FORMAT:
        raise ValueError(f"{header}: not a lattice design (format {d.get('format') if isinstance(d, dict) else None!r},"
                         f" expected {DESIGN_FORMAT!r})")
    if d.get("version") != DESIGN_VERSION:
        raise ValueError(f"{header}: design format version {d.get('version')!r}, this code reads {DESIGN_VERSION}")
    if not isinstance(d.get("arrays"), dict) or "sha256" not in d["arrays"]:
        raise ValueError(f"{header}: incomplete design (no SHA-256 of its arrays)")
    if _sha256(npz) != d["arrays"]["sha256"]:
        raise ValueError(f"{npz}: SHA-256 differs from the header's: the arrays are corrupt or belong to "
                         "another design")
    try:
        with np.load(npz, allow_pickle=False) as data:
            arrays = {k: np.array(data[k]) for k in data.files}
    except Exception as exc:  # noqa: BLE001 - any failure to read the archive is a corrupt file
        raise ValueError(f"{npz}: cannot read the design arrays ({type(exc).__name__}: {exc})") from None
    try:
        nudges = tuple(Nudge(n["mode"], n["source_eps"], n["eta"], n["mesh"], n["closure_per_eta_mm"],
                             n["hole_diameter_mm"], arrays[n["array"]]) for n in d["nudges"])
        return Design(d["name"], _spec_from_record(d["model"]), nudges, arrays["baseline_nodes"],
                      d.get("cusp", {}), d.get("checks", {}))
    except KeyError as exc:
        raise ValueError(f"{header}: incomplete design (missing {exc})") from None


# -- the procedure -------------------------------------------------------------------------------

def _cusp(spec: ModelSpec, options: DesignOptions, out: Path, log: Log) -> tuple[dict, Nudge]:
    """The cusp record and the unit symmetric mode (eta at the cusp), computed or reused."""
    if options.cusp_from is None:
        folder = out / f"{options.name}_cusp"
        result = run_cusp(spec, options.cusp, folder, log)
    else:
        folder = Path(options.cusp_from)
        result = json.loads((folder / "cusp.json").read_text())
        if result.get("bc") != spec.bc or result.get("mesh", {}).get("options") != asdict(spec.mesh):
            raise ValueError(f"{folder}/cusp.json is the cusp of bc {result.get('bc')!r} on mesh "
                             f"{result.get('mesh', {}).get('options')}, not of {spec.bc!r} on {asdict(spec.mesh)}")
    mode = Nudge.load(folder / "nudge")
    if not (result["eta_cusp"] > 0 and mode.closure_mm < 0 and mode.eta == result["eta_cusp"]):
        raise RuntimeError(f"{folder}: the cusp nudge must squash the central hole at eta_cusp > 0 "
                           f"(eta {mode.eta}, eta_cusp {result['eta_cusp']}, closure {mode.closure_mm} mm)")
    keys = ("eta_cusp", "eta_unit", "hole_closure_mm", "hole_closure_pct", "eps_cusp", "sigma_cusp", "bc",
            "baseline_B1")
    return {**{k: result[k] for k in keys}, "mode_eps": mode.source_eps, "folder": str(folder)}, mode


def _b1_mode(spec: ModelSpec, options: DesignOptions, eps_b1: float, log: Log) -> tuple[np.ndarray, dict]:
    """Nodal field (N, 2) of the baseline B1 mode (antisymmetric) and a record of B1.

    eps_b1: B1 as the cusp run found it; the fundamental path is traced to 1.25 eps_b1.
    """
    model = LatticeModel(spec)
    eps_end = 1.25 * eps_b1
    tracer = Tracer(model, replace(options.landscape_options(), eps_max=eps_end, sheared_samples=(eps_end,),
                                   symmetric_samples=(eps_end,), homotopy_eps=eps_end), log)
    fundamental, problem = trace_fundamental(tracer)
    b1 = first_critical_point(fundamental)
    if b1.kind != "bp" or problem.symmetry_of(b1.null_vector) != "antisymmetric":
        raise RuntimeError(f"baseline B1 is not a symmetry-breaking pitchfork ({b1.kind}, "
                           f"{problem.symmetry_of(b1.null_vector)} mode)")
    u = (problem.space.T @ b1.null_vector).reshape(model.mesh.n_nodes, 2)
    return u, {"eps": float(b1.lam / model.height), "sigma": float(problem.readouts(b1.x, b1.lam)["sigma"])}


def design_nudges(spec: ModelSpec, options: DesignOptions, mode: Nudge, b1_field: np.ndarray
                  ) -> tuple[Nudge, Nudge, dict]:
    """The symmetric nudge (cusp_factor x the cusp's eta) and the oriented shear bias, with its effect.

    The bias is the B1 field signed so that the top edge's u_x has the sign
    shear_sign, at eta = bias_fraction x the symmetric eta.
    """
    mesh = lattice_mesh(spec.geometry, spec.mesh)
    symmetric = mode.with_eta(options.cusp_factor * mode.eta)
    top = np.asarray(mesh.node_sets["top"])
    shift = float(np.mean(b1_field[top, 0]))
    if shift == 0:
        raise RuntimeError("the B1 mode does not move the top edge: it cannot bias the shear")
    oriented = np.sign(shift) * options.shear_sign * np.asarray(b1_field).ravel()
    bias = Nudge.from_displacement("B1_mode", oriented, mesh, options.bias_fraction * symmetric.eta,
                                   mesh_options=asdict(spec.mesh))
    du = bias.displacement()
    effect = {"top_edge_shift_mm": float(np.mean(du[top, 0])),
              "max_nodal_displacement_mm": float(np.abs(du).max()),
              "hole_closure_mm": bias.closure_mm,
              "antisymmetric_fraction": antisymmetric_fraction(mesh, bias.field)}
    return symmetric, bias, effect


def _natural_path(tracer: Tracer, options: DesignOptions) -> tuple[Branch, dict, object]:
    model = tracer.model
    H = model.height
    problem = model.problem("u_a", LatticeState({"u_a": 0.0}))
    branch = tracer.trace("natural path", problem, model.zero_state(), 0.0,
                          tracer.options_for(targets=(options.eps_rest * H,)))
    m = branch.monitor
    critical = [p for p in branch.special_points if p.kind in ("bp", "fold")]
    k = int(np.argmax(np.abs(m["gamma"])))
    rec = {"eps_end": float(m["eps"][-1]), "stop_reason": branch.stop_reason, "contact_eps": contact_eps(branch),
           "critical_points": [{"kind": p.kind, "eps": float(p.lam / H)} for p in critical],
           "all_stable": bool(np.all(branch.n_negative == 0)),
           "max_abs_gamma": float(abs(m["gamma"][k])), "eps_at_max_abs_gamma": float(m["eps"][k]),
           "hole_closure_end_mm": float(m["hole_closure_mm"][-1])}
    rec["passed"] = bool(not critical and rec["all_stable"] and rec["max_abs_gamma"] <= options.symmetric_gamma_max
                         and branch.stop_reason in ("lam_max", "contact") and rec["eps_end"] > options.eps_rest)
    return branch, rec, problem


def _rest_state(branch: Branch, problem, options: DesignOptions, model: LatticeModel):
    H, two_r = model.height, 2 * model.spec.geometry.r
    hits = [p for p in branch.points("target") if abs(p.lam - options.eps_rest * H) <= 1e-9 * H]
    if not hits:
        raise RuntimeError(f"the natural path did not reach eps_rest = {options.eps_rest} "
                           f"(stopped: {branch.stop_reason})")
    p = hits[0]
    r = problem.readouts(p.x, p.lam)
    nneg = n_negative(problem, p.x, p.lam)
    rec = {"eps": float(r["eps"]), "F_n": 0.0, "gamma": float(r["gamma"]), "sigma": float(r["sigma"]),
           "energy_J_per_m": float(r["energy"]), "hole_closure_mm": float(r["hole_closure_mm"]),
           "hole_closure_pct": float(100 * r["hole_closure_mm"] / two_r), "n_negative": nneg}
    rec["passed"] = bool(nneg == 0 and abs(rec["gamma"]) <= options.symmetric_gamma_max)
    return p.x, p.lam, rec


def _vertex(s: np.ndarray, y: np.ndarray, k: int) -> float:
    """Extreme value of y near row k: the vertex of the parabola through rows k-1, k, k+1."""
    if k == 0 or k == len(y) - 1:
        return float(y[k])
    c = np.polyfit(s[k - 1:k + 2] - s[k], y[k - 1:k + 2], 2)
    return float(c[2] - c[1] ** 2 / (4 * c[0])) if c[0] != 0 else float(y[k])


def _segment(stable: np.ndarray, k: int) -> tuple[int, int]:
    """Rows [lo, hi] of the run of equal stability containing row k."""
    lo, hi = k, k
    while lo > 0 and stable[lo - 1] == stable[k]:
        lo -= 1
    while hi < len(stable) - 1 and stable[hi + 1] == stable[k]:
        hi += 1
    return lo, hi


def _crossing(cols: dict, rows: range, value: float) -> dict | None:
    """First crossing of F_n = value between consecutive force-stable rows in ``rows``: the
    columns F_n, delta, gamma interpolated linearly, and ``row``, the nearer of the two rows."""
    f, stable = cols["F_n"], cols["stable"]
    for k in rows:
        if k + 1 < len(f) and stable[k] and stable[k + 1] and (f[k] - value) * (f[k + 1] - value) <= 0 \
                and f[k] != f[k + 1]:
            w = (value - f[k]) / (f[k + 1] - f[k])
            rec = {c: float(cols[c][k] + w * (cols[c][k + 1] - cols[c][k])) for c in ("F_n", "delta", "gamma")}
            return {**rec, "row": int(k if w < 0.5 else k + 1)}
    return None


def _past_peak_then_above(margin: float) -> Callable:
    """Test for the delta-up path: true once F_n, after falling more than margin
    (N/mm) below its first maximum, exceeds 1.5 x that maximum (past the forward
    snap's landing)."""
    peak, past = [-np.inf], [False]

    def test(problem, q, lam) -> bool:
        F = force_reading(problem, q, lam)
        if not past[0]:
            peak[0] = max(peak[0], F)
            past[0] = peak[0] - F > margin
            return False
        return F > 1.5 * peak[0]

    return test


def _columns(branch: Branch, problem, force_bc) -> dict:
    cols = {k: np.asarray(branch.monitor[k]) for k in ("F_n", "delta", "gamma", "hole_closure_mm", "eps")}
    cols["s"], cols["n_negative_delta"] = branch.s, branch.n_negative
    cols["n_negative_force"] = np.array([n_negative(*transfer(problem, x, lam, force_bc, "F_n"))
                                         for x, lam in zip(branch.x, branch.lam)])
    cols["stable"] = cols["n_negative_force"] == 0
    return cols


def _switching(tracer: Tracer, x_rest, lam_rest, rest_problem, options: DesignOptions
               ) -> tuple[dict, dict[str, dict], dict[str, np.ndarray]]:
    """Switching check by the spread pair from EP1 (module docstring): record, path columns, states (u)."""
    model = tracer.model
    mu_L = model.spec.material.mu * model.width
    kw = dict(opening="spread", half_angle_deg=options.half_angle_deg)
    delta_bc, force_bc = model.boundary(opening_mode="control", **kw), model.boundary(opening_mode="load", **kw)
    dp, q0, d0 = transfer(rest_problem, x_rest, lam_rest, delta_bc, "delta")
    span = options.delta_span * 2 * model.spec.geometry.r
    base = tracer.options_for(ds=options.ds, ds_max=options.ds_max, max_steps=options.max_steps,
                              lam_min=d0 - span, lam_max=d0 + span, targets=())
    up = tracer.trace("spread pair: delta up from EP1",
                      StopWhen(dp, _past_peak_then_above(2e-4 * mu_L), "past the forward landing"), q0, d0, base)
    cols = {"up": _columns(up, dp, force_bc)}
    c = cols["up"]
    sign, F, g = options.shear_sign, c["F_n"], c["gamma"]
    rec: dict = {"pair": f"spread, +-{options.half_angle_deg:g} deg", "delta_EP1_mm": float(d0),
                 "EP1": {"gamma": float(g[0]), "n_negative_force": int(c["n_negative_force"][0])}}

    # delta control: reaching the designed sheared state, reversibly
    sheared_rows = np.nonzero(sign * g >= options.sheared_gamma_min)[0]
    wrong_rows = np.nonzero(-sign * g >= options.sheared_gamma_min)[0]
    reached = int(sheared_rows[0]) if sheared_rows.size else None
    critical = [p for p in up.special_points if p.kind in ("bp", "fold")]
    k_max = int(np.argmax(sign * g))
    rec["delta_control"] = {
        "reaches_designed_shear": bool(reached is not None and (not wrong_rows.size or wrong_rows[0] > reached)),
        "delta_at_sheared_mm": None if reached is None else float(c["delta"][reached]),
        "max_designed_gamma": float(g[k_max]), "delta_at_max_gamma_mm": float(c["delta"][k_max]),
        "critical_points_before": [{"kind": p.kind, "delta_mm": float(p.lam)} for p in critical
                                   if reached is None or p.index <= reached],
        "delta_stable_until_sheared": bool(reached is not None and np.all(c["n_negative_delta"][:reached + 1] == 0)),
        "stop_reason": up.stop_reason}
    dc = rec["delta_control"]
    dc["reversible"] = bool(dc["reaches_designed_shear"] and dc["delta_stable_until_sheared"]
                            and not dc["critical_points_before"])

    # force control (F_n the bellow's force)
    stable = c["stable"]
    u_of = lambda k: dp.displacement(up.x[k], up.lam[k])  # noqa: E731
    states = {"EP1": u_of(0)}
    lo0, hi0 = _segment(stable, 0)
    fc: dict = {"EP1_force_stable": bool(stable[0])}
    ok = bool(stable[0]) and hi0 < len(F) - 1
    if ok:  # forward: EP1's stable segment ends at the limit point NB1; the snap lands on ES0
        k_peak = lo0 + int(np.argmax(F[lo0:hi0 + 2]))
        F_sw = _vertex(c["s"], F, k_peak)
        es0 = _crossing(c, range(hi0 + 1, len(F) - 1), F_sw)
        fc["NB1"] = _force_record(F_sw, float(c["delta"][k_peak]), float(g[k_peak]), mu_L)
        fc["ES0"] = None if es0 is None else _force_record(es0["F_n"], es0["delta"], es0["gamma"], mu_L)
        ok = es0 is not None and sign * es0["gamma"] >= options.sheared_gamma_min
    if ok:  # release: along ES0's stable segment with F_n falling, to ES1 (F_n = 0) or its end NLP1
        k0 = es0["row"]
        states["ES0"] = u_of(k0)
        lo, hi = _segment(stable, k0)
        backwards = F[min(k0 + 1, hi)] >= F[max(k0 - 1, lo)]
        end = lo if backwards else hi
        es1 = _crossing(c, range(lo, k0) if backwards else range(k0, hi), 0.0)
        fc["ES1"] = None if es1 is None else _force_record(es1["F_n"], es1["delta"], es1["gamma"], mu_L)
        fc["bistable_at_rest"] = es1 is not None
        if es1 is not None:
            states["ES1"] = u_of(es1["row"])
        at_path_end = end in (0, len(F) - 1)
        F_ret = float(F[end]) if at_path_end else _vertex(c["s"], F, end)
        fc["NLP1"] = {**_force_record(F_ret, float(c["delta"][end]), float(g[end]), mu_L), "path_end": at_path_end}
        fc["return_needs_closing_force"] = bool(F_ret < 0)
        if F_ret >= 0:  # the return snap lands on EP1's stable segment at F_ret
            ep0 = _crossing(c, range(lo0, hi0), F_ret)
        else:
            below = StopWhen(dp, lambda p, q, lam: force_reading(p, q, lam) < 1.5 * F_ret,
                             "below the return force")
            down = tracer.trace("spread pair: delta down from EP1", below, q0, d0, replace(base, ds=-options.ds))
            cols["down"] = _columns(down, dp, force_bc)
            ep0 = _crossing(cols["down"], range(*_segment(cols["down"]["stable"], 0)), F_ret)
        fc["EP0"] = None if ep0 is None else _force_record(ep0["F_n"], ep0["delta"], ep0["gamma"], mu_L)
        ok = not at_path_end and ep0 is not None and abs(ep0["gamma"]) <= options.symmetric_gamma_max
    fc["switches_and_returns"] = bool(ok)
    rec["force_control"] = fc
    rec["passed"] = bool(dc["reaches_designed_shear"] and (dc["reversible"] or fc["switches_and_returns"]))
    return rec, cols, states


def _force_record(F: float, delta: float, gamma: float, mu_L: float) -> dict:
    return {"F_n_N_per_m": F * 1e3, "F_bar": F / mu_L, "delta_mm": delta, "gamma": gamma}


def run_design(spec: ModelSpec, options: DesignOptions = DesignOptions(), out: Path = Path("assets"),
               log: Log = lambda s: None, figures: Path | None = None) -> dict:
    """Design the nudged lattice, check it by its landscape, save it to ``out`` (module docstring).

    figures: folder of the design's figures (default ``out``; the CLI keeps
    them out of assets/). The cusp run, which the record refers to, is kept
    in ``out/<name>_cusp``. Returns the JSON header written to ``out/<name>.json`` (with ``passed``:
    all checks hold). Raises RuntimeError if a stage cannot be computed.
    """
    t0 = time.perf_counter()
    out = Path(out)
    figures = out if figures is None else Path(figures)
    out.mkdir(parents=True, exist_ok=True)
    figures.mkdir(parents=True, exist_ok=True)
    cusp, mode = _cusp(spec, options, out, log)
    log(f"cusp ({spec.bc}): eta = {cusp['eta_cusp']:.6g} mm, hole closure {cusp['hole_closure_mm']:.5f} mm "
        f"({cusp['hole_closure_pct']:.4f} % of 2r), eps = {cusp['eps_cusp']:.6f}")
    b1_field, b1 = _b1_mode(spec, options, cusp["baseline_B1"]["eps"], log)
    symmetric, bias, effect = design_nudges(spec, options, mode, b1_field)
    base_mesh = lattice_mesh(spec.geometry, spec.mesh)
    design = Design(options.name, spec, (symmetric, bias), base_mesh.nodes, cusp)
    model = LatticeModel(spec, mesh=design.mesh())
    log(f"symmetric nudge eta = {symmetric.eta:.6g} mm (closure {symmetric.closure_mm:.5f} mm, "
        f"{symmetric.closure_pct:.4f} % of 2r); shear bias eta = {bias.eta:.6g} mm "
        f"(top edge shifted by {effect['top_edge_shift_mm']:+.5f} mm)")

    tracer = Tracer(model, options.landscape_options(), log)
    natural, nat_rec, problem = _natural_path(tracer, options)
    x_rest, lam_rest, rest_rec = _rest_state(natural, problem, options, model)
    switching, cols, states = _switching(tracer, x_rest, lam_rest, problem, options)
    cols["natural"] = {k: np.asarray(natural.monitor[k]) for k in ("eps", "sigma", "gamma", "hole_closure_mm")}
    cols["natural"]["stable"] = natural.n_negative == 0
    rest_rec["gamma_sign_as_designed"] = bool(np.sign(rest_rec["gamma"]) == options.shear_sign)
    checks = {"natural_path": nat_rec, "rest": rest_rec, "switching": switching,
              "passed": bool(nat_rec["passed"] and rest_rec["passed"] and switching["passed"])}
    design = replace(design, checks=checks)
    extra = {"baseline_B1": b1, "design": {
        "cusp_factor": options.cusp_factor, "bias_fraction": options.bias_fraction,
        "shear_sign": options.shear_sign, "symmetric_nudge": symmetric.summary(),
        "bias_nudge": {**bias.summary(), "fraction_of_symmetric_eta": options.bias_fraction, **effect}},
        "mesh": model.describe()["mesh"], "options": asdict(options), "passed": checks["passed"],
        "wall_time_s": time.perf_counter() - t0}
    save_design(design, out / options.name, extra)
    design_figure(figures / f"{options.name}.png", cols, switching, model.spec.material.mu * model.width,
                  f"{options.name}: {spec.bc}, {model.mesh.n_dofs} DOFs, symmetric nudge {options.cusp_factor:g}"
                  f" x cusp ({symmetric.closure_pct:.3f} % of 2r), bias {options.bias_fraction:g}")
    deformed_shapes(figures / f"{options.name}_shapes.png", model.mesh, states,
                    f"{options.name}, eps = {options.eps_rest:g}")
    record = json.loads((out / f"{options.name}.json").read_text())
    log(f"design {'passed' if checks['passed'] else 'FAILED'} its checks; wrote {out}/{options.name}.json/.npz "
        f"({record['wall_time_s']:.1f} s)")
    return record


def design_figure(path: Path, cols: dict, switching: dict, mu_L: float, title: str) -> Path:
    """Natural path (gamma, hole closure against eps) and the switching path (F_bar against delta, gamma)."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    plot_branches(axes[0], {"natural": cols["natural"]}, "eps", "gamma")
    ax2 = axes[0].twinx()
    ax2.plot(cols["natural"]["eps"], cols["natural"]["hole_closure_mm"], "k:", lw=1)
    ax2.set_ylabel("central hole closure (mm, dotted)")
    axes[0].set_xlabel(r"$\varepsilon = u_a/H$")
    axes[0].set_ylabel(r"$\gamma = u_s/H$")
    paths = {k: {**v, "F_bar": v["F_n"] / mu_L} for k, v in cols.items() if k in ("up", "down")}
    fc = switching["force_control"]
    for ax, xkey, xlabel in ((axes[1], "delta", r"$\delta$ (mm)"), (axes[2], "gamma", r"$\gamma = u_s/H$")):
        plot_branches(ax, paths, xkey, "F_bar")
        for name in ("NB1", "ES0", "ES1", "NLP1", "EP0"):
            st = fc.get(name)
            if st:
                x = st["delta_mm"] if xkey == "delta" else st["gamma"]
                ax.plot(x, st["F_bar"], "ko", ms=4)
                ax.annotate(name, (x, st["F_bar"]), xytext=(4, 4), textcoords="offset points", fontsize=8)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(r"$F_n/(\mu L)$ (colour: force-control stability)")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)
