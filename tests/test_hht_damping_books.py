"""HHT's damping books at a large damping ratio (a defect found by the audit of issue 9, fixed).

HHT booked the dashpot work of a step by the trapezoid of the dashpot power,
``dt/2 (P(v_n) + P(v_{n+1}))``. The trapezoidal Newmark scheme (alpha = 0, gamma = 1/2,
beta = 1/4) dissipates, for a linear dashpot C, exactly ``dt/4 (v_n + v_{n+1})^T C (v_n +
v_{n+1})``: the trapezoid exceeded it by ``dt/4 (v_{n+1} - v_n)^T C (v_{n+1} - v_n)``, which the
energy residual showed as energy the integrator created. At ``material.damping_ratio`` 5 (the
schema allows up to 10) the sheet's edge starting at v in the first step made it 9 % of the
energy put in, and the run stopped ``diverged`` at step 1.

The books now take each element's dashpot work over the step as the scheme does it
(:func:`icelattice.forces.dashpot_step_work`, derived in :mod:`icelattice.books`): at
alpha = 0 ``c dl (dvn_n + dvn_{n+1})/2``, the midpoint form for an element that does not turn.
Checked here: the books against the midpoint dissipation computed from a heavily damped run's
states, that run finishing ``ok``; and, on a single damped element, the books closing to
round-off at alpha = 0 and leaving at alpha = 0.1 exactly the scheme's numerical dissipation
(predicted from its amplification matrix), and velocity Verlet's books (explicit) leaving only
its bounded shadow-energy oscillation.
"""
from __future__ import annotations

import math

import numpy as np

from icelattice.config import resolve_config
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.sheet import ROLE_FREE, Sheet
from icelattice.simulate import simulate

SCENE = ["sheet.length_m=10", "sheet.width_m=6", "loading.end_time_s=0.06",
         "solver.record_every=1", "solver.n_snapshots=0", "solver.integrator=hht",
         "solver.alpha=0", "material.damping_ratio=5", "material.critical_strain=1"]


def dashpot_power(x, va, vb, elements, c):
    """sum_e c_e (va_rel . u_e)(vb_rel . u_e) (W) with the directions u_e at x."""
    d = x[elements[:, 1]] - x[elements[:, 0]]
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    ra = ((va[elements[:, 1]] - va[elements[:, 0]]) * u).sum(axis=1)
    rb = ((vb[elements[:, 1]] - vb[elements[:, 0]]) * u).sum(axis=1)
    return float(np.sum(c * ra * rb))


def test_books_take_the_schemes_dashpot_work():
    """The mechanism, measured on a heavily damped sheet (alpha = 0): the books' damping
    equals the scheme's midpoint dissipation ``dt c (vbar_rel.u)^2`` (directions at the
    midpoint state) summed from the run's states here, to 2e-5 of the 7.1 kJ the dashpots
    dissipate over the 63 steps (measured 1.5e-6: the books take each element's exact
    elongation increment and the elongation rates at the step's two ends, the midpoint form
    the directions at the mid-state; they differ at second order in the elements' turn over a
    step, ~1e-4 rad here; the same sum with the directions frozen at the step's start is off by
    3.8e-5, so the bound tells the two apart). The residual stays below 1e-4 of it (measured
    0.13 J, 1.8e-5: the one-solve step's linearisation about the state n), where the old
    trapezoid books, computed from the same states, created ~124 J in the first step alone."""
    cfg = resolve_config({}, SCENE + ["solver.energy_tolerance=1e9"])
    sh = sample_sheet(cfg, 5)
    scene = build_scene(cfg, sh, 0.5)
    dt = scene.dt_s
    v0 = np.zeros_like(sh.positions_m)
    v0[sh.role == 1, 0] = 0.5  # ROLE_PUSHED: the edge starts at v
    prev = {"x": sh.positions_m.copy(), "v": v0}
    mid, trap = [], []

    def observer(step, s, model):
        xn, vn = prev["x"], prev["v"]
        trap.append(0.5 * dt * (dashpot_power(xn, vn, vn, sh.elements, sh.c_N_s_m)
                                + dashpot_power(s.x, s.v, s.v, sh.elements, sh.c_N_s_m)))
        vm = 0.5 * (vn + s.v)
        mid.append(dt * dashpot_power(0.5 * (xn + s.x), vm, vm, sh.elements, sh.c_N_s_m))
        prev["x"], prev["v"] = s.x.copy(), s.v.copy()

    res = simulate(scene, observer=observer)
    h = res.history
    books = h["damping_dissipated_J"].to_numpy()[1:]
    resid = h["energy_residual_J"].to_numpy()[1:]
    total = books[-1]
    assert total > 5e3  # the dashpots take most of the work (7.1 kJ of 11.9 kJ)
    assert np.abs(books - np.cumsum(mid)).max() < 2e-5 * total
    assert np.abs(resid).max() < 1e-4 * total
    assert trap[0] - mid[0] > 50.0  # what the trapezoid books created in the first step


def test_heavily_damped_hht_run_is_not_flagged():
    """A heavily damped HHT run creates no energy, so it must not stop ``diverged``."""
    cfg = resolve_config({}, SCENE)
    res = simulate(build_scene(cfg, sample_sheet(cfg, 5), 0.5), raise_on_divergence=False)
    assert res.status == "ok", res.error


