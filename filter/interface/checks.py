"""Checks of a stream that do not stop the filters but that a user must hear about."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: the tri-cone bit's mesh excitation is at this multiple of the rotary frequency
MESH_LOBES = 3.0


def mesh_alias_warning(
    rpm: NDArray[np.float64] | None, sample_rate_hz: float, lobes: float = MESH_LOBES
) -> str | None:
    """A one-line warning when the bit's mesh vibration (``lobes`` x the rotary frequency, at the
    95th percentile of ``rpm``) lies above the Nyquist frequency of the samples, or None.

    Sampled without an adequate anti-alias filter, a vibration at ``f`` appears at
    ``|f - k fs|`` (``k`` the nearest whole number): close to 0 Hz it is indistinguishable from an
    attitude change, and no filter downstream can take it out again.
    """
    if rpm is None or not sample_rate_hz > 0:
        return None
    finite = np.asarray(rpm, dtype=float)
    finite = np.abs(finite[np.isfinite(finite)])
    if finite.size == 0:
        return None
    r = float(np.percentile(finite, 95))
    f = lobes * r / 60.0
    nyquist = 0.5 * sample_rate_hz
    if f <= nyquist:
        return None
    alias = abs(f - round(f / sample_rate_hz) * sample_rate_hz)
    return (
        f"rpm {r:.0f}: the bit's mesh vibration at {f:.1f} Hz ({lobes:g} x rotary) is above the "
        f"{nyquist:.1f} Hz Nyquist frequency of {sample_rate_hz:.4g} Hz samples; unless the tool's "
        f"anti-alias filter removed it, it aliases to {alias:.2f} Hz"
    )
