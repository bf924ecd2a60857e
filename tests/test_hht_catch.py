"""The one-solve HHT step after a contact catch (issue 9 item 3).

The step's exact evaluation at the new state assembles the next step's matrix and its
linearised force g (eq. 19) at the next predictor; the contact update that follows puts
the nodes found behind the structure back on it and removes their normal velocity and
acceleration (and stops sticking nodes). ``HHT.after_contact`` and the compiled loop then
redo the matrix and g around the contact candidates at the state the update left
(:func:`icelattice.forces.reassemble_local`). Checked here:

- the local redo against a full assembly at the new state (:func:`element_forces_assemble`):
  the element directions, lengths and off-diagonal blocks bit for bit (the same
  expressions element by element), the diagonal and g at the redone nodes to the
  round-off of a reassociated sum (the assembly is compiled with fastmath), the rest kept;
- a bouncing 6 x 1 m sheet at alpha = 0 (the audit's d61/catchfix scene, unbreakable):
  the energy residual stays within what the velocity-Verlet and Newton-HHT runs of the
  same scene leave (the catches' position correction, the same in every integrator),
  where the stale linearisation created 6 % of the impact loss.
The momentum of a plane-wave impact is in tests/test_wave_impact.py; the compiled loop's
bits against the Python loop's (both call the same kernel) in tests/test_hht_loop.py.
"""
from __future__ import annotations

import functools

import numpy as np
import pytest

from icelattice.assembly import SystemMatrix
from icelattice.config import resolve_config
from icelattice.forces import element_forces_assemble, node_elements, reassemble_local
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import simulate

from _loop_scenes import sheet_cfg

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def sheet():
    return sample_sheet(sheet_cfg("hht"), np.random.default_rng(2008))


def _assemble(sheet, x, v, a, alive, geometric, c_x, c_v, a_k=1e-10, a_c=1e-5):
    n, e = sheet.n_nodes, sheet.n_elements
    mat = SystemMatrix.for_sheet(n, sheet.elements)
    u, length, g = np.zeros((e, 2)), np.zeros(e), np.zeros((n, 2))
    element_forces_assemble(x, v, sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m,
                            np.full(e, np.inf), alive, np.zeros((n, 2)), np.zeros(e, np.uint8),
                            u, length, mat.diag, mat.off, sheet.mass_kg, a_k, a_c, geometric,
                            a, c_x, c_v, g, True, np.zeros((e, 4)), True, 0.1, 0.6)
    return dict(u=u, length=length, diag=mat.diag, off=mat.off, g=g)


def _sum_bound(sheet, alive, off, length, v, a, c_x, c_v):
    """Per node (N,): a bound on the difference of two evaluations of the node's sums
    (diag = m + sum of <= 8 blocks; g = sum of <= 8 terms of ~10 rounded operations each,
    see tests/test_broken_correction.py) in another association or with FMA:
    32 eps x the sum of the summands by magnitude, with k (l - l0) taken as k (l + l0):
    reassociation may distribute k over the difference (measured: 5e-14 of g, 200 eps)."""
    el, k, c, l0 = sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m
    dv = np.abs(v[el[:, 1]] - v[el[:, 0]]).sum(axis=1)
    da = np.abs(a[el[:, 1]] - a[el[:, 0]]).sum(axis=1)
    s = ((k * (length + l0 + abs(c_x[0]) * dv + abs(c_x[1]) * da)
          + c * (dv + abs(c_v) * da) + np.abs(off).sum(axis=1)) * (alive != 0))
    out = np.array(sheet.mass_kg, dtype=float)
    np.add.at(out, el[:, 0], s)
    np.add.at(out, el[:, 1], s)
    return 32.0 * EPS * out


