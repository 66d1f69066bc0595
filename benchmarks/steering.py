"""Steering: the hole the simulated tool drills, open loop and with the filter in the loop.

    python benchmarks/steering.py [--quick] [--survey-m 1000]

Three tables (docs/results.md, "Steering"):

1. **Dogleg severity against the steering model**, open loop (the pads timed from the true
   toolface), 150 r/min, for steering ratios 0.25, 0.5 and 1 toward the high side and the right:
   the DLS of the truth's own minimum-curvature survey (stations every metre of the sensor's
   measured depth, after the first ``SETTLE_M``), against (a) the steering model's value at the
   side force the MuJoCo pads delivered (the chain: pads -> model -> hole -> sensor -> survey;
   the goal is 5 %), and (b) the nominal ``ratio x DLS_max`` (what the pads deliver of the
   schedule's ideal force: the pad efficiency). The build's direction is the toolface of the
   survey's dogleg, against the commanded one (goal 2 deg).
2. **The loop closed through the filter**: the built-in ``tangent-hold`` (300 m against a
   formation that builds and walks) and ``controller-step`` (a 5 deg build step) scenarios, with
   the pads timed from rss-ukf's toolface and, for comparison, from the true one: the largest
   inclination error against the target after the first ``HOLD_SKIP_M`` (goal 0.2 deg) and the
   step's overshoot (goal 0.5 deg).
3. **Position from the surveys**: the ``build-10-40`` scenario drilled for ``--survey-m`` metres
   with rss-ukf in the loop; every filter's attitude (run offline on the same stream) and the
   truth surveyed every 30 m by minimum curvature from a tie-in at the depth reached after
   ``SURVEY_SETTLE_S``; the 3D distance at the last station (goal 1 m), beside the ISCWSA MWD
   Rev4 1-sigma position uncertainty of that path (welleng) as the reference scale. Against the
   tool's attitude (the filter's own error) and against the hole's path (the tool is sagged
   from it by ``sensor.sag_deg x sin(inc)``), raw and with that sag model applied.

4. **The same survey on a stream the project did not make** (``--only foreign``): the
   independent generator (``tests/foreign_gen.py``: strapdown, 120 r/min, 0.5 g of vibration, a
   gyro with its turn-on bias) building at 1 deg/30 m from 35 deg for ``--survey-m`` metres at
   600 m/h, written as a plain CSV and read back with the site's flags only; every filter's
   attitude and the generator's truth surveyed every 30 m from a tie-in after
   ``SURVEY_SETTLE_S``: the 3D distance at the last station.

The rate of penetration is 600 m/h (a 20x time compression of 30 m/h: the steering model is
kinematic, its curvature per metre does not depend on the speed; the filter sees the attitude
change 20 times faster than in a real well, which is the harder case for it).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from rssbench.filter.geometry.min_curvature import minimum_curvature, stations
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.metrics.surveys import position_error
from rssbench.filter.registry import make_filter, runnable
from rssbench.hil.closed_loop import ClosedLoop
from rssbench.sim.borehole import hole_rotation, tangent
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.scenario import DrillingSpec, load_scenario, with_known_field

#: the first metres of each run are left out: the steady state the goal is about begins once the
#: sensor (1.5 m behind the bit) is in the steered hole and the pads' adaptive lead has converged
#: (10 s of steering a time constant: at a steering ratio of 0.25, 40 s of drilling, 6.7 m)
SETTLE_M = 10.0
#: the hold's error is counted after this much hole (the controller learning the formation)
HOLD_SKIP_M = 30.0
ROP_M_PER_H = 600.0
#: the surveys tie in after this long (every filter has settled; 10 m of hole at 600 m/h)
SURVEY_SETTLE_S = 60.0


def dogleg_of(stream, behind_bit_m: float, settle_m: float = SETTLE_M) -> dict[str, float]:
    """The DLS and build direction of a stream's true path after ``settle_m`` of hole, and the
    steering model's DLS at the delivered side force, averaged over the same hole: the samples
    when the bit (``behind_bit_m`` ahead of the sensor) drilled it."""
    tr = stream.truth
    md = tr.extra["true_md_m"]
    keep = md >= md[0] + min(settle_m, 0.25 * (md[-1] - md[0]))
    st = stations(stream.t_s[keep], md[keep], tr.inc_rad[keep], tr.azi_rad[keep], every_m=1.0)
    mc = minimum_curvature(st.md_m, st.inc_rad, st.azi_rad)
    bit = md + behind_bit_m
    drilled = (bit >= st.md_m[0]) & (bit <= st.md_m[-1])
    span = float(st.md_m[-1] - st.md_m[0])
    t1, t2 = tangent(st.inc_rad[0], st.azi_rad[0]), tangent(st.inc_rad[-1], st.azi_rad[-1])
    beta = float(np.arccos(np.clip(t1 @ t2, -1.0, 1.0)))
    mid = hole_rotation(float(np.mean(st.inc_rad)), float(np.mean(st.azi_rad))).as_matrix()
    d = t2 - t1
    tf = float(np.rad2deg(np.arctan2(d @ mid[:, 1], d @ mid[:, 0])))
    return {
        "dls": np.rad2deg(beta) / span * 30.0,
        "dls_legs_std": float(np.std(mc.dls_deg_per_30m[1:])),
        "model": float(np.mean(tr.extra["true_bit_dls_deg_per_30m"][drilled])),
        "tf": tf,
        "span_m": span,
    }


def dls_table(seconds: float) -> list[str]:
    base = load_scenario("rotating-150rpm-steering")
    rows = []
    for target in (0.0, 90.0):
        for ratio in (0.25, 0.5, 1.0):
            s = replace(
                base,
                duration_s=seconds,
                drive=replace(base.drive, rpm_swing=0.0),
                drilling=DrillingSpec(rop_m_per_h=ROP_M_PER_H),
                ribs=replace(base.ribs, steering_ratio=ratio, target_toolface_deg=target),
            )
            t0 = time.perf_counter()
            d = dogleg_of(BhaSimulator(s).simulate(), s.sensor.distance_behind_bit_m)
            wall = time.perf_counter() - t0
            nominal = ratio * s.drilling.dls_max_deg_per_30m
            off = (d["tf"] - target + 180.0) % 360.0 - 180.0
            rows.append(
                f"| {target:g} | {ratio:g} | {d['dls']:.3f} | {d['model']:.3f} | "
                f"{d['dls'] / d['model']:.3f} | {nominal:.2f} | {d['dls'] / nominal:.3f} | {d['tf']:.2f} | "
                f"{off:+.2f} | {d['span_m']:.1f} | {wall:.1f} s |"
            )
            print(rows[-1], flush=True)
    return rows


def closed_loop_table(quick: bool) -> list[str]:
    rows = []
    for name in ("tangent-hold", "controller-step"):
        base = load_scenario(name)
        if quick:
            base = replace(base, duration_s=120.0)
        for source in ("filter", "truth"):
            s = replace(base, control=replace(base.control, toolface=source))
            t0 = time.perf_counter()
            run = ClosedLoop(s).run()
            wall = time.perf_counter() - t0
            tr = run.stream.truth
            md = tr.extra["true_md_m"]
            inc = np.rad2deg(tr.inc_rad)
            ctl = run_target(run, s)
            after = md >= md[0] + HOLD_SKIP_M if s.control.mode == "hold" else np.ones(md.size, bool)
            if not after.any():
                after[:] = True
            err = inc[after] - ctl
            overshoot = max(float(np.max(inc) - ctl), 0.0) if s.control.mode == "build" else float("nan")
            reach = np.flatnonzero(np.abs(inc - ctl) <= 0.2)
            reach_m = float(md[reach[0]] - md[0]) if reach.size else float("nan")
            tf_err = np.rad2deg(np.abs(np.angle(np.exp(1j * (run.attitude.tf_rad - tr.tf_rad)))))
            tf_rms = float(np.sqrt(np.mean(tf_err[run.stream.t_s > s.control.engage_after_s] ** 2)))
            pos = survey_error(run.stream, run.attitude, settle_s=s.control.engage_after_s).final_m
            rows.append(
                f"| {name} | {source} | {md[-1] - md[0]:.0f} | {ctl:.3f} | {np.max(np.abs(err)):.3f} | "
                f"{np.sqrt(np.mean(err**2)):.3f} | {overshoot:.3f} | {reach_m:.1f} | {tf_rms:.2f} | "
                f"{pos:.3f} | {wall:.0f} s |"
            )
            print(rows[-1], flush=True)
    return rows


def run_target(run, s) -> float:
    """The inclination the controller held or built to (deg): the hold's is what it measured
    when it engaged."""
    if s.control.mode == "build":
        return s.control.target_inc_deg
    return float(np.rad2deg(run.target_inc_rad))


def survey_error(
    stream, att, settle_s: float, every_m: float = 30.0, hole: bool = False, sag_deg: float = 0.0
):
    """The 3D distance between the truth's and ``att``'s minimum-curvature paths, station by
    station every ``every_m``, both tied in at the depth the sensor had after ``settle_s`` (a
    filter's first estimates are placeholders: a survey starts once the tool reports one).

    ``hole``: against the hole's own path (``true_hole_*``) instead of the tool's attitude, with
    the filter's inclination corrected by a BHA sag model of ``sag_deg x sin(inc)`` (what a user
    computes from the BHA's geometry; 0: uncorrected)."""
    tr = stream.truth
    keep = stream.t_s >= min(settle_s, 0.25 * float(stream.t_s[-1]))
    md = tr.extra["true_md_m"][keep]
    t = stream.t_s[keep]

    def path(inc, azi):
        st = stations(t, md, inc[keep], azi[keep], every_m)
        return minimum_curvature(st.md_m, st.inc_rad, st.azi_rad)

    inc = np.asarray(att.inc_rad)
    if hole:
        ref = path(np.deg2rad(tr.extra["true_hole_inc_deg"]), np.deg2rad(tr.extra["true_hole_azi_deg"]))
        inc = inc + np.deg2rad(sag_deg) * np.sin(inc)
    else:
        ref = path(tr.inc_rad, tr.azi_rad)
    return position_error(ref, path(inc, att.azi_rad))


def survey_table(metres: float, field: str = "site") -> list[str]:
    base = load_scenario("build-10-40")
    if field == "known":  # the filters' own error: the world's field is the model they are handed
        base = with_known_field(base)
    seconds = metres / (base.drilling.rop_m_per_h / 3600.0)
    s = replace(base, duration_s=seconds, control=replace(base.control, toolface="filter"))
    t0 = time.perf_counter()
    loop = ClosedLoop(s)
    run = loop.run()
    sim_wall = time.perf_counter() - t0
    stream = run.stream
    md = stream.truth.extra["true_md_m"]
    rows = []
    cfg = FilterConfig.from_stream(stream)
    names, _ = runnable(["rss-ukf", "paper-ukf", "white-ukf", "lowpass", "raw", "vqf", "imufusion"], stream)
    for name in names:
        t1 = time.perf_counter()
        att = make_filter(name, cfg).run(stream)
        err = survey_error(stream, att, settle_s=SURVEY_SETTLE_S)
        raw_hole = survey_error(stream, att, SURVEY_SETTLE_S, hole=True)
        corrected = survey_error(stream, att, SURVEY_SETTLE_S, hole=True, sag_deg=s.sensor.sag_deg)
        rows.append(
            f"| {name} | {md[-1] - md[0]:.0f} | {np.rad2deg(stream.truth.inc_rad[-1]):.2f} | "
            f"{err.final_m:.3f} | {np.max(err.distance_m):.3f} | {raw_hole.final_m:.3f} | "
            f"{corrected.final_m:.3f} | {time.perf_counter() - t1:.1f} s |"
        )
        print(rows[-1], flush=True)
    print(f"(simulated {seconds:.0f} s with rss-ukf in the loop in {sim_wall:.0f} s)")
    print(iscwsa_scale(stream, every_m=30.0))
    return rows


#: the foreign build: 1 deg/30 m at 600 m/h, in deg/s
FOREIGN_BUILD_DPS = 1.0 / 30.0 * ROP_M_PER_H / 3600.0


def foreign_survey_table(metres: float) -> list[str]:
    """Table 4: the generator's build through CSV, surveyed by each filter and by its truth."""
    import sys
    import tempfile
    from pathlib import Path

    tests = Path(__file__).resolve().parents[1] / "tests"
    if str(tests) not in sys.path:
        sys.path.insert(0, str(tests))
    import foreign_gen  # the generator lives with the tests: independent of the package

    from rssbench.sim.describe import describe, site_from_flags
    from rssbench.sim.streamio import read_stream

    seconds = metres / (ROP_M_PER_H / 3600.0)
    gen = replace(foreign_gen.baseline(), duration_s=seconds, build_dps=FOREIGN_BUILD_DPS)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = foreign_gen.write_csv(foreign_gen.generate(gen), Path(tmp) / "build.csv")
        stream = read_stream(path)
    site = foreign_gen.site(gen)
    given = site_from_flags(
        field_total_nT=site["field_nT"], dip_deg=site["dip_deg"],
        declination_deg=site["declination_deg"], latitude_deg=site["latitude_deg"],
    )  # fmt: skip
    stream = describe(None, given).apply(stream)
    made_s = time.perf_counter() - t0
    md = stream.t_s * (ROP_M_PER_H / 3600.0)
    stream = replace(stream, truth=replace(stream.truth, extra={**stream.truth.extra, "true_md_m": md}))
    cfg = FilterConfig.from_stream(stream)
    rows = []
    for name in ("rss-ukf", "vqf", "imufusion", "paper-ukf", "raw"):
        t1 = time.perf_counter()
        att = make_filter(name, cfg).run(stream)
        err = survey_error(stream, att, settle_s=SURVEY_SETTLE_S)
        rows.append(
            f"| {name} | {md[-1] - md[0]:.0f} | {np.rad2deg(stream.truth.inc_rad[-1]):.2f} | "
            f"{err.final_m:.3f} | {np.max(err.distance_m):.3f} | {time.perf_counter() - t1:.1f} s |"
        )
        print(rows[-1], flush=True)
    print(f"(generated, written and read back in {made_s:.0f} s)")
    return rows


def iscwsa_scale(stream, every_m: float) -> str:
    """The reference scale: the ISCWSA MWD Rev4 1-sigma position uncertainty at the last station
    of the true path (welleng, the test extra), or a note where welleng is not installed."""
    try:
        import welleng.survey as ws
    except ImportError:
        return "(welleng not installed: no ISCWSA MWD reference)"
    tr, meta = stream.truth, stream.meta
    st = stations(stream.t_s, tr.extra["true_md_m"], tr.inc_rad, tr.azi_rad, every_m)
    header = ws.SurveyHeader(
        azi_reference="true", convergence=0.0, deg=True, b_total=meta["total_field_nT"],
        dip=meta["dip_deg"], declination=meta["declination_deg"], latitude=meta["latitude_deg"],
        G=meta["g_mps2"],
    )  # fmt: skip
    survey = ws.Survey(
        md=st.md_m - st.md_m[0], inc=np.rad2deg(st.inc_rad), azi=np.rad2deg(st.azi_rad), header=header,
        error_model="ISCWSA MWD Rev4",
    )  # fmt: skip
    sd = np.sqrt(np.diag(survey.cov_nev[-1]))
    return (
        f"ISCWSA MWD Rev4 1-sigma at the last station (welleng): north {sd[0]:.2f} m, east {sd[1]:.2f} m, "
        f"vertical {sd[2]:.2f} m"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (checks the code, not the goals)")
    ap.add_argument("--seconds", type=float, default=180.0, help="simulated seconds per DLS case")
    ap.add_argument("--survey-m", type=float, default=1000.0, help="metres drilled for the survey table")
    ap.add_argument(
        "--survey-field", choices=("site", "known"), default="site",
        help="site: the world's field with its ISCWSA errors; known: the model field the filters are handed",
    )  # fmt: skip
    ap.add_argument("--only", choices=("dls", "loop", "survey", "foreign"), help="one table only")
    a = ap.parse_args()
    seconds = 12.0 if a.quick else a.seconds
    if a.only in (None, "dls"):
        print("\n### Dogleg severity against the steering model (open loop, 150 r/min, 600 m/h)\n")
        print(
            "| target tf | steering ratio | DLS, truth survey | model at delivered force | ratio | nominal "
            "(ratio x max) | ratio | build tf | off | hole | wall |"
        )
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        dls_table(seconds)
    if a.only in (None, "loop"):
        print("\n### Closed loop through the filter (inclination, deg)\n")
        print(
            "| scenario | pads timed from | hole, m | target | max abs error | RMS error | overshoot | "
            "within 0.2 deg after | toolface RMS, deg | position error at the end, m | wall |"
        )
        print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        closed_loop_table(a.quick)
    if a.only in (None, "survey"):
        print(
            "\n### Position from each filter's surveys (build-10-40, rss-ukf in the loop, stations every "
            f"30 m; the world's field: {a.survey_field})\n"
        )
        print(
            "| filter | hole, m | final inc | error at the last station vs the tool's path, m | largest, m "
            "| vs the hole's path, m | the same, sag-corrected, m | wall |"
        )
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        survey_table(20.0 if a.quick else a.survey_m, a.survey_field)
    if a.only in (None, "foreign"):
        print(
            "\n### Position from the surveys of a stream the project did not make (tests/foreign_gen.py, "
            "1 deg/30 m from 35 deg, 600 m/h, CSV with the site's flags, stations every 30 m)\n"
        )
        print("| filter | hole, m | final inc | error at the last station, m | largest, m | wall |")
        print("|---|---:|---:|---:|---:|---:|")
        foreign_survey_table(20.0 if a.quick else a.survey_m)


if __name__ == "__main__":
    main()
