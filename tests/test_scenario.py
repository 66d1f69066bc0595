"""Scenario files: validation with one-line errors, defaults, resolved round trip, built-ins."""

import dataclasses
import tomllib

import pytest

from rssbench.errors import InputError
from rssbench.sim.scenario import Scenario, builtin_names, dump_scenario, load_scenario, with_overrides

BUILTINS = {"paper", "rotating-150rpm-steering", "stick-slip", "near-vertical", "horizontal-east", "sliding",
            "build-10-40", "turn", "tangent-hold", "controller-step"}  # fmt: skip


def write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


def test_builtins_exist_and_load():
    assert set(builtin_names()) == BUILTINS
    paper = load_scenario("paper")
    assert (paper.hole.inc_deg, paper.hole.azi_deg, paper.drive.rpm) == (9.6, 84.0, 60.0)
    assert paper.site.latitude_deg == 36.0 and paper.site.g_mps2 == 9.78
    assert paper.sensor.sample_rate_hz == pytest.approx(1 / 0.03)
    assert paper.sensor.mounting == "roll-stabilised" and paper.sensor.accel.colored_noise
    assert load_scenario("near-vertical").hole.inc_deg == 1.0
    he = load_scenario("horizontal-east")
    assert (he.hole.inc_deg, he.hole.azi_deg) == (90.0, 90.0)
    sl = load_scenario("sliding")
    assert sl.drive.mode == "sliding" and not sl.ribs.enabled
    assert load_scenario("stick-slip").drive.mode == "string"
    # the steering scenarios drill (600 m/h) with rss-ukf's toolface and attitude in the loop
    for name, mode in (("build-10-40", "build"), ("turn", "build"), ("tangent-hold", "hold"),
                       ("controller-step", "build")):  # fmt: skip
        s = load_scenario(name)
        assert s.drilling.rop_m_per_h == 600.0 and s.control.mode == mode and s.control.toolface == "filter"
    assert load_scenario("build-10-40").control.rate_deg_per_30m == 3.0


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_resolved_scenario_round_trips(tmp_path, name):
    s = load_scenario(name)
    path = dump_scenario(s, tmp_path / "resolved.toml")
    back = load_scenario(path)
    assert back == s
    # every default is written out
    data = tomllib.loads(path.read_text())
    assert set(data["sensor"]["accel"]) == {f.name for f in dataclasses.fields(type(s.sensor.accel))}


def test_partial_file_fills_defaults(tmp_path):
    s = load_scenario(write(tmp_path, "[hole]\ninc_deg = 45.0\n"))
    assert s.hole.inc_deg == 45.0
    assert s.hole.diameter_in == Scenario().hole.diameter_in
    assert s.bha == Scenario().bha


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ("[hole]\nincl_deg = 3\n", ["s.toml", "unknown key 'hole.incl_deg'", "inc_deg"]),
        ("bogus = 1\n", ["unknown key 'bogus'"]),
        ('[hole]\ninc_deg = "steep"\n', ["hole.inc_deg", "'steep'", "expected a number"]),
        ("[hole]\ninc_deg = 200.0\n", ["hole.inc_deg = 200.0", "out of range", "allowed 0 to 120"]),
        ('[sensor]\nmounting = "gimbal"\n', ["sensor.mounting", "'gimbal'", "roll-stabilised"]),
        ("[ribs]\nenabled = 1\n", ["ribs.enabled", "true or false"]),
        ("seed = 1.5\n", ["seed", "whole number"]),
        ("hole = 3\n", ["hole = 3", "expected a table"]),
        ("[sensor.accel]\nnoise_mps2 = -1.0\n", ["sensor.accel.noise_mps2", "-1.0", "out of range"]),
        ("[bha]\ncollar_od_in = 9.0\n[hole]\ndiameter_in = 8.5\n", ["collar_od_in", "diameter_in"]),
        ("[sensor]\nsample_rate_hz = 300.0\n", ["physics_rate_hz / sample_rate_hz", "whole number"]),
        ("[noise]\nxi = -2.0\n", ["noise.xi", "out of range"]),
        ("[hole\n", ["not valid TOML"]),
        ('[site]\ndate = "2400-01-01"\n', ["s.toml", "site.date = '2400-01-01'", "IGRF model's range"]),
        ('[site]\ndate = "tomorrow"\n', ["s.toml", "site.date = 'tomorrow'", "ISO date"]),
    ],
)
def test_bad_values_are_one_line_errors(tmp_path, text, needles):
    with pytest.raises(InputError) as err:
        load_scenario(write(tmp_path, text))
    msg = str(err.value)
    assert "\n" not in msg
    for n in needles:
        assert n in msg, (n, msg)


def test_unknown_builtin_and_missing_file():
    with pytest.raises(InputError, match="not a file and not built in"):
        load_scenario("no-such-scenario")
    with pytest.raises(InputError, match="no such scenario file"):
        load_scenario("missing.toml")


def test_overrides_are_validated():
    s = with_overrides(load_scenario("paper"), duration_s=5.0, seed=3)
    assert (s.duration_s, s.seed) == (5.0, 3)
    with pytest.raises(InputError, match="duration_s = -1"):
        with_overrides(s, duration_s=-1.0)


def test_a_byte_order_mark_is_allowed(tmp_path):
    """A scenario saved by an editor that writes a UTF-8 byte-order mark reads as without one
    (before: 'not valid TOML: Invalid statement (at line 1, column 1)')."""
    text = 'name = "bom"\n[drive]\nrpm = 90.0\n'
    plain, marked = tmp_path / "plain.toml", tmp_path / "marked.toml"
    plain.write_text(text, encoding="utf-8")
    marked.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    assert load_scenario(marked) == dataclasses.replace(load_scenario(plain))
    assert load_scenario(marked).drive.rpm == 90.0


def test_a_bad_date_stops_the_simulation_before_anything_is_written(tmp_path):
    """``rssbench sim`` on a scenario whose date the IGRF cannot take: one line naming the file
    and the key, and no output folder (before: 'date: ... outside' without either, after the
    folder and its scenario.toml were written)."""
    import subprocess
    import sys

    path = tmp_path / "late.toml"
    path.write_text('name = "late"\n[site]\ndate = "2400-01-01"\n')
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, "-m", "rssbench", "sim", str(path), "-o", str(out), "--duration", "1"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"{path}: site.date = '2400-01-01'" in result.stderr.strip().splitlines()[-1]
    assert not out.exists()
