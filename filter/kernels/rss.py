"""Compiled ``rss-ukf``: the 10-state error-state quaternion UKF in one numba kernel.

A transcription of :class:`rssbench.filter.rss_ukf.RssUKF` (which stays as the plain-Python
oracle), branch for branch: saturation, NaN and time-gap handling, repeated or backward time,
the magnetometer rate without a (usable) gyro, coarse alignment, the reference field learnt
from the data when the stream has no field model, the magnetometer disturbance check (its dip
part ``DIP_CHECK_AFTER_S`` after initialisation), sensor delays, the lever arm, the velocity
state (the accelerometer its input, rest detection, the white noise measured, the accelerometer
bias from the vertical specific force where gravity is given, the sensor's lever arm from the
rotation where no radius is given, both windowed Kalman filters beside the UKF whose
uncertainty the reported attitude covariance carries), the magnetometer's hard iron against the
reference field in windows the tool turned through (a 5-state windowed Kalman filter, the part
it determined taken off the readings), the reference field's error along ``w`` (the tenth
state, a navigation-frame field: :meth:`RssUKF._hx`; held at the centre point's value until the
spin latch, :func:`_spin`, has seen the tool turn), the vibration
state, the innovation gate, the paper's noise model when the stream carries it, and the
azimuth sigma of pi (azimuth unknown) on every sample flagged ``NO_MAGNETOMETER``. The
filter's memory is one float64 vector ``state`` (the nominal attitude ``q``, the error state
``x`` and covariance ``P``, sigma points, rates, the held estimate, alignment and field-learning
sums, the noise model's recursion and the scratch of one step), its configuration another
(``par``); :func:`rss_run` loops over samples in compiled code and ``step``
calls it on one sample, so offline and live share one code path.

Per sample, with ``n = 10`` and ``2 n + 1`` sigma points of ``x, P``: each point's attitude
``q ⊗ exp(dtheta_i)`` is propagated through ``exp((w - b_i - T(q_i) w_ie) dt)``, the new nominal
attitude is the centre point's, and the points are re-expressed as ``log(q_nom^-1 ⊗ q_i)``; the
unscented mean and covariance plus ``Q(dt)`` are the prediction, redrawn (with the velocity
state each point's velocity also integrates ``g_n - T(q_i ⊗ exp(-w tau_a))^T G``). The update
predicts the velocity (measured as zero) or ``T(q_i ⊗ exp(-w tau_a)) g + P(k) - a_lever``, and
``T(q_i ⊗ exp(-w tau_m)) (B_n + f_i w)`` (``f_0`` for every point before the latch), forms ``S``,
``Pxz``, ``K = Pxz S^-1``, and folds ``dtheta`` into ``q``.

The offline smoother ``rss-rts`` runs its two passes on this kernel: :func:`rss_start_from` is
:meth:`RssUKF.start_from` (the backward pass's warm start) and :func:`rss_run_record` records the
attitude and its covariance after each sample.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from rssbench.filter.calibration import Calibration
from rssbench.filter.kernels.core import (
    NP_SIZE,
    NS_SIZE,
    RAD2DEG,
    cholesky_top_left,
    clip1,
    cross_cov,
    jit,
    jit_inline,
    kalman_update,
    noise_params,
    noise_step,
    qmul,
    qnormalize,
    quat_to_rotvec,
    quat_to_survey,
    rotvec_to_quat,
    sigma_points,
    slot_layout,
    survey_to_quat,
    to_body,
    to_nav,
    turn_angle,
    unmanaged,
    ut_cov,
    ut_mean,
    wrap_pi,
)
from rssbench.filter.kernels.rows import (
    O_ACC,
    O_AZI,
    O_INC,
    O_Q,
    O_QUAL,
    O_SAZI,
    O_SINC,
    O_SIZE,
    O_STF,
    O_T,
    O_TF,
    estimate_to_row,
    row_to_estimate,
    rows_to_stream,
    stream_arrays,
    uncompiled_options,
)
from rssbench.filter.rss_ukf import (
    ACCEL_BIAS_MATCH_WINDOWS,
    ACCEL_BIAS_PRIOR_WINDOWS,
    ACCEL_BIAS_TILT_SIGMA,
    ALIGN_WAIT_S,
    BUDGET_PERSIST_S,
    DIP_CHECK_AFTER_S,
    FIELD_STATE_HOLD_S,
    FIELD_STATE_SPIN_RPS,
    GATE_CHI2,
    MAG_BIAS_TURN_RAD,
    MIN_ACCEL_MPS2,
    MIN_FIELD_NT,
    RESTART_GAP_S,
    STATE_DIM,
    WALK_CLIP,
    WALK_LONG,
    WALK_MIN_N,
    WALK_SHORT,
    WALK_SIGMAS,
    WALK_STEP_S,
    WHITE_CLIP,
    RssUKF,
    check_warm_start,
)
from rssbench.sim.stream import GAP_FACTOR, Quality, SensorFrame, SensorStream

MISSING, NEAR_VERTICAL, AZI_ILL, NO_MAG = 1, 2, 4, 8
SATURATED, GATED, SETTLING, MAG_DISTURBED, GAP = 16, 32, 64, 128, 256
assert (MISSING, NEAR_VERTICAL, AZI_ILL, NO_MAG, SATURATED, GATED, SETTLING, MAG_DISTURBED, GAP) == tuple(
    int(f)
    for f in (
        Quality.MISSING, Quality.NEAR_VERTICAL, Quality.AZIMUTH_ILL_CONDITIONED, Quality.NO_MAGNETOMETER,
        Quality.SATURATED, Quality.GATED, Quality.SETTLING, Quality.MAG_DISTURBED, Quality.GAP,
    )
)  # fmt: skip

N, NPTS = STATE_DIM, 2 * STATE_DIM + 1

# -- configuration vector -------------------------------------------------------------------------
_C, C_SIZE = slot_layout(
    [
        ("g", 1), ("gap_dt", 1), ("radius", 1), ("delay", 1), ("mag_delay", 1), ("lim_a", 3), ("lim_m", 3),
        ("lim_w", 3), ("wie", 3), ("wm", NPTS), ("wc", NPTS), ("c", 1), ("use_gyro", 1), ("use_mag", 1),
        ("use_vib", 1), ("use_gate", 1), ("align_s", 1), ("field_tol", 1), ("dip_tol", 1),
        ("gyro_noise", 1), ("bias_walk", 1), ("vib_std", 1), ("vib_tau", 1), ("accel_var", 1),
        ("mag_var", 1), ("p0_att", 1), ("p0_bias", 1), ("field_on", 1), ("field", 3), ("noise_on", 1),
        ("decl", 1), ("vthr", 1), ("ewthr", 1), ("chi3", 1), ("chi6", 1), ("learn_s", 1), ("dip_after", 1),
        ("heading", 1), ("chi4", 1), ("galign", 1), ("rate_f", 1), ("est_g", 1), ("g_nmax", 1),
        ("abias", 1), ("p0x", 1), ("abwalk", 1), ("vel", 1), ("a_white", 1), ("r_vel", 1), ("r_rest", 1),
        ("rest_rate", 1), ("rest_acc", 1), ("rest_min", 1), ("rest_alpha", 1), ("white_tau", 1),
        ("ba_on", 1), ("ba_win", 1), ("ba_p0", 1), ("ba_r0", 1), ("ba_det", 1), ("ba_int", 1),
        ("la_on", 1), ("la_p0", 1), ("dt", 1), ("mb_on", 1), ("mb_p0", 5), ("mb_r0", 1), ("mb_white", 1),
        ("bstate", 1), ("p0_bw", 1), ("bw_walk", 1), ("lead", 1), ("gwhite_tau", 1),
        ("earth_on", 1), ("p0_earth", 1), ("dist_k", 1), ("field_var", 1), ("midpoint", 1), ("dip_budget", 1),
        ("wk_on", 1), ("wk_sub", 1), ("wk_k", 1), ("wk_span", 1), ("wk_step", 1), ("wk_mem", 1),
        ("np", NP_SIZE),
    ]
)  # fmt: skip
C_G, C_GAPDT, C_RADIUS, C_DELAY, C_MDELAY, C_LIMA, C_LIMM, C_LIMW = (
    _C[k] for k in ("g", "gap_dt", "radius", "delay", "mag_delay", "lim_a", "lim_m", "lim_w")
)
C_LEAD = _C["lead"]
C_GWTAU = _C["gwhite_tau"]
C_WIE, C_WM, C_WC, C_C = (_C[k] for k in ("wie", "wm", "wc", "c"))
C_USE_GYRO, C_USE_MAG, C_USE_VIB, C_USE_GATE, C_ALIGN, C_FTOL, C_DTOL = (
    _C[k] for k in ("use_gyro", "use_mag", "use_vib", "use_gate", "align_s", "field_tol", "dip_tol")
)
C_GN, C_BW, C_VSTD, C_VTAU = (_C[k] for k in ("gyro_noise", "bias_walk", "vib_std", "vib_tau"))
C_AVAR, C_MVAR, C_P0A, C_P0B = (_C[k] for k in ("accel_var", "mag_var", "p0_att", "p0_bias"))
C_FIELD_ON, C_FIELD, C_NOISE_ON, C_DECL, C_VTHR, C_EWTHR, C_CHI3, C_CHI6, C_NP = (
    _C[k] for k in ("field_on", "field", "noise_on", "decl", "vthr", "ewthr", "chi3", "chi6", "np")
)
C_LEARN_S, C_DIP_AFTER, C_HEADING, C_CHI4 = (_C[k] for k in ("learn_s", "dip_after", "heading", "chi4"))
C_GALIGN, C_RATEF, C_ESTG, C_GNMAX = (_C[k] for k in ("galign", "rate_f", "est_g", "g_nmax"))
C_ABIAS, C_P0X, C_ABWALK = (_C[k] for k in ("abias", "p0x", "abwalk"))
C_VEL, C_AWHITE, C_RVEL, C_RREST = (_C[k] for k in ("vel", "a_white", "r_vel", "r_rest"))
C_RRATE, C_RACC, C_RMIN, C_RALPHA = (_C[k] for k in ("rest_rate", "rest_acc", "rest_min", "rest_alpha"))
C_WTAU = _C["white_tau"]
C_BAON, C_BAWIN, C_BAP0, C_BAR0, C_BADET = (_C[k] for k in ("ba_on", "ba_win", "ba_p0", "ba_r0", "ba_det"))
C_BAINT = _C["ba_int"]
C_LAON, C_LAP0 = _C["la_on"], _C["la_p0"]
C_DT, C_MBON, C_MBP0, C_MBR0, C_MBWHITE = (_C[k] for k in ("dt", "mb_on", "mb_p0", "mb_r0", "mb_white"))
C_BSTATE, C_P0BW, C_BWWALK = _C["bstate"], _C["p0_bw"], _C["bw_walk"]
C_EARTH, C_P0E = _C["earth_on"], _C["p0_earth"]
C_DISTK, C_FVAR, C_MIDPOINT = _C["dist_k"], _C["field_var"], _C["midpoint"]
C_DIPB = _C["dip_budget"]
C_WKON, C_WKSUB, C_WKK, C_WKSPAN, C_WKSTEP, C_WKMEM = (
    _C[k] for k in ("wk_on", "wk_sub", "wk_k", "wk_span", "wk_step", "wk_mem")
)

# -- state vector ---------------------------------------------------------------------------------
_S, S_SIZE = slot_layout(
    [
        ("q", 4), ("x", N), ("P", N * N), ("sf", NPTS * N), ("t_prev", 1), ("tp_set", 1), ("w", 3),
        ("wdot", 3), ("mtf", 1), ("mtf_set", 1), ("mtf_t", 1), ("init", 1), ("mag_now", 1), ("bn", 3),
        ("bn_set", 1),
        ("last", O_SIZE), ("last_set", 1), ("al_t0", 1), ("al_t0_set", 1), ("al_sum", 5), ("al_n", 1),
        ("pk", 3), ("noise", NS_SIZE), ("learnt", 1), ("fsum", 2), ("fn", 1), ("t_init", 1), ("t0", 1),
        ("t0_set", 1), ("rate_known", 1), ("g", 1), ("qint", 4), ("al_tprev", 1), ("gsum", 6), ("gnm", 1),
        ("gyro_now", 1), ("al_mode", 1), ("gacc", 3), ("gcnt", 1), ("ain", 3), ("ain_ok", 1),
        ("alp", 3), ("alp_set", 1), ("rest_t", 1), ("rest_set", 1),
        ("ahist", 6), ("ahist_n", 1), ("white_ms", 1), ("white_n", 1),
        ("ghist", 6), ("ghist_n", 1), ("gwhite_ms", 3), ("gwhite_n", 1),
        ("ba", 3), ("ba_used", 3), ("Pba", 9), ("ba_sum", 4), ("ba_n", 1), ("ba_t0", 1), ("ba_t0_set", 1),
        ("ba_r", 1), ("ba_w", 1), ("ba_dcm", 9), ("ba_mdcm", 9), ("ba_mdcm_set", 1), ("ba_vel", 4),
        ("ba_d", 1), ("ba_pbc", 3), ("ba_pcc", 1), ("ba_tprev", 1), ("ba_tprev_set", 1),
        ("ba_broken", 1),
        ("la_r", 3), ("la_used", 3), ("la_P", 9), ("la_sum", 12), ("la_n", 1), ("la_t0", 1), ("la_t0_set", 1),
        ("la_rr", 3), ("la_w", 1), ("cal_on", 1),
        ("mb_x", 5), ("mb_used", 3), ("mb_P", 25), ("mb_ref", 3), ("mb_ref_set", 1), ("mb_sum", 19),
        ("mb_n", 1), ("mb_t0", 1), ("mb_t0_set", 1), ("mb_rr", 3), ("mb_w", 1),
        ("spin_sum", 1), ("spin_t0", 1), ("spin_t0_set", 1), ("spinning", 1), ("spin_last", 1),
        ("consider", 1), ("e_free", 1), ("e_h", 2), ("e_h_set", 1),
        ("heading", 1), ("hd_sum", 2), ("hd_t0", 1), ("hd_t0_set", 1), ("t_f0", 1), ("t_f0_set", 1),
        ("w_step", 3), ("dist_since", 1), ("dist_set", 1), ("budget_off", 1),
        ("gyro_t", 1), ("gyro_t_set", 1), ("gyro_w", 3),
        ("wk_u", 3), ("wk_us", 3), ("wk_ring", 3 * (WALK_LONG + 1)), ("wk_len", 1), ("wk_k", 1),
        ("wk_ms", 1), ("wk_n", 1), ("wk_var", 1),
        # scratch of one step
        ("sig", NPTS * N), ("L", N * N), ("sh", NPTS * 6), ("zp", 6), ("S", 36), ("pxz", N * 6),
        ("K", N * 6), ("KS", N * 6), ("Ls", 36), ("r", NPTS * N), ("qn", NPTS * 4), ("y", 6), ("z", 6),
        ("rd", 6), ("sig3", 21), ("L3", 9), ("ang", 21), ("u", 6), ("Pr", 9), ("J", 9), ("wu_h", 5),
        ("wu_g", 5),
    ]
)  # fmt: skip
S_Q, S_X, S_P, S_SF, S_TPREV, S_TPSET, S_W, S_WDOT, S_MTF, S_MTFSET, S_INIT, S_MAGNOW = (
    _S[k] for k in ("q", "x", "P", "sf", "t_prev", "tp_set", "w", "wdot", "mtf", "mtf_set", "init", "mag_now")
)  # fmt: skip
S_MTFT = _S["mtf_t"]
S_GYROT, S_GYROTSET, S_GYROW = _S["gyro_t"], _S["gyro_t_set"], _S["gyro_w"]
S_WKU, S_WKUS, S_WKRING, S_WKLEN, S_WKK, S_WKMS, S_WKN, S_WKVAR = (
    _S[k] for k in ("wk_u", "wk_us", "wk_ring", "wk_len", "wk_k", "wk_ms", "wk_n", "wk_var")
)
S_BN, S_BNSET, S_LAST, S_LASTSET, S_ALT0, S_ALT0SET, S_ALSUM, S_ALN, S_PK, S_NOISE = (
    _S[k] for k in ("bn", "bn_set", "last", "last_set", "al_t0", "al_t0_set", "al_sum", "al_n", "pk", "noise")
)  # fmt: skip
S_LEARNT, S_FSUM, S_FN, S_TINIT, S_T0, S_T0SET, S_RATEK = (
    _S[k] for k in ("learnt", "fsum", "fn", "t_init", "t0", "t0_set", "rate_known")
)
S_G, S_QINT, S_ALTPREV, S_GSUM, S_GNM, S_GYRONOW, S_ALMODE, S_GACC, S_GCNT = (
    _S[k] for k in ("g", "qint", "al_tprev", "gsum", "gnm", "gyro_now", "al_mode", "gacc", "gcnt")
)
S_AIN, S_AINOK, S_ALP, S_ALPSET, S_RESTT, S_RESTSET = (
    _S[k] for k in ("ain", "ain_ok", "alp", "alp_set", "rest_t", "rest_set")
)
S_AHIST, S_AHISTN, S_WMS, S_WN = (_S[k] for k in ("ahist", "ahist_n", "white_ms", "white_n"))
S_GHIST, S_GHISTN, S_GWMS, S_GWN = (_S[k] for k in ("ghist", "ghist_n", "gwhite_ms", "gwhite_n"))
S_BA, S_BAU, S_PBA, S_BASUM, S_BAN, S_BAT0, S_BAT0SET, S_BAR, S_BAW = (
    _S[k] for k in ("ba", "ba_used", "Pba", "ba_sum", "ba_n", "ba_t0", "ba_t0_set", "ba_r", "ba_w")
)
S_BADCM, S_BAMDCM, S_BAMSET, S_BAVEL = (_S[k] for k in ("ba_dcm", "ba_mdcm", "ba_mdcm_set", "ba_vel"))
S_BAD, S_BAPBC, S_BAPCC, S_BATPREV, S_BATPSET, S_BABROKEN = (
    _S[k] for k in ("ba_d", "ba_pbc", "ba_pcc", "ba_tprev", "ba_tprev_set", "ba_broken")
)
S_CALON = _S["cal_on"]
S_LAR, S_LAU, S_LAP, S_LASUM, S_LAN, S_LAT0, S_LAT0SET, S_LARR, S_LAW = (
    _S[k] for k in ("la_r", "la_used", "la_P", "la_sum", "la_n", "la_t0", "la_t0_set", "la_rr", "la_w")
)
S_MBX, S_MBU, S_MBP, S_MBREF, S_MBREFSET, S_MBSUM, S_MBN, S_MBT0, S_MBT0SET, S_MBRR, S_MBW = (
    _S[k]
    for k in ("mb_x", "mb_used", "mb_P", "mb_ref", "mb_ref_set", "mb_sum", "mb_n", "mb_t0", "mb_t0_set",
              "mb_rr", "mb_w")
)  # fmt: skip
S_PR, S_J, S_WUH, S_WUG = _S["Pr"], _S["J"], _S["wu_h"], _S["wu_g"]
S_SPIN, S_SPINT0, S_SPINT0SET, S_SPINNING, S_SPINLAST, S_CONSIDER = (
    _S[k] for k in ("spin_sum", "spin_t0", "spin_t0_set", "spinning", "spin_last", "consider")
)
S_EFREE, S_EH, S_EHSET = (_S[k] for k in ("e_free", "e_h", "e_h_set"))
S_HEADING, S_HDSUM, S_HDT0, S_HDT0SET, S_TF0, S_TF0SET = (
    _S[k] for k in ("heading", "hd_sum", "hd_t0", "hd_t0_set", "t_f0", "t_f0_set")
)
S_WSTEP = _S["w_step"]
S_DSINCE, S_DSET, S_BOFF = _S["dist_since"], _S["dist_set"], _S["budget_off"]
S_SIG, S_L, S_SH, S_ZP, S_SS, S_PXZ, S_K, S_KS, S_LS, S_R, S_QN, S_Y, S_Z, S_RD, S_SIG3, S_L3, S_ANG, S_U = (
    _S[k]
    for k in ("sig", "L", "sh", "zp", "S", "pxz", "K", "KS", "Ls", "r", "qn", "y", "z", "rd", "sig3", "L3",
              "ang", "u")
)  # fmt: skip


#: the state vector's matrices as views, made once per :func:`rss_run` call (a ``reshape`` per
#: use cost a C call each, about 30 a step)
Views = namedtuple("Views", "P sig3 L3 ang x sf sig L r9 qn sh S r6 Ls pxz K KS Pr")


@jit
def views(st: np.ndarray) -> Views:
    """The :class:`Views` of the state vector ``st``."""
    return Views(
        st[S_P : S_P + N * N].reshape((N, N)), st[S_SIG3 : S_SIG3 + 21].reshape((7, 3)),
        st[S_L3 : S_L3 + 9].reshape((3, 3)), st[S_ANG : S_ANG + 21].reshape((7, 3)), st[S_X : S_X + N],
        st[S_SF : S_SF + NPTS * N].reshape((NPTS, N)), st[S_SIG : S_SIG + NPTS * N].reshape((NPTS, N)),
        st[S_L : S_L + N * N].reshape((N, N)), st[S_R : S_R + NPTS * N].reshape((NPTS, N)),
        st[S_QN : S_QN + NPTS * 4].reshape((NPTS, 4)), st[S_SH : S_SH + NPTS * 6].reshape((NPTS, 6)),
        st[S_SS : S_SS + 36].reshape((6, 6)), st[S_R : S_R + NPTS * 6].reshape((NPTS, 6)),
        st[S_LS : S_LS + 36].reshape((6, 6)), st[S_PXZ : S_PXZ + N * 6].reshape((N, 6)),
        st[S_K : S_K + N * 6].reshape((N, 6)), st[S_KS : S_KS + N * 6].reshape((N, 6)),
        st[S_PR : S_PR + 9].reshape((3, 3)),
    )  # fmt: skip


@jit
def rss_reset(par: np.ndarray, st: np.ndarray) -> None:
    """:meth:`RssUKF.reset`."""
    for i in range(S_SIZE):
        st[i] = 0.0
    st[S_Q] = 1.0
    st[S_QINT] = 1.0
    st[S_G] = par[C_G]
    for i in range(3):
        st[S_P + (N + 1) * i] = par[C_P0A] ** 2
        st[S_P + (N + 1) * (i + 3)] = par[C_P0B] ** 2
        st[S_P + (N + 1) * (i + 6)] = par[C_P0X] ** 2
        st[S_PBA + 4 * i] = par[C_BAP0] ** 2
        st[S_LAP + 4 * i] = par[C_LAP0] ** 2
        st[S_LARR + i] = par[C_BAR0]
    st[S_BAR] = par[C_BAR0]
    st[S_P + (N + 1) * 9] = par[C_P0BW]  # the field's error along w (RssUKF._hx)
    for i in range(5):
        st[S_MBP + 6 * i] = par[C_MBP0 + i] ** 2
    for i in range(3):
        st[S_MBRR + i] = par[C_MBR0]
    if par[C_FIELD_ON] != 0.0:
        for i in range(3):
            st[S_BN + i] = par[C_FIELD + i]
        st[S_BNSET] = 1.0
        st[S_LEARNT] = 1.0  # a field model was given: nothing to learn


# -- small helpers --------------------------------------------------------------------------------
@jit
def _usable(v0, v1, v2, par, k):
    """Finite and inside the sensor's full scale on every axis: ``par[k : k + 3]``, the x, y and z
    axes' limits (:meth:`RssUKF._usable`)."""
    if not (math.isfinite(v0) and math.isfinite(v1) and math.isfinite(v2)):
        return False
    return abs(v0) < par[k] and abs(v1) < par[k + 1] and abs(v2) < par[k + 2]


