"""Sensor-error chain applied on top of MuJoCo's ideal sensors, streaming in chunks.

One :class:`SensorChain` turns the ideal readings of one triaxial sensor (accelerometer in m/s^2
in the gravity convention, magnetometer in nT, gyro in rad/s; arrays ``(K, 3)`` on the tool x, y,
z axes) sampled at the physics rate into what the real sensor would output at its own rate.

Order of operations
-------------------
1. **Sensor dynamics** (optional, ``dynamics=(b, a)``, e.g. the quartz-flex accelerometer of
   :func:`rssbench.sim.noise.discrete_accelerometer` discretised at the physics interval): run
   per axis with :func:`scipy.signal.lfilter`.
2. **Anti-aliasing**: a causal 4th-order Butterworth low-pass (:func:`scipy.signal.butter`,
   ``output='sos'``) with cutoff ``0.4 x`` the output sample rate, run with
   :func:`scipy.signal.sosfilt`. Skipped when ``decimation == 1`` or ``anti_alias`` is False.
3. **Decimation**: keep the last physics sample of each block of ``decimation`` samples (the
   value at the output sample instant).
4. **Misalignment and scale factor**: ``v = diag(1 + s) @ M @ v`` with ``M`` the small-angle
   rotation :meth:`scipy.spatial.transform.Rotation.from_rotvec` of the drawn angles.
5. **Bias**: ``v = v + b + w_k``, with ``b`` the turn-on bias drawn at construction and ``w_k`` its
   random walk (``bias_walk``, in units/sqrt(s)): ``w_k = w_(k-1) + bias_walk sqrt(dt_out) n_k``
   from ``w_0 = 0``, one standard-normal step per output sample and axis, so that at output
   sample ``k`` (time ``k dt_out`` after the start) the walk's variance is ``bias_walk^2 k dt_out``.
6. **White noise**: ``v = v + noise * n`` with ``n`` standard normal, one draw per output
   sample and axis.
7. **Saturation**: any ``|v| > range`` is clipped to ``+-range`` and the sample flagged.
8. **Quantisation**: ``v`` rounded to the nearest multiple of the LSB (numpy's round half to
   even). Done after the clip, so with a ``range`` that is not a multiple of the LSB a clipped
   value may end up up to LSB/2 beyond ``range``.

Filter state is carried between :meth:`SensorChain.process` calls, and the filters of the first
chunk start from the steady state of its first sample (:func:`scipy.signal.lfilter_zi`,
:func:`scipy.signal.sosfilt_zi`), so a constant input passes unchanged from the first sample on.
Processing a run in chunks gives exactly the same numbers as processing it in one call.

Random draws
------------
At construction, from the passed Generator and in this order: bias ``standard_normal(3)``,
scale ``standard_normal(3)``, misalignment angles ``standard_normal(3)`` (each times its
1-sigma; all three are drawn even where the 1-sigma is 0, so the order never changes), then
one 128-bit seed (``integers(0, 2**32, size=4)``) for the chain's private noise Generator. The
per-sample white noise is drawn from that private Generator in :meth:`SensorChain.process`, chunk
by chunk, in output-sample order. The bias random walk's steps come from a second private
Generator, seeded from the same 128-bit seed with ``spawn_key=(1,)`` (``WALK_SPAWN_KEY``): no draw
is taken from the shared Generator for it, so a chain with the walk on or off leaves every other
number (its own white noise, the next chains' draws) unchanged bit for bit, and with
``bias_walk = 0`` no step is drawn at all. So several chains may share one Generator without the
order of their ``process`` calls changing any number, and :meth:`SensorChain.reset` replays the
same noise and walk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal
from scipy.spatial.transform import Rotation

from rssbench.errors import InputError

Array = NDArray[np.float64]

#: anti-aliasing low-pass: Butterworth order and cutoff as a fraction of the output sample rate
ANTI_ALIAS_ORDER = 4
ANTI_ALIAS_CUTOFF = 0.4

#: spawn key of the bias random walk's private Generator (the white noise's has none)
WALK_SPAWN_KEY = 1


@dataclass(frozen=True)
class AxisErrors:
    """One triaxial sensor's error model; the 1-sigma values are drawn once per run per axis."""

    bias: float = 0.0  #: 1-sigma of a constant bias per axis (units of the sensor)
    scale: float = 0.0  #: 1-sigma of a scale-factor error per axis (dimensionless)
    misalignment_deg: float = 0.0  #: 1-sigma of a small-angle misalignment about each axis, deg
    noise: float = 0.0  #: white-noise std per sample at the OUTPUT rate (units of the sensor)
    range: float = math.inf  #: saturation limit of ``|value|`` per axis (units of the sensor)
    quantisation: float = 0.0  #: LSB size (units of the sensor); 0 = no quantisation
    bias_walk: float = 0.0  #: random walk of the bias, units of the sensor per sqrt(s); 0 = none

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InputError(f"sensor errors.{f.name}: {value!r} is not a number")
            if f.name == "range":
                if not value > 0.0:  # inf allowed, NaN rejected
                    raise InputError(f"sensor errors.range: {value!r}, expected > 0 (inf = no limit)")
            elif not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"sensor errors.{f.name}: {value!r}, expected a finite value >= 0")


