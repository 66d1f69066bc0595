"""Ablation of rss-ukf: which model parts earn their place, on MuJoCo scenarios.

    python benchmarks/ablation_rss_ukf.py [--seconds 60]

Each variant switches one part of the filter off (or the vibration state on) and is run on the
same simulated stream with the compiled filter (the Python oracle's results to 1e-7 rad). The table
gives inclination, azimuth and toolface RMS error (degrees, after a third of the run), with ``raw``
as the anchor measured on the same stream.
"""

from __future__ import annotations

import argparse

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.kernels.rss import FastRssUKF
from rssbench.filter.metrics.truth import attitude_errors
from rssbench.filter.raw import RawSurvey
from rssbench.filter.rss_ukf import RssUKFParams
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.scenario import load_scenario, with_overrides

VARIANTS = {
    "rss-ukf (default)": RssUKFParams(),
    "- velocity state (accelerometer measures gravity)": RssUKFParams(use_velocity_state=False),
    "- rest detection": RssUKFParams(rest_rate_dps=0.0),
    "- white noise measured": RssUKFParams(accel_white_tau_s=0.0),
    "+ vibration state": RssUKFParams(use_vibration_state=True),
    "- sensor delay": RssUKFParams(use_delay=False),
    "- lever arm": RssUKFParams(use_centripetal=False),
    "+ gate": RssUKFParams(use_gate=True),
    "- magnetometer disturbance check": RssUKFParams(
        field_tolerance=10.0, dip_tolerance_deg=180.0, disturbance_sigmas=0.0
    ),
    "- disturbance tolerance from the field's error budget (fixed 5 % / 5 deg)": RssUKFParams(
        disturbance_sigmas=0.0
    ),
    "- magnetometer (inclination only)": RssUKFParams(use_mag=False),
    "- gyro (magnetometer rate)": RssUKFParams(use_gyro=False),
    "magnetometer sigma 1000 nT (was 3000)": RssUKFParams(mag_std_nT=1000.0),
    "gyro-bias prior 0.01 rad/s (was 0.003)": RssUKFParams(p0_gyro_bias_rps=0.01),
    "- gyro, aligned on the first sample (not its 1 s mean)": RssUKFParams(use_gyro=False, align_s=0.0),
    "magnetometer as heading only": RssUKFParams(mag_heading_only=True),
    "- the field's error along the tilt direction as a state": RssUKFParams(mag_bias_state=False),
    "- the interval's mean rate (its later reading alone)": RssUKFParams(rate_midpoint=False),
    "- the dip's tolerance from the budget (fixed 5 deg)": RssUKFParams(dip_from_budget=False),
}
SCENARIOS = ("rotating-150rpm-steering", "stick-slip", "paper", "sliding")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    print(f"{args.seconds:g} s per scenario; RMS errors in degrees after {args.seconds / 3:g} s")
    print()
    print("| scenario | variant | inc RMS | azi RMS | tf RMS |")
    print("|---|---|---:|---:|---:|")
    for name in SCENARIOS:
        s = with_overrides(load_scenario(name), duration_s=args.seconds)
        stream = BhaSimulator(s).simulate()
        cfg = FilterConfig.from_stream(stream)
        settle = args.seconds / 3

        runs = {"raw (anchor)": RawSurvey(cfg).run(stream)}
        runs.update({label: FastRssUKF(cfg, params).run(stream) for label, params in VARIANTS.items()})
        for label, att in runs.items():
            e = attitude_errors(att, stream.truth, stream.t_s, settle, cfg.declination_rad)
            print(
                f"| {name} | {label} | {e['inc'].rms_deg:.2f} | {e['azi'].rms_deg:.2f} | "
                f"{e['tf'].rms_deg:.2f} |"
            )


if __name__ == "__main__":
    main()
