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
#   realisation's numbers (icelattice.config.run_numbers_config: physics_config plus
#   study.psd_segment_s, the Welch segment of the run summary's dominant frequencies;
#   and study.velocities_m_s), named by its hash. A change there gives a new file and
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
from icelattice.cli_spectra import write_force_spectra
from icelattice.cli_study import write_crack_gallery, write_study_plots, write_study_tables
from icelattice.config import config_hash, physics_config, resolve_config, run_numbers_config
from icelattice.provenance import code_fingerprint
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
    icejobs.cancel_idle_timers()


CFG = icejobs.resolve_or_exit(resolve_config, config)
STUDY = CFG["study"]
VELOCITIES = list(STUDY["velocities_m_s"])
# every batch a velocity may run: the first wave, plus (adaptive precision, precision.smk)
# the batches up to study.max_realisations; without a target exactly the first wave
BATCHES = icestudy.study_batches(
    STUDY["realisations"],
    STUDY["batch_size"],
    STUDY["max_realisations"] if STUDY["target_ci_halfwidth_N"] is not None else None,
)
CONFIG_HASH = config_hash(CFG)
CONFIG_JSON = json.dumps(CFG, sort_keys=True)
PHYSICS_HASH = config_hash(physics_config(CFG))
# run_numbers_config: physics_config plus study.psd_segment_s (each run's summary holds the
# dominant frequencies of its force and structure displacement over Welch segments of it),
# and the velocities the jobs index
_RUN_CFG = run_numbers_config(CFG)
_RUN_CFG["study"]["velocities_m_s"] = VELOCITIES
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


def simulated_time_priority(count, vi, holds_gallery=False):
    """Scheduling priority of a job running ``count`` realisations at velocity index ``vi``:
    twice its simulated time (realisations x end time, s), plus one when it holds the
    realisation the crack-pattern gallery draws (realisation 0)."""
    return 2 * int(round(count * end_time(CFG, VELOCITIES[int(vi)]))) + int(holds_gallery)


def batch_priority(wildcards):
    """Scheduling priority of job v{vi}_b{b} (simulated_time_priority).

    Ready jobs start longest first (a longest-processing-time order), so the slow
    low-velocity batches do not run alone at the end of a study on a few cores. Of a
    velocity's equal batches the gallery's starts first: the crack-pattern gallery
    (rule crack_gallery) then runs while the last batches still run.
    """
    gallery = int(wildcards.b) == icestudy.batch_of(0, STUDY["batch_size"])
    return simulated_time_priority(batch_count(wildcards), wildcards.vi, gallery)


#: the warm-up's priority: above every study batch job's (batch_priority), since it gates
#: every simulate job: it starts at once, beside the first sample jobs, not after them all
WARM_CACHE_PRIORITY = 1 + max(simulated_time_priority(STUDY["batch_size"], vi, True)
                              for vi in range(len(VELOCITIES)))


# ---------------------------------------------------------------- the resolved config


def write_study_config(config_json, path, log_path, expected_hash=None):
    """What the study_config and run_config jobs do (icelattice_jobs.write_config_job)."""
    icejobs.write_config_job(config_json, path, log_path, expected_hash, current=RUN_CONFIG)


localrules:
    study_config,
    run_config,


# ---------------------------------------------------------------- adaptive precision
# (rules in precision.smk; only with study.target_ci_halfwidth_N)

from icelattice.atomic_io import write_text_atomic

PRECISION_TARGET = STUDY["target_ci_halfwidth_N"]
N_FIRST_BATCHES = len(icestudy.batches(STUDY["realisations"], STUDY["batch_size"]))


def precision_decision_file(vi, b):
    return f"{RESULTS}/precision/v{int(vi)}_b{int(b)}.json"


def precision_list_file(vi):
    return f"{RESULTS}/precision/v{int(vi)}_batches.txt"


