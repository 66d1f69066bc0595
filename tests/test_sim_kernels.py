"""The simulator's per-block fast paths (``sim/ribs.py``, ``sim/mujoco_sim.py``, ``sim/borehole.py``)
against the plain forms they replace: each numba kernel equals its plain-Python form and the numpy
expressions it stands for, bit for bit, and the borehole's scalar arithmetic and bisect look-ups
equal the array code they replace."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from rssbench.errors import InputError
from rssbench.sim import borehole as bh
from rssbench.sim.bha_model import RETRACT_FRACTION
from rssbench.sim.mujoco_sim import (
    UNREAD_SENSORS,
    BhaSimulator,
    block_ok,
    drive_columns,
    fill_hole,
    retract_pads,
    runtime_model,
)
from rssbench.sim.ribs import _BETA, TWO_PI, RibTiming, pad_profile, wrap_angle
from rssbench.sim.scenario import RibSpec, Scenario, load_scenario, with_overrides

RNG = np.random.default_rng(2026)


def same(a, b) -> None:
    """Bit-identical arrays (NaN where NaN; 0.0 and -0.0 count as equal)."""
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b), strict=True)


def test_numpys_float64_sin_and_cos_are_libms():
    """What the compiled kernels and the borehole's scalar code rely on: ``math.sin`` (libm's, and
    numba's) gives numpy's float64 ``np.sin`` numbers, and the same for cos. Where this fails the
    simulator still runs, but its numbers differ from the array code's by an ulp."""
    x = np.concatenate([RNG.uniform(-10.0, 10.0, 20000), RNG.uniform(-1e4, 1e4, 20000)])
    same(np.sin(x), np.array([math.sin(v) for v in x.tolist()]))
    same(np.cos(x), np.array([math.cos(v) for v in x.tolist()]))


def test_wrap_of_a_float_is_the_arrays():
    x = np.concatenate([RNG.uniform(-50.0, 50.0, 5000), [-np.pi, np.pi, 0.0, -0.0, 3 * np.pi, -TWO_PI]])
    same(wrap_angle(x), np.array([wrap_angle(v) for v in x.tolist()]))
    assert isinstance(wrap_angle(1.0), float)


def _pad_reference(theta, push, half_window, ramp, t, cycle, ratio):
    """The array expressions :func:`pad_profile` replaces (``RibTiming.forces`` before it)."""
    offset = theta[:, None] + _BETA[None, :] - push
    profile = np.clip((half_window - np.abs(np.mod(offset + np.pi, 2 * np.pi) - np.pi)) / ramp, 0.0, 1.0)
    return np.where((np.mod(t, cycle) < ratio * cycle)[:, None], profile, 0.0)


@pytest.mark.parametrize("ratio", [0.0, 0.37, 1.0])
def test_pad_profile_is_the_trapezoid_of_the_array_code(ratio):
    k = 400
    t = 3.0 + 0.001 * np.arange(k) + RNG.uniform(0.0, 30.0)
    theta = RNG.uniform(-30.0, 30.0) + 15.0 * (t - t[0])
    for half_window, ramp in ((np.deg2rad(60.0), np.deg2rad(20.0)), (np.pi, 1e-9), (0.3, 0.5)):
        push = float(RNG.uniform(-10.0, 10.0))
        want = _pad_reference(theta, push, half_window, ramp, t, 2.5, ratio)
        for kernel in (pad_profile, pad_profile.py_func):
            out = np.full((k, 3), np.nan)
            kernel(theta, _BETA, push, half_window, ramp, t, 2.5, ratio * 2.5, out)
            same(out, want)
        strided = np.full((k, 10), np.nan)  # the simulator writes into its controls' columns
        pad_profile(theta, _BETA, push, half_window, ramp, t, 2.5, ratio * 2.5, strided[:, 7:10])
        same(strided[:, 7:10], want)


