"""A sensor's full scale per axis (x, y, z in tool axes), end to end.

A real tool's DBC may give its axes different ranges: ``models/can/examples/combined.dbc``'s
axial accelerometer z reads +-81.92 m/s^2 (16 bits), its x and y +-20.48 (14 bits). Before, one
number per sensor (the smallest axis') reached the filter, so a legitimate 30 m/s^2 axial shock
(3 g) was flagged ``SATURATED`` and not used although the codec does not call it saturated.
Now the codec gives each axis its own full scale (in tool axes), the stream meta, a sidecar's or
a tool file's ``range_*`` take one number or three, and the guard and ``rss-ukf`` compare per
axis.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import can
import cantools
import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from rssbench.cli import main
from rssbench.errors import InputError
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.interface.guard import Guard, full_scales
from rssbench.filter.registry import make_filter
from rssbench.hil.dbc import Codec, crc8_autosar, load_mapping
from rssbench.hil.setup import apply_tool, with_ranges
from rssbench.sim.describe import read_sidecar
from rssbench.sim.stream import Quality, SensorFrame, SensorStream
from rssbench.sim.streamio import read_stream, write_stream
from rssbench.sim.tool import ToolDescription

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "models" / "can" / "examples"
G = 9.80665
FIELD_NED = np.array([20000.0, 0.0, 45000.0])
DT = 0.01
N = 400
T0 = 1.7e9
K_SHOCK = 250  #: an axial shock: accelerometer z 30 m/s^2 (inside z's 81.92, beyond x's 20.48)
K_XSAT = 300  #: accelerometer x at its raw limit, -20.48 m/s^2
#: combined.dbc's full scales per axis (tool axes = its sensor axes): the smaller end of each
#: signal (14-bit x, y: 8191 x 0.0025; 16-bit z: 32767 x 0.0025; MagZ 32767 x 4)
COMBINED = {"accel_range_mps2": [20.4775, 20.4775, 81.9175], "mag_range_nT": [81910.0, 81910.0, 131068.0]}


def _still_tool() -> tuple[np.ndarray, np.ndarray]:
    """Gravity-convention accelerometer and magnetometer of a still tool at inclination 30,
    azimuth 120, toolface 45 deg (the ZYZ convention)."""
    r_nb = Rotation.from_euler("ZYZ", [120.0, 30.0, 45.0], degrees=True)
    return r_nb.inv().apply([0.0, 0.0, G]), r_nb.inv().apply(FIELD_NED)


def _combined_codec() -> Codec:
    return Codec(load_mapping(EXAMPLES / "combined.toml"))


def _accel(k: int, accel: np.ndarray) -> np.ndarray:
    a = accel.copy()
    if k == K_SHOCK:
        a[2] = 30.0
    if k == K_XSAT:
        a[0] = -20.48
    return a


def _combined_log(path: Path) -> Path:
    """``N`` samples of the still tool as combined.dbc's tool sends them (cantools only: its
    x, y frame and its z frame with the CRC-8/AUTOSAR), received; the shock and the saturated
    x on the way."""
    db = cantools.database.load_file(str(EXAMPLES / "combined.dbc"))
    xy, z = db.get_message_by_name("IMU_XY"), db.get_message_by_name("IMU_Z")
    accel, mag = _still_tool()
    with can.Logger(str(path)) as log:
        for k in range(N):
            a = _accel(k, accel)
            d1 = xy.encode({"AccX": a[0], "AccY": a[1], "MagX": mag[0], "MagY": mag[1], "Counter": k % 256})
            d2 = bytearray(z.encode({"AccZ": a[2], "MagZ": mag[2], "Counter": k % 256, "Crc": 0}))
            d2[7] = crc8_autosar(bytes(d2[:7]))  # no ID bytes
            for i, (fid, data) in enumerate(((xy.frame_id, d1), (z.frame_id, bytes(d2)))):
                m = can.Message(arbitration_id=fid, is_extended_id=False, data=data)
                m.timestamp, m.is_rx = T0 + k * DT + i * 1e-4, True
                log.on_message_received(m)
    return path


def _decoded_stream(path: Path, ranges: dict) -> SensorStream:
    """The log's samples decoded by cantools alone, with ``ranges`` in the meta."""
    db = cantools.database.load_file(str(EXAMPLES / "combined.dbc"))
    accel, mag = np.full((N, 3), np.nan), np.full((N, 3), np.nan)
    with can.LogReader(str(path)) as reader:
        for msg in reader:
            d = db.decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)
            k = round((msg.timestamp - T0) / DT - 0.3)
            if msg.arbitration_id == 288:
                accel[k, :2], mag[k, :2] = (d["AccX"], d["AccY"]), (d["MagX"], d["MagY"])
            else:
                accel[k, 2], mag[k, 2] = d["AccZ"], d["MagZ"]
    return SensorStream(np.arange(N) * DT, accel, mag, meta={"dt_s": DT, "g_mps2": G, **ranges})


