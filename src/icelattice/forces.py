"""Element forces, energies and the failure rule (paper eq. 5 and section 2.2).

All kernels work on plain arrays in the *current* configuration (geometric
nonlinearity: each element's direction ``u`` follows its nodes):

- ``x, v``: (N, 2) positions (m) and velocities (m/s);
- ``elements``: (E, 2) int32 node indices;
- ``k, c, l0, dl_lim``: (E,) stiffness (N/m), dashpot (N s/m), rest length and
  breaking elongation (m);
- ``alive``: (E,) uint8, 1 while the element is intact. An element is removed
  for good (set to 0) on the step its ``|l - l0|`` first exceeds ``dl_lim``.

The force on node i of element (i, j) is ``+(k (l - l0) + c (v_j - v_i).u) u``
with ``u = (x_j - x_i)/l``; node j gets the opposite (eq. 5).

Inside the element passes every (N, 2) node array is read through its flat (2N,) view
(node i at 2i, 2i + 1; :func:`element_rows`), and the (N, 3), (E, 2), (E, 3) arrays of the
assembly likewise: an (N, 2) array's row stride is a run-time value to the compiler, one
register per array that the passes, inlined into the compiled time loops, do not have to
spare (the explicit loop's element pass: 0.84x the time a step with flat views, the same
bits). The node indices are unsigned there: numba wraps a signed index that may be
negative (a compare and add per array access); node indices never are.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ._numba import FASTMATH


# -- the per-element rule, written once (inlined into every pass) -------------------------

@njit(cache=True, inline="always")
def element_rows(elements, e):
    """Element e's nodes (i, j) as uint64, and their rows (2i, 2j) in flat (2N,) views."""
    i = np.uint64(elements[e, 0])
    j = np.uint64(elements[e, 1])
    two = np.uint64(2)
    return i, j, two * i, two * j


@njit(cache=True, inline="always")
def bond(xf, vf, p, q, l0_e):
    """Element (i, j) at (x, v), given as flat (2N,) views ``xf``, ``vf`` and the nodes'
    rows p = 2i, q = 2j (uint64, :func:`element_rows`): (l, ux, uy, dl, dvn) — its length
    (m), unit direction u = (x_j - x_i)/l, elongation dl = l - l0 (m), elongation rate
    dvn = (v_j - v_i).u (m/s)."""
    one = np.uint64(1)
    dx = xf[q] - xf[p]
    dy = xf[q + one] - xf[p + one]
    l = np.sqrt(dx * dx + dy * dy)
    inv = 1.0 / l
    ux = dx * inv
    uy = dy * inv
    dvn = (vf[q] - vf[p]) * ux + (vf[q + one] - vf[p + one]) * uy
    return l, ux, uy, l - l0_e, dvn


@njit(cache=True, inline="always")
def flat(a):
    """The flat 1-D view of a C-contiguous array (no copy)."""
    return a.reshape(a.size)


@njit(cache=True, inline="always")
def bond_breaks(dl, dl_lim_e):
    """The failure rule (section 2.2): the element breaks for good when |l - l0| > dl_lim."""
    return abs(dl) > dl_lim_e


@njit(cache=True, inline="always")
def bond_tension(k_e, c_e, dl, dvn):
    """Eq. 5: the axial force s = k dl + c dvn (N, tension positive), and its spring and
    dashpot parts (k dl, c dvn); node i gets +s u, node j -s u."""
    kd = k_e * dl
    cd = c_e * dvn
    return kd + cd, kd, cd


@njit(cache=True, inline="always")
def dashpot_step_work(c_e, l_start, dvt_start, l, dvt, gamma):
    """The work (J) element e's dashpot (c_e, N s/m) did over an HHT step from length
    ``l_start`` to ``l`` (m): ``c (l - l_start)((1 - gamma) dvt_start + gamma dvt)``, the
    step's dashpot force (the Newmark gamma-weighting of the two equilibria's, each at its
    alpha-shifted elongation rate ``dvt`` (m/s), ``(1 - alpha) dvn_{n+1} + alpha dvn_n``)
    over the elongation increment. At alpha = 0, gamma = 1/2: ``c dl (dvn_n + dvn_{n+1})/2``,
    for a non-rotating element ``c (dx_rel.u)(vbar_rel.u)``, the midpoint form
    (:mod:`icelattice.books` derives it)."""
    return c_e * (l - l_start) * ((1.0 - gamma) * dvt_start + gamma * dvt)


