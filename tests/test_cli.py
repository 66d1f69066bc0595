"""The ``rssbench`` command as a user runs it: a process, its exit status, stdout, stderr, files."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pytest

from rssbench.filter.interface.output import COLUMNS, NO_SIGMA_COLUMNS
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.stream import Quality, SensorStream
from rssbench.sim.streamio import write_stream

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def rssbench(cwd: Path, *args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rssbench", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def assert_ok(result: subprocess.CompletedProcess[str]) -> None:
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr


def assert_user_error(result: subprocess.CompletedProcess[str], *names: str) -> str:
    """Status 2, exactly one stderr line ``rssbench: error: ...`` naming ``names``, no traceback."""
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    line = lines[0]
    assert line.startswith("rssbench: error:"), line
    for name in names:
        assert name in line, (name, line)
    return line


def read_csv(path: Path) -> dict[str, np.ndarray]:
    table = pacsv.read_csv(path)
    return {name: table.column(name).to_numpy() for name in table.column_names}


@pytest.fixture(scope="module")
def stream_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """60 s of the roll-stabilised paper experiment, seed 0, as an interchange CSV."""
    stream = simulate(PaperExperiment(mounting="roll-stabilised", duration_s=60.0, seed=0))
    return write_stream(stream, tmp_path_factory.mktemp("stream") / "stream.csv")


@pytest.fixture(scope="module")
def raw_out(stream_csv: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    cwd = tmp_path_factory.mktemp("raw")
    result = rssbench(cwd, "filter", str(stream_csv), "-f", "raw", "-o", "out.csv")
    assert_ok(result)
    assert "magnetic north" in result.stdout
    return cwd / "out.csv"


# -- filter -------------------------------------------------------------------------------------


def test_filter_list(tmp_path: Path) -> None:
    result = rssbench(tmp_path, "filter", "--list")
    assert_ok(result)
    names = [line.split()[0] for line in result.stdout.splitlines() if line.strip()]
    assert "raw" in names
    assert "paper-ukf" in names


def test_filter_raw_writes_the_output_columns(stream_csv: Path, raw_out: Path) -> None:
    out = read_csv(raw_out)
    assert tuple(out) == NO_SIGMA_COLUMNS  # raw has no error model: no sigma columns
    truth = read_csv(stream_csv)
    n = len(truth["t_s"])
    assert n == 2001
    assert all(len(col) == n for col in out.values())
    np.testing.assert_allclose(out["t_s"], truth["t_s"], rtol=0, atol=1e-12)
    # raw: the filtered accelerometer is the accelerometer itself
    np.testing.assert_allclose(out["fax_mps2"], truth["ax_mps2"], rtol=1e-12)
    assert np.all(np.isfinite(out["inc_deg"])) and np.all(np.isfinite(out["azi_deg"]))


def test_filter_declination_shifts_azimuth(tmp_path: Path, stream_csv: Path, raw_out: Path) -> None:
    result = rssbench(
        tmp_path, "filter", str(stream_csv), "-f", "raw", "-o", "true.csv", "--declination", "-6.7"
    )
    assert_ok(result)
    assert "true north" in result.stdout
    magnetic = read_csv(raw_out)
    true = read_csv(tmp_path / "true.csv")
    diff = np.mod(true["azi_deg"] - magnetic["azi_deg"] + 180.0, 360.0) - 180.0
    np.testing.assert_allclose(diff, -6.7, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(true["inc_deg"], magnetic["inc_deg"])
    # The gravity toolface does not depend on north; near vertical the toolface reported is the
    # magnetic toolface, referred to the same north as the azimuth, so it moves with it.
    near_vertical = (magnetic["quality"] & int(Quality.NEAR_VERTICAL)) != 0
    assert near_vertical.any() and not near_vertical.all()  # both cases occur in this stream
    np.testing.assert_array_equal(true["quality"], magnetic["quality"])
    tf_diff = np.mod(true["tf_deg"] - magnetic["tf_deg"] + 180.0, 360.0) - 180.0
    np.testing.assert_allclose(tf_diff[~near_vertical], 0.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tf_diff[near_vertical], -6.7, rtol=0, atol=1e-9)


def test_filter_paper_ukf_beats_raw_on_inclination(tmp_path: Path, stream_csv: Path, raw_out: Path) -> None:
    result = rssbench(tmp_path, "filter", str(stream_csv), "-f", "paper-ukf", "-o", "ukf.csv")
    assert_ok(result)
    assert "paper-ukf" in result.stdout
    ukf = read_csv(tmp_path / "ukf.csv")
    raw = read_csv(raw_out)
    truth = read_csv(stream_csv)
    assert tuple(ukf) == COLUMNS
    assert len(ukf["t_s"]) == len(truth["t_s"])
    after = truth["t_s"] >= 20.0

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean((x[after] - truth["true_inc_deg"][after]) ** 2)))

    ukf_rms, raw_rms = rms(ukf["inc_deg"]), rms(raw["inc_deg"])
    assert np.isfinite(ukf_rms) and np.isfinite(raw_rms)
    assert ukf_rms < raw_rms, (ukf_rms, raw_rms)
    # the filtered accelerometer is not the raw one
    assert not np.allclose(ukf["fax_mps2"], truth["ax_mps2"])


# -- user errors --------------------------------------------------------------------------------

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2"


def test_unknown_filter_name(tmp_path: Path, stream_csv: Path) -> None:
    result = rssbench(tmp_path, "filter", str(stream_csv), "-f", "no-such-filter", "-o", "o.csv")
    assert_user_error(result, "'no-such-filter'")
    assert not (tmp_path / "o.csv").exists()


def test_missing_file(tmp_path: Path) -> None:
    result = rssbench(tmp_path, "filter", "absent.csv", "-f", "raw", "-o", "o.csv")
    line = assert_user_error(result, "absent.csv")
    assert "no such file" in line
    assert not (tmp_path / "o.csv").exists()


def test_missing_column(tmp_path: Path) -> None:
    (tmp_path / "noaz.csv").write_text("t_s,ax_mps2,ay_mps2\n0,1,2\n0.1,1,2\n")
    result = rssbench(tmp_path, "filter", "noaz.csv", "-f", "raw", "-o", "o.csv")
    assert_user_error(result, "noaz.csv", "az_mps2")
    assert not (tmp_path / "o.csv").exists()


def test_non_increasing_time(tmp_path: Path) -> None:
    (tmp_path / "back.csv").write_text(f"{HEADER}\n0.0,0,0,9.8\n0.25,0,0,9.8\n0.125,0,0,9.8\n")
    result = rssbench(tmp_path, "filter", "back.csv", "-f", "raw", "-o", "o.csv")
    assert_user_error(result, "back.csv", "t_s", "row 3", "0.125")
    assert not (tmp_path / "o.csv").exists()


def test_empty_file(tmp_path: Path) -> None:
    (tmp_path / "empty.csv").write_bytes(b"")
    result = rssbench(tmp_path, "filter", "empty.csv", "-f", "raw", "-o", "o.csv")
    line = assert_user_error(result, "empty.csv")
    assert "empty" in line.removeprefix("rssbench: error:").replace("empty.csv", "")
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize(
    ("files", "args", "expected"),
    [
        (
            {"dup.csv": "t_s,ax_mps2,ax_mps2,az_mps2\n0,1,2,3\n"},
            ["dup.csv", "-o", "o.csv"],
            ["dup.csv", "ax_mps2", "2 times"],
        ),
        ({"bin.csv": b"\xff\xfe\x00\x01garbage"}, ["bin.csv", "-o", "o.csv"], ["bin.csv", "cannot parse"]),
        ({"bad.parquet": "not parquet"}, ["bad.parquet", "-o", "o.csv"], ["bad.parquet", "cannot parse"]),
        ({"sub/x.txt": ""}, ["sub", "-o", "o.csv"], ["sub", "not a file"]),
        ({"ok.csv": f"{HEADER}\n0,0,0,9.8\n"}, ["ok.csv", "-o", "nodir/o.csv"], ["nodir", "does not exist"]),
        ({"ok.csv": f"{HEADER}\n0,0,0,9.8\n"}, ["ok.csv", "-o", "o.json"], ["o.json", "'.json'"]),
        (
            {"ok.csv": f"{HEADER}\n0,0,0,9.8\n"},
            ["ok.csv", "-o", "o.csv", "--declination", "nan"],
            ["--declination", "nan"],
        ),
        (
            {"ok.csv": f"{HEADER}\n0,0,0,9.8\n"},
            ["ok.csv", "-o", "o.csv", "--latitude", "95"],
            ["--latitude", "95"],
        ),
    ],
)
def test_more_bad_inputs_are_one_line_errors(tmp_path: Path, files, args, expected) -> None:
    for name, content in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    result = rssbench(tmp_path, "filter", *args, "-f", "raw")
    assert_user_error(result, *expected)
    assert not (tmp_path / "o.csv").exists()


# -- paper --------------------------------------------------------------------------------------


def test_paper(tmp_path: Path) -> None:
    result = rssbench(tmp_path, "paper", "--duration", "70", "--settle", "10", "-o", "res")
    assert_ok(result)
    rows = [line for line in result.stdout.splitlines() if line.startswith("|")]
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in rows]
    pairs = {(c[0], c[1]) for c in cells}
    for mounting in ("roll-stabilised", "strapdown"):
        for name in ("raw", "paper-ukf"):
            assert (mounting, name) in pairs, pairs
    # every data row has 8 cells (mounting, filter, 6 errors), the numeric ones parse as numbers
    data = [c for c in cells if c[0] in ("roll-stabilised", "strapdown")]
    assert len(data) >= 4
    for c in data:
        assert len(c) == 8, c
        assert all(re.fullmatch(r"-?\d+(\.\d+)?", x) for x in c[2:]), c
    out = tmp_path / "res"
    md = (out / "paper_results.md").read_text()
    assert "| roll-stabilised | paper-ukf |" in md
    assert "| strapdown | paper-ukf |" in md
    for name in (
        "fig4_accelerometer_roll_stabilised.png",
        "fig4_accelerometer_strapdown.png",
        "fig5_attitude_roll_stabilised.png",
        "fig5_attitude_strapdown.png",
    ):
        data_bytes = (out / name).read_bytes()
        assert len(data_bytes) > len(PNG_SIGNATURE), name
        assert data_bytes[:8] == PNG_SIGNATURE, name


def test_paper_duration_not_longer_than_settle(tmp_path: Path) -> None:
    result = rssbench(tmp_path, "paper", "--duration", "5", "--settle", "10", "-o", "res")
    assert_user_error(result, "--duration", "5")
    assert not (tmp_path / "res").exists()


# -- sim and demo ---------------------------------------------------------------------------------


def test_sim_list_and_sim_writes_stream_and_resolved_scenario(tmp_path: Path) -> None:
    from rssbench.sim.scenario import load_scenario
    from rssbench.sim.streamio import read_stream

    listing = rssbench(tmp_path, "sim", "--list")
    assert listing.returncode == 0
    for name in (
        "paper",
        "stick-slip",
        "sliding",
        "horizontal-east",
        "near-vertical",
        "rotating-150rpm-steering",
    ):
        assert name in listing.stdout
    for fmt in ("parquet", "csv"):
        out = tmp_path / f"run_{fmt}"
        result = rssbench(
            tmp_path,
            "sim",
            "rotating-150rpm-steering",
            "-o",
            str(out),
            "--duration",
            "2",
            "--seed",
            "4",
            "--format",
            fmt,
        )
        assert result.returncode == 0, result.stderr
        stream = read_stream(out / f"stream.{fmt}")
        assert len(stream) == 200
        assert stream.truth is not None
        for col in ("true_rpm", "true_rib0_ext_mm", "true_wall_force_N"):
            assert col in stream.truth.extra
        assert stream.truth.extra["true_rpm"].mean() == pytest.approx(150.0, rel=0.05)
        resolved = load_scenario(out / "scenario.toml")
        assert resolved.duration_s == 2.0 and resolved.seed == 4
    # the file feeds the filter command
    result = rssbench(
        tmp_path, "filter", str(tmp_path / "run_csv" / "stream.csv"), "-f", "raw", "-o", "att.csv"
    )
    assert result.returncode == 0, result.stderr


def test_sim_bad_scenario_is_one_line_error(tmp_path: Path) -> None:
    (tmp_path / "bad.toml").write_text("[hole]\ninc_deg = 500\n")
    result = rssbench(tmp_path, "sim", "bad.toml", "-o", "o")
    assert_user_error(result, "bad.toml", "hole.inc_deg", "500")
    result = rssbench(tmp_path, "sim", "nonesuch", "-o", "o")
    assert_user_error(result, "nonesuch")


def test_demo_writes_table_figures_and_stream(tmp_path: Path) -> None:
    result = rssbench(tmp_path, "demo", "--duration", "30", "-o", "demo")
    assert result.returncode == 0, result.stderr
    assert "| paper-ukf |" in result.stdout and "| raw |" in result.stdout
    for name in (
        "results.md",
        "stream.parquet",
        "scenario.toml",
        "fig4_accelerometer.png",
        "fig5_attitude.png",
        "demo.rrd",
    ):
        assert (tmp_path / "demo" / name).stat().st_size > 0
    assert (tmp_path / "demo" / "fig5_attitude.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import os

    xdg = {v: str(tmp_path / v.lower()) for v in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME")}
    check = subprocess.run(
        [str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(tmp_path / "demo" / "demo.rrd")],
        capture_output=True, text=True, timeout=120, check=False, env={**os.environ, **xdg},
    )  # fmt: skip
    assert check.returncode == 0, check.stderr


def test_compare_scenarios_and_a_recorded_stream(tmp_path: Path) -> None:
    """Tables and CSV against an independent computation of the same errors on the same file."""
    import csv

    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.metrics.truth import attitude_errors
    from rssbench.filter.registry import make_filter
    from rssbench.sim.paper_experiment import PaperExperiment, simulate
    from rssbench.sim.streamio import read_stream, write_stream

    rec = write_stream(simulate(PaperExperiment(duration_s=20.0, seed=2)), tmp_path / "recorded.parquet")
    result = rssbench(
        tmp_path,
        "compare",
        "sliding",
        str(rec),
        "--duration",
        "3",
        "--settle",
        "1",
        "-f",
        "raw",
        "-f",
        "lowpass",
        "-o",
        "cmp",
    )
    assert result.returncode == 0, result.stderr
    assert "no declination given" not in result.stderr  # a scenario's stream carries its site
    md = (tmp_path / "cmp" / "compare.md").read_text()
    assert "| input | raw | lowpass |" in md and "| sliding |" in md and "| recorded |" in md
    rows = list(csv.DictReader((tmp_path / "cmp" / "compare.csv").open()))
    assert len(rows) == 2 * 2 * 3  # inputs x filters x angles
    stream = read_stream(rec)
    cfg = FilterConfig.from_stream(stream)
    expect = attitude_errors(
        make_filter("lowpass", cfg).run(stream), stream.truth, stream.t_s, 1.0, cfg.declination_rad
    )
    got = {r["angle"]: r for r in rows if r["input"] == "recorded" and r["filter"] == "lowpass"}
    for angle in ("inc", "azi", "tf"):
        assert float(got[angle]["rms_deg"]) == pytest.approx(expect[angle].rms_deg, rel=1e-9)
        assert float(got[angle]["p95_deg"]) == pytest.approx(expect[angle].p95_deg, rel=1e-9)
    for name in ("sliding_attitude.png", "sliding_errors.png", "recorded_accelerometer.png"):
        assert (tmp_path / "cmp" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_needs_truth_and_known_filters(tmp_path: Path) -> None:
    (tmp_path / "nt.csv").write_text(f"{HEADER}\n0,0,0,9.8\n0.1,0,0,9.8\n")
    assert_user_error(rssbench(tmp_path, "compare", "nt.csv", "-o", "c"), "nt.csv", "no truth")
    assert_user_error(rssbench(tmp_path, "compare", "sliding", "-f", "nope", "-o", "c"), "'nope'")


def test_filter_warns_when_the_mesh_vibration_aliases(tmp_path: Path) -> None:
    """300 r/min x 3 lobes = 15 Hz, sampled every 0.1 s (Nyquist 5 Hz): a warning line on stderr,
    the filter still runs; at 60 r/min (3 Hz) no warning."""
    fast = simulate(PaperExperiment(duration_s=20.0, dt_s=0.1, rpm_mean=300.0, rpm_swing=0.0, seed=1))
    src = write_stream(fast, tmp_path / "fast.csv")
    result = rssbench(tmp_path, "filter", str(src), "-f", "raw", "-o", "out.csv")
    assert_ok(result)
    warnings = [ln for ln in result.stderr.splitlines() if ln.startswith("rssbench: warning:")]
    assert len(warnings) == 1 and "fast.csv" in warnings[0] and "aliases to" in warnings[0]
    slow = write_stream(simulate(PaperExperiment(duration_s=20.0, seed=1)), tmp_path / "slow.csv")
    quiet = rssbench(tmp_path, "filter", str(slow), "-f", "raw", "-o", "out2.csv")
    assert_ok(quiet)
    assert "warning" not in quiet.stderr


def test_compare_on_a_csv_written_by_hand_measures_errors_and_the_step_lag(tmp_path: Path) -> None:
    """A CSV the test writes itself with numpy and scipy (no rssbench code): a strapdown tool
    spinning at 60 r/min, inclination stepping 20 -> 21 deg at 30 s, white accelerometer noise.
    compare must rank rss-ukf far ahead of raw and report the lag to the step (raw: none)."""
    import csv

    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(7)
    t = np.arange(0.0, 60.0, 0.01)
    inc = np.where(t >= 30.0, 21.0, 20.0)
    tf = np.mod(360.0 * t, 360.0)  # 60 r/min
    rot = Rotation.from_euler("ZYZ", np.column_stack([np.full(t.size, 45.0), inc, tf]), degrees=True)
    g = rot.inv().apply([0.0, 0.0, 9.81]) + 0.5 * rng.standard_normal((t.size, 3))
    b = rot.inv().apply([20000.0, 0.0, 45000.0]) + 20.0 * rng.standard_normal((t.size, 3))
    w = np.tile([0.0, 0.0, 2 * np.pi], (t.size, 1))
    cols = {
        "t_s": t, "ax_mps2": g[:, 0], "ay_mps2": g[:, 1], "az_mps2": g[:, 2],
        "mx_nT": b[:, 0], "my_nT": b[:, 1], "mz_nT": b[:, 2],
        "wx_rps": w[:, 0], "wy_rps": w[:, 1], "wz_rps": w[:, 2],
        "true_inc_deg": inc, "true_azi_deg": np.full(t.size, 45.0), "true_tf_deg": tf,
    }  # fmt: skip
    path = tmp_path / "bench.csv"
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols), comments="")
    result = rssbench(tmp_path, "compare", str(path), "-f", "raw", "-f", "rss-ukf", "-o", "cmp")
    assert_ok(result)
    # no site: the magnetic azimuth is scored against the true one, and compare says so
    note = [x for x in result.stderr.splitlines() if "no declination given" in x]
    assert len(note) == 1 and note[0].startswith("rssbench: note: bench:")
    rows = {(r["filter"], r["angle"]): r for r in csv.DictReader((tmp_path / "cmp" / "compare.csv").open())}
    assert float(rows[("rss-ukf", "inc")]["rms_deg"]) < float(rows[("raw", "inc")]["rms_deg"]) / 3
    assert float(rows[("rss-ukf", "tf")]["rms_deg"]) < float(rows[("raw", "tf")]["rms_deg"]) / 3
    assert abs(float(rows[("raw", "inc")]["inc_step_lag_s"])) < 0.1  # raw follows at once
    # the step is not in the gyro (which says: a pure spin), so only the accelerometer moves the
    # filter, slowly by design (it trusts the gyro's integral): a lag, capped by the 20 s window
    assert 5.0 < float(rows[("rss-ukf", "inc")]["inc_step_lag_s"]) <= 20.0
    # before the step it is unbiased: gravity (not in the file) estimated, not the median |accel|
    assert float(rows[("rss-ukf", "inc")]["rms_deg"]) < 0.6
    assert "inc step lag s" in (tmp_path / "cmp" / "compare.md").read_text()


# -- compile --------------------------------------------------------------------------------------


def test_compile_fills_numba_cache_with_every_kernel(tmp_path: Path) -> None:
    """``rssbench compile`` runs every compiled path once and leaves their machine code in the
    cache it names (here an empty ``NUMBA_CACHE_DIR``, so this is the cold compile: about a minute)."""
    import os

    cache = tmp_path / "numba-cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    # the cold compile is the point here (no work to cut): its bound is a hang guard, not a timing
    # expectation (about a minute on an idle 2-core machine, several times that on a loaded one)
    result = subprocess.run(
        [sys.executable, "-m", "rssbench", "compile"], cwd=tmp_path, env=env, capture_output=True,
        text=True, timeout=3600,
    )  # fmt: skip
    assert_ok(result)
    kernels = ("paper-ukf, white-ukf", "rss-ukf", "rss-rts", "paper-ukf batched (lane kernel)", "simulator")
    for name in kernels:
        assert re.search(rf"^  {re.escape(name)}: [0-9.]+ s$", result.stdout, re.M), name
    assert str(cache) in result.stdout
    index = {p.name.split("-")[0] for p in cache.rglob("*.nbi")}
    for kernel in ("paper.paper_run", "rss.rss_run", "rss.rss_run_record",
                   "paper_batch.paper_lanes_run", "ribs._pad_profile", "mujoco_sim._block_ok"):  # fmt: skip
        assert kernel in index, (kernel, sorted(index))


# -- defaults and help (issue 14) -----------------------------------------------------------------


def test_filter_defaults_to_rss_ukf_and_says_so(tmp_path: Path) -> None:
    """The default is the best filter, the same for ``filter``, ``hil run`` and ``hil replay``;
    ``--help`` and ``--list`` say which it is."""
    from rssbench.cli import build_parser
    from rssbench.filter.registry import DEFAULT_FILTER

    assert DEFAULT_FILTER == "rss-ukf"
    parser = build_parser()
    for argv in (["filter", "x.csv", "-o", "o.csv"], ["hil", "run"], ["hil", "replay", "x.blf"]):
        assert parser.parse_args(argv).filter == "rss-ukf", argv
    result = rssbench(tmp_path, "filter", "--help")
    assert_ok(result)
    assert "(default: rss-ukf" in " ".join(result.stdout.split())
    listing = rssbench(tmp_path, "filter", "--list")
    assert_ok(listing)
    marked = [line.split()[0] for line in listing.stdout.splitlines() if "(the default)" in line]
    assert marked == ["rss-ukf"]


def _parser_actions(parser, path: str = "rssbench"):
    """Every (command path, action) of the parser tree, subcommands included."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                yield f"{path} {choice.dest}", choice
            for name, sub in action.choices.items():
                yield from _parser_actions(sub, f"{path} {name}")
        elif not isinstance(action, argparse._HelpAction):
            yield path, action


