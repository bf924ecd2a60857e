"""Element stiffness calibration and the random material (paper, sections 2.1, 2.3).

Calibration facts (central-force triangular lattice, springs k in N/m on every
nearest-neighbour bond, sheet thickness t in m). Under a uniform strain eps a
bond of direction n and length h stretches by ``h n.eps.n``; the energy per
node (3 bonds) over the cell area ``sqrt(3)/2 h^2 t`` gives the stiffness
tensor ``C_ijkl = 2k / (sqrt(3) t) * sum_bonds n_i n_j n_k n_l``, independent
of h. With the three bond directions 60 degrees apart:

* ``C11 = lambda + 2 mu = 3 sqrt(3) k / (4 t)`` -- eq. 3 of the paper (whose
  "h" is the unit thickness), i.e. eq. 3's "E" is the P-wave modulus;
* ``lambda = mu = sqrt(3) k / (4 t)``;
* plane strain: Young's modulus ``5 sqrt(3) k / (8 t)``, ``nu = 1/4``;
* plane stress: Young's modulus ``2 k / (sqrt(3) t)``, ``nu = 1/3``.

:func:`regular_stiffness` turns ``material.youngs_modulus_Pa`` into k by either
reading (``calibration="paper"``, eq. 3 as printed, the default) or
``calibration="youngs"`` (the true plane-strain Young's modulus).
"""
from __future__ import annotations

import math

import numpy as np

from .geometry import Lattice, element_lengths

__all__ = [
    "CALIBRATIONS",
    "regular_stiffness",
    "length_adjusted_stiffness",
    "truncated_gaussian",
    "sample_material",
]

#: Allowed values of ``material.calibration``.
CALIBRATIONS = ("paper", "youngs")

#: Largest relative half-width of the truncated Gaussians.
_MAX_HALF_WIDTH = 0.95


def _number(name: str, value, lo: float, hi: float, *, lo_open: bool = False,
            hi_open: bool = False) -> float:
    lo_b, hi_b = ("(" if lo_open else "["), (")" if hi_open else "]")
    rng_txt = f"{lo_b}{lo:g}, {hi:g}{hi_b}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in {rng_txt}, got {value!r}") from None
    ok = (math.isfinite(v) and (v > lo if lo_open else v >= lo)
          and (v < hi if hi_open else v <= hi))
    if not ok:
        raise ValueError(f"{name} must be in {rng_txt}, got {value!r}")
    return v


def regular_stiffness(youngs_modulus_Pa: float, calibration: str = "paper",
                      thickness_m: float = 1.0) -> float:
    """Spring stiffness k (N/m) of the regular lattice for a given modulus.

    Parameters
    ----------
    youngs_modulus_Pa : float
        The configured modulus E, Pa.
    calibration : {"paper", "youngs"}
        ``"paper"``: E is eq. 3's ``E = 3 sqrt(3) k / (4 t)`` (really the P-wave
        modulus ``lambda + 2 mu``), so ``k = 4 E t / (3 sqrt(3))``.
        ``"youngs"``: E is the lattice's plane-strain Young's modulus
        ``5 sqrt(3) k / (8 t)``, so ``k = 8 E t / (5 sqrt(3))`` (a factor 6/5
        stiffer than ``"paper"``).
    thickness_m : float
        Sheet thickness t, m.

    Returns
    -------
    float
        k, N/m (independent of the lattice spacing).
    """
    E = _number("material.youngs_modulus_Pa", youngs_modulus_Pa, 0.0, math.inf,
                lo_open=True, hi_open=True)
    t = _number("sheet.thickness_m", thickness_m, 0.0, math.inf, lo_open=True, hi_open=True)
    if calibration == "paper":
        return 4.0 * E * t / (3.0 * math.sqrt(3.0))
    if calibration == "youngs":
        return 8.0 * E * t / (5.0 * math.sqrt(3.0))
    raise ValueError(f"material.calibration must be one of {list(CALIBRATIONS)}, "
                     f"got {calibration!r}")


def length_adjusted_stiffness(k_regular, l_regular, l0):
    """Stiffness of a perturbed element, energy-consistent with the regular lattice.

    ``k_e = k_regular * (l_regular / l0) ** 2``.

    Derivation: under an isotropic strain ``eps`` (displacement ``u = eps x``)
    every element, whatever its direction, stretches by ``eps * l``, its own
    length. The regular element of length ``l_regular`` then stores
    ``1/2 k_regular (eps l_regular)^2``; the perturbed element of rest length
    ``l0`` stores ``1/2 k_e (eps l0)^2``, which equals it exactly for the rule
    above. Element by element, hence in total, the perturbed lattice stores the
    energy of the regular one under every isotropic strain: its bulk modulus is
    that of the regular lattice (eq. 3) for every perturbation, while
    deviatoric stiffness and strength vary locally with the geometry. (The
    simpler ``k_e = k l_regular / l0`` would keep the force per unit strain,
    ``k_e l0``, instead of the energy.)

    Parameters
    ----------
    k_regular : float or (E,) array
        Stiffness of the element in the regular lattice, N/m.
    l_regular : (E,) array
        Length of the same element in the regular lattice, m.
    l0 : (E,) array
        Rest length of the element in the perturbed lattice, m.

    Returns
    -------
    (E,) float64
        k_e, N/m.
    """
    l_regular = np.asarray(l_regular, dtype=np.float64)
    l0 = np.asarray(l0, dtype=np.float64)
    if np.any(l0 <= 0.0):
        raise ValueError("element rest lengths l0 must be positive (coincident nodes?)")
    return np.asarray(k_regular, dtype=np.float64) * (l_regular / l0) ** 2


