"""linsolve.project (the constraint projection of CG, written out over the rows) against
its one-row form project_row and against the projector's definition."""
import numpy as np
from numba import njit

from icelattice._numba import FASTMATH
from icelattice.constants import FULLY_FIXED, NORMAL_FIXED, UNCONSTRAINED
from icelattice.linsolve import project, project_row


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
