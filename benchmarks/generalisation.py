"""Generalisation: every filter on data the project did not make (issue 13's "before" table).

    python benchmarks/generalisation.py [--quick] [--seconds 120] [--settle 60] [--broad DIR] [--seeds 5]

Six Markdown tables on stdout (the main one, with and without metadata, the ablation, BROAD's
time alignment, over seeds, and over the same seeds on a collar its BHA returns); the command
above regenerates them all (about 13 min on 2 cores
shared with other work, 2026-12-17, the seeds table included; ``--quick``: 15 s).

**The main table.** Rows are streams, columns filters (``raw``, ``rss-ukf``, ``paper-ukf``,
``white-ukf`` from the registry; the peers ``vqf`` and ``imufusion`` from their classes), then
rss-ukf's inclination error over the better peer's, then rss-ukf's 2-sigma coverage: the share of
the scored samples whose inclination error ``|inc_est - inc_true|`` (wrapped) is within twice the
inclination sigma rss-ukf reports (``sigma_coverage``; issue 13's goal: 90 % to 99 % on every
stream), and its errors in units of that sigma, RMS (``normalised_error_rms``: 1 honest, below
1 too cautious, above overconfident; it says by how much where a short run's correlated errors
make the coverage all or nothing).

- Foreign streams: issue 13's factor matrix from the independent generator (tests/foreign_gen.py),
  each written to a plain CSV and read back through the project's stream reader, configured with
  what a user knows and nothing else (``FilterConfig.from_stream`` with the site's declination,
  latitude and gravity: the ``rssbench filter`` flags; no simulator metadata). Cell: inclination
  RMS / azimuth RMS (deg, true north) after ``--settle`` seconds (``attitude_errors``); ``n/a``
  where the azimuth is unknown (no magnetometer).
- MuJoCo scenarios (every built-in of ``rssbench.sim.scenario``, each simulated for ``--seconds``
  whatever its own duration): written chunk by chunk by the stream writer as a plain CSV (which
  keeps no metadata), read back and described with only what a user knows: the scenario's site as
  ``--site LAT,LON,DATE,TVD_M`` gives it (the IGRF field, normal gravity) and the tool as ``--tool``
  gives it (the built-in profile whose axes, radius and ranges match the simulated sensor, else a
  tool file written from the scenario's sensor geometry). Cells as for the foreign streams.
- BROAD trials (real IMU data with optical truth, sim/broad.py), described with what a user knows:
  the site (Berlin's latitude: normal gravity; declination 0, the reference's north being
  magnetic). Cell: the benchmark's own metric (``metrics_broad``): inclination RMSE / heading RMSE
  (deg) over its movement samples; the coverage over the same samples (the truth's survey
  inclination; samples the cameras lost skipped).

**With and without metadata.** For rss-ukf on every foreign stream and MuJoCo scenario: the
inclination RMS with the stream's full metadata (MuJoCo: the stream as simulated, with the
simulator's meta: gravity, field, sensor radius, delays, ranges, whether the paper's noise model is
in it; foreign: what the generator knows, as stream meta: gravity, latitude, field, declination,
sensor radius, no delay), the same with the site and tool only (the main table's number: MuJoCo
``--site`` and ``--tool``; foreign, the site's flags and no tool, so its radius stays unknown), and
their difference (issue 13's goal: within 0.02 deg).

**Over seeds.** One draw of a stream is one witness: the generator's white lateral vibration
(0.1 g flat to DC) leaves a different mean acceleration in each 120 s run, worth 0.04-0.15 deg of
inclination on the baseline. The seeds table runs rss-ukf and the peers on every foreign stream
drawn with ``--seeds`` seeds (its vibration, noise, gyro bias and shocks), through the same CSV
path: the mean, the worst seed, the ratio of the means, on how many seeds rss-ukf meets the
stream's goal (:func:`foreign_goal`), and rss-ukf's 2-sigma coverage and errors in sigmas over
all the seeds' samples together: where one run's slowly moving error makes its own coverage all
or nothing, the seeds say whether the sigma matches the errors' spread.

**BROAD's time alignment** (a diagnostic: nothing is tuned on it). Each filter's BROAD scores
with its estimate of sample ``k + shift`` set against the truth of sample ``k``
(:data:`BROAD_SHIFTS`): a filter that lags the optical truth by a sample scores best at +1. Where
every filter, the peers too, scores best at the same shift, the lag is the recording's (the
truth's clock against the IMU's, or the IMU's own filters), which no filter can see in its data.

A filter that refuses a stream (a peer without a gyro) shows ``refused``. ``--quick`` is a tiny run
for the test of this code (two short foreign streams, two short MuJoCo scenarios, one BROAD trial
cut short); its numbers are not results.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import tomli_w

TESTS = Path(__file__).resolve().parents[1] / "tests"
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

import foreign_gen  # noqa: E402  (the generator lives with the tests: independent of the package)

from rssbench.errors import InputError  # noqa: E402
from rssbench.filter.interface.base import AttitudeFilter, AttitudeStream, FilterConfig  # noqa: E402
from rssbench.filter.metrics.broad import broad_scores  # noqa: E402
from rssbench.filter.metrics.truth import (  # noqa: E402
    attitude_errors,
    normalised_error_rms,
    sigma_coverage,
)
from rssbench.filter.peers.imufusion_peer import ImufusionPeer  # noqa: E402
from rssbench.filter.peers.vqf_peer import VqfPeer  # noqa: E402
from rssbench.filter.registry import check_filter_name, make_filter  # noqa: E402
from rssbench.sim.broad import read_broad  # noqa: E402
from rssbench.sim.describe import describe, site_from_flags  # noqa: E402
from rssbench.sim.mujoco_sim import BhaSimulator, concatenate  # noqa: E402
from rssbench.sim.scenario import Scenario, builtin_names, load_scenario, with_overrides  # noqa: E402
from rssbench.sim.site import SiteDescription  # noqa: E402
from rssbench.sim.stream import SensorStream  # noqa: E402
from rssbench.sim.streamio import StreamWriter, read_stream  # noqa: E402
from rssbench.sim.tool import ToolDescription, builtin_tools  # noqa: E402

FILTER_NAMES = ("raw", "rss-ukf", "paper-ukf", "white-ukf", "vqf", "imufusion")
PEERS: dict[str, type[AttitudeFilter]] = {"vqf": VqfPeer, "imufusion": ImufusionPeer}
BROAD_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "broad"  # beside the checkout
QUICK_STREAMS = ("baseline", "no-gyro")
#: a scenario whose sensor a built-in tool profile describes, and one (20 mm off axis) none does
QUICK_SCENARIOS = ("sliding", "rotating-150rpm-steering")
QUICK_BROAD_SECONDS = 60.0  # trial 02 moves from 40 s on

#: the filter whose uncertainty and metadata dependence the benchmark measures (issue 13)
IMPROVED = "rss-ukf"
#: issue 13's goals: the 2-sigma coverage band, and the largest metadata effect on inclination
COVERAGE_GOAL = (0.90, 0.99)
META_GOAL_DEG = 0.02
COVERAGE_COLUMN = f"{IMPROVED} 2\N{GREEK SMALL LETTER SIGMA} coverage"
#: rss-ukf's inclination errors in units of its reported sigma, RMS (1: honest)
HONESTY_COLUMN = f"{IMPROVED} error / \N{GREEK SMALL LETTER SIGMA}"

#: the ablation: each part rss-ukf estimates or assumes switched off (or the option on), as options
ABLATION: dict[str, dict[str, object]] = {
    "rss-ukf (default)": {},
    "- velocity state (the accelerometer measures gravity, 3 m/s^2 white)": {"use_velocity_state": False},
    "- rest detection": {"rest_rate_dps": 0.0},
    "- white noise measured (its 0.05 m/s^2 prior only)": {"accel_white_tau_s": 0.0},
    "- the velocity's walk measured (the white measure alone)": {"accel_walk_tau_s": 0.0},
    "- gyro white noise measured (the fixed 0.003 rad/s of before)": {"gyro_white_tau_s": 0.0},
    "- accelerometer bias (gravity estimated instead)": {"estimate_accel_bias": False},
    "- only the bias the data determined taken off (the whole estimate)": {
        "accel_bias_determined_only": False
    },
    "- alignment in the gyro's frame (the first sample)": {"gyro_align_s": 0.0, "align_s": 0.0},
    "- lever arm (the tool's radius, given or estimated)": {"use_centripetal": False},
    "- lever arm estimated where no radius is given": {"estimate_lever_arm": False},
    "- magnetometer hard iron estimated": {"estimate_mag_bias": False},
    "- the field's error along the tilt direction as a state": {"mag_bias_state": False},
    "- no heading: the horizontal earth rate across the azimuth as a state": {"earth_rate_state": False},
    "- disturbance tolerance from the field's error budget (fixed 5 % / 5 deg)": {"disturbance_sigmas": 0.0},
    "- the interval's mean rate turns the attitude (its later reading alone)": {"rate_midpoint": False},
    "- the dip's tolerance from the budget and the attitude's sigma (a fixed 5 deg)": {
        "dip_from_budget": False
    },
    "+ magnetometer as a heading only": {"mag_heading_only": True},
    "+ the bias's windows summed as one bounded velocity": {"accel_bias_velocity_integral": True},
}
#: issue 13's goals on the foreign streams after the settle time: inclination and azimuth RMS
#: (deg), and the streams it allows more (2 g of vibration and stick-slip in inclination,
#: inclination 1 deg in azimuth)
FOREIGN_GOAL_DEG = (0.1, 0.5)
FOREIGN_GOAL_EXCEPTIONS = {"vib-2g": (0.2, 0.5), "stick-slip-0-200rpm": (0.2, 0.5), "inc-1deg": (0.1, 3.0)}
#: the filters of the seeds table: rss-ukf and the peers it must not be worse than
SEED_FILTERS = (IMPROVED, *PEERS)
#: the time-alignment diagnostic on BROAD: each filter's estimate of sample ``k + shift`` scored
#: against the truth of sample ``k`` (``broad_shift_table``; never used to tune anything)
BROAD_SHIFTS = (-1, 0, 1, 2)
#: the stream groups of the ablation table: a row label's prefix
GROUPS = ("foreign", "MuJoCo", "BROAD")
#: the meta keys a tool description states that a built-in profile must match (axes apart)
TOOL_MATCH_KEYS = (
    "radial_offset_m",
    "sensor_angle_deg",
    "accel_range_mps2",
    "mag_range_nT",
    "gyro_range_rps",
    "accel_bias_mps2",
)

#: one cell: (inclination, azimuth or heading) in degrees (NaN: not defined), or None (refused)
Cell = tuple[float, float] | None


@dataclass(frozen=True)
class Row:
    """One stream's results.

    Attributes
    ----------
    cells : a cell per filter (None: the filter refused the stream).
    coverage : the 2-sigma inclination coverage (0 to 1) of each filter that reports a sigma
        (registry ``has_sigma``) and ran.
    inc_full_meta_deg : rss-ukf's inclination RMS with the stream's full metadata, the same samples
        and truth (None: not measured, as on BROAD).
    ablation : rss-ukf's (inclination, heading or azimuth) error per :data:`ABLATION` variant.
    """

    cells: dict[str, Cell]
    coverage: dict[str, float]
    inc_full_meta_deg: float | None = None
    #: rss-ukf's normalised inclination error RMS (``normalised_error_rms``; None: not measured)
    honesty: float | None = None
    ablation: dict[str, Cell] = field(default_factory=dict)
    #: BROAD: each filter's cell with its estimate taken :data:`BROAD_SHIFTS` samples later
    shifted: dict[str, list[Cell]] = field(default_factory=dict)


def make(name: str, cfg: FilterConfig) -> AttitudeFilter:
    """A peer from its class, a project filter from the registry."""
    return PEERS[name](cfg) if name in PEERS else make_filter(name, cfg)


def foreign_config(stream: SensorStream, site: dict[str, float]) -> tuple[SensorStream, FilterConfig]:
    """What ``rssbench filter STREAM --field-total F --dip D --declination DEC --latitude L``
    builds: the site as a user knows it (the generator's field, its latitude for normal gravity
    and the earth rate) and nothing else: no sensor radius, no tool, no simulator metadata."""
    given = site_from_flags(
        field_total_nT=site["field_nT"], dip_deg=site["dip_deg"],
        declination_deg=site["declination_deg"], latitude_deg=site["latitude_deg"],
    )  # fmt: skip
    described = describe(None, given).apply(stream)
    return described, FilterConfig.from_stream(described)


def score_foreign(est: AttitudeStream, stream: SensorStream, cfg: FilterConfig, settle_s: float) -> Cell:
    """Inclination and azimuth RMS (deg) after ``settle_s``; azimuth NaN without a magnetometer."""
    e = attitude_errors(est, stream.truth, stream.t_s, settle_s, cfg.declination_rad)
    azi = e["azi"].rms_deg if stream.mag_nT is not None else float("nan")
    return (e["inc"].rms_deg, azi)


def score_broad(est: AttitudeStream, stream: SensorStream) -> Cell:
    """BROAD's inclination and heading RMSE (deg) over the movement samples."""
    s = broad_scores(est.q_nb, stream.truth.q_nb, stream.truth.extra["movement"])
    return (s.inclination_rmse_deg, s.heading_rmse_deg)


