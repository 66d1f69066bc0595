"""The borehole the bit drills (``sim/borehole.py``), the pads' timing (``sim/ribs.py``) and the
attitude controller (``sim/control.py``), against closed forms and a kinematic plant."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.spatial.transform import Rotation

from rssbench.filter.geometry.min_curvature import minimum_curvature
from rssbench.sim.bha_model import RIB_POSITIONS_DEG
from rssbench.sim.borehole import (
    Borehole,
    RevolutionMean,
    SteeringModel,
    curvature_to_dls,
    dls_to_curvature,
    hole_rotation,
    schedule_side_force,
    tangent,
)
from rssbench.sim.control import AttitudeController
from rssbench.sim.ribs import RibTiming
from rssbench.sim.scenario import RibSpec

DEG = np.pi / 180


def test_dls_units_round_trip_and_8_deg_per_30m():
    assert dls_to_curvature(8.0) == pytest.approx(8 * DEG / 30.0)
    assert curvature_to_dls(dls_to_curvature(3.7)) == pytest.approx(3.7)


def test_steering_model_is_proportional_capped_and_points_along_the_force():
    m = SteeringModel(dls_max_deg_per_30m=8.0, side_force_at_max_N=10e3)
    assert m.dls([5e3, 0.0]) == pytest.approx(4.0)
    assert m.dls([0.0, -20e3]) == pytest.approx(8.0)  # capped at the maximum
    k = m.curvature([3e3, 4e3])  # 5 kN toward toolface atan2(4, 3)
    assert np.arctan2(k[1], k[0]) == pytest.approx(np.arctan2(4, 3))
    walk = SteeringModel(8.0, 10e3, build_tendency_deg_per_30m=1.0, walk_deg_per_30m=-0.5)
    np.testing.assert_allclose(walk.curvature([0.0, 0.0]), [dls_to_curvature(1.0), dls_to_curvature(-0.5)])


def test_a_constant_build_from_vertical_is_a_circle():
    """Build at k from vertical toward north: the tangent turns by k s, and minimum curvature of
    the stations gives the circle N = R (1 - cos ks), TVD = R sin ks (R = 1/k), to 1 mm."""
    k = dls_to_curvature(6.0)
    hole = Borehole(0.0, 0.0, 0.0)
    for _ in range(3000):
        hole.drill(0.1, np.array([k, 0.0]))
    md = np.array(hole.md)
    inc, azi = np.array(hole.inc), np.array(hole.azi)
    np.testing.assert_allclose(inc, k * md, atol=1e-9)
    mc = minimum_curvature(md, inc, azi)
    r = 1.0 / k
    np.testing.assert_allclose(mc.north_m, r * (1 - np.cos(k * md)), atol=1e-3)
    np.testing.assert_allclose(mc.tvd_m, r * np.sin(k * md), atol=1e-3)
    np.testing.assert_allclose(mc.dls_deg_per_30m[1:], 6.0, rtol=1e-6)


def test_a_right_turn_turns_the_azimuth_at_dls_over_sin_inc():
    k = dls_to_curvature(3.0)
    hole = Borehole(1000.0, 45 * DEG, 84 * DEG)
    hole.drill(1.0, np.array([0.0, k]))
    # a turn keeps the inclination to first order (second order: (k s)^2 / 2 cot I)
    assert hole.inc[-1] == pytest.approx(45 * DEG, abs=(k * 1.0) ** 2)
    assert hole.azi[-1] - 84 * DEG == pytest.approx(k / np.sin(45 * DEG), rel=1e-3)


def test_the_tangent_between_stations_lies_on_the_arc():
    k = dls_to_curvature(8.0)
    one, two = Borehole(0.0, 30 * DEG, 10 * DEG), Borehole(0.0, 30 * DEG, 10 * DEG)
    one.drill(10.0, np.array([0.6 * k, 0.8 * k]))
    two.drill(4.0, np.array([0.6 * k, 0.8 * k]))
    np.testing.assert_allclose(one.tangent_at(4.0), two.t[-1], atol=1e-12)
    np.testing.assert_allclose(one.tangent_at(-5.0), tangent(30 * DEG, 10 * DEG))  # above: straight


def test_hole_frame_x_is_the_high_side_and_y_the_right():
    c = hole_rotation(30 * DEG, 84 * DEG).as_matrix()
    np.testing.assert_allclose(c[:, 2], tangent(30 * DEG, 84 * DEG), atol=1e-12)
    assert c[2, 0] < 0  # x points up (NED z down): the high side
    np.testing.assert_allclose(c[:, 1], [-np.sin(84 * DEG), np.cos(84 * DEG), 0.0], atol=1e-12)


def test_schedule_side_force_is_the_turn_mean_of_the_pads_pushes():
    """The closed form against a numerical mean over one turn of RibTiming's pad forces (each
    pad's reaction on the tool, toward theta + beta + pi), and against quad for the window alone."""
    ribs = RibSpec(window_deg=120.0, ramp_deg=20.0, force_kN=20.0, lead="none")
    timing = RibTiming(ribs, gap_m=0.02)
    theta = np.linspace(0.0, 2 * np.pi, 200_000, endpoint=False)
    f = timing.forces(np.zeros_like(theta), theta, 0.0, target_tf_rad=0.0, ratio=1.0)
    ang = theta[:, None] + np.deg2rad(RIB_POSITIONS_DEG)[None, :]
    fx = -(f * np.cos(ang)).sum(axis=1).mean() * 20e3
    fy = -(f * np.sin(ang)).sum(axis=1).mean() * 20e3
    closed = schedule_side_force(20e3, 120.0, 20.0)
    assert fx == pytest.approx(closed, rel=1e-4)
    assert abs(fy) < 1e-6 * closed
    b, r = 60 * DEG, 20 * DEG
    profile = lambda p: min(max((b - abs(p)) / r, 0.0), 1.0) * np.cos(p)  # noqa: E731
    assert closed == pytest.approx(3 * 20e3 * quad(profile, -b, b, points=[-b + r, b - r])[0] / (2 * np.pi))
    assert schedule_side_force(1.0, 90.0, 0.0) == pytest.approx(3 * np.sin(np.pi / 4) / np.pi)


