"""Verification: static elastic moduli of the lattice against the analytic results.

Facts under test (central-force triangular lattice of springs k, thickness t = 1 m;
see icelattice.material and docs/model.md, "3. Eq. 3 and the calibration"):

* C11 = lambda + 2 mu = 3 sqrt(3) k / 4   (uniaxial-strain modulus, eq. 3's "E");
* lambda = mu = sqrt(3) k / 4             (mu: shear modulus);
* plane strain: E = 5 sqrt(3) k / 8, nu = 1/4.

A free-lateral-face (uniaxial-stress) test of a 2D sheet measures the *in-plane*
modulus E' = E / (1 - nu^2) = 2 k / sqrt(3) and lateral ratio nu' = nu / (1 - nu) = 1/3
(the "plane stress" numbers of docs/model.md, section 3); the plane-strain E and nu follow from them by
nu = nu' / (1 + nu'), E = E' (1 - nu^2). Both readings are checked.

Static solves: the stiffness matrix K = sum_e k u u^T is assembled by the package's own
fused kernel into assembly.SystemMatrix (zero mass, a_k = 1, a_c = 0) and checked against
an independent numpy assembly; affine displacements are prescribed on the boundary
nodes, the interior is solved for with scipy, and the energy density is taken over an
interior region (half of each element's energy to each of its nodes, divided by the
region's cell area).
"""
import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from icelattice.assembly import SystemMatrix
from icelattice.forces import element_forces, element_forces_assemble
from icelattice.geometry import element_lengths, triangular_lattice
from icelattice.material import regular_stiffness
from icelattice.sampling import build_sheet

S3 = math.sqrt(3.0)
E_CONFIG = 1.0e7  # material.youngs_modulus_Pa
RHO = 920.0
K_PAPER = regular_stiffness(E_CONFIG, "paper", 1.0)


# -- helpers -----------------------------------------------------------------------------

def package_stiffness(positions, elements, k):
    """K (2N x 2N CSR) as the implicit integrator assembles it: SystemMatrix values written by
    forces.element_forces_assemble with zero mass, a_k = 1, a_c = 0, no geometric term."""
    n, e = positions.shape[0], elements.shape[0]
    mat = SystemMatrix.for_sheet(n, elements)
    zeros_n2 = np.zeros((n, 2))
    l0 = element_lengths(positions, elements)
    element_forces_assemble(
        positions, zeros_n2, elements, np.asarray(k, float), np.zeros(e), l0,
        np.full(e, np.inf), np.ones(e, np.uint8), np.zeros((n, 2)), np.zeros(e, np.uint8),
        np.zeros((e, 2)), np.zeros(e), mat.diag, mat.off, np.zeros(n), 1.0, 0.0, False,
        zeros_n2, np.zeros(2), 0.0, np.zeros((n, 2)), False, np.zeros((e, 4)), False, 0.0, 0.5)
    return mat.to_scipy().tocsr()


def numpy_stiffness(positions, elements, k):
    """Independent assembly of sum_e k_e B_e^T (u u^T) B_e."""
    d = positions[elements[:, 1]] - positions[elements[:, 0]]
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    ei, ej = elements[:, 0].astype(np.int64), elements[:, 1].astype(np.int64)
    rows, cols, vals = [], [], []
    for a in range(2):
        for b in range(2):
            w = k * u[:, a] * u[:, b]
            for p, q, s in ((ei, ei, 1.0), (ej, ej, 1.0), (ei, ej, -1.0), (ej, ei, -1.0)):
                rows.append(2 * p + a)
                cols.append(2 * q + b)
                vals.append(s * w)
    n2 = 2 * positions.shape[0]
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n2, n2))


def solve_dirichlet(K, fixed_dofs, fixed_values):
    """Displacements (2N,) with u[fixed] prescribed and K u = 0 on the other dofs."""
    n2 = K.shape[0]
    free = np.setdiff1d(np.arange(n2), fixed_dofs)
    u = np.zeros(n2)
    u[fixed_dofs] = fixed_values
    rhs = -(K[free][:, fixed_dofs] @ u[fixed_dofs])
    u[free] = spla.spsolve(K[free][:, free].tocsc(), rhs)
    return u


