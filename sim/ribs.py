"""The pads' timing: which rib pushes how hard at each instant, for a target toolface and a
steering ratio. One definition for the scenario's schedule, the CAN steering command that
``hil emulate`` obeys and the attitude controller (``rssbench.sim.control``).

- **Window.** A rib pushes while it is within half the window of the push direction (opposite
  the target toolface: the wall's reaction pushes the bit toward the target), at full force over
  the plateau and ramping over ``ramp_deg`` at the window's edges (hydraulic valve opening).
- **Steering ratio** is a duty cycle, everywhere: the tool steers (the window above) for the first
  ``ratio`` of each steering cycle (``ribs.steering_cycle_s``) and rests (pads in) for the rest, so
  the revolution-mean side force, and the dogleg, scale with it (``rssbench.sim.borehole``). It
  is not a force scale: the pads always push at full pressure when they push.
- **Lead.** A pad takes time to cross the gap to the wall (the hydraulic flow limits its speed to
  ``force / damping`` times the valve's opening), so its force starts late while it still ends
  with the window, and the side force points past the target, in the direction of rotation.
  The schedule opens the window early by that lag: the direction of the force the pad delivers,
  from its travel across the gap at the spin rate (:meth:`RibTiming._lag`, ``ribs.lead =
  "hydraulic"``). By default (``"adaptive"``) the tool also corrects that estimate with the
  direction of the force it measures on its pads (:meth:`RibTiming.learn`): pad contact, the
  walls and the collar's own motion make the real lag differ from the hydraulic one.
  ``"none"`` turns the lead off, ``"fixed"`` uses ``ribs.lead_deg``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rssbench.sim.bha_model import RIB_POSITIONS_DEG
from rssbench.sim.scenario import RibSpec

#: a full turn, radians (defined here: the simulator imports nothing of the filters at import)
TWO_PI = 2.0 * math.pi

Array = NDArray[np.float64]

_BETA = np.deg2rad(RIB_POSITIONS_DEG)


@dataclass(frozen=True)
class Steer:
    """A steering command: push toward ``target_tf_deg`` at steering ratio ``ratio`` (the duty
    cycle); the tool times its own pads (what a ``steer_cmd`` frame asks of ``hil emulate``)."""

    target_tf_deg: float
    ratio: float


def wrap_angle(x: Array | float) -> Array | float:
    """An angle (or each of an array's) wrapped into ``[-pi, pi)``: ``mod(x + pi, 2 pi) - pi``
    (:func:`rssbench.filter.geometry.attitude.wrap_pi`'s numbers). A float stays a float, without
    numpy's scalar overhead: Python's ``%`` on floats is numpy's ``mod`` (``fmod``, then the divisor
    added where the signs differ), the same numbers. The simulator's one wrap helper."""
    if isinstance(x, float):
        return (x + math.pi) % TWO_PI - math.pi
    return np.mod(x + np.pi, TWO_PI) - np.pi


class Compiled:
    """A numba-compiled twin of the plain-Python function ``py_func``, compiled, or loaded from
    numba's cache, on its first call: importing the module that defines one does not import numba.

    It is compiled as the filter kernels are, with :data:`rssbench.filter.kernels.core.jit` (their
    options, and their cache: :mod:`rssbench.filter.kernels.jitcache`, imported before numba so
    that numba's cache folder is set when numba loads). :meth:`compiled` gives the dispatcher
    itself, for a caller that calls it every control block (no wrapper in between)."""

    def __init__(self, py_func: Callable[..., Any]) -> None:
        self.py_func = py_func
        self._jit: Callable[..., Any] | None = None
        self.__doc__ = py_func.__doc__

    def compiled(self) -> Callable[..., Any]:
        """The numba dispatcher (made on the first call)."""
        if self._jit is None:
            from rssbench.filter.kernels import jitcache  # noqa: F401  (first: numba's cache folder)
            from rssbench.filter.kernels.core import jit

            self._jit = jit(self.py_func)
        return self._jit

    def __call__(self, *args: Any) -> Any:
        return (self._jit or self.compiled())(*args)


def _pad_profile(
    theta: Array,
    beta: Array,
    push: float,
    half_window: float,
    ramp: float,
    t: Array,
    cycle: float,
    steer_s: float,
    out: Array,
) -> None:
    """:meth:`RibTiming.forces` for one push direction, step by step into ``out`` (K, ribs): the
    trapezoid ``clip((half_window - |wrap(theta + beta - push)|) / ramp, 0, 1)`` where the tool
    steers (``mod(t, cycle) < steer_s``, ``steer_s = ratio * cycle``), else 0. The operations
    are numpy's, one by one (``%`` on floats is ``np.mod``; the clip keeps NaN and -0 as
    ``np.clip`` does), so the same numbers; compiled as :data:`pad_profile`."""
    for i in range(theta.shape[0]):
        steering = t[i] % cycle < steer_s
        for j in range(beta.shape[0]):
            if not steering:
                out[i, j] = 0.0
                continue
            x = theta[i] + beta[j] - push
            x = (x + math.pi) % TWO_PI - math.pi
            p = (half_window - abs(x)) / ramp
            if p < 0.0:
                p = 0.0
            if p > 1.0:
                p = 1.0
            out[i, j] = p


#: :func:`_pad_profile`, compiled
pad_profile = Compiled(_pad_profile)


class RibTiming:
    """Pad forces (0..1 of full force) of the three ribs for a collar angle and a command.

    Parameters
    ----------
    ribs : the scenario's ribs.
    gap_m : the pad's travel to the wall where it pushes: the radial clearance, plus how far the
        collar stands off that wall while the pads push it toward the target.
    """

    #: the hydraulic lead is tabulated up to this spin rate (rad/s: 480 r/min) and interpolated
    LEAD_TABLE_RPS = 50.0
    #: the adaptive lead's time constant, seconds of steering
    TRIM_TAU_S = 10.0

    def __init__(self, ribs: RibSpec, gap_m: float) -> None:
        self.ribs = ribs
        self.half_window = 0.5 * np.deg2rad(ribs.window_deg)
        self.ramp = max(np.deg2rad(ribs.ramp_deg), 1e-9)
        self._half_window_f, self._ramp_f = float(self.half_window), float(self.ramp)  # for pad_profile
        self.pad_speed_mps = ribs.force_kN * 1e3 / ribs.damping_Nspm  # the pad's free speed
        self.gap_m = gap_m
        self._omega_table = np.linspace(0.0, self.LEAD_TABLE_RPS, 101)
        self._lag_table = np.array([self._lag(w) for w in self._omega_table])
        #: the learnt correction of the lead (``lead = "adaptive"``), radians (see :meth:`learn`)
        self.trim_rad = 0.0
        self._lead_fixed = float(np.deg2rad(ribs.lead_deg))  # lead = "fixed", radians

    def _lag(self, omega: float) -> float:
        """How far past the push direction the pad's force centre falls at spin rate ``omega``:
        the pad starts out when its window opens, at the free speed times the valve's opening
        (the trapezoid), and pushes only once it has crossed the gap; from then on its force is
        the schedule's, to the window's end. The force centre is the direction of the mean of
        ``p(phi) [cos phi, sin phi]`` over what it delivers (``phi`` from the push direction)."""
        b = self.half_window
        phi = np.linspace(-b, b, 2001)
        p = np.clip((b - np.abs(phi)) / self.ramp, 0.0, 1.0)
        if omega <= 0.0:
            return 0.0
        dphi = phi[1] - phi[0]
        x = np.cumsum(p * self.pad_speed_mps * dphi / omega)  # extension reached at each angle
        delivered = np.where(x >= self.gap_m, p, 0.0)
        if not delivered.any():
            return 0.0
        return float(np.arctan2(np.sum(delivered * np.sin(phi)), np.sum(delivered * np.cos(phi))))

    def lead_rad(self, omega_rps: float | Array) -> float | Array:
        """The angle the window opens early at spin rate ``omega_rps`` (see the module docstring):
        a float for a float (the simulator's case, once a block: no numpy scalars), else an array."""
        if isinstance(omega_rps, float):
            w = omega_rps
            if self.ribs.lead == "none":
                return 0.0 * w
            if self.ribs.lead == "fixed":  # np.sign's numbers: 1, -1, 0, or NaN
                sign = 1.0 if w > 0.0 else -1.0 if w < 0.0 else 0.0 if w == 0.0 else math.nan
                return self._lead_fixed * sign
            trim = self.trim_rad if self.ribs.lead == "adaptive" else 0.0
            lead = float(np.interp(abs(w), self._omega_table, self._lag_table)) + trim
            return math.copysign(lead, w) if w != 0.0 else 0.0
        if self.ribs.lead == "none":
            return 0.0 * np.asarray(omega_rps)
        if self.ribs.lead == "fixed":
            return np.deg2rad(self.ribs.lead_deg) * np.sign(omega_rps)
        trim = self.trim_rad if self.ribs.lead == "adaptive" else 0.0
        w = np.asarray(omega_rps, dtype=float)
        if w.ndim == 0:
            return float(self.lead_rad(float(w)))
        return np.sign(w) * (np.interp(np.abs(w), self._omega_table, self._lag_table) + trim)

    def learn(self, measured_tf_rad: float, target_tf_rad: float, seconds: float) -> None:
        """``lead = "adaptive"``: turn the lead toward the force direction the tool measures on its
        pads (their pressures, referred to its own toolface), with time constant ``TRIM_TAU_S``: a
        force past the target (a late pad) opens the window earlier. The hydraulic lag is what it
        learns; a toolface error of the tool's own estimate is invisible to it (the pads and
        their pressures are both referred to it)."""
        if self.ribs.lead != "adaptive":
            return
        err = math.remainder(measured_tf_rad - target_tf_rad, 2.0 * math.pi)  # in [-pi, pi]
        self.trim_rad = min(max(self.trim_rad + min(seconds / self.TRIM_TAU_S, 1.0) * err, -1.0), 1.0)

    def steering(self, t: Array, ratio: float) -> Array:
        """Whether the tool steers at times ``t``: the first ``ratio`` of each steering cycle."""
        cycle = self.ribs.steering_cycle_s
        return np.mod(t, cycle) < ratio * cycle

    def forces(
        self,
        t: Array,
        theta: Array,
        omega_rps: float | Array,
        target_tf_rad: float,
        ratio: float,
        out: Array | None = None,
    ) -> Array:
        """Pad forces ``(K, 3)`` at times ``t`` for a collar at toolface ``theta`` (its angle from
        the high side) turning at ``omega_rps``, steering toward ``target_tf_rad`` at ``ratio``.

        ``out``: an optional ``(K, 3)`` array to write them into (the simulator's per-block
        buffer: no allocation), returned. With one spin rate (a number, the simulator's case)
        they come from :data:`pad_profile`, compiled: the same numbers as the array expressions
        of the other case, in a microsecond instead of a dozen numpy calls.
        """
        if out is None:
            out = np.empty((np.shape(theta)[0], len(_BETA)))
        cycle = float(self.ribs.steering_cycle_s)
        if isinstance(omega_rps, float):  # the simulator's case: one spin rate, floats only
            push = target_tf_rad + math.pi - self.lead_rad(omega_rps)
            pad_profile(
                np.ascontiguousarray(theta, dtype=float),
                _BETA,
                push,
                self._half_window_f,
                self._ramp_f,
                np.ascontiguousarray(t, dtype=float),
                cycle,
                ratio * cycle,
                out,
            )
            return out
        theta = np.asarray(theta, dtype=float)
        push = target_tf_rad + np.pi - self.lead_rad(omega_rps)  # a number, or one per step
        if np.ndim(push) == 0:
            return self.forces(t, theta, float(omega_rps), target_tf_rad, ratio, out=out)
        offset = theta[:, None] + _BETA[None, :] - push[:, None]
        margin = self.half_window - np.abs(wrap_angle(offset))
        profile = np.clip(margin / self.ramp, 0.0, 1.0)  # trapezoid: ramps at the window's edges
        out[:] = np.where(self.steering(np.asarray(t), ratio)[:, None], profile, 0.0)
        return out
