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

# the stream meta key of each sensor role's full scale (per axis): the filters' range checks' own table
from rssbench.filter.interface.guard import RANGE_KEYS
from rssbench.sim.angles import turn_float
from rssbench.sim.tomlfile import read_toml

#: the built-in DBC shipped with rssbench
DEFAULT_DBC = "rss_tool.dbc"

#: role -> (fields that must be mapped, fields that may be mapped)
ROLE_FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "accel": (("x", "y", "z"), ("counter", "checksum")),
    "mag": (("x", "y", "z"), ("counter", "checksum")),
    "gyro": (("x", "y", "z"), ("counter", "checksum")),
    "status": (("rpm",), ("counter", "checksum", "sample_rate", "tool_flags", "rib_active")),
    "attitude": (("inclination", "azimuth", "toolface"), ("quality", "counter", "checksum")),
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

#: the checksum algorithms a mapping can name (``checksum``, or per role ``checksum_algorithm``):
#: CRC-8/SAE-J1850 (poly 0x1D, init and xorout 0xFF), CRC-8/AUTOSAR (poly 0x2F, init and xorout
#: 0xFF), AUTOSAR E2E profile 1 (CRC-8 poly 0x1D over the 16-bit Data ID, low byte first, then the
#: data; init 0x00, xorout 0x00; a 4-bit counter 0-14), the XOR of the covered bytes, or none
CHECKSUMS = ("crc8-sae-j1850", "crc8-autosar", "e2e-p1", "xor", "none")
#: the counter's cycle under E2E profile 1 (0-14: 15 is the invalid value)
E2E_P1_COUNTER_MODULO = 15


def _crc8_table(poly: int = 0x1D) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8 = _crc8_table(0x1D)
_CRC8_AUTOSAR = _crc8_table(0x2F)


def _crc8(data: bytes | bytearray, table: tuple[int, ...], init: int, xorout: int) -> int:
    crc = init
    for b in data:
        crc = table[crc ^ b]
    return crc ^ xorout


def crc8_sae_j1850(data: bytes | bytearray) -> int:
    """CRC-8/SAE-J1850: poly 0x1D, init 0xFF, no reflection, xorout 0xFF (check("123456789") = 0x4B)."""
    return _crc8(data, _CRC8, 0xFF, 0xFF)


def crc8_autosar(data: bytes | bytearray) -> int:
    """CRC-8/AUTOSAR: poly 0x2F, init 0xFF, no reflection, xorout 0xFF (check("123456789") = 0xDF)."""
    return _crc8(data, _CRC8_AUTOSAR, 0xFF, 0xFF)


def crc8_e2e_p1(data_id: int, data: bytes | bytearray) -> int:
    """AUTOSAR E2E profile 1 (Data ID mode "both"): ``Crc_CalculateCRC8`` chained over the Data
    ID's low byte, its high byte and the data, which is CRC-8 poly 0x1D with init 0x00 and xorout
    0x00 over those bytes (the library's 0xFF start and final XORs cancel)."""
    return _crc8(bytes((data_id & 0xFF, (data_id >> 8) & 0xFF)) + bytes(data), _CRC8, 0x00, 0x00)


def xor8(data: bytes | bytearray) -> int:
    """The XOR of the bytes."""
    out = 0
    for b in data:
        out ^= b
    return out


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

    @property
    def bipolar(self) -> bool:
        """Whether the physical range spans both signs (a measurement, not a magnitude or a
        code): both raw limits then mean "at full scale"."""
        lo, hi = sorted((self.raw_min * self.scale + self.offset, self.raw_max * self.scale + self.offset))
        return lo < 0.0 < hi  # (a negative factor, an axis flipped in the DBC, swaps the ends)


@dataclass(frozen=True)
class RoleSpec:
    """One role's part in one DBC message: the signal of each field it carries, the unit
    conversion, the counter and the checksum. A role has one part per message that carries
    some of its fields (usually one); a message may carry parts of several roles."""

    role: str
    message: Any  #: cantools Message
    signals: dict[str, SignalSpec]
    unit_scale: float = 1.0
    checksum_byte: int | None = None  #: data byte holding the checksum (None: no checksum)
    checksum_algorithm: str = "none"
    checksum_id_bytes: int = 0  #: low bytes of the frame ID the checksum covers (LSB first)
    data_id: int = 0  #: the E2E Data ID
    counter_modulo: int | None = None  #: samples in one counter cycle (None: no counter)
    counter_step: int = 1  #: counter increment per sample
    counter_start: int = 0  #: counter value of sample 0

    @property
    def frame_id(self) -> int:
        return int(self.message.frame_id)

    @property
    def length(self) -> int:
        return int(self.message.length)

    @property
    def part(self) -> str:
        return str(self.message.name)


