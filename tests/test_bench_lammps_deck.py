"""The LAMMPS deck writer of benchmarks/bench_lammps.py (benchmarks/_lammps_deck.py), without
LAMMPS: the data file holds the sheet (atoms, masses, bonds, rest lengths) and the bond
coefficients and contact parameters are the mapping its docstring derives."""
import math
import sys

import numpy as np
import pytest
from _benchmarks import BENCH, import_benchmark

from icelattice import config, sampling, scene
from icelattice.sheet import ROLE_FACE, ROLE_PUSHED


@pytest.fixture(scope="module")
def ld():
    return import_benchmark("_lammps_deck")


@pytest.fixture(scope="module")
def case(ld, tmp_path_factory):
    cfg = config.resolve_config({"sheet": {"length_m": 12.0, "width_m": 8.0}},
                                ["solver.integrator=explicit"])
    sheet = sampling.sample_sheet(cfg, 3)
    sc = scene.build_scene(cfg, sheet, 0.3)
    lm = ld.map_scene(sc)
    d = tmp_path_factory.mktemp("deck")
    deck = ld.write_deck(d, lm)
    return sheet, sc, lm, d, deck


def _sections(text):
    """Header counts and the rows of each section of a LAMMPS data file."""
    lines = text.splitlines()
    head, sec, cur = {}, {}, None
    for line in lines[1:]:
        s = line.split("#")[0].split()
        if not s:
            continue
        if s[0] in ("Atoms", "Bonds"):
            cur = s[0]
            sec[cur] = []
        elif cur is None:
            head[" ".join(s[1:])] = s[0]
        else:
            sec[cur].append([float(t) for t in s])
    return head, {k: np.array(v) for k, v in sec.items()}


def test_data_file_holds_the_sheet(ld, case):
    sheet, sc, lm, d, _ = case
    head, sec = _sections((d / "ice.data").read_text())
    n, e = sheet.n_nodes, sheet.n_elements
    assert int(head["atoms"]) == n and int(head["bonds"]) == e
    assert int(head["bond types"]) == e  # one type per element: its own k, c, dl_lim
    atoms, bonds = sec["Atoms"], sec["Bonds"]
    assert atoms.shape == (n, 8) and bonds.shape == (e, 4)
    ids = atoms[:, 0].astype(int) - 1
    assert np.array_equal(ids, np.arange(n))
    x = atoms[:, 5:7]
    np.testing.assert_array_equal(x, sheet.positions_m)  # %.17g round-trips exactly
    assert np.all(atoms[:, 7] == 0.0)
    # LAMMPS sets rmass = density 4/3 pi R^3 (checked against LAMMPS by bench_lammps itself)
    r = 0.5 * atoms[:, 3]
    mass = atoms[:, 4] * 4.0 / 3.0 * math.pi * r ** 3
    # per atom: two roundings (density, diameter) in %.17g and three products: ~1e-15
    np.testing.assert_allclose(mass, sheet.mass_kg, rtol=1e-14)
    np.testing.assert_allclose(mass.sum(), sheet.mass_kg.sum(), rtol=1e-14)
    types = atoms[:, 2].astype(int)
    assert np.array_equal(types == ld.TYPE_PUSHED, sheet.role == ROLE_PUSHED)
    assert np.array_equal(types == ld.TYPE_FACE, sheet.role == ROLE_FACE)
    # bond e + 1 of type e + 1 joins the element's nodes; its r0 (the distance at set-up) = l0
    assert np.array_equal(bonds[:, 0].astype(int), np.arange(1, e + 1))
    assert np.array_equal(bonds[:, 1].astype(int), np.arange(1, e + 1))
    i, j = bonds[:, 2].astype(int) - 1, bonds[:, 3].astype(int) - 1
    assert np.array_equal(np.c_[i, j], sheet.elements)
    r0 = np.linalg.norm(x[j] - x[i], axis=1)
    np.testing.assert_allclose(r0, sheet.l0_m, rtol=0, atol=4e-16)  # one rounding of a norm


def test_bond_coefficients_are_the_elements(ld, case):
    sheet, _, _, d, _ = case
    rows = [line.split() for line in (d / "bond_coeffs.in").read_text().splitlines()]
    assert all(r[0] == "bond_coeff" for r in rows) and len(rows) == sheet.n_elements
    c = np.array([[float(t) for t in r[1:]] for r in rows])
    assert np.array_equal(c[:, 0].astype(int), np.arange(1, sheet.n_elements + 1))
    np.testing.assert_array_equal(c[:, 1], sheet.k_N_m)
    np.testing.assert_array_equal(c[:, 3], sheet.c_N_s_m)
    # bpm/spring breaks at |r - r0| / r0 > eps_c: ours at |l - l0| > dl_lim
    np.testing.assert_allclose(c[:, 2] * sheet.l0_m, sheet.dl_lim_m, rtol=2e-16)


