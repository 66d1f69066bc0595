"""Helpers shared by the simulator and filter tests."""

from rssbench.sim.scenario import AccelSpec, BitSpec, GyroSpec, MagSpec, SensorSpec


def ideal_sensors(**kw) -> SensorSpec:
    """No sensor errors at all (the quartz dynamics stay on: unit DC gain)."""
    return SensorSpec(
        accel=AccelSpec(0, 0, 0, 0, 1e4, 0, True, False),
        mag=MagSpec(0, 0, 0, 0, 1e6, 0),
        gyro=GyroSpec(0, 0, 0, 0, 1e3, 0),
        **kw,
    )


def quiet_bit() -> BitSpec:
    """No weight on bit and no mesh excitation."""
    return BitSpec(wob_kN=0.0, mesh_axial=0.0, mesh_lateral=0.0)
