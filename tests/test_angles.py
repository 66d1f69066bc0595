"""Angles in one turn (``sim/angles.py``): the truth columns, the borehole's azimuth, the steering
command and the survey stations never read ``2 pi`` (360 deg) where ``np.mod`` of a hair below 0
rounds up."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation
from simkit import ideal_sensors, quiet_bit

from rssbench.filter.geometry.min_curvature import stations
from rssbench.sim.angles import TWO_PI, turn_angle, turn_float
from rssbench.sim.borehole import Borehole, survey_angles
from rssbench.sim.broad import Q_NED_ENU, truth_attitude
from rssbench.sim.control import AttitudeController
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.scenario import DriveSpec, HoleSpec, RibSpec, Scenario


def _draws() -> np.ndarray:
    rng = np.random.default_rng(5)
    return np.concatenate([rng.normal(0.0, 1e-15, 2000), rng.uniform(-50.0, 50.0, 2000), [np.nan, -0.0]])


def test_turn_angle_is_np_mod_but_where_it_rounds_to_a_whole_turn():
    """Against ``np.mod`` itself: equal bit for bit on every draw but those it rounds to the turn
    (a few hundred of 2,000 draws near 0), which read 0; degrees the same with 360; the Python
    float form bit-equal to the array form; NaN stays NaN; a scalar for a scalar."""
    x = _draws()
    for turn, scale in ((TWO_PI, 1.0), (360.0, 180.0 / math.pi)):
        xs = x * scale
        with np.errstate(invalid="ignore"):
            want = np.mod(xs, turn)
        got = turn_angle(xs, turn)
        rounds = want == turn
        assert np.count_nonzero(rounds) > 100
        np.testing.assert_array_equal(got[rounds], 0.0)
        np.testing.assert_array_equal(got[~rounds], want[~rounds])
        ok = ~np.isnan(xs)
        assert np.all((got[ok] >= 0.0) & (got[ok] < turn)) and np.all(np.isnan(got[~ok]))
        floats = np.array([turn_float(float(v), turn) for v in xs])
        np.testing.assert_array_equal(floats.view(np.int64), got.view(np.int64))
    assert np.ndim(turn_angle(-1e-17)) == 0 and turn_angle(-1e-17) == 0.0 and np.mod(-1e-17, TWO_PI) == TWO_PI


def test_the_borehole_and_the_paper_experiment_read_a_hair_west_of_north_as_0():
    """The borehole's azimuth of a tangent a hair west of north and of its start, and the paper
    experiment's truth azimuth set a hair below 0 (``np.mod`` and Python's ``%``: 2 pi for all)."""
    inc = 0.6
    t = np.array([math.sin(inc), -1e-17, math.cos(inc)])
    assert float(np.arctan2(t[1], t[0])) % TWO_PI == TWO_PI  # what it read before
    i, a = survey_angles(t, azi_before=1.0)
    assert a == 0.0 and abs(i - inc) < 1e-15
    assert Borehole(0.0, inc, -1e-17).azi == [0.0] and Borehole(0.0, inc, 7.0).azi == [7.0 - TWO_PI]
    stream = simulate(PaperExperiment(duration_s=1.0, azi_deg=-1e-15))
    assert np.mod(np.deg2rad(-1e-15), TWO_PI) == TWO_PI
    np.testing.assert_array_equal(stream.truth.azi_rad, 0.0)


def test_a_hole_drilled_at_360_deg_has_its_truth_azimuth_0():
    """A scenario's hole azimuth may be given as 360 deg (``deg2rad(360)`` is 2 pi exactly): the
    simulator's truth azimuth and the hole's reads 0 from the first sample, as its borehole's."""
    s = Scenario(
        duration_s=0.5,
        drive=DriveSpec(mode="sliding"),
        ribs=RibSpec(enabled=False),
        bit=quiet_bit(),
        hole=HoleSpec(inc_deg=30.0, azi_deg=360.0),
        sensor=ideal_sensors(),
    )
    sim = BhaSimulator(s)
    st = sim.simulate()
    assert sim.borehole.azi[0] == 0.0
    np.testing.assert_array_equal(st.truth.azi_rad, 0.0)
    np.testing.assert_array_equal(st.truth.extra["true_hole_azi_deg"], 0.0)


def test_the_steering_command_and_the_stations_read_a_hair_below_north_as_0():
    """The controller's toolface for a curvature a hair left of high side (``atan2`` a hair below
    0: 360 deg before), and survey stations from samples a hair below 0 (a user's azimuth column:
    2 pi before), interpolated and from one sample."""
    ctl = AttitudeController("build", 5.0, 10.0, target_inc_deg=31.0, target_azi_deg=0.0)
    cmd = ctl.update(0.0, 100.0, np.deg2rad(30.0), 1e-17)
    k1 = -1e-17 * math.sin(np.deg2rad(30.0))  # the lateral curvature's sign: a hair left
    assert float(np.rad2deg(np.mod(np.arctan2(k1, 1.0), TWO_PI))) == 360.0  # what it read before
    assert cmd.target_tf_deg == 0.0 and cmd.ratio > 0.0
    for md in ([100.0, 101.0], [100.0]):  # interpolated, and one sample only
        n = len(md)
        st = stations(np.arange(n, dtype=float), md, [0.5] * n, [-1e-17] * n, 0.75)
        np.testing.assert_array_equal(st.azi_rad, 0.0)


def test_broad_truth_angles_lie_in_one_turn_near_north():
    """BROAD's truth (``truth_attitude``: scipy's ZYZ angles of the optical quaternion in NED) for
    attitudes whose azimuth and toolface lie within 1e-16 of 0: every one in ``[0, 2 pi)``, where
    ``np.mod`` of scipy's own angles gives 2 pi on some."""
    rng = np.random.default_rng(2)
    n = 400
    angles = np.column_stack([rng.normal(0.0, 1e-16, n), np.full(n, 0.6), rng.normal(0.0, 1e-16, n)])
    r_nb = Rotation.from_euler("ZYZ", angles)
    ned_enu = Rotation.from_quat(Q_NED_ENU, scalar_first=True)
    q_opt = (ned_enu.inv() * r_nb).as_quat(scalar_first=True)
    raw = (ned_enu * Rotation.from_quat(q_opt, scalar_first=True)).as_euler("ZYZ")  # as truth_attitude
    assert np.count_nonzero(np.mod(raw[:, [0, 2]], TWO_PI) == TWO_PI) > 10  # the case is drawn
    _, azi, inc, tf = truth_attitude(q_opt)
    for v in (azi, tf):
        assert np.all((v >= 0.0) & (v < TWO_PI))
    np.testing.assert_allclose(inc, 0.6, atol=1e-12)
