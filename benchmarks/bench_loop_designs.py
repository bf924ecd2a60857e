"""Alternative designs of the hot element loops against the production kernels (stop 22).

On the paper's sheet (seed 1, the strained state of ``bench_kernels.strained_state``),
single core, each kernel repeated ``--calls`` times per sample, samples interleaved, min of
``--repeats``; printed as us per call and the ratio to the kernel it would replace. The
designs are in :mod:`_loop_designs` (what each computes is checked by
``tests/test_loop_designs.py``):

(a) the plain force loop (``bench_kernels.plain_forces``, the floor of issue 9's ratios):
    by first node with its force in registers, over flat (2N,) views, with AVX-512's
    reciprocal square-root estimate, and without its square root and division at all (a
    timing floor: how much of the loop the divider is);
(b) HHT's assembly (``forces.element_forces_assemble``) with one of its jobs left out at a
    time (the dashpot books, the linearised force g, the diagonal's scatter, the off-diagonal
    stores, the direction and length stores): what each costs inside the fused pass;
(c) CG's product (``assembly.matvec``) row by row, and the product and
    ``forces.element_forces`` over a list of the intact elements, at 0 % and 30 % (random
    and clustered) broken;
(d) ``forces.element_forces`` in two phases with its element phase vectorised by LLVM
    (``_loop_designs.element_pass_simd``: gathers, ``noalias``), the nodes' forces then by a
    scatter or by a gather over each node's element slots (scalar, or vectorised too); the
    number of vector gathers in each compiled kernel is printed (0: not vectorised). Each
    two-phase case is two calls from Python, the production kernel one (~0.3 us a call);
(e) with ``--in-loop``: the whole explicit loop (a copy of
    ``explicit_loop.run_steps`` compiled with ``_loop_designs.two_phase_element_forces`` for
    its element pass) against the production loop on the paper's run at ``--velocity``
    (0.1 m/s: the title run of issue 9, 26,065 steps), thread CPU per step, interleaved,
    min of ``--loop-repeats``; the summaries of both (the forces differ at round-off, so
    the breaks may).

Run:  python benchmarks/bench_loop_designs.py [--repeats 5] [--calls 200] [--in-loop]
"""
from __future__ import annotations

import argparse
import inspect
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

import _loop_designs as ld  # noqa: E402
from bench_kernels import plain_forces, strained_state  # noqa: E402
from icelattice import assembly, forces  # noqa: E402
from icelattice._numba import FASTMATH  # noqa: E402

#: (name, the statements of forces.element_forces_assemble left out)
ASSEMBLY_OMISSIONS = (
    ("without the diagonal's scatter",
     "        diag[i, 0] += bxx\n        diag[i, 1] += bxy\n        diag[i, 2] += byy\n"
     "        diag[j, 0] += bxx\n        diag[j, 1] += bxy\n        diag[j, 2] += byy\n"),
    ("without the off-diagonal stores",
     "        off[e, 0] = bxx\n        off[e, 1] = bxy\n        off[e, 2] = byy\n        diag"),
    ("without the direction and length stores",
     "        u[e, 0] = ux\n        u[e, 1] = uy\n        length[e] = l\n"),
)


def assembly_without(snippet: str):
    """forces.element_forces_assemble compiled from its own source with ``snippet`` left
    out (a RuntimeError if the production source no longer has it)."""
    src = inspect.getsource(forces.element_forces_assemble.py_func).split("\n", 1)[1]
    if snippet not in src:
        raise RuntimeError("bench_loop_designs: the assembly's source changed; update "
                           "ASSEMBLY_OMISSIONS")
    keep = "        diag" if snippet.endswith("diag") else ""
    ns = dict(vars(forces))
    exec(src.replace(snippet, keep), ns)
    return njit(fastmath=FASTMATH, boundscheck=False)(ns["element_forces_assemble"])


def per_call(fn, args, calls):
    """Thread CPU us per call of fn(*args), over ``calls`` calls."""
    t0 = time.thread_time()
    for _ in range(calls):
        fn(*args)
    return (time.thread_time() - t0) / calls * 1e6


