"""Step cost against node count, from ~1,000 to 1,000,000 nodes (h = 1 m, contact on, cracks).

Sheets of the paper's aspect ratio (70 : 40) at h = 1 m, scaled to about
1e3, 3.3e3, 1e4, 3.3e4, 1e5, 3.3e5 and 1e6 nodes, built with
``sampling.sample_sheet``. Every scene has structure contact and crack lips
on, with cracks present from the start:

- 5 % of the elements (uniformly at random, fixed seed) get ``dl_lim = -1``,
  so they break in the first force evaluation (before the timed loop), which
  makes about a quarter of the nodes crack-lip candidates;
- ``loading.initial_motion = sheet``: the whole sheet drifts at v = 0.5 m/s
  into the wall, so every size has wall contact (and crushing at the face)
  from the first step; the pushed edge keeps v.

Measured per size: sheet build time (``sample_sheet``), resident-set growth
of the build (VmRSS delta) and the peak resident set of a run above the
pre-run level (VmHWM after a reset), both per node; set-up time; time per
step of the HHT integrator over a common window of the first
``--steps`` steps (all sizes, the fit) and, for the sizes up to
``--long-max-nodes``, over a longer window. The exponent p of
``time/step ~ N^p`` is a least-squares fit in log-log (goal: 1.0 - 1.1).
Repetitions are interleaved across sizes (round robin), medians reported.

Run:  python benchmarks/bench_scaling.py [--quick] [--repeats 7] [--max-nodes 1e6]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402

from icelattice import config, sampling  # noqa: E402
from icelattice.sheet import Sheet  # noqa: E402

TARGETS = (1e3, 3.3e3, 1e4, 3.3e4, 1e5, 3.3e5, 1e6)
PAPER_NODES = 3321  # 70 m x 40 m at h = 1


def sheet_config(target_nodes: float) -> dict:
    s = math.sqrt(target_nodes / PAPER_NODES)
    return config.resolve_config({}, [f"sheet.length_m={70.0 * s:.3f}",
                                      f"sheet.width_m={40.0 * s:.3f}",
                                      "loading.initial_motion=sheet",
                                      "solver.n_snapshots=0",
                                      "solver.record_every=10"])


def prebroken(sheet: Sheet, fraction: float, seed: int = 5) -> Sheet:
    """A copy of ``sheet`` whose elements in a random ``fraction`` break at once."""
    rng = np.random.default_rng(seed)
    dl = sheet.dl_lim_m.copy()
    pick = rng.random(sheet.n_elements) < fraction
    dl[pick] = -1.0  # |l - l0| > -1 always: broken in the first force evaluation
    return Sheet(positions_m=sheet.positions_m, mass_kg=sheet.mass_kg, role=sheet.role,
                 elements=sheet.elements, k_N_m=sheet.k_N_m, c_N_s_m=sheet.c_N_s_m,
                 l0_m=sheet.l0_m, dl_lim_m=dl, weak=sheet.weak, length_m=sheet.length_m,
                 width_m=sheet.width_m, spacing_m=sheet.spacing_m,
                 thickness_m=sheet.thickness_m, meta=dict(sheet.meta))


def memory_probe(target, steps, integrator, prebreak):
    """Run in a fresh process: memory of building one sheet and of one run, as JSON.

    Resident set (VmRSS / VmHWM, what the OS gives the process, allocator
    retention included) and tracemalloc (numpy's arrays; arrays allocated
    inside numba functions are not traced).
    """
    import gc
    import json
    import tracemalloc
    warm = prebroken(sampling.sample_sheet(sheet_config(1e3), 1), prebreak)
    bu.run_simulation(bu.scene_for(sheet_config(1e3), warm, 0.5, integrator=integrator),
                      n_steps=2)
    del warm
    gc.collect()
    rss0 = bu.proc_status_kb("VmRSS")
    tracemalloc.start()
    cfg = sheet_config(target)
    sheet = sampling.sample_sheet(cfg, 1)
    gc.collect()
    rss1 = bu.proc_status_kb("VmRSS")
    tm1 = tracemalloc.get_traced_memory()[0]
    sc = bu.scene_for(cfg, prebroken(sheet, prebreak), 0.5, integrator=integrator)
    tracemalloc.reset_peak()
    ok = bu.reset_peak_rss()
    r, _ = bu.run_simulation(sc, n_steps=steps)
    hwm = bu.proc_status_kb("VmHWM")
    tm_cur, tm_peak = tracemalloc.get_traced_memory()
    print(json.dumps(dict(n=sheet.n_nodes, rss_sheet=1024.0 * (rss1 - rss0),
                          rss_run=1024.0 * (hwm - rss1) if ok else float("nan"),
                          rss_peak=1024.0 * hwm, tm_sheet=float(tm1),
                          tm_run=float(tm_peak - tm1), n_steps=r.summary["n_steps"])))


def probe_memory(target, steps, integrator, prebreak):
    import json
    import subprocess
    cmd = [sys.executable, str(Path(__file__).resolve()), "--memory-probe", str(target),
           "--steps", str(steps), "--integrator", integrator, "--prebreak", str(prebreak)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def fit_exponent(n, t):
    """Least-squares slope and intercept of log t against log n."""
    if len(n) < 2:
        return float("nan"), float("nan")
    p, c = np.polyfit(np.log(np.asarray(n, float)), np.log(np.asarray(t, float)), 1)
    return float(p), float(c)


def _mem_total_gib() -> float:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    return int(line.split()[1]) / 2**20
    except OSError:
        pass
    return float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="sizes up to 1e5 nodes, 5-step window, no long window (about 1 min)")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--max-nodes", type=float, default=None, help="largest size (default 1e6)")
    ap.add_argument("--steps", type=int, default=None, help="common window (default 10)")
    ap.add_argument("--long-steps", type=int, default=200)
    ap.add_argument("--long-max-nodes", type=float, default=None,
                    help="sizes that also get the long window (default 3.3e4; 0 = none)")
    ap.add_argument("--integrator", default="hht")
    ap.add_argument("--prebreak", type=float, default=0.05)
    ap.add_argument("--memory-probe", type=float, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.memory_probe is not None:
        memory_probe(args.memory_probe, args.steps or 10, args.integrator, args.prebreak)
        return
    max_nodes = args.max_nodes or (1e5 if args.quick else 1e6)
    steps = args.steps or (5 if args.quick else 10)
    long_max = args.long_max_nodes if args.long_max_nodes is not None else (
        0 if args.quick else 3.3e4)
    targets = [t for t in TARGETS if t <= max_nodes * 1.0001]
    bu.header(f"bench_scaling: {args.integrator} step cost vs node count (h = 1 m, contact + "
              f"lips on, {100 * args.prebreak:g} % pre-broken, v = 0.5 m/s)")
    t_start = time.perf_counter()

    # ---- build the sheets (timed, memory) --------------------------------------------
    sizes = []
    for tgt in targets:
        cfg = sheet_config(tgt)
        n_build = 7 if tgt <= 1.1e5 else 3
        if args.quick:
            n_build = min(n_build, 3) if tgt > 3.4e4 else n_build
        times = []
        sheet = sampling.sample_sheet(cfg, 1)
        for _ in range(n_build):
            with bu.Stopwatch() as sw:
                sampling.sample_sheet(cfg, 1)
            times.append((sw.wall, sw.cpu))
        sheet = prebroken(sheet, args.prebreak)
        sc = bu.scene_for(cfg, sheet, 0.5, integrator=args.integrator, contact=True)
        sizes.append(dict(target=tgt, cfg=cfg, sheet=sheet, scene=sc, n=sheet.n_nodes,
                          e=sheet.n_elements, build_wall=bu.median(bu.col(times, 0)),
                          build_cpu=bu.median(bu.col(times, 1)), n_build=n_build))
        print(f"  built {sheet.n_nodes:>9,d} nodes {sheet.n_elements:>9,d} elements "
              f"({cfg['sheet']['length_m']:.0f} m x {cfg['sheet']['width_m']:.0f} m) in "
              f"{sizes[-1]['build_wall']:.3f} s", file=sys.stderr, flush=True)

    # ---- warm-up run of each size (numba caches, page faults) ----------------------------
    for z in sizes:
        r, _ = bu.run_simulation(z["scene"], n_steps=steps)
        z["warm"] = r.summary
        print(f"  warm-up {z['n']:>9,d} nodes: set-up {r.summary['setup_s']:.2f} s, "
              f"{1e3 * r.summary['time_per_step_s']:.2f} ms/step", file=sys.stderr, flush=True)

    # ---- timed runs, interleaved across sizes -----------------------------------------
    def task(z, n_steps, key):
        def run():
            r, cpu = bu.run_simulation(z["scene"], n_steps=n_steps)
            z.setdefault(key + "_summ", []).append(r.summary)
            return (r.summary["time_per_step_s"], cpu / r.summary["n_steps"],
                    r.summary["setup_s"])
        return run

    tasks = {f"short {z['n']}": task(z, steps, "short") for z in sizes}
    tasks.update({f"long {z['n']}": task(z, args.long_steps, "long") for z in sizes
                  if z["n"] <= long_max * 1.05})
    res = bu.interleave(tasks, args.repeats, warmup=0, verbose=True)
    for z in sizes:
        for key in ("short", "long"):
            name = f"{key} {z['n']}"
            if name in res:
                z[key + "_wall"] = bu.median(bu.col(res[name], 0))
                z[key + "_cpu"] = bu.median(bu.col(res[name], 1))
                z[key + "_spread"] = bu.spread(bu.col(res[name], 0))
                z["setup"] = bu.median(bu.col(res[name], 2))

    # ---- memory: one fresh process per size --------------------------------------------
    for z in sizes:
        z["mem"] = probe_memory(z["target"], steps, args.integrator, args.prebreak)
        print(f"  memory probe {z['n']:>9,d} nodes: peak {z['mem']['rss_peak'] / 2**20:.0f} MiB",
              file=sys.stderr, flush=True)

    # ---- where the time goes, per size (one instrumented run each) ----------------------
    for z in sizes:
        z["parts"], _ = bu.profile_run(z["scene"], steps)

    # ---- report ----------------------------------------------------------------------
    print(f"\ncommon window: first {steps} steps of each run; {args.repeats} interleaved runs "
          f"per size; 'x N' = (per-step cost / paper-size cost) / (N / paper N)")
    ref = min(sizes, key=lambda z: abs(z["n"] - PAPER_NODES))
    rows = []
    for z in sizes:
        s = z["short_summ"][-1]
        rows.append([f"{z['n']:,d}", f"{z['e']:,d}", z["build_wall"], z["setup"],
                     1e3 * z["short_wall"], 1e3 * z["short_cpu"],
                     1e9 * z["short_cpu"] / z["n"],
                     (z["short_cpu"] / ref["short_cpu"]) / (z["n"] / ref["n"]),
                     s["solver_iterations_per_step"], s["n_broken"], s["lip_list_builds"],
                     z["short_spread"]])
    print(bu.table(rows, ["nodes", "elements", "build s", "set-up s", "wall ms/step",
                          "cpu ms/step", "cpu ns/node/step", "x N (cpu)", "CG it/step",
                          "broken", "lip builds", "spread"]))
    ns = [z["n"] for z in sizes]
    lines = []
    for label, key in (("wall", "short_wall"), ("cpu", "short_cpu")):
        p_all, _ = fit_exponent(ns, [z[key] for z in sizes])
        big = [z for z in sizes if z["n"] >= 9000]
        p_big, _ = fit_exponent([z["n"] for z in big], [z[key] for z in big])
        lines.append(f"    time/step ~ N^p ({label}): p = {p_all:.3f} over all sizes, "
                     f"p = {p_big:.3f} over N >= 1e4 (goal 1.0 - 1.1)")
    pb_all, _ = fit_exponent(ns, [z["build_wall"] for z in sizes])
    print("\n".join(lines))
    print(f"    sheet build time ~ N^{pb_all:.3f}; build times are medians of 7 builds "
          f"(3 above 1.1e5 nodes)")

    print("\nmemory per node (fresh process per size; resident set = VmRSS/VmHWM deltas, "
          "tracemalloc = numpy arrays only):")
    rows = [[f"{z['n']:,d}", z["mem"]["rss_sheet"] / z["n"], z["mem"]["tm_sheet"] / z["n"],
             z["mem"]["rss_run"] / z["n"], z["mem"]["tm_run"] / z["n"],
             z["mem"]["rss_peak"] / 2**20] for z in sizes]
    print(bu.table(rows, ["nodes", "sheet RSS B/node", "sheet traced B/node",
                          "run peak RSS B/node", "run peak traced B/node",
                          "process peak MiB"]))
    big_mem = [z for z in sizes if z["n"] >= 9000]
    if big_mem:
        tot = [(z["mem"]["rss_sheet"] + z["mem"]["rss_run"]) / z["n"] for z in big_mem]
        print(f"    sheet + run: {min(tot):.0f} - {max(tot):.0f} B/node resident for N >= 1e4")

    print("\nwhere the time goes per size (one instrumented run each, exclusive cpu "
          "ns per node per step):")
    labels = []
    for z in sizes:
        for k in z["parts"]:
            if k not in labels and k != "step":
                labels.append(k)
    order = [p[3] for p in bu.PROFILE_POINTS] + ["simulate loop (own)"]
    labels.sort(key=lambda k: order.index(k) if k in order else len(order))
    rows = [[lab] + [1e9 * z["parts"].get(lab, 0.0) / z["n"] for z in sizes]
            for lab in labels + ["step"]]
    print(bu.table(rows, ["part"] + [f"{z['n']:,d}" for z in sizes]))

    longs = [z for z in sizes if "long_wall" in z]
    if longs:
        print(f"\nlong window: {args.long_steps} steps (sizes up to {long_max:g} nodes)")
        rows = [[f"{z['n']:,d}", 1e3 * z["long_wall"], 1e3 * z["long_cpu"],
                 1e9 * z["long_cpu"] / z["n"], z["long_summ"][-1]["n_broken"],
                 z["long_summ"][-1]["lip_list_builds"], z["long_spread"]] for z in longs]
        print(bu.table(rows, ["nodes", "wall ms/step", "cpu ms/step", "cpu ns/node/step",
                              "broken", "lip builds", "spread"]))
        p_l, _ = fit_exponent([z["n"] for z in longs], [z["long_cpu"] for z in longs])
        print(f"    time/step ~ N^{p_l:.3f} (cpu) over the long window")
    big = sizes[-1]
    print(f"\nlargest sheet: {big['n']:,d} nodes: build {big['build_wall']:.1f} s, set-up "
          f"{big['setup']:.1f} s, {steps} steps at {1e3 * big['short_wall']:.0f} ms/step, "
          f"process peak resident set {big['mem']['rss_peak'] / 2**30:.2f} GiB (of "
          f"{_mem_total_gib():.1f} GiB)")
    print(f"\nbench_scaling done in {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
