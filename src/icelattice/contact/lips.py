"""Crack-lip interaction (paper section 2.2, eq. 7).

Two nodes not joined by an intact element that come closer than their
contact distance push each other apart through a compressive-only
spring-dashpot along the line joining them, plus Coulomb friction
``mu_ice |F_n|`` along the tangent, in the direction of the relative
tangential velocity (eq. 7: ``alpha = sign((v_j - v_i).t)``). They never pull.

Contact distance of a pair: ``f * h`` for nodes that were never joined, and
``f * min(l0, l_break)`` for the two lips of a broken element, where ``f`` is
``contact.lip_distance_factor``: a crack opened in tension closes back to the
element's rest length; the lips of an element crushed in compression touch
again only when they come closer than they were when it broke. So a break
never puts energy into a lip spring: the element's stored energy is counted
as fracture energy once, and a lip starts from zero force. Likewise a pair
that is already closer than its contact distance when it is first seen (a node
that has just become a candidate inside a crushed zone) takes its current
distance as contact distance: contact starts at zero force, never with a jump.

Model only what the scene requires: the search is not run before the first
break, and then only over *lip candidates* — nodes that lost an element, and
the sheet's free boundary — using a cell list and a Verlet pair list with a
skin, rebuilt when a candidate moved more than half the skin. A new break adds
its nodes' pairs at once (:func:`add_local_pairs`: against every listed candidate's
reference position, so lips across moved fragments too), so the displacement check
alone decides when the list must be rebuilt (``full_rebuild_every`` > 0 adds a periodic
rebuild after local additions; not needed for correctness, off by default). Friction
terms are skipped when ``mu_ice = 0``.
"""
from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.typed import Dict

from ..forces import element_rows, flat


@njit(cache=True)
def node_element_adjacency(n_nodes, elements):
    """CSR adjacency node -> incident elements: (ptr (N+1,), adj (2E, 2) int32), row p of
    node i's range ``ptr[i]:ptr[i+1]`` holding (element, the element's other node): the
    neighbour next to the element, so that a scan reads one contiguous array."""
    deg = np.zeros(n_nodes + 1, dtype=np.int64)
    for e in range(elements.shape[0]):
        deg[elements[e, 0] + 1] += 1
        deg[elements[e, 1] + 1] += 1
    for i in range(n_nodes):
        deg[i + 1] += deg[i]
    fill = deg[:-1].copy()
    out = np.empty((2 * elements.shape[0], 2), dtype=np.int32)
    for e in range(elements.shape[0]):
        for s in range(2):
            i = elements[e, s]
            out[fill[i], 0] = e
            out[fill[i], 1] = elements[e, 1 - s]
            fill[i] += 1
    return deg, out


@njit(cache=True)
def _joining_element(i, j, adj_ptr, adj, elements):
    """The element joining nodes i and j, or -1."""
    for p in range(adj_ptr[i], adj_ptr[i + 1]):
        if adj[p, 1] == j:
            return adj[p, 0]
    return -1


@njit(cache=True)
def new_known_distances():
    """An empty typed dict int64 -> float64 (pair key -> contact distance, m).

    Made here, not by ``numba.typed.Dict.empty`` in Python: that compiles the dict's
    helpers in every process (0.2-0.8 s; numba does not cache them), where this
    function loads from numba's cache in a few ms.
    """
    return Dict.empty(key_type=types.int64, value_type=types.float64)


@njit(cache=True)
def _contact_distance(i, j, r, e, d_free, contact_len, n_nodes, known):
    """Contact distance of pair (i < j), remembered in ``known`` (key i*N + j -> m).

    First sight: ``contact_len[e]`` for the lips of broken element e, else
    ``d_free``, lowered to the current distance r if the pair already overlaps
    (contact starts at zero force).
    """
    key = i * n_nodes + j
    seen = known.get(key, -1.0)  # one lookup (distances are >= 0)
    if seen >= 0.0:
        return seen
    d = d_free if e < 0 else contact_len[e]
    if r < d:
        d = r
    known[key] = d
    return d


@njit(cache=True)
def sort_candidates(cand, n_cand, x_ref):
    """Order ``cand[:n_cand]`` by the reference x coordinate (stable: ties in the given
    order), for :func:`add_local_pairs`' window search. After a full rebuild (which needs
    them ascending by node)."""
    keys = np.empty(n_cand)
    for q in range(n_cand):
        keys[q] = x_ref[cand[q], 0]
    order = np.argsort(keys, kind="mergesort")
    tmp = cand[:n_cand].copy()
    for q in range(n_cand):
        cand[q] = tmp[order[q]]


