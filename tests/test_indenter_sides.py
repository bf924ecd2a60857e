"""The indenter as a body: a front face and two sides (issue 9 item 3).

On main (60adc73) the indenter was its front face alone: a node beside it that passed the
front's plane and then slid into its span was caught as if from the front and moved onto it
by up to 0.5 h, which created energy (10 m x 6 m sheets, 2.5 m indenter, 0.3 m/s, 15 s:
explicit seeds 1-5 and hht-newton seeds 1-2 ``diverged``, hht seed 1 ``ok`` with +499 J
created where the wall's residual stays <= 0). Checked here:

- kernels: a node driven laterally into a side is caught on that side, at its position,
  with the impact loss of its lateral velocity only (fails on main: moved 0.3 m to the
  front); the corner cases (a node on a side's line behind the front's plane, a face node
  reaching the front's line near a corner, a contact node sliding past a face's end, a
  candidate beside a corner); the forces in the front face's frame;
- runs: the scene above ends ``ok`` with its energy residual within the wall's on the
  same sheet (explicit, hht, hht-newton; fail on main); every contact node on the face it
  is counted against at every step (fails on main: nodes kept on the front's line past its
  end); an indenter wider than the sheet gives the wall's force history bit for bit until
  the ice reaches past the front's ends (passes on main too: the force's meaning kept); a
  spring-mounted indenter keeps its books (alpha = 0); the compiled loops give the Python
  loop's bits with side contacts.
"""
from __future__ import annotations

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.contact import structure as cs
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import simulate

L, W, WIDTH, V = 10.0, 6.0, 2.5, 0.3  # the sheet, the indenter's width, the push (m, m/s)


def cfg_for(kind, integrator, end_time, *extra, width=WIDTH):
    ov = [f"sheet.length_m={L}", f"sheet.width_m={W}", f"structure.kind={kind}",
          f"loading.end_time_s={end_time}", f"solver.integrator={integrator}",
          "solver.n_snapshots=0", "solver.record_every=1", *extra]
    if kind == "indenter":
        ov.append(f"structure.width_m={width}")
    return resolve_config({}, ov)


def run(kind, integrator, seed, end_time, *extra, width=WIDTH, observer=None, compiled=None):
    cfg = cfg_for(kind, integrator, end_time, *extra, width=width)
    sc = build_scene(cfg, sample_sheet(cfg, seed), V)
    return sc, simulate(sc, raise_on_divergence=False, observer=observer, compiled=compiled)


def indenter(width=2.0, face_x=10.0, sheet_width=6.0):
    # sides 1.5 x 6 + 10 = 19 m long (make_structure's default)
    return cs.make_structure("indenter", face_x_m=face_x, width_m=sheet_width,
                             structure_width_m=width)


# -- the body and its kernels -------------------------------------------------------------------
def test_indenter_is_a_front_and_two_sides():
    st = indenter()
    seg, n = st.segments_m, st.normals
    assert seg.shape == (3, 2, 2)
    np.testing.assert_array_equal(seg[0], [[10.0, 2.0], [10.0, 4.0]])  # the front, first
    np.testing.assert_array_equal(n[0], [-1.0, 0.0])
    np.testing.assert_array_equal(seg[1], [[10.0, 2.0], [29.0, 2.0]])  # along the push
    np.testing.assert_array_equal(n[1], [0.0, -1.0])  # pointing away from the body
    np.testing.assert_array_equal(seg[2], [[10.0, 4.0], [29.0, 4.0]])
    np.testing.assert_array_equal(n[2], [0.0, 1.0])
    for kind in ("wall", "inclined"):  # unchanged: one segment
        assert cs.make_structure(kind, face_x_m=10.0, width_m=6.0,
                                 angle_deg=10.0).segments_m.shape == (1, 2, 2)


def _one_node(x, v, st, mu=0.0, mass=10.0):
    """update_contacts on one free candidate node at x with velocity v; returns the node's
    state, segment, position, velocity and the out row."""
    X = np.array([x], float)
    Vv = np.array([v], float)
    a = np.zeros((1, 2))
    f = np.zeros((1, 2))
    state = np.zeros(1, np.int8)
    seg = np.full(1, -1, np.int32)
    out = np.zeros(6)
    cs.update_contacts(X, Vv, a, f, np.array([mass]), np.array([0]), 1, state, seg,
                       np.zeros(1), np.zeros(1), st.segments_m, st.normals, mu, 0.5, out)
    return state[0], seg[0], X[0], Vv[0], out


