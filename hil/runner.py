"""The live runner: CAN frames in, the very same filter object as offline, attitude frames out.

Threads
-------
- python-can's :class:`can.Notifier` thread receives; for each frame it logs it, decodes it,
  pairs it (:class:`~rssbench.hil.assembler.Assembler`) and, when a sample is complete, steps the
  filter, sends the attitude frames, logs them and calls the observers. Doing the work in the
  receive thread keeps the latency to one thread; frames that arrive meanwhile wait in the
  interface's queue (the socket buffer for SocketCAN), in order, so none is skipped.
- Before the bus opens, the filter takes two steps on a made-up sample and is reset (a compiled
  filter compiles on its first step).
- While :meth:`Runner.run` runs, the objects that existed when it started (the interpreter, numpy,
  numba and the filter: over 100,000 of them) are frozen out of Python's garbage collector
  (:func:`frozen_heap`): a full collection of them took 50-160 ms on the 2-core machine, and one
  falling on a frame stalled every thread of the process (issue 18). The collector still runs,
  over what the run itself allocates, its young collections after a sample has been sent rather
  than inside one (:func:`collect_young`); the objects are handed back when the run ends.
- The calling thread supervises: the run's duration, the accelerometer going stale (it then
  sends the last attitude again, flagged ``ACCEL_STALE``, once per sample period), and the bus
  going away: the Notifier's error, or :data:`SEND_FAILURES_TO_RECONNECT` failed sends in a row,
  closes the bus and reopens it with exponential back-off (``backoff_s`` doubling up to
  ``backoff_max_s``), flagging ``BUS_RECOVERED`` on the next attitude frame.

Observers
---------
``observers`` is a list of callables ``on_estimate(frame, estimate, status)`` called in the
receive thread after each filter step: ``frame`` the :class:`~rssbench.sim.stream.SensorFrame`
stepped, ``estimate`` its :class:`~rssbench.filter.interface.base.AttitudeEstimate` with ``quality`` as sent
(filter flags | link flags), ``status`` the live :class:`~rssbench.hil.status.HilStatus`. Keep them
quick (they add to the latency); a live Rerun view (in ``rssbench.viz``) is one. An observer
that raises is counted in ``status.internal_errors`` and does not stop the run.
"""

from __future__ import annotations

import contextlib
import gc
import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import replace

import can
import numpy as np

from rssbench.filter.interface.base import AttitudeEstimate, AttitudeFilter
from rssbench.hil.assembler import Assembler
from rssbench.hil.dbc import Codec, FrameError
from rssbench.hil.logs import TrafficLog
from rssbench.hil.status import KIND_FLAGS, HilStatus, LinkFlag, wire_quality
from rssbench.sim.stream import SensorFrame

Observer = Callable[[SensorFrame, AttitudeEstimate, HilStatus], None]
BusFactory = Callable[[], can.BusABC]

#: this many failed sends in a row count as the bus having gone away
SEND_FAILURES_TO_RECONNECT = 20


class _Receiver(can.Listener):
    def __init__(self, runner: Runner) -> None:
        self.runner = runner

    def on_message_received(self, msg: can.Message) -> None:
        self.runner._on_rx(msg)

    def on_error(self, exc: Exception) -> None:
        self.runner._bus_failed(exc)
        time.sleep(0.005)  # the Notifier retries recv on a closed bus until it is stopped

    def stop(self) -> None:
        pass


#: how many of the runner's latest sent frames a looped-back frame is matched against
ECHO_WINDOW = 64

_heap_lock = threading.Lock()
_heap_holders = 0  #: runs inside :func:`frozen_heap` now (several runners may share a process)
_heap_ours = False  #: whether the freeze in force is ours to undo


#: after a sample, a young collection is run once the collector's count reaches this share of its
#: first threshold: in the gap before the next sample, not on an allocation inside one
GC_EARLY_SHARE = 0.5


