"""Drilling scenarios: nested dataclasses with documented defaults, loaded from TOML and validated.

Every field carries its allowed range in its metadata; :func:`load_scenario` rejects an unknown
key, a wrong type or an out-of-range value with one line naming the file, the key path, the
value and what is allowed. :func:`dump_scenario` writes the resolved scenario (every default
filled in) so that an output folder always says exactly what produced it.

Units are in the key names; angles are degrees here (the user's edge) and radians inside.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields, is_dataclass
from importlib import resources
from pathlib import Path
from typing import Any, get_type_hints

import tomli_w

from rssbench.errors import InputError
from rssbench.sim.tomlfile import parse_toml


def num(default: float, lo: float, hi: float, doc: str = "") -> Any:
    """A float field with an inclusive allowed range."""
    return field(default=default, metadata={"range": (lo, hi), "doc": doc})


def choice(default: str, options: tuple[str, ...], doc: str = "") -> Any:
    return field(default=default, metadata={"choices": options, "doc": doc})


@dataclass(frozen=True)
class SiteSpec:
    """Where on earth: gravity, the geomagnetic field (IGRF or explicit), the earth rate."""

    latitude_deg: float = num(36.0, -90.0, 90.0)
    longitude_deg: float = num(118.5, -180.0, 360.0)
    date: str = field(default="2026-12-01", metadata={"doc": "ISO date for the geomagnetic model"})
    depth_m: float = num(2500.0, 0.0, 12000.0, "true vertical depth (IGRF altitude = -depth)")
    g_mps2: float = num(9.78, 9.7, 9.9)
    earth_rate_deg_per_h: float = num(15.041, 0.0, 20.0)
    field_model: str = choice("igrf", ("igrf", "explicit"))
    total_field_nT: float = num(52507.0, 20000.0, 70000.0, "used when field_model = 'explicit'")
    dip_deg: float = num(54.4, -90.0, 90.0, "used when field_model = 'explicit'")
    declination_deg: float = num(-7.2, -180.0, 180.0, "used when field_model = 'explicit'")
    field_uncertainty: str = choice(
        "iscwsa",
        ("iscwsa", "none"),
        "the true field at the tool differs from the model field (IGRF or explicit, what a user is "
        "handed and the stream's meta reports) by a seeded draw of total-field, dip and declination "
        "errors with the 1-sigma values below (rssbench.sim.mujoco_sim.site_field); none: the model "
        "field is exact",
    )
    total_field_sigma_nT: float = num(
        130.0,
        0.0,
        5000.0,
        "1-sigma of the model's total-field error: the ISCWSA-2000 global-model value, which BGGM "
        "validations reproduce (136 nT; Maus and Nair, ISCWSA meeting 33, HDGM release)",
    )
    dip_sigma_deg: float = num(
        0.2,
        0.0,
        5.0,
        "1-sigma of the model's dip error: an assumption of the same order as the global models' "
        "(not a term of the ISCWSA MWD Rev4/Rev5 tables, which carry declination only)",
    )
    declination_sigma_deg: float = num(
        0.36, 0.0, 10.0, "1-sigma of the model's declination error: ISCWSA MWD DECG (global model)"
    )


@dataclass(frozen=True)
class HoleSpec:
    inc_deg: float = num(30.0, 0.0, 120.0)
    azi_deg: float = num(84.0, 0.0, 360.0, "true azimuth")
    diameter_in: float = num(8.5, 4.0, 26.0)


@dataclass(frozen=True)
class BhaSpec:
    """The rotating collar (the steering unit) and the lumped BHA it stands for."""

    collar_od_in: float = num(6.75, 3.0, 12.0)
    collar_id_in: float = num(2.8125, 0.5, 8.0)
    length_m: float = num(4.0, 0.5, 20.0, "modelled collar section (steering unit)")
    density_kgpm3: float = num(7850.0, 1000.0, 20000.0)
    bha_inertia_kgm2: float = num(
        130.0, 0.1, 5000.0, "polar inertia of the whole BHA (200 m of 6.75 in collars)"
    )
    lateral_stiffness_Npm: float = num(
        2.0e6, 1.0e3, 1.0e9, "lateral stiffness at the steering unit: bit side-cutting and BHA bending"
    )
    lateral_damping_Nspm: float = num(2.0e4, 0.0, 1.0e7)
    axial_stiffness_Npm: float = num(5.0e7, 1.0e5, 1.0e10, "bit-rock contact stiffness")
    axial_damping_Nspm: float = num(3.0e5, 0.0, 1.0e8, "bit-rock contact damping (about critical)")
    wall_friction: float = num(0.3, 0.0, 1.5)


@dataclass(frozen=True)
class DriveSpec:
    """Rotation: prescribed rpm at the collar, a PI-controlled top drive turning the string
    (stick-slip), or sliding (the collar held still, a mud motor turning the bit)."""

    mode: str = choice("prescribed", ("prescribed", "string", "sliding"))
    rpm: float = num(60.0, 0.0, 400.0, "prescribed collar rpm, or top-drive rpm in string mode")
    rpm_swing: float = num(0.0, 0.0, 200.0, "sinusoidal fluctuation amplitude, r/min (prescribed)")
    rpm_swing_period_s: float = num(20.0, 0.1, 1000.0)
    string_stiffness_Nm_per_rad: float = num(314.0, 1.0, 1.0e6, "GJ/L: 3,000 m of 5 in drill pipe")
    string_damping_Nms_per_rad: float = num(20.0, 0.0, 1.0e5)
    pipe_inertia_kgm2: float = num(
        280.0,
        0.0,
        1.0e5,
        "polar inertia of the drill pipe (3,000 m of 5 in: 280); string mode lumps a third of it "
        "with the BHA at the collar (J = J_BHA + J_pipe / 3, the first torsional mode's "
        "approximation), so the first mode's period is 2 pi sqrt(J / string_stiffness)",
    )
    top_drive_kp_Nms_per_rad: float = num(
        5000.0,
        100.0,
        1.0e6,
        "string mode: the top drive's PI speed controller, proportional gain (torque per rad/s of "
        "speed error); far above the string's impedance sqrt(k J) (about 260), a stiff drive",
    )
    top_drive_ki_Nm_per_rad: float = num(
        8000.0,
        0.0,
        1.0e5,
        "the PI controller's integral gain (torque per rad of accumulated lag), so that the mean "
        "speed is the command under the bit's torque; ki / (2 pi kp) is the speed loop's recovery "
        "bandwidth (0.25 Hz here; 0.1-1 Hz for a real drive); 0: proportional only, the mean speed "
        "sags by torque / kp. ki * 0.05 s (the control block) must stay below kp",
    )
    motor_rpm: float = num(
        0.0,
        0.0,
        400.0,
        "sliding mode: the mud motor's bit speed; the bit turns while the collar stands still, so "
        "the tri-cone mesh excitation (weight-on-bit and lateral vibration) runs at "
        "bit.mesh_lobes x motor_rpm; 0: no motor (a bit at rest). Not used in the other modes",
    )


@dataclass(frozen=True)
class BitSpec:
    """Bit-rock interaction: weight on bit, tri-cone mesh excitation, Stribeck bit torque."""

    wob_kN: float = num(80.0, 0.0, 500.0)
    mesh_lobes: float = num(3.0, 1.0, 12.0, "excitation harmonic of the rotary speed (tri-cone: 3)")
    mesh_axial: float = num(0.15, 0.0, 1.0, "axial force amplitude, fraction of WOB")
    mesh_lateral: float = num(0.03, 0.0, 1.0, "lateral force amplitude, fraction of WOB")
    mu_static: float = num(0.0, 0.0, 3.0, "bit friction coefficient at rest (0: no bit torque)")
    mu_dynamic: float = num(0.0, 0.0, 3.0)
    stribeck_speed_rps: float = num(1.0, 0.01, 100.0, "speed scale of the velocity weakening, rad/s")
    radius_m: float = num(0.108, 0.02, 0.5)


@dataclass(frozen=True)
class RibSpec:
    """Three steering ribs at 120 deg; a rib extends while it passes the push direction."""

    # defaults of the pad hydraulics (not fields: no annotation): 100 bar x 20 cm^2 = 20 kN
    PAD_PRESSURE_BAR = 100.0
    PAD_PISTON_AREA_CM2 = 20.0

    enabled: bool = True
    target_toolface_deg: float = num(0.0, 0.0, 360.0, "steering direction (the ribs push opposite)")
    steering_ratio: float = num(
        1.0, 0.0, 1.0, "duty cycle: the fraction of each steering cycle spent steering (rssbench.sim.ribs)"
    )
    steering_cycle_s: float = num(10.0, 0.1, 1000.0)
    window_deg: float = num(120.0, 1.0, 360.0, "arc of the turn over which a rib is extended")
    ramp_deg: float = num(20.0, 0.0, 180.0, "arc over which a rib ramps out and back in (hydraulic)")
    max_extension_mm: float = num(25.0, 1.0, 100.0, "pad stroke")
    force_kN: float = num(
        20.0,
        0.0,
        500.0,
        "hydraulic pad force when fully on: pressure_bar x piston_area_cm2 where either of those is "
        "off its default (a given force_kN is then replaced); with both at their defaults (100 bar "
        "x 20 cm^2 = 20 kN) a given force_kN sets the force directly, as in older files",
    )
    damping_Nspm: float = num(2.0e4, 1.0, 1.0e7, "hydraulic flow limit: pad speed = force / damping")
    retract_stiffness_Npm: float = num(2.0e4, 0.0, 1.0e7, "spring pulling an idle pad back in")
    lead: str = choice(
        "adaptive",
        ("adaptive", "hydraulic", "none", "fixed"),
        "open the window early for the pad's travel to the wall (rssbench.sim.ribs); fixed: lead_deg",
    )
    lead_deg: float = num(0.0, -180.0, 180.0, "the lead when lead = 'fixed', degrees of collar turn")
    pressure_bar: float = num(
        PAD_PRESSURE_BAR,
        0.0,
        500.0,
        "pressure drop across the pad pistons (bore to annulus) when a pad is fully on; the pad "
        "force is this times piston_area_cm2",
    )
    piston_area_cm2: float = num(PAD_PISTON_AREA_CM2, 0.1, 100.0, "pad piston area")

    def __post_init__(self) -> None:
        # The pad force is pressure x area (1 bar x 1 cm^2 = 10 N). Both at their defaults, the
        # force is force_kN as given (files written before the pressure existed, and a resolved
        # dump varied in force_kN, keep their force); either set, it derives the force.
        if (self.pressure_bar, self.piston_area_cm2) != (self.PAD_PRESSURE_BAR, self.PAD_PISTON_AREA_CM2):
            object.__setattr__(self, "force_kN", self.pressure_bar * self.piston_area_cm2 / 100.0)


@dataclass(frozen=True)
class DrillingSpec:
    """The bit drilling ahead and the hole it cuts (``rssbench.sim.borehole``): the steering model
    turns the pads' revolution-averaged side force into the hole's curvature."""

    rop_m_per_h: float = num(
        0.0,
        0.0,
        3600.0,
        "rate of penetration; 0: the bit does not advance and the hole is the straight tube of "
        "[hole]. The steering model is kinematic (curvature per metre, whatever the speed), so a "
        "rate far above a real one (5-60 m/h) is a time compression of the slow axis",
    )
    start_md_m: float = num(1000.0, 0.0, 20000.0, "the bit's measured depth at t = 0")
    dls_max_deg_per_30m: float = num(8.0, 0.0, 30.0, "the tool's maximum dogleg severity")
    side_force_at_max_kN: float = num(
        0.0,
        0.0,
        1000.0,
        "revolution-mean side force for the maximum dogleg; 0: the ribs' at steering ratio 1, from "
        "the schedule's geometry (so that a steering ratio r builds at r times the maximum)",
    )
    build_tendency_deg_per_30m: float = num(0.0, -10.0, 10.0, "formation/BHA tendency: + builds")
    walk_deg_per_30m: float = num(0.0, -10.0, 10.0, "formation walk: + turns right")


@dataclass(frozen=True)
class ControlSpec:
    """Steering in a closed loop (``rssbench.hil.closed_loop``, what ``rssbench sim`` runs): the pads
    timed from a filter's toolface, and an attitude controller (``rssbench.sim.control``) that sets
    the target toolface and steering ratio from the filter's inclination and azimuth."""

    toolface: str = choice(
        "truth",
        ("truth", "filter"),
        "the toolface the pads are timed from: the true one, or the filter's (its error then "
        "becomes a steering error; strapdown sensors only)",
    )
    filter: str = field(
        default="rss-ukf", metadata={"doc": "the filter in the loop (rssbench filter --list)"}
    )
    mode: str = choice(
        "off",
        ("off", "hold", "build"),
        "off: the [ribs] target and steering ratio; hold: keep the attitude measured at engage_after_s; "
        "build: steer to target_inc_deg / target_azi_deg, then hold",
    )
    target_inc_deg: float = num(0.0, 0.0, 120.0, "build: the target inclination")
    target_azi_deg: float = num(0.0, 0.0, 360.0, "build: the target azimuth (true)")
    hold_azimuth: bool = field(
        default=True, metadata={"doc": "steer the azimuth too (off: inclination only)"}
    )
    engage_after_s: float = num(
        5.0, 0.0, 1.0e6, "the controller and the filter's toolface take over after this"
    )
    lookahead_m: float = num(
        3.0,
        1.0,
        1000.0,
        "the hole an attitude error is steered out over: twice the sensor's 1.5 m behind the bit",
    )
    integral_m: float = num(
        12.0, 1.0, 1.0e5, "integral time, in metres drilled (formation tendency): 4 lookaheads"
    )
    rate_deg_per_30m: float = num(0.0, 0.0, 30.0, "the most dogleg the controller asks for; 0: the tool's")


