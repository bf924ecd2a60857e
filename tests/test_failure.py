"""Verification of element failure, the energy books of breaking sheets, reproducibility
and divergence detection.

* a single element pulled (tension) or pushed (compression) at constant velocity breaks
  on the first step its |l - l0| exceeds dl_lim -- that step is computed here by an
  independent scalar replica of each integrator -- and carries no force afterwards;
* a damped, breaking sheet with contact and crack lips keeps |energy residual| within
  1 % of the work (external work + initial energy) at every step for alpha = 0; with
  alpha = 0.1 the residual (energy the integrator added) is negative and reported;
* the same seed gives the same sheet and history bit for bit, another seed does not;
* a blow-up or a NaN stops the run with SimulationDiverged naming step and time, or
  returns status "diverged" with the history up to the failure.
"""
import functools
import math

import numpy as np
import pandas as pd
import pytest

import icelattice.simulate as simulate_module
from icelattice.config import resolve_config
from icelattice.integrators.explicit import Explicit, stable_time_step
from icelattice.sampling import build_sheet, sample_sheet
from icelattice.scene import build_scene
from icelattice.sheet import ROLE_FREE, ROLE_PUSHED, Sheet
from icelattice.simulate import SimulationDiverged, simulate

INTEGRATORS = ["explicit", "hht", "hht-newton"]
CFG_BARE = resolve_config({"material": {"damping_ratio": 0.0}})

# -- a single element --------------------------------------------------------------------
# k, free mass, rest length, dl_lim, pushed velocity, dt: omega = 50 rad/s, omega dt =
# 0.025; the relative motion dl(t) = -(v/omega) sin(omega t) (amplitude 0.02 m) crosses
# dl_lim = 0.01 m after ~21 steps.
K_EL, M_EL, L0_EL, LIM_EL, V_EL, DT_EL = 1.0e6, 400.0, 1.0, 0.01, 1.0, 5.0e-4


def element_sheet(sign):
    """Node 0 pushed at +x; node 1 free at x = +l0 (sign +1: the push compresses the
    element) or at x = -l0 (sign -1: the push pulls it, tension)."""
    pos = np.array([[0.0, 0.0], [sign * L0_EL, 0.0]])
    elements = np.array([[0, 1]])
    return Sheet(pos, np.array([M_EL, M_EL]), np.array([ROLE_PUSHED, ROLE_FREE]), elements,
                 [K_EL], [0.0], [L0_EL], [LIM_EL], [False], L0_EL, 1.0, L0_EL)


def replica(integrator, sign, n_steps):
    """Independent scalar replica of the free node's motion with the element intact.

    Returns arrays over steps 0..n of the free node's x and the elongation l - l0.
    HHT alpha = 0 (beta = 1/4, gamma = 1/2; the one-solve and Newton variants coincide for
    a straight linear spring), velocity Verlet for "explicit"; the pushed node moves
    exactly by v dt per step.
    """
    xp, y, vy = 0.0, sign * L0_EL, 0.0

    def force(y_, xp_):
        return -K_EL * ((y_ - xp_) - sign * L0_EL)

    a = force(y, xp) / M_EL
    ys, dls = [y], [abs(y - xp) - L0_EL]
    for _ in range(n_steps):
        if integrator == "explicit":
            vh = vy + 0.5 * DT_EL * a
            y = y + DT_EL * vh
            xp = xp + DT_EL * V_EL
            a = force(y, xp) / M_EL
            vy = vh + 0.5 * DT_EL * a
        else:
            beta, gamma = 0.25, 0.5
            yt = y + DT_EL * vy + DT_EL**2 * (0.5 - beta) * a
            vt = vy + DT_EL * (1 - gamma) * a
            xp = xp + DT_EL * V_EL
            a = -K_EL * (yt - xp - sign * L0_EL) / (M_EL + K_EL * beta * DT_EL**2)
            y = yt + beta * DT_EL**2 * a
            vy = vt + gamma * DT_EL * a
        ys.append(y)
        dls.append(abs(y - xp) - L0_EL)
    return np.array(ys), np.array(dls)