@jit
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@jit_inline
def _same(a, b):
    """Whether ``a`` and ``b`` are the same float to the bit (zeros of either sign told apart,
    NaN never the same): a pure function of them gives the same result."""
    return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))


@jit_inline
def _same3(a, i, j):
    """Whether row ``i`` of ``a`` has row 0's values in columns ``j .. j + 2``, to the bit."""
    return _same(a[i, j], a[0, j]) and _same(a[i, j + 1], a[0, j + 1]) and _same(a[i, j + 2], a[0, j + 2])


@jit_inline
def _same4(a, i, j):
    """:func:`_same3` over four columns."""
    return _same3(a, i, j) and _same(a[i, j + 3], a[0, j + 3])


@jit_inline
def _rotvec_cached(r0, r1, r2, ss_p, c_p, k_p):
    """:func:`rotvec_to_quat` of ``r``, its cosine and factor ``k`` taken from the last call's
    ``(ss_p, c_p, k_p)`` where ``|r|^2`` is that call's ``ss_p`` (the same bits: the same
    angle); returns the quaternion and this call's ``(|r|^2, cos, k)``."""
    ss = r0 * r0 + r1 * r1 + r2 * r2
    if ss == ss_p:
        return c_p, k_p * r0, k_p * r1, k_p * r2, ss, c_p, k_p
    angle = math.sqrt(ss)
    half = 0.5 * angle
    if angle > 1e-8:
        k = math.sin(half) / angle
    else:
        k = 0.5 - angle**2 / 48.0
    c = math.cos(half)
    return c, k * r0, k * r1, k * r2, ss, c, k


@jit
def _lever_arm(par, st):
    """``w x (w x r) + wdot x r`` for the sensor at ``r = [radius, 0, 0]``, or at the estimate's
    part the data determined where the lever arm is estimated."""
    w0, w1, w2 = st[S_W], st[S_W + 1], st[S_W + 2]
    d0, d1, d2 = st[S_WDOT], st[S_WDOT + 1], st[S_WDOT + 2]
    if par[C_LAON] != 0.0:
        r0, r1, r2 = st[S_LAU], st[S_LAU + 1], st[S_LAU + 2]
    else:
        r0, r1, r2 = par[C_RADIUS], 0.0, 0.0
    c0, c1, c2 = _cross(w0, w1, w2, r0, r1, r2)
    e0, e1, e2 = _cross(w0, w1, w2, c0, c1, c2)
    f0, f1, f2 = _cross(d0, d1, d2, r0, r1, r2)
    return e0 + f0, e1 + f1, e2 + f2


@jit
def _delayed(st, delay):
    """``exp(-w delay)`` as a quaternion."""
    return rotvec_to_quat(-st[S_W] * delay, -st[S_W + 1] * delay, -st[S_W + 2] * delay)


@jit
def _second_difference(st, at, n_at, x0, x1, x2):
    """The second difference ``x - 2 x_(k-1) + x_(k-2)`` of a reading against the last two kept
    at ``st[at : at + 6]`` (the one before last, then the last; their count at ``st[n_at]``),
    which then keep this one: ``(True, d0, d1, d2)``, or ``(False, 0, 0, 0)`` until two were kept."""
    h = st[at : at + 6]
    if st[n_at] == 2.0:
        d0 = x0 - 2.0 * h[3] + h[0]
        d1 = x1 - 2.0 * h[4] + h[1]
        d2 = x2 - 2.0 * h[5] + h[2]
        h[0], h[1], h[2] = h[3], h[4], h[5]
        h[3], h[4], h[5] = x0, x1, x2
        return True, d0, d1, d2
    j = int(st[n_at]) * 3
    h[j], h[j + 1], h[j + 2] = x0, x1, x2
    st[n_at] += 1.0
    return False, 0.0, 0.0, 0.0


@jit
def _white_noise(par, st, a0, a1, a2):
    """:meth:`RssUKF._white_noise`: the running mean square of the readings' second
    differences over 18 (6 per axis, 3 axes)."""
    full, d0, d1, d2 = _second_difference(st, S_AHIST, S_AHISTN, a0, a1, a2)
    if not full:
        return
    st[S_WN] += 1.0
    k = max(1.0 / st[S_WN], par[C_WTAU])
    e = (d0 * d0 + d1 * d1 + d2 * d2) / 18.0
    if st[S_WN] > 1.0 and st[S_WMS] > 0.0:  # robust, as in the oracle
        e = min(e, WHITE_CLIP * st[S_WMS])
    st[S_WMS] += k * (e - st[S_WMS])


@jit
def _walk(par, st, dt):
    """:meth:`RssUKF._walk`: the velocity input, turned as the velocity's is (at the attitude the
    delayed accelerometer saw), integrated; every
    ``WALK_STEP_S`` its increments over the short and the long span, their mean squares' difference
    over the span between, a running mean. The ring keeps the integral's means over the last
    ``WALK_LONG + 1`` steps, the oldest first (shifted as the oracle's list); a gap empties it,
    and so does a tilt too uncertain for its leak not to pass for a walk (``_tilt_leak``)."""
    if dt > par[C_GAPDT]:
        st[S_WKLEN] = 0.0
        st[S_WKK] = 0.0
        for i in range(3):
            st[S_WKUS + i] = 0.0
        return
    i0, i1, i2, i3 = _delayed(st, par[C_DELAY])
    q0, q1, q2, q3 = qmul(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], i0, i1, i2, i3)
    u0, u1, u2 = to_nav(q0, q1, q2, q3, st[S_AIN], st[S_AIN + 1], st[S_AIN + 2])
    st[S_WKU] += (0.0 - u0) * dt
    st[S_WKU + 1] += (0.0 - u1) * dt
    st[S_WKU + 2] += (st[S_G] - u2) * dt
    for i in range(3):
        st[S_WKUS + i] += st[S_WKU + i]
    st[S_WKK] += 1.0
    if st[S_WKK] < par[C_WKSUB]:
        return
    st[S_WKK] = 0.0
    n = int(st[S_WKLEN])
    if _tilt_leak(par, st) > st[S_WMS] * par[C_DT]:
        n = 0  # the tilt too uncertain: the ring emptied, as in the oracle
    if n == WALK_LONG + 1:
        for j in range(3 * WALK_LONG):
            st[S_WKRING + j] = st[S_WKRING + j + 3]
        n -= 1
    for i in range(3):
        st[S_WKRING + 3 * n + i] = st[S_WKUS + i] / par[C_WKSUB]
        st[S_WKUS + i] = 0.0
    n += 1
    st[S_WKLEN] = float(n)
    if n < WALK_LONG + 1:
        return
    last, first, short = S_WKRING + 3 * WALK_LONG, S_WKRING, S_WKRING + 3 * (WALK_LONG - WALK_SHORT)
    ll = ss = 0.0
    for i in range(3):
        dl = st[last + i] - st[first + i]
        ds = st[last + i] - st[short + i]
        ll += dl * dl
        ss += ds * ds
    e = (ll - ss) / (3.0 * par[C_WKSPAN])
    scale = max(st[S_WKMS], st[S_WMS] * par[C_DT])
    if st[S_WKN] > 0.0 and scale > 0.0:
        e = min(e, WALK_CLIP * scale)
    st[S_WKN] += 1.0
    k = max(1.0 / st[S_WKN], par[C_WKK])
    dev = e - st[S_WKMS]
    st[S_WKMS] += k * dev
    st[S_WKVAR] += k * (dev * dev * (1.0 - k) - st[S_WKVAR])


