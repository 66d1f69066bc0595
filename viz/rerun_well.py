"""The well in Rerun: the planned, true and each filter's minimum-curvature path in 3D, and the
dogleg severity of each at its survey stations.

Entity paths (``{root}`` is the run's root, ``/{run}``; ``{f}`` a filter name slug)::

    {root}/well                         NED (x north, y east, z down), metres from the first station
    {root}/well/truth                   the true path (line strip, the thickest)
    {root}/well/truth/stations          its survey stations (points; hover: MD and DLS)
    {root}/well/filters/{f}             each filter's path, surveyed at the truth's stations
    {root}/well/filters/{f}/stations
    {root}/well/planned                 the planned path, where given (grey, dashed)
    {root}/well/notes                   the filters not drawn, and why (a text document)
    {root}/dls/{truth,planned}          dogleg severity, deg/30 m, at each station that ends a leg
    {root}/dls/filters/{f}

The paths are :func:`rssbench.viz.figures.well_paths`, the ones the report's trajectory figure
draws. The dogleg severity is on two timelines: ``md_cm``, the station's measured depth in whole
centimetres (Rerun 0.41 has integer sequences, durations and timestamps, no float timeline: a
metre sequence would merge stations less than a metre apart), and ``time``, when the sensor
reached the station (not for the planned path). The first station ends no leg: it has no DLS.
Rerun 0.41 draws a line strip solid (no dash pattern), so the planned path is drawn as
``PLANNED_DASHES`` short strips with gaps between them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from rssbench.filter.geometry.min_curvature import MinCurvature, minimum_curvature
from rssbench.filter.interface.base import AttitudeStream
from rssbench.sim.stream import SensorStream
from rssbench.viz.rerun_log import slug, time_column
from rssbench.viz.style import rgb

Array = NDArray[np.float64]

MD_TIMELINE = "md_cm"
#: the truth's colour in 3D: the figures' black vanishes on the viewer's dark background
TRUTH_RGB = (240, 240, 240)
PLANNED_RGB = (150, 150, 150, 200)
#: line and point sizes, UI points (independent of the zoom: a path is hundreds of metres long)
TRUTH_WIDTH, FILTER_WIDTH, PLANNED_WIDTH = 3.0, 1.5, 1.2
STATION_SIZE = 4.0
PLANNED_DASHES = 60


@dataclass
class WellContents:
    """What :func:`log_well` logged under ``root`` (the blueprint's well views follow it)."""

    root: str
    filters: list[str] = field(default_factory=list)  #: the filters whose path is drawn
    skipped: dict[str, str] = field(default_factory=dict)  #: filter -> why it is not
    planned: bool = False


def md_column(md_m: Array) -> rr.TimeColumn:
    """The ``md_cm`` timeline: measured depths, metres, as whole centimetres."""
    cm = np.round(np.asarray(md_m, dtype=np.float64) * 100.0).astype(np.int64)
    return rr.TimeColumn(MD_TIMELINE, sequence=cm)


def dashes(points: Array, n: int = PLANNED_DASHES) -> list[Array]:
    """``points`` (a polyline) cut into ``n`` dashes of equal length along it, gaps between them
    as long as the dashes."""
    points = np.asarray(points, dtype=np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    if points.shape[0] < 2 or s[-1] <= 0.0:
        return [points]
    edges = np.linspace(0.0, s[-1], 2 * n + 1)
    out = []
    for a, b in zip(edges[0::2], edges[1::2], strict=False):
        inner = (s > a) & (s < b)
        at = np.concatenate([[a], s[inner], [b]])
        out.append(np.column_stack([np.interp(at, s, points[:, k]) for k in range(3)]))
    return out


def _station_labels(mc: MinCurvature) -> list[str]:
    return [
        f"MD {md:.1f} m" + ("" if i == 0 else f", DLS {dls:.2f} deg/30 m")
        for i, (md, dls) in enumerate(zip(mc.md_m, mc.dls_deg_per_30m, strict=True))
    ]


def _log_path(rec: rr.RecordingStream, path: str, mc: MinCurvature, name: str, color, width: float) -> None:
    rec.log(
        path,
        rr.LineStrips3D([mc.ned_m], radii=rr.Radius.ui_points(width), colors=[color], labels=[name]),
        static=True,
    )
    rec.log(
        f"{path}/stations",
        rr.Points3D(
            mc.ned_m,
            radii=rr.Radius.ui_points(STATION_SIZE if name == "truth" else 0.7 * STATION_SIZE),
            colors=[color],
            labels=_station_labels(mc),
            show_labels=False,
        ),
        static=True,
    )


def _log_dls(
    rec: rr.RecordingStream, path: str, mc: MinCurvature, name: str, color, t_s: Array | None, width: float
) -> None:
    """The DLS of each leg at the station that ends it, as a line with a marker at each station."""
    if len(mc) < 2:
        return
    indexes = [md_column(mc.md_m[1:])]
    if t_s is not None:
        indexes.append(time_column(t_s[1:]))
    rec.log(
        path,
        rr.SeriesLines(names=[name], colors=[color], widths=[width]),
        rr.SeriesPoints(names=[name], colors=[color], marker_sizes=[3.0]),
        static=True,
    )
    rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=mc.dls_deg_per_30m[1:]))


