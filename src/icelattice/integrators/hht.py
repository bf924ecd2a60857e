"""HHT-alpha implicit integration (paper section 3.2, eqs. 16-19).

``M a_{n+1} = (1-alpha) F_{n+1} + alpha F_n`` with Newmark updates,
``beta = (1+alpha)^2/4``, ``gamma = 1/2 + alpha``, alpha in [0, 1/3].

- ``newton=False``: the paper's one solve per step. ``F_{n+1}`` is linearised
  about state n with the element directions frozen,
  ``F0_n - K_n X_{n+1} - C_n V_{n+1}`` (eq. 19 *with* the ``(1-alpha) F0``
  term that eq. 18 carries), and the system matrix
  ``M + (1-alpha)(beta dt^2 K_n + gamma dt C_n)`` is the one assembled with
  the exact forces at the end of the previous step and redone, around the contact
  candidates, about the state the contact update left when it caught or stopped nodes
  (:meth:`HHT.after_contact`).
- ``newton=True``: Newton iterations on the nonlinear HHT residual with the
  consistent tangent (geometric stiffness included) to ``newton_tol``.

Crack-lip forces enter the ``n+1`` side linearised about the Newmark
predictors, in both variants: their value there plus their springs, dashpots
and friction (as the tangential dashpot that gives the capped Coulomb force
there) in the step's matrix, on extra node-pair blocks. So they act at the new
state, implicitly, like the elements, and the friction works against the new
relative velocity: it cannot create energy at large steps (held at the
predicted state only, it created 25-49 % of the energy put in at dt = T_crit).

Linear systems: projected CG warm-started from the extrapolated acceleration
(:mod:`icelattice.linsolve`), preconditioned by block Jacobi plus symmetric
Gauss-Seidel sweeps over the pushing lip pairs (their friction dashpots couple
the lips' nodes as strongly as the masses: block Jacobi alone needed twice the
iterations); at dt ~ T_crit/10 the matrix is mass-dominated and CG needs a
handful of iterations.
"""
from __future__ import annotations

import numpy as np

from ..contact import mount as cmount
from ..contact.lips import pair_apply, pair_diag
from ..linsolve import _NO_BLOCKS, _NO_ORDER, _NO_PAIRS, pair_order, pcg, pcg_pairs, project
from ..stencil_matrix import StencilPattern
from ..stencil_pcg import pcg_stencil
from .kernels import add_into, axpby, hht_rhs, newmark_correct, newmark_predict, residual_hht


class SolverDivergence(RuntimeError):
    """The linear or Newton solve failed to converge."""


def cg_failure(max_iter: int, rel_res: float, tol: float) -> str:
    """Why a step's CG stopped, naming the keys that bound it (``solver.cg_max_iter``,
    ``solver.cg_tol``): the wording of the Python loop's SolverDivergence and of the compiled
    loop's failure reason."""
    return (f"CG did not converge in {max_iter} iterations (solver.cg_max_iter; relative "
            f"residual {rel_res:.2e}, solver.cg_tol {tol:g})")


