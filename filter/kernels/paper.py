"""Compiled ``paper-ukf`` and ``white-ukf``: the paper's 4-state quaternion UKF in one numba kernel.

The model, the tuning and every branch are those of :class:`rssbench.filter.paper_ukf.PaperUKF`,
which stays as the plain-Python oracle (the tests hold this kernel to it to 1e-12). The filter's
whole memory is one float64 vector (``state``, layout below: the UKF's ``x, P`` and sigma points,
the noise model's recursion, the flags, and the scratch space of a step), its configuration another
(``par``). :func:`paper_run` loops over samples inside compiled code; ``step`` of the registered
filter calls the same function on one sample, so offline and live share one code path and
``run`` is exactly repeated ``step``. :mod:`rssbench.filter.kernels.batch` runs the same function over many
streams at once.

Per sample (eqs. 10-12): ``w_b = T(q) w_ie``, ``F = I + dt A(w_b) / 2``; the predicted points are
``F X_i``, the unscented mean and covariance (plus ``Q``) are the prediction; the update predicts
the accelerometer ``H(X_i) + P(k)`` on the same points (the paper's reuse, or redrawn), forms
``S``, ``Pxz``, ``K = Pxz S^-1``, and corrects ``x``, ``P``; ``x`` is renormalised. The output is
the survey of ``H`` on the normalised sigma points of ``x, P`` with the last magnetometer sample
(centre point: the estimate; the spread: its 1-sigma). Without a magnetometer the azimuth is
unknown, as in the oracle: flagged ``NO_MAGNETOMETER``, the placeholder 0, sigma pi.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from rssbench.filter.interface.base import AttitudeEstimate, AttitudeStream
from rssbench.filter.kernels.core import (
    NP_SIZE,
    NS_SIZE,
    cross_cov,
    diff_angle,
    gravity_body,
    jit,
    jit_inline,
    kalman_update,
    noise_params,
    noise_step,
    qnormalize,
    sigma_points,
    slot_layout,
    survey_to_quat,
    to_body,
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
from rssbench.filter.paper_ukf import PaperUKF, WhiteUKF
from rssbench.sim.stream import SensorFrame, SensorStream

MISSING, NEAR_VERTICAL, AZI_ILL, NO_MAG = 1, 2, 4, 8

# -- configuration vector -------------------------------------------------------------------------
(C_G, C_Q, C_R, C_P0, C_C, C_REDRAW, C_NOISE) = range(7)
(C_INIT, C_INC0, C_AZI0, C_DECL_ON, C_DECL, C_VTHR, C_EWTHR) = range(7, 14)
C_WM, C_WC, C_WIE = 14, 23, 32
C_NP = 35
C_SIZE = C_NP + NP_SIZE


_S, S_SIZE = slot_layout(
    [
        ("x", 4), ("P", 16), ("sf", 36), ("t_prev", 1), ("init", 1), ("has_mag", 1), ("mag", 3),
        ("pk", 3), ("noise", NS_SIZE),
        # scratch of one step
        ("sig", 36), ("L", 16), ("sh", 27), ("zp", 3), ("S", 9), ("pxz", 12), ("K", 12), ("KS", 12),
        ("Ls", 9), ("r", 36), ("F", 16), ("y", 3),
    ]
)  # fmt: skip
S_X, S_P, S_SF, S_TPREV, S_INIT, S_HASMAG, S_MAG, S_PK, S_NOISE = (
    _S[k] for k in ("x", "P", "sf", "t_prev", "init", "has_mag", "mag", "pk", "noise")
)
S_SIG, S_L, S_SH, S_ZP, S_SS, S_PXZ, S_K, S_KS, S_LS, S_R, S_F, S_Y = (
    _S[k] for k in ("sig", "L", "sh", "zp", "S", "pxz", "K", "KS", "Ls", "r", "F", "y")
)

#: the state vector's parts as arrays (views into it), made once per :func:`paper_run` call: a
#: ``reshape`` costs a C call and two atomic reference counts, which made up half of a step's time
#: (and contended between threads in a batch) when the step made its own views
Views = namedtuple("Views", "x P sf sig L sh zp S pxz K KS Ls r4 r3 F y pk noise")


@jit
def views(st: np.ndarray) -> Views:
    """The :class:`Views` of the state vector ``st``."""
    return Views(
        st[S_X : S_X + 4], st[S_P : S_P + 16].reshape((4, 4)), st[S_SF : S_SF + 36].reshape((9, 4)),
        st[S_SIG : S_SIG + 36].reshape((9, 4)), st[S_L : S_L + 16].reshape((4, 4)),
        st[S_SH : S_SH + 27].reshape((9, 3)), st[S_ZP : S_ZP + 3], st[S_SS : S_SS + 9].reshape((3, 3)),
        st[S_PXZ : S_PXZ + 12].reshape((4, 3)), st[S_K : S_K + 12].reshape((4, 3)),
        st[S_KS : S_KS + 12].reshape((4, 3)), st[S_LS : S_LS + 9].reshape((3, 3)),
        st[S_R : S_R + 36].reshape((9, 4)), st[S_R : S_R + 27].reshape((9, 3)),
        st[S_F : S_F + 16].reshape((4, 4)), st[S_Y : S_Y + 3],
        st[S_PK : S_PK + 3], st[S_NOISE : S_NOISE + NS_SIZE],
    )  # fmt: skip


@jit
def paper_reset(par: np.ndarray, st: np.ndarray) -> None:
    """:meth:`PaperUKF.reset`: ``x = [1, 0, 0, 0]``, ``P = p0^2 I``, the rest before its first sample."""
    for i in range(S_SIZE):
        st[i] = 0.0
    st[S_X] = 1.0
    for i in range(4):
        st[S_P + 5 * i] = par[C_P0]
    st[S_TPREV] = np.nan


@jit
def _survey_point(g0, g1, g2, has_mag, ya, xa, b0, b1, b2, par):
    """Survey of the centre point: ``(inc, azi, gtf, tf, quality)`` as
    :func:`rssbench.filter.geometry.survey.survey`, with ``ya, xa`` the arguments of the magnetic
    azimuth's ``atan2`` (:func:`_azimuth_yx`); the magnetic toolface only where it is used (near
    vertical)."""
    inc = math.atan2(math.hypot(g0, g1), g2)
    gtf = turn_angle(math.atan2(g1, -g0))
    q = 0
    near_vertical = inc < par[C_VTHR]
    if near_vertical:
        q |= NEAR_VERTICAL | AZI_ILL
    if not has_mag:
        return inc, 0.0, gtf, gtf, q | NO_MAG  # azimuth unknown: the placeholder 0 (sigma pi)
    decl = par[C_DECL] if par[C_DECL_ON] != 0.0 else 0.0
    azi_mag = turn_angle(math.atan2(ya, xa))
    if abs(math.sin(inc) * math.sin(azi_mag)) >= par[C_EWTHR]:
        q |= AZI_ILL
    azi = turn_angle(azi_mag + decl)
    tf = _mtf(par, b0, b1, b2) if near_vertical else gtf
    return inc, azi, gtf, tf, q


@jit_inline
def _azimuth_yx(g0, g1, g2, b0, b1, b2):
    """The two arguments of the magnetic azimuth's ``atan2`` (eq. 13 in ``survey``)."""
    gg = g0 * g0 + g1 * g1 + g2 * g2
    gdotb = g0 * b0 + g1 * b1 + g2 * b2
    return math.sqrt(gg) * (g0 * b1 - g1 * b0), b2 * gg - g2 * gdotb


