"""Error metrics against closed-form answers."""

import numpy as np
import pytest

from rssbench.filter.interface.base import AttitudeStream
from rssbench.filter.metrics.truth import (
    angle_errors,
    find_step,
    normalised_error_rms,
    sigma_coverage,
    step_lag_s,
)
from rssbench.sim.stream import Truth


def test_step_lag_of_a_first_order_response_is_its_half_time():
    """y = 1 - exp(-(t - t0) / T) crosses 50% at T ln 2: the best-fitting delayed step."""
    t = np.arange(0.0, 60.0, 0.01)
    truth = np.where(t >= 30.0, np.deg2rad(1.0), 0.0)
    for tau in (0.5, 2.0):
        est = np.where(t >= 30.0, np.deg2rad(1.0) * (1.0 - np.exp(-(t - 30.0) / tau)), 0.0)
        assert step_lag_s(t, est, truth) == pytest.approx(tau * np.log(2.0), abs=0.02)


def test_step_lag_of_a_noisy_instant_follower_is_zero_and_nan_without_a_step():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 60.0, 0.01)
    truth = np.where(t >= 30.0, np.deg2rad(1.0), 0.0)
    est = truth + np.deg2rad(0.3) * rng.standard_normal(t.size)
    assert abs(step_lag_s(t, est, truth)) < 0.05
    delayed = np.where(t >= 31.5, np.deg2rad(1.0), 0.0) + np.deg2rad(0.3) * rng.standard_normal(t.size)
    assert step_lag_s(t, delayed, truth) == pytest.approx(1.5, abs=0.05)
    assert find_step(truth) == int(np.searchsorted(t, 30.0))
    assert np.isnan(step_lag_s(t, est, np.zeros_like(t)))


def test_angle_errors_wrap_and_match_numpy():
    est = np.deg2rad(np.array([359.0, 1.0, 2.0]))
    e = angle_errors(est, np.zeros(3))
    ref = np.array([-1.0, 1.0, 2.0])
    assert e.rms_deg == pytest.approx(np.sqrt(np.mean(ref**2)))
    assert e.bias_deg == pytest.approx(ref.mean()) and e.max_deg == pytest.approx(2.0)


def test_mesh_alias_warning_names_the_alias_frequency():
    from rssbench.filter.interface.checks import mesh_alias_warning

    assert mesh_alias_warning(np.full(100, 60.0), 100.0) is None  # 3 Hz mesh, 50 Hz Nyquist
    assert mesh_alias_warning(None, 100.0) is None
    # 300 r/min at 3 lobes = 15 Hz, sampled at 16 Hz: Nyquist 8 Hz, alias |15 - 16| = 1 Hz.
    w = mesh_alias_warning(np.full(100, 300.0), 16.0)
    assert w is not None and "15.0 Hz" in w and "aliases to 1.00 Hz" in w


def _inc_estimate(t, inc, sigma) -> AttitudeStream:
    n = t.size
    zero, q = np.zeros(n), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return AttitudeStream(
        t_s=t, q_nb=q, inc_rad=inc, azi_rad=zero, tf_rad=zero, inc_sigma_rad=sigma,
        azi_sigma_rad=sigma, tf_sigma_rad=sigma, accel_filt_mps2=np.zeros((n, 3)),
        quality=np.zeros(n, dtype=np.uint16),
    )  # fmt: skip


def test_sigma_coverage_of_gaussian_errors_is_the_normal_probability():
    """Errors drawn N(0, sigma_i^2) with each sample's own sigma: P(|e| <= k sigma) = erf(k / sqrt 2),
    95.45 % at k = 2 and 68.27 % at k = 1; the binomial standard error at n = 40,000 is 0.1 % (2 sigma)
    and 0.23 % (1 sigma): the tolerances are 4 of them."""
    from math import erf, sqrt

    rng = np.random.default_rng(7)
    n = 40_000
    t = np.arange(n) * 0.01
    sigma = np.deg2rad(rng.uniform(0.05, 2.0, n))
    truth_inc = np.deg2rad(rng.uniform(5.0, 85.0, n))
    inc = truth_inc + sigma * rng.standard_normal(n)
    truth = Truth(q_nb=np.zeros((n, 4)), inc_rad=truth_inc, azi_rad=np.zeros(n), tf_rad=np.zeros(n))
    est = _inc_estimate(t, inc, sigma)
    assert sigma_coverage(est, truth, t, 0.0) == pytest.approx(erf(2 / sqrt(2)), abs=0.004)
    assert erf(2 / sqrt(2)) == pytest.approx(0.9545, abs=1e-4)
    assert sigma_coverage(est, truth, t, 0.0, k=1.0) == pytest.approx(erf(1 / sqrt(2)), abs=0.009)
    # sigmas half the truth: 2 reported sigmas are one true sigma
    assert sigma_coverage(_inc_estimate(t, inc, sigma / 2), truth, t, 0.0) == pytest.approx(
        erf(1 / sqrt(2)), abs=0.009
    )
    # the errors in units of their sigma: RMS 1 (standard error 1/sqrt(2n) = 0.35 %), 2 with the
    # halved sigmas
    assert normalised_error_rms(est, truth, t, 0.0) == pytest.approx(1.0, abs=0.015)
    halved = _inc_estimate(t, inc, sigma / 2)
    assert normalised_error_rms(halved, truth, t, 0.0) == pytest.approx(2.0, abs=0.03)


def test_sigma_coverage_counts_after_the_settle_time_where_asked_and_skips_nan():
    t = np.arange(100.0)
    truth = Truth(
        q_nb=np.zeros((100, 4)), inc_rad=np.full(100, 0.5), azi_rad=np.zeros(100), tf_rad=np.zeros(100)
    )
    err = np.where(np.arange(100) % 5 == 0, 0.3, 0.1)  # every 5th sample outside 2 x 0.1
    err[:50] = 1.0  # before the settle time: all outside, not counted
    est = _inc_estimate(t, 0.5 + err, np.full(100, 0.1))
    assert sigma_coverage(est, truth, t, 50.0) == pytest.approx(0.8)
    # the error is wrapped: 2 pi more is the same inclination
    wrapped = _inc_estimate(t, 0.5 + err + 2 * np.pi, np.full(100, 0.1))
    assert sigma_coverage(wrapped, truth, t, 50.0) == pytest.approx(0.8)
    # a mask: only the samples outside (every 5th) are left
    assert sigma_coverage(est, truth, t, 50.0, where=np.arange(100) % 5 == 0) == pytest.approx(0.0)
    # NaN truth (lost) and NaN sigma (no error model) samples are skipped; none left: NaN
    lost = Truth(q_nb=truth.q_nb, inc_rad=np.where(np.arange(100) % 5 == 0, np.nan, 0.5),
                 azi_rad=truth.azi_rad, tf_rad=truth.tf_rad)  # fmt: skip
    assert sigma_coverage(est, lost, t, 50.0) == pytest.approx(1.0)
    assert np.isnan(sigma_coverage(_inc_estimate(t, 0.5 + err, np.full(100, np.nan)), truth, t, 0.0))
    assert np.isnan(sigma_coverage(est, truth, t, 200.0))
