"""Pairing of sensor frames into samples: any order, counter wrap, gaps, repeats, late and stale channels."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from rssbench.hil.assembler import Assembler
from rssbench.hil.dbc import Codec, Decoded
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
    assert h.out[1][0].accel_mps2[0] == CODEC.full_scale()["accel_range_mps2"][0]  # x's, exactly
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


# -- unwrapping a short counter by the frames' times ------------------------------------------------
# A 4-bit counter at 1 kHz (a cycle of 16 ms), frames built as Decoded parts with the bus times
# given: ``t = T0 + k dt + delay``.

T0 = 1000.0
VALUES = {"accel": {"x": 0.0, "y": 0.0, "z": 9.8}, "mag": {"x": 20000.0, "y": 0.0, "z": 40000.0}}


class Paced:
    """An Assembler of accelerometer and magnetometer at ``dt`` with an ``m``-sample counter."""

    def __init__(self, dt: float = 1e-3, m: int = 16, roles=("accel", "mag")) -> None:
        self.dt, self.m, self.roles = dt, m, roles
        self.status = HilStatus()
        self.out: list[tuple[float, int, int]] = []
        self.asm = Assembler(roles, dt, lambda f, fl, k: self.out.append((f.t_s, fl, k)), self.status,
                             counter_modulo=m)  # fmt: skip

    def frame(self, role: str, k: int, t: float) -> None:
        self.asm.push(Decoded(role, VALUES[role], k % self.m, False, t))

    def sample(self, k: int, t: float) -> None:
        for r in self.roles:
            self.frame(r, k, t)

    def run(self, times: dict[int, float]) -> None:
        """Every part of each sample ``k`` at ``times[k]``, in the order of the times."""
        for k, t in sorted(times.items(), key=lambda kt: (kt[1], kt[0])):
            self.sample(k, t)
        self.asm.finish()

    def ks(self) -> list[int]:
        return [k for *_, k in self.out]

    def assert_times_exact(self) -> None:
        """t_s is the counter's: k dt (sample 0 is the first), exactly."""
        assert [t for t, *_ in self.out] == [k * self.dt for k in self.ks()]


@pytest.mark.parametrize("ppm", [-200.0, -1000.0])
def test_a_tool_clock_fast_over_a_silence_is_placed_right(ppm: float) -> None:
    """An 8-bit counter at 1 kHz whose tool clock runs fast (``ppm`` negative: its samples come
    early against the host's clock), silent for 3 s, then on its own clock again: its first frame
    after the silence comes 0.6 (3) samples before the arrival line the frames before it drew. It
    is the 3,000th sample on, one gap of 2,999 (the review's case: the rule without the drift
    margin read it a cycle, 256 samples, too low, and every later time 256 ms short)."""
    p = Paced(m=256)
    dt = p.dt
    scale = 1.0 + ppm * 1e-6
    ks = list(range(200)) + list(range(3200, 3400))
    p.run({k: T0 + k * dt * scale for k in ks})
    assert p.ks() == ks
    assert p.status.counter_gaps == 2 * (3200 - 200)  # the silence's samples, once per channel
    p.assert_times_exact()


def test_a_latency_floor_that_drops_after_a_loss_is_placed_right() -> None:
    """A 4-bit counter at 1 kHz: the frames before a loss of 10 samples queued 0.6 ms behind a
    busy bus (a steady extra latency), the frames after it on time, so 0.6 samples before the
    line the earlier ones drew: the loss is counted once and the times stay exact (the review's
    case: the rule without the latency margin dropped six samples as repeats and counted no gap)."""
    p = Paced()
    dt = p.dt
    times = {k: T0 + k * dt + 0.6e-3 for k in range(100)}
    times.update({k: T0 + k * dt for k in range(110, 300)})
    p.run(times)
    assert p.ks() == list(range(100)) + list(range(110, 300))
    assert p.status.counter_gaps == 2 * 10 and p.status.repeats == 0  # once per channel
    p.assert_times_exact()


