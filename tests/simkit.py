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
