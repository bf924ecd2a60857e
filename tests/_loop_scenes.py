"""Scenes and checks shared by the tests of the compiled time loops (test_explicit_loop,
test_hht_loop): each compares a compiled loop with the Python loop of ``simulate``
(``compiled=False``, the reference) bit for bit.

Both loops run the same operations in the same order, so nothing here has a tolerance:
history, breaks, snapshots and summary (runtime fields aside) must be identical, and so
must the log (its thermo table; the closing line has the runtime)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from icelattice.config import resolve_config
from icelattice.contact.constraints import ConstraintSet
from icelattice.contact.lips import LipContacts
from icelattice.integrators.loop_parts import REACHED
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import simulate

from test_contact import block_scene

RUNTIME_KEYS = ("runtime_s", "time_per_step_s", "setup_s")


def assert_same(a, b):
    """Two results of the same scene identical, bit for bit (runtime fields aside)."""
    pd.testing.assert_frame_equal(a.history, b.history, check_exact=True)
    pd.testing.assert_frame_equal(a.breaks, b.breaks, check_exact=True)
    pd.testing.assert_frame_equal(a.snapshots, b.snapshots, check_exact=True)
    ka = {k: v for k, v in a.summary.items() if k not in RUNTIME_KEYS}
    kb = {k: v for k, v in b.summary.items() if k not in RUNTIME_KEYS}
    assert ka.keys() == kb.keys()
    for k in ka:
        va, vb = ka[k], kb[k]
        same = (va == vb) or (isinstance(va, float) and np.isnan(va) and np.isnan(vb))
        assert same, (k, va, vb)
    assert a.status == b.status and a.error == b.error
    assert a.log[:-1] == b.log[:-1]  # the last line has the runtime


def both(scene_fn, **kw):
    """(Python loop, compiled loop) results of fresh copies of the same scene."""
    ref = simulate(scene_fn(), compiled=False, **kw)
    new = simulate(scene_fn(), compiled=True, **kw)
    return ref, new


def sheet_cfg(integrator, alpha=0.0, end_time_s=0.5):
    """The paper-like 12 m x 8 m sheet of test_failure pushed into a wall: breaks in many
    steps, crack lips, full and local lip-list updates."""
    return resolve_config({"sheet": {"length_m": 12.0, "width_m": 8.0},
                           "loading": {"end_time_s": end_time_s},
                           "solver": {"alpha": alpha, "record_every": 1, "n_snapshots": 5,
                                      "integrator": integrator}})


def impact_cfg(integrator, alpha=0.0):
    """An elastic sheet moving across ``loading.gap_m`` > 0 into a wall with mu = 0.3."""
    return resolve_config({
        "sheet": {"length_m": 6.0, "width_m": 4.0, "perturbation": 0.0},
        "material": {"critical_strain": 1.0, "weak_fraction": 0.0, "damping_ratio": 0.0},
        "contact": {"mu_structure": 0.3},
        "loading": {"end_time_s": 0.6, "gap_m": 0.37, "initial_motion": "sheet"},
        "solver": {"integrator": integrator, "alpha": alpha, "record_every": 1,
                   "n_snapshots": 3}})


SOFT_MOUNT = (2.0e4, 5.0e6, 0.05)  # kg, N/m, damping ratio: f_n = 2.5 Hz, moves ~0.1 m


def on_spring(cfg, mount=SOFT_MOUNT):
    """``cfg`` with its structure on a spring mount (``structure.mount: spring``; ``mount``
    = (mass_kg, stiffness_N_m, damping_ratio)): the soft mount moves the structure by about
    0.1 m under the 12 m x 8 m sheet at 0.5 m/s."""
    m, k, z = mount
    return resolve_config(cfg, ["structure.mount=spring", f"structure.mass_kg={m!r}",
                                f"structure.stiffness_N_m={k!r}",
                                f"structure.damping_ratio={z!r}"])


def structure_moves(res, u_min):
    """The run exercised the mount: the structure moved at least ``u_min`` (m) and rang
    (its dashpot dissipated), with nodes in contact; the summary saw it."""
    h = res.history
    assert h["structure_displacement_m"].abs().max() > u_min
    assert h["structure_damping_dissipated_J"].iloc[-1] > 0.0
    assert h["n_contacts"].max() > 0
    assert res.summary["structure_displacement_max_m"] > u_min


def check_soft_mount_sheet(sheet, integrator, alpha=0.0):
    """The breaking sheet (:func:`sheet_cfg`) on the soft mount through both loops: same
    bits; the structure moves, elements break in many steps, lip pairs are in contact."""
    cfg = on_spring(sheet_cfg(integrator, alpha=alpha))
    ref, new = both(lambda: build_scene(cfg, sheet, 0.5))
    assert_same(ref, new)
    assert ref.status == "ok"
    structure_moves(ref, 0.05)
    assert ref.breaks["step"].nunique() > 10
    assert ref.history["n_lip_contacts"].max() > 0


def check_soft_mount_rounding(integrator):
    """A sheet (seed 3, 0.4 s, the default alpha: hash9d's spring scene) over which the
    Python books' ``u ** 2`` (libm's pow) and u * u differ in the last bit of the
    structure's energies in some rows: the compiled rows round as the books do."""
    cfg = on_spring(resolve_config({"sheet": {"length_m": 12.0, "width_m": 8.0},
                                    "loading": {"end_time_s": 0.4},
                                    "solver": {"record_every": 1, "n_snapshots": 0,
                                               "integrator": integrator}}))
    sheet = sample_sheet(cfg, 3)
    ref, new = both(lambda: build_scene(cfg, sheet, 0.5))
    assert_same(ref, new)
    structure_moves(ref, 0.05)


