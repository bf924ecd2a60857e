"""The Newton iterations of an ``hht-newton`` step, compiled: :func:`newton_solve`.

:func:`icelattice.integrators.hht_loop.run_steps` calls it in place of the one-solve
step's right-hand side and linear solve (with ``nist[NI_ON]`` set), after the predictors
and the crack lips linearised about them; everything else of the step (the Newmark
correction, the friction applied, the exact forces at the new state, the books, the
structure contact) is the loop's. The iterations are those of the ``else:`` branch of
:meth:`HHT.step <icelattice.integrators.hht.HHT.step>` (the Python loop of
:func:`icelattice.simulate.simulate` stays the reference), with the same kernels in the
same order, so the same bits:

- the Newmark correction of the iterate a (:func:`~icelattice.integrators.kernels.
  newmark_correct`);
- the forces without the failure rule (``no_limit``) and without the crack lips, with the
  consistent tangent ``M + a_k K_T + a_c C`` (geometric stiffness included) assembled in
  the same pass (:func:`icelattice.forces.element_forces_assemble`), the structure friction
  of the lagged multipliers and the applied forces added (``ForceField.forces``), then the
  lips linearised about the predictors (``fl``);
- the HHT residual ``(1 - alpha) F + alpha F_n - M a`` (:func:`~icelattice.integrators.
  kernels.residual_hht`) minus the lip pairs' blocks times a (:func:`icelattice.contact.
  lips.pair_apply`), projected on the constraints (:func:`icelattice.linsolve.project`);
- its norm (numpy's pairwise sum, :func:`~icelattice.integrators.loop_parts.numpy_sum`,
  so the bits of ``np.sum``) against ``newton_tol * scale + newton_floor``, ``scale`` the
  largest force norm seen in the step (``F_n``'s and every iterate's);
- the increment from the projected PCG with the tangent (:func:`icelattice.linsolve.pcg`,
  or :func:`~icelattice.linsolve.pcg_pairs` with the pairs' diagonal share), added to a.

The parameters and counters live in two small arrays, ``npar`` (float64: the tolerance,
the floor; on a failure the last residual norm and scale, N) and ``nist`` (int64: the
flag, the iteration limit, the iterations so far), indexed by the constants below.
Nothing is allocated.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..contact.lips import pair_apply, pair_diag
from ..forces import element_forces_assemble
from ..linsolve import pcg, pcg_pairs, project
from .kernels import add_into, newmark_correct, residual_hht
from .loop_parts import CG_FAILED, F_CG_RES, I_CG_ITERS, NEWTON_FAILED, REACHED, numpy_sum

# -- npar (float64) ---------------------------------------------------------------------
NP_TOL, NP_FLOOR, NP_RES, NP_SCALE = 0, 1, 2, 3  # newton_tol (-), floor (N), |r|, scale (N)
N_NPAR = 4
# -- nist (int64) -----------------------------------------------------------------------
NI_ON, NI_MAX, NI_ITERS = 0, 1, 2  # 1: Newton steps; newton_max_iter; Newton iterations
N_NIST = 3


@njit(cache=True)
def newton_solve(x, v, a, f, xt, vt, f_old, fl, b, a_prev, r, z, p, q, dinv, diag_w, da,
                 sq, mass, elements, k, c, l0, no_limit, alive, break_flags, u, length, diag,
                 off, mat_elements, g, bstart, c_x, ctype, cnorm, fric_on, f_fric,
                 friction_state, has_applied, f_applied, pairs, pblk, porder, n_lip, n_porder, sum_stack,
                 sum_vals, dt, alpha, beta, gamma, a_k, a_c, cg_tol, cg_max, npar, nist, fs,
                 ist):
    """Newton iterations of one HHT step from the predictors ``xt, vt`` (N, 2), starting
    at a = a_n; on return a, x, v are the converged a_{n+1} and its Newmark correction and
    ``f`` the trial forces there (the caller evaluates the exact forces).

    Arrays as :func:`icelattice.integrators.hht_loop.run_steps` takes them (``da`` (N, 2)
    the increment, ``sq`` (2N,) scratch for the squares of the residual, ``no_limit`` (E,)
    infinite breaking elongations: trial states break nothing; ``bstart`` (E, 4), the
    dashpot books' start state, passed on and left: trial states book nothing); ``fric_on``: the
    structure friction ``f_fric`` acts (contact nodes and mu > 0); ``n_lip`` pairs of
    ``pairs, pblk`` in the matrix, ``n_porder`` of them in ``porder`` for the
    preconditioner's sweeps. CG iterations into ``ist[I_CG_ITERS]``, Newton iterations
    into ``nist[NI_ITERS]``.

    Returns REACHED (converged), CG_FAILED (a solve did not converge: ``fs[F_CG_RES]`` its
    relative residual) or NEWTON_FAILED (``nist[NI_MAX]`` iterations did not converge:
    ``npar[NP_RES]``, ``npar[NP_SCALE]`` the last residual norm and scale, N); the state
    as the iterations left it, as ``HHT.step`` leaves it when it raises."""
    n_nodes = x.shape[0]
    n2 = 2 * n_nodes
    tol = npar[NP_TOL]
    floor = npar[NP_FLOOR]
    max_iter = nist[NI_MAX]
    # the flags of the trial evaluations as run-time values (True, False), as the Python
    # loop passes them: constants would let LLVM fold the kernel's branches and contract
    # its fastmath arithmetic differently (other bits)
    geometric = nist[NI_ON] != 0
    no_predict = nist[NI_ON] == 0
    for i in range(n_nodes):
        for d in range(2):
            a_prev[i, d] = a[i, d]
    # |F_n| (the same in every iteration of HHT.step's max(scale, |F|, |F_n|))
    for i in range(n_nodes):
        for d in range(2):
            sq[2 * i + d] = f_old[i, d] * f_old[i, d]
    f_old_norm = np.sqrt(numpy_sum(sq, n2, sum_stack, sum_vals))
    scale = 0.0
    for it in range(max_iter + 1):
        newmark_correct(xt, vt, a, dt, beta, gamma, x, v)
        # ForceField.forces(allow_break=False, lips=False) with the tangent assembled
        element_forces_assemble(x, v, elements, k, c, l0, no_limit, alive, f, break_flags,
                                u, length, diag, off, mass, a_k, a_c, geometric, a, c_x, 0.0,
                                g, no_predict, bstart, False, 0.0, 0.5)
        for i in range(n_nodes):
            for d in range(2):
                s_f = 0.0  # friction_state: zeroed, plus the friction (0.0 + f, as numpy)
                if fric_on:
                    f[i, d] += f_fric[i, d]
                    s_f += f_fric[i, d]
                friction_state[i, d] = s_f
                if has_applied:
                    f[i, d] += f_applied[i, d]
        add_into(f, fl)
        residual_hht(mass, a, alpha, f, f_old, r)
        if n_lip:
            pair_apply(pairs, pblk, n_lip, a, r)
        project(r, ctype, cnorm)
        for i in range(n_nodes):
            for d in range(2):
                sq[2 * i + d] = r[i, d] * r[i, d]
        rn = np.sqrt(numpy_sum(sq, n2, sum_stack, sum_vals))
        for i in range(n_nodes):
            for d in range(2):
                sq[2 * i + d] = f[i, d] * f[i, d]
        f_norm = np.sqrt(numpy_sum(sq, n2, sum_stack, sum_vals))
        # Python's max(scale, |F|, |F_n|): the first of the largest (a NaN never replaces)
        if f_norm > scale:
            scale = f_norm
        if f_old_norm > scale:
            scale = f_old_norm
        if rn <= tol * scale + floor:
            return REACHED
        if it == max_iter:
            npar[NP_RES] = rn
            npar[NP_SCALE] = scale
            return NEWTON_FAILED
        for i in range(n_nodes):
            for d in range(2):
                da[i, d] = 0.0
                b[i, d] = r[i, d]
        # HHT._solve: the element matrix was re-assembled, the pairs' diagonal share anew
        if n_lip:
            pair_diag(diag, pairs, pblk, n_lip, diag_w)
            its, res = pcg_pairs(diag_w, off, mat_elements, pairs, pblk, porder, n_porder,
                                 ctype, cnorm, b, da, cg_tol, cg_max, r, z, p, q, dinv)
        else:
            its, res = pcg(diag, off, mat_elements, ctype, cnorm, b, da, cg_tol, cg_max, r,
                           z, p, q, dinv)
        if its < 0:
            fs[F_CG_RES] = res
            return CG_FAILED
        ist[I_CG_ITERS] += its
        add_into(a, da)
        nist[NI_ITERS] += 1
    return REACHED  # not reached: the last iteration returns