@jit
def _tilt_leak(par, st):
    """:meth:`RssUKF._tilt_leak`: a term's leak from a tilt error of the filter's tilt variance
    (the attitude error's variance across gravity)."""
    g0, g1, g2 = to_body(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], 0.0, 0.0, 1.0)
    gv = (g0, g1, g2)
    tilt = 0.0
    for i in range(3):
        tilt += st[S_P + (N + 1) * i]
        for j in range(3):
            tilt -= gv[i] * st[S_P + N * i + j] * gv[j]
    return st[S_G] * st[S_G] * tilt * par[C_WKSTEP] * (WALK_LONG + WALK_SHORT) / 3.0


@jit
def _walk_upper(par, st):
    """:meth:`RssUKF._walk_upper`: the walk's mean plus ``WALK_SIGMAS`` standard errors."""
    memory = min(st[S_WKN] * par[C_WKSTEP], par[C_WKMEM])
    spans = max(1.0, memory / (WALK_LONG * par[C_WKSTEP]))
    return st[S_WKMS] + WALK_SIGMAS * math.sqrt(st[S_WKVAR] / spans)


@jit
def _velocity_walk(par, st, dt):
    """:meth:`RssUKF._velocity_walk`: what the reading adds to the velocity's variance per axis
    over ``dt`` (the white noise integrated, at most the measured walk, at least the prior)."""
    qv = max(par[C_AWHITE] ** 2 * par[C_RATEF], st[S_WMS]) * dt * dt
    if par[C_WKON] != 0.0 and st[S_WKN] >= WALK_MIN_N:  # at most the walk (_walk)
        floor = par[C_AWHITE] ** 2 * par[C_RATEF] * dt * dt
        qv = max(floor, min(qv, _walk_upper(par, st) * dt))
    return qv


@jit
def _gyro_white(par, st, w0, w1, w2):
    """:meth:`RssUKF._gyro_white`: the running mean square of the gyro readings' second
    differences over 6, per axis, each term at most ``WHITE_CLIP`` times its axis' mean."""
    full, d0, d1, d2 = _second_difference(st, S_GHIST, S_GHISTN, w0, w1, w2)
    if not full:
        return
    st[S_GWN] += 1.0
    k = max(1.0 / st[S_GWN], par[C_GWTAU])
    d = (d0, d1, d2)
    for i in range(3):
        e = d[i] * d[i] / 6.0
        if st[S_GWN] > 1.0 and st[S_GWMS + i] > 0.0:  # robust, as in the oracle
            e = min(e, WHITE_CLIP * st[S_GWMS + i])
        st[S_GWMS + i] += k * (e - st[S_GWMS + i])


@jit
def _at_rest(par, st, v, t, a0, a1, a2):
    """:meth:`RssUKF._at_rest`: the rate less the estimated bias and the accelerometer's
    deviation from its low-pass under their thresholds for ``rest_min_s``."""
    alp = st[S_ALP : S_ALP + 3]
    if st[S_ALPSET] == 0.0:
        alp[0], alp[1], alp[2] = a0, a1, a2
        st[S_ALPSET] = 1.0
    k = par[C_RALPHA]
    alp[0] += k * (a0 - alp[0])
    alp[1] += k * (a1 - alp[1])
    alp[2] += k * (a2 - alp[2])
    x = v.x
    r0, r1, r2 = st[S_W] - x[3], st[S_W + 1] - x[4], st[S_W + 2] - x[5]
    e0, e1, e2 = a0 - alp[0], a1 - alp[1], a2 - alp[2]
    still = (
        st[S_GYRONOW] != 0.0
        and math.sqrt(r0 * r0 + r1 * r1 + r2 * r2) < par[C_RRATE]
        and math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) < par[C_RACC]
    )
    if not still:
        st[S_RESTSET] = 0.0
        return False
    if st[S_RESTSET] == 0.0:
        st[S_RESTT], st[S_RESTSET] = t, 1.0
    return t - st[S_RESTT] >= par[C_RMIN]


# -- output ---------------------------------------------------------------------------------------
@jit
def _held(st, t, quality, out):
    """The last estimate at time ``t`` or, before any, the finite "know nothing" estimate."""
    if st[S_LASTSET] != 0.0:
        for k in range(O_SIZE):
            out[k] = st[S_LAST + k]
        out[O_T] = t
        out[O_QUAL] = float(quality | (int(st[S_LAST + O_QUAL]) & ~MISSING))
        return
    for k in range(O_SIZE):
        out[k] = 0.0
    out[O_T] = t
    out[O_Q] = 1.0
    out[O_SINC] = out[O_SAZI] = out[O_STF] = np.pi
    out[O_QUAL] = float(quality | SETTLING)


@jit
def _spread(ang, col):
    """``sqrt(max(sum_i Wc_i wrap(a_i - a_0)^2, 0))`` with the 3-D points' ``Wc = [2, 1/6 ...]``."""
    wc0, wci = 2.0, 0.5 / 3.0
    acc = 0.0
    a0 = ang[0, col]
    for i in range(7):
        r = wrap_pi(ang[i, col] - a0)
        acc += (wc0 if i == 0 else wci) * (r * r)
    if acc < 0.0:
        acc = 0.0
    return math.sqrt(acc)


@jit
def _attitude_cov(st, v):
    """:meth:`RssUKF._attitude_cov` into ``v.Pr``: the UKF's attitude covariance plus ``J P_b J^T``,
    ``J = C_bn [e_z x] <C_nb> / g`` (the accelerometer bias estimate's uncertainty as tilt)."""
    P, pr = v.P, v.Pr
    for i in range(3):
        for j in range(3):
            pr[i, j] = P[i, j]
    if st[S_BAMSET] == 0.0:
        return
    q0, q1, q2, q3 = st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3]
    m = st[S_BAMDCM : S_BAMDCM + 9]
    jm = st[S_J : S_J + 9]
    g = st[S_G]
    for k in range(3):  # column k of J: C_bn (e_z x <C_nb> e_k) / g
        a0, a1 = -m[3 + k] / g, m[k] / g
        jm[k], jm[3 + k], jm[6 + k] = to_body(q0, q1, q2, q3, a0, a1, 0.0)
    pb = st[S_PBA : S_PBA + 9]
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for a in range(3):
                for b in range(3):
                    acc += jm[3 * i + a] * pb[3 * a + b] * jm[3 * j + b]
            pr[i, j] += acc


@jit
def _lead(par, st):
    """:meth:`RssUKF._lead`: ``exp(w gyro_delay)`` as a quaternion."""
    lead = par[C_LEAD]
    return rotvec_to_quat(st[S_W] * lead, st[S_W + 1] * lead, st[S_W + 2] * lead)


@jit
def _estimate(par, st, v, t, quality, out):
    q0, q1, q2, q3 = st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3]
    led = par[C_LEAD] != 0.0  # carried forward to the time stamp by the gyro's delay
    l0, l1, l2, l3 = _lead(par, st)
    o0, o1, o2, o3 = q0, q1, q2, q3
    if led:
        a, b, c, d = qmul(q0, q1, q2, q3, l0, l1, l2, l3)
        o0, o1, o2, o3 = qnormalize(a, b, c, d)
    azi, inc, gtf = quat_to_survey(o0, o1, o2, o3)
    sig3, L3, ang = v.sig3, v.L3, v.ang
    _attitude_cov(st, v)
    zero = st[S_U : S_U + 3]
    zero[0] = zero[1] = zero[2] = 0.0
    sigma_points(zero, v.Pr, 3.0, L3, sig3)
    ss_p, c_p, k_p = -1.0, 0.0, 0.0
    for j in range(7):  # 0, 1, 4, 2, 5, 3, 6: -L_k after +L_k (the same length, cached)
        i = (j + 1) // 2 + (3 if j > 0 and j % 2 == 0 else 0)
        d0, d1, d2, d3, ss_p, c_p, k_p = _rotvec_cached(sig3[i, 0], sig3[i, 1], sig3[i, 2], ss_p, c_p, k_p)
        a, b, c, d = qmul(q0, q1, q2, q3, d0, d1, d2, d3)
        if led:
            a, b, c, d = qmul(a, b, c, d, l0, l1, l2, l3)
        ang[i, 0], ang[i, 1], ang[i, 2] = quat_to_survey(a, b, c, d)
    flags = 0
    if inc < par[C_VTHR]:
        flags |= NEAR_VERTICAL | AZI_ILL
        tf = turn_angle(azi + gtf)
    else:
        tf = gtf
    if abs(math.sin(inc) * math.sin(azi - par[C_DECL])) >= par[C_EWTHR]:
        flags |= AZI_ILL
    if st[S_BNSET] == 0.0 or st[S_HEADING] == 0.0:
        flags |= NO_MAG  # no reference field, or no magnetometer sample used yet
    g0, g1, g2 = to_body(o0, o1, o2, o3, 0.0, 0.0, st[S_G])
    out[O_T] = t
    out[O_Q], out[O_Q + 1], out[O_Q + 2], out[O_Q + 3] = o0, o1, o2, o3
    out[O_INC], out[O_AZI], out[O_TF] = inc, azi, tf
    out[O_SINC], out[O_SAZI], out[O_STF] = _spread(ang, 1), _spread(ang, 0), _spread(ang, 2)
    if (quality | flags) & NO_MAG:
        out[O_SAZI] = np.pi  # no magnetometer: the azimuth is unknown (the oracle's rule)
    out[O_ACC], out[O_ACC + 1], out[O_ACC + 2] = g0, g1, g2
    out[O_QUAL] = float(quality | flags)


# -- initialisation -------------------------------------------------------------------------------
@jit
def _learn_field(par, st, g0, g1, g2, b0, b1, b2):
    """:meth:`RssUKF._learn_field`: running means of ``|B|`` and ``G . B / g`` give the
    reference field's total and dip (attitude-free); its horizontal part points to the north of
    the azimuth (turned by the declination where one is known)."""
    st[S_FSUM] += math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    st[S_FSUM + 1] += (g0 * b0 + g1 * b1 + g2 * b2) / st[S_G]
    st[S_FN] += 1.0
    total, vertical = st[S_FSUM] / st[S_FN], st[S_FSUM + 1] / st[S_FN]
    dip = math.asin(clip1(vertical / total))
    dec = par[C_DECL]
    st[S_BN] = total * (math.cos(dip) * math.cos(dec))
    st[S_BN + 1] = total * (math.cos(dip) * math.sin(dec))
    st[S_BN + 2] = total * math.sin(dip)
    st[S_BNSET] = 1.0


@jit
def _initialise(par, st, g0, g1, g2, mag_ok, b0, b1, b2, azi, inc, tf, heading):
    """:meth:`RssUKF._initialise`."""
    q0, q1, q2, q3 = survey_to_quat(azi, inc, tf)
    st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3] = q0, q1, q2, q3
    if st[S_BNSET] == 0.0 and mag_ok:
        _learn_field(par, st, g0, g1, g2, b0, b1, b2)
    if not heading and par[C_EARTH] != 0.0 and st[S_GYRONOW] != 0.0:
        _state_as(par, st, True)
    st[S_HEADING] = 1.0 if heading else 0.0
    st[S_INIT] = 1.0


@jit
def _state_as(par, st, earth):
    """:meth:`RssUKF._state_as`: the tenth state as the horizontal earth rate across the azimuth
    (``earth``) or the field's error, zero, its prior, uncorrelated."""
    st[S_EFREE] = 1.0 if earth else 0.0
    st[S_EHSET] = 0.0
    st[S_X + N - 1] = 0.0
    for i in range(N):
        st[S_P + N * (N - 1) + i] = 0.0
        st[S_P + N * i + N - 1] = 0.0
    st[S_P + N * N - 1] = par[C_P0E] if earth else par[C_P0BW]


@jit
def _earth_direction(st):
    """:meth:`RssUKF._earth_direction`: the horizontal unit direction across the tool's azimuth
    at the first step without a heading (``S_EH``, its north and east), fixed from then on."""
    if st[S_EHSET] == 0.0:
        t0, t1, _ = to_nav(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], 0.0, 0.0, 1.0)  # the tool axis
        s_inc = math.hypot(t0, t1)
        if s_inc > 0.0:
            st[S_EH], st[S_EH + 1] = -t1 / s_inc, t0 / s_inc
        else:
            st[S_EH], st[S_EH + 1] = 0.0, 1.0
        st[S_EHSET] = 1.0


@jit
def _align(par, st, t, gx, gy, gz, mag_ok, bx, by, bz):
    """:meth:`RssUKF._align`: sums of rotation-invariant terms linear in the accelerometer."""
    g = par[C_G]
    st[S_TINIT] = t  # the time of the sample that initialises, once it does
    if st[S_ALT0SET] == 0.0:
        st[S_ALT0], st[S_ALT0SET] = t, 1.0
    s = st[S_ALSUM : S_ALSUM + 5]
    s[0] += gz
    if mag_ok:
        cross = gx * by - gy * bx
        s[1] += g * cross
        s[2] += g * g * bz - gz * (gx * bx + gy * by + gz * bz)
        s[3] += -cross
        s[4] += -(gx * bx + gy * by)
    else:
        s[1] += 0.0
        s[2] += 0.0
        s[3] += 0.0
        s[4] += 0.0
    st[S_ALN] += 1.0
    if t - st[S_ALT0] + 1e-9 < par[C_ALIGN]:
        return
    n = st[S_ALN]
    inc = math.acos(clip1((s[0] / n) / g))
    if not mag_ok:
        _initialise(par, st, gx, gy, gz, False, 0.0, 0.0, 0.0, 0.0, inc, math.atan2(gy, -gx), False)
        return
    azi = math.atan2(s[1] / n, s[2] / n) + par[C_DECL]
    tf = turn_angle(math.atan2(-by, bx)) + math.atan2(s[3] / n, s[4] / n)
    _initialise(par, st, gx, gy, gz, True, bx, by, bz, azi, inc, tf, True)


