"""A picture of the MuJoCo BHA in its borehole (offscreen rendering, EGL by default)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: wall planes hidden so the camera sees in (a cut-away of the side facing it)
CUTAWAY = (3, 4, 5, 6, 7)


def render_bha(sim, path: Path, width: int = 960, height: int = 540) -> Path | None:
    """Render the simulator's current state to a PNG; None (and no file) where no GL is available."""
    import mujoco  # MUJOCO_GL is set by rssbench.sim before MuJoCo's first import
    from PIL import Image

    m, d = sim.model, sim.data
    rgba = m.geom_rgba.copy()
    for k in range(16):
        m.geom_rgba[m.geom(f"wall{k}").id] = [0, 0, 0, 0] if k in CUTAWAY else [0.55, 0.45, 0.35, 0.55]
    try:
        renderer = mujoco.Renderer(m, height, width)
    except Exception:  # no EGL/OSMesa on this machine: a picture is optional
        m.geom_rgba[:] = rgba
        return None
    try:
        cam = mujoco.MjvCamera()
        cam.lookat[:] = d.xpos[m.body("rib0").id]
        cam.distance, cam.azimuth, cam.elevation = 1.1, 150.0, 25.0
        renderer.update_scene(d, cam)
        Image.fromarray(np.asarray(renderer.render())).save(path)
    finally:
        renderer.close()
        m.geom_rgba[:] = rgba
    return path
