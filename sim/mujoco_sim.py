"""The MuJoCo simulation of a drilling scenario, streamed in chunks of :class:`SensorStream`.

One control interval is one output sample (``physics_rate / sample_rate`` physics steps). At the
start of each interval the controls for every physics step of it are computed at once from the
state (rotation phase extrapolated at the current speed): the prescribed-rpm or top-drive
command, the bit's weight and tri-cone mesh excitation, the Stribeck bit torque, the rib
extensions (schedule or callback) and the stabilised unit's servo target. MuJoCo then steps
with those controls and its ideal sensors are recorded at the physics rate; the sensor chains of
:mod:`rssbench.sim.sensors` turn them into the tool's outputs at the sample rate.

Accelerometer: the specific force ``f = R^T (a - g)`` of the sensor site, with ``a`` the
acceleration the integrator actually applied, ``(v[k+1] - v[k]) / h`` of the site's world-frame
velocity (MuJoCo ``framelinvel``; ``R`` from ``framequat``). MuJoCo's own ``accelerometer`` sensor is
not used for the stream: it reports the *explicit* acceleration computed before the implicit
integrator's damping correction, which differs from the motion by ``h M^-1 D a`` (measured: 2-3
m/s^2 RMS, and, because ``M`` turns with the collar while the stiff hydraulic rib damping moves in
step with the rotation, a 0.08 m/s^2 mean that no real accelerometer could see: 0.5 deg of
inclination). The stream carries the gravity convention ``G = -f`` (``C_nb^T [0, 0, g]`` at rest).
Gyro: MuJoCo's rate is relative to the (non-rotating) NED world; the earth rate ``C_bn w_ie`` is
added.
"""

from __future__ import annotations

import datetime
import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout
from numpy.typing import NDArray
from scipy import signal
from scipy.spatial.transform import Rotation

from rssbench.errors import InputError
from rssbench.sim.angles import turn_angle, turn_float
from rssbench.sim.bha_model import RETRACT_FRACTION, RIB_POSITIONS_DEG, build_mjcf, dimensions, hole_quat
from rssbench.sim.borehole import (
    Borehole,
    RevolutionMean,
    SteeringModel,
    quat_rotvec_between,
    rotate_to_frame,
    schedule_side_force,
)
from rssbench.sim.borehole import hole_quat as quat_of_hole
from rssbench.sim.geomag import Field, igrf_field
from rssbench.sim.noise import ColoredNoise, NoiseParams, discrete_accelerometer
from rssbench.sim.ribs import Compiled, RibTiming, Steer, wrap_angle
from rssbench.sim.scenario import Scenario
from rssbench.sim.sensors import AxisErrors, SensorChain
from rssbench.sim.stream import SensorStream, Truth

Array = NDArray[np.float64]

#: controls (rib schedule or callback, bit torque, drive) are refreshed at this interval
CONTROL_BLOCK_S = 0.05

#: the per-step record of the hole (``BhaSimulator._drill``): quaternion (4), hole-frame rate (3),
#: sensor depth, inclination, azimuth, side force (2), the bit's dogleg severity
HOLE_COLS = 13

#: integral gain of the roll-stabilised unit's toolface servo, 1/s
CU_INTEGRAL_GAIN = 5.0

#: a rib command callback: (time s, collar toolface rad, collar rpm) -> 3 pad forces, 0..1 of full,
#: or a :class:`Steer` (the tool times its pads for that target and steering ratio), or None (pads in)
RibCommand = Callable[[float, float, float], "Array | Steer | None"]


#: spawn key of the field-uncertainty draws' Generator, ``SeedSequence(seed, spawn_key=(key,))``:
#: independent of the sensor chains' ``default_rng(seed)``, whose draws it leaves unchanged
FIELD_SPAWN_KEY = 0x6669656C64  # "field"


@dataclass(frozen=True)
class SiteField:
    """The site's geomagnetic field. ``field``: the model's (IGRF or explicit), what a user is
    handed (the stream's meta, the committed ``bha.xml``); ``true``: the field at the tool, what
    the magnetometer reads (MuJoCo's ``opt.magnetic``, set in :meth:`BhaSimulator.reset`): the
    model's plus ``errors`` = (total field nT, dip deg, declination deg), all 0 without
    ``site.field_uncertainty``."""

    field: Field
    source: str
    true: Field | None = None
    errors: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.true is None:
            object.__setattr__(self, "true", self.field)


def _model_field(s: Scenario) -> tuple[Field, str]:
    site = s.site
    if site.field_model == "explicit":
        return Field(site.total_field_nT, site.dip_deg, site.declination_deg), "explicit"
    try:
        date = datetime.date.fromisoformat(site.date)
    except ValueError:
        raise InputError(f"site.date = {site.date!r}, expected an ISO date such as 2026-12-01") from None
    f = igrf_field(site.latitude_deg, site.longitude_deg, date, altitude_m=-site.depth_m)
    return f, f"IGRF at {site.latitude_deg:g} N {site.longitude_deg:g} E, {site.date}, {site.depth_m:g} m TVD"


def site_field(s: Scenario) -> SiteField:
    """The scenario's geomagnetic field: the model's (IGRF at latitude, longitude, depth and date,
    or explicit) and the true one at the tool.

    With ``site.field_uncertainty = "iscwsa"`` the true field differs from the model's by one
    seeded draw, ``standard_normal(3)`` in the order total field, dip, declination, times
    ``site.total_field_sigma_nT``, ``dip_sigma_deg`` and ``declination_sigma_deg``, from
    ``default_rng(SeedSequence(s.seed, spawn_key=(FIELD_SPAWN_KEY,)))`` (the same seed, the same
    errors; the sensor chains' draws are not touched). A dip beyond +-90 deg is clipped to it.
    """
    site = s.site
    f, source = _model_field(s)
    if site.field_uncertainty == "none":
        return SiteField(f, source)
    n = np.random.default_rng(np.random.SeedSequence(s.seed, spawn_key=(FIELD_SPAWN_KEY,))).standard_normal(3)
    errors = (
        float(site.total_field_sigma_nT * n[0]),
        float(site.dip_sigma_deg * n[1]),
        float(site.declination_sigma_deg * n[2]),
    )
    true = Field(
        f.total_nT + errors[0],
        float(np.clip(f.dip_deg + errors[1], -90.0, 90.0)),
        f.declination_deg + errors[2],
    )
    return SiteField(f, source, true, errors)


def _axis_errors(spec, unit: str) -> AxisErrors:
    """The error model of one triaxial sensor from its scenario table (field names carry the unit)."""
    return AxisErrors(
        bias=getattr(spec, f"bias_{unit}"),
        scale=spec.scale,
        misalignment_deg=spec.misalignment_deg,
        noise=getattr(spec, f"noise_{unit}"),
        range=getattr(spec, f"range_{unit}"),
        quantisation=getattr(spec, f"lsb_{unit}"),
    )


def chain_delay_s(chain: SensorChain, dynamics, dt: float, f_hz: float = 1.0) -> float:
    """Group delay at ``f_hz`` of a sensor chain's filters (dynamics, anti-alias), seconds."""
    w = [2 * np.pi * f_hz * dt]
    delay = 0.0
    if dynamics is not None:
        delay += float(signal.group_delay(dynamics, w=w)[1][0])
    if chain.sos is not None:
        delay += float(signal.group_delay(signal.sos2tf(chain.sos), w=w)[1][0])
    return delay * dt


