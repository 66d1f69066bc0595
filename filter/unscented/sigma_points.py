"""Sigma-point strategies for the unscented transform (after filterpy's ``sigma_points.py``)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import linalg

Array = NDArray[np.float64]


def sqrt_psd(a: Array) -> tuple[Array, bool]:
    """A matrix square root ``S`` with ``S S^T = a``, and whether the fallback was needed.

    First choice: the lower Cholesky factor (so that sigma point ``i`` is column ``i`` of ``S``,
    the same points as filterpy's rows of the upper factor). If ``a`` is not numerically
    positive definite (round-off after many updates, or a genuinely singular covariance), the
    fallback symmetrises it, takes its eigen-decomposition and clips negative eigenvalues to zero:
    ``S = V sqrt(max(D, 0))``. Any ``S`` with ``S S^T = a`` gives valid sigma points; the fallback
    is the square root of the nearest positive semi-definite matrix in the Frobenius norm.
    """
    try:
        return linalg.cholesky(a, lower=True, check_finite=False), False
    except linalg.LinAlgError:
        sym = 0.5 * (a + a.T)
        d, v = np.linalg.eigh(sym)
        return v * np.sqrt(np.maximum(d, 0.0)), True


class MerweScaledSigmaPoints:
    """Van der Merwe's scaled sigma points: ``2 n + 1`` points, parameters ``alpha, beta, kappa``.

    ``lambda = alpha^2 (n + kappa) - n``; points ``x``, ``x +- sqrt((n + lambda) P)_i``; weights
    ``Wm_0 = lambda / (n + lambda)``, ``Wc_0 = Wm_0 + 1 - alpha^2 + beta``,
    ``Wm_i = Wc_i = 1 / (2 (n + lambda))``. In the paper (section 3) these are ``tau`` (alpha),
    ``gamma`` (beta) and ``e`` (kappa), with ``tau = 0.001, gamma = 2, e = 0``.

    With ``alpha = 1e-3`` the centre weight is about ``-1e6`` and the others about ``+1e6 / (2 n)``:
    sums of weighted points cancel to the order of ``1e6 * eps``, so the transform always works on
    deviations from the centre point, never on raw sums of the points.
    """

    def __init__(self, n: int, alpha: float, beta: float, kappa: float) -> None:
        self.n = int(n)
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)
        self.lambda_ = self.alpha**2 * (self.n + self.kappa) - self.n
        c = 0.5 / (self.n + self.lambda_)
        self.Wm = np.full(2 * self.n + 1, c)
        self.Wc = np.full(2 * self.n + 1, c)
        self.Wm[0] = self.lambda_ / (self.n + self.lambda_)
        self.Wc[0] = self.Wm[0] + (1.0 - self.alpha**2 + self.beta)
        self.sqrt_fallbacks = 0

    @property
    def num_sigmas(self) -> int:
        return 2 * self.n + 1

    def sigma_points(self, x: Array, P: Array, out: Array | None = None) -> Array:
        """Sigma points as rows of a ``(2 n + 1, n)`` array (written into ``out`` if given)."""
        s, fell_back = sqrt_psd((self.n + self.lambda_) * P)
        self.sqrt_fallbacks += int(fell_back)
        if out is None:
            out = np.empty((self.num_sigmas, self.n))
        out[0] = x
        np.add(x, s.T, out=out[1 : self.n + 1])
        np.subtract(x, s.T, out=out[self.n + 1 :])
        return out
