"""numba's cache follows the kernels' sources (rpoemu/kernel_cache.py)."""

import os

import numba

import rpoemu  # noqa: F401  (installs the cache directory)
from rpoemu.kernel_cache import PREFIX, sources_digest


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


def test_numba_caches_into_this_version_s_directory():
    cache_dir = numba.config.CACHE_DIR
    assert cache_dir == os.environ["NUMBA_CACHE_DIR"]
    if os.path.basename(cache_dir).startswith(PREFIX):  # unless the user set one
        assert cache_dir.endswith(PREFIX + sources_digest())
