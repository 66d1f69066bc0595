"""The site and tool flags, the same on every command that filters data (``filter``, ``compare``,
``hil run``, ``hil replay``, ``sweep``): what they are, how they are read (:mod:`rssbench.sim.describe`),
and the one line each command prints about what it used and what it will estimate."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

#: what rss-ukf learns by itself, by what the user did not give (the line the commands print),
#: and the channels each needs
_ESTIMATED = (
    ("total_field_nT", "the reference field's total and dip (|B| and <G . B>)", ("mag",)),
    ("radial_offset_m", "the sensor's lever arm (from the rotation: w x (w x r) + w' x r)", ("gyro",)),
)
#: what it estimates whatever was given (its default: the velocity state, rss_ukf.RssUKFParams),
#: by the channels the file has
_ALWAYS_GYRO = (
    "gyro bias, velocity (bounded: the accelerometer's mean goes to zero), the accelerometer's and the "
    "gyro's white noise"
)
_NO_GYRO = "velocity (bounded: the accelerometer's mean goes to zero), the accelerometer's white noise"
_TOOLFACE_RATE = "the rate from the magnetic toolface (no gyro)"
_MAG = "the magnetometer's hard iron (while the tool turns)"
_NO_MAG = "the horizontal earth rate across the azimuth (no magnetometer: the heading is unknown)"
_ALWAYS = f"{_ALWAYS_GYRO}, {_MAG} or, without a magnetometer, the horizontal earth rate across the azimuth"
#: with gravity given (a site, --gravity, the file) the accelerometer's bias, else gravity itself
_GRAVITY = {
    True: "the accelerometer's bias (its vertical specific force against the given gravity)",
    False: "gravity (the accelerometer's mean vertical reading: nobody gave it)",
}


def add_description_args(
    p: argparse.ArgumentParser,
    title: str = "site and tool (flags win over --tool, which wins over a STREAM.toml sidecar and the "
    "file's metadata)",
) -> argparse._ArgumentGroup:
    """The flags ``--site``, ``--field-total``, ``--dip``, ``--declination``, ``--gravity``,
    ``--latitude`` and ``--tool``, in a group titled ``title`` (returned, for a command's own
    flags beside them)."""
    g = p.add_argument_group(title)
    g.add_argument(
        "--site",
        metavar="LAT,LON[,DATE[,TVD_M]]",
        help="where the tool is: degrees north and east, ISO date (default 2026-12-01), true vertical "
        "depth in m (default 0): gives the IGRF field and declination and WGS-84 normal gravity",
    )
    g.add_argument("--field-total", type=str, metavar="NT", help="total field, nT (default: --site's IGRF)")
    g.add_argument("--dip", type=str, metavar="DEG", help="dip, degrees down (default: --site's IGRF)")
    g.add_argument(
        "--declination",
        type=str,
        metavar="DEG",
        help="declination, degrees east: true azimuth "
        "(default: --site's IGRF, the file's, else none: magnetic azimuth)",
    )
    g.add_argument(
        "--gravity",
        type=str,
        metavar="M_S2",
        help="local gravity, m/s^2 (default: --site's normal gravity, the file's, else estimated online)",
    )
    g.add_argument(
        "--latitude",
        type=str,
        metavar="DEG",
        help="latitude for the earth rate and normal gravity (default: --site's, the file's, else 36)",
    )
    g.add_argument(
        "--tool",
        metavar="FILE.toml|NAME",
        help="the tool's description: sensor axes, radius, delays, ranges (a file, or a built-in: "
        "rssbench.sim.tool.builtin_tools(); default: a STREAM.toml sidecar, else the file's metadata)",
    )
    return g


def description_from_args(args: argparse.Namespace, stream_path: str | Path | None):
    """The :class:`rssbench.sim.describe.Description` of the flags (and a stream's sidecar)."""
    from rssbench.sim.describe import describe, site_from_flags

    site = site_from_flags(
        site=args.site,
        field_total_nT=args.field_total,
        dip_deg=args.dip,
        declination_deg=args.declination,
        gravity_mps2=args.gravity,
        latitude_deg=args.latitude,
    )
    return describe(stream_path, site, args.tool)


def describe_line(
    command: str,
    description,
    stream_meta: dict[str, Any],
    filter_name: str | None,
    channels: tuple[str, ...] | None = None,
) -> None:
    """One line on stderr: the site and tool used, and what the filter estimates itself (of the
    ``channels`` the file has, ``"mag"`` and ``"gyro"``; None: not known yet, all that may be)."""
    line = f"rssbench {command}: {description.summary(stream_meta)}"
    meta = {**stream_meta, **description.meta()}
    if filter_name in ("rss-ukf", "rss-rts"):
        if channels is None:
            always, has = _ALWAYS, ("mag", "gyro")
        else:
            has = channels
            parts = [_ALWAYS_GYRO if "gyro" in has else _NO_GYRO]
            if "mag" in has:
                parts += [] if "gyro" in has else [_TOOLFACE_RATE]
                parts.append(_MAG)
            elif "gyro" in has:  # the earth rate's state needs the gyro's rate
                parts.append(_NO_MAG)
            always = ", ".join(parts)
        learnt = [what for key, what, needs in _ESTIMATED if key not in meta and all(c in has for c in needs)]
        learnt.insert(0, _GRAVITY["g_mps2" in meta])
        line += f"; rss-ukf estimates: {always}" + "".join(f", {w}" for w in learnt)
    print(line, file=sys.stderr, flush=True)


def stream_channels(stream) -> tuple[str, ...]:
    """The optional channels a stream has: ``"mag"``, ``"gyro"``."""
    return tuple(c for c, a in (("mag", stream.mag_nT), ("gyro", stream.gyro_rps)) if a is not None)