@functools.lru_cache(maxsize=None)
def element_run(integrator, sign):
    """Replica break step B, and the package's run to B + 10 (every step recorded)."""
    ys, dls = replica(integrator, sign, 200)
    over = np.flatnonzero(np.abs(dls) > LIM_EL)
    assert over.size, "the replica never breaks"
    b = int(over[0])
    # the crossing is not a floating-point tie
    assert abs(dls[b]) - LIM_EL > 1e-3 * LIM_EL
    assert LIM_EL - abs(dls[b - 1]) > 1e-3 * LIM_EL
    assert np.sign(dls[b]) == -sign  # compression: l < l0; tension: l > l0
    sheet = element_sheet(sign)
    scene = build_scene(CFG_BARE, sheet, V_EL)
    scene.contact_enabled = False
    scene.lips_enabled = False
    scene.integrator = integrator
    scene.alpha = 0.0
    scene.dt_s = DT_EL
    scene.record_every = 1
    n = b + 10
    scene.n_snapshots = n + 1
    res = simulate(scene, n_steps=n)
    snap = res.snapshots[(~res.snapshots["is_peak"]) & (res.snapshots["node"] == 1)]
    x_free = snap.sort_values("step")["x_m"].to_numpy()
    assert x_free.size == n + 1
    return b, ys, dls, res, x_free


CASES = [(integ, sign) for integ in INTEGRATORS for sign in (+1, -1)]
CASE_IDS = [f"{integ}-{'compression' if sign > 0 else 'tension'}" for integ, sign in CASES]


@pytest.mark.parametrize("integrator,sign", CASES, ids=CASE_IDS)
def test_single_element_breaks_on_first_exceeding_step(integrator, sign):
    b, ys, dls, res, x_free = element_run(integrator, sign)
    # the package follows the replica exactly while the element is intact
    np.testing.assert_allclose(x_free[: b + 1], ys[: b + 1], rtol=0, atol=1e-12)
    br = res.breaks
    assert len(br) == 1
    assert int(br["step"].iloc[0]) == b
    assert br["time_s"].iloc[0] == pytest.approx(b * DT_EL, rel=1e-12)
    assert int(br["element"].iloc[0]) == 0
    h = res.history.set_index("step")
    assert (h.loc[: b - 1, "n_broken"] == 0).all()
    assert (h.loc[b:, "n_broken"] == 1).all()
    assert (h.loc[b:, "strain_energy_J"] == 0.0).all()
    assert h.loc[b - 1, "strain_energy_J"] == pytest.approx(0.5 * K_EL * dls[b - 1] ** 2,
                                                            rel=1e-8)
    # the energy it held at the break is the fracture energy
    assert h.loc[b:, "fracture_energy_J"].to_numpy() == pytest.approx(
        0.5 * K_EL * dls[b] ** 2, rel=1e-8)
    assert (h.loc[: b - 1, "fracture_energy_J"] == 0.0).all()


@pytest.mark.parametrize("integrator,sign", CASES, ids=CASE_IDS)
def test_broken_element_carries_no_force(integrator, sign):
    """From the break step B on no force acts on the free node: its velocity (kinetic
    energy, position increments) is the one it had at B, on every later step."""
    b, ys, dls, res, x_free = element_run(integrator, sign)
    ke = res.history.set_index("step")["kinetic_energy_J"]
    ke_pushed = 0.5 * M_EL * V_EL**2
    speed_b = math.sqrt(2.0 * (ke.loc[b] - ke_pushed) / M_EL)
    np.testing.assert_allclose(ke.loc[b:].to_numpy(), ke.loc[b], rtol=1e-12,
                               err_msg="kinetic energy changes after the break")
    increments = np.diff(x_free[b:])
    np.testing.assert_allclose(np.abs(increments), speed_b * DT_EL, rtol=1e-9,
                               err_msg="free node not moving at its break-step velocity")


@pytest.mark.parametrize("integrator,sign", CASES, ids=CASE_IDS)
def test_energy_balance_closes_across_the_break(integrator, sign):
    """Work in = energy stored + fracture energy, across the break too. Before the break the
    residual is the integrator's own (1e-11 J for HHT alpha = 0 on a linear spring, 7e-3 J
    for velocity Verlet); the break itself must not add more than 1e-3 of the fracture
    energy (50 J here)."""
    b, ys, dls, res, x_free = element_run(integrator, sign)
    h = res.history.set_index("step")
    resid = h["energy_residual_J"]
    frac = h.loc[b, "fracture_energy_J"]
    jump = resid.loc[b + 5] - resid.loc[b - 1]
    assert abs(jump) <= 1e-3 * frac, (
        f"energy residual jumps by {jump:.4g} J across the break at step {b} "
        f"({100 * jump / frac:.2f} % of the fracture energy {frac:.4g} J, "
        f"{100 * jump / (h.loc[b, 'external_work_J'] + h.loc[b, 'initial_energy_J']):.2f} % "
        f"of the work)")