@pytest.mark.parametrize("lead", ["adaptive", "hydraulic", "fixed", "none"])
def test_rib_forces_with_one_spin_rate_equal_the_per_step_path(lead):
    """``forces`` with one spin rate (the compiled path) gives the numbers of the array path it
    takes for a rate per step, here the same rate at every step."""
    ribs = RibTiming(RibSpec(lead=lead, lead_deg=12.0, steering_ratio=0.6, steering_cycle_s=4.0), 0.02)
    ribs.trim_rad = 0.05
    t = 7.0 + 0.001 * np.arange(300)
    for omega in (15.7, -9.0, 0.0, 80.0):
        theta = 0.4 + omega * (t - t[0])
        one = ribs.forces(t, theta, omega, 0.8, 0.6)
        per_step = ribs.forces(t, theta, np.full(t.shape, omega), 0.8, 0.6)
        same(one, per_step)
        out = np.empty((t.size, 3))
        assert ribs.forces(t, theta, omega, 0.8, 0.6, out=out) is out
        same(out, one)


def _states(k: int = 60) -> np.ndarray:
    st = RNG.uniform(-0.01, 0.01, (k, 19))
    st[:, 0] = 5.0 + 0.001 * (1 + np.arange(k))
    st[:, 13] = 15.0  # the spin rate column used below
    return st


def test_block_ok_flags_exactly_what_the_step_by_step_check_flags():
    cols = (1, 2, 13)
    far, fast = 0.25, 1000.0
    good = _states()
    for kernel in (block_ok, block_ok.py_func):
        assert kernel(good, 5.0, *cols, far, fast)
        bad = []
        for row in (0, 33, 59):
            for col, value in ((7, np.nan), (4, np.inf), (0, 5.0), (1, 0.3), (2, -0.26), (13, -105.0)):
                x = good.copy()
                x[row, col] = value
                bad.append(x)
        for x in bad:
            assert not kernel(x, 5.0, *cols, far, fast)
        assert not kernel(good, good[0, 0], *cols, far, fast)  # no time step before the first
        x = good.copy()  # at the offset limit exactly: still inside (the check is "beyond")
        x[10, 1], x[10, 2] = far, 0.0
        assert kernel(x, 5.0, *cols, far, fast)


def test_a_block_the_kernel_flags_gets_the_step_by_step_message():
    s = with_overrides(Scenario(), duration_s=1.0)
    sim = BhaSimulator(s)
    st = np.zeros((sim.block_steps, sim._nstate))
    st[:, 0] = sim.dt * (1 + np.arange(sim.block_steps))
    sim._check_diverged(st)  # at rest on the axis: fine
    st[20, sim._check_cols[0]] = 1.0
    with pytest.raises(InputError, match=r"diverged near t = 0\.021 s: the collar 1 m off the hole's axis"):
        sim._check_diverged(st)
    st[20, sim._check_cols[0]] = 0.0
    st[30, 0] = 0.0
    with pytest.raises(InputError, match="MuJoCo found it unstable and reset it"):
        sim._check_diverged(st)


@pytest.mark.parametrize("mode", ["prescribed", "sliding", "string"])
def test_drive_columns_are_the_array_expressions(mode):
    k = 50
    t0, theta0, omega = 12.345, 1.234, 15.9
    steps = 0.001 * np.arange(k)
    rpm, swing, period, lobes, wob, axial, lateral = 150.0, 5.0, 20.0, 3.0, 80e3, 0.1, 0.05
    motor = 2 * np.pi * 120.0 / 60.0 if mode == "sliding" else 0.0
    spin = mode == "prescribed"
    c = np.array([float(spin), rpm, swing, period, motor, lobes, wob, axial, lateral])
    cols = np.array([0, 3, 4, 5], dtype=np.int64)
    # the expressions of BhaSimulator._controls before the kernel
    t = t0 + steps
    theta = theta0 + omega * (t - t0)
    want = np.zeros((k, 10))
    if spin:
        want[:, 0] = 2 * np.pi / 60.0 * (rpm + swing * np.sin(2 * np.pi * t / period))
    bit = theta + 2 * np.pi * 120.0 / 60.0 * t if mode == "sliding" else theta
    mesh = np.sin(lobes * bit)
    want[:, 3] = wob * (1.0 + axial * mesh)
    want[:, 4] = lateral * wob * mesh * np.cos(bit)
    want[:, 5] = lateral * wob * mesh * np.sin(bit)
    for kernel in (drive_columns, drive_columns.py_func):
        out, tt, th = np.zeros((k, 10)), np.empty(k), np.empty(k)
        kernel(t0, steps, theta0, omega, c, cols, tt, th, out)
        same(tt, t)
        same(th, theta)
        same(out, want)


