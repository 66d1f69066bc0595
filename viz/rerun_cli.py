"""Rerun's standard command-line flags and the recording they ask for, with every port on 127.0.0.1.

:func:`add_rerun_args` adds ``rr.script_add_args``'s flags (``--save FILE.rrd``, ``--serve``,
``--connect [--url URL]``, ``--stdout``, ``--headless``) and ``--spawn`` to a parser;
:func:`open_recording` turns the parsed flags into a :class:`Viewer` (a recording stream and
what it started). The flags are declared here with the same names, destinations and help as
``rr.script_add_args`` (a test pins them to it), so that building the command line does not
import Rerun (0.4 s); Rerun is imported only when a flag asks for it. Unlike ``rr.script_setup``:

- no flag means no Rerun at all (the commands stay rerun-free by default), so ``--headless`` is
  the default and ``--spawn`` asks for the native viewer;
- ``--serve`` and ``--spawn`` start the viewer binary with ``--bind 127.0.0.1`` (Rerun 0.41's
  ``serve_grpc`` / ``serve_web_viewer`` and its spawned viewer listen on 0.0.0.0);
- several sinks combine: ``--save out.rrd --spawn`` writes the file and shows it.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from rssbench.errors import InputError

if TYPE_CHECKING:
    import rerun as rr

HOST = "127.0.0.1"
DEFAULT_GRPC_PORT = 9876  #: Rerun's own default ports
DEFAULT_WEB_PORT = 9090
APP_ID = "rssbench"

#: the flags that switch Rerun on (``--headless`` alone does not)
SINK_FLAGS = ("save", "spawn", "serve", "connect", "stdout")


def add_rerun_args(parser: argparse.ArgumentParser) -> None:
    """Add Rerun's standard flags (those of ``rr.script_add_args``) and ``--spawn`` to ``parser``."""
    group = parser.add_argument_group("Rerun viewer (none given: no viewer, no recording)")
    group.add_argument("--headless", action="store_true", help="Don't show GUI (the default here)")
    group.add_argument("--connect", dest="connect", action="store_true", help="Connect to an external viewer")
    group.add_argument(
        "--serve",
        dest="serve",
        action="store_true",
        help="Host a GRPC & web server on 127.0.0.1 and print the web viewer's address.",
    )
    group.add_argument("--url", type=str, default=None, help="Connect to this Rerun URL")
    group.add_argument("--save", type=str, default=None, help="Save data to a .rrd file at this path")
    group.add_argument(
        "--stdout",
        dest="stdout",
        action="store_true",
        help="Log data to standard output, to be piped into a Rerun Viewer",
    )
    group.add_argument("--spawn", action="store_true", help="Start a native Rerun viewer and log to it")


def wants_rerun(args: argparse.Namespace) -> bool:
    """Whether the parsed flags ask for a recording."""
    return any(getattr(args, name, None) for name in SINK_FLAGS)


def rerun_binary() -> Path:
    """The native ``rerun`` executable shipped with rerun-sdk (not its Python wrapper, whose
    children would outlive it)."""
    import rerun_cli

    path = Path(rerun_cli.__file__).parent / "rerun"
    if not path.is_file():
        raise InputError(f"rerun viewer: {path} not found, expected rerun-sdk 0.41 installed with its viewer")
    return path


