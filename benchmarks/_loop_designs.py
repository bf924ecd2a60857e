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
"""
from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from icelattice.assembly import sub_coupling
from icelattice.forces import bond, bond_breaks, bond_tension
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
    for q in range(n_live):
        e = np.uint64(live[q])
        sub_coupling(np.uint64(elements[e, 0]), np.uint64(elements[e, 1]), off[e, 0],
                     off[e, 1], off[e, 2], x, y)


@njit(fastmath=FASTMATH, boundscheck=False)
def element_forces_live(x, v, elements, live, n_live, k, c, l0, dl_lim, alive, f,
                        break_flags):
    """``forces.element_forces`` over the elements ``live[:n_live]`` (the intact ones, in
    order): the same bits."""
    f[:, :] = 0.0
    se = 0.0
    dp = 0.0
    fe = 0.0
    nb = 0
    for q in range(n_live):
        e = np.uint64(live[q])
        i = np.uint64(elements[e, 0])
        j = np.uint64(elements[e, 1])
        l, ux, uy, dl, dvn = bond(x, v, i, j, l0[e])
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
        f[i, 0] += fx
        f[i, 1] += fy
        f[j, 0] -= fx
        f[j, 1] -= fy
    return 0.5 * se, dp, fe, nb
