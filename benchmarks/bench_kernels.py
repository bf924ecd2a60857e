"""Solver-core benchmark on the paper's sheet (70 m x 40 m, h = 1 m), single core.

(a) element updates per second of ``forces.element_forces`` (failure check and
    energy terms included) against a plain fused numba loop written here
    (forces only); also the HHT's fused kernel ``element_forces_assemble``;
    each called from Python (as the solver does) and repeated inside numba
    (no dispatch cost).
(b) cost of one HHT step (``integrators.hht.HHT`` via ``simulate``, the paper's
    one solve per step) in units of one explicit step
    (``integrators.explicit.Explicit``), contact + lips on and off,
    dt = T_crit/10; plus where the HHT step's time goes.
(c) a straightforward numpy + scipy.sparse implementation of the same one-solve
    HHT step (numpy element forces with bincount / np.add.at, coo -> csr
    assembly every step, scipy CG with a Jacobi preconditioner, warm start)
    against ours; splu factorisation and one triangular solve against our PCG.

Run:  python benchmarks/bench_kernels.py [--quick] [--repeats 9]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402
from numba import njit  # noqa: E402

from icelattice import forces, simulate  # noqa: E402
from icelattice._numba import FASTMATH  # noqa: E402
from icelattice.linsolve import pcg  # noqa: E402
from icelattice.model import ForceTerms, Model  # noqa: E402


# --------------------------------------------------------------------------------------
# (a) the plain fused loop: forces only, no failure check, no energy terms
# --------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def plain_forces(x, v, elements, k, c, l0, alive, f):
    f[:, :] = 0.0
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        # unsigned node indices, as forces.element_forces takes them: numba wraps a
        # signed index that may be negative (a compare and add per array access)
        i = np.uint64(elements[e, 0])
        j = np.uint64(elements[e, 1])
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        l = np.sqrt(dx * dx + dy * dy)
        inv = 1.0 / l
        ux = dx * inv
        uy = dy * inv
        s = k[e] * (l - l0[e]) + c[e] * ((v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy)
        fx = s * ux
        fy = s * uy
        f[i, 0] += fx
        f[i, 1] += fy
        f[j, 0] -= fx
        f[j, 1] -= fy


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def plain_forces_signed(x, v, elements, k, c, l0, alive, f):
    """:func:`plain_forces` with signed node indices: the floor the issue-9 ratios were
    taken against until 2026-12-16 20:15 (the element kernels took signed indices then)."""
    f[:, :] = 0.0
    for e in range(elements.shape[0]):
        if alive[e] == 0:
            continue
        i = elements[e, 0]
        j = elements[e, 1]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        l = np.sqrt(dx * dx + dy * dy)
        inv = 1.0 / l
        ux = dx * inv
        uy = dy * inv
        s = k[e] * (l - l0[e]) + c[e] * ((v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy)
        fx = s * ux
        fy = s * uy
        f[i, 0] += fx
        f[i, 1] += fy
        f[j, 0] -= fx
        f[j, 1] -= fy


@njit(cache=True)
def repeat_plain_signed(n, x, v, elements, k, c, l0, alive, f):
    for _ in range(n):
        plain_forces_signed(x, v, elements, k, c, l0, alive, f)


@njit(cache=True)
def repeat_plain(n, x, v, elements, k, c, l0, alive, f):
    for _ in range(n):
        plain_forces(x, v, elements, k, c, l0, alive, f)


@njit(cache=True)
def repeat_ours(n, x, v, elements, k, c, l0, dl_lim, alive, f, bf):
    s = 0.0
    for _ in range(n):
        r = forces.element_forces(x, v, elements, k, c, l0, dl_lim, alive, f, bf)
        s += r[0]
    return s


def strained_state(sheet, rng):
    """The state the element-pass benchmarks time (this one, bench_loop, bench_step_parts):
    positions moved ~1e-5 h at random (strain ~1e-5, far below the weak limit 1e-3: nothing
    breaks) and random velocities ~1e-2 m/s, both drawn from ``rng`` (x first). Returns
    ``(x, v)``, (N, 2) float64, m and m/s."""
    n = sheet.n_nodes
    x = sheet.positions_m + 1e-5 * sheet.spacing_m * rng.standard_normal((n, 2))
    v = 1e-2 * rng.standard_normal((n, 2))
    return x, v


def part_a(sheet, repeats, quick):
    rng = np.random.default_rng(0)
    n, e = sheet.n_nodes, sheet.n_elements
    x, v = strained_state(sheet, rng)
    el, k, c, l0, dl = sheet.elements, sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m, sheet.dl_lim_m
    alive = np.ones(e, np.uint8)
    bf = np.zeros(e, np.uint8)
    f1, f2, f3 = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    # HHT's fused kernel: forces + directions + matrix values + predictor force g
    u, length = np.zeros((e, 2)), np.zeros(e)
    diag, off, g = np.zeros((n, 3)), np.zeros((e, 3)), np.zeros((n, 2))
    a = 1e-2 * rng.standard_normal((n, 2))
    cx = np.array([1e-3, 1e-7])
    asm_args = (x, v, el, k, c, l0, dl, alive, f3, bf, u, length, diag, off, sheet.mass_kg,
                1e-3, 1e-4, False, a, cx, 1e-4, g, True, np.zeros((e, 4)), True, 0.1, 0.6)
    # compile / load, and check the plain loop computes the same forces
    forces.element_forces(x, v, el, k, c, l0, dl, alive, f1, bf)
    plain_forces(x, v, el, k, c, l0, alive, f2)
    forces.element_forces_assemble(*asm_args)
    repeat_plain(1, x, v, el, k, c, l0, alive, f2)
    repeat_ours(1, x, v, el, k, c, l0, dl, alive, f1, bf)
    assert alive.all(), "the benchmark state must not break elements"
    err = np.max(np.abs(f1 - f2)) / np.max(np.abs(f1))
    err3 = np.max(np.abs(f1 - f3)) / np.max(np.abs(f1))

    inner = 100 if quick else 400

    def py_ours():
        with bu.Stopwatch() as sw:
            for _ in range(inner):
                forces.element_forces(x, v, el, k, c, l0, dl, alive, f1, bf)
        return sw.wall / inner, sw.cpu / inner

    def py_plain():
        with bu.Stopwatch() as sw:
            for _ in range(inner):
                plain_forces(x, v, el, k, c, l0, alive, f2)
        return sw.wall / inner, sw.cpu / inner

    def py_asm():
        with bu.Stopwatch() as sw:
            for _ in range(inner):
                forces.element_forces_assemble(*asm_args)
        return sw.wall / inner, sw.cpu / inner

    def nb_ours():
        with bu.Stopwatch() as sw:
            repeat_ours(inner, x, v, el, k, c, l0, dl, alive, f1, bf)
        return sw.wall / inner, sw.cpu / inner

    def nb_plain():
        with bu.Stopwatch() as sw:
            repeat_plain(inner, x, v, el, k, c, l0, alive, f2)
        return sw.wall / inner, sw.cpu / inner

    tiny = (np.zeros((2, 2)), np.zeros((2, 2)), np.array([[0, 1]], np.int32), k[:1], c[:1],
            l0[:1], dl[:1], np.ones(1, np.uint8), np.zeros((2, 2)), np.zeros(1, np.uint8))
    tiny[0][1, 0] = 1.0
    forces.element_forces(*tiny)

    def dispatch():
        with bu.Stopwatch() as sw:
            for _ in range(inner):
                forces.element_forces(*tiny)
        return sw.wall / inner, sw.cpu / inner

    res = bu.interleave({"py_ours": py_ours, "py_plain": py_plain, "py_asm": py_asm,
                         "nb_ours": nb_ours, "nb_plain": nb_plain, "dispatch": dispatch},
                        repeats)
    med = {kk: bu.median(bu.col(vv, 0)) for kk, vv in res.items()}
    cpu = {kk: bu.median(bu.col(vv, 1)) for kk, vv in res.items()}
    mel = {kk: e / med[kk] / 1e6 for kk in med if kk != "dispatch"}
    mel_c = {kk: e / cpu[kk] / 1e6 for kk in cpu if kk != "dispatch"}
    print(f"\n(a) element kernels, {n} nodes, {e} elements, {inner} calls per sample, "
          f"{repeats} interleaved samples")
    print(f"    plain loop agrees with element_forces to {err:.1e} (rel. max), "
          f"fused assemble kernel to {err3:.1e}")
    labels = [("py_ours", "element_forces (failure + energies), from Python", "py_plain"),
              ("py_plain", "plain fused loop (forces only), from Python", "py_plain"),
              ("nb_ours", "element_forces, repeated inside numba", "nb_plain"),
              ("nb_plain", "plain fused loop, repeated inside numba", "nb_plain"),
              ("py_asm", "element_forces_assemble (HHT: +u,l,K,C,g), Python", "py_plain")]
    rows = [[lab, 1e6 * med[kk], mel[kk], mel_c[kk], mel[kk] / mel[ref], mel_c[kk] / mel_c[ref],
             bu.spread(bu.col(res[kk], 0))] for kk, lab, ref in labels]
    print(bu.table(rows, ["kernel", "wall us/call", "Mel/s wall", "Mel/s cpu", "vs plain wall",
                          "vs plain cpu", "spread"]))
    print(f"    dispatch cost of a numba call with 10 array arguments: "
          f"{1e6 * cpu['dispatch']:.2f} us cpu (included in the 'from Python' rows)")
    print(f"    target: element_forces >= 100 Mel/s -> {mel['py_ours']:.0f} Mel/s wall, "
          f"{mel_c['py_ours']:.0f} Mel/s cpu "
          f"({'met' if max(mel['py_ours'], mel_c['py_ours']) >= 100 else 'NOT met'}); "
          f"plain loop here {mel['py_plain']:.0f} wall / {mel_c['py_plain']:.0f} cpu Mel/s")
    return med


# --------------------------------------------------------------------------------------
# (b) HHT step in units of explicit steps
# --------------------------------------------------------------------------------------
def part_b(cfg, sheet, repeats, quick):
    n_steps = 300 if quick else 1000
    scenes = {}
    for integ in ("hht", "explicit"):
        for on in (True, False):
            scenes[(integ, on)] = bu.scene_for(cfg, sheet, 0.5, integrator=integ, contact=on)
    summaries = {kk: [] for kk in scenes}

    def task(key):
        def run():
            r, cpu = bu.run_simulation(scenes[key], n_steps=n_steps)
            summaries[key].append(r.summary)
            return r.summary["time_per_step_s"], cpu / r.summary["n_steps"]
        return run

    res = bu.interleave({f"{i}|{o}": task((i, o)) for (i, o) in scenes}, repeats)
    med = {kk: bu.median(bu.col(vv, 0)) for kk, vv in res.items()}
    cpu = {kk: bu.median(bu.col(vv, 1)) for kk, vv in res.items()}
    dt = scenes[("hht", True)].dt_s
    print(f"\n(b) one HHT step in explicit steps, simulate(n_steps={n_steps}) of the paper scene "
          f"at v = 0.5 m/s, dt = T_crit/10 = {dt:.3e} s, {repeats} interleaved runs each")
    rows = []
    for on in (True, False):
        s_h = summaries[("hht", on)][-1]
        s_e = summaries[("explicit", on)][-1]
        kh, ke = f"hht|{on}", f"explicit|{on}"
        rows.append([f"contact+lips {'on' if on else 'off'}", 1e6 * med[kh], 1e6 * med[ke],
                     med[kh] / med[ke], 1e6 * cpu[kh], 1e6 * cpu[ke], cpu[kh] / cpu[ke],
                     s_h["solver_iterations_per_step"], s_h["n_broken"], s_e["n_broken"],
                     s_h["lip_list_builds"], s_e["lip_list_builds"],
                     f"{bu.spread(bu.col(res[kh], 0)):.2f}/{bu.spread(bu.col(res[ke], 0)):.2f}"])
    print(bu.table(rows, ["scene", "HHT wall us", "expl wall us", "HHT/expl wall",
                          "HHT cpu us", "expl cpu us", "HHT/expl cpu", "CG it/step",
                          "broken HHT", "broken expl", "lip builds HHT", "lip builds expl",
                          "spread h/e"]))
    ok = all(r[3] <= 5 and r[6] <= 5 for r in rows)
    print(f"    target: HHT step <= 5 explicit steps -> {'met' if ok else 'NOT met'} "
          f"(us per step; the whole simulate() loop, energy books and contact updates included)")

    # where a step's time goes: instrumented runs (exclusive thread CPU time, median of 3;
    # the wrappers add about 1 us per wrapped call)
    print("    step breakdown (instrumented runs, median of 3):")
    runs = {}
    for on in (True, False):
        for integ in ("hht", "explicit"):
            runs[f"{integ} {'on' if on else 'off'}"] = [
                bu.profile_run(scenes[(integ, on)], n_steps)[0] for _ in range(3)]
    print(bu.breakdown_table(runs))

    # the CG tolerance: the knob that sets the PCG's iteration count (speed for accuracy)
    t_def = float(cfg["solver"]["cg_tol"])
    tols = tuple(sorted({1e-6, 1e-8, 1e-10, t_def}))
    tscenes = {t: bu.scene_for(cfg, sheet, 0.5, integrator="hht", contact=True,
                               overrides=[f"solver.cg_tol={t!r}"]) for t in tols}
    tsum = {t: [] for t in tols}

    def ttask(t):
        def run():
            r, c = bu.run_simulation(tscenes[t], n_steps=n_steps)
            tsum[t].append(r)
            return r.summary["time_per_step_s"], c / r.summary["n_steps"]
        return run
    tres = bu.interleave({t: ttask(t) for t in tols}, max(3, repeats // 2))
    ref = tsum[t_def][-1]
    rows = []
    for t in tols:
        r = tsum[t][-1]
        f_ref = ref.history["force_normal_N"].to_numpy()
        f_t = r.history["force_normal_N"].to_numpy()
        dev = float(np.max(np.abs(f_t - f_ref)) / max(np.max(np.abs(f_ref)), 1e-30))
        rows.append([f"{t:g}" + (" (default)" if t == t_def else ""),
                     1e6 * bu.median(bu.col(tres[t], 0)),
                     1e6 * bu.median(bu.col(tres[t], 1)),
                     bu.median(bu.col(tres[t], 1)) / bu.median(bu.col(tres[t_def], 1)),
                     r.summary["solver_iterations_per_step"], r.summary["n_broken"],
                     r.summary["peak_force_N"] / 1e6, dev])
    print(f"    solver.cg_tol (HHT, contact on, {n_steps} steps, {max(3, repeats // 2)} "
          f"interleaved runs):")
    print(bu.table(rows, ["cg_tol", "wall us/step", "cpu us/step", "x default (cpu)",
                          "CG it/step", "broken", "peak MN", "max |dF| / max F vs default"]))
    return med, cpu


# --------------------------------------------------------------------------------------
# (c) a straightforward numpy + scipy.sparse one-solve HHT step
# --------------------------------------------------------------------------------------
class NumpyHHT:
    """The paper's one-solve HHT-alpha step (eq. 19 with the (1-alpha) F0 term), numpy/scipy.

    Same scheme as ``integrators.hht.HHT(newton=False)`` for a scene without
    structure contact and crack lips: the pushed edge is prescribed (its
    accelerations are zero, its DOFs are eliminated), the matrix
    ``M + (1-alpha)(beta dt^2 K + gamma dt C)`` and the linearised force at the
    next predictor come from the exact force evaluation at the end of the
    previous step. Per step: vectorised element forces with the failure rule,
    scatter by ``np.bincount`` (or ``np.add.at``), COO -> CSR assembly of the
    free-DOF matrix, ``scipy.sparse.linalg.cg`` with a point-Jacobi
    preconditioner warm-started from the extrapolated acceleration.
    """

    def __init__(self, sheet, pushed, dt, alpha, tol=1e-10, scatter="bincount"):
        self.n = n = sheet.n_nodes
        self.i = sheet.elements[:, 0].astype(np.int64)
        self.j = sheet.elements[:, 1].astype(np.int64)
        self.k, self.c, self.l0, self.dl_lim = (sheet.k_N_m, sheet.c_N_s_m, sheet.l0_m,
                                                sheet.dl_lim_m)
        self.mass = sheet.mass_kg
        self.alive = np.ones(sheet.n_elements, bool)
        self.pushed = pushed
        self.dt, self.alpha, self.tol = dt, alpha, tol
        self.beta = 0.25 * (1 + alpha) ** 2
        self.gamma = 0.5 + alpha
        self.a_k = (1 - alpha) * self.beta * dt * dt
        self.a_c = (1 - alpha) * self.gamma * dt
        self.cx0, self.cx1 = dt, 0.5 * dt * dt * (1 - 2 * self.beta)
        self.cv = dt * (1 - self.gamma)
        self.scatter_kind = scatter
        # COO pattern of the free-DOF matrix: diagonal blocks of every node, the two
        # off-diagonal blocks of every element; entries touching a pushed DOF dropped
        free_dof = np.repeat(~pushed, 2)
        self.free_dof = np.flatnonzero(free_dof)
        newidx = -np.ones(2 * n, np.int64)
        newidx[self.free_dof] = np.arange(self.free_dof.size)
        nodes = np.arange(n)
        rows, cols, self.src = [], [], []  # src: (which array, block component)
        for rn, cn, kind in ((nodes, nodes, 0), (self.i, self.j, 1), (self.j, self.i, 1)):
            for (r, cc), q in (((0, 0), 0), ((0, 1), 1), ((1, 0), 1), ((1, 1), 2)):
                rows.append(2 * rn + r)
                cols.append(2 * cn + cc)
                self.src.append((kind, q))
        self.rows_all = np.concatenate(rows)
        self.cols_all = np.concatenate(cols)
        keep = free_dof[self.rows_all] & free_dof[self.cols_all]
        self.keep = keep
        self.rows = newidx[self.rows_all[keep]]
        self.cols = newidx[self.cols_all[keep]]
        self.nf = self.free_dof.size
        # thread CPU time of the parts of a step
        self.timers = {"forces": 0.0, "assemble": 0.0, "cg": 0.0, "rest": 0.0}
        self.cg_iterations = 0

    def _scatter(self, vec_e):
        """Node sums of +vec_e at i and -vec_e at j, (N, 2)."""
        n = self.n
        if self.scatter_kind == "bincount":
            out = np.empty((n, 2))
            for d in range(2):
                out[:, d] = (np.bincount(self.i, vec_e[:, d], minlength=n)
                             - np.bincount(self.j, vec_e[:, d], minlength=n))
            return out
        out = np.zeros((n, 2))
        np.add.at(out, self.i, vec_e)
        np.add.at(out, self.j, -vec_e)
        return out

    def evaluate(self, x, v, a):
        """Exact forces at (x, v) with the failure rule; matrix and predictor force for the
        next step. Returns (f, g, A_free (CSR), diag_free)."""
        t0 = time.thread_time()
        i, j = self.i, self.j
        d = x[j] - x[i]
        l = np.hypot(d[:, 0], d[:, 1])
        u = d / l[:, None]
        dl = l - self.l0
        self.alive &= ~(np.abs(dl) > self.dl_lim)
        w_alive = self.alive.astype(float)
        dvn = np.einsum("ij,ij->i", v[j] - v[i], u)
        dan = np.einsum("ij,ij->i", a[j] - a[i], u)
        k, c = self.k * w_alive, self.c * w_alive
        s = k * dl + c * dvn
        f = self._scatter(s[:, None] * u)
        sp_ = k * (dl + self.cx0 * dvn + self.cx1 * dan) + c * (dvn + self.cv * dan)
        g = self._scatter(sp_[:, None] * u)
        t1 = time.thread_time()
        w = self.a_k * k + self.a_c * c
        off = np.stack([w * u[:, 0] ** 2, w * u[:, 0] * u[:, 1], w * u[:, 1] ** 2], axis=1)
        diag = np.zeros((self.n, 3))
        diag[:, 0] = self.mass
        diag[:, 2] = self.mass
        for q in range(3):
            diag[:, q] += (np.bincount(i, off[:, q], minlength=self.n)
                           + np.bincount(j, off[:, q], minlength=self.n))
        vals = np.concatenate([diag[:, 0], diag[:, 1], diag[:, 1], diag[:, 2],
                               -off[:, 0], -off[:, 1], -off[:, 1], -off[:, 2],
                               -off[:, 0], -off[:, 1], -off[:, 1], -off[:, 2]])[self.keep]
        A = sp.coo_matrix((vals, (self.rows, self.cols)), shape=(self.nf, self.nf)).tocsr()
        t2 = time.thread_time()
        self.timers["forces"] += t1 - t0
        self.timers["assemble"] += t2 - t1
        return f, g, A

    def init(self, x, v):
        n = self.n
        self.x, self.v = x.copy(), v.copy()
        f, _, _ = self.evaluate(self.x, self.v, np.zeros((n, 2)))
        self.a = f / self.mass[:, None]
        self.a[self.pushed] = 0.0
        self.a_prev = self.a.copy()
        self.f, self.g, self.A = self.evaluate(self.x, self.v, self.a)

    def step(self):
        t0 = time.thread_time()
        dt, al = self.dt, self.alpha
        xt = self.x + dt * self.v + self.cx1 * self.a
        vt = self.v + self.cv * self.a
        b = (1 - al) * self.g + al * self.f
        a0 = 2 * self.a - self.a_prev
        self.a_prev = self.a
        bf = b.ravel()[self.free_dof]
        x0 = a0.ravel()[self.free_dof]
        M = sp.diags(1.0 / self.A.diagonal())
        it = [0]

        def cb(_):
            it[0] += 1
        t1 = time.thread_time()
        sol, info = spla.cg(self.A, bf, x0=x0, rtol=self.tol, atol=0.0, maxiter=500, M=M,
                            callback=cb)
        t2 = time.thread_time()
        if info != 0:
            raise RuntimeError(f"scipy cg did not converge (info {info})")
        self.cg_iterations += it[0]
        a = np.zeros(2 * self.n)
        a[self.free_dof] = sol
        self.a = a.reshape(self.n, 2)
        self.x = xt + self.beta * dt * dt * self.a
        self.v = vt + self.gamma * dt * self.a
        t3 = time.thread_time()
        self.f, self.g, self.A = self.evaluate(self.x, self.v, self.a)
        self.timers["cg"] += t2 - t1
        self.timers["rest"] += (t1 - t0) + (t3 - t2)
        return self


def _ours(scene):
    """A fresh Model + HHT stepper at the scene's initial state, as simulate() sets it up."""
    model = Model(scene, implicit=True)
    integ = simulate.make_integrator(scene, model)
    s = simulate.initial_state(scene, model)
    terms = integ.forces(s.x, s.v, s.f, step=0, t=0.0, terms=ForceTerms())
    model.refresh_candidates(s.x, force=True)
    integ.init(s, terms)
    return model, integ, s


