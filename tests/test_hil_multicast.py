"""Two processes, emulator and runner, over ``udp_multicast`` inside a private network namespace
that this test creates (``unshare -n``: only a loopback with a multicast route; nothing can
reach the host's interfaces)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pyarrow.csv as pacsv
import pytest

from rssbench.hil.logs import read_log
from rssbench.hil.status import LIVE_ONLY

SCENARIO = "rotating-150rpm-steering"
SENSOR_IDS = (0x100, 0x101, 0x102, 0x103)

SCRIPT = """
set -e
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
test "$(ip -o link show | wc -l)" = 1   # nothing but loopback in this namespace
PY="{py}"
$PY -m rssbench hil run -i udp_multicast -c 239.74.163.2 --scenario {scenario} --log run.blf -o att.csv \
    --status-every 0.1 2> run.err > run.out &
RUN=$!
# wait (no sleep as synchronisation, no time limit but the caller's hang guard) until the runner
# is listening, then until it has filtered every sample the emulator sent
until grep -q "logging to" run.err 2>/dev/null; do kill -0 $RUN; sleep 0.1; done
$PY -m rssbench hil emulate {scenario} -i udp_multicast -c 239.74.163.2 --duration 3 --log emu.blf \
    2> emu.err > emu.out
until grep -q "samples {samples}," run.err; do kill -0 $RUN; sleep 0.1; done
kill $RUN
wait $RUN
"""
SAMPLES = 300  # 3 s at the scenario's 100 Hz
#: the bound on the two processes' run: a hang guard (a cold numba cache and a loaded machine make
#: their start take a minute or more), not a timing expectation
HANG_S = 900


def _namespace_available() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip not installed"
    r = subprocess.run(["unshare", "-n", "true"], capture_output=True, text=True, timeout=HANG_S, check=False)
    return None if r.returncode == 0 else f"unshare -n not permitted: {r.stderr.strip()}"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    why = _namespace_available()
    if why is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"udp_multicast test cannot run in CI: {why}")
        pytest.skip(why)
    d = tmp_path_factory.mktemp("multicast")
    (d / "run.sh").write_text(SCRIPT.format(py=sys.executable, scenario=SCENARIO, samples=SAMPLES))
    r = subprocess.run(
        ["unshare", "-n", "sh", "run.sh"], cwd=d, capture_output=True, text=True, timeout=HANG_S, check=False
    )
    errs = {n: (d / n).read_text() if (d / n).exists() else "" for n in ("run.err", "emu.err")}
    assert r.returncode == 0, (r.stdout, r.stderr, errs)
    for text in errs.values():
        assert "Traceback" not in text, text
    return d


def test_every_frame_the_emulator_sent_reached_the_runner(run_dir: Path) -> None:
    sent = [(m.arbitration_id, bytes(m.data)) for m in read_log(run_dir / "emu.blf") if not m.is_rx]
    got = [
        (m.arbitration_id, bytes(m.data))
        for m in read_log(run_dir / "run.blf")
        if m.is_rx and m.arbitration_id in SENSOR_IDS
    ]
    assert len(sent) == 4 * SAMPLES
    assert got == sent  # none lost, none reordered


def test_the_emulator_received_the_attitude(run_dir: Path) -> None:
    att = [(m.arbitration_id, bytes(m.data)) for m in read_log(run_dir / "emu.blf") if m.is_rx]
    att = [a for a in att if a[0] == 0x200]
    sent = [(m.arbitration_id, bytes(m.data)) for m in read_log(run_dir / "run.blf") if not m.is_rx]
    sent = [a for a in sent if a[0] == 0x200]
    # What the runner sent, in order, none lost and none changed, up to the emulator's stop: that
    # comes right after its last sample, while the runner's answers to its last samples are still
    # on the way (how many depends only on the machine's load, so no count of them is asserted;
    # the runner's log and the candump test below hold all 300).
    assert att, "the emulator received no attitude frame"
    assert att == sent[: len(att)]


def test_replay_of_the_runner_log_equals_the_live_run(run_dir: Path) -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "rssbench",
            "hil",
            "replay",
            "run.blf",
            "--scenario",
            SCENARIO,
            "-o",
            "rep.csv",
            "--check",
        ],
        cwd=run_dir,
        capture_output=True,
        text=True,
        timeout=HANG_S,
        check=False,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "identical to the live run's: 600 of 600" in r.stdout
    # The live run's estimates (written by the runner) and the replay's: equal, column by column
    # (quality without the link flags only a live run can raise, such as BACKLOG on a loaded machine).
    live, rep = pacsv.read_csv(run_dir / "att.csv"), pacsv.read_csv(run_dir / "rep.csv")
    assert live.num_rows == rep.num_rows == 300 and live.column_names == rep.column_names
    for name in live.column_names:
        a, b = live.column(name).to_numpy(), rep.column(name).to_numpy()
        if name == "quality":
            a = a & ~int(LIVE_ONLY)
        np.testing.assert_array_equal(a, b, err_msg=name)


def test_candump_style_view_of_the_log(run_dir: Path) -> None:
    """What a newcomer sees: python-can's log converter to candump format shows the attitude frames."""
    out = run_dir / "run.log"
    subprocess.run(
        [sys.executable, "-m", "can.logconvert", str(run_dir / "run.blf"), str(out)],
        capture_output=True,
        text=True,
        timeout=HANG_S,
        check=True,
    )
    lines = out.read_text().splitlines()
    assert sum(" 200#" in ln for ln in lines) >= 300
    assert isinstance(next(iter(can.LogReader(str(out)))), can.Message)


def test_the_runners_own_frames_are_not_logged_as_received(run_dir: Path) -> None:
    """udp_multicast loops every frame back to its sender: the runner's attitude frames came back
    and were logged (and counted) a second time, as received (issue 15, defect 10)."""
    frames = list(read_log(run_dir / "run.blf"))
    tx = [m for m in frames if not m.is_rx and m.arbitration_id in (0x200, 0x201)]
    rx = [m for m in frames if m.is_rx and m.arbitration_id in (0x200, 0x201)]
    assert len(tx) >= 2 * SAMPLES and rx == []