def check_soft_mount_reentries(sheet, integrator):
    """The mount's scalars that live in the loop between calls (the candidates' reference
    u; HHT: the structure's last acceleration for the warm start) survive ~80 re-entries:
    a snapshot every ~3 steps, the history every 7 steps."""
    cfg = resolve_config(on_spring(sheet_cfg(integrator)), ["solver.n_snapshots=80",
                                                            "solver.record_every=7"])
    ref, new = both(lambda: build_scene(cfg, sheet, 0.5), n_steps=300)
    assert_same(ref, new)
    assert new.snapshots["snapshot"].nunique() > 60


def check_mount_impact(integrator):
    """The moving sheet strikes the mounted structure across a gap (:func:`impact_cfg`),
    mu = 0.3: catches are impulses with the structure and the nodes already in contact,
    sticking and slipping. Same bits; the impact happens and the structure moves."""
    cfg = on_spring(impact_cfg(integrator), (5.0e3, 2.0e6, 0.02))
    sheet = sample_sheet(cfg, 1)
    ref, new = both(lambda: build_scene(cfg, sheet, 1.0))
    assert_same(ref, new)
    assert ref.status == "ok"
    assert ref.history["impact_dissipated_J"].iloc[-1] > 0.0
    structure_moves(ref, 0.01)


def check_mount_friction(integrator):
    """mu = 0.3 on an inclined wall on the soft mount (:func:`friction_cfg`): the structure
    friction has an x-component, which loads the structure (its x-sum in the structure's
    equation and books). Same bits; friction acts and the structure moves."""
    cfg = on_spring(friction_cfg(INCLINED, integrator))
    sheet = sample_sheet(cfg, np.random.default_rng(0))
    ref, new = both(lambda: build_scene(cfg, sheet, 0.5))
    assert_same(ref, new)
    h = ref.history
    assert (h["friction_dissipated_J"].diff().abs() > 0).sum() > 20
    assert h["force_tangential_N"].abs().max() > 0.0
    structure_moves(ref, 0.01)