@dataclass(frozen=True)
class AccelSpec:
    bias_mps2: float = num(0.004, 0.0, 1.0, "ISCWSA MWD 1-sigma")
    scale: float = num(5e-4, 0.0, 0.1)
    misalignment_deg: float = num(0.1, 0.0, 5.0)
    noise_mps2: float = num(0.01, 0.0, 10.0)
    range_mps2: float = num(160.0, 1.0, 10000.0, "saturation (about 16 g)")
    lsb_mps2: float = num(0.0005, 0.0, 1.0, "quantisation step")
    quartz_dynamics: bool = True
    colored_noise: bool = False


@dataclass(frozen=True)
class MagSpec:
    bias_nT: float = num(70.0, 0.0, 10000.0, "ISCWSA MWD 1-sigma")
    scale: float = num(1.6e-3, 0.0, 0.1)
    misalignment_deg: float = num(0.1, 0.0, 5.0)
    noise_nT: float = num(10.0, 0.0, 10000.0)
    range_nT: float = num(100000.0, 1000.0, 1.0e6)
    lsb_nT: float = num(1.0, 0.0, 1000.0)
    axial_interference_nT: float = num(
        220.0,
        0.0,
        1.0e5,
        "1-sigma of the drill string's magnetisation at the sensor, a field along the tool axis (z): "
        "ISCWSA MWD AMIL, 220 nT; drawn once per run from the seed (a constant of the run, like a "
        "bias, on the ideal field before the sensor's own errors); 0: none",
    )


