"""The optional extras (pyproject.toml): a session runs with none of them importable, and a
command that needs one exits 2 naming the extra and the pip command, before it starts. The
extras' modules are made unimportable in a fresh interpreter by a ``sitecustomize`` on the
path that puts a finder raising ImportError for them first on ``sys.meta_path``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from importlib.metadata import packages_distributions, requires

import pytest

from rpoemu.extras import EXTRAS
from tests.conftest import REPO

FLY = str(REPO / "examples" / "flyaround.csv")
OPTIONAL = ("dask", "distributed", "foxglove", "matplotlib", "pyarrow", "tomli_w")
"""Every module of the extras, written here apart from rpoemu/extras.py."""

BLOCKER = '''import os
import sys

BLOCKED = set(os.environ["RPOEMU_TEST_BLOCK"].split(","))


class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, Blocker())
'''


@pytest.fixture
def without_extras(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(BLOCKER)
    env = {**os.environ, "PYTHONPATH": f"{site}{os.pathsep}{REPO}",
           "RPOEMU_TEST_BLOCK": ",".join(OPTIONAL)}

    def python(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, *args], capture_output=True, text=True,
                              timeout=600, env=env, cwd=tmp_path)
    return python


@pytest.mark.timeout(900)
def test_a_session_runs_without_the_extras_and_a_command_needing_one_names_it(
        without_extras, tmp_path):
    for module in OPTIONAL:                                # the blocker blocks
        r = without_extras("-c", f"import {module}")
        assert r.returncode == 1 and "ModuleNotFoundError" in r.stderr, (module, r.stderr)
    r = without_extras("-m", "rpoemu.cli", "run", FLY, "--duration", "0.5", "--out",
                       str(tmp_path / "s.mcap"), "--no-progress")
    assert r.returncode == 0 and "session done" in r.stdout, r.stderr[-3000:]
    log = str(tmp_path / "s.mcap")
    cases = [
        (["run", FLY, "--live", "--live-port", "0", "--out", str(tmp_path / "l.mcap")],
         "--live", "live", tmp_path / "l.mcap"),
        (["sweep", str(REPO / "examples" / "sweep" / "demo.toml"), "--out",
          str(tmp_path / "sweep")], "rpoemu sweep", "sweep", tmp_path / "sweep"),
        (["export", log, "-o", str(tmp_path / "tables")], "rpoemu export", "analysis",
         tmp_path / "tables"),
        (["analyze", log, "--report", str(tmp_path / "report")], "--report", "analysis",
         tmp_path / "report"),
        (["log", "scene", log, "-o", str(tmp_path / "scene.png")], "rpoemu log scene",
         "analysis", tmp_path / "scene.png"),
    ]
    for args, what, extra, made in cases:
        r = without_extras("-m", "rpoemu.cli", *args)
        assert r.returncode == 2, (args, r.stderr[-3000:])
        assert f"rpoemu: error: {what}: needs rpoemu's {extra!r} extra" in r.stderr, r.stderr
        assert f"pip install 'rpoemu[{extra}]'" in r.stderr and "Traceback" not in r.stderr
        assert not made.exists(), made                     # said before anything was made


def test_the_extras_are_pyprojects_and_name_what_installs_their_modules():
    """rpoemu/extras.py's names against pyproject.toml, and each module against the
    distribution that installed it here (importlib.metadata), which the extra must list."""
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    assert set(EXTRAS) == set(extras) - {"test", "all"}
    assert extras["all"] == [f"rpoemu[{','.join(sorted(EXTRAS))}]"]
    assert {m for _, modules in EXTRAS.values() for m in modules} == set(OPTIONAL)

    def listed(extra: str) -> set[str]:
        """The distributions an extra installs: its own lines, an ``rpoemu[...]`` line's
        extras, and what a ``dist[x]`` line's extra x of that distribution requires."""
        out = set()
        for req in extras[extra]:
            name, _, tail = req.split(">")[0].partition("[")
            name, inner = _norm(name), tail.rstrip("]").split(",") if tail else []
            if name == "rpoemu":                           # rpoemu[analysis]: its own extra
                for e in inner:
                    out |= listed(e)
                continue
            out.add(name)
            for r in requires(name) or []:
                if any(f'extra == "{e}"' in r for e in inner):
                    out.add(_norm(re.split(r"[\s<>=!~;\[(]", r, maxsplit=1)[0]))
        return out
    dists = packages_distributions()
    for extra, (_, modules) in EXTRAS.items():
        for module in modules:
            names = {_norm(d) for d in dists[module]}
            assert names & listed(extra), (extra, module, names)


def _norm(name: str) -> str:
    return name.strip().lower().replace("_", "-")
