"""The well's views: the 3D paths and dogleg severity in Rerun, and the report's trajectory figure.

A hand-made stream drills one circular arc (a constant build from 10 deg at 3 deg/30 m over 300 m,
azimuth 84 deg), whose positions are known in closed form in the build plane:

    H = R (cos I0 - cos I),  TVD = R (sin I - sin I0),  N = H cos A,  E = H sin A,  R = 30 m / 3 deg

Minimum curvature reproduces a circle exactly at any station spacing, so the logged paths must
match both :func:`survey_positions` and the closed form. A short closed-loop run
(``controller-step``, 30 s: 5 m of hole) checks the hooks: the recording of a run with filters,
``rssbench demo`` and ``rssbench compare``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pyarrow as pa
import pytest
import rerun.blueprint as rrb
from test_figures import problems
from test_viz_rerun import flags, read_rrd, static, verify

from rssbench.filter.interface.base import AttitudeStream, FilterConfig
from rssbench.filter.metrics.surveys import survey_positions
from rssbench.filter.registry import make_filter
from rssbench.sim.scenario import load_scenario
from rssbench.sim.stream import Quality, SensorStream, Truth
from rssbench.viz.figures import fig_trajectory, well_paths
from rssbench.viz.rerun_cli import open_recording, private_config_env
from rssbench.viz.rerun_session import RerunSession
from rssbench.viz.rerun_well import MD_TIMELINE, dashes, log_well, well_tab

MD0, LENGTH = 1000.0, 300.0
I0_DEG, BUILD_DEG_PER_30M, AZI_DEG = 10.0, 3.0, 84.0
DECLINATION_DEG = 5.0
BIAS_DEG = 0.3


@pytest.fixture(autouse=True)
def _private_rerun_config(tmp_path_factory, monkeypatch) -> None:
    env = private_config_env(tmp_path_factory.mktemp("rerun-config"))
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        monkeypatch.setenv(var, env[var])


def arc_stream(length_m: float = LENGTH, n: int = 3001) -> SensorStream:
    """The arc (``length_m`` of hole; 0: a hole that does not advance)."""
    md = MD0 + np.linspace(0.0, length_m, n)
    inc = np.deg2rad(I0_DEG + BUILD_DEG_PER_30M / 30.0 * (md - MD0))
    azi = np.full(n, np.deg2rad(AZI_DEG))
    truth = Truth(np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), inc, azi, np.zeros(n), {"true_md_m": md})
    meta = {"declination_deg": DECLINATION_DEG}
    return SensorStream(t_s=np.arange(n) * 0.5, accel_mps2=np.zeros((n, 3)), truth=truth, meta=meta)


def attitude(stream: SensorStream, name: str, inc, azi, quality: int = 0, north: str = "true"):
    att = AttitudeStream.allocate(len(stream), {"filter": name, "north": north})
    att.t_s[:], att.inc_rad[:], att.azi_rad[:], att.tf_rad[:] = stream.t_s, inc, azi, 0.0
    att.quality[:] = quality
    return att


def arc_results(stream: SensorStream) -> dict[str, AttitudeStream]:
    """An inclination bias, a magnetic-north filter (the truth once turned by the declination),
    and a filter with no magnetometer."""
    tr = stream.truth
    dec = np.deg2rad(DECLINATION_DEG)
    return {
        "rss-ukf": attitude(stream, "rss-ukf", tr.inc_rad + np.deg2rad(BIAS_DEG), tr.azi_rad),
        "magnetic": attitude(stream, "magnetic", tr.inc_rad, tr.azi_rad - dec, north="magnetic"),
        "no-mag": attitude(stream, "no-mag", tr.inc_rad, 0.0, quality=int(Quality.NO_MAGNETOMETER)),
    }


def closed_form(md_m: np.ndarray) -> np.ndarray:
    """(n, 3) NED positions of the arc at ``md_m``, from the first station (MD0)."""
    r = 30.0 / np.deg2rad(BUILD_DEG_PER_30M)
    i0 = np.deg2rad(I0_DEG)
    inc = i0 + np.deg2rad(BUILD_DEG_PER_30M / 30.0) * (md_m - MD0)
    h = r * (np.cos(i0) - np.cos(inc))
    a = np.deg2rad(AZI_DEG)
    return np.column_stack([h * np.cos(a), h * np.sin(a), r * (np.sin(inc) - np.sin(i0))])


def strip(chunks: dict, entity: str) -> np.ndarray:
    """The points of the one line strip logged (static) at ``entity``."""
    (points,) = static(chunks, entity, "LineStrips3D:strips")
    return np.array(points, dtype=np.float64)


def by_md(chunks: dict, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(md in cm, scalar) of ``entity`` on the ``md_cm`` timeline, and its ``time`` where logged."""
    md, values = [], []
    for rb in chunks[entity]:
        if MD_TIMELINE in rb.schema.names:
            md.append(rb.column(MD_TIMELINE).to_numpy())
            values += [v[0] for v in rb.column("Scalars:scalars").to_pylist()]
    return np.concatenate(md), np.array(values)


