"""Linear displacement constraints by elimination.

Every admissible displacement is written as

    u = T q + sum_c mu_c G_c,

with q the reduced unknowns (n_red), mu_c the named control parameters (mm
for displacement controls) and G_c their fixed influence vectors. The reduced
energy E_r(q, mu) = E(T q + sum mu_c G_c) has gradient T^T f_int, Hessian
T^T K T, and dE_r/dmu_c = G_c . f_int: the force work-conjugate to control c
(the reaction; with external loads, apply it to f_int - f_ext).

Build a `ReducedSpace` with `ConstraintBuilder`:
  * `fix(dofs)`: u_d = 0;
  * `tie(dofs, name, controlled, scale)`: u_d = scale * mu_name (controlled)
    or u_d = scale * q_m with one shared reduced unknown m (free);
  * `combination(dofs, coeffs, name)`: sum_i c_i u_i = mu_name, eliminated
    through one slave DOF that appears in no other constraint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import scipy.sparse as sp

__all__ = ["ConstraintBuilder", "ReducedSpace", "ConstraintError"]

_FREE, _FIXED, _TIED, _SLAVE = 0, 1, 2, 3


class ConstraintError(ValueError):
    """Conflicting or ill-posed constraints."""


@dataclass(frozen=True)
class _Tie:
    name: str
    dofs: np.ndarray
    controlled: bool
    scale: float


@dataclass(frozen=True)
class _Combination:
    name: str
    dofs: np.ndarray
    coeffs: np.ndarray
    slave: int | None


class ConstraintBuilder:
    """Collects constraints on a displacement vector of length n_dofs."""

    def __init__(self, n_dofs: int) -> None:
        if int(n_dofs) != n_dofs or n_dofs < 1:
            raise ValueError(f"ConstraintBuilder: n_dofs must be a positive integer, got {n_dofs!r}")
        self.n_dofs = int(n_dofs)
        self._fixed = np.zeros(self.n_dofs, dtype=bool)
        self._ties: list[_Tie] = []
        self._combinations: list[_Combination] = []

    def _dofs(self, dofs, what: str) -> np.ndarray:
        d = np.asarray(dofs).ravel()
        if d.size == 0:
            raise ConstraintError(f"{what}: no DOFs given")
        if not np.issubdtype(d.dtype, np.integer):
            raise ConstraintError(f"{what}: DOF indices must be integers, got dtype {d.dtype}")
        if d.min() < 0 or d.max() >= self.n_dofs:
            raise ConstraintError(f"{what}: DOF indices must lie in [0, {self.n_dofs}), got [{d.min()}, {d.max()}]")
        if np.unique(d).size != d.size:
            raise ConstraintError(f"{what}: repeated DOF indices")
        return d.astype(np.int64)

    def _check_name(self, name: str) -> None:
        if not isinstance(name, str) or not name:
            raise ConstraintError(f"constraint names must be non-empty strings, got {name!r}")
        if name in {t.name for t in self._ties} | {c.name for c in self._combinations}:
            raise ConstraintError(f"constraint name {name!r} is already used")

    def fix(self, dofs) -> "ConstraintBuilder":
        """u_d = 0 for every d in dofs (fixing a DOF twice is allowed)."""
        self._fixed[self._dofs(dofs, "fix")] = True
        return self

    def tie(self, dofs, name: str, controlled: bool, scale: float = 1.0) -> "ConstraintBuilder":
        """All `dofs` take the value scale * (controls[name] if controlled else q[master_index(name)])."""
        self._check_name(name)
        if not (np.isfinite(scale) and scale != 0.0):
            raise ConstraintError(f"tie {name!r}: scale must be finite and non-zero, got {scale!r}")
        self._ties.append(_Tie(name, self._dofs(dofs, f"tie {name!r}"), bool(controlled), float(scale)))
        return self

    def combination(self, dofs, coeffs, name: str, slave: int | None = None) -> "ConstraintBuilder":
        """sum_i coeffs[i] u[dofs[i]] = controls[name].

        `slave` (optional) is the DOF eliminated by the constraint; by default
        the free DOF with the largest |coeff| that appears in no other
        constraint (first in order on ties).
        """
        self._check_name(name)
        d = self._dofs(dofs, f"combination {name!r}")
        c = np.asarray(coeffs, dtype=float).ravel()
        if c.shape != d.shape:
            raise ConstraintError(f"combination {name!r}: {c.size} coefficients for {d.size} DOFs")
        if not np.all(np.isfinite(c)):
            raise ConstraintError(f"combination {name!r}: coefficients must be finite")
        if slave is not None and int(slave) not in set(d.tolist()):
            raise ConstraintError(f"combination {name!r}: slave DOF {slave} is not one of its DOFs")
        self._combinations.append(_Combination(name, d, c, None if slave is None else int(slave)))
        return self

    def build(self) -> "ReducedSpace":
        """Resolve the constraints into a `ReducedSpace`; raises ConstraintError on conflicts."""
        n = self.n_dofs
        status = np.where(self._fixed, _FIXED, _FREE)
        for t in self._ties:
            clash = t.dofs[status[t.dofs] != _FREE]
            if clash.size:
                raise ConstraintError(f"tie {t.name!r}: DOFs {clash[:5].tolist()} are already fixed or tied")
            status[t.dofs] = _TIED
        in_combination = np.zeros(n, dtype=np.int64)
        for c in self._combinations:
            in_combination[c.dofs] += 1
        slaves = []
        for c in self._combinations:
            eligible = (status[c.dofs] == _FREE) & (in_combination[c.dofs] == 1) & (c.coeffs != 0.0)
            if c.slave is not None:
                k = int(np.nonzero(c.dofs == c.slave)[0][0])
                if not eligible[k]:
                    raise ConstraintError(
                        f"combination {c.name!r}: slave DOF {c.slave} must be free, have a non-zero "
                        "coefficient and appear in no other combination"
                    )
            else:
                if not np.any(eligible):
                    raise ConstraintError(
                        f"combination {c.name!r}: no DOF can be eliminated (all its DOFs are fixed, tied, "
                        "zero-weighted or shared with other combinations)"
                    )
                k = int(np.argmax(np.where(eligible, np.abs(c.coeffs), -1.0)))
            slaves.append(k)
            status[c.dofs[k]] = _SLAVE

        free = np.nonzero(status == _FREE)[0]
        free_ties = [t for t in self._ties if not t.controlled]
        n_red = free.size + len(free_ties)
        masters = {t.name: free.size + i for i, t in enumerate(free_ties)}
        rows = [free] + [t.dofs for t in free_ties]
        cols = [np.arange(free.size)] + [np.full(t.dofs.size, masters[t.name]) for t in free_ties]
        vals = [np.ones(free.size)] + [np.full(t.dofs.size, t.scale) for t in free_ties]
        T0 = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n_red)
        )
        G = {c.name: np.zeros(n) for c in self._combinations}
        for t in self._ties:
            if t.controlled:
                G[t.name] = np.zeros(n)
                G[t.name][t.dofs] = t.scale

        # Slave rows: u_s = (mu_c - sum_{i != s} c_i u_i) / c_s, with the other
        # DOFs' rows already final (a slave appears in one combination only).
        slave_rows, slave_cols, slave_vals = [], [], []
        for c, k in zip(self._combinations, slaves):
            s, cs = c.dofs[k], c.coeffs[k]
            others, co = np.delete(c.dofs, k), np.delete(c.coeffs, k)
            row = sp.csr_matrix(-co[None, :] / cs) @ T0[others]
            slave_rows.append(np.full(row.nnz, s))
            slave_cols.append(row.indices)
            slave_vals.append(row.data)
            for name, g in G.items():
                if name != c.name:
                    g[s] = -np.dot(co, g[others]) / cs
            G[c.name][s] = 1.0 / cs
        T = T0
        if slave_rows:
            T = T0 + sp.csr_matrix(
                (np.concatenate(slave_vals), (np.concatenate(slave_rows), np.concatenate(slave_cols))),
                shape=(n, n_red),
            )
        controls = tuple(t.name for t in self._ties if t.controlled) + tuple(c.name for c in self._combinations)
        return ReducedSpace(T, {name: G[name] for name in controls}, controls, masters)


class ReducedSpace:
    """u = T q + sum_c mu_c G_c (see the module docstring).

    T: CSR (n_dofs, n_red); G: control name -> (n_dofs,) influence vector;
    controls: control names in definition order. Free ties appear as reduced
    unknowns with index `master_index(name)`.
    """

    def __init__(self, T: sp.csr_matrix, G: Mapping[str, np.ndarray], controls: Sequence[str],
                 masters: Mapping[str, int]) -> None:
        T = sp.csr_matrix(T)
        T.sum_duplicates()
        T.eliminate_zeros()
        self.T = T
        self._Tt = T.T.tocsr()
        self.G = dict(G)
        self.controls = tuple(controls)
        self._masters = dict(masters)
        self.n_dofs, self.n_red = T.shape
        self._product_cache: tuple | None = None

    # --------------------------------------------------------------- maps
    def master_index(self, name: str) -> int:
        """Index in q of the reduced unknown shared by the free tie `name`."""
        if name not in self._masters:
            raise KeyError(f"{name!r} is not a free tie (free ties: {sorted(self._masters)})")
        return self._masters[name]

    def expand(self, q: np.ndarray, controls: Mapping[str, float]) -> np.ndarray:
        """u = T q + sum_c controls[c] G_c (all controls must be given, no others)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_red,):
            raise ValueError(f"expand: q must have shape ({self.n_red},), got {q.shape}")
        missing = [c for c in self.controls if c not in controls]
        unknown = [c for c in controls if c not in self.G]
        if missing or unknown:
            raise KeyError(f"expand: controls missing {missing}, unknown {unknown}; expected {list(self.controls)}")
        u = self.T @ q
        for name in self.controls:
            value = float(controls[name])
            if value != 0.0:
                u += value * self.G[name]
        return u

    def reduce(self, f: np.ndarray) -> np.ndarray:
        """T^T f (reduced residual / force), shape (n_red,)."""
        return self._Tt @ np.asarray(f, dtype=float)

    def reaction(self, name: str, f: np.ndarray) -> float:
        """Force work-conjugate to `name`: G_name . f for a control, (T^T f)[m] for a free tie.

        With f = f_int this is dE_r/dmu_name (N/mm for a displacement control);
        at equilibrium it is the exact derivative of the relaxed energy.
        """
        f = np.asarray(f, dtype=float)
        if name in self.G:
            return float(self.G[name] @ f)
        m = self.master_index(name)
        row = slice(self._Tt.indptr[m], self._Tt.indptr[m + 1])
        return float(self._Tt.data[row] @ f[self._Tt.indices[row]])

    def reduce_matrix(self, K: sp.spmatrix) -> sp.csr_matrix:
        """T^T K T as CSR (symmetric for symmetric K).

        The product's structure is computed once per sparsity pattern of K;
        afterwards a call is one sparse matrix-vector product on K.data.
        """
        K = K if sp.isspmatrix_csr(K) else sp.csr_matrix(K)
        if not K.has_canonical_format:
            K = K.copy()
            K.sum_duplicates()
        if K.shape != (self.n_dofs, self.n_dofs):
            raise ValueError(f"reduce_matrix: K must be ({self.n_dofs}, {self.n_dofs}), got {K.shape}")
        cache = self._product_cache
        if cache is None or not _same_pattern(cache[0], cache[1], K):
            cache = (K.indptr.copy(), K.indices.copy()) + self._product_structure(K)
            self._product_cache = cache
        _, _, M, indptr, indices, transpose = cache
        data = M @ K.data
        data = 0.5 * (data + data[transpose])
        return sp.csr_matrix((data, indices, indptr), shape=(self.n_red, self.n_red))

    def _product_structure(self, K: sp.csr_matrix):
        """Linear map K.data -> (T^T K T).data and the pattern of the product."""
        T, nr = self.T, self.n_red
        kr = np.repeat(np.arange(K.shape[0]), np.diff(K.indptr))
        kc = K.indices.astype(np.int64)
        cnt = np.diff(T.indptr)
        # expand over the entries of T's row kr (index p) and of T's row kc (index q)
        k1, p = _expand(np.arange(K.nnz), T.indptr[kr], cnt[kr])
        k2, q = _expand(np.arange(k1.size), T.indptr[kc[k1]], cnt[kc[k1]])
        k_idx, p = k1[k2], p[k2]
        j, l = T.indices[p].astype(np.int64), T.indices[q].astype(np.int64)
        vals = T.data[p] * T.data[q]
        keys, inverse = np.unique(j * nr + l, return_inverse=True)
        M = sp.csr_matrix((vals, (inverse, k_idx)), shape=(keys.size, K.nnz))
        rj, rl = np.divmod(keys, nr)
        indptr = np.zeros(nr + 1, dtype=np.int64)
        np.cumsum(np.bincount(rj, minlength=nr), out=indptr[1:])
        transpose = np.searchsorted(keys, rl * nr + rj)
        if not np.array_equal(keys[transpose], rl * nr + rj):
            raise ValueError("reduce_matrix: K must have a symmetric sparsity pattern")
        return M, indptr, rl, transpose

    # ------------------------------------------------------------- mirror
    def _mirror_full(self, node_perm) -> tuple[np.ndarray, np.ndarray]:
        perm = np.asarray(node_perm, dtype=np.int64)
        n_nodes = self.n_dofs // 2
        if perm.shape != (n_nodes,) or not np.array_equal(np.sort(perm), np.arange(n_nodes)):
            raise ValueError(f"node_perm must be a permutation of the {n_nodes} nodes")
        dperm = np.empty(self.n_dofs, dtype=np.int64)
        dperm[0::2], dperm[1::2] = 2 * perm, 2 * perm + 1
        dsign = np.tile([-1.0, 1.0], n_nodes)
        return dperm, dsign

    def control_parities(self, node_perm) -> dict[str, int]:
        """+1 for controls with S G_c = G_c (mirror-even), -1 for S G_c = -G_c.

        S maps u to its mirror image: (S u)_x(i) = -u_x(m(i)), (S u)_y(i) = u_y(m(i)).
        Raises ValueError if a G_c is neither.
        """
        dperm, dsign = self._mirror_full(node_perm)
        out = {}
        for name, g in self.G.items():
            sg = dsign * g[dperm]
            scale = max(np.abs(g).max(), 1.0)
            if np.allclose(sg, g, rtol=0.0, atol=1e-12 * scale):
                out[name] = 1
            elif np.allclose(sg, -g, rtol=0.0, atol=1e-12 * scale):
                out[name] = -1
            else:
                raise ValueError(f"control {name!r} is not mirror-invariant (S G != +-G)")
        return out

    def reduced_mirror(self, node_perm) -> tuple[np.ndarray, np.ndarray]:
        """(perm, sign) of the reduced mirror S_r q = sign * q[perm], with T S_r = S T.

        node_perm[i] is the mirror node of node i. Raises ValueError if the
        constraints are not mirror-invariant (also checks `control_parities`).
        """
        dperm, dsign = self._mirror_full(node_perm)
        self.control_parities(node_perm)
        T = self.T
        ST = sp.csr_matrix(sp.diags(dsign) @ T[dperm])
        ST.eliminate_zeros()
        counts = np.diff(T.indptr)
        single = np.nonzero(counts == 1)[0]
        cols = T.indices[T.indptr[single]]
        pivot = np.full(self.n_red, -1, dtype=np.int64)
        pivot[cols[::-1]] = single[::-1]  # first single-entry row of each column
        if np.any(pivot < 0):
            raise ValueError("reduced_mirror: some reduced unknowns have no selection row in T")
        c = T.data[T.indptr[pivot]]
        st_counts = np.diff(ST.indptr)[pivot]
        if np.any(st_counts != 1):
            raise ValueError("reduced_mirror: the constraints are not mirror-invariant")
        perm = ST.indices[ST.indptr[pivot]].astype(np.int64)
        sign = ST.data[ST.indptr[pivot]] / c
        if not np.allclose(np.abs(sign), 1.0, atol=1e-12) or np.unique(perm).size != perm.size:
            raise ValueError("reduced_mirror: the constraints are not mirror-invariant")
        sign = np.sign(sign)
        S_r = sp.csr_matrix((sign, (np.arange(self.n_red), perm)), shape=(self.n_red, self.n_red))
        mismatch = (T @ S_r - ST).tocsr()
        if mismatch.nnz and np.abs(mismatch.data).max() > 1e-12 * max(np.abs(T.data).max(), 1.0):
            raise ValueError("reduced_mirror: the constraints are not mirror-invariant (T S_r != S T)")
        return perm, sign


def _same_pattern(indptr, indices, K: sp.csr_matrix) -> bool:
    return np.array_equal(indptr, K.indptr) and np.array_equal(indices, K.indices)


def _expand(ids: np.ndarray, starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each i, emit (ids[i], starts[i] + t) for t = 0..counts[i]-1."""
    rep = np.repeat(np.arange(ids.size), counts)
    offsets = np.arange(rep.size) - np.repeat(np.cumsum(counts) - counts, counts)
    return ids[rep], starts[rep] + offsets
