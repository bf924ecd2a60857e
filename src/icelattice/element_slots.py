"""The explicit element pass over direction-major slots (vectorised).

On the triangular lattice every element (i, j), i < j, has one of three offsets
d = j - i (1, nx - 1 and nx for rows of nx nodes). :class:`ElementSlots` gives each
direction t one slot per node i < N - d_t, holding element (i, i + d_t) or nothing (a row's
end), with the element's stiffness, dashpot, rest length and breaking elongation copied
into contiguous (T, N) arrays once per sheet. Over these slots the element pass reads the
nodes at i and i + d with unit stride and adds the forces at i and subtracts them at
i + d in two separate loops, so that LLVM vectorises it, square root and division
included: ``benchmarks/bench_element_bounds.py`` measured the plain force loop over slots
at 0.65x its element-order time, and ``bench_loop.py`` this pass at 0.71x
``element_forces`` (47 against 67 us on the paper's sheet).

:func:`element_forces_slots` is :func:`icelattice.forces.element_forces` over the slots:
the same failure rule (an element whose ``|l - l0|`` exceeds ``dl_lim`` is broken before
its force is added), the same returns. The element order of the sums is not kept: the
forces, the strain energy and the damping power are those of ``element_forces`` to
rounding, in another summation order (so other bits). The breaks are found per chunk of
slots (a chunk whose count of breaks is nonzero is searched), and set in ``alive`` and
``break_flags`` in element order as ``element_forces`` sets them.

The slots' weights ``w`` (1.0 intact, 0.0 broken or empty) follow ``alive``:
:func:`sync_weights` copies ``alive`` into them (at the start of each call of the
compiled loop, and before each Python-loop evaluation), and the pass itself zeroes the
weight of an element it breaks. The explicit integrator only: the implicit passes keep
the element order (:func:`icelattice.forces.element_forces_assemble`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ._numba import FASTMATH
from .forces import bond_breaks, bond_tension, flat

#: The most element offsets a sheet may have for the slot layout; a sheet with more (not
#: a lattice: hand-made test sheets) keeps the element-order pass.
MAX_DIRECTIONS = 6
#: Slots a chunk of the break search covers: the vectorised loop runs over a chunk, and
#: only a chunk with a break is searched slot by slot.
CHUNK = 256


@dataclass
class ElementSlots:
    """The elements in direction-major slots.

    dirs : (T,) int64, the offsets d_t; element : (T, N) int64, the element in slot
    (t, i) or -1; k, c : (T, N) float64 (N/m, N s/m), 0 in the empty slots; l0 (m), 1 in
    the empty slots; dl_lim (m), +inf in the empty slots; w : (T, N) float64, 1.0 where
    the slot's element is intact; f0, f1, dl : (N,) float64 scratch of the pass.
    """

    dirs: np.ndarray
    element: np.ndarray
    k: np.ndarray
    c: np.ndarray
    l0: np.ndarray
    dl_lim: np.ndarray
    w: np.ndarray
    f0: np.ndarray
    f1: np.ndarray
    dl: np.ndarray

    @classmethod
    def for_sheet(cls, n_nodes, elements, k, c, l0, dl_lim):
        """The slots of a sheet's elements ((E, 2), i < j) with their (E,) properties, or
        None when the elements have more than :data:`MAX_DIRECTIONS` offsets."""
        found = lattice_directions(n_nodes, elements, MAX_DIRECTIONS)
        if found is None:
            return None
        el, dirs, t_of = found
        i_of = el[:, 0]
        n_dirs = dirs.size
        element = np.full((n_dirs, n_nodes), -1, dtype=np.int64)
        element[t_of, i_of] = np.arange(el.shape[0])

        def slot_copy(values, empty):
            out = np.full((n_dirs, n_nodes), empty, dtype=np.float64)
            out[t_of, i_of] = values
            return out

        return cls(dirs.astype(np.int64), element, slot_copy(k, 0.0), slot_copy(c, 0.0),
                   slot_copy(l0, 1.0), slot_copy(dl_lim, np.inf),
                   np.zeros((n_dirs, n_nodes)), np.zeros(n_nodes), np.zeros(n_nodes),
                   np.zeros(n_nodes))


def lattice_directions(n_nodes, elements, max_directions):
    """A sheet's elements ((E, 2), i < j) by direction: ``(elements (E, 2) int64, dirs (T,)
    the sorted offsets j - i, t_of (E,) each element's direction)``, or None when they take
    more than ``max_directions`` offsets, one has j <= i, or two share a slot (a duplicate
    element)."""
    el = np.asarray(elements, dtype=np.int64)
    if el.shape[0] == 0:
        return None
    offset = el[:, 1] - el[:, 0]
    if (offset <= 0).any():
        return None
    dirs, t_of = np.unique(offset, return_inverse=True)
    if dirs.size > max_directions:
        return None
    t_of = t_of.reshape(-1)
    if np.unique(t_of * n_nodes + el[:, 0]).size != el.shape[0]:
        return None
    return el, dirs, t_of


@njit(inline="always")
def slot_bond(xf, vf, i, ud, w):
    """The element in slot i of a direction of offset ud (unsigned) at the flat (2N,)
    views x, v: ``(l, ux, uy, dvn, p)``, as :func:`icelattice.forces.bond`, with ``p`` =
    2i the row of node i; a slot of weight ``w`` 0 (broken or empty, whose nodes may
    touch) divides by 1 instead of l (a select, so that the loop vectorises)."""
    one = np.uint64(1)
    two = np.uint64(2)
    p = two * i
    q = two * (i + ud)
    dx = xf[q] - xf[p]
    dy = xf[q + one] - xf[p + one]
    l = np.sqrt(dx * dx + dy * dy)
    inv = 1.0 / (l if w != 0.0 else 1.0)
    ux = dx * inv
    uy = dy * inv
    dvn = (vf[q] - vf[p]) * ux + (vf[q + one] - vf[p + one]) * uy
    return l, ux, uy, dvn, p


@njit(inline="always")
def slot_rule(w, dl, lim, k, c, dvn):
    """The failure rule and eq. 5 for a slot of weight ``w`` (1.0 intact, 0.0 broken or
    empty) with elongation dl and rate dvn: ``(keep, s, strain, damping)``, the weight it
    keeps (0 where it breaks here; a NaN elongation does not break), its axial force
    (before ``keep``), and ``keep`` times its ``k dl^2`` and ``c dvn^2``."""
    keep = w - w * bond_breaks(dl, lim)
    st, kd, cd = bond_tension(k, c, dl, dvn)
    return keep, st, keep * (kd * dl), keep * (cd * dvn)


@njit(cache=True, boundscheck=False)
def sync_weights(alive, element, w):
    """w (T, N) = 1.0 where the slot's element is intact in ``alive`` (E,) uint8, else 0.0."""
    for t in range(element.shape[0]):
        for i in range(element.shape[1]):
            e = element[t, i]
            w[t, i] = 1.0 if e >= 0 and alive[e] != 0 else 0.0


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def _chunk_forces(xf, vf, ff, lo, hi, ud, k_d, c_d, l0_d, lim_d, w_d, f0, f1, dl_s):
    """The slots [lo, hi) of one direction (offset ud): each intact element's force added
    at node i (f0, f1 keep it for node i + d), its elongation into dl_s; the broken-now
    ones carry no force. Returns (strain sum k dl^2, damping power, breaks found)."""
    one = np.uint64(1)
    se = 0.0
    dp = 0.0
    nbrk = 0.0
    for i in range(lo, hi):
        w = w_d[i]
        l, ux, uy, dvn, p = slot_bond(xf, vf, i, ud, w)
        dl = l - l0_d[i]
        keep, st, s_e, d_e = slot_rule(w, dl, lim_d[i], k_d[i], c_d[i], dvn)
        se += s_e
        dp += d_e
        nbrk += w - keep
        dl_s[i] = dl
        s = keep * st
        fx = s * ux
        fy = s * uy
        f0[i] = fx
        f1[i] = fy
        ff[p] += fx
        ff[p + one] += fy
    return se, dp, nbrk


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def element_forces_slots(x, v, dirs, element, k_s, c_s, l0_s, lim_s, w_s, f0, f1, dl_s,
                         alive, f, break_flags):
    """:func:`icelattice.forces.element_forces` over the slots of :class:`ElementSlots`
    (``lim_s`` its ``dl_lim``, or all +inf for a trial state that must not break): f (N, 2)
    overwritten; ``alive`` (E,), ``break_flags`` (E,) and the weights ``w_s`` updated for
    the elements that break here. Returns ``(strain_energy_J, damping_power_W,
    fracture_energy_J, n_new_breaks)``."""
    xf = flat(x)
    vf = flat(v)
    ff = flat(f)
    ff[:] = 0.0
    one = np.uint64(1)
    two = np.uint64(2)
    n = np.uint64(x.shape[0])
    chunk = np.uint64(CHUNK)
    se = 0.0
    dp = 0.0
    fe = 0.0
    nb = 0
    for t in range(dirs.shape[0]):
        ud = np.uint64(dirs[t])
        k_d, c_d, l0_d, lim_d, w_d = k_s[t], c_s[t], l0_s[t], lim_s[t], w_s[t]
        m = n - ud
        lo = np.uint64(0)
        while lo < m:
            hi = min(lo + chunk, m)
            s_se, s_dp, s_brk = _chunk_forces(xf, vf, ff, lo, hi, ud, k_d, c_d, l0_d, lim_d,
                                              w_d, f0, f1, dl_s)
            se += s_se
            dp += s_dp
            if s_brk != 0.0:
                for i in range(lo, hi):
                    if w_d[i] != 0.0 and bond_breaks(dl_s[i], lim_d[i]):
                        w_d[i] = 0.0
                        e = element[t, i]
                        alive[e] = 0
                        break_flags[e] = 1
                        fe += 0.5 * k_d[i] * dl_s[i] * dl_s[i]
                        nb += 1
            lo = hi
        for i in range(m):
            q = two * (i + ud)
            ff[q] -= f0[i]
            ff[q + one] -= f1[i]
    return 0.5 * se, dp, fe, nb
