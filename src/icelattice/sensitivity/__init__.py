"""Global sensitivity study of the paper's open choices (``snakemake -j2 sensitivity``).

- :mod:`.parameters`: explored parameters as config keys, checked against the schema, as SALib sees them;
- :mod:`.plan`: the ``sensitivity:`` (or ``calibrate:``) section resolved for the jobs;
- :mod:`.points`: design tables, running design points on common sheets, per-point outputs;
- :mod:`.screening`: SALib Morris screening and Sobol indices, the indices table;
- :mod:`.plots`: mu*/sigma ranking, indices with intervals, response curves;
- :mod:`.cli`: the ``icelattice`` subcommands the workflow calls.

Nothing here knows about Snakemake: ``workflow/rules/sensitivity.smk`` calls the commands.
"""
from .parameters import Parameter, parse_parameters, point_config, salib_problem  # noqa: F401
from .plan import Plan, resolve_plan  # noqa: F401
