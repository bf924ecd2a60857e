"""The HHT step's broken-element correction done locally (issue 9, target 4).

On a step where elements break, HHT.step and the compiled loop take the broken elements'
(1 - alpha) share out of a_{n+1} and redo the next step's linearised force g, which depends
on a. a changes only at the broken elements' nodes and at the constrained contact rows, so
g is recomputed only at the nodes of the elements touching one of them
(:func:`icelattice.forces.predicted_forces_local`) and kept elsewhere. Checked here:

- the node->element CSR against a brute-force list;
- the local redo against the full pass (:func:`icelattice.forces.predicted_forces`): bit
  for bit at the recomputed nodes; elsewhere it keeps the assembly's g, which the full
  pass reproduces to round-off (the assembly is compiled with fastmath: reassociation
  and FMA, bound derived in :func:`_roundoff_bound`);
- on a breaking sheet with structure contact, crack lips and a spring mount, every redo
  of a run against the full pass at the same state (the compiled loop's bits against
  the Python loop's, which calls the same kernel, are in tests/test_hht_loop.py).
"""
from __future__ import annotations

import numpy as np
import pytest

from icelattice.assembly import SystemMatrix
from icelattice.forcefield import Bonds
from icelattice.forces import (element_forces_assemble, node_elements, predicted_forces,
                               predicted_forces_local)
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import simulate

from _loop_scenes import on_spring, sheet_cfg

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def sheet():
    return sample_sheet(sheet_cfg("hht"), np.random.default_rng(2008))


def _roundoff_bound(elements, k, c, l0, alive, length, v, a, c_x, c_v):
    """Per node (N,): a bound on |g - g'| for two evaluations of the same sums in a
    different association (with or without FMA). Each element's term
    sp u = [k (dl + cx0 dvn + cx1 dan) + c (dvn + c_v dan)] u is a sum of 5 products
    (dvn, dan themselves 2-product sums of differences), at most ~10 rounded operations
    deep; a node sums deg <= 8 such terms. The standard bound gamma_n * sum |summands|
    with n = 10 + 8 -> use 32 eps * sum_e S_e, S_e the term with every part taken by
    magnitude (|u_x|, |u_y| <= 1)."""
    dv = np.abs(v[elements[:, 1]] - v[elements[:, 0]]).sum(axis=1)
    da = np.abs(a[elements[:, 1]] - a[elements[:, 0]]).sum(axis=1)
    s = (k * (np.abs(length - l0) + abs(c_x[0]) * dv + abs(c_x[1]) * da)
         + c * (dv + abs(c_v) * da)) * (alive != 0)
    out = np.zeros(v.shape[0])
    np.add.at(out, elements[:, 0], s)
    np.add.at(out, elements[:, 1], s)
    return 32.0 * EPS * out


def test_node_element_csr_lists_every_element_of_a_node_ascending(sheet):
    ptr, idx = node_elements(sheet.n_nodes, sheet.elements)
    assert ptr[0] == 0 and ptr[-1] == 2 * sheet.n_elements
    for i in range(sheet.n_nodes):
        expect = np.flatnonzero((sheet.elements == i).any(axis=1))
        np.testing.assert_array_equal(idx[ptr[i]:ptr[i + 1]], expect)


