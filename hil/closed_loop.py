"""Steering with the filter in the loop, in one process: the simulated tool, a filter on its
sensor samples, and the attitude controller, block by block.

Each control block (``CONTROL_BLOCK_S``) of the simulator yields its samples; the filter steps
through them; then, before the next block,

- the pads are timed from the filter's toolface (``control.toolface = "filter"``): the latest
  estimate ``(t, toolface, rate)`` is carried forward at the gyro's spin rate
  (``BhaSimulator.toolface_estimate``), so a toolface error of the filter is a steering error;
- the attitude controller (``control.mode`` hold or build, :class:`rssbench.sim.control.AttitudeController`)
  turns the filter's inclination and azimuth and the measured depth into the next steering
  command (target toolface, steering ratio), once per steering cycle.

Until ``control.engage_after_s`` (the filter settling) the tool steers as its ``[ribs]`` table
says, timed from the true toolface. ``hil steer`` closes the same loop over a CAN bus.

Memory stays constant in the run's length: the filter's estimates go into a preallocated buffer
of output rows (the layout of :mod:`rssbench.filter.kernels.rows`, what ``rssbench filter``
writes) and only the latest estimate object is kept, for the controller; :meth:`ClosedLoop.run`,
which returns the filter's whole output, keeps each chunk's rows (about 120 bytes a sample).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from rssbench.errors import InputError
from rssbench.filter.interface.base import AttitudeEstimate, AttitudeFilter, AttitudeStream, FilterConfig
from rssbench.filter.kernels.rows import O_SIZE, estimate_to_row, rows_to_stream
from rssbench.filter.registry import check_filter_name, make_filter
from rssbench.sim.control import AttitudeController
from rssbench.sim.mujoco_sim import CONTROL_BLOCK_S, BhaSimulator, concatenate
from rssbench.sim.ribs import Steer
from rssbench.sim.scenario import Scenario
from rssbench.sim.stream import SensorStream


@dataclass
class ClosedLoopRun:
    """A closed-loop run: the stream, the filter's output, and the commands (one per block)."""

    stream: SensorStream
    attitude: AttitudeStream
    commands: list[tuple[float, Steer]] = field(default_factory=list)
    #: the controller's target inclination and azimuth (a hold's: what it measured on engaging), rad
    target_inc_rad: float = float("nan")
    target_azi_rad: float = float("nan")


def in_the_loop(s: Scenario) -> bool:
    """Whether scenario ``s`` needs the filter in the loop (its toolface or its controller)."""
    return s.control.toolface == "filter" or s.control.mode != "off"


def make_controller(s: Scenario) -> AttitudeController | None:
    c = s.control
    if c.mode == "off":
        return None
    build = c.mode == "build"
    return AttitudeController(
        c.mode,
        s.drilling.dls_max_deg_per_30m,
        s.ribs.steering_cycle_s,
        target_inc_deg=c.target_inc_deg if build else None,
        target_azi_deg=c.target_azi_deg if build else None,
        lookahead_m=c.lookahead_m,
        integral_m=c.integral_m,
        hold_azimuth=c.hold_azimuth,
        rate_deg_per_30m=c.rate_deg_per_30m,
    )


