"""Scene building: the paper's loading and time step (section 4, eq. 20), config values
reaching the scene, and the structure kinds (wall, indenter, inclined) facing the sheet."""
from __future__ import annotations

import math

import numpy as np
import pytest

from icelattice import config as cfg_mod
from icelattice import sampling
from icelattice.material import regular_stiffness
from icelattice.scene import build_scene, critical_time
from icelattice.sheet import ROLE_FACE, ROLE_PUSHED

SMALL = ["sheet.length_m=10", "sheet.width_m=6"]
PAPER_VELOCITIES = [0.1, 0.2, 0.3, 0.4, 0.5]


def small_sheet(cfg, seed=0):
    return sampling.sample_sheet(cfg, np.random.default_rng(seed))


def test_default_study_velocities_are_the_papers():
    assert cfg_mod.defaults()["study"]["velocities_m_s"] == PAPER_VELOCITIES


@pytest.mark.parametrize("v", PAPER_VELOCITIES)
def test_paper_loading_and_time_step(v):
    """Run until the edge has moved 2.5 m (t = 2.5 m / v); dt = T_crit / 10 with
    T_crit = h sqrt(rho / E) (eq. 20): 9.59e-4 s for h = 1 m, rho 920, E 10 MPa."""
    cfg = cfg_mod.resolve_config({}, SMALL)
    s = build_scene(cfg, small_sheet(cfg), v)
    assert s.velocity_m_s == v
    assert s.end_time_s == pytest.approx(2.5 / v, rel=1e-12)
    t_crit = 1.0 * math.sqrt(920.0 / 1.0e7)
    assert s.t_crit_s == pytest.approx(t_crit, rel=1e-12)
    assert s.dt_s == pytest.approx(0.1 * t_crit, rel=1e-12)
    assert s.dt_s == pytest.approx(9.5917e-4, rel=1e-4)
    assert s.initial_motion == "edge"
    assert s.structure.kind == "wall"


@pytest.mark.parametrize("h,dt_factor,E,rho", [(0.5, 0.1, 1.0e7, 920.0), (1.0, 0.05, 2.0e7, 900.0)])
def test_time_step_follows_spacing_and_material(h, dt_factor, E, rho):
    cfg = cfg_mod.resolve_config({}, SMALL + [f"sheet.spacing_m={h}", f"solver.dt_factor={dt_factor}",
                                              f"material.youngs_modulus_Pa={E}",
                                              f"material.density_kg_m3={rho}"])
    s = build_scene(cfg, small_sheet(cfg), 0.2)
    assert s.t_crit_s == pytest.approx(h * math.sqrt(rho / E), rel=1e-12)
    assert s.t_crit_s == pytest.approx(critical_time(h, rho, E), rel=1e-12)
    assert s.dt_s == pytest.approx(dt_factor * h * math.sqrt(rho / E), rel=1e-12)


def test_end_time_overrides_the_displacement():
    cfg = cfg_mod.resolve_config({}, SMALL + ["loading.end_time_s=0.75", "loading.displacement_m=4"])
    s = build_scene(cfg, small_sheet(cfg), 0.4)
    assert s.end_time_s == 0.75
    cfg = cfg_mod.resolve_config({}, SMALL + ["loading.displacement_m=4"])
    assert build_scene(cfg, small_sheet(cfg), 0.4).end_time_s == pytest.approx(10.0)


def test_config_values_reach_the_scene():
    cfg = cfg_mod.resolve_config({}, SMALL + [
        "contact.mu_structure=0.3", "contact.mu_ice=0.2", "contact.lip_stiffness_factor=2",
        "contact.search_skin_factor=0.5", "contact.lip_distance_factor=0.9",
        "solver.integrator=explicit", "solver.alpha=0", "solver.record_every=3",
        "loading.initial_motion=sheet", "sheet.spacing_m=0.5"])
    s = build_scene(cfg, small_sheet(cfg), 0.3)
    assert (s.mu_structure, s.mu_ice) == (0.3, 0.2)
    assert (s.integrator, s.alpha, s.record_every) == ("explicit", 0.0, 3)
    assert s.initial_motion == "sheet"
    assert s.lip_distance_factor == 0.9
    assert s.lip_skin_m == pytest.approx(0.5 * 0.5)
    assert s.k_lip_N_m == pytest.approx(2.0 * regular_stiffness(1.0e7, "paper"))
    assert s.c_lip_N_s_m > 0.0
    assert s.contact_enabled and s.lips_enabled
    assert s.applied_force_N is None