def port_open(port: int, host: str = HOST) -> bool:
    """Whether something accepts TCP connections on ``host:port``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex((host, port)) == 0


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def grpc_url(port: int) -> str:
    return f"rerun+http://{HOST}:{port}/proxy"


def web_url(web_port: int, grpc_port: int) -> str:
    """The address to open in a browser: the web viewer, connected to the gRPC server."""
    return f"http://{HOST}:{web_port}/?url={grpc_url(grpc_port)}"


def private_config_env(folder: Path) -> dict[str, str]:
    """The environment with Rerun's config and data folders under ``folder`` (not in $HOME) and
    its analytics switched off there (``rerun analytics disable``)."""
    env = dict(os.environ)
    for var, sub in (("XDG_CONFIG_HOME", "config"), ("XDG_DATA_HOME", "data"), ("XDG_CACHE_HOME", "cache")):
        (folder / sub).mkdir(parents=True, exist_ok=True)
        env[var] = str(folder / sub)
    subprocess.run(
        [str(rerun_binary()), "analytics", "disable"], env=env, check=True, capture_output=True, timeout=60
    )
    return env


def start_viewer(
    *,
    web_port: int | None = None,
    grpc_port: int,
    files: tuple[str, ...] = (),
    env: dict[str, str] | None = None,
    timeout_s: float = 20.0,
) -> subprocess.Popen:
    """Start the native viewer binary bound to 127.0.0.1: a native window listening on
    ``grpc_port``, or with ``web_port`` a web viewer plus gRPC server (``--serve-web``), showing
    ``files`` if given. Returns once the port accepts connections."""
    cmd = [str(rerun_binary()), "--bind", HOST, "--port", str(grpc_port)]
    if web_port is not None:
        cmd += ["--serve-web", "--web-viewer-port", str(web_port)]
    else:
        cmd += ["--expect-data-soon"]
    proc = subprocess.Popen([*cmd, *files], stdin=subprocess.DEVNULL, env=env, start_new_session=True)
    deadline = time.monotonic() + timeout_s
    wait_port = web_port if web_port is not None else grpc_port
    while not port_open(wait_port):
        if proc.poll() is not None:
            hint = "" if web_port is not None else " (no display? use --serve or --save instead)"
            raise InputError(
                f"rerun viewer: {Path(cmd[0]).name} {' '.join(cmd[1:])} exited with status "
                f"{proc.returncode}, expected it to listen on {HOST}:{wait_port}{hint}"
            )
        if time.monotonic() > deadline:
            stop_process(proc)
            raise InputError(f"rerun viewer: port {wait_port} not open after {timeout_s:g} s")
        time.sleep(0.1)
    return proc


def stop_process(proc: subprocess.Popen | None, timeout_s: float = 5.0) -> None:
    """Terminate a process we started, by its own PID (kill if it does not stop)."""
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout_s)


@dataclass
class Viewer:
    """A recording stream and the viewer process it may have started (``--serve``)."""

    rec: rr.RecordingStream
    served: subprocess.Popen | None = None
    url: str | None = None
    wait_on_close: bool = False  #: ``--serve``: keep the server up until Ctrl-C
    _closed: bool = field(default=False, repr=False)

    def close(self, blueprint=None, wait: bool | None = None) -> None:
        """Send ``blueprint`` (if any), flush and disconnect; with ``--serve``, keep serving until
        Ctrl-C (``wait=False``: do not), then stop the server. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            if blueprint is not None:
                self.rec.send_blueprint(blueprint)
            self.rec.flush()
            if (self.wait_on_close if wait is None else wait) and self.served is not None:
                print(
                    f"rerun: serving the web viewer at {self.url} (Ctrl-C to stop)",
                    file=sys.stderr, flush=True,
                )  # fmt: skip
                try:
                    while self.served.poll() is None:
                        time.sleep(0.5)
                except KeyboardInterrupt:
                    pass
            self.rec.disconnect()
        finally:
            # whatever interrupts the above (a SIGTERM that lands between the line and the wait,
            # seen in CI under load), the server we started stops: it runs in a session of its
            # own, and would outlive us listening on its ports
            stop_process(self.served)


def _check_save(path: str) -> Path:
    p = Path(path)
    if p.suffix.lower() != ".rrd":
        raise InputError(f"--save: {path!r}, expected a file name ending in .rrd")
    if p.exists() and p.is_dir():
        raise InputError(f"--save: {path!r} is a folder, expected a .rrd file path")
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def open_recording(
    args: argparse.Namespace, application_id: str = APP_ID, recording_id: str | None = None
) -> Viewer | None:
    """The recording the flags ask for (None when no flag asks for one).

    ``--save`` writes a file, ``--spawn`` starts (or reuses) a native viewer on 127.0.0.1:9876,
    ``--serve`` starts a web viewer and gRPC server on 127.0.0.1 (ports 9090 and 9876, or
    ``RSSBENCH_RERUN_WEB_PORT`` / ``RSSBENCH_RERUN_GRPC_PORT``), ``--connect`` logs to a running
    viewer (``--url``, default 127.0.0.1:9876), ``--stdout`` writes the stream to standard output.
    """
    if not wants_rerun(args):
        return None
    import rerun as rr

    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    if getattr(args, "stdout", False):
        rec.stdout()
        return Viewer(rec)
    sinks: list = []
    served = None
    url = None
    if getattr(args, "save", None):
        sinks.append(rr.FileSink(str(_check_save(args.save))))
    if getattr(args, "spawn", False):
        if not port_open(DEFAULT_GRPC_PORT):
            start_viewer(grpc_port=DEFAULT_GRPC_PORT)  # detached: the window stays after we exit
        sinks.append(rr.GrpcSink(grpc_url(DEFAULT_GRPC_PORT)))
    if getattr(args, "serve", False):
        grpc_port = int(os.environ.get("RSSBENCH_RERUN_GRPC_PORT", DEFAULT_GRPC_PORT))
        web_port = int(os.environ.get("RSSBENCH_RERUN_WEB_PORT", DEFAULT_WEB_PORT))
        for port in (grpc_port, web_port):
            if port_open(port):
                raise InputError(f"--serve: port {port} on {HOST} is in use, expected a free port")
        # the server runs with its own Rerun config, analytics off (a viewer served for a
        # recording of a tool's data reports nothing to anyone): under the user's cache folder
        import platformdirs

        private = private_config_env(Path(platformdirs.user_cache_dir("rssbench")) / "rerun-served")
        served = start_viewer(web_port=web_port, grpc_port=grpc_port, env=private)
        url = web_url(web_port, grpc_port)
        print(f"rerun: web viewer at {url}", file=sys.stderr, flush=True)
        sinks.append(rr.GrpcSink(grpc_url(grpc_port)))
    if getattr(args, "connect", False):
        sinks.append(rr.GrpcSink(getattr(args, "url", None) or grpc_url(DEFAULT_GRPC_PORT)))
    rec.set_sinks(*sinks)
    return Viewer(rec, served=served, url=url, wait_on_close=served is not None)