def test_steering_ratio_is_the_duty_cycle():
    timing = RibTiming(RibSpec(steering_cycle_s=10.0), gap_m=0.022)
    t = np.linspace(0.0, 100.0, 100_001)
    assert timing.steering(t, 0.3).mean() == pytest.approx(0.3, abs=1e-3)
    theta = np.linspace(0.0, 20 * np.pi, 10_000)
    f = timing.forces(np.full_like(theta, 5.0), theta, 1.0, 0.0, 0.3)  # 5 s into a 10 s cycle: resting
    assert not f.any()


def test_the_hydraulic_lead_is_half_the_arc_the_pad_spends_crossing_the_gap():
    """A square window (no ramp): the pad reaches the wall after the collar has turned
    ``alpha = omega gap / v`` into it and pushes to the window's end, so its force centre lies
    ``alpha / 2`` past the push direction; the lead opens the window that much earlier."""
    ribs = RibSpec(window_deg=120.0, ramp_deg=0.0, force_kN=20.0, damping_Nspm=2e4, lead="hydraulic")
    timing = RibTiming(ribs, gap_m=0.022)
    for rpm in (30.0, 60.0, 150.0):
        omega = rpm * 2 * np.pi / 60
        alpha = omega * 0.022 / 1.0  # the free speed: 20 kN / 2e4 N s/m = 1 m/s
        # (exactly: the centre of [-b + alpha, b] is alpha / 2; to the 2001-point grid's step)
        assert timing.lead_rad(omega) == pytest.approx(alpha / 2, rel=5e-3)
        assert timing.lead_rad(-omega) == pytest.approx(-alpha / 2, rel=5e-3)  # turning the other way
    ramped = RibTiming(replace(ribs, ramp_deg=20.0), gap_m=0.022)
    assert ramped.lead_rad(15.0) > timing.lead_rad(15.0)  # a ramping valve moves the pad slower
    theta = np.linspace(0.0, 2 * np.pi, 7200, endpoint=False)
    f = timing.forces(np.zeros_like(theta), theta, 15.0, 0.0, 1.0)[:, 0]  # rib 0 alone
    centre = np.angle(np.sum(f * np.exp(1j * theta)))  # its window's centre: push - lead
    assert centre == pytest.approx(np.pi - timing.lead_rad(15.0), abs=1e-3)
    assert RibTiming(replace(ribs, lead="none"), 0.022).lead_rad(15.0) == 0.0
    assert RibTiming(replace(ribs, lead="fixed", lead_deg=7.0), 0.022).lead_rad(15.0) == pytest.approx(
        7 * DEG
    )


