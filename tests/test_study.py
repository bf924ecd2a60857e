"""The study layer: seeds, batches, aggregation, statistics, history bands, Parquet I/O, plots."""
from __future__ import annotations

import json
import math
import os
import sys
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from scipy import stats

from icelattice import __version__, study
from icelattice.parquet_io import read_parquet_checked, read_parquet_metadata, write_parquet_atomic


# ----------------------------------------------------------------------------- seeds

def test_realisation_seed_is_the_seedsequence_formula():
    for key in [(2008, 0, 0), (2008, 4, 29), (0, 0, 0), (7, 1, 123456)]:
        want = int(np.random.SeedSequence(list(key)).generate_state(1, np.uint64)[0] >> np.uint64(1))
        got = study.realisation_seed(*key)
        assert got == want
        assert type(got) is int
        assert 0 <= got < 2**63
        np.random.default_rng(got)  # usable as a generator seed


def test_realisation_seeds_are_distinct_and_key_sensitive():
    seeds = {study.realisation_seed(2008, v, r) for v in range(5) for r in range(200)}
    assert len(seeds) == 5 * 200
    assert study.realisation_seed(2008, 1, 2) != study.realisation_seed(2008, 2, 1)
    assert study.realisation_seed(2008, 0, 0) != study.realisation_seed(2009, 0, 0)


# Independence of batching and scheduling is checked on the numbers themselves (sheets,
# histories and summaries of the smoke study at batch sizes 1 and 3): tests/test_batching.py.


def test_realisation_seed_rejects_negative_keys():
    with pytest.raises(ValueError, match="velocity_index"):
        study.realisation_seed(2008, -1, 0)


# ----------------------------------------------------------------------------- batches

@pytest.mark.parametrize("n,size", [(1, 1), (30, 1), (30, 7), (30, 30), (30, 100), (3, 2), (0, 4)])
def test_batches_cover_every_realisation_exactly_once(n, size):
    bs = study.batches(n, size)
    covered = [r for first, count in bs for r in range(first, first + count)]
    assert covered == list(range(n))
    assert all(1 <= count <= size for _, count in bs)
    assert len(bs) == math.ceil(n / size)


def test_batches_example_and_errors():
    assert study.batches(3, 2) == [(0, 2), (2, 1)]
    assert study.batch_of(2, 2) == 1 and study.batch_id(1, 0) == "v1_b0"
    with pytest.raises(ValueError, match="batch_size"):
        study.batches(3, 0)
    with pytest.raises(ValueError, match="n_realisations"):
        study.batches(-1, 2)


# ----------------------------------------------------------------------------- statistics

def _summary():
    rows = []
    # v = 0.1: four ok runs (1, 2, 3, 4 MN) and one failed with an absurd value, never averaged
    for r, f in enumerate([1e6, 2e6, 3e6, 4e6]):
        rows.append(dict(velocity_m_s=0.1, realisation=r, seed=r, peak_force_N=f,
                         time_of_peak_s=float(r + 1), status="ok"))
    rows.append(dict(velocity_m_s=0.1, realisation=4, seed=4, peak_force_N=1e12,
                     time_of_peak_s=1e3, status="diverged"))
    # v = 0.2: one ok run, one failed with NaN
    rows.append(dict(velocity_m_s=0.2, realisation=0, seed=10, peak_force_N=5e6,
                     time_of_peak_s=2.0, status="ok"))
    rows.append(dict(velocity_m_s=0.2, realisation=1, seed=11, peak_force_N=np.nan,
                     time_of_peak_s=np.nan, status="solver_failed"))
    return pd.DataFrame(rows)


