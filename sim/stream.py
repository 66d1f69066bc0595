"""The data contract: columnar sensor streams, single frames and the quality flags.

A :class:`SensorStream` is what a simulator writes and a file reader returns; a
:class:`SensorFrame` is one row of it, what a CAN decoder yields. Every filter consumes both.
Accelerometer values use the gravity convention: at rest the reading is ``C_nb^T [0, 0, g]``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rssbench.errors import InputError

Array = NDArray[np.float64]


#: a time step longer than this many nominal sample intervals is a gap (flagged ``Quality.GAP``)
GAP_FACTOR = 3.0


#: the stream meta keys of the sensors' full scales (a reading at or beyond one is saturated):
#: each one number (every axis) or three, the x, y and z axes' (tool axes)
RANGE_KEYS = {"accel": "accel_range_mps2", "mag": "mag_range_nT", "gyro": "gyro_range_rps"}


def range_expected(value: Any, hi: float, unit: str = "", axes: str = "x, y, z") -> str | None:
    """None where ``value`` is a full scale a reader accepts, else what was expected (for the
    reader's one-line :class:`~rssbench.errors.InputError`, which names the key and the value).

    A full scale is one number, 0 to ``hi`` (0: unknown), for every axis, or a list of three
    numbers, each above 0 and at most ``hi``, for the x, y and z axes (``axes``: how the
    message names them)."""
    unit = f" {unit}" if unit else ""

    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    if isinstance(value, (list, tuple)):
        if len(value) == 3 and all(number(v) and 0 < v <= hi for v in value):
            return None
        return f"expected 3 numbers ({axes}), each above 0 and at most {hi:g}{unit}, or one number"
    if number(value) and 0 <= value <= hi:
        return None
    return f"expected a number 0 to {hi:g}{unit}"


class Quality(enum.IntFlag):
    """Bit flags of an attitude estimate (the ``quality`` output column). 0 means all good."""

    OK = 0
    #: a reading of the sample had a non-finite value, or (rss-ukf, rss-rts) the accelerometer's
    #: was under ``MIN_ACCEL_MPS2`` (a dead sensor's zeros): that sensor not used in this sample
    #: (a magnetometer or gyro read at a lower rate, NaN between: the others still update; no
    #: accelerometer: prediction only)
    MISSING = 1
    NEAR_VERTICAL = 2  #: gravity toolface undefined; the toolface reported is magnetic
    AZIMUTH_ILL_CONDITIONED = 4  #: near vertical or near horizontal east-west
    NO_MAGNETOMETER = 8  #: no magnetometer: azimuth unknown (a finite placeholder, sigma pi)
    SATURATED = 16  #: a sensor axis at its range limit
    GATED = 32  #: the measurement was rejected by the innovation gate
    SETTLING = 64  #: the filter has not yet converged (inside its settle time)
    MAG_DISTURBED = 128  #: magnetometer far from the reference field (total or dip): not used
    GAP = 256  #: more than ``GAP_FACTOR`` nominal intervals since the previous sample, or time ran
    #: backwards (that sample is then not used at all)


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """One sample: what a live source (CAN decoder, simulator step) hands to ``filter.step``."""

    t_s: float
    accel_mps2: Array
    mag_nT: Array | None = None
    gyro_rps: Array | None = None
    rpm: float | None = None


@dataclass(frozen=True)
class Truth:
    """Ground truth of a stream, where known. ``azi_rad`` is true (geographic) azimuth."""

    q_nb: Array
    inc_rad: Array
    azi_rad: Array
    tf_rad: Array
    extra: dict[str, Array] = field(default_factory=dict)


def first_non_increasing(t: Array) -> int | None:
    """Index of the first sample whose time is not after the previous one (NaN counts), or None."""
    bad = np.flatnonzero(~(np.diff(t) > 0.0))
    return int(bad[0]) + 1 if bad.size else None


def _check_array(name: str, value: Any, shape: tuple[int, ...]) -> Array:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise InputError(f"stream field {name}: shape {arr.shape}, expected {shape}")
    return arr


@dataclass(frozen=True)
class SensorStream:
    """Columnar sensor data: ``t_s (N,)``, ``accel_mps2 (N, 3)`` and optional channels.

    ``meta`` carries the sample rate, the scenario, the seed, the earth model (``g_mps2``,
    ``latitude_deg``, ``declination_deg``) and units, as far as they are known.
    """

    t_s: Array
    accel_mps2: Array
    mag_nT: Array | None = None
    gyro_rps: Array | None = None
    rpm: Array | None = None
    truth: Truth | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64)
        if t.ndim != 1:
            raise InputError(f"stream field t_s: shape {t.shape}, expected (N,)")
        n = t.shape[0]
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "accel_mps2", _check_array("accel_mps2", self.accel_mps2, (n, 3)))
        for name, shape in (("mag_nT", (n, 3)), ("gyro_rps", (n, 3)), ("rpm", (n,))):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _check_array(name, value, shape))
        i = first_non_increasing(t)
        if i is not None:
            raise InputError(
                f"stream field t_s: sample {i} has t_s={float(t[i])!r} after {float(t[i - 1])!r}, "
                "expected strictly increasing time"
            )

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def dt_s(self) -> float:
        """Median sample interval (the nominal filter step)."""
        if len(self) < 2:
            return float(self.meta.get("dt_s", 0.0))
        return float(np.median(np.diff(self.t_s)))

    def frame(self, i: int) -> SensorFrame:
        """Row ``i`` as a :class:`SensorFrame` (views, no copies)."""
        return SensorFrame(
            t_s=float(self.t_s[i]),
            accel_mps2=self.accel_mps2[i],
            mag_nT=None if self.mag_nT is None else self.mag_nT[i],
            gyro_rps=None if self.gyro_rps is None else self.gyro_rps[i],
            rpm=None if self.rpm is None else float(self.rpm[i]),
        )

    def frames(self):
        """Iterate over the rows as frames, in time order."""
        for i in range(len(self)):
            yield self.frame(i)
