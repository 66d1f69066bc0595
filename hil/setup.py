"""What a live run needs before the first frame: the filter's configuration and the bus.

Filter configuration (:func:`filter_config`)
--------------------------------------------
- ``dt_s`` = 1 / sample rate; the rate is ``--sample-rate``, else the mapping's
  ``sample_rate_hz``, else 1000 / ``GenMsgCycleTime`` of the accelerometer message in the DBC
  (10 ms -> 100 Hz in ``rss_tool.dbc``). The tool's ``SampleRate`` status signal is checked
  against it (a mismatch is counted and reported once), never silently adopted: the filter is
  built before the first frame.
- With ``--scenario NAME`` the site and sensor facts come from that scenario exactly as an offline
  run of its stream gets them (:meth:`FilterConfig.from_stream` on the simulator's stream meta:
  gravity, latitude, the IGRF field and declination, the sensor delay and radial offset, the
  paper-noise flag); so ``hil emulate NAME`` + ``hil run --scenario NAME`` filters exactly as
  ``rssbench filter`` does on the simulated stream.
- Otherwise :class:`FilterConfig`'s defaults (g = 9.78, latitude 36 deg, magnetic azimuth, no
  field model: ``rss-ukf`` takes the first magnetometer sample as its reference field).
- ``--gravity``, ``--latitude``, ``--declination`` override either.
- Each sensor's full scale per axis (``accel_range_mps2``, ``mag_range_nT``, ``gyro_range_rps``,
  what the filters' range checks read; x, y, z in tool axes) is the DBC's
  (:meth:`~rssbench.hil.dbc.Codec.full_scale`: the raw limits of each axis signal, where the
  codec calls a frame saturated, turned into tool axes) where the scenario and the tool file give
  none; where they do, per axis the smaller. The assembler passes a saturated reading on as
  decoded, at full scale, so the filter flags it ``SATURATED`` and does not use it, as offline.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import can
import numpy as np

from rssbench.errors import InputError
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.interface.guard import axis_full_scale
from rssbench.sim.stream import SensorStream


def scenario_meta(name: str) -> dict[str, Any]:
    """The stream meta a simulation of scenario ``name`` carries (no stepping)."""
    from rssbench.sim.mujoco_sim import BhaSimulator
    from rssbench.sim.scenario import load_scenario

    return BhaSimulator(load_scenario(name)).meta()


def live_template(sample_rate_hz: float, scenario: str | None = None, described: Any = None) -> SensorStream:
    """An empty stream whose meta is what a live run knows before its first frame: the sample
    period, the scenario's facts, then ``described`` over them (a
    :class:`rssbench.sim.describe.Description`: ``--site``, ``--tool`` and the explicit field and
    gravity flags, applied as ``rssbench filter`` applies it over a stream file's metadata). What
    :func:`filter_config` configures the filter from; its ``meta`` is what the live sensor check,
    :mod:`rssbench.hil.sensorcheck`, compares the readings with."""
    if not (np.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise InputError(f"--sample-rate: {sample_rate_hz!r}, expected > 0 Hz")
    meta: dict[str, Any] = scenario_meta(scenario) if scenario is not None else {}
    meta["dt_s"] = 1.0 / sample_rate_hz
    empty = SensorStream(t_s=np.empty(0), accel_mps2=np.empty((0, 3)), meta=meta)
    return described.apply(empty) if described is not None else empty


def filter_config(
    template: SensorStream,
    declination_deg: float | None = None,
    latitude_deg: float | None = None,
    gravity_mps2: float | None = None,
    ranges: dict[str, float] | None = None,
) -> FilterConfig:
    """The filter configuration of a live run or a replay (see the module docstring).

    ``template``: :func:`live_template`'s stream (the sample rate, the scenario's facts and the
    description over them; its meta is also what the live sensor check compares with), from
    which the configuration comes as ``rssbench filter``'s comes from a stream file's metadata.
    The tool's sensor axes turn the frames' values into tool axes in the assembler
    (:func:`apply_tool`). ``declination_deg``, ``latitude_deg``, ``gravity_mps2`` override it;
    ``ranges``: the DBC's full scales (:meth:`~rssbench.hil.dbc.Codec.full_scale`), applied by
    :func:`with_ranges`."""
    overrides: dict[str, Any] = {"g_mps2": gravity_mps2}
    if declination_deg is not None:
        overrides["declination_rad"] = float(np.deg2rad(declination_deg))
    if latitude_deg is not None:
        if not abs(latitude_deg) <= 90:
            raise InputError(f"--latitude: {latitude_deg!r}, expected -90 to 90 degrees")
        overrides["latitude_rad"] = float(np.deg2rad(latitude_deg))
    return with_ranges(FilterConfig.from_stream(template, **overrides), ranges or {})


def with_ranges(cfg: FilterConfig, ranges: dict[str, Any]) -> FilterConfig:
    """``cfg`` with each sensor's full scale (meta key -> SI value: one number, or the x, y, z
    axes' in tool axes) at most ``ranges``', per axis: the smaller where ``cfg`` has one (0 or
    none: unknown), else the one of ``ranges``. Three equal axes are written as one number (as
    a stream's meta states it)."""
    options = dict(cfg.options)
    for key, limit in ranges.items():
        lim = axis_full_scale(limit, key)
        if lim is None:
            continue
        given = axis_full_scale(options.get(key), key)
        both = lim if given is None else np.minimum(given, lim)
        options[key] = float(both[0]) if both[0] == both[1] == both[2] else [float(v) for v in both]
    return replace(cfg, options=options) if options != cfg.options else cfg


def apply_tool(codec: Any, tool: Any) -> None:
    """Give ``codec`` the sensor axes of ``tool`` (a :class:`rssbench.sim.tool.ToolDescription`):
    the assembler turns each sample into tool axes, the emulator writes its frames in sensor
    axes. ``tool.axes = ["-y", "x", "z"]`` is a tool whose sensor x reads the tool's -y."""
    from rssbench.sim.tool import axes_matrix

    mounts = {  # each role's sensor, and its table in the tool file (what an error names)
        "accel": (tool.accelerometer, "accelerometer"),
        "mag": (tool.magnetometer, "magnetometer"),
        "gyro": (tool.gyro, "gyro"),
    }
    codec.tool_axes = {
        role: axes_matrix(m.axes, f"{tool.source}: {table}.")
        for role, (m, table) in mounts.items()
        if role in codec.roles and tuple(m.axes) != ("x", "y", "z")
    }


def open_bus(config: dict[str, Any], command: str = "hil") -> can.BusABC:
    """``can.Bus(**config)``; a failure to open is an :class:`InputError` naming the interface
    (no interface at all, neither given nor in python-can's configuration: naming ``command``
    and the flag)."""
    iface = config.get("interface")
    if iface is not None and iface not in can.VALID_INTERFACES:
        raise InputError(
            f"--interface {iface!r}: unknown python-can interface, "
            f"expected one of {sorted(can.VALID_INTERFACES)}"
        )
    try:
        return can.Bus(**config)
    except Exception as exc:
        if iface is None and isinstance(exc, can.CanInterfaceNotImplementedError) and '"None"' in str(exc):
            raise InputError(  # python-can's 'Unknown interface type "None"': none configured either
                f"{command}: no CAN interface given: expected -i/--interface (e.g. socketcan, virtual), "
                "or an interface in python-can's configuration (CAN_INTERFACE, ~/.canrc)"
            ) from None
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        shown = {k: v for k, v in config.items() if k in ("interface", "channel", "bitrate")}
        raise InputError(
            f"bus {shown}: cannot open ({type(exc).__name__}: {text}), expected an available "
            "interface and channel"
        ) from None