@dataclass
class Decoded:
    """A decoded sensor or command frame part: SI values per field, the sample counter (the
    raw counter turned into samples: start and step removed), saturation."""

    role: str
    values: dict[str, float]
    counter: int | None
    saturated: bool
    timestamp: float
    part: str = ""  #: the message this part came in (a role may span several)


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
    tool: str | None = None  #: the tool description (``--tool``'s default): sensor axes and more


def builtin_dbc_path() -> Path:
    return Path(str(resources.files("rssbench.models") / "can" / DEFAULT_DBC))


#: per-role keys of a mapping besides ``message`` and the role's fields
ROLE_OPTIONS = (
    "unit_scale", "counter_step", "counter_start", "counter_modulo", "checksum_algorithm",
    "checksum_id_bytes", "data_id",
)  # fmt: skip


def _check_role_table(path: Path, key: str, value: Any, problems: list[str]) -> None:
    req, opt = ROLE_FIELDS[key]
    allowed = {"message", *ROLE_OPTIONS, *req, *opt}
    if not isinstance(value, dict):
        problems.append(f"{key} = {value!r}, expected a table")
        return
    for k, v in value.items():
        if k not in allowed:
            problems.append(f"unknown key '{key}.{k}', expected one of {sorted(allowed)}")
        elif k == "message":
            names = v if isinstance(v, list) else None
            ok = isinstance(v, str) or (bool(names) and all(isinstance(x, str) and x for x in names))
            if not ok:
                problems.append(f"{key}.message = {v!r}, expected a message name or a list of names")
        elif k == "unit_scale":
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v == 0:
                problems.append(f"{key}.unit_scale = {v!r}, expected a finite non-zero number")
        elif k == "checksum_algorithm":
            if v not in CHECKSUMS:
                problems.append(f"{key}.checksum_algorithm = {v!r}, expected one of {list(CHECKSUMS)}")
        elif k in ("counter_step", "counter_start", "counter_modulo", "checksum_id_bytes", "data_id"):
            lo = {"counter_step": 1, "counter_modulo": 2}.get(k, 0)
            hi = {"checksum_id_bytes": 4, "data_id": 0xFFFF}.get(k, 1 << 32)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                problems.append(f"{key}.{k} = {v!r}, expected a whole number in [{lo}, {hi}]")
        elif not isinstance(v, str):
            problems.append(f"{key}.{k} = {v!r}, expected a signal name string")


