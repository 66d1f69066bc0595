"""Matplotlib figures of the reports: the paper's Fig. 4 and Fig. 5, from our own runs.

How Fig. 5 draws angles, so that no series misleads:

- Azimuth and toolface are drawn wrapped, in [0, 360) (or in [-180, 180) where the truth sits
  near north / high side), and a line is broken (a NaN inserted) wherever two consecutive samples
  jump by more than 180 deg: no line is drawn across the wrap. Where the truth toolface turns
  (a strapdown sensor: more than two turns in the run) the panel shows the toolface error,
  estimate - truth in [-180, 180), since the toolface itself is then a dense sawtooth nobody can
  read at the scale of a whole run.
- The +-1 sigma band is capped at +-180 deg (a filter that knows nothing about an angle reports
  a sigma of pi, or more: the band then covers the circle, not tens of thousands of degrees), and
  on wrapped axes it is drawn on both sides of the wrap.
- Each axis zooms on the truth (the raw survey scatters over tens of degrees), widens to show
  a filter whose settled estimate lies outside the zoom (up to ``MAX_ZOOM_FACTOR`` times the
  zoom; the full circle for azimuth and toolface), and names in a line above the panel every
  series with less than half of its settled samples inside the limits, with its RMS error:
  ``paper-ukf off scale: RMS 9.2 deg`` (none inside) or ``raw clipped: RMS 22.3 deg`` (some).
- Filters whose outputs are identical (within ``SAME_DEG`` on every angle) are drawn once solid
  and then dashed on top, and the legend says so: ``filterpy-ukf (= paper-ukf)``.
- Legends sit above the axes, outside the data.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import FuncFormatter

from rssbench.filter.geometry.min_curvature import MinCurvature
from rssbench.filter.interface.base import AttitudeStream
from rssbench.sim.atomic import save_figure
from rssbench.sim.stream import Quality, SensorStream
from rssbench.viz.style import GRAVITY_TRUTH_LABEL, accel_label, angle_label, color, filtered_label

#: half-width of the zoom around the truth, degrees
ZOOM_HALF_DEG = {"inc": 4.0, "azi": 30.0, "tf": 30.0}
#: the zoom widens to show a filter up to this many times its width (then: off scale, or the circle)
MAX_ZOOM_FACTOR = 3.0
#: a series is on scale when at least this fraction of its settled samples lies inside the limits
ON_SCALE_FRACTION = 0.5
#: two filters are drawn as one (the second dashed on top) when no angle differs by more than this
SAME_DEG = 0.05
#: the truth toolface turns more than this many times in the run: the panel shows the error
SPINNING_TURNS = 2.0
#: a line is broken where consecutive wrapped samples jump by more than this
WRAP_JUMP_DEG = 180.0
SIGMA_CAP_DEG = 180.0
#: the pattern of the n-th filter drawn on top of an identical one
DASHES = ((0, (4, 3)), (2, (2, 5)), (0, (1, 4)))
OFF_SCALE_RE = re.compile(r"^(.*?) (?:off scale|clipped)(?::|$)")


def _finish(fig: plt.Figure, axes, path: Path) -> Path:
    axes[-1].set_xlabel("time [s]")
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def _legend_above(fig: plt.Figure, ax: plt.Axes, ncol: int, title: str) -> None:
    """The title above the axes and the figure's legend with ``ax``'s entries below them
    (constrained layout makes room for both)."""
    fig.suptitle(title)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", fontsize=8, ncol=min(ncol, len(handles)))


def fig4_accelerometer(
    stream: SensorStream, filtered: AttitudeStream, path: Path, title: str, window_s: float = 20.0
) -> Path:
    """Fig. 4: raw vs filtered accelerometer per axis (and the noise-free truth)."""
    t = stream.t_s - stream.t_s[0]
    keep = t <= t[-1]
    keep &= t >= max(0.0, t[-1] - window_s)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True, layout="constrained")
    err = stream.truth.extra.get("accel_error_mps2") if stream.truth is not None else None
    g_true = stream.accel_mps2 - err if err is not None else None
    for i, ax in enumerate(axes):
        ax.plot(t[keep], stream.accel_mps2[keep, i], color=color("raw"), lw=0.7, label="raw")
        ax.plot(
            t[keep],
            filtered.accel_filt_mps2[keep, i],
            color=color(filtered.meta["filter"]),
            lw=1.4,
            label=filtered_label(filtered.meta["filter"]),
        )
        if g_true is not None:
            ax.plot(
                t[keep], g_true[keep, i], color=color("truth"), lw=0.8, ls="--", label=GRAVITY_TRUTH_LABEL
            )
        ax.set_ylabel(accel_label(i))
        ax.grid(alpha=0.3)
    _legend_above(fig, axes[0], 3, title)
    return _finish(fig, axes, path)


# -- Fig. 5 ------------------------------------------------------------------------------------------


def wrap_deg(deg: np.ndarray, lo: float) -> np.ndarray:
    """Angles in degrees wrapped into ``[lo, lo + 360)``."""
    return np.mod(np.asarray(deg, dtype=np.float64) - lo, 360.0) + lo


def break_at_wraps(t: np.ndarray, *columns: np.ndarray, jump: float = WRAP_JUMP_DEG):
    """``t`` and each column with a NaN row inserted between consecutive samples whose first
    column jumps by more than ``jump``: a line drawn through them stops at the wrap."""
    y = columns[0]
    at = np.flatnonzero(np.abs(np.diff(y)) > jump) + 1
    if not at.size:
        return (t, *columns)
    mid = 0.5 * (t[at - 1] + t[at])
    return (np.insert(t, at, mid), *(np.insert(np.asarray(c, np.float64), at, np.nan) for c in columns))


def off_scale_names(note: str) -> set[str]:
    """The series an axis' off-scale line names (the inverse of how Fig. 5 writes it)."""
    names = set()
    for part in note.split("  ·  "):
        hit = OFF_SCALE_RE.match(part.strip())
        if hit:
            names.add(hit.group(1))
    return names


