"""The site and tool descriptions: normal gravity, the IGRF, sensor axes, sidecars and precedence."""

from __future__ import annotations

import datetime
import math
from pathlib import Path

import numpy as np
import ppigrf
import pytest
from scipy.spatial.transform import Rotation

from rssbench.errors import InputError
from rssbench.sim.describe import describe, site_from_flags
from rssbench.sim.site import SiteDescription, normal_gravity
from rssbench.sim.stream import SensorStream
from rssbench.sim.streamio import read_stream, write_stream
from rssbench.sim.tool import ToolDescription, axes_matrix, builtin_tools

# -- normal gravity -----------------------------------------------------------------------------


@pytest.mark.parametrize("lat", [0.0, 17.0, 36.0, 45.0, 60.0, -75.0, 90.0])
def test_normal_gravity_is_somiglianas_closed_form(lat: float) -> None:
    """Against Somigliana's formula in its a/b form with the WGS-84 constants (not the k/e^2 form
    the code uses)."""
    a, b = 6378137.0, 6356752.314245  # WGS-84 semi-axes
    ge, gp = 9.7803253359, 9.8321849378  # normal gravity at the equator and at the pole
    c2, s2 = math.cos(math.radians(lat)) ** 2, math.sin(math.radians(lat)) ** 2
    expected = (a * ge * c2 + b * gp * s2) / math.sqrt(a * a * c2 + b * b * s2)
    assert normal_gravity(lat) == pytest.approx(expected, abs=1e-9)


def test_gravity_grows_downhole_by_free_air_minus_two_bouguer_slabs() -> None:
    g0, g3 = normal_gravity(36.0), normal_gravity(36.0, 3000.0)
    big_g = 6.674e-11
    per_m = 0.3086e-5 - 4.0 * math.pi * big_g * 2670.0  # 0.0846 mGal/m
    assert g3 - g0 == pytest.approx(3000.0 * per_m, rel=1e-9)
    assert 0.08e-5 < per_m < 0.09e-5  # the textbook figure, about +0.085 mGal per metre


# -- the site --------------------------------------------------------------------------------------


def test_site_gives_the_igrf_field_and_normal_gravity() -> None:
    s = SiteDescription.parse("36.0,118.5,2026-12-01,2500")
    m = s.meta()
    east, north, up = (
        float(np.ravel(c)[0]) for c in ppigrf.igrf(118.5, 36.0, -2.5, datetime.datetime(2026, 12, 1))
    )
    assert m["total_field_nT"] == pytest.approx(math.sqrt(east**2 + north**2 + up**2), abs=1e-6)
    assert m["dip_deg"] == pytest.approx(math.degrees(math.atan2(-up, math.hypot(north, east))), abs=1e-9)
    assert m["declination_deg"] == pytest.approx(math.degrees(math.atan2(east, north)), abs=1e-9)
    assert m["g_mps2"] == pytest.approx(normal_gravity(36.0, 2500.0))
    assert m["latitude_deg"] == 36.0
    assert "IGRF" in s.summary() and "normal gravity" in s.summary()


def test_explicit_values_win_one_by_one_over_the_site() -> None:
    s = site_from_flags(site="36,118.5", declination_deg=-6.0, gravity_mps2=9.79)
    m = s.meta()
    assert m["declination_deg"] == -6.0 and m["g_mps2"] == 9.79
    assert m["total_field_nT"] == pytest.approx(SiteDescription.parse("36,118.5").meta()["total_field_nT"])


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("36", "expected LAT,LON"),
        ("36,118.5,2026-13-01", "expected an ISO date"),
        ("95,118.5", "latitude: '95', expected -90 to 90"),
        ("36,abc", "longitude: 'abc', expected a number"),
        ("36,118,2026-01-01,-5", "TVD: '-5', expected 0 to 12000"),
        ("36,118,2026-01-01,nan", "TVD: 'nan'"),
    ],
)
def test_a_bad_site_is_one_line_naming_the_part(text: str, words: str) -> None:
    with pytest.raises(InputError, match=words.replace("[", r"\[").replace("(", r"\(")):
        SiteDescription.parse(text)


def test_flag_values_are_checked() -> None:
    with pytest.raises(InputError, match="--dip: nan"):
        site_from_flags(dip_deg=float("nan"))
    with pytest.raises(InputError, match=r"--gravity: 0\.0"):
        site_from_flags(gravity_mps2=0.0)


# -- the tool ----------------------------------------------------------------------------------------


