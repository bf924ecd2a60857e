"""linsolve.project (the constraint projection of CG, written out over the rows) against
its one-row form project_row and against the projector's definition; CG's fused passes
(linsolve.project_dot, assembly.matvec_update) against the separate passes they replace,
bit for bit, and the product against the scipy matrix."""
import numpy as np
from numba import njit

from icelattice._numba import FASTMATH
from icelattice.constants import FULLY_FIXED, NORMAL_FIXED, UNCONSTRAINED
from icelattice.assembly import SystemMatrix, matvec, matvec_update
from icelattice.linsolve import project, project_dot, project_row


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)  # as linsolve compiles project
def _project_by_rows(y, ctype, cnorm):
    for i in range(y.shape[0]):
        project_row(y, i, ctype, cnorm)


def _case(n=500, seed=3):
    rng = np.random.default_rng(seed)
    ctype = rng.choice(np.array([UNCONSTRAINED, NORMAL_FIXED, FULLY_FIXED], np.int8), n)
    ang = rng.uniform(0.0, 2.0 * np.pi, n)
    cnorm = np.column_stack([np.cos(ang), np.sin(ang)])
    return rng.standard_normal((n, 2)), ctype, cnorm


def test_project_equals_project_row_bit_for_bit():
    y, ctype, cnorm = _case()
    a, b = y.copy(), y.copy()
    project(a, ctype, cnorm)
    _project_by_rows(b, ctype, cnorm)
    assert np.array_equal(a, b)


def test_project_is_the_projector():
    y, ctype, cnorm = _case()
    out = y.copy()
    project(out, ctype, cnorm)
    free = ctype == UNCONSTRAINED
    assert np.array_equal(out[free], y[free])  # untouched, exactly
    assert np.all(out[ctype == FULLY_FIXED] == 0.0)
    nf = ctype == NORMAL_FIXED
    # (I - n n^T) y: the normal component is the round-off of one dot product and one
    # subtraction of O(|y|) terms, a few ulp of |y| (|y| ~ 1 here): 8 eps bounds it
    dn = np.einsum("ij,ij->i", out[nf], cnorm[nf])
    assert np.max(np.abs(dn) / np.hypot(*y[nf].T)) < 8 * np.finfo(float).eps
    t = np.column_stack([-cnorm[nf, 1], cnorm[nf, 0]])
    np.testing.assert_allclose(np.einsum("ij,ij->i", out[nf], t),
                               np.einsum("ij,ij->i", y[nf], t), rtol=0, atol=8e-16 * 4)
    again = out.copy()
    project(again, ctype, cnorm)  # idempotent up to the same round-off
    np.testing.assert_allclose(again, out, rtol=0, atol=8 * np.finfo(float).eps * 4)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _dot(p, q):
    """p . q over the rows in order, as pcg_pairs summed it before project_dot."""
    s = 0.0
    for i in range(p.shape[0]):
        s += p[i, 0] * q[i, 0] + p[i, 1] * q[i, 1]
    return s


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _update(z, beta, p):
    """p = z + beta p, as pcg_pairs updated it before matvec_update."""
    for i in range(p.shape[0]):
        p[i, 0] = z[i, 0] + beta * p[i, 0]
        p[i, 1] = z[i, 1] + beta * p[i, 1]


def test_project_dot_is_project_then_dot():
    q, ctype, cnorm = _case()
    p = np.random.default_rng(4).standard_normal(q.shape)
    a, b = q.copy(), q.copy()
    pq = project_dot(a, p, ctype, cnorm)
    project(b, ctype, cnorm)
    assert np.array_equal(a, b) and pq == _dot(p, b)


def test_matvec_update_is_update_then_matvec():
    rng = np.random.default_rng(5)
    n, e = 60, 150
    el = np.sort(rng.choice(n, (3 * e, 2)), axis=1)
    el = np.unique(el[el[:, 0] != el[:, 1]], axis=0)[:e].astype(np.int32)
    mat = SystemMatrix.for_sheet(n, el)
    mat.off[:] = rng.uniform(0.0, 1.0, mat.off.shape)
    mat.diag[:] = rng.uniform(5.0, 6.0, mat.diag.shape)
    z, p0 = rng.standard_normal((n, 2)), rng.standard_normal((n, 2))
    beta = 0.37
    p1, y1 = p0.copy(), np.zeros((n, 2))
    matvec_update(mat.diag, mat.off, mat.elements, z, beta, p1, y1)
    p2, y2 = p0.copy(), np.zeros((n, 2))
    _update(z, beta, p2)
    matvec(mat.diag, mat.off, mat.elements, p2, y2)
    assert np.array_equal(p1, p2) and np.array_equal(y1, y2)
    # and it is A p: a row sums ~8 terms, |y| <~ 10 here; 1e-13 is ~50 ulp of 10
    np.testing.assert_allclose(y1.ravel(), mat.to_scipy() @ p1.ravel(), rtol=0, atol=1e-13)
