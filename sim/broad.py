"""BROAD trials (Laidig et al. 2021, real IMU data with optical truth) as :class:`SensorStream`.

A trial file (MATLAB v5, in ``shared/data/broad`` beside the checkout; see its README) holds
``imu_gyr`` (rad/s), ``imu_acc`` (m/s^2, specific force), ``imu_mag`` (microtesla), all in the
IMU frame, the optical truth ``opt_quat`` (``[w, x, y, z]``, IMU to an ENU reference whose heading
is magnetic north; NaN where the cameras lost the markers), ``opt_pos``, ``movement`` and
``sampling_rate``.

Conversions to the project's conventions (ARCHITECTURE.md): the IMU's axes are the tool's axes;
the accelerometer becomes the gravity convention (``G = -specific force``); the magnetometer nT;
the truth quaternion ``q_nb = Q_NED_ENU ⊗ q_opt`` (ENU to NED: x and y swapped, z negated, a half
turn about (1, 1, 0)/sqrt 2), and its survey angles (``C_nb = Rz(A) Ry(I) Rz(T)``). The truth's
azimuth is referred to the reference's north, which is magnetic: the meta's ``declination_deg`` is
0 so that filters report azimuth in that same north. ``truth.extra`` keeps ``movement`` (1.0
where the benchmark scores a sample) and the optical position; NaN truth stays NaN.

This module imports nothing from ``rssbench.filter`` (the survey angles are computed here).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import io as sio

from rssbench.errors import InputError
from rssbench.sim.stream import SensorStream, Truth

Array = NDArray[np.float64]

#: ``q`` rotating ENU vectors into NED
Q_NED_ENU = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])

#: the TU Berlin, where the trials were recorded (for the earth rate)
BERLIN_LATITUDE_DEG = 52.51

FIELDS = ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement", "sampling_rate")


def hamilton(p: Array, q: Array) -> Array:
    """Hamilton product ``p ⊗ q`` of ``(..., 4)`` scalar-first quaternions."""
    p, q = np.broadcast_arrays(np.asarray(p, float), np.asarray(q, float))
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


def survey_angles(q_nb: Array) -> tuple[Array, Array, Array]:
    """``(A, I, T)`` of ``q_nb`` (``C_nb = Rz(A) Ry(I) Rz(T)``): ``A, T`` in ``[0, 2 pi)``, ``I`` in
    ``[0, pi]``; at ``I = 0`` or ``pi`` only one combination is defined, returned as ``A``, ``T = 0``.
    NaN rows stay NaN."""
    q = np.asarray(q_nb, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    # Third column (the tool axis in NED) and third row of C_nb.
    c02, c12, c22 = 2 * (x * z + w * y), 2 * (y * z - w * x), w * w - x * x - y * y + z * z
    c20, c21 = 2 * (x * z - w * y), 2 * (y * z + w * x)
    c00, c10 = w * w + x * x - y * y - z * z, 2 * (x * y + w * z)
    s_i = np.hypot(c02, c12)
    inc = np.arctan2(s_i, c22)
    degenerate = s_i < 1e-12
    azi = np.where(degenerate, np.arctan2(c10, c00), np.arctan2(c12, c02))
    tf = np.where(degenerate, 0.0, np.arctan2(c21, -c20))
    return np.mod(azi, 2 * np.pi), inc, np.mod(tf, 2 * np.pi)


def read_broad(path: str | Path) -> SensorStream:
    """One BROAD trial as a stream in the project's conventions (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file, expected a BROAD trial (.mat)")
    try:
        d = sio.loadmat(path)
    except (ValueError, OSError, NotImplementedError) as exc:
        raise InputError(f"{path}: cannot read as MATLAB v5: {exc}") from None
    missing = [k for k in FIELDS if k not in d]
    if missing:
        raise InputError(f"{path}: missing field {missing[0]}, expected {', '.join(FIELDS)}")
    fs = float(np.asarray(d["sampling_rate"]).squeeze())
    gyr = np.asarray(d["imu_gyr"], dtype=np.float64)
    n = gyr.shape[0]
    for key, width in (("imu_gyr", 3), ("imu_acc", 3), ("imu_mag", 3), ("opt_quat", 4)):
        if np.shape(d[key]) != (n, width):
            raise InputError(f"{path}: field {key}: shape {np.shape(d[key])}, expected ({n}, {width})")
    movement = np.asarray(d["movement"]).reshape(-1).astype(np.float64)
    if movement.shape != (n,):
        raise InputError(f"{path}: field movement: {movement.shape[0]} samples, expected {n}")
    q_opt = np.asarray(d["opt_quat"], dtype=np.float64)
    q_nb = hamilton(Q_NED_ENU, q_opt)
    q_nb = np.where(q_nb[:, :1] < 0.0, -q_nb, q_nb)  # the scalar part non-negative (NaN stays NaN)
    azi, inc, tf = survey_angles(q_nb)
    extra = {"movement": movement}
    if "opt_pos" in d and np.shape(d["opt_pos"]) == (n, 3):
        # ENU metres to NED metres, one column each (what a stream file can hold)
        pos = np.asarray(d["opt_pos"], dtype=np.float64)
        extra.update({"opt_n_m": pos[:, 1], "opt_e_m": pos[:, 0], "opt_d_m": -pos[:, 2]})
    truth = Truth(q_nb=q_nb, inc_rad=inc, azi_rad=azi, tf_rad=tf, extra=extra)
    meta = {
        "source": str(path),
        "trial": path.stem,
        "dataset": "BROAD (Laidig et al. 2021, CC BY 4.0)",
        "sample_rate_hz": fs,
        "dt_s": 1.0 / fs,
        # The reference's heading is magnetic north: declination 0 makes "true" that north.
        "declination_deg": 0.0,
        "latitude_deg": BERLIN_LATITUDE_DEG,
        "north": "magnetic (the optical reference's ENU)",
    }
    return SensorStream(
        t_s=np.arange(n) / fs,
        accel_mps2=-np.asarray(d["imu_acc"], dtype=np.float64),
        mag_nT=np.asarray(d["imu_mag"], dtype=np.float64) * 1000.0,
        gyro_rps=gyr,
        truth=truth,
        meta=meta,
    )
