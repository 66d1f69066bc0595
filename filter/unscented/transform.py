"""The unscented transform, one pure function (after filterpy's ``unscented_transform.py``)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def unscented_transform(
    sigmas: Array,
    Wm: Array,
    Wc: Array,
    noise_cov: Array | None = None,
    mean_fn: Callable[[Array, Array], Array] | None = None,
    residual_fn: Callable[[Array, Array], Array] | None = None,
) -> tuple[Array, Array]:
    """Weighted mean and covariance of transformed sigma points ``(2 n + 1, m)``.

    ``mean = sum_i Wm_i Y_i`` (or ``mean_fn(sigmas, Wm)`` on a manifold),
    ``cov = sum_i Wc_i r_i r_i^T + noise_cov`` with ``r_i = residual_fn(Y_i, mean)``
    (plain subtraction by default). The covariance is returned exactly symmetric.
    """
    if mean_fn is None:
        # sum_i Wm_i Y_i written as Y_0 + sum_{i>0} Wm_i (Y_i - Y_0) (the weights sum to one): with
        # alpha = 1e-3 this avoids adding terms of 1e6 |Y| that cancel to a result of order |Y|.
        mean = sigmas[0] + Wm[1:] @ (sigmas[1:] - sigmas[0])
    else:
        mean = mean_fn(sigmas, Wm)
    r = sigmas - mean if residual_fn is None else residual_fn(sigmas, mean)
    cov = r.T @ (Wc[:, None] * r)
    if noise_cov is not None:
        cov += noise_cov
    cov = 0.5 * (cov + cov.T)
    return mean, cov


def cross_covariance(
    sigmas_x: Array,
    x: Array,
    sigmas_z: Array,
    z: Array,
    Wc: Array,
    residual_x: Callable[[Array, Array], Array] | None = None,
    residual_z: Callable[[Array, Array], Array] | None = None,
) -> Array:
    """``sum_i Wc_i (X_i - x)(Z_i - z)^T``."""
    dx = sigmas_x - x if residual_x is None else residual_x(sigmas_x, x)
    dz = sigmas_z - z if residual_z is None else residual_z(sigmas_z, z)
    return dx.T @ (Wc[:, None] * dz)
