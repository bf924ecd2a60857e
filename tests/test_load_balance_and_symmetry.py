"""The structure's load on scenes other than the paper's wall, against answers independent of
the contact code (audit23b):

- momentum balance of an inclined wall and an indenter: the sheet's x-momentum changes by the
  impulse of the pushed edge's reaction minus that of the structure's x-load, the load rebuilt
  from the history's two components in the front face's frame,
  ``F_x = F_n (-n0_x) + F_t (-n0_y)`` (``F_n`` along -n0, ``F_t`` along ``t0 = (-n0_y, n0_x)``);
- mirror symmetry: a sheet mirrored in y (y -> W - y, the same elements) against the mirrored
  structure (a wall, an indenter about the centre line, an inclined wall at -angle about
  W - center_y_m) gives the same normal force and breaks and the opposite tangential force.

test_contact checks the momentum balance on the plane wall only (where F_x = F_n).
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.sheet import ROLE_PUSHED
from icelattice.simulate import simulate


def _cfg(integrator, structure, *, elastic, end_time=1.0, length=10.0, width=6.0, mu=0.3):
    mat = {"critical_strain": 1.0, "weak_fraction": 0.0} if elastic else {}
    return resolve_config({"sheet": {"length_m": length, "width_m": width}, "material": mat,
                           "structure": structure, "contact": {"mu_structure": mu},
                           "loading": {"end_time_s": end_time},
                           "solver": {"integrator": integrator, "record_every": 1,
                                      "n_snapshots": 0,
                                      "alpha": 0.0 if integrator == "explicit" else 0.1}})


@pytest.mark.parametrize("integrator", ["explicit", "hht"])
@pytest.mark.parametrize("structure,elastic", [
    ({"kind": "inclined", "angle_deg": 20.0}, True),
    ({"kind": "inclined", "angle_deg": -30.0}, False),
    ({"kind": "indenter", "width_m": 3.0}, False)], ids=["inclined20-elastic",
                                                        "inclined-30-breaking", "indenter"])
def test_structure_load_closes_the_momentum_balance(integrator, structure, elastic):
    """sum m v_x over the movable nodes changes by I_R - I_Fx over the run and its second half.

    I_R (the pushed edge's reaction impulse) is external_work_J / v (the edge moves at v);
    I_Fx the trapezoid of F_x over the recorded steps. What the balance leaves out: the catch
    impulses (the normal momentum a catch removes is not in the multipliers, see
    test_wave_impact) and the quadrature of the end-of-step multipliers. Measured
    |mismatch| <= 2.5e-3 of the contact impulse on these scenes (v = 0.3 m/s, 1,043 steps);
    1 % as test_contact's wall."""
    v = 0.3
    cfg = _cfg(integrator, structure, elastic=elastic)
    sheet = sample_sheet(cfg, 2)
    scene = build_scene(cfg, sheet, v)
    mov = sheet.role != ROLE_PUSHED
    p = [0.0]  # the sheet starts at rest (initial_motion edge: only the pushed edge moves)
    res = simulate(scene, observer=lambda step, s, m: p.append(float(sheet.mass_kg[mov]
                                                                      @ s.v[mov, 0])))
    assert res.status == "ok"
    h = res.history
    n0 = scene.structure.normals[0]
    fx = h["force_normal_N"].to_numpy() * -n0[0] + h["force_tangential_N"].to_numpy() * -n0[1]
    assert fx.max() > 1e5
    if structure["kind"] == "inclined":  # the tangential component carries a real share
        assert np.abs(h["force_tangential_N"]).max() > 0.05 * h["force_normal_N"].max()
    i_r = h["external_work_J"].to_numpy() / v  # rows are steps 0..n
    i_f = np.r_[0.0, np.cumsum(0.5 * (fx[1:] + fx[:-1]) * scene.dt_s)]
    p = np.array(p)
    n = len(p) - 1
    for a, b in [(0, n), (n // 2, n)]:
        contact = i_f[b] - i_f[a]
        assert contact > 0.0
        mismatch = (p[b] - p[a]) - (i_r[b] - i_r[a] - contact)
        assert abs(mismatch) <= 0.01 * contact, (a, b, mismatch, contact)


@pytest.mark.parametrize("structure,mirrored,rel", [
    ({"kind": "wall"}, {"kind": "wall"}, 1e-8),
    ({"kind": "indenter", "width_m": 3.0}, {"kind": "indenter", "width_m": 3.0}, 1e-8),
    ({"kind": "inclined", "angle_deg": 20.0, "center_y_m": 3.0},
     {"kind": "inclined", "angle_deg": -20.0, "center_y_m": 5.0}, 1e-3)],
    ids=["wall", "indenter", "inclined"])
def test_a_mirrored_sheet_gives_the_mirrored_load(structure, mirrored, rel):
    """The breaking 12 m x 8 m sheet (seed 3, 0.4 s at 0.5 m/s, mu 0.1) and its mirror image.

    The mirrored coordinates W - y round differently (~1e-16 W), which the run carries along:
    wall and indenter measured 7e-13 of the peak; 1e-8. The inclined wall: its nearest face
    node starts on the wall's line to round-off, and in the mirrored scene it is caught in
    step 1 at a round-off depth with a round-off velocity, so slipping with a slip direction
    of round-off sign, where the original catches it sticking 86 steps later; that one
    node's state moves the force by 5.7e-5 of the peak (measured, 8 N of 1.45e5 N): 1e-3,
    still far below what a sign error in the tangential frame gives (its friction force,
    ~10 % of the peak)."""
    a_cfg = _cfg("explicit", structure, elastic=False, end_time=0.4, length=12.0, width=8.0,
                 mu=0.1)
    b_cfg = _cfg("explicit", mirrored, elastic=False, end_time=0.4, length=12.0, width=8.0,
                 mu=0.1)
    sheet = sample_sheet(a_cfg, 3)
    image = copy.deepcopy(sheet)
    image.positions_m[:, 1] = sheet.width_m - sheet.positions_m[:, 1]
    a = simulate(build_scene(a_cfg, sheet, 0.5)).history
    b = simulate(build_scene(b_cfg, image, 0.5)).history
    peak = a["force_normal_N"].max()
    assert peak > 1e5 and a["n_broken"].iloc[-1] > 10
    assert np.abs(a["force_tangential_N"]).max() > 1e3  # friction acts
    tol = rel * peak
    assert np.abs(a["force_normal_N"] - b["force_normal_N"]).max() <= tol
    assert np.abs(a["force_tangential_N"] + b["force_tangential_N"]).max() <= tol
    assert (a["n_broken"] == b["n_broken"]).all()