class ClosedLoop:
    """The simulator, a filter and the controller of scenario ``s`` (see the module docstring)."""

    def __init__(self, s: Scenario) -> None:
        if s.control.toolface == "filter" and s.sensor.mounting != "strapdown":
            raise InputError(
                f"{s.name}: control.toolface = 'filter' with sensor.mounting = {s.sensor.mounting!r}: "
                "the pads are timed from the collar's toolface, expected a strapdown sensor"
            )
        check_filter_name(s.control.filter)
        self.scenario = s
        self.controller = make_controller(s)
        self.sim = BhaSimulator(s, rib_command=self._command)
        self._steer = Steer(s.ribs.target_toolface_deg, s.ribs.steering_ratio if s.ribs.enabled else 0.0)
        self.filter: AttitudeFilter | None = None
        #: the in-loop filter's latest estimate (what the pads' timing and the controller use)
        self.latest: AttitudeEstimate | None = None
        #: the in-loop filter's output rows (``rssbench.filter.kernels.rows``), one array a chunk,
        #: where :meth:`chunks` was asked to keep them (``keep_attitude``; :meth:`run` does)
        self.attitude_rows: list[NDArray[np.float64]] = []
        self.commands: list[tuple[float, Steer]] = []

    def _command(self, t: float, toolface: float, rpm: float) -> Steer | None:
        """The simulator's rib callback: the command in force for the coming block."""
        if self.scenario.drive.mode == "sliding":
            return None
        self.commands.append((t, self._steer))
        return self._steer

    def _after_block(self, chunk: SensorStream, last: AttitudeEstimate) -> None:
        c = self.scenario.control
        t = float(chunk.t_s[-1])
        if t < c.engage_after_s:
            return
        if c.toolface == "filter":
            rate = float(chunk.gyro_rps[-1, 2])  # the simulated tool always streams its gyro
            self.sim.toolface_estimate = (t, float(last.tf_rad), rate)
        if self.controller is not None:
            md = float(chunk.truth.extra["true_md_m"][-1])  # the depth the surface measures
            # the next block starts one sample later: the command for that time
            self._steer = self.controller.update(t + self.sim.sample_dt, md, last.inc_rad, last.azi_rad)

    def _filter_block(self, block: SensorStream, rows: NDArray[np.float64] | None) -> AttitudeEstimate:
        """Step the filter through the block's samples (live, one frame at a time, as ``hil
        steer`` does), each estimate into its output row of ``rows`` where given; the last one."""
        if self.filter is None:
            self.filter = make_filter(self.scenario.control.filter, FilterConfig.from_stream(block))
        step = self.filter.step
        for i in range(len(block)):
            e = step(block.frame(i))
            if rows is not None:
                estimate_to_row(e, rows[i])
        return e

    def chunks(
        self,
        duration_s: float | None = None,
        chunk_s: float = 10.0,
        progress: Callable[[float], None] | None = None,
        keep_attitude: bool = False,
    ) -> Iterator[SensorStream]:
        """Run the loop for ``duration_s`` (default: the scenario's), yielding the stream in chunks
        of about ``chunk_s`` (whole control blocks, as :meth:`BhaSimulator.chunks`). With
        ``keep_attitude`` the in-loop filter's estimates are kept as output rows, a chunk's worth
        in ``attitude_rows`` each; else only the last one (``latest``: memory constant in the
        run's length, and no rows written)."""
        per = max(1, round(chunk_s / CONTROL_BLOCK_S))
        parts: list[SensorStream] = []
        rows: list[NDArray[np.float64]] = []  # this chunk's output rows, a block's each
        for block in self.sim.chunks(duration_s, chunk_s=CONTROL_BLOCK_S, progress=progress):
            out = np.empty((len(block), O_SIZE)) if keep_attitude else None
            self.latest = self._filter_block(block, out)
            if out is not None:
                rows.append(out)
            self._after_block(block, self.latest)
            parts.append(block)
            if len(parts) == per:
                yield self._chunk(parts, rows)
                parts, rows = [], []
        if parts:
            yield self._chunk(parts, rows)

    def _chunk(self, parts: list[SensorStream], rows: list[NDArray[np.float64]]) -> SensorStream:
        """The chunk of blocks ``parts`` as one stream; its output ``rows`` kept where there are."""
        if rows:
            self.attitude_rows.append(np.concatenate(rows))
        return concatenate(parts)

    def attitude(self) -> AttitudeStream:
        """The in-loop filter's output kept so far (``keep_attitude``) as one stream."""
        rows = np.concatenate(self.attitude_rows) if self.attitude_rows else np.empty((0, O_SIZE))
        return rows_to_stream(rows, meta={"filter": self.scenario.control.filter})

    def run(
        self, duration_s: float | None = None, progress: Callable[[float], None] | None = None
    ) -> ClosedLoopRun:
        """Run the loop for ``duration_s`` (default: the scenario's): the stream, the in-loop
        filter's output and the commands."""
        stream = concatenate(list(self.chunks(duration_s, progress=progress, keep_attitude=True)))
        att = self.attitude()
        st = self.controller.state if self.controller is not None else None
        targets = (st.target_inc_rad, st.target_azi_rad) if st is not None else (None, None)
        nan = float("nan")
        return ClosedLoopRun(
            stream, att, list(self.commands), *(nan if x is None else float(x) for x in targets)
        )


def simulate_chunks(s: Scenario, chunk_s: float = 10.0) -> tuple[BhaSimulator, Iterator[SensorStream]]:
    """The simulator of scenario ``s`` and its stream in chunks: through the closed loop where
    the scenario puts the filter in it (:func:`in_the_loop`), else the simulator alone."""
    if in_the_loop(s):
        loop = ClosedLoop(s)
        return loop.sim, loop.chunks(chunk_s=chunk_s)
    sim = BhaSimulator(s)
    return sim, sim.chunks(chunk_s=chunk_s)


def simulate(s: Scenario) -> SensorStream:
    """The whole stream of scenario ``s`` (closed loop where it asks for one)."""
    _, chunks = simulate_chunks(s)
    return concatenate(list(chunks))
