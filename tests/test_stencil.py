"""The one-solve HHT on the lattice's stencil: the slot pass (:mod:`icelattice.stencil_assembly`),
the matrix (:mod:`icelattice.stencil_matrix`) and its solve (:mod:`icelattice.stencil_pcg`),
against the element-order kernels they replace.

On a sampled sheet (Voronoi-perturbed lattice, 5 % of the elements broken before, more
breaking in the pass):

- the slot pass gives the element-order assembly's breaks, alive mask and flags exactly,
  its directions, lengths, blocks and books to a few ulps (the vectorised loop contracts
  ``dx dx + dy dy`` into FMAs otherwise), and its forces, linearised force, energies,
  dashpot work and diagonal blocks to the round-off of another summation order (bounded
  from the terms' magnitudes);
- the local redo after a change at a few nodes is the full slot pass at the new state, to
  the few ulps by which the scalar and the vectorised geometry differ, in every slot,
  diagonal block, direction, length and g; the slots it does not reach are kept bit for
  bit;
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
from icelattice.forces import element_forces_assemble, node_elements, predicted_forces
from icelattice.linsolve import pair_order, pcg_pairs
from icelattice.sampling import sample_sheet
from icelattice.stencil_assembly import assemble_slots
from icelattice.stencil_matrix import S_BDT, S_BDV, S_BL, S_L, S_UX, S_UY, StencilPattern
from icelattice.stencil_matrix import reassemble_local_slots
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


def _pattern(sheet):
    return StencilPattern.for_sheet(sheet.n_nodes, sheet.elements, sheet.k_N_m, sheet.c_N_s_m,
                                    sheet.l0_m, sheet.dl_lim_m)


def _slot_pass(sheet, pat, x, v, a, alive, flags, f, g, books=True):
    pat.sync_weights(alive)
    return assemble_slots(x, v, a, f, g, alive, flags, pat.dirs, pat.pad, pat.blk, pat.nod,
                          pat.element, pat.sf, pat.scr, sheet.mass_kg, A_K, A_C, C_X, C_V,
                          True, books, 0.1, 0.6)


def _assemble_both(sheet, x, v, a, alive, dl_lim, bstart0):
    """The element-order assembly and the slot pass of one state (the books started from
    ``bstart0`` (E, 4)): two dicts of the outputs, in the element order."""
    n, e = sheet.n_nodes, sheet.n_elements
    out = []
    for slots in (False, True):
        mat = SystemMatrix.for_sheet(n, sheet.elements)
        d = dict(u=np.zeros((e, 2)), length=np.zeros(e), g=np.zeros((n, 2)),
                 f=np.zeros((n, 2)), alive=alive.copy(), flags=np.zeros(e, np.uint8),
                 bstart=bstart0.copy())
        if slots:
            pat = StencilPattern.for_sheet(n, sheet.elements, sheet.k_N_m, sheet.c_N_s_m,
                                           sheet.l0_m, dl_lim)
            for row, q in ((S_BL, 0), (S_BDV, 1), (S_BDT, 2)):
                pat.sf[row].reshape(-1)[pat.slot_of] = bstart0[:, q]
            mat.stencil = pat
            d["ret"] = _slot_pass(sheet, pat, x, v, a, d["alive"], d["flags"], d["f"], d["g"])
            d["u"] = np.column_stack([pat.element_values(S_UX), pat.element_values(S_UY)])
            d["length"] = pat.element_values(S_L)
            d["bstart"][:, :3] = np.column_stack([pat.element_values(r)
                                                  for r in (S_BL, S_BDV, S_BDT)])
        else:
            d["ret"] = element_forces_assemble(
                x, v, sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, dl_lim,
                d["alive"], d["f"], d["flags"], d["u"], d["length"], mat.diag, mat.off,
                sheet.mass_kg, A_K, A_C, False, a, C_X, C_V, d["g"], True, d["bstart"], True,
                0.1, 0.6)
        d["diag"], d["off"] = (a_.copy() for a_ in mat.element_blocks())
        d["mat"] = mat
        out.append(d)
    return out


def _sum_bound(sheet, terms):
    """Per node (N,): 16 eps x the sum of the magnitudes of the node's terms (E,) (each
    element's term counted at both nodes): what another order of a sum can change."""
    el = sheet.elements
    m = np.bincount(el[:, 0], terms, sheet.n_nodes) + np.bincount(el[:, 1], terms,
                                                                   sheet.n_nodes)
    return 16 * EPS * m


