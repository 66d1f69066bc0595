"""The borehole the bit drills: a kinematic push-the-bit steering model and the path it makes.

Steering model
--------------
A push-the-bit tool steers by pressing its pads against the wall: the wall pushes back, and the
bit, pushed sideways while it drills, cuts a curved hole. The model here is kinematic: the hole's
curvature at the bit is proportional to the **revolution-averaged side force** of the pads, in its
direction, up to the tool's maximum, plus the formation's own tendencies. It is the linear relation
of the steady-state push-the-bit analyses (Perneder and Detournay 2013; Kremers, Detournay and van
de Wouw 2016) fixed at one operating point: there the gain depends on the weight on bit, the bit's
steering resistance and where the pads sit, here it is one number (``side_force_at_max``). The
check against that reference, and where the two part, is ``sim/steering_reference.py`` and
docs/results.md, "Checked against Perneder and Detournay":

    k = min(|F| / F_max, 1) * DLS_max * F / |F|  +  [build_tendency, walk]        (hole frame)

- ``F`` is the mean over the last whole turn of the collar of the wall's reaction to the pads
  (the force on the tool, ``-sum_i N_i [cos(theta + beta_i), sin(theta + beta_i)]`` for pad ``i``
  at angle ``beta_i`` on a collar turned ``theta`` from the high side, ``N_i`` its contact force);
- the hole frame is ``x`` = high side, ``y`` = right looking downhole, so a force toward toolface
  ``phi`` builds the hole toward toolface ``phi`` (``phi = 0``: build, 90 deg: turn right);
- ``F_max`` is the revolution-mean side force at which the tool reaches ``DLS_max`` (8 deg/30 m,
  a typical push-the-bit tool). By default it is the side force of the rib schedule at a steering
  ratio of 1, from the schedule's geometry alone (:func:`schedule_side_force`): so a steering
  ratio of ``r`` builds at ``r * DLS_max`` when the pads deliver what they are commanded, and
  the benchmark (``benchmarks/steering.py``) measures how closely the MuJoCo pads do;
- ``build_tendency`` (positive builds) and ``walk`` (positive turns right) are the formation and
  BHA tendencies, in deg/30 m of dogleg along the high side and the right side.

Dogleg severity is the curvature in deg/30 m (the drilling unit); inside, radians per metre.

Borehole
--------
:class:`Borehole` keeps the bit's path as stations (measured depth and unit tangent, NED). Between
two stations the hole is the circular arc of minimum curvature (each leg is drilled at a constant
curvature, so this is exact), so the tangent at any depth is the spherical interpolation of its
stations' tangents. The tool's axis at the sensor is the hole's tangent at the sensor's depth,
``distance_behind_bit`` behind the bit: the sensor sees the bit's steering that much later.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from rssbench.sim.angles import turn_float

Array = NDArray[np.float64]

#: dogleg severity's length: degrees per this many metres
DLS_PER_M = 30.0
#: below this sine of the inclination the azimuth of a tangent is undefined: the last one is kept
VERTICAL_SIN = 1e-9


def dls_to_curvature(dls_deg_per_30m: float) -> float:
    """Dogleg severity in deg/30 m to curvature in rad/m."""
    return math.radians(dls_deg_per_30m) / DLS_PER_M


def curvature_to_dls(k_rad_per_m: float | Array) -> float | Array:
    """Curvature in rad/m to dogleg severity in deg/30 m."""
    return np.rad2deg(k_rad_per_m) * DLS_PER_M


def schedule_side_force(force_N: float, window_deg: float, ramp_deg: float, n_ribs: int = 3) -> float:
    """Revolution-mean side force of pads that push ``force_N`` in a trapezoidal window.

    Each of ``n_ribs`` pads pushes while it is within half the window of the push direction, at
    full force over the plateau ``|phi| <= w/2 - r`` and ramping linearly to zero at
    ``|phi| = w/2`` (``w`` the window, ``r`` the ramp). Only the component along the push
    direction survives the mean over a turn:

        F = n / (2 pi) * F_pad * integral p(phi) cos(phi) dphi = n F_pad (cos a - cos b) / (pi r)

    with ``a = w/2 - r`` and ``b = w/2``; for ``r -> 0`` it is ``n F_pad sin(w/2) / pi``.
    """
    b = 0.5 * np.deg2rad(min(window_deg, 360.0))
    r = min(np.deg2rad(ramp_deg), b)
    a = b - r
    if r < 1e-9:
        integral = 2.0 * np.sin(b)
    else:
        integral = 2.0 * (np.cos(a) - np.cos(b)) / r
    return float(n_ribs * force_N * integral / (2.0 * np.pi))


@dataclass(frozen=True)
class SteeringModel:
    """Side force to hole curvature (see the module docstring). Curvatures in rad/m."""

    dls_max_deg_per_30m: float
    side_force_at_max_N: float
    build_tendency_deg_per_30m: float = 0.0
    walk_deg_per_30m: float = 0.0

    def curvature(self, force_xy_N: Array) -> Array:
        """The hole frame curvature ``[k_high, k_right]`` (rad/m) for a side force (N)."""
        fx, fy = float(force_xy_N[0]), float(force_xy_N[1])
        mag = math.hypot(fx, fy)
        k_max = dls_to_curvature(self.dls_max_deg_per_30m)
        kx = dls_to_curvature(self.build_tendency_deg_per_30m)
        ky = dls_to_curvature(self.walk_deg_per_30m)
        if mag > 0.0 and self.side_force_at_max_N > 0.0:
            gain = min(mag / self.side_force_at_max_N, 1.0) * k_max / mag
            kx, ky = kx + gain * fx, ky + gain * fy
        return np.array([kx, ky])

    def dls(self, force_xy_N: Array) -> float:
        """Dogleg severity (deg/30 m) for a side force (N)."""
        return float(curvature_to_dls(float(np.hypot(*self.curvature(force_xy_N)))))


def tangent(inc_rad: float, azi_rad: float) -> Array:
    """Unit tangent ``[sin I cos A, sin I sin A, cos I]`` (NED)."""
    si = np.sin(inc_rad)
    return np.array([si * np.cos(azi_rad), si * np.sin(azi_rad), np.cos(inc_rad)])


def _floats(v: Array) -> list[float]:
    """The components of a vector as Python floats (the same numbers: scalar arithmetic on them
    rounds as numpy's element by element, without numpy's per-scalar overhead)."""
    return v.tolist() if isinstance(v, np.ndarray) else [float(c) for c in v]


def survey_angles(t: Array, azi_before: float) -> tuple[float, float]:
    """Inclination and azimuth (radians, azimuth in ``[0, 2 pi)``) of a unit tangent; where the
    tangent is vertical the azimuth is undefined and ``azi_before`` is kept."""
    x, y, z = _floats(t)
    horizontal = float(np.hypot(x, y))
    inc = float(np.arctan2(horizontal, z))
    # (turn_float: Python's % on floats, which is numpy's mod bit for bit, without a numpy scalar)
    azi = turn_float(float(np.arctan2(y, x))) if horizontal > VERTICAL_SIN else azi_before
    return inc, azi


def hole_rotation(inc_rad: float, azi_rad: float) -> Rotation:
    """The hole frame ``C_nb = Rz(A) Ry(I)``: z along the hole downhole, x to the high side."""
    return Rotation.from_euler("ZY", [azi_rad, inc_rad])


def hole_quat(inc_rad: float, azi_rad: float) -> Array:
    """:func:`hole_rotation` as a scalar-first quaternion, in closed form (the simulator needs it
    every control block): ``q_z(A) q_y(I) = [ca cb, -sa sb, ca sb, sa cb]``, ``a = A/2, b = I/2``."""
    ca, sa = math.cos(0.5 * azi_rad), math.sin(0.5 * azi_rad)
    cb, sb = math.cos(0.5 * inc_rad), math.sin(0.5 * inc_rad)
    q = np.array([ca * cb, -sa * sb, ca * sb, sa * cb])
    return q if q[0] >= 0.0 else -q


def quat_rotvec_between(q1: Array, q2: Array) -> Array:
    """The rotation vector of ``q1^* q2`` (scalar-first unit quaternions): the turn from frame 1
    to frame 2, in frame 1's axes."""
    w1, x1, y1, z1 = _floats(q1)
    w2, x2, y2, z2 = _floats(q2)
    w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
    vx = w1 * x2 - x1 * w2 - y1 * z2 + z1 * y2
    vy = w1 * y2 - y1 * w2 - z1 * x2 + x1 * z2
    vz = w1 * z2 - z1 * w2 - x1 * y2 + y1 * x2
    if w < 0.0:
        w, vx, vy, vz = -w, -vx, -vy, -vz
    v = np.array([vx, vy, vz])
    n = math.sqrt(float(v @ v))
    return v * (2.0 * math.atan2(n, w) / n) if n > 1e-300 else 2.0 * v


