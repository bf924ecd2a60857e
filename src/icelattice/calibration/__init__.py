"""History-matching calibration against Table 2 (``snakemake -j2 calibrate``).

- :mod:`.emulator`: scikit-learn Gaussian-process emulators with leave-one-out checks;
- :mod:`.history`: targets, ensembles of the design points, implausibility, waves, band check;
- :mod:`.plots`: pair plot of the non-implausible region, LOO plot;
- :mod:`.cli`: the ``icelattice`` subcommands the workflow (``workflow/rules/calibrate.smk``) calls.

The design points are run by ``icelattice design-run --section calibrate``
(:func:`icelattice.sensitivity.points.run_points`: common sheets at every point).

The submodules are imported by their full names, not here: ``icelattice.calibration.cli`` is
imported by every ``icelattice`` command to build the parser, and this package importing
:mod:`.history` (which loads the whole solver and scipy.signal) cost every workflow job
~1.5 s of start-up.
"""
