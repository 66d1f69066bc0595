"""``paper-ukf`` and ``white-ukf`` over many streams at once: the lanes of one SIMD kernel.

A Monte Carlo study runs the same filter on ``K`` independent streams. Run one after another,
each step of the 4-state UKF is a few hundred dependent floating-point operations on 4 x 4
matrices: too short for SIMD and latency-bound. Here the ``K`` filters advance together, one
sample at a time, and every matrix operation of the predict and update runs over all lanes
(:mod:`rssbench.filter.kernels.lanes`), so the compiler vectorises across streams.

Each lane's state is the single-stream kernel's own state vector (:mod:`rssbench.filter.kernels.paper`,
one row of ``sts (K, S_SIZE)``); per sample a lane is

- **regular** (initialised, with a finite accelerometer sample): its ``x, P`` are gathered into
  the lane arrays, predicted and updated there with the lane forms of the scalar functions (the
  same operations in the same order), scattered back, and its output row comes from
  :func:`survey_lanes`, which is :func:`fast_paper.survey_points` built from the same pieces
  (``centre_point``, ``point_args``, ``small_angle``, ``tf_diff``, ``write_row``) with the
  eight points' differences taken over all lanes at once;
- **anything else** (before the first usable sample, a missing sample): it takes the
  single-stream :func:`fast_paper.paper_step` on its own state vector, and its lane of the lane
  arrays gets harmless inputs (``dt = 0``, zero acceleration) whose results are dropped.

So every lane is bit for bit ``paper_run`` of its stream alone (tested on streams with every kind
of bad input), and the first sample or a dropout costs only that lane a scalar step.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from rssbench.filter.kernels.core import (
    NP_SIZE,
    NS_SIZE,
    diff_angle,
    gravity_body,
    jit,
    noise_step,
    qnormalize,
    small_angle,
    small_angle_ok,
    to_body,
    unmanaged,
)
from rssbench.filter.kernels.lanes import (
    cross_cov_lanes,
    kalman_update_lanes,
    sigma_points_lanes,
    ut_cov_lanes,
    ut_mean_lanes,
)
from rssbench.filter.kernels.paper import (
    C_C,
    C_G,
    C_NOISE,
    C_NP,
    C_Q,
    C_R,
    C_REDRAW,
    C_VTHR,
    C_WC,
    C_WIE,
    C_WM,
    MISSING,
    S_HASMAG,
    S_INIT,
    S_MAG,
    S_NOISE,
    S_P,
    S_PK,
    S_TPREV,
    S_X,
    centre_point,
    paper_step,
    point_args,
    tf_diff,
    views,
    write_row,
)

#: the lane arrays (each ``shape + (K,)``) and their per-lane scalars
_SHAPES = {
    "x": (4,), "P": (4, 4), "sig": (9, 4), "sf": (9, 4), "L": (4, 4), "r4": (9, 4), "F": (4, 4),
    "sh": (9, 3), "zp": (3,), "S": (3, 3), "r3": (9, 3), "pxz": (4, 3), "Kg": (4, 3), "KS": (4, 3),
    "Ls": (3, 3), "y": (3,), "acc": (3,), "pk": (3,), "dt": (), "s": (),
    "cen": (11,), "sums": (3,), "bm": (3,), "hm": (), "qual": (), "d": (3,),
}  # fmt: skip
Lanes = namedtuple("Lanes", [*_SHAPES, "bad", "reg", "one_a", "one_out"])


def make_lanes(k: int) -> Lanes:
    """Zeroed lane arrays for ``k`` lanes."""
    arrays = {name: np.zeros((*shape, k)) for name, shape in _SHAPES.items()}
    return Lanes(
        **arrays, bad=np.zeros(k), reg=np.zeros(k), one_a=np.zeros((4, 4)), one_out=np.zeros((4, 4)),
    )  # fmt: skip


@jit
def _unmanaged_lanes(ln):
    """:class:`Lanes` of :func:`fast_core.unmanaged` views (no reference counts in the loops)."""
    u = unmanaged
    return Lanes(
        u(ln.x), u(ln.P), u(ln.sig), u(ln.sf), u(ln.L), u(ln.r4), u(ln.F), u(ln.sh), u(ln.zp), u(ln.S),
        u(ln.r3), u(ln.pxz), u(ln.Kg), u(ln.KS), u(ln.Ls), u(ln.y), u(ln.acc), u(ln.pk), u(ln.dt),
        u(ln.s), u(ln.cen), u(ln.sums), u(ln.bm), u(ln.hm), u(ln.qual), u(ln.d),
        u(ln.bad), u(ln.reg), u(ln.one_a), u(ln.one_out),
    )  # fmt: skip


@jit
def _predict_lanes(par, ln):
    """:func:`fast_paper._predict` on every lane (``dt`` per lane)."""
    x, P, sig, sf, F, dt = ln.x, ln.P, ln.sig, ln.sf, ln.F, ln.dt
    nl = x.shape[1]
    wie0, wie1, wie2 = par[C_WIE], par[C_WIE + 1], par[C_WIE + 2]
    for k in range(nl):
        w0, w1, w2 = to_body(x[0, k], x[1, k], x[2, k], x[3, k], wie0, wie1, wie2)
        h = 0.5 * dt[k]
        F[0, 0, k], F[0, 1, k], F[0, 2, k], F[0, 3, k] = 1.0, -w0 * h, -w1 * h, -w2 * h
        F[1, 0, k], F[1, 1, k], F[1, 2, k], F[1, 3, k] = w0 * h, 1.0, w2 * h, -w1 * h
        F[2, 0, k], F[2, 1, k], F[2, 2, k], F[2, 3, k] = w1 * h, -w2 * h, 1.0, w0 * h
        F[3, 0, k], F[3, 1, k], F[3, 2, k], F[3, 3, k] = w2 * h, w1 * h, -w0 * h, 1.0
    sigma_points_lanes(x, P, par[C_C], ln.L, sig, ln.s, ln.bad, ln.one_a, ln.one_out)
    for i in range(9):
        for a in range(4):
            o = sf[i, a]
            for k in range(nl):
                o[k] = 0.0
            for b in range(4):
                sb, fab = sig[i, b], F[a, b]
                for k in range(nl):
                    o[k] += sb[k] * fab[k]
    ut_mean_lanes(sf, par[C_WM : C_WM + 9], 4, x)
    ut_cov_lanes(sf, x, par[C_WC : C_WC + 9], 4, ln.r4, P)
    q = par[C_Q]
    for i in range(4):
        pii = P[i, i]
        for k in range(nl):
            pii[k] += q
    if par[C_REDRAW] != 0.0:
        sigma_points_lanes(x, P, par[C_C], ln.L, sf, ln.s, ln.bad, ln.one_a, ln.one_out)


@jit
def _update_lanes(par, ln):
    """:func:`fast_paper._update` on every lane (accelerometer ``acc``, noise model ``pk``)."""
    x, sf, sh, zp, S, pk, acc, y = ln.x, ln.sf, ln.sh, ln.zp, ln.S, ln.pk, ln.acc, ln.y
    nl = x.shape[1]
    g = par[C_G]
    for i in range(9):
        for k in range(nl):
            h0, h1, h2 = gravity_body(sf[i, 0, k], sf[i, 1, k], sf[i, 2, k], sf[i, 3, k], g)
            sh[i, 0, k], sh[i, 1, k], sh[i, 2, k] = h0 + pk[0, k], h1 + pk[1, k], h2 + pk[2, k]
    Wm, Wc = par[C_WM : C_WM + 9], par[C_WC : C_WC + 9]
    ut_mean_lanes(sh, Wm, 3, zp)
    ut_cov_lanes(sh, zp, Wc, 3, ln.r3, S)
    rr = par[C_R]
    for i in range(3):
        sii = S[i, i]
        for k in range(nl):
            sii[k] += rr
    cross_cov_lanes(sf, x, sh, zp, Wc, 3, ln.pxz)
    for i in range(3):
        yi, ai, zi = y[i], acc[i], zp[i]
        for k in range(nl):
            yi[k] = ai[k] - zi[k]
    kalman_update_lanes(x, ln.P, S, ln.pxz, y, 3, ln.Ls, ln.Kg, ln.KS, ln.s)
    for k in range(nl):
        x[0, k], x[1, k], x[2, k], x[3, k] = qnormalize(x[0, k], x[1, k], x[2, k], x[3, k])


@jit
def survey_lanes(par, ln, t, out):
    """:func:`fast_paper.survey_points` of every regular lane's sigma points ``ln.sig``, from the
    same pieces: the centre point per lane (libm), then for each other point its angle
    differences for all lanes at once (:func:`fast_paper.point_args` and the branch-free
    :func:`fast_core.small_angle`, a loop the compiler vectorises), and per lane the rare
    differences too large for the series (``math.atan2``) and the toolface choice. The
    magnetometer of lane ``k`` is ``ln.bm[:, k]`` (``ln.hm[k]``: whether it has one), its
    input flags ``ln.qual[k]``; its row goes to ``out[k]``."""
    sig, cen, d, sums, bm, hm, reg = ln.sig, ln.cen, ln.d, ln.sums, ln.bm, ln.hm, ln.reg
    nl = sig.shape[2]
    Wc = par[C_WC : C_WC + 9]
    g = par[C_G]
    for k in range(nl):
        sums[0, k] = sums[1, k] = sums[2, k] = 0.0
        if reg[k] == 0.0:
            for j in range(11):
                cen[j, k] = 0.0
            continue
        s0, s1, s2, s3 = sig[0, 0, k], sig[0, 1, k], sig[0, 2, k], sig[0, 3, k]
        b0, b1, b2, has_mag = bm[0, k], bm[1, k], bm[2, k], hm[k] != 0.0
        centre = centre_point(par, s0, s1, s2, s3, has_mag, b0, b1, b2)
        inc, azi, gtf, tf, q, f0, f1, f2, rho0, ya0, xa0 = centre
        cen[0, k], cen[1, k], cen[2, k], cen[3, k], cen[4, k] = inc, azi, gtf, tf, float(q)
        cen[5, k], cen[6, k], cen[7, k], cen[8, k], cen[9, k], cen[10, k] = f0, f1, f2, rho0, ya0, xa0
    # rows as 1-D views made outside the lane loops: indexed by the lane alone, with three
    # results, the loop vectorises
    f0, f1, f2, rho0, ya0, xa0 = cen[5], cen[6], cen[7], cen[8], cen[9], cen[10]
    bm0, bm1, bm2 = bm[0], bm[1], bm[2]
    di, dg, dz = d[0], d[1], d[2]
    for i in range(1, 9):
        s0, s1, s2, s3 = sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 3]
        for k in range(nl):  # vectorised over the lanes; NaN where the series does not apply
            a0, a1, a2, a3, a4, a5, _, _ = point_args(
                g, s0[k], s1[k], s2[k], s3[k], f0[k], f1[k], f2[k], rho0[k], ya0[k], xa0[k],
                bm0[k], bm1[k], bm2[k],
            )  # fmt: skip
            di[k] = small_angle(a0, a1) if small_angle_ok(a0, a1) else np.nan
            dg[k] = small_angle(a2, a3) if small_angle_ok(a2, a3) else np.nan
            dz[k] = small_angle(a4, a5) if small_angle_ok(a4, a5) else np.nan
        w = Wc[i]
        for k in range(nl):
            if reg[k] == 0.0:
                continue
            has_mag = hm[k] != 0.0
            d_inc, d_gtf, d_azi = di[k], dg[k], dz[k]
            inc0, tf0 = cen[0, k], cen[3, k]
            vthr = par[C_VTHR]
            mixed = has_mag and (inc0 < vthr) != (inc0 + d_inc < vthr)
            if d_inc != d_inc or d_gtf != d_gtf or (has_mag and d_azi != d_azi) or mixed:  # rare: redo
                a0, a1, a2, a3, a4, a5, gx, gy = point_args(
                    g, s0[k], s1[k], s2[k], s3[k], f0[k], f1[k], f2[k], rho0[k], ya0[k], xa0[k],
                    bm0[k], bm1[k], bm2[k],
                )  # fmt: skip
                d_inc, d_gtf, d_azi = diff_angle(a0, a1), diff_angle(a2, a3), diff_angle(a4, a5)
                d_tf = tf_diff(par, has_mag, inc0, tf0, d_inc, d_gtf, gx, gy, bm0[k], bm1[k], bm2[k])
            else:
                d_tf = tf_diff(par, has_mag, inc0, tf0, d_inc, d_gtf, 0.0, 0.0, bm0[k], bm1[k], bm2[k])
            sums[0, k] += w * (d_inc * d_inc)
            sums[2, k] += w * (d_tf * d_tf)
            if has_mag:
                sums[1, k] += w * (d_azi * d_azi)
    for k in range(nl):
        if reg[k] != 0.0:
            write_row(
                out[k], t[k], int(ln.qual[k]), hm[k] != 0.0, cen[0, k], cen[1, k], cen[2, k], cen[3, k],
                int(cen[4, k]), cen[5, k], cen[6, k], cen[7, k], sums[0, k], sums[1, k], sums[2, k],
            )  # fmt: skip


@jit
def _lanes_sample(par, sts, ln, j, t, accel, mag, has_mag, rpm, has_rpm, out):
    """Sample ``j`` of every lane."""
    nl = sts.shape[0]
    x, P, reg = ln.x, ln.P, ln.reg
    noise_on = par[C_NOISE] != 0.0
    for k in range(nl):
        st = sts[k]
        tk = t[k, j]
        a0, a1, a2 = accel[k, j, 0], accel[k, j, 1], accel[k, j, 2]
        if has_mag:
            b0, b1, b2 = mag[k, j, 0], mag[k, j, 1], mag[k, j, 2]
        else:
            b0 = b1 = b2 = np.nan
        r = rpm[k, j] if has_rpm else np.nan
        accel_ok = math.isfinite(a0) and math.isfinite(a1) and math.isfinite(a2)
        if st[S_INIT] != 0.0 and accel_ok:
            reg[k] = 1.0
            pk = st[S_PK : S_PK + 3]
            if noise_on and math.isfinite(r):
                noise_step(par[C_NP : C_NP + NP_SIZE], st[S_NOISE : S_NOISE + NS_SIZE], tk, r, pk)
            else:
                pk[0] = pk[1] = pk[2] = 0.0
            ln.dt[k] = tk - st[S_TPREV]
            ln.acc[0, k], ln.acc[1, k], ln.acc[2, k] = a0, a1, a2
            ln.pk[0, k], ln.pk[1, k], ln.pk[2, k] = pk[0], pk[1], pk[2]
        else:
            reg[k] = 0.0
            paper_step(par, st, views(st), tk, a0, a1, a2, has_mag, b0, b1, b2, r, out[k, j])
            ln.dt[k] = 0.0
            ln.acc[0, k] = ln.acc[1, k] = ln.acc[2, k] = 0.0
            ln.pk[0, k] = ln.pk[1, k] = ln.pk[2, k] = 0.0
        for a in range(4):
            x[a, k] = st[S_X + a]
            for b in range(4):
                P[a, b, k] = st[S_P + 4 * a + b]
    _predict_lanes(par, ln)
    _update_lanes(par, ln)
    # the output's sigma points, then each regular lane's state and row
    sigma_points_lanes(x, P, par[C_C], ln.L, ln.sig, ln.s, ln.bad, ln.one_a, ln.one_out)
    for k in range(nl):
        if reg[k] == 0.0:
            continue
        st = sts[k]
        for a in range(4):
            st[S_X + a] = x[a, k]
            for b in range(4):
                st[S_P + 4 * a + b] = P[a, b, k]
        st[S_TPREV] = t[k, j]
        ln.qual[k] = 0.0
        if has_mag:
            b0, b1, b2 = mag[k, j, 0], mag[k, j, 1], mag[k, j, 2]
            if math.isfinite(b0) and math.isfinite(b1) and math.isfinite(b2):
                st[S_MAG], st[S_MAG + 1], st[S_MAG + 2] = b0, b1, b2
                st[S_HASMAG] = 1.0
            else:
                ln.qual[k] = float(MISSING)
        ln.bm[0, k], ln.bm[1, k], ln.bm[2, k] = st[S_MAG], st[S_MAG + 1], st[S_MAG + 2]
        ln.hm[k] = st[S_HASMAG]
    survey_lanes(par, ln, t[:, j], out[:, j])


@jit
def paper_lanes_run(par, sts, ln, t, accel, mag, has_mag, rpm, has_rpm, out):
    """:func:`fast_paper.paper_run` of each of ``K`` streams, all advanced together: ``sts (K, S)``
    their state vectors, ``t (K, N)``, ``accel``/``mag (K, N, 3)``, ``rpm (K, N)`` and the output
    rows ``out (K, N, 15)``; ``ln``: :func:`make_lanes` of ``K``."""
    par, sts, out = unmanaged(par), unmanaged(sts), unmanaged(out)
    t, accel, mag, rpm = unmanaged(t), unmanaged(accel), unmanaged(mag), unmanaged(rpm)
    ln = _unmanaged_lanes(ln)
    for j in range(t.shape[1]):
        _lanes_sample(par, sts, ln, j, t, accel, mag, has_mag, rpm, has_rpm, out)
