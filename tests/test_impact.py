"""Impact on the structure: a sheet that reaches the structure across a gap (``loading.gap_m``
> 0, ``loading.initial_motion: sheet``), in every integrator.

The scene: an elastic, undamped, unbreakable 6 m x 4 m sheet (h = 1 m, no perturbation, so
its face is flat and every face node reaches the wall in the same step), drifting at v
towards a plane wall ``gap`` away. Until the first touch nothing acts on it (the lattice is
at rest length), so the first catch sees exactly the initial velocity. Checks:

- first touch at ``t = gap / v``, within one step (the catch happens at the end of the step
  in which the face crosses the wall);
- the catch books ``impact_dissipated_J = sum_face m v_n^2 / 2`` (the normal velocity of the
  face nodes is removed, nothing else is);
- an oblique approach loses at most ``mu x`` the normal velocity tangentially (the catch's
  tangential impulse is Coulomb-limited), and exactly that when it slips; the kinetic
  energy taken tangentially is booked as friction;
- no node counted in contact is ever off the structure, nor moving off it, in any step;
- with alpha = 0 the energy books close against the impact loss.

Tolerances are derived in the comments where they are used.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.contact import structure as cs
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.sheet import ROLE_FACE
from icelattice.simulate import simulate

INTEGRATORS = ["explicit", "hht", "hht-newton"]
GAP, V = 0.37, 1.0
# Velocity round-off before the touch. Explicit and one-solve HHT: forces of a lattice at rest
# length are ~eps k |x| = 1e-8 N, i.e. ~1e-14 m/s over the ~400 steps. hht-newton stops its
# iterations at a residual floor of 16 eps k |x| sqrt(2N) ~ 2e-6 N (integrators.hht): at most
# ~4e-9 m/s^2 on a 400 kg face node, ~2e-9 m/s by the touch at 0.4 s. Margin: 1e-8 m/s, i.e.
# 1e-8 relative to v = 1 m/s (2e-8 relative in a kinetic energy).
VEL_TOL = 1e-8


def scene(integrator, *, gap=GAP, v=V, mu=0.0, motion="sheet", end_time=0.6, alpha=0.0):
    cfg = resolve_config({
        "sheet": {"length_m": 6.0, "width_m": 4.0, "perturbation": 0.0},
        "material": {"critical_strain": 1.0, "weak_fraction": 0.0, "damping_ratio": 0.0,
                     "cov_stiffness": 0.0, "cov_damping": 0.0, "cov_strength": 0.0},
        "contact": {"mu_structure": mu},
        "loading": {"end_time_s": end_time, "gap_m": gap, "initial_motion": motion},
        "solver": {"integrator": integrator, "alpha": alpha, "record_every": 1,
                   "n_snapshots": 0}})
    return build_scene(cfg, sample_sheet(cfg, 1), v)


class Watch:
    """Observer: every step's velocities, contact states and the worst contact node."""

    def __init__(self, sc):
        self.p0 = sc.structure.segments_m[0, 0]
        self.n = sc.structure.normals[0]
        self.v = []
        self.state = []
        self.worst_gap = 0.0
        self.worst_vn = 0.0

    def __call__(self, step, s, model):
        self.v.append(s.v.copy())
        self.state.append(model.cstate.copy())
        on = model.cstate != cs.FREE
        if on.any():
            g = (s.x[on] - self.p0) @ self.n
            vn = s.v[on] @ self.n
            self.worst_gap = max(self.worst_gap, float(np.abs(g).max()))
            self.worst_vn = max(self.worst_vn, float(np.abs(vn).max()))