@njit(cache=True)
def _lower_bound(cand, n_cand, x_ref, xv):
    """First position q of ``cand[:n_cand]`` (sorted by x_ref x) with x_ref x >= xv."""
    lo = 0
    hi = n_cand
    while lo < hi:
        mid = (lo + hi) // 2
        if x_ref[cand[mid], 0] < xv:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def insert_candidates(cand, n_cand, x_ref, new_nodes):
    """Insert ``new_nodes`` (their ``x_ref`` rows set) into ``cand[:n_cand]`` kept sorted
    by the reference x coordinate (each after the equal keys); returns the new count."""
    for q in range(new_nodes.shape[0]):
        i = new_nodes[q]
        xv = x_ref[i, 0]
        pos = _lower_bound(cand, n_cand, x_ref, xv)
        while pos < n_cand and x_ref[cand[pos], 0] == xv:
            pos += 1
        for r in range(n_cand, pos, -1):
            cand[r] = cand[r - 1]
        cand[pos] = i
        n_cand += 1
    return n_cand


@njit(cache=True)
def _local_pair(i, j, ref2, x, cutoff, skin, d_free, contact_len, adj_ptr, adj, elements,
                alive, pairs, pair_d, n_pairs, n, known):
    """Pair (i, j) of :func:`add_local_pairs` at squared reference distance ``ref2``: listed
    if not joined by an intact element and ``ref2 < (d + skin)^2``; returns the pair
    count, or -1 if ``pairs`` is full."""
    if ref2 >= cutoff * cutoff:
        return n_pairs
    a = min(i, j)
    b = max(i, j)
    e = _joining_element(a, b, adj_ptr, adj, elements)
    if e >= 0 and alive[e] != 0:
        return n_pairs
    ex = x[b, 0] - x[a, 0]
    ey = x[b, 1] - x[a, 1]
    d = _contact_distance(a, b, np.sqrt(ex * ex + ey * ey), e, d_free, contact_len, n, known)
    if ref2 >= (d + skin) * (d + skin):
        return n_pairs
    if n_pairs >= pairs.shape[0]:
        return -1
    pairs[n_pairs, 0] = a
    pairs[n_pairs, 1] = b
    pair_d[n_pairs] = d
    return n_pairs + 1


@njit(cache=True)
def add_local_pairs(x, new_nodes, cand, n_cand, x_ref, cutoff, skin, d_free, contact_len,
                    adj_ptr, adj, elements, alive, pairs, pair_d, n_pairs, known):
    """Append the pairs of newly made candidates ``new_nodes`` (ascending, unique, none of
    them in ``cand[:n_cand]``, the listed candidates, sorted by reference x: see
    :func:`sort_candidates`, :func:`insert_candidates`).

    The Verlet rule of :func:`build_pairs` with each node at its reference position
    (``x_ref`` (N, 2), taken at the last full rebuild or when the node became a candidate;
    a new node's is its current position): a pair not joined by an intact element is
    listed when its reference positions are closer than its contact distance + skin.
    Until the next rebuild every candidate stays within skin/2 of its reference (the
    displacement check), so every pair that comes into contact is listed, across moved
    fragments too: a full rebuild is needed only when the displacement check asks for one.
    Order: for each new node, its pairs with the candidates within ``cutoff`` in x of it
    (a binary search), in ``cand`` order, then with the later new nodes. The contact
    distance is looked up (first sight: at the current distance,
    :func:`_contact_distance`) for pairs within ``cutoff`` (>= every contact distance +
    skin). Returns the new pair count, or -1 if ``pairs`` is full.
    """
    n = x.shape[0]
    n_new = new_nodes.shape[0]
    for q in range(n_new):
        i = new_nodes[q]
        xi = x[i, 0]
        yi = x[i, 1]
        r = _lower_bound(cand, n_cand, x_ref, xi - cutoff)
        while r < n_cand + n_new:
            if r < n_cand:
                j = cand[r]
                dx = x_ref[j, 0] - xi
                if dx >= cutoff:
                    r = n_cand + q + 1  # on to the later new nodes
                    continue
                dy = x_ref[j, 1] - yi
            else:
                if r - n_cand <= q:
                    r = n_cand + q + 1  # pairs of two new nodes: from the first one
                    continue
                j = new_nodes[r - n_cand]
                dx = x[j, 0] - xi
                dy = x[j, 1] - yi
            r += 1
            n_pairs = _local_pair(i, j, dx * dx + dy * dy, x, cutoff, skin, d_free,
                                  contact_len, adj_ptr, adj, elements, alive, pairs, pair_d,
                                  n_pairs, n, known)
            if n_pairs < 0:
                return -1
    return n_pairs