def test_every_option_has_a_help_text_that_states_its_default() -> None:
    """Walks the whole parser tree: every option and subcommand (other than -h) has a help text;
    one with a default value names it; each of our own options that takes a value says its
    default (or that it is required). Rerun's and python-can's flags carry their own texts."""
    import argparse

    from can.cli import add_bus_arguments

    from rssbench.cli import build_parser
    from rssbench.viz.rerun_cli import add_rerun_args

    foreign_parser = argparse.ArgumentParser(add_help=False)
    add_rerun_args(foreign_parser)
    add_bus_arguments(foreign_parser)
    foreign = {a.dest for a in foreign_parser._actions}
    no_help, no_default = [], []
    for path, action in _parser_actions(build_parser()):
        name = "/".join(action.option_strings) or action.dest
        text = action.help
        if not text or text == argparse.SUPPRESS:
            no_help.append(f"{path} {name}")
            continue
        if not action.option_strings or action.dest in foreign:
            continue
        takes_value = action.nargs != 0
        has_default = action.default not in (None, False, argparse.SUPPRESS)
        if (has_default or takes_value) and "default" not in text and "required" not in text:
            no_default.append(f"{path} {name}: {text!r}")
    assert not no_help, no_help
    assert not no_default, no_default


# -- every input checked before anything runs (issue 14) -----------------------------------------

