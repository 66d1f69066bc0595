"""Pictures of the Rerun views for the README, made by the project itself.

    python -m rssbench.viz.screenshot [--scenario paper] [--duration 60] [--out out/screenshots]
    python -m rssbench.viz.screenshot --docs          # update the README's docs/img/rerun_*.png

Simulates the scenario in MuJoCo, runs a few filters, logs the run as ``rssbench demo --save``
does, serves the recording with Rerun's web viewer on 127.0.0.1 and photographs each tab asked
for with headless Chromium (:mod:`rssbench.viz.browser`). Needs the ``test`` extras and chromium.
The pictures go to ``out/screenshots`` unless ``--docs`` (or ``--out``) says otherwise: the
tracked ``docs/img`` pictures are only rewritten when asked for.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

#: tab name -> file name
TABS = {"Overview": "rerun_overview.png", "Attitude (Fig. 5)": "rerun_attitude.png"}
DEFAULT_OUT = "out/screenshots"
DOCS_OUT = "docs/img"
#: the browser's viewport: tall enough for the Attitude tab's three plots and their legends
WIDTH, HEIGHT = 1600, 1100


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m rssbench.viz.screenshot",
        description=__doc__.splitlines()[0],
        epilog=f"Without --docs or --out the pictures are written to {DEFAULT_OUT}/; "
        f"--docs overwrites the tracked {DOCS_OUT}/rerun_*.png the README shows.",
    )
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-f", "--filter", action="append", help="filters (default: raw, paper-ukf, rss-ukf)")
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--out", default=None, help=f"output folder (default: {DEFAULT_OUT})")
    where.add_argument(
        "--docs", action="store_true", help=f"write into {DOCS_OUT}/, replacing the README's pictures"
    )
    ap.add_argument("--width", type=int, default=WIDTH, help=f"viewport width in pixels (default {WIDTH})")
    ap.add_argument(
        "--height", type=int, default=HEIGHT, help=f"viewport height in pixels (default {HEIGHT})"
    )
    args = ap.parse_args(argv)
    args.out = DOCS_OUT if args.docs else (args.out or DEFAULT_OUT)
    return args


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.registry import make_filter
    from rssbench.sim.mujoco_sim import BhaSimulator
    from rssbench.sim.scenario import load_scenario, with_overrides
    from rssbench.viz.browser import screenshot_recording
    from rssbench.viz.rerun_cli import open_recording
    from rssbench.viz.rerun_session import RerunSession

    s = with_overrides(load_scenario(args.scenario), duration_s=args.duration, seed=args.seed)
    sim = BhaSimulator(s)
    stream = sim.simulate()
    cfg = FilterConfig.from_stream(stream)
    results = {n: make_filter(n, cfg).run(stream) for n in args.filter or ("raw", "paper-ukf", "rss-ukf")}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="rssbench-shot-") as tmp:
        for tab, name in TABS.items():
            rrd = Path(tmp) / f"{name}.rrd"
            ns = argparse.Namespace(
                save=str(rrd), spawn=False, serve=False, connect=False, stdout=False, url=None
            )
            session = RerunSession(open_recording(ns), active_tab=tab)
            session.log_run(s.name, stream, results, sim.model)
            session.close()
            shot = screenshot_recording(
                rrd, out / name, width=args.width, height=args.height, until_stable=True, timeout_s=240.0
            )
            print(f"{out / name}: {tab!r} after {shot.seconds:.0f} s, {shot.distinct_colors} colours")


if __name__ == "__main__":
    main()
