"""Where a compiled explicit step goes, block by block (the cycle counter inside numba).

:func:`timed_run_steps` builds, from the source of
:func:`icelattice.integrators.explicit_loop.run_steps` itself (``inspect.getsource``), a
copy with the processor's cycle counter (``llvm.readcyclecounter``, rdtsc: ~25 cycles a
read) read at the start of each block of the step (the markers in :data:`MARKERS`:
statements of the loop body, in their order; a marker inside a branch that a step does not
take leaves that step's cycles to the block before it) and the cycles of each block of
step s added to ``tsc[s, block]``; everything else is the production text, in the
production module's namespace, so the copy cannot drift from the loop it measures (as
``bench_step_parts_hht.py`` does for the HHT loop). It is still checked: the run's history
and breaks must be the production loop's bits (printed).

Run on the paper scene (seed 1, v = 0.5 m/s, structure contact and crack lips on),
``--repeats`` runs of ``--steps`` steps, interleaved with the production loop and the
plain fused element loop (``bench_kernels.plain_forces`` repeated inside numba); printed
per block: cycles a step and us a step (min over the runs; the cycle counter's rate is
taken against ``time.perf_counter`` over each run), its share of the step, and the whole
step and the plain loop (thread-CPU us, min) for the ratio.

Then the element pass and the cache: the loop's element pass
(``element_slots.element_forces_slots``) alone on the benchmark state,
repeated with :data:`STREAM_KB` kB of a buffer streamed (read and written) between calls,
minus the streaming alone, against its block inside the loop; and the bytes of the arrays
the loop is given (what a step may touch), beside the core's L2 (read from the OS). Until
2026-12-17 the block cost 1.2-1.3x the pass alone, which this table once put down to the
cache; it was the register spills of the pass inlined into the loop (the (N, 2) arrays'
strides), gone with the flat views of :mod:`icelattice.forces`: the block now costs what the
pass costs alone, hot cache. The row "again, right after" says so each run: a second copy of
the loop calls the pass a second time on the same inputs right after the first (into scratch
copies of ``alive``, ``f`` and the break flags, outside the step's blocks), which finds its
data in the cache, so the difference between the two calls inside the loop is what the cache
costs the pass there.

Run:  python benchmarks/bench_step_parts.py [--steps 300] [--repeats 5]
"""
from __future__ import annotations

import argparse
import inspect
import sys
import textwrap
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402

from _cycles import compile_instrumented  # noqa: E402
from numba import njit  # noqa: E402

from bench_kernels import repeat_plain, strained_state  # noqa: E402
from icelattice.element_slots import ElementSlots, element_forces_slots, sync_weights  # noqa: E402
from icelattice.integrators import explicit_loop as el  # noqa: E402

#: kB streamed between two element passes in the cache rows (0: the pass alone, hot cache)
STREAM_KB = (0, 512, 1024, 1536, 2048)


@njit(cache=True)
def _stream(buf):
    """Read and write every value of ``buf`` (1-D float64) once."""
    for i in range(buf.size):
        buf[i] = buf[i] * 0.999 + 1e-9
    return buf[0]


@njit(cache=True)
def repeat_pass_streamed(n, with_pass, buf, x, v, dirs, slot_el, k_s, c_s, l0_s, lim_s, w_s,
                         f0, f1, dl_s, alive, f, bf):
    """``n`` times: the loop's element pass (``element_slots.element_forces_slots``; if
    ``with_pass``), then ``buf`` streamed."""
    s = 0.0
    for _ in range(n):
        if with_pass:
            s += element_forces_slots(x, v, dirs, slot_el, k_s, c_s, l0_s, lim_s, w_s, f0, f1,
                                      dl_s, alive, f, bf)[0]
        s += _stream(buf)
    return s


