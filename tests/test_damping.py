"""Element damping against theory, in every integrator (the other dynamics tests have c = 0).

A free-free two-node oscillator (masses m, one element k, c, moving along the element, so
the spring and dashpot are exactly linear): the stretch u obeys ``(m/2) u'' + c u' + k u =
0``, ``omega = sqrt(2k/m)``, ``zeta = c / (2 sqrt(k m/2))``:

- each integrator's stretch equals an independent numpy replica of its recurrence (HHT-alpha
  with ``M a1 + (1-alpha)(C v1 + K x1) + alpha(C v0 + K x0) = 0`` and Newmark's updates;
  velocity Verlet with the dashpot at the half-step velocity), step by step; a wrong
  ``gamma dt C`` term in the HHT matrix or a dashpot at the wrong velocity fails this;
- it decays as the analytic ``exp(-zeta omega t)`` solution, second order in dt (error
  ratio ~4 on halving dt), so a wrong c (a factor 2, or the wrong mass) fails;
- the books: ``damping_dissipated_J`` equals the energy the analytic solution has lost
  (to the scheme's O(dt^2)), and at alpha = 0 the residual is a small fraction of it.

The damped explicit stability limit ``2/omega (sqrt(1 + zeta^2) - zeta)``
(``integrators.explicit.stable_time_step``) is checked against a dense eigen-solve of the
amplification matrix of velocity Verlet with the dashpots at the half-step velocity: on the
two-node oscillator, on a lattice with c proportional to k (where the formula is exact), and
as a bound on a sampled sheet with random c. The package's own stepper runs bounded at 0.99
of the limit and diverges at 1.01.

Public names used: build_scene, simulate, Result; ``integrators.explicit.stable_time_step``
(and, to run beyond the limit, monkeypatched where ``Explicit`` calls it).
"""
from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.integrators import explicit as explicit_mod
from icelattice.integrators.explicit import stable_time_step
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.sheet import ROLE_FREE, Sheet
from icelattice.simulate import simulate

try:  # small dense eigen-solves: one BLAS thread (many threads on a busy machine are 100x slower)
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover
    def threadpool_limits(*args, **kwargs):
        return contextlib.nullcontext()

K, M, L0 = 1.0e6, 100.0, 1.0
OMEGA = math.sqrt(2 * K / M)
CFG = resolve_config({}, [])
ANGLE = 0.4  # the element is not along an axis


def two_nodes(c):
    d = np.array([math.cos(ANGLE), math.sin(ANGLE)])
    pos = np.array([[0.0, 0.0], L0 * d])
    sh = Sheet(pos, np.array([M, M]), np.array([ROLE_FREE, ROLE_FREE]), np.array([[0, 1]]),
               np.array([K]), np.array([c]), np.array([L0]), np.array([np.inf]),
               np.array([False]), L0, 1.0, L0)
    return sh, d


def c_for(zeta):
    return 2.0 * zeta * math.sqrt(K * M / 2.0)


def run_two_nodes(integrator, alpha, zeta, dt, n_steps, u0=1e-3, energy_tolerance=None):
    """Stretch u (n+1,) at every step, time (n+1,), history; started stretched by u0 at rest."""
    sh, d = two_nodes(c_for(zeta))
    scene = build_scene(CFG, sh, 1e-9)
    if energy_tolerance is not None:
        scene.energy_tolerance = energy_tolerance
    scene.contact_enabled = scene.lips_enabled = False
    scene.integrator, scene.alpha, scene.dt_s = integrator, alpha, dt
    scene.cg_tol = 1e-13  # the recurrence is compared to 1e-9: solve far below that
    scene.record_every = 1
    scene.n_snapshots = n_steps + 1
    x0 = sh.positions_m + np.outer([-0.5, 0.5], u0 * d)
    res = simulate(scene, x0=x0, v0=np.zeros((2, 2)), n_steps=n_steps)
    sn = res.snapshots[~res.snapshots.is_peak].sort_values(["step", "node"])
    X = sn[["x_m", "y_m"]].to_numpy().reshape(-1, 2, 2)
    assert X.shape[0] == n_steps + 1
    u = np.hypot(*(X[:, 1] - X[:, 0]).T) - L0
    t = sn.time_s.to_numpy()[::2]
    return u, t, res


def analytic(zeta, t, u0=1e-3):
    wd = OMEGA * math.sqrt(1 - zeta**2)
    return u0 * np.exp(-zeta * OMEGA * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                             * np.sin(wd * t))


