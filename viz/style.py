"""Colours and names shared by every view: the matplotlib figures and the Rerun recordings.

One source for both, so that a filter has the same colour and the same name in a report's PNG
and in the viewer. Colours are hex strings here; :func:`rgb` gives Rerun's 0-255 tuples.
"""

from __future__ import annotations

COLORS = {
    "truth": "#000000",
    "raw": "#9e9e9e",
    "paper-ukf": "#d62728",
    "paper-ukf (no noise model)": "#ff9896",
    "lowpass": "#8c564b",
    "white-ukf": "#ff9896",
    "filterpy-ukf": "#9467bd",
    "rss-ukf": "#2ca02c",
    "rss-rts": "#17becf",
    # signals that are not filters
    "gravity": "#1f77b4",
    "rpm": "#1f77b4",
    "wob": "#8c564b",
    "wall force": "#d62728",
    "rib0": "#ff7f0e",
    "rib1": "#bcbd22",
    "rib2": "#e377c2",
    "frame rate": "#1f77b4",
    "losses": "#d62728",
    "checksum errors": "#ff7f0e",
    "stale": "#9467bd",
    "quality": "#7f7f7f",
}
DEFAULT_COLOR = "#1f77b4"
AXES = ("x", "y", "z")

#: the three survey angles: key, name, unit (labels of Fig. 5 and of the attitude views)
ANGLES = (("inc", "inclination", "deg"), ("azi", "azimuth", "deg"), ("tf", "toolface", "deg"))


def color(name: str) -> str:
    """The hex colour of a filter or signal (a default blue for names without one)."""
    return COLORS.get(name, DEFAULT_COLOR)


def rgb(name: str, alpha: int | None = None) -> tuple[int, ...]:
    """The colour of ``name`` as 0-255 integers (RGB, or RGBA with ``alpha``), Rerun's format."""
    h = color(name).lstrip("#")
    values = tuple(int(h[i : i + 2], 16) for i in (0, 2, 4))
    return values if alpha is None else (*values, alpha)


def filtered_label(name: str) -> str:
    """The series name of a filter's accelerometer output (Fig. 4)."""
    return f"filtered ({name})"


def accel_label(axis: int) -> str:
    """The y label of one accelerometer axis (Fig. 4)."""
    return f"a{AXES[axis]} [m/s²]"


def angle_label(key: str) -> str:
    """``inclination [deg]`` for ``inc``, and so on (Fig. 5)."""
    name, unit = next((n, u) for k, n, u in ANGLES if k == key)
    return f"{name} [{unit}]"


#: the series name of the noise-free accelerometer (Fig. 4)
GRAVITY_TRUTH_LABEL = "gravity (truth)"
