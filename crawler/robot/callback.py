"""The lattice force inside the MuJoCo physics step: a compiled `mjcb_passive`.

`LatticeCallback(kernel)` compiles, for one force-law kernel, a numba `cfunc`
with MuJoCo's `mjfGeneric` signature `void(const mjModel*, mjData*)`. Passed
to `mujoco.set_mjcb_passive` as a ctypes function pointer it runs without the
GIL at every `mj_passive`, so `mj_step(m, d, nstep)` and `mujoco.rollout`
threads apply the lattice without a Python round trip. Per call it

1. finds the model in a registry (models not registered are left untouched),
2. adds the previous force evaluation's forces to the current step's sums
   and, when a step ended, books its works into `d->userdata`
   (crawler.robot.ledger; Euler, implicit and RK4 steps, `make_core`), and
3. evaluates the law once (the kernel's fused pass: w, gradient and Hessian, for the
   hysteretic damping), adds the lattice's generalized force (crawler.robot.coupling) to
   `d->qfrc_passive` and remembers it for the next call; with the ledger's `book_only`
   flag set (by a reader such as the env, at the current state) it adds no force and
   clears the flag.

Nothing is allocated per call (scratch on the stack). numba inlines the body (`make_core`), its
ledger helpers and the law's kernel wrapper into the entry and the entry into the cfunc
(`cached_closure` with inline); the kernel's state evaluation (`evaluate_state`) and the damping
matrix (`hysteretic_damping_into`) stay calls: inlined too, they cut the step by about 0.07 us
(lattice/bare 1.085 instead of 1.107 in `crawler bench`) but made the first compile of a law's
callback 5x slower (36 s instead of 6 s; the default test suite 687 s instead of 182 s on an
empty cache). The state evaluation takes the law's per-axis vectors packed in one array
(`fe_surrogate.law.kernel.pack_axes`) and starts its sums at their first term: lattice/bare
1.099 (median of 9 runs, 1.095-1.109) against 1.121 (6 runs, 1.110-1.128) before, same laws,
same machine. The body, the kernel and the cfunc are cached on disk by numba
(their closure identities pinned, `fe_surrogate.law.kernel.cached_closure`): the cfunc finds
the registry through two process symbols named after the kernel, which the JIT linker resolves
when the code is loaded (`_symbol_address`), so it holds no per-process constant and a new
process compiles nothing once the cache is filled.

Reading mjData from compiled code: the cfunc gets a raw `mjData*`. The byte
offsets of the fields it needs are found once per process by matching the
addresses of the numpy views `d.qvel.ctypes.data`, ... against the struct
memory at `d._address`, using MuJoCo's own field order
(`mujoco.introspect.structs`) and verified for every field on two MjData
instances. The pointers are then read from whatever mjData the callback is
called with.

`mjcb_passive` is global to the process: install it with the
`LatticeCallback.installed()` context manager, which refuses to replace a
foreign callback and always restores the previous (empty) one.
"""

from __future__ import annotations

import ctypes
import hashlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import mujoco
import numba
import numpy as np
from mujoco.introspect import ast_nodes as mj_ast
from mujoco.introspect import structs as mj_structs
from llvmlite import binding as llvm_binding
from llvmlite import ir as llvm_ir
from numba import types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.core.extending import intrinsic

from crawler.robot.coupling import LatticeCoupling, hysteretic_damping_into
from crawler.robot.ledger import (
    ACCUMULATOR_SLICE,
    ACCUMULATORS,
    CONSTANTS,
    CONSTANTS_SIZE,
    NU_MAX,
    NV_MAX,
    ROLE_NONE,
    ROLE_NORMAL,
    ROLE_TANGENTIAL,
    RK4_WEIGHTS,
    STEP_ACTUATOR,
    STEP_BIAS,
    STEP_CONSTRAINT,
    STEP_ELASTIC,
    STEP_JOINT_DAMPING,
    STEP_LATTICE_DAMPING,
    STEP_ROWS,
    USERDATA,
    USERDATA_SIZE,
)
from fe_surrogate.law.kernel import JET_SIZE, cached_closure, pin_module, stack_pointer

