"""The default CG tolerance (``solver.cg_tol``) against the error it must stay below: the time
step's. On an elastic sheet (nothing breaks, so the histories are not chaotic) pushed into the
wall, the wall-force history of HHT at the default tolerance is compared with the same run
solved to 1e-12 (the solver's error) and the latter with the run at half the step (the time
discretisation's error, 4/3 of the difference for a second-order scheme: Richardson). The
default must keep the solver's error below 1 % of the discretisation's at the paper's step and
at half of it, so that no study (the trade-off study's convergence in dt included) sees it."""
from __future__ import annotations

import numpy as np
import pytest

from icelattice.config import defaults, resolve_config
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import simulate


def _force_history(cg_tol, dt_factor):
    cfg = resolve_config({"sheet": {"length_m": 24.0, "width_m": 14.0},
                          "loading": {"end_time_s": 0.6},
                          "solver": {"integrator": "hht", "cg_tol": cg_tol,
                                     "dt_factor": dt_factor, "record_every": 1,
                                     "n_snapshots": 0}})
    sheet = sample_sheet(cfg, 4)
    sheet.dl_lim_m[:] = 10.0 * sheet.l0_m  # unbreakable: the histories are not chaotic
    r = simulate(build_scene(cfg, sheet, 0.5))
    assert r.status == "ok", r.error
    h = r.history
    return h["time_s"].to_numpy(), h["force_normal_N"].to_numpy(), r.summary


@pytest.mark.parametrize("dt_factor", [0.1, 0.05])
def test_default_cg_tol_error_is_below_a_percent_of_the_time_steps(dt_factor):
    tol = defaults()["solver"]["cg_tol"]
    t, f_exact, _ = _force_history(1e-12, dt_factor)
    th, f_half, _ = _force_history(1e-12, dt_factor / 2)
    _, f_default, summary = _force_history(tol, dt_factor)
    peak = np.max(np.abs(f_exact))
    assert peak > 0.0  # the wave has loaded the wall
    discretisation = 4.0 / 3.0 * np.max(np.abs(f_exact - np.interp(t, th, f_half))) / peak
    solver = np.max(np.abs(f_default - f_exact)) / peak
    assert solver <= 0.01 * discretisation, (solver, discretisation)
    # and the tolerance is not so tight that CG iterates for nothing: at most 3 a step here
    # (1e-12 needs 4-5)
    assert summary["solver_iterations_per_step"] <= 3.0