def rotate_to_frame(q: Array, v: Array) -> Array:
    """``C^T v`` for the frame of scalar-first unit quaternion ``q`` (``C`` from the frame to NED)."""
    w, x, y, z = _floats(q)
    a, b, c = _floats(v)
    return np.array([
        (1 - 2 * (y * y + z * z)) * a + 2 * (x * y + w * z) * b + 2 * (x * z - w * y) * c,
        2 * (x * y - w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z + w * x) * c,
        2 * (x * z + w * y) * a + 2 * (y * z - w * x) * b + (1 - 2 * (x * x + y * y)) * c,
    ])  # fmt: skip


def _norm(v: Array) -> float:
    """``np.linalg.norm`` of a vector, which is ``sqrt(v.dot(v))``, without its checks (the
    simulator runs it every control block): the same number."""
    return math.sqrt(float(v.dot(v)))


def _slerp(t1: Array, t2: Array, f: float) -> Array:
    """Unit vector ``f`` of the way along the great circle from ``t1`` to ``t2``."""
    c = min(max(float(t1 @ t2), -1.0), 1.0)
    beta = float(np.arccos(c))
    if beta < 1e-12:
        v = t1 + f * (t2 - t1)
    else:
        # (sin((1 - f) beta) t1 + sin(f beta) t2) / sin(beta), component by component (libm's
        # sin is numpy's float64 one: tests/test_sim_kernels.py checks it)
        a, b, d = math.sin((1.0 - f) * beta), math.sin(f * beta), math.sin(beta)
        v = np.array([(a * p + b * q) / d for p, q in zip(_floats(t1), _floats(t2), strict=True)])
    return v / _norm(v)


