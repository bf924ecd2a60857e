"""Lattice geometry: counts, topology, perturbation, Voronoi masses."""
import math

import numpy as np
import pytest

import icelattice.geometry as geometry
from icelattice.geometry import (element_lengths, perturb_positions, triangular_lattice,
                                 voronoi_masses)
from icelattice.sheet import ROLE_FACE, ROLE_FREE, ROLE_PUSHED

S3 = math.sqrt(3.0)
RHO, T = 920.0, 1.0


def degree(lat):
    return np.bincount(lat.elements.ravel(), minlength=lat.n_nodes)


def equilateral(nx, ny, orientation="y", h=1.0):
    """Lattice with nx x ny periods, exactly equilateral."""
    if orientation == "y":
        return triangular_lattice(nx * h * S3 / 2, ny * h, h, orientation)
    return triangular_lattice(nx * h, ny * h * S3 / 2, h, orientation)


# --- lattice -------------------------------------------------------------------------

def test_paper_sheet_counts_orientation_y():
    lat = triangular_lattice(70.0, 40.0, 1.0, "y")
    assert lat.n_nodes == 3321
    assert lat.n_elements == 9719
    assert lat.positions_m.dtype == np.float64 and lat.positions_m.shape == (3321, 2)
    assert lat.elements.dtype == np.int32 and lat.role.dtype == np.int8
    # 81 column gaps of 70/81 m, 40 gaps of 1 m
    assert lat.dx_m == pytest.approx(70 / 81) and lat.dy_m == pytest.approx(1.0)
    assert lat.cell_area_m2 == pytest.approx(lat.dx_m * lat.dy_m)
    x, y = lat.positions_m.T
    assert x.min() == 0.0 and x.max() == 70.0 and y.min() == 0.0 and y.max() == 40.0
    assert np.all(lat.role[x == 0.0] == ROLE_PUSHED)
    assert np.all(lat.role[x == 70.0] == ROLE_FACE)
    assert np.all(lat.role[(x > 0) & (x < 70)] == ROLE_FREE)
    assert (lat.role == ROLE_PUSHED).sum() == 41  # even column: ny + 1 nodes
    assert (lat.role == ROLE_FACE).sum() == 40  # column 81 is odd: ny nodes
    # nearly equilateral: lengths within the rounding stretch
    lengths = element_lengths(lat.positions_m, lat.elements)
    assert np.all(np.abs(lengths - 1.0) < 0.01)


def test_paper_sheet_counts_orientation_x():
    lat = triangular_lattice(70.0, 40.0, 1.0, "x")
    # 47 rows (ny = round(40 / 0.866) = 46): 24 rows of 71 nodes, 23 of 70
    assert lat.n_nodes == 24 * 71 + 23 * 70
    assert lat.n_elements == 24 * 70 + 23 * 69 + 23 * 70 * 4
    pushed = lat.role == ROLE_PUSHED
    face = lat.role == ROLE_FACE
    assert pushed.sum() == 47 and face.sum() == 47
    x = lat.positions_m[:, 0]
    # zig-zag: even rows start at x = 0, odd rows at dx/2
    assert set(np.round(x[pushed], 12)) == {0.0, round(lat.dx_m / 2, 12)}
    assert set(np.round(x[face], 12)) == {70.0, round(70.0 - lat.dx_m / 2, 12)}


@pytest.mark.parametrize("orientation", ["y", "x"])
def test_topology(orientation):
    lat = triangular_lattice(23.0, 17.0, 1.0, orientation)
    el = lat.elements
    assert np.all(el[:, 0] < el[:, 1])
    assert len(np.unique(el, axis=0)) == len(el)
    order = np.lexsort((el[:, 1], el[:, 0]))
    assert np.array_equal(order, np.arange(len(el)))  # sorted by (i, j)
    # interior nodes (more than one spacing from the boundary) have 6 neighbours
    x, y = lat.positions_m.T
    inner = (x > 1.0) & (x < lat.length_m - 1.0) & (y > 1.0) & (y < lat.width_m - 1.0)
    assert inner.sum() > 200
    deg = degree(lat)
    assert np.all(deg[inner] == 6)
    assert deg.max() == 6 and deg.min() >= 2
    # elements join nearest neighbours only
    lengths = element_lengths(lat.positions_m, el)
    assert lengths.max() < 1.1 and lengths.min() > 0.9
    # deterministic
    lat2 = triangular_lattice(23.0, 17.0, 1.0, orientation)
    assert np.array_equal(lat.elements, lat2.elements)
    assert np.array_equal(lat.positions_m, lat2.positions_m)


@pytest.mark.parametrize("orientation", ["y", "x"])
@pytest.mark.parametrize("h", [1.0, 0.37])
def test_equilateral_lengths(orientation, h):
    lat = equilateral(12, 9, orientation, h)
    lengths = element_lengths(lat.positions_m, lat.elements)
    np.testing.assert_allclose(lengths, h, rtol=1e-12)
    assert lat.cell_area_m2 == pytest.approx(S3 / 2 * h * h, rel=1e-12)


