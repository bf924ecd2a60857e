"""Alternative designs of the hot element loops, for :mod:`bench_loop_designs` (tried in
stop 22, not adopted: each is timed there against the production kernel it would replace).

Every kernel takes the production kernels' arrays (:mod:`icelattice.forces`,
:mod:`icelattice.assembly`): ``x, v`` (N, 2) m, m/s; ``elements`` (E, 2) int32 node
indices, first < second, listed by first node; ``k, c, l0`` (E,) N/m, N s/m, m; ``alive``
(E,) uint8; ``f`` (N, 2) N, overwritten. What each computes against the production
kernel is checked in ``tests/test_loop_designs.py``.

- :func:`forces_blocked`: the plain force loop (``bench_kernels.plain_forces``) by first
  node, its force kept in registers across its elements (same operations in the same order:
  the same bits); the store-to-load chain through ``f[i]`` is gone.
- :func:`forces_flat`: the plain loop over flat (2N,) views of x, v, f (no run-time row
  stride), numba's numpy error model (no zero-divisor check); the same bits.
- :func:`forces_no_root`: the plain loop with the square root and the division replaced by
  a multiply-add (wrong forces: a timing floor, the cost of the loop without the divider).
- :func:`forces_rsqrt14`: 1/l from AVX-512's 14-bit reciprocal square root estimate and two
  Newton steps (l = s / sqrt(s)); forces within ~1e-11 of the plain loop's. Only where the
  CPU has AVX-512 (:data:`HAS_AVX512`).
- :func:`matvec_rows`: CG's product row by row (each node gathers its elements' blocks
  through a node -> element list, no scatter) instead of element by element.
- :func:`matvec_live`, :func:`element_forces_live`: the product and ``forces.element_forces``
  over a list of the intact elements (no per-element ``alive`` test).
- :func:`element_pass_simd` (stop 23): ``forces.element_forces`` in two phases, the first
  (every element's force, the failure rule, the energies) branch-free and vectorised by
  LLVM with gathers (``noalias`` and numpy's error model, :data:`SIMD`), the second the
  forces onto the nodes: by elements (:func:`scatter_element_forces`) or by nodes
  (:func:`gather_node_forces`, :func:`gather_node_forces_simd` over
  :func:`node_incidence`'s slots).
"""
from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from icelattice.assembly import sub_coupling
from icelattice.forces import bond, bond_breaks, bond_tension, element_rows, flat
from icelattice._numba import FASTMATH


def _has_avx512() -> bool:
    try:
        with open("/proc/cpuinfo") as fh:
            return any(line.startswith("flags") and " avx512f" in line for line in fh)
    except OSError:
        return False


#: the CPU has AVX-512F (``forces_rsqrt14`` may run)
HAS_AVX512 = _has_avx512()


@intrinsic
def _rsqrt14(typingctx, s):
    """AVX-512's vrsqrt14sd of a float64: 1/sqrt(s) to a relative 2^-14."""
    sig = types.float64(types.float64)

    def codegen(context, builder, signature, args):
        vt = ir.VectorType(ir.DoubleType(), 2)
        fnty = ir.FunctionType(vt, [vt, vt, vt, ir.IntType(8)])
        fn = builder.module.declare_intrinsic("llvm.x86.avx512.rsqrt14.sd", fnty=fnty)
        vec = builder.insert_element(ir.Constant(vt, ir.Undefined), args[0],
                                     ir.Constant(ir.IntType(32), 0))
        r = builder.call(fn, [vec, vec, vec, ir.Constant(ir.IntType(8), -1)])
        return builder.extract_element(r, ir.Constant(ir.IntType(32), 0))

    return sig, codegen


