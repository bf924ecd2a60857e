# Sample the random ice sheets of one (velocity, batch) job: one Parquet file per
# realisation, results/sheets/v{vi}_b{b}/r{ri:05d}.parquet, each drawn with
# numpy.random.default_rng(icelattice.study.realisation_seed(study.seed, vi, ri)).
# The config files come first (see common.smk): run_config writes what sample and
# simulate read, study_config the whole resolved config for aggregate and plots.


rule study_config:
    """The resolved configuration of this study (defaults filled in), read by every job."""
    output:
        STUDY_CONFIG,
    params:
        config_json=CONFIG_JSON,
    log:
        "results/logs/study_config.log",
    run:
        write_study_config(params.config_json, output[0], log[0])


rule run_config:
    """The part of the config that determines the realisations' numbers, named by its hash."""
    output:
        "results/config/run_{runhash}.yaml",
    params:
        config_json=RUN_CONFIG_JSON,
    log:
        "results/logs/run_config_{runhash}.log",
    run:
        write_study_config(params.config_json, output[0], log[0], wildcards.runhash)


rule sample:
    """Random sheets of realisations first .. first+count-1 at velocity index {vi}."""
    input:
        cfg=RUN_CONFIG,
    output:
        directory("results/sheets/v{vi}_b{b}"),
    params:
        first=batch_first,
        n=batch_count,
        physics_key=physics_key,
    log:
        "results/logs/sample/v{vi}_b{b}.log",
    benchmark:
        "results/benchmarks/sample/v{vi}_b{b}.tsv"
    threads: 1
    priority: batch_priority
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=1000,
        runtime=sample_runtime_min,
    shell:
        "export NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads}; "
        "echo 'sample v{wildcards.vi}_b{wildcards.b}: realisations {params.first}+{params.n}, "
        "physics key {params.physics_key}' > {log}; "
        "icelattice sample --config {input.cfg} --velocity-index {wildcards.vi} "
        "--first {params.first} --count {params.n} --out {output} >> {log} 2>&1"
