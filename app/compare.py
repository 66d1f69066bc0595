"""``rssbench compare``: every filter against the truth on the same streams, as tables and figures.

Everything the command is given is checked before anything runs (:func:`prepare_compare`): every
stream file is read (columns, values, truth), every scenario loaded and validated, every filter
name known and the output folder makeable; only then are scenarios simulated, filters loaded
(numba for the compiled ones) and files written. A bad input is a one-line error with nothing
written.
"""

from __future__ import annotations

import csv
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from rssbench.errors import InputError
from rssbench.filter.interface.base import AttitudeStream, FilterConfig
from rssbench.filter.interface.checks import stream_warnings
from rssbench.filter.interface.output import check_output_folder
from rssbench.filter.metrics.truth import attitude_errors, step_lag_s
from rssbench.filter.registry import FILTERS, check_filter_name, make_filter, runnable
from rssbench.sim.atomic import atomic_file, write_text
from rssbench.sim.scenario import Scenario, load_scenario, with_overrides
from rssbench.sim.stream import SensorStream
from rssbench.sim.streamio import read_stream

if TYPE_CHECKING:
    from rssbench.simulate import RunHook

STREAM_SUFFIXES = (".csv", ".parquet", ".pq")


def check_input(spec: str, duration_s: float | None, seed: int | None) -> tuple[str, SensorStream | Scenario]:
    """``(label, what)``: a stream file read and checked (it must have truth), or a scenario
    (built-in name or TOML) loaded and validated with the overrides; nothing is simulated."""
    path = Path(spec)
    if path.suffix.lower() in STREAM_SUFFIXES:
        stream = read_stream(path)
        if stream.truth is None:
            raise InputError(f"{path}: no truth columns, expected true_inc_deg, true_azi_deg, true_tf_deg")
        return path.stem, stream
    s = with_overrides(load_scenario(spec), duration_s=duration_s, seed=seed)
    return s.name, s


def load_input(spec: str, duration_s: float | None, seed: int | None) -> tuple[str, SensorStream]:
    """A stream file someone recorded, or a scenario (built-in name or TOML) simulated now."""
    label, what = check_input(spec, duration_s, seed)
    return label, _stream(what)


def _stream(what: SensorStream | Scenario) -> SensorStream:
    if isinstance(what, SensorStream):
        return what
    from rssbench.hil.closed_loop import simulate

    return simulate(what)  # the filter in the loop where the scenario asks for it


@dataclass(frozen=True)
class ComparePlan:
    """Checked inputs of a comparison: ``(label, stream or scenario)`` each, filter names, folder."""

    inputs: tuple[tuple[str, SensorStream | Scenario], ...]
    filters: tuple[str, ...]
    out_dir: Path
    #: the site and tool of each input (:mod:`rssbench.sim.describe`), None: the stream's own
    descriptions: tuple | None = None


def prepare_compare(
    inputs: list[str],
    filters: list[str] | None,
    out_dir: Path,
    duration_s: float | None = None,
    seed: int | None = None,
    describe: Callable | None = None,
) -> ComparePlan:
    """Check everything before anything runs: filter names (without importing any filter),
    every input (streams read, scenarios validated), distinct labels (they name the figures),
    the site and tool of each (``describe(path or None)``: flags, ``--tool``, a sidecar), and
    that the output folder can be made. Raises :class:`InputError`; writes nothing."""
    names = tuple(filters or FILTERS)
    for name in names:
        check_filter_name(name)
    checked: list[tuple[str, SensorStream | Scenario]] = []
    descriptions = []
    for spec in inputs:
        label, what = check_input(spec, duration_s, seed)
        if describe is not None:
            descriptions.append(describe(spec if isinstance(what, SensorStream) else None))
        if any(label == other for other, _ in checked):
            raise InputError(
                f"{spec}: its name {label!r} is that of an earlier input, expected distinct names"
            )
        checked.append((label, what))
    check_output_folder(out_dir)
    return ComparePlan(tuple(checked), names, Path(out_dir), tuple(descriptions) if describe else None)


def run_compare(
    inputs: list[str],
    filters: list[str] | None,
    out_dir: Path,
    settle_s: float | None = None,
    duration_s: float | None = None,
    seed: int | None = None,
    on_run: RunHook | None = None,
    describe: Callable | None = None,
) -> str:
    """Run the filters on every input; write compare.md, compare.csv and figures; return the Markdown.

    ``on_run(label, stream, results, None)`` is called for each input once its filters have run.
    All inputs are checked first (:func:`prepare_compare`).
    """
    plan = prepare_compare(inputs, filters, out_dir, duration_s, seed, describe)
    return compare(plan, settle_s, on_run)


