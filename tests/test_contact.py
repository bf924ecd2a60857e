"""Contact verification: rigid-structure contact (paper section 3.1, eqs. 8-15) and crack lips
(section 2.2, eq. 7), against analytic results and balance laws.

- a rigid block on the wall: Coulomb stick (|T| < mu N), slip at (T - mu N)/M, deceleration
  at mu N / M and stop, release when the press force is reversed;
- no penetration beyond 1e-3 h on paper-like scenes (wall, inclined wall, indenter);
- the contact force closes the momentum balance of the sheet (integrated impulse);
- with alpha = 0 the energy books close within 1 % with friction and crack-lip contact on;
- crack lips: fragments do not pass through each other, momentum is conserved, lips never
  pull, Coulomb friction between fragments takes mu x the normal impulse.

Tolerances come from the numerics: e.g. one free step ``a dt^2`` before a contact is
caught, ``v_max dt`` for the penetration, CG tolerance for conserved momentum.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from icelattice import config as cfg_mod
from icelattice import sampling
from icelattice.contact import structure as cs
from icelattice.contact.lips import lip_forces
from icelattice.geometry import triangular_lattice
from icelattice.material import regular_stiffness
from icelattice.model import Model
from icelattice.scene import build_scene
from icelattice.sheet import ROLE_FACE, ROLE_FREE, ROLE_PUSHED, Sheet
from icelattice.simulate import initial_state, make_integrator, simulate

H = 1.0
CFG = cfg_mod.resolve_config({}, [])
INTEGRATORS = [("hht", 0.0), ("hht", 0.1), ("hht-newton", 0.0), ("explicit", 0.0)]
INTEGRATOR_IDS = [f"{i}-a{a:g}" for i, a in INTEGRATORS]


# ----------------------------------------------------------------------------- helpers

def make_sheet(pos, elements, *, mass=100.0, k=1.0e7, c=0.0, role=ROLE_FACE, dl_lim=1e9):
    """A hand-made lattice: (N, 2) positions, (E, 2) elements; unbreakable by default."""
    pos = np.asarray(pos, float)
    el = np.asarray(elements, dtype=np.int32).reshape(-1, 2)
    n, e = len(pos), len(el)
    d = pos[el[:, 1]] - pos[el[:, 0]]
    role = np.broadcast_to(np.asarray(role, dtype=np.int8), (n,)).copy()
    return Sheet(pos, np.broadcast_to(mass, (n,)).astype(float), role, el,
                 np.broadcast_to(k, (e,)).astype(float), np.broadcast_to(c, (e,)).astype(float),
                 np.hypot(d[:, 0], d[:, 1]), np.broadcast_to(dl_lim, (e,)).astype(float),
                 np.zeros(e, bool), length_m=float(np.ptp(pos[:, 0]) + H),
                 width_m=float(np.ptp(pos[:, 1]) + H), spacing_m=H)


# A rigid-ish block: a column of 3 nodes (100 kg each) standing on the wall x = 0, joined by
# stiff elements along the wall; pressed by N and pushed along +y by T on every node.
BLOCK_N, BLOCK_M, MU, DT = 3, 100.0, 0.3, 1.0e-3
PRESS = 1000.0  # N per node


def block_scene(integrator, alpha, mu=MU, fy=0.0, fx=PRESS):
    sh = make_sheet([[0.0, float(i)] for i in range(BLOCK_N)],
                    [(i, i + 1) for i in range(BLOCK_N - 1)], mass=BLOCK_M)
    s = build_scene(CFG, sh, 0.1)
    s.lips_enabled = False
    s.mu_structure = mu
    s.integrator, s.alpha, s.dt_s = integrator, alpha, DT
    s.record_every = 1
    s.applied_force_N = np.tile([fx, fy], (BLOCK_N, 1)).astype(float)
    return s


def wall_frame(scene):
    """(normal into the ice, tangent t = (-n_y, n_x)) of the first structure segment."""
    n = scene.structure.normals[0]
    return n, np.array([-n[1], n[0]])


def trajectories(result, n_nodes):
    """Node positions (steps+1, N, 2) from a run with one snapshot per step."""
    sn = result.snapshots[~result.snapshots.is_peak]
    steps = sn.step.values.reshape(-1, n_nodes)[:, 0]
    assert np.array_equal(steps, np.arange(steps.size)), "need a snapshot at every step"
    return np.stack([sn.x_m.values, sn.y_m.values], -1).reshape(-1, n_nodes, 2)


def run_every_step(scene, n_steps, **kw):
    scene.record_every = 1
    scene.n_snapshots = n_steps + 1
    return simulate(scene, n_steps=n_steps, **kw)


def drive(scene, n_steps, force_at, v0=None):
    """Step ``scene`` exactly as ``simulate`` does, with the applied nodal forces of step k
    set to ``force_at(k)`` (N, 2) (simulate only has constant forces). Returns per step
    (t, contact_out (Fn, Ft, pen, impact, stick, nc), x, v, contact state)."""
    if scene.applied_force_N is None:
        scene.applied_force_N = np.zeros((scene.sheet.n_nodes, 2))
    model = Model(scene, implicit=scene.integrator != "explicit")
    integ = make_integrator(scene, model)
    s = initial_state(scene, model, None, v0)
    model.f_applied[:] = force_at(0)
    terms = model.total_force(s.x, s.v, s.f, step=0, t=0.0)
    model.refresh_candidates(s.x, force=True)
    terms = integ.init(s, terms) or terms
    rows = []
    for k in range(1, n_steps + 1):
        model.f_applied[:] = force_at(k)
        terms = integ.step(s, k, terms)
        model.refresh_candidates(s.x)
        out = model.update_contacts(s).copy()
        integ.after_contact(s)
        rows.append((s.t, out, s.x.copy(), s.v.copy(), model.cstate.copy()))
    return rows


# ----------------------------------------------------------------------------- 1. block on the wall

@pytest.mark.parametrize("integrator,alpha", INTEGRATORS, ids=INTEGRATOR_IDS)
def test_block_sticks_below_the_friction_limit(integrator, alpha):
    """T = 0.5 mu N: the block sticks; the structure carries N and T (static equilibrium)."""
    T = 0.5 * MU * PRESS
    s = block_scene(integrator, alpha, fy=T)
    n_steps = 300
    r = run_every_step(s, n_steps)
    h = r.history
    X = trajectories(r, BLOCK_N)
    nrm, tan = wall_frame(s)
    load = s.applied_force_N.sum(axis=0)  # in equilibrium the structure carries all of it
    tail = h.iloc[5:]
    assert (tail.n_contacts == BLOCK_N).all()
    np.testing.assert_allclose(tail.force_normal_N, -load @ nrm, rtol=1e-9)
    np.testing.assert_allclose(tail.force_tangential_N, load @ tan, rtol=0.01)
    # tangential displacement: at most the single free step before the contact is caught
    dy = X[:, :, 1] - X[0, :, 1]
    assert np.abs(dy).max() <= (T / BLOCK_M) * DT**2
    np.testing.assert_allclose(X[-1, :, 1], X[3, :, 1], atol=1e-12)
    assert np.abs(X[:, :, 0]).max() <= (PRESS / BLOCK_M) * DT**2  # on the wall


@pytest.mark.parametrize("integrator,alpha", INTEGRATORS, ids=INTEGRATOR_IDS)
def test_block_slides_above_the_friction_limit(integrator, alpha):
    """T = 2 mu N: slip with a = (T - mu N)/M; friction force mu N along the slip."""
    T = 2.0 * MU * PRESS
    s = block_scene(integrator, alpha, fy=T)
    n_steps = 400
    r = run_every_step(s, n_steps)
    h = r.history
    X = trajectories(r, BLOCK_N)
    t = h.time_s.values
    a_exact = (T - MU * PRESS) / BLOCK_M
    sel = t > 0.05
    y = X[:, :, 1].mean(axis=1) - X[0, :, 1].mean()
    a_fit = 2.0 * np.polyfit(t[sel], y[sel], 2)[0]
    assert a_fit == pytest.approx(a_exact, rel=0.01), f"sliding acceleration {a_fit:.4g} m/s^2"
    # y(t) = a (t - t0)^2 / 2 with a start delay t0 of at most 4 steps (free step, catch as
    # sticking, switch to slip); friction acts from the multiplier of the previous step, so
    # the first step may slide without it: at most (mu N / M) dt t of extra travel
    lag = (MU * PRESS / BLOCK_M) * DT * t[-1]
    assert 0.5 * a_exact * (t[-1] - 4 * DT) ** 2 <= y[-1] <= 0.5 * a_exact * t[-1] ** 2 + lag
    tail = h.iloc[10:]
    np.testing.assert_allclose(tail.force_normal_N, BLOCK_N * PRESS, rtol=1e-9)
    nrm, tan = wall_frame(s)
    # ice on the structure: friction drags the structure along the slip (+y)
    np.testing.assert_allclose(tail.force_tangential_N, MU * BLOCK_N * PRESS * (np.array([0, 1]) @ tan),
                               rtol=1e-9)
    assert np.abs(X[:, :, 0]).max() <= (PRESS / BLOCK_M) * DT**2


@pytest.mark.parametrize("integrator,alpha", INTEGRATORS, ids=INTEGRATOR_IDS)
def test_block_with_initial_sliding_velocity_decelerates_and_stops(integrator, alpha):
    """v0 = 1 m/s along the wall, pressed by N only: decelerates at mu N / M, stops after
    v0 M / (mu N) = 0.333 s and 0.1667 m, then sticks."""
    v0y = 1.0
    s = block_scene(integrator, alpha, fy=0.0)
    n_steps = 500
    v0 = np.zeros((BLOCK_N, 2))
    v0[:, 1] = v0y
    r = run_every_step(s, n_steps, v0=v0)
    X = trajectories(r, BLOCK_N)
    t = r.history.time_s.values
    y = X[:, :, 1].mean(axis=1) - X[0, :, 1].mean()
    dec = MU * PRESS / BLOCK_M
    t_stop, d_stop = v0y / dec, v0y**2 / (2 * dec)
    assert y[-1] == pytest.approx(d_stop, rel=0.01), (
        f"the block slid {y[-1]:.4g} m instead of {d_stop:.4g} m")
    sel = (t > 0.02) & (t < t_stop - 0.02)
    acc = 2.0 * np.polyfit(t[sel], y[sel], 2)[0]
    assert acc == pytest.approx(-dec, rel=0.01)
    after = t > t_stop + 3 * DT
    np.testing.assert_allclose(y[after], y[-1], atol=1e-9)  # stuck after stopping


@pytest.mark.parametrize("integrator,alpha", INTEGRATORS, ids=INTEGRATOR_IDS)
def test_block_decelerates_and_sticks_when_the_push_is_removed(integrator, alpha):
    """Slide under T = 2 mu N for 0.2 s, then T = 0: the block decelerates at mu N / M, stops
    when its velocity reaches zero and stays stuck (Ft = 0)."""
    T, k_off = 2.0 * MU * PRESS, 200
    s = block_scene(integrator, alpha)
    rows = drive(s, 600, lambda k: np.tile([PRESS, T if k < k_off else 0.0], (BLOCK_N, 1)))
    t = np.array([r[0] for r in rows])
    vy = np.array([r[3][:, 1].mean() for r in rows])
    y = np.array([r[2][:, 1].mean() for r in rows])
    state = np.array([r[4][:BLOCK_N] for r in rows])
    ft = np.array([r[1][1] for r in rows])
    a_slide, dec = (T - MU * PRESS) / BLOCK_M, MU * PRESS / BLOCK_M
    v_off = vy[k_off - 1]
    # start-up delay of at most 4 steps (free step, catch as sticking, switch to slip)
    assert v_off == pytest.approx(a_slide * t[k_off - 1], abs=4 * a_slide * DT)
    t_stop = t[k_off - 1] + v_off / dec
    i_stop = k_off + int(np.argmax(vy[k_off:] <= 0.0))
    assert abs(t[i_stop] - t_stop) <= 2 * DT, f"stopped at {t[i_stop]:.4f} s, expected {t_stop:.4f} s"
    sel = slice(k_off + 5, i_stop - 2)
    assert np.polyfit(t[sel], vy[sel], 1)[0] == pytest.approx(-dec, rel=0.01)
    # stuck afterwards: sticking state, no tangential force, no motion
    assert (state[i_stop + 2:] == cs.STICK).all()
    np.testing.assert_allclose(ft[i_stop + 2:], 0.0, atol=1e-6)
    np.testing.assert_allclose(y[i_stop + 2:], y[-1], atol=1e-12)


# ----------------------------------------------------------------------------- 3. release

@pytest.mark.parametrize("integrator,alpha", INTEGRATORS, ids=INTEGRATOR_IDS)
def test_contact_releases_when_the_press_force_is_reversed(integrator, alpha):
    """Pressed by N for 0.1 s, then pulled by -N: the contact releases at once (eq. 9: the
    structure cannot pull) and the block leaves the wall at -N/M."""
    k_rev, n_steps = 100, 200
    s = block_scene(integrator, alpha)
    rows = drive(s, n_steps, lambda k: np.tile([PRESS if k < k_rev else -PRESS, 0.0], (BLOCK_N, 1)))
    t = np.array([r[0] for r in rows])
    fn = np.array([r[1][0] for r in rows])
    nc = np.array([r[1][5] for r in rows])
    x = np.array([r[2][:, 0].mean() for r in rows])
    pressed = slice(5, k_rev - 1)
    assert (nc[pressed] == BLOCK_N).all()
    np.testing.assert_allclose(fn[pressed], BLOCK_N * PRESS, rtol=1e-9)
    released = slice(k_rev - 1, None)  # rows[k_rev - 1] is the first step pulled
    assert (nc[released] == 0).all(), f"contacts after the reversal: {nc[released][:5]}"
    assert (fn[released] == 0.0).all()
    # free flight away from the wall: x = -a (t - t_rev - t0)^2 / 2, t0 <= 2 steps
    a = PRESS / BLOCK_M
    dt_free = t[-1] - t[k_rev - 2]  # the pull acts from the start of step k_rev
    assert 0.5 * a * (dt_free - 2 * DT) ** 2 <= -x[-1] <= 0.5 * a * dt_free**2
    assert np.all(np.diff(x[k_rev:]) < 0.0)


def test_drive_matches_simulate():
    """The step driver used above is the time loop of simulate (same contact forces)."""
    T = 2.0 * MU * PRESS
    r = simulate(block_scene("explicit", 0.0, fy=T), n_steps=50)
    rows = drive(block_scene("explicit", 0.0), 50, lambda k: np.tile([PRESS, T], (BLOCK_N, 1)))
    np.testing.assert_allclose(r.history.force_normal_N.values[1:], [q[1][0] for q in rows])
    np.testing.assert_allclose(r.history.force_tangential_N.values[1:], [q[1][1] for q in rows])


# ----------------------------------------------------------------------------- 2. penetration

V_PAPER = 0.5  # the fastest paper velocity: the largest approach speeds
PEN_TOL = 1e-3 * H


@functools.lru_cache(maxsize=None)
def paper_like_run(kind="wall", extra=(), seed=0, end_time_s=1.0, v=V_PAPER, n_snapshots=40):
    """A sampled 10 m x 6 m sheet (default material, dt = T_crit/10) pushed at v."""
    cfg = cfg_mod.resolve_config({}, ["sheet.length_m=10", "sheet.width_m=6",
                                      f"structure.kind={kind}", *extra])
    sh = sampling.sample_sheet(cfg, np.random.default_rng(seed))
    s = build_scene(cfg, sh, v)
    assert s.dt_s == pytest.approx(0.1 * s.t_crit_s)
    s.end_time_s = end_time_s
    s.n_snapshots = n_snapshots
    return s, simulate(s)


def signed_gaps(scene, X):
    """Signed gap (> 0 on the ice side) of positions X (..., 2) to the structure's first
    segment, and whether each point projects onto the segment."""
    seg, n = scene.structure.segments_m[0], scene.structure.normals[0]
    d = seg[1] - seg[0]
    tpar = ((X - seg[0]) @ d) / (d @ d)
    return (X - seg[0]) @ n, (tpar >= 0.0) & (tpar <= 1.0)


def snapshot_positions(result):
    sn = result.snapshots[~result.snapshots.is_peak]
    n = int(sn.node.max()) + 1
    return np.stack([sn.x_m.values, sn.y_m.values], -1).reshape(-1, n, 2)


STRUCTURES = [
    ("wall", ()),
    ("inclined", ("structure.angle_deg=20",)),  # through the face centre (the default)
    ("inclined", ("structure.angle_deg=20", "structure.center_y_m=0")),  # touching at a corner
]


@pytest.mark.parametrize("kind,extra", STRUCTURES, ids=["wall", "inclined20-centre", "inclined20-corner"])
def test_no_penetration_of_the_structure(kind, extra):
    """A node is caught at the end of the step in which it crosses the structure and put
    back on it, so its penetration is at most its own normal motion in that one step.
    Checked step by step (observer): every node that starts a step free is on the ice side,
    and max_penetration_m <= the largest normal step of a free node towards the structure
    (v_n dt: up to 2.8e-3 m here, fragments expelled at up to 2.9 m/s, ~6 x the ice speed;
    an earlier fixed bound of 1e-3 h assumed nodes no faster than eps_c c = 1 m/s, which
    these scenes exceed). No node of any snapshot (taken after the catch) is behind the
    structure beyond 1e-3 h; the force is compressive."""
    s, r = paper_like_run(kind, extra)
    h = r.history
    assert r.status == "ok"
    seg, n = s.structure.segments_m[0], s.structure.normals[0]
    last = {}
    worst = {"start": np.inf, "step": 0.0}

    def obs(step, st, m):
        g = (st.x - seg[0]) @ n
        if last:
            free = last["free"]
            worst["start"] = min(worst["start"], float(last["g"][free].min(initial=np.inf)))
            towards = (last["x"][free] - st.x[free]) @ n
            worst["step"] = max(worst["step"], float(towards.max(initial=0.0)))
        last.update(x=st.x.copy(), g=g, free=(m.cstate == cs.FREE) & m.movable
                    & (np.abs(g) < 1.0))

    s2, _ = paper_like_run(kind, extra)
    r2 = simulate(s2, observer=obs)
    np.testing.assert_array_equal(r2.history.to_numpy(), h.to_numpy())  # same run, same bits
    assert worst["start"] >= -1e-12  # no free node starts a step behind the structure
    assert h.max_penetration_m.max() <= worst["step"] + 1e-12
    g, on = signed_gaps(s, snapshot_positions(r))
    assert g[on].min() >= -PEN_TOL, f"a node is {-g[on].min():.3g} m behind the structure"
    assert (h.force_normal_N >= 0.0).all()
    assert h.force_normal_N.max() > 1e4
    assert h.n_contacts.max() >= 1


@pytest.mark.parametrize("case", ["block-slide", "wall", "inclined20-corner"])
def test_tangential_force_stays_in_the_friction_cone(case):
    """The recorded totals obey |force_tangential_N| <= mu_structure force_normal_N at every
    recorded step. This is only a consequence of the cone: update_contacts reports node
    forces already on it, and nodes sliding to +y and -y cancel in the sum, so this check
    alone would not catch a wrong multiplier; the node-by-node, step-by-step check from
    m a - f is tests/test_friction_cone.py."""
    if case == "block-slide":
        s = block_scene("explicit", 0.0, fy=2.0 * MU * PRESS)
        h = simulate(s, n_steps=100).history
    else:
        s, r = paper_like_run(*{"wall": ("wall", ()),
                                "inclined20-corner": STRUCTURES[2]}[case])
        h = r.history
    excess = h.force_tangential_N.abs() - s.mu_structure * h.force_normal_N
    worst = int(np.argmax(excess.values))
    assert excess.max() <= 0.01 * s.mu_structure * h.force_normal_N.max(), (
        f"{(excess > 1e-9 * h.force_normal_N.max()).sum()} of {len(h)} recorded steps outside "
        f"the cone; worst at t = {h.time_s.iloc[worst]:.4f} s: Ft = "
        f"{h.force_tangential_N.iloc[worst]:.4g} N, mu Fn = "
        f"{s.mu_structure * h.force_normal_N.iloc[worst]:.4g} N")


def test_indenter_no_penetration_and_ice_flows_around():
    """A 2 m indenter on the 6 m face: compressive force, no penetration, and the ice beyond
    the indenter's ends moves on past the structure's plane (not caught)."""
    width = 2.0
    s, r = paper_like_run("indenter", (f"structure.width_m={width}",))
    h = r.history
    assert r.status == "ok"
    assert h.max_penetration_m.max() <= PEN_TOL
    assert (h.force_normal_N >= 0.0).all() and h.force_normal_N.max() > 1e4
    X = snapshot_positions(r)
    seg = s.structure.segments_m[0]
    xw, y0, y1 = seg[0, 0], seg[:, 1].min(), seg[:, 1].max()
    assert y1 - y0 == pytest.approx(width)
    g, on = signed_gaps(s, X)
    inside = (X[..., 1] > y0 + 0.5 * H) & (X[..., 1] < y1 - 0.5 * H)
    assert g[inside].min() >= -PEN_TOL
    beyond = X[-1, :, 0] > xw + 0.1 * H  # moved past the structure's plane at the end
    assert beyond.sum() >= 3, "the ice beside the indenter should have moved on past it"
    ys = X[-1, beyond, 1]
    assert np.all((ys < y0) | (ys > y1)), f"nodes caught behind the indenter at y = {ys}"
    # 1 m/s * 1 s edge travel: the free parts beside the indenter advanced by ~0.5 m
    assert X[-1, beyond, 0].max() > xw + 0.3


# ----------------------------------------------------------------------------- 5. momentum balance

@pytest.mark.parametrize("integrator,alpha",
                         [("hht", 0.1), ("hht", 0.0), ("hht-newton", 0.1), ("explicit", 0.0)],
                         ids=["hht-a0.1", "hht-a0", "hht-newton-a0.1", "explicit"])
def test_contact_force_closes_the_momentum_balance(integrator, alpha):
    """d/dt sum(m v_x) over the movable nodes = R_edge - F_normal, integrated over windows.

    R's impulse is external_work_J / v (the edge moves at v: the work increment is
    v dt (R_n + R_{n+1})/2); the momentum at step midpoints is sum m (x_{n+1} - x_n)/dt
    (exactly (P_n + P_{n+1})/2 for the trapezoidal rule). Checked within 1 % of the
    contact impulse."""
    v, n = V_PAPER, 400
    cfg = cfg_mod.resolve_config({}, ["sheet.length_m=10", "sheet.width_m=6"])
    sh = sampling.sample_sheet(cfg, np.random.default_rng(0))
    s = build_scene(cfg, sh, v)
    s.integrator, s.alpha = integrator, alpha
    r = run_every_step(s, n)
    h = r.history
    assert h.n_broken.iloc[-1] > 0 and h.force_normal_N.max() > 1e5
    X = trajectories(r, sh.n_nodes)[:, :, 0]
    mov = sh.role != ROLE_PUSHED
    p_mid = (X[1:, mov] - X[:-1, mov]) @ sh.mass_kg[mov] / s.dt_s
    fn = h.force_normal_N.values
    i_f = np.concatenate([[0.0], np.cumsum(0.5 * (fn[1:] + fn[:-1]) * s.dt_s)])
    i_r = h.external_work_J.values / v
    net = i_r - i_f
    for a, b in [(0, n - 1), (100, 300), (200, n - 1)]:
        d_p = p_mid[b] - p_mid[a]
        want = 0.5 * (net[b + 1] - net[a + 1] + net[b] - net[a])
        impulse = 0.5 * (i_f[b + 1] - i_f[a + 1] + i_f[b] - i_f[a])
        assert impulse > 0.0
        assert abs(d_p - want) <= 0.01 * impulse, (
            f"window steps {a}-{b}: dP = {d_p:.1f} N s, R - F impulse = {want:.1f} N s, "
            f"contact impulse {impulse:.1f} N s")


# ----------------------------------------------------------------------------- 6. energy

def test_energy_books_close_with_friction_and_lips_at_alpha_0():
    """alpha = 0, mu_structure 0.3, mu_ice 0.1, a breaking sheet: |residual| <= 1 % of the
    work once the work is under way, friction dissipates."""
    s, r = paper_like_run("wall", ("contact.mu_structure=0.3", "contact.mu_ice=0.1",
                                   "solver.alpha=0"), n_snapshots=2)
    assert s.alpha == 0.0 and s.mu_structure == 0.3 and s.mu_ice == 0.1
    h = r.history
    work = h.external_work_J.values + h.initial_energy_J.values
    res = h.energy_residual_J.values
    assert h.n_broken.iloc[-1] > 50 and h.n_lip_contacts.max() > 0
    assert h.friction_dissipated_J.iloc[-1] > 0.0
    assert np.all(np.diff(h.friction_dissipated_J.values) >= -1e-9 * work[-1])
    under_way = work > 0.1 * work[-1]
    rel = np.abs(res[under_way]) / work[under_way]
    assert rel.max() <= 0.01, f"energy residual up to {100 * rel.max():.3f} % of the work"
    assert abs(r.summary["energy_residual_rel"]) <= 0.01


# ----------------------------------------------------------------------------- 4. crack lips

K_REG = regular_stiffness(1.0e7)
FRAG_MASS = 800.0  # kg per node, about rho * sqrt(3)/2 h^2


def two_fragments(*, mirrored, gap, switch=True):
    """Two 3 m x 2.6 m lattice fragments with no element between them.

    ``mirrored``: B is A mirrored about the gap (facing columns aligned node to node, 3 head-on
    pairs at distance ``gap``); otherwise B continues A's lattice with the crack opened by
    ``gap`` beyond the lattice position. ``switch``: add one element of zero stiffness that
    breaks at t = 0 (its lip contact distance is 1 mm, so it never touches anything): the
    lip search only starts after a first break.
    """
    lat = triangular_lattice(3 * math.sqrt(3) / 2, 3.0, H)
    pa = lat.positions_m
    xm = pa[:, 0].max()
    if mirrored:
        pb = np.c_[2 * xm + gap - pa[:, 0], pa[:, 1]]
    else:
        pb = pa + [xm + math.sqrt(3) / 2 * H + gap, 0.0]
    na = len(pa)
    pos = np.vstack([pa, pb])
    el = np.vstack([lat.elements, lat.elements + na])
    k = np.full(len(el), K_REG)
    c = np.full(len(el), 2 * 0.01 * math.sqrt(K_REG * FRAG_MASS / 2))
    sh = make_sheet(pos, el, mass=FRAG_MASS, k=k, c=c, role=ROLE_FREE)
    if switch:
        sh = Sheet(sh.positions_m, sh.mass_kg, sh.role, np.vstack([sh.elements, [[0, 2 * na - 1]]]),
                   np.r_[sh.k_N_m, 1e-9], np.r_[sh.c_N_s_m, 0.0], np.r_[sh.l0_m, 1e-3],
                   np.r_[sh.dl_lim_m, 0.0], np.r_[sh.weak, False], length_m=sh.length_m,
                   width_m=sh.width_m, spacing_m=H)
    return sh, na


def fragment_run(sh, na, mu_ice, v=(1.0, 0.0), n_steps=300, integrator="hht", alpha=0.1):
    s = build_scene(CFG, sh, 0.1)
    s.contact_enabled = False  # no structure: the fragments only meet each other
    s.mu_ice, s.integrator, s.alpha = mu_ice, integrator, alpha
    v0 = np.zeros((sh.n_nodes, 2))
    v0[:na] = v
    r = run_every_step(s, n_steps, v0=v0)
    X = trajectories(r, sh.n_nodes)
    dist = np.linalg.norm(X[:, :na, None, :] - X[:, None, na:, :], axis=-1).min(axis=(1, 2))
    P = np.einsum("tnd,n->td", X[1:] - X[:-1], sh.mass_kg) / s.dt_s
    PA = np.einsum("tnd,n->td", X[1:, :na] - X[:-1, :na], sh.mass_kg[:na]) / s.dt_s
    return s, r, dist, P, PA


@pytest.mark.parametrize("mu_ice", [0.0, 0.5])
def test_fragments_do_not_pass_through_each_other(mu_ice):
    """Two fragments with no element between them, A moving at 1 m/s towards B, nothing
    broken: they must meet through the lips and push apart (min distance > 0.9 h, as with
    the lip search on below), A's front never passing B's back."""
    sh, na = two_fragments(mirrored=False, gap=0.3, switch=False)
    s, r, dist, P, _ = fragment_run(sh, na, mu_ice, n_steps=1500)
    X = trajectories(r, sh.n_nodes)
    overlap = (X[:, :na, 0].max(axis=1) - X[:, na:, 0].min(axis=1)).max()
    assert dist.min() > 0.9 * H and overlap < 0.0, (
        f"fragments came to {dist.min():.3f} h of each other, A's front {overlap:.3f} m past "
        f"B's back (n_lip_contacts max {r.history.n_lip_contacts.max()})")


@pytest.mark.parametrize("mu_ice", [0.0, 0.5])
def test_fragment_collision_lips_conserve_momentum(mu_ice):
    """With the lip search on: the fragments collide through the lips (min distance stays
    above 0.9 h at 1 m/s), the total momentum is conserved (to the CG tolerance), B takes
    A's momentum (elastic-like collision of equal bodies)."""
    sh, na = two_fragments(mirrored=False, gap=0.3)
    s, r, dist, P, PA = fragment_run(sh, na, mu_ice, n_steps=400)
    h = r.history
    assert h.n_broken.iloc[-1] == 1  # only the switch
    assert h.n_lip_contacts.max() >= 2
    assert dist.min() > 0.9 * H, f"min distance {dist.min():.4f} h"
    X = trajectories(r, sh.n_nodes)
    assert (X[:, :na, 0].max(axis=1) < X[:, na:, 0].min(axis=1)).all()
    p0 = P[0, 0]
    assert p0 == pytest.approx(sh.mass_kg[:na].sum() * 1.0)
    assert np.abs(P - P[0]).max() <= 1e-7 * p0
    # equal bodies, restitution e: A keeps p0 (1 - e) / 2 of the momentum, so PA < p0 / 2 iff
    # e > 0 (it bounces; a plastic collision leaves p0 / 2 to each), PA >= 0 iff e <= 1 (no
    # energy created); 1e-3 p0 for the vibration the fragments carry away
    assert -1e-3 * p0 <= PA[-1, 0] < 0.5 * p0
    assert dist[-1] > dist.min()  # and they separate again


