# Solver settings judged by the error of the statistics: `snakemake -j2 settings_statistics`
# (icelattice.settings_statistics).
#
#   snakemake -j2 settings_statistics                                   # config/settings_statistics.yaml
#   snakemake -j2 settings_statistics --configfile config/settings_statistics_smoke.yaml
#
# Physics: the main config; the `settings_statistics` section: the config's own, else
# config/settings_statistics.yaml's. The N sheets per velocity are the study's realisations
# 0..N-1 (sampled once, common to every setting).
# Jobs ({ssetting}: a setting name or `reference`):
#   settings_statistics_config   results/settings_statistics/{config,base}.yaml
#   settings_statistics_sample   results/settings_statistics/sheets/v{vi}_b{b}/ (the study's sample rule)
#   settings_statistics_run      results/settings_statistics/runs/{ssetting}/v{vi}_b{b}/summary.parquet
#   settings_statistics_analyse  results/settings_statistics/{summary,settings_statistics,
#                                recommendation}.parquet, recommendation.md, plots/settings_statistics.png


wildcard_constraints:
    ssetting="|".join(re.escape(s) for s in SS_SETTINGS) if SS_SETTINGS else "reference",


localrules:
    settings_statistics,
    settings_statistics_config,


rule settings_statistics:
    """Shift of the study's statistics per solver setting, recommendation table, plot."""
    input:
        target_check(SS_CHECKS),  # checks that depend on the main config, before any job
        f"{SS_DIR}/settings_statistics.parquet",
        f"{SS_DIR}/recommendation.md",


rule settings_statistics_config:
    """The resolved config (with the section) and the base every sheet and run reads."""
    output:
        cfg=f"{SS_DIR}/config.yaml",
        base=f"{SS_DIR}/base.yaml",
    params:
        config_json=json.dumps(SS_CFG, sort_keys=True),
        base_json=SS_BASE_JSON,
    log:
        f"{RESULTS}/logs/settings_statistics/config.log",
    run:
        write_study_config(params.config_json, output.cfg, log[0])
        write_study_config(params.base_json, output.base, log[0])


use rule sample as settings_statistics_sample with:
    input:
        cfg=f"{SS_DIR}/base.yaml",
    output:
        directory(f"{SS_DIR}/sheets/v{{vi}}_b{{b}}"),
    params:
        first=lambda w: ss_batch(w)[0],
        n=lambda w: ss_batch(w)[1],
        physics_key="settings_statistics sheets",
    # the sample rule's priority and runtime count the study's batches: these are ours
    priority: ss_priority
    resources:
        mem_mb=1000,
        runtime=ss_sample_runtime_min,
    log:
        f"{RESULTS}/logs/settings_statistics/sample_v{{vi}}_b{{b}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/settings_statistics/sample_v{{vi}}_b{{b}}.tsv"


rule settings_statistics_run:
    """The common sheets of batch {b} at velocity index {vi} with setting {ssetting}."""
    input:
        cfg=f"{SS_DIR}/base.yaml",
        sheets=f"{SS_DIR}/sheets/v{{vi}}_b{{b}}",
    output:
        f"{SS_DIR}/runs/{{ssetting}}/v{{vi}}_b{{b}}/summary.parquet",
    params:
        sets=ss_set_args,
    log:
        f"{RESULTS}/logs/settings_statistics/run_{{ssetting}}_v{{vi}}_b{{b}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/settings_statistics/run_{{ssetting}}_v{{vi}}_b{{b}}.tsv"
    threads: 1
    priority: ss_run_priority
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=2000,
        runtime=lambda w: int(5 + ss_batch(w)[1] * SS["runtime_min_per_sheet"]),
    shell:
        "export NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads}; "
        "icelattice run-batch --config {input.cfg} {params.sets} --velocity-index {wildcards.vi} "
        "--sheets {input.sheets} --out $(dirname {output}) > {log} 2>&1"


rule settings_statistics_analyse:
    """Paired shifts with bootstrap intervals and tests, recommendation table, plot."""
    input:
        cfg=f"{SS_DIR}/config.yaml",
        runs=ss_summaries,
    output:
        summary=f"{SS_DIR}/summary.parquet",
        table=f"{SS_DIR}/settings_statistics.parquet",
        rec=f"{SS_DIR}/recommendation.parquet",
        md=report(f"{SS_DIR}/recommendation.md", caption="../report/settings_statistics.rst",
                  category="Settings statistics", labels={"table": "recommendation"}),
        plot=report(f"{SS_DIR}/plots/settings_statistics.png", caption="../report/settings_statistics.rst",
                    category="Settings statistics", labels={"figure": "shifts"}),
    log:
        f"{RESULTS}/logs/settings_statistics/analyse.log",
    params:
        out_dir=lambda w, output: os.path.dirname(output.table),
    conda:
        "../envs/icelattice.yaml"
    shell:
        "export MPLBACKEND=Agg; "
        "icelattice settings-statistics --config {input.cfg} --out-dir {params.out_dir} {input.runs} > {log} 2>&1"