def test_retract_pads_is_max_then_copyto():
    pads = np.clip(RNG.uniform(-0.5, 1.5, (50, 3)), 0.0, 1.0)
    pads[:, 1] = 0.0
    pads[7, 2] = np.nan
    want_max = pads.max(axis=0)
    want = pads.copy()
    np.copyto(want, -RETRACT_FRACTION, where=want <= 0.0)
    for kernel in (retract_pads, retract_pads.py_func):
        ctrl = np.zeros((50, 10))
        ctrl[:, 7:10] = pads
        largest = np.empty(3)
        kernel(ctrl[:, 7:10], -RETRACT_FRACTION, largest)
        same(largest, want_max)
        same(ctrl[:, 7:10], want)


def test_fill_hole_is_the_broadcast_row_and_the_depths():
    row, md_steps = RNG.standard_normal(13), 0.05 / 3600.0 * 0.001 * np.arange(50)
    want = np.tile(row, (50, 1))
    want[:, 7] = 1234.5 + md_steps
    for kernel in (fill_hole, fill_hole.py_func):
        out = np.empty((50, 13))
        kernel(out, row, 1234.5, md_steps, 7)
        same(out, want)


def test_the_compiled_kernels_run_compiled():
    BhaSimulator(with_overrides(Scenario(), duration_s=0.1)).simulate()
    from rssbench.filter.kernels import jitcache

    for kernel in (pad_profile, block_ok, drive_columns, retract_pads, fill_hole):
        assert kernel._jit is not None and kernel._jit.signatures, kernel.py_func.__name__
        # compiled as the filter kernels are (rssbench.filter.kernels.core.jit): their options and cache
        options = kernel._jit.targetoptions
        assert options["nogil"] and options["error_model"] == "numpy" and not options.get("fastmath")
        assert (type(kernel._jit._cache).__name__ != "NullCache") == jitcache.CACHING  # cached on disk


