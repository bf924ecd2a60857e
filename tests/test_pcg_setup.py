"""PCG's set-up in two fused node passes (:func:`icelattice.linsolve.pcg_pairs`).

The set-up (block Jacobi, projection of the warm start, the product's node part; the
residual, the projections, the norms, ``D^+ r`` and ``p = z``) runs in two node passes
around the product's element pass, each row with the operations of the separate kernels
in their order, so the solve must give, bit for bit, what the separate passes give:
checked against the PCG written with the separate kernels (the code before the fusion),
on random systems with pair blocks and all three constraint types, for 1, 3 and all
iterations (exact equality, not a tolerance). Also: a warm start that meets the criterion
returns at once; in element order or shuffled, the solve meets CG's criterion measured
with an independent scipy matrix and agrees with a direct solve to the bound it implies.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl
from numba import njit

from icelattice._numba import FASTMATH
from icelattice.assembly import SystemMatrix, matvec, matvec_update
from icelattice.constants import FULLY_FIXED, NORMAL_FIXED, UNCONSTRAINED
from icelattice.contact.lips import pair_diag
from icelattice.linsolve import (_pair_matvec, _pair_sweeps, block_jacobi, cg_update,
                                 pair_order, pcg_pairs, precondition, project, project_dot)


def _system(seed, n=600, n_pairs=60):
    """A random SPD system in the solver's layout, elements listed by first node."""
    rng = np.random.default_rng(seed)
    live = np.setdiff1d(np.arange(n), [0, 1, 150, 151, 152, 2000, 2001, n - 1])  # untouched
    el = set()
    for i in live[:-1]:
        for _ in range(rng.integers(0, 5)):
            j = live[min(len(live) - 1, np.searchsorted(live, i) + rng.integers(1, 40))]
            if j > i:
                el.add((int(i), int(j)))
    elements = np.array(sorted(el), dtype=np.int32)
    w = rng.random(len(elements)) + 0.1
    ang = rng.random(len(elements)) * 2 * np.pi
    ux, uy = np.cos(ang), np.sin(ang)
    off = np.stack([w * ux * ux, w * ux * uy, w * uy * uy], axis=1)
    mass = rng.random(n) + 1.0
    diag = np.zeros((n, 3))
    diag[:, 0] = mass
    diag[:, 2] = mass
    for e, (i, j) in enumerate(elements):
        diag[i] += off[e]
        diag[j] += off[e]
    a = rng.integers(0, n - 1, n_pairs)
    b = np.minimum(n - 1, a + rng.integers(1, 250, n_pairs))
    keep = a < b
    pairs = np.stack([a[keep], b[keep]], axis=1).astype(np.int64)
    pw = rng.random(len(pairs)) * 0.5
    pblk = np.stack([pw, 0.3 * pw, pw], axis=1)
    pblk[::5] = 0.0  # pairs not pushing: left out of the order
    diag_w = np.zeros_like(diag)
    pair_diag(diag, pairs, pblk, len(pairs), diag_w)
    order = np.zeros(len(pairs), dtype=np.int64)
    n_act = pair_order(pairs, pblk, len(pairs), np.zeros(n + 1, dtype=np.int64), order)
    ctype = np.full(n, UNCONSTRAINED, dtype=np.int64)
    ctype[rng.choice(n, 30, replace=False)] = NORMAL_FIXED
    ctype[rng.choice(n, 10, replace=False)] = FULLY_FIXED
    phi = rng.random(n) * 2 * np.pi
    cnorm = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    return dict(diag=diag_w, off=off, el=elements, pairs=pairs, pblk=pblk, order=order,
                n_act=n_act, ctype=ctype, cnorm=cnorm, rng=rng)


@njit(fastmath=FASTMATH, boundscheck=False)
def _pcg_separate(diag, off, elements, pairs, pblk, order, n_act, ctype, cnorm, b, x, tol,
                  max_iter, r, z, p, q, dinv):
    """``pcg_pairs`` as it was written before its set-up was fused (f9fdaa9, verbatim):
    every pass a separate kernel; compiled with the kernel's flags, as it was."""
    n = b.shape[0]
    block_jacobi(diag, ctype, cnorm, dinv)
    project(x, ctype, cnorm)
    matvec(diag, off, elements, x, q)
    _pair_matvec(pairs, pblk, order, n_act, x, q)
    for i in range(n):
        z[i, 0] = b[i, 0]
        z[i, 1] = b[i, 1]
        r[i, 0] = b[i, 0] - q[i, 0]
        r[i, 1] = b[i, 1] - q[i, 1]
    project(r, ctype, cnorm)
    project(z, ctype, cnorm)
    bnorm2 = 0.0
    rnorm2 = 0.0
    for i in range(n):
        bnorm2 += z[i, 0] * z[i, 0] + z[i, 1] * z[i, 1]
        rnorm2 += r[i, 0] * r[i, 0] + r[i, 1] * r[i, 1]
    if bnorm2 == 0.0:
        if rnorm2 == 0.0:
            return 0, 0.0
        bnorm2 = 1.0
    thresh = tol * tol * bnorm2
    if rnorm2 <= thresh:
        return 0, np.sqrt(rnorm2 / bnorm2)
    rz = precondition(dinv, pairs, pblk, order, n_act, r, z)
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


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("with_pairs", [False, True])
@pytest.mark.parametrize("max_iter", [1, 3, 200])
def test_fused_setup_gives_the_bits_of_the_separate_passes(seed, with_pairs, max_iter):
    """Same iterations, same relative residual, same solution and residual bit for bit,
    from a warm start that violates the constraints (so the projection of x matters)."""
    s = _system(seed)
    n = s["diag"].shape[0]
    n_act = s["n_act"] if with_pairs else 0
    b = s["rng"].standard_normal((n, 2))
    x0 = 0.1 * s["rng"].standard_normal((n, 2))
    out = []
    for solver in (pcg_pairs, _pcg_separate):
        x = x0.copy()
        w = [np.zeros((n, 2)) for _ in range(4)]
        it, res = solver(s["diag"], s["off"], s["el"], s["pairs"], s["pblk"], s["order"],
                         n_act, s["ctype"], s["cnorm"], b, x, 1e-10, max_iter, *w,
                         np.zeros((n, 3)))
        out.append((it, res, x, w[0]))
    (it_a, res_a, x_a, r_a), (it_b, res_b, x_b, r_b) = out
    assert it_a == it_b and res_a == res_b
    assert np.array_equal(x_a, x_b) and np.array_equal(r_a, r_b)
    if max_iter == 200:
        assert it_a > 0


