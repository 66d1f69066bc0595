"""What a sweep's filters are told about the site and the tool, and the simulated world that makes it true.

A sweep file (and the flags of ``rssbench sweep``, which win over it) may say::

    metadata = "user"                          # or "simulator" (the default)
    site = "36.1,-97.1,2026-12-01,2500"        # as --site; or a table [site] (latitude_deg, ...)
    tool = "mems-imu"                          # a built-in tool, or a tool TOML (relative to the file)

``metadata = "simulator"`` gives each filter the simulator's stream with its full metadata, as
``rssbench filter stream.parquet`` reads a file ``rssbench sim`` wrote. ``metadata = "user"``
gives it the stream as a real tool's plain CSV log would be (:func:`rssbench.sim.streamio.csv_view`:
no metadata at all), described only by a site and a tool (:mod:`rssbench.sim.describe`, the path of
``rssbench filter log.csv --site ... --tool ...``). In both modes the stream is first put in the
tool's sensor axes (:meth:`~rssbench.sim.tool.ToolDescription.to_sensor_axes`), as that tool
would log it, and the description turns it back.

The description is true of the simulated world, run by run:

- the site the filters get: in user mode, the scenario's own site (latitude, longitude, date and
  depth, and the field itself if its ``field_model`` is ``explicit``: what a user would type as
  ``--site`` and ``--field-total/--dip/--declination``), with a given site over it (a given latitude
  and longitude replace the scenario's location whole: ``--site LAT,LON`` means the default date
  and TVD 0, as everywhere); in simulator mode, only the given site, over the simulator's metadata;
- the world: the run's ``[site]`` is set to what that description states (latitude, longitude,
  date, depth; gravity to the description's, normal gravity unless ``--gravity``; the field to the
  IGRF there, or ``explicit`` with the description's values where any is given explicitly), and
  the simulated accelerometer's ``sensor.radial_offset_m`` to the tool's ``radius_m`` where it
  states one. A varied key that the description sets is refused (it could not vary).
- what the simulator cannot be: a tool's ``angle_deg`` other than 0 (the simulated sensor sits
  toward tool x) is refused; a tool's ranges, noise and delays are given to the filters as the
  tool states them while the simulated sensor keeps the scenario's (:func:`tool_mismatches`
  lists the differences, and ``rssbench sweep`` prints them).
"""

from __future__ import annotations

import datetime
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from rssbench.errors import InputError
from rssbench.sim.site import DEFAULT_DATE, SiteDescription
from rssbench.sim.tool import ToolDescription, builtin_tools

METADATA = ("simulator", "user")
#: the sweep-file keys this module reads
KEYS = ("metadata", "site", "tool")
#: the field values of a site; ``_SITE_FIELDS`` every value a site description can state
_FIELD_KEYS = ("total_field_nT", "dip_deg", "declination_deg")
_SITE_FIELDS = ("latitude_deg", "longitude_deg", "date", "tvd_m", *_FIELD_KEYS, "g_mps2")
#: what the results record of the meta the filters were given: column -> meta key
GIVEN_COLUMNS = {
    f"given_{k}": k
    for k in (
        "g_mps2",
        "latitude_deg",
        "total_field_nT",
        "dip_deg",
        "declination_deg",
        "radial_offset_m",
        "sensor_delay_s",
    )
}
#: tool meta keys the simulated sensor has too, with the scenario key that sets it (None: derived)
_SENSOR_FACTS = {
    "sensor_delay_s": None,
    "mag_delay_s": None,
    "gyro_delay_s": None,
    "accel_range_mps2": "sensor.accel.range_mps2",
    "mag_range_nT": "sensor.mag.range_nT",
    "gyro_range_rps": "sensor.gyro.range_rps",
    "accel_noise_mps2": "sensor.accel.noise_mps2",
    "accel_bias_mps2": "sensor.accel.bias_mps2",
    "mag_noise_nT": "sensor.mag.noise_nT",
    "gyro_noise_rps": "sensor.gyro.noise_rps",
}


