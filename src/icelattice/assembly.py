"""The implicit system matrix in a fixed, element-wise sparse pattern.

``A = M + a_k K + a_c C`` (eq. 19) is a symmetric 2N x 2N matrix whose
off-diagonal 2x2 block (i, j) belongs to exactly one element e = (i, j):
``A_ij = -B_e`` with ``B_e = (a_k k + a_c c) u u^T`` (plus, for Newton's
tangent, the geometric stiffness ``a_k k (1 - l0/l)(I - u u^T)``), and whose
diagonal blocks are ``m_i I + sum_e B_e``. :class:`SystemMatrix` stores
exactly that: three values (xx, xy, yy) per element and per node, in arrays
allocated once per sheet. The pattern is the element list and never changes;
a broken element's block is written as zero.

The values are written by the fused force kernel
(:func:`icelattice.forces.element_forces_assemble`); :func:`matvec` is the
product used inside CG (an edge loop reads 3 values per element, where a
block-CSR product reads 8, which measured 1.7x faster on the paper's sheet);
:meth:`SystemMatrix.to_scipy` returns the same matrix as a
``scipy.sparse.csr_matrix`` for direct solvers, checks and benchmarks.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from ._numba import FASTMATH
from .forces import element_rows, flat


@dataclass
class SystemMatrix:
    """diag : (N, 3) and off : (E, 3) float64 block values (xx, xy, yy);
    elements : (E, 2) int32, the pattern. With ``stencil`` (a
    :class:`~icelattice.stencil_matrix.StencilPattern`: the one-solve HHT on a lattice
    sheet, ``HHT.stencil``) the values live in its slots instead, and ``diag``, ``off``
    are not written; :meth:`element_blocks` gives them in either case."""

    diag: np.ndarray
    off: np.ndarray
    elements: np.ndarray
    stencil: object = None

    @classmethod
    def for_sheet(cls, n_nodes: int, elements: np.ndarray) -> "SystemMatrix":
        return cls(np.zeros((n_nodes, 3)), np.zeros((elements.shape[0], 3)),
                   np.ascontiguousarray(elements, dtype=np.int32))

    @property
    def n_nodes(self) -> int:
        return self.diag.shape[0]

    def element_blocks(self):
        """(diag (N, 3), off (E, 3)): the current values in the element order."""
        if self.stencil is not None:
            return self.stencil.element_blocks()
        return self.diag, self.off

    def to_scipy(self) -> sp.csr_matrix:
        """The current values as a ``scipy.sparse.csr_matrix`` (2N x 2N)."""
        diag, off = self.element_blocks()
        n = self.n_nodes
        ei = self.elements[:, 0].astype(np.int64)
        ej = self.elements[:, 1].astype(np.int64)
        nodes = np.arange(n, dtype=np.int64)
        rows, cols, vals = [], [], []

        def put(r_nodes, c_nodes, blocks, sign):
            for (a, b), q in (((0, 0), 0), ((0, 1), 1), ((1, 0), 1), ((1, 1), 2)):
                rows.append(2 * r_nodes + a)
                cols.append(2 * c_nodes + b)
                vals.append(sign * blocks[:, q])

        put(nodes, nodes, diag, 1.0)
        put(ei, ej, off, -1.0)
        put(ej, ei, off, -1.0)
        rows, cols, vals = map(np.concatenate, (rows, cols, vals))
        return sp.csr_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n))


@njit(inline="always")
def sub_coupling(p, q, bxx, bxy, byy, xf, yf):
    """y_i -= B x_j and y_j -= B x_i for the symmetric 2x2 block B = [[bxx, bxy], [bxy, byy]]
    that couples nodes i and j (the off-diagonal block of the pair is -B); x, y as flat
    (2N,) views, p = 2i, q = 2j their rows (uint64, :func:`icelattice.forces.element_rows`:
    the element passes of :mod:`icelattice.forces` say why)."""
    one = np.uint64(1)
    xi0 = xf[p]
    xi1 = xf[p + one]
    xj0 = xf[q]
    xj1 = xf[q + one]
    yf[p] -= bxx * xj0 + bxy * xj1
    yf[p + one] -= bxy * xj0 + byy * xj1
    yf[q] -= bxx * xi0 + bxy * xi1
    yf[q + one] -= bxy * xi0 + byy * xi1


@njit(inline="always")
def _sub_element_couplings(off, elements, x, y):
    """:func:`sub_coupling` of every element in element order; x, y (N, 2)."""
    xf = flat(x)
    yf = flat(y)
    of = flat(off)
    for e in range(elements.shape[0]):
        i, j, p, q = element_rows(elements, e)
        r = 3 * e
        sub_coupling(p, q, of[r], of[r + 1], of[r + 2], xf, yf)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def sub_couplings(off, elements, x, y):
    """The element part of :func:`matvec`: ``y_i -= B_e x_j``, ``y_j -= B_e x_i`` for every
    element e = (i, j) in element order (for callers that fuse the node part with other
    node-wise work)."""
    _sub_element_couplings(off, elements, x, y)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def matvec(diag, off, elements, x, y):
    """y = A x; x, y : (N, 2)."""
    for i in range(x.shape[0]):
        y[i, 0] = diag[i, 0] * x[i, 0] + diag[i, 1] * x[i, 1]
        y[i, 1] = diag[i, 1] * x[i, 0] + diag[i, 2] * x[i, 1]
    _sub_element_couplings(off, elements, x, y)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def matvec_update(diag, off, elements, z, beta, p, y):
    """CG's direction update fused with the product: ``p = z + beta p``, then ``y = A p``;
    z, p, y : (N, 2). Row by row the operations of the update loop and of :func:`matvec`
    (the node pass takes the new p_i; the element pass is matvec's), so the same bits."""
    for i in range(p.shape[0]):
        p0 = z[i, 0] + beta * p[i, 0]
        p1 = z[i, 1] + beta * p[i, 1]
        p[i, 0] = p0
        p[i, 1] = p1
        y[i, 0] = diag[i, 0] * p0 + diag[i, 1] * p1
        y[i, 1] = diag[i, 1] * p0 + diag[i, 2] * p1
    _sub_element_couplings(off, elements, p, y)
