"""Bad input is a clear error, never a traceback or a wrong number.

- A table of bad configs and ``--set`` overrides (:data:`BAD_CONFIGS`), each with the
  fragments its message must contain (key, value, allowed range): through
  :func:`icelattice.config.resolve_config`, through the command line (exit status 2,
  one error, no traceback; ``--debug`` shows one) and through the workflow (one
  line, before any job).
- A table of damaged inputs (:data:`DAMAGED`): truncated, garbage, empty, bit-flipped
  or column-less Parquet files and sheets with impossible values, each detected by
  the reader that would use it, with a message naming the file.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from icelattice import __version__, study
from icelattice.cli import main
from icelattice.config import ConfigError, load_config, resolve_config
from icelattice.parquet_io import read_parquet_checked, read_parquet_metadata, write_parquet_atomic
from icelattice.run import run_realisation
from icelattice.sampling import sample_sheet
from icelattice.sheet_io import read_sheet, sheet_frame, write_sheet

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "config" / "smoke.yaml"

# --------------------------------------------------------------------------- bad configs
# (id, --set overrides, fragments the message must contain)
BAD_CONFIGS = [
    # unknown keys
    ("unknown-section", ["foo.bar=1"],
     ["unknown config key(s) 'foo' at the top level", "allowed keys: ", "contact, loading"]),
    ("unknown-key", ["solver.alpfa=0.1"],
     ["unknown config key(s) 'alpfa' under 'solver'", "alpha"]),
    # a velocity twice: every job ran, then aggregate stopped on "duplicate realisations"
    ("repeated-velocity", ["study.velocities_m_s=[0.2, 0.3, 0.2]"],
     ["study.velocities_m_s", "repeats 0.2 m/s", "allowed distinct velocities"]),
    # wrong types
    ("number-is-text", ["solver.alpha=abc"], ["'solver.alpha' = 'abc'", "a number in [0, 0.333333]"]),
    ("integer-is-fraction", ["study.realisations=2.5"],
     ["'study.realisations' = 2.5", "an integer in [1, 1e+06]"]),
    ("boolean-is-text", ["sheet.flat_faces=maybe"], ["'sheet.flat_faces' = 'maybe'", "of type boolean"]),
    ("section-is-number", ["solver=3"], ["'solver' = 3", "of type object"]),
    ("list-is-text", ["study.velocities_m_s=fast"], ["'study.velocities_m_s' = 'fast'", "array"]),
    ("enum", ["solver.integrator=rk4"],
     ["'solver.integrator' = 'rk4'", "one of 'hht', 'hht-newton', 'explicit'"]),
    # negative or zero physical quantities
    ("negative-length", ["sheet.length_m=-70"], ["'sheet.length_m' = -70", "(0, 100000]"]),
    ("zero-spacing", ["sheet.spacing_m=0"], ["'sheet.spacing_m' = 0", "(0, 1000]"]),
    ("zero-modulus", ["material.youngs_modulus_Pa=0"], ["'material.youngs_modulus_Pa' = 0", "(0, 1e+12]"]),
    ("zero-density", ["material.density_kg_m3=0"], ["'material.density_kg_m3' = 0", "(0, 100000]"]),
    ("negative-damping", ["material.damping_ratio=-0.01"], ["'material.damping_ratio' = -0.01", "[0, 10]"]),
    ("negative-displacement", ["loading.displacement_m=-2.5"],
     ["'loading.displacement_m' = -2.5", "(0, 10000]"]),
    ("zero-dt", ["solver.dt_factor=0"], ["'solver.dt_factor' = 0", "(0, 100]"]),
    ("negative-gap", ["loading.gap_m=-1"], ["'loading.gap_m' = -1", "[0, 1000]"]),
    ("negative-seed", ["study.seed=-1"], ["'study.seed' = -1", "an integer in [0, inf)"]),
    ("zero-realisations", ["study.realisations=0"], ["'study.realisations' = 0", "[1, 1e+06]"]),
    ("nullable-integer", ["study.max_realisations=0"],
     ["'study.max_realisations' = 0", "allowed an integer or null in [1, 1e+06]"]),
    ("nullable-number", ["structure.kind=indenter", "structure.width_m=-1"],
     ["'structure.width_m' = -1", "allowed a number or null in (0, inf)"]),
    ("nan", ["solver.alpha=.nan"], ["'solver.alpha' = nan", "a finite number"]),
    ("infinity", ["study.history_grid_s=.inf"], ["'study.history_grid_s' = inf", "a finite number"]),
    # friction and HHT ranges
    ("mu-structure-high", ["contact.mu_structure=2.5"], ["'contact.mu_structure' = 2.5", "[0, 2]"]),
    ("mu-ice-negative", ["contact.mu_ice=-0.1"], ["'contact.mu_ice' = -0.1", "[0, 2]"]),
    ("alpha-high", ["solver.alpha=0.4"], ["'solver.alpha' = 0.4", "[0, 0.333333]"]),
    ("alpha-negative", ["solver.alpha=-0.1"], ["'solver.alpha' = -0.1", "[0, 0.333333]"]),
    ("perturbation-high", ["sheet.perturbation=0.9"], ["'sheet.perturbation' = 0.9", "[0, 0.45]"]),
    ("fraction-high", ["material.weak_fraction=1.5"], ["'material.weak_fraction' = 1.5", "[0, 1]"]),
    # velocities
    ("no-velocities", ["study.velocities_m_s=[]"],
     ["'study.velocities_m_s' = []", "must not be empty", "at least 1 item"]),
    ("negative-velocity", ["study.velocities_m_s=[0.1, -0.2]"],
     ["'study.velocities_m_s.1' = -0.2", "(0, 50]"]),
    # a structure that does not face the sheet
    ("indenter-beyond-width", ["structure.kind=indenter", "structure.width_m=5", "structure.center_y_m=60"],
     ["'structure.center_y_m' = 60", "must face the sheet", "[0, 40]"]),
    ("inclined-centre-below", ["structure.kind=inclined", "structure.angle_deg=20", "structure.center_y_m=-5"],
     ["'structure.center_y_m' = -5", "must face the sheet", "[0, 40]"]),
    ("inclined-too-steep", ["structure.kind=inclined", "structure.angle_deg=75"],
     ["'structure.angle_deg' = 75", "[-60, 60]"]),
    ("indenter-without-width", ["structure.kind=indenter"], ["'structure.width_m' is required"]),
    ("indenter-too-wide", ["structure.kind=indenter", "structure.width_m=1000"],
     ["'structure.width_m' = 1000", "up to 10 x sheet.width_m = 400"]),
    ("angle-of-a-wall", ["structure.angle_deg=20"],
     ["'structure.angle_deg' = 20", "'inclined' only", "allowed 0"]),
    ("width-of-a-wall", ["structure.width_m=5"], ["'structure.width_m' = 5", "'indenter' only", "allowed null"]),
    ("gap-never-closed", ["loading.gap_m=3"], ["'loading.gap_m' = 3", "never reaches the structure", "[0, 2.5)"]),
    ("sheet-below-one-cell", ["sheet.width_m=0.5"], ["'sheet.width_m' = 0.5", "at least sheet.spacing_m"]),
    # the override syntax itself
    ("override-without-value", ["solver.alpha"], ["'solver.alpha' must look like section.key=value"]),
    ("override-without-key", ["=3"], ["'=3' has an empty key"]),
    ("override-bad-yaml", ["solver.alpha=[1"], ["'solver.alpha=[1'", "not valid YAML"]),
]


@pytest.mark.parametrize("overrides,fragments", [c[1:] for c in BAD_CONFIGS], ids=[c[0] for c in BAD_CONFIGS])
def test_bad_config_message(overrides, fragments):
    with pytest.raises(ConfigError) as exc:
        resolve_config({}, overrides)
    msg = str(exc.value)
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_a_value_breaking_two_rules_is_one_line():
    """An infinite integer breaks the type and the maximum, which word the same line: it is
    said once (the audit of issue 9 found it twice)."""
    with pytest.raises(ConfigError) as exc:
        resolve_config({}, ["study.batch_size=.inf"])
    lines = str(exc.value).splitlines()[1:]
    assert len(lines) == 1 and "'study.batch_size' = inf" in lines[0], lines


def test_every_bad_key_is_named_at_once():
    with pytest.raises(ConfigError) as exc:
        resolve_config({}, ["solver.alpha=0.5", "contact.mu_ice=3", "study.velocities_m_s=[]", "nope.x=1"])
    msg = str(exc.value)
    for key in ("'solver.alpha' = 0.5", "'contact.mu_ice' = 3", "'study.velocities_m_s' = []", "'nope'"):
        assert key in msg, msg


def test_good_values_at_the_range_ends_pass():
    cfg = resolve_config({}, ["solver.alpha=0", "contact.mu_ice=2",
                              "contact.mu_structure=0", "study.realisations=3.0",
                              "structure.kind=inclined", "structure.angle_deg=-60", "structure.center_y_m=0"])
    assert cfg["study"]["realisations"] == 3 and isinstance(cfg["study"]["realisations"], int)
    assert cfg["solver"]["alpha"] == 0.0 and cfg["contact"]["mu_ice"] == 2


def test_alpha_upper_bound_is_one_third():
    """alpha = 1/3 (the top of HHT's range, paper section 3.2) is accepted on its own and
    builds an HHT stepper; 1/3 + 1e-9 is refused naming the key and the range (1e-9 is far
    above the float rounding of 1/3, 5.6e-17, so no tolerance may let it through)."""
    cfg = resolve_config({}, ["solver.alpha=0.3333333333333333"])
    assert cfg["solver"]["alpha"] == 1.0 / 3.0
    from icelattice.scene import build_scene
    from icelattice.simulate import simulate

    small = resolve_config({}, ["solver.alpha=0.3333333333333333", "sheet.length_m=3",
                                "sheet.width_m=2"])
    scene = build_scene(small, sample_sheet(small, 0), 0.1)
    assert scene.alpha == 1.0 / 3.0
    assert simulate(scene, n_steps=3).status == "ok"  # the stepper takes it too
    with pytest.raises(ConfigError) as exc:
        resolve_config({}, [f"solver.alpha={1.0 / 3.0 + 1e-9!r}"])
    assert "'solver.alpha' = 0.33333333433333334" in str(exc.value)
    assert "[0, 0.333333]" in str(exc.value)


BAD_FILES = [
    ("missing", None, ["does not exist"]),
    ("not-yaml", "study: [1, 2\n", ["is not valid YAML"]),
    ("not-a-mapping", "- 1\n- 2\n", ["must hold a mapping of sections"]),
    ("bad-value", "contact:\n  mu_ice: 5\n", ["'contact.mu_ice' = 5", "[0, 2]"]),
]


@pytest.mark.parametrize("text,fragments", [c[1:] for c in BAD_FILES], ids=[c[0] for c in BAD_FILES])
def test_bad_config_file(tmp_path, text, fragments):
    path = tmp_path / "cfg.yaml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    for frag in fragments:
        assert frag in str(exc.value)


# --------------------------------------------------------------------------- the command line

@pytest.mark.parametrize("overrides,fragments", [c[1:] for c in BAD_CONFIGS], ids=[c[0] for c in BAD_CONFIGS])
def test_cli_reports_bad_config_without_traceback(tmp_path, capsys, overrides, fragments):
    argv = ["sample"]
    for o in overrides:
        argv += ["--set", o]
    assert main(argv + ["--out", str(tmp_path / "s.parquet")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("icelattice sample: error:") and "Traceback" not in err
    for frag in fragments:
        assert frag in err
    assert not (tmp_path / "s.parquet").exists()  # nothing ran


BAD_ARGUMENTS = [
    (["run", "--velocity", "-1", "--out", "{tmp}/run"], ["--velocity = -1.0", "(0, 50]"]),
    (["run", "--seed", "-3", "--out", "{tmp}/run"], ["--seed = -3", ">= 0"]),
    (["run", "--realisation", "-1", "--out", "{tmp}/run"], ["--realisation = -1", ">= 0"]),
    (["sample", "--seed", "-1", "--out", "{tmp}/s.parquet"], ["--seed = -1", ">= 0"]),
    (["sample", "--velocity-index", "7", "--out", "{tmp}/s"], ["--velocity-index = 7", "allowed 0..4"]),
    (["run-batch", "--velocity-index", "9", "--sheets", "{tmp}", "--out", "{tmp}/o"],
     ["--velocity-index = 9", "allowed 0..4"]),
    (["run-batch", "--velocity-index", "0", "--sheets", "{tmp}/none", "--out", "{tmp}/o"],
     ["sheet folder", "does not exist"]),
    (["run", "--sheet", "{tmp}/none.parquet", "--out", "{tmp}/run"], ["none.parquet", "does not exist"]),
]


@pytest.mark.parametrize("argv,fragments", BAD_ARGUMENTS, ids=[a[0][0] + "-" + a[0][1] for a in BAD_ARGUMENTS])
def test_cli_bad_arguments(tmp_path, capsys, argv, fragments):
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for frag in fragments:
        assert frag in err, err


SMALL = ["--set", "sheet.length_m=8", "--set", "sheet.width_m=6"]


def test_run_out_that_is_a_file_is_refused_and_kept(tmp_path, capsys):
    """``--out`` naming a file: one line naming the option (was FileExistsError, exit 1), the
    file left as it was."""
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    assert main(["run", "--quiet", "--out", str(f)] + SMALL) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--out" in err and "is a file" in err
    assert f.read_text() == "mine"


def test_run_seed_against_the_sheet_files_seed(tmp_path, capsys):
    """``--seed`` with ``--sheet``: the sheet file's recorded seed is the run's; a different
    ``--seed`` is refused naming both (it was silently ignored), the same one is accepted."""
    sheet = tmp_path / "s.parquet"
    assert main(["sample", "--seed", "3", "--out", str(sheet)] + SMALL) == 0
    capsys.readouterr()
    argv = ["run", "--dry-run", "--sheet", str(sheet), "--out", str(tmp_path / "run")] + SMALL
    assert main(argv + ["--seed", "4"]) == 2
    err = capsys.readouterr().err
    assert "--seed = 4" in err and "seed 3" in err and "Traceback" not in err
    assert main(argv + ["--seed", "3"]) == 0
    assert main(argv) == 0


def _exe() -> str:
    exe = shutil.which("icelattice", path=os.path.dirname(sys.executable) + os.pathsep + os.environ["PATH"])
    assert exe, "the icelattice console script is not installed"
    return exe


def test_every_command_help_renders_its_text_as_written():
    """argparse %-formats help strings, not descriptions (unless they name %(prog)s): a
    description's "%%" is printed as is (aggregate printed "5-95 %% band")."""
    import argparse

    from icelattice.cli import build_parser

    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert len(subs.choices) > 20
    for name, sub in subs.choices.items():
        assert "%%" not in sub.format_help(), name


def test_console_script_version_and_debug(tmp_path):
    exe = _exe()
    out = subprocess.run([exe, "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == f"icelattice {__version__}"
    bad = [exe, "run", "--set", "solver.alpha=0.5", "--out", str(tmp_path / "r")]
    out = subprocess.run(bad, capture_output=True, text=True)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "'solver.alpha' = 0.5" in out.stderr and "[0, 0.333333]" in out.stderr
    for debug in (bad[:1] + ["--debug"] + bad[1:], bad + ["--debug"]):  # before or after the command
        out = subprocess.run(debug, capture_output=True, text=True)
        assert out.returncode != 0 and "Traceback" in out.stderr and "ConfigError" in out.stderr


def test_workflow_rejects_bad_config_in_one_line(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    shutil.copy2(REPO / "Snakefile", repo / "Snakefile")
    for d in ("workflow", "config"):
        shutil.copytree(REPO / d, repo / d, ignore=shutil.ignore_patterns("__pycache__"))
    work = tmp_path / "work"
    work.mkdir()
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(repo / "Snakefile"), "--directory", str(work),
           "--configfile", str(SMOKE), "-j1", "--config", "solver={alpha: 0.5, dt_factor: -1}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "icelattice workflow:" in ln]
    assert len(lines) == 1, proc.stderr
    assert "'solver.alpha' = 0.5" in lines[0] and "'solver.dt_factor' = -1" in lines[0]
    assert "Traceback" not in proc.stderr and not (work / "results").exists()


# --------------------------------------------------------------------------- damaged inputs

@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A small finished run: sheet.parquet and the run folder's files."""
    cfg = load_config(SMOKE)
    d = tmp_path_factory.mktemp("run")
    sheet = sample_sheet(cfg, 11)
    write_sheet(sheet, d / "sheet.parquet", {"seed": 11})
    row = run_realisation(cfg, sheet, 0.2, d, realisation=0, seed=11)
    assert row["status"] == "ok"
    return d


def _truncate(p: Path):
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _garbage(p: Path):
    p.write_bytes(np.random.default_rng(1).bytes(p.stat().st_size))


def _empty(p: Path):
    p.write_bytes(b"")


def _bitflip(p: Path):
    b = bytearray(p.read_bytes())
    b[len(b) // 3] ^= 0xFF  # inside a data page: the page checksum catches it
    p.write_bytes(bytes(b))


def _directory(p: Path):
    p.unlink()
    p.mkdir()


def _missing(p: Path):
    p.unlink()


DAMAGE = {"truncated": _truncate, "garbage": _garbage, "empty": _empty, "bit-flip": _bitflip,
          "directory": _directory, "missing": _missing}
DAMAGE_MESSAGE = {"truncated": "truncated or corrupt", "garbage": "truncated or corrupt",
                  "empty": "truncated or corrupt", "bit-flip": "truncated or corrupt",
                  "directory": "is a directory", "missing": "does not exist"}

# (file in the run folder, the command line that reads it)
READERS = [
    ("sheet.parquet", ["run", "--config", str(SMOKE), "--sheet", "{d}/sheet.parquet", "--out", "{d}/again"]),
    ("snapshots.parquet", ["plot", "{d}", "--out", "{d}/png"]),
    ("history.parquet", ["plot", "{d}", "--out", "{d}/png"]),
    ("breaks.parquet", ["plot", "{d}", "--out", "{d}/png"]),
    ("summary.parquet", ["aggregate", "--config", str(SMOKE), "--out-dir", "{d}/study", "{d}"]),
]
DAMAGED = [(f, k, argv) for f, argv in READERS for k in DAMAGE]


@pytest.mark.parametrize("name,kind,argv", DAMAGED, ids=[f"{f.split('.')[0]}-{k}" for f, k, _ in DAMAGED])
def test_damaged_file_is_a_clear_error(run_folder, tmp_path, capsys, name, kind, argv):
    d = tmp_path / "run"
    shutil.copytree(run_folder, d)
    DAMAGE[kind](d / name)
    code = main([a.format(d=d) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    assert name in err and DAMAGE_MESSAGE[kind] in err, err
    assert not list(d.glob("png/*.png")) and not (d / "study" / "summary.parquet").exists()


def test_bit_flip_is_caught_by_the_page_checksum(tmp_path):
    """Without checksums a flipped byte inside a page reads back as other numbers."""
    df = pd.DataFrame({"x": np.linspace(0.0, 1.0, 5000)})
    p = write_parquet_atomic(df, tmp_path / "t.parquet", {"seed": 1})
    assert read_parquet_checked(p).equals(df)
    _bitflip(p)
    with pytest.raises(ValueError, match="t.parquet.*truncated or corrupt"):
        read_parquet_checked(p)


def _rewrite_sheet(src: Path, dst: Path, change):
    df = sheet_frame(read_sheet(src))
    change(df)
    write_parquet_atomic(df, dst, read_parquet_metadata(src))


def _nan_position(df):
    df.loc[3, "x_m"] = np.nan


def _bad_index(df):
    df.loc[df.index[df.table == "element"][0], "j"] = 10 ** 6


def _zero_mass(df):
    df.loc[0, "mass_kg"] = 0.0


def _bad_role(df):
    df.loc[0, "role"] = "floating"


def _drop_column(df):
    del df["dl_lim_m"]


def _duplicate_element(df):
    """A second spring between the nodes of element 0, as its own element E (indices in
    order): read before as a doubled spring, the run 'ok'. Appended in place (RangeIndex)."""
    extra = df.loc[df.index[df.table == "element"][0]].copy()
    extra["index"] = int((df.table == "element").sum())
    df.loc[len(df)] = extra


def _element_index_gap(df):
    df.loc[df.index[df.table == "element"][-1], "index"] = 10 ** 6


SHEET_DAMAGE = [
    ("nan-position", _nan_position, "column x_m/y_m has non-finite values"),
    ("element-index", _bad_index, "element node indices must be distinct and in [0,"),
    ("zero-mass", _zero_mass, "masses, rest lengths and limits must be positive"),
    ("unknown-role", _bad_role, "unknown node role(s) ['floating']"),
    ("missing-column", _drop_column, "lacks required column(s) dl_lim_m"),
    ("duplicate-element", _duplicate_element, "1 element(s) join a pair of nodes another element joins"),
    ("element-index-gap", _element_index_gap, "element indices must be 0..E-1 in order"),
]


@pytest.mark.parametrize("change,message", [c[1:] for c in SHEET_DAMAGE], ids=[c[0] for c in SHEET_DAMAGE])
def test_impossible_sheet_is_rejected(run_folder, tmp_path, change, message):
    bad = tmp_path / "bad.parquet"
    _rewrite_sheet(run_folder / "sheet.parquet", bad, change)
    with pytest.raises(ValueError) as exc:
        read_sheet(bad)
    assert "bad.parquet" in str(exc.value) and message in str(exc.value)


def test_summary_missing_a_realisation_is_not_complete(run_folder, tmp_path):
    """A batch summary with fewer rows than the config asks for is an error, not a smaller study."""
    with pytest.raises(ValueError, match=r"missing realisation\(s\) 1-2"):
        study.aggregate([run_folder / "summary.parquet"], expected_realisations=3)


def _no_pushed_edge(df):
    df.loc[df.role == "pushed", "role"] = "free"


def test_a_sheet_without_a_pushed_edge_is_refused_when_the_edge_pushes(run_folder, tmp_path, capsys):
    """loading.initial_motion = 'edge' moves the nodes of role 'pushed': a sheet file without
    any ran 'ok' with zero force (it would enter a study's statistics). Refused in one line
    by `icelattice run`, a failed row in run-batch; with initial_motion 'sheet' it runs."""
    from icelattice.cli import _read_batch_sheet

    bad = tmp_path / "unpushed.parquet"
    _rewrite_sheet(run_folder / "sheet.parquet", bad, _no_pushed_edge)
    argv = ["run", "--config", str(SMOKE), "--sheet", str(bad), "--quiet", "--out"]
    assert main(argv + [str(tmp_path / "r1")]) == 2
    err = capsys.readouterr().err
    assert "unpushed.parquet" in err and "no node of role 'pushed'" in err and "Traceback" not in err
    assert not (tmp_path / "r1").exists()
    with pytest.raises(ValueError, match="loading.initial_motion = 'edge'"):
        _read_batch_sheet(bad, realisation=0, seed=11, config=load_config(SMOKE))
    drift = ["--set", "loading.initial_motion=sheet", "--set", "loading.end_time_s=0.02"]
    assert main(argv + [str(tmp_path / "r2")] + drift) == 0