def test_default_scene_is_the_papers():
    cfg = cfg_mod.resolve_config({}, SMALL)
    s = build_scene(cfg, small_sheet(cfg), 0.1)
    assert (s.mu_structure, s.mu_ice) == (0.02, 0.1)  # Table 1
    assert (s.integrator, s.alpha) == ("hht", 0.1)
    assert s.k_lip_N_m == pytest.approx(4 * 1.0e7 / (3 * math.sqrt(3)))  # eq. 3 as printed


# ----------------------------------------------------------------------------- structures

STRUCTURES = [
    ("wall", []),
    ("indenter", ["structure.width_m=2"]),
    ("indenter", ["structure.width_m=3", "structure.center_y_m=1.5"]),
    ("inclined", ["structure.angle_deg=20"]),
    ("inclined", ["structure.angle_deg=-20"]),
    ("inclined", ["structure.angle_deg=20", "structure.center_y_m=0"]),
]
STRUCTURE_IDS = ["wall", "indenter2", "indenter3-off-centre", "inclined+20", "inclined-20",
                 "inclined+20-corner"]


def gaps(structure, x):
    """Signed distance of points x (N, 2) to the first segment's line (> 0 on the ice side)
    and whether each point projects onto the segment."""
    seg, n = structure.segments_m[0], structure.normals[0]
    d = seg[1] - seg[0]
    tpar = ((x - seg[0]) @ d) / (d @ d)
    return (x - seg[0]) @ n, (tpar >= 0.0) & (tpar <= 1.0)


@pytest.mark.parametrize("gap_m", [0.0, 0.5])
@pytest.mark.parametrize("kind,extra", STRUCTURES, ids=STRUCTURE_IDS)
def test_structure_faces_the_sheet(kind, extra, gap_m):
    """The structure stands at the face, gap_m ahead of it along the push direction, normal
    pointing into the ice; no node starts behind it and the nearest node has exactly gap_m
    to travel along +x before it touches."""
    cfg = cfg_mod.resolve_config({}, SMALL + [f"structure.kind={kind}", f"loading.gap_m={gap_m}",
                                              *extra])
    sh = small_sheet(cfg)
    s = build_scene(cfg, sh, 0.3)
    st = s.structure
    assert st.kind == kind
    assert st.segments_m.shape[1:] == (2, 2) and st.normals.shape == (st.segments_m.shape[0], 2)
    np.testing.assert_allclose(np.hypot(*st.normals.T), 1.0)
    seg, n = st.segments_m[0], st.normals[0]
    d = (seg[1] - seg[0]) / np.hypot(*(seg[1] - seg[0]))
    assert abs(d @ n) < 1e-12  # a normal
    centre = sh.positions_m.mean(axis=0)
    assert (centre - seg[0]) @ n > 0.0  # into the ice
    face = sh.positions_m[sh.role == ROLE_FACE]
    face_x = face[:, 0].max()
    assert face_x == pytest.approx(sh.length_m)
    assert (sh.positions_m[sh.role == ROLE_PUSHED][:, 0] == 0.0).all()
    g, on = gaps(st, sh.positions_m)
    assert on.any()
    assert n[0] < 0.0
    travel = g / -n[0]  # distance along +x to the structure
    assert g[on].min() >= -1e-9, (
        f"{kind}: sheet nodes start up to {-g[on].min():.3f} m behind the structure")
    assert travel[on].min() == pytest.approx(gap_m, abs=1e-9)  # touches (gap 0) or gap_m ahead
    yc = cfg["structure"]["center_y_m"]
    yc = sh.width_m / 2 if yc is None else yc
    if kind == "wall":
        assert np.allclose(seg[:, 0], face_x + gap_m)
        assert seg[:, 1].min() <= 0.0 and seg[:, 1].max() >= sh.width_m  # spans the sheet
        np.testing.assert_allclose(n, [-1.0, 0.0])
    elif kind == "indenter":
        assert np.allclose(seg[:, 0], face_x + gap_m)
        assert seg[:, 1].max() - seg[:, 1].min() == pytest.approx(cfg["structure"]["width_m"])
        assert seg[:, 1].mean() == pytest.approx(yc)
        np.testing.assert_allclose(n, [-1.0, 0.0])
    else:
        angle = math.degrees(math.atan2(abs(d[0]), abs(d[1]))) * np.sign(d[0] * d[1])
        assert angle == pytest.approx(cfg["structure"]["angle_deg"])
        # long enough to cover the whole face
        assert on[sh.role == ROLE_FACE].all()


