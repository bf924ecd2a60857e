"""What a run keeps of its steps (an observer of the time loop): history rows,
snapshots, the peak and the thermo log.

:class:`Recorder` holds the history array (one row per ``solver.record_every``
steps, columns :data:`HISTORY_COLUMNS`), the snapshots ``(step, t, x)`` (x (N, 2) m)
at ``solver.n_snapshots`` evenly spaced steps plus the configuration at the peak
force, and the LAMMPS-style log (a header, a thermo line every ``n_steps // 20``
steps). The Python loop calls :meth:`Recorder.on_peak` and :meth:`Recorder.on_step`
after each step; the compiled loops (explicit, HHT) write history rows and the peak
and the thermo table themselves (at the steps :meth:`Recorder.thermo_due` names) and
share :meth:`Recorder.snapshot_due` and :func:`thermo_line`.
"""
from __future__ import annotations

import numpy as np

HISTORY_COLUMNS = [
    "time_s", "step", "edge_displacement_m", "force_normal_N", "force_tangential_N",
    "max_penetration_m", "n_contacts", "n_broken", "n_lip_contacts",
    "kinetic_energy_J", "strain_energy_J", "damping_dissipated_J", "friction_dissipated_J",
    "fracture_energy_J", "impact_dissipated_J", "external_work_J", "initial_energy_J",
    "energy_residual_J", "solver_iterations",
    "structure_displacement_m", "structure_velocity_m_s", "structure_kinetic_J",
    "structure_spring_J", "structure_damping_dissipated_J",
]
_RESID = HISTORY_COLUMNS.index("energy_residual_J")


def thermo_line(step, t, fnorm, n_broken, ke, strain, work, resid, iters) -> str:
    """One row of run.log's thermo table: step, time (s), structure force (N), broken
    elements, kinetic and strain energy, external work, the energy residual of the last
    history row (J), solver iterations so far."""
    return (f"{step:>8d} {t:>9.4f} {fnorm:>11.4e} {n_broken:>7d} {ke:>10.3e} {strain:>10.3e} "
            f"{work:>10.3e} {resid:>10.3e} "
            f"{iters:>6d}")


class Recorder:
    """History, snapshots, peak and log of a run of ``n_steps`` steps from state ``s``.

    ``books`` (:class:`icelattice.books.EnergyBooks`) gives the energy columns,
    ``bar`` (called with the step and a status text) is the progress bar."""

    def __init__(self, scene, model, integ, s, books, n_steps, bar):
        self.scene, self.model, self.integ, self.books = scene, model, integ, books
        self.n_steps = n_steps
        self.rec_every = scene.record_every
        self.hist = np.full((n_steps // self.rec_every + 2, len(HISTORY_COLUMNS)), np.nan)
        self.row = 0
        self.x_edge0 = s.x[model.pushed, 0].mean() if model.pushed.any() else 0.0
        self.snap_steps = set()
        if scene.n_snapshots > 0:
            self.snap_steps = {int(round(q))
                               for q in np.linspace(0, n_steps, scene.n_snapshots)}
        self.snapshots = []
        self.peak_force, self.peak_time, self.peak_step = 0.0, 0.0, 0
        self.peak_x = s.x.copy()
        dt = scene.dt_s
        self.log = [
            f"icelattice run: {scene.sheet.n_nodes} nodes, {scene.sheet.n_elements} elements, "
            f"integrator {scene.integrator}, alpha {scene.alpha:g}, dt {dt:.4e} s "
            f"(T_crit/{scene.t_crit_s / dt:.3g}), {n_steps} steps to t = {n_steps * dt:.4g} s, "
            f"v = {scene.velocity_m_s:g} m/s"]
        self.log.append(f"{'step':>8} {'time_s':>9} {'force_N':>11} {'broken':>7} "
                        f"{'KE_J':>10} {'SE_J':>10} {'work_J':>10} {'resid_J':>10} "
                        f"{'iters':>6}")
        self.thermo_every = max(1, n_steps // 20)
        self.bar = bar

    def iterations(self):
        return self.integ.cg_iterations + self.integ.newton_iterations

    def record(self, s, terms, step, fnorm, ftan, nc):
        """Write history row ``self.row`` from state ``s`` and advance it; returns the
        kinetic energy and the residual (J)."""
        m, b = self.model, self.books
        ke_now, resid, fric, struct = b.row(s, terms)
        self.hist[self.row] = (
            s.t, step, (s.x[m.pushed, 0].mean() - self.x_edge0) if m.pushed.any() else 0.0,
            fnorm, ftan, b.max_pen, nc, m.n_broken, terms.n_lip_contacts, ke_now,
            terms.strain_J, b.damp, fric, b.frac, b.impact, b.work, b.e0, resid,
            self.iterations()) + struct
        self.row += 1
        return ke_now, resid

    def start(self, s, terms):
        """Row 0 and snapshot 0: the initial state."""
        self.record(s, terms, 0, 0.0, 0.0, 0)
        self.snapshots.append((0, 0.0, s.x.copy()))

    def snapshot_due(self, step):
        return step in self.snap_steps

    def thermo_due(self, step):
        return step % self.thermo_every == 0 or step == self.n_steps

    def on_peak(self, step, s, fnorm):
        """Keep the configuration at the largest structure force (N) so far."""
        if fnorm > self.peak_force:
            self.peak_force, self.peak_time, self.peak_step = float(fnorm), s.t, step
            self.peak_x[:] = s.x

    def on_step(self, step, s, terms, fnorm, ftan, nc, ke_now):
        """After a checked step: the history row, snapshot, thermo line and progress bar
        that fall on ``step``."""
        if step % self.rec_every == 0 or step == self.n_steps:
            self.record(s, terms, step, fnorm, ftan, nc)
        if self.snapshot_due(step):
            self.snapshots.append((step, s.t, s.x.copy()))
        m = self.model
        if self.thermo_due(step):
            self.log.append(thermo_line(step, s.t, fnorm, m.n_broken, ke_now, terms.strain_J,
                                        self.books.work, self.hist[self.row - 1, _RESID],
                                        self.iterations()))
        self.bar(step, f"t={s.t:.3f}s F={fnorm / 1e6:.3f}MN broken={m.n_broken}")
