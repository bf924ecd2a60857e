"""The crack-lip pair search (``contact.lips``: ``build_pairs``, ``add_local_pairs``,
``_contact_distance``) against an independent brute-force O(N^2) search, at random states of
a fragmented sheet, and the two rules of the module docstring:

- contact distance ``f min(l0, l_break)`` for the lips of a broken element, ``f h`` for
  nodes never joined, lowered to the current distance for a pair already closer at first
  sight (contact starts at zero force), remembered for the pair's life;
- a break puts no energy into a lip: at the state of the break, no lip of the broken
  elements is compressed, whatever f (f = 0.99, the default, and f = 1.3 > 1).

A listed pair is one the force kernel looks at; what must hold:
after a full rebuild the list *equals* the brute-force list (candidate pairs not joined by
an intact element within their contact distance + skin); between rebuilds (every candidate
moved less than skin/2, the Verlet condition) every pair actually in contact is listed.
After a local addition, every new pair in contact within two lattice hops of a new candidate
is listed, and (``test_local_addition_lists_every_contact_across_the_sheet``) every pair in
contact, however far apart in the lattice.

Names used: ``model.Model`` (to build ``Model.lips``, a ``contact.lips.LipContacts``) and its
attributes ``is_cand``, ``pairs``, ``pair_d``, ``n_pairs``, ``n_builds``, ``n_local_adds``,
``contact_len``, ``d_free``, ``skin``, ``cutoff``; methods ``add_broken`` and ``forces``;
``contact.lips.lip_forces``.
"""
from __future__ import annotations

import numpy as np
import pytest

from icelattice.config import resolve_config
from icelattice.contact.lips import lip_forces
from icelattice.model import Model
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene


class BruteForce:
    """Replica of the documented pair rules by exhaustive search over candidate pairs, with
    its own memory of the contact distance of every pair it has seen (within the cutoff)."""

    def __init__(self, elements, d_free, skin):
        self.joined = {(min(i, j), max(i, j)): e for e, (i, j) in enumerate(elements)}
        self.d_free, self.skin = d_free, skin
        self.known = {}

    def pairs(self, x, is_cand, alive, contact_len, cutoff):
        """{(i, j): contact distance} of the pairs within contact distance + skin."""
        cand = np.flatnonzero(is_cand)
        out = {}
        for q, a in enumerate(cand):
            for b in cand[q + 1:]:
                e = self.joined.get((a, b), -1)
                if e >= 0 and alive[e]:
                    continue
                r = dist(x, a, b)
                if (a, b) not in self.known:
                    if r >= cutoff:  # not seen yet
                        continue
                    d = self.d_free if e < 0 else contact_len[e]
                    self.known[(a, b)] = min(d, r)
                d = self.known[(a, b)]
                if r < d + self.skin:
                    out[(a, b)] = d
        return out


def dist(x, a, b):
    """|x_b - x_a| computed as the kernels do (sqrt of the sum of squares, not hypot: the two
    differ in the last bit)."""
    dx, dy = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1]
    return float(np.sqrt(dx * dx + dy * dy))


def listed(lips):
    return {(int(a), int(b)): float(d)
            for (a, b), d in zip(lips.pairs[:lips.n_pairs], lips.pair_d[:lips.n_pairs])}


def assert_same_pairs(got, want):
    """Same pairs; same contact distances to 1e-15 (a first-sight distance is a length, which
    the kernels compute as sqrt(dx^2 + dy^2) or hypot: they may differ in the last bit)."""
    assert set(got) == set(want), (sorted(set(got) - set(want))[:5], sorted(set(want) - set(got))[:5])
    for k, d in want.items():
        assert got[k] == pytest.approx(d, rel=1e-15, abs=0.0), k


def in_contact(x, pairs):
    return {k for k, d in pairs.items() if dist(x, *k) < d}


def lengths(x, el):
    """Element lengths as ``Model.total_force`` hands them to ``add_broken`` (hypot)."""
    return np.hypot(*(x[el[:, 1]] - x[el[:, 0]]).T)


