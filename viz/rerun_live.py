"""The live view of a HIL run: the loop hands its data over, a thread of its own logs it.

Two feeds, both non-blocking (a bounded queue; what does not fit is dropped and counted, never
waited for), both drained by one daemon thread that logs in batches (``rr.send_columns``, one
call per signal every ``flush_s``), so neither the viewer nor Rerun's encoder can slow the loop:

- :meth:`LiveView.push` ``(frame, estimate, status)`` after each filter step (``hil run``; the
  runner's ``on_estimate`` observer). It only counts the frame, except when the next logging slot
  is due (``rate_hz``, wall clock, 25 Hz by default): then it copies that frame's numbers.
- :meth:`LiveView.push_chunk` ``(chunk, status)`` with each block the simulator sends
  (``hil emulate``; the emulator's ``on_chunk``): the simulated tool with its truth, every sample.

Entity paths under ``/{root}`` (``live`` by default): ``accel/{x,y,z}/{raw,filtered}``,
``attitude/{inclination,azimuth,toolface}/{raw,estimate,truth}`` (+ ``estimate/sigma``, the
edges of its +-1 sigma band, and ``band/estimate``, its fill: :func:`rssbench.viz.rerun_log.log_band`),
``drilling/...``, ``hil/frame_rate_hz``, ``hil/counters/{name}`` (error counters of ``status``),
``hil/totals/{name}`` (its frame and sample totals), ``hil/quality``; in 3D ``world/tool`` (the
collar and ribs posed by the estimate), ``world/bha`` (the simulated BHA posed by its truth),
``world/tool_axis/*``, ``world/toolface/*``, ``world/gravity``.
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

from rssbench.filter.geometry.attitude import rotate_to_nav
from rssbench.filter.geometry.survey import survey
from rssbench.filter.interface.base import AttitudeEstimate, FilterConfig
from rssbench.filter.raw import RawSurvey
from rssbench.sim.mujoco_sim import concatenate
from rssbench.sim.stream import SensorFrame, SensorStream
from rssbench.viz import rerun_bha
from rssbench.viz.rerun_blueprint import build_blueprint
from rssbench.viz.rerun_cli import Viewer, open_recording
from rssbench.viz.rerun_log import (
    BAND_ALPHA,
    BAND_FILL_ALPHA,
    BAND_LINES,
    BAND_WIDTH,
    RunContents,
    band,
    band_name,
    degrees,
    log_accel,
    log_attitude,
    log_drilling,
    time_column,
)
from rssbench.viz.style import AXES, filtered_label, rgb

#: counters looked for on a status object that is neither a mapping nor a dataclass
STATUS_FIELDS = ("frames", "losses", "lost", "checksum_errors", "stale", "quality", "dropped", "errors")
#: a counter whose name has one of these is a running total (throughput), not an error count
TOTAL_WORDS = ("frames", "samples", "heartbeats", "commands")
#: the estimate view's colour (a live run has one filter)
ESTIMATE = "rss-ukf"

#: the snapshot row of one estimate: t, accel 3, mag 3, rpm, q 4, inc, azi, tf, 3 sigmas,
#: accel_filt 3, quality, wall time, frames pushed so far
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


def counter_path(name: str) -> str:
    """``totals/{name}`` for frame and sample totals, ``counters/{name}`` for error counts."""
    return f"totals/{name}" if any(w in name for w in TOTAL_WORDS) else f"counters/{name}"


@dataclasses.dataclass
class _Chunk:
    stream: SensorStream
    counters: dict[str, float]
    wall_s: float
    samples: int  #: samples pushed so far, this chunk included


class LiveView:
    """Log a live run to Rerun without ever blocking the loop that feeds it.

    Parameters
    ----------
    viewer : the recording (:func:`rssbench.viz.rerun_cli.open_recording`); see :meth:`from_args`.
    rate_hz : :meth:`push` logs at most this many frames per wall-clock second (the rest are counted).
    flush_s : the logging thread sends what it has every ``flush_s`` seconds.
    queue_size : items waiting for the thread; beyond it they are dropped (``dropped``).
    model : the MuJoCo model to draw (default: the default scenario's BHA); ``draw_tool=False``
        draws no BHA.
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
        draw_tool: bool = True,
        declination_rad: float | None = None,
        root: str = "live",
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz: {rate_hz!r}, expected > 0")
        self.viewer = viewer
        self.rec = viewer.rec
        self.root = f"/{root}"
        self.world = f"{self.root}/world"
        self.model = (model or rerun_bha.scenario_model()) if draw_tool else None
        self.declination_rad = declination_rad
        self.pushed = 0  #: frames handed to push
        self.queued = 0  #: estimate snapshots queued for logging
        self.dropped = 0  #: items dropped (queue full)
        self.logged = 0  #: estimate snapshots logged
        self.chunks = 0  #: chunks handed to push_chunk
        self.samples = 0  #: samples in those chunks
        self.logged_samples = 0  #: chunk samples logged
        self.errors = 0  #: batches the thread failed to log (``last_error`` says why)
        self.last_error: str | None = None
        self._period = 1.0 / rate_hz
        self._flush_s = flush_s
        self._due = 0.0
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._stop = threading.Event()
        self._flush_now = threading.Event()
        self._closed = False
        self._last_rate: dict[str, tuple[float, float]] = {}
        self._styled: set[str] = set()
        self._spin = 0.0
        self._contents = RunContents(root=self.root, label="live", has_3d=True)
        self._contents.eye = (
            np.array([0.9, 1.1, -0.9]),
            np.zeros(3),
        )  # the bit face, from the side and above
        self.rec.log(self.world, rr.ViewCoordinates.FRD, static=True)  # NED
        self._send_blueprint()
        self._thread = threading.Thread(target=self._run, name="rssbench-live-view", daemon=True)
        self._thread.start()

    @classmethod
    def from_args(cls, args: argparse.Namespace, **kw) -> LiveView | None:
        """A live view for the parsed Rerun flags (:func:`rssbench.viz.rerun_cli.add_rerun_args`),
        or None when no flag asks for one."""
        viewer = open_recording(
            args, application_id="rssbench-hil", recording_id=kw.pop("recording_id", None)
        )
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

    def push_chunk(self, chunk: SensorStream, status: Any = None) -> None:
        """Hand a simulated block over (a stream with truth, e.g. the emulator's ``on_chunk``);
        returns at once. Every sample is logged."""
        if self._closed:
            return
        self.chunks += 1
        self.samples += len(chunk)
        try:
            self._queue.put_nowait(_Chunk(chunk, status_counters(status), time.perf_counter(), self.samples))
        except queue.Full:
            self.dropped += 1

    def flush(self) -> None:
        """Wait until everything pushed so far is logged (for the end of a phase, and for tests;
        never call it from a loop that must not wait)."""
        self._flush_now.set()
        try:
            self._queue.join()
        finally:
            self._flush_now.clear()

    def close(self, timeout_s: float = 10.0, wait: bool | None = None) -> None:
        """Log what is queued, stop the thread, flush and disconnect. With ``--serve`` the web
        viewer stays up until Ctrl-C (``wait=False``: stop it at once). Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join(timeout_s)
        self.viewer.close(wait=wait)

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the logging thread -------------------------------------------------------------------------
    def _run(self) -> None:
        batch: list = []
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
            if batch and (stopping or now - last >= self._flush_s or self._flush_now.is_set()):
                try:
                    self._send(batch)
                except Exception as exc:  # a logging failure must not end the view (nor the run)
                    self.errors += 1
                    self.last_error = f"{type(exc).__name__}: {exc}"
                finally:
                    for _ in batch:
                        self._queue.task_done()
                batch = []
                last = now
            if stopping and self._queue.empty() and not batch:
                return

    def _send(self, batch: list) -> None:
        rows = [b for b in batch if not isinstance(b, _Chunk)]
        chunks = [b for b in batch if isinstance(b, _Chunk)]
        if rows:
            self._send_estimates(rows)
        if chunks:
            self._send_chunks(chunks)

    def _send_blueprint(self) -> None:
        self.rec.send_blueprint(build_blueprint([self._contents], hil_root=self.root))

    def _style(self, path: str, names: list[str], colors: list, widths: list[float] | None = None) -> None:
        """A series' style, logged once (static)."""
        if path not in self._styled:
            lines = rr.SeriesLines(names=names, colors=colors, widths=widths or [1.5] * len(names))
            self.rec.log(path, lines, static=True)
            self._styled.add(path)

    def _scalars(self, path: str, times, values) -> None:
        self.rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=values))

    def _log_tool(self) -> None:
        """The collar and its ribs under ``world/tool`` (static), posed later by the estimate."""
        model, tool = self.model, f"{self.world}/tool"
        collar = model.body("collar").id
        rerun_bha.log_body_geometry(self.rec, f"{tool}/collar", model, collar)
        for b in range(model.nbody):
            if int(model.body_parentid[b]) == collar and rerun_bha.visible_geoms(model, b):
                path = f"{tool}/{model.body(b).name}"
                q = rr.Quaternion(xyzw=rerun_bha.xyzw(model.body_quat[b]))
                self.rec.log(path, rr.Transform3D(translation=model.body_pos[b], quaternion=q), static=True)
                rerun_bha.log_body_geometry(self.rec, path, model, b)

    def _send_estimates(self, batch: list[tuple[np.ndarray, dict[str, float]]]) -> None:
        rec, root, world = self.rec, self.root, self.world
        first = self.logged == 0
        rows = np.stack([r for r, _ in batch])
        times = time_column(rows[:, 0])
        accel, mag, rpm, q = rows[:, 1:4], rows[:, 4:7], rows[:, 7], rows[:, 8:12]
        for i, ax in enumerate(AXES):
            base = f"{root}/accel/{ax}"
            self._style(f"{base}/raw", ["raw"], [rgb("raw")], [0.8])
            self._style(f"{base}/filtered", [filtered_label("estimate")], [rgb(ESTIMATE)])
            self._scalars(f"{base}/raw", times, accel[:, i])
            self._scalars(f"{base}/filtered", times, rows[:, 18 + i])
        raw = survey(accel, None if np.isnan(mag).all() else mag, declination_rad=self.declination_rad)
        for k, (key, angle) in enumerate((("inc", "inclination"), ("azi", "azimuth"), ("tf", "toolface"))):
            base = f"{root}/attitude/{angle}"
            value = degrees(key, rows[:, 12 + k])
            sigma = np.rad2deg(rows[:, 15 + k])
            self._style(f"{base}/raw", ["raw"], [rgb("raw")], [0.6])
            self._style(f"{base}/estimate", ["estimate"], [rgb(ESTIMATE)])
            label = band_name("estimate")
            self._style(f"{base}/estimate/sigma", [label] * 2, [rgb(ESTIMATE, BAND_ALPHA)] * 2, [0.6] * 2)
            fill_style = [rgb(ESTIMATE, BAND_FILL_ALPHA)] * BAND_LINES
            self._style(f"{base}/band/estimate", [label] * BAND_LINES, fill_style, [BAND_WIDTH] * BAND_LINES)
            edges, fill = band(value, sigma)
            self._scalars(f"{base}/raw", times, degrees(key, getattr(raw, f"{key}_rad")))
            self._scalars(f"{base}/estimate", times, value)
            self._scalars(f"{base}/estimate/sigma", times, edges)
            self._scalars(f"{base}/band/estimate", times, fill)
        if np.isfinite(rpm).any():
            self._style(f"{root}/drilling/rpm/measured", ["rpm (measured)"], [rgb("rpm")])
            self._scalars(f"{root}/drilling/rpm/measured", times, rpm)
            if "rpm" not in self._contents.drilling:
                self._contents.drilling.append("rpm")
                self._send_blueprint()
        self._send_hil("frames", times, rows[:, 22], rows[:, 23], [c for _, c in batch], rows[:, 21])
        # 3D: the tool posed by the estimate, its axis and toolface marker; gravity.
        unit = np.where(np.linalg.norm(q, axis=1, keepdims=True) > 0, q, [1.0, 0.0, 0.0, 0.0])
        bit = np.zeros(3)
        if self.model is not None:
            if first:
                self._log_tool()
            bit = np.array([0.0, 0.0, float(self.model.geom_size[self.model.geom("collar").id].sum())])
            # The tool pivots about its bit face at the origin, where the arrows start.
            rec.send_columns(
                f"{world}/tool",
                indexes=[times],
                columns=rr.Transform3D.columns(
                    translation=-rotate_to_nav(unit, bit), quaternion=rerun_bha.xyzw(unit)
                ),
            )
        if first:
            rerun_bha.log_gravity(rec, world, np.zeros(3), rgb("gravity"))
        origins = np.zeros((len(unit), 3))
        rerun_bha.log_axes(rec, world, "estimate", "estimate", unit, origins, times, rgb(ESTIMATE))
        self.logged += rows.shape[0]

    def _send_chunks(self, chunks: list[_Chunk]) -> None:
        rec, root, world = self.rec, self.root, self.world
        first = self.logged_samples == 0
        stream = concatenate([c.stream for c in chunks])
        times = time_column(stream.t_s)
        raw = RawSurvey(FilterConfig.from_stream(stream, declination_rad=self.declination_rad)).run(stream)
        log_accel(rec, root, stream, {}, times)
        self._contents.zoom = log_attitude(rec, root, stream, {"raw": raw}, times)
        drilling = log_drilling(rec, root, stream, times)
        if first or drilling != self._contents.drilling:
            self._contents.drilling = drilling
            self._send_blueprint()
        if self.model is not None:
            if first:
                rerun_bha.log_bha_static(rec, f"{world}/bha", self.model)
            qpos = rerun_bha.stream_qpos(self.model, stream, self._spin)
            adr = int(self.model.jnt_qposadr[self.model.joint("spin").id])
            rpm = stream.truth.extra.get("true_rpm", stream.rpm) if stream.truth is not None else stream.rpm
            w_last = 0.0 if rpm is None else float(np.nan_to_num(rpm[-1])) * 2 * np.pi / 60.0
            self._spin = float(qpos[-1, adr]) + w_last * stream.dt_s  # where the next chunk starts
            origins = rerun_bha.log_bha_motion(rec, f"{world}/bha", self.model, stream, times, qpos)
        else:
            origins = np.zeros((len(stream), 3))
        if stream.truth is not None:
            rerun_bha.log_axes(rec, world, "truth", "truth", stream.truth.q_nb, origins, times, rgb("truth"))
        rerun_bha.log_axes(rec, world, "raw", "raw", raw.q_nb, origins, times, rgb("raw"))
        if first:
            rerun_bha.log_gravity(rec, world, origins[0], rgb("gravity"))
        ends = time_column([float(c.stream.t_s[-1]) for c in chunks])
        self._send_hil(
            "samples",
            ends,
            np.array([c.wall_s for c in chunks]),
            np.array([c.samples for c in chunks], dtype=np.float64),
            [c.counters for c in chunks],
            None,
        )
        self.logged_samples += len(stream)

    def _send_hil(self, kind: str, times, wall, count, counters: list[dict[str, float]], quality) -> None:
        """Frame rate (``kind`` per wall-clock second), the quality flag and every counter."""
        base = f"{self.root}/hil"
        prev = self._last_rate.get(kind)
        t_all = wall if prev is None else np.concatenate([[prev[0]], wall])
        n_all = count if prev is None else np.concatenate([[prev[1]], count])
        rate = np.diff(n_all) / np.maximum(np.diff(t_all), 1e-9)
        if prev is None:
            rate = np.concatenate([[np.nan], rate])
        self._last_rate[kind] = (float(wall[-1]), float(count[-1]))
        self._style(f"{base}/frame_rate_hz", [f"{kind} per second"], [rgb("frame rate")])
        self._scalars(f"{base}/frame_rate_hz", times, rate)
        if quality is not None:
            self._style(f"{base}/quality", ["quality flag"], [rgb("quality")])
            self._scalars(f"{base}/quality", times, quality)
        for name in dict.fromkeys(k for c in counters for k in c):
            path = f"{base}/{counter_path(name)}"
            label = name.replace("_", " ")
            self._style(path, [label], [rgb(label)])
            self._scalars(path, times, np.array([c.get(name, np.nan) for c in counters]))
