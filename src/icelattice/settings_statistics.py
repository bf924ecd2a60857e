"""Solver settings judged by the error of the study's statistics (``snakemake -j2 settings_statistics``).

A single sheet's peak force is chaotic in the solver settings (which element breaks first
changes with any step size), so a setting's error on one or two sheets is partly luck. What a
Monte-Carlo user needs is the error of the *statistics*: here ``settings_statistics.sheets``
common sheets per velocity (the study's realisations 0..N-1, sampled once) are run at every
named setting and at the reference setting, and per (setting, velocity, quantity) the shift of
the median and of the 5 %/95 % quantiles against the reference is reported:

- ``rel_shift`` = statistic(setting) / statistic(reference) - 1, over the sheets where both
  runs are ``ok`` (pairs);
- ``ci_low``/``ci_high``: 95 % percentile bootstrap interval of ``rel_shift``, resampling the
  *pairs* (a sheet's two runs stay together: the sheet-to-sheet scatter, common to both,
  cancels in the shift, which is what the common sheets are for);
- ``wilcoxon_p``: Wilcoxon signed-rank test of the paired differences (H0: the setting's runs
  are not shifted against the reference's on the same sheet). A paired test because the
  sheets are common: it removes the sheet-to-sheet variance that an unpaired test
  (Mann-Whitney) would have to overcome; signed-rank rather than a paired t-test because the
  per-sheet differences are heavy-tailed (a few sheets change their first macro-crack);
- ``ks_p``: two-sample Kolmogorov-Smirnov test of the two distributions (shape, not only
  location: the quantiles' check);
- ``cost_s``: the setting's median time-stepping time per run (``runtime_s``) at that
  velocity and ``speedup`` = the reference's over it.

:func:`recommendation` picks, per error target (``settings_statistics.targets``, e.g. 1/5/20 %),
the cheapest setting whose median peak force is within the target at every velocity with 95 %
confidence (the larger end of the bootstrap interval of ``|rel_shift|``).
"""
from __future__ import annotations

import math
import re
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from .config import ConfigError
from .atomic_io import save_figure_atomic

REFERENCE = "reference"
QUANTITIES = ("peak_force_N", "time_of_peak_s")
STATISTICS = {"median": 50.0, "p05": 5.0, "p95": 95.0}
_NAME = re.compile(r"^[a-z0-9][a-z0-9_.\-]*$")
TABLE_COLUMNS = ["setting", "velocity_m_s", "quantity", "statistic", "reference_value", "value",
                 "rel_shift", "ci_low", "ci_high", "n_pairs", "n_not_ok", "wilcoxon_p", "ks_p",
                 "cost_s", "reference_cost_s", "speedup"]


def check_settings(section: Mapping) -> dict[str, dict]:
    """Named settings plus ``reference`` -> their config keys; a bad name or key is a ConfigError."""
    from .sensitivity.parameters import parse_fixed

    out = {REFERENCE: parse_fixed(section["reference"], where="settings_statistics.reference")}
    for name, keys in section["settings"].items():
        if not _NAME.match(str(name)) or name == REFERENCE:
            raise ConfigError(f"config key 'settings_statistics.settings.{name}': bad setting name; "
                              f"allowed lower case, digits, '_', '.', '-' (and not {REFERENCE!r})")
        if not keys:
            raise ConfigError(f"config key 'settings_statistics.settings.{name}' must not be empty")
        out[str(name)] = parse_fixed(keys, where=f"settings_statistics.settings.{name}")
    return out


