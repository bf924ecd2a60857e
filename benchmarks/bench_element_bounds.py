"""What bounds an element pass: the plain loop and the HHT's passes taken apart (one core).

Issue 9's targets are ratios to the plain fused element loop (``bench_kernels.plain_forces``).
This benchmark times, on the paper's sheet and in one process, variants of that loop and of
the production element passes, each with one ingredient removed or moved, so that what is
left of each pass can be read as a difference of minima:

- ``plain``; ``plain, no scatter`` (the forces summed into two scalars: its gathers and
  arithmetic); ``plain, i-side in registers`` (the node i of a run of elements, which the
  sheet's element order sorts by i, accumulated in registers and written once);
- the divider: ``sqrt + 1/l pass, scalar`` (numba's default error model: a zero test before
  each division, so LLVM does not vectorise) and ``..., vectorised`` (``error_model="numpy"``);
  ``plain in three passes`` (gather d^2; the vectorised sqrt and 1/l; the forces from the
  stored l, 1/l, dx, dy) and its last pass alone;
- ``element_forces`` (the explicit pass: failure rule, energy sums) and a copy without the
  strain-energy and damping-power sums;
- ``element_forces_assemble`` (the HHT pass, as the one-solve step calls it) and copies
  without the dashpot books, without the linearised force g, without the diagonal blocks;
- the CG product's element part (``assembly.sub_couplings``) and its gathers and
  multiply-adds alone (no stores);
- the plain loop and the CG product over **direction-major slots**
  (:class:`icelattice.element_slots.ElementSlots`: the triangular lattice's elements
  (i, i + d) take three offsets d; per direction, contiguous arrays over the nodes i), which
  LLVM vectorises, sqrt and division included; the product with its vectors in components
  (x0, x1), and what copying the element-order blocks into the slots costs (the route for
  the HHT step; the explicit pass over the slots is ``element_slots.element_forces_slots``,
  timed in ``bench_loop.py``).

The variants that must give the same bits as the loop they come from are checked, and the
others' largest difference from it printed (another summation order: rounding).
Thread CPU, each task repeated ``--inner`` times inside numba per sample, interleaved, min of
``--repeats``; ratios to ``plain`` in the same run (the machine is shared and noisy).

Run:  python benchmarks/bench_element_bounds.py [--repeats 7] [--inner 300]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from bench_kernels import plain_forces, strained_state  # noqa: E402
from icelattice._numba import FASTMATH  # noqa: E402
from icelattice.assembly import sub_couplings  # noqa: E402
from icelattice.element_slots import ElementSlots, sync_weights  # noqa: E402
from icelattice.forces import (bond, bond_breaks, bond_tension, dashpot_step_work,  # noqa: E402
                               element_forces, element_forces_assemble, element_rows, flat,
                               matrix_block, predicted_tension)


# -- the plain loop taken apart ------------------------------------------------------------

@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def plain_no_scatter(x, v, elements, k, c, l0, alive, f):
    """plain_forces with the nodal forces summed into f[0] (no scatter)."""
    a0 = 0.0
    a1 = 0.0
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        i = np.uint64(elements[e, 0])
        j = np.uint64(elements[e, 1])
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        l = np.sqrt(dx * dx + dy * dy)
        inv = 1.0 / l
        ux = dx * inv
        uy = dy * inv
        s = k[e] * (l - l0[e]) + c[e] * ((v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy)
        a0 += s * ux
        a1 += s * uy
    f[0, 0] = a0
    f[0, 1] = a1


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def plain_i_registers(x, v, elements, k, c, l0, alive, f):
    """plain_forces with node i's share of a run of elements (same i) kept in registers."""
    f[:, :] = 0.0
    ui = np.uint64(elements[0, 0])
    a0 = 0.0
    a1 = 0.0
    for e in range(elements.shape[0]):
        i = np.uint64(elements[e, 0])
        if i != ui:
            f[ui, 0] += a0
            f[ui, 1] += a1
            a0 = 0.0
            a1 = 0.0
            ui = i
        if alive[e] == 0:
            continue
        j = np.uint64(elements[e, 1])
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        l = np.sqrt(dx * dx + dy * dy)
        inv = 1.0 / l
        ux = dx * inv
        uy = dy * inv
        s = k[e] * (l - l0[e]) + c[e] * ((v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy)
        a0 += s * ux
        a1 += s * uy
        f[j, 0] -= s * ux
        f[j, 1] -= s * uy
    f[ui, 0] += a0
    f[ui, 1] += a1


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def sqrt_inv_scalar(w_l, w_inv):
    """l = sqrt(d^2), 1/l over (E,) arrays (numba's default error model: not vectorised)."""
    for e in range(w_l.shape[0]):
        l = np.sqrt(w_l[e])
        w_l[e] = l
        w_inv[e] = 1.0 / l


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def sqrt_inv_vector(w_l, w_inv):
    """sqrt_inv_scalar with no zero test before the division: LLVM vectorises it."""
    for e in range(w_l.shape[0]):
        l = np.sqrt(w_l[e])
        w_l[e] = l
        w_inv[e] = 1.0 / l


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def gather_d2(x, elements, w_l, w_dx, w_dy):
    for e in range(elements.shape[0]):
        i = np.uint64(elements[e, 0])
        j = np.uint64(elements[e, 1])
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        w_dx[e] = dx
        w_dy[e] = dy
        w_l[e] = dx * dx + dy * dy


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def forces_from_lengths(v, elements, k, c, l0, alive, f, w_l, w_inv, w_dx, w_dy):
    """plain_forces' force and scatter from stored l, 1/l, dx, dy (no divider)."""
    f[:, :] = 0.0
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        i = np.uint64(elements[e, 0])
        j = np.uint64(elements[e, 1])
        inv = w_inv[e]
        ux = w_dx[e] * inv
        uy = w_dy[e] * inv
        s = k[e] * (w_l[e] - l0[e]) + c[e] * ((v[j, 0] - v[i, 0]) * ux
                                              + (v[j, 1] - v[i, 1]) * uy)
        f[i, 0] += s * ux
        f[i, 1] += s * uy
        f[j, 0] -= s * ux
        f[j, 1] -= s * uy


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def plain_three_passes(x, v, elements, k, c, l0, alive, f, w_l, w_inv, w_dx, w_dy):
    gather_d2(x, elements, w_l, w_dx, w_dy)
    sqrt_inv_vector(w_l, w_inv)
    forces_from_lengths(v, elements, k, c, l0, alive, f, w_l, w_inv, w_dx, w_dy)


# -- the production passes with one ingredient removed -------------------------------------

@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def element_forces_no_energies(x, v, elements, k, c, l0, dl_lim, alive, f, break_flags):
    """forces.element_forces without the strain-energy and damping-power sums."""
    xf = flat(x)
    vf = flat(v)
    ff = flat(f)
    ff[:] = 0.0
    one = np.uint64(1)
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
        ff[p] += s * ux
        ff[p + one] += s * uy
        ff[q] -= s * ux
        ff[q + one] -= s * uy
    return 0.0, 0.0, fe, nb


def assemble_without(books_on, predict_on, diag_on):
    """A copy of forces.element_forces_assemble (geometric off) with the dashpot books,
    the linearised force g or the diagonal blocks left out (closure constants: numba
    compiles the branches out)."""
    @njit(fastmath=FASTMATH, boundscheck=False)
    def kernel(x, v, elements, k, c, l0, dl_lim, alive, f, break_flags, u, length, diag, off,
               mass, a_k, a_c, a, c_x, c_v, g, bstart, b_alpha, b_gamma):
        xf, vf, ff, af, gf = flat(x), flat(v), flat(f), flat(a), flat(g)
        df, of, uf, bf = flat(diag), flat(off), flat(u), flat(bstart)
        one = np.uint64(1)
        two = np.uint64(2)
        three = np.uint64(3)
        for i in range(mass.shape[0]):
            p = 2 * i
            ff[p] = 0.0
            ff[p + 1] = 0.0
            if predict_on:
                gf[p] = 0.0
                gf[p + 1] = 0.0
            if diag_on:
                r = 3 * i
                df[r] = mass[i]
                df[r + 1] = 0.0
                df[r + 2] = mass[i]
        se = 0.0
        dp = 0.0
        dw = 0.0
        for e in range(elements.shape[0]):
            i, j, p, q = element_rows(elements, e)
            l, ux, uy, dl, dvn = bond(xf, vf, p, q, l0[e])
            uf[2 * e] = ux
            uf[2 * e + 1] = uy
            length[e] = l
            oe = 3 * e
            if books_on:
                dvt = (1.0 - b_alpha) * dvn + b_alpha * bf[oe + 1]
                if alive[e] != 0:
                    dw += dashpot_step_work(c[e], bf[oe], bf[oe + 2], l, dvt, b_gamma)
                bf[oe] = l
                bf[oe + 1] = dvn
                bf[oe + 2] = dvt
            if alive[e] != 0 and bond_breaks(dl, dl_lim[e]):
                alive[e] = 0
                break_flags[e] = 1
            if alive[e] == 0:
                of[oe] = 0.0
                of[oe + 1] = 0.0
                of[oe + 2] = 0.0
                continue
            s, kd, cd = bond_tension(k[e], c[e], dl, dvn)
            se += kd * dl
            dp += cd * dvn
            ff[p] += s * ux
            ff[p + one] += s * uy
            ff[q] -= s * ux
            ff[q + one] -= s * uy
            if predict_on:
                dan = (af[q] - af[p]) * ux + (af[q + one] - af[p + one]) * uy
                sp = predicted_tension(k[e], c[e], dl, dvn, dan, c_x[0], c_x[1], c_v)
                gf[p] += sp * ux
                gf[p + one] += sp * uy
                gf[q] -= sp * ux
                gf[q + one] -= sp * uy
            bxx, bxy, byy = matrix_block(k[e], c[e], a_k, a_c, False, l, ux, uy, dl)
            of[oe] = bxx
            of[oe + 1] = bxy
            of[oe + 2] = byy
            if diag_on:
                ri = three * i
                rj = three * j
                df[ri] += bxx
                df[ri + one] += bxy
                df[ri + two] += byy
                df[rj] += bxx
                df[rj + one] += bxy
                df[rj + two] += byy
        return 0.5 * se, dp, dw
    return kernel


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def product_gathers(off, elements, x, y):
    """assembly.sub_couplings' loads and multiply-adds, summed into y[0], y[1] (no stores)."""
    xf = flat(x)
    of = flat(off)
    one = np.uint64(1)
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    for e in range(elements.shape[0]):
        i, j, p, q = element_rows(elements, e)
        r = 3 * e
        bxx = of[r]
        bxy = of[r + 1]
        byy = of[r + 2]
        s0 += bxx * xf[q] + bxy * xf[q + one]
        s1 += bxy * xf[q] + byy * xf[q + one]
        s2 += bxx * xf[p] + bxy * xf[p + one]
        s3 += bxy * xf[p] + byy * xf[p + one]
    y[0, 0] = s0
    y[0, 1] = s1
    y[1, 0] = s2
    y[1, 1] = s3


# -- the route: direction-major slots, vectorised --------------------------------------------

@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def direction_major_forces(x, v, dirs, k_s, c_s, l0_s, w_s, f0_s, f1_s, f):
    """plain_forces over direction-major slots: per direction d, one loop over the slots i
    (element (i, i + d), weight w = 1 intact, 0 empty or broken) computes the force and adds
    it at node i, a second one subtracts it at node i + d (a separate loop: with d = 1 the
    two would depend on each other across iterations). Contiguous slot arrays, unsigned
    indices and no zero test before the division (``error_model="numpy"``) let LLVM
    vectorise both loops, sqrt and division included. Another summation order than
    plain_forces: the same forces to rounding."""
    xf = flat(x)
    vf = flat(v)
    ff = flat(f)
    ff[:] = 0.0
    n = np.uint64(x.shape[0])
    one = np.uint64(1)
    two = np.uint64(2)
    for t in range(dirs.shape[0]):
        ud = np.uint64(dirs[t])
        k_d, c_d, l0_d, w_d = k_s[t], c_s[t], l0_s[t], w_s[t]
        for i in range(n - ud):
            p = two * i
            q = two * (i + ud)
            dx = xf[q] - xf[p]
            dy = xf[q + one] - xf[p + one]
            l = np.sqrt(dx * dx + dy * dy)
            inv = 1.0 / l
            ux = dx * inv
            uy = dy * inv
            dvn = (vf[q] - vf[p]) * ux + (vf[q + one] - vf[p + one]) * uy
            s = w_d[i] * (k_d[i] * (l - l0_d[i]) + c_d[i] * dvn)
            fx = s * ux
            fy = s * uy
            f0_s[i] = fx
            f1_s[i] = fy
            ff[p] += fx
            ff[p + one] += fy
        for i in range(n - ud):
            q = two * (i + ud)
            ff[q] -= f0_s[i]
            ff[q + one] -= f1_s[i]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def direction_major_product(dirs, bxx_s, bxy_s, byy_s, x0, x1, y0, y1):
    """sub_couplings over direction-major slots (blocks (T, N) each, zero in the empty
    slots) with the vectors in components (x0, x1, y0, y1: (N,) each), two loops a
    direction as in direction_major_forces."""
    n = np.uint64(x0.shape[0])
    for t in range(dirs.shape[0]):
        ud = np.uint64(dirs[t])
        bx, bm, by = bxx_s[t], bxy_s[t], byy_s[t]
        for i in range(n - ud):
            j = i + ud
            y0[i] -= bx[i] * x0[j] + bm[i] * x1[j]
            y1[i] -= bm[i] * x0[j] + by[i] * x1[j]
        for i in range(n - ud):
            j = i + ud
            y0[j] -= bx[i] * x0[i] + bm[i] * x1[i]
            y1[j] -= bm[i] * x0[i] + by[i] * x1[i]


@njit(cache=True, boundscheck=False)
def fill_slots(off, slot_of, bxx_s, bxy_s, byy_s):
    """The element-order blocks off (E, 3) copied into their slots (what a solve would pay
    each step if the assembly kept writing off in element order); ``slot_of`` (E,) uint64,
    the flat slot t N + i."""
    of = flat(off)
    bx, bm, by = flat(bxx_s), flat(bxy_s), flat(byy_s)
    three = np.uint64(3)
    for e in range(off.shape[0]):
        s = slot_of[e]
        r = three * np.uint64(e)
        bx[s] = of[r]
        bm[s] = of[r + np.uint64(1)]
        by[s] = of[r + np.uint64(2)]


def repeated(kernel):
    """kernel(*args) n times inside numba: no dispatch cost in the timings."""
    @njit
    def run(n, *args):
        for _ in range(n):
            kernel(*args)
    return run


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--inner", type=int, default=300)
    args = ap.parse_args()
    bu.header("bench_element_bounds: what bounds an element pass (paper sheet, single core)")
    cfg, sheet = bu.paper_sheet()
    rng = np.random.default_rng(0)
    n, ne = sheet.n_nodes, sheet.n_elements
    x, v = strained_state(sheet, rng)
    el, k, c, l0, dl = sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, sheet.dl_lim_m
    alive = np.ones(ne, np.uint8)
    flags = np.zeros(ne, np.uint8)
    fbuf = {name: np.zeros((n, 2)) for name in ("plain", "acc", "three", "last", "sink", "dm")}
    w_l, w_inv, w_dx, w_dy = (np.zeros(ne) for _ in range(4))
    gather_d2(x, el, w_l, w_dx, w_dy)
    s_l, s_inv = w_l.copy(), np.zeros(ne)  # the sqrt passes' own (they work in place)
    # the HHT pass at bench_loop's coefficients (alpha 0.1 and that run's dt)
    dt, al = 9.592e-04, 0.1
    beta, gamma = 0.25 * (1.0 + al) ** 2, 0.5 + al
    a_k, a_c = (1.0 - al) * beta * dt * dt, (1.0 - al) * gamma * dt
    c_x = np.array([dt, 0.5 * dt * dt * (1.0 - 2.0 * beta)])
    c_v = dt * (1.0 - gamma)
    acc, g = 1e-3 * rng.standard_normal((n, 2)), np.zeros((n, 2))
    u, length = np.zeros((ne, 2)), np.zeros(ne)
    diag, off, bstart = np.zeros((n, 3)), np.zeros((ne, 3)), np.zeros((ne, 4))
    hht_args = (x, v, el, k, c, l0, dl, alive, fbuf["sink"], flags, u, length, diag, off,
                sheet.mass_kg, a_k, a_c, acc, c_x, c_v, g, bstart, al, gamma)
    prod_args = (x, v, el, k, c, l0, dl, alive, fbuf["sink"], flags, u, length, diag, off,
                 sheet.mass_kg, a_k, a_c, False, acc, c_x, c_v, g, True, bstart, True, al,
                 gamma)
    el32 = np.ascontiguousarray(el, dtype=np.int32)
    y = np.zeros((n, 2))
    off[:] = rng.standard_normal((ne, 3))  # any blocks: the product's cost does not see them
    # the production layout (icelattice.element_slots): the triangular lattice's three offsets
    slots = ElementSlots.for_sheet(n, el, k, c, l0, dl)
    sync_weights(alive, slots.element, slots.w)
    dirs, k_s, c_s, l0_s, w_s = slots.dirs, slots.k, slots.c, slots.l0, slots.w
    has = slots.element >= 0
    t_of, i_of = np.nonzero(has)
    slot_of = np.zeros(ne, dtype=np.uint64)
    slot_of[slots.element[has]] = (t_of * n + i_of).astype(np.uint64)
    bxx_s, bxy_s, byy_s = (np.where(has, off[np.maximum(slots.element, 0), q], 0.0)
                           for q in range(3))
    f0_s, f1_s = np.zeros(n), np.zeros(n)
    x0, x1, y0, y1 = x[:, 0].copy(), x[:, 1].copy(), np.zeros(n), np.zeros(n)
    plain_args = (x, v, el, k, c, l0, alive)
    tasks = {
        "plain": (plain_forces, plain_args + (fbuf["plain"],)),
        "plain, no scatter": (plain_no_scatter, plain_args + (fbuf["sink"],)),
        "plain, i-side in registers": (plain_i_registers, plain_args + (fbuf["acc"],)),
        "sqrt + 1/l pass, scalar": (sqrt_inv_scalar, (s_l, s_inv)),
        "sqrt + 1/l pass, vectorised": (sqrt_inv_vector, (s_l, s_inv)),
        "plain in three passes": (plain_three_passes,
                                  plain_args + (fbuf["three"], w_l, w_inv, w_dx, w_dy)),
        "  its last pass alone (no divider)": (forces_from_lengths,
                                               (v, el, k, c, l0, alive, fbuf["last"], w_l,
                                                w_inv, w_dx, w_dy)),
        "plain over direction-major slots (vectorised)": (
            direction_major_forces, (x, v, dirs, k_s, c_s, l0_s, w_s, f0_s, f1_s, fbuf["dm"])),
        "element_forces (explicit)": (element_forces,
                                      (x, v, el, k, c, l0, dl, alive, fbuf["sink"], flags)),
        "  without the energy sums": (element_forces_no_energies,
                                      (x, v, el, k, c, l0, dl, alive, fbuf["sink"], flags)),
        "element_forces_assemble (HHT)": (element_forces_assemble, prod_args),
        "  without the dashpot books": (assemble_without(False, True, True), hht_args),
        "  without g": (assemble_without(True, False, True), hht_args),
        "  without the diagonal blocks": (assemble_without(True, True, False), hht_args),
        "CG product, element part (sub_couplings)": (sub_couplings, (off, el32, x, y)),
        "  its loads and multiply-adds alone": (product_gathers, (off, el32, x, y)),
        "  over direction-major slots, vectors in components": (
            direction_major_product, (dirs, bxx_s, bxy_s, byy_s, x0, x1, y0, y1)),
        "  copying off into the slots": (fill_slots, (off, slot_of, bxx_s, bxy_s, byy_s)),
    }
    runs = {name: repeated(kern) for name, (kern, _) in tasks.items()}
    for name, (_, targs) in tasks.items():  # compile, and the three-pass state for the last
        runs[name](1, *targs)
    assert alive.all(), "the benchmark state must not break elements"
    same = {"three passes": np.array_equal(fbuf["three"], fbuf["plain"]),
            "last pass alone": np.array_equal(fbuf["last"], fbuf["plain"])}
    scale = np.abs(fbuf["plain"]).max()
    other_order = {
        "i-side in registers": np.abs(fbuf["acc"] - fbuf["plain"]).max() / scale,
        "direction-major forces": np.abs(fbuf["dm"] - fbuf["plain"]).max() / scale}
    y[:] = 0.0
    y0[:] = 0.0
    y1[:] = 0.0
    sub_couplings(off, el32, x, y)
    direction_major_product(dirs, bxx_s, bxy_s, byy_s, x0, x1, y0, y1)
    other_order["direction-major product"] = (
        np.abs(np.stack([y0, y1], axis=1) - y).max() / np.abs(y).max())
    inner = args.inner

    def timed(name):
        def task():
            with bu.Stopwatch() as sw:
                runs[name](inner, *tasks[name][1])
            return sw.cpu / inner
        return task

    res = bu.interleave({name: timed(name) for name in tasks}, args.repeats)
    mn = {name: min(vals) for name, vals in res.items()}
    print(f"\n{n} nodes, {ne} elements; {inner} calls a sample inside numba, {args.repeats} "
          f"interleaved samples (thread CPU, min)")
    rows = [[name, 1e6 * mn[name], mn[name] / mn["plain"], bu.spread(res[name])]
            for name in tasks]
    print(bu.table(rows, ["pass (cpu us a call)", "min", "/ plain", "spread"]))
    print("same bits as plain: " + ", ".join(f"{kk} {vv}" for kk, vv in same.items()))
    print("another summation order, largest difference / largest value: "
          + ", ".join(f"{kk} {vv:.1e}" for kk, vv in other_order.items()))
    cyc = 1e6 * mn["plain"] / ne
    print(f"plain: {cyc * 1e3:.2f} ns an element; the scalar sqrt + 1/l alone "
          f"{mn['sqrt + 1/l pass, scalar'] / mn['plain']:.2f} of it, vectorised "
          f"{mn['sqrt + 1/l pass, vectorised'] / mn['plain']:.2f}; without the divider the "
          f"force pass alone {mn['  its last pass alone (no divider)'] / mn['plain']:.2f}")
    base = mn["element_forces_assemble (HHT)"]
    for name in ("  without the dashpot books", "  without g", "  without the diagonal blocks"):
        print(f"HHT pass: {name.strip()[8:]} costs {1e6 * (base - mn[name]):.1f} us a call "
              f"({(base - mn[name]) / mn['plain']:.2f} x plain)")


if __name__ == "__main__":
    main()
