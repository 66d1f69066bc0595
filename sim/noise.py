"""The paper's colored accelerometer noise model (section 1, eqs. 1-5), vectorised and incremental.

The quartz-flex servo accelerometer of eq. (1),

    G(s) = Rc S0 (1 + Gamma s) / (M s^2 + (zeta + S0 Gamma B L) s + (chi + S0 B L)),

is used normalised to unit DC gain, ``G(s) / G(0)``: ``Rc`` and ``S0`` only set the volts per
m/s^2 of the raw output, which a calibrated tool divides out. It is discretised with
``scipy.signal.cont2discrete`` (bilinear) at the stream's sample interval. ``scipy.signal`` (0.5 s
to import) is imported by the functions that call it, not with this module, which the filters'
modules import for :class:`NoiseParams` (issue 18).

With the rotation phase ``theta(t) = integral of 2 pi n(t) / 60 dt`` (``n`` in r/min):

- mesh vibration, eq. (2): ``psi = sin(3 theta)`` (frequency ``f = 3 n / 60 = n / 20`` Hz)
- rpm fluctuation and rib actuation, eq. (3):
  ``phi = iota / (D + 1) (|sin(theta + pi/3)| + |sin(theta + 5 pi/12)|)``, ``D`` = variance of ``n``
- axial, eq. (4): ``P1 = xi G*(psi) + a_res cos(theta) + J(t)``
- lateral, eq. (5): ``P2 = xi G*(psi + phi) + a_res cos(theta) + J(t)``
- second lateral (not in the paper): ``P3(theta) = P2(theta - pi/2)``, the same collar-fixed
  excitation seen by an accelerometer a quarter turn further round.

``G*`` is the accelerometer's response to the input (the paper's inverse Laplace transform; its
steady-state in-phase gain is the paper's ``F``, :func:`paper_F`). ``P1`` goes on the tool z axis
(axial), ``P2`` on x, ``P3`` on y. docs/paper.md lists each reading of a misprint.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rssbench.errors import InputError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class NoiseParams:
    """Parameters of the colored-noise model; the paper gives no numbers, these are ours.

    The accelerometer values describe a navigation-grade quartz-flex servo accelerometer
    (QA-2000 class): 0.6 g proof mass, closed-loop natural frequency about 400 Hz, damping
    ratio about 0.7, flexure stiffness a small fraction of the servo stiffness. The excitation
    amplitudes give lateral vibration of about 0.2 g RMS, typical of a steering BHA at 60 r/min.
    """

    M: float = 6.0e-4  #: proof mass, kg
    zeta: float = 0.02  #: mechanical (gas-film) damping coefficient, N s/m
    chi: float = 2.0  #: flexure spring stiffness, N/m
    B: float = 0.6  #: magnetic induction in the torquer gap, T
    L: float = 1.5  #: torquer coil wire length, m
    Rc: float = 250.0  #: readout (conversion) resistance, ohm
    S0: float = 4210.0  #: servo static gain, A/m
    Gamma: float = 5.5e-4  #: servo lead time constant, s
    xi: float = 1.5  #: vibration amplification: mesh excitation amplitude, m/s^2
    iota: float = 2.0  #: gain of the rpm-fluctuation / rib term (dimensionless; scaled by xi)
    residual_mps2: float = 0.3  #: amplitude of the once-per-turn residual term (the paper's "M g")
    J: float = 0.3  #: initial value of the exponentially decaying term, m/s^2
    J_tau_s: float = 5.0  #: decay time constant of that term, s
    rpm_var_tau_s: float = 10.0  #: time constant of the running rpm variance D(n), s

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str = "noise") -> NoiseParams:
        """Defaults overridden by ``values``; unknown keys or non-positive values are errors."""
        known = {f.name for f in fields(cls)}
        out = cls()
        for key, value in values.items():
            if key not in known:
                raise InputError(f"{source}.{key}: unknown key, expected one of {sorted(known)}")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InputError(f"{source}.{key}: {value!r} is not a number")
            nonneg = key in {"zeta", "xi", "iota", "residual_mps2", "J"}
            if not (np.isfinite(value) and (value >= 0.0 if nonneg else value > 0.0)):
                bound = ">= 0" if nonneg else "> 0"
                raise InputError(
                    f"{source}.{key}: {value!r} is out of range, expected a finite value {bound}"
                )
            out = replace(out, **{key: float(value)})
        return out

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def transfer_function(p: NoiseParams) -> tuple[Array, Array]:
    """Numerator and denominator of eq. (1), highest power first (un-normalised)."""
    bl = p.B * p.L
    num = np.array([p.Rc * p.S0 * p.Gamma, p.Rc * p.S0])
    den = np.array([p.M, p.zeta + p.S0 * p.Gamma * bl, (1.0 + p.S0 * bl / p.chi) * p.chi])
    return num, den


def normalised_transfer_function(p: NoiseParams) -> tuple[Array, Array]:
    """``G(s) / G(0)``: unit gain at DC, so its output is in m/s^2 like its input."""
    num, den = transfer_function(p)
    dc = num[-1] / den[-1]
    return num / dc, den


def paper_F(p: NoiseParams, l_rps: ArrayLike) -> Array:
    """The paper's ``F`` of eq. (4), as printed once its brackets are put right: ``Re G(j l)``.

    With ``beta = B L``: ``F = Rc S0 [(S0 beta Gamma^2 + zeta Gamma - M) l^2 + S0 beta + chi] /
    (M^2 l^4 + [(S0 Gamma beta + zeta)^2 - 2 M (S0 beta + chi)] l^2 + (S0 beta + chi)^2)``.
    """
    l2 = np.asarray(l_rps, dtype=np.float64) ** 2
    beta = p.B * p.L
    k = p.S0 * beta + p.chi
    c = p.S0 * p.Gamma * beta + p.zeta
    num = p.Rc * p.S0 * ((p.S0 * beta * p.Gamma**2 + p.zeta * p.Gamma - p.M) * l2 + k)
    den = p.M**2 * l2**2 + (c**2 - 2.0 * p.M * k) * l2 + k**2
    return num / den


def discrete_accelerometer(p: NoiseParams, dt_s: float) -> tuple[Array, Array]:
    """``(b, a)`` of the normalised eq. (1) discretised with the bilinear transform at ``dt_s``."""
    from scipy import signal

    num, den = normalised_transfer_function(p)
    b, a, _ = signal.cont2discrete((num, den), dt_s, method="bilinear")
    b = np.ravel(b)
    return b / a[0], a / a[0]


def _excitation(theta: Array, d_var: Array, t: Array, p: NoiseParams) -> tuple[Array, Array]:
    """Inputs to the accelerometer filter ``(N, 3)`` and the direct terms ``(N, 3)`` (x, y, z)."""
    gain = p.iota / (d_var + 1.0)

    def lateral_in(th: Array) -> Array:
        phi = gain * (np.abs(np.sin(th + np.pi / 3.0)) + np.abs(np.sin(th + 5.0 * np.pi / 12.0)))
        return p.xi * (np.sin(3.0 * th) + phi)

    j_term = p.J * np.exp(-t / p.J_tau_s)
    quarter = theta - np.pi / 2.0
    u = np.stack([lateral_in(theta), lateral_in(quarter), p.xi * np.sin(3.0 * theta)], axis=-1)
    direct = np.stack(
        [
            p.residual_mps2 * np.cos(theta) + j_term,
            p.residual_mps2 * np.cos(quarter) + j_term,
            p.residual_mps2 * np.cos(theta) + j_term,
        ],
        axis=-1,
    )
    return u, direct


class ColoredNoise:
    """The noise model over a whole uniformly sampled series (:meth:`generate`) or sample by
    sample (:meth:`step`, what a filter uses live). Both give the same numbers.

    Parameters
    ----------
    params : model parameters.
    dt_s : sample interval the accelerometer filter is discretised at.
    """

    def __init__(self, params: NoiseParams, dt_s: float) -> None:
        if not dt_s > 0.0:
            raise InputError(f"noise model dt_s: {dt_s!r}, expected > 0")
        self.params = params
        self.dt_s = float(dt_s)
        self.b, self.a = discrete_accelerometer(params, self.dt_s)
        self._alpha = 1.0 - np.exp(-self.dt_s / params.rpm_var_tau_s)
        self._z = np.zeros((2, 3))
        self._out = np.zeros(3)
        self.reset()

    # -- whole series ---------------------------------------------------------------------------
    def generate(self, t_s: ArrayLike, rpm: ArrayLike) -> Array:
        """Noise ``(N, 3)`` (m/s^2, tool x, y, z) for time ``t_s`` and rotary speed ``rpm`` (r/min)."""
        from scipy import signal

        t = np.asarray(t_s, dtype=np.float64)
        n = np.asarray(rpm, dtype=np.float64)
        if t.ndim != 1 or n.shape != t.shape:
            raise InputError(f"noise model: t_s {t.shape} and rpm {n.shape}, expected equal (N,) shapes")
        if t.size > 1 and not np.allclose(np.diff(t), self.dt_s, rtol=1e-6, atol=1e-12):
            raise InputError(f"noise model t_s: not uniformly sampled at dt_s={self.dt_s}")
        omega = 2.0 * np.pi * n / 60.0
        # Rotation phase: trapezoidal integral of the rotary speed, from 0 at the first sample.
        theta = np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * self.dt_s)])
        d_var = self._running_variance(n)
        u, direct = _excitation(theta, d_var, t - t[0], self.params)
        return signal.lfilter(self.b, self.a, u, axis=0) + direct

    def _running_variance(self, n: Array) -> Array:
        from scipy import signal

        a = self._alpha
        zi1 = signal.lfiltic([a], [1.0, a - 1.0], [n[0]], [n[0]])
        m1 = signal.lfilter([a], [1.0, a - 1.0], n, zi=zi1)[0]
        zi2 = signal.lfiltic([a], [1.0, a - 1.0], [n[0] ** 2], [n[0] ** 2])
        m2 = signal.lfilter([a], [1.0, a - 1.0], n * n, zi=zi2)[0]
        return np.maximum(m2 - m1 * m1, 0.0)

    # -- sample by sample -----------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the state before the first sample."""
        self._z[:] = 0.0
        self._k = 0
        self._t0 = 0.0
        self._theta = 0.0
        self._omega_prev = 0.0
        self._m1 = 0.0
        self._m2 = 0.0

    def step(self, t_s: float, rpm: float) -> Array:
        """Noise of the next sample (a view of an internal buffer: copy it to keep it)."""
        omega = 2.0 * np.pi * rpm / 60.0
        if self._k == 0:
            self._t0 = t_s
            self._m1, self._m2 = rpm, rpm * rpm
        else:
            self._theta += 0.5 * (omega + self._omega_prev) * self.dt_s
            a = self._alpha
            self._m1 = a * rpm + (1.0 - a) * self._m1
            self._m2 = a * rpm * rpm + (1.0 - a) * self._m2
        self._omega_prev = omega
        self._k += 1
        d_var = max(self._m2 - self._m1 * self._m1, 0.0)
        u, direct = _excitation(
            np.array([self._theta]), np.array([d_var]), np.array([t_s - self._t0]), self.params
        )
        b, a, z = self.b, self.a, self._z
        # Direct form II transposed, the recursion scipy.signal.lfilter runs.
        y = b[0] * u[0] + z[0]
        z[0] = b[1] * u[0] + z[1] - a[1] * y
        z[1] = b[2] * u[0] - a[2] * y
        np.add(y, direct[0], out=self._out)
        return self._out
