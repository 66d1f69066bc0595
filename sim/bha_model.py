"""The MJCF model of the push-the-bit steering unit, generated from a scenario.

World frame = NED (x north, y east, z down), so gravity is ``+g`` on z and MuJoCo's
``magnetometer`` reads the NED field directly. Kinematic tree::

    world
    ├── hole            mocap, C_nb = Rz(A) Ry(I): z along the hole axis downhole, x to the high side;
    │   │               re-posed each control block to the hole's tangent at the sensor's depth as
    │   │               the bit drills (rssbench.sim.borehole); geoms: a ring of wall planes (contact)
    │   └── carriage    slide x, slide y (lateral, BHA bending spring), slide z (axial, bit-rock spring)
    │       ├── collar  hinge z (rotation; armature = the lumped BHA inertia), the strapdown sensor site
    │       │   └── rib0, rib1, rib2   radial slides at 0/120/240 deg, hydraulic position servos
    │       └── control_unit  hinge z, servo held at a toolface (roll-stabilised sensor site),
    │                         coupled to the collar by a bearing-drag tendon
    └── top_drive       hinge z, velocity servo; the drill string is a torsional spring-damper
                        tendon between top drive and collar (string mode)

A hinge angle about the hole axis *is* the toolface of its body (hole x = high side), so the
sensor attitude is exactly ``Rz(A) Ry(I) Rz(theta)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from rssbench.sim.scenario import Scenario

INCH = 0.0254
N_WALL = 16
RIB_POSITIONS_DEG = (0.0, 120.0, 240.0)
#: an idle pad's valve vents to the annulus: a small net pressure pulls it in (fraction of full force)
RETRACT_FRACTION = 0.25


@dataclass(frozen=True)
class BhaDimensions:
    hole_radius_m: float
    collar_radius_m: float
    collar_inner_radius_m: float
    length_m: float
    collar_mass_kg: float
    collar_axial_inertia_kgm2: float
    collar_lateral_inertia_kgm2: float
    armature_kgm2: float
    rib_z_m: float
    sensor_z_m: float

    @property
    def clearance_m(self) -> float:
        return self.hole_radius_m - self.collar_radius_m


def dimensions(s: Scenario) -> BhaDimensions:
    """Masses and inertias of the hollow steel collar and where the ribs and sensors sit."""
    ro = 0.5 * s.bha.collar_od_in * INCH
    ri = 0.5 * s.bha.collar_id_in * INCH
    length = s.bha.length_m
    mass = np.pi * (ro**2 - ri**2) * length * s.bha.density_kgpm3
    j_axial = 0.5 * mass * (ro**2 + ri**2)
    j_lateral = mass * (3.0 * (ro**2 + ri**2) + length**2) / 12.0
    return BhaDimensions(
        hole_radius_m=0.5 * s.hole.diameter_in * INCH,
        collar_radius_m=ro,
        collar_inner_radius_m=ri,
        length_m=length,
        collar_mass_kg=mass,
        collar_axial_inertia_kgm2=j_axial,
        collar_lateral_inertia_kgm2=j_lateral,
        armature_kgm2=max(s.bha.bha_inertia_kgm2 - j_axial, 0.0),
        rib_z_m=0.5 * length - min(0.4, 0.3 * length),  # rib pads just behind the bit
        sensor_z_m=0.5 * length - s.sensor.distance_behind_bit_m,
    )


def _f(x: float) -> str:
    return f"{x:.9g}"


def _v(v) -> str:
    return " ".join(_f(float(x)) for x in v)


def hole_quat(s: Scenario) -> np.ndarray:
    """``Rz(A) Ry(I)`` as a MuJoCo (scalar-first) quaternion."""
    q = Rotation.from_euler("ZY", np.deg2rad([s.hole.azi_deg, s.hole.inc_deg])).as_quat(scalar_first=True)
    return q if q[0] >= 0 else -q


def build_mjcf(s: Scenario, field_ned_nT: np.ndarray) -> str:
    """The MJCF text of the model for scenario ``s``, with the site's field in nT."""
    d = dimensions(s)
    dt = 1.0 / s.sensor.physics_rate_hz
    ro, rh, half = d.collar_radius_m, d.hole_radius_m, 0.5 * d.length_m
    ext = s.ribs.max_extension_mm * 1e-3
    wall_half_len = half + 0.3
    half_chord = rh * np.tan(np.pi / N_WALL)
    wall = []
    for k in range(N_WALL):
        a = 2 * np.pi * k / N_WALL
        # A plane's normal is its local z: point it at the hole axis. Planes are infinite, so
        # the ring is a convex polygonal tube that the BHA (always inside it) touches from within.
        rot = Rotation.from_euler("ZY", [a, -np.pi / 2])  # Rz(a) Ry(-pi/2): local z -> inward
        q = rot.as_quat(scalar_first=True)
        wall.append(
            f'      <geom name="wall{k}" class="wall" pos="{_v([rh * np.cos(a), rh * np.sin(a), 0.0])}" '
            f'quat="{_v(q)}" size="{_v([wall_half_len, half_chord, 0.01])}"/>'
        )
    rib_thick, rib_width, rib_len = 0.02, 0.05, 0.25
    ribs = []
    for i, beta in enumerate(np.deg2rad(RIB_POSITIONS_DEG)):
        c, sn = np.cos(beta), np.sin(beta)
        # Retracted, the pad's outer face is flush with the collar OD.
        r0 = ro - 0.5 * rib_thick
        q = Rotation.from_euler("z", beta).as_quat(scalar_first=True)
        ribs.append(
            f"""        <body name="rib{i}" pos="{_v([r0 * c, r0 * sn, d.rib_z_m])}" quat="{_v(q)}">
          <joint name="rib{i}" class="rib"/>
          <geom name="rib{i}" class="rib" size="{_v([0.5 * rib_thick, 0.5 * rib_width, 0.5 * rib_len])}"/>
          <site name="rib{i}_touch" type="box" rgba="0 0 0 0" size="{_v([0.5 * rib_thick + 0.005, 0.5 * rib_width + 0.002, 0.5 * rib_len + 0.002])}"/>
        </body>"""
        )
    r_s = s.sensor.radial_offset_m
    wob = s.bit.wob_kN * 1e3
    k_ax = s.bha.axial_stiffness_Npm
    td_mode = s.drive.mode == "string"
    string_k = s.drive.string_stiffness_Nm_per_rad if td_mode else 0.0
    string_c = s.drive.string_damping_Nms_per_rad if td_mode else 0.0
    kv_spin = s.bha.bha_inertia_kgm2 * 200.0
    g = s.site.g_mps2
    return f"""<mujoco model="rss_bha">
  <!-- Generated by rssbench.sim.bha_model from scenario {s.name!r}; world frame is NED. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(dt)}" gravity="0 0 {_f(g)}" magnetic="{_v(field_ned_nT)}" integrator="implicitfast"
          cone="pyramidal">
    <!-- no mesh here, so the bounding-volume midphase only costs time: 9% of a step, same results -->
    <flag midphase="disable"/>
  </option>
  <size memory="4M"/>
  <visual><global offwidth="1280" offheight="720"/></visual>
  <default>
    <default class="wall">
      <geom type="plane" contype="1" conaffinity="2" friction="{_f(s.bha.wall_friction)}" rgba="0.55 0.45 0.35 0.25"
            solref="0.004 1" solimp="0.9 0.95 0.001"/>
    </default>
    <default class="steel">
      <geom contype="2" conaffinity="1" friction="{_f(s.bha.wall_friction)}" rgba="0.7 0.72 0.76 1" density="0"
            solref="0.004 1" solimp="0.9 0.95 0.001"/>
    </default>
    <default class="rib">
      <!-- The stroke stop is hard: its time constant the shortest the step holds (2 dt, MuJoCo's
           safe minimum), impedance 0.99 (a pad held out at 20 kN overruns it by 0.01 mm; it was
           4 mm). armature: the moving mass of piston and the fluid it drives through its
           restrictor, 100 kg and at least 5 damping x dt: the hydraulic damping, integrated
           implicitly while the constraints see the explicit mass, would otherwise set a pad
           ringing on its stop or chattering on the wall (1 mm at 22 kN on a stiff collar). -->
      <joint type="slide" axis="1 0 0" range="0 {_f(ext)}" damping="{_f(s.ribs.damping_Nspm)}"
             armature="{_f(max(100.0, 5.0 * s.ribs.damping_Nspm * dt))}" stiffness="{_f(s.ribs.retract_stiffness_Npm)}"
             solreflimit="{_f(2.0 * dt)} 1" solimplimit="0.99 0.99 0.001"/>
      <geom type="box" contype="2" conaffinity="1" friction="{_f(s.bha.wall_friction)}" mass="5"
            rgba="0.95 0.55 0.1 1" solref="0.004 1" solimp="0.9 0.95 0.001"/>
      <motor ctrlrange="-{_f(RETRACT_FRACTION)} 1" gear="{_f(s.ribs.force_kN * 1e3)}"/>
    </default>
    <site type="sphere" size="0.01" rgba="0.1 0.6 1 1"/>
  </default>
  <worldbody>
    <light name="top" pos="0 0 -6" dir="0 0 1"/>
    <body name="hole" mocap="true" quat="{_v(hole_quat(s))}">
{chr(10).join(wall)}
      <body name="carriage">
        <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <joint name="lat_x" type="slide" axis="1 0 0" stiffness="{_f(s.bha.lateral_stiffness_Npm)}"
               damping="{_f(s.bha.lateral_damping_Nspm)}"/>
        <joint name="lat_y" type="slide" axis="0 1 0" stiffness="{_f(s.bha.lateral_stiffness_Npm)}"
               damping="{_f(s.bha.lateral_damping_Nspm)}"/>
        <joint name="axial" type="slide" axis="0 0 1" stiffness="{_f(k_ax)}" damping="{_f(s.bha.axial_damping_Nspm)}"
               springref="{_f(-wob / k_ax)}"/>
        <body name="collar">
          <inertial pos="0 0 0" mass="{_f(d.collar_mass_kg)}"
                    diaginertia="{_v([d.collar_lateral_inertia_kgm2, d.collar_lateral_inertia_kgm2, d.collar_axial_inertia_kgm2])}"/>
          <joint name="spin" type="hinge" axis="0 0 1" armature="{_f(d.armature_kgm2)}" damping="1"/>
          <geom name="collar" class="steel" type="capsule" size="{_f(ro)} {_f(half - ro)}"/>
          <geom name="bit" type="cylinder" size="{_f(rh * 0.98)} 0.08" pos="0 0 {_f(half + 0.08)}" contype="0"
                conaffinity="0" rgba="0.3 0.3 0.3 1" density="0"/>
          <geom name="highside_mark" type="box" size="0.004 0.01 0.2" pos="{_f(ro)} 0 {_f(-0.25 * half)}" contype="0"
                conaffinity="0" rgba="1 0 0 1" density="0"/>
          <site name="collar_touch" type="cylinder" size="{_f(ro + 0.004)} {_f(half)}" rgba="0 0 0 0"/>
          <site name="imu_strapdown" pos="{_v([r_s, 0.0, d.sensor_z_m])}"/>
{chr(10).join(ribs)}
        </body>
        <body name="control_unit" pos="0 0 {_f(d.sensor_z_m)}">
          <inertial pos="0 0 0" mass="15" diaginertia="0.5 0.5 0.1"/>
          <joint name="cu_spin" type="hinge" axis="0 0 1" damping="0.1"/>
          <geom name="control_unit" type="cylinder" size="{_f(min(0.9 * d.collar_inner_radius_m, 0.03))} 0.3" contype="0"
                conaffinity="0" rgba="0.2 0.5 0.9 1" density="0"/>
          <site name="imu_stabilised" pos="{_v([r_s, 0.0, 0.0])}"/>
        </body>
      </body>
    </body>
    <body name="top_drive" pos="0 0 -3">
      <inertial pos="0 0 0" mass="50" diaginertia="1 1 1"/>
      <joint name="td_spin" type="hinge" axis="0 0 1"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="string" stiffness="{_f(string_k)}" damping="{_f(string_c)}" springlength="0">
      <joint joint="spin" coef="1"/>
      <joint joint="td_spin" coef="-1"/>
    </fixed>
    <fixed name="bearing" damping="2">
      <joint joint="spin" coef="1"/>
      <joint joint="cu_spin" coef="-1"/>
    </fixed>
  </tendon>
  <actuator>
    <velocity name="spin_drive" joint="spin" kv="{_f(kv_spin)}"/>
    <!-- the top drive's PI speed controller: its proportional part; the integral torque is added
         to the command by the simulator, per control block (rssbench.sim.mujoco_sim) -->
    <velocity name="top_drive" joint="td_spin" kv="{_f(s.drive.top_drive_kp_Nms_per_rad)}"/>
    <motor name="bit_assist" joint="spin" ctrlrange="-1e6 1e6"/>
    <motor name="bit_axial" joint="axial" ctrlrange="-1e7 1e7"/>
    <motor name="bit_lat_x" joint="lat_x" ctrlrange="-1e7 1e7"/>
    <motor name="bit_lat_y" joint="lat_y" ctrlrange="-1e7 1e7"/>
    <position name="cu_servo" joint="cu_spin" kp="2000" kv="20"/>
    <motor name="rib0" joint="rib0" class="rib"/>
    <motor name="rib1" joint="rib1" class="rib"/>
    <motor name="rib2" joint="rib2" class="rib"/>
  </actuator>
  <sensor>
    <accelerometer name="accel_strapdown" site="imu_strapdown"/>
    <magnetometer name="mag_strapdown" site="imu_strapdown"/>
    <gyro name="gyro_strapdown" site="imu_strapdown"/>
    <accelerometer name="accel_stabilised" site="imu_stabilised"/>
    <magnetometer name="mag_stabilised" site="imu_stabilised"/>
    <gyro name="gyro_stabilised" site="imu_stabilised"/>
    <touch name="touch_collar" site="collar_touch"/>
    <touch name="touch_rib0" site="rib0_touch"/>
    <touch name="touch_rib1" site="rib1_touch"/>
    <touch name="touch_rib2" site="rib2_touch"/>
    <jointpos name="angle_strapdown" joint="spin"/>
    <jointpos name="angle_stabilised" joint="cu_spin"/>
    <framelinvel name="vel_strapdown" objtype="site" objname="imu_strapdown"/>
    <framequat name="quat_strapdown" objtype="site" objname="imu_strapdown"/>
    <framelinvel name="vel_stabilised" objtype="site" objname="imu_stabilised"/>
    <framequat name="quat_stabilised" objtype="site" objname="imu_stabilised"/>
  </sensor>
</mujoco>
"""


def write_default_model(folder) -> None:
    """Regenerate ``models/rss_bha/bha.xml`` from the default scenario (IGRF field at its site)."""
    from pathlib import Path

    from rssbench.sim.mujoco_sim import site_field

    s = Scenario()
    xml = build_mjcf(s, site_field(s).field.ned_nT())
    (Path(folder) / "bha.xml").write_text(xml)


if __name__ == "__main__":
    import sys

    write_default_model(sys.argv[1] if len(sys.argv) > 1 else "models/rss_bha")
