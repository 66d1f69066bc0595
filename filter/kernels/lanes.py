"""Lane-parallel (structure-of-arrays) forms of the small dense algebra of
:mod:`rssbench.filter.kernels.core`.

A batch of ``K`` independent filters keeps each matrix as one array with the lane (stream) axis
last, ``(rows, cols, K)``, and every operation runs its lane loop innermost: the same scalar
arithmetic, in the same order, for each lane, so the compiler turns the lane loop into SIMD
instructions (four or eight lanes per instruction) and the independent lanes fill the pipeline
that one filter's dependency chains leave empty.

Each function here performs exactly the floating-point operations of its scalar twin in
:mod:`rssbench.filter.kernels.core`, in the same order (no fast-math, so no reassociation and no
fused multiply-add): a lane's numbers are bit for bit those of the scalar kernel, which is what
``tests/test_fast_filters.py::test_batched_equals_single_stream`` checks. Where the scalar code
branches per matrix (a covariance that is not positive definite), the lane form computes every
lane and redoes the rare failing lanes with the scalar code.
"""

from __future__ import annotations

import math

import numpy as np

from rssbench.filter.kernels.core import jit, sqrt_psd


@jit
def cholesky_lanes(a, scale, out, s, bad):
    """:func:`fast_core.cholesky` of ``scale * a[:, :, k]`` for every lane into ``out``;
    ``bad[k]`` set to 1.0 where lane ``k`` is not positive definite (its ``out`` is then garbage).
    ``s``: scratch ``(K,)``."""
    n, nl = a.shape[0], a.shape[2]
    for j in range(n):
        for k in range(nl):
            s[k] = scale * a[j, j, k]
        for q in range(j):
            oj = out[j, q]
            for k in range(nl):
                s[k] -= oj[k] * oj[k]
        ojj = out[j, j]
        for k in range(nl):
            if not s[k] > 0.0:  # also NaN
                bad[k] = 1.0
            ojj[k] = math.sqrt(s[k])
        for i in range(j + 1, n):
            for k in range(nl):
                s[k] = scale * a[i, j, k]
            for q in range(j):
                oi, oj = out[i, q], out[j, q]
                for k in range(nl):
                    s[k] -= oi[k] * oj[k]
            oij = out[i, j]
            for k in range(nl):
                oij[k] = s[k] / ojj[k]
        for i in range(j):
            oij = out[i, j]
            for k in range(nl):
                oij[k] = 0.0


@jit
def sqrt_psd_lanes(a, scale, out, s, bad, one_a, one_out):
    """:func:`fast_core.sqrt_psd` per lane: the lane Cholesky, and the scalar eigen fallback for
    the lanes where it fails (``one_a``, ``one_out``: scratch ``(n, n)``)."""
    n, nl = a.shape[0], a.shape[2]
    for k in range(nl):
        bad[k] = 0.0
    cholesky_lanes(a, scale, out, s, bad)
    for k in range(nl):
        if bad[k] == 0.0:
            continue
        for i in range(n):
            for j in range(n):
                one_a[i, j] = a[i, j, k]
        sqrt_psd(one_a, scale, one_out)
        for i in range(n):
            for j in range(n):
                out[i, j, k] = one_out[i, j]


@jit
def sigma_points_lanes(x, P, c, L, out, s, bad, one_a, one_out):
    """:func:`fast_core.sigma_points` per lane: rows ``x``, ``x + L_i``, ``x - L_i`` of
    ``out (2 n + 1, n, K)`` with ``L L^T = c P``."""
    n, nl = x.shape[0], x.shape[1]
    sqrt_psd_lanes(P, c, L, s, bad, one_a, one_out)
    for j in range(n):
        o, xj = out[0, j], x[j]
        for k in range(nl):
            o[k] = xj[k]
    for i in range(n):
        for j in range(n):
            lp, lm, xj, lji = out[1 + i, j], out[1 + n + i, j], x[j], L[j, i]
            for k in range(nl):
                lp[k] = xj[k] + lji[k]
                lm[k] = xj[k] - lji[k]


@jit
def ut_mean_lanes(sig, Wm, m, mean):
    """:func:`fast_core.ut_mean` per lane: ``Y_0 + sum_{i>0} Wm_i (Y_i - Y_0)`` (first ``m``
    columns); ``mean (m', K)`` is also the accumulator."""
    npts, nl = sig.shape[0], sig.shape[2]
    for j in range(m):
        acc, y0 = mean[j], sig[0, j]
        for k in range(nl):
            acc[k] = 0.0
        for i in range(1, npts):
            w, yi = Wm[i], sig[i, j]
            for k in range(nl):
                acc[k] += w * (yi[k] - y0[k])
        for k in range(nl):
            acc[k] = y0[k] + acc[k]