def _tool_stream(n: int = 50, seed: int = 1) -> tuple[SensorStream, np.ndarray]:
    """Random attitudes, the closed-form readings in tool axes (gravity convention)."""
    rng = np.random.default_rng(seed)
    angles = np.column_stack([rng.uniform(0, 360, n), rng.uniform(5, 175, n), rng.uniform(0, 360, n)])
    c_nb = Rotation.from_euler("ZYZ", angles, degrees=True).as_matrix()
    g_b = np.einsum("nji,j->ni", c_nb, [0.0, 0.0, 9.81])
    b_b = np.einsum("nji,j->ni", c_nb, [30000.0, -3000.0, 40000.0])
    w_b = rng.normal(0.0, 1.0, (n, 3))
    return SensorStream(t_s=np.arange(n) * 0.01, accel_mps2=g_b, mag_nT=b_b, gyro_rps=w_b), angles


def test_axes_turn_sensor_columns_into_tool_axes(tmp_path: Path) -> None:
    """A board turned 90 deg about z (sensor x = tool -y, sensor y = tool x) reporting specific
    force: the readings, written by hand in sensor axes, come back as the tool-axis truth."""
    tool_stream, _ = _tool_stream()
    g, b, w = tool_stream.accel_mps2, tool_stream.mag_nT, tool_stream.gyro_rps

    def sensor(v: np.ndarray) -> np.ndarray:  # what the board's own axes read
        return np.column_stack([-v[:, 1], v[:, 0], v[:, 2]])

    raw = SensorStream(t_s=tool_stream.t_s, accel_mps2=-sensor(g), mag_nT=sensor(b), gyro_rps=sensor(w))
    (tmp_path / "board.toml").write_text(
        '[accelerometer]\naxes = ["-y", "x", "z"]\nconvention = "specific_force"\n'
        '[magnetometer]\naxes = ["-y", "x", "z"]\n[gyro]\naxes = ["-y", "x", "z"]\n'
    )
    back = ToolDescription.load(tmp_path / "board.toml").to_tool_axes(raw)
    np.testing.assert_allclose(back.accel_mps2, g, atol=1e-12)
    np.testing.assert_allclose(back.mag_nT, b, atol=1e-9)
    np.testing.assert_allclose(back.gyro_rps, w, atol=1e-12)


def test_each_chains_delay_reaches_the_filter(tmp_path: Path) -> None:
    """``delay_s`` of each sensor table is that chain's meta key, and rss-ukf refers the
    accelerometer's and magnetometer's to the gyro's (the time of the attitude it carries)."""
    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.rss_ukf import RssUKF

    (tmp_path / "t.toml").write_text(
        "[accelerometer]\ndelay_s = 0.012\n[magnetometer]\ndelay_s = 0.010\n[gyro]\ndelay_s = 0.004\n"
    )
    meta = ToolDescription.load(tmp_path / "t.toml").meta()
    assert (meta["sensor_delay_s"], meta["mag_delay_s"], meta["gyro_delay_s"]) == (0.012, 0.010, 0.004)
    filt = RssUKF(
        FilterConfig(
            dt_s=0.01, options={k: meta[k] for k in ("sensor_delay_s", "mag_delay_s", "gyro_delay_s")}
        )
    )
    assert (filt.delay_s, filt.mag_delay_s, filt.lead_s) == pytest.approx((0.008, 0.006, 0.004), abs=1e-15)
    # a stream without a gyro: its rate is the magnetometer's, the gyro's delay does not apply
    from rssbench.sim.stream import SensorStream

    t = np.arange(3) * 0.01
    for gyro, lead in ((np.zeros((3, 3)), True), (None, False)):
        stream = SensorStream(t_s=t, accel_mps2=np.tile([0.0, 0.0, 9.8], (3, 1)), gyro_rps=gyro, meta=meta)
        assert ("gyro_delay_s" in FilterConfig.from_stream(stream).options) is lead
    (tmp_path / "bad.toml").write_text("[gyro]\ndelay_s = -0.004\n")
    with pytest.raises(InputError, match=r"gyro\.delay_s"):
        ToolDescription.load(tmp_path / "bad.toml")


