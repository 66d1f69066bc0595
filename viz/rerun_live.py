"""The live view of a HIL run: the filter's loop hands frames over, a thread of its own logs them.

``LiveView.push(frame, estimate, status)`` is what the HIL loop calls after each filter step. It
never blocks and almost never allocates: it counts the frame and returns, except when the next
logging slot is due (``rate_hz``, wall clock, 25 Hz by default), when it copies that frame's
numbers into a bounded queue (dropping them if the queue is full). A daemon thread drains the
queue and logs the snapshots in batches (``rr.send_columns``, one call per signal every
``flush_s``), so neither the viewer nor Rerun's encoder can slow the filter down.

Entity paths under ``/{root}`` (``live`` by default): ``accel/{x,y,z}/{raw,filtered}``,
``attitude/{inclination,azimuth,toolface}/{raw,estimate}`` (+ ``estimate/sigma``),
``drilling/rpm/measured``, ``hil/frame_rate_hz``, ``hil/counters/{name}`` (every counter of
``status``), ``hil/quality``, and in 3D ``world/tool`` (the collar and ribs of ``model`` posed by
the estimate), ``world/tool_axis/estimate``, ``world/toolface/estimate``, ``world/gravity``.
"""

from __future__ import annotations

import argparse
import dataclasses
import queue
import threading
import time
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np
import rerun as rr

from rssbench.filter.attitude import rotate_to_nav
from rssbench.filter.base import AttitudeEstimate
from rssbench.filter.survey import survey
from rssbench.sim.stream import SensorFrame
from rssbench.viz import rerun_bha
from rssbench.viz.rerun_blueprint import build_blueprint
from rssbench.viz.rerun_cli import Viewer, open_recording
from rssbench.viz.rerun_log import BAND_ALPHA, RunContents, degrees, time_column
from rssbench.viz.style import AXES, filtered_label, rgb

#: counters looked for on a status object that is neither a mapping nor a dataclass
STATUS_FIELDS = ("frames", "losses", "lost", "checksum_errors", "stale", "quality", "dropped", "errors")

#: the snapshot row: t, accel 3, mag 3, rpm, q 4, inc, azi, tf, 3 sigmas, accel_filt 3, quality, wall, count
_N = 1 + 3 + 3 + 1 + 4 + 3 + 3 + 3 + 1 + 1 + 1


def status_counters(status: Any) -> dict[str, float]:
    """The numeric counters of ``status``: a mapping, a dataclass, or an object with attributes."""
    if status is None:
        return {}
    if isinstance(status, Mapping):
        items = status.items()
    elif dataclasses.is_dataclass(status) and not isinstance(status, type):
        items = ((f.name, getattr(status, f.name)) for f in dataclasses.fields(status))
    elif hasattr(status, "__dict__"):
        items = vars(status).items()
    else:
        items = ((k, getattr(status, k)) for k in STATUS_FIELDS if hasattr(status, k))
    return {
        str(k): float(v)
        for k, v in items
        if isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)
    }


