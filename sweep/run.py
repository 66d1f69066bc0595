"""One sweep run, as a worker executes it: simulate -> describe -> filter -> metrics -> rows.

Between the simulator and the filters, :func:`filters_stream` makes the stream the filters get:
the tool's log (its sensor axes), with the simulator's metadata or none at all (``metadata =
"user"``: a plain CSV's), then the site and tool description applied
(:meth:`rssbench.sim.describe.Description.apply`, as ``rssbench filter`` does).

:func:`run_one` is a plain top-level function of plain data, so that it pickles by reference
for a process pool and for Dask workers (which need only the installed package). It never
raises for a bad run: a scenario that fails validation, a simulator or a filter that raises,
gives rows with ``status = "failed"`` and the error text, and the sweep goes on.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from typing import Any

import numpy as np

from rssbench.sim.stream import SensorStream
from rssbench.sweep.describe import GIVEN_COLUMNS, site_text
from rssbench.sweep.spec import Run

OK, FAILED = "ok", "failed"


def _error_text(exc: BaseException) -> str:
    """One line: the exception type and message, and where it was raised (last frame)."""
    frame = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
    where = f" (at {os.path.basename(frame[0].filename)}:{frame[0].lineno})" if frame else ""
    return f"{type(exc).__name__}: {exc}{where}".replace("\n", " ")


def failed_rows(
    run: Run, error: str, filters: tuple[str, ...] | None = None, given: dict[str, Any] | None = None
) -> list[dict[str, Any]]:
    """The rows of a failed run (or of some of its filters): NaN metrics, the error text."""
    nan = float("nan")
    return [_row(run, name, FAILED, error, {}, nan, nan, 0, given or {}) for name in filters or run.filters]


def filters_stream(stream: SensorStream, run: Run) -> SensorStream:
    """The stream the filters of ``run`` get from the simulator's ``stream``.

    The tool's log (the tool-axis columns in its sensor axes); in user mode without any of the
    simulator's metadata (:func:`rssbench.sim.streamio.csv_view`); then the run's site and tool
    description over it, the path of ``rssbench filter FILE --site ... --tool ...``.
    """
    from rssbench.sim.describe import Description
    from rssbench.sim.streamio import csv_view

    log = run.tool.to_sensor_axes(stream) if run.tool is not None else stream
    if run.metadata == "user":
        log = csv_view(log, f"sweep run {run.run_id} (a plain log)")
    return Description(run.site, run.tool).apply(log)


def _number(value: Any) -> float:
    """A meta value as a float column (NaN: not given)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return float("nan")
    return float(value)


def _row(
    run: Run,
    filt: str,
    status: str,
    error: str,
    metrics: dict[str, float],
    sim_s: float,
    filter_s: float,
    n: int,
    given: dict[str, Any],
) -> dict[str, Any]:
    row: dict[str, Any] = {
        "run_id": run.run_id,
        "run_index": run.index,
        "filter": filt,
        "status": status,
        "error": error,
        **run.params,
    }
    for m in run.metrics:
        row[m] = float(metrics.get(m, float("nan")))
    row.update(metadata=run.metadata, site=site_text(run.site), tool=run.tool.name if run.tool else "")
    row.update({column: _number(given.get(key)) for column, key in GIVEN_COLUMNS.items()})
    row.update(samples=n, sim_s=sim_s, filter_s=filter_s, worker=f"{socket.gethostname()}:{os.getpid()}")
    return row


def run_one(run: Run) -> list[dict[str, Any]]:
    """Simulate ``run.scenario``, run each filter, keep ``run.metrics``: one row per filter."""
    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.metrics.truth import attitude_errors
    from rssbench.filter.registry import make_filter
    from rssbench.hil.closed_loop import simulate
    from rssbench.sim.scenario import scenario_from_dict

    try:
        scenario = scenario_from_dict(run.scenario, f"run {run.run_id}")
        t0 = time.perf_counter()
        stream = simulate(scenario)  # the filter in the loop where the scenario asks for it
        sim_s = time.perf_counter() - t0
        stream = filters_stream(stream, run)
    except Exception as exc:  # a bad combination or a simulator failure: recorded, not fatal
        return failed_rows(run, _error_text(exc))
    given = stream.meta
    span = float(stream.t_s[-1] - stream.t_s[0]) if len(stream) else 0.0
    settle = min(60.0, span / 3.0) if run.settle_s is None else run.settle_s
    rows = []
    for name in run.filters:
        try:
            cfg = FilterConfig.from_stream(stream)
            t0 = time.perf_counter()
            att = make_filter(name, cfg).run(stream)
            filter_s = time.perf_counter() - t0
            errors = attitude_errors(att, stream.truth, stream.t_s, settle, cfg.declination_rad)
            metrics = {
                f"{angle}_{stat}_deg": getattr(err, f"{stat}_deg")
                for angle, err in errors.items()
                for stat in ("rms", "p95", "max", "bias")
            }
            if not any(np.isfinite(metrics[m]) for m in run.metrics):
                raise ValueError(f"no finite metric after the settle time {settle:g} s")
            rows.append(_row(run, name, OK, "", metrics, sim_s, filter_s, len(stream), given))
        except Exception as exc:
            rows.extend(failed_rows(run, _error_text(exc), (name,), given))
    return rows


def noop(x: int) -> int:
    """A task that does nothing (the benchmark times the scheduler's overhead with it)."""
    return x