def _offline(name: str, stream: SensorStream):
    empty = SensorStream(t_s=np.empty(0), accel_mps2=np.empty((0, 3)), meta=stream.meta)
    return make_filter(name, FilterConfig.from_stream(empty)).run(stream)


@pytest.fixture(scope="module")
def combined_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _combined_log(tmp_path_factory.mktemp("per_axis") / "combined.blf")


# -- the codec ------------------------------------------------------------------------------------
def test_the_codec_gives_each_axis_its_own_full_scale() -> None:
    """Per axis, the smaller decoded raw limit of its signal, over the parts that carry it
    (x and y in IMU_XY, z in IMU_Z); the codec calls the shock's frame not saturated and the
    x at -20.48 saturated, where the full scales put them."""
    codec = _combined_codec()
    assert codec.full_scale() == COMBINED
    db = cantools.database.load_file(str(EXAMPLES / "combined.dbc"))
    z, xy = db.get_message_by_name("IMU_Z"), db.get_message_by_name("IMU_XY")
    data = bytearray(z.encode({"AccZ": 30.0, "MagZ": 40000.0, "Counter": 0, "Crc": 0}))
    data[7] = crc8_autosar(bytes(data[:7]))
    shock = codec.decode_all(can.Message(arbitration_id=z.frame_id, is_extended_id=False, data=data))
    assert not any(d.saturated for d in shock) and shock[0].values["z"] == 30.0
    data = xy.encode({"AccX": -20.48, "AccY": 0.0, "MagX": 0.0, "MagY": 0.0, "Counter": 0})
    clipped = codec.decode_all(can.Message(arbitration_id=xy.frame_id, is_extended_id=False, data=data))
    assert clipped[0].saturated and clipped[0].values["x"] == -20.48


def test_the_tool_axes_turn_the_full_scales_too() -> None:
    """A board turned so that sensor x reads tool -z, sensor y tool x and sensor z tool -y:
    tool x has sensor y's full scale, tool y sensor z's, tool z sensor x's (magnitudes)."""
    codec = _combined_codec()
    tool = ToolDescription.from_table({"accelerometer": {"axes": ["-z", "x", "-y"]}}, "turned.toml")
    apply_tool(codec, tool)
    assert codec.full_scale()["accel_range_mps2"] == [20.4775, 81.9175, 20.4775]
    assert codec.full_scale()["mag_range_nT"] == COMBINED["mag_range_nT"]  # not turned


def test_with_ranges_takes_the_smaller_per_axis_and_one_number_stays_one() -> None:
    cfg = FilterConfig(options={"accel_range_mps2": 50.0, "mag_range_nT": 0})
    out = with_ranges(cfg, COMBINED).options
    assert out["accel_range_mps2"] == [20.4775, 20.4775, 50.0]
    assert out["mag_range_nT"] == COMBINED["mag_range_nT"]  # 0: unknown
    same = with_ranges(FilterConfig(options={"gyro_range_rps": 70.0}), Codec().full_scale()).options
    assert same["gyro_range_rps"] == 65.534 and same["accel_range_mps2"] == 163.835  # as before


