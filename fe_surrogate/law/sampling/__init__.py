"""FE sampling of the reduced potential w(eps, gamma, delta_bar).

Boundary conditions: `bonded`, with u_a, u_s and the spread opening delta
(pair over +-half_angle_deg arcs, the robot's bellow) all controlled; every
other DOF relaxes. A sample is a state (eps, gamma, delta_bar) with w and its
gradient (the non-dimensional groups of the `fe_surrogate` package docstring);
the gradient comes from the exact reactions F_a, F_s, F_n = dE/du_a, dE/du_s,
dE/ddelta (`ReducedSpace.reaction`). ``stable``: the reduced tangent with the three controls fixed has no
negative eigenvalue (inertia of its factorization).

How samples are reached (continuation only, never cold starts):

1. spine: the fundamental path, compression u_a from 0 with u_s = 0 and the
   opening free (F_n = 0), in the mirror-symmetric subspace when the design
   is mirror-symmetric (`Design.is_mirror_symmetric`), landing on the
   grid values eps_i; each state is moved to the all-controlled BC (the full
   nodal u mapped into its reduced space; residual checked there);
2. gamma lines (one task per eps_i): gamma swept from 0 at the spine's own
   opening delta_f(eps_i) up to gamma_max (and down to -gamma_max unless the
   design is mirror-symmetric, whose law is even in gamma), landing on the
   grid values gamma_j; where a line folds and hits a grid value several
   times, the hit with the fewest negative eigenvalues seeds the next stage;
3. delta lines (one task per (eps_i, gamma_j)): delta swept from there up to
   delta_max and down to delta_min, landing on the grid values delta_k;
4. refinement lines (`SamplingOptions.refine_gamma`, `refine_eps`; one task
   per (eps_i, gamma)): from the gamma line's seed at the grid shear next to
   gamma towards 0, the shear swept on to gamma (the same gamma line, so the
   same sheet), then a delta line as in 3. Where the landscape folds between
   two grid shears (the robot's return switch lies between gamma = 0.10 and
   0.15 at eps = 0.06) the grid's opening lines do not pin the potential's
   curvature; refinement lines add opening lines there without touching the
   grid's chunks.

Shear first, then the opening: this is the route on which the sheared rest
states of the robot's design lie on the sampled sheet. Opening the hole at
gamma = 0 first passes internal snaps of the all-controlled lattice (folds of
the delta line), after which the shear lines start on sheets the free
lattice never visits: its sheared rest state was missed by 21 % in gamma.

Every accepted continuation point is a sample (grid points are flagged
``on_grid``); points past contact of hole walls are dropped and end the line.
Per line: folds (reversals of the swept control: the constrained problem has
several sheets there), stability changes and the work-energy mismatch
|int F dc - Delta E| / max|E| are recorded.

Modules: `options` (the grid), `lattice` (the model and its line sweeps),
`tasks` (worker processes, chunk files, resumable stages), `sheet` (the
loading sheet and the sheet checks), `driver` (`sample`).
"""
from fe_surrogate.law.sampling.driver import sample
from fe_surrogate.law.sampling.lattice import Log, spine
from fe_surrogate.law.sampling.options import SamplingOptions, refine_index
from fe_surrogate.law.sampling.sheet import branch_checks, loading_path, loading_sheet
from fe_surrogate.law.sampling.tasks import CHUNK_TAG, CHUNK_VERSION, PLAN_FILE

__all__ = ["CHUNK_TAG", "CHUNK_VERSION", "PLAN_FILE", "Log", "SamplingOptions", "branch_checks", "loading_path",
           "loading_sheet", "refine_index", "sample", "spine"]
