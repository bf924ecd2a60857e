"""The force field: the forces on the nodes besides the constraints, as parts.

Each part holds its own state as plain arrays and has the same call,
``part.forces(x, v, f, ff, terms, ...)``: it adds its force at (x, v) (m, m/s; (N, 2))
into ``f`` (N), the friction share of it also into ``ff`` (N), and its energy by-products
into ``terms`` (:class:`ForceTerms`). :class:`ForceField` sums them, always in this order
(the order fixes the bits of every sum):

1. :class:`Bonds`: the lattice's elements (eq. 5) with the failure rule (section 2.2),
   the break log, the force of the elements that broke in the evaluation; for implicit
   integrators also the system matrix ``M + a_k K + a_c C`` (:class:`~icelattice.assembly.
   SystemMatrix`) and the force linearised about the state (eq. 19), written in the same
   pass. The first part: its kernel starts ``f`` from zero.
2. :class:`CrackLips`: the crack-lip contacts (eq. 7, :class:`~icelattice.contact.lips.
   LipContacts`); for implicit integrators their forces and pair blocks linearised about
   the step's predictors (:meth:`CrackLips.linearise`).
3. :class:`StructureFriction`: Coulomb friction of the slipping contact nodes from the
   lagged normal multipliers (eq. 15), computed from the constraint set
   (:class:`~icelattice.contact.constraints.ConstraintSet`) by :meth:`StructureFriction.update`.
4. :class:`AppliedForces`: constant applied nodal forces, if the scene has any.

The integrators call the force field (and the constraint set); they read no model array.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assembly import SystemMatrix
from .contact import mount as cmount
from .contact import structure as cs
from .contact.lips import LipContacts, lip_friction_at
from .element_slots import ElementSlots, element_forces_slots, sync_weights
from .stencil_assembly import assemble_slots, bond_start_local_slots
from .stencil_matrix import S_BDT, S_BDV, S_L, S_UX, S_UY, reassemble_local_slots
from .forces import (bond_start_local, broken_element_forces, element_forces,
                     element_forces_assemble, node_elements, predicted_forces_local,
                     reassemble_local)

_NO_PREDICT = np.zeros(2)


@dataclass
class ForceTerms:
    """Energy-relevant by-products of one force evaluation."""

    strain_J: float = 0.0  # elements + lip springs
    damping_W: float = 0.0  # element and lip dashpots
    lip_damping_W: float = 0.0  # the lip dashpots' share of damping_W
    # the element dashpots' work over the step that ended at this evaluation (J; implicit
    # exact evaluations only, forces.element_forces_assemble's ``books``)
    damping_step_J: float = 0.0
    lip_friction_W: float = 0.0
    fracture_J: float = 0.0  # energy of elements broken in this evaluation
    n_new_breaks: int = 0
    n_lip_contacts: int = 0


class Bonds:
    """The lattice's elements: material arrays (E,) ``k`` (N/m), ``c`` (N s/m), ``l0``,
    ``dl_lim`` (m), ``elements`` (E, 2), the ``alive`` mask (E,) uint8, and the break log
    ``breaks`` (one entry per evaluation with breaks: step, time (s), element ids, (k, 2)
    midpoints at the break, m; a compiled loop appends one entry per call instead, with
    the step and time as (k,) arrays, one per break).

    Explicit (``implicit=False``): ``slots``, the elements in direction-major slots
    (:class:`~icelattice.element_slots.ElementSlots`; None for a sheet that is not a
    lattice), over which :meth:`forces` runs the element pass when it assembles nothing.

    Implicit (``implicit=True``): ``matrix`` (:class:`~icelattice.assembly.SystemMatrix`),
    the element directions ``u`` (E, 2) and lengths ``length`` (E,) of the last assembly
    and ``g`` (N, 2), the force linearised about it at the next predictor (N), and
    ``bstart`` (E, 4), each element's length (m), elongation rate and alpha-shifted
    elongation rate (m/s) at the start of the step (of the last exact evaluation; the
    length redone by :meth:`restart_books_at`), from which the next exact evaluation books
    the dashpots' work of its step.
    """

    def __init__(self, sheet, mass, implicit):
        e = sheet.n_elements
        self.mass = mass
        self.elements = sheet.elements
        self.k = sheet.k_N_m
        self.c = sheet.c_N_s_m
        self.l0 = sheet.l0_m
        self.dl_lim = sheet.dl_lim_m
        self.no_limit = np.full(e, np.inf)
        self.alive = np.ones(e, dtype=np.uint8)
        self.u = np.zeros((e, 2))
        self.length = sheet.l0_m.copy()
        self.bstart = np.zeros((e, 4))
        self.bstart[:, 0] = sheet.l0_m
        self.break_flags = np.zeros(e, dtype=np.uint8)
        self.matrix = SystemMatrix.for_sheet(sheet.n_nodes, sheet.elements) if implicit else None
        self.g = np.zeros((sheet.n_nodes, 2))
        self._zero_a = np.zeros((sheet.n_nodes, 2))
        self.f_broken = np.zeros((sheet.n_nodes, 2))
        self.has_broken_force = False
        # the node->element CSR (forces.node_elements) and the scratch of the HHT step's
        # local redo of g after a break (forces.predicted_forces_local); implicit only
        if implicit:
            self.ne_ptr, self.ne_idx = node_elements(sheet.n_nodes, sheet.elements)
        else:
            self.ne_ptr, self.ne_idx = np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
        self.ne_mark = np.zeros(sheet.n_nodes if implicit else 0, dtype=np.uint8)
        self.ne_buf = np.zeros(sheet.n_nodes if implicit else 0, dtype=np.int64)
        self.breaks: list[tuple] = []
        # the explicit element pass over direction-major slots (element_slots); the implicit
        # passes keep the element order
        self.slots = None if implicit else ElementSlots.for_sheet(
            sheet.n_nodes, sheet.elements, self.k, self.c, self.l0, self.dl_lim)
        self._slot_no_limit = None  # the slots' +inf limits, made at the first trial state

    def slot_args(self, allow_break=True):
        """The arrays :func:`icelattice.element_slots.element_forces_slots` takes after
        (x, v), in its order (the limits +inf without ``allow_break``); with no slots (an
        implicit pass, or a sheet that is not a lattice) empty arrays: zero directions."""
        sl = self.slots
        if sl is None:
            e2, e1 = np.zeros((0, 0)), np.zeros(0)
            return (np.zeros(0, dtype=np.int64), np.zeros((0, 0), dtype=np.int64), e2, e2,
                    e2, e2, e2, e1, e1, e1)
        if allow_break:
            lim = sl.dl_lim
        else:
            if self._slot_no_limit is None:
                self._slot_no_limit = np.full_like(sl.dl_lim, np.inf)
            lim = self._slot_no_limit
        return (sl.dirs, sl.element, sl.k, sl.c, sl.l0, lim, sl.w, sl.f0, sl.f1, sl.dl)

    def warm_up(self, x):
        """Dispatch the break-closing kernel once (cache load at set-up)."""
        broken_element_forces(x, x, self.elements, self.k, self.c, self.l0,
                              np.zeros(0, dtype=np.int64), np.zeros_like(x))

    def forces(self, x, v, f, ff, terms, step=-1, t=0.0, allow_break=True, matrix=None,
               predictor=None, a=None, books=None):
        """f = the element forces at (x, v) (set, not added: the first part); the failure
        rule applied with ``allow_break`` (trial states see an infinite limit: nothing
        breaks and ``alive`` is untouched). ``matrix = (a_k, a_c, geometric)`` (s^2, s,
        bool) assembles ``M + a_k K + a_c C`` at (x, v) in the same pass; with
        ``predictor = ((dt, dt^2 (1-2 beta)/2), dt (1-gamma))`` and ``a`` (N, 2) also the
        linearised force ``g`` at the next Newmark predictor built from ``a``
        (:func:`icelattice.forces.element_forces_assemble`); an assembling evaluation with
        ``allow_break`` (the step's exact one) and ``books = (alpha, gamma)`` (the HHT
        scheme's) also books the element dashpots' work over the step into
        ``terms.damping_step_J`` (J) and restarts ``bstart`` at (x, v).

        Returns None, or (ids, l0, length) of the elements broken here (for the lips);
        their force just before the break is then in ``f_broken`` (``has_broken_force``).
        """
        limit = self.dl_lim if allow_break else self.no_limit
        if matrix is None and self.slots is not None:
            sync_weights(self.alive, self.slots.element, self.slots.w)
            se, dp, fe, nb = element_forces_slots(x, v, *self.slot_args(allow_break),
                                                  self.alive, f, self.break_flags)
            dw = 0.0
        elif matrix is None:
            se, dp, fe, nb = element_forces(x, v, self.elements, self.k, self.c, self.l0, limit,
                                            self.alive, f, self.break_flags)
            dw = 0.0
        else:
            a_k, a_c, geometric = matrix
            b_al, b_gam = books if books is not None else (0.0, 0.5)
            mat = self.matrix
            if predictor is not None and a is not None:
                c_x, c_v = predictor
                predict = True
            else:
                c_x, c_v, predict, a = _NO_PREDICT, 0.0, False, self._zero_a
            st = mat.stencil
            if st is not None and not geometric and allow_break:
                st.sync_weights(self.alive)
                se, dp, fe, nb, dw = assemble_slots(
                    x, v, a, f, self.g, self.alive, self.break_flags, st.dirs, st.pad, st.blk,
                    st.nod, st.element, st.sf, st.scr, self.mass, a_k, a_c, c_x, c_v, predict,
                    bool(books is not None), b_al, b_gam)
                # the directions and lengths in the element order, for the local redos and
                # Python readers (the compiled loop fills them where a redo reads them)
                self.u[:, 0] = st.element_values(S_UX)
                self.u[:, 1] = st.element_values(S_UY)
                self.length[:] = st.element_values(S_L)
            elif st is not None:
                raise ValueError("the stencil matrix takes the one-solve step's exact "
                                 "evaluations only")
            else:
                se, dp, fe, nb, dw = element_forces_assemble(
                    x, v, self.elements, self.k, self.c, self.l0, limit, self.alive, f,
                    self.break_flags, self.u, self.length, mat.diag, mat.off,
                    self.mass, a_k, a_c, geometric, a, c_x, c_v, self.g, predict,
                    self.bstart, bool(allow_break and books is not None), b_al, b_gam)
        terms.damping_step_J = dw
        terms.strain_J = se
        terms.damping_W = dp
        terms.lip_damping_W = 0.0
        terms.fracture_J = fe
        terms.n_new_breaks = nb
        self.has_broken_force = False
        if not nb:
            return None
        idx = np.flatnonzero(self.break_flags)
        self.break_flags[idx] = 0
        xi = x[self.elements[idx, 0]]
        xj = x[self.elements[idx, 1]]
        self.breaks.append((step, t, idx, 0.5 * (xi + xj)))
        # the force the broken elements exerted at (x, v) just before they broke: the step
        # that ended in this state was integrated with them intact, so the integrators and
        # the energy books use it to close that step consistently
        broken_element_forces(x, v, self.elements, self.k, self.c, self.l0,
                              np.ascontiguousarray(idx, dtype=np.int64), self.f_broken)
        self.has_broken_force = True
        return idx, self.l0[idx], np.hypot(*(xj - xi).T)

    def predict_again(self, v, a, predictor, changed):
        """``g`` (N, 2), the last assembly's linearised force at the next predictor, redone
        after a changed at the nodes ``changed`` (int array; a superset will do) with the
        velocities ``v`` (N, 2): at every node of an element touching one of them
        (:func:`icelattice.forces.predicted_forces_local`, as the compiled HHT loop does;
        ``predictor = (c_x, c_v)`` as :meth:`forces` takes it). The HHT step's redo after
        the broken elements' correction of a. Returns ``g``."""
        c_x, c_v = predictor
        changed = np.ascontiguousarray(changed, dtype=np.int64)
        predicted_forces_local(changed, changed.size, self.ne_ptr, self.ne_idx, self.elements,
                               self.k, self.c, self.l0, self.alive, self.u, self.length, v,
                               a, np.ascontiguousarray(c_x, dtype=np.float64), float(c_v),
                               self.g, self.ne_mark, self.ne_buf)
        return self.g

    def reassemble_at(self, x, v, a, matrix, predictor, changed):
        """The last assembly's matrix values, element directions and lengths and ``g``
        redone at (x, v, a) after they changed at the nodes ``changed`` (int array; a
        superset will do): around them only, by the assembly's rule, so the same bits as a
        full assembly at the new state (:func:`icelattice.forces.reassemble_local`; the
        forces ``f`` are left). ``matrix``, ``predictor`` as :meth:`forces` takes them. The
        one-solve HHT step's redo after the contact update caught nodes. Returns the
        number of nodes redone."""
        a_k, a_c, geometric = matrix
        c_x, c_v = predictor
        changed = np.ascontiguousarray(changed, dtype=np.int64)
        mat = self.matrix
        head = (changed, changed.size, self.ne_ptr, self.ne_idx, x, v, self.elements,
                self.k, self.c, self.l0, self.alive, self.u, self.length)
        tail = (self.mass, float(a_k), float(a_c), bool(geometric), a,
                np.ascontiguousarray(c_x, dtype=np.float64), float(c_v), self.g,
                self.ne_mark, self.ne_buf)
        if mat.stencil is not None:
            return reassemble_local_slots(*head, *mat.stencil.args()[:5], *tail)
        return reassemble_local(*head, mat.diag, mat.off, *tail)

    @property
    def stencil(self):
        """The :class:`~icelattice.stencil_matrix.StencilPattern` the one-solve HHT assembles
        into, or None."""
        return self.matrix.stencil if self.matrix is not None else None

    def start_books_at_rates(self):
        """The dashpot books' alpha-shifted start rate set to the start rate (``bstart[:, 2]
        = bstart[:, 1]``, in the slots on the stencil): the first HHT step, whose state 0
        has no alpha share."""
        st = self.stencil
        if st is not None:
            st.sf[S_BDT] = st.sf[S_BDV]
        else:
            self.bstart[:, 2] = self.bstart[:, 1]

    def restart_books_at(self, x, v, changed):
        """``bstart`` redone at (x, v) around the nodes ``changed`` (int array; a superset
        will do; :func:`icelattice.forces.bond_start_local`): the HHT step's redo after the
        contact update moved or stopped nodes, so the next step books its dashpots' work
        from the state that update left."""
        changed = np.ascontiguousarray(changed, dtype=np.int64)
        st = self.stencil
        if st is not None:
            bond_start_local_slots(changed, changed.size, self.ne_ptr, self.ne_idx, x, v,
                                   self.elements, self.l0, st.slot_of, st.sf)
        else:
            bond_start_local(changed, changed.size, self.ne_ptr, self.ne_idx, x, v,
                             self.elements, self.l0, self.bstart)

    @property
    def n_broken(self) -> int:
        return int(self.alive.size - np.count_nonzero(self.alive))


class CrackLips:
    """The crack-lip contacts (:class:`~icelattice.contact.lips.LipContacts` ``contacts``)
    between the lips of broken elements; ``enabled`` False: none (the breaks are still
    registered). ``alive`` (E,) is the bonds' mask (a pair joined by an intact element
    does not touch)."""

    def __init__(self, contacts: LipContacts, enabled, alive):
        self.contacts = contacts
        self.enabled = enabled
        self.alive = alive

    def register_breaks(self, idx, l0, length):
        """The elements ``idx`` broke at lengths ``length`` (m; rest lengths ``l0``): their
        nodes become lip candidates."""
        self.contacts.add_broken(idx, l0, length)

    def forces(self, x, v, f, ff, terms, **_):
        """Lip forces at (x, v) added into f, their friction into ff; the spring energy and
        dashpot power added to ``terms``, the friction power and active count set."""
        if not self.enabled:
            return
        pot, ldp, lfp, nact = self.contacts.forces(x, v, self.alive, f, ff)
        terms.strain_J += pot
        terms.damping_W += ldp
        terms.lip_damping_W = ldp
        terms.lip_friction_W = lfp
        terms.n_lip_contacts = nact

    def linearise(self, x, v, f, ff, a_k, a_c):
        """Lip forces (N) at the Newmark predictors (x, v) of an implicit step added into
        ``f`` (their friction also into ``ff``), and their matrix blocks with the step's
        coefficients ``a_k`` (s^2), ``a_c`` (s)
        (:meth:`~icelattice.contact.lips.LipContacts.forces_implicit`). Returns the number
        of pairs in those blocks (:meth:`blocks`), 0 with the lips disabled or inactive."""
        if not (self.enabled and self.contacts.active):
            return 0
        self.contacts.forces_implicit(x, v, self.alive, f, ff, a_k, a_c)
        return self.contacts.n_pairs

    def blocks(self):
        """(pairs (P, 2) int64, pblk (P, 3), pfr (P, 3)): the node pairs and their matrix
        blocks and friction dashpots of the last :meth:`linearise` (first n rows valid)."""
        c = self.contacts
        return c.pairs, c.pblk, c.pfr

    def friction_at(self, v, n_pairs, out):
        """out (N, 2) += the linearised lip friction of the last :meth:`linearise` at the
        velocities v (:func:`icelattice.contact.lips.lip_friction_at`)."""
        c = self.contacts
        lip_friction_at(v, c.pairs, c.pfr, n_pairs, out)


class StructureFriction:
    """Coulomb friction of the slipping structure-contact nodes (eq. 15), ``force`` (N, 2),
    from the constraint set's lagged normal multipliers; friction coefficient ``mu``."""

    def __init__(self, constraints, mu):
        self.cons = constraints
        self.mu = float(mu)
        self.force = np.zeros((constraints.ctype.shape[0], 2))

    @property
    def active(self) -> bool:
        return bool(self.cons.n_cand) and self.mu > 0.0

    def update(self, out=None):
        """``out`` (default ``force``) = the friction of the current contact sets (N, 2)."""
        out = self.force if out is None else out
        out[:, :] = 0.0
        c = self.cons
        if c.n_cand and self.mu > 0.0:
            cs.friction_forces(c.cand, c.n_cand, c.cstate, c.cseg, c.normals, c.slip_sign,
                               c.lam_n, self.mu, out)

    def x_component(self) -> float:
        """The x-sum of ``force`` over the contact nodes (N; the force on a spring-mounted
        structure, :func:`icelattice.contact.mount.friction_x`), 0 without friction."""
        c = self.cons
        if not c.n_cand or self.mu == 0.0:
            return 0.0
        return cmount.friction_x(c.cand, c.n_cand, c.cstate, self.force)

    def forces(self, x, v, f, ff, terms, **_):
        """``force`` (from the last :meth:`update`) added into f and ff."""
        if self.cons.n_cand and self.mu > 0.0:
            f += self.force
            ff += self.force


class AppliedForces:
    """Constant applied nodal forces ``force`` (N, 2), N; None: the scene has none."""

    def __init__(self, force, n_nodes):
        self.force = None
        if force is not None:
            self.force = np.ascontiguousarray(force, dtype=np.float64)
            if self.force.shape != (n_nodes, 2):
                raise ValueError(f"scene.applied_force_N must have shape ({n_nodes}, 2)")

    def forces(self, x, v, f, ff, terms, **_):
        if self.force is not None:
            f += self.force


class ForceField:
    """The parts summed in their order (module docstring); ``mass`` (N,) kg, the inertia
    the integrators divide by (and the matrix's M); ``friction_state`` (N, 2), the friction
    (structure and lips) of the last full evaluation."""

    def __init__(self, mass, bonds: Bonds, lips: CrackLips, friction: StructureFriction,
                 applied: AppliedForces):
        self.mass = mass
        self.bonds, self.lips, self.friction, self.applied = bonds, lips, friction, applied
        self.friction_state = np.zeros((mass.shape[0], 2))

    def forces(self, x, v, f, step=-1, t=0.0, allow_break=True, terms=None, a=None,
               lips=True, matrix=None, predictor=None, books=None):
        """f = the sum of the parts at (x, v); returns the :class:`ForceTerms`.

        ``allow_break``: the failure rule applied (and recorded); Newton iterates
        evaluate trial states without it. ``lips`` False: without the crack lips (an
        implicit step adds their linearisation itself). ``matrix``, ``predictor``, ``a``:
        the implicit integrator's coefficients (:meth:`Bonds.forces`), passed on every
        call; None: forces only. ``books``: HHT's (alpha, gamma), for the dashpot books
        (:meth:`Bonds.forces`).
        """
        terms = terms or ForceTerms()
        broken = self.bonds.forces(x, v, f, None, terms, step=step, t=t,
                                   allow_break=allow_break, matrix=matrix,
                                   predictor=predictor, a=a, books=books)
        if broken is not None:
            self.lips.register_breaks(*broken)
        ff = self.friction_state
        ff[:] = 0.0  # all friction forces at (x, v)
        if lips:
            self.lips.forces(x, v, f, ff, terms)
        self.friction.forces(x, v, f, ff, terms)
        self.applied.forces(x, v, f, ff, terms)
        return terms

    # -- what the integrators ask of it ---------------------------------------------------
    @property
    def matrix(self) -> SystemMatrix | None:
        """The system matrix of the last assembling evaluation (implicit runs)."""
        return self.bonds.matrix

    @property
    def broken_force(self):
        """(N, 2): the force the elements broken in the last evaluation exerted just before
        they broke, or None if none broke."""
        return self.bonds.f_broken if self.bonds.has_broken_force else None

    def predictor_forces(self):
        """(g, friction, applied): the n+1 side of a one-solve implicit step, the element
        force linearised at the next predictor (``Bonds.g``), the structure friction of the
        current sets and the applied forces (None without), each (N, 2), N."""
        return self.bonds.g, self.friction.force, self.applied.force