def test_one_step_inside_the_wider_raw_limit_reads_as_full_scale() -> None:
    """The built-in DBC's int16 gyro (factor 0.002): raw 32767 decodes to 65.534 and raw -32768
    to -65.536, both saturated for the codec; raw -32767, -65.534, is not. Its magnitude is
    the narrower end's: with one magnitude per axis the filter must judge it at full scale, or
    the clipped +65.534 would be used. Raw -32766 is inside."""
    codec = Codec()
    fs = full_scales(with_ranges(FilterConfig(), codec.full_scale()).options)
    guard = Guard(DT, ("accel", "mag", "gyro"), False, True, fs)
    for value, codec_says, filter_says in ((65.534, True, True), (-65.536, True, True),
                                           (-65.534, False, True), (-65.532, False, False)):  # fmt: skip
        d = codec.decode(codec.encode("gyro", {"x": value, "y": 0.0, "z": 0.0}))
        assert d.saturated is codec_says and d.values["x"] == value
        frame = SensorFrame(0.0, np.array([0.0, 0.0, G]), FIELD_NED, np.array([value, 0.0, 0.0]))
        _, flags, _ = guard.screen_frame(frame)
        assert bool(flags & Quality.SATURATED) is filter_says, value


# -- end to end: hil replay and the offline equivalent ----------------------------------------------
def test_an_axial_shock_is_used_and_a_clipped_x_is_flagged_by_rss_ukf(combined_log, tmp_path) -> None:
    """``hil replay`` of combined.dbc's log: the 30 m/s^2 axial reading is used (not
    ``SATURATED``, before: flagged and dropped), the x at -20.48 is flagged; exactly as the
    offline run of the decoded stream with the codec's per-axis full scales in its meta. With
    one number (the smallest axis', the old rule) the shock is flagged."""
    out = tmp_path / "att.parquet"
    mapping = str(EXAMPLES / "combined.toml")
    argv = ["hil", "replay", str(combined_log), "--mapping", mapping, "--gravity", str(G)]
    assert main([*argv, "-o", str(out)]) == 0
    live = pq.read_table(out).to_pydict()
    q = np.array(live["quality"])
    assert len(q) == N
    assert not q[K_SHOCK] & (Quality.SATURATED | Quality.MISSING)
    assert q[K_XSAT] & Quality.SATURATED
    assert np.flatnonzero(q & Quality.SATURATED).tolist() == [K_XSAT]
    offline = _offline("rss-ukf", _decoded_stream(combined_log, COMBINED))
    np.testing.assert_array_equal(q & 0xFF, offline.quality)
    for col, name in (("inc_deg", "inc_rad"), ("azi_deg", "azi_rad"), ("tf_deg", "tf_rad")):
        np.testing.assert_array_equal(live[col], np.rad2deg(getattr(offline, name)), err_msg=col)
    one = {k: min(v) for k, v in COMBINED.items()}
    before = _offline("rss-ukf", _decoded_stream(combined_log, one))
    assert before.quality[K_SHOCK] & Quality.SATURATED and before.quality[K_XSAT] & Quality.SATURATED