def score_broad_shifted(est: AttitudeStream, stream: SensorStream, shift: int) -> Cell:
    """:func:`score_broad` with the estimate of sample ``k + shift`` set against the truth of
    sample ``k`` (the samples without a partner not scored): a filter that lags the truth by
    ``shift`` samples scores best at that shift."""
    n = len(stream)
    k = np.arange(max(0, -shift), min(n, n - shift))
    movement = stream.truth.extra["movement"].reshape(-1)[k]
    s = broad_scores(est.q_nb[k + shift], stream.truth.q_nb[k], movement)
    return (s.inclination_rmse_deg, s.heading_rmse_deg)


def cover_foreign(est: AttitudeStream, stream: SensorStream, settle_s: float) -> float:
    """The share of the samples after ``settle_s`` whose inclination error is within 2 sigma."""
    return sigma_coverage(est, stream.truth, stream.t_s, settle_s)


def cover_broad(est: AttitudeStream, stream: SensorStream) -> float:
    """The share of BROAD's movement samples whose inclination error is within 2 sigma."""
    return sigma_coverage(est, stream.truth, stream.t_s, 0.0, where=stream.truth.extra["movement"] > 0)


def honesty_foreign(est: AttitudeStream, stream: SensorStream, settle_s: float) -> float:
    """The inclination errors after ``settle_s`` in units of their sigma, RMS (1: honest)."""
    return normalised_error_rms(est, stream.truth, stream.t_s, settle_s)


