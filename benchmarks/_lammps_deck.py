"""icelattice's scene as a LAMMPS BPM deck (data file + input script); no LAMMPS needed here.

:func:`map_scene` maps a :class:`icelattice.scene.Scene` onto LAMMPS's ``bond_style
bpm/spring`` (the elements), ``pair_style granular`` (crack lips between unbonded atoms) and
``fix wall/gran`` (the structure); :func:`write_data` and :func:`write_deck` write it out.
Units SI (LAMMPS ``units si``), 2D (``dimension 2``, atoms at z = 0).

The mapping, law by law (LAMMPS source 22 Jul 2025: ``src/BPM/bond_bpm_spring.cpp``,
``src/GRANULAR/``; docs ``bond_bpm_spring``, ``pair_granular``, ``fix_wall_gran``):

Elements -> bonds, exact. bpm/spring's force on atom i1 is ``[k (r0 - r) - gamma rhat.(v1 -
v2)] rhat`` with ``rhat = (x1 - x2)/r``, i.e. ``+(k (r - r0) + gamma (v2 - v1).u) u`` with
``u = (x2 - x1)/r``: our eq. 5 with ``k = k_e``, ``gamma = c_e``. It breaks when
``|r - r0| / r0 > eps_c``: ours when ``|l - l0| > dl_lim``, so ``eps_c = dl_lim / l0`` (the
same test to round-off, one division). ``r0`` is the distance at the first ``run``'s set-up:
the atoms start at the sheet's reference positions, so ``r0 = l0`` to round-off (our l0 is
that distance). ``smooth no`` (the default ``yes`` multiplies force and damping by
``1 - (strain/eps_c)^8``, which ours does not have) and ``normalize no`` (default; ``yes``
would divide by r0). Coefficients are per bond type, so each element is a bond type of its
own (``E`` types): k, c and dl_lim per element as sampled. What differs: on the step where
LAMMPS finds ``|e| > eps_c`` the bond gives no force already; ours closes that step with it
intact (a one-step difference in one bond's force, at each break).

Crack lips -> ``pair_style granular``, hooke normal + linear_nohistory tangential, between
atoms not joined by an intact bond (``special_bonds lj 0 1 1``: bonded pairs have no pair
force; a broken bond's pair gets one, BPM's ``update/special/bonds``). Our lip law
(docs/model.md section 7): ``fn = k_lip (d_c - r) + c_lip w`` (w the closing speed), no
force if ``fn <= 0``; friction ``min(mu_ice fn, m_red |v_t| / dt)`` against the relative
tangential velocity. Granular hooke: ``F_n = k_n delta + eta_n w`` with ``delta = R_i + R_j -
r``; ``limit_damping`` drops an attractive total, as ours; ``damping mass_velocity``:
``eta_n = eta_n0 m_eff``, ``m_eff = m_i m_j/(m_i + m_j)``; linear_nohistory tangential:
``min(mu F_n, x_gt eta_n |v_t|)``. So ``k_n = k_lip``, ``mu = mu_ice``, ``eta_n0 = c_lip /
m_nom`` (``m_nom`` the reduced mass of two regular nodes: normal damping exact for two regular
nodes, ``c_lip m_eff / m_nom`` for others: 0.3-1.3 x for boundary nodes), ``x_gt = m_nom / (dt
c_lip)``: then ``x_gt eta_n = m_eff / dt``, our cap, exactly for every pair. Atoms keep zero
angular velocity (``fix nve``, not ``nve/sphere``), so the contact-point velocity is the
centres' (ours: nodes have no rotation). What differs: the contact distance. Ours is per
pair (``f min(l0, l_break)`` for a broken element's lips, ``f h`` for never-joined nodes,
``f = contact.lip_distance_factor``); granular's is ``R_i + R_j``, per atom. A radius must
never put a pair in contact while bonded or at its break (an element broken in tension with
``l0 < f h`` would start in overlap, with a force ``k (f h - l)``, 10-30 % of k h), so
``R_i = (f / 2) min over i's elements of min(l0, l0 - dl_lim)`` (the element's contact
distance if it breaks in compression, the shorter of the two): every bonded pair has ``R_i +
R_j <= `` its contact distance, equal where both nodes' shortest element is this one;
:func:`contact_distance_ratio` gives the ratio per element (paper sheet: 0.49-1.0, median
0.83): LAMMPS's lips touch later than ours.

Structure -> ``fix wall/gran granular`` xplane (a penalty wall; ours is a hard constraint
with an active set, eqs. 8-15). A sphere touches the plane when its centre is within R of
it, so the face atoms share one radius ``R_face`` (the least of their radii above) and the
plane is at ``x_wall + R_face``: a face node touches where ours does (gap 0: at t = 0). Any
other atom reaching the wall later touches ``R_face - R_i`` early or late (a crushed face
only). Hooke normal ``k_w`` with the wall-contact frequency of the lightest face atom
``omega_w = wall_omega_dt / dt`` (default 0.5: 12.6 steps a period; velocity Verlet is stable
to omega dt < 2, and the lattice's own limit is 5.4 dt here), ``k_w = m_min omega_w^2``;
``damping mass_velocity`` with ``eta_n0 = omega_w`` (damping ratio 0.5 for the lightest face
atom, 0.5 sqrt(m / m_min) for the others: a caught node stops within a period; ours removes
the normal velocity at once, the impact loss), tangential linear_nohistory with ``x_gt = 1 /
(dt eta_n0)``: ``min(mu_structure F_n, m_i |v_t| / dt)``, the force that stops the slip in one
step, in place of our stick constraint (eq. 14), Coulomb ``mu_structure F_n`` when slipping
(eq. 15). What the penalty changes, derived: each face atom sinks ``F_i / k_w`` into the wall;
under a quasi-static load (many wave transits) the sheet (axial stiffness ``K_s ~ C W / L``, C = eq. 3's
modulus) and the wall (``n_face k_w``) act in series, so the wall force is lower by the
fraction :func:`penalty_force_deficit` ``~ K_s / (n_face k_w)`` (paper scene: 1.7e-3).

Loading: the pushed edge (role pushed) moves at ``(v, 0)`` (``fix move linear v 0 0``, x
and y prescribed as our FULLY_FIXED edge), the others start at rest (``loading.initial_motion:
edge``; ``sheet`` gives every atom v). Time step ``dt`` = ours, the same number of steps,
velocity Verlet (``fix nve``: forces at ``x_{n+1}`` and the half-step velocity, as our
explicit scheme). Output every ``record_every`` steps (thermo): step, time, the wall's
normal force (``-sum f_x`` of the wall on the atoms, ``contacts``) and the broken bonds
(``E - sum nbond/atom / 2``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: atom types of the data file
TYPE_FREE, TYPE_PUSHED, TYPE_FACE = 1, 2, 3


@dataclass
class LammpsScene:
    """A scene's LAMMPS parameters. Node arrays (N,), element arrays (E,), SI units."""

    positions_m: np.ndarray  # (N, 2) reference positions
    mass_kg: np.ndarray
    radius_m: np.ndarray
    atom_type: np.ndarray  # TYPE_FREE / TYPE_PUSHED / TYPE_FACE
    bonds: np.ndarray  # (E, 2) 0-based node indices
    k_N_m: np.ndarray
    eps_c: np.ndarray  # dl_lim / l0
    gamma_N_s_m: np.ndarray
    l0_m: np.ndarray
    k_lip_N_m: float
    lip_eta_n0_1_s: float
    lip_x_gt: float
    mu_ice: float
    wall_x_m: float  # the plane (atom centres touch at wall_x_m - R)
    wall_k_N_m: float
    wall_eta_n0_1_s: float
    wall_x_gt: float
    mu_structure: float
    velocity_m_s: float
    initial_motion: str
    dt_s: float
    n_steps: int
    record_every: int
    skin_m: float

    @property
    def n_atoms(self) -> int:
        return int(self.positions_m.shape[0])

    @property
    def n_bonds(self) -> int:
        return int(self.bonds.shape[0])