def load_mapping(mapping_path: str | Path | None = None, dbc_path: str | Path | None = None) -> Mapping:
    """The mapping from a TOML file (or the built-in one), with ``dbc_path`` overriding its ``dbc``.

    Top-level keys: ``dbc`` (path, relative to the TOML file), ``sample_rate_hz``, ``checksum``
    (the default algorithm, :data:`CHECKSUMS`), ``stale_periods``, ``tool`` (a tool description
    file, relative to the TOML file, or a built-in name: the sensors' axes; ``--tool`` wins), and
    one table per role: ``message`` (a name, or a list of names when the role's fields are spread
    over several messages), the fields (``x = "AX"``; ``"MSG.SIG"`` where a name is ambiguous),
    and the options of :data:`ROLE_OPTIONS`. Several roles may name one message (accelerometer
    and magnetometer in one frame).

    With the built-in DBC (or no mapping file), roles and fields not named keep the built-in
    names and ``message = ""`` removes a role. A mapping file for any other DBC maps only the
    roles it names, and each must name all its required fields. Every problem is reported at
    once, in one line.
    """
    roles = {k: dict(v) for k, v in DEFAULT_ROLES.items()}
    sample_rate = None
    checksum = "crc8-sae-j1850"
    stale = 5.0
    source = "built-in mapping"
    dbc = builtin_dbc_path()
    tool = None
    data: dict[str, Any] = {}
    problems: list[str] = []
    path = None
    if mapping_path is not None:
        path = Path(mapping_path)
        source = str(path)
        data = read_toml(path, "mapping file, expected a TOML file")
        top = {"dbc", "sample_rate_hz", "checksum", "stale_periods", "tool", *ROLE_FIELDS}
        for key, value in data.items():
            if key not in top:
                problems.append(f"unknown key {key!r}, expected one of {sorted(top)}")
            elif key == "dbc":
                if not isinstance(value, str):
                    problems.append(f"dbc = {value!r}, expected a path string")
                else:
                    dbc = (path.parent / value) if not Path(value).is_absolute() else Path(value)
            elif key == "tool":
                if not isinstance(value, str) or not value:
                    problems.append(f"tool = {value!r}, expected a tool file path or a built-in name")
                else:
                    local = path.parent / value
                    tool = str(local) if value.endswith(".toml") and local.exists() else value
            elif key == "sample_rate_hz":
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 1e5:
                    problems.append(f"sample_rate_hz = {value!r}, expected a number in (0, 1e5]")
                else:
                    sample_rate = float(value)
            elif key == "stale_periods":
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not 1 <= value <= 1e4:
                    problems.append(f"stale_periods = {value!r}, expected a number >= 1")
                else:
                    stale = float(value)
            elif key == "checksum":
                if value not in CHECKSUMS:
                    problems.append(f"checksum = {value!r}, expected one of {list(CHECKSUMS)}")
                else:
                    checksum = value
            else:
                _check_role_table(path, key, value, problems)
    if dbc_path is not None:
        dbc = Path(dbc_path)
    if not dbc.is_file():
        raise InputError(f"{dbc}: no such DBC file, expected a .dbc file")
    # a mapping file for another tool's DBC maps only what it names (without a mapping file the
    # built-in names are looked for in whichever DBC is given)
    builtin = mapping_path is None or dbc.resolve() == builtin_dbc_path().resolve()
    if not builtin:
        roles = {}
    for key, value in data.items():
        if key not in ROLE_FIELDS or not isinstance(value, dict):
            continue
        req, _ = ROLE_FIELDS[key]
        if value.get("message") == "":
            roles.pop(key, None)
        elif builtin:
            # a counter or checksum not named in the user's table is not mapped (their frames may
            # have none); the other fields default to the built-in names
            roles[key] = {k: v for k, v in roles[key].items() if k not in ("counter", "checksum")}
            roles[key].update(value)
        else:
            missing = [f"{key}.{f}" for f in ("message", *req) if f not in value]
            if missing:
                problems.append(f"{', '.join(missing)} not mapped, expected every one named for a role of "
                                f"{dbc.name}")  # fmt: skip
            roles[key] = dict(value)
    if "accel" not in roles and not problems:
        problems.append("accel is not mapped, expected the accelerometer message (the [accel] table)")
    if problems:
        raise InputError(f"{source}: " + "; ".join(problems))
    return Mapping(dbc, roles, sample_rate, checksum, source, stale, tool=tool)


def _find_signal(
    source: str, dbc_name: str, role: str, fld: str, sig_name: str, messages: list[Any]
) -> tuple[Any, Any]:
    """The (message, signal) a field names among the role's messages: ``SIG`` (unique) or ``MSG.SIG``."""
    if "." in sig_name:
        m_name, s_name = sig_name.split(".", 1)
        pool = [m for m in messages if m.name == m_name]
    else:
        s_name, pool = sig_name, messages
    hits = [(m, s) for m in pool for s in m.signals if s.name == s_name]
    if len(hits) == 1:
        return hits[0]
    where = " or ".join(m.name for m in messages)
    if not hits:
        names = sorted(s.name for m in messages for s in m.signals)
        raise InputError(
            f"{source}: {role}.{fld} = {sig_name!r}: not a signal of {where} in {dbc_name}, "
            f"expected one of {names}"
        )
    raise InputError(
        f"{source}: {role}.{fld} = {sig_name!r}: in several of {where}, expected it as MESSAGE.{s_name}"
    )


