"""Other tools' DBCs (issue 15): the three examples in models/can/examples/ end to end, and the
defects a foreign DBC showed, over a real python-can ``virtual`` bus.

The sender is written here, with python-can and cantools only (physical values through
``Message.encode``; counters and checksums computed by this file's own bitwise CRCs, not the
project's codec). The truth is a still tool at inclination 30, azimuth 120, toolface 45 deg
(scipy's rotation, the ZYZ convention of ARCHITECTURE.md); the attitude the runner sends back is
decoded with cantools and must be within 0.05 deg of it.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
from hilkit import WAIT_S, assert_counter_gaps, drain_queued, late_samples, wait_for
from scipy.spatial.transform import Rotation

from rssbench.errors import InputError
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.hil.dbc import Codec, load_mapping
from rssbench.hil.runner import Runner
from rssbench.hil.setup import apply_tool, with_ranges
from rssbench.sim.stream import Quality
from rssbench.sim.tool import ToolDescription

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "models" / "can" / "examples"
G = 9.80665
FIELD_NED = np.array([20000.0, 0.0, 45000.0])  # no declination: magnetic azimuth is true
INC, AZI, TF = 30.0, 120.0, 45.0
N = 1000  # 10 s at 100 Hz (rss-ukf learns the field in the first seconds)
DT = 0.01


def _truth_body() -> tuple[np.ndarray, np.ndarray]:
    """Gravity-convention accelerometer and magnetometer in tool axes, for the still tool."""
    r_nb = Rotation.from_euler("ZYZ", [AZI, INC, TF], degrees=True)
    return r_nb.inv().apply([0.0, 0.0, G]), r_nb.inv().apply(FIELD_NED)


def _crc8_bitwise(data: bytes, poly: int, init: int, xorout: int) -> int:
    crc = init
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ xorout


def test_the_checksums_against_their_catalogue_check_values():
    """CRC-8/AUTOSAR's catalogue check value (reveng: "123456789" -> 0xDF) and E2E profile 1 as
    this file's bitwise CRC computes it from its definition."""
    from rssbench.hil.dbc import crc8_autosar, crc8_e2e_p1, xor8

    assert crc8_autosar(b"123456789") == 0xDF == _crc8_bitwise(b"123456789", 0x2F, 0xFF, 0xFF)
    data = bytes(range(1, 8))
    assert crc8_e2e_p1(0x0A10, data) == _crc8_bitwise(bytes((0x10, 0x0A)) + data, 0x1D, 0x00, 0x00)
    assert xor8(b"\x01\x02\x04") == 7


class Sender:
    """The foreign tool: frames of each sample built with cantools from a DBC (no rssbench)."""

    def __init__(self, dbc: Path, kind: str) -> None:
        self.db = cantools.database.load_file(str(dbc))
        self.kind = kind

    def frames(self, k: int, accel: np.ndarray, mag: np.ndarray, gyro: np.ndarray) -> list[can.Message]:
        db = self.db
        out = []
        if self.kind == "motorola-4bit":
            # the board is turned: sensor x = tool -y, sensor y = tool x; mg, uT, deg/s; 4-bit SeqNo
            turn = lambda v: (-v[1], v[0], v[2])  # noqa: E731
            a, m, w = turn(accel), turn(mag), turn(gyro)
            for name, (sx, sy, sz), vals in (
                ("TOOL_ACC", ("AccX", "AccY", "AccZ"), [x / G * 1000.0 for x in a]),
                ("TOOL_MAG", ("MagX", "MagY", "MagZ"), [x / 1000.0 for x in m]),
                ("TOOL_GYR", ("GyrX", "GyrY", "GyrZ"), [math.degrees(x) for x in w]),
            ):
                msg = db.get_message_by_name(name)
                data = msg.encode({sx: vals[0], sy: vals[1], sz: vals[2], "SeqNo": k % 16})
                out.append(can.Message(arbitration_id=msg.frame_id, is_extended_id=True, data=data))
        elif self.kind == "combined":
            xy, z = db.get_message_by_name("IMU_XY"), db.get_message_by_name("IMU_Z")
            d1 = xy.encode(
                {"AccX": accel[0], "AccY": accel[1], "MagX": mag[0], "MagY": mag[1], "Counter": k % 256}
            )
            d2 = bytearray(z.encode({"AccZ": accel[2], "MagZ": mag[2], "Counter": k % 256, "Crc": 0}))
            d2[7] = _crc8_bitwise(bytes(d2[:7]), 0x2F, 0xFF, 0xFF)
            out += [can.Message(arbitration_id=xy.frame_id, is_extended_id=False, data=d1),
                    can.Message(arbitration_id=z.frame_id, is_extended_id=False, data=d2)]  # fmt: skip
        elif self.kind == "e2e":
            for name, prefix, sig, vals, data_id in (
                ("E2E_ACC", "Acc", ("AccX", "AccY", "AccZ"), accel, 0x0A10),
                ("E2E_MAG", "Mag", ("MagX", "MagY", "MagZ"), mag, 0x0A11),
                ("E2E_GYR", "Gyr", ("GyrX", "GyrY", "GyrZ"), gyro, 0x0A12),
            ):
                msg = db.get_message_by_name(name)
                vals_d = {k_: float(np.clip(v, msg.get_signal_by_name(k_).minimum,
                                            msg.get_signal_by_name(k_).maximum))
                          for k_, v in zip(sig, vals, strict=True)}  # fmt: skip
                data = bytearray(msg.encode({**vals_d, f"{prefix}_Ctr": k % 15, f"{prefix}_Crc": 0}))
                data[0] = _crc8_bitwise(bytes((data_id & 0xFF, data_id >> 8)) + bytes(data[1:]), 0x1D, 0, 0)
                out.append(can.Message(arbitration_id=msg.frame_id, is_extended_id=False, data=data))
        return out


