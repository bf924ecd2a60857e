"""Sampling one random ice sheet: geometry, masses, material, in a fixed order."""
from __future__ import annotations

import numpy as np

from .geometry import perturb_positions, triangular_lattice, voronoi_masses
from .material import sample_material
from .sheet import Sheet

__all__ = ["build_sheet", "sample_sheet"]


def build_sheet(*, length_m: float, width_m: float, spacing_m: float, orientation: str = "y",
                perturbation: float, flat_faces: bool = True, thickness_m: float = 1.0,
                rng, **material_kwargs) -> Sheet:
    """Build one random sheet.

    Calls, in this order and with the same generator,
    :func:`~icelattice.geometry.triangular_lattice` (no randomness),
    :func:`~icelattice.geometry.perturb_positions`,
    :func:`~icelattice.geometry.voronoi_masses` (no randomness) and
    :func:`~icelattice.material.sample_material`. The same generator state
    (or seed) gives identical sheet arrays bit for bit.

    Parameters
    ----------
    length_m, width_m, spacing_m : float
        Sheet extent along x, y and nominal lattice spacing h, m.
    orientation : {"y", "x"}
        Lattice orientation (see :func:`~icelattice.geometry.triangular_lattice`).
    perturbation : float
        Node perturbation amplitude as a fraction of h, in [0, 0.45].
    flat_faces : bool
        Keep the pushed edge and the face flat.
    thickness_m : float
        Sheet thickness t, m.
    rng : numpy.random.Generator or seed
        Passed through :func:`numpy.random.default_rng` (a Generator is used
        as is, and advanced).
    **material_kwargs
        The keyword arguments of :func:`~icelattice.material.sample_material`
        other than ``thickness_m``: ``youngs_modulus_Pa``, ``calibration``,
        ``density_kg_m3``, ``damping_ratio``, ``critical_strain``,
        ``weak_fraction``, ``weak_factor``, ``cov_stiffness``, ``cov_damping``,
        ``cov_strength``.

    Returns
    -------
    Sheet
        ``meta`` holds the geometry choices (orientation, perturbation,
        flat_faces).
    """
    rng = np.random.default_rng(rng)
    if "density_kg_m3" not in material_kwargs:
        raise TypeError("build_sheet() missing keyword argument 'density_kg_m3'")
    lattice = triangular_lattice(length_m, width_m, spacing_m, orientation)
    positions = perturb_positions(lattice, perturbation, rng, flat_faces=flat_faces)
    mass = voronoi_masses(positions, lattice.length_m, lattice.width_m,
                          material_kwargs["density_kg_m3"], thickness_m)
    mat = sample_material(lattice, positions, rng, thickness_m=thickness_m, **material_kwargs)
    return Sheet(positions_m=positions, mass_kg=mass, role=lattice.role,
                 elements=lattice.elements, k_N_m=mat["k_N_m"], c_N_s_m=mat["c_N_s_m"],
                 l0_m=mat["l0_m"], dl_lim_m=mat["dl_lim_m"], weak=mat["weak"],
                 length_m=lattice.length_m, width_m=lattice.width_m,
                 spacing_m=lattice.spacing_m, thickness_m=float(thickness_m),
                 meta={"orientation": orientation, "perturbation": float(perturbation),
                       "flat_faces": bool(flat_faces)})


def sample_sheet(config: dict, rng) -> Sheet:
    """Sample the sheet a resolved config describes (``sheet`` and ``material`` sections)."""
    sh, mat = config["sheet"], config["material"]
    return build_sheet(length_m=sh["length_m"], width_m=sh["width_m"], spacing_m=sh["spacing_m"],
                       orientation=sh["orientation"], perturbation=sh["perturbation"],
                       flat_faces=sh["flat_faces"], thickness_m=sh["thickness_m"], rng=rng,
                       **mat)
