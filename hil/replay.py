"""``hil replay``: a recorded log through the filter offline, as fast as the machine goes.

The received frames of the log (``is_rx``; in a log without directions, every frame) go through
the same codec, assembler and filter as in :class:`~rssbench.hil.runner.Runner`, in file order,
with their recorded timestamps: the samples, and so the estimates, are exactly those of the live
run. The attitude frames the live run sent (``is_rx = False`` in the log) are compared with the
ones the replay encodes, ignoring the live-only link flags (:data:`~rssbench.hil.status.LIVE_ONLY`)
and the held frames sent while the accelerometer was stale.

A log without a single frame is refused (:class:`~rssbench.errors.InputError` naming it); the
malformed lines of a candump log are skipped, counted in ``status.bad_log_lines`` and described in
:attr:`ReplayResult.skipped`; where a log cut short was cut is in :attr:`ReplayResult.cut` (the
caller says it: ``hil replay`` warns, or refuses a log cut before any sensor sample in one line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import can
import numpy as np

from rssbench.errors import InputError
from rssbench.filter.interface.base import AttitudeEstimate, AttitudeFilter, AttitudeStream
from rssbench.hil.assembler import Assembler
from rssbench.hil.dbc import Codec, FrameError
from rssbench.hil.logs import LogCut, SkippedLines, read_log
from rssbench.hil.status import KIND_FLAGS, LIVE_ONLY, HilStatus, LinkFlag, wire_quality
from rssbench.sim.stream import SensorFrame


@dataclass
class ReplayResult:
    """What a replay produced: the estimates, the frames it would send, the comparison."""

    attitude: AttitudeStream
    frames: list[SensorFrame]
    sent: list[can.Message]
    status: HilStatus
    logged_attitude: int = 0  #: attitude frames the live run sent (held ones excluded)
    matched: int = 0  #: of those, identical to the replay's (live-only flags masked)
    mismatches: list[str] = field(default_factory=list)
    skipped: SkippedLines = field(default_factory=SkippedLines)  #: malformed candump lines skipped
    rx_sensor_frames: int = 0  #: frames of the sensors' IDs the log has as received (replayed)
    tx_sensor_frames: int = 0  #: and as sent (``is_rx`` False: a sender's log; not replayed)
    cut: LogCut = field(default_factory=LogCut)  #: where the log was cut short (``found``), if it was


def _mask_live(codec: Codec, msg: can.Message) -> bytes:
    """The frame's bytes with the live-only link flags cleared (attitude role), checksum redone."""
    spec = codec.by_id.get(msg.arbitration_id)
    if spec is None or spec.role != "attitude" or "quality" not in spec.signals:
        return bytes(msg.data)  # (an attitude without quality has no live-only flags to mask)
    raw = spec.message.decode(bytes(msg.data), decode_choices=False, scaling=False)
    qname = spec.signals["quality"].name
    raw[qname] = int(raw[qname]) & ~int(LIVE_ONLY) & 0xFFFF
    data = bytearray(spec.message.encode(raw, scaling=False, strict=False))
    if spec.checksum_byte is not None:
        data[spec.checksum_byte] = 0
    return bytes(data)


