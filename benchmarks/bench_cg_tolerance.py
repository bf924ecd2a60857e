"""The CG tolerance against the time step's error, and what it costs (the default of
``solver.cg_tol``).

(a) Accuracy, on the paper's sheet (seed 1) made unbreakable (``dl_lim = 10 l0``: no breaks,
    so the histories are not chaotic), HHT pushed into the wall at 0.1 m/s for ``--end-time``
    s, a history row every step: the wall-force history at each tolerance against the same
    run solved to 1e-12 (the solver's error), and the 1e-12 run against the one at half the
    step (the time step's error: 4/3 of the difference, HHT being second order), both as
    fractions of the peak force, with the CG iterations a step, at dt_factor 0.1, 0.05,
    0.025. The solver's error should stay well below the step's (docs/model.md section 11).
(b) Cost, ``--title``: the title run of issue 9 (the paper's breaking scene at 0.1 m/s,
    26,065 steps; ``--velocity``, ``--integrator`` for another) with HHT (or hht-newton) at
    the tolerances ``--title-tols``, interleaved, min of
    ``--repeats`` (thread CPU of the stepping loop): us a step, CG iterations a step and the
    run's summary. The runs break differently (any change of the solution does), so their
    lip lists and costs per iteration differ too: the iterations a step are the solver's
    own figure, the time a step is the whole run's.

Run:  python benchmarks/bench_cg_tolerance.py [--end-time 2] [--title [--velocity V]
      [--integrator hht|hht-newton]] [--no-accuracy] [--repeats 3]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402

from icelattice import config, sampling, scene  # noqa: E402
from icelattice.simulate import simulate  # noqa: E402

TOLS = (1e-8, 1e-6, 1e-5, 1e-4)
DT_FACTORS = (0.1, 0.05, 0.025)


def elastic_history(cg_tol, dt_factor, end_time):
    """(t s, wall force N, summary) of the unbreakable paper sheet, HHT, 0.1 m/s."""
    cfg = config.resolve_config({
        "solver": {"integrator": "hht", "cg_tol": cg_tol, "dt_factor": dt_factor,
                   "record_every": 1, "n_snapshots": 0},
        "loading": {"end_time_s": end_time}})
    sheet = sampling.sample_sheet(cfg, 1)
    sheet.dl_lim_m[:] = 10.0 * sheet.l0_m
    r = simulate(scene.build_scene(cfg, sheet, 0.1))
    return r.history["time_s"].to_numpy(), r.history["force_normal_N"].to_numpy(), r.summary


def accuracy(end_time):
    print(f"\n(a) the solver's error against the time step's, unbreakable paper sheet, HHT, "
          f"0.1 m/s, {end_time} s (fractions of the peak force; it: CG iterations a step)")
    rows = []
    for dtf in DT_FACTORS:
        t, f_exact, s_exact = elastic_history(1e-12, dtf, end_time)
        th, f_half, _ = elastic_history(1e-12, dtf / 2, end_time)
        peak = np.max(np.abs(f_exact))
        step_err = 4.0 / 3.0 * np.max(np.abs(f_exact - np.interp(t, th, f_half))) / peak
        row = [dtf, f"{step_err:.2e}", f"{s_exact['solver_iterations_per_step']:.2f}"]
        for tol in TOLS:
            _, f, s = elastic_history(tol, dtf, end_time)
            err = np.max(np.abs(f - f_exact)) / peak
            row.append(f"{err:.1e} ({err / step_err:.1e}), {s['solver_iterations_per_step']:.2f}")
        rows.append(row)
    print(bu.table(rows, ["dt_factor", "step's error", "it at 1e-12"]
                   + [f"{tol:.0e}: error (/ step's), it" for tol in TOLS]))


def title(tols, repeats, velocity=0.1, integrator="hht"):
    cfg0, sheet = bu.paper_sheet()
    info, tasks = {}, {}
    for tol in tols:
        cfg = config.resolve_config({"solver": {"integrator": integrator, "cg_tol": tol}})
        sc = scene.build_scene(cfg, sheet, velocity)

        def task(sc=sc, tol=tol):
            r, cpu = bu.run_simulation(sc, compiled=True)
            info[tol] = r.summary
            return cpu / r.summary["n_steps"]
        tasks[f"{tol:.0e}"] = task
    res = bu.interleave(tasks, repeats)
    base = min(res[f"{tols[0]:.0e}"])
    print(f"\n(b) the paper's breaking run at {velocity:g} m/s, {integrator}, min of {repeats} "
          "interleaved runs, thread CPU of the stepping loop")
    rows = []
    for tol in tols:
        us = min(res[f"{tol:.0e}"])
        s = info[tol]
        rows.append([f"{tol:.0e}", f"{1e6 * us:.1f}", f"{us / base:.3f}",
                     f"{s['solver_iterations_per_step']:.2f}", f"{s['peak_force_N'] / 1e6:.4f}",
                     f"{s['time_of_peak_s']:.2f}", s["n_broken"],
                     f"{s['energy_residual_rel']:.2e}", s["status"]])
    print(bu.table(rows, ["cg_tol", "us/step", f"x {tols[0]:.0e}", "CG it/step", "peak MN",
                          "at s", "broken", "residual", "status"]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--end-time", type=float, default=2.0, help="(a): seconds pushed")
    ap.add_argument("--title", action="store_true", help="(b): the title run's cost")
    ap.add_argument("--title-tols", type=float, nargs="+", default=[1e-8, 1e-6])
    ap.add_argument("--velocity", type=float, default=0.1, help="(b): ice velocity, m/s")
    ap.add_argument("--integrator", default="hht", choices=("hht", "hht-newton"), help="(b)")
    ap.add_argument("--no-accuracy", action="store_true", help="skip (a)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    bu.header("bench_cg_tolerance: the CG tolerance against the time step's error, and its cost")
    if not args.no_accuracy:
        accuracy(args.end_time)
    if args.title:
        title(args.title_tols, args.repeats, args.velocity, args.integrator)


if __name__ == "__main__":
    main()
