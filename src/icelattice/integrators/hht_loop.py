"""The compiled time loop of the HHT integrator (one solve per step, rigid or spring-mounted
structure; Newton iterations, rigid structure).

:func:`run_steps` advances a run by many HHT-alpha steps (the paper's one linear solve per
step, :class:`~icelattice.integrators.hht.HHT` with ``newton=False``; or ``hht-newton``'s
Newton iterations, ``newton=True``, below) inside numba and
returns to Python only when Python must act: the progress bar's tick, the end of the
run, a divergence or a CG that did not converge (the thermo log's rows and the snapshots
go into buffers inside). Inside the
loop, in the order of :meth:`HHT.step <icelattice.integrators.hht.HHT.step>` and of the
Python loop of :func:`icelattice.simulate.simulate` (which stays the reference: same
kernels, same order, so the same bits):

- the constraints of the contact sets, the Newmark predictors, the lagged structure
  friction, the friction applied over the step (alpha x friction at n);
- the crack lips at the predictors: the lip-list upkeep
  (:func:`~icelattice.integrators.loop_parts.maintain_lips`), their forces and their
  pair blocks in the step's matrix (:func:`icelattice.contact.lips.lip_forces_implicit`),
  the pushing pairs in the preconditioner's order (:func:`icelattice.linsolve.pair_order`);
- the right-hand side and the warm start (:func:`~icelattice.integrators.kernels.hht_rhs`),
  the projected PCG (:func:`icelattice.linsolve.pcg` / :func:`~icelattice.linsolve.pcg_pairs`
  with the pairs' diagonal share), the Newmark correction, the lip friction the step
  applied at the new velocities;
- the exact forces at the new state with the failure rule and the next step's matrix and
  linearised force (:func:`icelattice.forces.element_forces_assemble`), the break log
  (:func:`~icelattice.integrators.loop_parts.log_breaks`), the lips at the new state, the
  broken elements' correction of a_{n+1} and of the linearised force, done where it can
  change something (:func:`correct_broken`, :func:`project_rows`,
  :func:`icelattice.forces.predicted_forces_local`: the broken elements' nodes, the
  constrained rows, g around the changed nodes; HHT.step calls the same g kernel);
- the energy books (the element dashpots' work of the step from the exact evaluation, the
  lip dashpots' by the trapezoid; :func:`~icelattice.integrators.kernels.step_books`)
  and :func:`~icelattice.integrators.loop_parts.end_of_step` (structure contact and
  candidates, peak, stops, history row with the CG iterations so far);
- if that contact update moved a node back onto the structure or stopped one (penetration
  > 0 or a stick loss in ``contact_out``; one-solve only), the next step's matrix and
  linearised force redone about the state it left, around the candidates
  (:func:`icelattice.forces.reassemble_local`, as ``HHT.after_contact``).

A spring-mounted structure (:mod:`icelattice.contact.mount`, ``ipar[Q_MOUNT]``) adds, in
the order of ``HHT._solve_spring`` and the Python loop: the structure's predictors and
right-hand side (with the x-sum of the structure friction of both sides of the step), the
contact nodes' modes (:func:`~icelattice.contact.mount.body_modes`) and the bordered CG
with the structure's acceleration an unknown (:func:`~icelattice.contact.mount.pcg_bordered`,
called) in place of the PCG, the structure's Newmark update, books and segments
(:func:`~icelattice.contact.mount.translate`), the contact nodes' components of the broken
elements' correction (:func:`~icelattice.contact.mount.set_body_components`) and
:func:`~icelattice.integrators.loop_parts.end_of_step_mount` (the candidate refresh
relative to the structure, the contact update against it, its energies and columns).
``HHT._mount_init`` (the structure's A_0) stays at set-up, in Python.

``hht-newton`` (``nist[NI_ON]``, rigid structure: HHT refuses a mount) replaces the
right-hand side and the solve by a call of
:func:`~icelattice.integrators.newton_step.newton_solve` (HHT.step's Newton iterations from
a = a_n, with the consistent tangent; Newton that does not converge returns NEWTON_FAILED);
the exact forces at the new state then assemble the tangent (geometric stiffness) and no
linearised force, and the broken elements' correction has no predictor to redo. The rest
of the step is the one-solve step's.

The node-wise work between the kernel calls runs in three fused passes (predictors,
copies and resets at the start; the Newmark correction with the friction state's reset;
the friction applied, in the correction's pass when no lip pair is in the matrix) and one
for the structure friction and applied forces added to the exact forces: each row's
operations are those of the separate kernels (:mod:`icelattice.integrators.kernels`), so
the bits are the same. In the one-solve step on a rigid structure the passes are lean, as
the explicit loop's: dense and branch-free only for what every row has (the predictors,
F_n, the correction of x and v, x_old), and the friction books, the lip buffers, the
structure friction and applied forces added to f and the energy books (:func:`lean_step_books`)
over row lists that hold every row where those can be non-zero (:func:`lean_rows`,
:func:`~icelattice.integrators.loop_parts.mark_lip_rows`); the spring mount and hht-newton
keep the dense passes. Nothing is allocated per step; the rare events that allocate are those of the explicit
loop (a full lip rebuild's cell list, a lip list that outgrows its capacity), plus the
pair blocks and the pair order resized with the list (as ``LipContacts.forces_implicit``
and ``HHT._lips_at_predictor`` do). The new arrays are returned.

:class:`HhtLoop` sets the arrays up from the stepper and its model and writes the state
back after every call.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .._numba import FASTMATH
from ..constants import FULLY_FIXED, UNCONSTRAINED
from ..contact import lips as cl
from ..contact import mount as cmount
from ..contact import structure as cs
from ..forces import (bond_start_local, element_forces_assemble, predicted_forces_local,
                      reassemble_local)
from ..element_slots import sync_weights
from ..linsolve import pair_order, pcg, pcg_pairs, project_row
from ..stencil_assembly import assemble_slots, bond_start_local_slots, gather_geometry
from ..stencil_matrix import S_W, no_pattern, reassemble_local_slots
from ..stencil_pcg import pcg_stencil
from .hht import cg_failure
from .kernels import add_friction_and_applied, hht_rhs, max_displacement2, step_books
from .loop_parts import (CG_FAILED, F_A_S_PREV, F_CG_RES, F_DAMP, F_DAMP_W, F_FRAC, F_FRIC,
                         F_P_DAMP, F_STRAIN, F_T, F_U_REF, F_WORK, I_CG_ITERS, I_L_ACTIVE,
                         I_L_NPAIRS, I_N_CAND, I_N_LIP, I_N_MAT_PAIRS, I_N_PORDER, I_STEP,
                         P_A_C, P_A_K, P_ALPHA, P_BETA, P_C_LIP, P_C_S, P_CG_TOL, P_CV,
                         P_CX0, P_CX1, P_DT, P_GAMMA, P_K_LIP, P_K_S, P_M_S, P_MU_ICE,
                         P_MU_S, P_POW2, P_S_SS, Q_APPLIED, Q_CG_MAX, Q_CONTACT, Q_LIPS, Q_MOUNT,
                         NEWTON_FAILED, REACHED, CompiledLoop, check_node_rows, end_of_step,
                         end_of_step_mount, log_breaks, maintain_lips, mark_lip_rows,
                         marked_rows, merge_rows, nonzero_rows, reset_constraint_types)
from .newton_step import (N_NIST, N_NPAR, NI_ITERS, NI_MAX, NI_ON, NP_FLOOR, NP_RES,
                          NP_SCALE, NP_TOL, newton_solve)


@njit(cache=True)
def correct_broken(a, f_broken, mass, one_m_al, elements, brk_idx, nb, cand, n_cand, ctype,
                   mark, chg):
    """The broken elements' (1 - alpha) share out of a (N, 2) at their nodes (HHT.step's
    ``a -= (1 - alpha) f_broken / m`` over all rows: f_broken (N, 2) is zero off the nodes
    of the ``nb`` elements ``brk_idx[:nb]``), each node once. ``chg`` (N,) int64 gets the
    rows whose a may change in the correction (those nodes, and the contact candidates
    with a constraint: their projection and, on a mount, the structure's acceleration),
    each once; ``mark`` (N,) uint8 zeros, left so. Returns their number. (Not fastmath:
    the expression compiles as in the loop it came from.)"""
    n_ch = 0
    for q in range(nb):
        e = brk_idx[q]
        for s in range(2):
            i = elements[e, s]
            if mark[i] == 0:
                mark[i] = 1
                chg[n_ch] = i
                n_ch += 1
                a[i, 0] -= one_m_al * f_broken[i, 0] / mass[i]
                a[i, 1] -= one_m_al * f_broken[i, 1] / mass[i]
    for q in range(n_cand):
        i = cand[q]
        if ctype[i] != UNCONSTRAINED and mark[i] == 0:
            mark[i] = 1
            chg[n_ch] = i
            n_ch += 1
    for q in range(n_ch):
        mark[chg[q]] = 0
    return n_ch


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def project_rows(y, rows, n_rows, ctype, cnorm):
    """:func:`icelattice.linsolve.project` on the rows ``rows[:n_rows]`` only (each at most
    once, or a fully fixed row), the same operations (and flags): the constrained rows of
    the HHT step are the pushed nodes and the contact candidates (a few rows: the inlined
    row helper's reference counting costs nothing here)."""
    for q in range(n_rows):
        project_row(y, rows[q], ctype, cnorm)


@njit(cache=True)
def lean_rows(ffricf, fstf, fapf, flf, fflf, rmark, rows):
    """The rows where any of ``f_fric``, ``friction_state``, ``friction_applied`` and the
    lip buffers ``fl``, ``ffl`` (flat (2N,) views) is non-zero: ``rmark`` (N,) uint8 set
    to 1 there and 0 elsewhere, their indices ascending into ``rows`` (N,) int64; returns
    their number. Once per call of :func:`run_steps` (a dense scan of the five)."""
    for i in range(rmark.shape[0]):
        p = 2 * i
        q = p + 1
        rmark[i] = (ffricf[p] != 0.0 or ffricf[q] != 0.0 or fstf[p] != 0.0 or fstf[q] != 0.0
                    or fapf[p] != 0.0 or fapf[q] != 0.0 or flf[p] != 0.0 or flf[q] != 0.0
                    or fflf[p] != 0.0 or fflf[q] != 0.0)
    return marked_rows(rmark, rows)


@njit(cache=True)
def lean_step_books(xf, xoldf, ff, roldf, pushed, fapf, fbf, has_broken, fappf, has_applied,
                    rows, nr, wrows, n_work):
    """:func:`~icelattice.integrators.kernels.step_books` over flat (2N,) views, summed
    over the rows that can be non-zero, in node order: the friction over ``rows[:nr]``
    (friction_applied is +0.0 elsewhere), the reactions' and applied forces' work over
    ``wrows[:n_work]`` (the pushed nodes and the rows with an applied force); the same
    expressions, so the same bits. ``reaction_old = -f`` at the pushed rows (the only ones
    read), ``x_old = x`` at every row. Returns ``(work_J, friction_J)``."""
    fric = 0.0
    for qq in range(nr):
        p = 2 * rows[qq]
        d0 = xf[p] - xoldf[p]
        d1 = xf[p + 1] - xoldf[p + 1]
        fric -= fapf[p] * d0 + fapf[p + 1] * d1
    work = 0.0
    for qq in range(n_work):
        i = wrows[qq]
        p = 2 * i
        d0 = xf[p] - xoldf[p]
        d1 = xf[p + 1] - xoldf[p + 1]
        if pushed[i]:
            r0 = -ff[p]
            r1 = -ff[p + 1]
            if has_broken:
                r0 -= fbf[p]
                r1 -= fbf[p + 1]
            work += 0.5 * ((roldf[p] + r0) * d0 + (roldf[p + 1] + r1) * d1)
            roldf[p] = -ff[p]
            roldf[p + 1] = -ff[p + 1]
        elif has_applied:
            work += fappf[p] * d0 + fappf[p + 1] * d1
    for pp in range(xf.shape[0]):
        xoldf[pp] = xf[pp]
    return work, fric


@njit(cache=True)
def run_steps(stop_step,
              x, v, a, f, xt, vt, dx_unused, f_old, fl, ffl, b, a_prev, r, z, p, q, dinv,
              diag_w, pcount, c_x,
              mass, elements, k, c, l0, dl_lim, alive, break_flags, u, length, diag, off,
              mat_elements, g,
              pushed, movable, pushed_idx, edge_buf, sum_stack, sum_vals, ctype, ctype_base,
              cnorm,
              segments, normals, cstate, cseg, slip_sign, lam_n, cand, cand_x_ref,
              cand_old, cand_keep, cand_merged, contact_out,
              f_fric, f_broken, friction_state, friction_applied, f_applied,
              is_cand, lcand, lx_ref, contact_len, adj_ptr, adj, pairs, pair_d, pblk, pfr,
              porder, known, is_new, new_nodes, both_a, both_b, brk_idx,
              x_old, reaction_old, peak_x, hist, thermo, snap_steps, snap_t, snap_x, brk_step,
              brk_t, brk_e, brk_mid,
              fpar, ipar, fs, ist, mq, mbooks, body_idx, body_c, segments0, xs,
              no_limit, da, sq, npar, nist, ne_ptr, ne_idx, ne_mark, ne_buf, chg, bstart,
              rmark, rows, app_rows, wrows, ct_prev, lean_n,
              st_dirs, st_sbase, st_pad, st_blk, st_nod, st_vec, st_element, st_slot_of, st_sf,
              st_scr, use_stencil):
    """Advance the run from step ``ist[I_STEP]`` to ``stop_step`` (or a stop).

    Arrays as in :class:`~icelattice.model.Model`, :class:`~icelattice.model.State`,
    :class:`~icelattice.integrators.hht.HHT` (``xt, vt, dx_unused, f_old, fl, ffl, b,
    a_prev, r, z, p, q`` (N, 2), ``dinv, diag_w`` (N, 3), ``pcount`` (N + 1,)),
    :class:`~icelattice.assembly.SystemMatrix` (``diag, off, mat_elements``) and
    :class:`~icelattice.contact.lips.LipContacts`; ``c_x`` (2,) the predictor's
    coefficients (s, s^2); the scratch buffers of the explicit loop's
    :func:`~icelattice.integrators.explicit_loop.run_steps`; with ``ipar[Q_MOUNT]`` a
    spring-mounted structure (:class:`~icelattice.contact.mount.MountState`'s ``q``,
    ``books``, ``body_idx``, ``body_c``, ``segments0``; ``xs`` (1,) HHT's unknown A, the
    other arrays ignored otherwise). With ``nist[NI_ON]`` (``hht-newton``, rigid structure)
    the Newton iterations of :func:`~icelattice.integrators.newton_step.newton_solve`
    (``no_limit`` (E,), ``da`` (N, 2), ``sq`` (2N,), ``npar``, ``nist``; ignored otherwise)
    replace the right-hand side and the solve, and the exact forces assemble the
    consistent tangent (no linearised force). ``ne_ptr, ne_idx`` the node->element CSR
    (:func:`~icelattice.forces.node_elements`), ``ne_mark`` (N,) uint8 zeros, ``ne_buf``,
    ``chg`` (N,) int64 scratch: the broken elements' correction's local passes.
    ``bstart`` (E, 4): the elements' length and (alpha-shifted) elongation rates at the
    step's start, for the dashpot books (:class:`~icelattice.forcefield.Bonds`). The lean
    passes' row lists (the one-solve step on a rigid structure; rebuilt at every call):
    ``rmark`` (N,) uint8, ``rows``, ``app_rows``, ``wrows``, ``ct_prev`` (N,) int64,
    ``lean_n`` (2,) int64 out, as in the explicit loop, with the lip buffers ``fl``, ``ffl``
    among the arrays the friction rows cover (:func:`lean_rows`).
    ``st_dirs ... st_scr``: :meth:`~icelattice.stencil_matrix.StencilPattern.args` and
    ``slot_args``; with ``use_stencil`` (the one-solve step on a rigid structure, a lattice
    sheet: ``HHT.stencil``) the exact evaluation runs over the slots
    (:func:`~icelattice.stencil_assembly.assemble_slots`, the books' start state there,
    ``u`` and ``length`` filled from them where a local redo reads them,
    :func:`~icelattice.stencil_assembly.gather_geometry`), the matrix is redone there after a
    catch (:func:`~icelattice.stencil_matrix.reassemble_local_slots`) and solved there
    (:func:`~icelattice.stencil_pcg.pcg_stencil`); ``diag``, ``off``, ``bstart`` are not
    used.
    Returns ``(code, pairs, pair_d, pblk, pfr, porder)``: REACHED, NON_FINITE, RESIDUAL, MECHANICAL, CG_FAILED
    (the step ``ist[I_STEP]`` stopped in its solve, ``fs[F_CG_RES]`` the relative
    residual; the state as the solve left it) or NEWTON_FAILED (Newton did not converge,
    ``npar`` its last residual and scale), and the lip arrays (new ones if they grew).
    """
    dt = fpar[P_DT]
    al = fpar[P_ALPHA]
    beta = fpar[P_BETA]
    gamma = fpar[P_GAMMA]
    a_k = fpar[P_A_K]
    a_c = fpar[P_A_C]
    c_v = fpar[P_CV]
    mu_s = fpar[P_MU_S]
    cg_tol = fpar[P_CG_TOL]
    cg_max = ipar[Q_CG_MAX]
    contact_on = ipar[Q_CONTACT] != 0
    lips_on = ipar[Q_LIPS] != 0
    has_applied = ipar[Q_APPLIED] != 0
    mount_on = ipar[Q_MOUNT] != 0
    newton_on = nist[NI_ON] != 0
    k_s = fpar[P_K_S]
    c_s = fpar[P_C_S]
    s_ss = fpar[P_S_SS]
    n_nodes = x.shape[0]
    n_pushed = pushed_idx.shape[0]
    # the coefficients of kernels.newmark_predict, newmark_correct, axpby (same expressions)
    c_pred = 0.5 * dt * dt * (1.0 - 2.0 * beta)
    c_vpred = dt * (1.0 - gamma)
    c_corr_x = beta * dt * dt
    c_corr_v = gamma * dt
    one_m_al = 1.0 - al
    # flat (2N,) views of the (N, 2) node arrays for the node passes (row i is [2i, 2i + 1]):
    # an (N, 2) array's row length is a run-time stride to the compiler, as in the explicit
    # loop; the same operations on the same rows, so the same bits
    nn = 2 * n_nodes
    xf = x.reshape(nn)
    vf = v.reshape(nn)
    af = a.reshape(nn)
    ff = f.reshape(nn)
    xtf = xt.reshape(nn)
    vtf = vt.reshape(nn)
    foldf = f_old.reshape(nn)
    fstf = friction_state.reshape(nn)
    fapf = friction_applied.reshape(nn)
    ffricf = f_fric.reshape(nn)
    fflf = ffl.reshape(nn)
    flf = fl.reshape(nn)
    fappf = f_applied.reshape(nn)
    fbf = f_broken.reshape(nn)
    xoldf = x_old.reshape(nn)
    roldf = reaction_old.reshape(nn)
    # -- the lean passes (the one-solve step, rigid structure), as in the explicit loop:
    # rows[:nr] (ascending, rmark 1 there) every row where f_fric, friction_state,
    # friction_applied, fl or ffl may be non-zero (+0.0 elsewhere, as the dense passes
    # leave them); built here, joined by the contact candidates when structure friction
    # acts and by the nodes of the lip list when it changes, before any of the five is
    # written there; rows do not leave within a call
    lean = not (mount_on or newton_on)
    nr = 0
    n_app = 0
    n_work = 0
    if lean:
        nr = lean_rows(ffricf, fstf, fapf, flf, fflf, rmark, rows)
        if has_applied:
            n_app = nonzero_rows(fappf, app_rows)
        n_work = merge_rows(pushed_idx, n_pushed, app_rows, n_app, wrows)
    if use_stencil:  # the slots' weights follow alive (the pass keeps them after)
        sync_weights(alive, st_element, st_sf[S_W])
    ct_n = -1  # the candidates constrained in the step before (-1: reset every row)
    lip_keys = np.array([-1, -1, 0])  # the lip list when its nodes were last marked
    step = ist[I_STEP]
    while step < stop_step:
        step += 1
        ist[I_STEP] = step
        n_cand = ist[I_N_CAND]
        # -- HHT.step's first node-wise work, in one pass (each row's operations as in the
        # separate kernels): the constraint types reset (Model.apply_constraints), the
        # Newmark predictors (kernels.newmark_predict), F_n kept (exact, incl. lips and
        # friction at n), the friction applied over the step's alpha part (axpby: alpha x
        # friction at n; the (1 - alpha) x friction of the n+1 side follows the solve),
        # the structure friction (Model.friction) and the lip buffers zeroed
        if not lean:
            for i in range(n_nodes):
                ctype[i] = ctype_base[i]
                for pp in range(2 * i, 2 * i + 2):
                    st = dt * vf[pp] + c_pred * af[pp]
                    xtf[pp] = xf[pp] + st
                    vtf[pp] = vf[pp] + c_vpred * af[pp]
                    foldf[pp] = ff[pp]
                    fsd = fstf[pp]
                    fapf[pp] = al * fsd + 0.0 * fsd
                    ffricf[pp] = 0.0
                    fflf[pp] = 0.0
                    flf[pp] = 0.0
        else:
            # the dense pass: predictors and F_n; the resets over their rows
            for pp in range(nn):
                st = dt * vf[pp] + c_pred * af[pp]
                xtf[pp] = xf[pp] + st
                vtf[pp] = vf[pp] + c_vpred * af[pp]
                foldf[pp] = ff[pp]
            reset_constraint_types(ctype, ctype_base, ct_prev, ct_n)
            for qq in range(nr):
                p0 = 2 * rows[qq]
                for pp in range(p0, p0 + 2):
                    fsd = fstf[pp]
                    fapf[pp] = al * fsd + 0.0 * fsd
                    ffricf[pp] = 0.0
                    fflf[pp] = 0.0
                    flf[pp] = 0.0
        ct_n = 0
        if n_cand:
            cs.constraint_arrays(cand, n_cand, cstate, cseg, normals, ctype, cnorm)
            for qq in range(n_pushed):
                ctype[pushed_idx[qq]] = FULLY_FIXED
            for qq in range(n_cand):
                ct_prev[qq] = cand[qq]
            ct_n = n_cand
        # structure friction of the lagged multipliers (Model.friction)
        dirty = False
        if n_cand and mu_s > 0.0:
            cs.friction_forces(cand, n_cand, cstate, cseg, normals, slip_sign, lam_n, mu_s,
                               f_fric)
            if lean:
                for qq in range(n_cand):
                    i = cand[qq]
                    if not rmark[i]:
                        rmark[i] = 1
                        dirty = True
        # -- crack lips at the predictors, and their pair blocks (HHT._lips_at_predictor)
        n_lip = 0
        if lips_on and ist[I_L_ACTIVE]:
            pairs, pair_d = maintain_lips(xt, 0, 0, elements, alive, is_cand, lcand, lx_ref,
                                          contact_len, adj_ptr, adj, pairs, pair_d, known,
                                          is_new, new_nodes, both_a, both_b, fpar, ipar, fs,
                                          ist)
            if lean and mark_lip_rows(pairs, ist, rmark, lip_keys):
                dirty = True
        if dirty:
            nr = marked_rows(rmark, rows)
        if lips_on and ist[I_L_ACTIVE]:
            if pblk.shape[0] < pairs.shape[0]:
                pblk = np.zeros((pairs.shape[0], 3))
                pfr = np.zeros((pairs.shape[0], 3))
            cl.lip_forces_implicit(xt, vt, pairs, pair_d, ist[I_L_NPAIRS], fpar[P_K_LIP],
                                   fpar[P_C_LIP], fpar[P_MU_ICE], mass, dt, a_k, a_c, fl, ffl,
                                   pblk, pfr)
            n_lip = ist[I_L_NPAIRS]
        ist[I_N_MAT_PAIRS] = n_lip
        if n_lip:
            if porder.shape[0] < pairs.shape[0]:
                porder = np.zeros(pairs.shape[0], dtype=np.int64)
            ist[I_N_PORDER] = pair_order(pairs, pblk, n_lip, pcount, porder)
        # -- the right-hand side, the warm start, the solve (HHT._solve) ------------------
        if not newton_on:
            hht_rhs(g, fl, f_fric, f_applied, has_applied, f_old, al, b, a, a_prev)
        if newton_on:  # hht-newton: HHT.step's Newton iterations in place of rhs and solve
            it, res = 0, 0.0
            fric_n = n_cand != 0 and mu_s > 0.0  # (not inline: numba's call bytecode)
            code = newton_solve(x, v, a, f, xt, vt, f_old, fl, b, a_prev, r, z, p, q, dinv,
                                diag_w, da, sq, mass, elements, k, c, l0, no_limit, alive,
                                break_flags, u, length, diag, off, mat_elements, g, bstart, c_x,
                                ctype, cnorm, fric_n, f_fric, friction_state, has_applied,
                                f_applied, pairs, pblk, porder, n_lip, ist[I_N_PORDER],
                                sum_stack, sum_vals, dt, al, beta, gamma, a_k, a_c, cg_tol,
                                cg_max, npar, nist, fs, ist)
            if code != REACHED:
                return code, pairs, pair_d, pblk, pfr, porder
        elif mount_on:
            # HHT._solve_spring: the structure's acceleration an unknown of the system;
            # its predictors and right-hand side with the structure friction's x-sum of the
            # n+1 side (StructureFriction.x_component) and of the step before (books[1])
            u_n = mq[0]
            w_n = mq[1]
            a_n = mq[2]
            ut = u_n + dt * w_n + 0.5 * dt * dt * (1.0 - 2.0 * beta) * a_n
            wt = w_n + dt * (1.0 - gamma) * a_n
            fx_new = 0.0
            if n_cand and mu_s != 0.0:
                fx_new = cmount.friction_x(cand, n_cand, cstate, f_fric)
            fx_old = mbooks[1]
            b_s = ((1.0 - al) * (-k_s * ut - c_s * wt - fx_new)
                   + al * (-k_s * u_n - c_s * w_n - fx_old))
            xs[0] = 2.0 * a_n - fs[F_A_S_PREV]  # warm start, as the nodes'
            fs[F_A_S_PREV] = a_n
            nbody = 0
            if n_cand:
                nbody = cmount.body_modes(cand, n_cand, cstate, cseg, normals, body_idx,
                                          body_c)
            if n_lip:
                cl.pair_diag(diag, pairs, pblk, n_lip, diag_w)
                it, res = cmount.pcg_bordered(diag_w, off, mat_elements, pairs, pblk, porder,
                                              ist[I_N_PORDER], ctype, cnorm, b, a, cg_tol,
                                              cg_max, r, z, p, q, dinv, body_idx, body_c,
                                              nbody, s_ss, b_s, xs)
            else:  # no pair in the matrix: the pair arrays are not read (0 active)
                it, res = cmount.pcg_bordered(diag, off, mat_elements, pairs, pblk, porder, 0,
                                              ctype, cnorm, b, a, cg_tol, cg_max, r, z, p, q,
                                              dinv, body_idx, body_c, nbody, s_ss, b_s, xs)
        elif use_stencil:  # (no pair in the matrix: n_lip = 0, the pair arrays not read)
            it, res = pcg_stencil(st_dirs, st_sbase, st_pad, st_blk, st_nod, st_vec, pairs,
                                  pblk, n_lip, porder, ist[I_N_PORDER] if n_lip else 0,
                                  ctype, cnorm, b, a, cg_tol, cg_max)
        elif n_lip:
            cl.pair_diag(diag, pairs, pblk, n_lip, diag_w)
            it, res = pcg_pairs(diag_w, off, mat_elements, pairs, pblk, porder,
                                ist[I_N_PORDER], ctype, cnorm, b, a, cg_tol, cg_max, r, z, p,
                                q, dinv)
        else:
            it, res = pcg(diag, off, mat_elements, ctype, cnorm, b, a, cg_tol, cg_max, r, z,
                          p, q, dinv)
        if it < 0:
            fs[F_CG_RES] = res
            return CG_FAILED, pairs, pair_d, pblk, pfr, porder
        ist[I_CG_ITERS] += it
        if mount_on:
            # the structure's Newmark update and books (HHT._solve_spring), the segments
            # moved to it (MountState.place)
            a_new = xs[0]
            u_new = ut + beta * dt * dt * a_new
            w_new = wt + gamma * dt * a_new
            p_new = c_s * w_new * w_new
            mbooks[0] += c_s * (u_new - u_n) * (0.5 * (w_n + w_new))
            mbooks[2] += (al * fx_old + (1.0 - al) * fx_new) * (u_new - u_n)
            mbooks[1] = fx_new
            mbooks[3] = p_new
            mq[0] = u_new
            mq[1] = w_new
            mq[2] = a_new
            cmount.translate(segments, segments0, mq[0])
        # the Newmark correction (kernels.newmark_correct); the lip friction the step
        # applied on its n+1 side (HHT._lip_friction_applied), plus the structure friction,
        # its (1 - alpha) share into the friction applied (add_into, axpby)
        # (one pass without lip pairs: the lip friction is then zero; with them the lip
        # friction at the new velocities needs all of v first); the friction state of the
        # new state zeroed in the same pass (it is next written by the lips below)
        if not lean:
            for pp in range(nn):
                xf[pp] = xtf[pp] + c_corr_x * af[pp]
                vf[pp] = vtf[pp] + c_corr_v * af[pp]
                fstf[pp] = 0.0
                fflf[pp] = 0.0
                if not n_lip:
                    s_f = fflf[pp] + ffricf[pp]
                    fflf[pp] = s_f
                    fapf[pp] = one_m_al * s_f + 1.0 * fapf[pp]
            if n_lip:
                cl.lip_friction_at(v, pairs, pfr, n_lip, ffl)
                for pp in range(nn):
                    s_f = fflf[pp] + ffricf[pp]
                    fflf[pp] = s_f
                    fapf[pp] = one_m_al * s_f + 1.0 * fapf[pp]
        else:  # the dense pass: x and v; the friction books over their rows (each row's
            # operations as the dense pass's, in separate loops: rows are independent)
            for pp in range(nn):
                xf[pp] = xtf[pp] + c_corr_x * af[pp]
                vf[pp] = vtf[pp] + c_corr_v * af[pp]
            for qq in range(nr):
                p0 = 2 * rows[qq]
                for pp in range(p0, p0 + 2):
                    fstf[pp] = 0.0
                    fflf[pp] = 0.0
            if n_lip:
                cl.lip_friction_at(v, pairs, pfr, n_lip, ffl)
            for qq in range(nr):
                p0 = 2 * rows[qq]
                for pp in range(p0, p0 + 2):
                    s_f = fflf[pp] + ffricf[pp]
                    fflf[pp] = s_f
                    fapf[pp] = one_m_al * s_f + 1.0 * fapf[pp]
        t = fs[F_T] + dt
        fs[F_T] = t
        # -- exact forces at the new state, failure rule; the next matrix (total_force) --
        if use_stencil:
            se, dp, fe, nb, dw = assemble_slots(
                x, v, a, f, g, alive, break_flags, st_dirs, st_pad, st_blk, st_nod,
                st_element, st_sf, st_scr, mass, a_k, a_c, c_x, c_v, True, True, al, gamma)
        else:
            se, dp, fe, nb, dw = element_forces_assemble(
                x, v, elements, k, c, l0, dl_lim, alive, f, break_flags, u, length, diag,
                off, mass, a_k, a_c, newton_on, a, c_x, c_v, g, not newton_on, bstart, True,
                al, gamma)
        strain = se
        damping_w = dp
        lip_dw = 0.0
        has_broken = False
        n_fresh = 0
        n_both = 0
        if nb:
            n_fresh, n_both = log_breaks(step, t, x, v, elements, k, c, l0, break_flags,
                                         brk_idx, contact_len, is_cand, new_nodes, both_a,
                                         both_b, f_broken, brk_step, brk_t, brk_e, brk_mid,
                                         nb, fpar, fs, ist)
            has_broken = True
        # friction_state (all friction forces at (x, v)) was zeroed with the correction
        if lips_on:
            pot = 0.0
            ldp = 0.0
            nact = 0
            if ist[I_L_ACTIVE]:
                pairs, pair_d = maintain_lips(x, n_fresh, n_both, elements, alive, is_cand,
                                              lcand, lx_ref, contact_len, adj_ptr, adj, pairs,
                                              pair_d, known, is_new, new_nodes, both_a,
                                              both_b, fpar, ipar, fs, ist)
                if lean and mark_lip_rows(pairs, ist, rmark, lip_keys):
                    nr = marked_rows(rmark, rows)
                pot, ldp, lfp, nact = cl.lip_forces(
                    x, v, pairs, pair_d, ist[I_L_NPAIRS], fpar[P_K_LIP], fpar[P_C_LIP],
                    fpar[P_MU_ICE], mass, dt, f, friction_state)
            strain += pot
            damping_w += ldp
            lip_dw = ldp
            ist[I_N_LIP] = nact
        fric_on = n_cand != 0 and mu_s > 0.0
        if not lean:
            add_friction_and_applied(f, friction_state, f_fric, f_applied, fric_on,
                                     has_applied)
        else:  # kernels.add_friction_and_applied over the rows that have the forces
            if fric_on:
                for qq in range(nr):
                    p0 = 2 * rows[qq]
                    for pp in range(p0, p0 + 2):
                        ff[pp] += ffricf[pp]
                        fstf[pp] += ffricf[pp]
            for qq in range(n_app):
                p0 = 2 * app_rows[qq]
                ff[p0] += fappf[p0]
                ff[p0 + 1] += fappf[p0 + 1]
        fs[F_STRAIN] = strain
        fs[F_DAMP_W] = damping_w
        if has_broken:
            # elements broken at the new state no longer push: their (1 - alpha) share out
            # of a_{n+1}, and the next step's linearised force redone (it depends on a);
            # HHT.step's passes over all rows, done where they can change something: the
            # broken elements' nodes (f_broken is zero elsewhere), the constrained rows
            # (pushed nodes, contact candidates), g around the changed nodes
            n_ch = correct_broken(a, f_broken, mass, one_m_al, elements, brk_idx, nb, cand,
                                  n_cand, ctype, ne_mark, chg)
            project_rows(a, pushed_idx, n_pushed, ctype, cnorm)
            project_rows(a, cand, n_cand, ctype, cnorm)
            if mount_on and n_cand:
                # the contact nodes keep the structure's acceleration
                cmount.set_body_components(cand, n_cand, cstate, cseg, normals, mq[2], a)
            if use_stencil:  # the directions and lengths the redo reads, from the slots
                gather_geometry(chg, n_ch, ne_ptr, ne_idx, elements, st_slot_of, st_sf, u,
                                length, ne_mark, ne_buf)
            if not newton_on:  # (Newton has no linearised force)
                predicted_forces_local(chg, n_ch, ne_ptr, ne_idx, elements, k, c, l0, alive,
                                       u, length, v, a, c_x, c_v, g, ne_mark, ne_buf)
        # -- energy books of the step (EnergyBooks.on_step: the element dashpots' work of
        # the step, the lip dashpots' by the trapezoid) ---------------------------------
        fs[F_DAMP] += dw + 0.5 * (fs[F_P_DAMP] + lip_dw) * dt
        fs[F_FRAC] += fe
        if not lean:
            work, fric = step_books(x, x_old, f, reaction_old, pushed, friction_applied,
                                    f_broken, has_broken, f_applied, has_applied)
        else:
            work, fric = lean_step_books(xf, xoldf, ff, roldf, pushed, fapf, fbf, has_broken,
                                         fappf, has_applied, rows, nr, wrows, n_work)
        lean_n[0] = nr
        lean_n[1] = ct_n
        fs[F_WORK] += work
        fs[F_FRIC] += fric
        fs[F_P_DAMP] = lip_dw
        # -- structure contact, peak, stops, history row ---------------------------------
        moved2 = max_displacement2(x, cand_x_ref) if contact_on else 0.0
        iters = float(ist[I_CG_ITERS] + nist[NI_ITERS])  # CG and Newton, as the history's
        if mount_on:
            code = end_of_step_mount(step, t, x, v, a, f, mass, movable, segments, normals,
                                     cstate, cseg, slip_sign, lam_n, cand, cand_x_ref,
                                     cand_old, cand_keep, cand_merged, contact_out, x_old,
                                     peak_x, moved2, strain, iters,
                                     pushed_idx, edge_buf, sum_stack, sum_vals, hist, thermo,
                                     snap_steps, snap_t, snap_x,
                                     mq, mbooks, fpar, ipar, fs, ist)
        else:
            code = end_of_step(step, t, x, v, a, f, mass, movable, segments, normals, cstate,
                               cseg, slip_sign, lam_n, cand, cand_x_ref, cand_old, cand_keep,
                               cand_merged, contact_out, x_old, peak_x, moved2, strain,
                               iters, pushed_idx, edge_buf, sum_stack,
                               sum_vals, hist, thermo, snap_steps, snap_t, snap_x, fpar, ipar, fs,
                               ist)
        if code != REACHED:
            return code, pairs, pair_d, pblk, pfr, porder
        # -- the contact update moved or stopped nodes: the next step's matrix and g redone
        # about the state it left, around the candidates (HHT.after_contact) -------------
        # (both variants: the dashpot books' start state, Bonds.restart_books_at)
        n_cand = ist[I_N_CAND]
        if n_cand and (contact_out[2] > 0.0 or contact_out[4] != 0.0):
            if use_stencil:
                bond_start_local_slots(cand, n_cand, ne_ptr, ne_idx, x, v, elements, l0,
                                       st_slot_of, st_sf)
                gather_geometry(cand, n_cand, ne_ptr, ne_idx, elements, st_slot_of, st_sf, u,
                                length, ne_mark, ne_buf)
                reassemble_local_slots(cand, n_cand, ne_ptr, ne_idx, x, v, elements, k, c,
                                       l0, alive, u, length, st_dirs, st_sbase, st_pad,
                                       st_blk, st_nod, mass, a_k, a_c, False, a, c_x, c_v, g,
                                       ne_mark, ne_buf)
            else:
                bond_start_local(cand, n_cand, ne_ptr, ne_idx, x, v, elements, l0, bstart)
                if not newton_on:
                    reassemble_local(cand, n_cand, ne_ptr, ne_idx, x, v, elements, k, c, l0,
                                     alive, u, length, diag, off, mass, a_k, a_c, False, a,
                                     c_x, c_v, g, ne_mark, ne_buf)
    return REACHED, pairs, pair_d, pblk, pfr, porder


class HhtLoop(CompiledLoop):
    """The arrays of :func:`run_steps` for one run, set up from the stepper.

    ``integ`` is an :class:`~icelattice.integrators.hht.HHT`: ``newton=False`` (rigid
    or spring-mounted structure: the MountState's arrays are shared too) or ``newton=True``
    (``hht-newton``, rigid structure: :mod:`~icelattice.integrators.newton_step`), ``s`` the
    :class:`~icelattice.model.State` after ``integ.init``, ``terms`` its
    :class:`~icelattice.model.ForceTerms`, ``books`` as
    :class:`~icelattice.integrators.loop_parts.CompiledLoop` takes them. The arrays are
    shared, not copied (the stepper's work arrays included): :meth:`advance` moves the
    state, the books, the stepper and the model in place.
    """

    def __init__(self, integ, s, terms, books):
        if integ.newton and integ.m.mount is not None:
            raise ValueError("HhtLoop: hht-newton with a rigid structure only")
        self._setup(integ, s, terms, books)
        m, lp, fpar, ipar = self.m, self.m.lips, self.fpar, self.ipar
        n, e = m.n, m.elements.shape[0]
        a_k, a_c, _ = integ.matrix_coefficients
        # Newton steps have no linearised force: its predictor coefficients are not read
        c_x, c_v = integ.predictor if integ.predictor is not None else (np.zeros(2), 0.0)
        fpar[P_ALPHA], fpar[P_BETA], fpar[P_GAMMA] = integ.alpha, integ.beta, integ.gamma
        fpar[P_A_K], fpar[P_A_C] = a_k, a_c
        fpar[P_CX0], fpar[P_CX1], fpar[P_CV] = c_x[0], c_x[1], c_v
        fpar[P_CG_TOL] = integ.cg_tol
        ipar[Q_CG_MAX] = integ.cg_max_iter
        self.c_x = np.ascontiguousarray(c_x, dtype=np.float64)
        if lp.pblk.shape[0] < lp.pairs.shape[0]:
            lp.pblk = np.zeros((lp.pairs.shape[0], 3))
            lp.pfr = np.zeros((lp.pairs.shape[0], 3))
        self.pblk, self.pfr, self.porder = lp.pblk, lp.pfr, integ.porder
        mat = m.matrix
        pushed_idx = self.pushed_idx
        self._args = (
            s.x, s.v, s.a, s.f, integ.xt, integ.vt, integ.dx_unused, integ.f_old, integ.fl,
            integ.ffl, integ.b, integ.a_prev, integ.r, integ.z, integ.p, integ.q, integ.dinv,
            integ.diag_w, integ.pcount, self.c_x,
            m.mass, m.elements, m.k, m.c, m.l0, m.dl_lim, m.alive, m.break_flags, m.u,
            m.length, mat.diag, mat.off, mat.elements, m.g,
            m.pushed, m.movable, pushed_idx, np.zeros(pushed_idx.size),
            np.zeros((64, 3), dtype=np.int64), np.zeros(64), m.ctype, m.ctype_base, m.cnorm,
            m.segments, m.normals, m.cstate, m.cseg, m.slip_sign, m.lam_n, m.cand,
            m.cand_x_ref, np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
            np.zeros(n, dtype=np.int64), m.contact_out,
            m.f_fric, m.f_broken, m.friction_state, integ.friction_applied, books["applied"])
        check_node_rows(x=s.x, v=s.v, a=s.a, f=s.f, xt=integ.xt, vt=integ.vt,
                        f_old=integ.f_old, fl=integ.fl, ffl=integ.ffl, f_fric=m.f_fric,
                        friction_state=m.friction_state,
                        friction_applied=integ.friction_applied, f_applied=books["applied"],
                        f_broken=m.f_broken, x_old=books["x_old"],
                        reaction_old=books["reaction_old"])
        self._lip_args = (lp.is_cand, lp.cand, lp.x_ref, lp.contact_len, lp.adj_ptr, lp.adj)
        self._lip_args2 = (lp.known, lp.is_new, np.zeros(n, dtype=np.int64),
                           np.zeros(e, dtype=np.int64), np.zeros(e, dtype=np.int64),
                           np.zeros(e, dtype=np.int64))
        self._book_args = (books["x_old"], books["reaction_old"], books["peak_x"], self.hist,
                           self.thermo, self.snap_steps, self.snap_t, self.snap_x, self.brk_step,
                           self.brk_t, self.brk_e, self.brk_mid,
                           fpar, ipar, self.fs, self.ist)
        npar, nist = np.zeros(N_NPAR), np.zeros(N_NIST, dtype=np.int64)
        if integ.newton:
            npar[NP_TOL], npar[NP_FLOOR] = integ.newton_tol, integ.newton_floor
            nist[NI_ON], nist[NI_MAX] = 1, integ.newton_max_iter
            nist[NI_ITERS] = integ.newton_iterations
        self.npar, self.nist = npar, nist
        bonds = integ.ff.bonds
        self._newton_args = (m.no_limit, integ.da, np.zeros(2 * n), npar, nist,
                             bonds.ne_ptr, bonds.ne_idx, bonds.ne_mark, bonds.ne_buf,
                             np.zeros(n, dtype=np.int64))
        # the lean passes' row lists (run_steps rebuilds them at every call; lean_n: the
        # friction rows and constrained candidates at the end of the last step)
        self.rmark = np.zeros(n, dtype=np.uint8)
        self.rows = np.zeros(n, dtype=np.int64)
        self.ct_prev = np.zeros(n, dtype=np.int64)
        self.lean_n = np.zeros(2, dtype=np.int64)
        self._lean_args = (self.rmark, self.rows, np.zeros(n, dtype=np.int64),
                           np.zeros(n, dtype=np.int64), self.ct_prev, self.lean_n)
        st = integ.stencil
        self._stencil_args = ((*st.args(), *st.slot_args(), True) if st is not None
                              else (*no_pattern(), False))
        ms = m.mount
        if ms is None:  # the mount's arrays are not read
            self._mount_args = (np.zeros(5), np.zeros(4), np.zeros(0, dtype=np.int64),
                                np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(1))
        else:
            ipar[Q_MOUNT] = 1
            fpar[P_M_S], fpar[P_K_S] = ms.mass_kg, ms.stiffness_N_m
            fpar[P_C_S], fpar[P_S_SS] = ms.damping_N_s_m, integ.s_ss
            fpar[P_POW2] = 2.0
            self.fs[F_U_REF] = ms.u_ref
            self.fs[F_A_S_PREV] = integ.a_s_prev
            self._mount_args = (ms.q, ms.books, ms.body_idx, ms.body_c, ms.segments0,
                                integ.xs)

    def advance(self, stop_step: int) -> int:
        """Run steps until ``stop_step`` is done or the run stopped; returns the code
        (REACHED, NON_FINITE, RESIDUAL, MECHANICAL, CG_FAILED, NEWTON_FAILED) and writes the
        state back."""
        code, self.pairs, self.pair_d, self.pblk, self.pfr, self.porder = run_steps(
            stop_step, *self._args, *self._lip_args, self.pairs, self.pair_d, self.pblk,
            self.pfr, self.porder, *self._lip_args2, *self._book_args, *self._mount_args,
            *self._newton_args, self.integ.ff.bonds.bstart, *self._lean_args,
            *self._stencil_args)
        self.write_back()
        return int(code)

    def write_back(self):
        """:meth:`CompiledLoop.write_back`, and the stepper's lip pairs in its matrix, the
        pair blocks and the preconditioner's pair order."""
        super().write_back()
        integ, lp = self.integ, self.m.lips
        lp.pblk, lp.pfr = self.pblk, self.pfr
        integ.porder = self.porder
        integ.n_lip = int(self.ist[I_N_MAT_PAIRS])
        integ.n_porder = int(self.ist[I_N_PORDER])
        integ.newton_iterations = int(self.nist[NI_ITERS])
        ms = self.m.mount
        if ms is not None:
            ms.u_ref = float(self.fs[F_U_REF])
            integ.a_s_prev = float(self.fs[F_A_S_PREV])

    @property
    def iterations(self) -> int:
        """CG plus Newton iterations so far, as the thermo table's ``iters`` and the
        history's ``solver_iterations`` (``Recorder.iterations``)."""
        return int(self.ist[I_CG_ITERS]) + int(self.nist[NI_ITERS])

    def failure_reason(self, code=CG_FAILED) -> str:
        """Why a CG_FAILED or NEWTON_FAILED step stopped, worded as the Python loop's
        SimulationDiverged (:func:`icelattice.simulate._integrator_step` of HHT.step's
        SolverDivergence)."""
        s = self.s
        finite = bool(np.isfinite(s.x).all() and np.isfinite(s.v).all()
                      and np.isfinite(s.a).all())
        if not finite:
            return "non-finite state (NaN or inf)"
        if code == NEWTON_FAILED:
            return (f"the implicit solve failed: Newton did not converge in "
                    f"{self.integ.newton_max_iter} iterations (residual "
                    f"{float(self.npar[NP_RES]):.3e} N, scale {float(self.npar[NP_SCALE]):.3e} N)")
        return "the implicit solve failed: " + cg_failure(
            self.integ.cg_max_iter, self.value("cg_res"), self.integ.cg_tol)