MAX_MODELS = 64  # models one callback can serve at a time
_POINTER_FIELDS = ("qpos", "qvel", "qfrc_passive", "actuator_force", "qfrc_constraint", "qfrc_bias", "userdata")
_TIME_SENTINEL = 271828.1828459045  # (s) written to probe mjData.time while locating it
_MAX_SCAN_WORDS = 1 << 22  # give up locating mjData.qvel beyond 32 MiB


@intrinsic
def _voidptr_from_int(typingctx, address):
    """An integer address as a void pointer (LLVM inttoptr)."""

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return types.voidptr(address), codegen


@intrinsic(prefer_literal=True)
def _symbol_address(typingctx, name):
    """The address of the process symbol `name` (a compile-time string) as an unsigned integer: an
    external reference the JIT linker resolves when the code is loaded (from numba's disk cache
    too), so the address is not baked into the compiled code. The symbol must be registered
    (`llvmlite.binding.add_symbol`) before."""
    if not isinstance(name, types.StringLiteral):
        raise TypingError("_symbol_address needs a constant symbol name")
    symbol = name.literal_value

    def codegen(context, builder, signature, args):
        declared = builder.module.globals.get(symbol)
        if declared is None:
            declared = llvm_ir.GlobalVariable(builder.module, llvm_ir.IntType(8), symbol)  # extern, no initializer
        return builder.ptrtoint(declared, cgutils.intp_t)

    return types.uint64(name), codegen


@intrinsic
def _int_from_voidptr(typingctx, pointer):
    """A void pointer as an unsigned integer address (LLVM ptrtoint)."""

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], cgutils.intp_t)

    return types.uint64(pointer), codegen


@dataclass(frozen=True)
class DataLayout:
    """Offsets in 8-byte words from the start of the mjData struct.

    `time` holds a double; the others hold pointers to the named arrays.
    """

    time: int
    qpos: int
    qvel: int
    qfrc_passive: int
    actuator_force: int
    qfrc_constraint: int
    qfrc_bias: int
    userdata: int

    @property
    def words(self) -> int:
        """Number of leading struct words the callback reads."""
        return 1 + max(getattr(self, f) for f in ("time", *_POINTER_FIELDS))


def _locate(data: mujoco.MjData, names: list[str]) -> DataLayout:
    words = (ctypes.c_uint64 * _MAX_SCAN_WORDS).from_address(data._address)
    qvel = data.qvel.ctypes.data
    at = 0
    while words[at] != qvel:
        at += 1
        if at == _MAX_SCAN_WORDS:
            raise RuntimeError("could not locate mjData.qvel in the mjData struct")
    base = at - names.index("qvel")
    offsets = {name: base + names.index(name) for name in _POINTER_FIELDS}
    for name, offset in offsets.items():
        if words[offset] != getattr(data, name).ctypes.data:
            raise RuntimeError(f"mjData layout check failed for {name!r}: not at word {offset}")
    # time, energy[2] are the doubles right before the `buffer` pointer.
    time = base + names.index("buffer") - 3
    saved = data.time
    data.time = _TIME_SENTINEL
    found = ctypes.c_double.from_address(data._address + 8 * time).value
    data.time = saved
    if found != _TIME_SENTINEL:
        raise RuntimeError(f"mjData layout check failed for 'time': not at word {time}")
    return DataLayout(time=time, **offsets)


def data_layout(model: mujoco.MjModel) -> DataLayout:
    """The mjData field offsets of this MuJoCo build, checked on two MjData of `model`.

    `model` must have nv, nu and nuserdata > 0 (so every located array exists).
    """
    if min(model.nv, model.nu, model.nuserdata) == 0:
        raise ValueError("data_layout needs a model with nv, nu and nuserdata > 0")
    fields = mj_structs.STRUCTS["mjData"].fields
    names = [f.name for f in fields]
    last = max(names.index(n) for n in _POINTER_FIELDS)
    for f in fields[names.index("buffer") : last + 1]:
        if not isinstance(f.type, mj_ast.PointerType):
            raise RuntimeError(f"unexpected non-pointer mjData field {f.name!r} among the arrays")
    first, second = (_locate(mujoco.MjData(model), names) for _ in range(2))
    if first != second:
        raise RuntimeError("mjData layout differs between two MjData instances")
    return first