def test_statistics_counts_and_excludes_failed_rows():
    st = study.statistics(_summary()).set_index("velocity_m_s")
    assert st.loc[0.1, ["n_total", "n_ok", "n_failed"]].tolist() == [5, 4, 1]
    assert st.loc[0.2, ["n_total", "n_ok", "n_failed"]].tolist() == [2, 1, 1]
    x = np.array([1e6, 2e6, 3e6, 4e6])
    assert st.loc[0.1, "peak_force_mean_N"] == pytest.approx(2.5e6)
    assert st.loc[0.1, "peak_force_std_N"] == pytest.approx(x.std(ddof=1))
    assert st.loc[0.1, "peak_force_median_N"] == pytest.approx(2.5e6)
    assert st.loc[0.1, "peak_force_p05_N"] == pytest.approx(np.percentile(x, 5))
    assert st.loc[0.1, "peak_force_p95_N"] == pytest.approx(np.percentile(x, 95))
    assert st.loc[0.1, "time_of_peak_mean_s"] == pytest.approx(2.5)
    # one ok row: mean and median are its value, spread and CI undefined
    assert st.loc[0.2, "peak_force_mean_N"] == 5e6 and st.loc[0.2, "peak_force_median_N"] == 5e6
    assert np.isnan(st.loc[0.2, "peak_force_std_N"]) and np.isnan(st.loc[0.2, "peak_force_ci95_low_N"])
    for col in ("peak_force_mean_N", "peak_force_std_N", "peak_force_median_N", "peak_force_p05_N",
                "peak_force_p95_N", "peak_force_ci95_low_N", "peak_force_ci95_high_N",
                "time_of_peak_mean_s", "time_of_peak_ci95_high_s"):
        assert col in st.columns


def test_statistics_ci95_is_the_student_t_interval_of_the_mean():
    st = study.statistics(_summary()).set_index("velocity_m_s")
    s = np.std([1e6, 2e6, 3e6, 4e6], ddof=1)
    t = 3.182446305284263  # t_{0.975, 3}
    assert stats.t.ppf(0.975, 3) == pytest.approx(t)
    # mean_ci95 takes t from scipy.special.stdtrit, the function scipy.stats.t.ppf calls:
    # the same bits for every sample size
    rng = np.random.default_rng(1)
    for n in (2, 3, 5, 15, 30, 151, 1000):
        x = rng.normal(2e6, 3e5, n)
        half = stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / np.sqrt(n)
        assert study.mean_ci95(x) == (x.mean(), x.mean() - half, x.mean() + half)
    assert st.loc[0.1, "peak_force_ci95_low_N"] == pytest.approx(2.5e6 - t * s / 2)
    assert st.loc[0.1, "peak_force_ci95_high_N"] == pytest.approx(2.5e6 + t * s / 2)
    # large-sample limit: close to the normal interval
    x = np.random.default_rng(0).normal(10.0, 2.0, 4000)
    m, lo, hi = study.mean_ci95(x)
    assert hi - m == pytest.approx(1.959964 * x.std(ddof=1) / math.sqrt(x.size), rel=1e-3)


def test_convergence_running_mean():
    conv = study.convergence(_summary())
    c = conv[conv.velocity_m_s == 0.1]
    assert c["n_realisations"].tolist() == [1, 2, 3, 4]
    assert c["mean"].tolist() == pytest.approx([1e6, 1.5e6, 2e6, 2.5e6])
    assert np.isnan(c["ci95_low"].iloc[0])
    assert c["ci95_high"].iloc[-1] == pytest.approx(study.mean_ci95([1e6, 2e6, 3e6, 4e6])[2])


# ----------------------------------------------------------------------------- aggregate

def _write_batches(tmp_path, summary, sizes):
    paths = []
    for k, (v, grp) in enumerate(summary.groupby("velocity_m_s")):
        for b, (first, count) in enumerate(study.batches(len(grp), sizes)):
            d = tmp_path / "runs" / study.batch_id(k, b)
            part = grp[(grp.realisation >= first) & (grp.realisation < first + count)]
            write_parquet_atomic(part.iloc[::-1], d / "summary.parquet", {})
            paths.append(d / "summary.parquet")
    return paths


def test_aggregate_concatenates_and_sorts(tmp_path):
    paths = _write_batches(tmp_path, _summary(), 2)
    out = study.aggregate(reversed(paths), velocities_m_s=[0.1, 0.2])
    assert len(out) == 7
    assert list(zip(out.velocity_m_s, out.realisation)) == [
        (0.1, 0), (0.1, 1), (0.1, 2), (0.1, 3), (0.1, 4), (0.2, 0), (0.2, 1)]
    assert out.loc[0, "run_dir"].endswith(os.path.join("v0_b0", "r00000"))
    assert (out.status == "ok").sum() == 5  # failed rows are kept


