# Shared set-up of the study workflow: the configuration, checked before any job,
# and the helper functions the rules use for their wildcards, inputs and resources.
#
# The config Snakemake assembled (config/config.yaml, then any --configfile and
# --config on top) is resolved through icelattice.config.resolve_config: schema
# defaults filled in, every key validated. A bad key or value stops the workflow
# with a one-line message, before any job runs.
#
# Two files carry the config to the jobs:
# - results/config/run_<hash>.yaml, written by the run_config job, is what the
#   sample and simulate jobs read: the part of the config that determines a
#   realisation's numbers (icelattice.config.physics_config plus
#   study.velocities_m_s), named by its hash. A change there gives a new file and
#   every batch reruns; study keys that do not change the numbers (realisations,
#   batch_size, ...) leave it alone, so adding realisations runs only the new or
#   changed batches (params first/n).
# - results/config.yaml, written by the study_config job, is the whole resolved
#   config, read by aggregate and plots; rewritten (and those rerun) whenever the
#   config changes.

import json
import os
import shlex
import sys

# the workflow layer's Python (workflow/icelattice_jobs.py): config jobs, stale locks,
# the trade-off study's job helpers
sys.path.insert(0, os.path.normpath(os.path.join(workflow.current_basedir, "..")))
import icelattice_jobs as icejobs

from icelattice import study as icestudy
from icelattice.config import config_hash, physics_config, resolve_config
from icelattice.run import code_fingerprint
from icelattice.scene import end_time

RESULTS = "results"

# ---------------------------------------------------------------- resuming a killed run
# An interrupted run's unfinished jobs run again through the profile's rerun-incomplete
# (profiles/default); finished realisations survive any kill (see simulate.smk). Only the
# locks of a SIGKILLed Snakemake need help (see icelattice_jobs.recover_stale_locks).
if workflow.is_main_process:
    icejobs.recover_stale_locks()


onstart:
    icejobs.record_run()


onsuccess:
    icejobs.forget_run()


CFG = icejobs.resolve_or_exit(resolve_config, config)
STUDY = CFG["study"]
VELOCITIES = list(STUDY["velocities_m_s"])
BATCHES = icestudy.batches(STUDY["realisations"], STUDY["batch_size"])
CONFIG_HASH = config_hash(CFG)
CONFIG_JSON = json.dumps(CFG, sort_keys=True)
PHYSICS_HASH = config_hash(physics_config(CFG))
_RUN_CFG = physics_config(CFG)
_RUN_CFG["study"] = {"seed": STUDY["seed"], "velocities_m_s": VELOCITIES}
RUN_CONFIG_JSON = json.dumps(_RUN_CFG, sort_keys=True)
RUN_HASH = config_hash(_RUN_CFG)
RUN_CONFIG = f"results/config/run_{RUN_HASH}.yaml"

# Jobs call `icelattice` from PATH: the active environment or the rule's conda env.
# As a last resort (a venv that is not activated), the folder of the Python running
# Snakemake, appended so that it never shadows either.
shell.prefix(
    "set -euo pipefail; "
    f'export PATH="$PATH":{shlex.quote(os.path.dirname(sys.executable))}; '
)

STUDY_CONFIG = "results/config.yaml"
NUMBA_CACHE_STAMP = "results/config/numba_cache.txt"


wildcard_constraints:
    vi=r"\d+",
    b=r"\d+",
    runhash=r"[0-9a-f]{16}",


# ---------------------------------------------------------------- wildcards -> batch


def batch_slice(wildcards):
    """(first, count) of batch {b}; a clear error for a batch the config does not have."""
    b = int(wildcards.b)
    vi = int(wildcards.vi)
    if not (0 <= vi < len(VELOCITIES)) or not (0 <= b < len(BATCHES)):
        raise WorkflowError(
            f"job v{vi}_b{b} is outside the study: {len(VELOCITIES)} velocities, "
            f"{len(BATCHES)} batches of study.batch_size = {STUDY['batch_size']}"
        )
    return BATCHES[b]


def batch_first(wildcards):
    return batch_slice(wildcards)[0]


def batch_count(wildcards):
    return batch_slice(wildcards)[1]


def physics_key(wildcards):
    """Hash of everything that determines a batch's numbers (the rerun trigger of its jobs)."""
    first, count = batch_slice(wildcards)
    vi = int(wildcards.vi)
    return config_hash(
        {
            "physics": PHYSICS_HASH,
            "velocity_index": vi,
            "velocity_m_s": VELOCITIES[vi],
            "first": first,
            "count": count,
        }
    )


# ---------------------------------------------------------------- paths


def sheet_dir(vi, b):
    return f"{RESULTS}/sheets/{icestudy.batch_id(vi, b)}"


def run_dir(vi, b):
    return f"{RESULTS}/runs/{icestudy.batch_id(vi, b)}"


def all_run_dirs(wildcards=None):
    return [run_dir(vi, b) for vi in range(len(VELOCITIES)) for b in range(len(BATCHES))]


def batch_summary(vi, b):
    """The declared output of simulate job v{vi}_b{b}: its batch summary (written last)."""
    return f"{run_dir(vi, b)}/summary.parquet"


def all_batch_summaries(wildcards=None):
    return [batch_summary(vi, b) for vi in range(len(VELOCITIES)) for b in range(len(BATCHES))]


def gallery_batch_summaries(wildcards=None):
    return [f"{d}/summary.parquet" for d in gallery_run_dirs()]


def gallery_run_dirs(wildcards=None):
    """The batch folders holding realisation 0 of each velocity (the crack-pattern gallery)."""
    return [run_dir(vi, icestudy.batch_of(0, STUDY["batch_size"])) for vi in range(len(VELOCITIES))]


def gallery_sheet_dirs(wildcards=None):
    return [sheet_dir(vi, icestudy.batch_of(0, STUDY["batch_size"])) for vi in range(len(VELOCITIES))]


def study_tables():
    return {k: f"{RESULTS}/{v}" for k, v in icestudy.STUDY_TABLES.items()}


def study_plots():
    return {k: f"{RESULTS}/plots/{v}" for k, v in icestudy.PLOT_FILES.items()}


SPECTRA_TABLE = f"{RESULTS}/force_spectra.parquet"
SPECTRA_PLOT = f"{RESULTS}/plots/force_spectra.png"


def study_targets():
    return list(study_tables().values()) + list(study_plots().values()) + [SPECTRA_TABLE, SPECTRA_PLOT]


# ---------------------------------------------------------------- resources
# mem_mb and runtime (minutes) per job; a profile's set-resources overrides them.


def simulate_runtime_min(wildcards):
    return int(5 + batch_count(wildcards) * STUDY["runtime_min_per_realisation"])


def sample_runtime_min(wildcards):
    return int(5 + batch_count(wildcards))


def batch_priority(wildcards):
    """Scheduling priority of job v{vi}_b{b}: its simulated time (realisations x end time, s).

    Ready jobs start longest first (a longest-processing-time order), so the slow
    low-velocity batches do not run alone at the end of a study on a few cores.
    """
    vi = int(wildcards.vi)
    return int(round(batch_count(wildcards) * end_time(CFG, VELOCITIES[vi])))


# ---------------------------------------------------------------- the resolved config


def write_study_config(config_json, path, log_path, expected_hash=None):
    """What the study_config and run_config jobs do (icelattice_jobs.write_config_job)."""
    icejobs.write_config_job(config_json, path, log_path, expected_hash, current=RUN_CONFIG)


localrules:
    study_config,
    run_config,