def test_radii_never_touch_a_bonded_or_initially_apart_pair(ld, case):
    sheet, sc, lm, _, _ = case
    f = sc.lip_distance_factor
    r = lm.radius_m
    el = sheet.elements
    ours = f * np.where(sheet.dl_lim_m < sheet.l0_m, sheet.l0_m - sheet.dl_lim_m, sheet.l0_m)
    assert np.all(r[el[:, 0]] + r[el[:, 1]] <= ours * (1 + 1e-15))  # no lip at its break
    ratio = ld.contact_distance_ratio(sheet, r, f)
    assert ratio.max() <= 1 + 1e-15 and ratio.min() > 0.3
    # no unbonded pair overlaps at t = 0 (brute force: a small sheet)
    x = sheet.positions_m
    dist = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    bonded = np.zeros_like(dist, dtype=bool)
    bonded[el[:, 0], el[:, 1]] = bonded[el[:, 1], el[:, 0]] = True
    np.fill_diagonal(bonded, True)
    assert np.all((r[:, None] + r[None, :] < dist)[~bonded])
    face = sheet.role == ROLE_FACE
    assert np.all(r[face] == r[face][0])  # one radius on the wall: it touches where ours does
    assert lm.wall_x_m == sc.structure.segments_m[0, 0, 0] + r[face][0]


def test_contact_parameters_reproduce_our_caps(ld, case):
    sheet, sc, lm, _, deck = case
    dt = sc.dt_s
    # lips: x_gt eta_n0 m_eff = m_eff / dt (our friction cap), eta_n0 m_nom = c_lip
    assert lm.lip_x_gt * lm.lip_eta_n0_1_s * dt == pytest.approx(1.0, rel=1e-14)
    rho = sheet.mass_kg.sum() / (sheet.length_m * sheet.width_m * sheet.thickness_m)
    m_nom = 0.5 * rho * (math.sqrt(3.0) / 2.0) * sheet.spacing_m ** 2
    assert lm.lip_eta_n0_1_s * m_nom == pytest.approx(sc.c_lip_N_s_m, rel=1e-14)
    assert lm.k_lip_N_m == sc.k_lip_N_m and lm.mu_ice == sc.mu_ice
    # wall: x_gt eta_n0 m_i = m_i / dt; the lightest face atom at omega dt = 0.5
    assert lm.wall_x_gt * lm.wall_eta_n0_1_s * dt == pytest.approx(1.0, rel=1e-14)
    m_min = sheet.mass_kg[sheet.role == ROLE_FACE].min()
    assert math.sqrt(lm.wall_k_N_m / m_min) * dt == pytest.approx(0.5, rel=1e-14)
    assert lm.mu_structure == sc.mu_structure
    text = deck.read_text()
    assert "bond_style      bpm/spring smooth no" in text
    assert f"timestep        {dt:.17g}" in text
    assert f"run             {int(math.ceil(sc.end_time_s / dt - 1e-9))}" in text
    assert "fix             integ mobile nve" in text  # translational only: omega stays 0
    assert f"thermo          {sc.record_every}" in text


def test_penalty_deficit_is_the_series_compliance(ld, case):
    sheet, sc, lm, _, _ = case
    k_s = 1e7 * sheet.width_m / sheet.length_m
    k_w = lm.wall_k_N_m * (sheet.role == ROLE_FACE).sum()
    assert ld.penalty_force_deficit(sc, lm, 1e7) == pytest.approx(k_s / (k_s + k_w), rel=1e-14)


def test_parse_thermo_and_loop_time(ld):
    log = "\n".join([
        "some set-up line",
        "   Step          Time           v_fn         v_broken   ",
        "         0   0              0              0",
        "WARNING: a warning inside the table",
        "        10   0.0095         12.5           3",
        "Loop time of 1.25 on 1 procs for 10 steps with 4 atoms",
        "Total wall time: 0:00:01"])
    rows = ld.parse_thermo(log)
    np.testing.assert_array_equal(rows, [[0, 0, 0, 0], [10, 0.0095, 12.5, 3]])
    assert ld.loop_time(log) == 1.25


def test_map_scene_refuses_what_wall_gran_cannot_be(ld):
    cfg = config.resolve_config({"sheet": {"length_m": 6.0, "width_m": 4.0}},
                                ["structure.kind=inclined", "structure.angle_deg=20"])
    sheet = sampling.sample_sheet(cfg, 1)
    with pytest.raises(ValueError, match="structure.kind must be 'wall'"):
        ld.map_scene(scene.build_scene(cfg, sheet, 0.3))


def test_without_lammps_the_benchmark_says_so_and_exits_2():
    """No LAMMPS: one line naming why, exit code 2 (nothing measured), no traceback."""
    import subprocess
    code = ("import runpy, sys; sys.modules['lammps'] = None; sys.argv = ['bench_lammps.py'];"
            f"runpy.run_path({str(BENCH / 'bench_lammps.py')!r}, run_name='__main__')")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2, p.stderr
    assert p.stdout.count("\n") == 1 and "not run, nothing measured" in p.stdout
    assert "'lammps' is not importable" in p.stdout and p.stderr == ""