#: (block name, the first statement of the block in the loop body, stripped), in the order
#: of the step; the whole step is its own column of ``tsc`` (index N_BLOCKS)
MARKERS = (
    ("kick/drift pass (dense)", "n_cand = ist[I_N_CAND]"),
    ("constraint-type and friction-book resets (their rows)", "reset_constraint_types(ctype, ctype_base, ct_prev, ct_n)"),
    ("contact constraints, pushed nodes, structure friction", "ct_n = 0"),
    ("element pass (element_slots.element_forces_slots)", "if n_slot_dirs:"),
    ("break log, lip candidates, broken force (log_breaks)", "strain = se"),
    ("lip-list upkeep (maintain_lips)", "if lips_on:"),
    ("lip forces (lips.lip_forces)", "pot, ldp, lfp, nact = cl.lip_forces("),
    ("rest of the force, friction rows (their rows)", "fs[F_STRAIN] = strain"),
    ("friction applied, energy books (their rows)",
     "# -- the energy books of the step (kernels.step_books"),
    ("closing half-kick, x_old = x, moved rows (dense)", "# -- the closing half-kick"),
    ("closing half-kick at constrained and broken rows", "# ... redone at the constrained"),
    ("end of step (candidates, contact update, impact/peak books, kinetic energy, stops, "
     "history row)", "# -- structure contact, peak, stops, history row"),
)
BLOCKS = tuple(m[0] for m in MARKERS)
N_BLOCKS = len(MARKERS)
_END = "if code != REACHED:"


def _timed_source():
    """The source of ``run_steps_timed(tsc, ...)``: run_steps with the counter reads."""
    src = textwrap.dedent(inspect.getsource(el.run_steps.py_func))
    out, seen, in_loop, done = [], [], False, False
    for ln in src.splitlines():
        s = ln.strip()
        pad = ln[:len(ln) - len(ln.lstrip())]
        if ln.startswith("def run_steps("):
            ln = ln.replace("def run_steps(", "def run_steps_timed(tsc, ")
        if s.startswith("while step < stop_step:"):
            in_loop = True
        elif in_loop and not done:
            b = len(seen)
            if b < N_BLOCKS and s.startswith(MARKERS[b][1]):
                seen.append(b)
                if b == 0:
                    out.append(pad + "_c0 = cycles(); _cs = _c0")
                else:
                    out.append(pad + f"_c = cycles(); tsc[step, {b - 1}] += _c - _c0; _c0 = _c")
            elif s.startswith(_END) and len(seen) == N_BLOCKS:
                out.append(pad + f"_c = cycles(); tsc[step, {N_BLOCKS - 1}] += _c - _c0; "
                           f"tsc[step, {N_BLOCKS}] += _c - _cs")
                done = True
        out.append(ln)
    if not done:
        missing = [m for _, m in MARKERS[len(seen):]] + [_END]
        raise RuntimeError("bench_step_parts: markers not found (in this order) in "
                           f"explicit_loop.run_steps: {missing}")
    return "\n".join(ln for ln in out if not ln.startswith("@njit"))


_AGAIN_AT = "strain = se"


def _again_source():
    """The source of ``run_steps_again(tsc, alive2, w2, f2, bf2, ...)``:
    :func:`_timed_source`'s copy with the element pass called once more right after the
    first, on the same x and v_{n+1/2}, into ``alive2`` and ``w2`` (copies of ``alive`` and
    the slots' weights taken before the first call), ``f2``, ``bf2``; its cycles in
    ``tsc[step, N_BLOCKS + 1]`` and left out of the step's blocks."""
    out, n_copy, n_again = [], 0, 0
    for ln in _timed_source().splitlines():
        s = ln.strip()
        pad = ln[:len(ln) - len(ln.lstrip())]
        if ln.startswith("def run_steps_timed(tsc, "):
            ln = ln.replace("def run_steps_timed(tsc, ",
                            "def run_steps_again(tsc, alive2, w2, f2, bf2, ")
        elif s.startswith(MARKERS[3][1]):
            out.append(pad + "_b0 = cycles()")
            out.append(pad + "alive2[:] = alive")
            out.append(pad + "w2[:] = slot_w")
            out.append(pad + "_b1 = cycles(); _c0 += _b1 - _b0; _cs += _b1 - _b0")
            n_copy += 1
        elif s.startswith(_AGAIN_AT):
            out.append(pad + "_a0 = cycles()")
            out.append(pad + "element_forces_slots(x, vh, slot_dirs, slot_el, slot_k, slot_c, "
                       "slot_l0, slot_lim, w2, slot_f0, slot_f1, slot_dl, alive2, f2, bf2)")
            out.append(pad + f"_a1 = cycles(); tsc[step, {N_BLOCKS + 1}] += _a1 - _a0; "
                       "_c0 += _a1 - _a0; _cs += _a1 - _a0")
            n_again += 1
        out.append(ln)
    if (n_copy, n_again) != (1, 1):
        raise RuntimeError("bench_step_parts: the element pass or its next statement "
                           f"({MARKERS[3][1]!r}, {_AGAIN_AT!r}) not found once in run_steps")
    return "\n".join(out)