def replica_hht(alpha, zeta, dt, n, u0=1e-3):
    """HHT-alpha on (m/2) u'' + c u' + k u = 0 (independent of the package)."""
    m, c, k = M / 2, c_for(zeta), K
    beta, gamma = 0.25 * (1 + alpha) ** 2, 0.5 + alpha
    x, v = u0, 0.0
    a = -(c * v + k * x) / m
    out = [x]
    for _ in range(n):
        xp = x + dt * v + dt * dt * (0.5 - beta) * a
        vp = v + dt * (1 - gamma) * a
        a1 = -((1 - alpha) * (c * vp + k * xp) + alpha * (c * v + k * x)) / (
            m + (1 - alpha) * (gamma * dt * c + beta * dt * dt * k))
        x, v, a = xp + beta * dt * dt * a1, vp + gamma * dt * a1, a1
        out.append(x)
    return np.array(out)


def replica_verlet(zeta, dt, n, u0=1e-3):
    """Velocity Verlet with the dashpot at the half-step velocity (independent replica)."""
    m, c, k = M / 2, c_for(zeta), K
    x, v = u0, 0.0
    a = -(k * x) / m  # at rest: the dashpot has no force at t = 0
    out = [x]
    for _ in range(n):
        vh = v + 0.5 * dt * a
        x = x + dt * vh
        a = -(k * x + c * vh) / m
        v = vh + 0.5 * dt * a
        out.append(x)
    return np.array(out)


SCHEMES = [("hht", 0.0), ("hht", 0.1), ("hht-newton", 0.0), ("hht-newton", 0.1), ("explicit", 0.0)]
SCHEME_IDS = [f"{i}-a{a:g}" for i, a in SCHEMES]


@pytest.mark.parametrize("integrator,alpha", SCHEMES, ids=SCHEME_IDS)
def test_damped_oscillator_follows_its_recurrence(integrator, alpha):
    """Step by step equal to the replica within 1e-9 u0: the motion is exactly linear (along
    the element), the solves are at 1e-13 and Newton at newton_tol 1e-8 of a residual that
    is linear (one iteration is exact); rounding of positions ~1e-16 m / 1e-3 m per step."""
    zeta, n = 0.05, 400
    dt = 2 * math.pi / OMEGA / 40
    u, t, _ = run_two_nodes(integrator, alpha, zeta, dt, n)
    ref = replica_verlet(zeta, dt, n) if integrator == "explicit" else replica_hht(alpha, zeta, dt, n)
    assert np.abs(u - ref).max() <= 1e-9 * 1e-3, np.abs(u - ref).max()
    # the test can tell: the same scheme without the dashpot differs by far more than 1e-9
    undamped = replica_verlet(0.0, dt, n) if integrator == "explicit" else replica_hht(alpha, 0.0, dt, n)
    assert np.abs(ref - undamped).max() > 1e-2 * 1e-3


def energy_books_check(res, zeta, tol, resid_tol=5e-3):
    """damping_dissipated_J equals the energy the analytic solution lost, E0 - E(t), within
    ``tol`` E0 (twice the scheme's relative amplitude error: it enters the energy squared);
    at alpha = 0 the residual (what the books do not explain) is within ``resid_tol`` E0."""
    h = res.history
    e0 = 0.5 * K * 1e-6
    assert (h.kinetic_energy_J + h.strain_energy_J).iloc[0] == pytest.approx(e0, rel=1e-9)
    te = h.time_s.to_numpy()
    wd = OMEGA * math.sqrt(1 - zeta**2)
    ua = analytic(zeta, te)
    va = -1e-3 * OMEGA / math.sqrt(1 - zeta**2) * np.exp(-zeta * OMEGA * te) * np.sin(wd * te)
    lost = e0 - (0.5 * K * ua**2 + 0.5 * (M / 2) * va**2)
    assert lost[-1] > 0.9 * e0
    np.testing.assert_allclose(h.damping_dissipated_J, lost, atol=tol * e0)
    assert np.abs(h.energy_residual_J).max() <= resid_tol * e0


@pytest.mark.parametrize("integrator", ["hht", "hht-newton"])
def test_damped_oscillator_decays_as_exp_minus_zeta_omega_t(integrator):
    """zeta = 0.1 over 4 periods (the amplitude falls to exp(-2 pi 0.4) = 8 %), alpha = 0
    (trapezoidal rule, second order with damping): the error against the analytic solution,
    relative to u0, falls by 4 (3.5-4.5) per halving of dt; at 64 steps per period it is
    below 1 % (phase error (omega dt)^2 / 12 per radian: 25 rad x 8e-4 x the 8-37 %
    amplitude over the window, ~4e-3)."""
    zeta = 0.1
    errors = []
    for spp in (32, 64, 128):
        dt = 2 * math.pi / OMEGA / spp
        u, t, res = run_two_nodes(integrator, 0.0, zeta, dt, 4 * spp)
        errors.append(np.abs(u - analytic(zeta, t)).max() / 1e-3)
        if spp == 64:
            energy_books_check(res, zeta, 2 * 2.5e-3)  # amplitude error 2.5e-3 (above)
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(3.5 <= r <= 4.5 for r in ratios), (ratios, errors)
    assert errors[1] < 1e-2, errors


