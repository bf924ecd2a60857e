"""The compiled HHT time loop (icelattice.integrators.hht_loop: the one-solve step with a
rigid or spring-mounted structure, and hht-newton's Newton iterations,
icelattice.integrators.newton_step, with a rigid one) against the Python loop of
``simulate`` (``compiled=False``, the reference), bit for bit (the checks and scene
builders of _loop_scenes, shared with test_explicit_loop). Both loops call the same
kernels in the same order, so nothing has a tolerance. Scenes (rigid structure: each for
``hht`` and ``hht-newton``):

- the 12 m x 8 m sheet pushed into a wall at alpha = 0 and alpha = 1/3: breaks in many
  steps, crack lips at the predictors and in the matrix (pcg_pairs), full and local
  lip-list updates; also with the lip list starting at 4 pairs (it, the pair blocks and the
  preconditioner's pair order grow inside numba);
- an impact across ``loading.gap_m`` > 0 with the sheet moving;
- structure friction mu = 0.3 on an inclined wall and on an indenter;
- a block under applied forces (contact and lips off), alpha = 0 and 1/3;
- many re-entries (a snapshot every few steps) against few;
- stops: a CG that fails (``solver.cg_max_iter`` = 1), a NaN start, and
  ``solver.energy_tolerance`` stopping a run at a large step (status, reason, history
  up to the stop, the same exception text when raised); for hht-newton also Newton that
  does not converge in ``solver.newton_max_iter`` after breaks;
- which runs are compiled: hht (a spring-mounted structure too) and hht-newton, not a run
  with an observer;
- a spring-mounted structure (``structure.mount: spring``, the bordered solve with the
  structure's acceleration an unknown, the contact against the moving structure): the
  breaking sheet on a soft mount at alpha = 0 and 1/3 (also re-entering often), the impact
  across a gap with mu = 0.3, an inclined wall with mu = 0.3 (friction with an x-component
  on the structure), a mount started displaced and moving (``simulate(mount0=...)``), a CG
  that fails and the energy-tolerance stop.
"""
from __future__ import annotations

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.integrators import hht_loop as hl
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import SimulationDiverged, simulate

from _loop_scenes import (INCLINED, INDENTER, applied_force_scene, assert_same, both,
                          check_impact, check_mount_friction, check_mount_impact,
                          check_mount_started_moving, check_soft_mount_reentries,
                          check_soft_mount_rounding, check_soft_mount_sheet,
                          check_lean_row_lists, check_structure_friction, on_spring, sheet_cfg,
                          small_lip_lists)

SHEET_CFG = sheet_cfg("hht")
# the rigid-structure scenes run with both variants of the step (one solve; Newton)
INTEGRATORS = pytest.mark.parametrize("integrator", ["hht", "hht-newton"])


def _as(cfg, integrator):
    """``cfg`` with ``solver.integrator`` = integrator."""
    return resolve_config(cfg, [f"solver.integrator={integrator}"])


@pytest.fixture(scope="module")
def breaking_sheet():
    return sample_sheet(SHEET_CFG, np.random.default_rng(2008))


@INTEGRATORS
@pytest.mark.parametrize("alpha", [0.0, 1.0 / 3.0], ids=["alpha0", "alpha1/3"])
def test_breaking_sheet_with_lips_is_bit_identical(breaking_sheet, alpha, integrator):
    cfg = sheet_cfg(integrator, alpha=alpha)
    ref, new = both(lambda: build_scene(cfg, breaking_sheet, 0.5))
    assert_same(ref, new)
    assert ref.status == "ok"
    # the scene exercises what it is meant to: breaks in many steps, lips in contact (so
    # in the matrix), list rebuilds, CG iterations counted per step
    assert ref.breaks["step"].nunique() > 10
    assert ref.history["n_lip_contacts"].max() > 0
    assert ref.summary["lip_list_builds"] >= 2  # the first build and the displacement check's
    assert np.all(np.diff(ref.history["solver_iterations"].to_numpy()) >= 0)
    assert ref.summary["solver_iterations_per_step"] > 0


def test_lip_list_outgrowing_its_capacity_is_bit_identical(breaking_sheet, monkeypatch):
    """Lip list capacity 4 at the start: both loops double it (and the pair blocks) many
    times, the compiled one inside numba."""
    caps = small_lip_lists(monkeypatch)
    ref, new = both(lambda: build_scene(SHEET_CFG, breaking_sheet, 0.5))
    assert_same(ref, new)
    assert caps[0].pairs.shape[0] >= 64 and caps[1].pairs.shape[0] == caps[0].pairs.shape[0]
    assert caps[1].pblk.shape[0] == caps[0].pblk.shape[0] >= caps[0].n_pairs
    assert caps[1].n_pairs == caps[0].n_pairs and caps[1].n_builds == caps[0].n_builds


