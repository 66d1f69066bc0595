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

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from rssbench.filter.interface.checks import reading_warnings
from rssbench.sim.stream import SensorFrame

#: seconds of the first samples the live check looks at (120 r/min turns the tool 20 times) ...
LIVE_CHECK_S = 10.0
#: ... every k-th of them, so that at most this many are checked: the check holds the interpreter
#: lock for a time that grows with them (10,000 samples, 1 kHz: the bus thread 6-17 ms late while
#: it ran, under load; docs/performance.md)
LIVE_CHECK_MAX_SAMPLES = 2000


class LiveSensorCheck:
    """A runner observer (``obs(frame, estimate, status)``) that checks the first samples.

    Parameters
    ----------
    meta : the stream meta the filter was configured from (the site's ``g_mps2`` and ``dip_deg``
        where given: :func:`rssbench.hil.setup.live_meta`).
    dt_s : the sample period.
    report : where each warning goes, once (``Runner.report``'s form: one line).
    window_s : how much of the start is checked.

    The buffers are allocated here; a sample is four row copies into them. Of a window longer
    than ``LIVE_CHECK_MAX_SAMPLES`` samples every k-th is kept (at 1 kHz, every fifth: the checks
    judge a 200 Hz stream as well; the aliasing check is of the tool's own rate, ``1 / dt_s``).
    When the window is full the check starts on a daemon thread. :meth:`finish` checks a run that
    ended before the window filled, and waits for a check under way.
    """

    def __init__(
        self,
        meta: dict[str, Any],
        dt_s: float,
        report: Callable[[str], None],
        window_s: float = LIVE_CHECK_S,
    ) -> None:
        self.meta = dict(meta)
        self.dt_s = float(dt_s)
        self.report = report
        self.window_s = float(window_s)
        span = max(3, round(self.window_s / self.dt_s))  # samples in the window
        self._stride = -(-span // LIVE_CHECK_MAX_SAMPLES)  # every k-th kept
        n = -(-span // self._stride)
        self._seen_n = 0  # samples seen
        self._t = np.full(n, np.nan)
        self._accel = np.full((n, 3), np.nan)
        self._mag = np.full((n, 3), np.nan)
        self._gyro = np.full((n, 3), np.nan)
        self._rpm = np.full(n, np.nan)
        self._seen = {"mag": False, "gyro": False, "rpm": False}
        self._n = 0
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.checked = False
        #: the warnings reported (without the prefix): what a test or a caller reads back
        self.warnings: list[str] = []
        _warm_up()


    def __call__(self, frame: SensorFrame, estimate: Any = None, status: Any = None) -> None:
        i = self._n
        if i >= self._t.shape[0]:
            return
        self._seen_n += 1
        if (self._seen_n - 1) % self._stride:
            return
        self._t[i] = frame.t_s
        self._accel[i] = frame.accel_mps2
        if frame.mag_nT is not None:
            self._mag[i] = frame.mag_nT
            self._seen["mag"] = True
        if frame.gyro_rps is not None:
            self._gyro[i] = frame.gyro_rps
            self._seen["gyro"] = True
        if frame.rpm is not None:
            self._rpm[i] = frame.rpm
            self._seen["rpm"] = True
        self._n = i + 1
        if self._n == self._t.shape[0]:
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


def _warm_up() -> None:
    """The checks once on a made-up turning tool, before the bus opens: their first call loads
    what numpy loads lazily (about 50 ms here, then 2 ms), which would otherwise hold the
    interpreter lock in the run."""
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
    for f in frames[: check._t.shape[0] * check._stride]:
        check(f)
    return check.finish()
