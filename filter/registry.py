"""Filters by name: what ``rssbench filter -f NAME`` and ``rssbench filter --list`` reach."""

from __future__ import annotations

from rssbench.errors import InputError
from rssbench.filter.base import AttitudeFilter, FilterConfig
from rssbench.filter.lowpass import LowpassSurvey
from rssbench.filter.paper_ukf import FilterpyUKF, PaperUKF, WhiteUKF
from rssbench.filter.raw import RawSurvey
from rssbench.filter.rss_rts import RssRTS
from rssbench.filter.rss_ukf import RssUKF

FILTERS: dict[str, type[AttitudeFilter]] = {
    cls.name: cls for cls in (RawSurvey, LowpassSurvey, WhiteUKF, PaperUKF, FilterpyUKF, RssUKF, RssRTS)
}


def make_filter(name: str, config: FilterConfig) -> AttitudeFilter:
    """A new filter by registered name; an unknown name is an :class:`InputError`."""
    try:
        cls = FILTERS[name]
    except KeyError:
        raise InputError(f"filter name {name!r}: unknown, expected one of {sorted(FILTERS)}") from None
    return cls(config)
