"""Verification of the time integrators against analytic and reference solutions.

* P-wave: the front of a pushed regular lattice travels at sqrt(C11 / rho);
* undamped vibration: HHT alpha = 0 conserves KE + SE; alpha > 0 dissipates exactly as
  the HHT-alpha recurrence predicts mode by mode (a reference computed here from the
  lattice's eigenmodes, independent of the package's time loop);
* second order: the error of a two-node oscillator (analytic solution) drops by 4 when dt
  is halved, for "hht", "hht-newton" and "explicit";
* explicit vs HHT trajectories converge to each other as dt^2; the explicit stability limit
  is the lattice's 2 / omega_max, a larger dt is refused, a smaller one stays bounded.

All scenes here are free vibrations of the bare lattice: contact and crack lips off, no
damping, no breaking (dl_lim = inf), unless said otherwise.
"""
import math

import numpy as np
import pytest
import scipy.linalg as sla

from icelattice.config import resolve_config
from icelattice.geometry import element_lengths, triangular_lattice, voronoi_masses
from icelattice.integrators.explicit import UnstableTimeStep, stable_time_step
from icelattice.material import regular_stiffness
from icelattice.sampling import build_sheet
from icelattice.scene import build_scene
from icelattice.sheet import ROLE_FREE, ROLE_PUSHED, Sheet
from icelattice.simulate import simulate

S3 = math.sqrt(3.0)
E_CONFIG = 1.0e7
RHO = 920.0
CFG = resolve_config({"material": {"damping_ratio": 0.0}})
MATERIAL = dict(youngs_modulus_Pa=E_CONFIG, calibration="paper", density_kg_m3=RHO,
                damping_ratio=0.0, critical_strain=0.01, weak_fraction=0.1, weak_factor=0.1,
                cov_stiffness=0.1, cov_damping=0.1, cov_strength=0.1)


# -- helpers -----------------------------------------------------------------------------

def bare_scene(sheet, integrator, *, alpha=0.0, dt_factor=0.1, velocity=1e-9):
    """Scene of the bare lattice: no contact, no lips; dt = dt_factor * T_crit."""
    scene = build_scene(CFG, sheet, velocity)
    scene.contact_enabled = False
    scene.lips_enabled = False
    scene.integrator = integrator
    scene.alpha = alpha
    scene.dt_s = dt_factor * scene.t_crit_s
    scene.n_snapshots = 0
    return scene


def regular_sheet(n_cols, n_rows, h=1.0):
    """Undamped, unbreakable, exactly equilateral regular sheet (k from eq. 3, "paper")."""
    L, W = n_cols * h * S3 / 2.0, n_rows * h
    lat = triangular_lattice(L, W, h)
    e = lat.n_elements
    mass = voronoi_masses(lat.positions_m, L, W, RHO, 1.0)
    return Sheet(lat.positions_m, mass, lat.role, lat.elements,
                 np.full(e, regular_stiffness(E_CONFIG, "paper", 1.0)), np.zeros(e),
                 element_lengths(lat.positions_m, lat.elements), np.full(e, np.inf),
                 np.zeros(e, bool), L, W, h)


@pytest.fixture(scope="module")
def vib_sheet():
    """Small sampled sheet (perturbed, random k) made undamped and unbreakable."""
    sheet = build_sheet(length_m=8.0, width_m=6.0, spacing_m=1.0, perturbation=0.2, rng=7,
                        **MATERIAL)
    sheet.dl_lim_m[:] = np.inf
    assert np.all(sheet.c_N_s_m == 0.0)
    return sheet


def random_displacement(sheet, amplitude, seed=3):
    """Random nodal displacement of the given amplitude (m); pushed nodes stay put."""
    rng = np.random.default_rng(seed)
    u = amplitude * rng.uniform(-1.0, 1.0, (sheet.n_nodes, 2))
    u[sheet.role == ROLE_PUSHED] = 0.0
    return u