@njit(cache=True, inline="always")
def matrix_block(k_e, c_e, a_k, a_c, geometric, l, ux, uy, dl):
    """Element e's 2x2 block of ``a_k K + a_c C`` (the units of ``a_k k``: kg with HHT's
    coefficients), as (xx, xy, yy): ``(a_k k + a_c c) u u^T``, plus, if ``geometric``, the geometric
    stiffness ``a_k k (dl / l)(I - u u^T)``; l, dl its length and elongation (m), (ux, uy)
    its unit direction. Written once for the assembly and its local redo."""
    w = a_k * k_e + a_c * c_e
    bxx = w * ux * ux
    bxy = w * ux * uy
    byy = w * uy * uy
    if geometric:
        gk = a_k * k_e * dl / l
        bxx += gk * (1.0 - ux * ux)
        bxy -= gk * ux * uy
        byy += gk * (1.0 - uy * uy)
    return bxx, bxy, byy


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def element_forces(x, v, elements, k, c, l0, dl_lim, alive, f, break_flags):
    """Internal forces with the failure rule applied, plus energy terms.

    Elements whose elongation exceeds ``dl_lim`` are broken *before* their
    force is added: they carry no force from this step on.

    Parameters
    ----------
    f : (N, 2) float64, out
        Internal force per node, N (overwritten).
    break_flags : (E,) uint8, out
        Set to 1 where the element broke in this call (others untouched).

    Returns
    -------
    strain_energy_J : float
        Sum of ``k (l - l0)^2 / 2`` over intact elements.
    damping_power_W : float
        Sum of ``c ((v_j - v_i).u)^2`` over intact elements.
    fracture_energy_J : float
        Strain energy the elements broken in this call held when they broke.
    n_new_breaks : int
    """
    xf = flat(x)
    vf = flat(v)
    ff = flat(f)
    ff[:] = 0.0
    one = np.uint64(1)
    se = 0.0
    dp = 0.0
    fe = 0.0
    nb = 0
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        i, j, p, q = element_rows(elements, e)
        l, ux, uy, dl, dvn = bond(xf, vf, p, q, l0[e])
        if bond_breaks(dl, dl_lim[e]):
            alive[e] = 0
            break_flags[e] = 1
            fe += 0.5 * k[e] * dl * dl
            nb += 1
            continue
        s, kd, cd = bond_tension(k[e], c[e], dl, dvn)
        se += kd * dl
        dp += cd * dvn
        fx = s * ux
        fy = s * uy
        ff[p] += fx
        ff[p + one] += fy
        ff[q] -= fx
        ff[q + one] -= fy
    return 0.5 * se, dp, fe, nb


