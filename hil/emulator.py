"""``hil emulate``: the MuJoCo simulator plays the tool on a bus; rib commands from the bus drive its ribs.

The simulator runs one control block (``CONTROL_BLOCK_S`` = 50 ms of simulated time) at a time,
just before its samples are due; each sample's accelerometer, magnetometer, gyro and status
frames go out at ``t0 + t_s / speed`` on the wall clock, sharing the sample counter. Rib and
steering commands received from the bus are read by the simulator's ``rib_command`` callback
at the start of each control block, so a command acts within one block (<= 50 ms of simulated
time) of its arrival: a closed loop between a controller on the bus and the simulated BHA.

Commands (``models/can/rss_tool.dbc``): ``RSS_RIB_CMD`` sets the three pad forces (0..1 of full)
directly; ``RSS_STEER_CMD`` (``Enable`` = 1) makes the emulated tool time its own pads, pushing
opposite ``TargetToolface`` (the scenario's rib window, ramp and lead) for ``SteeringRatio`` of
each steering cycle: the duty cycle, the one meaning of a steering ratio in rssbench
(:mod:`rssbench.sim.ribs`). The latest valid command of either kind wins; a command older than
``command_timeout_s`` of wall time retracts the ribs (fail-safe). Frames with a bad checksum or
DLC are counted and ignored.

:func:`play_log` sends a recorded log's tool frames back onto a bus at their recorded pace.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from rssbench.hil.dbc import Codec, FrameError
from rssbench.hil.logs import TrafficLog, read_log
from rssbench.hil.status import HilStatus
from rssbench.sim.mujoco_sim import CONTROL_BLOCK_S, BhaSimulator
from rssbench.sim.ribs import Steer
from rssbench.sim.scenario import Scenario
from rssbench.sim.stream import SensorStream

#: ToolFlags bit 3: the frames come from the emulator
TOOL_FLAG_EMULATED = 1 << 3


@dataclass
class Command:
    kind: str  #: "rib_cmd" or "steer_cmd"
    values: dict[str, float]
    wall_s: float


class _CommandListener(can.Listener):
    def __init__(self, emu: Emulator) -> None:
        self.emu = emu

    def on_message_received(self, msg: can.Message) -> None:
        self.emu._on_rx(msg)

    def on_error(self, exc: Exception) -> None:
        self.emu.status.bus_errors += 1
        self.emu.status.last_error = f"{type(exc).__name__}: {exc}"
        time.sleep(0.05)

    def stop(self) -> None:
        pass


def _xyz(v: np.ndarray, m: np.ndarray | None) -> dict[str, float]:
    """A tool-axis vector as the sensor reads it (``sensor = M tool``, the tool description's
    axes), by field."""
    x, y, z = (v if m is None else m @ v).tolist()
    return {"x": x, "y": y, "z": z}


class Emulator:
    """The simulated tool on a bus.

    Parameters
    ----------
    scenario : what to simulate (its sensor sample rate is the frame rate).
    bus : an open python-can bus (the caller owns it).
    codec : the DBC codec.
    speed : simulated seconds per wall second (1 = real time).
    log : where every frame sent and received goes (None: no log).
    on_chunk : called with each simulated block (a :class:`SensorStream` with truth) after it is sent.
    command_timeout_s : wall time after which a command no longer holds.
    """

    def __init__(
        self,
        scenario: Scenario,
        bus: can.BusABC,
        codec: Codec,
        speed: float = 1.0,
        log: TrafficLog | None = None,
        on_chunk: Callable[[SensorStream], None] | None = None,
        command_timeout_s: float = 0.5,
    ) -> None:
        self.scenario = scenario
        self.bus = bus
        self.codec = codec
        self.speed = float(speed)
        self.log = log
        self.on_chunk = on_chunk
        self.command_timeout_s = command_timeout_s
        self.status = HilStatus()
        self.sim = BhaSimulator(scenario, rib_command=self._rib_command)
        self.sample_rate_hz = float(scenario.sensor.sample_rate_hz)
        self._command: Command | None = None
        self._stop = threading.Event()
        #: (sim time, the command applied: pad forces, a Steer or None) per control block
        self.applied: list[tuple[float, np.ndarray | Steer | None]] = []

    # -- commands in -------------------------------------------------------------------------------
    def _on_rx(self, msg: can.Message) -> None:
        st = self.status
        st.rx_frames += 1
        msg.is_rx = True  # (SocketCAN flags frames of other local sockets as not received)
        if self.log is not None:
            self.log.on_message_received(msg)
        try:
            d = self.codec.decode(msg)
        except FrameError as e:
            if e.kind != "unknown_id":
                st.count(e.kind)
            return
        except Exception as exc:
            st.internal_errors += 1
            st.last_error = f"{type(exc).__name__}: {exc}"
            return
        if d.role in ("rib_cmd", "steer_cmd"):
            st.commands += 1
            self._command = Command(d.role, d.values, time.monotonic())

    def _rib_command(self, t: float, toolface: float, rpm: float) -> np.ndarray | Steer | None:
        """The simulator's callback, once per control block: the latest command, if it is fresh.

        A ``rib_cmd`` gives the three pad forces for the block; a ``steer_cmd`` (target toolface,
        steering ratio: the duty cycle, as in a scenario) lets the tool time its own pads, step by
        step (:class:`rssbench.sim.ribs.RibTiming`)."""
        cmd = self._command
        out: np.ndarray | Steer | None = None
        if cmd is not None and time.monotonic() - cmd.wall_s <= self.command_timeout_s:
            v = cmd.values
            if cmd.kind == "rib_cmd":
                out = np.clip([v.get("rib0", 0.0), v.get("rib1", 0.0), v.get("rib2", 0.0)], 0.0, 1.0)
            elif v.get("enable", 1.0) >= 0.5:
                ratio = min(max(float(v.get("steering_ratio", 0.0)), 0.0), 1.0)
                out = Steer(float(v.get("target_toolface", 0.0)), ratio)
        self.applied.append((t, out))
        return out

    def _rib_bits(self) -> int:
        """The status frame's ribs-on bits: the pads that pushed in the last control block."""
        f = self.sim.rib_forces_block
        return int(sum(1 << i for i in range(3) if f[i] > 0.0))

    # -- frames out --------------------------------------------------------------------------------
    def _send(self, msg: can.Message) -> None:
        msg.timestamp = time.time()
        try:
            self.bus.send(msg, timeout=0.05)
        except (can.CanError, OSError) as exc:
            self.status.send_errors += 1
            self.status.last_error = f"{type(exc).__name__}: {exc}"
            return
        self.status.tx_frames += 1
        if self.log is not None:
            self.log.log_sent(msg)

    def stop(self) -> None:
        self._stop.set()

    def run(self, duration_s: float | None = None) -> HilStatus:
        """Simulate and send until ``duration_s`` of simulated time (default: the scenario's)."""
        codec = self.codec
        roles = set(codec.sensor_roles)
        axes = codec.tool_axes
        notifier = can.Notifier(self.bus, [_CommandListener(self)], timeout=0.05)
        k = 0
        t_wall0 = None
        try:
            for chunk in self.sim.chunks(duration_s, chunk_s=CONTROL_BLOCK_S):
                if t_wall0 is None:
                    t_wall0 = time.monotonic() - float(chunk.t_s[0]) / self.speed
                for i in range(len(chunk)):
                    if self._stop.is_set():
                        return self.status
                    due = t_wall0 + float(chunk.t_s[i]) / self.speed
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    values = {"accel": _xyz(chunk.accel_mps2[i], axes.get("accel"))}
                    if "mag" in roles:
                        values["mag"] = _xyz(chunk.mag_nT[i], axes.get("mag"))
                    if "gyro" in roles:
                        values["gyro"] = _xyz(chunk.gyro_rps[i], axes.get("gyro"))
                    if "status" in roles:
                        values["status"] = {
                            "rpm": float(chunk.rpm[i]),
                            "sample_rate": self.sample_rate_hz,
                            "tool_flags": float(TOOL_FLAG_EMULATED),
                            "rib_active": float(self._rib_bits()),
                        }
                    for msg in self.codec.encode_sample(values, counter=k):  # one frame per message
                        self._send(msg)
                    k += 1
                    self.status.samples += 1
                if self.on_chunk is not None:
                    self.on_chunk(chunk)
        except KeyboardInterrupt:
            pass
        finally:
            notifier.stop(timeout=1.0)
        return self.status


def play_log(
    path: str | Path,
    bus: can.BusABC,
    codec: Codec,
    speed: float = 1.0,
    all_frames: bool = False,
    stop: threading.Event | None = None,
) -> int:
    """Send a log's tool frames (the DBC's sensor IDs, whichever direction the log recorded them
    in; every frame with ``all_frames``) at their recorded pace, ``speed`` times faster."""
    sent = 0
    t0_wall = t0_log = None
    for msg in read_log(path):
        if not all_frames and msg.arbitration_id not in codec.sensor_ids:
            continue
        if stop is not None and stop.is_set():
            break
        if t0_wall is None:
            t0_wall, t0_log = time.monotonic(), msg.timestamp
        delay = t0_wall + (msg.timestamp - t0_log) / speed - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        out = can.Message(
            arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id,
            is_remote_frame=msg.is_remote_frame,
            dlc=msg.dlc,
            data=msg.data,
        )
        try:
            bus.send(out, timeout=0.05)
            sent += 1
        except (can.CanError, OSError):
            pass
    return sent
