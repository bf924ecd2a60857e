"""Ice-induced vibration: the ice failure frequency, the regime of a run, per-velocity tables.

The failure frequency (load-drop rate)
--------------------------------------
The contact-force PSD of the paper's scene is red, with no peak (README, "Force
spectra"), so the frequency at which the ice fails is measured in the time domain,
as the rate of *load drops*: :func:`load_drops` walks the force history from its
first contact with a hysteresis (a peak-valley, "rainflow-like" turning-point
detector). A drop is a fall from a local maximum to the following local minimum by
at least ``drop_fraction`` x the run's peak force, where a minimum only counts once
the force has risen again by the same amount (so wiggles smaller than the threshold
neither count nor split a drop). The failure frequency is

    f_fail = (n - 1) / (t_n - t_1),

the inverse of the mean time between the force maxima t_1 .. t_n that start the n
drops, in Hz (:func:`failure_frequency`; NaN with fewer than two drops). For a
sawtooth it is the tooth rate; stretches of contact without drops (the low,
debris-loaded tail after the sheet has failed across its width) do not dilute it.
The default threshold, 10 % of the peak force (about 0.2 MN in the paper's scene), is
above the element-scale chatter of the histories (one element breaking releases at most
its force at break, k dl_lim = 7.7e6 N/m x 0.01 m = 0.077 MN with the paper's
E = 10 MPa and h = 1 m, 4 % of a 2 MN peak) and so counts the failure of a group of
elements along the crushing front; README, "Ice-induced vibration", gives the rates
at 5, 10 and 20 %.

The regime of a run (:func:`classify`)
--------------------------------------
From the literature on ice-induced vibration (Sodhi 2001; Kärnä et al.; ISO 19906
A.8.2.6; Toyama et al. 1983), with the structure's natural frequency
``f_n = sqrt(k/m) / (2 pi)``:

- *frequency lock-in*: the structure vibrates near ``f_n``
  (``|f_x / f_n - 1| <= lockin_frequency_band``), the ice fails once a cycle (the failure
  frequency locked to it, ``|f_fail / f_x - 1| <= lockin_frequency_band``), and the peak
  structure velocity is comparable with the ice velocity (``lockin_velocity_ratio``
  range: 1-1.5 is the range observed at full scale, Toyama's criterion ~1.2);
- *intermittent crushing*: not lock-in; a sawtooth force (at least ``min_drops`` load
  drops) at a rate well below the natural frequency (``f_fail <=
  intermittent_frequency_ratio_max x f_n``), the displacement following the load
  build-up and release quasi-statically (correlation of displacement and force
  ``>= intermittent_correlation_min``);
- *continuous brittle crushing*: the rest (small random displacement, force frequency
  above or unrelated to ``f_n``).

Here ``f_x`` is the dominant (peak, f > 0) frequency of the Welch PSD
(:func:`icelattice.spectra.force_psd`) of the dynamic displacement ``x - F/k`` from the
first contact on: the motion beyond the quasi-static deflection under the current force,
whose slow envelope (one build-up and release of the whole sheet's load) would otherwise
own the lowest frequency bins. A quasi-static response (``x = F/k``, intermittent
crushing) has no dynamic part at all; a lightly damped structure under random load rings
at ``f_n`` with a small amplitude, which the velocity ratio tells from lock-in.
"""
from __future__ import annotations

import math
import os
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from icelattice import spectra
from icelattice.config import ConfigError
from icelattice.parquet_io import read_parquet_checked

#: The regimes, in the order of the regime-map plot.
REGIMES = ("intermittent", "lock-in", "continuous")


def _schema_defaults() -> dict:
    from icelattice.config import schema

    props = schema()["properties"]["vibration"]["properties"]
    return {k: v["default"] for k, v in props.items()}


#: Defaults of the ``vibration:`` config section (from the schema; see the module doc).
DEFAULTS = _schema_defaults()

#: History columns the vibration analysis reads from a spring-mounted run.
HISTORY_REQUIRED = ("time_s", "force_normal_N", "structure_displacement_m", "structure_velocity_m_s")


# --------------------------------------------------------------------------- load drops

def _contact_window(time_s, force_N):
    """(t, F) from the first sample with F > 0 on, non-finite samples dropped; None without contact."""
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_N, dtype=float)
    if t.shape != f.shape or t.ndim != 1:
        raise ValueError(f"time and force must be 1-D arrays of one length, got {t.shape} and {f.shape}")
    keep = np.isfinite(t) & np.isfinite(f)
    t, f = t[keep], f[keep]
    touching = np.flatnonzero(f > 0.0)
    if touching.size == 0:
        return None
    return t[touching[0]:], f[touching[0]:]


