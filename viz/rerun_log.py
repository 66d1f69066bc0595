"""Offline runs into a Rerun recording: one ``send_columns`` call per signal, never one per sample.

Entity paths (``{run}`` is the run's label, a path-safe slug; ``{f}`` a filter name slug)::

    /{run}/world/bha/{body}/{geom}      the MuJoCo geometry (static), bodies posed over time
    /{run}/world/tool_axis/{truth,f}    the tool axis beyond the bit (arrow)
    /{run}/world/toolface/{truth,f}     the toolface marker (arrow along the tool x axis)
    /{run}/world/gravity                the gravity direction (static arrow)
    /{run}/accel/{x,y,z}/raw            raw accelerometer, m/s^2 (Fig. 4)
    /{run}/accel/{x,y,z}/gravity_truth  the noise-free gravity reading, where the truth has it
    /{run}/accel/{x,y,z}/{f}            each filter's filtered accelerometer H(q)
    /{run}/attitude/{inclination,azimuth,toolface}/{truth,raw,f}   degrees (Fig. 5)
    /{run}/attitude/{angle}/{f}/sigma   the edges of the +-1 sigma band (two series)
    /{run}/attitude/{angle}/band/{f}    its fill (``BAND_LINES`` series, see :func:`log_band`)
    /{run}/drilling/rpm/{measured,truth}, /{run}/drilling/wob_kN, /{run}/drilling/wall_force_kN,
    /{run}/drilling/rib_extension_mm/rib{i}

The timeline is ``time`` (a duration, seconds of the stream's ``t_s``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import rerun as rr
from numpy.typing import NDArray

from rssbench.filter.geometry.attitude import rotate_to_nav, turn_angle
from rssbench.filter.interface.base import AttitudeStream
from rssbench.sim.stream import SensorStream
from rssbench.viz import rerun_bha
from rssbench.viz.style import AXES, GRAVITY_TRUTH_LABEL, filtered_label, rgb

if TYPE_CHECKING:  # rerun_well imports this module
    from rssbench.viz.rerun_well import WellContents

Array = NDArray[np.float64]

TIMELINE = "time"
#: angle key of the survey -> entity name
ANGLE_PATHS = {"inc": "inclination", "azi": "azimuth", "tf": "toolface"}
BAND_ALPHA = 110
#: Rerun 0.41 draws a time series as lines (``SeriesLines``) or points (``SeriesPoints``) and has
#: no filled area between two series (checked in the installed SDK: no such archetype, nor a fill
#: option on either), so the +-1 sigma band is drawn as ``BAND_LINES`` wide, faint lines evenly
#: spaced between its edges, which are thin lines exactly at -1 and +1 sigma: the fill looks solid
#: where the band is narrower than about ``BAND_LINES`` x ``BAND_WIDTH`` pixels on screen and
#: hatched where it is wider (a filter's first seconds); it may spill half a line width beyond the
#: edges. Edges and fill share one name, so the legend shows the band once. The viewer draws a
#: plot's series in the order of their entity paths: the fills live under ``band/`` (before every
#: filter's name) so that the estimates are drawn over them.
BAND_LINES = 12
BAND_WIDTH = 9.0
BAND_FILL_ALPHA = 25
#: a sigma beyond this is drawn as this: a filter that knows nothing says pi or more (the band
#: would stretch the axis over thousands of degrees)
SIGMA_CAP_DEG = 180.0


def slug(name: str) -> str:
    """A path-safe entity path part: ``paper-ukf (no noise model)`` -> ``paper-ukf_no_noise_model``."""
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")
    return s or "_"


def time_column(t_s: Array) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, dtype=np.float64))


def degrees(key: str, values_rad: Array) -> Array:
    """Angles as shown: degrees, azimuth and toolface in [0, 360)."""
    deg = np.rad2deg(np.asarray(values_rad, dtype=np.float64))
    return deg if key == "inc" else turn_angle(deg, 360.0)


def series(
    rec: rr.RecordingStream,
    path: str,
    times: rr.TimeColumn,
    values: Array,
    names: list[str],
    colors: list[tuple[int, ...]],
    widths: list[float] | None = None,
) -> None:
    """A scalar series (``(N,)`` or ``(N, k)`` values): its style once (static), its values in one call."""
    rec.log(
        path, rr.SeriesLines(names=names, colors=colors, widths=widths or [1.5] * len(names)), static=True
    )
    rec.send_columns(
        path, indexes=[times], columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64))
    )


@dataclass
class RunContents:
    """What one run put into the recording (the blueprint's views follow it)."""

    root: str
    label: str
    drilling: list[str] = field(default_factory=list)  #: sub-paths under drilling/
    has_3d: bool = False
    eye: tuple[Array, Array] | None = None  #: 3D camera (position, look target), NED
    zoom: dict[str, tuple[float, float]] = field(default_factory=dict)  #: angle path -> y range
    well: WellContents | None = None  #: the well paths drawn; None: the hole stood still


def band_name(name: str) -> str:
    """The legend name of a filter's +-1 sigma band."""
    return f"{name} ±1 sigma"


def band(value: Array, sigma_deg: Array) -> tuple[Array, Array]:
    """The band's edges ``(N, 2)`` (value -+ sigma) and fill ``(N, BAND_LINES)``, sigma capped at
    ``SIGMA_CAP_DEG``."""
    value = np.asarray(value, dtype=np.float64)
    sigma = np.minimum(np.asarray(sigma_deg, dtype=np.float64), SIGMA_CAP_DEG)
    k = np.linspace(-1.0, 1.0, BAND_LINES + 2)[1:-1]
    return np.column_stack([value - sigma, value + sigma]), value[:, None] + sigma[:, None] * k[None, :]


def log_band(
    rec: rr.RecordingStream,
    path: str,
    fill_path: str,
    times: rr.TimeColumn,
    value: Array,
    sigma_deg: Array,
    name: str,
    color: str,
) -> None:
    """The +-1 sigma band around ``value``: its edges under ``path`` (two series), its fill under
    ``fill_path`` (``BAND_LINES`` series between them), all named :func:`band_name`."""
    label = band_name(name)
    edges, fill = band(value, sigma_deg)
    series(rec, path, times, edges, [label] * 2, [rgb(color, BAND_ALPHA)] * 2, [0.6, 0.6])
    series(
        rec, fill_path, times, fill, [label] * BAND_LINES, [rgb(color, BAND_FILL_ALPHA)] * BAND_LINES,
        [BAND_WIDTH] * BAND_LINES,
    )  # fmt: skip


def log_accel(rec, root: str, stream: SensorStream, results: dict[str, AttitudeStream], times) -> None:
    """Fig. 4 as series: raw, the gravity truth (where known) and every filter, per axis."""
    err = stream.truth.extra.get("accel_error_mps2") if stream.truth is not None else None
    for i, ax in enumerate(AXES):
        base = f"{root}/accel/{ax}"
        series(rec, f"{base}/raw", times, stream.accel_mps2[:, i], ["raw"], [rgb("raw")], [0.8])
        if err is not None:
            g = stream.accel_mps2[:, i] - err[:, i]
            series(rec, f"{base}/gravity_truth", times, g, [GRAVITY_TRUTH_LABEL], [rgb("truth")], [1.0])
        for name, att in results.items():
            if name == "raw":  # its "filtered" accelerometer is the raw one
                continue
            series(
                rec,
                f"{base}/{slug(name)}",
                times,
                att.accel_filt_mps2[:, i],
                [filtered_label(name)],
                [rgb(name)],
                [1.5],
            )


def log_attitude(rec, root: str, stream: SensorStream, results: dict[str, AttitudeStream], times) -> dict:
    """Fig. 5 as series: truth, raw survey and every filter with its +-1 sigma band; returns
    y ranges that zoom on the truth (as the figure does)."""
    zoom = {}
    for key, angle in ANGLE_PATHS.items():
        base = f"{root}/attitude/{angle}"
        if stream.truth is not None:
            true = degrees(key, getattr(stream.truth, f"{key}_rad"))
            series(rec, f"{base}/truth", times, true, ["truth"], [rgb("truth")], [1.2])
            half = {"inc": 4.0, "azi": 30.0, "tf": 30.0}[key]
            if np.ptp(true) < 2 * half:
                zoom[angle] = (float(true.min() - half), float(true.max() + half))
            elif key != "inc":  # a turning angle: the circle, not the autoscale of the bands
                zoom[angle] = (0.0, 360.0)
        for name, att in results.items():
            value = degrees(key, getattr(att, f"{key}_rad"))
            width = 0.6 if name == "raw" else 1.5
            series(rec, f"{base}/{slug(name)}", times, value, [name], [rgb(name)], [width])
            sigma = np.rad2deg(getattr(att, f"{key}_sigma_rad"))
            if name != "raw" and np.isfinite(sigma).any():
                log_band(
                    rec,
                    f"{base}/{slug(name)}/sigma",
                    f"{base}/band/{slug(name)}",
                    times,
                    value,
                    sigma,
                    name,
                    name,
                )
    return zoom


def log_drilling(rec, root: str, stream: SensorStream, times) -> list[str]:
    """rpm, weight on bit, rib extension and wall-contact force, where the stream has them."""
    extra = stream.truth.extra if stream.truth is not None else {}
    base = f"{root}/drilling"
    logged = []
    if stream.rpm is not None:
        series(rec, f"{base}/rpm/measured", times, stream.rpm, ["rpm (measured)"], [rgb("rpm")], [0.8])
        logged.append("rpm")
    if "true_rpm" in extra:
        series(rec, f"{base}/rpm/truth", times, extra["true_rpm"], ["rpm (truth)"], [rgb("truth")], [1.2])
        logged.append("rpm")
    if "true_wob_N" in extra:
        series(rec, f"{base}/wob_kN", times, extra["true_wob_N"] * 1e-3, ["weight on bit [kN]"], [rgb("wob")])
        logged.append("wob_kN")
    for i in range(3):
        key = f"true_rib{i}_ext_mm"
        if key in extra:
            series(
                rec, f"{base}/rib_extension_mm/rib{i}", times, extra[key], [f"rib{i} [mm]"], [rgb(f"rib{i}")]
            )
            logged.append("rib_extension_mm")
    if "true_wall_force_N" in extra:
        series(
            rec,
            f"{base}/wall_force_kN",
            times,
            extra["true_wall_force_N"] * 1e-3,
            ["wall contact [kN]"],
            [rgb("wall force")],
        )
        logged.append("wall_force_kN")
    return list(dict.fromkeys(logged))


def log_world(
    rec, root: str, stream: SensorStream, results: dict[str, AttitudeStream], times, model: mujoco.MjModel
) -> tuple[Array, Array]:
    """The 3D view: the BHA from ``model``, the tool axis and toolface of the truth and of each
    filter, gravity. Returns the camera (position, look target)."""
    world = f"{root}/world"
    rec.log(world, rr.ViewCoordinates.FRD, static=True)  # NED: x north (forward), y east, z down
    origins = rerun_bha.log_bha(rec, f"{world}/bha", model, stream, times)
    if stream.truth is not None:
        rerun_bha.log_axes(rec, world, "truth", "truth", stream.truth.q_nb, origins, times, rgb("truth"))
    for name, att in results.items():
        rerun_bha.log_axes(rec, world, slug(name), name, att.q_nb, origins, times, rgb(name))
    rerun_bha.log_gravity(rec, world, origins[0], rgb("gravity"))
    target = origins[0]
    q0 = stream.truth.q_nb[0] if stream.truth is not None else np.array([1.0, 0.0, 0.0, 0.0])
    axis = rotate_to_nav(q0, np.array([0.0, 0.0, 1.0]))
    # Look at the bit from the side and above (up is -z), 2 m away.
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([0.0, 1.0, 0.0])
    eye = target + 1.0 * side - 0.5 * axis + np.array([0.0, 0.0, -0.5])
    return eye, target


def log_run(
    rec: rr.RecordingStream,
    label: str,
    stream: SensorStream,
    results: dict[str, AttitudeStream],
    model: mujoco.MjModel | None = None,
    draw_3d: bool = True,
) -> RunContents:
    """Log one run (a stream and the filters' outputs on it) under ``/{slug(label)}``.

    ``model`` is the MuJoCo model the stream came from; without one the 3D view uses the default
    scenario's BHA (:func:`rerun_bha.model_for_stream`). ``draw_3d=False`` skips the 3D view.
    """
    root = f"/{slug(label)}"
    times = time_column(stream.t_s)
    out = RunContents(root=root, label=label)
    log_accel(rec, root, stream, results, times)
    out.zoom = log_attitude(rec, root, stream, results, times)
    out.drilling = log_drilling(rec, root, stream, times)
    if results:  # the well path, where the hole advances (rerun_well imports this module)
        from rssbench.viz.rerun_well import log_well

        out.well = log_well(rec, stream, results, root=root)
    if draw_3d and len(stream):
        out.eye = log_world(rec, root, stream, results, times, model or rerun_bha.model_for_stream(stream))
        out.has_3d = True
    return out