@jit_inline
def centre_point(par, s0, s1, s2, s3, has_mag, b0, b1, b2):
    """The survey of the centre sigma point ``s``: ``(inc, azi, gtf, tf, quality)``, its gravity
    ``f`` and the terms the other points are differenced against (``rho = |f_xy|`` and the
    azimuth's ``atan2`` arguments)."""
    n0, n1, n2, n3 = qnormalize(s0, s1, s2, s3)
    f0, f1, f2 = gravity_body(n0, n1, n2, n3, par[C_G])
    ya, xa = _azimuth_yx(f0, f1, f2, b0, b1, b2)
    inc, azi, gtf, tf, q = _survey_point(f0, f1, f2, has_mag, ya, xa, b0, b1, b2, par)
    return inc, azi, gtf, tf, q, f0, f1, f2, math.hypot(f0, f1), ya, xa


@jit_inline
def _mtf(par, b0, b1, b2):
    """The magnetic toolface of the field ``b`` (with the declination where one is set)."""
    decl = par[C_DECL] if par[C_DECL_ON] != 0.0 else 0.0
    return turn_angle(turn_angle(math.atan2(-b1, b0)) + decl)


@jit_inline
def point_args(g, s0, s1, s2, s3, f0, f1, f2, rho0, ya0, xa0, b0, b1, b2):
    """For the sigma point ``s``: the ``(y, x)`` of its inclination, gravity toolface and
    azimuth differences to the centre point (``a - b = atan2(y_a x_b - x_a y_b, x_a x_b + y_a y_b)``
    for ``a = atan2(y_a, x_a)``), and its gravity's ``x, y`` (``g``: gravity; scalars only, so
    that the lane loop that inlines it has no array to count references to)."""
    n0, n1, n2, n3 = qnormalize(s0, s1, s2, s3)
    g0, g1, g2 = gravity_body(n0, n1, n2, n3, g)
    rho = math.sqrt(g0 * g0 + g1 * g1)
    ya, xa = _azimuth_yx(g0, g1, g2, b0, b1, b2)
    return (
        rho * f2 - g2 * rho0, g2 * f2 + rho * rho0,
        g0 * f1 - g1 * f0, g0 * f0 + g1 * f1,
        ya * xa0 - xa * ya0, xa * xa0 + ya * ya0,
        g0, g1,
    )  # fmt: skip


