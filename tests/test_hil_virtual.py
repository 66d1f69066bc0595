"""In-process HIL over python-can's ``virtual`` interface: the MuJoCo emulator as the tool, the live
runner, a controller closing the loop; live == offline == replay on the same frames."""

from __future__ import annotations

import math
import threading
import time

import can
import numpy as np
import pytest
from hilkit import DB, WAIT_S, RunnerThread, attitude_of, drain_queued, stream_from_log, wait_for

from rssbench.filter.registry import make_filter
from rssbench.hil.dbc import Codec
from rssbench.hil.emulator import Emulator
from rssbench.hil.logs import read_log
from rssbench.hil.replay import replay
from rssbench.hil.setup import filter_config, live_template
from rssbench.hil.status import LIVE_ONLY, LinkFlag
from rssbench.sim.bha_model import RIB_POSITIONS_DEG
from rssbench.sim.mujoco_sim import concatenate
from rssbench.sim.scenario import load_scenario, with_overrides

SCENARIO = "rotating-150rpm-steering"
DURATION_S = 8.0  # rss-ukf aligns over its first second, then converges
SPEED = 4.0
TARGET_TF_DEG = 90.0
STEER_CMD_ID = DB.get_message_by_name("RSS_STEER_CMD").frame_id


def held(m: can.Message) -> bool:
    """An attitude frame the runner sent again while the accelerometer was stale."""
    return bool(DB.decode_message(0x200, bytes(m.data))["Quality"] & LinkFlag.ACCEL_STALE)


class Controller(threading.Thread):
    """A steering controller on the bus: after 100 fresh attitude frames (the runner's held ones,
    sent while a loaded machine pauses the emulator, do not count) it steers toward 90 deg."""

    def __init__(self, channel: str) -> None:
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.codec = Codec()
        self.stop_event = threading.Event()
        self.attitude: list[can.Message] = []
        self.fresh = 0
        self.sent = 0  #: commands sent (read it under :attr:`lock`: then no send is half done)
        self.lock = threading.Lock()
        self.first_command_wall: float | None = None

    def run(self) -> None:
        k = 0
        next_cmd = 0.0
        while not self.stop_event.is_set():
            m = self.bus.recv(0.01)
            if m is not None and m.arbitration_id == 0x200:
                self.attitude.append(m)
                self.fresh += not held(m)
            now = time.monotonic()
            if self.fresh >= 100 and now >= next_cmd:
                cmd = {"target_toolface": TARGET_TF_DEG, "steering_ratio": 1.0, "enable": 1.0}
                with self.lock:
                    self.bus.send(self.codec.encode("steer_cmd", cmd, counter=k))
                    self.sent += 1
                self.first_command_wall = self.first_command_wall or now
                k += 1
                next_cmd = now + 0.05 / SPEED

    def stop(self) -> None:
        self.stop_event.set()
        self.join(timeout=WAIT_S)
        assert not self.is_alive()
        self.bus.shutdown()


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory):
    """One closed-loop run: emulator -> runner (rss-ukf) -> attitude -> controller -> emulator."""
    tmp = tmp_path_factory.mktemp("hil_virtual")
    channel = "hil-virtual-loop"
    cfg = filter_config(live_template(100.0, SCENARIO))
    rt = RunnerThread(channel, tmp / "live.blf", "rss-ukf", cfg.dt_s, config=cfg)
    ctl = Controller(channel)
    ctl.start()
    tool = can.Bus(interface="virtual", channel=channel)
    chunks = []
    s = with_overrides(load_scenario(SCENARIO), duration_s=DURATION_S)
    emu = Emulator(s, tool, Codec(), speed=SPEED, on_chunk=chunks.append)
    emu.run()
    with ctl.lock:  # every command sent so far is whole: counted here, and by the emulator or queued
        sent_during_emulation = ctl.sent
    # commands that reached the emulator's bus after it stopped listening (it counted the others)
    unread = sum(m.arbitration_id == STEER_CMD_ID for m in drain_queued(tool))
    # No sleep: the controller has had the attitude of every sample, then a held one (the tool
    # stopped, no fresh attitude can follow); then the runner has had every command too.
    assert wait_for(lambda: ctl.fresh == emu.status.samples and held(ctl.attitude[-1]))
    ctl.stop()
    assert wait_for(lambda: rt.runner.status.rx_frames == emu.status.tx_frames + ctl.sent)
    rt.stop()
    tool.shutdown()
    return {
        "tmp": tmp,
        "cfg": cfg,
        "runner": rt,
        "emu": emu,
        "stream": concatenate(chunks),
        "controller": ctl,
        "log": tmp / "live.blf",
        "sent_during_emulation": sent_during_emulation,
        "commands_unread": unread,
    }


