"""The ``rssbench`` command line: one entry point, subcommands.

Every user error is one line on stderr (``rssbench: error: ...``) and exit status 2, never a
traceback.

Building the parser imports no numpy, scipy, MuJoCo, Rerun, matplotlib, Dask, pyarrow, numba or
python-can (issue 18: ``--help`` and ``--list`` start in a fraction of a second): each command
imports what it uses inside its function, and ``tests/test_startup_imports.py`` pins that.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

from rssbench import __version__
from rssbench.describe_cli import add_description_args, describe_line, description_from_args, stream_channels
from rssbench.errors import InputError
from rssbench.filter.registry import DEFAULT_FILTER
from rssbench.hil_cli import add_hil_parser
from rssbench.sweep_cli import add_sweep_parser
from rssbench.viz.rerun_cli import add_rerun_args


def _finite(flag: str, value: float) -> None:
    if not math.isfinite(value):
        raise InputError(f"{flag}: {value!r}, expected a finite number")


def _progress():
    """Progress lines on stderr with the elapsed time (stdout keeps only the results)."""
    t0 = time.perf_counter()

    def report(message: str) -> None:
        print(f"[{time.perf_counter() - t0:5.1f} s] {message}", file=sys.stderr, flush=True)

    return report


def _rerun(args: argparse.Namespace, command: str):
    """The Rerun session the viewer flags ask for, as a context manager (None inside without a flag:
    then Rerun is not even imported)."""
    from rssbench.viz.rerun_cli import wants_rerun

    if not wants_rerun(args):
        return contextlib.nullcontext(None)
    from rssbench.viz.rerun_session import session_from_args

    return session_from_args(args, command)


def _cmd_paper(args: argparse.Namespace) -> int:
    from rssbench.paper import run_paper

    _finite("--duration", args.duration)
    _finite("--settle", args.settle)
    if args.settle < 0:
        raise InputError(f"--settle: {args.settle!r}, expected >= 0 seconds")
    if not args.duration > args.settle:
        raise InputError(
            f"--duration: {args.duration!r}, expected more than the settle time {args.settle!r} s"
        )
    from rssbench.filter.interface.output import check_output_folder

    check_output_folder(args.out)
    with _rerun(args, "paper") as rerun:
        table = run_paper(
            Path(args.out),
            duration_s=args.duration,
            seed=args.seed,
            settle_s=args.settle,
            progress=_progress(),
            on_run=None if rerun is None else rerun.log_run,
        )
        print(table)  # before --serve waits for Ctrl-C
    print(f"table and figures written to {args.out}/")
    return 0


def _cmd_filter(args: argparse.Namespace) -> int:
    # Every input is checked before a filter's module is imported: the registry is lazy, and the
    # compiled filters' modules (numba and its kernels) load only in make_filter, after the checks.
    # --list needs the registry alone (no numpy, no pyarrow: issue 18).
    from rssbench.filter.registry import FILTERS, check_filter_name, make_filter

    if args.list:
        width = max(len(n) for n in FILTERS)
        for e in FILTERS.entries():
            default = "  (the default)" if e.name == DEFAULT_FILTER else ""
            print(f"{e.name:<{width}}  {e.summary}{default}{e.memory_note()}")
        return 0
    if args.stream is None or args.out is None:
        raise InputError("filter: expected STREAM and -o OUT (or --list)")
    import numpy as np

    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.interface.output import check_output_path, write_attitude
    from rssbench.sim.stream import Quality
    from rssbench.sim.streamio import read_stream

    entry = check_filter_name(args.filter)  # an unknown name fails before the file is read
    check_output_path(args.out, inputs=[args.stream])
    described = description_from_args(args, args.stream)  # flags, --tool, the sidecar: checked
    if entry.chunked:
        return _filter_chunked(args, described)
    _check_rows(args.stream, entry)
    raw = read_stream(args.stream)
    stream = described.apply(raw)
    describe_line("filter", described, raw.meta, args.filter, stream_channels(raw))
    cfg = FilterConfig.from_stream(stream)
    _warn_alias(stream, cfg.dt_s)
    filt = make_filter(args.filter, cfg)
    _compile_note(args.filter)
    att = filt.run(stream)
    if stream.mag_nT is None:
        att.meta["north"] = "none"  # no magnetometer: the azimuth refers to no north
    path = write_attitude(att, args.out)
    no_mag = int(np.count_nonzero(att.quality & Quality.NO_MAGNETOMETER))
    note = _azimuth_note(att.meta["north"], no_mag, len(att))
    print(f"{args.filter}: {len(att)} samples -> {path} ({note})")
    _warn_unusable(args.filter, _flag_counts(att.quality, att.q_nb), len(att))
    return 0


#: the flags that can keep a filter from ever starting, by ``Quality`` name (named, not imported:
#: the command line imports numpy only in the commands)
_UNUSABLE_FLAGS = {"missing or dead": "MISSING", "saturated": "SATURATED", "a gap": "GAP"}
_PLACEHOLDER = -1  #: the count of rows that are the placeholder, beside the flags' counts


def _flag_counts(quality, q_nb) -> dict[int, int]:
    """How many rows carry each flag that can keep a filter from ever starting, and how many are
    the placeholder itself: flagged settling with the identity attitude (``q_nb`` 1, 0, 0, 0:
    inclination, azimuth and toolface 0) that the guard and rss-ukf give before any estimate (a
    peer's own settling rows are estimates, and are not counted)."""
    import numpy as np

    from rssbench.sim.stream import Quality

    counts = {int(Quality[f]): int(np.count_nonzero(quality & Quality[f])) for f in _UNUSABLE_FLAGS.values()}
    identity = np.all(np.asarray(q_nb) == np.array([1.0, 0.0, 0.0, 0.0]), axis=1)
    counts[_PLACEHOLDER] = int(np.count_nonzero(identity & (quality & Quality.SETTLING != 0)))
    return counts


def _warn_unusable(name: str, counts: dict[int, int], rows: int) -> None:
    """One line on stderr when no row of the output is an estimate (every one the settling
    placeholder), with the flags that say why."""
    if rows == 0 or counts.get(_PLACEHOLDER, 0) < rows:
        return
    from rssbench.sim.stream import Quality

    flags = {f"{label} ({int(Quality[f])})": int(Quality[f]) for label, f in _UNUSABLE_FLAGS.items()}
    why = ", ".join(f"{label} on {counts[f]:,}" for label, f in flags.items() if counts.get(f))
    flagged = f"; flagged {why}" if why else ""
    print(
        f"rssbench: warning: {name}: no sample gave an estimate: all {rows:,} rows are the settling "
        f"placeholder (inclination, azimuth and toolface 0, flagged {int(Quality.SETTLING)}){flagged}",
        file=sys.stderr,
    )


def _check_rows(path: str, entry) -> None:
    """Refuse, with one line and before reading it, a file too long for a filter that holds
    the whole stream in memory (``FilterEntry.max_rows``: the smoother)."""
    from rssbench.sim.streamio import count_rows

    if entry.max_rows is not None and (n := count_rows(path)) > entry.max_rows:
        raise InputError(
            f"{path}: {n:,} samples, expected at most {entry.max_rows:,} for {entry.name} (it holds the "
            "whole stream in memory, about 1 KB a sample): cut the file, or use a chunked filter (rss-ukf)"
        )


def _azimuth_note(north: str, no_mag: int, n: int) -> str:
    """What the console says about the azimuth: its north, or that it is unknown (no
    magnetometer: flagged 8 with sigma 180 deg) on every sample or on some."""
    if north == "none" or (n and no_mag == n):
        return "azimuth: unknown (no magnetometer)"
    note = f"azimuth: {north} north"
    if no_mag:
        note += f"; unknown (no magnetometer, quality 8) on {no_mag} samples"
    return note


def _filter_chunked(args: argparse.Namespace, described) -> int:
    """A filter over the file chunk by chunk (memory constant in the file's length): the
    state carries over (``run_into``), so the output equals a one-shot run. The nominal sample interval
    (and, without site data, gravity) come from the first chunk (65,536 samples), which is read
    and checked before the filter (and so numba) is loaded. A bad row further on stops the run
    with its one-line error and removes the partial output file.

    Only the sensor columns are read (no filter reads the truth). The next chunk is read, and the
    last one written, by threads beside the filter (``ReadAhead``, ``AttitudeWriter(background=
    True)``): the same chunks in the same order, the same file."""
    import itertools

    import numpy as np

    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.interface.output import AttitudeWriter
    from rssbench.filter.kernels.rows import O_Q, O_QUAL, O_SIZE
    from rssbench.filter.registry import make_filter
    from rssbench.sim import streamio
    from rssbench.sim.stream import Quality

    raw_chunks = streamio.iter_stream(args.stream, rows=streamio.CHUNK_ROWS, columns=streamio.SENSOR_COLUMNS)
    raw_first = next(raw_chunks)
    first = described.apply(raw_first)  # tool axes and the resolved site, chunk by chunk
    with streamio.ReadAhead(raw_chunks) as ahead:  # the second chunk read while numba loads
        chunks = (described.apply(c) for c in ahead)
        describe_line("filter", described, raw_first.meta, args.filter, stream_channels(raw_first))
        cfg = FilterConfig.from_stream(first)
        _warn_alias(first, cfg.dt_s)
        filt = make_filter(args.filter, cfg)
        _compile_note(args.filter)
        filt.reset()
        meta = filt.output_meta()
        if first.mag_nT is None:
            meta["north"] = "none"  # no magnetometer: the azimuth refers to no north
        report, last = _progress(), time.perf_counter()
        no_mag = 0
        counts: dict[int, int] = {}
        out = AttitudeWriter(args.out, background=True)
        with out:  # written to a partial file, moved onto the output only when complete
            buffer = np.empty((len(first), O_SIZE))  # one output buffer, reused chunk after chunk
            for chunk in itertools.chain([first], chunks):
                if len(chunk) > len(buffer):
                    buffer = np.empty((len(chunk), O_SIZE))
                rows = buffer[: len(chunk)]
                filt.run_into(chunk, rows)  # the state carries over: the chunks' rows are the stream's
                out.write_rows(rows, meta)  # copied out: the buffer is free again (quality checked)
                quality = rows[:, O_QUAL].astype(np.uint16)
                no_mag += int(np.count_nonzero(quality & Quality.NO_MAGNETOMETER))
                for f, c in _flag_counts(quality, rows[:, O_Q : O_Q + 4]).items():
                    counts[f] = counts.get(f, 0) + c
                if time.perf_counter() - last > 2.0:  # long files: a line every few seconds
                    report(f"{args.filter}: {out.rows:,} samples filtered")
                    last = time.perf_counter()
    note = _azimuth_note(meta["north"], no_mag, out.rows)
    print(f"{args.filter}: {out.rows} samples -> {out.path} ({note})")
    _warn_unusable(args.filter, counts, out.rows)
    return 0


#: the compiled filters' main kernel (what a cold cache compiles first)
_KERNELS = {
    "rss-ukf": ("rssbench.filter.kernels.rss", "rss_run"),
    "rss-rts": ("rssbench.filter.kernels.rss", "rss_run_record"),
    "paper-ukf": ("rssbench.filter.kernels.paper", "paper_run"),
    "white-ukf": ("rssbench.filter.kernels.paper", "paper_run"),
}


def _compile_note(*names: str) -> None:
    """One line on stderr when a compiled filter's kernel is not in numba's cache yet: the
    first run compiles it (about a minute), which would otherwise look like a hang."""
    import importlib

    wanted = [_KERNELS[n] for n in names if n in _KERNELS]
    kernels = [getattr(importlib.import_module(m), f) for m, f in wanted]
    if not kernels:
        return
    from rssbench.filter.kernels.jitcache import COMPILE_NOTE, cold

    if cold(*kernels):
        print(COMPILE_NOTE, file=sys.stderr, flush=True)


def _warn_alias(stream, dt_s: float) -> None:
    """Warnings on stderr: the bit's mesh vibration aliasing at the stream's sample rate, and
    readings that contradict the data contract's units and conventions or the given site
    (``stream_warnings``; of a chunked file, its first chunk)."""
    from rssbench.filter.interface.checks import stream_warnings

    source = stream.meta.get("source", "stream")
    for w in stream_warnings(stream, 1.0 / dt_s):
        print(f"rssbench: warning: {source}: {w}", file=sys.stderr)


def _scenario(args: argparse.Namespace):
    from rssbench.sim.scenario import load_scenario, with_overrides

    if args.duration is not None:
        _finite("--duration", args.duration)
    return with_overrides(load_scenario(args.scenario), duration_s=args.duration, seed=args.seed)


def _cmd_sim(args: argparse.Namespace) -> int:
    from rssbench.sim.scenario import builtin_description, builtin_names

    if args.list:
        for name in builtin_names():
            print(f"{name:<26}  {builtin_description(name)}")
        return 0
    if args.scenario is None or args.out is None:
        raise InputError("sim: expected SCENARIO and -o DIR (or --list)")
    from rssbench.filter.interface.output import check_output_folder
    from rssbench.simulate import simulate_to_file

    s = _scenario(args)
    check_output_folder(args.out)
    with _rerun(args, "sim") as rerun:
        run = simulate_to_file(s, Path(args.out), args.format, keep=rerun is not None)
        if rerun is not None:
            rerun.log_run(s.name, run.stream, {}, run.simulator.model)
    path = run.path
    print(f"{s.name}: {s.duration_s:g} s simulated -> {path} (+ {Path(args.out) / 'scenario.toml'})")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from rssbench.filter.interface.output import check_output_folder
    from rssbench.simulate import run_demo
    from rssbench.viz.rerun_cli import wants_rerun

    s = _scenario(args)
    check_output_folder(args.out)
    _compile_note("paper-ukf", "rss-ukf")  # the demo runs every filter
    saved = None
    if not wants_rerun(args) and not args.no_rrd:
        # The demo's recording is part of its output: OUT/demo.rrd (open it with `rerun FILE`).
        saved = Path(args.out) / "demo.rrd"
        saved.parent.mkdir(parents=True, exist_ok=True)
        args.save = str(saved)
    with _rerun(args, "demo") as rerun:
        print(run_demo(s, Path(args.out), on_run=None if rerun is None else rerun.log_run))
    extra = f"; recording {saved} (open it with: rerun {saved})" if saved else ""
    print(f"stream, scenario, table and figures written to {args.out}/{extra}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from rssbench.compare import compare, prepare_compare

    if args.duration is not None:
        _finite("--duration", args.duration)
    if args.settle is not None and not (math.isfinite(args.settle) and args.settle >= 0):
        raise InputError(f"--settle: {args.settle!r}, expected >= 0 seconds")
    # Every input (files, scenarios, filter names, the folder) checked before anything runs.
    plan = prepare_compare(
        args.inputs, args.filter, Path(args.out), args.duration, args.seed,
        describe=lambda path: description_from_args(args, path),
    )  # fmt: skip
    with _rerun(args, "compare") as rerun:
        text = compare(plan, args.settle, None if rerun is None else rerun.log_run)
        print(text)
    print(f"compare.md, compare.csv and figures written to {args.out}/")
    return 0


def _cmd_compile(args: argparse.Namespace) -> int:
    from rssbench.filter.kernels import jitcache
    from rssbench.filter.kernels.warmup import compile_kernels

    where = jitcache.CACHE_DIR or "nowhere writable: in memory, for this process only"
    print(f"compiling the filter kernels into numba's cache, {where} (about a minute, once)")
    for name, seconds in compile_kernels().items():
        print(f"  {name}: {seconds:.2f} s")
    # the simulator's per-block passes (sim/ribs.py, sim/mujoco_sim.py) compile on their first
    # block: a fifth of a second of a steering scenario runs each of them
    import time

    from rssbench.sim.mujoco_sim import BhaSimulator
    from rssbench.sim.scenario import load_scenario, with_overrides

    t0 = time.perf_counter()
    BhaSimulator(with_overrides(load_scenario("rotating-150rpm-steering"), duration_s=0.2)).simulate()
    print(f"  simulator: {time.perf_counter() - t0:.2f} s")
    print("done: later processes load the cached code")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rssbench",
        description="rssbench: a physics test bench and CAN hardware-in-the-loop interface for the attitude "
        "measurement of push-the-bit rotary steerable tools",
    )
    p.add_argument("--version", action="version", version=f"rssbench {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    pp = sub.add_parser("paper", help="reproduce the paper's experiment (Fig. 4, Fig. 5) and print its table")
    pp.add_argument("-o", "--out", default="out/paper", help="output folder (default: out/paper)")
    pp.add_argument("--duration", type=float, default=180.0, help="simulated seconds (default: 180)")
    pp.add_argument(
        "--settle", type=float, default=60.0, help="seconds excluded from the errors (default: 60)"
    )
    pp.add_argument("--seed", type=int, default=0, help="seed of the simulated sensor noise (default: 0)")
    add_rerun_args(pp)
    pp.set_defaults(func=_cmd_paper)

    pd = sub.add_parser("demo", help="simulate a scenario in MuJoCo, run every filter: table, figures, .rrd")
    pd.add_argument("--scenario", default="paper", help="built-in name or TOML file (default: paper)")
    pd.add_argument("-o", "--out", default="out/demo", help="output folder (default: out/demo)")
    pd.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    pd.add_argument("--seed", type=int, help="random seed of the simulation (default: the scenario's)")
    pd.add_argument(
        "--no-rrd",
        action="store_true",
        help="no OUT/demo.rrd (default: written when no viewer flag is given)",
    )
    add_rerun_args(pd)
    pd.set_defaults(func=_cmd_demo)

    ps = sub.add_parser(
        "sim", help="simulate a scenario in MuJoCo; writes the stream and the resolved scenario"
    )
    ps.add_argument("scenario", nargs="?", help="built-in scenario name (see --list) or a TOML file")
    ps.add_argument("-o", "--out", help="output folder (no default: required with SCENARIO)")
    ps.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    ps.add_argument("--seed", type=int, help="random seed of the simulation (default: the scenario's)")
    ps.add_argument(
        "--format",
        choices=("parquet", "csv"),
        default="parquet",
        help="stream file format: OUT/stream.parquet or OUT/stream.csv (default: parquet)",
    )
    ps.add_argument("--list", action="store_true", help="list the built-in scenarios")
    add_rerun_args(ps)
    ps.set_defaults(func=_cmd_sim)

    pc = sub.add_parser("compare", help="every filter against the truth: Markdown table, CSV, PNG figures")
    pc.add_argument(
        "inputs", nargs="+", help="scenarios (built-in names or TOML) and/or stream files with truth"
    )
    pc.add_argument(
        "-f", "--filter", action="append", help="a filter to run (repeatable; default: every registered one)"
    )
    pc.add_argument("-o", "--out", default="out/compare", help="output folder (default: out/compare)")
    pc.add_argument(
        "--settle",
        type=float,
        help="seconds excluded from the errors (default: a third of each input, <= 60)",
    )
    pc.add_argument(
        "--duration", type=float, help="simulated seconds for scenarios (default: the scenario's)"
    )
    pc.add_argument(
        "--seed", type=int, help="random seed for scenarios (default: the scenario's; files: unused)"
    )
    add_description_args(pc)
    add_rerun_args(pc)
    pc.set_defaults(func=_cmd_compare)

    pf = sub.add_parser("filter", help="run one filter on a stream file (CSV or Parquet)")
    pf.add_argument("stream", nargs="?", help="stream file (.csv or .parquet)")
    pf.add_argument(
        "-f",
        "--filter",
        default=DEFAULT_FILTER,
        help=f"filter name, see --list (default: {DEFAULT_FILTER}, the most accurate causal filter; "
        "rss-rts smooths a logged stream further)",
    )
    pf.add_argument("-o", "--out", help="output file, .csv or .parquet (no default: required)")
    pf.add_argument("--list", action="store_true", help="list the registered filters")
    add_description_args(pf)
    pf.set_defaults(func=_cmd_filter)
    pk = sub.add_parser(
        "compile", help="compile the filter kernels into numba's cache once (about a minute, then cached)"
    )
    pk.set_defaults(func=_cmd_compile)
    add_hil_parser(sub)
    add_sweep_parser(sub)
    return p


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM takes Ctrl-C's path: every clean-up a KeyboardInterrupt runs (the served viewer
    stopped, a partial output removed) runs for ``kill`` too."""
    raise KeyboardInterrupt


def _printable_char(c: str) -> str:
    if c == "\ufffd":  # what an undecodable byte became
        return "?"
    if c.isprintable():
        return c
    return f"\\x{ord(c):02x}" if ord(c) < 256 else f"\\u{ord(c):04x}"


def printable(text: str, limit: int = 300) -> str:
    """``text`` as one printable line: control characters and undecodable bytes (a binary file's
    content echoed by a parser) escaped, and cut at ``limit`` characters."""
    out = "".join(_printable_char(c) for c in text)
    return out if len(out) <= limit else out[: limit - 3] + "..."


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """A Python warning as one line on stderr, as the errors are (no source line, no path)."""
    return f"rssbench: warning: {category.__name__}: {printable(str(message))}\n"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    format_warning, warnings.formatwarning = warnings.formatwarning, _one_line_warning
    try:
        return int(args.func(args))
    except InputError as exc:
        print(f"rssbench: error: {printable(str(exc), limit=1000)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rssbench: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.formatwarning = format_warning
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
