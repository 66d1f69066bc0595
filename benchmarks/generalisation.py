"""Generalisation: every filter on data the project did not make (issue 13's "before" table).

    python benchmarks/generalisation.py [--quick] [--seconds 120] [--settle 60] [--broad DIR]

One Markdown table on stdout. Rows are streams, columns filters (``raw``, ``rss-ukf``,
``paper-ukf``, ``white-ukf`` from the registry; the peers ``vqf`` and ``imufusion`` from their
classes), and a last column with rss-ukf's inclination error over the better peer's.

- Foreign streams: issue 13's factor matrix from the independent generator (tests/foreign_gen.py),
  each written to a plain CSV and read back through the project's stream reader, configured with
  what a user knows and nothing else (``FilterConfig.from_stream`` with the site's declination,
  latitude and gravity: the ``rssbench filter`` flags; no simulator metadata). Cell: inclination
  RMS / azimuth RMS (deg, true north) after ``--settle`` seconds (``attitude_errors``); ``n/a``
  where the azimuth is unknown (no magnetometer).
- BROAD trials (real IMU data with optical truth, sim/broad.py): the benchmark's own metric
  (``metrics_broad``): inclination RMSE / heading RMSE (deg) over its movement samples.

A filter that refuses a stream (a peer without a gyro) shows ``refused``. ``--quick`` is a tiny run
for the test of this code (two short foreign streams, one BROAD trial cut short); its numbers
are not results.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parents[1] / "tests"
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

import foreign_gen  # noqa: E402  (the generator lives with the tests: independent of the package)

from rssbench.errors import InputError  # noqa: E402
from rssbench.filter.interface.base import AttitudeFilter, AttitudeStream, FilterConfig  # noqa: E402
from rssbench.filter.metrics.broad import broad_scores  # noqa: E402
from rssbench.filter.metrics.truth import attitude_errors  # noqa: E402
from rssbench.filter.peers.imufusion_peer import ImufusionPeer  # noqa: E402
from rssbench.filter.peers.vqf_peer import VqfPeer  # noqa: E402
from rssbench.filter.registry import make_filter  # noqa: E402
from rssbench.sim.broad import read_broad  # noqa: E402
from rssbench.sim.stream import SensorStream  # noqa: E402
from rssbench.sim.streamio import read_stream  # noqa: E402

FILTER_NAMES = ("raw", "rss-ukf", "paper-ukf", "white-ukf", "vqf", "imufusion")
PEERS: dict[str, type[AttitudeFilter]] = {"vqf": VqfPeer, "imufusion": ImufusionPeer}
BROAD_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "broad"  # beside the checkout
QUICK_STREAMS = ("baseline", "no-gyro")
QUICK_BROAD_SECONDS = 60.0  # trial 02 moves from 40 s on

#: one cell: (inclination, azimuth or heading) in degrees (NaN: not defined), or None (refused)
Cell = tuple[float, float] | None


def make(name: str, cfg: FilterConfig) -> AttitudeFilter:
    """A peer from its class, a project filter from the registry."""
    return PEERS[name](cfg) if name in PEERS else make_filter(name, cfg)


def foreign_config(stream: SensorStream, site: dict[str, float]) -> tuple[SensorStream, FilterConfig]:
    """What ``rssbench filter STREAM --field-total F --dip D --declination DEC --latitude L``
    builds: the site as a user knows it (the generator's field, its latitude for normal gravity
    and the earth rate) and nothing else: no gravity, no sensor radius, no simulator metadata."""
    from rssbench.sim.describe import describe, site_from_flags

    given = site_from_flags(
        field_total_nT=site["field_nT"], dip_deg=site["dip_deg"],
        declination_deg=site["declination_deg"], latitude_deg=site["latitude_deg"],
    )  # fmt: skip
    described = describe(None, given).apply(stream)
    return described, FilterConfig.from_stream(described)


def score_foreign(est: AttitudeStream, stream: SensorStream, cfg: FilterConfig, settle_s: float) -> Cell:
    """Inclination and azimuth RMS (deg) after ``settle_s``; azimuth NaN without a magnetometer."""
    e = attitude_errors(est, stream.truth, stream.t_s, settle_s, cfg.declination_rad)
    azi = e["azi"].rms_deg if stream.mag_nT is not None else float("nan")
    return (e["inc"].rms_deg, azi)


def score_broad(est: AttitudeStream, stream: SensorStream) -> Cell:
    """BROAD's inclination and heading RMSE (deg) over the movement samples."""
    s = broad_scores(est.q_nb, stream.truth.q_nb, stream.truth.extra["movement"])
    return (s.inclination_rmse_deg, s.heading_rmse_deg)


def row(
    stream: SensorStream, cfg: FilterConfig, score: Callable[[AttitudeStream], Cell], names=FILTER_NAMES
) -> dict[str, Cell]:
    """Every filter on one stream: its cell, or None where it refuses the stream."""
    out: dict[str, Cell] = {}
    for name in names:
        try:
            est = make(name, cfg).run(stream)
        except InputError:
            out[name] = None
            continue
        out[name] = score(est)
    return out


