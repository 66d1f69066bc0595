"""Filters by name: what ``rssbench filter -f NAME`` and ``rssbench filter --list`` reach.

``white-ukf``, ``paper-ukf`` and ``rss-ukf`` are the compiled filters (:mod:`rssbench.filter.fast_paper`,
:mod:`rssbench.filter.fast_rss`); the Python classes :class:`PaperUKF`, :class:`WhiteUKF` and
:class:`RssUKF` they derive from are their oracles, used directly by tests and the ablation.
"""

from __future__ import annotations

from rssbench.errors import InputError
from rssbench.filter.base import AttitudeFilter, FilterConfig
from rssbench.filter.fast_paper import FastPaperUKF, FastWhiteUKF
from rssbench.filter.fast_rss import FastRssUKF
from rssbench.filter.lowpass import LowpassSurvey
from rssbench.filter.paper_ukf import FilterpyUKF
from rssbench.filter.raw import RawSurvey
from rssbench.filter.rss_rts import RssRTS

FILTERS: dict[str, type[AttitudeFilter]] = {
    cls.name: cls
    for cls in (RawSurvey, LowpassSurvey, FastWhiteUKF, FastPaperUKF, FilterpyUKF, FastRssUKF, RssRTS)
}


def make_filter(name: str, config: FilterConfig) -> AttitudeFilter:
    """A new filter by registered name; an unknown name is an :class:`InputError`."""
    try:
        cls = FILTERS[name]
    except KeyError:
        raise InputError(f"filter name {name!r}: unknown, expected one of {sorted(FILTERS)}") from None
    return cls(config)