class HHT:
    """HHT-alpha stepper over a :class:`~icelattice.model.Model`: it calls the model's
    force field (``ff``, :class:`~icelattice.forcefield.ForceField`) and constraint set
    (``cons``, :class:`~icelattice.contact.constraints.ConstraintSet`) and reads no model
    array."""

    def __init__(self, model, dt, alpha, *, newton=False, cg_tol=1e-10, cg_max_iter=500,
                 newton_tol=1e-8, newton_max_iter=20):
        if not (0.0 <= alpha <= 1.0 / 3.0 + 1e-12):
            raise ValueError(f"solver.alpha must be in [0, 1/3], got {alpha}")
        self.m = model
        self.ff = ff = model.forcefield
        self.cons = cons = model.constraints
        self.mass = ff.mass  # (N,) kg
        self.dt = dt = float(dt)
        self.alpha = float(alpha)
        self.beta = 0.25 * (1.0 + alpha) ** 2
        self.gamma = 0.5 + alpha
        self.newton = newton
        self.cg_tol = cg_tol
        self.cg_max_iter = cg_max_iter
        self.newton_tol = newton_tol
        self.newton_max_iter = newton_max_iter
        n = model.n
        # round-off floor of the Newton residual (N): an element force k (l - l0) carries an
        # error of ~eps k |x| from positions of magnitude |x|; a node sums up to 6 of them and
        # the norm runs over 2N components. A state without forces (a sheet in rigid motion)
        # converges at this floor instead of chasing round-off below newton_tol x 0.
        sh = model.scene.sheet
        x_scale = float(np.abs(sh.positions_m).max()) + float(sh.l0_m.max()) + 1.0
        self.newton_floor = (16.0 * np.finfo(float).eps * float(sh.k_N_m.max()) * x_scale
                             * np.sqrt(2.0 * n))
        self.xt, self.vt, self.b, self.fl, self.vp = (np.zeros((n, 2)) for _ in range(5))
        self.f_old, self.r, self.z, self.p, self.q = (np.zeros((n, 2)) for _ in range(5))
        self.da, self.a_prev, self.ffl = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
        self.dx_unused = np.zeros((n, 2))
        self.dinv = np.zeros((n, 3))
        self.diag_w = np.zeros((n, 3))  # the matrix diagonal with the lip pairs' share
        self.pcount = np.zeros(n + 1, dtype=np.int64)  # pair_order's work space
        self.porder = np.zeros(0, dtype=np.int64)  # the pushing lip pairs, by first node
        self.n_porder = 0
        self.n_lip = 0
        self.cg_iterations = 0
        self.newton_iterations = 0
        # the one-solve step on a rigid structure solves over the lattice's stencil
        # (stencil_pcg; None for Newton, a spring mount or a sheet that is not a lattice)
        self.stencil = None
        if not newton and cons.mount is None:
            b = ff.bonds
            self.stencil = StencilPattern.for_sheet(n, b.elements, b.k, b.c, b.l0, b.dl_lim)
            ff.matrix.stencil = self.stencil
        # every exact force evaluation also assembles M + (1-alpha)(beta dt^2 K + gamma dt C)
        # (tangent stiffness for Newton) and, for the one-solve scheme, the linearised force
        # at the next step's predictor
        # (this integrator's coefficients, passed to Model.total_force on every call)
        self.matrix_coefficients = ((1.0 - alpha) * self.beta * dt * dt,
                                    (1.0 - alpha) * self.gamma * dt, bool(newton))
        self.predictor = None
        if not newton:
            self.predictor = (np.array([dt, 0.5 * dt * dt * (1.0 - 2.0 * self.beta)]),
                              dt * (1.0 - self.gamma))
        # the friction (N, (N, 2)) this integrator applied over the last step, for the
        # energy books: alpha x friction at n + (1 - alpha) x friction of the n+1 side
        self.friction_applied = np.zeros((n, 2))
        if cons.mount is not None:
            if newton:
                raise ValueError("structure.mount 'spring' is not available with integrator "
                                 "'hht-newton': allowed 'hht', 'explicit'")
            ms = cons.mount
            # the structure's diagonal of the step's system
            self.s_ss = ms.mass_kg + (1.0 - alpha) * (self.beta * dt * dt * ms.stiffness_N_m
                                                      + self.gamma * dt * ms.damping_N_s_m)
            self.xs = np.zeros(1)
            self.a_s_prev = 0.0
            # load the bordered CG from numba's cache now, not in the timed loop
            d = np.zeros((n, 3))
            d[:, 0] = d[:, 2] = 1.0
            cmount.pcg_bordered(d, ff.matrix.off, ff.matrix.elements, _NO_PAIRS,
                                _NO_BLOCKS, _NO_ORDER, 0, cons.ctype, cons.cnorm,
                                np.zeros((n, 2)), np.zeros((n, 2)), 1e-8, 1, self.r, self.z,
                                self.p, self.q, self.dinv, ms.body_idx, ms.body_c, 0, 1.0, 0.0,
                                np.zeros(1))
            cmount.set_body_components(ms.body_idx, 0, cons.cstate, cons.cseg,
                                       cons.normals, 0.0, np.zeros((n, 2)))

    def forces(self, x, v, f, **kw):
        """:meth:`~icelattice.forcefield.ForceField.forces` with this integrator's matrix
        and predictor coefficients (same keywords); every force evaluation of an HHT run
        goes through here, so the matrix of the step is assembled with the exact forces."""
        return self.ff.forces(x, v, f, matrix=self.matrix_coefficients,
                              predictor=self.predictor, books=(self.alpha, self.gamma), **kw)

    def init(self, s, terms):
        """Initial acceleration from ``M a0 = F0`` (constraints applied).

        Call after the first force evaluation; re-evaluates once so that the
        linearised force sees ``a0``.
        """
        cons = self.cons
        cons.apply()
        for d in range(2):
            s.a[:, d] = s.f[:, d] / self.mass
        project(s.a, cons.ctype, cons.cnorm)
        self.a_prev[:] = s.a
        if cons.mount is not None:
            self._mount_init(s)
        terms = self.forces(s.x, s.v, s.f, step=0, t=s.t, terms=terms, a=s.a)
        # the dashpot books' start: M a_0 = F_0 has no alpha share, so the first step's
        # alpha-shifted elongation rate at state 0 is the elongation rate there
        self.ff.bonds.start_books_at_rates()
        return terms

    # -- spring-mounted structure ---------------------------------------------------------
    def _mount_init(self, s):
        """A_0 from the structure's equation with its initial contact nodes as one body."""
        ms = self.cons.mount
        q = ms.q
        ms.books[1] = self.ff.friction.x_component()
        q[cmount.W_DAMP] = q[cmount.W]
        self.cons.body_accel(s.f, self.mass, ms.books[1], s.a)
        self.a_s_prev = q[cmount.A]
        ms.books[3] = ms.damping_N_s_m * q[cmount.W] ** 2

    def _solve_spring(self, s):
        """The step's system with the structure's acceleration as an unknown
        (:func:`icelattice.contact.mount.pcg_bordered`); then the Newmark updates of the
        nodes and the structure."""
        cons, ff, dt, al = self.cons, self.ff, self.dt, self.alpha
        ms = cons.mount
        q = ms.q
        k_s, c_s = ms.stiffness_N_m, ms.damping_N_s_m
        u_n, w_n, a_n = q[cmount.U], q[cmount.W], q[cmount.A]
        ut = u_n + dt * w_n + 0.5 * dt * dt * (1.0 - 2.0 * self.beta) * a_n
        wt = w_n + dt * (1.0 - self.gamma) * a_n
        # structure friction of the n+1 side (lagged multipliers)
        fx_new = ff.friction.x_component()
        fx_old = ms.books[1]
        b_s = ((1.0 - al) * (-k_s * ut - c_s * wt - fx_new)
               + al * (-k_s * u_n - c_s * w_n - fx_old))
        self.xs[0] = 2.0 * a_n - self.a_s_prev  # warm start, as the nodes'
        self.a_s_prev = a_n
        nb = cons.body_modes()
        mat = ff.matrix
        if self.n_lip:
            pairs, pblk, _ = ff.lips.blocks()
            pair_diag(mat.diag, pairs, pblk, self.n_lip, self.diag_w)
            diag, porder, n_p = self.diag_w, self.porder, self.n_porder
        else:
            diag, pairs, pblk, porder, n_p = mat.diag, _NO_PAIRS, _NO_BLOCKS, _NO_ORDER, 0
        it, res = cmount.pcg_bordered(diag, mat.off, mat.elements, pairs, pblk, porder, n_p,
                                      cons.ctype, cons.cnorm, self.b, s.a, self.cg_tol,
                                      self.cg_max_iter, self.r, self.z, self.p, self.q,
                                      self.dinv, ms.body_idx, ms.body_c, nb, self.s_ss, b_s,
                                      self.xs)
        if it < 0:
            raise SolverDivergence(cg_failure(self.cg_max_iter, res, self.cg_tol))
        self.cg_iterations += it
        a_new = float(self.xs[0])
        newmark_correct(self.xt, self.vt, s.a, dt, self.beta, self.gamma, s.x, s.v)
        u_new = ut + self.beta * dt * dt * a_new
        w_new = wt + self.gamma * dt * a_new
        # books: the dashpot's work over the step's displacement (the scheme's, as the
        # lattice's: icelattice.books); friction relative motion
        p_new = c_s * w_new * w_new
        ms.books[0] += c_s * (u_new - u_n) * (0.5 * (w_n + w_new))
        ms.books[2] += (al * fx_old + (1.0 - al) * fx_new) * (u_new - u_n)
        ms.books[1] = fx_new
        ms.books[3] = p_new
        q[cmount.U], q[cmount.W], q[cmount.A] = u_new, w_new, a_new
        ms.place(cons.segments)

    def _solve(self, rhs, x):
        cons, mat = self.cons, self.ff.matrix
        if self.stencil is not None:
            if self.n_lip:
                pairs, pblk, _ = self.ff.lips.blocks()
                n_l, porder, n_p = self.n_lip, self.porder, self.n_porder
            else:
                pairs, pblk, n_l, porder, n_p = _NO_PAIRS, _NO_BLOCKS, 0, _NO_ORDER, 0
            it, res = pcg_stencil(*self.stencil.args(), pairs, pblk, n_l, porder, n_p,
                                  cons.ctype, cons.cnorm, rhs, x, self.cg_tol,
                                  self.cg_max_iter)
        elif self.n_lip:
            pairs, pblk, _ = self.ff.lips.blocks()
            # the element matrix is re-assembled between Newton iterations: diagonal share
            # of the pairs each solve
            pair_diag(mat.diag, pairs, pblk, self.n_lip, self.diag_w)
            it, res = pcg_pairs(self.diag_w, mat.off, mat.elements, pairs, pblk,
                                self.porder, self.n_porder, cons.ctype, cons.cnorm, rhs, x,
                                self.cg_tol, self.cg_max_iter, self.r, self.z, self.p, self.q,
                                self.dinv)
        else:
            it, res = pcg(mat.diag, mat.off, mat.elements, cons.ctype, cons.cnorm, rhs, x,
                          self.cg_tol, self.cg_max_iter, self.r, self.z, self.p, self.q,
                          self.dinv)
        if it < 0:
            raise SolverDivergence(cg_failure(self.cg_max_iter, res, self.cg_tol))
        self.cg_iterations += it
        return it

    def _lips_at_predictor(self):
        """Crack-lip forces at the Newmark predictors (xt, vt) into ``fl`` (friction also
        into ``ffl``), and their linearisation about them into the step's matrix: the lip
        springs, dashpots and (as tangential dashpots) friction act at the new state,
        implicitly, as the elements do. Sets ``n_lip``, the pairs in the matrix."""
        lips = self.ff.lips
        self.fl[:] = 0.0
        a_k, a_c, _ = self.matrix_coefficients
        self.n_lip = lips.linearise(self.xt, self.vt, self.fl, self.ffl, a_k, a_c)
        if self.n_lip:
            # the pushing pairs in the order the preconditioner's sweeps take them
            pairs, pblk, _ = lips.blocks()
            if self.porder.shape[0] < pairs.shape[0]:
                self.porder = np.zeros(pairs.shape[0], dtype=np.int64)
            self.n_porder = pair_order(pairs, pblk, self.n_lip, self.pcount, self.porder)

    def _lip_friction_applied(self, v):
        """ffl = the lip friction the step applied on its n+1 side: the linearised
        tangential dashpots at the new velocities v."""
        self.ffl[:] = 0.0
        if self.n_lip:
            self.ff.lips.friction_at(v, self.n_lip, self.ffl)

    def step(self, s, step_index, terms):
        """Advance ``s`` by dt in place; returns the ForceTerms of the new state."""
        ff, cons, dt, al = self.ff, self.cons, self.dt, self.alpha
        cons.apply()
        newmark_predict(s.x, s.v, s.a, dt, self.beta, self.gamma, self.xt, self.vt,
                        self.dx_unused)
        self.f_old[:] = s.f  # F_n (exact, incl. lips and friction at n)
        # friction applied over the step: alpha x friction at n + (1 - alpha) x friction of
        # the n+1 side (structure friction of the new multipliers, lips at the new state)
        axpby(al, ff.friction_state, 0.0, ff.friction_state, self.friction_applied)
        ff.friction.update()
        self.ffl[:] = 0.0
        self._lips_at_predictor()
        if not self.newton:
            # b = (1-alpha)[F0_n - K_n xt - C_n vt + lips(xt, vt) + friction] + alpha F_n,
            # with the element part (g) from the previous exact evaluation
            g, f_fric, applied = ff.predictor_forces()
            has_app = applied is not None
            # ... and the warm start: linear extrapolation of the acceleration
            hht_rhs(g, self.fl, f_fric, applied if has_app else self.fl, has_app,
                    self.f_old, al, self.b, s.a, self.a_prev)
            if cons.mount is None:
                self._solve(self.b, s.a)
                newmark_correct(self.xt, self.vt, s.a, dt, self.beta, self.gamma, s.x, s.v)
            else:
                self._solve_spring(s)
        else:
            self.a_prev[:] = s.a
            # lip forces are linearised about the predictors (their capped friction and
            # contact onset are not differentiable): fl - B a, B in the matrix, so the
            # residual Newton solves is smooth
            scale = 0.0
            pairs, pblk, _ = ff.lips.blocks()
            for it in range(self.newton_max_iter + 1):
                newmark_correct(self.xt, self.vt, s.a, dt, self.beta, self.gamma, s.x, s.v)
                self.forces(s.x, s.v, s.f, allow_break=False, terms=terms, lips=False)
                add_into(s.f, self.fl)
                residual_hht(self.mass, s.a, al, s.f, self.f_old, self.r)
                if self.n_lip:
                    pair_apply(pairs, pblk, self.n_lip, s.a, self.r)
                project(self.r, cons.ctype, cons.cnorm)
                rn = float(np.sqrt(np.sum(self.r * self.r)))
                scale = max(scale, float(np.sqrt(np.sum(s.f * s.f))),
                            float(np.sqrt(np.sum(self.f_old * self.f_old))))
                if rn <= self.newton_tol * scale + self.newton_floor:
                    break
                if it == self.newton_max_iter:
                    raise SolverDivergence(f"Newton did not converge in {self.newton_max_iter} "
                                           f"iterations (residual {rn:.3e} N, scale {scale:.3e} N)")
                self.da[:] = 0.0
                self.b[:] = self.r
                self._solve(self.b, self.da)
                add_into(s.a, self.da)
                self.newton_iterations += 1
        self._lip_friction_applied(s.v)
        add_into(self.ffl, ff.friction.force)
        axpby(1.0 - al, self.ffl, 1.0, self.friction_applied, self.friction_applied)
        s.t += dt
        # exact forces at the new state, failure rule applied; assembles the next matrix
        terms = self.forces(s.x, s.v, s.f, step=step_index, t=s.t, terms=terms, a=s.a)
        f_broken = ff.broken_force
        if f_broken is not None:
            # elements broken at the new state no longer push: take their (1 - alpha)
            # share out of a_{n+1}, so the next predictor does not carry them on, and
            # redo the next step's linearised force, which depends on a
            for d in range(2):
                s.a[:, d] -= (1.0 - al) * f_broken[:, d] / self.mass
            project(s.a, cons.ctype, cons.cnorm)
            if cons.mount is not None and cons.n_cand:
                # the contact nodes keep the structure's acceleration
                cons.set_body_components(cons.mount.q[cmount.A], s.a)
            if self.predictor is not None:
                # g redone around the rows of a that changed: the broken elements' nodes
                # and the constrained contact candidates (as the compiled loop does)
                broken = ff.bonds.elements[ff.bonds.breaks[-1][2]].ravel()
                cand = cons.cand[:cons.n_cand]
                changed = np.concatenate([broken, cand[cons.ctype[cand] != 0]])
                ff.bonds.predict_again(s.v, s.a, self.predictor, changed)
        return terms

    def after_contact(self, s):
        """The next step's matrix and linearised force ``g`` redone about the state the
        contact update left (one-solve scheme): that update puts the nodes found behind
        the structure back on it and removes their normal velocity and acceleration (and
        stops nodes that stick), after the step's exact evaluation assembled both about
        the state before it. Redone around the contact candidates (a superset of the nodes
        it changed) on the updates that changed a node, i.e. moved one back
        (``contact_out`` penetration > 0) or stopped one by an impulse (stick loss != 0):
        :meth:`~icelattice.forcefield.Bonds.reassemble_at`, the assembly's bits at the new
        state. The exact force F_n (its alpha share in the next step) stays the one before
        the update. Newton iterates to the exact state: nothing to do there. In both
        variants the elements' start state of the next step's dashpot books is redone
        around the candidates (:meth:`~icelattice.forcefield.Bonds.restart_books_at`)."""
        cons = self.cons
        if not cons.n_cand:
            return
        out = cons.contact_out
        if out[2] > 0.0 or out[4] != 0.0:
            cand = cons.cand[:cons.n_cand]
            self.ff.bonds.restart_books_at(s.x, s.v, cand)
            if self.predictor is not None:
                self.ff.bonds.reassemble_at(s.x, s.v, s.a, self.matrix_coefficients,
                                            self.predictor, cand)

    def compiled_loop(self, s, terms, books):
        """The compiled time loop of this run (:class:`~icelattice.integrators.hht_loop.
        HhtLoop`; ``books`` as :class:`~icelattice.integrators.loop_parts.CompiledLoop`
        takes them), for both variants: the one-solve step with a rigid or a
        spring-mounted structure (:meth:`_solve_spring` inside the loop), and the Newton
        iterations of ``hht-newton`` (rigid structure: it refuses a mount at set-up;
        :func:`icelattice.integrators.newton_step.newton_solve` inside the loop)."""
        from .hht_loop import HhtLoop

        return HhtLoop(self, s, terms, books)