def honesty_broad(est: AttitudeStream, stream: SensorStream) -> float:
    """The same over BROAD's movement samples."""
    return normalised_error_rms(est, stream.truth, stream.t_s, 0.0, where=stream.truth.extra["movement"] > 0)


def row(
    stream: SensorStream,
    cfg: FilterConfig,
    score: Callable[[AttitudeStream], Cell],
    cover: Callable[[AttitudeStream], float],
    names=FILTER_NAMES,
    full: tuple[SensorStream, FilterConfig] | None = None,
    honesty: Callable[[AttitudeStream], float] | None = None,
    shifted: Callable[[AttitudeStream], list[Cell]] | None = None,
) -> Row:
    """Every filter on one stream: its cell (None where it refuses the stream), the coverage of
    those with a sigma, given ``full`` (the same samples with full metadata and its config)
    rss-ukf's inclination RMS on it, given ``honesty`` rss-ukf's errors in sigmas, and given
    ``shifted`` each filter's cells with its estimate shifted in time."""
    cells: dict[str, Cell] = {}
    coverage: dict[str, float] = {}
    shifts: dict[str, list[Cell]] = {}
    honest = None
    for name in names:
        try:
            est = make(name, cfg).run(stream)
        except InputError:
            cells[name] = None
            continue
        cells[name] = score(est)
        if shifted is not None:
            shifts[name] = shifted(est)
        if check_filter_name(name).has_sigma:
            coverage[name] = cover(est)
        if name == IMPROVED and honesty is not None:
            honest = honesty(est)
    inc_full = None
    if full is not None and IMPROVED in names:
        inc_full = score(make(IMPROVED, full[1]).run(full[0]))[0]
    ablation = {}
    if IMPROVED in names:
        for label, options in ABLATION.items():
            variant = replace(cfg, options={**cfg.options, **options})
            ablation[label] = score(make(IMPROVED, variant).run(stream))
    return Row(cells, coverage, inc_full, honest, ablation, shifts)


