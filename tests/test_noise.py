"""The paper's noise model: transfer function, the paper's F, spectra, and live == offline."""

import numpy as np
import pytest
from scipy import signal

from rssbench.errors import InputError
from rssbench.sim.noise import (
    ColoredNoise,
    NoiseParams,
    discrete_accelerometer,
    normalised_transfer_function,
    paper_F,
    transfer_function,
)

P = NoiseParams()


def test_accelerometer_is_a_plausible_quartz_flex_servo():
    num, den = normalised_transfer_function(P)
    wn = np.sqrt(den[2] / den[0])
    damping = den[1] / (2 * np.sqrt(den[0] * den[2]))
    assert 300 < wn / (2 * np.pi) < 600  # closed-loop bandwidth of a QA-2000 class sensor
    assert 0.5 < damping < 0.9
    _, h = signal.freqs(num, den, [0.0, 2 * np.pi * 3.0])
    assert abs(h[0]) == pytest.approx(1.0)  # unit DC gain: output in m/s^2
    assert abs(h[1]) == pytest.approx(1.0, abs=1e-3)  # flat at the 3 Hz mesh frequency


@pytest.mark.parametrize("f_hz", [0.5, 3.0, 50.0, 400.0, 2000.0])
def test_paper_F_is_the_real_part_of_G(f_hz):
    l_rps = 2 * np.pi * f_hz
    _, h = signal.freqs(*transfer_function(P), [l_rps])
    assert paper_F(P, l_rps) == pytest.approx(h[0].real, rel=1e-10)


def test_discretised_filter_matches_continuous_response():
    """Steady-state amplitude and phase of a sinusoid through the bilinear discretisation at 10 kHz
    vs scipy.signal.freqs of the continuous G(s)/G(0), at 150 Hz (well inside the bandwidth)."""
    dt, f = 1e-4, 150.0
    b, a = discrete_accelerometer(P, dt)
    t = np.arange(20000) * dt
    y = signal.lfilter(b, a, np.sin(2 * np.pi * f * t))[10000:]
    tt = t[10000:]
    # Least-squares fit of y = A sin + B cos
    m = np.column_stack([np.sin(2 * np.pi * f * tt), np.cos(2 * np.pi * f * tt)])
    c = np.linalg.lstsq(m, y, rcond=None)[0]
    _, h = signal.freqs(*normalised_transfer_function(P), [2 * np.pi * f])
    assert np.hypot(*c) == pytest.approx(abs(h[0]), rel=5e-3)
    assert np.arctan2(c[1], c[0]) == pytest.approx(np.angle(h[0]), abs=0.02)


def spectrum_peak_hz(x, dt):
    x = x - x.mean()
    f, pxx = signal.welch(x, fs=1 / dt, nperseg=4096)
    return f[np.argmax(pxx)]


@pytest.mark.parametrize("rpm", [60.0, 120.0])
def test_axial_noise_peaks_at_three_times_rotary_frequency(rpm):
    dt = 0.005
    t = np.arange(int(200 / dt)) * dt
    x = ColoredNoise(P, dt).generate(t, np.full_like(t, rpm))
    assert spectrum_peak_hz(x[:, 2], dt) == pytest.approx(rpm / 20.0, abs=0.1)


def test_lateral_rectified_term_has_the_expected_mean():
    """Mean of xi phi for constant rpm (D = 0): xi iota (mean|sin| + mean|sin|) = 4 xi iota / pi
    (the mesh term averages to zero)."""
    dt = 0.01
    t = np.arange(60000) * dt
    p = NoiseParams(residual_mps2=0.0, J=0.0)
    x = ColoredNoise(p, dt).generate(t, np.full_like(t, 60.0))
    assert x[:, 0].mean() == pytest.approx(4 * p.xi * p.iota / np.pi, rel=2e-3)
    assert abs(x[:, 2].mean()) < 1e-3  # axial: no rib term
    # D(n) = var(n) in the denominator: more rpm variance, weaker rib term
    n = 60 + 3 * np.sign(np.sin(2 * np.pi * 0.5 * t))  # variance 9
    x2 = ColoredNoise(p, dt).generate(t, n)
    assert x2[3000:, 0].mean() == pytest.approx(4 * p.xi * p.iota / np.pi / 10.0, rel=0.05)


def test_third_axis_is_second_a_quarter_turn_later():
    dt = 0.01
    t = np.arange(20000) * dt
    x = ColoredNoise(NoiseParams(J=0.0), dt).generate(t, np.full_like(t, 60.0))
    lag = round(0.25 / dt)  # a quarter turn at 1 rev/s
    np.testing.assert_allclose(x[1000 + lag :, 1], x[1000:-lag, 0], atol=1e-9)


def test_decaying_term():
    dt = 0.01
    t = np.arange(3000) * dt
    p = NoiseParams(xi=0.0, iota=0.0, residual_mps2=0.0)
    x = ColoredNoise(p, dt).generate(t, np.full_like(t, 60.0))
    np.testing.assert_allclose(x[:, 2], p.J * np.exp(-t / p.J_tau_s), atol=1e-12)


def test_step_equals_generate():
    dt = 0.03
    t = np.arange(3000) * dt
    rng = np.random.default_rng(3)
    rpm = 60 + np.cumsum(rng.normal(0, 0.3, t.size))
    cn = ColoredNoise(P, dt)
    whole = cn.generate(t, rpm)
    live = np.array([cn.step(tk, nk).copy() for tk, nk in zip(t, rpm, strict=True)])
    np.testing.assert_allclose(live, whole, atol=1e-11)
    cn.reset()
    again = np.array([cn.step(tk, nk).copy() for tk, nk in zip(t, rpm, strict=True)])
    np.testing.assert_array_equal(again, live)


def test_overrides_and_validation():
    p = NoiseParams.from_dict({"xi": 3.0, "M": 1e-3})
    assert p.xi == 3.0 and p.M == 1e-3 and p.iota == NoiseParams().iota
    with pytest.raises(InputError, match=r"noise\.bogus: unknown key"):
        NoiseParams.from_dict({"bogus": 1.0})
    with pytest.raises(InputError, match=r"noise\.M: -1\.0 is out of range, expected a finite value > 0"):
        NoiseParams.from_dict({"M": -1.0})
    with pytest.raises(InputError, match=r"noise\.xi: 'big' is not a number"):
        NoiseParams.from_dict({"xi": "big"})
    with pytest.raises(InputError, match="not uniformly sampled"):
        ColoredNoise(P, 0.01).generate(np.array([0.0, 0.01, 0.03]), np.full(3, 60.0))
