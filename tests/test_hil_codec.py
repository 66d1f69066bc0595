"""The DBC codec against cantools decoding the same file independently; the mapping; bad input."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import can
import cantools
import pytest

from rssbench.errors import InputError
from rssbench.hil.dbc import Codec, FrameError, builtin_dbc_path, crc8_sae_j1850, load_mapping

REPO = Path(__file__).resolve().parents[1]
DB = cantools.database.load_file(str(builtin_dbc_path()))


@pytest.fixture(scope="module")
def codec() -> Codec:
    return Codec()


def test_crc8_check_value() -> None:
    # The catalogue check value of CRC-8/SAE-J1850 (reveng): "123456789" -> 0x4B.
    assert crc8_sae_j1850(b"123456789") == 0x4B


@pytest.mark.parametrize(
    ("role", "message", "values", "lsb"),
    [
        ("accel", "RSS_ACCEL", {"x": 0.123, "y": -9.7, "z": 4.2}, 0.005),
        ("mag", "RSS_MAG", {"x": 21000.0, "y": -3100.0, "z": 43000.0}, 4.0),
        ("gyro", "RSS_GYRO", {"x": 0.01, "y": -0.02, "z": 15.7}, 0.002),
    ],
)
def test_encode_matches_cantools_decode(
    codec: Codec, role: str, message: str, values: dict, lsb: float
) -> None:
    msg = codec.encode(role, values, counter=300)
    ref = DB.get_message_by_name(message).decode(bytes(msg.data))
    sig = {"accel": "Accel", "mag": "Mag", "gyro": "Gyro"}[role]
    for axis in "xyz":
        assert abs(ref[f"{sig}{axis.upper()}"] - values[axis]) <= lsb / 2 + 1e-12
    assert ref["Counter"] == 300 % 256
    # The checksum byte is the CRC over the ID bytes and the other data bytes.
    fid = msg.arbitration_id
    assert ref["Checksum"] == crc8_sae_j1850(bytes([fid & 0xFF, fid >> 8]) + bytes(msg.data[:7]))
    back = codec.decode(msg)
    for axis in "xyz":
        assert back.values[axis] == pytest.approx(ref[f"{sig}{axis.upper()}"], abs=1e-9)
    assert back.counter == 300 % 256 and not back.saturated


def test_decode_of_frames_cantools_encoded(codec: Codec) -> None:
    m = DB.get_message_by_name("RSS_STATUS")
    data = bytearray(
        m.encode(
            {"Rpm": 151.3, "SampleRate": 100, "ToolFlags": 8, "RibActive": 5, "Counter": 7, "Checksum": 0}
        )
    )
    data[7] = crc8_sae_j1850(bytes([0x03, 0x01]) + bytes(data[:7]))
    d = codec.decode(can.Message(arbitration_id=0x103, is_extended_id=False, data=data))
    assert d.role == "status" and d.counter == 7
    assert d.values["rpm"] == pytest.approx(151.3) and d.values["sample_rate"] == pytest.approx(100.0)
    assert d.values["rib_active"] == 5


def test_saturation_at_raw_limits(codec: Codec) -> None:
    msg = codec.encode("accel", {"x": 1e6, "y": -1e6, "z": 9.8}, counter=1)
    ref = DB.get_message_by_name("RSS_ACCEL").decode(bytes(msg.data), scaling=False)
    assert ref["AccelX"] == 32767 and ref["AccelY"] == -32768
    assert codec.decode(msg).saturated
    assert not codec.decode(codec.encode("accel", {"x": 163.8, "y": -163.8, "z": 0.0})).saturated


@pytest.mark.parametrize(
    ("mutate", "kind"),
    [
        (
            lambda m: can.Message(arbitration_id=m.arbitration_id, is_extended_id=False, data=m.data[:6]),
            "bad_dlc",
        ),
        (lambda m: can.Message(arbitration_id=0x7AB, is_extended_id=False, data=m.data), "unknown_id"),
        (
            lambda m: can.Message(arbitration_id=m.arbitration_id, is_extended_id=True, data=m.data),
            "unknown_id",
        ),
        (
            lambda m: can.Message(
                arbitration_id=m.arbitration_id,
                is_extended_id=False,
                data=bytes([m.data[0] ^ 1]) + m.data[1:],
            ),
            "checksum",
        ),
    ],
)
def test_bad_frames_are_rejected(codec: Codec, mutate, kind: str) -> None:
    good = codec.encode("mag", {"x": 1.0, "y": 2.0, "z": 3.0}, counter=3)
    with pytest.raises(FrameError) as err:
        codec.decode(mutate(good))
    assert err.value.kind == kind


def test_attitude_frames_nan_is_not_available(codec: Codec) -> None:
    class E:
        inc_rad, azi_rad, tf_rad = math.radians(30.0), math.radians(-10.0), float("nan")
        inc_sigma_rad, azi_sigma_rad, tf_sigma_rad = math.radians(0.2), float("nan"), 10.0

    att, sig = codec.encode_attitude(E, quality=0x1234, counter=258)
    a = DB.get_message_by_name("RSS_ATTITUDE").decode(bytes(att.data), decode_choices=False)
    s = DB.get_message_by_name("RSS_ATTITUDE_SIGMA").decode(bytes(sig.data), decode_choices=False)
    assert a["Inclination"] == pytest.approx(30.0) and a["Azimuth"] == pytest.approx(350.0)
    assert a["Toolface"] == pytest.approx(655.35)  # raw 0xFFFF: the DBC's NotAvailable
    assert a["Quality"] == 0x1234
    assert s["IncSigma"] == pytest.approx(0.2) and s["AziSigma"] == pytest.approx(65.535)
    assert s["TfSigma"] == pytest.approx(65.534)  # 573 deg saturates at the range limit
    assert s["Counter"] == 2
    back = codec.decode_attitude(att)
    assert math.isnan(back["toolface"]) and back["azimuth"] == pytest.approx(350.0)


def test_attitude_frames_keep_azimuth_and_toolface_in_one_turn(codec: Codec) -> None:
    """An azimuth and a toolface a hair below 0 (``x % 360`` of them is 360 itself) go on the bus
    as 0, not as 360 (a valid raw value of the 0-655.35 signal); a signed signal's range
    ``[-180, 180)`` the same way at its lower end."""

    class E:
        inc_rad, azi_rad, tf_rad = math.radians(30.0), -1e-17, -1e-17
        inc_sigma_rad = azi_sigma_rad = tf_sigma_rad = math.radians(0.2)

    assert math.degrees(-1e-17) % 360.0 == 360.0  # what it sent before
    att, _ = codec.encode_attitude(E, quality=0, counter=0)
    a = DB.get_message_by_name("RSS_ATTITUDE").decode(bytes(att.data), decode_choices=False)
    assert a["Azimuth"] == 0.0 and a["Toolface"] == 0.0
    signed = SimpleNamespace(signals={"toolface": SimpleNamespace(minimum=-180.0)})
    below = math.nextafter(-180.0, -math.inf)  # one ulp below the signed range's lower end
    assert (below + 180.0) % 360.0 - 180.0 == 180.0  # before: outside [-180, 180)
    assert Codec._angle(signed, "toolface", below) == -180.0
    assert Codec._angle(signed, "toolface", 190.0) == pytest.approx(-170.0)


def test_example_mapping_equals_builtin(codec: Codec) -> None:
    mapped = Codec(load_mapping(REPO / "models" / "can" / "mapping_example.toml"))
    assert mapped.sample_rate_hz() == 100.0
    for role, spec in codec.roles.items():
        assert mapped.roles[role].frame_id == spec.frame_id
        assert {k: s.name for k, s in mapped.roles[role].signals.items()} == {
            k: s.name for k, s in spec.signals.items()
        }


def _user_dbc(tmp_path: Path) -> Path:
    """Another tool's DBC: other names, accelerometer in g, no checksum checked, no gyro."""
    text = (
        builtin_dbc_path()
        .read_text()
        .replace("RSS_ACCEL", "ACC_DATA")
        .replace("AccelX", "ax_g")
        .replace("AccelY", "ay_g")
        .replace("AccelZ", "az_g")
        .replace('(0.005,0) [-163.84|163.835] "m/s2"', '(0.0005,0) [-16.384|16.3835] "g"')
    )
    path = tmp_path / "other.dbc"
    path.write_text(text)
    return path


