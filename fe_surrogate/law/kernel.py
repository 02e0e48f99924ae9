"""Compiled (numba) evaluator of a bspline3 `ForceLaw`, for per-physics-step use.

Evaluates exactly what `ForceLaw.evaluate` and `ForceLaw.hessian` do (same spline, same outside
extension, same inside test; see `fe_surrogate.law.force_law`) for one state, in one fused pass
over the spline's 64 coefficients, without allocating: its scratch arrays live on the caller's
stack (`stack_pointer`). `force_law` itself never imports this module (it must stay
numpy-only); simulators that want the fast path import it explicitly.

Kernel contract (every compiled force-law kernel: `make_kernel`'s and the robot layer's):
``kernel(eps, gamma, delta_bar, out) -> outside`` writes ``out[0:4]`` = (w, dw/deps, dw/dgamma,
dw/ddelta_bar) and, when ``out`` has at least `JET_SIZE` entries, also ``out[4:10]`` = the exact
Hessian (w_ee, w_eg, w_ed, w_gg, w_gd, w_dd), axes (eps, gamma, delta_bar); it returns True
(nonzero) outside the validity domain.
"""

from __future__ import annotations

import hashlib
import math
import statistics
import time

import numpy as np
from numba import carray, njit, types
from numba import cfunc as numba_cfunc
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.core.dispatcher import Dispatcher
from numba.core.extending import _Intrinsic, intrinsic

from fe_surrogate.law.force_law import ForceLaw

JET_SIZE = 10  # w, its gradient and the 6 Hessian entries (ee, eg, ed, gg, gd, dd)
HESSIAN_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # the (i, j) of the jet's out[4:10], in order


@intrinsic(prefer_literal=True)
def stack_pointer(typingctx, size):
    """A void pointer to `size` (a compile-time constant) float64 on the calling jitted function's
    stack: ``carray(stack_pointer(n), (n,), np.float64)`` is scratch that costs no allocation and
    lives until that function returns (never return it or store it)."""
    if not isinstance(size, types.IntegerLiteral):
        raise TypingError("stack_pointer needs a constant size")
    count = size.literal_value

    def codegen(context, builder, signature, args):
        pointer = cgutils.alloca_once(builder, context.get_value_type(types.float64), size=count)
        return builder.bitcast(pointer, cgutils.voidptr_t)

    return types.voidptr(size), codegen


def _digest(key: tuple) -> str:
    digest = hashlib.sha256()
    for part in key:
        digest.update(np.ascontiguousarray(part).tobytes() if isinstance(part, np.ndarray) else repr(part).encode())
    return digest.hexdigest()


def pin_identity(dispatcher, *key):
    """`dispatcher` (a jitted function) with an identity fixed by `key` (strings, numbers, arrays)
    instead of a random one, returned.

    numba caches a closure on disk under a hash of its closed-over values; a jitted function among
    them is hashed with its instance identity, random per process, so a closure over a kernel
    (the lattice callback's core) would miss the cache in every new process. Equal keys must mean
    equal functions.
    """
    dispatcher._set_uuid(f"pinned-{_digest(key)}")  # numba's (private) identity hook
    return dispatcher


def cached_closure(function, *key, signature=None, cfunc=False, inline=False):
    """``njit(signature, cache=True)`` of a closure, its identity pinned by `key` (`pin_identity`)
    and its name made unique by it: closures of one source line compiled in different processes
    would otherwise share a symbol name, and two of them loaded from the disk cache into one
    process would call each other's code. `inline`: numba inlines it into its jitted callers (no
    call, no array arguments passed, no reference counting; it costs compile time in every caller).
    With `cfunc`, ``numba.cfunc(signature, cache=True)`` instead (a C callback: nothing closes over
    it, so its identity is not pinned)."""
    name = f"{function.__name__}_{_digest(key)[:16]}"
    function.__name__ = function.__qualname__ = name
    if cfunc:
        return numba_cfunc(signature, cache=True)(function)
    options = {"cache": True, "inline": "always" if inline else "never"}
    dispatcher = njit(signature, **options)(function) if signature is not None else njit(**options)(function)
    return pin_identity(dispatcher, *key)