def _block_ok(
    states: Array, t_prev: float, lat_x: int, lat_y: int, spin_v: int, far_m: float, fast_rpm: float
) -> bool:
    """Whether every step of a block passes :meth:`BhaSimulator._check_diverged`'s tests, in one
    pass: each state finite, its time after the one before (``t_prev`` before the first), the
    collar within ``far_m`` of the hole's axis and slower than ``fast_rpm``; the same numbers as
    the step-by-step numpy tests (``hypot`` is libm's in both). Compiled as :data:`block_ok`."""
    prev = t_prev
    for i in range(states.shape[0]):
        for j in range(states.shape[1]):
            if not math.isfinite(states[i, j]):
                return False
        if not states[i, 0] > prev:
            return False
        prev = states[i, 0]
        if math.hypot(states[i, lat_x], states[i, lat_y]) > far_m:
            return False
        if abs(states[i, spin_v]) * 60.0 / (2 * np.pi) > fast_rpm:
            return False
    return True


#: :func:`_block_ok`, compiled
block_ok = Compiled(_block_ok)


def _drive_columns(
    t0: float, steps_dt: Array, theta0: float, omega: float, c: Array, cols: NDArray[np.int64],
    t: Array, theta: Array, out: Array,
) -> None:  # fmt: skip
    """The per-step columns of :meth:`BhaSimulator._controls`, step by step: the times
    ``t = t0 + steps_dt`` and the collar's angle ``theta = theta0 + omega (t - t0)`` (into ``t``
    and ``theta``); where ``spin``, the prescribed speed ``2 pi / 60 (rpm + swing sin(2 pi t /
    period))``; the bit's angle ``theta + motor t`` (``motor``: the mud motor's rad/s, or 0) and
    its tri-cone excitation, axial ``wob (1 + mesh_axial sin(lobes bit))`` and lateral
    ``mesh_lateral wob sin(lobes bit) [cos, sin](bit)``, into ``out``'s columns ``cols`` = (spin
    drive, bit axial, bit lateral x, y). ``c`` = (spin 1 or 0, rpm, swing, period, motor, lobes,
    wob, mesh_axial, mesh_lateral). The operations are those of the array expressions, in their
    order (``sin`` and ``cos`` are libm's, as numpy's float64 ones are), so the same numbers.
    Compiled as :data:`drive_columns`."""
    spin, rpm, swing, period, motor, lobes, wob, mesh_axial, mesh_lateral = (
        c[0] != 0.0, c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8],
    )  # fmt: skip
    for i in range(steps_dt.shape[0]):
        ti = t0 + steps_dt[i]
        th = theta0 + omega * (ti - t0)
        t[i] = ti
        theta[i] = th
        if spin:
            out[i, cols[0]] = 2 * np.pi / 60.0 * (rpm + swing * math.sin(2 * np.pi * ti / period))
        bit = th + motor * ti if motor != 0.0 else th
        mesh = math.sin(lobes * bit)
        out[i, cols[1]] = wob * (1.0 + mesh_axial * mesh)
        lateral = mesh_lateral * wob * mesh
        out[i, cols[2]] = lateral * math.cos(bit)
        out[i, cols[3]] = lateral * math.sin(bit)


#: :func:`_drive_columns`, compiled
drive_columns = Compiled(_drive_columns)


def _retract_pads(pads: Array, retract: float, largest: Array) -> None:
    """Each pad's largest force of the block into ``largest`` (``pads.max(axis=0)``: NaN wins),
    then every force at or below zero replaced by ``retract`` (``np.copyto(pads, retract,
    where=pads <= 0)``: a pad commanded to zero is vented and pulled in). Compiled as
    :data:`retract_pads`."""
    for j in range(pads.shape[1]):
        top = pads[0, j]
        for i in range(1, pads.shape[0]):
            v = pads[i, j]
            if not (top >= v or top != top):  # np.maximum: the first where equal, NaN wins
                top = v
        largest[j] = top
        for i in range(pads.shape[0]):
            if pads[i, j] <= 0.0:
                pads[i, j] = retract


#: :func:`_retract_pads`, compiled
retract_pads = Compiled(_retract_pads)


def _fill_hole(hole: Array, row: Array, md0: float, md_steps: Array, md_col: int) -> None:
    """Every step's row of the hole record ``hole`` = ``row``, but for column ``md_col``, the
    sensor's depth ``md0 + md_steps``. Compiled as :data:`fill_hole`."""
    for i in range(hole.shape[0]):
        for j in range(hole.shape[1]):
            hole[i, j] = row[j]
        hole[i, md_col] = md0 + md_steps[i]


#: :func:`_fill_hole`, compiled
fill_hole = Compiled(_fill_hole)


#: MuJoCo's last warnings (an unstable step, a full contact buffer), kept here instead of
#: MuJoCo's default of printing them to stdout and appending them to ``MUJOCO_LOG.TXT`` in the
#: working directory: a diverging simulation is reported by ``_check_diverged`` with one line.
MUJOCO_WARNINGS: deque[str] = deque(maxlen=16)


