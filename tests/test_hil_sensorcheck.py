"""The offline unit and sign checks on a live tool's first samples (``hil run``) and on a replayed
log (``hil replay``): the tool is the exact closed-form one of ``hilkit.tool_values`` (a tool
turning at 60 r/min in a straight hole), its frames real python-can frames on a virtual bus."""

from __future__ import annotations

import math
import threading
import time

import can
import numpy as np
import pytest
from hilkit import G, tool_values

from rssbench.cli import main
from rssbench.hil.dbc import Codec
from rssbench.hil.sensorcheck import LiveSensorCheck
from rssbench.sim.stream import SensorFrame

DT = 0.01
CODEC = Codec()


def _frame(k: int, gyro_scale: float = 1.0, accel_scale: float = 1.0, dt: float = DT) -> SensorFrame:
    v = tool_values(k, dt)
    vec = lambda role: np.array([v[role][a] for a in "xyz"])  # noqa: E731
    return SensorFrame(k * dt, vec("accel") * accel_scale, vec("mag"), vec("gyro") * gyro_scale, 60.0)


def _check(n: int, window_s: float = 10.0, meta: dict | None = None, **scale) -> LiveSensorCheck:
    said: list[str] = []
    check = LiveSensorCheck(meta or {}, DT, said.append, window_s=window_s)
    for k in range(n):
        check(_frame(k, **scale))
    check.finish()
    check.finish()  # a second finish reports nothing again
    head = f"warning: the tool's first {n:,} samples ({(n - 1) * DT:.3g} s): "
    assert said == [head + w for w in check.warnings]
    return check


def test_a_right_tool_gets_no_warning() -> None:
    assert _check(500, meta={"g_mps2": G, "dip_deg": 64.5}).warnings == []


@pytest.mark.parametrize(
    ("scale", "words"),
    [
        ({"gyro_scale": 180.0 / math.pi}, "deg/s"),
        ({"gyro_scale": -1.0}, "sign or axes opposite"),
        ({"accel_scale": 1.0 / G}, "in g?"),
    ],
)
def test_a_unit_or_sign_mix_up_in_the_first_samples_is_said_once(scale: dict, words: str) -> None:
    check = _check(500, meta={"g_mps2": G}, **scale)
    assert len(check.warnings) == 1, check.warnings
    assert words in check.warnings[0], check.warnings


def test_the_check_runs_once_the_window_is_full_and_ignores_what_comes_after() -> None:
    said: list[str] = []
    check = LiveSensorCheck({}, DT, said.append, window_s=2.0)  # 200 samples
    for k in range(200):
        check(_frame(k, gyro_scale=-1.0))
    check._thread.join(timeout=60)  # started by the 200th sample, on its own thread
    assert check.checked and len(said) == 1 and "first 200 samples" in said[0]
    for k in range(200, 400):  # a right gyro later changes nothing: the window is the start
        check(_frame(k))
    assert check.finish() == check.warnings and len(said) == 1


def test_a_tool_without_gyro_or_magnetometer_is_checked_on_what_it_has() -> None:
    said: list[str] = []
    check = LiveSensorCheck({"g_mps2": G}, DT, said.append)
    for k in range(300):
        f = _frame(k, accel_scale=1.0 / G)
        check(SensorFrame(f.t_s, f.accel_mps2))
    assert len(check.finish()) == 1 and "in g?" in said[0]


def _run_against_tool(tmp_path, capsys, gyro_sign: float, *extra: str) -> tuple[int, str, object]:
    """``hil run -f raw`` for 1 s on a virtual channel, a tool thread sending frames whose gyro is
    multiplied by ``gyro_sign`` (a mapping's sign error when -1)."""
    channel = f"check{int(gyro_sign > 0)}"
    stop = threading.Event()

    def tool() -> None:
        bus = can.Bus(interface="virtual", channel=channel)
        k = 0
        while not stop.is_set():
            values = tool_values(k, DT)
            values["gyro"] = {a: gyro_sign * v for a, v in values["gyro"].items()}
            for role, v in values.items():
                bus.send(CODEC.encode(role, v, counter=k))
            k += 1
            time.sleep(0.002)
        bus.shutdown()

    t = threading.Thread(target=tool, daemon=True)
    t.start()
    log = tmp_path / f"run{channel}.blf"
    try:
        argv = ["hil", "run", "-i", "virtual", "-c", channel, "--duration", "1", "--log", str(log)]
        rc = main([*argv, "-f", "raw", *extra])
    finally:
        stop.set()
        t.join(timeout=60)
    return rc, capsys.readouterr().err, log


