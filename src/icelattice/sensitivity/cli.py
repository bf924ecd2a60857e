"""``icelattice`` subcommands of the sensitivity study and the design-point runs.

    icelattice sensitivity-design  --config CFG --stage morris --out DESIGN
    icelattice sensitivity-design  --config CFG --stage sobol --morris-indices FILE --out DESIGN
    icelattice design-run --config CFG --section sensitivity --design DESIGN --points 0-3
                          --run-dir DIR --out TABLE
    icelattice sensitivity-analyse --config CFG --stage STAGE --design DESIGN --out-dir DIR TABLE...
    icelattice sensitivity-collect --out-dir DIR STAGE_DIR...
    icelattice sensitivity-stability --config CFG --design DESIGN --outputs OUTPUTS --out TABLE
    icelattice sensitivity-summary --results DIR --out FILE.md
    icelattice sensitivity-plots --config CFG --results DIR --out DIR

CFG is a resolved config with the section (the workflow writes results/sensitivity/config.yaml).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from ..config import ConfigError, load_config
from ..parquet_io import read_parquet_checked, read_parquet_metadata, write_parquet_atomic

STAGES = ("morris", "sobol")


def _plan(path, section="sensitivity"):
    from .plan import resolve_plan

    return resolve_plan(load_config(path), section)


def parse_points(text: str) -> list[int]:
    """``"3"`` or ``"0-4"`` (inclusive) -> point list."""
    a, _, b = text.partition("-")
    try:
        lo, hi = int(a), int(b or a)
    except ValueError:
        raise ValueError(f"--points = {text!r} is invalid: allowed N or N-M") from None
    if lo < 0 or hi < lo:
        raise ValueError(f"--points = {text!r} is invalid: allowed 0 <= N <= M")
    return list(range(lo, hi + 1))


def cmd_design(args) -> int:
    from .points import design_table
    from .screening import morris_sample, select_parameters, sobol_sample

    plan = _plan(args.config)
    sec = plan.section
    if args.stage == "morris":
        params = plan.parameters
        X = morris_sample(params, sec["morris"]["trajectories"], sec["morris"]["levels"], sec["seed"])
        how = "morris"
    else:
        chosen = sec["sobol"]["parameters"]
        if chosen is None:
            if not args.morris_indices:
                raise ValueError("--morris-indices is needed: sensitivity.sobol.parameters is null")
            chosen = select_parameters(read_parquet_checked(args.morris_indices), sec["sobol"]["top"])
            how = f"top {sec['sobol']['top']} of the Morris ranking"
        else:
            how = "sensitivity.sobol.parameters"
        params = [p for p in plan.parameters if p.key in chosen]
        X = sobol_sample(params, sec["sobol"]["base_samples"], sec["seed"])
    design = design_table(params, X)
    write_parquet_atomic(design, args.out, {"stage": args.stage, "parameters": [p.key for p in params],
                                            "chosen_by": how})
    print(f"icelattice sensitivity-design: {args.stage}, {len(design)} points over "
          f"{', '.join(p.key for p in params)} ({how}) -> {args.out}", file=sys.stderr)
    return 0


def cmd_design_run(args) -> int:
    from .plan import design_parameters
    from .points import run_points

    plan = _plan(args.config, args.section)
    design = read_parquet_checked(args.design, ["point"])
    params = design_parameters(plan, design)
    points = parse_points(args.points)
    runs = run_points(design, params, plan.base, points, sheets=plan.section["sheets"],
                      out_dir=args.run_dir, log=sys.stdout)
    write_parquet_atomic(runs, args.out, {"points": points, "section": args.section})
    return 0


def _stage_frames(args):
    plan = _plan(args.config)
    design = read_parquet_checked(args.design, ["point"])
    runs = pd.concat([read_parquet_checked(p, ["point", "status"]) for p in args.tables],
                     ignore_index=True).sort_values(["point", "velocity_m_s", "realisation"])
    missing = sorted(set(design["point"]) - set(runs["point"]))
    if missing:
        raise ValueError(f"the run tables miss design point(s) {missing[:10]}")
    return plan, design, runs


def cmd_analyse(args) -> int:
    from .plan import design_parameters
    from .points import point_outputs
    from .screening import morris_indices, sobol_indices

    plan, design, runs = _stage_frames(args)
    sec = plan.section
    params = design_parameters(plan, design)
    outputs = point_outputs(runs, plan.base["study"]["velocities_m_s"], sec["trend_velocities_m_s"])
    if args.stage == "morris":
        idx = morris_indices(design, params, outputs, levels=sec["morris"]["levels"],
                             resamples=sec["bootstrap"], seed=sec["seed"])
    else:
        idx = sobol_indices(design, params, outputs, resamples=sec["bootstrap"], seed=sec["seed"])
    out = Path(args.out_dir)
    for p in plan.parameters:  # keys this stage does not explore run at their base value
        if p.key not in runs.columns:
            section, name = p.key.split(".")
            runs[p.key] = plan.base[section][name]
    runs.insert(0, "stage", args.stage)
    outputs.insert(0, "stage", args.stage)
    idx.insert(0, "stage", args.stage)
    meta = {"stage": args.stage, "parameters": [p.key for p in params]}
    write_parquet_atomic(runs, out / "runs.parquet", meta)
    write_parquet_atomic(outputs, out / "outputs.parquet", meta)
    write_parquet_atomic(idx, out / "indices.parquet", meta)
    n_bad = int((runs["status"] != "ok").sum())
    bad_pts = sorted(runs.loc[runs["status"] != "ok", "point"].unique().tolist())
    print(f"icelattice sensitivity-analyse: {args.stage}, {design['point'].nunique()} points, "
          f"{len(runs)} runs ({n_bad} not ok, at points {bad_pts}; left out of the statistics), "
          f"{len(idx)} index rows -> {out}", file=sys.stderr)
    return 0


def cmd_collect(args) -> int:
    out = Path(args.out_dir)
    tables = {}
    for name in ("runs", "outputs", "indices"):
        frames = [read_parquet_checked(Path(d) / f"{name}.parquet") for d in args.stage_dirs]
        tables[name] = pd.concat(frames, ignore_index=True)
    meta = {"stages": [read_parquet_metadata(Path(d) / "indices.parquet") for d in args.stage_dirs]}
    for name, df in tables.items():
        write_parquet_atomic(df, out / f"{name}.parquet", meta)
    print(f"icelattice sensitivity-collect: {len(tables['runs'])} runs, {len(tables['indices'])} "
          f"index rows -> {out}", file=sys.stderr)
    return 0


def cmd_stability(args) -> int:
    from ..atomic_io import write_text_atomic
    from .plan import design_parameters
    from .stability import ranking_stability, stability_markdown, stability_summary

    plan = _plan(args.config)
    sec = plan.section
    design = read_parquet_checked(args.design)
    outputs = read_parquet_checked(args.outputs)
    table = ranking_stability(design, design_parameters(plan, design), outputs,
                              levels=sec["morris"]["levels"], resamples=sec["bootstrap"],
                              seed=sec["seed"])
    summary = stability_summary(table, top=sec["sobol"]["top"])
    write_parquet_atomic(table, args.out, {"summary": summary})
    write_text_atomic(stability_markdown(table, summary), Path(args.out).with_suffix(".md"))
    print(f"icelattice sensitivity-stability: trajectories {summary['trajectories']}, Spearman rho "
          f"{summary['spearman_rho']:.3f}, top {summary['top']} same: {summary['top_same']} -> "
          f"{args.out}", file=sys.stderr)
    return 0


def cmd_summary(args) -> int:
    from ..atomic_io import write_text_atomic
    from .summary import summary_markdown

    res = Path(args.results)
    text = summary_markdown(read_parquet_checked(res / "indices.parquet"),
                            read_parquet_checked(res / "outputs.parquet"))
    write_text_atomic(text, args.out)
    print(f"icelattice sensitivity-summary: -> {args.out}", file=sys.stderr)
    return 0


def cmd_plots(args) -> int:
    from ..atomic_io import stamp_png
    from .plots import make_sensitivity_plots

    paths = make_sensitivity_plots(args.results, args.out)
    for p in paths:
        stamp_png(p, {"config": args.config})
    print(f"icelattice sensitivity-plots: {len(paths)} plots -> {args.out}", file=sys.stderr)
    return 0


def _cfg(p):
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    p.add_argument("--config", required=True, metavar="FILE", help="resolved config with the section")


def add_sensitivity_commands(sub) -> None:
    p = sub.add_parser("sensitivity-design", help="SALib design of one sensitivity stage")
    _cfg(p)
    p.add_argument("--stage", choices=STAGES, required=True)
    p.add_argument("--morris-indices", default=None, help="Morris indices (Sobol stage by ranking)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("design-run", help="run design points on common sheets at every velocity")
    _cfg(p)
    p.add_argument("--section", default="sensitivity", choices=("sensitivity", "calibrate"))
    p.add_argument("--design", required=True)
    p.add_argument("--points", required=True, help="N or N-M (inclusive)")
    p.add_argument("--run-dir", required=True, help="folder of the run folders")
    p.add_argument("--out", required=True, help="the runs table (Parquet)")
    p.set_defaults(func=cmd_design_run)

    p = sub.add_parser("sensitivity-analyse", help="outputs and SALib indices of one stage")
    _cfg(p)
    p.add_argument("--stage", choices=STAGES, required=True)
    p.add_argument("--design", required=True)
    p.add_argument("--out-dir", required=True)
    p.add_argument("tables", nargs="+")
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser("sensitivity-collect", help="runs.parquet and indices.parquet of all stages")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS)
    p.add_argument("--out-dir", required=True)
    p.add_argument("stage_dirs", nargs="+")
    p.set_defaults(func=cmd_collect)

    p = sub.add_parser("sensitivity-stability", help="Morris ranking of half the trajectories against all")
    _cfg(p)
    p.add_argument("--design", required=True, help="the Morris design")
    p.add_argument("--outputs", required=True, help="the Morris stage's outputs.parquet")
    p.add_argument("--out", required=True, help="the rankings (Parquet; a .md beside it)")
    p.set_defaults(func=cmd_stability)

    p = sub.add_parser("sensitivity-summary", help="Morris and Sobol indices as Markdown tables")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS)
    p.add_argument("--results", required=True, help="folder of indices.parquet and outputs.parquet")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_summary)

    p = sub.add_parser("sensitivity-plots", help="mu*/sigma ranking, indices, response curves")
    _cfg(p)
    p.add_argument("--results", required=True)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_plots)
