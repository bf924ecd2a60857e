"""The spring-mounted structure (``structure.mount: spring``, :mod:`icelattice.contact.mount`).

Checks, in the explicit scheme and the one-solve HHT (hht-newton is refused with a spring
mount), each against an analytic value or an independent computation:

- the structure alone (no contact) in free vibration: frequency sqrt(K/M)/2pi and the
  logarithmic decrement 2 pi zeta / sqrt(1 - zeta^2);
- a free, stiff block striking a light spring-mounted structure: x-momentum of block +
  structure changes by the spring's impulse only (every step), the energy books close,
  maximum compression v sqrt(m/k), the block rebounds at v;
- a slow push: structure displacement = contact force / stiffness;
- a very stiff mount gives the rigid wall's peak force and force history within the
  trade-off study's noise;
- energy residual at alpha = 0 within 1 % of the work with the structure moving, contact
  nodes on the moving surface to 1e-9 m;
- a rigid scene takes none of the new code path (invariants of the rigid path).
Tolerances are derived where they are used.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from icelattice.config import ConfigError, resolve_config
from icelattice.contact import structure as cs
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.sheet import ROLE_FACE, ROLE_FREE, ROLE_PUSHED
from icelattice.simulate import HISTORY_COLUMNS, simulate
from icelattice.tradeoff.metrics import force_errors

INTEGRATORS = ["explicit", "hht"]
STRUCT_COLS = ["structure_displacement_m", "structure_velocity_m_s", "structure_kinetic_J",
               "structure_spring_J", "structure_damping_dissipated_J"]


def config(integrator, *, mount=None, alpha=0.0, length=6.0, width=4.0, elastic=True,
           mu=0.0, end_time=1.0, gap=0.0, motion="edge", record_every=1, extra=None):
    cfg = {
        "sheet": {"length_m": length, "width_m": width, "perturbation": 0.0},
        "contact": {"mu_structure": mu},
        "loading": {"end_time_s": end_time, "gap_m": gap, "initial_motion": motion},
        "solver": {"integrator": integrator, "alpha": alpha, "record_every": record_every,
                   "n_snapshots": 0},
    }
    if elastic:
        cfg["material"] = {"critical_strain": 1.0, "weak_fraction": 0.0, "damping_ratio": 0.0,
                           "cov_stiffness": 0.0, "cov_damping": 0.0, "cov_strength": 0.0}
    if mount is not None:
        m, k, z = mount
        cfg["structure"] = {"mount": "spring", "mass_kg": m, "stiffness_N_m": k,
                            "damping_ratio": z}
    for key, value in (extra or {}).items():
        sec, name = key.split(".")
        cfg.setdefault(sec, {})[name] = value
    return resolve_config(cfg)


def scene(cfg, v, seed=1, **replace):
    sc = build_scene(cfg, sample_sheet(cfg, seed), v)
    return dataclasses.replace(sc, **replace) if replace else sc


# -- the structure alone -------------------------------------------------------------------
def _crossings(t, u):
    """Times of the upward zero crossings of u(t), linearly interpolated."""
    k = np.flatnonzero((u[:-1] < 0.0) & (u[1:] >= 0.0))
    return t[k] - u[k] * (t[k + 1] - t[k]) / (u[k + 1] - u[k])


def _peaks(u):
    """Values of the local maxima of u, refined by a parabola through the 3 samples."""
    k = np.flatnonzero((u[1:-1] > u[:-2]) & (u[1:-1] >= u[2:])) + 1
    a, b, c = u[k - 1], u[k], u[k + 1]
    return b - 0.125 * (c - a) ** 2 / (a - 2 * b + c)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_free_vibration_frequency_and_logarithmic_decrement(integrator, zeta):
    M, K = 2.0e4, 2.0e6  # f = 1.59 Hz: about 650 steps a period at dt = T_crit/10
    cfg = config(integrator, mount=(M, K, zeta), end_time=4.0)
    sc = scene(cfg, 0.0, contact_enabled=False)  # the sheet at rest, nothing touches
    u0 = 0.01
    r = simulate(sc, mount0=(u0, 0.0))
    assert r.status == "ok"
    h = r.history
    t, u = h["time_s"].to_numpy(), h["structure_displacement_m"].to_numpy()
    omega = math.sqrt(K / M)
    wd = omega * math.sqrt(1.0 - zeta ** 2)
    period = np.diff(_crossings(t, u)).mean()
    # period error of both schemes ~ (omega dt)^2 / 12-24 = 4e-6 relative (omega dt = 0.0096);
    # the linear interpolation of a crossing errs by ~ (omega dt)^2 / 8 x dt (absolute, s):
    # 1e-5 relative: 1e-4 is a margin of 10x over both. The explicit scheme's dashpot sees
    # the half-step velocity (as the lattice's): a lag of dt/2 that shifts the damped
    # frequency by ~ zeta omega dt / 2 (2.4e-4 at zeta = 0.05): allowed zeta omega dt more
    lag = zeta * omega * sc.dt_s if integrator == "explicit" else 0.0
    assert period == pytest.approx(2 * math.pi / wd, rel=1e-4 + lag)
    p = _peaks(u)
    assert p.size > 4
    # Verlet's energy and amplitude oscillate by (omega dt)^2 / 4 relative about the exact
    # ones (its shadow energy), the trapezoidal rule conserves them; the peaks' parabola
    # errs by less: (omega dt)^2 = 9e-5 bounds both schemes with a margin of 4
    od2 = (omega * sc.dt_s) ** 2
    if zeta == 0.0:
        np.testing.assert_allclose(p, u0, rtol=od2)
        e = (h["structure_kinetic_J"] + h["structure_spring_J"]).to_numpy()
        np.testing.assert_allclose(e, 0.5 * K * u0 ** 2, rtol=od2)
    else:
        delta = np.log(p[:-1] / p[1:]).mean()
        expected = 2 * math.pi * zeta / math.sqrt(1.0 - zeta ** 2)
        # the dashpot at the midpoint / trapezoid velocity: damping error O((omega dt)^2)
        # = 4e-5 relative; the peaks' parabola: 5e-6 relative each: 1e-3 is a margin
        assert delta == pytest.approx(expected, rel=1e-3)
        # the damping book takes what the oscillator lost
        e = (h["structure_kinetic_J"] + h["structure_spring_J"]
             + h["structure_damping_dissipated_J"]).to_numpy()
        # (explicit: the dashpot's work at the half-step velocity, lagged dt/2 as the force
        # is: O(zeta omega dt) of the energy, measured 9.4e-5 against zeta omega dt = 4.8e-4)
        np.testing.assert_allclose(e, 0.5 * K * u0 ** 2, rtol=od2 + lag)
    # the lattice did not move and the books close (to the same shadow-energy oscillation)
    assert np.abs(h["energy_residual_J"]).max() < (od2 + lag) * 0.5 * K * u0 ** 2


# -- a block striking the structure ---------------------------------------------------------
class Watch:
    """Observer: x-momentum of block + structure against the spring's impulse, and the worst
    contact node's distance from the moving structure surface."""

    def __init__(self, sc, mass):
        self.mass = mass
        self.p0 = sc.structure.segments_m[0, 0].copy()
        self.n = sc.structure.normals[0].copy()
        self.k = sc.mount_stiffness_N_m
        self.dt = sc.dt_s
        self.impulse = 0.0
        self.u_old = 0.0
        self.mom = []
        self.block = []
        self.worst_gap = 0.0
        self.u = []

    def __call__(self, step, s, model):
        q = model.mount.q
        u = float(q[0])
        # both schemes advance the momentum by the trapezoid of the spring force over a step
        # (Verlet: the two half kicks; HHT at alpha = 0, gamma = 1/2: the same)
        self.impulse += -0.5 * self.k * (self.u_old + u) * self.dt
        self.u_old = u
        pb = float(self.mass @ s.v[:, 0])
        self.block.append(pb)
        p = pb + model.mount.mass_kg * float(q[1])
        self.mom.append(p - self.impulse)
        self.u.append(u)
        on = model.cstate != cs.FREE
        if on.any():
            g = (s.x[on] - (self.p0 + np.array([u, 0.0]))) @ self.n
            self.worst_gap = max(self.worst_gap, float(np.abs(g).max()))