_NO_SLOT_BASE = np.zeros(0, dtype=np.int64)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def element_forces_assemble(x, v, elements, k, c, l0, dl_lim, alive, f, break_flags,
                            u, length, diag, off, mass, a_k, a_c, geometric,
                            a, c_x, c_v, g, predict, bstart, books, b_alpha, b_gamma):
    """:func:`element_forces` fused with the implicit step's other element passes.

    One pass over the elements

    - computes the forces at (x, v), failure rule applied;
    - stores each element's direction ``u`` (E, 2) and length (E,);
    - writes ``M + a_k K + a_c C`` into the fixed-pattern values ``diag``
      (N, 3) and ``off`` (E, 3) of :class:`icelattice.assembly.SystemMatrix`,
      with ``K_e = k u u^T`` plus, if ``geometric``, the geometric stiffness
      ``k (1 - l0/l)(I - u u^T)``, and ``C_e = c u u^T``;
    - if ``predict``: the force linearised about this state, evaluated at the
      Newmark predictor of the *next* step, ``g = F0 - K (x + dx) - C vt``
      with ``dx = c_x[0] v + c_x[1] a`` and ``vt = v + c_v a`` (eq. 19's
      right-hand side; ``a`` (N, 2) is this state's acceleration).

    - if ``books`` (the step's exact evaluation, not a Newton iterate): the element
      dashpots' work over the step that ends at (x, v) (J), :func:`dashpot_step_work`
      with the scheme's ``b_alpha``, ``b_gamma`` (HHT's alpha, gamma), summed over the
      elements intact at the step's start (those that break here included: the step was
      integrated with them), from ``bstart`` (E, 4), each element's length (m),
      elongation rate and alpha-shifted elongation rate (m/s) at the step's start, which
      are then overwritten with this state's (see :mod:`icelattice.books` for why this is
      the work the HHT scheme's dashpots do). The element pass leaves each element's
      elongation rate in ``bstart[:, 3]`` and the sum is taken after it, in a vectorised
      pass (:func:`dashpot_books`); an element broken before the step gets its start
      length set to its length, so that its dashpot does no work there.

    Broken elements contribute nothing (their block is written as zero).

    Returns the tuple of :func:`element_forces` plus the dashpots' work of the step (J;
    0 without ``books``).
    """
    if books and bstart.shape[1] != 4:
        raise ValueError("element_forces_assemble: bstart must be (E, 4)")
    xf = flat(x)
    vf = flat(v)
    ff = flat(f)
    af = flat(a)
    gf = flat(g)
    df = flat(diag)
    of = flat(off)
    uf = flat(u)
    bf = flat(bstart)
    one = np.uint64(1)
    two = np.uint64(2)
    three = np.uint64(3)
    for i in range(mass.shape[0]):  # f = 0, g = 0 (if predict), diag = M: one pass
        p = 2 * i
        ff[p] = 0.0
        ff[p + 1] = 0.0
        if predict:
            gf[p] = 0.0
            gf[p + 1] = 0.0
        r = 3 * i
        df[r] = mass[i]
        df[r + 1] = 0.0
        df[r + 2] = mass[i]
    se = 0.0
    dp = 0.0
    fe = 0.0
    dw = 0.0
    nb = 0
    cx0 = c_x[0]
    cx1 = c_x[1]
    for e in range(elements.shape[0]):
        i, j, p, q = element_rows(elements, e)
        l, ux, uy, dl, dvn = bond(xf, vf, p, q, l0[e])
        ue = 2 * e
        uf[ue] = ux
        uf[ue + 1] = uy
        length[e] = l
        oe = 3 * e
        if books:
            ob = 4 * e
            if alive[e] == 0:  # broken before the step: its dashpot books no work
                bf[ob] = l
            bf[ob + 3] = dvn
        if alive[e] != 0 and bond_breaks(dl, dl_lim[e]):
            alive[e] = 0
            break_flags[e] = 1
            fe += 0.5 * k[e] * dl * dl
            nb += 1
        if alive[e] == 0:
            of[oe] = 0.0
            of[oe + 1] = 0.0
            of[oe + 2] = 0.0
            continue
        s, kd, cd = bond_tension(k[e], c[e], dl, dvn)
        se += kd * dl
        dp += cd * dvn
        fx = s * ux
        fy = s * uy
        ff[p] += fx
        ff[p + one] += fy
        ff[q] -= fx
        ff[q + one] -= fy
        if predict:
            dax = af[q] - af[p]
            day = af[q + one] - af[p + one]
            dan = dax * ux + day * uy
            sp = predicted_tension(k[e], c[e], dl, dvn, dan, cx0, cx1, c_v)
            gf[p] += sp * ux
            gf[p + one] += sp * uy
            gf[q] -= sp * ux
            gf[q + one] -= sp * uy
        bxx, bxy, byy = matrix_block(k[e], c[e], a_k, a_c, geometric, l, ux, uy, dl)
        of[oe] = bxx
        of[oe + 1] = bxy
        of[oe + 2] = byy
        ri = three * i
        rj = three * j
        df[ri] += bxx
        df[ri + one] += bxy
        df[ri + two] += byy
        df[rj] += bxx
        df[rj + one] += bxy
        df[rj + two] += byy
    if books:
        dw = dashpot_books(length, bstart, c, b_alpha, b_gamma)
    return 0.5 * se, dp, fe, nb, dw


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def dashpot_books(length, bstart, c, b_alpha, b_gamma):
    """The element dashpots' work over the HHT step (J): :func:`dashpot_step_work` of every
    element from ``bstart`` (E, 4), the start lengths (m), elongation rates and
    alpha-shifted elongation rates (m/s), to the lengths ``length`` (E,) and the elongation
    rates ``bstart[:, 3]`` the element pass just left; then ``bstart[:, :3]`` restarted at
    this state. An element broken before the step starts at its length: it adds zero. One
    pass over contiguous arrays, which LLVM vectorises (its sum in vector lanes: another
    order than the element pass's, the same work to rounding). ``b_alpha``, ``b_gamma``:
    the scheme's alpha and gamma."""
    bf = flat(bstart)
    dw = 0.0
    for e in range(length.shape[0]):
        ob = 4 * e
        l = length[e]
        dvn = bf[ob + 3]
        dvt = (1.0 - b_alpha) * dvn + b_alpha * bf[ob + 1]
        dw += dashpot_step_work(c[e], bf[ob], bf[ob + 2], l, dvt, b_gamma)
        bf[ob] = l
        bf[ob + 1] = dvn
        bf[ob + 2] = dvt
    return dw


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def bond_start_local(changed, n_changed, ne_ptr, ne_idx, x, v, elements, l0, bstart):
    """The length (m) the dashpot books of the next step start from (``bstart[:, 0]`` of
    the (E, 4) ``bstart``, :func:`element_forces_assemble`) redone at x for every element
    touching a node ``changed[:n_changed]`` (int64; repeats allowed), by the assembly's
    expressions and flags, so the bits of a full assembly at (x, v): the HHT step's redo
    after the contact update moved or stopped nodes (both variants), whose displacement
    the next step starts from. The elongation rates (``bstart[:, 1:3]``; column 3 is the
    element pass's scratch) stay those of the exact evaluation before the update: the next step's alpha share is the force F_n of that evaluation
    (:meth:`icelattice.integrators.hht.HHT.after_contact`)."""
    bond_start_pass(changed, n_changed, ne_ptr, ne_idx, x, v, elements, l0, flat(bstart),
                    _NO_SLOT_BASE, False)