@dataclass
class _Panel:
    key: str  #: inc, azi, tf
    ylabel: str
    lo: float | None  #: the wrap's lower end (None: inclination, not wrapped)
    truth: np.ndarray | None  #: degrees, as drawn
    values: dict[str, np.ndarray] = field(default_factory=dict)  #: degrees, as drawn
    sigma: dict[str, np.ndarray] = field(default_factory=dict)  #: degrees


def _identical(results: dict[str, AttitudeStream]) -> dict[str, str]:
    """name -> the earlier filter it is identical to (within ``SAME_DEG`` on every angle)."""
    same: dict[str, str] = {}
    names = list(results)
    for i, name in enumerate(names):
        a = results[name]
        for first in names[:i]:
            if first in same or name == "raw" or first == "raw":
                continue
            b = results[first]
            if len(a) != len(b):
                continue
            ok = True
            for key in ("inc", "azi", "tf"):
                x, y = getattr(a, f"{key}_rad"), getattr(b, f"{key}_rad")
                if not np.array_equal(np.isfinite(x), np.isfinite(y)):
                    ok = False
                    break
                d = np.rad2deg(np.abs(np.mod(x - y + np.pi, 2 * np.pi) - np.pi))
                if np.nanmax(d, initial=0.0) > SAME_DEG:
                    ok = False
                    break
            if ok:
                same[name] = first
                break
    return same


def _true_tf(att: AttitudeStream, truth, declination_rad: float | None) -> np.ndarray:
    """The truth a filter's toolface is compared with (as the metrics do: magnetic toolface,
    azimuth + toolface, where the filter flags near vertical)."""
    true_azi = truth.azi_rad
    if att.meta.get("north") == "magnetic" and declination_rad is not None:
        true_azi = true_azi - declination_rad
    near_vertical = (att.quality & Quality.NEAR_VERTICAL) != 0
    return np.where(near_vertical, true_azi + truth.tf_rad, truth.tf_rad)


