"""``hil steer`` over python-can's ``virtual`` interface: the MuJoCo tool (``hil emulate``), the
live filter (``hil run``) and the attitude controller, three parties on one bus: the controller
steers the simulated tool from the filter's attitude frames."""

from __future__ import annotations

import threading

import can
import numpy as np
import pytest
from hilkit import WAIT_S, RunnerThread, wait_for

from rssbench.hil.dbc import Codec
from rssbench.hil.emulator import Emulator
from rssbench.hil.setup import filter_config, live_template
from rssbench.hil.steer import SteerController
from rssbench.sim.control import AttitudeController
from rssbench.sim.mujoco_sim import concatenate
from rssbench.sim.ribs import Steer
from rssbench.sim.scenario import load_scenario, with_overrides

SCENARIO = "controller-step"  # a 30 deg hole; the controller is to build it to 35
SPEED = 4.0
DURATION_S = 30.0
CYCLE_S = 2.0


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    channel = "hil-steer-loop"
    s = with_overrides(load_scenario(SCENARIO), duration_s=DURATION_S)
    cfg = filter_config(live_template(100.0, SCENARIO))
    rt = RunnerThread(channel, None, "rss-ukf", cfg.dt_s, config=cfg)
    ctl_bus = can.Bus(interface="virtual", channel=channel)
    controller = AttitudeController("build", 8.0, CYCLE_S, target_inc_deg=35.0, target_azi_deg=84.0)
    ctl = SteerController(ctl_bus, Codec(), controller, 100.0, s.drilling.rop_m_per_h,
                          s.drilling.start_md_m, period_s=0.05 / SPEED)  # fmt: skip
    thread = threading.Thread(target=ctl.run, daemon=True)
    thread.start()
    tool = can.Bus(interface="virtual", channel=channel)
    chunks = []
    emu = Emulator(s, tool, Codec(), speed=SPEED, on_chunk=chunks.append)
    emu.run()
    assert wait_for(lambda: ctl.status.attitude_frames >= emu.status.samples)
    ctl.stop()
    thread.join(timeout=WAIT_S)
    rt.stop()
    tool.shutdown()
    ctl_bus.shutdown()
    return {"emu": emu, "ctl": ctl, "stream": concatenate(chunks), "scenario": s}


def test_the_controller_steers_on_the_filters_attitude(loop):
    ctl, emu = loop["ctl"], loop["emu"]
    st = ctl.status
    assert st.used > 0.5 * emu.status.samples  # steered on most samples (not the settling ones)
    assert st.commands > 10 and emu.status.commands > 10
    cmds = [c for _, c in emu.applied if isinstance(c, Steer)]
    assert cmds, "the tool never got a steering command"
    late = cmds[len(cmds) // 2 :]
    # 5 deg low: a full build toward the high side
    assert all(c.ratio == pytest.approx(1.0) and abs((c.target_tf_deg + 180) % 360 - 180) < 10 for c in late)
    # the controller's depth (the bus carries none: the samples' clock times the ROP) advances
    # as the simulated sensor's measured depth does in the simulator's truth (the controller
    # uses depth increments; its origin, --start-md, is the bit's, 1.5 m ahead of the sensor's)
    stream = loop["stream"]
    (t1, md1, _, _), (t2, md2, _, _) = st.history[len(st.history) // 2], st.history[-1]
    true_md = np.interp([t1, t2], stream.t_s, stream.truth.extra["true_md_m"])
    assert t2 - t1 > 4.0 and md2 - md1 == pytest.approx(true_md[1] - true_md[0], abs=0.005)


def test_the_tool_rests_until_the_filter_has_an_attitude_then_builds(loop):
    emu, stream = loop["emu"], loop["stream"]
    first = next(i for i, (_, c) in enumerate(emu.applied) if isinstance(c, Steer))
    assert first > 0 and all(c is None for _, c in emu.applied[:first])  # Enable = 0 before
    inc = np.rad2deg(stream.truth.inc_rad)
    assert inc[-1] - inc[0] > 0.2  # the hole builds under the controller's commands
    cmd = np.column_stack([stream.truth.extra[f"rib{i}_cmd"] for i in range(3)])
    assert cmd[:20].max() <= 0.0 and cmd.max() > 0.9