def truncated_gaussian(nominal, cov: float, rng: np.random.Generator, *, name: str = "cov"):
    """Gaussian values about ``nominal``, truncated symmetrically.

    Each value is ``nominal * (1 + cov * z)`` with z standard normal, redrawn
    (rejection, only the rejected ones) until ``|cov z| <= w``,
    ``w = min(3 cov, 0.95)``: every value lies in ``nominal * [1 - w, 1 + w]``,
    is positive, and the mean stays ``nominal`` (symmetric truncation). The
    realised standard deviation is that of the truncated normal, slightly below
    ``cov * nominal`` (factor 0.9866 for the 3-sigma truncation). ``cov = 0``
    gives ``nominal`` exactly. The draws do not depend on ``cov`` as long as
    ``cov <= 0.95 / 3``, so configurations that differ only in their spreads
    share the same random numbers.

    Parameters
    ----------
    nominal : (E,) array
        Nominal (mean) values.
    cov : float
        Coefficient of variation of the parent Gaussian, in [0, 1].
    rng : numpy.random.Generator
    name : str
        Config key named in error messages.

    Returns
    -------
    (E,) float64
    """
    cov = _number(name, cov, 0.0, 1.0)
    nominal = np.asarray(nominal, dtype=np.float64)
    z = rng.standard_normal(nominal.shape)
    if cov > 0.0:
        zmax = min(3.0 * cov, _MAX_HALF_WIDTH) / cov
        bad = np.flatnonzero(np.abs(z) > zmax)
        while bad.size:
            z[bad] = rng.standard_normal(bad.size)
            bad = bad[np.abs(z[bad]) > zmax]
    return nominal * (1.0 + cov * z)