def _panels(stream: SensorStream, results: dict[str, AttitudeStream], declination_rad) -> list[_Panel]:
    tr = stream.truth
    panels = []
    for key in ("inc", "azi", "tf"):
        true = None if tr is None else np.rad2deg(getattr(tr, f"{key}_rad"))
        spinning = (
            key == "tf"
            and tr is not None
            and abs(np.nansum(np.mod(np.diff(tr.tf_rad) + np.pi, 2 * np.pi) - np.pi))
            > SPINNING_TURNS * 2 * np.pi
        )
        if key == "inc":
            p = _Panel(key, angle_label(key), None, true)
        elif spinning:
            p = _Panel(key, "toolface - truth [deg]", -180.0, np.zeros_like(true))
        else:
            lo = 0.0
            if true is not None and np.isfinite(true).any():
                c = np.rad2deg(np.angle(np.nanmean(np.exp(1j * np.deg2rad(true)))))  # circular mean
                c = float(np.mod(c, 360.0))
                if not ZOOM_HALF_DEG[key] <= c <= 360.0 - ZOOM_HALF_DEG[key]:
                    lo = -180.0  # the truth sits near north / high side: no wrap through it
            p = _Panel(key, angle_label(key), lo, None if true is None else wrap_deg(true, lo))
        for name, att in results.items():
            est = np.rad2deg(getattr(att, f"{key}_rad"))
            if spinning:
                est = wrap_deg(est - np.rad2deg(_true_tf(att, tr, declination_rad)), -180.0)
            elif p.lo is not None:
                est = wrap_deg(est, p.lo)
            p.values[name] = est
            p.sigma[name] = np.minimum(np.rad2deg(getattr(att, f"{key}_sigma_rad")), SIGMA_CAP_DEG)
        panels.append(p)
    return panels


def _inside(v: np.ndarray, lim: tuple[float, float]) -> float:
    """The fraction of the finite samples of ``v`` inside ``lim`` (0 where none is finite)."""
    v = v[np.isfinite(v)]
    return float(np.mean((v >= lim[0]) & (v <= lim[1]))) if v.size else 0.0


def _limits(p: _Panel, keep: np.ndarray) -> tuple[float, float]:
    """The y limits: the truth's zoom, widened for filters whose settled estimate is outside it."""
    full = (p.lo, p.lo + 360.0) if p.lo is not None else (0.0, 180.0)
    half = ZOOM_HALF_DEG[p.key]
    lim = None
    if p.truth is not None and np.isfinite(p.truth).any():
        v = p.truth[np.isfinite(p.truth)]
        if np.ptp(v) < 2 * half:
            lim = (float(v.min() - half), float(v.max() + half))
        elif p.lo is not None:
            return full
    filters = [n for n in p.values if n != "raw"]
    if lim is None:  # no truth: the filters' settled range
        if p.lo is not None:
            return full
        pooled = np.concatenate([p.values[n][keep] for n in filters] or [np.array([0.0, 180.0])])
        pooled = pooled[np.isfinite(pooled)]
        if not pooled.size:
            return full
        lo, hi = np.percentile(pooled, [1, 99])
        pad = max(0.1 * (hi - lo), 0.5)
        return max(float(lo - pad), 0.0), min(float(hi + pad), 180.0)
    span = lim[1] - lim[0]
    for name in filters:
        v = p.values[name][keep]
        v = v[np.isfinite(v)]
        if not v.size or _inside(v, lim) >= ON_SCALE_FRACTION:
            continue
        lo, hi = np.percentile(v, [5, 95])
        pad = 0.05 * span
        wider = (min(lim[0], float(lo - pad)), max(lim[1], float(hi + pad)))
        if p.lo is None:
            wider = (max(wider[0], 0.0), min(wider[1], 180.0))
        if wider[1] - wider[0] <= MAX_ZOOM_FACTOR * span:
            lim = wider
        elif p.lo is not None:
            return full  # the circle shows every azimuth and toolface
    return lim


