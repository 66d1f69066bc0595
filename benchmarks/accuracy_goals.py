"""The accuracy goals of the improved filter, measured: one command, three tables.

    python benchmarks/accuracy_goals.py [--seconds 180] [--settle 60] [--field known|site]

1. Every registered filter on the MuJoCo scenarios of the goals (``--seconds`` each, errors after
   ``--settle`` s), with ``raw`` as the anchor: RMS errors and the ratio of each filter's
   inclination RMS to raw's.
2. The goals table: target vs rss-ukf, rss-rts and the best baseline, met or not.
The goals are the filter's own errors: by default (``--field known``) the simulated world's field
is the model field the filter is handed (no ISCWSA field errors, no drill-string magnetisation,
issue 17's defaults), because no filter handed the model field can remove those; ``--field site``
keeps them (the azimuth then carries the seeded declination error: docs/results.md, "Sensor and
field realism"). The gyro's turn-on bias and walk, the BHA sag and every sensor error stay on.

3. Lag to a 1 deg inclination step (kinematic paper experiment, the step at 120 s; the delay of the
   best-fitting delayed step, see ``rssbench.filter.metrics.truth.step_lag_s``) against the noise before
   it, for every filter and for rss-ukf tuned faster.
"""

from __future__ import annotations

import argparse
import platform
import time

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.kernels.rss import FastRssUKF as RssUKF
from rssbench.filter.metrics.truth import angle_errors, attitude_errors, step_lag_s
from rssbench.filter.registry import FILTERS, make_filter, runnable
from rssbench.filter.rss_ukf import RssUKFParams
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.scenario import load_scenario, with_known_field, with_overrides

#: scenario -> (inclination, azimuth, toolface) RMS goals in degrees (None: reported only)
GOALS = {
    "paper": (0.05, 0.2, None),
    "rotating-150rpm-steering": (0.1, 0.5, 2.0),
    "stick-slip": (0.2, 1.0, 5.0),
    "near-vertical": (0.1, None, None),
}
BASELINES = ("raw", "lowpass", "white-ukf", "paper-ukf", "filterpy-ukf")


def errors_of(stream, settle_s: float) -> dict[str, tuple[float, float, float]]:
    cfg = FilterConfig.from_stream(stream)
    out = {}
    for name in runnable(list(FILTERS), stream)[0]:  # the peers need a gyro
        e = attitude_errors(
            make_filter(name, cfg).run(stream), stream.truth, stream.t_s, settle_s, cfg.declination_rad
        )
        out[name] = (e["inc"].rms_deg, e["azi"].rms_deg, e["tf"].rms_deg)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=180.0)
    ap.add_argument("--settle", type=float, default=60.0)
    ap.add_argument("--lag-only", action="store_true", help="only the step-lag table (part 3)")
    ap.add_argument(
        "--field", choices=("known", "site"), default="known",
        help="known: the world's field is the one the filters are handed; site: with its errors",
    )  # fmt: skip
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {platform.processor() or platform.platform()}; "
          f"{args.seconds:g} s per run, RMS errors in degrees after {args.settle:g} s")  # fmt: skip
    t0 = time.perf_counter()
    results: dict[str, dict[str, tuple[float, float, float]]] = {}
    if not args.lag_only:
        tables(args, results)
    lag_table()
    print(f"\n({time.perf_counter() - t0:.0f} s)")


def tables(args: argparse.Namespace, results: dict) -> None:
    """Parts 1 and 2: every filter on the goal scenarios, and the goals table."""
    for name in GOALS:
        s = with_overrides(load_scenario(name), duration_s=args.seconds)
        if args.field == "known":
            s = with_known_field(s)
        results[f"{name} (MuJoCo)"] = errors_of(BhaSimulator(s).simulate(), args.settle)
    kin = simulate(PaperExperiment(duration_s=args.seconds))
    results["paper (kinematic, the paper's own assumptions)"] = errors_of(kin, args.settle)

    print("\n## Every filter (ratio: inclination RMS / raw's, same stream)\n")
    print("| input | filter | inc RMS | azi RMS | tf RMS | inc ratio to raw |")
    print("|---|---|---:|---:|---:|---:|")
    for label, rows in results.items():
        raw_inc = rows["raw"][0]
        for f, (i, a, t) in rows.items():
            print(f"| {label} | {f} | {i:.3f} | {a:.3f} | {t:.3f} | {i / raw_inc:.4f} |")

    print("\n## Goals (inclination / azimuth / toolface RMS, degrees)\n")
    print("| input | goal | rss-ukf | rss-rts | best baseline (which) | rss-ukf meets |")
    print("|---|---|---|---|---|---|")
    for label, rows in results.items():
        goal = GOALS[label.split(" ")[0]]
        fmt = lambda v: " / ".join(f"{x:.2f}" for x in v)  # noqa: E731
        best = min(BASELINES, key=lambda b: rows[b][0])
        met = [g is None or v <= g for v, g in zip(rows["rss-ukf"], goal, strict=True)]
        verdict = ", ".join(
            f"{n} {'yes' if ok else 'no'}"
            for n, ok, g in zip(("inc", "azi", "tf"), met, goal, strict=True)
            if g
        )
        goal_txt = " / ".join("—" if g is None else f"<= {g:g}" for g in goal)
        print(f"| {label} | {goal_txt} | {fmt(rows['rss-ukf'])} | {fmt(rows['rss-rts'])} | "
              f"{fmt(rows[best])} ({best}) | {verdict} |")  # fmt: skip


def lag_table() -> None:
    """Part 3: lag to an inclination step against the noise before it."""
    print("\n## Lag to a 1 deg inclination step (kinematic paper experiment, step at 120 s)\n")
    print("Lag: delay of the best-fitting delayed step within 60 s (60 s: not followed); noise: inclination")
    print("RMS error over the 60 s before the step. rss-ukf's smoothing is its gyro noise (per sample):")
    print("the larger, the faster it follows and the noisier it is.\n")
    print("| mounting | filter | lag | noise (deg) |")
    print("|---|---|---:|---:|")
    variants = {f: None for f in FILTERS}
    variants.update({f"rss-ukf, gyro noise {g:g} rad/s": g for g in (0.01, 0.03)})
    for mounting in ("roll-stabilised", "strapdown"):
        st = simulate(PaperExperiment(mounting=mounting, duration_s=180.0, inc_step_deg=1.0))
        cfg = FilterConfig.from_stream(st)
        before = (st.t_s >= 60.0) & (st.t_s < 120.0)
        for label, gyro in variants.items():
            if gyro is None and not runnable([label], st)[0]:
                continue  # a peer, and this kinematic stream has no gyro
            f = make_filter(label, cfg) if gyro is None else RssUKF(cfg, RssUKFParams(gyro_noise_rps=gyro))
            att = f.run(st)
            lag = step_lag_s(st.t_s, att.inc_rad, st.truth.inc_rad, window_s=60.0)
            noise = angle_errors(att.inc_rad[before], st.truth.inc_rad[before]).rms_deg
            print(f"| {mounting} | {label} | {lag:.2f} s | {noise:.3f} |")


if __name__ == "__main__":
    main()