def test_converged_warm_start_returns_at_once():
    """A warm start that already meets the criterion: 0 iterations, x only projected (x is
    projected already: the projection moves it by rounding only, |x| ~ 1, so 1e-14)."""
    s = _system(5, n=300, n_pairs=40)
    n = s["diag"].shape[0]
    x = np.zeros((n, 2))
    w = [np.zeros((n, 2)) for _ in range(4)]
    b = s["rng"].standard_normal((n, 2))
    it, _ = pcg_pairs(s["diag"], s["off"], s["el"], s["pairs"], s["pblk"], s["order"],
                      s["n_act"], s["ctype"], s["cnorm"], b, x, 1e-12, 500, *w,
                      np.zeros((n, 3)))
    assert it > 0
    x2 = x.copy()
    it2, res2 = pcg_pairs(s["diag"], s["off"], s["el"], s["pairs"], s["pblk"], s["order"],
                          s["n_act"], s["ctype"], s["cnorm"], b, x2, 1e-6, 500, *w,
                          np.zeros((n, 3)))
    assert it2 == 0 and res2 <= 1e-6
    assert np.allclose(x2, x, rtol=0, atol=1e-14)


@pytest.mark.parametrize("shuffle", [False, True])
def test_pcg_meets_its_criterion_with_either_element_order(shuffle):
    """In element order or shuffled (another summation order), the solve meets CG's
    criterion ``||P(b - A x)|| <= tol ||P b||`` (measured
    here with an independent scipy matrix), hence agree with a direct solve on the free
    subspace to cond(PAP) x tol."""
    s = _system(4, n=300, n_pairs=40)  # small: the dense condition number below
    n = s["diag"].shape[0]
    perm = np.random.default_rng(9).permutation(len(s["el"])) if shuffle else \
        np.arange(len(s["el"]))
    el, off = s["el"][perm].copy(), s["off"][perm].copy()
    b = s["rng"].standard_normal((n, 2))
    x = np.zeros((n, 2))
    tol = 1e-10
    w = [np.zeros((n, 2)) for _ in range(4)]
    it, res = pcg_pairs(s["diag"], off, el, s["pairs"], s["pblk"], s["order"], s["n_act"],
                        s["ctype"], s["cnorm"], b, x, tol, 500, *w, np.zeros((n, 3)))
    assert it > 0
    mat = SystemMatrix(s["diag"], off, el).to_scipy().tolil()
    for q in s["order"][: s["n_act"]]:
        i, j = s["pairs"][q]
        blk = np.array([[s["pblk"][q, 0], s["pblk"][q, 1]], [s["pblk"][q, 1], s["pblk"][q, 2]]])
        for r in range(2):
            for c in range(2):
                mat[2 * i + r, 2 * j + c] -= blk[r, c]
                mat[2 * j + r, 2 * i + c] -= blk[r, c]
    mat = mat.tocsr()
    # the projector onto the free subspace, as a matrix
    rows = []
    for i in range(n):
        if s["ctype"][i] == UNCONSTRAINED:
            rows.append(np.eye(2))
        elif s["ctype"][i] == FULLY_FIXED:
            rows.append(np.zeros((2, 2)))
        else:
            nn = s["cnorm"][i]
            rows.append(np.eye(2) - np.outer(nn, nn))
    proj = sp.block_diag(rows).tocsr()
    pb = proj @ b.ravel()
    r = proj @ (b.ravel() - mat @ x.ravel())
    assert np.linalg.norm(r) <= tol * np.linalg.norm(pb) * (1 + 1e-6)
    assert np.allclose(proj @ x.ravel(), x.ravel(), rtol=0, atol=1e-14)
    # direct solve on the free subspace (P A P + (I - P)) y = P b
    full = proj @ mat @ proj + (sp.identity(2 * n) - proj)
    y = spl.spsolve(full.tocsc(), pb)
    cond = np.linalg.cond(full.toarray())
    assert np.linalg.norm(x.ravel() - y) <= cond * tol * np.linalg.norm(y) * 10
