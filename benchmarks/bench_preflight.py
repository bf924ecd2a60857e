"""The pre-flight's CPU-time model (``icelattice.preflight``) against measured runs.

The model: CPU time per step = ``US_PER_STEP`` (fixed) + ``NS_PER_NODE_STEP`` x nodes x
(nodes / N_REF_NODES)^(p - 1). This script measures what the constants stand for, with
the code as it is, and prints them beside the constants in use:

- the fixed cost per step: ``simulate`` of the default physics on a 6 m x 4 m (36-node)
  and a 20 m x 12 m (~300-node) sheet at 0.5 m/s, a straight line through the two per-step
  costs extrapolated to zero nodes;
- the cost per node: the calibration run of the constants, the paper's run at 0.1 m/s on
  the paper sheet (seed 1, 3,321 nodes, 26,065 steps at T_crit/10; ``--end-time`` shortens
  it), minus the fixed cost, over the nodes;
- estimate / measured of the pre-flight for each run.

CPU time of the stepping loop (``_benchutil.run_simulation``, thread CPU time), min over
``--repeats`` interleaved rounds after a warm-up round; the machine is shared, so only the
minima and ratios mean anything.

Run:  python benchmarks/bench_preflight.py [--repeats 3] [--end-time S] [--integrators hht explicit]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets the thread counts before numpy)


def _task(cfg, sheet, velocity, integrator, end_time):
    from icelattice.scene import build_scene
    from icelattice.config import resolve_config

    over = [f"solver.integrator={integrator}"]
    if end_time is not None:
        over.append(f"loading.end_time_s={end_time}")
    c = resolve_config(cfg, over)
    scene = build_scene(c, sheet, velocity)

    def run():
        res, cpu = bu.run_simulation(scene)
        return cpu / max(res.summary["n_steps"], 1), res.summary["n_steps"]

    return c, run


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--end-time", type=float, default=None,
                    help="end time of the paper run, s (default: the paper's, 0.1 m/s to 2.5 m)")
    ap.add_argument("--integrators", nargs="+", default=["hht", "explicit"])
    args = ap.parse_args(argv)

    from icelattice import config, preflight, sampling

    bu.header("pre-flight CPU model: fixed and per-node cost per step, measured")
    base = config.defaults()
    small = {}
    for name, (length, width) in {"36 nodes": (6.0, 4.0), "~300 nodes": (20.0, 12.0)}.items():
        c = config.resolve_config(base, [f"sheet.length_m={length}", f"sheet.width_m={width}",
                                         "loading.end_time_s=1.0"])
        small[name] = (c, sampling.sample_sheet(c, 1))
    paper_cfg, paper_sheet = bu.paper_sheet(1)
    tasks, meta, meta_sheets = {}, {}, {}
    for integ in args.integrators:
        for name, (c, sh) in small.items():
            cc, tasks[f"{integ} {name}"] = _task(c, sh, 0.5, integ, None)
            meta[f"{integ} {name}"] = (integ, sh.n_nodes, cc, 0.5)
            meta_sheets[f"{integ} {name}"] = sh
        cc, tasks[f"{integ} paper 0.1 m/s"] = _task(paper_cfg, paper_sheet, 0.1, integ,
                                                    args.end_time)
        meta[f"{integ} paper 0.1 m/s"] = (integ, paper_sheet.n_nodes, cc, 0.1)
        meta_sheets[f"{integ} paper 0.1 m/s"] = paper_sheet
    out = bu.interleave(tasks, args.repeats, verbose=True)
    rows = []
    per = {}
    for name, vals in out.items():
        integ, n, cc, v = meta[name]
        us = 1e6 * min(bu.col(vals, 0))
        steps = vals[0][1]
        est = preflight.estimate_run(cc, v, meta_sheets[name])
        est_us = 1e6 * (est.cpu_time_s - preflight.STARTUP_S) / max(est.n_steps, 1)
        per[name] = (n, us)
        rows.append([name, n, steps, us, est_us, est_us / us])
    print(bu.table(rows, ["run", "nodes", "steps", "cpu us/step (min)",
                          "pre-flight us/step", "estimate / measured"]))
    print()
    p = preflight.SCALING_EXPONENT
    rows = []
    for integ in args.integrators:
        (n1, t1), (n2, t2) = per[f"{integ} 36 nodes"], per[f"{integ} ~300 nodes"]
        slope = (t2 - t1) / (n2 - n1)
        c0 = max(t1 - slope * n1, 0.0)
        n, t = per[f"{integ} paper 0.1 m/s"]
        ns = 1e3 * (t - c0) / n
        rows.append([integ, c0, preflight.US_PER_STEP[integ], ns,
                     preflight.NS_PER_NODE_STEP[integ]])
    print(bu.table(rows, ["integrator", "fixed us/step (measured)", "in use",
                          "ns per node-step (measured, paper run)", "in use"]))
    print(f"\n(N_REF_NODES = {preflight.N_REF_NODES}, p = {p}; the per-node cost is taken at "
          "the reference size, where the scaling factor is 1)")


if __name__ == "__main__":
    main()
