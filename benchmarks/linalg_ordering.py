"""Time per sparse symmetric factorization: fill-reducing ordering recomputed vs cached.

Usage: ``PYTHONPATH=. python benchmarks/linalg_ordering.py [--repeats R] [--mesh ORDER LEVEL ARC] ...``

For each mesh the lattice tangent (sliding BCs, at a small random displacement)
is factorized by SuperLU in symmetric mode in three ways, interleaved in one
run; the times are the best of R in CPU time of this process (less disturbed
than wall time by other jobs on the machine):

* old: ``splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A")``, the ordering recomputed
  on every call (what `fe_surrogate.numerics.linalg` did before the cache);
* cached, panel 20: ``P A P^T`` gathered with the cached ordering of A's
  pattern, ``splu(..., permc_spec="NATURAL")`` with SuperLU's default panel width;
* cached: the same with ``linalg._PANEL_SIZE`` (what `factorize` does).

Also the whole `factorize` (with its accuracy check and inertia count), and a
check on a shifted, indefinite tangent that the inertia and a solve agree.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fe_surrogate.numerics import linalg
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.fem.model import LatticeModel, ModelSpec


def tangent(order: int | None, level: int | None, arc: int | None) -> sp.csr_matrix:
    """The reduced tangent stiffness of the baseline lattice at a small random displacement."""
    model = LatticeModel(ModelSpec.default(bc="sliding", order=order, level=level, arc_factor=arc))
    problem = model.problem("u_a", LatticeState({"u_a": 0.0}), symmetric=True)
    q = 1e-3 * np.random.default_rng(0).standard_normal(model.zero_state().size)
    return problem.linearize(q, 0.05)[1]


def old_lu(A):
    return spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options=dict(SymmetricMode=True))


def cached_lu(A, panel_size: int | None = linalg._PANEL_SIZE):
    return spla.splu(linalg._ordering_of(A).permuted(A), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                     panel_size=panel_size, options=dict(SymmetricMode=True))


def best_times(variants: dict, repeats: int) -> dict:
    """Best CPU time (s) of each zero-argument callable, run interleaved `repeats` times."""
    best = dict.fromkeys(variants, np.inf)
    for _ in range(repeats):
        for name, run in variants.items():
            t0 = time.process_time()
            run()
            best[name] = min(best[name], time.process_time() - t0)
    return best


def agreement(A) -> tuple[int, int, float]:
    """(n_negative old, n_negative new, relative solution difference) for A shifted to be indefinite."""
    n = A.shape[0]
    S = (A - 1e-4 * abs(A).max() * sp.eye(n)).tocsr()
    lu, fact = old_lu(S), linalg.factorize(S, symmetric=True)
    assert np.array_equal(lu.perm_r, lu.perm_c) and fact.method == "superlu-symmetric"
    b = np.random.default_rng(1).standard_normal(n)
    x_old = lu.solve(b)
    return (int(np.count_nonzero(lu.U.diagonal() < 0)), fact.n_negative,
            float(np.linalg.norm(fact.solve(b) - x_old) / np.linalg.norm(x_old)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--mesh", type=int, nargs=3, action="append", metavar=("ORDER", "LEVEL", "ARC"),
                        help="mesh of ModelSpec.default (repeatable); default: the default mesh")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    meshes = args.mesh or [(None, None, None)]
    print(f"{'mesh':>9} {'n':>6} {'nnz':>8} {'old ms':>7} {'cached, panel 20':>16} {'cached ms':>9} "
          f"{'ratio':>6} {'factorize ms':>12} {'n_neg old/new':>13} {'solve diff':>10}")
    for order, level, arc in meshes:
        A = tangent(order, level, arc)
        linalg.factorize(A, symmetric=True)  # computes and caches the ordering of this pattern
        t = best_times({"old": lambda: old_lu(A), "panel20": lambda: cached_lu(A, None),
                        "cached": lambda: cached_lu(A), "factorize": lambda: linalg.factorize(A, symmetric=True)},
                       args.repeats)
        n_old, n_new, diff = agreement(A)
        label = "default" if order is None else f"{order}/{level}/{arc}"
        print(f"{label:>9} {A.shape[0]:>6} {A.nnz:>8} {1e3 * t['old']:>7.1f} {1e3 * t['panel20']:>16.1f} "
              f"{1e3 * t['cached']:>9.1f} {t['cached'] / t['old']:>6.3f} {1e3 * t['factorize']:>12.1f} "
              f"{f'{n_old}/{n_new}':>13} {diff:>10.1e}")


if __name__ == "__main__":
    main()