def test_explicit_damped_oscillator_is_first_order_in_the_dashpot():
    """Velocity Verlet with the dashpot at v_{n+1/2} (the documented scheme) is first order in
    the damping: the force c v(t - dt/2) = c v - c dt/2 a adds the stiffness c dt k / (2 m_r)
    = zeta omega dt k, so the frequency is high by zeta omega dt / 2 and, with the phase error
    growing as zeta omega dt omega t / 2 under the envelope exp(-zeta omega t), the largest
    error is (1/2e) omega dt u0 (at omega t = 1/zeta), independent of zeta. Checked: the
    error halves with dt (1.7-2.3) and is (1/2e) omega dt within 25 % (plus the undamped
    second-order part); the decay rate of the scheme (the dense eigenvalues of its
    amplification matrix, which the package follows exactly, test above) is
    zeta omega (1 + zeta omega dt) to O(dt^2): exp(-zeta omega t) to first order in
    zeta omega dt, 3e-3 relative at the paper's zeta = 0.01 and T_crit/10."""
    zeta = 0.1
    errors, wdts = [], []
    for spp in (32, 64, 128):
        dt = 2 * math.pi / OMEGA / spp
        u, t, res = run_two_nodes("explicit", 0.0, zeta, dt, 4 * spp)
        errors.append(np.abs(u - analytic(zeta, t)).max() / 1e-3)
        wdts.append(OMEGA * dt)
        if spp == 64:
            # amplitude error first order (below); the residual: velocity Verlet's measured
            # energy oscillates by (omega dt)^2 / 4 E (test_dynamics), the half-step dashpot
            # adds zeta omega dt
            wdt = OMEGA * dt
            energy_books_check(res, zeta, 2 * wdt / (2 * math.e), wdt**2 / 4 + zeta * wdt)
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(1.7 <= r <= 2.3 for r in ratios), (ratios, errors)
    for e, wdt in zip(errors, wdts):
        assert e == pytest.approx(wdt / (2 * math.e), rel=0.25), (e, wdt / (2 * math.e))
    for spp in (64, 128, 256):
        dt = 2 * math.pi / OMEGA / spp
        A = verlet_amplification(np.array([[K]]), np.array([[c_for(zeta)]]), np.array([M / 2]), dt)
        lam = np.linalg.eigvals(A)
        lam = lam[np.abs(lam) > 1e-12][0]
        rate = -math.log(abs(lam)) / dt
        wdt = OMEGA * dt
        # O(dt^2) remainder: below (omega dt)^2 / 4 relative
        assert rate / (zeta * OMEGA) - 1.0 == pytest.approx(zeta * wdt, abs=wdt**2 / 4)


# ----------------------------------------------------------------------------- stability

def verlet_amplification(Kmat, Cmat, m, dt):
    """One step of velocity Verlet (dashpots at v_{n+1/2}) on M x'' + C x' + K x = 0 as a
    matrix on the state (x, v, a), a the stored acceleration."""
    n = Kmat.shape[0]
    Minv = np.diag(1.0 / m)
    I, Z = np.eye(n), np.zeros((n, n))
    # vh = v + dt/2 a; x1 = x + dt vh; a1 = -Minv (K x1 + C vh); v1 = vh + dt/2 a1
    VH = np.hstack([Z, I, 0.5 * dt * I])
    X1 = np.hstack([I, Z, Z]) + dt * VH
    A1 = -Minv @ (Kmat @ X1 + Cmat @ VH)
    V1 = VH + 0.5 * dt * A1
    return np.vstack([X1, V1, A1])


def critical_dt(Kmat, Cmat, m, dt_hi):
    """Largest dt (bisection, relative 1e-10) with spectral radius <= 1 (the rigid-body
    modes, eigenvalue exactly 1, are left out)."""
    def stable(dt):
        lam = np.linalg.eigvals(verlet_amplification(Kmat, Cmat, m, dt))
        lam = lam[np.abs(lam - 1.0) > 1e-4]
        return np.abs(lam).max() <= 1.0 + 1e-10
    with threadpool_limits(limits=1):
        lo, hi = 0.0, dt_hi
        assert not stable(hi)
        while hi - lo > 1e-10 * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def dense_matrices(sheet, weights):
    pos, el = sheet.positions_m, sheet.elements
    d = pos[el[:, 1]] - pos[el[:, 0]]
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    n2 = 2 * sheet.n_nodes
    out = np.zeros((n2, n2))
    for e, (i, j) in enumerate(el):
        b = weights[e] * np.outer(u[e], u[e])
        for p, q, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            out[2 * p:2 * p + 2, 2 * q:2 * q + 2] += s * b
    return out


