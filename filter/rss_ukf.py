"""``rss-ukf``: an error-state quaternion UKF for a rotating, steering, vibrating tool.

Beyond the paper's filter (which rotates its state at the earth rate only):

- attitude on the manifold: nominal ``q_nb`` plus a 3-D attitude error ``dtheta`` (body frame,
  ``q = q_nom ⊗ exp(dtheta)``), covariance on the error only (USQUE-style: every sigma point
  is propagated through the exact quaternion kinematics, then expressed relative to the new
  nominal attitude);
- propagation with the measured rotation: the gyro minus its estimated bias minus the earth rate
  in the tool frame, or, without a gyro, the rate of the magnetic toolface about the tool axis;
- the accelerometer as the input of a velocity (the default, ``use_velocity_state``): the
  sensor's velocity in the navigation frame is a state, ``v' = g_n - C_nb G`` (the reading at the
  attitude the delayed accelerometer saw, the known centripetal and tangential acceleration of a
  sensor ``radial_offset_m`` off the axis removed, and, where the stream carries the paper's
  noise model, that model's deterministic part), and it is measured as zero with the spread of a
  real velocity (``velocity_std_mps`` over ``velocity_tau_s``; at rest, detected as VQF does, to
  ``rest_velocity_std_mps``). A body whose velocity stays bounded (a BHA in its hole, a hand) has
  a mean acceleration that goes to zero, so a tilt error shows as a growing velocity whatever
  vibration, taps, rib pushes or motion do in between. What integrating adds to the velocity's
  variance is the accelerometer's white noise, measured from the readings' second differences
  (``_white_noise``), or less where the velocity input's own increments over 2 s and 8 s show
  that less of it walks (``_walk``: a bounded vibration is real motion, not a walk);
- with the velocity state and a gravity the user gave (a site's normal gravity, ``--gravity``):
  the accelerometer's bias, from the vertical specific force, which a tilt error leaves alone
  (``_update_accel_bias``: a 3-state Kalman filter beside the UKF, one update per second, its
  prior the tool's ``bias_mps2``; ``accel_bias_velocity_integral``, off by default, sums the
  windows as one bounded velocity's instead); on a tool turning about its axis this is the axial bias, the
  one no rotation separates from the tilt. Only the part the data determined is taken off the
  readings. Without a given gravity, gravity is estimated instead (``_update_gravity``): the two
  are then one unknown;
- with the velocity state and a gyro, where nobody gave the sensor's radius: its lever arm,
  from the body-frame residual of the reading, which the rotation makes ``-(w x (w x r) + w' x
  r)`` (``_update_lever_arm``, the same windowed Kalman filter): a spinning tool shows the radial
  components, a hand turning the sensor all three;
- the magnetometer's hard iron (its bias, the drill string's magnetisation), from the residual
  against the reference field across what heading and toolface errors move, in the seconds the
  tool turns a whole turn (``_update_mag_bias``, the same windowed Kalman filter, five states
  with the reference field's two errors; prior the tool's magnetometer ``bias_nT``): a spinning
  tool's lateral hard iron to a few nT, its axial part as well as the site's field allows; a
  sensor that does not turn (a hand, a sliding or roll-stabilised tool) is left alone;
- what the magnetometer still holds of a bias where it would tilt the attitude (the site
  field's error and the undetermined hard iron, along the direction across the field and
  magnetic east) as a tenth state, a navigation-frame field (``_hx``): the accelerometer
  separates it from the tilt over time, so that an axial magnetisation no longer tilts the
  inclination, and the reported sigma carries it; held at its estimate until the tool has
  turned half a turn a second for a whole window (``_spin``: before, an accelerometer offset
  would pass for it);
- or (``use_velocity_state`` off) the accelerometer as a measurement of gravity with white
  vibration ``accel_std_mps2``, with optionally a first-order Gauss-Markov disturbance
  acceleration state in the tool frame (rib pushes, wall contact) or a body-fixed bias state;
- the magnetometer in the same update (inclination-only when there is no magnetometer);
- the sensors' group delays (stream meta ``sensor_delay_s``, ``mag_delay_s``, ``gyro_delay_s``):
  the gyro's reading is ``gyro_delay_s`` late, so the attitude it carries is that long ago; each
  measurement is predicted at its own delay relative to the gyro's, ``q ⊗ exp(-w (delay -
  gyro_delay))``, and the estimate is carried forward to its time stamp, ``q ⊗ exp(w
  gyro_delay)`` (a tool whose chains share one anti-alias filter has no relative delay at all);
- an optional innovation gate (off by default: on the MuJoCo runs it did worse than none, see
  the ablation in docs/results.md): a sample whose squared Mahalanobis distance exceeds 4x the chi-square
  99.9% point (a wall impact, a saturated axis) is de-weighted in proportion (Huber-like) and
  flagged ``GATED``.

- bad input never stops it and never makes it emit NaN: non-finite samples (``MISSING``), readings
  at a sensor's full scale on any axis (``SATURATED``, ranges from the stream meta: one number, or
  three for the x, y and z axes), gaps in time (``GAP``),
  repeated or backward time (not used), a magnetometer whose total field or dip is off the
  reference (``MAG_DISTURBED``: accelerometer-only update); before the first usable sample it
  reports a finite know-nothing estimate (sigma pi, ``SETTLING``);
- without a field model (a foreign file) the reference field's total and dip are learnt from
  attitude-free terms, ``|B|`` and ``<G . B> / g`` (gravity with the lever arm's turning term
  removed);
- gravity is estimated online where nobody gave a site or ``--gravity`` (and, with the velocity
  state, where the bias is not estimated): the length of the accelerometer's mean in the
  navigation frame (``_update_gravity``);
- coarse alignment under any motion: with a gyro, the first ``gyro_align_s`` seconds of
  accelerometer and magnetometer are averaged in the frame the gyro carries along
  (``_align_gyro``), so that vibration averages out whether the tool spins, sticks and slips or
  is turned by hand; without one, terms invariant to a spin about the tool axis are averaged
  over the first ``align_s`` seconds (``_align``);
- the tuning is per sample at ``reference_rate_hz`` (100 Hz) and scaled to the stream's rate
  (``R`` with the rate, the gyro noise as a density), so that the filter has the same time
  constants at 33 Hz and at 400 Hz;
- the gyro's white noise measured from its readings' second differences (``_gyro_white``, per
  axis, the quietest axis' used) where the gyro gives the rate, never below the prior
  ``gyro_noise_rps`` (which also stands for what no second difference sees);
- without a magnetometer (no magnetometer columns, ``use_mag`` off, or no reference field yet)
  the azimuth cannot be known: every such sample is flagged ``NO_MAGNETOMETER``, its azimuth is
  the free-running heading (finite: 0 at the start, then the gyro's integral) and its azimuth
  sigma is pi (180 deg); inclination and toolface are unaffected;
- without a heading (initialised without a magnetometer) the horizontal earth rate is not known
  either: only its vertical part, the same at every heading, is taken off the gyro, and the tenth
  state (the field's error, which needs a magnetometer) is the horizontal part's component across
  the tool's azimuth at the alignment, the one that tilts the inclination (``earth_rate_state``,
  ``_earth_direction``).

State ``x = [dtheta (3), gyro bias (3), third block (3)]``: the third block is the velocity
(default), or the vibration state (``use_vibration_state``, which takes precedence), or with
``use_accel_bias`` and no velocity state a body-fixed accelerometer offset, or unused. Options
(``FilterConfig.options``) switch each part off for the ablation table.
:class:`rssbench.filter.kernels.rss.FastRssUKF` is this filter compiled (what the registry serves);
this class is its test oracle.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from rssbench.filter.calibration import Calibration
from rssbench.filter.geometry.attitude import (
    earth_rate_ned,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_to_dcm,
    quat_to_rotvec,
    quat_to_survey,
    rotate_to_body,
    rotate_to_nav,
    rotvec_to_quat,
    survey_to_quat,
    turn_angle,
    wrap_pi,
)
from rssbench.filter.geometry.survey import magnetic_toolface
from rssbench.filter.interface.base import AttitudeEstimate, AttitudeFilter, FilterConfig
from rssbench.filter.interface.guard import (
    MIN_ACCEL_MPS2,
    MIN_FIELD_NT,
    RANGE_KEYS,
    RESTART_GAP_S,
    full_scales,
)
from rssbench.filter.interface.guard import PHYSICAL_LIMITS as _LIMITS
from rssbench.filter.unscented.sigma_points import MerweScaledSigmaPoints
from rssbench.filter.unscented.transform import unscented_transform
from rssbench.filter.unscented.ukf import UnscentedKalmanFilter
from rssbench.sim.noise import ColoredNoise, NoiseParams
from rssbench.sim.stream import GAP_FACTOR, Quality, SensorFrame

#: chi-square 99.9% points for 3, 4 and 6 degrees of freedom, times a margin: drilling vibration is
#: not Gaussian, and gating every sample beyond 99.9% de-weights a third of a steering run
#: (measured: worse than no gate, docs/results.md); only gross outliers (impacts) are gated
GATE_MARGIN = 4.0
GATE_CHI2 = {3: 16.27 * GATE_MARGIN, 4: 18.47 * GATE_MARGIN, 6: 22.46 * GATE_MARGIN}

# The guard's physical limits (filter/interface/guard.py, ``_LIMITS`` here) cap, per axis, the
# full scales the stream states (the guard's :func:`~rssbench.filter.interface.guard.full_scales`):
# rss-ukf applies them itself (``_limits``), checks the dead magnetometer (``MIN_FIELD_NT``) and
# restarts after ``RESTART_GAP_S`` too

#: a second difference's term in the accelerometer's white-noise estimate is at most this many
#: times the estimate (``RssUKF._white_noise``)
WHITE_CLIP = 9.0

#: the velocity's walk (``RssUKF._walk``): the velocity input's integral is sampled every
#: ``WALK_STEP_S`` seconds (whole samples), and its increments over ``WALK_SHORT`` and
#: ``WALK_LONG`` of those steps (2 s and 8 s: the bit's mesh vibration, narrow-band about 3x the
#: rotary speed, keeps a fifth of its velocity's correlation after 1 s) compared; the measure is
#: used once it has this many increments (``WALK_MIN_N``: 20 s more, about 28 s after the
#: alignment; from 16 increments on, the generator's 33 Hz stream lost 0.057 -> 0.063 deg over
#: five seeds)
WALK_STEP_S = 0.5
WALK_SHORT = 4
WALK_LONG = 16
WALK_MIN_N = 40
#: the walk counts at its mean plus this many standard errors (``RssUKF._walk_upper``): a strong
#: bounded vibration (2 g of the bit's mesh: 0.5 m/s of velocity) makes each increment's squared
#: length scatter by far more than a walk adds to it, and the lesser of the white measure and a
#: mean that scatters low would trust the velocity too much
WALK_SIGMAS = 2.0
#: a term of the walk's mean is at most this many times the larger of the mean and the white
#: measure's rate (a spike, a shock whose return the spans cut: as ``WHITE_CLIP``)
WALK_CLIP = 9.0

#: the accelerometer-bias estimate's measurement noise (the scatter of its window means) starts
#: from its prior (the larger of the tool's and what the first window's own velocity leaves in
#: its mean: ``RssUKF._window_velocity_noise``) as if this many windows had shown it, and is then
#: matched from the innovations over about ACCEL_BIAS_MATCH_WINDOWS windows
#: (``RssUKF._update_accel_bias``)
ACCEL_BIAS_PRIOR_WINDOWS = 10
ACCEL_BIAS_MATCH_WINDOWS = 30
#: the bias estimate starts once the reported inclination sigma is below this (rad): a tilt error
#: d changes the vertical specific force by g d^2 / 2, 0.0015 m/s^2 at 1 deg (a sixtieth of
#: 0.01 g); from a fixed 10 s after the alignment instead, the foreign streams lost 0.01-0.03 deg
ACCEL_BIAS_TILT_SIGMA = float(np.deg2rad(1.0))

#: a window of the hard-iron estimate counts where the tool turned at least this far about its
#: axis in it, one way (rad; ``RssUKF._update_mag_bias``)
MAG_BIAS_TURN_RAD = 2.0 * np.pi
#: the reference field's error along ``w`` is free (a state the magnetometer's reading depends
#: on: ``RssUKF._hx``) once a whole window of ``accel_bias_window_s`` has turned the tool at least
#: this fast about its axis, one way (rad/s; half a turn a second, 30 r/min), and from then on (a
#: latch: switched window by window, stick-slip's stick phases took the tilt from the estimate
#: of its slip phases, 0.03 -> 0.29 deg). A turning tool averages a body-fixed accelerometer
#: offset (a bias, a vibration's rectified part) out of the accelerometer's tilt, which can then
#: tell the field's error; on a sensor that has not turned the two are one unknown, and the
#: magnetometer keeps the tilt (the state held at its estimate)
FIELD_STATE_SPIN_RPS = np.pi
#: once it has been free, the field's error becomes a consider state (Schmidt: the update leaves
#: it and its covariance row as they are, its uncertainty still counted in the readings) when no
#: window has turned the tool for this long (s), and free again when one does. A sliding tool
#: keeps what the rotation taught (the site's field and the string's magnetisation do not change
#: when it stops turning), and a rectified lateral vibration, a body-fixed acceleration the
#: accelerometer cannot tell from a tilt without rotation, cannot pass into it. Longer than any
#: stick phase of stick-slip (the string's first torsional mode: seconds; the MuJoCo stick-slip's
#: last up to 7 s), whose slip phases are what tells the field's error: considered window by
#: window, the independent generator's stick-slip lost 0.030 -> 0.038 deg (holding its value
#: instead, without the consider update, 0.287). On its rotate-then-slide stream: 0.179 -> 0.163
FIELD_STATE_HOLD_S = 10.0

#: the UKF's error state: attitude (3), gyro bias (3), the third block (velocity, vibration or
#: accelerometer bias: 3) and the reference field's error along ``w`` (1: ``RssUKF._hx``)
STATE_DIM = 10
#: the field's error, the last state: the one a consider update leaves (``FIELD_STATE_HOLD_S``)
CONSIDER_FIELD = [STATE_DIM - 1]

#: seconds after initialisation before the magnetometer's dip is checked against the attitude
DIP_CHECK_AFTER_S = 10.0
#: a magnetometer flagged disturbed by the error-budget tolerances on every sample for this long is
#: taken for a reference that is wrong (a site's dip or total off by more than its budget), not a
#: passing disturbance: from then on the fixed ``field_tolerance`` and ``dip_tolerance_deg``
#: judge it (latched; before, the budget would have shut the magnetometer out for good)
BUDGET_PERSIST_S = 30.0
#: the alignment waits this long after the first sample for one that has every channel the
#: stream carries (a tool's first sample often lacks its magnetometer or gyro frame: aligned on,
#: the filter learnt no reference field and had no azimuth for the whole run), then aligns on
#: what it has
ALIGN_WAIT_S = 1.0


@dataclass(frozen=True)
class RssUKFParams:
    """Tuning (1-sigma values). Defaults sized for a 100 Hz MWD-grade sensor set while drilling."""

    #: the gyro's noise per sample at the reference rate: an MWD-grade gyro's white noise and
    #: what no second difference sees (its scale factor and misalignment on a rate that changes,
    #: its bias's wander): the least, where the gyro's white noise is measured (``_gyro_white``)
    gyro_noise_rps: float = 0.003
    #: the gyro's white noise per sample, measured from the readings' second differences per axis
    #: (``_gyro_white``), a running mean over this many seconds; 0: not measured, the prior alone
    gyro_white_tau_s: float = 2.0
    gyro_bias_walk_rps: float = 2e-5  #: bias random walk per sqrt(s)
    vib_std_mps2: float = 1.5  #: steady-state std of the disturbance acceleration state
    vib_tau_s: float = 0.5  #: its correlation time
    accel_std_mps2: float = 3.0  #: white (broadband) vibration left in the accelerometer
    #: the accelerometer's white noise per sample at the reference rate (sensor noise and
    #: quantisation): the least that integrating it into the velocity state adds to the
    #: velocity's variance; more where the readings' second differences measure more
    #: (``_white_noise``, over ``accel_white_tau_s``; 0: not measured, the prior alone)
    accel_white_mps2: float = 0.05
    accel_white_tau_s: float = 2.0
    #: what integrating the readings adds to the velocity's variance is what of them walks: the
    #: white noise measure counts a body's real vibration too, whose velocity stays bounded (a
    #: BHA in its hole). The walk is measured (``_walk``) over this many seconds (0: not; the
    #: white measure alone) and the velocity's process noise is the lesser of the white measure
    #: and the walk at its mean plus ``WALK_SIGMAS`` standard errors (``_walk_upper``), never
    #: below the prior ``accel_white_mps2``
    accel_walk_tau_s: float = 60.0
    #: with the velocity state, gravity is estimated even where the site gives it (see
    #: ``__init__``); off by default where the accelerometer's bias is estimated instead
    velocity_estimates_gravity: bool = True
    #: with the velocity state and a gravity the user gave (a site): the accelerometer's bias is
    #: estimated from the vertical specific force, which a tilt error does not change (see
    #: ``_update_accel_bias``), instead of gravity; its prior 1-sigma is ``p0_accel_bias_mps2``
    estimate_accel_bias: bool = True
    #: the window (s) over which the vertical specific force is averaged for one bias update
    accel_bias_window_s: float = 1.0
    #: take off the readings only the part of the bias estimate the data determined, ``(I - P /
    #: p0^2) b`` (False: the whole estimate; see ``_update_accel_bias``)
    accel_bias_determined_only: bool = True
    #: the windows' means as differences of one bounded vertical velocity, their sum measured
    #: (``_integral_update``), instead of each window as an independent measurement
    #: (``_windowed_update``). Off by default: it makes the axial bias's sigma honest on a collar
    #: whose velocity returns (0.0094 -> 0.0014 m/s^2, the same error), but integrates what the
    #: attitude gets wrong as well, and cost BROAD's tapping trial and the returned inclination
    #: of 89 deg (docs/results.md, "The bias's windows as one velocity integral")
    accel_bias_velocity_integral: bool = False
    #: with the velocity state and a gyro, where nobody gave the sensor's place (``radius_m``):
    #: its lever arm ``r`` (tool frame, m) from the body-frame residual of the reading, which the
    #: rotation makes ``-(w x (w x r) + wdot x r)`` (``_update_lever_arm``); prior 1-sigma per axis
    estimate_lever_arm: bool = True
    p0_lever_arm_m: float = 0.05
    #: the magnetometer's hard iron ``h`` (its bias and the drill string's magnetisation: a field
    #: fixed in the tool frame), from the residual against the reference field (site or learnt)
    #: across what heading and toolface errors move, in windows the tool turned through
    #: (``_update_mag_bias``); prior 1-sigma per axis ``p0_mag_bias_nT`` (or the tool's stream
    #: meta ``mag_bias_nT``: ISCWSA MWD's magnetometer bias, 70 nT, and axial interference, 220 nT)
    estimate_mag_bias: bool = True
    p0_mag_bias_nT: float = 250.0
    #: the reference field's own error, vertical and horizontal, 1-sigma: a site's model (ISCWSA:
    #: the global model's total field and dip, about 150 nT each), or a learnt field (which holds
    #: the hard iron the learning saw: twice its prior, with this in quadrature)
    p0_field_nT: float = 150.0
    #: the scatter of a window's mean residual at the start (a field direction known to about
    #: 0.1 deg); then matched from the innovations, never below the magnetometer's white noise
    #: ``mag_white_nT`` per sample (or the tool's ``mag_noise_nT``) over the window
    mag_window_nT: float = 100.0
    mag_white_nT: float = 10.0
    #: noise, interference and timing mismatch (about 3 deg of field direction): at 1000 nT the
    #: magnetometer pulled the inclination through the gyro-bias states (docs/results.md)
    mag_std_nT: float = 3000.0
    p0_attitude_rad: float = 0.3
    p0_gyro_bias_rps: float = 0.003  #: MWD-grade gyro: 0.17 deg/s 1-sigma turn-on bias
    use_gyro: bool = True  #: False: rotation rate from the magnetic toolface rate (no gyro)
    use_mag: bool = True
    use_vibration_state: bool = False  #: off by default: see the ablation in docs/results.md
    #: the same three states as a body-fixed accelerometer offset (bias, and an unknown lever
    #: arm's centripetal term at a steady speed), a random constant: separable from gravity once
    #: the tool turns (gravity turns in the tool frame, the offset does not). The vibration
    #: state, where switched on, takes the three states instead. Off by default: on the foreign
    #: drilling streams it brings a 0.01 g bias from 0.27 to 0.10 deg of inclination, but on the
    #: hand-held BROAD trials it makes the inclination several times worse (docs/results.md)
    use_accel_bias: bool = False
    p0_accel_bias_mps2: float = 0.1  #: its prior 1-sigma (0.01 g)
    #: the third block as the sensor's velocity in the navigation frame, the accelerometer an
    #: input to it (``v' = g_n - C_nb G``) and not a measurement: a body whose velocity stays
    #: bounded (a hand, a BHA inside its hole) has a mean acceleration that goes to zero, so a
    #: tilt error shows as a growing velocity. The velocity is measured as zero, with the
    #: spread ``velocity_std_mps`` of a true velocity that lasts ``velocity_tau_s``
    use_velocity_state: bool = True
    velocity_std_mps: float = 0.1
    velocity_tau_s: float = 1.0
    #: at rest the velocity is zero to the accelerometer's noise: rest is ``rest_min_s`` seconds of
    #: a rate (less the estimated bias) under ``rest_rate_dps`` and an accelerometer within
    #: ``rest_accel_mps2`` of its ``rest_tau_s`` low-pass (the thresholds of VQF's rest detection);
    #: the velocity's spread is then ``rest_velocity_std_mps``
    rest_rate_dps: float = 2.0
    rest_accel_mps2: float = 0.5
    rest_min_s: float = 1.5
    rest_tau_s: float = 0.5
    rest_velocity_std_mps: float = 0.003
    accel_bias_walk_mps2: float = 1e-4  #: its random walk per sqrt(s)
    use_centripetal: bool = True
    use_delay: bool = True
    #: the attitude turned over each interval by the mean of its two gyro readings (trapezoid),
    #: not by the later one alone: a reading is the rate at its time stamp, as the accelerometer's
    #: and the magnetometer's readings are the attitude at theirs (whatever filter the three
    #: share), so the later rate alone turns the attitude ahead of them by ``w dt / 2`` (6 deg at
    #: 200 r/min and 100 Hz; see ``_step_rate``). False: the later reading alone
    rate_midpoint: bool = True
    #: a magnetometer sample whose total field differs from the reference's by more than
    #: ``disturbance_sigmas`` sigma of what a homogeneous field shows this filter (the reference's
    #: own error and the hard iron not yet determined, their priors, with the magnetometer's
    #: white noise: ``_mag_disturbed``), at most by the fraction ``field_tolerance``, or whose dip
    #: (against the filter's own gravity) by more than ``dip_tolerance_deg``, is not used (flagged
    #: ``MAG_DISTURBED``): the update falls back to the accelerometer alone, the heading to the
    #: gyro. ``disturbance_sigmas`` 0: the fixed fraction alone (5 %, the rule before 2026-12-17)
    field_tolerance: float = 0.05
    dip_tolerance_deg: float = 5.0
    disturbance_sigmas: float = 3.0
    #: the dip's tolerance, too, ``disturbance_sigmas`` sigma of what a homogeneous field shows
    #: (at most ``dip_tolerance_deg``): the same budget as an angle, and the filter's own
    #: attitude covariance through the dip's gradient (its "down" is what the dip is measured
    #: against; ``_mag_disturbed``). False: the fixed ``dip_tolerance_deg``
    dip_from_budget: bool = True
    use_gate: bool = False  #: off by default: on these runs any gate did worse (docs/results.md)
    #: the magnetometer corrects the heading only (the horizontal direction of the measured field
    #: against the reference's), so that its errors and the reference dip cannot tilt the attitude
    mag_heading_only: bool = False
    #: the magnetometer's remaining bias along the one direction where it tilts the attitude, a
    #: tenth state of the UKF (see ``_hx``): the reference field's error and the hard iron the
    #: estimate has not determined (a drill string's axial magnetisation), as a field fixed in the
    #: navigation frame along ``w = B_hat x e`` (e: magnetic east); prior 1-sigma the hard iron's
    #: and the field's in quadrature, random walk ``mag_bias_walk_nT`` per sqrt(s) (the tool's
    #: axis turns slowly through the hole's curve). The prior is the same for a learnt field: the
    #: learning takes the tilt part of what it saw into the learnt dip, so what is left along ``w``
    #: is no larger than a site's. Off (or heading-only, or no magnetometer): the state is carried
    #: and nothing observes it (the UKF stays 10-dimensional: its sigma points' spread differs a
    #: little from the 9-state filter's before the state was added)
    mag_bias_state: bool = True
    mag_bias_walk_nT: float = 0.5
    #: without a heading (the filter initialised without a magnetometer) the earth rate's
    #: horizontal part ``W cos(lat)`` points in a direction the filter does not know: taken off at
    #: the free-running heading it is wrong by up to twice itself, fixed in the navigation frame,
    #: and tilts the inclination. Instead only the vertical part (``W sin(lat)``, the same at every
    #: heading) is taken off, and the tenth state is the horizontal part's component across the
    #: tool's azimuth at the alignment (a direction fixed in the navigation frame, as the rate is:
    #: ``_earth_direction``; while the azimuth holds, the only component that changes the
    #: inclination, the one along it turning an unknown azimuth and, by ``1 / sin(inc)``, the
    #: toolface): prior ``W cos(lat) / sqrt(2)`` (a known length at a uniformly unknown direction).
    #: With a gyro only (without one the rate is the magnetometer's); until a magnetometer is
    #: used, then the state is the field's error again (its prior). False: the earth rate at the
    #: free-running heading, the state carried and unobserved
    earth_rate_state: bool = True
    #: coarse alignment without a gyro: the attitude starts from the means over this many seconds
    #: of terms that are invariant to a rotation about the tool axis and linear in the
    #: accelerometer (see ``_align``), by default as long as the gyro's window; 0: the first
    #: sample alone. One sample is at the mercy of one shock: on a stream of the
    #: independent generator without a gyro (1 g at 3x rotary, 3 g shocks, inclination 95 deg)
    #: the first sample started the attitude 30 deg off, from which it had not come back after
    #: 120 s (9.7 deg RMS after 60 s; 0.30 with the 1 s mean). The first sample was the default
    #: until 2026-12-18, chosen on MuJoCo runs with a gyro; with a gyro this window now applies
    #: only where ``gyro_align_s`` is 0
    align_s: float = 1.0
    #: coarse alignment with a gyro: the accelerometer and magnetometer averaged over this many
    #: seconds in the frame the gyro carries along (quasi-inertial, any motion: see
    #: ``_align_gyro``); 0: the first sample alone (then ``align_s`` applies)
    gyro_align_s: float = 1.0
    #: the noise values above are per sample at this rate; at another rate they are scaled so that
    #: the information per second is the same (the vibration is coloured: more samples of it are
    #: not more independent measurements): ``R * (rate / reference)`` and a gyro noise density
    reference_rate_hz: float = 100.0
    scale_noise_with_rate: bool = True
    #: without a site (gravity not given), gravity is estimated online: the magnitude of the
    #: accelerometer's mean in the navigation frame (attitude errors do not change a vector's
    #: length; vibration averages out), a running mean that becomes exponential after this long
    gravity_tau_s: float = 30.0
    #: without a field model (stream meta), the reference field's total and dip are learnt from
    #: the data over this many seconds (see ``_learn_field``)
    field_learn_s: float = 10.0
    alpha: float = 1e-3
    beta: float = 2.0
    kappa: float = 0.0

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> RssUKFParams:
        known = {f.name for f in fields(cls)}
        own = {k: v for k, v in options.items() if k in known}
        return replace(cls(), **own)


def check_warm_start(x: np.ndarray, P: np.ndarray, n: int) -> None:
    """A warm start's error state and covariance have the filter's ``n`` states (a 9-state one
    from before the field's state would otherwise be read past its end by the kernel)."""
    if np.shape(x) != (n,) or np.shape(P) != (n, n):
        raise ValueError(f"start_from: x {np.shape(x)} and P {np.shape(P)}, expected ({n},) and ({n}, {n})")


class RssUKF(AttitudeFilter):
    """The improved colored-noise filter; see the module docstring."""

    name = "rss-ukf"
    channels = ("accel", "mag", "gyro")
    screens_itself = True  # limits, dead magnetometer and restart in the kernel
    summary = "error-state quaternion UKF: gyro propagation, accel + mag, vibration state, delay, gating"

    def __init__(self, config: FilterConfig, params: RssUKFParams | None = None) -> None:
        super().__init__(config)
        self.params = params or RssUKFParams.from_options(config.options)
        p = self.params
        meta = config.options
        self.radius_m = float(meta.get("radial_offset_m", 0.0)) if p.use_centripetal else 0.0
        #: the lever arm is estimated where nobody gave the sensor's radius (_update_lever_arm)
        self._lever_est = (
            p.use_centripetal and p.estimate_lever_arm and "radial_offset_m" not in meta
            and p.use_velocity_state and not p.use_vibration_state and p.use_gyro
        )  # fmt: skip
        # Delays relative to the gyro's, which sets the time of the attitude the filter carries
        # (without a gyro the rate comes from the magnetometer: no lead).
        a_delay = float(meta.get("sensor_delay_s", 0.0)) if p.use_delay else 0.0
        m_delay = float(meta.get("mag_delay_s", a_delay)) if p.use_delay else 0.0
        #: the gyro's delay: the filter's attitude is this late, the estimate carried forward by it
        self.lead_s = float(meta.get("gyro_delay_s", 0.0)) if p.use_delay and p.use_gyro else 0.0
        self.delay_s = a_delay - self.lead_s
        self.mag_delay_s = m_delay - self.lead_s
        self._field_meta = meta.get("field_ned_nT")
        # A reading at (or beyond) a sensor's full scale on any axis is clipped: not used, flagged
        # SATURATED. Per axis (x, y, z, tool axes) the guard's full scale (its one rule,
        # full_scales), capped at the physical limit.
        scales = full_scales(meta)
        #: meta key -> ``(3,)``: a reading is usable where ``|v_i| < limit_i`` on every axis
        self._limits = {
            key: np.minimum(scales.get(sensor, np.inf), _LIMITS[sensor]) for sensor, key in RANGE_KEYS.items()
        }
        self._bstate = p.mag_bias_state and p.use_mag and not p.mag_heading_only
        self.points = MerweScaledSigmaPoints(STATE_DIM, p.alpha, p.beta, p.kappa)
        self._survey_points = MerweScaledSigmaPoints(3, 1.0, 2.0, 0.0)  # the output sigmas (7 points)
        self.ukf = UnscentedKalmanFilter(STATE_DIM, 6, self._fx, self._hx, self.points, redraw=True)
        self._w_ie_n = earth_rate_ned(config.latitude_rad, config.earth_rate_rps)
        #: without a heading: the earth rate's vertical part alone, and the prior 1-sigma of its
        #: horizontal part's component across the tool's azimuth (``earth_rate_state``)
        self._w_ie_v = np.array([0.0, 0.0, self._w_ie_n[2]])
        self._p0_earth = float(np.hypot(self._w_ie_n[0], self._w_ie_n[1])) / np.sqrt(2.0)
        #: the third state block: the vibration (if on), else the velocity (if on), else the
        #: accelerometer bias (if on)
        self._velocity = p.use_velocity_state and not p.use_vibration_state
        # Gravity not given: estimated online. With the velocity state, always: the velocity
        # integrates the accelerometer's mean vertical reading less gravity, and that mean is
        # this accelerometer's (its scale and bias along the vertical, the vibration's rectified
        # part), which a site's normal gravity misses by parts in 1e4: enough to drift the
        # velocity by a metre a second in ten minutes
        gravity_given = not bool(meta.get("estimate_gravity", False))
        #: the accelerometer's bias, estimated where gravity is known (_update_accel_bias), its
        #: prior 1-sigma the tool's (stream meta ``accel_bias_mps2``: a tool file's ``bias_mps2``)
        self._p0_bias = float(meta.get("accel_bias_mps2", p.p0_accel_bias_mps2))
        self._bias_est = self._velocity and p.estimate_accel_bias and gravity_given and self._p0_bias > 0.0
        #: the magnetometer's hard iron, estimated against the reference field (_update_mag_bias),
        #: its prior the tool's (stream meta ``mag_bias_nT``: a tool file's magnetometer ``bias_nT``)
        self._p0_mag_bias = float(meta.get("mag_bias_nT", p.p0_mag_bias_nT))
        self._mag_bias_est = p.estimate_mag_bias and p.use_mag and self._p0_mag_bias > 0.0
        self._mag_white = float(meta.get("mag_noise_nT", p.mag_white_nT))
        # a learnt field (here, or handed on by rss-rts's forward pass: ``field_learnt``) holds the
        # hard iron the learning saw
        learnt = self._field_meta is None or bool(meta.get("field_learnt", False))
        p0_field = float(np.hypot(p.p0_field_nT, 2.0 * self._p0_mag_bias)) if learnt else p.p0_field_nT
        #: the variance (nT^2) of a homogeneous field's reading against the reference, per
        #: direction: the reference's error, the hard iron (priors), the white noise (_mag_disturbed)
        self._field_var = p0_field**2 + self._p0_mag_bias**2 + self._mag_white**2
        #: the prior 1-sigma of the hard-iron estimate's five states: h (3), the field's errors (2)
        self._p0_mb = np.array([self._p0_mag_bias] * 3 + [p0_field] * 2)
        self._estimate_gravity = not gravity_given or (
            self._velocity and p.velocity_estimates_gravity and not self._bias_est
        )
        self._accel_bias = p.use_accel_bias and not p.use_vibration_state and not self._velocity
        third = p.p0_accel_bias_mps2 if self._accel_bias else p.vib_std_mps2
        self._p0_third = p.velocity_std_mps if self._velocity else third
        self._accel_in: np.ndarray | None = None  # this sample's gravity reading, the velocity's input
        #: R multiplies by this (rate over the reference rate; 1 without the rate scaling)
        self._rate_factor = 1.0 / (config.dt_s * p.reference_rate_hz) if p.scale_noise_with_rate else 1.0
        # The paper's colored-noise model, where the stream says its accelerometer carries it:
        # its deterministic part is predicted from the reported rpm and added to the prediction.
        self._noise_model = (
            ColoredNoise(NoiseParams(), config.dt_s)
            if config.options.get("use_noise_model") is True
            else None
        )
        self._p_k = np.zeros(3)
        self.reset()

    @property
    def initialised(self) -> bool:
        """Whether a usable sample has set the attitude (before it, estimates are placeholders)."""
        return self._initialised

    @property
    def earth_free(self) -> bool:
        """Whether the tenth state is the horizontal earth rate across the azimuth (the filter
        has no heading: ``earth_rate_state``), not the field's error."""
        return self._earth_free

    @property
    def heading_known(self) -> bool:
        """Whether a magnetometer has given the heading (at the alignment, or since:
        ``_acquire_heading``); until it has, every estimate is flagged ``NO_MAGNETOMETER``."""
        return self._heading

    @property
    def earth_direction(self) -> np.ndarray | None:
        """The direction (NED, horizontal, unit) of the earth rate's component the tenth state is
        (``_earth_direction``), or None (none yet, or a heading)."""
        return None if self._earth_h is None or not self._earth_free else self._earth_h.copy()

    @property
    def accel_bias(self) -> tuple[np.ndarray, np.ndarray]:
        """``(bias, covariance)``: the accelerometer bias estimate (m/s^2, tool frame) and its 3x3
        covariance now (zero and the prior where it is not estimated: ``_update_accel_bias``)."""
        return self._b_a.copy(), self._P_ba.copy()

    @property
    def calibration(self) -> Calibration:
        """What this filter has learnt about its sensors (copies): the accelerometer bias, lever
        arm and hard iron estimates and the measured noises (:class:`Calibration`), which
        ``start_from`` can hand on."""
        return Calibration(
            started=self._cal_started,
            accel_bias=self._b_a, accel_bias_used=self._b_used, accel_bias_cov=self._P_ba,
            accel_bias_noise=float(self._ba_r), accel_bias_windows=self._ba_windows,
            accel_bias_mean_dcm=self._ba_mean_dcm,
            lever_arm=self._r_est, lever_arm_used=self._r_used, lever_arm_cov=self._P_r,
            lever_arm_noise=self._la_r, lever_arm_windows=self._la_windows,
            mag_bias=self._m_est, mag_bias_used=self._m_used, mag_bias_cov=self._P_m,
            mag_bias_reference=self._b_ref, mag_bias_noise=self._mb_r, mag_bias_windows=self._mb_windows,
            accel_white_ms=float(self._white_ms), accel_white_n=self._white_n,
            gyro_white_ms=self._gwhite_ms, gyro_white_n=self._gwhite_n,
            walk_ms=float(self._walk_ms), walk_var=float(self._walk_var), walk_n=self._walk_n,
        )  # fmt: skip

    def _set_calibration(self, c: Calibration) -> None:
        """Continue from calibration ``c`` (:attr:`calibration`): its estimates, covariances,
        matched noises and window counts, and the measured noises with their sample counts."""
        self._cal_started = bool(c.started)
        self._b_a, self._b_used = c.accel_bias.copy(), c.accel_bias_used.copy()
        self._P_ba = c.accel_bias_cov.copy()
        self._ba_r, self._ba_windows = float(c.accel_bias_noise), int(c.accel_bias_windows)
        # the velocity integral starts again: its first velocity unknown, of the matched spread
        self._ba_d = 0.0
        self._P_bc = np.zeros(3)
        self._P_cc = self._ba_r if self._ba_windows else 0.0
        self._ba_tprev, self._ba_broken = None, False
        self._ba_mean_dcm = None if c.accel_bias_mean_dcm is None else c.accel_bias_mean_dcm.copy()
        self._r_est, self._r_used = c.lever_arm.copy(), c.lever_arm_used.copy()
        self._P_r = c.lever_arm_cov.copy()
        self._la_r, self._la_windows = c.lever_arm_noise.copy(), int(c.lever_arm_windows)
        self._m_est, self._m_used = c.mag_bias.copy(), c.mag_bias_used.copy()
        self._P_m = c.mag_bias_cov.copy()
        self._b_ref = None if c.mag_bias_reference is None else c.mag_bias_reference.copy()
        self._mb_r, self._mb_windows = c.mag_bias_noise.copy(), int(c.mag_bias_windows)
        self._white_ms, self._white_n = float(c.accel_white_ms), int(c.accel_white_n)
        self._gwhite_ms, self._gwhite_n = c.gyro_white_ms.copy(), int(c.gyro_white_n)
        self._walk_ms, self._walk_var, self._walk_n = float(c.walk_ms), float(c.walk_var), int(c.walk_n)

    def start_from(
        self, q_nb: np.ndarray, x: np.ndarray, P: np.ndarray, earth_free: bool = False,
        earth_direction: np.ndarray | None = None, heading: bool = True,
        calibration: Calibration | None = None,
    ) -> None:  # fmt: skip
        """Warm start: the next ``step`` continues from attitude ``q_nb``, error state ``x`` (10)
        and covariance ``P`` (10 x 10) instead of initialising from its first sample (rss-rts
        starts its backward pass this way, so that it has no start-up transient of its own);
        ``earth_free``: the tenth state is the horizontal earth rate across the azimuth (the
        filter it continues had no heading: :attr:`earth_free`), along ``earth_direction``
        (:attr:`earth_direction`; None: across the azimuth at the first step), else the field's
        error; ``heading``: whether that filter had one (:attr:`heading_known`); ``calibration``:
        what that filter had learnt of its sensors (:attr:`calibration`; None: the priors, learnt
        again)."""
        check_warm_start(x, P, STATE_DIM)
        self.reset()
        if calibration is not None:
            self._set_calibration(calibration)
        self.q = quat_normalize(np.asarray(q_nb, dtype=float))
        self.ukf.x = np.array(x, dtype=float)
        self.ukf.x[0:3] = 0.0
        self.ukf.P = 0.5 * (P + P.T)
        self._earth_free = bool(earth_free)
        self._earth_h = None if earth_direction is None else np.array(earth_direction, dtype=float)
        self._heading = bool(heading)
        self._initialised = True
        self._t_init = -np.inf  # a converged attitude: the dip check applies at once
        self.points.sigma_points(self.ukf.x, self.ukf.P, out=self.ukf.sigmas_f)

    # -- set-up ---------------------------------------------------------------------------------
    def _reset(self) -> None:
        p = self.params
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.ukf.x = np.zeros(STATE_DIM)
        p0_field_error = self._p0_mag_bias**2 + p.p0_field_nT**2  # along w (_hx)
        self.ukf.P = np.diag(
            [p.p0_attitude_rad**2] * 3
            + [p.p0_gyro_bias_rps**2] * 3
            + [self._p0_third**2] * 3
            + [p0_field_error]
        )
        self._b_n: np.ndarray | None = (
            None if self._field_meta is None else np.asarray(self._field_meta, float)
        )
        self._t_prev: float | None = None
        self._w_prev = np.zeros(3)
        self._w = np.zeros(3)
        self._w_step = np.zeros(3)  # the rate the last interval turned the attitude by (_step_rate)
        self._wdot = np.zeros(3)
        self._mtf_prev: float | None = None  # the last magnetometer sample's toolface, and its time
        self._mtf_t = 0.0
        self._spin_sum = 0.0  # this window's turn about the tool axis (_spin), and its start
        self._spin_t0: float | None = None
        self._spinning = False  # a whole window has turned the tool (FIELD_STATE_SPIN_RPS), latched
        self._spin_last: float | None = None  # the end of the last window that turned the tool
        #: the field's error is a consider state (not updated, its uncertainty counted): the tool
        #: turned once, then not for FIELD_STATE_HOLD_S (it slides)
        self._consider = False
        #: the tenth state is the horizontal earth rate across the azimuth (no heading: see
        #: ``earth_rate_state``), along ``_earth_h`` (NED, horizontal, unit; None: not yet set)
        self._earth_free = False
        self._earth_h: np.ndarray | None = None
        #: a magnetometer has given the heading (at the alignment, or later: _acquire_heading)
        self._heading = False
        self._dist_since: float | None = None  # the start of this run of disturbed samples
        self._budget_off = False  # the budget tolerances given up for the fixed ones (latched)
        self._hd_sum = np.zeros(2)  # the late heading's window: the field's horizontal part, NED
        self._hd_t0: float | None = None
        self._t_field0: float | None = None  # the learnt field's first sample, when after _t0
        self._gyro_now = False  # this sample's rate is the gyro's
        self._align_with_gyro: bool | None = None  # decided at the first aligned sample
        self._initialised = False
        self._rate_known = False  # a rate was measured (gyro, or two magnetometer samples)
        self._gyro_t: float | None = None  # the time of the last usable gyro reading ...
        self._gyro_w = np.zeros(3)  # ... and the reading
        self._mag_now = False
        self._last: AttitudeEstimate | None = None
        self._align_t0: float | None = None
        self._field_learnt = self._b_n is not None  # a field model was given: nothing to learn
        self._field_sum = np.zeros(2)
        self._field_n = 0
        self._t_init = 0.0
        self._t0: float | None = None
        self._align_sum = np.zeros(5)  # sums of the coarse-alignment terms (see _align)
        self._align_n = 0
        self._g_n = np.array([0.0, 0.0, self.config.g_mps2])
        self._q_int = np.array([1.0, 0.0, 0.0, 0.0])  # body to the gyro-carried frame (_align_gyro)
        self._t_align_prev = 0.0
        self._gyro_sum = np.zeros(6)  # sums of gravity and field in that frame
        self._gyro_nm = 0
        self._g_sum = np.zeros(3)  # the navigation-frame mean of the accelerometer (gravity estimate)
        self._g_n_count = 0
        if self._noise_model is not None:
            self._noise_model.reset()
        self._p_k = np.zeros(3)
        self._acc_lp: np.ndarray | None = None  # the accelerometer's low-pass (rest detection)
        self._a_hist: list[np.ndarray] = []  # the last two readings that drove the velocity
        self._white_ms = 0.0  # their second differences' mean square per axis, over 6
        self._white_n = 0
        self._walk_u = np.zeros(3)  # the velocity input's integral (_walk), m/s
        self._walk_us = np.zeros(3)  # its sum over the samples of the step so far
        self._walk_ring: list[np.ndarray] = []  # its mean over each WALK_STEP_S
        self._walk_k = 0  # samples since the ring's last entry
        self._walk_ms = 0.0  # the walk's rate per axis, (m/s)^2 / s
        self._walk_var = 0.0  # the scatter of its terms, ((m/s)^2 / s)^2
        self._walk_n = 0
        self._g_hist: list[np.ndarray] = []  # the last two gyro readings the rate came from
        self._gwhite_ms = np.zeros(3)  # their second differences' mean square per axis, over 6
        self._gwhite_n = 0
        self._rest_since: float | None = None  # when the rest conditions last began to hold
        self._b_a = np.zeros(3)  # the accelerometer's bias estimate (_update_accel_bias)
        self._r_est = np.zeros(3)  # the lever arm's estimate (_update_lever_arm), tool frame, m
        self._r_used = np.zeros(3)  # the part of it the lever-arm term uses
        self._P_r = np.eye(3) * self.params.p0_lever_arm_m**2
        self._la_sum = np.zeros(12)  # this window's sums: the residual (3), w x w x + wdot x (9)
        self._la_n = 0
        self._la_t0: float | None = None
        self._la_r = np.full(3, (self.params.velocity_std_mps / self.params.accel_bias_window_s) ** 2)
        self._la_windows = 0
        self._b_used = np.zeros(3)  # the part of it that is taken off the readings
        self._cal_started = False  # the bias and lever-arm estimates have started
        self._P_ba = np.eye(3) * self._p0_bias**2
        self._ba_sum = np.zeros(4)  # this window's sums: vertical specific force, "down" in the body
        self._ba_dcm = np.zeros((3, 3))  # and of C_nb: its mean is how a bias reaches the tilt
        self._ba_mean_dcm: np.ndarray | None = None  # the last whole window's mean C_nb
        self._ba_n = 0
        self._ba_t0: float | None = None
        #: the first window's vertical velocity (the specific force less g, integrated) and its
        #: sums for a line fit: U, sum U, sum U^2, sum k U (``_window_velocity_noise``; only the
        #: first window's is used)
        self._ba_vel = np.zeros(4)
        self._ba_r = (self.params.velocity_std_mps / self.params.accel_bias_window_s) ** 2
        self._ba_windows = 0
        #: the velocity integral (``_integral_update``): ``Z - C``, the windows' summed vertical
        #: specific force less g times their length less its state ``C`` (the bias's share and the
        #: first velocity, ``Z = C + v``; only their difference is used), C's covariance with the
        #: bias (3) and its variance; the time of the last sample summed (a missing stretch breaks
        #: the integral)
        self._ba_d = 0.0
        self._P_bc = np.zeros(3)
        self._P_cc = 0.0
        self._ba_tprev: float | None = None
        self._ba_broken = False
        self._m_est = np.zeros(5)  # hard iron (3) and the reference field's errors (2): _update_mag_bias
        self._P_m = np.diag(self._p0_mb**2)
        self._m_used = np.zeros(3)  # the part of the hard iron taken off the readings
        self._b_ref: np.ndarray | None = None  # the reference field the estimate is against
        #: this window's sums: P r (3), P - I (9), P u_v (3), P u_h (3), the turn about the axis
        self._mb_sum = np.zeros(19)
        self._mb_n = 0
        self._mb_t0: float | None = None
        self._mb_r = np.full(3, self.params.mag_window_nT**2)
        self._mb_windows = 0

    def _align(self, t_s: float, accel: np.ndarray, mag: np.ndarray | None) -> None:
        """Coarse alignment: accumulate rotation-invariant terms that are linear in the
        accelerometer (so that the vibration averages out instead of rectifying, as averaged
        survey angles would) and initialise once ``align_s`` seconds have been seen:

        ``cos I = <Gz> / g``; ``A = atan2(<g (Gx By - Gy Bx)>, <g^2 Bz - Gz (G . B)>)`` (the survey
        equation with ``|G| = g``); and the gravity-minus-magnetic toolface offset
        ``atan2(<Gy Bx - Gx By>, <-Gx Bx - Gy By>)``, added to the magnetic toolface of the last sample.
        """
        g = self.config.g_mps2
        self._t_init = t_s  # the time of the sample that initialises, once it does
        if self._align_t0 is None:
            self._align_t0 = t_s
        gx, gy, gz = accel
        terms = [gz, 0.0, 0.0, 0.0, 0.0]
        if mag is not None:
            bx, by, bz = mag
            cross = gx * by - gy * bx
            terms[1:] = [g * cross, g * g * bz - gz * float(accel @ mag), -cross, -(gx * bx + gy * by)]
        self._align_sum += terms
        self._align_n += 1
        if t_s - self._align_t0 + 1e-9 < self.params.align_s:
            return
        mean = self._align_sum / self._align_n
        inc = float(np.arccos(np.clip(mean[0] / g, -1.0, 1.0)))
        if mag is None:
            self._initialise(accel, None, (0.0, inc, float(np.arctan2(gy, -gx))), heading=False)
            return
        azi = float(np.arctan2(mean[1], mean[2])) + (self.config.declination_rad or 0.0)
        tf = float(magnetic_toolface(mag)) + float(np.arctan2(mean[3], mean[4]))
        self._initialise(accel, mag, (azi, inc, tf))

    def _align_gyro(self, t_s: float, accel: np.ndarray, mag: np.ndarray | None) -> None:
        """Coarse alignment under any motion: the accelerometer and the magnetometer averaged in
        the frame the gyro carries along from the first sample (``q_int``, body to that frame,
        propagated with the measured rate). In it gravity and the field stand still whatever the
        tool does (spin, stick-slip, a hand turning it), so their means are linear in the readings
        and the vibration averages out. After ``gyro_align_s`` seconds both means are turned back
        into the present body frame and the survey equations give the attitude (with ``|G|`` the
        mean's length, which is also the first gravity estimate when gravity is not given)."""
        self._t_init = t_s
        if self._align_t0 is None:
            self._align_t0 = t_s
        else:
            dt = t_s - self._t_align_prev
            self._q_int = quat_normalize(quat_multiply(self._q_int, rotvec_to_quat(self._w_step * dt)))
        self._t_align_prev = t_s
        # each sensor reads the attitude its chain's delay ago (as _hx predicts it)
        q_a = quat_multiply(self._q_int, rotvec_to_quat(-self._w * self.delay_s))
        self._gyro_sum[0:3] += rotate_to_nav(q_a, accel)
        if mag is not None:
            q_m = quat_multiply(self._q_int, rotvec_to_quat(-self._w * self.mag_delay_s))
            self._gyro_sum[3:6] += rotate_to_nav(q_m, mag)
            self._gyro_nm += 1
        self._align_n += 1
        if t_s - self._align_t0 + 1e-9 < self.params.gyro_align_s:
            return
        gravity = rotate_to_body(self._q_int, self._gyro_sum[0:3] / self._align_n)  # now, body frame
        g = float(np.linalg.norm(gravity))
        if self._estimate_gravity:
            self._g_n[2] = g
            self._g_sum[:] = [0.0, 0.0, g * self._align_n]  # the running mean starts from it
            self._g_n_count = self._align_n
        gx, gy, gz = gravity
        inc = float(np.arccos(np.clip(gz / g, -1.0, 1.0)))
        if self._gyro_nm == 0:
            self._initialise(accel, None, (0.0, inc, float(np.arctan2(gy, -gx))), heading=False)
            return
        field = rotate_to_body(self._q_int, self._gyro_sum[3:6] / self._gyro_nm)
        bx, by, bz = field
        azi = float(np.arctan2(g * (gx * by - gy * bx), g * g * bz - gz * float(gravity @ field)))
        azi += self.config.declination_rad or 0.0
        if self._b_n is None:
            # the reference field's running means start from the window's: as if each of its
            # magnetometer samples had given the means' total and G . B / g
            n = self._gyro_nm - 1
            self._field_sum[:] = [float(np.linalg.norm(field)) * n, float(gravity @ field) / self._g_n[2] * n]
            self._field_n = n
            self._learn_field(gravity, field)
        self._initialise(gravity, None, (azi, inc, float(np.arctan2(gy, -gx))))

    def _learn_field(self, accel: np.ndarray, mag: np.ndarray) -> None:
        """No field model given: the reference field from the data itself, from quantities that
        do not depend on the attitude: the total field ``|B|`` and the dip, ``sin(dip) = <G . B> /
        (g |B|)`` (a mean linear in the accelerometer, so vibration averages out), running means
        over the first ``field_learn_s`` seconds. Its horizontal part points to magnetic north,
        turned by the declination where one is known (the azimuth is then true)."""
        self._field_sum += [float(np.linalg.norm(mag)), float(accel @ mag) / self._g_n[2]]
        self._field_n += 1
        total, vertical = self._field_sum / self._field_n
        dip = float(np.arcsin(np.clip(vertical / total, -1.0, 1.0)))
        dec = self.config.declination_rad or 0.0
        self._b_n = total * np.array([np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)])

    def _initialise(
        self,
        accel: np.ndarray,
        mag: np.ndarray | None,
        angles: tuple[float, float, float],
        heading: bool = True,
    ) -> None:
        """The attitude from the alignment's ``(azimuth, inclination, toolface)``; without a
        ``heading`` (no magnetometer) the tenth state becomes the horizontal earth rate across the
        azimuth (``earth_rate_state``)."""
        self.q = survey_to_quat(*angles)
        if self._b_n is None and mag is not None:
            self._learn_field(accel, mag)
        if not heading and self.params.earth_rate_state and self._p0_earth > 0.0 and self._gyro_now:
            self._state_as(earth=True)
        self._heading = heading
        self._initialised = True

    def _state_as(self, earth: bool) -> None:
        """The tenth state as the horizontal earth rate across the azimuth (``earth``: no
        heading) or as the field's error along ``w`` (a magnetometer is used): zero, its prior,
        uncorrelated."""
        p, ukf = self.params, self.ukf
        self._earth_free, self._earth_h = earth, None
        ukf.x[9] = 0.0
        ukf.P[9, :] = 0.0
        ukf.P[:, 9] = 0.0
        ukf.P[9, 9] = self._p0_earth**2 if earth else self._p0_mag_bias**2 + p.p0_field_nT**2

    # -- model ----------------------------------------------------------------------------------
    def _rate(self, frame: SensorFrame) -> np.ndarray:
        """Measured body rate relative to inertial space: the gyro; on a sample without a usable
        gyro, within ``GAP_FACTOR`` intervals of the gyro's last reading (a gyro read at a lower
        rate than the accelerometer, NaN between; a dropped frame; not a saturated reading, whose
        rate is beyond the last one), that reading held; after longer, the rate of the magnetic
        toolface about the tool axis since the last magnetometer sample (its toolface is kept on
        every sample, so that a gyro lost on a spinning tool
        turns it by what the magnetometer saw turn: against an older toolface, a dropout took
        the turn of seconds over one interval, or none at all, and the attitude was lost), and
        where that is not known either (no magnetometer, or its last sample older than
        ``GAP_FACTOR`` intervals) the last rate, held.

        The held reading, not the magnetic toolface, over a short dropout: the magnetometer's
        noise then turned the attitude by its own step and was used again in the same sample's
        update (its information counted twice). A gyro on every second sample at 120 r/min,
        foreign baseline over three seeds: inclination / azimuth 0.077 / 0.274 -> 0.057 / 0.219
        deg (every sample's gyro: 0.055 / 0.198); stick-slip 0.070 / 0.176 -> 0.061 / 0.119."""
        gyro, mag = frame.gyro_rps, frame.mag_nT
        self._gyro_now = bool(
            self.params.use_gyro and gyro is not None and self._usable(gyro, "gyro_range_rps")
        )
        mtf = float(magnetic_toolface(mag)) if mag is not None and np.all(np.isfinite(mag)) else None
        mtf_prev, mtf_t = self._mtf_prev, self._mtf_t
        if mtf is not None:
            self._mtf_prev, self._mtf_t = mtf, frame.t_s
        if self._gyro_now:
            self._rate_known, self._gyro_t = True, frame.t_s
            self._gyro_w = np.array(gyro, dtype=float)
            return self._gyro_w.copy()
        lost = gyro is None or not np.all(np.isfinite(gyro))  # (a saturated one: the magnetometer's)
        since = frame.t_s - self._gyro_t if self._gyro_t is not None else -1.0
        if lost and 0.0 < since <= GAP_FACTOR * self.config.dt_s:
            return self._gyro_w.copy()  # a short dropout: the gyro's last reading, held
        recent = mtf_prev is not None and 0.0 < frame.t_s - mtf_t <= GAP_FACTOR * self.config.dt_s
        if mtf is not None and recent:
            w = np.zeros(3)
            w[2] = float(wrap_pi(mtf - mtf_prev)) / (frame.t_s - mtf_t)
            self._rate_known = True
            return w + rotate_to_body(self.q, self._w_ie_n)
        if self._rate_known:
            return self._w.copy()  # held
        return rotate_to_body(self.q, self._w_ie_n)

    def _step_rate(self, w_meas: np.ndarray, gyro_prev: bool, t_s: float) -> None:
        """The rate that turns the attitude over the interval that ends at this sample,
        ``_w_step``: the mean of the interval's two gyro readings (``rate_midpoint``), where both
        are the gyro's and the interval is no gap; else this sample's rate.

        Each sensor's reading is taken at its time stamp (through whatever low-pass the sensors
        share): the accelerometer's and the magnetometer's show the attitude there, the gyro's
        the rate there. The turn over an interval is the rate's integral over it, to second
        order ``dt (w_k-1 + w_k) / 2``; with ``dt w_k`` the attitude leads the other sensors by
        ``dt (w_k - w_k-1) / 2`` a step, ``dt (w - w_0) / 2`` summed: on the independent
        generator's stick-slip (0 to 200 r/min at 100 Hz) the toolface error was ``5.0 ms x w``
        (fitted, ``dt / 2``), up to 4 deg, which the updates cannot take out, as the gyro carries
        the toolface. A gyro whose reading is the interval's mean rate (a delta-angle output) is
        read right by the later reading alone: ``rate_midpoint = False``."""
        adjacent = self._t_prev is not None and t_s - self._t_prev <= GAP_FACTOR * self.config.dt_s
        if self.params.rate_midpoint and gyro_prev and self._gyro_now and adjacent:
            self._w_step = 0.5 * (self._w + w_meas)
        else:
            self._w_step = np.array(w_meas, dtype=float)

    def _fx(self, sig: np.ndarray, dt: float) -> np.ndarray:
        """Propagate every sigma point through the quaternion kinematics; re-express the
        attitude errors relative to the new nominal attitude (the centre point)."""
        p = self.params
        q_i = quat_multiply(self.q, rotvec_to_quat(sig[:, 0:3]))
        if self._earth_free:
            # no heading: the vertical earth rate, and each point's horizontal one across the
            # azimuth at the alignment (state 9, along _earth_h)
            h = self._earth_direction()
            earth_b = rotate_to_body(q_i, self._w_ie_v[None, :] + sig[:, 9:10] * h[None, :])
        else:
            earth_b = rotate_to_body(q_i, self._w_ie_n)
        w_i = self._w_step[None, :] - sig[:, 3:6] - earth_b
        q_new = quat_multiply(q_i, rotvec_to_quat(w_i * dt))
        q_nom = quat_normalize(q_new[0])
        out = sig.copy()
        out[:, 0:3] = quat_to_rotvec(quat_multiply(quat_conjugate(q_nom)[None, :], q_new))
        if p.use_vibration_state:
            out[:, 6:9] *= np.exp(-dt / p.vib_tau_s)
        elif self._velocity:
            if self._accel_in is not None:
                # v' = g_n - C_nb G at the attitude the (delayed) accelerometer saw
                q_a = quat_multiply(q_new, rotvec_to_quat(-self._w * self.delay_s)[None, :])
                out[:, 6:9] += (self._g_n[None, :] - rotate_to_nav(q_a, self._accel_in)) * dt
        elif not self._accel_bias:
            out[:, 6:9] = 0.0  # (an accelerometer bias stays as it is)
        self.q = q_nom
        return out

    def _hx(self, sig: np.ndarray) -> np.ndarray:
        """Each point's predicted accelerometer (the velocity, or gravity) and magnetometer.

        The magnetometer reads ``C_bn (B_ref + f w)``: ``f`` (state 9, nT) is the reference
        field's remaining error along ``w = B_hat x e``, in the field's vertical plane across it
        (``e`` magnetic east). Across the field the reading tells two rotations, a heading error
        (along ``e`` in the tool frame) and a turn about magnetic east, a tilt, along ``w``. A
        field error along ``e`` is an azimuth offset nothing else tells; along ``w`` it is a tilt
        that the accelerometer contradicts. What puts one there is fixed in the navigation frame
        while the tool turns about its axis: the site's field model missing the local field
        (about 150 nT), and the hard iron the estimate has not determined (``_update_mag_bias``:
        the axial part, a drill string's magnetisation, ISCWSA's 220 nT). As a state, it is
        separated from the tilt by the accelerometer over time, instead of tilting the
        inclination by its angle (about 0.07 deg for an axial 300 nT, either sign; see
        ``benchmarks/hard_iron.py`` for ISCWSA-sized draws), and
        the tilt's reported sigma carries it (the covariance's attitude block is the marginal).
        Until the tool has turned (``_spin``; a reset or a warm start begins again) every point
        reads the field at the estimate: the state is held, not observed directly (it moves only
        through a correlation it already has with the attitude, as after a warm start), as an
        accelerometer offset would pass for it.
        """
        q_now = quat_multiply(self.q, rotvec_to_quat(sig[:, 0:3]))
        # Each sensor reports the attitude its chain's delay ago.
        q_i = quat_multiply(q_now, rotvec_to_quat(-self._w * self.delay_s)[None, :])
        q_m = quat_multiply(q_now, rotvec_to_quat(-self._w * self.mag_delay_s)[None, :])
        if self._velocity:
            g_b = sig[:, 6:9]  # the velocity, measured as zero
        else:
            g_b = rotate_to_body(q_i, self._g_n) + self._p_k
            if self.params.use_vibration_state or self._accel_bias:
                g_b = g_b + sig[:, 6:9]
            if self.radius_m:
                g_b = g_b - self._lever_arm_acceleration()[None, :]
        if not self._mag_now:
            return g_b
        if self.params.mag_heading_only:
            # The measured field turned to NED by each sigma point: its horizontal direction
            # against the reference's (0 at the right attitude), whatever the dip and total.
            m_n = rotate_to_body(quat_conjugate(q_m), self._mag_meas)
            heading = np.arctan2(m_n[:, 1], m_n[:, 0]) - np.arctan2(self._b_n[1], self._b_n[0])
            return np.concatenate([g_b, wrap_pi(heading)[:, None]], axis=1)
        if self._bstate:
            b = self._b_n
            b_h = max(float(np.hypot(b[0], b[1])), 1e-9)
            w_n = np.cross(b / float(np.linalg.norm(b)), np.array([-b[1], b[0], 0.0]) / b_h)
            # the field's error free once the tool has turned, else held at its estimate (the
            # centre point's): not observed, as it cannot be told from an accelerometer offset
            ref = b[None, :] + sig[:, 9:10] * w_n[None, :] if self._spinning else b + sig[0, 9] * w_n
            return np.concatenate([g_b, rotate_to_body(q_m, ref)], axis=1)
        return np.concatenate([g_b, rotate_to_body(q_m, self._b_n)], axis=1)

    def _spin(self, t_s: float, dt: float) -> None:
        """Whether the tool has turned about its axis: the turn ``w_z dt`` summed over windows of
        ``accel_bias_window_s``; the first window that averaged at least ``FIELD_STATE_SPIN_RPS``,
        one way, sets ``_spinning`` until the next reset or warm start (see there). Once no window
        has for ``FIELD_STATE_HOLD_S``, the field's error is a consider state (``_consider``)
        until one does again."""
        if self._spin_t0 is None:
            self._spin_t0 = t_s - dt
        self._spin_sum += self._w[2] * dt
        window = t_s - self._spin_t0
        if window + 1e-9 >= self.params.accel_bias_window_s:
            turned = abs(self._spin_sum) >= FIELD_STATE_SPIN_RPS * window
            self._spinning |= turned
            if turned:
                self._spin_last = t_s
            self._consider = self._spinning and t_s - self._spin_last > FIELD_STATE_HOLD_S
            self._spin_sum = 0.0
            self._spin_t0 = t_s

    def _lever_arm_acceleration(self) -> np.ndarray:
        """Sensor at r (on the tool x axis at the given radius, or the estimate): the reading is
        G = R^T (g - a), a = w x (w x r) + wdot x r."""
        w, wd = self._w, self._wdot
        r = self._r_used if self._lever_est else np.array([self.radius_m, 0.0, 0.0])
        return np.cross(w, np.cross(w, r)) + np.cross(wd, r)

    def _velocity_walk(self, dt: float) -> float:
        """What the accelerometer's reading adds to the velocity's variance per axis over a step
        ``dt``: its white noise integrated (the prior ``accel_white_mps2`` a density, the measured
        ``_white_ms`` per sample), no more than the walk the velocity input itself shows
        (``_walk_upper``) once that is measured, never below the prior's."""
        p = self.params
        white = max(p.accel_white_mps2**2 * self._rate_factor, self._white_ms) * dt * dt
        if p.accel_walk_tau_s > 0.0 and self._walk_n >= WALK_MIN_N:
            floor = p.accel_white_mps2**2 * self._rate_factor * dt * dt
            white = max(floor, min(white, self._walk_upper() * dt))
        return white

    def _noise(self, dt: float) -> np.ndarray:
        p = self.params
        a = np.exp(-dt / p.vib_tau_s)
        q_vib = p.vib_std_mps2**2 * (1 - a * a) if p.use_vibration_state else 0.0
        if self._accel_bias:
            q_vib = p.accel_bias_walk_mps2**2 * dt
        if self._velocity:
            # the accelerometer's white noise integrated (the prior a density, as the gyro's;
            # the measured one per sample), or, where this sample's reading could not be used,
            # an unknown acceleration of accel_std
            if self._accel_in is not None:
                q_vib = self._velocity_walk(dt)
            else:
                q_vib = p.accel_std_mps2**2 * self._rate_factor * dt * dt
        # the gyro noise is a density: per step its variance grows with dt (at the reference rate
        # it is the per-sample value), as the measurement noise's information per second is fixed
        # (at least that: the quietest axis' white noise as measured, where the gyro gave this
        # sample's rate; a rate from the magnetic toolface or a held one keeps the prior)
        q_gyro = p.gyro_noise_rps**2 * dt * (dt * self._rate_factor)
        if p.gyro_white_tau_s > 0.0 and self._gyro_now:
            q_gyro = max(q_gyro, float(np.min(self._gwhite_ms)) * dt * dt)
        q_field = 0.0 if self._earth_free else p.mag_bias_walk_nT**2 * dt  # the earth rate: a constant
        return np.diag([q_gyro] * 3 + [p.gyro_bias_walk_rps**2 * dt] * 3 + [q_vib + 1e-12] * 3 + [q_field])

    def _earth_direction(self) -> np.ndarray:
        """The horizontal unit direction (NED) across the tool's azimuth at the first step
        without a heading, ``h = (-sin A, cos A, 0)``, fixed from then on: the horizontal earth
        rate ``e`` is fixed in the navigation frame, so is ``b = e . h`` (a random constant, no
        process noise). While the azimuth holds, ``h`` is the direction whose rate tilts the
        inclination; at the vertical (no azimuth) it is east, one of the two that do."""
        if self._earth_h is None:
            t = rotate_to_nav(self.q, np.array([0.0, 0.0, 1.0]))  # the tool axis
            s_inc = float(np.hypot(t[0], t[1]))
            self._earth_h = np.array([-t[1], t[0], 0.0]) / s_inc if s_inc > 0.0 else np.array([0.0, 1.0, 0.0])
        return self._earth_h

    # -- stepping -------------------------------------------------------------------------------
    def _usable(self, v: np.ndarray, limit_key: str) -> bool:
        """Finite and inside the sensor's full scale on every axis (``|v_i| < limit_i``)."""
        return bool(np.all(np.isfinite(v)) and np.all(np.abs(v) < self._limits[limit_key]))

    def _input_flags(self, frame: SensorFrame) -> tuple[bool, bool, int]:
        """Whether the accelerometer and the magnetometer can be used, and the flags that say why not."""
        p, quality = self.params, 0
        accel_finite = bool(np.all(np.isfinite(frame.accel_mps2)))
        accel_ok = accel_finite and self._usable(frame.accel_mps2, "accel_range_mps2")
        dead = accel_ok and float(np.linalg.norm(frame.accel_mps2)) < MIN_ACCEL_MPS2  # in range: no overflow
        if not accel_finite or dead:
            accel_ok = False  # missing, or a dead sensor's (or a logger's) zeros: not a reading
            quality |= Quality.MISSING
        elif not accel_ok:
            quality |= Quality.SATURATED
        mag_ok = False
        if frame.mag_nT is not None and p.use_mag:
            mag_finite = bool(np.all(np.isfinite(frame.mag_nT)))
            mag_ok = mag_finite and self._usable(frame.mag_nT, "mag_range_nT")
            quality |= 0 if mag_ok else (Quality.SATURATED if mag_finite else Quality.MISSING)
            if mag_ok and float(np.linalg.norm(frame.mag_nT)) < MIN_FIELD_NT:
                mag_ok = False  # a dead or shielded magnetometer
                quality |= Quality.MAG_DISTURBED
        gyro = frame.gyro_rps
        if p.use_gyro and gyro is not None and np.all(np.isfinite(gyro)):
            if not self._usable(gyro, "gyro_range_rps"):
                quality |= Quality.SATURATED  # the rate then comes from the magnetometer
        return accel_ok, mag_ok, int(quality)

    def _held(self, t_s: float, quality: int) -> AttitudeEstimate:
        """The last estimate at time ``t_s`` (a sample that cannot be used at all), or, before
        the first usable sample, a finite "know nothing" estimate: never NaN."""
        if self._last is not None:
            e = self._last
            return AttitudeEstimate(
                t_s, e.q_nb.copy(), e.inc_rad, e.azi_rad, e.tf_rad, e.inc_sigma_rad, e.azi_sigma_rad,
                e.tf_sigma_rad, e.accel_filt_mps2.copy(), int(quality | (e.quality & ~Quality.MISSING)),
            )  # fmt: skip
        unknown = float(np.pi)  # 1-sigma of an angle nothing is known about
        return AttitudeEstimate(
            t_s, np.array([1.0, 0.0, 0.0, 0.0]), 0.0, 0.0, 0.0, unknown, unknown, unknown, np.zeros(3),
            int(quality | Quality.SETTLING),
        )  # fmt: skip

    def _step(self, frame: SensorFrame) -> AttitudeEstimate:
        p, ukf = self.params, self.ukf
        if self._t_prev is not None and not frame.t_s > self._t_prev:
            # Time ran backwards or stood still (a live source's repeat): the sample is not used.
            return self._held(frame.t_s, Quality.GAP | Quality.MISSING)
        restart = self._t_prev is not None and frame.t_s - self._t_prev > RESTART_GAP_S
        if restart:
            self._reset()  # a gap no propagation can bridge: start again from this sample
        accel_ok, mag_ok, quality = self._input_flags(frame)
        if restart:
            quality |= Quality.GAP
        if self._t0 is None:
            self._t0 = frame.t_s
        if self._t_prev is not None and frame.t_s - self._t_prev > GAP_FACTOR * self.config.dt_s:
            quality |= Quality.GAP  # propagated across it; the covariance grows with the time
        gyro_prev = self._gyro_now  # the last sample's rate was its gyro's
        w_meas = self._rate(frame)
        if self._noise_model is not None and frame.rpm is not None and np.isfinite(frame.rpm):
            self._p_k = self._noise_model.step(frame.t_s, frame.rpm)
        if not self._initialised:
            # An off-axis sensor needs the spin rate for its centripetal term: without a gyro,
            # wait for the second magnetometer sample, which gives the rate.
            complete = (frame.mag_nT is None or not p.use_mag or mag_ok) and (
                frame.gyro_rps is None or not p.use_gyro or self._gyro_now
            )
            waiting = not complete and self._align_n == 0 and frame.t_s - self._t0 < ALIGN_WAIT_S
            if accel_ok and not waiting and (self._rate_known or not self.radius_m or not mag_ok):
                if self._align_n and self._t_prev is not None and frame.t_s > self._t_prev:
                    # the tangential term of a tool spinning up is part of the lever arm too
                    self._wdot = (w_meas - self._w) / (frame.t_s - self._t_prev)
                self._step_rate(w_meas, gyro_prev, frame.t_s)
                self._w = w_meas
                gravity = (
                    frame.accel_mps2 - self._p_k + (self._lever_arm_acceleration() if self.radius_m else 0.0)
                )
                mag = frame.mag_nT if mag_ok else None
                # with a gyro at the first aligned sample, the alignment averages in the frame
                # the gyro carries (any motion), else in rotation-invariant terms
                if self._align_with_gyro is None:
                    self._align_with_gyro = p.gyro_align_s > 0.0 and self._gyro_now
                if self._align_with_gyro:
                    self._align_gyro(frame.t_s, gravity, mag)
                else:
                    self._align(frame.t_s, gravity, mag)
                if self._initialised:
                    self.points.sigma_points(ukf.x, ukf.P, out=ukf.sigmas_f)
        elif self._t_prev is None:
            self._w = w_meas  # warm-started (start_from): the first sample only updates
            self._w_step = w_meas
        else:
            dt = frame.t_s - self._t_prev
            self._wdot = (w_meas - self._w) / dt if dt > 0 else np.zeros(3)
            self._step_rate(w_meas, gyro_prev, frame.t_s)
            self._w = w_meas
            self._spin(frame.t_s, dt)
            if p.gyro_white_tau_s > 0.0:
                if not self._gyro_now or dt > GAP_FACTOR * self.config.dt_s:
                    self._g_hist.clear()  # a second difference needs three adjacent readings
                if self._gyro_now:
                    self._gyro_white(np.asarray(frame.gyro_rps, dtype=float))
            if self._velocity:  # this sample's reading drives the velocity (lever arm removed)
                lever = self._lever_arm_acceleration() if self.radius_m or self._lever_est else 0.0
                self._accel_in = frame.accel_mps2 - self._p_k + lever - self._b_used if accel_ok else None
                if accel_ok and p.accel_white_tau_s > 0.0:
                    self._white_noise(np.asarray(frame.accel_mps2, dtype=float))
            ukf.Q = self._noise(dt)
            ukf.predict(dt)
            if self._velocity and self._accel_in is not None and p.accel_walk_tau_s > 0.0:
                self._walk(dt)
        if self._initialised and accel_ok:
            quality |= self._update(frame, mag_ok)
        self._t_prev = frame.t_s
        if frame.mag_nT is None or not p.use_mag:
            quality |= Quality.NO_MAGNETOMETER  # settling estimates too: every such sample says so
        if not self._initialised:
            return self._held(frame.t_s, quality)
        self._last = self._estimate(frame.t_s, quality)
        return self._last

    def _mag_disturbed(self, mag: np.ndarray, t_s: float) -> bool:
        """Total field or dip too far from the reference (drill-string magnetisation, casing, a
        building's steel).

        The total field is too far when it is off by more than ``disturbance_sigmas`` times
        the spread a homogeneous field shows (at most ``field_tolerance``): sigma^2 is the
        reference's error (a site's model, or a learnt field's larger prior), the hard iron not
        yet determined (the tool's prior) and the white noise, ``_field_var``; 3 sigma is 875 nT
        with a site's model (1.65 % of 53,000), 1,740 nT with a learnt field. The dip is too far
        beyond ``disturbance_sigmas`` times its own spread (``dip_from_budget``; at most
        ``dip_tolerance_deg``): it is measured against the filter's own "down", which every
        attitude error but a turn about the vertical moves, so its variance is the budget's as an
        angle, ``_field_var / |B|^2``, and the attitude covariance (``_attitude_cov``) through the
        dip's gradient, ``(down x m) / (|m| cos dip)`` (about 1 deg on a converged tool with a
        site's model). Before the attitude was turned by the interval's mean rate
        (``rate_midpoint``), a stick-slip's toolface lag, which no covariance carried, made such
        a tolerance flag half of the generator's stick-slip (docs/results.md). During the first
        ``DIP_CHECK_AFTER_S`` seconds after initialisation only the total field is checked (a
        bad start would otherwise lock the magnetometer out for good).
        """
        p, b_ref = self.params, self._b_n
        total_ref = float(np.linalg.norm(b_ref))
        total = float(np.linalg.norm(mag))
        k = 0.0 if self._budget_off else p.disturbance_sigmas
        tol = p.field_tolerance * total_ref
        if k > 0.0:
            tol = min(tol, k * float(np.sqrt(self._field_var)))
        if abs(total - total_ref) > tol:
            return True
        if t_s - self._t_init < DIP_CHECK_AFTER_S:
            return False
        # The filter's own "down", at the attitude the (delayed) magnetometer saw.
        q_seen = quat_multiply(self.q, rotvec_to_quat(-self._w * self.mag_delay_s))
        down_b = rotate_to_body(q_seen, np.array([0.0, 0.0, 1.0]))
        s_dip = float(np.clip(float(down_b @ mag) / total, -1.0, 1.0))
        dip = np.arcsin(s_dip)
        dip_ref = np.arcsin(np.clip(b_ref[2] / total_ref, -1.0, 1.0))
        if k > 0.0 and p.dip_from_budget:
            # the budget as an angle, and the attitude error e (body frame) through the dip's
            # gradient: d(down . m) = -e . (down x m), d(dip) = that / (|m| cos dip)
            grad = np.cross(down_b, mag) / (total * max(np.sqrt(1.0 - s_dip * s_dip), 1e-6))
            var = self._field_var / (total_ref * total_ref) + float(grad @ self._attitude_cov() @ grad)
            tol_rad = min(np.deg2rad(p.dip_tolerance_deg), k * float(np.sqrt(var)))
            return bool(abs(dip - dip_ref) > tol_rad)
        return bool(abs(np.rad2deg(dip - dip_ref)) > p.dip_tolerance_deg)

    def _acquire_heading(self, t_s: float, mag: np.ndarray) -> bool:
        """The heading from the first magnetometer samples after an alignment without one (the
        magnetometer was missing at the start): the field's horizontal part in the filter's
        navigation frame, ``C_nb m`` at the attitude the delayed magnetometer saw, averaged over
        ``gyro_align_s`` (the frame the gyro carries: the heading error stands still in it, and
        a tilt error's part turns with the tool and averages out; without a gyro, one sample),
        then the attitude turned about the vertical by ``d = dec - atan2(<m_E>, <m_N>)`` so that
        it points to (magnetic north turned by the declination). Only the direction matters,
        not the reference field's size or dip (a learnt field's first sample is enough).

        The heading's error, the attitude error about the vertical (``u = C_bn e_z`` in the
        body frame of the error state), has its correlations removed and the alignment's prior
        ``p0_attitude_rad`` as its variance: ``P <- J P J^T + p0^2 u u^T`` with ``J = I - u u^T``
        on the attitude rows. Feeding the UKF a heading that is off by any angle (the free-running
        one is 0 at the start) instead tilted the inclination by a degree and took a minute to
        recover. The velocity state (navigation frame) and the accelerometer bias estimate's
        window mean of ``C_nb`` are not turned with it (a review tried the velocity: slightly
        worse; both are short-lived). Returns whether the heading is now known (this sample then
        updates with it)."""
        p, ukf = self.params, self.ukf
        q_seen = quat_multiply(self.q, rotvec_to_quat(-self._w * self.mag_delay_s))
        m_n = rotate_to_nav(q_seen, mag)
        if self._hd_t0 is None:
            self._hd_t0 = t_s
        self._hd_sum += m_n[0:2]
        window = p.gyro_align_s if self._gyro_now else 0.0
        if t_s - self._hd_t0 + 1e-9 < window:
            return False
        d = (self.config.declination_rad or 0.0) - float(np.arctan2(self._hd_sum[1], self._hd_sum[0]))
        turn = np.array([np.cos(0.5 * d), 0.0, 0.0, np.sin(0.5 * d)])  # about the vertical, NED
        self.q = quat_normalize(quat_multiply(turn, self.q))
        u = rotate_to_body(self.q, np.array([0.0, 0.0, 1.0]))
        j = np.eye(STATE_DIM)
        j[0:3, 0:3] -= np.outer(u, u)
        P = j @ ukf.P @ j.T
        P[0:3, 0:3] += p.p0_attitude_rad**2 * np.outer(u, u)
        ukf.P = 0.5 * (P + P.T)
        self._heading = True
        self.points.sigma_points(ukf.x, ukf.P, out=ukf.sigmas_f)
        return True

    def _update(self, frame: SensorFrame, mag_ok: bool) -> int:
        p, ukf = self.params, self.ukf
        # the reading less the hard iron the estimate has determined (_update_mag_bias)
        mag = np.asarray(frame.mag_nT, dtype=float) - self._m_used if mag_ok else None
        if mag_ok and not self._field_learnt:
            if self._b_n is None:
                # the magnetometer came after the alignment: the learning starts with it
                self._t_field0 = frame.t_s
            t_from = self._t0 if self._t_field0 is None else self._t_field0
            if frame.t_s - t_from <= p.field_learn_s:
                # gravity as the alignment sees it: the lever arm's turning term removed (it
                # averages out only over whole turns, and is half of g at 150 r/min and 20 mm)
                lever = self._lever_arm_acceleration() if self.radius_m else 0.0
                self._learn_field(frame.accel_mps2 - self._p_k + lever, mag)
            else:
                self._field_learnt = True
        use_mag = mag_ok and self._b_n is not None
        quality = 0
        if use_mag:
            if self._mag_disturbed(mag, frame.t_s):
                use_mag = False
                quality |= Quality.MAG_DISTURBED
                if self._dist_since is None:
                    self._dist_since = frame.t_s
                elif frame.t_s - self._dist_since > BUDGET_PERSIST_S:
                    self._budget_off = True  # the reference is off, not the field: BUDGET_PERSIST_S
            else:
                self._dist_since = None
        if use_mag and not self._heading:
            use_mag = self._acquire_heading(frame.t_s, mag)
        self._mag_now = use_mag  # hx predicts the magnetometer only when it is there
        if use_mag and self._earth_free:
            # a magnetometer gives the heading: the earth rate is known, the state the field's
            self._state_as(earth=False)
            self.points.sigma_points(ukf.x, ukf.P, out=ukf.sigmas_f)
        if use_mag and p.mag_heading_only:
            self._mag_meas = mag
            z = np.concatenate([frame.accel_mps2, [0.0]])
            sigma_heading = p.mag_std_nT / max(float(np.hypot(self._b_n[0], self._b_n[1])), 1.0)
            r = np.array([0.0] * 3 + [sigma_heading**2 * self._rate_factor])
        else:
            accel = np.array(frame.accel_mps2, dtype=float)  # a copy: the velocity's z is zeroed below
            z = np.concatenate([accel, mag]) if use_mag else accel
            r = np.array([0.0] * 3 + [p.mag_std_nT**2 * self._rate_factor] * (3 if use_mag else 0))
        # the same information per second at any sample rate
        if self._velocity:
            z[0:3] = 0.0  # the velocity, measured as zero: a true one of velocity_std for velocity_tau
            v_std = p.rest_velocity_std_mps if self._at_rest(frame) else p.velocity_std_mps
            r[0:3] = v_std**2 * 2.0 * p.velocity_tau_s / self.config.dt_s
        else:
            r[0:3] = p.accel_std_mps2**2 * self._rate_factor
        if p.use_gate:
            zp, s = unscented_transform(self._hx(ukf.sigmas_f), self.points.Wm, self.points.Wc, np.diag(r))
            dim = z.shape[0]
            y = z - zp
            d2 = float(y @ np.linalg.solve(s, y))
            limit = GATE_CHI2[dim]
            if d2 > limit:
                r = r * (d2 / limit)
                quality |= Quality.GATED
        consider = self._consider and not self._earth_free
        ukf.update(z, R=np.diag(r), consider=CONSIDER_FIELD if consider else None)
        # Fold the attitude error into the nominal attitude and reset it.
        self.q = quat_normalize(quat_multiply(self.q, rotvec_to_quat(ukf.x[0:3])))
        ukf.x[0:3] = 0.0
        if self._estimate_gravity:
            self._update_gravity(frame.accel_mps2 - self._p_k)
        # the estimates start once the tilt is known (and go on: the sigma they add themselves
        # must not stop them)
        if not self._cal_started and self._last is not None:
            self._cal_started = self._last.inc_sigma_rad < ACCEL_BIAS_TILT_SIGMA
        tilt_known = self._cal_started
        if self._bias_est and self._accel_in is not None and tilt_known:
            self._update_accel_bias(frame.t_s, self._accel_in + self._b_used)
        if self._lever_est and self._accel_in is not None and tilt_known and self._gyro_now:
            self._update_lever_arm(frame.t_s, self._accel_in - self._lever_arm_acceleration())
        if self._mag_bias_est and use_mag and tilt_known and self._field_learnt:
            self._update_mag_bias(frame.t_s, frame.mag_nT)
        elif self._mb_n:
            self._mb_sum[:] = 0.0  # a window needs every sample of it
            self._mb_n = 0
            self._mb_t0 = None
        return quality

    def _update_mag_bias(self, t_s: float, reading: np.ndarray) -> None:
        """The magnetometer's hard iron ``h`` against the reference field.

        The reading is ``m = C_bn B + h``, ``h`` fixed in the tool frame (the sensor's bias, the
        drill string's magnetisation), and the magnetometer itself steers the attitude: what a
        hard iron does shows as an attitude error. The attitude errors that move the reading
        first are a heading error (a turn about the vertical: along ``u_e = C_bn e_e``, magnetic
        east in the tool frame) and a toolface error (a turn about the tool axis: along ``z x
        C_bn B``), the two a turning, vibrating tool has most of. So each sample's residual ``r
        = m - C_bn B_ref`` (at the attitude the delayed magnetometer saw) is taken across both,
        ``P r`` with ``P = I - u_e u_e^T - u_t u_t^T`` (``u_t`` the toolface direction made
        orthogonal to ``u_e``, unit): ``P r = P h + P u_v dB_v + P u_h dB_h`` (``u_v``, ``u_h``:
        down and magnetic north in the tool frame; ``dB`` the reference field's own errors, a
        site's model missing the local field by about 150 nT, or a learnt field holding the hard
        iron the learning saw). Its window means over ``accel_bias_window_s`` are three scalar
        Kalman updates (tool axes) of the five random constants.

        A window counts only where the tool turned through ``MAG_BIAS_TURN_RAD`` about its axis
        in it: then the tool-frame directions of the remaining (tilt) errors and of the field
        turn, and average out of the mean, while ``h`` stays; a lateral hard iron of 150 nT is
        found to 5 nT in a minute (tested). A hand-held sensor or a sliding tool does not turn
        so, and its slow attitude errors would pass for a hard iron (on BROAD's hand-held
        trials, whose field is not uniform in the room, an estimate from every window made the
        heading 0.4-1.3 deg worse). The axial part is seen only along the one direction left and
        only against the site's field, so no better than that field (the short-collar correction:
        its sigma stays at 140-220 nT of a 230-250 nT prior, and a field error taken for axial
        interference is the estimate's one large loss, ``benchmarks/hard_iron.py``). The noise is
        matched as for the accelerometer's bias; the part of ``h`` the data determined is taken
        off the readings."""
        p = self.params
        if self._b_ref is None:
            self._b_ref = self._b_n.copy()  # the site's field, or the learnt one
        b = self._b_ref
        b_h = float(np.hypot(b[0], b[1]))
        if b_h < 1.0:
            return  # at a magnetic pole: no horizontal field
        if self._mb_t0 is None:
            self._mb_t0 = t_s
        q_m = quat_multiply(self.q, rotvec_to_quat(-self._w * self.mag_delay_s))
        u_v = rotate_to_body(q_m, np.array([0.0, 0.0, 1.0]))
        u_h = rotate_to_body(q_m, np.array([b[0] / b_h, b[1] / b_h, 0.0]))
        u_e = np.cross(u_v, u_h)
        field = b[2] * u_v + b_h * u_h
        r = reading - field
        # and across what a toolface error (a turn about the tool axis) moves: z x field
        u_t = np.array([-field[1], field[0], 0.0])
        u_t -= u_e * float(u_e @ u_t)
        norm_t = float(np.linalg.norm(u_t))
        u_t = u_t / norm_t if norm_t > 1e-3 * b_h else np.zeros(3)
        self._mb_sum[0:3] += r - u_e * float(u_e @ r) - u_t * float(u_t @ r)
        self._mb_sum[3:12] -= (np.outer(u_e, u_e) + np.outer(u_t, u_t)).ravel()
        self._mb_sum[12:15] += u_v - u_t * float(u_t @ u_v)  # P u_v (u_e is across u_v and u_h)
        self._mb_sum[15:18] += u_h - u_t * float(u_t @ u_h)
        self._mb_sum[18] += self._w[2] * self.config.dt_s
        self._mb_n += 1
        if t_s - self._mb_t0 + 1e-9 < p.accel_bias_window_s:
            return
        n = self._mb_n
        mean = self._mb_sum / n
        turned = abs(float(self._mb_sum[18]))
        self._mb_sum[:] = 0.0
        self._mb_n = 0
        self._mb_t0 = None
        if turned < MAG_BIAS_TURN_RAD:
            return  # a window the tool did not turn through: attitude errors do not average out
        self._mb_windows += 1
        floor = self._mag_white**2 / n
        proj = np.eye(3) + mean[3:12].reshape(3, 3)  # <P>
        for i in range(3):  # one scalar update per tool axis
            h_row = np.array([*proj[i], mean[12 + i], mean[15 + i]])
            self._m_est, self._P_m = self._windowed_update(
                self._m_est, self._P_m, h_row, mean[i], self._mb_r, i, self._mb_windows, floor
            )
        used = self._determined(self._m_est, self._P_m, self._p0_mb)
        self._m_used = used[0:3]

    def _update_lever_arm(self, t_s: float, reading: np.ndarray) -> None:
        """The sensor's lever arm ``r`` from the rotation, where nobody gave it.

        A sensor ``r`` off the point whose velocity stays bounded reads ``G = C_bn g - a`` with
        ``a = w x (w x r) + wdot x r`` (the centripetal and tangential terms): the residual ``G -
        C_bn g`` (the reading less the bias taken off, gravity at the attitude the delayed
        accelerometer saw) is ``-A r``, ``A = [w x]^2 + [wdot x]``, linear in ``r``. Over a window
        of ``accel_bias_window_s`` the residual's and ``A``'s means give three scalar Kalman
        updates of ``r`` (a random constant); gravity's and a vibration's turning parts average
        out of them. A tool spinning about its axis determines the radial components (at 120
        r/min a 50 mm radius is 0.8 g), never the axial one; a sensor that does not turn, none.
        The noise is matched from the innovations, as for the bias; the term uses the part of the
        estimate the data determined, ``(I - P / p0^2) r``."""
        p = self.params
        q_a = quat_multiply(self.q, rotvec_to_quat(-self._w * self.delay_s))
        if self._la_t0 is None:
            self._la_t0 = t_s
        w, wd = self._w, self._wdot
        wx = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
        wdx = np.array([[0.0, -wd[2], wd[1]], [wd[2], 0.0, -wd[0]], [-wd[1], wd[0], 0.0]])
        self._la_sum[0:3] += reading - rotate_to_body(q_a, self._g_n)
        self._la_sum[3:12] += (wx @ wx + wdx).ravel()
        self._la_n += 1
        if t_s - self._la_t0 + 1e-9 < p.accel_bias_window_s:
            return
        n = self._la_n
        y = self._la_sum[0:3] / n
        a = self._la_sum[3:12].reshape(3, 3) / n
        self._la_sum[:] = 0.0
        self._la_n = 0
        self._la_t0 = None
        self._la_windows += 1
        for i in range(3):  # one scalar update per axis: y_i = -A_i . r
            self._r_est, self._P_r = self._windowed_update(
                self._r_est, self._P_r, -a[i], y[i], self._la_r, i, self._la_windows, self._white_ms / n
            )
        self._r_used = self._determined(self._r_est, self._P_r, p.p0_lever_arm_m)

    def _update_accel_bias(self, t_s: float, gravity_reading: np.ndarray) -> None:
        """The accelerometer's bias from the vertical specific force, where gravity ``g`` is known.

        A body whose velocity stays bounded has a mean vertical specific force ``g``; a tilt error
        turns the reading about a horizontal axis and changes its vertical component only to
        second order, so what is left over, ``y = <(C_nb G)_z> - g`` over a window of
        ``accel_bias_window_s``, is the bias seen along the vertical, ``y = <u> . b`` with ``u =
        C_bn e_z`` (down in the tool frame) plus the window's true mean vertical acceleration.
        Each window is one scalar Kalman update of the three biases (a random constant with a
        walk of ``accel_bias_walk_mps2``), from the first sample whose reported inclination sigma
        is under ``ACCEL_BIAS_TILT_SIGMA``. A tool spinning about its axis sweeps ``u`` round a
        cone: its axial bias (which no rotation separates from the tilt) is then observable
        through the known gravity, as long as the axis is not horizontal; a hand that turns the
        sensor through several attitudes makes all three observable. The measurement noise is
        the window means' own scatter, matched from the innovations (a robust running mean of
        ``e^2 - u P u``, each term at most ``WHITE_CLIP`` times the mean, so that a tap is not
        taken as noise for long), from a prior that is the larger of the tool's and what the
        first window's own velocity leaves in its mean (:meth:`_window_velocity_noise`: 0.32
        m/s^2 where the generator's lateral 2 g mesh vibration reaches the vertical of a tool at
        35 deg, against the prior's 0.1), and an innovation beyond 3 sigma is de-weighted
        (Huber). What is taken off the readings is the part of the estimate the data determined
        (see the end)."""
        p = self.params
        q_a = quat_multiply(self.q, rotvec_to_quat(-self._w * self.delay_s))
        if self._ba_t0 is None:
            self._ba_t0 = t_s
        z = rotate_to_nav(q_a, gravity_reading)[2]
        if self._ba_tprev is not None and t_s - self._ba_tprev > 1.5 * self.config.dt_s:
            self._ba_broken = True  # a sample missing: its share of the integral is lost
        self._ba_tprev = t_s
        self._ba_sum[0] += z
        self._ba_sum[1:4] += rotate_to_body(q_a, np.array([0.0, 0.0, 1.0]))
        self._ba_dcm += quat_to_dcm(q_a)
        self._ba_n += 1
        if self._ba_windows == 0:  # the first window: its velocity sets the noise's prior
            vel = self._ba_vel
            vel[0] += (z - self._g_n[2]) * self.config.dt_s
            vel[1] += vel[0]
            vel[2] += vel[0] * vel[0]
            vel[3] += self._ba_n * vel[0]
        if t_s - self._ba_t0 + 1e-9 < p.accel_bias_window_s:
            return
        y = self._ba_sum[0] / self._ba_n - self._g_n[2]
        u = self._ba_sum[1:4] / self._ba_n
        self._P_ba += np.eye(3) * (p.accel_bias_walk_mps2**2 * (t_s - self._ba_t0))
        self._ba_sum[:] = 0.0
        self._ba_mean_dcm = self._ba_dcm / self._ba_n
        self._ba_dcm = np.zeros((3, 3))
        self._ba_t0 = None
        n = self._ba_n
        self._ba_n = 0
        self._ba_windows += 1
        if self._ba_windows == 1:  # the noise's prior: the tool's, or the first window's own velocity's
            self._ba_r = max(self._ba_r, self._window_velocity_noise(n))
        if p.accel_bias_velocity_integral:
            self._integral_update(u, y, n)
        else:
            noise = np.array([self._ba_r])
            self._b_a, self._P_ba = self._windowed_update(
                self._b_a, self._P_ba, u, y, noise, 0, self._ba_windows, self._white_ms / n
            )
            self._ba_r = float(noise[0])
        # Taken off the readings: the estimate less its part that only the prior holds. Where the
        # data have not determined a direction (across a tool that does not turn, along the
        # vertical of a sensor that stays level) a motion the model lacks (a hand's lever arm, a
        # misalignment) can still move the estimate by its prior's sigma, and a bias across the
        # vertical is a tilt: taken off whole, 0.01 g there tilted BROAD's trials by half a degree.
        p0 = self._p0_bias if p.accel_bias_determined_only else 0.0
        self._b_used = self._determined(self._b_a, self._P_ba, p0)

    def _integral_update(self, u: np.ndarray, y: float, n: int) -> None:
        r"""One window of the accelerometer-bias estimate as a velocity integral.

        A window's mean ``y`` (of ``n`` samples, ``T = n dt``) is ``u . b`` plus ``(v_k -
        v_{k-1}) / T``, the change of the true vertical velocity over the window: consecutive
        windows' errors cancel in their sum, which a bounded velocity keeps bounded. Measured one
        by one (``_windowed_update``), ``N`` windows determine the bias to ``s / (T sqrt(N))``
        (``s`` the velocity's spread); summed, to about ``s / (T N)``: on the independent
        generator's returned collar the independent windows' sigma of the axial bias read ten
        times its error. So the sum is measured,

        .. math:: Z_k = \sum_{j \le k} y_j T_j = C_k + v_k, \qquad
                  C_k = C_{k-1} + T_k u_k \cdot b_k, \quad C_0 = -v_0,

        a linear Kalman filter of the bias (a random constant with a walk) and ``C`` (prior
        ``s^2``, the first velocity), the noise ``v_k`` of variance ``s^2``: the same spread the
        windowed form's noise ``2 s^2 / T^2`` stood for (its first window's prior).
        ``s^2`` is matched from the innovations as there (from its prior as if
        ``ACCEL_BIAS_PRIOR_WINDOWS`` windows had shown it, then over about
        ``ACCEL_BIAS_MATCH_WINDOWS``, each term at most ``WHITE_CLIP`` times the mean). What does
        walk in ``Z`` is the reading's white noise, ``n sigma^2 dt^2`` a window (``sigma^2`` the
        white measure), or less where the velocity input's own walk shows less
        (:meth:`_velocity_walk`, what the velocity state's process noise is): ``C``'s process
        noise. A sample missing from the window (an interval
        beyond 1.5 samples) loses its share of the integral: the velocity across it is unknown,
        ``2 s^2`` more on ``C``. An innovation beyond 3 sigma is a velocity that jumped (a shock
        that did not return): ``C`` takes its excess variance, so that it, not the bias, absorbs
        the jump.

        Parameters
        ----------
        u : ndarray, shape (3,)
            The window's mean "down" in the tool frame.
        y : float
            The window's mean vertical specific force less ``g`` (m/s^2).
        n : int
            The samples in the window."""
        t = n * self.config.dt_s
        if self._ba_windows == 1:  # the windowed prior 2 s^2 / T^2 as a spread; C = -v_0
            self._ba_r *= 0.5 * t * t
            self._P_cc = self._ba_r
        s2 = self._ba_r
        # propagate: C += T u . b
        pu = self._P_ba @ u
        walk = n * self._velocity_walk(self.config.dt_s)
        self._P_cc += t * t * float(u @ pu) + 2.0 * t * float(u @ self._P_bc) + walk
        self._P_bc = self._P_bc + t * pu
        self._ba_d -= t * float(u @ self._b_a)
        if self._ba_broken:
            self._P_cc += 2.0 * s2
            self._ba_broken = False
        self._ba_d += y * t
        # the update of Z = C + v
        k = max(1.0 / (self._ba_windows + ACCEL_BIAS_PRIOR_WINDOWS), 1.0 / ACCEL_BIAS_MATCH_WINDOWS)
        e = self._ba_d
        hph = self._P_cc
        term = min(max(e * e - hph, 0.0), WHITE_CLIP * s2)
        s2 += k * (term - s2)
        self._ba_r = s2
        s = hph + s2
        if e * e > 9.0 * s:  # a velocity that jumped: C takes it
            self._P_cc += e * e - s
            hph, s = self._P_cc, e * e
        g_b, g_c = self._P_bc / s, hph / s
        self._b_a = self._b_a + g_b * e
        self._ba_d -= g_c * e
        P_ba = self._P_ba - np.outer(g_b, g_b) * s
        self._P_ba = 0.5 * (P_ba + P_ba.T)
        self._P_bc = self._P_bc - g_b * (g_c * s)
        self._P_cc -= g_c * g_c * s

    def _window_velocity_noise(self, n: int) -> float:
        """What the window's own vertical velocity leaves in its mean specific force.

        The window's mean is ``y = (U(T) - U(0)) / T``, ``U`` the vertical specific force less
        ``g`` integrated over the window of ``T = n dt``: a body whose velocity ``v`` stays bounded
        leaves ``(v(T) - v(0)) / T`` in it, of variance ``2 s^2 / T^2`` where its velocity's spread
        is ``s`` and its two ends are uncorrelated (a vibration of a few cycles per window). ``s^2``
        is measured in the window itself as the residual variance of ``U`` about its least-squares
        line (the line takes the bias and any constant acceleration; the sums ``_ba_vel`` over
        ``k = 1..n``). A white reading leaves about 2/15 of its own ``sigma^2 / n`` here (a
        random walk about its line), which the white measure's floor covers; a vertical velocity
        of amplitude ``A`` at a few cycles per window leaves ``A / T``, and the generator's
        lateral 2 g mesh vibration (0.5 m/s), seen along the vertical of a tool at 35 deg, 0.32
        m/s^2, three times the prior's scatter: weighed with the prior's, as if ten windows
        had shown it, two early windows took the axial bias to 0.16 m/s^2 (the truth: none).
        Only the first window's sets the prior (with the tool's, the larger), and the matching
        from the innovations goes on from it: the two ends are not always uncorrelated (the
        mesh at three times 120 r/min is 6 Hz, six cycles a window, and the returned baseline's
        means scatter by 0.0055 (m/s^2)^2 over a minute against this measure's 0.012), and as a
        floor on every window it slowed the bias there. 0 for ``n < 3``."""
        if n < 3:
            return 0.0
        su, suu, sku = self._ba_vel[1:4]
        sk = n * (n + 1) / 2.0
        sxx = n * (n + 1) * (2 * n + 1) / 6.0 - sk * sk / n
        sxy = sku - sk * su / n
        syy = suu - su * su / n
        res = max(syy - sxy * sxy / sxx, 0.0) / (n - 2)
        t = n * self.config.dt_s
        return 2.0 * res / (t * t)

    @staticmethod
    def _windowed_update(
        x: np.ndarray, P: np.ndarray, h: np.ndarray, y: float, noise: np.ndarray, i: int,
        windows: int, floor: float,
    ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """One scalar Kalman update of an estimate ``x`` (covariance ``P``) beside the UKF with
        ``y = h . x`` (the bias, lever-arm and hard-iron estimates' window means; ``windows``:
        this one's count). Its noise, ``noise[i]`` (updated in place), is the window means'
        scatter matched from the innovations: a robust running mean that starts from the prior as
        if ``ACCEL_BIAS_PRIOR_WINDOWS`` windows had shown it and then runs over about
        ``ACCEL_BIAS_MATCH_WINDOWS``, each term at most ``WHITE_CLIP`` times the mean, never below
        ``floor`` (what the sensor's white noise leaves in a window's mean); an innovation beyond
        3 sigma is de-weighted (Huber: a tap, a shock)."""
        k = max(1.0 / (windows + ACCEL_BIAS_PRIOR_WINDOWS), 1.0 / ACCEL_BIAS_MATCH_WINDOWS)
        e = y - float(h @ x)
        hph = float(h @ P @ h)
        term = min(max(e * e - hph, 0.0), WHITE_CLIP * noise[i])
        noise[i] += k * (term - noise[i])
        s = hph + max(noise[i], floor)
        if e * e > 9.0 * s:
            s *= e * e / (9.0 * s)
        gain = P @ h / s
        P = P - np.outer(gain, gain) * s
        return x + gain * e, 0.5 * (P + P.T)

    @staticmethod
    def _determined(x: np.ndarray, P: np.ndarray, p0: float | np.ndarray) -> np.ndarray:
        """The part of an estimate ``x`` (prior ``N(0, diag(p0^2))``, posterior covariance ``P``)
        the data determined: ``(I - P diag(p0)^-2) x``; where ``P << p0^2`` it is ``x`` whole,
        where the data said nothing (``P = p0^2``) zero. ``p0`` 0 (a scalar): ``x`` whole."""
        if np.ndim(p0) == 0:
            return x.copy() if p0 == 0.0 else x - P @ x / p0**2
        return x - P @ (x / np.asarray(p0) ** 2)

    def _white_noise(self, accel: np.ndarray) -> None:
        """The accelerometer's white noise per sample, measured: the mean square of the readings'
        second differences ``a_k - 2 a_(k-1) + a_(k-2)`` over 6 (their variance for white noise
        of variance 1), per axis (over 3 more), a running mean over ``accel_white_tau_s``, each
        sample's term at most ``WHITE_CLIP`` times the mean (a tap or a shock is not white noise:
        unclipped, one would blind the velocity for seconds; the clip costs white noise nothing,
        as its terms exceed 9 times their mean with a probability of 6e-6). A second difference
        all but cancels what the body really does: of a vibration at a tenth of the sample rate
        it keeps 15 % of the variance, of white noise 600 %, and a 6 Hz one at 100 Hz 2 %."""
        d = self._second_difference(self._a_hist, accel)
        if d is None:
            return
        self._white_n += 1
        k = max(1.0 / self._white_n, min(self.config.dt_s / self.params.accel_white_tau_s, 1.0))
        e = float(d @ d) / 18.0
        if self._white_n > 1 and self._white_ms > 0.0:  # robust: a tap or a shock adds at most
            e = min(e, WHITE_CLIP * self._white_ms)  # 9 times the mean (a mean of 0 clips nothing)
        self._white_ms += k * (e - self._white_ms)

    def _walk(self, dt: float) -> None:
        """The velocity's walk, measured: the velocity input ``g_n - C_nb G`` (the reading the
        velocity integrates, turned as it is), integrated to ``U``; ``U``'s mean over each
        ``WALK_STEP_S``, and the increments of these means over the last ``WALK_SHORT`` and
        ``WALK_LONG`` steps, ``d_s`` and ``d_l``. A bounded velocity of spread ``s`` (a vibration,
        the collar's return after a shock) adds ``2 s^2`` to both mean squares, once its
        correlation time is shorter than the short span, and of a vibration whose period is short
        against the step the mean keeps next to nothing (of the mesh's 0.5 m/s at 2 g and three
        times 120 r/min, point samples read 5 times the white measure's rate); a walk of rate
        ``q`` adds ``q (T - w / 3)`` to each (``w`` the step the means are over):
        ``(|d_l|^2 - |d_s|^2) / (3 (T_l - T_s))`` is ``q`` per axis, the bounded part gone. Its
        running mean over ``accel_walk_tau_s`` (each term signed: a bounded body's are zero on
        average) is ``_walk_ms``. A tilt error's leak
        ``g d`` counts as a walk (it is one, to the velocity), so a filter that is off trusts its
        velocity less. The reading is turned at the attitude the delayed accelerometer saw, as
        the velocity's is. A gap in time (beyond ``GAP_FACTOR`` intervals) empties the ring: the
        increments start again after it; so does a tilt the filter does not know well enough, one
        whose leak at its 1-sigma (:meth:`_tilt_leak`) would add more to a term than the white
        measure's rate (an alignment's first seconds, 0.1-1 deg without a magnetometer: counted,
        they held the walk at a third of the white rate for a minute on a collar whose velocity
        returns); each term at most ``WALK_CLIP`` times the larger of the mean and the white
        measure's rate."""
        n_sub = max(1, round(WALK_STEP_S / self.config.dt_s))
        if dt > GAP_FACTOR * self.config.dt_s:
            self._walk_ring.clear()
            self._walk_k = 0
            self._walk_us[:] = 0.0
            return
        q_a = quat_multiply(self.q, rotvec_to_quat(-self._w * self.delay_s))
        u = self._g_n - rotate_to_nav(q_a, self._accel_in)
        self._walk_u += u * dt
        self._walk_us += self._walk_u
        self._walk_k += 1
        if self._walk_k < n_sub:
            return
        self._walk_k = 0
        ring = self._walk_ring
        step = n_sub * self.config.dt_s
        if self._tilt_leak(step) > self._white_ms * self.config.dt_s:
            ring.clear()  # the tilt is not known well enough for its leak not to pass for a walk
        ring.append(self._walk_us / n_sub)
        self._walk_us[:] = 0.0
        if len(ring) > WALK_LONG + 1:
            ring.pop(0)
        if len(ring) < WALK_LONG + 1:
            return
        d_l, d_s = ring[-1] - ring[0], ring[-1] - ring[-1 - WALK_SHORT]
        span = (WALK_LONG - WALK_SHORT) * n_sub * self.config.dt_s
        e = float(d_l @ d_l - d_s @ d_s) / (3.0 * span)
        scale = max(self._walk_ms, self._white_ms * self.config.dt_s)
        if self._walk_n > 0 and scale > 0.0:
            e = min(e, WALK_CLIP * scale)
        self._walk_n += 1
        k = max(1.0 / self._walk_n, min(n_sub * self.config.dt_s / self.params.accel_walk_tau_s, 1.0))
        dev = e - self._walk_ms
        self._walk_ms += k * dev
        self._walk_var += k * (dev * dev * (1.0 - k) - self._walk_var)

    def _tilt_leak(self, step: float) -> float:
        """What a tilt error as large as the filter's tilt uncertainty adds to a term of
        :meth:`_walk`: its leak ``g d`` over the long and the short span, ``g^2 |d|^2 (T_l^2 -
        T_s^2) / (3 (T_l - T_s)) = g^2 |d|^2 (T_l + T_s) / 3``, with ``|d|^2`` the attitude
        error's variance across gravity (both horizontal axes)."""
        P = self.ukf.P[0:3, 0:3]
        g_b = rotate_to_body(self.q, np.array([0.0, 0.0, 1.0]))
        tilt_var = float(np.trace(P) - g_b @ P @ g_b)
        return float(self._g_n[2]) ** 2 * tilt_var * step * (WALK_LONG + WALK_SHORT) / 3.0

    def _walk_upper(self) -> float:
        """The walk's rate at its running mean plus ``WALK_SIGMAS`` standard errors: the terms'
        scatter over the independent long spans the mean holds, ``min(n step, 2 tau) / T_l``
        (the running mean's memory; at least one)."""
        step = max(1, round(WALK_STEP_S / self.config.dt_s)) * self.config.dt_s
        memory = min(self._walk_n * step, 2.0 * self.params.accel_walk_tau_s)
        spans = max(1.0, memory / (WALK_LONG * step))
        return self._walk_ms + WALK_SIGMAS * float(np.sqrt(self._walk_var / spans))

    @staticmethod
    def _second_difference(hist: list[np.ndarray], x: np.ndarray) -> np.ndarray | None:
        """``x - 2 x_(k-1) + x_(k-2)`` against the last two readings kept in ``hist``, which then
        keeps ``x`` instead of the older one; None until two were kept."""
        d = x - 2.0 * hist[1] + hist[0] if len(hist) == 2 else None
        if d is not None:
            hist.pop(0)
        hist.append(x.copy())
        return d

    def _gyro_white(self, gyro: np.ndarray) -> None:
        """The gyro's white noise per sample, measured per axis as the accelerometer's
        (``_white_noise``): the running mean square of the readings' second differences over 6,
        over ``gyro_white_tau_s``, each term at most ``WHITE_CLIP`` times its axis' mean.

        What the second difference keeps is what the propagation cannot follow: the sensor's
        noise, and of the true rate only what changes within a few samples (a slip's kick, a
        tap, a hand's jerk), which a rate held over each interval integrates wrongly as well. A
        steady spin, stick-slip's slow swing and a hand's turn all but cancel in it. It raises the
        prior (``gyro_noise_rps``, MWD grade) where a gyro is noisier (the hand-held MEMS
        IMU: up to 0.013 rad/s at 100 Hz while BROAD's trial 07 turns fast); it never lowers it: the
        prior also stands for the scale-factor and misalignment errors on a changing rate, which
        a second difference cannot see (measured, docs/results.md: lowered to the white noise,
        the MuJoCo tool's 0.1 % and 0.1 deg put its horizontal scenario behind vqf and its
        sliding one further behind)."""
        d = self._second_difference(self._g_hist, gyro)
        if d is None:
            return
        self._gwhite_n += 1
        k = max(1.0 / self._gwhite_n, min(self.config.dt_s / self.params.gyro_white_tau_s, 1.0))
        e = d * d / 6.0
        if self._gwhite_n > 1:  # (an axis whose mean is still 0 clips nothing)
            e = np.where(self._gwhite_ms > 0.0, np.minimum(e, WHITE_CLIP * self._gwhite_ms), e)
        self._gwhite_ms += k * (e - self._gwhite_ms)

    def _at_rest(self, frame: SensorFrame) -> bool:
        """Rest: for ``rest_min_s``, the rate less the estimated bias under ``rest_rate_dps`` and
        the accelerometer within ``rest_accel_mps2`` of its first-order low-pass (``rest_tau_s``)."""
        p, t = self.params, frame.t_s
        a = np.asarray(frame.accel_mps2, dtype=float)
        if self._acc_lp is None:
            self._acc_lp = a.copy()
        self._acc_lp += min(self.config.dt_s / p.rest_tau_s, 1.0) * (a - self._acc_lp)
        rate = float(np.linalg.norm(self._w - self.ukf.x[3:6]))
        still = (
            self._gyro_now
            and rate < np.deg2rad(p.rest_rate_dps)
            and float(np.linalg.norm(a - self._acc_lp)) < p.rest_accel_mps2
        )
        if not still:
            self._rest_since = None
            return False
        if self._rest_since is None:
            self._rest_since = t
        return t - self._rest_since >= p.rest_min_s

    def _update_gravity(self, accel: np.ndarray) -> None:
        """Gravity not given: the length of the accelerometer's mean in the navigation frame, a
        running mean for ``gravity_tau_s`` seconds of samples, then exponential with that time
        constant. A constant attitude error turns the mean but keeps its length; vibration, the
        lever arm and lateral biases, which turn with the tool, average out."""
        n_max = max(self.params.gravity_tau_s / self.config.dt_s, 1.0)
        if self._g_n_count < n_max:
            self._g_n_count += 1
        else:
            self._g_sum *= 1.0 - 1.0 / n_max
        self._g_sum += rotate_to_nav(self.q, accel)
        self._g_n[2] = float(np.linalg.norm(self._g_sum)) / min(self._g_n_count, n_max)

    def _attitude_cov(self) -> np.ndarray:
        """The reported attitude error covariance: the UKF's, plus what the accelerometer bias
        estimate's own uncertainty does to the tilt (it lives beside the UKF, whose covariance
        does not know it). The velocity state zeroes the mean acceleration, so a bias error ``db``
        leaves the tilt that cancels the horizontal part of its mean in the navigation frame,
        ``<C_nb> db`` over the last window (a lateral bias of a tool spinning about its axis
        averages out of it; an axial one does not): ``dtheta_n = e_z x <C_nb> db / g``, turned into
        the body frame of the error state; its covariance ``J P_b J^T``."""
        p3 = self.ukf.P[0:3, 0:3]
        if not self._bias_est or self._ba_mean_dcm is None:
            return p3
        tilt = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]) / self._g_n[2]
        j = quat_to_dcm(self.q).T @ tilt @ self._ba_mean_dcm
        return p3 + j @ self._P_ba @ j.T

    def _lead(self) -> np.ndarray | None:
        """``exp(w gyro_delay)``, the turn from the attitude the filter carries to the one at
        the sample's time stamp; None without a gyro delay."""
        if self.lead_s == 0.0:
            return None
        return rotvec_to_quat(self._w * self.lead_s)

    def output_attitude(self) -> tuple[np.ndarray, np.ndarray]:
        """The attitude at the last sample's time stamp and its 3x3 error covariance in that
        body frame: the filter's, carried forward by the gyro's delay, ``q ⊗ d`` with ``d =
        exp(w gyro_delay)``; an error ``e`` of the carried attitude is ``C(d)^T e`` there, so the
        covariance is ``C(d)^T P C(d)``."""
        lead, p3 = self._lead(), self.ukf.P[0:3, 0:3]
        if lead is None:
            return self.q.copy(), p3.copy()
        c = quat_to_dcm(lead)
        return quat_normalize(quat_multiply(self.q, lead)), c.T @ p3 @ c

    def _estimate(self, t_s: float, quality: int) -> AttitudeEstimate:
        c = self.config
        lead = self._lead()
        q = self.q if lead is None else quat_normalize(quat_multiply(self.q, lead))
        azi, inc, gtf = quat_to_survey(q)
        # Attitude sigmas: the error covariance through the survey angles (7 points, 3-D), each
        # point's error applied in the carried frame before the lead (the covariance's frame).
        pts = self._survey_points
        sig = pts.sigma_points(np.zeros(3), self._attitude_cov())
        q_i = quat_multiply(self.q, rotvec_to_quat(sig))
        if lead is not None:
            q_i = quat_multiply(q_i, lead[None, :])
        a_i, i_i, t_i = quat_to_survey(q_i)

        def sigma(v: np.ndarray) -> float:
            r = wrap_pi(v - v[0])
            return float(np.sqrt(max(pts.Wc @ (r * r), 0.0)))

        # q is referred to the north the initial survey used: true when a declination is known.
        azi = float(azi)
        flags = 0
        if inc < c.vertical_threshold_rad:
            flags |= Quality.NEAR_VERTICAL | Quality.AZIMUTH_ILL_CONDITIONED
            tf = float(turn_angle(azi + gtf))  # magnetic (here: referred) toolface, A + T
        else:
            tf = float(gtf)
        if abs(np.sin(inc) * np.sin(azi - (c.declination_rad or 0.0))) >= c.east_west_threshold:
            flags |= Quality.AZIMUTH_ILL_CONDITIONED
        if self._b_n is None or not self._heading:
            # no reference field, or no magnetometer sample used yet: the azimuth is not measured
            flags |= Quality.NO_MAGNETOMETER
        # Without a magnetometer the heading is the free-running one (0 at the start, then the
        # gyro's integral): finite, but the azimuth is unknown, so its sigma is pi.
        no_mag = (quality | flags) & Quality.NO_MAGNETOMETER
        g_f = rotate_to_body(q, self._g_n)
        return AttitudeEstimate(
            t_s,
            q.copy(),
            float(inc),
            azi,
            tf,
            sigma(i_i),
            float(np.pi) if no_mag else sigma(a_i),
            sigma(t_i),
            g_f,
            int(quality | flags),
        )