def _run(
    codec: Codec, sender: Sender, channel: str, n: int = N, reorder: bool = False, skip=(), saturate=(),
    log: Path | None = None, late: list[float] | None = None,
):  # fmt: skip
    """Send ``n`` samples of the still tool on a virtual bus to a runner (rss-ukf): the runner,
    the attitude frames it sent back, and its estimates. ``skip``: samples not sent (a gap);
    ``saturate``: samples whose accelerometer x and magnetometer z the sender clips at the top of
    their DBC signals' ranges; ``log``: the runner's traffic log; ``late``: filled with how late
    each sample went out against the runner's arrival line (:func:`hilkit.late_samples`: the
    sender sends as fast as it can, so only where a loaded machine paused it). The filter knows
    the DBC's full scales, as ``hil run``'s does (``with_ranges``): a saturated reading reaches it
    at full scale."""
    accel, mag = _truth_body()
    gyro = np.zeros(3)
    cfg = with_ranges(FilterConfig(dt_s=DT, g_mps2=G), codec.full_scale())
    estimates = []
    from rssbench.hil.logs import TrafficLog

    traffic = TrafficLog(log) if log is not None else None
    runner = Runner(
        lambda: can.Bus(interface="virtual", channel=channel), codec, make_filter("rss-ukf", cfg), DT,
        observers=[lambda f, e, s: estimates.append(e)], report=lambda m: None, log=traffic,
    )  # fmt: skip
    runner.open()
    thread = threading.Thread(target=runner.run, daemon=True)
    thread.start()
    tool = can.Bus(interface="virtual", channel=channel)
    ks, spans = [], []
    try:
        for k in range(n):
            if k in skip:
                continue
            a, m = accel, mag
            if k in saturate:  # beyond the signals' ranges: the sender clips them at the top
                a, m = accel + np.array([1e3, 0, 0]), mag + np.array([0, 0, 1e6])
            frames = sender.frames(k, a, m, gyro)
            t_first = time.time()  # the virtual bus stamps each frame with time.time() in send
            for f in reversed(frames) if reorder else frames:
                tool.send(f)
            ks.append(k)
            spans.append((t_first, time.time()))
        assert wait_for(lambda: runner.status.rx_frames >= sum(
            len(sender.frames(k, accel, mag, gyro)) for k in range(n) if k not in skip))  # fmt: skip
        assert wait_for(lambda: runner.status.samples >= n - len(skip) - 1)
    finally:
        runner.stop()
        thread.join(WAIT_S)
        if traffic is not None:
            traffic.close()
    back = drain_queued(tool)
    tool.shutdown()
    if late is not None:
        late[:] = late_samples(ks, spans, DT, codec.counter_modulo()).tolist()
    return runner, back, estimates


