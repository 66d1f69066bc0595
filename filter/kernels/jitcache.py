"""Where numba keeps the compiled filter kernels: the user's cache directory, never the package.

numba's default is a ``__pycache__`` folder next to the sources. For an installed package that
means writing into site-packages: files pip never recorded, which survive an uninstall and then
shadow the next install of the package (a leftover ``rssbench/filter/__pycache__`` is imported as
a namespace package), and which fail on a read-only installation. So before numba is imported
(:mod:`rssbench.filter.kernels.core` imports this module first) the cache is pointed at

1. ``NUMBA_CACHE_DIR`` when the user set it (numba's own setting), else
2. ``<user cache dir>/rssbench/numba`` (``platformdirs.user_cache_dir``: ``$XDG_CACHE_HOME`` or
   ``~/.cache`` on Linux).

and within it a folder named by a digest of the sources the kernels are built from (every
``.py`` file of ``filter/`` and ``sim/``, :func:`source_digest`). numba keys a cached kernel on its
own file's size and time stamp only: a constant it imports from another module (``rss_ukf``'s
``WALK_MIN_N``, ``sim.stream``'s ``GAP_FACTOR``) can change while the kernel's file does not, and
numba would load the old machine code (measured: a changed imported constant, and the kernel's
file touched, still ran the old value). Another set of sources is another folder. numba
mirrors each source file's absolute path below it, so an editable checkout and a regular install
keep separate entries. Each start-up marks its folder used (its time stamp) and, in the default
base folder only (never in one the user named), removes the folders of other sources that no
start-up has used for :data:`STALE_S` (every edit of a source and every upgrade leaves one, 5-70
MB each: a checkout under development had gathered 21 of them, 343 MB); a folder another
installation still uses is marked by its every start and stays. A start-up marks its folder
holding a shared lock on the base folder's ``.lock`` file, and a prune removes only holding it
exclusively (or not at all, when another start-up holds it), each folder's time stamp read again
under the lock: a folder another installation's start-up marks at the same moment is not
removed under it (:func:`base_lock`). When the folder cannot be
created or written (a read-only image, no writable home) the kernels are compiled in memory in
every process, and one line on stderr says so: nothing fails, only the first call of each
kernel is slower.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import platformdirs

#: the folder numba caches into, or None when no writable folder was found (compiled in memory)
CACHE_DIR: Path | None = None
#: whether the kernels are cached on disk (the ``cache=`` argument of every ``njit``)
CACHING: bool = False


def _writable(folder: Path) -> str | None:
    """None when ``folder`` exists (made if needed) and a file can be written in it, else why not."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return None


#: a cache folder of other sources is removed once no start-up has used it for this long (s)
STALE_S = 14 * 86400.0
#: the characters of a digest's name (:func:`source_digest`'s 12 hex digits): nothing else is removed
_HEX = frozenset("0123456789abcdef")

#: the package's folder (``filter/kernels/jitcache.py`` is two below it)
PACKAGE_DIR = Path(__file__).resolve().parents[2]


