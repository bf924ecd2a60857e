"""The crack-lip pair preconditioner of the HHT solve (:func:`icelattice.linsolve.precondition`).

The system is a real one: a small sheet (14 m x 10 m, 179 nodes, seed 3) pushed at
0.5 m/s into the wall for 0.3 s by the one-solve HHT, so that it is cracked, in wall
contact (nodes constrained along the normal, and fully at the pushed edge) and has
crack-lip pairs pushing (springs, dashpots and friction dashpots on pair blocks). The
last solve of the run with >= 20 pushing pairs is captured and re-solved here:

- the preconditioner ``M^+`` (applied to a basis of the unconstrained subspace) is
  symmetric and positive definite there, as CG needs, and equals the symmetric
  Gauss-Seidel operator ``((D + L) D^-1 (D + L)^T)^-1`` of the pair coupling built
  independently from dense blocks;
- the preconditioned solve meets CG's criterion measured independently (scipy matrix), and
  its solution agrees with a direct solve and with the block-Jacobi PCG (the solver before
  the pair sweeps, written out here in numpy) to the bound that criterion implies;
- it needs fewer iterations than that block-Jacobi PCG from the same warm start (the point
  of it: on the paper's scene 8.2 -> 4.2 per step).
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from icelattice.config import resolve_config
from icelattice.constants import FULLY_FIXED, UNCONSTRAINED
from icelattice.contact.lips import pair_diag
from icelattice.integrators import hht as hht_mod
from icelattice.linsolve import block_jacobi, pair_order, pcg_pairs, precondition
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import simulate

TOL = 1e-8  # solver.cg_tol's default until stop 23 (now 1e-6): the tighter solve
MIN_PAIRS = 20


@pytest.fixture(scope="module")
def system():
    """One HHT system with pushing lip pairs, captured from a real run."""
    cap = {}
    orig = hht_mod.HHT._solve

    def spy(self, rhs, x):
        if self.n_lip and self.n_porder >= MIN_PAIRS:
            m, lp = self.m, self.m.lips
            # in the element order (the one-solve step keeps them on the lattice's stencil)
            diag_e, off_e = m.matrix.element_blocks()
            diag = np.zeros_like(diag_e)
            pair_diag(diag_e, lp.pairs, lp.pblk, self.n_lip, diag)
            cap.update(diag=diag, off=off_e.copy(), el=m.matrix.elements.copy(),
                       pairs=lp.pairs[: self.n_lip].copy(), pblk=lp.pblk[: self.n_lip].copy(),
                       ctype=m.ctype.copy(), cnorm=m.cnorm.copy(), b=rhs.copy(),
                       x0=x.copy())
        return orig(self, rhs, x)

    cfg = resolve_config({"sheet": {"length_m": 14.0, "width_m": 10.0},
                          "loading": {"end_time_s": 0.3},
                          "solver": {"integrator": "hht", "n_snapshots": 0}})
    sheet = sample_sheet(cfg, 3)
    scene = build_scene(cfg, sheet, 0.5)
    hht_mod.HHT._solve = spy
    try:
        # the Python loop (the compiled one, the same bits, does not call HHT._solve)
        res = simulate(scene, progress=False, compiled=False)
    finally:
        hht_mod.HHT._solve = orig
    assert res.status == "ok" and cap, "no solve with enough pushing lip pairs"
    c = cap
    n = c["diag"].shape[0]
    c["order"] = np.zeros(len(c["pairs"]), dtype=np.int64)
    c["n_act"] = pair_order(c["pairs"], c["pblk"], len(c["pairs"]),
                            np.zeros(n + 1, dtype=np.int64), c["order"])
    assert c["n_act"] >= MIN_PAIRS
    assert (c["ctype"] != UNCONSTRAINED).any() and (c["ctype"] != FULLY_FIXED).any()
    assert ((c["ctype"] != UNCONSTRAINED) & (c["ctype"] != FULLY_FIXED)).any()  # sliding
    return c


def _basis(ctype, cnorm):
    """(2N, k) orthonormal basis of the unconstrained subspace (range of the projection)."""
    cols = []
    n = ctype.shape[0]
    for i in range(n):
        if ctype[i] == FULLY_FIXED:
            continue
        if ctype[i] == UNCONSTRAINED:
            dirs = [(1.0, 0.0), (0.0, 1.0)]
        else:
            dirs = [(-cnorm[i, 1], cnorm[i, 0])]
        for d in dirs:
            col = np.zeros(2 * n)
            col[2 * i: 2 * i + 2] = d
            cols.append(col)
    return np.array(cols).T


def _dense(c):
    """The full system matrix (elements + pairs) as a dense (2N, 2N) array, from blocks."""
    n = c["diag"].shape[0]
    a = np.zeros((2 * n, 2 * n))

    def blk(v):
        return np.array([[v[0], v[1]], [v[1], v[2]]])

    for i in range(n):
        a[2 * i: 2 * i + 2, 2 * i: 2 * i + 2] += blk(c["diag"][i])
    for (i, j), v in list(zip(c["el"], c["off"])) + list(zip(c["pairs"], c["pblk"])):
        a[2 * i: 2 * i + 2, 2 * j: 2 * j + 2] -= blk(v)
        a[2 * j: 2 * j + 2, 2 * i: 2 * i + 2] -= blk(v)
    return a


def _dinv(c):
    n = c["diag"].shape[0]
    dinv = np.zeros((n, 3))
    block_jacobi(c["diag"], c["ctype"], c["cnorm"], dinv)
    return dinv


def _apply_m(c, rvec):
    n = c["diag"].shape[0]
    z = np.zeros((n, 2))
    r = np.ascontiguousarray(rvec.reshape(n, 2))
    rz = precondition(_dinv(c), c["pairs"], c["pblk"], c["order"], c["n_act"], r, z)
    return z.ravel(), rz


def test_preconditioner_is_spd_and_symmetric_gauss_seidel_of_the_pairs(system):
    c = system
    q = _basis(c["ctype"], c["cnorm"])
    minv = np.column_stack([_apply_m(c, q[:, k])[0] for k in range(q.shape[1])])
    red = q.T @ minv
    # symmetric to round-off: each entry is a sum of a few products of O(1/m) terms
    assert np.abs(red - red.T).max() <= 1e-12 * np.abs(red).max()
    assert np.linalg.eigvalsh(0.5 * (red + red.T)).min() > 0.0
    # the returned r.z is z's own dot product
    _, rz = _apply_m(c, q[:, 3] + 0.5 * q[:, 7])
    z, _ = _apply_m(c, q[:, 3] + 0.5 * q[:, 7])
    assert rz == pytest.approx((q[:, 3] + 0.5 * q[:, 7]) @ z, rel=1e-12)
    # independent: SGS of the pair coupling in the reduced (unconstrained) coordinates,
    # D the node diagonal blocks, L the pair blocks below the diagonal in node order
    n = c["diag"].shape[0]
    a_pairs = np.zeros((2 * n, 2 * n))
    node = np.repeat(np.arange(n), 2)
    for (i, j), v in zip(c["pairs"], c["pblk"]):
        b = np.array([[v[0], v[1]], [v[1], v[2]]])
        a_pairs[2 * j: 2 * j + 2, 2 * i: 2 * i + 2] -= b  # i < j: block row j, column i
    assert (c["pairs"][:, 0] < c["pairs"][:, 1]).all()
    a = _dense(c)
    d_full = np.where(node[:, None] == node[None, :], a, 0.0)
    d_red = q.T @ d_full @ q
    l_red = q.T @ a_pairs @ q
    m_sgs = (d_red + l_red) @ np.linalg.solve(d_red, (d_red + l_red).T)
    want = np.linalg.inv(m_sgs)
    assert np.abs(red - want).max() <= 1e-10 * np.abs(want).max()


def _bj_pcg(a, b, x, dinv_dense, tol):
    """Block-Jacobi PCG on the reduced system (the solver before the pair sweeps)."""
    r = b - a @ x
    bn = np.linalg.norm(b)
    z = dinv_dense @ r
    p = z.copy()
    rz = r @ z
    for it in range(1, 500):
        w = a @ p
        al = rz / (p @ w)
        x = x + al * p
        r = r - al * w
        if np.linalg.norm(r) <= tol * bn:
            return x, it
        z = dinv_dense @ r
        rz, rz_old = r @ z, rz
        p = z + rz / rz_old * p
    raise AssertionError("block-Jacobi PCG did not converge")


def test_preconditioned_solve_gives_the_same_solution(system):
    c = system
    n = c["diag"].shape[0]
    x = c["x0"].copy()
    work = [np.zeros((n, 2)) for _ in range(4)]
    it, res = pcg_pairs(c["diag"], c["off"], c["el"], c["pairs"], c["pblk"], c["order"],
                        c["n_act"], c["ctype"], c["cnorm"], c["b"], x, TOL, 500, *work,
                        np.zeros((n, 3)))
    assert it > 0 and res <= TOL
    q = _basis(c["ctype"], c["cnorm"])
    a = sp.csr_matrix(_dense(c))
    a_red = (q.T @ (a @ q))
    b_red = q.T @ c["b"].ravel()
    x_new = x.ravel()
    # the solution lies in the unconstrained subspace ...
    assert np.abs(x_new - q @ (q.T @ x_new)).max() <= 1e-14 * np.abs(x_new).max()
    xr = q.T @ x_new
    # ... and meets CG's criterion, measured independently (0.1 % margin: the residual is
    # recurred inside CG, not recomputed, and drifts from the true one by ~ eps cond)
    rel = np.linalg.norm(b_red - a_red @ xr) / np.linalg.norm(b_red)
    assert rel <= 1.001 * TOL, rel
    # error bound from the criterion: |x - x*| <= |r| / lambda_min(A) <= tol |b| / lambda_min
    lam_min = np.linalg.eigvalsh(a_red).min()
    assert lam_min > 0.0
    bound = 1.001 * TOL * np.linalg.norm(b_red) / lam_min
    x_direct = spl.spsolve(sp.csc_matrix(a_red), b_red)
    assert np.linalg.norm(xr - x_direct) <= bound
    # the block-Jacobi PCG (before the pair sweeps) from the same warm start
    dinv = _dinv(c)
    dd = np.zeros((2 * n, 2 * n))
    for i in range(n):
        dd[2 * i: 2 * i + 2, 2 * i: 2 * i + 2] = [[dinv[i, 0], dinv[i, 1]],
                                                  [dinv[i, 1], dinv[i, 2]]]
    x_bj, it_bj = _bj_pcg(a_red, b_red, q.T @ c["x0"].ravel(), q.T @ dd @ q, TOL)
    assert np.linalg.norm(x_bj - x_direct) <= bound
    assert np.linalg.norm(xr - x_bj) <= 2.0 * bound
    assert it < it_bj, (it, it_bj)