#: modules that mean a filter kernel was loaded or a simulation started
HEAVY = (
    "numba",
    "rssbench.filter.kernels.rss",
    "rssbench.filter.kernels.paper",
    "mujoco",
    "rssbench.sim.mujoco_sim",
)


def run_main(cwd: Path, *args: str) -> tuple[int, str, list[str]]:
    """``main(args)`` in a fresh interpreter: (exit status, stderr, the HEAVY modules it loaded)."""
    import json

    code = (
        "import json, sys\n"
        "from rssbench.cli import main\n"
        f"rc = main({list(args)!r})\n"
        f"print(json.dumps({{'rc': rc, 'loaded': [m for m in {HEAVY!r} if m in sys.modules]}}))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=300, check=False
    )
    assert result.stdout.strip(), result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    return report["rc"], result.stderr, report["loaded"]


def assert_one_line_error(rc: int, stderr: str, *names: str) -> None:
    assert rc == 2, (rc, stderr)
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("rssbench: error:"), stderr
    for name in names:
        assert name in lines[0], (name, lines[0])


def test_filter_list_imports_no_kernel(tmp_path: Path) -> None:
    rc, _, loaded = run_main(tmp_path, "filter", "--list")
    assert rc == 0 and loaded == []


@pytest.mark.parametrize(
    ("files", "args", "expected"),
    [
        ({}, ["absent.csv", "-o", "o.csv"], ["absent.csv", "no such file"]),
        ({"noaz.csv": "t_s,ax_mps2,ay_mps2\n0,1,2\n"}, ["noaz.csv", "-o", "o.csv"], ["noaz.csv", "az_mps2"]),
        (
            {"back.csv": f"{HEADER}\n0.0,0,0,9.8\n0.25,0,0,9.8\n0.125,0,0,9.8\n"},
            ["back.csv", "-o", "o.csv"],
            ["back.csv", "row 3", "0.125"],
        ),
        ({"ok.csv": f"{HEADER}\n0,0,0,9.8\n"}, ["ok.csv", "-o", "nodir/o.csv"], ["nodir", "does not exist"]),
        ({"ok.csv": f"{HEADER}\n0,0,0,9.8\n"}, ["ok.csv", "-o", "o.csv", "--latitude", "95"], ["--latitude"]),
        ({"ok.csv": f"{HEADER}\n0,0,0,9.8\n"}, ["ok.csv", "-o", "o.csv", "-f", "nope"], ["'nope'"]),
    ],
    ids=["missing-file", "missing-column", "time-backwards", "output-folder", "latitude", "filter-name"],
)
def test_filter_checks_its_input_before_loading_any_kernel(tmp_path: Path, files, args, expected) -> None:
    """The default filter (rss-ukf) is compiled: a bad input is its one-line error with numba and
    the kernel modules never imported, and no output written."""
    for name, content in files.items():
        (tmp_path / name).write_text(content)
    rc, stderr, loaded = run_main(tmp_path, "filter", *args)
    assert_one_line_error(rc, stderr, *expected)
    assert loaded == [], loaded
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize(
    ("files", "args", "expected"),
    [
        ({}, ["sliding", "absent.parquet"], ["absent.parquet", "no such file"]),
        (
            {"bad.toml": "[hole]\ninc_deg = 500\n"},
            ["sliding", "bad.toml"],
            ["bad.toml", "hole.inc_deg", "500"],
        ),
        ({"nt.csv": f"{HEADER}\n0,0,0,9.8\n0.1,0,0,9.8\n"}, ["sliding", "nt.csv"], ["nt.csv", "no truth"]),
        ({}, ["sliding", "nonesuch"], ["'nonesuch'"]),
        ({}, ["sliding", "-f", "raw", "-f", "nope"], ["'nope'"]),
        ({}, ["sliding", "sliding"], ["'sliding'", "earlier input"]),
        ({}, ["sliding", "--duration", "inf"], ["--duration"]),
    ],
    ids=[
        "missing-file",
        "bad-scenario",
        "no-truth",
        "unknown-scenario",
        "filter-name",
        "same-name",
        "duration",
    ],
)
def test_compare_checks_every_input_before_simulating(tmp_path: Path, files, args, expected) -> None:
    """The bad input comes after a valid scenario: the error is the first thing the command does
    (MuJoCo and the kernels never imported), and no output folder or figure is written."""
    for name, content in files.items():
        (tmp_path / name).write_text(content)
    rc, stderr, loaded = run_main(tmp_path, "compare", *args, "-o", "cmp")
    assert_one_line_error(rc, stderr, *expected)
    assert loaded == [], loaded
    assert not (tmp_path / "cmp").exists()
    assert not list(tmp_path.rglob("*.png"))


