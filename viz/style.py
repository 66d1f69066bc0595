"""Colours and names shared by every figure (and, later, the Rerun views)."""

COLORS = {
    "truth": "#000000",
    "raw": "#9e9e9e",
    "paper-ukf": "#d62728",
    "paper-ukf (no noise model)": "#ff9896",
    "lowpass": "#8c564b",
    "white-ukf": "#ff9896",
    "filterpy-ukf": "#9467bd",
    "rss-ukf": "#2ca02c",
}
AXES = ("x", "y", "z")


def color(name: str) -> str:
    return COLORS.get(name, "#1f77b4")
