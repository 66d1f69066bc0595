"""Angles in one turn, ``[0, 2 pi)``: the data contract's azimuths and toolfaces.

``np.mod(x, 2 pi)`` (and Python's ``x % (2 pi)``, bit-equal to it) of a negative ``x`` no larger
than half an ulp of ``2 pi`` (about 4.4e-16) is ``2 pi`` itself: the exact result ``2 pi - |x|``
rounds up (``np.mod(-1e-17, 2 pi) == 2 pi``). An azimuth that should read 0 then reads 360 deg,
and two computations that differ by one ulp on either side of 0 (a compiled kernel and its
oracle) read 0 and 360. :func:`turn_angle` makes that case 0 and is ``np.mod`` everywhere else.
The filters' survey angles (``rssbench.filter.geometry.attitude``, which re-exports it, and the
compiled twin in ``rssbench.filter.kernels.core``), the simulator's truth columns, its borehole's
azimuth and its steering command take it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

TWO_PI = 2.0 * math.pi


def turn_angle(x: ArrayLike, turn: float = TWO_PI) -> NDArray[np.float64]:
    """``x`` in ``[0, turn)`` (radians, or ``turn=360.0`` for degrees): ``np.mod(x, turn)``, its
    round-up to ``turn`` itself 0. NaN stays NaN; a scalar for a scalar, as ``np.mod``."""
    r = np.mod(np.asarray(x, dtype=np.float64), turn)
    return np.where(r >= turn, 0.0, r)[()]


def turn_float(x: float, turn: float = TWO_PI) -> float:
    """:func:`turn_angle` of one Python float, as a float (the simulator's per-step path)."""
    r = x % turn
    return 0.0 if r >= turn else r