def compare(plan: ComparePlan, settle_s: float | None = None, on_run: RunHook | None = None) -> str:
    """:func:`run_compare` on inputs :func:`prepare_compare` has checked."""
    from tqdm import tqdm

    from rssbench.viz.figures import error_distributions, fig4_accelerometer, fig5_attitude

    names, out_dir = list(plan.filters), plan.out_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    md: list[str] = []
    rows: list[dict] = []
    summary: dict[str, dict[str, str]] = {}
    for k, (label, what) in enumerate(plan.inputs):
        stream = _stream(what)
        if plan.descriptions is not None:
            stream = plan.descriptions[k].apply(stream)  # the same path a filter run takes
        span = float(stream.t_s[-1] - stream.t_s[0])
        settle = min(60.0, span / 3.0) if settle_s is None else settle_s
        cfg = FilterConfig.from_stream(stream)
        for w in stream_warnings(stream, 1.0 / cfg.dt_s):
            print(f"rssbench: warning: {label}: {w}", file=sys.stderr)
        results: dict[str, AttitudeStream] = {}
        md.append(f"## {label}\n\n{len(stream)} samples, errors in degrees after {settle:.3g} s.\n")
        md.append(
            "| filter | inc RMS | inc p95 | inc max | inc bias | azi RMS | azi p95 | tf RMS | tf p95 "
            "| inc step lag s | us/sample |"
        )
        md.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        if cfg.declination_rad is None and stream.mag_nT is not None:
            print(
                f"rssbench: note: {label}: no declination given (--site or --declination): the filters' "
                "magnetic azimuth is scored against the truth's true azimuth, the two norths taken as one",
                file=sys.stderr,
            )
        runs, refused = runnable(names, stream)
        if refused:
            print(f"rssbench: note: {label}: no gyro: {', '.join(refused)} not run", file=sys.stderr)
        for name in tqdm(runs, desc=f"filtering {label}", unit="filter", leave=False):
            t0 = time.perf_counter()
            att = make_filter(name, cfg).run(stream)
            us = 1e6 * (time.perf_counter() - t0) / len(stream)
            results[name] = att
            e = attitude_errors(att, stream.truth, stream.t_s, settle, cfg.declination_rad)
            lag = step_lag_s(stream.t_s, att.inc_rad, stream.truth.inc_rad)  # NaN: no step in the truth
            md.append(
                f"| {name} | {e['inc'].rms_deg:.3f} | {e['inc'].p95_deg:.3f} | {e['inc'].max_deg:.3f} | "
                f"{e['inc'].bias_deg:+.3f} | {e['azi'].rms_deg:.3f} | {e['azi'].p95_deg:.3f} | "
                f"{e['tf'].rms_deg:.3f} | {e['tf'].p95_deg:.3f} | "
                f"{'—' if lag != lag else f'{lag:.2f}'} | {us:.0f} |"
            )
            for angle, err in e.items():
                rows.append(
                    {
                        "input": label,
                        "filter": name,
                        "angle": angle,
                        "rms_deg": err.rms_deg,
                        "p95_deg": err.p95_deg,
                        "max_deg": err.max_deg,
                        "bias_deg": err.bias_deg,
                        "n": err.n,
                        "us_per_sample": us,
                        "inc_step_lag_s": lag,
                    }
                )
            summary.setdefault(label, {})[name] = (
                f"{e['inc'].rms_deg:.2f} / {e['azi'].rms_deg:.2f} / {e['tf'].rms_deg:.2f}"
            )
        md.append("")
        if on_run is not None:
            on_run(label, stream, results, None)
        tag = label.replace("/", "_")
        fig5_attitude(stream, results, out_dir / f"{tag}_attitude.png", f"{label}: every filter vs truth")
        error_distributions(
            stream,
            results,
            out_dir / f"{tag}_errors.png",
            f"{label}: error distributions",
            settle,
            cfg.declination_rad,
        )
        best = next((n for n in ("rss-ukf", "paper-ukf") if n in results), next(iter(results)))
        fig4_accelerometer(
            stream,
            results[best],
            out_dir / f"{tag}_accelerometer.png",
            f"{label}: raw vs filtered accelerometer ({best})",
        )
        from rssbench.viz.figures import fig_trajectory

        fig_trajectory(  # only where the hole advances
            stream, results, out_dir / f"{tag}_trajectory.png", f"{label}: the well, truth and every filter"
        )
    head = ["# Filter comparison", "", "Inclination / azimuth / toolface RMS error, degrees:", ""]
    head.append("| input | " + " | ".join(names) + " |")
    head.append("|---|" + "---:|" * len(names))
    head += [
        f"| {label} | " + " | ".join(cells.get(n, "not run (no gyro)") for n in names) + " |"
        for label, cells in summary.items()
    ]
    text = "\n".join([*head, "", *md])
    write_text(out_dir / "compare.md", text)
    with atomic_file(out_dir / "compare.csv") as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return text
