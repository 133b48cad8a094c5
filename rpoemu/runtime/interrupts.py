"""SIGINT and SIGTERM during a session: a request to stop it the normal way (braking, then
the drives' quick stop), never a ``KeyboardInterrupt`` that unwinds past the motors.

The handler only records the signal; the waiting main thread turns it into the session's
stop. A second signal while the session brakes is acknowledged on stderr and changes
nothing: the stop already under way (braking, quick stop) must not be cut short. Exit codes
follow the shells' convention: 128 + the signal's number (130 for SIGINT, 143 for SIGTERM).
"""

from __future__ import annotations

import os
import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupts:
    """``with Interrupts() as stop:`` installs the handlers in the main thread and restores
    the previous ones on leaving."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0
        self.event = threading.Event()
        self._saved: dict[int, object] = {}

    def __enter__(self) -> Interrupts:
        for sig in SIGNALS:
            self._saved[sig] = signal.signal(sig, self._on_signal)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)

    def _on_signal(self, signum: int, frame) -> None:
        self.count += 1
        if self.signum is None:
            self.signum = signum
            self.event.set()
            os.write(2, f"\nrpoemu: {signal.Signals(signum).name}: stopping the session "
                        "(braking, then quick stop)\n".encode())
        else:                                # os.write: safe inside a signal handler
            os.write(2, f"\nrpoemu: {signal.Signals(signum).name} again: the stop is under "
                        "way (braking, then quick stop); it ends by itself\n".encode())

    @property
    def reason(self) -> str:
        return f"interrupted: {signal.Signals(self.signum).name}" if self.signum else ""

    @property
    def exit_code(self) -> int | None:
        return 128 + self.signum if self.signum else None
