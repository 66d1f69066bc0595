"""Matplotlib figures of the reports: the paper's Fig. 4 and Fig. 5, from our own runs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from rssbench.filter.base import AttitudeStream
from rssbench.sim.stream import SensorStream
from rssbench.viz.style import AXES, color


def _finish(fig: plt.Figure, axes, title: str, path: Path) -> Path:
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig4_accelerometer(
    stream: SensorStream, filtered: AttitudeStream, path: Path, title: str, window_s: float = 20.0
) -> Path:
    """Fig. 4: raw vs filtered accelerometer per axis (and the noise-free truth)."""
    t = stream.t_s - stream.t_s[0]
    keep = t <= t[-1]
    keep &= t >= max(0.0, t[-1] - window_s)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    err = stream.truth.extra.get("accel_error_mps2") if stream.truth is not None else None
    g_true = stream.accel_mps2 - err if err is not None else None
    for i, ax in enumerate(axes):
        ax.plot(t[keep], stream.accel_mps2[keep, i], color=color("raw"), lw=0.7, label="raw")
        ax.plot(
            t[keep],
            filtered.accel_filt_mps2[keep, i],
            color=color(filtered.meta["filter"]),
            lw=1.4,
            label=f"filtered ({filtered.meta['filter']})",
        )
        if g_true is not None:
            ax.plot(t[keep], g_true[keep, i], color=color("truth"), lw=0.8, ls="--", label="gravity (truth)")
        ax.set_ylabel(f"a{AXES[i]} [m/s²]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    return _finish(fig, axes, title, path)


def fig5_attitude(
    stream: SensorStream,
    results: dict[str, AttitudeStream],
    path: Path,
    title: str,
    declination_deg: float = 0.0,
) -> Path:
    """Fig. 5: inclination, azimuth and toolface before and after filtering, with the truth."""
    t = stream.t_s - stream.t_s[0]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    labels = ("inclination [deg]", "azimuth [deg]", "toolface [deg]")
    for name, att in results.items():
        for ax, values, sig in zip(
            axes,
            (att.inc_rad, att.azi_rad, att.tf_rad),
            (att.inc_sigma_rad, att.azi_sigma_rad, att.tf_sigma_rad),
            strict=True,
        ):
            deg = np.rad2deg(values)
            lw = 0.5 if name == "raw" else 1.3
            ax.plot(t, deg, color=color(name), lw=lw, label=name)
            if np.isfinite(sig).any() and name != "raw":
                s = np.rad2deg(sig)
                ax.fill_between(t, deg - s, deg + s, color=color(name), alpha=0.2, lw=0)
    if stream.truth is not None:
        tr = stream.truth
        for ax, values in zip(axes, (tr.inc_rad, tr.azi_rad, tr.tf_rad), strict=True):
            ax.plot(t, np.rad2deg(values), color=color("truth"), lw=1.0, ls="--", label="truth")
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    # Zoom on the truth: the raw survey scatters over tens of degrees.
    if stream.truth is not None:
        tr = stream.truth
        for ax, values, half in zip(
            axes, (tr.inc_rad, tr.azi_rad, tr.tf_rad), (4.0, 30.0, 30.0), strict=True
        ):
            v = np.rad2deg(values)
            if np.ptp(v) < 2 * half:
                ax.set_ylim(v.min() - half, v.max() + half)
    axes[0].legend(loc="upper right", fontsize=8, ncol=4)
    return _finish(fig, axes, title, path)