def mechanical_energy(history):
    return (history["kinetic_energy_J"] + history["strain_energy_J"]).to_numpy()


def dense_stiffness(sheet):
    """Linear stiffness sum k u u^T at the reference positions, dense (2N x 2N)."""
    pos, el, k = sheet.positions_m, sheet.elements, sheet.k_N_m
    d = pos[el[:, 1]] - pos[el[:, 0]]
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    n2 = 2 * sheet.n_nodes
    K = np.zeros((n2, n2))
    for e, (i, j) in enumerate(el):
        b = k[e] * np.outer(u[e], u[e])
        for p, q, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            K[2 * p:2 * p + 2, 2 * q:2 * q + 2] += s * b
    return K


def modal_hht_energy(sheet, u0, dt, alpha, n_steps):
    """KE + SE of the linearised lattice (pushed nodes fixed) integrated mode by mode with the
    HHT-alpha recurrence, from displacement u0 at rest: an independent reference."""
    free = np.repeat(sheet.role != ROLE_PUSHED, 2)
    K = dense_stiffness(sheet)[np.ix_(free, free)]
    m = np.repeat(sheet.mass_kg, 2)[free]
    w2, phi = sla.eigh(K, np.diag(m))
    q = phi.T @ (m * u0.reshape(-1)[free])  # M-orthonormal modes
    qd = np.zeros_like(q)
    qdd = -w2 * q
    beta, gamma = 0.25 * (1 + alpha) ** 2, 0.5 + alpha
    energy = np.empty(n_steps + 1)
    energy[0] = 0.5 * np.sum(qd * qd + w2 * q * q)
    for n in range(1, n_steps + 1):
        qt = q + dt * qd + dt * dt * (0.5 - beta) * qdd
        qdt = qd + dt * (1 - gamma) * qdd
        a1 = (-(1 - alpha) * w2 * qt - alpha * w2 * q) / (1 + (1 - alpha) * beta * dt * dt * w2)
        q = qt + beta * dt * dt * a1
        qd = qdt + gamma * dt * a1
        qdd = a1
        energy[n] = 0.5 * np.sum(qd * qd + w2 * q * q)
    return energy, np.sqrt(w2.max())


# -- P-wave ------------------------------------------------------------------------------

@pytest.mark.parametrize("integrator", ["hht", "explicit"])
def test_p_wave_front_speed(integrator):
    """Left edge of a regular lattice pushed at v (free vibration, no damping/breaking):
    the time at which the centre-line velocity reaches v/2 at x ~ 15 m and x ~ 50 m gives a
    front speed within 5 % of sqrt(C11 / rho), C11 = 3 sqrt(3) k / 4 (measured -0.8 %; the
    half-level of a dispersive lattice front lags slightly). The sheet is 40 m wide so that
    the free lateral faces do not reach the centre line in time (20 m wide: -2.3 %)."""
    sheet = regular_sheet(n_cols=70, n_rows=40)
    v = 0.1
    scene = bare_scene(sheet, integrator, velocity=v)
    k = sheet.k_N_m[0]
    c = math.sqrt(3 * S3 * k / 4 / RHO)
    assert c == pytest.approx(math.sqrt(E_CONFIG / RHO), rel=1e-12)  # "paper": C11 = E
    x = sheet.positions_m
    stations = [int(np.argmin(np.hypot(x[:, 0] - s, x[:, 1] - sheet.width_m / 2)))
                for s in (15.0, 50.0)]
    n = 2 * int(math.ceil((x[stations[1], 0] + 6.0) / c / scene.dt_s / 2))
    scene.n_snapshots = n // 2 + 1  # every second step
    res = simulate(scene, n_steps=n)
    snap = res.snapshots[~res.snapshots["is_peak"]]
    times = np.sort(snap["time_s"].unique())
    assert np.allclose(np.diff(times), 2 * scene.dt_s)
    crossing = []
    for node in stations:
        xs = snap.loc[snap["node"] == node].sort_values("time_s")["x_m"].to_numpy()
        vel = np.diff(xs) / np.diff(times)
        tm = 0.5 * (times[1:] + times[:-1])
        j = int(np.argmax(vel > 0.5 * v))
        assert j > 0 and vel[j] > 0.5 * v, "the front did not reach the station"
        crossing.append(tm[j - 1] + (0.5 * v - vel[j - 1]) / (vel[j] - vel[j - 1])
                        * (tm[j] - tm[j - 1]))
    speed = (x[stations[1], 0] - x[stations[0], 0]) / (crossing[1] - crossing[0])
    assert speed == pytest.approx(c, rel=0.05)


