"""Matplotlib figures of the reports: the paper's Fig. 4 and Fig. 5, from our own runs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from rssbench.filter.base import AttitudeStream
from rssbench.sim.stream import SensorStream
from rssbench.viz.style import GRAVITY_TRUTH_LABEL, accel_label, angle_label, color, filtered_label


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
            label=filtered_label(filtered.meta["filter"]),
        )
        if g_true is not None:
            ax.plot(
                t[keep], g_true[keep, i], color=color("truth"), lw=0.8, ls="--", label=GRAVITY_TRUTH_LABEL
            )
        ax.set_ylabel(accel_label(i))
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
    labels = tuple(angle_label(k) for k in ("inc", "azi", "tf"))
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


def error_distributions(
    stream: SensorStream,
    results: dict[str, AttitudeStream],
    path: Path,
    title: str,
    settle_s: float,
    declination_rad: float | None = None,
) -> Path:
    """Box plots of |error| per filter for inclination, azimuth and toolface (after ``settle_s``)."""
    from rssbench.filter.attitude import wrap_pi

    tr = stream.truth
    keep = stream.t_s >= stream.t_s[0] + settle_s
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), sharey=False)
    names = list(results)
    for ax, key, label in zip(
        axes, ("inc", "azi", "tf"), ("inclination", "azimuth", "toolface"), strict=True
    ):
        data = []
        for name in names:
            att = results[name]
            est = {"inc": att.inc_rad, "azi": att.azi_rad, "tf": att.tf_rad}[key]
            true = {"inc": tr.inc_rad, "azi": tr.azi_rad, "tf": tr.tf_rad}[key]
            if key == "azi" and att.meta.get("north") == "magnetic" and declination_rad is not None:
                true = true - declination_rad
            e = np.abs(np.rad2deg(wrap_pi(est[keep] - true[keep])))
            data.append(e[np.isfinite(e)])
        box = ax.boxplot(data, showfliers=False, patch_artist=True)
        for patch, name in zip(box["boxes"], names, strict=True):
            patch.set_facecolor(color(name))
            patch.set_alpha(0.6)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=35, ha="right", fontsize=8)
        ax.set_yscale("log")
        ax.set_title(f"|{label} error| [deg]")
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
