"""What the command line imports (issue 18): ``--help`` and the listings no numerical library at
all, ``rssbench filter -f rss-ukf`` the filter that runs and nothing else.

Each command runs in a fresh interpreter, through ``python -m rssbench``'s own entry point; the
modules checked are those in ``sys.modules`` when it exits. No timings here (they depend on the
machine): docs/performance.md, "Start-up (issue 18)", has them and the command that measures them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

#: run the command line with ``sys.argv[1:]`` (JSON), then print its status and every module loaded
WRAPPER = """
import json, runpy, sys
sys.argv = ["rssbench", *json.loads(sys.argv[1])]
rc = 0
try:
    runpy.run_module("rssbench", run_name="__main__", alter_sys=True)
except SystemExit as exc:
    rc = exc.code
print(json.dumps({"rc": rc, "modules": sorted(sys.modules)}))
"""

#: what neither ``--help`` nor a listing may import (top-level packages)
HEAVY = (
    "numpy", "scipy", "mujoco", "rerun", "matplotlib", "dask", "distributed", "pyarrow", "numba",
    "cantools", "can", "pandas", "ppigrf", "filterpy", "vqf", "imufusion",
)  # fmt: skip
#: what ``rssbench filter -f rss-ukf`` on a CSV may not import (modules and their submodules):
#: the filter needs numpy, pyarrow, numba and the rss kernel (numba itself loads scipy and
#: scipy.linalg's BLAS bindings, never scipy.signal)
NOT_FOR_RSS_UKF = (
    "scipy.signal", "matplotlib", "mujoco", "rerun", "dask", "distributed", "cantools", "can",
    "filterpy", "vqf", "imufusion", "pandas", "ppigrf",
)  # fmt: skip


def run_cli(cwd: Path, *args: str) -> tuple[int, str, str, set[str]]:
    """``rssbench ARGS`` in a fresh interpreter: (status, stdout before the report, stderr, modules)."""
    result = subprocess.run(
        [sys.executable, "-c", WRAPPER, json.dumps(list(args))],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    lines = result.stdout.splitlines()
    assert lines, result.stderr
    report = json.loads(lines[-1])
    return report["rc"], "\n".join(lines[:-1]), result.stderr, set(report["modules"])


def loaded(modules: set[str], names: tuple[str, ...]) -> list[str]:
    """The ``names`` loaded: a module itself or any of its submodules."""
    return sorted(n for n in names if any(m == n or m.startswith(n + ".") for m in modules))


#: the commands that only print: help texts and listings
PRINT_ONLY = {
    "help": ["--help"],
    "version": ["--version"],
    "filter-list": ["filter", "--list"],
    "sim-list": ["sim", "--list"],
    "filter-help": ["filter", "--help"],
    "hil-run-help": ["hil", "run", "--help"],
}


@pytest.mark.parametrize("args", PRINT_ONLY.values(), ids=PRINT_ONLY.keys())
def test_help_and_listings_import_no_numerical_library(tmp_path: Path, args: list[str]) -> None:
    rc, out, err, modules = run_cli(tmp_path, *args)
    assert rc == 0, err
    assert out.strip(), "the command printed nothing"
    assert loaded(modules, HEAVY) == []
    assert not any(m.startswith("rssbench.filter.kernels") for m in modules)


def _small_csv(path: Path) -> Path:
    """Two seconds at 100 Hz of a still tool at 30 deg inclination, with noise (no simulator)."""
    from rssbench.sim.stream import SensorStream
    from rssbench.sim.streamio import write_stream

    rng = np.random.default_rng(18)
    n = 200
    inc = np.deg2rad(30.0)
    g = 9.81 * np.array([np.sin(inc), 0.0, np.cos(inc)])
    b = np.array([18000.0, 4000.0, 44000.0])
    stream = SensorStream(
        t_s=np.arange(n) * 0.01,
        accel_mps2=g + 0.01 * rng.standard_normal((n, 3)),
        mag_nT=b + 10.0 * rng.standard_normal((n, 3)),
        gyro_rps=1e-3 * rng.standard_normal((n, 3)),
    )
    return write_stream(stream, path)


def test_rss_ukf_imports_the_filter_that_runs_and_nothing_else(tmp_path: Path) -> None:
    stream = _small_csv(tmp_path / "stream.csv")
    rc, out, err, modules = run_cli(tmp_path, "filter", "-f", "rss-ukf", str(stream), "-o", "att.csv")
    assert rc == 0, err
    assert "rss-ukf: 200 samples ->" in out
    assert (tmp_path / "att.csv").is_file()
    assert loaded(modules, NOT_FOR_RSS_UKF) == []
    for needed in ("numpy", "pyarrow", "numba", "rssbench.filter.kernels.rss"):
        assert needed in modules, needed
    # the other filters' modules stay unloaded too (the registry imports only the one asked for)
    others = ("rssbench.filter.rss_rts", "rssbench.filter.lowpass", "rssbench.filter.peers")
    assert loaded(modules, others) == []


# -- what lets the parser be built without the libraries ------------------------------------------


def _flags(parser: argparse.ArgumentParser) -> dict[tuple[str, ...], tuple]:
    return {
        tuple(a.option_strings): (a.dest, a.default, a.metavar, a.help, a.type, a.nargs, a.const, a.required)
        for a in parser._actions
        if a.option_strings and a.dest != "help"
    }


def test_bus_flags_are_python_cans_add_bus_arguments() -> None:
    """``hil``'s bus flags are declared as python-can's ``add_bus_arguments`` declares them (same
    options, destinations, defaults, metavars, help, types, group), without its --interface choices."""
    from can.cli import add_bus_arguments

    from rssbench.hil_cli import _bus_args

    theirs, ours = argparse.ArgumentParser(), argparse.ArgumentParser()
    add_bus_arguments(theirs)
    _bus_args(ours)
    assert _flags(ours) == _flags(theirs)
    actions = {tuple(a.option_strings): a for a in ours._actions}
    assert actions[("-i", "--interface")].choices is None
    assert [g.title for g in ours._action_groups] == [g.title for g in theirs._action_groups]
    their_kinds = {tuple(a.option_strings): type(a).__name__ for a in theirs._actions}
    for flags, action in actions.items():
        kind = getattr(action, "can_action", None) or type(action).__name__
        assert kind == their_kinds[flags], flags


@pytest.mark.parametrize(
    "argv",
    [
        ["--timing", "f_clock=8000000", "tseg1=5", "tseg2=2", "sjw=2", "brp=2", "nof_samples=1"],
        ["--bus-kwargs", "app_name=MyCanApp", "serial=1234", "fd=True"],
        ["-i", "virtual", "-c", "vcan0", "-b", "500000", "--fd", "--data-bitrate", "2000000"],
        [],
    ],
    ids=["timing", "bus-kwargs", "plain", "none"],
)
def test_bus_flags_parse_as_python_can_parses_them(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    from can.cli import add_bus_arguments

    from rssbench.hil_cli import _bus_args

    theirs, ours = argparse.ArgumentParser(), argparse.ArgumentParser()
    add_bus_arguments(theirs)
    _bus_args(ours)
    assert vars(ours.parse_args(argv)) == vars(theirs.parse_args(argv))


@pytest.mark.parametrize("argv", [["--timing", "f_clock=8000000"], ["--bus-kwargs", "0bad"]])
def test_bad_bus_flag_values_are_python_cans_errors(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    from can.cli import add_bus_arguments

    from rssbench.hil_cli import _bus_args

    messages = []
    for add in (add_bus_arguments, _bus_args):
        parser = argparse.ArgumentParser(prog="p")
        add(parser)
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(argv)
        assert exc.value.code == 2
        messages.append(capsys.readouterr().err.splitlines()[-1])
    assert messages[0] == messages[1]


def test_sweep_metadata_choices_are_the_sweep_engines() -> None:
    from rssbench.sweep.describe import METADATA
    from rssbench.sweep_cli import METADATA as CLI_METADATA

    assert CLI_METADATA == METADATA


def test_sim_list_descriptions_are_the_scenarios() -> None:
    """``sim --list`` reads each built-in's description from its file: the loaded scenario's."""
    from rssbench.sim.scenario import builtin_description, builtin_names, load_scenario

    for name in builtin_names():
        assert builtin_description(name) == load_scenario(name).description, name
