"""Sampling one random ice sheet: geometry, masses, material, in a fixed order."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .geometry import perturb_positions, triangular_lattice, voronoi_masses
from .material import sample_material
from .sheet import Sheet

__all__ = ["build_sheet", "sample_batch", "sample_sheet"]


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


def sample_batch(config: dict, velocity_index: int, first: int, count: int, out) -> Path:
    """Sample the sheets of realisations ``first .. first + count - 1`` at ``velocity_index``
    into the folder ``out``, one ``r{ri:05d}.parquet`` file each (:mod:`icelattice.sheet_io`).

    Realisation ri is drawn with ``realisation_seed(study.seed, velocity_index, ri)``
    (:func:`icelattice.study.realisation_seed`); each file's metadata holds its seed, the
    config hash, the velocity index and the realisation. A new folder appears only when
    complete: the sheets go into a temporary sibling that is renamed at the end, so a killed
    job leaves no half-filled folder under the final name (an existing, non-empty folder is
    written into). What ``icelattice sample --velocity-index`` and the workflow's sample
    jobs do. Returns ``out`` as a Path.
    """
    from .atomic_io import default_mode
    from .config import config_hash
    from .sheet_io import write_sheet
    from .study import realisation_seed, sheet_file_name

    if first < 0 or count < 1:
        raise ValueError(f"sample_batch: first = {first}, count = {count}: allowed first >= 0, "
                         f"count >= 1")
    h = config_hash(config)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for stale in out.parent.glob(f".{out.name}.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)
    fresh = not out.exists() or (out.is_dir() and not any(out.iterdir()))
    target = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.tmp-")) if fresh else out
    if fresh:
        target.chmod(default_mode(directory=True))  # mkdtemp's 0o700 -> what the umask allows
    try:
        for ri in range(first, first + count):
            seed = realisation_seed(config["study"]["seed"], velocity_index, ri)
            write_sheet(sample_sheet(config, seed), target / sheet_file_name(ri),
                        {"seed": seed, "config_hash": h, "velocity_index": velocity_index,
                         "realisation": ri})
        if fresh:
            os.replace(target, out)  # onto a missing or empty folder: atomic
    except BaseException:
        if fresh:
            shutil.rmtree(target, ignore_errors=True)
        raise
    return out
