"""Is the Morris ranking stable in the number of trajectories?

SALib's Morris sampler draws its trajectories one after the other from one seeded generator,
so the first ``r`` trajectories of an ``R``-trajectory design (``R >= r``, same seed) are the
``r``-trajectory design itself. The ranking of the full design is therefore compared with the
ranking of its first half at no extra cost: the check "twice the trajectories" of the issue,
read from ``R/2`` to ``R``.

:func:`ranking_stability` returns one row per (parameter, trajectories) with the parameter's
mean normalised ``mu_star`` (:func:`icelattice.sensitivity.screening.ranking`) and its rank
(1 = most influential); :func:`stability_summary` the Spearman correlation of the two rankings
and whether the top ``n`` parameters are the same set.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from .parameters import Parameter
from .screening import morris_indices, ranking

STABILITY_COLUMNS = ["parameter", "trajectories", "mean_normalised_mu_star", "rank"]


def _ranked(design, parameters, outputs, *, levels, resamples, seed, trajectories) -> pd.DataFrame:
    idx = morris_indices(design, parameters, outputs, levels=levels, resamples=resamples, seed=seed)
    r = ranking(idx).sort_values(["mean_normalised_mu_star", "parameter"], ascending=[False, True])
    r["rank"] = np.arange(1, len(r) + 1)
    r.insert(1, "trajectories", int(trajectories))
    return r[STABILITY_COLUMNS]


def ranking_stability(design: pd.DataFrame, parameters: Sequence[Parameter], outputs: pd.DataFrame,
                      *, levels: int, resamples: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Rankings of the first half of the Morris trajectories and of all of them (long table).

    ``design``: the Morris design (``point`` 0.. in trajectory order, ``k + 1`` points per
    trajectory); ``outputs``: the points' outputs (:func:`icelattice.sensitivity.points.point_outputs`).
    """
    k = len(parameters)
    n_traj = design["point"].nunique() // (k + 1)
    if n_traj < 4:
        raise ValueError(f"the ranking-stability check needs >= 4 Morris trajectories "
                         f"(2 in each half), got {n_traj} (sensitivity.morris.trajectories)")
    half = n_traj // 2
    first = design[design["point"] < half * (k + 1)]
    frames = [
        _ranked(first, parameters, outputs[outputs["point"].isin(first["point"])], levels=levels,
                resamples=resamples, seed=seed, trajectories=half),
        _ranked(design, parameters, outputs, levels=levels, resamples=resamples, seed=seed,
                trajectories=n_traj),
    ]
    return pd.concat(frames, ignore_index=True)


def stability_summary(table: pd.DataFrame, top: int = 3) -> dict:
    """Spearman correlation of the half and full rankings and whether their top ``top`` agree."""
    half_n, full_n = sorted(table["trajectories"].unique())
    half = table[table["trajectories"] == half_n].set_index("parameter")["rank"]
    full = table[table["trajectories"] == full_n].set_index("parameter")["rank"].reindex(half.index)
    rho = float(np.corrcoef(half.to_numpy(float), full.to_numpy(float))[0, 1])  # ranks: Pearson = Spearman
    top_half = set(half.nsmallest(top).index)
    top_full = set(full.nsmallest(top).index)
    return {"trajectories": [int(half_n), int(full_n)], "spearman_rho": rho,
            "top": int(top), "top_same": top_half == top_full,
            "top_half": sorted(top_half), "top_full": sorted(top_full)}


def stability_markdown(table: pd.DataFrame, summary: dict) -> str:
    """The two rankings side by side, and the verdict."""
    half_n, full_n = summary["trajectories"]
    wide = table.pivot(index="parameter", columns="trajectories", values=["rank", "mean_normalised_mu_star"])
    wide = wide.sort_values(("rank", full_n))
    lines = [f"Morris ranking with {half_n} and {full_n} trajectories (the first {half_n} of the "
             f"{full_n} are the {half_n}-trajectory design): Spearman rho = "
             f"{summary['spearman_rho']:.3f}; top {summary['top']} "
             f"{'the same' if summary['top_same'] else 'different'} "
             f"({', '.join(summary['top_half'])} / {', '.join(summary['top_full'])}).", "",
             f"| parameter | rank ({half_n}) | rank ({full_n}) | mean normalised mu* ({half_n}) "
             f"| ({full_n}) |", "|---|---|---|---|---|"]
    for p, row in wide.iterrows():
        lines.append(f"| `{p}` | {int(row[('rank', half_n)])} | {int(row[('rank', full_n)])} | "
                     f"{row[('mean_normalised_mu_star', half_n)]:.3f} | "
                     f"{row[('mean_normalised_mu_star', full_n)]:.3f} |")
    return "\n".join(lines) + "\n"