def collect_young() -> None:
    """Run the collection of the young generations that the collector is about to run anyway.

    Python collects generation 0 when its count of new container objects passes the first
    threshold (700), on whichever allocation crosses it, in whichever thread: in a live run that
    is inside a sample (decoding, filtering, sending), 0.1-1 ms with the interpreter lock held.
    Called after a sample has been sent, this runs that collection (generation 1 where the
    collector would have taken it: its own rule, one generation-0 collection in ``threshold1``)
    at :data:`GC_EARLY_SHARE` of the threshold, so that the automatic one is not reached. A
    collector that is disabled is left alone.

    Generation 2 is never collected here. Inside a :func:`frozen_heap` of ours, what survives a
    generation-1 collection (all of it in generation 2 then) is frozen as well, so that what a
    long run keeps (an observer's list of estimates: ``hil run --out``) is never walked by a
    generation-2 collection either, however long the list grows. Such objects are still freed
    by their reference counts; only a reference cycle among them waits for the end of the run
    (the receive path makes none: all it allocates is freed by reference counting)."""
    if not gc.isenabled():
        return
    c0, c1, _ = gc.get_count()
    t0, t1, _ = gc.get_threshold()
    if not t0 or c0 < GC_EARLY_SHARE * t0:
        return
    if c1 < t1:
        gc.collect(0)
        return
    gc.collect(1)
    with _heap_lock:
        if _heap_holders and _heap_ours:
            gc.freeze()  # the survivors (all in generation 2 now) join the frozen heap


@contextlib.contextmanager
def frozen_heap():
    """Keep the objects that exist now out of the garbage collector's collections until the last
    of the nested or concurrent ``with frozen_heap()`` blocks ends (:func:`gc.freeze`, then
    :func:`gc.unfreeze`).

    A full (generation 2) collection walks every tracked object of the process; with numpy,
    scipy, numba and cantools loaded that is 127,000 objects (220,000 in ``bench_speed.py``), and
    it held the interpreter lock for 50-160 ms on the 2-core machine, every thread of the process
    stopped: the stall of issue 18 (p99 10 ms, max 55 ms at 1 kHz). Frozen, they are skipped
    (0.1 ms for a full collection then); the collector still collects what the run allocates.
    Freezing moves lists, it copies nothing (cheap); garbage among the frozen objects waits until
    the block ends. A freeze made by someone else (:func:`gc.get_freeze_count` above zero when
    the first block starts) is left in place, and added to."""
    global _heap_holders, _heap_ours
    with _heap_lock:
        if _heap_holders == 0:
            _heap_ours = gc.get_freeze_count() == 0
            gc.freeze()
        _heap_holders += 1
    try:
        yield
    finally:
        with _heap_lock:
            _heap_holders -= 1
            if _heap_holders == 0 and _heap_ours:
                gc.unfreeze()