def test_compare_output_folder_that_is_a_file(tmp_path: Path) -> None:
    (tmp_path / "cmp").write_text("a file")
    rc, stderr, loaded = run_main(tmp_path, "compare", "sliding", "-o", "cmp")
    assert_one_line_error(rc, stderr, "cmp", "is a file")
    assert loaded == []


# -- no magnetometer (issue 14) ---------------------------------------------------------------------


def test_filter_without_a_magnetometer_says_the_azimuth_is_unknown(tmp_path: Path, stream_csv: Path) -> None:
    """A stream without magnetometer columns: the console claims no north, every row is flagged
    8, and (for a filter with an error model) its azimuth sigma is 180 deg. The default filter
    (no -f) is rss-ukf."""
    table = pacsv.read_csv(stream_csv).drop_columns(["mx_nT", "my_nT", "mz_nT"])
    pacsv.write_csv(table, tmp_path / "nomag.csv")
    for args, name in (([], "rss-ukf"), (["-f", "paper-ukf"], "paper-ukf"), (["-f", "raw"], "raw")):
        result = rssbench(tmp_path, "filter", "nomag.csv", *args, "-o", f"{name}.csv")
        assert_ok(result)
        assert result.stdout.startswith(f"{name}: 2001 samples"), result.stdout
        assert "azimuth: unknown (no magnetometer)" in result.stdout, result.stdout
        assert "north" not in result.stdout
        out = read_csv(tmp_path / f"{name}.csv")
        assert np.all(out["quality"] & int(Quality.NO_MAGNETOMETER)), name
        for col in ("inc_deg", "azi_deg", "tf_deg"):
            assert np.all(np.isfinite(out[col])), (name, col)
        if name == "raw":
            assert tuple(out) == NO_SIGMA_COLUMNS
        else:
            assert tuple(out) == COLUMNS
            np.testing.assert_array_equal(out["azi_sigma_deg"], 180.0)


