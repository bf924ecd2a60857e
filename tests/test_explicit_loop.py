"""The compiled explicit time loop (icelattice.integrators.explicit_loop) against the Python
loop of ``simulate`` (``compiled=False``, the reference), bit for bit.

Both loops run the same operations in the same order, so nothing here has a tolerance:
history, breaks, snapshots and summary (runtime fields aside) must be identical, and so
must the log (its thermo table; the closing line has the runtime). Scenes:

- the paper-like 12 m x 8 m sheet of test_failure pushed into a wall: breaks in many steps,
  crack lips, full and local lip-list updates; also with the lip list starting at a
  capacity of 4 pairs, so that it outgrows its buffer many times (inside numba in the
  compiled loop);
- an impact across ``loading.gap_m`` > 0 with ``loading.initial_motion: sheet``;
- structure friction mu = 0.3 on an inclined wall and on an indenter (sticking and
  slipping nodes, catches, releases);
- a block under applied forces (``scene.applied_force_N``), contact and lips off;
- many re-entries (a snapshot every few steps) against a single call;
- a run driven beyond the explicit limit: status, reason, history to the failure;
- a spring-mounted structure (``structure.mount: spring``: velocity Verlet of the
  structure and its contact nodes as one body, the contact against the moving structure,
  the after-contact accelerations of changed sets), the checks of the HHT loop's tests:
  the breaking sheet on a soft mount (also re-entering often), the impact across a gap
  with mu = 0.3, an inclined wall with mu = 0.3 (friction with an x-component on the
  structure), a mount started displaced and moving (``simulate(mount0=...)``), and the
  energy-tolerance stop on the mount.

And the pieces: ``numpy_sum`` gives ``np.sum``'s bits (the edge displacement is a numpy
mean in the Python loop); which runs are compiled (``compiled=None``).
"""
from __future__ import annotations

import functools

import numpy as np
import pytest

from icelattice import simulate as simulate_module
from icelattice.config import resolve_config
from icelattice.contact.lips import LipContacts
from icelattice.integrators import explicit_loop as el
from icelattice.integrators.explicit import Explicit, stable_time_step
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import simulate

from _loop_scenes import (INCLINED, INDENTER, applied_force_scene, assert_same, both,
                          check_impact, check_mount_friction, check_mount_impact,
                          check_mount_started_moving, check_soft_mount_reentries,
                          check_soft_mount_rounding, check_soft_mount_sheet,
                          check_lean_row_lists, check_structure_friction, on_spring, sheet_cfg,
                          small_lip_lists)

SHEET_CFG = sheet_cfg("explicit")


@pytest.fixture(scope="module")
def breaking_sheet():
    return sample_sheet(SHEET_CFG, np.random.default_rng(2008))


def test_breaking_sheet_with_lips_is_bit_identical(breaking_sheet):
    ref, new = both(lambda: build_scene(SHEET_CFG, breaking_sheet, 0.5))
    assert_same(ref, new)
    # the scene exercises what it is meant to: breaks in many steps, lips in contact,
    # list rebuilds (the first build and those of the displacement check) and local
    # additions in between
    assert ref.breaks["step"].nunique() > 10
    assert ref.history["n_lip_contacts"].max() > 0
    assert ref.summary["lip_list_builds"] >= 2


def test_periodic_lip_rebuilds_are_bit_identical(breaking_sheet, monkeypatch):
    """``LipContacts.full_rebuild_every`` > 0 (a full rebuild within 3 steps of local
    additions, not needed for a complete list): both loops rebuild at the same steps."""
    init = LipContacts.__init__
    made = []

    def periodic(self, *a, **k):
        init(self, *a, **k)
        self.full_rebuild_every = 3
        made.append(self)

    monkeypatch.setattr(LipContacts, "__init__", periodic)
    ref, new = both(lambda: build_scene(SHEET_CFG, breaking_sheet, 0.5))
    assert_same(ref, new)
    assert ref.summary["lip_list_builds"] > 10
    assert made[0].n_builds == made[1].n_builds and made[0].n_local_adds == made[1].n_local_adds