class Runner:
    """Filter a tool's CAN frames live.

    Parameters
    ----------
    bus_factory : opens the bus (called again to reconnect).
    codec : the DBC codec.
    filt : the filter, e.g. ``make_filter("rss-ukf", config)``: the same class offline runs use.
    dt_s : the sensor sample period.
    log : where every received and sent frame goes (None: no log).
    observers : ``on_estimate(frame, estimate, status)`` callables (see the module docstring).
    stale_periods : sample periods of silence after which a channel is stale.
    backoff_s, backoff_max_s : the reconnect back-off, first and longest wait.
    backlog_s : a frame older than this when handled raises ``BACKLOG`` (default 20 samples).
    report : progress lines (stderr by default).
    bus : an already open bus for the first connection (None: ``bus_factory()``).
    """

    def __init__(
        self,
        bus_factory: BusFactory,
        codec: Codec,
        filt: AttitudeFilter,
        dt_s: float,
        log: TrafficLog | None = None,
        observers: Sequence[Observer] = (),
        stale_periods: float | None = None,
        backoff_s: float = 0.05,
        backoff_max_s: float = 2.0,
        backlog_s: float | None = None,
        report: Callable[[str], None] | None = None,
        bus: can.BusABC | None = None,
    ) -> None:
        self.bus_factory = bus_factory
        self._first_bus = bus
        self.codec = codec
        self.filter = filt
        self.dt_s = float(dt_s)
        self.log = log
        self.observers = list(observers)
        self.status = HilStatus()
        stale = codec.mapping.stale_periods if stale_periods is None else stale_periods
        self.stale_s = stale * self.dt_s
        self.assembler = Assembler(
            codec.sensor_roles, self.dt_s, self._on_sample, self.status, stale, **codec.assembler_options()
        )
        self.backoff_s = backoff_s
        self.backoff_max_s = backoff_max_s
        self.backlog_s = 20 * self.dt_s if backlog_s is None else backlog_s
        self.report = report or (lambda m: print(f"rssbench hil: {m}", file=sys.stderr, flush=True))
        self.bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._receiver = _Receiver(self)
        self._failed = threading.Event()
        self._stop = threading.Event()
        self._send_lock = threading.Lock()
        #: the frames this runner sent lately: a bus that loops them back (udp_multicast) must not
        #: have them counted and logged a second time as received
        self._echo: deque[tuple[int, bytes]] = deque(maxlen=ECHO_WINDOW)
        self._live_flags = 0
        self._send_failures = 0
        self._last: tuple[AttitudeEstimate, int] | None = None
        self._last_accel_wall: float | None = None
        self._accel_stale = False
        self._sensor_ids = codec.sensor_ids
        self._rate_hz = 1.0 / self.dt_s
        self._warned_rate = False
        self._warm_up()

    def _warm_up(self) -> None:
        """One step on a made-up sample, then reset: a compiled filter (numba) compiles on its
        first step (seconds), which must not happen while frames queue up."""
        g = float(getattr(self.filter.config, "g_mps2", 9.81))
        frame = SensorFrame(
            t_s=0.0,
            accel_mps2=np.array([0.5, 0.0, g]),
            mag_nT=np.array([20000.0, 0.0, 40000.0]) if "mag" in self.codec.roles else None,
            gyro_rps=np.zeros(3) if "gyro" in self.codec.roles else None,
            rpm=0.0 if "status" in self.codec.roles else None,
        )
        try:
            self.filter.reset()
            self.filter.step(frame)
            self.filter.step(replace(frame, t_s=self.dt_s))
        finally:
            self.filter.reset()

    # -- the bus ---------------------------------------------------------------------------------
    def open(self, bus: can.BusABC | None = None) -> None:
        """Open the bus (or take ``bus``) and start receiving; errors go to the caller."""
        bus = bus if bus is not None else self.bus_factory()
        self.bus = bus
        self._failed.clear()
        self._send_failures = 0
        self._notifier = can.Notifier(bus, [self._receiver], timeout=0.05)

    def _close_bus(self) -> None:
        n, self._notifier = self._notifier, None
        if n is not None:
            n.stop(timeout=1.0)
        with self._send_lock:
            bus, self.bus = self.bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as exc:  # a bus that is already gone may fail to close
                self.status.last_error = f"shutdown: {exc}"

    def _bus_failed(self, exc: BaseException) -> None:
        if not self._failed.is_set():
            self.status.bus_errors += 1
            self.status.last_error = f"{type(exc).__name__}: {exc}"
        self._failed.set()

    def _reconnect(self, deadline: float | None) -> None:
        self.report(f"bus lost ({self.status.last_error}); reconnecting")
        self._close_bus()
        wait = self.backoff_s
        while not self._stop.is_set() and (deadline is None or time.monotonic() < deadline):
            try:
                self.open()
            except Exception as exc:
                self.status.last_error = f"reopen: {type(exc).__name__}: {exc}"
                self._stop.wait(wait)
                wait = min(2.0 * wait, self.backoff_max_s)
                continue
            self.status.reconnects += 1
            self._live_flags |= LinkFlag.BUS_RECOVERED
            self.report(f"bus back (reconnect {self.status.reconnects})")
            return

    def stop(self) -> None:
        """Ask :meth:`run` to return (thread-safe)."""
        self._stop.set()

    # -- receive path (the Notifier's thread) ----------------------------------------------------
    def _on_rx(self, msg: can.Message) -> None:
        st = self.status
        if self._echo and (msg.arbitration_id, bytes(msg.data)) in self._echo:
            try:
                self._echo.remove((msg.arbitration_id, bytes(msg.data)))  # our own frame, looped back
                return
            except ValueError:  # sent meanwhile from the other thread: not ours to skip twice
                pass
        # SocketCAN marks frames from another socket of the same host (all of vcan) as not
        # received (MSG_DONTROUTE); to this node they were: the log says Rx.
        msg.is_rx = True
        if self.log is not None:
            self.log.on_message_received(msg)
        st.rx_frames += 1
        if msg.arbitration_id in self._sensor_ids:
            st.sensor_frames += 1
        try:
            try:
                decoded = self.codec.decode_all(msg)
            except FrameError as e:
                st.count(e.kind)
                if msg.arbitration_id in self._sensor_ids:
                    self.assembler.flag(KIND_FLAGS.get(e.kind, LinkFlag.BAD_FRAME))
                return
            if msg.arbitration_id not in self._sensor_ids:
                return  # attitude or commands of other nodes: logged, not ours to filter
            lag = time.time() - msg.timestamp
            if lag > self.backlog_s:
                self._live_flags |= LinkFlag.BACKLOG
                st.backlog_max = max(st.backlog_max, int(lag / self.dt_s))
            for d in decoded:
                if d.role == "accel":
                    self._last_accel_wall = time.monotonic()
                elif d.role == "status":
                    self._check_rate(d)
                self.assembler.push(d)
        except Exception as exc:  # nothing may escape into the bus thread
            st.internal_errors += 1
            st.last_error = f"{type(exc).__name__}: {exc}"

    def _check_rate(self, d) -> None:
        """The tool's ``SampleRate`` against the configured rate (one warning, then counted)."""
        rate = d.values.get("sample_rate")
        if rate and abs(rate - self._rate_hz) > max(0.1, 1e-3 * self._rate_hz):
            self.status.rate_mismatch += 1
            if not self._warned_rate:
                self._warned_rate = True
                self.report(
                    f"the tool reports SampleRate {rate:g} Hz, configured {self._rate_hz:g} Hz "
                    "(--sample-rate)"
                )

    def _on_sample(self, frame: SensorFrame, flags: int, k: int) -> None:
        est = self.filter.step(frame)
        st = self.status
        st.samples += 1
        quality = wire_quality(est.quality, flags | self._live_flags)
        self._live_flags = 0
        if not (math.isfinite(est.inc_rad) and math.isfinite(est.azi_rad) and math.isfinite(est.tf_rad)):
            st.non_finite += 1
        est = replace(est, quality=quality)
        self._last = (est, k)
        self._send(self.codec.encode_attitude(est, quality, k))
        for obs in self.observers:
            try:
                obs(frame, est, st)
            except Exception as exc:
                st.internal_errors += 1
                st.last_error = f"observer: {type(exc).__name__}: {exc}"
        collect_young()

    def _send(self, msgs: list[can.Message]) -> None:
        st = self.status
        with self._send_lock:
            bus = self.bus
            for m in msgs:
                if bus is None:
                    st.send_errors += 1
                    continue
                m.timestamp = time.time()
                echo = (m.arbitration_id, bytes(m.data))
                self._echo.append(echo)  # before sending: a loop-back can be quicker than send
                try:
                    bus.send(m, timeout=0.05)
                except (can.CanError, OSError, ValueError) as exc:
                    with contextlib.suppress(ValueError):
                        self._echo.remove(echo)
                    st.send_errors += 1
                    self._send_failures += 1
                    self._live_flags |= LinkFlag.BUS_RECOVERED
                    if self._send_failures >= SEND_FAILURES_TO_RECONNECT:
                        self._bus_failed(exc)
                    continue
                self._send_failures = 0
                st.tx_frames += 1
                if self.log is not None:
                    self.log.log_sent(m)

    # -- supervision (the caller's thread) -------------------------------------------------------
    def run(self, duration_s: float | None = None, status_every_s: float | None = None) -> HilStatus:
        """Receive and filter until ``duration_s`` (None: until :meth:`stop` or Ctrl-C)."""
        with frozen_heap():
            return self._run(duration_s, status_every_s)

    def _run(self, duration_s: float | None, status_every_s: float | None) -> HilStatus:
        if self._notifier is None:
            first, self._first_bus = self._first_bus, None
            self.open(first)
        t0 = time.monotonic()
        deadline = None if duration_s is None else t0 + duration_s
        next_status = None if status_every_s is None else t0 + status_every_s
        tick = max(self.dt_s, 0.002)
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if deadline is not None and now >= deadline:
                    break
                if self._failed.is_set():
                    self._reconnect(deadline)
                    continue
                self._heartbeat(now)
                if next_status is not None and now >= next_status:
                    self.report(self.status.summary())
                    next_status += status_every_s
                self._stop.wait(tick if deadline is None else max(0.0, min(tick, deadline - now)))
        except KeyboardInterrupt:
            self.report("interrupted")
        finally:
            self.close()
        return self.status

    def _heartbeat(self, now: float) -> None:
        seen = self._last_accel_wall
        if seen is None or now - seen <= self.stale_s:
            self._accel_stale = False
            return
        if not self._accel_stale:
            self._accel_stale = True
            self.status.accel_stale_events += 1
        if self._last is not None and self.codec.attitude_can_say_held():
            est, k = self._last
            quality = int(est.quality) | LinkFlag.ACCEL_STALE | self._live_flags
            self.status.heartbeats += 1
            self._send(self.codec.encode_attitude(est, quality, k))

    def close(self) -> None:
        """Stop receiving, send on the last sample being assembled, close the bus (idempotent)."""
        n, self._notifier = self._notifier, None
        if n is not None:
            n.stop(timeout=1.0)
        try:
            self.assembler.finish()
        except Exception as exc:
            self.status.internal_errors += 1
            self.status.last_error = f"finish: {exc}"
        self._close_bus()
