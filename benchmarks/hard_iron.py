"""Hard iron: rss-ukf with and without its hard-iron estimate over ISCWSA-sized draws.

    python benchmarks/hard_iron.py [--draws 16] [--seed 7] [--quick]

The independent generator's baseline (``tests/foreign_gen.py``: strapdown, 120 r/min, 0.5 g of
vibration, a gyro with its turn-on bias), 120 s per draw, at a random inclination (10-80 deg)
and azimuth, with what a real tool and a real site bring:

- a hard iron drawn from ISCWSA MWD's 1-sigma magnitudes: the magnetometer's bias, 70 nT across
  the tool, and the drill string's axial interference, 220 nT along it;
- a reference field off the true one by a global model's error: the user's field (``--field-total
  --dip``) is the generator's, off by N(0, 150 nT) in its vertical and horizontal parts (the
  declination is the true one: a declination error is an azimuth offset no filter can see).

Each draw is filtered by the compiled rss-ukf as a user runs it (the site's flags, no tool), in
the same process: its default (the hard-iron estimate, ``estimate_mag_bias``, and the field's
error along the tilt direction as a UKF state, ``mag_bias_state``), each of the two off, both
off (the anchor), and the magnetometer for the heading only (``mag_heading_only``, the MWD
practice, which no magnetic error can tilt). The table: each draw's inclination / azimuth RMS
after 60 s, then the RMS over the draws and the share of draws each variant wins, with the
ratio to the anchor.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import foreign_gen as fg
from generalisation import foreign_config, score_foreign
from scipy.spatial.transform import Rotation

from rssbench.filter.registry import make_filter
from rssbench.sim.stream import SensorStream, Truth

#: ISCWSA MWD 1-sigma: magnetometer bias (across), axial interference (along the tool), nT
HARD_IRON_SIGMA_NT = (70.0, 70.0, 220.0)
#: the reference field's error, vertical and horizontal, 1-sigma, nT (a global model's)
FIELD_SIGMA_NT = 150.0
SETTLE_S = 60.0
VARIANTS = {
    "default": {},
    "without the field-error state": {"mag_bias_state": False},
    "without the hard-iron estimate": {"estimate_mag_bias": False},
    "heading-only magnetometer": {"mag_heading_only": True},
    "neither (anchor)": {"estimate_mag_bias": False, "mag_bias_state": False},
}


def draw(rng: np.random.Generator, k: int, duration_s: float) -> tuple[fg.ForeignScenario, dict[str, float]]:
    """One draw: the scenario (its hard iron, attitude, seed) and the site the user gives."""
    h = rng.normal(0.0, HARD_IRON_SIGMA_NT)
    s = replace(
        fg.baseline(), duration_s=duration_s, mag_bias_nT=tuple(float(v) for v in h),
        inc_deg=float(rng.uniform(10.0, 80.0)), azi_deg=float(rng.uniform(0.0, 360.0)), seed=k,
    )  # fmt: skip
    dip = np.deg2rad(s.dip_deg)
    b_h = s.field_nT * np.cos(dip) + rng.normal(0.0, FIELD_SIGMA_NT)
    b_v = s.field_nT * np.sin(dip) + rng.normal(0.0, FIELD_SIGMA_NT)
    site = {
        "field_nT": float(np.hypot(b_h, b_v)), "dip_deg": float(np.rad2deg(np.arctan2(b_v, b_h))),
        "declination_deg": s.declination_deg, "latitude_deg": s.latitude_deg,
    }  # fmt: skip
    return s, site


def stream_of(s: fg.ForeignScenario) -> SensorStream:
    """The generator's columns as a stream, with its truth."""
    cols = fg.generate(s)
    angles = np.column_stack([cols["true_azi_deg"], cols["true_inc_deg"], cols["true_tf_deg"]])
    q = Rotation.from_euler("ZYZ", angles, degrees=True).as_quat(scalar_first=True)
    return SensorStream(
        t_s=cols["t_s"], accel_mps2=np.column_stack([cols[c] for c in fg.ACCEL]),
        mag_nT=np.column_stack([cols[c] for c in fg.MAG]),
        gyro_rps=np.column_stack([cols[c] for c in fg.GYRO]),
        truth=Truth(q, *(np.deg2rad(cols[c]) for c in ("true_inc_deg", "true_azi_deg", "true_tf_deg"))),
    )  # fmt: skip


def run(draws: int, seed: int, duration_s: float = 120.0, settle_s: float = SETTLE_S) -> np.ndarray:
    """``(draws, variants, 2)``: each draw's inclination and azimuth RMS (deg) per variant."""
    rng = np.random.default_rng(seed)
    out = np.zeros((draws, len(VARIANTS), 2))
    for k in range(draws):
        s, site = draw(rng, k, duration_s)
        stream, cfg = foreign_config(stream_of(s), site)
        for j, options in enumerate(VARIANTS.values()):
            c = replace(cfg, options={**cfg.options, **options})
            out[k, j] = score_foreign(make_filter("rss-ukf", c).run(stream), stream, c, settle_s)
    return out


def table(results: np.ndarray, names: list[str] | None = None) -> str:
    """The per-variant summary: RMS over the draws, its ratio to the anchor (the last variant),
    the draws won; ``names`` one per variant (default: :data:`VARIANTS`')."""
    rms = np.sqrt(np.mean(results**2, axis=0))
    anchor = rms[-1]
    lines = [
        "| variant | inclination RMS over the draws (deg) | ratio | azimuth RMS (deg) | ratio "
        "| draws won: inc / azi |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for j, name in enumerate(names or list(VARIANTS)):
        others = np.delete(results, j, axis=1)
        won = [int(np.sum(results[:, j, a] < others[:, :, a].min(axis=1))) for a in (0, 1)]
        lines.append(
            f"| {name} | {rms[j, 0]:.3f} | {rms[j, 0] / anchor[0]:.2f}x | {rms[j, 1]:.3f} | "
            f"{rms[j, 1] / anchor[1]:.2f}x | {won[0]} / {won[1]} of {len(results)} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=16)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="two 70 s draws (the test's): not results")
    args = ap.parse_args(argv)
    draws, seconds = (2, 70.0) if args.quick else (args.draws, 120.0)
    results = run(draws, args.seed, seconds)
    print(f"# rss-ukf's hard-iron estimate over {draws} ISCWSA-sized draws (seed {args.seed})\n")
    print(f"Inclination / azimuth RMS after {SETTLE_S:g} s, deg, per draw:\n")
    print("| draw | " + " | ".join(VARIANTS) + " |")
    print("|---:|" + "---:|" * len(VARIANTS))
    for k, r in enumerate(results):
        print(f"| {k} | " + " | ".join(f"{inc:.3f} / {azi:.3f}" for inc, azi in r) + " |")
    print()
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