def _rms_deg(att: AttitudeStream, stream: SensorStream, key: str, settle_s: float, declination_rad) -> float:
    from rssbench.filter.metrics.truth import attitude_errors

    if stream.truth is None:
        return float("nan")
    return attitude_errors(att, stream.truth, stream.t_s, settle_s, declination_rad)[key].rms_deg


def fig5_attitude(
    stream: SensorStream,
    results: dict[str, AttitudeStream],
    path: Path,
    title: str,
    declination_deg: float | None = None,
    settle_s: float | None = None,
) -> Path:
    """Fig. 5: inclination, azimuth and toolface before and after filtering, with the truth.

    ``settle_s`` (default: a third of the run, at most 60 s, as ``rssbench demo``) is the start
    of the samples that decide what is on scale and of the RMS errors the off-scale notes quote;
    ``declination_deg`` is the one the errors use (default: the stream's, as the tables).
    """
    t = stream.t_s - stream.t_s[0]
    if settle_s is None:
        settle_s = min(60.0, float(t[-1]) / 3.0) if t.size else 0.0
    if declination_deg is None:
        declination_deg = stream.meta.get("declination_deg")
    declination = float(np.deg2rad(declination_deg)) if declination_deg is not None else None
    keep = t >= settle_s
    same = _identical(results)
    on_top = {name: i for i, name in enumerate(n for n in results if n in same)}
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, layout="constrained")
    for ax, p in zip(axes, _panels(stream, results, declination), strict=True):
        lim = _limits(p, keep)
        for i, name in enumerate(results):
            v, s = p.values[name], p.sigma[name]
            label = f"{name} (= {same[name]})" if name in same else name
            # in the order given, each over the ones before (a copy over the one it equals)
            style = {
                "color": color(name),
                "lw": 0.5 if name == "raw" else 1.3,
                "label": label,
                "zorder": 2 + i / 100,
            }
            if name in same:  # dashed and thinner, so that the colour of the one below shows
                style.update(ls=DASHES[on_top[name] % len(DASHES)], lw=0.9)
            if p.lo is not None:
                tt, vv, ss = break_at_wraps(t, v, s)
            else:
                tt, vv, ss = t, v, s
            ax.plot(tt, vv, **style)
            if name != "raw" and name not in same and np.isfinite(s).any():
                shifts = (-360.0, 0.0, 360.0) if p.lo is not None else (0.0,)
                for k in shifts:
                    ax.fill_between(tt, vv - ss + k, vv + ss + k, color=color(name), alpha=0.2, lw=0)
        if p.truth is not None:
            tt, vv = break_at_wraps(t, p.truth) if p.lo is not None else (t, p.truth)
            ax.plot(tt, vv, color=color("truth"), lw=1.0, ls="--", label="truth", zorder=6)
        ax.set_ylim(*lim)
        if p.lo is not None and lim[1] - lim[0] >= 360.0:
            ax.set_yticks(np.arange(p.lo, p.lo + 361.0, 90.0))
        ax.set_ylabel(p.ylabel)
        ax.grid(alpha=0.3)
        notes = []
        for name in results:
            inside = _inside(p.values[name][keep], lim)
            if inside >= ON_SCALE_FRACTION:
                continue
            rms = _rms_deg(results[name], stream, p.key, settle_s, declination)
            what = "off scale" if inside < 0.05 else "clipped"
            notes.append(f"{name} {what}: RMS {rms:.1f} deg" if np.isfinite(rms) else f"{name} {what}")
        if notes:
            ax.set_title("  ·  ".join(notes), loc="left", fontsize=8, color="#555555")
        if p.ylabel != angle_label(p.key):  # the error of a turning toolface
            ax.set_title(
                "the tool turns: the toolface error is drawn", loc="right", fontsize=8, color="#555555"
            )
    _legend_above(fig, axes[0], 5, title)
    return _finish(fig, axes, path)


