# Set-up of the sensitivity, calibration and settings-statistics targets (rules in
# sensitivity.smk, calibrate.smk, settings_statistics.smk): their study sections resolved and
# checked at parse time (bad input stops the workflow in one line before any job), and the
# functions their rules use for inputs, params and resources. Snakemake-aware code lives
# here; the numbers are computed by the icelattice package's commands.


# ---------------------------------------------------------------- sensitivity

from icelattice.config import ConfigError, one_line_error
from icelattice.sensitivity.plan import resolve_plan as _resolve_plan
from icelattice.sensitivity.points import check_trend_velocities


def _plan_or_exit(name, default_name):
    """The section's plan; its own errors stop the workflow here (any target), errors that
    depend on the main config wait until the target is requested (target_check)."""
    try:
        return _resolve_plan(config, name, os.path.join(workflow.basedir, "config", default_name),
                             strict=False)
    except ConfigError as exc:
        sys.exit(f"icelattice workflow: {one_line_error(exc)}")


def target_check(checks):
    """An input function for a target rule: runs ``checks`` (callables raising ConfigError)
    while the DAG is built, before any job; a failure stops the workflow in one line."""

    def inputs(wildcards):
        for check in checks:
            try:
                check()
            except ConfigError as exc:
                sys.exit(f"icelattice workflow: {one_line_error(exc)}")
        return []

    return inputs


def deferred(plan):
    def check():
        if plan.deferred_error:
            raise ConfigError(plan.deferred_error)

    return check


def point_chunks(n_points, per_job):
    """(first, last) point ranges (inclusive) of the jobs running n_points design points."""
    return [(a, min(a + per_job, n_points) - 1) for a in range(0, n_points, per_job)]


SENS_PLAN = _plan_or_exit("sensitivity", "sensitivity.yaml")
SENS = SENS_PLAN.section
SENS_CHECKS = [deferred(SENS_PLAN),
               lambda: check_trend_velocities(SENS["trend_velocities_m_s"], VELOCITIES,
                                              where="sensitivity.trend_velocities_m_s")]
SENS_DIR = f"{RESULTS}/sensitivity"
SENS_CONFIG = f"{SENS_DIR}/config.yaml"
SENS_N_MORRIS = SENS["morris"]["trajectories"] * (len(SENS_PLAN.parameters) + 1)
SENS_STAGES = ["morris"] + (["sobol"] if SENS["sobol"]["base_samples"] > 0 else [])


def sens_chunk_tables(stage, n_points):
    return [f"{SENS_DIR}/runs/{stage}/c{a}-{b}.parquet"
            for a, b in point_chunks(n_points, SENS["points_per_job"])]


def sens_stage_tables(wildcards):
    if wildcards.stage == "morris":
        return sens_chunk_tables("morris", SENS_N_MORRIS)
    import pandas as pd

    design = checkpoints.sensitivity_design_sobol.get().output[0]
    return sens_chunk_tables("sobol", len(pd.read_parquet(design, columns=["point"])))


def sens_run_runtime(wildcards):
    n = int(wildcards.last) - int(wildcards.first) + 1
    return int(5 + n * SENS["runtime_min_per_point"])


# ---------------------------------------------------------------- calibrate

from icelattice.calibration.history import targets_table as _cal_targets

CAL_PLAN = _plan_or_exit("calibrate", "calibrate.yaml")
CAL = CAL_PLAN.section
CAL_CHECKS = [deferred(CAL_PLAN), lambda: _cal_targets(CAL, CAL_PLAN.base["study"]["velocities_m_s"])]
CAL_DIR = f"{RESULTS}/calibration"
CAL_CONFIG = f"{CAL_DIR}/config.yaml"
CAL_BEST = f"{CAL_DIR}/best.yaml"
CONF_DIR = f"{CAL_DIR}/confirmation"
CONF_BATCHES = icestudy.batches(CAL["confirmation"]["realisations"], CAL["confirmation"]["batch_size"])


def cal_design(wave):
    return f"{CAL_DIR}/design_w{int(wave)}.parquet"


def cal_wave_tables(wave):
    """The run tables of one wave (after its design checkpoint has run)."""
    import pandas as pd

    n = len(pd.read_parquet(checkpoints.calibrate_design.get(wave=int(wave)).output[0], columns=["point"]))
    return [f"{CAL_DIR}/runs/w{int(wave)}/c{a}-{b}.parquet" for a, b in point_chunks(n, CAL["points_per_job"])]


def cal_inputs_before(wave):
    """Designs and run tables of waves 0 .. wave-1."""
    designs = [cal_design(k) for k in range(int(wave))]
    tables = [t for k in range(int(wave)) for t in cal_wave_tables(k)]
    return {"designs": designs, "tables": tables}


def cal_design_inputs(wildcards):
    return cal_inputs_before(int(wildcards.wave))


def cal_all_inputs(wildcards):
    return cal_inputs_before(CAL["waves"])


def cal_listed_designs(wildcards, input):
    """The job's design files (input ``designs``), space-separated. A job whose inputs wait
    for a checkpoint has no named inputs yet: ``snakemake -n`` then prints none instead of
    failing on ``{input.designs}``."""
    return " ".join(getattr(input, "designs", []))