def peer_ratio(cells: dict[str, Cell]) -> float:
    """rss-ukf's inclination error over the better peer's (NaN where either is missing)."""
    peers = [c[0] for n, c in cells.items() if n in PEERS and c is not None and np.isfinite(c[0])]
    own = cells.get("rss-ukf")
    if not peers or own is None or not np.isfinite(own[0]) or min(peers) == 0.0:
        return float("nan")
    return own[0] / min(peers)


def fmt_cell(c: Cell) -> str:
    if c is None:
        return "refused"
    return " / ".join("n/a" if not np.isfinite(v) else f"{v:.3f}" for v in c)


def fmt_share(x: float | None) -> str:
    """A share (0 to 1) as a percentage with one decimal; ``n/a`` where not measured."""
    return "n/a" if x is None or not np.isfinite(x) else f"{100.0 * x:.1f}%"


def table(rows: dict[str, Row], names=FILTER_NAMES) -> str:
    """The Markdown table: one row per stream, one column per filter, the ratio, the coverage and
    the errors in sigmas."""
    lines = [
        "| stream | " + " | ".join(names)
        + f" | {IMPROVED} inc / best peer's | {COVERAGE_COLUMN} | {HONESTY_COLUMN} |",
        "|---|" + "---:|" * (len(names) + 3),
    ]  # fmt: skip
    for label, r in rows.items():
        ratio = peer_ratio(r.cells)
        ratio_text = "n/a" if not np.isfinite(ratio) else f"{ratio:.2f}x"
        cells = " | ".join(fmt_cell(r.cells[n]) for n in names)
        honest = "n/a" if r.honesty is None or not np.isfinite(r.honesty) else f"{r.honesty:.2f}"
        share = fmt_share(r.coverage.get(IMPROVED))
        lines.append(f"| {label} | {cells} | {ratio_text} | {share} | {honest} |")
    return "\n".join(lines)


