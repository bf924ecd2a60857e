"""Crack-lip friction energy (paper section 2.2, eq. 7) measured where the books can close:
alpha = 0 (HHT) and the explicit scheme, a sliding collision of two lattice fragments
(test_contact's: A hits B at 1 m/s normal with 0.3 m/s tangential, node to node).

The fragments are deformable, so the friction energy is not the change of one kinetic
term: sticking lips pass tangential momentum on without dissipating (into rotation and
vibration), and with mu = 0 the node-to-node geometry alone changes the centres' relative
tangential velocity. What is exact is the balance: with alpha = 0 the books
``KE + SE + damping + friction = E0 + work`` leave only the scheme's own residual, which
the same collision without friction measures. So the friction book is checked by

    mismatch = friction_dissipated_J + (damping(mu) - damping(0)) - (E_mech(0) - E_mech(mu))

at the end: the extra energy lost with friction on, against what the books say took it.

- explicit: |mismatch| <= 1 % of the friction energy (measured 0.1 %), the residual within
  that of the frictionless run + 2 %, and within 1e-3 E0;
- one-solve HHT at alpha = 0: its lip forces enter at the predicted state, a first-order
  error (measured mismatch 7.0, 3.9, 2.1 J at dt, dt/2, dt/4 of 84 J): the mismatch halves
  with dt (ratio 1.5-2.5) and is below 10 % of the friction energy at T_crit/10. A friction
  book off by a fixed share would not fall with dt;
- the friction energy is a real share of the collision (> 1 % of E0) and grows only.
  (It depends on dt itself, 77 -> 67 J from T_crit/10 to /40 in both schemes: the stick
  cap m_red |vt| / dt of the lip friction is dt-dependent.)

Names used: test_contact.two_fragments, test_contact.CFG (build_scene + simulate).
"""
from __future__ import annotations

import numpy as np
import pytest

from icelattice.scene import build_scene
from icelattice.simulate import simulate

from test_contact import CFG, H, two_fragments


def collision(mu, integrator, refine=1):
    """History of the sliding collision over 250 steps of T_crit/10 (refine: dt / refine)."""
    sh, na = two_fragments(mirrored=True, gap=1.05 * H)
    s = build_scene(CFG, sh, 0.1)
    s.contact_enabled = False
    s.mu_ice, s.integrator, s.alpha = mu, integrator, 0.0
    s.dt_s /= refine
    s.record_every, s.n_snapshots = 1, 0
    v0 = np.zeros((sh.n_nodes, 2))
    v0[:na] = (1.0, 0.3)
    return simulate(s, n_steps=250 * refine, v0=v0).history


def books(mu, integrator, refine=1):
    h0, h = collision(0.0, integrator, refine), collision(mu, integrator, refine)
    e0 = h.initial_energy_J.iloc[0]
    assert e0 == pytest.approx(h0.initial_energy_J.iloc[0]) and (h.external_work_J == 0).all()
    fric = h.friction_dissipated_J.to_numpy()
    assert (h0.friction_dissipated_J == 0).all()
    assert fric[-1] > 0.01 * e0, fric[-1]
    assert np.diff(fric).min() >= -1e-3 * fric[-1]  # grows (see test_contact on sticking)
    mech = lambda hh: (hh.kinetic_energy_J + hh.strain_energy_J).to_numpy()  # noqa: E731
    extra_loss = mech(h0)[-1] - mech(h)[-1]
    d_damp = h.damping_dissipated_J.iloc[-1] - h0.damping_dissipated_J.iloc[-1]
    return fric[-1] + d_damp - extra_loss, fric[-1], e0, h, h0


@pytest.mark.parametrize("mu", [0.1, 0.5])
def test_explicit_lip_friction_energy_closes_the_books(mu):
    mismatch, fric, e0, h, h0 = books(mu, "explicit")
    assert abs(mismatch) <= 0.01 * fric, (mismatch, fric)
    res, res0 = h.energy_residual_J.to_numpy(), h0.energy_residual_J.to_numpy()
    assert np.abs(res).max() <= np.abs(res0).max() + 0.02 * fric
    assert np.abs(res).max() <= 1e-3 * e0


def test_hht_alpha_0_lip_friction_mismatch_falls_with_dt():
    m1, f1, e0, _, _ = books(0.5, "hht", 1)
    m2, f2, _, _, _ = books(0.5, "hht", 2)
    assert abs(m1) <= 0.1 * f1, (m1, f1)
    assert 1.5 <= m1 / m2 <= 2.5, (m1, m2)