@jit
def _align_gyro(par, st, t, gx, gy, gz, mag_ok, bx, by, bz):
    """:meth:`RssUKF._align_gyro`: the means of gravity and the field in the frame the gyro
    carries along, turned back into the present body frame, through the survey equations."""
    st[S_TINIT] = t
    if st[S_ALT0SET] == 0.0:
        st[S_ALT0], st[S_ALT0SET] = t, 1.0
    else:
        dt = t - st[S_ALTPREV]
        d0, d1, d2, d3 = rotvec_to_quat(st[S_WSTEP] * dt, st[S_WSTEP + 1] * dt, st[S_WSTEP + 2] * dt)
        a, b, c, d = qmul(st[S_QINT], st[S_QINT + 1], st[S_QINT + 2], st[S_QINT + 3], d0, d1, d2, d3)
        st[S_QINT], st[S_QINT + 1], st[S_QINT + 2], st[S_QINT + 3] = qnormalize(a, b, c, d)
    st[S_ALTPREV] = t
    k0, k1, k2, k3 = st[S_QINT], st[S_QINT + 1], st[S_QINT + 2], st[S_QINT + 3]
    # each sensor reads the attitude its chain's delay ago (as _hx predicts it)
    d0, d1, d2, d3 = _delayed(st, par[C_DELAY])
    a, b, c, d = qmul(k0, k1, k2, k3, d0, d1, d2, d3)
    n0, n1, n2 = to_nav(a, b, c, d, gx, gy, gz)
    st[S_GSUM] += n0
    st[S_GSUM + 1] += n1
    st[S_GSUM + 2] += n2
    if mag_ok:
        d0, d1, d2, d3 = _delayed(st, par[C_MDELAY])
        a, b, c, d = qmul(k0, k1, k2, k3, d0, d1, d2, d3)
        n0, n1, n2 = to_nav(a, b, c, d, bx, by, bz)
        st[S_GSUM + 3] += n0
        st[S_GSUM + 4] += n1
        st[S_GSUM + 5] += n2
        st[S_GNM] += 1.0
    st[S_ALN] += 1.0
    if t - st[S_ALT0] + 1e-9 < par[C_GALIGN]:
        return
    n = st[S_ALN]
    g0, g1, g2 = to_body(k0, k1, k2, k3, st[S_GSUM] / n, st[S_GSUM + 1] / n, st[S_GSUM + 2] / n)
    g = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if par[C_ESTG] != 0.0:
        st[S_G] = g
        st[S_GACC], st[S_GACC + 1], st[S_GACC + 2] = 0.0, 0.0, g * n
        st[S_GCNT] = n
    inc = math.acos(clip1(g2 / g))
    if st[S_GNM] == 0.0:
        _initialise(par, st, gx, gy, gz, False, 0.0, 0.0, 0.0, 0.0, inc, math.atan2(g1, -g0), False)
        return
    nm = st[S_GNM]
    f0, f1, f2 = to_body(k0, k1, k2, k3, st[S_GSUM + 3] / nm, st[S_GSUM + 4] / nm, st[S_GSUM + 5] / nm)
    gf = g0 * f0 + g1 * f1 + g2 * f2
    azi = math.atan2(g * (g0 * f1 - g1 * f0), g * g * f2 - g2 * gf)
    azi += par[C_DECL]
    if st[S_BNSET] == 0.0:
        # the field's running means start from the window's (as if each of its samples gave them)
        k = nm - 1.0
        st[S_FSUM] = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2) * k
        st[S_FSUM + 1] = gf / st[S_G] * k
        st[S_FN] = k
        _learn_field(par, st, g0, g1, g2, f0, f1, f2)
    _initialise(par, st, g0, g1, g2, False, 0.0, 0.0, 0.0, azi, inc, math.atan2(g1, -g0), True)


@jit
def _update_gravity(par, st, a0, a1, a2):
    """:meth:`RssUKF._update_gravity`: the length of the accelerometer's navigation-frame mean."""
    n_max = par[C_GNMAX]
    if st[S_GCNT] < n_max:
        st[S_GCNT] += 1.0
    else:
        k = 1.0 - 1.0 / n_max
        st[S_GACC] *= k
        st[S_GACC + 1] *= k
        st[S_GACC + 2] *= k
    n0, n1, n2 = to_nav(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], a0, a1, a2)
    st[S_GACC] += n0
    st[S_GACC + 1] += n1
    st[S_GACC + 2] += n2
    s0, s1, s2 = st[S_GACC], st[S_GACC + 1], st[S_GACC + 2]
    st[S_G] = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2) / min(st[S_GCNT], n_max)


# -- model ----------------------------------------------------------------------------------------
@jit
def _rate(par, st, t, has_mag, b0, b1, b2, has_gyro, w0, w1, w2):
    """:meth:`RssUKF._rate`: the gyro; a missing reading (not a saturated one) within
    ``GAP_FACTOR`` intervals of the last, that reading held; after longer, the magnetic toolface's
    turn since the last magnetometer sample (kept on every sample) about the tool axis, or the
    last rate held; plus the earth rate."""
    gyro_now = par[C_USE_GYRO] != 0.0 and has_gyro and _usable(w0, w1, w2, par, C_LIMW)
    mag_finite = has_mag and math.isfinite(b0) and math.isfinite(b1) and math.isfinite(b2)
    had, prev, prev_t = st[S_MTFSET] != 0.0, st[S_MTF], st[S_MTFT]
    mtf = 0.0
    if mag_finite:
        mtf = turn_angle(math.atan2(-b1, b0))
        st[S_MTF], st[S_MTFT], st[S_MTFSET] = mtf, t, 1.0
    if gyro_now:
        st[S_RATEK] = 1.0
        st[S_GYRONOW] = 1.0
        st[S_GYROT], st[S_GYROTSET] = t, 1.0
        st[S_GYROW], st[S_GYROW + 1], st[S_GYROW + 2] = w0, w1, w2
        return w0, w1, w2
    st[S_GYRONOW] = 0.0
    dtg = t - st[S_GYROT]
    lost = not (has_gyro and math.isfinite(w0) and math.isfinite(w1) and math.isfinite(w2))
    if lost and st[S_GYROTSET] != 0.0 and 0.0 < dtg <= par[C_GAPDT]:
        return st[S_GYROW], st[S_GYROW + 1], st[S_GYROW + 2]  # a short dropout: the last reading, held
    q0, q1, q2, q3 = st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3]
    e0, e1, e2 = to_body(q0, q1, q2, q3, par[C_WIE], par[C_WIE + 1], par[C_WIE + 2])
    dtm = t - prev_t
    if mag_finite and had and 0.0 < dtm <= par[C_GAPDT]:
        st[S_RATEK] = 1.0
        return 0.0 + e0, 0.0 + e1, wrap_pi(mtf - prev) / dtm + e2
    if st[S_RATEK] != 0.0:
        return st[S_W], st[S_W + 1], st[S_W + 2]  # held
    return 0.0 + e0, 0.0 + e1, 0.0 + e2


@jit
def _spin(par, st, t, dt):
    """:meth:`RssUKF._spin`: the turn about the tool axis over windows of ``accel_bias_window_s``;
    once a whole window averaged ``FIELD_STATE_SPIN_RPS``, the field's error is free, and a
    consider state while no window has for ``FIELD_STATE_HOLD_S``."""
    if st[S_SPINT0SET] == 0.0:
        st[S_SPINT0], st[S_SPINT0SET] = t - dt, 1.0
    st[S_SPIN] += st[S_W + 2] * dt
    window = t - st[S_SPINT0]
    if window + 1e-9 >= par[C_BAWIN]:
        if abs(st[S_SPIN]) >= FIELD_STATE_SPIN_RPS * window:
            st[S_SPINNING] = 1.0
            st[S_SPINLAST] = t
        held = st[S_SPINNING] != 0.0 and t - st[S_SPINLAST] > FIELD_STATE_HOLD_S
        st[S_CONSIDER] = 1.0 if held else 0.0
        st[S_SPIN] = 0.0
        st[S_SPINT0] = t


@jit
def _predict(par, st, v, dt):
    x, P, sf, sig, L, r, qn = v.x, v.P, v.sf, v.sig, v.L, v.r9, v.qn
    earth = st[S_EFREE] != 0.0  # no heading: the vertical earth rate and state 9 across the azimuth
    if earth:
        _earth_direction(st)
    sigma_points(x, P, par[C_C], L, sig)
    # fx: every point through the quaternion kinematics
    q0, q1, q2, q3 = st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3]
    w0, w1, w2 = st[S_WSTEP], st[S_WSTEP + 1], st[S_WSTEP + 2]  # the interval's rate (_step_rate)
    wie0, wie1, wie2 = par[C_WIE], par[C_WIE + 1], par[C_WIE + 2]
    eh0, eh1 = st[S_EH], st[S_EH + 1]
    # the points of the Cholesky factor's columns 3..9 (lower triangular) share the centre's
    # attitude, those of columns 6..9 its bias too: their bit-equal inputs reuse its results
    # (taken as 0, 1, 1 + N, 2, 2 + N...: the point x - L_k after x + L_k, whose rotation
    # vector has the same length where x's attitude part is zero, after an update: the same
    # sine and cosine, :func:`_rotvec_cached`)
    # (without a heading, points whose state 9 differs from the centre's have their own earth rate)
    a0 = b0 = c0 = d0_ = e00 = e01 = e02 = 0.0
    ss_p, c_p, k_p = -1.0, 0.0, 0.0
    for j in range(NPTS):
        i = (j + 1) // 2 + (N if j > 0 and j % 2 == 0 else 0)
        if i > 0 and _same3(sig, i, 0):
            same_rate = not earth or _same(sig[i, 9], sig[0, 9])
            if same_rate and _same3(sig, i, 3):
                for k in range(4):
                    qn[i, k] = qn[0, k]
                continue
            a, b, c, d = a0, b0, c0, d0_
            if same_rate:
                e0, e1, e2 = e00, e01, e02
            else:
                e0, e1, e2 = to_body(a, b, c, d, sig[i, 9] * eh0, sig[i, 9] * eh1, wie2)
        else:
            d0, d1, d2, d3, ss_p, c_p, k_p = _rotvec_cached(sig[i, 0], sig[i, 1], sig[i, 2], ss_p, c_p, k_p)
            a, b, c, d = qmul(q0, q1, q2, q3, d0, d1, d2, d3)
            if earth:
                e0, e1, e2 = to_body(a, b, c, d, sig[i, 9] * eh0, sig[i, 9] * eh1, wie2)
            else:
                e0, e1, e2 = to_body(a, b, c, d, wie0, wie1, wie2)
            if i == 0:
                a0, b0, c0, d0_, e00, e01, e02 = a, b, c, d, e0, e1, e2
        v0 = (w0 - sig[i, 3]) - e0
        v1 = (w1 - sig[i, 4]) - e1
        v2 = (w2 - sig[i, 5]) - e2
        d0, d1, d2, d3 = rotvec_to_quat(v0 * dt, v1 * dt, v2 * dt)
        qn[i, 0], qn[i, 1], qn[i, 2], qn[i, 3] = qmul(a, b, c, d, d0, d1, d2, d3)
    m0, m1, m2, m3 = qnormalize(qn[0, 0], qn[0, 1], qn[0, 2], qn[0, 3])
    decay = math.exp(-dt / par[C_VTAU])
    use_vib = par[C_USE_VIB] != 0.0
    use_bias = par[C_ABIAS] != 0.0
    use_vel = par[C_VEL] != 0.0 and not use_vib
    ain = use_vel and st[S_AINOK] != 0.0
    i0, i1, i2, i3 = _delayed(st, par[C_DELAY])
    g = st[S_G]
    for i in range(NPTS):
        a, b, c, d = qmul(m0, -m1, -m2, -m3, qn[i, 0], qn[i, 1], qn[i, 2], qn[i, 3])
        sf[i, 0], sf[i, 1], sf[i, 2] = quat_to_rotvec(a, b, c, d)
        for j in range(3, 6):
            sf[i, j] = sig[i, j]
        sf[i, 9] = sig[i, 9]  # the field's error along w (a random walk), or the earth rate (a constant)
        if use_vel:
            n0 = n1 = n2 = 0.0
            if ain:  # v' = g_n - C_nb G at the attitude the (delayed) accelerometer saw
                a, b, c, d = qmul(qn[i, 0], qn[i, 1], qn[i, 2], qn[i, 3], i0, i1, i2, i3)
                u0, u1, u2 = to_nav(a, b, c, d, st[S_AIN], st[S_AIN + 1], st[S_AIN + 2])
                n0, n1, n2 = (0.0 - u0) * dt, (0.0 - u1) * dt, (g - u2) * dt
            sf[i, 6], sf[i, 7], sf[i, 8] = sig[i, 6] + n0, sig[i, 7] + n1, sig[i, 8] + n2
            continue
        for j in range(6, 9):
            sf[i, j] = sig[i, j] * decay if use_vib else sig[i, j] if use_bias else 0.0
    st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3] = m0, m1, m2, m3
    ut_mean(sf, par[C_WM : C_WM + NPTS], N, x)
    ut_cov(sf, x, par[C_WC : C_WC + NPTS], N, r, P)
    # Q(dt)
    qv = par[C_VSTD] ** 2 * (1 - decay * decay) if use_vib else 0.0
    if use_bias:
        qv = par[C_ABWALK] ** 2 * dt
    if use_vel:  # the accelerometer's white noise integrated (at least the prior), or unknown
        if ain:
            qv = _velocity_walk(par, st, dt)
        else:
            qv = par[C_AVAR] * par[C_RATEF] * dt * dt
    qg = par[C_GN] ** 2 * dt * (dt * par[C_RATEF])
    if par[C_GWTAU] > 0.0 and st[S_GYRONOW] != 0.0:  # at least the measured (_gyro_white)
        gms = min(st[S_GWMS], min(st[S_GWMS + 1], st[S_GWMS + 2]))
        qg = max(qg, gms * dt * dt)
    for i in range(3):
        P[i, i] += qg
        P[i + 3, i + 3] += par[C_BW] ** 2 * dt
        P[i + 6, i + 6] += qv + 1e-12
    P[9, 9] += 0.0 if earth else par[C_BWWALK] * dt
    sigma_points(x, P, par[C_C], L, sf)


@jit
def _hx(par, st, v, m):
    """Predicted accelerometer (and magnetometer, ``m == 6``, or the heading error of the
    measured field, ``m == 4``: ``mag_heading_only``) of every point into ``sh``."""
    sf, sh = v.sf, v.sh
    q0, q1, q2, q3 = st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3]
    i0, i1, i2, i3 = _delayed(st, par[C_DELAY])
    j0, j1, j2, j3 = _delayed(st, par[C_MDELAY])
    l0 = l1 = l2 = 0.0
    radius = par[C_RADIUS] != 0.0
    if radius:
        l0, l1, l2 = _lever_arm(par, st)
    use_vel = par[C_VEL] != 0.0 and par[C_USE_VIB] == 0.0
    use_vib = (par[C_USE_VIB] != 0.0 or par[C_ABIAS] != 0.0) and not use_vel  # the third block, added
    g = st[S_G]
    pk0, pk1, pk2 = st[S_PK], st[S_PK + 1], st[S_PK + 2]
    bn0, bn1, bn2 = st[S_BN], st[S_BN + 1], st[S_BN + 2]
    z3, z4, z5 = st[S_Z + 3], st[S_Z + 4], st[S_Z + 5]  # the measured field
    ref_heading = math.atan2(bn1, bn0)
    # the reference field's error along w = B_hat x (magnetic east), a state (RssUKF._hx)
    wn0 = wn1 = wn2 = 0.0
    spinning = st[S_SPINNING] != 0.0
    if m == 6 and par[C_BSTATE] != 0.0:
        nb = math.sqrt(bn0 * bn0 + bn1 * bn1 + bn2 * bn2)
        b_h = max(math.hypot(bn0, bn1), 1e-9)
        h0, h1, h2 = bn0 / nb, bn1 / nb, bn2 / nb
        e0, e1 = -bn1 / b_h, bn0 / b_h
        wn0, wn1, wn2 = -h2 * e1, h2 * e0, h0 * e1 - h1 * e0
    # the points of the Cholesky factor's columns 3..9 (lower triangular) share the centre's
    # attitude: their bit-equal inputs reuse its rotations (and its field, the same f)
    ga0 = ga1 = ga2 = 0.0  # the centre's gravity, then its
    a0 = b0 = c0 = d0_ = 0.0  # attitude
    f0 = 0.0
    for i in range(NPTS):
        same = i > 0 and _same3(sf, i, 0)
        if same:
            a, b, c, d = a0, b0, c0, d0_
            g0, g1, g2 = ga0, ga1, ga2
        else:
            d0, d1, d2, d3 = rotvec_to_quat(sf[i, 0], sf[i, 1], sf[i, 2])
            a, b, c, d = qmul(q0, q1, q2, q3, d0, d1, d2, d3)
            g0 = g1 = g2 = 0.0
            if not use_vel:
                e0, e1, e2, e3 = qmul(a, b, c, d, i0, i1, i2, i3)
                g0, g1, g2 = to_body(e0, e1, e2, e3, 0.0, 0.0, g)
            if i == 0:
                a0, b0, c0, d0_, ga0, ga1, ga2 = a, b, c, d, g0, g1, g2
        g0, g1, g2 = g0 + pk0, g1 + pk1, g2 + pk2
        if use_vib:
            g0, g1, g2 = g0 + sf[i, 6], g1 + sf[i, 7], g2 + sf[i, 8]
        if radius:
            g0, g1, g2 = g0 - l0, g1 - l1, g2 - l2
        if use_vel:
            g0, g1, g2 = sf[i, 6], sf[i, 7], sf[i, 8]  # the velocity, measured as zero
        sh[i, 0], sh[i, 1], sh[i, 2] = g0, g1, g2
        if m == 6:
            f = sf[i, 9] if spinning else sf[0, 9]  # held where the tool has not turned
            if same and _same(f, f0):
                sh[i, 3], sh[i, 4], sh[i, 5] = sh[0, 3], sh[0, 4], sh[0, 5]
                continue
            e0, e1, e2, e3 = qmul(a, b, c, d, j0, j1, j2, j3)
            sh[i, 3], sh[i, 4], sh[i, 5] = to_body(
                e0, e1, e2, e3, bn0 + f * wn0, bn1 + f * wn1, bn2 + f * wn2
            )  # fmt: skip
            if i == 0:
                f0 = f
        elif m == 4:
            if same:
                sh[i, 3] = sh[0, 3]
                continue
            # the measured field turned to NED by the point: its heading against the reference's
            e0, e1, e2, e3 = qmul(a, b, c, d, j0, j1, j2, j3)
            n0, n1, _ = to_body(e0, -e1, -e2, -e3, z3, z4, z5)
            sh[i, 3] = wrap_pi(math.atan2(n1, n0) - ref_heading)