@pytest.mark.parametrize("orientation", ["y", "x"])
def test_one_cell_high(orientation):
    lat = triangular_lattice(10.0, 1.0, 1.0, orientation)
    assert lat.n_nodes > 0 and lat.n_elements > 0
    assert len(np.unique(lat.elements, axis=0)) == lat.n_elements
    lengths = element_lengths(lat.positions_m, lat.elements)
    assert lengths.min() > 0.8 and lengths.max() < 1.2
    assert (lat.role == ROLE_PUSHED).any() and (lat.role == ROLE_FACE).any()
    m = voronoi_masses(lat.positions_m, 10.0, 1.0, RHO, T)
    assert m.sum() == pytest.approx(RHO * T * 10.0, rel=1e-10)
    p = perturb_positions(lat, 0.3, np.random.default_rng(3))
    m = voronoi_masses(p, 10.0, 1.0, RHO, T)
    assert m.sum() == pytest.approx(RHO * T * 10.0, rel=1e-10)


def test_one_cell_high_y_counts():
    lat = triangular_lattice(70.0, 1.0, 1.0, "y")
    # 82 columns: 41 even with 2 nodes, 41 odd with 1 node
    assert lat.n_nodes == 41 * 2 + 41
    # vertical: 41; diagonals: 41 odd nodes x 2 x (41 left + 40 right) / 41
    assert lat.n_elements == 41 + 2 * (41 + 40)


def test_bad_lattice_input():
    with pytest.raises(ValueError, match="sheet.orientation"):
        triangular_lattice(10, 10, 1, "z")
    with pytest.raises(ValueError, match="sheet.spacing_m"):
        triangular_lattice(10, 10, 0.0)
    with pytest.raises(ValueError, match="sheet.length_m"):
        triangular_lattice(-1, 10, 1.0)


# --- perturbation --------------------------------------------------------------------

@pytest.mark.parametrize("orientation", ["y", "x"])
def test_perturbation_bounds_and_boundary(orientation):
    lat = triangular_lattice(30.0, 20.0, 1.0, orientation)
    amp = 0.4
    p = perturb_positions(lat, amp, np.random.default_rng(7))
    d = np.hypot(*(p - lat.positions_m).T)
    assert d.max() <= amp * 1.0 * (1 + 1e-12)
    assert d.max() > 0.3  # really moved
    x0, y0 = lat.positions_m.T
    x, y = p.T
    for line0, line in ((x0, x), (y0, y)):
        for value in (0.0, line0.max()):
            on = line0 == value
            assert on.any()
            assert np.all(line[on] == value)  # normal coordinate kept exactly
    corners = np.isin(x0, [0.0, 30.0]) & np.isin(y0, [0.0, 20.0])
    assert np.array_equal(p[corners], lat.positions_m[corners])
    # boundary nodes do slide along their line
    on_left = x0 == 0.0
    assert np.abs(y[on_left] - y0[on_left]).max() > 0.1
    assert x.min() >= 0.0 and x.max() <= 30.0 and y.min() >= 0.0 and y.max() <= 20.0
    # every node stays nearer its own regular site than any other site
    from scipy.spatial import cKDTree
    _, nearest = cKDTree(lat.positions_m).query(p)
    assert np.array_equal(nearest, np.arange(lat.n_nodes))


def test_perturbation_ragged_faces():
    lat = triangular_lattice(30.0, 20.0, 1.0, "y")
    p = perturb_positions(lat, 0.4, np.random.default_rng(7), flat_faces=False)
    left = lat.positions_m[:, 0] == 0.0
    right = lat.positions_m[:, 0] == 30.0
    assert np.all(p[left, 0] >= 0.0) and p[left, 0].max() > 0.2
    assert np.all(p[right, 0] <= 30.0) and p[right, 0].min() < 29.8
    # y = 0 and y = W still flat
    bottom = lat.positions_m[:, 1] == 0.0
    assert np.all(p[bottom, 1] == 0.0)
    m = voronoi_masses(p, 30.0, 20.0, RHO, T)
    assert m.sum() == pytest.approx(RHO * T * 600.0, rel=1e-10)


def test_perturbation_reproducible():
    lat = triangular_lattice(20.0, 10.0, 1.0)
    a = perturb_positions(lat, 0.3, np.random.default_rng(42))
    b = perturb_positions(lat, 0.3, np.random.default_rng(42))
    c = perturb_positions(lat, 0.3, np.random.default_rng(43))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    z = perturb_positions(lat, 0.0, np.random.default_rng(42))
    assert np.array_equal(z, lat.positions_m)


@pytest.mark.parametrize("amp", [-0.1, 0.5, float("nan"), "big"])
def test_perturbation_bad_amplitude(amp):
    lat = triangular_lattice(5.0, 5.0, 1.0)
    with pytest.raises(ValueError, match="sheet.perturbation"):
        perturb_positions(lat, amp, np.random.default_rng(0))


# --- masses --------------------------------------------------------------------------