#: the CG tolerance the HHT comparisons below derive their round-off bounds from (tighter than
#: the default 1e-6, whose error, below the time step's, is not below these bounds)
CG_TOL = 1e-8


def striking_scene(integrator, M, K, v, end_time):
    cfg = config(integrator, mount=(M, K, 0.0), gap=0.05, motion="sheet", end_time=end_time,
                 extra={"solver.cg_tol": CG_TOL})
    sc = scene(cfg, v)
    role = sc.sheet.role.copy()
    role[role == ROLE_PUSHED] = ROLE_FREE  # a free block: nothing pushes it
    return dataclasses.replace(sc, sheet=dataclasses.replace(sc.sheet, role=role))


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_block_striking_the_structure_momentum_energy_and_compression(integrator):
    v = 0.5
    K = 1.0e4  # the mount: ~1000x softer than the block (elements 1e7 N/m), so the
    # block moves as one mass on the mount's time scale (quarter period ~2.3 s)
    sc0 = striking_scene(integrator, 1.0, K, v, 0.1)
    m = float(sc0.sheet.mass_kg.sum())
    M = 1e-3 * m  # a light structure: the catch of the face loses ~ M v^2 / 2
    t_quarter = 0.5 * math.pi * math.sqrt(m / K)
    sc = striking_scene(integrator, M, K, v, 2.0 * t_quarter + 0.5)
    w = Watch(sc, sc.sheet.mass_kg)
    r = simulate(sc, observer=w)
    assert r.status == "ok", r.error
    h = r.history
    p0 = m * v
    mom = np.asarray(w.mom)
    # momentum: the catches are exact impulse exchanges, the lattice forces internal; what is
    # left is the linear solve (HHT: cg_tol 1e-8 of a force ~ K u ~ 1e4 N, times ~5000 steps
    # of dt 1e-3 s: 5e-7 N s) and round-off (eps p per step: 5000 x 2e-16 x 1e4 ~ 1e-8)
    np.testing.assert_allclose(mom, p0, rtol=1e-9, atol=1e-6)
    # maximum compression: the block and the structure move together with m v / (m + M) after
    # the catch, then u_max = v m / sqrt((m + M) K) = v sqrt(m/K) (1 - M/(2m) + ...): 5e-4
    # below; the block's own compression under K u (F / k_block ~ 1e-4 of u) and the waves of
    # the catch add to it at the 1e-3 level: 3e-3 is the tolerance
    u_max = h["structure_displacement_m"].max()
    assert u_max == pytest.approx(v * math.sqrt(m / K), rel=3e-3)
    # the nodes in contact stay on the moving structure (round-off ~ eps |x| per step)
    assert w.worst_gap < 1e-9
    # it rebounds: at the end the block has left with about its initial speed (the catch
    # lost ~ M/m = 1e-3 of the energy; the separation at u = 0 leaves a little in waves)
    last = h.iloc[-1]
    assert last["n_contacts"] == 0
    # the block's rebound speed: -v less the ~M/m of the energy the catches and the
    # structure's ringing took: 5e-3 relative
    v_end = w.block[-1] / m
    assert v_end == pytest.approx(-v, rel=5e-3)
    # the first catch: the face nodes (m_f, at v: the lattice is at rest length before the
    # touch) and the structure end with one normal velocity, whatever the order the nodes
    # are caught in: the loss is that of one perfectly inelastic impact, m_f M v^2/(2(m_f+M))
    # (velocity round-off before the touch ~1e-14 m/s, see test_impact.py: 1e-9 relative)
    first = h.index[h["n_contacts"] > 0][0]
    m_f = float(sc.sheet.mass_kg[sc.sheet.role == ROLE_FACE].sum())
    assert h.loc[first, "n_contacts"] == int((sc.sheet.role == ROLE_FACE).sum())
    assert h.loc[first, "impact_dissipated_J"] == pytest.approx(
        0.5 * m_f * M / (m_f + M) * v * v, rel=1e-9)
    # energy: books close at alpha = 0 within 1 % of the energy put in (the initial kinetic
    # energy). Measured 1.2e-3, all of it at the first catch: the face nodes put back onto
    # the structure (by up to v dt, as on the rigid wall) strain their elements by that much,
    # k (v dt)^2 / 2 per node, an energy the put-back makes and no book holds
    e_in = 0.5 * m * v * v
    assert np.abs(h["energy_residual_J"]).max() < 0.01 * e_in


