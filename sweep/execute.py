"""Running a sweep: a local process pool or a Dask cluster behind one small interface, and the
results store that makes a sweep resumable.

Results store (``DIR/results/``): one Parquet part file per finished run, ``run-<run_id>.parquet``,
holding that run's rows (one per filter). The driver (the ``rssbench sweep`` process, not the
workers) writes each part to a hidden temporary file in the same folder and renames it into place
(``os.replace``, atomic on POSIX), so a kill at any moment leaves either the whole part or none:
never a half row, and never two parts for one run (the name is the run id). Leftover temporary
files are removed at the next start; readers ignore names starting with ``.``. The whole table is
:func:`read_results` (``pyarrow.dataset`` over the parts).

Resume: the run ids present are done and are not submitted again; a failed run (any of its rows
``status = "failed"``) is kept as it is unless ``retry_failed``, which resubmits it and replaces
its part. A run lost with its worker process (a crash of the process, not an exception in the
run) is not recorded: the sweep finishes what it can, says how many were lost and exits with
status 1, and a rerun submits them again. A folder holding runs that are not in the sweep is
refused (a different sweep file or base scenario gives other run ids: use a new folder), and so
is one whose runs were given another site and tool description (``metadata``, ``site``, ``tool``:
part of every run id; ``sweep.json`` records it as ``described``, and the refusal says what
differs). The folder's ``sweep.json`` is written only once the folder is accepted.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
from tqdm import tqdm

from rssbench.errors import InputError
from rssbench.sweep.describe import GIVEN_COLUMNS
from rssbench.sweep.run import FAILED, failed_rows, run_one
from rssbench.sweep.spec import Run, Sweep

Rows = list[dict[str, Any]]
#: what an executor yields per task: (item, result or None, error text or "", lost)
Outcome = tuple[Any, Any, str, bool]
_ARROW = {bool: pa.bool_(), int: pa.int64(), float: pa.float64(), str: pa.string()}


# --------------------------------------------------------------------------- executors


#: how often a pool worker checks that its driver is still alive (s)
ORPHAN_CHECK_S = 0.5


def die_with_driver(driver_pid: int) -> None:
    """A pool worker's initializer: a daemon thread that ends the worker (``os._exit``) as soon
    as its driver is gone (killed with -9, it cannot tell its workers: they were re-parented and
    ran on, about 390 MB each, until their current run ended). The parent pid is polled because
    ``PR_SET_PDEATHSIG`` fires when the *thread* that started the worker ends, which in a
    process pool is not the driver's end."""
    import threading

    def watch() -> None:
        while os.getppid() == driver_pid:
            time.sleep(ORPHAN_CHECK_S)
        os._exit(1)

    threading.Thread(target=watch, name="rssbench-die-with-driver", daemon=True).start()


class LocalExecutor:
    """A process pool on this machine (``spawn`` workers: no state forked from the driver).

    Parameters
    ----------
    workers : int
        Worker processes.
    """

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> LocalExecutor:
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=get_context("spawn"),
            initializer=die_with_driver, initargs=(os.getpid(),),
        )  # fmt: skip
        return self

    def __exit__(self, *exc: Any) -> None:
        assert self._pool is not None
        self._pool.shutdown(wait=exc[0] is None, cancel_futures=True)

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Outcome]:
        """``(item, result, "", False)`` as each finishes; ``(item, None, error, lost)`` where the task
        itself broke, ``lost`` when a worker process died (the pool is broken: every run still in it
        is lost, none of them is to blame)."""
        assert self._pool is not None
        futures = {self._pool.submit(fn, item): item for item in items}
        for fut in as_completed(futures):
            item = futures.pop(fut)
            exc = fut.exception()
            if exc is None:
                yield item, fut.result(), "", False
            else:
                yield item, None, f"{type(exc).__name__}: {exc}", isinstance(exc, BrokenProcessPool)


