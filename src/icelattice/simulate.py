"""The time loop: integrate a scene, keep the energy books, record the history.

``simulate(scene)`` returns a :class:`Result` with the history (one row per
recorded step), the breaks, snapshots for crack-pattern pictures, a one-row
summary and a LAMMPS-style log. Energy terms (see docs/model.md, "12. Energy
books"; the columns in docs/data-contract.md, "history.parquet"), each from its
own mechanism:

- kinetic ``sum m v^2/2``; strain: intact elements plus lip springs;
- damping: time integral of the dashpot power ``sum c (dv.u)^2`` (trapezoid,
  midpoint for the explicit scheme);
- friction: minus the work of the friction forces (structure friction of the
  slipping nodes, crack-lip friction) as the integrator applied them over each
  step, and the kinetic energy removed when a contact node is caught sticking;
- fracture: strain energy held by elements when they broke;
- impact: kinetic energy removed where contact removes normal velocity;
- external work: work of the reactions on the prescribed edge
  (``R = -F`` on its nodes, trapezoid over each step's displacement) and of
  constant applied forces, if the scene has any;
- residual: ``everything above - (initial energy + work)``: the energy the
  integrator itself added, negative where it dissipated (alpha > 0).

A run that produces NaN, or whose energy residual (energy the integrator
created) exceeds ``solver.energy_tolerance`` of the energy put in (initial
energy plus the external work done so far, plus a small floor), stops with
:class:`SimulationDiverged` naming the step, time and reason.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .books import EnergyBooks, SimulationDiverged, mechanical_reason, residual_reason
from .integrators.explicit import Explicit
from .integrators.hht import HHT, SolverDivergence
from .model import ForceTerms, Model, State
from .recording import HISTORY_COLUMNS, Recorder, thermo_line
from .scene import Scene, refuse_push_into_structure
from .psd import dominant_frequency

__all__ = ["HISTORY_COLUMNS", "Result", "SimulationDiverged", "initial_state",
           "make_integrator", "simulate", "vibration_summary"]


@dataclass
class Result:
    history: pd.DataFrame
    breaks: pd.DataFrame
    snapshots: pd.DataFrame
    summary: dict
    log: list[str] = field(default_factory=list)
    status: str = "ok"
    error: str = ""


class _Progress:
    """The run's progress bar (tqdm) on a terminal; silent otherwise (logs, pipes, jobs).

    Called with the step just done; updates the bar at most every 0.25 s (tqdm's
    ``mininterval``), so its cost per step is one comparison."""

    def __init__(self, total, enabled):
        self.total = max(total, 1)
        self.bar = None
        self.done = 0
        self.next_check = 0.0
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit="step", mininterval=0.25, leave=True,
                            dynamic_ncols=True, file=sys.stderr)

    def __call__(self, n, extra=""):
        if self.bar is None:
            return
        now = time.monotonic()
        if now < self.next_check and n < self.total:
            return
        self.next_check = now + 0.25
        self.bar.set_postfix_str(extra, refresh=False)
        self.bar.update(n - self.done)
        self.done = n

    def close(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def make_integrator(scene: Scene, model: Model):
    if scene.integrator == "explicit":
        if scene.dt_limit_s is not None:  # computed by scene.capped_explicit_step
            return Explicit(model, scene.dt_s, dt_limit=scene.dt_limit_s)
        return Explicit(model, scene.dt_s)
    if scene.integrator in ("hht", "hht-newton"):
        return HHT(model, scene.dt_s, scene.alpha, newton=scene.integrator == "hht-newton",
                   cg_tol=scene.cg_tol, cg_max_iter=scene.cg_max_iter,
                   newton_tol=scene.newton_tol, newton_max_iter=scene.newton_max_iter)
    raise ValueError(f"solver.integrator must be one of 'hht', 'hht-newton', 'explicit', "
                     f"got {scene.integrator!r}")


def initial_state(scene: Scene, model: Model, x0=None, v0=None) -> State:
    n = model.n
    x = scene.sheet.positions_m.copy() if x0 is None else np.array(x0, dtype=float)
    if v0 is not None:
        v = np.array(v0, dtype=float)
    else:
        v = np.zeros((n, 2))
        if scene.initial_motion == "sheet":
            v[:, 0] = scene.velocity_m_s
        else:
            v[model.pushed, 0] = scene.velocity_m_s
    return State(0.0, x, v, np.zeros((n, 2)), np.zeros((n, 2)))


def simulate(scene: Scene, *, progress: bool = False, x0=None, v0=None,
             raise_on_divergence: bool = True, n_steps: int | None = None,
             observer=None, mount0=None, compiled: bool | None = None) -> Result:
    """Integrate ``scene`` to its end time (or ``n_steps``); see the module docstring.

    ``x0, v0`` (N, 2) override the initial positions/velocities (tests use them
    for free vibration). With ``raise_on_divergence=False`` a diverged run
    returns its history up to the failure with ``status = "diverged"``.
    ``observer(step, state, model)``, if given, is called after every step
    (contact sets updated, before the divergence checks); tests use it to look
    at every step's contact state. It must not change the state. ``mount0 = (u0, w0)``
    (m, m/s) is the initial state of a spring-mounted structure (default at rest).

    ``compiled``: a run with no ``observer`` steps in a compiled loop, with the
    integrators ``explicit`` (:mod:`icelattice.integrators.explicit_loop`) and ``hht``
    (:mod:`icelattice.integrators.hht_loop`), rigid or spring-mounted structure, and
    ``hht-newton`` (rigid: the same loop with :mod:`icelattice.integrators.newton_step`);
    Python is entered only for the progress bar and the end (the loop writes the thermo
    log's rows and the snapshots into buffers, read after each call), and the
    bits are those of the Python loop here. None (default): the compiled loop where it
    applies (every run without an ``observer``); False: the Python loop always (the
    reference); True: the compiled loop, or a ValueError where it does not apply.

    A run whose pushed edge would reach the structure is refused before anything is set up
    (:func:`icelattice.scene.refuse_push_into_structure`, a one-line ConfigError).

    The loop: the integrator's step, the structure contact, then the observers: the
    energy books (:class:`icelattice.books.EnergyBooks`, which also stop a diverging
    run) and the recorder (:class:`icelattice.recording.Recorder`: history rows,
    snapshots, the peak, the thermo log, the progress bar).
    """
    t_setup = time.perf_counter()
    dt = scene.dt_s
    if n_steps is None:
        n_steps = int(math.ceil(scene.end_time_s / dt - 1e-9))
    refuse_push_into_structure(scene, n_steps)  # the pushed edge must stop short of the structure
    model = Model(scene, implicit=scene.integrator != "explicit")
    integ = make_integrator(scene, model)
    s = initial_state(scene, model, x0, v0)
    mnt = model.mount
    if mnt is not None and mount0 is not None:
        mnt.q[0], mnt.q[1] = float(mount0[0]), float(mount0[1])
        mnt.place(model.segments)
    terms = ForceTerms()
    terms = integ.forces(s.x, s.v, s.f, step=0, t=0.0, terms=terms)
    model.refresh_candidates(s.x, force=True)
    terms = integ.init(s, terms) or terms
    books = EnergyBooks(scene, model, integ, s, terms)
    bar = _Progress(n_steps, progress)
    rec = Recorder(scene, model, integ, s, books, n_steps, bar)
    rec.start(s, terms)
    loop = None
    if compiled is not False and observer is None and hasattr(integ, "compiled_loop"):
        loop = integ.compiled_loop(s, terms, dict(
            books.compiled_books(), p_damp_old=books.p_damp_old, peak_x=rec.peak_x, hist=rec.hist, row=rec.row,
            x_edge0=rec.x_edge0, n_steps=n_steps, record_every=rec.rec_every,
            thermo_every=rec.thermo_every, snap_steps=[q for q in rec.snap_steps if q >= 1]))
    if compiled and loop is None:
        raise ValueError(f"simulate(compiled=True): no compiled loop for integrator "
                         f"{scene.integrator!r}" + (" with an observer" if observer else ""))
    if loop is not None:
        loop.advance(0)  # dispatch now (numba cache load or compile), not in the timed loop
    status, error = "ok", ""
    t_loop = time.perf_counter()
    step = 0
    try:
        if loop is not None:
            _run_compiled(loop, n_steps, rec, scene)
        else:  # the Python loop (the reference): observers, compiled=False
            for step in range(1, n_steps + 1):
                terms = _integrator_step(integ, s, step, terms, dt)
                books.on_step(s, terms)
                # structure contact: multipliers, active sets, new contacts
                model.refresh_candidates(s.x)
                fnorm, ftan, pen, imp, stick, nc = model.update_contacts(s)
                books.on_contact(s, pen, imp, stick)
                integ.after_contact(s)
                if observer is not None:
                    observer(step, s, model)
                rec.on_peak(step, s, fnorm)
                ke_now = books.check(step, s, terms, fnorm)
                rec.on_step(step, s, terms, fnorm, ftan, nc, ke_now)
    except SimulationDiverged as exc:
        if loop is not None:
            step = loop.step
        if raise_on_divergence:
            raise
        status, error = "diverged", str(exc)
        rec.log.append(f"DIVERGED: {exc}")
    except Exception as exc:  # solver failures become a failed, recorded run
        if loop is not None:
            step = loop.step
        if raise_on_divergence:
            raise
        status, error = "failed", f"{type(exc).__name__}: {exc}"
        rec.log.append(f"FAILED at step {step}: {error}")
    runtime = time.perf_counter() - t_loop
    bar.close()
    if loop is not None:
        step, rec.row = loop.step, loop.row
        rec.peak_force, rec.peak_time = loop.value("peak"), loop.value("peak_t")
        rec.peak_step, books.max_pen = loop.peak_step, loop.value("max_pen")
        if mnt is not None:  # the vibration summary's inputs, kept by the loop
            books.u_max, books.w_max = loop.value("u_max"), loop.value("w_max")
    return _finish(scene, model, integ, s, books, rec, step, status, error, runtime,
                   t_loop - t_setup)


def _integrator_step(integ, s, step, terms, dt):
    """One step of ``integ``; a failed implicit solve raises :class:`SimulationDiverged`."""
    try:
        return integ.step(s, step, terms)
    except SolverDivergence as exc:
        finite = bool(np.isfinite(s.x).all() and np.isfinite(s.v).all()
                      and np.isfinite(s.a).all())
        raise SimulationDiverged(step, s.t + dt, "non-finite state (NaN or inf)" if not finite
                                 else f"the implicit solve failed: {exc}") from None


def _finish(scene, model, integ, s, books, rec, step, status, error, runtime,
            setup_s) -> Result:
    """The run's frames, summary and closing log line after its last step ``step``."""
    dt = scene.dt_s
    steps_done = step if status == "ok" else step - 1
    history = pd.DataFrame(rec.hist[:rec.row], columns=HISTORY_COLUMNS)
    for col in ("step", "n_contacts", "n_broken", "n_lip_contacts", "solver_iterations"):
        history[col] = history[col].astype(np.int64)
    breaks = _breaks_frame(model, scene)
    peak_force, peak_time, peak_step = rec.peak_force, rec.peak_time, rec.peak_step
    snapshots = rec.snapshots
    snapshots.append((peak_step, peak_time, rec.peak_x))
    snap = _snapshots_frame(snapshots, peak_step)
    last = history.iloc[-1]
    work = float(last["external_work_J"] + last["initial_energy_J"])
    summary = dict(
        peak_force_N=peak_force, time_of_peak_s=peak_time, n_broken=model.n_broken,
        n_nodes=scene.sheet.n_nodes, n_elements=scene.sheet.n_elements, n_steps=int(steps_done),
        runtime_s=runtime, time_per_step_s=runtime / max(steps_done, 1),
        setup_s=setup_s, integrator=scene.integrator, alpha=scene.alpha,
        dt_s=dt, dt_factor=dt / scene.t_crit_s, spacing_m=scene.sheet.spacing_m,
        velocity_m_s=scene.velocity_m_s, end_time_s=float(s.t),
        max_penetration_m=books.max_pen, final_force_normal_N=float(last["force_normal_N"]),
        energy_residual_J=float(last["energy_residual_J"]),
        energy_residual_rel=float(last["energy_residual_J"]) / work if work > 0 else 0.0,
        solver_iterations_per_step=(integ.cg_iterations + integ.newton_iterations)
        / max(steps_done, 1),
        lip_list_builds=model.lips.n_builds, status=status, reason=error,
        **vibration_summary(history, scene, books.u_max, books.w_max),
    )
    log = rec.log
    log.append(f"done: {steps_done} steps in {runtime:.3f} s ({1e6 * summary['time_per_step_s']:.1f} "
               f"us/step), peak {peak_force:.4e} N at {peak_time:.4f} s, {model.n_broken} broken, "
               f"energy residual {summary['energy_residual_J']:.4e} J "
               f"({100 * summary['energy_residual_rel']:.3f} % of the work)")
    return Result(history, breaks, snap, summary, log, status, error)


def _run_compiled(loop, n_steps, rec, scene):
    """Drive the compiled loop ``loop`` (a
    :class:`~icelattice.integrators.loop_parts.CompiledLoop`: explicit or HHT) to
    ``n_steps``: it returns to Python for the end and each progress-bar tick (a step
    budget of about 0.25 s per call, on a terminal only); a divergence or a failed
    solve raises :class:`SimulationDiverged` as the Python loop does. The
    loop writes the history rows, the thermo table, the snapshots and the peak itself;
    after each call ``rec`` (a :class:`~icelattice.recording.Recorder`) takes the
    snapshots and the log lines of the thermo rows it wrote (also before a divergence
    is raised). A return costs ~0.1-0.4 ms of Python on cold caches: a 300-step run
    returning for each of its 5 snapshots spent ~4 % of its time there."""
    from .integrators import loop_parts as lp

    bar = rec.bar
    budget = n_steps if bar.bar is None else 16
    step = done = 0
    logged = taken = 0
    s = loop.s
    while step < n_steps:
        stop = min(n_steps, step + budget)
        t0 = time.monotonic()
        code = loop.advance(stop)
        step = loop.step
        logged = _log_thermo_rows(loop, rec, logged)
        for k in range(taken, loop.n_snapshots):  # rows of the loop's buffer, not copies
            rec.snapshots.append((int(loop.snap_steps[k]), float(loop.snap_t[k]),
                                  loop.snap_x[k]))
        taken = loop.n_snapshots
        if code != lp.REACHED:
            t_stop = s.t
            if code in (lp.CG_FAILED, lp.NEWTON_FAILED):  # as _integrator_step words it
                reason, t_stop = loop.failure_reason(code), s.t + scene.dt_s
            elif code == lp.NON_FINITE:
                reason = "non-finite state (NaN or inf)"
            elif code == lp.RESIDUAL:
                reason = residual_reason(loop.value("resid"), loop.value("energy_in"), scene)
            else:
                reason = mechanical_reason(loop.value("mech"), loop.value("energy_in"), scene)
            raise SimulationDiverged(step, t_stop, reason)
        if bar.bar is not None:
            bar(step, f"t={s.t:.3f}s F={loop.value('fnorm') / 1e6:.3f}MN "
                      f"broken={loop.n_broken}")
            took = time.monotonic() - t0
            if took > 0.0:  # about 0.25 s of stepping per call
                budget = max(1, min(n_steps, int(0.25 * (step - done) / took)))
        done = step


def _log_thermo_rows(loop, rec, logged: int) -> int:
    """The log lines of the compiled loop's thermo rows ``logged`` to ``loop.n_thermo``
    into ``rec.log``; returns ``loop.n_thermo``."""
    from .integrators import loop_parts as lp

    n = loop.n_thermo
    for r in loop.thermo[logged:n].tolist():  # Python floats format ~1.5x faster
        rec.log.append(thermo_line(int(r[lp.T_STEP]), r[lp.T_T], r[lp.T_FNORM],
                                   int(r[lp.T_N_BROKEN]), r[lp.T_KE], r[lp.T_STRAIN],
                                   r[lp.T_WORK], r[lp.T_RESID], int(r[lp.T_ITERS])))
    return n


def vibration_summary(history: pd.DataFrame, scene: Scene, u_max: float, w_max: float) -> dict:
    """Summary columns of the structure's motion (every run; a rigid one has zeros and a
    NaN structure frequency): max |u| (m) and |w| (m/s) over every step, the dominant
    frequencies (Hz) of the contact force and of the structure displacement (Welch, from
    the first contact on, mean removed: :func:`icelattice.psd.dominant_frequency`) and
    max |w| / the ice velocity."""
    t = history["time_s"].to_numpy()
    fn = history["force_normal_N"].to_numpy()
    spring = scene.mount == "spring"
    seg = scene.psd_segment_s
    return dict(
        structure_displacement_max_m=float(u_max),
        structure_velocity_max_m_s=float(w_max),
        force_frequency_Hz=dominant_frequency(t, fn, fn, seg),
        structure_frequency_Hz=(dominant_frequency(
            t, history["structure_displacement_m"].to_numpy(), fn, seg) if spring
            else float("nan")),
        structure_velocity_ratio=(float(w_max) / scene.velocity_m_s
                                  if scene.velocity_m_s > 0 else float("nan")),
    )


def _breaks_frame(model: Model, scene: Scene) -> pd.DataFrame:
    """One row per break of ``model.breaks`` (entries of one step, step and time scalars,
    or of a compiled loop's call, step and time one per break)."""
    rows_step, rows_t, rows_e, rows_mid = [], [], [], []
    for step, t, idx, mid in model.breaks:
        rows_step.append(np.broadcast_to(np.asarray(step, dtype=np.int64), idx.shape))
        rows_t.append(np.broadcast_to(np.asarray(t, dtype=np.float64), idx.shape))
        rows_e.append(idx)
        rows_mid.append(mid)
    if rows_e:
        e = np.concatenate(rows_e)
        st = np.concatenate(rows_step)
        tt = np.concatenate(rows_t)
        mid = np.concatenate(rows_mid)
    else:
        e = np.zeros(0, dtype=np.int64)
        st = np.zeros(0, dtype=np.int64)
        tt = np.zeros(0)
        mid = np.zeros((0, 2))
    el = scene.sheet.elements[e]
    # position of the break: the element's midpoint in the current configuration
    return pd.DataFrame({"time_s": tt, "step": st.astype(np.int64), "element": e.astype(np.int64),
                         "i": el[:, 0].astype(np.int64), "j": el[:, 1].astype(np.int64),
                         "x_m": mid[:, 0], "y_m": mid[:, 1],
                         "weak": scene.sheet.weak[e]})


def _snapshots_frame(snapshots, peak_step) -> pd.DataFrame:
    frames = []
    for q, (step, t, x) in enumerate(snapshots):
        frames.append(pd.DataFrame({
            "snapshot": np.full(x.shape[0], q, dtype=np.int64),
            "step": np.full(x.shape[0], step, dtype=np.int64),
            "time_s": np.full(x.shape[0], t),
            "is_peak": np.full(x.shape[0], q == len(snapshots) - 1),
            "node": np.arange(x.shape[0], dtype=np.int64),
            "x_m": x[:, 0], "y_m": x[:, 1]}))
    return pd.concat(frames, ignore_index=True)