@jit_inline
def tf_diff(par, has_mag, inc0, tf0, d_inc, d_gtf, g0, g1, b0, b1, b2):
    """A point's toolface difference to the centre's: the gravity toolface's, zero where both
    are near vertical (both magnetic), the explicit difference where only one is."""
    if not has_mag:
        return d_gtf
    vthr = par[C_VTHR]
    nv0, nv = inc0 < vthr, inc0 + d_inc < vthr
    if nv == nv0:
        return 0.0 if nv else d_gtf
    tf = _mtf(par, b0, b1, b2) if nv else turn_angle(math.atan2(g1, -g0))
    return wrap_pi(tf - tf0)


@jit
def write_row(out, t, quality, has_mag, inc, azi, gtf, tf, q, f0, f1, f2, s_inc, s_azi, s_tf):
    """One output row from the centre point's survey and the weighted sums of squared differences."""
    out[O_T] = t
    qa, qb, qc, qd = survey_to_quat(azi if has_mag else 0.0, inc, gtf)
    out[O_Q], out[O_Q + 1], out[O_Q + 2], out[O_Q + 3] = qa, qb, qc, qd
    out[O_INC], out[O_AZI], out[O_TF] = inc, azi, tf
    out[O_SINC] = _root(s_inc)
    out[O_SAZI] = _root(s_azi) if has_mag else math.pi  # no magnetometer: azimuth unknown
    out[O_STF] = _root(s_tf)
    out[O_ACC], out[O_ACC + 1], out[O_ACC + 2] = f0, f1, f2
    out[O_QUAL] = float(quality | q)


