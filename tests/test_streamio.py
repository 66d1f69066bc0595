"""Stream files (CSV and Parquet) and the filter output writer.

Oracles: numbers this file writes by hand, the simulated stream itself (round trips), an
explicit ``Rz(A) Ry(I) Rz(T)`` built with numpy for the truth quaternion, and the survey
inclination formula of ARCHITECTURE.md for the raw filter's output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from rssbench.errors import InputError
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.interface.output import COLUMNS, NO_SIGMA_COLUMNS, write_attitude
from rssbench.filter.raw import RawSurvey
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.stream import SensorStream, Truth
from rssbench.sim.streamio import read_stream, write_stream

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Hamilton, scalar first, rotating body vectors into NED."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.fixture(scope="module")
def sim_stream() -> SensorStream:
    return simulate(PaperExperiment(duration_s=3.0, seed=0))


# -- reading a hand-written CSV -----------------------------------------------------------------

HAND_CSV = (
    "t_s,ax_mps2,ay_mps2,az_mps2,mx_nT,my_nT,mz_nT,wx_rps,wy_rps,wz_rps,rpm,"
    "true_inc_deg,true_azi_deg,true_tf_deg\n"
    "0.0,0.5,-1.25,9.75,21000,-3000,43500,0.01,-0.02,6.2,59.5,10.0,84.0,30.0\n"
    "0.03,0.625,-1.5,9.7,21010.5,-2990,43510,0.011,-0.021,6.3,60.25,10.5,85.0,45.0\n"
    "0.06,-0.75,2.0,9.5,20990,-3010.25,43490,0.012,-0.022,6.4,61,11.0,270.0,350.0\n"
)


def test_hand_written_csv_reads_back_the_numbers_written(tmp_path: Path) -> None:
    s = read_stream(_write(tmp_path, "hand.csv", HAND_CSV))
    assert len(s) == 3
    np.testing.assert_array_equal(s.t_s, [0.0, 0.03, 0.06])
    np.testing.assert_array_equal(s.accel_mps2, [[0.5, -1.25, 9.75], [0.625, -1.5, 9.7], [-0.75, 2.0, 9.5]])
    np.testing.assert_array_equal(
        s.mag_nT, [[21000, -3000, 43500], [21010.5, -2990, 43510], [20990, -3010.25, 43490]]
    )
    np.testing.assert_array_equal(
        s.gyro_rps, [[0.01, -0.02, 6.2], [0.011, -0.021, 6.3], [0.012, -0.022, 6.4]]
    )
    np.testing.assert_array_equal(s.rpm, [59.5, 60.25, 61.0])
    assert s.accel_mps2.dtype == np.float64 and s.rpm.dtype == np.float64
    assert s.truth is not None
    np.testing.assert_allclose(np.rad2deg(s.truth.inc_rad), [10.0, 10.5, 11.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(s.truth.azi_rad), [84.0, 85.0, 270.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(s.truth.tf_rad), [30.0, 45.0, 350.0], rtol=0, atol=1e-12)
    # No true_q columns: the quaternion is C_nb = Rz(A) Ry(I) Rz(T) from the truth angles.
    assert s.truth.q_nb.shape == (3, 4)
    for q, (inc, azi, tf) in zip(s.truth.q_nb, [(10, 84, 30), (10.5, 85, 45), (11, 270, 350)], strict=True):
        inc, azi, tf = np.deg2rad([inc, azi, tf])
        np.testing.assert_allclose(_quat_to_matrix(q), _rz(azi) @ _ry(inc) @ _rz(tf), atol=1e-12)
    assert s.meta["source"] == str(tmp_path / "hand.csv")
    assert s.dt_s == pytest.approx(0.03)


def test_minimal_csv_has_no_optional_channels(tmp_path: Path) -> None:
    s = read_stream(_write(tmp_path, "min.csv", f"{HEADER}\n0,1,2,3\n1,4,5,6\n"))
    np.testing.assert_array_equal(s.t_s, [0.0, 1.0])
    np.testing.assert_array_equal(s.accel_mps2, [[1, 2, 3], [4, 5, 6]])
    assert s.mag_nT is None and s.gyro_rps is None and s.rpm is None and s.truth is None


# -- round trips --------------------------------------------------------------------------------


def _assert_same_stream(a: SensorStream, b: SensorStream, tol: float) -> None:
    def same(x: np.ndarray, y: np.ndarray) -> None:
        assert x.shape == y.shape
        if tol == 0.0:
            np.testing.assert_array_equal(x, y)
        else:
            np.testing.assert_allclose(x, y, rtol=tol, atol=tol)

    same(a.t_s, b.t_s)
    same(a.accel_mps2, b.accel_mps2)
    same(a.mag_nT, b.mag_nT)
    same(a.rpm, b.rpm)
    assert a.gyro_rps is None and b.gyro_rps is None
    assert a.truth is not None and b.truth is not None
    same(a.truth.inc_rad, b.truth.inc_rad)
    same(a.truth.azi_rad, b.truth.azi_rad)
    same(a.truth.tf_rad, b.truth.tf_rad)
    same(a.truth.q_nb, b.truth.q_nb)


def test_csv_round_trip(tmp_path: Path, sim_stream: SensorStream) -> None:
    path = write_stream(sim_stream, tmp_path / "s.csv")
    assert path == tmp_path / "s.csv"
    back = read_stream(path)
    assert len(back) == len(sim_stream) == 101
    _assert_same_stream(back, sim_stream, tol=1e-12)


def test_parquet_round_trip_is_exact_and_keeps_scalar_meta(tmp_path: Path, sim_stream: SensorStream) -> None:
    path = write_stream(sim_stream, tmp_path / "s.parquet")
    back = read_stream(path)
    # Sensor columns and the quaternion are stored as they are: bit for bit.
    for x, y in [
        (back.t_s, sim_stream.t_s),
        (back.accel_mps2, sim_stream.accel_mps2),
        (back.mag_nT, sim_stream.mag_nT),
        (back.rpm, sim_stream.rpm),
        (back.truth.q_nb, sim_stream.truth.q_nb),
    ]:
        np.testing.assert_array_equal(x, y)
    # The truth angles are stored in degrees, exactly rad2deg of the stream's radians ...
    table = pq.read_table(path)
    np.testing.assert_array_equal(table.column("true_tf_deg").to_numpy(), np.rad2deg(sim_stream.truth.tf_rad))
    # ... and come back as the original radians.
    _assert_same_stream(back, sim_stream, tol=0.0)
    assert back.meta["g_mps2"] == 9.78
    assert back.meta["latitude_deg"] == 36.0
    assert back.meta["declination_deg"] == -6.7
    assert back.meta["seed"] == 0
    assert back.meta["scenario"] == "paper/roll-stabilised"
    assert back.meta["source"] == str(path)
    # Non-scalar meta (nested dicts) is not carried.
    assert "experiment" not in back.meta and "noise" not in back.meta
    # FilterConfig sees the kept site data.
    cfg = FilterConfig.from_stream(back)
    assert cfg.g_mps2 == 9.78
    assert cfg.declination_rad == pytest.approx(np.deg2rad(-6.7))


def test_csv_and_parquet_columns_follow_the_interchange_names(
    tmp_path: Path, sim_stream: SensorStream
) -> None:
    expected = [
        "t_s",
        "ax_mps2",
        "ay_mps2",
        "az_mps2",
        "mx_nT",
        "my_nT",
        "mz_nT",
        "rpm",
        "true_inc_deg",
        "true_azi_deg",
        "true_tf_deg",
        "true_q0",
        "true_q1",
        "true_q2",
        "true_q3",
        "true_rpm",  # one-dimensional truth extras follow, one column each
    ]
    csv_path = write_stream(sim_stream, tmp_path / "s.csv")
    pq_path = write_stream(sim_stream, tmp_path / "s.parquet")
    assert csv_path.read_text().splitlines()[0].replace('"', "").split(",") == expected
    assert pq.read_table(pq_path).column_names == expected
    np.testing.assert_allclose(
        pacsv.read_csv(csv_path).column("true_inc_deg").to_numpy(), 9.6, rtol=0, atol=1e-12
    )


# -- bad inputs ---------------------------------------------------------------------------------


def _error(path: Path) -> str:
    with pytest.raises(InputError) as info:
        read_stream(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    return message


def test_missing_required_column(tmp_path: Path) -> None:
    path = _write(tmp_path, "noaz.csv", "t_s,ax_mps2,ay_mps2\n0,1,2\n0.1,1,2\n")
    msg = _error(path)
    assert "missing column az_mps2" in msg


def test_missing_time_column(tmp_path: Path) -> None:
    path = _write(tmp_path, "not.csv", "ax_mps2,ay_mps2,az_mps2\n1,2,3\n")
    assert "missing column t_s" in _error(path)


def test_non_increasing_time_names_the_row_and_values(tmp_path: Path) -> None:
    path = _write(tmp_path, "back.csv", f"{HEADER}\n0.0,1,2,3\n0.25,1,2,3\n0.125,1,2,3\n")
    msg = _error(path)
    assert "column t_s" in msg
    assert "row 3" in msg  # rows count data rows from 1: the third sample goes back in time
    assert "0.125" in msg and "0.25" in msg
    assert "increasing" in msg


def test_repeated_time_is_not_increasing(tmp_path: Path) -> None:
    path = _write(tmp_path, "same.csv", f"{HEADER}\n0.0,1,2,3\n0.5,1,2,3\n0.5,1,2,3\n")
    msg = _error(path)
    assert "column t_s" in msg and "row 3" in msg


def test_empty_time_cell_is_an_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "notime.csv", f"{HEADER}\n0.0,1,2,3\n,1,2,3\n")
    msg = _error(path)
    assert "column t_s" in msg and "row 2" in msg


@pytest.mark.parametrize("text", ["inf", "-inf"])
def test_infinite_value(tmp_path: Path, text: str) -> None:
    path = _write(tmp_path, "inf.csv", f"{HEADER}\n0,1,2,3\n0.1,1,2,{text}\n")
    msg = _error(path)
    assert "column az_mps2" in msg and "row 2" in msg
    assert "inf" in msg


def test_non_numeric_text(tmp_path: Path) -> None:
    path = _write(tmp_path, "text.csv", f"{HEADER}\n0,1,2,3\n0.1,1,abc,3\n0.2,1,2,3\n")
    msg = _error(path)
    assert "column ay_mps2" in msg and "row 2" in msg
    assert "'abc'" in msg


def test_error_values_are_plain_numbers(tmp_path: Path) -> None:
    """A user reads ``inf`` or ``0.125``, not numpy's repr of a scalar (``np.float64(inf)``)."""
    inf = _error(_write(tmp_path, "inf.csv", f"{HEADER}\n0,1,2,inf\n"))
    back = _error(_write(tmp_path, "back.csv", f"{HEADER}\n0.0,1,2,3\n0.25,1,2,3\n0.125,1,2,3\n"))
    assert "np.float64" not in inf, inf
    assert "np.float64" not in back, back
    assert "row 1: inf" in inf
    assert "0.125 after 0.25" in back


