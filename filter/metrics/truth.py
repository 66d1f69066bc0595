"""Error metrics of an attitude stream against the truth (angles wrapped, after a settle time)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rssbench.filter.geometry.attitude import wrap_pi
from rssbench.filter.interface.base import AttitudeStream
from rssbench.sim.stream import Quality, Truth

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AngleErrors:
    """Statistics of one angle's error, in degrees; ``n`` samples counted."""

    rms_deg: float
    p95_deg: float
    max_deg: float
    bias_deg: float
    n: int


def angle_errors(est_rad: Array, true_rad: Array) -> AngleErrors:
    """RMS, 95th percentile of ``|e|``, max ``|e|`` and mean of ``e = wrap(est - true)``; NaNs skipped."""
    e = np.rad2deg(wrap_pi(np.asarray(est_rad) - np.asarray(true_rad)))
    e = e[np.isfinite(e)]
    if e.size == 0:
        return AngleErrors(np.nan, np.nan, np.nan, np.nan, 0)
    a = np.abs(e)
    return AngleErrors(
        float(np.sqrt(np.mean(e * e))),
        float(np.percentile(a, 95)),
        float(a.max()),
        float(e.mean()),
        int(e.size),
    )


def attitude_errors(
    est: AttitudeStream, truth: Truth, t_s: Array, settle_s: float, declination_rad: float | None = None
) -> dict[str, AngleErrors]:
    """Errors of inclination, azimuth and toolface after ``settle_s``.

    The truth azimuth is geographic; when the estimate's azimuth is magnetic
    (``est.meta['north'] == 'magnetic'``) the truth is moved to magnetic north with
    ``declination_rad`` first (without a declination the two norths are taken as equal).
    Where a sample is flagged ``NEAR_VERTICAL`` the reported toolface is the magnetic toolface,
    so it is compared with ``A + T``. Where it is flagged ``NO_MAGNETOMETER`` its azimuth is a
    placeholder (unknown, sigma pi): it is not counted (no magnetometer at all: NaN azimuth errors).
    """
    keep = t_s >= t_s[0] + settle_s
    true_azi = truth.azi_rad
    if est.meta.get("north") == "magnetic" and declination_rad is not None:
        true_azi = true_azi - declination_rad
    near_vertical = (est.quality & Quality.NEAR_VERTICAL) != 0
    true_tf = np.where(near_vertical, true_azi + truth.tf_rad, truth.tf_rad)
    azi_known = keep & ((est.quality & Quality.NO_MAGNETOMETER) == 0)
    return {
        "inc": angle_errors(est.inc_rad[keep], truth.inc_rad[keep]),
        "azi": angle_errors(est.azi_rad[azi_known], true_azi[azi_known]),
        "tf": angle_errors(est.tf_rad[keep], true_tf[keep]),
    }


def sigma_coverage(
    est: AttitudeStream,
    truth: Truth,
    t_s: Array,
    settle_s: float,
    k: float = 2.0,
    where: NDArray[np.bool_] | None = None,
) -> float:
    """The fraction of samples whose inclination error is within ``k`` reported sigmas.

    Parameters
    ----------
    est : the filter's output (``inc_rad`` and its 1-sigma ``inc_sigma_rad``).
    truth : the truth (``inc_rad``).
    t_s : sample times, seconds.
    settle_s : samples before ``t_s[0] + settle_s`` are not counted.
    k : the multiple of the sigma (2: the two-sided 95.45 % of a Gaussian error).
    where : optional mask of the samples to count (BROAD's movement phases); ANDed with the
        settle time.

    Returns
    -------
    The fraction (0 to 1) of the counted samples with ``|wrap(inc_est - inc_true)| <= k sigma``;
    samples whose error or sigma is not finite (truth lost, a filter without an error model) are
    skipped; NaN when no sample is left.
    """
    keep = np.asarray(t_s) >= t_s[0] + settle_s
    if where is not None:
        keep &= np.asarray(where, dtype=bool)
    err = np.abs(wrap_pi(np.asarray(est.inc_rad) - np.asarray(truth.inc_rad)))
    sigma = np.asarray(est.inc_sigma_rad)
    keep &= np.isfinite(err) & np.isfinite(sigma)
    if not keep.any():
        return float("nan")
    return float(np.mean(err[keep] <= k * sigma[keep]))


def normalised_error_rms(
    est: AttitudeStream,
    truth: Truth,
    t_s: Array,
    settle_s: float,
    where: NDArray[np.bool_] | None = None,
) -> float:
    """``sqrt(mean((e_i / sigma_i)^2))``: the inclination errors in units of their reported
    sigma, RMS over the same samples as :func:`sigma_coverage` (1: the sigma is honest on average;
    2: the errors are twice what the filter says; 0.5: it is twice too cautious). Unlike a
    coverage, it says by how much and which way, also where the errors of a short run are
    strongly correlated. NaN when no sample is left."""
    keep = np.asarray(t_s) >= t_s[0] + settle_s
    if where is not None:
        keep &= np.asarray(where, dtype=bool)
    err = wrap_pi(np.asarray(est.inc_rad) - np.asarray(truth.inc_rad))
    sigma = np.asarray(est.inc_sigma_rad)
    keep &= np.isfinite(err) & np.isfinite(sigma) & (sigma > 0.0)
    if not keep.any():
        return float("nan")
    return float(np.sqrt(np.mean((err[keep] / sigma[keep]) ** 2)))


def find_step(true_rad: Array, min_step_rad: float = float(np.deg2rad(0.2))) -> int | None:
    """Index of the first sample where the truth jumps by at least ``min_step_rad``, or None."""
    jumps = np.flatnonzero(np.abs(np.diff(np.asarray(true_rad))) >= min_step_rad)
    return int(jumps[0]) + 1 if jumps.size else None


def step_lag_s(t_s: Array, est_rad: Array, true_rad: Array, window_s: float = 20.0) -> float:
    """Lag of an estimate behind a step in the truth: the delay ``tau`` of the delayed step that
    fits the estimate best (least squares over ``window_s`` either side of the step).

    A filter that follows at once gives ~0 however noisy it is; a first-order lag with time
    constant ``T`` gives ``T ln 2`` (its 50% crossing). NaN when the truth has no step.
    """
    k = find_step(true_rad)
    if k is None:
        return float("nan")
    t_step = t_s[k]
    sel = (t_s >= t_step - window_s) & (t_s < t_step + window_s) & np.isfinite(est_rad)
    t, e = t_s[sel], np.asarray(est_rad)[sel]
    before, after = float(true_rad[k - 1]), float(true_rad[k])
    # SSE of the model "before until t_step + tau, after from then on", for every split index j.
    lo = np.concatenate([[0.0], np.cumsum((e - before) ** 2)])
    hi = np.concatenate([np.cumsum(((e - after) ** 2)[::-1])[::-1], [0.0]])
    first = int(np.searchsorted(t, t_step))
    j = first + int(np.argmin((lo + hi)[first : e.size + 1]))
    return float(t[j] - t_step) if j < t.size else float(t[-1] - t_step)
