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


rule simulate:
    """Push each sheet of batch {b} against the structure at velocity index {vi}."""
    input:
        cfg=RUN_CONFIG,
        sheets="results/sheets/v{vi}_b{b}",
    output:
        "results/runs/v{vi}_b{b}/summary.parquet",
    params:
        physics_key=physics_key,
    log:
        "results/logs/simulate/v{vi}_b{b}.log",
    benchmark:
        "results/benchmarks/simulate/v{vi}_b{b}.tsv"
    threads: 1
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