@pytest.mark.parametrize("mounting", ["strapdown", "stabilised"])
def test_the_runtime_model_runs_the_full_models_physics(mounting):
    """:func:`runtime_model` drops sensors only: 300 steps of the scenario's controls give the full
    model's states bit for bit, and every sensor it keeps reads the full model's numbers."""
    s = with_overrides(load_scenario("rotating-150rpm-steering"), duration_s=0.3)
    s = replace(s, sensor=replace(s.sensor, mounting=mounting))
    sim = BhaSimulator(s)
    full = mujoco.MjModel.from_xml_string(sim.xml)
    trim = runtime_model(sim.xml, mounting)
    assert trim.nsensordata == sim.model.nsensordata
    names = {full.sensor(i).name for i in range(full.nsensor)}
    kept = [trim.sensor(i).name for i in range(trim.nsensor)]
    other = "stabilised" if mounting == "strapdown" else "strapdown"
    assert set(kept) == {n for n in names if n not in UNREAD_SENSORS and not n.endswith(other)}
    assert trim.nsensordata < full.nsensordata
    # the simulator's run-time changes to its model (the drive's actuators), on the full model too
    for field in ("actuator_gainprm", "actuator_biasprm", "dof_frictionloss", "dof_armature"):
        getattr(full, field)[:] = getattr(sim.model, field)
        getattr(trim, field)[:] = getattr(sim.model, field)
    runs = []
    for m in (full, trim):
        d = mujoco.MjData(m)
        mujoco.mj_resetData(m, d)
        d.qvel[sim._v["spin"]] = 15.7
        d.qpos[sim._q["lat_x"]] = 0.004
        rows, sensors = [], []
        for k in range(300):
            d.ctrl[:] = 0.0
            d.ctrl[sim._act["rib0"] : sim._act["rib2"] + 1] = (k // 50) % 2  # pads out and in
            d.ctrl[sim._act["spin_drive"]] = 15.7
            mujoco.mj_step(m, d)
            rows.append(np.concatenate([d.qpos, d.qvel, d.qacc]))
            sensors.append({m.sensor(i).name: d.sensor(i).data.copy() for i in range(m.nsensor)})
        runs.append((np.array(rows), sensors))
    same(runs[0][0], runs[1][0])
    assert np.any(np.concatenate([x["touch_rib0"] for x in runs[1][1]]) > 0.0)  # the pads touched
    for a, b in zip(runs[0][1], runs[1][1], strict=True):
        for name in kept:
            same(a[name], b[name])


def test_the_spin_command_is_the_drive_columns_formula():
    """The prescribed start speed comes from ``drive_columns``' spin column: the formula the
    simulator had in ``_omega_cmd``, ``2 pi / 60 (rpm + swing sin(2 pi t / period))``."""
    s = Scenario()
    s = replace(s, drive=replace(s.drive, rpm=137.0, rpm_swing=12.0, rpm_swing_period_s=7.0))
    sim = BhaSimulator(s)
    for t in (0.0, 1.3, 5.25):
        want = 2 * np.pi / 60.0 * (137.0 + 12.0 * np.sin(2 * np.pi * np.asarray(t) / 7.0))
        assert sim._spin_command(t) == float(want)
    assert float(sim.data.qvel[sim._v["spin"]]) == sim._spin_command(0.0) == 2 * np.pi / 60.0 * 137.0


def test_rib_forces_block_is_one_array_written_in_place():
    sim = BhaSimulator(with_overrides(load_scenario("rotating-150rpm-steering"), duration_s=0.5))
    block = sim.rib_forces_block
    for _ in sim.chunks():
        pass
    assert sim.rib_forces_block is block and block.shape == (3,) and np.any(block > 0.0)


# -- the borehole: scalar arithmetic and bisect, against the array code they replace -------------


def _old_drill(b: bh.Borehole, dmd_m: float, k_hole_xy) -> None:
    inc, azi = b.inc[-1], b.azi[-1]
    ci, si, ca, sa = math.cos(inc), math.sin(inc), math.cos(azi), math.sin(azi)
    high, right = np.array([ci * ca, ci * sa, -si]), np.array([-sa, ca, 0.0])
    t0 = b.t[-1]
    k_ned = high * k_hole_xy[0] + right * k_hole_xy[1]
    kappa = float(np.linalg.norm(k_ned))
    if kappa * dmd_m < 1e-15:
        t1 = t0.copy()
    else:
        t1 = np.cos(kappa * dmd_m) * t0 + np.sin(kappa * dmd_m) * (k_ned / kappa)
        t1 /= np.linalg.norm(t1)
    h = float(np.hypot(t1[0], t1[1]))
    inc1 = float(np.arctan2(h, t1[2]))
    azi1 = float(np.mod(np.arctan2(t1[1], t1[0]), 2 * np.pi)) if h > bh.VERTICAL_SIN else azi
    b.md.append(b.md[-1] + float(dmd_m))
    b.t.append(t1)
    b.inc.append(inc1)
    b.azi.append(azi1)


def _old_slerp(t1, t2, f):
    c = float(np.clip(t1 @ t2, -1.0, 1.0))
    beta = float(np.arccos(c))
    v = (
        t1 + f * (t2 - t1)
        if beta < 1e-12
        else (np.sin((1 - f) * beta) * t1 + np.sin(f * beta) * t2) / np.sin(beta)
    )
    return v / np.linalg.norm(v)


def test_the_borehole_drills_and_looks_up_as_the_array_code_did():
    new, old = bh.Borehole(1000.0, 0.3, 1.2), bh.Borehole(1000.0, 0.3, 1.2)
    for i in range(3000):
        k = np.array([RNG.uniform(-3e-3, 3e-3), RNG.uniform(-3e-3, 3e-3)]) if i % 50 else np.zeros(2)
        step = float(RNG.uniform(1e-4, 1e-2))
        new.drill(step, k)
        _old_drill(old, step, k)
    assert new.md == old.md and new.inc == old.inc and new.azi == old.azi
    same(np.array(new.t), np.array(old.t))
    for md in [999.0, 1000.0, new.md[-1], new.md[-1] + 1.0, *RNG.uniform(1000.0, new.md[-1], 300)]:
        i = int(np.searchsorted(old.md, md, side="right"))
        if old.md[0] < md < old.md[-1]:
            f = (md - old.md[i - 1]) / (old.md[i] - old.md[i - 1])
            same(new.tangent_at(md), _old_slerp(old.t[i - 1], old.t[i], f))
        j = int(np.clip(i, 1, len(old.md))) - 1
        t = new.tangent_at(md)
        h = float(np.hypot(t[0], t[1]))
        azi = float(np.mod(np.arctan2(t[1], t[0]), 2 * np.pi)) if h > bh.VERTICAL_SIN else old.azi[j]
        assert new.attitude_at(md) == (float(np.arctan2(h, t[2])), azi)
    keep = float(RNG.uniform(new.md[0], new.md[-1]))
    cut = int(np.searchsorted(old.md, keep, side="right")) - 1
    new.prune(keep)
    assert new.md == old.md[cut:]


def test_the_scalar_quaternion_helpers_equal_their_array_forms():
    for _ in range(2000):
        q1, q2 = RNG.standard_normal(4), RNG.standard_normal(4)
        q1, q2 = q1 / np.linalg.norm(q1), q2 / np.linalg.norm(q2)
        w1, x1, y1, z1 = q1
        w2, x2, y2, z2 = q2
        w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
        v = np.array([
            w1 * x2 - x1 * w2 - y1 * z2 + z1 * y2,
            w1 * y2 - y1 * w2 - z1 * x2 + x1 * z2,
            w1 * z2 - z1 * w2 - x1 * y2 + y1 * x2,
        ])  # fmt: skip
        if w < 0.0:
            w, v = -w, -v
        n = math.sqrt(float(v @ v))
        same(bh.quat_rotvec_between(q1, q2), v * (2.0 * math.atan2(n, w) / n))
        x = RNG.standard_normal(3)
        assert bh._norm(x) == float(np.linalg.norm(x))


def test_a_long_steering_run_drills_into_the_hole_it_made():
    """The sensor reaches the drilled hole (the slerp between stations, the pruning): the run is
    chunking-independent and its hole record has the sensor's depth advancing at the rate of
    penetration."""
    s = with_overrides(load_scenario("build-10-40"), duration_s=14.0)  # the simulator alone: no loop
    whole = BhaSimulator(s).simulate()
    parts = list(BhaSimulator(s).chunks(chunk_s=1.0))
    same(np.concatenate([p.truth.inc_rad for p in parts]), whole.truth.inc_rad)
    same(np.concatenate([p.truth.extra["true_md_m"] for p in parts]), whole.truth.extra["true_md_m"])
    md = whole.truth.extra["true_md_m"]
    assert md[-1] - md[0] == pytest.approx(s.drilling.rop_m_per_h / 3600.0 * (whole.t_s[-1] - whole.t_s[0]))
