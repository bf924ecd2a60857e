# Run one (velocity, batch) job's sheets: results/runs/v{vi}_b{b}/ holds one folder
# per realisation (history, summary, breaks, snapshots, run.log) and the batch's
# summary.parquet. A failed realisation is a row with status != "ok" and its reason;
# the job succeeds.
#
# The job's declared output is the batch summary, written atomically once every
# realisation is done, not the folder: when a job is killed or fails, Snakemake
# removes only that file, and the realisation folders already finished (each
# complete once its own summary.parquet is written, last) are reused by the rerun
# when config hash, seed, package version and code are the same (run-batch
# --no-reuse runs them again).


# warm_cache compiles the kernels into numba's on-disk cache once, before the jobs
# that run realisations, so that no two jobs compile the same kernels at the same
# time and every simulate job only loads them (its log ends with a "numba cache:"
# line saying how many it loaded and compiled). Its output is an ancient() input:
# a new code version reruns warm_cache (params) but not the finished batches.


rule warm_cache:
    """Compile or load every kernel a run of this config calls (tiny sheet, numbers not kept)."""
    input:
        cfg=RUN_CONFIG,
    output:
        NUMBA_CACHE_STAMP,
    params:
        code=code_fingerprint(),
    log:
        "results/logs/warm_cache.log",
    threads: 1
    priority: WARM_CACHE_PRIORITY
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=1000,
        runtime=15,
    shell:
        "export NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads}; "
        "icelattice warm-cache --config {input.cfg} --out {output} > {log} 2>&1"


rule simulate:
    """Push each sheet of batch {b} against the structure at velocity index {vi}."""
    input:
        cfg=RUN_CONFIG,
        sheets="results/sheets/v{vi}_b{b}",
        numba_cache=ancient(NUMBA_CACHE_STAMP),
    output:
        "results/runs/v{vi}_b{b}/summary.parquet",
    params:
        physics_key=physics_key,
    log:
        "results/logs/simulate/v{vi}_b{b}.log",
    benchmark:
        "results/benchmarks/simulate/v{vi}_b{b}.tsv"
    threads: 1
    priority: batch_priority
    conda:
        "../envs/icelattice.yaml"
    resources:
        mem_mb=2000,
        runtime=simulate_runtime_min,
    shell:
        "export NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads}; "
        "echo 'simulate v{wildcards.vi}_b{wildcards.b}: physics key {params.physics_key}' > {log}; "
        "icelattice run-batch --config {input.cfg} --velocity-index {wildcards.vi} "
        "--sheets {input.sheets} --out $(dirname {output}) >> {log} 2>&1"
