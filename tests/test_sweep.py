"""Sweeps: the sweep file, a real local process pool, a real Dask scheduler with two worker
processes on 127.0.0.1, a sweep killed midway and resumed, failed runs recorded, the report."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from rssbench.cli import main
from rssbench.errors import InputError
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.metrics.truth import attitude_errors
from rssbench.filter.registry import make_filter
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.scenario import load_scenario, scenario_from_dict, scenario_to_dict
from rssbench.sweep.execute import read_results
from rssbench.sweep.spec import load_sweep, sweep_from_dict

BASE = "rotating-150rpm-steering"
# 4 runs of 2 s: a collar wider than the 8.5 in hole is a cross-field error -> 2 failed runs. The
# errors count from 1.5 s: rss-ukf aligns over its first second (gyro_align_s), then settles.
SMALL = f"""
name = "small"
base = "{BASE}"
seed = 3
filters = ["raw", "rss-ukf"]
settle_s = 1.5
[scenario]
duration_s = 2.0
[vary]
"drive.rpm" = [60.0, 150.0]
"bha.collar_od_in" = [6.75, 9.0]
"bit.mesh_lateral" = {{ random = "uniform", low = 0.0, high = 0.1, n = 1 }}
"""
# 16 runs for the kill-and-resume test (a range over the whole-number seed).
LONG = f"""
base = "{BASE}"
filters = ["raw", "rss-ukf"]
metrics = ["inc_rms_deg", "tf_rms_deg"]
settle_s = 1.0
[scenario]
duration_s = 3.0
[vary]
seed = {{ start = 0, stop = 15, num = 16 }}
"""
TIMING = ["sim_s", "filter_s", "worker"]  # measured, not computed: left out of comparisons


def _sorted(table: pa.Table) -> dict[str, list]:
    keep = [c for c in table.column_names if c not in TIMING]
    return table.select(keep).sort_by([("run_id", "ascending"), ("filter", "ascending")]).to_pydict()


def _same(a: dict[str, list], b: dict[str, list]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if x and isinstance(x[0], float):
            np.testing.assert_array_equal(np.array(x), np.array(y), err_msg=key)  # NaN == NaN here
        else:
            assert x == y, key


@pytest.fixture(scope="module")
def small_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sweepfile") / "small.toml"
    path.write_text(SMALL)
    return path


@pytest.fixture(scope="module")
def local_dir(small_file, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("local")
    assert main(["sweep", str(small_file), "-o", str(out), "--workers", "2", "--no-progress"]) == 0
    return out


# ----------------------------------------------------------------------------- the sweep file


def _sweep(**over):
    data = {"base": BASE, "filters": ["raw"], "vary": {"drive.rpm": [60.0]}, **over}
    return sweep_from_dict(data, "s.toml")


def _assert_one_line_error(over: dict, words: list[str]) -> None:
    """The sweep file ``over`` is refused with one line holding every one of ``words``."""
    with pytest.raises(InputError) as err:
        _sweep(**over)
    message = str(err.value)
    assert "\n" not in message
    for word in words:
        assert word in message


@pytest.mark.parametrize(
    ("over", "words"),
    [
        ({"colour": 1}, ["s.toml", "unknown key 'colour'"]),
        ({"vary": {"drive.rmp": [1.0]}}, ["vary.'drive.rmp'", "not a scenario field"]),
        ({"vary": {"drive": [1.0]}}, ["vary.'drive'", "not a scenario field"]),
        ({"vary": {"drive.rpm": {"start": 1, "stop": 2, "num": 0}}}, ["num = 0", ">= 1"]),
        ({"vary": {"drive.rpm": {"start": 1, "stop": 2}}}, ["vary.'drive.rpm'", "{start, stop, num}"]),
        ({"vary": {"drive.rpm": ["fast"]}}, ["vary.'drive.rpm'[0]", "'fast'", "expected a finite number"]),
        ({"vary": {"seed": [1.5]}}, ["vary.'seed'[0]", "whole number"]),
        ({"vary": {"drive.rpm": {"random": "gamma", "n": 2}}}, ["'gamma'", "uniform"]),
        ({"vary": {"drive.rpm": {"random": "uniform", "low": 2.0, "high": 1.0, "n": 2}}}, ["high = 1.0"]),
        (
            {
                "vary": {
                    "drive.rpm": {"random": "uniform", "low": 0.0, "high": 1.0, "n": 2},
                    "hole.inc_deg": {"random": "uniform", "low": 0.0, "high": 1.0, "n": 3},
                }
            },
            ["n = [2, 3]"],
        ),
        ({"filters": ["raw", "kalman"]}, ["filters", "'kalman' is unknown", "rss-ukf"]),
        ({"metrics": ["inc_rms"]}, ["metrics", "'inc_rms' is unknown", "inc_rms_deg"]),
        ({"scenario": {"hole": {"inc_deg": 500.0}}}, ["[scenario]", "hole.inc_deg = 500.0", "out of range"]),
        ({"base": "nowhere"}, ["'nowhere'", "not built in"]),
    ],
)
def test_sweep_file_errors_name_file_key_value(over, words):
    _assert_one_line_error(over, words)


def test_cli_bad_sweep_file_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(SMALL.replace('"rss-ukf"]', '"rss-ukf", "nope"]'))
    assert main(["sweep", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"rssbench: error: {path}: filters: 'nope' is unknown, expected one of " + err[0].split("of ", 1)[1]
    ]


def test_expansion_product_ranges_draws_and_stable_ids(small_file, tmp_path):
    sweep = load_sweep(small_file)
    runs = sweep.runs()
    assert len(runs) == len(sweep) == 4
    assert [(r.params["drive.rpm"], r.params["bha.collar_od_in"]) for r in runs] == [
        (60.0, 6.75), (60.0, 9.0), (150.0, 6.75), (150.0, 9.0)
    ]  # fmt: skip
    draws = [r.params["bit.mesh_lateral"] for r in runs]
    assert len(set(draws)) == 4 and all(0.0 <= d <= 0.1 for d in draws)  # a draw per run
    assert runs[1].scenario["bha"]["collar_od_in"] == 9.0 and runs[1].scenario["duration_s"] == 2.0
    again = load_sweep(small_file).runs()
    assert [r.run_id for r in again] == [r.run_id for r in runs]  # reproducible
    assert len({r.run_id for r in runs}) == 4
    other = tmp_path / "other.toml"
    other.write_text(SMALL.replace("seed = 3", "seed = 4"))
    assert {r.run_id for r in load_sweep(other).runs()}.isdisjoint({r.run_id for r in runs})
    seeds = [r.params["seed"] for r in sweep_from_dict(
        {"base": BASE, "filters": ["raw"], "vary": {"seed": {"start": 0, "stop": 6, "num": 4}}}
    ).runs()]  # fmt: skip
    assert seeds == [0, 2, 4, 6] and all(isinstance(s, int) for s in seeds)


# ----------------------------------------------------------------------------- local and Dask


def test_local_sweep_rows_failed_runs_and_a_direct_computation(local_dir):
    table = read_results(local_dir)
    rows = table.to_pylist()
    assert len(rows) == 4 * 2  # one row per run x filter
    failed = [r for r in rows if r["status"] == "failed"]
    assert {r["bha.collar_od_in"] for r in failed} == {9.0} and len(failed) == 4
    assert all("collar_od_in 9.0 must be below hole.diameter_in" in r["error"] for r in failed)
    assert all(np.isnan(r["inc_rms_deg"]) for r in failed)
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) == 4 and all(r["error"] == "" and r["samples"] > 0 for r in ok)
    # one row against the same run computed here, from the base scenario and the row's parameters
    row = next(r for r in ok if r["filter"] == "rss-ukf" and r["drive.rpm"] == 150.0)
    data = scenario_to_dict(load_scenario(BASE))
    data["duration_s"] = 2.0
    data["drive"]["rpm"] = row["drive.rpm"]
    data["bha"]["collar_od_in"] = row["bha.collar_od_in"]
    data["bit"]["mesh_lateral"] = row["bit.mesh_lateral"]
    stream = BhaSimulator(scenario_from_dict(data)).simulate()
    cfg = FilterConfig.from_stream(stream)
    e = attitude_errors(
        make_filter("rss-ukf", cfg).run(stream), stream.truth, stream.t_s, 1.5, cfg.declination_rad
    )
    for angle in ("inc", "azi", "tf"):
        assert row[f"{angle}_rms_deg"] == e[angle].rms_deg
        assert row[f"{angle}_p95_deg"] == e[angle].p95_deg
    assert row["inc_rms_deg"] < 5.0  # the filter did its job: not a table of garbage
    assert row["samples"] == len(stream)


def test_dask_cluster_gives_the_same_table(small_file, local_dir, tmp_path):
    from distributed import LocalCluster

    out = tmp_path / "dask"
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        args = ["sweep", str(small_file), "-o", str(out), "--scheduler", cluster.scheduler_address]
        assert main([*args, "--no-progress"]) == 0
        worker_pids = {int(w.pid) for w in cluster.workers.values()}
    table = read_results(out)
    ran_on = {int(w.rsplit(":", 1)[1]) for w in table["worker"].to_pylist() if w}
    assert ran_on <= worker_pids and os.getpid() not in ran_on  # on the cluster's processes
    _same(_sorted(table), _sorted(read_results(local_dir)))


def test_dask_unreachable_scheduler_is_an_input_error():
    import socket

    from rssbench.sweep.execute import DaskExecutor

    with socket.socket() as s:  # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(InputError, match=f"--scheduler tcp://127.0.0.1:{port}: cannot connect"):
        with DaskExecutor(f"tcp://127.0.0.1:{port}", timeout_s=2.0):
            pass


# ----------------------------------------------------------------------------- resume


#: the bound on a sweep process (and on waiting for its runs): a hang guard, not a timing
#: expectation (a sweep of this file takes seconds idle, and several times that on a loaded machine)
HANG_S = 600


def _sweep_cmd(path: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "rssbench", "sweep", str(path), "-o", str(out), "--workers", "1"]


def _start_sweep(path: Path, out: Path) -> subprocess.Popen:
    """``rssbench sweep`` in its own process group (so that a test can kill it with its workers)."""
    return subprocess.Popen(
        _sweep_cmd(path, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )


def _long_sweep(tmp_path: Path) -> tuple[Path, Path, subprocess.Popen]:
    """The 16-run ``LONG`` sweep started in ``tmp_path``: (its file, its folder, the driver)."""
    path = tmp_path / "long.toml"
    path.write_text(LONG)
    out = tmp_path / "out"
    return path, out, _start_sweep(path, out)


def _wait_for_runs(proc: subprocess.Popen, parts: Path, n: int) -> None:
    """Until ``n`` run results are written (a bounded wait: a hang guard); the sweep must still be
    running."""
    deadline = time.monotonic() + HANG_S
    while len(list(parts.glob("run-*.parquet"))) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"fewer than {n} runs written in {HANG_S} s"
        time.sleep(0.02)


def test_killed_sweep_resumes_without_repeating_or_losing_a_run(tmp_path):
    path, out, proc = _long_sweep(tmp_path)
    parts = out / "results"
    try:
        _wait_for_runs(proc, parts, 3)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its pool worker, mid-run
        proc.communicate(timeout=HANG_S)
    before = {p.name: p.stat().st_mtime_ns for p in parts.glob("run-*.parquet")}
    assert 3 <= len(before) < 16, "the sweep should have been killed midway"
    done = subprocess.run(_sweep_cmd(path, out), capture_output=True, text=True, timeout=HANG_S)
    assert done.returncode == 0, done.stderr
    summary = f"16 runs: {len(before)} done before, {16 - len(before)} submitted"
    assert summary in done.stdout
    for name, mtime in before.items():
        assert (parts / name).stat().st_mtime_ns == mtime  # not recomputed
    assert not list(parts.glob(".tmp-*"))
    table = read_results(out)
    ids = table.filter(pa.compute.equal(table["filter"], "raw"))["run_id"].to_pylist()
    assert sorted(ids) == sorted(r.run_id for r in load_sweep(path).runs())  # each run exactly once
    assert table.num_rows == 32 and set(table["status"].to_pylist()) == {"ok"}
    assert set(table.filter(pa.compute.equal(table["filter"], "raw"))["seed"].to_pylist()) == set(range(16))


def _pool_workers(parent: int) -> list[int]:
    """Pids of the process-pool workers (``spawn_main``, not the resource tracker) of ``parent``."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            stat = (proc / "stat").read_text()
            cmd = (proc / "cmdline").read_bytes().decode(errors="replace")
        except (OSError, ValueError):
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent and "spawn_main" in cmd:
            pids.append(int(proc.name))
    return pids


