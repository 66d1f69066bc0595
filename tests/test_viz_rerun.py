"""Rerun recordings read back: entity paths, row counts and the values against the arrays logged.

Every recording here is a real ``.rrd`` written by rerun-sdk and read back with
``rerun.chunk.RrdReader``; ``rerun rrd verify`` checks the files. Rerun's config and analytics
folders live in a temporary folder (XDG variables), never in $HOME.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import threading
import types
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from rssbench.cli import main
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.sim.mujoco_sim import BhaSimulator, concatenate
from rssbench.sim.scenario import load_scenario, with_overrides
from rssbench.sim.stream import SensorFrame
from rssbench.sim.streamio import read_stream
from rssbench.viz import rerun_cli
from rssbench.viz.rerun_bha import AXIS_ARROW_M, TOOLFACE_ARROW_M, xyzw
from rssbench.viz.rerun_cli import add_rerun_args, open_recording, private_config_env, rerun_binary
from rssbench.viz.rerun_live import LiveView, status_counters
from rssbench.viz.rerun_session import RerunSession
from rssbench.viz.style import rgb

SCENARIO = "rotating-150rpm-steering"  # strapdown: the sensor frame is the collar frame


@pytest.fixture(scope="module")
def rerun_env(tmp_path_factory) -> dict[str, str]:
    """Rerun's config and data folders in a temporary folder, analytics off there."""
    env = private_config_env(tmp_path_factory.mktemp("rerun-config"))
    return env


@pytest.fixture(autouse=True)
def _private_rerun_config(rerun_env, monkeypatch) -> None:
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        monkeypatch.setenv(var, rerun_env[var])


@pytest.fixture(scope="module")
def run():
    """3 s of a MuJoCo scenario and two filters on it (raw and rss-ukf)."""
    s = with_overrides(load_scenario(SCENARIO), duration_s=3.0, seed=7)
    sim = BhaSimulator(s)
    stream = sim.simulate()
    cfg = FilterConfig.from_stream(stream)
    results = {name: make_filter(name, cfg).run(stream) for name in ("raw", "rss-ukf")}
    return s, sim.model, stream, results


def flags(**kw) -> argparse.Namespace:
    base = {"save": None, "spawn": False, "serve": False, "connect": False, "stdout": False, "url": None}
    return argparse.Namespace(**{**base, **kw})


def read_rrd(path: Path) -> dict[str, list[pa.RecordBatch]]:
    """Every chunk of the recording, by entity path."""
    out: dict[str, list[pa.RecordBatch]] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def temporal(chunks: dict, entity: str, component: str) -> tuple[np.ndarray, np.ndarray]:
    """(time in s, values) of one component on the ``time`` timeline, sorted by time."""
    times, values = [], []
    for rb in chunks[entity]:
        if "time" not in rb.schema.names or component not in rb.schema.names:
            continue
        t = rb.column("time").cast(pa.int64()).to_numpy()  # durations in ns
        col = rb.column(component).to_pylist()
        times.append(t * 1e-9)
        values.extend(col)
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    v = np.array([values[i] for i in order], dtype=np.float64)
    return t[order], v[:, 0] if v.ndim == 3 and v.shape[1] == 1 else v  # one instance per row: (N, 3)


def static(chunks: dict, entity: str, component: str):
    """The value of a static component (the last one logged)."""
    found = [rb.column(component).to_pylist()[-1] for rb in chunks[entity] if component in rb.schema.names]
    return found[-1]