def ablation_table(rows: dict[str, Row]) -> str:
    """The ablation: per :data:`ABLATION` variant, rss-ukf's mean inclination error (and mean
    azimuth or heading error) over each group of streams, and how many of the group's streams the
    variant makes more than 5 % worse in inclination than the default."""
    groups = {g: [r for label, r in rows.items() if label.startswith(g + ":") and r.ablation] for g in GROUPS}
    groups = {g: rs for g, rs in groups.items() if rs}
    head = " | ".join(f"{g} ({len(rs)}): inc / azi, worse" for g, rs in groups.items())
    lines = [f"| variant | {head} |", "|---|" + "---:|" * len(groups)]
    default = next(iter(ABLATION))
    for label in ABLATION:
        cells = []
        for rs in groups.values():
            inc = np.array([r.ablation[label][0] for r in rs])
            azi = np.array([r.ablation[label][1] for r in rs])
            base = np.array([r.ablation[default][0] for r in rs])
            worse = int(np.sum(inc > 1.05 * base))
            mean_azi = f"{np.nanmean(azi):.3f}" if np.any(np.isfinite(azi)) else "n/a"
            cells.append(f"{np.mean(inc):.3f} / {mean_azi}, {worse}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def broad_shift_table(rows: dict[str, Row], names=FILTER_NAMES) -> str:
    """The BROAD time-alignment diagnostic: per filter, its mean inclination / heading RMSE over
    the trials with its estimate taken :data:`BROAD_SHIFTS` samples later, and the shift that
    scores best. A delay every filter shows alike is the recording's (the truth's time against
    the IMU's), not a filter's."""
    broad = [r for label, r in rows.items() if label.startswith("BROAD:") and r.shifted]
    if not broad:
        return ""
    head = " | ".join(f"shift {k:+d}" for k in BROAD_SHIFTS)
    lines = [f"| filter | {head} | best shift |", "|---|" + "---:|" * (len(BROAD_SHIFTS) + 1)]
    for name in names:
        per = [r.shifted[name] for r in broad if name in r.shifted and None not in r.shifted[name]]
        if len(per) != len(broad):
            continue
        mean = np.mean(np.array(per, dtype=float), axis=0)  # (shifts, 2)
        best = BROAD_SHIFTS[int(np.argmin(mean[:, 0]))]
        lines.append(f"| {name} | " + " | ".join(fmt_cell(tuple(m)) for m in mean) + f" | {best:+d} |")
    return "\n".join(lines)


def meta_table(rows: dict[str, Row]) -> str:
    """The Markdown table of rss-ukf's inclination RMS with the full metadata and with the site
    and tool only, their difference (site and tool only minus full) and whether it is within
    ``META_GOAL_DEG``: one row per stream whose full-metadata run was measured."""
    lines = [
        f"| stream | full metadata | site and tool only | difference | within {META_GOAL_DEG:g} deg |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, r in rows.items():
        own = r.cells.get(IMPROVED)
        if r.inc_full_meta_deg is None or own is None:
            continue
        diff = own[0] - r.inc_full_meta_deg
        ok = "yes" if abs(diff) <= META_GOAL_DEG else "no"
        lines.append(f"| {label} | {r.inc_full_meta_deg:.3f} | {own[0]:.3f} | {diff:+.3f} | {ok} |")
    return "\n".join(lines)


def foreign_meta(s: foreign_gen.ForeignScenario) -> dict[str, float]:
    """What the generator knows about its stream, as the stream meta keys a filter reads
    (``FilterConfig.from_stream``): gravity, latitude, the field (total, dip, declination), the
    sensor's radius, and no delay (the generator samples the motion at its time stamps)."""
    return {
        "dt_s": 1.0 / s.rate_hz, "g_mps2": s.g_mps2, "latitude_deg": s.latitude_deg,
        "total_field_nT": s.field_nT, "dip_deg": s.dip_deg, "declination_deg": s.declination_deg,
        "radial_offset_m": s.radius_m, "sensor_delay_s": 0.0, "mag_delay_s": 0.0,
        "gyro_delay_s": 0.0,
    }  # fmt: skip


def with_meta(stream: SensorStream, meta: dict) -> tuple[SensorStream, FilterConfig]:
    """The stream with ``meta`` over its own, and the configuration it gives."""
    full = replace(stream, meta={**stream.meta, **meta})
    return full, FilterConfig.from_stream(full)


def foreign_rows(
    scenarios: dict[str, foreign_gen.ForeignScenario], settle_s: float, folder: Path, names=FILTER_NAMES
) -> dict[str, Row]:
    """The foreign streams through CSV with the site's flags, and with the generator's own meta."""
    rows = {}
    for label, s in scenarios.items():
        path = foreign_gen.write_csv(foreign_gen.generate(s), folder / f"{label}.csv")
        read = read_stream(path)
        stream, cfg = foreign_config(read, foreign_gen.site(s))  # the CSV path, the site
        rows[f"foreign: {label}"] = row(
            stream, cfg,
            lambda est, st=stream, c=cfg: score_foreign(est, st, c, settle_s),
            lambda est, st=stream: cover_foreign(est, st, settle_s),
            names, full=with_meta(read, foreign_meta(s)),
            honesty=lambda est, st=stream: honesty_foreign(est, st, settle_s),
        )  # fmt: skip
    return rows


def foreign_goal(label: str) -> tuple[float, float]:
    """Issue 13's (inclination, azimuth) goal for a foreign stream of the factor matrix."""
    return FOREIGN_GOAL_EXCEPTIONS.get(label, FOREIGN_GOAL_DEG)


def seed_runs(
    scenarios: dict[str, foreign_gen.ForeignScenario], settle_s: float, folder: Path, seeds: range,
    names=SEED_FILTERS,
) -> dict[str, dict[str, np.ndarray]]:  # fmt: skip
    """Each foreign stream drawn with each seed (the generator's vibration, noise, gyro bias and
    shocks: its ``seed``), through the same CSV path and site flags as the main table: per
    stream and filter, ``(len(seeds), 4)``: the cell's inclination and azimuth RMS, then the
    2-sigma inclination coverage and the errors in sigmas, RMS (:func:`cover_foreign`,
    :func:`honesty_foreign`; NaN for a filter without an error model). NaN where the filter
    refuses the stream or the azimuth is unknown."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for label, s in scenarios.items():
        cells: dict[str, list[tuple[float, ...]]] = {n: [] for n in names}
        for seed in seeds:
            drawn = replace(s, seed=seed)
            path = foreign_gen.write_csv(foreign_gen.generate(drawn), folder / f"{label}-seed{seed}.csv")
            stream, cfg = foreign_config(read_stream(path), foreign_gen.site(drawn))
            for name in names:
                try:
                    est = make(name, cfg).run(stream)
                except InputError:
                    cells[name].append((np.nan,) * 4)
                    continue
                honest = (np.nan, np.nan)
                if check_filter_name(name).has_sigma:
                    honest = (cover_foreign(est, stream, settle_s), honesty_foreign(est, stream, settle_s))
                cells[name].append((*score_foreign(est, stream, cfg, settle_s), *honest))
        out[label] = {n: np.array(c, dtype=float) for n, c in cells.items()}
    return out


def seed_cell(c: np.ndarray) -> str:
    """One filter's cell over seeds, ``c`` its ``(seeds, >= 2)`` inclination and azimuth: the mean
    inclination (its worst seed) / the mean azimuth (``n/a`` where unknown), over the seeds it ran
    on (``refused`` on none)."""
    ran = np.isfinite(c[:, 0])
    if not np.any(ran):
        return "refused"
    azi = f"{np.mean(c[ran, 1]):.3f}" if np.all(np.isfinite(c[ran, 1])) else "n/a"
    refused = "" if np.all(ran) else f", refused on {int(np.sum(~ran))}"
    return f"{np.mean(c[ran, 0]):.3f} ({np.max(c[ran, 0]):.3f}) / {azi}{refused}"


def seed_table(runs: dict[str, dict[str, np.ndarray]]) -> str:
    """The Markdown table over seeds: per stream, each filter's mean inclination (its worst seed
    in brackets) / mean azimuth, rss-ukf's mean inclination over the better peer's, on how many
    seeds rss-ukf meets the stream's inclination and azimuth goals (:func:`foreign_goal`), and
    rss-ukf's honesty over the seeds together: the share of all the seeds' counted samples
    within 2 sigma (the mean of the seeds' coverages: exact where every seed counts as many
    samples, as here, the same duration and every estimate finite after the settle time) and the
    errors in sigmas, RMS over all of them. One run's error moves slowly (a bias the data cannot
    separate, the walk of the vibration's mean), so its own coverage is nearly all or nothing;
    over the seeds it says whether the sigma matches the spread of the errors. ``n/a`` where the
    cells hold no honesty columns."""
    names = next(iter(runs.values())).keys() if runs else SEED_FILTERS
    lines = [
        "| stream | " + " | ".join(f"{n}: inc (worst) / azi" for n in names)
        + f" | {IMPROVED} inc / best peer's | {IMPROVED} seeds within the goal: inc, azi"
        + f" | {COVERAGE_COLUMN} over the seeds | {HONESTY_COLUMN} over the seeds |",
        "|---|" + "---:|" * (len(names) + 4),
    ]  # fmt: skip

    for label, per in runs.items():
        own = per[IMPROVED]
        # the ratio over the seeds both ran on
        peers = [
            np.mean(own[both, 0]) / np.mean(c[both, 0])
            for n, c in per.items()
            if n in PEERS and np.any(both := np.isfinite(c[:, 0]) & np.isfinite(own[:, 0]))
        ]
        ratio = f"{max(peers):.2f}x" if peers else "n/a"
        inc_goal, azi_goal = foreign_goal(label)
        n = own.shape[0]
        inc_ok = int(np.sum(own[:, 0] <= inc_goal))
        azi_ok = f"{int(np.sum(own[:, 1] <= azi_goal))}/{n}" if np.all(np.isfinite(own[:, 1])) else "n/a"
        cells = " | ".join(seed_cell(c) for c in per.values())
        cover, honest = "n/a", "n/a"
        if own.shape[1] >= 4 and np.any(ok := np.isfinite(own[:, 2]) & np.isfinite(own[:, 3])):
            cover = fmt_share(float(np.mean(own[ok, 2])))
            honest = f"{np.sqrt(np.mean(own[ok, 3] ** 2)):.2f}"
        lines.append(f"| {label} | {cells} | {ratio} | {inc_ok}/{n}, {azi_ok} | {cover} | {honest} |")
    return "\n".join(lines)


def site_flag(s: Scenario) -> str:
    """The scenario's site as ``--site LAT,LON,DATE,TVD_M`` takes it."""
    site = s.site
    return f"{site.latitude_deg!r},{site.longitude_deg!r},{site.date},{site.depth_m!r}"


def scenario_site(s: Scenario) -> SiteDescription:
    """The site a user gives for the scenario's well: ``--site``, plus ``--field-total``, ``--dip``
    and ``--declination`` where the scenario states its field instead of taking the IGRF's."""
    site = s.site
    if site.field_model == "explicit":
        return site_from_flags(
            site=site_flag(s), field_total_nT=site.total_field_nT, dip_deg=site.dip_deg,
            declination_deg=site.declination_deg,
        )  # fmt: skip
    return site_from_flags(site=site_flag(s))


def scenario_tool_table(s: Scenario) -> dict:
    """The tool file a user writes for the simulated sensor: its axes (the tool's: the simulator
    writes tool axes), convention, radius and angle (the site is on tool x) and ranges."""
    sensor, identity = s.sensor, ["x", "y", "z"]
    return {
        "name": f"{s.name}-sensor",
        "description": f"the sensor of scenario {s.name}, written from its geometry",
        "accelerometer": {
            "axes": identity, "convention": "gravity", "radius_m": sensor.radial_offset_m,
            "angle_deg": 0.0, "range_mps2": sensor.accel.range_mps2, "bias_mps2": sensor.accel.bias_mps2,
        },
        "magnetometer": {
            "axes": identity, "range_nT": sensor.mag.range_nT,
            "bias_nT": float(np.hypot(sensor.mag.bias_nT, sensor.mag.axial_interference_nT)),
        },
        "gyro": {"axes": identity, "range_rps": sensor.gyro.range_rps},
    }  # fmt: skip


def matching_profile(s: Scenario) -> str | None:
    """The first built-in tool profile with the tool's own axes and the gravity convention whose
    radius, angle (absent: 0) and ranges are the simulated sensor's; None if there is none."""
    want = ToolDescription.from_table(scenario_tool_table(s), s.name).meta()
    for name in builtin_tools():
        tool = ToolDescription.load(name)
        have = {"sensor_angle_deg": 0.0, **tool.meta()}
        same = (k in have and bool(np.all(np.isclose(have[k], want[k]))) for k in TOOL_MATCH_KEYS)
        if tool.identity_axes and all(same):
            return name
    return None


def scenario_tool(s: Scenario, folder: Path) -> str | Path:
    """What ``--tool`` is given: the matching built-in profile's name, else a tool file written
    into ``folder`` from the scenario's sensor geometry."""
    name = matching_profile(s)
    if name is not None:
        return name
    path = folder / f"{s.name}-tool.toml"
    path.write_text(tomli_w.dumps(scenario_tool_table(s)))
    return path


def simulate_csv(s: Scenario, path: Path) -> SensorStream:
    """Simulate ``s`` and write it chunk by chunk to the CSV ``path`` with the stream writer (the
    ``rssbench sim --format csv`` path: the CSV keeps none of the meta); returns the stream as
    simulated, with its meta."""
    sim = BhaSimulator(s)
    parts = []
    with StreamWriter(path, meta=sim.meta()) as writer:
        for chunk in sim.chunks():
            writer.write(chunk)
            parts.append(chunk)
    return concatenate(parts)


def mujoco_config(stream: SensorStream, s: Scenario, path: Path) -> tuple[SensorStream, FilterConfig]:
    """What ``rssbench filter PATH --site LAT,LON,DATE,TVD_M --tool TOOL`` builds for the CSV
    ``stream`` read from ``path`` (a written tool file goes beside it)."""
    described = describe(path, scenario_site(s), scenario_tool(s, path.parent)).apply(stream)
    return described, FilterConfig.from_stream(described)


def mujoco_rows(
    scenarios: dict[str, Scenario], settle_s: float, folder: Path, names=FILTER_NAMES
) -> dict[str, Row]:
    """The MuJoCo scenarios through CSV with the site and tool only, and as simulated (full meta)."""
    rows = {}
    for label, s in scenarios.items():
        path = folder / f"mujoco-{label}.csv"
        simulated = simulate_csv(s, path)
        stream, cfg = mujoco_config(read_stream(path), s, path)
        rows[f"MuJoCo: {label}"] = row(
            stream, cfg,
            lambda est, st=stream, c=cfg: score_foreign(est, st, c, settle_s),
            lambda est, st=stream: cover_foreign(est, st, settle_s),
            names, full=(simulated, FilterConfig.from_stream(simulated)),
            honesty=lambda est, st=stream: honesty_foreign(est, st, settle_s),
        )  # fmt: skip
    return rows


def cut(stream: SensorStream, seconds: float) -> SensorStream:
    """The first ``seconds`` of a stream (truth and its extras too)."""
    n = int(np.searchsorted(stream.t_s, stream.t_s[0] + seconds))
    tr = stream.truth
    truth = replace(
        tr, q_nb=tr.q_nb[:n], inc_rad=tr.inc_rad[:n], azi_rad=tr.azi_rad[:n], tf_rad=tr.tf_rad[:n],
        extra={k: v[:n] for k, v in tr.extra.items()},
    )  # fmt: skip
    return SensorStream(
        t_s=stream.t_s[:n], accel_mps2=stream.accel_mps2[:n],
        mag_nT=None if stream.mag_nT is None else stream.mag_nT[:n],
        gyro_rps=None if stream.gyro_rps is None else stream.gyro_rps[:n], truth=truth, meta=stream.meta,
    )  # fmt: skip


def broad_rows(paths: list[Path], seconds: float | None = None, names=FILTER_NAMES) -> dict[str, Row]:
    """The BROAD trials (cut to ``seconds``), configured from their own meta."""
    rows = {}
    for path in paths:
        stream = read_broad(path)
        if seconds is not None:
            stream = cut(stream, seconds)
        # what a user knows: the site (Berlin's latitude: normal gravity), the reference's north
        # (magnetic: declination 0, in the meta)
        given = site_from_flags(latitude_deg=stream.meta["latitude_deg"], declination_deg=0.0)
        stream = describe(None, given).apply(stream)
        cfg = FilterConfig.from_stream(stream)
        rows[f"BROAD: {path.stem}"] = row(
            stream, cfg,
            lambda est, st=stream: score_broad(est, st),
            lambda est, st=stream: cover_broad(est, st),
            names, honesty=lambda est, st=stream: honesty_broad(est, st),
            shifted=lambda est, st=stream: [score_broad_shifted(est, st, k) for k in BROAD_SHIFTS],
        )  # fmt: skip
    return rows


def mujoco_scenarios(seconds: float, quick: bool) -> dict[str, Scenario]:
    """The built-in scenarios (``QUICK_SCENARIOS`` with ``quick``), each lasting ``seconds``."""
    names = QUICK_SCENARIOS if quick else builtin_names()
    return {name: with_overrides(load_scenario(name), duration_s=seconds) for name in names}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (the test's): not results")
    ap.add_argument(
        "--seconds", type=float, help="seconds per foreign stream and scenario (default 120; quick 70)"
    )
    ap.add_argument(
        "--settle", type=float, default=60.0, help="seconds excluded from the errors (default 60)"
    )
    ap.add_argument(
        "--broad", type=Path, default=BROAD_DIR, help=f"BROAD trials folder (default {BROAD_DIR})"
    )
    ap.add_argument(
        "--seeds", type=int, help="seeds per foreign stream in the seeds table (default 5; quick 2; 0: none)"
    )
    args = ap.parse_args(argv)
    seconds = args.seconds or (70.0 if args.quick else 120.0)
    scenarios = foreign_gen.factor_matrix()
    if args.quick:
        scenarios = {k: scenarios[k] for k in QUICK_STREAMS}
    scenarios = {k: replace(s, duration_s=seconds) for k, s in scenarios.items()}
    sims = mujoco_scenarios(seconds, args.quick)
    trials = sorted(args.broad.glob("*.mat")) if args.broad.is_dir() else []
    if args.quick:
        trials = trials[:1]
    note = " (--quick: not results)" if args.quick else ""
    lo, hi = (100 * g for g in COVERAGE_GOAL)
    print(f"# Generalisation: every filter on data the project did not make{note}\n")
    print(f"Foreign streams (tests/foreign_gen.py) and MuJoCo scenarios, {seconds:g} s each, through CSV")
    print("with the site's flags only (MuJoCo: --site LAT,LON,DATE,TVD_M and --tool): inclination RMS /")
    print(f"azimuth RMS (deg, true north) after {args.settle:g} s. BROAD trials: the benchmark's inclination")
    print("RMSE / heading RMSE (deg) over its movement samples. Then rss-ukf's inclination error over the")
    print("better peer's (vqf, imufusion), the share of the same samples whose rss-ukf inclination")
    print(f"error is within its reported 2 sigma (goal {lo:g} % to {hi:g} %), and rss-ukf's errors in")
    print("units of its sigma, RMS (1: honest).\n")
    n_seeds = args.seeds if args.seeds is not None else (2 if args.quick else 5)
    with tempfile.TemporaryDirectory() as tmp:
        rows = foreign_rows(scenarios, args.settle, Path(tmp))
        rows.update(mujoco_rows(sims, args.settle, Path(tmp)))
        runs = seed_runs(scenarios, args.settle, Path(tmp), range(n_seeds)) if n_seeds > 0 else {}
        returned = {k: foreign_gen.returned(s) for k, s in scenarios.items()}
        runs_returned = seed_runs(returned, args.settle, Path(tmp), range(n_seeds)) if n_seeds > 0 else {}
    rows.update(broad_rows(trials, QUICK_BROAD_SECONDS if args.quick else None))
    print(table(rows))
    print(
        f"\n{IMPROVED} inclination RMS (deg, after {args.settle:g} s) with the stream's full metadata and"
        f" with the site and tool only (foreign: no tool; goal: within {META_GOAL_DEG:g} deg):\n"
    )
    print(meta_table(rows))
    print(
        f"\nAblation: {IMPROVED} with one part switched off (or on), on the same streams: the mean"
        " inclination / azimuth (BROAD: heading) error over each group, deg, and the number of the"
        " group's streams whose inclination it makes more than 5 % worse:\n"
    )
    print(ablation_table(rows))
    shift_text = broad_shift_table(rows)
    if shift_text:
        print(
            "\nBROAD, the time alignment (a diagnostic, never a tuning): each filter's mean inclination /"
            " heading RMSE over the trials with its estimate of sample k + shift scored against the"
            " truth of sample k (one sample: 3.5 ms), and the shift that scores best:\n"
        )
        print(shift_text)
    if runs:
        print(
            f"\nThe foreign streams over {n_seeds} seeds (0 to {n_seeds - 1}; seed 0 is the main table's):"
            " each filter's mean inclination RMS (its worst seed) / mean azimuth RMS, deg after"
            f" {args.settle:g} s, on how many seeds {IMPROVED} meets issue 13's goal for the stream"
            f" (inclination / azimuth <= {FOREIGN_GOAL_DEG[0]:g} / {FOREIGN_GOAL_DEG[1]:g}; "
            + ", ".join(f"{k} {i:g} / {a:g}" for k, (i, a) in FOREIGN_GOAL_EXCEPTIONS.items())
            + f"), and {IMPROVED}'s 2-sigma coverage and errors in sigmas (RMS) over all the seeds'"
            " samples together:\n"
        )
        print(seed_table(runs))
    if runs_returned:
        print(
            f"\nThe same streams and seeds on a collar its BHA returns (`foreign_gen.returned`: the white"
            f" lateral vibration and the shocks through a {foreign_gen.LATERAL_MODE_HZ:g} Hz lateral mode, so"
            " that the collar's motion stays bounded, as in a hole; the table above keeps both flat"
            " to DC and unreturned, a stress):\n"
        )
        print(seed_table(runs_returned))
    return 0


if __name__ == "__main__":
    sys.exit(main())
