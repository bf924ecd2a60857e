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
from icelattice.contact.lips import LipContacts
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
