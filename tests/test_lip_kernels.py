"""Kernels of the crack-lip search (``contact.lips``) against plain Python replicas:
the node -> element adjacency and the joining element of a node pair."""
from __future__ import annotations

import numpy as np

from icelattice.config import resolve_config
from icelattice.contact.lips import _joining_element, node_element_adjacency
from icelattice.sampling import sample_sheet


def _sheet():
    cfg = resolve_config({"sheet": {"length_m": 8.0, "width_m": 5.0}})
    return sample_sheet(cfg, 2)


def test_adjacency_lists_every_incident_element_with_its_other_node():
    sh = _sheet()
    el = sh.elements
    ptr, adj = node_element_adjacency(sh.n_nodes, el)
    assert ptr[0] == 0 and ptr[-1] == 2 * el.shape[0] and adj.shape == (2 * el.shape[0], 2)
    for i in range(sh.n_nodes):
        rows = adj[ptr[i]:ptr[i + 1]]
        want = sorted((e, int(b if a == i else a)) for e, (a, b) in enumerate(el) if i in (a, b))
        assert sorted(map(tuple, rows.tolist())) == want  # each once, with the other end


def test_joining_element_is_the_element_of_the_pair_or_minus_one():
    sh = _sheet()
    el = sh.elements
    ptr, adj = node_element_adjacency(sh.n_nodes, el)
    joined = {(int(a), int(b)): e for e, (a, b) in enumerate(el)}
    joined.update({(b, a): e for (a, b), e in list(joined.items())})
    rng = np.random.default_rng(0)
    pairs = [tuple(map(int, p)) for p in el[rng.choice(el.shape[0], 50)]]
    pairs += [tuple(map(int, rng.choice(sh.n_nodes, 2, replace=False))) for _ in range(200)]
    for i, j in pairs:
        assert _joining_element(i, j, ptr, adj, el) == joined.get((i, j), -1)
        assert _joining_element(j, i, ptr, adj, el) == joined.get((i, j), -1)


def test_candidates_sorted_by_reference_x_and_inserted_in_order():
    """``sort_candidates`` orders by reference x, stably (ties by the given order);
    ``insert_candidates`` keeps that order (a new node after its equal keys)."""
    from icelattice.contact.lips import insert_candidates, sort_candidates

    rng = np.random.default_rng(5)
    n = 60
    x_ref = np.zeros((n, 2))
    x_ref[:, 0] = rng.integers(0, 12, n) * 0.5  # many ties
    cand = np.zeros(n, dtype=np.int64)
    cand[:40] = np.arange(40)
    sort_candidates(cand, 40, x_ref)
    assert cand[:40].tolist() == sorted(range(40), key=lambda i: (x_ref[i, 0], i))
    new = np.arange(40, 60, dtype=np.int64)
    m = insert_candidates(cand, 40, x_ref, new)
    assert m == 60 and sorted(cand.tolist()) == list(range(60))
    keys = [(x_ref[i, 0]) for i in cand]
    assert keys == sorted(keys)
    for v in set(keys):  # within equal keys: the first 40 in order, then the new ones
        same = [i for i in cand if x_ref[i, 0] == v]
        assert same == sorted(same)