def node_energies(positions, elements, k, u):
    """Linear element energies k (du.n)^2 / 2, half to each node (N,)."""
    d = positions[elements[:, 1]] - positions[elements[:, 0]]
    n = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    uu = u.reshape(-1, 2)
    dl = np.einsum("ei,ei->e", uu[elements[:, 1]] - uu[elements[:, 0]], n)
    ee = 0.5 * k * dl * dl
    en = np.zeros(positions.shape[0])
    np.add.at(en, elements[:, 0], 0.5 * ee)
    np.add.at(en, elements[:, 1], 0.5 * ee)
    return en


def boundary_nodes(n_nodes, elements):
    return np.flatnonzero(np.bincount(elements.ravel(), minlength=n_nodes) < 6)


def regular_lattice(h, n_cols, n_rows):
    """Exactly equilateral lattice: L a multiple of h sqrt(3)/2, W a multiple of h."""
    lat = triangular_lattice(n_cols * h * S3 / 2.0, n_rows * h, h)
    lengths = element_lengths(lat.positions_m, lat.elements)
    np.testing.assert_allclose(lengths, h, rtol=1e-12)
    return lat


STRAINS = {
    "xx": np.array([[1.0, 0.0], [0.0, 0.0]]),
    "yy": np.array([[0.0, 0.0], [0.0, 1.0]]),
    "shear": np.array([[0.0, 0.5], [0.5, 0.0]]),  # engineering shear strain 1
    "bulk": np.eye(2),
}


def affine_energy_densities(positions, elements, k, region, region_area, eps0):
    """Energy density (J/m^3) over ``region`` for each strain in STRAINS (scaled by eps0),
    with the strain prescribed on the boundary nodes and the interior relaxed.

    Returns (densities, max non-affine displacement / max affine displacement) per case.
    """
    K = package_stiffness(positions, elements, k)
    bnd = boundary_nodes(positions.shape[0], elements)
    fixed = np.concatenate([2 * bnd, 2 * bnd + 1])
    out, nonaffine = {}, {}
    for name, eps in STRAINS.items():
        affine = (positions @ (eps0 * eps).T).reshape(-1)
        u = solve_dirichlet(K, fixed, affine[fixed])
        out[name] = node_energies(positions, elements, k, u)[region].sum() / region_area
        nonaffine[name] = np.abs(u - affine).max() / np.abs(affine).max()
    return out, nonaffine


def moduli_from_energies(w, eps0):
    """C11 (mean of xx, yy), C12, mu and the plane-strain E, nu from the energy densities.

    W_xx = C11 e^2 / 2; W_shear = mu e^2 / 2 (engineering shear e); W_bulk = (C11 + C12) e^2.
    """
    e2 = eps0 * eps0
    c11 = (w["xx"] + w["yy"]) / e2  # mean of 2 W_xx / e^2 and 2 W_yy / e^2
    mu = 2.0 * w["shear"] / e2
    c12 = w["bulk"] / e2 - c11
    e_ps = (c11 - c12) * (c11 + 2.0 * c12) / (c11 + c12)
    nu_ps = c12 / (c11 + c12)
    return dict(C11=c11, C12=c12, mu=mu, E=e_ps, nu=nu_ps)


# -- tests -------------------------------------------------------------------------------

