"""Projected, block-Jacobi preconditioned conjugate gradients (numba).

The HHT system ``A a = b`` at dt ~ T_crit/10 is mass-dominated (condition
number close to 1), so warm-started CG converges in a handful of iterations;
keeping the whole iteration inside one numba call removes the Python overhead
that would otherwise dominate a 35 us matrix product.

Constraints are per node (``ctype``, :mod:`icelattice.constants`): UNCONSTRAINED;
NORMAL_FIXED, the component along the unit normal ``cnorm[i]`` is prescribed to
zero (contact, slipping); FULLY_FIXED, both components prescribed to zero
(sticking contact, pushed edge). CG runs on the
projected operator ``P A P`` whose solution has zero constrained components.

Preconditioner: the per-node 2x2 blocks (block Jacobi); with crack-lip pairs in
the matrix (:func:`pcg_pairs`) also one symmetric Gauss-Seidel sweep pair over
the pair blocks (:func:`precondition`), which see the strong coupling of the
lips' friction dashpots that block Jacobi misses (paper scene, 0.5 m/s: 8.2 ->
4.2 iterations per solve, at the same criterion).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ._numba import FASTMATH
from .constants import FULLY_FIXED, UNCONSTRAINED
from .assembly import matvec, matvec_update, sub_coupling, sub_couplings
from .forces import element_rows, flat


@njit(inline="always")
def project_row(y, i, ctype, cnorm):
    """Zero the constrained components of row i of y (N, 2) in place: for a few rows
    (:mod:`icelattice.contact.mount`); a pass over all rows is :func:`project`, the same
    operations written out (a loop over this inlined call keeps numba's reference counting
    of the arrays inside the loop: 73 us against 2.3 us on the paper's sheet)."""
    t = ctype[i]
    if t == UNCONSTRAINED:
        return
    if t == FULLY_FIXED:
        y[i, 0] = 0.0
        y[i, 1] = 0.0
    else:
        d = y[i, 0] * cnorm[i, 0] + y[i, 1] * cnorm[i, 1]
        y[i, 0] -= d * cnorm[i, 0]
        y[i, 1] -= d * cnorm[i, 1]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def project(y, ctype, cnorm):
    """Zero the constrained components of y (N, 2) in place (:func:`project_row` on every
    row, written out)."""
    for i in range(y.shape[0]):
        t = ctype[i]
        if t == UNCONSTRAINED:
            continue
        if t == FULLY_FIXED:
            y[i, 0] = 0.0
            y[i, 1] = 0.0
        else:
            d = y[i, 0] * cnorm[i, 0] + y[i, 1] * cnorm[i, 1]
            y[i, 0] -= d * cnorm[i, 0]
            y[i, 1] -= d * cnorm[i, 1]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def project_dot(q, p, ctype, cnorm):
    """:func:`project` on q, fused with the dot product ``p . q`` of the projected q (rows in
    order, as the separate passes take them); returns ``p . q``."""
    pq = 0.0
    for i in range(q.shape[0]):
        t = ctype[i]
        if t == FULLY_FIXED:
            q[i, 0] = 0.0
            q[i, 1] = 0.0
        elif t != UNCONSTRAINED:
            d = q[i, 0] * cnorm[i, 0] + q[i, 1] * cnorm[i, 1]
            q[i, 0] -= d * cnorm[i, 0]
            q[i, 1] -= d * cnorm[i, 1]
        pq += p[i, 0] * q[i, 0] + p[i, 1] * q[i, 1]
    return pq


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def block_jacobi(diag, ctype, cnorm, dinv):
    """Per-node preconditioner ``P_i (P_i A_ii P_i)^+ P_i`` as (N, 3): (xx, xy, yy).

    Free nodes: the inverse of their 2x2 diagonal block; nodes constrained
    along ``cnorm``: ``t t^T / (t.A_ii t)``; fully constrained nodes: zero.
    """
    for i in range(diag.shape[0]):
        t = ctype[i]
        a00 = diag[i, 0]
        a01 = diag[i, 1]
        a11 = diag[i, 2]
        if t == UNCONSTRAINED:
            det = a00 * a11 - a01 * a01
            dinv[i, 0] = a11 / det
            dinv[i, 1] = -a01 / det
            dinv[i, 2] = a00 / det
        elif t == FULLY_FIXED:
            dinv[i, 0] = 0.0
            dinv[i, 1] = 0.0
            dinv[i, 2] = 0.0
        else:
            tx = -cnorm[i, 1]
            ty = cnorm[i, 0]
            d = tx * (a00 * tx + a01 * ty) + ty * (a01 * tx + a11 * ty)
            dinv[i, 0] = tx * tx / d
            dinv[i, 1] = tx * ty / d
            dinv[i, 2] = ty * ty / d


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def pcg(diag, off, elements, ctype, cnorm, b, x, tol, max_iter, r, z, p, q, dinv):
    """Solve ``P A P x = P b`` in place, starting from ``x`` (warm start).

    diag, off, elements: the matrix (:class:`~icelattice.assembly.SystemMatrix`);
    see :func:`pcg_pairs` for the rest.
    """
    return pcg_pairs(diag, off, elements, _NO_PAIRS, _NO_BLOCKS, _NO_ORDER, 0, ctype, cnorm,
                     b, x, tol, max_iter, r, z, p, q, dinv)


_NO_PAIRS = np.zeros((0, 2), dtype=np.int64)
_NO_BLOCKS = np.zeros((0, 3))
_NO_ORDER = np.zeros(0, dtype=np.int64)


@njit(cache=True, boundscheck=False)
def pair_order(pairs, pblk, n_pairs, count, order):
    """The pairs with a nonzero block, ordered by their first node: for :func:`pcg_pairs`.

    pairs (P, 2) with ``pairs[q, 0] < pairs[q, 1]`` (as the lip lists store them), pblk
    (P, 3); the first ``n_pairs`` are looked at. Writes the indices of the pairs whose block
    is nonzero (a pushing lip pair has ``pblk xx + yy > 0``, any other an all-zero block)
    to ``order[:n_act]``, sorted by ``pairs[q, 0]`` (stable counting sort: O(N + P), no
    allocation); count (N + 1,) int64 is work space. Returns ``n_act``.
    """
    n = count.shape[0] - 1
    for i in range(n + 1):
        count[i] = 0
    for q in range(n_pairs):
        if pblk[q, 0] + pblk[q, 2] > 0.0:
            count[pairs[q, 0] + 1] += 1
    for i in range(n):
        count[i + 1] += count[i]
    n_act = count[n]
    for q in range(n_pairs):
        if pblk[q, 0] + pblk[q, 2] > 0.0:
            i = pairs[q, 0]
            order[count[i]] = q
            count[i] += 1
    return n_act


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _pair_matvec(pairs, pblk, order, n_act, x, y):
    """y -= the off-diagonal pair blocks times x (their diagonal is in ``diag``)."""
    xf = flat(x)
    yf = flat(y)
    for k in range(n_act):
        q = order[k]
        i, j, a, b = element_rows(pairs, q)
        sub_coupling(a, b, pblk[q, 0], pblk[q, 1], pblk[q, 2], xf, yf)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _sweep_forward(dinv, pairs, pblk, order, n_act, r, z):
    """Forward pair sweep, in place on z (N, 2) = D^+ r: makes z = w, the solution of
    ``(D + L) w = r``: ``w_j += D_j^+ B_p w_i`` over the pairs in ``order`` (first node
    ascending: w_i is final when pair (i, j) is reached, since every pair ending at i
    starts at a node < i). Returns the change of ``r . z`` it made."""
    drz = 0.0
    for k in range(n_act):
        q = order[k]
        i = pairs[q, 0]
        j = pairs[q, 1]
        s0 = pblk[q, 0] * z[i, 0] + pblk[q, 1] * z[i, 1]
        s1 = pblk[q, 1] * z[i, 0] + pblk[q, 2] * z[i, 1]
        d0 = dinv[j, 0] * s0 + dinv[j, 1] * s1
        d1 = dinv[j, 1] * s0 + dinv[j, 2] * s1
        z[j, 0] += d0
        z[j, 1] += d1
        drz += r[j, 0] * d0 + r[j, 1] * d1
    return drz


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _sweep_backward(dinv, pairs, pblk, order, n_act, r, z):
    """Backward pair sweep, in place on z = w: makes z the solution of
    ``(D + L^T) z = D w``: ``z_i += D_i^+ B_p z_j`` over the pairs in reverse ``order``
    (z_j is final when pair (i, j) is reached: every pair starting at j > i came before).
    Returns the change of ``r . z`` it made."""
    drz = 0.0
    for k in range(n_act - 1, -1, -1):
        q = order[k]
        i = pairs[q, 0]
        j = pairs[q, 1]
        s0 = pblk[q, 0] * z[j, 0] + pblk[q, 1] * z[j, 1]
        s1 = pblk[q, 1] * z[j, 0] + pblk[q, 2] * z[j, 1]
        d0 = dinv[i, 0] * s0 + dinv[i, 1] * s1
        d1 = dinv[i, 1] * s0 + dinv[i, 2] * s1
        z[i, 0] += d0
        z[i, 1] += d1
        drz += r[i, 0] * d0 + r[i, 1] * d1
    return drz


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _pair_sweeps(dinv, pairs, pblk, order, n_act, r, z):
    """z = D^+ r on entry; the pair sweeps of :func:`precondition`; returns their change
    of ``r . z``."""
    if n_act == 0:
        return 0.0
    drz = _sweep_forward(dinv, pairs, pblk, order, n_act, r, z)
    return drz + _sweep_backward(dinv, pairs, pblk, order, n_act, r, z)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def precondition(dinv, pairs, pblk, order, n_act, r, z):
    """z = M^+ r (both (N, 2)); returns ``r . z``.

    Without pairs (``n_act = 0``) M is the block-Jacobi part D (:func:`block_jacobi`,
    ``dinv`` = D^+). With pairs it is the symmetric Gauss-Seidel preconditioner of the
    pair coupling on top of it, ``M = (D + L) D^+ (D + L^T)``, L the strictly lower
    (node order) off-diagonal pair blocks ``-B_p`` of the projected matrix: z = D^+ r,
    then one forward and one backward sweep over the ``n_act`` pairs in ``order``
    (:func:`pair_order`), each touching only the pairs' nodes.
    Written as sweeps, ``M^+ = F D^+ F^T`` with ``F = F_1 ... F_K`` the backward sweep's
    elementary updates ``F_k = I + e_i D_i^+ B_k e_j^T`` (i != j, so det F_k = 1) and the
    forward sweep their transposes ``F_k^T`` (through D^+) in the opposite order:
    symmetric, and positive definite on the unconstrained subspace (D^+ is), for any order
    of the pairs, as CG needs; the order only decides whether it is exactly symmetric
    Gauss-Seidel. z is projected (every term passes through D^+, which is). The element
    coupling stays with CG: the lip friction dashpots (tangential, ~ m_red (1 - alpha)
    gamma per pair) couple the lips' nodes as strongly as their masses, the elements
    (~ a_k k) much more weakly at dt ~ T_crit/10.
    """
    rz = 0.0
    for i in range(r.shape[0]):
        z0 = dinv[i, 0] * r[i, 0] + dinv[i, 1] * r[i, 1]
        z1 = dinv[i, 1] * r[i, 0] + dinv[i, 2] * r[i, 1]
        z[i, 0] = z0
        z[i, 1] = z1
        rz += r[i, 0] * z0 + r[i, 1] * z1
    return rz + _pair_sweeps(dinv, pairs, pblk, order, n_act, r, z)


@njit(inline="always")
def cg_update(x, r, z, p, q, dinv, alpha):
    """One CG update of the node unknowns: ``x += alpha p``, ``r -= alpha q``,
    ``z = D^-1 r`` (2x2 blocks, dinv (N, 3)); returns ``(r.r, r.z)``. Shared by
    :func:`pcg_pairs` and the bordered system of :mod:`icelattice.contact.mount`.

    Over flat views of the C-contiguous arrays, so that LLVM vectorises the pass and its
    two sums (the callers' fastmath allows the reassociation): ~1.9x faster than the
    (N, 2) indexing with its run-time row strides, whose sums ran in node order."""
    n = x.shape[0]
    xf = flat(x)
    rf = flat(r)
    zf = flat(z)
    pf = flat(p)
    qf = flat(q)
    df = flat(dinv)
    rnorm2 = 0.0
    rz = 0.0
    for i in range(n):
        a = 2 * i
        b = a + 1
        d = 3 * i
        xf[a] += alpha * pf[a]
        xf[b] += alpha * pf[b]
        r0 = rf[a] - alpha * qf[a]
        r1 = rf[b] - alpha * qf[b]
        rf[a] = r0
        rf[b] = r1
        rnorm2 += r0 * r0 + r1 * r1
        z0 = df[d] * r0 + df[d + 1] * r1
        z1 = df[d + 1] * r0 + df[d + 2] * r1
        zf[a] = z0
        zf[b] = z1
        rz += r0 * z0 + r1 * z1
    return rnorm2, rz


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _setup_rows(diag, ctype, cnorm, dinv, x, q):
    """PCG's first node pass: row by row :func:`block_jacobi`, :func:`project` of x and the
    node part of :func:`~icelattice.assembly.matvec` (``q_i = A_ii x_i``)."""
    for i in range(diag.shape[0]):
        t = ctype[i]
        a00 = diag[i, 0]
        a01 = diag[i, 1]
        a11 = diag[i, 2]
        if t == UNCONSTRAINED:
            det = a00 * a11 - a01 * a01
            dinv[i, 0] = a11 / det
            dinv[i, 1] = -a01 / det
            dinv[i, 2] = a00 / det
        elif t == FULLY_FIXED:
            dinv[i, 0] = 0.0
            dinv[i, 1] = 0.0
            dinv[i, 2] = 0.0
            x[i, 0] = 0.0
            x[i, 1] = 0.0
        else:
            tx = -cnorm[i, 1]
            ty = cnorm[i, 0]
            d = tx * (a00 * tx + a01 * ty) + ty * (a01 * tx + a11 * ty)
            dinv[i, 0] = tx * tx / d
            dinv[i, 1] = tx * ty / d
            dinv[i, 2] = ty * ty / d
            dn = x[i, 0] * cnorm[i, 0] + x[i, 1] * cnorm[i, 1]
            x[i, 0] -= dn * cnorm[i, 0]
            x[i, 1] -= dn * cnorm[i, 1]
        q[i, 0] = diag[i, 0] * x[i, 0] + diag[i, 1] * x[i, 1]
        q[i, 1] = diag[i, 1] * x[i, 0] + diag[i, 2] * x[i, 1]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _initial_residual(b, q, ctype, cnorm, dinv, r, z, p, copy_p):
    """PCG's second node pass, q = A x: row by row r = P(b - q), P b, the norms
    ``(P b).(P b)`` and ``r.r``, z = D^+ r and ``r.z`` (:func:`precondition` without the
    pair sweeps), and, if ``copy_p``, p = z. Returns ``(bnorm2, rnorm2, rz)``."""
    bnorm2 = 0.0
    rnorm2 = 0.0
    rz = 0.0
    for i in range(b.shape[0]):
        b0 = b[i, 0]
        b1 = b[i, 1]
        r0 = b0 - q[i, 0]
        r1 = b1 - q[i, 1]
        t = ctype[i]
        if t == FULLY_FIXED:
            r0 = 0.0
            r1 = 0.0
            b0 = 0.0
            b1 = 0.0
        elif t != UNCONSTRAINED:
            n0 = cnorm[i, 0]
            n1 = cnorm[i, 1]
            d = r0 * n0 + r1 * n1
            r0 -= d * n0
            r1 -= d * n1
            d = b0 * n0 + b1 * n1
            b0 -= d * n0
            b1 -= d * n1
        r[i, 0] = r0
        r[i, 1] = r1
        bnorm2 += b0 * b0 + b1 * b1
        rnorm2 += r0 * r0 + r1 * r1
        z0 = dinv[i, 0] * r0 + dinv[i, 1] * r1
        z1 = dinv[i, 1] * r0 + dinv[i, 2] * r1
        z[i, 0] = z0
        z[i, 1] = z1
        rz += r0 * z0 + r1 * z1
        if copy_p:
            p[i, 0] = z0
            p[i, 1] = z1
    return bnorm2, rnorm2, rz


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def pcg_pairs(diag, off, elements, pairs, pblk, order, n_act, ctype, cnorm, b, x, tol,
              max_iter, r, z, p, q, dinv):
    """:func:`pcg` on the element matrix plus extra node-pair blocks (crack lips).

    diag (N, 3) must already hold the pairs' diagonal share
    (:func:`icelattice.contact.lips.pair_diag`); pairs (P, 2), pblk (P, 3): the pair
    blocks (the off-diagonal block of a pair is ``-pblk``); order (n_act,): the pairs
    with a nonzero block, by first node (:func:`pair_order`); r, z, p, q : (N, 2) and
    dinv : (N, 3) work arrays. Preconditioner: block Jacobi, with the symmetric
    Gauss-Seidel sweeps over the pairs when there are any (:func:`precondition`).
    Converged when ``||P(b - A x)|| <= tol * ||P b||``.

    Returns (iterations, relative residual); iterations = -1 if not converged.
    """
    n = b.shape[0]
    # the set-up in two node passes around the product's element pass; row by row the
    # operations of block_jacobi, project (x), matvec's node part, then of the residual,
    # project (r, z), the norms, precondition's D^+ r and the copy p = z, in the same
    # order (each sum taken over the rows in order), so the same bits as the separate passes
    _setup_rows(diag, ctype, cnorm, dinv, x, q)
    sub_couplings(off, elements, x, q)
    _pair_matvec(pairs, pblk, order, n_act, x, q)
    bnorm2, rnorm2, rz = _initial_residual(b, q, ctype, cnorm, dinv, r, z, p, n_act == 0)
    if bnorm2 == 0.0:
        if rnorm2 == 0.0:
            return 0, 0.0
        bnorm2 = 1.0
    thresh = tol * tol * bnorm2
    if rnorm2 <= thresh:
        return 0, np.sqrt(rnorm2 / bnorm2)
    if n_act:
        rz += _pair_sweeps(dinv, pairs, pblk, order, n_act, r, z)
        for i in range(n):
            p[i, 0] = z[i, 0]
            p[i, 1] = z[i, 1]
    beta = 0.0
    for it in range(1, max_iter + 1):
        if it == 1:
            matvec(diag, off, elements, p, q)
        else:  # p = z + beta p (the previous iteration's beta), then q = A p
            matvec_update(diag, off, elements, z, beta, p, q)
        _pair_matvec(pairs, pblk, order, n_act, p, q)
        pq = project_dot(q, p, ctype, cnorm)
        if not pq > 0.0:
            return -1, np.sqrt(rnorm2 / bnorm2)
        alpha = rz / pq
        rnorm2, rz_new = cg_update(x, r, z, p, q, dinv, alpha)
        if rnorm2 <= thresh:
            return it, np.sqrt(rnorm2 / bnorm2)
        rz_new += _pair_sweeps(dinv, pairs, pblk, order, n_act, r, z)
        beta = rz_new / rz
        rz = rz_new
    return -1, np.sqrt(rnorm2 / bnorm2)
