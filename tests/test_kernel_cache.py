"""numba's cache follows the kernels' sources (rpoemu/kernel_cache.py)."""

import importlib
import os
import time
from pathlib import Path

import numba

import rpoemu  # noqa: F401  (installs the cache directory)
from rpoemu.kernel_cache import PREFIX, STALE_S, prune, sources_digest


def test_the_digest_follows_kernel_modules_only(tmp_path):
    (tmp_path / "sub").mkdir()
    kernel = tmp_path / "sub" / "k.py"
    plain = tmp_path / "p.py"
    kernel.write_text("from numba import njit\n\n@njit\ndef f(x):\n    return x\n")
    plain.write_text("def g():\n    return 1\n")
    before = sources_digest(tmp_path)
    plain.write_text("def g():\n    return 2\n")
    assert sources_digest(tmp_path) == before           # no kernel there: same cache
    kernel.write_text("from numba import njit\n\n@njit\ndef f(x):\n    return x + 1\n")
    edited = sources_digest(tmp_path)
    assert edited != before                             # an edited kernel: a new cache
    kernel.rename(tmp_path / "k.py")
    assert sources_digest(tmp_path) != edited           # moved: its path is hashed too


def test_a_kernel_compiled_now_is_cached_in_this_version_s_directory(tmp_path, monkeypatch):
    cache_dir = Path(numba.config.CACHE_DIR)
    if cache_dir.name.startswith(PREFIX):               # unless the user set one
        assert cache_dir.name == PREFIX + sources_digest()
    (tmp_path / "kc_probe.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert importlib.import_module("kc_probe").twice(21) == 42
    written = list(cache_dir.rglob("kc_probe.twice-*.nbi"))
    try:
        assert written, f"no index for the probe kernel under {cache_dir}"
    finally:
        for index in written:
            for f in index.parent.glob("kc_probe.twice-*"):
                f.unlink()


def test_other_versions_caches_go_once_stale_and_not_before(tmp_path):
    keep, fresh, stale = (tmp_path / f"{PREFIX}{n}" for n in ("keep", "fresh", "stale"))
    for d in (keep, fresh, stale):
        (d / "sub").mkdir(parents=True)
        (d / "sub" / "f.nbi").write_bytes(b"x")
    old = time.time() - STALE_S - 60
    for p in (stale / "sub" / "f.nbi", stale / "sub", stale):
        os.utime(p, (old, old))
    os.utime(keep / "sub" / "f.nbi", (old, old))        # ours: kept however old
    prune(tmp_path, keep)
    assert keep.exists() and fresh.exists() and not stale.exists()
