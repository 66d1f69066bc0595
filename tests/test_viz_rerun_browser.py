"""The web viewer in a real browser: Rerun serves a recording on 127.0.0.1, headless Chromium
(Debian's package) driven over the DevTools protocol loads it, and the screenshot shows the data.

Slow (about 30-40 s: the viewer's WebAssembly loads in software rendering), still run by ``.ci/run``.
"""

from __future__ import annotations

import argparse
import io
import shutil

import numpy as np
import pytest
from PIL import Image

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.scenario import load_scenario, with_overrides
from rssbench.viz.browser import image_stats, screenshot_url
from rssbench.viz.rerun_cli import (
    free_port,
    open_recording,
    private_config_env,
    start_viewer,
    stop_process,
    web_url,
)
from rssbench.viz.rerun_session import RerunSession
from rssbench.viz.style import rgb

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        shutil.which("chromium") is None, reason="needs Debian's chromium (.ci/run installs it)"
    ),
]


def pixels_near(img: np.ndarray, color: tuple[int, ...], tol: int = 40) -> int:
    """How many pixels are within ``tol`` of ``color`` on every channel."""
    return int(np.all(np.abs(img[..., :3].astype(int) - np.array(color[:3])) <= tol, axis=-1).sum())


def test_web_viewer_shows_the_recording(tmp_path, monkeypatch):
    env = private_config_env(tmp_path / "rerun-config")  # Rerun's config and analytics: not in $HOME
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        monkeypatch.setenv(var, env[var])
    s = with_overrides(load_scenario("rotating-150rpm-steering"), duration_s=3.0, seed=1)
    sim = BhaSimulator(s)
    stream = sim.simulate()
    cfg = FilterConfig.from_stream(stream)
    results = {n: make_filter(n, cfg).run(stream) for n in ("raw", "rss-ukf")}
    rrd = tmp_path / "view.rrd"
    session = RerunSession(
        open_recording(
            argparse.Namespace(save=str(rrd), spawn=False, serve=False, connect=False, stdout=False, url=None)
        )
    )
    session.log_run(s.name, stream, results, sim.model)
    session.close()

    grpc_port, web_port = free_port(), free_port()
    viewer = start_viewer(web_port=web_port, grpc_port=grpc_port, files=(str(rrd),), env=env)
    try:
        rib = tuple(round(255 * float(c)) for c in sim.model.geom_rgba[sim.model.geom("rib0").id][:3])

        def drawn(png: bytes) -> bool:  # the wait is on the data being on the picture, not a time
            pic = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
            return pixels_near(pic, rgb("rss-ukf")) > 200 and pixels_near(pic, rib) > 100

        url = web_url(web_port, grpc_port)
        shot = screenshot_url(url, tmp_path / "view.png", timeout_s=240.0, ready=drawn)
    finally:
        stop_process(viewer)
    assert viewer.poll() is not None  # the native viewer stopped by its own PID

    img = np.asarray(Image.open(io.BytesIO(shot.png)).convert("RGB"))
    assert img.shape == (900, 1600, 3)
    colors, spread = image_stats(shot.png)
    assert colors >= 400 and spread > 10.0  # not a blank or single-colour page
    # The data is drawn, not only the viewer's frame: the rss-ukf curve's green and the ribs' orange
    # (the MuJoCo model's own rib colour) are on the picture.
    assert pixels_near(img, rgb("rss-ukf")) > 200
    assert pixels_near(img, rib) > 100