def test_user_dbc_through_mapping(tmp_path: Path) -> None:
    _user_dbc(tmp_path)
    cfg = tmp_path / "map.toml"
    cfg.write_text(
        'dbc = "other.dbc"\nchecksum = "none"\nsample_rate_hz = 250\n'
        '[accel]\nmessage = "ACC_DATA"\nx = "ax_g"\ny = "ay_g"\nz = "az_g"\ncounter = "Counter"\n'
        "unit_scale = 9.80665\n"
        '[gyro]\nmessage = ""\n'
    )
    c = Codec(load_mapping(cfg))
    # another tool's DBC: only the roles its mapping names are mapped (not the built-in names)
    assert c.sample_rate_hz() == 250.0 and c.sensor_roles == ("accel",) and "attitude" not in c.roles
    m = DB.get_message_by_name("RSS_ACCEL")  # same layout; the user's scale is in g
    raw = {"AccelX": 2000, "AccelY": -1000, "AccelZ": 19600, "Counter": 9, "Checksum": 77}
    d = c.decode(can.Message(arbitration_id=0x100, is_extended_id=False, data=m.encode(raw, scaling=False)))
    assert d.values["z"] == pytest.approx(19600 * 0.0005 * 9.80665)
    assert d.counter == 9  # no checksum checked: 77 is just a byte


