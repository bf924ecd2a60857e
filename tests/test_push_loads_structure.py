"""A run must not end before the ice loads the structure (audit of stop 22).

With the sheet at rest and its pushed edge set moving (``loading.initial_motion: edge``, the
paper's loading), the structure feels nothing until the compression wave has crossed the
sheet, ``L / c`` with the lattice's P-wave speed ``c = sqrt(C11 / rho)``. At 5 m/s the
default 2.5 m push ends at 0.5 s, before the wave has crossed the paper's 70 m sheet
(0.67 s): on main such runs ended ``ok`` with ``peak_force_N`` 0, a number a velocity study
would have averaged in. Now a run whose end is set by ``loading.displacement_m`` and comes
before the structure is loaded (:func:`icelattice.preflight.structure_loaded_after_s`) is
refused by the pre-flight with one line naming the key and the displacement that would
reach it; a run with ``loading.end_time_s`` set ends when its user chose.

The estimate is checked against the model: the time the wall force of a run first rises is
the wave's travel time within the front's rise.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.preflight import PreflightError, preflight, structure_loaded_after_s
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import simulate


def test_default_push_at_5_m_s_is_refused_naming_the_key():
    cfg = resolve_config({})
    with pytest.raises(PreflightError, match=r"loading\.displacement_m.*3\.35\d* m"):
        preflight(cfg, 5.0)


def test_the_paper_velocities_and_an_explicit_end_time_pass():
    cfg = resolve_config({})
    for v in cfg["study"]["velocities_m_s"]:
        preflight(cfg, v)
    preflight(resolve_config({}, ["loading.end_time_s=0.3"]), 5.0)  # the user's choice
    preflight(resolve_config({}, ["loading.displacement_m=3.4"]), 5.0)  # past the arrival


def test_arrival_estimate_paper_and_youngs_calibration():
    """c = sqrt(E / rho) when E is eq. 3's modulus (C11); the youngs calibration's lattice is
    6/5 stiffer (material.regular_stiffness), so its wave is sqrt(6/5) faster."""
    cfg = resolve_config({})
    c = math.sqrt(1.0e7 / 920.0)
    assert structure_loaded_after_s(cfg, 0.3) == pytest.approx(70.0 / c, rel=1e-12)
    cy = resolve_config({}, ["material.calibration=youngs"])
    assert structure_loaded_after_s(cy, 0.3) == pytest.approx(70.0 / c / math.sqrt(1.2), rel=1e-12)
    cg = resolve_config({}, ["loading.gap_m=0.5"])
    assert structure_loaded_after_s(cg, 0.25) == pytest.approx(70.0 / c + 2.0, rel=1e-12)
    cs = resolve_config({}, ["loading.gap_m=0.5", "loading.initial_motion=sheet"])
    assert structure_loaded_after_s(cs, 0.25) == pytest.approx(2.0, rel=1e-12)


def test_inclined_wall_uses_its_nearest_corner():
    cfg = resolve_config({}, ["structure.kind=inclined", "structure.angle_deg=30"])
    c = math.sqrt(1.0e7 / 920.0)
    assert structure_loaded_after_s(cfg, 0.3) == pytest.approx(
        (70.0 - 40.0 * math.tan(math.radians(30.0))) / c, rel=1e-12)
    steep = resolve_config({}, ["structure.kind=inclined", "structure.angle_deg=60",
                                "sheet.length_m=20"])
    assert structure_loaded_after_s(steep, 0.3) is None  # the face crosses the sheet


def test_wall_force_first_rises_when_the_wave_arrives():
    """The model's wall force against the estimate L / c (20 m sheet, explicit). The front of
    the pushed lattice rises over a few element lengths h (test_dynamics: the front's speed
    within 1 %), with a dispersive precursor ahead of it (a discrete lattice answers a step
    load everywhere at once, exponentially small ahead of the front: 1e-4 of the force at
    1.5 L / c already at 0.73 L / c here). So the force passes 10 % of that value within
    ~2 h / c of L / c: 2 / 20 = 10 % of the travel time bounds it (measured 0.97 L / c), and
    before 0.7 L / c it is under 1e-4 of it."""
    cfg = resolve_config({"sheet": {"length_m": 20.0, "width_m": 6.0},
                          "material": {"critical_strain": 1.0, "weak_fraction": 0.0},
                          "loading": {"end_time_s": 0.3},
                          "solver": {"integrator": "explicit", "record_every": 1,
                                     "n_snapshots": 0}})
    t_est = structure_loaded_after_s(cfg, 0.5)
    assert 0.3 > 1.5 * t_est
    res = simulate(build_scene(cfg, sample_sheet(cfg, 1), 0.5))
    h = res.history
    f = h["force_normal_N"].to_numpy()
    t = h["time_s"].to_numpy()
    ref = f[np.searchsorted(t, 1.5 * t_est)]
    assert ref > 0.0
    assert t[np.argmax(f > 0.1 * ref)] == pytest.approx(t_est, rel=0.10)
    assert np.all(f[t < 0.7 * t_est] < 1e-4 * ref)