def timed(cases: dict, repeats: int, calls: int) -> dict:
    """{name: min us per call} of {name: (fn, args)}, interleaved."""
    tasks = {name: (lambda fn=fn, args=args: per_call(fn, args, calls))
             for name, (fn, args) in cases.items()}
    return {name: min(v) for name, v in bu.interleave(tasks, repeats).items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--in-loop", action="store_true",
                    help="(e): the explicit loop with the two-phase element pass")
    ap.add_argument("--velocity", type=float, default=0.1, help="(e): ice velocity, m/s")
    ap.add_argument("--loop-repeats", type=int, default=3, help="(e): interleaved runs")
    args = ap.parse_args(argv)
    bu.header("bench_loop_designs: alternative element-loop designs (single core)")
    cfg, sheet = bu.paper_sheet()
    rng = np.random.default_rng(0)
    x, v = strained_state(sheet, rng)
    n, e = sheet.n_nodes, sheet.n_elements
    el, k, c, l0, dl = sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, sheet.dl_lim_m
    alive = np.ones(e, np.uint8)
    eptr = np.zeros(n + 1, np.int64)
    np.add.at(eptr, el[:, 0].astype(np.int64) + 1, 1)
    eptr = np.cumsum(eptr)
    print(f"\n{n} nodes, {e} elements; min of {args.repeats} interleaved samples of "
          f"{args.calls} calls, thread CPU")

    # (a) the plain loop
    plain_args = (x, v, el, k, c, l0, alive, np.zeros((n, 2)))
    cases = {"plain (bench_kernels.plain_forces)": (plain_forces, plain_args),
             "by first node, force in registers": (ld.forces_blocked,
                                                   (x, v, el, eptr, k, c, l0, alive,
                                                    np.zeros((n, 2)))),
             "flat (2N,) views, numpy error model": (ld.forces_flat,
                                                     (x, v, el, k, c, l0, alive,
                                                      np.zeros((n, 2)))),
             "no square root or division (floor)": (ld.forces_no_root,
                                                    (x, v, el, k, c, l0, alive,
                                                     np.zeros((n, 2))))}
    if ld.HAS_AVX512:
        cases["AVX-512 rsqrt14 + 2 Newton steps"] = (ld.forces_rsqrt14,
                                                     (x, v, el, k, c, l0, alive,
                                                      np.zeros((n, 2))))
    t = timed(cases, args.repeats, args.calls)
    base = t["plain (bench_kernels.plain_forces)"]
    print("\n(a) the plain force loop")
    print(bu.table([[name, f"{us:.2f}", f"{us / base:.3f}"] for name, us in t.items()],
                   ["design", "us/call", "x plain"]))

    # (b) the HHT assembly, one job left out at a time
    a = 1e-2 * rng.standard_normal((n, 2))
    cx = np.array([1e-3, 1e-7])

    def asm_args(predict=True, books=True):
        return (x, v, el, k, c, l0, dl, np.ones(e, np.uint8), np.zeros((n, 2)),
                np.zeros(e, np.uint8), np.zeros((e, 2)), np.zeros(e), np.zeros((n, 3)),
                np.zeros((e, 3)), sheet.mass_kg, 1e-3, 1e-4, False, a, cx, 1e-4,
                np.zeros((n, 2)), predict, np.zeros((e, 4)), books, 0.1, 0.6)

    full = forces.element_forces_assemble
    cases = {"full (element_forces_assemble)": (full, asm_args()),
             "without the dashpot books": (full, asm_args(books=False)),
             "without the linearised force g": (full, asm_args(predict=False)),
             "without books and g": (full, asm_args(False, False))}
    for name, snippet in ASSEMBLY_OMISSIONS:
        cases[name] = (assembly_without(snippet), asm_args())
    cases["plain force loop"] = (plain_forces, plain_args)
    t = timed(cases, args.repeats, args.calls)
    base = t["full (element_forces_assemble)"]
    print("\n(b) HHT's assembly, one job left out at a time")
    print(bu.table([[name, f"{us:.2f}", f"{us / base:.3f}", f"{base - us:.2f}"]
                    for name, us in t.items()],
                   ["variant", "us/call", "x full", "full - it, us"]))

    # (c) the product and the force pass over the intact elements only
    diag = np.abs(rng.standard_normal((n, 3))) + 10.0
    ptr, nbr, eidx = ld.row_lists(n, el)
    xs = sheet.positions_m[el[:, 0].astype(np.int64), 0]
    rows = []
    for label, broken in (("0 %", np.zeros(e, bool)),
                          ("30 % random", rng.random(e) < 0.3),
                          ("30 % clustered (largest x)", xs > np.quantile(xs, 0.7))):
        al = (~broken).astype(np.uint8)
        live = np.flatnonzero(al).astype(np.int64)
        off = rng.standard_normal((e, 3)) * 0.1
        off[broken] = 0.0
        big = dl * 1e6  # nothing breaks while timing
        cases = {"matvec": (assembly.matvec, (diag, off, el, x, np.zeros((n, 2)))),
                 "matvec by rows": (ld.matvec_rows, (diag, ptr, nbr, eidx, off, x,
                                                     np.zeros((n, 2)))),
                 "matvec, intact list": (ld.matvec_live, (diag, off, el, live, len(live), x,
                                                          np.zeros((n, 2)))),
                 "element_forces": (forces.element_forces,
                                    (x, v, el, k, c, l0, big, al.copy(), np.zeros((n, 2)),
                                     np.zeros(e, np.uint8))),
                 "element_forces, intact list": (ld.element_forces_live,
                                                 (x, v, el, live, len(live), k, c, l0, big,
                                                  al.copy(), np.zeros((n, 2)),
                                                  np.zeros(e, np.uint8)))}
        t = timed(cases, args.repeats, args.calls)
        rows.append([label, f"{t['matvec']:.2f}", f"{t['matvec by rows'] / t['matvec']:.3f}",
                     f"{t['matvec, intact list'] / t['matvec']:.3f}",
                     f"{t['element_forces']:.2f}",
                     f"{t['element_forces, intact list'] / t['element_forces']:.3f}"])
    print("\n(c) CG's product and the force pass: by rows, over the intact elements")
    print(bu.table(rows, ["broken", "matvec us", "by rows x", "intact list x",
                          "element_forces us", "intact list x"]))
    simd_designs(x, v, sheet, plain_args, args)
    if args.in_loop:
        in_loop(cfg, sheet, args)


