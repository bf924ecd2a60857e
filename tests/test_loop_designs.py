"""The alternative loop designs of benchmarks/bench_loop_designs.py compute what the production
kernels they would replace compute (so the benchmark's ratios compare like with like): the
blocked and flat force loops, the product and the force pass over the intact elements bit
for bit; the row-wise product to the round-off of its other summation order; the AVX-512
reciprocal-square-root loop to the round-off of two Newton steps from a 2^-14 estimate; the
two-phase element pass (its first phase vectorised) to the round-off of other fused
multiply-adds."""
from __future__ import annotations

import sys

import numpy as np
import pytest
from numba import njit
from _benchmarks import import_benchmark

from icelattice import assembly, config, forces, sampling


@pytest.fixture(scope="module")
def ld():
    return import_benchmark("_loop_designs")


@pytest.fixture(scope="module")
def plain_forces():
    return import_benchmark("bench_kernels").plain_forces


@pytest.fixture(scope="module")
def state():
    cfg = config.resolve_config({"sheet": {"length_m": 14.0, "width_m": 9.0}})
    sh = sampling.sample_sheet(cfg, 2)
    rng = np.random.default_rng(7)
    x = sh.positions_m + 1e-3 * rng.standard_normal(sh.positions_m.shape)
    v = 1e-2 * rng.standard_normal(x.shape)
    alive = (rng.random(sh.n_elements) > 0.2).astype(np.uint8)
    return sh, x, v, alive


def _forces(fn, sh, x, v, alive, *extra):
    f = np.zeros_like(x)
    fn(x, v, sh.elements, *extra, sh.k_N_m, sh.c_N_s_m, sh.l0_m, alive, f)
    return f


def test_blocked_and_flat_force_loops_are_the_plain_loop_bit_for_bit(ld, plain_forces, state):
    sh, x, v, alive = state
    ref = _forces(plain_forces, sh, x, v, alive)
    eptr = np.zeros(sh.n_nodes + 1, np.int64)
    np.add.at(eptr, sh.elements[:, 0].astype(np.int64) + 1, 1)
    assert np.array_equal(_forces(ld.forces_blocked, sh, x, v, alive, np.cumsum(eptr)), ref)
    assert np.array_equal(_forces(ld.forces_flat, sh, x, v, alive), ref)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/cpuinfo")
def test_rsqrt14_loop_matches_to_newton_round_off(ld, plain_forces, state):
    if not ld.HAS_AVX512:
        pytest.skip("no AVX-512 on this CPU")
    sh, x, v, alive = state
    ref = _forces(plain_forces, sh, x, v, alive)
    got = _forces(ld.forces_rsqrt14, sh, x, v, alive)
    # 1/l after two Newton steps: ~2^-52 relative, so l - l0 (strain ~1e-3) carries
    # ~1e-16 / 1e-3 relative: 1e-11 of the largest force bounds it with room
    assert np.max(np.abs(got - ref)) <= 1e-11 * np.max(np.abs(ref))


def test_products_and_force_pass_over_the_intact_elements(ld, state):
    sh, x, v, alive = state
    n, e = sh.n_nodes, sh.n_elements
    rng = np.random.default_rng(3)
    diag = rng.uniform(5.0, 6.0, (n, 3))
    off = rng.uniform(0.0, 1.0, (e, 3))
    off[alive == 0] = 0.0  # as the assembly writes a broken element's block
    live = np.flatnonzero(alive).astype(np.int64)
    y_ref, y_live, y_rows = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    assembly.matvec(diag, off, sh.elements, v, y_ref)
    ld.matvec_live(diag, off, sh.elements, live, len(live), v, y_live)
    assert np.array_equal(y_live, y_ref)
    ld.matvec_rows(diag, *ld.row_lists(n, sh.elements), off, v, y_rows)
    # another summation order: a row sums ~7 terms of |y| <~ 6 * 0.1: 1e-14 is ~30 ulp
    np.testing.assert_allclose(y_rows, y_ref, rtol=0, atol=1e-14)
    dl = sh.dl_lim_m * 0.3  # some break in the call: the failure rule is compared too
    a1, f1, b1 = alive.copy(), np.zeros((n, 2)), np.zeros(e, np.uint8)
    a2, f2, b2 = alive.copy(), np.zeros((n, 2)), np.zeros(e, np.uint8)
    r1 = forces.element_forces(x, v, sh.elements, sh.k_N_m, sh.c_N_s_m, sh.l0_m, dl, a1, f1, b1)
    r2 = ld.element_forces_live(x, v, sh.elements, live, len(live), sh.k_N_m, sh.c_N_s_m,
                                sh.l0_m, dl, a2, f2, b2)
    assert r1[3] > 0
    assert r1 == r2 and np.array_equal(f1, f2) and np.array_equal(a1, a2)
    assert np.array_equal(b1, b2)