def load_drops(time_s, force_N, drop_fraction: float = DEFAULTS["drop_fraction"]) -> pd.DataFrame:
    """The load drops of a force history, from its first contact on.

    ``time_s``, ``force_N``: (n,) arrays, s and N. ``drop_fraction`` in (0, 1): the
    hysteresis, as a fraction of the record's peak force. Returns one row per drop:
    ``t_peak_s``, ``force_peak_N``, ``t_valley_s``, ``force_valley_N``, ``drop_N``
    (> 0). A drop still falling at the end of the record counts once it has
    fallen by the threshold (its valley is the lowest force reached).
    """
    if not (0.0 < drop_fraction < 1.0):
        raise ValueError(f"vibration.drop_fraction = {drop_fraction!r} is invalid: allowed (0, 1)")
    cols = ["t_peak_s", "force_peak_N", "t_valley_s", "force_valley_N", "drop_N"]
    win = _contact_window(time_s, force_N)
    if win is None:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in cols})
    t, f = win
    h = drop_fraction * float(f.max())
    rows = []
    # state: rising (tracking the running maximum) or falling (tracking the running minimum)
    rising = True
    i_max = 0
    i_min = 0
    for i in range(1, f.size):
        if rising:
            if f[i] > f[i_max]:
                i_max = i
            elif f[i_max] - f[i] >= h:
                rising, i_min = False, i
        else:
            if f[i] < f[i_min]:
                i_min = i
            elif f[i] - f[i_min] >= h:
                rows.append((t[i_max], f[i_max], t[i_min], f[i_min]))
                rising, i_max = True, i
    if not rising:
        rows.append((t[i_max], f[i_max], t[i_min], f[i_min]))
    out = pd.DataFrame(rows, columns=cols[:4], dtype=float)
    out["drop_N"] = out["force_peak_N"] - out["force_valley_N"]
    return out


def failure_frequency(time_s, force_N, drop_fraction: float = DEFAULTS["drop_fraction"]) -> float:
    """The ice failure frequency of a force history, Hz: the inverse of the mean time
    between the force maxima that start the :func:`load_drops`.

    ``(n - 1) / (t_peak[n-1] - t_peak[0])`` for ``n >= 2`` drops; NaN with fewer
    (no rate can be measured from one drop). Time in contact without drops (the
    debris-loaded tail after the sheet has failed across its width) does not dilute it.
    """
    t_peak = load_drops(time_s, force_N, drop_fraction)["t_peak_s"].to_numpy()
    if t_peak.size < 2 or not t_peak[-1] > t_peak[0]:
        return float("nan")
    return (t_peak.size - 1) / float(t_peak[-1] - t_peak[0])


# --------------------------------------------------------------------------- frequencies

def natural_frequency_Hz(mass_kg: float, stiffness_N_m: float) -> float:
    """Undamped natural frequency ``sqrt(k / m) / (2 pi)`` of the spring-mounted structure, Hz."""
    if not (mass_kg > 0 and stiffness_N_m > 0):
        raise ValueError(f"structure mass and stiffness must be positive, got {mass_kg!r} kg, "
                         f"{stiffness_N_m!r} N/m")
    return math.sqrt(stiffness_N_m / mass_kg) / (2.0 * math.pi)


def signal_psd(time_s, signal_values, segment_s: float):
    """One-sided Welch PSD ``(frequency_Hz (m,), psd (m,))`` of a whole signal; None if too short.

    Reuses :func:`icelattice.spectra.force_psd` (uniform resampling, Hann segments
    of ``segment_s``, half overlap, linear detrend per segment; units: the signal's
    squared per Hz): the signal is shifted to be positive first, so that the whole
    record is kept (``force_psd`` starts at the first positive value), and the
    per-segment detrend removes the shift again.
    """
    t = np.asarray(time_s, dtype=float)
    y = np.asarray(signal_values, dtype=float)
    keep = np.isfinite(t) & np.isfinite(y)
    t, y = t[keep], y[keep]
    if t.size < 4:
        return None
    out = spectra.force_psd(t, y - y.min() + 1.0, segment_s)
    return None if out is None else out[:2]