def _attitude(db, back: list[can.Message], name: str) -> list[dict]:
    msg = db.get_message_by_name(name)
    return [msg.decode(bytes(m.data), decode_choices=False) for m in back if m.arbitration_id == msg.frame_id]


def _assert_truth(att: list[dict], names=("Inc", "Azi", "Tfc")) -> None:
    late = att[-100:]
    assert len(late) == 100
    for key, want in zip(names, (INC, AZI, TF), strict=True):
        got = np.array([a[key] for a in late])
        err = np.abs((got - want + 180.0) % 360.0 - 180.0)
        assert err.max() < 0.05, (key, got[-3:], want)


def _codec(name: str) -> Codec:
    codec = Codec(load_mapping(EXAMPLES / f"{name}.toml"))
    if codec.mapping.tool is not None:
        apply_tool(codec, ToolDescription.load(codec.mapping.tool))
    return codec


def test_motorola_tool_with_4_bit_counters_and_turned_axes_end_to_end():
    """29-bit IDs, Motorola signals, milli-g and microtesla, 4-bit counters, a turned board.
    Before: 267 of 2,500 samples reached the filter (the counter unwrapped modulo 256); the
    flags went out clamped to 255 in the 8-bit Flags signal; azimuth 200 went out of the signed
    [-180, 180] range. Now every sample arrives, the attitude is the sender's, the Flags byte is
    the filter's bits 0-7 and the angles are in the DBC's range."""
    codec = _codec("motorola-4bit")
    assert codec.counter_modulo() == 16 and set(codec.tool_axes) == {"accel", "mag", "gyro"}
    sender = Sender(EXAMPLES / "motorola-4bit.dbc", "motorola-4bit")
    late: list[float] = []
    runner, back, est = _run(codec, sender, "foreign-motorola", late=late)
    st = runner.status
    assert st.samples == N and st.repeats == 0 and st.internal_errors == 0
    # no gap: a sender thread that a loaded machine pauses (a CI run: beyond half the 4-bit
    # counter's cycle, 80 ms) is read right up to a whole cycle (160 ms); beyond it, it cannot be
    # told from a cycle lost, and whole cycles, on every channel alike, are all it may count
    assert_counter_gaps(st.counter_gaps, 0, 3, 16, late)
    att = _attitude(sender.db, back, "HOST_ATT")
    _assert_truth(att)
    # the 8-bit Flags: the filter's bits 0-7 of each estimate (held heartbeats after the last
    # sample, once the sender stopped, come after them)
    flags = np.array([a["Flags"] for a in att[: len(est)]])
    assert np.array_equal(flags, np.array([e.quality & 0xFF for e in est]))


def test_motorola_tool_azimuth_beyond_180_goes_out_signed():
    """Azimuth 200 deg into the signed Azi signal: -160, not clamped at 180."""
    codec = _codec("motorola-4bit")
    from rssbench.filter.interface.base import AttitudeEstimate

    est = AttitudeEstimate(0.0, np.array([1.0, 0, 0, 0]), math.radians(30), math.radians(200),
                           math.radians(350), 0.0, 0.0, 0.0, np.zeros(3), 0x0403)  # fmt: skip
    (msg,) = codec.encode_attitude(est, est.quality, 3)
    db = cantools.database.load_file(str(EXAMPLES / "motorola-4bit.dbc"))
    d = db.decode_message(msg.arbitration_id, msg.data)
    assert d["Azi"] == pytest.approx(-160.0) and d["Tfc"] == pytest.approx(-10.0)
    assert d["Flags"] == 0x03  # the filter's bits; masked, not clamped to 255 by the link bit 0x0400


def test_combined_accel_and_mag_frames_end_to_end():
    """Accelerometer and magnetometer share two frames (x, y in one, z in the other). Before:
    a frame ID kept one role: 800 frames in, 0 samples. Now each frame feeds both roles, a
    sample is complete when both frames of its counter are in, in either order."""
    codec = _codec("combined")
    sender = Sender(EXAMPLES / "combined.dbc", "combined")
    runner, back, _ = _run(codec, sender, "foreign-combined", reorder=True)
    st = runner.status
    assert st.samples == N and st.missing_channel == 0 and st.checksum == 0 and st.internal_errors == 0
    _assert_truth(_attitude(sender.db, back, "HOST_ATT"))


