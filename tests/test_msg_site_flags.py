"""The site flags' and the sidecar's bad values as one line each, in the project's words.

- a flag value that is not a number (``--gravity abc``) was argparse's usage and error (several
  lines); it is one line naming the flag, the value and what was expected, with the unit;
- the range errors of ``--gravity``, ``--dip``, ``--field-total``, ``--declination`` state the unit;
- ``--gravity`` and a sidecar's ``[site] g_mps2`` take one range, 9.7 to 9.9 m/s^2, in the same
  words (the flag took 9 to 10.5, the sidecar 9.7 to 9.9);
- a ``--site`` date outside the IGRF names ``--site``; a sidecar's ``site.date`` names its file and
  key, as a scenario's does.

Every command runs through ``rssbench.cli.main`` on files the test writes.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rssbench.cli import main
from rssbench.sim.geomag import model_date_range
from rssbench.sim.site import GRAVITY_RANGE_MPS2, normal_gravity

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2"


def _stream(tmp_path: Path, name: str = "s.csv") -> Path:
    path = tmp_path / name
    path.write_text(HEADER + "\n" + "".join(f"{0.01 * k:g},0,0,9.8\n" for k in range(20)))
    return path


def _filter(capsys, tmp_path: Path, stream: Path, *flags: str) -> tuple[int, list[str]]:
    rc = main(["filter", str(stream), "-f", "raw", "-o", str(tmp_path / "o.csv"), *flags])
    return rc, capsys.readouterr().err.strip().splitlines()


def _one_error(rc: int, err: list[str]) -> str:
    assert rc == 2, err
    assert len(err) == 1 and err[0].startswith("rssbench: error: "), err
    assert "usage:" not in err[0] and "Traceback" not in err[0]
    return err[0].removeprefix("rssbench: error: ")


@pytest.mark.parametrize(
    ("flag", "words"),
    [
        ("--gravity", "expected a number (9.7 to 9.9 m/s^2)"),
        ("--dip", "expected a number (-90 to 90 deg)"),
        ("--field-total", "expected a number (1000 to 100000 nT)"),
        ("--declination", "expected a number (-180 to 180 deg)"),
        ("--latitude", "expected a number (-90 to 90 deg)"),
    ],
)
def test_a_flag_that_is_not_a_number_is_one_line_naming_it(tmp_path, capsys, flag, words) -> None:
    rc, err = _filter(capsys, tmp_path, _stream(tmp_path), flag, "abc")
    assert _one_error(rc, err) == f"{flag}: 'abc', {words}"
    assert not (tmp_path / "o.csv").exists()


def test_a_non_number_flag_is_one_line_as_a_process_too(tmp_path) -> None:
    """The real command: argparse's usage lines are gone, the exit status is 2."""
    stream = _stream(tmp_path)
    result = subprocess.run(
        [sys.executable, "-m", "rssbench", "filter", str(stream), "-o", "x.csv", "--gravity", "abc"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert result.stderr.splitlines() == [
        "rssbench: error: --gravity: 'abc', expected a number (9.7 to 9.9 m/s^2)"
    ], result.stderr


@pytest.mark.parametrize(
    ("flag", "value", "line"),
    [
        ("--gravity", "0", "--gravity: 0.0, expected 9.7 to 9.9 m/s^2"),
        ("--dip", "91", "--dip: 91.0, expected -90 to 90 deg"),
        ("--field-total", "5", "--field-total: 5.0, expected 1000 to 100000 nT"),
        ("--declination", "181", "--declination: 181.0, expected -180 to 180 deg"),
        ("--latitude", "nan", "--latitude: nan, expected -90 to 90 deg"),
    ],
)
def test_a_flag_out_of_range_states_the_unit(tmp_path, capsys, flag, value, line) -> None:
    rc, err = _filter(capsys, tmp_path, _stream(tmp_path), flag, value)
    assert _one_error(rc, err) == line


def test_the_gravity_range_is_physical() -> None:
    """Normal gravity anywhere, at the surface and 12 km down, lies inside; 9 and 10.5 do not."""
    lo, hi = GRAVITY_RANGE_MPS2
    for lat in (0.0, 45.0, 90.0):
        for tvd in (0.0, 12000.0):
            assert lo < normal_gravity(lat, tvd) < hi
    assert not lo <= 9.0 and not 10.5 <= hi
    assert (lo, hi) == (9.7, 9.9)


@pytest.mark.parametrize("g", ["9.6", "10.2"])
def test_flag_and_sidecar_refuse_the_same_gravity_in_the_same_words(tmp_path, capsys, g) -> None:
    stream = _stream(tmp_path)
    rc, err = _filter(capsys, tmp_path, stream, "--gravity", g)
    flag_line = _one_error(rc, err)
    sidecar = stream.with_suffix(".toml")
    sidecar.write_text(f"[site]\ng_mps2 = {g}\n")
    rc, err = _filter(capsys, tmp_path, stream)
    file_line = _one_error(rc, err)
    assert flag_line == f"--gravity: {float(g)!r}, expected 9.7 to 9.9 m/s^2"
    assert file_line == f"{sidecar}: site.g_mps2: {float(g)!r}, expected 9.7 to 9.9 m/s^2"


def test_flag_and_sidecar_take_the_same_gravity(tmp_path, capsys) -> None:
    stream = _stream(tmp_path)
    rc, err = _filter(capsys, tmp_path, stream, "--gravity", "9.71")
    assert rc == 0, err
    assert "g 9.71000 m/s^2 (given)" in "\n".join(err)
    stream.with_suffix(".toml").write_text("[site]\ng_mps2 = 9.71\n")
    rc, err = _filter(capsys, tmp_path, stream)
    assert rc == 0, err
    assert "g 9.71000 m/s^2 (given)" in "\n".join(err)


def test_a_site_date_outside_the_igrf_names_the_site_flag(tmp_path, capsys) -> None:
    first, last = model_date_range()
    rc, err = _filter(capsys, tmp_path, _stream(tmp_path), "--site", "30,100,1800-01-01")
    assert _one_error(rc, err) == (
        f"--site: date 1800-01-01 is outside the IGRF model's range {first.isoformat()} to {last.isoformat()}"
    )


@pytest.mark.parametrize(
    ("value", "shown"), [('"1800-01-01"', "'1800-01-01'"), ("1800-01-01", "1800-01-01")]
)
def test_a_sidecar_date_outside_the_igrf_names_its_file_and_key(tmp_path, capsys, value, shown) -> None:
    """As a scenario's ``site.date`` says it (sim/scenario.py); a TOML date as written."""
    first, last = model_date_range()
    stream = _stream(tmp_path)
    sidecar = stream.with_suffix(".toml")
    sidecar.write_text(f"[site]\nlatitude_deg = 30.0\nlongitude_deg = 100.0\ndate = {value}\n")
    rc, err = _filter(capsys, tmp_path, stream)
    assert _one_error(rc, err) == (
        f"{sidecar}: site.date = {shown} is outside the IGRF model's range "
        f"{first.isoformat()} to {last.isoformat()}"
    )


def test_a_sidecar_date_that_is_no_date_names_its_key_whole(tmp_path, capsys) -> None:
    """Not ``site. date:`` (the key path was broken the same way as the tool's axes)."""
    stream = _stream(tmp_path)
    sidecar = stream.with_suffix(".toml")
    sidecar.write_text('[site]\ndate = "yesterday"\n')
    rc, err = _filter(capsys, tmp_path, stream)
    expected = f"{sidecar}: site.date = 'yesterday', expected an ISO date such as 2026-12-01"
    assert _one_error(rc, err) == expected


def test_a_site_date_inside_the_igrf_still_works(tmp_path, capsys) -> None:
    rc, err = _filter(capsys, tmp_path, _stream(tmp_path), "--site", "30,100,2020-06-01")
    assert rc == 0, err
    assert "30 N 100 E 2020-06-01" in "\n".join(err) and "(IGRF)" in "\n".join(err)