def test_aggregate_rejects_duplicates_and_gaps(tmp_path):
    s = _summary()
    paths = _write_batches(tmp_path, s, 2)
    with pytest.raises(ValueError, match="duplicate.*realisation 0"):
        study.aggregate(paths + paths[:1])
    with pytest.raises(ValueError, match="missing realisation"):
        study.aggregate([p for p in paths if "v0_b1" not in str(p)])
    with pytest.raises(ValueError, match="missing realisation.*5-9"):
        study.aggregate(paths, expected_realisations=10)
    with pytest.raises(ValueError, match="velocities"):
        study.aggregate(paths, velocities_m_s=[0.1, 0.2, 0.3])


# ----------------------------------------------------------------------------- history bands

def _history(path, t, f):
    write_parquet_atomic(pd.DataFrame({"time_s": t, "force_normal_N": f}), path, {})
    return path


def test_history_bands_median_band_and_counts(tmp_path):
    t = np.linspace(0.0, 2.0, 41)
    paths = [_history(tmp_path / f"h{a}.parquet", t, a * t) for a in (1.0, 2.0, 3.0)]
    short = _history(tmp_path / "short.parquet", t[:21], 10.0 * t[:21])  # ends at 1 s
    bands = study.history_bands({0.3: paths + [short], 0.1: paths}, 0.25)
    assert list(bands.columns) == study.HISTORY_BAND_COLUMNS
    b1 = bands[bands.velocity_m_s == 0.1]
    assert b1.time_s.tolist() == pytest.approx(np.arange(0, 2.0001, 0.25))
    assert b1.force_normal_median_N.to_numpy() == pytest.approx(2.0 * b1.time_s.to_numpy())
    assert b1.force_normal_p05_N.to_numpy() == pytest.approx(np.percentile([1, 2, 3], 5) * b1.time_s)
    assert b1.force_normal_p95_N.to_numpy() == pytest.approx(np.percentile([1, 2, 3], 95) * b1.time_s)
    assert (b1.n_runs == 3).all()
    b3 = bands[bands.velocity_m_s == 0.3]
    assert b3[b3.time_s <= 1.0].n_runs.eq(4).all() and b3[b3.time_s > 1.0].n_runs.eq(3).all()
    at = b3.set_index("time_s")
    assert at.loc[0.5, "force_normal_median_N"] == pytest.approx(np.median([0.5, 1.0, 1.5, 5.0]))
    assert at.loc[1.5, "force_normal_median_N"] == pytest.approx(3.0)  # the short run left out


def test_history_bands_interpolate_between_records(tmp_path):
    p = _history(tmp_path / "h.parquet", np.array([0.0, 1.0]), np.array([0.0, 10.0]))
    bands = study.history_bands({0.2: [p]}, [0.25, 0.5, 2.0])
    assert bands.time_s.tolist() == [0.25, 0.5]  # 2.0 s is after the run's end: no row
    assert bands.force_normal_median_N.tolist() == pytest.approx([2.5, 5.0])


# ----------------------------------------------------------------------------- Parquet I/O

def test_atomic_writer_round_trips_metadata_and_leaves_no_temp_file(tmp_path):
    df = pd.DataFrame({"a": [1, 2, 3], "b_N": [0.5, np.nan, 2.0], "s": ["ok", "x", "ok"]})
    meta = {"config_hash": "0123456789abcdef", "config": {"study": {"seed": 1, "v": [0.1, 0.2]}},
            "n": np.int64(3)}
    path = write_parquet_atomic(df, tmp_path / "sub" / "t.parquet", meta)
    assert sorted(os.listdir(path.parent)) == ["t.parquet"]
    back = read_parquet_checked(path, ["a", "b_N"])
    pd.testing.assert_frame_equal(back, df)
    got = read_parquet_metadata(path)
    assert got["config_hash"] == "0123456789abcdef"
    assert got["config"] == {"study": {"seed": 1, "v": [0.1, 0.2]}}
    assert got["n"] == 3 and got["icelattice_version"] == __version__
    raw = pq.read_schema(path).metadata
    assert json.loads(raw[b"config"]) == meta["config"]  # plain JSON, readable by any tool


