"""Every figure the project draws, checked for what misleads a reader (issue 14).

Each command that draws (``rssbench paper``, ``rssbench demo``, ``rssbench compare``, the sweep
report) runs on a few seconds of data; every figure it saves is kept (``Figure.savefig`` is
wrapped) and checked with matplotlib's own objects, for each axes:

- an angle axis (a ``[deg]`` label) stays inside [-360, 360]: no unwrapped angle, no runaway band;
- every labelled series has finite data, and at least half of its settled samples (the last two
  thirds of the run, as the figures settle) lie inside the axis limits, or the axes names it in
  its off-scale line (``paper-ukf off scale: RMS 9.2 deg``);
- no line crosses the wrap of an azimuth or toolface axis (a jump of more than 180 deg);
- every legend lies inside the figure.

``test_checks_fail_on_the_old_figures`` shows that these checks catch what the figures used to do.
"""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.scenario import load_scenario, with_overrides

ANGLE_LIMIT_DEG = 360.0
ON_SCALE = 0.5
DECLARED = re.compile(r"^(.*?) (?:off scale|clipped)(?::|$)")
SAME_AS = re.compile(r" \(= [^)]*\)$")
WRAPPED = ("azimuth", "toolface")


def declared_off_scale(ax) -> set[str]:
    """The series the axes says are off its scale (its left title: ``NAME off scale: ...``)."""
    names = set()
    for part in ax.get_title(loc="left").split("·"):
        hit = DECLARED.match(part.strip())
        if hit:
            names.add(hit.group(1))
    return names


def problems(fig: Figure) -> list[str]:
    """What misleads in ``fig``: one line per problem, empty when none."""
    found = []
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    for legend in legends:
        ext = legend.get_window_extent(renderer)
        if ext.x0 < box.x0 - 1 or ext.y0 < box.y0 - 1 or ext.x1 > box.x1 + 1 or ext.y1 > box.y1 + 1:
            found.append(f"legend {ext.bounds} outside the figure {box.bounds}")
    for ax in fig.axes:
        name = ax.get_ylabel() or ax.get_title()
        lo, hi = ax.get_ylim()
        if "deg" in name and (lo < -ANGLE_LIMIT_DEG or hi > ANGLE_LIMIT_DEG):
            found.append(f"{name}: axis {lo:g} .. {hi:g} beyond +-{ANGLE_LIMIT_DEG:g} deg")
        declared = declared_off_scale(ax)
        over_time = ax.get_xlabel() == "time [s]" or any(
            other.get_xlabel() == "time [s]" and other.get_shared_x_axes().joined(ax, other)
            for other in fig.axes
        )
        for line in ax.get_lines():
            label = line.get_label()
            x = np.asarray(line.get_xdata(), dtype=float)
            y = np.asarray(line.get_ydata(), dtype=float)
            finite = np.isfinite(x) & np.isfinite(y)
            if label.startswith("_"):  # box-plot parts and the like: only finite and in range
                if finite.any() and not ((y[finite] >= lo) & (y[finite] <= hi)).any():
                    found.append(f"{name}: an unlabelled line entirely outside {lo:g} .. {hi:g}")
                continue
            if not finite.any():
                found.append(f"{name}: {label!r} has no finite data")
                continue
            if over_time:  # the settled part, as the figures count it
                x0, x1 = np.nanmin(x), np.nanmax(x)
                finite &= x >= x0 + (x1 - x0) / 3.0
            v = y[finite]
            inside = float(np.mean((v >= lo) & (v <= hi))) if v.size else 0.0
            series = SAME_AS.sub("", label)
            if inside < ON_SCALE and series not in declared:
                found.append(
                    f"{name}: {label!r} has {inside:.0%} of its samples inside {lo:g} .. {hi:g} "
                    f"and is not declared off scale ({sorted(declared)})"
                )
            if any(w in name for w in WRAPPED) and np.nanmax(np.abs(np.diff(y)), initial=0.0) > 180.0:
                found.append(f"{name}: {label!r} is drawn across the wrap (a jump over 180 deg)")
    return found


