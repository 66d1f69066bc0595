"""Helpers shared by the HIL tests: a synthetic tool, a runner on its own thread, log reading.

No outcome here depends on the machine's speed: a test waits for a condition (:func:`wait_for`),
never for a time, and every wait is bounded by :data:`WAIT_S`, a hang guard far above what any
wait takes on a loaded machine (it returns as soon as its condition holds, so it costs nothing
when the code is right)."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can
import cantools
import numpy as np

from rssbench.filter.geometry.attitude import rotate_to_body, survey_to_quat
from rssbench.filter.interface.base import AttitudeFilter, FilterConfig
from rssbench.hil.dbc import Codec, builtin_dbc_path
from rssbench.hil.logs import TrafficLog
from rssbench.hil.runner import Runner
from rssbench.sim.stream import SensorStream

DB = cantools.database.load_file(str(builtin_dbc_path()))
FIELD_NED = np.array([20000.0, -2500.0, 42000.0])
G = 9.78

#: the bound of every wait in the HIL tests: a hang guard, not a timing expectation
WAIT_S = 120.0
#: what a receive on a bus that went away raises (SocketCAN: ``CanOperationError`` "Network is down")
BUS_ERRORS = (can.CanError, OSError)


def tool_values(k: int, dt: float, inc_deg: float = 30.0, azi_deg: float = 84.0, rpm: float = 60.0):
    """Exact sensor values of a tool rotating at ``rpm`` in a straight hole (no noise)."""
    tf = math.radians(rpm * 6.0 * k * dt)
    q = survey_to_quat(math.radians(azi_deg), math.radians(inc_deg), tf)
    accel = rotate_to_body(q, np.array([0.0, 0.0, G]))
    mag = rotate_to_body(q, FIELD_NED)
    gyro = np.array([0.0, 0.0, rpm * 2 * math.pi / 60.0])
    return {
        "accel": {"x": accel[0], "y": accel[1], "z": accel[2]},
        "mag": {"x": mag[0], "y": mag[1], "z": mag[2]},
        "gyro": {"x": gyro[0], "y": gyro[1], "z": gyro[2]},
        "status": {"rpm": rpm, "sample_rate": 1.0 / dt},
    }


def sample_frames(codec: Codec, k: int, dt: float, **kw) -> list[can.Message]:
    return [codec.encode(role, v, counter=k) for role, v in tool_values(k, dt, **kw).items()]


class RunnerThread:
    """A :class:`Runner` on a virtual channel, running on its own thread until :meth:`stop`."""

    def __init__(
        self,
        channel: str,
        log_path: Path | None,
        filter_name: str = "raw",
        dt: float = 0.01,
        factory: Callable[[], can.BusABC] | None = None,
        config: FilterConfig | None = None,
        filt: AttitudeFilter | None = None,
        **kw,
    ) -> None:
        self.codec = Codec()
        self.log = TrafficLog(log_path) if log_path is not None else None
        self.samples: list = []
        if filt is None:
            from rssbench.filter.registry import make_filter  # (imports every filter: numba too)

            filt = make_filter(filter_name, config or FilterConfig(dt_s=dt, g_mps2=G))
        self.filter = filt
        self.runner = Runner(
            factory or (lambda: can.Bus(interface="virtual", channel=channel)),
            self.codec,
            self.filter,
            dt,
            log=self.log,
            observers=[lambda f, e, s: self.samples.append((f, e))],
            report=lambda m: None,
            **kw,
        )
        self.runner.open()
        self.thread = threading.Thread(target=self.runner.run, daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self.runner.stop()
        self.thread.join(timeout=WAIT_S)
        assert not self.thread.is_alive()
        if self.log is not None:
            self.log.close()


def drain(
    bus: can.BusABC, timeout: float = 0.3, max_s: float = 1.0, errors: list[BaseException] | None = None
) -> list[can.Message]:
    """Everything received until the bus has been quiet for ``timeout`` (at most ``max_s``: a
    runner holding a stale attitude keeps sending).

    A receive error (the interface went down) ends the drain. With ``errors`` given it is appended
    there and the frames received so far are returned, for a tool that must ride out a bus going
    down and coming back (a SocketCAN socket stays bound through ``ip link set down``/``up``: the
    error is reported once, then frames flow again); the test then checks what it collected.
    Without ``errors`` it is raised: a bus that must not fail makes the test fail."""
    out = []
    t_end = time.monotonic() + max_s
    while time.monotonic() < t_end:
        try:
            m = bus.recv(timeout)
        except BUS_ERRORS as exc:
            if errors is None:
                raise
            errors.append(exc)
            break
        if m is None:
            break
        out.append(m)
    return out


def drain_queued(bus: can.BusABC) -> list[can.Message]:
    """Every frame already waiting on ``bus``, however many (no time limit: for when nothing sends
    any more, e.g. after :meth:`RunnerThread.stop`; python-can's ``virtual`` bus queues every frame
    sent on the channel before ``send`` returns)."""
    out = []
    while (m := bus.recv(0)) is not None:
        out.append(m)
    return out


def wait_for(cond: Callable[[], bool], timeout: float = WAIT_S) -> bool:
    """Poll ``cond`` until it holds (True) or ``timeout`` has passed (False: the caller asserts)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def attitude_of(msgs: list[can.Message]) -> list[dict]:
    """RSS_ATTITUDE frames decoded by cantools (raw integers)."""
    m = DB.get_message_by_name("RSS_ATTITUDE")
    return [m.decode(bytes(x.data), scaling=False) for x in msgs if x.arbitration_id == m.frame_id]


