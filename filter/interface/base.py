"""The interface every filter shares, its configuration, and its outputs.

``step(frame) -> AttitudeEstimate`` serves live data; ``run(stream) -> AttitudeStream`` serves
offline data and is, by construction, exactly repeated ``step``.
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from rssbench.errors import InputError
from rssbench.filter.geometry.survey import DEFAULT_EAST_WEST_THRESHOLD, DEFAULT_VERTICAL_THRESHOLD_RAD
from rssbench.filter.interface.guard import Guard, full_scales
from rssbench.sim.stream import SensorFrame, SensorStream

Array = NDArray[np.float64]

#: options a stream contributes about its own sensors (filters that do not model them ignore them)
STREAM_OPTION_KEYS = frozenset(
    {
        "estimate_gravity",
        "radial_offset_m",
        "sensor_delay_s",
        "mag_delay_s",
        "gyro_delay_s",
        "field_ned_nT",
        "accel_range_mps2",
        "mag_range_nT",
        "gyro_range_rps",
        "accel_bias_mps2",
        "mag_bias_nT",
        "mag_noise_nT",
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
        if stream.gyro_rps is None and len(stream) > 0:
            # a recording without a gyro: the rate is the magnetometer's, so the attitude is
            # carried at its time (a tool file may still state the gyro's delay). Not for an
            # empty template (a live run's, hil/setup.py), whose frames are still to come.
            known.pop("gyro_delay_s", None)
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

    @classmethod
    def concatenate(cls, parts: list[AttitudeStream], meta: dict[str, Any]) -> AttitudeStream:
        """The ``parts`` one after the other."""
        names = ("t_s", "q_nb", "inc_rad", "azi_rad", "tf_rad", "inc_sigma_rad", "azi_sigma_rad")
        names += ("tf_sigma_rad", "accel_filt_mps2", "quality")
        return cls(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in names}, meta=meta)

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
    """Base class: subclasses implement :meth:`_reset`, :meth:`_step` and, where faster than
    repeated steps, :meth:`_run` (and :meth:`_run_into` for a compiled kernel).

    The public :meth:`reset`, :meth:`step`, :meth:`run` and :meth:`run_into` put every input
    and output through the filter's :class:`~rssbench.filter.interface.guard.Guard`: readings no
    sensor can give are not used and flagged, gaps flagged, a gap beyond ``RESTART_GAP_S``
    restarts the filter, and no angle leaves non-finite.
    """

    name: ClassVar[str]
    summary: ClassVar[str]
    #: whether the filter reports a 1-sigma of each angle; False (``raw``, ``lowpass``: no error
    #: model): its sigmas are NaN and its output files have no sigma columns
    has_sigma: ClassVar[bool] = True
    #: the channels the filter uses: a non-finite value in one flags the sample ``MISSING``
    channels: ClassVar[tuple[str, ...]] = ("accel", "mag")
    #: the filter applies the physical limits, the dead-magnetometer check and the restart
    #: itself (``rss-ukf``, in its kernel): the guard only flags gaps and holds
    screens_itself: ClassVar[bool] = False

    def __init__(self, config: FilterConfig) -> None:
        self.config = config
        self.guard = Guard(
            config.dt_s, self.channels, self.screens_itself, self.has_sigma, full_scales(config.options)
        )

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

    # --- what a filter implements ----------------------------------------------------------

    @abstractmethod
    def _reset(self) -> None:
        """Forget all state: the next ``_step`` is the first."""

    @abstractmethod
    def _step(self, frame: SensorFrame) -> AttitudeEstimate:
        """Consume one (screened) frame, return the estimate at its time."""

    def _run(self, stream: SensorStream) -> AttitudeStream:
        """Continue from the current state over a (screened) stream: by default repeated
        :meth:`_step`; a filter overrides it with the same result, faster."""
        out = AttitudeStream.allocate(len(stream), self.output_meta())
        for i, frame in enumerate(stream.frames()):
            out.store(i, self._step(frame))
        return out

    def _run_into(self, stream: SensorStream, rows: NDArray[np.float64]) -> None:
        """Continue over a (screened) stream, writing ``(N, 15)`` output rows (the layout of
        :mod:`rssbench.filter.kernels.rows`): by default :meth:`_run`'s columns."""
        from rssbench.filter.kernels.rows import stream_to_rows

        stream_to_rows(self._run(stream), rows)

    # --- what every caller uses --------------------------------------------------------------

    def reset(self) -> None:
        """Forget all state: the next ``step`` is the first."""
        self.guard.reset()
        self._reset()

    def step(self, frame: SensorFrame) -> AttitudeEstimate:
        """Consume one frame, return the estimate at its time (live data)."""
        frame, flags, restart = self.guard.screen_frame(frame)
        if restart:
            self._reset()
        return self.guard.finish_estimate(self._step(frame), flags)

    def run(self, stream: SensorStream) -> AttitudeStream:
        """The whole stream from a fresh state: exactly ``[step(f) for f in stream.frames()]``."""
        self.reset()
        screened, flags, restarts = self.guard.screen(stream)
        if not restarts:
            out = self._run(screened)
        else:
            parts = []
            for a, b in _segments(len(stream), restarts):
                if a in restarts:
                    self._reset()
                parts.append(self._run(_rows(screened, a, b)))
            out = AttitudeStream.concatenate(parts, parts[0].meta)
        self.guard.finish(
            out.q_nb, out.inc_rad, out.azi_rad, out.tf_rad,
            (out.inc_sigma_rad, out.azi_sigma_rad, out.tf_sigma_rad), out.quality, flags,
        )  # fmt: skip
        return out

    def run_into(self, stream: SensorStream, rows: NDArray[np.float64]) -> None:
        """Continue from the current state over ``stream`` (a chunk of a longer one), writing
        ``(N, 15)`` output rows: chunk after chunk, exactly :meth:`run` of the whole."""
        from rssbench.filter.kernels.rows import finish_rows

        screened, flags, restarts = self.guard.screen(stream)
        for a, b in _segments(len(stream), restarts):
            if a in restarts:
                self._reset()
            self._run_into(_rows(screened, a, b) if (a, b) != (0, len(stream)) else screened, rows[a:b])
        finish_rows(self.guard, rows, flags)


def _segments(n: int, restarts: list[int]) -> list[tuple[int, int]]:
    """The ``[a, b)`` pieces of ``n`` samples cut at the ``restarts``."""
    cuts = sorted({0, *restarts, n})
    return [(a, b) for a, b in itertools.pairwise(cuts) if b > a]


def _rows(stream: SensorStream, a: int, b: int) -> SensorStream:
    """Samples ``[a, b)`` of ``stream`` (views; no truth)."""
    cut = lambda x: None if x is None else x[a:b]  # noqa: E731
    return replace(
        stream, t_s=stream.t_s[a:b], accel_mps2=stream.accel_mps2[a:b], mag_nT=cut(stream.mag_nT),
        gyro_rps=cut(stream.gyro_rps), rpm=cut(stream.rpm), truth=None,
    )  # fmt: skip
