"""Before/after: the paper scene's time stepping with two source trees, interleaved.

Each repetition runs one short paper-scene simulation (70 m x 40 m, h = 1 m, seed 1,
dt = T_crit/10, pushed at ``--velocity`` for ``--end-time`` s, every integrator given)
in a fresh process per source tree, round-robin, the order rotated each round, after a
discarded warm-up round (numba cache). Reported per tree and integrator: the stepping
loop's thread-CPU time per step (``_benchutil.run_simulation``), the minimum and the
median over the repetitions, solver iterations per step, broken elements and the
energy residual; and the ratio of the new tree to the old one (min / min, as measured in
the same run).

Run:  python benchmarks/bench_compare.py --old-src /path/to/old/src [--repeats 3]
      (the new tree is this checkout's src/; get an old one with
       ``git archive COMMIT src | tar -x -C DIR``)
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

CHILD = r"""
import json, sys
sys.path.insert(0, {src!r})
sys.path.insert(1, {here!r})
import _benchutil as bu
from icelattice.config import resolve_config
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
import icelattice
assert icelattice.__file__.startswith({src!r}), icelattice.__file__
cfg = resolve_config({{"loading": {{"end_time_s": {end!r}}},
                      "solver": {{"integrator": {integ!r}, "n_snapshots": 0}}}})
sheet = sample_sheet(cfg, 1)
scene = build_scene(cfg, sheet, {v!r})
res, cpu = bu.run_simulation(scene)
s = res.summary
print(json.dumps(dict(cpu_per_step=cpu / max(s["n_steps"], 1), steps=s["n_steps"],
                      iters=s["solver_iterations_per_step"], broken=s["n_broken"],
                      resid=s["energy_residual_rel"], status=res.status)))
"""


def child(src, integ, v, end):
    code = CHILD.format(src=str(src), here=str(HERE), integ=integ, v=v, end=end)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-src", required=True, type=Path)
    ap.add_argument("--new-src", type=Path, default=HERE.parent / "src")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--velocity", type=float, default=0.5)
    ap.add_argument("--end-time", type=float, default=2.0)
    ap.add_argument("--integrators", default="explicit,hht,hht-newton")
    a = ap.parse_args(argv)
    bu.header(f"bench_compare: paper scene, v = {a.velocity} m/s, {a.end_time} s, seed 1; "
              f"old = {a.old_src}, new = {a.new_src}")
    trees = {"old": a.old_src.resolve(), "new": a.new_src.resolve()}
    integs = a.integrators.split(",")
    tasks = {f"{t} {i}": (lambda t=t, i=i: child(trees[t], i, a.velocity, a.end_time))
             for i in integs for t in trees}
    runs = bu.interleave(tasks, a.repeats)
    rows = []
    for i in integs:
        best = {}
        for t in trees:
            rs = runs[f"{t} {i}"]
            per = [r["cpu_per_step"] for r in rs]
            best[t] = min(per)
            r0 = rs[0]
            rows.append([i, t, 1e6 * min(per), 1e6 * bu.median(per), r0["steps"],
                         r0["iters"], r0["broken"], r0["resid"], r0["status"]])
        rows.append([i, "new/old", best["new"] / best["old"], "", "", "", "", "", ""])
    print(bu.table(rows, ["integrator", "tree", "cpu us/step (min)", "median", "steps",
                          "iters/step", "broken", "resid/work", "status"]))


if __name__ == "__main__":
    main()
