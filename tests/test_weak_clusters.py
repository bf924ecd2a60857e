"""Weak elements (paper section 2.3; README "Model choices"; ``material.sample_material`` and
``material.weak_clusters``), the default being clusters of ``material.weak_cluster_radius_m``.

- exactly ``round(weak_fraction * E)`` elements are weak, with and without clusters, and
  their ``dl_lim`` is ``weak_factor`` times the strength distribution of the others;
- the clusters of a sampled sheet equal an independent brute-force replica of the documented
  rule (centres uniform over the midpoints' bounding box, one after the other; each takes
  every not-yet-weak element whose midpoint lies within the radius; the last one keeps only
  its nearest elements), run from the generator state ``sample_material`` hands over;
- every weak midpoint lies within the radius of a centre, every element within the radius
  of a centre other than the last is weak;
- the number of clusters is the number of centres that took elements, at least
  ``ceil(n_weak / (density pi r^2))`` (a disc holds at most about its area's share of
  midpoints), and "several" (README: ~4) on the paper's sheet.

Names used: ``sampling.sample_sheet``, ``config.resolve_config``, and ``material.weak_clusters``
(monkeypatched to observe its arguments and generator state; the replica is independent).
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from icelattice import material
from icelattice.config import resolve_config
from icelattice.sampling import sample_sheet


def midpoints(sheet):
    p, e = sheet.positions_m, sheet.elements
    return 0.5 * (p[e[:, 0]] + p[e[:, 1]])


def replica(mid, n_weak, radius, rng):
    """Brute-force O(E) per centre replica of the documented cluster rule.

    Returns (sorted weak indices, centres (C, 2) of the clusters that took elements)."""
    lo, hi = mid.min(axis=0), mid.max(axis=0)
    taken = np.zeros(len(mid), dtype=bool)
    centres = []
    while taken.sum() < n_weak:
        c = lo + (hi - lo) * rng.random(2)
        d = np.sqrt(((mid - c) ** 2).sum(axis=1))
        new = np.flatnonzero((d <= radius) & ~taken)
        if new.size == 0:
            continue
        new = new[np.lexsort((new, d[new]))][: n_weak - taken.sum()]  # nearest first
        taken[new] = True
        centres.append(c)
    return np.flatnonzero(taken), np.array(centres)


@pytest.fixture
def observed(monkeypatch):
    """Record every call of material.weak_clusters: (midpoints, n_weak, radius, rng copy)."""
    calls = []
    real = material.weak_clusters

    def spy(mid, n_weak, radius, rng):
        calls.append((mid.copy(), n_weak, radius, copy.deepcopy(rng)))
        return real(mid, n_weak, radius, rng)

    monkeypatch.setattr(material, "weak_clusters", spy)
    return calls


@pytest.mark.parametrize("overrides", [
    [],  # the paper's sheet, default clusters of 5 m
    ["material.weak_cluster_radius_m=0"],  # independent weak elements
    ["material.weak_fraction=0.37", "material.weak_cluster_radius_m=2.5"],
    ["material.weak_fraction=0.37", "material.weak_cluster_radius_m=0"],
    ["material.weak_fraction=0", "sheet.length_m=10", "sheet.width_m=6"],
    ["material.weak_fraction=1", "sheet.length_m=10", "sheet.width_m=6"],
], ids=["default", "independent", "f0.37-r2.5", "f0.37-independent", "none", "all"])
def test_exactly_the_weak_fraction_is_weak_with_reduced_strength(overrides):
    cfg = resolve_config({}, overrides)
    m = cfg["material"]
    sh = sample_sheet(cfg, 11)
    n_weak = int(round(m["weak_fraction"] * sh.n_elements))
    assert int(sh.weak.sum()) == n_weak
    # dl_lim = critical_strain l0 (1 + cov z), |cov z| <= w = min(3 cov, 0.95), times
    # weak_factor on the weak ones: the ranges are disjoint at the defaults (0.1 vs 0.7..1.3)
    w = min(3 * m["cov_strength"], 0.95)
    rel = sh.dl_lim_m / (m["critical_strain"] * sh.l0_m)
    rel[sh.weak] /= m["weak_factor"]
    eps = 1e-12  # rounding of the products above
    assert rel.min() >= 1 - w - eps and rel.max() <= 1 + w + eps


def test_clusters_equal_the_brute_force_replica(observed):
    cfg = resolve_config({}, [])
    m = cfg["material"]
    radius = m["weak_cluster_radius_m"]
    assert radius == 5.0 and m["weak_fraction"] == 0.1  # the defaults this test is about
    for seed in (0, 5):
        observed.clear()
        sh = sample_sheet(cfg, seed)
        assert len(observed) == 1
        mid_seen, n_weak, r_seen, rng = observed[0]
        np.testing.assert_array_equal(mid_seen, midpoints(sh))  # of the perturbed sheet
        assert n_weak == round(0.1 * sh.n_elements) and r_seen == radius
        want, centres = replica(midpoints(sh), n_weak, radius, rng)
        np.testing.assert_array_equal(np.flatnonzero(sh.weak), want)
        # geometry: weak midpoints within the radius of a centre (1e-9 m: rounding)
        mid = midpoints(sh)
        d = np.sqrt(((mid[:, None, :] - centres[None, :, :]) ** 2).sum(axis=-1))  # (E, C)
        assert d[sh.weak].min(axis=1).max() <= radius + 1e-9
        # every element in the disc of a full (not the last) cluster is weak
        in_full = (d[:, :-1] <= radius - 1e-9).any(axis=1)
        assert sh.weak[in_full].all()
        # cluster count: at least n_weak over a disc's share of the midpoints
        lo, hi = mid.min(axis=0), mid.max(axis=0)
        density = len(mid) / np.prod(hi - lo)  # midpoints per m^2
        per_disc = density * math.pi * radius**2  # 275 on the paper's sheet
        assert len(centres) >= math.ceil(n_weak / per_disc) == 4
        # "several weak clusters" (README: ~4 on the paper's 70 m x 40 m sheet): 4-6 over
        # 40 seeds of the replica; more than one is what makes them clusters, not one patch
        assert 2 <= len(centres) <= 8


def test_clusters_are_compact_and_independent_elements_are_not(observed):
    """A plainly wrong clustering (independent draws under the cluster key) would spread the
    weak elements over the sheet. Mean distance of a weak midpoint to its nearest weak
    neighbour: inside full discs every midpoint is weak, and a triangular lattice's element
    midpoints are h/2 apart (perturbed: a little less), so < 0.5 h; independent draws of
    density lambda = f E / area = 0.35 / m^2 give the Poisson value 0.5 / sqrt(lambda) =
    0.85 m. The threshold 0.6 m lies between (measured 0.43 and 0.90)."""
    from scipy.spatial import cKDTree

    nn = {}
    for r in (5.0, 0.0):
        sh = sample_sheet(resolve_config({}, [f"material.weak_cluster_radius_m={r}"]), 3)
        mid = midpoints(sh)[sh.weak]
        d, _ = cKDTree(mid).query(mid, k=2)
        nn[r] = d[:, 1].mean()
    assert nn[5.0] < 0.6 < nn[0.0], nn