@dataclass(frozen=True)
class GyroSpec:
    bias_rps: float = num(
        0.003,
        0.0,
        1.0,
        "1-sigma of the turn-on bias per axis, 0.17 deg/s: an assumption for an MEMS rate gyro at "
        "downhole temperature (industrial MEMS datasheets give a bias repeatability of tenths of a "
        "deg/s over temperature; an MWD-grade unit is calibrated to about that)",
    )
    scale: float = num(1e-3, 0.0, 0.1)
    misalignment_deg: float = num(0.1, 0.0, 5.0)
    noise_rps: float = num(0.001, 0.0, 10.0)
    range_rps: float = num(60.0, 0.1, 1000.0)
    lsb_rps: float = num(0.0, 0.0, 1.0)
    bias_walk_rps_per_sqrt_s: float = num(
        2e-5,
        0.0,
        0.1,
        "random walk of the bias per axis (rate random walk), rad/s per sqrt(s): 2e-5 is about "
        "250 deg/h/sqrt(h), an assumption for a vibrating downhole MEMS gyro (the bias wanders "
        "0.015 deg/s in 3 minutes, a tenth of its turn-on value); 0: a constant bias",
    )


@dataclass(frozen=True)
class SensorSpec:
    mounting: str = choice("strapdown", ("strapdown", "roll-stabilised"))
    distance_behind_bit_m: float = num(1.5, 0.0, 20.0)
    radial_offset_m: float = num(0.0, 0.0, 0.2)
    sample_rate_hz: float = num(100.0, 1.0, 1000.0)
    physics_rate_hz: float = num(1000.0, 100.0, 20000.0)
    stabilised_toolface_deg: float = num(0.0, 0.0, 360.0, "roll-stabilised unit: the toolface it is held at")
    accel: AccelSpec = field(default_factory=AccelSpec)
    mag: MagSpec = field(default_factory=MagSpec)
    gyro: GyroSpec = field(default_factory=GyroSpec)
    sag_deg: float = num(
        0.2,
        0.0,
        5.0,
        "BHA sag: the tool (sensor) axis tilted toward the hole's low side by sag_deg x sin(inc), "
        "so the tool reads an inclination that much lower than the hole's (ISCWSA MWD SAG, 0.2 deg, "
        "weight sin I); the truth columns are the tool's attitude, true_hole_inc_deg and "
        "true_hole_azi_deg the hole's",
    )