class DaskExecutor:
    """The same tasks on an existing ``dask.distributed`` cluster (``tcp://HOST:PORT``).

    The workers need only the installed package: the task is :func:`rssbench.sweep.run.run_one`,
    pickled by reference, and its argument is plain data. Results come back to the driver, which
    alone writes the results folder (no shared file system needed).
    """

    def __init__(self, address: str, timeout_s: float = 20.0) -> None:
        self.address = address
        self.timeout_s = timeout_s
        self.client = None

    def __enter__(self) -> DaskExecutor:
        from distributed import Client

        try:
            self.client = Client(self.address, timeout=f"{self.timeout_s}s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler {self.address}: cannot connect: {exc}") from None
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.client is not None:
            self.client.close()

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Outcome]:
        """As :meth:`LocalExecutor.map_unordered`. A task whose workers kept dying (Dask's
        ``KilledWorker``, after its allowed failures) is an error of that run; a cancelled task (the
        scheduler went away) is lost."""
        from distributed import as_completed as dask_completed

        items = list(items)
        keys = [f"rssbench-{getattr(it, 'run_id', i)}-{i}" for i, it in enumerate(items)]
        futures = [
            self.client.submit(fn, item, key=key, retries=0) for item, key in zip(items, keys, strict=True)
        ]
        by_key = {f.key: item for f, item in zip(futures, items, strict=True)}
        for fut, result in dask_completed(futures, with_results=True, raise_errors=False):
            item = by_key.pop(fut.key)
            fut.release()
            if isinstance(result, BaseException):
                lost = isinstance(result, CancelledError)
                yield item, None, f"{type(result).__name__}: {result}", lost
            else:
                yield item, result, "", False


# --------------------------------------------------------------------------- results store


def results_dir(out_dir: Path) -> Path:
    return Path(out_dir) / "results"


def part_path(out_dir: Path, run_id: str) -> Path:
    return results_dir(out_dir) / f"run-{run_id}.parquet"


def schema(sweep: Sweep) -> pa.Schema:
    """The columns of every part file of ``sweep``."""
    cols = [
        ("run_id", pa.string()),
        ("run_index", pa.int64()),
        ("filter", pa.string()),
        ("status", pa.string()),
        ("error", pa.string()),
        *[(key, _ARROW[sweep.param_types[key]]) for key in sweep.keys],
        *[(m, pa.float64()) for m in sweep.metrics],
        ("metadata", pa.string()),
        ("site", pa.string()),
        ("tool", pa.string()),
        *[(column, pa.float64()) for column in GIVEN_COLUMNS],
        ("samples", pa.int64()),
        ("sim_s", pa.float64()),
        ("filter_s", pa.float64()),
        ("worker", pa.string()),
    ]
    return pa.schema(cols)


def write_part(out_dir: Path, rows: Rows, table_schema: pa.Schema) -> Path:
    """One run's rows as its part file, atomically (temporary file, then rename)."""
    final = part_path(out_dir, rows[0]["run_id"])
    tmp = final.with_name(f".tmp-{final.stem}-{os.getpid()}.parquet")
    pq.write_table(pa.Table.from_pylist(rows, schema=table_schema), tmp)
    os.replace(tmp, final)
    return final


def _parts(out_dir: Path) -> tuple[list[Path], list[tuple[Path, str]]]:
    """The folder's part files: those that read, and the damaged ones with why (a truncated or
    empty file, whatever made it: a full disk, a copy cut short; its footer does not read)."""
    folder = results_dir(out_dir)
    good: list[Path] = []
    bad: list[tuple[Path, str]] = []
    for p in sorted(folder.glob("run-*.parquet")) if folder.is_dir() else []:
        try:
            pq.read_metadata(p)
        except (pa.ArrowException, OSError) as exc:
            bad.append((p, (str(exc).strip().splitlines() or [type(exc).__name__])[0]))
        else:
            good.append(p)
    return good, bad


def damaged_parts(out_dir: Path) -> list[tuple[Path, str]]:
    """The folder's part files that do not read, with why."""
    return _parts(out_dir)[1]


