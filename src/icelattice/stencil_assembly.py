"""The one-solve HHT assembly over the lattice's slots, vectorised.

:func:`assemble_slots` is :func:`icelattice.forces.element_forces_assemble` (``geometric``
False, as the one-solve step calls it) over the direction-major slots of
:class:`~icelattice.stencil_matrix.StencilPattern`: per direction, per chunk of
:data:`~icelattice.stencil_matrix.CHUNK` slots, five loops that LLVM vectorises (square root
and division included):

1. the geometry, the failure rule and the energy sums: each slot's direction and length
   into the slot rows ``S_UX, S_UY, S_L``, its elongation, elongation rate and kept weight
   (0 where the element breaks here or is gone) into the chunk's scratch;
2. eq. 5's force, added at node i and kept for node i + d;
3. the force linearised about this state at the next Newmark predictor (g), likewise;
4. the matrix block ``(a_k k + a_c c) u u^T`` into the stencil's slots;
5. the element dashpots' work of the step (:func:`_books`), the books restarted.

Each loop stores to a few arrays only: LLVM checks at run time that the arrays a loop
writes do not overlap those it reads, and gives up on a loop with too many (one loop
doing the first four measured no faster than the element order). Then, per direction, the
forces and g subtracted at the nodes i + d, and after all directions the diagonal blocks
(:func:`~icelattice.stencil_matrix.stencil_diag`). What only a chunk's loops read stays in
a scratch of one chunk, in the cache: on sheets of 3e5 nodes and more the pass streams its
rows from memory, and three rows fewer made it 5 % faster there. The breaks are found per
chunk, as in :func:`icelattice.element_slots.element_forces_slots`, and set in ``alive`` and
``break_flags`` in element order.

The rule is the element order's, written once (:func:`~icelattice.forces.bond_breaks`,
:func:`~icelattice.forces.bond_tension`, :func:`~icelattice.forces.predicted_tension`,
:func:`~icelattice.forces.dashpot_step_work`); the sums run in another order, so the
forces, g and the books are the element order's to rounding (not bit for bit), the
breaks the same.

The directions and lengths stay in the slots; the element-order arrays ``u`` (E, 2),
``length`` (E,) that the local redos read (:func:`~icelattice.forces.predicted_forces_local`,
:func:`~icelattice.stencil_matrix.reassemble_local_slots`) are filled from them around the
nodes those redos touch (:func:`gather_geometry`), and in full by
:meth:`~icelattice.forcefield.Bonds.forces` for Python readers.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ._numba import FASTMATH
from .element_slots import slot_bond, slot_rule
from .forces import (bond_start_pass, bond_tension, dashpot_step_work, flat,
                     mark_element_nodes, predicted_tension)
from .stencil_matrix import (CHUNK, S_BDT, S_BDV, S_BL, S_C, S_K, S_L, S_L0, S_LIM, S_UX,
                             S_UY, S_W, stencil_diag)

_VEC = dict(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")


@njit(**_VEC)
def _geometry(xf, vf, lo, hi, ud, k, c, l0, lim, w, ux_s, uy_s, l_s, dl_c, dvn_c, keep_c,
              bl, books):
    """Loop 1 over the slots [lo, hi) of one direction (offset ud): returns (strain sum
    k dl^2, damping power, breaks found); with ``books`` an element broken before the step
    starts its books at its length (its dashpot does no work)."""
    se = 0.0
    dp = 0.0
    nbrk = 0.0
    for i in range(lo, hi):
        wi = w[i]
        l, ux, uy, dvn, p = slot_bond(xf, vf, i, ud, wi)
        dl = l - l0[i]
        keep, st, s_e, d_e = slot_rule(wi, dl, lim[i], k[i], c[i], dvn)
        se += s_e
        dp += d_e
        nbrk += wi - keep
        ux_s[i] = ux
        uy_s[i] = uy
        l_s[i] = l
        r = i - lo
        dl_c[r] = dl  # stored: the loops below must not re-form l - l0 (fastmath reassociates)
        dvn_c[r] = dvn
        keep_c[r] = keep
        if books:
            bl[i] = bl[i] if wi != 0.0 else l
    return se, dp, nbrk


@njit(**_VEC)
def _forces(ff, lo, hi, k, c, ux_s, uy_s, dl_c, dvn_c, keep_c, f0, f1):
    """Loop 2: eq. 5's force of the kept slots added at node i, kept in f0, f1 for i + d."""
    one = np.uint64(1)
    two = np.uint64(2)
    for i in range(lo, hi):
        p = two * i
        r = i - lo
        st, kd, cd = bond_tension(k[i], c[i], dl_c[r], dvn_c[r])
        s = keep_c[r] * st
        fx = s * ux_s[i]
        fy = s * uy_s[i]
        f0[i] = fx
        f1[i] = fy
        ff[p] += fx
        ff[p + one] += fy