def test_e2e_protected_tool_end_to_end_and_a_corrupted_frame_is_dropped(tmp_path):
    """AUTOSAR E2E profile 1: CRC over the Data ID and the data, counter 0..14. The runner
    accepts the sender's frames, and its own attitude frames carry a valid E2E CRC and counter.
    Two samples lost and five at full scale on the way (defect 4: before, five such samples
    moved the attitude by degrees, and it was still off 9 s later): flagged, not used, and
    ``hil replay --check`` of the runner's log reproduces every attitude frame bit for bit."""
    from rssbench.hil.replay import replay

    codec = _codec("e2e")
    assert codec.counter_modulo() == 15
    sender = Sender(EXAMPLES / "e2e.dbc", "e2e")
    saturated = (300, 301, 302, 303, 304)
    late: list[float] = []
    runner, back, est = _run(
        codec, sender, "foreign-e2e", skip=(150, 151), saturate=saturated, log=tmp_path / "run.blf", late=late
    )
    st = runner.status
    assert st.checksum == 0 and st.samples == N - 2
    assert_counter_gaps(st.counter_gaps, 2 * 3, 3, 15, late)
    assert st.saturated == 2 * len(saturated)  # the accelerometer's and the magnetometer's frames
    flagged = [i for i, e in enumerate(est) if e.quality & Quality.SATURATED]
    assert len(flagged) == len(saturated)
    # not used: after them the attitude is the one of the same run without them, but for the
    # five updates it did not have while it was still settling (before: 1.2 / 2.4 / 0.5 deg off)
    late_clean: list[float] = []
    clean_runner, _, clean = _run(codec, sender, "foreign-e2e-clean", skip=(150, 151), late=late_clean)
    assert_counter_gaps(clean_runner.status.counter_gaps, 2 * 3, 3, 15, late_clean)
    # the same samples at the same times (0.036 deg in tf) unless a loaded machine paused one
    # sender beyond a whole counter cycle: that run's times then jump a cycle on (0.052)
    same = st.counter_gaps == clean_runner.status.counter_gaps == 2 * 3
    after = slice(flagged[-1] + 1, flagged[-1] + 100)
    for name in ("inc_rad", "azi_rad", "tf_rad"):
        a = np.rad2deg([getattr(e, name) for e in est[after]])
        b = np.rad2deg([getattr(e, name) for e in clean[after]])
        assert np.abs(a - b).max() < (0.05 if same else 0.1), name  # (before: degrees)
    cfg = with_ranges(FilterConfig(dt_s=DT, g_mps2=G), codec.full_scale())
    rep = replay(tmp_path / "run.blf", codec, make_filter("rss-ukf", cfg), DT)
    assert rep.logged_attitude > 0 and rep.matched == rep.logged_attitude, rep.mismatches
    db = sender.db
    _assert_truth(_attitude(db, back, "E2E_ATT"))
    att = db.get_message_by_name("E2E_ATT")
    mine = [m for m in back if m.arbitration_id == att.frame_id]
    for m in mine[:20]:
        assert m.data[0] == _crc8_bitwise(bytes((0x00, 0x0B)) + bytes(m.data[1:]), 0x1D, 0, 0)
    counters = [m.data[1] & 0x0F for m in mine]
    assert max(counters) == 14 and 15 not in counters
    good = sender.frames(5, *_truth_body(), np.zeros(3))[0]
    bad = can.Message(arbitration_id=good.arbitration_id, is_extended_id=False,
                      data=bytes([good.data[0] ^ 0x01]) + bytes(good.data[1:]))  # fmt: skip
    with pytest.raises(Exception, match="checksum"):
        codec.decode_all(bad)