def test_the_adaptive_lead_learns_the_lag_it_measures():
    ribs = RibSpec(lead="adaptive")
    timing = RibTiming(ribs, gap_m=0.022)
    base = timing.lead_rad(15.0)
    for _ in range(1000):  # pads 5 deg later than the estimate: the force lands 5 deg - trim past
        timing.learn(5 * DEG - timing.trim_rad, 0.0, 0.1)
    assert timing.trim_rad == pytest.approx(5 * DEG, rel=1e-3)
    assert timing.lead_rad(15.0) == pytest.approx(base + 5 * DEG, rel=1e-4)
    hydraulic = RibTiming(replace(ribs, lead="hydraulic"), gap_m=0.022)
    hydraulic.learn(5 * DEG, 0.0, 100.0)
    assert hydraulic.trim_rad == 0.0


def test_revolution_mean_keeps_exactly_the_last_turn():
    rm = RevolutionMean(max_s=100.0)
    for _ in range(10):  # a quarter turn a block, 1 kN s of impulse over 1 s: 1 kN
        out = rm.add(np.array([1e3, 0.0]), 1.0, np.pi / 2)
    np.testing.assert_allclose(out, [1e3, 0.0])
    assert len(rm._blocks) == 4  # the last whole turn
    for _ in range(4):
        out = rm.add(np.array([0.0, 2e3]), 1.0, np.pi / 2)
    np.testing.assert_allclose(out, [0.0, 2e3])
    stuck = RevolutionMean(max_s=5.0)
    for _ in range(20):
        stuck.add(np.array([1.0, 0.0]), 1.0, 0.0)  # no rotation: the last 5 s
    assert sum(b[2] for b in stuck._blocks) == pytest.approx(5.0)  # (Fx s, Fy s, seconds, turn)


def _kinematic_plant(ctl, model, md0, inc0, azi0, metres, rop_mps=1.0, dt=0.5, delay_m=0.0):
    """A kinematic tool: the controller's command is the curvature (steering model at the
    command's ratio), drilled ``dt`` at a time; the controller reads the hole ``delay_m`` behind."""
    hole = Borehole(md0, inc0, azi0)
    t, out = 0.0, []
    k_max = dls_to_curvature(model.dls_max_deg_per_30m)
    while hole.bit_md_m < md0 + metres:
        inc, azi = hole.attitude_at(hole.bit_md_m - delay_m)
        cmd = ctl.update(t, hole.bit_md_m - delay_m, inc, azi)
        tf = np.deg2rad(cmd.target_tf_deg)
        k = cmd.ratio * k_max * np.array([np.cos(tf), np.sin(tf)]) + model.curvature([0.0, 0.0])
        hole.drill(rop_mps * dt, k)
        t += dt
        out.append((hole.bit_md_m, *hole.attitude_at(hole.bit_md_m)))
    return np.array(out)


def test_the_controller_steers_an_error_out_as_exp_minus_s_over_l():
    """P only (integral off by a huge time), no delay, a command every 0.5 m: an inclination error
    decays as exp(-s / L)."""
    model = SteeringModel(8.0, 1.0)
    ctl = AttitudeController("build", 8.0, cycle_s=0.5, target_inc_deg=31.0, target_azi_deg=84.0,
                             lookahead_m=10.0, integral_m=1e9)  # fmt: skip
    path = _kinematic_plant(ctl, model, 0.0, 30 * DEG, 84 * DEG, 30.0)
    err = 31.0 - np.rad2deg(path[:, 1])
    at = lambda s: float(np.interp(s, path[:, 0], err))  # noqa: E731
    assert at(10.0) == pytest.approx(np.exp(-1.0), rel=0.08)
    assert at(20.0) == pytest.approx(np.exp(-2.0), rel=0.15)
    assert err.min() > -1e-6  # no overshoot


