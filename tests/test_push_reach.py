"""The pushed edge must stop short of the structure (audit of stop 22).

The pushed edge is prescribed: it moves at the ice velocity whatever the force. On main
(7c664a2) nothing bounded its travel by the room in front of it, so a sheet shorter than
the push (a 2 m x 2 m sheet at the default ``loading.displacement_m`` = 2.5 m, 0.5 m/s)
drove its edge 0.5 m through the wall: every integrator ended ``ok`` with pushed nodes
0.50 m inside the structure (the contact books do not see prescribed nodes, so the energy
residual stayed < 1e-3) and a peak force of 3.5 MN from the ice crushed to nothing.

Now a run whose edge travel (``loading.displacement_m``, or ``v x loading.end_time_s``) is
not less than the edge's clearance to the structure is refused before anything runs, with
one line naming the keys and the allowed range: exactly by :func:`simulate` (the steps it
would run; the sheet's pushed nodes against the structure's faces: every kind,
orientation and face shape; scenes without structure contact, such as the bare-lattice
tests', are not checked), and from the config alone by the pre-flight (``sheet.length_m +
loading.gap_m``: ``icelattice run``/``run-batch`` and the workflow, when it is read).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from icelattice.config import ConfigError, resolve_config
from icelattice.preflight import PreflightError, estimate_run, check, study_estimate
from icelattice.sampling import sample_sheet
from icelattice.scene import (build_scene, pushed_edge_clearance_m, refuse_push_into_structure,
                             structure_for_sheet)
from icelattice.sheet import ROLE_PUSHED
from icelattice.simulate import simulate


def cfg_of(*ov):
    return resolve_config({}, ["solver.integrator=explicit", *ov])


def test_a_push_longer_than_the_sheet_is_refused():
    """Main: ran ``ok`` with pushed nodes 0.50 m inside the wall (every integrator)."""
    cfg = cfg_of("sheet.length_m=2", "sheet.width_m=2")
    sc = build_scene(cfg, sample_sheet(cfg, 1), 0.5)
    with pytest.raises(ConfigError, match=r"pushed edge would move 2\.5 m .*allowed < 2 m of "
                                          r"travel \(an end time < 4 s at v = 0\.5 m/s\)") as exc:
        simulate(sc)
    assert "\n" not in str(exc.value)
    # a run of fewer steps that stop short of the wall goes ahead (3,000 steps: 1.44 m)
    assert simulate(sc, n_steps=3000).status == "ok"


def test_an_end_time_driving_the_edge_into_the_structure_is_refused():
    """4 m sheet, 0.5 m/s for 9 s: 4.5 m of travel against 4 m of room (allowed: an end time
    below 8 s); at 0.4 m/s the same 9 s move the edge 3.6 m, short of the wall."""
    cfg = cfg_of("sheet.length_m=4", "sheet.width_m=3", "loading.end_time_s=9")
    with pytest.raises(ConfigError, match=r"move 4\.5 m .*allowed < 4 m of travel \(an end "
                                          r"time < 8 s"):
        simulate(build_scene(cfg, sample_sheet(cfg, 1), 0.5))
    sc = build_scene(cfg, sample_sheet(cfg, 1), 0.4)
    assert simulate(sc, n_steps=10).status == "ok"
    refuse_push_into_structure(sc, int(math.ceil(sc.end_time_s / sc.dt_s - 1e-9)))  # no raise


def test_scenes_without_structure_contact_are_not_checked():
    """The bare-lattice scenes of the dynamics tests (contact off) keep running any length."""
    cfg = cfg_of("sheet.length_m=2", "sheet.width_m=2")
    sc = build_scene(cfg, sample_sheet(cfg, 1), 0.5)
    sc.contact_enabled = False
    sc.end_time_s = 0.01
    refuse_push_into_structure(sc, 10**6)  # 480 m of travel, no structure: no raise


@pytest.mark.parametrize("extra", [
    (), ("structure.kind=inclined", "structure.angle_deg=20"),
    ("structure.kind=indenter", "structure.width_m=1.5"), ("sheet.orientation=x",),
    ("sheet.flat_faces=false",), ("loading.gap_m=0.3", "loading.initial_motion=sheet"),
], ids=["wall", "inclined", "indenter", "orientation-x", "rough-faces", "gap-sheet"])
def test_clearance_is_the_room_in_front_of_the_pushed_nodes(extra):
    """Checked against an independent computation: march every pushed node along +x in
    steps of 1 mm and take the first step at which it is behind a face it projects onto
    (an indenter's front only: its sides are parallel to the push). The clearance is that
    distance to within the 1 mm step; for the flat faces with a wall it is the sheet's
    length plus the gap."""
    cfg = cfg_of("sheet.length_m=5", "sheet.width_m=4", *extra)
    sh = sample_sheet(cfg, 2)
    st = structure_for_sheet(cfg, sh)
    got = pushed_edge_clearance_m(sh, st)
    pushed = sh.positions_m[sh.role == ROLE_PUSHED]
    step = 1e-3
    best = math.inf
    for x, y in pushed:
        for k in range(1, 20000):
            px = x + k * step
            hit = False
            for (p0, p1), n in zip(st.segments_m, st.normals):
                if abs(n[0]) < 1e-12:
                    continue  # parallel to the push
                d = p1 - p0
                t = ((px - p0[0]) * d[0] + (y - p0[1]) * d[1]) / (d @ d)
                if 0.0 <= t <= 1.0 and (px - p0[0]) * n[0] + (y - p0[1]) * n[1] <= 0.0:
                    hit = True
            if hit:
                best = min(best, k * step)
                break
    assert got == pytest.approx(best, abs=step)
    if not extra or extra[0] == "loading.gap_m=0.3":
        gap = 0.3 if extra else 0.0
        assert got == pytest.approx(5.0 + gap, abs=1e-12)


def test_the_paper_scene_and_short_pushes_are_unchanged():
    """The paper's 70 m sheet pushed 2.5 m (67.5 m of room left) passes, and so does a push
    that stops 1 cm short of the wall (plus the last step's v dt = 0.5 mm)."""
    for ov, v in (((), 0.1), (("sheet.length_m=4", "sheet.width_m=3",
                               "loading.displacement_m=3.99"), 0.5)):
        cfg = cfg_of(*ov)
        sc = build_scene(cfg, sample_sheet(cfg, 1), v)
        refuse_push_into_structure(sc, int(math.ceil(sc.end_time_s / sc.dt_s - 1e-9)))
        check(estimate_run(cfg, v), cfg)


def test_the_preflight_refuses_it_from_the_config():
    """Without a sheet: sheet.length_m + loading.gap_m is the room; a study with one such
    velocity is refused as a whole (the workflow's pre-flight when it is read)."""
    cfg = cfg_of("sheet.length_m=2", "sheet.width_m=2", "loading.gap_m=0.2",
                 "loading.end_time_s=5", "study.velocities_m_s=[0.1, 0.5]")
    check(estimate_run(cfg, 0.1), cfg)  # 0.5 m of 2.2 m
    with pytest.raises(PreflightError, match=r"loading\.end_time_s' = 5 at v = 0\.5 m/s\).*"
                                             r"allowed < 2\.2 m of travel \(an end time < 4\.4 s"):
        check(estimate_run(cfg, 0.5), cfg)  # 2.5 m of 2.2 m
    with pytest.raises(PreflightError, match="pushed edge"):
        study_estimate(cfg)
