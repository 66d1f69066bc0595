"""``rssbench paper``: the paper's experiment, both sensor mountings, raw vs the paper's UKF."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rssbench.filter.interface.base import AttitudeFilter, AttitudeStream, FilterConfig
from rssbench.filter.metrics.truth import AngleErrors, attitude_errors
from rssbench.filter.paper_ukf import PaperUKF, PaperUKFParams
from rssbench.filter.raw import RawSurvey
from rssbench.sim.atomic import write_text
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.stream import SensorStream
from rssbench.viz.figures import fig4_accelerometer, fig5_attitude

MOUNTINGS = ("roll-stabilised", "strapdown")


@dataclass(frozen=True)
class Row:
    mounting: str
    filter: str
    errors: dict[str, AngleErrors]


def paper_filters(cfg: FilterConfig) -> dict[str, AttitudeFilter]:
    """raw, the paper's UKF as published (with its noise model) and without the noise model."""
    inc_azi = (np.deg2rad(9.6), np.deg2rad(84.0))
    return {
        "raw": RawSurvey(cfg),
        "paper-ukf": PaperUKF(cfg, PaperUKFParams(initial_inc_azi_rad=inc_azi)),
        "paper-ukf (no noise model)": PaperUKF(
            cfg, PaperUKFParams(use_noise_model=False, r_std_mps2=1.2, initial_inc_azi_rad=inc_azi)
        ),
    }


def run_experiment(
    duration_s: float, seed: int, settle_s: float, progress: Callable[[str], None] | None = None
) -> tuple[list[Row], dict[str, tuple[SensorStream, dict[str, AttitudeStream]]]]:
    rows: list[Row] = []
    runs: dict[str, tuple[SensorStream, dict[str, AttitudeStream]]] = {}
    for mounting in MOUNTINGS:
        if progress:
            progress(f"simulating the {mounting} sensor ({duration_s:g} s)")
        stream = simulate(PaperExperiment(mounting=mounting, duration_s=duration_s, seed=seed))
        cfg = FilterConfig.from_stream(stream)
        results: dict[str, AttitudeStream] = {}
        for name, filt in paper_filters(cfg).items():
            if progress:
                progress(f"filtering the {mounting} stream with {name}")
            att = filt.run(stream)
            results[name] = att
            errs = attitude_errors(att, stream.truth, stream.t_s, settle_s, cfg.declination_rad)
            rows.append(Row(mounting, name, errs))
        runs[mounting] = (stream, results)
    return rows, runs


def markdown_table(rows: list[Row]) -> str:
    head = (
        "| sensor mounting | filter | inc RMS | inc max | azi RMS | azi max | tf RMS | tf max |\n"
        "|---|---|---:|---:|---:|---:|---:|---:|\n"
    )
    lines = [
        f"| {r.mounting} | {r.filter} | {r.errors['inc'].rms_deg:.3f} | {r.errors['inc'].max_deg:.3f} | "
        f"{r.errors['azi'].rms_deg:.3f} | {r.errors['azi'].max_deg:.3f} | {r.errors['tf'].rms_deg:.3f} | "
        f"{r.errors['tf'].max_deg:.3f} |"
        for r in rows
    ]
    return head + "\n".join(lines) + "\n"


def run_paper(
    out_dir: Path,
    duration_s: float = 180.0,
    seed: int = 0,
    settle_s: float = 60.0,
    progress: Callable[[str], None] | None = None,
    on_run: Callable[..., object] | None = None,
) -> str:
    """Run the experiment, write the table and the figures into ``out_dir``; return the table.

    ``on_run(mounting, stream, results, None)`` is called for each mounting (the Rerun view).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, runs = run_experiment(duration_s, seed, settle_s, progress)
    if progress:
        progress("drawing Fig. 4 and Fig. 5")
    table = markdown_table(rows)
    note = (
        f"Errors in degrees after {settle_s:g} s of settling; {duration_s:g} s at ts = 0.03 s, seed {seed}. "
        "Azimuth is true azimuth (declination -6.7 deg applied).\n"
    )
    write_text(out_dir / "paper_results.md", note + "\n" + table)
    for mounting, (stream, results) in runs.items():
        if on_run is not None:
            on_run(mounting, stream, results, None)
        tag = mounting.replace("-", "_")
        fig4_accelerometer(
            stream,
            results["paper-ukf"],
            out_dir / f"fig4_accelerometer_{tag}.png",
            f"Fig. 4 reproduced: raw vs filtered accelerometer ({mounting} sensor, 60 r/min)",
        )
        fig5_attitude(
            stream,
            results,
            out_dir / f"fig5_attitude_{tag}.png",
            f"Fig. 5 reproduced: attitude before and after filtering ({mounting} sensor)",
        )
    return note + "\n" + table