@jit
def _innovation_cov(par, st, v, m):
    """``z_pred`` and ``S`` (with ``R = diag(rd)``) of the points in ``sh``."""
    sh, S, r = v.sh, v.S, v.r6
    zp = st[S_ZP : S_ZP + 6]
    ut_mean(sh, par[C_WM : C_WM + NPTS], m, zp)
    ut_cov(sh, zp, par[C_WC : C_WC + NPTS], m, r, S)
    for i in range(m):
        S[i, i] += st[S_RD + i]


@jit
def _mahalanobis2(st, v, m):
    """``y^T S^-1 y`` (Cholesky of ``S``) with ``y = z - z_pred``."""
    S, Ls = v.S, v.Ls
    u = st[S_U : S_U + 6]
    cholesky_top_left(S, m, Ls)
    acc = 0.0
    for i in range(m):
        t = st[S_Z + i] - st[S_ZP + i]
        for k in range(i):
            t -= Ls[i, k] * u[k]
        u[i] = t / Ls[i, i]
        acc += u[i] * u[i]
    return acc


@jit
def _mag_disturbed(par, st, v, t, b0, b1, b2):
    """:meth:`RssUKF._mag_disturbed`: total field or dip too far from the reference (the total
    beyond ``disturbance_sigmas`` times a homogeneous field's spread, at most ``field_tolerance``;
    the dip beyond its own spread, the budget's as an angle and the attitude covariance through
    its gradient (``dip_from_budget``), at most ``dip_tolerance_deg``; the dip only
    ``DIP_CHECK_AFTER_S`` after initialisation)."""
    bn0, bn1, bn2 = st[S_BN], st[S_BN + 1], st[S_BN + 2]
    total_ref = math.sqrt(bn0 * bn0 + bn1 * bn1 + bn2 * bn2)
    total = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    k = 0.0 if st[S_BOFF] != 0.0 else par[C_DISTK]
    tol = par[C_FTOL] * total_ref
    if k > 0.0:
        tol = min(tol, k * math.sqrt(par[C_FVAR]))
    if abs(total - total_ref) > tol:
        return True
    if t - st[S_TINIT] < par[C_DIP_AFTER]:
        return False
    d0, d1, d2, d3 = _delayed(st, par[C_MDELAY])
    a, b, c, d = qmul(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], d0, d1, d2, d3)
    u0, u1, u2 = to_body(a, b, c, d, 0.0, 0.0, 1.0)
    s_dip = clip1((u0 * b0 + u1 * b1 + u2 * b2) / total)
    dip = math.asin(s_dip)
    dip_ref = math.asin(clip1(bn2 / total_ref))
    if k > 0.0 and par[C_DIPB] != 0.0:
        # the budget as an angle, and the attitude covariance through the dip's gradient
        c_ = total * max(math.sqrt(1.0 - s_dip * s_dip), 1e-6)
        g0, g1, g2 = _cross(u0, u1, u2, b0, b1, b2)
        gg = (g0 / c_, g1 / c_, g2 / c_)
        _attitude_cov(st, v)
        pr = v.Pr
        var = par[C_FVAR] / (total_ref * total_ref)
        for i in range(3):
            for j in range(3):
                var += gg[i] * pr[i, j] * gg[j]
        return abs(dip - dip_ref) > min(par[C_DTOL] / RAD2DEG, k * math.sqrt(var))
    return abs((dip - dip_ref) * RAD2DEG) > par[C_DTOL]


@jit
def _acquire_heading(par, st, v, t, b0, b1, b2):
    """:meth:`RssUKF._acquire_heading`: the field's horizontal part in the navigation frame
    averaged over ``gyro_align_s`` (one sample without a gyro), the attitude turned about the
    vertical to it, the heading's error given the prior: ``P <- J P J^T + p0^2 u u^T``, ``J = I -
    u u^T`` on the attitude rows. True once the heading is known."""
    d0, d1, d2, d3 = _delayed(st, par[C_MDELAY])
    a, b, c, d = qmul(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], d0, d1, d2, d3)
    n0, n1, _ = to_nav(a, b, c, d, b0, b1, b2)
    if st[S_HDT0SET] == 0.0:
        st[S_HDT0], st[S_HDT0SET] = t, 1.0
    st[S_HDSUM] += n0
    st[S_HDSUM + 1] += n1
    window = par[C_GALIGN] if st[S_GYRONOW] != 0.0 else 0.0
    if t - st[S_HDT0] + 1e-9 < window:
        return False
    half = 0.5 * (par[C_DECL] - math.atan2(st[S_HDSUM + 1], st[S_HDSUM]))
    q0, q1, q2, q3 = st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3]
    a, b, c, d = qmul(math.cos(half), 0.0, 0.0, math.sin(half), q0, q1, q2, q3)  # about the vertical
    st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3] = qnormalize(a, b, c, d)
    u0, u1, u2 = to_body(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], 0.0, 0.0, 1.0)
    P = v.P
    for j in range(N):  # J P: the attitude rows less their part along u
        s_ = u0 * P[0, j] + u1 * P[1, j] + u2 * P[2, j]
        P[0, j] -= u0 * s_
        P[1, j] -= u1 * s_
        P[2, j] -= u2 * s_
    for i in range(N):  # (J P) J^T: the same on the attitude columns
        s_ = P[i, 0] * u0 + P[i, 1] * u1 + P[i, 2] * u2
        P[i, 0] -= s_ * u0
        P[i, 1] -= s_ * u1
        P[i, 2] -= s_ * u2
    p0 = par[C_P0A] ** 2
    uu = (u0, u1, u2)
    for i in range(3):
        for j in range(3):
            P[i, j] += p0 * uu[i] * uu[j]
    for i in range(N):
        for j in range(i + 1, N):
            m_ = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = P[j, i] = m_
    st[S_HEADING] = 1.0
    sigma_points(v.x, v.P, par[C_C], v.L, v.sf)
    return True


@jit
def _update(par, st, v, t, a0, a1, a2, mag_ok, m0, m1, m2):
    """The measurement update; ``m0, m1, m2`` the raw magnetometer reading, of which everything
    but the hard-iron estimate uses ``b = m - h_used`` (:func:`_update_mag_bias`)."""
    b0, b1, b2 = m0, m1, m2
    if mag_ok:  # the reading less the hard iron the estimate has determined, as in the oracle
        b0, b1, b2 = m0 - st[S_MBU], m1 - st[S_MBU + 1], m2 - st[S_MBU + 2]
    if mag_ok and st[S_LEARNT] == 0.0:
        if st[S_BNSET] == 0.0:  # the magnetometer came after the alignment: learnt from it on
            st[S_TF0], st[S_TF0SET] = t, 1.0
        t_from = st[S_TF0] if st[S_TF0SET] != 0.0 else st[S_T0]
        if t - t_from <= par[C_LEARN_S]:
            g0, g1, g2 = a0 - st[S_PK], a1 - st[S_PK + 1], a2 - st[S_PK + 2]
            if par[C_RADIUS] != 0.0:  # the lever arm's turning term removed, as in the oracle
                l0, l1, l2 = _lever_arm(par, st)
                g0, g1, g2 = g0 + l0, g1 + l1, g2 + l2
            _learn_field(par, st, g0, g1, g2, b0, b1, b2)
        else:
            st[S_LEARNT] = 1.0
    quality = 0
    use_mag = mag_ok and st[S_BNSET] != 0.0
    if use_mag:
        if _mag_disturbed(par, st, v, t, b0, b1, b2):
            use_mag = False
            quality |= MAG_DISTURBED
            if st[S_DSET] == 0.0:
                st[S_DSINCE], st[S_DSET] = t, 1.0
            elif t - st[S_DSINCE] > BUDGET_PERSIST_S:
                st[S_BOFF] = 1.0  # the reference is off, not the field (the oracle's latch)
        else:
            st[S_DSET] = 0.0
    if use_mag and st[S_HEADING] == 0.0:
        use_mag = _acquire_heading(par, st, v, t, b0, b1, b2)
    st[S_MAGNOW] = 1.0 if use_mag else 0.0
    if use_mag and st[S_EFREE] != 0.0:
        # a magnetometer gives the heading: the earth rate is known, the state the field's
        _state_as(par, st, False)
        sigma_points(v.x, v.P, par[C_C], v.L, v.sf)
    heading = use_mag and par[C_HEADING] != 0.0
    m = (4 if heading else 6) if use_mag else 3
    z, rd = st[S_Z : S_Z + 6], st[S_RD : S_RD + 6]
    z[0], z[1], z[2] = a0, a1, a2
    z[3], z[4], z[5] = b0, b1, b2  # hx reads the measured field from here (heading only)
    for i in range(3):
        rd[i] = par[C_AVAR]
        rd[i + 3] = par[C_MVAR]
    if heading:
        sigma_heading = math.sqrt(par[C_MVAR]) / max(math.hypot(st[S_BN], st[S_BN + 1]), 1.0)
        rd[3] = sigma_heading**2
    for i in range(m):
        rd[i] = rd[i] * par[C_RATEF]
    if par[C_VEL] != 0.0:
        # the velocity, measured as zero (its spread at rest or in motion), R per sample
        z[0] = z[1] = z[2] = 0.0
        r_v = par[C_RREST] if _at_rest(par, st, v, t, a0, a1, a2) else par[C_RVEL]
        rd[0] = rd[1] = rd[2] = r_v
    _hx(par, st, v, m)
    if heading:
        z[3] = 0.0  # the heading error measured: zero at the right attitude
    _innovation_cov(par, st, v, m)
    if par[C_USE_GATE] != 0.0:
        d2 = _mahalanobis2(st, v, m)
        limit = par[C_CHI6] if m == 6 else par[C_CHI4] if m == 4 else par[C_CHI3]
        if d2 > limit:
            for i in range(m):
                rd[i] = rd[i] * (d2 / limit)
            quality |= GATED
            _innovation_cov(par, st, v, m)
    x, P, sf, sh, S, pxz = v.x, v.P, v.sf, v.sh, v.S, v.pxz
    zp = st[S_ZP : S_ZP + 6]
    y = st[S_Y : S_Y + 6]
    cross_cov(sf, x, sh, zp, par[C_WC : C_WC + NPTS], m, pxz)
    for i in range(m):
        y[i] = z[i] - zp[i]
    # the field's error a consider state once the tool has stopped turning (_spin)
    consider = st[S_CONSIDER] != 0.0 and st[S_EFREE] == 0.0
    kalman_update(x, P, S, pxz, y, m, v.Ls, v.K, v.KS, N - 1 if consider else -1)
    # Fold the attitude error into the nominal attitude and reset it.
    d0, d1, d2, d3 = rotvec_to_quat(x[0], x[1], x[2])
    a, b, c, d = qmul(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], d0, d1, d2, d3)
    st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3] = qnormalize(a, b, c, d)
    x[0] = x[1] = x[2] = 0.0
    if par[C_ESTG] != 0.0:
        _update_gravity(par, st, a0 - st[S_PK], a1 - st[S_PK + 1], a2 - st[S_PK + 2])
    if st[S_CALON] == 0.0 and st[S_LASTSET] != 0.0 and st[S_LAST + O_SINC] < ACCEL_BIAS_TILT_SIGMA:
        st[S_CALON] = 1.0  # the estimates start once the tilt is known, and go on (the oracle's latch)
    if par[C_BAON] != 0.0 and st[S_AINOK] != 0.0 and st[S_CALON] != 0.0:
        _update_accel_bias(
            par, st, t, st[S_AIN] + st[S_BAU], st[S_AIN + 1] + st[S_BAU + 1], st[S_AIN + 2] + st[S_BAU + 2]
        )
    if par[C_LAON] != 0.0 and st[S_AINOK] != 0.0 and st[S_CALON] != 0.0 and st[S_GYRONOW] != 0.0:
        l0, l1, l2 = _lever_arm(par, st)
        _update_lever_arm(par, st, t, st[S_AIN] - l0, st[S_AIN + 1] - l1, st[S_AIN + 2] - l2)
    if par[C_MBON] != 0.0 and use_mag and st[S_CALON] != 0.0 and st[S_LEARNT] != 0.0:
        _update_mag_bias(par, st, t, m0, m1, m2)  # the raw reading
    elif st[S_MBN] != 0.0:
        for i in range(19):
            st[S_MBSUM + i] = 0.0  # a window needs every sample of it
        st[S_MBN] = 0.0
        st[S_MBT0SET] = 0.0
    return quality


@jit
def _windowed_update(x, P, h, y, st, noise_at, windows, floor):
    """:meth:`RssUKF._windowed_update`: one scalar Kalman update of the ``n``-state estimate ``x``
    (``n = len(x)``: 3, or 5 for the hard iron; covariance ``P``, ``n x n`` row-major) with ``y =
    h . x`` (``h``: its first ``n``); its noise, ``st[noise_at]``, matched from the innovation (a
    robust running mean over the ``windows`` so far) and never below ``floor``; Huber beyond 3
    sigma. The
    sums run in index order from 0.0: for ``n = 3`` the three-term sums of the 3-state form,
    bit for bit."""
    k = max(1.0 / (windows + ACCEL_BIAS_PRIOR_WINDOWS), 1.0 / ACCEL_BIAS_MATCH_WINDOWS)
    n = x.shape[0]
    g = st[S_WUG : S_WUG + n]  # P h, then the gain
    e = 0.0
    for j in range(n):
        e += h[j] * x[j]
    e = y - e
    hph = 0.0
    for a in range(n):
        acc = 0.0
        for b in range(n):
            acc += P[n * a + b] * h[b]
        g[a] = acc
        hph += h[a] * acc
    term = min(max(e * e - hph, 0.0), WHITE_CLIP * st[noise_at])
    st[noise_at] += k * (term - st[noise_at])
    s = hph + max(st[noise_at], floor)
    if e * e > 9.0 * s:
        s *= e * e / (9.0 * s)  # Huber, as in the oracle
    for a in range(n):
        g[a] = g[a] / s
    for a in range(n):
        x[a] += g[a] * e
    for a in range(n):
        for b in range(n):
            P[n * a + b] -= g[a] * g[b] * s
    for a in range(n):
        for b in range(a + 1, n):
            m = 0.5 * (P[n * a + b] + P[n * b + a])
            P[n * a + b] = P[n * b + a] = m


