"""Where a finished study's wall time went: target 3 of issue 9 (wall <= 1.1 x stepping / 2).

Reads a study folder after ``snakemake -jN`` (its run summaries and the jobs'
Snakemake benchmark files under ``results/benchmarks/``) and the wall time the
user measured (``/usr/bin/time -p snakemake -j2``: pass that file, or the
seconds). Prints the ratio wall / (sum of runtime_s / N) and what the time
beyond the stepping was spent on, in job seconds:

- simulate jobs outside their realisations' ``runtime_s`` (Python, imports,
  numba's cache, set-up, Parquet files);
- sample jobs; the post-processing jobs (aggregate, plots, spectra, gallery);
- what is left of the wall beyond (all job seconds) / N: Snakemake's own
  start-up and the cores' idle time.

Run:  python benchmarks/study_overhead.py STUDY_DIR (--time-log FILE | --wall S) [--cores 2]
"""
from __future__ import annotations

import argparse
import glob
import os
import re

import pandas as pd

POST_JOBS = ("aggregate", "plots", "spectra", "crack_gallery")


def job_seconds(study_dir: str, rule: str) -> float:
    """Sum of the wall seconds (column ``s``) of one rule's Snakemake benchmark files."""
    pattern = os.path.join(study_dir, "results", "benchmarks", rule)
    files = glob.glob(pattern + ".tsv") + glob.glob(os.path.join(pattern, "*.tsv"))
    return float(sum(pd.read_csv(f, sep="\t")["s"].iloc[0] for f in files))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study_dir")
    wall = ap.add_mutually_exclusive_group(required=True)
    wall.add_argument("--time-log", help="a file with `/usr/bin/time -p` output (its `real` line)")
    wall.add_argument("--wall", type=float, help="the study's wall time, s")
    ap.add_argument("--cores", type=int, default=2)
    args = ap.parse_args()
    if args.time_log:
        m = re.search(r"^real (\S+)", open(args.time_log).read(), re.M)
        if m is None:
            raise SystemExit(f"{args.time_log}: no `real` line of /usr/bin/time -p")
        wall_s = float(m.group(1))
    else:
        wall_s = args.wall
    runs = glob.glob(os.path.join(args.study_dir, "results", "runs", "*", "summary.parquet"))
    if not runs:
        raise SystemExit(f"{args.study_dir}: no results/runs/*/summary.parquet")
    summary = pd.concat([pd.read_parquet(f) for f in runs])
    stepping = float(summary["runtime_s"].sum())
    n = args.cores
    simulate = job_seconds(args.study_dir, "simulate")
    sample = job_seconds(args.study_dir, "sample")
    post = {r: job_seconds(args.study_dir, r) for r in POST_JOBS}
    jobs = simulate + sample + sum(post.values())
    print(f"{args.study_dir}: {len(summary)} realisations; wall {wall_s:.1f} s, stepping "
          f"{stepping:.1f} s; wall / (stepping / {n}) = {wall_s / (stepping / n):.4f} "
          f"(target 3: <= 1.1); beyond stepping / {n}: {wall_s - stepping / n:.1f} s of wall")
    print(f"  job seconds beyond the stepping: simulate jobs {simulate - stepping:.1f} "
          f"({len(runs)} jobs), sample jobs {sample:.1f}, post-processing {sum(post.values()):.1f} ("
          + ", ".join(f"{k} {v:.1f}" for k, v in post.items()) + ")")
    print(f"  wall - (all job seconds) / {n} = {wall_s - jobs / n:.1f} s: Snakemake's start-up "
          f"and idle cores")


if __name__ == "__main__":
    main()
