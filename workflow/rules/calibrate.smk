# History-matching calibration against Table 2: `snakemake -j2 calibrate` (icelattice.calibration).
#
#   snakemake -j2 calibrate                                           # config/calibrate.yaml
#   snakemake -j2 calibrate --configfile config/calibrate_smoke.yaml  # tiny (tests)
#   snakemake -j2 --configfile results/calibration/best.yaml          # the best point as a study
#
# Physics: the main config; the `calibrate` section: the config's own, else config/calibrate.yaml's.
# Checked at parse time (schema, calibrated keys and ranges, a target for every study velocity).
# Jobs ({wave}: 0 .. calibrate.waves - 1; {first}-{last}: a chunk of calibrate.points_per_job points):
#   calibrate_config     results/calibration/config.yaml
#   calibrate_design     (checkpoint) results/calibration/design_w{wave}.parquet: wave 0 a Latin
#                        hypercube, wave k the not-yet-ruled-out candidates of the emulators
#                        fitted on waves 0..k-1
#   calibrate_run        results/calibration/runs/w{wave}/c{first}-{last}.parquet (+ run folders)
#   calibrate_analyse    results/calibration/{waves,region,loo,targets}.parquet, best.yaml
#   calibrate_plots      results/calibration/plots/{region,loo}.png
#   calibrate_confirm_sample / _simulate (the study's sample and simulate rules, reused),
#   calibrate_confirm_aggregate / _plots (the study's commands): results/calibration/confirmation/
#   {summary,statistics,history_bands}.parquet, plots/, sheets/, runs/ as the default study's
#   calibrate_confirm_check  results/calibration/confirmation/table2_check.{parquet,md}


wildcard_constraints:
    wave=r"\d+",


localrules:
    calibrate,
    calibrate_config,


rule calibrate:
    """History matching, best point and its confirmation study."""
    input:
        target_check(CAL_CHECKS),  # checks that depend on the main config, before any job
        f"{CAL_DIR}/waves.parquet",
        CAL_BEST,
        expand(f"{CAL_DIR}/plots/{{name}}.png", name=["region", "loo"]),
        expand(f"{CONF_DIR}/{{name}}", name=icestudy.STUDY_TABLES.values()),
        expand(f"{CONF_DIR}/plots/{{name}}", name=icestudy.PLOT_FILES.values()),
        f"{CONF_DIR}/table2_check.parquet",


rule calibrate_config:
    """The resolved calibration configuration (physics plus the calibrate section)."""
    output:
        CAL_CONFIG,
    params:
        config_json=json.dumps(CAL_PLAN.config, sort_keys=True),
    log:
        f"{RESULTS}/logs/calibration/config.log",
    run:
        write_study_config(params.config_json, output[0], log[0])


checkpoint calibrate_design:
    """Design points of wave {wave} (in the not-yet-ruled-out region of the waves before)."""
    input:
        unpack(cal_design_inputs),
        cfg=CAL_CONFIG,
    output:
        f"{CAL_DIR}/design_w{{wave}}.parquet",
    log:
        f"{RESULTS}/logs/calibration/design_w{{wave}}.log",
    params:
        designs=cal_listed_designs,
        tables=cal_listed_tables,
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice calibrate-design --config {input.cfg} --wave {wildcards.wave} "
        "--designs {params.designs} --runs {params.tables} --out {output} > {log} 2>&1"


rule calibrate_run:
    """Points {first}..{last} of wave {wave}: common sheets at every velocity (cheap setting)."""
    input:
        cfg=CAL_CONFIG,
        design=f"{CAL_DIR}/design_w{{wave}}.parquet",
    output:
        f"{CAL_DIR}/runs/w{{wave}}/c{{first}}-{{last}}.parquet",
    log:
        f"{RESULTS}/logs/calibration/run_w{{wave}}_c{{first}}-{{last}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/calibration/run_w{{wave}}_c{{first}}-{{last}}.tsv"
    threads: 1
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=2000,
        runtime=cal_run_runtime,
    params:
        run_dir=lambda w, output: os.path.dirname(output[0]),
    shell:
        "export NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads}; "
        "icelattice design-run --config {input.cfg} --section calibrate --design {input.design} "
        "--points {wildcards.first}-{wildcards.last} --run-dir {params.run_dir} "
        "--out {output} > {log} 2>&1"


rule calibrate_analyse:
    """Waves table, non-implausible region, emulator LOO diagnostics, best point as a config."""
    input:
        unpack(cal_all_inputs),
        cfg=CAL_CONFIG,
    output:
        waves=f"{CAL_DIR}/waves.parquet",
        region=f"{CAL_DIR}/region.parquet",
        loo=f"{CAL_DIR}/loo.parquet",
        targets=f"{CAL_DIR}/targets.parquet",
        best=CAL_BEST,
    log:
        f"{RESULTS}/logs/calibration/analyse.log",
    params:
        out_dir=lambda w, output: os.path.dirname(output.waves),
        designs=cal_listed_designs,
        tables=cal_listed_tables,
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice calibrate-analyse --config {input.cfg} --designs {params.designs} "
        "--runs {params.tables} --out-dir {params.out_dir} > {log} 2>&1"


