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
    resources:
        mem_mb=1000,
        runtime=sample_runtime_min,
    # Python, not `icelattice sample` in a shell: with the profile's force-use-threads the
    # job runs in a thread of this process, which has the package imported (a new process
    # would start Python and import numpy, pandas, scipy.spatial: ~1.3 s of each job's ~2 s)
    run:
        icejobs.sample_job(input.cfg, wildcards.vi, params.first, params.n, output[0], log[0],
                           params.physics_key)