@INTEGRATORS
def test_many_reentries_match_few(breaking_sheet, integrator):
    """A snapshot every ~3 steps: the compiled loop leaves and re-enters ~80 times; the
    history every 7 steps (rows between re-entries)."""
    cfg = resolve_config(_as(SHEET_CFG, integrator), ["solver.n_snapshots=80",
                                                      "solver.record_every=7"])
    ref, new = both(lambda: build_scene(cfg, breaking_sheet, 0.5), n_steps=250)
    assert_same(ref, new)
    assert new.snapshots["snapshot"].nunique() > 60


@INTEGRATORS
def test_impact_across_a_gap_with_the_sheet_moving_is_bit_identical(integrator):
    check_impact(integrator)


@INTEGRATORS
@pytest.mark.parametrize("structure", [INCLINED, INDENTER], ids=["inclined", "indenter"])
def test_structure_friction_is_bit_identical(structure, integrator):
    check_structure_friction(structure, integrator)


@INTEGRATORS
@pytest.mark.parametrize("alpha", [0.0, 1.0 / 3.0], ids=["alpha0", "alpha1/3"])
def test_applied_forces_without_contact_or_lips_are_bit_identical(alpha, integrator):
    ref, new = both(lambda: applied_force_scene(integrator, alpha))
    assert_same(ref, new)
    assert ref.history["external_work_J"].abs().iloc[-1] > 0.0


@INTEGRATORS
def test_failed_solve_stops_identically(breaking_sheet, integrator):
    """CG limited to 1 iteration: both loops stop in the same step's solve with the
    status, reason and history up to there; raised, the same SimulationDiverged."""
    def scene():
        s = build_scene(_as(SHEET_CFG, integrator), breaking_sheet, 0.5)
        s.cg_max_iter = 1
        return s
    ref, new = both(scene, raise_on_divergence=False)
    assert ref.status == "diverged" and "the implicit solve failed: CG did not" in ref.error
    assert ref.summary["n_steps"] >= 0
    assert_same(ref, new)
    with pytest.raises(SimulationDiverged) as info:
        simulate(scene(), compiled=True)
    assert str(info.value) == ref.error


