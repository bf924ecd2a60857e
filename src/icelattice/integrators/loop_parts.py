"""The pieces of a step shared by the compiled time loops.

:mod:`icelattice.integrators.explicit_loop` (velocity Verlet) and
:mod:`icelattice.integrators.hht_loop` (HHT-alpha, one solve per step) step a run inside
numba; what does not depend on the integrator is written here once, as the Python loop of
:func:`icelattice.simulate.simulate` does it (same operations, same order, so the same
bits):

- :func:`log_breaks`: the break log of a force evaluation, the crack-lip candidates of
  the new breaks (``LipContacts.add_broken``) and the broken elements' closing force;
- :func:`maintain_lips`: the crack-lip Verlet list kept valid at a state
  (``LipContacts._maintain``: full rebuilds, local additions of new candidates; the list
  may grow, the only allocation besides a rebuild's cell list and sort);
- :func:`end_of_step`: the structure's candidate refresh and contact update
  (:mod:`icelattice.contact.structure`), the impact and stick books, the peak, the NaN,
  energy-residual and mechanical-energy stops and the history row
  (:func:`step_tail`); :func:`end_of_step_mount` the same with a spring-mounted
  structure (:mod:`icelattice.contact.mount`: the relative candidate refresh and the
  contact update against the moving structure, :func:`mount_contacts`, which the explicit
  loop's end of step calls too; its energies and history columns).

The loops keep their scalars in two small arrays, ``fs`` (float64) and ``ist`` (int64),
and their parameters in ``fpar`` (float64) and ``ipar`` (int64), indexed by the constants
below (a loop leaves the slots it does not use at zero); :func:`run_steps`-style kernels
return one of the codes below.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..constants import FREE
from ..contact import lips as cl
from ..contact import mount as cmount
from ..contact import structure as cs
from ..forces import broken_element_forces
from .kernels import kinetic_energy

# -- return codes of the loops ----------------------------------------------------------
REACHED = 0  # the requested stop step is done
NON_FINITE = 1  # NaN or inf in the energy or the contact force
RESIDUAL = 2  # the energy residual exceeds the tolerance
MECHANICAL = 3  # the mechanical energy exceeds the energy put in
CG_FAILED = 4  # the implicit step's CG did not converge (state as the solve left it)
NEWTON_FAILED = 5  # hht-newton: Newton did not converge in newton_max_iter (state as left)

# -- float parameters (fpar) ------------------------------------------------------------
P_DT, P_HALF_DT, P_MU_S, P_DEPTH, P_MARGIN, P_CAND_THR = 0, 1, 2, 3, 4, 5
P_LIP_FACTOR, P_LIP_SKIN, P_LIP_THR, P_D_FREE, P_K_LIP, P_C_LIP, P_MU_ICE = 6, 7, 8, 9, 10, 11, 12
P_TOL, P_FLOOR, P_E0, P_X_EDGE0 = 13, 14, 15, 16
# HHT: alpha, beta, gamma, the matrix coefficients a_k (s^2), a_c (s), the predictor's
# (dt, dt^2 (1 - 2 beta)/2) and dt (1 - gamma), the CG tolerance
P_ALPHA, P_BETA, P_GAMMA, P_A_K, P_A_C, P_CX0, P_CX1, P_CV, P_CG_TOL = (
    17, 18, 19, 20, 21, 22, 23, 24, 25)
# a spring-mounted structure (both loops): M (kg), K (N/m), C (N s/m); HHT: its diagonal of
# the step's system M + (1 - alpha)(beta dt^2 K + gamma dt C) (kg)
P_M_S, P_K_S, P_C_S, P_S_SS = 26, 27, 28, 29
# 2.0, read at run time as the exponent of the structure's energies u ** 2, w ** 2: the
# Python books' ``** 2`` is libm's pow, which differs from u * u in the last bit for about
# 1 value in 1,000; a constant exponent is folded into u * u by LLVM
P_POW2 = 30
N_FPAR = 31
# -- int parameters (ipar) --------------------------------------------------------------
Q_CONTACT, Q_LIPS, Q_APPLIED, Q_N_STEPS, Q_REC_EVERY, Q_FULL_EVERY = 0, 1, 2, 3, 4, 5
Q_CG_MAX = 6  # HHT: CG's iteration limit
Q_MOUNT = 7  # 1: a spring-mounted structure
Q_THERMO_EVERY = 8  # a thermo row every this many steps (and at the last)
N_IPAR = 9
# -- float state (fs) -------------------------------------------------------------------
F_T, F_DAMP, F_FRIC, F_FRAC, F_IMPACT, F_WORK = 0, 1, 2, 3, 4, 5
F_PEAK, F_PEAK_T, F_MAX_PEN, F_CUTOFF, F_STRAIN, F_DAMP_W = 6, 7, 8, 9, 10, 11
F_FNORM, F_KE, F_RESID, F_E_IN, F_MECH = 12, 13, 14, 15, 16
F_CG_RES = 17  # HHT: the relative residual of a CG that failed
F_P_DAMP = 18  # HHT: the lip dashpots' power of the last force evaluation (trapezoid books)
# a spring-mounted structure: u at the last candidate refresh (m, MountState.u_ref), the
# structure's acceleration of the step before (m/s^2, HHT.a_s_prev: the warm start), the
# largest |u| (m) and |w| (m/s) so far (EnergyBooks.u_max, w_max)
F_U_REF, F_A_S_PREV, F_U_MAX, F_W_MAX = 19, 20, 21, 22
N_FS = 23
# -- int state (ist) --------------------------------------------------------------------
I_STEP, I_ROW, I_N_CAND, I_PEAK_STEP, I_N_BROKEN, I_N_LIP = 0, 1, 2, 3, 4, 5
I_L_ACTIVE, I_L_DIRTY, I_L_PENDING, I_L_SINCE, I_L_NPAIRS, I_L_NCAND = 6, 7, 8, 9, 10, 11
I_L_BUILDS, I_L_LOCAL, I_N_BREAKS = 12, 13, 14
I_CG_ITERS, I_N_MAT_PAIRS, I_N_PORDER = 15, 16, 17  # HHT: CG iterations, lip pairs in the matrix
I_THERMO = 18  # thermo rows written
I_SNAP = 19  # snapshots taken
N_IST = 20
# -- the thermo table's columns (the loop writes a row where Recorder.thermo_due says, the
# values recording.thermo_line formats: the log is written from the table and the
# snapshots from their buffer, so a run without a progress bar returns to Python once)
T_STEP, T_T, T_FNORM, T_N_BROKEN, T_KE, T_STRAIN, T_WORK, T_RESID, T_ITERS = range(9)
N_THERMO = 9

FS_NAMES = dict(t=F_T, damp=F_DAMP, fric=F_FRIC, frac=F_FRAC, impact=F_IMPACT, work=F_WORK,
                peak=F_PEAK, peak_t=F_PEAK_T, max_pen=F_MAX_PEN, strain=F_STRAIN,
                fnorm=F_FNORM, ke=F_KE, resid=F_RESID, energy_in=F_E_IN, mech=F_MECH,
                cg_res=F_CG_RES, p_damp_old=F_P_DAMP, u_max=F_U_MAX, w_max=F_W_MAX)


@njit(cache=True)
def _block_sum(a, lo, n):
    """numpy's pairwise summation of ``a[lo:lo + n]`` for n <= 128: a plain loop below 8
    terms, else 8 interleaved partial sums combined as a tree, then the tail."""
    if n < 8:
        r = 0.0
        for i in range(lo, lo + n):
            r += a[i]
        return r
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    stop = n - (n % 8)
    while i < stop:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def numpy_sum(a, n, stack, vals):
    """``np.sum(a[:n])`` for float64 ``a``, bit for bit: numpy's pairwise summation
    (blocks of up to 128 terms, :func:`_block_sum`; longer runs split in two halves
    rounded to a multiple of 8, summed left + right), plus numpy's identity 0.0.

    Without recursion (a cached recursive kernel crashes numba's cache loader): the
    split tree is walked with ``stack`` (64, 3) int64 and ``vals`` (64,) float64 scratch
    (depth <= log2(n))."""
    if n <= 128:
        return 0.0 + _block_sum(a, 0, n)
    top = 0
    stack[0, 0] = 0
    stack[0, 1] = n
    stack[0, 2] = 0
    nv = 0
    while top >= 0:
        lo = stack[top, 0]
        m = stack[top, 1]
        if m <= 128:
            vals[nv] = _block_sum(a, lo, m)
            nv += 1
            top -= 1
            continue
        n2 = m // 2
        n2 -= n2 % 8
        state = stack[top, 2]
        if state == 0:
            stack[top, 2] = 1
            top += 1
            stack[top, 0] = lo
            stack[top, 1] = n2
            stack[top, 2] = 0
        elif state == 1:
            stack[top, 2] = 2
            top += 1
            stack[top, 0] = lo + n2
            stack[top, 1] = m - n2
            stack[top, 2] = 0
        else:
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
    return 0.0 + vals[0]


@njit(cache=True)
def merge_rows(a, na, b, nb, out):
    """The sorted union of the ascending, duplicate-free index lists ``a[:na]`` and
    ``b[:nb]`` into ``out``; its length. (The structure's candidate refresh merges the new
    candidates with those kept in contact; the explicit loop its work rows.)"""
    p = 0
    r = 0
    m = 0
    while p < na or r < nb:
        if r >= nb or (p < na and a[p] < b[r]):
            out[m] = a[p]
            p += 1
        elif p >= na or b[r] < a[p]:
            out[m] = b[r]
            r += 1
        else:
            out[m] = a[p]
            p += 1
            r += 1
        m += 1
    return m


@njit(cache=True)
def marked_rows(rmark, rows):
    """The indices of the rows with ``rmark`` set, ascending, into ``rows``; their number."""
    nr = 0
    for i in range(rmark.shape[0]):
        if rmark[i]:
            rows[nr] = i
            nr += 1
    return nr


@njit(cache=True)
def nonzero_rows(af, out):
    """The rows of a flat (2N,) view with a non-zero component, ascending, into ``out``;
    their number."""
    n = 0
    for i in range(af.shape[0] // 2):
        if af[2 * i] != 0.0 or af[2 * i + 1] != 0.0:
            out[n] = i
            n += 1
    return n


@njit(cache=True)
def reset_constraint_types(ctype, ctype_base, ct_prev, ct_n):
    """``ctype = ctype_base`` (N,) at the rows that can differ from it: the candidates
    constrained in the step before, ``ct_prev[:ct_n]`` (the pushed nodes' base is
    FULLY_FIXED, which they keep), or every row if ``ct_n < 0`` (the first step of a call)."""
    if ct_n < 0:
        for i in range(ctype.shape[0]):
            ctype[i] = ctype_base[i]
    else:
        for q in range(ct_n):
            i = ct_prev[q]
            ctype[i] = ctype_base[i]


@njit(cache=True)
def mark_lip_rows(pairs, ist, rmark, keys):
    """The lean passes' row marks ``rmark`` (N,) uint8 set at the nodes of the crack-lip
    pairs listed since the last marking: ``keys`` (3,) int64 holds the list's build and
    local-addition counts and its length then (-1, -1, 0: never); a rebuild makes a new
    list (every pair marked), local additions append to it (the new ones marked). Returns
    whether a row was newly marked (the row list must then be rebuilt: :func:`marked_rows`)."""
    builds = ist[I_L_BUILDS]
    if builds == keys[0] and ist[I_L_LOCAL] == keys[1]:
        return False
    r0 = keys[2] if builds == keys[0] else 0
    keys[0] = builds
    keys[1] = ist[I_L_LOCAL]
    keys[2] = ist[I_L_NPAIRS]
    dirty = False
    for r in range(r0, keys[2]):
        for side in range(2):
            i = pairs[r, side]
            if not rmark[i]:
                rmark[i] = 1
                dirty = True
    return dirty


@njit(cache=True)
def refresh_candidates(x, movable, segments, normals, margin, cand, ist, cand_x_ref,
                        cstate, old, keep, merged):
    """:meth:`icelattice.model.Model.refresh_candidates`, called when a node moved margin/2
    (the caller's check, as ``kernels.max_displacement2``; relative to a spring-mounted
    structure: :func:`end_of_step_mount`): re-select
    the nodes near the structure; nodes in contact stay candidates (their sorted union, as
    ``np.union1d``)."""
    n_old = ist[I_N_CAND]
    for q in range(n_old):
        old[q] = cand[q]
    n_new = cs.find_candidates(x, movable, segments, normals, margin, cand)
    n_keep = 0
    for q in range(n_old):
        if cstate[old[q]] != FREE:
            keep[n_keep] = old[q]
            n_keep += 1
    if n_keep > 0:
        # both ascending and unique: merge
        m = merge_rows(cand, n_new, keep, n_keep, merged)
        for q in range(m):
            cand[q] = merged[q]
        n_new = m
    ist[I_N_CAND] = n_new
    for i in range(x.shape[0]):
        cand_x_ref[i, 0] = x[i, 0]
        cand_x_ref[i, 1] = x[i, 1]


@njit(cache=True)
def grow(pairs, pair_d):
    """The lip list doubled (as LipContacts._grow): the first rows copied."""
    cap = pairs.shape[0]
    p2 = np.empty((2 * cap, 2), dtype=np.int64)
    d2 = np.empty(2 * cap, dtype=np.float64)
    for q in range(cap):
        p2[q, 0] = pairs[q, 0]
        p2[q, 1] = pairs[q, 1]
        d2[q] = pair_d[q]
    return p2, d2


@njit(cache=True)
def insert_sorted(buf, n, value):
    """Insert ``value`` into the ascending unique ``buf[:n]``; returns the new count."""
    q = n
    while q > 0 and buf[q - 1] > value:
        q -= 1
    if q > 0 and buf[q - 1] == value:
        return n
    for r in range(n, q, -1):
        buf[r] = buf[r - 1]
    buf[q] = value
    return n + 1




@njit(cache=True)
def log_breaks(step, t, x, vel, elements, k, c, l0, break_flags, brk_idx, contact_len,
               is_cand, new_nodes, both_a, both_b, f_broken, brk_step, brk_t, brk_e, brk_mid,
               nb, fpar, fs, ist):
    """After a force evaluation at (x, vel) that broke ``nb`` > 0 elements (``break_flags``
    set, as :func:`icelattice.forces.element_forces` leaves them): the break log
    (``Model.breaks``: rows ``brk_*`` from ``ist[I_N_BREAKS]`` on, midpoints at x), the
    flags cleared, the lip candidates and contact distances of the broken elements
    (``LipContacts.add_broken``: with a valid list, the lips whose nodes both were
    candidates into ``both_a``/``both_b`` and the fresh candidates, ascending, into
    ``new_nodes``), ``ist[I_N_BROKEN]`` and the elements' closing force ``f_broken``
    (``Model._broken_force``). ``brk_idx`` (E,) int64 is scratch. Returns
    ``(n_fresh, n_both)``, the additions :func:`maintain_lips` makes at the next lip
    evaluation."""
    n_fresh = 0
    n_both = 0
    m = 0
    for e in range(elements.shape[0]):
        if break_flags[e]:
            brk_idx[m] = e
            m += 1
            if m == nb:  # the rest of the flags are clear
                break
    row_b = ist[I_N_BREAKS]
    dmax = -np.inf
    l_active = ist[I_L_ACTIVE] != 0
    l_dirty = ist[I_L_DIRTY] != 0
    for q in range(m):
        e = brk_idx[q]
        break_flags[e] = 0
        i = elements[e, 0]
        j = elements[e, 1]
        brk_step[row_b] = step
        brk_t[row_b] = t
        brk_e[row_b] = e
        brk_mid[row_b, 0] = 0.5 * (x[i, 0] + x[j, 0])
        brk_mid[row_b, 1] = 0.5 * (x[i, 1] + x[j, 1])
        row_b += 1
        d = fpar[P_LIP_FACTOR] * min(l0[e], np.hypot(x[j, 0] - x[i, 0],
                                                      x[j, 1] - x[i, 1]))
        contact_len[e] = d
        dmax = max(dmax, d)
        if l_active and not l_dirty:
            wi = is_cand[i]
            wj = is_cand[j]
            if wi and wj:
                both_a[n_both] = i
                both_b[n_both] = j
                n_both += 1
            else:
                if not wi:
                    n_fresh = insert_sorted(new_nodes, n_fresh, i)
                if not wj:
                    n_fresh = insert_sorted(new_nodes, n_fresh, j)
    ist[I_N_BREAKS] = row_b
    fs[F_CUTOFF] = max(fs[F_CUTOFF], dmax + fpar[P_LIP_SKIN])
    if not l_active or l_dirty:
        ist[I_L_DIRTY] = 1
    for q in range(m):
        e = brk_idx[q]
        is_cand[elements[e, 0]] = True
        is_cand[elements[e, 1]] = True
    ist[I_L_ACTIVE] = 1
    ist[I_N_BROKEN] += nb
    broken_element_forces(x, vel, elements, k, c, l0, brk_idx[:m], f_broken)
    return n_fresh, n_both


@njit(cache=True)
def maintain_lips(x, n_fresh, n_both, elements, alive, is_cand, lcand, lx_ref, contact_len,
                  adj_ptr, adj, pairs, pair_d, known, is_new, new_nodes, both_a, both_b,
                  fpar, ipar, fs, ist):
    """``LipContacts._maintain`` at positions x (the list is active): a full rebuild when
    the list is dirty, a candidate moved half the skin or (``full_rebuild_every`` > 0) a
    full rebuild is due after local additions; else the local additions of the breaks
    :func:`log_breaks` returned
    (``n_fresh`` nodes in ``new_nodes``, ``n_both`` lips in ``both_a``/``both_b``).
    Returns the lip list ``(pairs, pair_d)`` (new arrays if it grew). ``is_new`` is not
    used (the local additions no longer walk the lattice; kept for the callers)."""
    n_nodes = x.shape[0]
    ist[I_L_SINCE] += 1
    if (ist[I_L_DIRTY] != 0
            or cl.max_displacement2(x, lx_ref, lcand, ist[I_L_NCAND]) > fpar[P_LIP_THR]
            or (ist[I_L_PENDING] != 0 and ipar[Q_FULL_EVERY] > 0
                and ist[I_L_SINCE] >= ipar[Q_FULL_EVERY])):
        ist[I_L_PENDING] = 0
        nc_l = 0
        for i in range(n_nodes):
            if is_cand[i]:
                lcand[nc_l] = i
                nc_l += 1
        ist[I_L_NCAND] = nc_l
        while True:
            npairs = cl.build_pairs(x, lcand, nc_l, fs[F_CUTOFF], fpar[P_LIP_SKIN],
                                    fpar[P_D_FREE], contact_len, adj_ptr, adj,
                                    elements, alive, pairs, pair_d,
                                    pairs.shape[0], known)
            if npairs >= 0:
                break
            pairs, pair_d = grow(pairs, pair_d)
        ist[I_L_NPAIRS] = npairs
        for i in range(n_nodes):
            lx_ref[i, 0] = x[i, 0]
            lx_ref[i, 1] = x[i, 1]
        cl.sort_candidates(lcand, nc_l, lx_ref)
        ist[I_L_BUILDS] += 1
        ist[I_L_DIRTY] = 0
        ist[I_L_SINCE] = 0
    elif n_fresh > 0 or n_both > 0:
        # LipContacts._add_local
        skin = fpar[P_LIP_SKIN]
        npairs = ist[I_L_NPAIRS]
        for q in range(n_both):
            aa = both_a[q]
            bb = both_b[q]
            if bb < aa:
                aa, bb = bb, aa
            r = np.hypot(x[bb, 0] - x[aa, 0], x[bb, 1] - x[aa, 1])
            e = cl._joining_element(aa, bb, adj_ptr, adj, elements)
            d = cl._contact_distance(aa, bb, r, e, fpar[P_D_FREE], contact_len,
                                     n_nodes, known)
            r_ref = np.hypot(lx_ref[bb, 0] - lx_ref[aa, 0], lx_ref[bb, 1] - lx_ref[aa, 1])
            if r_ref < d + skin:
                if npairs >= pairs.shape[0]:
                    pairs, pair_d = grow(pairs, pair_d)
                pairs[npairs, 0] = aa
                pairs[npairs, 1] = bb
                pair_d[npairs] = d
                npairs += 1
        if n_fresh > 0:
            new = new_nodes[:n_fresh]
            nc_l = ist[I_L_NCAND]
            while True:
                nn = cl.add_local_pairs(x, new, lcand, nc_l, lx_ref, fs[F_CUTOFF], skin,
                                        fpar[P_D_FREE], contact_len, adj_ptr, adj,
                                        elements, alive, pairs, pair_d, npairs, known)
                if nn >= 0:
                    break
                pairs, pair_d = grow(pairs, pair_d)
            npairs = nn
            for q in range(n_fresh):
                i = new[q]
                lx_ref[i, 0] = x[i, 0]
                lx_ref[i, 1] = x[i, 1]
            ist[I_L_NCAND] = cl.insert_candidates(lcand, nc_l, lx_ref, new)
            ist[I_L_PENDING] = 1
        ist[I_L_NPAIRS] = npairs
        ist[I_L_LOCAL] += 1
    return pairs, pair_d


@njit(cache=True)
def end_of_step(step, t, x, v, a, f, mass, movable, segments, normals, cstate, cseg,
                slip_sign, lam_n, cand, cand_x_ref, cand_old, cand_keep, cand_merged,
                contact_out, x_old, peak_x, moved2, strain, iters, pushed_idx, edge_buf,
                sum_stack, sum_vals, hist, thermo, snap_steps, snap_t, snap_x, fpar, ipar, fs,
                ist):
    """The end of step ``step`` (time t) after the integrator's update and the step's
    energy books: the structure's candidate refresh (``moved2``, the largest squared
    displacement since the candidates were taken, against margin/2 squared) and contact
    update (``Model.update_contacts``: multipliers, active sets, ``contact_out``), the
    impact and stick books, the peak, the kinetic energy; the stops (``EnergyBooks.check``)
    and, when due, the history row (``Recorder.record``, rigid structure; ``strain`` the
    strain energy (J) of the step's force evaluation, ``iters`` the solver iterations so
    far). Returns REACHED (go on), NON_FINITE, RESIDUAL or MECHANICAL."""
    # -- structure contact: candidates, multipliers, active sets ------------------------
    if ipar[Q_CONTACT] == 0:
        ist[I_N_CAND] = 0
    elif moved2 >= fpar[P_CAND_THR]:
        refresh_candidates(x, movable, segments, normals, fpar[P_MARGIN], cand, ist,
                           cand_x_ref, cstate, cand_old, cand_keep, cand_merged)
    n_cand = ist[I_N_CAND]
    if not n_cand:
        contact_out[:] = 0.0
    else:
        cs.update_contacts(x, v, a, f, mass, cand, n_cand, cstate, cseg, slip_sign, lam_n,
                           segments, normals, fpar[P_MU_S], fpar[P_DEPTH], contact_out)
    return step_tail(step, t, x, v, mass, contact_out, x_old, peak_x, strain, iters,
                     pushed_idx, edge_buf, sum_stack, sum_vals, hist, thermo, snap_steps, snap_t,
                     snap_x, fpar, ipar, fs, ist, False, contact_out, contact_out)


@njit(cache=True)
def end_of_step_mount(step, t, x, v, a, f, mass, movable, segments, normals, cstate, cseg,
                      slip_sign, lam_n, cand, cand_x_ref, cand_old, cand_keep, cand_merged,
                      contact_out, x_old, peak_x, moved2, strain, iters, pushed_idx, edge_buf,
                      sum_stack, sum_vals, hist, thermo, snap_steps, snap_t, snap_x, mq, mbooks,
                      fpar, ipar, fs, ist):
    """:func:`end_of_step` with a spring-mounted structure (``segments`` at its position,
    ``mq`` = MountState.q, ``mbooks`` = MountState.books, updated in place): the candidate
    refresh of the relative motion (``ConstraintSet.refresh_candidates``: nodes and
    structure together moved less than margin/2 since the last one, ``fs[F_U_REF]`` the
    structure's u then), the contact update against the moving structure
    (:func:`icelattice.contact.mount.update_contacts_moving`: catches and stick transitions
    change its velocity and acceleration), then the books, stops and history row with the
    structure's energies and columns (``EnergyBooks.check``/``row``)."""
    mount_contacts(x, v, a, f, mass, movable, segments, normals, cstate, cseg, slip_sign,
                   lam_n, cand, cand_x_ref, cand_old, cand_keep, cand_merged, contact_out,
                   moved2, mq, fpar, ipar, fs, ist)
    return step_tail(step, t, x, v, mass, contact_out, x_old, peak_x, strain, iters,
                     pushed_idx, edge_buf, sum_stack, sum_vals, hist, thermo, snap_steps, snap_t,
                     snap_x, fpar, ipar, fs, ist, True, mq, mbooks)


@njit(cache=True)
def mount_contacts(x, v, a, f, mass, movable, segments, normals, cstate, cseg, slip_sign,
                   lam_n, cand, cand_x_ref, cand_old, cand_keep, cand_merged, contact_out,
                   moved2, mq, fpar, ipar, fs, ist):
    """The structure contact of :func:`end_of_step_mount` (a spring-mounted structure,
    ``mq`` = MountState.q): the candidate refresh of the relative motion
    (``ConstraintSet.refresh_candidates``) and the contact update against the moving
    structure (``ConstraintSet.update``), ``contact_out`` filled. Returns the number of
    contact-state changes (``ConstraintSet.mount_changes``; 0 without candidates), which
    the explicit loop's after-contact step reads."""
    if ipar[Q_CONTACT] == 0:
        ist[I_N_CAND] = 0
    else:
        room = 0.5 * fpar[P_MARGIN] - abs(mq[0] - fs[F_U_REF])
        if not (room > 0.0 and moved2 < room * room):
            fs[F_U_REF] = mq[0]
            refresh_candidates(x, movable, segments, normals, fpar[P_MARGIN], cand, ist,
                               cand_x_ref, cstate, cand_old, cand_keep, cand_merged)
    n_cand = ist[I_N_CAND]
    if not n_cand:
        contact_out[:] = 0.0
        return 0
    return cmount.update_contacts_moving(x, v, a, f, mass, cand, n_cand, cstate, cseg,
                                         slip_sign, lam_n, segments, normals, fpar[P_MU_S],
                                         fpar[P_DEPTH], fpar[P_M_S], mq, contact_out)


@njit(cache=True)
def step_tail(step, t, x, v, mass, contact_out, x_old, peak_x, strain, iters, pushed_idx,
              edge_buf, sum_stack, sum_vals, hist, thermo, snap_steps, snap_t, snap_x, fpar, ipar,
              fs, ist, mount_on, mq, mbooks):
    """What follows the contact update (:func:`end_of_step`, :func:`end_of_step_mount`):
    the impact and stick books, the peak, the kinetic energy, the stops and the history
    row. ``mount_on``: the structure's energies (:func:`icelattice.contact.mount.energies`
    of ``mq``, ``mbooks`` with M = fpar[P_M_S], K = fpar[P_K_S]) in the stops and the row,
    its columns in the row (u, w, kinetic, spring, damping), its friction correction in the
    friction column, the largest |u|, |w| kept; without a mount ``mq``/``mbooks`` are not
    read (any float64 arrays). Then, every ``ipar[Q_THERMO_EVERY]`` steps and at the last,
    a row of the thermo table ``thermo`` (rows, N_THERMO) at ``ist[I_THERMO]``: the
    scalars the log's thermo line shows (``iters`` the solver iterations so far, the
    residual that of the last history row, as :meth:`Recorder.on_step` writes them). At
    the steps ``snap_steps`` (ascending), the snapshot ``ist[I_SNAP]``: x (m) into
    ``snap_x`` (n_snap, N, 2) and the time (s) into ``snap_t``, as :meth:`Recorder.on_step`
    takes it, so that a run returns to Python for its end and the progress bar only."""
    n_nodes = x.shape[0]
    n_pushed = pushed_idx.shape[0]
    fnorm = contact_out[0]
    ftan = contact_out[1]
    pen = contact_out[2]
    imp = contact_out[3]
    stick = contact_out[4]
    nc = contact_out[5]
    fs[F_IMPACT] += imp
    fs[F_FRIC] += stick
    if pen > fs[F_MAX_PEN]:
        fs[F_MAX_PEN] = pen
    if imp != 0.0 or stick != 0.0:
        for i in range(n_nodes):
            x_old[i, 0] = x[i, 0]
            x_old[i, 1] = x[i, 1]
    if fnorm > fs[F_PEAK]:
        fs[F_PEAK] = fnorm
        fs[F_PEAK_T] = t
        ist[I_PEAK_STEP] = step
        for i in range(n_nodes):
            peak_x[i, 0] = x[i, 0]
            peak_x[i, 1] = x[i, 1]
    # -- divergence checks: NaN, and energy the integrator created ---------------------
    ke_now = kinetic_energy(v, mass)
    fs[F_KE] = ke_now
    fs[F_FNORM] = fnorm
    mech = ke_now + strain
    dissipated = fs[F_DAMP] + fs[F_FRIC] + fs[F_FRAC] + fs[F_IMPACT]
    if mount_on:
        e_s, d_s = cmount.energies(mq, mbooks, fpar[P_M_S], fpar[P_K_S])
        mech += e_s
        dissipated += d_s
        fs[F_U_MAX] = max(fs[F_U_MAX], abs(mq[0]))
        fs[F_W_MAX] = max(fs[F_W_MAX], abs(mq[1]))
    e0 = fpar[P_E0]
    tol = fpar[P_TOL]
    floor = fpar[P_FLOOR]
    if not np.isfinite(mech) or not np.isfinite(fnorm):
        return NON_FINITE
    energy_in = e0 + max(fs[F_WORK], 0.0)
    resid = mech + dissipated - (e0 + fs[F_WORK])
    fs[F_RESID] = resid
    fs[F_E_IN] = energy_in
    fs[F_MECH] = mech
    if resid > tol * energy_in + floor:
        return RESIDUAL
    if mech > (1.0 + tol) * energy_in + floor:
        return MECHANICAL
    # -- a history row (simulate's record()) -------------------------------------------
    if step % ipar[Q_REC_EVERY] == 0 or step == ipar[Q_N_STEPS]:
        row = ist[I_ROW]
        edge = 0.0
        if n_pushed > 0:
            for q in range(n_pushed):
                edge_buf[q] = x[pushed_idx[q], 0]
            edge = (numpy_sum(edge_buf, n_pushed, sum_stack, sum_vals) / n_pushed
                    - fpar[P_X_EDGE0])
        hist[row, 0] = t
        hist[row, 1] = step
        hist[row, 2] = edge
        hist[row, 3] = fnorm
        hist[row, 4] = ftan
        hist[row, 5] = fs[F_MAX_PEN]
        hist[row, 6] = nc
        hist[row, 7] = ist[I_N_BROKEN]
        hist[row, 8] = ist[I_N_LIP]
        hist[row, 9] = ke_now
        hist[row, 10] = strain
        hist[row, 11] = fs[F_DAMP]
        if mount_on:
            hist[row, 12] = fs[F_FRIC] + mbooks[2]
        else:
            hist[row, 12] = fs[F_FRIC] + 0.0
        hist[row, 13] = fs[F_FRAC]
        hist[row, 14] = fs[F_IMPACT]
        hist[row, 15] = fs[F_WORK]
        hist[row, 16] = e0
        if mount_on:
            # EnergyBooks.row: MountState.kinetic_J, spring_J, the dashpot's book
            sk = 0.5 * fpar[P_M_S] * mq[1] ** fpar[P_POW2]
            ss = 0.5 * fpar[P_K_S] * mq[0] ** fpar[P_POW2]
            sd = mbooks[0]
            hist[row, 17] = (ke_now + strain + fs[F_DAMP] + fs[F_FRIC] + mbooks[2]
                             + fs[F_FRAC] + fs[F_IMPACT] + sk + ss + sd) - (e0 + fs[F_WORK])
            hist[row, 18] = iters
            hist[row, 19] = mq[0]
            hist[row, 20] = mq[1]
            hist[row, 21] = sk
            hist[row, 22] = ss
            hist[row, 23] = sd
        else:
            hist[row, 17] = (ke_now + strain + fs[F_DAMP] + fs[F_FRIC] + fs[F_FRAC]
                             + fs[F_IMPACT]) - (e0 + fs[F_WORK])
            hist[row, 18] = iters
            for col in range(19, hist.shape[1]):
                hist[row, col] = 0.0
        ist[I_ROW] = row + 1
    if step % ipar[Q_THERMO_EVERY] == 0 or step == ipar[Q_N_STEPS]:
        r = ist[I_THERMO]
        thermo[r, T_STEP] = step
        thermo[r, T_T] = fs[F_T]
        thermo[r, T_FNORM] = fnorm
        thermo[r, T_N_BROKEN] = ist[I_N_BROKEN]
        thermo[r, T_KE] = ke_now
        thermo[r, T_STRAIN] = fs[F_STRAIN]
        thermo[r, T_WORK] = fs[F_WORK]
        thermo[r, T_RESID] = hist[ist[I_ROW] - 1, 17]
        thermo[r, T_ITERS] = iters
        ist[I_THERMO] = r + 1
    k = ist[I_SNAP]
    if k < snap_steps.shape[0] and step == snap_steps[k]:
        snap_t[k] = fs[F_T]
        for i in range(n_nodes):
            snap_x[k, i, 0] = x[i, 0]
            snap_x[k, i, 1] = x[i, 1]
        ist[I_SNAP] = k + 1
    return REACHED


def check_node_rows(**arrays):
    """The (N, 2) float64 node arrays a compiled loop's ``run_steps`` indexes through flat
    (2N,) views (explicit and HHT) must be C-contiguous (``reshape`` to (2N,) is a view only
    then); raises a ValueError naming the first that is not."""
    for name, arr in arrays.items():
        if arr.ndim != 2 or arr.shape[1] != 2 or not arr.flags.c_contiguous:
            raise ValueError(f"the compiled loop needs {name} as a C-contiguous "
                             f"(N, 2) array, got shape {arr.shape} "
                             f"(C-contiguous: {arr.flags.c_contiguous})")


class CompiledLoop:
    """What the compiled loops' Python sides share: the parameters and scalars of a run
    (``fpar``, ``ipar``, ``fs``, ``ist``) set up from the stepper's model, the break log,
    the write-back into the model and the scalars for the log, the summary and the stops.

    ``books`` holds the run's energy books as :func:`icelattice.simulate.simulate` keeps
    them: ``acc`` (dict damp, fric, frac, impact, work; J), ``p_damp_old`` (W, HHT: the lip
    dashpots' power of the last force evaluation), ``e0`` (J), ``energy_floor`` (J), ``x_old``,
    ``reaction_old``, ``peak_x`` (N, 2), ``hist`` (rows, 24), ``row``, ``x_edge0`` (m),
    ``applied`` (N, 2), ``n_steps``, ``record_every``, ``thermo_every`` (the thermo table
    :attr:`thermo`, rows of the columns ``T_*``, the first :attr:`n_thermo` written). A
    subclass calls :meth:`_setup` and defines ``advance(stop_step) -> code``."""

    def _setup(self, integ, s, terms, books):
        m = integ.m
        sc = m.scene
        lp = m.lips
        e = m.elements.shape[0]
        self.m, self.s, self.integ = m, s, integ
        self.hist = books["hist"]
        fpar = np.zeros(N_FPAR)
        fpar[P_DT] = integ.dt
        fpar[P_MU_S] = sc.mu_structure
        fpar[P_DEPTH] = m.contact_depth
        fpar[P_MARGIN] = m.cand_margin
        fpar[P_CAND_THR] = (0.5 * m.cand_margin) ** 2
        fpar[P_LIP_FACTOR] = lp.factor
        fpar[P_LIP_SKIN] = lp.skin
        fpar[P_LIP_THR] = (0.5 * lp.skin) ** 2
        fpar[P_D_FREE] = lp.d_free
        fpar[P_K_LIP] = lp.k_lip
        fpar[P_C_LIP] = lp.c_lip
        fpar[P_MU_ICE] = lp.mu
        fpar[P_TOL] = sc.energy_tolerance
        fpar[P_FLOOR] = books["energy_floor"]
        fpar[P_E0] = books["e0"]
        fpar[P_X_EDGE0] = books["x_edge0"]
        if lp.dt != integ.dt:
            raise ValueError("the crack lips' time step differs from the stepper's")
        ipar = np.zeros(N_IPAR, dtype=np.int64)
        ipar[Q_CONTACT] = int(bool(m.contact_enabled))
        ipar[Q_LIPS] = int(bool(m.lips_enabled))
        ipar[Q_APPLIED] = int(m.f_applied is not None)
        ipar[Q_N_STEPS] = books["n_steps"]
        ipar[Q_REC_EVERY] = books["record_every"]
        ipar[Q_FULL_EVERY] = lp.full_rebuild_every
        ipar[Q_THERMO_EVERY] = books["thermo_every"]
        self.fpar, self.ipar = fpar, ipar
        self.thermo = np.zeros((books["n_steps"] // books["thermo_every"] + 2, N_THERMO))
        self.snap_steps = np.asarray(sorted(books["snap_steps"]), dtype=np.int64)
        self.snap_t = np.zeros(self.snap_steps.size)
        self.snap_x = np.zeros((self.snap_steps.size, m.n, 2))
        acc = books["acc"]
        fs = np.zeros(N_FS)
        fs[F_T] = s.t
        fs[F_DAMP], fs[F_FRIC], fs[F_FRAC] = acc["damp"], acc["fric"], acc["frac"]
        fs[F_IMPACT], fs[F_WORK] = acc["impact"], acc["work"]
        fs[F_PEAK], fs[F_PEAK_T], fs[F_MAX_PEN] = 0.0, 0.0, 0.0
        fs[F_CUTOFF] = lp.cutoff
        fs[F_STRAIN], fs[F_DAMP_W] = terms.strain_J, terms.damping_W
        fs[F_P_DAMP] = books.get("p_damp_old", terms.lip_damping_W)
        ist = np.zeros(N_IST, dtype=np.int64)
        ist[I_STEP] = 0
        ist[I_ROW] = books["row"]
        ist[I_N_CAND] = m.n_cand
        ist[I_N_BROKEN] = m.n_broken
        ist[I_N_LIP] = terms.n_lip_contacts
        ist[I_L_ACTIVE] = int(lp.active)
        ist[I_L_DIRTY] = int(lp._dirty)
        ist[I_L_PENDING] = int(lp._pending_full)
        ist[I_L_SINCE] = lp._steps_since_build
        ist[I_L_NPAIRS] = lp.n_pairs
        ist[I_L_NCAND] = lp.n_cand
        ist[I_L_BUILDS] = lp.n_builds
        ist[I_L_LOCAL] = lp.n_local_adds
        ist[I_CG_ITERS] = integ.cg_iterations
        if lp._new_nodes or lp._both_old_pairs:
            # lists left by breaks at set-up without lip forces (lips disabled): unused then
            if m.lips_enabled:
                raise RuntimeError("crack-lip additions pending at the start of the loop")
        self.fs, self.ist = fs, ist
        self.pairs, self.pair_d = lp.pairs, lp.pair_d
        self.brk_step = np.zeros(e, dtype=np.int64)
        self.brk_t = np.zeros(e)
        self.brk_e = np.zeros(e, dtype=np.int64)
        self.brk_mid = np.zeros((e, 2))
        self._n_breaks_done = 0
        self.pushed_idx = np.flatnonzero(m.pushed).astype(np.int64)

    def _setup_mount(self):
        """A spring-mounted structure's parameters and scalars (``fpar[P_M_S]``,
        ``[P_K_S]``, ``[P_C_S]``, ``[P_POW2]``, ``ipar[Q_MOUNT]``, ``fs[F_U_REF]``) from the
        model's :class:`~icelattice.contact.mount.MountState`, and the arrays a loop takes,
        ``(q, books, segments0)``, shared; with a rigid structure placeholder arrays of the
        same types, which the loops do not read."""
        ms = self.m.mount
        if ms is None:
            return np.zeros(5), np.zeros(4), np.zeros((0, 2, 2))
        fpar = self.fpar
        self.ipar[Q_MOUNT] = 1
        fpar[P_M_S], fpar[P_K_S], fpar[P_C_S] = ms.mass_kg, ms.stiffness_N_m, ms.damping_N_s_m
        fpar[P_POW2] = 2.0
        self.fs[F_U_REF] = ms.u_ref
        return ms.q, ms.books, ms.segments0

    def write_back(self):
        """The loop's scalars and lip list into the state, the model, its LipContacts,
        a spring-mounted structure's candidate reference u, the stepper's iteration count
        and the model's break list (``Model.breaks``: one entry for the call's breaks, with
        the step and time of each)."""
        m, lp, fs, ist = self.m, self.m.lips, self.fs, self.ist
        self.s.t = float(fs[F_T])
        m.n_cand = int(ist[I_N_CAND])
        if m.mount is not None:
            m.mount.u_ref = float(fs[F_U_REF])
        lp.pairs, lp.pair_d = self.pairs, self.pair_d
        lp.cutoff = float(fs[F_CUTOFF])
        lp.active = bool(ist[I_L_ACTIVE])
        lp._dirty = bool(ist[I_L_DIRTY])
        lp._pending_full = bool(ist[I_L_PENDING])
        lp._steps_since_build = int(ist[I_L_SINCE])
        lp.n_pairs = int(ist[I_L_NPAIRS])
        lp.n_cand = int(ist[I_L_NCAND])
        lp.n_builds = int(ist[I_L_BUILDS])
        lp.n_local_adds = int(ist[I_L_LOCAL])
        self.integ.cg_iterations = int(ist[I_CG_ITERS])
        n_done, n_now = self._n_breaks_done, int(ist[I_N_BREAKS])
        if n_now > n_done:  # not grouped by step: 1-2 us of Python a group on cold caches
            new = slice(n_done, n_now)
            m.breaks.append((self.brk_step[new].copy(), self.brk_t[new].copy(),
                             self.brk_e[new].copy(), self.brk_mid[new].copy()))
        self._n_breaks_done = n_now

    # -- the loop's scalars, for the log, the summary and the stops --------------------
    @property
    def step(self) -> int:
        return int(self.ist[I_STEP])

    @property
    def row(self) -> int:
        return int(self.ist[I_ROW])

    @property
    def n_thermo(self) -> int:
        """Rows of :attr:`thermo` written so far."""
        return int(self.ist[I_THERMO])

    @property
    def n_snapshots(self) -> int:
        """Snapshots taken so far: rows of :attr:`snap_steps`, :attr:`snap_t`,
        :attr:`snap_x`."""
        return int(self.ist[I_SNAP])

    @property
    def n_broken(self) -> int:
        return int(self.ist[I_N_BROKEN])

    @property
    def iterations(self) -> int:
        """Solver iterations so far (CG; 0 for the explicit loop), as the thermo table's
        ``iters`` and the history's ``solver_iterations``."""
        return int(self.ist[I_CG_ITERS])

    def value(self, name: str) -> float:
        """A float scalar of the loop: t, fnorm, ke, strain, work, resid, energy_in, mech,
        peak, peak_t, max_pen, damp, fric, frac, impact, cg_res."""
        return float(self.fs[FS_NAMES[name]])

    @property
    def peak_step(self) -> int:
        return int(self.ist[I_PEAK_STEP])