def test_package_assembly_is_sum_k_uuT():
    """The SystemMatrix the HHT step solves with is K = sum k u u^T (here with mass 0)."""
    lat = triangular_lattice(6.0, 5.0, 1.0)
    rng = np.random.default_rng(0)
    k = K_PAPER * (1.0 + 0.1 * rng.standard_normal(lat.n_elements))
    K = package_stiffness(lat.positions_m, lat.elements, k)
    K_ref = numpy_stiffness(lat.positions_m, lat.elements, k)
    assert abs(K - K_ref).max() <= 1e-13 * abs(K_ref).max()
    assert abs(K - K.T).max() <= 1e-13 * abs(K_ref).max()
    # rigid translations and the infinitesimal rotation are in its null space
    x, y = lat.positions_m.T
    for mode in (np.c_[np.ones_like(x), 0 * x], np.c_[0 * x, np.ones_like(x)], np.c_[-y, x]):
        assert np.abs(K @ mode.reshape(-1)).max() <= 1e-12 * abs(K_ref).max() * 10.0


@pytest.mark.parametrize("h", [1.0, 0.5])
def test_regular_lattice_moduli_by_energy(h):
    """C11, mu, C12 and the plane-strain E, nu of the regular lattice from static solves.

    On the regular lattice (every node a centre of symmetry) the relaxed field is exactly
    affine, so the numerics justify a far tighter tolerance than 1 %: 1e-9.
    """
    lat = regular_lattice(h, n_cols=24, n_rows=20)
    pos, el = lat.positions_m, lat.elements
    k = np.full(lat.n_elements, K_PAPER)
    x, y = pos.T
    b = 3.0 * h
    region = (x > b) & (x < lat.length_m - b) & (y > b) & (y < lat.width_m - b)
    eps0 = 1e-4
    w, nonaffine = affine_energy_densities(pos, el, k, region,
                                           region.sum() * lat.cell_area_m2, eps0)
    for name, value in nonaffine.items():
        assert value < 1e-9, f"{name}: the regular lattice relaxed non-affinely ({value:.2e})"
    m = moduli_from_energies(w, eps0)
    kk = K_PAPER
    assert m["C11"] == pytest.approx(3 * S3 * kk / 4, rel=1e-9)
    assert 2 * w["xx"] / eps0**2 == pytest.approx(3 * S3 * kk / 4, rel=1e-9)
    assert m["mu"] == pytest.approx(S3 * kk / 4, rel=1e-9)
    assert m["C12"] == pytest.approx(S3 * kk / 4, rel=1e-9)  # lambda = mu
    assert m["E"] == pytest.approx(5 * S3 * kk / 8, rel=1e-9)
    assert m["nu"] == pytest.approx(0.25, rel=1e-9)
    # the paper calibration makes C11 the configured modulus, the youngs one E
    assert m["C11"] == pytest.approx(E_CONFIG, rel=1e-9)
    k_y = regular_stiffness(E_CONFIG, "youngs", 1.0)
    assert m["E"] * k_y / kk == pytest.approx(E_CONFIG, rel=1e-9)


@pytest.mark.parametrize("h", [1.0, 0.5])
def test_regular_lattice_forces_match_linear_stiffness(h):
    """The nonlinear force kernel at x = X + u agrees with K u (and its strain energy with
    u^T K u / 2) to first order in the strain; relaxed interior nodes are in equilibrium."""
    lat = regular_lattice(h, n_cols=12, n_rows=10)
    pos, el = lat.positions_m, lat.elements
    e = lat.n_elements
    k = np.full(e, K_PAPER)
    K = package_stiffness(pos, el, k)
    eps0 = 1e-6
    eps = eps0 * np.array([[1.0, 0.3], [0.3, -0.4]])
    bnd = boundary_nodes(lat.n_nodes, el)
    fixed = np.concatenate([2 * bnd, 2 * bnd + 1])
    affine = (pos @ eps.T).reshape(-1)
    u = solve_dirichlet(K, fixed, affine[fixed])
    x = pos + u.reshape(-1, 2)
    f = np.zeros_like(pos)
    se, dp, fe, nb = element_forces(x, np.zeros_like(pos), el, k, np.zeros(e),
                                    element_lengths(pos, el), np.full(e, np.inf),
                                    np.ones(e, np.uint8), f, np.zeros(e, np.uint8))
    assert nb == 0 and fe == 0.0 and dp == 0.0
    f_lin = -(K @ u).reshape(-1, 2)
    f_scale = K_PAPER * eps0 * h
    # geometric nonlinearity: relative corrections of order the strain (1e-6)
    assert np.abs(f - f_lin).max() <= 1e-4 * f_scale
    interior = np.setdiff1d(np.arange(lat.n_nodes), bnd)
    assert np.abs(f[interior]).max() <= 1e-4 * f_scale
    assert se == pytest.approx(0.5 * u @ (K @ u), rel=1e-4)