def peak_frequency(psd) -> float:
    """Frequency of the largest PSD value at f > 0 of a :func:`signal_psd` result, Hz (NaN: none)."""
    if psd is None:
        return float("nan")
    freq, p = psd
    pos = freq > 0
    if not pos.any() or not np.any(p[pos] > 0):
        return float("nan")
    return float(freq[pos][np.argmax(p[pos])])


def dominant_frequency(time_s, signal_values, segment_s: float) -> float:
    """Frequency of the largest Welch PSD value at f > 0 of a signal, Hz (NaN: too short)."""
    return peak_frequency(signal_psd(time_s, signal_values, segment_s))


# --------------------------------------------------------------------------- one run

def run_features(time_s, force_N, displacement_m, velocity_m_s, ice_velocity_m_s: float,
                 stiffness_N_m: float, thresholds: Mapping, psds: dict | None = None) -> dict:
    """The quantities the regime classification uses, from one spring-mounted history.

    Arrays (n,): time s, contact force N (along the push direction), structure
    displacement m and velocity m/s; ``stiffness_N_m``: the mount's k. From the first
    contact on:

    - ``failure_frequency_Hz`` (:func:`failure_frequency`), ``n_drops``;
    - ``force_psd_peak_Hz``: dominant Welch frequency of the force (informative only:
      the build-up and release of the whole sheet's load puts it in the lowest bins);
    - ``dynamic_displacement_psd_peak_Hz``: dominant Welch frequency of the *dynamic*
      displacement ``x - F/k``, what the structure does beyond its quasi-static
      deflection under the current force (the total displacement's spectrum is
      dominated by that deflection's slow envelope);
    - ``displacement_amplitude_m`` and ``dynamic_amplitude_m``: half the 5-95 % range of
      ``x`` and of ``x - F/k``;
    - ``velocity_ratio``: max |structure velocity| / ice velocity;
    - ``force_displacement_correlation``: Pearson's r of F and x (NaN: a constant signal).

    ``psds``: a dict to receive the Welch PSDs (:func:`signal_psd`) under ``"force"``,
    ``"displacement"`` and ``"dynamic_displacement"`` (those that could be computed).
    """
    th = {**DEFAULTS, **dict(thresholds)}
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_N, dtype=float)
    x = np.asarray(displacement_m, dtype=float)
    u = np.asarray(velocity_m_s, dtype=float)
    if not (t.shape == f.shape == x.shape == u.shape):
        raise ValueError("time, force, displacement and velocity must have one length")
    if not stiffness_N_m > 0:
        raise ValueError(f"structure.stiffness_N_m must be positive, got {stiffness_N_m!r}")
    nan = float("nan")
    feats = {"failure_frequency_Hz": nan, "n_drops": 0, "force_psd_peak_Hz": nan,
             "dynamic_displacement_psd_peak_Hz": nan, "displacement_amplitude_m": nan,
             "dynamic_amplitude_m": nan, "velocity_ratio": nan,
             "force_displacement_correlation": nan}
    ok = np.isfinite(t) & np.isfinite(f) & np.isfinite(x) & np.isfinite(u)
    t, f, x, u = t[ok], f[ok], x[ok], u[ok]
    touching = np.flatnonzero(f > 0.0)
    if touching.size < 2:
        return feats
    s = slice(touching[0], None)
    t, f, x, u = t[s], f[s], x[s], u[s]
    xd = x - f / stiffness_N_m
    feats["n_drops"] = int(len(load_drops(t, f, th["drop_fraction"])))
    feats["failure_frequency_Hz"] = failure_frequency(t, f, th["drop_fraction"])
    spec = {"force": signal_psd(t, f, th["segment_s"]),
            "displacement": signal_psd(t, x, th["segment_s"]),
            "dynamic_displacement": signal_psd(t, xd, th["segment_s"])}
    if psds is not None:
        psds.update({k: p for k, p in spec.items() if p is not None})
    feats["force_psd_peak_Hz"] = peak_frequency(spec["force"])
    feats["dynamic_displacement_psd_peak_Hz"] = peak_frequency(spec["dynamic_displacement"])
    for key, y in (("displacement_amplitude_m", x), ("dynamic_amplitude_m", xd)):
        p5, p95 = np.percentile(y, [5, 95])
        feats[key] = 0.5 * float(p95 - p5)
    feats["velocity_ratio"] = float(np.max(np.abs(u))) / float(ice_velocity_m_s)
    if np.std(f) > 0 and np.std(x) > 0:
        feats["force_displacement_correlation"] = float(np.corrcoef(f, x)[0, 1])
    return feats