def test_empty_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "empty.csv", "")
    assert path.stat().st_size == 0
    assert "empty" in _error(path)


def test_header_only_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "header.csv", HEADER + "\n")
    assert "no samples" in _error(path)


def test_mag_triple_with_one_column_missing(tmp_path: Path) -> None:
    path = _write(tmp_path, "mag.csv", f"{HEADER},mx_nT,my_nT\n0,1,2,3,20000,-3000\n")
    msg = _error(path)
    assert "missing column mz_nT" in msg
    assert "all or none" in msg


def test_unknown_suffix(tmp_path: Path) -> None:
    path = _write(tmp_path, "stream.json", f"{HEADER}\n0,1,2,3\n")
    msg = _error(path)
    assert "'.json'" in msg


def test_missing_file(tmp_path: Path) -> None:
    assert "no such file" in _error(tmp_path / "absent.csv")


def test_unknown_suffix_on_write(tmp_path: Path, sim_stream: SensorStream) -> None:
    with pytest.raises(InputError, match=r"\.json"):
        write_stream(sim_stream, tmp_path / "s.json")
    assert not (tmp_path / "s.json").exists()


# -- dropouts -----------------------------------------------------------------------------------


def test_empty_cell_and_nan_are_dropouts(tmp_path: Path) -> None:
    text = (
        f"{HEADER},mx_nT,my_nT,mz_nT,rpm\n"
        "0.0,1,,3,20000,-3000,43000,60\n"
        "0.1,1,NaN,3,20000,-3000,43000,\n"
        "0.2,1,2,3,,-3000,43000,61\n"
    )
    s = read_stream(_write(tmp_path, "drop.csv", text))
    np.testing.assert_array_equal(np.isnan(s.accel_mps2[:, 1]), [True, True, False])
    np.testing.assert_array_equal(s.accel_mps2[:, [0, 2]], [[1, 3], [1, 3], [1, 3]])
    assert s.accel_mps2[2, 1] == 2.0
    np.testing.assert_array_equal(np.isnan(s.mag_nT[:, 0]), [False, False, True])
    np.testing.assert_array_equal(s.mag_nT[:2, 0], [20000, 20000])
    np.testing.assert_array_equal(np.isnan(s.rpm), [False, True, False])
    np.testing.assert_array_equal(s.rpm[[0, 2]], [60.0, 61.0])


