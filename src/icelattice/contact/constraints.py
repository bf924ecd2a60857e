"""The constraint set of a run: the prescribed edge and the structure-contact sets.

:class:`ConstraintSet` owns, as plain arrays, what constrains the nodes' motion:

- the per-node constraint arrays a solve or an explicit update reads, ``ctype`` (N,) int8
  (:mod:`icelattice.constants`) and ``cnorm`` (N, 2) unit normals, rebuilt by
  :meth:`ConstraintSet.apply` from the base (the pushed edge ``FULLY_FIXED``) and the
  structure-contact sets;
- the structure-contact sets (paper section 3.1, :mod:`icelattice.contact.structure`):
  the candidate nodes near the structure ``cand[:n_cand]``, each node's state ``cstate``,
  segment ``cseg``, slip direction ``slip_sign`` and lagged normal multiplier ``lam_n``
  (N), the structure's ``segments`` (S, 2, 2, m) and ``normals`` (S, 2);
- a spring-mounted structure's state ``mount``
  (:class:`icelattice.contact.mount.MountState`, None when rigid): the contact is relative
  to it, and the contact nodes move with it as one body.

The integrators call :meth:`apply` before a step and read ``ctype``/``cnorm``; the time
loop calls :meth:`refresh_candidates` and :meth:`update` after it. The structure friction
that the lagged multipliers give is a force, not a constraint: it is
:class:`icelattice.forcefield.StructureFriction`, a part of the force field, which reads
these sets.
"""
from __future__ import annotations

import numpy as np

from ..constants import FULLY_FIXED, UNCONSTRAINED
from ..integrators.kernels import max_displacement2
from . import mount as cmount
from . import structure as cs


class ConstraintSet:
    """Constraints of one run of ``scene`` (see the module docstring).

    ``pushed`` (N,) bool marks the prescribed edge, ``mass`` (N,) the node masses (kg,
    shared with the force field: the contact update computes multipliers ``m a - f``).
    """

    def __init__(self, scene, pushed, mass):
        sh = scene.sheet
        n = sh.n_nodes
        self.mass = mass
        self.mu = float(scene.mu_structure)
        self.pushed = pushed
        self.movable = ~pushed
        self.ctype = np.zeros(n, dtype=np.int8)
        self.cnorm = np.zeros((n, 2))
        self.ctype_base = np.where(pushed, FULLY_FIXED, UNCONSTRAINED).astype(np.int8)
        self.ctype[:] = self.ctype_base
        st = scene.structure
        self.segments = np.ascontiguousarray(st.segments_m)
        self.normals = np.ascontiguousarray(st.normals)
        self.enabled = scene.contact_enabled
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

    def warm_up(self, x):
        """Dispatch every contact kernel once on empty input, so that loading them from
        numba's cache (or compiling) happens at set-up, not inside the timed loop."""
        none = np.zeros(0, dtype=np.int64)
        f_tmp = np.zeros_like(x)
        cs.constraint_arrays(none, 0, self.cstate, self.cseg, self.normals, self.ctype, self.cnorm)
        cs.friction_forces(none, 0, self.cstate, self.cseg, self.normals, self.slip_sign,
                           self.lam_n, 1.0, f_tmp)
        a = np.zeros_like(x)
        cs.update_contacts(x.copy(), a, a, a, self.mass, none, 0, self.cstate, self.cseg,
                           self.slip_sign, self.lam_n, self.segments, self.normals, 0.0,
                           self.contact_depth, self.contact_out)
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
            cmount.friction_x(none, 0, self.cstate, f_tmp)
            cmount.body_modes(none, 0, self.cstate, self.cseg, self.normals,
                              self.mount.body_idx, self.mount.body_c)

    # -- the structure-contact sets ------------------------------------------------------
    def refresh_candidates(self, x, force=False):
        """Re-select the nodes near the structure when anything moved a margin/2."""
        if not self.enabled:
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

    def apply(self):
        """Constraint arrays (ctype, cnorm) for the next solve from the contact sets."""
        self.ctype[:] = self.ctype_base
        if self.n_cand:
            cs.constraint_arrays(self.cand, self.n_cand, self.cstate, self.cseg, self.normals,
                                 self.ctype, self.cnorm)
            # the pushed edge keeps its prescription even if it touches the structure
            self.ctype[self.pushed] = FULLY_FIXED

    def update(self, s):
        """Multipliers and active sets after a step (state ``s``: x, v, a, f); returns the
        contact_out row (normal and tangential force, penetration, impact and stick losses,
        contact count)."""
        if not self.n_cand:
            self.contact_out[:] = 0.0
            return self.contact_out
        if self.mount is not None:
            self.mount_changes = cmount.update_contacts_moving(
                s.x, s.v, s.a, s.f, self.mass, self.cand, self.n_cand, self.cstate, self.cseg,
                self.slip_sign, self.lam_n, self.segments, self.normals, self.mu,
                self.contact_depth, self.mount.mass_kg, self.mount.q, self.contact_out)
            return self.contact_out
        cs.update_contacts(s.x, s.v, s.a, s.f, self.mass, self.cand, self.n_cand, self.cstate,
                           self.cseg, self.slip_sign, self.lam_n, self.segments, self.normals,
                           self.mu, self.contact_depth, self.contact_out)
        return self.contact_out

    # -- the contact nodes and a spring-mounted structure as one body ----------------------
    # (icelattice.contact.mount; only with ``mount`` set)
    def body_accel(self, f, mass, fric_x, a):
        """a (projected f/m on entry) and the structure's A, the contact nodes and the
        structure as one body (:func:`icelattice.contact.mount.body_accel`)."""
        ms = self.mount
        cmount.body_accel(f, mass, self.cand, self.n_cand, self.cstate, self.cseg,
                          self.normals, fric_x, ms.mass_kg, ms.stiffness_N_m, ms.damping_N_s_m,
                          ms.q, a)

    def candidate_accel(self, f, mass, a):
        """The candidates' accelerations after the contact sets changed
        (:func:`icelattice.contact.mount.candidate_accel`)."""
        cmount.candidate_accel(f, mass, self.cand, self.n_cand, self.cstate, self.cseg,
                               self.normals, a)

    def body_modes(self):
        """The contact nodes and their modes into ``mount.body_idx``/``body_c``; returns
        their count (:func:`icelattice.contact.mount.body_modes`), 0 without candidates."""
        if not self.n_cand:
            return 0
        ms = self.mount
        return cmount.body_modes(self.cand, self.n_cand, self.cstate, self.cseg, self.normals,
                                 ms.body_idx, ms.body_c)

    def set_body_components(self, value, y):
        """The contact nodes' constrained components of ``y`` (N, 2) set to ``value`` times
        their modes (:func:`icelattice.contact.mount.set_body_components`)."""
        cmount.set_body_components(self.cand, self.n_cand, self.cstate, self.cseg,
                                   self.normals, value, y)