@pytest.mark.parametrize("orientation", ["y", "x"])
def test_masses_regular(orientation):
    lat = triangular_lattice(70.0, 40.0, 1.0, orientation)
    m = voronoi_masses(lat.positions_m, 70.0, 40.0, RHO, T)
    assert m.shape == (lat.n_nodes,) and m.dtype == np.float64
    assert m.sum() == pytest.approx(RHO * T * 70.0 * 40.0, rel=1e-10)
    x, y = lat.positions_m.T
    boundary = (x == 0) | (x == 70) | (y == 0) | (y == 40)
    interior_cell = RHO * T * lat.cell_area_m2
    assert np.all(m[boundary] < interior_cell * (1 - 1e-3))
    inner = (x > 1.5) & (x < 68.5) & (y > 1.5) & (y < 38.5)
    np.testing.assert_allclose(m[inner], interior_cell, rtol=1e-10)


def test_masses_equilateral_cell_area_and_boundary_fractions():
    h = 0.5
    lat = equilateral(20, 12, "y", h)
    L, W = lat.length_m, lat.width_m
    m = voronoi_masses(lat.positions_m, L, W, RHO, 0.7)
    a = m / (RHO * 0.7)
    x, y = lat.positions_m.T
    on_x = (x == 0) | (x == L)
    on_y = (y == 0) | (y == W)
    inner = (x > h) & (x < L - h) & (y > h) & (y < W - h)
    np.testing.assert_allclose(a[inner], S3 / 2 * h * h, rtol=1e-10)
    hexagon = S3 / 2 * h * h
    np.testing.assert_allclose(a[on_x & ~on_y], hexagon / 2, rtol=1e-10)  # half cells
    np.testing.assert_allclose(a[on_x & on_y], hexagon / 4, rtol=1e-10)  # quarter cells
    assert a.sum() == pytest.approx(L * W, rel=1e-12)


@pytest.mark.parametrize("orientation", ["y", "x"])
@pytest.mark.parametrize("amp", [0.2, 0.45])
def test_masses_perturbed(orientation, amp):
    lat = triangular_lattice(70.0, 40.0, 1.0, orientation)
    p = perturb_positions(lat, amp, np.random.default_rng(11))
    m = voronoi_masses(p, 70.0, 40.0, RHO, T)
    assert m.sum() == pytest.approx(RHO * T * 70.0 * 40.0, rel=1e-10)
    assert m.min() > 0.0
    x, y = lat.positions_m.T
    boundary = (x == 0) | (x == 70) | (y == 0) | (y == 40)
    assert m[boundary].mean() < 0.75 * m[~boundary].mean()


def test_masses_tiled_equals_single(monkeypatch):
    lat = triangular_lattice(60.0, 45.0, 0.5)  # ~12,500 nodes
    p = perturb_positions(lat, 0.45, np.random.default_rng(5), flat_faces=False)
    single = voronoi_masses(p, 60.0, 45.0, RHO, T)
    monkeypatch.setattr(geometry, "_TILE_POINTS", 700)
    tiled = voronoi_masses(p, 60.0, 45.0, RHO, T)
    np.testing.assert_allclose(tiled, single, rtol=1e-9)
    assert tiled.sum() == pytest.approx(RHO * T * 60.0 * 45.0, rel=1e-10)


def test_masses_against_polygon_clipping():
    """Independent check: a few cells clipped by brute force (half-planes)."""
    lat = triangular_lattice(8.0, 6.0, 1.0)
    p = perturb_positions(lat, 0.45, np.random.default_rng(2), flat_faces=False)
    m = voronoi_masses(p, 8.0, 6.0, 1.0, 1.0)

    def clipped_cell_area(i):
        poly = np.array([[0, 0], [8, 0], [8, 6], [0, 6]], float)
        for j in range(len(p)):
            if j == i:
                continue
            n = p[j] - p[i]
            c = n @ (p[i] + p[j]) / 2  # keep n.x <= c
            s = poly @ n - c
            out = []
            for k in range(len(poly)):
                a, b, sa, sb = poly[k], poly[(k + 1) % len(poly)], s[k], s[(k + 1) % len(poly)]
                if sa <= 0:
                    out.append(a)
                if sa * sb < 0:
                    out.append(a + (b - a) * sa / (sa - sb))
            poly = np.array(out)
        xx, yy = poly.T
        return 0.5 * abs(xx @ np.roll(yy, -1) - yy @ np.roll(xx, -1))

    for i in range(len(p)):
        assert m[i] == pytest.approx(clipped_cell_area(i), rel=1e-9, abs=1e-12)


def test_masses_bad_input():
    lat = triangular_lattice(5.0, 5.0, 1.0)
    with pytest.raises(ValueError, match="outside"):
        voronoi_masses(lat.positions_m + 0.5, 5.0, 5.0, RHO, T)
    with pytest.raises(ValueError, match="material.density_kg_m3"):
        voronoi_masses(lat.positions_m, 5.0, 5.0, 0.0, T)


def test_element_lengths():
    pos = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 0.0]])
    el = np.array([[0, 1], [1, 2], [0, 2]], dtype=np.int32)
    np.testing.assert_allclose(element_lengths(pos, el), [5.0, 4.0, 3.0])
