"""Named codes shared by the solver's modules (plain ints, so numba kernels use them as
compile-time constants).

Per-node constraint type ``ctype`` (N,) int8 of a solve or an explicit update
(:func:`icelattice.linsolve.project`, :func:`icelattice.integrators.kernels.explicit_accel`):

- ``UNCONSTRAINED``: the node moves freely;
- ``NORMAL_FIXED``: the component along the unit normal ``cnorm[i]`` is prescribed to
  zero (a slipping contact node, eq. 13);
- ``FULLY_FIXED``: both components prescribed to zero (a sticking contact node, eq. 14,
  or the pushed edge, whose motion is prescribed).

Structure-contact state of a node (:mod:`icelattice.contact.structure`): ``FREE``,
``SLIP``, ``STICK``.
"""
UNCONSTRAINED = 0
NORMAL_FIXED = 1
FULLY_FIXED = 2

FREE = 0
SLIP = 1
STICK = 2
