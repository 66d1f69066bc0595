"""A bad ``[tool] profile`` in a stream's sidecar (``STREAM.toml``) is blamed on that file and key,
not on a ``--tool`` flag the user never gave (before: ``--tool 'nosuch': no such file or built-in
tool; ...`` for a sidecar's ``profile = "nosuch"``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rssbench.cli import main
from rssbench.sim.tool import builtin_tools

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2"
BODY = "".join(f"{i * 0.01:.2f},0.1,0.2,9.8\n" for i in range(20))


def _log(tmp_path: Path, sidecar: str) -> Path:
    log = tmp_path / "side" / "log.csv"
    log.parent.mkdir()
    log.write_text(f"{HEADER}\n{BODY}")
    log.with_suffix(".toml").write_text(sidecar)
    return log


@pytest.mark.parametrize(
    ("sidecar", "want"),
    [
        (
            '[tool]\nprofile = "nosuch"\n',
            "{toml}: tool.profile = 'nosuch': no such file or built-in tool; built-in: {builtin}",
        ),
        (
            '[tool]\nprofile = "gone.toml"\n',
            "{toml}: tool.profile = 'gone.toml': no such tool file {folder}/gone.toml, expected a tool TOML",
        ),
        (
            "[tool]\nprofile = 3\n",
            "{toml}: tool.profile = 3, expected a built-in tool {builtin} or a .toml path",
        ),
    ],
)
def test_a_bad_sidecar_profile_names_the_sidecar_and_key(tmp_path, capsys, sidecar, want) -> None:
    log = _log(tmp_path, sidecar)
    out = log.parent / "x.csv"
    assert main(["filter", str(log), "-f", "raw", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    toml = log.with_suffix(".toml")
    line = want.format(toml=toml, folder=log.parent, builtin=builtin_tools())
    assert err.splitlines() == [f"rssbench: error: {line}"]
    assert "--tool" not in err and not out.exists()


def test_the_real_command_line_says_so_in_one_line(tmp_path) -> None:
    log = _log(tmp_path, '[tool]\nprofile = "nosuch"\n')
    result = subprocess.run(
        [sys.executable, "-m", "rssbench", "filter", str(log), "-o", str(log.parent / "x.csv")],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.splitlines() == [
        f"rssbench: error: {log.with_suffix('.toml')}: tool.profile = 'nosuch': no such file or built-in "
        f"tool; built-in: {builtin_tools()}"
    ]


def test_a_good_sidecar_profile_and_a_bad_tool_flag_are_as_before(tmp_path, capsys) -> None:
    """A built-in profile, and a tool file beside the sidecar, are still read; a bad ``--tool``
    is still blamed on the flag."""
    log = _log(tmp_path, '[tool]\nprofile = "mems-imu"\n')
    assert main(["filter", str(log), "-f", "raw", "-o", str(log.parent / "a.csv")]) == 0
    assert "tool: mems-imu" in capsys.readouterr().err
    (log.parent / "board.toml").write_text('name = "board"\n')
    log.with_suffix(".toml").write_text('[tool]\nprofile = "board.toml"\n')
    assert main(["filter", str(log), "-f", "raw", "-o", str(log.parent / "b.csv")]) == 0
    assert "tool: board" in capsys.readouterr().err
    assert main(["filter", str(log), "--tool", "nosuch", "-f", "raw", "-o", str(log.parent / "c.csv")]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"rssbench: error: --tool 'nosuch': no such file or built-in tool; built-in: {builtin_tools()}"
    ]