rule calibrate_plots:
    """Pair plot of the non-implausible region, LOO standardised errors."""
    input:
        cfg=CAL_CONFIG,
        waves=f"{CAL_DIR}/waves.parquet",
    output:
        region=report(f"{CAL_DIR}/plots/region.png", caption="../report/calibration_region.rst",
                      category="Calibration", labels={"figure": "non-implausible region"}),
        loo=report(f"{CAL_DIR}/plots/loo.png", caption="../report/calibration_loo.rst",
                   category="Calibration", labels={"figure": "emulator LOO"}),
    log:
        f"{RESULTS}/logs/calibration/plots.log",
    params:
        results=lambda w, input: os.path.dirname(input.waves),
    conda:
        "../envs/icelattice.yaml"
    shell:
        "export MPLBACKEND=Agg; "
        "icelattice calibrate-plots --config {input.cfg} --results {params.results} "
        "--out $(dirname {output.region}) > {log} 2>&1"


# ------------------------------------------------ confirmation: the default study of best.yaml


use rule sample as calibrate_confirm_sample with:
    input:
        cfg=CAL_BEST,
    output:
        directory(f"{CONF_DIR}/sheets/v{{vi}}_b{{b}}"),
    params:
        first=lambda w: conf_batch(w)[0],
        n=lambda w: conf_batch(w)[1],
        physics_key="calibration best point",
    # the sample/simulate rules' priority and runtime count the study's batches: these are
    # the confirmation's (calibrate.confirmation.batch_size)
    priority: conf_priority
    resources:
        mem_mb=1000,
        runtime=conf_sample_runtime_min,
    log:
        f"{RESULTS}/logs/calibration/confirmation/sample_v{{vi}}_b{{b}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/calibration/confirmation/sample_v{{vi}}_b{{b}}.tsv"


use rule simulate as calibrate_confirm_simulate with:
    input:
        cfg=CAL_BEST,
        sheets=f"{CONF_DIR}/sheets/v{{vi}}_b{{b}}",
    output:
        f"{CONF_DIR}/runs/v{{vi}}_b{{b}}/summary.parquet",
    params:
        physics_key="calibration best point",
    priority: conf_priority
    resources:
        mem_mb=2000,
        runtime=conf_simulate_runtime_min,
    log:
        f"{RESULTS}/logs/calibration/confirmation/simulate_v{{vi}}_b{{b}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/calibration/confirmation/simulate_v{{vi}}_b{{b}}.tsv"


rule calibrate_confirm_aggregate:
    """The confirmation study's summary, statistics and force-history bands."""
    input:
        cfg=CAL_BEST,
        runs=conf_runs,
    output:
        **{k: f"{CONF_DIR}/{v}" for k, v in icestudy.STUDY_TABLES.items()},
    log:
        f"{RESULTS}/logs/calibration/confirmation/aggregate.log",
    params:
        out_dir=lambda w, output: os.path.dirname(output.summary),
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice aggregate --config {input.cfg} --out-dir {params.out_dir} {input.runs} > {log} 2>&1"


rule calibrate_confirm_plots:
    """The confirmation study's plots (the default study's)."""
    input:
        cfg=CAL_BEST,
        tables=expand(f"{CONF_DIR}/{{name}}", name=icestudy.STUDY_TABLES.values()),
        runs=lambda w: [f"{d}/summary.parquet" for d in conf_gallery("runs")],
        sheets=conf_gallery("sheets"),
    output:
        [f"{CONF_DIR}/plots/{v}" for v in icestudy.PLOT_FILES.values()],
    log:
        f"{RESULTS}/logs/calibration/confirmation/plots.log",
    params:
        results=lambda w, input: os.path.dirname(input.tables[0]),
        sheets=lambda w, input: os.path.dirname(input.sheets[0]),
        out=lambda w, output: os.path.dirname(output[0]),
    conda:
        "../envs/icelattice.yaml"
    shell:
        "export MPLBACKEND=Agg; "
        "icelattice study-plots --config {input.cfg} --results {params.results} --out {params.out} "
        "--sheets {params.sheets} > {log} 2>&1"


rule calibrate_confirm_check:
    """The targets (Table 2) against the confirmation study's 5-95 % bands."""
    input:
        cfg=CAL_CONFIG,
        statistics=f"{CONF_DIR}/statistics.parquet",
    output:
        report(f"{CONF_DIR}/table2_check.parquet", caption="../report/calibration_check.rst",
               category="Calibration", labels={"table": "Table 2 band check"}),
    log:
        f"{RESULTS}/logs/calibration/confirmation/check.log",
    conda:
        "../envs/icelattice.yaml"
    shell:
        "icelattice calibrate-check --config {input.cfg} --statistics {input.statistics} "
        "--out {output} > {log} 2>&1"
