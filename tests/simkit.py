"""Helpers shared by the simulator and filter tests."""

from rssbench.sim.scenario import AccelSpec, BitSpec, GyroSpec, MagSpec, SensorSpec
from rssbench.sim.scenario import with_known_field as known_field  # noqa: F401  (for the tests)


def ideal_sensors(**kw) -> SensorSpec:
    """No sensor errors at all (the quartz dynamics stay on: unit DC gain): no drill-string
    magnetisation, no gyro bias walk and, unless ``sag_deg`` is given, no BHA sag."""
    kw.setdefault("sag_deg", 0.0)
    return SensorSpec(
        accel=AccelSpec(0, 0, 0, 0, 1e4, 0, True, False),
        mag=MagSpec(0, 0, 0, 0, 1e6, 0, axial_interference_nT=0.0),
        gyro=GyroSpec(0, 0, 0, 0, 1e3, 0, bias_walk_rps_per_sqrt_s=0.0),
        **kw,
    )


def quiet_bit() -> BitSpec:
    """No weight on bit and no mesh excitation."""
    return BitSpec(wob_kN=0.0, mesh_axial=0.0, mesh_lateral=0.0)


def integrate_gyro(stream, site):
    """The attitude the stream's gyro, less the earth rate at ``site``, carries the true start to
    (rectangular steps at the sample rate): a scipy Rotation, the last sample's."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    lat, w_ie = np.deg2rad(site.latitude_deg), np.deg2rad(site.earth_rate_deg_per_h) / 3600.0
    earth_n = w_ie * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    q = Rotation.from_quat(stream.truth.q_nb[0], scalar_first=True)
    for w in stream.gyro_rps[:-1]:
        q = q * Rotation.from_rotvec((w - q.inv().apply(earth_n)) * stream.dt_s)
    return q
