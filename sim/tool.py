"""What a user knows about how the tool is built: its sensors' axes, place, delays and ranges.

A tool description is a TOML file (``--tool FILE.toml``, or a built-in profile by name from
``models/tools/``)::

    name = "my-tool"
    description = "..."
    [accelerometer]
    axes = ["x", "y", "z"]        # the tool axis, with its sign, that each sensor axis reads
    convention = "gravity"         # "gravity" (MWD: +g on tool z when vertical) or "specific_force"
    radius_m = 0.0                 # the sensor's distance from the tool (spin) axis
    angle_deg = 0.0                # its angular position about the axis, from tool x toward tool y
    delay_s = 0.0                  # the chain's group delay (the reading is this late)
    range_mps2 = 160.0             # full scale (a reading at it is saturated); 0 or absent: unknown;
                                   # or one per sensor axis, [x, y, z] (each > 0; the stream meta
                                   # gets them in tool axes)
    noise_mps2 = 0.01              # white noise, 1-sigma per sample (kept in the stream's meta;
                                   # rss-ukf measures its accelerometer's and gyro's white noise
                                   # from the readings and reads neither this nor noise_rps)
    bias_mps2 = 0.004              # bias, 1-sigma per axis: rss-ukf's prior for its bias estimate
    [magnetometer]
    axes = ["x", "y", "z"]
    delay_s = 0.0
    range_nT = 100000.0
    bias_nT = 230.0                # hard iron (its bias, the drill string's magnetisation), 1-sigma
                                   # per axis: rss-ukf's prior for its hard-iron estimate
    [gyro]
    axes = ["x", "y", "z"]
    delay_s = 0.0
    range_rps = 60.0

Every key is optional; what is not given is not assumed (a filter estimates it, or does without).
``axes = ["-y", "x", "z"]`` says the sensor's x reads the tool's -y, its y the tool's x: the
columns of a stream in sensor axes are turned into tool axes by :meth:`ToolDescription.to_tool_axes`
(with the accelerometer's sign convention), and :meth:`ToolDescription.meta` gives the stream meta
keys a filter reads (``radial_offset_m``, ``sensor_angle_deg``, ``sensor_delay_s``, ...; of the
noise levels rss-ukf reads the magnetometer's ``noise_nT`` only).
The tool frame is the project's: z along the tool axis toward the bit, x to the high side at
toolface 0 (ARCHITECTURE.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rssbench.errors import InputError
from rssbench.sim.stream import SensorStream, range_expected
from rssbench.sim.tomlfile import parse_toml, read_toml

_AXIS_NAMES = {"x": 0, "y": 1, "z": 2}
_IDENTITY = ("x", "y", "z")

#: the keys of each sensor's table: (name, lower, upper, unit) of the numbers, and the other keys
_NUMBERS = {
    "accelerometer": {
        "radius_m": (0.0, 0.5, "m"),
        "angle_deg": (-360.0, 360.0, "deg"),
        "delay_s": (0.0, 1.0, "s"),
        "range_mps2": (0.0, 1.0e5, "m/s^2"),
        "noise_mps2": (0.0, 100.0, "m/s^2"),
        "bias_mps2": (0.0, 10.0, "m/s^2"),
    },
    "magnetometer": {
        "delay_s": (0.0, 1.0, "s"),
        "range_nT": (0.0, 1.0e7, "nT"),
        "noise_nT": (0.0, 1.0e5, "nT"),
        "bias_nT": (0.0, 1.0e5, "nT"),
    },
    "gyro": {
        "delay_s": (0.0, 1.0, "s"),
        "range_rps": (0.0, 1.0e4, "rad/s"),
        "noise_rps": (0.0, 10.0, "rad/s"),
    },
}
_CONVENTIONS = ("gravity", "specific_force")


def axes_matrix(axes: tuple[str, str, str], source: str) -> np.ndarray:
    """The signed permutation ``M`` with ``sensor = M @ tool`` for ``axes`` such as ``("-y", "x", "z")``.

    Each entry names the tool axis that sensor axis reads, with an optional sign; together they
    must name each tool axis once (a proper or improper rotation is refused: a left-handed
    sensor triad is a wiring error the description cannot mean).

    ``source`` is what an error names: a key path ending in ``.`` (``FILE: accelerometer.``) is
    completed with ``axes`` (``FILE: accelerometer.axes[0] = 'q'``), anything else is followed by
    ``: axes``.
    """
    key = f"{source}axes" if source.endswith(".") else f"{source}: axes"
    m = np.zeros((3, 3))
    for i, name in enumerate(axes):
        text = str(name).strip().lower()
        sign = -1.0 if text.startswith("-") else 1.0
        axis = text.lstrip("+-")
        if axis not in _AXIS_NAMES:
            raise InputError(f"{key}[{i}] = {name!r}, expected one of x, y, z with an optional sign")
        m[i, _AXIS_NAMES[axis]] = sign
    if not np.allclose(np.abs(m).sum(axis=0), 1.0):
        raise InputError(f"{key} = {list(axes)!r}, expected each of x, y, z exactly once")
    if np.linalg.det(m) < 0:
        raise InputError(
            f"{key} = {list(axes)!r} describe a left-handed triad; expected a rotation of x, y, z"
        )
    return m


@dataclass(frozen=True)
class SensorMount:
    """One sensor's axes and numbers (None: not given; a full scale per sensor axis: a tuple of
    three, x, y, z)."""

    axes: tuple[str, str, str] = _IDENTITY
    numbers: dict[str, Any] = field(default_factory=dict)
    convention: str = "gravity"


@dataclass(frozen=True)
class ToolDescription:
    """A tool's sensors as the user describes them; ``source`` names the file."""

    name: str = "unnamed"
    description: str = ""
    accelerometer: SensorMount = field(default_factory=SensorMount)
    magnetometer: SensorMount = field(default_factory=SensorMount)
    gyro: SensorMount = field(default_factory=SensorMount)
    source: str = "default"

    @classmethod
    def from_table(cls, table: dict[str, Any], source: str) -> ToolDescription:
        """From a parsed TOML table (a tool file, or the ``[tool]`` table of a sidecar)."""
        known = {"name", "description", *_NUMBERS}
        for key in table:
            if key not in known:
                raise InputError(f"{source}: {key}: unknown key, expected one of {sorted(known)}")
        mounts = {}
        for sensor, limits in _NUMBERS.items():
            sub = table.get(sensor, {})
            if not isinstance(sub, dict):
                raise InputError(f"{source}: {sensor} = {sub!r}, expected a table [{sensor}]")
            mounts[sensor] = _mount(sub, sensor, limits, source)
        name = table.get("name", Path(source).stem)
        return cls(name=str(name), description=str(table.get("description", "")), source=source, **mounts)

    @classmethod
    def load(cls, spec: str | Path, where: str | None = None) -> ToolDescription:
        """A tool file by path, or a built-in profile by name (``models/tools/NAME.toml``).

        ``where``: what an unknown name is blamed on (default ``--tool 'NAME'``; a sidecar's
        ``FILE: tool.profile = 'NAME'``)."""
        path = Path(spec)
        if not path.suffix and not path.exists():
            builtin = _tools_dir() / f"{spec}.toml"
            if not builtin.is_file():
                where = where if where is not None else f"--tool {str(spec)!r}"
                raise InputError(f"{where}: no such file or built-in tool; built-in: {builtin_tools()}")
            return cls.from_table(parse_toml(builtin.read_bytes(), f"built-in tool {spec}"), str(spec))
        return cls.from_table(read_toml(path, "tool description file"), str(path))

    @property
    def identity_axes(self) -> bool:
        return all(m.axes == _IDENTITY for m in (self.accelerometer, self.magnetometer, self.gyro)) and (
            self.accelerometer.convention == "gravity"
        )

    def to_tool_axes(self, stream: SensorStream) -> SensorStream:
        """The stream's sensor columns turned from sensor axes into tool axes (and the
        accelerometer into the gravity convention): ``tool = M^T sensor`` per sensor."""
        if self.identity_axes:
            return stream
        m_a = axes_matrix(self.accelerometer.axes, f"{self.source}: accelerometer.")
        if self.accelerometer.convention == "specific_force":
            m_a = -m_a
        changes: dict[str, Any] = {"accel_mps2": stream.accel_mps2 @ m_a}  # rows: (M^T s)^T = s^T M
        if stream.mag_nT is not None:
            changes["mag_nT"] = stream.mag_nT @ axes_matrix(
                self.magnetometer.axes, f"{self.source}: magnetometer."
            )
        if stream.gyro_rps is not None:
            changes["gyro_rps"] = stream.gyro_rps @ axes_matrix(self.gyro.axes, f"{self.source}: gyro.")
        return replace(stream, **changes)

    def to_sensor_axes(self, stream: SensorStream) -> SensorStream:
        """The inverse of :meth:`to_tool_axes`: tool-axis columns (gravity convention) as this
        tool's sensors would log them, ``sensor = M tool`` per sensor (the accelerometer in its
        convention). Each sensor column is one signed tool column, copied exactly (a NaN dropout
        stays in its own column).

        Parameters
        ----------
        stream : SensorStream
            A stream in tool axes, such as the simulator's.

        Returns
        -------
        SensorStream
            The stream a tool built as described would write; :meth:`to_tool_axes` of it gives
            ``stream`` back.
        """
        if self.identity_axes:
            return stream
        m_a = axes_matrix(self.accelerometer.axes, f"{self.source}: accelerometer.")
        if self.accelerometer.convention == "specific_force":
            m_a = -m_a
        changes: dict[str, Any] = {"accel_mps2": _signed_columns(stream.accel_mps2, m_a)}
        if stream.mag_nT is not None:
            m_m = axes_matrix(self.magnetometer.axes, f"{self.source}: magnetometer.")
            changes["mag_nT"] = _signed_columns(stream.mag_nT, m_m)
        if stream.gyro_rps is not None:
            m_g = axes_matrix(self.gyro.axes, f"{self.source}: gyro.")
            changes["gyro_rps"] = _signed_columns(stream.gyro_rps, m_g)
        return replace(stream, **changes)

    def meta(self) -> dict[str, Any]:
        """The stream meta keys this description gives (only what it states).

        A full scale given per sensor axis (``range_mps2 = [x, y, z]``) is given in tool axes, as
        the stream's columns are (:meth:`to_tool_axes`): tool axis ``j`` has the full scale of
        the sensor axis that reads it, :math:`r^{tool}_j = \\sum_i |M_{ij}| r^{sensor}_i`
        (magnitudes: a signed permutation keeps them)."""
        a, m, g = self.accelerometer.numbers, self.magnetometer.numbers, self.gyro.numbers
        out: dict[str, Any] = {"tool": self.name}
        pairs = (
            ("radial_offset_m", a.get("radius_m")),
            ("sensor_angle_deg", a.get("angle_deg")),
            ("sensor_delay_s", a.get("delay_s")),
            ("mag_delay_s", m.get("delay_s")),
            ("gyro_delay_s", g.get("delay_s")),
            ("accel_range_mps2", self._tool_range(self.accelerometer, "range_mps2", "accelerometer")),
            ("mag_range_nT", self._tool_range(self.magnetometer, "range_nT", "magnetometer")),
            ("gyro_range_rps", self._tool_range(self.gyro, "range_rps", "gyro")),
            ("accel_noise_mps2", a.get("noise_mps2")),
            ("accel_bias_mps2", a.get("bias_mps2")),
            ("mag_noise_nT", m.get("noise_nT")),
            ("mag_bias_nT", m.get("bias_nT")),
            ("gyro_noise_rps", g.get("noise_rps")),
        )
        out.update({k: v for k, v in pairs if v is not None})
        return out

    def _tool_range(self, mount: SensorMount, key: str, table: str) -> float | list[float] | None:
        """A sensor's full scale as the stream meta gives it: one number as stated, three (per
        sensor axis) turned into tool axes."""
        value = mount.numbers.get(key)
        if not isinstance(value, tuple):
            return value
        m = np.abs(axes_matrix(mount.axes, f"{self.source}: {table}."))
        return [float(v) for v in m.T @ np.asarray(value)]

    def summary(self) -> str:
        """One line: the tool's name and what it states."""
        meta = self.meta()
        bits = [f"{self.name} ({self.source})"]
        if "radial_offset_m" in meta:
            angle = meta.get("sensor_angle_deg", 0.0)
            bits.append(f"accelerometer {meta['radial_offset_m']:g} m off axis at {angle:g} deg")
        if not self.identity_axes:
            bits.append(
                f"axes accel {list(self.accelerometer.axes)} ({self.accelerometer.convention}), "
                f"mag {list(self.magnetometer.axes)}, gyro {list(self.gyro.axes)}"
            )
        if "sensor_delay_s" in meta:
            bits.append(f"delay {meta['sensor_delay_s'] * 1e3:g} ms")
        return ", ".join(bits)


