"""The ``rssbench sweep`` and ``rssbench sweep-report`` subcommands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rssbench.errors import InputError


def _cmd_sweep(args: argparse.Namespace) -> int:
    from rssbench.sweep import load_sweep
    from rssbench.sweep_exec import run_sweep

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: {args.workers!r}, expected a whole number >= 1")
    if args.scheduler is not None and "://" not in args.scheduler:
        raise InputError(f"--scheduler: {args.scheduler!r}, expected an address such as tcp://HOST:8786")
    sweep = load_sweep(args.sweep)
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


def _cmd_sweep_report(args: argparse.Namespace) -> int:
    from rssbench.sweep_report import sweep_report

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
    ps.set_defaults(func=_cmd_sweep)

    pr = sub.add_parser("sweep-report", help="summary table and figures of a sweep's results")
    pr.add_argument("dir", help="the -o folder of rssbench sweep")
    pr.set_defaults(func=_cmd_sweep_report)
