"""The compiled explicit time loop against the plain fused element loop, and what is left.

On the paper's sheet (70 m x 40 m, h = 1 m, seed 1), single core, interleaved, after a
discarded warm-up round:

- ``plain``: the plain fused numba loop over the same elements (forces only, no failure
  rule, no energy terms; ``bench_kernels.plain_forces``), repeated inside numba: the floor;
- ``elements``: ``forces.element_forces`` (failure rule + energy terms) repeated inside numba;
- ``compiled on`` / ``compiled no lips`` / ``compiled off``: ``simulate`` of the paper scene
  at v = 0.5 m/s with the compiled loop, structure contact and crack lips on; contact on and
  lips off; both off (CPU time of the stepping loop per step, ``_benchutil.run_simulation``);
- ``python on``: the same run as ``compiled on`` through the Python loop (``compiled=False``).

Printed: CPU us/step (min and median over the repetitions), the whole step over the
plain loop, and the breakdown of the compiled step by difference: element pass
(``elements``), the rest of the Verlet step and the books (``compiled off`` - ``elements``),
structure contact (``compiled no lips`` - ``compiled off``) and crack lips (``compiled on`` -
``compiled no lips``). The differences are of minima taken in the same run.

Run:  python benchmarks/bench_loop.py [--repeats 5] [--steps 300]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402

from bench_kernels import plain_forces, repeat_ours, repeat_plain  # noqa: E402,F401


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300)
    args = ap.parse_args(argv)
    bu.header("bench_loop: the compiled explicit loop on the paper's sheet (single core)")
    cfg, sheet = bu.paper_sheet()
    n_steps = args.steps
    scenes = {
        "compiled on": (bu.scene_for(cfg, sheet, 0.5, integrator="explicit", contact=True), True),
        "python on": (bu.scene_for(cfg, sheet, 0.5, integrator="explicit", contact=True), False),
        "compiled off": (bu.scene_for(cfg, sheet, 0.5, integrator="explicit", contact=False),
                         True),
    }
    nolips = bu.scene_for(cfg, sheet, 0.5, integrator="explicit", contact=True)
    nolips.lips_enabled = False
    scenes["compiled no lips"] = (nolips, True)
    info = {}

    def run(key):
        sc, comp = scenes[key]

        def task():
            r, cpu = bu.run_simulation(sc, n_steps=n_steps, compiled=comp)
            info[key] = r.summary
            return cpu / r.summary["n_steps"]
        return task

    rng = np.random.default_rng(0)
    n, e = sheet.n_nodes, sheet.n_elements
    x = sheet.positions_m + 1e-5 * sheet.spacing_m * rng.standard_normal((n, 2))
    v = 1e-2 * rng.standard_normal((n, 2))
    alive = np.ones(e, np.uint8)
    bf = np.zeros(e, np.uint8)
    f = np.zeros((n, 2))
    inner = 400
    el, k, c, l0, dl = sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, sheet.dl_lim_m

    def plain():
        with bu.Stopwatch() as sw:
            repeat_plain(inner, x, v, el, k, c, l0, alive, f)
        return sw.cpu / inner

    def elements():
        with bu.Stopwatch() as sw:
            repeat_ours(inner, x, v, el, k, c, l0, dl, alive, f, bf)
        return sw.cpu / inner

    tasks = {"plain": plain, "elements": elements}
    tasks.update({kk: run(kk) for kk in scenes})
    res = bu.interleave(tasks, args.repeats)
    assert alive.all()
    mn = {kk: min(vv) for kk, vv in res.items()}
    md = {kk: bu.median(vv) for kk, vv in res.items()}
    s_on = info["compiled on"]
    print(f"\n{n} nodes, {e} elements; simulate(n_steps={n_steps}) at v = 0.5 m/s, dt = "
          f"{scenes['compiled on'][0].dt_s:.3e} s; {args.repeats} interleaved repetitions; "
          f"compiled on: {s_on['n_broken']} broken, {s_on['lip_list_builds']} lip-list builds")
    rows = [[kk, 1e6 * mn[kk], 1e6 * md[kk], mn[kk] / mn["plain"], md[kk] / md["plain"],
             bu.spread(res[kk])] for kk in tasks]
    print(bu.table(rows, ["task (cpu us per step)", "min", "median", "min / plain min",
                          "median / plain median", "spread"]))
    print(f"    python loop / compiled loop (min): {mn['python on'] / mn['compiled on']:.2f}")
    parts = [("element pass (failure rule, energies)", mn["elements"]),
             ("Verlet kicks/drift, books, checks, history",
              mn["compiled off"] - mn["elements"]),
             ("structure contact (candidates, constraints, multipliers)",
              mn["compiled no lips"] - mn["compiled off"]),
             ("crack lips (list upkeep, forces)", mn["compiled on"] - mn["compiled no lips"])]
    print("    breakdown of the compiled step (differences of minima):")
    print(bu.table([[lab, 1e6 * val, f"{100 * val / mn['compiled on']:.0f} %"]
                    for lab, val in parts] + [["whole step", 1e6 * mn["compiled on"], "100 %"]],
                   ["part", "cpu us/step", "share"]))


if __name__ == "__main__":
    main()
