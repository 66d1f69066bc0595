"""Pairing of sensor frames into samples: any order, counter wrap, gaps, repeats, late and stale channels."""

from __future__ import annotations

import numpy as np
import pytest

from rssbench.hil.assembler import Assembler
from rssbench.hil.dbc import Codec
from rssbench.hil.status import HilStatus, LinkFlag
from rssbench.sim.stream import Quality

DT = 0.01
CODEC = Codec()
ROLES = ("accel", "mag", "gyro", "status")


def sample_values(k: int) -> dict[str, dict[str, float]]:
    """Distinct, exactly representable values per sample (multiples of each LSB)."""
    return {
        "accel": {"x": 0.005 * k, "y": -0.01 * k, "z": 9.8},
        "mag": {"x": 4.0 * k, "y": 20000.0, "z": 40000.0},
        "gyro": {"x": 0.0, "y": 0.002 * k, "z": 1.0},
        "status": {"rpm": 0.1 * k},
    }


class Harness:
    def __init__(self, roles=ROLES, stale: float = 5.0) -> None:
        self.status = HilStatus()
        self.out: list[tuple] = []
        self.asm = Assembler(
            roles, DT, lambda f, flags, k: self.out.append((f, flags, k)), self.status, stale
        )

    def send(self, role: str, k: int, t: float | None = None, counter: int | None = None) -> None:
        msg = CODEC.encode(role, sample_values(k)[role], counter=k if counter is None else counter)
        msg.timestamp = 1000.0 + (k * DT if t is None else t)
        self.asm.push(CODEC.decode(msg))

    def sample(self, k: int, roles=ROLES, t: float | None = None) -> None:
        for r in roles:
            self.send(r, k, t)


def test_any_order_and_counter_wrap() -> None:
    h = Harness()
    rng = np.random.default_rng(1)
    for k in range(600):  # the 8-bit counter wraps twice
        h.sample(k, tuple(rng.permutation(ROLES)))
    h.asm.finish()
    ks = [k for _, _, k in h.out]
    assert ks == list(range(600))
    for f, flags, k in h.out:
        assert flags == 0
        assert f.t_s == pytest.approx(k * DT)
        assert f.accel_mps2[0] == pytest.approx(0.005 * k) and f.mag_nT[0] == pytest.approx(4.0 * k)
        assert f.gyro_rps[1] == pytest.approx(0.002 * k) and f.rpm == pytest.approx(0.1 * k)
    assert h.status.counter_gaps == h.status.repeats == h.status.late == 0


def test_first_sample_waits_then_each_goes_on_when_complete() -> None:
    h = Harness()
    h.sample(0)
    assert h.out == []  # the first sample waits for a frame of the next one
    h.send("accel", 1)
    assert [k for *_, k in h.out] == [0]
    for r in ROLES[1:]:
        h.send(r, 1)
    assert [k for *_, k in h.out] == [0, 1]  # complete: sent on without waiting for sample 2


def test_gap_longer_than_counter_range_is_placed_by_time() -> None:
    h = Harness()
    for k in range(5):
        h.sample(k)
    for k in range(305, 310):  # 300 samples lost: counter 305 % 256 = 49 placed by the clock
        h.sample(k)
    h.asm.finish()
    ks = [k for *_, k in h.out]
    assert ks == [*range(5), *range(305, 310)]
    assert h.out[5][0].t_s == pytest.approx(305 * DT)
    assert h.out[5][1] & LinkFlag.COUNTER_GAP and h.out[6][1] == 0
    assert h.status.counter_gaps == 4 * 300


def test_repeat_and_late_frames_are_dropped_and_flagged() -> None:
    h = Harness()
    for k in range(3):
        h.sample(k)
    h.send("accel", 3)
    h.send("accel", 3)  # repeat
    for r in ROLES[1:]:
        h.send(r, 3)
    h.send("mag", 2)  # late: sample 2 was sent on
    h.sample(4)
    h.sample(5)
    h.asm.finish()
    assert [k for *_, k in h.out] == [0, 1, 2, 3, 4, 5]
    flags = {k: fl for _, fl, k in h.out}
    assert flags[3] & LinkFlag.REPEAT and flags[4] & LinkFlag.REPEAT and flags[5] == 0
    assert h.status.repeats == 2 and h.status.late == 0  # the late mag is below its own last counter
    assert h.out[3][0].accel_mps2[0] == pytest.approx(0.015)