def _compression_break_length(sheet) -> np.ndarray:
    """(E,) the length at which each element breaks in compression, ``l0 - dl_lim`` (m); l0
    where ``dl_lim >= l0`` (it cannot: its lips come from a tension break, at ``f l0``)."""
    l0, dl = sheet.l0_m, sheet.dl_lim_m
    return np.where(dl < l0, l0 - dl, l0)


def lip_radii(sheet, lip_distance_factor: float) -> np.ndarray:
    """Per-atom radius (N,), m: ``(f/2) min over the node's elements of min(l0, l0 - dl_lim)``,
    the face nodes set to the least of theirs (one radius for the wall; see the module
    docstring). Every bonded pair then has ``R_i + R_j <=`` its element's contact distance."""
    from icelattice.sheet import ROLE_FACE

    lim = 0.5 * lip_distance_factor * _compression_break_length(sheet)
    r = np.full(sheet.n_nodes, np.inf)
    np.minimum.at(r, sheet.elements[:, 0], lim)
    np.minimum.at(r, sheet.elements[:, 1], lim)
    if not np.isfinite(r).all():
        raise ValueError("lip_radii: a node without elements has no radius")
    face = sheet.role == ROLE_FACE
    if face.any():
        r[face] = r[face].min()
    return r


def contact_distance_ratio(sheet, radius_m: np.ndarray, lip_distance_factor: float):
    """(E,) LAMMPS's contact distance ``R_i + R_j`` over ours for each element's lips after a
    compression break, ``f min(l0, l0 - dl_lim)`` (<= 1 by :func:`lip_radii`)."""
    el = sheet.elements
    ours = lip_distance_factor * _compression_break_length(sheet)
    return (radius_m[el[:, 0]] + radius_m[el[:, 1]]) / ours


