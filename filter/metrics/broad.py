"""The BROAD benchmark's error metrics (Laidig et al. 2021; its ``example_code/broad_utils.py``).

With ``q_imu`` the estimate and ``q_ref`` the truth, both sensor-to-reference unit quaternions
(scalar first, Hamilton), the error expressed in the reference frame is
``q_e = q_imu ⊗ conj(q_ref)``, and, per sample:

- total error ``2 acos(|w_e|)``;
- heading error ``2 atan(|z_e / w_e|)`` (the rotation about the reference's vertical);
- inclination error ``2 acos(sqrt(w_e^2 + z_e^2))`` (what is left: independent of heading).

Each is reported as an RMSE in degrees over the movement samples, NaN samples (truth lost by the
cameras) skipped, as the benchmark's ``rmse`` (``nanmean``) does. The vertical axis is the
reference's z, up (ENU) or down (NED): ``|z_e|`` and ``w_e`` are the same in both, because ENU to
NED is a fixed rotation applied to both quaternions (``Q ⊗ q_e ⊗ conj(Q)``, which negates ``z_e``),
so the scores of the project's NED quaternions equal those of the benchmark's ENU ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rssbench.filter.geometry.attitude import quat_conjugate, quat_multiply, quat_normalize

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BroadScores:
    """RMSE in degrees over the scored samples; ``n`` samples scored (finite truth and estimate)."""

    total_rmse_deg: float
    heading_rmse_deg: float
    inclination_rmse_deg: float
    n: int


def error_quaternion(q_imu: ArrayLike, q_ref: ArrayLike) -> Array:
    """``q_imu ⊗ conj(q_ref)``, both normalised first, the result normalised: ``(N, 4)`` (the
    sign canonical: every metric below is the same for ``q`` and ``-q``)."""
    return quat_normalize(quat_multiply(quat_normalize(q_imu), quat_conjugate(quat_normalize(q_ref))))


def broad_errors(q_imu: ArrayLike, q_ref: ArrayLike) -> dict[str, Array]:
    """Per-sample total, heading and inclination errors in radians (NaN where either is NaN)."""
    e = error_quaternion(q_imu, q_ref)
    w, z = e[..., 0], e[..., 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        heading = 2.0 * np.arctan(np.abs(z / w))
    return {
        "total": 2.0 * np.arccos(np.clip(np.abs(w), 0.0, 1.0)),
        "heading": heading,
        "inclination": 2.0 * np.arccos(np.clip(np.sqrt(w * w + z * z), 0.0, 1.0)),
    }


def broad_scores(q_imu: ArrayLike, q_ref: ArrayLike, movement: ArrayLike) -> BroadScores:
    """The benchmark's three RMSEs (degrees) over ``movement`` (bool or 0/1), NaN samples skipped."""
    err = broad_errors(q_imu, q_ref)
    sel = np.asarray(movement).reshape(-1).astype(bool)
    ok = sel & np.isfinite(err["total"])

    def rmse(x: Array) -> float:
        v = x[ok]
        return float(np.rad2deg(np.sqrt(np.mean(v * v)))) if v.size else float("nan")

    return BroadScores(rmse(err["total"]), rmse(err["heading"]), rmse(err["inclination"]), int(ok.sum()))
