"""The attitude controller: inclination and azimuth to a steering command (target toolface,
steering ratio), once per steering cycle.

It steers in the space of hole curvature, where the tool acts (``rssbench.sim.borehole``): from
the measured attitude ``(I, A)`` and the target ``(I*, A*)``, the error in the plane normal to
the hole is ``e = [I* - I, (A* - A) sin I]`` (high side, right side; radians). The command is the
curvature that would remove it over ``lookahead_m`` of hole, plus an integral of it that learns
the formation's tendency (a hold fights a steady build or walk with no steady error):

    k = e / L + (1 / (L T)) integral e ds          (L = lookahead_m, T = integral_m; per metre)

The toolface is the direction of ``k``, the steering ratio its size over the tool's maximum
(``DLS_max``), clipped to the planned rate (``rate_deg_per_30m``, at most ``DLS_max``; the
integral stops growing while the command is clipped: no wind-up). A kinematic tool follows
``k`` at once, so the error decays as ``exp(-s / L)`` with no overshoot; what delays it (the
sensor behind the bit, the filter's lag, the duty cycle's period) sets how short ``L`` may be:
several metres, not one.

Modes: ``hold`` keeps the attitude the controller first measured (or the targets given);
``build`` steers to ``target_inc_deg`` / ``target_azi_deg`` and holds there. A target azimuth is
not used near vertical (``sin I < 0.05``), where azimuth is ill-defined; the controller then
steers the inclination alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rssbench.sim.angles import turn_float
from rssbench.sim.borehole import dls_to_curvature
from rssbench.sim.ribs import Steer

#: below this sine of the inclination the azimuth error is not used
NEAR_VERTICAL_SIN = 0.05


@dataclass
class ControllerState:
    """What the controller knows between cycles (exposed for logs and tests)."""

    target_inc_rad: float | None = None
    target_azi_rad: float | None = None
    integral_rad_m: np.ndarray | None = None  #: the integral of the error over measured depth
    last_md_m: float | None = None
    command: Steer | None = None
    cycle: int = -1


class AttitudeController:
    """Inclination / azimuth hold and build-and-hold (see the module docstring).

    Parameters
    ----------
    mode : ``"hold"`` or ``"build"``.
    dls_max_deg_per_30m : the tool's maximum dogleg severity (a steering ratio of 1).
    cycle_s : the steering cycle: the command is recomputed at the start of each.
    target_inc_deg, target_azi_deg : the targets (``build``; optional for ``hold``: default, the
        first attitude measured).
    lookahead_m, integral_m : the gains ``L`` and ``T`` above.
    rate_deg_per_30m : the most dogleg severity the controller asks for (a planned build rate);
        0: the tool's maximum.
    hold_azimuth : steer the azimuth too (off: inclination only, the toolface 0 or 180 deg).
    """

    def __init__(
        self,
        mode: str,
        dls_max_deg_per_30m: float,
        cycle_s: float,
        target_inc_deg: float | None = None,
        target_azi_deg: float | None = None,
        lookahead_m: float = 3.0,
        integral_m: float = 12.0,
        hold_azimuth: bool = True,
        rate_deg_per_30m: float = 0.0,
    ) -> None:
        if mode not in ("hold", "build"):
            raise ValueError(f"controller mode {mode!r}, expected 'hold' or 'build'")
        self.mode = mode
        self.k_max = dls_to_curvature(dls_max_deg_per_30m)
        self.k_limit = dls_to_curvature(rate_deg_per_30m) if rate_deg_per_30m > 0 else self.k_max
        self.k_limit = min(self.k_limit, self.k_max)
        self.cycle_s = cycle_s
        self.lookahead_m = lookahead_m
        self.integral_m = integral_m
        self.hold_azimuth = hold_azimuth
        self.state = ControllerState(
            None if target_inc_deg is None else np.deg2rad(target_inc_deg),
            None if target_azi_deg is None else np.deg2rad(target_azi_deg),
        )

    def update(self, t_s: float, md_m: float, inc_rad: float, azi_rad: float) -> Steer:
        """The command for time ``t_s``: recomputed from the attitude measured at depth ``md_m``
        when a new steering cycle starts, else the cycle's command unchanged."""
        st = self.state
        cycle = int(np.floor(t_s / self.cycle_s))
        if st.command is not None and cycle == st.cycle:
            return st.command
        st.cycle = cycle
        if st.target_inc_rad is None:
            st.target_inc_rad = inc_rad
        if st.target_azi_rad is None:
            st.target_azi_rad = azi_rad
        sin_i = float(np.sin(inc_rad))
        e_high = st.target_inc_rad - inc_rad
        e_right = math.remainder(st.target_azi_rad - azi_rad, 2 * math.pi) * sin_i
        if not self.hold_azimuth or sin_i < NEAR_VERTICAL_SIN:
            e_right = 0.0
        e = np.array([e_high, e_right])
        if st.integral_rad_m is None:
            st.integral_rad_m = np.zeros(2)
        L, T = self.lookahead_m, self.integral_m
        ds = 0.0 if st.last_md_m is None else max(md_m - st.last_md_m, 0.0)
        st.last_md_m = md_m
        trial = st.integral_rad_m + e * ds
        k = e / L + trial / (L * T)
        size = float(np.hypot(*k))
        if size <= self.k_limit:
            st.integral_rad_m = trial  # no wind-up: the integral grows only while not saturated
        ratio = min(size, self.k_limit) / self.k_max if self.k_max > 0 else 0.0
        tf = float(np.rad2deg(turn_float(float(np.arctan2(k[1], k[0]))))) if size > 0 else 0.0
        st.command = Steer(tf, ratio)
        return st.command
