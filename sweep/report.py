"""``rssbench sweep-report DIR``: a summary table (Markdown) and PNG figures of a sweep's results.

``DIR/report.md``: per filter, the runs ok / failed and the median and 95th percentile over runs of
every kept metric; then, for each varied parameter (seeds excepted: they are repeats), the median
of each RMS metric per value; then the failed runs with their errors. ``DIR/error_vs_<key>.png``:
each RMS metric against each varied numeric parameter (rotary speed, inclination, vibration
level, ...), one colour per filter (the colours of :mod:`rssbench.viz.style`): every run as a dot,
the median per value as a line.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from rssbench.errors import InputError
from rssbench.sim.atomic import save_figure, write_text
from rssbench.sweep.execute import damaged_parts, read_results
from rssbench.viz.style import color

LABELS = {
    "drive.rpm": "rotary speed [r/min]",
    "hole.inc_deg": "inclination [deg]",
    "ribs.steering_ratio": "steering ratio",
    "bit.mesh_lateral": "lateral vibration [fraction of WOB]",
    "bit.mesh_axial": "axial vibration [fraction of WOB]",
    "seed": "seed",
}
MAX_TABLE_VALUES = 12


def _label(key: str) -> str:
    return LABELS.get(key, key)


def _fmt(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{x:.3f}"


def sweep_report(out_dir: Path) -> str:
    """Write ``report.md`` and the figures into ``out_dir``; return the Markdown."""
    out_dir = Path(out_dir)
    meta_path = out_dir / "sweep.json"
    if not meta_path.is_file():
        raise InputError(f"{out_dir}: no sweep.json, expected the -o folder of rssbench sweep")
    meta = json.loads(meta_path.read_text())
    for path, why in damaged_parts(out_dir):  # reported and left out (rssbench sweep reruns them)
        print(f"rssbench sweep-report: {path}: damaged ({why}): left out of the report", file=sys.stderr)
    table = read_results(out_dir)
    if table.num_rows == 0:
        raise InputError(f"{out_dir}: no finished runs in {out_dir / 'results'}")
    cols = table.to_pydict()
    filters = [f for f in meta["filters"] if f in set(cols["filter"])]
    metrics = meta["metrics"]
    keys = [k for k in meta["keys"] if k != "seed"]  # seeds are repeats, not a parameter to plot
    filt = np.array(cols["filter"])
    ok = np.array(cols["status"]) == "ok"
    n_runs = len(set(cols["run_id"]))
    md = [
        f"# Sweep {meta['name']}",
        "",
        f"{n_runs} of {meta['runs']} runs finished; varied: {', '.join(meta['keys'])}. Errors in degrees, "
        "statistics over the runs that succeeded.",
        "",
        *([f"Filters given: {meta['described']['label']}.", ""] if "described" in meta else []),
        "| filter | ok | failed | " + " | ".join(f"{m} median | {m} p95" for m in metrics) + " |",
        "|---|---:|---:|" + "---:|---:|" * len(metrics),
    ]
    for name in filters:
        sel = (filt == name) & ok
        cells = []
        for m in metrics:
            v = np.asarray(cols[m], dtype=float)[sel]
            v = v[np.isfinite(v)]
            cells += [_fmt(np.median(v)) if v.size else "—", _fmt(np.percentile(v, 95)) if v.size else "—"]
        md.append(
            f"| {name} | {int(sel.sum())} | {int(((filt == name) & ~ok).sum())} | " + " | ".join(cells) + " |"
        )
    rms = [m for m in metrics if m.endswith("_rms_deg")] or metrics[:1]
    for key in keys:
        values = np.asarray(cols[key], dtype=object)
        distinct = sorted(set(values.tolist()))
        if key in meta.get("random_keys", []) or len(distinct) > MAX_TABLE_VALUES:
            continue
        md += ["", f"## Median RMS error vs {_label(key)}", ""]
        md.append(f"| {key} | " + " | ".join(f"{f} {m}" for f in filters for m in rms) + " |")
        md.append("|---:|" + "---:|" * (len(filters) * len(rms)))
        for v in distinct:
            cells = []
            for name in filters:
                sel = (filt == name) & ok & (values == v)
                for m in rms:
                    x = np.asarray(cols[m], dtype=float)[sel]
                    cells.append(_fmt(np.median(x)) if x.size else "—")
            md.append(
                f"| {v:g} | " + " | ".join(cells) + " |"
                if isinstance(v, float)
                else f"| {v} | " + " | ".join(cells) + " |"
            )
    failed_ids = sorted(
        {
            (i, r, e)
            for i, r, e, s in zip(
                cols["run_index"], cols["run_id"], cols["error"], cols["status"], strict=True
            )
            if s != "ok"
        }
    )
    if failed_ids:
        md += ["", "## Failed runs", "", "| run | id | error |", "|---:|---|---|"]
        md += [f"| {i} | {r} | {e.replace('|', '/')} |" for i, r, e in failed_ids]
    for key in keys:
        lines = key not in meta.get("random_keys", [])
        _figure(cols, key, filters, rms, ok, lines, out_dir / f"error_vs_{key.replace('.', '_')}.png")
    text = "\n".join(md) + "\n"
    write_text(out_dir / "report.md", text)
    return text


def _figure(
    cols: dict, key: str, filters: list[str], metrics: list[str], ok: np.ndarray, lines: bool, path: Path
) -> None:
    """Each metric against ``key``: dots per run, with ``lines`` the median per distinct value."""
    try:
        x_all = np.asarray(cols[key], dtype=float)
    except (TypeError, ValueError):
        return  # not a numeric parameter
    filt = np.array(cols["filter"])
    fig, axes = plt.subplots(
        len(metrics), 1, figsize=(7, 2.4 * len(metrics) + 0.6), sharex=True, squeeze=False
    )
    for ax, m in zip(axes[:, 0], metrics, strict=True):
        y_all = np.asarray(cols[m], dtype=float)
        for name in filters:
            sel = (filt == name) & ok & np.isfinite(y_all)
            x, y = x_all[sel], y_all[sel]
            xs = np.unique(x)
            line = lines and xs.size <= MAX_TABLE_VALUES * 4
            ax.plot(x, y, "o", ms=3, alpha=0.5, color=color(name), label=None if line else name)
            if line:
                ax.plot(xs, [np.median(y[x == v]) for v in xs], "-", color=color(name), label=name)
        ax.set_ylabel(m.replace("_deg", " [deg]"))
        ax.set_yscale("symlog", linthresh=0.1)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel(_label(key))
    fig.suptitle(f"error vs {_label(key)}")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
