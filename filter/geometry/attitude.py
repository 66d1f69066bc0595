"""Quaternion, rotation-matrix, Euler and survey-angle conversions, vectorised over ``(..., 4)``.

Conventions (pinned by round-trip tests against ``scipy.spatial.transform.Rotation``):

- ``q_nb = [q0, q1, q2, q3]``: unit quaternion, scalar first, Hamilton product, rotating tool-frame
  (body) vectors into NED: ``v_n = C_nb(q) v_b``.
- The paper's matrix ``T`` of eq. (6) maps NED vectors into the tool frame: ``T = C_nb^T = C_bn``.
- The paper's Z-Y-X Euler angles: ``b1`` about z (yaw), ``b2`` about y (pitch), ``b3`` about x
  (roll), ``C_nb = Rz(b1) Ry(b2) Rx(b3)``.
- Survey angles: azimuth ``A``, inclination ``I``, toolface ``T``, ``C_nb = Rz(A) Ry(I) Rz(T)``.

Angles are radians. Functions accept any leading shape and never loop in Python.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rssbench.sim.angles import TWO_PI, turn_angle  # (the survey angles' one turn: sim/angles.py)

Array = NDArray[np.float64]


def _f(x: ArrayLike) -> Array:
    return np.asarray(x, dtype=np.float64)


def quat_normalize(q: ArrayLike) -> Array:
    """Unit quaternion with a non-negative scalar part (the canonical one of ``q`` and ``-q``)."""
    q = _f(q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_conjugate(q: ArrayLike) -> Array:
    """Conjugate ``[q0, -q1, -q2, -q3]``: the inverse rotation of a unit quaternion."""
    q = _f(q)
    return np.concatenate([q[..., :1], -q[..., 1:]], axis=-1)


def quat_multiply(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p ⊗ q`` (rotation ``q`` first, then ``p``)."""
    p, q = np.broadcast_arrays(_f(p), _f(q))
    p0, p1, p2, p3 = np.moveaxis(p, -1, 0)
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
            p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
            p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
            p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0,
        ],
        axis=-1,
    )


def quat_to_dcm(q: ArrayLike) -> Array:
    """Rotation matrix ``C_nb`` (body to NED) of ``q_nb``; shape ``(..., 3, 3)``.

    ``q`` is used as given (no normalisation), so a non-unit quaternion gives ``|q|^2`` times a
    rotation, exactly as the paper's quadratic form of ``T`` does.
    """
    q = _f(q)
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    c = np.empty((*q.shape[:-1], 3, 3))
    c[..., 0, 0] = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    c[..., 0, 1] = 2.0 * (q1 * q2 - q0 * q3)
    c[..., 0, 2] = 2.0 * (q1 * q3 + q0 * q2)
    c[..., 1, 0] = 2.0 * (q1 * q2 + q0 * q3)
    c[..., 1, 1] = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
    c[..., 1, 2] = 2.0 * (q2 * q3 - q0 * q1)
    c[..., 2, 0] = 2.0 * (q1 * q3 - q0 * q2)
    c[..., 2, 1] = 2.0 * (q2 * q3 + q0 * q1)
    c[..., 2, 2] = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    return c


def paper_T_quaternion(q: ArrayLike) -> Array:
    """The paper's ``T`` in quaternion form (section 2.2): NED to tool frame, ``T = C_nb^T``."""
    return np.swapaxes(quat_to_dcm(q), -1, -2)


def paper_T_euler(b1: ArrayLike, b2: ArrayLike, b3: ArrayLike) -> Array:
    """The paper's ``T`` of eq. (6): ``T = R1(b3) R2(b2) R3(b1)`` (passive elementary rotations)."""
    b1, b2, b3 = np.broadcast_arrays(_f(b1), _f(b2), _f(b3))
    c1, s1, c2, s2, c3, s3 = np.cos(b1), np.sin(b1), np.cos(b2), np.sin(b2), np.cos(b3), np.sin(b3)
    t = np.empty((*b1.shape, 3, 3))
    # Product of the three matrices of eq. (6), written out.
    t[..., 0, 0] = c2 * c1
    t[..., 0, 1] = c2 * s1
    t[..., 0, 2] = -s2
    t[..., 1, 0] = s3 * s2 * c1 - c3 * s1
    t[..., 1, 1] = s3 * s2 * s1 + c3 * c1
    t[..., 1, 2] = s3 * c2
    t[..., 2, 0] = c3 * s2 * c1 + s3 * s1
    t[..., 2, 1] = c3 * s2 * s1 - s3 * c1
    t[..., 2, 2] = c3 * c2
    return t


