"""The ice sheet as plain arrays.

A :class:`Sheet` is everything the time stepper needs to know about the ice:
reference node positions and lumped masses, and the element (spring-dashpot)
table. It holds no behaviour beyond a few derived counts, in the spirit of
"state as plain arrays": kernels take its arrays, not the object.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Node roles, stored as small integers in :attr:`Sheet.role`.
ROLE_FREE = 0
ROLE_PUSHED = 1  # the left edge, moved at the prescribed ice velocity
ROLE_FACE = 2  # the face that meets the structure (right edge)
ROLE_NAMES = ("free", "pushed", "face")


@dataclass
class Sheet:
    """A lattice ice sheet of unit (or ``thickness_m``) thickness.

    Attributes
    ----------
    positions_m : (N, 2) float64
        Reference (stress-free) node positions, m.
    mass_kg : (N,) float64
        Lumped node masses ``rho * cell area * thickness``, kg.
    role : (N,) int8
        One of ``ROLE_FREE``, ``ROLE_PUSHED``, ``ROLE_FACE``.
    elements : (E, 2) int32
        Node indices ``i < j`` of each element, no duplicates.
    k_N_m : (E,) float64
        Axial spring stiffness, N/m.
    c_N_s_m : (E,) float64
        Axial dashpot coefficient, N s/m.
    l0_m : (E,) float64
        Rest length (reference distance between the element's nodes), m.
    dl_lim_m : (E,) float64
        Elongation (tension or compression) beyond which the element breaks, m.
    weak : (E,) bool
        Whether the element was drawn as a weak element.
    length_m, width_m, spacing_m, thickness_m : float
        Sheet extent along x and y, mean lattice spacing h, thickness t (m).
    meta : dict
        Provenance (seed, config hash, ...), carried into the sheet file.
    """

    positions_m: np.ndarray
    mass_kg: np.ndarray
    role: np.ndarray
    elements: np.ndarray
    k_N_m: np.ndarray
    c_N_s_m: np.ndarray
    l0_m: np.ndarray
    dl_lim_m: np.ndarray
    weak: np.ndarray
    length_m: float
    width_m: float
    spacing_m: float
    thickness_m: float = 1.0
    meta: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return int(self.positions_m.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.elements.shape[0])

    def __post_init__(self):
        self.positions_m = np.ascontiguousarray(self.positions_m, dtype=np.float64)
        self.mass_kg = np.ascontiguousarray(self.mass_kg, dtype=np.float64)
        self.role = np.ascontiguousarray(self.role, dtype=np.int8)
        self.elements = np.ascontiguousarray(self.elements, dtype=np.int32)
        for name in ("k_N_m", "c_N_s_m", "l0_m", "dl_lim_m"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name), dtype=np.float64))
        self.weak = np.ascontiguousarray(self.weak, dtype=bool)
        n, e = self.n_nodes, self.n_elements
        if self.positions_m.shape != (n, 2) or self.mass_kg.shape != (n,) or self.role.shape != (n,):
            raise ValueError("sheet node arrays must have shapes (N, 2), (N,), (N,)")
        if self.elements.shape != (e, 2):
            raise ValueError("sheet.elements must have shape (E, 2)")
        for name in ("k_N_m", "c_N_s_m", "l0_m", "dl_lim_m", "weak"):
            if getattr(self, name).shape != (e,):
                raise ValueError(f"sheet.{name} must have shape ({e},)")
