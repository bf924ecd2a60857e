"""Stability at the extremes: every case either finishes with a finite, energy-consistent
result or stops with a clear, recorded error; never NaN silently, never a hang.

Each case runs one small sheet (12 m x 8 m, h = 1 m, ~130 nodes, seed 3, pushed at
0.5 m/s for 0.4 s unless the case is about something else) through
:func:`icelattice.run.run_realisation`, the path every workflow job takes, and reads
back what it wrote. Criteria:

- *finite*: status "ok", the summary's numbers and every history row finite;
- *energy-consistent*: over the whole history the residual (what the integrator added,
  see docs/model.md "12. Energy books") stays below +1 % of the energy put in (initial energy
  plus external work) at the paper's dt = T_crit/10, below +5 % at the time-step
  extremes (dt near the explicit limit or at T_crit: the break bookkeeping, which
  books an element's energy at the end of the step it overshot its limit in, is first
  order in dt: ~2 % at 0.9 of the explicit limit, ~0.1 % at half of it); and above -2 %
  for the energy-conserving schemes (explicit, HHT with alpha = 0), above -25 % for
  HHT's algorithmic damping (alpha = 0.1: a few % at dt = T_crit);
- *clear stop*: status "diverged" or "failed" with a reason naming the cause, the
  history written up to the stop (if any) finite, no summary number passed off as valid.

Two extremes used to fail this (strict xfails until the compiled-engine issue): the
explicit limit did not count stiff crack-lip springs (it does now: every element at
max(k, k_lip), checked against dense eigen-solves), and HHT at dt = T_crit on the paper's
sheet created 36-41 % of the energy put in through crack-lip friction held at the
predicted state (the lips now act implicitly in the step). A run that creates more than
solver.energy_tolerance (5 %) of the energy put in stops as "diverged".

The 1,000,000-node sheet is left to benchmarks/bench_scaling.py.
"""
from __future__ import annotations

import faulthandler
import math

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.integrators.explicit import scene_time_step_limit, stable_time_step
from icelattice.parquet_io import read_parquet_checked
from icelattice.run import run_realisation
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene, critical_time

SEED = 3
GAIN_TOL = 0.01  # at dt = T_crit/10
GAIN_TOL_LARGE_DT = 0.05  # dt near the explicit limit, or T_crit and above
LOSS_TOL_CONSERVATIVE = 0.02
LOSS_TOL_HHT = 0.25
CASE_TIMEOUT_S = 60.0  # a hang dumps the stacks and exits instead of blocking the suite