def _checksum_byte(source: str, role: str, sig: Any) -> int:
    """The data byte an 8-bit checksum signal occupies, Intel or Motorola (cantools numbers a
    Motorola signal by its most significant bit: a whole byte ``b`` starts at bit ``8 b + 7``)."""
    aligned = sig.start % 8 == (0 if sig.byte_order == "little_endian" else 7)
    if sig.length != 8 or not aligned:
        order = "Intel" if sig.byte_order == "little_endian" else "Motorola"
        raise InputError(
            f"{source}: {role}.checksum = {sig.name!r}: {order} start bit {sig.start}, length {sig.length}, "
            "expected one whole byte (length 8 on a byte boundary)"
        )
    return sig.start // 8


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
        self.parts: dict[str, list[RoleSpec]] = {}
        names = sorted(m.name for m in self.db.messages)
        src = mapping.source
        for role, table in mapping.roles.items():
            wanted = table["message"] if isinstance(table["message"], list) else [table["message"]]
            messages = []
            for name in wanted:
                try:
                    messages.append(self.db.get_message_by_name(name))
                except KeyError:
                    raise InputError(
                        f"{src}: {role}.message = {name!r}: not in {path.name}, expected one of {names}"
                    ) from None
            fields: dict[str, dict[str, Any]] = {m.name: {} for m in messages}
            for fld, sig_name in table.items():
                if fld == "message" or fld in ROLE_OPTIONS:
                    continue
                if fld in ("counter", "checksum") and len(messages) > 1:
                    for m in messages:  # each message its own counter (and checksum, where it has one)
                        s = next((x for x in m.signals if x.name == sig_name.split(".")[-1]), None)
                        if s is None and fld == "checksum":
                            continue
                        if s is None:
                            raise InputError(
                                f"{src}: {role}.{fld} = {sig_name!r}: not a signal of {m.name} in "
                                f"{path.name}, expected that signal in each of the role's messages"
                            )
                        fields[m.name][fld] = s
                    continue
                m, s = _find_signal(src, path.name, role, fld, sig_name, messages)
                fields[m.name][fld] = s
            algorithm = table.get("checksum_algorithm", mapping.checksum)
            parts = []
            for m in messages:
                sigs = fields[m.name]
                specs = {fld: _signal_spec(s) for fld, s in sigs.items()}
                checksum_byte = None
                if "checksum" in sigs and algorithm != "none":
                    checksum_byte = _checksum_byte(src, role, sigs["checksum"])
                modulo = None
                step = int(table.get("counter_step", 1))
                if "counter" in specs:
                    c = specs["counter"]
                    span = c.raw_max - c.raw_min + 1  # the values the signal can hold
                    default = E2E_P1_COUNTER_MODULO if algorithm == "e2e-p1" else span
                    raw_mod = int(table.get("counter_modulo", default))
                    if raw_mod > span:
                        raise InputError(
                            f"{src}: {role}.counter_modulo = {raw_mod}: more than the {span} values of "
                            f"{m.name}.{c.name}, expected at most {span}"
                        )
                    if raw_mod % step:
                        raise InputError(
                            f"{src}: {role}.counter_step = {step}: does not divide the counter's cycle "
                            f"{raw_mod}, expected a divisor"
                        )
                    modulo = raw_mod // step
                id_bytes = table.get("checksum_id_bytes", 2 if algorithm == "crc8-sae-j1850" else 0)
                parts.append(RoleSpec(
                    role, m, specs, float(table.get("unit_scale", 1.0)), checksum_byte, algorithm,
                    int(id_bytes), int(table.get("data_id", m.frame_id & 0xFFFF)), modulo, step,
                    int(table.get("counter_start", 0)),
                ))  # fmt: skip
            if len(parts) > 1 and role not in SENSOR_ROLES:
                raise InputError(
                    f"{src}: {role}.message = {wanted}: several messages, expected one (only the sensor "
                    "roles may be spread over several)"
                )
            self.parts[role] = parts
        # a role's fields over its parts: each required one somewhere
        for role, parts in self.parts.items():
            have = {f for p in parts for f in p.signals}
            missing = [f for f in ROLE_FIELDS[role][0] if f not in have]
            if missing:
                raise InputError(f"{src}: {role}: fields {missing} not in any of its messages, expected all")
        self._check_shared_messages()
        #: the first (usually only) part of each role: what encoding a single role uses
        self.roles: dict[str, RoleSpec] = {r: p[0] for r, p in self.parts.items()}
        self.parts_by_id: dict[int, list[RoleSpec]] = {}
        for parts in self.parts.values():
            for p in parts:
                self.parts_by_id.setdefault(p.frame_id, []).append(p)
        #: frame ID -> its (first) part, for the frames of one role
        self.by_id: dict[int, RoleSpec] = {fid: ps[0] for fid, ps in self.parts_by_id.items()}
        self.sensor_ids = frozenset(
            p.frame_id for k, ps in self.parts.items() if k in SENSOR_ROLES for p in ps
        )
        #: per sensor role, the signed permutation of the tool description (``sensor = M tool``),
        #: set by :func:`rssbench.hil.setup.apply_tool` (the mapping's ``tool`` or ``--tool``)
        self.tool_axes: dict[str, np.ndarray] = {}

    def assembler_options(self) -> dict[str, Any]:
        """What an :class:`~rssbench.hil.assembler.Assembler` needs to know of this codec."""
        return {"counter_modulo": self.counter_modulo(), "parts": self.role_parts(), "axes": self.tool_axes}

    def _check_shared_messages(self) -> None:
        """Roles that share a message share its counter and checksum: their settings must agree
        (else every frame would fail one role's checksum, or carry two sample indices)."""
        keys = ("checksum_byte", "checksum_algorithm", "checksum_id_bytes", "data_id", "counter_modulo",
                "counter_step", "counter_start")  # fmt: skip
        by_msg: dict[int, list[RoleSpec]] = {}
        for parts in self.parts.values():
            for p in parts:
                by_msg.setdefault(p.frame_id, []).append(p)
        for parts in by_msg.values():
            first = parts[0]
            for other in parts[1:]:
                for k in keys:
                    mine, theirs = getattr(first, k), getattr(other, k)
                    shared = k.startswith("checksum") or k == "data_id"
                    if not shared and ("counter" not in first.signals or "counter" not in other.signals):
                        continue
                    if shared and (first.checksum_byte is None or other.checksum_byte is None):
                        continue
                    if mine != theirs:
                        raise InputError(
                            f"{self.mapping.source}: {first.role} and {other.role} share {first.part} but "
                            f"differ in its {k} ({mine!r} and {theirs!r}), expected the same"
                        )

    # -- facts from the DBC ----------------------------------------------------------------------
    @property
    def sensor_roles(self) -> tuple[str, ...]:
        return tuple(r for r in SENSOR_ROLES if r in self.roles)

    def role_parts(self) -> dict[str, tuple[str, ...]]:
        """The messages each sensor role's fields come in (what the assembler waits for)."""
        return {r: tuple(p.part for p in self.parts[r]) for r in self.sensor_roles}

    def attitude_can_say_held(self) -> bool:
        """Whether the attitude frame can carry the link flag "accelerometer stale, attitude held"
        (a quality signal of at least 9 bits). If not, the runner sends no held heartbeats: a
        repeated attitude nobody can tell from a fresh one would mislead a controller; silence
        does not."""
        spec = self.roles.get("attitude")
        return spec is not None and "quality" in spec.signals and spec.signals["quality"].raw_max >= 0x1FF

    def full_scale(self) -> dict[str, list[float]]:
        r"""Each sensor role's full scale in SI per axis, in tool axes, keyed as the stream meta
        has it (:data:`~rssbench.filter.interface.guard.RANGE_KEYS`).

        Per axis signal (``x``, ``y``, ``z``, sensor axes) that can saturate
        (:attr:`SignalSpec.bipolar`), the smaller magnitude of the values at its two raw limits,
        computed as :meth:`decode` computes them,

        .. math:: r_i = \min(|(\mathrm{raw}_{min} s + o) u|, |(\mathrm{raw}_{max} s + o) u|)

        (``s``, ``o`` the signal's factor and offset, ``u`` the role's ``unit_scale``); where a
        role is spread over several messages, per axis the smallest over the parts that carry
        it. The tool's axes (:attr:`tool_axes`, the signed permutation ``M`` with
        ``sensor = M tool``) then give tool axis ``j`` the full scale of the sensor axis ``i``
        that reads it (:math:`M_{ij} \ne 0`: magnitudes, no signs). A reading that :meth:`decode`
        calls saturated is so at or beyond its axis' full scale; a reading one step inside the
        wider raw limit (raw -32767 of a signed 16-bit signal, whose -32768 end is the wider)
        has the narrower end's magnitude and reads as at full scale too: one magnitude per axis
        cannot tell the two ends apart, and the narrower one must hold (its raw limit is
        saturated).

        Returns
        -------
        dict
            Meta key -> ``[x, y, z]`` in tool axes (``inf``: an axis without a signal that can
            saturate). A role with no such signal has none."""
        out: dict[str, list[float]] = {}
        for role, key in RANGE_KEYS.items():
            sensor = [math.inf] * 3
            for p in self.parts.get(role, ()):
                for i, f in enumerate(("x", "y", "z")):
                    s = p.signals.get(f)
                    if s is not None and s.bipolar:
                        ends = (abs((r * s.scale + s.offset) * p.unit_scale) for r in (s.raw_min, s.raw_max))
                        sensor[i] = min(sensor[i], *ends)
            if all(math.isinf(v) for v in sensor):
                continue
            m = self.tool_axes.get(role)
            if m is None:
                out[key] = sensor
            else:  # tool j <- the sensor axis i that reads it (tool = M^T sensor)
                out[key] = [sensor[int(np.argmax(np.abs(m[:, j])))] for j in range(3)]
        return out

    def counter_modulo(self) -> int:
        """Samples in one counter cycle (the sensor roles agree on it; 256 without counters)."""
        mods = {p.counter_modulo for r in self.sensor_roles for p in self.parts[r] if p.counter_modulo}
        if len(mods) > 1:
            raise InputError(
                f"{self.mapping.source}: the sensor counters cycle over {sorted(mods)} samples, "
                "expected one cycle"
            )
        return mods.pop() if mods else 256

    def sample_rate_hz(self) -> float:
        """The mapping's ``sample_rate_hz``, else the accelerometer message's cycle time, else 100 Hz."""
        if self.mapping.sample_rate_hz:
            return self.mapping.sample_rate_hz
        cycle = self.roles["accel"].message.cycle_time
        return 1000.0 / cycle if cycle else 100.0

    # -- checksum --------------------------------------------------------------------------------
    def _checksum(self, spec: RoleSpec, data: bytes | bytearray) -> int:
        i = spec.checksum_byte
        body = bytes(data[:i]) + bytes(data[i + 1 :])
        alg = spec.checksum_algorithm
        if alg == "e2e-p1":
            return crc8_e2e_p1(spec.data_id, body)
        fid = spec.frame_id
        head = bytes((fid >> (8 * j)) & 0xFF for j in range(spec.checksum_id_bytes))
        if alg == "crc8-sae-j1850":
            return crc8_sae_j1850(head + body)
        if alg == "crc8-autosar":
            return crc8_autosar(head + body)
        return xor8(head + body)

    # -- decoding --------------------------------------------------------------------------------
    def decode(self, msg: can.Message) -> Decoded:
        """Decode a received frame of one role; raises :class:`FrameError` otherwise (a frame
        that carries several roles: :meth:`decode_all`)."""
        return self.decode_all(msg)[0]

    def decode_all(self, msg: can.Message) -> list[Decoded]:
        """Every role part a received frame carries (usually one); raises :class:`FrameError`
        for a frame that cannot be used."""
        if msg.is_error_frame or msg.is_remote_frame:
            raise FrameError("bad_frame", "error or remote frame")
        parts = self.parts_by_id.get(msg.arbitration_id)
        if parts is None or msg.is_extended_id != bool(parts[0].message.is_extended_frame):
            raise FrameError("unknown_id", f"ID 0x{msg.arbitration_id:X}")
        first = parts[0]
        data = msg.data
        if msg.dlc != first.length or len(data) != first.length:
            raise FrameError("bad_dlc", f"{first.message.name}: DLC {msg.dlc}, expected {first.length}")
        for spec in parts:
            if spec.checksum_byte is not None and data[spec.checksum_byte] != self._checksum(spec, data):
                raise FrameError("checksum", f"{spec.message.name}: checksum mismatch")
        try:
            raw = first.message.decode(bytes(data), decode_choices=False, scaling=False)
        except Exception as exc:  # cantools raises several types on malformed data
            raise FrameError("bad_frame", f"{first.message.name}: {exc}") from None
        return [self._values(spec, raw, float(msg.timestamp)) for spec in parts]

    @staticmethod
    def _values(spec: RoleSpec, raw: dict[str, Any], timestamp: float) -> Decoded:
        values: dict[str, float] = {}
        saturated = False
        counter = None
        us = spec.unit_scale
        for fld, s in spec.signals.items():
            r = int(raw[s.name])
            if fld == "counter":
                # the sample counter: the raw one less its start, over its step, in its cycle
                cycle = spec.counter_modulo * spec.counter_step
                counter = ((r - spec.counter_start) % cycle) // spec.counter_step
            elif fld != "checksum":
                if s.bipolar and (r == s.raw_min or r == s.raw_max):
                    saturated = True  # a measurement at its range limit, signed or with an offset
                values[fld] = (r * s.scale + s.offset) * us
        return Decoded(spec.role, values, counter, saturated, timestamp, spec.part)

    # -- encoding --------------------------------------------------------------------------------
    def encode(
        self, role: str, values: dict[str, float], timestamp: float = 0.0, counter: int | None = None
    ) -> can.Message:
        """Encode SI ``values`` (field -> value) of ``role`` (a role in one message of its own;
        else :meth:`encode_sample`); out-of-range values saturate at the raw limits, NaN becomes
        the raw maximum (the DBC's not-available code); the counter wraps; the checksum is
        computed."""
        parts = self.parts[role]
        if len(parts) > 1 or len(self.parts_by_id[parts[0].frame_id]) > 1:
            msgs = self.encode_sample({role: values}, counter, timestamp)
            return msgs[0]
        return self._encode_message([(parts[0], values)], timestamp, counter)

    def encode_sample(
        self, values: dict[str, dict[str, float]], counter: int | None = None, timestamp: float = 0.0
    ) -> list[can.Message]:
        """One sample's frames: every message that carries a part of a role in ``values``
        (role -> field -> SI value), each role's part in it, one frame per message."""
        by_msg: dict[int, list[tuple[RoleSpec, dict[str, float]]]] = {}
        for role, vals in values.items():
            for p in self.parts[role]:
                by_msg.setdefault(p.frame_id, []).append((p, vals))
        return [self._encode_message(items, timestamp, counter) for items in by_msg.values()]

    def _encode_message(
        self, items: list[tuple[RoleSpec, dict[str, float]]], timestamp: float, counter: int | None
    ) -> can.Message:
        first = items[0][0]
        raw: dict[str, int] = {}
        for spec, values in items:
            us = spec.unit_scale
            for fld, s in spec.signals.items():
                if fld == "counter":
                    k = 0 if counter is None else int(counter)
                    cycle = spec.counter_modulo * spec.counter_step
                    raw[s.name] = (spec.counter_start + (k % spec.counter_modulo) * spec.counter_step) % cycle
                    continue
                if fld == "checksum":
                    raw[s.name] = 0
                    continue
                v = values.get(fld, 0.0)
                if v is None or not math.isfinite(v):
                    raw[s.name] = s.raw_max
                    continue
                if fld == "quality":  # bit flags: the bits the signal has room for, never clamped
                    raw[s.name] = int(v) & s.raw_max
                    continue
                r = round((v / us - s.offset) / s.scale)
                raw[s.name] = min(max(r, s.raw_min), s.raw_max)
        for sig in first.message.signals:  # signals of the message no role field names: zero
            raw.setdefault(sig.name, 0)
        data = bytearray(first.message.encode(raw, scaling=False, strict=False))
        for spec, _ in items:
            if spec.checksum_byte is not None:
                data[spec.checksum_byte] = self._checksum(spec, data)
        return can.Message(
            timestamp=timestamp,
            arbitration_id=first.frame_id,
            is_extended_id=bool(first.message.is_extended_frame),
            data=data,
            is_rx=False,
        )

    @staticmethod
    def _angle(spec: RoleSpec, fld: str, deg: float) -> float:
        """An angle in the range its DBC signal states: [-180, 180) where the signal's minimum
        is negative, else [0, 360)."""
        s = spec.signals[fld]
        if not math.isfinite(deg):
            return math.nan
        if s.minimum is not None and s.minimum < 0.0:
            return turn_float(deg + 180.0, 360.0) - 180.0
        return turn_float(deg, 360.0)  # (a hair below 0 reads 0, not 360: sim/angles.py)

    def encode_attitude(
        self, est: Any, quality: int, counter: int, timestamp: float = 0.0
    ) -> list[can.Message]:
        """The attitude frames of one estimate (degrees on the bus; azimuth and toolface in the
        range their signals state); NaN angles -> not available. No ``attitude`` role mapped:
        none. The quality goes out in the bits its signal has (masked, never clamped)."""
        if "attitude" not in self.roles:
            return []
        out = []
        spec = self.roles["attitude"]
        inc = math.degrees(est.inc_rad)
        inc_max = spec.signals["inclination"].maximum or 180.0
        vals = {
            "inclination": min(max(inc, 0.0), inc_max) if math.isfinite(inc) else math.nan,
            "azimuth": self._angle(spec, "azimuth", math.degrees(est.azi_rad)),
            "toolface": self._angle(spec, "toolface", math.degrees(est.tf_rad)),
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