def dcm_to_quat(c: ArrayLike) -> Array:
    """Unit quaternion ``q_nb`` (scalar part >= 0) of a rotation matrix ``C_nb``.

    Shepperd's method: of the four candidate formulas, each row uses the one whose pivot
    (``1 + trace`` or ``1 + 2 C_ii - trace``) is largest, so no division by a small number occurs.
    """
    c = _f(c)
    tr = c[..., 0, 0] + c[..., 1, 1] + c[..., 2, 2]
    pivots = np.stack([tr, c[..., 0, 0], c[..., 1, 1], c[..., 2, 2]], axis=-1)
    k = np.argmax(pivots, axis=-1)
    q = np.empty((*c.shape[:-2], 4))
    d = c[..., 2, 1] - c[..., 1, 2], c[..., 0, 2] - c[..., 2, 0], c[..., 1, 0] - c[..., 0, 1]
    s = c[..., 2, 1] + c[..., 1, 2], c[..., 0, 2] + c[..., 2, 0], c[..., 1, 0] + c[..., 0, 1]
    cands = [
        np.stack([1.0 + tr, d[0], d[1], d[2]], axis=-1),
        np.stack([d[0], 1.0 + 2.0 * c[..., 0, 0] - tr, s[2], s[1]], axis=-1),
        np.stack([d[1], s[2], 1.0 + 2.0 * c[..., 1, 1] - tr, s[0]], axis=-1),
        np.stack([d[2], s[1], s[0], 1.0 + 2.0 * c[..., 2, 2] - tr], axis=-1),
    ]
    for i, cand in enumerate(cands):
        np.copyto(q, cand, where=(k == i)[..., None])
    return quat_normalize(q)


def euler_zyx_to_quat(b1: ArrayLike, b2: ArrayLike, b3: ArrayLike) -> Array:
    """Eq. (7) with its q0 term corrected: Z-Y-X Euler angles to ``q_nb``.

    The paper prints ``q0 = c3 c2 c1 + s2 s1``; the ``sin(b3/2)`` factor of the second product is
    missing (without it ``|q| != 1``). The other three rows are as printed.
    """
    b1, b2, b3 = np.broadcast_arrays(_f(b1) / 2.0, _f(b2) / 2.0, _f(b3) / 2.0)
    c1, s1, c2, s2, c3, s3 = np.cos(b1), np.sin(b1), np.cos(b2), np.sin(b2), np.cos(b3), np.sin(b3)
    return np.stack(
        [
            c3 * c2 * c1 + s3 * s2 * s1,
            s3 * c2 * c1 - s2 * c3 * s1,
            c3 * s2 * c1 + c2 * s3 * s1,
            c3 * c2 * s1 - s2 * s3 * c1,
        ],
        axis=-1,
    )


def quat_to_euler_zyx(q: ArrayLike) -> tuple[Array, Array, Array]:
    """Inverse of :func:`euler_zyx_to_quat`: ``(b1, b2, b3)`` with ``b2`` in ``[-pi/2, pi/2]``."""
    c = quat_to_dcm(quat_normalize(q))
    b1 = np.arctan2(c[..., 1, 0], c[..., 0, 0])
    b2 = np.arcsin(np.clip(-c[..., 2, 0], -1.0, 1.0))
    b3 = np.arctan2(c[..., 2, 1], c[..., 2, 2])
    return b1, b2, b3


def survey_to_quat(azi: ArrayLike, inc: ArrayLike, tf: ArrayLike) -> Array:
    """``q_nb`` of survey angles: ``C_nb = Rz(A) Ry(I) Rz(T)``.

    Closed form of the product of the three half-angle quaternions
    ``[cos(A/2), 0, 0, sin(A/2)] ⊗ [cos(I/2), 0, sin(I/2), 0] ⊗ [cos(T/2), 0, 0, sin(T/2)]``.
    """
    a, i, t = np.broadcast_arrays(_f(azi) / 2.0, _f(inc) / 2.0, _f(tf) / 2.0)
    ci, si = np.cos(i), np.sin(i)
    sum_, dif = a + t, a - t
    q = np.stack([ci * np.cos(sum_), -si * np.sin(dif), si * np.cos(dif), ci * np.sin(sum_)], axis=-1)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_to_survey(q: ArrayLike) -> tuple[Array, Array, Array]:
    """Survey angles ``(A, I, T)`` of ``q_nb``; ``A`` and ``T`` in ``[0, 2 pi)``, ``I`` in ``[0, pi]``.

    The tool axis in NED is the third column of ``C_nb`` (``[sinI cosA, sinI sinA, cosI]``); the
    toolface comes from the third row (``[-sinI cosT, sinI sinT, cosI]``). At ``I = 0`` only
    ``A + T`` is defined: it is returned as ``A`` with ``T = 0``.
    """
    c = quat_to_dcm(quat_normalize(q))
    s_i = np.hypot(c[..., 0, 2], c[..., 1, 2])
    inc = np.arctan2(s_i, c[..., 2, 2])
    degenerate = s_i < 1e-12
    azi = np.where(degenerate, np.arctan2(c[..., 1, 0], c[..., 0, 0]), np.arctan2(c[..., 1, 2], c[..., 0, 2]))
    tf = np.where(degenerate, 0.0, np.arctan2(c[..., 2, 1], -c[..., 2, 0]))
    return turn_angle(azi), inc, turn_angle(tf)


