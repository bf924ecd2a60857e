"""The one atomic writer of every file kind, the one config writer, the one error formatter,
and the workflow layer's helpers (workflow/icelattice_jobs.py)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

from icelattice import __version__  # noqa: E402
from icelattice.atomic_io import atomic_path, save_figure_atomic, stamp_png, write_text_atomic  # noqa: E402
from icelattice.config import (ConfigError, config_hash, load_config, one_line_error,  # noqa: E402
                               resolve_config, write_config_atomic)

REPO = Path(__file__).resolve().parents[1]


def _only(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_atomic_path_keeps_the_old_file_when_interrupted(tmp_path):
    target = tmp_path / "a.txt"
    write_text_atomic("old\n", target)
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            assert tmp.parent == tmp_path and tmp.name.startswith(".a.txt.") and tmp.suffix == ".tmp"
            raise KeyboardInterrupt
    assert target.read_text() == "old\n" and _only(tmp_path) == ["a.txt"]
    write_text_atomic("new\n", tmp_path / "sub" / "a.txt")  # parent folders are created
    assert (tmp_path / "sub" / "a.txt").read_text() == "new\n"


def test_save_figure_is_atomic_closes_the_figure_and_keeps_the_format(tmp_path):
    target = tmp_path / "plots" / "f.png"
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    assert save_figure_atomic(fig, target, dpi=50) == target
    assert not plt.fignum_exists(fig.number)
    with Image.open(target) as im:
        assert im.format == "PNG"
    before = target.read_bytes()
    # killed half-way through writing: the old file stays, no temporary file is left
    fig, ax = plt.subplots()

    def half_then_killed(where, **kw):
        Path(where).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    fig.savefig = half_then_killed
    with pytest.raises(KeyboardInterrupt):
        save_figure_atomic(fig, target)
    assert not plt.fignum_exists(fig.number)
    assert target.read_bytes() == before and _only(target.parent) == ["f.png"]


def test_stamp_png_adds_text_chunks_and_keeps_others(tmp_path):
    target = tmp_path / "f.png"
    fig, _ = plt.subplots()
    save_figure_atomic(fig, target, dpi=30)
    stamp_png(target, {"a": "1", "b": {"x": 2}})
    stamp_png(target, {"c": 3})
    with Image.open(target) as im:
        assert im.text["a"] == "1" and json.loads(im.text["b"]) == {"x": 2} and im.text["c"] == "3"
    assert _only(tmp_path) == ["f.png"]


def test_one_line_error_joins_a_multi_line_config_error():
    with pytest.raises(ConfigError) as err:
        resolve_config({}, ["solver.alpha=0.5", "sheet.spacing_m=-1"])
    assert "\n" in str(err.value)
    line = one_line_error(err.value)
    assert "\n" not in line and line.startswith("invalid configuration: ")
    assert "'solver.alpha' = 0.5" in line and "sheet.spacing_m" in line and ":;" not in line
    assert one_line_error(ValueError("plain")) == "plain"


def test_config_writer_round_trips_with_its_provenance(tmp_path):
    cfg = resolve_config({}, ["study.seed=7"])
    path = write_config_atomic(cfg, tmp_path / "c.yaml", what="for a test")
    lines = path.read_text().splitlines()
    assert lines[0] == "# icelattice configuration, for a test"
    assert lines[1] == f"# icelattice {__version__}, config hash {config_hash(cfg)}, study seed 7"
    assert load_config(path) == cfg


# --------------------------------------------------------------------------- the workflow layer

@pytest.fixture()
def icejobs(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "workflow"))
    import icelattice_jobs

    return icelattice_jobs


def test_package_does_not_import_snakemake():
    code = ("import sys, icelattice.tradeoff, icelattice.study, icelattice.cli, icelattice.cli_tradeoff; "
            "print(any(m == 'snakemake' or m.startswith('snakemake.') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_config_job_writes_and_refuses_a_stale_hash(icejobs, tmp_path):
    from snakemake.exceptions import WorkflowError

    cfg = resolve_config({})
    text = json.dumps(cfg, sort_keys=True)
    icejobs.write_config_job(text, str(tmp_path / "c.yaml"), str(tmp_path / "c.log"), config_hash(cfg))
    assert load_config(tmp_path / "c.yaml") == cfg
    assert (tmp_path / "c.log").read_text().strip().endswith(f"config hash {config_hash(cfg)} -> {tmp_path / 'c.yaml'}")
    with pytest.raises(WorkflowError, match="not a config file of the current configuration"):
        icejobs.write_config_job(text, str(tmp_path / "d.yaml"), str(tmp_path / "d.log"), "0" * 16,
                                 current="results/config/run_x.yaml")
    assert not (tmp_path / "d.yaml").exists()


def test_resolve_or_exit_is_one_line(icejobs):
    with pytest.raises(SystemExit) as ex:
        icejobs.resolve_or_exit(resolve_config, {"solver": {"alpha": 0.5, "dt_factor": -1}})
    msg = str(ex.value.code)
    assert msg.startswith("icelattice workflow: invalid configuration: ") and "\n" not in msg


def test_stale_locks_are_removed_only_for_a_dead_recorded_process(icejobs, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    locks = tmp_path / ".snakemake" / "locks"
    locks.mkdir(parents=True)
    (locks / "0.input.lock").write_text("x")
    assert icejobs.recover_stale_locks() == 0  # no record: nothing touched
    icejobs.record_run()  # this live process
    assert icejobs.recover_stale_locks() == 0 and (locks / "0.input.lock").exists()
    icejobs.forget_run()
    assert not Path(icejobs.RUN_RECORD).exists()
    # a finished process's record: its locks go, with one line saying so
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    rec = {"pid": dead.pid, "start": None, "host": __import__("socket").gethostname()}
    Path(icejobs.RUN_RECORD).write_text(json.dumps(rec))
    assert icejobs.recover_stale_locks() == 1
    assert not list(locks.iterdir()) and not Path(icejobs.RUN_RECORD).exists()
    assert f"the previous run (pid {dead.pid}) did not finish; removed its 1 lock file(s)" in capsys.readouterr().err
    # another host's record: nothing touched
    (locks / "1.output.lock").write_text("x")
    Path(icejobs.RUN_RECORD).write_text(json.dumps(rec | {"host": "elsewhere"}))
    assert icejobs.recover_stale_locks() == 0 and (locks / "1.output.lock").exists()


def test_tradeoff_jobs_paths_resources_and_bad_wildcards(icejobs):
    from snakemake.exceptions import WorkflowError

    from icelattice import tradeoff as to

    tj = icejobs.TradeoffJobs.from_config({}, REPO / "config" / "tradeoff_smoke.yaml")
    p = tj.plan[0]
    w = SimpleNamespace(setting=p.id, k="0", spacing=to.spacing_id(p.setting.spacing_m))
    assert tj.spacing_m(w) == p.setting.spacing_m
    assert tj.sheet_of(w) == f"results/tradeoff/sheets/{w.spacing}/s0.parquet"
    assert tj.sheet_seed(w) == to.sheet_seed(tj.cfg, 0)
    assert tj.set_args(w).count("--set ") == len(to.run_overrides(tj.cfg, p.setting))
    # resources: 5 min start-up + 1.5 x the package's upper estimate; memory grows with the nodes
    est = to.estimate_seconds(tj.cfg, p.setting)
    assert 5 + 1.5 * est / 60 <= tj.runtime_min(w) <= 6 + 1.5 * est / 60
    assert tj.mem_mb(w) == int(1000 + 0.03 * to.estimate_nodes(tj.base, p.setting.spacing_m))
    assert len(tj.all_run_dirs()) == len(tj.plan) * tj.section["sheets"]
    assert set(tj.targets()) >= {"results/tradeoff.parquet", "results/tradeoff_table.md"}
    assert tj.base_file == f"results/tradeoff/base_{config_hash(tj.base)}.yaml"
    with pytest.raises(WorkflowError, match="not in the plan"):
        tj.setting(SimpleNamespace(setting="h9_hht_dt1", k="0"))
    with pytest.raises(WorkflowError, match="not one of the trade-off grids' spacings"):
        tj.spacing_m(SimpleNamespace(spacing="h123"))
    assert os.path.basename(icejobs.__file__) == "icelattice_jobs.py"


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_atomic_files_and_sampled_folders_get_the_mode_the_umask_allows(tmp_path, umask):
    """A plain open()/mkdir gives 0o666/0o777 less the umask; tempfile's 0o600/0o700 would make
    every result (sheets, runs, tables, plots) unreadable to anyone but its owner on a shared
    file system (the audit of issue 9: results/ was all 0o600 under umask 0o022)."""
    import pandas as pd

    from icelattice.cli import main
    from icelattice.parquet_io import write_parquet_atomic

    old = os.umask(umask)
    try:
        text = write_text_atomic("x\n", tmp_path / "a.txt")
        table = write_parquet_atomic(pd.DataFrame({"a": [1]}), tmp_path / "t.parquet", {})
        fig, ax = plt.subplots()
        png = save_figure_atomic(fig, tmp_path / "f.png", dpi=20)
        stamp_png(png, {"seed": 1})
        sheets = tmp_path / "sheets" / "v0_b0"
        assert main(["sample", "--set", "sheet.length_m=4", "--set", "sheet.width_m=3",
                     "--velocity-index", "0", "--first", "0", "--count", "1", "--out", str(sheets)]) == 0
    finally:
        os.umask(old)
    for p in (text, table, png, sheets / "r00000.parquet"):
        assert p.stat().st_mode & 0o777 == 0o666 & ~umask, p
    assert sheets.stat().st_mode & 0o777 == 0o777 & ~umask
