"""Checks of a stream that do not stop the filters but that a user must hear about."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from rssbench.sim.stream import SensorStream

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


#: a gyro whose rate explains the magnetometer's turn within this factor passes (a unit mix-up
#: is a factor of 9.5 at least: r/min)
GYRO_TURN_TOLERANCE = 2.0
#: the least turn (rad, summed over the samples) before the gyro is compared with the magnetometer,
#: and the least share of the magnetometer's steps the gyro's rate times one factor explains (R^2:
#: a still sensor's steps are its noise, which no factor explains, and it is not judged)
GYRO_CHECK_MIN_TURN_RAD = 1.0
GYRO_CHECK_MIN_R2 = 0.5
#: the steps are compared summed over windows of these many samples (the best fit's), each
#: window under this turn (rad: the small-angle relation), where the field's lever about the
#: gyro's axis is at least this (a field along the axis does not show the turn)
GYRO_WINDOWS = (1, 2, 5, 10, 20, 50)
GYRO_MAX_STEP_RAD = 0.3
GYRO_MIN_LEVER = 0.2
#: an accelerometer whose median magnitude is under the given gravity by more than this factor
#: reads in another unit or scale (vibration and a lever arm only lengthen the reading: by
#: Jensen, the mean of ``|g + v|`` is at least ``|g|`` for a zero-mean ``v``) ...
GRAVITY_TOLERANCE = 1.25
#: ... or over it by this factor: no vibration lasts at 20 g RMS (in mg or cm/s^2: 100 times)
ACCEL_TOO_LARGE = 20.0
#: the earth's field is 22,000-67,000 nT everywhere; a median beyond this is not one
MAX_EARTH_FIELD_NT = 200_000.0

#: (the ratio of measured to expected, the mix-up it points to), per sensor
_ACCEL_HINTS = ((1.0 / 9.80665, "in g? expected m/s^2"),)
_GYRO_HINTS = (
    (np.pi / 180.0, "rates in deg/s? expected rad/s"),
    (2.0 * np.pi / 60.0, "rates in r/min? expected rad/s"),
    (1.0e-3, "t_s in milliseconds? expected seconds"),
    (-1.0, "the gyro's sign or axes opposite to the magnetometer's?"),
)


def _hint(ratio: float, table: tuple[tuple[float, str], ...]) -> str:
    """The unit mix-up of ``table`` a ratio of measured to expected points to (within 30 %), or ''."""
    for r, hint in table:
        if r * ratio > 0 and 0.7 < ratio / r < 1.3:
            return f" ({hint})"
    return ""


def _rows(x: NDArray[np.float64] | None) -> NDArray[np.float64]:
    if x is None:
        return np.zeros((0, 3))
    x = np.asarray(x, dtype=float)
    return x[np.all(np.isfinite(x), axis=1)]


def sensor_warnings(
    t_s: NDArray[np.float64],
    accel_mps2: NDArray[np.float64],
    mag_nT: NDArray[np.float64] | None,
    gyro_rps: NDArray[np.float64] | None,
    meta: dict,
) -> list[str]:
    """One-line warnings when the readings contradict the units or conventions of the data
    contract or the site the user gave (a wrong unit, sign or axis is the commonest mistake with
    a tool's own log, and a filter cannot tell it from motion): the filters still run.

    - the accelerometer's median magnitude against the given gravity (``meta["g_mps2"]``), under
      it by a factor ``GRAVITY_TOLERANCE`` or over it by ``ACCEL_TOO_LARGE``;
    - the magnetometer's median magnitude under the ``MIN_FIELD_NT`` of a dead sensor or over
      ``MAX_EARTH_FIELD_NT``;
    - the dip the accelerometer and the magnetometer give together, ``asin <G . B / |G| |B|>``
      (gravity convention: ``G . B = g F sin(dip)``), of the opposite sign to the site's
      (``meta["dip_deg"]``, both beyond 10 deg): the accelerometer reads the specific force;
    - the gyro against the magnetometer's turn in the tool frame: a field fixed in the navigation
      frame turns as ``dm/dt = -w x (m - h)`` (``h`` a hard iron, solved for), so the
      least-squares factor ``k`` of :func:`_gyro_turn_factor` is 1 for a gyro in rad/s on a clock
      in seconds (a disturbance moves it by some per cent), ``pi / 180`` for one in deg/s,
      ``2 pi / 60`` in r/min, ``1e-3`` for ``t_s`` in milliseconds and -1 for a reversed gyro;
      outside a factor ``GYRO_TURN_TOLERANCE`` it is said. It is judged once the magnetometer has
      turned ``GYRO_CHECK_MIN_TURN_RAD`` (in windows of samples, each under
      ``GYRO_MAX_STEP_RAD``) and where one factor explains at least ``GYRO_CHECK_MIN_R2`` of its
      steps.
    """
    from rssbench.filter.interface.guard import MIN_ACCEL_MPS2, MIN_FIELD_NT

    out: list[str] = []
    a = _rows(accel_mps2)
    a_len = np.linalg.norm(a, axis=1)
    a_len = a_len[a_len >= MIN_ACCEL_MPS2]
    g = meta.get("g_mps2")
    if g and a_len.size:
        med = float(np.median(a_len))
        ratio = med / float(g)
        if ratio < 1.0 / GRAVITY_TOLERANCE or ratio > ACCEL_TOO_LARGE:
            hint = _hint(ratio, _ACCEL_HINTS) or (
                " (in mg or cm/s^2? expected m/s^2)" if ratio > ACCEL_TOO_LARGE else ""
            )
            out.append(
                f"accelerometer: median |a| {med:.4g} m/s^2 against the site's gravity {float(g):.4f} "
                f"m/s^2{hint or ' (a wrong unit or scale? expected m/s^2)'}"
            )
    m = _rows(mag_nT)
    if m.size:
        med = float(np.median(np.linalg.norm(m, axis=1)))
        if med < MIN_FIELD_NT or med > MAX_EARTH_FIELD_NT:
            hint = (
                " (in uT? expected nT)"
                if 10.0 < med < 100.0
                else " (in gauss? expected nT)"
                if 0.1 < med < 1.0
                else ""
            )
            limit = (
                f"under the {MIN_FIELD_NT:.0f} nT"
                if med < MIN_FIELD_NT
                else f"over the {MAX_EARTH_FIELD_NT:,.0f} nT"
            )
            verdict = "every sample taken for a dead sensor" if med < MIN_FIELD_NT else "not the earth field"
            out.append(f"magnetometer: median |B| {med:.4g} nT, {limit} of any earth field: {verdict}{hint}")
    both = np.all(np.isfinite(accel_mps2), axis=1)
    if mag_nT is not None:
        both &= np.all(np.isfinite(mag_nT), axis=1)
    dip = meta.get("dip_deg")
    if mag_nT is not None and dip is not None and abs(float(dip)) >= 10.0 and np.count_nonzero(both) >= 10:
        ga, gm = np.asarray(accel_mps2)[both], np.asarray(mag_nT)[both]
        c = np.einsum("ij,ij->i", ga, gm) / np.maximum(
            np.linalg.norm(ga, axis=1) * np.linalg.norm(gm, axis=1), 1e-300
        )
        seen = float(np.rad2deg(np.arcsin(np.clip(np.median(c), -1.0, 1.0))))
        if abs(seen) >= 10.0 and np.sign(seen) != np.sign(float(dip)):
            out.append(
                f"accelerometer: with the magnetometer it gives a dip of {seen:+.1f} deg against the "
                f"site's {float(dip):+.1f} deg: it reads the specific force (+g up at rest)? the "
                "contract is the gravity convention (a tool file's accelerometer.convention says which)"
            )
    if mag_nT is not None and gyro_rps is not None and len(t_s) > 2:
        k = _gyro_turn_factor(
            np.asarray(t_s, dtype=float), np.asarray(mag_nT, dtype=float), np.asarray(gyro_rps, dtype=float)
        )
        if k is not None and not 1.0 / GYRO_TURN_TOLERANCE < k < GYRO_TURN_TOLERANCE:
            out.append(
                f"gyro: the magnetometer turns {k:.3g} times as fast as the gyro's rate says"
                f"{_hint(k, _GYRO_HINTS) or ' (a wrong unit, axis or time base?)'}"
            )
    return out


def reading_warnings(
    t_s: NDArray[np.float64],
    accel_mps2: NDArray[np.float64],
    mag_nT: NDArray[np.float64] | None,
    gyro_rps: NDArray[np.float64] | None,
    rpm: NDArray[np.float64] | None,
    meta: dict,
    sample_rate_hz: float,
) -> list[str]:
    """Every warning of this module on a run of samples: the bit's mesh vibration aliasing
    (:func:`mesh_alias_warning`), then :func:`sensor_warnings`. What ``filter`` and ``compare``
    print for a file, ``hil run`` for a live tool's first samples and ``hil replay`` for a log."""
    warning = mesh_alias_warning(rpm, sample_rate_hz)
    return ([warning] if warning else []) + sensor_warnings(t_s, accel_mps2, mag_nT, gyro_rps, meta)


def stream_warnings(stream: SensorStream, sample_rate_hz: float) -> list[str]:
    """:func:`reading_warnings` of a :class:`~rssbench.sim.stream.SensorStream` and its meta."""
    return reading_warnings(
        stream.t_s, stream.accel_mps2, stream.mag_nT, stream.gyro_rps, stream.rpm, stream.meta, sample_rate_hz
    )


def _skew_sum(v: NDArray[np.float64], w: int) -> NDArray[np.float64]:
    """The sum over each window of ``w`` rows of ``v``'s cross-product matrices ``[v]x``: (n/w, 3, 3)."""
    s = v.reshape(-1, w, 3).sum(axis=1)
    out = np.zeros((s.shape[0], 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -s[:, 2], s[:, 1], -s[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = s[:, 2], -s[:, 1], s[:, 0]
    return out


def _gyro_turn_factor(
    t: NDArray[np.float64], mag: NDArray[np.float64], gyro: NDArray[np.float64]
) -> float | None:
    """The least-squares ``k`` of :func:`sensor_warnings`, or None where it cannot be judged.

    A hard iron ``h`` (a magnet on the sensor, the drill string's magnetisation) is fixed in the
    tool frame and does not turn: the reading ``m = C_bn B + h`` moves as ``dm/dt = -w x (m - h)``.
    So ``m_(i+1) - m_i = k p_i + (w_i dt_i) x c`` with ``p_i = -(w_i x m_i) dt_i`` is solved for
    ``k`` and ``c = k h`` together (a 2 cm magnet on a hand-held board otherwise reads as a gyro
    0.7 times too fast). The steps are summed over windows of ``W`` consecutive samples, for each
    ``W`` of ``GYRO_WINDOWS``, and the ``W`` whose fit explains most of the magnetometer's steps
    (R^2) is taken: a hand-held sensor's single steps are mostly its magnetometer's noise, a
    window's are its turn, while a spinning tool turns too far in a long window. A window counts
    where every step in it is usable and it turned less than ``GYRO_MAX_STEP_RAD`` about the
    gyro's axis (its chord over the field's lever ``|w^ x b|``, ``b`` the reading's direction:
    the magnetometer's own measure, whatever the gyro's unit), so that the relation is the
    small-angle one (a longer step's chord reads ``sin(a) / a`` of the turn)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        b = mag / np.linalg.norm(mag, axis=1, keepdims=True)
        axis = gyro / np.linalg.norm(gyro, axis=1, keepdims=True)
        dt = np.diff(t)[:, None]
        dm = mag[1:] - mag[:-1]
        wdt = gyro[:-1] * dt
        p = -np.cross(wdt, mag[:-1])
        lever = np.linalg.norm(np.cross(axis[:-1], b[:-1]), axis=1)
        chord = np.linalg.norm(b[1:] - b[:-1], axis=1)
    ok = np.all(np.isfinite(dm), axis=1) & np.all(np.isfinite(p), axis=1) & (lever > GYRO_MIN_LEVER)
    ok &= np.isfinite(chord)
    dm, p, wdt = (
        np.where(ok[:, None], dm, 0.0),
        np.where(ok[:, None], p, 0.0),
        np.where(ok[:, None], wdt, 0.0),
    )
    best: tuple[float, float] | None = None  # (R^2, k)
    for w in GYRO_WINDOWS:
        m = (dm.shape[0] // w) * w
        if m == 0:
            break
        good = ok[:m].reshape(-1, w).all(axis=1)
        turn = chord[:m].reshape(-1, w).sum(axis=1) / lever[:m].reshape(-1, w).mean(axis=1)
        keep = good & (turn < GYRO_MAX_STEP_RAD)
        if float(np.sum(turn[keep])) < GYRO_CHECK_MIN_TURN_RAD:
            continue
        y = dm[:m].reshape(-1, w, 3).sum(axis=1)[keep].reshape(-1)
        a = np.concatenate(
            [p[:m].reshape(-1, w, 3).sum(axis=1)[keep][:, :, None], _skew_sum(wdt[:m], w)[keep]], axis=2
        )
        coef, *_ = np.linalg.lstsq(a.reshape(-1, 4), y, rcond=None)
        yy = float(y @ y)
        if yy > 0.0:
            r2 = 1.0 - float(np.sum((y - a.reshape(-1, 4) @ coef) ** 2)) / yy
            if best is None or r2 > best[0]:
                best = (r2, float(coef[0]))
    if best is None or best[0] < GYRO_CHECK_MIN_R2:
        return None  # the turn is not the gyro's times a factor (a still sensor's noise): not judged
    return best[1]