def test_pattern_of_a_lattice_and_of_other_sheets(sheet):
    pat = _pattern(sheet)
    offs = np.unique(sheet.elements[:, 1] - sheet.elements[:, 0])
    assert pat is not None and list(pat.dirs) == list(offs) and pat.pad == offs.max()
    np.testing.assert_array_equal(pat.element_values(S_BL), sheet.l0_m)
    assert (pat.element.reshape(-1)[pat.slot_of] == np.arange(sheet.n_elements)).all()
    # more than three offsets, or a duplicate element: no stencil
    one = np.ones(sheet.n_elements + 1)
    extra = np.vstack([sheet.elements, [[0, 7]]])
    assert StencilPattern.for_sheet(sheet.n_nodes, extra, one, one, one, one) is None
    assert StencilPattern.for_sheet(sheet.n_nodes, sheet.elements[[0, 0]], *[one[:2]] * 4) is None
    one_row = np.array([[0, 1], [1, 2], [2, 3]])
    p1 = StencilPattern.for_sheet(4, one_row, *[one[:3]] * 4)
    assert p1 is not None and p1.dirs[0] == 1


def test_slot_pass_matches_the_element_order(sheet):
    x, v, a, alive = _state(sheet)
    el = sheet.elements
    dl = np.abs(np.hypot(*(x[el[:, 1]] - x[el[:, 0]]).T) - sheet.l0_m)
    dl_lim = np.where(np.arange(sheet.n_elements) % 13 == 0, 0.5 * dl, 2.0 * dl + 1.0)
    rng = np.random.default_rng(4)
    bstart0 = np.column_stack([sheet.l0_m * (1 + 1e-4 * rng.standard_normal(el.shape[0])),
                               1e-2 * rng.standard_normal((el.shape[0], 2)),
                               np.zeros(el.shape[0])])
    ref, got = _assemble_both(sheet, x, v, a, alive, dl_lim, bstart0)
    assert ref["ret"][3] > 0  # elements broke in the pass
    for key in ("alive", "flags"):
        np.testing.assert_array_equal(got[key], ref[key], err_msg=key)
    assert got["ret"][3] == ref["ret"][3]
    intact = ref["alive"] != 0
    was = alive != 0  # intact at the start: the books count them
    ulps = 8 * EPS
    np.testing.assert_allclose(got["length"], ref["length"], rtol=ulps, atol=0)
    np.testing.assert_allclose(got["u"][intact], ref["u"][intact], rtol=0, atol=ulps)
    np.testing.assert_allclose(got["bstart"][was, 0], ref["bstart"][was, 0], rtol=ulps)
    np.testing.assert_allclose(got["bstart"][~was, 0], ref["bstart"][~was, 0], rtol=ulps)
    # the rates: |dv| ~ 1e-2 m/s, each an O(1) sum of products of O(eps) error
    np.testing.assert_allclose(got["bstart"][was, 1:3], ref["bstart"][was, 1:3], rtol=0,
                               atol=1e3 * ulps)
    scale = np.abs(ref["off"]).max()
    np.testing.assert_allclose(got["off"], ref["off"], rtol=0, atol=ulps * scale)
    # the node sums: forces, g, diagonal blocks, in another order. Each element's term is
    # a few rounded operations on the elongation dl (exact: l - l0, Sterbenz), the rates
    # and u; a node sums <= 8 of them: 32 eps x the terms by magnitude (as
    # tests/test_broken_correction.py derives); plus the two evaluations' lengths, which
    # differ by up to 4 eps l (sqrt of a contracted dx dx + dy dy or not): k 4 eps l a term.
    dl_r = ref["length"] - sheet.l0_m
    dv = np.abs(v[el[:, 1]] - v[el[:, 0]]).sum(axis=1)
    da = np.abs(a[el[:, 1]] - a[el[:, 0]]).sum(axis=1)
    k_, c_ = sheet.k_N_m, sheet.c_N_s_m
    f_terms = np.where(intact, k_ * np.abs(dl_r) + c_ * dv, 0.0)
    g_terms = np.where(intact, k_ * (np.abs(dl_r) + C_X[0] * dv + C_X[1] * da)
                       + c_ * (dv + C_V * da), 0.0)
    l_terms = np.where(intact, k_ * 4 * EPS * ref["length"], 0.0)
    bl_ = _sum_bound(sheet, l_terms) / (16 * EPS)
    bf = 2 * _sum_bound(sheet, f_terms) + bl_
    bg = 2 * _sum_bound(sheet, g_terms) + bl_
    assert (np.abs(got["f"] - ref["f"]) <= bf[:, None]).all()
    assert (np.abs(got["g"] - ref["g"]) <= bg[:, None]).all()
    bd = 8 * EPS * (sheet.mass_kg[:, None] + np.abs(ref["diag"]))
    assert (np.abs(got["diag"] - ref["diag"]) <= bd).all()
    # the sums: strain energy, damping power, fracture energy, dashpot work. An ulp of a
    # length moves dl = l - l0 by eps l: k dl^2 / 2 by k |dl| eps l, the dashpot work
    # c (l - l_start) rate by c |rate| eps l; plus the sums' own reassociation
    e_term = sheet.k_N_m * np.abs(dl_r) * 4 * EPS * ref["length"]
    brk = ref["flags"] != 0
    rate = np.abs(ref["bstart"][:, 1:3]).max(axis=1) + np.abs(bstart0[:, 1:3]).max(axis=1)
    w_term = sheet.c_N_s_m * rate * 4 * EPS * ref["length"]
    bounds = {0: e_term[intact].sum() + 16 * EPS * abs(ref["ret"][0]),
              1: 16 * EPS * abs(ref["ret"][1]) * 10,
              2: e_term[brk].sum() + 16 * EPS * abs(ref["ret"][2]),
              4: w_term[was].sum() + 16 * EPS * abs(ref["ret"][4])}
    for q, bound in bounds.items():
        assert abs(got["ret"][q] - ref["ret"][q]) <= bound, q
    # the two layouts give the same scipy matrix to that round-off
    d = (got["mat"].to_scipy() - ref["mat"].to_scipy()).tocoo()
    assert np.abs(d.data).max(initial=0.0) <= bd.max()