@jit
def _determined(x, P, p0, out):
    """:meth:`RssUKF._determined`: ``(I - P / p0^2) x`` into ``out`` (``p0`` 0: ``x`` whole)."""
    inv = 1.0 / p0**2 if p0 != 0.0 else 0.0
    x0, x1, x2 = x[0], x[1], x[2]
    for i in range(3):
        out[i] = x[i] - (P[3 * i] * x0 + P[3 * i + 1] * x1 + P[3 * i + 2] * x2) * inv


@jit
def _determined_diag(x, P, p0, out):
    """:meth:`RssUKF._determined` with a prior ``N(0, diag(p0^2))`` (``p0`` a vector): the first
    ``len(out)`` components of ``x - P (x / p0^2)`` into ``out``."""
    n = x.shape[0]
    for i in range(out.shape[0]):
        acc = 0.0
        for j in range(n):
            acc += P[n * i + j] * (x[j] / p0[j] ** 2)
        out[i] = x[i] - acc


@jit
def _update_mag_bias(par, st, t, m0, m1, m2):
    """:meth:`RssUKF._update_mag_bias`: the residual of the raw reading ``m`` against the reference
    field at the attitude the delayed magnetometer saw, across the heading (``u_e``) and toolface
    (``u_t``) directions, ``P r = P h + P u_v dB_v + P u_h dB_h``; per window the tool turned
    through ``MAG_BIAS_TURN_RAD``, three scalar Kalman updates of the five states (``h``, the
    field's two errors); the part of ``h`` the data determined is taken off the readings."""
    if st[S_MBREFSET] == 0.0:
        for i in range(3):
            st[S_MBREF + i] = st[S_BN + i]  # the site's field, or the learnt one
        st[S_MBREFSET] = 1.0
    f0, f1, f2 = st[S_MBREF], st[S_MBREF + 1], st[S_MBREF + 2]
    b_h = math.hypot(f0, f1)
    if b_h < 1.0:
        return  # at a magnetic pole: no horizontal field
    if st[S_MBT0SET] == 0.0:
        st[S_MBT0], st[S_MBT0SET] = t, 1.0
    d0, d1, d2, d3 = _delayed(st, par[C_MDELAY])
    q0, q1, q2, q3 = qmul(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], d0, d1, d2, d3)
    v0, v1, v2 = to_body(q0, q1, q2, q3, 0.0, 0.0, 1.0)  # down
    h0, h1, h2 = to_body(q0, q1, q2, q3, f0 / b_h, f1 / b_h, 0.0)  # magnetic north
    e0, e1, e2 = _cross(v0, v1, v2, h0, h1, h2)  # magnetic east
    b0, b1, b2 = f2 * v0 + b_h * h0, f2 * v1 + b_h * h1, f2 * v2 + b_h * h2  # the field
    r0, r1, r2 = m0 - b0, m1 - b1, m2 - b2
    # the toolface direction z x field, made orthogonal to u_e, unit
    c = e0 * -b1 + e1 * b0 + e2 * 0.0
    t0, t1, t2 = -b1 - e0 * c, b0 - e1 * c, 0.0 - e2 * c
    norm_t = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    if norm_t > 1e-3 * b_h:
        t0, t1, t2 = t0 / norm_t, t1 / norm_t, t2 / norm_t
    else:
        t0 = t1 = t2 = 0.0
    sm = st[S_MBSUM : S_MBSUM + 19]
    er, tr = e0 * r0 + e1 * r1 + e2 * r2, t0 * r0 + t1 * r1 + t2 * r2
    sm[0] += r0 - e0 * er - t0 * tr
    sm[1] += r1 - e1 * er - t1 * tr
    sm[2] += r2 - e2 * er - t2 * tr
    ee, tt = (e0, e1, e2), (t0, t1, t2)
    for a in range(3):
        for b in range(3):
            sm[3 + 3 * a + b] -= ee[a] * ee[b] + tt[a] * tt[b]
    dv, dh = t0 * v0 + t1 * v1 + t2 * v2, t0 * h0 + t1 * h1 + t2 * h2
    sm[12] += v0 - t0 * dv  # P u_v (u_e is across u_v and u_h)
    sm[13] += v1 - t1 * dv
    sm[14] += v2 - t2 * dv
    sm[15] += h0 - t0 * dh
    sm[16] += h1 - t1 * dh
    sm[17] += h2 - t2 * dh
    sm[18] += st[S_W + 2] * par[C_DT]  # the turn about the axis
    st[S_MBN] += 1.0
    if t - st[S_MBT0] + 1e-9 < par[C_BAWIN]:
        return
    n = st[S_MBN]
    turned = abs(sm[18])
    for i in range(19):
        sm[i] = sm[i] / n  # the window's means, in place
    st[S_MBN] = 0.0
    st[S_MBT0SET] = 0.0
    if turned >= MAG_BIAS_TURN_RAD:  # else a window the tool did not turn through
        st[S_MBW] += 1.0
        floor = par[C_MBWHITE] ** 2 / n
        x, P, h = st[S_MBX : S_MBX + 5], st[S_MBP : S_MBP + 25], st[S_WUH : S_WUH + 5]
        for i in range(3):  # one scalar update per tool axis: row i of <P> (I + the sums), P u_v, P u_h
            for j in range(3):
                h[j] = (1.0 if i == j else 0.0) + sm[3 + 3 * i + j]
            h[3], h[4] = sm[12 + i], sm[15 + i]
            _windowed_update(x, P, h, sm[i], st, S_MBRR + i, st[S_MBW], floor)
        _determined_diag(x, P, par[C_MBP0 : C_MBP0 + 5], st[S_MBU : S_MBU + 3])
    for i in range(19):
        sm[i] = 0.0


@jit
def _update_lever_arm(par, st, t, g0, g1, g2):
    """:meth:`RssUKF._update_lever_arm`: the body-frame residual of the reading, ``-A r`` with
    ``A = [w x]^2 + [wdot x]``, three scalar Kalman updates of ``r`` per window."""
    d0, d1, d2, d3 = _delayed(st, par[C_DELAY])
    q0, q1, q2, q3 = qmul(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], d0, d1, d2, d3)
    if st[S_LAT0SET] == 0.0:
        st[S_LAT0], st[S_LAT0SET] = t, 1.0
    b0, b1, b2 = to_body(q0, q1, q2, q3, 0.0, 0.0, st[S_G])
    sm = st[S_LASUM : S_LASUM + 12]
    sm[0] += g0 - b0
    sm[1] += g1 - b1
    sm[2] += g2 - b2
    w0, w1, w2 = st[S_W], st[S_W + 1], st[S_W + 2]
    e0, e1, e2 = st[S_WDOT], st[S_WDOT + 1], st[S_WDOT + 2]
    wx = (0.0, -w2, w1, w2, 0.0, -w0, -w1, w0, 0.0)
    ex = (0.0, -e2, e1, e2, 0.0, -e0, -e1, e0, 0.0)
    for i in range(3):
        for j in range(3):
            acc = wx[3 * i] * wx[j] + wx[3 * i + 1] * wx[3 + j] + wx[3 * i + 2] * wx[6 + j]
            sm[3 + 3 * i + j] += acc + ex[3 * i + j]
    st[S_LAN] += 1.0
    if t - st[S_LAT0] + 1e-9 < par[C_BAWIN]:
        return
    n = st[S_LAN]
    for i in range(12):
        sm[i] = sm[i] / n  # the window's means, in place
    st[S_LAN] = 0.0
    st[S_LAT0SET] = 0.0
    st[S_LAW] += 1.0
    r, P = st[S_LAR : S_LAR + 3], st[S_LAP : S_LAP + 9]
    h = st[S_WUH : S_WUH + 3]
    for i in range(3):  # y_i = -A_i . r
        h[0], h[1], h[2] = -sm[3 + 3 * i], -sm[3 + 3 * i + 1], -sm[3 + 3 * i + 2]
        _windowed_update(r, P, h, sm[i], st, S_LARR + i, st[S_LAW], st[S_WMS] / n)
    for i in range(12):
        sm[i] = 0.0
    _determined(r, P, par[C_LAP0], st[S_LAU : S_LAU + 3])


@jit
def _window_velocity_noise(par, st, n):
    """:meth:`RssUKF._window_velocity_noise`: ``2 s^2 / T^2``, ``s^2`` the residual variance of
    the window's vertical velocity about its least-squares line."""
    if n < 3.0:
        return 0.0
    su, suu, sku = st[S_BAVEL + 1], st[S_BAVEL + 2], st[S_BAVEL + 3]
    sk = n * (n + 1.0) / 2.0
    sxx = n * (n + 1.0) * (2.0 * n + 1.0) / 6.0 - sk * sk / n
    sxy = sku - sk * su / n
    syy = suu - su * su / n
    res = max(syy - sxy * sxy / sxx, 0.0) / (n - 2.0)
    t = n * par[C_DT]
    return 2.0 * res / (t * t)


@jit
def _integral_update(par, st, b, P, u, y, n):
    """:meth:`RssUKF._integral_update`: one window of the bias estimate as a velocity integral,
    ``Z = C + v`` (``b``, ``P``: the bias and its 3x3 covariance, row-major; ``u`` the window's
    mean "down", ``y`` its mean vertical specific force less g, ``n`` its samples)."""
    t = n * par[C_DT]
    if st[S_BAW] == 1.0:  # the windowed prior 2 s^2 / T^2 as a spread; C = -v_0
        st[S_BAR] *= 0.5 * t * t
        st[S_BAPCC] = st[S_BAR]
    s2 = st[S_BAR]
    pbc = st[S_BAPBC : S_BAPBC + 3]
    pu0 = P[0] * u[0] + P[1] * u[1] + P[2] * u[2]
    pu1 = P[3] * u[0] + P[4] * u[1] + P[5] * u[2]
    pu2 = P[6] * u[0] + P[7] * u[1] + P[8] * u[2]
    upu = u[0] * pu0 + u[1] * pu1 + u[2] * pu2
    upbc = u[0] * pbc[0] + u[1] * pbc[1] + u[2] * pbc[2]
    st[S_BAPCC] += t * t * upu + 2.0 * t * upbc + n * _velocity_walk(par, st, par[C_DT])
    pbc[0] += t * pu0
    pbc[1] += t * pu1
    pbc[2] += t * pu2
    st[S_BAD] -= t * (u[0] * b[0] + u[1] * b[1] + u[2] * b[2])
    if st[S_BABROKEN] != 0.0:
        st[S_BAPCC] += 2.0 * s2
        st[S_BABROKEN] = 0.0
    st[S_BAD] += y * t
    k = max(1.0 / (st[S_BAW] + ACCEL_BIAS_PRIOR_WINDOWS), 1.0 / ACCEL_BIAS_MATCH_WINDOWS)
    e = st[S_BAD]
    hph = st[S_BAPCC]
    term = min(max(e * e - hph, 0.0), WHITE_CLIP * s2)
    s2 += k * (term - s2)
    st[S_BAR] = s2
    s = hph + s2
    if e * e > 9.0 * s:  # a velocity that jumped: C takes it
        st[S_BAPCC] += e * e - s
        hph, s = st[S_BAPCC], e * e
    g0, g1, g2, gc = pbc[0] / s, pbc[1] / s, pbc[2] / s, hph / s
    b[0] += g0 * e
    b[1] += g1 * e
    b[2] += g2 * e
    st[S_BAD] -= gc * e
    gb = (g0, g1, g2)
    for i in range(3):
        for j in range(3):
            P[3 * i + j] -= gb[i] * gb[j] * s
    for i in range(3):
        for j in range(i + 1, 3):
            m = 0.5 * (P[3 * i + j] + P[3 * j + i])
            P[3 * i + j] = P[3 * j + i] = m
    for i in range(3):
        pbc[i] -= gb[i] * (gc * s)
    st[S_BAPCC] -= gc * gc * s


@jit
def _update_accel_bias(par, st, t, g0, g1, g2):
    """:meth:`RssUKF._update_accel_bias`: the vertical specific force's window mean less the
    known gravity, one scalar Kalman update of the three biases per window."""
    d0, d1, d2, d3 = _delayed(st, par[C_DELAY])
    q0, q1, q2, q3 = qmul(st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3], d0, d1, d2, d3)
    if st[S_BAT0SET] == 0.0:
        st[S_BAT0], st[S_BAT0SET] = t, 1.0
    _, _, vz = to_nav(q0, q1, q2, q3, g0, g1, g2)
    u0, u1, u2 = to_body(q0, q1, q2, q3, 0.0, 0.0, 1.0)
    if st[S_BATPSET] != 0.0 and t - st[S_BATPREV] > 1.5 * par[C_DT]:
        st[S_BABROKEN] = 1.0  # a sample missing: its share of the integral is lost
    st[S_BATPREV], st[S_BATPSET] = t, 1.0
    st[S_BASUM] += vz
    st[S_BASUM + 1] += u0
    st[S_BASUM + 2] += u1
    st[S_BASUM + 3] += u2
    for j in range(3):  # C_nb's columns: the body axes in the navigation frame
        e0, e1, e2 = (1.0 if j == 0 else 0.0), (1.0 if j == 1 else 0.0), (1.0 if j == 2 else 0.0)
        c0, c1, c2 = to_nav(q0, q1, q2, q3, e0, e1, e2)
        st[S_BADCM + j] += c0
        st[S_BADCM + 3 + j] += c1
        st[S_BADCM + 6 + j] += c2
    st[S_BAN] += 1.0
    if st[S_BAW] == 0.0:  # the first window's vertical velocity and its line's sums
        st[S_BAVEL] += (vz - st[S_G]) * par[C_DT]
        st[S_BAVEL + 1] += st[S_BAVEL]
        st[S_BAVEL + 2] += st[S_BAVEL] * st[S_BAVEL]
        st[S_BAVEL + 3] += st[S_BAN] * st[S_BAVEL]
    if t - st[S_BAT0] + 1e-9 < par[C_BAWIN]:
        return
    n = st[S_BAN]
    y = st[S_BASUM] / n - st[S_G]
    u = st[S_U : S_U + 3]  # scratch: the window's mean "down" in the tool frame
    u[0], u[1], u[2] = st[S_BASUM + 1] / n, st[S_BASUM + 2] / n, st[S_BASUM + 3] / n
    P = st[S_PBA : S_PBA + 9]
    walk = par[C_ABWALK] ** 2 * (t - st[S_BAT0])
    for i in range(3):
        P[4 * i] += walk
    for i in range(4):
        st[S_BASUM + i] = 0.0
    for i in range(9):
        st[S_BAMDCM + i] = st[S_BADCM + i] / n
        st[S_BADCM + i] = 0.0
    st[S_BAMSET] = 1.0
    st[S_BAT0SET] = 0.0
    st[S_BAN] = 0.0
    st[S_BAW] += 1.0
    if st[S_BAW] == 1.0:  # the noise's prior: the tool's, or the first window's own velocity's
        st[S_BAR] = max(st[S_BAR], _window_velocity_noise(par, st, n))
    b = st[S_BA : S_BA + 3]
    if par[C_BAINT] != 0.0:
        _integral_update(par, st, b, P, u, y, n)
    else:
        _windowed_update(b, P, u, y, st, S_BAR, st[S_BAW], st[S_WMS] / n)
    # taken off the readings: (I - P / p0^2) b, the part the data determined (as the oracle)
    _determined(b, P, par[C_BAP0] if par[C_BADET] != 0.0 else 0.0, st[S_BAU : S_BAU + 3])