def test_a_worker_process_that_dies_loses_its_runs_unrecorded_and_a_rerun_runs_them(tmp_path):
    path, out, proc = _long_sweep(tmp_path)
    parts = out / "results"
    try:
        _wait_for_runs(proc, parts, 2)
        workers = _pool_workers(proc.pid)
        assert len(workers) == 1
        os.kill(workers[0], signal.SIGKILL)  # the worker, not the driver
        stdout, stderr = proc.communicate(timeout=HANG_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 1, stderr
    assert b"lost with a worker process that died: rerun" in stderr
    done = len(list(parts.glob("run-*.parquet")))
    assert 2 <= done < 16 and f"{16 - done} lost".encode() in stdout
    assert set(read_results(out)["status"].to_pylist()) == {"ok"}  # nothing recorded as failed
    again = subprocess.run(_sweep_cmd(path, out), capture_output=True, text=True, timeout=HANG_S)
    assert again.returncode == 0, again.stderr
    assert f"16 runs: {done} done before, {16 - done} submitted ({16 - done} ok, 0 failed)" in again.stdout
    assert read_results(out).num_rows == 32


def _alive(pid: int) -> bool:
    """The process exists and has not ended (a zombie waiting for its reaper has)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def test_a_killed_driver_takes_its_workers_with_it(tmp_path):
    """kill -9 of the driver alone (not its group): before, its pool workers were re-parented
    and ran on for minutes (about 390 MB each); now each ends within a second or so."""
    _, out, proc = _long_sweep(tmp_path)
    try:
        _wait_for_runs(proc, out / "results", 1)
        workers = _pool_workers(proc.pid)
        assert len(workers) == 1
        os.kill(proc.pid, signal.SIGKILL)  # the driver only (its pipes stay open while workers live)
        deadline = time.monotonic() + 20.0
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        alive = [w for w in workers if _alive(w)]
        assert not alive, f"workers {alive} outlived their driver"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=HANG_S)


def test_rerun_skips_failed_runs_unless_retry_failed(small_file, local_dir, tmp_path, capsys):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(local_dir, out)
    assert main(["sweep", str(small_file), "-o", str(out), "--no-progress"]) == 0
    assert "4 runs: 4 done before, 0 submitted" in capsys.readouterr().out
    assert (
        main(["sweep", str(small_file), "-o", str(out), "--workers", "1", "--retry-failed", "--no-progress"])
        == 0
    )
    assert "4 runs: 2 done before, 2 submitted (0 ok, 2 failed)" in capsys.readouterr().out
    _same(_sorted(read_results(out)), _sorted(read_results(local_dir)))


def test_folder_of_another_sweep_is_refused(local_dir, tmp_path, capsys):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(local_dir, out)
    other = tmp_path / "other.toml"
    other.write_text(SMALL.replace("duration_s = 2.0", "duration_s = 2.5"))
    assert main(["sweep", str(other), "-o", str(out), "--no-progress"]) == 2
    assert "runs that are not in" in capsys.readouterr().err


# ----------------------------------------------------------------------------- report


def test_sweep_report_table_and_figures(local_dir, capsys):
    assert main(["sweep-report", str(local_dir)]) == 0
    text = (local_dir / "report.md").read_text()
    table = read_results(local_dir)
    rss = [r for r in table.to_pylist() if r["filter"] == "rss-ukf" and r["status"] == "ok"]
    median = float(np.median([r["inc_rms_deg"] for r in rss]))
    assert f"| rss-ukf | 2 | 2 | {median:.3f} |" in text
    assert "## Median RMS error vs rotary speed [r/min]" in text
    assert text.count("must be below hole.diameter_in") == 2  # the two failed runs, once each
    for key in ("drive_rpm", "bha_collar_od_in", "bit_mesh_lateral"):
        png = local_dir / f"error_vs_{key}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_missing_or_invalid_sweep_file_is_one_input_error(tmp_path):
    with pytest.raises(InputError, match=r"nope\.toml: no such sweep file$"):
        load_sweep(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"[vary\n")
    with pytest.raises(InputError, match=r"bad\.toml: not valid TOML: "):
        load_sweep(bad)
    bad.write_bytes(b"name = '\xff'\n")  # not UTF-8
    with pytest.raises(InputError, match=r"bad\.toml: not valid TOML: "):
        load_sweep(bad)


# ----------------------------------------------------------------------------- site and tool

USER_SITE = "36.1,-97.1,2026-12-01,2500"
#: the top of a sweep file without a description (keys before tables: TOML)
BODY = (
    f'base = "{BASE}"\nfilters = ["raw"]\nsettle_s = 1.0\n[scenario]\nduration_s = 2.0\n[vary]\nseed = [4]\n'
)
USER = f'metadata = "user"\nsite = "{USER_SITE}"\ntool = "mems-imu"\n' + BODY.replace(
    'filters = ["raw"]', 'filters = ["raw", "paper-ukf"]'
)


def _somigliana(lat_deg: float, tvd_m: float) -> float:
    """WGS-84 normal gravity (Somigliana) plus the free-air and Bouguer terms for 2,670 kg/m^3."""
    s2 = np.sin(np.radians(lat_deg)) ** 2
    surface = 9.7803253359 * (1 + 0.00193185265241 * s2) / np.sqrt(1 - 0.00669437999013 * s2)
    return float(surface + (0.3086e-5 - 4 * np.pi * 6.674e-11 * 2670.0) * tvd_m)


def _rows(**keys) -> dict[str, dict]:
    """The rows of the one run of a tiny sweep with ``keys`` (run in this process, by the worker's
    own function), by filter."""
    from rssbench.sweep.run import run_one

    data = {"base": BASE, "filters": ["raw"], "settle_s": 1.0, "scenario": {"duration_s": 2.0}}
    sweep = sweep_from_dict({**data, "vary": {"seed": [4]}, **keys}, "s.toml")
    return {row["filter"]: row for row in run_one(sweep.runs()[0])}


@pytest.fixture(scope="module")
def user_dir(tmp_path_factory) -> tuple[Path, str]:
    """A real user-mode sweep (site and tool from the file): its folder and what it printed on stderr."""
    import contextlib
    import io

    root = tmp_path_factory.mktemp("user")
    (root / "user.toml").write_text(USER)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        args = ["sweep", str(root / "user.toml"), "-o", str(root / "out"), "--workers", "1", "--no-progress"]
        assert main(args) == 0
    return root / "out", err.getvalue()


def test_user_mode_gives_the_filters_a_plain_log_described_by_the_site_and_tool(user_dir, tmp_path):
    import dataclasses

    from rssbench.cli import build_parser
    from rssbench.describe_cli import description_from_args
    from rssbench.sim.streamio import csv_view, read_stream, write_stream

    out, err = user_dir
    rows = {r["filter"]: r for r in read_results(out).to_pylist()}
    assert set(rows) == {"raw", "paper-ukf"} and {r["status"] for r in rows.values()} == {"ok"}
    row = rows["paper-ukf"]
    assert (row["metadata"], row["site"], row["tool"]) == ("user", f"--site {USER_SITE}", "mems-imu")
    # The world, built here: the base scenario at the given site, with its normal gravity.
    data = scenario_to_dict(load_scenario(BASE))
    data.update(duration_s=2.0, seed=4)
    g = _somigliana(36.1, 2500.0)
    data["site"].update(latitude_deg=36.1, longitude_deg=-97.1, date="2026-12-01", depth_m=2500.0, g_mps2=g)
    stream = BhaSimulator(scenario_from_dict(data)).simulate()
    sim = stream.meta
    assert sim["radial_offset_m"] == 0.02 and sim["sensor_delay_s"] > 0.005  # the simulator knows them...
    assert np.isnan(row["given_radial_offset_m"]) and np.isnan(row["given_sensor_delay_s"])  # ...not the user
    assert row["given_g_mps2"] == pytest.approx(g, abs=1e-9) and row["given_latitude_deg"] == 36.1
    for key in ("total_field_nT", "dip_deg", "declination_deg"):  # the IGRF there: the world's own field
        assert row[f"given_{key}"] == pytest.approx(sim[key], rel=1e-12)
    # The same run as a user runs it: the mems-imu board's CSV log (specific force: -G), read with
    # `rssbench filter log.csv --site ... --tool mems-imu`'s description.
    csv = write_stream(dataclasses.replace(stream, accel_mps2=-stream.accel_mps2), tmp_path / "log.csv")
    logged = read_stream(csv)
    view = csv_view(stream, "x")
    assert set(logged.meta) == set(view.meta) == {"source"}
    np.testing.assert_array_equal(view.gyro_rps, logged.gyro_rps)
    args = build_parser().parse_args(
        ["filter", str(csv), "-o", "a.csv", "--site", USER_SITE, "--tool", "mems-imu"]
    )
    user = description_from_args(args, csv).apply(logged)
    np.testing.assert_array_equal(user.accel_mps2, stream.accel_mps2)
    cfg = FilterConfig.from_stream(user)
    assert "radial_offset_m" not in cfg.options and "sensor_delay_s" not in cfg.options
    assert cfg.g_mps2 == row["given_g_mps2"]
    e = attitude_errors(
        make_filter("paper-ukf", cfg).run(user), user.truth, user.t_s, 1.0, cfg.declination_rad
    )
    for angle in ("inc", "azi", "tf"):
        assert row[f"{angle}_rms_deg"] == pytest.approx(e[angle].rms_deg, rel=1e-9, abs=1e-12)
    assert row["inc_rms_deg"] < 15.0  # a filter's result, not garbage
    # What it printed: what the filters got, and where the tool's datasheet differs from the simulation.
    line = next(x for x in err.splitlines() if x.startswith("rssbench sweep (metadata = user): site: "))
    assert "36.1 N -97.1 E 2026-12-01 TVD 2500 m" in line and "(normal gravity)" in line
    assert "tool: mems-imu" in line and "not given: sensor radius" in line
    assert "accel_range_mps2 156.9 (simulated 160" in err


def test_a_tools_axes_are_in_its_log_and_the_description_turns_them_back():
    from rssbench.sim.tool import ToolDescription

    plain = _rows(metadata="user")["raw"]
    board = _rows(metadata="user", tool="example-rotated-board")["raw"]  # sensor x = tool -y, radius 0.02
    for m in ("inc_rms_deg", "azi_rms_deg", "tf_rms_deg", "tf_p95_deg"):
        assert board[m] == plain[m]  # the filter saw the same tool-axis stream (the base radius is 0.02 too)
    assert np.isnan(plain["given_radial_offset_m"]) and plain["tool"] == ""
    assert (board["given_radial_offset_m"], board["given_sensor_delay_s"]) == (0.02, 0.002)  # the tool's
    tool = ToolDescription.load("example-rotated-board")
    stream = BhaSimulator(
        scenario_from_dict({**scenario_to_dict(load_scenario(BASE)), "duration_s": 0.5})
    ).simulate()
    log = tool.to_sensor_axes(stream)
    np.testing.assert_array_equal(log.accel_mps2[:, 0], -stream.accel_mps2[:, 1])
    np.testing.assert_array_equal(log.mag_nT[:, 1], stream.mag_nT[:, 0])
    np.testing.assert_array_equal(tool.to_tool_axes(log).gyro_rps, stream.gyro_rps)


def test_user_mode_knows_the_scenarios_own_site_and_a_given_site_moves_the_world():
    explicit = {"field_model": "explicit", "total_field_nT": 50000.0, "dip_deg": 60.0, "declination_deg": 4.0}
    row = _rows(metadata="user", scenario={"duration_s": 2.0, "site": explicit})["raw"]
    given = [row[f"given_{k}"] for k in ("total_field_nT", "dip_deg", "declination_deg", "latitude_deg")]
    assert given == [50000.0, 60.0, 4.0, 36.0]  # the explicit field is part of what the user knows
    assert row["given_g_mps2"] == pytest.approx(_somigliana(36.0, 2500.0), abs=1e-9)
    assert row["site"] == "--site 36,118.5,2026-12-01,2500 --field-total 50000 --dip 60 --declination 4"
    # --site replaces the location whole: its IGRF, its normal gravity, in the simulated world too
    data = {"base": BASE, "filters": ["raw"], "scenario": {"site": explicit}, "vary": {"seed": [0]}}
    run = sweep_from_dict({**data, "metadata": "user", "site": "30,-95"}, "s.toml").runs()[0]
    site = run.scenario["site"]
    where = [site[k] for k in ("field_model", "latitude_deg", "date", "depth_m")]
    assert where == ["igrf", 30, "2026-12-01", 0]
    assert site["g_mps2"] == pytest.approx(_somigliana(30.0, 0.0), abs=1e-9)
    sim = BhaSimulator(scenario_from_dict(run.scenario)).meta()
    assert sim["declination_deg"] == pytest.approx(run.site.meta()["declination_deg"], rel=1e-12)
    # the default description changes nothing: the run ids of the sweeps from before
    run = sweep_from_dict(data, "s.toml").runs()[0]
    blob = json.dumps(
        {"scenario": run.scenario, "filters": ["raw"], "metrics": list(run.metrics), "settle_s": None},
        sort_keys=True,
        separators=(",", ":"),
        default=str,
    )
    assert run.run_id == hashlib.sha256(blob.encode()).hexdigest()[:16]
    assert run.scenario["site"] == {**scenario_to_dict(load_scenario(BASE))["site"], **explicit}


def test_flags_win_over_the_sweep_files_description(tmp_path, capsys):
    path = tmp_path / "user.toml"
    path.write_text(USER)
    out = tmp_path / "out"
    flags = ["--metadata", "simulator", "--site", "30,-95,2026-06-01,1000", "--declination", "1.5"]
    args = ["sweep", str(path), "-o", str(out), "--workers", "1", "--no-progress", *flags]
    assert main([*args, "--tool", "example-rotated-board"]) == 0
    rows = read_results(out).to_pylist()
    assert len(rows) == 2 and {r["status"] for r in rows} == {"ok"}
    site = "--site 30,-95,2026-06-01,1000 --declination 1.5"
    assert {(r["metadata"], r["site"], r["tool"]) for r in rows} == {
        ("simulator", site, "example-rotated-board")
    }
    row = rows[0]
    given = [row[f"given_{k}"] for k in ("latitude_deg", "declination_deg", "sensor_delay_s")]
    assert given == [30, 1.5, 0.002]
    assert row["given_g_mps2"] == pytest.approx(_somigliana(30.0, 1000.0), abs=1e-9)
    err = capsys.readouterr().err
    assert "rssbench sweep (metadata = simulator): site: 30 N -95 E 2026-06-01 TVD 1000 m" in err
    assert "declination +1.50" in err
    sweep = load_sweep(path, metadata="user")  # the file's site and tool stay where no flag is given
    assert (sweep.describe.metadata, sweep.describe.tool.name, sweep.describe.site.latitude_deg) == (
        "user", "mems-imu", 36.1
    )  # fmt: skip


def test_resuming_with_another_description_is_refused_and_the_folder_left_alone(user_dir, tmp_path, capsys):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(user_dir[0], out)
    path = tmp_path / "user.toml"
    path.write_text(USER)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    for flags, says in (
        (["--metadata", "simulator"], "this sweep: metadata = 'simulator'"),
        (["--tool", "rssbench-strapdown"], "tool: rssbench-strapdown"),
        (["--gravity", "9.81"], "--gravity 9.81"),
    ):
        assert main(["sweep", str(path), "-o", str(out), "--no-progress", *flags]) == 2
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert err.startswith(f"rssbench: error: {out}: holds 1 runs that are not in {path}")
        assert "another description (metadata = 'user', site: --site 36.1,-97.1,2026-12-01,2500" in err
        assert says in err
        assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before  # sweep.json too
    assert main(["sweep", str(path), "-o", str(out), "--no-progress"]) == 0  # the same one resumes
    assert "1 runs: 1 done before, 0 submitted" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("head", "flags", "words"),
    [
        ('metadata = "csv"\n', [], ["{path}: metadata = 'csv'", "expected one of ['simulator', 'user']"]),
        ('site = "36.1"\n', [], ["{path}: site: '36.1'", "expected LAT,LON[,DATE[,TVD_M]]"]),
        ('site = "36.1,-97.1,yesterday"\n', [], ["{path}: site date: 'yesterday'", "ISO date"]),
        ("site = 36.1\n", [], ["{path}: site = 36.1", "or a table [site]"]),
        ('tool = "turned.toml"\n', [], ["{path}: tool", "accelerometer.angle_deg = 30", "expected 0"]),
        ('tool = "nope"\n', [], ["{path}: tool = 'nope'", "mems-imu"]),
        ('metadata = "user"\n', ["--gravity", "9.6"], ["--gravity: 9.6", "expected 9.7 to 9.9 m/s^2"]),
        ("", ["--tool", "nope"], ["--tool 'nope'", "built-in"]),
        ("", ["--site", "36,500"], ["--site longitude: '500'", "-180 to 360 deg"]),
    ],
)
def test_bad_site_tool_or_metadata_is_one_line_exit_2(tmp_path, capsys, head, flags, words):
    (tmp_path / "turned.toml").write_text("[accelerometer]\nradius_m = 0.02\nangle_deg = 30.0\n")
    path = tmp_path / "bad.toml"
    path.write_text(head + BODY)
    assert main(["sweep", str(path), "-o", str(tmp_path / "out"), "--no-progress", *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rssbench: error: "), err
    for word in words:
        assert word.format(path=path) in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("over", "words"),
    [
        ({"site": {"latitude_deg": 36.0, "depth": 3.0}}, ["s.toml: site.depth: unknown key", "tvd_m"]),
        ({"site": {"longitude_deg": 10.0}}, ["s.toml: site.longitude_deg without site.latitude_deg"]),
        ({"site": {"total_field_nT": 80000.0}}, ["site.total_field_nT = 80000.0 is out of range", "70000"]),
        ({"metadata": "user", "vary": {"site.g_mps2": [9.8]}}, ["vary.'site.g_mps2'", "normal gravity"]),
        ({"site": "30,-95", "vary": {"site.date": ["2020-01-01"]}}, ["vary.'site.date'", "the site given"]),
        (
            {"tool": "example-rotated-board", "vary": {"sensor.radial_offset_m": [0.0]}},
            ["vary.'sensor.radial_offset_m'", "accelerometer.radius_m"],
        ),
    ],
)
def test_description_errors_name_file_key_value(over, words):
    _assert_one_line_error(over, words)


def test_a_damaged_part_is_reported_set_aside_and_its_run_redone(small_file, local_dir, tmp_path, capsys):
    """One part truncated to half, another emptied (a full disk, a copy cut short): before, both
    ``sweep-report`` and a resumed ``sweep`` stopped with an ArrowInvalid traceback. Now the
    report leaves them out with a line each, and the sweep moves them to results/damaged/ and
    runs their two runs again: the table is the undamaged sweep's."""
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(local_dir, out)
    parts = sorted((out / "results").glob("run-*.parquet"))
    half, empty = parts[0], parts[1]
    half.write_bytes(half.read_bytes()[: half.stat().st_size // 2])
    empty.write_bytes(b"")
    capsys.readouterr()
    assert main(["sweep-report", str(out)]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count(": damaged (") == 2
    assert str(half) in err and str(empty) in err
    assert main(["sweep", str(small_file), "-o", str(out), "--workers", "1", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "4 runs: 2 done before, 2 submitted" in captured.out
    assert sorted(p.name for p in (out / "results" / "damaged").iterdir()) == sorted([half.name, empty.name])
    _same(_sorted(read_results(out)), _sorted(read_results(local_dir)))


def test_a_second_sweep_on_a_busy_folder_is_refused_and_a_killed_ones_lock_is_gone(tmp_path, capsys):
    """Two sweeps into one folder redid each other's runs. Now the second stops with one line
    naming the first's pid; after the first is killed (-9: it never unlocks) the folder is free
    again, as the kernel drops a dead process's flock."""
    from rssbench.sweep.execute import folder_lock

    path, out, proc = _long_sweep(tmp_path)
    try:
        _wait_for_runs(proc, out / "results", 1)
        capsys.readouterr()
        assert main(["sweep", str(path), "-o", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and f"another rssbench sweep (pid {proc.pid})" in err.splitlines()[-1]
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=HANG_S)
    with folder_lock(out):  # free: no stale lock after a kill -9
        pass
