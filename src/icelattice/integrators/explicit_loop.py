"""The compiled time loop of the explicit integrator (rigid or spring-mounted structure).

:func:`run_steps` advances a run by many velocity-Verlet steps inside numba and returns
to Python only when Python must act: the progress bar's tick (a step budget per call),
the end of the run or a divergence (the thermo log's rows and the snapshots are written
into buffers inside, and read after the call). Inside the loop, in
the order of the Python loop of :func:`icelattice.simulate.simulate` (which stays the
reference: same operations, same order, so the same bits):

- the Verlet kicks and drift (:class:`~icelattice.integrators.explicit.Explicit.step`),
  the constraints of the contact sets, the lagged structure friction;
- the element forces with the failure rule (:func:`icelattice.forces.element_forces`),
  the break log, the broken elements' closing force;
- the crack lips: candidate updates of new breaks, the Verlet-list maintenance (full
  rebuilds, local additions of new candidates) and the lip forces, with the
  kernels of :mod:`icelattice.contact.lips`;
- the energy books (:func:`~icelattice.integrators.kernels.step_books`, damping,
  fracture, impact, friction), the structure's candidate refresh and contact update
  (:mod:`icelattice.contact.structure`), the peak tracking, the energy-residual and NaN
  stops, the history rows.

A spring-mounted structure (:mod:`icelattice.contact.mount`, ``ipar[Q_MOUNT]``) adds, in
the order of ``Explicit._step_spring``, ``Explicit.after_contact`` and the Python loop: the
structure's drift with its segments (:func:`~icelattice.contact.mount.verlet_drift`);
:func:`close_step_mount` in place of the fused closing pass (the rest of the force, the
friction applied, the structure and its contact nodes as one body,
:func:`~icelattice.contact.mount.body_accel`, loaded by the structure friction's x-sum,
the half-kicks, :func:`~icelattice.contact.mount.verlet_close`, the step's books); and
:func:`end_of_step_mount_explicit`: the candidate refresh relative to the structure and
the contact update against it (:func:`~icelattice.integrators.loop_parts.mount_contacts`,
shared with the HHT loop), the candidates' accelerations and the body's A again when the
contact sets changed (:func:`~icelattice.contact.mount.body_accel_after_contact`), then
the books, stops and history row with the structure's energies and columns
(:func:`~icelattice.integrators.loop_parts.step_tail`). ``Explicit.init`` (the structure's
A_0) stays at set-up, in Python.

The pieces that do not depend on the integrator (the break log and the lip candidates,
the lip-list upkeep, the structure contact and candidate refresh, the stops and the
history row) are :mod:`icelattice.integrators.loop_parts`' kernels, shared with the HHT
loop (:mod:`icelattice.integrators.hht_loop`).

With a rigid structure, the node-wise work of a step streams only what every row needs,
in two dense, branch-free passes over flat (2N,) views of the (N, 2) arrays (row i at 2i,
2i + 1: the row length 2 is then known to the compiler, where an (N, 2) array's is a
run-time value, a stride to load and add per array and node): the kick and drift; the
closing half-kick of a free node, a = f/m (:func:`free_half_kick`, numpy's error model so
that its divisions vectorise), with x_old = x and the count of rows that moved margin/2
from the candidates' reference (``end_of_step`` compares the largest displacement with
that threshold and nothing else). What only some rows need is done over those rows, in
small loops that redo the dense code's expressions for them (so the same bits):

- the friction books (``f_fric``, ``friction_state``, ``friction_applied``: their resets,
  the structure friction added into f, the friction applied over the step, its energy)
  over the friction rows ``rows[:nr]`` (ascending, ``rmark`` set there). Invariant: outside
  them the three arrays hold zero, which the dense passes would leave there. The list is
  rebuilt from the arrays at every call (:func:`friction_rows`); a row joins in the step it
  becomes a source, before its value is read (a structure-contact candidate with friction
  on; a node of the lip list when the list changed, counted by its builds and local
  additions, with lip friction on: all pairs after a rebuild, the appended ones after local
  additions); rows do not leave within a call, so a candidate
  dropped or a lip pair gone keeps its row until its books are zero and the call ends;
- the constraint types: reset to ``ctype_base`` over the candidates the step before
  constrained (all rows in a call's first step), and the constrained half-kick over the
  pushed nodes and the candidates (the only rows whose type is not UNCONSTRAINED);
- the applied forces over their non-zero rows, the work of the pushed edge and the
  applied forces over those rows in node order (``wrows``);
- the broken elements' closing force over their nodes, once each (``bstamp``).

Every sum (friction, work) runs in node order over the rows that can be non-zero: the
rows left out add +-0.0, which changes no finite sum (a row's displacement is finite while
the run goes on: the kinetic-energy stop catches a non-finite velocity first). The forces
the dense passes no longer add into a row there are zeros, and f + 0.0 is f: the force
sums start from +0.0 and only add, so f is never -0.0 (the one value + 0.0 changes). The
kinetic energy is its own pass (after the contact update). A spring-mounted structure
keeps dense passes (the kick with the resets, :func:`close_step_mount`).

State is plain arrays; the scalars that live across calls are two small arrays,
``fs`` (float64) and ``ist`` (int64), indexed by the constants of
:mod:`~icelattice.integrators.loop_parts`. Nothing is
allocated per step: buffers are sized once (the break log has a row per element, as
an element breaks at most once). Two rare events allocate inside the loop: a full
crack-lip rebuild (the cell list of :func:`icelattice.contact.lips.build_pairs`) and a
lip list that outgrows its capacity (doubled in place, as
:meth:`icelattice.contact.lips.LipContacts._grow` does; the new arrays are returned).

:class:`ExplicitLoop` sets the arrays up from a :class:`~icelattice.model.Model` and
writes the state back into it (and its :class:`~icelattice.contact.lips.LipContacts`)
after every call.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..constants import FULLY_FIXED
from ..contact import lips as cl
from ..contact import mount as cmount
from ..contact import structure as cs
from ..element_slots import element_forces_slots, sync_weights
from ..forces import element_forces
from .kernels import (add_friction_and_applied, add_into, axpby, constrained_accel,
                      explicit_accel, max_displacement2, step_books)

from .loop_parts import (  # noqa: F401  (the codes and the state layout, shared)
    CG_FAILED, F_CUTOFF, F_DAMP, F_DAMP_W, F_E_IN, F_FNORM, F_FRAC, F_FRIC, F_IMPACT, F_KE,
    F_MAX_PEN, F_MECH, F_PEAK, F_PEAK_T, F_RESID, F_STRAIN, F_T, F_WORK, FS_NAMES,
    I_L_ACTIVE, I_L_BUILDS, I_L_DIRTY, I_L_LOCAL, I_L_NCAND, I_L_NPAIRS, I_L_PENDING,
    I_L_SINCE, I_N_BREAKS, I_N_BROKEN, I_N_CAND, I_N_LIP, I_PEAK_STEP, I_ROW, I_STEP,
    MECHANICAL, N_FPAR, N_FS, N_IPAR, N_IST, NON_FINITE, P_C_LIP, P_C_S, P_CAND_THR,
    P_D_FREE, P_DEPTH, P_DT, P_E0, P_FLOOR, P_HALF_DT, P_K_LIP, P_K_S, P_LIP_FACTOR,
    P_LIP_SKIN, P_LIP_THR, P_M_S, P_MARGIN, P_MU_ICE, P_MU_S, P_TOL, P_X_EDGE0, Q_APPLIED,
    Q_CONTACT, Q_FULL_EVERY, Q_LIPS, Q_MOUNT, Q_N_STEPS, Q_REC_EVERY, REACHED, RESIDUAL,
    check_node_rows, end_of_step, log_breaks, CompiledLoop, maintain_lips, mark_lip_rows,
    marked_rows, merge_rows, mount_contacts, nonzero_rows, numpy_sum, reset_constraint_types,
    step_tail)


@njit(cache=True)
def run_steps(stop_step,
              x, v, a, f, vh,
              mass, elements, k, c, l0, dl_lim, alive, break_flags,
              slot_dirs, slot_el, slot_k, slot_c, slot_l0, slot_lim, slot_w, slot_f0, slot_f1,
              slot_dl,
              pushed, movable, pushed_idx, edge_buf, sum_stack, sum_vals, ctype, ctype_base,
              cnorm,
              segments, normals, cstate, cseg, slip_sign, lam_n, cand, cand_x_ref,
              cand_old, cand_keep, cand_merged, contact_out,
              f_fric, f_broken, friction_state, friction_applied, f_applied,
              is_cand, lcand, lx_ref, contact_len, adj_ptr, adj, pairs, pair_d, known, is_new,
              new_nodes, both_a, both_b, brk_idx,
              rmark, rows, app_rows, wrows, ct_prev, bstamp, lean_n,
              x_old, reaction_old, peak_x, hist, thermo, snap_steps, snap_t, snap_x, brk_step,
              brk_t, brk_e, brk_mid,
              fpar, ipar, fs, ist, mq, mbooks, segments0):
    """Advance the run from step ``ist[I_STEP]`` to ``stop_step`` (or a divergence).

    Arrays as in :class:`~icelattice.model.Model`, :class:`~icelattice.model.State` and
    :class:`~icelattice.contact.lips.LipContacts`; ``slot_*`` the element slots
    (:meth:`icelattice.forcefield.Bonds.slot_args`: the element pass runs over them,
    :func:`~icelattice.element_slots.element_forces_slots`, unless ``slot_dirs`` is empty;
    their weights are synced from ``alive`` at every call); scratch buffers ``cand_old``,
    ``cand_keep``, ``cand_merged`` (N,) int64, ``new_nodes`` (N,) int64, ``both_a``,
    ``both_b``, ``brk_idx`` (E,) int64, ``edge_buf`` (n_pushed,), ``sum_stack``,
    ``sum_vals`` (see :func:`numpy_sum`); the lean passes' row lists (a rigid structure,
    rebuilt at every call: :func:`friction_rows`): ``rmark`` (N,) uint8, ``rows``,
    ``app_rows``, ``wrows``, ``ct_prev``, ``bstamp`` (N,) int64 (``bstamp`` filled with
    -1), ``lean_n`` (2,) int64 out (the friction rows and the constrained candidates at
    the end of the last step: what the tests of the lists read); the history ``hist``
    (rows, 24), the thermo table ``thermo`` (rows, N_THERMO) and the break log ``brk_*``
    (E rows) filled from ``ist[I_ROW]``, ``ist[I_THERMO]``, ``ist[I_N_BREAKS]`` on; with
    ``ipar[Q_MOUNT]`` a spring-mounted structure
    (:class:`~icelattice.contact.mount.MountState`'s ``q``, ``books``, ``segments0``; not
    read otherwise). Returns ``(code, pairs, pair_d)``: one of the codes above, and the lip
    list (new arrays if it grew).
    """
    dt = fpar[P_DT]
    half_dt = fpar[P_HALF_DT]
    mu_s = fpar[P_MU_S]
    contact_on = ipar[Q_CONTACT] != 0
    lips_on = ipar[Q_LIPS] != 0
    has_applied = ipar[Q_APPLIED] != 0
    mount_on = ipar[Q_MOUNT] != 0
    n_steps = ipar[Q_N_STEPS]
    rec_every = ipar[Q_REC_EVERY]
    n_nodes = x.shape[0]
    n_pushed = pushed_idx.shape[0]
    step = ist[I_STEP]
    # the element pass over direction-major slots (element_slots) where the sheet has them;
    # their weights follow alive, which Python may have changed since the last call
    n_slot_dirs = slot_dirs.shape[0]
    if n_slot_dirs != 0:
        sync_weights(alive, slot_el, slot_w)
    # flat (2N,) views of the (N, 2) node arrays for the node passes: row i is [2i, 2i + 1]
    # (an (N, 2) array's row length is a run-time value to the compiler, and ~15 of them
    # in one loop cost a stride per array per node)
    nn = 2 * n_nodes
    xf = x.reshape(nn)
    vf = v.reshape(nn)
    af = a.reshape(nn)
    ff = f.reshape(nn)
    vhf = vh.reshape(nn)
    cnormf = cnorm.reshape(nn)
    crefx = cand_x_ref.reshape(nn)
    ffricf = f_fric.reshape(nn)
    fbf = f_broken.reshape(nn)
    fstf = friction_state.reshape(nn)
    fapf = friction_applied.reshape(nn)
    fappf = f_applied.reshape(nn)
    xoldf = x_old.reshape(nn)
    roldf = reaction_old.reshape(nn)
    # -- the lean passes' row lists (rigid structure), rebuilt at every call -------------
    # rows[:nr] (ascending, rmark 1 there): every row where f_fric, friction_state or
    # friction_applied may be non-zero; outside them all three hold +0.0 (the dense passes
    # would leave them so). Built here from the arrays; a row joins when it becomes a
    # source (a structure-contact candidate with friction on, a node of the lip list with
    # lip friction on) in the step it first gets a value, before the value is read; rows
    # do not leave within a call
    nr = 0
    n_app = 0
    n_work = 0
    if not mount_on:
        nr = friction_rows(ffricf, fstf, fapf, rmark, rows)
        if has_applied:
            n_app = nonzero_rows(fappf, app_rows)
        n_work = merge_rows(pushed_idx, n_pushed, app_rows, n_app, wrows)
    # the candidates whose constraint type was set in the step before (ctype differs from
    # ctype_base only there and at the pushed nodes, whose base is FULLY_FIXED); -1: reset
    # all rows, as the first step of a call does
    ct_n = -1
    # the lip list (builds, local additions, pairs) when its nodes were last marked
    lip_keys = np.array([-1, -1, 0])
    lip_src = lips_on and fpar[P_MU_ICE] > 0.0  # lip_forces writes friction_state then
    while step < stop_step:
        step += 1
        ist[I_STEP] = step
        n_cand = ist[I_N_CAND]
        # -- Explicit.step: constraints of the contact sets, kick, drift --------------
        # constraint types reset, v_{n+1/2}, x_{n+1}; the friction of x_n becomes its half
        # of this step's applied friction; the friction forces are re-evaluated below
        if mount_on:
            # one pass over the nodes (each row's operations as in the separate kernels)
            for i in range(n_nodes):
                ctype[i] = ctype_base[i]
                p = 2 * i
                q = p + 1
                vh0 = 1.0 * vf[p] + half_dt * af[p]
                vh1 = 1.0 * vf[q] + half_dt * af[q]
                vhf[p] = vh0
                vhf[q] = vh1
                xf[p] = 1.0 * xf[p] + dt * vh0
                xf[q] = 1.0 * xf[q] + dt * vh1
                ffricf[p] = 0.0
                ffricf[q] = 0.0
                fapf[p] = fstf[p]
                fapf[q] = fstf[q]
                fstf[p] = 0.0
                fstf[q] = 0.0
        else:
            # the dense pass: kick and drift only (branch-free, over the flat views)
            for p in range(nn):
                w = 1.0 * vf[p] + half_dt * af[p]
                vhf[p] = w
                xf[p] = 1.0 * xf[p] + dt * w
            # the resets, over the rows that can differ from their reset value
            reset_constraint_types(ctype, ctype_base, ct_prev, ct_n)
            for q in range(nr):
                p = 2 * rows[q]
                ffricf[p] = 0.0
                ffricf[p + 1] = 0.0
                fapf[p] = fstf[p]
                fapf[p + 1] = fstf[p + 1]
                fstf[p] = 0.0
                fstf[p + 1] = 0.0
        ct_n = 0
        if n_cand:
            cs.constraint_arrays(cand, n_cand, cstate, cseg, normals, ctype, cnorm)
            for q in range(n_pushed):
                ctype[pushed_idx[q]] = FULLY_FIXED
            for q in range(n_cand):
                ct_prev[q] = cand[q]
            ct_n = n_cand
        if mount_on:  # the structure's drift, its segments moved (Explicit._step_spring)
            cmount.verlet_drift(mq, dt, segments, segments0)
        t = fs[F_T] + dt
        fs[F_T] = t
        # structure friction of x_n (lagged multipliers)
        if n_cand and mu_s > 0.0:
            cs.friction_forces(cand, n_cand, cstate, cseg, normals, slip_sign, lam_n, mu_s,
                               f_fric)
        # -- Model.total_force at (x_{n+1}, v_{n+1/2}) --------------------------------
        if n_slot_dirs:
            se, dp, fe, nb = element_forces_slots(x, vh, slot_dirs, slot_el, slot_k, slot_c,
                                                  slot_l0, slot_lim, slot_w, slot_f0,
                                                  slot_f1, slot_dl, alive, f, break_flags)
        else:
            se, dp, fe, nb = element_forces(x, vh, elements, k, c, l0, dl_lim, alive, f,
                                            break_flags)
        strain = se
        damping_w = dp
        has_broken = False
        n_fresh = 0
        n_both = 0
        if nb:
            # the break log and the lip candidates (LipContacts.add_broken)
            n_fresh, n_both = log_breaks(step, t, x, vh, elements, k, c, l0, break_flags,
                                         brk_idx, contact_len, is_cand, new_nodes, both_a,
                                         both_b, f_broken, brk_step, brk_t, brk_e, brk_mid,
                                         nb, fpar, fs, ist)
            has_broken = True
        if lips_on:
            pot = 0.0
            ldp = 0.0
            nact = 0
            if ist[I_L_ACTIVE]:
                pairs, pair_d = maintain_lips(x, n_fresh, n_both, elements, alive, is_cand,
                                              lcand, lx_ref, contact_len, adj_ptr, adj, pairs,
                                              pair_d, known, is_new, new_nodes, both_a,
                                              both_b, fpar, ipar, fs, ist)
                pot, ldp, lfp, nact = cl.lip_forces(
                    x, vh, pairs, pair_d, ist[I_L_NPAIRS], fpar[P_K_LIP], fpar[P_C_LIP],
                    fpar[P_MU_ICE], mass, dt, f, friction_state)
            strain += pot
            damping_w += ldp
            ist[I_N_LIP] = nact
        fs[F_STRAIN] = strain
        fs[F_DAMP_W] = damping_w
        fric_on = n_cand != 0 and mu_s > 0.0
        work = 0.0
        fric = 0.0
        moved2 = 0.0
        if not mount_on:
            # -- the rest of the force (structure friction, applied forces) at the rows
            # that have it, in the order of ForceField.forces; new friction rows join
            dirty = False
            if fric_on:
                for q in range(n_cand):
                    i = cand[q]
                    p = 2 * i
                    q0 = ffricf[p]
                    q1 = ffricf[p + 1]
                    ff[p] = ff[p] + q0
                    ff[p + 1] = ff[p + 1] + q1
                    fstf[p] = fstf[p] + q0
                    fstf[p + 1] = fstf[p + 1] + q1
                    if not rmark[i]:
                        rmark[i] = 1
                        dirty = True
            if lip_src and ist[I_L_ACTIVE] and mark_lip_rows(pairs, ist, rmark, lip_keys):
                dirty = True
            if dirty:
                nr = marked_rows(rmark, rows)
            for q in range(n_app):
                p = 2 * app_rows[q]
                ff[p] = ff[p] + fappf[p]
                ff[p + 1] = ff[p + 1] + fappf[p + 1]
            # -- the energy books of the step (kernels.step_books: the same expressions
            # and, over the rows that can be non-zero, the same node order), before the
            # pass below moves x_old; in the same loop over the friction rows, the
            # friction applied over the step (the mean of x_n's and x_{n+1}'s) that the
            # books read (one pass over the rows, not two: when the lip lists make most
            # nodes friction rows, as in crushing, each pass is a stream of them all)
            for q in range(nr):
                p = 2 * rows[q]
                fa0 = 0.5 * fapf[p] + 0.5 * fstf[p]
                fa1 = 0.5 * fapf[p + 1] + 0.5 * fstf[p + 1]
                fapf[p] = fa0
                fapf[p + 1] = fa1
                d0 = xf[p] - xoldf[p]
                d1 = xf[p + 1] - xoldf[p + 1]
                fric -= fa0 * d0 + fa1 * d1
            for q in range(n_work):
                i = wrows[q]
                p = 2 * i
                d0 = xf[p] - xoldf[p]
                d1 = xf[p + 1] - xoldf[p + 1]
                if pushed[i]:
                    f0 = ff[p]
                    f1 = ff[p + 1]
                    if has_broken:
                        # the row's force as the broken rows' half-kick below leaves it
                        f0 = (f0 + fbf[p]) - fbf[p]
                        f1 = (f1 + fbf[p + 1]) - fbf[p + 1]
                    r0 = -f0
                    r1 = -f1
                    if has_broken:
                        r0 -= fbf[p]
                        r1 -= fbf[p + 1]
                    work += 0.5 * ((roldf[p] + r0) * d0 + (roldf[p + 1] + r1) * d1)
                    # only the pushed rows of reaction_old are read
                    roldf[p] = -f0
                    roldf[p + 1] = -f1
                elif has_applied:
                    work += fappf[p] * d0 + fappf[p + 1] * d1
            # -- the closing half-kick (kernels.explicit_accel, axpby): the dense pass for
            # a free node, a = f / m, with x_old = x and the count of rows that moved
            # margin/2 from the candidates' reference ...
            n_moved = free_half_kick(ff, mass, vhf, half_dt, vf, af, xf, xoldf, crefx,
                                     fpar[P_CAND_THR] if contact_on else np.inf)
            # end_of_step reads moved2 only against that threshold (moved2 >= thr, the
            # largest squared displacement): any row at or past it says the same
            moved2 = fpar[P_CAND_THR] if n_moved else 0.0
            # ... redone at the constrained rows (the pushed nodes, the candidates) ...
            for q in range(n_pushed + n_cand):
                i = pushed_idx[q] if q < n_pushed else cand[q - n_pushed]
                p = 2 * i
                a0, a1 = constrained_accel(ff[p], ff[p + 1], mass[i], ctype[i], cnormf[p],
                                           cnormf[p + 1])
                af[p] = a0
                af[p + 1] = a1
                vf[p] = 1.0 * vhf[p] + half_dt * a0
                vf[p + 1] = 1.0 * vhf[p + 1] + half_dt * a1
            # ... and at the nodes of the elements that broke at x_{n+1} (f_broken is zero
            # elsewhere): they still act in the kick, then the accelerations are redone
            # without them; once per node (the row's force is rewritten, f = (f + fb) - fb)
            if has_broken:
                for q in range(2 * nb):
                    i = elements[brk_idx[q >> 1], q & 1]
                    if bstamp[i] == step:
                        continue
                    bstamp[i] = step
                    p = 2 * i
                    mi = mass[i]
                    ct = ctype[i]
                    n0 = cnormf[p]
                    n1 = cnormf[p + 1]
                    fb0 = fbf[p]
                    fb1 = fbf[p + 1]
                    g0 = ff[p] + fb0
                    g1 = ff[p + 1] + fb1
                    a0, a1 = constrained_accel(g0, g1, mi, ct, n0, n1)
                    vf[p] = 1.0 * vhf[p] + half_dt * a0
                    vf[p + 1] = 1.0 * vhf[p + 1] + half_dt * a1
                    f0 = g0 - fb0
                    f1 = g1 - fb1
                    if fb0 != 0.0 or fb1 != 0.0:
                        a0, a1 = constrained_accel(f0, f1, mi, ct, n0, n1)
                    af[p] = a0
                    af[p + 1] = a1
                    ff[p] = f0
                    ff[p + 1] = f1
            lean_n[0] = nr
            lean_n[1] = ct_n
        if mount_on:
            work, fric = close_step_mount(x, vh, v, a, f, mass, ctype, cnorm, cand, n_cand,
                                          cstate, cseg, normals, f_fric, f_broken, has_broken,
                                          friction_state, friction_applied, f_applied,
                                          has_applied, x_old, reaction_old, pushed, mq, mbooks,
                                          fpar)
            moved2 = max_displacement2(x, cand_x_ref) if contact_on else 0.0
        # -- energy books of the step ---------------------------------------------------
        fs[F_DAMP] += damping_w * dt
        fs[F_FRAC] += fe
        fs[F_WORK] += work
        fs[F_FRIC] += fric
        # -- structure contact, peak, stops, history row ---------------------------------
        if mount_on:
            code = end_of_step_mount_explicit(
                step, t, x, v, a, f, mass, movable, segments, normals, cstate, cseg,
                slip_sign, lam_n, cand, cand_x_ref, cand_old, cand_keep, cand_merged,
                contact_out, x_old, peak_x, moved2, strain, f_fric, pushed_idx, edge_buf,
                sum_stack, sum_vals, hist, thermo, snap_steps, snap_t, snap_x, mq, mbooks, fpar,
                ipar, fs, ist)
        else:
            code = end_of_step(step, t, x, v, a, f, mass, movable, segments, normals, cstate,
                               cseg, slip_sign, lam_n, cand, cand_x_ref, cand_old, cand_keep,
                               cand_merged, contact_out, x_old, peak_x, moved2, strain, 0.0,
                               pushed_idx, edge_buf, sum_stack, sum_vals, hist, thermo,
                               snap_steps, snap_t, snap_x, fpar, ipar, fs, ist)
        if code != REACHED:
            return code, pairs, pair_d
    return REACHED, pairs, pair_d


@njit(cache=True, error_model="numpy")
def free_half_kick(ff, mass, vhf, half_dt, vf, af, xf, xoldf, crefx, thr):
    """The closing half-kick of a free node, every row: ``a = f / m``, ``v = v_{n+1/2} +
    dt/2 a`` (:func:`~icelattice.integrators.kernels.constrained_accel` and ``axpby`` of an
    unconstrained row: the same expressions, so the same bits); and ``x_old = x``. Flat
    (2N,) views, ``mass`` (N,) kg. Returns the number of rows of x at a squared distance
    >= ``thr`` (m^2) from ``crefx`` (``inf``: none). numpy's error model: a float division
    without numba's zero-divisor check (the masses are positive), which lets LLVM
    vectorise the loop (the divisions of 4 rows' components at once: ~2x fewer cycles on
    this division-bound pass; a count vectorises where a running maximum would not)."""
    n_moved = 0
    for i in range(mass.shape[0]):
        mi = mass[i]
        p = 2 * i
        a0 = ff[p] / mi
        a1 = ff[p + 1] / mi
        af[p] = a0
        af[p + 1] = a1
        vf[p] = 1.0 * vhf[p] + half_dt * a0
        vf[p + 1] = 1.0 * vhf[p + 1] + half_dt * a1
        x0 = xf[p]
        x1 = xf[p + 1]
        xoldf[p] = x0
        xoldf[p + 1] = x1
        dx = x0 - crefx[p]
        dy = x1 - crefx[p + 1]
        n_moved += (dx * dx + dy * dy) >= thr
    return n_moved


@njit(cache=True)
def friction_rows(ffricf, fstf, fapf, rmark, rows):
    """The rows where any of the friction books ``f_fric``, ``friction_state``,
    ``friction_applied`` (flat (2N,) views) is non-zero: ``rmark`` (N,) uint8 set to 1
    there and 0 elsewhere, their indices ascending into ``rows`` (N,) int64; returns their
    number. Once per call of :func:`run_steps` (a dense scan of three arrays)."""
    n = rmark.shape[0]
    for i in range(n):
        p = 2 * i
        rmark[i] = (ffricf[p] != 0.0 or ffricf[p + 1] != 0.0 or fstf[p] != 0.0
                    or fstf[p + 1] != 0.0 or fapf[p] != 0.0 or fapf[p + 1] != 0.0)
    return marked_rows(rmark, rows)


@njit(cache=True)
def close_step_mount(x, vh, v, a, f, mass, ctype, cnorm, cand, n_cand, cstate, cseg, normals,
                     f_fric, f_broken, has_broken, friction_state, friction_applied, f_applied,
                     has_applied, x_old, reaction_old, pushed, mq, mbooks, fpar):
    """The explicit step with a spring-mounted structure after the element and lip forces
    at (x_{n+1}, v_{n+1/2}), as :meth:`Explicit._step_spring
    <icelattice.integrators.explicit.Explicit._step_spring>` and ``EnergyBooks.on_step``
    do it (the same kernels in the same order): the rest of the force (the lagged structure
    friction ``f_fric``, the applied forces), the friction applied over the step, the
    accelerations of the structure and its contact nodes as one body
    (:func:`icelattice.contact.mount.body_accel`, loaded by the friction's x-sum), the
    closing half-kick and the structure's (:func:`~icelattice.contact.mount.verlet_close`:
    w, its dashpot and friction books). Elements that broke at x_{n+1} act in the kick; the
    accelerations are then redone without them. ``n_cand`` the candidates of the step's
    constraints; ``mq``, ``mbooks`` MountState.q, books; M, K, C in ``fpar``. Returns the
    step's (work J, friction J) of :func:`~icelattice.integrators.kernels.step_books`
    (``x_old``, ``reaction_old`` updated)."""
    dt = fpar[P_DT]
    mu_s = fpar[P_MU_S]
    m_s = fpar[P_M_S]
    k_s = fpar[P_K_S]
    c_s = fpar[P_C_S]
    # ForceField.forces' last parts: StructureFriction.forces, AppliedForces.forces
    add_friction_and_applied(f, friction_state, f_fric, f_applied, n_cand != 0 and mu_s > 0.0,
                             has_applied)
    axpby(0.5, friction_applied, 0.5, friction_state, friction_applied)
    # StructureFriction.x_component
    fx = 0.0
    if n_cand and mu_s != 0.0:
        fx = cmount.friction_x(cand, n_cand, cstate, f_fric)
    if has_broken:
        add_into(f, f_broken)
    explicit_accel(f, mass, ctype, cnorm, a)
    cmount.body_accel(f, mass, cand, n_cand, cstate, cseg, normals, fx, m_s, k_s, c_s, mq, a)
    axpby(1.0, vh, fpar[P_HALF_DT], a, v)
    cmount.verlet_close(mq, mbooks, c_s, dt, fx)
    if has_broken:
        for i in range(x.shape[0]):
            f[i, 0] -= f_broken[i, 0]
            f[i, 1] -= f_broken[i, 1]
        explicit_accel(f, mass, ctype, cnorm, a)
        cmount.body_accel(f, mass, cand, n_cand, cstate, cseg, normals, fx, m_s, k_s, c_s,
                          mq, a)
    return step_books(x, x_old, f, reaction_old, pushed, friction_applied, f_broken,
                      has_broken, f_applied, has_applied)


@njit(cache=True)
def end_of_step_mount_explicit(step, t, x, v, a, f, mass, movable, segments, normals, cstate,
                               cseg, slip_sign, lam_n, cand, cand_x_ref, cand_old, cand_keep,
                               cand_merged, contact_out, x_old, peak_x, moved2, strain, f_fric,
                               pushed_idx, edge_buf, sum_stack, sum_vals, hist, thermo,
                               snap_steps, snap_t, snap_x, mq, mbooks, fpar, ipar, fs, ist):
    """The end of an explicit step with a spring-mounted structure: the candidate refresh
    and the contact update against the moving structure
    (:func:`~icelattice.integrators.loop_parts.mount_contacts`, as in the HHT loop's
    ``end_of_step_mount``); if the contact sets changed, the candidates' accelerations and
    the body's A of the new sets (``Explicit.after_contact``:
    :func:`icelattice.contact.mount.body_accel_after_contact`); then the books, the stops
    and the history row with the structure's energies and columns
    (:func:`~icelattice.integrators.loop_parts.step_tail`, no solver iterations).
    Returns REACHED, NON_FINITE, RESIDUAL or MECHANICAL."""
    changes = mount_contacts(x, v, a, f, mass, movable, segments, normals, cstate, cseg,
                             slip_sign, lam_n, cand, cand_x_ref, cand_old, cand_keep,
                             cand_merged, contact_out, moved2, mq, fpar, ipar, fs, ist)
    if changes:
        cmount.body_accel_after_contact(f, mass, cand, ist[I_N_CAND], cstate, cseg, normals,
                                        f_fric, fpar[P_MU_S], fpar[P_M_S], fpar[P_K_S],
                                        fpar[P_C_S], mq, a)
    return step_tail(step, t, x, v, mass, contact_out, x_old, peak_x, strain, 0.0, pushed_idx,
                     edge_buf, sum_stack, sum_vals, hist, thermo, snap_steps, snap_t, snap_x,
                     fpar, ipar, fs, ist, True, mq, mbooks)


class ExplicitLoop(CompiledLoop):
    """The arrays of :func:`run_steps` for one run, set up from the stepper's model.

    ``integ`` is an :class:`~icelattice.integrators.explicit.Explicit` over a model with a
    rigid or spring-mounted structure (the MountState's arrays are shared too), ``s`` the
    :class:`~icelattice.model.State` after ``integ.init`` and
    ``terms`` the :class:`~icelattice.model.ForceTerms` of that state; ``books`` as
    :class:`~icelattice.integrators.loop_parts.CompiledLoop` takes them. The arrays are
    shared, not copied: :meth:`advance` moves the state, the books and the model in
    place; its scalars are read back through the attributes of
    :class:`~icelattice.integrators.loop_parts.CompiledLoop` and :meth:`write_back`.
    """

    def __init__(self, integ, s, terms, books):
        self._setup(integ, s, terms, books)
        m, lp = self.m, self.m.lips
        n, e = m.n, m.elements.shape[0]
        self.fpar[P_HALF_DT] = 0.5 * integ.dt
        pushed_idx = self.pushed_idx
        applied = books["applied"]
        self._args = (
            s.x, s.v, s.a, s.f, integ.vh,
            m.mass, m.elements, m.k, m.c, m.l0, m.dl_lim, m.alive, m.break_flags,
            *m.forcefield.bonds.slot_args(allow_break=True),
            m.pushed, m.movable, pushed_idx, np.zeros(pushed_idx.size),
            np.zeros((64, 3), dtype=np.int64), np.zeros(64), m.ctype,
            m.ctype_base, m.cnorm,
            m.segments, m.normals, m.cstate, m.cseg, m.slip_sign, m.lam_n, m.cand,
            m.cand_x_ref, np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
            np.zeros(n, dtype=np.int64), m.contact_out,
            m.f_fric, m.f_broken, m.friction_state, integ.friction_applied, applied)
        check_node_rows(x=s.x, v=s.v, a=s.a, f=s.f, vh=integ.vh, cnorm=m.cnorm,
                        cand_x_ref=m.cand_x_ref, f_fric=m.f_fric, f_broken=m.f_broken,
                        friction_state=m.friction_state,
                        friction_applied=integ.friction_applied, f_applied=applied,
                        x_old=books["x_old"], reaction_old=books["reaction_old"])
        self._lip_args = (lp.is_cand, lp.cand, lp.x_ref, lp.contact_len, lp.adj_ptr, lp.adj)
        self._lip_args2 = (lp.known, lp.is_new, np.zeros(n, dtype=np.int64),
                           np.zeros(e, dtype=np.int64), np.zeros(e, dtype=np.int64),
                           np.zeros(e, dtype=np.int64))
        # the lean passes' row lists (run_steps rebuilds them at every call); lean_n: the
        # friction rows and constrained candidates at the end of the last step
        self.rmark = np.zeros(n, dtype=np.uint8)
        self.rows = np.zeros(n, dtype=np.int64)
        self.ct_prev = np.zeros(n, dtype=np.int64)
        self.lean_n = np.zeros(2, dtype=np.int64)
        self._lean_args = (self.rmark, self.rows, np.zeros(n, dtype=np.int64),
                           np.zeros(n, dtype=np.int64), self.ct_prev,
                           np.full(n, -1, dtype=np.int64), self.lean_n)
        self._book_args = (books["x_old"], books["reaction_old"], books["peak_x"], self.hist,
                           self.thermo, self.snap_steps, self.snap_t, self.snap_x, self.brk_step,
                           self.brk_t, self.brk_e, self.brk_mid,
                           self.fpar, self.ipar, self.fs, self.ist)
        self._mount_args = self._setup_mount()

    def advance(self, stop_step: int) -> int:
        """Run steps until ``stop_step`` is done or the run diverged; returns the code
        (REACHED, NON_FINITE, RESIDUAL, MECHANICAL) and writes the state back."""
        code, self.pairs, self.pair_d = run_steps(
            stop_step, *self._args, *self._lip_args, self.pairs, self.pair_d,
            *self._lip_args2, *self._lean_args, *self._book_args, *self._mount_args)
        self.write_back()
        return int(code)
