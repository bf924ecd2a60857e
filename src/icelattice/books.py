"""The energy books of a run and their divergence checks (an observer of the time loop).

:class:`EnergyBooks` accumulates, step by step, the energy terms listed in
:mod:`icelattice.simulate` (damping, friction, fracture, impact, external work; J),
keeps the initial energy ``e0`` (J) and checks after every step that the run is
finite and creates no more energy than ``solver.energy_tolerance`` of the energy put
in (:func:`residual_reason`, :func:`mechanical_reason` word the stop). The
arithmetic is that of the loop it came from, term by term in the same order, so a
run gives the same bits; the compiled loops
(:mod:`icelattice.integrators.explicit_loop`, :mod:`icelattice.integrators.hht_loop`,
their shared books in :mod:`icelattice.integrators.loop_parts`) keep the same books
inside numba and are seeded from :meth:`EnergyBooks.compiled_books`.

The dashpots' books
-------------------
HHT (alpha >= 0 here, Hilber's -alpha; ``gamma = 1/2 + alpha``, ``beta = (1 + alpha)^2/4``):
``M a_{k} = (1 - alpha) F_k + alpha F_{k-1} =: Ft_k`` and Newmark's
``dx = dt v_n + dt^2 ((1/2 - beta) a_n + beta a_{n+1})``, ``dv = dt ((1 - gamma) a_n + gamma
a_{n+1})``. So the kinetic energy changes by ``vbar^T M dv = dt vbar^T F_s`` (``vbar = (v_n +
v_{n+1})/2``) with ``F_s = (1 - gamma) Ft_n + gamma Ft_{n+1}``, the force the step applies.
Its dashpot part is ``-C ((1 - gamma) vt_n + gamma vt_{n+1})``, ``vt_k = (1 - alpha) v_k +
alpha v_{k-1}`` the velocity the equilibrium k sees (``vt_0 = v_0``: ``M a_0 = F_0``), and the
books take its work over the step's displacement,
``W_d = dx^T C ((1 - gamma) vt_n + gamma vt_{n+1})``; per element
``c dl ((1 - gamma) dvt_n + gamma dvt_{n+1})`` (:func:`icelattice.forces.dashpot_step_work`,
in the assembly's element pass), ``dl = l_{n+1} - l_n`` the elongation increment and
``dvt`` the alpha-shifted elongation rates.

- alpha = 0 (gamma = 1/2, beta = 1/4): ``dx = dt vbar``, so ``W_d = dt vbar^T C vbar = dt/4
  (v_n + v_{n+1})^T C (v_n + v_{n+1})``, the midpoint form; with ``M a_k = F_k`` and the
  strain energy changing by ``dx^T K xbar`` the books close exactly for linear springs and
  dashpots (``tests/test_hht_damping_books.py``: 1e-9 of E0, round-off). The trapezoid of the
  power booked before, ``dt/2 (P(v_n) + P(v_{n+1}))``, exceeds it by ``dt/4 dv^T C dv``:
  energy the residual showed as created (9 % of the work at damping ratio 5, step 1).
- alpha > 0: ``dx = dt vbar + (beta - gamma/2) dt^2 da = dt vbar + alpha^2 dt^2 da / 4 != dt
  vbar``. The displacement form is the consistent one: work is force times the displacement
  it acts along, and the springs' books (a function of x) change by their forces' work
  over that same dx; a velocity form ``dt vbar^T f`` would book the dashpot along a path the
  nodes did not take. The residual of a step is then ``(dt vbar - dx)^T F_s + dx^T (F_s^K -
  Fbar^K)`` (``F^K`` the spring forces, ``Fbar^K = -K xbar``): no dashpot term but through
  the shared kinematics, i.e. the scheme's numerical dissipation. Measured on one damped
  element at alpha = 0.1, damping ratio 0.01, omega dt = 0.5: negative throughout, the
  undamped amplification matrix's ``-sum (1 - |lambda|^2) E_k`` to 1.2 % (the test). At
  heavy damping (ratio >= 0.3, where the scheme's damping is negligible next to the
  dashpot's) a small positive part remains: at alpha = 0.1 <= 3e-4 E0 for damping ratio <= 2
  and omega dt <= 0.5 (a one-degree-of-freedom replica; there the old trapezoid gave up to
  7e-2 and the unshifted ``dx^T C vbar`` 5e-3; at alpha = 1/3 up to 4e-3, the trapezoid 7e-2).
- The lattice turns: ``dl`` is the element's exact elongation increment, ``dd . (d_n +
  d_{n+1}) / (l_n + l_{n+1})`` (``d`` the element vector), i.e. the relative displacement
  along the mean chord, and each elongation rate is taken at its own state's direction; the
  strain energy changes by ``k dl (dl_n + dl_{n+1})/2`` over the same increment, so spring
  and dashpot are booked over the elongation the spring's energy sees. Frozen directions
  (the state n's, as the linearised step uses) miss the turn to first order: 3.8e-5 of the
  dissipation on the heavily damped test sheet, where this rule and the midpoint-state
  form agree to 1.5e-6. The start state (``Bonds.bstart``: length, elongation rate,
  shifted rate) is that of the step's exact evaluation at n, its length redone where the
  contact update moved nodes (the rates stay: the alpha share is F_n before the update).
- Not changed: the crack lips' dashpots keep the trapezoid of their power (pairs come and
  go between steps); a spring-mounted structure's dashpot books ``C du (w_n + w_{n+1})/2``
  (the alpha = 0 form).

Explicit (velocity Verlet) books the midpoint power ``damping_W dt``: its dashpot acts at the
half-step velocity ``v_{n+1/2} = dx/dt``, so ``dt v_{n+1/2}^T C v_{n+1/2} = dx^T C v_{n+1/2}`` is
the work of the closing half-kick's dashpot force over the step's displacement. The opening
half-kick's force (at ``v_{n-1/2}``) differs from it by ``C du``, ``du = v_{n+1/2} - v_{n-1/2}``:
over a run that leaves a transient of order ``zeta omega dt`` of the energy and a systematic
excess ``dt/4 du^T C du``, second order in the velocity change. An isolated element at damping
ratio 0.5 and omega dt = 0.5 is flagged ``diverged`` at step 2 by it; on sheets, where the
explicit stability limit (which counts the dashpots) bounds omega dt, the residual stays far
below the energy tolerance (docs/model.md section 12: +8.2e-3 of the energy put in at damping
ratio 0.5, -3.3e-4 at 5 with a smaller dt). The displacement form used for HHT above cost the
explicit step 1.11x and was not better on those sheets; it is not used there.
"""
from __future__ import annotations