# -- progress bars (issue 14) -----------------------------------------------------------------------


def test_progress_bars_count_whole_samples_without_warnings(tmp_path: Path) -> None:
    """The simulation's bar counts samples (integers) and ends exactly at its total: no float
    counts such as 10.049999999999999/30.0 and no tqdm warning on stderr."""
    result = rssbench(tmp_path, "sim", "paper", "-o", "o", "--duration", "30")
    assert_ok(result)
    assert "Warning" not in result.stderr, result.stderr
    counts = re.findall(r"(\S+)/(\S+) \[", result.stderr)
    assert counts, result.stderr
    for done, total in counts:
        assert re.fullmatch(r"\d+", done) and re.fullmatch(r"\d+", total), (done, total)
    assert ("1000", "1000") in counts  # 30 s every 0.03 s


def test_compare_runs_what_can_run_on_a_stream_without_a_gyro(tmp_path: Path) -> None:
    """The peers integrate a gyro: on a stream without one, compare says so on one line, runs
    the others, and the summary table says which did not run (the kinematic paper experiment has
    no gyro)."""
    src = write_stream(simulate(PaperExperiment(duration_s=20.0, seed=2)), tmp_path / "nogyro.csv")
    result = rssbench(tmp_path, "compare", str(src), "-f", "raw", "-f", "vqf", "-o", "cmp")
    assert_ok(result)
    assert "nogyro: no gyro: vqf not run" in result.stderr
    md = (tmp_path / "cmp" / "compare.md").read_text()
    summary = next(line for line in md.splitlines() if line.startswith("| nogyro |"))
    assert "not run (no gyro)" in summary and "| raw |" in md


