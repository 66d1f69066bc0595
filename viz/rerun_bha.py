"""The BHA in 3D, from the MuJoCo model's own geometry: static shapes, poses over time, arrows.

Every visible geom of the model (``geom_type``, ``geom_size``, ``geom_pos``, ``geom_quat``,
``geom_rgba``) becomes a Rerun shape in its body's frame, logged once (static). Bodies are
posed over time by MuJoCo's own forward kinematics (``mj_kinematics``) from joint positions
rebuilt from a stream's truth: lateral displacement, rib extensions, the collar's rotation
(the toolface of a strapdown sensor, or the integral of the rotary speed) and the stabilised
unit's toolface. The world frame is NED, as in the model.

Quaternions are scalar-first (wxyz) everywhere in rssbench; :func:`xyzw` converts them for
Rerun at the call, and nowhere else.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import rerun as rr
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from rssbench.filter.geometry.attitude import rotate_to_nav
from rssbench.sim.stream import SensorStream

Array = NDArray[np.float64]

#: Rerun shape per MuJoCo geom type (planes are drawn as their finite rectangle)
_PLANE, _SPHERE, _CAPSULE, _CYLINDER, _BOX = (
    int(mujoco.mjtGeom.mjGEOM_PLANE),
    int(mujoco.mjtGeom.mjGEOM_SPHERE),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER),
    int(mujoco.mjtGeom.mjGEOM_BOX),
)

#: length of the tool-axis arrows beyond the bit, and of the toolface and gravity arrows, metres
AXIS_ARROW_M = 1.5
TOOLFACE_ARROW_M = 0.3
GRAVITY_ARROW_M = 0.5


def xyzw(q_wxyz: Array) -> Array:
    """Scalar-first ``[w, x, y, z]`` (rssbench, MuJoCo) to Rerun's ``[x, y, z, w]`` (any leading shape)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    return q[..., [1, 2, 3, 0]]


def _rgba(model: mujoco.MjModel, g: int) -> tuple[int, int, int, int]:
    r, gr, b, a = model.geom_rgba[g]
    return (round(255 * r), round(255 * gr), round(255 * b), max(round(255 * a), 160))


def geom_shape(model: mujoco.MjModel, g: int):
    """The Rerun archetype of geom ``g`` in the geom's own frame, or None for a type not drawn."""
    kind, size = int(model.geom_type[g]), model.geom_size[g]
    color = [_rgba(model, g)]
    if kind == _BOX:
        return rr.Boxes3D(half_sizes=[size], colors=color, fill_mode="solid")
    if kind == _PLANE:  # a wall: its finite rectangle as a wireframe
        return rr.Boxes3D(half_sizes=[[size[0], size[1], 0.0]], colors=color, radii=[0.002])
    if kind == _CAPSULE:  # MuJoCo: centred, half-length size[1]; Rerun: from 0 to +length along z
        return rr.Capsules3D(
            lengths=[2 * size[1]],
            radii=[size[0]],
            translations=[[0.0, 0.0, -size[1]]],
            colors=color,
            fill_mode="solid",
        )
    if kind == _CYLINDER:  # both centred, MuJoCo's size[1] is the half-length
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=color, fill_mode="solid")
    if kind == _SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=color, fill_mode="solid")
    return None


def visible_geoms(model: mujoco.MjModel, body: int) -> list[int]:
    """The geoms of ``body`` that are drawn (not fully transparent)."""
    start, count = int(model.body_geomadr[body]), int(model.body_geomnum[body])
    return [g for g in range(start, start + count) if model.geom_rgba[g, 3] > 0.0]


def log_body_geometry(rec: rr.RecordingStream, path: str, model: mujoco.MjModel, body: int) -> list[str]:
    """Log the visible geoms of ``body`` under ``path`` (static, in the body frame); their paths."""
    paths = []
    for g in visible_geoms(model, body):
        shape = geom_shape(model, g)
        if shape is None:
            continue
        gpath = f"{path}/{model.geom(g).name or f'geom{g}'}"
        rec.log(
            gpath,
            rr.Transform3D(
                translation=model.geom_pos[g], quaternion=rr.Quaternion(xyzw=xyzw(model.geom_quat[g]))
            ),
            static=True,
        )
        rec.log(gpath, shape, static=True)
        paths.append(gpath)
    return paths


def drawn_bodies(model: mujoco.MjModel) -> list[int]:
    """Bodies with at least one visible geom (the world body excluded)."""
    return [b for b in range(1, model.nbody) if visible_geoms(model, b)]


def _mounting(stream: SensorStream) -> str:
    meta = stream.meta
    return str(meta.get("mounting") or meta.get("experiment", {}).get("mounting") or "strapdown")


