"""The BROAD metrics against scipy's Rotation: a known pure-heading error, a known pure-tilt error,
their combination, the movement mask and NaN truth, and the ENU/NED invariance."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rssbench.filter.metrics.broad import broad_errors, broad_scores, error_quaternion

Q_NED_ENU = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])


def quats(r: Rotation) -> np.ndarray:
    return r.as_quat(scalar_first=True)


@pytest.fixture
def truth() -> Rotation:
    return Rotation.random(500, random_state=np.random.default_rng(7))


def test_error_quaternion_is_the_estimate_times_the_truths_inverse(truth):
    est = Rotation.random(500, random_state=np.random.default_rng(8))
    e = error_quaternion(quats(est), quats(truth))
    want = quats(est * truth.inv())
    np.testing.assert_allclose(np.abs(np.sum(e * want, axis=1)), 1.0, atol=1e-12)


def test_a_pure_heading_error_is_all_heading(truth):
    # The estimate turned about the reference's vertical by 3 deg: the error lives in that frame.
    est = Rotation.from_euler("z", 3.0, degrees=True) * truth
    s = broad_scores(quats(est), quats(truth), np.ones(500))
    assert s.heading_rmse_deg == pytest.approx(3.0, abs=1e-9)
    assert s.total_rmse_deg == pytest.approx(3.0, abs=1e-9)
    assert s.inclination_rmse_deg == pytest.approx(0.0, abs=1e-6)
    assert s.n == 500


def test_a_pure_tilt_error_is_all_inclination(truth):
    # About a horizontal axis (any azimuth) by 2 deg.
    axes = np.column_stack([np.cos(np.arange(500)), np.sin(np.arange(500)), np.zeros(500)])
    est = Rotation.from_rotvec(np.deg2rad(2.0) * axes) * truth
    s = broad_scores(quats(est), quats(truth), np.ones(500, dtype=bool))
    assert s.inclination_rmse_deg == pytest.approx(2.0, abs=1e-9)
    assert s.total_rmse_deg == pytest.approx(2.0, abs=1e-9)
    assert s.heading_rmse_deg == pytest.approx(0.0, abs=1e-9)


def test_heading_then_tilt_splits_into_both(truth):
    # q_e = tilt * heading: w = cos(t/2) cos(h/2), z = cos(t/2) sin(h/2), so the split is exact.
    h, t = 4.0, 1.5
    err = Rotation.from_euler("x", t, degrees=True) * Rotation.from_euler("z", h, degrees=True)
    est = err * truth
    e = broad_errors(quats(est), quats(truth))
    np.testing.assert_allclose(np.rad2deg(e["heading"]), h, atol=1e-9)
    np.testing.assert_allclose(np.rad2deg(e["inclination"]), t, atol=1e-9)
    np.testing.assert_allclose(np.rad2deg(e["total"]), np.rad2deg(err.magnitude()), atol=1e-9)


def test_movement_mask_and_nan_truth(truth):
    q_true = quats(truth)
    heading = np.where(np.arange(500) < 250, 1.0, 5.0)[:, None]
    est = quats(Rotation.from_euler("z", heading, degrees=True) * truth)
    movement = np.arange(500) >= 250
    q_true[260:270] = np.nan  # the cameras lost the markers
    s = broad_scores(est, q_true, movement.astype(np.uint8))
    assert s.heading_rmse_deg == pytest.approx(5.0, abs=1e-9)
    assert s.n == 240


def test_scores_are_the_same_in_enu_and_ned(truth):
    est = Rotation.from_euler("zx", [3.0, 2.0], degrees=True) * truth
    enu = broad_scores(quats(est), quats(truth), np.ones(500))
    q = Rotation.from_quat(Q_NED_ENU, scalar_first=True)
    ned = broad_scores(quats(q * est), quats(q * truth), np.ones(500))
    for k in ("total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg"):
        assert getattr(ned, k) == pytest.approx(getattr(enu, k), abs=1e-9)