def test_lip_list_outgrowing_its_capacity_is_bit_identical(breaking_sheet, monkeypatch):
    """Lip list capacity 4 at the start: both loops double it many times (the compiled
    one inside numba, returning the new arrays)."""
    caps = small_lip_lists(monkeypatch)
    ref, new = both(lambda: build_scene(SHEET_CFG, breaking_sheet, 0.5))
    assert_same(ref, new)
    assert caps[0].pairs.shape[0] >= 64 and caps[1].pairs.shape[0] == caps[0].pairs.shape[0]
    assert caps[1].n_pairs == caps[0].n_pairs and caps[1].n_builds == caps[0].n_builds


def test_many_reentries_match_one_call(breaking_sheet):
    """A snapshot every ~3 steps: the compiled loop leaves and re-enters ~80 times; the
    history every 7 steps (rows between re-entries)."""
    cfg = resolve_config(SHEET_CFG, ["solver.n_snapshots=80", "solver.record_every=7"])
    ref, new = both(lambda: build_scene(cfg, breaking_sheet, 0.5), n_steps=250)
    assert_same(ref, new)
    assert new.snapshots["snapshot"].nunique() > 60


def test_impact_across_a_gap_with_the_sheet_moving_is_bit_identical():
    check_impact("explicit")


@pytest.mark.parametrize("structure", [INCLINED, INDENTER], ids=["inclined", "indenter"])
def test_structure_friction_is_bit_identical(structure):
    check_structure_friction(structure, "explicit")


def test_applied_forces_without_contact_or_lips_are_bit_identical():
    ref, new = both(lambda: applied_force_scene("explicit"))
    assert_same(ref, new)
    assert ref.history["external_work_J"].abs().iloc[-1] > 0.0


def _beyond_the_limit(sheet, cfg, monkeypatch):
    """A scene factory for ``cfg`` on ``sheet`` at twice the lattice's explicit limit, the
    stepper's check bypassed (a spring mount's own, far larger limit still holds)."""
    limit = stable_time_step(sheet.positions_m, sheet.mass_kg, sheet.elements, sheet.k_N_m,
                             sheet.c_N_s_m)
    monkeypatch.setattr(simulate_module, "Explicit", functools.partial(Explicit, dt_limit=np.inf))

    def scene():
        s = build_scene(cfg, sheet, 0.5)
        s.dt_s = 2.0 * limit
        return s
    return scene


def test_diverging_run_stops_identically(breaking_sheet, monkeypatch):
    """Beyond the explicit limit (bypassed): both loops stop at the same step with the same
    status, reason and history up to the failure."""
    scene = _beyond_the_limit(breaking_sheet, SHEET_CFG, monkeypatch)
    ref, new = both(scene, raise_on_divergence=False)
    assert ref.status == "diverged" and "diverged at step" in ref.error
    assert_same(ref, new)
    with pytest.raises(simulate_module.SimulationDiverged) as info:
        simulate(scene(), compiled=True)
    assert str(info.value) == ref.error


def test_nan_start_stops_identically(breaking_sheet):
    x0 = breaking_sheet.positions_m.copy()
    x0[len(x0) // 2, 0] = np.nan
    ref, new = both(lambda: build_scene(SHEET_CFG, breaking_sheet, 0.5), x0=x0,
                    raise_on_divergence=False)
    assert ref.status == "diverged" and "non-finite" in ref.error
    assert_same(ref, new)


def test_which_runs_are_compiled(breaking_sheet, monkeypatch):
    """compiled=None: the compiled loop for explicit without an observer; the Python loop
    with an observer (and not this loop for HHT: test_hht_loop); compiled=True where no
    compiled loop applies (an observer) is an error."""
    calls = []
    adv = el.ExplicitLoop.advance
    monkeypatch.setattr(el.ExplicitLoop, "advance",
                        lambda self, stop: calls.append(stop) or adv(self, stop))
    sc = lambda: build_scene(SHEET_CFG, breaking_sheet, 0.5)  # noqa: E731
    simulate(sc(), n_steps=5)
    assert calls and calls[-1] == 5
    calls.clear()
    simulate(sc(), n_steps=5, observer=lambda *a: None)
    assert not calls
    h = sc()
    h.integrator = "hht"
    simulate(h, n_steps=2)
    assert not calls
    with pytest.raises(ValueError, match="no compiled loop"):
        simulate(sc(), n_steps=2, compiled=True, observer=lambda *a: None)


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 127, 128, 129, 130, 255, 256, 1000, 4097])
def test_numpy_sum_has_numpy_bits(n):
    """The edge displacement's mean: numpy's pairwise summation, reproduced exactly."""
    rng = np.random.default_rng(n)
    stack, vals = np.zeros((64, 3), dtype=np.int64), np.zeros(64)
    for _ in range(20):
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-4, 4, n) + 3.0
        assert el.numpy_sum(a, n, stack, vals) == np.sum(a)