# -- energy conservation and HHT dissipation -----------------------------------------------

# alpha = 0, 10,000 steps from a random displacement of 1e-5 h:
#   hht-newton: measured drift 9e-8. Bound 1e-6: the nonlinear trapezoidal rule's energy
#     error is bounded (no drift) and of the order of the geometric nonlinearity (1e-5 h
#     amplitude -> 1e-7), plus the Newton tolerance.
#   hht (one solve): measured 2.0e-6, growing with the number of steps (1.2e-6 at 5,000,
#     4.4e-6 at 20,000) and proportional to the amplitude (2e-7 at 1e-6 h, 2e-5 at 1e-4 h):
#     the frozen-direction linearisation commits an error of relative order eps = 1e-5
#     per step that accumulates. Bound: eps = 1e-5 over 10,000 steps.
DRIFT_BOUND = {"hht-newton": 1e-6, "hht": 1e-5}


@pytest.mark.parametrize("integrator", ["hht-newton", "hht"])
def test_undamped_vibration_conserves_energy(vib_sheet, integrator):
    u0 = random_displacement(vib_sheet, 1e-5 * vib_sheet.spacing_m)
    scene = bare_scene(vib_sheet, integrator, alpha=0.0)
    scene.record_every = 1
    res = simulate(scene, x0=vib_sheet.positions_m + u0, v0=np.zeros_like(u0), n_steps=10_000)
    energy = mechanical_energy(res.history)
    assert len(energy) == 10_001
    drift = np.max(np.abs(energy / energy[0] - 1.0))
    assert drift < DRIFT_BOUND[integrator], f"relative energy drift {drift:.3e}"
    # the pushed nodes were kept fixed: no external work
    assert np.max(np.abs(res.history["external_work_J"])) <= 1e-12 * energy[0]


@pytest.mark.parametrize("integrator", ["hht-newton", "hht"])
def test_hht_alpha_energy_follows_the_modal_recurrence(vib_sheet, integrator):
    """alpha = 0.1: KE + SE at every step equals that of the HHT-alpha recurrence applied to
    each eigenmode of the linearised lattice, within 2e-5 E0 (measured 4e-6: the geometric
    nonlinearity of a 1e-5 h amplitude).

    The mechanical energy decreases: the envelope (maximum over windows of
    1,000 steps, several periods of the slowest mode) falls strictly from window to window.
    KE + SE is *not* monotone step by step for HHT-alpha: the recurrence itself (the
    reference, no package code) raises it on single steps by up to ~2e-4 E0 here, the same
    as the package; the monotone quantity is the envelope.
    """
    n, alpha = 10_000, 0.1
    u0 = random_displacement(vib_sheet, 1e-5 * vib_sheet.spacing_m)
    scene = bare_scene(vib_sheet, integrator, alpha=alpha)
    scene.record_every = 1
    res = simulate(scene, x0=vib_sheet.positions_m + u0, v0=np.zeros_like(u0), n_steps=n)
    energy = mechanical_energy(res.history)
    ref, omega_max = modal_hht_energy(vib_sheet, u0, scene.dt_s, alpha, n)
    assert omega_max * scene.dt_s < 0.5  # the regime of the test: dt = T_crit / 10
    assert energy[0] == pytest.approx(ref[0], rel=1e-4)
    assert np.max(np.abs(energy - ref)) <= 2e-5 * ref[0]
    windows = energy[1:].reshape(10, 1000)
    env = windows.max(axis=1)
    assert np.all(np.diff(env) < 0.0), f"energy envelope not decreasing: {env / ref[0]}"
    assert np.all(np.diff(windows.mean(axis=1)) < 0.0)
    assert energy[-1] < 0.9 * energy[0]  # 27 % dissipated here (reference: the same)
    # the step-wise increases are the scheme's, not the package's
    ref_rise = np.max(np.diff(ref))
    assert ref_rise > 0.0
    assert np.max(np.diff(energy)) <= ref_rise + 1e-4 * ref[0]
    # the residual books it: negative, equal to the energy lost
    resid = res.history["energy_residual_J"].to_numpy()
    assert resid[-1] == pytest.approx(energy[-1] - energy[0], rel=1e-9)
    assert res.summary["energy_residual_J"] == pytest.approx(resid[-1], rel=1e-12)