def test_the_guard_compares_per_axis_for_a_filter_that_does_not_screen_itself(combined_log, tmp_path) -> None:
    """The filters that do not screen their input themselves are guarded per axis: live
    (``hil replay -f paper-ukf``, frame by frame) as offline, the shock is used and the clipped x
    is not; vqf (a gyro added: per-axis gyro full scales too) run and stepped alike."""
    out = tmp_path / "paper.parquet"
    mapping = str(EXAMPLES / "combined.toml")
    argv = ["hil", "replay", str(combined_log), "--mapping", mapping, "-f", "paper-ukf", "--gravity", str(G)]
    assert main([*argv, "-o", str(out)]) == 0
    live = pq.read_table(out).to_pydict()
    stream = _decoded_stream(combined_log, COMBINED)
    offline = _offline("paper-ukf", stream)
    assert np.flatnonzero(offline.quality & Quality.SATURATED).tolist() == [K_XSAT]
    assert np.flatnonzero(np.array(live["quality"]) & Quality.SATURATED).tolist() == [K_XSAT]
    np.testing.assert_allclose(live["inc_deg"], np.rad2deg(offline.inc_rad), rtol=0, atol=1e-9)
    # the guard, vectorised and frame by frame
    guard = Guard(DT, ("accel", "mag"), False, False, full_scales(stream.meta))
    screened, flags, _ = guard.screen(stream)
    assert np.flatnonzero(flags & Quality.SATURATED).tolist() == [K_XSAT]
    assert screened.accel_mps2[K_SHOCK, 2] == 30.0 and np.isnan(screened.accel_mps2[K_XSAT]).all()
    live_guard = Guard(DT, ("accel", "mag"), False, False, full_scales(stream.meta))
    per_frame = [live_guard.screen_frame(f)[1] for f in stream.frames()]
    np.testing.assert_array_equal(per_frame, flags)
    # vqf, with a gyro whose z (the spin axis) reads to 60 rad/s and x, y to 20
    gyro = np.zeros((N, 3))
    gyro[K_SHOCK + 10, 2] = 30.0  # beyond x's and y's full scale, inside z's: used
    gyro[K_XSAT + 10, 1] = -20.0  # at y's: saturated
    with_gyro = SensorStream(stream.t_s, stream.accel_mps2, stream.mag_nT, gyro,
                             meta={**stream.meta, "gyro_range_rps": [20.0, 20.0, 60.0]})  # fmt: skip
    ran = _offline("vqf", with_gyro)
    assert np.flatnonzero(ran.quality & Quality.SATURATED).tolist() == [K_XSAT, K_XSAT + 10]
    empty = SensorStream(t_s=np.empty(0), accel_mps2=np.empty((0, 3)), meta=with_gyro.meta)
    vqf = make_filter("vqf", FilterConfig.from_stream(empty))
    stepped = [vqf.step(f) for f in with_gyro.frames()]
    np.testing.assert_array_equal([e.quality for e in stepped], ran.quality)
    one = replace(with_gyro, meta={**with_gyro.meta, "gyro_range_rps": 20.0})
    assert _offline("vqf", one).quality[K_SHOCK + 10] & Quality.SATURATED  # one number: flagged


# -- the readers: a sidecar, a tool file, Parquet metadata -----------------------------------------
def _csv_log(tmp_path: Path, sidecar: str) -> Path:
    """A still tool's CSV log (sensor axes = tool axes, the gyro at rest), with the shock and
    the clipped x, and ``sidecar`` beside it."""
    accel, mag = _still_tool()
    rows = ["t_s,ax_mps2,ay_mps2,az_mps2,mx_nT,my_nT,mz_nT,wx_rps,wy_rps,wz_rps"]
    for k in range(N):
        a = _accel(k, accel)
        rows.append(",".join([f"{k * DT:.2f}", *(repr(float(v)) for v in (*a, *mag)), "0,0,0"]))
    log = tmp_path / "log.csv"
    log.write_text("\n".join(rows) + "\n")
    log.with_suffix(".toml").write_text(sidecar)
    return log