def verify(path: Path, env: dict[str, str]) -> None:
    result = subprocess.run(
        [str(rerun_binary()), "rrd", "verify", str(path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr


# -- offline runs ---------------------------------------------------------------------------------------


def test_offline_run_paths_rows_and_values(run, tmp_path, rerun_env):
    s, model, stream, results = run
    path = tmp_path / "run.rrd"
    session = RerunSession(open_recording(flags(save=str(path))))
    session.log_run(s.name, stream, results, model)
    session.close()
    verify(path, rerun_env)
    chunks = read_rrd(path)
    root = f"/{s.name}"
    n = len(stream)

    expected = [f"{root}/accel/{ax}/{src}" for ax in "xyz" for src in ("raw", "rss-ukf")]
    for angle in ("inclination", "azimuth", "toolface"):
        expected += [f"{root}/attitude/{angle}/{src}" for src in ("truth", "raw", "rss-ukf", "rss-ukf/sigma")]
    expected += [f"{root}/drilling/rpm/measured", f"{root}/drilling/rpm/truth", f"{root}/drilling/wob_kN"]
    expected += [f"{root}/drilling/wall_force_kN"] + [
        f"{root}/drilling/rib_extension_mm/rib{i}" for i in range(3)
    ]
    expected += [f"{root}/world/tool_axis/{src}" for src in ("truth", "raw", "rss-ukf")]
    expected += [f"{root}/world/toolface/{src}" for src in ("truth", "raw", "rss-ukf")]
    expected += [f"{root}/world/bha/{b}" for b in ("hole", "collar", "rib0", "rib1", "rib2")]
    expected += [f"{root}/world/gravity", f"{root}/accel/x/raw"]
    missing = sorted(set(expected) - set(chunks))
    assert not missing, missing
    assert f"{root}/accel/x/raw" in chunks  # the raw accelerometer once: the raw survey adds no copy

    # Filtered inclination, toolface, sigma band, raw accelerometer, a rib and the time stamps.
    att = results["rss-ukf"]
    t, inc = temporal(chunks, f"{root}/attitude/inclination/rss-ukf", "Scalars:scalars")
    assert inc.shape == (n, 1)
    np.testing.assert_allclose(t, stream.t_s, rtol=0, atol=1e-9)  # the timeline keeps nanoseconds
    np.testing.assert_array_equal(inc[:, 0], np.rad2deg(att.inc_rad))
    _, tf = temporal(chunks, f"{root}/attitude/toolface/rss-ukf", "Scalars:scalars")
    np.testing.assert_array_equal(tf[:, 0], np.mod(np.rad2deg(att.tf_rad), 360.0))
    _, band = temporal(chunks, f"{root}/attitude/inclination/rss-ukf/sigma", "Scalars:scalars")
    sig = np.rad2deg(att.inc_sigma_rad)
    np.testing.assert_array_equal(
        band, np.column_stack([np.rad2deg(att.inc_rad) - sig, np.rad2deg(att.inc_rad) + sig])
    )
    _, ax = temporal(chunks, f"{root}/accel/x/raw", "Scalars:scalars")
    np.testing.assert_array_equal(ax[:, 0], stream.accel_mps2[:, 0])
    _, fz = temporal(chunks, f"{root}/accel/z/rss-ukf", "Scalars:scalars")
    np.testing.assert_array_equal(fz[:, 0], att.accel_filt_mps2[:, 2])
    _, rib1 = temporal(chunks, f"{root}/drilling/rib_extension_mm/rib1", "Scalars:scalars")
    np.testing.assert_array_equal(rib1[:, 0], stream.truth.extra["true_rib1_ext_mm"])
    assert np.ptp(rib1) > 1.0  # the ribs do move in this scenario: the view shows it

    # Colours and names are the figures' (style.py).
    assert static(chunks, f"{root}/attitude/inclination/rss-ukf", "SeriesLines:names") == ["rss-ukf"]
    color = static(chunks, f"{root}/attitude/inclination/rss-ukf", "SeriesLines:colors")[0]
    assert color == int.from_bytes(bytes((*rgb("rss-ukf"), 255)), "big")


def test_offline_3d_geometry_and_poses(run, tmp_path):
    s, model, stream, results = run
    path = tmp_path / "run3d.rrd"
    session = RerunSession(open_recording(flags(save=str(path))))
    session.log_run(s.name, stream, results, model)
    session.close()
    chunks = read_rrd(path)
    world = f"/{s.name}/world"

    # Shapes are the model's geoms: the 16 wall planes, the collar capsule, the rib boxes.
    walls = [p for p in chunks if p.startswith(f"{world}/bha/hole/wall")]
    assert len(walls) == 16
    g = model.geom("collar").id
    assert static(chunks, f"{world}/bha/collar/collar", "Capsules3D:radii") == [
        pytest.approx(model.geom_size[g, 0])
    ]
    assert static(chunks, f"{world}/bha/collar/collar", "Capsules3D:lengths") == [
        pytest.approx(2 * model.geom_size[g, 1])
    ]
    r = model.geom("rib2").id
    np.testing.assert_allclose(
        static(chunks, f"{world}/bha/rib2/rib2", "Boxes3D:half_sizes")[0], model.geom_size[r]
    )

    # The collar's pose over time: for a strapdown sensor it is the hole's attitude (the truth's
    # true_hole_*) turned by the tool's toolface; the tool's own attitude is the hole's sagged by
    # sensor.sag_deg x sin(inc) toward the low side (issue 17), which the drawing leaves out.
    _, q = temporal(chunks, f"{world}/bha/collar", "Transform3D:quaternion")
    assert q.shape == (len(stream), 4)
    got = Rotation.from_quat(q)  # scipy's default order is Rerun's xyzw
    ex = stream.truth.extra
    hole = Rotation.from_euler(
        "ZY", np.deg2rad(np.column_stack([ex["true_hole_azi_deg"], ex["true_hole_inc_deg"]]))
    )
    drawn = hole * Rotation.from_euler("z", stream.truth.tf_rad[:, None])
    assert np.max((got.inv() * drawn).magnitude()) < 1e-5  # float32
    true = Rotation.from_quat(stream.truth.q_nb, scalar_first=True)
    sag = np.deg2rad(s.sensor.sag_deg * np.sin(np.deg2rad(s.hole.inc_deg)))
    assert np.max((got.inv() * true).magnitude()) == pytest.approx(sag, rel=0.05)
    # A rib slides out along its own x axis by the rib extension of the truth.
    _, p_rib = temporal(chunks, f"{world}/bha/rib0", "Transform3D:translation")
    _, p_col = temporal(chunks, f"{world}/bha/collar", "Transform3D:translation")
    radial = np.linalg.norm(got.inv().apply(p_rib - p_col)[:, :2], axis=1)
    ext = stream.truth.extra["true_rib0_ext_mm"] * 1e-3
    np.testing.assert_allclose(radial - radial.min(), ext - ext.min(), atol=1e-6)  # float32 in Rerun

    # Arrows: the tool axis and the toolface marker of the truth and of a filter.
    _, axis = temporal(chunks, f"{world}/tool_axis/truth", "Arrows3D:vectors")
    np.testing.assert_allclose(axis, true.apply([0.0, 0.0, AXIS_ARROW_M]), atol=1e-6)
    _, marker = temporal(chunks, f"{world}/toolface/rss-ukf", "Arrows3D:vectors")
    est = Rotation.from_quat(results["rss-ukf"].q_nb, scalar_first=True)
    np.testing.assert_allclose(marker, est.apply([TOOLFACE_ARROW_M, 0.0, 0.0]), atol=1e-6)


def test_xyzw_matches_scipy():
    q = Rotation.from_euler("ZYZ", [[0.3, 0.5, 2.0], [-1.0, 1.2, 0.1]]).as_quat(scalar_first=True)
    np.testing.assert_allclose(xyzw(q), Rotation.from_quat(q, scalar_first=True).as_quat(), atol=1e-15)


def test_cli_sim_and_compare_save(tmp_path, rerun_env):
    rrd = tmp_path / "sim.rrd"
    assert (
        main(["sim", "stick-slip", "--duration", "2", "-o", str(tmp_path / "sim"), "--save", str(rrd)]) == 0
    )
    stream = read_stream(tmp_path / "sim" / "stream.parquet")
    chunks = read_rrd(rrd)
    _, rpm = temporal(chunks, "/stick-slip/drilling/rpm/measured", "Scalars:scalars")
    np.testing.assert_array_equal(rpm[:, 0], stream.rpm)
    assert "/stick-slip/world/bha/collar" in chunks
    verify(rrd, rerun_env)

    rrd = tmp_path / "cmp.rrd"
    out = tmp_path / "cmp"
    args = ["compare", SCENARIO, "-f", "raw", "-f", "rss-ukf", "--duration", "2", "--seed", "3"]
    assert main([*args, "-o", str(out), "--save", str(rrd)]) == 0
    s = with_overrides(load_scenario(SCENARIO), duration_s=2.0, seed=3)
    again = BhaSimulator(s).simulate()
    att = make_filter("rss-ukf", FilterConfig.from_stream(again)).run(again)
    _, inc = temporal(read_rrd(rrd), f"/{SCENARIO}/attitude/inclination/rss-ukf", "Scalars:scalars")
    np.testing.assert_array_equal(inc[:, 0], np.rad2deg(att.inc_rad))


def test_cli_bad_save_path(tmp_path, capsys):
    code = main(
        ["sim", "stick-slip", "--duration", "1", "-o", str(tmp_path), "--save", str(tmp_path / "x.txt")]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "--save" in err[0] and ".rrd" in err[0]


def test_no_flag_no_rerun(tmp_path):
    """Without a viewer flag the commands never import Rerun."""
    code = (
        "import sys; from rssbench.cli import main; "
        f"main(['sim', 'stick-slip', '--duration', '0.5', '-o', {str(tmp_path)!r}]); "
        "print('rerun' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "False"


def test_flags_are_rerun_script_add_args():
    """Ours are rerun's own flags (same options, destinations, defaults, actions) plus --spawn."""

    def table(parser):
        return {
            tuple(a.option_strings): (a.dest, a.default, type(a).__name__)
            for a in parser._actions
            if a.option_strings and a.dest != "help"
        }

    theirs, ours = argparse.ArgumentParser(), argparse.ArgumentParser()
    rr.script_add_args(theirs)
    add_rerun_args(ours)
    mine = table(ours)
    assert mine.pop(("--spawn",)) == ("spawn", False, "_StoreTrueAction")
    assert mine == table(theirs)


def _listening_ports_tcp4() -> dict[int, str]:
    """Listening IPv4 TCP sockets of this machine: port -> local address (from /proc/net/tcp)."""
    out = {}
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        if state == "0A":
            host, port = local.split(":")
            ip = ".".join(str(int(host[i : i + 2], 16)) for i in (6, 4, 2, 0))
            out[int(port, 16)] = ip
    return out


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_serve_binds_127_0_0_1_only(run, monkeypatch, tmp_path):
    s, model, stream, results = run
    grpc_port, web_port = rerun_cli.free_port(), rerun_cli.free_port()
    monkeypatch.setenv("RSSBENCH_RERUN_GRPC_PORT", str(grpc_port))
    monkeypatch.setenv("RSSBENCH_RERUN_WEB_PORT", str(web_port))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))  # the user's cache folder
    viewer = open_recording(flags(serve=True))
    try:
        # the served viewer's own config (not the user's): Rerun's analytics off there
        environ = Path(f"/proc/{viewer.served.pid}/environ").read_text().split("\0")
        env = dict(kv.split("=", 1) for kv in environ if "=" in kv)
        assert env["XDG_CONFIG_HOME"].startswith(str(tmp_path / "cache"))
        config = subprocess.run(
            [str(rerun_binary()), "analytics", "config"], env=env, capture_output=True, text=True, timeout=60
        )
        assert json.loads(config.stdout)["analytics_enabled"] is False
        listening = _listening_ports_tcp4()
        assert listening.get(grpc_port) == "127.0.0.1"
        assert listening.get(web_port) == "127.0.0.1"
        session = RerunSession(viewer)
        session.log_run(s.name, stream, results, model)
        assert viewer.url == f"http://127.0.0.1:{web_port}/?url=rerun+http://127.0.0.1:{grpc_port}/proxy"
    finally:
        viewer.close(wait=False)
    assert viewer.served.poll() is not None  # stopped by its own PID


# -- the live view --------------------------------------------------------------------------------------


@dataclasses.dataclass
class Counters:
    frames: int = 0
    losses: int = 0
    checksum_errors: int = 0
    stale: int = 0
    label: str = "not a number"


def test_status_counters_accepts_dict_dataclass_and_object():
    assert status_counters({"frames": 3, "losses": 1, "name": "x"}) == {"frames": 3.0, "losses": 1.0}
    assert status_counters(Counters(5, 2, 1, 0)) == {
        "frames": 5.0,
        "losses": 2.0,
        "checksum_errors": 1.0,
        "stale": 0.0,
    }
    assert status_counters(types.SimpleNamespace(stale=4, ok=True)) == {"stale": 4.0}
    assert status_counters(None) == {}


def test_live_view_logs_every_due_frame(run, tmp_path, rerun_env):
    """A real filter stepped frame by frame; every frame due (rate far above the frame rate)."""
    _, model, stream, _ = run
    filt = make_filter("rss-ukf", FilterConfig.from_stream(stream))
    path = tmp_path / "live.rrd"
    status = Counters()
    estimates = []
    with LiveView(open_recording(flags(save=str(path))), rate_hz=1e9, model=model) as view:
        for frame in stream.frames():
            e = filt.step(frame)
            status.frames += 1
            status.losses = status.frames // 50
            estimates.append((e.inc_rad, e.tf_rad, e.inc_sigma_rad, e.accel_filt_mps2.copy(), e.quality))
            view.push(frame, e, status)
    n = len(stream)
    assert view.pushed == n and view.queued + view.dropped == n
    verify(path, rerun_env)
    chunks = read_rrd(path)
    t, inc = temporal(chunks, "/live/attitude/inclination/estimate", "Scalars:scalars")
    assert inc.shape[0] == view.queued == view.logged
    kept = np.searchsorted(stream.t_s, t - 0.5 * stream.dt_s)  # which frames were logged
    inc_true = np.rad2deg([estimates[i][0] for i in kept])
    np.testing.assert_array_equal(inc[:, 0], inc_true)
    _, band = temporal(chunks, "/live/attitude/inclination/estimate/sigma", "Scalars:scalars")
    sig = np.rad2deg([estimates[i][2] for i in kept])
    np.testing.assert_array_equal(band, np.column_stack([inc_true - sig, inc_true + sig]))
    _, fx = temporal(chunks, "/live/accel/x/filtered", "Scalars:scalars")
    np.testing.assert_array_equal(fx[:, 0], [estimates[i][3][0] for i in kept])
    _, ax = temporal(chunks, "/live/accel/x/raw", "Scalars:scalars")
    np.testing.assert_array_equal(ax[:, 0], stream.accel_mps2[kept, 0])
    _, frames = temporal(chunks, "/live/hil/totals/frames", "Scalars:scalars")
    np.testing.assert_array_equal(frames[:, 0], kept + 1)
    _, losses = temporal(chunks, "/live/hil/counters/losses", "Scalars:scalars")
    np.testing.assert_array_equal(losses[:, 0], (kept + 1) // 50)
    _, quality = temporal(chunks, "/live/hil/quality", "Scalars:scalars")
    np.testing.assert_array_equal(quality[:, 0], [estimates[i][4] for i in kept])
    assert "/live/hil/frame_rate_hz" in chunks and "/live/world/tool/rib1/rib1" in chunks
    _, q = temporal(chunks, "/live/world/tool", "Transform3D:quaternion")
    assert q.shape == (view.logged, 4)


class _HeldLiveView(LiveView):
    """A live view whose logging thread is held (a stalled viewer) until ``release`` is set."""

    def __init__(self, *a, **kw) -> None:
        self.release = threading.Event()
        super().__init__(*a, **kw)

    def _send(self, batch) -> None:
        self.release.wait(30)
        super()._send(batch)


def test_live_view_push_never_blocks_on_a_stalled_logger(tmp_path):
    frame = SensorFrame(0.0, np.array([0.0, 0.0, 9.8]), np.array([2e4, 0.0, 4e4]), None, 60.0)
    est = make_filter("raw", FilterConfig()).step(frame)
    view = _HeldLiveView(open_recording(flags(save=str(tmp_path / "held.rrd"))), rate_hz=1e9, queue_size=8)
    try:
        for k in range(2000):
            view.push(dataclasses.replace(frame, t_s=k * 0.01), est, {"frames": k})
        # The thread holds at most one batch; the queue at most 8: the rest were dropped, not waited for.
        assert view.pushed == 2000
        assert view.dropped > 0 and view.dropped == 2000 - view.queued
        assert view._queue.qsize() <= 8
    finally:
        view.release.set()
        view.close()
    assert view.logged == view.queued


def test_live_view_decimates(tmp_path):
    frame = SensorFrame(0.0, np.array([0.0, 0.0, 9.8]), None, None, None)
    est = make_filter("raw", FilterConfig()).step(frame)
    view = LiveView(open_recording(flags(save=str(tmp_path / "dec.rrd"))), rate_hz=1e-3)
    for k in range(500):
        view.push(dataclasses.replace(frame, t_s=k * 0.01), est)
    view.close()
    assert view.pushed == 500 and view.queued == 1  # one slot in 1000 s: only the first frame
    t, _ = temporal(read_rrd(tmp_path / "dec.rrd"), "/live/accel/z/raw", "Scalars:scalars")
    np.testing.assert_array_equal(t, [0.0])


def test_live_view_from_args_without_flags_is_none():
    assert LiveView.from_args(flags()) is None


def test_live_view_chunks_of_the_emulated_tool(tmp_path, rerun_env):
    """``push_chunk`` as the emulator calls it: every sample logged, the simulated BHA posed by its
    truth and continuous across chunks (a roll-stabilised tool: the collar angle is integrated)."""
    s = with_overrides(load_scenario("paper"), duration_s=3.0, seed=2)
    sim = BhaSimulator(s)
    status = Counters()
    path = tmp_path / "emulate.rrd"
    parts = []
    with LiveView(open_recording(flags(save=str(path))), model=sim.model, root="tool") as view:
        for chunk in sim.chunks(chunk_s=0.05):
            status.frames += len(chunk)
            parts.append(chunk)
            view.push_chunk(chunk, status)
            view.flush()  # each chunk logged on its own: continuity across the thread's batches
    stream = concatenate(parts)
    assert view.samples == view.logged_samples == len(stream) and view.dropped == 0
    verify(path, rerun_env)
    chunks = read_rrd(path)
    t, az = temporal(chunks, "/tool/accel/z/raw", "Scalars:scalars")
    np.testing.assert_allclose(t, stream.t_s, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(az[:, 0], stream.accel_mps2[:, 2])
    _, inc = temporal(chunks, "/tool/attitude/inclination/truth", "Scalars:scalars")
    np.testing.assert_array_equal(inc[:, 0], np.rad2deg(stream.truth.inc_rad))
    _, rib = temporal(chunks, "/tool/drilling/rib_extension_mm/rib2", "Scalars:scalars")
    np.testing.assert_array_equal(rib[:, 0], stream.truth.extra["true_rib2_ext_mm"])
    _, frames = temporal(chunks, "/tool/hil/totals/frames", "Scalars:scalars")
    assert frames[-1, 0] == len(stream)
    # The collar turns about the hole axis by the integral of its speed, with no jump between chunks.
    hole = Rotation.from_quat(static(chunks, "/tool/world/bha/hole", "Transform3D:quaternion"))
    _, q = temporal(chunks, "/tool/world/bha/collar", "Transform3D:quaternion")
    spin = np.unwrap((hole.inv() * Rotation.from_quat(q)).as_euler("ZYX")[:, 0])
    w = stream.truth.extra["true_rpm"] * 2 * np.pi / 60.0
    np.testing.assert_allclose(np.diff(spin), 0.5 * (w[1:] + w[:-1]) * np.diff(stream.t_s), atol=2e-3)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the server was stopped, not closed
def test_cli_connect_logs_to_a_running_server(tmp_path, rerun_env):
    """``--connect --url``: the recording reaches a gRPC server (Rerun's own, saving what it receives)."""
    port = rerun_cli.free_port()
    received = tmp_path / "received.rrd"
    cmd = [
        str(rerun_binary()),
        "--serve-grpc",
        "--bind",
        "127.0.0.1",
        "--port",
        str(port),
        "--save",
        str(received),
    ]
    server = subprocess.Popen(cmd, env=rerun_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        from hilkit import wait_for

        assert wait_for(lambda: rerun_cli.port_open(port)), "the Rerun server never listened"
        out = tmp_path / "sim"
        args = [
            "sim",
            "stick-slip",
            "--duration",
            "1",
            "-o",
            str(out),
            "--connect",
            "--url",
            rerun_cli.grpc_url(port),
        ]
        assert main(args) == 0
    finally:
        rerun_cli.stop_process(server)
    stream = read_stream(out / "stream.parquet")
    _, rpm = temporal(read_rrd(received), "/stick-slip/drilling/rpm/measured", "Scalars:scalars")
    np.testing.assert_array_equal(rpm[:, 0], stream.rpm)


def test_hil_emulate_and_run_take_the_viewer_flags(tmp_path, rerun_env, monkeypatch):
    """``hil emulate --save`` and ``hil run --save`` through the command line, on a virtual bus in
    this process (the emulator on a thread). The emulator's recording holds every sample it sent:
    its raw accelerometer equals the traffic log decoded by cantools, to the DBC's 0.005 m/s^2
    step. The runner's holds its estimates: every logged inclination equals the one it wrote with
    ``-o`` at the same time (the view is decimated, never different)."""
    import signal

    import cantools
    import pyarrow.csv as pacsv
    from can.interfaces import virtual
    from hilkit import wait_for

    from rssbench.hil.dbc import builtin_dbc_path
    from rssbench.hil.logs import read_log

    monkeypatch.setattr(signal, "signal", lambda *a: None)  # both commands run off the main thread here
    chan = f"viewer-flags-{rerun_cli.free_port()}"
    emu_rrd, run_rrd, emu_log, out = (tmp_path / n for n in ("emu.rrd", "run.rrd", "emu.blf", "att.csv"))
    run_argv = ["hil", "run", "--interface", "virtual", "--channel", chan, "--duration", "8", "-f", "raw",
                "--save", str(run_rrd), "--log", str(tmp_path / "run.blf"), "-o", str(out)]  # fmt: skip
    rc: dict[str, int] = {}
    runner = threading.Thread(target=lambda: rc.setdefault("run", main(run_argv)), daemon=True)
    runner.start()
    # the runner has opened its bus (frames queue there from now on), however long its start takes
    assert wait_for(lambda: bool(virtual.channels.get(chan)) or not runner.is_alive())
    assert runner.is_alive(), rc
    emu_argv = ["hil", "emulate", "rotating-150rpm-steering", "--interface", "virtual", "--channel", chan,
                "--duration", "3", "--save", str(emu_rrd), "--log", str(emu_log)]  # fmt: skip
    assert main(emu_argv) == 0
    runner.join(60)
    assert rc.get("run") == 0
    for path in (emu_rrd, run_rrd):
        verify(path, rerun_env)
    # The emulator: raw accelerometer z of every sample vs the log, decoded independently.
    db = cantools.database.load_file(str(builtin_dbc_path()))
    sent = [m for m in read_log(emu_log) if m.arbitration_id == 0x100]
    az_bus = np.array([db.decode_message(0x100, bytes(m.data))["AccelZ"] for m in sent])
    _, az = temporal(read_rrd(emu_rrd), "/tool/accel/z/raw", "Scalars:scalars")
    assert az.shape[0] == az_bus.size > 250
    np.testing.assert_allclose(az[:, 0], az_bus, atol=0.0025 + 1e-9)
    # The runner: every logged inclination is one of its own estimates, at its time.
    chunks = read_rrd(run_rrd)
    t, inc = temporal(chunks, "/live/attitude/inclination/estimate", "Scalars:scalars")
    table = pacsv.read_csv(out)
    t_out, inc_out = table.column("t_s").to_numpy(), table.column("inc_deg").to_numpy()
    assert 5 < t.size < t_out.size  # decimated to 25 Hz
    idx = np.searchsorted(t_out, t - 1e-9)
    np.testing.assert_allclose(t_out[idx], t, atol=1e-6)
    np.testing.assert_allclose(inc[:, 0], inc_out[idx], atol=1e-6)


def test_sigterm_stops_a_served_viewer(tmp_path, rerun_env):
    """``kill -TERM`` of ``rssbench paper --serve`` while it serves: before, the command died and
    left the Rerun server listening; now SIGTERM takes Ctrl-C's path, which stops the viewer it
    started (its ports close) and exits."""
    import os
    import signal
    import subprocess
    import sys
    import time

    grpc_port, web_port = rerun_cli.free_port(), rerun_cli.free_port()
    env = {**os.environ, **rerun_env, "RSSBENCH_RERUN_GRPC_PORT": str(grpc_port),
           "RSSBENCH_RERUN_WEB_PORT": str(web_port), "PYTHONUNBUFFERED": "1"}  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "rssbench", "paper", "-o", str(tmp_path / "out"), "--serve"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        for line in proc.stderr:  # a wait on what the command says, bounded by the test's timeout
            if "serving the web viewer" in line:
                break
        assert rerun_cli.port_open(web_port) and rerun_cli.port_open(grpc_port)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.monotonic() + 30.0
    while (rerun_cli.port_open(web_port) or rerun_cli.port_open(grpc_port)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not rerun_cli.port_open(web_port) and not rerun_cli.port_open(grpc_port)


def test_an_interrupt_anywhere_in_close_still_stops_the_served_viewer(tmp_path, rerun_env):
    """A Ctrl-C (or SIGTERM) that lands before the wait for it begins, here in the flush: the
    server ``--serve`` started runs in a session of its own and must not outlive the command."""
    import time

    grpc_port, web_port = rerun_cli.free_port(), rerun_cli.free_port()
    served = rerun_cli.start_viewer(web_port=web_port, grpc_port=grpc_port, env=rerun_env)
    rec = rr.RecordingStream("rssbench-test-close", recording_id="close")
    rec.set_sinks(rr.GrpcSink(rerun_cli.grpc_url(grpc_port)))

    def interrupted() -> None:
        raise KeyboardInterrupt

    rec.flush = interrupted  # the interrupt, where the old code had no clean-up around it
    viewer = rerun_cli.Viewer(rec, served=served, url="x", wait_on_close=True)
    try:
        with pytest.raises(KeyboardInterrupt):
            viewer.close()
        assert served.poll() is not None  # stopped, by its own PID
    finally:
        rerun_cli.stop_process(served)
    deadline = time.monotonic() + 30.0
    while (rerun_cli.port_open(web_port) or rerun_cli.port_open(grpc_port)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not rerun_cli.port_open(web_port) and not rerun_cli.port_open(grpc_port)


def test_the_angles_shown_lie_in_one_turn():
    """The view's degrees: azimuth and toolface in ``[0, 360)`` (a hair below 0 shows 0, not the
    360 ``np.mod`` gives), the inclination as it is."""
    from rssbench.viz.rerun_log import degrees

    x = np.array([-1e-17, np.pi, -np.pi / 2])
    assert np.mod(np.rad2deg(-1e-17), 360.0) == 360.0  # what it showed before
    for key in ("azi", "tf"):
        np.testing.assert_array_equal(degrees(key, x), [0.0, 180.0, 270.0])
    np.testing.assert_array_equal(degrees("inc", x), np.rad2deg(x))