# -- order of accuracy -------------------------------------------------------------------

def oscillator_sheet(k=1.0e6, m=100.0, l0=1.0, angle=0.3):
    """Two nodes, one element: node 0 pushed (held fixed here), node 1 free."""
    d = np.array([math.cos(angle), math.sin(angle)])
    pos = np.array([[0.0, 0.0], l0 * d])
    return Sheet(pos, np.array([m, m]), np.array([ROLE_PUSHED, ROLE_FREE]),
                 np.array([[0, 1]]), [k], [0.0], [l0], [np.inf], [False], l0, 1.0, l0), d


def oscillator_error(integrator, steps_per_period, alpha=0.0, periods=5, u0=1e-3):
    """Max error of the free node's axial displacement against u0 cos(omega t), sampled at
    20 points over 5 periods, relative to u0 (the motion stays along the element, so the
    spring is exactly linear)."""
    k, m = 1.0e6, 100.0
    sheet, d = oscillator_sheet(k, m)
    omega = math.sqrt(k / m)
    scene = bare_scene(sheet, integrator, alpha=alpha)
    scene.dt_s = 2 * math.pi / omega / steps_per_period
    n = steps_per_period * periods
    scene.n_snapshots = 4 * periods + 1
    scene.record_every = n
    x0 = sheet.positions_m.copy()
    x0[1] += u0 * d
    res = simulate(scene, x0=x0, v0=np.zeros((2, 2)), n_steps=n)
    snap = res.snapshots[(~res.snapshots["is_peak"]) & (res.snapshots["node"] == 1)]
    assert len(snap) == 4 * periods + 1
    t = snap["time_s"].to_numpy()
    u = (snap[["x_m", "y_m"]].to_numpy() - sheet.positions_m[1]) @ d
    return np.max(np.abs(u - u0 * np.cos(omega * t))) / u0


@pytest.mark.parametrize("integrator,alpha", [("hht", 0.0), ("hht-newton", 0.0),
                                              ("explicit", 0.0), ("hht", 0.1)])
