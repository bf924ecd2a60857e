"""The HHT solve on the triangular lattice's stencil: :func:`icelattice.linsolve.pcg_pairs`
over the slots of :mod:`icelattice.stencil_matrix`, vectorised.

:func:`pcg_stencil` is ``pcg_pairs``' algorithm (the same projected operator ``P A P``,
the same block-Jacobi preconditioner with the symmetric Gauss-Seidel sweeps over the
crack-lip pairs, the same warm start and stopping test) with the matrix in the stencil's
slots and the vectors in components, (2, Np) arrays. The node passes and the product are
loops over the nodes with unit-stride loads, which LLVM vectorises: one iteration on the
paper's sheet 18-19 us against 46-47 us (``benchmarks/bench_cg_kernels.py``). The sums are
taken in another order than ``pcg_pairs``' (vector lanes), so the iterates are its
iterates to rounding, not bit for bit. The projection is applied as the per-node matrix
``t t^T`` (t the tangent; 0 for a fully fixed node, I for a free one), built with the
preconditioner in one pass.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ._numba import FASTMATH
from .constants import FULLY_FIXED, UNCONSTRAINED
from .stencil_matrix import DIAG, DIAG_W, DINV, PROJ

# the rows of the (6, 2, Np) vector array (StencilPattern.vec)
_X, _B, _R, _Z, _P, _Q = range(6)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _pair_diag(pad, n_nodes, pairs, pblk, n_pairs, nod):
    """``nod[DIAG_W]`` = ``nod[DIAG]`` plus the pairs' blocks on both nodes' diagonals
    (:func:`icelattice.contact.lips.pair_diag`)."""
    for q in range(3):
        src = nod[DIAG, q]
        dst = nod[DIAG_W, q]
        for n in range(pad, pad + n_nodes):
            dst[n] = src[n]
    for p in range(n_pairs):
        for s in range(2):
            n = pairs[p, s] + pad
            nod[DIAG_W, 0, n] += pblk[p, 0]
            nod[DIAG_W, 1, n] += pblk[p, 1]
            nod[DIAG_W, 2, n] += pblk[p, 2]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def _load_nodes(src, ctype, cnorm, pad, nod):
    """Every node's projector and its block of the preconditioner
    ``P_i (P_i A_ii P_i)^+ P_i`` (:func:`icelattice.linsolve.block_jacobi`) from the
    diagonal blocks ``nod[src]``: a free node the inverse of its block, a node constrained
    along ``cnorm[i]`` ``t t^T / (t.A_ii t)`` (t the tangent), a fully fixed node zero.
    Written with selects, no branches, so that LLVM vectorises it."""
    cf = cnorm.reshape(cnorm.size)
    d0, d1, d2 = nod[src, 0], nod[src, 1], nod[src, 2]
    m0, m1, m2 = nod[DINV, 0], nod[DINV, 1], nod[DINV, 2]
    p0, p1, p2 = nod[PROJ, 0], nod[PROJ, 1], nod[PROJ, 2]
    for i in range(np.uint64(ctype.shape[0])):
        n = i + np.uint64(pad)
        a00 = d0[n]
        a01 = d1[n]
        a11 = d2[n]
        t = ctype[i]
        tx = -cf[2 * i + 1]
        ty = cf[2 * i]
        free = t == UNCONSTRAINED
        fixed = t == FULLY_FIXED
        # free: P = I, A^-1 = adj(A) / det; along cnorm: P = t t^T, t t^T / (t.A t)
        e0 = a11 if free else tx * tx
        e1 = -a01 if free else tx * ty
        e2 = a00 if free else ty * ty
        den = a00 * a11 - a01 * a01 if free else tx * (a00 * tx + a01 * ty) + ty * (
            a01 * tx + a11 * ty)
        inv = 0.0 if fixed else 1.0 / den
        m0[n] = e0 * inv
        m1[n] = e1 * inv
        m2[n] = e2 * inv
        p0[n] = 0.0 if fixed else (1.0 if free else tx * tx)
        p1[n] = 0.0 if fixed or free else tx * ty
        p2[n] = 0.0 if fixed else (1.0 if free else ty * ty)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _load_vectors(b, x, pad, nod, vec):
    """b and the projected warm start x (N, 2) into their components."""
    bf = b.reshape(b.size)
    xf = x.reshape(x.size)
    p0, p1, p2 = nod[PROJ, 0], nod[PROJ, 1], nod[PROJ, 2]
    x0, x1, b0, b1 = vec[_X, 0], vec[_X, 1], vec[_B, 0], vec[_B, 1]
    for i in range(np.uint64(x.shape[0])):
        n = i + np.uint64(pad)
        b0[n] = bf[2 * i]
        b1[n] = bf[2 * i + 1]
        y0 = xf[2 * i]
        y1 = xf[2 * i + 1]
        x0[n] = p0[n] * y0 + p1[n] * y1
        x1[n] = p1[n] * y0 + p2[n] * y1


@njit(cache=True, boundscheck=False)
def _store(vec, pad, x):
    """x (N, 2) = the solution in the slots."""
    xf = x.reshape(x.size)
    x0, x1 = vec[_X, 0], vec[_X, 1]
    for i in range(np.uint64(x.shape[0])):
        n = i + np.uint64(pad)
        xf[2 * i] = x0[n]
        xf[2 * i + 1] = x1[n]


@njit(inline="always")
def _couple(n, d, b0, b1, b2, x0, x1):
    """(B_t[n] x_{n+d} + B_t[n-d] x_{n-d}) for one direction: (xx, xy, yy) blocks b0, b1,
    b2 by slot, x in components; n, d unsigned."""
    m = n + d
    l = n - d
    xa0 = x0[m]
    xa1 = x1[m]
    xb0 = x0[l]
    xb1 = x1[l]
    s0 = b0[n] * xa0 + b1[n] * xa1 + b0[l] * xb0 + b1[l] * xb1
    s1 = b1[n] * xa0 + b2[n] * xa1 + b1[l] * xb0 + b2[l] * xb1
    return s0, s1


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def _product(dirs, pad, n_nodes, blk, nod, dsrc, vec, src, project):
    """q = A v for v = ``vec[src]`` (x or p), in components into ``vec[_Q]``, with the
    diagonal blocks ``nod[dsrc]``; with ``project`` q projected and ``v . q`` returned
    (else 0)."""
    ua = np.uint64(dirs[0])
    ub = np.uint64(dirs[1])
    uc = np.uint64(dirs[2])
    a0, a1, a2 = blk[0, 0], blk[0, 1], blk[0, 2]
    b0, b1, b2 = blk[1, 0], blk[1, 1], blk[1, 2]
    c0, c1, c2 = blk[2, 0], blk[2, 1], blk[2, 2]
    d0, d1, d2 = nod[dsrc, 0], nod[dsrc, 1], nod[dsrc, 2]
    p0, p1, p2 = nod[PROJ, 0], nod[PROJ, 1], nod[PROJ, 2]
    x0, x1 = vec[src, 0], vec[src, 1]
    q0, q1 = vec[_Q, 0], vec[_Q, 1]
    lo = np.uint64(pad)
    hi = np.uint64(pad + n_nodes)
    pq = 0.0
    for n in range(lo, hi):
        v0 = x0[n]
        v1 = x1[n]
        sa0, sa1 = _couple(n, ua, a0, a1, a2, x0, x1)
        sb0, sb1 = _couple(n, ub, b0, b1, b2, x0, x1)
        sc0, sc1 = _couple(n, uc, c0, c1, c2, x0, x1)
        y0 = d0[n] * v0 + d1[n] * v1 - (sa0 + sb0 + sc0)
        y1 = d1[n] * v0 + d2[n] * v1 - (sa1 + sb1 + sc1)
        if project:
            w0 = p0[n] * y0 + p1[n] * y1
            w1 = p1[n] * y0 + p2[n] * y1
            y0 = w0
            y1 = w1
            pq += v0 * y0 + v1 * y1
        q0[n] = y0
        q1[n] = y1
    return pq


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def _initial_residual(pad, n_nodes, nod, vec):
    """r = P(b - q), (P b).(P b), r.r, z = D^+ r, r.z, p = z. Returns the three sums."""
    p0, p1, p2 = nod[PROJ, 0], nod[PROJ, 1], nod[PROJ, 2]
    m0, m1, m2 = nod[DINV, 0], nod[DINV, 1], nod[DINV, 2]
    b0, b1, q0, q1 = vec[_B, 0], vec[_B, 1], vec[_Q, 0], vec[_Q, 1]
    r0, r1, z0, z1 = vec[_R, 0], vec[_R, 1], vec[_Z, 0], vec[_Z, 1]
    s0, s1 = vec[_P, 0], vec[_P, 1]
    bn = 0.0
    rn = 0.0
    rz = 0.0
    for n in range(np.uint64(pad), np.uint64(pad + n_nodes)):
        e0 = b0[n] - q0[n]
        e1 = b1[n] - q1[n]
        pb0 = p0[n] * b0[n] + p1[n] * b1[n]
        pb1 = p1[n] * b0[n] + p2[n] * b1[n]
        g0 = p0[n] * e0 + p1[n] * e1
        g1 = p1[n] * e0 + p2[n] * e1
        h0 = m0[n] * g0 + m1[n] * g1
        h1 = m1[n] * g0 + m2[n] * g1
        r0[n] = g0
        r1[n] = g1
        z0[n] = h0
        z1[n] = h1
        s0[n] = h0
        s1[n] = h1
        bn += pb0 * pb0 + pb1 * pb1
        rn += g0 * g0 + g1 * g1
        rz += g0 * h0 + g1 * h1
    return bn, rn, rz


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def _direction(pad, n_nodes, vec, beta):
    """p = z + beta p."""
    z0, z1, s0, s1 = vec[_Z, 0], vec[_Z, 1], vec[_P, 0], vec[_P, 1]
    for n in range(np.uint64(pad), np.uint64(pad + n_nodes)):
        s0[n] = z0[n] + beta * s0[n]
        s1[n] = z1[n] + beta * s1[n]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def _update(pad, n_nodes, nod, vec, alpha):
    """x += alpha p, r -= alpha q, z = D^+ r; returns (r.r, r.z)."""
    m0, m1, m2 = nod[DINV, 0], nod[DINV, 1], nod[DINV, 2]
    x0, x1, r0, r1 = vec[_X, 0], vec[_X, 1], vec[_R, 0], vec[_R, 1]
    z0, z1, s0, s1 = vec[_Z, 0], vec[_Z, 1], vec[_P, 0], vec[_P, 1]
    q0, q1 = vec[_Q, 0], vec[_Q, 1]
    rn = 0.0
    rz = 0.0
    for n in range(np.uint64(pad), np.uint64(pad + n_nodes)):
        x0[n] += alpha * s0[n]
        x1[n] += alpha * s1[n]
        g0 = r0[n] - alpha * q0[n]
        g1 = r1[n] - alpha * q1[n]
        r0[n] = g0
        r1[n] = g1
        h0 = m0[n] * g0 + m1[n] * g1
        h1 = m1[n] * g0 + m2[n] * g1
        z0[n] = h0
        z1[n] = h1
        rn += g0 * g0 + g1 * g1
        rz += g0 * h0 + g1 * h1
    return rn, rz


# -- the crack-lip pairs (node-pair blocks; the off-diagonal block of a pair is -pblk) ---

@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _pair_product(pairs, pblk, order, n_act, pad, vec, src):
    """q -= the pairs' off-diagonal blocks times v = ``vec[src]`` (q not yet projected)."""
    x0, x1, q0, q1 = vec[src, 0], vec[src, 1], vec[_Q, 0], vec[_Q, 1]
    for k in range(n_act):
        o = order[k]
        i = pairs[o, 0] + pad
        j = pairs[o, 1] + pad
        bxx = pblk[o, 0]
        bxy = pblk[o, 1]
        byy = pblk[o, 2]
        xi0 = x0[i]
        xi1 = x1[i]
        xj0 = x0[j]
        xj1 = x1[j]
        q0[i] -= bxx * xj0 + bxy * xj1
        q1[i] -= bxy * xj0 + byy * xj1
        q0[j] -= bxx * xi0 + bxy * xi1
        q1[j] -= bxy * xi0 + byy * xi1


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _project_all(pad, n_nodes, nod, vec, src):
    """q projected; returns v . q for v = ``vec[src]``."""
    p0, p1, p2 = nod[PROJ, 0], nod[PROJ, 1], nod[PROJ, 2]
    x0, x1, q0, q1 = vec[src, 0], vec[src, 1], vec[_Q, 0], vec[_Q, 1]
    pq = 0.0
    for n in range(np.uint64(pad), np.uint64(pad + n_nodes)):
        y0 = p0[n] * q0[n] + p1[n] * q1[n]
        y1 = p1[n] * q0[n] + p2[n] * q1[n]
        q0[n] = y0
        q1[n] = y1
        pq += x0[n] * y0 + x1[n] * y1
    return pq


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _sweeps(pairs, pblk, order, n_act, pad, nod, vec):
    """The symmetric Gauss-Seidel pair sweeps on z = D^+ r
    (:func:`icelattice.linsolve.precondition`); returns their change of ``r . z``."""
    if n_act == 0:
        return 0.0
    m0, m1, m2 = nod[DINV, 0], nod[DINV, 1], nod[DINV, 2]
    r0, r1, z0, z1 = vec[_R, 0], vec[_R, 1], vec[_Z, 0], vec[_Z, 1]
    drz = 0.0
    for k in range(n_act):  # forward: w_j += D_j^+ B w_i
        o = order[k]
        drz += _pair_update(o, pairs[o, 0] + pad, pairs[o, 1] + pad, pblk, m0, m1, m2, r0, r1,
                            z0, z1)
    for k in range(n_act - 1, -1, -1):  # backward: z_i += D_i^+ B z_j
        o = order[k]
        drz += _pair_update(o, pairs[o, 1] + pad, pairs[o, 0] + pad, pblk, m0, m1, m2, r0, r1,
                            z0, z1)
    return drz