def test_progress_bar_ticks_do_not_change_the_run(breaking_sheet, monkeypatch):
    """With a progress bar (a terminal), the compiled loop returns every ~0.25 s of
    stepping (a step budget, starting at 16 steps) for the bar: same bits, and the bar
    saw the steps."""
    ticks = []

    class Bar:
        def set_postfix_str(self, s, refresh=False):
            pass

        def update(self, n):
            ticks.append(n)

        def close(self):
            pass

    class Progress(simulate_module._Progress):
        def __init__(self, total, enabled):
            super().__init__(total, False)
            self.bar = Bar() if enabled else None
            self.next_check = -1.0

        def __call__(self, n, extra=""):
            self.next_check = -1.0  # every call updates the bar
            super().__call__(n, extra)

    monkeypatch.setattr(simulate_module, "_Progress", Progress)
    ref = simulate(build_scene(SHEET_CFG, breaking_sheet, 0.5), compiled=False)
    new = simulate(build_scene(SHEET_CFG, breaking_sheet, 0.5), compiled=True, progress=True)
    assert_same(ref, new)
    assert sum(ticks) == ref.summary["n_steps"] and len(ticks) > 1


# -- a spring-mounted structure (the checks of _loop_scenes, shared with test_hht_loop) ------
def test_breaking_sheet_on_a_soft_mount_is_bit_identical(breaking_sheet):
    check_soft_mount_sheet(breaking_sheet, "explicit")


def test_soft_mount_structure_energies_round_as_the_books():
    check_soft_mount_rounding("explicit")


def test_soft_mount_many_reentries_match_one_call(breaking_sheet):
    check_soft_mount_reentries(breaking_sheet, "explicit")


def test_impact_on_a_mount_across_a_gap_is_bit_identical():
    check_mount_impact("explicit")


def test_inclined_wall_on_a_mount_with_friction_is_bit_identical():
    check_mount_friction("explicit")


def test_mount_started_displaced_and_moving_is_bit_identical(breaking_sheet):
    check_mount_started_moving(breaking_sheet, "explicit")


def test_energy_tolerance_stop_on_a_mount_is_identical(breaking_sheet):
    """The mount started moving (``mount0``, about 1.9 kJ in the structure) with
    ``solver.energy_tolerance`` = 5e-4: the residual of the first contacts' steps stops the
    run (its energy put in, e0, has the structure's energies) in the same step of both
    loops, with nodes in contact on the moving structure; raised, the same
    SimulationDiverged."""
    def scene():
        s = build_scene(on_spring(SHEET_CFG), breaking_sheet, 0.5)
        s.energy_tolerance = 5e-4
        return s
    ref, new = both(scene, raise_on_divergence=False, mount0=(0.02, -0.3))
    assert ref.status == "diverged" and "solver.energy_tolerance" in ref.error
    h = ref.history
    assert ref.summary["n_steps"] > 20 and h["n_contacts"].max() > 0
    assert h["structure_displacement_m"].iloc[-1] < 0.015  # it moved towards the ice
    assert_same(ref, new)
    with pytest.raises(simulate_module.SimulationDiverged) as info:
        simulate(scene(), compiled=True, mount0=(0.02, -0.3))
    assert str(info.value) == ref.error