def classify(features: Mapping, natural_frequency: float, thresholds: Mapping) -> str:
    """The regime of one run (``"intermittent"``, ``"lock-in"`` or ``"continuous"``).

    ``features``: :func:`run_features`' dict; ``natural_frequency``: f_n, Hz;
    ``thresholds``: the ``vibration:`` config section (module doc for the criteria).
    """
    th = {**DEFAULTS, **dict(thresholds)}
    band = th["lockin_frequency_band"]
    r_lo, r_hi = th["lockin_velocity_ratio"]
    fx = features["dynamic_displacement_psd_peak_Hz"]
    ffail = features["failure_frequency_Hz"]
    r = features["velocity_ratio"]
    # NaN comparisons are False: a run without a measurable frequency is never lock-in
    if (abs(fx / natural_frequency - 1.0) <= band and abs(ffail / fx - 1.0) <= band
            and r_lo <= r <= r_hi):
        return "lock-in"
    if (features["n_drops"] >= th["min_drops"]
            and ffail <= th["intermittent_frequency_ratio_max"] * natural_frequency
            and features["force_displacement_correlation"] >= th["intermittent_correlation_min"]):
        return "intermittent"
    return "continuous"


# --------------------------------------------------------------------------- the study

#: Summary columns of a spring-mounted run copied into the vibration table when present.
SUMMARY_STRUCTURE_COLUMNS = ("structure_displacement_max_m", "structure_velocity_max_m_s",
                             "force_frequency_Hz", "structure_frequency_Hz",
                             "structure_velocity_ratio")
#: The features of :func:`run_features`, in the order of the vibration table.
FEATURE_COLUMNS = ("failure_frequency_Hz", "n_drops", "force_psd_peak_Hz",
                   "dynamic_displacement_psd_peak_Hz", "displacement_amplitude_m", "dynamic_amplitude_m",
                   "velocity_ratio", "force_displacement_correlation")
#: Per-velocity quantities of the regime table: median, 5 % and 95 % over the ok runs.
REGIME_QUANTITIES = ("displacement_amplitude_m", "dynamic_amplitude_m", "velocity_ratio",
                     "failure_frequency_Hz", "force_psd_peak_Hz", "dynamic_displacement_psd_peak_Hz")
#: Columns of ``results/vibration/psd.parquet``.
PSD_COLUMNS = ["velocity_m_s", "quantity", "unit", "frequency_Hz", "psd_median", "psd_p05",
               "psd_p95", "n_runs"]


def settings(cfg: Mapping) -> dict:
    """The ``vibration:`` section of a resolved config, checked, with ``natural_frequency_Hz``
    and the mount's ``stiffness_N_m``.

    Refused (:class:`ConfigError`, one line) without a ``vibration:`` section, for a
    rigid mount (there is no natural frequency to classify against), and for a
    ``lockin_velocity_ratio`` whose low end is not below its high end.
    """
    if cfg.get("vibration") is None:
        raise ConfigError("the vibration analysis needs a 'vibration:' config section "
                          "(config/vibration.yaml)")
    st = cfg["structure"]
    mount = st.get("mount", "rigid")
    if mount != "spring":
        raise ConfigError(f"config section 'vibration' needs structure.mount: spring (structure.mount "
                          f"is {mount!r}): allowed spring")
    th = {**DEFAULTS, **dict(cfg["vibration"])}
    lo, hi = th["lockin_velocity_ratio"]
    if not lo < hi:
        raise ConfigError(f"config key 'vibration.lockin_velocity_ratio' = {[lo, hi]!r} is invalid: "
                          f"allowed [low, high] with low < high")
    th["natural_frequency_Hz"] = natural_frequency_Hz(st["mass_kg"], st["stiffness_N_m"])
    th["stiffness_N_m"] = float(st["stiffness_N_m"])
    return th


def _read_history(path) -> pd.DataFrame:
    return read_parquet_checked(path, HISTORY_REQUIRED)


