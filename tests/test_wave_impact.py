"""The plane compressive wave of a gap impact, against its analytic value (orientation x).

The scene (a scene no other test uses): a regular 20 m x 40 m sheet (h = 1 m, no
perturbation, no stiffness scatter; elastic, undamped, unbreakable) in orientation x (rows
along the push, a zig-zag face: every other row's node touches the wall), drifting at v
towards a frictionless plane wall 0.1 m away. When the face is caught, a plane compressive
wave runs into the sheet; behind it the ice is at rest under the stress of one-dimensional
impact theory (uniaxial strain), ``sigma = rho c_P v``, ``c_P = sqrt(C11 / rho)``, and
``C11 = E`` with ``material.calibration: paper`` (eq. 3 as printed is C11). Checks:

- the wall pressure on the central face nodes (far from the free lateral edges) is
  ``rho c_P v``;
- the momentum the sheet lost equals the impulse of the recorded contact force plus the
  catch impulses ``m_face v`` (the normal velocity the catch removes), in the integrators
  whose contact multipliers are the forces the step applied.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import simulate

L, W, V, GAP = 20.0, 40.0, 0.5, 0.1
RHO, E = 920.0, 1.0e7
BAND = 8.0  # central band |y - W/2| < BAND of face nodes whose pressure is measured
WINDOW = (0.02, 0.10)  # s after the first touch


@functools.lru_cache(maxsize=None)
def impact_run(integrator):
    """(history, per-step (t, x-momentum of the sheet, normal multipliers of the band's
    contact nodes), band width, sheet mass) of the scene above."""
    cfg = resolve_config({}, [
        f"sheet.length_m={L}", f"sheet.width_m={W}", "sheet.perturbation=0", "sheet.orientation=x",
        "material.critical_strain=1", "material.weak_fraction=0", "material.damping_ratio=0",
        "material.cov_stiffness=0", "contact.mu_structure=0", f"loading.gap_m={GAP}",
        "loading.initial_motion=sheet", "loading.end_time_s=0.33", f"solver.integrator={integrator}",
        "solver.alpha=0", "solver.record_every=1", "solver.n_snapshots=0"])
    sh = sample_sheet(cfg, 1)
    x0 = sh.positions_m
    face = np.where(x0[:, 0] > x0[:, 0].max() - 0.6 * sh.spacing_m)[0]  # both zig-zag columns
    band = face[np.abs(x0[face, 1] - 0.5 * W) < BAND]
    touched = np.zeros(sh.n_nodes, dtype=bool)
    rows = []

    def observer(step, s, model):
        touched[model.cstate != 0] = True
        lam = np.where(model.cstate[band] != 0, model.lam_n[band], 0.0)
        rows.append((s.t, float(model.mass @ s.v[:, 0]), float(lam.sum())))

    res = simulate(build_scene(cfg, sh, V), observer=observer)
    assert res.status == "ok"
    # the band's contact nodes (one column of the zig-zag face) are evenly spaced in y:
    # each carries the pressure over one spacing
    yc = np.sort(x0[band[touched[band]], 1])
    assert yc.size >= 8
    dy = np.diff(yc)
    np.testing.assert_allclose(dy, dy[0], rtol=1e-9)
    return res.history, np.array(rows), yc.size * dy[0], float(sh.mass_kg.sum())


@pytest.mark.parametrize("integrator", ["explicit", "hht", "hht-newton"])
def test_wall_pressure_is_rho_c_v(integrator):
    """Time-averaged over 0.02-0.1 s after the first touch, the central face nodes carry
    ``rho c_P v`` (47,958 Pa). Measured: explicit 0.9993, hht 0.9996, hht-newton 0.9993 of
    it (orientation y, the same scene: 1.0009). Tolerance 1 %: the lattice's dispersion rings
    the face nodes' force around the plateau (averaged over ~80 steps), and the release
    waves from the free lateral edges (12 m from the band) arrive after 12 m / c_P = 0.115 s,
    past the window; the wave does not reach the pushed edge (L / c_P = 0.19 s)."""
    h, rows, width, _ = impact_run(integrator)
    c = math.sqrt(E / RHO)  # calibration paper: C11 = E
    t_touch = h["time_s"][h["n_contacts"] > 0].iloc[0]
    assert t_touch == pytest.approx(GAP / V, abs=2 * (h["time_s"].iloc[1] - h["time_s"].iloc[0]))
    w = (rows[:, 0] >= t_touch + WINDOW[0]) & (rows[:, 0] <= t_touch + WINDOW[1])
    pressure = rows[w, 2].mean() / width
    assert pressure == pytest.approx(RHO * c * V, rel=0.01)


def _momentum_mismatch(h, rows, m0):
    """(momentum lost - impulse of force_normal_N - catch impulses) / momentum lost, 0.1 s
    after the first touch. The catch impulse is m_face v = 2 x impact_dissipated_J / v."""
    t = h["time_s"].to_numpy()
    f = h["force_normal_N"].to_numpy()
    t_touch = t[h["n_contacts"].to_numpy() > 0][0]
    k = int(np.searchsorted(t, t_touch + WINDOW[1] - 1e-12))
    impulse = float(np.sum(0.5 * (f[1:k + 1] + f[:k]) * np.diff(t[:k + 1])))
    j = int(np.searchsorted(rows[:, 0], t[k] - 1e-12))
    lost = m0 * V - rows[j, 1]
    catches = 2.0 * h["impact_dissipated_J"].iloc[k] / V
    return (lost - impulse - catches) / lost


# explicit, hht-newton: round-off and the precursor (measured 1e-7). hht: its applied forces
# are linearised with the element directions frozen, so its multipliers m a - f (exact f) differ
# from them by the linearisation error at the face even when the step is linearised about the
# right state (measured 2.3e-5 with the redo after the catch): 1e-4.
MOMENTUM_TOL = {"explicit": 1e-5, "hht-newton": 1e-5, "hht": 1e-4}


@pytest.mark.parametrize("integrator", ["explicit", "hht", "hht-newton"])
def test_momentum_lost_is_the_contact_impulse(integrator):
    """Velocity Verlet and Newton-HHT (alpha = 0, gamma = 1/2) change the momentum by the
    trapezoid of the forces they applied, the internal forces sum to zero and the pushed edge
    carries nothing until the wave arrives (0.19 s after the touch, the check ends at 0.1 s):
    the momentum lost is the trapezoid of the recorded contact force plus the catch impulses,
    to round-off. Measured: explicit -9.8e-8, hht-newton -1.2e-7 (the front's dispersive
    precursor; orientation y: 5e-11). Tolerance 1e-5 (one-solve HHT: 1e-4, see
    MOMENTUM_TOL).

    The one-solve HHT: +2.3e-5. Its next step used to be linearised about the state
    before the contact update (the catch moves the face nodes back onto the wall and
    removes their normal velocity and acceleration), which missed by -1.0e-3 (-182 kg m/s
    of 4,600 kg m/s of catches); ``HHT.after_contact`` and the compiled loop now redo the
    matrix and the linearised force about the post-catch state
    (:func:`icelattice.forces.reassemble_local`, tests/test_hht_catch.py)."""
    h, rows, _, m0 = impact_run(integrator)
    assert abs(_momentum_mismatch(h, rows, m0)) < MOMENTUM_TOL[integrator]
