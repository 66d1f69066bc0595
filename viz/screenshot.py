"""Pictures of the Rerun views for the README, made by the project itself.

    python -m rssbench.viz.screenshot [--scenario paper] [--duration 60] [--out docs/img]

Simulates the scenario in MuJoCo, runs a few filters, logs the run as ``rssbench demo --save``
does, serves the recording with Rerun's web viewer on 127.0.0.1 and photographs each tab asked
for with headless Chromium (:mod:`rssbench.viz.browser`). Needs the ``test`` extras and chromium.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from rssbench.filter.base import FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.scenario import load_scenario, with_overrides
from rssbench.viz.browser import screenshot_recording
from rssbench.viz.rerun_cli import open_recording
from rssbench.viz.rerun_session import RerunSession

#: tab name -> file name
TABS = {"Overview": "rerun_overview.png", "Attitude (Fig. 5)": "rerun_attitude.png"}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-f", "--filter", action="append", help="filters (default: raw, paper-ukf, rss-ukf)")
    ap.add_argument("--out", default="docs/img")
    args = ap.parse_args(argv)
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
            shot = screenshot_recording(rrd, out / name)
            print(f"{out / name}: {tab!r} after {shot.seconds:.0f} s, {shot.distinct_colors} colours")


if __name__ == "__main__":
    main()