@jit
def ut_cov_lanes(sig, mean, Wc, m, r, cov):
    """:func:`fast_core.ut_cov` per lane: ``sum_i Wc_i r_i r_i^T``, ``r_i = Y_i - mean``."""
    npts, nl = sig.shape[0], sig.shape[2]
    for i in range(npts):
        for j in range(m):
            ri, si, mj = r[i, j], sig[i, j], mean[j]
            for k in range(nl):
                ri[k] = si[k] - mj[k]
    for a in range(m):
        for b in range(a, m):
            c = cov[a, b]
            for k in range(nl):
                c[k] = 0.0
            for i in range(npts):
                w, ra, rb = Wc[i], r[i, a], r[i, b]
                for k in range(nl):
                    c[k] += ra[k] * (w * rb[k])
            if b != a:
                c2 = cov[b, a]
                for k in range(nl):
                    c2[k] = c[k]


@jit
def cross_cov_lanes(sx, x, sz, z, Wc, m, out):
    """:func:`fast_core.cross_cov` per lane: ``sum_i Wc_i (X_i - x)(Z_i - z)^T``."""
    npts, n, nl = sx.shape[0], sx.shape[1], sx.shape[2]
    for a in range(n):
        for b in range(m):
            o, xa, zb = out[a, b], x[a], z[b]
            for k in range(nl):
                o[k] = 0.0
            for i in range(npts):
                w, sa, sb = Wc[i], sx[i, a], sz[i, b]
                for k in range(nl):
                    o[k] += (sa[k] - xa[k]) * (w * (sb[k] - zb[k]))


@jit
def cholesky_top_left_lanes(S, m, Ls, s):
    """:func:`fast_core.cholesky_top_left` per lane: the lower Cholesky factor of the top-left
    ``m x m`` block of each lane of ``S`` into ``Ls`` (no positive-definiteness check: an
    innovation covariance with ``R > 0`` is); ``s``: scratch ``(K,)``."""
    nl = S.shape[2]
    for j in range(m):
        for k in range(nl):
            s[k] = S[j, j, k]
        for q in range(j):
            lj = Ls[j, q]
            for k in range(nl):
                s[k] -= lj[k] * lj[k]
        ljj = Ls[j, j]
        for k in range(nl):
            ljj[k] = math.sqrt(s[k])
        for i in range(j + 1, m):
            for k in range(nl):
                s[k] = S[i, j, k]
            for q in range(j):
                li, lj = Ls[i, q], Ls[j, q]
                for k in range(nl):
                    s[k] -= li[k] * lj[k]
            lij = Ls[i, j]
            for k in range(nl):
                lij[k] = s[k] / ljj[k]


@jit
def kalman_update_lanes(x, P, S, Pxz, y, m, Ls, Kg, KS, s):
    """:func:`fast_core.kalman_update` per lane: ``K = Pxz S^-1`` by the Cholesky solve,
    ``x += K y``, ``P = sym(P - (K S) K^T)``; ``s``: scratch ``(K,)``."""
    n, nl = x.shape[0], x.shape[1]
    cholesky_top_left_lanes(S, m, Ls, s)
    for r in range(n):
        for i in range(m):
            for k in range(nl):
                s[k] = Pxz[r, i, k]
            for q in range(i):
                li, kq = Ls[i, q], Kg[r, q]
                for k in range(nl):
                    s[k] -= li[k] * kq[k]
            ki, lii = Kg[r, i], Ls[i, i]
            for k in range(nl):
                ki[k] = s[k] / lii[k]
        for i in range(m - 1, -1, -1):
            ki = Kg[r, i]
            for k in range(nl):
                s[k] = ki[k]
            for q in range(i + 1, m):
                lq, kq = Ls[q, i], Kg[r, q]
                for k in range(nl):
                    s[k] -= lq[k] * kq[k]
            lii = Ls[i, i]
            for k in range(nl):
                ki[k] = s[k] / lii[k]
    for r in range(n):
        for k in range(nl):
            s[k] = 0.0
        for i in range(m):
            ki, yi = Kg[r, i], y[i]
            for k in range(nl):
                s[k] += ki[k] * yi[k]
        xr = x[r]
        for k in range(nl):
            xr[k] = xr[k] + s[k]
    for r in range(n):
        for j in range(m):
            o = KS[r, j]
            for k in range(nl):
                o[k] = 0.0
            for i in range(m):
                ki, sij = Kg[r, i], S[i, j]
                for k in range(nl):
                    o[k] += ki[k] * sij[k]
    for a in range(n):
        for b in range(a, n):
            pab, pba = P[a, b], P[b, a]
            for k in range(nl):
                acc = 0.0
                for j in range(m):
                    acc += KS[a, j, k] * Kg[b, j, k]
                acc2 = 0.0
                for j in range(m):
                    acc2 += KS[b, j, k] * Kg[a, j, k]
                v = 0.5 * ((pab[k] - acc) + (pba[k] - acc2))
                pab[k] = v
                pba[k] = v


def lane_scratch(shapes: dict[str, tuple[int, ...]], lanes: int) -> dict[str, np.ndarray]:
    """Zeroed arrays of ``shape + (lanes,)`` for each named shape."""
    return {name: np.zeros((*shape, lanes)) for name, shape in shapes.items()}
