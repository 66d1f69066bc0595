"""A saturated reading on the HIL path reaches the filter at full scale, and the filter decides.

The codec calls a frame saturated where a value sits at its signal's raw limit. The assembler
passes that value on as decoded (before: NaN), flags the sample ``SATURATED``, and ``hil run`` /
``hil replay`` give the filter the DBC's full scale (``Codec.full_scale``): so a saturated gyro
is not held as a missing one is (the rate comes from the magnetic toolface), exactly as offline,
where a stream's full-scale reading and its meta's ``gyro_range_rps`` do the same. A gyro frame
that is missing is NaN and still held.

The log is written by python-can's ``can.Logger`` and replayed by ``rssbench hil replay``; the
offline stream is decoded from it by cantools alone.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import can
import numpy as np
import pyarrow.parquet as pq
import pytest
from hilkit import DB, G, tool_values

from rssbench.cli import main
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.hil.dbc import Codec
from rssbench.sim.stream import Quality, SensorStream

DT = 0.01
CODEC = Codec()
N = 300  #: samples in the log
T0 = 1.7e9  #: bus time of the first frame
K_SAT = (200, 201)  #: samples whose gyro z is beyond the DBC's range (sent at its limit)
K_MISS = 250  #: the sample whose gyro frame is not sent
#: the built-in DBC's full scales: int16 limits times the factors, the smaller of each pair (the
#: same on every axis: one number in the stream meta)
RANGES = {"accel_range_mps2": 163.835, "mag_range_nT": 131068.0, "gyro_range_rps": 65.534}
#: the sensor frames' IDs in the built-in DBC and their axis signals
IDS = {
    0x100: ("AccelX", "AccelY", "AccelZ"),
    0x101: ("MagX", "MagY", "MagZ"),
    0x102: ("GyroX", "GyroY", "GyroZ"),
}


def _log(path: Path) -> Path:
    """``N`` samples of a tool turning at 60 r/min, received; the gyro saturated at ``K_SAT``
    (100 rad/s, beyond the signal's 65.534), missing at ``K_MISS``."""
    with can.Logger(str(path)) as log:
        for k in range(N):
            values = tool_values(k, DT)
            if k in K_SAT:
                values["gyro"] = {**values["gyro"], "z": 100.0}
            for i, (role, v) in enumerate(values.items()):
                if role == "gyro" and k == K_MISS:
                    continue
                m = CODEC.encode(role, v, counter=k)
                m.timestamp, m.is_rx = T0 + k * DT + i * 1e-4, True
                log.on_message_received(m)
    return path


def _offline_stream(path: Path, gyro_at_sat: float | None = None) -> SensorStream:
    """The log's samples decoded by cantools (a missing gyro frame: NaN), with the DBC's full
    scales in the meta; ``gyro_at_sat``: what the gyro z of the ``K_SAT`` samples is instead."""
    cols = {i: np.full((N, 3), np.nan) for i in IDS}
    rpm = np.full(N, np.nan)
    with can.LogReader(str(path)) as reader:
        for msg in reader:
            d = DB.decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)
            k = round((msg.timestamp - T0) / DT - 0.3)  # the frames of sample k: T0 + k DT + i 0.1 ms
            if msg.arbitration_id == 0x103:
                rpm[k] = d["Rpm"]
            else:
                cols[msg.arbitration_id][k] = [d[s] for s in IDS[msg.arbitration_id]]
    if gyro_at_sat is not None:
        cols[0x102][list(K_SAT), 2] = gyro_at_sat
    accel, mag, gyro = cols.values()
    t = np.arange(N) * DT
    return SensorStream(t, accel, mag, gyro, rpm, meta={"dt_s": DT, "g_mps2": G, **RANGES})


def _offline(stream: SensorStream):
    """``rss-ukf`` on ``stream``, configured from its meta as ``rssbench filter`` does (the
    config of an empty stream with that meta: the sample period is the meta's, as live)."""
    empty = SensorStream(t_s=np.empty(0), accel_mps2=np.empty((0, 3)), meta=stream.meta)
    return make_filter("rss-ukf", FilterConfig.from_stream(empty)).run(stream)