def check_mount_started_moving(sheet, integrator):
    """``simulate(mount0=(u0, w0))``: the structure starts 2 cm off and moving towards the
    ice at 0.3 m/s, so it strikes the face early (and the integrator's initial A is not
    zero). Same bits; the first row has the initial state."""
    cfg = on_spring(sheet_cfg(integrator))
    ref, new = both(lambda: build_scene(cfg, sheet, 0.5), n_steps=400, mount0=(0.02, -0.3))
    assert_same(ref, new)
    h = ref.history
    assert h["structure_displacement_m"].iloc[0] == 0.02
    assert h["structure_velocity_m_s"].iloc[0] == -0.3
    assert h["structure_kinetic_J"].iloc[0] > 0.0 and h["structure_spring_J"].iloc[0] > 0.0
    structure_moves(ref, 0.02)


INCLINED = ["structure.kind=inclined", "structure.angle_deg=20", "structure.center_y_m=0"]
INDENTER = ["structure.kind=indenter", "structure.width_m=3"]


def friction_cfg(structure, integrator):
    """A 10 m x 6 m sheet on ``structure`` (INCLINED, INDENTER) with mu_structure = 0.3:
    sticking and slipping nodes, catches, releases."""
    return resolve_config({}, ["sheet.length_m=10", "sheet.width_m=6",
                               "loading.end_time_s=0.4", "contact.mu_structure=0.3",
                               f"solver.integrator={integrator}", "solver.record_every=1",
                               "solver.n_snapshots=2", *structure])


def check_impact(integrator):
    """The impact across a gap (:func:`impact_cfg`) through both loops: same bits, and the
    impact and the contact happen."""
    cfg = impact_cfg(integrator)
    sheet = sample_sheet(cfg, 1)
    ref, new = both(lambda: build_scene(cfg, sheet, 1.0))
    assert_same(ref, new)
    assert ref.history["impact_dissipated_J"].iloc[-1] > 0.0
    assert ref.history["n_contacts"].max() > 0


def check_structure_friction(structure, integrator):
    """:func:`friction_cfg` through both loops: same bits, and friction acts."""
    cfg = friction_cfg(structure, integrator)
    sheet = sample_sheet(cfg, np.random.default_rng(0))
    ref, new = both(lambda: build_scene(cfg, sheet, 0.5))
    assert_same(ref, new)
    h = ref.history
    assert (h["friction_dissipated_J"].diff().abs() > 0).sum() > 20  # friction acts
    assert h["n_contacts"].max() > 0 and h["force_tangential_N"].abs().max() > 0.0


def applied_force_scene(integrator, alpha=0.0):
    """A block under applied forces (``scene.applied_force_N``), contact and lips off."""
    s = block_scene(integrator, alpha, fy=300.0)
    s.contact_enabled = False
    s.n_snapshots = 0
    s.end_time_s = 400 * s.dt_s
    return s


def small_lip_lists(monkeypatch):
    """Every LipContacts made from now on starts with a capacity of 4 pairs (so that the
    list outgrows its buffer many times); returns the list of them, in creation order."""
    init = LipContacts.__init__
    made = []

    def small(self, *a, **k):
        init(self, *a, **k)
        self.pairs = np.empty((4, 2), dtype=np.int64)
        self.pair_d = np.empty(4)
        self.pblk = np.zeros((4, 3))
        self.pfr = np.zeros((4, 3))
        made.append(self)

    monkeypatch.setattr(LipContacts, "__init__", small)
    return made


