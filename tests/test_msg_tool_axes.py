"""A tool file's bad ``axes`` name the key path whole, after the file, as the other tool-file
errors do: ``t.toml: accelerometer.axes[0] = 'q'``, not ``t.toml: accelerometer.: axes[0] = 'q'``."""

from __future__ import annotations

import pytest

from rssbench.cli import main
from rssbench.errors import InputError
from rssbench.hil.dbc import Codec
from rssbench.hil.setup import apply_tool
from rssbench.sim.tool import SensorMount, ToolDescription, axes_matrix

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2"


@pytest.mark.parametrize(
    ("table", "axes", "says"),
    [
        ("accelerometer", '["x", "x", "z"]',
         "accelerometer.axes = ['x', 'x', 'z'], expected each of x, y, z exactly once"),
        ("accelerometer", '["q", "y", "z"]',
         "accelerometer.axes[0] = 'q', expected one of x, y, z with an optional sign"),
        ("magnetometer", '["y", "x", "z"]',
         "magnetometer.axes = ['y', 'x', 'z'] describe a left-handed triad"),
        ("gyro", '["x", "y", "-w"]', "gyro.axes[2] = '-w', expected one of x, y, z"),
    ],
)  # fmt: skip
def test_a_bad_axes_key_is_named_whole_after_the_file(tmp_path, capsys, table, axes, says) -> None:
    stream = tmp_path / "s.csv"
    stream.write_text(HEADER + "\n0,0,0,9.8\n0.01,0,0,9.8\n")
    tool = tmp_path / "t.toml"
    tool.write_text(f"[{table}]\naxes = {axes}\n")
    rc = main(["filter", str(stream), "-f", "raw", "-o", str(tmp_path / "o.csv"), "--tool", str(tool)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"rssbench: error: {tool}: {says}"), err[0]
    assert ".:" not in err[0]


def test_the_sensor_axes_a_live_run_applies_name_the_tool_files_tables() -> None:
    """``hil``'s tool axes (apply_tool) blame the tool file's table, ``accelerometer``, not the
    codec's role name ``accel``."""
    tool = ToolDescription(accelerometer=SensorMount(axes=("x", "x", "z")), source="board.toml")
    with pytest.raises(InputError) as err:
        apply_tool(Codec(), tool)
    assert str(err.value) == (
        "board.toml: accelerometer.axes = ['x', 'x', 'z'], expected each of x, y, z exactly once"
    )


def test_axes_matrix_names_a_plain_source_with_a_colon() -> None:
    with pytest.raises(InputError, match=r"^t: axes\[1\] = 'q'"):
        axes_matrix(("x", "q", "z"), "t")
    with pytest.raises(InputError, match=r"^f\.toml: gyro\.axes = \['x', 'x', 'z'\]"):
        axes_matrix(("x", "x", "z"), "f.toml: gyro.")
