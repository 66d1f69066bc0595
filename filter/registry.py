"""Filters by name: what ``rssbench filter -f NAME`` and ``rssbench filter --list`` reach.

``white-ukf``, ``paper-ukf`` and ``rss-ukf`` are the compiled filters (:mod:`rssbench.filter.kernels.paper`,
:mod:`rssbench.filter.kernels.rss`); the Python classes :class:`PaperUKF`, :class:`WhiteUKF` and
:class:`RssUKF` they derive from are their oracles, used directly by tests and the ablation.

The registry is lazy: importing it, listing the names and summaries and checking a name import no
filter module (numba, scipy.signal, filterpy stay unloaded). A filter's module is imported the
first time that filter is made (:func:`make_filter`) or its class asked for (:func:`filter_class`),
so that a command checks all of its input before it pays for any kernel. The summaries live here
for the same reason; a test holds each one equal to its class's ``summary``.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from rssbench.errors import InputError

if TYPE_CHECKING:
    from rssbench.filter.interface.base import AttitudeFilter, FilterConfig

#: the smoother keeps both passes of the whole stream in memory: 650 to 780 bytes a sample measured
#: (100,000 and 400,000 samples), about 1 KB with the stream itself; 4,000,000 samples (11 h at
#: 100 Hz) is about 4 GB
SMOOTHER_MAX_ROWS = 4_000_000

#: the filter ``rssbench filter`` runs without ``-f`` (and ``hil run``/``hil replay``): the most
#: accurate causal one (``rss-rts``, offline only, smooths a logged stream further)
DEFAULT_FILTER = "rss-ukf"


@dataclass(frozen=True)
class FilterEntry:
    """One registered filter: where its class lives, and what ``--list`` says about it.

    ``chunked``: ``rssbench filter`` streams the file through it chunk by chunk, in memory
    constant in the file's length (``run_into``: the state carried from chunk to chunk); only
    the smoother, which runs the whole stream backward, is not;
    ``has_sigma``: the filter reports a 1-sigma of each angle
    (``raw`` and ``lowpass`` have no error model, see :attr:`AttitudeFilter.has_sigma`).
    """

    name: str
    module: str
    cls: str
    summary: str
    chunked: bool = False
    has_sigma: bool = True
    #: the channels the filter cannot run without (``"gyro"``: the peers integrate the rate)
    needs: tuple[str, ...] = ()
    #: a filter that holds the whole stream in memory (not ``chunked``): the most samples a
    #: command gives it (larger files are refused with one line, before they are read)
    max_rows: int | None = None

    def memory_note(self) -> str:
        """What ``--list`` says about the filter's memory: nothing for a chunked filter."""
        if self.chunked or self.max_rows is None:
            return ""
        return f" [whole file in memory, about 1 KB a sample: at most {self.max_rows:,} samples]"

    def load(self) -> type[AttitudeFilter]:
        """The filter class (imports its module: for a compiled filter, numba and its kernels)."""
        return getattr(importlib.import_module(self.module), self.cls)


_ENTRIES = (
    FilterEntry(
        "raw", "rssbench.filter.raw", "RawSurvey", "survey equations on every sample (no filtering)",
        has_sigma=False, chunked=True,
    ),
    FilterEntry(
        "lowpass", "rssbench.filter.lowpass", "LowpassSurvey",
        "Butterworth low-pass on accelerometer and magnetometer, then survey math", has_sigma=False,
        chunked=True,
    ),
    FilterEntry(
        "white-ukf", "rssbench.filter.kernels.paper", "FastWhiteUKF",
        "quaternion UKF, white accelerometer noise (the paper's ref. [1])", chunked=True,
    ),
    FilterEntry(
        "paper-ukf", "rssbench.filter.kernels.paper", "FastPaperUKF",
        "the paper's 4-state quaternion UKF (earth-rate model, accelerometer + noise model)", chunked=True,
    ),
    FilterEntry(
        "filterpy-ukf", "rssbench.filter.paper_ukf", "FilterpyUKF",
        "filterpy's UnscentedKalmanFilter on the paper's model (the peer)", chunked=True,
    ),
    FilterEntry(
        "rss-ukf", "rssbench.filter.kernels.rss", "FastRssUKF",
        "error-state quaternion UKF: gyro propagation, accel + mag, vibration state, delay, gating",
        chunked=True,
    ),
    FilterEntry(
        "rss-rts", "rssbench.filter.rss_rts", "RssRTS",
        "offline forward-backward smoother of rss-ukf (logged data)",
        max_rows=SMOOTHER_MAX_ROWS,
    ),
    FilterEntry(
        "vqf", "rssbench.filter.peers.vqf_peer", "VqfPeer",
        "peer baseline: VQF (Laidig & Seel 2023, PyPI vqf), gyro + accel + mag, no covariance",
        has_sigma=False, needs=("gyro",), chunked=True,
    ),
    FilterEntry(
        "imufusion", "rssbench.filter.peers.imufusion_peer", "ImufusionPeer",
        "peer baseline: Fusion AHRS (x-io, PyPI imufusion), gyro + accel + mag, no covariance",
        has_sigma=False, needs=("gyro",), chunked=True,
    ),
)  # fmt: skip


class _Registry(Mapping[str, "type[AttitudeFilter]"]):
    """``FILTERS``: a read-only mapping name -> filter class, in registration order, whose
    classes are imported on first access by name (iterating, ``in``, ``len`` import nothing)."""

    def __init__(self, entries: tuple[FilterEntry, ...]) -> None:
        self._entries = {e.name: e for e in entries}

    def __getitem__(self, name: str) -> type[AttitudeFilter]:
        return self._entries[name].load()

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def entry(self, name: str) -> FilterEntry:
        """The registry entry of ``name`` (no import); an unknown name is an :class:`InputError`."""
        try:
            return self._entries[name]
        except KeyError:
            raise InputError(
                f"filter name {name!r}: unknown, expected one of {sorted(self._entries)}"
            ) from None

    def entries(self) -> tuple[FilterEntry, ...]:
        return tuple(self._entries.values())


FILTERS = _Registry(_ENTRIES)


def check_filter_name(name: str) -> FilterEntry:
    """The entry of a registered filter name, without importing the filter; an unknown name is
    an :class:`InputError`."""
    return FILTERS.entry(name)


def filter_class(name: str) -> type[AttitudeFilter]:
    """The class of a registered filter (imports its module)."""
    return check_filter_name(name).load()


def runnable(names, stream) -> tuple[list[str], list[str]]:
    """Of the filter ``names``, those that can run on ``stream`` and those that cannot (a peer
    that integrates the gyro, on a stream without one), without importing any filter: for the
    commands that run every filter (``compare``, ``demo``, the benchmarks)."""
    ok, refused = [], []
    for name in names:
        needs = FILTERS._entries[name].needs
        missing = "gyro" in needs and stream.gyro_rps is None
        (refused if missing else ok).append(name)
    return ok, refused


def make_filter(name: str, config: FilterConfig) -> AttitudeFilter:
    """A new filter by registered name; an unknown name is an :class:`InputError`."""
    return filter_class(name)(config)
