"""Integrators own only their own state (issue 9 item 2).

- making an integrator writes nothing on the ``Model``: the matrix and predictor
  coefficients of HHT and the friction an integrator applied over a step
  (``friction_applied``, read by the energy books) are the integrator's;
- ``Model.total_force`` takes the matrix coefficients as an argument: with them it gives the
  same forces as without (one per-bond rule in both kernels, summed in the same element
  order) and assembles ``M + a_k K + a_c C``, checked against an independent scipy assembly;
- integrators call the force field and the constraint set, not the model: a step reads no
  attribute of the ``Model`` at all (a proxy records every read), the set-up only which
  parts to call, and the integrators' source names none of the model's arrays.
"""
from __future__ import annotations

import ast
import inspect

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.integrators import explicit as explicit_mod
from icelattice.integrators import hht as hht_mod
from icelattice.integrators.explicit import _element_matrix
from icelattice.model import ForceTerms, Model
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.simulate import initial_state, make_integrator


def _scene(integrator):
    cfg = resolve_config({"sheet": {"length_m": 6.0, "width_m": 4.0},
                          "loading": {"end_time_s": 0.01},
                          "solver": {"integrator": integrator, "n_snapshots": 0}})
    return build_scene(cfg, sample_sheet(cfg, 3), 0.5)


def _snapshot(model):
    """The model's attributes: names, and each one's identity (arrays are allocated once, so
    an integrator that re-binds one, or sets a scalar/tuple, changes this)."""
    return {name: id(value) for name, value in vars(model).items()}


@pytest.mark.parametrize("integrator", ["explicit", "hht", "hht-newton"])
def test_integrator_writes_no_model_attribute(integrator):
    scene = _scene(integrator)
    model = Model(scene, implicit=integrator != "explicit")
    before = _snapshot(model)
    integ = make_integrator(scene, model)
    assert _snapshot(model) == before
    for name in ("matrix_coefficients", "predictor", "friction_applied"):
        assert not hasattr(model, name), name
    assert integ.friction_applied.shape == (model.n, 2)
    # the first steps (set-up, init, a step) re-bind nothing on the model either
    s = initial_state(scene, model)
    terms = integ.forces(s.x, s.v, s.f, step=0, t=0.0, terms=ForceTerms())
    model.refresh_candidates(s.x, force=True)
    terms = integ.init(s, terms) or terms
    after_init = _snapshot(model)
    integ.step(s, 1, terms)
    assert _snapshot(model) == after_init
    for name in ("matrix_coefficients", "predictor", "friction_applied"):
        assert not hasattr(model, name), name


def test_total_force_matrix_argument():
    scene = _scene("hht")
    model = Model(scene, implicit=True)
    rng = np.random.default_rng(7)
    s = initial_state(scene, model)
    h = scene.sheet.spacing_m
    # a strained, moving state below the failure strain (no element breaks: both calls see
    # the same alive mask)
    x = s.x + 1e-4 * h * rng.standard_normal(s.x.shape)
    v = 0.1 * rng.standard_normal(s.v.shape)
    f_plain, f_mat = np.zeros_like(x), np.zeros_like(x)
    a_k, a_c = 3.0e-7, 2.0e-4  # s^2, s: any positive values
    t0 = model.total_force(x, v, f_plain, allow_break=False)
    t1 = model.total_force(x, v, f_mat, allow_break=False, matrix=(a_k, a_c, False))
    # the same bond rule and element order, compiled in two kernels (which may contract
    # a multiply-add differently): each node sums <= 6 element forces, so the two agree to
    # a few eps times the sum of the magnitudes of the element forces at the node
    el, alive = model.elements, model.alive != 0
    d = x[el[:, 1]] - x[el[:, 0]]
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / length[:, None]
    dvn = np.einsum("ij,ij->i", v[el[:, 1]] - v[el[:, 0]], u)
    s_e = np.abs(model.k * (length - model.l0)) + np.abs(model.c * dvn)
    mag = np.zeros(model.n)
    np.add.at(mag, el[:, 0], s_e)
    np.add.at(mag, el[:, 1], s_e)
    tol_f = 8.0 * np.finfo(float).eps * mag[:, None]
    assert (np.abs(f_mat - f_plain) <= tol_f).all()
    # energy sums over the E elements in the same order: they differ by ~E eps relative
    # (E ~ 1e2 here), far below 1e-12
    assert t1.strain_J == pytest.approx(t0.strain_J, rel=1e-12)
    assert t1.damping_W == pytest.approx(t0.damping_W, rel=1e-12)
    # independent assembly: M + sum_e (a_k k_e + a_c c_e) B_e^T u u^T B_e at x
    w = np.where(alive, a_k * model.k + a_c * model.c, 0.0)
    ref = _element_matrix(model.n, el, w, u).toarray() + np.diag(np.repeat(model.mass, 2))
    got = model.matrix.to_scipy().toarray()
    # the entries are sums of <= 7 terms of magnitude <= max|ref|: round-off 8 eps max|ref|
    tol = 8.0 * np.finfo(float).eps * np.abs(ref).max()
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=tol)
    # without the argument nothing is assembled: the matrix keeps its values
    model.matrix.diag[:] = -1.0
    model.total_force(x, v, f_plain, allow_break=False)
    assert (model.matrix.diag == -1.0).all()


