"""The BROAD reader (sim/broad.py): the conversions to NED, the gravity convention and nT checked on
the real data, the truth's survey angles, and VQF scored the benchmark's way on the original data
against VQF through our peer on the converted stream."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import vqf
from scipy import io as sio
from scipy.spatial.transform import Rotation

from rssbench.errors import InputError
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.metrics.broad import broad_scores
from rssbench.filter.peers.vqf_peer import VqfPeer
from rssbench.sim.broad import read_broad

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "broad"  # beside the checkout
TRIALS = sorted(DATA.glob("*.mat"))
pytestmark = pytest.mark.skipif(not TRIALS, reason="BROAD data not present")


@pytest.fixture(scope="module")
def trial() -> Path:
    return DATA / "02_undisturbed_slow_rotation_B.mat"


@pytest.fixture(scope="module")
def stream(trial):
    return read_broad(trial)


@pytest.fixture(scope="module")
def raw(trial):
    return sio.loadmat(trial)


def test_channels_are_converted(stream, raw):
    np.testing.assert_array_equal(stream.accel_mps2, -raw["imu_acc"])  # gravity convention
    np.testing.assert_allclose(stream.mag_nT, raw["imu_mag"] * 1000.0)  # microtesla -> nT
    np.testing.assert_array_equal(stream.gyro_rps, raw["imu_gyr"])
    fs = float(np.squeeze(raw["sampling_rate"]))
    np.testing.assert_allclose(np.diff(stream.t_s), 1.0 / fs)
    assert stream.meta["declination_deg"] == 0.0 and stream.meta["sample_rate_hz"] == fs
    # movement mask and NaN truth are kept
    np.testing.assert_array_equal(stream.truth.extra["movement"], raw["movement"].ravel())
    lost = np.isnan(raw["opt_quat"][:, 0])
    assert lost.any()
    np.testing.assert_array_equal(np.isnan(stream.truth.q_nb[:, 0]), lost)
    np.testing.assert_array_equal(np.isnan(stream.truth.inc_rad), lost)


def test_truth_quaternion_turns_gravity_down_in_ned(stream):
    """At the first scored sample, the truth q_nb turns the (gravity-convention, tool-frame)
    accelerometer into NED within a few degrees of [0, 0, +g] (real data: a loose tolerance)."""
    ok = (stream.truth.extra["movement"] > 0) & np.isfinite(stream.truth.q_nb[:, 0])
    i = int(np.flatnonzero(ok)[0])
    r = Rotation.from_quat(stream.truth.q_nb[i], scalar_first=True)
    g_n = r.apply(stream.accel_mps2[i])
    angle = np.rad2deg(np.arccos(g_n[2] / np.linalg.norm(g_n)))
    assert angle < 5.0, (i, g_n)
    assert 9.0 < np.linalg.norm(g_n) < 10.6
    # and over every finite truth sample, the median of the same angle is small
    fin = np.flatnonzero(np.isfinite(stream.truth.q_nb[:, 0]))
    gn = Rotation.from_quat(stream.truth.q_nb[fin], scalar_first=True).apply(stream.accel_mps2[fin])
    assert np.median(np.rad2deg(np.arccos(gn[:, 2] / np.linalg.norm(gn, axis=1)))) < 3.0


def test_truth_quaternion_is_ned_of_the_optical_enu(stream, raw):
    q_opt = raw["opt_quat"]
    fin = np.isfinite(q_opt[:, 0])
    enu_to_ned = Rotation.from_matrix([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    want = enu_to_ned * Rotation.from_quat(q_opt[fin], scalar_first=True)
    got = Rotation.from_quat(stream.truth.q_nb[fin], scalar_first=True)
    assert np.max((got * want.inv()).magnitude()) < 1e-12
    assert np.all(stream.truth.q_nb[fin, 0] >= 0.0)


def test_truth_survey_angles_are_those_of_the_quaternion(stream):
    fin = np.isfinite(stream.truth.q_nb[:, 0])
    tr = stream.truth
    r = Rotation.from_euler("ZYZ", np.column_stack([tr.azi_rad, tr.inc_rad, tr.tf_rad])[fin])
    got = Rotation.from_quat(tr.q_nb[fin], scalar_first=True)
    assert np.max((got * r.inv()).magnitude()) < 1e-9
    assert np.all((tr.inc_rad[fin] >= 0) & (tr.inc_rad[fin] <= np.pi))
    assert np.all((tr.azi_rad[fin] >= 0) & (tr.azi_rad[fin] < 2 * np.pi))


def test_vqf_scores_the_same_on_the_original_and_through_our_peer(trial, stream, raw):
    """VQF on the original file (ENU, specific force, microtesla), scored the benchmark's way
    against ``opt_quat``, and VQF through the peer on the converted stream against our NED truth."""
    fs = float(np.squeeze(raw["sampling_rate"]))
    q_orig = vqf.VQF(1.0 / fs).updateBatch(
        np.ascontiguousarray(raw["imu_gyr"]), np.ascontiguousarray(raw["imu_acc"]),
        np.ascontiguousarray(raw["imu_mag"]),
    )["quat9D"]  # fmt: skip
    movement = raw["movement"].ravel().astype(bool)
    want = broad_scores(q_orig, raw["opt_quat"], movement)
    out = VqfPeer(FilterConfig.from_stream(stream)).run(stream)
    got = broad_scores(out.q_nb, stream.truth.q_nb, stream.truth.extra["movement"])
    assert got.n == want.n == int(np.sum(movement & np.isfinite(raw["opt_quat"][:, 0])))
    for k in ("total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg"):
        assert getattr(got, k) == pytest.approx(getattr(want, k), abs=1e-6), k
    assert want.total_rmse_deg < 5.0  # and VQF does well on this trial, as published


def test_every_trial_reads(stream):
    for path in TRIALS:
        s = read_broad(path)
        assert len(s) > 10_000 and s.truth is not None and s.gyro_rps is not None
        assert 0.1 < np.mean(s.truth.extra["movement"]) < 1.0


def test_bad_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_broad(tmp_path / "missing.mat")
    sio.savemat(tmp_path / "x.mat", {"imu_acc": np.zeros((3, 3))})
    with pytest.raises(InputError, match="missing field imu_gyr"):
        read_broad(tmp_path / "x.mat")
