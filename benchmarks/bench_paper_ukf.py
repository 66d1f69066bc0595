"""Step time of the paper's UKF: ours vs filterpy's UnscentedKalmanFilter on the same model.

    python benchmarks/bench_paper_ukf.py [--steps N]

Both filters run the paper's 4-state quaternion model (eq. 11, earth-rate propagation, eq. 12
measurement) with tau = 1e-3, gamma = 2, e = 0 on the same accelerometer samples of the
kinematic paper experiment. Printed: microseconds per predict+update and samples/s for each,
and the ratio to filterpy (the anchor, measured in the same run). Also the full ``paper-ukf``
filter step (noise model, survey output and sigmas included).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints as FpPoints
from filterpy.kalman import UnscentedKalmanFilter as FpUKF

from rssbench.filter.geometry.attitude import (
    earth_rate_ned,
    gravity_body,
    omega_matrix,
    rotate_to_body,
    survey_to_quat,
)
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.paper_ukf import PaperUKF
from rssbench.filter.unscented.sigma_points import MerweScaledSigmaPoints
from rssbench.filter.unscented.ukf import UnscentedKalmanFilter
from rssbench.sim.paper_experiment import PaperExperiment, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    stream = simulate(PaperExperiment(duration_s=args.steps * 0.03, seed=0))
    z = stream.accel_mps2
    g, dt = 9.78, 0.03
    q0 = survey_to_quat(*np.deg2rad([84.0, 9.6, 30.0]))
    w_ie = earth_rate_ned(np.deg2rad(36.0), np.deg2rad(15.1) / 3600)

    def fx_fp(x, dt):
        w_b = rotate_to_body(x, w_ie)
        return (np.eye(4) + 0.5 * dt * omega_matrix(w_b)) @ x

    fp = FpUKF(4, 3, dt, lambda x: gravity_body(x, g), fx_fp, FpPoints(4, 1e-3, 2.0, 0.0))
    state = {"F": np.eye(4)}
    ours = UnscentedKalmanFilter(
        4,
        3,
        lambda s, dt: s @ state["F"].T,
        lambda s: gravity_body(s, g),
        MerweScaledSigmaPoints(4, 1e-3, 2.0, 0.0),
        redraw=True,
    )
    for k in (fp, ours):
        k.x, k.P, k.Q, k.R = q0.copy(), np.eye(4) * 4e-4, np.eye(4) * 4e-8, np.eye(3) * 0.25

    n = len(z)
    t0 = time.perf_counter()
    for i in range(n):
        fp.predict()
        fp.update(z[i])
    t_fp = (time.perf_counter() - t0) / n

    t0 = time.perf_counter()
    for i in range(n):
        state["F"] = np.eye(4) + 0.5 * dt * omega_matrix(rotate_to_body(ours.x, w_ie))
        ours.predict(dt)
        ours.update(z[i])
    t_core = (time.perf_counter() - t0) / n

    filt = PaperUKF(FilterConfig.from_stream(stream))
    t0 = time.perf_counter()
    filt.run(stream)
    t_full = (time.perf_counter() - t0) / n

    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, python {platform.python_version()}, "
        f"numpy {np.__version__}; {n} steps, one thread"
    )
    print()
    print("| implementation | us/step | samples/s | speed vs filterpy |")
    print("|---|---:|---:|---:|")
    for name, t in (
        ("filterpy UKF (anchor)", t_fp),
        ("rssbench UKF core", t_core),
        ("rssbench paper-ukf filter (full step)", t_full),
    ):
        print(f"| {name} | {t * 1e6:.1f} | {1 / t:,.0f} | {t_fp / t:.2f}x |")


if __name__ == "__main__":
    main()