def model_constants(model: mujoco.MjModel, coupling: LatticeCoupling) -> np.ndarray:
    """The CONSTANTS row of a crawler model for the compiled callback.

    Requires slide joints only, a constant diagonal mass matrix (the crawler's
    slides are mutually orthogonal or on separate bodies) and joint
    transmissions for every actuator.
    """
    nv, nu = model.nv, model.nu
    if nv > NV_MAX or nu > NU_MAX:
        raise ValueError(f"crawler callback supports nv <= {NV_MAX}, nu <= {NU_MAX}; got nv={nv}, nu={nu}")
    if np.any(model.jnt_type != mujoco.mjtJoint.mjJNT_SLIDE):
        raise ValueError("crawler models must have slide joints only")
    if np.any(model.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
        raise ValueError("crawler actuators must have joint transmissions")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((nv, nv))
    mujoco.mj_fullM(model, data, full)
    mass = np.diag(full).copy()
    if np.max(np.abs(full - np.diag(mass))) > 1e-12 * np.max(mass):
        raise ValueError("crawler callback needs a diagonal mass matrix")

    row = np.zeros(CONSTANTS_SIZE)
    c = CONSTANTS
    row[c["nv"]], row[c["nu"]] = nv, nu
    row[c["timestep"]] = model.opt.timestep
    row[c["energy_scale"]] = coupling.energy_scale
    row[c["offset"] : c["offset"] + 3] = coupling.offset
    block = np.zeros((3, NV_MAX))
    block[:, :nv] = coupling.jacobian
    row[c["jacobian"] : c["jacobian"] + 3 * NV_MAX] = block.ravel()
    row[c["damping"] : c["damping"] + 3] = coupling.damping
    row[c["modal_mass"] : c["modal_mass"] + 3] = coupling.modal_mass
    row[c["scales"] : c["scales"] + 3] = coupling.scales
    row[c["loss_factor"]] = coupling.loss_factor
    row[c["mass"] : c["mass"] + nv] = mass
    row[c["dof_damping"] : c["dof_damping"] + nv] = model.dof_damping
    for j in range(model.njnt):
        name = model.joint(j).name
        role = ROLE_NORMAL if name.startswith("pad_") else ROLE_TANGENTIAL if name.startswith(("glide_", "compress")) else ROLE_NONE
        row[c["dof_role"] + model.jnt_dofadr[j]] = role
    for i in range(nu):
        row[c["actuator_dof"] + i] = model.jnt_dofadr[model.actuator_trnid[i, 0]]
        row[c["actuator_gear"] + i] = model.actuator_gear[i, 0]
    return row


def make_core(kernel):
    """The per-call body shared by the cfunc and the Python ledger reader (numba njit).

    core(c, ud, time, qpos, qvel, actuator_force, qfrc_constraint, qfrc_bias, qfrc_out):
    c is a CONSTANTS row, ud a USERDATA vector; adds the lattice force to qfrc_out.

    Every call is one force evaluation. MuJoCo computes actuator_force,
    qfrc_constraint and qfrc_bias after mj_passive, so at a call they still hold
    the previous evaluation's values: a call adds the previous evaluation's
    forces, weighted, to the current step's force sums (crawler.robot.ledger), after
    telling from the time advanced since it (h the time step) what it was:

    * h after a step's first evaluation: an Euler or implicit step ended
      (weight 1, joint damping -D v at the new state); the step is booked;
    * h/2 after the 1st or 3rd, 0 after the 2nd evaluation: RK4 stages 2, 4, 3
      (weights RK4_WEIGHTS, joint damping explicit at each stage);
    * 0 after the 4th: the RK4 step ended (this is the next step's first
      evaluation, at the time of stage 4); it is booked;
    * 0 after a step's first evaluation: the same state evaluated again
      (mj_forward, the ledger reader): nothing is booked;
    * anything else (first call, reset, time jump): the ledger restarts,
      clearing its accumulators.
    """
    c_nv, c_nu, c_h, c_e = CONSTANTS["nv"], CONSTANTS["nu"], CONSTANTS["timestep"], CONSTANTS["energy_scale"]
    c_r0, c_a, c_damp, c_mass = CONSTANTS["offset"], CONSTANTS["jacobian"], CONSTANTS["damping"], CONSTANTS["mass"]
    c_dd, c_role, c_adof, c_gear = (CONSTANTS[k] for k in ("dof_damping", "dof_role", "actuator_dof", "actuator_gear"))
    c_mm, c_sc, c_eta = CONSTANTS["modal_mass"], CONSTANTS["scales"], CONSTANTS["loss_factor"]
    u = USERDATA
    u_status, u_tprev, u_stage, u_out_now = u["status"], u["time_prev"], u["stage"], u["outside_now"]
    u_w, u_ke, u_w0, u_ke0 = u["elastic_energy"], u["kinetic_energy"], u["elastic_energy_start"], u["kinetic_energy_start"]
    u_steps, u_out, u_nonfin = u["steps"], u["outside_evaluations"], u["nonfinite_evaluations"]
    # the work accumulators, in the ledger's order (after steps and the two evaluation counts)
    u_el, u_ld, u_jd, u_fr, u_nrm, u_grav, u_oth = (u[k] for k in ACCUMULATORS[3:])
    u_apos, u_anet, u_v0, u_vprev, u_fel, u_fld = (
        u[k]
        for k in (
            "actuator_work_positive",
            "actuator_work_net",
            "qvel_start",
            "qvel_prev",
            "force_elastic_prev",
            "force_damping_prev",
        )
    )
    s_el, s_ld, s_jd, s_con, s_bias, s_act = (
        u["step_force"] + row * NV_MAX
        for row in (STEP_ELASTIC, STEP_LATTICE_DAMPING, STEP_JOINT_DAMPING, STEP_CONSTRAINT, STEP_BIAS, STEP_ACTUATOR)
    )
    s_start, s_stop = u["step_force"], u["step_force"] + STEP_ROWS * NV_MAX
    acc_start, acc_stop = ACCUMULATOR_SLICE
    nvm = NV_MAX
    tangential, normal = ROLE_TANGENTIAL, ROLE_NORMAL
    rk4 = np.array(RK4_WEIGHTS)
    identity = ("lattice callback core", kernel._uuid)  # one core per kernel; cached on disk across processes

    def accumulate(c, ud, weight, damping_velocity, actuator_force, qfrc_constraint, qfrc_bias, nv, nu):
        """Add `weight` x the previous evaluation's forces (N) to the step's sums; joint damping at `damping_velocity`."""
        for j in range(nv):
            ud[s_el + j] += weight * ud[u_fel + j]
            ud[s_ld + j] += weight * ud[u_fld + j]
            ud[s_jd + j] -= weight * c[c_dd + j] * damping_velocity[j]
            ud[s_con + j] += weight * qfrc_constraint[j]
            ud[s_bias + j] -= weight * qfrc_bias[j]
        for i in range(nu):
            ud[s_act + i] += weight * actuator_force[i] * c[c_gear + i]

    accumulate = cached_closure(accumulate, *identity, "accumulate", inline=True)

    def book(c, ud, qvel, nv, nu, h):
        """Book the step's force sums over the displacement h (v_k + v_{k+1}) / 2 (J) and clear them."""
        el = ld = jd = fr = nrm = grav = oth = 0.0
        for j in range(nv):
            dq = 0.5 * h * (ud[u_v0 + j] + qvel[j])
            el += ud[s_el + j] * dq
            ld += ud[s_ld + j] * dq
            jd += ud[s_jd + j] * dq
            grav += ud[s_bias + j] * dq
            work = ud[s_con + j] * dq
            role = c[c_role + j]
            if role == tangential:
                fr += work
            elif role == normal:
                nrm += work
            else:
                oth += work
        ud[u_el] += el
        ud[u_ld] += ld
        ud[u_jd] += jd
        ud[u_fr] += fr
        ud[u_nrm] += nrm
        ud[u_grav] += grav
        ud[u_oth] += oth
        for i in range(nu):
            j = int(c[c_adof + i])
            work = ud[s_act + i] * 0.5 * h * (ud[u_v0 + j] + qvel[j])
            ud[u_apos + i] += max(work, 0.0)
            ud[u_anet + i] += work
        ud[u_steps] += 1.0
        for k in range(s_start, s_stop):
            ud[k] = 0.0

    book = cached_closure(book, *identity, "book", inline=True)

    def core(c, ud, time, qpos, qvel, actuator_force, qfrc_constraint, qfrc_bias, qfrc_out):
        nv = int(c[c_nv])
        nu = int(c[c_nu])
        h = c[c_h]
        running = ud[u_status] == 1.0
        stage = int(ud[u_stage])
        dt = time - ud[u_tprev]
        full, half, same = abs(dt - h) <= 1e-6 * h, abs(dt - 0.5 * h) <= 1e-6 * h, dt == 0.0
        restart = False
        starts_step = True  # this evaluation is at a step's start state
        if running and stage == 1 and full:
            accumulate(c, ud, 1.0, qvel, actuator_force, qfrc_constraint, qfrc_bias, nv, nu)
            book(c, ud, qvel, nv, nu, h)
        elif running and ((half and (stage == 1 or stage == 3)) or (same and (stage == 2 or stage == 4))):
            damping_velocity = ud[u_vprev : u_vprev + nv]
            accumulate(c, ud, rk4[stage - 1], damping_velocity, actuator_force, qfrc_constraint, qfrc_bias, nv, nu)
            if stage == 4:
                book(c, ud, qvel, nv, nu, h)
            else:
                ud[u_stage] = stage + 1
                starts_step = False
        elif not (running and same and stage == 1):
            for k in range(acc_start, acc_stop):
                ud[k] = 0.0
            restart = True
        if starts_step:
            ud[u_stage] = 1.0
            for j in range(nv):
                ud[u_v0 + j] = qvel[j]

        r0, r1, r2 = c[c_r0], c[c_r0 + 1], c[c_r0 + 2]
        v0 = v1 = v2 = 0.0
        for j in range(nv):
            a0, a1, a2 = c[c_a + j], c[c_a + nvm + j], c[c_a + 2 * nvm + j]
            r0 += a0 * qpos[j]
            r1 += a1 * qpos[j]
            r2 += a2 * qpos[j]
            v0 += a0 * qvel[j]
            v1 += a1 * qvel[j]
            v2 += a2 * qvel[j]
        out = numba.carray(stack_pointer(JET_SIZE), (JET_SIZE,), np.float64)  # w, gradient, Hessian: one pass
        outside = 0.0
        finite = np.isfinite(r0) and np.isfinite(r1) and np.isfinite(r2)
        if finite:  # kernels may raise on non-finite input, which a cfunc cannot propagate
            outside = 1.0 if kernel(r0, r1, r2, out) else 0.0
            finite = np.isfinite(out[0]) and np.isfinite(out[1]) and np.isfinite(out[2]) and np.isfinite(out[3])
        e = c[c_e]
        d0, d1, d2 = c[c_damp] * v0, c[c_damp + 1] * v1, c[c_damp + 2] * v2
        mm = c[c_mm : c_mm + 3]
        if finite and ((mm[0] > 0.0 and v0 != 0.0) or (mm[1] > 0.0 and v1 != 0.0) or (mm[2] > 0.0 and v2 != 0.0)):
            # hysteretic damping (crawler.robot.coupling) from the kernel's Hessian
            cb = numba.carray(stack_pointer(9), (3, 3), np.float64)
            hysteretic_damping_into(out[4:JET_SIZE], mm, c[c_sc : c_sc + 3], e, c[c_eta], cb)
            d0 += cb[0, 0] * v0 + cb[0, 1] * v1 + cb[0, 2] * v2
            d1 += cb[1, 0] * v0 + cb[1, 1] * v1 + cb[1, 2] * v2
            d2 += cb[2, 0] * v0 + cb[2, 1] * v1 + cb[2, 2] * v2
        ke = 0.0
        for j in range(nv):
            a0, a1, a2 = c[c_a + j], c[c_a + nvm + j], c[c_a + 2 * nvm + j]
            fel = -e * (a0 * out[1] + a1 * out[2] + a2 * out[3]) if finite else 0.0
            fld = -(a0 * d0 + a1 * d1 + a2 * d2)
            qfrc_out[j] += fel + fld
            ud[u_fel + j] = fel
            ud[u_fld + j] = fld
            ud[u_vprev + j] = qvel[j]
            ke += 0.5 * c[c_mass + j] * qvel[j] * qvel[j]
        if finite:
            ud[u_w] = e * out[0]
        else:
            ud[u_nonfin] += 1.0
        ud[u_ke] = ke
        if restart:
            ud[u_w0] = ud[u_w]
            ud[u_ke0] = ke
            ud[u_status] = 1.0
        ud[u_tprev] = time
        ud[u_out_now] = outside
        ud[u_out] += outside

    return cached_closure(core, *identity, "core", inline=True)


def make_entry(core, layout: DataLayout):
    """The callback's body for raw (mjModel*, mjData*) (numba njit, inlined into the cfunc): `core` on the
    registered model's row, its lattice force added to qfrc_passive unless userdata["book_only"] is
    set (then cleared: a reader's ledger update at the current state); models not in the registry
    (addresses at `addresses_at`, CONSTANTS rows at `constants_at`) are left untouched."""
    lay = layout
    nmax, ncon, nud, nwords = MAX_MODELS, CONSTANTS_SIZE, USERDATA_SIZE, lay.words
    o_time, o_qpos, o_qvel, o_fp = lay.time, lay.qpos, lay.qvel, lay.qfrc_passive
    o_af, o_fc, o_fb, o_ud = lay.actuator_force, lay.qfrc_constraint, lay.qfrc_bias, lay.userdata
    c_nv, c_nu, u_book = CONSTANTS["nv"], CONSTANTS["nu"], USERDATA["book_only"]

    def entry(m, d, addresses_at, constants_at):
        model = _int_from_voidptr(m)
        addresses = numba.carray(_voidptr_from_int(addresses_at), (nmax,), np.uint64)
        row = -1
        for k in range(nmax):
            if addresses[k] == model:
                row = k
                break
        if row < 0:
            return
        constants = numba.carray(_voidptr_from_int(constants_at), (nmax * ncon,), np.float64)
        c = constants[row * ncon : (row + 1) * ncon]
        nv = int(c[c_nv])
        nu = int(c[c_nu])
        words = numba.carray(d, (nwords,), np.uint64)
        doubles = numba.carray(d, (nwords,), np.float64)
        ud = numba.carray(_voidptr_from_int(words[o_ud]), (nud,), np.float64)
        if ud[u_book] == 0.0:
            out = numba.carray(_voidptr_from_int(words[o_fp]), (nv,), np.float64)
        else:
            out = numba.carray(stack_pointer(NV_MAX), (nv,), np.float64)  # a sink
            ud[u_book] = 0.0
        core(
            c,
            ud,
            doubles[o_time],
            numba.carray(_voidptr_from_int(words[o_qpos]), (nv,), np.float64),
            numba.carray(_voidptr_from_int(words[o_qvel]), (nv,), np.float64),
            numba.carray(_voidptr_from_int(words[o_af]), (nu,), np.float64),
            numba.carray(_voidptr_from_int(words[o_fc]), (nv,), np.float64),
            numba.carray(_voidptr_from_int(words[o_fb]), (nv,), np.float64),
            out,
        )

    return cached_closure(entry, "lattice callback entry", core._uuid, *(getattr(lay, f) for f in ("time", *_POINTER_FIELDS)),
                          inline=True)


class LatticeCallback:
    """A compiled mjcb_passive applying one force law to registered crawler models.

    The registry (the registered models' addresses and CONSTANTS rows) is one per kernel in a
    process: the cfunc reaches it through two process symbols named after the kernel's identity
    (`_symbol_address`), so the cfunc holds no per-process constant and is loaded from numba's disk
    cache like the rest. Two LatticeCallback of one kernel share it (`lattice_callback` makes one).

    Args:
        kernel: numba force-law kernel (see crawler.robot.law.LatticeLaw.kernel).
        layout: mjData field offsets (data_layout).
    """

    def __init__(self, kernel, layout: DataLayout) -> None:
        self.kernel = kernel
        self.layout = layout
        self._core = make_core(kernel)
        tag = hashlib.sha256(kernel._uuid.encode()).hexdigest()[:16]
        symbols = f"crawler_lattice_addresses_{tag}", f"crawler_lattice_constants_{tag}"
        if symbols not in _REGISTRIES:
            arrays = np.zeros(MAX_MODELS, dtype=np.uint64), np.zeros((MAX_MODELS, CONSTANTS_SIZE))
            for symbol, array in zip(symbols, arrays):
                llvm_binding.add_symbol(symbol, array.ctypes.data)  # before any code referring to it loads
            _REGISTRIES[symbols] = arrays
        self._addresses, self._constants = _REGISTRIES[symbols]
        self._cfunc = self._compile(*symbols)
        self.pointer = self._cfunc.ctypes  # what mujoco.set_mjcb_passive receives

    def _compile(self, addresses_symbol: str, constants_symbol: str):
        """The cfunc (m, d): `make_entry`'s entry on the registry at the two symbols (cached on disk)."""
        entry = make_entry(self._core, self.layout)

        def passive(m, d):
            entry(m, d, _symbol_address(addresses_symbol), _symbol_address(constants_symbol))

        return cached_closure(passive, "lattice callback", entry._uuid, addresses_symbol, constants_symbol,
                              signature=types.void(types.voidptr, types.voidptr), cfunc=True)

    def _row(self, model: mujoco.MjModel) -> int:
        rows = np.flatnonzero(self._addresses == np.uint64(model._address))
        if rows.size == 0:
            raise KeyError("model is not registered with this lattice callback")
        return int(rows[0])

    def register(self, model: mujoco.MjModel, coupling: LatticeCoupling) -> None:
        """Apply the lattice to `model` (its nuserdata must hold the ledger)."""
        if model.nuserdata < USERDATA_SIZE:
            raise ValueError(f"model needs nuserdata >= {USERDATA_SIZE}, has {model.nuserdata}")
        row = model_constants(model, coupling)
        free = np.flatnonzero(self._addresses == 0)
        if free.size == 0:
            raise RuntimeError(f"lattice callback serves at most {MAX_MODELS} models")
        self._constants[free[0]] = row
        self._addresses[free[0]] = model._address

    def unregister(self, model: mujoco.MjModel) -> None:
        """Stop applying the lattice to `model`."""
        row = self._row(model)
        self._addresses[row] = 0
        self._constants[row] = 0.0

    def is_registered(self, model: mujoco.MjModel) -> bool:
        return bool(np.any(self._addresses == np.uint64(model._address)))

    def userdata(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """A copy of data.userdata with the last step's ledger entry booked and the
        energies of the current state, as the next callback would see them."""
        ud = data.userdata.copy()
        sink = np.zeros(model.nv)
        self._core(
            self._constants[self._row(model)],
            ud,
            data.time,
            data.qpos,
            data.qvel,
            data.actuator_force,
            data.qfrc_constraint,
            data.qfrc_bias,
            sink,
        )
        return ud

    @contextmanager
    def installed(self) -> Iterator[LatticeCallback]:
        """Install as mujoco's passive callback for the duration of the block.

        Nested use is allowed; installing over a different passive callback raises.
        """
        current = mujoco.get_mjcb_passive()
        if current is self.pointer:
            yield self
            return
        if current is not None:
            raise RuntimeError("another mjcb_passive callback is installed; remove it first")
        mujoco.set_mjcb_passive(self.pointer)
        try:
            yield self
        finally:
            mujoco.set_mjcb_passive(None)


_CALLBACKS: dict[object, LatticeCallback] = {}
_REGISTRIES: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}  # by symbol names: (addresses, constants)


def lattice_callback(kernel, model: mujoco.MjModel) -> LatticeCallback:
    """The process-wide compiled callback for `kernel` (compiled on first use).

    `model` (any crawler model) is only used to locate the mjData fields once.
    """
    if kernel not in _CALLBACKS:
        _CALLBACKS[kernel] = LatticeCallback(kernel, data_layout(model))
    return _CALLBACKS[kernel]


pin_module(globals())  # stable identities for the on-disk cache of closures over these