# -- a slow push ----------------------------------------------------------------------------
@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_slow_push_structure_displacement_is_force_over_stiffness(integrator):
    M, K, zeta = 1.0e3, 1.0e7, 0.7  # omega = 100 rad/s, heavily damped: no ringing
    v = 0.01
    cfg = config(integrator, mount=(M, K, zeta), end_time=2.0, record_every=10)
    r = simulate(scene(cfg, v))
    assert r.status == "ok", r.error
    h = r.history
    late = h[h["time_s"] > 1.0]
    f = late["force_normal_N"].to_numpy()
    u = late["structure_displacement_m"].to_numpy()
    assert f.min() > 0.0 and u.min() > 0.0
    # quasi-static: K u = F - C w - M A; for a force growing ~ linearly since contact, w ~
    # u / t, so (C w)/(K u) ~ 2 zeta / (omega t) = 0.014 at t = 1 s and M A ~ 0: the relative
    # difference stays below 2 x 2 zeta / (omega t) at every t > 1 s
    t = late["time_s"].to_numpy()
    bound = 2.0 * 2.0 * zeta / (math.sqrt(K / M) * t)
    rel = np.abs(K * u - f) / f
    assert (rel < bound).all(), float((rel / bound).max())


# -- a very stiff mount is the rigid wall ---------------------------------------------------
@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_stiff_mount_converges_to_the_rigid_wall_as_1_over_k(integrator):
    """Elastic sheet (nothing breaks: no chaos), pushed at 0.5 m/s: the structure and the
    sheet are springs in series, so the force differs from the rigid wall's by ~ k_sheet / K
    (k_sheet the secant stiffness of the pushed sheet, F_peak / edge displacement at the
    peak, ~5e6 N/m here): the difference falls as 1/K and stays below 10 k_sheet / K (the
    dynamic push, with waves, is not a static spring: measured 2-4 k_sheet / K)."""
    common = dict(length=12.0, width=8.0, elastic=True, end_time=0.6, mu=0.02, alpha=0.1)
    rigid = simulate(scene(config(integrator, **common), 0.5))
    step = float(rigid.history["time_s"].diff().median())
    k_sheet = rigid.summary["peak_force_N"] / (0.5 * rigid.summary["time_of_peak_s"])
    errs = []
    for K in (1.0e10, 1.0e11):  # M = 1e5 kg: omega dt <= 1 < 2, explicit-stable
        r = simulate(scene(config(integrator, mount=(1.0e5, K, 0.0), **common), 0.5))
        assert r.status == "ok"
        _, l2s = force_errors(r.history, rigid.history, step, smoothing_s=0.05)
        peak = abs(r.summary["peak_force_N"] / rigid.summary["peak_force_N"] - 1.0)
        assert l2s < 10 * k_sheet / K and peak < 10 * k_sheet / K
        errs.append(l2s)
    assert 5.0 < errs[0] / errs[1] < 20.0  # ~1/K (measured 10)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_stiff_mount_gives_the_rigid_results_within_the_noise(integrator):
    """A breaking 12 m x 8 m sheet at 0.5 m/s: rigid wall against a mount ~1e4 x stiffer
    than the sheet (K = 1e11 N/m, M = 1e5 kg). Which element breaks first changes with any
    setting, so the histories differ by the model's noise, not by the mount. Peak force: the
    trade-off study's 4 % (README, "Speed against accuracy": the peak force moves by 1-4 %
    with any change of setting once elements break). Smoothed (0.05 s) force history: the
    trade-off study's 4-8 % is of the paper's 70 m sheet; this small sheet's noise is
    larger, so it is measured here as the trade-off study measures it, by a change of
    setting that means nothing physically (dt 1 % smaller: 13-14 % on this sheet), and the
    stiff mount must stay within 1.25 x that."""
    common = dict(length=12.0, width=8.0, elastic=False, end_time=0.8, mu=0.02, alpha=0.1)
    rigid = simulate(scene(config(integrator, **common), 0.5))
    rigid_dt = simulate(scene(config(integrator, **common, extra={"solver.dt_factor": 0.099}),
                              0.5))
    stiff = simulate(scene(config(integrator, mount=(1.0e5, 1.0e11, 0.0), **common), 0.5))
    assert rigid.status == stiff.status == rigid_dt.status == "ok"
    assert rigid.summary["n_broken"] > 0
    assert stiff.summary["peak_force_N"] == pytest.approx(rigid.summary["peak_force_N"], rel=0.04)
    step = float(rigid.history["time_s"].diff().median())
    _, noise = force_errors(rigid_dt.history, rigid.history, step, smoothing_s=0.05)
    _, l2s = force_errors(stiff.history, rigid.history, step, smoothing_s=0.05)
    assert l2s < 1.25 * noise
    assert stiff.summary["structure_displacement_max_m"] < 1e-4  # F / K ~ 1e6 / 1e11