def assert_readable(figures: list[Figure], expected: int) -> None:
    assert len(figures) == expected, [f.get_suptitle() for f in figures]
    report = [f"{fig.get_suptitle()}: {p}" for fig in figures for p in problems(fig)]
    assert not report, "\n".join(report)


def labels(fig: Figure) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


# -- the commands' figures ------------------------------------------------------------------------------


def test_paper_figures(saved, tmp_path: Path) -> None:
    from rssbench.paper import run_paper

    run_paper(tmp_path, duration_s=12.0, settle_s=4.0)
    assert_readable(saved, 4)
    strapdown = next(f for f in saved if "strapdown" in f.get_suptitle() and "Fig. 5" in f.get_suptitle())
    inc, azi, tf = strapdown.axes
    # the paper's filter converges toward vertical on a spinning sensor: it must be seen there
    (ukf,) = [line for line in inc.get_lines() if line.get_label() == "paper-ukf"]
    lo, hi = inc.get_ylim()
    assert lo <= np.nanmedian(ukf.get_ydata()[len(ukf.get_ydata()) // 3 :]) <= hi
    assert azi.get_ylim()[1] - azi.get_ylim()[0] <= 360.0 and tf.get_ylim()[1] <= 180.0


def test_demo_figures_and_identical_filters(saved, tmp_path: Path) -> None:
    from rssbench.simulate import run_demo

    s = with_overrides(load_scenario("paper"), duration_s=6.0)
    run_demo(s, tmp_path, quiet=True)
    assert_readable(saved, 2)
    fig5 = next(f for f in saved if "attitude" in f.get_suptitle())
    assert "filterpy-ukf (= paper-ukf)" in labels(fig5)
    for ax in fig5.axes:  # the copy is dashed and drawn on top of the one it equals
        lines = {line.get_label(): line for line in ax.get_lines()}
        top, under = lines["filterpy-ukf (= paper-ukf)"], lines["paper-ukf"]
        assert top.get_linestyle() not in ("-", "solid") and under.get_linestyle() == "-"
        assert top.get_zorder() > under.get_zorder()


def test_compare_figures_on_a_spinning_tool(saved, tmp_path: Path) -> None:
    from rssbench.compare import compare, prepare_compare

    plan = prepare_compare(
        ["rotating-150rpm-steering"], ["raw", "paper-ukf", "rss-ukf"], tmp_path, duration_s=4.0, seed=1
    )
    compare(plan)
    assert_readable(saved, 3)


def test_sweep_report_figure(saved, tmp_path: Path) -> None:
    from rssbench.sweep.report import _figure

    rng = np.random.default_rng(0)
    rpm = np.repeat([60.0, 100.0, 150.0], 4)
    cols = {"drive.rpm": [], "filter": [], "inc_rms_deg": [], "tf_rms_deg": []}
    for name, scale in (("paper-ukf", 1.0), ("rss-ukf", 0.05)):
        cols["drive.rpm"] += list(rpm)
        cols["filter"] += [name] * rpm.size
        cols["inc_rms_deg"] += list(scale * rpm / 60.0 * rng.uniform(0.8, 1.2, rpm.size))
        cols["tf_rms_deg"] += list(scale * 100.0 * rng.uniform(0.8, 1.2, rpm.size))
    ok = np.ones(len(cols["filter"]), dtype=bool)
    _figure(
        cols,
        "drive.rpm",
        ["paper-ukf", "rss-ukf"],
        ["inc_rms_deg", "tf_rms_deg"],
        ok,
        True,
        tmp_path / "e.png",
    )
    assert_readable(saved, 1)


# -- wrapped angles, whatever the input ------------------------------------------------------------------


def _strapdown(duration_s: float = 8.0):
    stream = simulate(PaperExperiment(mounting="strapdown", duration_s=duration_s, seed=0))
    cfg = FilterConfig.from_stream(stream)
    return stream, {n: make_filter(n, cfg).run(stream) for n in ("raw", "paper-ukf")}


def test_fig5_wraps_unwrapped_angles(saved, tmp_path: Path) -> None:
    """Estimates handed over unwrapped (tens of turns) are drawn wrapped, with no line across the wrap."""
    from dataclasses import replace

    from rssbench.viz.figures import fig5_attitude

    stream, results = _strapdown()
    unwrapped = {
        n: replace(a, azi_rad=np.unwrap(a.azi_rad) + 4 * np.pi, tf_rad=np.unwrap(a.tf_rad) - 6 * np.pi)
        for n, a in results.items()
    }
    assert np.ptp(np.rad2deg(unwrapped["raw"].tf_rad)) > 1000.0
    huge = {n: replace(a, tf_sigma_rad=np.full_like(a.tf_sigma_rad, 800.0)) for n, a in unwrapped.items()}
    fig5_attitude(stream, huge, tmp_path / "f5.png", "unwrapped input")
    assert_readable(saved, 1)


# -- the checks catch the old figures ---------------------------------------------------------------


def test_checks_fail_on_the_old_figures(saved, tmp_path: Path) -> None:
    """The old Fig. 5 as it was drawn (angles as given, sigma bands uncapped, a zoom on the truth
    that clipped a filter) and a legend beyond the figure's edge: the checks find each defect."""
    stream, results = _strapdown()
    t = stream.t_s - stream.t_s[0]
    fig, axes = plt.subplots(3, 1, sharex=True)
    tr = stream.truth
    for ax, key in zip(axes, ("inc", "azi", "tf"), strict=True):
        for name, att in results.items():
            deg = np.rad2deg(np.unwrap(getattr(att, f"{key}_rad")) if key != "inc" else att.inc_rad)
            ax.plot(t, deg, label=name)
            s = np.rad2deg(getattr(att, f"{key}_sigma_rad")) * (60.0 if key == "tf" else 1.0)
            if np.isfinite(s).any():
                ax.fill_between(t, deg - s, deg + s, alpha=0.2)
        ax.plot(t, np.rad2deg(getattr(tr, f"{key}_rad")), label="truth")
        ax.set_ylabel(f"{dict(inc='inclination', azi='azimuth', tf='toolface')[key]} [deg]")
    axes[0].set_ylim(9.6 - 4.0, 9.6 + 4.0)  # the zoom on the truth: paper-ukf converges toward 0
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(loc="center left", bbox_to_anchor=(1.02, 0.5))  # clipped at the figure's edge
    fig.savefig(tmp_path / "old.png")
    found = "\n".join(problems(fig))
    assert "toolface [deg]: axis" in found  # an unwrapped toolface / runaway band
    assert "'paper-ukf' has" in found and "not declared off scale" in found
    assert "is drawn across the wrap" in found or "azimuth [deg]: axis" in found
    assert "legend" in found and "outside the figure" in found


# -- the picture of the BHA --------------------------------------------------------------------------------


def test_bha_picture_shows_collar_bit_and_rib(tmp_path: Path) -> None:
    from PIL import Image

    from rssbench.sim.mujoco_sim import BhaSimulator
    from rssbench.viz.render import render_bha

    sim = BhaSimulator(with_overrides(load_scenario("paper"), duration_s=3.0))
    sim.simulate()
    qpos, rgba = sim.data.qpos.copy(), sim.model.geom_rgba.copy()
    path = render_bha(sim, tmp_path / "bha.png", width=480, height=270)
    if path is None:
        pytest.skip("no offscreen OpenGL (EGL or OSMesa) on this machine")
    np.testing.assert_array_equal(sim.data.qpos, qpos)  # the simulator's state is left alone
    np.testing.assert_array_equal(sim.model.geom_rgba, rgba)
    img = np.asarray(Image.open(path).convert("RGB")).astype(float)
    assert img.mean() > 110.0  # not the nearly black picture of old
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    rib = (r > 180) & (g > 90) & (g < 170) & (b < 80)  # the ribs' orange
    steel = (np.abs(r - b) < 25) & (r > 110) & (r < 200)  # the collar's grey, lit
    wall = (r > 120) & (r - b > 40) & (g > 90) & ~rib  # the rock colour of the far wall
    assert rib.mean() > 0.005 and steel.mean() > 0.1 and wall.mean() > 0.01, (
        rib.mean(),
        steel.mean(),
        wall.mean(),
    )
