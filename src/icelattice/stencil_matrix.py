"""The one-solve HHT matrix on the triangular lattice's stencil: its slots and its assembly.

On the triangular lattice every element (i, j), i < j, has one of three offsets
d = j - i (1, nx - 1 and nx for rows of nx nodes; :mod:`icelattice.element_slots`). Here
the off-diagonal block ``B_e`` of element (i, i + d_t) (``A_ij = -B_e``,
:mod:`icelattice.assembly`) is kept at slot (t, i) of three arrays by direction, one per
component (xx, xy, yy), zero where there is no intact element, and the diagonal blocks in
components too. Node n sits at ``pad + n`` (``pad`` = the largest offset, so that
``n - d`` and ``n + d`` stay inside; the padding is zero and never written). Then

    A_nn = m_n I + sum_t (B_t[n] + B_t[n - d_t])
    (A x)_n = A_nn x_n - sum_t (B_t[n] x_{n + d_t} + B_t[n - d_t] x_{n - d_t})

are loops over the nodes with unit-stride loads only, which LLVM vectorises, where the
element order gathers and scatters one element at a time (:func:`icelattice.assembly.matvec`,
and the assembly's sums of the diagonal blocks, six read-modify-writes an element).
:mod:`icelattice.stencil_pcg` solves over these arrays.

The exact evaluation that assembles the matrix runs over the same slots
(:func:`icelattice.stencil_assembly.assemble_slots`) and sums the diagonal blocks from
them (:func:`stencil_diag`); :func:`reassemble_local_slots` is
:func:`icelattice.forces.reassemble_local` writing into the slots (the same pass,
:func:`icelattice.forces.reassemble_pass`), with the diagonal blocks redone at the nodes it
reached by :func:`stencil_diag`'s expression.

:class:`StencilPattern` holds the slot map and the arrays of one sheet (None for a sheet
whose elements take more than three offsets: hand-made test sheets keep the element
order). The one-solve HHT on a rigid structure uses it (``HHT.stencil``); Newton's
tangent and the spring mount's bordered system keep the element order.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ._numba import FASTMATH
from .element_slots import lattice_directions, sync_weights
from .forces import reassemble_pass

#: The offsets a stencil sheet may have (the triangular lattice's three).
N_DIRECTIONS = 3
#: The rows of the (4, 3, Np) node array: the diagonal blocks, the same with the crack-lip
#: pairs' share (the solve's), the preconditioner's blocks, the projectors.
DIAG, DIAG_W, DINV, PROJ = range(4)
#: The rows of the (11, 3, N) slot array ``sf``: the elements' stiffness (N/m), dashpot
#: (N s/m), rest length (m), breaking elongation (m; 0, 0, 1, +inf in an empty slot), weight
#: (1.0 intact, 0.0 broken or empty); the last assembly's direction (ux, uy) and length (m);
#: the dashpot books' start state (length, elongation rate, alpha-shifted elongation rate;
#: ``Bonds.bstart``).
(S_K, S_C, S_L0, S_LIM, S_W, S_UX, S_UY, S_L, S_BL, S_BDV, S_BDT) = range(11)
N_SLOT_ROWS = 11
#: Slots a chunk of the slot pass covers (:mod:`icelattice.stencil_assembly`: its loops run
#: over a chunk, whose elongations, rates and kept weights stay in a scratch of this size).
CHUNK = 256


@dataclass
class StencilPattern:
    """The slot map of a lattice sheet and the stencil's arrays.

    dirs : (3,) int64, the element offsets d_t (a sheet with fewer has zero directions of
    offset 1 added); sbase : (E,) int64, the flat index in ``blk`` of element e's xx value
    (``3 t Np + pad + i`` for element (i, i + d_t); xy and yy follow at + Np, + 2 Np);
    pad : the largest offset; blk : (3, 3, Np) the blocks by direction and component (xx,
    xy, yy; kg); nod : (4, 3, Np) by node the rows :data:`DIAG`, :data:`DIAG_W`,
    :data:`DINV`, :data:`PROJ` (xx, xy, yy); vec : (6, 2, Np) the solve's vectors x, b,
    r, z, p, q in components. Np = N + 2 pad. The element pass over the slots
    (:mod:`icelattice.stencil_assembly`): element : (3, N) int64, the element in slot
    (t, i) or -1; slot_of : (E,) int64, element e's flat index ``t N + i`` there; sf :
    (11, 3, N) float64, the rows ``S_*``; scr : (7, max(N, CHUNK)) the pass's scratch (the
    forces and g kept for the far nodes, rows 0-3; a chunk's elongations, rates and kept
    weights, rows 4-6).
    """

    dirs: np.ndarray
    sbase: np.ndarray
    pad: int
    blk: np.ndarray
    nod: np.ndarray
    vec: np.ndarray
    element: np.ndarray
    slot_of: np.ndarray
    sf: np.ndarray
    scr: np.ndarray

    @classmethod
    def for_sheet(cls, n_nodes, elements, k, c, l0, dl_lim):
        """The pattern of a sheet's elements ((E, 2), i < j) with their (E,) properties
        (N/m, N s/m, m, m), or None when they take more than :data:`N_DIRECTIONS` offsets or
        two share a slot."""
        found = lattice_directions(n_nodes, elements, N_DIRECTIONS)
        if found is None:
            return None
        el, dirs, t_of = found
        dirs = np.concatenate([dirs, np.ones(N_DIRECTIONS - dirs.size, dtype=np.int64)])
        pad = int(dirs.max())
        n_p = n_nodes + 2 * pad
        sbase = (3 * t_of * n_p + pad + el[:, 0]).astype(np.int64)
        slot_of = (t_of * n_nodes + el[:, 0]).astype(np.int64)
        element = np.full(N_DIRECTIONS * n_nodes, -1, dtype=np.int64)
        element[slot_of] = np.arange(el.shape[0])
        sf = np.zeros((N_SLOT_ROWS, N_DIRECTIONS * n_nodes))
        sf[S_L0] = 1.0
        sf[S_LIM] = np.inf
        for row, values in ((S_K, k), (S_C, c), (S_L0, l0), (S_LIM, dl_lim), (S_BL, l0)):
            sf[row, slot_of] = values
        return cls(dirs.astype(np.int64), sbase, pad, np.zeros((N_DIRECTIONS, 3, n_p)),
                   np.zeros((4, 3, n_p)), np.zeros((6, 2, n_p)),
                   element.reshape(N_DIRECTIONS, n_nodes), slot_of,
                   sf.reshape(N_SLOT_ROWS, N_DIRECTIONS, n_nodes),
                   np.zeros((7, max(n_nodes, CHUNK))))

    @property
    def n_nodes(self) -> int:
        return self.nod.shape[2] - 2 * self.pad

    def args(self):
        """``(dirs, sbase, pad, blk, nod, vec)``, as the kernels take them."""
        return self.dirs, self.sbase, self.pad, self.blk, self.nod, self.vec

    def slot_args(self):
        """``(element, slot_of, sf, scr)``, as the slot pass takes them."""
        return self.element, self.slot_of, self.sf, self.scr

    def sync_weights(self, alive):
        """The slots' weights (``sf[S_W]``) from ``alive`` (E,) uint8
        (:func:`icelattice.element_slots.sync_weights`)."""
        sync_weights(alive, self.element, self.sf[S_W])

    def element_values(self, row):
        """Slot row ``row`` (``S_*``) in the element order, (E,) (a copy)."""
        return self.sf[row].reshape(-1)[self.slot_of]

    def element_blocks(self):
        """(diag (N, 3), off (E, 3)): the current values in the element order of
        :class:`~icelattice.assembly.SystemMatrix` (copies)."""
        n_p = self.blk.shape[2]
        bf = self.blk.reshape(-1)
        off = np.stack([bf[self.sbase + q * n_p] for q in range(3)], axis=1)
        diag = self.nod[DIAG, :, self.pad:self.pad + self.n_nodes].T.copy()
        return diag, off


_NO_DIAG = np.zeros((0, 3))  # the element-order diagonal, not written on the stencil


def no_pattern():
    """Empty stand-ins for :meth:`StencilPattern.args` and :meth:`StencilPattern.slot_args`
    (a compiled loop's arguments when the sheet has no stencil)."""
    return (np.ones(N_DIRECTIONS, dtype=np.int64), np.zeros(0, dtype=np.int64), 1,
            np.zeros((N_DIRECTIONS, 3, 0)), np.zeros((4, 3, 0)), np.zeros((6, 2, 0)),
            np.zeros((N_DIRECTIONS, 0), dtype=np.int64), np.zeros(0, dtype=np.int64),
            np.zeros((N_SLOT_ROWS, N_DIRECTIONS, 0)), np.zeros((7, 0)))


@njit(inline="always")
def _node_diag(n, m, ua, ub, uc, blk):
    """A_nn = m I + sum_t (B_t[n] + B_t[n - d_t]) as (xx, xy, yy); n, the offsets unsigned."""
    a0, a1, a2 = blk[0, 0], blk[0, 1], blk[0, 2]
    b0, b1, b2 = blk[1, 0], blk[1, 1], blk[1, 2]
    c0, c1, c2 = blk[2, 0], blk[2, 1], blk[2, 2]
    la = n - ua
    lb = n - ub
    lc = n - uc
    s0 = m + ((a0[n] + a0[la]) + (b0[n] + b0[lb]) + (c0[n] + c0[lc]))
    s1 = (a1[n] + a1[la]) + (b1[n] + b1[lb]) + (c1[n] + c1[lc])
    s2 = m + ((a2[n] + a2[la]) + (b2[n] + b2[lb]) + (c2[n] + c2[lc]))
    return s0, s1, s2


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, error_model="numpy")
def stencil_diag(mass, dirs, pad, blk, nod):
    """``nod[DIAG]`` = every node's diagonal block from ``mass`` (N,) kg and the slots."""
    ua = np.uint64(dirs[0])
    ub = np.uint64(dirs[1])
    uc = np.uint64(dirs[2])
    d0, d1, d2 = nod[DIAG, 0], nod[DIAG, 1], nod[DIAG, 2]
    up = np.uint64(pad)
    for i in range(np.uint64(mass.shape[0])):
        n = i + up
        s0, s1, s2 = _node_diag(n, mass[i], ua, ub, uc, blk)
        d0[n] = s0
        d1[n] = s1
        d2[n] = s2


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def reassemble_local_slots(changed, n_changed, ne_ptr, ne_idx, x, v, elements, k, c, l0,
                           alive, u, length, dirs, sbase, pad, blk, nod, mass, a_k, a_c,
                           geometric, a, c_x, c_v, g, mark, rbuf):
    """:func:`icelattice.forces.reassemble_local` on the stencil (``dirs ... nod`` in place
    of ``diag, off``): the blocks of the elements touching ``changed[:n_changed]`` redone
    in their slots, and the diagonal blocks of their nodes by :func:`stencil_diag`'s
    expression; ``u`` and ``length`` of the elements around them must be current (the
    compiled loop fills them from the slots first,
    :func:`~icelattice.stencil_assembly.gather_geometry`). The scalar geometry here and the
    slot pass's vectorised one differ by a few ulps (FMA contraction), so the redo is a
    full pass at the new state to that. Returns the number of nodes redone."""
    nr = reassemble_pass(changed, n_changed, ne_ptr, ne_idx, x, v, elements, k, c, l0,
                         alive, u, length, _NO_DIAG, blk, sbase, np.uint64(blk.shape[2]), True,
                         mass, a_k, a_c, geometric, a, c_x, c_v, g, mark, rbuf)
    ua = np.uint64(dirs[0])
    ub = np.uint64(dirs[1])
    uc = np.uint64(dirs[2])
    d0, d1, d2 = nod[DIAG, 0], nod[DIAG, 1], nod[DIAG, 2]
    for r in range(nr):
        i = rbuf[r]
        n = np.uint64(i + pad)
        s0, s1, s2 = _node_diag(n, mass[i], ua, ub, uc, blk)
        d0[n] = s0
        d1[n] = s1
        d2[n] = s2
    return nr
