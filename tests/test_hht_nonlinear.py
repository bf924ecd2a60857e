"""The paper's one-solve HHT (eq. 19 with K, C, F0 of the previous step, section 3.2) where it
differs from Newton: large rotations, and a breaking sheet.

A spinning equilateral triangle (3 nodes of m = 100 kg, elements k = 1e6 N/m, l = 1 m, no
damping, unbreakable), started unstretched in rigid rotation at Omega:

- the one-solve step evaluates the element forces at n+1 along the directions of step n,
  which lag the rotation by theta = Omega dt: each element's tension T = k (l - l0) acts as a
  couple T l theta in the direction of the spin. With the mean tension the centripetal
  one, T = m Omega^2 l / 3 (two elements at 30 degrees hold each node at r = l/sqrt(3)),
  the power is 3 T l Omega^2 dt = m l^2 Omega^4 dt = 2 Omega^2 dt KE (I = m l^2), so the
  energy grows as E0 (1 + 2 Omega^2 dt t): first order in dt. hht-newton (consistent
  tangent) and velocity Verlet conserve it to O(dt^2);
- positions against a fine explicit reference: the one-solve error halves with dt (first
  order), hht-newton's and explicit's fall by 4.

On a sampled sheet at h = 2 m pushed against the wall until 14 elements have broken, the
contact force history of the one-solve HHT approaches a fine hht-newton reference as dt falls.

Public names used: build_scene, simulate, Result, sampling.sample_sheet, Sheet.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.sheet import ROLE_FREE, Sheet
from icelattice.simulate import simulate

CFG = resolve_config({}, [])
K, M, L = 1.0e6, 100.0, 1.0
DT0 = 2 * math.pi / math.sqrt(K / M) / 32  # 32 steps per period of one element on a mass
N0 = 256  # steps at DT0: 0.50 s
N_SNAP = 17  # snapshots every N0/16 steps: common times for every dt


def triangle():
    pos = np.array([[0.0, 0.0], [L, 0.0], [0.5 * L, 0.5 * math.sqrt(3) * L]])
    el = np.array([[0, 1], [1, 2], [0, 2]])
    return Sheet(pos, np.full(3, M), np.full(3, ROLE_FREE, dtype=np.int8), el, np.full(3, K),
                 np.zeros(3), np.full(3, L), np.full(3, np.inf), np.zeros(3, bool), L, L, L)


def spin(integrator, refine, omega, alpha=0.0):
    """Positions (N_SNAP, 3, 2) at common times and the final mechanical energy ratio."""
    sh = triangle()
    s = build_scene(CFG, sh, 1e-9)
    s.contact_enabled = s.lips_enabled = False
    s.integrator, s.alpha, s.dt_s = integrator, alpha, DT0 / refine
    n = N0 * refine
    s.n_snapshots, s.record_every = N_SNAP, n
    s.cg_tol = 1e-12
    # the one-solve scheme creates 2 Omega^2 dt t of the energy (what these tests measure):
    # 5.1 % at Omega = 5 and DT0 over 0.5 s, which the default 5 % energy stop would end
    s.energy_tolerance = np.inf
    r = sh.positions_m - sh.positions_m.mean(axis=0)
    res = simulate(s, v0=omega * np.c_[-r[:, 1], r[:, 0]], n_steps=n)
    sn = res.snapshots[~res.snapshots.is_peak].sort_values(["snapshot", "node"])
    X = sn[["x_m", "y_m"]].to_numpy().reshape(N_SNAP, 3, 2)
    h = res.history
    e = (h.kinetic_energy_J + h.strain_energy_J).to_numpy()
    return X, e[-1] / e[0], res


def test_one_solve_hht_gains_the_energy_of_its_frozen_directions():
    """Omega = 2 rad/s (0.16 turns over 0.5 s): E/E0 - 1 = 2 Omega^2 dt t within 5 % (the
    derivation's mean tension; measured 0.805 % against 0.790 %), halving with dt;
    hht-newton and explicit within 1e-4 (O(dt^2); measured 9e-6 and 8e-7)."""
    omega, t_end = 2.0, N0 * DT0
    gains = []
    for refine in (1, 2):
        _, ratio, _ = spin("hht", refine, omega)
        want = 2 * omega**2 * (DT0 / refine) * t_end
        assert ratio - 1.0 == pytest.approx(want, rel=0.05), (ratio - 1.0, want)
        gains.append(ratio - 1.0)
    assert 1.9 <= gains[0] / gains[1] <= 2.1
    for integrator in ("hht-newton", "explicit"):
        _, ratio, _ = spin(integrator, 1, omega)
        assert abs(ratio - 1.0) <= 1e-4, (integrator, ratio)


def test_large_rotation_error_ratios_against_a_fine_reference():
    """Omega = 5 rad/s (0.4 turns; the centrifugal tension m Omega^2 l / 3 = 833 N stretches
    the elements by 0.08 %, about which they oscillate): the largest position error over 17
    common times against velocity Verlet at DT0/32 (its own error ~1.6e-7 m, second order
    from the 1e-5 m measured at DT0/4: 60 times below the smallest error compared here). Halving dt divides the
    one-solve error by 2 (1.8-2.2: first order, from the lagging directions), hht-newton's
    and explicit's by 4 (3.5-4.5); at DT0 the one-solve error is over 10x Newton's."""
    omega = 5.0
    ref, _, _ = spin("explicit", 32, omega)
    err = {}
    for integrator in ("hht", "hht-newton", "explicit"):
        err[integrator] = [np.abs(spin(integrator, f, omega)[0] - ref).max() for f in (1, 2, 4)]
    for integrator, (lo, hi) in (("hht", (1.8, 2.2)), ("hht-newton", (3.5, 4.5)),
                                 ("explicit", (3.5, 4.5))):
        e = err[integrator]
        ratios = [e[0] / e[1], e[1] / e[2]]
        assert all(lo <= r <= hi for r in ratios), (integrator, ratios, e)
    assert err["hht"][0] > 10 * err["hht-newton"][0], err
    # the one-solve scheme at its paper alpha converges too, still first order
    e = [np.abs(spin("hht", f, omega, alpha=0.1)[0] - ref).max() for f in (1, 2)]
    assert 1.6 <= e[0] / e[1] <= 2.4, e


@pytest.mark.parametrize("alpha", [0.0, 0.1])
def test_breaking_sheet_error_falls_with_dt(alpha):
    """A sampled 16 m x 10 m sheet at h = 2 m (55 nodes, 135 elements) pushed at 0.5 m/s for
    0.2 s, 14 elements break: the RMS contact-force error of the one-solve HHT against
    hht-newton (alpha = 0) at dt = T_crit/80, over 201 common times, falls at every halving
    of dt from T_crit/5 to T_crit/20 by at least 1.5 (measured 3.0-3.5: breaks are detected
    at the end of a step, a first-order error in the break time, on top of the scheme's;
    1.5 leaves room below first order's 2), and the same elements break."""
    cfg = resolve_config({}, ["sheet.length_m=16", "sheet.width_m=10", "sheet.spacing_m=2"])
    sh = sample_sheet(cfg, 1)
    t_end = 0.2
    grid = np.linspace(0.0, t_end, 201)

    def force(integrator, a, dt_factor):
        s = build_scene(cfg, sh, 0.5)
        s.integrator, s.alpha, s.dt_s = integrator, a, dt_factor * s.t_crit_s
        s.record_every, s.n_snapshots = 1, 0
        r = simulate(s, n_steps=int(round(t_end / s.dt_s)))
        h = r.history
        return np.interp(grid, h.time_s, h.force_normal_N), set(r.breaks.element)

    f_ref, broken_ref = force("hht-newton", 0.0, 0.0125)
    assert len(broken_ref) >= 10 and f_ref.max() > 1e5
    errors = []
    for dt_factor in (0.2, 0.1, 0.05):
        f, broken = force("hht", alpha, dt_factor)
        errors.append(np.sqrt(np.mean((f - f_ref) ** 2)) / np.sqrt(np.mean(f_ref**2)))
        if dt_factor <= 0.1:
            assert broken == broken_ref
    assert errors[0] / errors[1] >= 1.5 and errors[1] / errors[2] >= 1.5, errors
    assert errors[-1] < 5e-3, errors