def stream_qpos(model: mujoco.MjModel, stream: SensorStream, spin0_rad: float = 0.0) -> Array:
    """Joint positions ``(N, nq)`` rebuilt from the stream's truth (the model's ``qpos0`` elsewhere).

    With a roll-stabilised sensor the collar's angle is the integral of its speed from
    ``spin0_rad`` at the first sample (pass the previous chunk's last angle to continue it)."""
    n = len(stream)
    qpos = np.tile(model.qpos0, (n, 1))
    truth = stream.truth
    extra = truth.extra if truth is not None else {}

    def put(joint: str, values: Array) -> None:
        try:
            adr = int(model.jnt_qposadr[model.joint(joint).id])
        except KeyError:
            return
        qpos[:, adr] = values

    for axis in ("x", "y"):
        if f"true_lateral_{axis}_mm" in extra:
            put(f"lat_{axis}", extra[f"true_lateral_{axis}_mm"] * 1e-3)
    for i in range(3):
        if f"true_rib{i}_ext_mm" in extra:
            put(f"rib{i}", extra[f"true_rib{i}_ext_mm"] * 1e-3)
    rpm = extra.get("true_rpm", stream.rpm)
    if truth is not None:
        if _mounting(stream) == "strapdown":
            put("spin", truth.tf_rad)  # the sensor turns with the collar: its toolface is the angle
        else:
            put("cu_spin", truth.tf_rad)
            if rpm is not None:  # the collar's angle: the integral of its speed (trapezoid)
                w = np.nan_to_num(np.asarray(rpm, dtype=np.float64)) * 2 * np.pi / 60.0
                steps = np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(stream.t_s))
                put("spin", spin0_rad + np.concatenate([[0.0], steps]))
    return qpos


def stream_hole_quat(model: mujoco.MjModel, stream: SensorStream) -> Array | None:
    """The hole's pose ``(N, 4)`` (scalar first) at each sample, where the truth carries it
    (``true_hole_inc_deg``, ``true_hole_azi_deg``: a hole that curves as the bit drills) and the
    model's hole is a mocap body; else None (the model's own pose)."""
    extra = stream.truth.extra if stream.truth is not None else {}
    if "true_hole_inc_deg" not in extra or "true_hole_azi_deg" not in extra:
        return None
    try:
        if int(model.body_mocapid[model.body("hole").id]) < 0:
            return None
    except KeyError:
        return None
    rot = Rotation.from_euler(
        "ZY", np.deg2rad(np.column_stack([extra["true_hole_azi_deg"], extra["true_hole_inc_deg"]]))
    )
    return rot.as_quat(scalar_first=True)


def body_poses(
    model: mujoco.MjModel, qpos: Array, bodies: list[int], hole_quat: Array | None = None
) -> tuple[Array, Array]:
    """World positions ``(N, B, 3)`` and scalar-first quaternions ``(N, B, 4)`` of ``bodies`` at
    each row of ``qpos`` (and of ``hole_quat``, the hole's mocap pose, where given), by MuJoCo's
    forward kinematics."""
    data = mujoco.MjData(model)
    n = qpos.shape[0]
    pos = np.empty((n, len(bodies), 3))
    quat = np.empty((n, len(bodies), 4))
    mocap = int(model.body_mocapid[model.body("hole").id]) if hole_quat is not None else -1
    for k in range(n):
        data.qpos[:] = qpos[k]
        if mocap >= 0:
            data.mocap_quat[mocap] = hole_quat[k]
        mujoco.mj_kinematics(model, data)
        pos[k] = data.xpos[bodies]
        quat[k] = data.xquat[bodies]
    return pos, quat


def bit_face(model: mujoco.MjModel, collar_pos: Array, collar_quat: Array) -> Array:
    """World position ``(N, 3)`` of the collar's downhole end (where the arrows start)."""
    g = model.geom("collar").id
    half = float(model.geom_size[g, 1] + model.geom_size[g, 0])
    return collar_pos + rotate_to_nav(collar_quat, np.array([0.0, 0.0, half]))


def log_bha_static(rec: rr.RecordingStream, root: str, model: mujoco.MjModel) -> None:
    """The shapes of every drawn body under ``root/{body}`` (static), and the pose of the bodies
    welded to the world (the borehole)."""
    bodies = drawn_bodies(model)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for b in bodies:
        path = f"{root}/{model.body(b).name}"
        log_body_geometry(rec, path, model, b)
        if int(model.body_weldid[b]) == 0:
            q = rr.Quaternion(xyzw=xyzw(data.xquat[b]))
            rec.log(path, rr.Transform3D(translation=data.xpos[b], quaternion=q), static=True)


