"""The paper's run at v = 0.1 m/s: HHT and explicit, time stepping and whole process.

The paper scene (70 m x 40 m, h = 1 m, seed 1), left edge pushed at
v = 0.1 m/s until it has moved 2.5 m: t = 25 s, 26,065 steps of
dt = T_crit/10. Each repetition runs the user's command in a fresh process,

    icelattice run --velocity 0.1 --seed 1 --out DIR --quiet --set solver.integrator=X

(sheet sampling, run, Parquet outputs included), for X = hht and explicit,
interleaved. Reported: ``runtime_s`` (wall-clock of the time stepping only,
from the run's summary.parquet), the thread CPU time of the same loop, the
whole-process wall time (interpreter start to exit, measured by this script)
and CPU time (user + sys of the child), steps and time per step.
Goals: HHT <= 10 s, explicit <= 3 s on one core.

``--quick`` runs the first 10 % of the simulated time (2.5 s) and
EXTRAPOLATES the stepping time linearly to the full step count (the start-up
is not scaled); the printout says so on every extrapolated figure. The
per-step cost changes over the run (cracks, crushing), so an extrapolation is
an estimate, not a measurement.

Run:  python benchmarks/bench_paper_run.py [--quick] [--repeats 7] [--fraction 0.1]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

VELOCITY = 0.1
SEED = 1

# The child: records this thread's CPU time at simulate()'s clock reads (set-up start,
# loop start, loop end), runs the command line, prints what it measured as JSON.
CHILD = r"""
import time
t_start = time.perf_counter()
import json, sys
sys.path.insert(0, {here!r})
import _benchutil as bu
from icelattice import simulate as sim
from icelattice.cli import main
t_imported = time.perf_counter()
clock = bu._RecordingClock()
sim.time = clock
rc = main({argv!r})
t_end = time.perf_counter()
import pandas as pd
row = pd.read_parquet({summary!r}).iloc[0].to_dict()
print(json.dumps(dict(rc=rc, imports_s=t_imported - t_start, main_s=t_end - t_imported,
                      in_process_s=t_end - t_start,
                      cpu_loop_s=clock.marks[-1][1] - clock.marks[1][1],
                      runtime_s=float(row["runtime_s"]), n_steps=int(row["n_steps"]),
                      status=str(row["status"]), n_broken=int(row["n_broken"]),
                      peak_force_N=float(row["peak_force_N"]),
                      time_of_peak_s=float(row["time_of_peak_s"]),
                      )))
"""


def run_child(integrator: str, end_time: float | None, workdir: Path) -> dict:
    out = workdir / f"run_{integrator}"
    argv = ["run", "--velocity", str(VELOCITY), "--seed", str(SEED), "--out", str(out),
            "--quiet", "--set", f"solver.integrator={integrator}"]
    if end_time is not None:
        argv += ["--set", f"loading.end_time_s={end_time!r}"]
    code = CHILD.format(here=str(HERE), argv=argv, summary=str(out / "summary.parquet"))
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=dict(os.environ))
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"child failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    info["process_wall_s"] = wall
    info["process_cpu_s"] = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    if info["status"] != "ok":
        raise RuntimeError(f"{integrator} run ended with status {info['status']}")
    return info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="run a fraction of the simulated time and extrapolate")
    ap.add_argument("--fraction", type=float, default=0.1,
                    help="with --quick: fraction of the 25 s to run (default 0.1)")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--integrators", default="hht,explicit")
    args = ap.parse_args(argv)
    integrators = [s.strip() for s in args.integrators.split(",") if s.strip()]
    bu.header(f"bench_paper_run: the paper scene at v = {VELOCITY} m/s, HHT and explicit, "
              f"fresh process per run")

    from icelattice import config, scene
    cfg = config.defaults()
    full_time = cfg["loading"]["displacement_m"] / VELOCITY
    probe = scene.build_scene(cfg, bu.paper_sheet(SEED)[1], VELOCITY)
    full_steps = int(math.ceil(probe.end_time_s / probe.dt_s - 1e-9))
    end_time = args.fraction * full_time if args.quick else None
    print(f"full run: t = {full_time:g} s, {full_steps} steps of dt = {probe.dt_s:.4e} s "
          f"(T_crit/10)" + (f"; --quick: running t = {end_time:g} s and EXTRAPOLATING"
                           if args.quick else ""), flush=True)

    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_paper_run_") as tmp:
        tmp = Path(tmp)
        tasks = {ig: (lambda ig=ig: run_child(ig, end_time, tmp)) for ig in integrators}
        res = bu.interleave(tasks, args.repeats, warmup=0, verbose=True)

    goals = {"hht": 10.0, "explicit": 3.0}
    rows, notes = [], []
    for ig in integrators:
        rs = res[ig]

        def m(key):
            return bu.median([r[key] for r in rs])
        n_steps = rs[-1]["n_steps"]
        factor = full_steps / n_steps
        runtime, cpu_loop = m("runtime_s"), m("cpu_loop_s")
        proc_wall, proc_cpu = m("process_wall_s"), m("process_cpu_s")
        fixed_wall = bu.median([r["process_wall_s"] - r["runtime_s"] for r in rs])
        fixed_cpu = bu.median([r["process_cpu_s"] - r["cpu_loop_s"] for r in rs])
        ext = " (extrapolated)" if args.quick else ""
        rows.append([ig + ext, full_steps, runtime * factor, cpu_loop * factor,
                     fixed_wall + runtime * factor, fixed_cpu + cpu_loop * factor,
                     1e6 * runtime / n_steps, 1e6 * cpu_loop / n_steps, goals.get(ig, math.nan),
                     bu.spread([r["runtime_s"] for r in rs])])
        if args.quick:
            notes.append(f"    {ig}: MEASURED {n_steps} steps (t = {end_time:g} s): runtime_s "
                         f"{runtime:.2f} s, process {proc_wall:.2f} s wall; EXTRAPOLATED x "
                         f"{factor:.2f} to {full_steps} steps")
        last = rs[-1]
        notes.append(f"    {ig}: {last['n_broken']} broken, peak {last['peak_force_N'] / 1e6:.3f} "
                     f"MN at {last['time_of_peak_s']:.2f} s; start-up + output (process wall - "
                     f"runtime_s) {fixed_wall:.2f} s, of it imports {m('imports_s'):.2f} s")
    print()
    print(bu.table(rows, ["integrator", "steps", "runtime_s (wall)", "loop cpu s",
                          "process wall s", "process cpu s", "wall us/step", "cpu us/step",
                          "goal s", "spread"]))
    print("\n".join(notes))
    for r in rows:
        g = r[8]
        if g == g:
            print(f"    goal {r[0]}: <= {g:g} s on one core -> runtime_s {r[2]:.1f} s wall, "
                  f"{r[3]:.1f} s cpu: {'met' if min(r[2], r[3]) <= g else 'NOT met'}"
                  f" ({min(r[2], r[3]) / g:.2f} x the goal)")
    if len(integrators) == 2:
        a, b = rows[0], rows[1]
        print(f"    {integrators[0]} / {integrators[1]} per step: {a[6] / b[6]:.2f} (wall), "
              f"{a[7] / b[7]:.2f} (cpu)")
    print(f"\nbench_paper_run done in {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
