"""Where a compiled explicit step goes, block by block (the cycle counter inside numba).

:func:`run_steps_timed` is a copy of
:func:`icelattice.integrators.explicit_loop.run_steps` (rigid structure) with
``end_of_step`` and ``step_tail`` of :mod:`icelattice.integrators.loop_parts` written out,
and the processor's cycle counter (``llvm.readcyclecounter``, rdtsc: ~25 cycles a read,
~15 reads a step) read between its blocks; the cycles of each block are summed over the
steps. The copy is checked against the production loop: the run's history and breaks
must be the same bits (printed; a copy that drifted from the loop it measures says so).

Run on the paper scene (seed 1, v = 0.5 m/s, structure contact and crack lips on),
``--repeats`` runs of ``--steps`` steps, interleaved with the production loop and the
plain fused element loop (``bench_kernels.plain_forces`` repeated inside numba); printed
per block: cycles a step and us a step (min over the runs; the cycle counter's rate is
taken against ``time.perf_counter`` over each run), its share of the step, and the whole
step and the plain loop (thread-CPU us, min) for the ratio.

Run:  python benchmarks/bench_step_parts.py [--steps 300] [--repeats 5]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from _cycles import cycles  # noqa: E402
from bench_kernels import repeat_plain  # noqa: E402
from icelattice.constants import FULLY_FIXED  # noqa: E402
from icelattice.contact import lips as cl  # noqa: E402
from icelattice.contact import structure as cs  # noqa: E402
from icelattice.forces import element_forces  # noqa: E402
from icelattice.integrators import explicit_loop as el  # noqa: E402
from icelattice.integrators.kernels import constrained_accel, kinetic_energy  # noqa: E402
from icelattice.integrators.loop_parts import (  # noqa: E402
    F_CUTOFF, F_DAMP, F_DAMP_W, F_E_IN, F_FNORM, F_FRAC, F_FRIC, F_IMPACT, F_KE, F_MAX_PEN,
    F_MECH, F_PEAK, F_PEAK_T, F_RESID, F_STRAIN, F_T, F_WORK, I_L_ACTIVE, I_N_BROKEN,
    I_N_CAND, I_N_LIP, I_PEAK_STEP, I_ROW, I_STEP, MECHANICAL, NON_FINITE, P_C_LIP,
    P_CAND_THR, P_DEPTH, P_DT, P_E0, P_FLOOR, P_HALF_DT, P_K_LIP, P_MARGIN, P_MU_ICE,
    P_MU_S, P_TOL, P_X_EDGE0, Q_APPLIED, Q_CONTACT, Q_LIPS, Q_N_STEPS, Q_REC_EVERY, REACHED,
    RESIDUAL, I_L_NPAIRS, log_breaks, maintain_lips, numpy_sum, refresh_candidates)


#: the blocks, in the order of the step (slot = index)
BLOCKS = (
    "kick/drift pass (+ constraint reset, friction books reset)",
    "contact constraints, pushed nodes, structure friction",
    "element pass (forces.element_forces)",
    "break log, lip candidates, broken force (log_breaks)",
    "lip-list upkeep (maintain_lips)",
    "lip forces (lips.lip_forces)",
    "closing passes (rest of force, half-kick; step books, moved2)",
    "candidate refresh (refresh_candidates, when due)",
    "contact update (structure.update_contacts)",
    "impact/stick books, x_old copy, peak copy",
    "kinetic energy (kernels.kinetic_energy)",
    "stops, history row",
    "rest (loop head, scalar books, ticks)",
)
N_BLOCKS = len(BLOCKS)


@njit(cache=True)
def run_steps_timed(stop_step,
                    x, v, a, f, vh,
                    mass, elements, k, c, l0, dl_lim, alive, break_flags,
                    pushed, movable, pushed_idx, edge_buf, sum_stack, sum_vals, ctype,
                    ctype_base, cnorm,
                    segments, normals, cstate, cseg, slip_sign, lam_n, cand, cand_x_ref,
                    cand_old, cand_keep, cand_merged, contact_out,
                    f_fric, f_broken, friction_state, friction_applied, f_applied,
                    is_cand, lcand, lx_ref, contact_len, adj_ptr, adj, pairs, pair_d, known,
                    is_new, new_nodes, both_a, both_b, brk_idx,
                    x_old, reaction_old, peak_x, hist, brk_step, brk_t, brk_e, brk_mid,
                    fpar, ipar, fs, ist, mq, mbooks, segments0, tsc):
    """:func:`icelattice.integrators.explicit_loop.run_steps` with the cycles of each
    block of step s added to ``tsc[s]`` ((steps + 1, N_BLOCKS + 1) int64; the last
    column: the whole step). Rigid structure only: ``mq, mbooks, segments0`` (the spring
    mount's arrays, which run_steps takes last) are not read."""
    dt = fpar[P_DT]
    half_dt = fpar[P_HALF_DT]
    mu_s = fpar[P_MU_S]
    contact_on = ipar[Q_CONTACT] != 0
    lips_on = ipar[Q_LIPS] != 0
    has_applied = ipar[Q_APPLIED] != 0
    n_steps = ipar[Q_N_STEPS]
    rec_every = ipar[Q_REC_EVERY]
    n_nodes = x.shape[0]
    n_pushed = pushed_idx.shape[0]
    step = ist[I_STEP]
    # flat (2N,) views of the (N, 2) node arrays for the node passes: row i is [2i, 2i + 1]
    # (an (N, 2) array's row length is a run-time value to the compiler, and ~15 of them
    # in one loop cost a stride per array per node)
    nn = 2 * n_nodes
    xf = x.reshape(nn)
    vf = v.reshape(nn)
    af = a.reshape(nn)
    ff = f.reshape(nn)
    vhf = vh.reshape(nn)
    cnormf = cnorm.reshape(nn)
    crefx = cand_x_ref.reshape(nn)
    ffricf = f_fric.reshape(nn)
    fbf = f_broken.reshape(nn)
    fstf = friction_state.reshape(nn)
    fapf = friction_applied.reshape(nn)
    fappf = f_applied.reshape(nn)
    xoldf = x_old.reshape(nn)
    roldf = reaction_old.reshape(nn)
    while step < stop_step:
        c0 = cycles()
        step += 1
        ist[I_STEP] = step
        n_cand = ist[I_N_CAND]
        for i in range(n_nodes):
            ctype[i] = ctype_base[i]
            p = 2 * i
            q = p + 1
            vh0 = 1.0 * vf[p] + half_dt * af[p]
            vh1 = 1.0 * vf[q] + half_dt * af[q]
            vhf[p] = vh0
            vhf[q] = vh1
            xf[p] = 1.0 * xf[p] + dt * vh0
            xf[q] = 1.0 * xf[q] + dt * vh1
            ffricf[p] = 0.0
            ffricf[q] = 0.0
            fapf[p] = fstf[p]
            fapf[q] = fstf[q]
            fstf[p] = 0.0
            fstf[q] = 0.0
        c1 = cycles()
        tsc[step, 0] += c1 - c0
        if n_cand:
            cs.constraint_arrays(cand, n_cand, cstate, cseg, normals, ctype, cnorm)
            for q in range(n_pushed):
                ctype[pushed_idx[q]] = FULLY_FIXED
        t = fs[F_T] + dt
        fs[F_T] = t
        if n_cand and mu_s > 0.0:
            cs.friction_forces(cand, n_cand, cstate, cseg, normals, slip_sign, lam_n, mu_s,
                               f_fric)
        c2 = cycles()
        tsc[step, 1] += c2 - c1
        se, dp, fe, nb = element_forces(x, vh, elements, k, c, l0, dl_lim, alive, f,
                                        break_flags)
        c3 = cycles()
        tsc[step, 2] += c3 - c2
        strain = se
        damping_w = dp
        has_broken = False
        n_fresh = 0
        n_both = 0
        if nb:
            n_fresh, n_both = log_breaks(step, t, x, vh, elements, k, c, l0, break_flags,
                                         brk_idx, contact_len, is_cand, new_nodes, both_a,
                                         both_b, f_broken, brk_step, brk_t, brk_e, brk_mid,
                                         nb, fpar, fs, ist)
            has_broken = True
        c4 = cycles()
        tsc[step, 3] += c4 - c3
        c5 = c4
        if lips_on:
            pot = 0.0
            ldp = 0.0
            nact = 0
            if ist[I_L_ACTIVE]:
                pairs, pair_d = maintain_lips(x, n_fresh, n_both, elements, alive, is_cand,
                                              lcand, lx_ref, contact_len, adj_ptr, adj, pairs,
                                              pair_d, known, is_new, new_nodes, both_a,
                                              both_b, fpar, ipar, fs, ist)
                c5 = cycles()
                tsc[step, 4] += c5 - c4
                pot, ldp, lfp, nact = cl.lip_forces(
                    x, vh, pairs, pair_d, ist[I_L_NPAIRS], fpar[P_K_LIP], fpar[P_C_LIP],
                    fpar[P_MU_ICE], mass, dt, f, friction_state)
            strain += pot
            damping_w += ldp
            ist[I_N_LIP] = nact
        fs[F_STRAIN] = strain
        fs[F_DAMP_W] = damping_w
        c6 = cycles()
        tsc[step, 5] += c6 - c5
        fric_on = n_cand != 0 and mu_s > 0.0
        work = 0.0
        fric = 0.0
        moved2 = 0.0
        for i in range(n_nodes):
            p = 2 * i
            q = p + 1
            f0 = ff[p]
            f1 = ff[q]
            s0 = fstf[p]
            s1 = fstf[q]
            if fric_on:
                q0 = ffricf[p]
                q1 = ffricf[q]
                f0 += q0
                f1 += q1
                s0 += q0
                s1 += q1
                fstf[p] = s0
                fstf[q] = s1
            if has_applied:
                f0 += fappf[p]
                f1 += fappf[q]
            fa0 = 0.5 * fapf[p] + 0.5 * s0
            fa1 = 0.5 * fapf[q] + 0.5 * s1
            fapf[p] = fa0
            fapf[q] = fa1
            # the closing half-kick (kernels.explicit_accel, axpby): elements that broke at
            # x_{n+1} still act in it
            mi = mass[i]
            ct = ctype[i]
            n0 = cnormf[p]
            n1 = cnormf[q]
            vh0 = vhf[p]
            vh1 = vhf[q]
            if has_broken:
                fb0 = fbf[p]
                fb1 = fbf[q]
                g0 = f0 + fb0
                g1 = f1 + fb1
                a0, a1 = constrained_accel(g0, g1, mi, ct, n0, n1)
                vf[p] = 1.0 * vh0 + half_dt * a0
                vf[q] = 1.0 * vh1 + half_dt * a1
                f0 = g0 - fb0
                f1 = g1 - fb1
                if fb0 != 0.0 or fb1 != 0.0:
                    a0, a1 = constrained_accel(f0, f1, mi, ct, n0, n1)
                # else (all nodes but those of the broken elements) f0 = g0 and f1 = g1,
                # the same acceleration: not computed twice
            else:
                a0, a1 = constrained_accel(f0, f1, mi, ct, n0, n1)
            af[p] = a0
            af[q] = a1
            ff[p] = f0
            ff[q] = f1
            if not has_broken:
                vf[p] = 1.0 * vh0 + half_dt * a0
                vf[q] = 1.0 * vh1 + half_dt * a1
        for i in range(n_nodes):
            p = 2 * i
            q = p + 1
            f0 = ff[p]
            f1 = ff[q]
            fa0 = fapf[p]
            fa1 = fapf[q]
            # kernels.step_books, row i (the same expressions)
            x0 = xf[p]
            x1 = xf[q]
            d0 = x0 - xoldf[p]
            d1 = x1 - xoldf[q]
            fric -= fa0 * d0 + fa1 * d1
            if pushed[i]:
                r0 = -f0
                r1 = -f1
                if has_broken:
                    r0 -= fbf[p]
                    r1 -= fbf[q]
                work += 0.5 * ((roldf[p] + r0) * d0 + (roldf[q] + r1) * d1)
                # only the pushed rows of reaction_old are read
                roldf[p] = -f0
                roldf[q] = -f1
            elif has_applied:
                work += fappf[p] * d0 + fappf[q] * d1
            xoldf[p] = x0
            xoldf[q] = x1
            if contact_on:
                dx = x0 - crefx[p]
                dy = x1 - crefx[q]
                d2 = dx * dx + dy * dy
                if d2 > moved2:
                    moved2 = d2
        c7 = cycles()
        tsc[step, 6] += c7 - c6
        fs[F_DAMP] += damping_w * dt
        fs[F_FRAC] += fe
        fs[F_WORK] += work
        fs[F_FRIC] += fric
        # -- end_of_step, written out ---------------------------------------------------
        c8 = cycles()
        if ipar[Q_CONTACT] == 0:
            ist[I_N_CAND] = 0
        elif moved2 >= fpar[P_CAND_THR]:
            refresh_candidates(x, movable, segments, normals, fpar[P_MARGIN], cand, ist,
                               cand_x_ref, cstate, cand_old, cand_keep, cand_merged)
        c9 = cycles()
        tsc[step, 7] += c9 - c8
        n_cand = ist[I_N_CAND]
        if not n_cand:
            contact_out[:] = 0.0
        else:
            cs.update_contacts(x, v, a, f, mass, cand, n_cand, cstate, cseg, slip_sign,
                               lam_n, segments, normals, fpar[P_MU_S], fpar[P_DEPTH],
                               contact_out)
        c10 = cycles()
        tsc[step, 8] += c10 - c9
        # -- step_tail (rigid structure), written out ------------------------------------
        fnorm = contact_out[0]
        ftan = contact_out[1]
        pen = contact_out[2]
        imp = contact_out[3]
        stick = contact_out[4]
        nc = contact_out[5]
        fs[F_IMPACT] += imp
        fs[F_FRIC] += stick
        if pen > fs[F_MAX_PEN]:
            fs[F_MAX_PEN] = pen
        if imp != 0.0 or stick != 0.0:
            for i in range(n_nodes):
                x_old[i, 0] = x[i, 0]
                x_old[i, 1] = x[i, 1]
        if fnorm > fs[F_PEAK]:
            fs[F_PEAK] = fnorm
            fs[F_PEAK_T] = t
            ist[I_PEAK_STEP] = step
            for i in range(n_nodes):
                peak_x[i, 0] = x[i, 0]
                peak_x[i, 1] = x[i, 1]
        c11 = cycles()
        tsc[step, 9] += c11 - c10
        ke_now = kinetic_energy(v, mass)
        c12 = cycles()
        tsc[step, 10] += c12 - c11
        fs[F_KE] = ke_now
        fs[F_FNORM] = fnorm
        mech = ke_now + strain
        dissipated = fs[F_DAMP] + fs[F_FRIC] + fs[F_FRAC] + fs[F_IMPACT]
        e0 = fpar[P_E0]
        tol = fpar[P_TOL]
        floor = fpar[P_FLOOR]
        if not np.isfinite(mech) or not np.isfinite(fnorm):
            return NON_FINITE, pairs, pair_d
        energy_in = e0 + max(fs[F_WORK], 0.0)
        resid = mech + dissipated - (e0 + fs[F_WORK])
        fs[F_RESID] = resid
        fs[F_E_IN] = energy_in
        fs[F_MECH] = mech
        if resid > tol * energy_in + floor:
            return RESIDUAL, pairs, pair_d
        if mech > (1.0 + tol) * energy_in + floor:
            return MECHANICAL, pairs, pair_d
        if step % rec_every == 0 or step == n_steps:
            row = ist[I_ROW]
            edge = 0.0
            if n_pushed > 0:
                for q in range(n_pushed):
                    edge_buf[q] = x[pushed_idx[q], 0]
                edge = (numpy_sum(edge_buf, n_pushed, sum_stack, sum_vals) / n_pushed
                        - fpar[P_X_EDGE0])
            hist[row, 0] = t
            hist[row, 1] = step
            hist[row, 2] = edge
            hist[row, 3] = fnorm
            hist[row, 4] = ftan
            hist[row, 5] = fs[F_MAX_PEN]
            hist[row, 6] = nc
            hist[row, 7] = ist[I_N_BROKEN]
            hist[row, 8] = ist[I_N_LIP]
            hist[row, 9] = ke_now
            hist[row, 10] = strain
            hist[row, 11] = fs[F_DAMP]
            hist[row, 12] = fs[F_FRIC] + 0.0
            hist[row, 13] = fs[F_FRAC]
            hist[row, 14] = fs[F_IMPACT]
            hist[row, 15] = fs[F_WORK]
            hist[row, 16] = e0
            hist[row, 17] = (ke_now + strain + fs[F_DAMP] + fs[F_FRIC] + fs[F_FRAC]
                             + fs[F_IMPACT]) - (e0 + fs[F_WORK])
            hist[row, 18] = 0.0
            for col in range(19, hist.shape[1]):
                hist[row, col] = 0.0
            ist[I_ROW] = row + 1
        c13 = cycles()
        tsc[step, 11] += c13 - c12
        tsc[step, N_BLOCKS] += c13 - c0
    return REACHED, pairs, pair_d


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
    tsc = np.zeros((args.steps + 1, N_BLOCKS + 1), dtype=np.int64)
    clock = {}

    def timed(*a):
        w0 = time.perf_counter()
        c0 = int(tsc[:, N_BLOCKS].sum())
        r = run_steps_timed(*a, tsc)
        clock["wall"] += time.perf_counter() - w0
        clock["cyc"] += int(tsc[:, N_BLOCKS].sum()) - c0
        return r

    results = {}

    def loop_task(which):
        def task():
            tsc[:] = 0
            clock["wall"] = clock["cyc"] = 0.0
            el.run_steps = timed if which == "timed" else prod
            try:
                r, cpu = bu.run_simulation(sc, n_steps=args.steps, compiled=True)
            finally:
                el.run_steps = prod
            ns = r.summary["n_steps"]
            results[which] = r
            if which == "timed":
                per = tsc.astype(float)
                per[:, N_BLOCKS - 1] = per[:, N_BLOCKS] - per[:, :N_BLOCKS - 1].sum(axis=1)
                return cpu / ns, per, clock["cyc"] / clock["wall"] / 1e9
            return cpu / ns
        return task

    rng = np.random.default_rng(0)
    n, e = sheet.n_nodes, sheet.n_elements
    x = sheet.positions_m + 1e-5 * sheet.spacing_m * rng.standard_normal((n, 2))
    v = 1e-2 * rng.standard_normal((n, 2))
    alive = np.ones(e, np.uint8)
    f = np.zeros((n, 2))
    inner = 400

    def plain():
        with bu.Stopwatch() as sw:
            repeat_plain(inner, x, v, sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m,
                         alive, f)
        return sw.cpu / inner

    res = bu.interleave({"plain": plain, "production": loop_task("production"),
                         "timed": loop_task("timed")}, args.repeats)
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
          f"{s['lip_list_builds']} lip-list builds")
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


if __name__ == "__main__":
    main()