# -- the lean passes' row lists (rigid structure; explicit and one-solve HHT loops) ------
def _check_rows(loop, seen):
    """After a call of a compiled loop's run_steps: the friction rows ``rows[:nr]``
    ascending, ``rmark`` set exactly there, and outside them f_fric, friction_state and
    friction_applied (HHT: also the lip buffers fl, ffl) exactly zero; the constraint
    types equal their base outside the candidates constrained in the last step and the
    pushed nodes. ``seen`` collects what the calls saw."""
    m = loop.m
    nr, ct_n = int(loop.lean_n[0]), int(loop.lean_n[1])
    rows = loop.rows[:nr]
    assert np.all(np.diff(rows) > 0)
    assert np.array_equal(np.flatnonzero(loop.rmark), rows)
    outside = np.ones(m.n, dtype=bool)
    outside[rows] = False
    books = [("f_fric", m.f_fric), ("friction_state", m.friction_state),
             ("friction_applied", loop.integ.friction_applied)]
    if hasattr(loop.integ, "fl"):
        books += [("fl", loop.integ.fl), ("ffl", loop.integ.ffl)]
    for name, arr in books:
        assert not np.any(arr[outside]), name
    free = np.ones(m.n, dtype=bool)
    free[loop.ct_prev[:ct_n]] = False
    free[m.pushed] = False
    assert np.array_equal(m.ctype[free], m.ctype_base[free])
    seen["calls"] += 1
    seen["rows"].add(nr)
    cand = tuple(m.cand[:m.n_cand])
    seen["dropped"] += bool(set(seen["last"]) - set(cand))
    seen["last"] = cand
    seen["cand"].add(cand)
    seen["pairs_gone"] += m.lips.n_pairs < seen["last_pairs"]
    seen["last_pairs"] = m.lips.n_pairs
    seen["pairs"].add(m.lips.n_pairs)
    seen["nonzero"] = max(seen["nonzero"], int(np.any(m.friction_state != 0.0, axis=1).sum()))


def check_lean_row_lists(loop_cls, sheet_config, breaking_sheet, monkeypatch, structure):
    """Structure friction (mu = 0.3) and lip friction on :func:`sheet_cfg`'s breaking sheet
    (``sheet_config``, its sheet ``breaking_sheet``; another sheet of the config on
    ``structure``, INDENTER or INCLINED) at 4 m/s, re-entering the compiled loop
    ``loop_cls`` every few steps: candidates refreshed (taken, and dropped on the indenter
    and the inclined wall), lip pairs added and rebuilt away; after every call the row
    lists cover every row the dense passes would touch (:func:`_check_rows`), and the run
    is the Python loop's, bit for bit."""
    cfg = resolve_config(sheet_config, ["solver.n_snapshots=60", "contact.mu_structure=0.3",
                                        *structure])
    sheet = breaking_sheet if not structure else sample_sheet(cfg, np.random.default_rng(3))
    seen = {"calls": 0, "rows": set(), "cand": set(), "pairs": set(), "nonzero": 0,
            "last": (), "dropped": 0, "last_pairs": 0, "pairs_gone": 0}
    # at 4 m/s and a candidate margin of h (2 h in production): refreshes every h/2 of
    # travel, candidates taken and dropped in the run (both loops see the same)
    init = ConstraintSet.__init__

    def small_margin(self, *a, **k):
        init(self, *a, **k)
        self.cand_margin *= 0.5
    monkeypatch.setattr(ConstraintSet, "__init__", small_margin)
    adv = loop_cls.advance

    def checked(self, stop):  # re-enter every 3 steps, checking the lists after each call
        code = adv(self, min(stop, self.step + 3))
        _check_rows(self, seen)
        while code == REACHED and self.step < stop:
            code = adv(self, min(stop, self.step + 3))
            _check_rows(self, seen)
        return code
    monkeypatch.setattr(loop_cls, "advance", checked)
    ref, new = both(lambda: build_scene(cfg, sheet, 4.0))
    assert_same(ref, new)
    # the lists did change: candidates refreshed, lip pairs and friction rows came
    assert seen["calls"] > 40
    assert len(seen["cand"]) > 2 and (seen["dropped"] > 0 or not structure)
    assert seen["pairs_gone"] > 0
    assert len(seen["pairs"]) > 2 and len(seen["rows"]) > 2
    assert seen["nonzero"] > 0 and ref.history["friction_dissipated_J"].iloc[-1] > 0.0