class LiveView:
    """Log a live filter run to Rerun without ever blocking the loop that feeds it.

    Parameters
    ----------
    viewer : the recording (:func:`rssbench.viz.rerun_cli.open_recording`); see :meth:`from_args`.
    rate_hz : at most this many frames per wall-clock second are logged (the rest are counted).
    flush_s : the logging thread sends what it has every ``flush_s`` seconds.
    queue_size : snapshots waiting for the thread; beyond it they are dropped (``dropped``).
    model : a MuJoCo model whose collar and ribs are drawn posed by the estimate (optional).
    declination_rad : for the raw survey's azimuth (None: magnetic).
    root : entity path root.
    """

    def __init__(
        self,
        viewer: Viewer,
        *,
        rate_hz: float = 25.0,
        flush_s: float = 0.4,
        queue_size: int = 512,
        model: mujoco.MjModel | None = None,
        declination_rad: float | None = None,
        root: str = "live",
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz: {rate_hz!r}, expected > 0")
        self.viewer = viewer
        self.rec = viewer.rec
        self.root = f"/{root}"
        self.declination_rad = declination_rad
        self.pushed = 0  #: frames handed to push
        self.queued = 0  #: snapshots queued for logging
        self.dropped = 0  #: snapshots dropped (queue full)
        self.logged = 0  #: snapshots logged
        self._period = 1.0 / rate_hz
        self._flush_s = flush_s
        self._due = 0.0
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._stop = threading.Event()
        self._closed = False
        self._last_rate: tuple[float, int] | None = None
        self._counter_styles: set[str] = set()
        self._log_static(model)
        self._thread = threading.Thread(target=self._run, name="rssbench-live-view", daemon=True)
        self._thread.start()

    @classmethod
    def from_args(cls, args: argparse.Namespace, **kw) -> LiveView | None:
        """A live view for the parsed Rerun flags (:func:`rssbench.viz.rerun_cli.add_rerun_args`),
        or None when no flag asks for one."""
        viewer = open_recording(args, recording_id=kw.pop("recording_id", None))
        return None if viewer is None else cls(viewer, **kw)

    # -- the caller's side: cheap, never blocks ------------------------------------------------------
    def push(self, frame: SensorFrame, estimate: AttitudeEstimate, status: Any = None) -> None:
        """Hand one filter step over (call after every ``filter.step``); returns at once."""
        self.pushed += 1
        now = time.perf_counter()
        if now < self._due or self._closed:
            return
        self._due = now + self._period
        row = np.empty(_N)
        row[0] = frame.t_s
        row[1:4] = frame.accel_mps2
        row[4:7] = np.nan if frame.mag_nT is None else frame.mag_nT
        row[7] = np.nan if frame.rpm is None else frame.rpm
        row[8:12] = estimate.q_nb
        row[12:18] = (
            estimate.inc_rad,
            estimate.azi_rad,
            estimate.tf_rad,
            estimate.inc_sigma_rad,
            estimate.azi_sigma_rad,
            estimate.tf_sigma_rad,
        )
        row[18:21] = estimate.accel_filt_mps2
        row[21] = estimate.quality
        row[22] = now
        row[23] = self.pushed
        try:
            self._queue.put_nowait((row, status_counters(status)))
            self.queued += 1
        except queue.Full:
            self.dropped += 1

    __call__ = push  #: a LiveView is itself an ``on_estimate(frame, estimate, status)`` callback

    def close(self, timeout_s: float = 10.0) -> None:
        """Log what is queued, stop the thread, flush and disconnect. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join(timeout_s)
        self.viewer.close()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the logging thread -------------------------------------------------------------------------
    def _log_static(self, model: mujoco.MjModel | None) -> None:
        rec, root = self.rec, self.root
        world = f"{root}/world"
        rec.log(world, rr.ViewCoordinates.FRD, static=True)
        contents = RunContents(root=root, label="live", drilling=["rpm"], has_3d=True)
        if model is not None:
            collar = model.body("collar").id
            rerun_bha.log_body_geometry(rec, f"{world}/tool/collar", model, collar)
            for b in range(model.nbody):
                if int(model.body_parentid[b]) == collar and rerun_bha.visible_geoms(model, b):
                    path = f"{world}/tool/{model.body(b).name}"
                    q = rr.Quaternion(xyzw=rerun_bha.xyzw(model.body_quat[b]))
                    rec.log(path, rr.Transform3D(translation=model.body_pos[b], quaternion=q), static=True)
                    rerun_bha.log_body_geometry(rec, path, model, b)
            half = float(model.geom_size[model.geom("collar").id].sum())
        else:
            half = 0.0
        self._bit = np.array([0.0, 0.0, half])
        rerun_bha.log_gravity(rec, world, np.zeros(3), rgb("gravity"))
        for kind, radius in (("tool_axis", 0.006), ("toolface", 0.008)):
            rec.log(
                f"{world}/{kind}/estimate",
                rr.Arrows3D.from_fields(colors=[rgb("rss-ukf")], labels=["estimate"], radii=[radius]),
                static=True,
            )
        for ax in AXES:
            base = f"{root}/accel/{ax}"
            rec.log(
                f"{base}/raw", rr.SeriesLines(names=["raw"], colors=[rgb("raw")], widths=[0.8]), static=True
            )
            rec.log(
                f"{base}/filtered",
                rr.SeriesLines(names=[filtered_label("estimate")], colors=[rgb("rss-ukf")], widths=[1.5]),
                static=True,
            )
        eye = (np.array([1.5, 2.0, -1.5]), np.zeros(3))
        contents.eye = eye
        self.rec.send_blueprint(build_blueprint([contents], hil_root=root))

    def _run(self) -> None:
        batch: list[tuple[np.ndarray, dict[str, float]]] = []
        last = time.perf_counter()
        while True:
            stopping = self._stop.is_set()
            try:
                batch.append(self._queue.get(timeout=self._flush_s))
                while True:
                    batch.append(self._queue.get_nowait())
            except queue.Empty:
                pass
            now = time.perf_counter()
            if batch and (stopping or now - last >= self._flush_s):
                self._send(batch)
                batch = []
                last = now
            if stopping and self._queue.empty() and not batch:
                return

    def _send(self, batch: list[tuple[np.ndarray, dict[str, float]]]) -> None:
        rows = np.stack([r for r, _ in batch])
        counters = [c for _, c in batch]
        rec, root = self.rec, self.root
        times = time_column(rows[:, 0])
        accel, mag, rpm, q = rows[:, 1:4], rows[:, 4:7], rows[:, 7], rows[:, 8:12]
        for i, ax in enumerate(AXES):
            base = f"{root}/accel/{ax}"
            rec.send_columns(f"{base}/raw", indexes=[times], columns=rr.Scalars.columns(scalars=accel[:, i]))
            rec.send_columns(
                f"{base}/filtered", indexes=[times], columns=rr.Scalars.columns(scalars=rows[:, 18 + i])
            )
        raw = survey(accel, None if np.isnan(mag).all() else mag, declination_rad=self.declination_rad)
        first = self.logged == 0
        for k, (key, angle) in enumerate((("inc", "inclination"), ("azi", "azimuth"), ("tf", "toolface"))):
            base = f"{root}/attitude/{angle}"
            value = degrees(key, rows[:, 12 + k])
            sigma = np.rad2deg(rows[:, 15 + k])
            raw_value = degrees(key, getattr(raw, f"{key}_rad"))
            if first:
                rec.log(
                    f"{base}/raw",
                    rr.SeriesLines(names=["raw"], colors=[rgb("raw")], widths=[0.6]),
                    static=True,
                )
                rec.log(
                    f"{base}/estimate",
                    rr.SeriesLines(names=["estimate"], colors=[rgb("rss-ukf")], widths=[1.5]),
                    static=True,
                )
                rec.log(
                    f"{base}/estimate/sigma",
                    rr.SeriesLines(
                        names=["-1 sigma", "+1 sigma"],
                        colors=[rgb("rss-ukf", BAND_ALPHA)] * 2,
                        widths=[0.6, 0.6],
                    ),
                    static=True,
                )
            rec.send_columns(f"{base}/raw", indexes=[times], columns=rr.Scalars.columns(scalars=raw_value))
            rec.send_columns(f"{base}/estimate", indexes=[times], columns=rr.Scalars.columns(scalars=value))
            rec.send_columns(
                f"{base}/estimate/sigma",
                indexes=[times],
                columns=rr.Scalars.columns(scalars=np.column_stack([value - sigma, value + sigma])),
            )
        if np.isfinite(rpm).any():
            if first:
                series_style = rr.SeriesLines(names=["rpm (measured)"], colors=[rgb("rpm")])
                rec.log(f"{root}/drilling/rpm/measured", series_style, static=True)
            rec.send_columns(
                f"{root}/drilling/rpm/measured", indexes=[times], columns=rr.Scalars.columns(scalars=rpm)
            )
        self._send_hil(rows, counters, times, first)
        # 3D: the tool posed by the estimate, its axis and toolface marker.
        unit = np.where(np.linalg.norm(q, axis=1, keepdims=True) > 0, q, [1.0, 0.0, 0.0, 0.0])
        origin = rotate_to_nav(unit, self._bit)
        world = f"{root}/world"
        rec.send_columns(
            f"{world}/tool",
            indexes=[times],
            columns=rr.Transform3D.columns(
                translation=np.zeros_like(origin), quaternion=rerun_bha.xyzw(unit)
            ),
        )
        for kind, vec in (
            ("tool_axis", [0.0, 0.0, rerun_bha.AXIS_ARROW_M]),
            ("toolface", [rerun_bha.TOOLFACE_ARROW_M, 0.0, 0.0]),
        ):
            rec.send_columns(
                f"{world}/{kind}/estimate",
                indexes=[times],
                columns=rr.Arrows3D.columns(vectors=rotate_to_nav(unit, np.array(vec)), origins=origin),
            )
        self.logged += rows.shape[0]

    def _send_hil(self, rows: np.ndarray, counters: list[dict[str, float]], times, first: bool) -> None:
        rec, base = self.rec, f"{self.root}/hil"
        wall, count = rows[:, 22], rows[:, 23]
        # Frames per wall-clock second between consecutive snapshots (the first one has none).
        prev = self._last_rate
        t_all = wall if prev is None else np.concatenate([[prev[0]], wall])
        n_all = count if prev is None else np.concatenate([[prev[1]], count])
        rate = np.diff(n_all) / np.maximum(np.diff(t_all), 1e-9)
        if prev is None:
            rate = np.concatenate([[np.nan], rate])
        self._last_rate = (float(wall[-1]), int(count[-1]))
        if first:
            rec.log(
                f"{base}/frame_rate_hz",
                rr.SeriesLines(names=["frame rate [Hz]"], colors=[rgb("frame rate")]),
                static=True,
            )
            rec.log(
                f"{base}/quality",
                rr.SeriesLines(names=["quality flag"], colors=[rgb("quality")]),
                static=True,
            )
        rec.send_columns(f"{base}/frame_rate_hz", indexes=[times], columns=rr.Scalars.columns(scalars=rate))
        rec.send_columns(f"{base}/quality", indexes=[times], columns=rr.Scalars.columns(scalars=rows[:, 21]))
        names = list(dict.fromkeys(k for c in counters for k in c))
        for name in names:
            values = np.array([c.get(name, np.nan) for c in counters])
            path = f"{base}/counters/{name}"
            if name not in self._counter_styles:
                label = name.replace("_", " ")
                rec.log(path, rr.SeriesLines(names=[label], colors=[rgb(label)]), static=True)
                self._counter_styles.add(name)
            rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=values))