def _estimates(samples):
    e = [x[1] for x in samples]
    return {
        "t_s": np.array([x.t_s for x in e]),
        "q": np.array([x.q_nb for x in e]),
        "inc": np.array([x.inc_rad for x in e]),
        "azi": np.array([x.azi_rad for x in e]),
        "tf": np.array([x.tf_rad for x in e]),
        "tf_sigma": np.array([x.tf_sigma_rad for x in e]),
        "quality": np.array([x.quality for x in e]),
    }


def test_live_equals_offline_filter_on_the_same_frames(live) -> None:
    """The runner's estimates equal ``make_filter(...).run(stream)`` exactly, the stream decoded
    from the log by cantools alone."""
    rt, cfg = live["runner"], live["cfg"]
    n = live["emu"].status.samples
    assert n == round(DURATION_S * 100)
    assert rt.runner.status.samples == n and rt.runner.status.counter_gaps == 0
    stream = stream_from_log(live["log"], cfg.dt_s)
    assert len(stream) == n
    offline = make_filter("rss-ukf", cfg).run(stream)
    est = _estimates(rt.samples)
    np.testing.assert_array_equal(est["t_s"], offline.t_s)
    np.testing.assert_array_equal(est["q"], offline.q_nb)
    np.testing.assert_array_equal(est["inc"], offline.inc_rad)
    np.testing.assert_array_equal(est["azi"], offline.azi_rad)
    np.testing.assert_array_equal(est["tf"], offline.tf_rad)
    np.testing.assert_array_equal(est["tf_sigma"], offline.tf_sigma_rad)
    np.testing.assert_array_equal(est["quality"] & 0xFF, offline.quality)


def test_live_tracks_the_simulated_truth(live) -> None:
    est, truth = _estimates(live["runner"].samples), live["stream"].truth
    # rss-ukf aligns over its first second (gyro_align_s), then converges: judged from 3 s on
    settle = est["t_s"] > 3.0
    d_inc = np.rad2deg(est["inc"][settle] - truth.inc_rad[settle])
    assert np.sqrt(np.mean(d_inc**2)) < 1.0 and np.max(np.abs(d_inc)) < 3.0  # steering ribs shake it
    d_tf = np.rad2deg(np.angle(np.exp(1j * (est["tf"][settle] - truth.tf_rad[settle]))))
    assert np.sqrt(np.mean(d_tf**2)) < 5.0


def test_log_holds_every_frame_received_and_sent(live) -> None:
    st = live["runner"].runner.status
    msgs = list(read_log(live["log"]))
    rx = [m for m in msgs if m.is_rx]
    tx = [m for m in msgs if not m.is_rx]
    assert len(rx) == st.rx_frames == live["emu"].status.tx_frames + live["controller"].sent
    assert len(tx) == st.tx_frames
    assert len([m for m in tx if m.arbitration_id == 0x200]) >= st.samples
    # Every sample's four frames are in the log, in counter order per ID.
    for fid in (0x100, 0x101, 0x102, 0x103):
        counters = [DB.decode_message(fid, bytes(m.data))["Counter"] for m in rx if m.arbitration_id == fid]
        assert counters == [k % 256 for k in range(st.samples)]


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log"])
def test_replay_gives_exactly_the_live_result(live, suffix: str) -> None:
    """Replay of the log, as BLF and converted (by python-can) to ASC and candump, gives the live
    estimates and attitude frames exactly."""
    path = live["log"]
    if suffix != ".blf":
        path = live["tmp"] / f"converted{suffix}"
        with can.Logger(str(path)) as out:
            for m in read_log(live["log"]):
                out.on_message_received(m)
    cfg = live["cfg"]
    res = replay(path, Codec(), make_filter("rss-ukf", cfg), cfg.dt_s)
    est = _estimates(live["runner"].samples)
    np.testing.assert_array_equal(res.attitude.inc_rad, est["inc"])
    np.testing.assert_array_equal(res.attitude.tf_rad, est["tf"])
    np.testing.assert_array_equal(res.attitude.q_nb, est["q"])
    np.testing.assert_array_equal(res.attitude.quality, est["quality"] & ~int(LIVE_ONLY))
    assert res.logged_attitude == 2 * len(est["inc"]) and res.matched == res.logged_attitude, res.mismatches


