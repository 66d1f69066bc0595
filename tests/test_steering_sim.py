"""The MuJoCo tool drilling a curved hole, and the loop closed through the filter
(``BhaSimulator`` with ``[drilling]``, ``hil/closed_loop.py``)."""

import gc
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from simkit import ideal_sensors, integrate_gyro, quiet_bit

from rssbench.errors import InputError
from rssbench.filter.geometry.min_curvature import minimum_curvature, stations
from rssbench.filter.interface.base import AttitudeEstimate, FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.hil.closed_loop import ClosedLoop, in_the_loop, simulate
from rssbench.sim.borehole import hole_rotation, tangent
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.ribs import Steer
from rssbench.sim.scenario import (
    ControlSpec,
    DrillingSpec,
    DriveSpec,
    RibSpec,
    Scenario,
    SensorSpec,
    load_scenario,
)

DEG = np.pi / 180


def _quiet(rpm: float, seconds: float, **drilling) -> Scenario:
    sensor = ideal_sensors()
    sensor = replace(sensor, accel=replace(sensor.accel, quartz_dynamics=False))
    return Scenario(
        duration_s=seconds,
        sensor=sensor,
        bit=quiet_bit(),
        drive=DriveSpec(mode="prescribed", rpm=rpm),
        ribs=RibSpec(enabled=False),
        drilling=DrillingSpec(**drilling),
    )


def _survey_dls(stream) -> float:
    tr = stream.truth
    st = stations(stream.t_s, tr.extra["true_md_m"], tr.inc_rad, tr.azi_rad, every_m=1.0)
    mc = minimum_curvature(st.md_m, st.inc_rad, st.azi_rad)
    return float(np.median(mc.dls_deg_per_30m[2:]))


def test_the_hole_builds_at_the_formation_tendency_and_the_sensors_see_it():
    """Ribs off, a 10 deg/30 m build tendency, 1 m/s: the truth's own survey gives 10 deg/30 m,
    and the (ideal) accelerometer reads the turning hole: its inclination follows the truth. A
    hole re-posed outside MuJoCo's step (rollout resets mocap poses it is not handed) would leave
    the accelerometer at the start inclination."""
    st = BhaSimulator(_quiet(0.0, 12.0, rop_m_per_h=3600.0, build_tendency_deg_per_30m=10.0)).simulate()
    md = st.truth.extra["true_md_m"]
    assert md[-1] - md[0] == pytest.approx(12.0, rel=1e-3)
    assert _survey_dls(st) == pytest.approx(10.0, rel=1e-3)
    inc_true = np.rad2deg(st.truth.inc_rad)
    # the sensor, 1.5 m behind the bit, sees the curve once the bit has drilled 1.5 m of it
    behind = Scenario().sensor.distance_behind_bit_m
    # (to one control block: a sample reports the hole as posed at its block's start)
    assert inc_true[-1] - inc_true[0] == pytest.approx(10.0 * (12.0 - behind) / 30.0, abs=0.02)
    a = st.accel_mps2[-100:].mean(axis=0)
    inc_accel = np.rad2deg(np.arccos(a[2] / np.linalg.norm(a)))
    assert inc_accel == pytest.approx(inc_true[-100:].mean(), abs=0.02)


def test_the_gyro_sees_the_hole_turning():
    """MuJoCo does not see a mocap body's motion: the simulator adds the hole's rate to the gyro.
    The ideal gyro, less the earth rate, integrated from the true start reaches the true end
    attitude of a hole that turned 2.7 deg (the collar still: a spinning one adds the gyro
    chain's real group delay to the comparison)."""
    s = _quiet(0.0, 10.0, rop_m_per_h=3600.0, walk_deg_per_30m=8.0)
    st = BhaSimulator(s).simulate()
    truth = Rotation.from_quat(st.truth.q_nb, scalar_first=True)
    q = integrate_gyro(st, s.site)
    turned = np.rad2deg((truth[-1] * truth[0].inv()).magnitude())
    assert turned > 2.0
    # to one control block (0.013 deg here): a sample reports the hole posed at its block's start
    assert np.rad2deg((q.inv() * truth[-1]).magnitude()) < 0.02