def analyse_runs(summary: pd.DataFrame, th: Mapping) -> tuple[pd.DataFrame, dict]:
    """The vibration table (one row per run) and the PSDs of each ok run.

    ``summary``: a study summary with absolute ``run_dir``; ``th``: :func:`settings`.
    Returns ``(table, psds)``: ``table`` has ``velocity_m_s``, ``realisation``, ``seed``,
    ``status``, ``natural_frequency_Hz``, the summary's structure columns present
    (:data:`SUMMARY_STRUCTURE_COLUMNS`), :data:`FEATURE_COLUMNS` and ``regime``
    (null for a run whose status is not ok: kept, never dropped); ``psds`` maps
    ``(velocity, quantity)`` to a list of ``(frequency_Hz, psd)`` per ok run.
    """
    f_n = th["natural_frequency_Hz"]
    rows, psds = [], {}
    for rec in summary.sort_values(["velocity_m_s", "realisation"]).to_dict("records"):
        v = float(rec["velocity_m_s"])
        row = {"velocity_m_s": v, "realisation": int(rec["realisation"]), "seed": rec["seed"],
               "status": rec["status"], "natural_frequency_Hz": f_n}
        row |= {c: rec[c] for c in SUMMARY_STRUCTURE_COLUMNS if c in rec}
        feats = dict.fromkeys(FEATURE_COLUMNS, float("nan"))
        regime = None
        if rec["status"] == "ok":
            h = _read_history(os.path.join(rec["run_dir"], "history.parquet"))
            t = h["time_s"].to_numpy()
            f = h["force_normal_N"].to_numpy()
            x = h["structure_displacement_m"].to_numpy()
            run_psds: dict = {}
            raw = run_features(t, f, x, h["structure_velocity_m_s"].to_numpy(), v,
                               th["stiffness_N_m"], th, run_psds)
            feats = {c: raw[c] for c in FEATURE_COLUMNS}
            regime = classify(raw, f_n, th)
            for name, p in run_psds.items():
                psds.setdefault((v, name), []).append(p)
        rows.append(row | feats | {"regime": regime})
    table = pd.DataFrame(rows)
    table["n_drops"] = table["n_drops"].astype("Int64")
    return table, psds


def regime_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per velocity: run counts, the fraction of ok runs in each regime, the dominant regime,
    and the median / 5 % / 95 % of :data:`REGIME_QUANTITIES` over the ok runs."""
    out = []
    for v, g in table.groupby("velocity_m_s", sort=True):
        ok = g[g["status"] == "ok"]
        row = {"velocity_m_s": float(v), "n_runs": int(len(g)), "n_ok": int(len(ok)),
               "natural_frequency_Hz": float(g["natural_frequency_Hz"].iloc[0])}
        counts = ok["regime"].value_counts()
        for r in REGIMES:
            row[f"fraction_{r.replace('-', '_')}"] = (float(counts.get(r, 0)) / len(ok)
                                                      if len(ok) else float("nan"))
        row["regime"] = (max(REGIMES, key=lambda r: (counts.get(r, 0), -REGIMES.index(r)))
                         if len(ok) else None)
        for q in REGIME_QUANTITIES:
            vals = ok[q].to_numpy(dtype=float)
            vals = vals[np.isfinite(vals)]
            med, p05, p95 = (np.percentile(vals, [50, 5, 95]) if vals.size
                             else (float("nan"),) * 3)
            row |= {f"{q}_median": float(med), f"{q}_p05": float(p05), f"{q}_p95": float(p95)}
        out.append(row)
    return pd.DataFrame(out)


def psd_bands(psds: Mapping) -> pd.DataFrame:
    """Median PSD with its 5-95 % band per velocity and quantity (force N^2/Hz; displacement and
    dynamic displacement ``x - F/k``, m^2/Hz).

    Every run of one velocity is put on the frequency grid of its shortest record
    (as :func:`icelattice.spectra.spectrum_bands` does). Columns :data:`PSD_COLUMNS`.
    """
    units = {"force": "N^2/Hz", "displacement": "m^2/Hz", "dynamic_displacement": "m^2/Hz"}
    frames = []
    for (v, name) in sorted(psds):
        runs = psds[(v, name)]
        ref = min(runs, key=lambda r: (r[0].size, -r[0][-1]))[0]
        vals = np.vstack([np.interp(ref, fr, ps, right=np.nan) for fr, ps in runs])
        frames.append(pd.DataFrame({
            "velocity_m_s": float(v), "quantity": name, "unit": units[name], "frequency_Hz": ref,
            "psd_median": np.nanmedian(vals, axis=0),
            "psd_p05": np.nanpercentile(vals, 5, axis=0),
            "psd_p95": np.nanpercentile(vals, 95, axis=0), "n_runs": np.int64(len(runs))}))
    if not frames:
        return pd.DataFrame({c: pd.Series(dtype=object if c in ("quantity", "unit") else
                                          "int64" if c == "n_runs" else "float64")
                             for c in PSD_COLUMNS})
    return pd.concat(frames, ignore_index=True)[PSD_COLUMNS]
