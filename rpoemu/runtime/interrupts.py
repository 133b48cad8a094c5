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

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupts:
    """``with Interrupts() as stop:`` installs the handlers in the main thread and restores
    the previous ones on leaving; ``reason`` is "" until a signal came."""

    STOP = "stopping the session (braking, then quick stop)"
    UNDER_WAY = "the stop is under way (braking, then quick stop); it ends by itself"

    def __init__(self, doing: str = STOP, again: str = UNDER_WAY) -> None:
        """``doing``: what the signal does, ``again``: what a second one does not change,
        said on stderr (a listener's differ)."""
        self.signum: int | None = None
        self.doing, self.again = doing, again
        self._saved: dict[int, object] = {}

    def __enter__(self) -> Interrupts:
        for sig in SIGNALS:
            self._saved[sig] = signal.signal(sig, self._on_signal)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)

    def _on_signal(self, signum: int, frame) -> None:
        name = signal.Signals(signum).name
        if self.signum is None:
            self.signum = signum
            _say(f"\nrpoemu: {name}: {self.doing}\n")
        else:
            _say(f"\nrpoemu: {name} again: {self.again}\n")

    @property
    def reason(self) -> str:
        return f"interrupted: {signal.Signals(self.signum).name}" if self.signum else ""

    @property
    def exit_code(self) -> int | None:
        return 128 + self.signum if self.signum else None


def _say(text: str) -> None:
    """os.write: safe in a signal handler; a stderr that went away (``2>&1 | tee`` and its
    reader killed by the same Ctrl-C) must not turn the stop into an exception."""
    try:
        os.write(2, text.encode())
    except OSError:
        pass