def rotate_to_nav(q: ArrayLike, v_b: ArrayLike) -> Array:
    """``C_nb v_b``: a tool-frame vector expressed in NED."""
    return np.einsum("...ij,...j->...i", quat_to_dcm(q), _f(v_b))


def rotate_to_body(q: ArrayLike, v_n: ArrayLike) -> Array:
    """``C_nb^T v_n = T v_n``: a NED vector expressed in the tool frame."""
    return np.einsum("...ji,...j->...i", quat_to_dcm(q), _f(v_n))


def gravity_body(q: ArrayLike, g_mps2: float) -> Array:
    """Eq. (12), ``H(q) = T(q) [0, 0, g]``: the accelerometer reading at rest (gravity convention).

    Uses the quadratic form as printed, so it is exact for unit ``q`` and scales with ``|q|^2``.
    """
    q = _f(q)
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    return g_mps2 * np.stack(
        [2.0 * (q1 * q3 - q0 * q2), 2.0 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3],
        axis=-1,
    )


def omega_matrix(w: ArrayLike) -> Array:
    """The paper's matrix ``A(omega)`` of eq. (10), shape ``(..., 4, 4)``.

    ``A(w) q = q ⊗ [0, w]``. The kinematics are ``dq/dt = A q / 2``: the paper prints
    ``q' = A q`` without the factor 1/2 (see docs/paper.md); :func:`quat_derivative` applies it.
    """
    w = _f(w)
    wx, wy, wz = np.moveaxis(w, -1, 0)
    z = np.zeros_like(wx)
    return np.stack(
        [
            np.stack([z, -wx, -wy, -wz], axis=-1),
            np.stack([wx, z, wz, -wy], axis=-1),
            np.stack([wy, -wz, z, wx], axis=-1),
            np.stack([wz, wy, -wx, z], axis=-1),
        ],
        axis=-2,
    )


def quat_derivative(q: ArrayLike, w_b: ArrayLike) -> Array:
    """``dq_nb/dt = q ⊗ [0, w_b] / 2`` for the body rate ``w_b`` of the tool relative to NED."""
    q, w_b = _f(q), _f(w_b)
    zero = np.zeros((*w_b.shape[:-1], 1))
    return 0.5 * quat_multiply(q, np.concatenate([zero, w_b], axis=-1))


def rotvec_to_quat(r: ArrayLike) -> Array:
    """Quaternion ``[cos(|r|/2), sin(|r|/2) r/|r|]`` of a rotation vector (exact near ``r = 0``)."""
    r = _f(r)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(x/2)/x, with its Taylor series where x is tiny.
    k = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0), 0.5 - angle**2 / 48.0)
    return np.concatenate([np.cos(half), k * r], axis=-1)


def quat_to_rotvec(q: ArrayLike) -> Array:
    """Rotation vector (axis times angle, angle in ``[0, pi]``) of a unit quaternion."""
    q = quat_normalize(q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0 / q[..., :1])
    return k * v


def earth_rate_ned(latitude_rad: float, rate_rps: float) -> Array:
    """Earth rotation vector in NED at a latitude: ``[W cos(phi), 0, -W sin(phi)]``.

    The paper's eq. (10) prints ``+W sin(phi)`` for the third component, which is the up-axis
    sign; in NED (z down) the vertical component of the earth rate points up, hence the minus.
    """
    return np.array([rate_rps * np.cos(latitude_rad), 0.0, -rate_rps * np.sin(latitude_rad)])


def wrap_pi(x: ArrayLike) -> Array:
    """Wrap angles to ``[-pi, pi)``: the right form for angle differences."""
    return np.mod(_f(x) + np.pi, TWO_PI) - np.pi
