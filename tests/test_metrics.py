"""Error metrics against closed-form answers."""

import numpy as np
import pytest

from rssbench.filter.metrics.truth import angle_errors, find_step, step_lag_s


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