def stream_from_log(path: Path, dt: float) -> SensorStream:
    """The sensor samples of a log decoded by cantools alone (not rssbench's codec), paired by
    counter in arrival order: the independent oracle for a loss-free run."""
    names = {
        0x100: ("accel", "AccelX", "AccelY", "AccelZ"),
        0x101: ("mag", "MagX", "MagY", "MagZ"),
        0x102: ("gyro", "GyroX", "GyroY", "GyroZ"),
    }
    samples: list[dict] = []
    last_counter = None
    reader = can.LogReader(str(path))
    for msg in reader:
        if not msg.is_rx or msg.arbitration_id not in (*names, 0x103):
            continue
        d = DB.decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)
        if d["Counter"] != last_counter:
            samples.append({})
            last_counter = d["Counter"]
        if msg.arbitration_id == 0x103:
            samples[-1]["rpm"] = d["Rpm"]
        else:
            role, *sig = names[msg.arbitration_id]
            samples[-1][role] = [d[s] for s in sig]
    reader.stop()
    n = len(samples)
    return SensorStream(
        t_s=np.arange(n) * dt,
        accel_mps2=np.array([s["accel"] for s in samples]),
        mag_nT=np.array([s["mag"] for s in samples]),
        gyro_rps=np.array([s["gyro"] for s in samples]),
        rpm=np.array([s["rpm"] for s in samples]),
    )


def late_samples(ks, spans, dt: float, counter_modulo: int) -> np.ndarray:
    """How far on, in samples, each sent sample's last frame went out against what the
    assembler's unwrap measures it from (hil/assembler.py: the earliest ``t - k dt`` of the
    samples from the half cycle before the newest one received, or that newest one's plus a
    quarter cycle, whichever is less), from the sender's own clock around its sends: ``ks`` the
    samples sent, in order, ``spans`` (``time.time()`` before the first frame, after the last).
    An upper bound of what the assembler sees (the bus stamps each frame between the two)."""
    ks = np.asarray(ks)
    first = np.array([a for a, _ in spans]) - ks * dt
    last = np.array([b for _, b in spans]) - ks * dt
    window, reach = max(1, counter_modulo // 2), max(1, counter_modulo // 4)
    late = np.zeros(len(ks))
    for i in range(len(ks)):
        prev = i - 1 if i else 0
        j = np.searchsorted(ks, ks[prev] - window)
        late[i] = min(last[i] - first[j : i + 1].min(), last[i] - first[prev] + reach * dt) / dt
    return late


def assert_counter_gaps(gaps: int, expected: int, channels: int, counter_modulo: int, late) -> None:
    """``gaps`` counted: ``expected`` (the samples not sent, per channel), and nothing else unless
    the sender fell a whole counter cycle behind (``late``: :func:`late_samples`, with one sample
    of margin), which a counter and the frames' times cannot tell from a cycle lost: then whole
    cycles more, on every channel alike, at most as many as those lateness allows."""
    m = counter_modulo
    late = np.asarray(late)
    long = late[late >= m - 1]
    if long.size == 0:
        assert gaps == expected, (gaps, expected, float(late.max()))
        return
    print(f"the sender fell {np.round(long, 1).tolist()} samples behind; counter gaps {gaps}")
    extra = gaps - expected
    assert extra >= 0 and extra % (channels * m) == 0, (gaps, expected)
    assert extra <= channels * m * int(np.sum(np.ceil((long + 1) / m))), (gaps, expected)
