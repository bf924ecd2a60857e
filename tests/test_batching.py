"""Batching and scheduling do not change the numbers (DESIGN.md, "Data contract": seeds from
``SeedSequence`` keyed by (study seed, velocity index, realisation index)).

The smoke study's realisations of one velocity are sampled and run through the command line
the workflow calls (``icelattice sample`` then ``icelattice run-batch`` per batch, then
``study.aggregate``) with ``study.batch_size`` 1 and 3, batches taken in reverse order: the
sheet files and the aggregated summaries must be the same bits. Only what measures the
machine or names the batching differs: the timings and the config hash (``batch_size`` is a
config key).

Public names used: ``icelattice.cli.main`` (sample, run-batch), ``study.batches``,
``study.batch_id``, ``study.aggregate``, ``sheet_io.read_sheet``, ``sampling.sample_sheet``.
"""
from __future__ import annotations

import numba
import numpy as np
import pandas as pd
import pytest

from icelattice import study
from icelattice.cli import main
from icelattice.config import load_config
from icelattice.sampling import sample_sheet
from icelattice.sheet_io import read_sheet

from _workflow import REPO

SMOKE_FILE = REPO / "config" / "smoke.yaml"
VI = 1  # the smoke study's faster velocity (0.5 m/s): the most breaking, the most contact
# columns that measure the machine or name the config (batch_size is in the hash), or the folder
VARYING = {"runtime_s", "time_per_step_s", "setup_s", "config_hash", "run_dir"}
SHEET_ARRAYS = ("positions_m", "mass_kg", "role", "elements", "k_N_m", "c_N_s_m", "l0_m",
                "dl_lim_m", "weak")


def _study(tmp, batch_size):
    """Sample and run every batch of velocity VI (last batch first); the aggregated summary."""
    sets = ["--set", f"study.batch_size={batch_size}"]
    cfg = load_config(SMOKE_FILE, [f"study.batch_size={batch_size}"])
    n = cfg["study"]["realisations"]
    paths = []
    for b, (first, count) in reversed(list(enumerate(study.batches(n, batch_size)))):
        bid = study.batch_id(VI, b)
        sheets, runs = tmp / "sheets" / bid, tmp / "runs" / bid
        assert main(["sample", "--config", str(SMOKE_FILE), *sets, "--velocity-index", str(VI),
                     "--first", str(first), "--count", str(count), "--out", str(sheets)]) == 0
        assert main(["run-batch", "--config", str(SMOKE_FILE), *sets, "--velocity-index", str(VI),
                     "--sheets", str(sheets), "--out", str(runs)]) == 0
        paths.append(runs / "summary.parquet")
    return cfg, study.aggregate(paths, expected_realisations=n)


@pytest.fixture(scope="module")
def two_batchings(tmp_path_factory):
    return {b: _study(tmp_path_factory.mktemp(f"batch{b}"), b) for b in (1, 3)}


def test_summaries_are_bit_identical_across_batch_sizes(two_batchings):
    (cfg1, s1), (cfg3, s3) = two_batchings[1], two_batchings[3]
    n = cfg1["study"]["realisations"]
    assert n == 3 and len(study.batches(n, 1)) == 3 and len(study.batches(n, 3)) == 1
    assert s1.realisation.tolist() == s3.realisation.tolist() == [0, 1, 2]
    assert (s1.status == "ok").all() and (s1.n_broken > 0).any()  # a run that does something
    assert s1.seed.tolist() == [study.realisation_seed(cfg1["study"]["seed"], VI, r) for r in range(n)]
    assert len(set(s1.seed)) == n and s1.peak_force_N.nunique() == n  # distinct sheets
    cols = [c for c in s1.columns if c not in VARYING]
    assert {"peak_force_N", "time_of_peak_s", "n_broken", "energy_residual_J"} <= set(cols)
    # bit for bit: assert_frame_equal with exact comparison (no tolerance)
    pd.testing.assert_frame_equal(s1[cols], s3[cols], check_exact=True)
    assert (s1.config_hash != s3.config_hash).all()  # the batch size is part of the config


def test_histories_and_sheets_are_bit_identical_across_batch_sizes(two_batchings, tmp_path_factory):
    (cfg1, s1), (cfg3, s3) = two_batchings[1], two_batchings[3]
    for r in range(3):
        d1 = s1.run_dir[r]
        d3 = s3.run_dir[r]
        assert d1 != d3
        h1 = pd.read_parquet(f"{d1}/history.parquet")
        h3 = pd.read_parquet(f"{d3}/history.parquet")
        pd.testing.assert_frame_equal(h1, h3, check_exact=True)
    # the sheet files: each equals the sheet sampled directly from its seed, in any order
    base = tmp_path_factory.getbasetemp()
    for r in (2, 0, 1):
        want = sample_sheet(cfg1, study.realisation_seed(cfg1["study"]["seed"], VI, r))
        for b_size in (1, 3):
            got_dir = sorted(base.glob(f"batch{b_size}*"))[0] / "sheets" / study.batch_id(
                VI, study.batch_of(r, b_size))
            got = read_sheet(got_dir / study.sheet_file_name(r))
            for name in SHEET_ARRAYS:
                np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
                # and the same numba type (a read-only array would be a signature of its own:
                # every time loop compiled twice in a process running both sheets)
                assert numba.typeof(getattr(got, name)) == numba.typeof(getattr(want, name)), name
