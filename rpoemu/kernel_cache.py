"""Where numba caches the compiled kernels: one directory per version of their sources.

numba checks a cached kernel against its own source file only, not against the kernels it
calls or inlines from other files, and the plant's step inlines the model's kernels
(``rpoemu/model``; docs/benchmarks.md, seventh pass). An edit there would leave the plant's
cached code stale, silently. With the cache keyed by a hash of every module that defines a
kernel, an edit is a recompile instead (about 12 s). A ``NUMBA_CACHE_DIR`` set by the user
wins; ``make clean-numba`` still empties the cache.

Set up when the first kernel is declared, not when ``rpoemu`` is imported: every kernel
module takes ``njit`` (or ``jit``) from here, which installs the cache directory first. So
``import rpoemu`` (or ``rpoemu.log``) changes no environment variable and deletes nothing.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import time
from pathlib import Path

PACKAGE = Path(__file__).parent
PREFIX = "numba-"


def sources_digest(root: Path = PACKAGE) -> str:
    """A hash of every module under ``root`` that defines a numba kernel, and its path."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"njit" in text:
            h.update(path.relative_to(root).as_posix().encode() + b"\0" + text + b"\0")
    return h.hexdigest()[:16]


STALE_S = 24 * 3600
"""Other versions' caches untouched for this long are deleted: a process of an older
version may still be running (a session, a test run) and compiling into its own."""


_installed = False


def _installing(name: str):
    def decorator(*args, **kwargs):
        install()
        import numba

        return getattr(numba, name)(*args, **kwargs)
    decorator.__name__ = name
    decorator.__doc__ = f"``numba.{name}``, with this version's cache directory installed first."
    return decorator


njit = _installing("njit")
jit = _installing("jit")
"""(``jit(nopython=True)`` is how kernels kept out of the digest spell it: no inlining.)"""


def install() -> None:
    """Point numba at this version's cache (before any kernel is declared); drop the caches
    of other versions of this tree that nothing wrote to for STALE_S. Once per process."""
    global _installed
    if _installed:
        return
    _installed = True
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    pycache = PACKAGE / "__pycache__"
    here = pycache / f"{PREFIX}{sources_digest()}"
    os.environ["NUMBA_CACHE_DIR"] = str(here)      # node processes inherit it
    config = sys.modules.get("numba.core.config")
    if config is not None:                          # numba imported first: it read the env
        config.CACHE_DIR = str(here)
    prune(pycache, here)


def prune(pycache: Path, keep: Path) -> None:
    """Delete the other ``numba-*`` caches in ``pycache`` not written to for STALE_S."""
    if not pycache.is_dir():
        return
    now = time.time()
    for old in pycache.glob(f"{PREFIX}*"):
        if old != keep and now - _last_write(old) > STALE_S:
            shutil.rmtree(old, ignore_errors=True)


def _last_write(cache: Path) -> float:
    try:
        return max((p.stat().st_mtime for p in cache.rglob("*")), default=cache.stat().st_mtime)
    except OSError:                 # removed meanwhile by another process: nothing to do
        return time.time()
