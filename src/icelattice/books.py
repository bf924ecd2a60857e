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
        self.midpoint = scene.integrator == "explicit"  # damping: midpoint, else trapezoid
        ke = kinetic_energy(s.v, model.mass)
        e0 = ke + terms.strain_J
        if self.mount is not None:
            e0 += self.mount.kinetic_J() + self.mount.spring_J()
        self.e0 = e0
        self.floor = energy_floor(scene)
        self.damp, self.fric, self.frac = 0.0, 0.0, terms.fracture_J
        self.impact, self.work = 0.0, 0.0
        self.p_damp_old = terms.damping_W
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
        self.damp += (0.5 * (self.p_damp_old + terms.damping_W) * self.dt
                      if not self.midpoint else terms.damping_W * self.dt)
        self.frac += terms.fracture_J
        # edge reactions (a = 0 there) and applied forces; friction as applied
        m = self.model
        work, fric = step_books(s.x, self.x_old, s.f, self.reaction_old, m.pushed,
                                self.integ.friction_applied, m.f_broken,
                                m.has_broken_force, self.applied, self.has_applied)
        self.work += work
        self.fric += fric
        self.p_damp_old = terms.damping_W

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
