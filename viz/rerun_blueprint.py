"""The viewer layout, built in code: tabs a user reads without configuring anything.

Tabs: Overview (3D next to inclination and toolface), 3D, Accelerometer (Fig. 4), Attitude
(Fig. 5), Drilling, and HIL for live runs. With several runs (``paper``'s two mountings,
``compare``'s inputs) each tab shows them side by side, one column per run.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from rssbench.viz.rerun_log import ANGLE_PATHS, RunContents
from rssbench.viz.style import AXES, accel_label

DRILLING_TITLES = {
    "rpm": "rotary speed [rpm]",
    "wob_kN": "weight on bit [kN]",
    "rib_extension_mm": "rib extension [mm]",
    "wall_force_kN": "wall contact force [kN]",
}
HIL_TITLES = {
    "frame_rate_hz": "frame rate [Hz]",
    "counters": "losses, checksum errors, stale frames (counts)",
    "totals": "frames and samples (totals)",
    "quality": "quality flag (bits)",
}


def _title(run: RunContents, text: str, several: bool) -> str:
    return f"{run.label}: {text}" if several else text


def _view_3d(run: RunContents, several: bool) -> rrb.Spatial3DView:
    eye = None
    if run.eye is not None:
        position, target = run.eye
        eye = rrb.EyeControls3D(position=position, look_target=target, eye_up=[0.0, 0.0, -1.0])
    return rrb.Spatial3DView(
        origin=f"{run.root}/world", name=_title(run, "BHA in the borehole", several), eye_controls=eye
    )


def _angle_view(run: RunContents, angle: str, several: bool, legend: bool = True) -> rrb.TimeSeriesView:
    zoom = run.zoom.get(angle)
    return rrb.TimeSeriesView(
        origin=f"{run.root}/attitude/{angle}",
        name=_title(run, f"{angle} [deg]", several),
        axis_y=rrb.ScalarAxis(range=zoom) if zoom else None,
        plot_legend=rrb.PlotLegend(corner="RightTop", visible=legend),
    )


def _columns(runs: list[RunContents], make, name: str) -> rrb.Container:
    """A tab named ``name``: ``make(run, several)`` for each run, side by side."""
    several = len(runs) > 1
    return rrb.Horizontal(*[make(run, several) for run in runs], name=name)


def build_blueprint(
    runs: list[RunContents], hil_root: str | None = None, active_tab: str | int = 0
) -> rrb.Blueprint:
    """The tabs for ``runs`` (and the HIL tab for a live run logged under ``hil_root``), showing
    ``active_tab`` (a tab's name or index) first."""
    tabs = []
    with_3d = [r for r in runs if r.has_3d]
    if with_3d:
        tabs.append(
            rrb.Vertical(
                *[
                    rrb.Horizontal(
                        _view_3d(r, len(with_3d) > 1),
                        rrb.Vertical(
                            _angle_view(r, "inclination", len(with_3d) > 1),
                            _angle_view(r, "toolface", len(with_3d) > 1),
                        ),
                        column_shares=[3, 2],
                    )
                    for r in with_3d
                ],
                name="Overview",
            )
        )
        tabs.append(_columns(with_3d, _view_3d, "3D"))
    tabs.append(
        _columns(
            runs,
            lambda r, several: rrb.Vertical(
                *[
                    rrb.TimeSeriesView(
                        origin=f"{r.root}/accel/{ax}",
                        name=_title(r, accel_label(i), several),
                        plot_legend=rrb.PlotLegend(corner="RightTop"),
                    )
                    for i, ax in enumerate(AXES)
                ]
            ),
            "Accelerometer (Fig. 4)",
        )
    )
    tabs.append(
        _columns(
            runs,
            lambda r, several: rrb.Vertical(*[_angle_view(r, a, several) for a in ANGLE_PATHS.values()]),
            "Attitude (Fig. 5)",
        )
    )
    drilling = [r for r in runs if r.drilling]
    if drilling:
        tabs.append(
            _columns(
                drilling,
                lambda r, several: rrb.Grid(
                    *[
                        rrb.TimeSeriesView(
                            origin=f"{r.root}/drilling/{key}", name=_title(r, DRILLING_TITLES[key], several)
                        )
                        for key in r.drilling
                    ],
                    grid_columns=2,
                ),
                "Drilling",
            )
        )
    wells = [(r.label, r.well) for r in runs if r.well]
    if wells:  # the well path in 3D and its dogleg over depth (rerun_well imports rerun_log)
        from rssbench.viz.rerun_well import well_tab

        tabs.append(well_tab(wells))
    if hil_root is not None:
        tabs.append(
            rrb.Grid(
                *[
                    rrb.TimeSeriesView(origin=f"{hil_root}/hil/{key}", name=title)
                    for key, title in HIL_TITLES.items()
                ],
                grid_columns=2,
                name="HIL",
            )
        )
    if isinstance(active_tab, str):  # Rerun matches a name only on views: find the tab's index
        names = [getattr(t, "name", None) for t in tabs]
        active_tab = names.index(active_tab) if active_tab in names else 0
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=active_tab), collapse_panels=True)