def _assembled(sheet, rng):
    """A perturbed state of the sheet, some elements broken, assembled with the predictor:
    (state dict, g of the assembly)."""
    n, e = sheet.n_nodes, sheet.n_elements
    el = sheet.elements
    x = sheet.positions_m + 1e-4 * sheet.spacing_m * rng.standard_normal((n, 2))
    v = 1e-2 * rng.standard_normal((n, 2))
    a = 10.0 * rng.standard_normal((n, 2))
    alive = np.ones(e, dtype=np.uint8)
    alive[rng.choice(e, e // 20, replace=False)] = 0
    mat = SystemMatrix.for_sheet(n, el)
    u, length, g = np.zeros((e, 2)), np.zeros(e), np.zeros((n, 2))
    c_x, c_v = np.array([2e-5, 1e-10]), 1e-5
    element_forces_assemble(x, v, el, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m,
                            np.full(e, np.inf), alive, np.zeros((n, 2)), np.zeros(e, np.uint8),
                            u, length, mat.diag, mat.off, sheet.mass_kg, 1e-10, 1e-5, False,
                            a, c_x, c_v, g, True, np.zeros((e, 4)), False, 0.0, 0.5)
    st = dict(elements=el, k=sheet.k_N_m, c=sheet.c_N_s_m, l0=sheet.l0_m, alive=alive, u=u,
              length=length, v=v, a=a, c_x=c_x, c_v=c_v)
    return st, g


def _full(st, a):
    g = np.zeros_like(a)
    predicted_forces(st["elements"], st["k"], st["c"], st["l0"], st["alive"], st["u"],
                     st["length"], st["v"], a, st["c_x"], st["c_v"], g)
    return g


@pytest.mark.parametrize("n_changed", [1, 7, 60])
def test_local_redo_is_the_full_pass_where_it_recomputes_and_keeps_g_elsewhere(sheet,
                                                                               n_changed):
    rng = np.random.default_rng(n_changed)
    st, g_asm = _assembled(sheet, rng)
    n = sheet.n_nodes
    # the full pass reproduces the assembly's g to round-off (same terms, other association)
    bound = _roundoff_bound(st["elements"], st["k"], st["c"], st["l0"], st["alive"],
                            st["length"], st["v"], st["a"], st["c_x"], st["c_v"])
    assert np.all(np.abs(_full(st, st["a"]) - g_asm) <= bound[:, None])
    # a changes at a few nodes (repeats allowed), as the broken elements' correction does
    ch = rng.choice(n, n_changed).astype(np.int64)
    ch = np.concatenate([ch, ch[:1]])
    a2 = st["a"].copy()
    a2[ch] += rng.standard_normal((ch.size, 2))
    ptr, idx = node_elements(n, st["elements"])
    mark, buf = np.zeros(n, dtype=np.uint8), np.zeros(n, dtype=np.int64)
    g_loc = g_asm.copy()
    nr = predicted_forces_local(ch, ch.size, ptr, idx, st["elements"], st["k"], st["c"],
                                st["l0"], st["alive"], st["u"], st["length"], st["v"], a2,
                                st["c_x"], st["c_v"], g_loc, mark, buf)
    near = np.zeros(n, dtype=bool)
    for i in ch:
        near[st["elements"][idx[ptr[i]:ptr[i + 1]]]] = True
    assert nr == near.sum() and not mark.any()
    g_full = _full(st, a2)
    np.testing.assert_array_equal(g_loc[near], g_full[near])
    np.testing.assert_array_equal(g_loc[~near], g_asm[~near])
    bound2 = _roundoff_bound(st["elements"], st["k"], st["c"], st["l0"], st["alive"],
                             st["length"], st["v"], a2, st["c_x"], st["c_v"])
    assert np.all(np.abs(g_loc - g_full) <= bound2[:, None])
    # and the change is not round-off: the redo matters at the changed nodes
    assert np.abs(g_full[near] - g_asm[near]).max() > 1e6 * bound2.max()


@pytest.mark.parametrize("mount", [False, True], ids=["rigid", "spring"])
def test_every_redo_of_a_breaking_run_matches_the_full_pass(sheet, monkeypatch, mount):
    """The breaking sheet with contact and crack lips (and on a soft mount): at every break
    step of the Python loop, the local redo against the full pass at the same (v, a)."""
    calls = []
    orig = Bonds.predict_again

    def checked(self, v, a, predictor, changed):
        g_before = self.g.copy()
        g_loc = orig(self, v, a, predictor, changed).copy()
        c_x, c_v = predictor
        g_full = np.zeros_like(g_loc)
        predicted_forces(self.elements, self.k, self.c, self.l0, self.alive, self.u,
                         self.length, v, a, np.asarray(c_x, dtype=float), float(c_v), g_full)
        bound = _roundoff_bound(self.elements, self.k, self.c, self.l0, self.alive,
                                self.length, v, a, c_x, c_v)
        assert np.all(np.abs(g_loc - g_full) <= bound[:, None])
        calls.append(int(np.count_nonzero((g_loc != g_before).any(axis=1))))
        return self.g

    monkeypatch.setattr(Bonds, "predict_again", checked)
    cfg = sheet_cfg("hht", end_time_s=0.3)
    if mount:
        cfg = on_spring(cfg)
    res = simulate(build_scene(cfg, sheet, 0.5), compiled=False)
    assert res.status == "ok"
    assert len(calls) == res.breaks["step"].nunique() > 5
    assert res.history["n_lip_contacts"].max() > 0
    assert res.history["n_contacts"].max() > 0
    if mount:
        assert np.abs(res.history["structure_displacement_m"]).max() > 0.0
    assert max(calls) > 0