@dataclass(frozen=True)
class Scenario:
    name: str = "custom"
    description: str = ""
    duration_s: float = num(60.0, 0.01, 30.0 * 86400.0)
    seed: int = field(default=0, metadata={"range": (0, 2**63 - 1)})
    site: SiteSpec = field(default_factory=SiteSpec)
    hole: HoleSpec = field(default_factory=HoleSpec)
    bha: BhaSpec = field(default_factory=BhaSpec)
    drive: DriveSpec = field(default_factory=DriveSpec)
    bit: BitSpec = field(default_factory=BitSpec)
    ribs: RibSpec = field(default_factory=RibSpec)
    drilling: DrillingSpec = field(default_factory=DrillingSpec)
    control: ControlSpec = field(default_factory=ControlSpec)
    sensor: SensorSpec = field(default_factory=SensorSpec)
    noise: dict[str, float] = field(default_factory=dict, metadata={"doc": "overrides of NoiseParams"})

    def check(self, source: str = "scenario") -> Scenario:
        """Cross-field checks that one field's range cannot express."""
        if self.bha.collar_id_in >= self.bha.collar_od_in:
            raise InputError(f"{source}: bha.collar_id_in {self.bha.collar_id_in} must be below collar_od_in")
        if self.bha.collar_od_in >= self.hole.diameter_in:
            raise InputError(
                f"{source}: bha.collar_od_in {self.bha.collar_od_in} must be below hole.diameter_in"
            )
        if self.sensor.distance_behind_bit_m > self.bha.length_m:
            raise InputError(
                f"{source}: sensor.distance_behind_bit_m {self.sensor.distance_behind_bit_m} is beyond "
                f"the collar (bha.length_m = {self.bha.length_m})"
            )
        ratio = self.sensor.physics_rate_hz / self.sensor.sample_rate_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise InputError(
                f"{source}: sensor.physics_rate_hz / sample_rate_hz = {ratio:g}, expected a whole number"
            )
        if self.bit.mu_dynamic > self.bit.mu_static:
            raise InputError(f"{source}: bit.mu_dynamic {self.bit.mu_dynamic} must not exceed mu_static")
        if self.sensor.radial_offset_m > 0.5 * self.bha.collar_id_in * 0.0254 + 0.03:
            raise InputError(
                f"{source}: sensor.radial_offset_m {self.sensor.radial_offset_m} is outside the tool"
            )
        from rssbench.sim.noise import NoiseParams

        NoiseParams.from_dict(self.noise, source=f"{source}: noise")
        self._check_date(source)
        return self

    def _check_date(self, source: str) -> None:
        """``site.date`` an ISO date inside the IGRF model's range (when the field comes from it),
        checked with the rest of the file, before anything is written."""
        import datetime

        from rssbench.sim.geomag import model_date_range

        try:
            when = datetime.date.fromisoformat(self.site.date)
        except (TypeError, ValueError):
            date = self.site.date
            raise InputError(f"{source}: site.date = {date!r}, expected an ISO date YYYY-MM-DD") from None
        if self.site.field_model != "igrf":
            return
        first, last = model_date_range()
        if not first <= when <= last:
            raise InputError(
                f"{source}: site.date = {self.site.date!r} is outside the IGRF model's range "
                f"{first.isoformat()} to {last.isoformat()}"
            )