# -- one sample -----------------------------------------------------------------------------------
@jit
def _step_rate(par, st, t, m0, m1, m2, gyro_prev):
    """:meth:`RssUKF._step_rate`: the interval's rate, ``S_WSTEP``: the mean of its two gyro
    readings (``rate_midpoint``; both the gyro's, no gap), else this sample's rate ``m``."""
    adjacent = st[S_TPSET] != 0.0 and t - st[S_TPREV] <= par[C_GAPDT]
    if par[C_MIDPOINT] != 0.0 and gyro_prev and st[S_GYRONOW] != 0.0 and adjacent:
        st[S_WSTEP] = 0.5 * (st[S_W] + m0)
        st[S_WSTEP + 1] = 0.5 * (st[S_W + 1] + m1)
        st[S_WSTEP + 2] = 0.5 * (st[S_W + 2] + m2)
    else:
        st[S_WSTEP], st[S_WSTEP + 1], st[S_WSTEP + 2] = m0, m1, m2


@jit
def rss_step(par, st, v, t, a0, a1, a2, has_mag, b0, b1, b2, has_gyro, w0, w1, w2, rpm, out):
    """One sample of :meth:`RssUKF.step` (``rpm`` NaN: none); writes one output row. ``v``:
    :func:`views` of ``st``."""
    if st[S_TPSET] != 0.0 and not t > st[S_TPREV]:
        _held(st, t, GAP | MISSING, out)  # time ran backwards or stood still: not used
        return
    quality = 0
    if st[S_TPSET] != 0.0 and t - st[S_TPREV] > RESTART_GAP_S:
        rss_reset(par, st)  # a gap no propagation can bridge: start again, as the oracle
        quality |= GAP
    # input flags
    accel_finite = math.isfinite(a0) and math.isfinite(a1) and math.isfinite(a2)
    accel_ok = accel_finite and _usable(a0, a1, a2, par, C_LIMA)
    dead = accel_ok and math.sqrt(a0 * a0 + a1 * a1 + a2 * a2) < MIN_ACCEL_MPS2
    if not accel_finite or dead:
        accel_ok = False  # missing, or a dead sensor's zeros, as in the oracle
        quality |= MISSING
    elif not accel_ok:
        quality |= SATURATED
    mag_ok = False
    if has_mag and par[C_USE_MAG] != 0.0:
        mag_finite = math.isfinite(b0) and math.isfinite(b1) and math.isfinite(b2)
        mag_ok = mag_finite and _usable(b0, b1, b2, par, C_LIMM)
        if not mag_ok:
            quality |= SATURATED if mag_finite else MISSING
        elif math.sqrt(b0 * b0 + b1 * b1 + b2 * b2) < MIN_FIELD_NT:
            mag_ok = False  # a dead or shielded magnetometer, as in the oracle
            quality |= MAG_DISTURBED
    if par[C_USE_GYRO] != 0.0 and has_gyro and math.isfinite(w0) and math.isfinite(w1) and math.isfinite(w2):
        if not _usable(w0, w1, w2, par, C_LIMW):
            quality |= SATURATED
    if st[S_T0SET] == 0.0:
        st[S_T0], st[S_T0SET] = t, 1.0
    if st[S_TPSET] != 0.0 and t - st[S_TPREV] > par[C_GAPDT]:
        quality |= GAP
    gyro_prev = st[S_GYRONOW] != 0.0  # the last sample's rate was its gyro's
    m0, m1, m2 = _rate(par, st, t, has_mag, b0, b1, b2, has_gyro, w0, w1, w2)
    if par[C_NOISE_ON] != 0.0 and math.isfinite(rpm):
        noise_step(par[C_NP : C_NP + NP_SIZE], st[S_NOISE : S_NOISE + NS_SIZE], t, rpm, st[S_PK : S_PK + 3])
    if st[S_INIT] == 0.0:
        # an off-axis sensor without a gyro waits for the rate of the second magnetometer sample
        # the first aligned sample waits (ALIGN_WAIT_S at most) for one with every channel, as
        # the oracle
        use_mag, use_gyro = has_mag and par[C_USE_MAG] != 0.0, has_gyro and par[C_USE_GYRO] != 0.0
        complete = (not use_mag or mag_ok) and (not use_gyro or st[S_GYRONOW] != 0.0)
        waiting = not complete and st[S_ALN] == 0.0 and t - st[S_T0] < ALIGN_WAIT_S
        if accel_ok and not waiting and (st[S_RATEK] != 0.0 or par[C_RADIUS] == 0.0 or not mag_ok):
            if st[S_ALN] != 0.0 and st[S_TPSET] != 0.0 and t > st[S_TPREV]:
                dt = t - st[S_TPREV]  # the spin-up's tangential term, as in the oracle
                st[S_WDOT] = (m0 - st[S_W]) / dt
                st[S_WDOT + 1] = (m1 - st[S_W + 1]) / dt
                st[S_WDOT + 2] = (m2 - st[S_W + 2]) / dt
            _step_rate(par, st, t, m0, m1, m2, gyro_prev)
            st[S_W], st[S_W + 1], st[S_W + 2] = m0, m1, m2
            g0, g1, g2 = a0 - st[S_PK], a1 - st[S_PK + 1], a2 - st[S_PK + 2]
            if par[C_RADIUS] != 0.0:
                l0, l1, l2 = _lever_arm(par, st)
                g0, g1, g2 = g0 + l0, g1 + l1, g2 + l2
            else:
                g0, g1, g2 = g0 + 0.0, g1 + 0.0, g2 + 0.0
            if st[S_ALMODE] == 0.0:  # decided at the first aligned sample, as in the oracle
                st[S_ALMODE] = 1.0 if par[C_GALIGN] > 0.0 and st[S_GYRONOW] != 0.0 else 2.0
            if st[S_ALMODE] == 1.0:
                _align_gyro(par, st, t, g0, g1, g2, mag_ok, b0, b1, b2)
            else:
                _align(par, st, t, g0, g1, g2, mag_ok, b0, b1, b2)
            if st[S_INIT] != 0.0:
                sigma_points(v.x, v.P, par[C_C], v.L, v.sf)
    elif st[S_TPSET] == 0.0:
        st[S_W], st[S_W + 1], st[S_W + 2] = m0, m1, m2
        st[S_WSTEP], st[S_WSTEP + 1], st[S_WSTEP + 2] = m0, m1, m2
    else:
        dt = t - st[S_TPREV]
        if dt > 0:
            st[S_WDOT] = (m0 - st[S_W]) / dt
            st[S_WDOT + 1] = (m1 - st[S_W + 1]) / dt
            st[S_WDOT + 2] = (m2 - st[S_W + 2]) / dt
        else:
            st[S_WDOT] = st[S_WDOT + 1] = st[S_WDOT + 2] = 0.0
        _step_rate(par, st, t, m0, m1, m2, gyro_prev)
        st[S_W], st[S_W + 1], st[S_W + 2] = m0, m1, m2
        _spin(par, st, t, dt)
        if par[C_GWTAU] > 0.0:
            if st[S_GYRONOW] == 0.0 or dt > par[C_GAPDT]:
                st[S_GHISTN] = 0.0  # a second difference needs three adjacent readings, as the oracle
            if st[S_GYRONOW] != 0.0:
                _gyro_white(par, st, w0, w1, w2)
        if par[C_VEL] != 0.0:  # this sample's reading drives the velocity (lever arm removed)
            st[S_AINOK] = 1.0 if accel_ok else 0.0
            if accel_ok:
                g0, g1, g2 = a0 - st[S_PK], a1 - st[S_PK + 1], a2 - st[S_PK + 2]
                if par[C_RADIUS] != 0.0 or par[C_LAON] != 0.0:
                    l0, l1, l2 = _lever_arm(par, st)
                    g0, g1, g2 = g0 + l0, g1 + l1, g2 + l2
                st[S_AIN] = g0 - st[S_BAU]
                st[S_AIN + 1] = g1 - st[S_BAU + 1]
                st[S_AIN + 2] = g2 - st[S_BAU + 2]
                if par[C_WTAU] > 0.0:
                    _white_noise(par, st, a0, a1, a2)
        _predict(par, st, v, dt)
        if par[C_VEL] != 0.0 and par[C_WKON] != 0.0 and st[S_AINOK] != 0.0:
            _walk(par, st, dt)
    if st[S_INIT] != 0.0 and accel_ok:
        quality |= _update(par, st, v, t, a0, a1, a2, mag_ok, b0, b1, b2)
    st[S_TPREV], st[S_TPSET] = t, 1.0
    if not has_mag or par[C_USE_MAG] == 0.0:
        quality |= NO_MAG  # settling estimates too, as in the oracle
    if st[S_INIT] == 0.0:
        _held(st, t, quality, out)
        return
    _estimate(par, st, v, t, quality, out)
    for k in range(O_SIZE):
        st[S_LAST + k] = out[k]
    st[S_LASTSET] = 1.0


@jit
def _sample(par, st, v, i, t, accel, mag, has_mag, gyro, has_gyro, rpm, has_rpm, out):
    """:func:`rss_step` on sample ``i`` of the stream arrays (absent channels ignored)."""
    if has_mag:
        b0, b1, b2 = mag[i, 0], mag[i, 1], mag[i, 2]
    else:
        b0 = b1 = b2 = np.nan
    if has_gyro:
        w0, w1, w2 = gyro[i, 0], gyro[i, 1], gyro[i, 2]
    else:
        w0 = w1 = w2 = np.nan
    r = rpm[i] if has_rpm else np.nan
    rss_step(
        par, st, v, t[i], accel[i, 0], accel[i, 1], accel[i, 2], has_mag, b0, b1, b2,
        has_gyro, w0, w1, w2, r, out[i],
    )  # fmt: skip


@jit
def rss_run(par, st, t, accel, mag, has_mag, gyro, has_gyro, rpm, has_rpm, out):
    """:func:`rss_step` over every sample of a stream (absent channels ignored)."""
    par, st, out = unmanaged(par), unmanaged(st), unmanaged(out)
    v = views(st)
    for i in range(t.shape[0]):
        _sample(par, st, v, i, t, accel, mag, has_mag, gyro, has_gyro, rpm, has_rpm, out)


@jit
def rss_start_from(par, st, q, x, P, earth_free, h, heading):
    """:meth:`RssUKF.start_from`: a fresh state that continues from attitude ``q``, error state
    ``x`` (its attitude part zeroed) and covariance ``sym(P)``, initialised, the dip check on;
    ``earth_free``: state 9 the horizontal earth rate across the azimuth, along ``h`` (north,
    east; NaN: across the azimuth at the first step); ``heading``: a magnetometer gave one."""
    rss_reset(par, st)
    st[S_HEADING] = 1.0 if heading else 0.0
    st[S_EFREE] = 1.0 if earth_free else 0.0
    if earth_free and math.isfinite(h[0]):
        st[S_EH], st[S_EH + 1], st[S_EHSET] = h[0], h[1], 1.0
    st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3] = qnormalize(q[0], q[1], q[2], q[3])
    for i in range(N):
        st[S_X + i] = 0.0 if i < 3 else x[i]
        for j in range(N):
            st[S_P + N * i + j] = 0.5 * (P[i, j] + P[j, i])
    st[S_INIT] = 1.0
    st[S_TINIT] = -np.inf
    sigma_points(
        st[S_X : S_X + N], st[S_P : S_P + N * N].reshape((N, N)), par[C_C],
        st[S_L : S_L + N * N].reshape((N, N)), st[S_SF : S_SF + NPTS * N].reshape((NPTS, N)),
    )  # fmt: skip


@jit
def rss_run_record(par, st, t, accel, mag, has_mag, gyro, has_gyro, rpm, has_rpm, out, q_rec, p_rec):
    """:func:`rss_run`, also recording after each sample the attitude ``q_rec (N, 4)`` and its
    3x3 error covariance ``p_rec (N, 3, 3)`` at the sample's time stamp (NaN before
    initialisation; :meth:`RssUKF.output_attitude`): the two passes of ``rss-rts``."""
    par, st, out = unmanaged(par), unmanaged(st), unmanaged(out)
    v = views(st)
    cd = v.Pr  # scratch: C(d), the lead's rotation matrix
    for i in range(t.shape[0]):
        _sample(par, st, v, i, t, accel, mag, has_mag, gyro, has_gyro, rpm, has_rpm, out)
        init = st[S_INIT] != 0.0
        if not init:
            q_rec[i, :] = np.nan
            p_rec[i, :, :] = np.nan
            continue
        if par[C_LEAD] == 0.0:
            for a in range(4):
                q_rec[i, a] = st[S_Q + a]
            for a in range(3):
                for b in range(3):
                    p_rec[i, a, b] = st[S_P + N * a + b]
            continue
        o0, o1, o2, o3 = st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3]
        l0, l1, l2, l3 = _lead(par, st)
        a0, a1, a2, a3 = qmul(o0, o1, o2, o3, l0, l1, l2, l3)
        q_rec[i, 0], q_rec[i, 1], q_rec[i, 2], q_rec[i, 3] = qnormalize(a0, a1, a2, a3)
        # C(d)'s columns, C(d) e_k
        cd[0, 0], cd[1, 0], cd[2, 0] = to_nav(l0, l1, l2, l3, 1.0, 0.0, 0.0)
        cd[0, 1], cd[1, 1], cd[2, 1] = to_nav(l0, l1, l2, l3, 0.0, 1.0, 0.0)
        cd[0, 2], cd[1, 2], cd[2, 2] = to_nav(l0, l1, l2, l3, 0.0, 0.0, 1.0)
        for a in range(3):  # C(d)^T P C(d)
            for b in range(3):
                acc = 0.0
                for k in range(3):
                    for m in range(3):
                        acc += cd[k, a] * st[S_P + N * k + m] * cd[m, b]
                p_rec[i, a, b] = acc


