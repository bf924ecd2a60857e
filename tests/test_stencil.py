"""The one-solve HHT matrix on the lattice's stencil (:mod:`icelattice.stencil_matrix`) and
its solve (:mod:`icelattice.stencil_pcg`), against the element-order kernels they replace.

On a sampled sheet (Voronoi-perturbed lattice, 5 % of the elements broken before, more
breaking in the pass):

- the slot assembly gives the element-order assembly's forces, directions, lengths,
  linearised force, books and breaks bit for bit (the same pass), and its matrix to the
  round-off of the diagonal blocks' other sum order;
- the local redo after a change at a few nodes is the full slot assembly at the new state,
  bit for bit, in every slot and diagonal block;
- the stencil product is the scipy matrix's (to_scipy) product;
- the stencil PCG, constrained (free, normal-fixed and fully fixed nodes) with and without
  crack-lip pairs, meets CG's criterion measured independently on the scipy matrix, takes
  the iterations of ``pcg_pairs`` from the same start and agrees with it to the bound that
  criterion implies.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spl

from icelattice.assembly import SystemMatrix
from icelattice.constants import FULLY_FIXED, NORMAL_FIXED
from icelattice.contact.lips import pair_diag
from icelattice.forces import element_forces_assemble, node_elements
from icelattice.linsolve import pair_order, pcg_pairs
from icelattice.sampling import sample_sheet
from icelattice.stencil_matrix import (StencilPattern, element_forces_assemble_slots,
                                       reassemble_local_slots)
from icelattice.stencil_pcg import _product, pcg_stencil

from _loop_scenes import sheet_cfg

A_K, A_C = 2.1e-7, 1.4e-3  # HHT's coefficients at dt ~ 1e-3 s (s^2, s)
C_X, C_V = np.array([1e-3, 2.4e-7]), 4e-4
EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def sheet():
    return sample_sheet(sheet_cfg("hht"), np.random.default_rng(5))


def _state(sheet, seed=0):
    rng = np.random.default_rng(seed)
    n, e = sheet.n_nodes, sheet.n_elements
    x = sheet.positions_m + 1e-4 * sheet.spacing_m * rng.standard_normal((n, 2))
    v = 1e-2 * rng.standard_normal((n, 2))
    a = rng.standard_normal((n, 2))
    alive = (rng.random(e) > 0.05).astype(np.uint8)
    return x, v, a, alive


def _assemble_both(sheet, x, v, a, alive, dl_lim):
    """The element-order and the slot assembly of one state: two dicts of the outputs."""
    n, e = sheet.n_nodes, sheet.n_elements
    pat = StencilPattern.for_sheet(n, sheet.elements)
    out = []
    for slots in (False, True):
        mat = SystemMatrix.for_sheet(n, sheet.elements)
        d = dict(u=np.zeros((e, 2)), length=np.zeros(e), g=np.zeros((n, 2)),
                 f=np.zeros((n, 2)), alive=alive.copy(), flags=np.zeros(e, np.uint8),
                 bstart=np.tile(np.array([1.0, 0.1, 0.2, 0.0]), (e, 1)))
        head = (x, v, sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, dl_lim,
                d["alive"], d["f"], d["flags"], d["u"], d["length"])
        tail = (sheet.mass_kg, A_K, A_C, False, a, C_X, C_V, d["g"], True, d["bstart"], True,
                0.1, 0.6)
        if slots:
            mat.stencil = pat
            d["ret"] = element_forces_assemble_slots(*head, *pat.args()[:5], *tail)
        else:
            d["ret"] = element_forces_assemble(*head, mat.diag, mat.off, *tail)
        d["diag"], d["off"] = (a_.copy() for a_ in mat.element_blocks())
        d["mat"] = mat
        out.append(d)
    return out


def test_pattern_of_a_lattice_and_of_other_sheets(sheet):
    pat = StencilPattern.for_sheet(sheet.n_nodes, sheet.elements)
    offs = np.unique(sheet.elements[:, 1] - sheet.elements[:, 0])
    assert pat is not None and list(pat.dirs) == list(offs) and pat.pad == offs.max()
    # more than three offsets, or a duplicate element: no stencil
    extra = np.vstack([sheet.elements, [[0, 7]]])
    assert StencilPattern.for_sheet(sheet.n_nodes, extra) is None
    assert StencilPattern.for_sheet(sheet.n_nodes, sheet.elements[[0, 0]]) is None
    one_row = np.array([[0, 1], [1, 2], [2, 3]])
    p1 = StencilPattern.for_sheet(4, one_row)
    assert p1 is not None and p1.dirs[0] == 1


def test_slot_assembly_matches_the_element_order(sheet):
    x, v, a, alive = _state(sheet)
    dl = np.abs(np.hypot(*(x[sheet.elements[:, 1]] - x[sheet.elements[:, 0]]).T)
                - sheet.l0_m)
    dl_lim = np.where(np.arange(sheet.n_elements) % 13 == 0, 0.5 * dl, 2.0 * dl + 1.0)
    ref, got = _assemble_both(sheet, x, v, a, alive, dl_lim)
    assert ref["ret"][3] > 0  # elements broke in the pass
    for key in ("u", "length", "g", "f", "alive", "flags", "bstart", "off"):
        np.testing.assert_array_equal(got[key], ref[key], err_msg=key)
    assert got["ret"] == ref["ret"]
    # the diagonal: mass plus <= 6 blocks, summed in another order
    bound = 8 * EPS * (sheet.mass_kg[:, None] + np.abs(ref["diag"]))
    assert (np.abs(got["diag"] - ref["diag"]) <= bound).all()
    # the two layouts give the same scipy matrix to that round-off
    d = (got["mat"].to_scipy() - ref["mat"].to_scipy()).tocoo()
    assert np.abs(d.data).max(initial=0.0) <= bound.max()


def test_local_redo_is_the_full_assembly_bit_for_bit(sheet):
    n, e = sheet.n_nodes, sheet.n_elements
    x, v, a, alive = _state(sheet, 1)
    no_limit = np.full(e, np.inf)
    pat = StencilPattern.for_sheet(n, sheet.elements)
    ptr, idx = node_elements(n, sheet.elements)

    def full(xs, vs, as_, pattern):
        u, length, g = np.zeros((e, 2)), np.zeros(e), np.zeros((n, 2))
        element_forces_assemble_slots(xs, vs, sheet.elements, sheet.k_N_m, sheet.c_N_s_m,
                                      sheet.l0_m, no_limit, alive.copy(), np.zeros((n, 2)),
                                      np.zeros(e, np.uint8), u, length, *pattern.args()[:5],
                                      sheet.mass_kg, A_K, A_C, False, as_, C_X, C_V, g, True,
                                      np.zeros((e, 4)), False, 0.1, 0.6)
        return u, length, g

    u, length, g = full(x, v, a, pat)
    cand = np.array([3, n // 3, n // 3 + 1, n // 2, n - 1], dtype=np.int64)
    x2, v2, a2 = x.copy(), v.copy(), a.copy()
    x2[cand] += 1e-3
    v2[cand] *= 0.0
    a2[cand] *= 0.5
    nr = reassemble_local_slots(cand, cand.size, ptr, idx, x2, v2, sheet.elements,
                                sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, alive, u, length,
                                *pat.args()[:5], sheet.mass_kg, A_K, A_C, False, a2, C_X, C_V,
                                g, np.zeros(n, np.uint8), np.zeros(n, np.int64))
    assert nr > cand.size
    ref = StencilPattern.for_sheet(n, sheet.elements)
    u_r, length_r, g_r = full(x2, v2, a2, ref)
    np.testing.assert_array_equal(pat.blk, ref.blk)
    np.testing.assert_array_equal(pat.nod[0], ref.nod[0])
    np.testing.assert_array_equal(u, u_r)
    np.testing.assert_array_equal(length, length_r)
    # g: the redone nodes sum their terms node by node (forces.predicted_forces_local)
    np.testing.assert_allclose(g, g_r, rtol=1e-12, atol=1e-12 * np.abs(g_r).max())


def _system(sheet, seed, with_pairs):
    """A constrained system on the slot assembly of a random state: the stencil, the
    element-order matrix, ctype, cnorm, b, pairs."""
    rng = np.random.default_rng(seed)
    n = sheet.n_nodes
    x, v, a, alive = _state(sheet, seed)
    ref, got = _assemble_both(sheet, x, v, a, alive, np.full(sheet.n_elements, np.inf))
    ctype = np.zeros(n, np.int8)
    ctype[::7] = NORMAL_FIXED
    ctype[::11] = FULLY_FIXED
    cn = rng.standard_normal((n, 2))
    cn /= np.hypot(cn[:, 0], cn[:, 1])[:, None]
    b = rng.standard_normal((n, 2)) * sheet.mass_kg.mean()
    n_p = 60 if with_pairs else 0
    i = rng.integers(0, n - 30, n_p)
    pairs = np.stack([i, i + rng.integers(1, 30, n_p)], 1).astype(np.int64)
    pblk = np.abs(rng.standard_normal((n_p, 3))) * 0.2 * sheet.mass_kg.mean()
    pblk[:, 1] = 0.3 * np.minimum(pblk[:, 0], pblk[:, 2])
    pblk[::5] = 0.0  # pairs in the list that do not push
    order = np.zeros(n_p, np.int64)
    n_act = pair_order(pairs, pblk, n_p, np.zeros(n + 1, np.int64), order)
    return got["mat"], ref, ctype, cn, b, pairs, pblk, order, n_act


def _projector(ctype, cnorm):
    n = ctype.size
    p = np.zeros((n, 2, 2))
    p[ctype == 0] = np.eye(2)
    t = np.column_stack([-cnorm[:, 1], cnorm[:, 0]])
    nf = ctype == NORMAL_FIXED
    p[nf] = t[nf, :, None] * t[nf, None, :]
    import scipy.sparse as sp
    return sp.block_diag(list(p), format="csr")


def test_stencil_product_is_the_matrix_product(sheet):
    mat, ref, ctype, cn, b, *_ = _system(sheet, 3, False)
    pat = mat.stencil
    rng = np.random.default_rng(9)
    xv = rng.standard_normal((sheet.n_nodes, 2))
    pad, n = pat.pad, sheet.n_nodes
    pat.vec[4, :, pad:pad + n] = xv.T  # p
    _product(pat.dirs, pad, n, pat.blk, pat.nod, 0, pat.vec, 4, False)
    got = pat.vec[5, :, pad:pad + n].T.ravel()
    want = mat.to_scipy() @ xv.ravel()
    scale = (abs(mat.to_scipy()) @ np.abs(xv.ravel()))
    assert (np.abs(got - want) <= 16 * EPS * scale).all()


@pytest.mark.parametrize("with_pairs", [False, True])
def test_stencil_pcg_meets_the_criterion_and_agrees_with_pcg_pairs(sheet, with_pairs):
    mat, ref, ctype, cn, b, pairs, pblk, order, n_act = _system(sheet, 4, with_pairs)
    n = sheet.n_nodes
    tol = 1e-8
    x0 = 1e-3 * np.random.default_rng(1).standard_normal((n, 2))
    xs = x0.copy()
    it_s, res_s = pcg_stencil(*mat.stencil.args(), pairs, pblk, pairs.shape[0], order,
                              n_act, ctype, cn, b, xs, tol, 200)
    dw = np.zeros((n, 3))
    pair_diag(ref["diag"], pairs, pblk, pairs.shape[0], dw)
    xp = x0.copy()
    work = [np.zeros((n, 2)) for _ in range(4)]
    it_p, res_p = pcg_pairs(dw, ref["off"], ref["mat"].elements, pairs, pblk, order, n_act,
                            ctype, cn, b, xp, tol, 200, *work, np.zeros((n, 3)))
    assert it_s > 2 and it_s == it_p
    # the criterion, measured on the scipy matrix with the pairs' blocks added
    import scipy.sparse as sp
    A = mat.to_scipy().tolil()
    for (i, j), (bxx, bxy, byy) in zip(pairs, pblk):
        blk = np.array([[bxx, bxy], [bxy, byy]])
        for r, c_, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            A[2 * r:2 * r + 2, 2 * c_:2 * c_ + 2] += s * blk
    A = A.tocsr()
    P = _projector(ctype, cn)
    pb = P @ b.ravel()
    r = pb - P @ (A @ xs.ravel())
    assert np.linalg.norm(r) <= tol * np.linalg.norm(pb) * (1 + 1e-6)
    assert np.abs(P @ xs.ravel() - xs.ravel()).max() <= 1e-14 * np.abs(xs).max()
    # both solutions within the criterion's bound of the exact one: |dx| <= tol |Pb| / lmin
    PAP = (P @ A @ P + (sp.identity(2 * n) - P) * A.diagonal().max()).tocsc()
    x_exact = spl.spsolve(PAP, pb)
    lmin = sheet.mass_kg.min()  # A >= M (positive semi-definite stiffness and pairs)
    bound = tol * np.linalg.norm(pb) / lmin
    assert np.linalg.norm(xs.ravel() - x_exact) <= bound
    assert np.linalg.norm(xs.ravel() - xp.ravel()) <= 2 * bound