def cal_listed_tables(wildcards, input):
    """The job's run tables (input ``tables``), space-separated; see cal_listed_designs."""
    return " ".join(getattr(input, "tables", []))


def cal_run_runtime(wildcards):
    return int(5 + (int(wildcards.last) - int(wildcards.first) + 1) * CAL["runtime_min_per_point"])


def conf_batch(wildcards):
    b = int(wildcards.b)
    if not (0 <= int(wildcards.vi) < len(VELOCITIES)) or not (0 <= b < len(CONF_BATCHES)):
        raise WorkflowError(f"confirmation job v{wildcards.vi}_b{b} is outside the study")
    return CONF_BATCHES[b]


def conf_priority(wildcards):
    """batch_priority of a confirmation batch (its own batch size, not the study's)."""
    return simulated_time_priority(conf_batch(wildcards)[1], wildcards.vi)


def conf_sample_runtime_min(wildcards):
    return int(5 + conf_batch(wildcards)[1])


def conf_simulate_runtime_min(wildcards):
    return int(5 + conf_batch(wildcards)[1] * STUDY["runtime_min_per_realisation"])


def conf_runs(wildcards=None):
    return [f"{CONF_DIR}/runs/{icestudy.batch_id(vi, b)}/summary.parquet"
            for vi in range(len(VELOCITIES)) for b in range(len(CONF_BATCHES))]


def conf_gallery(kind):
    b0 = icestudy.batch_of(0, CAL["confirmation"]["batch_size"])
    return [f"{CONF_DIR}/{kind}/{icestudy.batch_id(vi, b0)}" for vi in range(len(VELOCITIES))]


# ---------------------------------------------------------------- settings_statistics

import re

import yaml as _yaml

from icelattice import settings_statistics as _ss
from icelattice.sensitivity.plan import section_from as _section_from
from icelattice.sensitivity.parameters import NOT_EXPLORABLE as _NOT_EXPLORABLE

try:
    _SS_RAW = _section_from(config, "settings_statistics",
                            os.path.join(workflow.basedir, "config", "settings_statistics.yaml"))
    SS_CFG = resolve_config(dict(config) | {"settings_statistics": _SS_RAW})
    SS = SS_CFG["settings_statistics"]
    SS_SETTINGS = _ss.check_settings(SS)
except ConfigError as exc:
    sys.exit(f"icelattice workflow: {one_line_error(exc)}")
SS_DIR = f"{RESULTS}/settings_statistics"
_SS_BASE = {k: v for k, v in SS_CFG.items() if k == "study" or k not in _NOT_EXPLORABLE}
_SS_BASE["study"] = dict(_SS_BASE["study"], realisations=SS["sheets"], batch_size=SS["sheets_per_job"])
SS_BASE_JSON = json.dumps(_SS_BASE, sort_keys=True)
SS_BATCHES = icestudy.batches(SS["sheets"], SS["sheets_per_job"])


def _ss_check_settings():
    """Every setting (and the reference) on the main config must give a valid config."""
    from icelattice.sensitivity.parameters import set_keys

    for name, keys in SS_SETTINGS.items():
        try:
            resolve_config(set_keys(_SS_BASE, keys))
        except ConfigError as exc:
            raise ConfigError(f"config key 'settings_statistics.settings.{name}' gives an invalid "
                              f"config: {one_line_error(exc)}") from None


SS_CHECKS = [_ss_check_settings]


def ss_batch(wildcards):
    b = int(wildcards.b)
    if not (0 <= int(wildcards.vi) < len(VELOCITIES)) or not (0 <= b < len(SS_BATCHES)):
        raise WorkflowError(f"settings_statistics job v{wildcards.vi}_b{b} is outside the study")
    return SS_BATCHES[b]


def ss_priority(wildcards):
    """batch_priority of a settings_statistics sheet batch (settings_statistics.sheets_per_job)."""
    return simulated_time_priority(ss_batch(wildcards)[1], wildcards.vi)


def ss_run_priority(wildcards):
    """Scheduling priority of a settings_statistics run job: its estimated CPU seconds (the
    pre-flight model of its setting: steps and integrator, x sheets), so that the long jobs
    (the reference at T_crit/80 has 16x the steps of T_crit/5) start first and do not form
    the tail of the schedule."""
    from icelattice.preflight import estimate_run
    from icelattice.sensitivity.parameters import set_keys

    cfg = set_keys(_SS_BASE, SS_SETTINGS[wildcards.ssetting])
    est = estimate_run(cfg, VELOCITIES[int(wildcards.vi)])
    return int(round(ss_batch(wildcards)[1] * est.cpu_time_s))


def ss_sample_runtime_min(wildcards):
    return int(5 + ss_batch(wildcards)[1])


def ss_set_args(wildcards):
    keys = SS_SETTINGS[wildcards.ssetting]
    def text(v):
        return _yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()

    return " ".join(f"--set {shlex.quote(f'{k}={text(v)}')}" for k, v in keys.items())


def ss_summaries(wildcards=None):
    return [f"{SS_DIR}/runs/{s}/{icestudy.batch_id(vi, b)}/summary.parquet"
            for s in SS_SETTINGS for vi in range(len(VELOCITIES)) for b in range(len(SS_BATCHES))]
