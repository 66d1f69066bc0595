"""Real SocketCAN on vcan: the cases of ``hil_vcan_cases.py`` directly where the host kernel has
vcan, else inside a virtme-ng VM booting the Debian kernel under QEMU (this machine's kernel has
no CAN). Skipped only where neither is possible, and never under ``CI=true``."""

from __future__ import annotations

import glob
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CASES = "tests/hil_vcan_cases.py"
HOST_IFACE = "rssbvcan0"
#: the bound on the cases' run (and the VM's boot): a hang guard, not a timing expectation. Booting
#: the VM and running the cases under QEMU without KVM takes about 100 s on an idle 2-core machine
#: and several times that on a loaded one.
HANG_S = 1800.0
#: the bound on one quick command (``ip``, ``modprobe``, reaping a killed VM): a hang guard too
CMD_S = 120.0


def _host_vcan() -> str | None:
    """A vcan interface on the host: an existing up ``vcan0``, or one this test may create."""
    if Path("/sys/class/net/vcan0").exists():
        return "vcan0"
    if shutil.which("ip") is None:
        return None
    subprocess.run(["modprobe", "vcan"], capture_output=True, timeout=CMD_S, check=False)
    r = subprocess.run(
        ["ip", "link", "add", "dev", HOST_IFACE, "type", "vcan"],
        capture_output=True,
        timeout=CMD_S,
        check=False,
    )
    if r.returncode != 0:
        return None
    subprocess.run(["ip", "link", "set", "up", HOST_IFACE], check=True, timeout=CMD_S)
    return HOST_IFACE


def _vm() -> tuple[str, str] | None:
    """(vng, kernel) where virtme-ng, QEMU, busybox and a kernel with vcan.ko are installed."""
    bindir = str(Path(sys.executable).parent)
    vng = shutil.which("vng", path=bindir + os.pathsep + os.environ.get("PATH", ""))
    if vng is None or shutil.which("qemu-system-x86_64") is None or shutil.which("busybox") is None:
        return None
    for kernel in sorted(glob.glob("/boot/vmlinuz-*"), reverse=True):
        version = Path(kernel).name.removeprefix("vmlinuz-")
        if glob.glob(f"/lib/modules/{version}/kernel/drivers/net/can/vcan.ko*"):
            return vng, kernel
    return None


def _inner_command(iface: str) -> list[str]:
    return [
        sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-o", "addopts=", "-q", "-rA",
        "--basetemp", "/tmp/rssbench-vcan", CASES,
    ]  # fmt: skip


def _no_vcan(reason: str) -> None:
    if os.environ.get("CI") == "true":
        pytest.fail(f"the SocketCAN tests must run in CI: {reason}")
    pytest.skip(reason)


class VmRun:
    """The cases inside a virtme-ng VM, started in the background (``conftest.py`` starts it at
    collection time so that it boots while the other tests run)."""

    def __init__(self, vng: str, kernel: str) -> None:
        inner = " ".join(_inner_command("vcan0"))
        script = (
            "modprobe vcan && ip link add dev vcan0 type vcan && ip link set up vcan0 && "
            f"cd {REPO} && RSSBENCH_VCAN=vcan0 {inner}"
        )
        env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "NUMBA_CACHE_DIR": "/tmp/rssbench-numba"}
        env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
        self.out = tempfile.TemporaryFile(mode="w+")
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(
            [vng, "--run", kernel, "--disable-kvm", "--force-9p", "--user", "root", "--exec", script],
            cwd=REPO,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=self.out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def result(self, timeout: float = HANG_S) -> tuple[int, str, float]:
        try:
            rc = self.proc.wait(timeout=max(1.0, timeout - (time.monotonic() - self.t0)))
        except subprocess.TimeoutExpired:
            self.kill()
            rc = -9
        self.out.seek(0)
        return rc, self.out.read(), time.monotonic() - self.t0

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)  # vng, virtme-run and QEMU: its own session
            self.proc.wait(timeout=CMD_S)


def start_background() -> VmRun | None:
    """Start the VM run if it is the way this machine runs the cases (no vcan on the host)."""
    if Path("/sys/class/net/vcan0").exists() or _host_can_make_vcan():
        return None
    vm = _vm()
    return None if vm is None else VmRun(*vm)


def _host_can_make_vcan() -> bool:
    r = subprocess.run(
        ["ip", "link", "add", "dev", HOST_IFACE, "type", "vcan"], capture_output=True, timeout=CMD_S
    )
    if r.returncode == 0:
        subprocess.run(["ip", "link", "del", HOST_IFACE], capture_output=True, timeout=CMD_S, check=False)
    return r.returncode == 0


def test_socketcan_cases_on_vcan(request: pytest.FixtureRequest) -> None:
    iface = _host_vcan()
    if iface is not None:
        env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "RSSBENCH_VCAN": iface}
        try:
            r = subprocess.run(
                _inner_command(iface),
                cwd=REPO,
                env=env,
                capture_output=True,
                text=True,
                timeout=HANG_S,
                check=False,
            )
        finally:
            if iface == HOST_IFACE:
                subprocess.run(
                    ["ip", "link", "del", HOST_IFACE], capture_output=True, timeout=CMD_S, check=False
                )
        rc, out = r.returncode, r.stdout + r.stderr
    else:
        run = getattr(request.config, "_rssbench_vm", None)
        if run is None:
            vm = _vm()
            if vm is None:
                _no_vcan("no vcan on this kernel and no virtme-ng/QEMU/busybox/kernel with vcan.ko for a VM")
            run = VmRun(*vm)
        rc, out, wall = run.result()
        print(f"VM run (boot + cases): {wall:.1f} s since start")
    print(out[-4000:])
    assert rc == 0, out[-4000:]
    summary = out.split("short test summary")[-1]
    assert "2 passed" in out and "skipped" not in summary.lower(), out[-2000:]