@njit(inline="always")
def bond_start_pass(changed, n_changed, ne_ptr, ne_idx, x, v, elements, l0, target, slot_of,
                    slots):
    """The pass of :func:`bond_start_local` for both layouts of the books' start lengths:
    element e's at ``target[4 e]`` (the flat (E, 4) ``bstart``, ``slots`` False) or at
    ``target[slot_of[e]]`` (the lattice's slots,
    :func:`icelattice.stencil_assembly.bond_start_local_slots`)."""
    xf = flat(x)
    vf = flat(v)
    for r in range(n_changed):
        ic = changed[r]
        for pe in range(ne_ptr[ic], ne_ptr[ic + 1]):
            e = ne_idx[pe]
            i, j, p, q = element_rows(elements, e)
            l, ux, uy, dl, dvn = bond(xf, vf, p, q, l0[e])
            target[slot_of[e] if slots else 4 * e] = l


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def broken_element_forces(x, v, elements, k, c, l0, idx, f):
    """f (N, 2) = the forces the elements ``idx`` exerted at (x, v) (eq. 5, as if intact):
    those of elements that just broke, for closing the step they broke in."""
    f[:, :] = 0.0
    xf = flat(x)
    vf = flat(v)
    for r in range(idx.shape[0]):
        e = idx[r]
        i, j, p, q = element_rows(elements, e)
        l, ux, uy, dl, dvn = bond(xf, vf, p, q, l0[e])
        s, kd, cd = bond_tension(k[e], c[e], dl, dvn)
        f[i, 0] += s * ux
        f[i, 1] += s * uy
        f[j, 0] -= s * ux
        f[j, 1] -= s * uy


@njit(cache=True, inline="always")
def predicted_tension(k_e, c_e, dl, dvn, dan, cx0, cx1, c_v):
    """The axial force of element e linearised about the assembly state at the next
    Newmark predictor (N): ``k (dl + cx0 dvn + cx1 dan) + c (dvn + c_v dan)``, dvn, dan
    the elongation rate and its rate ``(a_j - a_i).u`` (:func:`element_forces_assemble`'s
    ``predict`` part, written once for it and the refreshes below)."""
    return k_e * (dl + cx0 * dvn + cx1 * dan) + c_e * (dvn + c_v * dan)