def test_a_node_driven_into_a_side_is_caught_on_it():
    """Beside the indenter, 0.3 m past the front's plane, moving laterally into the upper
    side (y = 4) by 1 mm: put back on the side, x unchanged, its lateral velocity removed
    and booked as impact loss, its push-direction velocity kept. On main it was caught on
    the front and moved 0.3 m to x = 10 (energy created)."""
    m = 10.0
    state, seg, x, v, out = _one_node((10.3, 3.999), (0.3, -0.5), indenter(), mass=m)
    assert state == cs.SLIP and seg == 2
    np.testing.assert_allclose(x, [10.3, 4.0], rtol=0, atol=1e-14)  # round-off of g
    np.testing.assert_array_equal(v, [0.3, 0.0])
    assert out[2] == pytest.approx(1e-3, rel=1e-9)  # penetration: the lateral 1 mm
    assert out[3] == pytest.approx(0.5 * m * 0.5 ** 2, rel=1e-12)  # impact: v_y only
    assert out[5] == 1


def test_nodes_on_a_face_line_are_not_caught_behind_another():
    st = indenter()
    # slid past the front's corner along the upper side's line: on the side, not behind
    # the front (it was moved 0.037 m onto the front when taken as inside)
    state, _, x, _, out = _one_node((10.037, 4.0), (0.2, 0.0), st)
    assert state == cs.FREE and out[2] == 0.0
    np.testing.assert_array_equal(x, [10.037, 4.0])
    # a face node reaching the front's line near a corner (round-off behind it, 0.1 m
    # inside the side's line): on the front, caught there with its round-off put back
    state, seg, x, v, _ = _one_node((10.0 + 1e-15, 3.9), (0.3, 0.0), st)
    assert state == cs.SLIP and seg == 0 and x[0] == 10.0 and v[0] == 0.0
    # behind both faces, 1 mm into the front and 0.1 m into the side: the front
    state, seg, x, _, _ = _one_node((10.001, 3.9), (0.3, 0.0), st)
    assert seg == 0 and x[0] == pytest.approx(10.0, abs=1e-14) and x[1] == 3.9
    # beside the indenter, in front of the side: free
    assert _one_node((10.2, 4.3), (0.3, -0.1), st)[0] == cs.FREE


def test_a_contact_node_past_a_face_end_is_released():
    """A node slipping along the front that passed its upper end (y > 4) has left the
    face: released (on main it stayed in contact with the front's line)."""
    st = indenter()
    X = np.array([[10.0, 4.01], [10.0, 3.5]])
    zeros = np.zeros((2, 2))
    state = np.array([cs.SLIP, cs.SLIP], np.int8)
    seg = np.zeros(2, np.int32)
    f = np.array([[1.0e3, 0.0], [1.0e3, 0.0]])  # both pressed onto the front
    out = np.zeros(6)
    cs.update_contacts(X, zeros.copy(), zeros.copy(), f, np.ones(2), np.array([0, 1]), 2,
                       state, seg, np.ones(2), np.zeros(2), st.segments_m, st.normals, 0.0,
                       0.5, out)
    assert state.tolist() == [cs.FREE, cs.SLIP]
    assert out[0] == pytest.approx(1.0e3) and out[5] == 1


def test_candidates_include_nodes_beside_a_corner():
    """A node 0.5 m before and 0.5 m beside the front's corner projects onto no face, yet
    can reach the indenter before the candidates are refreshed (a node moves margin/2,
    1 m here, between refreshes): it is a candidate. On main it was not, and on a 10 m x
    6 m sheet such a node entered the body 0.09 m deep unseen and was then moved out."""
    st = indenter()
    x = np.array([[9.5, 4.5], [9.5, 3.0], [7.0, 3.0], [12.0, 6.1], [12.0, 4.3]])
    out = np.empty(5, np.int64)
    n = cs.find_candidates(x, np.ones(5, bool), st.segments_m, st.normals, 2.0, out)
    assert out[:n].tolist() == [0, 1, 4]


