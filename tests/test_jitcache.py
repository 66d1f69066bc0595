"""numba's cache folder is named by a digest of the kernels' sources (``jitcache.source_digest``):
numba itself keys a cached kernel on its own file's size and time stamp, so a constant the kernel
imports from another module could change under machine code compiled with the old value."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from rssbench.filter.kernels import jitcache


def _tree(root: Path, constant: int) -> None:
    (root / "filter").mkdir(parents=True, exist_ok=True)
    (root / "sim").mkdir(exist_ok=True)
    (root / "filter" / "kernel.py").write_text("from rssbench_c import C\n")
    (root / "sim" / "consts.py").write_text(f"C = {constant}\n")
    (root / "README.md").write_text("not a source\n")


def test_the_digest_follows_every_source_and_nothing_else(tmp_path):
    _tree(tmp_path, 1)
    first = jitcache.source_digest(tmp_path)
    assert len(first) == 12 and first == jitcache.source_digest(tmp_path)
    (tmp_path / "README.md").write_text("changed, and no source\n")
    os.utime(tmp_path / "filter" / "kernel.py")  # a new time stamp, the same bytes
    assert jitcache.source_digest(tmp_path) == first
    _tree(tmp_path, 2)  # the imported constant changes, the kernel's file does not
    assert jitcache.source_digest(tmp_path) != first
    (tmp_path / "sim" / "consts.py").rename(tmp_path / "sim" / "moved.py")  # a path is part of it
    assert jitcache.source_digest(tmp_path) not in (first, jitcache.source_digest(tmp_path / "x"))


def test_the_cache_folder_is_the_digests_and_a_child_process_keeps_it(tmp_path):
    """In this process: the folder ends in the package's digest. A child started with the
    parent's ``NUMBA_CACHE_DIR`` (configure sets it) uses that same folder, not one below it;
    one started with a base folder uses the digest's folder inside it."""
    if not jitcache.CACHING:
        pytest.skip("no writable cache folder on this machine: the kernels are compiled in memory")
    digest = jitcache.source_digest()
    assert jitcache.CACHE_DIR.name == digest
    code = textwrap.dedent(
        """
        from rssbench.filter.kernels import jitcache
        print(jitcache.CACHE_DIR)
        """
    )
    for given, want in ((jitcache.CACHE_DIR, jitcache.CACHE_DIR), (tmp_path, tmp_path / digest)):
        env = {**os.environ, "NUMBA_CACHE_DIR": str(given)}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        assert Path(out.stdout.strip()) == want


def test_stale_cache_folders_of_other_sources_are_pruned_and_nothing_else(tmp_path):
    """In the default base folder a start-up removes the digest-named folders no start-up has
    used for ``STALE_S``, keeps its own (however old its time stamp was: it marks it used), a
    recently used one of other sources, and anything not named like a digest; in a folder the
    user named (``NUMBA_CACHE_DIR``) it removes nothing. A child process with an empty cache
    home, so that the real ``configure`` runs on it."""
    digest = jitcache.source_digest()
    base = tmp_path / "home" / "rssbench" / "numba"
    old = time.time() - jitcache.STALE_S - 3600.0
    made = {}
    for name in (digest, "0123456789ab", "ba9876543210", "not-a-digest", "abcdef012345"):
        d = base / name
        d.mkdir(parents=True)
        (d / "index.nbi").write_bytes(b"x")
        made[name] = d
    for name in (digest, "0123456789ab", "not-a-digest"):
        os.utime(made[name], (old, old))
    (base / "abcdef012346").write_text("a file, not a folder")
    os.utime(base / "abcdef012346", (old, old))
    code = "from rssbench.filter.kernels import jitcache; print(jitcache.CACHE_DIR)"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "home")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()) == made[digest]
    left = sorted(p.name for p in base.iterdir())
    names = [digest, "ba9876543210", "not-a-digest", "abcdef012345", "abcdef012346", jitcache.LOCK_NAME]
    assert left == sorted(names)  # (the lock file: the start-ups' and the prunes', jitcache.base_lock)
    assert time.time() - made[digest].stat().st_mtime < 600.0  # marked used
    # a folder the user named: nothing in it is removed
    mine = tmp_path / "mine"
    (mine / "0123456789ab").mkdir(parents=True)
    os.utime(mine / "0123456789ab", (old, old))
    env = {**env, "NUMBA_CACHE_DIR": str(mine)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert sorted(p.name for p in mine.iterdir()) == sorted(["0123456789ab", digest])


def test_a_prune_removes_nothing_while_a_start_up_marks_its_folder(tmp_path, monkeypatch):
    """The lock between a start-up marking its folder used and a prune (``base_lock``): while
    another process's start-up holds the base folder's lock shared (a child process, as another
    installation's start-up), a prune removes nothing and returns at once; once it is released,
    the stale folder goes. And a prune reads each time stamp under its lock: a folder a start-up
    marked just before the prune got the lock stays."""
    base = tmp_path / "numba"
    stale = base / "0123456789ab"
    stale.mkdir(parents=True)
    old = time.time() - jitcache.STALE_S - 3600.0
    os.utime(stale, (old, old))
    keep = base / "ffffffffffff"
    holder = textwrap.dedent(
        """
        import fcntl, os, sys
        fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)
        fcntl.flock(fd, fcntl.LOCK_SH)
        print("held", flush=True)
        sys.stdin.read()
        """
    )
    child = subprocess.Popen(
        [sys.executable, "-c", holder, str(base / jitcache.LOCK_NAME)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert child.stdout.readline().strip() == "held"
        t0 = time.perf_counter()
        assert jitcache.prune(base, keep) == [] and stale.is_dir()
        assert time.perf_counter() - t0 < 5.0  # it does not wait for the start-up
    finally:
        child.stdin.close()
        child.wait(timeout=30)
    real = jitcache.base_lock

    @contextlib.contextmanager
    def marked_first(folder, exclusive):
        os.utime(stale)  # another start-up marks the folder before the prune gets the lock
        with real(folder, exclusive) as held:
            yield held

    monkeypatch.setattr(jitcache, "base_lock", marked_first)
    assert jitcache.prune(base, keep) == [] and stale.is_dir()
    monkeypatch.setattr(jitcache, "base_lock", real)
    os.utime(stale, (old, old))
    assert jitcache.prune(base, keep) == [stale] and not stale.exists()
