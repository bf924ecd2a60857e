# Spectra of the contact force on the rigid structure: per velocity, the median Welch
# PSD over the realisations with its 5-95 % band, and Kärnä's random-crushing spectrum
# S(f) = a sigma^2 / (1 + K_s a^1.5 f^2), a = b / v^0.6, fitted to all velocities
# (icelattice.spectra): results/force_spectra.parquet and results/plots/force_spectra.png.


rule spectra:
    """Contact-force PSDs per velocity and Kärnä's spectrum fitted."""
    input:
        cfg=STUDY_CONFIG,
        summary=study_tables()["summary"],
    output:
        table=SPECTRA_TABLE,
        plot=report(
            SPECTRA_PLOT,
            caption="../report/force_spectra.rst",
            category="Study",
            subcategory="Force spectra",
            labels={"figure": "force spectra"},
        ),
    log:
        "results/logs/spectra.log",
    benchmark:
        "results/benchmarks/spectra.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    # `icelattice spectra`' work, in a thread of Snakemake's process (product_job)
    run:
        icejobs.product_job("spectra", log[0], write_force_spectra, input.cfg, input.summary,
                            output.table, output.plot, figures=True)