@pytest.mark.parametrize("h", [1.0, 0.5])
def test_regular_lattice_uniaxial_stress(h):
    """A real uniaxial-stress test: a long strip stretched between rollers (x prescribed on
    the two end columns, y free, one node pinned in y), top and bottom faces free.

    Measured in the middle of the strip, away from the free faces' boundary layer (4 h)
    and the ends (the strip is 3.5 times longer than wide): the in-plane modulus E' and the
    lateral ratio nu' are within 1e-3 of 2k/sqrt(3) and 1/3, the plane-strain E and nu
    derived from them within 1e-3 of 5 sqrt(3) k / 8 and 1/4 (tolerance used: 1 %).
    """
    lat = regular_lattice(h, n_cols=48, n_rows=12)
    pos, el = lat.positions_m, lat.elements
    L, W = lat.length_m, lat.width_m
    k = np.full(lat.n_elements, K_PAPER)
    K = package_stiffness(pos, el, k)
    x, y = pos.T
    tol = 1e-9 * h
    left = np.flatnonzero(np.abs(x) < tol)
    right = np.flatnonzero(np.abs(x - L) < tol)
    pin = left[np.argmin(np.abs(y[left] - W / 2))]
    e_applied = 1e-4
    fixed = np.concatenate([2 * left, 2 * right, [2 * pin + 1]])
    values = np.concatenate([np.zeros(left.size), np.full(right.size, e_applied * L), [0.0]])
    u = solve_dirichlet(K, fixed, values).reshape(-1, 2)
    # the ends are rollers: no y force needed there, the lateral faces carry no load
    residual = (K @ u.reshape(-1)).reshape(-1, 2)
    free_nodes = np.setdiff1d(np.arange(lat.n_nodes), np.concatenate([left, right]))
    assert np.abs(residual[free_nodes]).max() <= 1e-9 * K_PAPER * e_applied * h
    region = ((x > L / 2 - W / 2) & (x < L / 2 + W / 2)
              & (y > 4 * h) & (y < W - 4 * h))
    A = np.c_[x[region], y[region], np.ones(region.sum())]
    cx = np.linalg.lstsq(A, u[region, 0], rcond=None)[0]
    cy = np.linalg.lstsq(A, u[region, 1], rcond=None)[0]
    exx, eyy = cx[0], cy[1]
    # a homogeneous state there: the linear fit explains the displacement field
    assert np.abs(A @ cy - u[region, 1]).max() <= 1e-3 * abs(eyy) * W
    w = node_energies(pos, el, k, u.reshape(-1))[region].sum() / (region.sum() * lat.cell_area_m2)
    e_inplane = 2.0 * w / exx**2
    nu_inplane = -eyy / exx
    assert e_inplane == pytest.approx(2 * K_PAPER / S3, rel=0.01)
    assert nu_inplane == pytest.approx(1.0 / 3.0, rel=0.01)
    nu = nu_inplane / (1.0 + nu_inplane)
    e_ps = e_inplane * (1.0 - nu**2)
    assert e_ps == pytest.approx(5 * S3 * K_PAPER / 8, rel=0.01)
    assert nu == pytest.approx(0.25, rel=0.01)
    # the plane-strain E is NOT what a free-face test reads directly (16/15 apart)
    assert e_inplane / (5 * S3 * K_PAPER / 8) == pytest.approx(16.0 / 15.0, rel=0.01)