def test_lip_forces_never_pull():
    """eq. 7 is compressive only: a separating pair whose dashpot would pull gets no force
    (normal or friction); an approaching or resting overlapped pair is pushed apart."""
    k, c, mu, d, dt = 1.0e6, 1.0e5, 0.5, 1.0, 1.0e-3
    mass = np.array([1000.0, 1000.0])  # the stick cap m_red |vt| / dt = 1.5e5 N does not bind
    pairs = np.array([[0, 1]])
    pair_d = np.array([d])
    x = np.array([[0.0, 0.0], [0.99, 0.0]])  # overlap 0.01 m: spring force 1e4 N
    # (separation speed of node 1 along +x, its tangential speed, whether the pair pushes)
    cases = [(1.0, 0.3, False),  # c w = -1e5 N beats the 1e4 N spring: no pull
             (0.05, 0.3, True),  # separating slowly: still compressive
             (0.0, 0.3, True), (-0.5, 0.3, True), (-0.5, -0.2, True)]  # at rest / closing
    for v_sep, vt, pushes in cases:
        v = np.array([[0.0, 0.0], [v_sep, vt]])
        f = np.zeros((2, 2))
        pot, dpow, fpow, nact = lip_forces(x, v, pairs, pair_d, 1, k, c, mu, mass, dt, f, np.zeros_like(f))
        assert nact == 1 and pot == pytest.approx(0.5 * k * 0.01**2)
        np.testing.assert_allclose(f[0] + f[1], 0.0, atol=1e-9)  # action = reaction
        if pushes:
            assert f[1, 0] > 0.0 and f[0, 0] < 0.0  # apart
            fn = f[1, 0]
            assert fn == pytest.approx(k * 0.01 - c * v_sep)  # spring + dashpot
            assert abs(f[1, 1]) == pytest.approx(mu * fn)  # Coulomb, against the slide
            assert np.sign(f[1, 1]) == -np.sign(vt)
            assert fpow == pytest.approx(mu * fn * abs(vt))
        else:
            np.testing.assert_array_equal(f, 0.0)
            assert fpow == 0.0
    # out of reach: nothing
    f = np.zeros((2, 2))
    x_far = np.array([[0.0, 0.0], [1.01, 0.0]])
    assert lip_forces(x_far, np.zeros((2, 2)), pairs, pair_d, 1, k, c, mu, mass, dt, f, np.zeros_like(f))[3] == 0
    np.testing.assert_array_equal(f, 0.0)


