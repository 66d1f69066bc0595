"""numba's cache folder is named by a digest of the kernels' sources (``jitcache.source_digest``):
numba itself keys a cached kernel on its own file's size and time stamp, so a constant the kernel
imports from another module could change under machine code compiled with the old value."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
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
