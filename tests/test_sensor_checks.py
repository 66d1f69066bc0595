"""The readings' units and conventions against the data contract and the site
(``filter/interface/checks.sensor_warnings``), on the independent generator's streams: each
common mix-up of a tool's own log (a gyro in deg/s, time in milliseconds, a reversed gyro, an
accelerometer in g or reading the specific force, a magnetometer in uT or gauss) gives its one
warning, a correct stream none; and ``rssbench filter`` prints them and runs on (the data keep
flowing), and says so when no row of its output is an estimate."""

from __future__ import annotations

from dataclasses import replace

import foreign_gen as fg
import numpy as np
import pytest

from rssbench import cli
from rssbench.filter.interface.checks import _gyro_turn_factor, sensor_warnings

GEN = replace(fg.baseline(), duration_s=20.0)


@pytest.fixture(scope="module")
def cols():
    return fg.generate(GEN)


def arrays(cols):
    t = cols["t_s"]
    a = np.column_stack([cols[k] for k in fg.ACCEL])
    m = np.column_stack([cols[k] for k in fg.MAG])
    w = np.column_stack([cols[k] for k in fg.GYRO])
    return t, a, m, w


SITE = {"g_mps2": GEN.g_mps2, "dip_deg": GEN.dip_deg}


def test_a_stream_in_the_contract_gives_no_warning(cols):
    t, a, m, w = arrays(cols)
    assert sensor_warnings(t, a, m, w, SITE) == []
    assert sensor_warnings(t, a, None, None, {}) == []  # nothing to compare: nothing said


@pytest.mark.parametrize(
    ("mixup", "expected"),
    [
        ("gyro in deg/s", "rates in deg/s"),
        ("time in ms", "t_s in milliseconds"),
        ("gyro reversed", "opposite to the magnetometer"),
        ("accel in g", "in g? expected m/s^2"),
        ("specific force", "reads the specific force"),
        ("mag in uT", "in uT? expected nT"),
        ("mag in gauss", "in gauss? expected nT"),
    ],
)
def test_each_mixup_gives_its_one_warning(cols, mixup, expected):
    t, a, m, w = arrays(cols)
    t, a, m, w = {
        "gyro in deg/s": (t, a, m, np.rad2deg(w)),
        "time in ms": (t * 1000.0, a, m, w),
        "gyro reversed": (t, a, m, -w),
        "accel in g": (t, a / 9.80665, m, w),
        "specific force": (t, -a, m, w),
        "mag in uT": (t, a, m / 1000.0, w),
        "mag in gauss": (t, a, m / 1.0e5, w),
    }[mixup]
    warnings = sensor_warnings(t, a, m, w, SITE)
    assert len(warnings) == 1, warnings
    assert expected in warnings[0]
    assert "\n" not in warnings[0]


def test_the_gyro_factor_is_the_magnetometer_turn_over_the_gyro_rate(cols):
    """A gyro reading 2.5 times the rate (no unit it could be): the factor printed is 1 / 2.5 to
    0.5 % (the chord of a 0.13 rad step against its arc: (w dt)^2 / 24 = 0.07 %), with no unit
    guessed. A hard iron fixed in the tool frame does not turn with the field and is solved for
    with the factor: 30 % of the field (a magnet beside the sensor) leaves it at 1 to 1 %. A gyro
    in r/min gets its hint, and an accelerometer scaled by a gyro unit's factor gets no gyro hint."""
    import re

    t, a, m, w = arrays(cols)
    (warning,) = sensor_warnings(t, a, m, 2.5 * w, SITE)
    k = float(re.search(r"turns ([0-9.]+) times", warning).group(1))
    assert k == pytest.approx(1 / 2.5, rel=5e-3) and "a wrong unit, axis or time base?" in warning
    iron = 0.3 * GEN.field_nT * np.array([0.6, -0.8, 0.0])
    assert _gyro_turn_factor(t, m + iron, w) == pytest.approx(1.0, rel=1e-2)
    assert sensor_warnings(t, a, m + iron, w, {}) == []
    (rpm,) = sensor_warnings(t, a, m, w * 60.0 / (2.0 * np.pi), SITE)
    assert "rates in r/min?" in rpm
    (acc,) = sensor_warnings(t, a * np.pi / 180.0, m, w, {"g_mps2": GEN.g_mps2})
    assert acc.startswith("accelerometer:") and "deg/s" not in acc


@pytest.mark.parametrize(("rate_hz", "rpm"), [(10.0, 140.0), (20.0, 270.0), (10.0, 60.0)])
def test_steps_too_long_for_the_small_angle_relation_are_not_judged(rate_hz, rpm):
    """At 10 Hz and 140 r/min a sample turns the tool 1.5 rad: the magnetometer's chord is
    ``sin(a) / a`` of the arc, and a field near the tool axis keeps the chord short. Such steps
    (over GYRO_MAX_STEP_RAD about the gyro's axis) are left out: no false alarm on a correct slow
    log, inclination 25 deg, azimuth 354 deg."""
    s = replace(fg.baseline(), rate_hz=rate_hz, rpm=rpm, inc_deg=25.0, azi_deg=354.0, duration_s=60.0)
    t, a, m, w = arrays(fg.generate(s))
    assert sensor_warnings(t, a, m, w, {"g_mps2": s.g_mps2, "dip_deg": s.dip_deg}) == []


