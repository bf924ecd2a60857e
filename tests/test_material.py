"""Stiffness calibration, energy-consistent length rule, random material, sheet sampling."""
import math

import numpy as np
import pytest
from scipy import stats

from icelattice.geometry import element_lengths, perturb_positions, triangular_lattice
from icelattice.material import (length_adjusted_stiffness, regular_stiffness,
                                 sample_material, truncated_gaussian)
from icelattice.sampling import build_sheet
from icelattice.sheet import Sheet

S3 = math.sqrt(3.0)

MATERIAL = dict(youngs_modulus_Pa=1.0e7, calibration="paper", density_kg_m3=920.0,
                thickness_m=1.0, damping_ratio=0.01, critical_strain=0.01,
                weak_fraction=0.10, weak_factor=0.1, cov_stiffness=0.1, cov_damping=0.1,
                cov_strength=0.1)


def lattice_energy_density(k, t, strain, h=1.0):
    """Strain energy per node / cell volume of an interior node of a regular lattice."""
    lat = triangular_lattice(8 * h * S3 / 2, 8 * h, h)
    pos, el = lat.positions_m, lat.elements
    d = pos[el[:, 1]] - pos[el[:, 0]]
    l0 = np.hypot(*d.T)
    dl = np.einsum("ei,ij,ej->e", d, strain, d) / l0  # linear elongation
    e_el = 0.5 * k * dl ** 2
    e_node = np.zeros(lat.n_nodes)
    np.add.at(e_node, el[:, 0], e_el / 2)
    np.add.at(e_node, el[:, 1], e_el / 2)
    deg = np.bincount(el.ravel(), minlength=lat.n_nodes)
    inner = np.flatnonzero(deg == 6)
    return e_node[inner] / (lat.cell_area_m2 * t)


@pytest.mark.parametrize("h", [1.0, 0.3])
def test_lattice_moduli_facts(h):
    """C11 = 3 sqrt3 k / 4t, lambda = mu = sqrt3 k / 4t, independent of h."""
    k, t = 2.0e6, 0.8
    C11 = 3 * S3 * k / (4 * t)
    lam = mu = S3 * k / (4 * t)
    assert C11 == pytest.approx(lam + 2 * mu)
    rng = np.random.default_rng(0)
    for _ in range(3):
        a = rng.normal(size=(2, 2))
        eps = 1e-3 * (a + a.T) / 2
        w = lattice_energy_density(k, t, eps, h)
        w_cont = 0.5 * lam * np.trace(eps) ** 2 + mu * np.sum(eps * eps)
        np.testing.assert_allclose(w, w_cont, rtol=1e-10)
    # Young's moduli and Poisson ratios from lambda, mu
    e_plane_strain = mu * (3 * lam + 2 * mu) / (lam + mu)
    assert e_plane_strain == pytest.approx(5 * S3 * k / (8 * t))
    assert lam / (2 * (lam + mu)) == pytest.approx(0.25)
    e_plane_stress = 4 * mu * (lam + mu) / (lam + 2 * mu)
    assert e_plane_stress == pytest.approx(2 * k / (S3 * t))
    assert lam / (lam + 2 * mu) == pytest.approx(1 / 3)


def test_regular_stiffness_calibrations():
    E, t = 1.0e7, 1.0
    k_paper = regular_stiffness(E, "paper", t)
    assert k_paper == pytest.approx(4 * E * t / (3 * S3))
    assert 3 * S3 * k_paper / (4 * t) == pytest.approx(E)  # eq. 3
    k_y = regular_stiffness(E, "youngs", t)
    assert 5 * S3 * k_y / (8 * t) == pytest.approx(E)  # plane-strain Young's modulus
    assert k_y / k_paper == pytest.approx(6 / 5)
    assert regular_stiffness(E, "paper", 2.0) == pytest.approx(2 * k_paper)


def test_regular_stiffness_bad_input():
    with pytest.raises(ValueError, match=r"material.calibration.*paper.*youngs"):
        regular_stiffness(1e7, "plane-stress", 1.0)
    with pytest.raises(ValueError, match="material.youngs_modulus_Pa"):
        regular_stiffness(-1.0, "paper", 1.0)