def _signed_columns(rows: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``rows @ m.T`` for a signed permutation ``m``, by copying columns (exact, NaN-safe)."""
    cols = np.argmax(np.abs(m), axis=1)
    return rows[:, cols] * m[np.arange(3), cols]


def _mount(table: dict[str, Any], sensor: str, limits: dict, source: str) -> SensorMount:
    numbers: dict[str, Any] = {}  # a number each, a full scale per sensor axis a tuple of three
    axes = _IDENTITY
    convention = "gravity"
    for key, value in table.items():
        where = f"{source}: {sensor}.{key}"
        if key == "axes":
            if not isinstance(value, list) or len(value) != 3 or not all(isinstance(v, str) for v in value):
                raise InputError(f'{where} = {value!r}, expected three axis names such as ["x", "-y", "-z"]')
            axes = tuple(value)
            axes_matrix(axes, f"{source}: {sensor}.")  # checked here, once
        elif key == "convention" and sensor == "accelerometer":
            if value not in _CONVENTIONS:
                raise InputError(f"{where} = {value!r}, expected one of {list(_CONVENTIONS)}")
            convention = value
        elif key.startswith("range_") and isinstance(value, list):  # per sensor axis: x, y, z
            expected = range_expected(value, limits[key][1], limits[key][2], axes="the sensor's x, y, z")
            if expected is not None:
                raise InputError(f"{where} = {value!r}, {expected}")
            numbers[key] = tuple(float(v) for v in value)
        elif key in limits:
            lo, hi, unit = limits[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InputError(f"{where} = {value!r}, expected a number ({lo:g} to {hi:g} {unit})")
            if not lo <= value <= hi:
                raise InputError(f"{where} = {value!r}, expected {lo:g} to {hi:g} {unit}")
            if key.startswith("range_") and value == 0:
                continue  # 0: full scale unknown
            numbers[key] = float(value)
        else:
            allowed = ["axes", *(["convention"] if sensor == "accelerometer" else []), *limits]
            raise InputError(f"{where}: unknown key, expected one of {allowed}")
    return SensorMount(axes=axes, numbers=numbers, convention=convention)  # type: ignore[arg-type]


def _tools_dir():
    """The folder of the built-in tool profiles (``models/tools``, shipped with the package)."""
    return resources.files("rssbench.models") / "tools"


def builtin_tools() -> list[str]:
    """The names of the built-in tool profiles."""
    return sorted(p.name.removesuffix(".toml") for p in _tools_dir().iterdir() if p.name.endswith(".toml"))