def test_friction_on_a_side_is_along_x():
    """A node slipping along the upper side (+x, slip_sign -1 along t = (-1, 0)) feels
    Coulomb friction mu lambda_n against its slip, along -x; on the lower side (t = (1, 0),
    slip_sign +1) the same."""
    st = indenter()
    f = np.zeros((2, 2))
    cs.friction_forces(np.array([0, 1]), 2, np.array([cs.SLIP, cs.SLIP], np.int8),
                       np.array([2, 1], np.int32), st.normals, np.array([-1.0, 1.0]),
                       np.array([100.0, 100.0]), 0.3, f)
    np.testing.assert_allclose(f, [[-30.0, 0.0], [-30.0, 0.0]], rtol=0, atol=1e-12)


def test_pictures_draw_the_three_faces():
    from icelattice.plotting import structure_segments_for_sheet

    cfg = cfg_for("indenter", "explicit", 1.0)
    segs = structure_segments_for_sheet(cfg, sample_sheet(cfg, 1))
    assert segs.shape == (3, 2, 2)
    np.testing.assert_allclose(segs[0, :, 1], [1.75, 4.25])  # the front, uncut
    np.testing.assert_allclose(segs[1:, :, 1], [[1.75, 1.75], [4.25, 4.25]])


@pytest.mark.parametrize("s, ln, lt, expect", [
    (0, 5.0, 2.0, (5.0, -2.0)),    # the front: (lambda_n, -lambda_t) as before
    (2, 5.0, 2.0, (2.0, 5.0)),     # upper side: its friction pushes along x, its
    (1, 5.0, 2.0, (-2.0, -5.0)),   # normal force is lateral (along the front's tangent)
])
def test_forces_in_the_front_face_frame(s, ln, lt, expect):
    """The ice's force on the structure, -(ln n_s + lt t_s), along -n_0 (push) and t_0:
    front n_0 = (-1, 0), t_0 = (0, -1); upper side n = (0, 1), t = (-1, 0); lower side
    n = (0, -1), t = (1, 0)."""
    st = indenter()
    got = _front_frame(st.normals, s, ln, lt)
    assert got == pytest.approx(expect, abs=1e-15)


def _front_frame(normals, s, ln, lt):
    from numba import njit

    @njit
    def call(normals, s, ln, lt):
        return cs.front_frame(normals, s, ln, lt)

    return call(normals, s, ln, lt)


# -- runs: energy, positions, forces ------------------------------------------------------------
#: The wall runs of six sheets of this scene (seeds 1-6, 15 s) kept a residual of at most
#: 0.046 J per J of impact loss (explicit; HHT's residual stays <= 0, its numerical
#: dissipation): an indenter run may add as much per J of its own impact loss.
RESIDUAL_PER_IMPACT = 0.05


@pytest.mark.parametrize("integrator, seed", [("explicit", 4), ("hht", 1), ("hht-newton", 1)])
def test_flow_around_the_indenter_creates_no_energy(integrator, seed):
    """Main: explicit seed 4 diverged at 9.2 s (1.1e5 J created), hht seed 1 ended ok with
    +499 J (bound 11 J), hht-newton seed 1 diverged at 2.9 s. Now each ends ok, its largest
    residual within the wall's on the same sheet plus RESIDUAL_PER_IMPACT x its impact loss
    (measured: 144 J against 109 + 150 J explicit; 0 J HHT)."""
    _, wall = run("wall", integrator, seed, 15.0)
    _, ind = run("indenter", integrator, seed, 15.0)
    assert wall.status == "ok"
    assert ind.status == "ok", ind.error
    h, hw = ind.history, wall.history
    bound = max(hw.energy_residual_J.max(), 0.0) + RESIDUAL_PER_IMPACT * h.impact_dissipated_J.iloc[-1]
    assert h.energy_residual_J.max() <= bound
    assert h.max_penetration_m.max() < 0.01  # v dt x a few, never the teleport of 0.1-0.5 h


@pytest.mark.parametrize("integrator", ["explicit", "hht"])
def test_every_contact_node_is_on_its_face(integrator):
    """At every step each node counted in contact lies on its segment: within the segment's
    span and on its line (1e-9 m; round-off ~1e-14 m). Side contacts occur. Main: nodes
    slid past the front's end stayed in contact with its line (0.1-0.5 m off the face)."""
    worst = [0.0, 0.0]
    sides = [0]

    def obs(step, s, m):
        for i in np.flatnonzero(m.cstate != cs.FREE):
            k = m.cseg[i]
            p0, p1 = m.segments[k]
            d = p1 - p0
            tpar = (s.x[i] - p0) @ d / (d @ d)
            worst[0] = max(worst[0], abs((s.x[i] - p0) @ m.normals[k]))
            worst[1] = max(worst[1], -tpar * np.sqrt(d @ d), (tpar - 1.0) * np.sqrt(d @ d))
            sides[0] += k != 0

    _, r = run("indenter", integrator, 2, 5.0, observer=obs)
    assert worst[0] <= 1e-9 and worst[1] <= 1e-9
    assert r.status == "ok", r.error
    assert sides[0] > 0


