# Ice-induced vibration of a spring-mounted structure (config/vibration.yaml):
#   snakemake -j2 --configfile config/vibration.yaml
# With a `vibration:` config section (which needs structure.mount: spring, checked when
# the workflow is read), the default target `all` adds the vibration outputs to the
# study's own (VIBRATION_TARGETS, used by the Snakefile). The runs are the study's (sample,
# simulate, aggregate); this rule only analyses them (icelattice.vibration):
#   vibration   results/vibration/{vibration,regimes,psd}.parquet,
#               results/plots/vibration_{regimes,psd}.png

from icelattice.cli_vibration import PLOT_FILES as _VIB_PLOT_FILES
from icelattice.cli_vibration import TABLE_FILES as _VIB_TABLE_FILES

VIBRATION_DIR = f"{RESULTS}/vibration"
VIBRATION_TABLES = {k: f"{VIBRATION_DIR}/{v}" for k, v in _VIB_TABLE_FILES.items()}
VIBRATION_PLOTS = {k: f"{RESULTS}/plots/{v}" for k, v in _VIB_PLOT_FILES.items()}
VIBRATION = CFG.get("vibration") is not None
if VIBRATION:
    # checked when the workflow is read: a rigid mount, or a bad threshold, stops it in one line
    from icelattice import vibration as icevib

    icejobs.resolve_or_exit(icevib.settings, CFG)
# what `all` (Snakefile) adds: the vibration outputs with a `vibration:` section, else nothing
VIBRATION_TARGETS = (
    list(VIBRATION_TABLES.values()) + list(VIBRATION_PLOTS.values()) if VIBRATION else []
)


rule vibration:
    """Failure frequency, regime of every run and per velocity, force/displacement PSDs."""
    input:
        cfg=STUDY_CONFIG,
        summary=study_tables()["summary"],
    output:
        runs=VIBRATION_TABLES["runs"],
        regimes=VIBRATION_TABLES["regimes"],
        psd=VIBRATION_TABLES["psd"],
        regime_map=report(
            VIBRATION_PLOTS["regimes"],
            caption="../report/vibration_regimes.rst",
            category="Ice-induced vibration",
            subcategory="Regimes",
            labels={"figure": "regime map"},
        ),
        psd_plot=report(
            VIBRATION_PLOTS["psd"],
            caption="../report/vibration_psd.rst",
            category="Ice-induced vibration",
            subcategory="Spectra",
            labels={"figure": "force and displacement PSDs"},
        ),
    log:
        "results/logs/vibration.log",
    benchmark:
        "results/benchmarks/vibration.tsv"
    threads: 1
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        "export MPLBACKEND=Agg; "
        "icelattice vibration --config {input.cfg} --summary {input.summary} "
        "--out-dir $(dirname {output.runs}) --plots-dir $(dirname {output.regime_map}) > {log} 2>&1"
