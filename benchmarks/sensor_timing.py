"""Real tools' timing on the independent generator: sensors at lower rates, dropouts, time stamps.

    python benchmarks/sensor_timing.py [--seeds 3] [--seconds 120] [--settle 60]

A real tool's log is seldom a clean grid of complete rows. Each of the generator's streams
(tests/foreign_gen.py: the baseline, strapdown at 120 r/min, and the stick-slip 0-200 r/min)
is drawn with ``--seeds`` seeds and spoilt one way, written as a plain CSV and filtered through
the same CSV path and site flags as ``benchmarks/generalisation.py``:

- ``gyro at 1/2``: the gyro read at half the accelerometer's rate, NaN between;
- ``gyro 10 % lost``: a tenth of the gyro's readings NaN, at random (dropped frames);
- ``mag at 1/10``: the magnetometer at a tenth of the rate, NaN between;
- ``t_s jitter 20 %``: the samples taken on the grid, stamped up to 20 % of an interval off it
  (a logger that stamps on receipt);
- ``t_s in 1 ms``: stamps up to 30 % late and rounded to the millisecond.

Cells: each filter's mean inclination RMS / azimuth RMS (deg, true north) after ``--settle``
seconds over the seeds, and rss-ukf's inclination over the better peer's. The anchor of every
row is the same filter on the complete stream (``plain``), in the same run: the cost of the
spoiling is the ratio of a row to it (the last column, for rss-ukf).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import foreign_gen
from generalisation import IMPROVED, PEERS, foreign_config, make, score_foreign

from rssbench.errors import InputError
from rssbench.sim.streamio import read_stream

STREAMS = ("baseline", "stick-slip-0-200rpm")
FILTERS = (IMPROVED, *PEERS)
Columns = dict[str, np.ndarray]


def _nan_rows(cols: Columns, keys: tuple[str, ...], rows: np.ndarray) -> None:
    for k in keys:
        cols[k][rows] = np.nan


def _every(n: int, keys: tuple[str, ...]) -> Callable[[Columns, np.random.Generator], None]:
    def spoil(cols: Columns, rng: np.random.Generator) -> None:
        _nan_rows(cols, keys, np.arange(len(cols["t_s"])) % n != 0)

    return spoil


def _lost(share: float, keys: tuple[str, ...]) -> Callable[[Columns, np.random.Generator], None]:
    def spoil(cols: Columns, rng: np.random.Generator) -> None:
        _nan_rows(cols, keys, rng.random(len(cols["t_s"])) < share)

    return spoil


def _jitter(cols: Columns, rng: np.random.Generator) -> None:
    dt = float(np.median(np.diff(cols["t_s"])))
    cols["t_s"] = cols["t_s"] + rng.uniform(-0.2, 0.2, len(cols["t_s"])) * dt


def _ms(cols: Columns, rng: np.random.Generator) -> None:
    dt = float(np.median(np.diff(cols["t_s"])))
    cols["t_s"] = np.round((cols["t_s"] + rng.uniform(0.0, 0.3, len(cols["t_s"])) * dt) * 1e3) / 1e3


#: each way of spoiling a stream: (its label, what it does to the columns)
SPOILS: dict[str, Callable[[Columns, np.random.Generator], None] | None] = {
    "plain": None,
    "gyro at 1/2": _every(2, foreign_gen.GYRO),
    "gyro 10 % lost": _lost(0.1, foreign_gen.GYRO),
    "mag at 1/10": _every(10, foreign_gen.MAG),
    "t_s jitter 20 %": _jitter,
    "t_s in 1 ms": _ms,
}


def run(streams: tuple[str, ...], seeds: range, seconds: float, settle_s: float, folder: Path):
    """``{(stream, spoil): {filter: (len(seeds), 2) inclination and azimuth RMS}}``."""
    matrix = foreign_gen.factor_matrix()
    out: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    for label in streams:
        for spoil_name, spoil in SPOILS.items():
            cells: dict[str, list[tuple[float, float]]] = {f: [] for f in FILTERS}
            for seed in seeds:
                s = replace(matrix[label], seed=seed, duration_s=seconds)
                cols = {k: np.array(v, dtype=float) for k, v in foreign_gen.generate(s).items()}
                if spoil is not None:
                    spoil(cols, np.random.default_rng(1000 + seed))
                path = foreign_gen.write_csv(cols, folder / f"{label}-{seed}.csv")
                stream, cfg = foreign_config(read_stream(path), foreign_gen.site(s))
                for name in FILTERS:
                    try:
                        cells[name].append(score_foreign(make(name, cfg).run(stream), stream, cfg, settle_s))
                    except InputError:
                        cells[name].append((np.nan, np.nan))
            out[(label, spoil_name)] = {f: np.array(c) for f, c in cells.items()}
    return out


def table(results) -> str:
    head = ["stream", "spoilt", *(f"{f}: inc / azi" for f in FILTERS), f"{IMPROVED} inc / best peer's"]
    head.append(f"{IMPROVED} inc / its plain")
    lines = ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * (len(head) - 2)]
    for (label, spoil), cells in results.items():
        mean = {f: np.nanmean(c, axis=0) if np.isfinite(c).any() else (np.nan,) * 2 for f, c in cells.items()}
        row = [label, spoil, *(f"{mean[f][0]:.3f} / {mean[f][1]:.3f}" for f in FILTERS)]
        best = min(mean[p][0] for p in PEERS)
        row.append(f"{mean[IMPROVED][0] / best:.2f}x")
        plain = np.nanmean(results[(label, "plain")][IMPROVED][:, 0])
        row.append(f"{mean[IMPROVED][0] / plain:.2f}")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--settle", type=float, default=60.0)
    ap.add_argument("--streams", default=",".join(STREAMS), help="foreign streams, comma-separated")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        results = run(tuple(args.streams.split(",")), range(args.seeds), args.seconds, args.settle, Path(tmp))
    print(f"# Sensor timing: {args.seeds} seeds, {args.seconds:g} s, errors after {args.settle:g} s\n")
    print(table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