def _boot_shift(x, r, q, rng, n_boot):
    n = x.size
    idx = rng.integers(0, n, size=(n_boot, n))
    sx = np.percentile(x[idx], q, axis=1)
    sr = np.percentile(r[idx], q, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return sx / sr - 1.0


def shift_table(summary: pd.DataFrame, *, bootstrap: int = 2000, seed: int = 0) -> pd.DataFrame:
    """The shift table (:data:`TABLE_COLUMNS`) of a summary with a ``setting`` column."""
    from scipy import stats as _st  # here: the Snakefile imports this module (0.8 s)

    rng = np.random.default_rng(seed)
    ref = summary[summary["setting"] == REFERENCE]
    rows = []
    for (setting, v), grp in summary[summary["setting"] != REFERENCE].groupby(["setting", "velocity_m_s"], sort=True):
        rv = ref[np.isclose(ref["velocity_m_s"], v)]
        pair = grp.merge(rv, on="realisation", suffixes=("", "_ref"))
        ok = pair[(pair["status"] == "ok") & (pair["status_ref"] == "ok")]
        n_not_ok = int(len(pair) - len(ok))
        cost = float(grp["runtime_s"].median())
        rcost = float(rv["runtime_s"].median()) if len(rv) else math.nan
        for qty in QUANTITIES:
            x = ok[qty].to_numpy(float)
            r = ok[f"{qty}_ref"].to_numpy(float)
            n = x.size
            if n >= 2 and np.any(x != r):
                wp = float(_st.wilcoxon(x, r, zero_method="zsplit").pvalue)
                kp = float(_st.ks_2samp(x, r).pvalue)
            else:
                wp = kp = math.nan if n < 2 else 1.0
            for stat, q in STATISTICS.items():
                if n == 0:
                    rows.append((setting, float(v), qty, stat, math.nan, math.nan, math.nan, math.nan,
                                 math.nan, 0, n_not_ok, wp, kp, cost, rcost, rcost / cost))
                    continue
                sr, sx = float(np.percentile(r, q)), float(np.percentile(x, q))
                b = _boot_shift(x, r, q, rng, int(bootstrap))
                lo, hi = np.nanpercentile(b, [2.5, 97.5])
                rows.append((setting, float(v), qty, stat, sr, sx, sx / sr - 1.0, float(lo), float(hi), n,
                             n_not_ok, wp, kp, cost, rcost, rcost / cost if cost > 0 else math.nan))
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def recommendation(table: pd.DataFrame, targets: Sequence[float]) -> pd.DataFrame:
    """Per target: the cheapest setting whose median peak force is within the target at every
    velocity (``max(|ci_low|, |ci_high|)`` <= target), its worst bound and speed-up."""
    m = table[(table["quantity"] == "peak_force_N") & (table["statistic"] == "median")].copy()
    m["bound"] = np.maximum(m["ci_low"].abs(), m["ci_high"].abs())
    per = m.groupby("setting").agg(worst_bound=("bound", "max"), worst_shift=("rel_shift", lambda s: s.abs().max()),
                                   cost_s=("cost_s", "sum"), reference_cost_s=("reference_cost_s", "sum"),
                                   complete=("n_pairs", lambda s: bool((s > 0).all())))
    per["speedup"] = per["reference_cost_s"] / per["cost_s"]
    rows = []
    for t in targets:
        ok = per[(per["worst_bound"] <= t) & per["complete"]].sort_values("cost_s")
        if ok.empty:
            rows.append({"target": float(t), "setting": REFERENCE, "worst_shift": 0.0, "worst_bound": 0.0,
                         "speedup": 1.0})
        else:
            best = ok.iloc[0]
            rows.append({"target": float(t), "setting": ok.index[0], "worst_shift": float(best["worst_shift"]),
                         "worst_bound": float(best["worst_bound"]), "speedup": float(best["speedup"])})
    return pd.DataFrame(rows)


def recommendation_markdown(rec: pd.DataFrame, settings: Mapping[str, Mapping], n_sheets: int) -> str:
    lines = [f"Setting per error target of the median peak force (every velocity, 95 % bootstrap bound, "
             f"{n_sheets} common sheets per velocity):", "",
             "| target | setting | keys | worst shift | worst 95 % bound | speed-up vs reference |",
             "|---|---|---|---|---|---|"]
    for r in rec.itertuples(index=False):
        keys = ", ".join(f"{k}={v}" for k, v in settings.get(r.setting, {}).items())
        note = " (no setting met it)" if r.setting == REFERENCE else ""
        lines.append(f"| {100 * r.target:g} % | {r.setting}{note} | {keys} | {100 * r.worst_shift:.2f} % | "
                     f"{100 * r.worst_bound:.2f} % | {r.speedup:.1f}x |")
    return "\n".join(lines) + "\n"


def plot_shifts(table: pd.DataFrame, path) -> None:
    """Relative shift of the median, 5 % and 95 % quantiles against the reference, with 95 %
    bootstrap intervals, per setting and velocity (peak force and time of peak)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True, squeeze=False)
    settings = sorted(table["setting"].unique())
    for i, qty in enumerate(QUANTITIES):
        for j, stat in enumerate(STATISTICS):
            ax = axes[i][j]
            sub = table[(table["quantity"] == qty) & (table["statistic"] == stat)]
            for k, s in enumerate(settings):
                t = sub[sub["setting"] == s].sort_values("velocity_m_s")
                dx = (k - (len(settings) - 1) / 2) * 0.01
                ax.errorbar(t["velocity_m_s"] + dx, 100 * t["rel_shift"],
                            yerr=[100 * (t["rel_shift"] - t["ci_low"]), 100 * (t["ci_high"] - t["rel_shift"])],
                            fmt="o-", ms=4, capsize=2, label=s)
            ax.axhline(0, color="k", lw=0.8)
            ax.set_title(f"{qty}: {stat}", fontsize=9)
            ax.set_ylabel("shift vs reference (%)")
            if i == 1:
                ax.set_xlabel("velocity (m/s)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