@pytest.mark.parametrize("geometric", [False, True], ids=["one-solve", "geometric"])
@pytest.mark.parametrize("n_changed", [1, 9, 60])
def test_local_reassembly_is_the_assembly_at_the_new_state(sheet, n_changed, geometric):
    rng = np.random.default_rng(n_changed)
    n, e = sheet.n_nodes, sheet.n_elements
    x = sheet.positions_m + 1e-4 * sheet.spacing_m * rng.standard_normal((n, 2))
    v = 1e-2 * rng.standard_normal((n, 2))
    a = 10.0 * rng.standard_normal((n, 2))
    alive = np.ones(e, dtype=np.uint8)
    alive[rng.choice(e, e // 20, replace=False)] = 0
    c_x, c_v = np.array([2e-5, 1e-10]), 1e-5
    old = _assemble(sheet, x, v, a, alive, geometric, c_x, c_v)
    # the catch: a few nodes moved back by ~ a penetration, their v and a changed; the
    # candidate list passed is a superset (unchanged nodes, a repeat)
    ch = rng.choice(n, n_changed, replace=False).astype(np.int64)
    x2, v2, a2 = x.copy(), v.copy(), a.copy()
    x2[ch] += 1e-3 * sheet.spacing_m * rng.standard_normal((ch.size, 2))
    v2[ch] = 0.0
    a2[ch] *= 0.5
    extra = rng.choice(n, 5).astype(np.int64)
    cand = np.concatenate([ch, extra, ch[:1]])
    new = _assemble(sheet, x2, v2, a2, alive, geometric, c_x, c_v)
    loc = {key: val.copy() for key, val in old.items()}
    ptr, idx = node_elements(n, sheet.elements)
    mark, buf = np.zeros(n, dtype=np.uint8), np.zeros(n, dtype=np.int64)
    nr = reassemble_local(cand, cand.size, ptr, idx, x2, v2, sheet.elements, sheet.k_N_m,
                          sheet.c_N_s_m, sheet.l0_m, alive, loc["u"], loc["length"],
                          loc["diag"], loc["off"], sheet.mass_kg, 1e-10, 1e-5, geometric, a2,
                          c_x, c_v, loc["g"], mark, buf)
    near = np.zeros(n, dtype=bool)
    touched = np.zeros(e, dtype=bool)
    for i in cand:
        touched[idx[ptr[i]:ptr[i + 1]]] = True
    near[sheet.elements[touched].ravel()] = True
    assert nr == near.sum() and not mark.any()
    # per element: the same expressions on the same numbers
    for key in ("u", "length", "off"):
        np.testing.assert_array_equal(loc[key][touched], new[key][touched])
        np.testing.assert_array_equal(loc[key][~touched], old[key][~touched])
    # per node: the sums, in the scatter loop's order, to a reassociated sum's round-off
    bound = _sum_bound(sheet, alive, new["off"], new["length"], v2, a2, c_x, c_v)
    for key in ("diag", "g"):
        assert np.all(np.abs(loc[key][near] - new[key][near]) <= bound[near, None]), key
        np.testing.assert_array_equal(loc[key][~near], old[key][~near])
    # and the redo is not round-off: the catch changed g where it redid it
    assert np.abs(new["g"][near] - old["g"][near]).max() > 1e6 * bound.max()


def test_redo_of_an_unchanged_state_keeps_every_bit(sheet):
    """Called with nodes that did not change (a candidate list on a step without a catch
    would be), the redo writes what is there."""
    rng = np.random.default_rng(3)
    n, e = sheet.n_nodes, sheet.n_elements
    x = sheet.positions_m + 1e-4 * sheet.spacing_m * rng.standard_normal((n, 2))
    v, a = 1e-2 * rng.standard_normal((n, 2)), 10.0 * rng.standard_normal((n, 2))
    alive = np.ones(e, dtype=np.uint8)
    c_x, c_v = np.array([2e-5, 1e-10]), 1e-5
    old = _assemble(sheet, x, v, a, alive, False, c_x, c_v)
    loc = {key: val.copy() for key, val in old.items()}
    ptr, idx = node_elements(n, sheet.elements)
    cand = np.arange(0, n, 3, dtype=np.int64)
    # first redo: the kernel's own bits of the sums; a second one must keep them
    args = (ptr, idx, x, v, sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, alive,
            loc["u"], loc["length"], loc["diag"], loc["off"], sheet.mass_kg, 1e-10, 1e-5,
            False, a, c_x, c_v, loc["g"], np.zeros(n, dtype=np.uint8),
            np.zeros(n, dtype=np.int64))
    reassemble_local(cand, cand.size, *args)
    for key in ("u", "length", "off"):
        np.testing.assert_array_equal(loc[key], old[key])
    once = {key: val.copy() for key, val in loc.items()}
    reassemble_local(cand, cand.size, *args)
    for key in loc:
        np.testing.assert_array_equal(loc[key], once[key])


# -- the bouncing sheet (the audit's scene, unbreakable, alpha = 0) ------------------------

BOUNCE = ["loading.end_time_s=0.5", "solver.record_every=1", "solver.n_snapshots=0",
          "sheet.length_m=6", "sheet.width_m=1", "sheet.orientation=y", "loading.gap_m=0.05",
          "solver.alpha=0", "material.critical_strain=1", "solver.energy_tolerance=1e9"]


@functools.lru_cache(maxsize=None)
def bounce(integrator, compiled):
    cfg = resolve_config({}, BOUNCE + [f"solver.integrator={integrator}"])
    res = simulate(build_scene(cfg, sample_sheet(cfg, 5), 0.5), raise_on_divergence=False,
                   compiled=compiled)
    assert res.status == "ok"
    h = res.history
    return float(h["energy_residual_J"].iloc[-1]), float(h["impact_dissipated_J"].iloc[-1])


@pytest.mark.parametrize("compiled", [False, True], ids=["python", "compiled"])
def test_bouncing_sheet_creates_no_energy_beyond_the_reference_integrators(compiled):
    """The sheet is caught, bounces off and is caught again (~345 J of impact loss over
    0.5 s). Every integrator's catch moves the caught nodes back by their penetration
    through the lattice's force, work no book records: velocity Verlet leaves +9.4 J of
    residual, Newton-HHT +3.1 J. One-solve HHT at alpha = 0 linearised about the pre-catch
    state created +21.5 J (6.2 % of the impact loss); redone about the post-catch state,
    -4.7 J. Bound: |residual| within the larger of the two references' (the catch error
    they share), i.e. within 2.7 % of the impact loss here."""
    res_ex, imp = bounce("explicit", compiled)
    res_nt, _ = bounce("hht-newton", compiled)
    res_h, imp_h = bounce("hht", compiled)
    ref = max(abs(res_ex), abs(res_nt))
    assert imp_h > 300.0 and imp > 300.0  # the catches happened (J)
    assert abs(res_h) <= ref
    assert ref < 0.05 * imp  # the reference itself stays a small share of the impact loss


@functools.lru_cache(maxsize=None)
def bounce_mounted(integrator, mount):
    m, k, z = mount
    cfg = resolve_config({}, BOUNCE + [f"solver.integrator={integrator}", "structure.mount=spring",
                                       f"structure.mass_kg={m!r}", f"structure.stiffness_N_m={k!r}",
                                       f"structure.damping_ratio={z!r}"])
    res = simulate(build_scene(cfg, sample_sheet(cfg, 5), 0.5), raise_on_divergence=False)
    assert res.status == "ok"
    h = res.history
    return float(h["energy_residual_J"].iloc[-1]), float(h["impact_dissipated_J"].iloc[-1])


@pytest.mark.parametrize("mount", [(2.0e4, 5.0e6, 0.05), (5.0e3, 2.0e6, 0.02)],
                         ids=["20t", "5t"])
def test_bouncing_sheet_on_a_spring_mount_creates_no_energy_beyond_explicit(mount):
    """The same bounce against a spring-mounted structure (hht-newton refuses a mount): a
    catch there is an inelastic impact of the node with the body (structure and contact
    nodes), which changes the velocity of every contact node, so the same redo around the
    candidates applies. Velocity Verlet leaves +10.7 J (20 t mount) and +19.6 J (5 t) of
    residual (the catches' position correction); one-solve HHT linearised about the
    pre-catch state created +25.8 J and +40.0 J, redone -2.0 J and +11.9 J. Bound:
    |residual| within velocity Verlet's."""
    res_ex, imp = bounce_mounted("explicit", mount)
    res_h, imp_h = bounce_mounted("hht", mount)
    assert imp_h > 250.0 and imp > 250.0  # the catches happened (J)
    assert abs(res_h) <= abs(res_ex)