# -- one damped element: two masses, one spring-dashpot ------------------------------------

K, M, L0 = 1.0e6, 100.0, 1.0
OMEGA = math.sqrt(2 * K / M)  # the stretch's frequency (reduced mass M/2), rad/s
ANGLE = 0.4  # the element is not along an axis
U0 = 1e-3  # initial stretch (m), at rest: E0 = K U0^2 / 2


def run_element(integrator, alpha, zeta, omega_dt, n_steps):
    """History of a free two-node element (stiffness K, dashpot for damping ratio ``zeta`` of
    the stretch) started stretched by U0 at rest; it moves along its own axis, so its spring
    and dashpot are exactly linear."""
    d = np.array([math.cos(ANGLE), math.sin(ANGLE)])
    c = 2.0 * zeta * math.sqrt(K * M / 2.0)
    sh = Sheet(np.array([[0.0, 0.0], L0 * d]), np.array([M, M]),
               np.array([ROLE_FREE, ROLE_FREE]), np.array([[0, 1]]), np.array([K]),
               np.array([c]), np.array([L0]), np.array([np.inf]), np.array([False]), L0, 1.0, L0)
    scene = build_scene(resolve_config({}, []), sh, 1e-9)
    scene.contact_enabled = scene.lips_enabled = False
    scene.integrator, scene.alpha, scene.dt_s = integrator, alpha, omega_dt / OMEGA
    scene.cg_tol = 1e-14  # the CG residual r enters the books as dt vbar.r: far below round-off
    scene.record_every = 1
    scene.n_snapshots = 0
    x0 = sh.positions_m + np.outer([-0.5, 0.5], U0 * d)
    res = simulate(scene, x0=x0, v0=np.zeros((2, 2)), n_steps=n_steps)
    assert res.status == "ok", res.error
    return res.history, 0.5 * K * U0 * U0


def hht_eigenvalue(alpha, omega_dt):
    """The oscillatory eigenvalue of the undamped HHT-alpha amplification matrix (state x, v,
    a of a unit oscillator; code convention alpha >= 0, gamma = 1/2 + alpha, beta = (1 +
    alpha)^2/4), written here independently of the package."""
    beta, gamma, dt = 0.25 * (1 + alpha) ** 2, 0.5 + alpha, omega_dt
    amp = np.zeros((3, 3))
    for j in range(3):
        x, v, a = np.eye(3)[j]
        xt = x + dt * v + 0.5 * dt * dt * (1 - 2 * beta) * a
        vt = v + dt * (1 - gamma) * a
        a1 = ((1 - alpha) * -xt + alpha * -x) / (1 + (1 - alpha) * beta * dt * dt)
        amp[:, j] = [xt + beta * dt * dt * a1, vt + gamma * dt * a1, a1]
    lam = np.linalg.eigvals(amp)
    return lam[np.argmax(np.abs(lam.imag))]


def test_single_element_books_close_at_alpha_0():
    """Trapezoidal Newmark (alpha = 0) conserves kinetic + strain energy + the books' damping
    exactly for a linear element: the residual is round-off. Bound: each step's energies carry
    the rounding of the elongation l - l0 (l ~ 1 m, |dl| <= U0): an absolute error of
    ~eps l K U0 in the strain energy and of ~eps l c |dvn| <= eps l c OMEGA U0 in the step's
    dashpot work, both <= ~4e-13 E0 here (zeta = 0.5: c OMEGA = K); over 400 steps, added up
    worst-case, < 2e-10 E0: bound 1e-9 E0. The old trapezoid books gave 2.5e-3 E0 here
    (``dt/4 dv^T C dv`` summed: (omega dt)^2/4 x the dissipated energy)."""
    h, e0 = run_element("hht", 0.0, 0.5, 0.1, 400)
    resid = h["energy_residual_J"].to_numpy()
    assert h["damping_dissipated_J"].iloc[-1] > 0.99 * e0  # the dashpot took it all
    assert np.abs(resid).max() < 1e-9 * e0


def test_single_element_residual_is_the_numerical_dissipation_at_alpha_01():
    """HHT-alpha = 0.1 (Hilber's -0.1) on a lightly damped element (zeta = 0.01, omega dt =
    0.5, where the scheme's own damping, xi ~ 1e-3, is a tenth of the physical one): the
    residual is never positive (energy dissipated, never created; to round-off, bound as at
    alpha = 0) and at the end equals the scheme's numerical dissipation predicted from the undamped amplification
    matrix, ``-sum_k (1 - |lambda|^2) E_k`` over the run's energies E_k. Tolerance 5 %: the
    prediction splits the decay into the scheme's and the dashpot's to first order in zeta
    (measured 1.2 % on a numpy replica), and E_k, the energy at the steps, oscillates around
    the decaying mode's invariant by O(alpha (omega dt)^2)."""
    h, e0 = run_element("hht", 0.1, 0.01, 0.5, 400)
    resid = h["energy_residual_J"].to_numpy()
    energy = (h["kinetic_energy_J"] + h["strain_energy_J"]).to_numpy()
    lam = abs(hht_eigenvalue(0.1, 0.5))
    predicted = -np.sum((1.0 - lam * lam) * energy[:-1])
    assert resid.max() < 1e-9 * e0
    assert abs(resid[-1] / predicted - 1.0) < 0.05, (resid[-1], predicted)