def old_rule(counter: int, t: float, ref: tuple[int, float], dt: float, m: int) -> int:
    """The unwrap this replaced: the index congruent to the counter nearest to the last accepted
    frame's index plus the time since it, in samples."""
    k_exp = ref[0] + round((t - ref[1]) / dt)
    return k_exp + ((counter - k_exp + m // 2) % m) - m // 2


@pytest.mark.parametrize("stall", [9, 12, 14])
def test_a_stall_under_a_whole_cycle_then_a_burst_is_no_gap(stall: int) -> None:
    """The sender stalls ``stall`` ms (samples) at sample 100, then sends the held samples in a
    burst, 10 us apart, and is on time again: no gap, every sample's time k dt. The old rule read
    the first frame after any stall beyond half the cycle (8 ms) a whole cycle on (16 samples).
    Up to the cycle less the early margin (``UNWRAP_TOLERANCE`` and ``EARLY_LATENCY_S``: 1.5
    samples at 1 kHz), so 14 ms; a 15 ms stall reads as a cycle (next test)."""
    p = Paced()
    dt = p.dt
    times = {k: T0 + k * dt for k in range(300)}
    for i, k in enumerate(range(100, 100 + stall + 1)):
        times[k] = T0 + (100 + stall) * dt + i * 1e-5
    p.run(times)
    assert p.ks() == list(range(300)) and all(fl == 0 for _, fl, _ in p.out)
    assert p.status.counter_gaps == p.status.repeats == p.status.late == 0
    p.assert_times_exact()
    assert old_rule(100 % 16, times[100], (99, times[99]), dt, 16) == 100 + 16  # a false gap of 16


@pytest.mark.parametrize("lost", [20, 40])
def test_a_true_loss_with_frames_on_time_is_counted_exactly(lost: int) -> None:
    """``lost`` samples (more than one and more than two 4-bit cycles) not sent, the frames on
    time around them, the last one before them 0.7 samples late (jitter: the line is the
    earliest frames', not the last one's): the gap counted once per channel, the times right."""
    p = Paced()
    dt = p.dt
    times = {k: T0 + k * dt for k in range(200) if not 50 <= k < 50 + lost}
    times[49] += 0.7 * dt
    p.run(times)
    assert p.ks() == sorted(times)
    assert p.status.counter_gaps == 2 * lost and p.status.repeats == p.status.late == 0
    flagged = [k for _, fl, k in p.out if fl]
    assert flagged == [50 + lost] and p.out[50][1] == LinkFlag.COUNTER_GAP
    p.assert_times_exact()


@pytest.mark.parametrize("ppm", [200.0, -200.0])
def test_clock_drift_and_jitter_over_60_s_are_followed(ppm: float) -> None:
    """The tool's clock 200 ppm slow or fast against the bus's (12 ms, 12 samples, over the 60 s),
    each part delayed at random by up to 0.4 samples (fixed seed), 20 samples lost at 55 s, a
    stall of 12 ms at 58 s caught up in a burst: the loss counted exactly, no other gap, no
    repeat, every time k dt. (Against a line that did not slide the slow clock's frames would be
    11.6 samples late at 58 s, and the stall's, 24 samples then, read as a cycle on.)"""
    p = Paced()
    dt, n = p.dt, 60_000
    rng = np.random.default_rng(7)
    k = np.array([k for k in range(n) if not 55_000 <= k < 55_020])
    t = T0 + k[:, None] * dt * (1.0 + ppm * 1e-6) + rng.uniform(0.0, 0.4 * dt, size=(len(k), 2))
    stall = (k >= 58_000) & (k <= 58_012)
    t[stall] = t[k == 58_012].max() + 1e-5 * np.arange(2 * stall.sum()).reshape(-1, 2)
    for i in np.lexsort((np.tile([0, 1], len(k)), t.ravel())):  # bus order: by time
        j, r = divmod(int(i), 2)
        p.frame(p.roles[r], int(k[j]), float(t[j, r]))
    p.asm.finish()
    assert p.ks() == k.tolist()
    assert p.status.counter_gaps == 2 * 20 and p.status.repeats == p.status.late == 0
    assert [k for _, fl, k in p.out if fl] == [55_020]
    p.assert_times_exact()


def test_a_sender_that_falls_behind_and_stays_behind_is_no_gap() -> None:
    """From sample 100 on every frame 10 ms (10 samples) late, for good: no gap (the old rule:
    one cycle of 16), the line follows (a true loss later is placed right on the new line)."""
    p = Paced()
    dt = p.dt
    times = {k: T0 + k * dt + (0.010 if k >= 100 else 0.0) for k in range(400) if not 300 <= k < 330}
    p.run(times)
    assert p.ks() == sorted(times)
    assert p.status.counter_gaps == 2 * 30 and [k for _, fl, k in p.out if fl] == [330]
    p.assert_times_exact()
    assert old_rule(100 % 16, times[100], (99, times[99]), dt, 16) == 116


def test_a_tool_silent_3_s_then_on_time_is_one_gap() -> None:
    """Silent 3 s (3,000 samples, 187.5 cycles), then on time again: the silence's samples counted
    as a gap once per channel, on the first sample after it, the times right."""
    p = Paced()
    dt = p.dt
    times = {k: T0 + k * dt for k in [*range(100), *range(3100, 3200)]}
    p.run(times)
    assert p.ks() == sorted(times)
    assert p.status.counter_gaps == 2 * 3000 and [k for _, fl, k in p.out if fl] == [3100]
    p.assert_times_exact()


def test_a_sender_faster_than_the_bus_clock_is_unwrapped_by_its_counter() -> None:
    """Every frame 10 us after the one before (a test's sender, a replay at speed: all early): the
    counter alone places them, a loss under half a cycle counted, a repeat dropped."""
    p = Paced()
    kept = [k for k in range(100) if not 40 <= k < 46]  # 6 lost: the counter on by 7, under half
    t = T0
    for k in kept:
        p.sample(k, t)
        if k == 60:
            p.frame("accel", 60, t + 5e-6)  # a repeat
        t += 1e-5
    p.asm.finish()
    assert p.ks() == kept
    assert p.status.counter_gaps == 2 * 6 and p.status.repeats == 1 and p.status.late == 0
    assert [k for _, fl, k in p.out if fl] == [46, 61]
    p.assert_times_exact()


def test_parts_of_one_sample_at_different_times_and_a_late_part() -> None:
    """The magnetometer part of each sample 0.6 samples after the accelerometer's; sample 20's
    arrives after the next sample's accelerometer part (late: dropped, flagged)."""
    p = Paced()
    dt = p.dt
    for k in range(50):
        p.frame("accel", k, T0 + k * dt)
        if k == 21:
            p.frame("mag", 20, T0 + (k + 0.3) * dt)
        if k != 20:
            p.frame("mag", k, T0 + (k + 0.6) * dt)
    p.asm.finish()
    assert p.ks() == list(range(50))
    assert p.status.late == 1 and p.status.counter_gaps == p.status.repeats == 0
    flags = {k: fl for _, fl, k in p.out if fl}
    assert flags == {20: LinkFlag.CHANNEL_MISSING, 21: LinkFlag.REPEAT}
    p.assert_times_exact()


def test_a_frame_older_than_the_sample_being_filled_is_late() -> None:
    """Sample 2's accelerometer frame after a frame of sample 3, whose own accelerometer frame is
    lost: late (before: it filled sample 3, which went on with sample 2's reading)."""
    h = Harness()
    h.sample(0)
    h.sample(1)
    h.send("mag", 3)
    h.send("accel", 2)
    h.send("gyro", 3)
    h.send("status", 3)
    h.sample(4)
    h.asm.finish()
    assert [k for *_, k in h.out] == [0, 1, 4]
    assert h.status.late == 1 and h.out[2][1] & LinkFlag.REPEAT


def test_a_sender_at_a_tenth_of_the_rate_that_pauses_is_no_gap() -> None:
    """An 8-bit counter at 100 Hz, the sender throttled to a tenth of that (a test's tool waiting
    for a runner QEMU slows: 10 samples late more every sample, far more than a cycle within the
    window), paused 1.8 s (180 samples: beyond half the cycle, under three quarters) at sample
    100: no gap (the old rule: a cycle on after the pause)."""
    p = Paced(dt=0.01, m=256)
    times = {k: T0 + k * 0.1 + (1.8 if k >= 100 else 0.0) for k in range(300)}
    p.run(times)
    assert p.ks() == list(range(300)) and p.status.counter_gaps == p.status.repeats == 0
    p.assert_times_exact()
    assert old_rule(100, times[100], (99, times[99]), 0.01, 256) == 100 + 256


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_arrival_line_is_the_sliding_minimum_and_keeps_one_entry_per_sample(seed: int) -> None:
    """``_track`` against a brute force: after each accepted frame (a sample's parts arrive one to
    four times, each later by a jitter; samples skipped now and then), the line's front is the
    minimum of ``t - k dt`` over the frames of the last ``window`` samples; its offsets increase,
    it holds no sample twice (a later part of the newest sample, never the minimum while the
    first is in, is not appended: the early return), and its newest entry is the newest sample."""
    rng = np.random.default_rng(seed)
    asm = Harness().asm
    seen: list[tuple[int, float]] = []
    k = 0
    for _ in range(2000):
        k += int(rng.choice([1, 1, 1, 2, 5]))
        t0 = 1000.0 + k * DT + rng.uniform(0.0, 0.004)
        for part in range(int(rng.integers(1, 5))):
            t = t0 + part * rng.uniform(0.0, 0.002)
            asm._track(k, t)
            seen.append((k, t))
            seen = [(kk, tt) for kk, tt in seen if kk >= k - asm.window]
            line = list(asm._line)
            offs = [(tt - asm._t0) - kk * DT for kk, tt in seen]
            assert line[0][1] == pytest.approx(min(offs), abs=1e-12)
            assert line[-1][0] == k
            ks = [e[0] for e in line]
            assert len(ks) == len(set(ks))
            assert all(a[1] < b[1] for a, b in itertools.pairwise(line))
