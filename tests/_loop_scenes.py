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
