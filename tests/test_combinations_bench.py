"""The combinations benchmark's code (never its numbers as results): the draws are reproducible
and stay within the factors' levels, a draw's label lists exactly what differs from the
baseline, the verdict follows its rule, and a ``--quick`` run prints what its own functions
compute for the same draws."""

from __future__ import annotations

import re
import sys
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
from foreign_gen import LATERAL_MODE_HZ, baseline, returned

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import combinations as bench


def test_draws_are_reproducible_and_within_the_factors_levels():
    a, b, c = bench.draws(12, 5), bench.draws(12, 5), bench.draws(12, 6)
    assert [d.scenario for d in a] == [d.scenario for d in b]
    assert [d.scenario for d in a] != [d.scenario for d in c]
    base = baseline()
    names = {f.name for f in fields(base)}
    for d in a:
        s = d.scenario
        for k, levels in bench.FACTORS.items():
            assert k in names and getattr(s, k) in levels, k
        # the label's factors are exactly those that differ from the baseline (the azimuth aside)
        differ = {k for k in bench.FACTORS if getattr(s, k) != getattr(base, k) and k != "azi_deg"}
        assert set(d.changed) == differ
        # and the label names each of them with its value, parsed back
        pairs = dict(item.split("=") for item in bench.label(d).split(", ")) if differ else {}
        assert set(pairs) == differ
        for k, v in pairs.items():
            want = getattr(s, k)
            assert (v == str(want)) if isinstance(want, bool) else float(v) == pytest.approx(want)
        assert s.vib_white_return_hz == LATERAL_MODE_HZ and s.shock_return_hz == LATERAL_MODE_HZ
    # the levels are drawn: over 200 draws every level of a factor turns up
    many = bench.draws(200, 1)
    assert {d.scenario.rate_hz for d in many} == set(bench.FACTORS["rate_hz"])
    assert {d.scenario.gyro for d in many} == {True, False}
    stress = bench.draws(3, 5, stress=True)
    assert all(d.scenario.vib_white_return_hz == 0.0 for d in stress)
    # the same draws, only not returned
    assert [returned(d.scenario) for d in stress] == [d.scenario for d in a[:3]]


@pytest.mark.parametrize(
    ("own", "peers", "goal", "expected"),
    [
        ((0.05, 0.1), {"vqf": (0.2, 0.3), "imufusion": (0.3, 0.1)}, 0.1, "ok"),
        ((0.15, 0.1), {"vqf": (0.2, 0.3), "imufusion": None}, 0.1, "beyond the goal"),
        ((0.40, 0.1), {"vqf": (0.2, 0.3), "imufusion": (0.25, 0.1)}, 0.1, "worse than a peer"),
        # 1.5x but by less than 0.05 deg: not worse
        ((0.06, 0.1), {"vqf": (0.03, 0.3), "imufusion": None}, 0.1, "ok"),
        ((0.06, 0.1), {"vqf": None, "imufusion": None}, 0.1, "ok"),
        # by more than 0.05 deg but under 1.5x: not worse (and within a goal of 0.5)
        ((0.40, 0.1), {"vqf": (0.30, 0.3), "imufusion": None}, 0.5, "ok"),
        (None, {"vqf": (0.30, 0.3), "imufusion": None}, 0.1, "refused"),
        ((float("nan"), 0.1), {"vqf": (0.30, 0.3), "imufusion": None}, 0.1, "no estimate"),
    ],
)
def test_verdict_follows_its_rule(own, peers, goal, expected):
    cells = {"rss-ukf": own, "raw": (0.001, 0.001), **peers}  # raw is no peer
    assert bench.verdict(cells, goal) == expected


def test_inc_goal_is_issue_13s():
    d = bench.draws(1, 5)[0]
    calm = bench.Draw(replace(d.scenario, vib_3x_g=0.5, stick_slip=False), {})
    assert bench.inc_goal(calm) == 0.1
    assert bench.inc_goal(bench.Draw(replace(calm.scenario, vib_3x_g=3.0), {})) == 0.2
    assert bench.inc_goal(bench.Draw(replace(calm.scenario, stick_slip=True), {})) == 0.2


def test_summary_counts_a_refused_draw_as_the_worst():
    d = bench.draws(3, 5)
    cells = [{"rss-ukf": (0.05, 0.1)}, {"rss-ukf": None}, {"rss-ukf": (0.3, 0.2)}]
    cov = [0.95, float("nan"), 0.5]
    results = [bench.Result(x, c, v, 1.0, "ok") for x, c, v in zip(d, cells, cov, strict=True)]
    text = bench.summary(results)
    assert "within the inclination goal on 1 of 3" in text
    assert "worst inf (draw 1)" in text and "#1 inf deg, #2 0.300 deg, #0 0.050 deg" in text
    assert "in the band (90-99 %) on 1, below it (overconfident) on 1, above it on 0" in text


def test_quick_run_prints_what_its_functions_compute(capsys, tmp_path):
    assert bench.main(["--quick", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if re.match(r"\| \d+ \|", line)]
    assert len(rows) == 2
    for i, d in enumerate(bench.draws(2, 3, seconds=12.0)):
        r = bench.run(d, 4.0, tmp_path, i)
        cells = [c.strip() for c in rows[i].split("|")[1:-1]]
        assert cells[1] == bench.label(d)
        assert cells[2:6] == [bench.gen.fmt_cell(r.cells[n]) for n in bench.NAMES]
        assert cells[6] == f"{100 * r.coverage:.1f}%" and cells[8] == r.verdict
        assert cells[7] == f"{r.honesty:.2f}"
        own = r.cells["rss-ukf"]
        assert own is not None and np.all(np.isfinite(own[0]))
    assert "rss-ukf within the inclination goal on" in out and "2-sigma coverage in the band" in out