@dataclass(frozen=True)
class SweepDescription:
    """What a sweep tells its filters: the mode, and the site and tool given (file and flags).

    Attributes
    ----------
    metadata : str
        ``"simulator"`` (the simulator's full metadata) or ``"user"`` (a plain log, the site and
        tool only).
    site : SiteDescription
        The site given (empty: none; in user mode each run's scenario site is the site then).
    tool : ToolDescription or None
        The tool given.
    """

    metadata: str = "simulator"
    site: SiteDescription = field(default_factory=SiteDescription)
    tool: ToolDescription | None = None

    @property
    def default(self) -> bool:
        """Today's behaviour: the simulator's metadata, no site, no tool (run ids as before)."""
        return self.metadata == "simulator" and self.site.empty and self.tool is None

    def key(self) -> dict[str, Any] | None:
        """A canonical plain-data form for run ids; None for the default description."""
        if self.default:
            return None
        tool = None
        if self.tool is not None:
            tool = {k: v for k, v in asdict(self.tool).items() if k not in ("source", "description")}
        site = {k: _plain(getattr(self.site, k)) for k in _SITE_FIELDS if getattr(self.site, k) is not None}
        return {"metadata": self.metadata, "site": site, "tool": tool}

    def fingerprint(self) -> str:
        """16 hex digits of :meth:`key` (``"default"`` for the default description)."""
        key = self.key()
        if key is None:
            return "default"
        blob = json.dumps(key, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def label(self) -> str:
        """One line: the mode, the site and the tool given."""
        site = site_text(self.site) or ("each run's scenario site" if self.metadata == "user" else "none")
        tool = f"{self.tool.name} ({self.tool.source})" if self.tool is not None else "none"
        return f"metadata = {self.metadata!r}, site: {site}, tool: {tool}"


def _plain(value: Any) -> Any:
    return value.isoformat() if isinstance(value, datetime.date) else value


# --------------------------------------------------------------------------- reading


def parse_description(data: dict[str, Any], source: str, folder: Path | None) -> SweepDescription:
    """The ``metadata``, ``site`` and ``tool`` keys of a sweep file, validated.

    Parameters
    ----------
    data : dict
        The parsed sweep file.
    source : str
        Its name, for messages.
    folder : Path or None
        Where a relative tool path is looked up (the sweep file's folder).
    """
    metadata = data.get("metadata", "simulator")
    if metadata not in METADATA:
        raise InputError(f"{source}: metadata = {metadata!r}, expected one of {list(METADATA)}")
    site = _site_key(data["site"], source) if "site" in data else SiteDescription()
    tool = _tool_key(data["tool"], source, folder) if "tool" in data else None
    return SweepDescription(metadata, site, tool)


def _site_key(value: Any, source: str) -> SiteDescription:
    if isinstance(value, str):
        return SiteDescription.parse(value, f"{source}: site")
    if isinstance(value, dict):
        site = SiteDescription.from_table(value, source)
        if site.longitude_deg is not None and site.latitude_deg is None:
            raise InputError(f"{source}: site.longitude_deg without site.latitude_deg, expected both")
        return site
    raise InputError(
        f"{source}: site = {value!r}, expected a string LAT,LON[,DATE[,TVD_M]] or a table [site]"
    )


def _tool_key(value: Any, source: str, folder: Path | None) -> ToolDescription:
    builtin = builtin_tools()
    if not isinstance(value, str) or not value:
        raise InputError(f"{source}: tool = {value!r}, expected a built-in tool {builtin} or a .toml path")
    path = Path(value)
    if path.suffix == ".toml":
        if folder is not None and not path.is_absolute():
            path = folder / path
        if not path.is_file():
            raise InputError(f"{source}: tool = {value!r}: no such tool file {path}, expected a tool TOML")
        return ToolDescription.load(path)
    if value not in builtin:
        raise InputError(f"{source}: tool = {value!r}, expected a built-in tool {builtin} or a .toml path")
    return ToolDescription.load(value)


def with_flags(
    desc: SweepDescription,
    metadata: str | None = None,
    site: SiteDescription | None = None,
    tool: ToolDescription | None = None,
) -> SweepDescription:
    """The file's description with the flags over it: ``--metadata`` and ``--tool`` replace the
    file's; the site flags win value by value (as over a sidecar, :func:`rssbench.sim.describe.describe`)."""
    if metadata is not None and metadata not in METADATA:
        raise InputError(f"--metadata: {metadata!r}, expected one of {list(METADATA)}")
    merged_site = desc.site.merged(site) if site is not None else desc.site
    return SweepDescription(metadata or desc.metadata, merged_site, tool or desc.tool)


# --------------------------------------------------------------------------- checks


def check_tool(desc: SweepDescription, source: str) -> None:
    """Refuse what the simulated sensor cannot be: an accelerometer off tool x (``angle_deg``)."""
    if desc.tool is None:
        return
    angle = desc.tool.accelerometer.numbers.get("angle_deg", 0.0)
    if math.remainder(angle, 360.0) != 0.0:
        raise InputError(
            f"{source}: tool {desc.tool.source}: accelerometer.angle_deg = {angle:g}, expected 0: "
            "the simulated sensor sits toward tool x"
        )


def described_keys(desc: SweepDescription) -> dict[str, str]:
    """The scenario keys the description sets in every run (a sweep cannot vary them), and why."""
    site, out = desc.site, {}
    located = site.latitude_deg is not None and site.longitude_deg is not None
    if desc.metadata == "user" or site.latitude_deg is not None or site.g_mps2 is not None:
        out["site.g_mps2"] = "the site's gravity (normal gravity unless given)"
    names = {"latitude_deg": "site.latitude_deg", "longitude_deg": "site.longitude_deg"}
    out.update({key: "the site given" for attr, key in names.items() if getattr(site, attr) is not None})
    if located or site.date is not None:
        out["site.date"] = "the site given"
    if located or site.tvd_m is not None:
        out["site.depth_m"] = "the site given"
    if located or any(getattr(site, k) is not None for k in _FIELD_KEYS):
        for key in ("site.field_model", *(f"site.{k}" for k in _FIELD_KEYS)):
            out[key] = "the field of the site given"
    if desc.tool is not None and "radius_m" in desc.tool.accelerometer.numbers:
        out["sensor.radial_offset_m"] = f"the tool's accelerometer.radius_m ({desc.tool.source})"
    return out


def tool_mismatches(tool: ToolDescription | None, facts: dict[str, Any]) -> list[str]:
    """What the tool states about its sensors that the simulated one does not have.

    Parameters
    ----------
    tool : ToolDescription or None
        The tool given.
    facts : dict
        The simulated sensor's: the simulator's metadata, with the noise keys of the scenario
        (:func:`sensor_facts`).

    Returns
    -------
    list of str
        ``"KEY TOOL (simulated SIM)"`` for each differing value (the filters get the tool's).
    """
    if tool is None:
        return []
    out = []
    for key, value in tool.meta().items():
        if key not in _SENSOR_FACTS or key not in facts:
            continue
        sim = facts[key]
        pairs = zip(_axes(value), _axes(sim), strict=True)  # a full scale may be per axis
        same = all(math.isclose(a, b, rel_tol=1e-9) for a, b in pairs)
        if not same:
            where = _SENSOR_FACTS[key] or "derived from its chain"
            out.append(f"{key} {_text(value)} (simulated {_text(sim)}, {where})")
    return out


def _axes(value: Any) -> list[float]:
    """A value as three axes' (a full scale may be per axis; one number: every axis's)."""
    return [float(v) for v in value] if isinstance(value, list) else [float(value)] * 3


def _text(value: Any) -> str:
    return "[" + ", ".join(f"{v:g}" for v in value) + "]" if isinstance(value, list) else f"{value:g}"


def sensor_facts(sim_meta: dict[str, Any], scenario: dict[str, Any]) -> dict[str, Any]:
    """The simulated sensor's facts a tool may state: the simulator's meta and the noise levels."""
    sensor = scenario["sensor"]
    noise = {
        "accel_noise_mps2": sensor["accel"]["noise_mps2"],
        "accel_bias_mps2": sensor["accel"]["bias_mps2"],
        "mag_noise_nT": sensor["mag"]["noise_nT"],
        "gyro_noise_rps": sensor["gyro"]["noise_rps"],
    }
    return {**sim_meta, **noise}


# --------------------------------------------------------------------------- one run


def scenario_site(site: dict[str, Any], source: str = "scenario") -> SiteDescription:
    """The site a user of the scenario's world knows: what they would type as ``--site`` (and, for
    an ``explicit`` field model, as ``--field-total``, ``--dip`` and ``--declination``)."""
    try:
        date = datetime.date.fromisoformat(site["date"])
    except ValueError:
        raise InputError(f"{source}: site.date = {site['date']!r}, expected an ISO date") from None
    given: dict[str, Any] = {
        "latitude_deg": site["latitude_deg"],
        "longitude_deg": site["longitude_deg"],
        "date": date,
        "tvd_m": site["depth_m"],
    }
    if site["field_model"] == "explicit":
        given.update({k: site[k] for k in _FIELD_KEYS})
    return SiteDescription(**given, origin={k: "the scenario's [site]" for k in given})


def filters_site(desc: SweepDescription, site: dict[str, Any], source: str = "scenario") -> SiteDescription:
    """The site the filters of one run are given (``site``: the run's scenario ``[site]``)."""
    if desc.metadata == "simulator":
        return desc.site
    if desc.site.latitude_deg is not None and desc.site.longitude_deg is not None:
        return desc.site  # where the tool is, given whole
    return scenario_site(site, source).merged(desc.site)


def world_site(site: dict[str, Any], described: SiteDescription) -> dict[str, Any]:
    """The scenario ``[site]`` set to what ``described`` states, so that the simulator's world
    (and its metadata) agrees with it."""
    out = dict(site)
    located = described.latitude_deg is not None and described.longitude_deg is not None
    for attr in ("latitude_deg", "longitude_deg"):
        if getattr(described, attr) is not None:
            out[attr] = getattr(described, attr)
    if located or described.date is not None:
        out["date"] = (described.date or DEFAULT_DATE).isoformat()
    if located or described.tvd_m is not None:
        out["depth_m"] = described.tvd_m or 0.0
    meta = described.meta()
    if "g_mps2" in meta:
        out["g_mps2"] = meta["g_mps2"]
    if any(getattr(described, k) is not None for k in _FIELD_KEYS):
        values = {**_world_field(out), **{k: meta[k] for k in _FIELD_KEYS if k in meta}}
        out.update(field_model="explicit", **values)
    elif located:
        out["field_model"] = "igrf"
    return out


def _world_field(site: dict[str, Any]) -> dict[str, float]:
    """The field the simulator uses for a scenario ``[site]``: its explicit values, or the IGRF."""
    if site["field_model"] == "explicit":
        return {k: site[k] for k in _FIELD_KEYS}
    from rssbench.sim.geomag import igrf_field

    f = igrf_field(
        site["latitude_deg"],
        site["longitude_deg"],
        datetime.date.fromisoformat(site["date"]),
        altitude_m=-site["depth_m"],
    )
    return {"total_field_nT": f.total_nT, "dip_deg": f.dip_deg, "declination_deg": f.declination_deg}


def resolve_run(
    desc: SweepDescription, scenario: dict[str, Any], source: str = "scenario"
) -> tuple[dict[str, Any], SiteDescription]:
    """One run's world and the site its filters get.

    Parameters
    ----------
    desc : SweepDescription
        The sweep's description.
    scenario : dict
        The run's scenario (nested dict), before the description.
    source : str
        For messages.

    Returns
    -------
    world : dict
        The scenario to simulate (``scenario`` itself for the default description).
    site : SiteDescription
        The site given to the filters.
    """
    if desc.default:
        return scenario, desc.site
    site = filters_site(desc, scenario["site"], source)
    world = {**scenario}
    if not site.empty:
        world["site"] = world_site(scenario["site"], site)
    if desc.tool is not None and "radius_m" in desc.tool.accelerometer.numbers:
        radius = desc.tool.accelerometer.numbers["radius_m"]
        world["sensor"] = {**scenario["sensor"], "radial_offset_m": radius}
    return world, site


def site_text(site: SiteDescription) -> str:
    """The site as the flags a user would type (``--site LAT,LON,DATE,TVD --declination D ...``);
    ``""`` for an empty site."""
    parts = []
    if site.latitude_deg is not None and site.longitude_deg is not None:
        date = (site.date or DEFAULT_DATE).isoformat()
        where = f"{site.latitude_deg:.10g},{site.longitude_deg:.10g},{date},{site.tvd_m or 0.0:.10g}"
        parts.append(f"--site {where}")
    elif site.latitude_deg is not None:
        parts.append(f"--latitude {site.latitude_deg:.10g}")
    flags = {"total_field_nT": "--field-total", "dip_deg": "--dip", "declination_deg": "--declination"}
    flags["g_mps2"] = "--gravity"
    parts += [f"{flag} {getattr(site, k):.10g}" for k, flag in flags.items() if getattr(site, k) is not None]
    return " ".join(parts)