def precision_checkpoint_inputs(wildcards):
    """The batch summaries 0..{b} of velocity {vi} (batch_slice checks that {b} exists)."""
    batch_slice(wildcards)
    vi, b = int(wildcards.vi), int(wildcards.b)
    if b < N_FIRST_BATCHES - 1:
        raise WorkflowError(
            f"precision v{vi}_b{b}: the first decision is after batch {N_FIRST_BATCHES - 1}"
        )
    return [batch_summary(vi, k) for k in range(b + 1)]


def precision_stop_batch(vi):
    """The last batch velocity {vi} runs: walk its precision checkpoints from the first wave on."""
    b = N_FIRST_BATCHES - 1
    while True:
        with open(checkpoints.precision.get(vi=vi, b=b).output[0]) as fh:
            decision = json.load(fh)
        if not decision["continue"] or b + 1 >= len(BATCHES):
            return b
        b += 1


def precision_final_inputs(wildcards):
    vi = int(wildcards.vi)
    b = precision_stop_batch(vi)
    return {
        "decision": precision_decision_file(vi, b),
        "runs": [batch_summary(vi, k) for k in range(b + 1)],
    }


def write_precision_decision(input, output, log, wildcards, params):
    """What a precision checkpoint does: the decision after batch {b} of velocity {vi}, as JSON."""
    d = icestudy.precision_decision(
        input,
        velocity_index=int(wildcards.vi),
        batch_index=int(wildcards.b),
        target_N=params.target,
        n_max=params.n_max,
    )
    write_text_atomic(json.dumps(d, indent=1) + "\n", output[0])
    with open(log[0], "w") as fh:
        print(json.dumps(d), file=fh)


def listed_batch_summaries(list_files):
    """The batch summaries named in precision_final's lists, one path per line."""
    paths = []
    for f in list_files:
        with open(f) as fh:
            paths += [line.strip() for line in fh if line.strip()]
    return paths


def write_precision_list(input, output, log, wildcards):
    """What precision_final does: the batch summaries velocity {vi} ran, one per line."""
    with open(input.decision) as fh:
        d = json.load(fh)
    write_text_atomic("".join(f"{p}\n" for p in input.runs), output[0])
    with open(log[0], "w") as fh:
        print(
            f"v{wildcards.vi}: {d['n_total']} realisations ({d['n_ok']} ok), 95 % CI half-width "
            f"{d['ci_halfwidth_peak_force_N']} N (target {d['target_ci_halfwidth_N']} N): "
            f"{d['stop_reason']}",
            file=fh,
        )


# ---------------------------------------------------------------- pre-flight of the study
# Every velocity's run is estimated from the config and checked (solver.max_steps, the
# machine's memory) when the workflow is read, before any job (icelattice.preflight),
# and the estimated CPU time of the study is printed (also by `snakemake -n`). A study
# one of whose runs cannot fit stops here, in one line.


def study_preflight():
    from icelattice.preflight import PreflightError, format_bytes, format_seconds, study_estimate

    try:
        est = study_estimate(CFG)
    except PreflightError as exc:
        sys.exit(f"icelattice workflow: {exc}")
    runs = est["per_velocity"]
    steps = [e.n_steps for e in runs]
    count = f"{STUDY['realisations']}"
    cpu = format_seconds(est["cpu_s"])
    if PRECISION_TARGET is not None:
        count = f"{STUDY['realisations']}-{STUDY['max_realisations']} (adaptive)"
        cpu = f"{cpu} to {format_seconds(est['cpu_max_s'])}"
    print(
        f"icelattice pre-flight: {len(runs)} velocities x {count} realisations of "
        f"{runs[0].n_nodes:,} nodes, {min(steps):,}-{max(steps):,} steps and up to "
        f"{format_bytes(max(e.memory_bytes for e in runs))} per run; estimated CPU time of the "
        f"study {cpu} (calibration: icelattice.preflight)",
        file=sys.stderr,
    )


if workflow.is_main_process:
    study_preflight()