def test_atomic_writer_failure_keeps_the_old_file(tmp_path):
    path = tmp_path / "t.parquet"
    write_parquet_atomic(pd.DataFrame({"a": [1]}), path, {"config_hash": "old"})
    with pytest.raises(TypeError):
        write_parquet_atomic(pd.DataFrame({"a": [2]}), path, {"bad": object()})

    class Boom(Exception):
        pass

    import pyarrow.parquet as _pq
    real = _pq.write_table

    def failing(table, where, **kw):
        real(table, where, **kw)
        raise Boom  # e.g. interrupted after writing

    _pq.write_table = failing
    try:
        with pytest.raises(Boom):
            write_parquet_atomic(pd.DataFrame({"a": [3]}), path, {})
    finally:
        _pq.write_table = real
    assert os.listdir(tmp_path) == ["t.parquet"]
    assert read_parquet_checked(path)["a"].tolist() == [1]
    assert read_parquet_metadata(path)["config_hash"] == "old"


def test_read_parquet_checked_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.parquet"
    with pytest.raises(ValueError, match="nope.parquet.*does not exist"):
        read_parquet_checked(missing)
    good = write_parquet_atomic(pd.DataFrame({"a": np.arange(1000.0)}), tmp_path / "g.parquet", {})
    data = good.read_bytes()
    trunc = tmp_path / "truncated.parquet"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated.parquet.*truncated or corrupt"):
        read_parquet_checked(trunc)
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"this is not parquet at all")
    with pytest.raises(ValueError, match="junk.parquet.*truncated or corrupt"):
        read_parquet_checked(junk)
    empty = tmp_path / "empty.parquet"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty.parquet"):
        read_parquet_checked(empty)
    with pytest.raises(ValueError, match=r"g.parquet.*lacks required column\(s\) b, c; it has: a"):
        read_parquet_checked(good, ["a", "b", "c"])
    with pytest.raises(ValueError, match="is a directory"):
        read_parquet_checked(tmp_path)


# ----------------------------------------------------------------------------- aggregate CLI + plots

def _fake_study(tmp_path, cfg):
    """Batch run folders as run-batch writes them (synthetic numbers), 2 velocities x 3 realisations."""
    rng = np.random.default_rng(1)
    dirs = []
    for vi, v in enumerate(cfg["study"]["velocities_m_s"]):
        for b, (first, count) in enumerate(study.batches(cfg["study"]["realisations"],
                                                         cfg["study"]["batch_size"])):
            d = tmp_path / "results" / "runs" / study.batch_id(vi, b)
            rows = []
            for r in range(first, first + count):
                t = np.linspace(0, 1.0, 51)
                f = rng.uniform(1e6, 3e6) * np.sin(np.pi * t) ** 2
                ok = not (vi == 1 and r == 2)
                write_parquet_atomic(pd.DataFrame({"time_s": t, "force_normal_N": f}),
                                     d / study.run_dir_name(r) / "history.parquet", {})
                rows.append(dict(velocity_m_s=v, realisation=r,
                                 seed=study.realisation_seed(cfg["study"]["seed"], vi, r),
                                 peak_force_N=f.max() if ok else np.nan, time_of_peak_s=0.5,
                                 status="ok" if ok else "diverged", reason="" if ok else "NaN"))
            write_parquet_atomic(pd.DataFrame(rows), d / "summary.parquet", {})
            dirs.append(d)
    return dirs