@njit(cache=True)
def build_pairs(x, cand, n_cand, cutoff, skin, d_free, contact_len, adj_ptr, adj, elements,
                alive, pairs, pair_d, max_pairs, known):
    """Verlet list of candidate pairs within their contact distance plus ``skin``.

    Pairs joined by an intact element are skipped; a pair joined by a broken
    element gets ``contact_len[e]``, any other pair ``d_free`` as contact
    distance (``pair_d``), see :func:`_contact_distance`. Cell list over the candidates' bounding box (cells
    of size ``cutoff`` >= every contact distance + skin): O(n_cand). Returns
    the number of pairs written to ``pairs`` (P, 2), or -1 if ``max_pairs``
    was too small.
    """
    if n_cand < 2:
        return 0
    xmin = np.inf
    ymin = np.inf
    xmax = -np.inf
    ymax = -np.inf
    for q in range(n_cand):
        i = cand[q]
        xmin = min(xmin, x[i, 0])
        xmax = max(xmax, x[i, 0])
        ymin = min(ymin, x[i, 1])
        ymax = max(ymax, x[i, 1])
    nx = int((xmax - xmin) / cutoff) + 1
    ny = int((ymax - ymin) / cutoff) + 1
    ncell = nx * ny
    head = np.full(ncell, -1, dtype=np.int64)
    nxt = np.empty(n_cand, dtype=np.int64)
    cell_of = np.empty(n_cand, dtype=np.int64)
    for q in range(n_cand):
        i = cand[q]
        cx = int((x[i, 0] - xmin) / cutoff)
        cy = int((x[i, 1] - ymin) / cutoff)
        c = cx * ny + cy
        cell_of[q] = c
        nxt[q] = head[c]
        head[c] = q
    c2 = cutoff * cutoff
    npair = 0
    for q in range(n_cand):
        i = cand[q]
        cx = cell_of[q] // ny
        cy = cell_of[q] % ny
        for ddx in range(-1, 2):
            gx = cx + ddx
            if gx < 0 or gx >= nx:
                continue
            for ddy in range(-1, 2):
                gy = cy + ddy
                if gy < 0 or gy >= ny:
                    continue
                r = head[gx * ny + gy]
                while r >= 0:
                    j = cand[r]
                    if j > i:
                        ddx2 = x[j, 0] - x[i, 0]
                        ddy2 = x[j, 1] - x[i, 1]
                        r2 = ddx2 * ddx2 + ddy2 * ddy2
                        if r2 < c2:
                            e = _joining_element(i, j, adj_ptr, adj, elements)
                            if e >= 0 and alive[e] != 0:
                                r = nxt[r]
                                continue
                            d = _contact_distance(i, j, np.sqrt(r2), e, d_free, contact_len,
                                                  x.shape[0], known)
                            if r2 < (d + skin) * (d + skin):
                                if npair >= max_pairs:
                                    return -1
                                pairs[npair, 0] = i
                                pairs[npair, 1] = j
                                pair_d[npair] = d
                                npair += 1
                    r = nxt[r]
    return npair


# A pair is apart when r >= d_c (:func:`_pair_force`). Many pairs of the Verlet list are (on
# the paper scene at 0.1 m/s, 40-90 % of its ~650-2,500 pairs, depending on the phase of
# the run), and for them the square root and the velocity and mass loads are skipped: r^2 above
# d_c^2 (1 + 1e-12) means sqrt(r^2) > d_c however the products round (each is within
# 1e-16 relative), so the filter skips only pairs the exact test skips: the same bits.
# (NaN fails the filter and reaches the exact test, as before.)
_APART = 1.0 + 1e-12