def test_second_order_convergence(integrator, alpha):
    """Halving dt divides the error by 4 (3.5-4.5), omega dt = 2 pi / 32 .. 2 pi / 128."""
    errors = [oscillator_error(integrator, n, alpha) for n in (32, 64, 128)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    for r in ratios:
        assert 3.5 <= r <= 4.5, f"error ratios {ratios}, errors {errors}"
    assert errors[-1] < 1e-2


# -- explicit vs implicit, stability limit -----------------------------------------------

def smooth_displacement(sheet, amplitude):
    x, y = sheet.positions_m.T
    L, W = sheet.length_m, sheet.width_m
    u = np.zeros((sheet.n_nodes, 2))
    u[:, 0] = amplitude * np.sin(0.5 * np.pi * x / L)
    u[:, 1] = amplitude * np.sin(np.pi * x / L) * np.cos(np.pi * y / W)
    u[sheet.role == ROLE_PUSHED] = 0.0
    return u


def trajectory(sheet, u0, integrator, dt_factor, t_end_steps_at_0p1=300):
    """Displacements (11, N, 2) at 11 common times over 300 steps of T_crit / 10."""
    scene = bare_scene(sheet, integrator, alpha=0.0, dt_factor=dt_factor)
    n = int(round(t_end_steps_at_0p1 * 0.1 / dt_factor))
    scene.n_snapshots = 11
    scene.record_every = n
    res = simulate(scene, x0=sheet.positions_m + u0, v0=np.zeros_like(u0), n_steps=n)
    snap = res.snapshots[~res.snapshots["is_peak"]].sort_values(["snapshot", "node"])
    return (snap[["x_m", "y_m"]].to_numpy().reshape(11, sheet.n_nodes, 2) - sheet.positions_m,
            np.sort(snap["time_s"].unique()))


def test_explicit_agrees_with_hht_at_small_dt(vib_sheet):
    """Both schemes are second order: their difference shrinks by ~4 when dt is halved and
    is below 0.5 % of the displacement amplitude at dt = T_crit / 40 (measured 0.1 %)."""
    u0 = smooth_displacement(vib_sheet, 1e-5)
    diffs = []
    for dtf in (0.05, 0.025):
        a, ta = trajectory(vib_sheet, u0, "explicit", dtf)
        b, tb = trajectory(vib_sheet, u0, "hht", dtf)
        np.testing.assert_allclose(ta, tb, rtol=1e-12)
        diffs.append(np.abs(a - b).max() / np.abs(u0).max())
        assert np.abs(a).max() > 0.2 * np.abs(u0).max()  # it did move
    assert diffs[1] < 5e-3, diffs
    assert 3.5 <= diffs[0] / diffs[1] <= 4.5, diffs


def test_stable_time_step_is_two_over_omega_max(vib_sheet):
    """Undamped: dt_limit = 2 / omega_max of K x = omega^2 M x (all nodes, dense solve)."""
    K = dense_stiffness(vib_sheet)
    m = np.repeat(vib_sheet.mass_kg, 2)
    omega_max = math.sqrt(sla.eigh(K, np.diag(m), eigvals_only=True).max())
    dt = stable_time_step(vib_sheet.positions_m, vib_sheet.mass_kg, vib_sheet.elements,
                          vib_sheet.k_N_m, vib_sheet.c_N_s_m)
    assert dt == pytest.approx(2.0 / omega_max, rel=1e-9)


def test_explicit_refuses_unstable_dt_and_runs_below(vib_sheet):
    """1.1 x the limit is refused with a clear message; 0.9 x runs 5,000 steps bounded:
    from rest, velocity Verlet on a linear system keeps KE + SE <= E0 (each mode's
    measured energy oscillates between (1 - omega^2 dt^2 / 4) E0 and E0)."""
    limit = stable_time_step(vib_sheet.positions_m, vib_sheet.mass_kg, vib_sheet.elements,
                             vib_sheet.k_N_m, vib_sheet.c_N_s_m)
    u0 = random_displacement(vib_sheet, 1e-5)
    scene = bare_scene(vib_sheet, "explicit")
    scene.dt_s = 1.1 * limit
    with pytest.raises(UnstableTimeStep, match="exceeds the stability limit") as info:
        simulate(scene, x0=vib_sheet.positions_m + u0, v0=np.zeros_like(u0), n_steps=10)
    msg = str(info.value)
    assert f"{limit:.4e}" in msg and "dt_factor" in msg
    scene = bare_scene(vib_sheet, "explicit")
    scene.dt_s = 0.9 * limit
    scene.record_every = 1
    res = simulate(scene, x0=vib_sheet.positions_m + u0, v0=np.zeros_like(u0), n_steps=5000)
    assert res.status == "ok"
    energy = mechanical_energy(res.history)
    assert np.all(np.isfinite(energy))
    assert energy.max() <= energy[0] * (1.0 + 1e-4)  # 1e-4: geometric nonlinearity
    assert energy[-1000:].max() <= energy[0] * (1.0 + 1e-4)
