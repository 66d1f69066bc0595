"""The reliability table of issue 16 ("Done means"): many bad inputs tried, each outcome counted.

    python benchmarks/reliability.py [--quick] [--strict-stderr] [--doc docs/reliability.md]

The project promises that every command either succeeds with a correct output, or exits non-zero
with ONE line on stderr naming the file, field or value (no traceback), and that no data is lost:
the input is never overwritten and no partial output that looks complete is left behind. The
filters promise never a NaN inclination, azimuth or toolface, and a non-zero ``quality`` on every
sample that is not nominal. Each trial runs ``rssbench.cli.main`` in this process (in its own
temporary folder) and is counted as exactly one of:

**clean**
    exit 0 and a correct output: the output reads back with one row per input row, finite
    ``inc_deg``, ``azi_deg`` and ``tf_deg`` on every row, and ``quality != 0`` on every input row
    that is not nominal (computed here from the input arrays, independently of the project: a
    non-finite value or one beyond :data:`PHYSICAL_LIMITS` in a channel the filter uses, a
    magnetometer under :data:`MIN_FIELD_NT`, a time step over ``GAP_FACTOR`` median steps); or a
    non-zero exit with one ``rssbench: error: ...`` line on stderr and the output folder exactly
    as it was (no output file, no ``*.partial*`` file, an older output untouched). The one
    ``rssbench <command>: site: ...`` line the commands print before they filter, progress bars
    and ``rssbench: warning:`` lines are not counted as lines of the error (``--strict-stderr``
    counts every non-empty line);
**traceback**
    an exception other than ``SystemExit`` escaped ``main`` (``SystemExit``'s code is the exit
    status);
**wrong**
    anything else: the input file changed (data lost), an output with a NaN angle, a missing or
    extra row or an unflagged bad sample, a left-over partial or incomplete output, or a refusal
    that is not one line.

The categories: stream values x every registered filter; reader-level bad files (rss-ukf, raw and
the one-shot reader of rss-rts); output paths (rss-ukf); damaged scenario files (``rssbench sim``).
The script always exits 0 (it is a benchmark): the counts say how far the goal is.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import importlib
import io
import os
import re
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import tomli_w
from numpy.typing import NDArray

from rssbench.cli import main as rssbench_main
from rssbench.filter.interface.guard import MIN_FIELD_NT, PHYSICAL_LIMITS
from rssbench.filter.registry import FILTERS
from rssbench.sim.scenario import builtin_names, load_scenario, scenario_to_dict
from rssbench.sim.stream import GAP_FACTOR, SensorStream
from rssbench.sim.streamio import ACCEL, GYRO, MAG, write_stream

ROOT = Path(__file__).resolve().parents[1]
COMMAND = "python benchmarks/reliability.py"
GOAL = "goal: 0 tracebacks, 0 wrong (data lost or unflagged)"
GRAVITY = "9.7975"  # the independent generator's g (tests/foreign_gen.py)
Array = NDArray[np.float64]
Mask = NDArray[np.bool_]
Snapshot = dict[str, str]

CATEGORIES = {
    "values": "stream values x filters",
    "reader": "reader-level bad files",
    "paths": "output paths",
    "scenarios": "scenarios (rssbench sim)",
}
ANGLES = ("inc_deg", "azi_deg", "tf_deg")
#: stderr lines that are not part of an error message: the commands' "what I used" line before
#: they filter, tqdm's progress bars and one-line warnings
_INFO = re.compile(r"^(rssbench [a-z-]+: site: |rssbench: warning: |\[ *\d+\.\d s\] |.*\d+%\|)")


# --- the base stream ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Columns:
    """A stream's arrays as this script damages them (``None``: the channel's columns absent)."""

    t: Array
    accel: Array
    mag: Array | None
    gyro: Array | None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def channel(self, key: str) -> Array | None:
        return {"accel": self.accel, "mag": self.mag, "gyro": self.gyro}[key]

    def copy(self) -> Columns:
        def c(x: Array | None) -> Array | None:
            return None if x is None else x.copy()

        return Columns(self.t.copy(), self.accel.copy(), c(self.mag), c(self.gyro))

    def rows(self, sl: slice) -> Columns:
        def r(x: Array | None) -> Array | None:
            return None if x is None else x[sl].copy()

        return Columns(self.t[sl].copy(), self.accel[sl].copy(), r(self.mag), r(self.gyro))

    def stream(self) -> SensorStream:
        return SensorStream(t_s=self.t, accel_mps2=self.accel, mag_nT=self.mag, gyro_rps=self.gyro)

    def table(self) -> pa.Table:
        """The interchange columns as an Arrow table, whatever the values (no checks)."""
        cols = {"t_s": self.t}
        for names, x in zip((ACCEL, MAG, GYRO), (self.accel, self.mag, self.gyro), strict=True):
            if x is not None:
                cols.update(zip(names, x.T, strict=True))
        return pa.table(cols)


def base_columns(seconds: float = 3.0) -> Columns:
    """300 samples at 100 Hz of the independent generator (tests/foreign_gen.py: numpy and scipy
    only, not the project's simulator)."""
    tests = str(ROOT / "tests")
    if tests not in sys.path:
        sys.path.insert(0, tests)
    fg = importlib.import_module("foreign_gen")
    cols = fg.generate(replace(fg.baseline(), duration_s=seconds))

    def triple(names: Sequence[str]) -> Array:
        return np.column_stack([cols[k] for k in names])

    return Columns(cols["t_s"], triple(fg.ACCEL), triple(fg.MAG), triple(fg.GYRO))


def tiled(cols: Columns, n: int) -> Columns:
    """``cols`` repeated to ``n`` rows, time running on at the same step."""
    reps = -(-n // len(cols))
    dt = float(np.median(np.diff(cols.t)))

    def tile(x: Array | None) -> Array | None:
        return None if x is None else np.tile(x, (reps, 1))[:n]

    return Columns(np.arange(n) * dt, tile(cols.accel), tile(cols.mag), tile(cols.gyro))


# --- what must be flagged ------------------------------------------------------------------------


def not_nominal(cols: Columns, channels: Sequence[str]) -> dict[str, Mask]:
    """The input rows a filter using ``channels`` must flag, by reason (computed from the arrays
    alone, with the project's published limits)."""
    n = len(cols)
    out: dict[str, Mask] = {}
    with np.errstate(all="ignore"):
        for key in channels:
            x = cols.channel(key)
            if x is None:
                continue
            out[f"non-finite {key}"] = ~np.all(np.isfinite(x), axis=1)
            out[f"{key} beyond {PHYSICAL_LIMITS[key]:g}"] = np.any(np.abs(x) > PHYSICAL_LIMITS[key], axis=1)
            if key == "mag":
                out[f"|mag| < {MIN_FIELD_NT:g} nT"] = np.sqrt(np.sum(x * x, axis=1)) < MIN_FIELD_NT
        if n >= 2:
            dt = np.diff(cols.t, prepend=cols.t[0])
            out[f"time step > {GAP_FACTOR:g} median steps"] = dt > GAP_FACTOR * np.median(np.diff(cols.t))
    return out


# --- running a command ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """One in-process command: its exit status (None: an exception escaped), output and error."""

    rc: int | None
    stdout: str = ""
    stderr: str = ""
    error: str | None = None  #: the exception that escaped ``main``, with where it was raised


def _where(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if str(ROOT) in f.filename or "rssbench" in f.filename]
    last = (ours or frames)[-1:] if frames else []
    return "".join(f" (at {Path(f.filename).name}:{f.lineno} in {f.name})" for f in last)


def run_cli(argv: Sequence[str]) -> Run:
    """``rssbench ARGV`` in this process, stdout and stderr captured; warnings shown as a fresh
    process would (each once)."""
    out, err = io.StringIO(), io.StringIO()
    rc: int | None = None
    error = None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), warnings.catch_warnings():
        warnings.simplefilter("default")
        try:
            rc = int(rssbench_main(list(argv)))
        except SystemExit as exc:
            if isinstance(exc.code, str):
                print(exc.code, file=sys.stderr)
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except Exception as exc:
            first = (str(exc).strip().splitlines() or [""])[0][:300]
            error = f"{type(exc).__name__}: {first}{_where(exc)}"
    return Run(rc, out.getvalue(), err.getvalue(), error)


def outcome(run: Run) -> str:
    """One line on what a command did: its exit and its error line (or its first stdout line)."""
    if run.error is not None:
        return f"exception {run.error}"
    lines = error_lines(run.stderr) if run.rc else run.stdout.strip().splitlines()
    return f"exit {run.rc}: {(lines or [''])[-1 if run.rc else 0][:220]}"


# --- the classifier ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Verdict:
    kind: str  #: "clean", "traceback" or "wrong"
    why: str = ""
    detail: str = ""  #: what the command did (``--all`` lists it for every trial)


CLEAN = Verdict("clean")


def file_hash(path: Path) -> str:
    """What a path holds: a file's SHA-256, a link's target, or that it is a folder."""
    if path.is_symlink():
        return f"link -> {os.readlink(path)}"
    if path.is_dir():
        return "folder"
    return hashlib.sha256(path.read_bytes()).hexdigest()


def snapshot(folder: Path) -> Snapshot:
    """Every entry of ``folder`` (hidden ones too) and what it holds; {} for no folder."""
    if not folder.is_dir():
        return {}
    return {name: file_hash(folder / name) for name in sorted(os.listdir(folder))}


def error_lines(stderr: str, strict: bool = False) -> list[str]:
    """The non-empty stderr lines that make up an error message (see the module)."""
    lines = [ln.strip() for ln in re.split(r"[\r\n]+", stderr) if ln.strip()]
    return lines if strict else [ln for ln in lines if not _INFO.match(ln)]


def judge_refusal(run: Run, strict: bool = False) -> str | None:
    """Why a non-zero exit is not a clean refusal, or None."""
    lines = error_lines(run.stderr, strict)
    if len(lines) != 1:
        shown = " / ".join(ln[:160] for ln in lines[:3]) or "nothing"
        return f"exit {run.rc} with {len(lines)} stderr lines: {shown}"
    if not strict and not lines[0].startswith("rssbench: error: "):
        return f"exit {run.rc}, stderr is not an error line: {lines[0][:200]}"
    return None


def judge_folder(before: Snapshot, after: Snapshot, output: Path | None) -> str | None:
    """Why the output folder is not as it must be, or None: unchanged but for ``output`` (None:
    nothing may change), and no partial file."""
    partial = [n for n in after if ".partial" in n]
    if partial:
        return f"partial file left: {partial[0]}"
    changed = sorted(n for n in set(before) | set(after) if before.get(n) != after.get(n))
    if output is not None and output.name in changed:
        changed.remove(output.name)
    if changed:
        what = "left or changed" if output is None else "changed besides the output"
        return f"output folder: {', '.join(changed)} {what}"
    return None


def read_output(path: Path) -> pa.Table:
    if path.suffix.lower() == ".csv":
        return pacsv.read_csv(path)
    return pq.read_table(path)


def judge_output(path: Path, rows: int, flags: Mapping[str, Mask]) -> str | None:
    """Why a filter's output file is not correct, or None: one row per input row, finite angles,
    ``quality != 0`` on every row of ``flags`` (reason -> rows that must be flagged)."""
    if not path.is_file():
        return f"exit 0 but no output file {path.name}"
    try:
        table = read_output(path)
    except (pa.ArrowException, OSError) as exc:
        return f"output unreadable: {str(exc).splitlines()[0][:200]}"
    missing = [c for c in (*ANGLES, "quality") if c not in table.column_names]
    if missing:
        return f"output lacks column {missing[0]}"
    if table.num_rows != rows:
        return f"{table.num_rows} output rows, expected {rows}"
    for name in ANGLES:
        x = table.column(name).to_numpy(zero_copy_only=False).astype(np.float64)
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            return f"{name} not finite on {bad.size} rows (first: row {bad[0]}, {x[bad[0]]!r})"
    quality = table.column("quality").to_numpy(zero_copy_only=False)
    for reason, mask in flags.items():
        unflagged = np.flatnonzero(np.asarray(mask) & (quality == 0))
        if unflagged.size:
            return f"{unflagged.size} rows with {reason} have quality 0 (first: row {unflagged[0]})"
    return None


def classify(
    run: Run, output: Path, before: Snapshot, expect: tuple[int, Mapping[str, Mask]] | None,
    input_changed: bool = False, strict: bool = False,
) -> Verdict:  # fmt: skip
    """The verdict on one filter run writing ``output``: ``before`` is its folder's snapshot
    before the run; ``expect`` the input's rows and the rows that must be flagged (None: no
    correct output exists, exit 0 is wrong)."""
    if run.error is not None:
        return Verdict("traceback", run.error)
    if input_changed:
        return Verdict("wrong", f"exit {run.rc} and the input file changed (data lost)")
    after = snapshot(output.parent)
    if run.rc == 0:
        if expect is None:
            return Verdict(
                "wrong", f"exit 0 on an input no correct output exists for: {run.stdout.strip()[:160]}"
            )
        why = judge_output(output, *expect) or judge_folder(before, after, output)
    else:
        why = judge_refusal(run, strict) or judge_folder(before, after, None)
    return Verdict("wrong", why) if why else CLEAN


def classify_sim(run: Run, out_dir: Path, strict: bool = False) -> Verdict:
    """The verdict on one ``rssbench sim``: exit 0 with a readable stream file of samples in
    ``out_dir``, or a clean refusal leaving no stream file (complete-looking or partial)."""
    if run.error is not None:
        return Verdict("traceback", run.error)
    streams = sorted(p for p in out_dir.glob("*") if p.name.startswith("stream.") or ".partial" in p.name)
    if run.rc != 0:
        why = judge_refusal(run, strict)
        if why is None and streams:
            rows = _rows(streams[0])
            why = f"exit {run.rc} but {streams[0].name} left ({rows} rows)"
        return Verdict("wrong", why) if why else CLEAN
    if not streams:
        return Verdict("wrong", "exit 0 but no stream file written")
    rows = _rows(streams[0])
    return CLEAN if isinstance(rows, int) and rows > 0 else Verdict("wrong", f"stream file: {rows}")


def _rows(path: Path) -> int | str:
    try:
        return read_output(path).num_rows
    except (pa.ArrowException, OSError) as exc:
        return f"unreadable ({str(exc).splitlines()[0][:120]})"


# --- the trials ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Trial:
    category: str
    case: str
    filter: str
    verdict: Verdict


def _filter_argv(src: Path, name: str, out: Path, gravity: bool) -> list[str]:
    return ["filter", str(src), "-f", name, "-o", str(out), *(["--gravity", GRAVITY] if gravity else [])]


def filter_trial(
    src: Path, name: str, out: Path, expect: Columns | None, gravity: bool = True, strict: bool = False
) -> Verdict:
    """``rssbench filter SRC -f NAME -o OUT`` judged: the input's hash, the output folder, the
    output against ``expect`` (the input's arrays; None: no correct output exists)."""
    before_in = file_hash(src) if src.is_file() else None
    before = snapshot(out.parent)
    run = run_cli(_filter_argv(src, name, out, gravity))
    changed = before_in is not None and (not src.is_file() or file_hash(src) != before_in)
    want = None if expect is None else (len(expect), not_nominal(expect, FILTERS[name].channels))
    return replace(classify(run, out, before, want, changed, strict), detail=outcome(run))


# 1. stream values x filters

Damage = Callable[[Columns], Columns]


def _set(**cells: tuple[tuple[int | slice, int | slice], float]) -> Damage:
    """Damage setting cells: ``channel=((rows, axes), value)``."""

    def damage(cols: Columns) -> Columns:
        c = cols.copy()
        for key, (index, value) in cells.items():
            c.channel(key)[index] = value
        return c

    return damage


def _nan_cells(cols: Columns) -> Columns:
    c = cols.copy()
    c.accel[50, 1], c.mag[60, 0], c.gyro[70, 2] = np.nan, np.nan, np.nan
    return c


def _inf_cells(cols: Columns) -> Columns:
    c = cols.copy()
    c.gyro[80, 0], c.accel[90, 2] = np.inf, -np.inf
    return c


def _time(change: Callable[[Array], None]) -> Damage:
    def damage(cols: Columns) -> Columns:
        c = cols.copy()
        change(c.t)
        return c

    return damage


def _shift(t: Array, seconds: float) -> None:
    t[150:] += seconds


def _tiny_step(t: Array) -> None:
    t[151] = t[150] + 1e-12


def _last_time(t: Array) -> None:
    t[-1] = 1e300


@dataclass(frozen=True)
class ValueCase:
    name: str
    damage: Damage
    formats: tuple[str, ...] = ("csv",)
    gravity: bool = True  #: pass --gravity (the cases about gravity do not)


BOTH = ("csv", "parquet")
VALUE_CASES = (
    ValueCase("nominal", lambda c: c),
    ValueCase("one cell 1e300", _set(accel=((150, 0), 1e300)), BOTH),
    ValueCase("one cell -1e300", _set(mag=((120, 2), -1e300))),
    ValueCase("NaN cells", _nan_cells, BOTH),
    ValueCase("inf cells", _inf_cells),
    ValueCase("magnetometer 1e9 nT", _set(mag=((slice(100, 110), slice(None)), 1e9))),
    ValueCase("gyro 1e6 rad/s", _set(gyro=((slice(100, 110), 2), 1e6))),
    ValueCase("magnetometer all zero", _set(mag=((slice(None), slice(None)), 0.0))),
    ValueCase("accelerometer all NaN", _set(accel=((slice(None), slice(None)), np.nan))),
    ValueCase(
        "accelerometer all NaN, no --gravity", _set(accel=((slice(None), slice(None)), np.nan)), gravity=False
    ),
    ValueCase("magnetometer all NaN", _set(mag=((slice(None), slice(None)), np.nan))),
    ValueCase("last time 1e300", _time(_last_time), BOTH),
    ValueCase("1-hour gap", _time(lambda t: _shift(t, 3600.0)), BOTH),
    ValueCase("5 s gap", _time(lambda t: _shift(t, 5.0))),
    ValueCase("time step 1e-12 s", _time(_tiny_step)),
    ValueCase("no magnetometer columns", lambda c: replace(c, mag=None), BOTH),
    ValueCase("no gyro columns", lambda c: replace(c, gyro=None)),
    ValueCase("one row", lambda c: c.rows(slice(0, 1))),
    ValueCase("two rows", lambda c: c.rows(slice(0, 2))),
    ValueCase(
        "accelerometer all zero, no --gravity", _set(accel=((slice(None), slice(None)), 0.0)), gravity=False
    ),
    # a logger's zeros before the sensor is up (with gravity given: they had reached the alignment)
    ValueCase("accelerometer zero for 1.5 s", _set(accel=((slice(0, 150), slice(None)), 0.0)), BOTH),
    ValueCase("accelerometer all zero", _set(accel=((slice(None), slice(None)), 0.0))),
    # a slow survey log: one sample every 5 s (longer than the filters' running means)
    ValueCase("one sample every 5 s", _time(lambda t: t.__imul__(500.0)), BOTH),
)
QUICK_CASES = ("nominal", "NaN cells", "1-hour gap")
QUICK_FILTERS = ("rss-ukf", "raw")


def value_trials(
    base: Columns, cases: Sequence[ValueCase], names: Sequence[str], strict: bool
) -> list[Trial]:
    trials = []
    for case in cases:
        cols = case.damage(base)
        for fmt in case.formats:
            label = f"{case.name} (.{fmt})" if len(case.formats) > 1 else case.name
            for name in names:
                with tempfile.TemporaryDirectory(prefix="reliability-") as tmp:
                    src, out = Path(tmp) / "in" / f"stream.{fmt}", Path(tmp) / "out" / f"attitude.{fmt}"
                    src.parent.mkdir()
                    out.parent.mkdir()
                    write_stream(cols.stream(), src)
                    verdict = filter_trial(src, name, out, cols, case.gravity, strict)
                trials.append(Trial(CATEGORIES["values"], label, name, verdict))
    return trials


# 2. reader-level bad files

Maker = Callable[[Path, Columns], Path]


def _csv_lines(folder: Path, cols: Columns) -> list[str]:
    path = write_stream(cols.stream(), folder / "tmp.csv")
    lines = path.read_text().splitlines()
    path.unlink()
    return lines


def _text_file(name: str, edit: Callable[[list[str]], list[str]]) -> Maker:
    def make(folder: Path, cols: Columns) -> Path:
        path = folder / name
        path.write_text("\n".join(edit(_csv_lines(folder, cols))) + "\n")
        return path

    return make


def _cell(lines: list[str], row: int, col: int, text: str) -> list[str]:
    cells = lines[row].split(",")
    cells[col] = text
    return [*lines[:row], ",".join(cells), *lines[row + 1 :]]


def _drop_column(lines: list[str], col: int) -> list[str]:
    return [",".join(c for i, c in enumerate(ln.split(",")) if i != col) for ln in lines]


def _repeat_column(lines: list[str], col: int) -> list[str]:
    return [f"{ln},{ln.split(',')[col]}" for ln in lines]


def _bytes_file(name: str, data: bytes) -> Maker:
    def make(folder: Path, cols: Columns) -> Path:
        path = folder / name
        path.write_bytes(data)
        return path

    return make


def _truncated_parquet(folder: Path, cols: Columns) -> Path:
    path = write_stream(cols.stream(), folder / "stream.parquet")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def _time_table(name: str, change: Callable[[Array], None]) -> Maker:
    """A file whose time column the stream type would refuse (written from an Arrow table)."""

    def make(folder: Path, cols: Columns) -> Path:
        c = cols.copy()
        change(c.t)
        path = folder / name
        table = c.table()
        if path.suffix == ".csv":
            pacsv.write_csv(table, path)
        else:
            pq.write_table(table, path)
        return path

    return make


def _repeat_time(t: Array) -> None:
    t[120] = t[118]


def _nan_time(t: Array) -> None:
    t[130] = np.nan


def _folder(folder: Path, cols: Columns) -> Path:
    path = folder / "stream.csv"
    path.mkdir()
    return path


def _no_file(folder: Path, cols: Columns) -> Path:
    return folder / "missing.csv"


def _with_text_cell(cols: Columns) -> Columns:
    c = cols.copy()
    c.accel[99, 1] = np.nan  # row 100 of the file: a correct reader could only read it as missing
    return c


@dataclass(frozen=True)
class ReaderCase:
    name: str
    make: Maker
    #: the arrays a correct reader could accept the file as (None: no correct output exists)
    accepts: Callable[[Columns], Columns] | None = None


READER_CASES = (
    ReaderCase(
        "text 'abc' in row 100",
        _text_file("stream.csv", lambda ls: _cell(ls, 100, 2, "abc")),
        _with_text_cell,
    ),
    ReaderCase("no az_mps2 column", _text_file("stream.csv", lambda ls: _drop_column(ls, 3))),
    ReaderCase(
        "only mx_nT of the magnetometer",
        _text_file("stream.csv", lambda ls: _drop_column(_drop_column(ls, 6), 5)),
    ),
    ReaderCase("ax_mps2 twice", _text_file("stream.csv", lambda ls: _repeat_column(ls, 1)), lambda c: c),
    ReaderCase("empty file", _bytes_file("stream.csv", b"")),
    ReaderCase("header only", _text_file("stream.csv", lambda ls: ls[:1])),
    ReaderCase("random bytes .csv", _bytes_file("stream.csv", np.random.default_rng(16).bytes(4096))),
    ReaderCase("parquet cut to half", _truncated_parquet),
    ReaderCase("time not increasing (.csv)", _time_table("stream.csv", _repeat_time)),
    ReaderCase("time not increasing (.parquet)", _time_table("stream.parquet", _repeat_time)),
    ReaderCase("NaN time (.csv)", _time_table("stream.csv", _nan_time)),
    ReaderCase("NaN time (.parquet)", _time_table("stream.parquet", _nan_time)),
    ReaderCase("suffix .dat", _text_file("stream.dat", lambda ls: ls), lambda c: c),
    ReaderCase("a folder as the stream", _folder),
    ReaderCase("no such file", _no_file),
)
READER_FILTERS = ("rss-ukf", "raw", "rss-rts")  # rss-rts: the one-shot reader (read_stream)


def reader_trials(base: Columns, strict: bool) -> list[Trial]:
    trials = []
    for case in READER_CASES:
        for name in READER_FILTERS:
            with tempfile.TemporaryDirectory(prefix="reliability-") as tmp:
                (Path(tmp) / "in").mkdir()
                (Path(tmp) / "out").mkdir()
                src = case.make(Path(tmp) / "in", base)
                expect = None if case.accepts is None else case.accepts(base)
                verdict = filter_trial(src, name, Path(tmp) / "out" / "attitude.csv", expect, strict=strict)
            trials.append(Trial(CATEGORIES["reader"], case.name, name, verdict))
    return trials


# 3. output paths (rss-ukf)

LONG_ROWS = 70_000  # past the first chunk (65,536 rows) of the chunked filters
OLD_OUTPUT = b"t_s,inc_deg,azi_deg,tf_deg,quality\n0,1,2,3,0\n"


@dataclass(frozen=True)
class PathCase:
    name: str
    #: (folder, input path) -> the -o path (creating what the case needs beside it)
    out: Callable[[Path, Path], Path]
    fmt: str = "csv"
    damage: Damage | None = None  #: a bad input (None: the base stream, a correct output exists)
    rows: int | None = None  #: the base stream tiled to this many rows


def _old_output(folder: Path, src: Path) -> Path:
    out = folder / "attitude.csv"
    out.write_bytes(OLD_OUTPUT)
    return out


def _symlink(folder: Path, src: Path) -> Path:
    out = folder / "link.csv"
    out.symlink_to(src.name)
    return out


def _hardlink(folder: Path, src: Path) -> Path:
    out = folder / "hard.csv"
    os.link(src, out)
    return out


def _dotdot(folder: Path, src: Path) -> Path:
    (folder / "sub").mkdir()
    return folder / "sub" / ".." / src.name


def _existing_folder(folder: Path, src: Path) -> Path:
    out = folder / "attitude.csv"
    out.mkdir()
    return out


def _bad_row_late(cols: Columns) -> Columns:
    c = cols.copy()
    c.accel[LONG_ROWS - 1000, 0] = np.inf  # the reader refuses it, in the second chunk
    return c


PATH_CASES = (
    PathCase("-o is the input (.csv)", lambda d, s: s),
    PathCase("-o is the input (.parquet)", lambda d, s: s, "parquet"),
    PathCase("-o is the input via sub/..", _dotdot),
    PathCase("-o is a symlink to the input", _symlink),
    PathCase("-o is a hard link to the input", _hardlink),
    PathCase("-o in a missing folder", lambda d, s: d / "missing" / "attitude.csv"),
    PathCase("-o is an existing folder", _existing_folder),
    PathCase("-o suffix .dat", lambda d, s: d / "attitude.dat"),
    PathCase("-o an older output, run succeeds", _old_output),
    PathCase(
        f"-o an older output, bad row {LONG_ROWS - 999:,} of {LONG_ROWS:,}",
        _old_output,
        damage=_bad_row_late,
        rows=LONG_ROWS,
    ),
    PathCase(
        f"-o an older output, bad row {LONG_ROWS - 999:,} (.parquet)",
        lambda d, s: _old_output(d, s).rename(d / "attitude.parquet"),
        "parquet",
        _bad_row_late,
        LONG_ROWS,
    ),
)


def path_trials(base: Columns, strict: bool) -> list[Trial]:
    trials = []
    for case in PATH_CASES:
        cols = base if case.rows is None else tiled(base, case.rows)
        bad = case.damage is not None
        cols = case.damage(cols) if bad else cols
        with tempfile.TemporaryDirectory(prefix="reliability-") as tmp:
            folder = Path(tmp)
            src = write_stream(cols.stream(), folder / f"stream.{case.fmt}")
            out = case.out(folder, src)
            verdict = filter_trial(src, "rss-ukf", out, None if bad else cols, strict=strict)
        trials.append(Trial(CATEGORIES["paths"], case.name, "rss-ukf", verdict))
    return trials


# 4. scenarios (rssbench sim)

BASE_SCENARIO = "paper"
BOM = b"\xef\xbb\xbf"


@dataclass(frozen=True)
class ScenarioCase:
    name: str
    edit: Callable[[dict], None]
    bom: bool = False


def _nested(path: str, value: object) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        *tables, key = path.split(".")
        for t in tables:
            data = data[t]
        data[key] = value

    return edit


def _diverging(data: dict) -> None:
    data["sensor"]["physics_rate_hz"] = 100.0
    data["bha"]["axial_stiffness_Npm"] = 1e10
    data["bha"]["axial_damping_Nspm"] = 0.0


SCENARIO_CASES = (
    ScenarioCase("UTF-8 byte-order mark", lambda d: None, bom=True),
    ScenarioCase("site.date 2026-13-45", _nested("site.date", "2026-13-45")),
    ScenarioCase("negative duration", _nested("duration_s", -1.0)),
    ScenarioCase("unknown key", _nested("hole.colour", "red")),
    ScenarioCase("physics 100 Hz, axial stiffness 1e10, no damping", _diverging),
    ScenarioCase("a string for a number", _nested("hole.inc_deg", "thirty")),
)


def scenario_text(case: ScenarioCase) -> bytes:
    data = scenario_to_dict(load_scenario(BASE_SCENARIO))
    data["duration_s"] = 1.0
    case.edit(data)
    text = tomli_w.dumps(data).encode()
    return BOM + text if case.bom else text


def scenario_trials(strict: bool) -> list[Trial]:
    assert BASE_SCENARIO in builtin_names()
    trials = []
    for case in SCENARIO_CASES:
        with tempfile.TemporaryDirectory(prefix="reliability-") as tmp:
            toml = Path(tmp) / "scenario.toml"
            toml.write_bytes(scenario_text(case))
            out_dir = Path(tmp) / "sim"
            run = run_cli(["sim", str(toml), "-o", str(out_dir)])
            verdict = replace(classify_sim(run, out_dir, strict), detail=outcome(run))
        trials.append(Trial(CATEGORIES["scenarios"], case.name, "-", verdict))
    return trials


# --- the report ----------------------------------------------------------------------------------


def table(trials: Sequence[Trial]) -> str:
    lines = ["| category | tried | clean | traceback | wrong |", "|---|---:|---:|---:|---:|"]

    def row(label: str, ts: Sequence[Trial]) -> str:
        n = {k: sum(t.verdict.kind == k for t in ts) for k in ("clean", "traceback", "wrong")}
        return f"| {label} | {len(ts)} | {n['clean']} | {n['traceback']} | {n['wrong']} |"

    for label in dict.fromkeys(t.category for t in trials):
        lines.append(row(label, [t for t in trials if t.category == label]))
    lines.append(row("**total**", trials))
    return "\n".join(lines)


def report(trials: Sequence[Trial], seconds: float, argv: Sequence[str], every: bool = False) -> str:
    bad = [t for t in trials if t.verdict.kind != "clean"]
    met = "met" if not bad else f"not met: {len(bad)} non-clean trials"
    flags = " ".join(argv)
    out = [f"<!-- regenerate: {COMMAND}{' ' + flags if flags else ''} -->", "", table(trials), "", GOAL,
           f"result: {met} ({len(trials)} trials in {seconds:.0f} s, {os.cpu_count()} cores)", "",
           "non-clean trials (category / case / filter: verdict: why):", ""]  # fmt: skip
    out += [f"- {t.category} / {t.case} / {t.filter}: {t.verdict.kind}: {t.verdict.why}" for t in bad]
    if not bad:
        out.append("none")
    if every:
        out += ["", "every trial:", ""]
        out += [
            f"- {t.category} / {t.case} / {t.filter}: {t.verdict.kind}: {t.verdict.detail}" for t in trials
        ]
    return "\n".join(out)


DOC_HEAD = f"""# Reliability

Issue 16's promise, measured: every command either succeeds with a correct output, or exits
non-zero with one line on stderr naming the file, field or value, and no data is lost. The table
below comes from

    {COMMAND}

(each trial runs `rssbench` in-process, in its own temporary folder; about 10 s on 2 cores):

- **stream values x filters**: every registered filter on the 300-sample stream of the independent
  generator (tests/foreign_gen.py) with one kind of damage each (cells of 1e300, -1e300, NaN,
  inf; a 1e9 nT magnetometer, a 1e6 rad/s gyro, dead and all-NaN channels; a last time of 1e300,
  gaps of 1 h and 5 s, a step of 1e-12 s; missing channels, one and two rows; no gravity), some
  as both CSV and Parquet. Clean: exit 0 with one output row per input row, no NaN angle and a
  non-zero `quality` on every row this script finds not nominal (a non-finite value or one
  beyond the physical limits in a channel the filter uses, a magnetometer under 1,000 nT, a
  step over 3 median steps); or a clean refusal (below). A peer that needs a gyro refusing a
  stream without one is a clean refusal.
- **reader-level bad files** (rss-ukf and raw, read chunk by chunk, and rss-rts, read in one
  go): a text cell, a missing or duplicated column, an incomplete triple, an empty file, a
  header only, random bytes, a truncated Parquet file, non-increasing and NaN time, an unknown
  suffix, a folder, a missing file.
- **output paths** (rss-ukf): `-o` the input itself (directly, via `..`, a symbolic or a hard
  link), in a missing folder, an existing folder, an unknown suffix, and an older output that a
  successful run must replace and a run failing past the first 65,536-row chunk must leave as
  it was. The input's bytes are hashed before and after: a changed input is data lost.
- **scenarios** (`rssbench sim`, the built-in `{BASE_SCENARIO}` shortened to 1 s): a UTF-8
  byte-order mark (must work), a bad date, a negative duration, an unknown key, a stiff contact
  that makes the physics diverge, a string for a number. Clean: exit 0 with the stream file
  written, or a clean refusal that leaves no stream file.

A clean refusal is a non-zero exit with one `rssbench: error: ...` line on stderr (besides the
command's `site:` line, progress bars and warnings; `--strict-stderr` counts those too) and the
output folder exactly as it was (no output file, no partial file, an older output untouched).
A **traceback** is an exception escaping `main`; **wrong** is everything else that is not clean
(data lost, a NaN angle, an unflagged sample, a wrong row count, a left-over file, a refusal of
several lines).
"""


def run_all(quick: bool, strict: bool) -> list[Trial]:
    base = base_columns()
    if quick:
        cases = [c for c in VALUE_CASES if c.name in QUICK_CASES]
        return value_trials(base, cases, QUICK_FILTERS, strict)
    trials = value_trials(base, VALUE_CASES, list(FILTERS), strict)
    trials += reader_trials(base, strict)
    trials += path_trials(base, strict)
    return trials + scenario_trials(strict)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    quick = f"only {len(QUICK_CASES)} value cases x {', '.join(QUICK_FILTERS)} (for the test)"
    p.add_argument("--quick", action="store_true", help=quick)
    p.add_argument("--all", action="store_true", help="also list every trial with what the command did")
    p.add_argument("--strict-stderr", action="store_true", help="a refusal's every stderr line counts")
    p.add_argument("--doc", metavar="FILE.md", help="also write the heading, the description and the output")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    trials = run_all(args.quick, args.strict_stderr)
    flags = [f for f, on in (("--quick", args.quick), ("--strict-stderr", args.strict_stderr)) if on]
    text = report(trials, time.perf_counter() - t0, flags, args.all)
    print(text)
    if args.doc:
        Path(args.doc).write_text(f"{DOC_HEAD}\n{text}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
