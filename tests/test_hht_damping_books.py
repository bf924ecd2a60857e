"""HHT's damping books at a large damping ratio (a known defect, found by the audit of issue 9).

HHT books the dashpot work of a step by the trapezoid of the dashpot power,
``dt/2 (P(v_n) + P(v_{n+1}))`` (``books.EnergyBooks.on_step``; the compiled loop the same).
The trapezoidal Newmark scheme (alpha = 0, gamma = 1/2, beta = 1/4) dissipates, for a linear
dashpot C, exactly ``dt/4 (v_n + v_{n+1})^T C (v_n + v_{n+1})``: the trapezoid exceeds it by
``dt/4 (v_{n+1} - v_n)^T C (v_{n+1} - v_n)``, which the energy residual then shows as energy the
integrator created. At the default damping ratio (0.01) that is far below the books'
round-off; at ``material.damping_ratio`` 5 (the schema allows up to 10) the sheet's edge starting
at v in the first step makes it 9 % of the energy put in, and the run stops ``diverged`` at
step 1, while the residual with the scheme's own dissipation stays at 0.03 J (of 11 kJ of work
after 60 steps; measured with the same run's states, Python loop).
"""
from __future__ import annotations

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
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


def test_books_take_the_trapezoid_excess_as_created_energy():
    """The mechanism, measured (passes today): with the books' trapezoid the residual after
    the first step is ~100 J; replacing it by the scheme's midpoint dissipation (computed here
    from the run's states) leaves 0.14 J over the 63 steps (measured). Bound 1 J: the midpoint
    form is exact for frozen element directions, which turn by ~1e-4 rad over a step here, so
    it misses ~1e-4 of the 7.2 kJ the dashpots dissipate, plus the books' round-off."""
    cfg = resolve_config({}, SCENE + ["solver.energy_tolerance=1e9"])
    sh = sample_sheet(cfg, 5)
    scene = build_scene(cfg, sh, 0.5)
    dt = scene.dt_s
    v0 = np.zeros_like(sh.positions_m)
    v0[sh.role == 1, 0] = 0.5  # ROLE_PUSHED: the edge starts at v
    prev = {"x": sh.positions_m.copy(), "v": v0}
    excess = []

    def observer(step, s, model):
        xn, vn = prev["x"], prev["v"]
        trap = 0.5 * dt * (dashpot_power(xn, vn, vn, sh.elements, sh.c_N_s_m)
                           + dashpot_power(s.x, s.v, s.v, sh.elements, sh.c_N_s_m))
        vm = 0.5 * (vn + s.v)
        mid = dt * dashpot_power(0.5 * (xn + s.x), vm, vm, sh.elements, sh.c_N_s_m)
        excess.append(trap - mid)
        prev["x"], prev["v"] = s.x.copy(), s.v.copy()

    res = simulate(scene, observer=observer)
    resid = res.history["energy_residual_J"].to_numpy()[1:]
    assert resid[0] > 50.0  # the books' trapezoid: ~124 J after the first step
    assert np.abs(resid - np.cumsum(excess)).max() < 1.0


@pytest.mark.xfail(strict=True, reason="HHT books the dashpot work by the trapezoid of the "
                                       "power; the scheme dissipates the midpoint form")
def test_heavily_damped_hht_run_is_not_flagged():
    """A heavily damped HHT run creates no energy, so it must not stop ``diverged``."""
    cfg = resolve_config({}, SCENE)
    res = simulate(build_scene(cfg, sample_sheet(cfg, 5), 0.5), raise_on_divergence=False)
    assert res.status == "ok", res.error