def run(sc, **kw):
    w = Watch(sc)
    r = simulate(sc, raise_on_divergence=False, observer=w, **kw)
    assert r.status == "ok", r.error
    return r, w


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_first_touch_at_gap_over_speed_and_the_impact_loss(integrator):
    sc = run_sc = scene(integrator)
    r, w = run(run_sc)
    h = r.history
    first = h.index[h["n_contacts"] > 0][0]
    t_touch = h.loc[first, "time_s"]
    # caught at the end of the step in which the face crosses the wall: g/v <= t < g/v + dt
    assert GAP / V <= t_touch < GAP / V + sc.dt_s + 1e-12
    face = sc.sheet.role == ROLE_FACE
    assert h.loc[first, "n_contacts"] == face.sum()  # the flat face lands as a whole
    # the impact loss: the face nodes' normal kinetic energy. Before the touch the lattice
    # is at rest length, so the face arrives with v to VEL_TOL (relative: 2 VEL_TOL in energy)
    expected = 0.5 * float(sc.sheet.mass_kg[face].sum()) * V * V
    assert h.loc[first, "impact_dissipated_J"] == pytest.approx(expected, rel=2 * VEL_TOL)
    assert h.loc[first - 1, "impact_dissipated_J"] == 0.0
    # the caught nodes have no normal velocity left
    v_after = w.v[int(h.loc[first, "step"]) - 1]
    assert np.abs(v_after[face] @ sc.structure.normals[0]).max() < 1e-12


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("mu", [0.3, 1.0])
def test_oblique_impact_loses_at_most_mu_times_the_normal_speed(integrator, mu):
    """v at 30 degrees to the wall normal: v_t / v_n = tan 30 = 0.577, so mu = 0.3 slips
    (v_t drops by exactly mu v_n) and mu = 1 sticks (v_t drops to 0 < mu v_n)."""
    sc = scene(integrator, mu=mu, end_time=0.45)
    theta = math.radians(30.0)
    v0 = np.zeros((sc.sheet.n_nodes, 2))
    v0[:] = (V * math.cos(theta), V * math.sin(theta))
    r, w = run(sc, v0=v0)
    h = r.history
    first = h.index[h["n_contacts"] > 0][0]
    step = int(h.loc[first, "step"])
    caught = w.state[step - 1] != cs.FREE
    assert caught.any()
    n = sc.structure.normals[0]
    t = np.array([-n[1], n[0]])
    before, after = w.v[step - 2][caught], w.v[step - 1][caught]
    vn0, vt0 = before @ n, before @ t
    vt1 = after @ t
    # v.n = 0 after the catch is exact arithmetic on the node's velocity (round-off eps v)
    assert np.abs(after @ n).max() < 1e-12
    # "before" is the previous step's velocity: the catch step's own kick adds round-off
    # forces, so compare to VEL_TOL (energies: 2 VEL_TOL relative)
    np.testing.assert_allclose(-vn0, V * math.cos(theta), atol=VEL_TOL)  # n points into the ice
    # Coulomb-limited tangential impulse: |dv_t| <= mu |dv_n|
    dvt = np.abs(vt0) - np.abs(vt1)
    assert (dvt <= mu * np.abs(vn0) + VEL_TOL).all()
    assert (dvt >= -VEL_TOL).all()  # and it never speeds a node up
    m = sc.sheet.mass_kg[caught]
    if mu * np.cos(theta) < np.sin(theta):  # slips: loses exactly mu v_n
        np.testing.assert_allclose(dvt, mu * np.abs(vn0), atol=VEL_TOL)
    else:  # sticks: stops
        np.testing.assert_allclose(vt1, 0.0, atol=1e-12)
    # books: normal loss as impact, the tangential kinetic energy taken as friction (the
    # friction column also holds the friction work of the step, zero before the touch)
    assert h.loc[first, "impact_dissipated_J"] == pytest.approx(0.5 * np.sum(m * vn0 ** 2),
                                                                 rel=2 * VEL_TOL)
    assert h.loc[first, "friction_dissipated_J"] == pytest.approx(
        0.5 * np.sum(m * (vt0 ** 2 - vt1 ** 2)), rel=1e-7)  # 2 VEL_TOL |vt| / (vt0^2 - vt1^2) <= 8e-8


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("motion", ["sheet", "edge"])
def test_contact_nodes_stay_on_the_structure_and_energy_closes(integrator, motion):
    """``sheet``: the sheet strikes and rebounds as the pushed edge follows; ``edge``: the
    pushed edge drives the sheet across a 0.2 m gap at 0.5 m/s and on into the wall, the
    lattice pulling caught face nodes back (mu = 0.02 on: slip and stick states too)."""
    if motion == "sheet":
        sc = scene(integrator, mu=0.02, end_time=0.6)
    else:
        sc = scene(integrator, mu=0.02, motion="edge", gap=0.2, v=0.5, end_time=1.2)
    r, w = run(sc)
    h = r.history
    assert h["n_contacts"].max() > 0
    # a contact node is put on the structure (x.n = wall) and then moves with a.n = 0 and
    # v.n = 0 (eq. 13) until released: its gap changes by round-off only. Round-off per step
    # ~ eps |x| = 2e-15 m, ~1000 steps: 1e-12 m; 1e-9 m is a large margin, and 1e-6 h below
    # any drift (the defect this guards against moved nodes up to 0.05 m off)
    assert w.worst_gap < 1e-9, f"a contact node {w.worst_gap:.3e} m off the structure"
    # a contact node's normal velocity is removed at the catch (round-off: eps v)
    assert w.worst_vn < 1e-9, f"a contact node moving off at {w.worst_vn:.3e} m/s"
    assert h["impact_dissipated_J"].iloc[-1] > 0.0
    # alpha = 0: the residual (work minus every booked term, impact loss included) within
    # 1 % of the energy put in, DESIGN.md's criterion for the energy-conserving schemes.
    # Measured after the fix: ~1e-5 explicit and hht-newton, ~7e-4 for the linearised
    # one-solve hht; before it +2.7e-3 (explicit) and +55 % (hht-newton, then diverged)
    put_in = float((h["external_work_J"] + h["initial_energy_J"]).abs().max())
    res = h["energy_residual_J"].to_numpy() / put_in
    assert np.abs(res).max() < 0.01, f"residual {res.max():.3e} .. {res.min():.3e}"