@njit(cache=True, inline="always")
def _predicted_term(e, elements, k, c, l0, u, length, v, a, cx0, cx1, c_v):
    """(sp ux, sp uy) of element e at the stored direction and length (the assembly's)."""
    i = elements[e, 0]
    j = elements[e, 1]
    ux = u[e, 0]
    uy = u[e, 1]
    dvn = (v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy
    dan = (a[j, 0] - a[i, 0]) * ux + (a[j, 1] - a[i, 1]) * uy
    sp = predicted_tension(k[e], c[e], length[e] - l0[e], dvn, dan, cx0, cx1, c_v)
    return sp * ux, sp * uy


@njit(cache=True, boundscheck=False)
def predicted_forces(elements, k, c, l0, alive, u, length, v, a, c_x, c_v, g):
    """g (N, 2, overwritten) = :func:`element_forces_assemble`'s linearised force at the
    next predictor, from the stored ``u, length`` (E, 2), (E,) of the last assembly and the
    velocities v and accelerations a (N, 2) given here: the same terms in the same order,
    so with the assembly's a the same g. The reference of :func:`predicted_forces_local`
    (the HHT step redoes g after the broken elements' correction of a)."""
    g[:, :] = 0.0
    cx0 = c_x[0]
    cx1 = c_x[1]
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        i = elements[e, 0]
        j = elements[e, 1]
        gx, gy = _predicted_term(e, elements, k, c, l0, u, length, v, a, cx0, cx1, c_v)
        g[i, 0] += gx
        g[i, 1] += gy
        g[j, 0] -= gx
        g[j, 1] -= gy


@njit(cache=True, inline="always")
def mark_element_nodes(e, elements, mark, rbuf, nr):
    """Each node of element e not yet set in ``mark`` (N,) uint8: set there and appended to
    ``rbuf`` (N,) int64 at ``nr``. Returns the new count."""
    for s in range(2):
        nd = elements[e, s]
        if mark[nd] == 0:
            mark[nd] = 1
            rbuf[nr] = nd
            nr += 1
    return nr


@njit(cache=True, inline="always")
def _node_predicted_force(nd, ne_ptr, ne_idx, elements, k, c, l0, alive, u, length, v, a,
                          cx0, cx1, c_v, g):
    """g[nd] (N) rewritten from node nd's intact elements in ascending order (the node->
    element CSR ``ne_ptr``, ``ne_idx``): the scatter loop's sum at that node. Inlined, so
    it compiles with its caller's fastmath flags (the callers' bits differ by them)."""
    g[nd, 0] = 0.0
    g[nd, 1] = 0.0
    for pe in range(ne_ptr[nd], ne_ptr[nd + 1]):
        e = ne_idx[pe]
        if alive[e] == 0:
            continue
        gx, gy = _predicted_term(e, elements, k, c, l0, u, length, v, a, cx0, cx1, c_v)
        if elements[e, 0] == nd:
            g[nd, 0] += gx
            g[nd, 1] += gy
        else:
            g[nd, 0] -= gx
            g[nd, 1] -= gy


@njit(cache=True, boundscheck=False)
def predicted_forces_local(changed, n_changed, ne_ptr, ne_idx, elements, k, c, l0, alive,
                           u, length, v, a, c_x, c_v, g, mark, rbuf):
    """:func:`predicted_forces` redone only where it can differ: a changed only at the
    nodes ``changed[:n_changed]`` (int64; repeats allowed), so g is recomputed at every
    node of an element touching one of them, each from the node's elements in ascending
    order (the node->element CSR ``ne_ptr`` (N + 1,), ``ne_idx``; the scatter loop's sum
    order at that node), and kept elsewhere (the terms there did not change). With g the
    assembly's (or :func:`predicted_forces`') at the old a, the result is
    :func:`predicted_forces` at the new a, bit for bit. ``mark`` (N,) uint8 all zero (left
    so), ``rbuf`` (N,) int64 scratch. Returns the number of nodes recomputed."""
    cx0 = c_x[0]
    cx1 = c_x[1]
    nr = 0
    for q in range(n_changed):
        ic = changed[q]
        for pe in range(ne_ptr[ic], ne_ptr[ic + 1]):
            e = ne_idx[pe]
            nr = mark_element_nodes(e, elements, mark, rbuf, nr)
    for q in range(nr):
        nd = rbuf[q]
        mark[nd] = 0
        _node_predicted_force(nd, ne_ptr, ne_idx, elements, k, c, l0, alive, u, length, v, a,
                              cx0, cx1, c_v, g)
    return nr


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def reassemble_local(changed, n_changed, ne_ptr, ne_idx, x, v, elements, k, c, l0, alive,
                     u, length, diag, off, mass, a_k, a_c, geometric, a, c_x, c_v, g,
                     mark, rbuf):
    """:func:`element_forces_assemble`'s matrix and linearised-force parts redone where a
    change of x, v and a at the nodes ``changed[:n_changed]`` (int64; repeats and nodes
    that did not change allowed) can reach: every element touching one of them gets its
    direction ``u``, length, and off-diagonal block ``off`` at (x, v) by the assembly's own
    expressions, and every node of those elements its ``diag`` (``mass`` plus its intact
    elements' blocks, ascending, the scatter loop's sum order at that node) and its ``g``
    (as :func:`predicted_forces_local`, but with the assembly's fastmath); kept elsewhere.
    So the result is the assembly's at the new state, bit for bit, in these arrays (the
    forces ``f`` are not touched; no failure rule: ``alive`` is read only). ``geometric``
    as there (the one-solve HHT: False). ``mark`` (N,) uint8 all zero (left so), ``rbuf``
    (N,) int64 scratch. The HHT step's redo after a contact update moved and stopped caught
    nodes. Returns the number of nodes redone."""
    return reassemble_pass(changed, n_changed, ne_ptr, ne_idx, x, v, elements, k, c, l0,
                           alive, u, length, diag, off, _NO_SLOT_BASE, np.uint64(1), False,
                           mass, a_k, a_c, geometric, a, c_x, c_v, g, mark, rbuf)


@njit(inline="always")
def reassemble_pass(changed, n_changed, ne_ptr, ne_idx, x, v, elements, k, c, l0, alive,
                    u, length, diag, off, slot_base, ostride, slots, mass, a_k, a_c,
                    geometric, a, c_x, c_v, g, mark, rbuf):
    """The pass of :func:`reassemble_local`, written once for both matrix layouts: element
    e's block (xx, xy, yy) goes to ``off`` (flat) at ``3 e`` + 0, 1, 2 (the element order,
    ``slots`` False, the diagonal blocks ``diag`` (N, 3) redone here) or at
    ``slot_base[e]`` + 0, ``ostride`` (uint64), 2 ``ostride`` (``slots`` True: the
    lattice's stencil, :func:`icelattice.stencil_matrix.reassemble_local_slots`, which
    redoes the diagonal blocks at the nodes ``rbuf[:nr]``; ``diag`` not touched)."""
    cx0 = c_x[0]
    cx1 = c_x[1]
    xf = flat(x)
    vf = flat(v)
    of = flat(off)
    three = np.uint64(3)
    nr = 0
    for r in range(n_changed):
        ic = changed[r]
        for pe in range(ne_ptr[ic], ne_ptr[ic + 1]):
            e = ne_idx[pe]
            i, j, p, q = element_rows(elements, e)
            l, ux, uy, dl, dvn = bond(xf, vf, p, q, l0[e])
            u[e, 0] = ux
            u[e, 1] = uy
            length[e] = l
            oe = np.uint64(slot_base[e]) if slots else three * np.uint64(e)
            if alive[e] == 0:
                of[oe] = 0.0
                of[oe + ostride] = 0.0
                of[oe + ostride + ostride] = 0.0
            else:
                bxx, bxy, byy = matrix_block(k[e], c[e], a_k, a_c, geometric, l, ux, uy, dl)
                of[oe] = bxx
                of[oe + ostride] = bxy
                of[oe + ostride + ostride] = byy
            nr = mark_element_nodes(e, elements, mark, rbuf, nr)
    for r in range(nr):
        nd = rbuf[r]
        mark[nd] = 0
        if not slots:
            diag[nd, 0] = mass[nd]
            diag[nd, 1] = 0.0
            diag[nd, 2] = mass[nd]
            for pe in range(ne_ptr[nd], ne_ptr[nd + 1]):
                e = ne_idx[pe]
                if alive[e] != 0:
                    oe = three * np.uint64(e)
                    diag[nd, 0] += of[oe]
                    diag[nd, 1] += of[oe + np.uint64(1)]
                    diag[nd, 2] += of[oe + np.uint64(2)]
        _node_predicted_force(nd, ne_ptr, ne_idx, elements, k, c, l0, alive, u, length, v, a,
                              cx0, cx1, c_v, g)
    return nr


def node_elements(n_nodes, elements):
    """The node->element CSR (``ne_ptr`` (N + 1,), ``ne_idx`` (2E,), int64): the elements
    of node i, ascending, are ``ne_idx[ne_ptr[i]:ne_ptr[i + 1]]``."""
    e = np.arange(elements.shape[0], dtype=np.int64)
    nodes = np.concatenate([elements[:, 0], elements[:, 1]]).astype(np.int64)
    ids = np.concatenate([e, e])
    order = np.lexsort((ids, nodes))
    ne_ptr = np.zeros(n_nodes + 1, dtype=np.int64)
    np.cumsum(np.bincount(nodes, minlength=n_nodes), out=ne_ptr[1:])
    return ne_ptr, np.ascontiguousarray(ids[order])


def strain_energy(x, elements, k, l0, alive) -> float:
    """Strain energy of the intact elements at positions ``x`` (J); numpy, for checks."""
    d = x[elements[:, 1]] - x[elements[:, 0]]
    dl = np.hypot(d[:, 0], d[:, 1]) - l0
    return float(0.5 * np.sum((alive != 0) * k * dl * dl))
