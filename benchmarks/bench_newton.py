"""hht-newton's step in the compiled HHT loop against the Python loop, interleaved.

Each repetition runs the paper scene (70 m x 40 m, h = 1 m, seed 1, dt = T_crit/10,
pushed at ``--velocity`` for ``--end-time`` s) in a fresh process per variant, round-robin
with the order rotated each round, after a discarded warm-up round (numba cache):

- ``hht-newton compiled``: ``simulate(compiled=True)``, the Newton iterations inside
  :func:`icelattice.integrators.hht_loop.run_steps`
  (:func:`icelattice.integrators.newton_step.newton_solve`);
- ``hht-newton python``: ``simulate(compiled=False)``, the Python loop (``HHT.step``);
- ``hht compiled``: the one-solve HHT step in the compiled loop, for scale.

Reported per variant: the stepping loop's thread-CPU time per step
(``_benchutil.run_simulation``), min and median over the repetitions, the CG and Newton
iterations per step, broken elements, the energy residual and a hash of the history
(the two hht-newton variants must give the same bits); and the ratios of the minima.

Run:  python benchmarks/bench_newton.py [--repeats 3] [--end-time 1.0] [--velocity 0.5]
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
import hashlib, json, sys
sys.path.insert(0, {here!r})
import _benchutil as bu
import numpy as np
from icelattice import simulate as sim
from icelattice.config import resolve_config
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
counts = {{}}
finish = sim._finish
def _finish(scene, model, integ, *a, **k):  # the stepper's iteration counters
    counts.update(cg=integ.cg_iterations, newton=integ.newton_iterations)
    return finish(scene, model, integ, *a, **k)
sim._finish = _finish
cfg = resolve_config({{"loading": {{"end_time_s": {end!r}}},
                      "solver": {{"integrator": {integ!r}, "n_snapshots": 0}}}})
scene = build_scene(cfg, sample_sheet(cfg, 1), {v!r})
res, cpu = bu.run_simulation(scene, compiled={compiled!r})
s = res.summary
n = max(s["n_steps"], 1)
h = np.ascontiguousarray(res.history.select_dtypes("number").to_numpy())
print(json.dumps(dict(cpu_per_step=cpu / n, steps=s["n_steps"], cg=counts["cg"] / n,
                      newton=counts["newton"] / n, broken=s["n_broken"],
                      resid=s["energy_residual_rel"], status=res.status,
                      hash=hashlib.sha256(h.tobytes()).hexdigest()[:16])))
"""

VARIANTS = {"hht-newton compiled": ("hht-newton", True),
            "hht-newton python": ("hht-newton", False),
            "hht compiled": ("hht", True)}


def child(integ, compiled, v, end):
    code = CHILD.format(here=str(HERE), integ=integ, compiled=compiled, v=v, end=end)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--velocity", type=float, default=0.5)
    ap.add_argument("--end-time", type=float, default=1.0)
    a = ap.parse_args(argv)
    bu.header(f"bench_newton: paper scene, v = {a.velocity} m/s, {a.end_time} s, seed 1")
    tasks = {name: (lambda i=i, c=c: child(i, c, a.velocity, a.end_time))
             for name, (i, c) in VARIANTS.items()}
    runs = bu.interleave(tasks, a.repeats)
    rows, best = [], {}
    for name in VARIANTS:
        rs = runs[name]
        per = [r["cpu_per_step"] for r in rs]
        best[name] = min(per)
        r0 = rs[0]
        rows.append([name, 1e6 * min(per), 1e6 * bu.median(per), r0["steps"], r0["cg"],
                     r0["newton"], r0["broken"], r0["resid"], r0["status"], r0["hash"]])
    print(bu.table(rows, ["variant", "cpu us/step (min)", "median", "steps", "CG/step",
                          "Newton/step", "broken", "resid/work", "status", "history hash"]))
    c, p, h = best["hht-newton compiled"], best["hht-newton python"], best["hht compiled"]
    print(f"ratios (min / min, same run): hht-newton compiled / python {c / p:.3f}; "
          f"hht-newton compiled / hht compiled {c / h:.3f}; "
          f"hht-newton python / hht compiled {p / h:.3f}")


if __name__ == "__main__":
    main()