def sliding_collision(mu_ice, n_steps=250):
    """A (aligned with B node to node) hits B at 1 m/s normal with 0.3 m/s tangential."""
    sh, na = two_fragments(mirrored=True, gap=1.05 * H)
    s, r, dist, P, PA = fragment_run(sh, na, mu_ice, v=(1.0, 0.3), n_steps=n_steps)
    ma, mb = sh.mass_kg[:na].sum(), sh.mass_kg[na:].sum()
    v_rel = PA / ma - (P - PA) / mb  # relative velocity of the centres of mass
    return r, dist, P, v_rel


def test_friction_between_fragments_takes_mu_times_the_normal_impulse():
    """Sliding collision: with mu_ice = 0 there is no friction dissipation and the relative
    tangential velocity keeps (up to the few % the node-to-node geometry gives); with
    mu_ice = 0.1 the tangential impulse is mu x the normal impulse (full slip throughout),
    friction_dissipated_J grows; with mu_ice = 0.5 the slide is resisted more."""
    out = {mu: sliding_collision(mu) for mu in (0.0, 0.1, 0.5)}
    ratio = {}
    for mu, (r, dist, P, v_rel) in out.items():
        h = r.history
        assert h.n_lip_contacts.max() >= 3
        assert dist.min() > 0.9 * H
        assert np.abs(P - P[0]).max() <= 1e-7 * abs(P[0, 0])
        d_vn = v_rel[0, 0] - v_rel[-1, 0]
        d_vt = v_rel[0, 1] - v_rel[-1, 1]
        # d_vn = (1 + e) v_n0 with v_n0 = 1 m/s and restitution e: a plastic collision gives
        # 1, e <= 1 (no energy created) at most 2. The lips' own dashpot is light (a single
        # pair's e = exp(-pi zeta) = 0.97 at zeta = 0.01); the rest is what the fragments'
        # vibrations carry away, which has no closed form: measured e = 0.8-0.9. The lower
        # bound 1.5 (e > 0.5) is a regression pin on that measurement, not a derivation.
        assert 1.5 < d_vn <= 2.0 + 1e-6
        ratio[mu] = d_vt / d_vn
        fric = h.friction_dissipated_J.values
        if mu == 0.0:
            assert np.all(fric == 0.0)
        else:
            assert fric[-1] > 0.0
            # booked as the work of the friction the integrator applied: while the lips stick,
            # that force follows the elastic micro-oscillation and its work over one step is
            # not sign-definite (bounded by mu F x the micro-slip); the total still only grows
            assert np.diff(fric).min() >= -1e-3 * fric[-1]
            assert fric[len(fric) // 4] < fric[-1]  # grows while the fragments slide
    assert abs(ratio[0.0]) < 0.05, ratio
    assert ratio[0.1] - ratio[0.0] == pytest.approx(0.1, rel=0.15), ratio
    assert ratio[0.5] >= ratio[0.1], ratio
    assert abs(out[0.5][3][-1, 1]) < abs(out[0.1][3][-1, 1]) < abs(out[0.0][3][-1, 1])
