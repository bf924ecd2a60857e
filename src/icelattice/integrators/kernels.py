"""Small fused numba loops shared by the integrators (no allocation)."""
from __future__ import annotations

from numba import njit

from ..constants import FULLY_FIXED, NORMAL_FIXED


@njit(cache=True)
def newmark_predict(x, v, a, dt, beta, gamma, xt, vt, dx):
    """Newmark predictors (eqs. 16-17 without the a_{n+1} terms), in place.

    xt = x + dt v + dt^2/2 (1 - 2 beta) a;  vt = v + dt (1 - gamma) a;  dx = xt - x.
    """
    c1 = 0.5 * dt * dt * (1.0 - 2.0 * beta)
    c2 = dt * (1.0 - gamma)
    for i in range(x.shape[0]):
        for d in range(2):
            step = dt * v[i, d] + c1 * a[i, d]
            dx[i, d] = step
            xt[i, d] = x[i, d] + step
            vt[i, d] = v[i, d] + c2 * a[i, d]


@njit(cache=True)
def newmark_correct(xt, vt, a, dt, beta, gamma, x, v):
    """x = xt + beta dt^2 a;  v = vt + gamma dt a (in place)."""
    cb = beta * dt * dt
    cg = gamma * dt
    for i in range(x.shape[0]):
        for d in range(2):
            x[i, d] = xt[i, d] + cb * a[i, d]
            v[i, d] = vt[i, d] + cg * a[i, d]


@njit(cache=True)
def axpby(alpha, x, beta, y, out):
    """out = alpha x + beta y for (N, 2) arrays."""
    for i in range(x.shape[0]):
        out[i, 0] = alpha * x[i, 0] + beta * y[i, 0]
        out[i, 1] = alpha * x[i, 1] + beta * y[i, 1]


@njit(cache=True)
def add_into(x, y):
    """x += y for (N, 2) arrays."""
    for i in range(x.shape[0]):
        x[i, 0] += y[i, 0]
        x[i, 1] += y[i, 1]


@njit(cache=True, fastmath={"reassoc"})
def kinetic_energy(v, mass):
    """sum_i m_i |v_i|^2 / 2 (J) of ``v`` (N, 2) m/s, C-contiguous, ``mass`` (N,) kg.

    The sum may be reassociated (``fastmath={"reassoc"}``): LLVM then sums in vector
    lanes, ~3x faster on the paper's sheet than the scalar running sum in node order (4 or
    8 explicit accumulators without it stay scalar: 0.9x). The order is the compiled kernel's, fixed
    for a build on a machine, and every caller (the Python loop's books, the compiled
    loops' end of step) runs this one kernel, so they agree bit for bit; the kinetic
    energy is a book, not part of the state, so the trajectory does not depend on it."""
    n = mass.shape[0]
    vf = v.reshape(2 * n)
    s = 0.0
    for i in range(n):
        s += mass[i] * (vf[2 * i] * vf[2 * i] + vf[2 * i + 1] * vf[2 * i + 1])
    return 0.5 * s


@njit(cache=True)
def masked_dot(f, d, mask):
    """sum over mask nodes of f . d (work of forces f over displacements d)."""
    s = 0.0
    for i in range(f.shape[0]):
        if mask[i]:
            s += f[i, 0] * d[i, 0] + f[i, 1] * d[i, 1]
    return s


@njit(inline="always")
def constrained_accel(f0, f1, m, t, n0, n1):
    """A node's acceleration (f0, f1) / m (m/s^2) with its constrained components removed
    (``t`` its constraint code, (n0, n1) its constraint normal, read for NORMAL_FIXED
    only); returns (a0, a1).

    Scalars only: an inlined body that takes an array argument pays reference-count
    updates per call (the closing half-kick over the nodes cost 4x more with ``cnorm``
    passed in)."""
    a0 = f0 / m
    a1 = f1 / m
    if t == FULLY_FIXED:
        return 0.0, 0.0
    if t == NORMAL_FIXED:
        d = a0 * n0 + a1 * n1
        a0 -= d * n0
        a1 -= d * n1
    return a0, a1


