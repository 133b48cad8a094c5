"""One error tree for rpoemu.

::

    RpoemuError
     +-- InputError           bad input: a file (file, key or field, line) or an --option
     |    +-- ConfigError      a rig or session file is malformed (file, key, line, reason)
     |    |    +-- ConflictError  values of several files and options that do not fit together
     |    +-- TrajectoryError  a trajectory file is malformed (file, line, field, reason)
     +-- ModelError           a model cannot be evaluated (singular mass matrix, bad state)
     |    +-- NonFiniteError   a state or command with NaN or infinities (never sent)
     +-- BackendError
     |    +-- BackendNotAvailableError (also NotImplementedError)
     |    +-- BackendInitError
     |    +-- BackendOperationError
     +-- BusError             the Zenoh bus could not be brought up (links to endpoints)
     +-- DeliveryError        a reader in this process failed on a message (faults the session)
     +-- RecordingError       the MCAP log could not be written (disk full, file gone)
     +-- Interrupted          a signal came before any session started (exit 128 + N)
     +-- SessionBusyError     another session holds the rig (refused at start, exit 2)
     +-- SafetyStop           motion was stopped by a watchdog, an e-stop or a fault
          +-- NotArmedError   hardware was asked to move without --arm and the rig name
          +-- WatchdogError   an input missing past its deadline, malformed or duplicated

The CLI maps InputError (ConfigError, TrajectoryError, a bad option), NotArmedError and
SessionBusyError to exit code 2 (refused before anything opens or moves), every other
RpoemuError to 1. Foreign exceptions are re-raised ``from`` the original so the cause stays
visible.
"""

from __future__ import annotations

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2
"""Exit codes: 0 ok, 1 a check failed or the session did not complete, 2 bad input (and 128 + N
after signal N, 141 for a closed stdout: see rpoemu.cli.main)."""


class RpoemuError(Exception):
    """Base of every error rpoemu raises on purpose."""


class InputError(RpoemuError):
    """A user-supplied file is malformed; carries where and why.

    :param path: the file
    :param reason: what is wrong, in words
    :param key: dotted key or field name, if one applies
    :param line: 1-based line number, if known
    """

    def __init__(self, path: str, reason: str, *, key: str | None = None,
                 line: int | None = None) -> None:
        self.path = str(path)
        self.reason = reason
        self.key = key
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        where = self.path if self.line is None else f"{self.path}:{self.line}"
        field = f" `{self.key}`" if self.key else ""
        return f"{where}:{field} {self.reason}"


class MissingExtraError(InputError):
    """A command needs an optional part of rpoemu that is not installed (``rpoemu[NAME]``,
    :mod:`rpoemu.extras`)."""


class ConfigError(InputError):
    """A rig or session configuration file is malformed or non-physical."""


class ConflictError(ConfigError):
    """Values that do not fit together (a rig's, a session's, an option's): every one named at
    once with its file and line, and a set that fits, so a fix is one edit, not one error
    at a time.

    :param what: what does not fit, in words
    :param problems: each value's error (its file, key, line and reason)
    :param fix: a consistent set, in words (the keys to change and to what)
    """

    def __init__(self, what: str, problems: list[InputError], fix: str = "") -> None:
        self.what, self.problems, self.fix = what, list(problems), fix
        first = self.problems[0]
        super().__init__(first.path, first.reason, key=first.key, line=first.line)

    def __str__(self) -> str:
        lines = [f"{self.what}:", *(f"  {p}" for p in self.problems)]
        return "\n".join([*lines, *([f"  a set that fits: {self.fix}"] if self.fix else [])])


class TrajectoryError(InputError):
    """A trajectory file is malformed."""


class ModelError(RpoemuError):
    """A dynamic model could not be evaluated at the given state."""


class NonFiniteError(ModelError):
    """A state or command holds NaN or an infinity (a diverged plant or controller): refused
    where its message is built, so it is never sent."""


class BackendError(RpoemuError):
    """Base of backend failures."""


class BackendNotAvailableError(BackendError, NotImplementedError):
    """The requested backend name is not registered or cannot be imported."""


class BackendInitError(BackendError):
    """A backend failed to start."""


class BackendOperationError(BackendError):
    """A running backend failed."""


class BusError(RpoemuError):
    """The Zenoh bus could not be brought up (a session could not link to its endpoints)."""


class SecurityError(BusError):
    """A secured link cannot be made: a certificate missing, expired, of another CA, or
    refused by the router; the message names the file or the endpoint and the cause."""


class DeliveryError(RpoemuError):
    """A subscriber in this process raised on a message handed to it inside a publisher's
    ``put``: the publisher's node faults, so a broken reader (the recorder, say) cannot drop
    messages while the session carries on."""


class RecordingError(RpoemuError):
    """The session's MCAP log could not be written."""


class Interrupted(RpoemuError):  # noqa: N818 (an event, not an error)
    """SIGINT or SIGTERM before the session started (e.g. while linking): nothing moved.

    :param signum: the signal's number (the exit code is 128 + it)
    """

    def __init__(self, signum: int, text: str) -> None:
        self.exit_code = 128 + signum
        super().__init__(text)


class SessionBusyError(RpoemuError):
    """Another session holds the rig (on this host, or on the bus): this one is refused
    before it declares anything a running session would hear, so nothing moved
    (``rpoemu/runtime/session_claim.py``)."""


class SafetyStop(RpoemuError):  # noqa: N818 (a stop, not an error)
    """Motion was stopped by a watchdog, an e-stop or a fault."""


class NotArmedError(SafetyStop):
    """Hardware drives were to be enabled without explicit arming (nothing was touched)."""


class WatchdogError(SafetyStop):
    """An input the session needs did not come within its deadline (a watchdog, or in
    lockstep the liveness deadline), or came malformed or twice: the backend brakes.

    :param kind: the session event it is reported as (``command_watchdog``, ...)
    """

    def __init__(self, kind: str, text: str) -> None:
        self.kind = kind
        super().__init__(text)
