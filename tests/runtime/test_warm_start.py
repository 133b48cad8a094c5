"""Nothing compiles inside a session's clock: every numba kernel a session calls has its
compiled code (built, or loaded from the cache) before the supervisor says ``running``, so a
cold cache on a loaded machine slows the start, never a control period (where a 20 s compile
would trip the state watchdog). Checked by the kernels' signatures: those the process has
when the session starts running are all it has when the session ends."""

from __future__ import annotations

import sys

import pytest

from rpoemu.runtime.nodes import supervisor
from tests.runtime.conftest import REPO, completed_session


def _signatures() -> dict[str, tuple[str, ...]]:
    """Every rpoemu kernel (a module's numba dispatcher) and the signatures it has code for."""
    from numba.core.registry import CPUDispatcher

    return {f"{name}.{attr}": tuple(map(str, v.signatures))
            for name, module in list(sys.modules.items()) if name.startswith("rpoemu")
            for attr, v in list(vars(module).items()) if isinstance(v, CPUDispatcher)}


@pytest.mark.timeout(600)
@pytest.mark.parametrize("backend, controller", [("sim", "dynamic"), ("sim", "kinematic"),
                                                 ("can", "dynamic")])
def test_every_kernel_is_ready_before_the_session_runs(tmp_path, monkeypatch, backend,
                                                       controller):
    at_running: dict = {}
    set_state = supervisor.Supervisor.set_state

    def snapshot(self, state, *args, **kwargs):
        if state == "running" and not at_running:
            at_running.update(_signatures())
        return set_state(self, state, *args, **kwargs)

    monkeypatch.setattr(supervisor.Supervisor, "set_state", snapshot)
    kw = {"backend": backend, "base_controller": controller}
    if backend == "can":
        kw.update(session=REPO / "examples" / "session_can.toml", plant_rate=None,
                  can_interface="virtual")
    completed_session(tmp_path / "s.mcap", 2.0, **kw)
    at_end = _signatures()
    called = {k: v for k, v in at_end.items() if v}
    assert called, "no kernel ran"
    late = {k: (at_running.get(k, ()), v) for k, v in at_end.items() if v != at_running.get(k)}
    assert not late, f"compiled or loaded inside the session: {late}"


@pytest.mark.timeout(1800)
def test_a_cold_cache_under_load_compiles_before_the_session_runs(tmp_path):
    """An empty numba cache and a CPU hog beside it (one busy process): the session's kernels
    compile (here 50 s quiet, 150 s under load) before the supervisor says ``running``, none
    after, and the session ends done: a slow start, never a watchdog in a control period."""
    import json
    import os
    import subprocess
    import sys

    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
               "PYTHONPATH": str(REPO)}
        r = subprocess.run([sys.executable, "-m", "tests.runtime.cold_start_probe",
                            str(tmp_path / "s.mcap")], cwd=REPO, env=env, capture_output=True,
                           text=True, timeout=1700)
    finally:
        hog.kill()
        hog.wait(10)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["compiled_before"] > 10            # the cache was cold: the kernels compiled
    assert got["compiled_after"] == [], got