def _from_mapping(cls: type, data: dict[str, Any], path: str, source: str) -> Any:
    hints = get_type_hints(cls)
    known = {f.name: f for f in fields(cls)}
    values: dict[str, Any] = {}
    for key, value in data.items():
        where = f"{path}{key}"
        if key not in known:
            raise InputError(f"{source}: unknown key {where!r}, expected one of {sorted(known)}")
        f = known[key]
        hint = hints[key]
        if is_dataclass(hint):
            if not isinstance(value, dict):
                raise InputError(f"{source}: {where} = {value!r}, expected a table")
            values[key] = _from_mapping(hint, value, f"{where}.", source)
            continue
        if key == "noise":
            if not isinstance(value, dict):
                raise InputError(f"{source}: {where} = {value!r}, expected a table")
            values[key] = dict(value)
            continue
        values[key] = _check_value(hint, f, value, where, source)
    return cls(**values)


def _check_value(hint: Any, f: dataclasses.Field, value: Any, where: str, source: str) -> Any:
    if hint is bool:
        if not isinstance(value, bool):
            raise InputError(f"{source}: {where} = {value!r}, expected true or false")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise InputError(f"{source}: {where} = {value!r}, expected a string")
        options = f.metadata.get("choices")
        if options and value not in options:
            raise InputError(f"{source}: {where} = {value!r}, expected one of {list(options)}")
        return value
    if hint in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{source}: {where} = {value!r}, expected a number")
        if hint is int and not isinstance(value, int):
            raise InputError(f"{source}: {where} = {value!r}, expected a whole number")
        lo, hi = f.metadata.get("range", (float("-inf"), float("inf")))
        if not (lo <= value <= hi):
            raise InputError(f"{source}: {where} = {value!r} is out of range, allowed {lo:g} to {hi:g}")
        return hint(value)
    raise AssertionError(f"unhandled field type {hint} at {where}")