def source_digest(root: Path = PACKAGE_DIR, folders: tuple[str, ...] = ("filter", "sim")) -> str:
    """A digest (12 hex digits) of every ``.py`` file below ``root``'s ``folders``: each one's path
    relative to ``root`` and its bytes, in sorted order. About 2 ms for the package's 60 files."""
    h = hashlib.sha1()
    for path in sorted(p for d in folders for p in (root / d).rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


#: the lock file in the base folder: a start-up marks its folder holding it shared, a prune
#: removes holding it exclusively
LOCK_NAME = ".lock"


@contextlib.contextmanager
def base_lock(base: Path, exclusive: bool) -> Iterator[bool]:
    """Hold ``base``'s lock file (``flock``): shared, waiting for a prune to finish (a start-up
    marking its folder), or exclusive without waiting (a prune). Yields whether the lock is held:
    False for an exclusive one another process holds. Where the file cannot be opened or the
    platform has no ``flock`` it yields True without a lock (the race it closes is then open)."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield True
        return
    try:
        fd = os.open(base / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        yield True
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB if exclusive else fcntl.LOCK_SH)
        except OSError:
            yield False  # another start-up is marking its folder: prune another time
            return
        yield True
    finally:
        os.close(fd)  # (releases the lock)


def prune(base: Path, keep: Path, now: float | None = None) -> list[Path]:
    """Remove the folders in ``base`` named like a source digest, other than ``keep``, whose time
    stamp is older than :data:`STALE_S` (no start-up used them since); anything else there is
    left alone, and a folder that cannot be read or removed is skipped. Only with ``base``'s lock
    held exclusively (:func:`base_lock`; nothing is removed while another start-up holds it), each
    time stamp read under it. Returns what was removed."""
    now = time.time() if now is None else now
    removed: list[Path] = []
    try:
        entries = list(base.iterdir())
    except OSError:
        return removed
    candidates = [d for d in entries if d.name != keep.name and len(d.name) == 12 and set(d.name) <= _HEX]
    if not candidates:
        return removed
    with base_lock(base, exclusive=True) as held:
        if held:
            removed = _remove_stale(candidates, now)
    return removed


def _remove_stale(candidates: list[Path], now: float) -> list[Path]:
    """:func:`prune`'s removal of its digest-named candidates, the lock held."""
    removed = []
    for d in candidates:
        try:
            if not d.is_dir() or now - d.stat().st_mtime <= STALE_S:
                continue
            import shutil  # only where there is a folder to remove: start-up stays lean

            shutil.rmtree(d)
        except OSError:
            continue
        removed.append(d)
    return removed


def configure() -> bool:
    """Point numba's cache at the user's cache folder (or ``NUMBA_CACHE_DIR``); False, with one
    line on stderr, when no folder is writable. Idempotent; called on import."""
    global CACHE_DIR, CACHING
    given = os.environ.get("NUMBA_CACHE_DIR")
    default = Path(platformdirs.user_cache_dir("rssbench")) / "numba"
    base = Path(given) if given else default
    digest = source_digest()
    folder = base if base.name == digest else base / digest  # (a child process inherits the folder)
    problem = _writable(folder)
    if problem is not None:
        CACHE_DIR, CACHING = None, False
        print(
            f"rssbench: note: the compiled filters cannot be cached in {folder} ({problem}); "
            "compiling them in memory (set NUMBA_CACHE_DIR to a writable folder to cache them)",
            file=sys.stderr,
        )
        return False
    CACHE_DIR, CACHING = folder, True
    # in the default base (where prunes run; a child process's folder is in it too), a prune
    # running now finishes first; a folder the user named has no lock file put in it
    pruned_here = folder.parent == default
    with base_lock(folder.parent, exclusive=False) if pruned_here else contextlib.nullcontext():
        try:
            folder.mkdir(parents=True, exist_ok=True)  # (again: that prune may have removed it)
            os.utime(folder)  # used now: another installation's start-up does not prune it
        except OSError:
            pass
    if not given:  # the default base is this package's; a folder the user named is theirs
        prune(base, folder)
    os.environ["NUMBA_CACHE_DIR"] = str(folder)  # numba reads it on import, and child processes inherit it
    numba_config = sys.modules.get("numba.core.config")
    if numba_config is not None:  # numba already imported by someone else: set its live value too
        numba_config.CACHE_DIR = str(folder)
    return True


configure()


def cold(*dispatchers) -> bool:
    """Whether any of these numba functions has no machine code in the cache yet (its index file
    is missing: the next call compiles, about a minute for the filters from an empty cache).
    Best effort, from numba's cache object; False where that cannot be read."""
    for d in dispatchers:
        try:
            index = Path(d._cache._cache_file._index_path)
        except AttributeError:
            continue
        if CACHING and not index.exists():
            return True
    return False


#: what the command line says, once, before a cold kernel compiles
COMPILE_NOTE = (
    "rssbench: note: compiling the filter kernels into the cache once (about a minute on 2 cores; "
    "`rssbench compile` does it ahead)"
)