def test_a_sidecar_states_a_full_scale_per_axis(tmp_path) -> None:
    log = _csv_log(tmp_path, "[tool.accelerometer]\nrange_mps2 = [20.48, 20.48, 81.92]\n")
    for name in ("rss-ukf", "vqf"):
        out = tmp_path / f"{name}.csv"
        assert main(["filter", str(log), "-f", name, "--gravity", str(G), "-o", str(out)]) == 0
        col = out.read_text().splitlines()[0].split(",").index('"quality"')
        q = np.loadtxt(out, delimiter=",", skiprows=1, usecols=col).astype(int)
        assert np.flatnonzero(q & Quality.SATURATED).tolist() == [K_XSAT], name
    _, tool = read_sidecar(log.with_suffix(".toml"))
    assert tool is not None and tool.meta()["accel_range_mps2"] == [20.48, 20.48, 81.92]


def test_a_tool_file_full_scale_per_sensor_axis_goes_to_the_meta_in_tool_axes() -> None:
    """``range_mps2`` in a tool file is per sensor axis, as its ``axes``: sensor x reads tool
    -y, so tool y has sensor x's full scale (what the stream's columns, turned, need)."""
    table = {"accelerometer": {"axes": ["-y", "x", "z"], "range_mps2": [81.92, 20.48, 40.0]},
             "gyro": {"range_rps": 30.0}}  # fmt: skip
    meta = ToolDescription.from_table(table, "board.toml").meta()
    assert meta["accel_range_mps2"] == [20.48, 81.92, 40.0] and meta["gyro_range_rps"] == 30.0


@pytest.mark.parametrize(
    ("value", "shown"),
    [("[20.48, 81.92]", "[20.48, 81.92]"), ("[0, 20.48, 81.92]", "[0, 20.48, 81.92]"),
     ("[20.48, -1, 81.92]", "[20.48, -1, 81.92]"), ('[1, 2, "x"]', "[1, 2, 'x']")],
)  # fmt: skip
def test_a_bad_per_axis_full_scale_is_one_line_naming_the_key(tmp_path, capsys, value, shown) -> None:
    log = _csv_log(tmp_path, f"[tool.accelerometer]\nrange_mps2 = {value}\n")
    out = tmp_path / "x.csv"
    assert main(["filter", str(log), "-f", "raw", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    want = (
        f"rssbench: error: {log.with_suffix('.toml')} [tool]: accelerometer.range_mps2 = {shown}, expected 3 "
        "numbers (the sensor's x, y, z), each above 0 and at most 100000 m/s^2, or one number"
    )
    assert err.splitlines() == [want] and not out.exists()


def test_parquet_metadata_keeps_and_checks_a_full_scale_per_axis(tmp_path) -> None:
    accel, mag = _still_tool()
    meta = {"dt_s": DT, "accel_range_mps2": [20.48, 20.48, 81.92], "gyro_range_rps": 30.0}
    s = SensorStream(np.arange(20) * DT, np.tile(accel, (20, 1)), np.tile(mag, (20, 1)), meta=meta)
    path = write_stream(s, tmp_path / "s.parquet")
    back = read_stream(path)
    assert back.meta["accel_range_mps2"] == [20.48, 20.48, 81.92] and back.meta["gyro_range_rps"] == 30.0
    assert FilterConfig.from_stream(back).options["accel_range_mps2"] == [20.48, 20.48, 81.92]
    table = pq.read_table(path)
    bad = table.replace_schema_metadata({"rssbench": json.dumps({"mag_range_nT": [1e5, 1e5]})})
    pq.write_table(bad, tmp_path / "bad.parquet")
    with pytest.raises(InputError) as err:
        read_stream(tmp_path / "bad.parquet")
    assert str(err.value) == (
        f"{tmp_path / 'bad.parquet'}: metadata mag_range_nT: [100000.0, 100000.0], expected 3 numbers "
        "(x, y, z), each above 0 and at most 1e+09, or one number"
    )


def test_a_wrong_length_given_to_a_filter_directly_is_one_line() -> None:
    want = r"filter option gyro_range_rps: \[1.0, 2.0\], expected a number or 3 numbers"
    with pytest.raises(InputError, match=want):
        make_filter("vqf", FilterConfig(options={"gyro_range_rps": [1.0, 2.0]}))