def _l2_size() -> str:
    """The first core's L2 size as the OS gives it (``/sys``), or ``unknown``."""
    try:
        return Path("/sys/devices/system/cpu/cpu0/cache/index2/size").read_text().strip()
    except OSError:
        return "unknown"


def timed_run_steps():
    """The instrumented copy of explicit_loop.run_steps (compiled here, not cached)."""
    return compile_instrumented(el, _timed_source(), "run_steps_timed")


def again_run_steps():
    """The copy with the element pass called twice a step (:func:`_again_source`)."""
    return compile_instrumented(el, _again_source(), "run_steps_again")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300)
    args = ap.parse_args(argv)
    bu.header("bench_step_parts: the compiled explicit step block by block (paper scene, "
              "0.5 m/s, single core)")
    cfg, sheet = bu.paper_sheet()
    sc = bu.scene_for(cfg, sheet, 0.5, integrator="explicit", contact=True)
    prod = el.run_steps
    run_steps_timed = timed_run_steps()
    run_steps_again = again_run_steps()
    tsc = np.zeros((args.steps + 1, N_BLOCKS + 2), dtype=np.int64)
    slots = ElementSlots.for_sheet(sheet.n_nodes, sheet.elements, sheet.k_N_m, sheet.c_N_s_m,
                                   sheet.l0_m, sheet.dl_lim_m)
    scratch = (np.ones(sheet.n_elements, np.uint8), np.zeros_like(slots.w),
               np.zeros((sheet.n_nodes, 2)), np.zeros(sheet.n_elements, np.uint8))
    clock = {}

    def timed(*a):
        w0 = time.perf_counter()
        c0 = int(tsc[:, N_BLOCKS].sum())
        r = run_steps_timed(tsc, *a)
        clock["wall"] += time.perf_counter() - w0
        clock["cyc"] += int(tsc[:, N_BLOCKS].sum()) - c0
        return r

    def again(*a):
        return run_steps_again(tsc, *scratch, *a)

    results = {}

    def loop_task(which):
        def task():
            tsc[:] = 0
            clock["wall"] = clock["cyc"] = 0.0
            el.run_steps = {"timed": timed, "again": again}.get(which, prod)
            try:
                r, cpu = bu.run_simulation(sc, n_steps=args.steps, compiled=True)
            finally:
                el.run_steps = prod
            ns = r.summary["n_steps"]
            results[which] = r
            if which == "timed":
                per = tsc.astype(float)
                return cpu / ns, per, clock["cyc"] / clock["wall"] / 1e9
            if which == "again":
                return tsc[:, [3, N_BLOCKS + 1]].astype(float)
            return cpu / ns
        return task

    rng = np.random.default_rng(0)
    n, e = sheet.n_nodes, sheet.n_elements
    x, v = strained_state(sheet, rng)
    alive = np.ones(e, np.uint8)
    f = np.zeros((n, 2))
    inner = 400

    def plain():
        with bu.Stopwatch() as sw:
            repeat_plain(inner, x, v, sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m,
                         alive, f)
        return sw.cpu / inner

    bf = np.zeros(e, np.uint8)
    f_pass = np.zeros((n, 2))

    def streamed(kb, with_pass):
        buf = np.ones(max(1, kb * 1024 // 8))
        sync_weights(alive, slots.element, slots.w)
        el_args = (x, v, slots.dirs, slots.element, slots.k, slots.c, slots.l0, slots.dl_lim,
                   slots.w, slots.f0, slots.f1, slots.dl, alive, f_pass, bf)

        def task():
            with bu.Stopwatch() as sw:
                repeat_pass_streamed(inner // 2, with_pass, buf, *el_args)
            return sw.cpu / (inner // 2)
        return task

    given = {}
    prod_steps = el.run_steps

    def spy(*a):  # the bytes of the arrays the loop is given, once
        if not given:
            given["bytes"] = sum(v.nbytes for v in a if isinstance(v, np.ndarray))
        return prod_steps(*a)

    tasks = {"plain": plain, "production": loop_task("production"), "timed": loop_task("timed"),
             "again": loop_task("again")}
    for kb in STREAM_KB:
        tasks[f"pass + {kb} kB"] = streamed(kb, True)
        tasks[f"{kb} kB"] = streamed(kb, False)
    el.run_steps = spy
    try:
        bu.run_simulation(sc, n_steps=2, compiled=True)
    finally:
        el.run_steps = prod_steps
    res = bu.interleave(tasks, args.repeats)
    assert alive.all(), "the benchmark state must not break elements"
    ra, rb = results["production"], results["timed"]
    same = (ra.history.equals(rb.history) and ra.breaks.equals(rb.breaks))
    plain_min = min(res["plain"])
    prod_min = min(res["production"])
    timed_min = min(r[0] for r in res["timed"])
    # per step and block the minimum over the runs (the runs do the same work step by
    # step: a step the scheduler interrupted in one run is taken from another), summed
    per = np.min(np.array([r[1] for r in res["timed"]]), axis=0)
    ns = ra.summary["n_steps"]
    blocks = per[:, :N_BLOCKS].sum(axis=0) / ns
    whole = per[:, N_BLOCKS].sum() / ns
    ghz = float(np.median([r[2] for r in res["timed"]]))
    total = float(np.sum(blocks))
    s = ra.summary
    print(f"\n{n} nodes, {e} elements; {args.steps} steps at v = 0.5 m/s, dt = {sc.dt_s:.3e} s;"
          f" {args.repeats} interleaved runs; {s['n_broken']} broken, "
          f"{s['lip_list_builds']} lip-list builds; "
          f"{ra.breaks['step'].nunique() if len(ra.breaks) else 0} steps with a break")
    print(f"the timed copy against the production loop: history and breaks "
          f"{'the same bits' if same else 'DIFFER (the copy drifted: update it)'}")
    print(f"cpu us/step (min): plain {1e6 * plain_min:.1f}, production loop "
          f"{1e6 * prod_min:.1f} ({prod_min / plain_min:.2f}x plain), timed copy "
          f"{1e6 * timed_min:.1f} ({timed_min / plain_min:.2f}x plain); cycle counter "
          f"{ghz:.3f} GHz (against perf_counter)")
    rows = [[lab, blocks[q], blocks[q] / ghz / 1e3, f"{100 * blocks[q] / total:.1f} %"]
            for q, lab in enumerate(BLOCKS)]
    rows.append(["sum of the blocks", total, total / ghz / 1e3, "100 %"])
    rows.append(["whole steps (per-step minima)", whole, whole / ghz / 1e3, ""])
    print(bu.table(rows, ["block (per step: min over runs)", "cycles/step", "us/step", "share"]))
    q = BLOCKS.index("element pass (element_slots.element_forces_slots)")
    rows = [[f"alone, {kb} kB streamed between calls" if kb else "alone, hot cache",
             1e6 * (min(res[f"pass + {kb} kB"]) - min(res[f"{kb} kB"])), 1e6 * min(res[f"{kb} kB"])]
            for kb in STREAM_KB]
    rows.append(["inside the loop (its block above)", blocks[q] / ghz / 1e3, ""])
    two = np.min(np.array(res["again"]), axis=0).sum(axis=0) / ns / ghz / 1e3
    rows.append(["inside the loop, called twice a step: the first call", two[0], ""])
    rows.append(["inside the loop, called twice a step: again, right after", two[1], ""])
    print(f"\nthe element pass and the cache: the arrays the loop is given hold "
          f"{given['bytes'] / 1024:.0f} kB; this core's L2: {_l2_size()}")
    print(bu.table(rows, ["element pass (benchmark state)", "us/call (min)",
                          "streaming alone, us"]))


if __name__ == "__main__":
    main()