@pytest.mark.parametrize("orientation", ["y", "x"])
def test_length_rule_energy_identity(orientation):
    lat = triangular_lattice(20.0, 15.0, 1.0, orientation)
    p = perturb_positions(lat, 0.45, np.random.default_rng(1), flat_faces=False)
    l_reg = element_lengths(lat.positions_m, lat.elements)
    l0 = element_lengths(p, lat.elements)
    k_reg = regular_stiffness(1e7, "paper", 1.0)
    k_e = length_adjusted_stiffness(k_reg, l_reg, l0)
    assert np.ptp(k_e) > 0.3 * k_reg  # the rule really varies
    # isotropic strain eps: every element (of the perturbed lattice, in its own
    # direction) elongates by eps * l0
    eps = 2e-3
    d = p[lat.elements[:, 1]] - p[lat.elements[:, 0]]
    dl = np.einsum("ei,ij,ej->e", d, eps * np.eye(2), d) / l0
    np.testing.assert_allclose(dl, eps * l0, rtol=1e-12)
    energy_pert = np.sum(0.5 * k_e * dl ** 2)
    energy_reg = np.sum(0.5 * k_reg * (eps * l_reg) ** 2)
    assert energy_pert == pytest.approx(energy_reg, rel=1e-12)
    np.testing.assert_allclose(0.5 * k_e * dl ** 2, 0.5 * k_reg * (eps * l_reg) ** 2,
                               rtol=1e-12)


def big_sample(**over):
    lat = triangular_lattice(160.0, 100.0, 1.0)  # ~56,000 elements
    p = perturb_positions(lat, 0.2, np.random.default_rng(3))
    kw = dict(MATERIAL, **over)
    return lat, p, sample_material(lat, p, np.random.default_rng(4), **kw)


def test_nominal_values_with_zero_cov():
    lat, p, mat = big_sample(cov_stiffness=0.0, cov_damping=0.0, cov_strength=0.0,
                             weak_fraction=0.0)
    l0 = element_lengths(p, lat.elements)
    l_reg = element_lengths(lat.positions_m, lat.elements)
    k_nom = regular_stiffness(1e7, "paper", 1.0) * (l_reg / l0) ** 2
    assert np.array_equal(mat["l0_m"], l0)
    assert np.array_equal(mat["k_N_m"], k_nom)
    mu = 920.0 * 1.0 * lat.cell_area_m2 / 2
    assert np.array_equal(mat["c_N_s_m"], 2 * 0.01 * np.sqrt(k_nom * mu))
    assert np.array_equal(mat["dl_lim_m"], 0.01 * l0)
    assert not mat["weak"].any()
    for key in ("k_N_m", "c_N_s_m", "l0_m", "dl_lim_m", "weak"):
        assert mat[key].shape == (lat.n_elements,)


def test_gaussian_statistics():
    cov = 0.1
    _, _, mat0 = big_sample(cov_stiffness=0.0, cov_damping=0.0, cov_strength=0.0,
                            weak_fraction=0.0)
    _, _, mat = big_sample(cov_stiffness=cov, cov_damping=cov, cov_strength=cov,
                           weak_fraction=0.0)
    n = mat["k_N_m"].size
    # truncated at +- 3 sigma: std of the truncated standard normal
    s_trunc = stats.truncnorm(-3, 3).std()
    for key in ("k_N_m", "c_N_s_m", "dl_lim_m"):
        r = mat[key] / mat0[key] - 1.0  # (value - nominal) / nominal
        assert abs(r.mean()) < 4 * cov / math.sqrt(n)
        assert r.std() == pytest.approx(cov * s_trunc, rel=4 / math.sqrt(2 * n))
        assert np.abs(r).max() <= 3 * cov * (1 + 1e-12)
        assert np.abs(r).max() > 2.5 * cov
    # the three fields are drawn independently
    rk = mat["k_N_m"] / mat0["k_N_m"] - 1
    rc = mat["c_N_s_m"] / mat0["c_N_s_m"] - 1
    assert abs(np.corrcoef(rk, rc)[0, 1]) < 4 / math.sqrt(n)


def test_truncation_large_cov():
    rng = np.random.default_rng(9)
    nominal = np.full(200_000, 3.0)
    v = truncated_gaussian(nominal, 0.8, rng)
    w = 0.95
    assert v.min() > 0.0
    assert v.min() >= 3.0 * (1 - w) * (1 - 1e-12) and v.max() <= 3.0 * (1 + w) * (1 + 1e-12)
    assert v.mean() == pytest.approx(3.0, rel=4 * 0.8 / math.sqrt(nominal.size))
    # truncated at +- w / cov sigmas
    s = stats.truncnorm(-w / 0.8, w / 0.8).std() * 0.8 * 3.0
    assert v.std() == pytest.approx(s, rel=0.01)
    assert np.array_equal(truncated_gaussian(nominal, 0.0, rng), nominal)


