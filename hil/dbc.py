"""The CAN codec: the DBC file (read with cantools), the name mapping, the checksum.

rssbench speaks in *roles*: the sensor frames ``accel``, ``mag``, ``gyro`` and ``status`` from the
tool, ``attitude`` and ``attitude_sigma`` back to it, and the ``rib_cmd`` / ``steer_cmd`` commands
a controller sends. Each role is one DBC message whose signals play named *fields* (``x``, ``y``,
``z``, ``counter``, ``checksum``, ``rpm``, ...). :data:`DEFAULT_ROLES` gives the names in
``models/can/rss_tool.dbc``; a user with their own tool's DBC writes a TOML mapping
(``models/can/mapping_example.toml``) instead of editing code.

Decoding checks, in order: a known frame ID (else :class:`FrameError` ``unknown_id``), the DLC
(``bad_dlc``), the checksum (``checksum``); then raw integers come from cantools and are scaled
here, so that a raw value at a signal's limit is reported as saturated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import can
import cantools
import numpy as np

from rssbench.errors import InputError
from rssbench.sim.tomlfile import read_toml

#: the built-in DBC shipped with rssbench
DEFAULT_DBC = "rss_tool.dbc"

#: role -> (fields that must be mapped, fields that may be mapped)
ROLE_FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "accel": (("x", "y", "z"), ("counter", "checksum")),
    "mag": (("x", "y", "z"), ("counter", "checksum")),
    "gyro": (("x", "y", "z"), ("counter", "checksum")),
    "status": (("rpm",), ("counter", "checksum", "sample_rate", "tool_flags", "rib_active")),
    "attitude": (("inclination", "azimuth", "toolface", "quality"), ("counter", "checksum")),
    "attitude_sigma": (("inc_sigma", "azi_sigma", "tf_sigma"), ("counter", "checksum")),
    "rib_cmd": (("rib0", "rib1", "rib2"), ("counter", "checksum")),
    "steer_cmd": (("target_toolface", "steering_ratio"), ("enable", "counter", "checksum")),
}

#: sensor roles in the order of a sample (what the assembler pairs by counter)
SENSOR_ROLES = ("accel", "mag", "gyro", "status")

#: message and signal names of models/can/rss_tool.dbc
DEFAULT_ROLES: dict[str, dict[str, str]] = {
    "accel": {"message": "RSS_ACCEL", "x": "AccelX", "y": "AccelY", "z": "AccelZ"},
    "mag": {"message": "RSS_MAG", "x": "MagX", "y": "MagY", "z": "MagZ"},
    "gyro": {"message": "RSS_GYRO", "x": "GyroX", "y": "GyroY", "z": "GyroZ"},
    "status": {
        "message": "RSS_STATUS",
        "rpm": "Rpm",
        "sample_rate": "SampleRate",
        "tool_flags": "ToolFlags",
        "rib_active": "RibActive",
    },
    "attitude": {
        "message": "RSS_ATTITUDE",
        "inclination": "Inclination",
        "azimuth": "Azimuth",
        "toolface": "Toolface",
        "quality": "Quality",
    },
    "attitude_sigma": {
        "message": "RSS_ATTITUDE_SIGMA",
        "inc_sigma": "IncSigma",
        "azi_sigma": "AziSigma",
        "tf_sigma": "TfSigma",
    },
    "rib_cmd": {"message": "RSS_RIB_CMD", "rib0": "Rib0Force", "rib1": "Rib1Force", "rib2": "Rib2Force"},
    "steer_cmd": {
        "message": "RSS_STEER_CMD",
        "target_toolface": "TargetToolface",
        "steering_ratio": "SteeringRatio",
        "enable": "Enable",
    },
}
for _role in DEFAULT_ROLES.values():
    if _role["message"] != "RSS_ATTITUDE":
        _role.update(counter="Counter", checksum="Checksum")

#: SI unit each role's values are in inside rssbench (a mapping's ``unit_scale`` converts to it)
ROLE_UNITS = {"accel": "m/s^2", "mag": "nT", "gyro": "rad/s", "status": "r/min (rpm)"}

CHECKSUMS = ("crc8-sae-j1850", "none")


def _crc8_table(poly: int = 0x1D) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8 = _crc8_table()


def crc8_sae_j1850(data: bytes | bytearray) -> int:
    """CRC-8/SAE-J1850: poly 0x1D, init 0xFF, no reflection, xorout 0xFF (check("123456789") = 0x4B)."""
    crc = 0xFF
    table = _CRC8
    for b in data:
        crc = table[crc ^ b]
    return crc ^ 0xFF


class FrameError(Exception):
    """A received frame that cannot be used; ``kind`` is a :class:`~rssbench.hil.status.HilStatus` counter."""

    def __init__(self, kind: str, message: str = "") -> None:
        super().__init__(message or kind)
        self.kind = kind


@dataclass(frozen=True)
class SignalSpec:
    """One DBC signal reduced to what the hot path needs."""

    name: str
    scale: float
    offset: float
    raw_min: int
    raw_max: int
    minimum: float | None
    maximum: float | None


@dataclass(frozen=True)
class RoleSpec:
    """One role: its DBC message, the signal of each field, the unit conversion."""

    role: str
    message: Any  #: cantools Message
    signals: dict[str, SignalSpec]
    unit_scale: float = 1.0
    checksum_byte: int | None = None  #: data byte holding the checksum (None: no checksum)

    @property
    def frame_id(self) -> int:
        return int(self.message.frame_id)

    @property
    def length(self) -> int:
        return int(self.message.length)


@dataclass
class Decoded:
    """A decoded sensor or command frame: SI values per field, the counter, saturation."""

    role: str
    values: dict[str, float]
    counter: int | None
    saturated: bool
    timestamp: float


def _signal_spec(sig: Any) -> SignalSpec:
    n = int(sig.length)
    lo, hi = (-(1 << (n - 1)), (1 << (n - 1)) - 1) if sig.is_signed else (0, (1 << n) - 1)
    return SignalSpec(
        sig.name,
        float(sig.scale),
        float(sig.offset),
        lo,
        hi,
        None if sig.minimum is None else float(sig.minimum),
        None if sig.maximum is None else float(sig.maximum),
    )


@dataclass(frozen=True)
class Mapping:
    """Which DBC, the message and signal names per role, the sample rate and the checksum."""

    dbc_path: Path
    roles: dict[str, dict[str, Any]]
    sample_rate_hz: float | None = None
    checksum: str = "crc8-sae-j1850"
    source: str = "built-in mapping"
    stale_periods: float = 5.0
    extra: dict[str, Any] = field(default_factory=dict)


def builtin_dbc_path() -> Path:
    return Path(str(resources.files("rssbench.models") / "can" / DEFAULT_DBC))


def load_mapping(mapping_path: str | Path | None = None, dbc_path: str | Path | None = None) -> Mapping:
    """The mapping from a TOML file (or the built-in one), with ``dbc_path`` overriding its ``dbc``.

    TOML keys: ``dbc`` (path, relative to the TOML file), ``sample_rate_hz``, ``checksum``
    (``"crc8-sae-j1850"`` or ``"none"``), ``stale_periods``, and one table per role with
    ``message``, the field names (``x = "AX"``, ...) and ``unit_scale``. A role table with
    ``message = ""`` removes that role (a tool without a gyro). Unknown keys are errors.
    """
    roles = {k: dict(v) for k, v in DEFAULT_ROLES.items()}
    sample_rate = None
    checksum = "crc8-sae-j1850"
    stale = 5.0
    source = "built-in mapping"
    dbc = builtin_dbc_path()
    if mapping_path is not None:
        path = Path(mapping_path)
        source = str(path)
        data = read_toml(path, "mapping file, expected a TOML file")
        top = {"dbc", "sample_rate_hz", "checksum", "stale_periods", *ROLE_FIELDS}
        for key, value in data.items():
            if key not in top:
                raise InputError(f"{path}: unknown key {key!r}, expected one of {sorted(top)}")
            if key == "dbc":
                if not isinstance(value, str):
                    raise InputError(f"{path}: dbc = {value!r}, expected a path string")
                dbc = (path.parent / value) if not Path(value).is_absolute() else Path(value)
            elif key == "sample_rate_hz":
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 1e5:
                    raise InputError(f"{path}: sample_rate_hz = {value!r}, expected a number in (0, 1e5]")
                sample_rate = float(value)
            elif key == "stale_periods":
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not 1 <= value <= 1e4:
                    raise InputError(f"{path}: stale_periods = {value!r}, expected a number >= 1")
                stale = float(value)
            elif key == "checksum":
                if value not in CHECKSUMS:
                    raise InputError(f"{path}: checksum = {value!r}, expected one of {list(CHECKSUMS)}")
                checksum = value
            else:
                if not isinstance(value, dict):
                    raise InputError(f"{path}: {key} = {value!r}, expected a table")
                req, opt = ROLE_FIELDS[key]
                allowed = {"message", "unit_scale", *req, *opt}
                for k, v in value.items():
                    if k not in allowed:
                        raise InputError(
                            f"{path}: unknown key '{key}.{k}', expected one of {sorted(allowed)}"
                        )
                    if k == "unit_scale":
                        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                            raise InputError(f"{path}: {key}.unit_scale = {v!r}, expected a finite number")
                    elif not isinstance(v, str):
                        raise InputError(f"{path}: {key}.{k} = {v!r}, expected a name string")
                if value.get("message") == "":
                    roles.pop(key)
                else:
                    # optional fields not named in the user's table are not mapped (their DBC
                    # may have no counter); the required ones default to the built-in names
                    roles[key] = {k: v for k, v in roles[key].items() if k in req or k == "message"}
                    roles[key].update(value)
    if dbc_path is not None:
        dbc = Path(dbc_path)
    if "accel" not in roles:
        raise InputError(f"{source}: accel.message is empty, expected the accelerometer message name")
    return Mapping(dbc, roles, sample_rate, checksum, source, stale)


class Codec:
    """Encode and decode rssbench's roles with a DBC and a :class:`Mapping`.

    Parameters
    ----------
    mapping : the mapping (``load_mapping()`` for the built-in DBC).
    """

    def __init__(self, mapping: Mapping | None = None) -> None:
        self.mapping = mapping = mapping or load_mapping()
        path = mapping.dbc_path
        if not path.is_file():
            raise InputError(f"{path}: no such DBC file, expected a .dbc file")
        try:
            self.db = cantools.database.load_file(str(path), database_format="dbc")
        except Exception as exc:
            line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InputError(f"{path}: not a readable DBC file: {line}") from None
        self.roles: dict[str, RoleSpec] = {}
        names = sorted(m.name for m in self.db.messages)
        for role, table in mapping.roles.items():
            name = table["message"]
            try:
                msg = self.db.get_message_by_name(name)
            except KeyError:
                raise InputError(
                    f"{mapping.source}: {role}.message = {name!r}: not in {path.name}, "
                    f"expected one of {names}"
                ) from None
            sigs = {s.name: s for s in msg.signals}
            specs: dict[str, SignalSpec] = {}
            for fld, sig_name in table.items():
                if fld in ("message", "unit_scale"):
                    continue
                if sig_name not in sigs:
                    raise InputError(
                        f"{mapping.source}: {role}.{fld} = {sig_name!r}: not a signal of {name} in "
                        f"{path.name}, expected one of {sorted(sigs)}"
                    )
                specs[fld] = _signal_spec(sigs[sig_name])
            checksum_byte = None
            if "checksum" in specs and mapping.checksum != "none":
                s = sigs[specs["checksum"].name]
                if s.length != 8 or s.start % 8 or s.byte_order != "little_endian":
                    raise InputError(
                        f"{mapping.source}: {role}.checksum = {s.name!r}: start bit {s.start}, length "
                        f"{s.length}, expected one whole byte (start a multiple of 8, length 8)"
                    )
                checksum_byte = s.start // 8
            self.roles[role] = RoleSpec(role, msg, specs, float(table.get("unit_scale", 1.0)), checksum_byte)
        self.by_id: dict[int, RoleSpec] = {r.frame_id: r for r in self.roles.values()}
        self.sensor_ids = frozenset(r.frame_id for k, r in self.roles.items() if k in SENSOR_ROLES)
        self._raw_names = {
            role: {fld: s.name for fld, s in spec.signals.items()} for role, spec in self.roles.items()
        }

    # -- facts from the DBC ----------------------------------------------------------------------
    @property
    def sensor_roles(self) -> tuple[str, ...]:
        return tuple(r for r in SENSOR_ROLES if r in self.roles)

    def sample_rate_hz(self) -> float:
        """The mapping's ``sample_rate_hz``, else the accelerometer message's cycle time, else 100 Hz."""
        if self.mapping.sample_rate_hz:
            return self.mapping.sample_rate_hz
        cycle = self.roles["accel"].message.cycle_time
        return 1000.0 / cycle if cycle else 100.0

    # -- checksum --------------------------------------------------------------------------------
    def _checksum(self, spec: RoleSpec, data: bytes | bytearray) -> int:
        i = spec.checksum_byte
        fid = spec.frame_id
        head = bytes((fid & 0xFF, (fid >> 8) & 0xFF))
        return crc8_sae_j1850(head + bytes(data[:i]) + bytes(data[i + 1 :]))

    # -- decoding --------------------------------------------------------------------------------
    def decode(self, msg: can.Message) -> Decoded:
        """Decode a received frame of a known role; raises :class:`FrameError` otherwise."""
        if msg.is_error_frame or msg.is_remote_frame:
            raise FrameError("bad_frame", "error or remote frame")
        spec = self.by_id.get(msg.arbitration_id)
        if spec is None or msg.is_extended_id != bool(spec.message.is_extended_frame):
            raise FrameError("unknown_id", f"ID 0x{msg.arbitration_id:X}")
        data = msg.data
        if msg.dlc != spec.length or len(data) != spec.length:
            raise FrameError("bad_dlc", f"{spec.message.name}: DLC {msg.dlc}, expected {spec.length}")
        if spec.checksum_byte is not None and data[spec.checksum_byte] != self._checksum(spec, data):
            raise FrameError("checksum", f"{spec.message.name}: checksum mismatch")
        try:
            raw = spec.message.decode(bytes(data), decode_choices=False, scaling=False)
        except Exception as exc:  # cantools raises several types on malformed data
            raise FrameError("bad_frame", f"{spec.message.name}: {exc}") from None
        values: dict[str, float] = {}
        saturated = False
        counter = None
        us = spec.unit_scale
        for fld, s in spec.signals.items():
            r = int(raw[s.name])
            if fld == "counter":
                counter = r
            elif fld != "checksum":
                if s.raw_min != 0 and (r == s.raw_min or r == s.raw_max):
                    saturated = True  # a signed measurement at its range limit
                values[fld] = (r * s.scale + s.offset) * us
        return Decoded(spec.role, values, counter, saturated, float(msg.timestamp))

    # -- encoding --------------------------------------------------------------------------------
    def encode(
        self, role: str, values: dict[str, float], timestamp: float = 0.0, counter: int | None = None
    ) -> can.Message:
        """Encode SI ``values`` (field -> value) of ``role``; out-of-range values saturate at the raw
        limits, NaN becomes the raw maximum (the DBC's not-available code); the counter wraps; the
        checksum is computed."""
        spec = self.roles[role]
        raw: dict[str, int] = {}
        us = spec.unit_scale
        for fld, s in spec.signals.items():
            if fld == "counter":
                raw[s.name] = 0 if counter is None else int(counter) % (s.raw_max + 1)
                continue
            if fld == "checksum":
                raw[s.name] = 0
                continue
            v = values.get(fld, 0.0)
            if v is None or not math.isfinite(v):
                raw[s.name] = s.raw_max
                continue
            r = round((v / us - s.offset) / s.scale)
            raw[s.name] = min(max(r, s.raw_min), s.raw_max)
        for sig in spec.message.signals:  # signals of the message no role field names: zero
            raw.setdefault(sig.name, 0)
        data = bytearray(spec.message.encode(raw, scaling=False, strict=False))
        if spec.checksum_byte is not None:
            data[spec.checksum_byte] = self._checksum(spec, data)
        return can.Message(
            timestamp=timestamp,
            arbitration_id=spec.frame_id,
            is_extended_id=bool(spec.message.is_extended_frame),
            data=data,
            is_rx=False,
        )

    def encode_attitude(
        self, est: Any, quality: int, counter: int, timestamp: float = 0.0
    ) -> list[can.Message]:
        """The attitude frames of one estimate (degrees on the bus); NaN angles -> not available."""
        out = []
        inc = math.degrees(est.inc_rad)
        azi = math.degrees(est.azi_rad) % 360.0 if math.isfinite(est.azi_rad) else math.nan
        tf = math.degrees(est.tf_rad) % 360.0 if math.isfinite(est.tf_rad) else math.nan
        spec = self.roles["attitude"]
        inc_max = spec.signals["inclination"].maximum or 180.0
        vals = {
            "inclination": min(max(inc, 0.0), inc_max) if math.isfinite(inc) else math.nan,
            "azimuth": azi,
            "toolface": tf,
            "quality": float(int(quality) & 0xFFFF),
        }
        out.append(self.encode("attitude", vals, timestamp, counter))
        if "attitude_sigma" in self.roles:
            sspec = self.roles["attitude_sigma"]
            smax = sspec.signals["inc_sigma"].maximum or 65.534
            sig = {}
            for fld, v in (
                ("inc_sigma", est.inc_sigma_rad),
                ("azi_sigma", est.azi_sigma_rad),
                ("tf_sigma", est.tf_sigma_rad),
            ):
                d = math.degrees(v) if math.isfinite(v) else math.nan
                sig[fld] = min(max(d, 0.0), smax) if math.isfinite(d) else math.nan
            out.append(self.encode("attitude_sigma", sig, timestamp, counter))
        return out

    def decode_attitude(self, msg: can.Message) -> dict[str, float] | None:
        """Decode an attitude frame (either role) to degrees; not-available codes become NaN."""
        spec = self.by_id.get(msg.arbitration_id)
        if spec is None or spec.role not in ("attitude", "attitude_sigma") or len(msg.data) != spec.length:
            return None
        raw = spec.message.decode(bytes(msg.data), decode_choices=False, scaling=False)
        out: dict[str, float] = {}
        for fld, s in spec.signals.items():
            r = int(raw[s.name])
            if fld in ("counter", "checksum", "quality"):
                out[fld] = float(r)
            else:
                out[fld] = math.nan if r == s.raw_max else r * s.scale + s.offset
        out["role"] = spec.role  # type: ignore[assignment]
        return out


def sensor_values(
    accel: np.ndarray, mag: np.ndarray | None, gyro: np.ndarray | None, rpm: float | None
) -> dict[str, dict[str, float]]:
    """One sample's values per sensor role (what the emulator encodes)."""
    out = {"accel": {"x": float(accel[0]), "y": float(accel[1]), "z": float(accel[2])}}
    if mag is not None:
        out["mag"] = {"x": float(mag[0]), "y": float(mag[1]), "z": float(mag[2])}
    if gyro is not None:
        out["gyro"] = {"x": float(gyro[0]), "y": float(gyro[1]), "z": float(gyro[2])}
    if rpm is not None:
        out["status"] = {"rpm": float(rpm)}
    return out