import math

import numpy as np

from .contact.mount import energies as mount_energies
from .integrators.kernels import kinetic_energy, step_books


class SimulationDiverged(RuntimeError):
    """A run produced NaN or gained energy it was not given."""

    def __init__(self, step, time_s, reason):
        super().__init__(f"diverged at step {step} (t = {time_s:.6g} s): {reason}")
        self.step = step
        self.time_s = time_s
        self.reason = reason


def residual_reason(resid, energy_in, scene) -> str:
    """Why a run stopped on its energy residual (J) against the energy put in (J)."""
    return (f"energy residual {resid:.4e} J (energy the integrator created) exceeds "
            f"solver.energy_tolerance = {scene.energy_tolerance:g} of the energy put in, "
            f"{energy_in:.4e} J")


def mechanical_reason(mech, energy_in, scene) -> str:
    """Why a run stopped on its mechanical energy (J) against the energy put in (J)."""
    return (f"mechanical energy {mech:.4e} J exceeds the energy put in {energy_in:.4e} J by "
            f"more than solver.energy_tolerance = {scene.energy_tolerance:g}")


def energy_floor(scene) -> float:
    """Absolute floor (J) of the energy-residual check: what a run may create before any
    fraction of the energy put in counts, so that the first steps of a run starting from
    rest (energy put in ~0) are not flagged. One element's strain energy at 1e-3 of its
    breaking elongation, ``k (1e-3 dl_lim)^2 / 2``: far below the energy of a single
    break, far above the round-off of the books. An unbreakable element (``dl_lim = inf``)
    counts with 1 % of its length (the paper's critical elongation), so the floor stays
    finite and the check stays on."""
    sh = scene.sheet
    if sh.n_elements == 0:
        return 1e-12
    dl = np.where(np.isfinite(sh.dl_lim_m), sh.dl_lim_m, 0.01 * sh.l0_m)
    return float(0.5 * np.max(sh.k_N_m) * (1e-3 * np.max(dl)) ** 2)


