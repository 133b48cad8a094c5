"""numba's cache follows the kernels' sources (rpoemu/kernel_cache.py)."""

import importlib
import os
import time
from pathlib import Path

import numba

import rpoemu.model.friction  # noqa: F401  (declares kernels: installs the cache directory)
from rpoemu.kernel_cache import PREFIX, STALE_S, prune, sources_digest
from tests.conftest import REPO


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


def _in_a_fresh_interpreter(code: str) -> str:
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, cwd=REPO, env=env)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_importing_rpoemu_has_no_side_effects():
    """No environment variable set, no other library's logger changed, numba not even
    imported, by the package, its CLI module, the log API or the CAN master."""
    out = _in_a_fresh_interpreter(
        "import logging, os, sys\n"
        "import rpoemu, rpoemu.cli, rpoemu.log, rpoemu.drivers.canopen_master\n"
        "print(os.environ.get('NUMBA_CACHE_DIR'), logging.getLogger('canopen').level,\n"
        "      'numba' in sys.modules)")
    assert out == "None 0 False"


def test_the_first_kernel_declared_installs_the_cache():
    out = _in_a_fresh_interpreter("import os, rpoemu.model.friction, numba\n"
                                  "print(os.environ['NUMBA_CACHE_DIR'], numba.config.CACHE_DIR)")
    env_dir, numba_dir = out.split()
    assert env_dir == numba_dir
    assert Path(env_dir).name == PREFIX + sources_digest()
