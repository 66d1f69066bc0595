"""The generalisation benchmark's code (never its numbers as results): its scores and 2-sigma
coverage on streams with a known error, its ratio column, the foreign streams' path (CSV, site flags
only) and their full metadata, the MuJoCo scenarios' path (CSV, site and tool only), the table with
and without metadata, and a ``--quick`` run whose tables hold what its own functions compute."""

from __future__ import annotations

import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from foreign_gen import (
    baseline,
    factor_matrix,
    field_ned_nT,
    generate,
    noise_free,
    returned,
    site,
    write_csv,
)
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import generalisation as bench

from rssbench.errors import InputError
from rssbench.filter.geometry.attitude import wrap_pi
from rssbench.filter.interface.base import AttitudeStream, FilterConfig
from rssbench.filter.metrics.truth import attitude_errors, normalised_error_rms, sigma_coverage
from rssbench.filter.peers.vqf_peer import VqfPeer
from rssbench.filter.registry import make_filter
from rssbench.sim.broad import read_broad
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.scenario import load_scenario, with_overrides
from rssbench.sim.site import normal_gravity
from rssbench.sim.stream import SensorStream, Truth
from rssbench.sim.streamio import read_stream
from rssbench.sim.tool import ToolDescription


def estimate(t, q, inc, azi, tf, north="true", inc_sigma=None) -> AttitudeStream:
    n = t.size
    nan = np.full(n, np.nan)
    return AttitudeStream(
        t_s=t, q_nb=q, inc_rad=inc, azi_rad=azi, tf_rad=tf,
        inc_sigma_rad=nan if inc_sigma is None else inc_sigma, azi_sigma_rad=nan,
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


def test_broad_shift_scores_a_filter_that_lags_the_truth_best_at_its_lag():
    """An estimate that is the truth one sample late (a smooth turn, 2 deg a sample about a tilted
    axis) scores zero at shift +1 and not at 0; the shift table averages the trials and names +1
    the best; an estimate in time scores zero at 0."""
    n = 300
    t = np.arange(n) * 0.0035
    axis = np.array([1.0, 1.0, 1.0]) / np.sqrt(3.0)
    truth_r = Rotation.from_rotvec(np.deg2rad(2.0) * np.arange(n)[:, None] * axis[None, :])
    q_true = truth_r.as_quat(scalar_first=True)
    q_late = np.vstack([q_true[:1], q_true[:-1]])  # sample k holds the truth of k - 1
    zero = np.zeros(n)
    movement = np.ones(n)
    stream = SensorStream(
        t_s=t, accel_mps2=np.zeros((n, 3)),
        truth=Truth(q_nb=q_true, inc_rad=zero, azi_rad=zero, tf_rad=zero, extra={"movement": movement}),
    )  # fmt: skip
    late = estimate(t, q_late, zero, zero, zero)
    on_time = estimate(t, q_true, zero, zero, zero)
    assert bench.score_broad_shifted(late, stream, 1) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert bench.score_broad_shifted(late, stream, 0)[0] > 0.5
    assert bench.score_broad_shifted(on_time, stream, 0) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert bench.score_broad_shifted(on_time, stream, -1)[0] > 0.5
    shifts = [bench.score_broad_shifted(late, stream, k) for k in bench.BROAD_SHIFTS]
    rows = {
        "BROAD: a": bench.Row({"vqf": (1.0, 1.0)}, {}, shifted={"vqf": shifts}),
        "BROAD: b": bench.Row({"vqf": (1.0, 1.0)}, {}, shifted={"vqf": shifts}),
        "foreign: c": bench.Row({"vqf": (1.0, 1.0)}, {}),
    }
    lines = bench.broad_shift_table(rows, ("vqf",)).splitlines()
    assert lines[0] == "| filter | shift -1 | shift +0 | shift +1 | shift +2 | best shift |"
    assert lines[2].startswith("| vqf | ")
    assert lines[2].endswith(" | 0.000 / 0.000 | " + bench.fmt_cell(shifts[3]) + " | +1 |")
    assert bench.broad_shift_table({"foreign: c": rows["foreign: c"]}, ("vqf",)) == ""


def test_peer_ratio_and_table_cells():
    cells = {"raw": (9.0, 9.0), "rss-ukf": (2.0, 1.0), "vqf": (0.5, 0.1), "imufusion": (1.0, 0.2)}
    assert bench.peer_ratio(cells) == pytest.approx(4.0)
    assert bench.peer_ratio({**cells, "vqf": None}) == pytest.approx(2.0)  # vqf refused: imufusion
    assert np.isnan(bench.peer_ratio({**cells, "vqf": None, "imufusion": None}))
    assert bench.fmt_cell(None) == "refused"
    assert bench.fmt_cell((0.1234, float("nan"))) == "0.123 / n/a"
    assert bench.fmt_share(0.95449) == "95.4%" and bench.fmt_share(1.0) == "100.0%"
    assert bench.fmt_share(None) == bench.fmt_share(float("nan")) == "n/a"
    names = ("rss-ukf", "vqf", "imufusion")
    rows = {"x": bench.Row({n: cells[n] for n in names}, {"rss-ukf": 0.9125}, honesty=1.234)}
    lines = bench.table(rows, names).splitlines()
    sigma = "\N{GREEK SMALL LETTER SIGMA}"
    head = f"| rss-ukf inc / best peer's | rss-ukf 2{sigma} coverage | rss-ukf error / {sigma} |"
    assert lines[0].endswith(head)
    assert lines[2] == "| x | 2.000 / 1.000 | 0.500 / 0.100 | 1.000 / 0.200 | 4.00x | 91.2% | 1.23 |"
    refused = {"y": bench.Row({**{n: cells[n] for n in names}, "rss-ukf": None}, {})}
    assert (
        bench.table(refused, names)
        .splitlines()[2]
        .endswith("| refused | 0.500 / 0.100 | 1.000 / 0.200 | n/a | n/a | n/a |")
    )


def test_seed_table_holds_means_worst_seeds_ratios_and_goals():
    """The seeds table from known cells: means, the worst seed, the ratio to the better peer's
    mean, and the seeds within the stream's goal (the issue's exceptions: 0.2 deg at 2 g, 3 deg of
    azimuth at inclination 1 deg), rss-ukf's coverage and errors in sigmas pooled over the seeds;
    an unknown azimuth, a refused filter or cells without honesty columns are ``n/a``/``refused``."""
    nan = float("nan")
    runs = {
        "baseline": {
            # with its honesty columns: coverage 100 % and 80 % pool to 90 %, errors of 0.5 and
            # 1.5 sigma RMS to sqrt((0.25 + 2.25) / 2) = 1.118
            "rss-ukf": np.array([[0.05, 0.2, 1.0, 0.5], [0.15, 0.6, 0.8, 1.5]]),
            "vqf": np.array([[0.2, 0.5], [0.2, 0.5]]),
            "imufusion": np.array([[nan, nan], [nan, nan]]),
        },
        "vib-2g": {
            "rss-ukf": np.array([[0.15, 0.4], [0.25, 0.4]]),
            "vqf": np.array([[0.1, 0.5], [0.3, 0.5]]),
            "imufusion": np.array([[1.0, 1.0], [1.0, 1.0]]),
        },
        "no-mag": {
            "rss-ukf": np.array([[0.1, nan], [0.1, nan]]),
            "vqf": np.array([[0.2, nan], [0.2, nan]]),
            "imufusion": np.array([[0.4, nan], [0.4, nan]]),
        },
        "inc-45deg": {  # rss-ukf's third seed has no honesty (NaN): pooled over the other two
            "rss-ukf": np.array([[0.1, 0.2, 0.9, 1.0], [0.1, 0.2, 1.0, 2.0], [0.1, 0.2, nan, nan]]),
            "vqf": np.array([[0.2, 0.5], [0.2, 0.5], [0.2, 0.5]]),
            "imufusion": np.array([[nan, nan], [nan, nan], [nan, nan]]),
        },
        "steady-60rpm": {  # vqf refused one seed: the ratio over the seed both ran on
            "rss-ukf": np.array([[0.1, 0.2], [0.3, 0.4]]),
            "vqf": np.array([[0.2, 0.5], [nan, nan]]),
            "imufusion": np.array([[nan, nan], [nan, nan]]),
        },
    }
    lines = [ln.split(" | ")[1:] for ln in bench.seed_table(runs).splitlines()]
    assert lines[2] == [
        "0.100 (0.150) / 0.400", "0.200 (0.200) / 0.500", "refused", "0.50x", "1/2, 1/2", "90.0%", "1.12 |"
    ]  # fmt: skip
    assert lines[3] == [
        "0.200 (0.250) / 0.400", "0.200 (0.300) / 0.500", "1.000 (1.000) / 1.000", "1.00x", "1/2, 2/2", "n/a",
        "n/a |"
    ]  # fmt: skip
    assert lines[4] == [
        "0.100 (0.100) / n/a", "0.200 (0.200) / n/a", "0.400 (0.400) / n/a", "0.50x", "2/2, n/a", "n/a",
        "n/a |"
    ]  # fmt: skip
    # coverage (0.9 + 1.0) / 2, errors sqrt((1 + 4) / 2) = 1.581: the NaN seed left out
    assert lines[5][-2:] == ["95.0%", "1.58 |"] and lines[5][4] == "3/3, 3/3"
    assert lines[6] == [
        "0.200 (0.300) / 0.300", "0.200 (0.200) / 0.500, refused on 1", "refused", "0.50x", "1/2, 2/2",
        "n/a", "n/a |"
    ]  # fmt: skip
    assert bench.foreign_goal("inc-1deg") == (0.1, 3.0) and bench.foreign_goal("baseline") == (0.1, 0.5)
    assert bench.foreign_goal("stick-slip-0-200rpm") == (0.2, 0.5)
    assert set(bench.FOREIGN_GOAL_EXCEPTIONS) <= set(factor_matrix())


def test_coverage_is_the_share_of_known_errors_within_two_known_sigmas(foreign):
    _, stream = foreign
    tr, t = stream.truth, stream.t_s
    late = t >= 2.0
    n_late = int(late.sum())
    # 0.5 deg off after the settle time: within 2 sigma (not 1) where sigma is 0.3 deg (every 4th
    # sample), outside where it is 0.2 deg; 30 deg off before it, sigma 0.2 (outside, not counted)
    sigma = np.deg2rad(np.where(np.arange(t.size) % 4 == 0, 0.3, 0.2))
    d_inc = np.deg2rad(np.where(late, 0.5, 30.0))
    est = estimate(t, tr.q_nb, tr.inc_rad - d_inc, tr.azi_rad, tr.tf_rad, inc_sigma=sigma)
    want = np.count_nonzero(late & (np.arange(t.size) % 4 == 0)) / n_late
    assert bench.cover_foreign(est, stream, settle_s=2.0) == pytest.approx(want, abs=1e-12)
    assert 0.2 < want < 0.3
    assert bench.cover_foreign(est, stream, settle_s=0.0) < want  # the 30 deg samples count now
    assert bench.cover_foreign(replace(est, inc_sigma_rad=sigma / 2), stream, settle_s=2.0) == 0.0
    # in sigmas: 0.5 deg over 0.3 on a quarter of the samples, over 0.2 on the rest (RMS)
    share = np.mean(np.arange(t.size)[late] % 4 == 0)
    want_rms = np.sqrt(share * (0.5 / 0.3) ** 2 + (1 - share) * (0.5 / 0.2) ** 2)
    assert bench.honesty_foreign(est, stream, settle_s=2.0) == pytest.approx(want_rms, rel=1e-9)


def test_broad_coverage_counts_movement_samples_with_a_truth():
    n = 400
    t = np.arange(n) * 0.01
    idx = np.arange(n)
    movement = (idx >= 100).astype(float)
    truth_inc = np.where(idx % 10 == 0, np.nan, np.deg2rad(20.0))  # every 10th sample lost
    zero = np.zeros(n)
    stream = SensorStream(
        t_s=t, accel_mps2=np.zeros((n, 3)),
        truth=Truth(q_nb=np.zeros((n, 4)), inc_rad=truth_inc, azi_rad=zero, tf_rad=zero,
                    extra={"movement": movement}),
    )  # fmt: skip
    # 1 deg off; sigma 0.6 deg on odd samples (within 2 sigma, not 1), 0.1 deg on even ones (outside)
    sigma = np.deg2rad(np.where(idx % 2 == 1, 0.6, 0.1))
    est = estimate(t, np.zeros((n, 4)), np.full(n, np.deg2rad(21.0)), zero, zero, inc_sigma=sigma)
    counted = (idx >= 100) & (idx % 10 != 0)
    want = np.count_nonzero(counted & (idx % 2 == 1)) / np.count_nonzero(counted)
    assert bench.cover_broad(est, stream) == pytest.approx(want, abs=1e-12)
    assert want == pytest.approx(150 / 270)


class _Known:
    """A stand-in filter: refuses ``vqf``; otherwise an estimate 0.5 deg off (0.25 deg with the
    full metadata's config), sigma 0.3 deg (within 2 sigma) on half the samples."""

    def __init__(self, name: str, cfg: FilterConfig, truth: Truth) -> None:
        if name == "vqf":
            raise InputError("refused")
        self.off = np.deg2rad(0.25 if cfg.options.get("full") else 0.5)
        self.truth = truth

    def run(self, stream: SensorStream) -> AttitudeStream:
        t, tr = stream.t_s, self.truth
        sigma = np.deg2rad(np.where(np.arange(t.size) % 2 == 0, 0.3, 0.1))
        return estimate(t, tr.q_nb, tr.inc_rad + self.off, tr.azi_rad, tr.tf_rad, inc_sigma=sigma)


def test_row_measures_coverage_where_a_filter_has_a_sigma_and_the_full_metadata_run(foreign, monkeypatch):
    s, stream = foreign
    _, cfg = bench.foreign_config(stream, site(s))
    monkeypatch.setattr(bench, "make", lambda name, c: _Known(name, c, stream.truth))
    full = (stream, FilterConfig(options={"full": True}))
    r = bench.row(
        stream, cfg,
        lambda est: bench.score_foreign(est, stream, cfg, 2.0),
        lambda est: bench.cover_foreign(est, stream, 2.0),
        names=("raw", "rss-ukf", "vqf"), full=full,
    )  # fmt: skip
    assert r.cells["vqf"] is None and r.cells["raw"][0] == pytest.approx(0.5, abs=1e-9)
    assert set(r.coverage) == {"rss-ukf"}  # raw has no sigma, vqf refused
    late = stream.t_s >= 2.0
    assert r.coverage["rss-ukf"] == pytest.approx(np.mean(np.arange(stream.t_s.size)[late] % 2 == 0))
    assert r.inc_full_meta_deg == pytest.approx(0.25, abs=1e-9)
    without = bench.row(stream, cfg, lambda est: (0.0, 0.0), lambda est: 0.0, names=("raw", "rss-ukf"))
    assert without.inc_full_meta_deg is None


def test_meta_table_holds_the_difference_and_the_goal():
    rows = {
        "a": bench.Row({"rss-ukf": (0.130, 0.2)}, {}, inc_full_meta_deg=0.100),
        "b": bench.Row({"rss-ukf": (0.090, 0.2)}, {}, inc_full_meta_deg=0.100),
        "BROAD: c": bench.Row({"rss-ukf": (0.5, 0.5)}, {}),  # not measured: no row
        "d": bench.Row({"rss-ukf": None}, {}, inc_full_meta_deg=0.1),  # refused: no row
    }
    lines = bench.meta_table(rows).splitlines()
    assert lines[0] == "| stream | full metadata | site and tool only | difference | within 0.02 deg |"
    assert lines[2:] == ["| a | 0.100 | 0.130 | +0.030 | no |", "| b | 0.100 | 0.090 | -0.010 | yes |"]


def test_foreign_full_metadata_is_the_generators_own(foreign):
    s0, stream = foreign
    s = replace(s0, radius_m=0.05, g_mps2=9.81)
    full, cfg = bench.with_meta(stream, bench.foreign_meta(s))
    assert full.accel_mps2 is stream.accel_mps2 and full.meta["source"] == stream.meta["source"]
    assert cfg.g_mps2 == 9.81 and "estimate_gravity" not in cfg.options  # the generator's gravity
    assert cfg.latitude_rad == pytest.approx(np.deg2rad(s.latitude_deg))
    assert cfg.declination_rad == pytest.approx(np.deg2rad(s.declination_deg))
    np.testing.assert_allclose(cfg.options["field_ned_nT"], field_ned_nT(s), rtol=1e-12)
    assert cfg.options["radial_offset_m"] == 0.05
    assert cfg.options["sensor_delay_s"] == cfg.options["mag_delay_s"] == 0.0


@pytest.fixture(scope="module")
def mujoco(tmp_path_factory):
    """Two seconds of each quick scenario through the benchmark's CSV path: (scenario, simulated,
    read back, CSV path) by name."""
    folder = tmp_path_factory.mktemp("mujoco")
    out = {}
    for name in bench.QUICK_SCENARIOS:
        s = with_overrides(load_scenario(name), duration_s=2.0)
        path = folder / f"{name}.csv"
        out[name] = (s, bench.simulate_csv(s, path), read_stream(path), path)
    return out


def test_mujoco_streams_take_the_csv_path_with_the_site_and_tool_only(mujoco):
    for name, (s, simulated, read, path) in mujoco.items():
        assert set(read.meta) == {"source"}  # the CSV keeps none of the simulator's metadata
        assert (
            "sensor_delay_s" in simulated.meta
            and simulated.meta["radial_offset_m"] == s.sensor.radial_offset_m
        )
        np.testing.assert_array_equal(read.accel_mps2, simulated.accel_mps2)
        np.testing.assert_array_equal(read.truth.inc_rad, simulated.truth.inc_rad)
        described, cfg = bench.mujoco_config(read, s, path)
        full = FilterConfig.from_stream(simulated)
        # the site as --site gives it: the same IGRF field and declination the simulator used
        assert (
            bench.site_flag(s)
            == f"{s.site.latitude_deg!r},{s.site.longitude_deg!r},{s.site.date},{s.site.depth_m!r}"
        )
        assert cfg.latitude_rad == pytest.approx(full.latitude_rad)
        assert cfg.declination_rad == pytest.approx(full.declination_rad, abs=1e-9)
        np.testing.assert_allclose(cfg.options["field_ned_nT"], full.options["field_ned_nT"], atol=1e-6)
        # gravity: the site's normal gravity (not the scenario's own g_mps2: a user does not know it)
        assert cfg.g_mps2 == pytest.approx(normal_gravity(s.site.latitude_deg, s.site.depth_m))
        # the tool: the sensor's radius and ranges, no delay (not part of what the tool file states)
        assert cfg.options["radial_offset_m"] == s.sensor.radial_offset_m
        assert cfg.options["accel_range_mps2"] == s.sensor.accel.range_mps2
        assert "sensor_delay_s" not in cfg.options and "estimate_gravity" not in cfg.options
        assert described.meta["tool"] == ("rssbench-strapdown" if name == "sliding" else f"{s.name}-sensor")


def test_scenario_tool_is_the_matching_profile_else_a_file_of_the_sensor_geometry(tmp_path):
    sliding = load_scenario("sliding")
    assert (
        sliding.sensor.radial_offset_m == 0.0
        and bench.scenario_tool(sliding, tmp_path) == "rssbench-strapdown"
    )
    steering = load_scenario("rotating-150rpm-steering")
    path = bench.scenario_tool(steering, tmp_path)
    tool = ToolDescription.load(path)
    assert tool.identity_axes and tool.meta()["radial_offset_m"] == 0.02 == steering.sensor.radial_offset_m
    assert (
        tool.meta()["sensor_angle_deg"] == 0.0
        and tool.meta()["gyro_range_rps"] == steering.sensor.gyro.range_rps
    )
    # a range no profile states: no match either
    s = replace(
        sliding, sensor=replace(sliding.sensor, accel=replace(sliding.sensor.accel, range_mps2=300.0))
    )
    assert bench.matching_profile(s) is None
    assert ToolDescription.load(bench.scenario_tool(s, tmp_path)).meta()["accel_range_mps2"] == 300.0


def test_scenario_site_gives_an_explicit_field_as_the_field_flags():
    s = load_scenario("sliding")
    igrf = bench.scenario_site(s).meta()
    assert igrf["field_source"] == "IGRF" and igrf["latitude_deg"] == s.site.latitude_deg
    explicit = replace(s, site=replace(s.site, field_model="explicit", total_field_nT=50000.0, dip_deg=60.0,
                                       declination_deg=3.0))  # fmt: skip
    meta = bench.scenario_site(explicit).meta()
    assert (meta["total_field_nT"], meta["dip_deg"], meta["declination_deg"]) == (50000.0, 60.0, 3.0)


def parse(lines: list[str]) -> dict[str, dict[str, str]]:
    """A Markdown table's rows by their first cell, each a dict by column heading."""
    lines = [ln for ln in lines if "---" not in ln]
    head = [c.strip() for c in lines[0].split("|")[1:-1]]
    return {
        r[0]: dict(zip(head[1:], r[1:], strict=True))
        for r in ([c.strip() for c in ln.split("|")[1:-1]] for ln in lines[1:])
    }


def tables(stdout: str) -> list[dict[str, dict[str, str]]]:
    """Every Markdown table of the output, in order."""
    blocks, block = [], []
    for ln in [*stdout.splitlines(), ""]:
        if ln.startswith("|"):
            block.append(ln)
        elif block:
            blocks.append(parse(block))
            block = []
    return blocks


def numbers(cell: str) -> list[float]:
    return [float("nan") if v == "n/a" else float(v) for v in cell.split(" / ")]


def share(cell: str) -> float:
    return float("nan") if cell == "n/a" else float(cell.removesuffix("%")) / 100.0


def test_quick_run_prints_the_tables_its_functions_compute(capsys, tmp_path):
    assert bench.main(["--quick"]) == 0
    out = capsys.readouterr().out
    broad = sorted(bench.BROAD_DIR.glob("*.mat"))[:1]
    if broad:
        main_rows, meta_rows, ablation_rows, shift_rows, seed_rows, returned_rows = tables(out)
        # the time alignment: a row per filter; at shift 0 the main table's BROAD cell (one trial)
        assert set(shift_rows) == set(bench.FILTER_NAMES)
        for name, r in shift_rows.items():
            want = numbers(main_rows[f"BROAD: {broad[0].stem}"][name])
            assert numbers(r["shift +0"]) == pytest.approx(want, abs=1.5e-3)
            assert r["best shift"] in {f"{k:+d}" for k in bench.BROAD_SHIFTS}
    else:
        main_rows, meta_rows, ablation_rows, seed_rows, returned_rows = tables(out)
    measured = {"foreign: baseline", "foreign: no-gyro", *(f"MuJoCo: {n}" for n in bench.QUICK_SCENARIOS)}
    assert set(main_rows) == {*measured, *(f"BROAD: {p.stem}" for p in broad)}
    coverage, honesty = bench.COVERAGE_COLUMN, bench.HONESTY_COLUMN
    for cells in main_rows.values():
        assert set(cells) == {*bench.FILTER_NAMES, "rss-ukf inc / best peer's", coverage, honesty}
        assert 0.0 <= share(cells[coverage]) <= 1.0  # rss-ukf runs on every stream
        assert float(cells[honesty]) > 0.0
    # the peers refuse a stream without a gyro; the project's filters run on it
    assert main_rows["foreign: no-gyro"]["vqf"] == main_rows["foreign: no-gyro"]["imufusion"] == "refused"
    assert main_rows["foreign: no-gyro"]["rss-ukf inc / best peer's"] == "n/a"
    assert all(np.isfinite(numbers(main_rows["foreign: no-gyro"][n])).all() for n in ("raw", "rss-ukf"))
    # the ratio column is rss-ukf's inclination over the better peer's, from the printed numbers
    for label in (
        "foreign: baseline",
        *(f"MuJoCo: {n}" for n in bench.QUICK_SCENARIOS),
        *(f"BROAD: {p.stem}" for p in broad),
    ):
        r = main_rows[label]
        best = min(numbers(r["vqf"])[0], numbers(r["imufusion"])[0])
        ratio = float(re.sub("x$", "", r["rss-ukf inc / best peer's"]))
        assert ratio == pytest.approx(numbers(r["rss-ukf"])[0] / best, rel=0.01, abs=0.01)
    # with and without metadata: every foreign and MuJoCo row, the second number the main table's
    assert set(meta_rows) == measured
    for label, r in meta_rows.items():
        full, own, diff = (float(r[k]) for k in ("full metadata", "site and tool only", "difference"))
        assert own == numbers(main_rows[label]["rss-ukf"])[0]
        assert diff == pytest.approx(own - full, abs=1.5e-3)
        assert r["within 0.02 deg"] == ("yes" if abs(diff) <= bench.META_GOAL_DEG else "no")
    assert "not results" in out and "full metadata" in out
    # the ablation: one row per variant; the default's group means are the main table's rss-ukf
    # column averaged over the group; a variant off changes something somewhere
    assert list(ablation_rows) == list(bench.ABLATION)
    default = ablation_rows[next(iter(bench.ABLATION))]
    for heading, cell in default.items():
        group = heading.split(" (")[0]
        labels = [k for k in main_rows if k.startswith(group + ":")]
        assert heading.startswith(f"{group} ({len(labels)})")
        inc_azi, worse = cell.rsplit(", ", 1)
        want = np.mean([numbers(main_rows[k]["rss-ukf"])[0] for k in labels])
        assert numbers(inc_azi)[0] == pytest.approx(want, abs=1.5e-3) and worse == "0"
    assert any(r != default for r in ablation_rows.values())
    # Cells recomputed apart from the table's plumbing:
    # rss-ukf's coverage on the baseline, the CSV path, in plain numpy
    s = replace(baseline(), duration_s=70.0)
    stream, cfg = bench.foreign_config(read_stream(write_csv(generate(s), tmp_path / "b.csv")), site(s))
    est = make_filter("rss-ukf", cfg).run(stream)
    late = stream.t_s >= 60.0
    err = np.abs(wrap_pi(est.inc_rad - stream.truth.inc_rad))[late]
    want = np.mean(err <= 2.0 * est.inc_sigma_rad[late])
    assert share(main_rows["foreign: baseline"][coverage]) == pytest.approx(want, abs=6e-4)
    # rss-ukf with the simulator's metadata on the sliding scenario, simulated again in memory
    sim = BhaSimulator(with_overrides(load_scenario("sliding"), duration_s=70.0)).simulate()
    full_cfg = FilterConfig.from_stream(sim)
    e = attitude_errors(make_filter("rss-ukf", full_cfg).run(sim), sim.truth, sim.t_s, 60.0)
    assert float(meta_rows["MuJoCo: sliding"]["full metadata"]) == pytest.approx(e["inc"].rms_deg, abs=6e-4)
    # the seeds table: both quick streams; seed 0 is the main table's stream, so rss-ukf's worst
    # seed is at least its main-table inclination, and its mean is that of seed 0 and seed 1,
    # the second recomputed here through the same CSV path
    assert set(seed_rows) == {"baseline", "no-gyro"}
    own = seed_rows["baseline"]["rss-ukf: inc (worst) / azi"]
    mean_inc, worst = (float(v) for v in re.findall(r"[0-9.]+", own)[:2])
    seed0 = numbers(main_rows["foreign: baseline"]["rss-ukf"])[0]
    s1 = replace(s, seed=1)
    stream1, cfg1 = bench.foreign_config(read_stream(write_csv(generate(s1), tmp_path / "b1.csv")), site(s1))
    est1 = make_filter("rss-ukf", cfg1).run(stream1)
    seed1 = bench.score_foreign(est1, stream1, cfg1, 60.0)[0]
    assert mean_inc == pytest.approx((seed0 + seed1) / 2, abs=1.5e-3)
    assert worst == pytest.approx(max(seed0, seed1), abs=1e-3)
    # the honesty over the seeds: seed 0's coverage and errors in sigmas are the main table's
    main = main_rows["foreign: baseline"]
    cover1 = sigma_coverage(est1, stream1.truth, stream1.t_s, 60.0)
    honest1 = normalised_error_rms(est1, stream1.truth, stream1.t_s, 60.0)
    pooled = seed_rows["baseline"]
    assert share(pooled[f"{coverage} over the seeds"]) == pytest.approx(
        (share(main[coverage]) + cover1) / 2, abs=1.5e-3
    )
    assert float(pooled[f"{honesty} over the seeds"]) == pytest.approx(
        np.sqrt((float(main[honesty]) ** 2 + honest1**2) / 2), abs=1.5e-2
    )
    # the returned table: the same streams and seeds, each returned (foreign_gen.returned),
    # recomputed here through the same CSV path
    assert set(returned_rows) == {"baseline", "no-gyro"}
    cell = returned_rows["baseline"]["rss-ukf: inc (worst) / azi"]
    got = [float(v) for v in re.findall(r"[0-9.]+", cell)[:2]]
    incs = []
    for seed in (0, 1):
        r = returned(replace(s, seed=seed))
        path = write_csv(generate(r), tmp_path / f"r{seed}.csv")
        stream_r, cfg_r = bench.foreign_config(read_stream(path), site(r))
        est_r = make_filter("rss-ukf", cfg_r).run(stream_r)
        incs.append(bench.score_foreign(est_r, stream_r, cfg_r, 60.0)[0])
    assert got == pytest.approx([np.mean(incs), max(incs)], abs=1.5e-3)
    assert got[0] != pytest.approx(mean_inc, abs=1.5e-3)  # the return changes the streams
    assert seed_rows["no-gyro"]["vqf: inc (worst) / azi"] == "refused"
    if broad:  # one cell recomputed apart from the table's plumbing: vqf on the cut BROAD trial
        stream = bench.cut(read_broad(broad[0]), bench.QUICK_BROAD_SECONDS)
        assert np.any(stream.truth.extra["movement"] > 0)  # the cut keeps scored samples
        want = bench.score_broad(VqfPeer(FilterConfig.from_stream(stream)).run(stream), stream)
        np.testing.assert_allclose(numbers(main_rows[f"BROAD: {broad[0].stem}"]["vqf"]), want, atol=6e-4)