def test_spring_mount_runs_compiled(breaking_sheet, monkeypatch):
    """compiled=None with a spring mount: the compiled loop (the Python loop only with an
    observer)."""
    calls = []
    adv = el.ExplicitLoop.advance
    monkeypatch.setattr(el.ExplicitLoop, "advance",
                        lambda self, stop: calls.append(stop) or adv(self, stop))
    sc = lambda: build_scene(on_spring(SHEET_CFG), breaking_sheet, 0.5)  # noqa: E731
    res = simulate(sc(), n_steps=5)
    assert calls and calls[-1] == 5
    assert res.summary["n_steps"] == 5
    calls.clear()
    simulate(sc(), n_steps=5, observer=lambda *a: None)
    assert not calls


def test_node_arrays_must_be_c_contiguous():
    """run_steps indexes the (N, 2) node arrays through flat (2N,) views (a view only for a
    C-contiguous array): ExplicitLoop refuses any other with a ValueError naming it."""
    good = np.zeros((5, 2))
    el.check_node_rows(x=good, v=good.copy())
    with pytest.raises(ValueError, match="needs vh as a C-contiguous"):
        el.check_node_rows(x=good, vh=np.asfortranarray(np.zeros((5, 2))))
    with pytest.raises(ValueError, match="needs f as a C-contiguous"):
        el.check_node_rows(f=np.zeros((5, 4))[:, ::2])
    with pytest.raises(ValueError, match=r"needs a as a C-contiguous \(N, 2\) array, got "
                                         r"shape \(5, 3\)"):
        el.check_node_rows(a=np.zeros((5, 3)))


# -- the lean passes' row lists (rigid structure) ----------------------------------------
@pytest.mark.parametrize("structure", [[], INDENTER, INCLINED],
                         ids=["wall", "indenter", "inclined"])
def test_lean_row_lists_hold_every_non_zero_row(breaking_sheet, monkeypatch, structure):
    """Structure friction (mu = 0.3) and lip friction on the breaking sheet at 4 m/s,
    re-entering the compiled loop every few steps: after every call the lists cover every
    row the dense passes would touch, and the run is the Python loop's, bit for bit
    (:func:`_loop_scenes.check_lean_row_lists`)."""
    check_lean_row_lists(el.ExplicitLoop, SHEET_CFG, breaking_sheet, monkeypatch, structure)


def test_row_list_kernels():
    """friction_rows: the rows with any non-zero friction book, ascending (a -0.0 counts as
    zero: the dense passes leave it so); merge_rows: a sorted union."""
    n = 7
    ff, fs, fa = np.zeros(2 * n), np.zeros(2 * n), np.zeros(2 * n)
    ff[2 * 5 + 1] = 1.0
    fs[2 * 1] = -2.0
    fa[2 * 3] = -0.0
    fa[2 * 6 + 1] = 3.0
    rmark, rows = np.zeros(n, np.uint8), np.zeros(n, np.int64)
    nr = el.friction_rows(ff, fs, fa, rmark, rows)
    assert list(rows[:nr]) == [1, 5, 6] and list(np.flatnonzero(rmark)) == [1, 5, 6]
    out = np.zeros(10, np.int64)
    a, b = np.array([0, 3, 4, 9]), np.array([1, 3, 8])
    k = el.merge_rows(a, 4, b, 3, out)
    assert list(out[:k]) == [0, 1, 3, 4, 8, 9]
    assert el.merge_rows(a, 0, b, 3, out) == 3 and list(out[:3]) == [1, 3, 8]
    # free_half_kick: a = f / m, v = vh + dt/2 a, x_old = x, the rows moved >= thr
    rng = np.random.default_rng(1)
    f, vh, x, ref = (rng.standard_normal(2 * n) for _ in range(4))
    mass = rng.random(n) + 0.5
    v, a, xo = np.zeros(2 * n), np.zeros(2 * n), np.zeros(2 * n)
    ref[:4] = x[:4]  # rows 0, 1 did not move
    n_moved = el.free_half_kick(f, mass, vh, 0.25, v, a, x, xo, ref, 1e-30)
    assert np.array_equal(a, f / np.repeat(mass, 2))
    assert np.array_equal(v, 1.0 * vh + 0.25 * a) and np.array_equal(xo, x)
    assert n_moved == n - 2
    assert el.free_half_kick(f, mass, vh, 0.25, v, a, x, xo, ref, np.inf) == 0