class _ReadRecorder:
    """A stand-in for a Model that records the name of every attribute read through it."""

    def __init__(self, model):
        object.__setattr__(self, "_model", model)
        object.__setattr__(self, "reads", [])

    def __getattr__(self, name):
        self.reads.append(name)
        return getattr(self._model, name)

    def __setattr__(self, name, value):
        self.reads.append("set " + name)
        setattr(self._model, name, value)


#: what an integrator may take from the model at set-up: the parts it calls, the scene
#: (data: dt, the sheet for its scales) and the node count (its own buffers)
SETUP_READS = {"forcefield", "constraints", "scene", "n"}


def _part_arrays(model):
    """(part, name) -> id of every array the parts own (allocated once per run)."""
    parts = dict(ff=model.forcefield, bonds=model.forcefield.bonds,
                 friction=model.forcefield.friction, applied=model.forcefield.applied,
                 cons=model.constraints)
    return {(p, name): id(v) for p, obj in parts.items() for name, v in vars(obj).items()
            if isinstance(v, np.ndarray)}


@pytest.mark.parametrize("integrator,mount", [("explicit", False), ("hht", False),
                                              ("hht-newton", False), ("explicit", True),
                                              ("hht", True)])
def test_integrators_read_no_model_attribute(integrator, mount):
    over = {"sheet": {"length_m": 12.0, "width_m": 8.0}, "loading": {"end_time_s": 0.4},
            "solver": {"integrator": integrator, "n_snapshots": 0}}
    if mount:
        over["structure"] = {"mount": "spring", "mass_kg": 2.0e4, "stiffness_N_m": 5.0e6,
                             "damping_ratio": 0.05}
    cfg = resolve_config(over)
    scene = build_scene(cfg, sample_sheet(cfg, 3), 0.5)
    model = Model(scene, implicit=integrator != "explicit")
    proxy = _ReadRecorder(model)
    integ = make_integrator(scene, proxy)
    s = initial_state(scene, model)
    terms = integ.forces(s.x, s.v, s.f, step=0, t=0.0, terms=ForceTerms())
    model.refresh_candidates(s.x, force=True)
    terms = integ.init(s, terms) or terms
    assert set(proxy.reads) <= SETUP_READS, sorted(set(proxy.reads) - SETUP_READS)
    proxy.reads.clear()
    arrays = _part_arrays(model)
    n_contact = 0
    for step in range(1, 400):
        terms = integ.step(s, step, terms)
        model.refresh_candidates(s.x)
        n_contact = max(n_contact, int(model.update_contacts(s)[5]))
        integ.after_contact(s)
    assert proxy.reads == []
    assert _part_arrays(model) == arrays  # no integrator re-binds a part's array
    # the steps took every path: breaks (the closing correction), lip pairs in the
    # matrix / forces, structure contact
    assert model.n_broken > 0 and model.lips.n_pairs > 0 and n_contact > 0


#: every name a Model delegates to its parts, and its force/contact methods
MODEL_NAMES = ({name for name, v in vars(Model).items() if isinstance(v, property)}
               | {"total_force", "apply_constraints", "friction", "update_contacts",
                  "refresh_candidates", "lip_forces_implicit"})


def _model_reads(source):
    """(method, attribute) for each ``m.X`` / ``model.X`` / ``self.m.X`` in ``source`` with X
    a model name (the compiled loop's set-up, ``compiled_loop``, excepted: the loops are
    set up from the model's arrays)."""
    out = []
    for fn in ast.walk(ast.parse(source)):
        if not isinstance(fn, ast.FunctionDef) or fn.name == "compiled_loop":
            continue
        for node in ast.walk(fn):
            if not isinstance(node, ast.Attribute) or node.attr not in MODEL_NAMES:
                continue
            base = node.value
            if (isinstance(base, ast.Name) and base.id in ("m", "model")) or (
                    isinstance(base, ast.Attribute) and base.attr == "m"
                    and isinstance(base.value, ast.Name) and base.value.id == "self"):
                out.append((fn.name, node.attr))
    return out