@njit(**_VEC)
def _predicted(af, gf, lo, hi, ud, k, c, ux_s, uy_s, dl_c, dvn_c, keep_c, g0, g1, cx0, cx1,
               c_v):
    """Loop 3: the linearised force at the next predictor (eq. 19's right-hand side)."""
    one = np.uint64(1)
    two = np.uint64(2)
    for i in range(lo, hi):
        p = two * i
        q = two * (i + ud)
        ux = ux_s[i]
        uy = uy_s[i]
        dan = (af[q] - af[p]) * ux + (af[q + one] - af[p + one]) * uy
        r = i - lo
        sp = keep_c[r] * predicted_tension(k[i], c[i], dl_c[r], dvn_c[r], dan, cx0, cx1,
                                           c_v)
        gx = sp * ux
        gy = sp * uy
        g0[i] = gx
        g1[i] = gy
        gf[p] += gx
        gf[p + one] += gy


@njit(**_VEC)
def _blocks(lo, hi, k, c, ux_s, uy_s, keep_c, b0, b1, b2, upad, a_k, a_c):
    """Loop 4: ``(a_k k + a_c c) u u^T`` of the kept slots into the stencil's blocks (their
    slot i at ``pad + i``; forces.matrix_block without the geometric stiffness)."""
    for i in range(lo, hi):
        wk = keep_c[i - lo] * (a_k * k[i] + a_c * c[i])
        ux = ux_s[i]
        uy = uy_s[i]
        j = i + upad
        b0[j] = wk * ux * ux
        b1[j] = wk * ux * uy
        b2[j] = wk * uy * uy


@njit(**_VEC)
def _subtract_at_far_node(ff, m, ud, f0, f1):
    """The forces kept in f0, f1 (slots [0, m)) subtracted at the nodes i + d."""
    one = np.uint64(1)
    two = np.uint64(2)
    for i in range(m):
        q = two * (i + ud)
        ff[q] -= f0[i]
        ff[q + one] -= f1[i]


