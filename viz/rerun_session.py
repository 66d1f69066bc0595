"""What the offline commands use: a recording opened from the Rerun flags, runs logged into it.

``demo``, ``paper``, ``sim`` and ``compare`` call :func:`session_from_args`; without a Rerun flag
it returns None and the command runs exactly as before, without touching Rerun.
"""

from __future__ import annotations

import argparse

import mujoco

from rssbench.filter.interface.base import AttitudeStream
from rssbench.sim.stream import SensorStream
from rssbench.viz.rerun_blueprint import build_blueprint
from rssbench.viz.rerun_cli import APP_ID, Viewer, open_recording
from rssbench.viz.rerun_log import RunContents, log_run


class RerunSession:
    """A recording and the runs logged into it; the blueprint follows every run logged."""

    def __init__(self, viewer: Viewer, active_tab: str | int = 0) -> None:
        self.viewer = viewer
        self.active_tab = active_tab
        self.runs: list[RunContents] = []

    def log_run(
        self,
        label: str,
        stream: SensorStream,
        results: dict[str, AttitudeStream] | None = None,
        model: mujoco.MjModel | None = None,
    ) -> RunContents:
        """Log a stream and the filters' outputs on it (see :func:`rssbench.viz.rerun_log.log_run`)."""
        contents = log_run(self.viewer.rec, label, stream, results or {}, model)
        self.runs.append(contents)
        self.viewer.rec.send_blueprint(build_blueprint(self.runs, active_tab=self.active_tab))
        return contents

    def close(self, wait: bool | None = None) -> None:
        """Flush and disconnect (with ``--serve``: serve until Ctrl-C first, unless ``wait=False``)."""
        self.viewer.close(wait=wait)

    def __enter__(self) -> RerunSession:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(wait=False if exc_type is not None else None)  # a failed command does not linger


def session_from_args(args: argparse.Namespace, command: str) -> RerunSession | None:
    """A session for the parsed flags of ``rssbench COMMAND``, or None when no Rerun flag is given."""
    viewer = open_recording(args, application_id=f"{APP_ID}-{command}")
    return None if viewer is None else RerunSession(viewer)