def test_integrator_source_names_no_model_array():
    assert {"mass", "ctype", "cnorm", "g", "matrix", "lips", "f_fric"} <= MODEL_NAMES
    for cls in (hht_mod.HHT, explicit_mod.Explicit):
        assert _model_reads(inspect.getsource(cls)) == [], cls.__name__
    # the check finds such reads where there are some
    src = ("class A:\n    def step(self, model):\n        m = self.m\n"
           "        return self.m.mass, m.ctype, model.g, self.ff.mass\n"
           "    def compiled_loop(self):\n        return self.m.k\n")
    assert _model_reads(src) == [("step", "mass"), ("step", "ctype"), ("step", "g")]


def test_force_field_sums_its_parts():
    """ForceField.forces = bonds + crack lips + structure friction + applied forces, each
    part's force computed on its own (the bonds by numpy), at a broken, contacting state;
    its friction output is the lips' and the structure's friction."""
    from icelattice.contact.lips import lip_forces

    cfg = resolve_config({"sheet": {"length_m": 12.0, "width_m": 8.0},
                          "loading": {"end_time_s": 0.4},
                          "solver": {"integrator": "explicit", "n_snapshots": 0}})
    scene = build_scene(cfg, sample_sheet(cfg, 3), 0.5)
    rng = np.random.default_rng(11)
    scene.applied_force_N = 1e3 * rng.standard_normal((scene.sheet.n_nodes, 2))
    model = Model(scene, implicit=False)
    integ = make_integrator(scene, model)
    s = initial_state(scene, model)
    terms = integ.forces(s.x, s.v, s.f, step=0, t=0.0, terms=ForceTerms())
    model.refresh_candidates(s.x, force=True)
    terms = integ.init(s, terms) or terms
    for step in range(1, 400):  # to a state with breaks, lip pairs, slipping contacts
        terms = integ.step(s, step, terms)
        model.refresh_candidates(s.x)
        model.update_contacts(s)
        integ.after_contact(s)
    ff = model.forcefield
    ff.friction.update()
    assert ff.friction.active and np.abs(ff.friction.force).max() > 0.0
    f = np.zeros_like(s.x)
    t = ff.forces(s.x, s.v, f, allow_break=False, terms=ForceTerms())
    assert t.n_lip_contacts > 0 and model.n_broken > 0
    # the parts on their own: intact elements by numpy (eq. 5), the lips' kernel on the
    # pair list the evaluation kept, the friction and the applied forces
    el, alive = model.elements, model.alive != 0
    d = s.x[el[:, 1]] - s.x[el[:, 0]]
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / length[:, None]
    dvn = np.einsum("ij,ij->i", s.v[el[:, 1]] - s.v[el[:, 0]], u)
    sig = np.where(alive, model.k * (length - model.l0) + model.c * dvn, 0.0)
    f_bonds = np.zeros_like(f)
    np.add.at(f_bonds, el[:, 0], sig[:, None] * u)
    np.add.at(f_bonds, el[:, 1], -sig[:, None] * u)
    lp = model.lips
    f_lips, ff_lips = np.zeros_like(f), np.zeros_like(f)
    pot, _, _, nact = lip_forces(s.x, s.v, lp.pairs, lp.pair_d, lp.n_pairs, lp.k_lip, lp.c_lip,
                                 lp.mu, model.mass, lp.dt, f_lips, ff_lips)
    assert nact == t.n_lip_contacts
    ref = f_bonds + f_lips + ff.friction.force + scene.applied_force_N
    # each node sums <= 6 element forces, a few lip forces, the friction and the applied
    # force in another order than numpy, and numpy's hypot rounds l differently from the
    # kernel's sqrt: an element force k (l - l0) + c dvn carries ~eps (k l + c |v_j - v_i|)
    # (the round-off of l and dvn, not of the small difference). So they agree to a few eps
    # times the sum of those magnitudes at the node
    s_mag = np.abs(sig) + model.k * length + model.c * np.hypot(
        *(s.v[el[:, 1]] - s.v[el[:, 0]]).T)
    s_mag = np.where(alive, s_mag, 0.0)
    mag = np.zeros(model.n)
    np.add.at(mag, el[:, 0], s_mag)
    np.add.at(mag, el[:, 1], s_mag)
    mag = (mag[:, None] + np.abs(f_lips) + np.abs(ff.friction.force)
           + np.abs(scene.applied_force_N))
    assert (np.abs(f - ref) <= 16.0 * np.finfo(float).eps * mag).all()
    np.testing.assert_array_equal(ff.friction_state, ff_lips + ff.friction.force)
    se = 0.5 * np.sum(np.where(alive, model.k * (length - model.l0) ** 2, 0.0))
    assert t.strain_J == pytest.approx(se + pot, rel=1e-12)  # E ~ 3e2 terms: ~E eps