# -- energy with the structure moving, contact on the moving surface -------------------------
@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_energy_residual_at_alpha_0_with_the_structure_moving(integrator):
    """The pushed sheet (elastic, mu = 0.02) drives a soft mount far: the structure moves a
    good part of the edge's displacement and rings; the structure's terms are in the books."""
    M, K = 2.0e4, 2.0e6
    cfg = config(integrator, mount=(M, K, 0.02), mu=0.02, end_time=1.5, gap=0.1)
    sc = scene(cfg, 0.5)
    w = Watch(sc, sc.sheet.mass_kg)
    r = simulate(sc, observer=w)
    assert r.status == "ok", r.error
    h = r.history
    assert h["structure_displacement_m"].max() > 0.2  # the structure really moves
    assert h["structure_kinetic_J"].max() > 0.0
    assert h["structure_damping_dissipated_J"].iloc[-1] > 0.0
    assert w.worst_gap < 1e-9  # contact nodes on the moving surface (round-off ~1e-12 m)
    put_in = float((h["external_work_J"] + h["initial_energy_J"]).abs().max())
    # DESIGN.md's criterion for alpha = 0
    assert np.abs(h["energy_residual_J"]).max() < 0.01 * put_in
    # the summary sees the motion
    s = r.summary
    assert s["structure_displacement_max_m"] == pytest.approx(
        h["structure_displacement_m"].abs().max(), rel=0.05)
    assert s["structure_velocity_ratio"] == pytest.approx(s["structure_velocity_max_m_s"] / 0.5)
    assert math.isfinite(s["structure_frequency_Hz"]) and math.isfinite(s["force_frequency_Hz"])


