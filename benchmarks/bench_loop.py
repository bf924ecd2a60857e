"""The compiled explicit and HHT time loops against the plain fused element loop, and what is left.

On the paper's sheet (70 m x 40 m, h = 1 m, seed 1), single core, interleaved, after a
discarded warm-up round:

- ``plain``: the plain fused numba loop over the same elements (forces only, no failure
  rule, no energy terms; ``bench_kernels.plain_forces``, unsigned node indices as the
  element kernels take them), repeated inside numba: the floor; ``plain signed``: the same
  loop with signed indices (``plain_forces_signed``), the floor of the ratios printed before
  2026-12-16 20:15, for continuity;
- ``elements``: the explicit loop's element pass (failure rule + energy terms),
  ``element_slots.element_forces_slots`` over the sheet's direction-major slots, repeated
  inside numba; ``elements, element order``: ``forces.element_forces``, the pass the loop
  ran until 2026-12-17 20:00 (the same forces to rounding), for continuity;
- ``verlet floor``: the least an explicit step of this model does (:func:`repeat_verlet_floor`:
  kick and drift, the slot element pass, closing half-kick, kinetic energy; no contact, lips,
  constraints, books), inside numba: the whole step against it says what contact, lips and
  books cost above the unavoidable, and 1.5 x plain - floor what a 1.5x target leaves them;
- ``compiled on`` / ``compiled no lips`` / ``compiled off``: ``simulate`` of the paper scene
  at v = 0.5 m/s with the compiled loop, structure contact and crack lips on; contact on and
  lips off; both off (CPU time of the stepping loop per step, ``_benchutil.run_simulation``);
- ``python on``: the same run as ``compiled on`` through the Python loop (``compiled=False``).

Printed: CPU us/step (min and median over the repetitions), the whole step over the
plain loop, and the breakdown of the compiled step by difference: element pass
(``elements``), the rest of the Verlet step and the books (``compiled off`` - ``elements``),
structure contact (``compiled no lips`` - ``compiled off``) and crack lips (``compiled on`` -
``compiled no lips``). The differences are of minima taken in the same run.

HHT (``--hht``, the default; ``--no-hht`` skips it): ``hht compiled on`` / ``hht compiled
no lips`` / ``hht compiled off`` and ``hht python on``, the same runs with integrator hht
(the compiled loop of :mod:`icelattice.integrators.hht_loop`, and the Python loop);
``assemble``: ``stencil_assembly.assemble_slots`` (the exact forces, the failure rule,
the matrix into the lattice's stencil, the linearised force at the next predictor and the
dashpot books, over the lattice's slots, as the one-solve loop calls it since 2026-12-18)
repeated inside numba;
``cg 1`` / ``cg 21``: ``stencil_pcg.pcg_stencil`` on that matrix (no lips) with tolerance 0
for 1 and 21 iterations (an iteration is the difference / 20, the set-up ``cg 1`` minus
one iteration). Printed as well: CG iterations per step of each HHT run and the breakdown
of the compiled HHT step: element pass + assembly (``assemble``), CG (the set-up plus the
iterations per step of ``hht compiled off`` x one iteration), the rest of the step and the
books (``hht compiled off`` minus both), structure contact, crack lips (the lip pairs'
extra CG iterations included).

Run:  python benchmarks/bench_loop.py [--repeats 5] [--steps 300] [--no-hht]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402

from bench_kernels import (plain_forces, repeat_ours, repeat_plain,  # noqa: E402,F401
                           repeat_plain_signed, strained_state)
from numba import njit  # noqa: E402

from icelattice.element_slots import ElementSlots, element_forces_slots, sync_weights  # noqa: E402
from icelattice.stencil_assembly import assemble_slots  # noqa: E402
from icelattice.stencil_matrix import StencilPattern  # noqa: E402
from icelattice.stencil_pcg import pcg_stencil  # noqa: E402


@njit(cache=True)
def repeat_assemble(n, x, v, a, f, g, alive, bf, dirs, pad, blk, nod, element, sf, scr, mass,
                    a_k, a_c, c_x, c_v):
    """``stencil_assembly.assemble_slots`` n times, as the HHT step calls it."""
    s = 0.0
    for _ in range(n):
        r = assemble_slots(x, v, a, f, g, alive, bf, dirs, pad, blk, nod, element, sf, scr,
                           mass, a_k, a_c, c_x, c_v, True, True, 0.1, 0.6)
        s += r[0]
    return s


@njit(cache=True)
def repeat_slots(n, x, v, dirs, slot_el, k_s, c_s, l0_s, lim_s, w_s, f0, f1, dl_s, alive, f,
                 bf):
    """``element_slots.element_forces_slots`` n times (the explicit loop's element pass)."""
    s = 0.0
    for _ in range(n):
        s += element_forces_slots(x, v, dirs, slot_el, k_s, c_s, l0_s, lim_s, w_s, f0, f1,
                                  dl_s, alive, f, bf)[0]
    return s


@njit(cache=True, boundscheck=False)
def repeat_verlet_floor(n, x, v, a, vh, mass, dirs, slot_el, k_s, c_s, l0_s, lim_s, w_s, f0,
                        f1, dl_s, alive, f, bf, dt):
    """The least a velocity-Verlet step of this model does, n times: the kick and drift
    (v_{n+1/2}, x_{n+1}), the loop's element pass (``element_slots.element_forces_slots``,
    over the slot arrays) at (x_{n+1}, v_{n+1/2}) (the failure rule
    and the strain/damping energies the books need), a = f/m, the closing half-kick and the
    kinetic energy, in two node passes over flat (2N,) views. No contact, no crack lips, no
    constraints, no energy books, no break log, no history: the floor under the whole
    explicit step, in the same data layout. Returns a sum of the energies (kept live)."""
    h = 0.5 * dt
    nn = 2 * x.shape[0]
    xf = x.reshape(nn)
    vf = v.reshape(nn)
    af = a.reshape(nn)
    vhf = vh.reshape(nn)
    ff = f.reshape(nn)
    s = 0.0
    for _ in range(n):
        for p in range(nn):
            w = 1.0 * vf[p] + h * af[p]
            vhf[p] = w
            xf[p] = 1.0 * xf[p] + dt * w
        se, dp, fe, nb = element_forces_slots(x, vh, dirs, slot_el, k_s, c_s, l0_s, lim_s, w_s,
                                              f0, f1, dl_s, alive, f, bf)
        ke = 0.0
        for i in range(x.shape[0]):
            mi = mass[i]
            im = 1.0 / mi  # one division a node, not two: the floor errs low
            a0 = ff[2 * i] * im
            a1 = ff[2 * i + 1] * im
            af[2 * i] = a0
            af[2 * i + 1] = a1
            v0 = 1.0 * vhf[2 * i] + h * a0
            v1 = 1.0 * vhf[2 * i + 1] + h * a1
            vf[2 * i] = v0
            vf[2 * i + 1] = v1
            ke += mi * (v0 * v0 + v1 * v1)
        s += se + dp + fe + 0.5 * ke
    return s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--hht", action=argparse.BooleanOptionalAction, default=True,
                    help="also the HHT loops (default on)")
    args = ap.parse_args(argv)
    bu.header("bench_loop: the compiled explicit and HHT loops on the paper's sheet "
              "(single core)")
    cfg, sheet = bu.paper_sheet()
    n_steps = args.steps
    scenes = {
        "compiled on": (bu.scene_for(cfg, sheet, 0.5, integrator="explicit", contact=True), True),
        "python on": (bu.scene_for(cfg, sheet, 0.5, integrator="explicit", contact=True), False),
        "compiled off": (bu.scene_for(cfg, sheet, 0.5, integrator="explicit", contact=False),
                         True),
    }
    nolips = bu.scene_for(cfg, sheet, 0.5, integrator="explicit", contact=True)
    nolips.lips_enabled = False
    scenes["compiled no lips"] = (nolips, True)
    if args.hht:
        scenes["hht compiled on"] = (bu.scene_for(cfg, sheet, 0.5, integrator="hht"), True)
        scenes["hht python on"] = (bu.scene_for(cfg, sheet, 0.5, integrator="hht"), False)
        scenes["hht compiled off"] = (bu.scene_for(cfg, sheet, 0.5, integrator="hht",
                                                   contact=False), True)
        hnolips = bu.scene_for(cfg, sheet, 0.5, integrator="hht")
        hnolips.lips_enabled = False
        scenes["hht compiled no lips"] = (hnolips, True)
    info = {}

    def run(key):
        sc, comp = scenes[key]

        def task():
            r, cpu = bu.run_simulation(sc, n_steps=n_steps, compiled=comp)
            info[key] = r.summary
            return cpu / r.summary["n_steps"]
        return task

    rng = np.random.default_rng(0)
    n, e = sheet.n_nodes, sheet.n_elements
    x, v = strained_state(sheet, rng)
    alive = np.ones(e, np.uint8)
    bf = np.zeros(e, np.uint8)
    f = np.zeros((n, 2))
    inner = 400
    el, k, c, l0, dl = sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, sheet.dl_lim_m

    def plain():
        with bu.Stopwatch() as sw:
            repeat_plain(inner, x, v, el, k, c, l0, alive, f)
        return sw.cpu / inner

    def plain_signed():
        with bu.Stopwatch() as sw:
            repeat_plain_signed(inner, x, v, el, k, c, l0, alive, f)
        return sw.cpu / inner

    slots = ElementSlots.for_sheet(n, el, k, c, l0, dl)
    sync_weights(alive, slots.element, slots.w)
    slot_args = (slots.dirs, slots.element, slots.k, slots.c, slots.l0, slots.dl_lim, slots.w,
                 slots.f0, slots.f1, slots.dl)

    def elements():
        with bu.Stopwatch() as sw:
            repeat_slots(inner, x, v, *slot_args, alive, f, bf)
        return sw.cpu / inner

    def elements_element_order():
        with bu.Stopwatch() as sw:
            repeat_ours(inner, x, v, el, k, c, l0, dl, alive, f, bf)
        return sw.cpu / inner

    # the floor step moves a state of its own (at rest, 1e-9 of dt: nothing breaks)
    xv, vv = x.copy(), np.zeros((n, 2))
    av, vhv = np.zeros((n, 2)), np.zeros((n, 2))
    fv, bfv = np.zeros((n, 2)), np.zeros(e, np.uint8)
    alive_v = np.ones(e, np.uint8)

    def verlet_floor():
        with bu.Stopwatch() as sw:
            repeat_verlet_floor(inner, xv, vv, av, vhv, sheet.mass_kg, *slot_args, alive_v, fv,
                                bfv, 1e-9)
        return sw.cpu / inner

    tasks = {"plain": plain, "plain signed": plain_signed, "elements": elements,
             "elements, element order": elements_element_order, "verlet floor": verlet_floor}
    if args.hht:
        hsc = scenes["hht compiled on"][0]
        dt, al = hsc.dt_s, hsc.alpha
        beta, gamma = 0.25 * (1.0 + al) ** 2, 0.5 + al
        a_k, a_c = (1.0 - al) * beta * dt * dt, (1.0 - al) * gamma * dt
        c_x = np.array([dt, 0.5 * dt * dt * (1.0 - 2.0 * beta)])
        c_v = dt * (1.0 - gamma)
        pat = StencilPattern.for_sheet(n, el, k, c, l0, dl)
        pat.sync_weights(alive)
        acc, g = 1e-3 * rng.standard_normal((n, 2)), np.zeros((n, 2))
        mass = sheet.mass_kg

        def assemble():
            with bu.Stopwatch() as sw:
                repeat_assemble(inner, x, v, acc, f, g, alive, bf, pat.dirs, pat.pad,
                                pat.blk, pat.nod, pat.element, pat.sf, pat.scr, mass, a_k,
                                a_c, c_x, c_v)
            return sw.cpu / inner

        ctype, cnorm = np.zeros(n, np.int8), np.zeros((n, 2))
        rhs = rng.standard_normal((n, 2))
        sol = np.zeros((n, 2))
        no_pairs, no_blocks, no_order = (np.zeros((0, 2), np.int64), np.zeros((0, 3)),
                                         np.zeros(0, np.int64))

        def cg(cg_iters):
            def task():
                with bu.Stopwatch() as sw:
                    for _ in range(20):
                        sol[:] = 0.0
                        it, _res = pcg_stencil(*pat.args(), no_pairs, no_blocks, 0, no_order,
                                               0, ctype, cnorm, rhs, sol, 0.0, cg_iters)
                        assert it == -1  # tolerance 0: all cg_iters iterations done
                return sw.cpu / 20
            return task

        tasks.update({"assemble": assemble, "cg 1": cg(1), "cg 21": cg(21)})
    tasks.update({kk: run(kk) for kk in scenes})
    res = bu.interleave(tasks, args.repeats)
    assert alive.all()
    mn = {kk: min(vv) for kk, vv in res.items()}
    md = {kk: bu.median(vv) for kk, vv in res.items()}
    s_on = info["compiled on"]
    print(f"\n{n} nodes, {e} elements; simulate(n_steps={n_steps}) at v = 0.5 m/s, dt = "
          f"{scenes['compiled on'][0].dt_s:.3e} s; {args.repeats} interleaved repetitions; "
          f"compiled on: {s_on['n_broken']} broken, {s_on['lip_list_builds']} lip-list builds")
    rows = [[kk, 1e6 * mn[kk], 1e6 * md[kk], mn[kk] / mn["plain"], md[kk] / md["plain"],
             bu.spread(res[kk])] for kk in tasks]
    print(bu.table(rows, ["task (cpu us per step)", "min", "median", "min / plain min",
                          "median / plain median", "spread"]))
    print(f"    explicit: whole compiled step / plain (min) {mn['compiled on'] / mn['plain']:.2f}; "
          f"against the plain loop with signed indices (the floor before 2026-12-16 20:15) "
          f"{mn['compiled on'] / mn['plain signed']:.2f}")
    floor = mn["verlet floor"]
    print(f"    explicit: the velocity-Verlet floor (element pass with the failure rule, kick/drift, "
          f"closing half-kick, kinetic energy; no contact, lips, constraints, books, break log, "
          f"history) / plain (min) {floor / mn['plain']:.2f}; whole compiled step / floor "
          f"{mn['compiled on'] / floor:.2f}; 1.5 x plain leaves "
          f"{1e6 * (1.5 * mn['plain'] - floor):.1f} us a step above the floor for contact, lips, "
          f"constraints and books (they cost {1e6 * (mn['compiled on'] - floor):.1f} us now)")
    assert alive_v.all()
    print(f"    explicit: python loop / compiled loop (min): "
          f"{mn['python on'] / mn['compiled on']:.2f}")
    parts = [("element pass (failure rule, energies)", mn["elements"]),
             ("Verlet kicks/drift, books, checks, history",
              mn["compiled off"] - mn["elements"]),
             ("structure contact (candidates, constraints, multipliers)",
              mn["compiled no lips"] - mn["compiled off"]),
             ("crack lips (list upkeep, forces)", mn["compiled on"] - mn["compiled no lips"])]
    print("    breakdown of the compiled step (differences of minima):")
    print(bu.table([[lab, 1e6 * val, f"{100 * val / mn['compiled on']:.0f} %"]
                    for lab, val in parts] + [["whole step", 1e6 * mn["compiled on"], "100 %"]],
                   ["part", "cpu us/step", "share"]))
    if not args.hht:
        return
    its = {kk: info[kk]["solver_iterations_per_step"] for kk in scenes if kk.startswith("hht")}
    print("\n    HHT: CG iterations per step: "
          + ", ".join(f"{kk[4:]} {vv:.2f}" for kk, vv in its.items()))
    print(f"    HHT: python loop / compiled loop (min): "
          f"{mn['hht python on'] / mn['hht compiled on']:.2f}; whole compiled HHT step / "
          f"plain (min): {mn['hht compiled on'] / mn['plain']:.2f}, python HHT step / plain: "
          f"{mn['hht python on'] / mn['plain']:.2f}; HHT compiled / explicit compiled: "
          f"{mn['hht compiled on'] / mn['compiled on']:.2f}; whole compiled HHT step / plain "
          f"with signed indices (the floor before 2026-12-16 20:15): "
          f"{mn['hht compiled on'] / mn['plain signed']:.2f}")
    cg_it = (mn["cg 21"] - mn["cg 1"]) / 20.0
    cg_setup = mn["cg 1"] - cg_it
    cg = cg_setup + its["hht compiled off"] * cg_it
    print(f"    HHT: one CG iteration {1e6 * cg_it:.1f} us, the solve's set-up {1e6 * cg_setup:.1f} us; "
          f"the solve's floor (assembly + set-up + the run's {its['hht compiled on']:.2f} "
          f"iterations a step, nothing else) / plain (min): "
          f"{(mn['assemble'] + cg_setup + its['hht compiled on'] * cg_it) / mn['plain']:.2f}")
    hparts = [("element pass + assembly (failure rule, matrix, linearised force)",
               mn["assemble"]),
              (f"CG (set-up + {its['hht compiled off']:.2f} iterations)", cg),
              ("predictor, rhs, corrections, books, checks, history",
               mn["hht compiled off"] - mn["assemble"] - cg),
              ("structure contact (candidates, constraints, multipliers)",
               mn["hht compiled no lips"] - mn["hht compiled off"]),
              ("crack lips (predictor + exact, list upkeep, pair blocks, extra CG)",
               mn["hht compiled on"] - mn["hht compiled no lips"])]
    print("    breakdown of the compiled HHT step (differences of minima; CG estimated):")
    print(bu.table([[lab, 1e6 * val, f"{100 * val / mn['hht compiled on']:.0f} %"]
                    for lab, val in hparts]
                   + [["whole step", 1e6 * mn["hht compiled on"], "100 %"]],
                   ["part", "cpu us/step", "share"]))


if __name__ == "__main__":
    main()
