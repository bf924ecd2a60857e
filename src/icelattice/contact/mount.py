"""A spring-mounted structure: the structure as a one-degree-of-freedom oscillator along x.

``structure.mount: spring`` turns the structure (any ``structure.kind``) into a rigid body
that moves along the push direction x only, on a spring-dashpot to a fixed base::

    M u'' + C u' + K u = R,   C = 2 zeta sqrt(K M),

``u`` its displacement (m), ``R`` the x-component of the force of the ice on it (the
contact multipliers and the Coulomb friction of the slipping nodes, with the sign of the
reaction). Its segments are translated by ``(u, 0)``; contact (paper eqs. 8-15) is relative
to them: a node in contact has the structure's normal velocity and acceleration
(``a.n = A n_x``, ``A = u''``; a sticking node ``a = (A, 0)``), friction acts on the
tangential velocity relative to the structure, and the catch of a node is an inelastic
impact between the node and the structure *with the nodes already in contact* (the body),
so that momentum is conserved.

The constrained motion is written with one "mode" vector per contact node,
``c_i = n_x n`` (slipping) or ``(1, 0)`` (sticking): the constrained components of node i's
acceleration are ``A c_i``. Then

- explicit (:func:`body_accel`): the body (structure plus the constrained components of its
  contact nodes) has the effective mass ``M + sum_i m_i c_i . c_i`` and carries the force
  ``-K u - C w + sum_i c_i . f_i - (structure friction)_x``; ``A`` follows, and the contact
  nodes' constrained components are set to ``A c_i``;
- HHT (:func:`pcg_bordered`): the structure acceleration is one more unknown of the step's
  linear system, a bordered system on ``(a_free, A)`` that stays symmetric positive
  definite and is solved by the same projected, preconditioned CG in one solve;
- catches and stick transitions (:func:`update_contacts_moving`): impulses between the node
  and the body, the energy they remove booked as impact / friction loss.

State (:class:`MountState`): plain float64 arrays, ``q = [u, w, A, w_d, du]`` (m, m/s,
m/s^2; the velocity the dashpot saw in the last explicit step and its displacement
increment) and the books (:class:`MountState`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .._numba import FASTMATH
from ..assembly import matvec
from ..constants import FREE, SLIP, STICK
from ..linsolve import _pair_matvec, _pair_sweeps, block_jacobi, cg_update, project, project_row
from .structure import (add_front_frame, contact_multipliers, gap_to_segments, off_segment,
                        slip_on_cone)

U, W, A, W_DAMP, DU = 0, 1, 2, 3, 4


@dataclass
class MountState:
    """The structure's state and constants.

    mass_kg, stiffness_N_m, damping_N_s_m : M, K, C = 2 zeta sqrt(K M);
    q : (5,) [u m, w m/s, A m/s^2, w_d m/s the velocity the explicit step's dashpot saw,
    du m the explicit step's displacement]; segments0 : (S, 2, 2) the segments at u = 0, m;
    books : (4,) [damping dissipated J, x-sum of the structure friction on the n+1 side of
    the last step N, friction work correction J (friction works on the nodes' motion
    relative to the structure: ``+ sum f_fric,x du`` added to the nodes' friction book),
    dashpot power C w^2 of the last state W];
    body_idx (N,) int64, body_c (N, 2): the contact nodes and their modes (HHT work space).
    """

    mass_kg: float
    stiffness_N_m: float
    damping_N_s_m: float
    segments0: np.ndarray
    q: np.ndarray = field(default_factory=lambda: np.zeros(5))
    books: np.ndarray = field(default_factory=lambda: np.zeros(4))
    body_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    body_c: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    u_ref: float = 0.0  # u at the last candidate refresh

    @classmethod
    def for_scene(cls, scene, n_nodes: int) -> "MountState":
        m, k, z = scene.mount_mass_kg, scene.mount_stiffness_N_m, scene.mount_damping_ratio
        return cls(float(m), float(k), 2.0 * float(z) * math.sqrt(k * m),
                   np.ascontiguousarray(scene.structure.segments_m, dtype=np.float64).copy(),
                   body_idx=np.zeros(n_nodes, dtype=np.int64), body_c=np.zeros((n_nodes, 2)))

    @property
    def natural_frequency_Hz(self) -> float:
        return math.sqrt(self.stiffness_N_m / self.mass_kg) / (2.0 * math.pi)

    def place(self, segments: np.ndarray) -> None:
        """Translate ``segments`` (S, 2, 2), in place, to the structure's position u."""
        translate(segments, self.segments0, self.q[U])

    def kinetic_J(self) -> float:
        return 0.5 * self.mass_kg * self.q[W] ** 2

    def spring_J(self) -> float:
        return 0.5 * self.stiffness_N_m * self.q[U] ** 2


@njit(cache=True)
def translate(segments, segments0, u):
    """segments = segments0 moved by (u, 0), in place."""
    for s in range(segments.shape[0]):
        for e in range(2):
            segments[s, e, 0] = segments0[s, e, 0] + u
            segments[s, e, 1] = segments0[s, e, 1]


@njit(cache=True)
def verlet_drift(q, dt, segments, segments0):
    """Explicit step, first half: w_d = w + dt/2 A, u += dt w_d (du kept), segments moved."""
    wh = q[1] + 0.5 * dt * q[2]
    du = dt * wh
    q[0] += du
    q[3] = wh
    q[4] = du
    translate(segments, segments0, q[0])


@njit(cache=True)
def verlet_close(q, books, c_s, dt, fx):
    """Explicit step, second half once A is known: w = w_d + dt/2 A; the dashpot's work
    at w_d, the friction's work on the relative motion (books, :class:`MountState`)."""
    wh = q[3]
    q[1] = wh + 0.5 * dt * q[2]
    books[0] += c_s * wh * wh * dt
    books[2] += 0.5 * (books[1] + fx) * q[4]
    books[1] = fx


@njit(cache=True)
def energies(q, books, m_s, k_s):
    """(kinetic + spring energy of the structure J, its booked dissipation J: dashpot plus
    the friction correction)."""
    return 0.5 * m_s * q[1] * q[1] + 0.5 * k_s * q[0] * q[0], books[0] + books[2]


# -- the body of the structure and its contact nodes ----------------------------------------
@njit(cache=True)
def friction_x(cand, n_cand, state, f_fric):
    """Sum of the x-components of the structure friction on the slipping candidates (N)."""
    s = 0.0
    for q in range(n_cand):
        i = cand[q]
        if state[i] == SLIP:
            s += f_fric[i, 0]
    return s


@njit(cache=True)
def body_modes(cand, n_cand, state, seg, normals, idx, c):
    """The contact nodes ``idx[:n]`` and their modes ``c[:n]`` (slip: n_x n; stick: (1, 0));
    returns n."""
    nb = 0
    for q in range(n_cand):
        i = cand[q]
        st = state[i]
        if st == FREE:
            continue
        idx[nb] = i
        if st == STICK:
            c[nb, 0] = 1.0
            c[nb, 1] = 0.0
        else:
            nx = normals[seg[i], 0]
            ny = normals[seg[i], 1]
            c[nb, 0] = nx * nx
            c[nb, 1] = nx * ny
        nb += 1
    return nb


@njit(cache=True)
def body_accel(f, mass, cand, n_cand, state, seg, normals, fric_x, m_s, k_s, c_s, qs, a):
    """Explicit scheme: the structure's acceleration A with its contact nodes as one body.

    ``a`` (N, 2) holds the projected accelerations ``f/m`` (constrained components zero) on
    entry; the contact nodes' constrained components are set to ``A c_i``. ``f`` (N, 2) the
    non-constraint forces (N), ``fric_x`` the x-sum of the structure friction in ``f``
    (its reaction acts on the structure); the spring sees ``qs[U]``, the dashpot ``qs[W_DAMP]``.
    Writes and returns A = qs[A] (m/s^2).
    """
    m_eff = m_s
    f_eff = -k_s * qs[0] - c_s * qs[3] - fric_x
    for q in range(n_cand):
        i = cand[q]
        st = state[i]
        if st == FREE:
            continue
        if st == STICK:
            m_eff += mass[i]
            f_eff += f[i, 0]
        else:
            nx = normals[seg[i], 0]
            ny = normals[seg[i], 1]
            m_eff += mass[i] * nx * nx
            f_eff += (f[i, 0] * nx + f[i, 1] * ny) * nx
    acc = f_eff / m_eff
    qs[2] = acc
    set_body_components(cand, n_cand, state, seg, normals, acc, a)
    return acc


@njit(cache=True)
def candidate_accel(f, mass, cand, n_cand, state, seg, normals, a):
    """Explicit scheme after a contact update: ``a = f/m`` of the candidates with their new
    contact states' constraints (stick: zero; slip: normal component removed), as
    :func:`icelattice.integrators.kernels.explicit_accel` would give with the new constraint
    arrays; every other node's constraint is unchanged, so is its row. O(candidates)."""
    for q in range(n_cand):
        i = cand[q]
        ax = f[i, 0] / mass[i]
        ay = f[i, 1] / mass[i]
        st = state[i]
        if st == STICK:
            ax = 0.0
            ay = 0.0
        elif st == SLIP:
            nx = normals[seg[i], 0]
            ny = normals[seg[i], 1]
            d = ax * nx + ay * ny
            ax -= d * nx
            ay -= d * ny
        a[i, 0] = ax
        a[i, 1] = ay


@njit(cache=True)
def body_accel_after_contact(f, mass, cand, n_cand, state, seg, normals, f_fric, mu, m_s, k_s,
                             c_s, qs, a):
    """Explicit scheme after a contact update that changed the contact sets
    (``Explicit.after_contact``): the candidates' ``a = f/m`` with their new constraints
    (:func:`candidate_accel`), then A and the contact nodes' constrained components of the
    new body (:func:`body_accel`), loaded by the x-sum of the structure friction ``f_fric``
    (N, 2) over the now slipping candidates (:func:`friction_x`; 0 without candidates or
    with ``mu`` = 0, as ``StructureFriction.x_component``). Returns A (m/s^2)."""
    candidate_accel(f, mass, cand, n_cand, state, seg, normals, a)
    fx = 0.0
    if n_cand and mu != 0.0:
        fx = friction_x(cand, n_cand, state, f_fric)
    return body_accel(f, mass, cand, n_cand, state, seg, normals, fx, m_s, k_s, c_s, qs, a)


@njit(cache=True)
def set_body_components(cand, n_cand, state, seg, normals, value, y):
    """Constrained components of the contact nodes' rows of y (N, 2) := value c_i (y is a
    velocity or an acceleration of the structure along x: stick (value, 0), slip
    y.n = value n_x)."""
    for q in range(n_cand):
        i = cand[q]
        st = state[i]
        if st == FREE:
            continue
        if st == STICK:
            y[i, 0] = value
            y[i, 1] = 0.0
        else:
            nx = normals[seg[i], 0]
            ny = normals[seg[i], 1]
            d = value * nx - (y[i, 0] * nx + y[i, 1] * ny)
            y[i, 0] += d * nx
            y[i, 1] += d * ny


@njit(inline="always")
def _impulse(v, i, dx, dy, m_i, m_body, vrel):
    """Impulse P along the unit vector d on node i (and -P d_x on the body of mass m_body)
    that removes the relative velocity ``vrel`` along d. Returns (P, the body's velocity
    change); updates v[i]. The kinetic energy it removes is ``P^2 mu^-1 / 2``,
    mu = 1 / (1/m_i + d_x^2 / m_body). The same on accelerations (``v`` = a, ``vrel`` the
    relative acceleration) merges node i's constrained component into the body's
    acceleration with the sum ``m_i a_i + m_body A`` along d kept (momentum rate)."""
    inv = 1.0 / m_i + dx * dx / m_body
    p = -vrel / inv
    v[i, 0] += p / m_i * dx
    v[i, 1] += p / m_i * dy
    return p, -p * dx / m_body


@njit(inline="always")
def _merge_accel(a, i, dx, dy, m_i, m_body, acc):
    """Node i joins the body along d: its acceleration and the body's A merge (momentum
    rate kept, see :func:`_impulse`); returns the new A."""
    arel = a[i, 0] * dx + a[i, 1] * dy - acc * dx
    _, da = _impulse(a, i, dx, dy, m_i, m_body, arel)
    return acc + da


@njit(cache=True)
def update_contacts_moving(x, v, a, f, mass, cand, n_cand, state, seg, slip_sign, lam_n,
                           segments, normals, mu, depth, m_s, q, out):
    """:func:`icelattice.contact.structure.update_contacts` against the moving structure.

    ``segments`` are at the structure's current position; ``q`` = [u, w, A] is updated in
    place (catches and stick transitions change w). Pass 1: the multipliers
    ``lambda = m a - f`` of the nodes in contact, releases (lambda_n < 0), stick -> slip
    (out of the friction cone), slip -> stick (the tangential velocity relative to the
    structure reverses; an impulse with the body stops it). Pass 2: the free nodes found
    behind the structure are put back on it and caught by an inelastic impact with the body
    (structure + nodes in contact, the effective mass growing with each catch); the
    tangential impulse of a catch is bounded by mu x its normal impulse (stick inside the
    bound); the caught node's acceleration merges into the body's A the same way (momentum
    rate kept). Pass 3: every contact node gets the structure's velocity w c_i and
    acceleration A c_i in its constrained components. ``out`` as in the rigid kernel.
    Returns the number of contact-state changes (releases, transitions, catches).
    """
    fn_tot = 0.0
    ft_tot = 0.0
    max_pen = 0.0
    impact = 0.0
    stickloss = 0.0
    nc = 0
    changes = 0
    m_body = m_s
    w = q[1]
    acc = q[2]
    # pass 1: nodes in contact
    for k in range(n_cand):
        i = cand[k]
        if state[i] == FREE:
            continue
        si = seg[i]
        nx, ny, tx, ty, ln, lt = contact_multipliers(i, si, normals, mass, a, f)
        if state[i] == SLIP:
            lt = -mu * max(ln, 0.0) * slip_sign[i]
        if ln < 0.0 or off_segment(x[i, 0], x[i, 1], si, segments):
            # tension, or slid past the segment's end (an indenter's corner): released
            state[i] = FREE
            lam_n[i] = 0.0
            changes += 1
            continue
        lam_n[i] = ln
        fn_tot, ft_tot = add_front_frame(normals, si, ln, lt, fn_tot, ft_tot)
        nc += 1
        if state[i] == STICK:
            if abs(lt) > mu * ln:
                changes += 1
                dfn, dft = slip_on_cone(i, si, ln, lt, mu, normals, state, slip_sign)
                fn_tot += dfn  # + 0.0 on the front: fn_tot is never -0.0 (a sum from +0.0)
                ft_tot += dft
                m_body += mass[i] * nx * nx
            else:
                m_body += mass[i]
        else:
            m_body += mass[i] * nx * nx
            vt = v[i, 0] * tx + v[i, 1] * ty - w * tx
            if mu > 0.0 and vt * slip_sign[i] < 0.0:
                changes += 1
                state[i] = STICK
                p, dw = _impulse(v, i, tx, ty, mass[i], m_body, vt)
                stickloss += 0.5 * p * p * (1.0 / mass[i] + tx * tx / m_body)
                w += dw
                acc = _merge_accel(a, i, tx, ty, mass[i], m_body, acc)
                m_body += mass[i] * tx * tx
    # pass 2: catches
    for k in range(n_cand):
        i = cand[k]
        if state[i] != FREE:
            continue
        g, s = gap_to_segments(x[i, 0], x[i, 1], segments, normals, depth)
        if s < 0 or g >= 0.0:
            continue
        nx = normals[s, 0]
        ny = normals[s, 1]
        tx = -ny
        ty = nx
        if -g > max_pen:
            max_pen = -g
        x[i, 0] -= g * nx
        x[i, 1] -= g * ny
        vn = v[i, 0] * nx + v[i, 1] * ny - w * nx
        if vn >= 0.0:
            continue  # moving away from the structure already: stays free
        changes += 1
        pn, dw = _impulse(v, i, nx, ny, mass[i], m_body, vn)
        impact += 0.5 * pn * pn * (1.0 / mass[i] + nx * nx / m_body)
        w += dw
        acc = _merge_accel(a, i, nx, ny, mass[i], m_body, acc)
        m_body += mass[i] * nx * nx
        seg[i] = s
        vt = v[i, 0] * tx + v[i, 1] * ty - w * tx
        inv_t = 1.0 / mass[i] + tx * tx / m_body
        pt_stop = -vt / inv_t
        if mu > 0.0 and abs(pt_stop) <= mu * pn:
            state[i] = STICK
            pt = pt_stop
        else:
            state[i] = SLIP
            slip_sign[i] = 1.0 if vt >= 0.0 else -1.0
            pt = -slip_sign[i] * mu * pn
        # kinetic energy the tangential impulse removes: -(pt vt + pt^2 inv_t / 2)
        stickloss -= pt * vt + 0.5 * pt * pt * inv_t
        v[i, 0] += pt / mass[i] * tx
        v[i, 1] += pt / mass[i] * ty
        w -= pt * tx / m_body
        if state[i] == STICK:
            acc = _merge_accel(a, i, tx, ty, mass[i], m_body, acc)
            m_body += mass[i] * tx * tx
        lam_n[i] = max(mass[i] * acc * nx - (f[i, 0] * nx + f[i, 1] * ny), 0.0)
        fn_tot, ft_tot = add_front_frame(normals, s, lam_n[i], 0.0, fn_tot, ft_tot)
        nc += 1
    # pass 3: the contact nodes move with the structure
    q[1] = w
    q[2] = acc
    set_body_components(cand, n_cand, state, seg, normals, w, v)
    set_body_components(cand, n_cand, state, seg, normals, acc, a)
    out[0] = fn_tot
    out[1] = ft_tot
    out[2] = max_pen
    out[3] = impact
    out[4] = stickloss
    out[5] = nc
    return changes


# -- HHT: the structure acceleration as one more unknown of the step's system ---------------
@njit(inline="always")
def _spread(idx, c, nb, s, y, sign):
    """y[idx[k]] += sign s c[k] for the nb contact nodes."""
    for k in range(nb):
        i = idx[k]
        y[i, 0] += sign * s * c[k, 0]
        y[i, 1] += sign * s * c[k, 1]


@njit(inline="always")
def _gather(idx, c, nb, y):
    """sum_k c[k] . y[idx[k]]."""
    t = 0.0
    for k in range(nb):
        i = idx[k]
        t += c[k, 0] * y[i, 0] + c[k, 1] * y[i, 1]
    return t


@njit(inline="always")
def _project_rows(idx, nb, ctype, cnorm, y):
    """:func:`icelattice.linsolve.project` on the rows ``idx[:nb]`` of y only."""
    for k in range(nb):
        project_row(y, idx[k], ctype, cnorm)


@njit(inline="always")
def _bordered_matvec(diag, off, elements, pairs, pblk, order, n_act, ctype, cnorm, idx, c,
                     nb, s_ss, p, ps, q):
    """(q, returned q_s) = the bordered operator times (p, ps); p (N, 2) projected."""
    _spread(idx, c, nb, ps, p, 1.0)
    matvec(diag, off, elements, p, q)
    _pair_matvec(pairs, pblk, order, n_act, p, q)
    qs = s_ss * ps + _gather(idx, c, nb, q)
    _spread(idx, c, nb, ps, p, -1.0)
    _project_rows(idx, nb, ctype, cnorm, p)  # exact zeros back in the constrained components
    project(q, ctype, cnorm)
    return qs


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def pcg_bordered(diag, off, elements, pairs, pblk, order, n_act, ctype, cnorm, b, x, tol,
                 max_iter, r, z, p, q, dinv, idx, c, nb, s_ss, b_s, xs):
    """Projected PCG on the HHT system with the structure's acceleration as an unknown.

    The nodes' accelerations are ``x + A c`` (x projected: zero in the constrained
    components of the contact nodes ``idx[:nb]``, modes ``c[:nb]``, see
    :func:`body_modes`); with the system matrix ``S`` of the lattice (diag, off, elements
    and the lip pairs, as :func:`icelattice.linsolve.pcg_pairs` takes them) the unknowns
    ``(x, A)`` solve the symmetric positive definite bordered system::

        P S (x + A c)                   = P b
        c^T S (x + A c) + s_ss A        = c^T b + b_s

    (``s_ss = M + (1-alpha)(beta dt^2 K + gamma dt C)`` of the structure, ``b_s`` its
    right-hand side; the second row is the structure's equation with the contact nodes'
    constrained equations added: their multipliers cancel). One CG on (x, A), warm start
    ``x`` and ``xs[0]``; preconditioner: the lattice's (block Jacobi plus the pair sweeps)
    and ``1 / (s_ss + sum_k c_k^T D_k c_k)`` for A. Converged when the residual of both
    rows is ``<= tol`` x that of the right-hand side. On return x holds the full
    accelerations (``x + A c``) and ``xs[0] = A``. Returns (iterations, relative residual),
    iterations -1 if not converged.
    """
    n = b.shape[0]
    block_jacobi(diag, ctype, cnorm, dinv)
    d_s = s_ss
    for k in range(nb):
        i = idx[k]
        d_s += (c[k, 0] * (diag[i, 0] * c[k, 0] + diag[i, 1] * c[k, 1])
                + c[k, 1] * (diag[i, 1] * c[k, 0] + diag[i, 2] * c[k, 1]))
    dinv_s = 1.0 / d_s
    project(x, ctype, cnorm)
    xs_ = xs[0]
    qs = _bordered_matvec(diag, off, elements, pairs, pblk, order, n_act, ctype, cnorm, idx, c,
                          nb, s_ss, x, xs_, q)
    bs_full = _gather(idx, c, nb, b) + b_s
    for i in range(n):
        z[i, 0] = b[i, 0]
        z[i, 1] = b[i, 1]
        r[i, 0] = b[i, 0] - q[i, 0]
        r[i, 1] = b[i, 1] - q[i, 1]
    project(r, ctype, cnorm)
    project(z, ctype, cnorm)
    rs = bs_full - qs
    bnorm2 = bs_full * bs_full
    rnorm2 = rs * rs
    for i in range(n):
        bnorm2 += z[i, 0] * z[i, 0] + z[i, 1] * z[i, 1]
        rnorm2 += r[i, 0] * r[i, 0] + r[i, 1] * r[i, 1]
    it_done = 0
    res = 0.0
    if bnorm2 == 0.0:
        bnorm2 = 1.0
    thresh = tol * tol * bnorm2
    if rnorm2 > thresh:
        rz = 0.0
        for i in range(n):
            z0 = dinv[i, 0] * r[i, 0] + dinv[i, 1] * r[i, 1]
            z1 = dinv[i, 1] * r[i, 0] + dinv[i, 2] * r[i, 1]
            z[i, 0] = z0
            z[i, 1] = z1
            rz += r[i, 0] * z0 + r[i, 1] * z1
        rz += _pair_sweeps(dinv, pairs, pblk, order, n_act, r, z)
        zs = dinv_s * rs
        rz += rs * zs
        for i in range(n):
            p[i, 0] = z[i, 0]
            p[i, 1] = z[i, 1]
        ps = zs
        it_done = -1
        for it in range(1, max_iter + 1):
            qs = _bordered_matvec(diag, off, elements, pairs, pblk, order, n_act, ctype, cnorm,
                                  idx, c, nb, s_ss, p, ps, q)
            pq = ps * qs
            for i in range(n):
                pq += p[i, 0] * q[i, 0] + p[i, 1] * q[i, 1]
            if not pq > 0.0:
                break
            alpha = rz / pq
            xs_ += alpha * ps
            rs -= alpha * qs
            zs = dinv_s * rs
            rnorm2, rz_new = cg_update(x, r, z, p, q, dinv, alpha)
            rnorm2 += rs * rs
            rz_new += rs * zs
            if rnorm2 <= thresh:
                it_done = it
                break
            rz_new += _pair_sweeps(dinv, pairs, pblk, order, n_act, r, z)
            beta = rz_new / rz
            rz = rz_new
            for i in range(n):
                p[i, 0] = z[i, 0] + beta * p[i, 0]
                p[i, 1] = z[i, 1] + beta * p[i, 1]
            ps = zs + beta * ps
    res = math.sqrt(rnorm2 / bnorm2)
    _spread(idx, c, nb, xs_, x, 1.0)
    xs[0] = xs_
    return it_done, res
