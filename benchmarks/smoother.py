"""The smoother: rss-rts against rss-ukf, its backward pass learning the sensors again or not.

    python benchmarks/smoother.py [--quick] [--seconds 120] [--settle 60] [--seeds 3] [--broad DIR]

``rss-rts`` runs ``rss-ukf`` forward, then backward over the reversed stream, and fuses the two.
Its backward pass starts from the forward pass's end: the attitude, the UKF's state and
covariance, and (``RssRTS.carry_calibration``) the forward pass's self-calibration: the
accelerometer bias, the lever arm, the hard iron and the measured noises
(``rssbench.filter.calibration``). Without that it learns them again from the priors, at the one
end of the stream where the forward pass already knew them.

Three columns: ``rss-ukf``, ``rss-rts`` with the calibration learnt again (the smoother before it
was carried), and ``rss-rts`` as registered (carried); then the carried one over the learnt-again
one, and the 2-sigma inclination coverage of both rss-rts columns, learnt again / carried, the
mean over the seeds (issue 13's goal: 90 % to 99 %): whether the carried calibration, whose
covariances are not inflated as the forward pass's end state is, made the fused sigma less honest.

- Foreign streams (tests/foreign_gen.py, the factor matrix) as plain CSV with the site's flags,
  over ``--seeds`` seeds, on both witnesses of ``benchmarks/generalisation.py``: the stress (white
  lateral vibration and shocks flat to DC) and the collar its BHA returns
  (``foreign_gen.returned``). Cell: the mean inclination RMS (the worst seed) / the mean azimuth
  RMS, deg after ``--settle`` s (``n/a``: no magnetometer).
- MuJoCo scenarios through CSV with ``--site`` and ``--tool`` only; BROAD trials with the site
  only, scored with BROAD's own metric (inclination / heading RMSE over the movement samples).

The groups' means close each table. The command above regenerates every table of
docs/results.md's smoother section (about 27 min on this 2-core machine while the tests ran,
2026-12-18); ``--quick`` is the test's tiny run, its numbers not results.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import generalisation as gen  # the same streams, configurations and scores (benchmarks/)
import numpy as np

from rssbench.filter.interface.base import AttitudeFilter, AttitudeStream, FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.filter.rss_rts import RssRTS
from rssbench.sim.broad import read_broad
from rssbench.sim.describe import describe, site_from_flags
from rssbench.sim.stream import SensorStream
from rssbench.sim.streamio import read_stream

foreign_gen = gen.foreign_gen

#: the columns: label -> a filter for a configuration
CARRIED = "rss-rts"
AGAIN = "rss-rts, calibration learnt again"
COLUMNS = ("rss-ukf", AGAIN, CARRIED)
QUICK_STREAMS = ("baseline", "bias-0.01g")

#: per stream and column, ``(n_seeds, 3)``: inclination, azimuth (NaN: unknown), 2-sigma coverage
Runs = dict[str, dict[str, np.ndarray]]


def make(column: str, cfg: FilterConfig) -> AttitudeFilter:
    """The filter of a column."""
    if column == AGAIN:
        filt = RssRTS(cfg)
        filt.carry_calibration = False
        return filt
    return make_filter(column, cfg)


def scored(stream: SensorStream, cfg: FilterConfig, score, cover) -> dict[str, tuple[float, float, float]]:
    """Each column's (inclination, azimuth, coverage) on one configured stream."""
    out = {}
    for column in COLUMNS:
        est: AttitudeStream = make(column, cfg).run(stream)
        inc, azi = score(est)
        out[column] = (inc, azi, cover(est))
    return out


def scored_with_truth(stream: SensorStream, cfg: FilterConfig, settle_s: float):
    """:func:`scored` on a stream with a truth: RMS errors and coverage after ``settle_s``."""
    return scored(
        stream, cfg,
        lambda est: gen.score_foreign(est, stream, cfg, settle_s),
        lambda est: gen.cover_foreign(est, stream, settle_s),
    )  # fmt: skip


def collect(runs: Runs, label: str, cells: dict[str, tuple[float, float, float]]) -> None:
    per = runs.setdefault(label, {c: np.empty((0, 3)) for c in COLUMNS})
    for column, cell in cells.items():
        per[column] = np.vstack([per[column], np.array(cell, dtype=float)])


def foreign_runs(scenarios, settle_s: float, folder: Path, seeds: range) -> Runs:
    """Each foreign stream drawn with each seed, through CSV with the site's flags."""
    runs: Runs = {}
    for label, s in scenarios.items():
        for seed in seeds:
            drawn = replace(s, seed=seed)
            path = foreign_gen.write_csv(foreign_gen.generate(drawn), folder / f"{label}-{seed}.csv")
            stream, cfg = gen.foreign_config(read_stream(path), foreign_gen.site(drawn))
            collect(runs, label, scored_with_truth(stream, cfg, settle_s))
    return runs


def mujoco_runs(scenarios, settle_s: float, folder: Path) -> Runs:
    """The MuJoCo scenarios through CSV with the site and tool only."""
    runs: Runs = {}
    for label, s in scenarios.items():
        path = folder / f"mujoco-{label}.csv"
        gen.simulate_csv(s, path)
        stream, cfg = gen.mujoco_config(read_stream(path), s, path)
        collect(runs, label, scored_with_truth(stream, cfg, settle_s))
    return runs


