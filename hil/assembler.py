"""Sensor frames from the bus -> :class:`~rssbench.sim.stream.SensorFrame`: pairing, counters, staleness.

Pairing rule (sensor frames carry a sample counter)
---------------------------------------------------
The accelerometer, magnetometer, gyro and status frames of one sample carry the same 8-bit
``Counter`` (sample index mod 256); they may arrive in any order and as separate frames. The
counter is unwrapped to a sample index ``k`` against the last accepted frame: the ``k`` congruent
to the counter that is nearest to ``k_ref + (t - t_ref) / dt`` (``t`` the frame's bus timestamp
rounded to 1 us), so a gap of any length is placed right as long as the clock is within half a
sample. The sample ``k`` is sent on to the filter

- as soon as every *expected* channel of it has arrived (lowest latency), or
- when a frame of a later sample arrives first (the missing channels are NaN: the filter
  predicts through them, flagged ``CHANNEL_MISSING``), or at the end of a run.

The very first sample always waits for a frame of the next one (until then it is not known
which channels the tool sends), so that the filter starts with every channel.

A channel is expected unless it was missing from the last ``stale_periods`` samples (default 5)
sent on: such a channel is *stale* and no longer waited for, until it sends again. (Counted in
samples, not seconds: after a silence of the whole tool every channel is waited for again.)

The sample time is ``t_s = (k - k_0) dt``: the counter's, not the bus's, so bus jitter never
reaches the filter. A sample without an accelerometer frame is dropped (counted as a gap).

A frame with a value at its signal's raw limit (``Decoded.saturated``) is counted and flags its
sample ``SATURATED``; its values reach the filter as decoded, at full scale, as a recorded
stream's do, and the filter's own range check decides (``*_range_*`` in its configuration: the
DBC's, :meth:`~rssbench.hil.dbc.Codec.full_scale`, where the tool gives none or a wider one).
So live and offline agree: a saturated gyro is not held as a missing one is.

Frames of a sample already sent on are *late*, a counter at or below a channel's last one is a
*repeat*: both are dropped and flagged ``REPEAT``; a channel's counter jumping by more than one is
a ``COUNTER_GAP`` (the skipped frames are counted).

Without counters (a DBC whose frames have none): a sample is closed by its accelerometer frame,
with the latest frame of each other channel received since the previous sample.

Everything here depends only on the frames and their timestamps, never on the wall clock: a
replay of the log assembles exactly the samples the live run assembled.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rssbench.hil.dbc import SENSOR_ROLES, Decoded
from rssbench.hil.status import HilStatus, LinkFlag
from rssbench.sim.stream import Quality, SensorFrame

#: the callback that receives each assembled sample: (frame, link flags | SATURATED, sample index)
Emit = Callable[[SensorFrame, int, int], None]

_NAN3 = (float("nan"),) * 3


class Assembler:
    """Pair decoded sensor frames into samples.

    Parameters
    ----------
    roles : the sensor roles the mapping has (``accel`` first).
    dt_s : the sample period.
    emit : called with each assembled sample.
    status : the counters to update.
    stale_periods : silence, in sample periods, after which a channel is stale.
    counter_modulo : samples in one counter cycle (256 for an 8-bit counter; the codec's
        :meth:`~rssbench.hil.dbc.Codec.counter_modulo` from the DBC signal's width).
    parts : the messages each role's fields come in (``Codec.role_parts()``; default: one each).
    axes : per role, the signed permutation ``M`` of the tool description (``sensor = M tool``):
        the assembled sample is in tool axes (``tool = M^T sensor``).
    """

    def __init__(
        self,
        roles: tuple[str, ...],
        dt_s: float,
        emit: Emit,
        status: HilStatus | None = None,
        stale_periods: float = 5.0,
        counter_modulo: int = 256,
        parts: dict[str, tuple[str, ...]] | None = None,
        axes: dict[str, np.ndarray] | None = None,
    ) -> None:
        if "accel" not in roles:
            raise ValueError("the accelerometer role is required")
        self.roles = tuple(r for r in SENSOR_ROLES if r in roles)
        self.dt_s = float(dt_s)
        self.emit = emit
        self.status = status if status is not None else HilStatus()
        self.mod = counter_modulo
        self.pending_flags = 0  #: flags raised since the last emitted sample
        self._ref: tuple[int, float] | None = None
        self._k0: int | None = None
        self._open: int | None = None  #: sample index of the slot being filled
        self._emitted = -(1 << 62)  #: highest sample index sent on
        self.parts = {r: tuple((parts or {}).get(r) or ("",)) for r in self.roles}
        self.axes = {r: np.asarray(m, dtype=float) for r, m in (axes or {}).items() if r in self.roles}
        self._last_k = {(r, p): -(1 << 62) for r in self.roles for p in self.parts[r]}
        self._present: set[str] = set()  #: roles with every part in
        self._seen: dict[str, set[str]] = {}  #: parts in, per role, of the open sample
        self._fields: dict[str, dict[str, float]] = {}  #: field values, per role
        self._values: dict[str, tuple[float, ...]] = {}
        self._sat = False
        self._latest: dict[str, tuple[float, ...]] = {}  # counter-less pairing
        self._latest_fields: dict[str, dict[str, float]] = {}
        self.stale_periods = stale_periods
        self._missed = dict.fromkeys(self.roles, 1 << 30)  #: samples sent on without the channel

    # -- the state of the channels ---------------------------------------------------------------
    def stale(self, role: str) -> bool:
        """Whether ``role`` was missing from the last ``stale_periods`` samples (or never seen)."""
        return role not in self._present and self._missed[role] >= self.stale_periods

    def flag(self, flags: int) -> None:
        """Raise link flags for the next sample (a dropped frame the codec rejected, ...)."""
        self.pending_flags |= int(flags)

    # -- input -----------------------------------------------------------------------------------
    def push(self, d: Decoded) -> None:
        """One decoded sensor frame part (role in :data:`SENSOR_ROLES`)."""
        role = d.role
        key = (role, d.part if d.part in self.parts.get(role, ()) else self.parts.get(role, ("",))[0])
        if key not in self._last_k:
            return
        t = round(d.timestamp, 6)
        if d.saturated:
            self.status.saturated += 1
        if d.counter is None:
            self._push_uncounted(d, t)
            return
        k = self._unwrap(d.counter, t)
        last = self._last_k[key]
        if k <= last:
            self.status.repeats += 1
            self.pending_flags |= LinkFlag.REPEAT
            return
        if last > -(1 << 61) and k > last + 1:
            gap = k - last - 1
            self.status.counter_gaps += gap
            self.status.per_channel_gaps[role] = self.status.per_channel_gaps.get(role, 0) + gap
            self.pending_flags |= LinkFlag.COUNTER_GAP
        self._last_k[key] = k
        if k <= self._emitted:
            self.status.late += 1
            self.pending_flags |= LinkFlag.REPEAT
            return
        self._ref = (k, t)
        if self._open is not None and k > self._open:
            self._flush(t)
        if self._open is None:
            self._open = k
            self._present.clear()
            self._seen.clear()
            self._fields.clear()
            self._values.clear()
            self._sat = False
        self._add(role, key[1], d)
        # The first sample waits for the next one (which channels the tool sends is not yet
        # known); after it, a sample goes on as soon as its expected channels are in.
        if self._k0 is not None and all(
            r in self._present for r in self.roles if r == "accel" or not self.stale(r)
        ):
            self._flush(t)

    def _add(self, role: str, part: str, d: Decoded) -> None:
        """A part of ``role`` into the open sample: the role is in once all its parts are. A
        saturated part flags the sample; its values go on as decoded (at the signal's limit)."""
        self._seen.setdefault(role, set()).add(part)
        fields = self._fields.setdefault(role, {})
        fields.update(d.values)
        if d.saturated:
            fields["_saturated"] = 1.0
            self._sat = True
        if self._seen[role] >= set(self.parts[role]):
            self._present.add(role)
            self._values[role] = self._tuple(role, fields)

    def finish(self) -> None:
        """End of input: send on the sample being filled, if it has its accelerometer frame."""
        if self._open is not None:
            self._flush(None)

    # -- internals -------------------------------------------------------------------------------
    def _tuple(self, role: str, v: dict[str, float]) -> tuple[float, ...]:
        """A role's values as the filter takes them, in tool axes (a saturated one as decoded, at
        full scale: the filter's range check, from the stream meta's ``*_range_*``, decides)."""
        if role == "status":
            return (v.get("rpm", float("nan")),)
        xyz = (v.get("x", float("nan")), v.get("y", float("nan")), v.get("z", float("nan")))
        m = self.axes.get(role)
        return xyz if m is None else tuple((np.asarray(xyz) @ m).tolist())

    def _unwrap(self, counter: int, t: float) -> int:
        if self._ref is None:
            return int(counter)
        k_ref, t_ref = self._ref
        k_exp = k_ref + round((t - t_ref) / self.dt_s)
        m = self.mod
        return k_exp + ((int(counter) - k_exp + m // 2) % m) - m // 2

    def _flush(self, t: float | None) -> None:
        k = self._open
        self._open = None
        if k is None:
            return
        self._emitted = k
        if "accel" not in self._present:
            self.pending_flags |= LinkFlag.CHANNEL_MISSING
            return
        if self._k0 is None:
            self._k0 = k
        for r in self.roles:
            self._missed[r] = 0 if r in self._present else self._missed[r] + 1
        flags = self.pending_flags
        self.pending_flags = 0
        if len(self._present) < len(self.roles):
            flags |= LinkFlag.CHANNEL_MISSING
            self.status.missing_channel += 1
        if self._sat:
            flags |= Quality.SATURATED
        self.emit(self._frame((k - self._k0) * self.dt_s, self._values), int(flags), k)

    def _frame(self, t_s: float, values: dict[str, tuple[float, ...]]) -> SensorFrame:
        roles = self.roles
        mag = np.array(values.get("mag", _NAN3)) if "mag" in roles else None
        gyro = np.array(values.get("gyro", _NAN3)) if "gyro" in roles else None
        rpm = values["status"][0] if "status" in values else (float("nan") if "status" in roles else None)
        return SensorFrame(t_s=t_s, accel_mps2=np.array(values["accel"]), mag_nT=mag, gyro_rps=gyro, rpm=rpm)

    def _push_uncounted(self, d: Decoded, t: float) -> None:
        role = d.role
        if role != "accel":
            fields = self._latest_fields.setdefault(role, {})
            fields.update(d.values)
            if d.saturated:
                fields["_saturated"] = 1.0
            self._latest[role] = self._tuple(role, fields)
            return
        if self._ref is None:
            k = 0
        else:
            k_ref, t_ref = self._ref
            k = k_ref + max(1, round((t - t_ref) / self.dt_s))
            if k > k_ref + 1:
                self.status.counter_gaps += k - k_ref - 1
                self.pending_flags |= LinkFlag.COUNTER_GAP
        self._ref = (k, t)
        self._open = k
        accel = dict(d.values)
        if d.saturated:
            accel["_saturated"] = 1.0
        self._values = {"accel": self._tuple(role, accel), **self._latest}
        self._present = set(self._values)
        self._sat = d.saturated or any("_saturated" in f for f in self._latest_fields.values())
        self._latest, self._latest_fields = {}, {}
        self._flush(t)