def test_closed_loop_rib_commands_drive_the_mujoco_ribs(live) -> None:
    """Commands from the controller on the bus steer the simulated ribs: none before the first
    command, then each rib pushes only while it faces the push direction (opposite 90 deg), and
    the pads extend in MuJoCo."""
    ctl, emu, stream = live["controller"], live["emu"], live["stream"]
    n = live["sent_during_emulation"]
    # every command sent while the emulator ran was counted, or still waiting when it stopped
    assert n > 10 and emu.status.commands <= n <= emu.status.commands + live["commands_unread"]
    assert len(ctl.attitude) >= 100
    extra = stream.truth.extra
    cmd = np.column_stack([extra[f"rib{i}_cmd"] for i in range(3)])
    on = np.flatnonzero(cmd.max(axis=1) > 0)
    assert on.size > 0.2 * len(stream)  # steering for the last part of the run
    assert np.all(cmd[: on[0]] <= 0)  # nothing before the first command
    assert on[0] * 0.01 > 100 * 0.01 - 0.1  # ... which came after 100 attitude frames
    push = math.radians(TARGET_TF_DEG) + math.pi
    block_turn = math.radians(150 * 6.0 * 0.05)  # a command holds for one 50 ms block
    half_window = math.radians(60.0)
    for i, beta in enumerate(np.deg2rad(RIB_POSITIONS_DEG)):
        active = cmd[:, i] > 0
        off = np.angle(np.exp(1j * (stream.truth.tf_rad[active] + beta - push)))
        assert np.all(np.abs(off) <= half_window + block_turn / 2 + 1e-6), np.rad2deg(np.abs(off).max())
    ext = np.column_stack([extra[f"true_rib{i}_ext_mm"] for i in range(3)])
    assert ext[on[-1]].max() > 1.0 and ext[: on[0]].max() < 1.0
    # The tool reports which ribs are on in its status frame.
    status_bits = [
        DB.decode_message(0x103, bytes(m.data))["RibActive"]
        for m in read_log(live["log"])
        if m.arbitration_id == 0x103
    ]
    assert any(status_bits[on[0] :]) and not any(status_bits[: on[0]])


def test_quality_is_clean_on_a_clean_link_then_stale_when_the_tool_stops(live) -> None:
    att = attitude_of(live["controller"].attitude)
    stale = int(LinkFlag.ACCEL_STALE)
    held = [i for i, a in enumerate(att) if a["Quality"] & stale]
    assert held and held[-1] == len(att) - 1, "no held attitude after the emulator stopped"
    # Frame-derived link flags: none on a clean link (the wall-clock ones may appear on a loaded
    # machine: a pause of the emulator longer than 5 samples is a stale accelerometer).
    assert all(a["Quality"] & 0xFF00 & ~int(LIVE_ONLY) == 0 for a in att)
    assert live["runner"].runner.status.accel_stale_events >= 1


def test_playback_of_the_log_reproduces_the_live_run(live) -> None:
    """``hil emulate --playback``: the log's tool frames sent again (20x faster) to a fresh runner
    give the live run's estimates exactly."""
    from hilkit import RunnerThread as RT

    from rssbench.hil.emulator import play_log

    channel = "hil-virtual-playback"
    cfg = live["cfg"]
    rt = RT(channel, None, "rss-ukf", cfg.dt_s, config=cfg)
    bus = can.Bus(interface="virtual", channel=channel)
    n = play_log(live["log"], bus, Codec(), speed=20.0)
    assert n == live["emu"].status.tx_frames
    n_live = len(live["runner"].samples)
    assert wait_for(lambda: rt.runner.status.rx_frames == n and len(rt.samples) >= n_live)
    rt.stop()
    bus.shutdown()
    again, est = _estimates(rt.samples), _estimates(live["runner"].samples)
    np.testing.assert_array_equal(again["inc"], est["inc"])
    np.testing.assert_array_equal(again["tf"], est["tf"])
    np.testing.assert_array_equal(again["q"], est["q"])