# -- a rigid scene takes none of it ---------------------------------------------------------
@pytest.mark.parametrize("integrator", INTEGRATORS + ["hht-newton"])
def test_rigid_scene_runs_the_rigid_path(integrator):
    """Rigid: no mount state, the structure never moves (its segments are the scene's, the
    same array), the structure columns are exact zeros, the structure frequency NaN: the
    rigid path's invariants. (Bit-identity with main's histories was checked by hand on the
    smoke scene at every commit of the branch; see docs/model.md.)"""
    cfg = config(integrator, length=6.0, width=4.0, elastic=False, end_time=0.3, mu=0.02)
    sc = scene(cfg, 0.5)
    seen = []

    def obs(step, s, model):
        seen.append(model.mount is None and model.segments is sc.structure.segments_m)

    r = simulate(sc, observer=obs)
    assert all(seen) and seen
    h = r.history
    assert list(h.columns) == HISTORY_COLUMNS
    assert (h[STRUCT_COLS].to_numpy() == 0.0).all()
    assert r.summary["structure_displacement_max_m"] == 0.0
    assert r.summary["structure_velocity_max_m_s"] == 0.0
    assert r.summary["structure_velocity_ratio"] == 0.0
    assert math.isnan(r.summary["structure_frequency_Hz"])


# -- bad input ------------------------------------------------------------------------------
SPRING = ["structure.mount=spring", "structure.mass_kg=1e4", "structure.stiffness_N_m=1e7",
          "structure.damping_ratio=0.02"]


@pytest.mark.parametrize("override, key, allowed", [
    ("structure.mass_kg=0", "structure.mass_kg", "(0, 1e+15]"),
    ("structure.mass_kg=-5", "structure.mass_kg", "(0, 1e+15]"),
    ("structure.stiffness_N_m=0", "structure.stiffness_N_m", "(0, 1e+18]"),
    ("structure.damping_ratio=1", "structure.damping_ratio", "[0, 1)"),
    ("structure.damping_ratio=-0.1", "structure.damping_ratio", "[0, 1)"),
])
def test_bad_mount_values_are_refused(override, key, allowed):
    with pytest.raises(ConfigError) as exc:
        resolve_config({}, SPRING + [override])
    msg = str(exc.value)
    assert f"'{key}'" in msg and allowed in msg