@njit(cache=True)
def explicit_accel(f, mass, ctype, cnorm, a):
    """a = f / m with the constrained components removed (lumped mass)."""
    for i in range(f.shape[0]):
        a[i, 0], a[i, 1] = constrained_accel(f[i, 0], f[i, 1], mass[i], ctype[i], cnorm[i, 0],
                                             cnorm[i, 1])


@njit(cache=True)
def residual_hht(mass, a, alpha, f_new, f_old, r):
    """r = (1 - alpha) f_new + alpha f_old - M a (the HHT equilibrium residual)."""
    for i in range(a.shape[0]):
        for d in range(2):
            r[i, d] = (1.0 - alpha) * f_new[i, d] + alpha * f_old[i, d] - mass[i] * a[i, d]


@njit(cache=True)
def max_displacement2(x, x_ref):
    """Largest squared distance between the rows of x and x_ref (N, 2)."""
    m = 0.0
    for i in range(x.shape[0]):
        dx = x[i, 0] - x_ref[i, 0]
        dy = x[i, 1] - x_ref[i, 1]
        d = dx * dx + dy * dy
        if d > m:
            m = d
    return m


@njit(cache=True)
def add_friction_and_applied(f, friction_state, f_fric, f_applied, fric_on, has_applied):
    """The last parts of the force at the new state (StructureFriction.forces,
    AppliedForces.forces): ``f += f_fric`` and ``friction_state += f_fric`` if ``fric_on``,
    ``f += f_applied`` if ``has_applied``; all (N, 2), N. One pass over the nodes, only when
    either is on."""
    if not (fric_on or has_applied):
        return
    for i in range(f.shape[0]):
        for d in range(2):
            if fric_on:
                f[i, d] += f_fric[i, d]
                friction_state[i, d] += f_fric[i, d]
            if has_applied:
                f[i, d] += f_applied[i, d]


@njit(cache=True)
def step_books(x, x_old, f, reaction_old, pushed, friction_applied, f_broken, has_broken,
               f_applied, has_applied):
    """Work terms of the step x_old -> x, in one pass; then x_old = x, reaction_old = -f.

    Returns (work_J, friction_J): the work of the prescribed edge's reactions
    (trapezoid of ``reaction_old`` and ``-(f + f_broken)``: the step was
    integrated with the elements that broke at its end still intact) plus
    that of constant applied forces on the free nodes, and minus the work of
    the friction forces the integrator applied (the energy friction took).
    """
    work = 0.0
    fric = 0.0
    for i in range(x.shape[0]):
        d0 = x[i, 0] - x_old[i, 0]
        d1 = x[i, 1] - x_old[i, 1]
        fric -= friction_applied[i, 0] * d0 + friction_applied[i, 1] * d1
        if pushed[i]:
            r0 = -f[i, 0]
            r1 = -f[i, 1]
            if has_broken:
                r0 -= f_broken[i, 0]
                r1 -= f_broken[i, 1]
            work += 0.5 * ((reaction_old[i, 0] + r0) * d0 + (reaction_old[i, 1] + r1) * d1)
        elif has_applied:
            work += f_applied[i, 0] * d0 + f_applied[i, 1] * d1
        reaction_old[i, 0] = -f[i, 0]
        reaction_old[i, 1] = -f[i, 1]
        x_old[i, 0] = x[i, 0]
        x_old[i, 1] = x[i, 1]
    return work, fric


@njit(cache=True)
def hht_rhs(g, fl, f_fric, f_applied, has_applied, f_old, alpha, b, a, a_prev):
    """b = (1 - alpha)(g + fl + f_fric [+ f_applied]) + alpha f_old, the one-solve HHT
    right-hand side; and the warm start a <- 2 a - a_prev, a_prev <- a (in place)."""
    for i in range(b.shape[0]):
        for d in range(2):
            s = g[i, d] + fl[i, d] + f_fric[i, d]
            if has_applied:
                s += f_applied[i, d]
            b[i, d] = (1.0 - alpha) * s + alpha * f_old[i, d]
            a_now = a[i, d]
            a[i, d] = 2.0 * a_now - a_prev[i, d]
            a_prev[i, d] = a_now