def make(f=0.99, seed=4):
    cfg = resolve_config({}, ["sheet.length_m=9", "sheet.width_m=6",
                              f"contact.lip_distance_factor={f}"])
    sh = sample_sheet(cfg, seed)
    model = Model(build_scene(cfg, sh, 0.1), implicit=False)
    return sh, model, model.lips


def break_elements(sh, model, lips, x, idx):
    model.alive[idx] = 0
    lips.add_broken(idx, sh.l0_m[idx], lengths(x, sh.elements[idx]))


def call_forces(lips, model, x):
    f, ff = np.zeros_like(x), np.zeros_like(x)
    return lips.forces(x, np.zeros_like(x), model.alive, f, ff)


@pytest.mark.parametrize("f", [0.99, 1.3])
def test_pairs_equal_brute_force_at_random_states(f):
    sh, model, lips = make(f)
    rng = np.random.default_rng(1)
    h, el = sh.spacing_m, sh.elements
    bf = BruteForce(el, lips.d_free, lips.skin)
    assert lips.d_free == pytest.approx(f * h) and not lips.active

    # state 1: a crushed and stretched sheet (random node moves of 0.15 h, so elements
    # break both shorter and longer than l0), 30 % of the elements break: a full build
    x = sh.positions_m + rng.uniform(-0.15, 0.15, (sh.n_nodes, 2)) * h
    first = rng.choice(sh.n_elements, size=int(0.3 * sh.n_elements), replace=False)
    lb = lengths(x, el[first])
    assert (lb < sh.l0_m[first]).sum() > 20 and (lb > sh.l0_m[first]).sum() > 20
    break_elements(sh, model, lips, x, first)
    np.testing.assert_allclose(lips.contact_len[first], f * np.minimum(sh.l0_m[first], lb),
                               rtol=1e-15)  # the documented rule, f min(l0, l_break)
    call_forces(lips, model, x)
    assert lips.n_builds == 1
    want = bf.pairs(x, lips.is_cand, model.alive, lips.contact_len, lips.cutoff)
    got = listed(lips)
    assert len(want) > 50
    assert_same_pairs(got, want)
    # a pair seen for the first time at its break starts at zero force (no lip compressed)
    for e in first:
        a, b = sorted(el[e])
        assert got[(a, b)] <= dist(x, a, b)

    # state 2: small moves (each < skin/2 in total): no rebuild; every contact is listed
    x2 = x.copy()
    for _ in range(3):
        x2 += rng.uniform(-1, 1, x.shape) * 0.06 * lips.skin
        call_forces(lips, model, x2)
        assert lips.n_builds == 1
        want = bf.pairs(x2, lips.is_cand, model.alive, lips.contact_len, lips.cutoff)
        assert in_contact(x2, want) <= set(listed(lips)), "a pair in contact is not listed"

    # state 3: more breaks (new candidates): the local, topological addition
    fresh_nodes_before = lips.is_cand.copy()
    intact = np.flatnonzero(model.alive)
    second = rng.choice(intact, size=len(intact) // 5, replace=False)
    break_elements(sh, model, lips, x2, second)
    new_nodes = np.flatnonzero(lips.is_cand & ~fresh_nodes_before)
    assert new_nodes.size > 3
    n_local = lips.n_local_adds
    call_forces(lips, model, x2)
    assert lips.n_builds == 1 and lips.n_local_adds == n_local + 1
    got = listed(lips)
    want = bf.pairs(x2, lips.is_cand, model.alive, lips.contact_len, lips.cutoff)
    for k in set(want) - set(got):  # left to the next rebuild: a new node with a candidate
        # more than two hops away, or two old ones within reach but not in contact (Verlet)
        assert k[0] in new_nodes or k[1] in new_nodes or dist(x2, *k) >= want[k], k
    # then a small random move (every node < skin/2 from its reference in total: 0.25 skin
    # so far, at most 0.17 skin now), so that new pairs come into contact
    x2 += rng.uniform(-1, 1, x.shape) * 0.12 * lips.skin
    call_forces(lips, model, x2)
    assert lips.n_builds == 1
    got = listed(lips)
    want = bf.pairs(x2, lips.is_cand, model.alive, lips.contact_len, lips.cutoff)
    for k, d in got.items():  # every listed pair is a valid lip with the right distance
        if k in want:
            assert d == pytest.approx(want[k], rel=1e-15, abs=0.0), k
        else:  # an old pair that drifted out of reach: allowed for a Verlet list
            assert k in bf.known and d == pytest.approx(bf.known[k], rel=1e-15, abs=0.0)
    hops2 = two_hop_neighbourhood(el, sh.n_nodes)
    new = set(new_nodes.tolist())
    must, must_new = set(), 0
    for a, b in in_contact(x2, want):
        if a in new or b in new:  # guaranteed within two lattice hops of the new node
            p, o = (a, b) if a in new else (b, a)
            if o in hops2[p]:
                must.add((a, b))
                must_new += 1
        else:  # two old candidates: the Verlet list (or a newly broken element's lips)
            must.add((a, b))
    assert must_new > 0
    assert must <= set(got), sorted(must - set(got))[:5]
    for e in second:  # the lips of the new breaks are listed with the rule's distance
        a, b = sorted(el[e])
        assert (a, b) in got or (a, b) not in want

    # state 4: a fragment moved by 0.6 h (beyond skin/2): full rebuild equals brute force,
    # with the remembered distances of the pairs seen before
    x4 = x2.copy()
    x4[sh.positions_m[:, 0] > 0.5 * sh.length_m] += [-0.6 * h, 0.3 * h]
    call_forces(lips, model, x4)
    assert lips.n_builds == 2
    want = bf.pairs(x4, lips.is_cand, model.alive, lips.contact_len, lips.cutoff)
    assert_same_pairs(listed(lips), want)
    # and the force kernel finds exactly the contacts of the brute force: its potential
    # sum k (d - r)^2 / 2 over the pairs in contact (exact up to summation order)
    pot = sum(0.5 * lips.k_lip * (d - dist(x4, a, b)) ** 2
              for (a, b), d in want.items() if dist(x4, a, b) < d)
    f_, ff = np.zeros_like(x4), np.zeros_like(x4)
    pot_pkg, _, _, nact = lip_forces(x4, np.zeros_like(x4), lips.pairs, lips.pair_d, lips.n_pairs,
                                     lips.k_lip, lips.c_lip, lips.mu, lips.mass, lips.dt, f_, ff)
    assert nact == len(in_contact(x4, want)) > 10
    assert pot_pkg == pytest.approx(pot, rel=1e-12)


def two_hop_neighbourhood(elements, n):
    """Nodes within two lattice hops (through any element, intact or broken) of each node."""
    nb = [set() for _ in range(n)]
    for i, j in elements:
        nb[i].add(int(j))
        nb[j].add(int(i))
    return [set().union(nb[i], *(nb[k] for k in nb[i])) - {i} for i in range(n)]


@pytest.mark.parametrize("f", [0.99, 1.3])
def test_a_break_puts_no_energy_into_a_lip(f):
    """Elements broken in tension (l > l0) and in compression (l < l0, by up to 10 %) at the
    state of the break: the lip potential at that state is zero and no lip force acts; with
    f = 0.99 the lips of tensile breaks touch again at 0.99 l0, of compressive ones at
    0.99 l_break (the rule), with f = 1.3 > 1 at their distance at the break (first sight)."""
    sh, model, lips = make(f, seed=2)
    el, h = sh.elements, sh.spacing_m
    rng = np.random.default_rng(0)
    # a homogeneous state: nodes scaled about the centre, -10 % (crushed) on the left half,
    # +5 % on the right: every element of a half changes length by that ratio
    c = sh.positions_m.mean(axis=0)
    left = sh.positions_m[:, 0] < c[0]
    x = sh.positions_m.copy()
    x[left] = c + 0.90 * (x[left] - c)
    x[~left] = c + 1.05 * (x[~left] - c)
    both_left = left[el[:, 0]] & left[el[:, 1]]
    both_right = ~left[el[:, 0]] & ~left[el[:, 1]]
    idx = np.concatenate([rng.choice(np.flatnonzero(both_left), 15, replace=False),
                          rng.choice(np.flatnonzero(both_right), 15, replace=False)])
    lb = lengths(x, el[idx])
    break_elements(sh, model, lips, x, idx)
    f_, ff = np.zeros_like(x), np.zeros_like(x)
    pot, dpow, fpow, nact = lips.forces(x, np.zeros_like(x), model.alive, f_, ff)
    got = listed(lips)
    for q, e in enumerate(idx):
        a, b = sorted(el[e])
        rule = f * min(sh.l0_m[e], lb[q])
        assert got[(a, b)] == pytest.approx(min(rule, lb[q]), rel=1e-14)
    crushed = idx[:15]
    if f < 1:
        np.testing.assert_allclose(lips.contact_len[crushed], f * lb[:15], rtol=1e-14)
        np.testing.assert_allclose(lips.contact_len[idx[15:]], f * sh.l0_m[idx[15:]], rtol=1e-14)
    # no lip of a broken element is compressed at the break: neither energy nor force from them
    for q, e in enumerate(idx):
        a, b = sorted(el[e])
        assert dist(x, a, b) >= got[(a, b)]
    # the other pairs at this state: none is closer than its distance either (never-joined
    # nodes are about h apart or more, and f h < h, or first sight lowered the distance)
    assert pot == 0.0 and nact == 0
    np.testing.assert_array_equal(f_, 0.0)


def test_local_addition_lists_every_contact_across_the_sheet():
    """A local addition (no rebuild) lists every pair in contact of a new candidate, also
    with a candidate many lattice hops away (a lip across moved fragments): the list stays
    complete between the rebuilds the displacement check asks for (none here)."""
    sh, model, lips = make()
    rng = np.random.default_rng(3)
    el = sh.elements
    bf = BruteForce(el, lips.d_free, lips.skin)
    x = sh.positions_m.copy()
    first = rng.choice(sh.n_elements, size=sh.n_elements // 10, replace=False)
    break_elements(sh, model, lips, x, first)
    call_forces(lips, model, x)
    assert lips.n_builds == 1
    old = lips.is_cand.copy()
    intact = np.flatnonzero(model.alive)
    x2 = x + rng.uniform(-1, 1, x.shape) * 0.1 * lips.skin  # old candidates < skin/2 away
    second = rng.choice(intact, size=len(intact) // 10, replace=False)
    new = np.unique(el[second])
    new = new[~old[new]]
    assert new.size > 5
    hops2 = two_hop_neighbourhood(el, sh.n_nodes)
    old_idx = np.flatnonzero(old)
    moved = []
    for i in new[:5]:  # put a new node next to an old candidate far away in the lattice
        far = [j for j in old_idx if j not in hops2[i] and j != i]
        j = far[rng.integers(len(far))]
        x2[i] = x2[j] + 0.5 * lips.d_free * np.array([np.cos(i), np.sin(i)])
        moved.append((min(i, j), max(i, j)))
    break_elements(sh, model, lips, x2, second)
    n_local = lips.n_local_adds
    call_forces(lips, model, x2)
    assert lips.n_builds == 1 and lips.n_local_adds == n_local + 1
    want = bf.pairs(x2, lips.is_cand, model.alive, lips.contact_len, lips.cutoff)
    # a first sight at overlap starts at zero force: close each far pair by 0.2 skin (the
    # new node moves 0.2 skin < skin/2 from its reference: no rebuild)
    for a, b in moved:
        i, j = (a, b) if a in new else (b, a)
        u = (x2[j] - x2[i]) / np.hypot(*(x2[j] - x2[i]))
        x2[i] += 0.2 * lips.skin * u
    call_forces(lips, model, x2)
    assert lips.n_builds == 1
    got = listed(lips)
    want = bf.pairs(x2, lips.is_cand, model.alive, lips.contact_len, lips.cutoff)
    contacts = in_contact(x2, want)
    assert set(moved) <= contacts  # the far pairs are in contact ...
    assert contacts <= set(got)  # ... and listed, with every other contact
    for k in contacts:
        assert got[k] == pytest.approx(want[k], rel=1e-15, abs=0.0), k