@pytest.mark.parametrize("zeta", [0.0, 0.3, 1.0, 3.0])
def test_damped_explicit_limit_two_nodes(zeta):
    sh, _ = two_nodes(c_for(zeta))
    formula = 2.0 / OMEGA * (math.sqrt(1 + zeta**2) - zeta)
    got = stable_time_step(sh.positions_m, sh.mass_kg, sh.elements, sh.k_N_m, sh.c_N_s_m)
    assert got == pytest.approx(formula, rel=1e-12)
    Kmat = dense_matrices(sh, sh.k_N_m)
    Cmat = dense_matrices(sh, sh.c_N_s_m)
    dense = critical_dt(Kmat, Cmat, np.repeat(sh.mass_kg, 2), 4.0 / OMEGA)
    assert dense == pytest.approx(formula, rel=1e-8)  # bisection 1e-10, eigvals ~1e-9


def test_damped_explicit_limit_lattice():
    """c = r k on every element (C = r K): the modes decouple with zeta_i = omega_i r / 2 and
    the highest one sets the limit, so the formula is exact; with the sampled random c it
    is a bound (the dense limit is not smaller)."""
    cfg = resolve_config({}, ["sheet.length_m=4", "sheet.width_m=3", "material.damping_ratio=0.2"])
    sh = sample_sheet(cfg, 3)
    m = np.repeat(sh.mass_kg, 2)
    Kmat = dense_matrices(sh, sh.k_N_m)
    for c in (0.5 * sh.c_N_s_m.mean() / sh.k_N_m.mean() * sh.k_N_m, sh.c_N_s_m):
        got = stable_time_step(sh.positions_m, sh.mass_kg, sh.elements, sh.k_N_m, c)
        dense = critical_dt(Kmat, dense_matrices(sh, c), m, 3.0 * got)
        zeta_max = 0.5 * math.sqrt(np.linalg.eigvals(np.diag(1 / m) @ Kmat).real.max()) * np.max(c / sh.k_N_m)
        assert zeta_max > 0.05  # damping matters at the top of the spectrum here
        if np.ptp(c / sh.k_N_m) < 1e-12 * np.max(c / sh.k_N_m):
            assert got == pytest.approx(dense, rel=1e-7)
        else:  # random c: max(c/k) at omega_max is on the safe side (measured 0.71 x)
            assert got <= dense * (1 + 1e-9)


def test_explicit_stepper_is_stable_below_and_diverges_above_the_damped_limit(monkeypatch):
    """The package's stepper (not a replica): zeta = 1 at the oscillator's frequency, where
    the damped limit is 0.41 of the undamped 2/omega: 0.99 of it decays, 1.01 of it grows
    (the eigenvalue leaves the unit circle at -1; its modulus by the dense solve is 0.972 at
    0.99 x, so 3,000 steps shrink the stretch by e^-85, and 1.028 at 1.01 x, growth e^83)."""
    zeta = 1.0
    limit = 2.0 / OMEGA * (math.sqrt(2.0) - 1.0)
    monkeypatch.setattr(explicit_mod, "stable_time_step", lambda *a, **k: np.inf)
    # at omega dt = 0.82 the books' kinetic energy (velocities at full steps) differs from
    # the scheme's conserved shadow energy by O((omega dt)^2 / 4) ~ 17 %: the 5 % residual
    # stop is not a stability criterion there, so it is lifted for the stable run; the
    # unstable one must still be caught, by the default stop
    u, _, res = run_two_nodes("explicit", 0.0, zeta, 0.99 * limit, 3000, energy_tolerance=10.0)
    assert res.status == "ok" and np.abs(u[-100:]).max() < 1e-6 * 1e-3
    sh, _ = two_nodes(c_for(zeta))
    scene = build_scene(CFG, sh, 1e-9)
    scene.contact_enabled = scene.lips_enabled = False
    scene.integrator, scene.dt_s = "explicit", 1.01 * limit
    x0 = sh.positions_m.copy()
    x0[1] += 1e-3 * np.array([math.cos(ANGLE), math.sin(ANGLE)])
    res = simulate(scene, x0=x0, v0=np.zeros((2, 2)), n_steps=3000, raise_on_divergence=False)
    assert res.status == "diverged", res.summary