def test_site_and_tool_flags_reach_the_filter_as_a_sidecar_does(tmp_path: Path) -> None:
    """The same readings written in a board's own axes (turned 90 deg, specific force) with
    ``--tool`` describing it, and in tool axes with a sidecar giving the same site: the filter
    output is the same, and the command says what it used."""
    s = simulate(PaperExperiment(duration_s=10.0, seed=3))
    tool_axes = write_stream(s, tmp_path / "tool.csv")
    (tmp_path / "tool.toml").write_text('[site]\nlatitude_deg = 36.0\nlongitude_deg = 118.5\n')
    board = SensorStream(
        t_s=s.t_s, accel_mps2=-np.column_stack([-s.accel_mps2[:, 1], s.accel_mps2[:, 0], s.accel_mps2[:, 2]]),
        mag_nT=np.column_stack([-s.mag_nT[:, 1], s.mag_nT[:, 0], s.mag_nT[:, 2]]), rpm=s.rpm, truth=s.truth,
    )  # fmt: skip
    board_csv = write_stream(board, tmp_path / "board.csv")
    (tmp_path / "board-tool.toml").write_text(
        '[accelerometer]\naxes = ["-y", "x", "z"]\nconvention = "specific_force"\n'
        '[magnetometer]\naxes = ["-y", "x", "z"]\n'
    )
    a = rssbench(tmp_path, "filter", str(tool_axes), "-f", "paper-ukf", "-o", "a.csv")
    b = rssbench(
        tmp_path, "filter", str(board_csv), "-f", "paper-ukf", "-o", "b.csv", "--site", "36,118.5",
        "--tool", "board-tool.toml",
    )  # fmt: skip
    assert_ok(a), assert_ok(b)
    assert "sidecar" in a.stderr and "IGRF" in a.stderr and "(normal gravity)" in a.stderr
    assert "board-tool.toml" in b.stderr and "specific_force" in b.stderr
    ta, tb = pacsv.read_csv(tmp_path / "a.csv"), pacsv.read_csv(tmp_path / "b.csv")
    for name in ("inc_deg", "azi_deg", "tf_deg"):
        np.testing.assert_allclose(ta.column(name).to_numpy(), tb.column(name).to_numpy(), atol=1e-9)
    assert "azimuth: true north" in a.stdout  # the IGRF's declination made it true