def penalty_force_deficit(scene, lm: "LammpsScene", modulus_Pa: float) -> float:
    """Fraction by which the penalty wall lowers the quasi-static wall force: ``K_s / (K_s +
    K_w)``, ``K_s = C t W / L`` the sheet's axial stiffness (C = ``modulus_Pa``), ``K_w`` the
    face atoms' wall springs in parallel (the series compliance of the two)."""
    sh = scene.sheet
    k_s = modulus_Pa * sh.thickness_m * sh.width_m / sh.length_m
    k_w = lm.wall_k_N_m * int((lm.atom_type == TYPE_FACE).sum())
    return k_s / (k_s + k_w)


def map_scene(scene, *, n_steps: int | None = None, wall_omega_dt: float = 0.5) -> LammpsScene:
    """The LAMMPS parameters of ``scene`` (a plane wall, rigid: ``structure.kind: wall``,
    ``mount: rigid``), ``n_steps`` steps (default: to the scene's end time, as ``simulate``)."""
    from icelattice.sheet import ROLE_FACE, ROLE_PUSHED

    st = scene.structure
    if st.kind != "wall" or scene.mount != "rigid":
        raise ValueError(f"map_scene: structure.kind must be 'wall' with mount 'rigid' (a plane "
                         f"wall/gran), got kind {st.kind!r}, mount {scene.mount!r}")
    normal = np.asarray(st.normals[0], dtype=float)
    if not np.allclose(normal, [-1.0, 0.0]):
        raise ValueError(f"map_scene: the wall's normal must be (-1, 0), got {normal}")
    sh = scene.sheet
    dt = float(scene.dt_s)
    if n_steps is None:
        n_steps = int(math.ceil(scene.end_time_s / dt - 1e-9))
    f = float(scene.lip_distance_factor)
    radius = lip_radii(sh, f)
    atype = np.full(sh.n_nodes, TYPE_FREE, dtype=np.int64)
    atype[sh.role == ROLE_FACE] = TYPE_FACE
    atype[sh.role == ROLE_PUSHED] = TYPE_PUSHED
    face = atype == TYPE_FACE
    if not face.any():
        raise ValueError("map_scene: the sheet has no face nodes (role face) for the wall")
    r_face = float(radius[face][0])
    h = sh.spacing_m
    # the reduced mass of two regular nodes (as scene.build_scene's nominal dashpot)
    rho = float(sh.mass_kg.sum() / (sh.length_m * sh.width_m * sh.thickness_m))
    m_nom = 0.5 * rho * sh.thickness_m * (math.sqrt(3.0) / 2.0) * h * h
    c_lip = float(scene.c_lip_N_s_m)
    lip_eta = c_lip / m_nom
    omega_w = wall_omega_dt / dt
    m_face_min = float(sh.mass_kg[face].min())
    return LammpsScene(
        positions_m=sh.positions_m.copy(), mass_kg=sh.mass_kg.copy(), radius_m=radius,
        atom_type=atype, bonds=sh.elements.astype(np.int64), k_N_m=sh.k_N_m.copy(),
        eps_c=sh.dl_lim_m / sh.l0_m, gamma_N_s_m=sh.c_N_s_m.copy(), l0_m=sh.l0_m.copy(),
        k_lip_N_m=float(scene.k_lip_N_m), lip_eta_n0_1_s=lip_eta,
        lip_x_gt=1.0 / (dt * lip_eta), mu_ice=float(scene.mu_ice),
        wall_x_m=float(st.segments_m[0, 0, 0]) + r_face,
        wall_k_N_m=m_face_min * omega_w * omega_w, wall_eta_n0_1_s=omega_w,
        wall_x_gt=1.0 / (dt * omega_w), mu_structure=float(scene.mu_structure),
        velocity_m_s=float(scene.velocity_m_s), initial_motion=scene.initial_motion,
        dt_s=dt, n_steps=int(n_steps), record_every=int(scene.record_every),
        skin_m=float(scene.lip_skin_m))