def _read_only(x: Array) -> Array:
    x = np.array(x, dtype=np.float64)
    x.setflags(write=False)
    return x


class SensorChain:
    """The error chain of one triaxial sensor (see the module docstring for the order).

    Parameters
    ----------
    errors : the sensor's error model.
    physics_dt_s : sample interval of the ideal input, s.
    decimation : physics samples per output sample (an int >= 1).
    rng : the run's seeded Generator; every random draw is taken from it at construction.
    anti_alias : run the anti-aliasing low-pass before decimating (ignored when decimation == 1).
    dynamics : optional ``(b, a)`` of a discrete sensor transfer function at ``physics_dt_s``,
        applied per axis before anything else.

    Attributes
    ----------
    drawn : the drawn errors, read-only: ``bias`` (3,), ``scale`` (3,), ``misalignment`` (3, 3)
        rotation matrix, and ``misalignment_rotvec_rad`` (3,), the rotation vector it came from.
    bias_now : the bias at the last output sample processed, read-only (3,): the turn-on bias plus
        the random walk so far (the turn-on bias before the first ``process`` call).
    output_dt_s : sample interval of the output, s.
    sos : the anti-aliasing filter's second-order sections, or None where it is skipped.
    """

    def __init__(
        self,
        errors: AxisErrors,
        physics_dt_s: float,
        decimation: int,
        rng: np.random.Generator,
        anti_alias: bool = True,
        dynamics: tuple[ArrayLike, ArrayLike] | None = None,
    ) -> None:
        if not isinstance(errors, AxisErrors):
            raise InputError(f"sensor chain errors: {type(errors).__name__}, expected AxisErrors")
        if not (isinstance(physics_dt_s, (int, float)) and math.isfinite(physics_dt_s) and physics_dt_s > 0):
            raise InputError(f"sensor chain physics_dt_s: {physics_dt_s!r}, expected a finite value > 0")
        if isinstance(decimation, bool) or not isinstance(decimation, (int, np.integer)) or decimation < 1:
            raise InputError(f"sensor chain decimation: {decimation!r}, expected an integer >= 1")
        if not isinstance(rng, np.random.Generator):
            raise InputError(f"sensor chain rng: {type(rng).__name__}, expected numpy.random.Generator")
        self.errors = errors
        self.physics_dt_s = float(physics_dt_s)
        self.decimation = int(decimation)
        self.output_dt_s = self.physics_dt_s * self.decimation

        # (1) sensor dynamics
        self._b: Array | None = None
        self._a: Array | None = None
        self._dyn_zi_unit: Array | None = None
        if dynamics is not None:
            b, a = (np.asarray(c, dtype=np.float64) for c in dynamics)
            if b.ndim != 1 or a.ndim != 1 or b.size == 0 or a.size == 0:
                raise InputError(f"sensor chain dynamics: b {b.shape}, a {a.shape}, expected 1-D non-empty")
            if not (np.all(np.isfinite(b)) and np.all(np.isfinite(a)) and a[0] != 0.0):
                raise InputError("sensor chain dynamics: b and a must be finite, with a[0] != 0")
            try:
                zi = signal.lfilter_zi(b, a)
            except np.linalg.LinAlgError:
                raise InputError("sensor chain dynamics: the filter has no finite DC steady state") from None
            self._b, self._a = b, a
            self._dyn_zi_unit = zi[:, None]  # (n, 1), times the first sample (3,)

        # (2) anti-aliasing
        self.sos: Array | None = None
        self._sos_zi_unit: Array | None = None
        if anti_alias and self.decimation > 1:
            fs = 1.0 / self.physics_dt_s
            cutoff_hz = ANTI_ALIAS_CUTOFF * fs / self.decimation
            self.sos = signal.butter(ANTI_ALIAS_ORDER, cutoff_hz, btype="low", output="sos", fs=fs)
            self._sos_zi_unit = signal.sosfilt_zi(self.sos)[:, :, None]  # (sections, 2, 1)

        # random draws, in the documented order
        bias = errors.bias * rng.standard_normal(3)
        scale = errors.scale * rng.standard_normal(3)
        rotvec = np.deg2rad(errors.misalignment_deg * rng.standard_normal(3))
        self._noise_seed = np.random.SeedSequence(rng.integers(0, 2**32, size=4).tolist())
        self._walk_seed = np.random.SeedSequence(self._noise_seed.entropy, spawn_key=(WALK_SPAWN_KEY,))
        self._walk_step = errors.bias_walk * math.sqrt(self.output_dt_s)
        m = Rotation.from_rotvec(rotvec).as_matrix()
        self.drawn: dict[str, Array] = {
            "bias": _read_only(bias),
            "scale": _read_only(scale),
            "misalignment": _read_only(m),
            "misalignment_rotvec_rad": _read_only(rotvec),
        }
        # (4) combined diag(1 + s) @ M, its columns used one by one (see _apply)
        self._gain = (1.0 + scale)[:, None] * m
        self._bias = bias

        self._dyn_zi: Array | None = None
        self._sos_zi: Array | None = None
        self._noise_rng = np.random.default_rng(self._noise_seed)
        self.reset()

    def reset(self) -> None:
        """Back to the state right after construction: same drawn errors, same noise to come."""
        self._dyn_zi = None
        self._sos_zi = None
        self._started = False
        self._noise_rng = np.random.default_rng(self._noise_seed)
        self._walk_rng = np.random.default_rng(self._walk_seed)
        self._walk = np.zeros(3)

    @property
    def bias_now(self) -> Array:
        return _read_only(self._bias + self._walk)

    def process(self, ideal: ArrayLike) -> tuple[Array, NDArray[np.bool_]]:
        """Run the next chunk of ideal readings through the chain.

        Parameters
        ----------
        ideal : (K, 3) at the physics rate, K a multiple of ``decimation`` (else InputError).

        Returns
        -------
        values : (K // decimation, 3) sensor output.
        saturated : (K // decimation,) True where any axis was clipped to ``range``.
        """
        x = np.asarray(ideal, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 3:
            raise InputError(f"sensor chain ideal: shape {x.shape}, expected (K, 3)")
        k = x.shape[0]
        if k % self.decimation:
            raise InputError(
                f"sensor chain ideal: K={k} samples is not a multiple of the decimation {self.decimation}"
            )
        if not np.all(np.isfinite(x)):
            raise InputError("sensor chain ideal: non-finite values (NaN or inf)")
        if k == 0:
            return np.zeros((0, 3)), np.zeros(0, dtype=bool)

        if not self._started:
            x0 = x[0][None, :]
            if self._dyn_zi_unit is not None:
                self._dyn_zi = self._dyn_zi_unit * x0
            if self._sos_zi_unit is not None:
                # the anti-aliasing filter sees the dynamics' output, which is at DC gain * x0
                dc = 1.0 if self._b is None else float(np.sum(self._b) / np.sum(self._a))
                self._sos_zi = self._sos_zi_unit * (dc * x0)[None, :, :]
            self._started = True

        # (1) dynamics
        if self._b is not None:
            x, self._dyn_zi = signal.lfilter(self._b, self._a, x, axis=0, zi=self._dyn_zi)
        # (2) anti-aliasing
        if self.sos is not None:
            x, self._sos_zi = signal.sosfilt(self.sos, x, axis=0, zi=self._sos_zi)
        # (3) decimation: the last sample of each block
        v = x[self.decimation - 1 :: self.decimation]
        # (4) misalignment and scale, written out per column so every row is computed the same
        # way whatever the chunk size (a BLAS matmul may change its summation with the size)
        g = self._gain
        v = v[:, 0:1] * g[:, 0] + v[:, 1:2] * g[:, 1] + v[:, 2:3] * g[:, 2]
        # (5) bias, and its random walk: a running sum carried between chunks, accumulated one
        # sample after the other (np.cumsum is sequential), so chunking never changes a number
        v += self._bias
        if self._walk_step > 0.0:
            steps = self._walk_step * self._walk_rng.standard_normal(v.shape)
            walk = np.cumsum(np.vstack([self._walk[None, :], steps]), axis=0)[1:]
            self._walk = walk[-1].copy()
            v += walk
        # (6) white noise
        e = self.errors
        if e.noise > 0.0:
            v += e.noise * self._noise_rng.standard_normal(v.shape)
        # (7) saturation
        saturated = np.any(np.abs(v) > e.range, axis=1)
        if math.isfinite(e.range):
            np.clip(v, -e.range, e.range, out=v)
        # (8) quantisation
        if e.quantisation > 0.0:
            v = np.round(v / e.quantisation) * e.quantisation
        return v, saturated