@pytest.mark.parametrize("integrator", ["explicit", "hht"])
def test_an_indenter_wider_than_the_sheet_gives_the_wall_force(integrator):
    """An indenter 0.5 m wider than the sheet on each side: the same contact as the wall's
    until a node reaches a side or passes the front's end, so force_normal_N and
    force_tangential_N equal the wall's bit for bit up to then (measured: from step 1173
    or later, after the peak), the peak included."""
    first = [None]

    def obs(step, s, m):
        if first[0] is None:
            on_side = np.any((m.cstate != cs.FREE) & (m.cseg != 0))
            y0, y1 = m.segments[0, :, 1].min(), m.segments[0, :, 1].max()
            beyond = np.any((s.x[:, 1] < y0) | (s.x[:, 1] > y1))
            if on_side or beyond:
                first[0] = step

    _, wall = run("wall", integrator, 1, 3.0)
    _, ind = run("indenter", integrator, 1, 3.0, width=W + 1.0, observer=obs)
    assert wall.status == ind.status == "ok"
    k = first[0] if first[0] is not None else len(wall.history)
    hw, hi = wall.history.iloc[:k], ind.history.iloc[:k]
    assert k > 1000 and hw.force_normal_N.max() > 1e5
    np.testing.assert_array_equal(hi.force_normal_N.to_numpy(), hw.force_normal_N.to_numpy())
    np.testing.assert_array_equal(hi.force_tangential_N.to_numpy(),
                                  hw.force_tangential_N.to_numpy())
    assert ind.summary["peak_force_N"] == wall.summary["peak_force_N"]


SPRING = ("structure.mount=spring", "structure.mass_kg=2e4", "structure.stiffness_N_m=5e6",
          "structure.damping_ratio=0.05")


@pytest.mark.parametrize("integrator", ["explicit", "hht"])
def test_a_spring_mounted_indenter_keeps_its_books(integrator):
    """The indenter on a spring (all three faces move together along x), alpha = 0: the
    books close within 1 % of the energy put in, as the spring-mounted wall's tests
    (test_spring_mount.py), every contact node on its moving face (1e-9 m), side contacts
    occur and the structure moves."""
    worst = [0.0]
    sides = [0]

    def obs(step, s, m):
        for i in np.flatnonzero(m.cstate != cs.FREE):
            g, k = cs.gap_to_segments(s.x[i, 0], s.x[i, 1], m.segments, m.normals, 1.0)
            worst[0] = max(worst[0], abs(g) if k == m.cseg[i] else np.inf)
            sides[0] += m.cseg[i] != 0

    _, r = run("indenter", integrator, 2, 5.0, *SPRING, "solver.alpha=0", observer=obs)
    assert worst[0] <= 1e-9
    assert r.status == "ok", r.error
    h = r.history
    assert sides[0] > 0 and h.structure_displacement_m.abs().max() > 1e-3
    put_in = float((h.external_work_J + h.initial_energy_J).abs().max())
    assert np.abs(h.energy_residual_J).max() < 0.01 * put_in


@pytest.mark.parametrize("integrator, extra", [("explicit", ()), ("hht", ()),
                                               ("explicit", SPRING), ("hht", SPRING)],
                         ids=["explicit", "hht", "explicit-spring", "hht-spring"])
def test_compiled_loop_gives_the_python_bits_with_side_contacts(integrator, extra):
    sides = [0]

    def obs(step, s, m):
        sides[0] += int(np.sum((m.cstate != cs.FREE) & (m.cseg != 0)))

    _, ref = run("indenter", integrator, 2, 4.0, *extra, observer=obs)
    _, fast = run("indenter", integrator, 2, 4.0, *extra)
    assert sides[0] > 0
    num = ref.history.select_dtypes("number").columns
    np.testing.assert_array_equal(fast.history[num].to_numpy(), ref.history[num].to_numpy())