@pytest.mark.parametrize("orientation", ["y", "x"])
def test_indenter_between_face_nodes_is_refused(orientation):
    """Structure contact is node-to-segment, so an indenter narrower than the gap between
    two face nodes and centred between them touches no node: the ice passed through it and
    the run ended "ok" with zero force (the audit of issue 9). build_scene refuses it,
    naming the key and the width needed there; that width builds, with a face node in
    front of the indenter."""
    cfg = cfg_mod.resolve_config({}, SMALL + [f"sheet.orientation={orientation}"])
    sh = small_sheet(cfg)
    face = sh.positions_m[sh.role == ROLE_FACE]
    ys = np.sort(face[:, 1])
    k = int(np.argmax(np.diff(ys)))  # the widest gap between neighbouring face nodes
    yc, gap = float(0.5 * (ys[k] + ys[k + 1])), float(ys[k + 1] - ys[k])
    narrow = ["structure.kind=indenter", f"structure.center_y_m={yc!r}",
              f"structure.width_m={0.5 * gap!r}"]
    with pytest.raises(ValueError, match=r"structure\.width_m = .* no face node .* at least"):
        build_scene(cfg_mod.resolve_config(cfg, narrow), sh, 0.3)
    need = float(2.0 * np.min(np.abs(face[:, 1] - yc)))
    assert need == pytest.approx(gap, rel=1e-9)  # midway: half the gap on each side
    ok = cfg_mod.resolve_config(cfg, narrow[:2] + [f"structure.width_m={need!r}"])
    st = build_scene(ok, sh, 0.3).structure
    g, on = gaps(st, face)
    assert on.any() and g[on].min() == pytest.approx(0.0, abs=1e-9)  # a face node touches it


@pytest.mark.parametrize("kind,extra", [("wall", []), ("indenter", ["structure.width_m=3"])])
def test_a_translated_sheet_meets_the_same_structure(kind, extra):
    """The whole scene moved by (100 m, 50 m) (a sheet file of another code need not start at
    the origin): the structure is placed from the sheet's own nodes, so the force history is
    the untranslated one. Before the fix the wall (centred at y = W/2, spanning 1.5 W + 10 m)
    missed a sheet at y in [50, 58] m: zero force, the ice passed through, status ok.
    Tolerance: coordinates of O(100 m) round at ~1e-14 m, relative ~1e-13 of the element
    deformations (~1e-2 m); measured 3e-11 of the peak after 417 steps of a breaking sheet
    (93 breaks); 1e-8 of the peak leaves a wide margin and is far below any physical
    difference. n_contacts is not compared: face nodes reach the wall's line to within
    1e-15 m (round-off) at the first touch, caught or not with forces of 1e-5 N."""
    import copy

    from icelattice.simulate import simulate

    cfg = cfg_mod.resolve_config({"sheet": {"length_m": 12.0, "width_m": 8.0},
                                  "contact": {"mu_structure": 0.1},
                                  "loading": {"end_time_s": 0.4},
                                  "solver": {"integrator": "explicit", "record_every": 1,
                                             "n_snapshots": 0}},
                                 [f"structure.kind={kind}", *extra])
    sheet = sampling.sample_sheet(cfg, 3)
    moved = copy.deepcopy(sheet)
    moved.positions_m = sheet.positions_m + np.array([100.0, 50.0])
    a = simulate(build_scene(cfg, sheet, 0.5)).history
    b = simulate(build_scene(cfg, moved, 0.5)).history
    peak = a["force_normal_N"].max()
    assert peak > 1e5 and a["n_broken"].iloc[-1] > 10
    for col in ("force_normal_N", "force_tangential_N"):
        assert np.abs(a[col] - b[col]).max() <= 1e-8 * peak, col
    assert (a["n_broken"] == b["n_broken"]).all()