def pin_module(namespace: dict) -> None:
    """`pin_identity` for every jitted function and intrinsic of a module (its globals()), keyed by
    module and name: a closure pickles the module functions it calls by value, identities included."""
    module = namespace["__name__"]
    for name, value in list(namespace.items()):
        if isinstance(value, Dispatcher) and value._MemoMixin__uuid is None or (
                isinstance(value, _Intrinsic) and value._Intrinsic__uuid is None):
            pin_identity(value, module, name)


@njit(cache=True, inline="always")
def _span(x, origin, inv_h, n_int, basis):
    """Span start of x; basis[order, m] (order 0, 1, 2) the 4 basis values and derivatives on it."""
    u = (x - origin) * inv_h
    i = math.floor(u)
    if i < 0:
        i = 0
    elif i > n_int - 1:
        i = n_int - 1
    t = u - i
    s = 1.0 - t
    t2 = t * t
    h2 = inv_h * inv_h
    basis[0, 0] = s * s * s / 6.0
    basis[0, 1] = (3.0 * t2 * t - 6.0 * t2 + 4.0) / 6.0
    basis[0, 2] = (-3.0 * t2 * t + 3.0 * t2 + 3.0 * t + 1.0) / 6.0
    basis[0, 3] = t2 * t / 6.0
    basis[1, 0] = -0.5 * s * s * inv_h
    basis[1, 1] = (1.5 * t2 - 2.0 * t) * inv_h
    basis[1, 2] = (-1.5 * t2 + t + 0.5) * inv_h
    basis[1, 3] = 0.5 * t2 * inv_h
    basis[2, 0] = s * h2
    basis[2, 1] = (3.0 * t - 2.0) * h2
    basis[2, 2] = (1.0 - 3.0 * t) * h2
    basis[2, 3] = t * h2
    return int(i)


@njit(cache=True, inline="always")
def _spring_profile(x):
    """x^2 / 2 - ln cosh(x) as `fe_surrogate.law.force_law._spring_profile` computes it."""
    a = abs(x)
    if a < 1.0:
        return 0.5 * a * a - math.log1p(2.0 * math.sinh(0.5 * a) ** 2)
    return a * (0.5 * a - 1.0) + (math.log(2.0) - math.log1p(math.exp(-2.0 * a)))


@njit(cache=True, inline="always")
def _weighted(jet, phi, o0, o1, o2):
    """sum of jet[a, b, c] over the free axes' orders {0, 1} weighted by phi^order (an axis given
    an order >= 0 is held at it): the outside extension's contraction (`ForceLaw._contract`)."""
    total = 0.0
    for a in range(2):
        if o0 >= 0 and a:
            break
        fa = 1.0 if o0 >= 0 or a == 0 else phi[0]
        for b in range(2):
            if o1 >= 0 and b:
                break
            fb = 1.0 if o1 >= 0 or b == 0 else phi[1]
            for c in range(2):
                if o2 >= 0 and c:
                    break
                fc = 1.0 if o2 >= 0 or c == 0 else phi[2]
                total += jet[a if o0 < 0 else o0, b if o1 < 0 else o1, c if o2 < 0 else o2] * fa * fb * fc
    return total


# The per-axis vectors of `fe_surrogate.law.force_law.KernelData` packed into one array (`pack_axes`) at
# these offsets: an argument each would cost the kernel's call six more array structs.
ORIGIN, INV_SPACING, LO, HI, STIFFNESS, SATURATION = 0, 3, 6, 9, 12, 15
AXES_SIZE = 18


def pack_axes(data) -> np.ndarray:
    """The per-axis vectors of a `KernelData` (origin, inverse spacing, box, outside stiffness,
    saturation length) as one float64 array, at `ORIGIN`... `SATURATION`."""
    return np.ascontiguousarray(np.concatenate([data.origin, data.inv_spacing, data.lo, data.hi, data.outside_stiffness,
                                                data.saturation]), dtype=np.float64)


