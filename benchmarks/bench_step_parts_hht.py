"""Where a compiled HHT step goes, block by block (the cycle counter inside numba).

:func:`timed_run_steps` builds, from the source of
:func:`icelattice.integrators.hht_loop.run_steps` itself (``inspect.getsource``), a copy
with the processor's cycle counter (``llvm.readcyclecounter``, rdtsc) read at the start of
each block of the step (the markers in :data:`MARKERS`: statements of the loop body) and
the cycles of each block summed over the steps; everything else is the production text, in
the production module's namespace, so the copy cannot drift from it. It is still checked:
the run's history and breaks must be the production loop's bits (printed).

Run on bench_scaling's scene (h = 1 m sheets of the paper's aspect ratio, 5 % of the
elements pre-broken, the sheet drifting into the wall at 0.5 m/s: contact, crushing and
crack lips from the first step) at a few sizes, and on the paper scene (seed 1, 0.5 m/s),
``--steps`` steps after a warm-up, ``--repeats`` runs (min per block): per block
ns/node/step and share, and the fraction of steps with a break.

Run:  python benchmarks/bench_step_parts_hht.py [--sizes 3.3e3,3.2e4,1e5] [--steps 20]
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
from numba import njit  # noqa: E402

from _cycles import compile_instrumented, cycles  # noqa: E402
from bench_scaling import prebroken, sheet_config  # noqa: E402
from icelattice import sampling  # noqa: E402
from icelattice.integrators import hht_loop as hl  # noqa: E402


#: (block name, the first statement of the block in the loop body, stripped)
MARKERS = (
    ("predictor pass (resets, predictors, F_n, friction applied)", "n_cand = ist[I_N_CAND]"),
    ("contact constraints, pushed nodes, structure friction", "if n_cand:"),
    ("lips at the predictors (upkeep, forces + blocks, pair order)", "n_lip = 0"),
    ("right-hand side + PCG", "# -- the right-hand side, the warm start, the solve"),
    ("Newmark correction (+ friction applied, lip friction)", "# the Newmark correction"),
    ("assembly: forces, failure, matrix, g (element_forces_assemble)", "t = fs[F_T] + dt"),
    ("break log (log_breaks)", "has_broken = False"),
    ("lips at the new state (upkeep, forces)", "# friction_state (all friction forces"),
    ("structure friction + applied into f", "fric_on = n_cand != 0 and mu_s > 0.0"),
    ("broken-element correction (a, projection, g)", "if has_broken:"),
    ("energy books (step_books)", "# -- energy books of the step"),
    ("end of step (contact update, candidates, stops, history)",
     "# -- structure contact, peak, stops, history row"),
)
N_BLOCKS = len(MARKERS)


def _timed_source():
    src = textwrap.dedent(inspect.getsource(hl.run_steps.py_func))
    lines = src.splitlines()
    out, seen, in_loop = [], set(), False
    for ln in lines:
        s = ln.strip()
        ind = len(ln) - len(ln.lstrip())
        if ln.startswith("def run_steps("):
            ln = ln.replace("def run_steps(", "def run_steps_timed(tsc, is_brk, ")
        if s.startswith("while step < stop_step:"):
            in_loop = True
        if in_loop and ind == 8:
            for b, (_, mark) in enumerate(MARKERS):
                if b not in seen and s.startswith(mark):
                    seen.add(b)
                    if b == 0:
                        out.append(" " * 8 + "_c0 = cycles()")
                    else:
                        out.append(" " * 8 + f"_c = cycles(); tsc[{b - 1}] += _c - _c0; _c0 = _c")
            if s.startswith("if code != REACHED:") and N_BLOCKS - 1 in seen:
                out.append(" " * 8 + f"_c = cycles(); tsc[{N_BLOCKS - 1}] += _c - _c0")
                out.append(" " * 8 + "is_brk[0] += 1 if has_broken else 0")
                out.append(" " * 8 + "is_brk[1] += 1")
        out.append(ln)
    missing = [MARKERS[b][1] for b in range(N_BLOCKS) if b not in seen]
    if missing:
        raise RuntimeError(f"bench_step_parts_hht: markers not found in run_steps: {missing}")
    return "\n".join(l for l in out if not l.startswith("@njit"))


def timed_run_steps():
    """The instrumented copy of hht_loop.run_steps (compiled here, not cached)."""
    return compile_instrumented(hl, _timed_source(), "run_steps_timed")


def run(scene, n_steps, timed=None, tsc=None, is_brk=None):
    """One run of n_steps (the compiled loop); with ``timed`` the instrumented copy in place
    of run_steps. Returns (result, wall s)."""
    orig = hl.run_steps
    if timed is not None:
        hl.run_steps = lambda *a: timed(tsc, is_brk, *a)
    try:
        t0 = time.perf_counter()
        r, _ = bu.run_simulation(scene, n_steps=n_steps)
        return r, time.perf_counter() - t0
    finally:
        hl.run_steps = orig


def same_bits(a, b):
    ha = a.history.select_dtypes("number").to_numpy()
    hb = b.history.select_dtypes("number").to_numpy()
    keep = [i for i, c in enumerate(a.history.select_dtypes("number").columns)
            if c not in ("runtime_s",)]
    return (np.array_equal(ha[:, keep], hb[:, keep], equal_nan=True)
            and a.breaks.equals(b.breaks))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="3.3e3,3.2e4,1e5")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--paper", action=argparse.BooleanOptionalAction, default=True)
    args = ap.parse_args(argv)
    bu.header("bench_step_parts_hht: the compiled HHT step block by block (cycle counter)")
    timed = timed_run_steps()
    scenes = []
    for tgt in [float(s) for s in args.sizes.split(",")]:
        cfg = sheet_config(tgt)
        sh = prebroken(sampling.sample_sheet(cfg, 1), 0.05)
        scenes.append((f"scaling {sh.n_nodes:,d}", sh.n_nodes,
                       lambda cfg=cfg, sh=sh: bu.scene_for(cfg, sh, 0.5, integrator="hht",
                                                           contact=True)))
    if args.paper:
        cfg, sh = bu.paper_sheet(1)
        scenes.append((f"paper {sh.n_nodes:,d}", sh.n_nodes,
                       lambda cfg=cfg, sh=sh: bu.scene_for(cfg, sh, 0.5, integrator="hht",
                                                           contact=True)))
    rows, checks = [], []
    for name, n, mk in scenes:
        ref, _ = run(mk(), args.steps)
        best = None
        for _ in range(args.repeats):
            tsc, is_brk = np.zeros(N_BLOCKS, dtype=np.int64), np.zeros(2, dtype=np.int64)
            r, wall = run(mk(), args.steps, timed, tsc, is_brk)
            best = tsc.copy() if best is None else np.minimum(best, tsc)
            brk = is_brk.copy()
        same = "the same bits" if same_bits(ref, r) else "DIFFER"
        checks.append(f"{name}: history and breaks {same} as the production loop's")
        # the counter's rate against perf_counter (rdtsc ticks at a constant rate)
        t0, k0 = time.perf_counter(), int(timed_cycles_now())
        time.sleep(0.2)
        hz = (int(timed_cycles_now()) - k0) / (time.perf_counter() - t0)
        steps = int(brk[1])
        per = best / steps / hz * 1e9 / n  # ns/node/step
        rows.append((name, n, steps, brk[0] / max(steps, 1), per))
        print(f"  {name}: {steps} steps, {int(brk[0])} with a break", file=sys.stderr,
              flush=True)
    print()
    for c in checks:
        print(c)
    print(f"\nns/node/step per block (min of {args.repeats} runs of {args.steps} steps; "
          f"cycle counter at its measured rate)")
    hdr = ["block"] + [r[0] for r in rows]
    table = []
    for b in range(N_BLOCKS):
        table.append([MARKERS[b][0]] + [f"{r[4][b]:.1f}" for r in rows])
    table.append(["whole step"] + [f"{r[4].sum():.1f}" for r in rows])
    table.append(["steps with a break"] + [f"{r[3]:.2f}" for r in rows])
    print(bu.table(table, hdr))


@njit
def _now():
    return cycles()


def timed_cycles_now():
    return _now()


if __name__ == "__main__":
    main()
