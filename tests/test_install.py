"""A regular (non-editable) installation, as a user gets it from ``pip install .``.

The package is built and installed with pip into a folder of its own (``pip install --target``),
then run from there with the venv's dependencies:

- writable: a compiled filter caches its machine code in the user's cache folder and writes
  nothing into the installed package (files pip never recorded, which survive an uninstall and
  shadow the next install);
- read-only: the same folder bind-mounted read-only in a private mount namespace, with a home
  folder that cannot be written either: ``rssbench filter`` and the HIL modules still run (the
  kernels compiled in memory, one line saying so) and give the numbers of the editable install.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rssbench.sim.stream import SensorStream
from rssbench.sim.streamio import write_stream

REPO = Path(__file__).resolve().parents[1]


def _can_bind_read_only() -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount --bind /tmp /tmp"], capture_output=True)
    return probe.returncode == 0


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The package installed by pip (built from this checkout) into a folder of its own: quietly
    (setuptools warns of no folder it "would ignore"), with every data file of ``models/``."""
    site = tmp_path_factory.mktemp("site")
    result = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--verbose", "--no-deps", "--target", str(site), str(REPO)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "would be ignored" not in result.stdout + result.stderr
    assert (site / "rssbench" / "filter" / "kernels" / "rss.py").is_file()
    assert not list(site.rglob("*.nbi")), "the wheel must not carry compiled caches"
    data = {p.relative_to(REPO / "models") for p in (REPO / "models").rglob("*") if p.is_file()}
    data = {p for p in data if "__pycache__" not in p.parts}
    shipped = {p.relative_to(site / "rssbench" / "models") for p in (site / "rssbench" / "models").rglob("*")}
    assert data <= shipped, sorted(data - shipped)
    return site


def _stream_csv(folder: Path) -> Path:
    """A still tool at inclination 30 deg, azimuth 60 deg, toolface 45 deg (closed form), 4 s at 100 Hz."""
    from scipy.spatial.transform import Rotation

    n = 400
    c_nb = Rotation.from_euler("ZYZ", [60.0, 30.0, 45.0], degrees=True).as_matrix()
    b_ned = 53_000.0 * np.array([np.cos(np.deg2rad(53.0)), 0.0, np.sin(np.deg2rad(53.0))])
    rng = np.random.default_rng(3)
    accel = np.tile(c_nb.T @ [0.0, 0.0, 9.81], (n, 1)) + rng.normal(0.0, 0.05, (n, 3))
    mag = np.tile(c_nb.T @ b_ned, (n, 1)) + rng.normal(0.0, 50.0, (n, 3))
    stream = SensorStream(t_s=np.arange(n) * 0.01, accel_mps2=accel, mag_nT=mag, gyro_rps=np.zeros((n, 3)))
    return write_stream(stream, folder / "still.csv")


def _env(**extra: str) -> dict[str, str]:
    drop = ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH")
    return {**{k: v for k, v in os.environ.items() if k not in drop}, **extra}


def _rows(path: Path) -> np.ndarray:
    return np.genfromtxt(path, delimiter=",", names=True)


def test_regular_install_caches_in_the_user_cache_not_in_the_package(installed: Path, tmp_path: Path) -> None:
    data = _stream_csv(tmp_path)
    cache_home = tmp_path / "cache"
    result = subprocess.run(
        [sys.executable, "-m", "rssbench", "filter", str(data),
         "-f", "paper-ukf", "-o", str(tmp_path / "p.csv")],
        cwd=tmp_path, env=_env(PYTHONPATH=str(installed), XDG_CACHE_HOME=str(cache_home)),
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    leftovers = [p for p in installed.rglob("*") if p.suffix in (".nbi", ".nbc")]
    assert leftovers == [], leftovers[:3]
    cached = {p.name.split("-")[0] for p in (cache_home / "rssbench" / "numba").rglob("*.nbi")}
    assert "paper.paper_run" in cached, sorted(cached)


@pytest.mark.skipif(not _can_bind_read_only(), reason="needs a private mount namespace (unshare -m)")
def test_read_only_install_with_unwritable_home_filters(installed: Path, tmp_path: Path) -> None:
    data = _stream_csv(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    # the installed folder read-only for everyone, root included; HOME inside it (cannot be made)
    script = (
        f'mount --bind "{installed}" "{installed}" && mount -o remount,bind,ro "{installed}" && '
        f'"{sys.executable}" -m rssbench filter "{data}" -f rss-ukf -o "{out / "ro.csv"}" && '
        f'"{sys.executable}" -c '
        f'"import rssbench.hil.runner as r, rssbench.filter.kernels.rss; print(r.__file__)"'
    )
    result = subprocess.run(
        ["unshare", "-m", "sh", "-c", script], cwd=tmp_path,
        env=_env(PYTHONPATH=str(installed), HOME=str(installed / "home")), capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1].startswith(str(installed))  # the installed copy ran
    notes = [line for line in result.stderr.splitlines() if "compiling them in memory" in line]
    assert len(notes) == 2, result.stderr  # one line per process, no traceback
    assert "Traceback" not in result.stderr
    assert not (installed / "home").exists()
    # the editable install gives the same numbers
    here = subprocess.run(
        [sys.executable, "-m", "rssbench", "filter", str(data), "-f", "rss-ukf", "-o", str(out / "rw.csv")],
        cwd=tmp_path, capture_output=True, text=True,
    )  # fmt: skip
    assert here.returncode == 0, here.stderr
    ro, rw = _rows(out / "ro.csv"), _rows(out / "rw.csv")
    assert ro.dtype.names == rw.dtype.names and len(ro) == len(rw) == 400
    for name in ro.dtype.names:
        np.testing.assert_array_equal(ro[name], rw[name], err_msg=name)
    settled = ro[200:]
    assert np.all(np.abs(settled["inc_deg"] - 30.0) < 0.5) and np.all(np.abs(settled["tf_deg"] - 45.0) < 1.0)