@njit(cache=True)
def evaluate_state(coefficients, axes, occupancy, eps, gamma, dbar, out):
    """w and gradient of one state into ``out[0:4]``, and its Hessian into ``out[4:10]`` when
    ``out`` has `JET_SIZE` entries (the module's kernel contract); returns True if outside the domain.

    ``coefficients`` (n + 3 per axis for n knot intervals) and ``occupancy`` are those of
    `fe_surrogate.law.force_law.KernelData`, ``axes`` its per-axis vectors packed by `pack_axes`;
    (eps, gamma, dbar) the state. Raises ValueError on non-finite input.
    """
    if not (math.isfinite(eps) and math.isfinite(gamma) and math.isfinite(dbar)):
        raise ValueError("force-law kernel evaluated at a non-finite state")
    hessian = out.shape[0] >= JET_SIZE
    p = carray(stack_pointer(3), (3,), np.float64)
    d = carray(stack_pointer(3), (3,), np.float64)
    p[0], p[1], p[2] = eps, gamma, dbar
    in_box = True
    for a in range(3):
        x = p[a]
        p[a] = min(max(x, axes[LO + a]), axes[HI + a])
        d[a] = x - p[a]
        if d[a] != 0.0:
            in_box = False
    outside = not in_box
    if in_box:
        c0 = int(math.floor((eps - axes[LO]) / (axes[HI] - axes[LO]) * occupancy.shape[0]))
        c1 = int(math.floor((gamma - axes[LO + 1]) / (axes[HI + 1] - axes[LO + 1]) * occupancy.shape[1]))
        c2 = int(math.floor((dbar - axes[LO + 2]) / (axes[HI + 2] - axes[LO + 2]) * occupancy.shape[2]))
        c0 = min(max(c0, 0), occupancy.shape[0] - 1)
        c1 = min(max(c1, 0), occupancy.shape[1] - 1)
        c2 = min(max(c2, 0), occupancy.shape[2] - 1)
        outside = occupancy[c0, c1, c2] == 0

    table = carray(stack_pointer(36), (3, 3, 4), np.float64)  # [axis, order, basis function]
    s0 = _span(p[0], axes[ORIGIN], axes[INV_SPACING], coefficients.shape[0] - 3, table[0])
    s1 = _span(p[1], axes[ORIGIN + 1], axes[INV_SPACING + 1], coefficients.shape[1] - 3, table[1])
    s2 = _span(p[2], axes[ORIGIN + 2], axes[INV_SPACING + 2], coefficients.shape[2] - 3, table[2])
    # jet[a, b, c] = d^(a, b, c) w at p, orders 0..2 (always: cheaper than a branch on the Hessian),
    # contracted over axis 2, then 1, then 0.
    # (The sums start at their first term, not at 0.0 + it: the same value, without clearing the scratch.)
    t12 = carray(stack_pointer(36), (4, 3, 3), np.float64)
    for i in range(4):
        for j in range(4):
            k0 = k1 = k2 = 0.0
            for k in range(4):
                coef = coefficients[s0 + i, s1 + j, s2 + k]
                k0 += coef * table[2, 0, k]
                k1 += coef * table[2, 1, k]
                k2 += coef * table[2, 2, k]
            for ob in range(3):
                tb = table[1, ob, j]
                if j == 0:
                    t12[i, ob, 0] = tb * k0
                    t12[i, ob, 1] = tb * k1
                    t12[i, ob, 2] = tb * k2
                else:
                    t12[i, ob, 0] += tb * k0
                    t12[i, ob, 1] += tb * k1
                    t12[i, ob, 2] += tb * k2
    jet = carray(stack_pointer(27), (3, 3, 3), np.float64)
    for oa in range(3):
        for i in range(4):
            ta = table[0, oa, i]
            for ob in range(3):
                for oc in range(3):
                    if i == 0:
                        jet[oa, ob, oc] = ta * t12[i, ob, oc]
                    else:
                        jet[oa, ob, oc] += ta * t12[i, ob, oc]
    if in_box:
        out[0] = jet[0, 0, 0]
        out[1] = jet[1, 0, 0]
        out[2] = jet[0, 1, 0]
        out[3] = jet[0, 0, 1]
        if hessian:
            out[4], out[5], out[6] = jet[2, 0, 0], jet[1, 1, 0], jet[1, 0, 1]
            out[7], out[8], out[9] = jet[0, 2, 0], jet[0, 1, 1], jet[0, 0, 2]
        return outside
    # Outside extension: sum over subsets S of prod_{S} phi(d_i) d^S w(p) + sum_i k_i psi(d_i).
    phi = carray(stack_pointer(3), (3,), np.float64)
    dphi = carray(stack_pointer(3), (3,), np.float64)
    ddphi = carray(stack_pointer(3), (3,), np.float64)
    spring = carray(stack_pointer(3), (3,), np.float64)
    energy = 0.0
    for a in range(3):
        length = axes[SATURATION + a]
        stiff = axes[STIFFNESS + a]
        x = d[a] / length
        th = math.tanh(x)
        phi[a] = length * th
        dphi[a] = 1.0 - th * th
        ddphi[a] = -2.0 * th * dphi[a] / length
        energy += stiff * (length * length) * _spring_profile(x)
        spring[a] = stiff * (d[a] - phi[a])
    first = carray(stack_pointer(3), (3,), np.float64)  # the first-order terms, for the gradient and the curvature
    first[0] = _weighted(jet, phi, 1, -1, -1)
    first[1] = _weighted(jet, phi, -1, 1, -1)
    first[2] = _weighted(jet, phi, -1, -1, 1)
    out[0] = _weighted(jet, phi, -1, -1, -1) + energy
    out[1] = first[0] * dphi[0] + spring[0]
    out[2] = first[1] * dphi[1] + spring[1]
    out[3] = first[2] * dphi[2] + spring[2]
    if hessian:
        for a in range(3):  # the diagonal: curvature of the saturated first-order term and the spring if crossed
            if phi[a] != 0.0:
                curvature = ddphi[a] * first[a] + axes[STIFFNESS + a] * (phi[a] / axes[SATURATION + a]) ** 2
            else:
                curvature = _weighted(jet, phi, 2 if a == 0 else -1, 2 if a == 1 else -1, 2 if a == 2 else -1)
            out[(4, 7, 9)[a]] = curvature
        out[5] = _weighted(jet, phi, 1, 1, -1) * dphi[0] * dphi[1]
        out[6] = _weighted(jet, phi, 1, -1, 1) * dphi[0] * dphi[2]
        out[8] = _weighted(jet, phi, -1, 1, 1) * dphi[1] * dphi[2]
    return outside