@jit
def survey_points(par, sig, has_mag, b0, b1, b2, t, quality, out):
    """The output row from the sigma points ``sig (9, 4)`` with ``b`` the last magnetometer
    sample: the survey of the centre point and the 1-sigma spreads
    ``sqrt(sum_i Wc_i wrap(a_i - a_0)^2)`` of the points.

    The centre point is surveyed as :func:`_survey_point` (libm ``atan2``). The other eight
    enter only through their difference to it, which is taken directly as one angle
    (:func:`point_args`) with :func:`diff_angle` (a short series for the sub-milliradian
    differences the points have, exact to round-off): the oracle takes two ``atan2`` and a
    ``mod`` per angle and point, 27 C calls that were half the step. Both are the same to
    round-off (the tests hold the kernel to the oracle); the direct difference is if anything the
    more accurate, as it does not subtract two rounded angles. A point's toolface is the magnetic
    one where that point is near vertical, as in the oracle; the test uses
    ``inc_0 + (inc_i - inc_0)``, which can differ from the oracle's own ``inc_i`` only within an
    ulp of the threshold. :func:`rssbench.filter.kernels.paper_batch.survey_lanes` is this function
    over many streams, from the same pieces.
    """
    Wc = par[C_WC : C_WC + 9]
    inc0, azi0, gtf0, tf0, q0, f0, f1, f2, rho0, ya0, xa0 = centre_point(
        par, sig[0, 0], sig[0, 1], sig[0, 2], sig[0, 3], has_mag, b0, b1, b2
    )
    s_inc = s_azi = s_tf = 0.0
    for i in range(1, 9):
        yi, xi, yg, xg, yz, xz, g0, g1 = point_args(
            par[C_G], sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 3], f0, f1, f2, rho0, ya0, xa0, b0, b1, b2
        )
        d_inc = diff_angle(yi, xi)
        d_tf = tf_diff(par, has_mag, inc0, tf0, d_inc, diff_angle(yg, xg), g0, g1, b0, b1, b2)
        w = Wc[i]
        s_inc += w * (d_inc * d_inc)
        s_tf += w * (d_tf * d_tf)
        if has_mag:
            d_azi = diff_angle(yz, xz)
            s_azi += w * (d_azi * d_azi)
    write_row(out, t, quality, has_mag, inc0, azi0, gtf0, tf0, q0, f0, f1, f2, s_inc, s_azi, s_tf)


@jit
def _root(s):
    """``sqrt(max(s, 0))``, NaN kept."""
    return math.sqrt(s) if s > 0.0 else (0.0 if s == s else s)


@jit
def _estimate(par, st, v, t, quality, out):
    """The output row: :func:`survey_points` of the sigma points of ``x, P``."""
    sigma_points(v.x, v.P, par[C_C], v.L, v.sig)
    has_mag = st[S_HASMAG] != 0.0
    survey_points(par, v.sig, has_mag, st[S_MAG], st[S_MAG + 1], st[S_MAG + 2], t, quality, out)


@jit
def _initialise(par, st, v, a0, a1, a2, mag_ok, b0, b1, b2):
    """The tracking transformation: survey the raw sample (magnetic north), to a quaternion."""
    inc = math.atan2(math.hypot(a0, a1), a2)
    gtf = turn_angle(math.atan2(a1, -a0))
    azi = 0.0
    if mag_ok:
        gg = a0 * a0 + a1 * a1 + a2 * a2
        gdotb = a0 * b0 + a1 * b1 + a2 * b2
        azi = turn_angle(math.atan2(math.sqrt(gg) * (a0 * b1 - a1 * b0), b2 * gg - a2 * gdotb))
    if par[C_INIT] != 0.0:
        inc = par[C_INC0]
        azi = par[C_AZI0] - (par[C_DECL] if par[C_DECL_ON] != 0.0 else 0.0)
    q0, q1, q2, q3 = survey_to_quat(azi, inc, gtf)
    st[S_X], st[S_X + 1], st[S_X + 2], st[S_X + 3] = q0, q1, q2, q3
    st[S_INIT] = 1.0
    sigma_points(v.x, v.P, par[C_C], v.L, v.sf)


@jit
def _predict(par, v, dt):
    x, P, sf, sig, L, r, F = v.x, v.P, v.sf, v.sig, v.L, v.r4, v.F
    w0, w1, w2 = to_body(x[0], x[1], x[2], x[3], par[C_WIE], par[C_WIE + 1], par[C_WIE + 2])
    # F = I + dt A(w) / 2, A of eq. (10)
    h = 0.5 * dt
    F[0, 0], F[0, 1], F[0, 2], F[0, 3] = 1.0, -w0 * h, -w1 * h, -w2 * h
    F[1, 0], F[1, 1], F[1, 2], F[1, 3] = w0 * h, 1.0, w2 * h, -w1 * h
    F[2, 0], F[2, 1], F[2, 2], F[2, 3] = w1 * h, -w2 * h, 1.0, w0 * h
    F[3, 0], F[3, 1], F[3, 2], F[3, 3] = w2 * h, w1 * h, -w0 * h, 1.0
    sigma_points(x, P, par[C_C], L, sig)
    for i in range(9):
        for a in range(4):
            acc = 0.0
            for b in range(4):
                acc += sig[i, b] * F[a, b]
            sf[i, a] = acc
    ut_mean(sf, par[C_WM : C_WM + 9], 4, x)
    ut_cov(sf, x, par[C_WC : C_WC + 9], 4, r, P)
    for i in range(4):
        P[i, i] += par[C_Q]
    if par[C_REDRAW] != 0.0:
        sigma_points(x, P, par[C_C], L, sf)