@njit(cache=True, inline="always")
def _surely_apart(xi0, xi1, xj0, xj1, d_c):
    """True if the pair at positions (xi0, xi1), (xj0, xj1) (m) is certainly farther apart
    than its contact distance d_c (m): the test of :func:`_pair_force` without its root."""
    dx = xj0 - xi0
    dy = xj1 - xi1
    return dx * dx + dy * dy > d_c * d_c * _APART


@njit(cache=True, inline="always")
def _pair_force(xi0, xi1, xj0, xj1, vi0, vi1, vj0, vj1, mi, mj, d_c, k_lip, c_lip, mu, dt):
    """Eq. 7 for one pair (i, j) with contact distance d_c: positions (xi0, xi1), (xj0, xj1)
    (m), velocities (m/s), masses mi, mj (kg) of its two nodes (scalars, not the arrays: an
    inlined body over array arguments costs reference-count updates per pair, 3x slower).

    Returns (state, fn, nx, ny, ft, tx, ty, vt, delta, w): state 0 apart, 1 touching but
    separating faster than the spring relaxes (no force), 2 pushing; fn the normal force
    (N), n the unit vector from i to j, ft the signed friction along t = (-ny, nx) acting
    on i (j gets the opposite), vt the relative tangential velocity (v_j - v_i).t (m/s),
    delta the overlap (m), w the closing speed (m/s).

    Friction is Coulomb's ``mu fn`` against the relative tangential velocity, capped at
    the force that would stop the relative slip within one step, ``m_red |vt| / dt``
    (``m_red`` the pair's reduced mass): the lips then stick instead of chattering.
    """
    dx = xj0 - xi0
    dy = xj1 - xi1
    r = np.sqrt(dx * dx + dy * dy)
    if r >= d_c or r == 0.0:
        return 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    nx = dx / r
    ny = dy / r
    delta = d_c - r
    dvx = vj0 - vi0
    dvy = vj1 - vi1
    w = -(dvx * nx + dvy * ny)  # closing speed
    fn = k_lip * delta + c_lip * w
    tx = -ny
    ty = nx
    vt = dvx * tx + dvy * ty
    if fn <= 0.0:
        return 1, fn, nx, ny, 0.0, tx, ty, vt, delta, w
    ft = 0.0
    if mu > 0.0:
        m_red = mi * mj / (mi + mj)
        ft = min(mu * fn, m_red * abs(vt) / dt)
        if vt < 0.0:
            ft = -ft
    return 2, fn, nx, ny, ft, tx, ty, vt, delta, w



@njit(inline="always")
def _add_pair_forces(f, ff, i, j, fn, nx, ny, ft, tx, ty, mu):
    """A pushing pair's forces: ``fn`` along the normal (nx, ny) pushing i and j apart and,
    with ``mu > 0``, the friction ``ft`` along (tx, ty) on i and its opposite on j, into
    ``f``; the friction alone also into ``ff``. (N, 2) arrays, N."""
    f[i, 0] -= fn * nx
    f[i, 1] -= fn * ny
    f[j, 0] += fn * nx
    f[j, 1] += fn * ny
    if mu > 0.0:
        f[i, 0] += ft * tx
        f[i, 1] += ft * ty
        f[j, 0] -= ft * tx
        f[j, 1] -= ft * ty
        ff[i, 0] += ft * tx
        ff[i, 1] += ft * ty
        ff[j, 0] -= ft * tx
        ff[j, 1] -= ft * ty

