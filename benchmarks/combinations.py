"""Combinations: rss-ukf and its peers on the independent generator's factors drawn at random,
several at a time (issue 13: "validate on what you did not make").

    python benchmarks/combinations.py [--draws 40] [--seed 2026] [--seconds 120] [--settle 60]
                                      [--stress] [--quick]

The factor matrix of ``generalisation.py`` changes one factor at a time around a baseline; a
stream a user brings changes many. Each draw here takes every factor of :data:`FACTORS` at one
of its levels, uniformly and independently (the generator's seed too), from a
``numpy.random.default_rng(--seed)``: the same command draws the same streams. Each stream runs
as the main table's foreign streams do (``tests/foreign_gen.py``, written as a plain CSV, read
back, configured with the site's flags only: ``generalisation.foreign_config``), on a collar its
BHA returns (``foreign_gen.returned``: bounded motion, the physical witness) unless ``--stress``
leaves the white vibration and the shocks flat to DC.

One Markdown table on stdout: a row per draw with the factors that differ from the baseline,
each filter's inclination RMS / azimuth RMS (deg, true north) after ``--settle`` seconds
(``refused``: a peer without a gyro), rss-ukf's 2-sigma inclination coverage and its errors in
sigmas (RMS), and a verdict (:func:`verdict`); then a summary: how many draws rss-ukf meets the
issue's inclination goal on (0.1 deg; 0.2 with 2 g or more of vibration or stick-slip), on how
many it is worse than the better peer, how many are in the 2-sigma band, and the worst draws.
Never part of the tests (``tests/test_combinations_bench.py`` checks its code with ``--quick``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import foreign_gen
import generalisation as gen

from rssbench.errors import InputError
from rssbench.sim.streamio import read_stream

#: each factor of ``foreign_gen.ForeignScenario`` that a draw sets, and its levels: issue 13's
#: matrix, widened (rates 33-400 Hz, 40-240 r/min, inclination 0.5-95 deg, errors up to a
#: few times ISCWSA's, a gyro or a magnetometer missing on a draw in five)
FACTORS: dict[str, tuple] = {
    "rate_hz": (33.0, 50.0, 100.0, 200.0, 400.0),
    "rpm": (40.0, 60.0, 120.0, 180.0, 240.0),
    "stick_slip": (False, False, True),
    "inc_deg": (0.5, 3.0, 20.0, 35.0, 60.0, 80.0, 89.5, 95.0),
    "azi_deg": (10.0, 75.0, 120.0, 200.0, 290.0),
    "radius_m": (0.0, 0.0, 0.03, 0.06),
    "vib_3x_g": (0.0, 0.2, 0.5, 1.0, 3.0),
    "vib_white_g": (0.05, 0.1, 0.3),
    "shock_g": (0.0, 0.0, 0.0, 3.0, 8.0),
    "accel_bias_g": (0.0, 0.0, 0.005, 0.02),
    "accel_scale": (0.0, 0.0, 0.003, 0.01),
    "accel_misalign_deg": (0.0, 0.0, 0.1, 0.3),
    "gyro": (True, True, True, True, False),
    "mag": (True, True, True, True, False),
    "roll_stabilised": (False,) * 9 + (True,),
    "build_dps": (0.0, 0.0, 0.005, 0.02),
    "gyro_bias_dps": (0.05, 0.2, 1.0),
    "dip_deg": (10.0, 53.0, 70.0, 80.0),
    "latitude_deg": (-40.0, 5.0, 36.0, 65.0),
}
#: the filters of the table: rss-ukf, its peers, and raw (what the data says sample by sample)
NAMES = ("rss-ukf", "vqf", "imufusion", "raw")
#: worse than the better peer: above this ratio to it and by more than :data:`WORSE_BY_DEG`
WORSE_RATIO = 1.5
WORSE_BY_DEG = 0.05


@dataclass(frozen=True)
class Draw:
    """One drawn stream: its scenario and the factors that differ from the baseline."""

    scenario: foreign_gen.ForeignScenario
    changed: dict


def draw(rng: np.random.Generator, stress: bool = False, seconds: float = 120.0) -> Draw:
    """One scenario: every factor of :data:`FACTORS` at a level drawn uniformly, the generator's
    seed drawn too; returned (bounded motion) unless ``stress``."""
    base = foreign_gen.baseline()
    levels = {k: v[int(rng.integers(len(v)))] for k, v in FACTORS.items()}
    levels = {k: type(getattr(base, k))(v) for k, v in levels.items()}
    s = replace(base, **levels, seed=int(rng.integers(1_000_000)), duration_s=seconds)
    if not stress:
        s = foreign_gen.returned(s)
    changed = {k: v for k, v in levels.items() if getattr(base, k) != v and k != "azi_deg"}
    return Draw(s, changed)


def draws(n: int, seed: int, stress: bool = False, seconds: float = 120.0) -> list[Draw]:
    """``n`` draws from ``default_rng(seed)``: the same arguments, the same streams."""
    rng = np.random.default_rng(seed)
    return [draw(rng, stress, seconds) for _ in range(n)]


def inc_goal(d: Draw) -> float:
    """Issue 13's inclination goal for the draw (deg): 0.2 with 2 g or more of vibration or
    stick-slip, else 0.1."""
    s = d.scenario
    return 0.2 if s.vib_3x_g >= 2.0 or s.stick_slip else 0.1


def verdict(cells: dict[str, gen.Cell], goal: float) -> str:
    """``worse than a peer`` where rss-ukf's inclination is above :data:`WORSE_RATIO` times the
    better peer's and by more than :data:`WORSE_BY_DEG`; else ``beyond the goal`` where it is
    above ``goal``; else ``ok`` (``refused`` / ``no estimate``: rss-ukf refused the stream or
    scored NaN)."""
    own = cells["rss-ukf"]
    peers = [c[0] for n, c in cells.items() if n in gen.PEERS and c is not None and np.isfinite(c[0])]
    if own is None:
        return "refused"
    if not np.isfinite(own[0]):
        return "no estimate"
    best = min(peers, default=np.inf)
    if own[0] > WORSE_RATIO * best and own[0] > best + WORSE_BY_DEG:
        return "worse than a peer"
    return "beyond the goal" if own[0] > goal else "ok"


@dataclass(frozen=True)
class Result:
    """One draw's cells (None: refused), rss-ukf's coverage and errors in sigmas, the verdict."""

    draw: Draw
    cells: dict[str, gen.Cell]
    coverage: float
    honesty: float
    verdict: str


def run(d: Draw, settle_s: float, folder: Path, index: int, names=NAMES) -> Result:
    """The draw through the CSV path with the site's flags (``generalisation.foreign_config``)."""
    path = foreign_gen.write_csv(foreign_gen.generate(d.scenario), folder / f"draw{index}.csv")
    stream, cfg = gen.foreign_config(read_stream(path), foreign_gen.site(d.scenario))
    cells: dict[str, gen.Cell] = {}
    coverage = honesty = float("nan")
    for name in names:
        try:
            est = gen.make(name, cfg).run(stream)
        except InputError:
            cells[name] = None
            continue
        cells[name] = gen.score_foreign(est, stream, cfg, settle_s)
        if name == "rss-ukf":
            coverage = gen.cover_foreign(est, stream, settle_s)
            honesty = gen.honesty_foreign(est, stream, settle_s)
    return Result(d, cells, coverage, honesty, verdict(cells, inc_goal(d)))


