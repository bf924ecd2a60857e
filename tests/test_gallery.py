"""The crack-pattern gallery shows what its title says: each run's end state and its state at the peak."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from icelattice.config import resolve_config
from icelattice.run import run_realisation
from icelattice.sampling import sample_sheet
from icelattice.sheet_io import write_sheet
from icelattice.study_plots import crack_panel, crack_panels, plot_crack_gallery


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("gallery")
    cfg = resolve_config({}, ["sheet.length_m=6", "sheet.width_m=4", "loading.end_time_s=0.2",
                              "solver.n_snapshots=3"])
    sheet = sample_sheet(cfg, 3)
    write_sheet(sheet, d / "sheet.parquet")
    row = run_realisation(cfg, sheet, 0.5, d / "r")
    return cfg, sheet, row, d


def test_panels_are_the_end_state_and_the_peak_state(run):
    cfg, sheet, row, d = run
    assert row["status"] == "ok" and row["time_of_peak_s"] < row["end_time_s"]  # two different states
    end, peak = crack_panels(0.5, d / "r", d / "sheet.parquet", cfg, peak_force_N=row["peak_force_N"])
    snaps = pd.read_parquet(d / "r" / "snapshots.parquet")
    hist = pd.read_parquet(d / "r" / "history.parquet")
    breaks = pd.read_parquet(d / "r" / "breaks.parquet")
    # end: the state after the run's last step, the last row of the history
    assert end["state"] == "end" and end["time_s"] == pytest.approx(hist["time_s"].iloc[-1], rel=1e-12)
    last = snaps[snaps["step"] == row["n_steps"]]
    last = last[~last["is_peak"]].sort_values("node")
    assert np.array_equal(end["positions_m"], last[["x_m", "y_m"]].to_numpy())
    assert end["broken_mask"].sum() == row["n_broken"] == len(breaks)
    # peak: the time of peak of the summary, the elements broken by then
    assert peak["state"] == "peak" and peak["time_s"] == pytest.approx(row["time_of_peak_s"], rel=1e-12)
    assert peak["broken_mask"].sum() == int((breaks["time_s"] <= row["time_of_peak_s"]).sum())
    assert f"end of the run: t = {end['time_s']:.3g} s" in end["title"]
    assert f"at the force peak: t = {peak['time_s']:.3g} s" in peak["title"]
    assert f"F = {row['peak_force_N'] / 1e6:.3g} MN" in peak["title"]
    assert crack_panel(0.5, d / "r", d / "sheet.parquet", cfg, state="peak")["time_s"] == peak["time_s"]
    with pytest.raises(ValueError):
        crack_panel(0.5, d / "r", d / "sheet.parquet", cfg, state="middle")


def test_gallery_draws_one_row_per_velocity(run, tmp_path):
    cfg, sheet, row, d = run
    panels = crack_panels(0.5, d / "r", d / "sheet.parquet", cfg) + crack_panels(
        0.2, tmp_path / "missing", d / "sheet.parquet", cfg, status="failed")
    assert [p.get("state") for p in panels] == ["end", "peak", None, None]
    assert "message" in panels[2] and "failed" in panels[2]["message"]
    out = plot_crack_gallery(panels, tmp_path / "g.png")
    from PIL import Image

    with Image.open(out) as im:
        w, h = im.size
    assert w > h * 0.9  # two columns: end | peak, two rows
