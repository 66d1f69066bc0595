"""The generalisation benchmark's code (never its numbers as results): its scores on streams with a
known error, its ratio column, the foreign streams' path (CSV, site flags only), and a ``--quick``
run whose table holds what its own functions compute."""

from __future__ import annotations

import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from foreign_gen import baseline, generate, noise_free, site, write_csv
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import generalisation as bench

from rssbench.filter.interface.base import AttitudeStream, FilterConfig
from rssbench.filter.peers.vqf_peer import VqfPeer
from rssbench.sim.broad import read_broad
from rssbench.sim.stream import SensorStream, Truth
from rssbench.sim.streamio import read_stream


def estimate(t, q, inc, azi, tf, north="true") -> AttitudeStream:
    n = t.size
    nan = np.full(n, np.nan)
    return AttitudeStream(
        t_s=t, q_nb=q, inc_rad=inc, azi_rad=azi, tf_rad=tf, inc_sigma_rad=nan, azi_sigma_rad=nan,
        tf_sigma_rad=nan, accel_filt_mps2=np.zeros((n, 3)), quality=np.zeros(n, dtype=np.uint16),
        meta={"filter": "known", "north": north},
    )  # fmt: skip


@pytest.fixture(scope="module")
def foreign(tmp_path_factory):
    s = replace(noise_free(baseline()), duration_s=8.0)
    path = write_csv(generate(s), tmp_path_factory.mktemp("f") / "s.csv")
    return s, read_stream(path)


def test_foreign_streams_take_the_csv_path_with_the_site_flags_only(foreign):
    s, stream = foreign
    assert set(stream.meta) == {"source"}  # no simulator metadata
    described, cfg = bench.foreign_config(stream, site(s))
    assert cfg.declination_rad == pytest.approx(np.deg2rad(-6.0))
    assert cfg.latitude_rad == pytest.approx(np.deg2rad(s.latitude_deg))
    # gravity from the latitude (WGS-84 normal gravity), the field as given: nothing else
    assert cfg.g_mps2 == pytest.approx(s.g_mps2, rel=1e-4) and "estimate_gravity" not in cfg.options
    assert set(cfg.options) == {"field_ned_nT"}
    assert np.linalg.norm(cfg.options["field_ned_nT"]) == pytest.approx(s.field_nT)
    assert cfg.dt_s == pytest.approx(0.01) and described.accel_mps2 is stream.accel_mps2


def test_score_foreign_is_the_rms_of_a_known_error_after_the_settle_time(foreign):
    s, stream = foreign
    tr = stream.truth
    t = stream.t_s
    _, cfg = bench.foreign_config(stream, site(s))
    late = t >= 2.0
    # 0.5 deg inclination and -2 deg azimuth error after the settle time, 30 deg before it
    d_inc = np.where(late, np.deg2rad(0.5), np.deg2rad(30.0))
    d_azi = np.where(late, np.deg2rad(-2.0), np.deg2rad(30.0))
    est = estimate(t, tr.q_nb, tr.inc_rad + d_inc, tr.azi_rad + d_azi, tr.tf_rad)
    inc, azi = bench.score_foreign(est, stream, cfg, settle_s=2.0)
    assert inc == pytest.approx(0.5, abs=1e-9) and azi == pytest.approx(2.0, abs=1e-9)
    # a magnetic-north estimate is compared with the truth moved to magnetic north
    mag = estimate(t, tr.q_nb, tr.inc_rad, tr.azi_rad - cfg.declination_rad, tr.tf_rad, north="magnetic")
    assert bench.score_foreign(mag, stream, cfg, settle_s=2.0)[1] == pytest.approx(0.0, abs=1e-9)
    # no magnetometer: the azimuth is not scored
    no_mag = SensorStream(t_s=t, accel_mps2=stream.accel_mps2, truth=tr, meta=stream.meta)
    assert np.isnan(bench.score_foreign(est, no_mag, cfg, settle_s=2.0)[1])


