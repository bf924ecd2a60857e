"""Calibration plots: the non-implausible region (pair plot) and the emulators' LOO check."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..parquet_io import read_parquet_checked
from ..atomic_io import save_figure_atomic

PLOT_FILES = {"region": "region.png", "loo": "loo.png"}


def make_calibration_plots(results_dir, out_dir, plan) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results_dir, out_dir = Path(results_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    region = read_parquet_checked(results_dir / "region.parquet")
    waves = read_parquet_checked(results_dir / "waves.parquet")
    loo = read_parquet_checked(results_dir / "loo.parquet")
    params = plan.parameters
    k = len(params)
    paths = []

    fig, axes = plt.subplots(k, k, figsize=(2.4 * k + 1, 2.4 * k + 1), squeeze=False)
    for i, pi in enumerate(params):
        for j, pj in enumerate(params):
            ax = axes[i][j]
            ci, cj = f"salib:{pi.key}", f"salib:{pj.key}"
            if i == j:
                if len(region):
                    ax.hist(region[ci], bins=20, range=pi.bounds, color="C0", alpha=0.7)
                ax.set_xlim(pi.bounds)
            else:
                if len(region):
                    ax.scatter(region[cj], region[ci], s=2, c=region["implausibility"], cmap="viridis_r",
                               vmin=0, vmax=plan.section["cutoff"], alpha=0.4)
                for w, grp in waves.groupby("wave"):
                    ax.scatter(grp[cj], grp[ci], s=12, marker="x", label=f"wave {w}", color=f"C{int(w) + 1}")
                ax.set_xlim(pj.bounds)
                ax.set_ylim(pi.bounds)
            if i == k - 1:
                ax.set_xlabel(pj.key, fontsize=7)
            if j == 0:
                ax.set_ylabel(pi.key, fontsize=7)
    if k > 1:
        axes[0][1].legend(fontsize=6)
    fig.suptitle(f"Non-implausible region after the last wave ({len(region)} candidates with "
                 f"I <= {plan.section['cutoff']:g}; colour: implausibility; x: design points)")
    fig.tight_layout()
    paths.append(out_dir / PLOT_FILES["region"])
    save_figure_atomic(fig, paths[-1], dpi=100)

    fig, ax = plt.subplots(figsize=(8, 4))
    outs = sorted(loo["output"].unique()) if len(loo) else []
    for n, out in enumerate(outs):
        e = loo.loc[loo["output"] == out, "standardised_error"].to_numpy()
        ax.plot(np.full(e.size, n) + np.linspace(-0.2, 0.2, e.size), e, "o", ms=3)
    ax.axhline(3, color="k", ls="--", lw=0.8)
    ax.axhline(-3, color="k", ls="--", lw=0.8)
    ax.set_xticks(range(len(outs)), outs, rotation=60, fontsize=7)
    ax.set_ylabel("LOO standardised error")
    within = np.mean(np.abs(loo["standardised_error"]) <= 3) if len(loo) else np.nan
    ax.set_title(f"Emulator leave-one-out check: {100 * within:.0f} % within +-3")
    fig.tight_layout()
    paths.append(out_dir / PLOT_FILES["loo"])
    save_figure_atomic(fig, paths[-1], dpi=110)
    return paths
