"""The ``rssbench sweep`` and ``rssbench sweep-report`` subcommands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from rssbench.describe_cli import add_description_args, describe_line, description_from_args
from rssbench.errors import InputError

if TYPE_CHECKING:
    from rssbench.sim.tool import ToolDescription
    from rssbench.sweep.spec import Sweep

#: the choices of --metadata: :data:`rssbench.sweep.describe.METADATA`, written out so that building
#: the parser does not import the sweep engine (and numpy, issue 18); a test holds the two equal
METADATA = ("simulator", "user")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from rssbench.sweep.execute import run_sweep
    from rssbench.sweep.spec import load_sweep

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: {args.workers!r}, expected a whole number >= 1")
    if args.scheduler is not None and "://" not in args.scheduler:
        raise InputError(f"--scheduler: {args.scheduler!r}, expected an address such as tcp://HOST:8786")
    flags = description_from_args(args, None)  # the site flags and --tool, checked (no stream file)
    sweep = load_sweep(args.sweep, metadata=args.metadata, site=flags.site, tool=flags.tool)
    _print_description(sweep)
    summary = run_sweep(
        sweep,
        Path(args.out),
        workers=args.workers,
        scheduler=args.scheduler,
        retry_failed=args.retry_failed,
        progress=not args.no_progress,
    )
    print(summary.line())
    print(f"results in {Path(args.out) / 'results'}/ (rssbench sweep-report {args.out})")
    if summary.lost:
        print(
            f"rssbench: {summary.lost} runs lost with a worker process that died: rerun to run them",
            file=sys.stderr,
        )
        return 1
    return 0


def _print_description(sweep: Sweep) -> None:
    """Say on stderr what the filters are given, for the base scenario.

    The line ``rssbench filter`` prints (:func:`rssbench.describe_cli.describe_line`: the site and
    tool used, what is not given, what rss-ukf estimates itself), then a note of what a given tool
    states that the simulated sensor does not have (the filters get the tool's values).
    """
    from rssbench.sim.describe import Description
    from rssbench.sim.mujoco_sim import BhaSimulator
    from rssbench.sim.scenario import scenario_from_dict
    from rssbench.sweep.describe import resolve_run, sensor_facts, tool_mismatches

    d = sweep.describe
    world, site = resolve_run(d, sweep.base, f"{sweep.source}: base")
    sim_meta = BhaSimulator(scenario_from_dict(world, f"{sweep.source}: base")).meta()
    stream_meta = {"source": "a plain log"} if d.metadata == "user" else sim_meta
    varied = d.metadata == "user" and any(k.startswith("site.") for k in sweep.keys)
    each = "; the base scenario, each run its own site" if varied else ""
    name = next((f for f in sweep.filters if f in ("rss-ukf", "rss-rts")), sweep.filters[0])
    describe_line(f"sweep (metadata = {d.metadata}{each})", Description(site, d.tool), stream_meta, name)
    _print_mismatches(d.tool, tool_mismatches(d.tool, sensor_facts(sim_meta, world)))


def _print_mismatches(tool: ToolDescription | None, differ: list[str]) -> None:
    """One note on stderr: the tool's values that the simulated sensor does not have, if any."""
    if tool is None or not differ:
        return
    print(
        f"rssbench sweep: note: tool {tool.name} states {'; '.join(differ)}: the filters are given "
        "the tool's values, the simulated sensor keeps its own",
        file=sys.stderr,
        flush=True,
    )


def _cmd_sweep_report(args: argparse.Namespace) -> int:
    from rssbench.sweep.report import sweep_report

    print(sweep_report(Path(args.dir)))
    print(f"report.md and figures written to {args.dir}/")
    return 0


def add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep`` and ``sweep-report`` to the top-level subcommands."""
    ps = sub.add_parser(
        "sweep",
        help="scenario sweep / Monte Carlo: simulate -> filter -> metrics per run, resumable Parquet table",
    )
    ps.add_argument("sweep", help="sweep file (TOML; see models/sweeps/example.toml)")
    ps.add_argument(
        "-o", "--out", required=True, help="output folder, required (rerun with the same one to resume)"
    )
    ps.add_argument("--workers", type=int, help="local worker processes (default: the machine's cores)")
    ps.add_argument(
        "--scheduler",
        help="a Dask scheduler address (tcp://HOST:PORT): run on that cluster "
        "(default: none: a local process pool)",
    )
    ps.add_argument("--retry-failed", action="store_true", help="resubmit the runs recorded as failed")
    ps.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    g = add_description_args(
        ps,
        "site and tool the filters are given, and the simulated world is set to (flags win over the "
        "sweep file's site, tool and metadata keys)",
    )
    g.add_argument(
        "--metadata",
        choices=METADATA,
        help="what the filters get: 'simulator', the stream with the simulator's full metadata, or "
        "'user', a plain log described only by the site and tool (default: the sweep file's, else "
        "simulator)",
    )
    ps.set_defaults(func=_cmd_sweep)

    pr = sub.add_parser("sweep-report", help="summary table and figures of a sweep's results")
    pr.add_argument("dir", help="the -o folder of rssbench sweep")
    pr.set_defaults(func=_cmd_sweep_report)