def test_all_empty_sensor_column_is_all_dropouts(tmp_path: Path) -> None:
    s = read_stream(_write(tmp_path, "allnan.csv", f"{HEADER}\n0,1,,3\n1,4,,6\n"))
    assert s.accel_mps2.dtype == np.float64
    assert np.all(np.isnan(s.accel_mps2[:, 1]))
    np.testing.assert_array_equal(s.accel_mps2[:, 0], [1, 4])


# -- filter output ------------------------------------------------------------------------------


def test_write_attitude_csv_columns_and_inclination(tmp_path: Path, sim_stream: SensorStream) -> None:
    att = RawSurvey(FilterConfig.from_stream(sim_stream)).run(sim_stream)
    path = write_attitude(att, tmp_path / "att.csv")
    table = pacsv.read_csv(path)
    # raw has no error model: no sigma columns (rather than columns of NaN)
    assert tuple(table.column_names) == NO_SIGMA_COLUMNS
    assert set(COLUMNS) - set(NO_SIGMA_COLUMNS) == {"inc_sigma_deg", "azi_sigma_deg", "tf_sigma_deg"}
    assert table.num_rows == len(sim_stream)
    np.testing.assert_array_equal(table.column("t_s").to_numpy(), sim_stream.t_s)
    inc_deg = table.column("inc_deg").to_numpy()
    np.testing.assert_allclose(inc_deg, np.rad2deg(att.inc_rad), rtol=1e-12, atol=1e-12)
    # The raw filter's inclination is the survey formula on the accelerometer.
    g = sim_stream.accel_mps2
    expected = np.rad2deg(np.arctan2(np.hypot(g[:, 0], g[:, 1]), g[:, 2]))
    np.testing.assert_allclose(inc_deg, expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(
        np.column_stack([table.column(c).to_numpy() for c in ("fax_mps2", "fay_mps2", "faz_mps2")]),
        g,
        rtol=1e-12,
        atol=1e-12,
    )
    assert pa.types.is_integer(table.column("quality").type)


def test_write_attitude_unknown_suffix(tmp_path: Path, sim_stream: SensorStream) -> None:
    att = RawSurvey(FilterConfig.from_stream(sim_stream)).run(sim_stream)
    with pytest.raises(InputError, match=r"att\.txt"):
        write_attitude(att, tmp_path / "att.txt")


def test_truth_extras_round_trip_and_chunked_writer_equals_one_shot(
    tmp_path: Path, sim_stream: SensorStream
) -> None:
    from rssbench.sim.streamio import StreamWriter

    back = read_stream(write_stream(sim_stream, tmp_path / "one.parquet"))
    np.testing.assert_array_equal(back.truth.extra["true_rpm"], sim_stream.truth.extra["true_rpm"])
    half = len(sim_stream) // 2
    parts = [
        SensorStream(
            t_s=sim_stream.t_s[sl],
            accel_mps2=sim_stream.accel_mps2[sl],
            mag_nT=sim_stream.mag_nT[sl],
            rpm=sim_stream.rpm[sl],
            truth=Truth(
                q_nb=sim_stream.truth.q_nb[sl],
                inc_rad=sim_stream.truth.inc_rad[sl],
                azi_rad=sim_stream.truth.azi_rad[sl],
                tf_rad=sim_stream.truth.tf_rad[sl],
                extra={"true_rpm": sim_stream.truth.extra["true_rpm"][sl]},
            ),
        )
        for sl in (slice(0, half), slice(half, None))
    ]
    for suffix in ("csv", "parquet"):
        with StreamWriter(tmp_path / f"chunked.{suffix}", meta={"g_mps2": 9.78}) as w:
            for p in parts:
                w.write(p)
        assert w.rows == len(sim_stream)
        got = read_stream(tmp_path / f"chunked.{suffix}")
        np.testing.assert_array_equal(got.t_s, sim_stream.t_s)
        np.testing.assert_allclose(got.accel_mps2, sim_stream.accel_mps2, rtol=1e-15, atol=0)
        np.testing.assert_allclose(
            got.truth.extra["true_rpm"], sim_stream.truth.extra["true_rpm"], rtol=1e-15
        )
        if suffix == "parquet":
            assert got.meta["g_mps2"] == 9.78


@pytest.mark.parametrize("bad_row", [5, 10_000])
def test_the_chunked_reader_names_the_column_and_row_of_a_text_cell(tmp_path, bad_row):
    """A text cell in the first block or in a later one: the chunked reader (what the compiled
    filters read through) names the column and the row as the one-shot reader does, instead of
    Arrow's "In CSV column #1"; a missing cell (NA) before it is not taken for the bad one."""

    lines = ["t_s,ax_mps2,ay_mps2,az_mps2"] + [f"{i * 0.01:.2f},0,0,9.8" for i in range(20_000)]
    lines[2] = "0.01,NA,0,9.8"
    lines[bad_row] = lines[bad_row].replace(",0,0,", ",0,x1,", 1)
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    _both_readers_refuse(path, 100, f"{path}: column ay_mps2, row {bad_row}: 'x1' is not a number")


@pytest.mark.parametrize(
    ("payload", "words"),
    [
        (b"[1, 2]", ["schema metadata 'rssbench' is a JSON list", "expected an object"]),
        (b'{"g_mps2": "9.8"}', ["metadata g_mps2: '9.8'", "expected a number 9.7 to 9.9"]),
        # the range of --gravity and a sidecar's [site] g_mps2 (it was 9 to 10.5 here)
        (b'{"g_mps2": 9.5}', ["metadata g_mps2: 9.5, expected a number 9.7 to 9.9"]),
        (b'{"declination_deg": NaN}', ["metadata declination_deg: nan", "-180 to 180"]),
        (b'{"latitude_deg": NaN}', ["metadata latitude_deg: nan"]),
        (b'{"g_mps2": 1e300}', ["metadata g_mps2: 1e+300"]),
        (b'{"radial_offset_m": true}', ["metadata radial_offset_m: True"]),
        (b'{"dt_s": -0.01}', ["metadata dt_s: -0.01"]),
    ],
)
def test_bad_parquet_metadata_is_one_line_naming_key_and_value(tmp_path, payload, words):
    """A Parquet file whose ``rssbench`` metadata the filters cannot use: one line naming the
    file, the key and the value (before: a traceback, or NaN through every filter)."""
    import subprocess
    import sys

    import pyarrow as pa
    import pyarrow.parquet as pq

    n = 200
    table = pa.table({"t_s": np.arange(n) * 0.01, "ax_mps2": np.zeros(n), "ay_mps2": np.zeros(n),
                      "az_mps2": np.full(n, 9.8)})  # fmt: skip
    path = tmp_path / "meta.parquet"
    pq.write_table(table.replace_schema_metadata({b"rssbench": payload}), path)
    for name in ("raw", "rss-ukf"):
        out = tmp_path / "o.csv"
        cmd = [sys.executable, "-m", "rssbench", "filter", str(path), "-f", name, "-o", str(out)]
        result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        line = result.stderr.strip().splitlines()[-1]
        assert len(result.stderr.strip().splitlines()) == 1 and str(path) in line
        for word in words:
            assert word in line, (word, line)


def test_whole_number_truth_columns_read_as_numbers_past_the_first_block(tmp_path):
    """A truth column whose first block holds only whole numbers (a hole azimuth of exactly 84,
    then 84.5 further on; a weight on bit of 1000 N throughout) is read as float64: Arrow's guess
    from the first block made the first an int64 that failed on the later fraction (in chunks),
    and dropped the second from the truth (whole file)."""
    import numpy as np

    from rssbench.sim.stream import SensorStream, Truth
    from rssbench.sim.streamio import iter_stream, read_stream, write_stream

    n = 20_000
    z = np.zeros(n)
    azi = np.where(np.arange(n) < 15_000, 84.0, 84.5)
    extra = {"true_hole_azi_deg": azi, "true_wob_N": np.full(n, 1000.0)}
    truth = Truth(q_nb=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), inc_rad=z, azi_rad=z, tf_rad=z, extra=extra)
    stream = SensorStream(t_s=np.arange(n) * 0.01, accel_mps2=np.tile([0.0, 0.0, 9.8], (n, 1)), truth=truth)
    path = write_stream(stream, tmp_path / "whole.csv")
    assert open(path).readlines()[1].rstrip().endswith(",84,1000")  # written as whole numbers
    whole = read_stream(path)
    np.testing.assert_array_equal(whole.truth.extra["true_wob_N"], extra["true_wob_N"])
    chunks = list(iter_stream(path, rows=1000))
    got = np.concatenate([c.truth.extra["true_hole_azi_deg"] for c in chunks])
    np.testing.assert_array_equal(got, azi)


