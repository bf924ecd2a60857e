"""The explicit element pass over direction-major slots (:mod:`icelattice.element_slots`)
against the element-order pass it replaces (:func:`icelattice.forces.element_forces`).

The slot pass sums in another order, so the comparison is to rounding: an element's force
``k (l - l0) + c dvn`` takes the difference of two lengths that agree to the strain
(here ~1e-4), and one rounding of l (1e-16 relative) becomes ~1e-12 of the force; the
tolerances below are 1e-10 of the largest force or energy, two decades above that. What
must be exact: which elements break, ``alive``, ``break_flags`` and the count.
"""
import numpy as np
import pytest

from icelattice import config
from icelattice.element_slots import (MAX_DIRECTIONS, ElementSlots, element_forces_slots,
                                      sync_weights)
from icelattice.forces import element_forces
from icelattice.sampling import sample_sheet


@pytest.fixture(scope="module")
def sheet():
    cfg = config.resolve_config(config.defaults(), ["sheet.length_m=40", "sheet.width_m=20"])
    return sample_sheet(cfg, 3)


def slot_pass(sl, x, v, alive, f, flags, limit=None):
    lim = sl.dl_lim if limit is None else limit
    return element_forces_slots(x, v, sl.dirs, sl.element, sl.k, sl.c, sl.l0, lim, sl.w,
                                sl.f0, sl.f1, sl.dl, alive, f, flags)


def test_every_element_has_one_slot_of_its_offset(sheet):
    sl = ElementSlots.for_sheet(sheet.n_nodes, sheet.elements, sheet.k_N_m, sheet.c_N_s_m,
                                sheet.l0_m, sheet.dl_lim_m)
    el = sheet.elements
    assert sl.dirs.size == 3  # the triangular lattice: 1, nx - 1, nx
    t, i = np.nonzero(sl.element >= 0)
    e = sl.element[t, i]
    assert np.array_equal(np.sort(e), np.arange(el.shape[0]))
    assert np.array_equal(el[e, 0], i) and np.array_equal(el[e, 1] - el[e, 0], sl.dirs[t])
    assert np.array_equal(sl.k[t, i], sheet.k_N_m[e])
    assert np.array_equal(sl.dl_lim[t, i], sheet.dl_lim_m[e])
    empty = sl.element < 0
    assert (sl.k[empty] == 0.0).all() and np.isinf(sl.dl_lim[empty]).all()


def test_a_sheet_that_is_not_a_lattice_keeps_the_element_order():
    n = 2 * MAX_DIRECTIONS + 4
    el = np.array([[0, d] for d in range(1, MAX_DIRECTIONS + 2)], dtype=np.int32)
    ones = np.ones(el.shape[0])
    assert ElementSlots.for_sheet(n, el, ones, ones, ones, ones) is None
    assert ElementSlots.for_sheet(n, el[:MAX_DIRECTIONS], ones[:MAX_DIRECTIONS],
                                  ones[:MAX_DIRECTIONS], ones[:MAX_DIRECTIONS],
                                  ones[:MAX_DIRECTIONS]) is not None


@pytest.mark.parametrize("allow_break", [True, False])
def test_slot_pass_is_the_element_pass(sheet, allow_break):
    """Strained so that a few percent of the elements break, some already broken: the
    same breaks, and forces and energies to rounding."""
    rng = np.random.default_rng(7)
    n, e = sheet.n_nodes, sheet.n_elements
    x = sheet.positions_m + 3e-3 * sheet.spacing_m * rng.standard_normal((n, 2))
    v = 0.1 * rng.standard_normal((n, 2))
    alive0 = np.ones(e, np.uint8)
    alive0[rng.choice(e, e // 10, replace=False)] = 0
    lim = sheet.dl_lim_m if allow_break else np.full(e, np.inf)
    a_ref, a_sl = alive0.copy(), alive0.copy()
    fl_ref, fl_sl = np.zeros(e, np.uint8), np.zeros(e, np.uint8)
    f_ref, f_sl = np.zeros((n, 2)), np.zeros((n, 2))
    ref = element_forces(x, v, sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, lim,
                         a_ref, f_ref, fl_ref)
    sl = ElementSlots.for_sheet(n, sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m,
                                sheet.dl_lim_m)
    sync_weights(a_sl, sl.element, sl.w)
    got = slot_pass(sl, x, v, a_sl, f_sl, fl_sl,
                    None if allow_break else np.full_like(sl.dl_lim, np.inf))
    assert got[3] == ref[3]
    if allow_break:
        assert ref[3] > 20  # the state breaks elements: the search is exercised
    else:
        assert ref[3] == 0
    assert np.array_equal(a_sl, a_ref) and np.array_equal(fl_sl, fl_ref)
    scale = np.abs(f_ref).max()
    assert np.abs(f_sl - f_ref).max() <= 1e-10 * scale
    for q in range(3):
        assert got[q] == pytest.approx(ref[q], rel=1e-10, abs=1e-10 * abs(ref[0]))
    # the pass zeroed the weights of what it broke: they follow alive again
    w = sl.w.copy()
    sync_weights(a_sl, sl.element, sl.w)
    assert np.array_equal(w, sl.w)


def test_slot_pass_a_nan_elongation_does_not_break(sheet):
    """As element_forces: a NaN position gives NaN forces (the loop's divergence check
    sees them), not a break."""
    n, e = sheet.n_nodes, sheet.n_elements
    x = sheet.positions_m.copy()
    x[n // 2, 0] = np.nan
    sl = ElementSlots.for_sheet(n, sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m,
                                sheet.dl_lim_m)
    alive = np.ones(e, np.uint8)
    sync_weights(alive, sl.element, sl.w)
    f = np.zeros((n, 2))
    got = slot_pass(sl, x, np.zeros((n, 2)), alive, f, np.zeros(e, np.uint8))
    assert got[3] == 0 and alive.all()
    assert np.isnan(f[n // 2]).all() and np.isnan(got[0])