def test_no_counters_and_the_accelerometer_first_still_learns_the_field(tmp_path):
    """Defect 5: without counters, with the accelerometer frame first in each cycle, the first
    sample has no magnetometer; rss-ukf must not take that for "no magnetometer" for the whole
    run (before: azimuth 0.11 deg for a true 120, NO_MAGNETOMETER throughout)."""
    text = (EXAMPLES / "motorola-4bit.toml").read_text().replace('counter = "SeqNo"\n', "")
    mapping = tmp_path / "nocount.toml"
    text = text.replace('dbc = "motorola-4bit.dbc"', f'dbc = "{EXAMPLES / "motorola-4bit.dbc"}"')
    mapping.write_text(text.replace('"motorola-4bit-tool.toml"', f'"{EXAMPLES / "motorola-4bit-tool.toml"}"'))
    codec = Codec(load_mapping(mapping))
    apply_tool(codec, ToolDescription.load(codec.mapping.tool))
    assert all(p.counter_modulo is None for ps in codec.parts.values() for p in ps)
    sender = Sender(EXAMPLES / "motorola-4bit.dbc", "motorola-4bit")
    _, back, est = _run(codec, sender, "foreign-nocount")
    late = est[-100:]
    assert not any(e.quality & Quality.NO_MAGNETOMETER for e in late)
    _assert_truth(_attitude(sender.db, back, "HOST_ATT"))


def _one_signal_dbc(tmp_path: Path, sig: str) -> Path:
    path = tmp_path / "one.dbc"
    path.write_text(
        'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: T H\n\n'
        f"BO_ 256 ACC: 8 T\n{sig}\n"
        ' SG_ AccY : 16|16@1- (0.001,0) [-32|32] "m/s2" H\n'
        ' SG_ AccZ : 32|16@1- (0.001,0) [-32|32] "m/s2" H\n'
    )
    return path


def test_an_unsigned_signal_with_an_offset_saturates_at_both_ends(tmp_path):
    """Defect 6: AccX unsigned 16 bits with an offset (-32.768): raw 65535 decoded to +32.767
    and was never flagged; raw 0 neither. Both are full scale now; a magnitude (no offset) at 0
    is not."""
    dbc = _one_signal_dbc(tmp_path, ' SG_ AccX : 0|16@1+ (0.001,-32.768) [-32.768|32.767] "m/s2" H')
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        f'dbc = "{dbc}"\nchecksum = "none"\n[accel]\nmessage = "ACC"\nx = "AccX"\ny = "AccY"\nz = "AccZ"\n'
    )
    codec = Codec(load_mapping(mapping))
    msg = cantools.database.load_file(str(dbc)).get_message_by_name("ACC")
    for raw_x, sat in ((65535, True), (0, True), (40000, False)):
        data = msg.encode({"AccX": raw_x, "AccY": 100, "AccZ": 9000}, scaling=False)
        d = codec.decode(can.Message(arbitration_id=256, is_extended_id=False, data=data))
        assert d.saturated is sat, raw_x


def test_a_motorola_checksum_byte_is_accepted(tmp_path):
    """Defect 9: a checksum byte in a Motorola message (cantools' start bit 63: byte 7) was
    refused as "start bit 63, length 8, expected one whole byte"."""
    path = tmp_path / "moto.dbc"
    path.write_text(
        'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: T H\n\nBO_ 256 ACC: 8 T\n'
        ' SG_ AccX : 7|16@0- (0.001,0) [-32|32] "m/s2" H\n SG_ AccY : 23|16@0- (0.001,0) [-32|32] "m/s2" H\n'
        ' SG_ AccZ : 39|16@0- (0.001,0) [-32|32] "m/s2" H\n SG_ Ctr : 55|8@0+ (1,0) [0|255] "" H\n'
        ' SG_ Crc : 63|8@0+ (1,0) [0|255] "" H\n'
    )
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        f'dbc = "{path}"\nchecksum = "xor"\n[accel]\nmessage = "ACC"\nx = "AccX"\ny = "AccY"\nz = "AccZ"\n'
        'counter = "Ctr"\nchecksum = "Crc"\n'
    )
    codec = Codec(load_mapping(mapping))
    assert codec.roles["accel"].checksum_byte == 7
    msg = cantools.database.load_file(str(path)).get_message_by_name("ACC")
    data = bytearray(msg.encode({"AccX": 1.0, "AccY": 2.0, "AccZ": 9.0, "Ctr": 4, "Crc": 0}))
    data[7] = 0
    for b in data[:7]:
        data[7] ^= b
    d = codec.decode(can.Message(arbitration_id=256, is_extended_id=False, data=data))
    assert d.values["z"] == pytest.approx(9.0) and d.counter == 4