# -- a damped, breaking sheet ------------------------------------------------------------

SHEET_CFG = resolve_config({"sheet": {"length_m": 12.0, "width_m": 8.0},
                            "loading": {"end_time_s": 0.5},
                            "solver": {"alpha": 0.0, "record_every": 1}})


@pytest.fixture(scope="module")
def breaking_sheet():
    """12 m x 8 m sampled sheet of the paper's material (10 % weak elements, damping ratio
    0.01, Gaussian k, c, dl_lim), seed 2008."""
    return sample_sheet(SHEET_CFG, np.random.default_rng(2008))


def run_breaking(sheet, integrator, alpha):
    scene = build_scene(SHEET_CFG, sheet, 0.5)  # contact and lips on, the paper's scene
    scene.integrator = integrator
    scene.alpha = alpha
    return simulate(scene)


@pytest.mark.parametrize("integrator", ["hht", "hht-newton"])
def test_breaking_sheet_energy_residual_within_one_percent(breaking_sheet, integrator):
    """alpha = 0: |residual| <= 1 % of (external work + initial energy) at every step.
    Measured ("hht", seed 2008): max 0.62 %; it reaches 0.9 % on other seeds right after
    the first breaks at the pushed edge."""
    assert breaking_sheet.weak.sum() > 0
    assert np.all(breaking_sheet.c_N_s_m > 0)
    res = run_breaking(breaking_sheet, integrator, 0.0)
    assert res.status == "ok", res.error
    h = res.history
    assert len(h) == res.summary["n_steps"] + 1
    assert res.summary["n_broken"] >= 20
    assert h["n_lip_contacts"].max() > 0
    assert res.summary["peak_force_N"] > 0
    assert h["damping_dissipated_J"].iloc[-1] > 0
    work = h["external_work_J"] + h["initial_energy_J"]
    rel = h["energy_residual_J"] / work
    worst = int(np.argmax(np.abs(rel.to_numpy())))
    assert np.all(np.abs(rel) <= 0.01), (
        f"|residual| = {100 * abs(rel.iloc[worst]):.3f} % of the work at step {worst}")


def test_breaking_sheet_alpha_residual_is_negative_and_reported(breaking_sheet):
    res = run_breaking(breaking_sheet, "hht", 0.1)
    assert res.status == "ok"
    last = res.history.iloc[-1]
    work = last["external_work_J"] + last["initial_energy_J"]
    assert last["energy_residual_J"] < 0.0
    assert res.summary["energy_residual_J"] == last["energy_residual_J"]
    assert res.summary["energy_residual_rel"] == pytest.approx(
        last["energy_residual_J"] / work, rel=1e-12)
    assert res.summary["alpha"] == 0.1
    assert any("energy residual" in line for line in res.log)


@pytest.fixture(scope="module")
def elastic_sheet():
    """Undamped, unbreakable small sheet: only the integrator can lose energy."""
    sheet = build_sheet(length_m=8.0, width_m=6.0, spacing_m=1.0, perturbation=0.2, rng=7,
                        youngs_modulus_Pa=1.0e7, calibration="paper", density_kg_m3=920.0,
                        damping_ratio=0.0, critical_strain=0.01, weak_fraction=0.1,
                        weak_factor=0.1, cov_stiffness=0.1, cov_damping=0.1,
                        cov_strength=0.1)
    sheet.dl_lim_m[:] = np.inf
    return sheet


def test_pushed_elastic_sheet_residual_is_the_numerical_dissipation(elastic_sheet):
    """Pushed at 0.5 m/s, no damping, no breaking, no contact: with alpha = 0 (Newton) the
    residual stays below 1e-5 of the work (measured 3.8e-6), with alpha = 0.1 it ends
    negative, far beyond that level (measured -9.1e-4): it is the algorithmic damping."""
    rel = {}
    for alpha in (0.0, 0.1):
        scene = build_scene(CFG_BARE, elastic_sheet, 0.5)
        scene.contact_enabled = False
        scene.lips_enabled = False
        scene.integrator = "hht-newton"
        scene.alpha = alpha
        scene.record_every = 1
        res = simulate(scene, n_steps=1000)
        h = res.history
        rel[alpha] = (h["energy_residual_J"] / (h["external_work_J"] + h["initial_energy_J"])
                      ).to_numpy()
    assert np.max(np.abs(rel[0.0])) < 1e-5
    assert rel[0.1][-1] < -10.0 * np.max(np.abs(rel[0.0]))


