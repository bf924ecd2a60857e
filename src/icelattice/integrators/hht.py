"""HHT-alpha implicit integration (paper section 3.2, eqs. 16-19).

``M a_{n+1} = (1-alpha) F_{n+1} + alpha F_n`` with Newmark updates,
``beta = (1+alpha)^2/4``, ``gamma = 1/2 + alpha``, alpha in [0, 1/3].

- ``newton=False``: the paper's one solve per step. ``F_{n+1}`` is linearised
  about state n with the element directions frozen,
  ``F0_n - K_n X_{n+1} - C_n V_{n+1}`` (eq. 19 *with* the ``(1-alpha) F0``
  term that eq. 18 carries), and the system matrix
  ``M + (1-alpha)(beta dt^2 K_n + gamma dt C_n)`` is the one assembled with
  the exact forces at the end of the previous step.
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
from ..forces import linearised_forces
from ..contact.lips import lip_friction_at, pair_apply, pair_diag
from ..linsolve import _NO_BLOCKS, _NO_ORDER, _NO_PAIRS, pair_order, pcg, pcg_pairs, project
from .kernels import add_into, axpby, hht_rhs, newmark_correct, newmark_predict, residual_hht


class SolverDivergence(RuntimeError):
    """The linear or Newton solve failed to converge."""


class HHT:
    """HHT-alpha stepper over a :class:`~icelattice.model.Model`."""

    def __init__(self, model, dt, alpha, *, newton=False, cg_tol=1e-10, cg_max_iter=500,
                 newton_tol=1e-8, newton_max_iter=20):
        if not (0.0 <= alpha <= 1.0 / 3.0 + 1e-12):
            raise ValueError(f"solver.alpha must be in [0, 1/3], got {alpha}")
        self.m = model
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
        if model.mount is not None:
            if newton:
                raise ValueError("structure.mount 'spring' is not available with integrator "
                                 "'hht-newton': allowed 'hht', 'explicit'")
            ms = model.mount
            # the structure's diagonal of the step's system
            self.s_ss = ms.mass_kg + (1.0 - alpha) * (self.beta * dt * dt * ms.stiffness_N_m
                                                      + self.gamma * dt * ms.damping_N_s_m)
            self.xs = np.zeros(1)
            self.a_s_prev = 0.0
            # load the bordered CG from numba's cache now, not in the timed loop
            d = np.zeros((n, 3))
            d[:, 0] = d[:, 2] = 1.0
            cmount.pcg_bordered(d, model.matrix.off, model.matrix.elements, _NO_PAIRS,
                                _NO_BLOCKS, _NO_ORDER, 0, model.ctype, model.cnorm,
                                np.zeros((n, 2)), np.zeros((n, 2)), 1e-8, 1, self.r, self.z,
                                self.p, self.q, self.dinv, ms.body_idx, ms.body_c, 0, 1.0, 0.0,
                                np.zeros(1))
            cmount.set_body_components(ms.body_idx, 0, model.cstate, model.cseg,
                                       model.normals, 0.0, np.zeros((n, 2)))

    def forces(self, x, v, f, **kw):
        """:meth:`~icelattice.model.Model.total_force` with this integrator's matrix and
        predictor coefficients (same keywords); every force evaluation of an HHT run goes
        through here, so the matrix of the step is assembled with the exact forces."""
        return self.m.total_force(x, v, f, matrix=self.matrix_coefficients,
                                  predictor=self.predictor, **kw)

    def init(self, s, terms):
        """Initial acceleration from ``M a0 = F0`` (constraints applied).

        Call after the first force evaluation; re-evaluates once so that the
        linearised force sees ``a0``.
        """
        m = self.m
        m.apply_constraints()
        for d in range(2):
            s.a[:, d] = s.f[:, d] / m.mass
        project(s.a, m.ctype, m.cnorm)
        self.a_prev[:] = s.a
        if m.mount is not None:
            self._mount_init(s)
        return self.forces(s.x, s.v, s.f, step=0, t=s.t, terms=terms, a=s.a)

    # -- spring-mounted structure ---------------------------------------------------------
    def _fric_x(self):
        m = self.m
        if not m.n_cand or m.scene.mu_structure == 0.0:
            return 0.0
        return cmount.friction_x(m.cand, m.n_cand, m.cstate, m.f_fric)

    def _mount_init(self, s):
        """A_0 from the structure's equation with its initial contact nodes as one body."""
        m = self.m
        ms = m.mount
        q = ms.q
        ms.books[1] = self._fric_x()
        q[cmount.W_DAMP] = q[cmount.W]
        cmount.body_accel(s.f, m.mass, m.cand, m.n_cand, m.cstate, m.cseg, m.normals,
                          ms.books[1], ms.mass_kg, ms.stiffness_N_m, ms.damping_N_s_m, q, s.a)
        self.a_s_prev = q[cmount.A]
        ms.books[3] = ms.damping_N_s_m * q[cmount.W] ** 2

    def _solve_spring(self, s):
        """The step's system with the structure's acceleration as an unknown
        (:func:`icelattice.contact.mount.pcg_bordered`); then the Newmark updates of the
        nodes and the structure."""
        m, dt, al = self.m, self.dt, self.alpha
        ms = m.mount
        q = ms.q
        k_s, c_s = ms.stiffness_N_m, ms.damping_N_s_m
        u_n, w_n, a_n = q[cmount.U], q[cmount.W], q[cmount.A]
        ut = u_n + dt * w_n + 0.5 * dt * dt * (1.0 - 2.0 * self.beta) * a_n
        wt = w_n + dt * (1.0 - self.gamma) * a_n
        fx_new = self._fric_x()  # structure friction of the n+1 side (lagged multipliers)
        fx_old = ms.books[1]
        b_s = ((1.0 - al) * (-k_s * ut - c_s * wt - fx_new)
               + al * (-k_s * u_n - c_s * w_n - fx_old))
        self.xs[0] = 2.0 * a_n - self.a_s_prev  # warm start, as the nodes'
        self.a_s_prev = a_n
        nb = cmount.body_modes(m.cand, m.n_cand, m.cstate, m.cseg, m.normals, ms.body_idx,
                               ms.body_c) if m.n_cand else 0
        mat = m.matrix
        if self.n_lip:
            lp = m.lips
            pair_diag(mat.diag, lp.pairs, lp.pblk, self.n_lip, self.diag_w)
            diag, pairs, pblk, porder, n_p = (self.diag_w, lp.pairs, lp.pblk, self.porder,
                                              self.n_porder)
        else:
            diag, pairs, pblk, porder, n_p = mat.diag, _NO_PAIRS, _NO_BLOCKS, _NO_ORDER, 0
        it, res = cmount.pcg_bordered(diag, mat.off, mat.elements, pairs, pblk, porder, n_p,
                                      m.ctype, m.cnorm, self.b, s.a, self.cg_tol,
                                      self.cg_max_iter, self.r, self.z, self.p, self.q,
                                      self.dinv, ms.body_idx, ms.body_c, nb, self.s_ss, b_s,
                                      self.xs)
        if it < 0:
            raise SolverDivergence(f"CG did not converge in {self.cg_max_iter} iterations "
                                   f"(relative residual {res:.2e})")
        self.cg_iterations += it
        a_new = float(self.xs[0])
        newmark_correct(self.xt, self.vt, s.a, dt, self.beta, self.gamma, s.x, s.v)
        u_new = ut + self.beta * dt * dt * a_new
        w_new = wt + self.gamma * dt * a_new
        # books: dashpot power by the trapezoid, as the lattice's; friction relative motion
        p_new = c_s * w_new * w_new
        ms.books[0] += 0.5 * (ms.books[3] + p_new) * dt
        ms.books[2] += (al * fx_old + (1.0 - al) * fx_new) * (u_new - u_n)
        ms.books[1] = fx_new
        ms.books[3] = p_new
        q[cmount.U], q[cmount.W], q[cmount.A] = u_new, w_new, a_new
        ms.place(m.segments)

    def _solve(self, rhs, x):
        m, mat = self.m, self.m.matrix
        if self.n_lip:
            lp = m.lips
            # the element matrix is re-assembled between Newton iterations: diagonal share
            # of the pairs each solve
            pair_diag(mat.diag, lp.pairs, lp.pblk, self.n_lip, self.diag_w)
            it, res = pcg_pairs(self.diag_w, mat.off, mat.elements, lp.pairs, lp.pblk,
                                self.porder, self.n_porder, m.ctype, m.cnorm, rhs, x,
                                self.cg_tol, self.cg_max_iter, self.r, self.z, self.p, self.q,
                                self.dinv)
        else:
            it, res = pcg(mat.diag, mat.off, mat.elements, m.ctype, m.cnorm, rhs, x,
                          self.cg_tol, self.cg_max_iter, self.r, self.z, self.p, self.q,
                          self.dinv)
        if it < 0:
            raise SolverDivergence(f"CG did not converge in {self.cg_max_iter} iterations "
                                   f"(relative residual {res:.2e})")
        self.cg_iterations += it
        return it

    def _lips_at_predictor(self):
        """Crack-lip forces at the Newmark predictors (xt, vt) into ``fl`` (friction also
        into ``ffl``), and their linearisation about them into the step's matrix: the lip
        springs, dashpots and (as tangential dashpots) friction act at the new state,
        implicitly, as the elements do. Sets ``n_lip``, the pairs in the matrix."""
        m = self.m
        self.fl[:] = 0.0
        a_k, a_c, _ = self.matrix_coefficients
        self.n_lip = m.lip_forces_implicit(self.xt, self.vt, self.fl, self.ffl, a_k, a_c)
        if self.n_lip:
            # the pushing pairs in the order the preconditioner's sweeps take them
            lp = m.lips
            if self.porder.shape[0] < lp.pairs.shape[0]:
                self.porder = np.zeros(lp.pairs.shape[0], dtype=np.int64)
            self.n_porder = pair_order(lp.pairs, lp.pblk, self.n_lip, self.pcount,
                                       self.porder)

    def _lip_friction_applied(self, v):
        """ffl = the lip friction the step applied on its n+1 side: the linearised
        tangential dashpots at the new velocities v."""
        self.ffl[:] = 0.0
        if self.n_lip:
            lp = self.m.lips
            lip_friction_at(v, lp.pairs, lp.pfr, self.n_lip, self.ffl)

    def step(self, s, step_index, terms):
        """Advance ``s`` by dt in place; returns the ForceTerms of the new state."""
        m, dt, al = self.m, self.dt, self.alpha
        m.apply_constraints()
        newmark_predict(s.x, s.v, s.a, dt, self.beta, self.gamma, self.xt, self.vt,
                        self.dx_unused)
        self.f_old[:] = s.f  # F_n (exact, incl. lips and friction at n)
        # friction applied over the step: alpha x friction at n + (1 - alpha) x friction of
        # the n+1 side (structure friction of the new multipliers, lips at the new state)
        axpby(al, m.friction_state, 0.0, m.friction_state, self.friction_applied)
        m.friction(m.f_fric)
        self.ffl[:] = 0.0
        self._lips_at_predictor()
        if not self.newton:
            # b = (1-alpha)[F0_n - K_n xt - C_n vt + lips(xt, vt) + friction] + alpha F_n,
            # with the element part (m.g) from the previous exact evaluation
            has_app = m.f_applied is not None
            # ... and the warm start: linear extrapolation of the acceleration
            hht_rhs(m.g, self.fl, m.f_fric, m.f_applied if has_app else self.fl, has_app,
                    self.f_old, al, self.b, s.a, self.a_prev)
            if m.mount is None:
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
            lp = m.lips
            for it in range(self.newton_max_iter + 1):
                newmark_correct(self.xt, self.vt, s.a, dt, self.beta, self.gamma, s.x, s.v)
                self.forces(s.x, s.v, s.f, allow_break=False, terms=terms, lips=False)
                add_into(s.f, self.fl)
                residual_hht(m.mass, s.a, al, s.f, self.f_old, self.r)
                if self.n_lip:
                    pair_apply(lp.pairs, lp.pblk, self.n_lip, s.a, self.r)
                project(self.r, m.ctype, m.cnorm)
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
        add_into(self.ffl, m.f_fric)
        axpby(1.0 - al, self.ffl, 1.0, self.friction_applied, self.friction_applied)
        s.t += dt
        # exact forces at the new state, failure rule applied; assembles the next matrix
        terms = self.forces(s.x, s.v, s.f, step=step_index, t=s.t, terms=terms, a=s.a)
        if m.has_broken_force:
            # elements broken at the new state no longer push: take their (1 - alpha)
            # share out of a_{n+1}, so the next predictor does not carry them on, and
            # redo the next step's linearised force, which depends on a
            for d in range(2):
                s.a[:, d] -= (1.0 - al) * m.f_broken[:, d] / m.mass
            project(s.a, m.ctype, m.cnorm)
            if m.mount is not None and m.n_cand:
                # the contact nodes keep the structure's acceleration
                cmount.set_body_components(m.cand, m.n_cand, m.cstate, m.cseg, m.normals,
                                           m.mount.q[cmount.A], s.a)
            if self.predictor is not None:
                c_x, c_v = self.predictor
                axpby(c_x[0], s.v, c_x[1], s.a, self.xt)  # predictor increment dx
                axpby(1.0, s.v, c_v, s.a, self.vt)  # velocity predictor
                linearised_forces(m.elements, m.k, m.c, m.l0, m.alive, m.u, m.length,
                                  self.xt, self.vt, m.g)
        return terms

    def after_contact(self, s):
        """Nothing to do: the matrix was assembled with the exact forces of the new state."""

    def compiled_loop(self, s, terms, books):
        """The compiled time loop of this run (:class:`~icelattice.integrators.hht_loop.
        HhtLoop`; ``books`` as :class:`~icelattice.integrators.loop_parts.CompiledLoop`
        takes them), or None where it does not apply: Newton iterations (``hht-newton``)
        and a spring-mounted structure keep the Python loop of
        :func:`icelattice.simulate.simulate`."""
        if self.newton or self.m.mount is not None:
            return None
        from .hht_loop import HhtLoop

        return HhtLoop(self, s, terms, books)