@njit(fastmath=FASTMATH, boundscheck=False)
def forces_blocked(x, v, elements, eptr, k, c, l0, alive, f):
    """Plain forces by first node: ``eptr`` (N + 1,) int64, the elements of first node i are
    ``eptr[i]:eptr[i + 1]``."""
    f[:, :] = 0.0
    for i0 in range(eptr.shape[0] - 1):
        i = np.uint64(i0)
        fi0 = f[i, 0]  # every element ending at i (first node < i) came before
        fi1 = f[i, 1]
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        vi0 = v[i, 0]
        vi1 = v[i, 1]
        for e in range(eptr[i0], eptr[i0 + 1]):
            if alive[e] == 0:
                continue
            j = np.uint64(elements[e, 1])
            dx = x[j, 0] - xi0
            dy = x[j, 1] - xi1
            l = np.sqrt(dx * dx + dy * dy)
            inv = 1.0 / l
            ux = dx * inv
            uy = dy * inv
            s = k[e] * (l - l0[e]) + c[e] * ((v[j, 0] - vi0) * ux + (v[j, 1] - vi1) * uy)
            fx = s * ux
            fy = s * uy
            fi0 += fx
            fi1 += fy
            f[j, 0] -= fx
            f[j, 1] -= fy
        f[i, 0] = fi0
        f[i, 1] = fi1


