"""The subcommands of ``rpoemu`` with their line of help: the one table from which
``rpoemu --help`` is built alone (importing no command's module), and which names each
command when its own module builds its full parser (:class:`Subcommands`)."""

from __future__ import annotations

COMMANDS: dict[str, str] = {
    "rig": "rig configuration tools",
    "check": "preflight a trajectory: parse, map into the lab, split base/platform, check every "
        "sample (exit 0 feasible, 1 infeasible, 2 bad input)",
    "run": "the main job: preflight, then a full emulation session on the bus, recorded to "
        "MCAP, with a tracking summary",
    "can-budget": "CAN bus time per cycle with worst-case bit stuffing, per bus (exit 1 if a "
        "bus is over its load limit)",
    "schema": "write the JSON Schema of every bus message, and the OMG IDL of those that travel "
        "as CDR",
    "router": "run a Zenoh router (loopback, scouting off) until interrupted",
    "node": "run one session node (or a group sharing one session) as a Zenoh client of a "
        "router or a peer of the other node processes",
    "analyze": "emulation fidelity (lab and orbital frame), tracking, effort, timing, events, "
        "docking verdict of one log (exit 1 if a requirement fails or the log is "
        "incomplete)",
    "log": "log files: info, recover, foxglove, scene",
    "export": "the log as tables: one long table per channel (integer-nanosecond stamps, "
        "reference windows one row per sample) and, aligned, state, reference and error per "
        "stamp",
    "compare": "two or more logs side by side: provenance, every metric with deltas, the state "
        "difference over time, and for lockstep runs of the same inputs whether the physics "
        "are identical",
    "replay": "the log's states and references through today's controllers (no plant, no bus), "
        "their commands against the recorded (exit 1 beyond --tolerance)",
    "gen": "generate a Clohessy-Wiltshire approach (OEM + AEM or CSV)",
    "pki": "a lab's certificates for the secured bus (mutual TLS)",
    "acl": "print the router's access control for a rig (default deny, one put grant per role "
        "and key), generated from the key table",
    "estop": "the operator's e-stop: stop a running session from any terminal, and say what "
        "became of it: exit 0 the session confirmed it, 1 a session is there and did not "
        "confirm in time, 3 no session (the router passed it, no supervisor there), 4 "
        "denied (the router did not pass it: a revoked or unknown certificate)",
    "view": "serve a running multi-process session's scene to Foxglove (live), listening on the "
        "bus only",
    "sweep": "Monte Carlo over the rig's or session's values: every sample a lockstep session on "
        "Dask; a table and a report (exit 1 if a sample did not complete)",
    "validate": "validation scenarios of the paper",
}
"""Every subcommand, in the order ``--help`` lists them."""


class Subcommands:
    """argparse's subparsers as a command's module sees them: ``add_parser(name)`` takes the
    command's help from :data:`COMMANDS` (no second copy of it in the module)."""

    def __init__(self, action) -> None:
        self._action = action

    def add_parser(self, name: str, **kwargs):
        return self._action.add_parser(name, help=COMMANDS[name], **kwargs)


def add_stubs(action) -> None:
    """Every command by name and help alone: enough for ``rpoemu --help``, ``--version`` and
    a mistyped command's error, which list the commands but read none of their options."""
    for name in COMMANDS:
        Subcommands(action).add_parser(name)