def in_loop(cfg, sheet, args):
    """(e): the explicit loop with the two-phase element pass against production."""
    from icelattice.integrators import explicit_loop as el
    src = inspect.getsource(el.run_steps.py_func).split("\n", 1)[1]
    ns = dict(vars(el))
    ns["element_forces"] = ld.two_phase_element_forces(sheet.elements, sheet.n_nodes)
    exec(src, ns)
    variant = njit(ns["run_steps"])
    production = el.run_steps
    sc = bu.scene_for(cfg, sheet, args.velocity, integrator="explicit", contact=True)
    summaries = {}

    def task(name, steps):
        def run():
            el.run_steps = steps
            try:
                r, cpu = bu.run_simulation(sc, compiled=True)
            finally:
                el.run_steps = production
            summaries[name] = r.summary
            return cpu / r.summary["n_steps"]
        return run

    res = bu.interleave({"production loop": task("production loop", production),
                         "two-phase element pass": task("two-phase element pass", variant)},
                        args.loop_repeats)
    base = min(res["production loop"])
    print(f"\n(e) the explicit loop with the two-phase element pass, the paper's run at "
          f"{args.velocity} m/s (min of {args.loop_repeats} interleaved runs, thread CPU)")
    rows = []
    for name, s in summaries.items():
        us = min(res[name])
        rows.append([name, f"{1e6 * us:.1f}", f"{us / base:.3f}",
                     f"{s['peak_force_N'] / 1e6:.4f}", f"{s['time_of_peak_s']:.3f}",
                     s["n_broken"], f"{s['energy_residual_rel']:.2e}", s["status"]])
    print(bu.table(rows, ["loop", "us/step", "x production", "peak MN", "at s", "broken",
                          "residual", "status"]))


def simd_designs(x, v, sheet, plain_args, args):
    """(d): the element pass in two phases, the first vectorised."""
    n, e = sheet.n_nodes, sheet.n_elements
    el, k, c, l0 = sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m
    big = sheet.dl_lim_m * 1e6  # nothing breaks while timing
    fe_x, fe_y = np.zeros(e + 1), np.zeros(e + 1)
    alive = np.ones(e, np.uint8)
    f = np.zeros((n, 2))
    ff = f.reshape(2 * n)
    inc, sign = ld.node_incidence(n, el)
    p1 = (x, v, np.ascontiguousarray(el[:, 0]), np.ascontiguousarray(el[:, 1]), k, c, l0,
          big, alive, fe_x, fe_y)

    def two(phase2, p2):
        def run():
            ld.element_pass_simd(*p1)
            phase2(*p2)
        return run, ()

    cases = {"element_forces (production)": (forces.element_forces,
                                             (x, v, el, k, c, l0, big, alive.copy(),
                                              np.zeros((n, 2)), np.zeros(e, np.uint8))),
             "phase 1 alone (vectorised)": (ld.element_pass_simd, p1),
             "phase 1 + scatter by elements": two(ld.scatter_element_forces,
                                                  (el, alive, fe_x, fe_y, f)),
             "phase 1 + gather by nodes": two(ld.gather_node_forces, (inc, sign, fe_x, fe_y, ff)),
             "phase 1 + gather by nodes (vectorised)": two(ld.gather_node_forces_simd,
                                                           (inc, sign, fe_x, fe_y, ff)),
             "plain force loop": (plain_forces, plain_args)}
    for fn, a in ((ld.element_pass_simd, p1), (ld.scatter_element_forces, (el, alive, fe_x, fe_y, f)),
                  (ld.gather_node_forces, (inc, sign, fe_x, fe_y, ff)),
                  (ld.gather_node_forces_simd, (inc, sign, fe_x, fe_y, ff))):
        fn(*a)  # compile before the gathers are counted
    gathers = {"phase 1 alone (vectorised)": ld.vector_gathers(ld.element_pass_simd),
               "phase 1 + scatter by elements": ld.vector_gathers(ld.scatter_element_forces),
               "phase 1 + gather by nodes": ld.vector_gathers(ld.gather_node_forces),
               "phase 1 + gather by nodes (vectorised)":
                   ld.vector_gathers(ld.gather_node_forces_simd)}
    t = timed(cases, args.repeats, args.calls)
    base = t["element_forces (production)"]
    print(f"\n(d) the element pass in two phases, phase 1 vectorised (noalias option "
          f"{'on' if ld.HAS_NOALIAS else 'UNAVAILABLE: nothing vectorised'}); gathers: "
          "vector gather instructions in phase 2's kernel (phase 1's in its own row)")
    print(bu.table([[name, f"{us:.2f}", f"{us / base:.3f}", gathers.get(name, "")]
                    for name, us in t.items()],
                   ["design", "us/call", "x element_forces", "gathers"]))


if __name__ == "__main__":
    main()