def test_log_well_paths_stations_and_dls(tmp_path):
    stream = arc_stream()
    results = arc_results(stream)
    md = stream.truth.extra["true_md_m"]
    plan_md = np.arange(MD0, MD0 + LENGTH + 1.0, 100.0)
    plan = (
        plan_md,
        np.deg2rad(I0_DEG + 0.1 * (plan_md - MD0)),
        np.full(plan_md.size, np.deg2rad(AZI_DEG + 1)),
    )
    path = tmp_path / "well.rrd"
    viewer = open_recording(flags(save=str(path)))
    contents = log_well(viewer.rec, stream, results, planned=plan, root="/arc")
    viewer.close(blueprint=rrb.Blueprint(well_tab([("arc", contents)])))
    verify(path, private_config_env(tmp_path / "cfg"))
    chunks = read_rrd(path)

    truth = survey_positions(stream.truth, md, every_m=30.0, t_s=stream.t_s)
    assert len(truth) == 12  # 1000, 1020, 1050, ..., 1290, 1300
    got = strip(chunks, "/arc/well/truth")
    np.testing.assert_allclose(got, truth.ned_m, rtol=0, atol=1e-4)  # float32 in Rerun
    np.testing.assert_allclose(got, closed_form(truth.md_m), rtol=0, atol=1e-3)
    assert np.abs(closed_form(truth.md_m) - truth.ned_m).max() < 1e-9  # minimum curvature is exact
    np.testing.assert_allclose(
        static(chunks, "/arc/well/truth/stations", "Points3D:positions"), truth.ned_m, atol=1e-4
    )

    # Each filter its own path: the bias moves it, the magnetic one is turned to true north.
    biased = strip(chunks, "/arc/well/filters/rss-ukf")
    expected = survey_positions(results["rss-ukf"], md, every_m=30.0).ned_m
    np.testing.assert_allclose(biased, expected, rtol=0, atol=1e-4)
    assert np.linalg.norm(biased[-1] - got[-1]) > 1.0
    np.testing.assert_allclose(strip(chunks, "/arc/well/filters/magnetic"), truth.ned_m, atol=1e-4)
    assert not [p for p in chunks if "no-mag" in p]
    assert contents.filters == ["rss-ukf", "magnetic"] and "no magnetometer" in contents.skipped["no-mag"]
    assert "no-mag" in static(chunks, "/arc/well/notes", "TextDocument:text")[0]
    colors = {
        static(chunks, f"/arc/well/{p}", "LineStrips3D:colors")[0] for p in ("truth", "filters/rss-ukf")
    }
    assert len(colors) == 2
    radii = [static(chunks, f"/arc/well/{p}", "LineStrips3D:radii")[0] for p in ("truth", "filters/rss-ukf")]
    assert radii[0] < radii[1] < 0  # UI points, the truth thicker

    # The planned path: dashes along its own minimum-curvature path, from the first station.
    planned = static(chunks, "/arc/well/planned", "LineStrips3D:strips")
    assert len(planned) > 10 and np.allclose(planned[0][0], 0.0)

    # Dogleg severity at every station that ends a leg: 3 deg/30 m, on the md and time timelines.
    md_cm, dls = by_md(chunks, "/arc/dls/truth")
    np.testing.assert_array_equal(md_cm, np.round(truth.md_m[1:] * 100).astype(np.int64))
    np.testing.assert_allclose(dls, BUILD_DEG_PER_30M, rtol=1e-9)
    for rb in chunks["/arc/dls/truth"]:
        if "time" in rb.schema.names:
            t = rb.column("time").cast(pa.int64()).to_numpy() * 1e-9
            np.testing.assert_allclose(np.interp(t, stream.t_s, md), truth.md_m[1:], atol=1e-6)
    _, dls_f = by_md(chunks, "/arc/dls/filters/rss-ukf")
    np.testing.assert_allclose(dls_f, BUILD_DEG_PER_30M, rtol=1e-9)  # a constant bias bends nothing
    _, dls_plan = by_md(chunks, "/arc/dls/planned")
    np.testing.assert_allclose(dls_plan, 3.0, rtol=1e-9)
    assert static(chunks, "/arc/dls/filters/rss-ukf", "SeriesLines:names") == ["rss-ukf"]


def test_straight_hole_logs_no_well(tmp_path):
    path = tmp_path / "straight.rrd"
    viewer = open_recording(flags(save=str(path)))
    for length in (0.0, 0.5):  # standing still; less than MIN_ADVANCE_M
        stream = arc_stream(length)
        assert log_well(viewer.rec, stream, arc_results(stream), root="/s") is None
    viewer.close()
    assert not [p for p in read_rrd(path) if p.startswith("/s")]