@pytest.mark.parametrize("missing", ["mass_kg", "stiffness_N_m", "damping_ratio"])
def test_spring_mount_needs_its_keys(missing):
    keep = [o for o in SPRING if missing not in o]
    with pytest.raises(ConfigError, match=f"'structure.{missing}' is required for "
                                          f"structure.mount 'spring'"):
        resolve_config({}, keep)


@pytest.mark.parametrize("key", ["mass_kg=1e4", "stiffness_N_m=1e7", "damping_ratio=0.1"])
def test_mount_keys_with_a_rigid_mount_are_refused(key):
    with pytest.raises(ConfigError, match="applies to structure.mount 'spring' only"):
        resolve_config({}, [f"structure.{key}"])


def test_spring_mount_with_hht_newton_is_refused():
    with pytest.raises(ConfigError, match="'hht-newton' is not available"):
        resolve_config({}, SPRING + ["solver.integrator=hht-newton"])


def test_explicit_refuses_a_mount_beyond_its_stability_limit():
    from icelattice.integrators.explicit import UnstableTimeStep

    cfg = config("explicit", mount=(1.0, 1.0e12, 0.0), end_time=0.01)
    with pytest.raises(UnstableTimeStep, match="spring-mounted structure"):
        simulate(scene(cfg, 0.5))