@pytest.mark.parametrize("column", ["true_inc_deg", "true_md_m"])
def test_a_text_truth_column_is_refused_in_one_line(tmp_path, column):
    """A ``true_*`` column of text (here a truth angle, or an extra) is refused, not dropped:
    one line naming the file, the column, the row, the value and that a number was expected,
    the same from the one-shot reader and from the chunked one reading every column. A read of
    the sensor columns only (``rssbench filter``) does not parse the truth and reads the file."""
    from rssbench.sim.streamio import SENSOR_COLUMNS, iter_stream

    names = [*HEADER.split(","), "true_inc_deg", "true_azi_deg", "true_tf_deg", "true_md_m"]
    rows = [[f"{i * 0.01:.2f}", "0", "0", "9.8", "10", "84", "30", f"{100 + i}"] for i in range(50)]
    for i, row in enumerate(rows):
        row[names.index(column)] = "high" if i % 2 else "low"
    path = _write(tmp_path, "text_truth.csv", "\n".join(",".join(r) for r in [names, *rows]) + "\n")
    _both_readers_refuse(path, 16, f"{path}: column {column}, row 1: 'low' is not a number")
    sensors = list(iter_stream(path, rows=16, columns=SENSOR_COLUMNS))
    assert sum(len(c) for c in sensors) == 50 and all(c.truth is None for c in sensors)