def test_missing_channel_is_nan_and_flagged() -> None:
    h = Harness()
    for k in range(4):
        h.sample(k, ROLES if k != 2 else ("accel", "gyro", "status"))
    h.asm.finish()
    f, flags, k = h.out[2]
    assert k == 2 and np.all(np.isnan(f.mag_nT)) and flags & LinkFlag.CHANNEL_MISSING
    assert h.out[3][1] & LinkFlag.COUNTER_GAP  # mag's counter jumped 1 -> 3
    assert np.all(np.isfinite(h.out[3][0].mag_nT))


def test_stale_channel_is_not_waited_for() -> None:
    h = Harness(stale=5)
    for k in range(3):
        h.sample(k)
    last_out = {}
    for k in range(3, 20):  # the magnetometer stops
        h.sample(k, ("accel", "gyro", "status"))
        last_out[k] = h.out[-1][2]
    # Samples 3-7 each wait for the next one (mag still expected); after 5 samples without it
    # mag is stale and sample 8 on goes out as soon as its frames are in.
    assert [last_out[k] for k in range(3, 8)] == [2, 3, 4, 5, 6]
    assert all(last_out[k] == k for k in range(8, 20))
    assert all(fl & LinkFlag.CHANNEL_MISSING for _, fl, k in h.out if k >= 3)
    assert all(np.all(np.isnan(f.mag_nT)) for f, _, k in h.out if k >= 3)
    h.sample(20)  # mag is back: expected again from the next sample
    h.send("accel", 21)
    assert h.out[-1][2] == 20 and np.all(np.isfinite(h.out[-1][0].mag_nT))
    assert h.out[-1][1] & LinkFlag.COUNTER_GAP
    assert h.status.missing_channel == 17


def test_sample_without_accelerometer_is_dropped() -> None:
    h = Harness()
    h.sample(0)
    h.sample(1)
    h.sample(2, ("mag", "gyro", "status"))
    h.sample(3)
    h.asm.finish()
    assert [k for *_, k in h.out] == [0, 1, 3]
    assert h.out[2][1] & LinkFlag.CHANNEL_MISSING and h.out[2][1] & LinkFlag.COUNTER_GAP


def test_saturated_frame_flags_the_sample() -> None:
    h = Harness()
    h.sample(0)
    msg = CODEC.encode("accel", {"x": 500.0, "y": 0.0, "z": 9.8}, counter=1)
    msg.timestamp = 1000.0 + DT
    h.asm.push(CODEC.decode(msg))
    for r in ROLES[1:]:
        h.send(r, 1)
    h.sample(2)
    # flagged, and passed on as decoded, at the signal's limit: the filter's range check (the
    # codec's full scale in hil's filter config) then flags it and does not use it, as offline
    assert h.out[1][1] & Quality.SATURATED
    np.testing.assert_array_equal(h.out[1][0].accel_mps2, [163.835, 0.0, 9.8])
    assert h.out[1][0].accel_mps2[0] == CODEC.full_scale()["accel_range_mps2"]  # at it, exactly
    assert h.status.saturated == 1 and not h.out[0][1] & Quality.SATURATED
    assert np.all(np.isfinite(h.out[0][0].accel_mps2)) and np.all(np.isfinite(h.out[2][0].accel_mps2))


def test_without_counters_the_accelerometer_closes_a_sample(tmp_path) -> None:
    from rssbench.hil.dbc import load_mapping

    cfg = tmp_path / "m.toml"
    cfg.write_text(
        '[accel]\nx = "AccelX"\ny = "AccelY"\nz = "AccelZ"\n[mag]\nx = "MagX"\ny = "MagY"\nz = "MagZ"\n'
        '[gyro]\nmessage = ""\n[status]\nmessage = ""\nchecksum = "none"\n'.replace('checksum = "none"\n', "")
    )
    codec = Codec(load_mapping(cfg))
    out = []
    asm = Assembler(codec.sensor_roles, DT, lambda f, fl, k: out.append((f, fl, k)))
    for k in (0, 1, 2, 4):
        for role in ("mag", "accel"):
            m = codec.encode(role, sample_values(k)[role])
            m.timestamp = 5.0 + k * DT
            asm.push(codec.decode(m))
    assert [k for *_, k in out] == [0, 1, 2, 4]
    assert out[3][1] & LinkFlag.COUNTER_GAP
    assert out[1][0].mag_nT[0] == pytest.approx(4.0)