# -- reproducibility ---------------------------------------------------------------------

SHEET_ARRAYS = ("positions_m", "mass_kg", "role", "elements", "k_N_m", "c_N_s_m", "l0_m",
                "dl_lim_m", "weak")


def short_run(sheet):
    scene = build_scene(SHEET_CFG, sheet, 0.5)
    return simulate(scene, n_steps=150)


def test_same_seed_same_sheet_and_history():
    a = sample_sheet(SHEET_CFG, np.random.default_rng(2008))
    b = sample_sheet(SHEET_CFG, np.random.default_rng(2008))
    c = sample_sheet(SHEET_CFG, np.random.default_rng(2009))
    for name in SHEET_ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes(), f"sheet.{name} differs for the same seed"
    assert a.meta == b.meta
    for name in ("positions_m", "mass_kg", "k_N_m", "c_N_s_m", "l0_m", "dl_lim_m", "weak"):
        assert getattr(a, name).tobytes() != getattr(c, name).tobytes(), (
            f"sheet.{name} identical for another seed")
    ra, rb, rc = short_run(a), short_run(b), short_run(c)
    assert ra.summary["n_broken"] > 0  # the comparison covers breaks and lip contacts
    pd.testing.assert_frame_equal(ra.history, rb.history, check_exact=True)
    pd.testing.assert_frame_equal(ra.breaks, rb.breaks, check_exact=True)
    pd.testing.assert_frame_equal(ra.snapshots, rb.snapshots, check_exact=True)
    assert not ra.history.equals(rc.history)


# -- divergence detection ----------------------------------------------------------------

def test_explicit_blow_up_is_detected(breaking_sheet, monkeypatch):
    """The explicit dt limit bypassed (dt_limit = inf) at 2 x the stable dt: the run stops
    with SimulationDiverged naming step and time; without raising, status "diverged" and
    the history up to the failure, all finite."""
    limit = stable_time_step(breaking_sheet.positions_m, breaking_sheet.mass_kg,
                             breaking_sheet.elements, breaking_sheet.k_N_m,
                             breaking_sheet.c_N_s_m)
    monkeypatch.setattr(simulate_module, "Explicit",
                        functools.partial(Explicit, dt_limit=np.inf))

    def scene():
        s = build_scene(SHEET_CFG, breaking_sheet, 0.5)
        s.integrator = "explicit"
        s.dt_s = 2.0 * limit
        return s

    with pytest.raises(SimulationDiverged) as info:
        simulate(scene())
    exc = info.value
    n_total = int(math.ceil(SHEET_CFG["loading"]["end_time_s"] / (2.0 * limit)))
    assert 1 <= exc.step < n_total
    assert exc.time_s == pytest.approx(exc.step * 2.0 * limit, rel=1e-9)
    assert f"step {exc.step}" in str(exc) and "t = " in str(exc)
    res = simulate(scene(), raise_on_divergence=False)
    assert res.status == "diverged"
    assert res.summary["status"] == "diverged"
    assert res.error == str(exc)
    h = res.history
    assert h["step"].iloc[-1] < exc.step
    assert np.isfinite(h.to_numpy(dtype=float)).all()
    assert res.summary["n_steps"] == exc.step - 1


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_nan_state_is_detected_as_divergence(breaking_sheet, integrator):
    """A NaN in x0 stops the run at step 1 with SimulationDiverged naming step and time
    (not a solver error), or returns status "diverged"."""
    x0 = breaking_sheet.positions_m.copy()
    free = np.flatnonzero(breaking_sheet.role == ROLE_FREE)
    x0[free[len(free) // 2], 0] = np.nan

    def scene():
        s = build_scene(SHEET_CFG, breaking_sheet, 0.5)
        s.integrator = integrator
        return s

    with pytest.raises(SimulationDiverged, match=r"step 1 \(t = ") as info:
        simulate(scene(), x0=x0, n_steps=20)
    assert info.value.step == 1
    res = simulate(scene(), x0=x0, n_steps=20, raise_on_divergence=False)
    assert res.status == "diverged", f"status {res.status!r}: {res.error}"
