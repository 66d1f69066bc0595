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

This module imports nothing from ``rssbench.filter``: the attitude conversions are scipy's.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import io as sio
from scipy.spatial.transform import Rotation

from rssbench.errors import InputError
from rssbench.sim.angles import turn_angle
from rssbench.sim.stream import SensorStream, Truth

Array = NDArray[np.float64]

#: ``q`` rotating ENU vectors into NED
Q_NED_ENU = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])

#: the TU Berlin, where the trials were recorded (for the earth rate)
BERLIN_LATITUDE_DEG = 52.51

FIELDS = ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement", "sampling_rate")


def truth_attitude(q_opt: Array) -> tuple[Array, Array, Array, Array]:
    """The optical truth (IMU to ENU, ``[w, x, y, z]``) as ``q_nb`` (IMU to NED, scalar part
    non-negative) and its survey angles ``(A, I, T)`` (``C_nb = Rz(A) Ry(I) Rz(T)``: scipy's
    intrinsic ``ZYZ`` Euler angles; ``A, T`` in ``[0, 2 pi)``; at ``I = 0`` or ``pi`` scipy puts
    the whole turn in ``A``). Rows where the cameras lost the markers (NaN) stay NaN."""
    n = q_opt.shape[0]
    ok = np.all(np.isfinite(q_opt), axis=1)
    q_nb, angles = np.full((n, 4), np.nan), np.full((n, 3), np.nan)
    r = Rotation.from_quat(Q_NED_ENU, scalar_first=True) * Rotation.from_quat(q_opt[ok], scalar_first=True)
    q_nb[ok] = r.as_quat(canonical=True, scalar_first=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # gimbal lock at I = 0 or pi: T = 0, as said
        angles[ok] = r.as_euler("ZYZ")
    azi, inc, tf = angles.T
    return q_nb, turn_angle(azi), inc, turn_angle(tf)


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
    q_nb, azi, inc, tf = truth_attitude(q_opt)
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
