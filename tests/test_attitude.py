"""Attitude conversions against scipy's Rotation (the oracle), plus round trips with hypothesis."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from rssbench.filter.geometry import attitude as att

RNG_SEED = 20150157
N = 2000


@pytest.fixture(scope="module")
def rotations() -> Rotation:
    return Rotation.random(N, random_state=RNG_SEED)


def canon(q):
    q = np.asarray(q)
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)


def test_quat_to_dcm_matches_scipy(rotations):
    q = rotations.as_quat(scalar_first=True)
    np.testing.assert_allclose(att.quat_to_dcm(q), rotations.as_matrix(), atol=1e-15)


def test_dcm_to_quat_matches_scipy(rotations):
    q = canon(rotations.as_quat(scalar_first=True))
    np.testing.assert_allclose(att.dcm_to_quat(rotations.as_matrix()), q, atol=1e-15)


def test_dcm_to_quat_near_180_degrees():
    # trace close to -1: the branches of Shepperd's method that avoid dividing by 1 + trace
    rv = np.array([[np.pi, 0, 0], [0, np.pi - 1e-9, 0], [0, 0, -np.pi + 1e-12], [1, 1, 1]]) / np.array(
        [[1], [1], [1], [np.sqrt(3) / np.pi]]
    )
    r = Rotation.from_rotvec(rv)
    got = att.dcm_to_quat(r.as_matrix())
    np.testing.assert_allclose(np.abs(np.sum(got * r.as_quat(scalar_first=True), axis=1)), 1.0, atol=1e-14)


def test_hamilton_product_is_rotation_composition(rotations):
    p = Rotation.random(N, random_state=RNG_SEED + 1)
    got = att.quat_multiply(p.as_quat(scalar_first=True), rotations.as_quat(scalar_first=True))
    np.testing.assert_allclose(canon(got), canon((p * rotations).as_quat(scalar_first=True)), atol=1e-15)


def test_conjugate_is_inverse(rotations):
    q = rotations.as_quat(scalar_first=True)
    np.testing.assert_allclose(
        canon(att.quat_conjugate(q)), canon(rotations.inv().as_quat(scalar_first=True)), atol=1e-15
    )


def test_rotate_to_nav_and_body(rotations):
    q = rotations.as_quat(scalar_first=True)
    v = np.random.default_rng(1).normal(size=(N, 3))
    np.testing.assert_allclose(att.rotate_to_nav(q, v), rotations.apply(v), atol=1e-13)
    np.testing.assert_allclose(att.rotate_to_body(q, v), rotations.inv().apply(v), atol=1e-13)


def test_paper_euler_zyx_eq7_corrected_matches_scipy(rotations):
    b1, b2, b3 = rotations.as_euler("ZYX").T  # intrinsic z-y-x: Rz(b1) Ry(b2) Rx(b3)
    q = att.euler_zyx_to_quat(b1, b2, b3)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(canon(q), canon(rotations.as_quat(scalar_first=True)), atol=1e-15)
    got = np.column_stack(att.quat_to_euler_zyx(q))
    np.testing.assert_allclose(got, np.column_stack([b1, b2, b3]), atol=1e-9)


def test_eq7_as_printed_is_not_a_unit_quaternion():
    """The misprint we correct: without sin(b3/2) in q0, |q| != 1 for a general attitude."""
    b1, b2, b3 = 0.7, 0.4, 1.1
    h1, h2, h3 = b1 / 2, b2 / 2, b3 / 2
    q0_printed = np.cos(h3) * np.cos(h2) * np.cos(h1) + np.sin(h2) * np.sin(h1)
    q = att.euler_zyx_to_quat(b1, b2, b3)
    assert abs(np.linalg.norm(np.r_[q0_printed, q[1:]]) - 1.0) > 1e-2
    assert abs(np.linalg.norm(q) - 1.0) < 1e-15


def test_paper_T_euler_form_equals_quaternion_form(rotations):
    b1, b2, b3 = rotations.as_euler("ZYX").T
    t_euler = att.paper_T_euler(b1, b2, b3)
    t_quat = att.paper_T_quaternion(rotations.as_quat(scalar_first=True))
    np.testing.assert_allclose(t_euler, t_quat, atol=1e-15)
    # T maps NED vectors into the tool frame: it is C_nb transposed.
    np.testing.assert_allclose(t_quat, np.swapaxes(rotations.as_matrix(), 1, 2), atol=1e-15)


def test_survey_angles_match_scipy_zyz(rotations):
    q = rotations.as_quat(scalar_first=True)
    a, i, t = att.quat_to_survey(q)
    ref = Rotation.from_euler("ZYZ", np.column_stack([a, i, t]))
    np.testing.assert_allclose(canon(ref.as_quat(scalar_first=True)), canon(q), atol=1e-13)
    assert np.all((a >= 0) & (a < 2 * np.pi) & (t >= 0) & (t < 2 * np.pi) & (i >= 0) & (i <= np.pi))
    np.testing.assert_allclose(canon(att.survey_to_quat(a, i, t)), canon(q), atol=1e-13)


def test_survey_convention_high_side_and_north():
    # A = 0, I = 30 deg, T = 0: tool axis north and down; tool x axis toward the high side (up).
    c = att.quat_to_dcm(att.survey_to_quat(0.0, np.deg2rad(30), 0.0))
    np.testing.assert_allclose(c[:, 2], [np.sin(np.deg2rad(30)), 0, np.cos(np.deg2rad(30))], atol=1e-15)
    assert c[2, 0] < 0  # x has an upward (negative down) component: high side
    # A = 90 deg: tool axis points east.
    c = att.quat_to_dcm(att.survey_to_quat(np.pi / 2, np.deg2rad(30), 0.0))
    assert c[1, 2] > 0.49


def test_quat_to_survey_vertical_folds_toolface_into_azimuth():
    q = att.survey_to_quat(np.deg2rad(40), 0.0, np.deg2rad(25))
    a, i, t = att.quat_to_survey(q)
    assert i == pytest.approx(0.0, abs=1e-12)
    assert t == 0.0
    assert np.rad2deg(a) == pytest.approx(65.0, abs=1e-9)


def test_rotvec_round_trip(rotations):
    q = rotations.as_quat(scalar_first=True)
    np.testing.assert_allclose(att.quat_to_rotvec(q), rotations.as_rotvec(), atol=1e-12)
    np.testing.assert_allclose(canon(att.rotvec_to_quat(rotations.as_rotvec())), canon(q), atol=1e-14)
    tiny = np.array([[1e-10, -2e-10, 3e-11]])
    np.testing.assert_allclose(
        att.rotvec_to_quat(tiny), Rotation.from_rotvec(tiny).as_quat(scalar_first=True), atol=1e-18
    )


def test_gravity_body_is_eq12_and_C_transpose_g(rotations):
    q = rotations.as_quat(scalar_first=True)
    np.testing.assert_allclose(att.gravity_body(q, 9.78), rotations.inv().apply([0, 0, 9.78]), atol=1e-13)


def test_kinematics_integrate_to_the_exact_rotation():
    """dq/dt = A(w) q / 2 integrated numerically equals q0 ⊗ exp(w t / 2) (scipy oracle)."""
    q0 = Rotation.from_euler("ZYZ", [0.3, 0.5, 1.0])
    w = np.array([0.2, -0.4, 3.0])

    def rhs(_t, q):
        return 0.5 * att.omega_matrix(w) @ q

    sol = solve_ivp(rhs, (0, 2.0), q0.as_quat(scalar_first=True), rtol=1e-11, atol=1e-12)
    exact = (q0 * Rotation.from_rotvec(w * 2.0)).as_quat(scalar_first=True)
    np.testing.assert_allclose(canon(sol.y[:, -1]), canon(exact), atol=1e-8)
    # The same right-hand side through quat_derivative
    np.testing.assert_allclose(
        att.quat_derivative(q0.as_quat(scalar_first=True), w),
        rhs(0, q0.as_quat(scalar_first=True)),
        atol=1e-15,
    )


def test_earth_rate_ned_vertical_component_points_up():
    w = att.earth_rate_ned(np.deg2rad(36.0), 1.0)
    assert w[2] < 0  # NED z is down; the earth's axis points up out of the northern hemisphere
    np.testing.assert_allclose(np.linalg.norm(w), 1.0)
    np.testing.assert_allclose(np.arctan2(-w[2], w[0]), np.deg2rad(36.0))


def test_wrap_pi():
    np.testing.assert_allclose(
        att.wrap_pi([3 * np.pi / 2, -3 * np.pi / 2, 0.1]), [-np.pi / 2, np.pi / 2, 0.1]
    )


finite_angle = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
        lambda v: np.linalg.norm(v) > 1e-3
    )
)
def test_hypothesis_quat_dcm_round_trip(v):
    q = att.quat_normalize(v)
    back = att.dcm_to_quat(att.quat_to_dcm(q))
    # q and -q are one rotation; at q0 = 0 either sign is canonical
    assert abs(abs(float(back @ q)) - 1.0) < 1e-13
    if abs(q[0]) > 1e-6:
        np.testing.assert_allclose(back, q, atol=1e-13)


@settings(max_examples=300, deadline=None)
@given(finite_angle, st.floats(0.01, np.pi - 0.01), finite_angle)
def test_hypothesis_survey_round_trip(a, i, t):
    q = att.survey_to_quat(a, i, t)
    a2, i2, t2 = att.quat_to_survey(q)
    assert abs(att.wrap_pi(a2 - a)) < 1e-9
    assert abs(i2 - i) < 1e-9
    assert abs(att.wrap_pi(t2 - t)) < 1e-9


@settings(max_examples=300, deadline=None)
@given(finite_angle, st.floats(-1.5, 1.5), finite_angle)
def test_hypothesis_euler_round_trip(b1, b2, b3):
    q = att.euler_zyx_to_quat(b1, b2, b3)
    r1, r2, r3 = att.quat_to_euler_zyx(q)
    assert abs(att.wrap_pi(r1 - b1)) < 1e-8
    assert abs(r2 - b2) < 1e-8
    assert abs(att.wrap_pi(r3 - b3)) < 1e-8
