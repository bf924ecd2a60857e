# Speed-versus-accuracy trade-off study: `snakemake -j2 tradeoff` (icelattice.tradeoff).
#
#   snakemake -j2 tradeoff                                          # config/tradeoff.yaml
#   snakemake -j2 tradeoff --configfile config/tradeoff_smoke.yaml  # tiny (tests)
#   snakemake -j2 tradeoff --config 'tradeoff={sheets: 1}'          # any tradeoff key
#   snakemake tradeoff --report tradeoff.html                       # plots with captions
#   icelattice tradeoff-plan --tradeoff config/tradeoff.yaml        # settings and cost
#
# The trade-off's physics is the main config (config/config.yaml, --configfile, --config);
# its sheets, velocity, end time and grids are the `tradeoff` section of
# config/tradeoff.yaml, with the keys of a `tradeoff` section given on the command line
# laid over it one by one (a `grids` given replaces all the file's grids).
#
# Jobs ({spacing}: h<spacing_m>; {setting}: h<h>_<integrator>_dt<dt_factor>[_<tolerance>];
# {k}: sheet index):
#   tradeoff_config       results/tradeoff/config.yaml, the resolved trade-off config
#   tradeoff_base_config  results/tradeoff/base_<hash>.yaml, what sheets and runs read
#   tradeoff_sheet        results/tradeoff/sheets/{spacing}/s{k}.parquet
#   tradeoff_run          results/tradeoff/runs/{setting}/s{k}/ (run folder + tradeoff_run.parquet)
#   tradeoff_aggregate    results/tradeoff.parquet, results/tradeoff_spacing.parquet
#   tradeoff_plots        results/plots/tradeoff_*.png, results/tradeoff_table.md
# The base file is named by its hash: changing the grids adds or drops runs and reruns
# only the tables and plots; changing the physics, sheet, velocity, end time or seed
# reruns everything. The input/params/resources functions are methods of
# TradeoffJobs (workflow/icelattice_jobs.py; TJ below); the study's code is the package's
# icelattice.tradeoff subpackage.

TJ = icejobs.resolve_or_exit(
    icejobs.TradeoffJobs.from_config,
    config,
    os.path.join(workflow.basedir, "config", "tradeoff.yaml"),
    RESULTS,
)


wildcard_constraints:
    spacing=r"h[0-9.e+-]+",
    setting=r"h[0-9.e+-]+_(hht|hht-newton|explicit)_dt[0-9.e+-]+(_[a-z]+[0-9.e+-]+)*",
    k=r"\d+",
    basehash=r"[0-9a-f]{16}",


localrules:
    tradeoff,
    tradeoff_config,
    tradeoff_base_config,


rule tradeoff:
    """The trade-off study: table, spacing table, plots and the recommendation table."""
    input:
        TJ.targets(),


rule tradeoff_config:
    """The resolved trade-off configuration (base physics plus the tradeoff section)."""
    output:
        TJ.config_file,
    params:
        config_json=TJ.config_json,
    log:
        "results/logs/tradeoff/config.log",
    run:
        icejobs.write_config_job(params.config_json, output[0], log[0])


rule tradeoff_base_config:
    """The config every trade-off sheet and run starts from, named by its hash."""
    output:
        "results/tradeoff/base_{basehash}.yaml",
    params:
        config_json=TJ.base_json,
    log:
        "results/logs/tradeoff/base_{basehash}.log",
    run:
        icejobs.write_config_job(
            params.config_json, output[0], log[0], wildcards.basehash, current=TJ.base_file
        )


rule tradeoff_sheet:
    """Seeded sheet {k} at lattice spacing {spacing}."""
    input:
        cfg=TJ.base_file,
    output:
        "results/tradeoff/sheets/{spacing}/s{k}.parquet",
    params:
        seed=TJ.sheet_seed,
        spacing_m=TJ.spacing_m,
    log:
        "results/logs/tradeoff/sheets/{spacing}_s{k}.log",
    benchmark:
        "results/benchmarks/tradeoff/sheets/{spacing}_s{k}.tsv"
    threads: 1
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "export NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads}; "
        "icelattice sample --config {input.cfg} --set sheet.spacing_m={params.spacing_m} "
        "--seed {params.seed} --out {output} > {log} 2>&1"


rule tradeoff_run:
    """Setting {setting} on sheet {k}: run folder plus wall time and peak memory."""
    input:
        cfg=TJ.base_file,
        sheet=TJ.sheet_of,
    output:
        directory("results/tradeoff/runs/{setting}/s{k}"),
    params:
        sets=TJ.set_args,
    log:
        "results/logs/tradeoff/runs/{setting}_s{k}.log",
    benchmark:
        "results/benchmarks/tradeoff/runs/{setting}_s{k}.tsv"
    threads: 1
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=TJ.mem_mb,
        runtime=TJ.runtime_min,
    shell:
        "export NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads}; "
        "icelattice tradeoff-run --config {input.cfg} {params.sets} --sheet {input.sheet} "
        "--setting {wildcards.setting} --sheet-index {wildcards.k} --out {output} > {log} 2>&1"


rule tradeoff_aggregate:
    """Errors against the reference on the same sheet, cost, and the spacing statistics."""
    input:
        cfg=TJ.config_file,
        runs=TJ.all_run_dirs,
    output:
        **TJ.tables(),
    log:
        "results/logs/tradeoff/aggregate.log",
    benchmark:
        "results/benchmarks/tradeoff/aggregate.tsv"
    threads: 1
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        "icelattice tradeoff-aggregate --config {input.cfg} --out-dir results {input.runs} > {log} 2>&1"


rule tradeoff_plots:
    """Pareto plot, time-step convergence, spacing study, recommendation table."""
    input:
        cfg=TJ.config_file,
        table=TJ.tables()["table"],
        spacing=TJ.tables()["spacing"],
        refs=TJ.reference_run_dirs,
    output:
        pareto=report(
            TJ.plots()["pareto"],
            caption="../report/tradeoff_pareto.rst",
            category="Trade-off",
            subcategory="Speed against accuracy",
            labels={"figure": "Pareto"},
        ),
        convergence=report(
            TJ.plots()["convergence"],
            caption="../report/tradeoff_convergence.rst",
            category="Trade-off",
            subcategory="Time-step convergence",
            labels={"figure": "convergence"},
        ),
        spacing=report(
            TJ.plots()["spacing"],
            caption="../report/tradeoff_spacing.rst",
            category="Trade-off",
            subcategory="Lattice spacing",
            labels={"figure": "spacing"},
        ),
        recommendation=report(
            TJ.recommendation,
            caption="../report/tradeoff.rst",
            category="Trade-off",
            subcategory="Recommendation",
            labels={"table": "setting per error target"},
        ),
    log:
        "results/logs/tradeoff/plots.log",
    benchmark:
        "results/benchmarks/tradeoff/plots.tsv"
    threads: 1
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        "export MPLBACKEND=Agg; "
        "icelattice tradeoff-plots --config {input.cfg} --results results --out results/plots "
        "--table {output.recommendation} > {log} 2>&1"