def test_dry_run_refuses_bad_mount_in_one_line(capsys, tmp_path):
    from icelattice.cli import main

    code = main(["run", "--dry-run", "--out", str(tmp_path / "r"), "--set",
                 "structure.mount=spring", "--set", "structure.mass_kg=1e4"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'structure.stiffness_N_m' is required" in err[0]
    assert not (tmp_path / "r").exists()


def test_force_history_plot_has_the_structure_panel(tmp_path):
    import matplotlib.pyplot as plt

    from icelattice import plotting

    cfg = config("explicit", mount=(2.0e4, 2.0e6, 0.02), end_time=0.3, gap=0.05)
    r = simulate(scene(cfg, 0.5))
    made = []
    orig = plotting._save

    def keep(fig, path):
        made.append([a.get_ylabel() for a in fig.axes])
        orig(fig, path)

    plotting._save = keep
    try:
        plotting.plot_force_history(r.history, tmp_path / "f.png", structure_motion=True)
        plotting.plot_force_history(r.history, tmp_path / "g.png")
    finally:
        plotting._save = orig
        plt.close("all")
    assert "displacement (mm)" in made[0] and "displacement (mm)" not in made[1]
    assert (tmp_path / "f.png").stat().st_size > 0


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("kind, extra", [
    ("inclined", {"structure.kind": "inclined", "structure.angle_deg": 30.0}),
    ("indenter", {"structure.kind": "indenter", "structure.width_m": 2.0}),
])
def test_other_structures_on_a_spring_with_friction(integrator, kind, extra):
    """An inclined wall (its friction has an x-component, whose reaction moves the structure
    and whose work is on the relative motion) and an indenter, mu = 0.3: the books close at
    alpha = 0 within 1 % of the work (measured 1e-4 .. 3e-4) and every contact node stays on
    the moving surface (round-off ~1e-14 m; 1e-9 as in test_impact.py)."""
    cfg = config(integrator, mount=(2.0e4, 2.0e6, 0.02), mu=0.3, end_time=1.5, gap=0.1,
                 extra=extra)
    sc = scene(cfg, 0.5)
    worst = [0.0]

    def obs(step, s, model):
        for i in np.flatnonzero(model.cstate != cs.FREE):
            g, _ = cs.gap_to_segments(s.x[i, 0], s.x[i, 1], model.segments, model.normals, 1.0)
            worst[0] = max(worst[0], abs(g))

    r = simulate(sc, observer=obs)
    assert r.status == "ok", r.error
    h = r.history
    assert h["n_contacts"].max() > 0 and h["structure_displacement_m"].max() > 0.1
    assert h["friction_dissipated_J"].iloc[-1] > 0.0
    assert worst[0] < 1e-9
    put_in = float((h["external_work_J"] + h["initial_energy_J"]).abs().max())
    assert np.abs(h["energy_residual_J"]).max() < 0.01 * put_in


def test_plot_run_draws_the_structure_where_it_was(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from icelattice import plotting
    from icelattice.run import run_realisation

    cfg = config("explicit", mount=(2.0e4, 2.0e6, 0.02), end_time=0.6, gap=0.05,
                 extra={"solver.n_snapshots": 3})
    sheet = sample_sheet(cfg, 1)
    run_realisation(cfg, sheet, 0.5, tmp_path / "run")
    drawn = []
    orig = plotting.draw_crack_pattern

    def spy(ax, pos, elements, broken, segs=None, **kw):
        drawn.append(None if segs is None else segs.copy())
        return orig(ax, pos, elements, broken, segs, **kw)

    monkeypatch.setattr(plotting, "draw_crack_pattern", spy)
    try:
        written = plotting.plot_run(tmp_path / "run", sheet, out_dir=tmp_path / "png")
    finally:
        plt.close("all")
    assert any(p.name == "force_history.png" for p in written)
    import pandas as pd
    h = pd.read_parquet(tmp_path / "run" / "history.parquet")
    x0 = plotting.structure_segments_for_sheet(cfg, sheet)[0, 0, 0]
    shifts = sorted(float(s[0, 0, 0] - x0) for s in drawn)
    assert shifts[0] == 0.0  # the snapshot at t = 0
    assert 0.0 < shifts[-1] <= h["structure_displacement_m"].max() + 1e-12  # later: moved


def _one_dof(integrator, M, K, C, dt, u0, n, alpha):
    """The structure's scheme written out for the oscillator alone (an independent
    recursion): velocity Verlet with the dashpot at the half-step velocity, or HHT-alpha
    with its Newmark updates. Returns u at steps 0..n."""
    u, w = u0, 0.0
    a = (-K * u - C * w) / M
    out = [u]
    beta, gamma = 0.25 * (1 + alpha) ** 2, 0.5 + alpha
    for _ in range(n):
        if integrator == "explicit":
            wh = w + 0.5 * dt * a
            u += dt * wh
            a = (-K * u - C * wh) / M
            w = wh + 0.5 * dt * a
        else:
            ut = u + dt * w + 0.5 * dt * dt * (1 - 2 * beta) * a
            wt = w + dt * (1 - gamma) * a
            s = M + (1 - alpha) * (beta * dt * dt * K + gamma * dt * C)
            a_new = ((1 - alpha) * (-K * ut - C * wt) + alpha * (-K * u - C * w)) / s
            u, w, a = ut + beta * dt * dt * a_new, wt + gamma * dt * a_new, a_new
        out.append(u)
    return np.array(out)


@pytest.mark.parametrize("integrator, alpha", [("explicit", 0.0), ("hht", 0.0), ("hht", 0.1),
                                                ("hht", 1.0 / 3.0)])
def test_free_vibration_is_the_schemes_own_recursion(integrator, alpha):
    """The structure alone follows its scheme's recursion, written out independently in the
    test, step by step (alpha > 0: the HHT weights of the structure's equation are the
    lattice's). Explicit: the same arithmetic, round-off only (~1e-16 x 4000 steps).
    HHT: A comes from the bordered CG; without contact the structure's row is decoupled
    from the lattice (at rest, right-hand side ~0) and its preconditioner 1/s_ss is its
    exact inverse, so CG at 1e-8 (``CG_TOL``) solves it in one iteration to round-off
    (measured 4e-16 of u0): 1e-12 for both. (At the default 1e-6 a few steps pass on the
    warm start alone, 0.999 iterations a step, which leaves 3e-10 of u0.)"""
    M, K, zeta = 2.0e4, 2.0e6, 0.05
    cfg = config(integrator, mount=(M, K, zeta), end_time=4.0, alpha=alpha,
                 extra={"solver.cg_tol": CG_TOL})
    sc = scene(cfg, 0.0, contact_enabled=False)
    u0 = 0.01
    h = simulate(sc, mount0=(u0, 0.0)).history
    C = 2 * zeta * math.sqrt(K * M)
    ref = _one_dof(integrator, M, K, C, sc.dt_s, u0, int(h["step"].iloc[-1]), alpha)
    got = h["structure_displacement_m"].to_numpy()
    np.testing.assert_allclose(got, ref[h["step"].to_numpy()], rtol=0, atol=1e-12 * u0)


def test_bordered_cg_solves_the_bordered_system():
    """:func:`icelattice.contact.mount.pcg_bordered` against a dense solve of the same
    system: the lattice's matrix S (random element blocks on a small sheet, masses on the
    diagonal), some nodes sticking and some slipping on an inclined structure (modes c),
    the structure's s_ss and b_s. Dense: the reduced system T^T S T y = T^T b (+ the
    structure's row), T the basis of the allowed motions (free components, and c for A).
    CG at tol 1e-13 on a well-conditioned SPD system: 1e-10 relative."""
    from icelattice.assembly import SystemMatrix
    from icelattice.constants import FULLY_FIXED, NORMAL_FIXED
    from icelattice.contact import mount as cm
    from icelattice.linsolve import _NO_BLOCKS, _NO_ORDER, _NO_PAIRS

    cfg = config("hht", length=4.0, width=3.0)
    sh = sample_sheet(cfg, 3)
    n, el = sh.n_nodes, sh.elements
    rng = np.random.default_rng(0)
    mat = SystemMatrix.for_sheet(n, el)
    d = sh.positions_m[el[:, 1]] - sh.positions_m[el[:, 0]]
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    w = rng.uniform(0.1, 1.0, el.shape[0]) * 50.0  # element blocks ~ a fraction of the masses
    blk = np.stack([u[:, 0] ** 2, u[:, 0] * u[:, 1], u[:, 1] ** 2], axis=1) * w[:, None]
    mat.off[:] = blk
    mat.diag[:, 0] = mat.diag[:, 2] = rng.uniform(80.0, 120.0, n)
    for q, (i, j) in enumerate(el):
        mat.diag[i] += blk[q]
        mat.diag[j] += blk[q]
    nrm = np.array([-math.cos(0.3), math.sin(0.3)])  # an inclined structure's normal
    state = np.zeros(n, dtype=np.int8)
    seg = np.zeros(n, dtype=np.int32)
    normals = nrm[None, :].copy()
    stick, slip = [1, 4], [2, 5, 7]
    state[stick] = cs.STICK
    state[slip] = cs.SLIP
    ctype = np.zeros(n, dtype=np.int8)
    cnorm = np.zeros((n, 2))
    ctype[stick] = FULLY_FIXED
    ctype[slip] = NORMAL_FIXED
    cnorm[slip] = nrm
    ctype[0] = FULLY_FIXED  # a prescribed node, not in the body
    cand = np.array(stick + slip, dtype=np.int64)
    idx = np.zeros(n, dtype=np.int64)
    c = np.zeros((n, 2))
    nb = cm.body_modes(cand, cand.size, state, seg, normals, idx, c)
    b = rng.normal(size=(n, 2)) * 100.0
    s_ss, b_s = 500.0, 37.0
    x = np.zeros((n, 2))
    xs = np.zeros(1)
    r, z, p, qv = (np.zeros((n, 2)) for _ in range(4))
    it, res = cm.pcg_bordered(mat.diag, mat.off, mat.elements, _NO_PAIRS, _NO_BLOCKS,
                              _NO_ORDER, 0, ctype, cnorm, b, x, 1e-13, 500, r, z, p, qv,
                              np.zeros((n, 3)), idx, c, nb, s_ss, b_s, xs)
    assert it > 0
    # dense reference
    S = mat.to_scipy().toarray()
    cols = []
    for i in range(n):
        if ctype[i] == 0:
            for k in range(2):
                e = np.zeros(2 * n)
                e[2 * i + k] = 1.0
                cols.append(e)
        elif ctype[i] == NORMAL_FIXED and i != 0:
            e = np.zeros(2 * n)
            e[2 * i:2 * i + 2] = (-nrm[1], nrm[0])
            cols.append(e)
    mode = np.zeros(2 * n)
    for k in range(nb):
        mode[2 * idx[k]:2 * idx[k] + 2] = c[k]
    T = np.array(cols + [mode]).T
    R = T.T @ S @ T
    R[-1, -1] += s_ss
    rhs = T.T @ b.ravel()
    rhs[-1] += b_s
    y = np.linalg.solve(R, rhs)
    a_ref = (T @ y).reshape(n, 2)
    assert xs[0] == pytest.approx(y[-1], rel=1e-10)
    np.testing.assert_allclose(x, a_ref, rtol=0, atol=1e-10 * np.abs(a_ref).max())
    # the contact nodes' constrained components are the structure's: stick (A, 0), slip
    # a.n = A n_x
    np.testing.assert_allclose(x[stick], [[xs[0], 0.0]] * 2, atol=1e-12 * abs(xs[0]))
    np.testing.assert_allclose(x[slip] @ nrm, xs[0] * nrm[0], atol=1e-12 * abs(xs[0]))
