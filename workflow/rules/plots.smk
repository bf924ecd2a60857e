# The study's figures, PNG, in the Snakemake report (snakemake --report report.html).
# The crack-pattern gallery is a rule of its own: it needs only the batches holding
# realisation 0 (batch_priority starts them first among their velocity's batches), so it
# runs on a core the last simulate jobs leave idle instead of after the aggregate.


rule plots:
    """Distributions, force-history bands and convergence."""
    input:
        cfg=STUDY_CONFIG,
        summary=study_tables()["summary"],
        statistics=study_tables()["statistics"],
        bands=study_tables()["history_bands"],
    output:
        peak_force=report(
            study_plots()["peak_force"],
            caption="../report/peak_force.rst",
            category="Study",
            subcategory="Distributions",
            labels={"figure": "peak force"},
        ),
        time_of_peak=report(
            study_plots()["time_of_peak"],
            caption="../report/time_of_peak.rst",
            category="Study",
            subcategory="Distributions",
            labels={"figure": "time of peak"},
        ),
        force_histories=report(
            study_plots()["force_histories"],
            caption="../report/force_histories.rst",
            category="Study",
            subcategory="Force histories",
            labels={"figure": "force histories"},
        ),
        convergence=report(
            study_plots()["convergence"],
            caption="../report/convergence.rst",
            category="Study",
            subcategory="Convergence",
            labels={"figure": "convergence"},
        ),
    params:
        plots=list(icestudy.DISTRIBUTION_PLOTS),  # all but the gallery (rule crack_gallery)
    log:
        "results/logs/plots.log",
    benchmark:
        "results/benchmarks/plots.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    # `icelattice study-plots`' work, in a thread of Snakemake's process (product_job)
    run:
        icejobs.product_job("plots", log[0], write_study_plots, input.cfg, RESULTS,
                            f"{RESULTS}/plots", plots=params.plots, figures=True)


rule crack_gallery:
    """Crack patterns of realisation 0 of each velocity, at the end of its run and at its peak."""
    input:
        cfg=STUDY_CONFIG,
        runs=gallery_batch_summaries,
        sheets=gallery_sheet_dirs,
    output:
        crack_patterns=report(
            study_plots()["crack_patterns"],
            caption="../report/crack_patterns.rst",
            category="Study",
            subcategory="Crack patterns",
            labels={"figure": "crack patterns"},
        ),
    log:
        "results/logs/crack_gallery.log",
    benchmark:
        "results/benchmarks/crack_gallery.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    # `icelattice crack-gallery`'s work, in a thread of Snakemake's process (product_job)
    run:
        icejobs.product_job("crack_gallery", log[0], write_crack_gallery, input.cfg, input.runs,
                            f"{RESULTS}/sheets", output.crack_patterns, figures=True)