def test_a_hand_held_recording_is_judged_over_windows():
    """BROAD's slow rotations (a hand-held MEMS IMU, real data): single steps are mostly the
    magnetometer's noise, windows of them are the turn, so the gyro is judged: in rad/s within
    the tolerance and silent; in deg/s, reversed, or on a clock in ms, each its warning."""
    from pathlib import Path

    from rssbench.sim.broad import read_broad

    broad = Path(__file__).resolve().parents[2] / "shared" / "data" / "broad"  # beside the checkout
    path = broad / "02_undisturbed_slow_rotation_B.mat"
    if not path.exists():
        pytest.skip("BROAD data not present")
    st = read_broad(path)
    t, a, m, w = st.t_s, st.accel_mps2, st.mag_nT, st.gyro_rps
    assert sensor_warnings(t, a, m, w, {"g_mps2": 9.81}) == []
    assert 0.9 < _gyro_turn_factor(t, m, w) < 1.1
    mixups = (((t, np.rad2deg(w)), "deg/s"), ((t, -w), "opposite"), ((t * 1e3, w), "milliseconds"))
    for (tt, ww), hint in mixups:
        (warning,) = sensor_warnings(tt, a, m, ww, {})
        assert hint in warning


def test_too_little_turn_is_not_judged(cols):
    """A tool that turned under GYRO_CHECK_MIN_TURN_RAD: the gyro is not compared."""
    t, a, m, w = arrays(cols)
    n = 3  # 0.03 s at 120 r/min: 0.25 rad in two steps
    assert sensor_warnings(t[:n], a[:n], m[:n], np.rad2deg(w[:n]), {}) == []
    assert "deg/s" in sensor_warnings(t[:200], a[:200], m[:200], np.rad2deg(w[:200]), {})[0]


def test_filter_prints_the_warning_and_runs_on(tmp_path, capsys, cols):
    """A gyro logged in deg/s given to ``rssbench filter`` with the site's flags: one warning line
    on stderr naming the file, exit 0, every sample written."""
    bad = dict(cols)
    for k in fg.GYRO:
        bad[k] = np.rad2deg(cols[k])
    path = fg.write_csv(bad, tmp_path / "degps.csv")
    out = tmp_path / "o.csv"
    site = ["--field-total", str(GEN.field_nT), "--dip", str(GEN.dip_deg)]
    assert cli.main(["filter", str(path), "-o", str(out), *site, "--latitude", str(GEN.latitude_deg)]) == 0
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.startswith("rssbench: warning:")]
    assert len(lines) == 1 and f"{path.name}: gyro:" in lines[0] and "deg/s" in lines[0]
    assert len(out.read_text().splitlines()) == len(cols["t_s"]) + 1


def test_filter_says_when_no_row_is_an_estimate(tmp_path, capsys, cols):
    """An accelerometer that is NaN on every row: the output is the placeholder throughout, and
    the command says so on stderr with the flag that explains it (exit 0: the file is complete)."""
    bad = dict(cols)
    for k in fg.ACCEL:
        bad[k] = np.full_like(cols[k], np.nan)
    path = fg.write_csv(bad, tmp_path / "noaccel.csv")
    assert cli.main(["filter", str(path), "-o", str(tmp_path / "o.csv"), "--gravity", "9.8"]) == 0
    err = capsys.readouterr().err
    n = len(cols["t_s"])
    assert f"no sample gave an estimate: all {n:,} rows" in err and f"missing or dead (1) on {n:,}" in err
    capsys.readouterr()
    good = fg.write_csv(cols, tmp_path / "good.csv")
    assert cli.main(["filter", str(good), "-o", str(tmp_path / "g.csv"), "--gravity", "9.8"]) == 0
    assert "no sample gave an estimate" not in capsys.readouterr().err
    # imufusion flags its first 3 s settling, but they are estimates (not the placeholder): a
    # 2.5 s file is all settling rows and no warning
    short = fg.write_csv({k: v[:250] for k, v in cols.items()}, tmp_path / "short.csv")
    argv = ["filter", str(short), "-f", "imufusion", "-o", str(tmp_path / "i.csv"), "--gravity", "9.8"]
    assert cli.main(argv) == 0
    assert "no sample gave an estimate" not in capsys.readouterr().err
    rows = np.genfromtxt(tmp_path / "i.csv", delimiter=",", names=True)
    assert np.all(rows["quality"].astype(int) & 64) and np.all(np.abs(rows["inc_deg"]) > 1.0)


@pytest.mark.parametrize(
    "label", ["vib-2g", "roll-stabilised", "shocks-5g", "radius-0.05m", "stick-slip-0-200rpm"]
)
def test_no_false_alarm_on_heavy_vibration_or_a_still_sensor(label):
    """2 g of vibration lengthens the accelerometer's reading (its median twice g: not a unit),
    and a roll-stabilised sensor's magnetometer only shows its noise, which no gyro factor
    explains: neither is judged a mix-up, nor are shocks, a lever arm or stick-slip."""
    s = replace(fg.factor_matrix()[label], duration_s=20.0)
    t, a, m, w = arrays(fg.generate(s))
    assert sensor_warnings(t, a, m, w, {"g_mps2": s.g_mps2, "dip_deg": s.dip_deg}) == []