def test_weak_elements():
    lat, _, mat = big_sample(weak_fraction=0.137, weak_factor=0.25, cov_strength=0.0)
    e = lat.n_elements
    assert mat["weak"].dtype == bool
    assert mat["weak"].sum() == round(0.137 * e)
    np.testing.assert_allclose(mat["dl_lim_m"][mat["weak"]],
                               0.25 * 0.01 * mat["l0_m"][mat["weak"]], rtol=1e-15)
    np.testing.assert_allclose(mat["dl_lim_m"][~mat["weak"]], 0.01 * mat["l0_m"][~mat["weak"]],
                               rtol=1e-15)
    _, _, mat_all = big_sample(weak_fraction=1.0)
    assert mat_all["weak"].all()


def test_material_reproducible():
    lat = triangular_lattice(30.0, 20.0, 1.0)
    p = perturb_positions(lat, 0.3, np.random.default_rng(0))
    a = sample_material(lat, p, np.random.default_rng(5), **MATERIAL)
    b = sample_material(lat, p, np.random.default_rng(5), **MATERIAL)
    c = sample_material(lat, p, np.random.default_rng(6), **MATERIAL)
    for key in a:
        assert np.array_equal(a[key], b[key])
    assert not np.array_equal(a["k_N_m"], c["k_N_m"])
    assert not np.array_equal(a["weak"], c["weak"])


@pytest.mark.parametrize("key, value", [
    ("weak_fraction", 1.5), ("weak_fraction", -0.1), ("weak_factor", 0.0),
    ("weak_factor", 2.0), ("critical_strain", 0.0), ("damping_ratio", -0.01),
    ("cov_stiffness", -0.1), ("cov_damping", 1.5), ("cov_strength", float("nan")),
    ("density_kg_m3", 0.0), ("youngs_modulus_Pa", 0.0), ("calibration", "bogus"),
])
def test_material_bad_input(key, value):
    lat = triangular_lattice(5.0, 5.0, 1.0)
    kw = dict(MATERIAL, **{key: value})
    with pytest.raises(ValueError, match=f"material.{key}"):
        sample_material(lat, lat.positions_m, np.random.default_rng(0), **kw)


def test_bad_input_message_names_range():
    lat = triangular_lattice(5.0, 5.0, 1.0)
    kw = dict(MATERIAL, weak_fraction=1.5)
    with pytest.raises(ValueError, match=r"material\.weak_fraction must be in \[0, 1\], got 1\.5"):
        sample_material(lat, lat.positions_m, np.random.default_rng(0), **kw)


# --- sampling ------------------------------------------------------------------------

SHEET = dict(length_m=30.0, width_m=20.0, spacing_m=1.0, orientation="y", perturbation=0.3,
             flat_faces=True, thickness_m=1.0)


def material_kwargs():
    kw = dict(MATERIAL)
    kw.pop("thickness_m")
    return kw


def test_build_sheet_reproducible():
    a = build_sheet(**SHEET, rng=np.random.default_rng(2008), **material_kwargs())
    b = build_sheet(**SHEET, rng=np.random.default_rng(2008), **material_kwargs())
    c = build_sheet(**SHEET, rng=np.random.default_rng(2009), **material_kwargs())
    assert isinstance(a, Sheet)
    for name in ("positions_m", "mass_kg", "role", "elements", "k_N_m", "c_N_s_m", "l0_m",
                 "dl_lim_m", "weak"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.array_equal(a.positions_m, c.positions_m)
    assert a.mass_kg.sum() == pytest.approx(920.0 * 30.0 * 20.0, rel=1e-10)
    assert a.n_elements == a.k_N_m.size and a.weak.sum() == round(0.1 * a.n_elements)
    np.testing.assert_allclose(a.l0_m, element_lengths(a.positions_m, a.elements))


def test_build_sheet_draw_order():
    """build_sheet = lattice -> perturb -> masses -> material, on one generator."""
    rng = np.random.default_rng(77)
    lat = triangular_lattice(30.0, 20.0, 1.0, "y")
    p = perturb_positions(lat, 0.3, rng, flat_faces=True)
    mat = sample_material(lat, p, rng, **MATERIAL)
    s = build_sheet(**SHEET, rng=np.random.default_rng(77), **material_kwargs())
    assert np.array_equal(s.positions_m, p)
    for key, value in mat.items():
        assert np.array_equal(getattr(s, key), value)