@njit(fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def forces_flat(x, v, elements, k, c, l0, alive, f):
    """Plain forces over flat (2N,) views."""
    nn = 2 * x.shape[0]
    xf = x.reshape(nn)
    vf = v.reshape(nn)
    ff = f.reshape(nn)
    for p in range(nn):
        ff[p] = 0.0
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        i = np.uint64(2 * elements[e, 0])
        j = np.uint64(2 * elements[e, 1])
        dx = xf[j] - xf[i]
        dy = xf[j + 1] - xf[i + 1]
        l = np.sqrt(dx * dx + dy * dy)
        inv = 1.0 / l
        ux = dx * inv
        uy = dy * inv
        s = k[e] * (l - l0[e]) + c[e] * ((vf[j] - vf[i]) * ux + (vf[j + 1] - vf[i + 1]) * uy)
        fx = s * ux
        fy = s * uy
        ff[i] += fx
        ff[i + 1] += fy
        ff[j] -= fx
        ff[j + 1] -= fy


@njit(fastmath=FASTMATH, boundscheck=False)
def forces_no_root(x, v, elements, k, c, l0, alive, f):
    """The plain loop without its square root and division (wrong forces; timing only)."""
    f[:, :] = 0.0
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        i = np.uint64(elements[e, 0])
        j = np.uint64(elements[e, 1])
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        s2 = dx * dx + dy * dy
        inv = 1.5 - 0.5 * s2
        l = s2 * inv
        ux = dx * inv
        uy = dy * inv
        s = k[e] * (l - l0[e]) + c[e] * ((v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy)
        fx = s * ux
        fy = s * uy
        f[i, 0] += fx
        f[i, 1] += fy
        f[j, 0] -= fx
        f[j, 1] -= fy


@njit(fastmath=FASTMATH, boundscheck=False)
def forces_rsqrt14(x, v, elements, k, c, l0, alive, f):
    """Plain forces with 1/l = rsqrt14(l^2) and two Newton steps (AVX-512 only)."""
    f[:, :] = 0.0
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        i = np.uint64(elements[e, 0])
        j = np.uint64(elements[e, 1])
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        s2 = dx * dx + dy * dy
        y = _rsqrt14(s2)
        h = 0.5 * s2
        y = y * (1.5 - h * y * y)  # 2^-14 -> 2^-28 -> 2^-56 relative
        y = y * (1.5 - h * y * y)
        l = s2 * y
        ux = dx * y
        uy = dy * y
        s = k[e] * (l - l0[e]) + c[e] * ((v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy)
        fx = s * ux
        fy = s * uy
        f[i, 0] += fx
        f[i, 1] += fy
        f[j, 0] -= fx
        f[j, 1] -= fy


def row_lists(n_nodes: int, elements: np.ndarray):
    """(ptr (N + 1,), nbr, eidx) int64: for node i, ``nbr[ptr[i]:ptr[i + 1]]`` its neighbours
    through an element and ``eidx`` those elements, by neighbour."""
    el = elements.astype(np.int64)
    rows = np.concatenate([el[:, 0], el[:, 1]])
    cols = np.concatenate([el[:, 1], el[:, 0]])
    eid = np.concatenate([np.arange(len(el)), np.arange(len(el))])
    o = np.lexsort((cols, rows))
    ptr = np.zeros(n_nodes + 1, np.int64)
    np.add.at(ptr, rows + 1, 1)
    return np.cumsum(ptr), cols[o].copy(), eid[o].copy()


@njit(fastmath=FASTMATH, boundscheck=False)
def matvec_rows(diag, ptr, nbr, eidx, off, x, y):
    """y = A x row by row: ``A_ii x_i - sum_e B_e x_j`` over node i's elements."""
    for i in range(diag.shape[0]):
        x0 = x[i, 0]
        x1 = x[i, 1]
        s0 = diag[i, 0] * x0 + diag[i, 1] * x1
        s1 = diag[i, 1] * x0 + diag[i, 2] * x1
        for q in range(ptr[i], ptr[i + 1]):
            j = np.uint64(nbr[q])
            e = np.uint64(eidx[q])
            xj0 = x[j, 0]
            xj1 = x[j, 1]
            s0 -= off[e, 0] * xj0 + off[e, 1] * xj1
            s1 -= off[e, 1] * xj0 + off[e, 2] * xj1
        y[i, 0] = s0
        y[i, 1] = s1


@njit(fastmath=FASTMATH, boundscheck=False)
def matvec_live(diag, off, elements, live, n_live, x, y):
    """``assembly.matvec`` over the elements ``live[:n_live]`` only (a broken element's block
    is zero, so the same bits for finite x)."""
    for i in range(x.shape[0]):
        y[i, 0] = diag[i, 0] * x[i, 0] + diag[i, 1] * x[i, 1]
        y[i, 1] = diag[i, 1] * x[i, 0] + diag[i, 2] * x[i, 1]
    xf = flat(x)
    yf = flat(y)
    for q in range(n_live):
        e = np.uint64(live[q])
        i, j, a, b = element_rows(elements, e)
        sub_coupling(a, b, off[e, 0], off[e, 1], off[e, 2], xf, yf)


@njit(fastmath=FASTMATH, boundscheck=False)
def element_forces_live(x, v, elements, live, n_live, k, c, l0, dl_lim, alive, f,
                        break_flags):
    """``forces.element_forces`` over the elements ``live[:n_live]`` (the intact ones, in
    order): the same bits."""
    xf = flat(x)
    vf = flat(v)
    ff = flat(f)
    ff[:] = 0.0
    one = np.uint64(1)
    se = 0.0
    dp = 0.0
    fe = 0.0
    nb = 0
    for r in range(n_live):
        e = np.uint64(live[r])
        i, j, p, q = element_rows(elements, e)
        l, ux, uy, dl, dvn = bond(xf, vf, p, q, l0[e])
        if bond_breaks(dl, dl_lim[e]):
            alive[e] = 0
            break_flags[e] = 1
            fe += 0.5 * k[e] * dl * dl
            nb += 1
            continue
        s, kd, cd = bond_tension(k[e], c[e], dl, dvn)
        se += kd * dl
        dp += cd * dvn
        fx = s * ux
        fy = s * uy
        ff[p] += fx
        ff[p + one] += fy
        ff[q] -= fx
        ff[q + one] -= fy
    return 0.5 * se, dp, fe, nb


# -- (d) SIMD: the element pass in two phases, the first one vectorised ------------------

def _register_noalias_option() -> bool:
    """Let ``@njit`` take ``noalias=True``: numba has the compiler flag (its parfors set it,
    and it marks every pointer argument ``noalias`` for LLVM) but no jit option for it. A
    loop that gathers (``x[elements[e, 0]]``) and stores (``out[e]``) is vectorised by LLVM
    only when it knows the two cannot overlap, which it cannot check at run time. A
    benchmark experiment: numba's internals, not its API; False where they differ."""
    try:
        from numba.core import cpu
        from numba.core.options import _mapping
    except ImportError:
        return False
    cpu.CPUTargetOptions.noalias = _mapping("noalias")
    return True


#: ``@njit(noalias=True)`` is available (:func:`_register_noalias_option`)
HAS_NOALIAS = _register_noalias_option()
#: the jit options of a vectorisable gather loop: no aliasing between the arguments (every
#: caller passes distinct arrays), numpy's error model (a division without the zero check,
#: whose early exit stops the vectoriser)
SIMD = dict(fastmath=FASTMATH, boundscheck=False, error_model="numpy",
            **({"noalias": True} if HAS_NOALIAS else {}))

#: the slots of a node in :func:`node_incidence` (a triangular lattice node has <= 6 elements)
NODE_SLOTS = 8


@njit(**SIMD)
def element_pass_simd(x, v, first, second, k, c, l0, dl_lim, alive, fe_x, fe_y):
    """Phase 1 of ``forces.element_forces`` without the scatter, branch-free so that LLVM
    vectorises it (gathers of the nodes' x, v; ``first``, ``second`` (E,) int32 the columns
    of ``elements``, contiguous: strided index loads cost the vector loop 1.7x): each
    element's force on its first node
    ``s u`` into ``fe_x[e], fe_y[e]`` ((E + 1,), N; the last entry is the padding's 0, not
    written), the failure rule applied (``alive`` updated; the broken and the already
    broken carry 0). Returns (strain J, damping W, fracture J, breaks) as element_forces
    (the sums reassociated). ``max(l, 1e-300)``: a dead element's coincident nodes give a
    zero direction, not 0 * inf = NaN, in the masked products; a live one breaks first."""
    se = 0.0
    dp = 0.0
    fe = 0.0
    nb = 0.0
    for e in range(first.shape[0]):
        i = first[e]
        j = second[e]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        l = np.sqrt(dx * dx + dy * dy)
        inv = 1.0 / max(l, 1e-300)
        ux = dx * inv
        uy = dy * inv
        dvn = (v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy
        dl = l - l0[e]
        was = np.float64(alive[e])
        brk = was if abs(dl) > dl_lim[e] else 0.0
        keep = was - brk
        kd = k[e] * dl
        cd = c[e] * dvn
        s = (kd + cd) * keep
        fe_x[e] = s * ux
        fe_y[e] = s * uy
        se += kd * dl * keep
        dp += cd * dvn * keep
        fe += 0.5 * kd * dl * brk
        nb += brk
        alive[e] = np.uint8(keep)
    return 0.5 * se, dp, fe, nb


@njit(fastmath=FASTMATH, boundscheck=False)
def scatter_element_forces(elements, alive, fe_x, fe_y, f):
    """Phase 2 by elements: f = the scatter of :func:`element_pass_simd`'s forces, in
    element order (element_forces' order)."""
    f[:, :] = 0.0
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        i = np.uint64(elements[e, 0])
        j = np.uint64(elements[e, 1])
        fx = fe_x[e]
        fy = fe_y[e]
        f[i, 0] += fx
        f[i, 1] += fy
        f[j, 0] -= fx
        f[j, 1] -= fy


def node_incidence(n_nodes: int, elements: np.ndarray):
    """(inc (N * NODE_SLOTS,) int32, sign (N * NODE_SLOTS,) float64): node i's elements in
    slots ``i * NODE_SLOTS + s``, ascending, +1 where i is the first node, -1 the second; the
    free slots point at element E (the padding entry) with sign 0."""
    e_count = elements.shape[0]
    inc = np.full(n_nodes * NODE_SLOTS, e_count, np.int32)
    sign = np.zeros(n_nodes * NODE_SLOTS)
    used = np.zeros(n_nodes, np.int64)
    for e, (i, j) in enumerate(elements):
        for node, sg in ((i, 1.0), (j, -1.0)):
            if used[node] == NODE_SLOTS:
                raise ValueError(f"node {node} has more than {NODE_SLOTS} elements")
            inc[node * NODE_SLOTS + used[node]] = e
            sign[node * NODE_SLOTS + used[node]] = sg
            used[node] += 1
    return inc, sign


def _gather_node_forces(inc, sign, fe_x, fe_y, ff):
    """Phase 2 by nodes: each node sums its slots' signed element forces (no scatter) into
    ``ff``, the flat (2N,) view of f (a run-time row stride stops the vectoriser)."""
    for i in range(ff.shape[0] // 2):
        sx = 0.0
        sy = 0.0
        for s in range(NODE_SLOTS):
            q = inc[i * NODE_SLOTS + s]
            w = sign[i * NODE_SLOTS + s]
            sx += w * fe_x[q]
            sy += w * fe_y[q]
        ff[2 * i] = sx
        ff[2 * i + 1] = sy


#: :func:`_gather_node_forces` as LLVM compiles it without and with the aliasing guarantee
#: (scalar; vectorised with gathers)
gather_node_forces = njit(fastmath=FASTMATH, boundscheck=False)(_gather_node_forces)
gather_node_forces_simd = njit(**SIMD)(_gather_node_forces)


def vector_gathers(fn) -> int:
    """The number of vector gather instructions in ``fn``'s compiled code (its first
    signature; a ValueError before its first call): > 0 when LLVM vectorised its gather
    loop."""
    if not fn.signatures:
        raise ValueError(f"{fn.__name__} is not compiled yet: call it once")
    return sum(asm.count("vgather") for asm in fn.inspect_asm().values())


def packed_sqrts(fn) -> int:
    """The number of packed (vector) square roots in ``fn``'s compiled code (its first
    signature; a ValueError before its first call): > 0 when LLVM vectorised a loop with a
    square root, whether it loads the lanes with gathers (Intel's AVX2 cores) or one by one
    (its cost model for AMD's Zen 3, where gathers are slow)."""
    if not fn.signatures:
        raise ValueError(f"{fn.__name__} is not compiled yet: call it once")
    return sum(asm.count("sqrtpd") for asm in fn.inspect_asm().values())  # vsqrtpd too


def two_phase_element_forces(elements: np.ndarray, n_nodes: int):
    """A stand-in for ``forces.element_forces`` (its signature) over this sheet's elements:
    :func:`element_pass_simd`, then :func:`gather_node_forces`, then the break flags. For
    compiling into a copy of the explicit loop (``bench_loop_designs --in-loop``): the
    index columns and node slots are frozen into the compiled code as constants, and the
    element forces and the intact flags before the pass are allocated per call (~1 us, a
    cost production code would not pay)."""
    first = np.ascontiguousarray(elements[:, 0])
    second = np.ascontiguousarray(elements[:, 1])
    inc, sign = node_incidence(n_nodes, elements)
    n_el = elements.shape[0]

    @njit
    def element_forces(x, v, elements, k, c, l0, dl_lim, alive, f, break_flags):
        fe_x = np.empty(n_el + 1)
        fe_y = np.empty(n_el + 1)
        fe_x[n_el] = 0.0
        fe_y[n_el] = 0.0
        was = alive.copy()
        se, dp, fe, nb = element_pass_simd(x, v, first, second, k, c, l0, dl_lim, alive,
                                           fe_x, fe_y)
        gather_node_forces(inc, sign, fe_x, fe_y, f.reshape(2 * f.shape[0]))
        n_breaks = int(nb)
        if n_breaks:
            for e in range(n_el):
                if was[e] != 0 and alive[e] == 0:
                    break_flags[e] = 1
        return se, dp, fe, n_breaks

    return element_forces
