"""Screenshots of the Rerun web viewer: headless Chromium driven over the DevTools protocol.

Used by the browser test and to draw the README's picture. A plain ``chromium --screenshot``
captures the page before the viewer's WebAssembly has loaded (a blank page); driving it over
the DevTools protocol lets us wait until the canvas shows the recording. Everything listens on
127.0.0.1 only; Chromium gets a fresh profile folder and no network beyond 127.0.0.1.
Needs the ``websockets`` package (the ``test`` extras) and a ``chromium`` executable.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rssbench.errors import InputError
from rssbench.viz.rerun_cli import HOST, free_port, private_config_env, start_viewer, stop_process, web_url

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--mute-audio",
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
)
#: one screenshot of a large recording, software-rendered on a busy machine, can take long
CAPTURE_TIMEOUT_S = 120.0


def chromium_path() -> str:
    """The Chromium executable (Debian's ``chromium`` package)."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    raise InputError(
        "chromium: not found on PATH, expected Debian's chromium package (apt-get install chromium)"
    )


@dataclass(frozen=True)
class Shot:
    png: bytes
    seconds: float  #: from navigation to this screenshot
    distinct_colors: int


def image_stats(png: bytes) -> tuple[int, float]:
    """Distinct colours and the standard deviation of the pixel values of a PNG."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    flat = img.reshape(-1, 3)
    distinct = np.unique(flat[:: max(1, flat.shape[0] // 200_000)], axis=0).shape[0]
    return int(distinct), float(img.std())


class DevTools:
    """A minimal DevTools-protocol client for one page (``websockets``' synchronous client)."""

    def __init__(self, ws_url: str) -> None:
        from websockets.sync.client import connect

        self._stack = contextlib.ExitStack()  # websockets >= 16 wants connect() entered as a context
        self._ws = self._stack.enter_context(connect(ws_url, max_size=64 * 2**20, open_timeout=10))
        self._id = 0

    def call(self, method: str, timeout_s: float = 30.0, **params) -> dict:
        self._id += 1
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout_s
        while True:
            msg = json.loads(self._ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"DevTools {method}: {msg['error']}")
                return msg.get("result", {})

    def close(self) -> None:
        self._stack.close()


def _page_ws_url(port: int, timeout_s: float = 20.0) -> str:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with urllib.request.urlopen(f"http://{HOST}:{port}/json/list", timeout=2) as r:
                pages = [p for p in json.load(r) if p.get("type") == "page"]
            if pages:
                return pages[0]["webSocketDebuggerUrl"]
        except OSError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError(f"chromium: no DevTools page on port {port} after {timeout_s:g} s")
        time.sleep(0.2)


def screenshot_url(
    url: str,
    out: Path,
    width: int = 1600,
    height: int = 900,
    min_colors: int = 400,
    settle_s: float = 6.0,
    timeout_s: float = 90.0,
    until_stable: bool = False,
    ready: Callable[[bytes], bool] | None = None,
) -> Shot:
    """Open ``url`` in headless Chromium and save a PNG once the page shows a rendered view: at
    least ``min_colors`` distinct colours, then ``settle_s`` more seconds for the data to stream
    in; with ``until_stable``, then until two pictures in a row are the same (every chunk loaded
    and drawn: a large recording takes longer than ``settle_s`` on a busy machine); with
    ``ready``, then until ``ready(png)`` says what must be on the picture is there (a condition,
    not a time: a loaded machine draws late). Raises RuntimeError if it never does within
    ``timeout_s`` (the last picture is saved)."""
    port = free_port()
    profile = tempfile.mkdtemp(prefix="rssbench-chromium-")
    env_home = Path(profile) / "home"
    env_home.mkdir()
    cmd = [
        chromium_path(),
        *CHROMIUM_FLAGS,
        f"--user-data-dir={profile}",
        f"--remote-debugging-port={port}",
        f"--remote-debugging-address={HOST}",
        f"--window-size={width},{height}",
        "about:blank",
    ]
    env = {
        "HOME": str(env_home),
        "PATH": "/usr/bin:/bin",
        "XDG_CONFIG_HOME": str(env_home / ".config"),
        "XDG_CACHE_HOME": str(env_home / ".cache"),
    }
    proc = subprocess.Popen(
        cmd,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        tools = DevTools(_page_ws_url(port))
        try:
            tools.call("Page.enable")
            tools.call(
                "Emulation.setDeviceMetricsOverride",
                width=width,
                height=height,
                deviceScaleFactor=1,
                mobile=False,
            )
            t0 = time.monotonic()
            tools.call("Page.navigate", url=url)
            rendered_at = None
            png = previous = b""
            colors = 0
            while time.monotonic() - t0 < timeout_s:
                time.sleep(2.0)
                png = base64.b64decode(
                    tools.call("Page.captureScreenshot", timeout_s=CAPTURE_TIMEOUT_S, format="png")["data"]
                )
                colors, _ = image_stats(png)
                if colors >= min_colors and rendered_at is None:
                    rendered_at = time.monotonic()
                if rendered_at is not None and time.monotonic() - rendered_at >= settle_s:
                    png = base64.b64decode(
                        tools.call("Page.captureScreenshot", timeout_s=CAPTURE_TIMEOUT_S, format="png")[
                            "data"
                        ]
                    )
                    colors, _ = image_stats(png)
                    if until_stable and png != previous:
                        previous = png  # still loading or drawing: look again in a while
                        continue
                    if ready is not None and not ready(png):
                        continue  # not drawn yet: look again in a while
                    out.write_bytes(png)
                    return Shot(png, time.monotonic() - t0, colors)
            out.write_bytes(png)
            raise RuntimeError(f"chromium: {url} showed only {colors} colours after {timeout_s:g} s")
        finally:
            tools.close()
    finally:
        stop_process(proc)
        shutil.rmtree(profile, ignore_errors=True)


def screenshot_recording(rrd: Path, out: Path, **kw) -> Shot:
    """Serve ``rrd`` with Rerun's web viewer on 127.0.0.1 and take a :func:`screenshot_url` of it."""
    grpc_port, web_port = free_port(), free_port()
    with tempfile.TemporaryDirectory(prefix="rssbench-rerun-") as folder:
        env = private_config_env(Path(folder))
        viewer = start_viewer(web_port=web_port, grpc_port=grpc_port, files=(str(rrd),), env=env)
        try:
            return screenshot_url(web_url(web_port, grpc_port), out, **kw)
        finally:
            stop_process(viewer)
