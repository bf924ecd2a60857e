"""Lattice geometry: the regular triangular lattice, its perturbation, node masses.

The ice sheet is the rectangle ``[0, L] x [0, W]`` (x along the push direction,
the pushed edge at ``x = 0``, the face that meets the structure at ``x = L``).
Nodes are the centres of hexagonal cells (paper, section 2.1); each interior
node is joined to its 6 nearest neighbours by an axial element. Section 2.3's
geometric randomness moves every node inside its cell
(:func:`perturb_positions`); lumped masses are ``rho * t * (area of the node's
Voronoi cell clipped to the rectangle)`` (:func:`voronoi_masses`), which on the
regular lattice is the hexagonal cell of eq. 2.

Everything here is vectorised numpy: a 1,000,000-node lattice is built in well
under a second and its masses in seconds. All lengths are in m.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .sheet import ROLE_FACE, ROLE_FREE, ROLE_PUSHED

__all__ = [
    "Lattice",
    "triangular_lattice",
    "perturb_positions",
    "voronoi_masses",
    "element_lengths",
    "MAX_PERTURBATION",
]

#: Largest allowed perturbation amplitude, as a fraction of the spacing h. The
#: inscribed circle of a regular hexagonal cell has radius h/2, so a node moved
#: by at most 0.45 h stays inside its own cell.
MAX_PERTURBATION = 0.45

_ORIENTATIONS = ("y", "x")


class Lattice(NamedTuple):
    """A regular triangular lattice covering the rectangle ``[0, L] x [0, W]``.

    Attributes
    ----------
    positions_m : (N, 2) float64
        Node positions, m. Nodes on the rectangle's boundary lie exactly on it.
    elements : (E, 2) int32
        Node indices ``i < j`` of every element, no duplicates, sorted
        lexicographically by ``(i, j)``.
    role : (N,) int8
        ``sheet.ROLE_PUSHED`` (pushed edge), ``sheet.ROLE_FACE`` (face meeting
        the structure) or ``sheet.ROLE_FREE``.
    dx_m, dy_m : float
        Lattice periods along x and y, m: for orientation ``"y"`` the distance
        between node columns and between nodes of a column; for ``"x"`` the
        distance between nodes of a row and between rows.
    cell_area_m2 : float
        Area per node of the regular lattice, ``dx_m * dy_m``, m^2 (``sqrt(3)/2
        h^2`` when equilateral).
    length_m, width_m : float
        Sheet extent along x and y, m.
    spacing_m : float
        The nominal spacing h the lattice was built for, m.
    orientation : str
        ``"y"`` (node columns parallel to y, flat pushed edge and face) or
        ``"x"`` (node rows parallel to x, zig-zag pushed edge and face).
    """

    positions_m: np.ndarray
    elements: np.ndarray
    role: np.ndarray
    dx_m: float
    dy_m: float
    cell_area_m2: float
    length_m: float
    width_m: float
    spacing_m: float
    orientation: str

    @property
    def n_nodes(self) -> int:
        return int(self.positions_m.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.elements.shape[0])


def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def triangular_lattice(length_m: float, width_m: float, spacing_m: float,
                       orientation: str = "y") -> Lattice:
    """Build the regular triangular lattice covering ``[0, L] x [0, W]``.

    The lattice is a stack of straight node lines. With ``orientation="y"`` the
    lines are columns parallel to y, ``nx = max(1, round(L / (h sqrt(3)/2)))``
    column gaps of ``dx = L / nx`` and ``ny = max(1, round(W / h))`` node gaps
    of ``dy = W / ny`` per column; even columns ``c`` carry nodes at
    ``y = r dy`` (``r = 0..ny``), odd columns at ``y = (r + 1/2) dy``
    (``r = 0..ny-1``). The pushed edge (column ``c = 0``, ``x = 0``) and the face
    (column ``c = nx``, ``x = L``) are flat. With ``orientation="x"`` the roles
    of x and y are swapped (rows parallel to x, ``ny = max(1, round(W / (h
    sqrt(3)/2)))``, ``nx = max(1, round(L / h))``); the pushed nodes are the
    first node of every row and the face nodes the last one (zig-zag edges).

    The lattice is stretched by at most a rounding amount so that it covers the
    rectangle exactly; it is exactly equilateral (all element lengths h) when L
    and W are integer multiples of the two periods. Elements join neighbours
    along a line and each node of an odd line to nodes ``r`` and ``r + 1`` of
    each neighbouring even line, so every interior node has 6 neighbours.

    Parameters
    ----------
    length_m, width_m : float
        Sheet extent along x (push direction) and y, m.
    spacing_m : float
        Nominal element length h, m.
    orientation : {"y", "x"}
        Direction of the node lines (see above).

    Returns
    -------
    Lattice
        Node numbering runs line by line (column-major for ``"y"``,
        row-major for ``"x"``).
    """
    L = _positive("sheet.length_m", length_m)
    W = _positive("sheet.width_m", width_m)
    h = _positive("sheet.spacing_m", spacing_m)
    if orientation not in _ORIENTATIONS:
        raise ValueError(f"sheet.orientation must be one of {list(_ORIENTATIONS)}, "
                         f"got {orientation!r}")
    # The stacking direction (across the lines) has period h*sqrt(3)/2, the
    # direction along the lines period h.
    stack_extent, line_extent = (L, W) if orientation == "y" else (W, L)
    n_stack = max(1, int(round(stack_extent / (h * math.sqrt(3.0) / 2.0))))
    m = max(1, int(round(line_extent / h)))
    n_lines = n_stack + 1

    line = np.arange(n_lines, dtype=np.int64)
    odd_line = (line % 2) == 1
    counts = np.where(odd_line, m, m + 1)
    offsets = np.zeros(n_lines, dtype=np.int64)
    np.cumsum(counts[:-1], out=offsets[1:])
    n_nodes = int(counts.sum())
    if n_nodes >= np.iinfo(np.int32).max:
        raise ValueError(f"lattice of {n_nodes} nodes is too large for int32 indices")

    a = np.repeat(line, counts)  # line index of each node
    r = np.arange(n_nodes, dtype=np.int64) - offsets[a]  # index along the line
    node_odd = odd_line[a]
    b2 = 2 * r + node_odd  # position along the line in half periods
    # a / n_stack and b2 / (2 m) are exactly 0 and 1 at the ends, so boundary
    # nodes lie exactly on the rectangle's boundary lines.
    s_coord = stack_extent * (a / n_stack)
    l_coord = line_extent * (b2 / (2.0 * m))
    positions = np.empty((n_nodes, 2), dtype=np.float64)
    if orientation == "y":
        positions[:, 0], positions[:, 1] = s_coord, l_coord
    else:
        positions[:, 0], positions[:, 1] = l_coord, s_coord

    # Elements along a line: node and its successor on the same line.
    idx = np.arange(n_nodes, dtype=np.int64)
    along = idx[r < counts[a] - 1]
    pairs = [np.stack([along, along + 1], axis=1)]
    # Elements across lines: each odd-line node r to nodes r, r+1 of the
    # neighbouring even lines (line a-1 always exists for odd a).
    odd_nodes = idx[node_odd]
    a_odd, r_odd = a[node_odd], r[node_odd]
    for d in (-1, 1):
        ok = a_odd + d < n_lines
        i = odd_nodes[ok]
        base = offsets[a_odd[ok] + d] + r_odd[ok]
        pairs.append(np.stack([i, base], axis=1))
        pairs.append(np.stack([i, base + 1], axis=1))
    el = np.concatenate(pairs, axis=0)
    el = np.sort(el, axis=1)
    el = el[np.lexsort((el[:, 1], el[:, 0]))]
    elements = np.ascontiguousarray(el, dtype=np.int32)

    role = np.full(n_nodes, ROLE_FREE, dtype=np.int8)
    if orientation == "y":
        role[a == n_stack] = ROLE_FACE
        role[a == 0] = ROLE_PUSHED
        dx, dy = L / n_stack, W / m
    else:
        role[r == counts[a] - 1] = ROLE_FACE
        role[r == 0] = ROLE_PUSHED  # wins if a row has a single node
        dx, dy = L / m, W / n_stack

    return Lattice(positions_m=positions, elements=elements, role=role,
                   dx_m=float(dx), dy_m=float(dy), cell_area_m2=float(dx * dy),
                   length_m=L, width_m=W, spacing_m=h, orientation=orientation)


def _boundary_masks(positions: np.ndarray, length_m: float, width_m: float, tol: float):
    x, y = positions[:, 0], positions[:, 1]
    return (np.abs(x) <= tol, np.abs(x - length_m) <= tol,
            np.abs(y) <= tol, np.abs(y - width_m) <= tol)


def perturb_positions(lattice: Lattice, amplitude: float, rng: np.random.Generator,
                      flat_faces: bool = True) -> np.ndarray:
    """Move every node by a random vector inside its cell (paper, section 2.3).

    Each node moves by a vector drawn uniformly in the disc of radius
    ``amplitude * lattice.spacing_m``. Nodes lying on the rectangle's boundary
    lines (``x = 0``, ``x = L``, ``y = 0``, ``y = W``) keep their coordinate
    normal to that line, i.e. they slide along it (corners stay put), so the
    outline stays the ``L x W`` rectangle. With ``flat_faces=False`` the nodes on
    ``x = 0`` and ``x = L`` instead get the x component of their displacement
    turned to point into the sheet (``+|d_x|`` resp. ``-|d_x|``): a ragged face
    and pushed edge. Finally positions are clipped to the rectangle (this only
    acts on strongly stretched, very small lattices).

    Random numbers: one ``rng.random((N, 2))`` call (radius, angle of every
    node, in node order), so the same generator state gives the same positions
    bit for bit.

    Parameters
    ----------
    lattice : Lattice
        The regular lattice (from :func:`triangular_lattice`).
    amplitude : float
        Largest displacement as a fraction of the spacing h, in
        ``[0, MAX_PERTURBATION]`` (0.45, so nodes stay inside their cells).
    rng : numpy.random.Generator
    flat_faces : bool
        Keep the pushed edge and the face flat (default) or let them be ragged.

    Returns
    -------
    (N, 2) float64
        Perturbed node positions, m.
    """
    try:
        amp = float(amplitude)
    except (TypeError, ValueError):
        raise ValueError(f"sheet.perturbation must be a number in [0, {MAX_PERTURBATION}], "
                         f"got {amplitude!r}") from None
    if not (0.0 <= amp <= MAX_PERTURBATION):
        raise ValueError(f"sheet.perturbation must be in [0, {MAX_PERTURBATION}] "
                         f"(a fraction of the spacing), got {amplitude!r}")
    pos0 = np.asarray(lattice.positions_m, dtype=np.float64)
    n = pos0.shape[0]
    L, W = float(lattice.length_m), float(lattice.width_m)
    u = rng.random((n, 2))
    radius = (amp * float(lattice.spacing_m)) * np.sqrt(u[:, 0])
    angle = (2.0 * np.pi) * u[:, 1]
    d = np.empty((n, 2), dtype=np.float64)
    d[:, 0] = radius * np.cos(angle)
    d[:, 1] = radius * np.sin(angle)

    tol = 1e-9 * float(lattice.spacing_m)
    on_x0, on_xL, on_y0, on_yW = _boundary_masks(pos0, L, W, tol)
    if flat_faces:
        d[on_x0 | on_xL, 0] = 0.0
    else:
        d[on_x0, 0] = np.abs(d[on_x0, 0])
        d[on_xL, 0] = -np.abs(d[on_xL, 0])
    d[on_y0 | on_yW, 1] = 0.0

    pos = pos0 + d
    # Boundary nodes exactly on their lines (no rounding drift).
    if flat_faces:
        pos[on_x0, 0] = 0.0
        pos[on_xL, 0] = L
    pos[on_y0, 1] = 0.0
    pos[on_yW, 1] = W
    np.clip(pos[:, 0], 0.0, L, out=pos[:, 0])
    np.clip(pos[:, 1], 0.0, W, out=pos[:, 1])
    return pos


def _mirrored(points: np.ndarray, length_m: float, width_m: float, margin: float,
              tol: float):
    """The nodes plus their mirror images across the sheet's boundary lines.

    Nodes within ``margin`` of a boundary line and not on it are reflected
    across it, and across both lines near the corners (a node on a line is its
    own image), so that the point set is exactly symmetric about each boundary
    line within ``margin``. Returns the (M, 2) set (originals first) and the
    number of boundary lines (0, 1 or 2) each original node lies on.
    """
    L, W = length_m, width_m
    x, y = points[:, 0], points[:, 1]
    on = _boundary_masks(points, L, W, tol)
    near = (x <= margin, x >= L - margin, y <= margin, y >= W - margin)
    sx = ((0, 0.0), (1, 2.0 * L))
    sy = ((2, 0.0), (3, 2.0 * W))
    parts = [points]
    for k, c in sx:
        sel = near[k] & ~on[k]
        parts.append(np.stack([c - x[sel], y[sel]], axis=1))
    for k, c in sy:
        sel = near[k] & ~on[k]
        parts.append(np.stack([x[sel], c - y[sel]], axis=1))
    for kx, cx in sx:
        for ky, cy in sy:
            sel = near[kx] & near[ky] & ~on[kx] & ~on[ky]
            parts.append(np.stack([cx - x[sel], cy - y[sel]], axis=1))
    n_on = on[0].astype(np.int64) + on[1] + on[2] + on[3]
    return np.concatenate(parts, axis=0), n_on


def _local_cell_areas(pts: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Voronoi cell area of every point of ``pts`` (inf where unbounded).

    Computed from the dual Delaunay triangulation (one Qhull call): the
    Voronoi ridge of each Delaunay edge (a, b) joins the circumcentres O1, O2
    of the edge's two triangles, and a's (convex) cell is the fan of the
    triangles (a, O1, O2) over its ridges, a lying inside its cell. Points on
    the convex hull have unbounded cells (inf); points Qhull dropped as
    duplicates get 0.
    """
    from scipy.spatial import Delaunay  # here: the Snakefile imports this module (0.3 s)

    p = pts - origin  # local coordinates for accuracy
    tri = Delaunay(p)
    s = tri.simplices
    nb = tri.neighbors
    a, b, c = p[s[:, 0]], p[s[:, 1]], p[s[:, 2]]
    ab, ac = b - a, c - a
    d = 2.0 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])
    ab2 = ab[:, 0] ** 2 + ab[:, 1] ** 2
    ac2 = ac[:, 0] ** 2 + ac[:, 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        ox = a[:, 0] + (ac[:, 1] * ab2 - ab[:, 1] * ac2) / d
        oy = a[:, 1] + (ab[:, 0] * ac2 - ac[:, 0] * ab2) / d
    area = np.zeros(p.shape[0], dtype=np.float64)
    unbounded = np.zeros(p.shape[0], dtype=bool)
    t_idx = np.arange(s.shape[0])
    for k in range(3):
        e0, e1, tn = s[:, (k + 1) % 3], s[:, (k + 2) % 3], nb[:, k]
        hull = tn < 0
        unbounded[e0[hull]] = True
        unbounded[e1[hull]] = True
        once = tn > t_idx  # each interior edge from its lower-numbered triangle
        t1, t2 = t_idx[once], tn[once]
        o1x, o1y, o2x, o2y = ox[t1], oy[t1], ox[t2], oy[t2]
        for v in (e0[once], e1[once]):
            px, py = p[v, 0], p[v, 1]
            tri_area = 0.5 * np.abs((o1x - px) * (o2y - py) - (o1y - py) * (o2x - px))
            area += np.bincount(v, weights=tri_area, minlength=p.shape[0])
    area[unbounded] = np.inf
    return area


#: Points per Qhull call in :func:`voronoi_masses` (Qhull's cost per point
#: grows with the problem size, so large sheets are done tile by tile).
_TILE_POINTS = 4000


def _cell_areas(points: np.ndarray, length_m: float, width_m: float, margin: float,
                halo: float, tol: float) -> np.ndarray:
    """Clipped Voronoi cell areas of ``points`` (inf where a cell came out unbounded)."""
    n = points.shape[0]
    allpts, n_on = _mirrored(points, length_m, width_m, margin, tol)
    lo = allpts.min(axis=0)
    hi = allpts.max(axis=0)
    if allpts.shape[0] <= 2 * _TILE_POINTS:
        area = _local_cell_areas(allpts, 0.5 * (lo + hi))[:n]
    else:
        # Square tiles of about _TILE_POINTS original nodes, each triangulated
        # with the points within `halo` of it: a node's cell depends only on
        # its near neighbours, and a too small halo can only make a cell larger
        # (fewer competitors), which the caller's total-area check detects.
        ext = hi - lo
        tile = math.sqrt(_TILE_POINTS * length_m * width_m / n)
        nt = np.maximum(1, np.ceil(ext / tile).astype(np.int64))
        size = ext / nt
        own = np.floor((points - lo) / size).astype(np.int64)
        own = np.minimum(np.maximum(own, 0), nt - 1)
        order = np.argsort(allpts[:, 0], kind="stable")
        xs = allpts[order, 0]
        area = np.empty(n, dtype=np.float64)
        for i in range(nt[0]):
            x0 = lo[0] + i * size[0] - halo if i > 0 else -np.inf
            x1 = lo[0] + (i + 1) * size[0] + halo if i < nt[0] - 1 else np.inf
            strip = order[np.searchsorted(xs, x0, "left"):np.searchsorted(xs, x1, "right")]
            ys = allpts[strip, 1]
            for j in range(nt[1]):
                y0 = lo[1] + j * size[1] - halo if j > 0 else -np.inf
                y1 = lo[1] + (j + 1) * size[1] + halo if j < nt[1] - 1 else np.inf
                sel = strip[(ys >= y0) & (ys <= y1)]
                local = _local_cell_areas(allpts[sel], allpts[sel].mean(axis=0))
                is_own = sel < n
                ids = sel[is_own]
                mine = (own[ids, 0] == i) & (own[ids, 1] == j)
                area[ids[mine]] = local[is_own][mine]
    # A node on a boundary line has a cell symmetric about it (the point set is
    # symmetric there): keep one half per line.
    return area / np.exp2(n_on)


def voronoi_masses(positions_m: np.ndarray, length_m: float, width_m: float,
                   density_kg_m3: float, thickness_m: float) -> np.ndarray:
    """Lumped node masses ``rho * t * A_i`` from Voronoi cells clipped to the sheet.

    ``A_i`` is the area of node i's Voronoi cell intersected with the rectangle
    ``[0, L] x [0, W]`` (cells of boundary nodes are smaller), so the masses add
    up to ``rho * t * L * W``. On the regular lattice the interior cells are the
    hexagons of eq. 2 (area ``dx * dy``).

    Method (mirror trick): the nodes within a few spacings of each boundary
    line are mirrored across it (and across both lines near the corners). In
    the mirrored set every original node's Voronoi cell is bounded and is
    exactly its clipped cell; nodes lying on a boundary line are not mirrored,
    their cell is then symmetric about the line and half of it is kept. The
    cells are taken from the dual Delaunay triangulation (Qhull via
    ``scipy.spatial.Delaunay``; the same tessellation ``scipy.spatial.Voronoi``
    builds, without its per-region Python lists), their areas summed
    vectorised over the Voronoi ridges, tile by tile on large sheets. Any error
    (too narrow a mirror band or tile halo) can only make cells larger, so the
    total is checked against ``L * W`` (relative 1e-10) and, on a mismatch, the
    bands are widened and the computation repeated.

    Parameters
    ----------
    positions_m : (N, 2) float
        Node positions, m, inside the rectangle (within 1e-9 spacings).
    length_m, width_m : float
        Sheet extent along x and y, m.
    density_kg_m3 : float
        Ice density rho, kg/m^3.
    thickness_m : float
        Sheet thickness t, m.

    Returns
    -------
    (N,) float64
        Node masses, kg.
    """
    L = _positive("sheet.length_m", length_m)
    W = _positive("sheet.width_m", width_m)
    rho = _positive("material.density_kg_m3", density_kg_m3)
    t = _positive("sheet.thickness_m", thickness_m)
    pts = np.ascontiguousarray(positions_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
        raise ValueError(f"positions_m must have shape (N, 2), got {pts.shape}")
    n = pts.shape[0]
    if not np.isfinite(pts).all():
        raise ValueError("positions_m contains non-finite values")
    s = math.sqrt(L * W / n)  # typical node spacing
    tol = 1e-9 * s
    outside = ((pts[:, 0] < -tol) | (pts[:, 0] > L + tol)
               | (pts[:, 1] < -tol) | (pts[:, 1] > W + tol))
    if outside.any():
        raise ValueError(f"{int(outside.sum())} node(s) lie outside the sheet "
                         f"[0, {L}] x [0, {W}]")
    target = L * W
    if n == 1:
        return np.array([rho * t * target])
    margin, halo = 3.0 * s, 4.0 * s
    full = max(L, W)
    for _ in range(64):
        area = _cell_areas(pts, L, W, margin, halo, tol)
        if np.isfinite(area).all() and abs(area.sum() - target) <= 1e-10 * target:
            break
        if margin >= full and halo >= full:
            raise RuntimeError("voronoi_masses: clipped Voronoi areas do not add up to "
                               "the sheet area (degenerate node set?)")
        margin, halo = min(2.0 * margin, full), min(2.0 * halo, full)
    if not (area > 0.0).all():
        raise ValueError(f"{int((area <= 0).sum())} node(s) have an empty Voronoi cell "
                         "(coincident nodes?)")
    return (rho * t) * area


def element_lengths(positions_m: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """Distances between the two nodes of each element.

    Parameters
    ----------
    positions_m : (N, 2) float
        Node positions, m.
    elements : (E, 2) int
        Node indices of each element.

    Returns
    -------
    (E,) float64
        Element lengths, m.
    """
    pos = np.asarray(positions_m, dtype=np.float64)
    el = np.asarray(elements)
    d = pos[el[:, 1]] - pos[el[:, 0]]
    return np.hypot(d[:, 0], d[:, 1])