def test_without_a_rate_of_penetration_the_hole_stands_still():
    st = BhaSimulator(_quiet(60.0, 3.0, build_tendency_deg_per_30m=10.0)).simulate()
    np.testing.assert_array_equal(st.truth.inc_rad, 30 * DEG)
    np.testing.assert_array_equal(st.truth.extra["true_md_m"], st.truth.extra["true_md_m"][0])


@pytest.fixture(scope="module")
def steering_runs():
    base = load_scenario("rotating-150rpm-steering")
    out = {}
    for target, ratio in ((0.0, 1.0), (0.0, 0.5), (90.0, 1.0)):
        s = replace(
            base,
            duration_s=40.0,
            drive=replace(base.drive, rpm_swing=0.0),
            drilling=DrillingSpec(rop_m_per_h=600.0),
            ribs=replace(base.ribs, target_toolface_deg=target, steering_ratio=ratio),
        )
        out[target, ratio] = BhaSimulator(s).simulate()
    return out


def _build(stream) -> tuple[float, float]:
    """DLS and build toolface (deg) of the truth between the sensor's depth 3 m in and the end:
    the angle between the two tangents over the hole between them, and the direction of their
    difference in the hole frame (x high side, y right) half way."""
    tr = stream.truth
    md = tr.extra["true_md_m"]
    i = int(np.searchsorted(md, md[0] + 3.0))
    t1, t2 = tangent(tr.inc_rad[i], tr.azi_rad[i]), tangent(tr.inc_rad[-1], tr.azi_rad[-1])
    mid = hole_rotation(0.5 * (tr.inc_rad[i] + tr.inc_rad[-1]), 0.5 * (tr.azi_rad[i] + tr.azi_rad[-1]))
    d = mid.inv().apply(t2 - t1)
    dls = np.rad2deg(np.arccos(np.clip(t1 @ t2, -1.0, 1.0))) / (md[-1] - md[i]) * 30.0
    return float(dls), float(np.rad2deg(np.arctan2(d[1], d[0])))


def test_the_pads_build_the_hole_toward_the_target_in_proportion_to_the_steering_ratio(steering_runs):
    full, half = _build(steering_runs[0.0, 1.0]), _build(steering_runs[0.0, 0.5])
    right = _build(steering_runs[90.0, 1.0])
    assert 2.0 < full[0] < 8.0  # a real build, below the tool's maximum (the pads' efficiency)
    assert half[0] / full[0] == pytest.approx(0.5, abs=0.06)  # the duty cycle halves it
    assert abs(full[1]) < 5.0 and abs(right[1] - 90.0) < 5.0
    # the truth's record of what the model drilled: side force toward the target, the bit's DLS
    ex = steering_runs[0.0, 1.0].truth.extra
    late = steering_runs[0.0, 1.0].t_s > 10.0
    tf = ex["true_side_force_tf_deg"][late]
    assert np.all(np.abs((tf + 180.0) % 360.0 - 180.0) < 20.0)
    assert np.median(ex["true_bit_dls_deg_per_30m"][late]) == pytest.approx(full[0], rel=0.1)


def test_a_filter_toolface_times_the_pads():
    """With ``toolface_estimate`` set, the pads are timed from it, carried forward at its rate:
    an estimate 30 deg ahead gives the pads the true timing of a collar 30 deg further on."""
    sim = BhaSimulator(Scenario(duration_s=1.0))
    t = np.linspace(0.0, 0.05, 51)
    omega = 6.0
    theta = 1.0 + omega * t
    cmd = Steer(45.0, 1.0)
    sim.toolface_estimate = (0.0, 1.0 + 30 * DEG, omega)
    shifted = sim._time_pads(t, theta, omega, cmd)
    sim.toolface_estimate = None
    np.testing.assert_allclose(shifted, sim._time_pads(t, theta + 30 * DEG, omega, cmd))
    assert not np.allclose(shifted, sim._time_pads(t, theta, omega, cmd))


