"""Compiled building blocks of the fast filters (numba, cached as :mod:`rssbench.filter.kernels.jitcache`
says): small-matrix linear algebra, the scaled unscented transform, quaternion and survey math,
the paper's noise model.

Every function here is the scalar (per-sample, per-point) transcription of a vectorised numpy
function elsewhere in the package, written so that it gives the same numbers to round-off: the
same formulas, the same order of operations where it matters (the unscented mean is always taken
as ``Y_0 + sum_{i>0} Wm_i (Y_i - Y_0)``, see :mod:`rssbench.filter.unscented.transform`), the same branch
thresholds. Nothing allocates: outputs are written into arrays the caller owns (preallocated
state and scratch), except the eigen-decomposition fallback of :func:`sqrt_psd`, which runs only
when a covariance is not numerically positive definite (as in
:func:`rssbench.filter.unscented.sigma_points.sqrt_psd`).

Oracles: :mod:`rssbench.filter.geometry.attitude`, :mod:`rssbench.filter.geometry.survey`,
:mod:`rssbench.filter.unscented.sigma_points`, :mod:`rssbench.filter.unscented.transform`,
:mod:`rssbench.filter.unscented.ukf`
and :class:`rssbench.sim.noise.ColoredNoise` (``tests/test_fast_filters.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

# before any kernel is decorated: numba picks each kernel's cache folder at decoration time
from rssbench.filter.kernels.jitcache import CACHING

TWO_PI = 2.0 * np.pi
PI = np.pi
RAD2DEG = 180.0 / np.pi
#: numpy's error model: x / 0 gives inf or NaN as in the numpy oracle (and no zero check per division)
jit = njit(cache=CACHING, fastmath=False, nogil=True, error_model="numpy")
#: the same, inlined into the caller by numba (small per-point helpers in the hot loops, where a
#: call with a dozen scalar arguments and a tuple result costs more than the arithmetic)
jit_inline = njit(cache=CACHING, fastmath=False, nogil=True, error_model="numpy", inline="always")


def slot_layout(names_sizes: list[tuple[str, int]]) -> tuple[dict[str, int], int]:
    """A kernel's flat state vector laid out from ``(name, size)`` pairs in order: each name's
    first index, and the total size."""
    out, k = {}, 0
    for name, size in names_sizes:
        out[name] = k
        k += size
    return out, k


# -- arrays without a reference count -----------------------------------------------------------
@intrinsic
def _f64_pointer(typingctx, address):
    """The integer ``address`` as a ``double*`` (for :func:`unmanaged`)."""
    ptr = types.CPointer(types.float64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(ptr))

    return ptr(address), codegen


@jit
def unmanaged(a: np.ndarray) -> np.ndarray:
    """A view of the C-contiguous float64 array ``a`` that carries no reference count.

    numba counts the references to an array atomically (``lock inc`` / ``lock dec``) each time a
    view of it is made or passed to a compiled function that is not inlined; in the filter kernels
    that was half of a step's time, and it is shared between the threads of a batch, whose counts
    all land on one cache line. A view made by ``carray`` from the data pointer has no memory
    owner, so the counts are skipped. It must not outlive ``a``: the kernels make these views at
    the top of a ``*_run`` call, from arrays the caller holds for the whole call.
    """
    if not a.flags.c_contiguous:
        raise ValueError("unmanaged: the array is not C-contiguous")
    return carray(_f64_pointer(a.ctypes.data), a.shape)


# -- scalars ------------------------------------------------------------------------------------
@jit
def mod2pi(x: float) -> float:
    """``np.mod(x, 2 pi)`` (the result takes the sign of the divisor, as numpy's and Python's).

    Bit for bit the floored modulo, ``fmod`` and the sign fix, but without the call for the
    angles that are already within one turn: ``fmod(x, 2 pi)`` is exactly ``x`` for ``|x| < 2 pi``
    (``fmod`` is exact), so the result is ``x``, or ``x + 2 pi`` rounded once for a negative ``x``,
    or ``+0.0`` for a zero of either sign. The general ``%`` (a C call, 12% of a paper-ukf step)
    runs only outside that range and for NaN.
    """
    if 0.0 < x < TWO_PI:
        return x
    if -TWO_PI < x < 0.0:
        return x + TWO_PI
    if x == 0.0:
        return 0.0
    return x % TWO_PI


@jit
def turn_angle(x: float) -> float:
    """:func:`rssbench.filter.geometry.attitude.turn_angle`: ``mod2pi``, whose ``x + 2 pi`` for a
    negative ``x`` no larger than half an ulp of ``2 pi`` (about 4.4e-16) rounds to ``2 pi``,
    that case 0 (``[0, 2 pi)``)."""
    r = mod2pi(x)
    return 0.0 if r >= TWO_PI else r  # (NaN stays NaN)


@jit
def wrap_pi(x: float) -> float:
    """``np.mod(x + pi, 2 pi) - pi``: :func:`rssbench.filter.geometry.attitude.wrap_pi`."""
    return mod2pi(x + PI) - PI


@jit_inline
def small_angle_ok(y: float, x: float) -> bool:
    """Whether :func:`small_angle` applies: ``x > 0`` and ``|y| <= 1e-3 x`` (false for NaN)."""
    return x > 0.0 and abs(y) <= 1e-3 * x


@jit_inline
def small_angle(y: float, x: float) -> float:
    """``atan(y / x)`` by its odd series to ``u^9``, for ``|u| = |y / x| <= 1e-3``: the next term
    is below ``1e-31 |u|``, so this is exact to round-off (a handful of operations, against a
    libm call; branch-free, so it vectorises over lanes)."""
    u = y / x
    u2 = u * u
    return u * (1.0 - u2 * (1.0 / 3.0 - u2 * (0.2 - u2 * (1.0 / 7.0 - u2 * (1.0 / 9.0)))))


@jit
def diff_angle(y: float, x: float) -> float:
    """``atan2(y, x)`` for the difference of two angles given as ``y = sin d * r``,
    ``x = cos d * r``, as from ``a - b = atan2(y_a x_b - x_a y_b, x_a x_b + y_a y_b)``:
    :func:`small_angle` where it applies (the differences of sigma points, sub-milliradian),
    ``math.atan2`` for everything else (larger differences, zeros, NaN)."""
    if small_angle_ok(y, x):
        return small_angle(y, x)
    return math.atan2(y, x)


@jit
def clip1(x: float) -> float:
    """``np.clip(x, -1, 1)``."""
    if x < -1.0:
        return -1.0
    if x > 1.0:
        return 1.0
    return x


@jit
def all_finite3(v: np.ndarray) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


@jit
def norm3(v: np.ndarray) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


# -- small dense linear algebra -----------------------------------------------------------------
@jit
def cholesky(a: np.ndarray, scale: float, out: np.ndarray) -> bool:
    """Lower Cholesky factor of ``scale * a`` into ``out``; False if not positive definite.

    Cholesky-Banachiewicz, column by column (LAPACK's ``potrf`` order of sums up to round-off).
    """
    n = a.shape[0]
    for j in range(n):
        s = scale * a[j, j]
        for k in range(j):
            s -= out[j, k] * out[j, k]
        if not s > 0.0:  # also NaN
            return False
        d = math.sqrt(s)
        out[j, j] = d
        for i in range(j + 1, n):
            t = scale * a[i, j]
            for k in range(j):
                t -= out[i, k] * out[j, k]
            out[i, j] = t / d
        for i in range(j):
            out[i, j] = 0.0
    return True


@jit
def sqrt_psd(a: np.ndarray, scale: float, out: np.ndarray) -> bool:
    """:func:`rssbench.filter.unscented.sigma_points.sqrt_psd` of ``scale * a``; True if it fell back to
    the clipped eigen-decomposition (which allocates; it runs only on a non-PD matrix)."""
    if cholesky(a, scale, out):
        return False
    n = a.shape[0]
    sym = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            sym[i, j] = 0.5 * (scale * a[i, j] + scale * a[j, i])
    d, v = np.linalg.eigh(sym)
    for j in range(n):
        r = math.sqrt(d[j]) if d[j] > 0.0 else 0.0
        for i in range(n):
            out[i, j] = v[i, j] * r
    return True


@jit
def sigma_points(x: np.ndarray, P: np.ndarray, c: float, L: np.ndarray, out: np.ndarray) -> None:
    """Merwe's points as rows of ``out (2 n + 1, n)``: ``x``, ``x + L_i``, ``x - L_i`` with
    ``L L^T = c P`` (``c = n + lambda``); ``L`` is scratch ``(n, n)``."""
    n = x.shape[0]
    sqrt_psd(P, c, L)
    for j in range(n):
        out[0, j] = x[j]
    for i in range(n):
        for j in range(n):
            out[1 + i, j] = x[j] + L[j, i]
            out[1 + n + i, j] = x[j] - L[j, i]


@jit
def ut_mean(sig: np.ndarray, Wm: np.ndarray, m: int, mean: np.ndarray) -> None:
    """``Y_0 + sum_{i>0} Wm_i (Y_i - Y_0)`` over the first ``m`` columns of ``sig``."""
    npts = sig.shape[0]
    for j in range(m):
        y0 = sig[0, j]
        acc = 0.0
        for i in range(1, npts):
            acc += Wm[i] * (sig[i, j] - y0)
        mean[j] = y0 + acc


@jit
def ut_cov(sig: np.ndarray, mean: np.ndarray, Wc: np.ndarray, m: int, r: np.ndarray, cov: np.ndarray) -> None:
    """``sum_i Wc_i r_i r_i^T`` with ``r_i = Y_i - mean`` (first ``m`` columns; ``r`` scratch),
    exactly symmetric; the caller adds the noise on the diagonal."""
    npts = sig.shape[0]
    for i in range(npts):
        for j in range(m):
            r[i, j] = sig[i, j] - mean[j]
    # four (then two, one) entries of a row at a time: independent sums, each in point order
    # from 0.0 as one sum at a time would be (the same bits, a quarter of the add chain's wait)
    for a in range(m):
        b = a
        while b + 4 <= m:
            acc0 = acc1 = acc2 = acc3 = 0.0
            for i in range(npts):
                ra, w = r[i, a], Wc[i]
                acc0 += ra * (w * r[i, b])
                acc1 += ra * (w * r[i, b + 1])
                acc2 += ra * (w * r[i, b + 2])
                acc3 += ra * (w * r[i, b + 3])
            cov[a, b] = cov[b, a] = acc0
            cov[a, b + 1] = cov[b + 1, a] = acc1
            cov[a, b + 2] = cov[b + 2, a] = acc2
            cov[a, b + 3] = cov[b + 3, a] = acc3
            b += 4
        if b + 2 <= m:
            acc0 = acc1 = 0.0
            for i in range(npts):
                ra, w = r[i, a], Wc[i]
                acc0 += ra * (w * r[i, b])
                acc1 += ra * (w * r[i, b + 1])
            cov[a, b] = cov[b, a] = acc0
            cov[a, b + 1] = cov[b + 1, a] = acc1
            b += 2
        if b < m:
            acc0 = 0.0
            for i in range(npts):
                acc0 += r[i, a] * (Wc[i] * r[i, b])
            cov[a, b] = cov[b, a] = acc0


@jit
def cross_cov(
    sx: np.ndarray, x: np.ndarray, sz: np.ndarray, z: np.ndarray, Wc: np.ndarray, m: int, out: np.ndarray
) -> None:
    """``sum_i Wc_i (X_i - x)(Z_i - z)^T`` (first ``m`` columns of ``sz``)."""
    npts, n = sx.shape[0], sx.shape[1]
    # three entries of a row at a time (m is 3, 4 or 6 in the filters): independent sums, each in
    # point order from 0.0 as one sum at a time would be (the same bits)
    for a in range(n):
        xa = x[a]
        b = 0
        while b + 3 <= m:
            z0, z1, z2 = z[b], z[b + 1], z[b + 2]
            acc0 = acc1 = acc2 = 0.0
            for i in range(npts):
                d, w = sx[i, a] - xa, Wc[i]
                acc0 += d * (w * (sz[i, b] - z0))
                acc1 += d * (w * (sz[i, b + 1] - z1))
                acc2 += d * (w * (sz[i, b + 2] - z2))
            out[a, b], out[a, b + 1], out[a, b + 2] = acc0, acc1, acc2
            b += 3
        while b < m:
            zb = z[b]
            acc0 = 0.0
            for i in range(npts):
                acc0 += (sx[i, a] - xa) * (Wc[i] * (sz[i, b] - zb))
            out[a, b] = acc0
            b += 1


@jit
def cholesky_top_left(S: np.ndarray, m: int, Ls: np.ndarray) -> None:
    """Lower Cholesky factor of the top-left ``m x m`` block of ``S`` into ``Ls`` (lower triangle
    only; no positive-definiteness check: an innovation covariance with ``R > 0`` is)."""
    for j in range(m):
        s = S[j, j]
        for k in range(j):
            s -= Ls[j, k] * Ls[j, k]
        d = math.sqrt(s)
        Ls[j, j] = d
        for i in range(j + 1, m):
            t = S[i, j]
            for k in range(j):
                t -= Ls[i, k] * Ls[j, k]
            Ls[i, j] = t / d


@jit
def kalman_gain(S: np.ndarray, Pxz: np.ndarray, m: int, Ls: np.ndarray, K: np.ndarray, n: int) -> None:
    """``K = Pxz S^-1`` for the first ``n`` rows (Cholesky solve of ``S K^T = Pxz^T``); ``S`` is
    ``m x m`` in the top-left of its array."""
    # S = Ls Ls^T (lower); solve for each row k of K: S k = Pxz[row]
    cholesky_top_left(S, m, Ls)
    for r in range(n):
        # forward: Ls u = b
        for i in range(m):
            t = Pxz[r, i]
            for k in range(i):
                t -= Ls[i, k] * K[r, k]
            K[r, i] = t / Ls[i, i]
        # backward: Ls^T k = u
        for i in range(m - 1, -1, -1):
            t = K[r, i]
            for k in range(i + 1, m):
                t -= Ls[k, i] * K[r, k]
            K[r, i] = t / Ls[i, i]


@jit
def apply_gain(
    x: np.ndarray, S: np.ndarray, y: np.ndarray, m: int, K: np.ndarray, KS: np.ndarray, n: int
) -> None:
    """``x += K y`` and ``KS = K S`` for the first ``n`` rows (the covariance update's factor)."""
    for r in range(n):
        acc = 0.0
        for i in range(m):
            acc += K[r, i] * y[i]
        x[r] = x[r] + acc
    for r in range(n):
        for j in range(m):
            acc = 0.0
            for i in range(m):
                acc += K[r, i] * S[i, j]
            KS[r, j] = acc


@jit
def kalman_update(
    x: np.ndarray,
    P: np.ndarray,
    S: np.ndarray,
    Pxz: np.ndarray,
    y: np.ndarray,
    m: int,
    Ls: np.ndarray,
    K: np.ndarray,
    KS: np.ndarray,
    consider: int = -1,
) -> None:
    """``K = Pxz S^-1`` (Cholesky solve of ``S K^T = Pxz^T``), ``x += K y``,
    ``P = sym(P - (K S) K^T)``; ``S`` is ``m x m`` in the top-left of its array.

    With ``consider >= 0`` that state is a consider state (Schmidt-Kalman,
    :meth:`rssbench.filter.unscented.ukf.UnscentedKalmanFilter.update`'s ``consider``): its row of
    the gain is zero and ``P = sym(P - K Pxz^T - Pxz K^T + K S K^T)``, the form for any gain."""
    n = x.shape[0]
    kalman_gain(S, Pxz, m, Ls, K, n)
    if consider >= 0:
        for i in range(m):
            K[consider, i] = 0.0
    apply_gain(x, S, y, m, K, KS, n)
    for a in range(n):
        for b in range(a, n):
            acc = 0.0
            for j in range(m):
                acc += KS[a, j] * K[b, j]
            acc2 = 0.0
            for j in range(m):
                acc2 += KS[b, j] * K[a, j]
            if consider >= 0:
                kp_ab = kp_ba = 0.0
                for j in range(m):
                    kp_ab += K[a, j] * Pxz[b, j]
                    kp_ba += K[b, j] * Pxz[a, j]
                pab = P[a, b] - kp_ab - kp_ba + acc
                pba = P[b, a] - kp_ba - kp_ab + acc2
            else:
                pab = P[a, b] - acc
                pba = P[b, a] - acc2
            v = 0.5 * (pab + pba)
            P[a, b] = v
            P[b, a] = v


# -- quaternions (scalar first, Hamilton) -------------------------------------------------------
@jit
def qmul(p0, p1, p2, p3, q0, q1, q2, q3):
    """Hamilton product ``p ⊗ q`` as a 4-tuple (:func:`rssbench.filter.geometry.attitude.quat_multiply`)."""
    return (
        p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
        p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
        p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
        p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0,
    )


@jit_inline
def qnormalize(q0, q1, q2, q3):
    """Unit quaternion with ``q0 >= 0`` (:func:`rssbench.filter.geometry.attitude.quat_normalize`)."""
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    q0, q1, q2, q3 = q0 / n, q1 / n, q2 / n, q3 / n
    if q0 < 0.0:
        return -q0, -q1, -q2, -q3
    return q0, q1, q2, q3


@jit
def rotvec_to_quat(r0, r1, r2):
    """:func:`rssbench.filter.geometry.attitude.rotvec_to_quat` for one rotation vector."""
    angle = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    half = 0.5 * angle
    if angle > 1e-8:
        k = math.sin(half) / angle
    else:
        k = 0.5 - angle**2 / 48.0
    return math.cos(half), k * r0, k * r1, k * r2


@jit
def quat_to_rotvec(q0, q1, q2, q3):
    """:func:`rssbench.filter.geometry.attitude.quat_to_rotvec` (normalises and takes ``q0 >= 0`` first)."""
    q0, q1, q2, q3 = qnormalize(q0, q1, q2, q3)
    s = math.sqrt(q1 * q1 + q2 * q2 + q3 * q3)
    angle = 2.0 * math.atan2(s, q0)
    k = angle / s if s > 1e-12 else 2.0 / q0
    return k * q1, k * q2, k * q3


@jit
def to_body(q0, q1, q2, q3, v0, v1, v2):
    """``C_nb(q)^T v`` with ``C_nb`` the quadratic form of :func:`quat_to_dcm` (no normalisation)."""
    c00 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    c01 = 2.0 * (q1 * q2 - q0 * q3)
    c02 = 2.0 * (q1 * q3 + q0 * q2)
    c10 = 2.0 * (q1 * q2 + q0 * q3)
    c11 = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
    c12 = 2.0 * (q2 * q3 - q0 * q1)
    c20 = 2.0 * (q1 * q3 - q0 * q2)
    c21 = 2.0 * (q2 * q3 + q0 * q1)
    c22 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    return (
        c00 * v0 + c10 * v1 + c20 * v2,
        c01 * v0 + c11 * v1 + c21 * v2,
        c02 * v0 + c12 * v1 + c22 * v2,
    )


@jit
def to_nav(q0, q1, q2, q3, v0, v1, v2):
    """``C_nb(q) v``: :func:`to_body` of the conjugate (the negations are exact: the same bits)."""
    return to_body(q0, -q1, -q2, -q3, v0, v1, v2)


@jit_inline
def gravity_body(q0, q1, q2, q3, g):
    """Eq. (12), ``T(q) [0, 0, g]`` (:func:`rssbench.filter.geometry.attitude.gravity_body`)."""
    return (
        g * (2.0 * (q1 * q3 - q0 * q2)),
        g * (2.0 * (q2 * q3 + q0 * q1)),
        g * (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3),
    )


@jit
def survey_to_quat(azi, inc, tf):
    """:func:`rssbench.filter.geometry.attitude.survey_to_quat` (``q0 >= 0``)."""
    a, i, t = azi / 2.0, inc / 2.0, tf / 2.0
    ci, si = math.cos(i), math.sin(i)
    s, d = a + t, a - t
    q0, q1, q2, q3 = ci * math.cos(s), -si * math.sin(d), si * math.cos(d), ci * math.sin(s)
    if q0 < 0.0:
        return -q0, -q1, -q2, -q3
    return q0, q1, q2, q3


@jit
def quat_to_survey(q0, q1, q2, q3):
    """:func:`rssbench.filter.geometry.attitude.quat_to_survey`: ``(A, I, T)`` of ``q`` (normalised first)."""
    q0, q1, q2, q3 = qnormalize(q0, q1, q2, q3)
    c00 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    c02 = 2.0 * (q1 * q3 + q0 * q2)
    c10 = 2.0 * (q1 * q2 + q0 * q3)
    c12 = 2.0 * (q2 * q3 - q0 * q1)
    c20 = 2.0 * (q1 * q3 - q0 * q2)
    c21 = 2.0 * (q2 * q3 + q0 * q1)
    c22 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    s_i = math.hypot(c02, c12)
    inc = math.atan2(s_i, c22)
    if s_i < 1e-12:
        return turn_angle(math.atan2(c10, c00)), inc, 0.0
    return turn_angle(math.atan2(c12, c02)), inc, turn_angle(math.atan2(c21, -c20))


# -- the paper's colored-noise model, sample by sample ------------------------------------------
#: layout of the noise model's parameters (``par``) and state (``st``)
NP_B, NP_A, NP_ALPHA, NP_XI, NP_IOTA, NP_RES, NP_J, NP_JTAU, NP_DT, NP_SIZE = 0, 3, 6, 7, 8, 9, 10, 11, 12, 13
NS_Z, NS_K, NS_T0, NS_THETA, NS_OMEGA, NS_M1, NS_M2, NS_SIZE = 0, 6, 7, 8, 9, 10, 11, 12


def noise_params(noise) -> np.ndarray:
    """The parameter vector of a :class:`rssbench.sim.noise.ColoredNoise` for :func:`noise_step`."""
    p = noise.params
    par = np.zeros(NP_SIZE)
    par[NP_B : NP_B + 3] = noise.b
    par[NP_A : NP_A + 3] = noise.a
    par[NP_ALPHA] = noise._alpha
    par[NP_XI], par[NP_IOTA], par[NP_RES] = p.xi, p.iota, p.residual_mps2
    par[NP_J], par[NP_JTAU], par[NP_DT] = p.J, p.J_tau_s, noise.dt_s
    return par


@jit
def _lateral_in(th, gain, xi, sin3th):
    """The lateral input ``xi (psi + phi)`` of eq. (5) at phase ``th`` (``sin3th = sin(3 th)``,
    the mesh term of eq. (2), computed once by the caller)."""
    phi = gain * (abs(math.sin(th + PI / 3.0)) + abs(math.sin(th + 5.0 * PI / 12.0)))
    return xi * (sin3th + phi)


@jit
def noise_step(par: np.ndarray, st: np.ndarray, t_s: float, rpm: float, out: np.ndarray) -> None:
    """:meth:`rssbench.sim.noise.ColoredNoise.step`: the deterministic colored noise of the next
    sample (tool x, y, z) into ``out``; ``st`` is the model's state (zero = before the first)."""
    omega = 2.0 * PI * rpm / 60.0
    if st[NS_K] == 0.0:
        st[NS_T0] = t_s
        st[NS_M1], st[NS_M2] = rpm, rpm * rpm
    else:
        st[NS_THETA] += 0.5 * (omega + st[NS_OMEGA]) * par[NP_DT]
        a = par[NP_ALPHA]
        st[NS_M1] = a * rpm + (1.0 - a) * st[NS_M1]
        st[NS_M2] = a * rpm * rpm + (1.0 - a) * st[NS_M2]
    st[NS_OMEGA] = omega
    st[NS_K] += 1.0
    d_var = st[NS_M2] - st[NS_M1] * st[NS_M1]
    if not d_var > 0.0:
        d_var = 0.0
    theta = st[NS_THETA]
    xi = par[NP_XI]
    gain = par[NP_IOTA] / (d_var + 1.0)
    j_term = par[NP_J] * math.exp(-(t_s - st[NS_T0]) / par[NP_JTAU])
    quarter = theta - PI / 2.0
    res = par[NP_RES]
    s3 = math.sin(3.0 * theta)
    u0 = _lateral_in(theta, gain, xi, s3)
    u1 = _lateral_in(quarter, gain, xi, math.sin(3.0 * quarter))
    u2 = xi * s3
    d0 = res * math.cos(theta) + j_term
    d1 = res * math.cos(quarter) + j_term
    d2 = d0  # the axial channel's cos(theta) term is the x channel's
    b0, b1, b2 = par[NP_B], par[NP_B + 1], par[NP_B + 2]
    a1, a2 = par[NP_A + 1], par[NP_A + 2]
    out[0] = _df2t(st, 0, u0, b0, b1, b2, a1, a2) + d0
    out[1] = _df2t(st, 1, u1, b0, b1, b2, a1, a2) + d1
    out[2] = _df2t(st, 2, u2, b0, b1, b2, a1, a2) + d2


@jit
def _df2t(st, j, u, b0, b1, b2, a1, a2):
    """One step of direct form II transposed (scipy's ``lfilter``) on channel ``j``."""
    y = b0 * u + st[NS_Z + j]
    st[NS_Z + j] = b1 * u + st[NS_Z + 3 + j] - a1 * y
    st[NS_Z + 3 + j] = b2 * u - a2 * y
    return y
