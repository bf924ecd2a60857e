"""icelattice (explicit, HHT) against LAMMPS BPM on the paper's scene, in one process.

The same sheet (``sampling.sample_sheet(config.defaults(), seed)``, the paper's 70 m x 40 m,
h = 1 m sheet) and scene (``scene.build_scene``: v = 0.1 m/s by default, gap 0, dt = T_crit/10,
to 2.5 m of edge travel = 26,065 steps, a history row every 10 steps) are written as a
LAMMPS deck (``_lammps_deck``: elements as ``bond_style bpm/spring`` bonds, one bond type per
element with its k, c and dl_lim; crack lips as ``pair_style granular`` between unbonded
atoms; the wall as a frictional ``fix wall/gran`` plane; the mapping and what differs are
that module's docstring) and run through the ``lammps`` Python module, serial, one thread.

1. Elastic check (``--elastic-steps``, default 2,000 steps = 1.9 s: the compression wave
   reaches the wall at 0.67 s and comes back): the same sheet made unbreakable (dl_lim =
   10 l0 in both codes, so no lips either): wall force history of LAMMPS against icelattice
   explicit (and HHT, for scale), against the penalty wall's predicted deficit.
2. Timing: LAMMPS's ``run N`` (thread CPU and wall time around ``lmp.command("run N")``, and
   LAMMPS's own "Loop time"), icelattice explicit and HHT (``simulate``: the stepping loop's
   wall time, ``summary["runtime_s"]``, and its thread CPU time, ``_benchutil.run_simulation``;
   set-up, numba dispatch and I/O excluded in both codes), the same scene and steps,
   interleaved (order rotated each round) after a discarded warm-up round, min and median of
   ``--repeats``. Ratios LAMMPS / explicit and HHT / LAMMPS.
3. Physics of the timed runs: peak recorded wall force and its time, time of the first
   break, broken elements at the end, each code (recorded rows, every ``record_every`` steps,
   in both).

Without LAMMPS it prints one line and exits with code 2 (nothing was measured: a script or
person collecting measurements must not take it for a result; 1 stays a crash).
Install (not a project dependency): ``pip install lammps`` (PyPI's wheel, 22 Jul 2025, has BPM
and GRANULAR); it links MPICH as ``libmpi.so.12``: on Debian ``apt-get install libmpich12`` and
a directory with ``libmpi.so.12 -> /usr/lib/x86_64-linux-gnu/libmpich.so.12`` on
``LD_LIBRARY_PATH``.

Run:  LD_LIBRARY_PATH=/tmp/mpishim python benchmarks/bench_lammps.py [--repeats 3]
      [--steps N] [--velocity 0.1] [--seed 1] [--elastic-steps 2000] [--deck-dir DIR]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchutil as bu  # noqa: E402  (sets single-thread env before numpy)

import numpy as np  # noqa: E402

import _lammps_deck as ld  # noqa: E402

EXIT_NO_LAMMPS = 2


def lammps_factory():
    """``lammps.lammps`` if it can be imported and started, else print why and exit 2."""
    try:
        from lammps import lammps
    except ImportError as exc:
        print(f"bench_lammps: not run, nothing measured: the Python module 'lammps' is not "
              f"importable ({exc}); pip install lammps (see the docstring)")
        sys.exit(EXIT_NO_LAMMPS)
    try:
        lmp = lammps(cmdargs=["-nocite", "-log", "none", "-screen", "none"])
        version = lmp.version()
        ok = all(lmp.has_style(c, s) for c, s in (("bond", "bpm/spring"),
                                                   ("pair", "granular"),
                                                   ("fix", "wall/gran")))
        lmp.close()
    except OSError as exc:
        print(f"bench_lammps: not run, nothing measured: LAMMPS does not start ({exc}); its "
              f"wheel links MPICH as libmpi.so.12: put a libmpi.so.12 -> libmpich.so.12 "
              f"link on LD_LIBRARY_PATH")
        sys.exit(EXIT_NO_LAMMPS)
    if not ok:
        print("bench_lammps: not run, nothing measured: this LAMMPS lacks bond bpm/spring, "
              "pair granular or fix wall/gran (packages BPM, GRANULAR)")
        sys.exit(EXIT_NO_LAMMPS)
    return lammps, version


class LammpsRun:
    """One LAMMPS instance per run of ``lm`` (deck files in ``directory``)."""

    def __init__(self, lammps, lm: ld.LammpsScene, directory: Path, tag: str):
        self.lammps, self.lm, self.dir, self.tag = lammps, lm, Path(directory), tag
        ld.write_deck(self.dir, lm)
        self.count = 0
        self.history = None
        self.loop_time = float("nan")

    def __call__(self):
        self.count += 1
        log = self.dir / f"log.{self.tag}.{self.count}.lammps"
        lmp = self.lammps(cmdargs=["-nocite", "-log", str(log), "-screen", "none"])
        try:
            for line in ld.deck_lines(self.lm, self.dir / "ice.data",
                                      self.dir / "bond_coeffs.in", run=False):
                lmp.command(line)
            if self.count == 1:
                self._check(lmp)
            with bu.Stopwatch() as sw:
                lmp.command(f"run {self.lm.n_steps}")
        finally:
            lmp.close()
        text = log.read_text()
        self.history = ld.parse_thermo(text)
        self.loop_time = ld.loop_time(text)
        return sw.wall, sw.cpu, self.loop_time

    def _check(self, lmp):
        """The data file as LAMMPS read it: masses and radii per atom id."""
        n = self.lm.n_atoms
        tag = np.ctypeslib.as_array(lmp.extract_atom("id"), shape=(n,)).astype(np.int64) - 1
        m = np.ctypeslib.as_array(lmp.extract_atom("rmass"), shape=(n,))
        r = np.ctypeslib.as_array(lmp.extract_atom("radius"), shape=(n,))
        em = np.abs(m - self.lm.mass_kg[tag]).max() / self.lm.mass_kg.max()
        er = np.abs(r - self.lm.radius_m[tag]).max()
        if lmp.get_natoms() != n or lmp.extract_global("nbonds") != self.lm.n_bonds \
                or em > 1e-12 or er > 1e-12:
            raise RuntimeError(f"bench_lammps: LAMMPS read {lmp.get_natoms()} atoms, "
                               f"{lmp.extract_global('nbonds')} bonds (want {n}, "
                               f"{self.lm.n_bonds}); mass error {em:.1e}, radius {er:.1e}")


def ours_task(scene, n_steps, info, key):
    def task():
        r, cpu = bu.run_simulation(scene, n_steps=n_steps)
        info[key] = r
        return r.summary["runtime_s"], cpu, float("nan")
    return task


def history_of(result) -> np.ndarray:
    """(step, time_s, force_normal_N, n_broken) rows of an icelattice run."""
    h = result.history
    return h[["step", "time_s", "force_normal_N", "n_broken"]].to_numpy(dtype=float)


def physics_row(name, hist):
    f, t, nb = hist[:, 2], hist[:, 1], hist[:, 3]
    k = int(np.argmax(f))
    first = np.nonzero(nb > 0)[0]
    return [name, f[k] / 1e6, t[k], t[first[0]] if first.size else float("nan"),
            int(nb[-1]), f[-1] / 1e6]


def elastic_check(lammps, cfg, sheet, velocity, n_steps, directory, wall_omega_dt):
    """Wall force of an unbreakable copy of ``sheet``: LAMMPS vs icelattice explicit / HHT."""
    tough = replace(sheet, dl_lim_m=10.0 * sheet.l0_m)
    runs = {}
    for integ in ("explicit", "hht"):
        r = bu.run_simulation(bu.scene_for(cfg, tough, velocity, integrator=integ),
                              n_steps=n_steps)[0]
        runs[integ] = history_of(r)
    sc = bu.scene_for(cfg, tough, velocity, integrator="explicit")
    lm = ld.map_scene(sc, n_steps=n_steps, wall_omega_dt=wall_omega_dt)
    lr = LammpsRun(lammps, lm, directory, "elastic")
    lr()
    lh = lr.history
    ex, hh = runs["explicit"], runs["hht"]
    n = min(len(lh), len(ex), len(hh))
    fl, fe, fh = lh[:n, 2], ex[:n, 2], hh[:n, 2]
    scale = max(fe.max(), 1.0)
    t = ex[:n, 1]
    late = t > 0.5 * t[n - 1]  # the wave has reached the wall and come back
    arrival = t[np.argmax(fe > 0.01 * scale)]  # the compression wave reaches the wall
    after = t > arrival + 0.1
    modulus = float(cfg["material"]["youngs_modulus_Pa"])
    deficit = ld.penalty_force_deficit(sc, lm, modulus)
    print(f"\n1. elastic check: the sheet unbreakable (dl_lim = 10 l0 in both codes), "
          f"{n_steps} steps to t = {n_steps * sc.dt_s:.3f} s, v = {velocity} m/s, force every "
          f"{sc.record_every} steps")
    def row(name, fo):
        d = np.abs(fo - fe)
        return [name, d.max() / scale, t[np.argmax(d)], d[after].max() / scale if after.any()
                else float("nan"), np.mean(fo[late]) / np.mean(fe[late]) - 1.0, fo.max() / 1e6]
    rows = [row("LAMMPS BPM - icelattice explicit", fl),
            row("icelattice HHT - icelattice explicit", fh),
            ["icelattice explicit", 0.0, float("nan"), 0.0, 0.0, fe.max() / 1e6]]
    print(bu.table(rows, ["wall force", "max |dF| / max F", "at t s",
                          f"same, t > {arrival + 0.1:.2f} s", "mean F ratio - 1 (2nd half)",
                          "max F (MN)"]))
    print(f"    the compression wave reaches the wall at t = {arrival:.3f} s (F > 1 % of max)")
    print(f"    penalty wall: k_w = {lm.wall_k_N_m:.3e} N/m per atom "
          f"({int((lm.atom_type == ld.TYPE_FACE).sum())} face atoms); predicted quasi-static "
          f"deficit K_s / (K_s + K_w) = {deficit:.2e} (K_s = C t W / L, C = {modulus:.3g} Pa)")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds (default 3)")
    ap.add_argument("--steps", type=int, default=None,
                    help="steps of the timed runs (default: the scene's, 26,065 at 0.1 m/s)")
    ap.add_argument("--velocity", type=float, default=0.1, help="ice velocity, m/s")
    ap.add_argument("--seed", type=int, default=1, help="sheet seed (sample_sheet)")
    ap.add_argument("--elastic-steps", type=int, default=2000,
                    help="steps of the unbreakable-sheet check (0: skip)")
    ap.add_argument("--wall-omega-dt", type=float, default=0.5,
                    help="LAMMPS wall stiffness: omega dt of the lightest face atom on it "
                         "(default 0.5; the penalty's force lag scales as 1/omega^2)")
    ap.add_argument("--deck-dir", default=None,
                    help="write the decks and logs here (default: a temporary directory)")
    args = ap.parse_args(argv)
    lammps, version = lammps_factory()
    bu.header("bench_lammps: icelattice explicit and HHT against LAMMPS BPM, the paper's "
              "scene, one process, single core")
    print(f"command: python benchmarks/bench_lammps.py {' '.join(argv or sys.argv[1:])}".rstrip())
    print(f"LAMMPS {version} (Python module), serial, OMP_NUM_THREADS=1")
    cfg, sheet = bu.paper_sheet(args.seed)
    tmp = None
    if args.deck_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench_lammps_")
        root = Path(tmp.name)
    else:
        root = Path(args.deck_dir)
    try:
        _run(args, lammps, cfg, sheet, root)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _run(args, lammps, cfg, sheet, root):
    v = args.velocity
    sx = bu.scene_for(cfg, sheet, v, integrator="explicit")
    sh = bu.scene_for(cfg, sheet, v, integrator="hht")
    n_steps = args.steps or int(np.ceil(sx.end_time_s / sx.dt_s - 1e-9))
    lm = ld.map_scene(sx, n_steps=n_steps, wall_omega_dt=args.wall_omega_dt)
    ratio = ld.contact_distance_ratio(sheet, lm.radius_m, sx.lip_distance_factor)
    print(f"sheet seed {args.seed}: {sheet.n_nodes} nodes (atoms), {sheet.n_elements} elements "
          f"(bonds, one type each); v = {v} m/s, dt = {sx.dt_s:.6e} s (T_crit/"
          f"{sx.t_crit_s / sx.dt_s:.3g}), {n_steps} steps to t = {n_steps * sx.dt_s:.4f} s, "
          f"a row every {sx.record_every} steps")
    print(f"LAMMPS mapping: atom radii {lm.radius_m.min():.3f}-{lm.radius_m.max():.3f} m "
          f"(face {lm.radius_m[lm.atom_type == ld.TYPE_FACE][0]:.3f} m, wall plane at x = "
          f"{lm.wall_x_m:.4f} m); lip contact distance LAMMPS / ours per element (after a "
          f"compression break): min {ratio.min():.2f}, median {np.median(ratio):.2f}, "
          f"max {ratio.max():.2f}; lips k_n {lm.k_lip_N_m:.4e} N/m, eta_n0 "
          f"{lm.lip_eta_n0_1_s:.4g} 1/s, x_gt {lm.lip_x_gt:.4g}, mu {lm.mu_ice}; wall k_n "
          f"{lm.wall_k_N_m:.4e} N/m, eta_n0 {lm.wall_eta_n0_1_s:.4g} 1/s, x_gt "
          f"{lm.wall_x_gt:.4g}, mu {lm.mu_structure}")
    if args.elastic_steps > 0:
        elastic_check(lammps, cfg, sheet, v, args.elastic_steps, root / "elastic",
                      args.wall_omega_dt)
    info = {}
    lr = LammpsRun(lammps, lm, root / "paper", "paper")
    tasks = {"LAMMPS BPM": lr, "icelattice explicit": ours_task(sx, n_steps, info, "explicit"),
             "icelattice HHT": ours_task(sh, n_steps, info, "hht")}
    res = bu.interleave(tasks, args.repeats, warmup=1, verbose=True)
    for key in ("explicit", "hht"):
        if info[key].summary["n_steps"] != n_steps or info[key].status != "ok":
            raise RuntimeError(f"icelattice {key}: {info[key].summary['n_steps']} steps, "
                               f"status {info[key].status} (want {n_steps}, ok)")
    if int(lr.history[-1, 0]) != n_steps:
        raise RuntimeError(f"LAMMPS ended at step {lr.history[-1, 0]:.0f}, want {n_steps}")
    print(f"\n2. timing: {args.repeats} interleaved rounds after a discarded warm-up round; "
          f"stepping only (LAMMPS: around `run {n_steps}`; icelattice: simulate's loop)")
    rows = []
    for name, vals in res.items():
        w, c = bu.col(vals, 0), bu.col(vals, 1)
        lt = bu.col(vals, 2)
        rows.append([name, min(w), bu.median(w), min(c), bu.median(c),
                     1e6 * min(c) / n_steps, min(lt) if name == "LAMMPS BPM" else float("nan"),
                     bu.spread(c)])
    print(bu.table(rows, ["task", "wall min s", "wall median s", "cpu min s", "cpu median s",
                          "cpu us/step (min)", "LAMMPS Loop time min s", "cpu spread"]))
    mn = {r[0]: (r[1], r[3]) for r in rows}
    md = {r[0]: (r[2], r[4]) for r in rows}
    lam, exp_, hht = "LAMMPS BPM", "icelattice explicit", "icelattice HHT"
    for label, a, b in (("LAMMPS / explicit", lam, exp_), ("HHT / LAMMPS", hht, lam),
                        ("HHT / explicit", hht, exp_)):
        print(f"    {label:<18}: cpu min {mn[a][1] / mn[b][1]:.2f}, cpu median "
              f"{md[a][1] / md[b][1]:.2f}, wall min {mn[a][0] / mn[b][0]:.2f}, wall median "
              f"{md[a][0] / md[b][0]:.2f}")
    print(f"    targets (issue 9): LAMMPS / explicit >= 2; HHT / LAMMPS <= 1.5; HHT CG "
          f"iterations per step {info['hht'].summary['solver_iterations_per_step']:.2f}")
    print(f"\n3. physics of the timed runs (recorded rows, every {sx.record_every} steps): "
          f"wall force history, breaks")
    prow = [physics_row("LAMMPS BPM", lr.history),
            physics_row("icelattice explicit", history_of(info["explicit"])),
            physics_row("icelattice HHT", history_of(info["hht"]))]
    print(bu.table(prow, ["code", "peak force MN", "time of peak s", "first break s",
                          "broken at end", "final force MN"]))
    for key in ("explicit", "hht"):
        s = info[key].summary
        print(f"    icelattice {key} summary (every step): peak {s['peak_force_N'] / 1e6:.4f} "
              f"MN at {s['time_of_peak_s']:.4f} s, {s['n_broken']} broken, energy residual "
              f"{100 * s['energy_residual_rel']:.3f} % of the work")
    f_lmp = sx.lip_distance_factor * float(np.median(ratio))
    sv = bu.scene_for(cfg, sheet, v, integrator="explicit",
                      overrides=[f"contact.lip_distance_factor={f_lmp!r}"])
    info["explicit, LAMMPS's lip distance"] = bu.run_simulation(sv, n_steps=n_steps)[0]
    print(bu.table([physics_row(f"icelattice explicit, lip_distance_factor {f_lmp:.3f}",
                                history_of(info["explicit, LAMMPS's lip distance"]))],
                   ["untimed: ours with LAMMPS's median lip contact distance", "peak force MN",
                    "time of peak s", "first break s", "broken at end", "final force MN"]))
    grid = lr.history[:, 1]
    for key in ("explicit", "hht", "explicit, LAMMPS's lip distance"):
        h = history_of(info[key])
        n = min(len(h), len(grid))
        d = np.abs(h[:n, 2] - lr.history[:n, 2])
        bad = np.nonzero(d > 0.05 * max(h[:n, 2].max(), 1.0))[0]
        print(f"    LAMMPS vs icelattice {key}: force histories within 5 % of the peak until "
              f"t = {grid[bad[0]] if bad.size else grid[n - 1]:.3f} s; mean force over the run "
              f"{np.mean(lr.history[:n, 2]) / 1e6:.4f} vs {np.mean(h[:n, 2]) / 1e6:.4f} MN")


if __name__ == "__main__":
    main()
