"""The spring mount's cost: the paper scene's step, rigid (two source trees) and spring-mounted.

Each repetition runs one short paper-scene simulation (70 m x 40 m, h = 1 m, seed 1,
dt = T_crit/10, pushed at ``--velocity`` for ``--end-time`` s) in a fresh process, per
variant and integrator, round-robin with the order rotated each round, after a discarded
warm-up round (numba cache):

- ``old rigid``: the rigid wall with an old source tree (``--old-src``, e.g. main's src
  before the mount: ``git archive COMMIT src | tar -x -C DIR``);
- ``new rigid``: the rigid wall with this checkout's src/ (the mount's code present, its
  path not taken);
- ``new spring``: this checkout with ``structure.mount: spring`` (``--mass``, ``--stiffness``,
  ``--damping``; default a 1e6 kg structure on 4e8 N/m, 3.2 Hz, zeta 0.02, so that it
  moves: ~1 mm at the paper's ~1 MN);
- ``new spring python`` (with ``--python-loop``): the same spring-mounted run through the
  Python loop (``simulate(compiled=False)``, the reference the compiled loops match bit
  for bit), for the compiled loop's gain on a mounted structure (both integrators: the
  compiled explicit and HHT loops run a spring mount).

Reported per variant and integrator: the stepping loop's thread-CPU time per step
(``_benchutil.run_simulation``), min and median over the repetitions, solver iterations per
step, broken elements, the energy residual, the structure's largest displacement; and the
ratios new rigid / old rigid and new spring / new rigid (min / min, in the same run).
Targets (issue 11): new rigid / old rigid within noise, spring / rigid <= 1.2. With
``--python-loop`` also new spring python / new spring (the compiled loop's speed-up).

Run:  python benchmarks/bench_mount.py --old-src DIR [--repeats 3] [--end-time 0.5]
      [--integrators explicit,hht] [--python-loop]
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
cfg = {{"loading": {{"end_time_s": {end!r}}},
        "solver": {{"integrator": {integ!r}, "n_snapshots": 0}}}}
if {spring!r}:
    cfg["structure"] = {{"mount": "spring", "mass_kg": {mass!r}, "stiffness_N_m": {k!r},
                         "damping_ratio": {zeta!r}}}
cfg = resolve_config(cfg)
sheet = sample_sheet(cfg, 1)
scene = build_scene(cfg, sheet, {v!r})
res, cpu = bu.run_simulation(scene{kw})
s = res.summary
print(json.dumps(dict(cpu_per_step=cpu / max(s["n_steps"], 1), steps=s["n_steps"],
                      iters=s["solver_iterations_per_step"], broken=s["n_broken"],
                      resid=s["energy_residual_rel"], status=res.status,
                      u_max=s.get("structure_displacement_max_m", 0.0))))
"""


def child(src, integ, a, spring, python_loop=False):
    code = CHILD.format(src=str(src), here=str(HERE), integ=integ, v=a.velocity, end=a.end_time,
                        spring=spring, mass=a.mass, k=a.stiffness, zeta=a.damping,
                        kw=", compiled=False" if python_loop else "")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-src", required=True, type=Path)
    ap.add_argument("--new-src", type=Path, default=HERE.parent / "src")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--velocity", type=float, default=0.5)
    ap.add_argument("--end-time", type=float, default=0.5)
    ap.add_argument("--integrators", default="explicit,hht")
    ap.add_argument("--mass", type=float, default=1.0e6)
    ap.add_argument("--stiffness", type=float, default=4.0e8)
    ap.add_argument("--damping", type=float, default=0.02)
    ap.add_argument("--python-loop", action="store_true",
                    help="also the spring-mounted run through the Python loop")
    a = ap.parse_args(argv)
    bu.header(f"bench_mount: paper scene, v = {a.velocity} m/s, {a.end_time} s, seed 1; "
              f"old = {a.old_src}, new = {a.new_src}; spring M = {a.mass:g} kg, "
              f"K = {a.stiffness:g} N/m, zeta = {a.damping:g}")
    old, new = a.old_src.resolve(), a.new_src.resolve()
    variants = {"old rigid": (old, False, False), "new rigid": (new, False, False),
                "new spring": (new, True, False)}
    if a.python_loop:
        variants["new spring python"] = (new, True, True)
    integs = a.integrators.split(",")
    tasks = {f"{name} {i}": (lambda s=src, i=i, sp=sp, py=py: child(s, i, a, sp, py))
             for i in integs for name, (src, sp, py) in variants.items()}
    runs = bu.interleave(tasks, a.repeats)
    rows = []
    for i in integs:
        best = {}
        for name in variants:
            rs = runs[f"{name} {i}"]
            per = [r["cpu_per_step"] for r in rs]
            best[name] = min(per)
            r0 = rs[0]
            rows.append([i, name, 1e6 * min(per), 1e6 * bu.median(per), r0["steps"], r0["iters"],
                         r0["broken"], r0["resid"], r0["u_max"], r0["status"]])
        rows.append([i, "new rigid / old rigid", best["new rigid"] / best["old rigid"],
                     "", "", "", "", "", "", ""])
        rows.append([i, "new spring / new rigid", best["new spring"] / best["new rigid"],
                     "", "", "", "", "", "", ""])
        if a.python_loop:
            rows.append([i, "new spring python / new spring",
                         best["new spring python"] / best["new spring"],
                         "", "", "", "", "", "", ""])
    print(bu.table(rows, ["integrator", "variant", "cpu us/step (min)", "median", "steps",
                          "iters/step", "broken", "resid/work", "u_max m", "status"]))


if __name__ == "__main__":
    main()