@jit
def _update(par, v, a0, a1, a2):
    x, P, sf, sh, zp, S, pxz = v.x, v.P, v.sf, v.sh, v.zp, v.S, v.pxz
    K, KS, Ls, r, y = v.K, v.KS, v.Ls, v.r3, v.y
    Wm, Wc = par[C_WM : C_WM + 9], par[C_WC : C_WC + 9]
    g = par[C_G]
    p0, p1, p2 = v.pk[0], v.pk[1], v.pk[2]
    for i in range(9):
        h0, h1, h2 = gravity_body(sf[i, 0], sf[i, 1], sf[i, 2], sf[i, 3], g)
        sh[i, 0], sh[i, 1], sh[i, 2] = h0 + p0, h1 + p1, h2 + p2
    ut_mean(sh, Wm, 3, zp)
    ut_cov(sh, zp, Wc, 3, r, S)
    for i in range(3):
        S[i, i] += par[C_R]
    cross_cov(sf, x, sh, zp, Wc, 3, pxz)
    y[0], y[1], y[2] = a0 - zp[0], a1 - zp[1], a2 - zp[2]
    kalman_update(x, P, S, pxz, y, 3, Ls, K, KS)
    x[0], x[1], x[2], x[3] = qnormalize(x[0], x[1], x[2], x[3])


@jit
def paper_step(par, st, v, t, a0, a1, a2, has_mag, b0, b1, b2, rpm, out):
    """One sample of :meth:`PaperUKF.step` (``rpm`` NaN: none); writes one output row.
    ``v``: :func:`views` of ``st``."""
    accel_ok = math.isfinite(a0) and math.isfinite(a1) and math.isfinite(a2)
    mag_ok = has_mag and math.isfinite(b0) and math.isfinite(b1) and math.isfinite(b2)
    quality = 0 if accel_ok and (not has_mag or mag_ok) else MISSING
    pk = v.pk
    if par[C_NOISE] != 0.0 and math.isfinite(rpm):
        noise_step(par[C_NP : C_NP + NP_SIZE], v.noise, t, rpm, pk)
    else:
        pk[0] = pk[1] = pk[2] = 0.0
    if st[S_INIT] == 0.0:
        if accel_ok:
            _initialise(par, st, v, a0, a1, a2, mag_ok, b0, b1, b2)
    else:
        _predict(par, v, t - st[S_TPREV])
    if st[S_INIT] != 0.0 and accel_ok:
        _update(par, v, a0, a1, a2)
    st[S_TPREV] = t
    if mag_ok:
        st[S_MAG], st[S_MAG + 1], st[S_MAG + 2] = b0, b1, b2
        st[S_HASMAG] = 1.0
    if st[S_INIT] == 0.0:
        for k in range(O_SIZE):
            out[k] = np.nan
        out[O_T] = t
        out[O_QUAL] = float(quality | (0 if st[S_HASMAG] != 0.0 else NO_MAG))
        return
    _estimate(par, st, v, t, quality, out)


@jit
def paper_run(par, st, t, accel, mag, has_mag, rpm, has_rpm, out):
    """:func:`paper_step` over every sample of a stream (``mag``/``rpm`` ignored where absent)."""
    par, st, out = unmanaged(par), unmanaged(st), unmanaged(out)
    v = views(st)
    for i in range(t.shape[0]):
        if has_mag:
            b0, b1, b2 = mag[i, 0], mag[i, 1], mag[i, 2]
        else:
            b0 = b1 = b2 = np.nan
        r = rpm[i] if has_rpm else np.nan
        paper_step(par, st, v, t[i], accel[i, 0], accel[i, 1], accel[i, 2], has_mag, b0, b1, b2, r, out[i])


