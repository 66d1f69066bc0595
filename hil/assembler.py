"""Sensor frames from the bus -> :class:`~rssbench.sim.stream.SensorFrame`: pairing, counters, staleness.

Pairing rule (sensor frames carry a sample counter)
---------------------------------------------------
The accelerometer, magnetometer, gyro and status frames of one sample carry the same 8-bit
``Counter`` (sample index mod 256; in some foreign DBCs 4 bits, or 15 values: the counter cycle
``m``, ``counter_modulo``); they may arrive in any order and as separate frames. The counter is
unwrapped to a sample index ``k`` by the frame's bus timestamp ``t`` (rounded to 1 us). A paced
sender's frame of sample ``k`` arrives at ``off + k dt + delay`` with ``delay >= 0``: late, never
early (beyond jitter). So the *arrival line* ``off`` is the minimum of ``t_i - k_i dt`` over the
accepted frames of the last ``m/2`` samples (a sliding minimum; the newest frame always counts),
and ``k`` is the largest index congruent to the counter at or below ``(t - off) / dt + e``, the
early margin ``e`` half a sample, plus 1 ms (a latency floor that drops: the line's frames
queued behind a busy bus or a USB adapter's poll, the next ones not), plus 1,000 ppm of the time
since the newest sample (the clocks' drift over a silence), at most ``m/4`` samples; but
no more than ``m/4`` samples past the newest sample's own line (its earliest frame's
``t - k dt``); or the index congruent to the counter nearest the newest sample's where that is
larger (a sender faster than the bus clock, as a test's or a replay at speed: all its frames
are early). So

- a sender that stalls and then catches up in a burst, nothing lost, gives no gap for a stall of
  anything under a whole cycle less the early margin (``m - e`` samples: 14.5 of a 4-bit
  counter's 16 at 1 kHz, 254.5 of an 8-bit's 256): its frames are late, and lateness is never
  read as a later cycle (the rule before, the index nearest to the last frame's plus the time
  since, read a stall beyond half a cycle as a cycle lost);
- a loss of any length is placed right when the frames after it are on time (at the line), and
  the newest sample before it was less than ``m/4`` samples late (jitter: its own line is not the
  reference); a tool silent for seconds, then resuming on time, too, while its clock runs
  fast by less than 1,000 ppm over the silence (its frames then early by less than the margin
  grows; slow, they are late, which the rule allows anyway), or whose latency floor drops by
  less than 1 ms;
- a sender that falls behind and stays behind gives no gap (it is late by less than a cycle;
  ``m/2`` samples on, the line is its new one);
- clock drift between tool and host is followed: over the window the line moves by ``m/2``
  samples times the drift, 0.026 sample at 200 ppm for an 8-bit counter, far below the half
  sample;
- a sender slower than the bus clock (a test's, throttled to a runner that QEMU slows: a tenth
  of the rate) falls behind the line by more than a cycle within the window; the ``m/4`` past
  its newest sample's line then bound it, and a pause of its up to ``3/4`` of a cycle gives no
  gap.

What a counter and the frames' times cannot tell apart: a stall longer than a whole cycle with
nothing lost reads as whole cycles of gaps (as a loss of that many cycles with the frames late
by the rest would); a sender faster than the bus clock whose counter jumps by half a cycle or
more (a loss of ``m/2 - 1`` samples or more) reads as a repeat, or the loss less a cycle.

The sample ``k`` is sent on to the filter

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
stream's do, and the filter's own range check decides (``*_range_*`` in its configuration, per
axis: the DBC's, :meth:`~rssbench.hil.dbc.Codec.full_scale`, where the tool gives none or a wider
one).
So live and offline agree: a saturated gyro is not held as a missing one is.

Frames of a sample already sent on, or older than the one being filled, are *late*, a counter at
or below a channel's last one is a *repeat*: both are dropped and flagged ``REPEAT``; a channel's
counter jumping by more than one is a ``COUNTER_GAP`` (the skipped frames are counted).

Without counters (a DBC whose frames have none): a sample is closed by its accelerometer frame,
with the latest frame of each other channel received since the previous sample. Its index is the
previous one's plus the time since, in samples (at least one): with nothing to count by, a stall
reads as samples lost.

Everything here depends only on the frames and their timestamps, never on the wall clock: a
replay of the log assembles exactly the samples the live run assembled.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np

from rssbench.hil.dbc import SENSOR_ROLES, Decoded
from rssbench.hil.status import HilStatus, LinkFlag
from rssbench.sim.stream import Quality, SensorFrame

#: the callback that receives each assembled sample: (frame, link flags | SATURATED, sample index)
Emit = Callable[[SensorFrame, int, int], None]

_NAN3 = (float("nan"),) * 3

#: how far past the earliest arrival line, in samples, a frame's time may put its sample: half a
#: sample, as the old nearest-sample rule had (an on-time frame is at the line, its lateness only
#: positive jitter); a latency floor that drops and the clocks' drift over a silence add to it
#: (``EARLY_LATENCY_S``, ``EARLY_DRIFT``)
UNWRAP_TOLERANCE = 0.5
#: how much earlier than the arrival line a frame may come besides: a latency floor that drops
#: (the line's frames queued behind a busy bus or a USB adapter's 1 ms poll, the next ones not),
#: and the clocks' drift over the time since the newest sample (1,000 ppm: ten times a cheap
#: crystal's); the whole early margin at most a quarter cycle, so that a stall of up to three
#: quarters of a cycle still reads as no gap
EARLY_LATENCY_S = 1e-3
EARLY_DRIFT = 1e-3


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
        #: samples over which the arrival line is the earliest (half a counter cycle), and how
        #: far a frame's time may put it past the newest sample's own line (a quarter): see the
        #: module docstring
        self.window = max(1, counter_modulo // 2)
        self.reach = max(1, counter_modulo // 4)
        self._line: deque[tuple[int, float]] = deque()  #: (k, t - t0 - k dt), offsets increasing
        self._t0 = 0.0  #: the first counted frame's time
        self._ref: tuple[int, float] | None = None  #: the last accelerometer frame (no counters)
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
        if k <= self._emitted or (self._open is not None and k < self._open):
            # of a sample sent on, or older than the one being filled (the slot holds one sample)
            self.status.late += 1
            self.pending_flags |= LinkFlag.REPEAT
            return
        self._track(k, t)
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
        """The sample index of a frame with ``counter`` at bus time ``t`` (the module docstring's
        pairing rule): the largest index congruent to the counter that the frame's time allows,
        measured from the earliest arrival line of the recent samples and at most :attr:`reach`
        past the newest sample's own, and at least the index nearest the newest sample's (a
        sender faster than the bus clock: a test's, a replay)."""
        line = self._line
        if not line:
            return int(counter)
        m = self.mod
        k_hi = line[-1][0]
        near = k_hi + ((int(counter) - k_hi + m // 2) % m) - m // 2
        x = (t - self._t0) / self.dt_s
        since = x - line[-1][1] / self.dt_s - k_hi  # samples since the newest sample's frame
        early = min(
            UNWRAP_TOLERANCE + EARLY_LATENCY_S / self.dt_s + EARLY_DRIFT * max(since, 0.0), m / 4.0
        )
        ahead = min(x - line[0][1] / self.dt_s, x - line[-1][1] / self.dt_s + self.reach)
        bound = max(math.floor(ahead + early), near)
        return bound - ((bound - int(counter)) % m)

    def _track(self, k: int, t: float) -> None:
        """An accepted frame of sample ``k`` at ``t`` onto the arrival line: the sliding minimum
        of ``t - k dt`` over the last :attr:`window` samples (a deque of increasing offsets, its
        front the minimum; the newest entry always stays). ``k`` never decreases here."""
        line = self._line
        if not line:
            self._t0 = t  # offsets relative to the first frame: no precision lost to epoch times
        off = (t - self._t0) - k * self.dt_s
        if line and line[-1][0] == k and line[-1][1] <= off:
            return  # a later part of the newest sample: never the minimum while that one is in
        while line and line[-1][1] >= off:
            line.pop()
        line.append((k, off))
        while line[0][0] < k - self.window:
            line.popleft()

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