class Borehole:
    """The bit's path: stations of measured depth and unit tangent (NED), drilled leg by leg.
    The stations are Python lists, searched with :mod:`bisect` (``np.searchsorted`` on a list
    converts all of it first: at 30 m/h the simulator keeps some 6,000 stations, a control block
    looks them up three times).

    Parameters
    ----------
    md_m : the bit's measured depth at the start.
    inc_rad, azi_rad : the hole's attitude there (and everywhere above it: the hole so far is straight).
    """

    def __init__(self, md_m: float, inc_rad: float, azi_rad: float) -> None:
        self.md: list[float] = [float(md_m)]
        self.t: list[Array] = [tangent(inc_rad, azi_rad)]
        self.azi: list[float] = [turn_float(float(azi_rad))]
        self.inc: list[float] = [float(inc_rad)]

    @property
    def bit_md_m(self) -> float:
        return self.md[-1]

    def drill(self, dmd_m: float, k_hole_xy: Array) -> None:
        """Drill ``dmd_m`` further at constant curvature ``k_hole_xy`` (rad/m, the bit's hole frame)."""
        if dmd_m <= 0.0:
            return
        inc, azi = self.inc[-1], self.azi[-1]
        ci, si, ca, sa = math.cos(inc), math.sin(inc), math.cos(azi), math.sin(azi)
        k0, k1 = float(k_hole_xy[0]), float(k_hole_xy[1])
        t0 = self.t[-1]
        # dt/ds, normal to t0: high k0 + right k1, with the hole's x (high) = [ci ca, ci sa, -si]
        # and y (right) = [-sa, ca, 0] in NED, component by component
        k_ned = [ci * ca * k0 + -sa * k1, ci * sa * k0 + ca * k1, -si * k0 + 0.0 * k1]
        kappa = _norm(np.array(k_ned))
        if kappa * dmd_m < 1e-15:
            t1 = t0.copy()
        else:
            angle = kappa * dmd_m  # t1 = cos(angle) t0 + sin(angle) k_ned / kappa, normalised
            c, sn = math.cos(angle), math.sin(angle)
            t1 = np.array([c * p + sn * (q / kappa) for p, q in zip(_floats(t0), k_ned, strict=True)])
            t1 /= _norm(t1)
        inc1, azi1 = survey_angles(t1, azi)
        self.md.append(self.md[-1] + float(dmd_m))
        self.t.append(t1)
        self.inc.append(inc1)
        self.azi.append(azi1)

    def tangent_at(self, md_m: float) -> Array:
        """The hole's unit tangent at depth ``md_m`` (above the first station: the first tangent)."""
        md = self.md
        if md_m <= md[0]:
            return self.t[0].copy()
        if md_m >= md[-1]:
            return self.t[-1].copy()
        i = bisect.bisect_right(md, md_m)  # md[i-1] <= md_m < md[i]
        f = (md_m - md[i - 1]) / (md[i] - md[i - 1])
        return _slerp(self.t[i - 1], self.t[i], f)

    def attitude_at(self, md_m: float) -> tuple[float, float]:
        """Inclination and azimuth (radians) of the hole at ``md_m``."""
        md = self.md
        i = min(max(bisect.bisect_right(md, md_m), 1), len(md)) - 1
        return survey_angles(self.tangent_at(md_m), self.azi[i])

    def prune(self, keep_from_md_m: float) -> None:
        """Forget stations wholly above ``keep_from_md_m`` (the simulator only looks a few metres back)."""
        i = bisect.bisect_right(self.md, keep_from_md_m) - 1
        if i > 0:
            del self.md[:i], self.t[:i], self.azi[:i], self.inc[:i]


