"""One description of the site and the tool for every command that reads sensor data.

``filter``, ``compare``, ``hil run|replay`` and ``sweep`` all take ``--site`` (and the explicit
field and gravity flags) and ``--tool``, and resolve them here, the same way, into the stream
meta a filter reads. Precedence, lowest first:

1. the stream file's own metadata (Parquet ``rssbench`` metadata; what our simulator writes);
2. a sidecar next to the file, ``STREAM.toml`` for ``STREAM.csv`` (read automatically), with a
   ``[site]`` table (:meth:`SiteDescription.from_table`) and a ``[tool]`` table (a tool
   description inline, or ``profile = "NAME-or-PATH"``);
3. ``--tool FILE.toml`` (or a built-in profile's name);
4. the flags: ``--site``, ``--field-total``, ``--dip``, ``--declination``, ``--gravity``, ``--latitude``.

:func:`describe` returns a :class:`Description`; :meth:`Description.apply` turns a stream (or
each chunk of one) into tool axes with the resolved meta, and :meth:`Description.summary` is the
one line each command prints: what it used, and what is left to estimate.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rssbench.errors import InputError
from rssbench.sim.site import GRAVITY_RANGE_MPS2, SiteDescription
from rssbench.sim.stream import SensorStream
from rssbench.sim.tomlfile import read_toml
from rssbench.sim.tool import ToolDescription, builtin_tools

#: the meta keys a site gives, and those a tool gives: a description replaces these in a stream's meta
SITE_KEYS = ("latitude_deg", "g_mps2", "total_field_nT", "dip_deg", "declination_deg", "field_source")


def sidecar_of(stream_path: str | Path) -> Path:
    """The sidecar a stream file may have: the same name with ``.toml``."""
    return Path(stream_path).with_suffix(".toml")


def read_sidecar(path: Path) -> tuple[SiteDescription, ToolDescription | None]:
    """The site and the tool a sidecar file states (either may be absent)."""
    table = read_toml(path, "sidecar file")
    for key in table:
        if key not in ("site", "tool"):
            raise InputError(f"{path}: {key}: unknown table, expected [site] and/or [tool]")
    site_table = table.get("site", {})
    if not isinstance(site_table, dict):
        raise InputError(f"{path}: site = {site_table!r}, expected a table [site]")
    site = SiteDescription.from_table(site_table, str(path))
    tool_table = table.get("tool")
    if tool_table is None:
        return site, None
    if not isinstance(tool_table, dict):
        raise InputError(f"{path}: tool = {tool_table!r}, expected a table [tool]")
    if "profile" in tool_table:
        extra = sorted(set(tool_table) - {"profile"})
        if extra:
            raise InputError(
                f"{path}: tool.profile given with {extra}: give a profile or an inline tool, not both"
            )
        profile = tool_table["profile"]
        where = f"{path}: tool.profile = {profile!r}"
        if not isinstance(profile, str) or not profile:
            raise InputError(f"{where}, expected a built-in tool {builtin_tools()} or a .toml path")
        local = path.parent / profile  # a tool file: beside the sidecar (an absolute path: itself)
        if local.suffix == ".toml":
            if not local.is_file():
                raise InputError(f"{where}: no such tool file {local}, expected a tool TOML")
            return site, ToolDescription.load(local)
        return site, ToolDescription.load(profile, where=where)
    return site, ToolDescription.from_table(tool_table, f"{path} [tool]")


@dataclass(frozen=True)
class Description:
    """The resolved site and tool of one input."""

    site: SiteDescription
    tool: ToolDescription | None
    sidecar: Path | None = None

    def meta(self) -> dict[str, Any]:
        """The meta keys the description sets (they replace the stream's own)."""
        out = dict(self.tool.meta()) if self.tool is not None else {}
        out.update(self.site.meta())
        return out

    def apply(self, stream: SensorStream) -> SensorStream:
        """The stream in tool axes, with the description's meta over its own."""
        if self.tool is not None:
            stream = self.tool.to_tool_axes(stream)
        described = self.meta()
        if not described:
            return stream
        return replace(stream, meta={**stream.meta, **described})

    def summary(self, stream_meta: dict[str, Any] | None = None) -> str:
        """One line: the site and tool used (and where from) and what is not known."""
        meta = {**(stream_meta or {}), **self.meta()}
        site = self.site.summary() if not self.site.empty else _meta_site(stream_meta or {})
        tool_keys = ("tool", "radial_offset_m", "sensor_delay_s", "accel_range_mps2")
        from_file = any(k in (stream_meta or {}) for k in tool_keys)
        tool = (
            self.tool.summary()
            if self.tool is not None
            else "from the stream's metadata"
            if from_file
            else "none given"
        )
        missing = [
            what
            for key, what in (
                ("g_mps2", "gravity"),
                ("total_field_nT", "field total and dip"),
                ("declination_deg", "declination (azimuth stays magnetic)"),
                ("radial_offset_m", "sensor radius"),
            )
            if key not in meta
        ]
        line = f"site: {site}; tool: {tool}"
        if self.sidecar is not None:
            line += f" (sidecar {self.sidecar})"
        return line + (f"; not given: {', '.join(missing)}" if missing else "")


def _meta_site(meta: dict[str, Any]) -> str:
    keys = [k for k in SITE_KEYS if k in meta and k != "field_source"]
    if not keys:
        return "nothing given"
    return "from the stream's metadata (" + ", ".join(f"{k} {meta[k]:g}" for k in keys) + ")"


def site_from_flags(
    site: str | None = None,
    field_total_nT: float | str | None = None,
    dip_deg: float | str | None = None,
    declination_deg: float | str | None = None,
    gravity_mps2: float | str | None = None,
    latitude_deg: float | str | None = None,
) -> SiteDescription:
    """The site the command-line flags give (``--site`` first, the explicit values over it).

    A value may be the flag's text as typed (the command line passes it so): one that is not a
    number is the same one-line error as one out of range, naming the flag and the unit."""
    base = SiteDescription.parse(site) if site else SiteDescription()
    explicit = {
        "total_field_nT": ("--field-total", field_total_nT, 1000.0, 100000.0, "nT"),
        "dip_deg": ("--dip", dip_deg, -90.0, 90.0, "deg"),
        "declination_deg": ("--declination", declination_deg, -180.0, 180.0, "deg"),
        "g_mps2": ("--gravity", gravity_mps2, *GRAVITY_RANGE_MPS2, "m/s^2"),
        "latitude_deg": ("--latitude", latitude_deg, -90.0, 90.0, "deg"),
    }
    given: dict[str, float] = {}
    origin: dict[str, str] = {}
    for key, (flag, text, lo, hi, unit) in explicit.items():
        if text is None:
            continue
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise InputError(f"{flag}: {text!r}, expected a number ({lo:g} to {hi:g} {unit})") from None
        if not (value == value and lo <= value <= hi):  # NaN fails the first test
            raise InputError(f"{flag}: {value!r}, expected {lo:g} to {hi:g} {unit}")
        given[key], origin[key] = value, flag
    return base.merged(SiteDescription(**given, origin=origin))


def describe(
    stream_path: str | Path | None, site: SiteDescription | None = None, tool: str | Path | None = None
) -> Description:
    """The description of one input: its sidecar (if any), then ``tool``, then ``site`` over it."""
    resolved_site, resolved_tool, sidecar = SiteDescription(), None, None
    if stream_path is not None:
        candidate = sidecar_of(stream_path)
        if candidate.is_file() and candidate != Path(stream_path):
            resolved_site, resolved_tool = read_sidecar(candidate)
            sidecar = candidate
    if tool is not None:
        resolved_tool = ToolDescription.load(tool)
    if site is not None:
        resolved_site = resolved_site.merged(site)
    if resolved_site.longitude_deg is not None and resolved_site.latitude_deg is None:
        raise InputError(f"{sidecar or '--site'}: a longitude without a latitude")
    return Description(resolved_site, resolved_tool, sidecar)