def error_distributions(
    stream: SensorStream,
    results: dict[str, AttitudeStream],
    path: Path,
    title: str,
    settle_s: float,
    declination_rad: float | None = None,
) -> Path:
    """Box plots of |error| per filter for inclination, azimuth and toolface (after ``settle_s``)."""
    from rssbench.filter.geometry.attitude import wrap_pi

    tr = stream.truth
    keep = stream.t_s >= stream.t_s[0] + settle_s
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), sharey=False)
    names = list(results)
    for ax, key, label in zip(
        axes, ("inc", "azi", "tf"), ("inclination", "azimuth", "toolface"), strict=True
    ):
        data = []
        for name in names:
            att = results[name]
            est = {"inc": att.inc_rad, "azi": att.azi_rad, "tf": att.tf_rad}[key]
            true = {"inc": tr.inc_rad, "azi": tr.azi_rad, "tf": tr.tf_rad}[key]
            if key == "azi" and att.meta.get("north") == "magnetic" and declination_rad is not None:
                true = true - declination_rad
            e = np.abs(np.rad2deg(wrap_pi(est[keep] - true[keep])))
            data.append(e[np.isfinite(e)])
        box = ax.boxplot(data, showfliers=False, patch_artist=True)
        for patch, name in zip(box["boxes"], names, strict=True):
            patch.set_facecolor(color(name))
            patch.set_alpha(0.6)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=35, ha="right", fontsize=8)
        ax.set_yscale("log")
        ax.set_title(f"|{label} error| [deg]")
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


# -- trajectory ----------------------------------------------------------------------------------------

#: the hole must advance at least this far (measured depth, m) to be drawn: a shorter one is a dot
#: (a straight scenario has no rate of penetration; a few seconds at 30 m/h drill centimetres)
MIN_ADVANCE_M = 1.0


@dataclass(frozen=True)
class WellPaths:
    """The minimum-curvature paths of the truth and of each filter, surveyed at the same stations
    (the truth's measured depth every ``every_m``, and its first and last sample), in NED metres
    relative to the first station; the views of the well (:func:`fig_trajectory`, Rerun's
    :mod:`rssbench.viz.rerun_well`) all draw these."""

    t_s: np.ndarray  #: when the sensor reached each station
    truth: MinCurvature
    filters: dict[str, MinCurvature] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)  #: filter -> why it has no path


def hole_md(stream: SensorStream) -> np.ndarray | None:
    """The sensor's measured depth (``true_md_m``), or None where the stream has none or the hole
    advances less than ``MIN_ADVANCE_M``."""
    md = None if stream.truth is None else stream.truth.extra.get("true_md_m")
    if md is None or len(md) < 2:
        return None
    md = np.asarray(md, dtype=np.float64)
    if not np.isfinite(md).all() or md[-1] - md[0] < MIN_ADVANCE_M:
        return None
    return md