pin_module(globals())  # closures over a kernel pickle these (their on-disk cache key)


def make_kernel(law: ForceLaw):
    """A numba-jitted ``kernel(eps, gamma, dbar, out) -> outside`` for a bspline3 law (the module's
    kernel contract: ``out`` of length 4 receives w and its gradient, of length `JET_SIZE` also the
    Hessian).

    The law's arrays are frozen into the compiled function, so it can be called from other jitted
    code; it is cached on disk (numba's cache, keyed by those arrays), so a new process of the same
    law loads it instead of compiling it.
    """
    data = law.kernel_data()
    coefficients, axes, occupancy = data.coefficients, pack_axes(data), data.occupancy

    def kernel(eps, gamma, dbar, out):
        return evaluate_state(coefficients, axes, occupancy, eps, gamma, dbar, out)

    return cached_closure(kernel, "bspline3 kernel", coefficients, axes, occupancy, inline=True)


def kernel_eval_us(kernel, points: np.ndarray, calls: int = 20000, repeats: int = 7, hessian: bool = False) -> float:
    """Median over repeats of one call of a compiled law kernel (``kernel(eps, gamma, delta_bar, out)``,
    this module's or a `crawler.robot.law.LatticeLaw`'s: w and its gradient, and with `hessian` its
    Hessian too, µs), timed from a compiled loop over the states ``points`` (n, 3) in turn."""
    points = np.ascontiguousarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"points must be a non-empty (n, 3) array of states, got shape {points.shape}")

    @njit
    def loop(states, n, out):
        total = 0.0
        for i in range(n):
            s = states[i % states.shape[0]]
            kernel(s[0], s[1], s[2], out)
            total += out[1]
        return total

    out = np.empty(JET_SIZE if hessian else 4)
    loop(points, 1, out)  # compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        loop(points, calls, out)
        times.append((time.perf_counter() - t0) / calls)
    return 1e6 * statistics.median(times)