def _both_readers_refuse(path: Path, rows: int, want: str) -> None:
    """The one-shot reader and the chunked one (``rows`` a chunk) refuse ``path`` with the same
    one-line error, ``want``."""
    from rssbench.sim.streamio import iter_stream

    with pytest.raises(InputError) as one_shot:
        read_stream(path)
    with pytest.raises(InputError) as chunked:
        list(iter_stream(path, rows=rows))
    assert str(one_shot.value) == str(chunked.value) == want
    assert "\n" not in want


def test_a_cell_python_reads_but_arrow_does_not_is_named_by_column_and_row(tmp_path):
    """``1_000`` is a float to Python, not to Arrow: the error still names the column and the
    row (it was Arrow's "In CSV column #4" with neither)."""
    from rssbench.sim.streamio import iter_stream

    text = f"{HEADER},true_inc_deg,true_azi_deg,true_tf_deg\n0,0,0,9.8,10,84,30\n0.01,0,0,9.8,1_000,84,30\n"
    path = _write(tmp_path, "underscore.csv", text)
    want = f"{path}: column true_inc_deg, row 2: '1_000' is not a number"
    with pytest.raises(InputError) as one_shot:
        read_stream(path)
    with pytest.raises(InputError) as chunked:
        list(iter_stream(path))
    assert str(one_shot.value) == str(chunked.value) == want
