"""``rssbench sim`` and ``rssbench demo``: MuJoCo scenarios to stream files, filters and a table."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from rssbench.filter.interface.base import AttitudeStream, FilterConfig
from rssbench.filter.metrics.truth import attitude_errors
from rssbench.filter.registry import FILTERS, make_filter, runnable
from rssbench.hil.closed_loop import simulate_chunks
from rssbench.sim.atomic import write_text
from rssbench.sim.mujoco_sim import BhaSimulator, concatenate
from rssbench.sim.scenario import Scenario, dump_scenario
from rssbench.sim.stream import SensorStream
from rssbench.sim.streamio import StreamWriter
from rssbench.viz.figures import fig4_accelerometer, fig5_attitude
from rssbench.viz.render import render_bha

#: called with (label, stream, filter results by name, MuJoCo model or None) by the commands
RunHook = Callable[[str, SensorStream, dict[str, AttitudeStream], Any], Any]


@dataclass(frozen=True)
class SimRun:
    path: Path
    stream: SensorStream | None  #: the whole stream, when asked to keep it
    simulator: BhaSimulator  #: in its final state


def simulate_to_file(
    s: Scenario, out_dir: Path, fmt: str = "parquet", keep: bool = False, quiet: bool = False
) -> SimRun:
    """Simulate ``s`` into ``out_dir/stream.<fmt>`` chunk by chunk (atomically: a partial file
    until the last chunk), then ``out_dir/scenario.toml``.

    Memory stays constant in the duration unless ``keep`` asks for the whole stream back.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    sim, chunks = simulate_chunks(s)  # the filter in the loop where the scenario asks for it
    path = out_dir / f"stream.{fmt}"
    kept: list[SensorStream] = []
    # Counted in samples (whole numbers): the simulator's own count, round(duration / dt), so
    # that the bar ends exactly at its total (seconds as floats ended at 180.00000000000003/180.0).
    total = round(s.duration_s / sim.sample_dt)
    with (
        tqdm(total=total, unit="sample", desc=f"simulating {s.name}", disable=quiet, leave=False) as bar,
        StreamWriter(path, meta=sim.meta()) as writer,
    ):
        for chunk in chunks:
            writer.write(chunk)
            bar.update(len(chunk))
            if keep:
                kept.append(chunk)
    # the resolved scenario only beside a complete stream (a diverged run leaves neither)
    dump_scenario(s, out_dir / "scenario.toml")
    return SimRun(path, concatenate(kept) if keep else None, sim)


def filter_table(stream: SensorStream, settle_s: float, names: list[str] | None = None, quiet: bool = False):
    """Every filter on the stream; (rows, results) with errors after ``settle_s``."""
    cfg = FilterConfig.from_stream(stream)
    rows, results = [], {}
    runs, _ = runnable(names or list(FILTERS), stream)  # the peers need a gyro
    for name in tqdm(runs, desc="filtering", unit="filter", disable=quiet, leave=False):
        att: AttitudeStream = make_filter(name, cfg).run(stream)
        results[name] = att
        rows.append((name, attitude_errors(att, stream.truth, stream.t_s, settle_s, cfg.declination_rad)))
    return rows, results


def markdown(rows, title: str) -> str:
    head = (
        f"{title}\n\n| filter | inc RMS | inc max | azi RMS | azi max | tf RMS | tf max |\n"
        "|---|---:|---:|---:|---:|---:|---:|\n"
    )
    body = "\n".join(
        f"| {name} | {e['inc'].rms_deg:.3f} | {e['inc'].max_deg:.3f} | {e['azi'].rms_deg:.3f} | "
        f"{e['azi'].max_deg:.3f} | {e['tf'].rms_deg:.3f} | {e['tf'].max_deg:.3f} |"
        for name, e in rows
    )
    return head + body + "\n"


def run_demo(s: Scenario, out_dir: Path, quiet: bool = False, on_run: RunHook | None = None) -> str:
    """Simulate in MuJoCo, run every filter, write the stream, table and figures; return the table.

    ``on_run(label, stream, results, model)`` is called once the filters have run (the Rerun view).
    """
    run = simulate_to_file(s, out_dir, "parquet", keep=True, quiet=quiet)
    stream = run.stream
    settle = min(60.0, s.duration_s / 3.0)
    rows, results = filter_table(stream, settle, quiet=quiet)
    if on_run is not None:
        on_run(s.name, stream, results, run.simulator.model)
    north = "true" if stream.meta.get("declination_deg") is not None else "magnetic"
    table = markdown(
        rows,
        f"Scenario {s.name!r} ({s.sensor.mounting} sensor, {s.duration_s:g} s, seed {s.seed}): errors in "
        f"degrees after {settle:g} s; azimuth referred to {north} north.",
    )
    write_text(out_dir / "results.md", table)
    fig4_accelerometer(
        stream,
        results["paper-ukf"],
        out_dir / "fig4_accelerometer.png",
        f"{s.name}: raw vs filtered accelerometer (MuJoCo)",
    )
    fig5_attitude(
        stream, results, out_dir / "fig5_attitude.png", f"{s.name}: attitude before and after filtering"
    )
    from rssbench.viz.figures import fig_trajectory

    fig_trajectory(  # only where the hole advances
        stream, results, out_dir / "trajectory.png", f"{s.name}: the well, truth and every filter's survey"
    )
    render_bha(run.simulator, out_dir / "bha.png", stream=stream)  # skipped where no offscreen GL exists
    return table