@njit(inline="always")
def _pair_update(o, src, dst, pblk, m0, m1, m2, r0, r1, z0, z1):
    """z_dst += D_dst^+ B_o z_src (one pair of a sweep); returns its change of r . z."""
    s0 = pblk[o, 0] * z0[src] + pblk[o, 1] * z1[src]
    s1 = pblk[o, 1] * z0[src] + pblk[o, 2] * z1[src]
    e0 = m0[dst] * s0 + m1[dst] * s1
    e1 = m1[dst] * s0 + m2[dst] * s1
    z0[dst] += e0
    z1[dst] += e1
    return r0[dst] * e0 + r1[dst] * e1


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _copy_p(pad, n_nodes, vec):
    """p = z."""
    z0, z1, s0, s1 = vec[_Z, 0], vec[_Z, 1], vec[_P, 0], vec[_P, 1]
    for n in range(pad, pad + n_nodes):
        s0[n] = z0[n]
        s1[n] = z1[n]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def pcg_stencil(dirs, sbase, pad, blk, nod, vec, pairs, pblk, n_pairs, order, n_act, ctype,
                cnorm, b, x, tol, max_iter):
    """:func:`icelattice.linsolve.pcg_pairs` over the stencil
    (:meth:`~icelattice.stencil_matrix.StencilPattern.args`, as the assembly left them):
    solve ``P A P x = P b`` from the warm start x (N, 2), in place. pairs (P, 2), pblk
    (P, 3): the crack-lip pair blocks (the off-diagonal block of a pair is ``-pblk``), the
    first ``n_pairs`` in the matrix (their share of the diagonal added here); order
    (n_act,): those with a nonzero block, by first node (:func:`~icelattice.linsolve.
    pair_order`). Converged when ``||P(b - A x)|| <= tol ||P b||``. Returns (iterations,
    relative residual); iterations = -1 if not converged (x then holds the last iterate)."""
    n = x.shape[0]
    dsrc = DIAG
    if n_pairs:
        _pair_diag(pad, n, pairs, pblk, n_pairs, nod)
        dsrc = DIAG_W
    _load_nodes(dsrc, ctype, cnorm, pad, nod)
    _load_vectors(b, x, pad, nod, vec)
    _product(dirs, pad, n, blk, nod, dsrc, vec, _X, False)
    if n_act:
        _pair_product(pairs, pblk, order, n_act, pad, vec, _X)
    bnorm2, rnorm2, rz = _initial_residual(pad, n, nod, vec)
    if bnorm2 == 0.0:
        if rnorm2 == 0.0:
            _store(vec, pad, x)
            return 0, 0.0
        bnorm2 = 1.0
    thresh = tol * tol * bnorm2
    if rnorm2 <= thresh:
        _store(vec, pad, x)
        return 0, np.sqrt(rnorm2 / bnorm2)
    if n_act:
        rz += _sweeps(pairs, pblk, order, n_act, pad, nod, vec)
        _copy_p(pad, n, vec)
    beta = 0.0
    for it in range(1, max_iter + 1):
        if it > 1:
            _direction(pad, n, vec, beta)
        if n_act:
            _product(dirs, pad, n, blk, nod, dsrc, vec, _P, False)
            _pair_product(pairs, pblk, order, n_act, pad, vec, _P)
            pq = _project_all(pad, n, nod, vec, _P)
        else:
            pq = _product(dirs, pad, n, blk, nod, dsrc, vec, _P, True)
        if not pq > 0.0:
            _store(vec, pad, x)
            return -1, np.sqrt(rnorm2 / bnorm2)
        alpha = rz / pq
        rnorm2, rz_new = _update(pad, n, nod, vec, alpha)
        if rnorm2 <= thresh:
            _store(vec, pad, x)
            return it, np.sqrt(rnorm2 / bnorm2)
        rz_new += _sweeps(pairs, pblk, order, n_act, pad, nod, vec)
        beta = rz_new / rz
        rz = rz_new
    _store(vec, pad, x)
    return -1, np.sqrt(rnorm2 / bnorm2)
