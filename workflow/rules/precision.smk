# Adaptive precision (study.target_ci_halfwidth_N set; without it nothing here is defined
# and the study's DAG is the fixed one of aggregate.smk).
#
# Each velocity runs its first wave (study.realisations sheets, batches of
# study.batch_size) as the fixed study does; then, batch by batch, the `precision`
# checkpoint v{vi}_b{b} reads that velocity's batch summaries 0..b and decides
# (icelattice.study.precision_decision): stop when the 95 % confidence half-width of
# the mean peak force is below the target, or when study.max_realisations is reached
# (the last batch is cut to it, see icelattice.study.study_batches); else batch b+1
# runs. `precision_final` v{vi} walks that chain (one velocity's chain never waits for
# another's) and lists the velocity's batch summaries for the aggregate. Realisation r
# keeps its seed SeedSequence((seed, vi, r)) whichever batch runs it.
# Helpers: common.smk ("adaptive precision").


if PRECISION_TARGET is not None:

    localrules:
        precision,
        precision_final,

    checkpoint precision:
        """Velocity {vi} after batch {b}: another batch, or stop (target reached / max_realisations)."""
        input:
            precision_checkpoint_inputs,
        output:
            f"{RESULTS}/precision/v{{vi}}_b{{b}}.json",
        params:
            target=PRECISION_TARGET,
            n_max=STUDY["max_realisations"],
            physics_key=physics_key,
        log:
            "results/logs/precision/v{vi}_b{b}.log",
        run:
            write_precision_decision(input, output, log, wildcards, params)

    rule precision_final:
        """The batch summaries velocity {vi} ran, one per line, once its precision chain stopped."""
        input:
            unpack(precision_final_inputs),
        output:
            f"{RESULTS}/precision/v{{vi}}_batches.txt",
        log:
            "results/logs/precision/v{vi}.log",
        run:
            write_precision_list(input, output, log, wildcards)

    rule aggregate:
        """Study summary, per-velocity statistics (with the precision reached) and force-history bands."""
        input:
            cfg=STUDY_CONFIG,
            lists=[precision_list_file(vi) for vi in range(len(VELOCITIES))],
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
            icejobs.product_job("aggregate", log[0], write_study_tables, input.cfg,
                                listed_batch_summaries(input.lists), RESULTS)