@njit(cache=True)
def lip_forces(x, v, pairs, pair_d, n_pairs, k_lip, c_lip, mu, mass, dt, f, ff):
    """Add crack-lip forces to ``f`` (N, 2), and their friction part also to ``ff`` (N, 2).

    Returns (potential_J, dashpot_power_W, friction_power_W, n_active): the
    stored energy ``k_lip (d - r)^2 / 2`` of the pairs in contact and the
    power dissipated by their dashpots and friction.

    Friction is Coulomb's ``mu F_n`` against the relative tangential velocity
    ``vt``, capped at the force that would stop the relative slip within one
    step, ``m_red |vt| / dt`` (``m_red`` the pair's reduced mass): the lips
    then stick instead of chattering, and the explicitly applied friction can
    only remove energy (a smooth sign() would act as a stiff dashpot that an
    explicit update amplifies).
    """
    xf = flat(x)
    vf = flat(v)
    one = np.uint64(1)
    pot = 0.0
    dpow = 0.0
    fpow = 0.0
    nact = 0
    for p in range(n_pairs):
        i, j, a, b = element_rows(pairs, p)  # flat rows, as the element passes
        xi0 = xf[a]
        xi1 = xf[a + one]
        xj0 = xf[b]
        xj1 = xf[b + one]
        if _surely_apart(xi0, xi1, xj0, xj1, pair_d[p]):
            continue
        st, fn, nx, ny, ft, tx, ty, vt, delta, w = _pair_force(
            xi0, xi1, xj0, xj1, vf[a], vf[a + one], vf[b], vf[b + one], mass[i],
            mass[j], pair_d[p], k_lip, c_lip, mu, dt)
        if st == 0:
            continue
        pot += 0.5 * k_lip * delta * delta
        nact += 1
        if st == 1:
            # separating faster than the spring relaxes: no pull; the spring's
            # stored energy that is not returned counts as dissipated
            dpow += k_lip * delta * (-w)
            continue
        dpow += c_lip * w * w
        _add_pair_forces(f, ff, i, j, fn, nx, ny, ft, tx, ty, mu)
        if mu > 0.0:
            fpow += ft * vt
    return pot, dpow, fpow, nact


@njit(cache=True)
def lip_forces_implicit(x, v, pairs, pair_d, n_pairs, k_lip, c_lip, mu, mass, dt, cb, cg,
                        f, ff, pblk, pfr):
    """:func:`lip_forces` at (x, v) plus the pairs' share of an implicit step's matrix.

    For the HHT step ``x_{n+1} = x + cb a``, ``v_{n+1} = v + cg a`` about the Newmark
    predictors (x, v), the lip force at the new state is linearised as
    ``F(x, v) - (cb K_p + cg C_p) a`` per pushing pair, with ``K_p = k_lip n n^T`` and
    ``C_p = c_lip n n^T + eta t t^T``: the friction is taken as the tangential dashpot
    ``eta = |ft| / |vt|`` (``m_red / dt``, the cap's limit, at ``vt = 0``) that gives the
    capped Coulomb force at (x, v). Applied against the *new* relative velocity, it can
    only dissipate, whatever the step.

    pblk : (P, 3) out, the blocks ``cb K_p + cg C_p`` as (xx, xy, yy) (zero for pairs
    that do not push); pfr : (P, 3) out, (eta, tx, ty) of each pair (eta = 0: none).
    Returns the tuple of :func:`lip_forces`.
    """
    xf = flat(x)
    vf = flat(v)
    one = np.uint64(1)
    pot = 0.0
    dpow = 0.0
    fpow = 0.0
    nact = 0
    for p in range(n_pairs):
        i, j, a, b = element_rows(pairs, p)  # flat rows, as the element passes
        pblk[p, 0] = 0.0
        pblk[p, 1] = 0.0
        pblk[p, 2] = 0.0
        pfr[p, 0] = 0.0
        xi0 = xf[a]
        xi1 = xf[a + one]
        xj0 = xf[b]
        xj1 = xf[b + one]
        if _surely_apart(xi0, xi1, xj0, xj1, pair_d[p]):
            continue
        st, fn, nx, ny, ft, tx, ty, vt, delta, w = _pair_force(
            xi0, xi1, xj0, xj1, vf[a], vf[a + one], vf[b], vf[b + one], mass[i],
            mass[j], pair_d[p], k_lip, c_lip, mu, dt)
        if st == 0:
            continue
        pot += 0.5 * k_lip * delta * delta
        nact += 1
        if st == 1:
            dpow += k_lip * delta * (-w)
            continue
        dpow += c_lip * w * w
        _add_pair_forces(f, ff, i, j, fn, nx, ny, ft, tx, ty, mu)
        wn = cb * k_lip + cg * c_lip
        eta = 0.0
        if mu > 0.0:
            if vt != 0.0:
                eta = ft / vt
            else:
                eta = mass[i] * mass[j] / (mass[i] + mass[j]) / dt
            fpow += ft * vt
        we = cg * eta
        pblk[p, 0] = wn * nx * nx + we * tx * tx
        pblk[p, 1] = wn * nx * ny + we * tx * ty
        pblk[p, 2] = wn * ny * ny + we * ty * ty
        pfr[p, 0] = eta
        pfr[p, 1] = tx
        pfr[p, 2] = ty
    return pot, dpow, fpow, nact


