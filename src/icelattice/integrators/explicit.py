"""Explicit central-difference (velocity Verlet) integration.

``v_{n+1/2} = v_n + dt/2 a_n``, ``x_{n+1} = x_n + dt v_{n+1/2}``,
``a_{n+1} = M^-1 F(x_{n+1}, v_{n+1/2})`` (constraints projected out),
``v_{n+1} = v_{n+1/2} + dt/2 a_{n+1}``.

Conditionally stable: :func:`stable_time_step` computes the limit
``2/omega_max (sqrt(1 + zeta^2) - zeta)`` from the lattice's largest
eigenfrequency (sparse Lanczos on ``M^-1/2 K M^-1/2``), the crack-lip springs
counted, and the dashpots' damping ratio at that frequency; the stepper
refuses a larger dt.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..contact import mount as cmount
from .kernels import add_into, axpby, explicit_accel


class UnstableTimeStep(ValueError):
    """dt exceeds the explicit stability limit."""


def _element_matrix(n_nodes, elements, weights, directions):
    """Assembled sum_e w_e B_e^T (u u^T) B_e as scipy CSR (2N x 2N)."""
    ei, ej = elements[:, 0], elements[:, 1]
    ux, uy = directions[:, 0], directions[:, 1]
    blocks = np.stack([ux * ux, ux * uy, uy * ux, uy * uy], axis=1) * weights[:, None]
    rows, cols, vals = [], [], []
    for a_node, b_node, sign in ((ei, ei, 1), (ej, ej, 1), (ei, ej, -1), (ej, ei, -1)):
        for q, (r, c) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            rows.append(2 * a_node + r)
            cols.append(2 * b_node + c)
            vals.append(sign * blocks[:, q])
    rows, cols, vals = map(np.concatenate, (rows, cols, vals))
    return sp.csr_matrix((vals, (rows, cols)), shape=(2 * n_nodes, 2 * n_nodes))


def stable_time_step(positions_m, mass_kg, elements, k, c, alive=None, *, k_lip=0.0,
                     c_lip=0.0) -> float:
    """Largest stable central-difference dt (s) of the lattice.

    ``omega_max`` is the largest eigenfrequency of ``K x = omega^2 M x`` of the
    intact elements at ``positions_m``; ``zeta`` the dashpots' modal damping
    ratio at omega_max, bounded by ``omega_max max(c/k) / 2``.

    With crack lips (``k_lip`` > 0, N/m; ``c_lip`` N s/m), every element counts with
    ``max(k, k_lip)`` (the damping ratio bound with the larger of max(c/k) and
    c_lip/k_lip): a broken element's two lips, when they
    touch, act along the same node pair with the lip spring instead of the element, never
    both. So ``K_env = sum_e max(k_e, k_lip) u u^T`` dominates (in the Loewner order) the
    stiffness of every state in which each lattice pair carries its element, its lip spring
    or nothing, and its limit is safe for all of them (at the reference geometry, as the
    lattice's own limit; lips of nodes never joined, across moved fragments, are not
    covered).
    """
    if alive is None:
        alive = np.ones(elements.shape[0], dtype=bool)
    keep = alive != 0
    # damping ratio at omega_max: bounded by omega max(c/k) / 2 over every dashpot present
    ratio = float(np.max(c[keep] / k[keep])) if keep.any() else 0.0
    if k_lip > 0.0:
        keep = np.ones(elements.shape[0], dtype=bool)  # any element may become a lip
        k = np.maximum(k, k_lip)
        ratio = max(ratio, c_lip / k_lip)
    el = elements[keep]
    d = positions_m[el[:, 1]] - positions_m[el[:, 0]]
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    kk = _element_matrix(positions_m.shape[0], el, k[keep], u)
    minv = 1.0 / np.sqrt(np.repeat(mass_kg, 2))
    a = sp.diags(minv) @ kk @ sp.diags(minv)
    if a.shape[0] <= 400:
        lam = float(np.linalg.eigvalsh(a.toarray()).max())
    else:
        # a fixed start vector: ARPACK's own is drawn from a generator that persists across
        # calls, so the n-th limit computed in a process (and a dt capped at it) would depend
        # on how many came before it, i.e. on how runs are batched into jobs
        v0 = np.random.default_rng(0).standard_normal(a.shape[0])
        lam = float(spla.eigsh(a, k=1, which="LA", tol=1e-6, v0=v0,
                               return_eigenvectors=False)[0])
    omega = np.sqrt(max(lam, 1e-300))
    zeta = 0.5 * omega * ratio
    return float(2.0 / omega * (np.sqrt(1.0 + zeta * zeta) - zeta))


def scene_time_step_limit(scene) -> float:
    """The explicit limit (s) of ``scene``: its sheet's lattice, and the crack-lip springs
    if the scene models them (see :func:`stable_time_step`)."""
    sh = scene.sheet
    lips = scene.lips_enabled and scene.k_lip_N_m > 0.0
    return stable_time_step(sh.positions_m, sh.mass_kg, sh.elements, sh.k_N_m, sh.c_N_s_m,
                            k_lip=scene.k_lip_N_m if lips else 0.0,
                            c_lip=scene.c_lip_N_s_m if lips else 0.0)


class Explicit:
    """Velocity-Verlet stepper over a :class:`~icelattice.model.Model`: it calls the model's
    force field (``ff``, :class:`~icelattice.forcefield.ForceField`) and constraint set
    (``cons``, :class:`~icelattice.contact.constraints.ConstraintSet`) and reads no model
    array."""

    def __init__(self, model, dt, dt_limit=None):
        self.dt_limit = dt_limit if dt_limit is not None else scene_time_step_limit(model.scene)
        if dt > self.dt_limit:
            raise UnstableTimeStep(
                f"explicit time step {dt:.4e} s exceeds the stability limit {self.dt_limit:.4e} s "
                f"of this lattice (solver.dt_factor = {dt / model.scene.t_crit_s:.4g}; the limit is "
                f"dt_factor <= {self.dt_limit / model.scene.t_crit_s:.4g}); use a smaller "
                f"solver.dt_factor or integrator hht")
        mount = model.constraints.mount
        if mount is not None:
            # the structure on its spring alone (the body of it and its contact nodes is
            # heavier, so slower): central differences need omega dt < 2 (damped: less)
            ms = mount
            om = 2.0 * np.pi * ms.natural_frequency_Hz
            z = ms.damping_N_s_m / (2.0 * np.sqrt(ms.stiffness_N_m * ms.mass_kg))
            limit = 2.0 / om * (np.sqrt(1.0 + z * z) - z)
            if dt > limit:
                raise UnstableTimeStep(
                    f"explicit time step {dt:.4e} s exceeds the stability limit {limit:.4e} s of "
                    f"the spring-mounted structure (sqrt(structure.stiffness_N_m / "
                    f"structure.mass_kg) = {om:.4g} rad/s); use a heavier or softer mount, a "
                    f"smaller solver.dt_factor or integrator hht")
        self.m = model
        self.ff = model.forcefield
        self.cons = model.constraints
        self.mass = self.ff.mass  # (N,) kg
        self.dt = float(dt)
        self.vh = np.zeros((model.n, 2))
        # the friction (N, (N, 2)) this integrator applied over the last step, for the
        # energy books: the mean of the lagged friction at x_n and at x_{n+1}
        self.friction_applied = np.zeros((model.n, 2))
        self.cg_iterations = 0
        self.newton_iterations = 0

    def forces(self, x, v, f, **kw):
        """:meth:`~icelattice.forcefield.ForceField.forces` (same keywords): forces only,
        no matrix (the explicit step assembles none)."""
        return self.ff.forces(x, v, f, **kw)

    def init(self, s, terms):
        cons = self.cons
        cons.apply()
        explicit_accel(s.f, self.mass, cons.ctype, cons.cnorm, s.a)
        if cons.mount is not None:
            q = cons.mount.q
            q[cmount.W_DAMP] = q[cmount.W]
            self._mount_accel(s.f, s.a)
            cons.mount.books[1] = self.ff.friction.x_component()
        return terms

    # -- spring-mounted structure ---------------------------------------------------------
    def _mount_accel(self, f, a, fric_x=None):
        """a (projected f/m on entry) and the structure's A, the contact nodes and the
        structure as one body (:meth:`~icelattice.contact.constraints.ConstraintSet.
        body_accel`)."""
        fx = self.ff.friction.x_component() if fric_x is None else fric_x
        self.cons.body_accel(f, self.mass, fx, a)

    def _step_spring(self, s, step_index, terms):
        """:meth:`step` with the structure on its spring: velocity Verlet for the body of the
        structure and its contact nodes (the contact nodes' constrained components follow
        the structure, so a node in contact stays on the moving surface). The dashpot sees
        the half-step velocity, as the lattice's; the books are the structure's
        (:class:`icelattice.contact.mount.MountState`)."""
        ff, cons, dt, mass = self.ff, self.cons, self.dt, self.mass
        ms = cons.mount
        cons.apply()
        axpby(1.0, s.v, 0.5 * dt, s.a, self.vh)
        axpby(1.0, s.x, dt, self.vh, s.x)
        cmount.verlet_drift(ms.q, dt, cons.segments, ms.segments0)
        s.t += dt
        ff.friction.update()
        self.friction_applied[:] = ff.friction_state
        terms = self.forces(s.x, self.vh, s.f, step=step_index, t=s.t, terms=terms)
        axpby(0.5, self.friction_applied, 0.5, ff.friction_state, self.friction_applied)
        fx = ff.friction.x_component()
        f_broken = ff.broken_force
        if f_broken is not None:
            add_into(s.f, f_broken)
            explicit_accel(s.f, mass, cons.ctype, cons.cnorm, s.a)
            self._mount_accel(s.f, s.a, fx)
            axpby(1.0, self.vh, 0.5 * dt, s.a, s.v)
            cmount.verlet_close(ms.q, ms.books, ms.damping_N_s_m, dt, fx)
            s.f -= f_broken
            explicit_accel(s.f, mass, cons.ctype, cons.cnorm, s.a)
            self._mount_accel(s.f, s.a, fx)
            return terms
        explicit_accel(s.f, mass, cons.ctype, cons.cnorm, s.a)
        self._mount_accel(s.f, s.a, fx)
        axpby(1.0, self.vh, 0.5 * dt, s.a, s.v)
        cmount.verlet_close(ms.q, ms.books, ms.damping_N_s_m, dt, fx)
        return terms

    def step(self, s, step_index, terms):
        ff, cons, dt, mass = self.ff, self.cons, self.dt, self.mass
        if cons.mount is not None:
            return self._step_spring(s, step_index, terms)
        cons.apply()
        axpby(1.0, s.v, 0.5 * dt, s.a, self.vh)
        axpby(1.0, s.x, dt, self.vh, s.x)
        s.t += dt
        ff.friction.update()
        self.friction_applied[:] = ff.friction_state  # friction of x_n: its half of this step
        terms = self.forces(s.x, self.vh, s.f, step=step_index, t=s.t, terms=terms)
        axpby(0.5, self.friction_applied, 0.5, ff.friction_state, self.friction_applied)
        f_broken = ff.broken_force
        if f_broken is not None:
            # elements that broke at x_{n+1} still act in the closing half-kick of this
            # step (they were intact over it); the next step starts without them
            add_into(s.f, f_broken)
            explicit_accel(s.f, mass, cons.ctype, cons.cnorm, s.a)
            axpby(1.0, self.vh, 0.5 * dt, s.a, s.v)
            s.f -= f_broken
            explicit_accel(s.f, mass, cons.ctype, cons.cnorm, s.a)
            return terms
        explicit_accel(s.f, mass, cons.ctype, cons.cnorm, s.a)
        axpby(1.0, self.vh, 0.5 * dt, s.a, s.v)
        return terms

    def compiled_loop(self, s, terms, books):
        """The compiled time loop of this run
        (:class:`~icelattice.integrators.explicit_loop.ExplicitLoop`, see there for
        ``books``), rigid or spring-mounted structure (:meth:`_step_spring` and
        :meth:`after_contact` inside the loop)."""
        from .explicit_loop import ExplicitLoop

        return ExplicitLoop(self, s, terms, books)

    def after_contact(self, s):
        cons = self.cons
        if cons.mount is not None and cons.mount_changes:
            # the contact sets changed the body: a_{n+1} and A of the new sets (only the
            # candidates' constraints changed)
            cons.candidate_accel(s.f, self.mass, s.a)
            self._mount_accel(s.f, s.a)