def sphere_density(mass_kg: np.ndarray, radius_m: np.ndarray) -> np.ndarray:
    """The data file's density column: LAMMPS's sphere styles set ``rmass = density * 4/3 pi
    R^3`` (also in 2D, checked with ``set ... density``), so ``density = m / (4/3 pi R^3)``."""
    return mass_kg / (4.0 / 3.0 * math.pi * radius_m ** 3)


def write_data(path, lm: LammpsScene) -> Path:
    """The ``read_data`` file of ``lm`` (atom_style bpm/sphere: ``id mol type diameter
    density x y z``; bond e + 1 of type e + 1, one type per element: its coefficients are
    :func:`write_bond_coeffs`'). Values in ``%.17g`` (round-trip exact)."""
    path = Path(path)
    x = lm.positions_m
    lo, hi = x.min(axis=0), x.max(axis=0)
    pad = 2.0 * float(lm.radius_m.max())
    xhi = max(hi[0] + pad, lm.wall_x_m + pad)
    dens = sphere_density(lm.mass_kg, lm.radius_m)
    out = [f"icelattice sheet as LAMMPS BPM ({lm.n_atoms} atoms, {lm.n_bonds} bonds)", "",
           f"{lm.n_atoms} atoms", f"{lm.n_bonds} bonds", "3 atom types",
           f"{lm.n_bonds} bond types", "",
           f"{lo[0] - pad:.17g} {xhi:.17g} xlo xhi",
           f"{lo[1] - pad:.17g} {hi[1] + pad:.17g} ylo yhi", "-0.5 0.5 zlo zhi", "",
           "Atoms # bpm/sphere", ""]
    out += [f"{i + 1} 1 {lm.atom_type[i]} {2.0 * lm.radius_m[i]:.17g} {dens[i]:.17g} "
            f"{x[i, 0]:.17g} {x[i, 1]:.17g} 0" for i in range(lm.n_atoms)]
    out += ["", "Bonds", ""]
    out += [f"{e + 1} {e + 1} {lm.bonds[e, 0] + 1} {lm.bonds[e, 1] + 1}"
            for e in range(lm.n_bonds)]
    path.write_text("\n".join(out) + "\n")
    return path


def write_bond_coeffs(path, lm: LammpsScene) -> Path:
    """``bond_coeff type k eps_c gamma`` of every bond type (= element), the deck's include
    file: bpm/spring needs the box (read_data) before ``bond_style``, and read_data a bond
    style before a Bond Coeffs section, so the coefficients follow read_data."""
    path = Path(path)
    path.write_text("".join(f"bond_coeff {e + 1} {lm.k_N_m[e]:.17g} {lm.eps_c[e]:.17g} "
                            f"{lm.gamma_N_s_m[e]:.17g}\n" for e in range(lm.n_bonds)))
    return path