def broad_runs(paths: list[Path], seconds: float | None) -> Runs:
    """The BROAD trials with the site only (generalisation's configuration)."""
    runs: Runs = {}
    for path in paths:
        stream = read_broad(path)
        if seconds is not None:
            stream = gen.cut(stream, seconds)
        given = site_from_flags(latitude_deg=stream.meta["latitude_deg"], declination_deg=0.0)
        stream = describe(None, given).apply(stream)
        cfg = FilterConfig.from_stream(stream)
        cells = scored(
            stream, cfg,
            lambda est, st=stream: gen.score_broad(est, st), lambda est, st=stream: gen.cover_broad(est, st),
        )  # fmt: skip
        collect(runs, path.stem, cells)
    return runs


def ratio(a: np.ndarray, b: np.ndarray) -> float:
    """``mean(a) / mean(b)`` over the draws both have."""
    ok = np.isfinite(a) & np.isfinite(b)
    return float(np.mean(a[ok]) / np.mean(b[ok])) if np.any(ok) and np.mean(b[ok]) > 0 else float("nan")


def table(runs: Runs) -> str:
    """The Markdown table of one group, its mean row last."""
    lines = [
        "| stream | " + " | ".join(f"{c}: inc (worst) / azi" for c in COLUMNS)
        + f" | {CARRIED} inc / learnt again's | {CARRIED} inc / rss-ukf's"
        + f" | 2\N{GREEK SMALL LETTER SIGMA} coverage: learnt again / {CARRIED} |",
        "|---|" + "---:|" * (len(COLUMNS) + 3),
    ]  # fmt: skip

    for label, per in runs.items():
        carried = per[CARRIED][:, 0]
        cells = " | ".join(gen.seed_cell(per[c]) for c in COLUMNS)
        cover = " / ".join(gen.fmt_share(float(np.mean(per[c][:, 2]))) for c in (AGAIN, CARRIED))
        lines.append(
            f"| {label} | {cells} | {ratio(carried, per[AGAIN][:, 0]):.2f} |"
            f" {ratio(carried, per['rss-ukf'][:, 0]):.2f} | {cover} |"
        )
    if runs:
        means = {c: np.array([np.mean(per[c][:, 0]) for per in runs.values()]) for c in COLUMNS}
        worse = sum(np.mean(p[CARRIED][:, 0]) > 1.05 * np.mean(p[AGAIN][:, 0]) for p in runs.values())
        covers = " / ".join(
            gen.fmt_share(float(np.mean([np.mean(p[c][:, 2]) for p in runs.values()])))
            for c in (AGAIN, CARRIED)
        )
        lines.append(
            f"| **mean over the streams** ({CARRIED} > 5 % worse than learnt again on {worse}) | "
            + " | ".join(f"{np.mean(means[c]):.3f}" for c in COLUMNS)
            + f" | {np.mean(means[CARRIED]) / np.mean(means[AGAIN]):.2f} |"
            f" {np.mean(means[CARRIED]) / np.mean(means['rss-ukf']):.2f} | {covers} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (the test's): not results")
    ap.add_argument(
        "--seconds", type=float, help="seconds per foreign stream and scenario (default 120; quick 70)"
    )
    ap.add_argument(
        "--settle", type=float, default=60.0, help="seconds excluded from the errors (default 60)"
    )
    ap.add_argument("--seeds", type=int, help="seeds per foreign stream (default 3; quick 1)")
    ap.add_argument(
        "--broad", type=Path, default=gen.BROAD_DIR, help=f"BROAD trials folder (default {gen.BROAD_DIR})"
    )
    args = ap.parse_args(argv)
    seconds = args.seconds or (70.0 if args.quick else 120.0)
    seeds = range(args.seeds if args.seeds is not None else (1 if args.quick else 3))
    scenarios = foreign_gen.factor_matrix()
    if args.quick:
        scenarios = {k: scenarios[k] for k in QUICK_STREAMS}
    scenarios = {k: replace(s, duration_s=seconds) for k, s in scenarios.items()}
    returned = {k: foreign_gen.returned(s) for k, s in scenarios.items()}
    sims = gen.mujoco_scenarios(seconds, args.quick)
    if args.quick:
        sims = dict(list(sims.items())[:1])
    trials = sorted(args.broad.glob("*.mat")) if args.broad.is_dir() else []
    if args.quick:
        trials = trials[:1]
    note = " (--quick: not results)" if args.quick else ""
    print(f"# The smoother: rss-rts's backward pass with the forward pass's calibration{note}\n")
    print(
        f"Inclination RMS (the worst seed) / azimuth RMS, deg after {args.settle:g} s of {seconds:g} s"
        f" (BROAD: its inclination / heading RMSE over the movement samples); foreign streams over"
        f" {len(seeds)} seeds (0 to {len(seeds) - 1}).\n"
    )
    with tempfile.TemporaryDirectory() as tmp:
        groups = {
            "Foreign streams, the stress witness (white vibration and shocks flat to DC)": foreign_runs(
                scenarios, args.settle, Path(tmp), seeds
            ),
            "Foreign streams on a collar its BHA returns (foreign_gen.returned)": foreign_runs(
                returned, args.settle, Path(tmp), seeds
            ),
            "MuJoCo scenarios through CSV, --site and --tool only": mujoco_runs(sims, args.settle, Path(tmp)),
        }
    groups["BROAD (real recordings), the site only"] = broad_runs(
        trials, gen.QUICK_BROAD_SECONDS if args.quick else None
    )
    for title, runs in groups.items():
        if runs:
            print(f"## {title}\n")
            print(table(runs))
            print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