def set_aside_damaged(out_dir: Path) -> list[Path]:
    """Move the damaged part files into ``results/damaged/`` (one line on stderr each): their runs
    are then not finished, and the sweep runs them again. Returns where they went."""
    moved = []
    for path, why in damaged_parts(out_dir):
        dest = results_dir(out_dir) / "damaged" / path.name
        dest.parent.mkdir(exist_ok=True)
        os.replace(path, dest)
        line = f"rssbench sweep: {path}: damaged ({why}): moved to {dest}, its run is run again"
        print(line, file=sys.stderr)
        moved.append(dest)
    return moved


def read_results(out_dir: Path, columns: list[str] | None = None) -> pa.Table:
    """Every finished run's rows as one table (an empty table when none finished); a damaged
    part file is left out (:func:`damaged_parts` says which)."""
    files = [str(p) for p in _parts(out_dir)[0]]
    if not files:
        return pa.table({})
    return ds.dataset(files, format="parquet").to_table(columns=columns)


def run_statuses(out_dir: Path) -> dict[str, str]:
    """``run_id -> "ok" | "failed"`` of the finished runs (failed: any of its rows failed)."""
    table = read_results(out_dir, ["run_id", "status"])
    out: dict[str, str] = {}
    if table.num_rows == 0:
        return out
    for rid, status in zip(table["run_id"].to_pylist(), table["status"].to_pylist(), strict=True):
        if out.get(rid) != FAILED:
            out[rid] = status
    return out


# --------------------------------------------------------------------------- the driver


@dataclass(frozen=True)
class SweepSummary:
    """What one ``rssbench sweep`` invocation did."""

    total: int
    done_before: int
    submitted: int
    ok: int
    failed: int
    elapsed_s: float
    lost: int = 0

    def line(self) -> str:
        lost = f", {self.lost} lost" if self.lost else ""
        return (
            f"{self.total} runs: {self.done_before} done before, {self.submitted} submitted "
            f"({self.ok} ok, {self.failed} failed{lost}) in {self.elapsed_s:.1f} s"
        )


def description_meta(sweep: Sweep) -> dict[str, str]:
    """What ``sweep.json`` records of the description the filters get."""
    d = sweep.describe
    return {"fingerprint": d.fingerprint(), "label": d.label(), "metadata": d.metadata}


def _check_folder(sweep: Sweep, runs: list[Run], out_dir: Path) -> None:
    """Refuse a folder holding runs that are not in ``sweep``; say so when the description differs."""
    statuses = run_statuses(out_dir)
    foreign = sorted(set(statuses) - {r.run_id for r in runs})
    if not foreign:
        return
    why = ""
    meta_path = Path(out_dir) / "sweep.json"
    if meta_path.is_file():
        try:
            old = json.loads(meta_path.read_text()).get("described", {"fingerprint": "default"})
        except ValueError:
            old = {}
        if old.get("fingerprint") != sweep.describe.fingerprint():
            was = old.get("label", "metadata = 'simulator', site: none, tool: none")
            why = f"; they were given another description ({was}; this sweep: {sweep.describe.label()})"
    raise InputError(
        f"{out_dir}: holds {len(foreign)} runs that are not in {sweep.source} (e.g. {foreign[0]}){why}, "
        "expected an empty folder or one of the same sweep"
    )


