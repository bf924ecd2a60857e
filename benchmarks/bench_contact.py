"""Cost of structure contact + crack lips on the paper scene.

The paper's sheet (70 m x 40 m, h = 1 m) pushed at v = 0.5 m/s against the
rigid wall, run for 1.5 s (1,564 steps at dt = T_crit/10: cracks from the
first steps at the pushed edge, wall contact from about 0.58 s, crushing at
the face), with ``scene.contact_enabled = scene.lips_enabled = True`` against
both off, interleaved. Reported per integrator: time per step (wall and
thread CPU), the on/off ratio (target: contact adds <= 30 %), the crack-lip
Verlet-list rebuild count (and what triggered the rebuilds), and where the
contact time goes (instrumented runs).

Note that "off" is a different run, not the same run minus the contact work:
without the wall the face is never crushed (fewer breaks, different CG
iteration counts). The instrumented attribution (time spent inside the
contact and lip code of the "on" run) is the like-for-like figure.

Run:  python benchmarks/bench_contact.py [--quick] [--repeats 7] [--integrators hht,explicit]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)



CONTACT_PARTS = ("lip forces + skin check", "lip list rebuild", "lip candidates update",
                 "structure contact")


def instrumented(scene, n_steps):
    """One profiled run (see ``_benchutil.profile_run``) plus crack-lip rebuild counts by
    trigger: new breaks (the list is marked dirty) or the skin (a candidate moved more
    than half the skin)."""
    cnt = {"rebuild_breaks": 0, "rebuild_skin": 0, "lip_calls": 0}

    def on_call(attr, obj):
        if attr == "forces" and type(obj).__name__ == "LipContacts":  # not Bonds.forces
            cnt["lip_calls"] += 1
        elif attr == "_rebuild":
            cnt["rebuild_breaks" if obj._dirty else "rebuild_skin"] += 1

    parts, r = bu.profile_run(scene, n_steps, on_call=on_call)
    out = dict(parts)
    out.update(cnt)
    out["summary"] = r.summary
    out["max_lip_contacts"] = int(r.history["n_lip_contacts"].max())
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="0.5 s of simulated time, 7 repeats")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--end-time", type=float, default=None,
                    help="simulated time, s (default 1.5, --quick 0.8)")
    ap.add_argument("--integrators", default="hht,explicit")
    args = ap.parse_args(argv)
    end_time = args.end_time or (0.8 if args.quick else 1.5)
    integrators = [s.strip() for s in args.integrators.split(",") if s.strip()]
    bu.header("bench_contact: structure contact + crack lips, on vs off (paper scene, v = 0.5)")
    cfg, sheet = bu.paper_sheet()
    scenes = {(ig, on): bu.scene_for(cfg, sheet, 0.5, integrator=ig, contact=on)
              for ig in integrators for on in (True, False)}
    dt = scenes[(integrators[0], True)].dt_s
    n_steps = int(math.ceil(end_time / dt - 1e-9))
    print(f"sheet {sheet.n_nodes} nodes, {sheet.n_elements} elements; {n_steps} steps of "
          f"dt = {dt:.4e} s (T_crit/10) to t = {n_steps * dt:.3f} s; {args.repeats} interleaved "
          f"runs per case", flush=True)
    summaries = {kk: [] for kk in scenes}

    def task(key):
        def run():
            r, cpu = bu.run_simulation(scenes[key], n_steps=n_steps)
            summaries[key].append(r.summary)
            return r.summary["time_per_step_s"], cpu / r.summary["n_steps"]
        return run

    t0 = time.perf_counter()
    res = bu.interleave({kk: task(kk) for kk in scenes}, args.repeats)
    wall = {kk: bu.median(bu.col(vv, 0)) for kk, vv in res.items()}
    cpu = {kk: bu.median(bu.col(vv, 1)) for kk, vv in res.items()}

    rows = []
    for ig in integrators:
        for on in (True, False):
            s = summaries[(ig, on)][-1]
            rows.append([f"{ig}, contact+lips {'on' if on else 'off'}", 1e6 * wall[(ig, on)],
                         1e6 * cpu[(ig, on)], wall[(ig, on)] / wall[(ig, False)],
                         cpu[(ig, on)] / cpu[(ig, False)], s["n_broken"], s["lip_list_builds"],
                         s["peak_force_N"] / 1e6, s["solver_iterations_per_step"],
                         bu.spread(bu.col(res[(ig, on)], 0))])
    print()
    print(bu.table(rows, ["run", "wall us/step", "cpu us/step", "x off (wall)", "x off (cpu)",
                          "broken", "lip builds", "peak MN", "CG it/step", "spread"]))
    for ig in integrators:
        r_w = wall[(ig, True)] / wall[(ig, False)] - 1.0
        r_c = cpu[(ig, True)] / cpu[(ig, False)] - 1.0
        print(f"    {ig}: contact + lips add {100 * r_w:+.0f} % (wall), {100 * r_c:+.0f} % (cpu) "
              f"per step -> target <= 30 %: {'met' if max(r_w, r_c) <= 0.30 else 'NOT met'}")

    print("\nwhere the time of the 'on' runs goes (instrumented, exclusive cpu us/step, "
          "median of 3):")
    prof = {ig: [instrumented(scenes[(ig, True)], n_steps) for _ in range(3)]
            for ig in integrators}
    print(bu.breakdown_table({ig: [{k: v for k, v in r.items() if isinstance(v, float)}
                                   for r in runs] for ig, runs in prof.items()}))
    rows = []
    for ig, runs in prof.items():
        def m(key):
            return bu.median([r.get(key, 0.0) for r in runs])
        contact = sum(m(k) for k in CONTACT_PARTS)
        step = m("step")
        last = runs[-1]
        rows.append([ig, 1e6 * step, 1e6 * contact, 100 * contact / (step - contact),
                     last["rebuild_breaks"], last["rebuild_skin"], last["lip_calls"],
                     last["max_lip_contacts"], last["summary"]["n_broken"]])
    print()
    print(bu.table(rows, ["integrator", "step us", "contact+lips us", "adds % (same run)",
                          "rebuilds: new breaks", "rebuilds: skin", "lip force calls",
                          "max lip contacts", "broken"]))
    print("    'adds % (same run)' = contact and lip code / the rest of the same 'on' run: what "
          "the contact code costs, like for like.")
    print(f"\nbench_contact done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