def test_slot_pass_g_is_the_linearised_force_at_its_own_geometry(sheet):
    """The pass's g against ``forces.predicted_forces`` (no fastmath) at the directions and
    lengths the pass stored: the sums' reassociation only (the local redos after a break
    mix the two, tests/test_broken_correction.py). Catches an elongation re-formed as
    l - l0 inside a longer fastmath sum, which loses eps k l."""
    n, e = sheet.n_nodes, sheet.n_elements
    x, v, a, alive = _state(sheet, 2)
    pat = _pattern(sheet)
    g = np.zeros((n, 2))
    _slot_pass(sheet, pat, x, v, a, alive, np.zeros(e, np.uint8), np.zeros((n, 2)), g)
    u = np.column_stack([pat.element_values(S_UX), pat.element_values(S_UY)])
    length = pat.element_values(S_L)
    g_ref = np.zeros((n, 2))
    predicted_forces(sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, alive, u, length,
                     v, a, C_X, C_V, g_ref)
    el = sheet.elements
    dv = np.abs(v[el[:, 1]] - v[el[:, 0]]).sum(axis=1)
    da = np.abs(a[el[:, 1]] - a[el[:, 0]]).sum(axis=1)
    terms = (sheet.k_N_m * (np.abs(length - sheet.l0_m) + C_X[0] * dv + C_X[1] * da)
             + sheet.c_N_s_m * (dv + C_V * da)) * (alive != 0)
    bound = 2 * _sum_bound(sheet, terms)
    assert (np.abs(g - g_ref) <= bound[:, None]).all()


def test_local_redo_is_the_full_slot_pass(sheet):
    n, e = sheet.n_nodes, sheet.n_elements
    x, v, a, alive = _state(sheet, 1)
    pat = _pattern(sheet)
    ptr, idx = node_elements(n, sheet.elements)

    def full(xs, vs, as_, pattern):
        g = np.zeros((n, 2))
        _slot_pass(sheet, pattern, xs, vs, as_, alive.copy(), np.zeros(e, np.uint8),
                   np.zeros((n, 2)), g, books=False)
        u = np.column_stack([pattern.element_values(S_UX), pattern.element_values(S_UY)])
        return u, pattern.element_values(S_L), g

    u, length, g = full(x, v, a, pat)
    before = pat.blk.copy()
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
    ref = _pattern(sheet)
    u_r, length_r, g_r = full(x2, v2, a2, ref)
    ulps = 8 * EPS
    np.testing.assert_allclose(pat.blk, ref.blk, rtol=0, atol=ulps * np.abs(ref.blk).max())
    np.testing.assert_allclose(pat.nod[0], ref.nod[0], rtol=ulps, atol=0)
    intact = alive != 0
    np.testing.assert_allclose(u[intact], u_r[intact], rtol=0, atol=ulps)
    np.testing.assert_allclose(length, length_r, rtol=ulps, atol=0)
    # the slots of elements away from the changed nodes: not touched
    el = sheet.elements
    near = np.isin(el, cand).any(axis=1)
    far = pat.sbase[~near]
    np.testing.assert_array_equal(pat.blk.reshape(-1)[far], before.reshape(-1)[far])
    # g: the redone nodes sum their terms node by node (forces.predicted_forces_local)
    np.testing.assert_allclose(g, g_r, rtol=1e-12, atol=1e-12 * np.abs(g_r).max())


def _system(sheet, seed, with_pairs):
    """A constrained system on the slot assembly of a random state: the stencil, the
    element-order matrix, ctype, cnorm, b, pairs."""
    rng = np.random.default_rng(seed)
    n = sheet.n_nodes
    x, v, a, alive = _state(sheet, seed)
    ref, got = _assemble_both(sheet, x, v, a, alive, np.full(sheet.n_elements, np.inf),
                              np.zeros((sheet.n_elements, 4)))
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
