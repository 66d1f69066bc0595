"""The interface every filter shares, its configuration, and its outputs.

``step(frame) -> AttitudeEstimate`` serves live data; ``run(stream) -> AttitudeStream`` serves
offline data and is, by construction, exactly repeated ``step``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from rssbench.errors import InputError
from rssbench.filter.geometry.survey import DEFAULT_EAST_WEST_THRESHOLD, DEFAULT_VERTICAL_THRESHOLD_RAD
from rssbench.sim.stream import SensorFrame, SensorStream

Array = NDArray[np.float64]

#: options a stream contributes about its own sensors (filters that do not model them ignore them)
STREAM_OPTION_KEYS = frozenset(
    {
        "estimate_gravity",
        "radial_offset_m",
        "sensor_delay_s",
        "mag_delay_s",
        "field_ned_nT",
        "accel_range_mps2",
        "mag_range_nT",
        "gyro_range_rps",
    }
)
#: of those, the ones a stream's meta gives directly (``field_ned_nT`` is computed)
_DIRECT_KEYS = tuple(sorted(STREAM_OPTION_KEYS - {"field_ned_nT", "estimate_gravity"}))

#: the paper's earth rate, 15.1 deg/h (the sidereal value is 15.041 deg/h)
PAPER_EARTH_RATE_RPS = np.deg2rad(15.1) / 3600.0


@dataclass(frozen=True)
class FilterConfig:
    """What a filter needs to know about the site and the stream.

    ``declination_rad`` None means the azimuth stays magnetic. Built from a stream's ``meta`` by
    :meth:`from_stream`; the command line overrides fields from its flags.
    """

    dt_s: float = 0.03
    g_mps2: float = 9.78
    latitude_rad: float = float(np.deg2rad(36.0))
    earth_rate_rps: float = float(PAPER_EARTH_RATE_RPS)
    declination_rad: float | None = None
    vertical_threshold_rad: float = float(DEFAULT_VERTICAL_THRESHOLD_RAD)
    east_west_threshold: float = DEFAULT_EAST_WEST_THRESHOLD
    options: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_stream(cls, stream: SensorStream, **overrides: Any) -> FilterConfig:
        """Configuration from ``stream.meta`` (degrees there), then ``overrides`` (SI)."""
        meta = stream.meta
        cfg = cls(dt_s=stream.dt_s if len(stream) > 1 else float(meta.get("dt_s", cls.dt_s)))
        if "g_mps2" in meta:
            cfg = replace(cfg, g_mps2=float(meta["g_mps2"]))
        elif len(stream):
            # A file with no site data: the median accelerometer magnitude is the local gravity.
            with np.errstate(over="ignore"):  # a 1e300 cell: inf, left out below
                norms = np.linalg.norm(stream.accel_mps2, axis=1)
            finite = norms[np.isfinite(norms)]
            if finite.size:
                cfg = replace(cfg, g_mps2=float(np.median(finite)))
        if "latitude_deg" in meta:
            cfg = replace(cfg, latitude_rad=float(np.deg2rad(meta["latitude_deg"])))
        if meta.get("declination_deg") is not None:
            cfg = replace(cfg, declination_rad=float(np.deg2rad(meta["declination_deg"])))
        # What a stream knows about its own sensors, for the filters that model it.
        known = {k: meta[k] for k in _DIRECT_KEYS if k in meta}
        if all(k in meta for k in ("total_field_nT", "dip_deg", "declination_deg")):
            dip, dec = np.deg2rad(meta["dip_deg"]), np.deg2rad(meta["declination_deg"])
            f = float(meta["total_field_nT"])
            known["field_ned_nT"] = [
                f * np.cos(dip) * np.cos(dec),
                f * np.cos(dip) * np.sin(dec),
                f * np.sin(dip),
            ]
        if known:
            cfg = replace(cfg, options={**cfg.options, **known})
        if "paper_noise_model" in meta:
            # The stream says whether the paper's noise model is in it (simulated data).
            cfg = replace(cfg, options={**cfg.options, "use_noise_model": bool(meta["paper_noise_model"])})
        overrides = {k: v for k, v in overrides.items() if v is not None}
        if "g_mps2" not in meta and "g_mps2" not in overrides:
            # Nobody said what gravity is here: the median above is a first guess (vibration and
            # the lever arm push it up), and the filters that can estimate it online do so.
            cfg = replace(cfg, options={**cfg.options, "estimate_gravity": True})
        cfg = replace(cfg, **overrides)
        if not cfg.dt_s > 0.0:
            raise InputError(f"filter config dt_s: {cfg.dt_s!r}, expected > 0")
        if not cfg.g_mps2 > 0.0:
            src = meta.get("source", "stream")
            given = "g_mps2" in meta or "g_mps2" in overrides
            why = "" if given else " (the median |accel|: a dead accelerometer?)"
            raise InputError(f"{src}: filter config g_mps2: {cfg.g_mps2!r}{why}, expected > 0")
        return cfg


@dataclass(slots=True)
class AttitudeEstimate:
    """One filter output. Angles in radians; sigmas are 1-sigma.

    Sigmas are NaN in a filter that has no error model (``has_sigma`` False: ``raw``,
    ``lowpass``; output files leave those columns out), and otherwise only where there is no
    attitude at all (the paper's UKFs before their first valid sample). An azimuth that cannot
    be known (no magnetometer: quality ``NO_MAGNETOMETER``) is finite, its value a placeholder,
    and in every filter that reports sigmas its sigma is pi (180 deg), the "know nothing" value.
    """

    t_s: float
    q_nb: Array
    inc_rad: float
    azi_rad: float
    tf_rad: float
    inc_sigma_rad: float
    azi_sigma_rad: float
    tf_sigma_rad: float
    accel_filt_mps2: Array
    quality: int


@dataclass(frozen=True)
class AttitudeStream:
    """Columnar filter output; ``meta['north']`` says which north the azimuth refers to, and
    ``meta['sigma'] == 'none'`` marks the output of a filter without an error model (its sigma
    columns are NaN in memory and left out of files)."""

    t_s: Array
    q_nb: Array
    inc_rad: Array
    azi_rad: Array
    tf_rad: Array
    inc_sigma_rad: Array
    azi_sigma_rad: Array
    tf_sigma_rad: Array
    accel_filt_mps2: Array
    quality: NDArray[np.uint16]
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @classmethod
    def allocate(cls, n: int, meta: dict[str, Any]) -> AttitudeStream:
        nan = lambda *shape: np.full((n, *shape), np.nan)  # noqa: E731
        return cls(
            t_s=nan(),
            q_nb=nan(4),
            inc_rad=nan(),
            azi_rad=nan(),
            tf_rad=nan(),
            inc_sigma_rad=nan(),
            azi_sigma_rad=nan(),
            tf_sigma_rad=nan(),
            accel_filt_mps2=nan(3),
            quality=np.zeros(n, dtype=np.uint16),
            meta=meta,
        )

    def store(self, i: int, e: AttitudeEstimate) -> None:
        """Write estimate ``e`` into row ``i``."""
        self.t_s[i] = e.t_s
        self.q_nb[i] = e.q_nb
        self.inc_rad[i], self.azi_rad[i], self.tf_rad[i] = e.inc_rad, e.azi_rad, e.tf_rad
        self.inc_sigma_rad[i] = e.inc_sigma_rad
        self.azi_sigma_rad[i] = e.azi_sigma_rad
        self.tf_sigma_rad[i] = e.tf_sigma_rad
        self.accel_filt_mps2[i] = e.accel_filt_mps2
        self.quality[i] = e.quality


class AttitudeFilter(ABC):
    """Base class: subclasses implement :meth:`reset` and :meth:`step`; :meth:`run` loops."""

    name: ClassVar[str]
    summary: ClassVar[str]
    #: whether the filter reports a 1-sigma of each angle; False (``raw``, ``lowpass``: no error
    #: model): its sigmas are NaN and its output files have no sigma columns
    has_sigma: ClassVar[bool] = True

    def __init__(self, config: FilterConfig) -> None:
        self.config = config

    @property
    def north(self) -> str:
        return "magnetic" if self.config.declination_rad is None else "true"

    def output_meta(self, **extra: Any) -> dict[str, Any]:
        """The ``meta`` of this filter's :class:`AttitudeStream`: its name, its north and, for a
        filter without an error model, ``sigma: 'none'`` (the writers then leave the sigma
        columns out)."""
        meta: dict[str, Any] = {"filter": self.name, "north": self.north}
        if not self.has_sigma:
            meta["sigma"] = "none"
        return {**meta, **extra}

    @abstractmethod
    def reset(self) -> None:
        """Forget all state: the next ``step`` is the first."""

    @abstractmethod
    def step(self, frame: SensorFrame) -> AttitudeEstimate:
        """Consume one frame, return the estimate at its time."""

    def run(self, stream: SensorStream) -> AttitudeStream:
        """The whole stream from a fresh state: exactly ``[step(f) for f in stream.frames()]``."""
        self.reset()
        out = AttitudeStream.allocate(len(stream), self.output_meta())
        for i, frame in enumerate(stream.frames()):
            out.store(i, self.step(frame))
        return out
