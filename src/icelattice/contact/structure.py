"""Unilateral frictional contact with a rigid structure (paper section 3.1).

The structure is a polyline of straight segments; each segment has a unit
normal ``n`` pointing from the structure into the ice. Active-set strategy:
a node in contact gets the kinematic constraint ``a.n = 0`` (eq. 13); a
sticking node also ``a.t = 0`` (eq. 14); a slipping node moves tangentially
under the lattice forces plus Coulomb friction ``mu |lambda_n|`` against its
slip (eq. 15). The multipliers ``lambda = m a - f`` are computed after the
solve; the sets are then updated from (8)-(12): release on tension, stick to
slip when ``|lambda_t| > mu lambda_n``, slip to stick when the tangential
velocity reverses. A free node found behind a segment is put back on it and
its normal velocity removed (the energy lost is the impact loss).

Several segments (the ``indenter``: a front face and two sides, a body) are handled node by
node: a free node is caught on the segment it is nearest to among those it is behind
(:func:`gap_to_segments`), and a node in contact is released when it slides past its
segment's end (:func:`off_segment`). Segment 0 is the structure's front face: the forces
reported (``out`` of :func:`update_contacts`) are the components of the ice's force on the
structure along its normal (the push direction) and its tangent (:func:`front_frame`).

Per-node contact state (plain arrays, numba kernels):
``state`` (N,) int8: 0 free, 1 slipping, 2 sticking; ``seg`` (N,) int32 the
segment; ``slip_sign`` (N,) float64 the direction of slip along ``t``;
``lam`` (N, 2) the last multiplier (force of the structure on the node, N).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..constants import FREE, FULLY_FIXED, NORMAL_FIXED, SLIP, STICK, UNCONSTRAINED  # noqa: F401


@dataclass
class Structure:
    """A rigid structure as straight segments.

    segments_m : (S, 2, 2) float64 — end points of each segment, m; segment 0 is the
    front face (the reported forces are in its frame).
    normals : (S, 2) float64 — unit normals pointing into the ice.
    kind : str — "wall", "indenter", "inclined" (for pictures and logs).
    """

    segments_m: np.ndarray
    normals: np.ndarray
    kind: str = "wall"


def _segment(p0, p1, ice_side_point) -> tuple[np.ndarray, np.ndarray]:
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    d = p1 - p0
    n = np.array([-d[1], d[0]]) / np.hypot(*d)
    if np.dot(np.asarray(ice_side_point) - p0, n) < 0:
        n = -n
    return np.stack([p0, p1]), n


def make_structure(kind: str, *, face_x_m: float, width_m: float, gap_m: float = 0.0,
                   structure_width_m: float | None = None, center_y_m: float | None = None,
                   angle_deg: float = 0.0, face_points_m: np.ndarray | None = None,
                   side_length_m: float | None = None) -> Structure:
    """The paper's plane wall, a narrow indenter or an inclined wall.

    The sheet occupies ``x <= face_x_m``, ``0 <= y <= width_m``; its face
    nodes are ``face_points_m`` (K, 2) (default: the face's two corners). The
    structure is placed so that the face node nearest to it has exactly
    ``gap_m`` to travel along the push direction +x (no node starts behind it):

    - ``wall``: a vertical line spanning the sheet's width with margins (the
      paper's plane rigid structure);
    - ``indenter``: a rigid body, its flat front face a vertical segment of
      ``structure_width_m`` centred at ``center_y_m`` (default the sheet centre), and two
      sides running from the front's ends along +x for ``side_length_m`` (default
      ``1.5 width_m + 10`` m, the wall's span; the scene passes the sheet's length plus
      10 m, more than any node beside it can travel in a run whose pushed edge stays
      behind the front), normals -y (the lower side) and +y (the upper side); segment 0
      is the front. Only the face nodes in front of it set its position (ValueError if
      ``face_points_m`` has none in front of it: node-to-segment contact would let the
      ice pass through the indenter);
    - ``inclined``: a plane wall turned by ``angle_deg`` from the y axis about
      ``center_y_m`` (positive: its top leans away from the sheet).
    """
    yc = 0.5 * width_m if center_y_m is None else center_y_m
    face_nodes_given = face_points_m is not None
    if face_points_m is None:
        face_points_m = np.array([[face_x_m, 0.0], [face_x_m, width_m]])
    face = np.asarray(face_points_m, dtype=float).reshape(-1, 2)
    inside = (face_x_m - width_m - 1.0, yc)
    if kind == "wall":
        span = 1.5 * width_m + 10.0
        d = np.array([0.0, 1.0])
    elif kind == "indenter":
        if structure_width_m is None:
            raise ValueError("structure.width_m is required for structure.kind 'indenter'")
        span = 0.5 * structure_width_m
        d = np.array([0.0, 1.0])
        front = face[np.abs(face[:, 1] - yc) <= span]
        if not front.size and face_nodes_given:
            # contact is node-to-segment: an indenter between two face nodes touches no
            # node, the ice passes through it and the run ends "ok" with zero force
            need = 2.0 * float(np.min(np.abs(face[:, 1] - yc)))
            raise ValueError(
                f"structure.width_m = {structure_width_m:g} m: no face node of the sheet is in "
                f"front of the indenter (y in [{yc - span:g}, {yc + span:g}] m), so the ice would "
                f"pass through it; allowed a width of at least {need:.4g} m at this "
                f"structure.center_y_m = {yc:g} m (the face nodes are about a spacing apart)")
        if front.size:
            face = front
    elif kind == "inclined":
        a = np.radians(angle_deg)
        span = (1.5 * width_m + 10.0) / max(np.cos(a), 0.2)
        d = np.array([np.sin(a), np.cos(a)])
    else:
        raise ValueError(f"structure.kind must be one of 'wall', 'indenter', 'inclined', got {kind!r}")
    n = np.array([-d[1], d[0]])  # normal pointing into the ice (towards -x)
    if n[0] > 0:
        n = -n
    c0 = np.array([face_x_m, yc])
    # shift the line along n so that the nearest face node has gap_m to travel along +x
    shift = float(np.min((face - c0) @ n)) - gap_m * (-n[0])
    c = c0 + shift * n
    seg, n = _segment(c - span * d, c + span * d, inside)
    if kind != "indenter":
        return Structure(seg[None, :, :].copy(), n[None, :].copy(), kind)
    # the indenter's sides: from the front's ends along the push direction +x (-n), their
    # normals pointing away from the body (the front's end with the smaller y: -y)
    length = 1.5 * width_m + 10.0 if side_length_m is None else float(side_length_m)
    if not length > 0.0:
        raise ValueError(f"the indenter's side length must be > 0 m, got {length!r}")
    # (the front is vertical, n = (-1, 0))
    lo, hi = (seg[0], seg[1]) if seg[0, 1] < seg[1, 1] else (seg[1], seg[0])
    back = np.array([length, 0.0])
    segs = np.stack([seg, np.stack([lo, lo + back]), np.stack([hi, hi + back])])
    normals = np.stack([n, np.array([0.0, -1.0]), np.array([0.0, 1.0])])
    return Structure(segs, normals, kind)


#: Penetration (m) below which a point counts as on a segment, not behind it: far below
#: any step's travel into a face (v dt >= 1e-6 m at the slowest study velocity), far above
#: the round-off of coordinates of O(100 m) (1e-14 m).
ON_FACE_M = 1e-9


@njit(cache=True)
def gap_to_segments(px, py, segments, normals, depth):
    """Signed gap of point (px, py) to the segments it projects onto.

    Returns (gap, segment) with gap > 0 on the ice side; only points whose projection
    falls inside a segment (ends included) and that are less than ``depth`` behind it
    count; (inf, -1) if none. One segment (the walls): its gap.

    Several segments bound a convex body (an indenter's front and sides). A point in
    front of, on or behind by round-off only (less than :data:`ON_FACE_M`) any segment it
    projects onto is outside the body or on its surface: it gets the nearest such segment
    and its gap, whatever else it is behind (a node that slid past the front's corner
    along a side's line lies on that side, it is not behind the front; a face node that
    reaches the front's line near a corner is on the front, not behind the side). A
    point behind every segment it projects onto is inside and gets the one it is least
    behind: the face its step crossed, as one step's travel is far less than its distance
    to a corner (measured: each of the 393 catches of 10 m x 6 m sheets flowing around a
    2.5 m indenter was on the face the step's path crossed).
    """
    best = np.inf  # the least penetration -g >= ON_FACE_M, and its segment
    best_s = -1
    near = np.inf  # the segment the point is on or in front of with the least |g|
    near_g = np.inf
    near_s = -1
    for s in range(segments.shape[0]):
        x0 = segments[s, 0, 0]
        y0 = segments[s, 0, 1]
        dx = segments[s, 1, 0] - x0
        dy = segments[s, 1, 1] - y0
        ll = dx * dx + dy * dy
        tpar = ((px - x0) * dx + (py - y0) * dy) / ll
        if tpar < 0.0 or tpar > 1.0:
            continue
        g = (px - x0) * normals[s, 0] + (py - y0) * normals[s, 1]
        if g < -depth:
            continue
        if g <= -ON_FACE_M:
            if -g < best:
                best = -g
                best_s = s
        elif abs(g) < near:
            near = abs(g)
            near_g = g
            near_s = s
    if near_s >= 0:
        return near_g, near_s
    if best_s >= 0:
        return -best, best_s
    return np.inf, -1


@njit(inline="always")
def off_segment(px, py, s, segments):
    """Whether point (px, py) projects outside segment s (past one of its ends): a node in
    contact that slid there has left the face (an indenter's corner) and is released."""
    x0 = segments[s, 0, 0]
    y0 = segments[s, 0, 1]
    dx = segments[s, 1, 0] - x0
    dy = segments[s, 1, 1] - y0
    tpar = ((px - x0) * dx + (py - y0) * dy) / (dx * dx + dy * dy)
    return tpar < 0.0 or tpar > 1.0


@njit(inline="always")
def front_frame(normals, s, ln, lt):
    """The ice's force on the structure at a node on segment s, ``-(ln n_s + lt t_s)``
    (``ln``, ``lt`` the structure's force on the node along the segment's normal and
    tangent ``t = (-n_y, n_x)``, N), as ``(along -n_0, along t_0)``: its components along
    the front face's (segment 0's) push direction and tangent, the frame of
    ``force_normal_N`` / ``force_tangential_N``. On segment 0 itself ``(ln, -lt)``; an
    indenter's side (n_s = +-y) gives its friction to the first and its lateral push to the
    second."""
    n0x = normals[0, 0]
    n0y = normals[0, 1]
    nx = normals[s, 0]
    ny = normals[s, 1]
    fx = -(ln * nx - lt * ny)
    fy = -(ln * ny + lt * nx)
    return -(fx * n0x + fy * n0y), -fx * n0y + fy * n0x


@njit(inline="always")
def add_front_frame(normals, s, ln, lt, fn_tot, ft_tot):
    """``(fn_tot, ft_tot)`` (N) with the ice's force at a node on segment s added in the front
    face's frame (:func:`front_frame`; on the front itself ``+ln``, ``-lt``); ``ln``, ``lt``
    the structure's force on the node along the segment's normal and tangent."""
    if s == 0:
        return fn_tot + ln, ft_tot - lt
    dfn, dft = front_frame(normals, s, ln, lt)
    return fn_tot + dfn, ft_tot + dft


@njit(inline="always")
def slip_on_cone(i, si, ln, lt, mu, normals, state, slip_sign):
    """A sticking node i on segment si whose stick force (``ln``, ``lt``, N) would leave the
    friction cone slips from now on (state, slip direction set); returns the change of the
    transmitted force in the front face's frame (:func:`front_frame`), ``(d_normal,
    d_tangential)``: the Coulomb force on the cone in place of ``lt``. Shared by the rigid and
    the moving structure's contact update (eq. 11)."""
    state[i] = SLIP
    slip_sign[i] = 1.0 if lt < 0.0 else -1.0
    if si == 0:
        return 0.0, lt + mu * ln * slip_sign[i]
    return front_frame(normals, si, 0.0, -mu * ln * slip_sign[i] - lt)


@njit(inline="always")
def distance_to_segments(px, py, segments):
    """Euclidean distance (m) of point (px, py) to the nearest point of any segment (its
    ends included, on either side)."""
    best = np.inf
    for s in range(segments.shape[0]):
        x0 = segments[s, 0, 0]
        y0 = segments[s, 0, 1]
        dx = segments[s, 1, 0] - x0
        dy = segments[s, 1, 1] - y0
        tpar = ((px - x0) * dx + (py - y0) * dy) / (dx * dx + dy * dy)
        tpar = min(max(tpar, 0.0), 1.0)
        ex = px - x0 - tpar * dx
        ey = py - y0 - tpar * dy
        d2 = ex * ex + ey * ey
        if d2 < best:
            best = d2
    return np.sqrt(best)


@njit(cache=True)
def find_candidates(x, movable, segments, normals, margin, out):
    """Indices of movable nodes within ``margin`` (m) of the structure (the distance to
    its segments, ends included: a node beside an indenter's corner, which projects onto
    no face, is within reach of it); returns count. A node farther than ``margin`` cannot
    touch the structure before it has moved ``margin``/2 (the callers' refresh rule)."""
    m = 0
    for i in range(x.shape[0]):
        if not movable[i]:
            continue
        if distance_to_segments(x[i, 0], x[i, 1], segments) < margin:
            out[m] = i
            m += 1
    return m


@njit(cache=True)
def constraint_arrays(cand, n_cand, state, seg, normals, ctype, cnorm):
    """Set the per-node constraint type/normal of contact nodes (others untouched)."""
    for q in range(n_cand):
        i = cand[q]
        if state[i] == STICK:
            ctype[i] = FULLY_FIXED
        elif state[i] == SLIP:
            ctype[i] = NORMAL_FIXED
            cnorm[i, 0] = normals[seg[i], 0]
            cnorm[i, 1] = normals[seg[i], 1]
        else:
            ctype[i] = UNCONSTRAINED


@njit(cache=True)
def friction_forces(cand, n_cand, state, seg, normals, slip_sign, lam_n, mu, f_ext):
    """Add Coulomb friction ``-mu lam_n s t`` of slipping nodes to ``f_ext`` (N, 2)."""
    if mu == 0.0:
        return
    for q in range(n_cand):
        i = cand[q]
        if state[i] != SLIP:
            continue
        nx = normals[seg[i], 0]
        ny = normals[seg[i], 1]
        tx = -ny
        ty = nx
        ft = -mu * lam_n[i] * slip_sign[i]
        f_ext[i, 0] += ft * tx
        f_ext[i, 1] += ft * ty


@njit(inline="always")
def contact_multipliers(i, s, normals, mass, a, f):
    """Node i on segment s: ``(nx, ny, tx, ty, ln, lt)``, the segment's normal and tangent
    and the normal / tangential components of ``m a - f`` (the contact multipliers of the
    step, N), eqs. 8-15; shared by the rigid and the moving structure's contact update."""
    nx = normals[s, 0]
    ny = normals[s, 1]
    tx = -ny
    ty = nx
    lx = mass[i] * a[i, 0] - f[i, 0]
    ly = mass[i] * a[i, 1] - f[i, 1]
    return nx, ny, tx, ty, lx * nx + ly * ny, lx * tx + ly * ty


@njit(cache=True)
def update_contacts(x, v, a, f, mass, cand, n_cand, state, seg, slip_sign, lam_n,
                    segments, normals, mu, depth, out):
    """After a step: multipliers, active-set update, new contacts.

    f : (N, 2) total non-contact force on each node at the new state
    (internal + lips + friction), N. Positions/velocities/accelerations of
    nodes put back on the structure are corrected in place.

    out : (6,) float64, out — [force_normal_N, force_tangential_N (both the
    force of the ice on the structure), max_penetration_m, impact_loss_J,
    stick_loss_J, n_contacts].
    """
    fn_tot = 0.0
    ft_tot = 0.0
    max_pen = 0.0
    impact = 0.0
    stickloss = 0.0
    nc = 0
    for q in range(n_cand):
        i = cand[q]
        if state[i] == FREE:
            g, s = gap_to_segments(x[i, 0], x[i, 1], segments, normals, depth)
            if s < 0 or g >= 0.0:
                continue
            # caught behind the structure: put back on it
            nx = normals[s, 0]
            ny = normals[s, 1]
            if -g > max_pen:
                max_pen = -g
            x[i, 0] -= g * nx
            x[i, 1] -= g * ny
            vn = v[i, 0] * nx + v[i, 1] * ny
            if vn >= 0.0:
                # already moving back into the ice (the lattice pulled it back within the
                # step): it leaves the structure, so it stays free; a contact node must
                # have v.n = 0, or it would drift off while counted in contact
                continue
            # impact: the normal velocity is removed, and the acceleration satisfies the
            # contact constraint a.n = 0 (eq. 13); the next multiplier update releases the
            # node if the structure would have to pull it
            impact += 0.5 * mass[i] * vn * vn
            v[i, 0] -= vn * nx
            v[i, 1] -= vn * ny
            an = a[i, 0] * nx + a[i, 1] * ny
            a[i, 0] -= an * nx
            a[i, 1] -= an * ny
            seg[i] = s
            # tangential impulse of the catch is bounded by mu x the normal impulse
            vt = -v[i, 0] * ny + v[i, 1] * nx
            dvt = mu * max(-vn, 0.0)
            if abs(vt) <= dvt and mu > 0.0:
                state[i] = STICK
                new_vt = 0.0
                a[i, 0] = 0.0
                a[i, 1] = 0.0
            else:
                state[i] = SLIP
                slip_sign[i] = 1.0 if vt >= 0.0 else -1.0
                new_vt = vt - slip_sign[i] * dvt
            stickloss += 0.5 * mass[i] * (vt * vt - new_vt * new_vt)
            v[i, 0] += (vt - new_vt) * ny
            v[i, 1] -= (vt - new_vt) * nx
            # its multiplier is unknown until the next step: estimate from f
            lam_n[i] = max(-(f[i, 0] * nx + f[i, 1] * ny), 0.0)
            fn_tot, ft_tot = add_front_frame(normals, s, lam_n[i], 0.0, fn_tot, ft_tot)
            nc += 1
            continue
        si = seg[i]
        nx, ny, tx, ty, ln, lt = contact_multipliers(i, si, normals, mass, a, f)
        if state[i] == SLIP:
            # Coulomb (12): |lambda_t| = mu lambda_n with the new multiplier; this is
            # also the friction applied during the next step
            lt = -mu * max(ln, 0.0) * slip_sign[i]
        if ln < 0.0 or off_segment(x[i, 0], x[i, 1], si, segments):
            # the structure would have to pull: release (9); or the node slid past the
            # segment's end (an indenter's corner): it has left the face
            state[i] = FREE
            lam_n[i] = 0.0
            continue
        lam_n[i] = ln
        fn_tot, ft_tot = add_front_frame(normals, si, ln, lt, fn_tot, ft_tot)
        nc += 1
        if state[i] == STICK:
            if abs(lt) > mu * ln:
                # the stick force would leave the friction cone: slip from now on,
                # and the force transmitted is the Coulomb force on the cone
                dfn, dft = slip_on_cone(i, si, ln, lt, mu, normals, state, slip_sign)
                fn_tot += dfn  # + 0.0 on the front: fn_tot is never -0.0 (a sum from +0.0)
                ft_tot += dft
        else:
            vt = v[i, 0] * tx + v[i, 1] * ty
            if mu > 0.0 and vt * slip_sign[i] < 0.0:
                state[i] = STICK
                stickloss += 0.5 * mass[i] * vt * vt
                v[i, 0] -= vt * tx
                v[i, 1] -= vt * ty
                a[i, 0] = 0.0
                a[i, 1] = 0.0
    out[0] = fn_tot
    out[1] = ft_tot
    out[2] = max_pen
    out[3] = impact
    out[4] = stickloss
    out[5] = nc
