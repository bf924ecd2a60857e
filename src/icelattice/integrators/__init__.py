"""Time integrators: HHT-alpha (paper section 3.2) and explicit central differences.

Each integrator is an init/step pair over a :class:`~icelattice.model.Model`
(the scene compiled into arrays) and a :class:`~icelattice.model.State`.
"""