def test_axes_matrix_is_a_proper_rotation_or_refused() -> None:
    m = axes_matrix(("-y", "x", "z"), "t")
    assert np.allclose(m @ m.T, np.eye(3)) and np.linalg.det(m) == pytest.approx(1.0)
    assert np.allclose(m @ [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0])  # the sensor's x reads the tool's -y
    with pytest.raises(InputError, match="left-handed"):
        axes_matrix(("y", "x", "z"), "t")
    with pytest.raises(InputError, match="each of x, y, z exactly once"):
        axes_matrix(("x", "x", "z"), "t")
    with pytest.raises(InputError, match=r"axes\[1\] = 'q'"):
        axes_matrix(("x", "q", "z"), "t")


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("[accelerometer]\nradius_m = -1\n", "accelerometer.radius_m = -1, expected 0 to 0.5 m"),
        ("[accelerometer]\nradius_m = 'a'\n", "accelerometer.radius_m = 'a', expected a number"),
        ("[accelerometer]\nconvention = 'up'\n", "accelerometer.convention = 'up'"),
        ("[gyro]\nspeed = 1\n", "gyro.speed: unknown key"),
        ("[magnetometer]\naxes = ['x', 'y']\n", "magnetometer.axes"),
        ("colour = 'red'\n", "colour: unknown key"),
    ],
)
def test_a_bad_tool_file_is_one_line_naming_the_key(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "tool.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=words.replace("[", r"\[")) as info:
        ToolDescription.load(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_builtin_tools_load() -> None:
    names = builtin_tools()
    assert {"rssbench-strapdown", "mems-imu", "example-rotated-board"} <= set(names)
    for name in names:
        ToolDescription.load(name)  # every shipped profile is valid
    with pytest.raises(InputError, match="no such file or built-in tool"):
        ToolDescription.load("no-such-tool")


def test_the_tools_accelerometer_bias_is_rss_ukfs_prior(tmp_path: Path) -> None:
    """A tool file's ``bias_mps2`` reaches rss-ukf as the prior 1-sigma of its bias estimate
    (the built-in MWD profile: ISCWSA's 0.004 m/s^2); without it, the default 0.01 g; 0 switches
    the estimate off; beyond 10 m/s^2 the file is refused, naming the key."""
    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.rss_ukf import RssUKF, RssUKFParams

    stream, _ = _tool_stream()
    site = site_from_flags(latitude_deg=30.0, field_total_nT=50000.0, dip_deg=50.0, declination_deg=0.0)
    priors = {}
    for label, tool in (("mwd", "rssbench-strapdown"), ("none", None)):
        described = describe(None, site, tool).apply(stream)
        f = RssUKF(FilterConfig.from_stream(described))
        priors[label] = (f._p0_bias, f._bias_est, float(np.sqrt(f.accel_bias[1][0, 0])))
    assert priors["mwd"] == (0.004, True, 0.004)
    assert priors["none"] == (RssUKFParams().p0_accel_bias_mps2, True, 0.1)
    path = tmp_path / "zero.toml"
    path.write_text("[accelerometer]\nbias_mps2 = 0.0\n")
    described = describe(None, site, str(path)).apply(stream)
    assert not RssUKF(FilterConfig.from_stream(described))._bias_est
    path.write_text("[accelerometer]\nbias_mps2 = 20.0\n")
    with pytest.raises(InputError, match=r"accelerometer\.bias_mps2"):
        ToolDescription.load(path)


# -- sidecars and precedence ---------------------------------------------------------------------


def test_a_sidecar_is_read_and_flags_win(tmp_path: Path) -> None:
    stream, _ = _tool_stream()
    csv = write_stream(stream, tmp_path / "log.csv")
    (tmp_path / "log.toml").write_text(
        '[site]\nlatitude_deg = 36.0\nlongitude_deg = 118.5\ndate = "2026-12-01"\ntvd_m = 2500.0\n'
        '[tool]\nprofile = "rssbench-strapdown"\n'
    )
    d = describe(csv)
    assert d.sidecar == tmp_path / "log.toml" and d.tool is not None and d.tool.name == "rssbench-strapdown"
    applied = d.apply(read_stream(csv))
    assert applied.meta["g_mps2"] == pytest.approx(normal_gravity(36.0, 2500.0))
    assert applied.meta["accel_range_mps2"] == 160.0
    # a flag wins over the sidecar; a tool file over the sidecar's tool
    d2 = describe(csv, site_from_flags(gravity_mps2=9.8, declination_deg=1.5), tool="mems-imu")
    m2 = d2.apply(read_stream(csv)).meta
    assert m2["g_mps2"] == 9.8 and m2["declination_deg"] == 1.5 and m2["tool"] == "mems-imu"
    assert m2["total_field_nT"] == pytest.approx(d.meta()["total_field_nT"])  # still the sidecar's site
    assert "sidecar" in d.summary() and "not given" not in d.summary().split("sidecar")[0]


def test_the_description_wins_over_parquet_metadata(tmp_path: Path) -> None:
    stream, _ = _tool_stream()
    stream = SensorStream(
        t_s=stream.t_s, accel_mps2=stream.accel_mps2, mag_nT=stream.mag_nT,
        meta={"g_mps2": 9.7, "declination_deg": 3.0, "radial_offset_m": 0.05},
    )  # fmt: skip
    pq = write_stream(stream, tmp_path / "s.parquet")
    plain = describe(pq).apply(read_stream(pq))
    assert plain.meta["g_mps2"] == 9.7 and plain.meta["radial_offset_m"] == 0.05  # metadata kept
    over = describe(pq, site_from_flags(site="10,20")).apply(read_stream(pq))
    assert over.meta["g_mps2"] == pytest.approx(normal_gravity(10.0)) and over.meta["radial_offset_m"] == 0.05


def test_a_bad_sidecar_is_one_line(tmp_path: Path) -> None:
    stream, _ = _tool_stream()
    csv = write_stream(stream, tmp_path / "log.csv")
    (tmp_path / "log.toml").write_text("[site]\nlatitude_deg = '36'\n")
    with pytest.raises(InputError, match=r"log.toml: site.latitude_deg: '36', expected a number"):
        describe(csv)
    (tmp_path / "log.toml").write_text("[place]\n")
    with pytest.raises(InputError, match="place: unknown table"):
        describe(csv)


def test_the_commands_line_says_what_rss_ukf_estimates(capsys) -> None:
    """``describe_line``: the field's total and dip are said to be learnt only where nobody gave
    them; the velocity always; gravity where nobody gave it, and the accelerometer's bias where a
    site (its latitude: normal gravity) did; a filter that estimates nothing gets no such clause."""
    from rssbench.describe_cli import describe_line
    from rssbench.filter.rss_ukf import RssUKFParams

    assert RssUKFParams().use_velocity_state and RssUKFParams().estimate_accel_bias
    site = describe(
        None, site_from_flags(field_total_nT=50000.0, dip_deg=60.0, declination_deg=1.0, latitude_deg=30.0)
    )
    bare = describe(None, site_from_flags(declination_deg=1.0))
    lines = {}
    for label, d, name in (("site", site, "rss-ukf"), ("bare", bare, "rss-ukf"), ("raw", bare, "raw")):
        describe_line("filter", d, {}, name)
        lines[label] = capsys.readouterr().err.strip()
    assert all(len(v.splitlines()) == 1 for v in lines.values())
    for label in ("site", "bare"):
        assert "rss-ukf estimates: gyro bias, velocity" in lines[label]
    assert "the accelerometer's bias" in lines["site"] and "gravity (" not in lines["site"]
    assert "gravity (" in lines["bare"] and "the accelerometer's bias" not in lines["bare"]
    assert "reference field's total and dip" in lines["bare"]
    assert "reference field's total and dip" not in lines["site"]
    assert "estimates" not in lines["raw"]


def test_the_commands_line_names_only_what_the_files_channels_allow(capsys) -> None:
    """The same line for a file without a gyro: no gyro bias, gyro noise or lever arm (its
    estimate needs the measured rate), the rate from the magnetic toolface instead; without a
    magnetometer: no hard iron and no field, the earth rate's state instead; with both, both
    channels' estimates and not the no-magnetometer alternative."""
    from rssbench.describe_cli import describe_line

    bare = describe(None, site_from_flags())
    lines = {}
    cases = (("no gyro", ("mag",)), ("no mag", ("gyro",)), ("both", ("mag", "gyro")), ("none", ()))
    for label, channels in cases:
        describe_line("filter", bare, {}, "rss-ukf", channels)
        lines[label] = capsys.readouterr().err.strip()
    assert "gyro bias" not in lines["no gyro"] and "lever arm" not in lines["no gyro"]
    assert "magnetic toolface (no gyro)" in lines["no gyro"] and "hard iron" in lines["no gyro"]
    assert "hard iron" not in lines["no mag"] and "reference field" not in lines["no mag"]
    assert all(w in lines["no mag"] for w in ("earth rate", "gyro bias", "lever arm"))
    assert "earth rate" not in lines["both"]
    # the accelerometer alone: no toolface rate (no magnetometer) and no earth rate (no gyro)
    assert all(w not in lines["none"] for w in ("toolface", "earth rate", "hard iron", "gyro", "lever arm"))
    assert "velocity" in lines["none"]
    assert all(w in lines["both"] for w in ("hard iron", "reference field", "gyro bias", "lever arm"))
