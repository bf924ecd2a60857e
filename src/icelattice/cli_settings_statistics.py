"""``icelattice settings-statistics``: the shift table, recommendation and plot of
:mod:`icelattice.settings_statistics` from the batch summaries ``runs/<setting>/v<vi>_b<b>/summary.parquet``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .config import load_config
from .atomic_io import write_text_atomic
from .parquet_io import write_parquet_atomic


def cmd_settings_statistics(args) -> int:
    import pandas as pd

    from . import settings_statistics as ss
    from . import study

    cfg = load_config(args.config)
    sec = cfg["settings_statistics"]
    settings = ss.check_settings(sec)
    by_setting: dict[str, list[Path]] = {}
    for p in args.summaries:
        p = Path(p)
        by_setting.setdefault(p.parent.parent.name, []).append(p)
    missing = sorted(set(settings) - set(by_setting))
    if missing:
        raise ValueError(f"no batch summaries of setting(s) {missing}")
    frames = []
    for name, paths in by_setting.items():
        s = study.aggregate(paths, expected_realisations=sec["sheets"],
                            velocities_m_s=cfg["study"]["velocities_m_s"])
        s.insert(0, "setting", name)
        frames.append(s)
    summary = pd.concat(frames, ignore_index=True)
    table = ss.shift_table(summary, bootstrap=sec["bootstrap"], seed=sec["seed"])
    rec = ss.recommendation(table, sec["targets"])
    out = Path(args.out_dir)
    meta = {"settings": settings, "sheets": sec["sheets"]}
    write_parquet_atomic(summary, out / "summary.parquet", meta)
    write_parquet_atomic(table, out / "settings_statistics.parquet", meta)
    write_parquet_atomic(rec, out / "recommendation.parquet", meta)
    write_text_atomic(ss.recommendation_markdown(rec, settings, sec["sheets"]), out / "recommendation.md")
    (out / "plots").mkdir(parents=True, exist_ok=True)
    ss.plot_shifts(table, out / "plots" / "settings_statistics.png")
    n_bad = int((summary["status"] != "ok").sum())
    print(f"icelattice settings-statistics: {len(summary)} runs ({n_bad} not ok, left out of the pairs), "
          f"{len(table)} rows -> {out}", file=sys.stderr)
    return 0


def add_settings_statistics_commands(sub) -> None:
    p = sub.add_parser("settings-statistics", help="solver settings judged by the error of the statistics")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS)
    p.add_argument("--config", required=True, metavar="FILE", help="resolved config with settings_statistics")
    p.add_argument("--out-dir", required=True)
    p.add_argument("summaries", nargs="+")
    p.set_defaults(func=cmd_settings_statistics)