def scenario_from_dict(data: dict[str, Any], source: str = "scenario") -> Scenario:
    return _from_mapping(Scenario, data, "", source).check(source)


def builtin_names() -> list[str]:
    folder = resources.files("rssbench.models") / "scenarios"
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_description(name: str) -> str:
    """The ``description`` of the built-in scenario ``name``, read from its file alone: what
    ``rssbench sim --list`` prints, without validating the file (:func:`load_scenario` does), so that
    the listing imports neither numpy nor the IGRF model (issue 18; the tests load every built-in)."""
    source = f"built-in scenario {name}"
    raw = (resources.files("rssbench.models") / "scenarios" / f"{name}.toml").read_bytes()
    return str(parse_toml(raw, source).get("description", ""))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a TOML file by path."""
    text_path = Path(name_or_path)
    if text_path.suffix == ".toml" or text_path.exists():
        if not text_path.is_file():
            raise InputError(f"{text_path}: no such scenario file")
        source = str(text_path)
        raw = text_path.read_bytes()
    else:
        names = builtin_names()
        if str(name_or_path) not in names:
            raise InputError(
                f"scenario {str(name_or_path)!r}: not a file and not built in, expected one of {names}"
            )
        source = f"built-in scenario {name_or_path}"
        raw = (resources.files("rssbench.models") / "scenarios" / f"{name_or_path}.toml").read_bytes()
    return scenario_from_dict(parse_toml(raw, source), source)


def scenario_to_dict(s: Any) -> dict[str, Any]:
    return dataclasses.asdict(s)


def dump_scenario(s: Scenario, path: str | Path) -> Path:
    """Write the resolved scenario as TOML (loads back to an equal Scenario)."""
    path = Path(path)
    path.write_text(
        f"# resolved scenario {s.name!r}: every default filled in\n" + tomli_w.dumps(scenario_to_dict(s))
    )
    return path


def with_known_field(s: Scenario) -> Scenario:
    """``s`` in a world whose magnetic field is the model field the filters are handed: no
    ISCWSA field errors (``site.field_uncertainty = "none"``) and no drill-string magnetisation
    (``sensor.mag.axial_interference_nT = 0``). What a measure of a filter's own error needs: no
    filter handed the model field can remove those, and they are the same for every filter."""
    sensor = dataclasses.replace(s.sensor, mag=dataclasses.replace(s.sensor.mag, axial_interference_nT=0.0))
    return dataclasses.replace(s, site=dataclasses.replace(s.site, field_uncertainty="none"), sensor=sensor)


def with_overrides(s: Scenario, duration_s: float | None = None, seed: int | None = None) -> Scenario:
    """The scenario with command-line overrides, validated like the file."""
    data = scenario_to_dict(s)
    if duration_s is not None:
        data["duration_s"] = duration_s
    if seed is not None:
        data["seed"] = seed
    return scenario_from_dict(data, "command line")