def label(d: Draw) -> str:
    """The factors that differ from the baseline, ``name=value`` (the azimuth left out)."""
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in d.changed.items())


def table(results: list[Result], names=NAMES) -> str:
    head = "| # | factors (the rest as the baseline) | " + " | ".join(names)
    lines = [head + " | rss-ukf 2-sigma coverage | rss-ukf errors in sigmas | verdict |"]
    lines.append("|---|---|" + "---:|" * (len(names) + 2) + "---|")
    for i, r in enumerate(results):
        cells = " | ".join(gen.fmt_cell(r.cells[n]) for n in names)
        lines.append(
            f"| {i} | {label(r.draw)} | {cells} | {100 * r.coverage:.1f}% | {r.honesty:.2f} | {r.verdict} |"
        )
    return "\n".join(lines)


def summary(results: list[Result]) -> str:
    """The counts of the verdicts, the coverage band and the worst draws, in words (a draw that
    rss-ukf refused or scored NaN on counts as its worst)."""
    n = len(results)
    inc = np.array([r.cells["rss-ukf"][0] if r.cells["rss-ukf"] else np.nan for r in results])
    inc = np.where(np.isfinite(inc), inc, np.inf)
    met = sum(v <= inc_goal(r.draw) for v, r in zip(inc, results, strict=True))
    worse = [i for i, r in enumerate(results) if r.verdict == "worse than a peer"]
    lo, hi = gen.COVERAGE_GOAL
    band = sum(lo <= r.coverage <= hi for r in results)
    over = sum(r.coverage < lo for r in results)
    above = sum(r.coverage > hi for r in results)  # NaN (not measured) in none of the three
    worst = np.argsort(-inc, kind="stable")[: min(5, n)]
    return "\n".join(
        [
            f"- rss-ukf within the inclination goal on {met} of {n} draws; "
            f"median {np.median(inc):.3f} deg, worst {inc[worst[0]]:.3f} (draw {int(worst[0])})",
            f"- worse than the better peer (> {WORSE_RATIO:g}x and > {WORSE_BY_DEG:g} deg) on {len(worse)}: "
            + (", ".join(f"#{i}" for i in worse) or "none"),
            f"- 2-sigma coverage in the band ({100 * lo:g}-{100 * hi:g} %) on {band}, below it "
            f"(overconfident) on {over}, above it on {above}",
            "- the worst draws: " + ", ".join(f"#{int(i)} {inc[i]:.3f} deg" for i in worst),
        ]
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=40, help="streams drawn (default 40)")
    ap.add_argument("--seed", type=int, default=2026, help="the draws' seed (default 2026)")
    ap.add_argument("--seconds", type=float, default=120.0, help="seconds per stream (default 120)")
    ap.add_argument(
        "--settle", type=float, default=60.0, help="seconds excluded from the errors (default 60)"
    )
    ap.add_argument("--stress", action="store_true", help="vibration and shocks flat to DC (not returned)")
    ap.add_argument("--quick", action="store_true", help="a tiny run (the test's): not results")
    args = ap.parse_args(argv)
    n, seconds, settle = (2, 12.0, 4.0) if args.quick else (args.draws, args.seconds, args.settle)
    note = " (--quick: not results)" if args.quick else ""
    kind = "stress (flat to DC)" if args.stress else "returned (bounded motion)"
    print(f"# Combinations: {n} draws of the generator's factors, seed {args.seed}, {kind}{note}\n")
    print(f"{seconds:g} s each through CSV with the site's flags only; inclination RMS / azimuth RMS (deg)")
    print(f"after {settle:g} s.\n")
    with tempfile.TemporaryDirectory() as tmp:
        results = [
            run(d, settle, Path(tmp), i) for i, d in enumerate(draws(n, args.seed, args.stress, seconds))
        ]
    print(table(results))
    print()
    print(summary(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