# -- the registered filter ------------------------------------------------------------------------
def rss_config(filt: RssUKF) -> np.ndarray:
    """The configuration vector of an :class:`RssUKF` (its params, config and stream options)."""
    p, c = filt.params, filt.config
    par = np.zeros(C_SIZE)
    par[C_G], par[C_GAPDT] = c.g_mps2, GAP_FACTOR * c.dt_s
    par[C_RADIUS], par[C_DELAY], par[C_MDELAY] = filt.radius_m, filt.delay_s, filt.mag_delay_s
    par[C_LEAD] = filt.lead_s
    par[C_MIDPOINT] = 1.0 if p.rate_midpoint else 0.0
    par[C_DIPB] = 1.0 if p.dip_from_budget else 0.0
    lim = filt._limits
    par[C_LIMA : C_LIMA + 3] = lim["accel_range_mps2"]  # per axis, x, y, z (tool axes)
    par[C_LIMM : C_LIMM + 3] = lim["mag_range_nT"]
    par[C_LIMW : C_LIMW + 3] = lim["gyro_range_rps"]
    par[C_WIE : C_WIE + 3] = filt._w_ie_n
    par[C_WM : C_WM + NPTS] = filt.points.Wm
    par[C_WC : C_WC + NPTS] = filt.points.Wc
    par[C_C] = filt.points.n + filt.points.lambda_
    par[C_USE_GYRO], par[C_USE_MAG] = float(p.use_gyro), float(p.use_mag)
    par[C_USE_VIB], par[C_USE_GATE] = float(p.use_vibration_state), float(p.use_gate)
    par[C_ALIGN], par[C_FTOL], par[C_DTOL] = p.align_s, p.field_tolerance, p.dip_tolerance_deg
    par[C_GN], par[C_BW], par[C_VSTD], par[C_VTAU] = (
        p.gyro_noise_rps, p.gyro_bias_walk_rps, p.vib_std_mps2, p.vib_tau_s
    )  # fmt: skip
    par[C_AVAR], par[C_MVAR] = p.accel_std_mps2**2, p.mag_std_nT**2
    par[C_P0A], par[C_P0B] = p.p0_attitude_rad, p.p0_gyro_bias_rps
    if filt._field_meta is not None:
        par[C_FIELD_ON] = 1.0
        par[C_FIELD : C_FIELD + 3] = np.asarray(filt._field_meta, dtype=float)
    if filt._noise_model is not None:
        par[C_NOISE_ON] = 1.0
        par[C_NP : C_NP + NP_SIZE] = noise_params(filt._noise_model)
    par[C_DECL] = c.declination_rad or 0.0
    par[C_VTHR], par[C_EWTHR] = c.vertical_threshold_rad, c.east_west_threshold
    par[C_CHI3], par[C_CHI6] = GATE_CHI2[3], GATE_CHI2[6]
    par[C_LEARN_S], par[C_DIP_AFTER] = p.field_learn_s, DIP_CHECK_AFTER_S
    par[C_HEADING], par[C_CHI4] = float(p.mag_heading_only), GATE_CHI2[4]
    par[C_GALIGN], par[C_RATEF] = p.gyro_align_s, filt._rate_factor
    par[C_ESTG], par[C_GNMAX] = float(filt._estimate_gravity), max(p.gravity_tau_s / c.dt_s, 1.0)
    par[C_ABIAS], par[C_P0X], par[C_ABWALK] = float(filt._accel_bias), filt._p0_third, p.accel_bias_walk_mps2
    par[C_VEL], par[C_AWHITE] = float(filt._velocity), p.accel_white_mps2
    par[C_RVEL] = p.velocity_std_mps**2 * 2.0 * p.velocity_tau_s / c.dt_s
    par[C_RREST] = p.rest_velocity_std_mps**2 * 2.0 * p.velocity_tau_s / c.dt_s
    par[C_RRATE], par[C_RACC] = np.deg2rad(p.rest_rate_dps), p.rest_accel_mps2
    par[C_RMIN], par[C_RALPHA] = p.rest_min_s, min(c.dt_s / p.rest_tau_s, 1.0)
    par[C_WTAU] = min(c.dt_s / p.accel_white_tau_s, 1.0) if p.accel_white_tau_s > 0.0 else 0.0
    par[C_BAON], par[C_BAWIN], par[C_BAP0] = float(filt._bias_est), p.accel_bias_window_s, filt._p0_bias
    par[C_BAR0] = (p.velocity_std_mps / p.accel_bias_window_s) ** 2
    par[C_BADET] = float(p.accel_bias_determined_only)
    par[C_BAINT] = float(p.accel_bias_velocity_integral)
    par[C_LAON], par[C_LAP0] = float(filt._lever_est), p.p0_lever_arm_m
    par[C_DT], par[C_MBON] = c.dt_s, float(filt._mag_bias_est)
    par[C_MBP0 : C_MBP0 + 5] = filt._p0_mb
    par[C_MBR0], par[C_MBWHITE] = p.mag_window_nT**2, filt._mag_white
    par[C_BSTATE], par[C_P0BW] = float(filt._bstate), filt._p0_mag_bias**2 + p.p0_field_nT**2
    par[C_BWWALK] = p.mag_bias_walk_nT**2
    par[C_GWTAU] = min(c.dt_s / p.gyro_white_tau_s, 1.0) if p.gyro_white_tau_s > 0.0 else 0.0
    par[C_EARTH] = float(p.earth_rate_state and filt._p0_earth > 0.0)
    par[C_P0E] = filt._p0_earth**2
    par[C_DISTK], par[C_FVAR] = p.disturbance_sigmas, filt._field_var
    n_sub = max(1, round(WALK_STEP_S / c.dt_s))
    par[C_WKON], par[C_WKSUB] = float(p.accel_walk_tau_s > 0.0), float(n_sub)
    par[C_WKK] = min(n_sub * c.dt_s / p.accel_walk_tau_s, 1.0) if p.accel_walk_tau_s > 0.0 else 0.0
    par[C_WKSPAN] = (WALK_LONG - WALK_SHORT) * n_sub * c.dt_s
    par[C_WKSTEP], par[C_WKMEM] = n_sub * c.dt_s, 2.0 * p.accel_walk_tau_s
    return par


#: the :class:`RssUKFParams` fields this kernel implements; a filter with any other field away
#: from its default (an option added to the oracle and not ported yet) runs the Python oracle
COMPILED_OPTIONS = frozenset(
    {
        "gyro_noise_rps", "gyro_bias_walk_rps", "vib_std_mps2", "vib_tau_s", "accel_std_mps2", "mag_std_nT",
        "p0_attitude_rad", "p0_gyro_bias_rps", "use_gyro", "use_mag", "use_vibration_state",
        "use_centripetal", "use_delay", "rate_midpoint", "dip_from_budget", "field_tolerance",
        "dip_tolerance_deg", "use_gate",
        "mag_heading_only", "align_s", "field_learn_s", "alpha", "beta", "kappa", "gyro_align_s",
        "reference_rate_hz", "scale_noise_with_rate", "gravity_tau_s", "use_accel_bias",
        "p0_accel_bias_mps2", "accel_bias_walk_mps2", "use_velocity_state", "velocity_std_mps",
        "velocity_tau_s", "accel_white_mps2", "rest_rate_dps", "rest_accel_mps2", "rest_min_s",
        "rest_tau_s", "rest_velocity_std_mps", "accel_white_tau_s", "velocity_estimates_gravity",
        "estimate_accel_bias", "accel_bias_window_s", "accel_bias_determined_only", "estimate_lever_arm",
        "accel_bias_velocity_integral",
        "p0_lever_arm_m", "estimate_mag_bias", "p0_mag_bias_nT", "p0_field_nT", "mag_window_nT",
        "mag_white_nT", "mag_bias_state", "mag_bias_walk_nT", "gyro_white_tau_s", "earth_rate_state",
        "disturbance_sigmas", "accel_walk_tau_s",
    }
)  # fmt: skip


#: :class:`Calibration`'s fields and the state slots that hold them: ``(field, slot, shape, kind)``,
#: kind ``float``, ``int`` or ``bool``; an optional array's "set" flag slot in :data:`CAL_SET_SLOTS`
CAL_SLOTS = (
    ("started", S_CALON, (), bool),
    ("accel_bias", S_BA, (3,), float), ("accel_bias_used", S_BAU, (3,), float),
    ("accel_bias_cov", S_PBA, (3, 3), float), ("accel_bias_noise", S_BAR, (), float),
    ("accel_bias_windows", S_BAW, (), int), ("accel_bias_mean_dcm", S_BAMDCM, (3, 3), float),
    ("lever_arm", S_LAR, (3,), float), ("lever_arm_used", S_LAU, (3,), float),
    ("lever_arm_cov", S_LAP, (3, 3), float), ("lever_arm_noise", S_LARR, (3,), float),
    ("lever_arm_windows", S_LAW, (), int),
    ("mag_bias", S_MBX, (5,), float), ("mag_bias_used", S_MBU, (3,), float),
    ("mag_bias_cov", S_MBP, (5, 5), float), ("mag_bias_reference", S_MBREF, (3,), float),
    ("mag_bias_noise", S_MBRR, (3,), float), ("mag_bias_windows", S_MBW, (), int),
    ("accel_white_ms", S_WMS, (), float), ("accel_white_n", S_WN, (), int),
    ("gyro_white_ms", S_GWMS, (3,), float), ("gyro_white_n", S_GWN, (), int),
    ("walk_ms", S_WKMS, (), float), ("walk_var", S_WKVAR, (), float), ("walk_n", S_WKN, (), int),
)  # fmt: skip
CAL_SET_SLOTS = {"accel_bias_mean_dcm": S_BAMSET, "mag_bias_reference": S_MBREFSET}


def read_calibration(st: np.ndarray) -> Calibration:
    """The :class:`Calibration` a state vector holds (``RssUKF.calibration``)."""
    values = {}
    for name, slot, shape, kind in CAL_SLOTS:
        size = int(np.prod(shape))
        if name in CAL_SET_SLOTS and st[CAL_SET_SLOTS[name]] == 0.0:
            values[name] = None
        elif shape:
            values[name] = st[slot : slot + size].reshape(shape).copy()
        else:
            values[name] = kind(st[slot])
    return Calibration(**values)


def write_calibration(st: np.ndarray, c: Calibration) -> None:
    """Put calibration ``c`` into a state vector (``RssUKF._set_calibration``)."""
    for name, slot, shape, _ in CAL_SLOTS:
        value = getattr(c, name)
        if name in CAL_SET_SLOTS:
            st[CAL_SET_SLOTS[name]] = 0.0 if value is None else 1.0
            if value is None:
                continue
        st[slot : slot + int(np.prod(shape))] = np.ravel(value)
    # the velocity integral starts again, as the oracle's: its first velocity unknown
    st[S_BAD] = 0.0
    st[S_BAPBC : S_BAPBC + 3] = 0.0
    st[S_BAPCC] = st[S_BAR] if st[S_BAW] != 0.0 else 0.0
    st[S_BATPSET] = st[S_BABROKEN] = 0.0


class FastRssUKF(RssUKF):
    """``rss-ukf`` compiled: :class:`RssUKF`'s results to round-off, every option included.

    The oracle's Python attributes (``ukf``, ``q``...) are built but not advanced; the filter's
    state is :attr:`state` (layout in this module); ``start_from`` and :meth:`run_recording` are
    what ``rss-rts`` runs its two passes with. :attr:`compiled` is False (and every call runs the oracle) when
    the parameters set an option outside :data:`COMPILED_OPTIONS`.
    """

    def __init__(self, config, params=None) -> None:
        super().__init__(config, params)
        self.compiled = not uncompiled_options(self.params, COMPILED_OPTIONS)
        self.par = rss_config(self)
        self.state = np.zeros(S_SIZE)
        self._row = np.zeros((1, O_SIZE))
        self._t1 = np.zeros(1)
        self._a1 = np.zeros((1, 3))
        self._m1 = np.zeros((1, 3))
        self._g1 = np.zeros((1, 3))
        self._r1 = np.zeros(1)
        self.reset()

    def _reset(self) -> None:
        super()._reset()
        if hasattr(self, "state"):
            rss_reset(self.par, self.state)

    @property
    def initialised(self) -> bool:
        return bool(self.state[S_INIT]) if self.compiled else super().initialised

    def start_from(
        self, q_nb, x, P, earth_free: bool = False, earth_direction=None, heading: bool = True,
        calibration: Calibration | None = None,
    ) -> None:  # fmt: skip
        if not self.compiled:
            super().start_from(q_nb, x, P, earth_free, earth_direction, heading, calibration)
            return
        check_warm_start(x, P, N)
        q = np.asarray(q_nb, dtype=float)
        x, P = np.asarray(x, dtype=float), np.asarray(P, dtype=float)
        h = np.full(2, np.nan) if earth_direction is None else np.asarray(earth_direction, dtype=float)[:2]
        h = np.ascontiguousarray(h)
        rss_start_from(self.par, self.state, q, x, P, bool(earth_free), h, bool(heading))
        if calibration is not None:
            write_calibration(self.state, calibration)

    @property
    def calibration(self) -> Calibration:
        return read_calibration(self.state) if self.compiled else super().calibration

    @property
    def earth_free(self) -> bool:
        return bool(self.state[S_EFREE]) if self.compiled else super().earth_free

    @property
    def heading_known(self) -> bool:
        return bool(self.state[S_HEADING]) if self.compiled else super().heading_known

    @property
    def earth_direction(self):
        if not self.compiled:
            return super().earth_direction
        st = self.state
        if st[S_EFREE] == 0.0 or st[S_EHSET] == 0.0:
            return None
        return np.array([st[S_EH], st[S_EH + 1], 0.0])

    @property
    def nominal(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, x, P)``: the attitude, error state and covariance now (copies)."""
        if not self.compiled:
            return self.q.copy(), self.ukf.x.copy(), self.ukf.P.copy()
        st = self.state
        return st[S_Q : S_Q + 4].copy(), st[S_X : S_X + N].copy(), st[S_P : S_P + N * N].reshape(N, N).copy()

    @property
    def learnt(self) -> tuple[np.ndarray | None, float]:
        """``(field_ned_nT, g_mps2)``: the reference field now (None: none yet) and gravity."""
        if not self.compiled:
            return (None if self._b_n is None else self._b_n.copy()), float(self._g_n[2])
        st = self.state
        field = st[S_BN : S_BN + 3].copy() if st[S_BNSET] != 0.0 else None
        return field, float(st[S_G])

    @property
    def accel_bias(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.compiled:
            return super().accel_bias
        st = self.state
        return st[S_BA : S_BA + 3].copy(), st[S_PBA : S_PBA + 9].reshape(3, 3).copy()

    @property
    def mag_bias(self) -> tuple[np.ndarray, np.ndarray]:
        """``(estimate, covariance)``: the hard-iron estimate's five states (the hard iron, nT, tool
        frame, and the reference field's vertical and horizontal errors) and their 5x5 covariance
        now (zero and the prior where it is not estimated: :meth:`RssUKF._update_mag_bias`)."""
        if not self.compiled:
            return self._m_est.copy(), self._P_m.copy()
        st = self.state
        return st[S_MBX : S_MBX + 5].copy(), st[S_MBP : S_MBP + 25].reshape(5, 5).copy()

    def run_recording(self, stream: SensorStream) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Continue over ``stream``: ``(rows (N, 15), q (N, 4), P_att (N, 3, 3))``, the attitude
        and its error covariance after each sample (NaN before initialisation)."""
        n = len(stream)
        rows, q, p = np.empty((n, O_SIZE)), np.empty((n, 4)), np.empty((n, 3, 3))
        if not self.compiled:
            for i, frame in enumerate(stream.frames()):
                estimate_to_row(super()._step(frame), rows[i])
                ok = super().initialised
                q[i], p[i] = self.output_attitude() if ok else (np.nan, np.nan)
            return rows, q, p
        t, accel, mag, has_mag, rpm, has_rpm, gyro, has_gyro = stream_arrays(stream)
        rss_run_record(self.par, self.state, t, accel, mag, has_mag, gyro, has_gyro, rpm, has_rpm, rows, q, p)
        return rows, q, p

    def _step(self, frame: SensorFrame):
        if not self.compiled:
            return super()._step(frame)
        self._t1[0] = frame.t_s
        self._a1[0] = frame.accel_mps2
        has_mag, has_gyro = frame.mag_nT is not None, frame.gyro_rps is not None
        has_rpm = frame.rpm is not None
        if has_mag:
            self._m1[0] = frame.mag_nT
        if has_gyro:
            self._g1[0] = frame.gyro_rps
        if has_rpm:
            self._r1[0] = frame.rpm
        rss_run(
            self.par, self.state, self._t1, self._a1, self._m1, has_mag, self._g1, has_gyro, self._r1,
            has_rpm, self._row,
        )  # fmt: skip
        return row_to_estimate(self._row[0])

    def _run_into(self, stream: SensorStream, rows: np.ndarray) -> None:
        """Continue from the current state over ``stream``, writing ``(N, 15)`` output rows."""
        if not self.compiled:
            for i, frame in enumerate(stream.frames()):
                estimate_to_row(super()._step(frame), rows[i])
            return
        t, accel, mag, has_mag, rpm, has_rpm, gyro, has_gyro = stream_arrays(stream)
        rss_run(self.par, self.state, t, accel, mag, has_mag, gyro, has_gyro, rpm, has_rpm, rows)

    def _run(self, stream: SensorStream):
        if not self.compiled:
            return super()._run(stream)
        rows = np.empty((len(stream), O_SIZE))
        self._run_into(stream, rows)
        return rows_to_stream(rows, {"filter": self.name, "north": self.north})