def test_the_integral_holds_against_a_formation_with_no_steady_error():
    model = SteeringModel(8.0, 1.0, build_tendency_deg_per_30m=1.5, walk_deg_per_30m=0.5)
    p_only = AttitudeController("hold", 8.0, cycle_s=0.5, lookahead_m=5.0, integral_m=1e9)
    pi = AttitudeController("hold", 8.0, cycle_s=0.5, lookahead_m=5.0, integral_m=20.0)
    a = _kinematic_plant(p_only, model, 0.0, 35 * DEG, 84 * DEG, 300.0, delay_m=1.5)
    b = _kinematic_plant(pi, model, 0.0, 35 * DEG, 84 * DEG, 300.0, delay_m=1.5)
    # P only: a steady error of tendency x L (1.5 deg/30 m x 5 m = 0.25 deg)
    assert np.rad2deg(a[-1, 1]) - 35.0 == pytest.approx(1.5 / 30 * 5, rel=0.1)
    assert abs(np.rad2deg(b[-1, 1]) - 35.0) < 0.01  # PI: none
    assert abs(np.rad2deg(b[-1, 2]) - 84.0) < 0.02
    # on the way, the integral keeps the peak below P's steady error
    assert 0.1 < np.max(np.abs(np.rad2deg(b[:, 1]) - 35.0)) < 0.9 * 1.5 / 30 * 5


def test_a_build_at_a_planned_rate_reaches_the_target_without_overshoot():
    model = SteeringModel(8.0, 1.0)
    ctl = AttitudeController("build", 8.0, cycle_s=0.5, target_inc_deg=40.0, target_azi_deg=84.0,
                             rate_deg_per_30m=3.0)  # fmt: skip
    path = _kinematic_plant(ctl, model, 0.0, 10 * DEG, 84 * DEG, 400.0, delay_m=1.5)
    inc = np.rad2deg(path[:, 1])
    rate = np.diff(inc[:200]) / np.diff(path[:200, 0]) * 30.0
    assert np.median(rate) == pytest.approx(3.0, rel=0.01)  # the planned build rate, not the tool's 8
    assert inc[-1] == pytest.approx(40.0, abs=0.01)
    assert inc.max() - 40.0 < 0.5


def test_the_controller_changes_its_command_only_when_a_cycle_starts():
    ctl = AttitudeController("build", 8.0, cycle_s=10.0, target_inc_deg=40.0, target_azi_deg=84.0)
    first = ctl.update(0.0, 0.0, 30 * DEG, 84 * DEG)
    assert ctl.update(9.9, 1.0, 39 * DEG, 84 * DEG) is first
    assert ctl.update(10.0, 2.0, 39.9 * DEG, 84 * DEG) is not first
    assert first.target_tf_deg == pytest.approx(0.0) and first.ratio == 1.0  # 10 deg low: build, full
    turn = AttitudeController("build", 8.0, cycle_s=1.0, target_inc_deg=30.0, target_azi_deg=100.0)
    assert turn.update(0.0, 0.0, 30 * DEG, 84 * DEG).target_tf_deg == pytest.approx(90.0)  # right
    left = AttitudeController("build", 8.0, cycle_s=1.0, target_inc_deg=30.0, target_azi_deg=350.0)
    assert left.update(0.0, 0.0, 30 * DEG, 10 * DEG).target_tf_deg == pytest.approx(270.0)  # across north


def test_near_vertical_the_controller_leaves_the_azimuth_alone():
    ctl = AttitudeController("build", 8.0, cycle_s=1.0, target_inc_deg=2.0, target_azi_deg=90.0)
    cmd = ctl.update(0.0, 0.0, 1 * DEG, 0.0)
    assert cmd.target_tf_deg == pytest.approx(0.0)


def test_rotation_conventions_agree_with_scipy():
    r = hole_rotation(30 * DEG, 84 * DEG)
    ref = Rotation.from_euler("ZY", [84, 30], degrees=True)
    np.testing.assert_allclose(r.as_matrix(), ref.as_matrix(), atol=1e-15)


def test_closed_form_quaternions_agree_with_scipy():
    from rssbench.sim.borehole import hole_quat, quat_rotvec_between, rotate_to_frame

    rng = np.random.default_rng(3)
    for inc, azi in rng.uniform([0.0, -1.0], [np.pi, 7.0], size=(50, 2)):
        ref = hole_rotation(inc, azi)
        q = hole_quat(inc, azi)
        assert (Rotation.from_quat(q, scalar_first=True).inv() * ref).magnitude() < 1e-12
        other = hole_rotation(inc + 0.01, azi - 0.02)
        q2 = hole_quat(inc + 0.01, azi - 0.02)
        np.testing.assert_allclose(quat_rotvec_between(q, q2), (ref.inv() * other).as_rotvec(), atol=1e-12)
        v = rng.normal(size=3)
        np.testing.assert_allclose(rotate_to_frame(q, v), ref.inv().apply(v), atol=1e-12)
