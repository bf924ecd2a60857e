"""icelattice: breakable 2D lattice model of ice-structure interaction.

Implements Dorival, Metrikine & Simone (OMAE 2008): a triangular lattice of
lumped masses joined by breakable axial spring-dashpots, frictional contact
with a rigid structure and between crack lips, HHT-alpha implicit and
central-difference explicit time stepping. SI units throughout.
"""
from importlib.metadata import PackageNotFoundError, version as _version

from . import _cache_location

# before any kernel module imports numba: the cache folder of these kernel sources
_cache_location.configure()

try:
    __version__ = _version("icelattice")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"