def deck_lines(lm: LammpsScene, data_file, coeff_file, *, run: bool = True) -> list[str]:
    """The input script of ``lm`` reading ``data_file`` and including ``coeff_file`` (the
    ``run`` line last, if ``run``)."""
    v = lm.velocity_m_s
    lines = [
        "# icelattice scene as LAMMPS BPM (benchmarks/_lammps_deck.py)",
        "units           si",
        "dimension       2",
        "boundary        s s p",
        "atom_style      bpm/sphere",
        "atom_modify     map array",
        "newton          on off",
        "comm_modify     vel yes",
        "special_bonds   lj 0.0 1.0 1.0 coul 1.0 1.0 1.0",
        f"read_data       {data_file}",
        "bond_style      bpm/spring smooth no",
        f"include         {coeff_file}",
        "group           pushed type 2",
        "group           mobile subtract all pushed",
        "pair_style      granular",
        f"pair_coeff      * * hooke {lm.k_lip_N_m:.17g} {lm.lip_eta_n0_1_s:.17g} tangential "
        f"linear_nohistory {lm.lip_x_gt:.17g} {lm.mu_ice:.17g} damping mass_velocity "
        f"limit_damping",
        f"neighbor        {lm.skin_m:.17g} bin",
        "neigh_modify    every 1 delay 0 check yes",
        f"fix             wall all wall/gran granular hooke {lm.wall_k_N_m:.17g} "
        f"{lm.wall_eta_n0_1_s:.17g} tangential linear_nohistory {lm.wall_x_gt:.17g} "
        f"{lm.mu_structure:.17g} damping mass_velocity limit_damping "
        f"xplane NULL {lm.wall_x_m:.17g} contacts",
        "fix             integ mobile nve",
        f"fix             push pushed move linear {v:.17g} 0.0 0.0",
        "fix             twod all enforce2d",
    ]
    if lm.initial_motion == "sheet":
        lines.append(f"velocity        all set {v:.17g} 0.0 0.0")
    else:
        lines.append(f"velocity        pushed set {v:.17g} 0.0 0.0")
    lines += [
        "compute         fwall all reduce sum f_wall[2]",
        "compute         nbond all nbond/atom",
        "compute         nbonds all reduce sum c_nbond",
        "variable        fn equal -c_fwall",
        f"variable        broken equal {lm.n_bonds}-c_nbonds/2",
        f"timestep        {lm.dt_s:.17g}",
        "thermo_style    custom step time v_fn v_broken",
        "thermo_modify   norm no lost ignore lost/bond ignore format float %.12g",
        f"thermo          {lm.record_every}",
    ]
    if run:
        lines.append(f"run             {lm.n_steps}")
    return lines


def write_deck(directory, lm: LammpsScene) -> Path:
    """``ice.data``, ``bond_coeffs.in`` and the input script ``in.ice`` of ``lm`` in
    ``directory`` (run it there: ``lmp -in in.ice``); returns the script's path."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    write_data(d / "ice.data", lm)
    write_bond_coeffs(d / "bond_coeffs.in", lm)
    deck = d / "in.ice"
    deck.write_text("\n".join(deck_lines(lm, d / "ice.data", d / "bond_coeffs.in")) + "\n")
    return deck


def parse_thermo(log_text: str) -> np.ndarray:
    """The thermo rows ``(step, time_s, force_normal_N, n_broken)`` (R, 4) of a LAMMPS log
    written by :func:`deck_lines`' thermo_style."""
    rows = []
    on = False
    for line in log_text.splitlines():
        s = line.split()
        if s[:4] == ["Step", "Time", "v_fn", "v_broken"]:
            on = True
            continue
        if on:
            if line.startswith("Loop time"):
                on = False
                continue
            try:
                rows.append([float(t) for t in s[:4]])
            except ValueError:
                continue  # a warning line inside the table
    return np.array(rows, dtype=float).reshape(-1, 4)


def loop_time(log_text: str) -> float:
    """LAMMPS's own ``Loop time of X on 1 procs`` (s) of the last run in ``log_text``."""
    t = float("nan")
    for line in log_text.splitlines():
        if line.startswith("Loop time of "):
            t = float(line.split()[3])
    return t