@pytest.fixture(autouse=True)
def _no_hang():
    faulthandler.dump_traceback_later(CASE_TIMEOUT_S, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


def _config(over: dict, *, length=12.0, width=8.0, end_time=0.4) -> dict:
    raw = {"sheet": {"length_m": length, "width_m": width},
           "loading": {"end_time_s": end_time},
           "solver": {"record_every": 1, "n_snapshots": 0}}
    for key, value in over.items():
        sec, name = key.split(".")
        raw.setdefault(sec, {})[name] = value
    return resolve_config(raw)


def run_case(tmp_path, over=None, *, velocity=0.5, **geometry):
    """Run one case; returns (summary row, history or None, config, sheet)."""
    cfg = _config(over or {}, **geometry)
    sheet = sample_sheet(cfg, SEED)
    row = run_realisation(cfg, sheet, velocity, tmp_path / "run", seed=SEED)
    hist_path = tmp_path / "run" / "history.parquet"
    history = read_parquet_checked(hist_path) if hist_path.exists() else None
    return row, history, cfg, sheet


def _energy_range(history):
    put_in = float((history["external_work_J"] + history["initial_energy_J"]).abs().max())
    res = history["energy_residual_J"].to_numpy(float) / put_in
    return float(res.max()), float(res.min())


def assert_finite_and_consistent(row, history, *, loss_tol, gain_tol=GAIN_TOL):
    assert row["status"] == "ok", row["reason"]
    for key in ("peak_force_N", "time_of_peak_s", "energy_residual_J", "end_time_s", "runtime_s"):
        assert math.isfinite(float(row[key])), key
    assert history is not None and len(history) > 1
    numeric = history.select_dtypes("number").to_numpy(float)
    assert np.isfinite(numeric).all(), "NaN or inf in the history"
    gain, loss = _energy_range(history)
    assert gain <= gain_tol, f"energy created: residual up to {100 * gain:.2f} % of the energy put in"
    assert loss >= -loss_tol, f"residual down to {100 * loss:.2f} % of the energy put in"


def assert_clear_stop(row, history, *words):
    assert row["status"] in ("diverged", "failed"), row["status"]
    reason = str(row["reason"])
    assert reason and all(w in reason for w in words), reason
    if history is not None:
        assert np.isfinite(history.select_dtypes("number").to_numpy(float)).all()


def finishes_or_stops_clearly(row, history, *, loss_tol, gain_tol=GAIN_TOL_LARGE_DT,
                              stop_words=()):
    """The contract of an extreme case: either outcome, each checked in full."""
    if row["status"] == "ok":
        assert_finite_and_consistent(row, history, loss_tol=loss_tol, gain_tol=gain_tol)
        return "ok"
    assert_clear_stop(row, history, *stop_words)
    return row["status"]


# --------------------------------------------------------------------------- ice velocity

@pytest.mark.parametrize("integrator", ["hht", "explicit"])
@pytest.mark.parametrize("velocity", [0.001, 5.0])
def test_extreme_velocities(tmp_path, integrator, velocity):
    row, hist, cfg, _ = run_case(tmp_path, {"solver.integrator": integrator}, velocity=velocity)
    assert_finite_and_consistent(row, hist, loss_tol=LOSS_TOL_CONSERVATIVE)
    if velocity < 0.01:  # the edge moves 0.4 mm: the sheet touches but nothing breaks
        assert row["n_broken"] == 0 and row["peak_force_N"] > 0
    else:  # 2 m in 0.4 s: the sheet is crushed
        assert row["n_broken"] > 100 and row["peak_force_N"] > 1e6


# --------------------------------------------------------------------------- time step

def _explicit_limit_factor(cfg, sheet):
    """The explicit integrator's limit for this sheet's scene (lattice and crack lips)."""
    lim = scene_time_step_limit(build_scene(cfg, sheet, 0.5))
    return lim / critical_time(sheet.spacing_m, cfg["material"]["density_kg_m3"],
                               cfg["material"]["youngs_modulus_Pa"])


def test_explicit_at_0_9_of_its_limit_runs(tmp_path):
    cfg = _config({})
    factor = _explicit_limit_factor(cfg, sample_sheet(cfg, SEED))
    assert 0.3 < factor < 1.0  # about 0.55 T_crit for this lattice
    row, hist, _, _ = run_case(tmp_path, {"solver.integrator": "explicit",
                                          "solver.dt_factor": 0.9 * factor})
    assert_finite_and_consistent(row, hist, loss_tol=LOSS_TOL_CONSERVATIVE,
                                 gain_tol=GAIN_TOL_LARGE_DT)
    assert row["dt_factor"] == pytest.approx(0.9 * factor)


def test_explicit_at_1_1_of_its_limit_is_refused(tmp_path):
    cfg = _config({})
    factor = _explicit_limit_factor(cfg, sample_sheet(cfg, SEED))
    row, hist, _, _ = run_case(tmp_path, {"solver.integrator": "explicit",
                                          "solver.dt_factor": 1.1 * factor})
    assert_clear_stop(row, hist, "UnstableTimeStep", "exceeds the stability limit", "dt_factor <=")
    assert row["status"] == "failed" and hist is None  # refused before the first step
    assert math.isnan(row["peak_force_N"])  # no number passed off as a result
    assert (tmp_path / "run" / "summary.parquet").exists()  # but recorded


def test_explicit_dt_cap_steps_at_the_cap_where_dt_factor_is_unstable(tmp_path):
    """``solver.explicit_dt_cap``: 1.1 x the limit (refused above) runs at 0.9 x the limit,
    stable and with the books closed as at 0.9 x (the same dt)."""
    cfg = _config({})
    factor = _explicit_limit_factor(cfg, sample_sheet(cfg, SEED))
    row, hist, _, _ = run_case(tmp_path, {"solver.integrator": "explicit",
                                          "solver.dt_factor": 1.1 * factor,
                                          "solver.explicit_dt_cap": 0.9})
    assert_finite_and_consistent(row, hist, loss_tol=LOSS_TOL_CONSERVATIVE,
                                 gain_tol=GAIN_TOL_LARGE_DT)
    assert row["dt_factor"] == pytest.approx(0.9 * factor, rel=1e-9)


def test_explicit_limit_is_the_same_bits_on_every_call():
    """The limit (and so a dt capped at it) must not depend on how many limits the process
    computed before: a design-run job runs several points in one process. ARPACK's own start
    vector comes from a generator that persists across calls (it differed in the 12th digit
    from call to call on the paper sheet); the eigen-solve starts from a fixed vector."""
    sh = sample_sheet(resolve_config({}), SEED)  # the paper sheet: the sparse (Lanczos) branch
    assert 2 * sh.n_nodes > 400
    limits = {stable_time_step(sh.positions_m, sh.mass_kg, sh.elements, sh.k_N_m, sh.c_N_s_m)
              for _ in range(3)}
    assert len(limits) == 1, limits


def test_explicit_dt_cap_leaves_a_stable_dt_alone_bit_for_bit(tmp_path):
    """Below the cap the run is the uncapped run: same dt, same history, bit for bit."""
    over = {"solver.integrator": "explicit", "solver.dt_factor": 0.1}
    _, plain, _, _ = run_case(tmp_path / "plain", over)
    row, capped, _, _ = run_case(tmp_path / "capped", {**over, "solver.explicit_dt_cap": 0.9})
    assert row["dt_factor"] == 0.1  # 0.1 T_crit < 0.9 x ~0.55 T_crit: the cap does not bind
    assert plain.equals(capped)


@pytest.mark.parametrize("integrator", ["hht", "hht-newton"])
@pytest.mark.parametrize("dt_factor", [1.0, 5.0])
def test_hht_at_large_time_steps(tmp_path, integrator, dt_factor):
    row, hist, _, _ = run_case(tmp_path, {"solver.integrator": integrator,
                                          "solver.dt_factor": dt_factor})
    outcome = finishes_or_stops_clearly(row, hist, loss_tol=LOSS_TOL_HHT)
    if outcome != "ok":
        assert row["reason"].startswith("diverged at step")
        assert any(w in row["reason"] for w in ("energy", "non-finite", "implicit solve"))
    # A regression pin, not a derivation: HHT's unconditional stability holds for linear
    # problems (paper, section 3.2); with breaking, contact and (one-solve) frozen element
    # directions, whose error grows with the rotation per step (tests/test_hht_nonlinear.py),
    # nothing predicts the outcome at 5 T_crit, and the contract above accepts either. This
    # line records what this sheet does today (stable at T_crit, the energy blow-up caught
    # at 5 T_crit) so that a change of behaviour is noticed and looked at.
    assert outcome == ("ok" if dt_factor == 1.0 else "diverged")


# --------------------------------------------------------------------------- material

@pytest.mark.parametrize("integrator", ["hht", "explicit"])
def test_every_element_weak(tmp_path, integrator):
    row, hist, _, sheet = run_case(tmp_path, {"material.weak_fraction": 1.0,
                                              "solver.integrator": integrator})
    assert sheet.weak.all()
    assert_finite_and_consistent(row, hist, loss_tol=LOSS_TOL_CONSERVATIVE)
    assert row["n_broken"] > 0.5 * sheet.n_elements  # a weak sheet is crushed to pieces


@pytest.mark.parametrize("integrator,alpha", [("explicit", 0.1), ("hht", 0.0)])
def test_no_damping(tmp_path, integrator, alpha):
    row, hist, _, sheet = run_case(tmp_path, {"material.damping_ratio": 0.0,
                                              "solver.integrator": integrator,
                                              "solver.alpha": alpha})
    assert not sheet.c_N_s_m.any()
    assert_finite_and_consistent(row, hist, loss_tol=LOSS_TOL_CONSERVATIVE)
    assert hist["damping_dissipated_J"].abs().max() == 0.0
    gain, loss = _energy_range(hist)
    assert max(gain, -loss) < 0.01  # conservative scheme: within 1 % of the energy put in


@pytest.mark.parametrize("integrator", ["hht", "explicit"])
@pytest.mark.parametrize("mu", [0.0, 1.0])
def test_friction_zero_and_one(tmp_path, integrator, mu):
    row, hist, _, _ = run_case(tmp_path, {"contact.mu_structure": mu, "contact.mu_ice": mu,
                                          "solver.integrator": integrator})
    assert_finite_and_consistent(row, hist, loss_tol=LOSS_TOL_CONSERVATIVE)
    friction = float(hist["friction_dissipated_J"].iloc[-1])
    if mu == 0.0:
        assert friction == 0.0
    else:
        assert friction > 0.0


@pytest.mark.parametrize("integrator", ["hht", "explicit"])
def test_real_ice_stiffness(tmp_path, integrator):
    """E = 9 GPa: T_crit = h sqrt(rho/E) = 0.32 ms, dt = T_crit/10 derived from it."""
    row, hist, cfg, sheet = run_case(tmp_path, {"material.youngs_modulus_Pa": 9.0e9,
                                                "solver.integrator": integrator},
                                     end_time=0.03)
    t_crit = critical_time(1.0, cfg["material"]["density_kg_m3"], 9.0e9)
    assert t_crit == pytest.approx(3.197e-4, rel=1e-3)
    assert row["dt_s"] == pytest.approx(0.1 * t_crit)
    assert row["n_steps"] == math.ceil(0.03 / (0.1 * t_crit) - 1e-9)
    assert_finite_and_consistent(row, hist, loss_tol=LOSS_TOL_CONSERVATIVE)
    # the explicit limit in units of T_crit does not depend on the modulus
    soft = _config({})
    assert _explicit_limit_factor(cfg, sheet) == pytest.approx(
        _explicit_limit_factor(soft, sample_sheet(soft, SEED)), rel=1e-6)
    assert row["peak_force_N"] > 1e7  # 900 x stiffer than the paper's 10 MPa


# --------------------------------------------------------------------------- geometry

@pytest.mark.parametrize("orientation", ["y", "x"])
@pytest.mark.parametrize("integrator", ["hht", "explicit"])
def test_sheet_one_cell_high(tmp_path, orientation, integrator):
    row, hist, _, sheet = run_case(tmp_path, {"sheet.orientation": orientation,
                                              "solver.integrator": integrator}, width=1.0)
    assert sheet.n_nodes < 40 and np.ptp(sheet.positions_m[:, 1]) <= 1.0 + 1e-9
    assert_finite_and_consistent(row, hist, loss_tol=LOSS_TOL_CONSERVATIVE)
    assert row["peak_force_N"] > 0


def test_too_thin_a_sheet_is_a_clear_config_error():
    from icelattice.config import ConfigError

    with pytest.raises(ConfigError, match="sheet.width_m"):
        _config({"sheet.spacing_m": 1.0}, width=0.5)


def _dense_limit(sheet, k_state):
    """2 / omega_max of K x = omega^2 M x by a dense eigen-solve, K = sum_e k_state_e u u^T
    at the sheet's positions (k_state_e = 0: the pair carries nothing)."""
    import scipy.linalg as sla

    n = sheet.n_nodes
    K = np.zeros((2 * n, 2 * n))
    for (i, j), ke in zip(sheet.elements, k_state):
        d = sheet.positions_m[j] - sheet.positions_m[i]
        u = d / np.hypot(*d)
        b = ke * np.outer(u, u)
        for p, q, sgn in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            K[2 * p:2 * p + 2, 2 * q:2 * q + 2] += sgn * b
    m = np.repeat(sheet.mass_kg, 2)
    return 2.0 / math.sqrt(sla.eigh(K, np.diag(m), eigvals_only=True).max())


@pytest.mark.parametrize("factor", [1.0, 10.0])
def test_explicit_limit_counts_the_crack_lips(factor):
    """Dense eigen-solves of a 5 m x 4 m sheet (~30 nodes) with lips active: random sets of
    broken elements whose lips touch (stiffness factor x k_reg on those pairs), the rest
    intact. The limit with lips is safe for every such state (<= the dense limit, to the
    eigen-solver's round-off 1e-9) and exact for the state of the envelope (every element
    at max(k_e, k_lip)); the lattice-only limit is not safe once lips are stiffer than the
    elements they replace (factor 10)."""
    cfg = _config({"material.damping_ratio": 0.0, "contact.lip_stiffness_factor": factor},
                  length=5.0, width=4.0)
    sheet = sample_sheet(cfg, SEED)
    scene = build_scene(cfg, sheet, 0.5)
    k_lip = scene.k_lip_N_m
    with_lips = scene_time_step_limit(scene)
    lattice_only = stable_time_step(sheet.positions_m, sheet.mass_kg, sheet.elements,
                                    sheet.k_N_m, sheet.c_N_s_m)
    rng = np.random.default_rng(7)
    dense = []
    for frac in (0.1, 0.3, 0.6, 1.0):
        broken = rng.random(sheet.n_elements) < frac
        dense.append(_dense_limit(sheet, np.where(broken, k_lip, sheet.k_N_m)))
        assert with_lips <= dense[-1] * (1.0 + 1e-9), (frac, with_lips, dense[-1])
    envelope = _dense_limit(sheet, np.maximum(sheet.k_N_m, k_lip))
    assert with_lips == pytest.approx(envelope, rel=1e-9)
    if factor > 1.5:
        assert lattice_only > min(dense) * 1.5  # the old limit: unstable with the lips on
    else:
        # k_lip = k_reg: the envelope lifts the softer half of the Gaussian k to k_reg
        # (cov 0.1), so the limit drops by at most ~sqrt(1.3) and never rises
        assert lattice_only / 1.2 < with_lips <= lattice_only * (1.0 + 1e-9)
        # and with the default damping too: the lips never raise the limit (their dashpot
        # ratio c_lip/k_lip joins the elements' max(c/k), it does not replace it)
        damped = _config({"contact.lip_stiffness_factor": factor}, length=5.0, width=4.0)
        dsheet = sample_sheet(damped, SEED)
        assert dsheet.c_N_s_m.any()
        assert scene_time_step_limit(build_scene(damped, dsheet, 0.5)) <= stable_time_step(
            dsheet.positions_m, dsheet.mass_kg, dsheet.elements, dsheet.k_N_m,
            dsheet.c_N_s_m) * (1.0 + 1e-12)


def test_explicit_with_stiff_crack_lips_is_refused_or_consistent(tmp_path):
    row, hist, _, _ = run_case(tmp_path, {"solver.integrator": "explicit", "solver.dt_factor": 0.3,
                                          "contact.lip_stiffness_factor": 10.0})
    finishes_or_stops_clearly(row, hist, loss_tol=LOSS_TOL_CONSERVATIVE,
                              stop_words=("UnstableTimeStep",))


@pytest.mark.parametrize("integrator", ["hht", "hht-newton"])
def test_hht_at_t_crit_on_the_paper_sheet(tmp_path, integrator):
    """dt = T_crit on the paper's 70 m x 40 m sheet (h = 1 m, 0.5 m/s, 2 s). The crack lips
    act implicitly in the step (their springs, dashpots and friction linearised about the
    predictors, in the matrix): measured residual -8.5 % (hht) and -9.3 % (hht-newton) of
    the energy put in, algorithmic damping. With the lips held at the predicted state only,
    it finished "ok" having created 36 % and 41 %."""
    cfg = resolve_config({"loading": {"end_time_s": 2.0},
                          "solver": {"integrator": integrator, "dt_factor": 1.0, "n_snapshots": 0}})
    row = run_realisation(cfg, sample_sheet(cfg, 2008), 0.5, tmp_path / "run", seed=2008)
    hist = read_parquet_checked(tmp_path / "run" / "history.parquet")
    finishes_or_stops_clearly(row, hist, loss_tol=LOSS_TOL_HHT)


def test_energy_created_beyond_the_tolerance_is_diverged(tmp_path):
    """hht-newton at 5 T_crit on the small sheet creates energy (its lips are linearised
    over a step 5x their explicit limit). With solver.energy_tolerance = 0.05 (the default)
    the run stops "diverged", naming the residual; with the check out of the way (100) the
    same run finishes "ok" having created > 5 % of the energy put in. The residual (which
    also counts what the books say was dissipated) stops it before its mechanical energy
    alone exceeds the energy put in by 5 %, the check that was there before."""
    row, hist, _, _ = run_case(tmp_path / "a", {"solver.integrator": "hht-newton",
                                                "solver.dt_factor": 5.0})
    assert_clear_stop(row, hist, "energy residual", "solver.energy_tolerance = 0.05",
                      "energy put in")
    stop_step = int(str(row["reason"]).split("diverged at step ")[1].split()[0])
    loose, lhist, _, _ = run_case(tmp_path / "b", {"solver.integrator": "hht-newton",
                                                   "solver.dt_factor": 5.0,
                                                   "solver.energy_tolerance": 100.0})
    assert loose["status"] == "ok", loose["reason"]
    gain, _ = _energy_range(lhist)
    assert gain > 0.05
    put_in = lhist["external_work_J"] + lhist["initial_energy_J"]
    mech = lhist["kinetic_energy_J"] + lhist["strain_energy_J"]
    over = lhist["step"][mech > 1.05 * put_in]
    assert over.empty or stop_step < int(over.iloc[0]), (stop_step, over.tolist())