def test_a_foreign_mapping_reports_every_missing_field_at_once(tmp_path):
    """A mapping for another DBC maps only the roles it names, and a role named without its
    required fields is reported with all of them, in one line."""
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        f'dbc = "{EXAMPLES / "e2e.dbc"}"\n[accel]\nmessage = "E2E_ACC"\nx = "AccX"\n'
        '[mag]\nx = "MagX"\n'
    )
    with pytest.raises(InputError) as err:
        load_mapping(mapping)
    text = str(err.value)
    assert "\n" not in text and "accel.y, accel.z not mapped" in text and "mag.message, mag.y, mag.z" in text


MULTICAST = """
set -e
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
PY="{py}"
$PY -m rssbench hil run -i udp_multicast -c 239.74.163.3 --mapping {mapping} --log run.blf -o att.csv \\
    --status-every 0.1 2> run.err > run.out &
RUN=$!
until grep -q "logging to" run.err 2>/dev/null; do kill -0 $RUN; sleep 0.1; done
$PY send.py
until grep -q "samples {n}," run.err; do kill -0 $RUN; sleep 0.1; done
kill $RUN
wait $RUN
"""

SEND = """
import sys, time
sys.path.insert(0, {tests!r})
import can, numpy as np
from test_hil_foreign_dbc import Sender, _truth_body
s = Sender({dbc!r}, "e2e")
a, m = _truth_body()
bus = can.Bus(interface="udp_multicast", channel="239.74.163.3")
for k in range({n}):
    for f in s.frames(k, a, m, np.zeros(3)):
        bus.send(f)
    time.sleep(0.001)
bus.shutdown()
"""


