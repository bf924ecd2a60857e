"""The HHT solve's kernels one by one on the paper's sheet: where one CG iteration goes.

``linsolve.project`` (constraints: every 7th node NORMAL_FIXED, every 11th FULLY_FIXED),
``block_jacobi``, ``assembly.matvec``, ``precondition`` without pairs,
``forces.element_forces_assemble`` (exact forces, failure rule, matrix, linearised force at
the next predictor), ``predicted_forces`` (that linearised force alone), and ``pcg`` with tolerance 0 for 1 and for 21
iterations (one CG iteration = the difference / 20); the same for the stencil
(:mod:`icelattice.stencil_matrix`, :mod:`icelattice.stencil_pcg`, what the one-solve HHT
runs on a lattice sheet since 2026-12-18): the slot pass (``assemble_slots``), the stencil
product and ``pcg_stencil`` for 1 and 21 iterations. Thread CPU per call, min of 5 x 200
calls (20 / 50 for pcg), one process: compare trees by running it in each, ratios only.

Run:  python benchmarks/bench_cg_kernels.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402

from icelattice import assembly, forces, linsolve  # noqa: E402
from icelattice.assembly import SystemMatrix  # noqa: E402
from icelattice import stencil_pcg  # noqa: E402
from icelattice.stencil_assembly import assemble_slots  # noqa: E402
from icelattice.stencil_matrix import StencilPattern  # noqa: E402


def best_of(fn, reps: int, rounds: int = 5) -> float:
    """Thread CPU seconds per call of fn: min over ``rounds`` of ``reps`` calls."""
    fn()
    best = np.inf
    for _ in range(rounds):
        t0 = time.thread_time()
        for _ in range(reps):
            fn()
        best = min(best, (time.thread_time() - t0) / reps)
    return best


def main():
    bu.header("bench_cg_kernels: the HHT solve's kernels on the paper's sheet (single core)")
    cfg, sheet = bu.paper_sheet()
    sc = bu.scene_for(cfg, sheet, 0.5, integrator="hht")
    dt, al = sc.dt_s, sc.alpha
    beta, gamma = 0.25 * (1.0 + al) ** 2, 0.5 + al
    a_k, a_c = (1.0 - al) * beta * dt * dt, (1.0 - al) * gamma * dt
    c_x = np.array([dt, 0.5 * dt * dt * (1.0 - 2.0 * beta)])
    c_v = dt * (1.0 - gamma)
    n, e = sheet.n_nodes, sheet.n_elements
    rng = np.random.default_rng(0)
    x = sheet.positions_m + 1e-5 * sheet.spacing_m * rng.standard_normal((n, 2))
    v = 1e-2 * rng.standard_normal((n, 2))
    el, k, c, l0, dl = sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, sheet.dl_lim_m
    alive, bf, f = np.ones(e, np.uint8), np.zeros(e, np.uint8), np.zeros((n, 2))
    mat = SystemMatrix.for_sheet(n, el)
    u, length = np.zeros((e, 2)), np.zeros(e)
    acc, g = 1e-3 * rng.standard_normal((n, 2)), np.zeros((n, 2))
    asm_args = (x, v, el, k, c, l0, dl, alive, f, bf, u, length, mat.diag, mat.off,
                sheet.mass_kg, a_k, a_c, False, acc, c_x, c_v, g, True, np.zeros((e, 4)), True, 0.1, 0.6)
    forces.element_forces_assemble(*asm_args)
    ctype = np.zeros(n, np.int8)
    ctype[::7] = 1
    ctype[::11] = 2
    cnorm = np.column_stack([np.full(n, 0.6), np.full(n, 0.8)])
    y, yo, dinv = rng.standard_normal((n, 2)), np.zeros((n, 2)), np.zeros((n, 3))
    rhs = rng.standard_normal((n, 2))
    work = [np.zeros((n, 2)) for _ in range(5)]
    free = np.zeros(n, np.int8)

    def cg(iters):
        def fn():
            work[0][:] = 0.0
            it, _ = linsolve.pcg(mat.diag, mat.off, mat.elements, free, cnorm, rhs, work[0],
                                 0.0, iters, *work[1:], dinv)
            assert it == -1  # tolerance 0: all iterations done
        return fn

    rows = [
        ("linsolve.project", best_of(lambda: linsolve.project(y, ctype, cnorm), 200)),
        ("linsolve.block_jacobi",
         best_of(lambda: linsolve.block_jacobi(mat.diag, ctype, cnorm, dinv), 200)),
        ("assembly.matvec",
         best_of(lambda: assembly.matvec(mat.diag, mat.off, mat.elements, y, yo), 200)),
        ("linsolve.precondition (no pairs)",
         best_of(lambda: linsolve.precondition(dinv, linsolve._NO_PAIRS, linsolve._NO_BLOCKS,
                                               linsolve._NO_ORDER, 0, y, yo), 200)),
        ("forces.element_forces_assemble",
         best_of(lambda: forces.element_forces_assemble(*asm_args), 200)),
        ("forces.predicted_forces",
         best_of(lambda: forces.predicted_forces(el, k, c, l0, alive, u, length, v, acc, c_x,
                                                 c_v, g), 200)),
        ("pcg, 1 iteration", best_of(cg(1), 50)),
        ("pcg, 21 iterations", best_of(cg(21), 20)),
    ]
    rows.append(("one CG iteration ((21 - 1) / 20)", (rows[-1][1] - rows[-2][1]) / 20))
    pat = StencilPattern.for_sheet(n, el, k, c, l0, dl)
    pat.sync_weights(alive)
    slot_args = (x, v, acc, f, g, alive, bf, pat.dirs, pat.pad, pat.blk, pat.nod, pat.element,
                 pat.sf, pat.scr, sheet.mass_kg, a_k, a_c, c_x, c_v, True, True, 0.1, 0.6)
    assemble_slots(*slot_args)
    no_pairs = (linsolve._NO_PAIRS, linsolve._NO_BLOCKS, 0, linsolve._NO_ORDER, 0)

    def scg(iters):
        def fn():
            work[0][:] = 0.0
            it, _ = stencil_pcg.pcg_stencil(*pat.args(), *no_pairs, free, cnorm, rhs, work[0],
                                            0.0, iters)
            assert it == -1
        return fn

    srows = [
        ("stencil_assembly.assemble_slots",
         best_of(lambda: assemble_slots(*slot_args), 200)),
        ("stencil product (stencil_pcg._product)",
         best_of(lambda: stencil_pcg._product(pat.dirs, pat.pad, n, pat.blk, pat.nod, 0,
                                              pat.vec, 4, False), 200)),
        ("pcg_stencil, 1 iteration", best_of(scg(1), 50)),
        ("pcg_stencil, 21 iterations", best_of(scg(21), 20)),
    ]
    srows.append(("one stencil CG iteration ((21 - 1) / 20)",
                  (srows[-1][1] - srows[-2][1]) / 20))
    rows += srows
    print(f"\n{n} nodes, {e} elements; thread CPU per call, min of 5 rounds")
    print(bu.table([[lab, 1e6 * val] for lab, val in rows], ["kernel", "cpu us"]))


if __name__ == "__main__":
    main()