def log_bha_motion(
    rec: rr.RecordingStream,
    root: str,
    model: mujoco.MjModel,
    stream: SensorStream,
    times: rr.TimeColumn,
    qpos: Array | None = None,
) -> Array:
    """The poses over time of the moving bodies (one ``send_columns`` per body) at joint positions
    ``qpos`` (default: :func:`stream_qpos`); returns the bit-face positions ``(N, 3)`` where the
    arrows start."""
    bodies = drawn_bodies(model)
    qpos = stream_qpos(model, stream) if qpos is None else qpos
    pos, quat = body_poses(model, qpos, bodies, stream_hole_quat(model, stream))
    for j, b in enumerate(bodies):
        if int(model.body_weldid[b]) != 0:
            rec.send_columns(
                f"{root}/{model.body(b).name}",
                indexes=[times],
                columns=rr.Transform3D.columns(translation=pos[:, j], quaternion=xyzw(quat[:, j])),
            )
    c = bodies.index(model.body("collar").id)
    return bit_face(model, pos[:, c], quat[:, c])


def log_bha(
    rec: rr.RecordingStream, root: str, model: mujoco.MjModel, stream: SensorStream, times: rr.TimeColumn
) -> Array:
    """The borehole and the BHA under ``root``: static shapes and the poses over time; returns
    the bit-face positions ``(N, 3)`` for the arrows."""
    log_bha_static(rec, root, model)
    return log_bha_motion(rec, root, model, stream, times)


def log_axes(
    rec: rr.RecordingStream,
    root: str,
    name: str,
    label: str,
    q_nb: Array,
    origins: Array,
    times: rr.TimeColumn,
    color: tuple[int, ...],
) -> None:
    """The tool axis (``C_nb [0, 0, 1]``) beyond the bit and the toolface marker (the tool x axis,
    the high side at toolface 0) of attitude ``q_nb`` ``(N, 4)``, one arrow per row each."""
    axis = rotate_to_nav(q_nb, np.array([0.0, 0.0, AXIS_ARROW_M]))
    toolface = rotate_to_nav(q_nb, np.array([TOOLFACE_ARROW_M, 0.0, 0.0]))
    for kind, vectors, radius in (("tool_axis", axis, 0.006), ("toolface", toolface, 0.008)):
        path = f"{root}/{kind}/{name}"
        # Only the truth is labelled in 3D (the colours are the plots' colours); labels of every
        # filter on arrows a few millimetres apart would hide them.
        style = rr.Arrows3D.from_fields(
            colors=[color],
            labels=[label],
            radii=[radius],
            show_labels=label == "truth" and kind == "tool_axis",
        )
        rec.log(path, style, static=True)
        rec.send_columns(path, indexes=[times], columns=rr.Arrows3D.columns(vectors=vectors, origins=origins))


def log_gravity(rec: rr.RecordingStream, root: str, origin: Array, color: tuple[int, ...]) -> None:
    """The gravity direction (NED down) as a static arrow at ``origin``."""
    rec.log(
        f"{root}/gravity",
        rr.Arrows3D(
            vectors=[[0.0, 0.0, GRAVITY_ARROW_M]],
            origins=[origin],
            colors=[color],
            labels=["g"],
            radii=[0.008],
        ),
        static=True,
    )


def scenario_model(scenario=None) -> mujoco.MjModel:
    """The MuJoCo model of a scenario (default: ``Scenario()``), for drawing (no field needed)."""
    from rssbench.sim.bha_model import build_mjcf
    from rssbench.sim.scenario import Scenario

    return mujoco.MjModel.from_xml_string(build_mjcf(scenario or Scenario(), np.zeros(3)))


def model_for_stream(stream: SensorStream) -> mujoco.MjModel:
    """A MuJoCo model for a stream logged without one (a kinematic run, a file, ``compare``): the
    BHA of the built-in scenario the stream names (else the default scenario's) in a hole at the
    stream's true inclination and azimuth."""
    from rssbench.sim.bha_model import build_mjcf
    from rssbench.sim.scenario import Scenario, builtin_names, load_scenario

    name = stream.meta.get("scenario")
    s = load_scenario(name) if isinstance(name, str) and name in builtin_names() else Scenario()
    if stream.truth is not None and len(stream):
        inc = float(np.rad2deg(np.nanmedian(stream.truth.inc_rad)))
        azi = float(np.rad2deg(np.nanmedian(stream.truth.azi_rad)))
        s = replace(s, hole=replace(s.hole, inc_deg=inc, azi_deg=azi))
    s = replace(s, sensor=replace(s.sensor, mounting=_mounting(stream)))
    return mujoco.MjModel.from_xml_string(build_mjcf(s, np.zeros(3)))