@pytest.fixture(scope="module")
def replayed(tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("hil_saturation")
    log = _log(tmp / "sat.blf")
    out = tmp / "att.parquet"
    assert main(["hil", "replay", str(log), "--gravity", str(G), "-o", str(out)]) == 0
    return log, pq.read_table(out).to_pydict()


def test_the_codec_full_scale_is_where_it_calls_a_frame_saturated() -> None:
    assert CODEC.full_scale() == {k: [v] * 3 for k, v in RANGES.items()}  # per axis, x, y, z
    at = CODEC.decode(CODEC.encode("gyro", {"x": 0.0, "y": -1e3, "z": 1e3}))
    assert at.saturated and at.values["z"] == RANGES["gyro_range_rps"] and at.values["y"] == -65.536
    below = CODEC.decode(CODEC.encode("gyro", {"x": 0.0, "y": 0.0, "z": 65.532}))
    assert not below.saturated and below.values["z"] < RANGES["gyro_range_rps"]


def test_a_saturated_gyro_reaches_the_filter_at_full_scale_and_is_not_held(replayed) -> None:
    log, live = replayed
    stream = _offline_stream(log)
    assert stream.gyro_rps[K_SAT[0], 2] == 65.534 and math.isnan(stream.gyro_rps[K_MISS, 2])
    offline = _offline(stream)
    assert len(live["t_s"]) == len(offline) == N
    # the replay filters exactly as an offline run of a stream with that full-scale value and range
    np.testing.assert_array_equal(live["t_s"], offline.t_s)
    for col, name in (("inc_deg", "inc_rad"), ("azi_deg", "azi_rad"), ("tf_deg", "tf_rad"),
                      ("tf_sigma_deg", "tf_sigma_rad")):  # fmt: skip
        np.testing.assert_array_equal(live[col], np.rad2deg(getattr(offline, name)), err_msg=col)
    np.testing.assert_array_equal(np.array(live["quality"]) & 0xFF, offline.quality)
    # the filter itself flags them (offline, no link flags), and nothing else
    sat = np.flatnonzero(offline.quality & Quality.SATURATED).tolist()
    assert sat == list(K_SAT)
    # not held: the same samples with the gyro NaN there (the assembler's output before) are held
    # at the last reading, and filter otherwise from the first saturated sample on
    held = _offline(_offline_stream(log, gyro_at_sat=math.nan))
    np.testing.assert_array_equal(held.tf_rad[: K_SAT[0]], offline.tf_rad[: K_SAT[0]])
    assert not np.array_equal(held.tf_rad[K_SAT[0] : K_MISS], offline.tf_rad[K_SAT[0] : K_MISS])
    assert not held.quality[K_SAT[0]] & Quality.SATURATED


def test_a_missing_gyro_frame_is_still_held(replayed) -> None:
    """At ``K_MISS`` the gyro is NaN (its frame missing) and the filter holds its last reading:
    on this tool turning at a constant rate that is the reading the frame would have carried,
    so the estimates equal those of the stream that has it; with the gyro read as saturated
    there instead (the magnetic toolface's rate) they do not."""
    log, live = replayed
    stream = _offline_stream(log)
    whole = stream.gyro_rps.copy()
    whole[K_MISS] = whole[K_MISS - 1]  # the constant rate's reading
    assert np.array_equal(whole[K_MISS], whole[K_MISS + 1])
    with_frame = _offline(replace(stream, gyro_rps=whole))
    np.testing.assert_array_equal(np.rad2deg(with_frame.tf_rad), live["tf_deg"])
    np.testing.assert_array_equal(np.rad2deg(with_frame.inc_rad), live["inc_deg"])
    spoilt = whole.copy()
    spoilt[K_MISS, 2] = RANGES["gyro_range_rps"]
    not_held = _offline(replace(stream, gyro_rps=spoilt))
    assert not np.array_equal(not_held.tf_rad[K_MISS:], with_frame.tf_rad[K_MISS:])
    assert not_held.quality[K_MISS] & Quality.SATURATED and not with_frame.quality[K_MISS] & Quality.SATURATED


def test_the_peers_and_the_papers_filter_do_not_use_a_saturated_reading_either(tmp_path) -> None:
    """The filters that do not screen their input themselves (the peers, the paper's UKF, the
    baselines) are guarded: a reading at or beyond the configuration's full scale is made NaN and
    flagged ``SATURATED`` by the guard, on the live path (``hil replay -f vqf``, frame by frame)
    as offline (the same decoded stream, its meta's ranges): equal. Without the ranges the
    saturated reading would be used, and the estimate differs."""
    log = _log(tmp_path / "sat.blf")
    out = tmp_path / "vqf.parquet"
    assert main(["hil", "replay", str(log), "-f", "vqf", "--gravity", str(G), "-o", str(out)]) == 0
    live = pq.read_table(out).to_pydict()
    stream = _offline_stream(log)
    empty = SensorStream(t_s=np.empty(0), accel_mps2=np.empty((0, 3)), meta=stream.meta)
    offline = make_filter("vqf", FilterConfig.from_stream(empty)).run(stream)
    np.testing.assert_allclose(live["inc_deg"], np.rad2deg(offline.inc_rad), rtol=0, atol=1e-9)
    np.testing.assert_allclose(live["tf_deg"], np.rad2deg(offline.tf_rad), rtol=0, atol=1e-9)
    sat = np.flatnonzero(offline.quality & Quality.SATURATED).tolist()
    assert sat == list(K_SAT)
    assert all(np.array(live["quality"])[list(K_SAT)] & Quality.SATURATED)
    unguarded_meta = {k: v for k, v in stream.meta.items() if k not in RANGES}
    empty = replace(empty, meta=unguarded_meta)
    used = make_filter("vqf", FilterConfig.from_stream(empty)).run(replace(stream, meta=unguarded_meta))
    assert not np.allclose(used.tf_rad[K_SAT[0] : K_MISS], offline.tf_rad[K_SAT[0] : K_MISS], atol=1e-6)
    assert not np.any(used.quality & Quality.SATURATED)