@pytest.fixture(scope="module")
def perturbed_moduli():
    """Moduli of a 60 m x 60 m perturbed lattice (perturbation 0.2, cov 0, h = 1),
    one per calibration, after non-affine relaxation of the interior."""
    out = {}
    for calibration in ("paper", "youngs"):
        sheet = build_sheet(length_m=60.0, width_m=60.0, spacing_m=1.0, perturbation=0.2,
                            rng=2008, youngs_modulus_Pa=E_CONFIG, calibration=calibration,
                            density_kg_m3=RHO, damping_ratio=0.0, critical_strain=0.01,
                            weak_fraction=0.0, weak_factor=0.1, cov_stiffness=0.0,
                            cov_damping=0.0, cov_strength=0.0)
        pos, el, k = sheet.positions_m, sheet.elements, sheet.k_N_m
        # cov = 0: every element has exactly the energy-consistent k (l_reg / l0)^2
        l_reg = element_lengths(triangular_lattice(60.0, 60.0, 1.0).positions_m, el)
        k_reg = regular_stiffness(E_CONFIG, calibration, 1.0)
        np.testing.assert_allclose(k, k_reg * (l_reg / sheet.l0_m) ** 2, rtol=1e-12)
        assert np.std(sheet.l0_m) > 0.05  # really perturbed
        x, y = pos.T
        b = 3.0
        region = (x > b) & (x < sheet.length_m - b) & (y > b) & (y < sheet.width_m - b)
        area = sheet.mass_kg[region].sum() / (RHO * sheet.thickness_m)  # Voronoi cells
        eps0 = 1e-4
        w, nonaffine = affine_energy_densities(pos, el, k, region, area, eps0)
        out[calibration] = (moduli_from_energies(w, eps0), nonaffine)
    return out


@pytest.mark.parametrize("calibration", ["paper", "youngs"])
def test_perturbed_lattice_meets_its_calibration(perturbed_moduli, calibration):
    """Perturbed, seeded lattice (cov = 0) after non-affine relaxation: within 5 % of the
    calibration target -- C11 = E for "paper" (eq. 3), plane-strain E = E for "youngs" --
    and statistically isotropic (C11 - C12 = 2 mu within 2 %, nu = 1/4 within 5 %).

    Measured (seed 2008, 60 x 60): C11 = -2.9 % ("paper"), plane-strain E = -4.1..-4.7 %
    over seeds ("youngs"). What is expected from theory: the calibration is exact for the
    affine field under isotropic strain (test_material) and holds on average for the other
    strains, and the non-affine relaxation can only lower the energy (minimum potential
    energy with the boundary prescribed), so the relaxed moduli lie below the target: the
    upper bound (+ 0.1 % for the randomness of the affine part over the region) checks
    that sign. How far below has no closed form: the lower bound -5 % is a regression pin
    on the measured -4.7 %, with a thin margin, and the README's "within 5 %" is this
    measurement, not a theorem.
    """
    m, nonaffine = perturbed_moduli[calibration]
    # the interior did relax: the field is not affine
    assert min(nonaffine.values()) > 1e-3
    target = m["C11"] if calibration == "paper" else m["E"]
    assert target == pytest.approx(E_CONFIG, rel=0.05)  # regression pin (see above)
    assert target <= E_CONFIG * (1 + 1e-3)  # relaxation softens
    assert m["C11"] - m["C12"] == pytest.approx(2.0 * m["mu"], rel=0.02)
    assert m["nu"] == pytest.approx(0.25, rel=0.05)


def test_perturbed_calibrations_differ_by_six_fifths(perturbed_moduli):
    """Same geometry, k scaled by 6/5: every modulus scales by 6/5 exactly."""
    p, y = perturbed_moduli["paper"][0], perturbed_moduli["youngs"][0]
    for key in ("C11", "C12", "mu", "E"):
        assert y[key] / p[key] == pytest.approx(1.2, rel=1e-9)