def replay(
    path: str | Path, codec: Codec, filt: AttitudeFilter, dt_s: float, stale_periods=None
) -> ReplayResult:
    """Replay the log at ``path`` through ``filt`` (reset first)."""
    status = HilStatus()
    stale = codec.mapping.stale_periods if stale_periods is None else stale_periods
    estimates: list[AttitudeEstimate] = []
    frames: list[SensorFrame] = []
    sent: list[can.Message] = []

    def on_sample(frame: SensorFrame, flags: int, k: int) -> None:
        est = filt.step(frame)
        quality = wire_quality(est.quality, flags)
        est = replace(est, quality=quality)
        status.samples += 1
        if not (math.isfinite(est.inc_rad) and math.isfinite(est.azi_rad) and math.isfinite(est.tf_rad)):
            status.non_finite += 1
        estimates.append(est)
        frames.append(frame)
        sent.extend(codec.encode_attitude(est, quality, k))

    filt.reset()
    asm = Assembler(codec.sensor_roles, dt_s, on_sample, status, stale, **codec.assembler_options())
    logged: list[can.Message] = []
    sensor_ids = codec.sensor_ids
    att_ids = {codec.roles[r].frame_id for r in ("attitude", "attitude_sigma") if r in codec.roles}
    skipped, cut = SkippedLines(), LogCut()
    n_frames = rx_sensor = tx_sensor = 0
    for msg in read_log(path, skipped=skipped, cut=cut):
        n_frames += 1
        if not msg.is_rx:
            if msg.arbitration_id in att_ids:
                logged.append(msg)
            tx_sensor += msg.arbitration_id in sensor_ids
            continue
        status.rx_frames += 1
        rx_sensor += msg.arbitration_id in sensor_ids
        try:
            decoded = codec.decode_all(msg)
        except FrameError as e:
            status.count(e.kind)
            if msg.arbitration_id in sensor_ids:
                asm.flag(KIND_FLAGS.get(e.kind, LinkFlag.BAD_FRAME))
            continue
        if msg.arbitration_id in sensor_ids:
            for d in decoded:
                asm.push(d)
    status.bad_log_lines = skipped.count
    if not n_frames:
        why = f" ({skipped.describe()})" if skipped.count else ""
        raise InputError(f"{path}: no frames{why}, expected a CAN log holding the tool's frames")
    asm.finish()
    att = AttitudeStream.allocate(len(estimates), filt.output_meta(log=str(path)))
    for i, e in enumerate(estimates):
        att.store(i, e)
    result = ReplayResult(
        att, frames, sent, status, skipped=skipped, rx_sensor_frames=rx_sensor, tx_sensor_frames=tx_sensor,
        cut=cut,
    )  # fmt: skip
    _compare(codec, result, logged)
    return result


def _compare(codec: Codec, result: ReplayResult, logged: list[can.Message]) -> None:
    """Match the live run's attitude frames (minus held ones) against the replay's, in order."""
    if "attitude" not in codec.roles:
        return  # no attitude role mapped: nothing was sent, nothing to match
    att_id = codec.roles["attitude"].frame_id
    stale_bit = int(LinkFlag.ACCEL_STALE)
    # a held attitude says so in its quality; where the quality signal has no room for that bit
    # (none, or 8 bits) the runner sends no held frames at all (Codec.attitude_can_say_held)
    can_hold = codec.attitude_can_say_held()
    live: list[can.Message] = []
    skip_next_sigma = False
    for m in logged:
        if m.arbitration_id == att_id:
            q = codec.decode_attitude(m) if can_hold else None
            held = q is not None and int(q.get("quality", 0)) & stale_bit
            skip_next_sigma = bool(held)
            if not held:
                live.append(m)
        elif not skip_next_sigma:
            live.append(m)
    result.logged_attitude = len(live)
    for i, (a, b) in enumerate(zip(live, result.sent, strict=False)):
        if a.arbitration_id == b.arbitration_id and _mask_live(codec, a) == _mask_live(codec, b):
            result.matched += 1
        elif len(result.mismatches) < 5:
            result.mismatches.append(
                f"frame {i}: live 0x{a.arbitration_id:X} {bytes(a.data).hex()} != replay "
                f"0x{b.arbitration_id:X} {bytes(b.data).hex()}"
            )


def finite_fraction(att: AttitudeStream) -> float:
    """Share of estimates with finite angles (a quick health number for the command line)."""
    if len(att) == 0:
        return 0.0
    ok = np.isfinite(att.inc_rad) & np.isfinite(att.azi_rad) & np.isfinite(att.tf_rad)
    return float(np.mean(ok))