@pytest.mark.parametrize(
    ("toml", "names"),
    [
        ('[accel]\nmessage = "NOPE"\n', ["accel.message", "NOPE", "RSS_ACCEL"]),
        ('[mag]\nx = "MagQ"\n', ["mag.x", "MagQ", "RSS_MAG", "MagX"]),
        ('[mag]\nfoo = "MagX"\n', ["mag.foo", "unknown key"]),
        ('checksum = "md5"\n', ["checksum", "md5", "crc8-sae-j1850"]),
        ('dbc = "missing.dbc"\n', ["missing.dbc", "no such DBC"]),
        ("[accel\n", ["bad.toml", "not valid TOML"]),
    ],
)
def test_bad_mapping_is_one_input_error(tmp_path: Path, toml: str, names: list[str]) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    with pytest.raises(InputError) as err:
        Codec(load_mapping(cfg))
    text = str(err.value)
    assert "\n" not in text
    for n in names:
        assert n in text, (n, text)


def test_missing_mapping_file_is_one_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nope\.toml: no such mapping file, expected a TOML file$"):
        load_mapping(tmp_path / "nope.toml")


def rssbench(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rssbench", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def _assert_user_error(r: subprocess.CompletedProcess[str], *names: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rssbench: error:"), r.stderr
    for n in names:
        assert n in lines[0], (n, lines[0])


def test_cli_bad_inputs_exit_2_one_line(tmp_path: Path) -> None:
    bad_map = tmp_path / "m.toml"
    bad_map.write_text('[accel]\nz = "AccelW"\n')
    garbage = tmp_path / "garbage.dbc"
    garbage.write_text("BO_ this is not a DBC\n")
    cases = [
        (("hil", "run", "-i", "virtual", "-c", "x", "--dbc", str(tmp_path / "none.dbc")), ("none.dbc",)),
        (("hil", "run", "-i", "virtual", "-c", "x", "--dbc", str(garbage)), ("garbage.dbc", "DBC")),
        (("hil", "run", "-i", "virtual", "-c", "x", "--mapping", str(bad_map)), ("accel.z", "AccelW")),
        (("hil", "run", "-i", "bogus", "-c", "x", "--duration", "1"), ("--interface", "bogus", "socketcan")),
        (
            ("hil", "run", "-i", "socketcan", "-c", "nosuchcan0", "--duration", "1"),
            ("nosuchcan0", "cannot open"),
        ),
        (("hil", "run", "-i", "virtual", "-c", "x", "-f", "nofilter"), ("nofilter",)),
        (("hil", "replay", str(tmp_path / "nope.blf")), ("nope.blf",)),
        (("hil", "replay", str(bad_map)), ("m.toml", ".blf")),
        (("hil", "emulate", "nosuchscenario", "-i", "virtual", "-c", "x"), ("nosuchscenario",)),
        (("hil", "emulate", "paper", "-i", "virtual", "-c", "x", "--speed", "0"), ("--speed",)),
    ]
    for args, names in cases:
        _assert_user_error(rssbench(*args, cwd=tmp_path), *names)
    assert not (tmp_path / "out").exists()  # no log folder left behind by a failed start


def test_filter_config_from_scenario_equals_the_offline_one() -> None:
    """``--scenario`` gives the live filter exactly the configuration an offline run of the
    simulated stream gets; without it dt comes from the DBC's cycle time."""
    from rssbench.filter.interface.base import FilterConfig
    from rssbench.hil.setup import filter_config, live_template
    from rssbench.sim.mujoco_sim import BhaSimulator
    from rssbench.sim.scenario import load_scenario, with_overrides

    s = with_overrides(load_scenario("paper"), duration_s=1.0)
    offline = FilterConfig.from_stream(BhaSimulator(s).simulate())
    live = filter_config(live_template(s.sensor.sample_rate_hz, "paper"))
    assert live.dt_s == pytest.approx(offline.dt_s, rel=1e-9)
    assert (live.g_mps2, live.latitude_rad, live.declination_rad) == (
        offline.g_mps2,
        offline.latitude_rad,
        offline.declination_rad,
    )
    assert live.options == offline.options
    assert filter_config(live_template(Codec().sample_rate_hz())).dt_s == 0.01  # GenMsgCycleTime 10 ms
    west = filter_config(live_template(250.0), declination_deg=-6.0)
    assert west.declination_rad == pytest.approx(math.radians(-6.0))


def test_the_filters_gap_goes_on_the_wire_as_counter_gap_not_accel_stale():
    """Issue 15, defect 3: the filter's GAP (256) is bit 8, which on the wire is ACCEL_STALE
    ("attitude held"): a replay then took real frames for heartbeats. The filter's bits 0-7 go
    out as they are, its GAP as COUNTER_GAP, and the link's flags beside them."""
    from rssbench.hil.status import LinkFlag, wire_quality
    from rssbench.sim.stream import Quality

    q = wire_quality(Quality.GAP | Quality.SETTLING | Quality.MAG_DISTURBED)
    assert q == LinkFlag.COUNTER_GAP | Quality.SETTLING | Quality.MAG_DISTURBED
    assert not q & LinkFlag.ACCEL_STALE
    assert wire_quality(Quality.MISSING, LinkFlag.ACCEL_STALE) == LinkFlag.ACCEL_STALE | Quality.MISSING
    assert wire_quality(0xFF) == 0xFF  # every other filter flag unchanged