def test_errors_and_warnings_are_one_printable_line(tmp_path, monkeypatch, capsys):
    """A binary file given as a stream: the parser's message echoes its bytes, which now come out
    escaped, one line; a Python warning raised under a command is one line too (before: the
    warnings module's two lines, the source path and the offending source line)."""
    import warnings

    from rssbench import cli

    binary = tmp_path / "bin.csv"
    binary.write_bytes(bytes(range(256)) * 2)
    assert cli.main(["filter", str(binary), "-o", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith(f"rssbench: error: {binary}")
    assert all(c.isprintable() for c in err.rstrip("\n"))

    seen = []

    def noisy(args):  # the command's body: how a warning raised here would be printed
        seen.append(warnings.formatwarning("three\nlines\nhere", RuntimeWarning, "/src/x.py", 7, "x = 1"))
        return 0

    args = cli.build_parser().parse_args(["filter", "--list"])
    args.func = noisy
    monkeypatch.setattr(cli, "build_parser", lambda: type("P", (), {"parse_args": lambda self, a: args})())
    before = warnings.formatwarning
    assert cli.main(["filter", "--list"]) == 0
    assert seen == ["rssbench: warning: RuntimeWarning: three\\x0alines\\x0ahere\n"]
    assert warnings.formatwarning is before  # restored after the command


def test_a_cold_kernel_cache_is_announced_once(tmp_path, monkeypatch, capsys):
    """Issue 18: a first run from an empty numba cache compiles for about a minute; the command
    says so once, before it starts. Warm here (the kernels are cached), so the check says False
    for the real kernel; the announcement itself with the check made to say cold."""
    from rssbench.cli import main
    from rssbench.filter.kernels import jitcache, rss
    from rssbench.sim.stream import SensorStream
    from rssbench.sim.streamio import write_stream

    rss.FastRssUKF  # noqa: B018  (the module loaded, its kernel cached by earlier tests)
    n = 50
    s = SensorStream(t_s=np.arange(n) * 0.01, accel_mps2=np.tile([0.0, 0.0, 9.8], (n, 1)))
    src = write_stream(s, tmp_path / "s.csv")
    assert main(["filter", str(src), "-o", str(tmp_path / "a.csv")]) == 0
    assert jitcache.cold(rss.rss_run) is False
    assert jitcache.COMPILE_NOTE not in capsys.readouterr().err
    monkeypatch.setattr(jitcache, "cold", lambda *d: True)
    assert main(["filter", str(src), "-o", str(tmp_path / "b.csv")]) == 0
    assert capsys.readouterr().err.count(jitcache.COMPILE_NOTE) == 1


def test_cold_reads_numbas_cache_index(tmp_path):
    """``jitcache.cold``: True when a kernel's cache index file is missing, False once it exists
    (the object path is numba's FunctionCache, read as the real dispatchers carry it)."""
    from types import SimpleNamespace

    from rssbench.filter.kernels import jitcache

    index = tmp_path / "rss.rss_run-1.py311.nbi"
    fake = SimpleNamespace(_cache=SimpleNamespace(_cache_file=SimpleNamespace(_index_path=str(index))))
    assert jitcache.cold(fake) is jitcache.CACHING
    index.write_bytes(b"")
    assert jitcache.cold(fake) is False
    assert jitcache.cold(SimpleNamespace()) is False  # not a cached dispatcher: no claim
