"""Gaussian-process emulators (scikit-learn) of design-point outputs, with leave-one-out checks.

An :class:`Emulator` is a ``GaussianProcessRegressor`` on inputs scaled to the unit cube with
a constant x anisotropic RBF kernel plus a white-noise term, the outputs standardised. Each
training value may carry its own noise variance (``noise_var``: e.g. the variance of a mean
over a few sheets, ``s^2 / n``), added to the kernel's diagonal (``alpha``). ``predict`` gives
the emulator's mean and variance ``V_emulator(x)`` in the output's units (the white-noise term
is not part of ``V_emulator``: it is the training values' own scatter).

:meth:`Emulator.loo` refits without each point in turn (hyperparameters kept) and returns the
standardised errors ``(y_i - m_-i(x_i)) / sqrt(v_-i(x_i) + noise_i)``: a calibrated emulator has
them roughly standard normal, mostly within +-3.
"""
from __future__ import annotations

import warnings

import numpy as np


def _gp(n_dims: int, alpha, seed: int, kernel=None, optimise: bool = True):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    if kernel is None:
        kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.full(n_dims, 0.5), (1e-2, 1e2))
                  + WhiteKernel(1e-2, (1e-8, 1.0)))
    return GaussianProcessRegressor(kernel=kernel, alpha=alpha, normalize_y=False,
                                    n_restarts_optimizer=3 if optimise else 0,
                                    optimizer="fmin_l_bfgs_b" if optimise else None,
                                    random_state=int(seed))


class Emulator:
    """GP emulator of one output over inputs in ``bounds`` (shape (d, 2))."""

    def __init__(self, bounds, *, seed: int = 0):
        self.bounds = np.asarray(bounds, dtype=float).reshape(-1, 2)
        self.seed = int(seed)
        self.gp = None

    def _unit(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        return (X - lo) / (hi - lo)

    def fit(self, X, y, noise_var=None) -> "Emulator":
        """Fit on ``X`` (n, d) and ``y`` (n,) with optional per-point noise variances (n,)."""
        y = np.asarray(y, dtype=float)
        if y.size < 3:
            raise ValueError(f"an emulator needs at least 3 design points, got {y.size}")
        self.X, self.y = self._unit(X), y
        self.mean_, self.scale_ = float(y.mean()), float(y.std()) or 1.0
        nv = np.zeros_like(y) if noise_var is None else np.nan_to_num(np.asarray(noise_var, float))
        self.noise_var = nv
        self.alpha_ = nv / self.scale_ ** 2 + 1e-10
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.gp = _gp(self.X.shape[1], self.alpha_, self.seed).fit(self.X, self._std(y))
        return self

    def _std(self, y):
        return (np.asarray(y, dtype=float) - self.mean_) / self.scale_

    def _white(self) -> float:
        k = self.gp.kernel_
        return float(getattr(k, "k2", None).noise_level) if hasattr(k, "k2") else 0.0

    def predict(self, X) -> tuple[np.ndarray, np.ndarray]:
        """Emulator mean and variance (``V_emulator``, without the white-noise term) at ``X``."""
        m, sd = self.gp.predict(self._unit(X), return_std=True)
        var = np.maximum(sd ** 2 - self._white(), 0.0)
        return m * self.scale_ + self.mean_, var * self.scale_ ** 2

    def loo(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Leave-one-out (mean, variance, standardised error) at each training point."""
        n = self.y.size
        mean, var, err = np.empty(n), np.empty(n), np.empty(n)
        ys = self._std(self.y)
        for i in range(n):
            keep = np.arange(n) != i
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                gp = _gp(self.X.shape[1], self.alpha_[keep], self.seed, kernel=self.gp.kernel_,
                         optimise=False).fit(self.X[keep], ys[keep])
            m, sd = gp.predict(self.X[i:i + 1], return_std=True)
            # the left-out value scatters by its own noise (alpha) and the white term (in sd^2)
            v = sd[0] ** 2 + self.alpha_[i]
            mean[i], var[i] = m[0] * self.scale_ + self.mean_, v * self.scale_ ** 2
            err[i] = (ys[i] - m[0]) / np.sqrt(v)
        return mean, var, err