def test_e2e_tool_over_udp_multicast_in_a_namespace(tmp_path):
    """The E2E example through ``rssbench hil run --mapping`` as its own process, the sender a
    second process, over udp_multicast in a private network namespace (``unshare -n``)."""
    import os
    import shutil
    import subprocess
    import sys

    if shutil.which("unshare") is None or subprocess.run(["unshare", "-n", "true"], check=False).returncode:
        if os.environ.get("CI") == "true":
            pytest.fail("udp_multicast test cannot run in CI: unshare -n not available")
        pytest.skip("unshare -n not available")
    n = N
    send = SEND.format(tests=str(REPO / "tests"), dbc=str(EXAMPLES / "e2e.dbc"), n=n)
    (tmp_path / "send.py").write_text(send)
    (tmp_path / "run.sh").write_text(MULTICAST.format(py=sys.executable, mapping=EXAMPLES / "e2e.toml", n=n))
    r = subprocess.run(["unshare", "-n", "sh", "run.sh"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=900, check=False)  # fmt: skip
    err = (tmp_path / "run.err").read_text() if (tmp_path / "run.err").exists() else ""
    assert r.returncode == 0, (r.stdout, r.stderr, err)
    assert "Traceback" not in err and "checksum 0" in err
    import pyarrow.csv as pacsv

    att = pacsv.read_csv(tmp_path / "att.csv").to_pydict()
    assert len(att["inc_deg"]) == n
    late = {k: np.array(att[k][-100:]) for k in ("inc_deg", "azi_deg", "tf_deg")}
    for key, want in zip(late, (INC, AZI, TF), strict=True):
        assert np.abs((late[key] - want + 180.0) % 360.0 - 180.0).max() < 0.05, key
    from rssbench.hil.logs import read_log

    own = [m for m in read_log(tmp_path / "run.blf") if m.is_rx and m.arbitration_id == 432]
    assert own == []  # the runner's attitude frames, looped back, are not logged as received


def test_a_tool_that_restarts_midway_replays_bit_for_bit(tmp_path):
    """The tool goes quiet for 1.5 s and comes back with its 4-bit counter from 0 (a power
    cycle): the runner places the samples by the bus clock and ``hil replay --check`` of its log
    reproduces every attitude frame bit for bit. This DBC's 8-bit Flags cannot say "attitude
    held" (bit 8): the runner counts the silence but sends no held frames, which a controller
    could not tell from fresh ones."""

    from rssbench.hil.logs import TrafficLog
    from rssbench.hil.replay import replay

    codec = _codec("motorola-4bit")
    sender = Sender(EXAMPLES / "motorola-4bit.dbc", "motorola-4bit")
    accel, mag = _truth_body()
    cfg = FilterConfig(dt_s=DT, g_mps2=G)
    log = TrafficLog(tmp_path / "run.blf")
    runner = Runner(lambda: can.Bus(interface="virtual", channel="foreign-restart"), codec,
                    make_filter("rss-ukf", cfg), DT, log=log, report=lambda m: None)  # fmt: skip
    runner.open()
    thread = threading.Thread(target=runner.run, daemon=True)
    thread.start()
    tool = can.Bus(interface="virtual", channel="foreign-restart")
    try:
        for part in range(2):
            for k in range(300):
                for f in sender.frames(k, accel, mag, np.zeros(3)):
                    tool.send(f)
                time.sleep(DT)  # in real time: the restart's silence is measured by the bus clock
            if part == 0:
                assert wait_for(lambda: runner.status.accel_stale_events > 0)
                time.sleep(1.5)
        assert wait_for(lambda: runner.status.rx_frames == 2 * 300 * 3)
    finally:
        runner.stop()
        thread.join(WAIT_S)
        log.close()
        tool.shutdown()
    st = runner.status
    assert st.samples == 600 and st.internal_errors == 0 and st.heartbeats == 0
    rep = replay(tmp_path / "run.blf", codec, make_filter("rss-ukf", cfg), DT)
    assert rep.status.samples == 600
    assert rep.logged_attitude == 600 and rep.matched == 600, rep.mismatches


def test_a_negative_factor_still_saturates(tmp_path):
    """An axis flipped in the DBC (factor -0.001): both raw ends are still full scale (the
    physical range was taken as empty, and a clipped reading went to the filter as valid)."""
    dbc = _one_signal_dbc(tmp_path, ' SG_ AccX : 0|16@1- (-0.001,0) [-32.767|32.768] "m/s2" H')
    mapping = tmp_path / "m.toml"
    mapping.write_text(
        f'dbc = "{dbc}"\nchecksum = "none"\n[accel]\nmessage = "ACC"\nx = "AccX"\ny = "AccY"\nz = "AccZ"\n'
    )
    codec = Codec(load_mapping(mapping))
    msg = cantools.database.load_file(str(dbc)).get_message_by_name("ACC")
    for raw_x, sat in ((32767, True), (-32768, True), (1000, False)):
        data = msg.encode({"AccX": raw_x, "AccY": 100, "AccZ": 9000}, scaling=False)
        d = codec.decode(can.Message(arbitration_id=256, is_extended_id=False, data=data))
        assert d.saturated is sat, raw_x


def _mag_table(text: str, old: str, new: str) -> str:
    head, mag = text.split("[mag]\n", 1)
    return head + "[mag]\n" + mag.replace(old, new, 1)


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda t: _mag_table(t, "checksum_id_bytes = 0", "checksum_id_bytes = 2"),
         ["accel and mag share IMU_Z", "checksum_id_bytes (0 and 2)"]),
        (lambda t: _mag_table(t, 'counter = "Counter"', 'counter = "Counter"\ncounter_start = 3'),
         ["accel and mag share IMU_XY", "counter_start"]),
        (lambda t: t.replace('message = "HOST_ATT"', 'message = ["HOST_ATT", "IMU_Z"]'),
         ["attitude.message", "several messages"]),
        (lambda t: t.replace("[accel]\n", "[accel]\ncounter_modulo = 512\n"),
         ["accel.counter_modulo = 512", "at most 256"]),
    ],
)  # fmt: skip
def test_mappings_that_cannot_work_are_refused_at_load(tmp_path, edit, words):
    """Roles sharing a frame with different counter or checksum settings (every frame would fail
    one role's checksum, or carry two sample indices); an attitude over several messages (it
    could not be sent); a counter cycle beyond its signal (encoding overflowed at sample 256)."""
    text = (EXAMPLES / "combined.toml").read_text()
    text = text.replace('dbc = "combined.dbc"', f'dbc = "{EXAMPLES / "combined.dbc"}"')
    mapping = tmp_path / "m.toml"
    mapping.write_text(edit(text))
    with pytest.raises(InputError) as err:
        Codec(load_mapping(mapping))
    for w in words:
        assert w in str(err.value), (w, str(err.value))
