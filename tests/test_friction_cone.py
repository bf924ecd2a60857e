"""Coulomb friction with the rigid structure (paper section 3.1, eqs. 8-15), node by node and
step by step, from the multipliers ``lambda = m a - f`` recomputed here after every solve.

For every node in contact over a step (in contact before and after it; not just caught):
- a node that stays sticking has ``|lambda_t| <= mu lambda_n`` (eq. 11);
- a sticking node whose ``|lambda_t|`` exceeds ``mu lambda_n`` switches to slip, towards the
  side the lattice pulls it (against ``lambda_t``) (eq. 12);
- a node with ``lambda_n < 0`` is released (eq. 9); every node still in contact has
  ``lambda_n >= 0``;
- a slipping node felt during the step the Coulomb force on the cone, ``mu lambda_n`` of
  the multiplier recomputed here at the end of the previous step, along the tangent and
  against its slip (eq. 15), with no normal part; its slip direction is that of its
  tangential velocity, or it is caught sticking when the velocity reverses;
- the recorded totals are the sums of these node forces: ``force_normal_N = sum lambda_n``
  and ``force_tangential_N`` = minus the sum of the sticking ``lambda_t`` and of the
  slipping nodes' ``-mu lambda_n s``.

This replaces the signed-sum check of ``test_contact.py`` (which nodes sliding to +y and -y
cancel in). Tolerances: the multipliers are recomputed from the same arrays with the same
formula, so comparisons are to rounding, 1e-9 of the largest multiplier of the run.

Scenes: the 3-node block of test_contact under a tangential load that ramps up through the
friction limit, then reverses (stick, stick -> slip, slip, reversal -> stick, slip the other
way); a sampled 10 m x 6 m sheet on an inclined wall (20 degrees, mu 0.1, touching at a
corner) where the face both sticks and slides.

Internal names used (besides build_scene/simulate): ``model.Model`` and its ``cand``,
``n_cand``, ``cstate``, ``cseg``, ``normals``, ``lam_n``, ``slip_sign``, ``f_fric``, ``mass``,
``f_applied``, ``refresh_candidates``, ``update_contacts``, ``total_force``;
``simulate.make_integrator``, ``simulate.initial_state``; ``contact.structure`` FREE/SLIP/STICK.
"""
from __future__ import annotations

import numpy as np
import pytest

from icelattice import config as cfg_mod
from icelattice import sampling
from icelattice.contact import structure as cs
from icelattice.model import Model
from icelattice.scene import build_scene
from icelattice.simulate import initial_state, make_integrator

from test_contact import BLOCK_N, PRESS, block_scene

INTEGRATORS = [("hht", 0.0), ("hht", 0.1), ("hht-newton", 0.0), ("explicit", 0.0)]
IDS = [f"{i}-a{a:g}" for i, a in INTEGRATORS]


