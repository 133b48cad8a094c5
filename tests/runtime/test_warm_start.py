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