@njit(cache=True)
def lip_friction_at(v, pairs, pfr, n_pairs, ff):
    """Add the linearised lip friction ``eta ((v_j - v_i).t) t`` (on i; j the opposite) at
    velocities v (N, 2) to ``ff`` (N, 2), with (eta, t) from :func:`lip_forces_implicit`."""
    for p in range(n_pairs):
        eta = pfr[p, 0]
        if eta == 0.0:
            continue
        i = pairs[p, 0]
        j = pairs[p, 1]
        tx = pfr[p, 1]
        ty = pfr[p, 2]
        ft = eta * ((v[j, 0] - v[i, 0]) * tx + (v[j, 1] - v[i, 1]) * ty)
        ff[i, 0] += ft * tx
        ff[i, 1] += ft * ty
        ff[j, 0] -= ft * tx
        ff[j, 1] -= ft * ty


@njit(cache=True)
def pair_apply(pairs, pblk, n_pairs, a, out):
    """out -= (pair blocks) a: node i of pair p gets ``-B_p (a_i - a_j)``, node j the
    opposite (the pairs' part of the implicit matrix times a, moved to a residual)."""
    for p in range(n_pairs):
        i = pairs[p, 0]
        j = pairs[p, 1]
        d0 = a[i, 0] - a[j, 0]
        d1 = a[i, 1] - a[j, 1]
        y0 = pblk[p, 0] * d0 + pblk[p, 1] * d1
        y1 = pblk[p, 1] * d0 + pblk[p, 2] * d1
        out[i, 0] -= y0
        out[i, 1] -= y1
        out[j, 0] += y0
        out[j, 1] += y1


@njit(cache=True)
def pair_diag(diag, pairs, pblk, n_pairs, out):
    """out = diag (N, 3) plus the pair blocks on both nodes' diagonals."""
    for i in range(diag.shape[0]):
        out[i, 0] = diag[i, 0]
        out[i, 1] = diag[i, 1]
        out[i, 2] = diag[i, 2]
    for p in range(n_pairs):
        for s in range(2):
            i = pairs[p, s]
            out[i, 0] += pblk[p, 0]
            out[i, 1] += pblk[p, 1]
            out[i, 2] += pblk[p, 2]


@njit(cache=True)
def max_displacement2(x, x_ref, cand, n_cand):
    """Largest squared displacement of the candidates since ``x_ref`` was taken."""
    m = 0.0
    for q in range(n_cand):
        i = np.uint64(cand[q])  # unsigned: no wrap of negative indices
        dx = x[i, 0] - x_ref[i, 0]
        dy = x[i, 1] - x_ref[i, 1]
        m = max(m, dx * dx + dy * dy)
    return m


