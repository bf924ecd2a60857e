"""A scene compiled into its parts: the force field and the constraint set.

:class:`Model` is the container of one run: it builds, from the scene, the
:class:`~icelattice.forcefield.ForceField` (bonds, crack lips, structure friction,
applied forces: everything that acts on the nodes besides the constraints) and the
:class:`~icelattice.contact.constraints.ConstraintSet` (the pushed edge, the
structure-contact sets, a spring-mounted structure), allocating every per-run array once
so that the time loop allocates nothing. The integrators call those two; the model's
former attributes stay readable under their names as properties delegating to the part
that owns them (the compiled loops, the energy books and the recorder read them).
:class:`State` is the plain-array dynamic state.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contact.constraints import ConstraintSet
from .contact.lips import LipContacts
from .forcefield import (AppliedForces, Bonds, CrackLips, ForceField, ForceTerms,
                         StructureFriction)
from .scene import Scene
from .sheet import ROLE_PUSHED

__all__ = ["ForceTerms", "Model", "State"]


@dataclass
class State:
    """Dynamic state: positions x (m), velocities v (m/s), accelerations a (m/s^2), (N, 2) each,
    and f, the total non-constraint force at (x, v) (N)."""

    t: float
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    f: np.ndarray


def _delegate(part: str, name: str, doc: str = ""):
    """A property reading (and writing) ``self.<part>.<name>``."""
    def get(self):
        return getattr(getattr(self, part), name)

    def put(self, value):
        setattr(getattr(self, part), name, value)

    return property(get, put, doc=doc or f"``{part}.{name}``")


class Model:
    """The parts of one run of ``scene``; see the module docstring.

    ``forcefield`` (:class:`~icelattice.forcefield.ForceField`) and ``constraints``
    (:class:`~icelattice.contact.constraints.ConstraintSet`) are what the integrators use.
    """

    def __init__(self, scene: Scene, implicit: bool):
        sh = scene.sheet
        self.scene = scene
        self.n = n = sh.n_nodes
        mass = sh.mass_kg
        self.constraints = cons = ConstraintSet(scene, sh.role == ROLE_PUSHED, mass)
        bonds = Bonds(sh, mass, implicit)
        lips = LipContacts(n, sh.elements, self._boundary_nodes(sh), scene.lip_distance_factor,
                           sh.spacing_m, scene.lip_skin_m, scene.k_lip_N_m,
                           scene.c_lip_N_s_m, scene.mu_ice, mass, scene.dt_s)
        self.forcefield = ForceField(mass, bonds, CrackLips(lips, scene.lips_enabled, bonds.alive),
                                     StructureFriction(cons, scene.mu_structure),
                                     AppliedForces(scene.applied_force_N, n))
        if scene.lips_enabled:
            lips.activate_if_fragmented()
        cons.refresh_candidates(sh.positions_m, force=True)
        self._warm_up()

    def _warm_up(self):
        """Dispatch every contact kernel once on empty input, so that loading them from
        numba's cache (or compiling) happens at set-up, not inside the timed loop."""
        x = self.scene.sheet.positions_m
        self.constraints.warm_up(x)
        self.forcefield.bonds.warm_up(x)
        self.lips.warm_up(x)

    @staticmethod
    def _boundary_nodes(sh) -> np.ndarray:
        deg = np.bincount(sh.elements.ravel(), minlength=sh.n_nodes)
        return deg < 6

    # -- the constraint set --------------------------------------------------------------
    def refresh_candidates(self, x, force=False):
        """:meth:`ConstraintSet.refresh_candidates
        <icelattice.contact.constraints.ConstraintSet.refresh_candidates>`."""
        self.constraints.refresh_candidates(x, force)

    def apply_constraints(self):
        """:meth:`ConstraintSet.apply <icelattice.contact.constraints.ConstraintSet.apply>`."""
        self.constraints.apply()

    def update_contacts(self, s: State):
        """:meth:`ConstraintSet.update <icelattice.contact.constraints.ConstraintSet.update>`:
        multipliers and active sets after a step; returns the contact_out row."""
        return self.constraints.update(s)

    # -- the force field ------------------------------------------------------------------
    def friction(self, out):
        """Structure friction on slipping nodes from the lagged normal multipliers (N, 2)."""
        self.forcefield.friction.update(out)

    def total_force(self, x, v, f, step=-1, t=0.0, allow_break=True, terms=None, a=None,
                    lips=True, matrix=None, predictor=None):
        """:meth:`ForceField.forces <icelattice.forcefield.ForceField.forces>`: f = element +
        lip + structure-friction + applied forces at (x, v); returns ForceTerms."""
        return self.forcefield.forces(x, v, f, step=step, t=t, allow_break=allow_break,
                                      terms=terms, a=a, lips=lips, matrix=matrix,
                                      predictor=predictor)

    def lip_forces_implicit(self, x, v, f, ff, a_k, a_c):
        """:meth:`CrackLips.linearise <icelattice.forcefield.CrackLips.linearise>`."""
        return self.forcefield.lips.linearise(x, v, f, ff, a_k, a_c)

    @property
    def n_broken(self) -> int:
        return self.forcefield.bonds.n_broken

    # -- the former attributes, delegated to their owners (readers keep their names) ------
    # bonds
    mass = _delegate("forcefield", "mass")
    elements = _delegate("_bonds", "elements")
    k = _delegate("_bonds", "k")
    c = _delegate("_bonds", "c")
    l0 = _delegate("_bonds", "l0")
    dl_lim = _delegate("_bonds", "dl_lim")
    no_limit = _delegate("_bonds", "no_limit")
    alive = _delegate("_bonds", "alive")
    u = _delegate("_bonds", "u")
    length = _delegate("_bonds", "length")
    break_flags = _delegate("_bonds", "break_flags")
    matrix = _delegate("_bonds", "matrix")
    g = _delegate("_bonds", "g")
    f_broken = _delegate("_bonds", "f_broken")
    has_broken_force = _delegate("_bonds", "has_broken_force")
    breaks = _delegate("_bonds", "breaks")
    # crack lips, friction, applied forces
    lips = _delegate("_lips", "contacts")
    lips_enabled = _delegate("_lips", "enabled")
    f_fric = _delegate("_friction", "force")
    friction_state = _delegate("forcefield", "friction_state")
    f_applied = _delegate("_applied", "force")
    # the constraint set
    pushed = _delegate("constraints", "pushed")
    movable = _delegate("constraints", "movable")
    ctype = _delegate("constraints", "ctype")
    cnorm = _delegate("constraints", "cnorm")
    ctype_base = _delegate("constraints", "ctype_base")
    segments = _delegate("constraints", "segments")
    normals = _delegate("constraints", "normals")
    contact_enabled = _delegate("constraints", "enabled")
    mount = _delegate("constraints", "mount")
    mount_changes = _delegate("constraints", "mount_changes")
    cstate = _delegate("constraints", "cstate")
    cseg = _delegate("constraints", "cseg")
    slip_sign = _delegate("constraints", "slip_sign")
    lam_n = _delegate("constraints", "lam_n")
    cand = _delegate("constraints", "cand")
    n_cand = _delegate("constraints", "n_cand")
    contact_depth = _delegate("constraints", "contact_depth")
    cand_margin = _delegate("constraints", "cand_margin")
    cand_x_ref = _delegate("constraints", "cand_x_ref")
    contact_out = _delegate("constraints", "contact_out")

    @property
    def _bonds(self):
        return self.forcefield.bonds

    @property
    def _lips(self):
        return self.forcefield.lips

    @property
    def _friction(self):
        return self.forcefield.friction

    @property
    def _applied(self):
        return self.forcefield.applied