@njit(**_VEC)
def _books(lo, hi, c, l_s, dvn_c, bl, bdv, bdt, b_alpha, b_gamma):
    """Loop 5: the element dashpots' work over the HHT step (J) of the slots [lo, hi)
    (:func:`icelattice.forces.dashpot_books`' rule: from the books' start rows to this
    pass's lengths and elongation rates), then the start rows restarted there. An empty slot
    (c = 0) and an element broken before the step (started at its length) add zero."""
    dw = 0.0
    for i in range(lo, hi):
        l = l_s[i]
        dvn = dvn_c[i - lo]
        dvt = (1.0 - b_alpha) * dvn + b_alpha * bdv[i]
        dw += dashpot_step_work(c[i], bl[i], bdt[i], l, dvt, b_gamma)
        bl[i] = l
        bdv[i] = dvn
        bdt[i] = dvt
    return dw


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def assemble_slots(x, v, a, f, g, alive, break_flags, dirs, pad, blk, nod, element, sf, scr,
                   mass, a_k, a_c, c_x, c_v, predict, books, b_alpha, b_gamma):
    """The one-solve HHT's exact evaluation over the slots (see the module): f (N, 2) the
    element forces at (x, v) with the failure rule applied (overwritten); ``alive``,
    ``break_flags`` (E,) and the slot weights updated for the elements that break here; the
    matrix into the stencil (``blk``, ``nod``); with ``predict`` g (N, 2) the linearised
    force at the next predictor from the acceleration a (N, 2); with ``books`` the element
    dashpots' work of the step, from and restarting the books' start rows. Returns
    ``(strain_energy_J, damping_power_W, fracture_energy_J, n_new_breaks, dashpot_work_J)``
    as :func:`icelattice.forces.element_forces_assemble`."""
    xf = flat(x)
    vf = flat(v)
    af = flat(a)
    ff = flat(f)
    gf = flat(g)
    ff[:] = 0.0
    if predict:
        gf[:] = 0.0
    n = np.uint64(x.shape[0])
    chunk = np.uint64(CHUNK)
    upad = np.uint64(pad)
    cx0 = c_x[0]
    cx1 = c_x[1]
    f0, f1, g0, g1 = scr[0], scr[1], scr[2], scr[3]
    dl_c, dvn_c, keep_c = scr[4], scr[5], scr[6]
    se = 0.0
    dp = 0.0
    fe = 0.0
    dw = 0.0
    nb = 0
    for t in range(dirs.shape[0]):
        ud = np.uint64(dirs[t])
        if ud >= n:
            continue
        k, c, l0, lim, w = sf[S_K, t], sf[S_C, t], sf[S_L0, t], sf[S_LIM, t], sf[S_W, t]
        ux_s, uy_s, l_s = sf[S_UX, t], sf[S_UY, t], sf[S_L, t]
        bl, bdv, bdt = sf[S_BL, t], sf[S_BDV, t], sf[S_BDT, t]
        b0, b1, b2 = blk[t, 0], blk[t, 1], blk[t, 2]
        m = n - ud
        lo = np.uint64(0)
        while lo < m:
            hi = min(lo + chunk, m)
            s_se, s_dp, s_brk = _geometry(xf, vf, lo, hi, ud, k, c, l0, lim, w, ux_s, uy_s,
                                          l_s, dl_c, dvn_c, keep_c, bl, books)
            se += s_se
            dp += s_dp
            if s_brk != 0.0:
                for i in range(lo, hi):
                    r = i - lo
                    if w[i] != 0.0 and keep_c[r] == 0.0:
                        w[i] = 0.0
                        e = element[t, i]
                        alive[e] = 0
                        break_flags[e] = 1
                        fe += 0.5 * k[i] * dl_c[r] * dl_c[r]
                        nb += 1
            _forces(ff, lo, hi, k, c, ux_s, uy_s, dl_c, dvn_c, keep_c, f0, f1)
            if predict:
                _predicted(af, gf, lo, hi, ud, k, c, ux_s, uy_s, dl_c, dvn_c, keep_c, g0, g1,
                           cx0, cx1, c_v)
            _blocks(lo, hi, k, c, ux_s, uy_s, keep_c, b0, b1, b2, upad, a_k, a_c)
            if books:
                dw += _books(lo, hi, c, l_s, dvn_c, bl, bdv, bdt, b_alpha, b_gamma)
            lo = hi
        _subtract_at_far_node(ff, m, ud, f0, f1)
        if predict:
            _subtract_at_far_node(gf, m, ud, g0, g1)
    stencil_diag(mass, dirs, pad, blk, nod)
    return 0.5 * se, dp, fe, nb, dw


@njit(cache=True, boundscheck=False)
def gather_geometry(changed, n_changed, ne_ptr, ne_idx, elements, slot_of, sf, u, length,
                    mark, rbuf):
    """``u`` (E, 2), ``length`` (E,) from the slots' last pass for every element of every
    node of an element touching a node ``changed[:n_changed]`` (the two rings a local redo
    of g reads, :func:`~icelattice.forces.predicted_forces_local`). ``mark`` (N,) uint8
    zeros (left so), ``rbuf`` (N,) int64 scratch."""
    uxf = sf[S_UX].reshape(sf[S_UX].size)
    uyf = sf[S_UY].reshape(uxf.size)
    lf = sf[S_L].reshape(uxf.size)
    nr = 0
    for r in range(n_changed):
        ic = changed[r]
        for pe in range(ne_ptr[ic], ne_ptr[ic + 1]):
            nr = mark_element_nodes(ne_idx[pe], elements, mark, rbuf, nr)
    for r in range(nr):
        nd = rbuf[r]
        mark[nd] = 0
        for pe in range(ne_ptr[nd], ne_ptr[nd + 1]):
            e = ne_idx[pe]
            s = slot_of[e]
            u[e, 0] = uxf[s]
            u[e, 1] = uyf[s]
            length[e] = lf[s]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def bond_start_local_slots(changed, n_changed, ne_ptr, ne_idx, x, v, elements, l0, slot_of,
                           sf):
    """:func:`icelattice.forces.bond_start_local` with the books' start lengths in the
    slots (``sf[S_BL]``; the same pass, :func:`icelattice.forces.bond_start_pass`)."""
    bond_start_pass(changed, n_changed, ne_ptr, ne_idx, x, v, elements, l0,
                    sf[S_BL].reshape(sf[S_BL].size), slot_of, True)
