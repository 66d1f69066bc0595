"""The offline unit and sign checks on a live tool's first samples, and on a replayed log.

``rssbench filter`` warns when a file's readings contradict the data contract or the site
(:func:`rssbench.filter.interface.checks.reading_warnings`: a gyro in deg/s, a clock in ms, a
reversed gyro, an accelerometer in g or reading the specific force, a magnetometer in uT, the
bit's vibration aliased). A live tool is where those mistakes are made: a DBC's scale factor in
the wrong unit, a mapping's sign, a sensor mounted another way. :class:`LiveSensorCheck` keeps
the first ``LIVE_CHECK_S`` of samples as the runner hands them to the filter (tool axes, after
the mapping's scaling and the tool file's axes), and then runs the same checks on a thread of its
own, so that the bus thread never waits for them; each warning is reported once, and the run
goes on (the samples are filtered all the same: a warning is not a flag).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from rssbench.filter.interface.checks import reading_warnings
from rssbench.sim.stream import SensorFrame

#: seconds of the first samples the live check looks at (120 r/min turns the tool 20 times) ...
LIVE_CHECK_S = 10.0
#: ... about every k-th of them, so that at most this many are checked: the check holds the
#: interpreter lock for a time that grows with them (all 10,000 at 1 kHz: the bus thread up to
#: 8 ms late while it ran on a quiet machine, 6-17 ms under load; docs/performance.md)
LIVE_CHECK_MAX_SAMPLES = 2000


class LiveSensorCheck:
    """A runner observer (``obs(frame, estimate, status)``) that checks the first samples.

    Parameters
    ----------
    meta : the stream meta the filter was configured from (the site's ``g_mps2`` and ``dip_deg``
        where given: :func:`rssbench.hil.setup.live_template`'s).
    dt_s : the sample period.
    report : where each warning goes, once (``Runner.report``'s form: one line).
    window_s : how much of the start is checked.
    max_samples : at most this many samples of it are kept (``LIVE_CHECK_MAX_SAMPLES``).

    The buffers are allocated here; a sample is a few row copies into them. Of a window longer
    than ``max_samples`` samples about every k-th is kept (at 1 kHz, every fifth: the checks judge
    a 200 Hz stream as well; the aliasing check is of the tool's own rate, ``1 / dt_s``): the
    first sample after k that has every channel seen so far, so that a magnetometer or gyro read
    at a lower rate (NaN between), at whatever phase, is kept with the accelerometer (after 2k
    samples without one, the sample is kept as it is); the rotary speed is the latest the tool
    sent (a status frame at 10 Hz). When the window has passed the check starts on a daemon
    thread. :meth:`finish` checks a run that ended before the window passed, and waits for a
    check under way.
    """

    def __init__(
        self,
        meta: dict[str, Any],
        dt_s: float,
        report: Callable[[str], None],
        window_s: float = LIVE_CHECK_S,
        max_samples: int = LIVE_CHECK_MAX_SAMPLES,
    ) -> None:
        self.meta = dict(meta)
        self.dt_s = float(dt_s)
        self.report = report
        self.window_s = float(window_s)
        #: the samples in the window: the check runs once this many were seen
        self.span = max(3, round(self.window_s / self.dt_s))
        self._stride = -(-self.span // max(1, int(max_samples)))  # about every k-th kept
        n = self.span // self._stride + 2  # kept at least k apart, and the first
        self._seen_n = 0  # samples seen
        self._since = 0  # samples since the last kept
        self._t = np.full(n, np.nan)
        self._accel = np.full((n, 3), np.nan)
        self._mag = np.full((n, 3), np.nan)
        self._gyro = np.full((n, 3), np.nan)
        self._rpm = np.full(n, np.nan)
        self._rpm_last = float("nan")
        self._seen = {"mag": False, "gyro": False, "rpm": False}  # the channel in the frames
        self._finite = {"mag": False, "gyro": False}  # a reading of it seen
        self._n = 0
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.checked = False
        #: the warnings reported (without the prefix): what a test or a caller reads back
        self.warnings: list[str] = []
        _warm_up()

    def __call__(self, frame: SensorFrame, estimate: Any = None, status: Any = None) -> None:
        if self._seen_n >= self.span:
            return
        self._seen_n += 1
        self._since += 1
        mag_ok = frame.mag_nT is not None and _finite3(frame.mag_nT)
        gyro_ok = frame.gyro_rps is not None and _finite3(frame.gyro_rps)
        self._seen["mag"] |= frame.mag_nT is not None
        self._seen["gyro"] |= frame.gyro_rps is not None
        self._finite["mag"] |= mag_ok
        self._finite["gyro"] |= gyro_ok
        if frame.rpm is not None:
            self._seen["rpm"] = True
            if math.isfinite(frame.rpm):
                self._rpm_last = float(frame.rpm)
        i, k = self._n, self._stride
        complete = (mag_ok or not self._finite["mag"]) and (gyro_ok or not self._finite["gyro"])
        if k == 1 or i == 0 or (self._since >= k and complete) or self._since >= 2 * k:
            if i < self._t.shape[0]:
                self._t[i] = frame.t_s
                self._accel[i] = frame.accel_mps2
                if frame.mag_nT is not None:
                    self._mag[i] = frame.mag_nT
                if frame.gyro_rps is not None:
                    self._gyro[i] = frame.gyro_rps
                self._rpm[i] = self._rpm_last if k > 1 or frame.rpm is None else frame.rpm
                self._n = i + 1
            self._since = 0
        if self._seen_n == self.span:
            self._thread = threading.Thread(target=self._check, name="sensor-check", daemon=True)
            self._thread.start()

    def finish(self) -> list[str]:
        """Check what was collected if the window never filled (a short run); wait for a check
        under way. Returns the warnings."""
        thread = self._thread
        if thread is not None:
            thread.join()
        elif self._n >= 3:
            self._check()
        return self.warnings

    def _check(self) -> None:
        with self._lock:
            if self.checked:
                return
            self.checked = True
        n = self._n
        t = self._t[:n]
        try:
            found = reading_warnings(
                t,
                self._accel[:n],
                self._mag[:n] if self._seen["mag"] else None,
                self._gyro[:n] if self._seen["gyro"] else None,
                self._rpm[:n] if self._seen["rpm"] else None,
                self.meta,
                1.0 / self.dt_s,
            )
        except Exception as exc:  # a check must never stop a live run
            found = [f"the sensor check failed ({type(exc).__name__}: {exc}); the run goes on"]
        span = float(t[-1] - t[0]) if n > 1 and np.isfinite(t[[0, -1]]).all() else 0.0
        for w in found:
            self.warnings.append(w)
            self.report(f"warning: the tool's first {self._seen_n:,} samples ({span:.3g} s): {w}")


def _finite3(v: Any) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


def _warm_up() -> None:
    """The checks once on a made-up turning tool, when the check is built (before the runner
    receives a frame): their first call loads what numpy loads lazily (about 50 ms here, then
    2 ms), which would otherwise hold the interpreter lock in the run."""
    t = np.arange(200) * 0.01
    c, s = np.cos(6.0 * t), np.sin(6.0 * t)
    zero = np.zeros_like(t)
    mag = np.stack([2e4 * c, -2e4 * s, zero + 4e4], axis=1)
    accel = np.stack([3.0 * c, -3.0 * s, zero + 9.0], axis=1)
    gyro = np.stack([zero, zero, zero + 6.0], axis=1)
    reading_warnings(t, accel, mag, gyro, zero + 57.0, {"g_mps2": 9.78, "dip_deg": 60.0}, 100.0)


def replay_check(
    frames: list[SensorFrame], meta: dict[str, Any], dt_s: float, report: Callable[[str], None]
) -> list[str]:
    """The live run's check on a replayed log's samples (``ReplayResult.frames``): the same first
    ``LIVE_CHECK_S``, so a replay says what the live run said. Returns the warnings."""
    check = LiveSensorCheck(meta, dt_s, report)
    for f in frames[: check.span]:
        check(f)
    return check.finish()