def test_dashes_cover_half_the_path():
    line = np.column_stack([np.linspace(0.0, 100.0, 7), np.zeros(7), np.zeros(7)])
    parts = dashes(line, n=10)
    assert len(parts) == 10
    assert sum(p[-1, 0] - p[0, 0] for p in parts) == pytest.approx(50.0)
    assert parts[0][0, 0] == 0.0 and parts[-1][-1, 0] == pytest.approx(95.0)


def test_fig_trajectory(saved, tmp_path):
    stream = arc_stream()
    results = arc_results(stream)
    out = fig_trajectory(stream, results, tmp_path / "trajectory.png", "arc")
    assert out == tmp_path / "trajectory.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (fig,) = saved
    assert len(fig.axes) == 2 and not problems(fig)
    side, plan = fig.axes
    ticks = side.yaxis.get_major_formatter()
    assert [ticks(v, 0) for v in (-50.0, -0.0)] == ["50", "0"]  # TVD down: the axis holds -TVD
    truth = well_paths(stream, results).truth
    exact = closed_form(truth.md_m)
    (line,) = [ln for ln in side.get_lines() if ln.get_label() == "truth"]
    h = np.hypot(exact[:, 0], exact[:, 1])  # the section's azimuth is the hole's, 84 deg
    np.testing.assert_allclose(line.get_xdata(), h, atol=1e-6)
    np.testing.assert_allclose(-line.get_ydata(), exact[:, 2], atol=1e-6)
    (line,) = [ln for ln in plan.get_lines() if ln.get_label() == "truth"]
    np.testing.assert_allclose(line.get_xdata(), exact[:, 1], atol=1e-6)
    np.testing.assert_allclose(line.get_ydata(), exact[:, 0], atol=1e-6)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert (
        labels[0] == "truth"
        and labels[1].startswith("rss-ukf: ")
        and labels[2].startswith("magnetic: 0.00 m")
    )
    assert "not drawn: no-mag: no azimuth" in fig.get_suptitle()

    for length in (0.0, 0.5):
        assert fig_trajectory(arc_stream(length), results, tmp_path / "none.png", "straight") is None
    assert not (tmp_path / "none.png").exists() and len(saved) == 1


# -- the hooks, on a short closed-loop run ---------------------------------------------------------------


@pytest.fixture(scope="module")
def steering():
    """30 s of ``controller-step`` (rss-ukf in the loop: 5 m of hole) and two filters on it."""
    from rssbench.hil.closed_loop import simulate

    s = dataclasses.replace(load_scenario("controller-step"), duration_s=30.0)
    stream = simulate(s)
    cfg = FilterConfig.from_stream(stream)
    return s, stream, {name: make_filter(name, cfg).run(stream) for name in ("raw", "rss-ukf")}


def test_recording_of_a_run_has_its_well(steering, tmp_path):
    s, stream, results = steering
    path = tmp_path / "run.rrd"
    session = RerunSession(open_recording(flags(save=str(path))))
    session.log_run(s.name, stream, results, None)
    session.close()
    chunks = read_rrd(path)
    root = f"/{s.name}"
    md = stream.truth.extra["true_md_m"]
    truth = survey_positions(stream.truth, md, every_m=30.0, t_s=stream.t_s)
    assert len(truth) == 3  # 1498.5, 1500, 1503.5
    np.testing.assert_allclose(strip(chunks, f"{root}/well/truth"), truth.ned_m, atol=1e-4)
    for name in results:
        assert f"{root}/well/filters/{name}" in chunks and f"{root}/dls/filters/{name}" in chunks
    _, dls = by_md(chunks, f"{root}/dls/truth")
    np.testing.assert_allclose(dls, truth.dls_deg_per_30m[1:], rtol=1e-12)
    # the blueprint the session sent shows it in a tab of its own
    from rssbench.viz.rerun_blueprint import build_blueprint

    tabs = build_blueprint(session.runs).root_container.contents
    assert "Well" in [getattr(t, "name", None) for t in tabs]
    assert session.runs[0].well is not None


def test_compare_and_demo_write_the_trajectory(steering, saved, tmp_path):
    from rssbench.compare import run_compare
    from rssbench.sim.streamio import write_stream
    from rssbench.simulate import run_demo

    s, stream, _ = steering
    write_stream(stream, tmp_path / "step.parquet")
    run_compare([str(tmp_path / "step.parquet")], ["raw", "rss-ukf"], tmp_path / "cmp")
    assert (tmp_path / "cmp" / "step_trajectory.png").read_bytes()[:4] == b"\x89PNG"

    run_demo(dataclasses.replace(s, duration_s=12.0), tmp_path / "demo", quiet=True)
    assert (tmp_path / "demo" / "trajectory.png").read_bytes()[:4] == b"\x89PNG"
    wells = [f for f in saved if "the well" in f.get_suptitle()]
    assert len(wells) == 2 and all(len(f.axes) == 2 and not problems(f) for f in wells)