def peer_ratio(cells: dict[str, Cell]) -> float:
    """rss-ukf's inclination error over the better peer's (NaN where either is missing)."""
    peers = [c[0] for n, c in cells.items() if n in PEERS and c is not None and np.isfinite(c[0])]
    own = cells.get("rss-ukf")
    if not peers or own is None or not np.isfinite(own[0]) or min(peers) == 0.0:
        return float("nan")
    return own[0] / min(peers)


def fmt_cell(c: Cell) -> str:
    if c is None:
        return "refused"
    return " / ".join("n/a" if not np.isfinite(v) else f"{v:.3f}" for v in c)


def table(rows: dict[str, dict[str, Cell]], names=FILTER_NAMES) -> str:
    """The Markdown table: one row per stream, one column per filter, then the ratio."""
    lines = [
        "| stream | " + " | ".join(names) + " | rss-ukf inc / best peer's |",
        "|---|" + "---:|" * (len(names) + 1),
    ]
    for label, cells in rows.items():
        ratio = peer_ratio(cells)
        r = "n/a" if not np.isfinite(ratio) else f"{ratio:.2f}x"
        lines.append(f"| {label} | " + " | ".join(fmt_cell(cells[n]) for n in names) + f" | {r} |")
    return "\n".join(lines)


def foreign_rows(
    scenarios: dict[str, foreign_gen.ForeignScenario], settle_s: float, folder: Path, names=FILTER_NAMES
) -> dict[str, dict[str, Cell]]:
    rows = {}
    for label, s in scenarios.items():
        path = foreign_gen.write_csv(foreign_gen.generate(s), folder / f"{label}.csv")
        stream, cfg = foreign_config(read_stream(path), foreign_gen.site(s))  # the CSV path, the site
        rows[f"foreign: {label}"] = row(
            stream, cfg, lambda est, st=stream, c=cfg: score_foreign(est, st, c, settle_s), names
        )
    return rows


def cut(stream: SensorStream, seconds: float) -> SensorStream:
    """The first ``seconds`` of a stream (truth and its extras too)."""
    n = int(np.searchsorted(stream.t_s, stream.t_s[0] + seconds))
    tr = stream.truth
    truth = replace(
        tr, q_nb=tr.q_nb[:n], inc_rad=tr.inc_rad[:n], azi_rad=tr.azi_rad[:n], tf_rad=tr.tf_rad[:n],
        extra={k: v[:n] for k, v in tr.extra.items()},
    )  # fmt: skip
    return SensorStream(
        t_s=stream.t_s[:n], accel_mps2=stream.accel_mps2[:n],
        mag_nT=None if stream.mag_nT is None else stream.mag_nT[:n],
        gyro_rps=None if stream.gyro_rps is None else stream.gyro_rps[:n], truth=truth, meta=stream.meta,
    )  # fmt: skip


def broad_rows(
    paths: list[Path], seconds: float | None = None, names=FILTER_NAMES
) -> dict[str, dict[str, Cell]]:
    rows = {}
    for path in paths:
        stream = read_broad(path)
        if seconds is not None:
            stream = cut(stream, seconds)
        cfg = FilterConfig.from_stream(stream)  # its meta: the site (Berlin), declination 0
        rows[f"BROAD: {path.stem}"] = row(stream, cfg, lambda est, st=stream: score_broad(est, st), names)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (the test's): not results")
    ap.add_argument("--seconds", type=float, help="seconds per foreign stream (default 120; quick 70)")
    ap.add_argument(
        "--settle", type=float, default=60.0, help="seconds excluded from the errors (default 60)"
    )
    ap.add_argument(
        "--broad", type=Path, default=BROAD_DIR, help=f"BROAD trials folder (default {BROAD_DIR})"
    )
    args = ap.parse_args(argv)
    seconds = args.seconds or (70.0 if args.quick else 120.0)
    scenarios = foreign_gen.factor_matrix()
    if args.quick:
        scenarios = {k: scenarios[k] for k in QUICK_STREAMS}
    scenarios = {k: replace(s, duration_s=seconds) for k, s in scenarios.items()}
    trials = sorted(args.broad.glob("*.mat")) if args.broad.is_dir() else []
    if args.quick:
        trials = trials[:1]
    note = " (--quick: not results)" if args.quick else ""
    print(f"# Generalisation: every filter on data the project did not make{note}\n")
    print(
        f"Foreign streams (tests/foreign_gen.py, {seconds:g} s each, through CSV with the site's flags only):"
    )
    print(f"inclination RMS / azimuth RMS (deg, true north) after {args.settle:g} s. BROAD trials: the")
    print("benchmark's inclination RMSE / heading RMSE (deg) over its movement samples. Last column:")
    print("rss-ukf's inclination error over the better peer's (vqf, imufusion).\n")
    with tempfile.TemporaryDirectory() as tmp:
        rows = foreign_rows(scenarios, args.settle, Path(tmp))
    rows.update(broad_rows(trials, QUICK_BROAD_SECONDS if args.quick else None))
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