def unbreakable(sheet):
    """A copy of ``sheet`` whose elements never break (dl_lim = inf): the failure check
    still runs every step, it just never fires."""
    from icelattice.sheet import Sheet
    return Sheet(positions_m=sheet.positions_m, mass_kg=sheet.mass_kg, role=sheet.role,
                 elements=sheet.elements, k_N_m=sheet.k_N_m, c_N_s_m=sheet.c_N_s_m,
                 l0_m=sheet.l0_m, dl_lim_m=np.full(sheet.n_elements, np.inf),
                 weak=sheet.weak, length_m=sheet.length_m, width_m=sheet.width_m,
                 spacing_m=sheet.spacing_m, thickness_m=sheet.thickness_m,
                 meta=dict(sheet.meta))


def part_c(cfg, sheet, repeats, quick):
    # no breaks here, so that both implementations run the very same scheme (what an
    # integrator does right after a break is a modelling choice that keeps evolving)
    sheet = unbreakable(sheet)
    sc = bu.scene_for(cfg, sheet, 0.5, integrator="hht", contact=False)
    n_steps = 60 if quick else 200
    pushed = Model(sc, implicit=True).pushed
    x_init = sheet.positions_m.copy()
    v_init = np.zeros_like(x_init)
    v_init[pushed, 0] = sc.velocity_m_s  # loading.initial_motion = edge

    def run_ours():
        model, integ, s = _ours(sc)
        terms = ForceTerms()
        with bu.Stopwatch() as sw:
            for st in range(1, n_steps + 1):
                terms = integ.step(s, st, terms)
        return sw.wall / n_steps, sw.cpu / n_steps

    np_models = {}

    def run_np(kind):
        def run():
            m = NumpyHHT(sheet, pushed, sc.dt_s, sc.alpha, sc.cg_tol, scatter=kind)
            m.init(x_init, v_init)
            for kk in m.timers:
                m.timers[kk] = 0.0
            with bu.Stopwatch() as sw:
                for _ in range(n_steps):
                    m.step()
            np_models[kind] = m
            return sw.wall / n_steps, sw.cpu / n_steps
        return run

    # correctness: the two implementations follow the same trajectory
    model, integ, s = _ours(sc)
    ref = NumpyHHT(sheet, pushed, sc.dt_s, sc.alpha, sc.cg_tol)
    ref.init(x_init, v_init)
    terms = ForceTerms()
    for st in range(1, n_steps + 1):
        terms = integ.step(s, st, terms)
        ref.step()
    disp = np.max(np.abs(s.x - sheet.positions_m))
    dev = np.max(np.abs(s.x - ref.x)) / disp
    nb_ours, nb_np = model.n_broken, int((~ref.alive).sum())
    it_ours = integ.cg_iterations / n_steps

    res = bu.interleave({"ours": run_ours, "np_bincount": run_np("bincount"),
                         "np_add_at": run_np("add.at")}, repeats)
    med = {kk: bu.median(bu.col(vv, 0)) for kk, vv in res.items()}
    cpu = {kk: bu.median(bu.col(vv, 1)) for kk, vv in res.items()}
    mb = np_models["bincount"]
    print(f"\n(c) straightforward numpy + scipy.sparse one-solve HHT step vs ours "
          f"(contact and lips off, unbreakable copy of the sheet, v = 0.5 m/s, {n_steps} steps "
          f"per run, {repeats} runs, cg_tol {sc.cg_tol:g})")
    print(f"    same trajectory: max |x_numpy - x_ours| = {dev:.1e} of the largest displacement "
          f"after {n_steps} steps; broken: ours {nb_ours}, numpy {nb_np}; CG it/step: ours "
          f"{it_ours:.2f} (block Jacobi), scipy {mb.cg_iterations / n_steps:.2f} (point Jacobi)")
    rows = []
    for kk, lab in (("ours", "ours: HHT.step (numba kernels + projected PCG)"),
                    ("np_bincount", "numpy (bincount) + coo->csr + scipy cg"),
                    ("np_add_at", "numpy (np.add.at) + coo->csr + scipy cg")):
        rows.append([lab, 1e6 * med[kk], med[kk] / med["ours"], 1e6 * cpu[kk],
                     cpu[kk] / cpu["ours"], bu.spread(bu.col(res[kk], 0))])
    print(bu.table(rows, ["implementation", "wall us/step", "x ours wall", "cpu us/step",
                          "x ours cpu", "spread"]))
    ns = n_steps
    print(f"    numpy (bincount) step, cpu us: element forces + g {1e6 * mb.timers['forces'] / ns:.0f}"
          f", matrix values + coo->csr {1e6 * mb.timers['assemble'] / ns:.0f}, scipy cg "
          f"{1e6 * mb.timers['cg'] / ns:.0f}, predictor/update {1e6 * mb.timers['rest'] / ns:.0f}")

    # direct factorisation of the same matrix vs our PCG
    model, integ, s = _ours(sc)
    terms = ForceTerms()
    solve_times = []
    orig = integ._solve

    def timed_solve(rhs, x):
        with bu.Stopwatch() as sw:
            it = orig(rhs, x)
        solve_times.append(sw.cpu)
        return it
    integ._solve = timed_solve
    for st in range(1, 101):
        terms = integ.step(s, st, terms)
    pcg_warm = bu.median(solve_times)
    warm_it = integ.cg_iterations / 100
    mat = model.matrix
    A = mat.to_scipy()
    free = np.repeat(~model.pushed, 2)
    Aff = A[free][:, free].tocsc()
    b = np.asarray(integ.b).ravel()[free]
    xcold = np.zeros_like(integ.b)
    rhs = integ.b.copy()
    cold_it = []

    def cold_pcg():
        xcold[:] = 0.0
        with bu.Stopwatch() as sw:
            it, _ = pcg(mat.diag, mat.off, mat.elements, model.ctype, model.cnorm, rhs, xcold,
                        sc.cg_tol, sc.cg_max_iter, integ.r, integ.z, integ.p, integ.q,
                        integ.dinv)
        cold_it.append(it)
        return sw.cpu
    lus = {}

    def factor(spec):
        def run():
            with bu.Stopwatch() as sw:
                lus[spec] = spla.splu(Aff, permc_spec=spec)
            return sw.cpu
        return run

    def tri_solve(spec):
        def run():
            lu = lus[spec]
            with bu.Stopwatch() as sw:
                for _ in range(10):
                    lu.solve(b)
            return sw.cpu / 10
        return run

    specs = ("COLAMD", "MMD_AT_PLUS_A")
    tasks = {f"factor {p}": factor(p) for p in specs}
    tasks.update({f"solve {p}": tri_solve(p) for p in specs})
    tasks["cold_pcg"] = cold_pcg
    for p in specs:
        factor(p)()
    rs = bu.interleave(tasks, repeats)
    md = {kk: bu.median(vv) for kk, vv in rs.items()}
    step_cpu = cpu["ours"]
    print(f"    direct solve of the same {Aff.shape[0]} x {Aff.shape[0]} free-DOF matrix "
          f"(nnz {Aff.nnz}) vs our PCG (cpu time; our whole HHT step = {1e6 * step_cpu:.0f} us):")
    rows = []
    for p in specs:
        lu = lus[p]
        rows.append([f"splu factorisation ({p}, nnz(L+U) {lu.L.nnz + lu.U.nnz})",
                     1e6 * md[f"factor {p}"], md[f"factor {p}"] / pcg_warm,
                     md[f"factor {p}"] / step_cpu])
        rows.append([f"  one solve with the factors ({p})", 1e6 * md[f"solve {p}"],
                     md[f"solve {p}"] / pcg_warm, md[f"solve {p}"] / step_cpu])
    rows.append([f"our PCG, warm start (median of 100 steps, {warm_it:.1f} it)",
                 1e6 * pcg_warm, 1.0, pcg_warm / step_cpu])
    rows.append([f"our PCG, cold start x = 0 ({int(np.median(cold_it))} it)",
                 1e6 * md["cold_pcg"], md["cold_pcg"] / pcg_warm, md["cold_pcg"] / step_cpu])
    print(bu.table(rows, ["solver", "cpu us", "x our PCG", "x our whole step"]))
    print("    The matrix changes every step (element directions, breaks): a direct solver "
          "would refactorise every step;")
    print("    even reusing the factors, one solve with them costs more than our warm PCG.")
    return med, md, pcg_warm


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and calls (about 1 min)")
    ap.add_argument("--repeats", type=int, default=None, help="interleaved repetitions "
                    "(default 9, --quick 7)")
    ap.add_argument("--parts", default="abc", help="which parts to run, e.g. 'ac'")
    args = ap.parse_args(argv)
    repeats = args.repeats or (7 if args.quick else 9)
    bu.header("bench_kernels: solver core on the paper's sheet (single core)")
    cfg, sheet = bu.paper_sheet()
    t0 = time.perf_counter()
    if "a" in args.parts:
        part_a(sheet, repeats, args.quick)
    if "b" in args.parts:
        part_b(cfg, sheet, repeats, args.quick)
    if "c" in args.parts:
        part_c(cfg, sheet, repeats, args.quick)
    print(f"\nbench_kernels done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