def test_hil_run_warns_of_a_reversed_gyro_and_replay_says_the_same(tmp_path, capsys) -> None:
    rc, err, log = _run_against_tool(tmp_path, capsys, -1.0)
    assert rc == 0, err
    lines = [ln for ln in err.splitlines() if "the tool's first" in ln]
    assert len(lines) == 1 and lines[0].startswith("rssbench hil: warning:"), err
    assert "sign or axes opposite" in lines[0], err
    assert main(["hil", "replay", str(log), "-f", "raw"]) == 0
    again = [ln for ln in capsys.readouterr().err.splitlines() if "the tool's first" in ln]
    assert len(again) == 1 and again[0].split(": gyro:")[1] == lines[0].split(": gyro:")[1], again


def test_hil_run_of_a_right_tool_says_nothing_of_its_sensors_and_what_it_used(tmp_path, capsys) -> None:
    """No warning; and the one line ``rssbench filter`` prints, with the site the flags gave."""
    site = ("--site", "36.2,120.3,2026-06-01", "--gravity", "9.78")
    rc, err, log = _run_against_tool(tmp_path, capsys, 1.0, *site)
    assert rc == 0, err
    assert "the tool's first" not in err and "warning" not in err, err
    used = [ln for ln in err.splitlines() if ln.startswith("rssbench hil run: site: 36.2 N 120.3 E")]
    assert len(used) == 1 and "g 9.78" in used[0] and "tool: none given" in used[0], err
    assert main(["hil", "replay", str(log), "-f", "rss-ukf", "--gravity", "9.78"]) == 0
    said = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("rssbench hil replay: ")]
    assert len(said) == 1 and "rss-ukf estimates: gyro bias" in said[0] and "hard iron" in said[0], said


def test_a_fast_tool_is_checked_on_every_kth_sample_and_still_judged() -> None:
    """At 1 kHz the 10 s window keeps every fifth sample (2,000): a reversed gyro is still seen,
    and the line names the samples the window spanned."""
    said: list[str] = []
    dt = 0.001
    check = LiveSensorCheck({}, dt, said.append)
    assert check._stride == 5
    for k in range(10_500):
        check(_frame(k, gyro_scale=-1.0, dt=dt))
    assert check.finish() and len(said) == 1 and check._n == 2000, said
    assert "first 10,000 samples (10 s)" in said[0] and "sign or axes opposite" in said[0], said


@pytest.mark.parametrize("phase", [0, 2, 4])
def test_a_magnetometer_and_gyro_at_a_fifth_of_the_rate_are_kept_at_any_phase(phase) -> None:
    """At 1 kHz (every fifth sample kept) a magnetometer in uT and a reversed gyro, both read on
    every fifth sample only (NaN between) at ``phase``: the kept samples are those that carry
    them, so both mix-ups are said whatever the phase (a fixed stride kept phase 0 only)."""
    dt = 0.001
    said: list[str] = []
    check = LiveSensorCheck({}, dt, said.append)
    nan3 = np.full(3, np.nan)
    for k in range(10_000):
        f = _frame(k, gyro_scale=-1.0, dt=dt)
        on = k % 5 == phase
        check(SensorFrame(f.t_s, f.accel_mps2, f.mag_nT * 1e-3 if on else nan3, f.gyro_rps if on else nan3))
    found = check.finish()
    assert len(found) == 2, found
    assert any("in uT?" in w for w in found) and any("sign or axes opposite" in w for w in found), found


def test_a_status_frame_at_a_tenth_of_the_rate_still_gives_the_aliasing_warning() -> None:
    """The rotary speed from a status frame on every tenth sample (NaN between), at a phase no
    stride keeps: the latest speed goes with each kept sample, and the bit's mesh vibration
    (1,200 r/min x 3 = 60 Hz) above the 50 Hz Nyquist frequency of 100 Hz samples is said."""
    said: list[str] = []
    check = LiveSensorCheck({}, DT, said.append, max_samples=200)  # 1,000 samples: every fifth
    assert check._stride == 5
    for k in range(1000):
        f = _frame(k)
        check(SensorFrame(f.t_s, f.accel_mps2, f.mag_nT, f.gyro_rps, 1200.0 if k % 10 == 3 else float("nan")))
    found = check.finish()
    assert len(found) == 1 and "aliases to" in found[0] and "rpm 1200" in found[0], found