def test_two_phase_element_pass_is_element_forces_to_round_off(ld, state):
    """The vectorised two-phase pass (stop 23's design (d)) against forces.element_forces on
    a state where some elements break in the call: the same failure rule (intact and break
    flags bit for bit, the number of breaks), forces and energies to round-off. Both phases
    to the nodes (scatter by elements, gather by nodes, scalar and vectorised) add each
    node's element forces in ascending element order, so they agree bit for bit."""
    sh, x, v, alive = state
    n, e = sh.n_nodes, sh.n_elements
    dl = sh.dl_lim_m * 0.3
    a1, f1, b1 = alive.copy(), np.zeros((n, 2)), np.zeros(e, np.uint8)
    r1 = forces.element_forces(x, v, sh.elements, sh.k_N_m, sh.c_N_s_m, sh.l0_m, dl, a1, f1, b1)
    assert r1[3] > 0
    stand_in = ld.two_phase_element_forces(sh.elements, n)
    a2, f2, b2 = alive.copy(), np.zeros((n, 2)), np.zeros(e, np.uint8)
    r2 = stand_in(x, v, sh.elements, sh.k_N_m, sh.c_N_s_m, sh.l0_m, dl, a2, f2, b2)
    assert np.array_equal(a1, a2) and np.array_equal(b1, b2) and r1[3] == r2[3]
    # the vector code may fuse other multiply-adds than the scalar one (fastmath
    # 'contract'): a few ulp of a term, summed over a node's <= 6 elements
    scale = np.max(np.abs(f1))
    assert np.max(np.abs(f2 - f1)) <= 1e-14 * scale
    # the energies: reassociated sums of ~1e4 positive terms (strain), signed (fracture)
    np.testing.assert_allclose(r2[:3], r1[:3], rtol=1e-12)
    # the other phases 2 over the same element forces
    first = np.ascontiguousarray(sh.elements[:, 0])
    second = np.ascontiguousarray(sh.elements[:, 1])
    fe_x, fe_y = np.zeros(e + 1), np.zeros(e + 1)
    a3 = alive.copy()
    ld.element_pass_simd(x, v, first, second, sh.k_N_m, sh.c_N_s_m, sh.l0_m, dl, a3, fe_x,
                         fe_y)
    f3, f4 = np.zeros((n, 2)), np.zeros((n, 2))
    ld.scatter_element_forces(sh.elements, a3, fe_x, fe_y, f3)
    inc, sign = ld.node_incidence(n, sh.elements)
    ld.gather_node_forces_simd(inc, sign, fe_x, fe_y, f4.reshape(2 * n))
    assert np.array_equal(f3, f2) and np.array_equal(f4, f2)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/cpuinfo")
def test_two_phase_pass_is_vectorised_where_the_noalias_option_exists(ld, state):
    """What design (d) times is a vectorised loop: with the noalias option, LLVM vectorises
    phase 1, its square root packed (on a CPU with AVX2; with vector gathers where LLVM's
    cost model takes them, Intel's cores, and lane by lane loads on AMD's Zen 3)."""
    if not ld.HAS_NOALIAS:
        pytest.skip("this numba has no noalias flag to register")
    with open("/proc/cpuinfo") as fh:
        if not any(line.startswith("flags") and " avx2" in line for line in fh):
            pytest.skip("no AVX2 gathers on this CPU")
    sh, x, v, alive = state
    e = sh.n_elements
    fe_x, fe_y = np.zeros(e + 1), np.zeros(e + 1)
    ld.element_pass_simd(x, v, np.ascontiguousarray(sh.elements[:, 0]),
                         np.ascontiguousarray(sh.elements[:, 1]), sh.k_N_m, sh.c_N_s_m,
                         sh.l0_m, sh.dl_lim_m, alive.copy(), fe_x, fe_y)
    assert ld.packed_sqrts(ld.element_pass_simd) > 0
    with pytest.raises(ValueError, match="not compiled"):
        ld.packed_sqrts(njit(lambda a: a))
    with pytest.raises(ValueError, match="not compiled"):
        ld.vector_gathers(njit(lambda a: a))
