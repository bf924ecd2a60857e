"""A scene compiled into arrays, and the forces acting on it.

:class:`Model` owns the per-run arrays (material, alive mask, sparse pattern,
contact state, work buffers) so that the time loop allocates nothing.
:class:`State` is the plain-array dynamic state. ``Model.total_force``
evaluates everything that acts on the nodes besides the constraints: element
forces with the failure rule (eq. 5, section 2.2), crack-lip forces (eq. 7)
and structure friction of slipping nodes (eq. 15).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assembly import SystemMatrix
from .constants import FULLY_FIXED, UNCONSTRAINED
from .contact import mount as cmount
from .contact import structure as cs
from .contact.lips import LipContacts
from .forces import broken_element_forces, element_forces, element_forces_assemble
from .integrators.kernels import max_displacement2
from .scene import Scene
from .sheet import ROLE_PUSHED


_NO_PREDICT = np.zeros(2)


@dataclass
class State:
    """Dynamic state: positions x (m), velocities v (m/s), accelerations a (m/s^2), (N, 2) each,
    and f, the total non-constraint force at (x, v) (N)."""

    t: float
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    f: np.ndarray


@dataclass
class ForceTerms:
    """Energy-relevant by-products of one force evaluation."""

    strain_J: float = 0.0  # elements + lip springs
    damping_W: float = 0.0  # element and lip dashpots
    lip_friction_W: float = 0.0
    fracture_J: float = 0.0  # energy of elements broken in this evaluation
    n_new_breaks: int = 0
    n_lip_contacts: int = 0


class Model:
    """Arrays of one run of ``scene``; see the module docstring."""

    def __init__(self, scene: Scene, implicit: bool):
        sh = scene.sheet
        self.scene = scene
        n, e = sh.n_nodes, sh.n_elements
        self.n = n
        self.mass = sh.mass_kg
        self.elements = sh.elements
        self.k = sh.k_N_m
        self.c = sh.c_N_s_m
        self.l0 = sh.l0_m
        self.dl_lim = sh.dl_lim_m
        self.no_limit = np.full(e, np.inf)
        self.alive = np.ones(e, dtype=np.uint8)
        self.u = np.zeros((e, 2))
        self.length = sh.l0_m.copy()
        self.break_flags = np.zeros(e, dtype=np.uint8)
        self.pushed = sh.role == ROLE_PUSHED
        self.movable = ~self.pushed
        # constraints: pushed edge fully prescribed; contacts added per step
        self.ctype = np.zeros(n, dtype=np.int8)
        self.cnorm = np.zeros((n, 2))
        self.ctype_base = np.where(self.pushed, FULLY_FIXED, UNCONSTRAINED).astype(np.int8)
        self.ctype[:] = self.ctype_base
        self.matrix = SystemMatrix.for_sheet(n, sh.elements) if implicit else None
        self.g = np.zeros((n, 2))
        self._zero_a = np.zeros((n, 2))
        self.all_nodes = np.ones(n, dtype=bool)
        # structure contact
        st = scene.structure
        self.segments = np.ascontiguousarray(st.segments_m)
        self.normals = np.ascontiguousarray(st.normals)
        self.contact_enabled = scene.contact_enabled
        # a spring-mounted structure (icelattice.contact.mount): its own state; None when rigid
        self.mount = None
        self.mount_changes = 0  # contact-state changes of the last update (spring mount)
        if scene.mount == "spring":
            self.mount = cmount.MountState.for_scene(scene, n)
            self.segments = self.segments.copy()  # translated in place as the structure moves
        self.cstate = np.zeros(n, dtype=np.int8)
        self.cseg = np.full(n, -1, dtype=np.int32)
        self.slip_sign = np.zeros(n)
        self.lam_n = np.zeros(n)
        self.cand = np.empty(n, dtype=np.int64)
        self.n_cand = 0
        h = sh.spacing_m
        self.contact_depth = 0.5 * h  # a node deeper than this behind a segment is not caught
        self.cand_margin = 2.0 * h
        self.cand_x_ref = sh.positions_m.copy()
        self.contact_out = np.zeros(6)
        self.f_fric = np.zeros((n, 2))
        self.f_broken = np.zeros((n, 2))
        # friction (structure + lips) in the last exact evaluation (the friction an
        # integrator applied over a step is its own: ``friction_applied`` there)
        self.friction_state = np.zeros((n, 2))
        self.has_broken_force = False
        self.f_applied = None
        if scene.applied_force_N is not None:
            self.f_applied = np.ascontiguousarray(scene.applied_force_N, dtype=np.float64)
            if self.f_applied.shape != (n, 2):
                raise ValueError(f"scene.applied_force_N must have shape ({n}, 2)")
        # crack lips
        boundary = self._boundary_nodes(sh)
        self.lips = LipContacts(n, sh.elements, boundary, scene.lip_distance_factor,
                                sh.spacing_m, scene.lip_skin_m, scene.k_lip_N_m,
                                scene.c_lip_N_s_m, scene.mu_ice, sh.mass_kg, scene.dt_s)
        self.lips_enabled = scene.lips_enabled
        if self.lips_enabled:
            self.lips.activate_if_fragmented()
        self.breaks: list[tuple] = []  # (step, time, element ids, (k, 2) midpoints at the break)
        self.refresh_candidates(sh.positions_m, force=True)
        self._warm_up()

    def _warm_up(self):
        """Dispatch every contact kernel once on empty input, so that loading them from
        numba's cache (or compiling) happens at set-up, not inside the timed loop."""
        x = self.scene.sheet.positions_m
        none = np.zeros(0, dtype=np.int64)
        cs.constraint_arrays(none, 0, self.cstate, self.cseg, self.normals, self.ctype, self.cnorm)
        cs.friction_forces(none, 0, self.cstate, self.cseg, self.normals, self.slip_sign,
                           self.lam_n, 1.0, self.f_fric)
        a = np.zeros_like(x)
        cs.update_contacts(x.copy(), a, a, a, self.mass, none, 0, self.cstate, self.cseg,
                           self.slip_sign, self.lam_n, self.segments, self.normals, 0.0,
                           self.contact_depth, self.contact_out)
        broken_element_forces(x, x, self.elements, self.k, self.c, self.l0, none,
                              np.zeros_like(x))
        self.lips.warm_up(x)
        if self.mount is not None:
            q = self.mount.q.copy()
            cmount.update_contacts_moving(x.copy(), a, a, a, self.mass, none, 0, self.cstate,
                                          self.cseg, self.slip_sign, self.lam_n, self.segments,
                                          self.normals, 0.0, self.contact_depth, 1.0, q,
                                          self.contact_out)
            cmount.body_accel(a, self.mass, none, 0, self.cstate, self.cseg, self.normals, 0.0,
                              1.0, 0.0, 0.0, q, a.copy())
            cmount.verlet_drift(q, 0.0, self.segments.copy(), self.segments.copy())
            cmount.verlet_close(q, self.mount.books.copy(), 0.0, 0.0, 0.0)
            cmount.energies(q, self.mount.books, 1.0, 1.0)
            cmount.candidate_accel(a, self.mass, none, 0, self.cstate, self.cseg, self.normals,
                                   a.copy())
            self.mount.place(self.segments)
            cmount.friction_x(none, 0, self.cstate, self.f_fric)
            cmount.body_modes(none, 0, self.cstate, self.cseg, self.normals,
                              self.mount.body_idx, self.mount.body_c)

    @staticmethod
    def _boundary_nodes(sh) -> np.ndarray:
        deg = np.bincount(sh.elements.ravel(), minlength=sh.n_nodes)
        return deg < 6

    # -- structure contact -------------------------------------------------
    def refresh_candidates(self, x, force=False):
        """Re-select the nodes near the structure when anything moved a margin/2."""
        if not self.contact_enabled:
            self.n_cand = 0
            return
        if self.mount is None:
            if not force and max_displacement2(x, self.cand_x_ref) < (0.5 * self.cand_margin) ** 2:
                return
        else:
            # relative motion: nodes and the structure together moved less than margin/2
            room = 0.5 * self.cand_margin - abs(self.mount.q[cmount.U] - self.mount.u_ref)
            if not force and room > 0.0 and max_displacement2(x, self.cand_x_ref) < room * room:
                return
            self.mount.u_ref = float(self.mount.q[cmount.U])
        old = self.cand[: self.n_cand].copy()
        self.n_cand = cs.find_candidates(x, self.movable, self.segments, self.normals,
                                         self.cand_margin, self.cand)
        # nodes in contact always stay candidates
        keep = old[self.cstate[old] != cs.FREE]
        if keep.size:
            merged = np.union1d(self.cand[: self.n_cand], keep)
            self.n_cand = merged.size
            self.cand[: self.n_cand] = merged
        self.cand_x_ref[:] = x

    def apply_constraints(self):
        """Constraint arrays (ctype, cnorm) for the next solve from the contact sets."""
        self.ctype[:] = self.ctype_base
        if self.n_cand:
            cs.constraint_arrays(self.cand, self.n_cand, self.cstate, self.cseg, self.normals,
                                 self.ctype, self.cnorm)
            # the pushed edge keeps its prescription even if it touches the structure
            self.ctype[self.pushed] = FULLY_FIXED

    def friction(self, out):
        """Structure friction on slipping nodes from the lagged normal multipliers (N, 2)."""
        out[:, :] = 0.0
        if self.n_cand and self.scene.mu_structure > 0.0:
            cs.friction_forces(self.cand, self.n_cand, self.cstate, self.cseg, self.normals,
                               self.slip_sign, self.lam_n, self.scene.mu_structure, out)

    def update_contacts(self, s: State):
        """Multipliers and active sets after a step; returns the contact_out row."""
        if not self.n_cand:
            self.contact_out[:] = 0.0
            return self.contact_out
        if self.mount is not None:
            self.mount_changes = cmount.update_contacts_moving(
                s.x, s.v, s.a, s.f, self.mass, self.cand, self.n_cand, self.cstate, self.cseg,
                self.slip_sign, self.lam_n, self.segments, self.normals, self.scene.mu_structure,
                self.contact_depth, self.mount.mass_kg, self.mount.q, self.contact_out)
            return self.contact_out
        cs.update_contacts(s.x, s.v, s.a, s.f, self.mass, self.cand, self.n_cand, self.cstate,
                           self.cseg, self.slip_sign, self.lam_n, self.segments, self.normals,
                           self.scene.mu_structure, self.contact_depth, self.contact_out)
        return self.contact_out

    # -- forces -------------------------------------------------------------
    def total_force(self, x, v, f, step=-1, t=0.0, allow_break=True, terms=None, a=None,
                    lips=True, matrix=None, predictor=None):
        """f = element + lip + structure-friction forces at (x, v); returns ForceTerms.

        With ``allow_break`` the failure rule is applied (and recorded); Newton
        iterates evaluate trial states without it. ``matrix = (a_k, a_c, geometric)``
        (implicit integrators; None: forces only) makes the same pass assemble the
        system matrix ``M + a_k K + a_c C`` (s^2 and s times N/m, N s/m; ``geometric``:
        with the geometric stiffness) at (x, v) and store element directions and
        lengths; with ``predictor = ((dt, dt^2 (1-2 beta)/2), dt (1-gamma))`` (s, s^2;
        s) as well and ``a`` (N, 2) given, it also writes the linearised element force
        ``self.g`` at the next step's Newmark predictor built from ``a``. The integrator
        owns these coefficients and passes them on every call.
        """
        terms = terms or ForceTerms()
        # trial states see an infinite limit, so nothing breaks and alive is untouched
        limit = self.dl_lim if allow_break else self.no_limit
        if matrix is None:
            se, dp, fe, nb = element_forces(x, v, self.elements, self.k, self.c, self.l0, limit,
                                            self.alive, f, self.break_flags)
        else:
            a_k, a_c, geometric = matrix
            mat = self.matrix
            if predictor is not None and a is not None:
                c_x, c_v = predictor
                predict = True
            else:
                c_x, c_v, predict, a = _NO_PREDICT, 0.0, False, self._zero_a
            se, dp, fe, nb = element_forces_assemble(
                x, v, self.elements, self.k, self.c, self.l0, limit, self.alive, f,
                self.break_flags, self.u, self.length, mat.diag, mat.off,
                self.mass, a_k, a_c, geometric, a, c_x, c_v, self.g, predict)
        terms.strain_J = se
        terms.damping_W = dp
        terms.fracture_J = fe
        terms.n_new_breaks = nb
        self.has_broken_force = False
        if nb:
            idx = np.flatnonzero(self.break_flags)
            self.break_flags[idx] = 0
            xi = x[self.elements[idx, 0]]
            xj = x[self.elements[idx, 1]]
            self.breaks.append((step, t, idx, 0.5 * (xi + xj)))
            self.lips.add_broken(idx, self.l0[idx], np.hypot(*(xj - xi).T))
            self._broken_force(x, v, idx)
        self.friction_state[:] = 0.0  # all friction forces at (x, v)
        if self.lips_enabled and lips:
            pot, ldp, lfp, nact = self.lips.forces(x, v, self.alive, f, self.friction_state)
            terms.strain_J += pot
            terms.damping_W += ldp
            terms.lip_friction_W = lfp
            terms.n_lip_contacts = nact
        if self.n_cand and self.scene.mu_structure > 0.0:
            f += self.f_fric
            self.friction_state += self.f_fric
        if self.f_applied is not None:
            f += self.f_applied
        return terms

    def lip_forces_implicit(self, x, v, f, ff, a_k, a_c):
        """Crack-lip forces (N) at the Newmark predictors (x, v) of an implicit step added
        into ``f`` (their friction also into ``ff``), and their matrix blocks with the
        step's coefficients ``a_k`` (s^2), ``a_c`` (s) in ``lips.pblk``/``lips.pfr``
        (:meth:`~icelattice.contact.lips.LipContacts.forces_implicit`). Returns the number
        of pairs in those blocks, 0 with the lips disabled or inactive."""
        if not (self.lips_enabled and self.lips.active):
            return 0
        self.lips.forces_implicit(x, v, self.alive, f, ff, a_k, a_c)
        return self.lips.n_pairs

    def _broken_force(self, x, v, idx):
        """``f_broken`` (N, 2): the force the elements ``idx`` exerted at (x, v) just before
        they broke. The step that ended in this state was integrated with them intact, so
        the integrators and the energy books use it to close that step consistently."""
        broken_element_forces(x, v, self.elements, self.k, self.c, self.l0,
                              np.ascontiguousarray(idx, dtype=np.int64), self.f_broken)
        self.has_broken_force = True

    @property
    def n_broken(self) -> int:
        return int(self.alive.size - np.count_nonzero(self.alive))