def test_cli_aggregate_writes_the_study_tables(tmp_path, capsys):
    from icelattice.cli_study import main
    from icelattice.config import config_hash, resolve_config

    sets = ["study.velocities_m_s=[0.2, 0.5]", "study.realisations=3", "study.batch_size=2"]
    cfg = resolve_config({}, sets)
    dirs = _fake_study(tmp_path, cfg)
    out = tmp_path / "results"
    args = ["aggregate", "--out-dir", str(out)] + [a for s in sets for a in ("--set", s)]
    assert main(args + [str(d) for d in dirs]) == 0
    summary = read_parquet_checked(out / "summary.parquet", study.SUMMARY_REQUIRED)
    assert len(summary) == 6 and summary.run_dir.iloc[0] == os.path.join("runs", "v0_b0", "r00000")
    st = read_parquet_checked(out / "statistics.parquet", ["n_total", "n_ok", "n_failed"])
    assert st.n_failed.tolist() == [0, 1]
    bands = read_parquet_checked(out / "history_bands.parquet", study.HISTORY_BAND_COLUMNS)
    assert set(bands.velocity_m_s) == {0.2, 0.5}
    for name in study.STUDY_TABLES.values():
        meta = read_parquet_metadata(out / name)
        assert meta["config_hash"] == config_hash(cfg)
        assert meta["icelattice_version"] == __version__
        assert meta["config"] == json.loads(json.dumps(cfg))
    assert not [p for p in os.listdir(out) if p.startswith(".")]
    # a batch missing: a clear one-line error, exit code 2
    assert main(args + [str(d) for d in dirs[1:]]) == 2
    assert "missing realisation" in capsys.readouterr().err
    assert main(["aggregate", "--set", "study.seed=-3", "--out-dir", str(out), str(dirs[0])]) == 2
    assert "study.seed" in capsys.readouterr().err


def test_cli_aggregate_refuses_batches_run_with_other_physics(tmp_path, capsys):
    """The study tables carry the given config as their provenance: batch summaries that
    record another numbers-determining config (run-batch writes it in their metadata) are
    refused in one line naming the keys; keys that only shape the tables may differ. Before,
    runs at alpha 0.1 aggregated under --set solver.alpha=0 gave tables stamped alpha 0."""
    from icelattice.cli_study import main
    from icelattice.config import physics_config, resolve_config

    sets = ["study.velocities_m_s=[0.2, 0.5]", "study.realisations=3", "study.batch_size=2"]
    cfg = resolve_config({}, sets)
    dirs = _fake_study(tmp_path, cfg)
    ran = resolve_config(physics_config(cfg) | {"study": {"seed": cfg["study"]["seed"],
                                                          "velocities_m_s": [0.2, 0.5]}})
    for d in dirs:  # as run-batch writes them: the run config in the metadata
        df = read_parquet_checked(d / "summary.parquet", ["velocity_m_s"])
        write_parquet_atomic(df, d / "summary.parquet", {"config": ran})
    out = tmp_path / "results"
    args = ["aggregate", "--out-dir", str(out)] + [a for s in sets for a in ("--set", s)]
    runs = [str(d) for d in dirs]
    assert main(args + ["--set", "study.history_grid_s=0.05"] + runs) == 0
    capsys.readouterr()
    for extra, key in ((["solver.alpha=0"], "solver.alpha = 0.1 there, 0 here"),
                       (["study.seed=9"], "study.seed = 2008 there, 9 here"),
                       (["study.psd_segment_s=4"], "study.psd_segment_s = 2.0 there, 4"),
                       (["material.weak_fraction=0.2", "solver.alpha=0"], "material.weak_fraction")):
        (out / "summary.parquet").unlink(missing_ok=True)
        assert main(args + [a for s in extra for a in ("--set", s)] + runs) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert "summary.parquet" in err and key in err, err
        assert not (out / "summary.parquet").exists()  # nothing written


