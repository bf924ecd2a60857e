"""``icelattice`` subcommands of the history-matching calibration.

    icelattice calibrate-design  --config CFG --wave K --out DESIGN [--designs D... --runs T...]
    icelattice calibrate-analyse --config CFG --out-dir DIR --designs D... --runs T...
    icelattice calibrate-check   --config CFG --statistics STATS --out FILE
    icelattice calibrate-plots   --config CFG --results DIR --out DIR

CFG is the resolved config with its ``calibrate`` section (results/calibration/config.yaml);
the run tables are those of ``icelattice design-run --section calibrate``, in folders ``w<K>``.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import load_config
from ..atomic_io import write_text_atomic
from ..parquet_io import read_parquet_checked, read_parquet_metadata, write_parquet_atomic


def _plan(path):
    from ..sensitivity.plan import resolve_plan

    return resolve_plan(load_config(path), "calibrate")


def _wave_of(path) -> int:
    m = re.fullmatch(r"w(\d+)", Path(path).parent.name) or re.search(r"_w(\d+)\.parquet$", str(path))
    if m is None:
        raise ValueError(f"{path}: cannot tell its wave (a design_w<K>.parquet or a table in w<K>/)")
    return int(m.group(1))


def load_waves(design_paths, run_paths):
    """(design, runs) of the given waves, each with a ``wave`` column."""
    ds = []
    for p in design_paths or []:
        d = read_parquet_checked(p, ["point"])
        d.insert(0, "wave", _wave_of(p))
        ds.append(d)
    rs = []
    for p in run_paths or []:
        r = read_parquet_checked(p, ["point", "status"])
        r.insert(0, "wave", _wave_of(p))
        rs.append(r)
    design = pd.concat(ds, ignore_index=True) if ds else pd.DataFrame(columns=["wave", "point"])
    runs = pd.concat(rs, ignore_index=True) if rs else pd.DataFrame(columns=["wave", "point", "status"])
    return design, runs


def _emulators(plan, design, runs):
    from .history import Emulators, ensembles, targets_table

    targets = targets_table(plan.section, plan.base["study"]["velocities_m_s"])
    ens = ensembles(runs, targets)
    n_ok = int((ens["status"] == "ok").sum()) if len(ens) else 0
    if n_ok < 3:
        raise ValueError(f"only {n_ok} design point(s) with every run ok (of {len(ens)}): the "
                         f"emulators need at least 3; widen calibrate.parameters or add points")
    return targets, ens, Emulators(plan.parameters, design, ens, targets, seed=plan.section["seed"])


def refocused(plan, design, runs, cand, last_wave: int):
    """Evaluate candidates with the emulators of waves 0..``last_wave`` (each fitted on the waves
    up to it): the last one's columns, and ``non_implausible`` only where *every* wave's
    emulators leave the candidate in (history matching's refocusing: a region ruled out once
    stays out). Returns (table, emulators of the last wave)."""
    sec = plan.section
    keep = np.ones(len(cand), dtype=bool)
    ev = em = None
    for j in sorted(int(w) for w in design["wave"].unique() if int(w) <= last_wave):
        if not (design["wave"] == j).any():
            continue
        _, _, em = _emulators(plan, design[design["wave"] <= j], runs[runs["wave"] <= j])
        ev = em.evaluate(cand, order=sec["implausibility_order"], cutoff=sec["cutoff"])
        keep &= ev["non_implausible"].to_numpy()
    ev["non_implausible"] = keep
    return ev, em


def _candidates(plan, n, seed):
    from SALib.sample import latin

    from ..sensitivity.parameters import salib_problem

    return latin.sample(salib_problem(plan.parameters), int(n), seed=int(seed))


def cmd_design(args) -> int:
    from ..sensitivity.points import design_table

    plan = _plan(args.config)
    sec = plan.section
    k = int(args.wave)
    if k == 0:
        X = _candidates(plan, sec["first_wave_points"], sec["seed"])
        how = f"Latin hypercube of {len(X)} points"
    else:
        design, runs = load_waves(args.designs, args.runs)
        if design.empty or set(design["wave"]) != set(range(k)):
            raise ValueError(f"wave {k} needs the designs of waves 0..{k - 1}, got "
                             f"{sorted(set(design['wave']))}")
        if runs.empty or len(design[design["wave"] == k - 1]) == 0:
            X = np.zeros((0, len(plan.parameters)))
            how = f"no points: wave {k - 1} had none (the whole space was ruled out)"
        else:
            cand = _candidates(plan, sec["candidates"], sec["seed"] + 7919 * k)
            ev, em = refocused(plan, design, runs, cand, k - 1)
            from .history import choose_points

            X = choose_points(cand, ev["non_implausible"].to_numpy(), sec["wave_points"], sec["seed"] + k)
            how = (f"{len(X)} of {int(ev['non_implausible'].sum())} non-implausible candidates "
                   f"(of {len(cand)}, {100 * ev['non_implausible'].mean():.1f} %; emulators on "
                   f"{len(em.train)} ok points, {em.n_excluded} excluded)")
    d = design_table(plan.parameters, X)
    write_parquet_atomic(d, args.out, {"wave": k, "how": how})
    print(f"icelattice calibrate-design: wave {k}: {how} -> {args.out}", file=sys.stderr)
    return 0


def best_config(plan, values: dict) -> dict:
    """The confirmation study's config: the physics of the plan's config (no study sections),
    the best point's values and ``calibrate.confirmation``'s fixed keys and realisations."""
    from ..config import resolve_config
    from ..sensitivity.parameters import NOT_EXPLORABLE, parse_fixed, set_keys

    conf = plan.section["confirmation"]
    cfg = {k: v for k, v in plan.config.items() if k == "study" or k not in NOT_EXPLORABLE}
    cfg = set_keys(cfg, values)
    cfg = set_keys(cfg, parse_fixed(conf["fixed"], where="calibrate.confirmation.fixed"))
    cfg["study"] = dict(cfg["study"], realisations=conf["realisations"], batch_size=conf["batch_size"])
    return resolve_config(cfg)


def cmd_analyse(args) -> int:
    from ..config import write_config_atomic
    from .history import observed_implausibility

    plan = _plan(args.config)
    sec = plan.section
    design, runs = load_waves(args.designs, args.runs)
    out = Path(args.out_dir)
    keys = [p.key for p in plan.parameters]
    targets, ens, _ = _emulators(plan, design, runs)
    tables = []
    for k in sorted(design["wave"].unique()):
        dk = design[design["wave"] == k]
        if dk.empty:
            continue
        upto = design["wave"] <= k
        _, _, em_k = _emulators(plan, design[upto], runs[runs["wave"] <= k])
        from ..sensitivity.points import salib_column

        ev = em_k.evaluate(dk[[salib_column(c) for c in keys]].to_numpy(float),
                           order=sec["implausibility_order"], cutoff=sec["cutoff"])
        t = dk.reset_index(drop=True).merge(ens, on=["wave", "point"], how="left")
        t = pd.concat([t, ev], axis=1)
        t["n_excluded"] = em_k.n_excluded
        tables.append(t)
    waves = pd.concat(tables, ignore_index=True)
    waves["observed_implausibility"] = observed_implausibility(waves, targets, sec["implausibility_order"])
    cand = _candidates(plan, sec["candidates"], sec["seed"] + 104729)
    ev, em = refocused(plan, design, runs, cand, int(design["wave"].max()))
    from ..sensitivity.points import design_table

    region = pd.concat([design_table(plan.parameters, cand), ev], axis=1)
    region = region[region["non_implausible"]].reset_index(drop=True)
    loo = em.loo()
    ok = waves[waves["status"] == "ok"]
    best = ok.loc[ok["observed_implausibility"].idxmin()]
    values = {k: (best[k].item() if hasattr(best[k], "item") else best[k]) for k in keys}
    meta = {"parameters": keys, "n_points": len(waves), "n_excluded": int((waves["status"] != "ok").sum()),
            "non_implausible_fraction": float(ev["non_implausible"].mean()), "cutoff": sec["cutoff"]}
    write_parquet_atomic(waves, out / "waves.parquet", meta)
    write_parquet_atomic(region, out / "region.parquet", meta)
    write_parquet_atomic(loo, out / "loo.parquet", meta)
    write_parquet_atomic(targets, out / "targets.parquet", meta)
    write_config_atomic(best_config(plan, values), out / "best.yaml")
    within = float(np.mean(np.abs(loo["standardised_error"]) <= 3)) if len(loo) else float("nan")
    print(f"icelattice calibrate-analyse: {len(waves)} design points over {waves['wave'].nunique()} "
          f"wave(s), {meta['n_excluded']} excluded from the emulators (a run not ok); "
          f"non-implausible: {100 * meta['non_implausible_fraction']:.2f} % of {len(cand)} candidates; "
          f"LOO standardised errors within +-3: {100 * within:.0f} %; best: wave {int(best['wave'])} "
          f"point {int(best['point'])} (observed implausibility {best['observed_implausibility']:.2f}) "
          f"{values} -> {out}", file=sys.stderr)
    return 0


def cmd_check(args) -> int:
    from .history import band_check

    plan = _plan(args.config)
    stats = read_parquet_checked(args.statistics, ["velocity_m_s"])
    chk = band_check(stats, plan.section["targets"])
    write_parquet_atomic(chk, args.out, {"targets": plan.section["targets"]})
    lines = ["| v (m/s) | target peak (MN) | median [5 %, 95 %] (MN) | inside | target time (s) | "
             "median [5 %, 95 %] (s) | inside |", "|---|---|---|---|---|---|---|"]
    for r in chk.itertuples(index=False):
        lines.append(f"| {r.velocity_m_s:g} | {r.peak_force_N_target / 1e6:.3f} | "
                     f"{r.peak_force_median_N / 1e6:.3f} [{r.peak_force_p05_N / 1e6:.3f}, "
                     f"{r.peak_force_p95_N / 1e6:.3f}] | {'yes' if r.peak_force_N_inside else 'no'} | "
                     f"{r.time_of_peak_s_target:.2f} | {r.time_of_peak_median_s:.2f} "
                     f"[{r.time_of_peak_p05_s:.2f}, {r.time_of_peak_p95_s:.2f}] | "
                     f"{'yes' if r.time_of_peak_s_inside else 'no'} |")
    n_f, n_t = int(chk["peak_force_N_inside"].sum()), int(chk["time_of_peak_s_inside"].sum())
    lines.append(f"\nPeak force inside the 5-95 % band at {n_f} of {len(chk)} velocities, time of "
                 f"peak at {n_t} of {len(chk)}.")
    write_text_atomic("\n".join(lines) + "\n", Path(args.out).with_suffix(".md"))
    print(f"icelattice calibrate-check: peak force inside at {n_f}/{len(chk)}, time of peak at "
          f"{n_t}/{len(chk)} -> {args.out}", file=sys.stderr)
    return 0


def cmd_plots(args) -> int:
    from ..atomic_io import stamp_png
    from .plots import make_calibration_plots

    paths = make_calibration_plots(args.results, args.out, _plan(args.config))
    for p in paths:
        stamp_png(p, {"config": args.config})
    print(f"icelattice calibrate-plots: {len(paths)} plots -> {args.out}", file=sys.stderr)
    return 0


def add_calibration_commands(sub) -> None:
    def cfg(p):
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
        p.add_argument("--config", required=True, metavar="FILE")

    p = sub.add_parser("calibrate-design", help="design points of one history-matching wave")
    cfg(p)
    p.add_argument("--wave", type=int, required=True)
    p.add_argument("--designs", nargs="*", default=[])
    p.add_argument("--runs", nargs="*", default=[])
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("calibrate-analyse", help="waves table, non-implausible region, LOO, best.yaml")
    cfg(p)
    p.add_argument("--designs", nargs="+", required=True)
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--out-dir", required=True)
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser("calibrate-check", help="targets inside the confirmation study bands (5-95 percent)")
    cfg(p)
    p.add_argument("--statistics", required=True)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("calibrate-plots", help="pair plot of the non-implausible region, LOO plot")
    cfg(p)
    p.add_argument("--results", required=True)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_plots)
