"""Did a code change move the study's statistics? Two finished studies of the same config compared.

Issue 9 asks that a change which alters the trajectories at round-off (another summation
order) moves every per-velocity median of the default study by less than its 95 %
confidence interval. Given two study folders (``snakemake -j2`` run in each, the same config:
the same sheets), this prints per velocity and quantity (peak force, time of peak) the old
study's median with its percentile-bootstrap 95 % interval (``--boot`` resamples of its
realisations, seed 0), the new study's median, the move and whether it is inside, and the
largest change of one realisation; then the stepping time of both (``runtime_s`` summed),
the CG iterations a step, the broken elements and the new energy residuals.

Run:  python benchmarks/study_medians.py OLD_STUDY_DIR NEW_STUDY_DIR [--boot 10000]
"""
from __future__ import annotations

import argparse
import glob
import sys

import numpy as np
import pandas as pd


def load(study_dir: str) -> pd.DataFrame:
    """Every realisation's summary row of a finished study, by velocity and realisation."""
    files = glob.glob(f"{study_dir}/results/runs/*/summary.parquet")
    if not files:
        raise SystemExit(f"{study_dir}: no results/runs/*/summary.parquet (not a finished study)")
    r = pd.concat([pd.read_parquet(f) for f in files])
    return r.sort_values(["velocity_m_s", "realisation"]).reset_index(drop=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--boot", type=int, default=10000)
    args = ap.parse_args(argv)
    a, b = load(args.old), load(args.new)
    rng = np.random.default_rng(0)
    print(f"old {args.old} ({len(a)}), new {args.new} ({len(b)}; status "
          f"{b.status.value_counts().to_dict()})")
    outside = 0
    for col, unit, name in (("peak_force_N", 1e6, "MN"), ("time_of_peak_s", 1.0, "s")):
        print(f"{col} ({name}): old median [bootstrap 95 %], new median")
        for v, ga in a.groupby("velocity_m_s"):
            x = ga[col].to_numpy()
            gb = b[b.velocity_m_s == v].set_index("realisation")[col]
            y = gb.to_numpy()
            boot = np.median(x[rng.integers(0, x.size, (args.boot, x.size))], axis=1)
            lo, hi = np.percentile(boot, [2.5, 97.5])
            m_old, m_new = np.median(x), np.median(y)
            inside = lo <= m_new <= hi
            outside += not inside
            paired = gb.reindex(ga["realisation"]).to_numpy()
            change = np.nanmax(np.abs(paired / x - 1.0))
            print(f"  v = {v:.1f}: {m_old / unit:.4f} [{lo / unit:.4f}, {hi / unit:.4f}], "
                  f"{m_new / unit:.4f} ({100 * (m_new / m_old - 1):+.2f} %, "
                  f"{'inside' if inside else 'OUTSIDE'}); largest change of one realisation "
                  f"{100 * change:.1f} %")
    print(f"stepping (runtime_s summed): {a.runtime_s.sum():.1f} s -> {b.runtime_s.sum():.1f} s "
          f"({b.runtime_s.sum() / a.runtime_s.sum():.3f}x)")
    print(f"CG iterations a step (median): {a.solver_iterations_per_step.median():.3f} -> "
          f"{b.solver_iterations_per_step.median():.3f}")
    print("broken elements (median by velocity): "
          f"{a.groupby('velocity_m_s').n_broken.median().tolist()} -> "
          f"{b.groupby('velocity_m_s').n_broken.median().tolist()}")
    print(f"new energy residuals: {b.energy_residual_rel.min():.3e} to "
          f"{b.energy_residual_rel.max():.3e} of the work")
    return 1 if outside else 0


if __name__ == "__main__":
    sys.exit(main())