def check_run(scene, n_steps, force_at=None):
    """Step ``scene`` as ``simulate`` does and check every contact node at every step.

    Returns counts of (stick steps, stick->slip switches, slip steps, slip->stick catches)."""
    model = Model(scene, implicit=scene.integrator != "explicit")
    integ = make_integrator(scene, model)
    s = initial_state(scene, model)
    if force_at is not None:
        model.f_applied[:] = force_at(0)
    terms = model.total_force(s.x, s.v, s.f, step=0, t=0.0)
    model.refresh_candidates(s.x, force=True)
    terms = integ.init(s, terms) or terms
    mu = scene.mu_structure
    counts = dict(stick=0, to_slip=0, slip=0, to_stick=0, released=0)
    ln_prev = np.zeros(model.n)  # lambda_n recomputed here at the end of the previous step
    caught_prev = np.zeros(model.n, bool)
    scale = 0.0
    for k in range(1, n_steps + 1):
        if force_at is not None:
            model.f_applied[:] = force_at(k)
        state0 = model.cstate.copy()
        sign0 = model.slip_sign.copy()
        terms = integ.step(s, k, terms)
        fric = model.f_fric.copy()  # the structure friction applied over this step
        model.refresh_candidates(s.x)
        cand = model.cand[:model.n_cand].copy()
        lam = model.mass[:, None] * s.a - s.f  # force of the structure on each node
        out = model.update_contacts(s).copy()
        state1 = model.cstate
        fn_sum = ft_sum = 0.0
        caught = np.zeros(model.n, bool)
        for i in cand:
            if state0[i] == cs.FREE:
                if state1[i] != cs.FREE:  # caught this step: its multiplier is an estimate
                    caught[i] = True
                    fn_sum += model.lam_n[i]
                    assert model.lam_n[i] >= 0.0
                continue
            n = model.normals[model.cseg[i]]
            t = np.array([-n[1], n[0]])
            ln, lt = lam[i] @ n, lam[i] @ t
            scale = max(scale, abs(ln), abs(lt))
            tol = 1e-9 * max(scale, 1.0)
            if ln < 0.0:
                assert state1[i] == cs.FREE, (k, i, ln)  # the structure cannot pull
                counts["released"] += 1
                continue
            assert state1[i] != cs.FREE
            assert model.lam_n[i] == pytest.approx(ln, rel=1e-12, abs=tol)
            fn_sum += ln
            if state0[i] == cs.STICK:
                assert np.abs(fric[i]).max() == 0.0, "friction force on a sticking node"
                if state1[i] == cs.STICK:
                    assert abs(lt) <= mu * ln + tol, (k, i, lt, ln)
                    ft_sum -= lt
                    counts["stick"] += 1
                else:  # left the cone: slip against the multiplier, reported on the cone
                    assert abs(lt) > mu * ln - tol, (k, i, lt, ln)
                    assert model.slip_sign[i] == -np.sign(lt)
                    ft_sum += mu * ln * model.slip_sign[i]
                    counts["to_slip"] += 1
                continue
            # slipping over the step: Coulomb force on the cone, from the previous multiplier
            if not caught_prev[i]:
                want = -mu * ln_prev[i] * sign0[i] * t
                np.testing.assert_allclose(fric[i], want, rtol=1e-12, atol=tol)
            assert abs(fric[i] @ n) <= tol  # no normal part
            vt = s.v[i] @ t  # after update_contacts: zero if caught sticking
            ft_sum += mu * ln * sign0[i]  # slip friction on the cone, on the structure
            if state1[i] == cs.STICK:
                assert vt == pytest.approx(0.0, abs=1e-12)
                counts["to_stick"] += 1
            else:
                assert state1[i] == cs.SLIP and model.slip_sign[i] == sign0[i]
                assert vt * sign0[i] >= 0.0, (k, i, vt, sign0[i])  # slides the way it slips
                counts["slip"] += 1
        # the recorded totals are these node forces
        assert out[0] == pytest.approx(fn_sum, rel=1e-12, abs=1e-9 * max(scale, 1.0))
        assert out[1] == pytest.approx(ft_sum, rel=1e-9, abs=1e-9 * max(scale, 1.0))
        ln_prev = np.array([lam[i] @ model.normals[max(model.cseg[i], 0)] for i in range(model.n)])
        caught_prev = caught
        integ.after_contact(s)
    return counts


@pytest.mark.parametrize("integrator,alpha", INTEGRATORS, ids=IDS)
def test_block_friction_cone_node_by_node(integrator, alpha):
    """Block pressed by N = 1 kN per node, tangential load ramping from 0 to 2 mu N over
    0.2 s (stick until it passes mu N, then slip), then -2 mu N (decelerate, reverse)."""
    mu = 0.3
    T = 2.0 * mu * PRESS

    def force_at(k):
        ty = T * min(k / 200.0, 1.0) if k < 300 else -T
        return np.tile([PRESS, ty], (BLOCK_N, 1))

    s = block_scene(integrator, alpha, mu=mu)
    counts = check_run(s, 500, force_at)
    # every regime happened: sticking, the switch at the cone, slipping, the catch at the
    # reversal of the velocity, slipping the other way
    assert counts["stick"] > 100 and counts["to_slip"] >= BLOCK_N
    assert counts["slip"] > 100 and counts["to_stick"] >= BLOCK_N, counts


@pytest.mark.parametrize("integrator,alpha", [("hht", 0.1), ("explicit", 0.0)], ids=["hht-a0.1", "explicit"])
def test_sheet_on_an_inclined_wall_friction_cone_node_by_node(integrator, alpha):
    cfg = cfg_mod.resolve_config({}, ["sheet.length_m=10", "sheet.width_m=6",
                                      "structure.kind=inclined", "structure.angle_deg=20",
                                      "structure.center_y_m=0", "contact.mu_structure=0.1"])
    sh = sampling.sample_sheet(cfg, np.random.default_rng(0))
    s = build_scene(cfg, sh, 0.5)
    s.integrator, s.alpha = integrator, alpha
    counts = check_run(s, 600)
    assert counts["stick"] > 50 and counts["slip"] > 50, counts
    assert counts["to_slip"] >= 1 and counts["to_stick"] >= 1, counts  # both transitions
