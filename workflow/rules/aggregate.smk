# Join the batch summaries into the study tables: results/summary.parquet (one row
# per realisation), results/statistics.parquet (per velocity), and
# results/history_bands.parquet (force-history median and 5-95 % band per velocity).


# With study.target_ci_halfwidth_N the adaptive study's aggregate (precision.smk) replaces it.
if STUDY["target_ci_halfwidth_N"] is None:

    rule aggregate:
        """Study summary, per-velocity statistics and force-history bands."""
        input:
            cfg=STUDY_CONFIG,
            runs=all_batch_summaries,
        output:
            **study_tables(),
        log:
            "results/logs/aggregate.log",
        benchmark:
            "results/benchmarks/aggregate.tsv"
        threads: 1
        resources:
            mem_mb=4000,
            runtime=30,
        # `icelattice aggregate`'s work, in a thread of Snakemake's process (product_job)
        run:
            icejobs.product_job("aggregate", log[0], write_study_tables, input.cfg, input.runs, RESULTS)
