"""Cost of one sensitivity/calibration design point at the cheap setting on the paper scene.

One design point (the explored ranges' midpoints, the first of each set of choices) with one
sheet at each of the study's velocities, at ``config/sensitivity.yaml``'s ``fixed`` setting
(explicit, dt = T_crit/5), run in one process as ``icelattice design-run`` does; prints the
wall time and each run's time-stepping time. The sizing of config/sensitivity.yaml and
config/calibrate.yaml rests on it (2026-12-16: 11.0 s wall, machine shared, load ~3.6).

    python benchmarks/bench_design_point.py [--out DIR]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from icelattice.config import load_config
from icelattice.sensitivity.plan import resolve_plan
from icelattice.sensitivity.points import design_table, run_points

REPO = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="run folders (default: a temporary folder)")
    args = ap.parse_args(argv)
    cfg = load_config(REPO / "config" / "config.yaml")
    plan = resolve_plan(cfg, "sensitivity", REPO / "config" / "sensitivity.yaml")
    params = plan.parameters
    X = np.array([[(p.low + p.high) / 2 if p.is_range else 0.5 for p in params]])
    design = design_table(params, X)
    out = Path(args.out or tempfile.mkdtemp(prefix="design_point_cost_"))
    t0 = time.perf_counter()
    runs = run_points(design, params, plan.base, [0], sheets=1, out_dir=out, log=sys.stdout)
    wall = time.perf_counter() - t0
    print(f"one design point ({len(runs)} runs, {plan.base['solver']['integrator']} at "
          f"dt_factor {plan.base['solver']['dt_factor']}): {wall:.1f} s wall, time loops "
          f"{runs['runtime_s'].sum():.2f} s; x {plan.section['sheets']} sheets = "
          f"{wall * plan.section['sheets']:.0f} s per point")
    print(runs[["velocity_m_s", "status", "peak_force_N", "time_of_peak_s", "n_steps", "runtime_s"]]
          .to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