def test_the_controller_steers_with_the_filter_in_the_loop():
    """``controller-step`` for 60 s: before ``engage_after_s`` the tool steers as [ribs] says,
    then the controller (5 deg low) asks for a full build toward the high side, and the true
    inclination rises at the tool's rate; the in-loop filter's estimates cover every sample."""
    s = replace(load_scenario("controller-step"), duration_s=60.0)
    assert in_the_loop(s)
    loop = ClosedLoop(s)
    run = loop.run()
    n = len(run.stream)
    assert len(run.attitude) == n and len(run.commands) == pytest.approx(60.0 / 0.05, abs=1)
    engage = s.control.engage_after_s
    before = [c for t, c in run.commands if t < engage]
    after = [c for t, c in run.commands if t > engage + s.ribs.steering_cycle_s]
    assert all(c == Steer(s.ribs.target_toolface_deg, s.ribs.steering_ratio) for c in before)
    assert all(c.ratio == 1.0 and abs((c.target_tf_deg + 180) % 360 - 180) < 10.0 for c in after)
    assert loop.sim.toolface_estimate is not None  # the pads ran on the filter's toolface
    inc = np.rad2deg(run.stream.truth.inc_rad)
    md = run.stream.truth.extra["true_md_m"]
    assert inc[-1] - inc[0] > 0.5 and (inc[-1] - inc[0]) / (md[-1] - md[0]) * 30.0 < 8.0
    err = np.rad2deg(np.abs(run.attitude.inc_rad - run.stream.truth.inc_rad))[run.stream.t_s > 10.0]
    assert err.max() < 0.5  # the filter tracks the building hole


def test_the_loop_needs_a_strapdown_sensor_for_the_filters_toolface():
    s = replace(
        load_scenario("controller-step"),
        sensor=SensorSpec(mounting="roll-stabilised"),
        control=ControlSpec(toolface="filter"),
    )
    with pytest.raises(InputError, match="strapdown"):
        ClosedLoop(s)


def test_without_the_filter_in_the_loop_simulate_is_the_simulator_alone():
    s = Scenario(duration_s=1.0)
    assert not in_the_loop(s)
    a, b = simulate(s), BhaSimulator(s).simulate()
    np.testing.assert_array_equal(a.accel_mps2, b.accel_mps2)


def _estimates_alive() -> int:
    gc.collect()
    return sum(isinstance(o, AttitudeEstimate) for o in gc.get_objects())


def test_the_loop_holds_no_estimates_and_run_returns_the_filters_rows():
    """Memory constant in the run's length: streaming the loop's chunks (``rssbench sim``) leaves
    no estimate objects but the latest and keeps no rows; ``run`` keeps each chunk's output rows,
    which are exactly what the filter gives on the stream it steered."""
    s = replace(load_scenario("controller-step"), duration_s=8.0)
    before = _estimates_alive()
    loop = ClosedLoop(s)
    assert sum(len(chunk) for chunk in loop.chunks(chunk_s=2.0)) == 800
    assert _estimates_alive() - before <= 1 and loop.latest is not None
    assert loop.attitude_rows == []
    del loop
    run = ClosedLoop(s).run()
    st = run.stream
    first = replace(st, t_s=st.t_s[:5], accel_mps2=st.accel_mps2[:5], mag_nT=st.mag_nT[:5],
                    gyro_rps=st.gyro_rps[:5], rpm=st.rpm[:5], truth=None)  # fmt: skip
    offline = make_filter(s.control.filter, FilterConfig.from_stream(first)).run(st)
    assert run.attitude.meta == {"filter": s.control.filter}
    angles = ("t_s", "q_nb", "inc_rad", "azi_rad", "tf_rad", "inc_sigma_rad", "azi_sigma_rad", "tf_sigma_rad")
    for name in (*angles, "accel_filt_mps2", "quality"):
        got, want = getattr(run.attitude, name), getattr(offline, name)
        np.testing.assert_array_equal(got, want, err_msg=name, strict=True)