class RevolutionMean:
    """The mean side force over the last whole turn of the collar (or the last ``max_s`` seconds
    when it turns slower than that: sliding, a stuck bit), from control-block sums (running
    totals: constant work per block)."""

    def __init__(self, max_s: float) -> None:
        self.max_s = max_s
        self._blocks: deque[tuple[float, float, float, float]] = deque()  # (Fx s, Fy s, s, turn rad)
        self._fx = self._fy = self._span = self._turn = 0.0

    def add(self, force_integral_Ns: tuple[float, float] | Array, seconds: float, turn_rad: float) -> Array:
        """Add one block and return the mean force (N) over the last turn."""
        fx, fy = float(force_integral_Ns[0]), float(force_integral_Ns[1])
        turn = abs(float(turn_rad))
        self._blocks.append((fx, fy, float(seconds), turn))
        self._fx += fx
        self._fy += fy
        self._span += seconds
        self._turn += turn
        while len(self._blocks) > 1:
            ox, oy, s0, a0 = self._blocks[0]
            if self._turn - a0 >= 2 * np.pi or self._span - s0 >= self.max_s:
                self._blocks.popleft()
                self._fx -= ox
                self._fy -= oy
                self._span -= s0
                self._turn -= a0
            else:
                break
        span = max(self._span, 1e-12)
        return np.array([self._fx / span, self._fy / span])