def well_paths(
    stream: SensorStream, results: dict[str, AttitudeStream], every_m: float = 30.0
) -> WellPaths | None:
    """The paths of the truth and of each filter in ``results`` (None where the hole does not
    advance: :func:`hole_md`).

    Every path starts at the first station (a survey's tie-in) and takes the truth's depths (the
    pipe tally). A filter whose azimuth refers to magnetic north is turned to true north with the
    stream's declination, where known. Filters with no azimuth (quality ``NO_MAGNETOMETER`` on
    every sample), with no finite attitude or of another length are in ``skipped`` instead.
    """
    from dataclasses import replace

    from rssbench.errors import InputError
    from rssbench.filter.geometry.min_curvature import stations
    from rssbench.filter.metrics.surveys import survey_positions

    md = hole_md(stream)
    if md is None:
        return None
    tr = stream.truth
    st = stations(stream.t_s, md, tr.inc_rad, tr.azi_rad, every_m)
    out = WellPaths(t_s=st.t_s, truth=survey_positions(tr, md, every_m, t_s=stream.t_s))
    declination = stream.meta.get("declination_deg")
    for name, att in results.items():
        if len(att) != len(stream):
            out.skipped[name] = f"{len(att)} samples, the stream has {len(stream)}"
            continue
        if len(att) and np.all((np.asarray(att.quality) & Quality.NO_MAGNETOMETER) != 0):
            out.skipped[name] = "no azimuth (no magnetometer)"
            continue
        if att.meta.get("north") == "magnetic" and declination is not None:
            att = replace(att, azi_rad=att.azi_rad + np.deg2rad(float(declination)))
        try:
            out.filters[name] = survey_positions(att, md, every_m, t_s=stream.t_s)
        except InputError as e:
            out.skipped[name] = str(e)
    return out


def vertical_section_azimuth(truth: MinCurvature) -> float:
    """The azimuth (rad) of the vertical section: from the first to the last station of ``truth``
    (north where the hole is vertical)."""
    n, e = truth.north_m[-1] - truth.north_m[0], truth.east_m[-1] - truth.east_m[0]
    return float(np.arctan2(e, n)) if np.hypot(n, e) > 1e-9 else 0.0


def fig_trajectory(
    stream: SensorStream,
    results: dict[str, AttitudeStream],
    path: Path,
    title: str,
    every_m: float = 30.0,
) -> Path | None:
    """The well: the vertical section (TVD, downward, against the horizontal displacement along the
    azimuth from the first to the last true station) and the plan view (north against east),
    the truth with its stations and each filter's minimum-curvature path, each filter's legend
    entry with its distance from the truth at the last station. Returns None and writes nothing
    where the hole does not advance (:func:`hole_md`)."""
    from rssbench.filter.metrics.surveys import position_error

    paths = well_paths(stream, results, every_m)
    if paths is None:
        return None
    vs_azi = vertical_section_azimuth(paths.truth)
    c, s = np.cos(vs_azi), np.sin(vs_azi)
    fig, (side, plan) = plt.subplots(1, 2, figsize=(11, 5.2), layout="constrained")
    for i, (name, mc) in enumerate([("truth", paths.truth), *paths.filters.items()]):
        if name == "truth":
            style = {"color": color("truth"), "lw": 2.2, "marker": "o", "ms": 4, "label": "truth"}
            style["zorder"] = 5
        else:
            off = position_error(paths.truth, mc).final_m
            style = {
                "color": color(name),
                "lw": 0.8 if name == "raw" else 1.4,
                "label": f"{name}: {off:.2f} m off at the last station",
                "zorder": 6 + i / 100,
            }
        side.plot(c * mc.north_m + s * mc.east_m, -mc.tvd_m, **style)
        plan.plot(mc.east_m, mc.north_m, **style)
    # TVD grows downward: the axis holds -TVD and its ticks say TVD (an inverted axis has its
    # limits upside down, which every reader of get_ylim() then has to know)
    side.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{-v + 0.0:g}"))
    side.set_xlabel(f"vertical section along {np.rad2deg(vs_azi) % 360.0:.1f}° [m]")
    side.set_ylabel("TVD below the first station [m]")
    side.set_title("vertical section", fontsize=9)
    plan.set_xlabel("east [m]")
    plan.set_ylabel("north [m]")
    plan.set_title("plan view", fontsize=9)
    for ax in (side, plan):
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    md = paths.truth.md_m
    note = f"MD {md[0]:.1f} to {md[-1]:.1f} m, {len(md)} stations every {every_m:g} m, minimum curvature"
    if paths.skipped:
        note += "  ·  not drawn: " + "; ".join(f"{n}: {why}" for n, why in paths.skipped.items())
    _legend_above(fig, side, 2, f"{title}\n{note}")
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path