# -- the registered filters -----------------------------------------------------------------------
def paper_config(filt: PaperUKF) -> np.ndarray:
    """The configuration vector of a :class:`PaperUKF` (its params, config, noise model)."""
    p, c = filt.params, filt.config
    par = np.zeros(C_SIZE)
    par[C_G] = c.g_mps2
    par[C_Q], par[C_R], par[C_P0] = p.q_std**2, p.r_std_mps2**2, p.p0_std**2
    par[C_C] = filt.points.n + filt.points.lambda_
    par[C_REDRAW] = float(p.redraw)
    par[C_NOISE] = float(p.use_noise_model)
    if p.initial_inc_azi_rad is not None:
        par[C_INIT] = 1.0
        par[C_INC0], par[C_AZI0] = p.initial_inc_azi_rad
    if c.declination_rad is not None:
        par[C_DECL_ON], par[C_DECL] = 1.0, c.declination_rad
    par[C_VTHR], par[C_EWTHR] = c.vertical_threshold_rad, c.east_west_threshold
    par[C_WM : C_WM + 9] = filt.points.Wm
    par[C_WC : C_WC + 9] = filt.points.Wc
    par[C_WIE : C_WIE + 3] = filt._w_ie_n
    par[C_NP:] = noise_params(filt._noise)
    return par


#: the :class:`PaperUKFParams` fields this kernel implements (any other away from its default:
#: the filter runs its Python oracle)
COMPILED_OPTIONS = frozenset(
    {"alpha", "beta", "kappa", "q_std", "r_std_mps2", "p0_std", "use_noise_model", "redraw"}
    | {"initial_inc_azi_rad"}
)


class _FastPaperMixin:
    """``reset``, ``step`` and ``run`` of a :class:`PaperUKF` through the compiled kernel.

    The Python attributes of the oracle (``ukf``, ``points``...) are left as built and not
    advanced; the filter's state is :attr:`state` (layout in this module). :attr:`compiled` is
    False (every call runs the oracle) when the parameters set an option outside
    :data:`COMPILED_OPTIONS`.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.compiled = not uncompiled_options(self.params, COMPILED_OPTIONS)
        self.par = paper_config(self)
        self.state = np.zeros(S_SIZE)
        self._row = np.zeros((1, O_SIZE))
        self._t1 = np.zeros(1)
        self._a1 = np.zeros((1, 3))
        self._m1 = np.zeros((1, 3))
        self._r1 = np.zeros(1)
        self.reset()

    def _reset(self) -> None:
        super()._reset()
        if hasattr(self, "state"):
            paper_reset(self.par, self.state)

    def _step(self, frame: SensorFrame) -> AttitudeEstimate:
        if not self.compiled:
            return super()._step(frame)
        self._t1[0] = frame.t_s
        self._a1[0] = frame.accel_mps2
        has_mag = frame.mag_nT is not None
        if has_mag:
            self._m1[0] = frame.mag_nT
        has_rpm = frame.rpm is not None
        if has_rpm:
            self._r1[0] = frame.rpm
        paper_run(self.par, self.state, self._t1, self._a1, self._m1, has_mag, self._r1, has_rpm, self._row)
        return row_to_estimate(self._row[0])

    def _run_into(self, stream: SensorStream, rows: np.ndarray) -> None:
        """Continue from the current state over ``stream``, writing ``(N, 15)`` output rows."""
        if not self.compiled:
            for i, frame in enumerate(stream.frames()):
                estimate_to_row(super()._step(frame), rows[i])
            return
        t, accel, mag, has_mag, rpm, has_rpm, _, _ = stream_arrays(stream)
        paper_run(self.par, self.state, t, accel, mag, has_mag, rpm, has_rpm, rows)

    def _run(self, stream: SensorStream) -> AttitudeStream:
        if not self.compiled:
            return super()._run(stream)
        rows = np.empty((len(stream), O_SIZE))
        self._run_into(stream, rows)
        return rows_to_stream(rows, {"filter": self.name, "north": self.north})


class FastPaperUKF(_FastPaperMixin, PaperUKF):
    """``paper-ukf`` compiled: :class:`PaperUKF`'s results to round-off, about 100x faster."""


class FastWhiteUKF(_FastPaperMixin, WhiteUKF):
    """``white-ukf`` compiled (:class:`WhiteUKF`: the paper's UKF without its noise model)."""