class LipContacts:
    """Crack-lip contact for one sheet: candidate set, Verlet list and forces.

    Parameters are SI: ``factor`` the lip distance factor f, ``spacing`` h (m),
    ``skin`` (m), ``k_lip`` (N/m), ``c_lip`` (N s/m), ``mu`` ice-ice friction,
    ``mass`` (N,) node masses (kg), ``dt`` the time step (s). ``boundary``
    (N,) bool marks the free boundary nodes that become candidates once
    anything has broken.
    """

    def __init__(self, n_nodes, elements, boundary, factor, spacing, skin, k_lip, c_lip, mu,
                 mass, dt):
        self.elements = elements
        self.factor = float(factor)
        self.d_free = self.factor * float(spacing)
        self.contact_len = np.zeros(elements.shape[0])
        self.cutoff = self.d_free + float(skin)
        self.skin = float(skin)
        self.k_lip = float(k_lip)
        self.c_lip = float(c_lip)
        self.mu = float(mu)
        self.mass = mass
        self.dt = float(dt)
        self.adj_ptr, self.adj = node_element_adjacency(n_nodes, elements)
        self.is_cand = np.asarray(boundary, dtype=bool).copy()
        self.cand = np.empty(n_nodes, dtype=np.int64)
        self.n_cand = 0
        self.active = False  # nothing broken yet: no search at all
        self.pairs = np.empty((max(64, n_nodes), 2), dtype=np.int64)
        self.pair_d = np.empty(self.pairs.shape[0])
        self.n_pairs = 0
        # implicit steps: per-pair matrix blocks and friction dashpots (lip_forces_implicit)
        self.pblk = np.zeros((self.pairs.shape[0], 3))
        self.pfr = np.zeros((self.pairs.shape[0], 3))
        self.x_ref = np.zeros((n_nodes, 2))
        self.n_builds = 0
        self.n_local_adds = 0
        self._dirty = True
        self.is_new = np.zeros(n_nodes, dtype=bool)
        self._new_nodes: list[np.ndarray] = []
        self._both_old_pairs: list[np.ndarray] = []
        self._steps_since_build = 0
        self._pending_full = False
        #: > 0: after local additions, a full rebuild follows within this many steps (not
        #: needed for a complete list: local additions search every candidate; 0: never)
        self.full_rebuild_every = 0
        # contact distance of every pair ever listed, so it survives rebuilds
        self.known = new_known_distances()

    def activate_if_fragmented(self):
        """Search from the start if the sheet already is in pieces (a pre-cracked sheet):
        every node of a piece other than the largest becomes a candidate."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        n = self.is_cand.size
        e = self.elements
        graph = coo_matrix((np.ones(e.shape[0]), (e[:, 0], e[:, 1])), shape=(n, n))
        n_comp, labels = connected_components(graph, directed=False)
        if n_comp > 1:
            self.is_cand |= labels != np.argmax(np.bincount(labels))
            self.active = True
            self._dirty = True

    def add_broken(self, broken_elements, l0, length_at_break):
        """Register newly broken elements (their nodes become lip candidates).

        l0, length_at_break : rest and current lengths of those elements (m).
        """
        if len(broken_elements) == 0:
            return
        d = self.factor * np.minimum(l0, length_at_break)
        self.contact_len[broken_elements] = d
        self.cutoff = max(self.cutoff, float(d.max()) + self.skin)
        el = self.elements[broken_elements]
        was = self.is_cand[el]
        if not self.active or self._dirty:
            self._dirty = True  # no list yet (first break): full build
        else:
            both = was.all(axis=1)
            if both.any():
                self._both_old_pairs.append(el[both])
            fresh = np.unique(el[~was])
            if fresh.size:
                self._new_nodes.append(fresh)
        self.is_cand[el.ravel()] = True
        self.active = True

    def warm_up(self, x):
        """Dispatch the kernels once on empty input (cache load/compile at set-up)."""
        alive = np.ones(self.elements.shape[0], dtype=np.uint8)
        build_pairs(x, self.cand, 0, self.cutoff, self.skin, self.d_free, self.contact_len,
                    self.adj_ptr, self.adj, self.elements, alive, self.pairs, self.pair_d,
                    self.pairs.shape[0], self.known)
        none = np.zeros(0, dtype=np.int64)
        add_local_pairs(x, none, self.cand, 0, self.x_ref, self.cutoff, self.skin,
                        self.d_free, self.contact_len, self.adj_ptr, self.adj, self.elements,
                        alive, self.pairs, self.pair_d, 0, self.known)
        lip_forces(x, x, self.pairs, self.pair_d, 0, self.k_lip, self.c_lip, self.mu,
                   self.mass, self.dt, np.zeros_like(x), np.zeros_like(x))
        lip_forces_implicit(x, x, self.pairs, self.pair_d, 0, self.k_lip, self.c_lip, self.mu,
                            self.mass, self.dt, 0.0, 0.0, np.zeros_like(x), np.zeros_like(x),
                            self.pblk, self.pfr)
        lip_friction_at(x, self.pairs, self.pfr, 0, np.zeros_like(x))
        pair_apply(self.pairs, self.pblk, 0, x, np.zeros_like(x))
        pair_diag(np.zeros((x.shape[0], 3)), self.pairs, self.pblk, 0, np.zeros((x.shape[0], 3)))
        max_displacement2(x, self.x_ref, self.cand, 0)
        sort_candidates(self.cand, 0, self.x_ref)
        insert_candidates(self.cand, 0, self.x_ref, none)

    def _grow(self):
        self.pairs = np.concatenate([self.pairs, np.empty_like(self.pairs)])
        self.pair_d = np.concatenate([self.pair_d, np.empty_like(self.pair_d)])

    def _rebuild(self, x, alive):
        idx = np.flatnonzero(self.is_cand)
        self.n_cand = idx.size
        self.cand[: idx.size] = idx
        while True:
            n = build_pairs(x, self.cand, self.n_cand, self.cutoff, self.skin, self.d_free,
                            self.contact_len, self.adj_ptr, self.adj, self.elements, alive,
                            self.pairs, self.pair_d, self.pairs.shape[0], self.known)
            if n >= 0:
                break
            self._grow()
        self.n_pairs = n
        self.x_ref[:] = x
        sort_candidates(self.cand, self.n_cand, self.x_ref)
        self.n_builds += 1
        self._dirty = False
        self._new_nodes.clear()
        self._both_old_pairs.clear()
        self._steps_since_build = 0

    def _add_local(self, x, alive):
        """New candidates since the last build: their pairs with every candidate
        (:func:`add_local_pairs`), and the lips of broken elements whose nodes both were
        candidates already (listed by the same rule: reference positions closer than the
        contact distance + skin)."""
        for el in self._both_old_pairs:
            for a, b in el:
                a, b = (a, b) if a < b else (b, a)
                r = float(np.hypot(*(x[b] - x[a])))
                e = _joining_element(a, b, self.adj_ptr, self.adj, self.elements)
                d = _contact_distance(a, b, r, e, self.d_free, self.contact_len, x.shape[0],
                                      self.known)
                r_ref = float(np.hypot(*(self.x_ref[b] - self.x_ref[a])))
                if r_ref < d + self.skin:
                    if self.n_pairs >= self.pairs.shape[0]:
                        self._grow()
                    self.pairs[self.n_pairs] = (a, b)
                    self.pair_d[self.n_pairs] = d
                    self.n_pairs += 1
        self._both_old_pairs.clear()
        if self._new_nodes:
            new = np.unique(np.concatenate(self._new_nodes))
            self._new_nodes.clear()
            while True:
                n = add_local_pairs(x, new, self.cand, self.n_cand, self.x_ref, self.cutoff,
                                    self.skin, self.d_free, self.contact_len, self.adj_ptr,
                                    self.adj, self.elements, alive, self.pairs, self.pair_d,
                                    self.n_pairs, self.known)
                if n >= 0:
                    break
                self._grow()
            self.n_pairs = n
            # the new candidates join the displacement check from their current position
            self.x_ref[new] = x[new]
            self.n_cand = insert_candidates(self.cand, self.n_cand, self.x_ref, new)
            self._pending_full = True
        self.n_local_adds += 1

    def _maintain(self, x, alive):
        """Keep the pair list valid at x (rebuilds, local additions)."""
        self._steps_since_build += 1
        if self._dirty or max_displacement2(x, self.x_ref, self.cand, self.n_cand) > (0.5 * self.skin) ** 2 \
                or (self._pending_full and self.full_rebuild_every > 0
                    and self._steps_since_build >= self.full_rebuild_every):
            self._pending_full = False
            self._rebuild(x, alive)
        elif self._new_nodes or self._both_old_pairs:
            self._add_local(x, alive)

    def forces(self, x, v, alive, f, ff):
        """Add lip forces to f and their friction part to ff (both (N, 2));
        returns (potential_J, dashpot_W, friction_W, n_active)."""
        if not self.active:
            return 0.0, 0.0, 0.0, 0
        self._maintain(x, alive)
        return lip_forces(x, v, self.pairs, self.pair_d, self.n_pairs, self.k_lip, self.c_lip,
                          self.mu, self.mass, self.dt, f, ff)

    def forces_implicit(self, x, v, alive, f, ff, cb, cg):
        """:meth:`forces` at the Newmark predictors (x, v) of an implicit step, plus the
        pairs' matrix blocks (see :func:`lip_forces_implicit`); the blocks and the
        friction dashpots are in ``self.pblk``, ``self.pfr`` for the first ``n_pairs``."""
        if not self.active:
            return 0.0, 0.0, 0.0, 0
        self._maintain(x, alive)
        if self.pblk.shape[0] < self.pairs.shape[0]:
            self.pblk = np.zeros((self.pairs.shape[0], 3))
            self.pfr = np.zeros((self.pairs.shape[0], 3))
        return lip_forces_implicit(x, v, self.pairs, self.pair_d, self.n_pairs, self.k_lip,
                                   self.c_lip, self.mu, self.mass, self.dt, cb, cg, f, ff,
                                   self.pblk, self.pfr)