@contextlib.contextmanager
def folder_lock(out_dir: Path) -> Iterator[None]:
    """Hold ``out_dir/.sweep.lock`` (an exclusive ``flock``) for the block: a second ``rssbench
    sweep`` on the same folder stops with one line instead of redoing the first one's runs. The
    kernel releases the lock when the holder dies, even by ``kill -9``: no stale lock."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / ".sweep.lock", "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "?"
            raise InputError(
                f"{out_dir}: another rssbench sweep (pid {holder}) is running in this folder, "
                "expected one sweep per folder at a time"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        try:
            yield
        finally:
            f.truncate(0)
            fcntl.flock(f, fcntl.LOCK_UN)


def _prepare(sweep: Sweep, out_dir: Path) -> list[Run]:
    runs = sweep.runs()
    seen: dict[str, int] = {}
    for run in runs:
        if run.run_id in seen:
            raise InputError(
                f"{sweep.source}: vary gives the same run twice (runs {seen[run.run_id]} and {run.index}: "
                f"{run.params}), expected distinct values"
            )
        seen[run.run_id] = run.index
    _check_folder(sweep, runs, out_dir)  # before sweep.json is rewritten: it describes the folder's runs
    folder = results_dir(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    for tmp in folder.glob(".tmp-*"):
        tmp.unlink(missing_ok=True)  # a part that a kill interrupted before its rename
    set_aside_damaged(out_dir)  # the folder is this sweep's: a damaged part's run is run again
    meta = {
        "name": sweep.name,
        "description": sweep.description,
        "source": sweep.source,
        "keys": sweep.keys,
        "random_keys": list(sweep.random),
        "filters": list(sweep.filters),
        "metrics": list(sweep.metrics),
        "runs": len(runs),
        "described": description_meta(sweep),
    }
    tmp = Path(out_dir) / ".sweep.json.tmp"
    tmp.write_text(json.dumps(meta, indent=2))
    os.replace(tmp, Path(out_dir) / "sweep.json")
    return runs


def run_sweep(
    sweep: Sweep,
    out_dir: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    progress: bool = True,
) -> SweepSummary:
    """Run every run of ``sweep`` not yet in ``out_dir`` and append its rows as it finishes (one
    sweep per folder at a time: :func:`folder_lock`).

    Parameters
    ----------
    sweep : Sweep
        The validated sweep.
    out_dir : Path
        Output folder (``results/`` parts and ``sweep.json``); reused to resume.
    workers : int, optional
        Local worker processes (default: the machine's cores). Ignored with ``scheduler``.
    scheduler : str, optional
        A Dask scheduler address: the runs go to that cluster instead.
    retry_failed : bool
        Resubmit runs recorded as failed.
    progress : bool
        A tqdm bar on stderr (done / failed / remaining).
    """
    with folder_lock(Path(out_dir)):
        return _run_sweep_locked(sweep, Path(out_dir), workers, scheduler, retry_failed, progress)


def _run_sweep_locked(
    sweep: Sweep,
    out_dir: Path,
    workers: int | None,
    scheduler: str | None,
    retry_failed: bool,
    progress: bool,
) -> SweepSummary:
    """:func:`run_sweep`'s work, the folder locked."""
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    runs = _prepare(sweep, out_dir)
    statuses = run_statuses(out_dir)
    todo = [r for r in runs if r.run_id not in statuses or (retry_failed and statuses[r.run_id] == FAILED)]
    todo_ids = {r.run_id for r in todo}
    done_failed = sum(1 for r in runs if statuses.get(r.run_id) == FAILED and r.run_id not in todo_ids)
    done_before = len(runs) - len(todo)
    print(
        f"sweep {sweep.name}: {len(runs)} runs, {done_before} done before, {len(todo)} to run "
        f"({'dask ' + scheduler if scheduler else f'{workers or os.cpu_count()} local workers'})",
        file=sys.stderr,
        flush=True,
    )
    table_schema = schema(sweep)
    ok = failed = lost = 0
    if todo:
        executor = DaskExecutor(scheduler) if scheduler else LocalExecutor(workers or os.cpu_count() or 1)
        bar = tqdm(
            total=len(runs),
            initial=done_before,
            unit="run",
            file=sys.stderr,
            disable=not progress,
            smoothing=0,
        )
        bar.set_postfix(done=done_before, failed=done_failed, remaining=len(todo))
        with executor, bar:
            for run, rows, error, was_lost in executor.map_unordered(run_one, todo):
                if was_lost:  # not the run's fault: left unrecorded, so that a rerun submits it again
                    lost += 1
                    continue
                if error:  # the task itself broke: recorded like a failed run
                    rows = failed_rows(run, f"task failed: {error}")
                write_part(out_dir, rows, table_schema)
                if any(row["status"] == FAILED for row in rows):
                    failed += 1
                else:
                    ok += 1
                bar.set_postfix(
                    done=done_before + ok + failed,
                    failed=done_failed + failed,
                    remaining=len(todo) - ok - failed - lost,
                    refresh=False,
                )
                bar.update(1)
    return SweepSummary(len(runs), done_before, len(todo), ok, failed, time.perf_counter() - t0, lost)
