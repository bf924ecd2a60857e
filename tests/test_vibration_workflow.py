"""The vibration study's workflow on the smoke config: `snakemake -j2 --configfile
config/vibration_smoke.yaml` runs every rule (the study's and the vibration analysis) and
writes the vibration tables and figures; a rigid mount with a `vibration:` section is refused
when the workflow is read."""
import numpy as np
import pandas as pd
import pytest
from _workflow import run_snakemake, run_target

from icelattice import vibration as vib
from icelattice.config import load_config


@pytest.fixture(scope="module")
def smoke_run(repo, tmp_path_factory):
    return run_target(repo, tmp_path_factory.mktemp("work"), "all", "vibration_smoke.yaml")


def test_smoke_vibration_outputs(smoke_run, repo):
    work, proc, seconds = smoke_run
    print(f"vibration smoke workflow: {seconds:.1f} s")
    cfg = load_config(repo / "config" / "vibration_smoke.yaml")
    res = work / "results"
    summary = pd.read_parquet(res / "summary.parquet")
    runs = pd.read_parquet(res / "vibration" / "vibration.parquet")
    n = len(cfg["study"]["velocities_m_s"]) * cfg["study"]["realisations"]
    assert len(summary) == len(runs) == n
    for c in ("velocity_m_s", "realisation", "status", "natural_frequency_Hz", "regime",
              *vib.FEATURE_COLUMNS, *vib.SUMMARY_STRUCTURE_COLUMNS):
        assert c in runs.columns, c
    ok = runs[runs["status"] == "ok"]
    assert len(ok) and ok["regime"].isin(vib.REGIMES).all()
    f_n = np.sqrt(cfg["structure"]["stiffness_N_m"] / cfg["structure"]["mass_kg"]) / (2 * np.pi)
    assert np.allclose(runs["natural_frequency_Hz"], f_n, rtol=1e-12)
    # the structure moved: its peak velocity over the ice's is that of the summary (same history)
    merged = ok.merge(summary, on=["velocity_m_s", "realisation"], suffixes=("", "_summary"))
    assert (merged["velocity_ratio"] > 0).all()
    regimes = pd.read_parquet(res / "vibration" / "regimes.parquet")
    assert list(regimes["velocity_m_s"]) == sorted(cfg["study"]["velocities_m_s"])
    fractions = regimes[[f"fraction_{r.replace('-', '_')}" for r in vib.REGIMES]].sum(axis=1)
    assert np.allclose(fractions, 1.0)
    psd = pd.read_parquet(res / "vibration" / "psd.parquet")
    assert {"force", "displacement"} <= set(psd["quantity"])
    for name in ("vibration_regimes", "vibration_psd"):
        assert (res / "plots" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    again = run_snakemake(repo, work, "-n", "--configfile", str(repo / "config" / "vibration_smoke.yaml"))
    assert "Nothing to be done" in again.stdout + again.stderr


def test_rigid_mount_with_vibration_section_is_refused(repo, tmp_path):
    cfg = tmp_path / "rigid.yaml"
    cfg.write_text((repo / "config" / "smoke.yaml").read_text() + "\nvibration: {}\n")
    proc = run_snakemake(repo, tmp_path, "-n", "--configfile", str(cfg), check=False)
    assert proc.returncode != 0
    assert "needs structure.mount: spring" in proc.stderr


def test_default_study_has_no_vibration_jobs(repo, tmp_path):
    proc = run_snakemake(repo, tmp_path, "-n", "--configfile", str(repo / "config" / "smoke.yaml"))
    assert "vibration" not in proc.stdout.split("Job stats:")[1]


def test_cli_refuses_a_rigid_config_in_one_line(tmp_path, capsys):
    from icelattice.cli import main

    summary = tmp_path / "summary.parquet"
    pd.DataFrame({"velocity_m_s": [0.1], "realisation": [0], "seed": [1], "peak_force_N": [1.0],
                  "time_of_peak_s": [1.0], "status": ["ok"], "run_dir": ["r"]}).to_parquet(summary)
    code = main(["vibration", "--summary", str(summary), "--out-dir", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "vibration" in err
    assert not (tmp_path / "out").exists()
