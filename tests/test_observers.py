"""The time loop's observers (icelattice.books, icelattice.recording) on their own.

- A loop written here from the pieces (integrator step, contact, ``EnergyBooks``,
  ``Recorder``) gives ``simulate(compiled=False)``'s history bit for bit: the observers are
  the whole of what the loop books and records (no tolerance: same operations, same order).
- ``EnergyBooks.check`` stops a state that is not finite, one whose residual exceeds
  ``solver.energy_tolerance`` of the energy put in, and one whose mechanical energy does
  although the books balance (a dashpot booked as negative damping), each with its message.
- ``Recorder``'s schedule: a history row every ``record_every`` steps and at the last, a
  thermo line every ``n_steps // 20`` steps and at the last, snapshots as configured.
"""
from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from icelattice import simulate as simulate_module
from icelattice.books import EnergyBooks, SimulationDiverged
from icelattice.config import resolve_config
from icelattice.model import ForceTerms, Model
from icelattice.recording import HISTORY_COLUMNS, Recorder
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import initial_state, make_integrator, simulate

CFG = resolve_config({"sheet": {"length_m": 12.0, "width_m": 8.0},
                      "loading": {"end_time_s": 0.15},
                      "solver": {"record_every": 2, "n_snapshots": 3, "integrator": "hht"}})


@pytest.fixture(scope="module")
def sheet():
    return sample_sheet(CFG, np.random.default_rng(2008))


def set_up(scene):
    """Model, integrator, state and initial forces as ``simulate`` sets them up."""
    model = Model(scene, implicit=scene.integrator != "explicit")
    integ = make_integrator(scene, model)
    s = initial_state(scene, model)
    terms = integ.forces(s.x, s.v, s.f, step=0, t=0.0, terms=ForceTerms())
    model.refresh_candidates(s.x, force=True)
    terms = integ.init(s, terms) or terms
    return model, integ, s, terms


def test_simulate_is_the_step_the_contact_and_the_observers(sheet):
    ref = simulate(build_scene(CFG, sheet, 0.5), compiled=False)
    scene = build_scene(CFG, sheet, 0.5)
    model, integ, s, terms = set_up(scene)
    n_steps = ref.summary["n_steps"]
    books = EnergyBooks(scene, model, integ, s, terms)
    rec = Recorder(scene, model, integ, s, books, n_steps, lambda step, extra="": None)
    rec.start(s, terms)
    for step in range(1, n_steps + 1):
        terms = integ.step(s, step, terms)
        books.on_step(s, terms)
        model.refresh_candidates(s.x)
        fnorm, ftan, pen, imp, stick, nc = model.update_contacts(s)
        books.on_contact(s, pen, imp, stick)
        integ.after_contact(s)
        rec.on_peak(step, s, fnorm)
        rec.on_step(step, s, terms, fnorm, ftan, nc, books.check(step, s, terms, fnorm))
    mine = pd.DataFrame(rec.hist[:rec.row], columns=HISTORY_COLUMNS)
    ints = ["step", "n_contacts", "n_broken", "n_lip_contacts", "solver_iterations"]
    mine[ints] = mine[ints].astype(np.int64)
    assert ref.history["fracture_energy_J"].iloc[-1] > 0.0  # elements broke: all books used
    pd.testing.assert_frame_equal(mine, ref.history, check_exact=True)
    assert rec.log == ref.log[:-1]  # the closing line is simulate's (runtime)
    assert rec.peak_force == ref.summary["peak_force_N"]


@pytest.mark.parametrize("spoil, reason", [
    ("nan", "non-finite state (NaN or inf)"),
    ("kinetic", "energy residual"),
    ("negative_damping", "mechanical energy"),
])
def test_check_stops_each_kind_of_divergence(sheet, spoil, reason):
    scene = build_scene(CFG, sheet, 0.5)
    model, integ, s, terms = set_up(scene)
    books = EnergyBooks(scene, model, integ, s, terms)
    assert books.e0 > 0.0  # the pushed edge moves at v: kinetic energy
    books.check(1, s, terms, 0.0)  # the initial state passes
    if spoil == "nan":
        s.v[3, 1] = np.nan
    else:
        # twice the speed: four times the kinetic energy, far beyond the tolerance (5 %)
        s.v *= 2.0
        if spoil == "negative_damping":
            books.damp = -10.0 * books.e0  # books balance, energy was still created
    with pytest.raises(SimulationDiverged, match=re.escape(reason)) as exc:
        books.check(7, s, terms, 0.0)
    assert exc.value.step == 7 and str(exc.value).startswith("diverged at step 7 ")
    if spoil != "nan":
        assert f"solver.energy_tolerance = {scene.energy_tolerance:g}" in exc.value.reason


def test_recorder_schedule(sheet):
    scene = build_scene(CFG, sheet, 0.5)
    scene.record_every = 7
    res = simulate(scene, n_steps=45, compiled=False)
    assert res.history["step"].tolist() == [0, 7, 14, 21, 28, 35, 42, 45]
    thermo = [int(line.split()[0]) for line in res.log[2:-1]]
    assert thermo == list(range(2, 45, 2)) + [45]  # n_steps // 20 = 2, and the last step
    snaps = res.snapshots.groupby("snapshot")[["step", "is_peak"]].first()
    assert snaps["step"].tolist()[:-1] == [0, 22, 45]  # round(linspace(0, 45, 3))
    assert snaps["is_peak"].tolist() == [False, False, False, True]
    assert simulate_module.SimulationDiverged is SimulationDiverged
    assert simulate_module.HISTORY_COLUMNS is HISTORY_COLUMNS


@pytest.mark.parametrize("integrator", ["explicit", "hht"])
def test_compiled_loop_returns_once_and_writes_the_thermo_table_and_snapshots(sheet,
                                                                              integrator,
                                                                              monkeypatch):
    """The compiled loop writes the thermo rows and the snapshots itself: without a
    progress bar it returns to Python for the end only (not for each of the 23 thermo lines
    or the snapshot at step 22), the log it gives is the Python loop's, line for line (the
    closing line has the run time), and its snapshots are the Python loop's, bit for bit."""
    scene = build_scene(resolve_config(CFG, [f"solver.integrator={integrator}"]), sheet, 0.5)
    scene.record_every = 7
    stops = []
    real_run = simulate_module._run_compiled

    def spy(loop, n_steps, rec, sc):
        advance = loop.advance
        loop.advance = lambda stop: stops.append(stop) or advance(stop)
        return real_run(loop, n_steps, rec, sc)

    monkeypatch.setattr(simulate_module, "_run_compiled", spy)
    res = simulate(scene, n_steps=45, compiled=True)
    monkeypatch.undo()
    ref = simulate(scene, n_steps=45, compiled=False)
    assert stops == [45]  # the end only: the snapshot at round(45 / 2) is taken inside
    assert len(res.log) == 2 + 23 + 1 and res.log[:-1] == ref.log[:-1]
    assert res.snapshots.groupby("snapshot")["step"].first().tolist()[:-1] == [0, 22, 45]
    pd.testing.assert_frame_equal(res.snapshots, ref.snapshots, check_exact=True)