def sample_material(lattice: Lattice, positions_m: np.ndarray, rng: np.random.Generator, *,
                    youngs_modulus_Pa: float, calibration: str, density_kg_m3: float,
                    thickness_m: float, damping_ratio: float, critical_strain: float,
                    weak_fraction: float, weak_factor: float, cov_stiffness: float,
                    cov_damping: float, cov_strength: float,
                    weak_cluster_radius_m: float = 0.0) -> dict:
    """Draw the random element properties of one sheet (paper, section 2.3).

    Nominal values, element by element:

    * rest length ``l0`` = element length in ``positions_m``; ``l_regular`` =
      the same element's length in ``lattice.positions_m``;
    * stiffness ``k = length_adjusted_stiffness(regular_stiffness(E,
      calibration, t), l_regular, l0)``;
    * damping ``c = 2 damping_ratio sqrt(k mu_reg)``, ``mu_reg = rho t
      cell_area / 2`` the reduced mass of two regular interior nodes: Table 1's
      "damping 0.01" read as the damping ratio of each element's own two-mass
      oscillator;
    * elongation limit ``dl_lim = critical_strain * l0``.

    Then k, c and dl_lim are each drawn by :func:`truncated_gaussian` (mean the
    nominal value, parent std ``cov * nominal``, truncated to ``nominal (1 +-
    w)``, ``w = min(3 cov, 0.95)``), in that order, and exactly
    ``round(weak_fraction * E)`` distinct elements (``rng.choice`` without
    replacement) are made weak, their dl_lim multiplied by ``weak_factor``;
    with ``weak_cluster_radius_m > 0`` they are drawn as weak *clusters*
    instead (:func:`weak_clusters`). The draw order is fixed and every draw vectorised, so the same generator
    state gives the same arrays bit for bit.

    Parameters
    ----------
    lattice : Lattice
        The regular lattice (elements, reference lengths, cell area).
    positions_m : (N, 2) float
        The (perturbed) node positions, m.
    rng : numpy.random.Generator
    youngs_modulus_Pa : float
        Modulus E, Pa (> 0), read according to ``calibration``.
    calibration : {"paper", "youngs"}
        See :func:`regular_stiffness`.
    density_kg_m3 : float
        Ice density, kg/m^3 (> 0).
    thickness_m : float
        Sheet thickness, m (> 0).
    damping_ratio : float
        Element damping ratio, >= 0.
    critical_strain : float
        Critical elongation as a fraction of the element length, in (0, 1].
    weak_fraction : float
        Fraction of weak elements, in [0, 1].
    weak_factor : float
        Factor on the weak elements' dl_lim, in (0, 1].
    cov_stiffness, cov_damping, cov_strength : float
        Coefficients of variation of k, c, dl_lim, in [0, 1].
    weak_cluster_radius_m : float
        0: weak elements independent of each other; > 0: weak clusters of
        this radius, m (the paper's "several weak clusters", section 2.3).

    Returns
    -------
    dict of (E,) arrays
        ``k_N_m`` (N/m), ``c_N_s_m`` (N s/m), ``l0_m`` (m), ``dl_lim_m`` (m),
        ``weak`` (bool).
    """
    rho = _number("material.density_kg_m3", density_kg_m3, 0.0, math.inf,
                  lo_open=True, hi_open=True)
    t = _number("sheet.thickness_m", thickness_m, 0.0, math.inf, lo_open=True, hi_open=True)
    zeta = _number("material.damping_ratio", damping_ratio, 0.0, math.inf, hi_open=True)
    eps_c = _number("material.critical_strain", critical_strain, 0.0, 1.0, lo_open=True)
    f_weak = _number("material.weak_fraction", weak_fraction, 0.0, 1.0)
    a_weak = _number("material.weak_factor", weak_factor, 0.0, 1.0, lo_open=True)
    covs = {key: _number(f"material.{key}", val, 0.0, 1.0)
            for key, val in (("cov_stiffness", cov_stiffness), ("cov_damping", cov_damping),
                             ("cov_strength", cov_strength))}
    k_reg = regular_stiffness(youngs_modulus_Pa, calibration, t)

    pos = np.asarray(positions_m, dtype=np.float64)
    if pos.shape != lattice.positions_m.shape:
        raise ValueError(f"positions_m must have shape {lattice.positions_m.shape}, "
                         f"got {pos.shape}")
    elements = lattice.elements
    n_el = elements.shape[0]
    l0 = element_lengths(pos, elements)
    l_reg = element_lengths(lattice.positions_m, elements)
    k_nom = length_adjusted_stiffness(k_reg, l_reg, l0)
    mu_reg = rho * t * float(lattice.cell_area_m2) / 2.0
    c_nom = 2.0 * zeta * np.sqrt(k_nom * mu_reg)
    dl_nom = eps_c * l0

    k = truncated_gaussian(k_nom, covs["cov_stiffness"], rng, name="material.cov_stiffness")
    c = truncated_gaussian(c_nom, covs["cov_damping"], rng, name="material.cov_damping")
    dl_lim = truncated_gaussian(dl_nom, covs["cov_strength"], rng, name="material.cov_strength")
    n_weak = int(round(f_weak * n_el))
    radius = _number("material.weak_cluster_radius_m", weak_cluster_radius_m, 0.0, math.inf,
                     hi_open=True)
    weak = np.zeros(n_el, dtype=bool)
    if radius > 0.0:
        weak[weak_clusters(0.5 * (pos[elements[:, 0]] + pos[elements[:, 1]]), n_weak,
                           radius, rng)] = True
    else:
        weak[rng.choice(n_el, size=n_weak, replace=False)] = True
    dl_lim[weak] *= a_weak
    return {"k_N_m": k, "c_N_s_m": c, "l0_m": l0, "dl_lim_m": dl_lim, "weak": weak}


def weak_clusters(midpoints_m: np.ndarray, n_weak: int, radius_m: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Indices of exactly ``n_weak`` elements grouped in discs of ``radius_m``.

    Cluster centres are drawn uniformly over the elements' bounding box, one
    after the other; each makes the not-yet-weak elements whose midpoint
    (``midpoints_m``, (E, 2), m) lies within ``radius_m`` weak. The last
    cluster keeps only its elements nearest to its centre, so the count is
    exact. Deterministic for a given generator state.
    """
    from scipy.spatial import cKDTree

    if n_weak <= 0:
        return np.zeros(0, dtype=np.int64)
    lo = midpoints_m.min(axis=0)
    hi = midpoints_m.max(axis=0)
    tree = cKDTree(midpoints_m)
    taken = np.zeros(midpoints_m.shape[0], dtype=bool)
    chosen: list[np.ndarray] = []
    count = 0
    while count < n_weak:
        centre = lo + (hi - lo) * rng.random(2)
        idx = np.asarray(tree.query_ball_point(centre, radius_m), dtype=np.int64)
        idx = idx[~taken[idx]]
        if idx.size == 0:
            continue
        if count + idx.size > n_weak:
            d = np.hypot(*(midpoints_m[idx] - centre).T)
            idx = idx[np.argsort(d, kind="stable")[: n_weak - count]]
        taken[idx] = True
        chosen.append(idx)
        count += idx.size
    return np.sort(np.concatenate(chosen))
