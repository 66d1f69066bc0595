"""The benchmark code (never its timings): ``bench_speed.py`` runs end to end on a tiny workload
and prints one table whose every ratio is its row's rate over the anchor measured in the same
run; its helpers tile and cut streams correctly."""

import re
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCH))


def _number(text: str) -> float:
    return float(re.sub(r"[^0-9.]", "", text))


def test_bench_speed_prints_every_row_with_its_ratio_to_the_same_runs_anchor(monkeypatch, capsys):
    """``main()`` in this process, not in a child: a child started with a cold numba cache compiled
    every kernel the table has (about a minute on an idle 2-core machine, ten on a loaded one) under
    a wall-clock limit. Here the kernels are the session's own (compiled once, or loaded from the
    shared cache, for every test that runs them) and nothing waits on the clock; the workload
    itself is tiny (a few seconds once compiled)."""
    import bench_speed

    argv = ["bench_speed.py", "--hours", "0.01", "--repeats", "1", "--batch", "3x200", "--sim-seconds", "0",
            "--hil-seconds", "0", "--python-samples", "100", "--io-samples", "300,3000"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    bench_speed.main()
    out = capsys.readouterr().out
    rows = [line.split("|")[1:-1] for line in out.splitlines() if line.startswith("| ") and "---" not in line]
    table = {r[0].strip(): [c.strip() for c in r[1:]] for r in rows[1:]}  # rows[0]: the header
    anchor = _number(table["filterpy UKF, paper's model (anchor)"][1])
    names = set(table)
    for want in ("paper-ukf, compiled", "rss-ukf, compiled", "paper-ukf, Python (oracle)",
                 "rss-ukf, compiled, step() per frame", "white-ukf, compiled, batched"):  # fmt: skip
        assert want in names, want
    batched = [r for r in rows if r[0].strip().endswith("batched")]
    assert len(batched) == 4  # paper-ukf (fresh and reused output), white-ukf, rss-ukf
    for name, (_, rate, ratio, *_rest) in table.items():
        if ratio.endswith("x filterpy"):
            # rates are printed to the unit, ratios to 0.1: the printed ratio lies within the
            # rounding of the printed rate over the printed anchor (whatever the rates measured)
            r = _number(rate)
            lo, hi = (r - 0.5) / (anchor + 0.5), (r + 0.5) / (anchor - 0.5)
            assert lo - 0.05 - 1e-9 <= _number(ratio) <= hi + 0.05 + 1e-9, (name, rate, ratio, anchor)
    # rssbench filter end to end: raw (the I/O path) the anchor of rss-ukf, each format its own
    for label in ("CSV", "Parquet"):
        raw = table[f"rssbench filter -f raw, {label} in and out, end to end (the I/O path; anchor)"]
        ukf = table[f"rssbench filter -f rss-ukf, {label} in and out, end to end"]
        assert raw[2] == f"1.00x raw ({label})" or "nan" in raw[1]
        assert ukf[2].endswith(f"x raw ({label})") and "the kernel alone (run_into)" in ukf[4]
        if "nan" not in raw[1] + ukf[1]:  # a tiny workload: the difference of two walls may be noise
            r, a = _number(ukf[1]), _number(raw[1])
            assert abs(_number(ukf[2].split("x")[0]) - r / a) <= 0.005 + (r + 0.5) / (a - 0.5) - r / a
    assert "machine:" in out


def test_tiled_and_head_keep_time_running_and_channels_aligned():
    from bench_speed import head, tiled

    from rssbench.sim.stream import SensorStream

    n = 7
    s = SensorStream(
        t_s=np.arange(n) * 0.01,
        accel_mps2=np.arange(3 * n, dtype=float).reshape(n, 3),
        rpm=np.arange(n, dtype=float),
    )
    t = tiled(s, 17)
    assert len(t) == 17 and np.allclose(np.diff(t.t_s), 0.01)
    np.testing.assert_array_equal(t.accel_mps2[n : 2 * n], s.accel_mps2)
    np.testing.assert_array_equal(t.rpm[14:], s.rpm[:3])
    assert t.mag_nT is None
    h = head(t, 5)
    np.testing.assert_array_equal(h.t_s, t.t_s[:5])
    np.testing.assert_array_equal(h.accel_mps2, t.accel_mps2[:5])


def test_reliability_classifier_and_its_quick_table(tmp_path, capsys):
    """``benchmarks/reliability.py``: its classifier on outputs and refusals built here (a correct
    output is clean; a NaN inclination, an unflagged gap, a lost row, a changed input, a refusal
    of two lines or one that leaves a partial file are wrong; an escaped exception is a traceback),
    then ``--quick`` end to end in this process: the table's header and its total row."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import reliability
    from reliability import CLEAN, Columns, Run, classify, not_nominal, snapshot

    n = 6
    t = np.arange(n) * 0.01
    t[3:] += 1.0  # a gap before row 3
    cols = Columns(t, np.tile([0.0, 0.0, 9.8], (n, 1)), np.tile([2e4, 0.0, 4e4], (n, 1)), None)
    flags = not_nominal(cols, ("accel", "mag", "gyro"))
    assert np.flatnonzero(np.logical_or.reduce(list(flags.values()))).tolist() == [3]
    expect = (n, flags)
    gap = np.array([0, 0, 0, 256, 0, 0])
    error = "rssbench: error: stream.csv: column t_s, row 4: empty or NaN, expected a time\n"
    site = "rssbench filter: site: nothing given; tool: none given\n"

    def verdict(name, run, inc=None, quality=gap, rows=n, extra=None, **kw):
        folder = tmp_path / name
        folder.mkdir()
        out = folder / "attitude.csv"
        before = snapshot(folder)
        if inc is not None:
            zero = np.zeros(rows)
            cols = {"t_s": t[:rows], "inc_deg": inc[:rows], "azi_deg": zero, "tf_deg": zero}
            pacsv.write_csv(pa.table({**cols, "quality": quality[:rows]}), out)
        if extra:
            (folder / extra).write_text("t_s\n")
        return classify(run, out, before, expect, **kw)

    ok, refused = Run(0, "rss-ukf: 6 samples"), Run(2, "", error)
    assert verdict("correct", ok, inc=np.full(n, 35.0)) == CLEAN
    nan_inc = np.full(n, 35.0)
    nan_inc[4] = np.nan
    v = verdict("nan", ok, inc=nan_inc)
    assert v.kind == "wrong" and "inc_deg not finite" in v.why, v
    v = verdict("unflagged", ok, inc=np.full(n, 35.0), quality=np.zeros(n, dtype=int))
    assert v.kind == "wrong" and "quality 0" in v.why and "row 3" in v.why, v
    assert verdict("short", ok, inc=np.full(n, 35.0), rows=n - 1).kind == "wrong"
    assert verdict("input", ok, inc=np.full(n, 35.0), input_changed=True).kind == "wrong"
    assert verdict("refused", refused) == CLEAN
    assert verdict("refused-after-site-line", Run(2, "", site + error)) == CLEAN
    assert verdict("strict", Run(2, "", site + error), strict=True).kind == "wrong"
    two = Run(2, "", error + "Traceback (most recent call last):\n")
    assert verdict("two-lines", two).kind == "wrong"
    v = verdict("partial", refused, extra=".attitude.csv.123.partial")
    assert v.kind == "wrong" and "partial" in v.why, v
    assert verdict("left", refused, inc=np.full(n, 35.0)).kind == "wrong"  # a refusal that wrote
    assert verdict("exception", Run(None, error="ValueError: boom")).kind == "traceback"

    assert reliability.main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "| category | tried | clean | traceback | wrong |" in out
    total = next(line for line in out.splitlines() if line.startswith("| **total** |"))
    tried, clean, tracebacks, wrong = (int(c) for c in total.split("|")[2:6])
    assert tried == 10 and clean + tracebacks + wrong == tried  # 3 cases (2 in both formats) x 2 filters
    assert reliability.GOAL in out


def test_bench_guard_measures_both_paths_and_its_ratios(capsys):
    """bench_guard's table: one row per filter, guarded and bare rates of the same run, the
    ratio their quotient; the bare path really skips the guard (a 1e300 cell: guarded flagged,
    bare not)."""
    import bench_guard

    args = ["--seconds", "3", "--frames", "100", "--repeats", "1", "--filters", "raw,rss-ukf"]
    assert bench_guard.main(args) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| raw") or line.startswith("| rss-ukf")]
    assert len(rows) == 2
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        run, bare, ratio = (float(c.split()[0].replace(",", "")) for c in cells[1:4])
        assert ratio == pytest.approx(run / bare, rel=0.02, abs=0.006)
    from dataclasses import replace

    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.registry import make_filter
    from rssbench.sim.stream import Quality

    s = bench_guard._stream(1.0)
    accel = s.accel_mps2.copy()
    accel[5, 0] = 1e300
    s = replace(s, accel_mps2=accel)
    f = make_filter("raw", FilterConfig.from_stream(s, g_mps2=9.8))
    assert f.run(s).quality[5] & Quality.SATURATED
    assert not f._run(s).quality[5] & Quality.SATURATED


def _arc_stream(k_high: float, k_right: float, metres: float = 30.0):
    """A stream whose truth is a hole of constant curvature (from Borehole), the sensor at the
    bit (no lag), 1 m/s, with a constant 'model' DLS column."""
    from rssbench.sim.borehole import Borehole, curvature_to_dls
    from rssbench.sim.stream import SensorStream, Truth

    hole = Borehole(0.0, np.deg2rad(30.0), np.deg2rad(84.0))
    n = int(metres / 0.1)
    for _ in range(n):
        hole.drill(0.1, np.array([k_high, k_right]))
    inc, azi, md = np.array(hole.inc), np.array(hole.azi), np.array(hole.md)
    m = md.size
    extra = {
        "true_md_m": md,
        "true_bit_dls_deg_per_30m": np.full(m, curvature_to_dls(np.hypot(k_high, k_right))),
    }
    truth = Truth(
        q_nb=np.tile([1.0, 0, 0, 0], (m, 1)), inc_rad=inc, azi_rad=azi, tf_rad=np.zeros(m), extra=extra
    )
    return SensorStream(t_s=md.copy(), accel_mps2=np.zeros((m, 3)), truth=truth, meta={})


@pytest.mark.parametrize("tf_deg", [0.0, 90.0, 200.0])
def test_steering_bench_measures_an_arcs_dogleg_and_direction(tf_deg):
    from steering import dogleg_of

    from rssbench.sim.borehole import dls_to_curvature

    k = dls_to_curvature(4.0)
    tf = np.deg2rad(tf_deg)
    d = dogleg_of(_arc_stream(k * np.cos(tf), k * np.sin(tf)), behind_bit_m=0.0)
    assert d["dls"] == pytest.approx(4.0, rel=1e-3)
    assert d["model"] == pytest.approx(4.0)
    assert (d["tf"] - tf_deg + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=0.2)


def test_steering_bench_survey_error_is_zero_for_the_truth_and_grows_with_a_tilt():
    from types import SimpleNamespace

    from steering import survey_error

    st = _arc_stream(0.0, 0.0, metres=300.0)
    same = SimpleNamespace(inc_rad=st.truth.inc_rad, azi_rad=st.truth.azi_rad)
    assert survey_error(st, same, settle_s=0.0).final_m == pytest.approx(0.0, abs=1e-9)
    tilted = SimpleNamespace(inc_rad=st.truth.inc_rad + np.deg2rad(0.1), azi_rad=st.truth.azi_rad)
    # a 0.1 deg inclination error over the 300 m after the tie-in: 300 m x 0.1 deg
    assert survey_error(st, tilted, settle_s=0.0).final_m == pytest.approx(300.0 * np.deg2rad(0.1), rel=1e-3)


def test_steering_bench_sag_model_brings_the_tools_survey_onto_the_holes_path():
    from types import SimpleNamespace

    from steering import survey_error

    st = _arc_stream(0.0, 0.0, metres=300.0)
    tool = st.truth.inc_rad
    sag = np.deg2rad(0.2) * np.sin(tool)  # the tool reads lower than the hole by 0.2 deg x sin(inc)
    st.truth.extra["true_hole_inc_deg"] = np.rad2deg(tool + sag)
    st.truth.extra["true_hole_azi_deg"] = np.rad2deg(st.truth.azi_rad)
    att = SimpleNamespace(inc_rad=tool, azi_rad=st.truth.azi_rad)
    raw = survey_error(st, att, settle_s=0.0, hole=True).final_m
    assert raw == pytest.approx(300.0 * np.deg2rad(0.2) * np.sin(np.deg2rad(30.0)), rel=0.01)
    assert survey_error(st, att, settle_s=0.0, hole=True, sag_deg=0.2).final_m < 1e-3 * raw


def test_steering_bench_surveys_the_independent_generators_build():
    """Table 4 on a short build from tests/foreign_gen.py: a row per filter, each with the depth
    drilled at 600 m/h, the generator's final inclination (35 deg plus the build), and a finite
    position error; rss-ukf's far below the raw survey's."""
    from steering import FOREIGN_BUILD_DPS, ROP_M_PER_H, foreign_survey_table

    rows = foreign_survey_table(10.0)
    cells = {r.split("|")[1].strip(): [c.strip() for c in r.split("|")[2:-1]] for r in rows}
    assert set(cells) == {"rss-ukf", "vqf", "imufusion", "paper-ukf", "raw"}
    seconds = 10.0 / (ROP_M_PER_H / 3600.0)
    for hole, inc, final, largest, _ in cells.values():
        assert float(hole) == pytest.approx(10.0, abs=0.1)
        assert float(inc) == pytest.approx(35.0 + FOREIGN_BUILD_DPS * seconds, abs=0.05)
        assert np.isfinite(float(final)) and float(largest) >= float(final)
    assert float(cells["rss-ukf"][2]) < 0.1 * float(cells["raw"][2])


def test_hard_iron_bench_draws_iscwsa_errors_and_counts_its_wins(capsys):
    """The draws: a hard iron and a field error of the stated sizes (the sample of 400 draws has
    their sigmas to 10 %), the truth's own inclination where the draw put it; the table: RMS over
    the draws, the ratio to the anchor (the last variant) and the draws each variant won, checked
    on a results array written here; the quick run prints a row per draw."""
    import hard_iron as hi

    rng = np.random.default_rng(0)
    hs, dv, dh = [], [], []
    for k in range(400):
        s, site = hi.draw(rng, k, 1.0)
        dip = np.deg2rad(site["dip_deg"])
        dv.append(site["field_nT"] * np.sin(dip) - s.field_nT * np.sin(np.deg2rad(s.dip_deg)))
        dh.append(site["field_nT"] * np.cos(dip) - s.field_nT * np.cos(np.deg2rad(s.dip_deg)))
        hs.append(s.mag_bias_nT)
    np.testing.assert_allclose(np.std(hs, axis=0), hi.HARD_IRON_SIGMA_NT, rtol=0.1)
    np.testing.assert_allclose([np.std(dv), np.std(dh)], hi.FIELD_SIGMA_NT, rtol=0.1)
    s, _ = hi.draw(np.random.default_rng(1), 0, 2.0)
    st = hi.stream_of(s)
    np.testing.assert_allclose(np.rad2deg(st.truth.inc_rad), s.inc_deg, atol=1e-9)

    results = np.array([[[0.1, 0.2], [0.2, 0.2]], [[0.3, 0.1], [0.1, 0.4]]])  # (draws, variants, 2)
    lines = hi.table(results, ["with", "without (anchor)"]).splitlines()
    rms_with = np.sqrt((0.1**2 + 0.3**2) / 2)
    rms_anchor = np.sqrt((0.2**2 + 0.1**2) / 2)
    assert f"| {rms_with:.3f} | {rms_with / rms_anchor:.2f}x |" in lines[2]
    assert lines[2].endswith("| 1 / 1 of 2 |") and lines[3].endswith("| 1 / 0 of 2 |")  # ties win nothing
    assert "| 1.00x |" in lines[3]

    assert hi.main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "| 0 | " in out and "| 1 | " in out and "| neither (anchor) |" in out


def test_rss_single_bench_prints_its_rate_and_the_same_runs_anchor(capsys):
    """The single-stream kernel bench: a row for filterpy's anchor and one each for rss-ukf,
    paper-ukf and white-ukf, whose ratio is its printed rate over the anchor's (to the printed
    rounding)."""
    import bench_rss_single as b

    st = b.stream(3.0)
    assert len(st.t_s) == 300 and st.meta["total_field_nT"] > 0.0
    assert b.main(["--seconds", "3", "--repeats", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = {line.split("|")[1].strip(): line.split("|") for line in out if "/s" in line}
    anchor = _number(rows["filterpy UKF, paper's model (anchor)"][3])
    rate = _number(rows["rss-ukf, compiled, one stream"][3])
    ratio = _number(rows["rss-ukf, compiled, one stream"][4])
    assert rate > anchor > 0.0
    # the printed ratio is the exact one to 0.05; the printed rates are each rounded to 0.5 /s
    assert abs(ratio - rate / anchor) <= 0.05 + ratio * (0.5 / anchor + 0.5 / rate) + 1e-9
    for name in ("paper-ukf", "white-ukf"):  # their kernels' rows, each with its own ratio
        row = rows[f"{name}, compiled, one stream"]
        other = _number(row[3])
        assert (
            other > anchor
            and abs(_number(row[4]) - other / anchor)
            <= 0.05 + _number(row[4]) * (0.5 / anchor + 0.5 / other) + 1e-9
        )


def test_bench_live_check_scores_the_window_it_checks_and_leaves_the_cap_alone(capsys):
    """Its tool is a right one (the check warns of nothing: what is timed is the check as it runs
    on a good tool), each row scores the samples around the window, and the shipped cap is back."""
    import bench_live_check

    from rssbench.filter.interface.checks import reading_warnings
    from rssbench.hil import sensorcheck

    frames = bench_live_check.tool_frames(500, np.random.default_rng(0))
    keys = ("t_s", "accel_mps2", "mag_nT", "gyro_rps", "rpm")
    cols = [np.array([getattr(f, k) for f in frames]) for k in keys]
    assert reading_warnings(*cols, {"g_mps2": 9.78}, 1000.0) == []
    shipped = sensorcheck.LIVE_CHECK_MAX_SAMPLES
    before, after = bench_live_check.one_run(frames, 0.3, 100)
    assert before.size == 200 and after.size == bench_live_check.AFTER
    assert bench_live_check.main(["--window", "0.3", "--runs", "1"]) == 0
    rows = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| ") and "run" not in ln]
    assert len(rows) == 2 and sensorcheck.LIVE_CHECK_MAX_SAMPLES == shipped, rows
    assert sensorcheck.LiveSensorCheck({}, 0.001, print)._stride == 5  # the shipped cap, untouched


def test_sensor_timing_spoils_what_it_says_and_its_table_anchors_each_row_on_plain():
    import sensor_timing as stb

    n = 1000
    cols = {"t_s": np.arange(n) * 0.01}
    for k in (*stb.foreign_gen.GYRO, *stb.foreign_gen.MAG):
        cols[k] = np.ones(n)
    rng = np.random.default_rng(0)
    spoilt = {name: {k: v.copy() for k, v in cols.items()} for name in stb.SPOILS}
    for name, spoil in stb.SPOILS.items():
        if spoil is not None:
            spoil(spoilt[name], rng)
    wx, mx = stb.foreign_gen.GYRO[0], stb.foreign_gen.MAG[0]
    half = spoilt["gyro at 1/2"][wx]
    assert np.isnan(half).sum() == n // 2 and np.isfinite(half[::2]).all()
    assert 60 < np.isnan(spoilt["gyro 10 % lost"][wx]).sum() < 140
    assert np.isnan(spoilt["mag at 1/10"][mx]).sum() == n - n // 10
    jit = spoilt["t_s jitter 20 %"]["t_s"] - cols["t_s"]
    assert np.all(np.abs(jit) <= 0.002 + 1e-12) and np.std(jit) > 0.0005
    ms = spoilt["t_s in 1 ms"]["t_s"]
    assert np.allclose(ms * 1e3, np.round(ms * 1e3)) and np.all(ms >= cols["t_s"] - 0.0005)
    cell = {f: np.array([[0.1, 0.2]]) for f in stb.FILTERS}
    twice = {f: np.array([[0.2, 0.4]]) for f in stb.FILTERS}
    text = stb.table({("baseline", "plain"): cell, ("baseline", "gyro at 1/2"): twice})
    last = text.splitlines()[-1]
    assert last.endswith("| 1.00x | 2.00 |"), last


def test_smoother_bench_scores_each_column_as_its_filter_does_and_its_table_holds_their_ratios():
    """benchmarks/smoother.py: the "learnt again" column is rss-rts without the calibration handed
    on, the others the registry's filters; on a short foreign stream each cell is the score of that
    filter run on its own (the same CSV path and site flags); the table's ratio columns are the
    means' ratios and its last row the means over the streams."""
    from dataclasses import replace

    import foreign_gen as fg
    import generalisation as gen
    import smoother as b

    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.registry import make_filter
    from rssbench.filter.rss_rts import RssRTS
    from rssbench.sim.streamio import read_stream

    cfg = FilterConfig(dt_s=0.01)
    again = b.make(b.AGAIN, cfg)
    assert isinstance(again, RssRTS) and not again.carry_calibration
    assert b.make(b.CARRIED, cfg).carry_calibration
    scen = {"bias": replace(fg.baseline(), accel_bias_g=0.01, duration_s=14.0)}
    with tempfile.TemporaryDirectory() as tmp:
        runs = b.foreign_runs(scen, 6.0, Path(tmp), range(2))
        cells = runs["bias"]
        assert all(cells[c].shape == (2, 3) for c in b.COLUMNS)
        drawn = replace(scen["bias"], seed=1)
        path = fg.write_csv(fg.generate(drawn), Path(tmp) / "again.csv")
        stream, cfg = gen.foreign_config(read_stream(path), fg.site(drawn))
    filters = {"rss-ukf": make_filter("rss-ukf", cfg), b.AGAIN: RssRTS(cfg), b.CARRIED: RssRTS(cfg)}
    filters[b.AGAIN].carry_calibration = False
    for column, filt in filters.items():
        inc, azi = gen.score_foreign(filt.run(stream), stream, cfg, 6.0)
        np.testing.assert_allclose(cells[column][1, :2], [inc, azi], rtol=1e-12, err_msg=column)
    cells = {c: v.copy() for c, v in cells.items()}
    cells[b.AGAIN][:, 2] = [0.2, 0.3]  # a coverage of its own, unlike the carried column's
    text = b.table({"a": cells, "b": {c: 2.0 * v for c, v in cells.items()}})
    lines = text.splitlines()
    row_a = lines[2].split("|")
    want = np.mean(cells[b.CARRIED][:, 0]) / np.mean(cells[b.AGAIN][:, 0])
    assert abs(float(row_a[5]) - want) <= 0.005
    assert row_a[7].strip() == f"25.0% / {gen.fmt_share(float(np.mean(cells[b.CARRIED][:, 2])))}"
    assert lines[-1].startswith("| **mean over the streams**")
    both = [
        np.mean([np.mean(v[c][:, 2]) for v in (cells, {k: 2.0 * w for k, w in cells.items()})])
        for c in (b.AGAIN, b.CARRIED)
    ]
    assert lines[-1].split("|")[-2].strip() == " / ".join(gen.fmt_share(float(x)) for x in both)
    mean_ukf = np.mean([np.mean(cells["rss-ukf"][:, 0]), 2.0 * np.mean(cells["rss-ukf"][:, 0])])
    assert abs(float(lines[-1].split("|")[2]) - mean_ukf) <= 0.0005