def log_well(
    rec: rr.RecordingStream,
    stream: SensorStream,
    results: dict[str, AttitudeStream],
    every_m: float = 30.0,
    planned: tuple[Array, Array, Array] | None = None,
    *,
    root: str = "",
) -> WellContents | None:
    """Log the well under ``{root}/well`` and its dogleg severity under ``{root}/dls`` (see the
    module docstring); None, logging nothing, where the stream's measured depth (``true_md_m``)
    does not advance (:func:`rssbench.viz.figures.hole_md`).

    ``planned`` is ``(md_m, inc_rad, azi_rad)`` of a planned path's stations, tied in at the first
    true station (its first station is drawn there). Filters with no azimuth (quality
    ``NO_MAGNETOMETER`` everywhere) are not drawn; ``{root}/well/notes`` names them.
    """
    from rssbench.viz.figures import well_paths  # matplotlib: only when a well is logged

    paths = well_paths(stream, results, every_m)
    if paths is None:
        return None
    out = WellContents(root=root)
    well, dls = f"{root}/well", f"{root}/dls"
    rec.log(well, rr.ViewCoordinates.FRD, static=True)  # NED: x north (forward), y east, z down
    _log_path(rec, f"{well}/truth", paths.truth, "truth", TRUTH_RGB, TRUTH_WIDTH)
    _log_dls(rec, f"{dls}/truth", paths.truth, "truth", TRUTH_RGB, paths.t_s, 2.0)
    for name, mc in paths.filters.items():
        width = 0.6 * FILTER_WIDTH if name == "raw" else FILTER_WIDTH
        _log_path(rec, f"{well}/filters/{slug(name)}", mc, name, rgb(name), width)
        _log_dls(rec, f"{dls}/filters/{slug(name)}", mc, name, rgb(name), paths.t_s, 1.2)
        out.filters.append(name)
    if planned is not None:
        plan = minimum_curvature(*planned)
        rec.log(
            f"{well}/planned",
            rr.LineStrips3D(
                dashes(plan.ned_m), radii=rr.Radius.ui_points(PLANNED_WIDTH), colors=[PLANNED_RGB],
                labels=["planned"],
            ),
            static=True,
        )  # fmt: skip
        _log_dls(rec, f"{dls}/planned", plan, "planned", PLANNED_RGB, None, 1.0)
        out.planned = True
    out.skipped = dict(paths.skipped)
    if out.skipped:
        text = "\n".join(f"- **{name}**: not drawn, {why}" for name, why in out.skipped.items())
        rec.log(f"{well}/notes", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
    return out


def well_views(well: WellContents, title: str = "") -> rrb.Container:
    """The 3D well and its dogleg severity side by side (``title`` prefixes the view names)."""
    prefix = f"{title}: " if title else ""
    return rrb.Horizontal(
        rrb.Spatial3DView(origin=f"{well.root}/well", name=f"{prefix}well path (NED, m)"),
        rrb.TimeSeriesView(
            origin=f"{well.root}/dls",
            name=f"{prefix}dogleg severity [deg/30 m]",
            plot_legend=rrb.PlotLegend(corner="RightTop"),
        ),
        column_shares=[3, 2],
    )


def well_tab(wells: list[tuple[str, WellContents]]) -> rrb.Container:
    """A tab named ``Well``: :func:`well_views` of each ``(label, contents)``, one row per run."""
    several = len(wells) > 1
    return rrb.Vertical(*[well_views(w, label if several else "") for label, w in wells], name="Well")