def _keep_mujoco_warnings() -> None:
    """Route MuJoCo's warnings into ``MUJOCO_WARNINGS``, unless the caller installed a handler."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(MUJOCO_WARNINGS.append)


#: the sensors of :func:`rssbench.sim.bha_model.build_mjcf` that no stream reads: MuJoCo's own
#: accelerometers (the stream's comes from the site's velocity change: the module docstring)
UNREAD_SENSORS = ("accel_strapdown", "accel_stabilised")


def runtime_model(xml: str, mounting: str) -> mujoco.MjModel:
    """The model the simulator runs: ``xml`` compiled without the sensors its stream does not read,
    MuJoCo's accelerometers (:data:`UNREAD_SENSORS`: an accelerometer makes every step run
    ``mj_rnePostConstraint``) and those of the other mounting's sensor site. Sensors do not act
    on the physics: the states are the full model's, bit for bit, and the sensors kept read the
    same numbers; a step costs about 5% less. ``xml`` (what a user is handed, ``bha.xml``)
    keeps them all."""
    other = "stabilised" if mounting == "strapdown" else "strapdown"
    spec = mujoco.MjSpec.from_string(xml)
    for sensor in list(spec.sensors):
        if sensor.name in UNREAD_SENSORS or sensor.name.endswith(f"_{other}"):
            spec.delete(sensor)
    return spec.compile()


class BhaSimulator:
    """Simulate scenario ``s`` in MuJoCo.

    Parameters
    ----------
    s : the scenario.
    rib_command : optional callback replacing the rib schedule (what the HIL emulator uses to apply
        rib commands received from a bus); called once per control block (``CONTROL_BLOCK_S``).
    """

    def __init__(self, s: Scenario, rib_command: RibCommand | None = None) -> None:
        _keep_mujoco_warnings()
        self.scenario = s
        self.rib_command = rib_command
        self.field = site_field(s)
        self.field_ned_nT = self.field.field.ned_nT()
        self.xml = build_mjcf(s, self.field_ned_nT)
        #: the model MuJoCo runs: :attr:`xml`'s, less the sensors the stream does not read
        #: (:func:`runtime_model`)
        self.model = runtime_model(self.xml, s.sensor.mounting)
        self.data = mujoco.MjData(self.model)
        # views of the data's arrays the blocks read and write (each attribute access of MjData
        # makes a new numpy view; these stay valid: mj_resetData and mj_setState write in place)
        d = self.data
        self._qpos, self._qvel, self._qacc, self._qacc_warmstart = d.qpos, d.qvel, d.qacc, d.qacc_warmstart
        self._mocap_quat = d.mocap_quat
        self.dims = dimensions(s)
        m = self.model
        self.dt = float(m.opt.timestep)
        self.decimation = round(s.sensor.physics_rate_hz / s.sensor.sample_rate_hz)
        self.sample_dt = self.dt * self.decimation
        self._act = {
            name: m.actuator(name).id
            for name in (
                "spin_drive",
                "top_drive",
                "bit_assist",
                "bit_axial",
                "bit_lat_x",
                "bit_lat_y",
                "cu_servo",
                "rib0",
                "rib1",
                "rib2",
            )
        }
        self._q = {
            name: m.jnt_qposadr[m.joint(name).id]
            for name in ("lat_x", "lat_y", "axial", "spin", "cu_spin", "rib0", "rib1", "rib2", "td_spin")
        }
        self._v = {name: m.jnt_dofadr[m.joint(name).id] for name in ("spin", "cu_spin", "td_spin")}
        strap = s.sensor.mounting == "strapdown"
        unit = "strapdown" if strap else "stabilised"
        self._mag_cols, self._gyro_cols = self._sensor_cols(f"mag_{unit}"), self._sensor_cols(f"gyro_{unit}")
        self._angle_col = self._sensor_cols(f"angle_{unit}").start
        #: the four touch sensors (collar, rib0, rib1, rib2: consecutive)
        self._touch_all = slice(self._sensor_cols("touch_collar").start, self._sensor_cols("touch_rib2").stop)
        self._vel_cols = self._sensor_cols(f"vel_{unit}")
        self._quat_cols = self._sensor_cols(f"quat_{unit}")
        self._gravity = np.array(m.opt.gravity)
        self._angle_joint = "spin" if strap else "cu_spin"
        self._q_hole0 = Rotation.from_quat(hole_quat(s), scalar_first=True)
        w_ie = np.deg2rad(s.site.earth_rate_deg_per_h) / 3600.0
        lat = np.deg2rad(s.site.latitude_deg)
        self._w_ie_n = np.array([w_ie * np.cos(lat), 0.0, -w_ie * np.sin(lat)])
        self._hole_mocap = int(m.body_mocapid[m.body("hole").id])
        self._touch_cols = self._sensor_cols("touch_rib0").start  # rib0, rib1, rib2 follow
        dr = s.drilling
        f_max = dr.side_force_at_max_kN * 1e3 or schedule_side_force(
            s.ribs.force_kN * 1e3, s.ribs.window_deg, s.ribs.ramp_deg, len(RIB_POSITIONS_DEG)
        )
        #: the steering model: the pads' revolution-mean side force to the hole's curvature
        self.steering = SteeringModel(
            dr.dls_max_deg_per_30m, f_max, dr.build_tendency_deg_per_30m, dr.walk_deg_per_30m
        )
        self._rop_mps = dr.rop_m_per_h / 3600.0
        # the pads' travel: the clearance, plus the collar's stand-off from the wall they push
        # (the mean side force at full steering over the lateral stiffness)
        self.ribs = RibTiming(s.ribs, self.dims.clearance_m + f_max / s.bha.lateral_stiffness_Npm)
        #: the toolface the pads are timed from: None, the true one; or ``(t, toolface rad, rate
        #: rad/s)``, a filter's, set by a closed loop before each control block
        self.toolface_estimate: tuple[float, float, float] | None = None
        #: each pad's largest force in the last control block (0..1 of full), written in place
        self.rib_forces_block = np.zeros(len(RIB_POSITIONS_DEG))
        self._block_steer: Steer | None = None  # the steering command of the block being run
        self._block_tf_offset = 0.0  # the timing toolface less the true one at the block's start
        self._block_target_rad = 0.0  # its target toolface, rad
        self._target_deg, self._target_rad = 0.0, np.deg2rad(0.0)  # the last target, deg and rad
        self._rib_beta = np.deg2rad(RIB_POSITIONS_DEG)
        self._cos_beta, self._sin_beta = np.cos(self._rib_beta), np.sin(self._rib_beta)
        self._configure_drive()
        # Controls are computed once per block of physics steps (the rotation phase extrapolated
        # within it), then MuJoCo runs the block without returning to Python. Chunks are whole
        # multiples of both the block and the decimation, so chunking never changes a number.
        self.block_steps = max(1, round(CONTROL_BLOCK_S / self.dt))
        self._grain_samples = math.lcm(self.block_steps, self.decimation) // self.decimation
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._nstate = mujoco.mj_stateSize(m, self._spec)
        self._control_spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_QUAT
        self._control_buf = np.empty((self.block_steps, mujoco.mj_stateSize(m, self._control_spec)))
        self._state0 = np.empty(self._nstate)
        self._qpos_slice = slice(1, 1 + m.nq)  # FULLPHYSICS: time, qpos, qvel, act, ...
        self._qvel_slice = slice(1 + m.nq, 1 + m.nq + m.nv)
        self._rollout = rollout.Rollout(nthread=0)
        self._models, self._datas = [m], [self.data]
        self._state0_rows = self._state0[None]  # rollout's (1, nstate) initial state: a view
        self._warm = np.empty((1, m.nv))  # and its initial warm start
        qpos0, qvel0 = self._qpos_slice.start, self._qvel_slice.start  # state columns
        self._spin_col = int(qpos0 + self._q["spin"])
        #: _check_diverged's columns: lateral x, y and the collar's spin rate
        self._check_cols = (
            int(qpos0 + self._q["lat_x"]),
            int(qpos0 + self._q["lat_y"]),
            int(qvel0 + self._v["spin"]),
        )
        self._rib_cols = slice(self._act["rib0"], self._act["rib2"] + 1)
        # Per-block buffers and constants (_controls, _drill): a block allocates nothing it can
        # reuse. The step offsets are the expressions the block used to compute, sliced.
        n = self.block_steps
        self._steps_dt = self.dt * np.arange(n)  # the steps' times from the block's start
        self._md_steps = self._rop_mps * self.dt * np.arange(n)  # the sensor's depth from the block's
        self._t_buf, self._theta_buf = np.empty(n), np.empty(n)
        self._drill_theta, self._drill_cos, self._drill_sin = np.empty(n), np.empty(n), np.empty(n)
        self._hole_row = np.zeros(HOLE_COLS)
        dr, sliding = s.drive, s.drive.mode == "sliding"
        motor = 2 * np.pi * dr.motor_rpm / 60.0 if sliding and dr.motor_rpm > 0.0 else 0.0
        #: drive_columns' constants and columns (spin drive, bit axial, bit lateral x, y)
        self._drive_c = np.array([
            float(dr.mode not in ("string", "sliding")), dr.rpm, dr.rpm_swing, dr.rpm_swing_period_s, motor,
            s.bit.mesh_lobes, s.bit.wob_kN * 1e3, s.bit.mesh_axial, s.bit.mesh_lateral,
        ], dtype=float)  # fmt: skip
        drive_cols = ("spin_drive", "bit_axial", "bit_lat_x", "bit_lat_y")
        self._drive_cols = np.array([self._act[c] for c in drive_cols], dtype=np.int64)
        self._schedule_steer = Steer(s.ribs.target_toolface_deg, s.ribs.steering_ratio)
        self._cu_target = np.deg2rad(s.sensor.stabilised_toolface_deg)
        # _check_diverged's limits: 10 clearances beyond the wall, 10 times the drive's speed
        self._clearance_m = clearance = 0.5 * (s.hole.diameter_in - s.bha.collar_od_in) * 0.0254
        self._far_m = 10.0 * clearance + 0.05
        self._fast_rpm = max(10.0 * s.drive.rpm, 1000.0)
        #: the per-block kernels: their Compiled wrappers until :meth:`chunks` binds the
        #: dispatchers themselves (:meth:`_bind_kernels`)
        self._k_drive, self._k_retract, self._k_fill = drive_columns, retract_pads, fill_hole
        self._k_ok = block_ok
        self._check_sag()
        self.reset()

    # -- set-up ---------------------------------------------------------------------------------
    def _bind_kernels(self) -> None:
        """The per-block kernels' numba dispatchers (compiled or loaded from the cache now), called
        directly: no wrapper call a kernel, four a block."""
        self._k_drive, self._k_retract = drive_columns.compiled(), retract_pads.compiled()
        self._k_fill, self._k_ok = fill_hole.compiled(), block_ok.compiled()

    def _sensor_cols(self, name: str) -> slice:
        sensor = self.model.sensor(name)
        return slice(int(sensor.adr[0]), int(sensor.adr[0] + sensor.dim[0]))

    def _configure_drive(self) -> None:
        s, m = self.scenario, self.model
        r_eff = 2.0 / 3.0 * s.bit.radius_m  # uniform pressure over the bit face
        wob = s.bit.wob_kN * 1e3
        self._t_static = s.bit.mu_static * wob * r_eff
        self._t_dynamic = s.bit.mu_dynamic * wob * r_eff
        if s.drive.mode == "string":
            # No collar speed servo: the string (tendon) drives the collar; the bit's static
            # friction is MuJoCo's dry-friction constraint (true sticking), the velocity
            # weakening above it an assisting torque (see _controls).
            m.actuator_gainprm[self._act["spin_drive"], 0] = 0.0
            m.actuator_biasprm[self._act["spin_drive"], 2] = 0.0
            m.dof_frictionloss[self._v["spin"]] = self._t_static
            # The pipe's own inertia: a third of it lumped with the BHA at the collar (J = J_BHA +
            # J_pipe / 3, the first torsional mode of a string fixed at the top drive).
            m.dof_armature[self._v["spin"]] += s.drive.pipe_inertia_kgm2 / 3.0
            # The top drive's PI speed controller: MuJoCo's velocity actuator (kv = kp) and an
            # integral torque added per control block (_controls): the block is a sample-and-hold,
            # stable while ki * block < kp (the lag it integrates decays by ki * block / kp a block).
            dr = s.drive
            if dr.top_drive_ki_Nm_per_rad * CONTROL_BLOCK_S >= dr.top_drive_kp_Nms_per_rad:
                raise InputError(
                    f"drive.top_drive_ki_Nm_per_rad = {dr.top_drive_ki_Nm_per_rad:g} with "
                    f"top_drive_kp_Nms_per_rad = {dr.top_drive_kp_Nms_per_rad:g}: the integral "
                    f"updated every {CONTROL_BLOCK_S:g} s is unstable, expected ki below "
                    f"{dr.top_drive_kp_Nms_per_rad / CONTROL_BLOCK_S:g} (kp / {CONTROL_BLOCK_S:g} s)"
                )
        else:
            m.actuator_gainprm[self._act["top_drive"], 0] = 0.0
            m.actuator_biasprm[self._act["top_drive"], 2] = 0.0
        sensor = s.sensor
        self.phys_errors = {
            "accel": _axis_errors(sensor.accel, "mps2"),
            "mag": _axis_errors(sensor.mag, "nT"),
            "gyro": _axis_errors(sensor.gyro, "rps"),
        }

    def _check_sag(self) -> None:
        s, m = self.scenario, self.model
        mass = m.body_subtreemass[m.body("carriage").id]
        g_lateral = s.site.g_mps2 * np.sin(np.deg2rad(s.hole.inc_deg))
        sag = mass * g_lateral / s.bha.lateral_stiffness_Npm
        if sag > self.dims.clearance_m:
            raise InputError(
                f"bha.lateral_stiffness_Npm = {s.bha.lateral_stiffness_Npm:g}: the static sag of "
                f"{sag * 1e3:.1f} mm exceeds the radial clearance of {self.dims.clearance_m * 1e3:.1f} mm, "
                f"expected at least {mass * g_lateral / self.dims.clearance_m:.3g} N/m"
            )

    def reset(self) -> None:
        """Back to t = 0 with the same seed: a rerun gives the same stream."""
        s = self.scenario
        mujoco.mj_resetData(self.model, self.data)
        rng = np.random.default_rng(s.seed)
        dyn = (
            discrete_accelerometer(NoiseParams.from_dict(s.noise), self.dt)
            if s.sensor.accel.quartz_dynamics
            else None
        )
        from dataclasses import replace

        gyro_errors = replace(self.phys_errors["gyro"], bias_walk=s.sensor.gyro.bias_walk_rps_per_sqrt_s)
        self.chains = {
            "accel": SensorChain(self.phys_errors["accel"], self.dt, self.decimation, rng, dynamics=dyn),
            "mag": SensorChain(self.phys_errors["mag"], self.dt, self.decimation, rng),
            "gyro": SensorChain(gyro_errors, self.dt, self.decimation, rng),
        }
        # Draws appended after the chains' (theirs are unchanged whatever these knobs are): the
        # drill string's axial magnetisation at the sensor, nT along the tool axis, one per run.
        #: the axial magnetic interference the magnetometer sees on top of the earth's field, nT
        self.mag_axial_interference_nT = float(s.sensor.mag.axial_interference_nT * rng.standard_normal())
        # The magnetometer reads the TRUE field (site_field: the model's plus its seeded errors),
        # while the model (self.xml, bha.xml) is built with the model's: set at run time (not
        # without field errors, where the XML's 9 digits stay, as before).
        #: the field MuJoCo's magnetometer reads, NED nT (``field_ned_nT``: the model's)
        self.true_field_ned_nT = self.field.true.ned_nT()
        if self.field.true is not self.field.field:
            self.model.opt.magnetic[:] = self.true_field_ned_nT
        self.sensor_delay_s = chain_delay_s(self.chains["accel"], dyn, self.dt)
        self.mag_delay_s = chain_delay_s(self.chains["mag"], None, self.dt)
        self.gyro_delay_s = chain_delay_s(self.chains["gyro"], None, self.dt)
        self.colored = (
            ColoredNoise(NoiseParams.from_dict(s.noise), self.sample_dt)
            if s.sensor.accel.colored_noise
            else None
        )
        d, q = self.data, self._q
        # Start in equilibrium: lateral sag and the axial spring pre-loaded by the weight on bit.
        if s.drive.mode == "prescribed":
            d.qvel[self._v["spin"]] = self._spin_command(0.0)
        elif s.drive.mode == "string":
            w0 = 2 * np.pi * s.drive.rpm / 60.0
            d.qvel[self._v["spin"]] = d.qvel[self._v["td_spin"]] = w0
            # The string starts wound up to the torque at that speed, the bit's and the viscous
            # drag of the collar's joint and bearing (no start-up transient), and the top drive's
            # integral term starts holding that torque (with ki = 0 there is none: P only).
            m = self.model
            drag = m.dof_damping[self._v["spin"]] + m.tendon_damping[m.tendon("bearing").id]
            torque = (
                drag * w0
                + self._t_dynamic
                + (self._t_static - self._t_dynamic) * np.exp(-w0 / s.bit.stribeck_speed_rps)
            )
            d.qpos[self._q["td_spin"]] = torque / s.drive.string_stiffness_Nm_per_rad
            self._td_integral = float(torque) if s.drive.top_drive_ki_Nm_per_rad > 0.0 else 0.0
            #: the commanded top-drive angle: the integral term is ki times the lag behind it
            self._td_ref = float(d.qpos[self._q["td_spin"]])
            self._td_integral0 = self._td_integral
        d.qpos[q["cu_spin"]] = np.deg2rad(s.sensor.stabilised_toolface_deg)
        # Static lateral sag of everything the carriage carries, toward the low side.
        m = self.model
        mass = m.body_subtreemass[m.body("carriage").id]
        g_hole = self._q_hole0.inv().apply([0.0, 0.0, s.site.g_mps2])
        d.qpos[q["lat_x"]] = mass * g_hole[0] / s.bha.lateral_stiffness_Npm
        d.qpos[q["lat_y"]] = mass * g_hole[1] / s.bha.lateral_stiffness_Npm
        d.qpos[q["axial"]] = mass * g_hole[2] / s.bha.axial_stiffness_Npm
        # Idle pads hang on their retract springs: the radial gravity component over the spring.
        theta = float(d.qpos[q["spin"]])
        for i, beta in enumerate(self._rib_beta):
            m_rib = m.body_subtreemass[m.body(f"rib{i}").id]
            g_radial = g_hole[0] * np.cos(theta + beta) + g_hole[1] * np.sin(theta + beta)
            k = max(s.ribs.retract_stiffness_Npm, 1e-9)
            d.qpos[q[f"rib{i}"]] = np.clip(m_rib * g_radial / k, 0.0, s.ribs.max_extension_mm * 1e-3)
        self._set_hole(self._q_hole0.as_quat(scalar_first=True))
        mujoco.mj_forward(self.model, d)
        self.t = 0.0
        self._cu_integral = 0.0
        dr = s.drilling
        self.borehole = Borehole(dr.start_md_m, np.deg2rad(s.hole.inc_deg), np.deg2rad(s.hole.azi_deg))
        self._inc_azi = (np.deg2rad(s.hole.inc_deg), turn_float(float(np.deg2rad(s.hole.azi_deg))))
        self._side = RevolutionMean(max_s=5.0)
        self.ribs.trim_rad = 0.0  # the adaptive lead learns again
        self._side_force = np.zeros(2)  # the revolution-mean side force on the tool, hole frame, N
        self._k_bit = np.zeros(2)  # the hole's curvature at the bit, hole frame, rad/m
        self.physics_time_s = 0.0  #: wall time spent inside MuJoCo (benchmarks: overhead ratio)

    def _spin_command(self, t: float) -> float:
        """The prescribed spin speed at time ``t``, rad/s: the spin column of :func:`_drive_columns`
        (the one formula, ``2 pi / 60 (rpm + swing sin(2 pi t / period))``) for one step at ``t``,
        plain Python (the simulator's start: numba not needed yet)."""
        out = np.zeros((1, self.model.nu))
        one, cols = np.zeros(1), self._drive_cols
        _drive_columns(t, one, 0.0, 0.0, self._drive_c, cols, np.empty(1), np.empty(1), out)
        return float(out[0, cols[0]])

    # -- controls -------------------------------------------------------------------------------
    def _controls(self, out: Array) -> None:
        """Controls for each physics step of the next block, written into ``out`` (steps, nu).

        The per-step columns come from compiled passes (:data:`drive_columns`, the pads'
        :data:`rssbench.sim.ribs.pad_profile`, :data:`retract_pads`) into the simulator's block
        buffers: the operations of the array expressions they replace, in their order (the same
        numbers, ``tests/test_sim_kernels.py``), without a dozen numpy calls and allocations."""
        s, qpos, a = self.scenario, self._qpos, self._act
        k_steps = out.shape[0]
        t, theta = self._t_buf[:k_steps], self._theta_buf[:k_steps]
        theta0 = float(qpos[self._q["spin"]])
        omega = float(self._qvel[self._v["spin"]])
        out[:] = 0.0
        if s.drive.mode == "string":
            # The top drive's PI speed controller: torque = kp (w_cmd - w) + ki * lag, the lag the
            # integral of the speed error (the commanded angle minus the top drive's, exact over
            # each block); MuJoCo's velocity actuator gives kp (ctrl - w), so the integral torque
            # rides on its command as integral / kp.
            dr = s.drive
            w_cmd = 2 * np.pi * dr.rpm / 60.0
            if dr.top_drive_ki_Nm_per_rad > 0.0:
                lag = self._td_ref - float(qpos[self._q["td_spin"]])
                self._td_integral = self._td_integral0 + dr.top_drive_ki_Nm_per_rad * lag
            out[:, a["top_drive"]] = w_cmd + self._td_integral / dr.top_drive_kp_Nms_per_rad
            self._td_ref += w_cmd * k_steps * self.dt
            # Stribeck: friction T_d + (T_s - T_d) exp(-|w| / w_s) while turning. The constraint
            # supplies T_s against the motion; this assisting torque takes the excess back off.
            excess = (self._t_static - self._t_dynamic) * (
                1.0 - np.exp(-abs(omega) / s.bit.stribeck_speed_rps)
            )
            out[:, a["bit_assist"]] = np.sign(omega) * excess
        # The steps' times and the collar's angle, extrapolated at the current speed; the spin
        # command (prescribed: _spin_command's formula; sliding: none); the bit's angle, the collar's or in
        # sliding the mud motor's turn on top of it (the collar stands still, the motor turns the
        # bit), drives the tri-cone mesh excitation: all of it in one compiled pass.
        steps = self._steps_dt[:k_steps]
        self._k_drive(self.t, steps, theta0, omega, self._drive_c, self._drive_cols, t, theta, out)
        # Roll-stabilised unit: MuJoCo's P-D servo plus an integral term here (per block), so
        # that the bearing drag of the spinning collar leaves no steady toolface offset.
        target = self._cu_target
        error = wrap_angle(float(target - qpos[self._q["cu_spin"]]))
        self._cu_integral += CU_INTEGRAL_GAIN * error * k_steps * self.dt
        out[:, a["cu_servo"]] = target + self._cu_integral
        pads = out[:, self._rib_cols]
        cmd: Array | Steer | None = None
        self._block_steer = None
        if self.rib_command is not None:
            cmd = self.rib_command(self.t, theta0 % (2 * np.pi), omega * 60 / (2 * np.pi))
        elif s.ribs.enabled and s.drive.mode != "sliding":
            cmd = self._schedule_steer
        if isinstance(cmd, Steer):
            self._time_pads(t, theta, omega, cmd, out=pads)
        elif cmd is not None:
            pads[:] = np.clip(cmd, 0.0, 1.0)
        # each pad's largest force in the block (into rib_forces_block); then a pad commanded to
        # zero is vented and pulled in
        self._k_retract(pads, -RETRACT_FRACTION, self.rib_forces_block)

    def _time_pads(self, t: Array, theta: Array, omega: float, cmd: Steer, out: Array | None = None) -> Array:
        """The pads for a steering command, timed from the true collar angle ``theta`` or, where a
        closed loop set ``toolface_estimate`` = ``(t, toolface, rate)``, from that estimate carried
        forward at its rate: a filter's toolface error then becomes a steering error. ``out``: an
        optional ``(K, 3)`` array to write them into (:meth:`RibTiming.forces`)."""
        est = self.toolface_estimate
        self._block_steer, self._block_tf_offset = cmd, 0.0
        if cmd.target_tf_deg != self._target_deg:  # the same command block after block: kept
            self._target_deg, self._target_rad = cmd.target_tf_deg, np.deg2rad(cmd.target_tf_deg)
        self._block_target_rad = self._target_rad
        if est is not None:
            t_est, tf_est, rate_est = est
            seen = tf_est + rate_est * (t - t_est)
            self._block_tf_offset = wrap_angle(float(seen[0] - theta[0]))
            theta, omega = seen, rate_est
        return self.ribs.forces(t, theta, omega, self._block_target_rad, cmd.ratio, out=out)

    # -- stepping -------------------------------------------------------------------------------
    def chunks(
        self,
        duration_s: float | None = None,
        chunk_s: float = 10.0,
        progress: Callable[[float], None] | None = None,
    ) -> Iterator[SensorStream]:
        """Simulate ``duration_s`` (default: the scenario's, rounded to whole samples) and yield
        it in chunks of about ``chunk_s`` (whole control blocks: chunking never changes the numbers)."""
        s, m, K = self.scenario, self.model, self.decimation
        duration = s.duration_s if duration_s is None else duration_s
        total = round(duration / self.sample_dt)
        if total < 1:
            raise InputError(
                f"duration_s = {duration!r} is shorter than one sample interval ({self.sample_dt:g} s)"
            )
        g = self._grain_samples
        per_chunk = max(1, round(chunk_s / (self.sample_dt * g))) * g
        self._bind_kernels()
        done = 0
        while done < total:
            n = min(per_chunk, total - done)
            steps = n * K
            sens = np.empty((steps, m.nsensordata))
            states = np.empty((steps + 1, self._nstate))  # row 0: the state before the chunk
            ctrl = np.empty((steps, m.nu))
            hole = np.empty((steps, HOLE_COLS))
            mujoco.mj_getState(m, self.data, states[0], self._spec)
            for k0 in range(0, steps, self.block_steps):
                k1 = min(k0 + self.block_steps, steps)
                self._step_block(sens[k0:k1], states[k0 + 1 : k1 + 1], ctrl[k0:k1], hole[k0:k1])
            v_next = self._site_velocity_now()
            # A sensor reading of step k describes the state *before* that step: row k of
            # ``states``. A sample is the reading of the last step of its decimation group.
            pick = slice(K - 1, steps, K)
            seen = states[:-1][pick]
            a = self._act
            yield self._assemble(
                sens,
                v_next,
                seen[:, 0],
                seen[:, self._qpos_slice],
                seen[:, self._qvel_slice],
                ctrl[pick, a["rib0"] : a["rib2"] + 1],
                ctrl[pick, a["bit_axial"]],
                hole,
            )
            done += n
            if progress is not None:
                progress(n * self.sample_dt)

    def _step_block(self, sens_out: Array, state_out: Array, ctrl: Array, hole_out: Array) -> None:
        """One control block: controls for each step from the current state, then MuJoCo's
        rollout (a C loop over ``mj_step``) from the current full state, warm start included;
        then the bit drills the block's length (:meth:`_drill`), which re-poses the hole."""
        m, d = self.model, self.data
        self._controls(ctrl)
        mujoco.mj_getState(m, d, self._state0, self._spec)
        theta0 = float(self._state0[self._spin_col])  # d.qpos of the spin joint
        # skip_checks: the wrapper's argument checks cost about 70 us a block (7% of a run); the
        # arrays are this simulator's own, and must be C-contiguous for rollout to write into them
        if not (sens_out.flags.c_contiguous and state_out.flags.c_contiguous and ctrl.flags.c_contiguous):
            raise ValueError("_step_block: rollout's output and control arrays must be C-contiguous")
        # rollout resets what its state spec leaves out, the hole's mocap pose among it: the pose
        # goes in with the controls, on every step
        k = ctrl.shape[0]
        control = self._control_buf[:k]
        control[:, : m.nu] = ctrl
        control[:, m.nu :] = self._hole_quat  # d.mocap_quat of the hole (_set_hole)
        self._warm[0] = self._qacc_warmstart
        t0 = time.perf_counter()
        self._rollout.rollout(
            self._models,
            self._datas,
            self._state0_rows,
            control[None],
            control_spec=self._control_spec,
            initial_warmstart=self._warm,
            state=state_out[None],
            sensordata=sens_out[None],
            nstep=k,
            skip_checks=True,
        )
        self.physics_time_s += time.perf_counter() - t0
        self._check_diverged(state_out)
        mujoco.mj_setState(m, d, state_out[-1], self._spec)
        self._mocap_quat[self._hole_mocap] = control[-1, m.nu :]
        self._qacc_warmstart[:] = self._qacc  # the last accelerations rollout left: the next warm start
        self._drill(sens_out, state_out, theta0, hole_out)
        self.t += k * self.dt

    def _set_hole(self, q: Array) -> None:
        """Pose the hole body (MuJoCo's mocap) at ``q``, the scalar-first quaternion of ``C_nb`` of
        the hole frame (closed-form quaternion algebra: this runs every control block)."""
        self._hole_quat = q if q[0] >= 0 else -q
        self.data.mocap_quat[self._hole_mocap] = self._hole_quat
        self._earth_hole = rotate_to_frame(self._hole_quat, self._w_ie_n)  # the earth rate, hole axes

    def _drill(self, sens: Array, states: Array, theta0: float, hole_out: Array) -> None:
        """After a control block: record the hole each step saw, measure the pads' side force,
        drill the bit ahead by the block's length at the steering model's curvature and re-pose
        the hole to its tangent at the sensor's new depth (``rssbench.sim.borehole``).

        ``hole_out`` (steps, ``HOLE_COLS``) gets, per physics step: the hole's quaternion, the
        rate of the hole frame (the earth rate plus the hole's own turning over this block, in
        hole axes: what a gyro on the tool sees besides the collar's spin), the sensor's measured
        depth, the hole's inclination and azimuth there, the revolution-mean side force on the
        tool (hole frame) and the dogleg severity the bit is drilling.
        """
        k = sens.shape[0]
        h = k * self.dt
        s = self.scenario
        quat_old, earth_old = self._hole_quat, self._earth_hole
        md_sensor = self.borehole.bit_md_m - s.sensor.distance_behind_bit_m
        # The wall's reaction to each pad: toward theta + beta + pi, theta the collar's angle
        # before the step that the touch sensor reports.
        spin = self._spin_col
        theta = self._drill_theta[:k]
        theta[0] = theta0
        theta[1:] = states[:-1, spin]
        touch = sens[:, self._touch_cols : self._touch_cols + 3]
        # sum_i N_i [cos, sin](theta + beta_i), by the angle sums: two sines and cosines a step.
        # numpy's, not a compiled pass: ``@`` sums in BLAS's order, which a loop does not repeat,
        # and the closed loop grows an ulp here to 4e-9 of the wall force in 10 s (controller-step)
        c, sn = np.cos(theta, out=self._drill_cos[:k]), np.sin(theta, out=self._drill_sin[:k])
        tc, ts = touch @ self._cos_beta, touch @ self._sin_beta
        impulse = (-self.dt * float(c @ tc - sn @ ts), -self.dt * float(sn @ tc + c @ ts))
        turn = float(states[-1, spin]) - theta0
        self._side_force = self._side.add(impulse, h, turn)
        fx, fy = float(self._side_force[0]), float(self._side_force[1])
        cmd = self._block_steer
        if cmd is not None and cmd.ratio > 0 and math.hypot(fx, fy) > 0.1 * self.steering.side_force_at_max_N:
            # the tool's own view of its pad forces: referred to the toolface it times them by
            measured = float(np.arctan2(fy, fx)) + self._block_tf_offset
            self.ribs.learn(measured, self._block_target_rad, h)
        self._k_bit = self.steering.curvature(self._side_force)
        w_hole = 0.0
        if self._rop_mps > 0.0:
            self.borehole.drill(self._rop_mps * h, self._k_bit)
            self.borehole.prune(md_sensor - 1.0)
            inc, azi = self.borehole.attitude_at(self.borehole.bit_md_m - s.sensor.distance_behind_bit_m)
            q_new = quat_of_hole(inc, azi)
            w_hole = quat_rotvec_between(quat_old, q_new) / h
            self._set_hole(q_new)
            inc_azi_new = (inc, azi)
        else:
            inc_azi_new = self._inc_azi
        # one row, every step's, but for the depth: md_sensor + rop dt arange(k)
        row = self._hole_row
        row[0:4] = quat_old
        row[4:7] = earth_old + w_hole
        row[8:10] = self._inc_azi
        row[10], row[11] = fx, fy
        row[12] = math.degrees(math.hypot(self._k_bit[0], self._k_bit[1])) * 30.0
        self._k_fill(hole_out, row, md_sensor, self._md_steps[:k], 7)
        self._inc_azi = inc_azi_new

    def _check_diverged(self, states: Array) -> None:
        """Stop with one line when the physics diverged in this block: a non-finite state; time
        that does not advance (MuJoCo resets a simulation it finds unstable, and its clock with
        it: the "time-order" error a stream reader would give later); the collar far outside its
        hole (10 clearances beyond the wall) or spinning at 10 times the drive's speed (at least
        1000 r/min). The line names the scenario, the time and the likely parameter: the spring
        that is stiffest for the physics step.

        Every block gets one compiled pass (:data:`block_ok`); only one that fails it gets the
        step-by-step look (:meth:`_diverged`), which says where and why."""
        lat_x, lat_y, spin_v = self._check_cols
        if not self._k_ok(states, self.t, lat_x, lat_y, spin_v, self._far_m, self._fast_rpm):
            self._diverged(states)

    def _diverged(self, states: Array) -> None:
        """:meth:`_check_diverged`, step by step: raises where the block diverged."""
        s = self.scenario
        t = states[:, 0]
        what, first = None, 0

        def at(bad: Array) -> int:
            return int(np.flatnonzero(bad)[0])

        finite = np.all(np.isfinite(states), axis=1)
        advancing = np.diff(np.concatenate([[self.t], t])) > 0.0
        if not np.all(finite):
            what, first = "the state became NaN or infinite", at(~finite)
        elif not np.all(advancing):
            what, first = "MuJoCo found it unstable and reset it", at(~advancing)
        else:
            qpos, qvel = states[:, self._qpos_slice], states[:, self._qvel_slice]
            lateral = np.hypot(qpos[:, self._q["lat_x"]], qpos[:, self._q["lat_y"]])
            rpm = np.abs(qvel[:, self._v["spin"]]) * 60.0 / (2 * np.pi)
            far, fast = lateral > self._far_m, rpm > self._fast_rpm  # the limits block_ok checks
            if np.any(far):
                first = at(far)
                off, mm = lateral[first], self._clearance_m * 1e3
                what = f"the collar {off:.3g} m off the hole's axis (clearance {mm:.0f} mm)"
            elif np.any(fast):
                first = at(fast)
                what = f"the collar spinning at {rpm[first]:.3g} r/min (drive.rpm = {s.drive.rpm:g})"
        if what is None:
            return
        name, wdt = self.stiffest_spring()
        when = self.t + (first + 1) * self.dt
        raise InputError(
            f"{s.name}: the simulation diverged near t = {when:.3f} s: {what}; likely {name} too stiff "
            f"for sensor.physics_rate_hz = {s.sensor.physics_rate_hz:g} (omega dt = {wdt:.2g}, "
            "expected well under 2): lower it or raise the physics rate"
        )

    def stiffest_spring(self) -> tuple[str, float]:
        """The scenario's spring with the largest ``omega dt`` (``omega = sqrt(k / inertia)``
        against the physics step; an undamped explicit step is unstable above 2): its key and
        that number. The masses are the model's: the collar's and the BHA's polar inertia (with a
        third of the pipe's in string mode). The pads' stroke stops are not listed: their time
        constant is 2 dt whatever the rate (``bha_model``), omega dt about 0.5."""
        s, m = self.scenario, self.model
        mass = float(m.body_subtreemass[1]) if m.nbody > 1 else 1.0
        springs = {
            "bha.lateral_stiffness_Npm": s.bha.lateral_stiffness_Npm / mass,
            "bha.axial_stiffness_Npm": s.bha.axial_stiffness_Npm / mass,
        }
        if s.drive.mode == "string":
            k_string = s.drive.string_stiffness_Nm_per_rad
            j_collar = s.bha.bha_inertia_kgm2 + s.drive.pipe_inertia_kgm2 / 3.0  # as _configure_drive
            springs["drive.string_stiffness_Nm_per_rad"] = k_string / j_collar
        name = max(springs, key=springs.get)
        return name, float(np.sqrt(springs[name]) * self.dt)

    def _site_velocity_now(self) -> Array:
        """World-frame velocity of the sensor site in the current state (one ``mj_forward``;
        the warm start the next block uses is left as it was)."""
        m, d = self.model, self.data
        warm = d.qacc_warmstart.copy()
        mujoco.mj_forward(m, d)
        v = d.sensordata[self._vel_cols].copy()
        d.qacc_warmstart[:] = warm
        return v

    def _specific_force(self, sens: Array, v_next: Array) -> Array:
        """Site-frame specific force of every physics step from the site's velocity change
        (the acceleration the integrator applied during that step)."""
        vel = sens[:, self._vel_cols]  # the velocity differences, step to step (np.diff)
        a_world = np.empty(vel.shape)
        np.subtract(vel[1:], vel[:-1], out=a_world[:-1])
        np.subtract(v_next, vel[-1], out=a_world[-1])
        a_world /= self.dt
        site = Rotation.from_quat(sens[:, self._quat_cols], scalar_first=True)
        return site.inv().apply(a_world - self._gravity[None, :])

    def _assemble(self, sens, v_next, t, qpos, qvel, ribs_cmd, wob, hole) -> SensorStream:
        s, q = self.scenario, self._q
        n = qpos.shape[0]
        angle_phys = sens[:, self._angle_col]
        g_phys = -self._specific_force(sens, v_next)  # specific force -> gravity convention
        # The earth rate and the hole's own turning (MuJoCo moves the hole as a mocap body, which
        # its gyro does not see) in the sensor frame: R_z(angle)^T applied to the hole-frame vector.
        c, sn = np.cos(angle_phys), np.sin(angle_phys)
        wh = hole[:, 4:7]
        mag_in = sens[:, self._mag_cols]
        sag = np.deg2rad(s.sensor.sag_deg)
        if sag > 0.0:
            # BHA sag: the collar bends under its weight, and at the sensor its axis is tilted
            # toward the hole's low side by sigma = sag sin(inc) (ISCWSA SAG's weight): the tool
            # frame is C_hole Ry(-sigma) Rz(angle), turned about the hole frame's y axis (x is the
            # high side), so that the tool's inclination is the hole's less sigma, its azimuth and
            # toolface the hole's. The tilt stays on the low side while the collar turns (the
            # collar turns through its bent shape), so it is not a fixed rotation in the collar: a
            # vector v in MuJoCo's sensor frame C_hole Rz(angle) reads Rz^T Ry(sigma) Rz v. The
            # gyro sees the hole's rate in the tilted frame, Ry(sigma) w_hole, plus the spin about
            # the tool's own axis, plus the sag's change with the inclination (-d sigma/dt about y).
            sigma = sag * np.sin(hole[:, 8])
            cs, ss = np.cos(sigma), np.sin(sigma)

            def tilt(v: Array) -> Array:
                ux, uy = c * v[:, 0] - sn * v[:, 1], sn * v[:, 0] + c * v[:, 1]  # Rz v
                wx, wz = cs * ux + ss * v[:, 2], -ss * ux + cs * v[:, 2]  # Ry(sigma) Rz v
                return np.column_stack([c * wx + sn * uy, -sn * wx + c * uy, wz])  # Rz^T ...

            g_phys, mag_in = tilt(g_phys), tilt(mag_in)
            wh = np.column_stack([cs * wh[:, 0] + ss * wh[:, 2], wh[:, 1], -ss * wh[:, 0] + cs * wh[:, 2]])
            if self._rop_mps > 0.0:
                # the hole's own build rate: its rate about y less the earth rate's share
                earth_h = Rotation.from_quat(hole[:, 0:4], scalar_first=True).inv().apply(self._w_ie_n)
                wh[:, 1] -= sag * np.cos(hole[:, 8]) * (hole[:, 5] - earth_h[:, 1])
        earth = np.column_stack([c * wh[:, 0] + sn * wh[:, 1], -sn * wh[:, 0] + c * wh[:, 1], wh[:, 2]])
        if self.mag_axial_interference_nT != 0.0:
            # the drill string's magnetisation: a field along the tool axis, before the sensor's errors
            mag_in = mag_in + np.array([0.0, 0.0, self.mag_axial_interference_nT])
        accel, sat_a = self.chains["accel"].process(g_phys)
        mag, sat_m = self.chains["mag"].process(mag_in)
        gyro, sat_g = self.chains["gyro"].process(sens[:, self._gyro_cols] + earth)
        rpm = qvel[:, self._v["spin"]] * 60.0 / (2 * np.pi)
        if self.colored is not None:
            for i in range(n):
                accel[i] += self.colored.step(float(t[i]), float(rpm[i]))
        angle = qpos[:, q[self._angle_joint]]
        hole = hole[self.decimation - 1 :: self.decimation]  # the samples' rows, as ``seen``
        rot = Rotation.from_quat(hole[:, 0:4], scalar_first=True)
        tool_inc = hole[:, 8].copy()
        if sag > 0.0:  # the truth is the TOOL's attitude (what a filter estimates): sagged
            sigma_s = sag * np.sin(hole[:, 8])
            rot = rot * Rotation.from_euler("y", -sigma_s[:, None])
            tool_inc -= sigma_s
        rot = rot * Rotation.from_euler("z", angle[:, None])
        q_nb = rot.as_quat(scalar_first=True)
        q_nb *= np.where(q_nb[:, :1] < 0.0, -1.0, 1.0)
        # Wall-contact force: the mean over the sample interval (impulse / time) of all touches.
        touch = sens.reshape(n, self.decimation, -1)[:, :, self._touch_all].sum(axis=2).mean(axis=1)
        extra = {
            "true_rpm": rpm,
            "true_wob_N": wob,
            "true_wall_force_N": touch,
            "true_lateral_x_mm": qpos[:, q["lat_x"]] * 1e3,
            "true_lateral_y_mm": qpos[:, q["lat_y"]] * 1e3,
            "saturated": (sat_a | sat_m | sat_g).astype(np.float64),
            "true_md_m": hole[:, 7],
            "true_side_force_N": np.hypot(hole[:, 10], hole[:, 11]),
            "true_side_force_tf_deg": turn_angle(np.rad2deg(np.arctan2(hole[:, 11], hole[:, 10])), 360.0),
            "true_bit_dls_deg_per_30m": hole[:, 12],
            # the hole's own attitude at the sensor (what a survey should report); the truth
            # columns are the tool's, sagged from it by sensor.sag_deg x sin(inc)
            "true_hole_inc_deg": np.rad2deg(hole[:, 8]),
            "true_hole_azi_deg": np.rad2deg(hole[:, 9]),
        }
        for i in range(3):
            extra[f"true_rib{i}_ext_mm"] = qpos[:, q[f"rib{i}"]] * 1e3
            extra[f"rib{i}_cmd"] = ribs_cmd[:, i]
        truth = Truth(
            q_nb=q_nb,
            inc_rad=tool_inc,
            azi_rad=hole[:, 9].copy(),
            tf_rad=turn_angle(angle),
            extra=extra,
        )
        return SensorStream(
            t_s=t, accel_mps2=accel, mag_nT=mag, gyro_rps=gyro, rpm=rpm, truth=truth, meta=self.meta()
        )

    def meta(self) -> dict:
        s, f = self.scenario, self.field.field
        return {
            "source": "rssbench sim (MuJoCo)",
            "scenario": s.name,
            "seed": s.seed,
            "dt_s": self.sample_dt,
            "sample_rate_hz": s.sensor.sample_rate_hz,
            "physics_rate_hz": s.sensor.physics_rate_hz,
            "mounting": s.sensor.mounting,
            "radial_offset_m": s.sensor.radial_offset_m,
            "g_mps2": s.site.g_mps2,
            "latitude_deg": s.site.latitude_deg,
            "declination_deg": f.declination_deg,
            "dip_deg": f.dip_deg,
            "total_field_nT": f.total_nT,
            "field_source": self.field.source,
            # the field at the tool, which the magnetometer reads: the model's above (what a user is
            # handed) plus site.field_uncertainty's seeded errors; not for the filters
            "true_total_field_nT": self.field.true.total_nT,
            "true_dip_deg": self.field.true.dip_deg,
            "true_declination_deg": self.field.true.declination_deg,
            "field_uncertainty": s.site.field_uncertainty,
            # the drill string's axial magnetisation drawn for this run (nT along the tool axis),
            # and the BHA sag (the tool axis tilts sag_deg x sin(inc) toward the low side)
            "true_axial_interference_nT": self.mag_axial_interference_nT,
            "sag_deg": s.sensor.sag_deg,
            # whether the paper's colored-noise model is in the accelerometer (filters that model
            # it, like paper-ukf, switch their copy of it on or off accordingly)
            "paper_noise_model": bool(s.sensor.accel.colored_noise),
            # low-frequency group delay of each chain (the accelerometer's quartz dynamics, every
            # chain's anti-alias filter): the sensors report the motion this much late; the truth
            # is at the time stamp
            "sensor_delay_s": self.sensor_delay_s,
            "mag_delay_s": self.mag_delay_s,
            "gyro_delay_s": self.gyro_delay_s,
            # the sensors' full-scale ranges: a reading at its limit is saturated
            "accel_range_mps2": s.sensor.accel.range_mps2,
            "mag_range_nT": s.sensor.mag.range_nT,
            "gyro_range_rps": s.sensor.gyro.range_rps,
            # the accelerometer's bias, 1-sigma (the class of the sensor, not this run's draw)
            "accel_bias_mps2": s.sensor.accel.bias_mps2,
            # the magnetometer's hard iron, 1-sigma per axis: its bias and the drill string's
            # axial magnetisation in quadrature
            "mag_bias_nT": float(np.hypot(s.sensor.mag.bias_nT, s.sensor.mag.axial_interference_nT)),
        }

    def simulate(self, duration_s: float | None = None) -> SensorStream:
        """The whole run as one stream (for short runs; long ones: iterate :meth:`chunks`)."""
        parts = list(self.chunks(duration_s))
        return concatenate(parts)


def concatenate(parts: list[SensorStream]) -> SensorStream:
    """Join consecutive chunks into one stream."""
    if not parts:
        raise InputError("no samples: duration shorter than one sample interval")
    cat = lambda xs: np.concatenate(xs, axis=0)  # noqa: E731
    tr = [p.truth for p in parts]
    truth = Truth(
        q_nb=cat([x.q_nb for x in tr]),
        inc_rad=cat([x.inc_rad for x in tr]),
        azi_rad=cat([x.azi_rad for x in tr]),
        tf_rad=cat([x.tf_rad for x in tr]),
        extra={k: cat([x.extra[k] for x in tr]) for k in tr[0].extra},
    )
    return SensorStream(
        t_s=cat([p.t_s for p in parts]),
        accel_mps2=cat([p.accel_mps2 for p in parts]),
        mag_nT=cat([p.mag_nT for p in parts]),
        gyro_rps=cat([p.gyro_rps for p in parts]),
        rpm=cat([p.rpm for p in parts]),
        truth=truth,
        meta=parts[0].meta,
    )
