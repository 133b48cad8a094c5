"""Run by tests/runtime/test_warm_start.py in a process of its own (its NUMBA_CACHE_DIR an empty
directory): one short lockstep session, with every numba compilation's end and the moment the
supervisor says ``running`` noted on one clock. Prints one JSON object: the session's state,
and the kernels that finished compiling after ``running`` (there must be none)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from numba.core import event

marks: dict[str, float] = {}
compiled: list[tuple[float, str]] = []


class _Compiles(event.Listener):
    def on_start(self, ev) -> None:
        pass

    def on_end(self, ev) -> None:
        if ev.kind == "numba:compile":
            compiled.append((time.monotonic(), str(ev.data.get("dispatcher"))))


def main(out: str) -> None:
    from rpoemu.runtime.nodes import supervisor
    from tests.runtime.conftest import completed_session

    set_state = supervisor.Supervisor.set_state

    def noted(self, state, *args, **kwargs):
        marks.setdefault(state, time.monotonic())
        return set_state(self, state, *args, **kwargs)

    supervisor.Supervisor.set_state = noted
    event.register("numba:compile", _Compiles())
    t0 = time.monotonic()
    completed_session(Path(out), 1.0)
    running = marks["running"]
    sys.stdout.write(json.dumps({"compiled_before": sum(t < running for t, _ in compiled),
                                 "compiled_after": [n for t, n in compiled if t >= running],
                                 "start_s": running - t0}) + "\n")


if __name__ == "__main__":
    main(sys.argv[1])
