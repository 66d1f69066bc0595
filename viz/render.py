"""A picture of the MuJoCo BHA in its borehole (offscreen rendering, EGL by default).

The view is a cut-away from the side: the camera looks across the tool axis at the most extended
rib, seen in profile at the top of the picture, a little from uphole; the half of the borehole
wall between the camera and the tool is not drawn, the far half is drawn opaque (rock colour), so
that the collar, the ribs and the bit stand in front of it. The scene is lit by a directional key
light from the camera's upper side and a brighter headlight than the model's own (whose only light
shines down the hole, grazing a near-vertical tool: the old picture was nearly black); the empty
background is white. Labels name the collar, the bit, the wall and the rib with its extension and
its gap to the wall (measured by MuJoCo on the pose drawn).

Which state: the simulator's final one, or, given the stream it simulated, the sample of its last
``SEARCH_S`` seconds where a rib extended to at least ``PUSHING_FRACTION`` of its stroke pushes
hardest on the wall (a run may well end with every rib retracted). That sample is posed on a copy
of the final state from the truth columns, as the Rerun 3D view poses the BHA: rib extensions and
lateral offsets as recorded, the collar's angle back-integrated from the final state with the
true rotary speed. The simulator's own data and the model are left as they were.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

#: the far half of the borehole wall (a sandstone colour, opaque)
WALL_RGBA = (0.80, 0.70, 0.55, 1.0)
#: the camera: across the tool axis, ``AZIMUTH_DEG`` from the rib's tangent toward the side
#: opposite the rib (so the wall the rib pushes on faces the camera), ``ELEVATION_DEG`` from uphole
AZIMUTH_DEG = 20.0
ELEVATION_DEG = 20.0
DISTANCE_M = 0.65
SEARCH_S = 20.0
PUSHING_FRACTION = 0.8


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _view(m, d) -> dict:
    """Camera frame, target, the rib to show and the walls to hide, from the current state."""
    import mujoco

    hole = m.body("hole").id
    axis = d.xmat[hole].reshape(3, 3)[:, 2]  # the hole's axis, toward the bit
    ext = [float(d.qpos[m.joint(f"rib{i}").qposadr[0]]) for i in range(3)]
    k = int(np.argmax(ext))
    centre = d.xpos[m.body("collar").id]
    rib = d.xpos[m.body(f"rib{k}").id]
    radial = rib - centre
    radial = _unit(radial - axis * np.dot(radial, axis))
    tangent = np.cross(axis, radial)
    az, el = np.deg2rad(AZIMUTH_DEG), np.deg2rad(ELEVATION_DEG)
    back = np.cos(az) * tangent - np.sin(az) * radial  # from the target toward the camera
    back = _unit(np.cos(el) * back - np.sin(el) * axis)
    up = _unit(radial - back * np.dot(radial, back))
    hidden, gap, hole_radius = [], np.inf, 0.0
    for j in range(m.ngeom):
        if not m.geom(j).name.startswith("wall"):
            continue
        out = d.geom_xpos[j] - d.xpos[hole]
        out = out - axis * np.dot(out, axis)
        hole_radius = max(hole_radius, float(np.linalg.norm(out)))
        if np.dot(out, back) > 0.0:
            hidden.append(j)
        gap = min(gap, mujoco.mj_geomDistance(m, d, j, m.geom(f"rib{k}").id, 0.05, None))
    down = _unit(-up + axis * np.dot(up, axis))  # across the axis, toward the bottom of the picture
    uphole = rib - 0.2 * axis
    on_axis = d.xpos[hole] + axis * np.dot(uphole - d.xpos[hole], axis)
    return {
        "target": centre + axis * (np.dot(rib - centre, axis) + 0.12),
        "back": back,
        "up": up,
        "axis": axis,
        "rib": k,
        "extension_mm": 1e3 * ext[k],
        "gap_mm": 1e3 * gap,
        "hidden": hidden,
        # points the labels point at: the rib's outer face, the bit, the collar, the far wall
        "rib_face": rib + 0.02 * radial,
        "bit": d.geom_xpos[m.geom("bit").id],
        "collar": centre + axis * np.dot(uphole - centre, axis) + 0.08 * back,
        "wall": on_axis + 0.99 * hole_radius * down - 0.02 * back,
    }


def _project(
    p: np.ndarray, eye: np.ndarray, fwd: np.ndarray, up: np.ndarray, fovy_deg: float, w: int, h: int
):
    """Pixel (x, y) of the world point ``p`` for a pinhole camera at ``eye`` (OpenGL conventions)."""
    right = np.cross(fwd, up)
    rel = p - eye
    z = float(np.dot(rel, fwd))
    f = 0.5 * h / np.tan(0.5 * np.deg2rad(fovy_deg))
    return 0.5 * w + f * float(np.dot(rel, right)) / z, 0.5 * h - f * float(np.dot(rel, up)) / z


def _labels(img, items) -> None:
    """Text with a leader line to each point: ``items`` is (text, anchor xy, label xy)."""
    from PIL import ImageDraw, ImageFont

    draw = ImageDraw.Draw(img)
    try:
        font = ImageFont.load_default(size=17)
    except TypeError:  # Pillow without FreeType: the bitmap font
        font = ImageFont.load_default()
    for text, (ax, ay), (lx, ly) in items:
        draw.line([(lx, ly), (ax, ay)], fill=(40, 40, 40), width=2)
        draw.ellipse([ax - 3, ay - 3, ax + 3, ay + 3], fill=(40, 40, 40))
        box = draw.textbbox((lx, ly), text, font=font, anchor="lm")
        draw.rectangle(
            [box[0] - 4, box[1] - 3, box[2] + 4, box[3] + 3], fill=(255, 255, 255), outline=(120, 120, 120)
        )
        draw.text((lx, ly), text, fill=(20, 20, 20), font=font, anchor="lm")


def _light(scene, view: dict) -> None:
    """The scene's lights (the model is left alone): a brighter headlight, a directional key light
    from the camera's upper side and a fill from below (it lights the wall the rib pushes on), no
    shadows (shadow acne on the ribs flush with the collar)."""
    import mujoco

    for i in range(scene.nlight):
        light = scene.lights[i]
        light.castshadow = 0
        if light.headlight:
            light.ambient[:], light.diffuse[:], light.specular[:] = 0.3, 0.35, 0.05
    lights = [
        (_unit(view["back"] + 0.8 * view["up"] - 0.3 * view["axis"]), 0.55),
        (_unit(view["back"] - 0.9 * view["up"]), 0.3),
    ]
    for toward, strength in lights:
        if scene.nlight >= len(scene.lights):
            break
        light = scene.lights[scene.nlight]
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.headlight = 0
        light.castshadow = 0
        light.pos[:] = view["target"] + 2.0 * toward
        light.dir[:] = -toward
        light.ambient[:], light.diffuse[:], light.specular[:] = 0.0, strength, 0.1
        light.attenuation[:] = (1.0, 0.0, 0.0)
        light.intensity = 0.0
        scene.nlight += 1


def pushing_sample(m, stream) -> int | None:
    """The sample of the last ``SEARCH_S`` s where an extended rib pushes hardest, or None."""
    extra = stream.truth.extra if stream.truth is not None else {}
    keys = [f"true_rib{i}_ext_mm" for i in range(3)]
    if "true_wall_force_N" not in extra or not all(k in extra for k in keys):
        return None
    stroke_mm = 1e3 * float(m.jnt_range[m.joint("rib0").id][1])
    ext = np.column_stack([extra[k] for k in keys]).max(axis=1)
    force = np.where(ext >= PUSHING_FRACTION * stroke_mm, extra["true_wall_force_N"], 0.0)
    force[stream.t_s < stream.t_s[-1] - SEARCH_S] = 0.0
    k = int(np.argmax(force))
    return k if force[k] > 0.0 else None


def _pose(m, d, stream, k: int) -> None:
    """Pose ``d`` (a copy of the final state) at sample ``k`` of ``stream`` from its truth."""
    extra = stream.truth.extra

    def put(joint: str, value: float) -> None:
        d.qpos[m.jnt_qposadr[m.joint(joint).id]] = value

    for i in range(3):
        put(f"rib{i}", 1e-3 * float(extra[f"true_rib{i}_ext_mm"][k]))
    for axis in ("x", "y"):
        if f"true_lateral_{axis}_mm" in extra:
            put(f"lat_{axis}", 1e-3 * float(extra[f"true_lateral_{axis}_mm"][k]))
    rpm = extra.get("true_rpm", stream.rpm)
    if rpm is not None:  # the collar's angle, back from the final state (1 ms after the last sample)
        w = np.nan_to_num(np.asarray(rpm, dtype=np.float64)[k:]) * 2 * np.pi / 60.0
        t = stream.t_s[k:]
        back = float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(t))) + w[-1] * max(0.0, float(d.time) - t[-1])
        put("spin", float(d.qpos[m.jnt_qposadr[m.joint("spin").id]]) - back)
    d.qvel[:] = 0.0


def render_bha(sim, path: Path, width: int = 960, height: int = 540, stream=None) -> Path | None:
    """Render the simulator's final state, or with ``stream`` (what it simulated) its sample where a
    rib pushes hardest (:func:`pushing_sample`), to a PNG; None (and no file) where no GL is available."""
    import mujoco  # MUJOCO_GL is set by rssbench.sim before MuJoCo's first import
    from PIL import Image

    m = sim.model
    d = copy.copy(sim.data)  # posed and lit here; the simulator's own data is left as it was
    k = pushing_sample(m, stream) if stream is not None and len(stream) else None
    when = f"t = {float(d.time):.1f} s (end)"
    if k is not None:
        _pose(m, d, stream, k)
        when = f"t = {float(stream.t_s[k] - stream.t_s[0]):.1f} s"
    mujoco.mj_forward(m, d)
    view = _view(m, d)
    rgba = m.geom_rgba.copy()
    for j in range(m.ngeom):
        if m.geom(j).name.startswith("wall"):
            m.geom_rgba[j] = (0.0, 0.0, 0.0, 0.0) if j in view["hidden"] else WALL_RGBA
    eye = view["target"] + DISTANCE_M * view["back"]
    fwd, up = -view["back"], view["up"]
    renderer = None
    try:
        try:
            renderer = mujoco.Renderer(m, height, width)
        except Exception:  # no EGL/OSMesa on this machine: a picture is optional
            return None
        cam = mujoco.MjvCamera()

        def shot(depth: bool) -> np.ndarray:
            (renderer.enable_depth_rendering if depth else renderer.disable_depth_rendering)()
            renderer.update_scene(d, cam)
            scene = renderer.scene
            for gl in scene.camera:  # both eyes: an arbitrary up (the rib up, the axis across)
                gl.pos[:], gl.forward[:], gl.up[:] = eye, fwd, up
            _light(scene, view)
            return np.asarray(renderer.render()).copy()

        rgb = shot(False)
        depth = shot(True)
        rgb[depth >= 0.99 * float(depth.max())] = 255  # nothing drawn there: a white background
        img = Image.fromarray(rgb)
        fovy = float(m.vis.global_.fovy)

        def px(p):
            return _project(np.asarray(p), eye, fwd, up, fovy, width, height)

        gap = view["gap_mm"]
        on_wall = "on the wall" if gap < 1.0 else f"{gap:.0f} mm from the wall"
        rib = f"{when}: rib {view['rib']} extended {view['extension_mm']:.0f} mm, {on_wall}"
        _labels(
            img,
            [
                (rib, px(view["rib_face"]), (0.04 * width, 0.1 * height)),
                ("bit", px(view["bit"]), (0.86 * width, 0.14 * height)),
                ("collar", px(view["collar"]), (0.06 * width, 0.86 * height)),
                ("borehole wall (the near half cut away)", px(view["wall"]), (0.36 * width, 0.92 * height)),
            ],
        )
        img.save(path)
    finally:
        if renderer is not None:
            renderer.close()
        m.geom_rgba[:] = rgba
    return path