def test_study_plots_write_every_png(tmp_path, monkeypatch):
    from icelattice import cli_study
    from icelattice.config import resolve_config

    sets = ["study.velocities_m_s=[0.2, 0.5]", "study.realisations=3", "study.batch_size=2",
            "sheet.length_m=6", "sheet.width_m=4"]
    cfg = resolve_config({}, sets)
    dirs = _fake_study(tmp_path, cfg)
    out = tmp_path / "results"
    flags = [a for s in sets for a in ("--set", s)]
    assert cli_study.main(["aggregate", "--out-dir", str(out)] + flags + [str(d) for d in dirs]) == 0
    # crack-pattern inputs of realisation 0: a 3 x 3 grid, one element broken
    pos = np.array([[x, y] for x in range(3) for y in range(3)], dtype=float)
    elements = np.array([[0, 1], [1, 2], [0, 3], [3, 4], [4, 5], [1, 4]])
    for vi in range(2):
        run = out / "runs" / study.batch_id(vi, 0) / "r00000"
        write_parquet_atomic(pd.DataFrame({"snapshot": 0, "time_s": 1.0, "node": np.arange(9),
                                           "x_m": pos[:, 0], "y_m": pos[:, 1]}), run / "snapshots.parquet", {})
        write_parquet_atomic(pd.DataFrame({"time_s": [0.5], "step": [5], "element": [3], "i": [3],
                                           "j": [4], "x_m": [0.5], "y_m": [1.0]}), run / "breaks.parquet", {})
    from icelattice.plotting import structure_segments_for_sheet
    from icelattice.sheet import ROLE_FACE, ROLE_FREE, Sheet
    from icelattice.sheet_io import write_sheet

    role = np.where(pos[:, 0] == 2.0, ROLE_FACE, ROLE_FREE)
    e = len(elements)
    sheet = Sheet(pos, np.ones(9), role, elements, np.ones(e), np.zeros(e), np.ones(e),
                  np.full(e, 0.01), np.zeros(e, bool), 2.0, 2.0, 1.0)
    for vi in range(2):
        write_sheet(sheet, out / "sheets" / study.batch_id(vi, 0) / "r00000.parquet")
    drawn = []

    def draw(ax, positions_m, elements_, broken_mask, structure_segments):
        drawn.append((positions_m.shape, elements_.shape, broken_mask.tolist(), structure_segments.shape))
        ax.plot(positions_m[:, 0], positions_m[:, 1], ".")

    monkeypatch.setitem(sys.modules, "icelattice.plotting",
                        types.SimpleNamespace(draw_crack_pattern=draw,
                                              structure_segments_for_sheet=structure_segments_for_sheet))
    plots = tmp_path / "plots"
    assert cli_study.main(["study-plots", "--results", str(out), "--out", str(plots)] + flags) == 0
    assert sorted(os.listdir(plots)) == sorted(study.PLOT_FILES.values())
    for name in study.PLOT_FILES.values():
        assert (plots / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert drawn == [((9, 2), (6, 2), [False, False, False, True, False, False], (1, 2, 2))] * 2
    # the workflow's split: study-plots --plots writes only those named, and crack-gallery
    # draws the same gallery from the batch folders holding realisation 0, before the aggregate
    some = tmp_path / "some"
    assert cli_study.main(["study-plots", "--results", str(out), "--out", str(some),
                           "--plots", "convergence", "peak_force"] + flags) == 0
    assert sorted(os.listdir(some)) == ["convergence.png", "peak_force.png"]
    drawn.clear()
    gallery = tmp_path / "gallery" / "crack_patterns.png"
    first_batches = [str(d) for d in dirs if d.name.endswith("_b0")]
    assert len(first_batches) == 2
    assert cli_study.main(["crack-gallery", "--sheets", str(out / "sheets"), "--out", str(gallery)]
                          + flags + first_batches) == 0
    assert gallery.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert drawn == [((9, 2), (6, 2), [False, False, False, True, False, False], (1, 2, 2))] * 2
    with pytest.raises(SystemExit) as exit_:
        cli_study.main(["study-plots", "--results", str(out), "--out", str(some), "--plots", "bands"])
    assert exit_.value.code == 2


def test_structure_segments_follow_the_config():
    from icelattice.config import resolve_config
    from icelattice.plotting import structure_segments_for_sheet
    from icelattice.sampling import sample_sheet

    cfg = resolve_config({"loading": {"gap_m": 0.5}})
    sheet = sample_sheet(cfg, 1)
    seg = structure_segments_for_sheet(cfg, sheet)
    assert seg.shape == (1, 2, 2) and np.allclose(seg[0, :, 0], 70.5)
    assert seg[0, :, 1].min() < 0.0 and seg[0, :, 1].max() > 40.0  # spans the sheet
    cfg = resolve_config({"structure": {"kind": "indenter", "width_m": 10.0, "center_y_m": 15.0}})
    assert np.allclose(structure_segments_for_sheet(cfg, sheet)[0], [[70.0, 10.0], [70.0, 20.0]])