@INTEGRATORS
def test_nan_start_stops_identically(breaking_sheet, integrator):
    x0 = breaking_sheet.positions_m.copy()
    x0[len(x0) // 2, 0] = np.nan
    cfg = _as(SHEET_CFG, integrator)
    ref, new = both(lambda: build_scene(cfg, breaking_sheet, 0.5), x0=x0,
                    raise_on_divergence=False)
    assert ref.status == "diverged" and "non-finite" in ref.error
    assert_same(ref, new)


@INTEGRATORS
def test_energy_tolerance_stops_identically(breaking_sheet, integrator):
    """dt = 5 T_crit (test_stability: the energy blow-up is caught there) with
    solver.energy_tolerance: the run stops on its residual or mechanical energy in the
    same step of both loops."""
    def scene():
        s = build_scene(_as(SHEET_CFG, integrator), breaking_sheet, 0.5)
        s.dt_s = 5.0 * s.t_crit_s
        return s
    ref, new = both(scene, raise_on_divergence=False)
    assert ref.status == "diverged" and "solver.energy_tolerance" in ref.error
    assert_same(ref, new)
    with pytest.raises(SimulationDiverged) as info:
        simulate(scene(), compiled=True)
    assert str(info.value) == ref.error


def test_newton_not_converging_stops_identically(breaking_sheet):
    """hht-newton at dt = T_crit with solver.newton_max_iter = 2: both loops stop in the
    same step (the 21st, after 40 breaks, measured) with Newton's SolverDivergence worded
    the same (its last residual and scale), the history up to there; raised, the same
    SimulationDiverged."""
    cfg = _as(SHEET_CFG, "hht-newton")

    def scene():
        s = build_scene(cfg, breaking_sheet, 0.5)
        s.dt_s = s.t_crit_s
        s.newton_max_iter = 2
        return s
    ref, new = both(scene, raise_on_divergence=False)
    assert ref.status == "diverged"
    assert "the implicit solve failed: Newton did not converge in 2 iterations" in ref.error
    assert ref.summary["n_steps"] > 5 and ref.summary["n_broken"] > 0  # not the first step
    assert_same(ref, new)
    with pytest.raises(SimulationDiverged) as info:
        simulate(scene(), compiled=True)
    assert str(info.value) == ref.error


def test_which_runs_are_compiled(breaking_sheet, monkeypatch):
    """compiled=None: the compiled loop for hht and hht-newton; the Python loop with an
    observer; compiled=True with an observer is an error."""
    calls = []
    adv = hl.HhtLoop.advance
    monkeypatch.setattr(hl.HhtLoop, "advance",
                        lambda self, stop: calls.append(stop) or adv(self, stop))
    sc = lambda: build_scene(SHEET_CFG, breaking_sheet, 0.5)  # noqa: E731
    simulate(sc(), n_steps=5)
    assert calls and calls[-1] == 5
    calls.clear()
    simulate(sc(), n_steps=5, observer=lambda *a: None)
    assert not calls
    h = sc()
    h.integrator = "hht-newton"
    simulate(h, n_steps=2)
    assert calls and calls[-1] == 2
    calls.clear()
    simulate(h, n_steps=2, observer=lambda *a: None)
    assert not calls
    with pytest.raises(ValueError, match="no compiled loop"):
        simulate(h, n_steps=2, compiled=True, observer=lambda *a: None)


# -- a spring-mounted structure (the checks of _loop_scenes, shared with test_explicit_loop)
@pytest.mark.parametrize("alpha", [0.0, 1.0 / 3.0], ids=["alpha0", "alpha1/3"])
def test_breaking_sheet_on_a_soft_mount_is_bit_identical(breaking_sheet, alpha):
    check_soft_mount_sheet(breaking_sheet, "hht", alpha)  # lip pairs in the bordered solve


def test_soft_mount_structure_energies_round_as_the_books():
    check_soft_mount_rounding("hht")


def test_soft_mount_many_reentries_match_few(breaking_sheet):
    check_soft_mount_reentries(breaking_sheet, "hht")


def test_impact_on_a_mount_across_a_gap_is_bit_identical():
    check_mount_impact("hht")


def test_inclined_wall_on_a_mount_with_friction_is_bit_identical():
    check_mount_friction("hht")


def test_mount_started_displaced_and_moving_is_bit_identical(breaking_sheet):
    check_mount_started_moving(breaking_sheet, "hht")


def test_failed_bordered_solve_stops_identically(breaking_sheet):
    """CG limited to 1 iteration with the mount: both loops stop in the same step's
    bordered solve; raised, the same SimulationDiverged."""
    cfg = on_spring(SHEET_CFG)

    def scene():
        s = build_scene(cfg, breaking_sheet, 0.5)
        s.cg_max_iter = 1
        return s
    ref, new = both(scene, raise_on_divergence=False)
    assert ref.status == "diverged" and "the implicit solve failed: CG did not" in ref.error
    assert_same(ref, new)
    with pytest.raises(SimulationDiverged) as info:
        simulate(scene(), compiled=True)
    assert str(info.value) == ref.error


def test_mount_energy_tolerance_stop_is_identical(breaking_sheet):
    """dt = 5 T_crit with the mount: the stop (the structure's energies in the residual
    and the mechanical energy) falls in the same step of both loops."""
    cfg = on_spring(SHEET_CFG)

    def scene():
        s = build_scene(cfg, breaking_sheet, 0.5)
        s.dt_s = 5.0 * s.t_crit_s
        return s
    ref, new = both(scene, raise_on_divergence=False)
    assert ref.status == "diverged" and "solver.energy_tolerance" in ref.error
    assert_same(ref, new)


def test_spring_mount_runs_compiled(breaking_sheet, monkeypatch):
    """compiled=None with a spring mount: the compiled loop (hht-newton with a mount is
    refused at set-up, test_spring_mount)."""
    calls = []
    adv = hl.HhtLoop.advance
    monkeypatch.setattr(hl.HhtLoop, "advance",
                        lambda self, stop: calls.append(stop) or adv(self, stop))
    simulate(build_scene(on_spring(SHEET_CFG), breaking_sheet, 0.5), n_steps=5)
    assert calls and calls[-1] == 5
    h = build_scene(on_spring(SHEET_CFG), breaking_sheet, 0.5)
    h.integrator = "hht-newton"
    with pytest.raises(ValueError, match="hht-newton"):
        simulate(h, n_steps=2)


@pytest.mark.parametrize("structure", [[], INDENTER, INCLINED],
                         ids=["wall", "indenter", "inclined"])
def test_lean_row_lists_hold_every_non_zero_row(breaking_sheet, monkeypatch, structure):
    """The one-solve step's lean passes (rigid structure): structure and lip friction on the
    breaking sheet at 4 m/s, re-entering every few steps; after every call the row lists
    cover every row where the friction books or the lip buffers can be non-zero, and the
    run is the Python loop's, bit for bit (:func:`_loop_scenes.check_lean_row_lists`)."""
    check_lean_row_lists(hl.HhtLoop, SHEET_CFG, breaking_sheet, monkeypatch, structure)