def test_score_broad_is_the_benchmarks_rmse_over_movement():
    n = 400
    t = np.arange(n) * 0.01
    truth_r = Rotation.random(n, random_state=np.random.default_rng(1))
    q_true = truth_r.as_quat(scalar_first=True)
    movement = (np.arange(n) >= 100).astype(float)
    heading = np.where(movement > 0, 3.0, 40.0)[:, None]  # 40 deg off outside movement: not scored
    q_est = (Rotation.from_euler("z", heading, degrees=True) * truth_r).as_quat(scalar_first=True)
    zero = np.zeros(n)
    stream = SensorStream(
        t_s=t, accel_mps2=np.zeros((n, 3)),
        truth=Truth(q_nb=q_true, inc_rad=zero, azi_rad=zero, tf_rad=zero, extra={"movement": movement}),
    )  # fmt: skip
    inc, head = bench.score_broad(estimate(t, q_est, zero, zero, zero), stream)
    assert inc == pytest.approx(0.0, abs=1e-6) and head == pytest.approx(3.0, abs=1e-9)


def test_peer_ratio_and_table_cells():
    cells = {"raw": (9.0, 9.0), "rss-ukf": (2.0, 1.0), "vqf": (0.5, 0.1), "imufusion": (1.0, 0.2)}
    assert bench.peer_ratio(cells) == pytest.approx(4.0)
    assert bench.peer_ratio({**cells, "vqf": None}) == pytest.approx(2.0)  # vqf refused: imufusion
    assert np.isnan(bench.peer_ratio({**cells, "vqf": None, "imufusion": None}))
    assert bench.fmt_cell(None) == "refused"
    assert bench.fmt_cell((0.1234, float("nan"))) == "0.123 / n/a"
    names = ("rss-ukf", "vqf", "imufusion")
    text = bench.table({"x": {n: cells[n] for n in names}}, names)
    assert text.splitlines()[2] == "| x | 2.000 / 1.000 | 0.500 / 0.100 | 1.000 / 0.200 | 4.00x |"


def parse(stdout: str) -> dict[str, dict[str, str]]:
    lines = [ln for ln in stdout.splitlines() if ln.startswith("| ") and "---" not in ln]
    head = [c.strip() for c in lines[0].split("|")[1:-1]]
    return {
        r[0]: dict(zip(head[1:], r[1:], strict=True))
        for r in ([c.strip() for c in ln.split("|")[1:-1]] for ln in lines[1:])
    }


def numbers(cell: str) -> list[float]:
    return [float("nan") if v == "n/a" else float(v) for v in cell.split(" / ")]


def test_quick_run_prints_the_table_its_functions_compute(capsys):
    assert bench.main(["--quick"]) == 0
    out = capsys.readouterr().out
    rows = parse(out)
    broad = sorted(bench.BROAD_DIR.glob("*.mat"))[:1]
    assert set(rows) == {"foreign: baseline", "foreign: no-gyro", *(f"BROAD: {p.stem}" for p in broad)}
    for cells in rows.values():
        assert set(cells) == {*bench.FILTER_NAMES, "rss-ukf inc / best peer's"}
    # the peers refuse a stream without a gyro; the project's filters run on it
    assert rows["foreign: no-gyro"]["vqf"] == rows["foreign: no-gyro"]["imufusion"] == "refused"
    assert rows["foreign: no-gyro"]["rss-ukf inc / best peer's"] == "n/a"
    assert all(np.isfinite(numbers(rows["foreign: no-gyro"][n])).all() for n in ("raw", "rss-ukf"))
    # the ratio column is rss-ukf's inclination over the better peer's, from the printed numbers
    for label in ("foreign: baseline", *(f"BROAD: {p.stem}" for p in broad)):
        r = rows[label]
        best = min(numbers(r["vqf"])[0], numbers(r["imufusion"])[0])
        ratio = float(re.sub("x$", "", r["rss-ukf inc / best peer's"]))
        assert ratio == pytest.approx(numbers(r["rss-ukf"])[0] / best, rel=0.01, abs=0.01)
    assert "not results" in out
    if broad:  # one cell recomputed apart from the table's plumbing: vqf on the cut BROAD trial
        stream = bench.cut(read_broad(broad[0]), bench.QUICK_BROAD_SECONDS)
        assert np.any(stream.truth.extra["movement"] > 0)  # the cut keeps scored samples
        want = bench.score_broad(VqfPeer(FilterConfig.from_stream(stream)).run(stream), stream)
        np.testing.assert_allclose(numbers(rows[f"BROAD: {broad[0].stem}"]["vqf"]), want, atol=6e-4)