class EnergyBooks:
    """The run's energy accounts (J) after the initial forces ``terms`` at state ``s``.

    The loop calls :meth:`on_step` after each integrator step, :meth:`on_contact` with
    the structure-contact update, then :meth:`check` (raises
    :class:`SimulationDiverged`); :meth:`row` gives a history row's energy columns."""

    def __init__(self, scene, model, integ, s, terms):
        self.scene, self.model, self.integ = scene, model, integ
        self.mount = model.mount
        self.dt = scene.dt_s
        self.midpoint = scene.integrator == "explicit"  # damping: see the module docstring
        ke = kinetic_energy(s.v, model.mass)
        e0 = ke + terms.strain_J
        if self.mount is not None:
            e0 += self.mount.kinetic_J() + self.mount.spring_J()
        self.e0 = e0
        self.floor = energy_floor(scene)
        self.damp, self.fric, self.frac = 0.0, 0.0, terms.fracture_J
        self.impact, self.work = 0.0, 0.0
        self.p_damp_old = terms.lip_damping_W  # HHT: the lip dashpots' power (trapezoid)
        self.reaction_old = -s.f  # only the pushed rows are used
        self.x_old = s.x.copy()
        self.has_applied = model.f_applied is not None
        self.applied = model.f_applied if self.has_applied else np.zeros((model.n, 2))
        self.max_pen = 0.0  # m, largest penetration seen
        self.u_max, self.w_max = 0.0, 0.0  # max |u| (m), |w| (m/s) of a mounted structure

    def compiled_books(self):
        """The books' state as the compiled loops take it (they copy the
        accumulators and updates ``x_old``/``reaction_old`` in place)."""
        return dict(acc=dict(damp=self.damp, fric=self.fric, frac=self.frac,
                             impact=self.impact, work=self.work),
                    e0=self.e0, energy_floor=self.floor, x_old=self.x_old,
                    reaction_old=self.reaction_old, applied=self.applied)

    def on_step(self, s, terms):
        """Book the step just taken: damping, fracture, edge-reaction and applied-force
        work, friction as the integrator applied it."""
        if self.midpoint:  # explicit: the dashpot power at the half-step velocity
            self.damp += terms.damping_W * self.dt
        else:  # HHT: the element dashpots' work over the step, the lips' by the trapezoid
            self.damp += (terms.damping_step_J
                          + 0.5 * (self.p_damp_old + terms.lip_damping_W) * self.dt)
        self.frac += terms.fracture_J
        # edge reactions (a = 0 there) and applied forces; friction as applied
        m = self.model
        work, fric = step_books(s.x, self.x_old, s.f, self.reaction_old, m.pushed,
                                self.integ.friction_applied, m.f_broken,
                                m.has_broken_force, self.applied, self.has_applied)
        self.work += work
        self.fric += fric
        self.p_damp_old = terms.lip_damping_W

    def on_contact(self, s, pen, imp, stick):
        """Book the structure-contact update: impact and stick losses (J), the
        penetration (m)."""
        self.impact += imp
        self.fric += stick
        if pen > self.max_pen:
            self.max_pen = pen
        if imp or stick:
            self.x_old[:] = s.x

    def check(self, step, s, terms, fnorm):
        """Stop a run that is non-finite or created energy: NaN, and the residual and
        the mechanical energy against the energy put in. Returns the kinetic energy (J)."""
        scene, mnt = self.scene, self.mount
        ke_now = kinetic_energy(s.v, self.model.mass)
        mech = ke_now + terms.strain_J
        dissipated = self.damp + self.fric + self.frac + self.impact
        if mnt is not None:
            e_s, d_s = mount_energies(mnt.q, mnt.books, mnt.mass_kg, mnt.stiffness_N_m)
            mech += e_s
            dissipated += d_s
            self.u_max = max(self.u_max, abs(mnt.q[0]))
            self.w_max = max(self.w_max, abs(mnt.q[1]))
        if not math.isfinite(mech) or not math.isfinite(fnorm):
            raise SimulationDiverged(step, s.t, "non-finite state (NaN or inf)")
        e0 = self.e0
        energy_in = e0 + max(self.work, 0.0)
        resid = mech + dissipated - (e0 + self.work)
        if resid > scene.energy_tolerance * energy_in + self.floor:
            raise SimulationDiverged(step, s.t, residual_reason(resid, energy_in, scene))
        if mech > (1.0 + scene.energy_tolerance) * energy_in + self.floor:
            # more energy than was put in, whatever the books say (e.g. a dashpot
            # booked as negative damping pumping energy in)
            raise SimulationDiverged(step, s.t, mechanical_reason(mech, energy_in, scene))
        return ke_now

    def row(self, s, terms):
        """The energy columns of a history row: ``(ke, resid, friction, struct)`` with
        the kinetic energy and residual (J), the friction column (J, the mount's own
        friction included) and the structure's ``(u, w, kinetic, spring, damping)``."""
        mnt = self.mount
        ke_now = kinetic_energy(s.v, self.model.mass)
        if mnt is None:
            resid = (ke_now + terms.strain_J + self.damp + self.fric + self.frac
                     + self.impact) - (self.e0 + self.work)
            struct = (0.0, 0.0, 0.0, 0.0, 0.0)
            fric = self.fric + 0.0
        else:
            sk, ss, sd = mnt.kinetic_J(), mnt.spring_J(), float(mnt.books[0])
            resid = (ke_now + terms.strain_J + self.damp + self.fric + float(mnt.books[2])
                     + self.frac + self.impact + sk + ss + sd) - (self.e0 + self.work)
            struct = (float(mnt.q[0]), float(mnt.q[1]), sk, ss, sd)
            fric = self.fric + float(mnt.books[2])
        return ke_now, resid, fric, struct
