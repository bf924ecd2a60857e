"""Shared numba settings.

``FASTMATH`` lets LLVM reassociate and contract (FMA) floating-point
operations in the hot loops, but keeps IEEE NaN/inf semantics (no ``nnan`` /
``ninf``), so divergence detection still sees NaN. Results are deterministic
for a given build.
"""
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
