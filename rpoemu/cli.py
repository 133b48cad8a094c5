"""Command line: ``rpoemu <command> ...``. Exit codes: 0 ok, 1 a check failed, 2 bad input."""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import sys
from pathlib import Path

from rpoemu import __version__
from rpoemu.cli_args import (
    CONNECT_ENDPOINT,
    LISTEN_ENDPOINT,
    OUT_DIR,
    OUT_FILE,
    PORT,
    POSITIVE_HZ,
    POSITIVE_S,
    RT_PRIORITY,
    add_plan_arguments,
)
from rpoemu.cli_commands import COMMANDS, Subcommands, add_stubs
from rpoemu.errors import (
    EXIT_BAD_INPUT,
    EXIT_CHECK_FAILED,
    EXIT_OK,
    InputError,
    Interrupted,
    NotArmedError,
    RpoemuError,
    SessionBusyError,
)


def _cmd_run(args: argparse.Namespace) -> int:
    from rpoemu.runtime.run import run_main

    return run_main(args)


def _cmd_schema(args: argparse.Namespace) -> int:
    from rpoemu.runtime.messages import MESSAGE_TYPES, json_schema, schema_name

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from rpoemu.runtime.wire import CDR_TYPES, idl

    for t in MESSAGE_TYPES.values():
        path = out / f"{schema_name(t)}.json"
        path.write_text(json.dumps(json_schema(t), indent=2, sort_keys=True) + "\n")
        print(f"wrote {path}")
        if t in CDR_TYPES:                   # what it travels as: the IDL its logs hold
            path = out / f"{schema_name(t)}.idl"
            path.write_text(idl(t))
            print(f"wrote {path}")
    return EXIT_OK


def _cmd_router(args: argparse.Namespace) -> int:
    from rpoemu.runtime.multiprocess import run_router

    if args.zenoh_config and args.listen:
        raise InputError("--listen", "--zenoh-config gives the endpoints; give one of them")
    if args.zenoh_config and args.secure:
        raise InputError("--secure", "--zenoh-config is a whole configuration; the secured "
                         "router's is built from the PKI directory (see rpoemu acl)")
    from rpoemu.runtime.setup import DEFAULT_ROUTER

    if args.rt_priority is not None:
        from rpoemu.runtime.request import check_rt_priority

        check_rt_priority(args.rt_priority, realtime=True)
    if args.secure:
        from rpoemu.secure.tls import DEFAULT_SECURE_ROUTER

        return run_router(args.listen or DEFAULT_SECURE_ROUTER, secure=args.secure,
                          rt_priority=args.rt_priority)
    return run_router(args.listen or DEFAULT_ROUTER, args.zenoh_config,
                      rt_priority=args.rt_priority)


def _node_names(text: str) -> tuple[str, ...]:
    from rpoemu.runtime.multiprocess import node_names

    try:
        return node_names(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from err


def _cmd_node(args: argparse.Namespace) -> int:
    from rpoemu.runtime.multiprocess import run_node

    return run_node(args)


def _cmd_gen(args: argparse.Namespace) -> int:
    from rpoemu.traj.generate import generate

    for line in generate(args):
        print(line)
    return EXIT_OK


def _cmd_can_budget(args: argparse.Namespace) -> int:
    import msgspec

    from rpoemu.control import base_controller_class, base_controllers
    from rpoemu.drivers.can_config import budgets, with_wheel_modes
    from rpoemu.rig import load_rig

    rig = load_rig(args.rig)
    if rig.can is None:
        raise InputError(args.rig, "has no [can] section", key="can")
    if args.base_controller not in base_controllers():
        raise InputError("--base-controller", f"{args.base_controller!r}: no such controller; "
                         f"known: {', '.join(base_controllers())}")
    cfg = rig.can if args.rate is None else msgspec.structs.replace(rig.can, rate_Hz=args.rate)
    results = budgets(with_wheel_modes(cfg, base_controller_class(args.base_controller).commands))
    for b in results:
        print(b.explain())
    return EXIT_OK if all(b.fits for b in results) else EXIT_CHECK_FAILED


def _cmd_rig_check(args: argparse.Namespace) -> int:
    from rpoemu.rig import load_rig

    rig = load_rig(args.rig)
    print(f"{args.rig}: rig {rig.rig.name!r} is valid"
          + (" (controllers use their own [base_model])" if rig.base_model else ""))
    return EXIT_OK


def _add_session_arguments(p: argparse.ArgumentParser) -> None:
    """What ``run`` and ``node`` share: the files, the backend and the clock."""
    add_plan_arguments(p)
    from rpoemu.backend import backend_names, backend_options
    from rpoemu.control import base_controllers

    p.add_argument("--base-controller", choices=list(base_controllers()), default=None,
                   help="the base's controller (default: the session's [control] base, "
                   "dynamic): dynamic commands winding voltages, kinematic wheel speeds")

    p.add_argument("--backend", default="sim", choices=backend_names(),
                   help="backend name (default sim)")
    p.add_argument("--realtime", action="store_true",
                   help="pace by the wall clock at the control rate (default: lockstep)")
    p.add_argument("--rt-priority", type=RT_PRIORITY, default=None, metavar="N",
                   help="realtime: run the session at SCHED_FIFO priority N (1-99) once it "
                   "starts (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= N)")
    p.add_argument("--plant-rate", type=POSITIVE_HZ, default=None, metavar="HZ",
                   help="simulated plant's integration rate, an integer multiple of the "
                   "control rate (default: the session's [sim] or the rig's)")
    p.add_argument("--duration", type=POSITIVE_S, default=None, metavar="S",
                   help="run only the first S seconds of the plan (at most its length)")
    p.add_argument("--out", default="out/session.mcap", type=OUT_FILE, help="MCAP log (default "
                   "out/session.mcap)")
    p.add_argument("--no-scene", action="store_true", help="leave the rig's frames and 3D "
                   "scene (for Foxglove, 50 Hz) out of the log")
    from rpoemu.errors import BackendError
    from rpoemu.registry import PluginError

    for name in backend_names():                    # each backend's own options
        try:
            backend_options(name).add_to(p, name)
        except (PluginError, BackendError) as err:  # said in --help; an error when chosen
            p.add_argument_group(f"backend {name}", f"cannot be loaded: {err}")


class Parser(argparse.ArgumentParser):
    """argparse's parser, but with ``--json`` on the command line its errors are the one JSON
    object on stdout too (``{"error": ..., "exit": 2}``)."""

    def error(self, message: str):
        if "--json" in _ARGV:
            print(json.dumps({"error": f"{self.prog}: {message}", "exit": EXIT_BAD_INPUT}))
            sys.exit(EXIT_BAD_INPUT)
        super().error(message)


_ARGV: list[str] = []


_REGISTERED_ELSEWHERE = (          # (names, the module that adds their parsers, its function)
    (("pki", "acl", "estop"), "rpoemu.secure.commands", "add_commands"),
    (("view",), "rpoemu.viz.commands", "add_command"),
    (("sweep",), "rpoemu.sweep.commands", "add_command"),
    (("validate",), "rpoemu.validation.commands", "add_commands"),
)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Every subcommand (``command`` None), or with ``command`` (the one being run) that one
    alone (or with the few registered beside it, as ``pki``, ``acl`` and ``estop``): the
    others' parsers import their modules, and ``run`` and ``node`` every backend's options.
    Any other ``command`` (none, as for ``--version``, or a typo): every command by name and
    help only (:data:`~rpoemu.cli_commands.COMMANDS`), which imports none of them."""
    parser = Parser(prog="rpoemu", description=__doc__)
    parser.add_argument("--version", action="version", version=f"rpoemu {__version__}")
    action = parser.add_subparsers(dest="command", required=True)
    if command is not None and command not in COMMANDS:
        add_stubs(action)
        return parser
    only, sub = command, Subcommands(action)

    def wants(*names: str) -> bool:
        return only is None or only in names

    if wants("rig"):
        rig = sub.add_parser("rig")
        rig_sub = rig.add_subparsers(dest="rig_command", required=True)
        check = rig_sub.add_parser("check", help="validate a rig TOML file (exit 2 if invalid)")
        check.add_argument("rig", help="rig TOML file")
        check.set_defaults(func=_cmd_rig_check)
    if wants("check"):
        from rpoemu.traj.commands import add_check

        add_check(sub)
    if wants("run"):
        _add_run(sub)
    if wants("can-budget"):
        from rpoemu.rig import default_rig_path

        can = sub.add_parser("can-budget")
        can.add_argument("--rig", default=str(default_rig_path()), help="rig TOML with [can]")
        can.add_argument("--rate", type=POSITIVE_HZ, default=None, help="cycle rate to check "
                         "(default [can] rate_Hz)")
        can.add_argument("--base-controller", default="dynamic", metavar="NAME",
                         help="the wheel drives that name no mode run in this controller's "
                         "(default dynamic: profile_torque; kinematic: profile_velocity)")
        can.set_defaults(func=_cmd_can_budget)
    if wants("schema"):
        sch = sub.add_parser("schema")
        sch.add_argument("--out", default="schemas", type=OUT_DIR, help="directory (default "
                         "schemas/)")
        sch.set_defaults(func=_cmd_schema)
    if wants("router"):
        _add_router(sub)
    if wants("node"):
        _add_node(sub)
    if wants("analyze", "log", "export", "compare", "replay"):
        from rpoemu.log.commands import add_commands as add_log_commands

        add_log_commands(sub, only)
    if wants("gen"):
        gen = sub.add_parser("gen")
        from rpoemu.traj.generate import add_arguments

        add_arguments(gen)
        gen.set_defaults(func=_cmd_gen)
    for names, module, add in _REGISTERED_ELSEWHERE:
        if wants(*names):
            getattr(importlib.import_module(module), add)(sub)
    return parser


def _add_run(sub) -> None:
    run = sub.add_parser("run")
    _add_session_arguments(run)
    from rpoemu.runtime.setup import BUS_LAYOUTS

    run.add_argument("--bus", choices=BUS_LAYOUTS, default="shared",
                     help="shared: all nodes on one Zenoh session (default, fastest); mesh: "
                     "each node its own session, peers over loopback TCP (same keys and bytes)")
    run.add_argument("--live", action="store_true", help="serve the rig's scene, frames and "
                     "plots (50 Hz) to Foxglove over its WebSocket protocol on 127.0.0.1 "
                     "while the session runs")
    run.add_argument("--live-port", type=PORT, default=None, metavar="N", help="the live "
                     "view's port (default 8765; 0: any free port, printed)")
    run.add_argument("--json", action="store_true", help="print the summary as JSON")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)


def _add_router(sub) -> None:
    rtr = sub.add_parser("router")
    rtr.add_argument("--listen", type=LISTEN_ENDPOINT, help="endpoint (default "
                     "tcp/127.0.0.1:7447; port 0: any free port, printed)")
    rtr.add_argument("--zenoh-config", metavar="FILE.json5", help="a Zenoh router "
                     "configuration (deploy/zenoh/router.json5); replaces --listen")
    rtr.add_argument("--secure", metavar="DIR", help="mutual TLS with the lab's "
                     "certificates in DIR (rpoemu pki init) and the default-deny ACL of its "
                     "rig; listens on tls/127.0.0.1:7448 unless --listen says otherwise")
    rtr.add_argument("--rt-priority", type=RT_PRIORITY, default=None, metavar="N",
                     help="forward at SCHED_FIFO priority N (1-99), as a realtime session's "
                     "nodes do (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= N)")
    rtr.set_defaults(func=_cmd_router)


def _add_node(sub) -> None:
    node = sub.add_parser("node")
    from rpoemu.runtime.setup import NODE_NAMES

    node.add_argument("name", type=_node_names, metavar="NAME[,NAME...]",
                      help=f"of {', '.join(NODE_NAMES)}; several, comma-separated, share one "
                      "session (e.g. the control host's supervisor,reference,base_controller,"
                      "stewart_controller)")
    _add_session_arguments(node)
    zn = node.add_argument_group("Zenoh (default: a client of the router on "
                                 "tcp/127.0.0.1:7447)")
    zn.add_argument("--connect", action="append", metavar="EP", type=CONNECT_ENDPOINT,
                    help="endpoint to connect to "
                    "(repeatable): the router, or with --listen the nodes started earlier")
    zn.add_argument("--listen", action="append", metavar="EP", type=LISTEN_ENDPOINT,
                    help="be a peer listening here "
                    "(repeatable), so other node processes link to this one directly")
    zn.add_argument("--zenoh-config", metavar="FILE.json5", help="a Zenoh configuration "
                    "(deploy/zenoh/); replaces --connect and --listen")
    zn.add_argument("--secure", metavar="DIR", help="link to the secured router (rpoemu "
                    "router --secure; default tls/127.0.0.1:7448) by mutual TLS with this "
                    "node's certificate from DIR: one node per process, no peer mesh")
    from rpoemu.runtime.setup import START_TIMEOUT_S

    node.add_argument("--start-timeout", type=POSITIVE_S, default=START_TIMEOUT_S, metavar="S",
                      help="the supervisor waits this long for every node; another node this "
                      f"long (+10 s) for the session to start (default {START_TIMEOUT_S:g})")
    node.set_defaults(func=_cmd_node)


def main(argv: list[str] | None = None) -> int:
    """Exit 0 ok, 1 a check failed or the session did not complete, 2 bad input, 130/143 a
    session stopped by SIGINT/SIGTERM, 141 stdout closed early (``| head``)."""
    code = _main(argv)
    bus = sys.modules.get("rpoemu.runtime.bus")
    if argv is None and bus is not None and bus.closing_left():
        # a Zenoh session still closing (a frozen peer) would abort the interpreter's exit
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _main(argv: list[str] | None) -> int:
    _ARGV[:] = sys.argv[1:] if argv is None else argv
    # the application's choice, not the library's: canopen's own warnings repeat what our
    # errors say (a library import changes no other library's logging)
    logging.getLogger("canopen").setLevel(logging.ERROR)
    try:
        # the first word that is no option is the subcommand ("": none, as for --version)
        args = build_parser(next((a for a in _ARGV if not a.startswith("-")), "")
                            ).parse_args(argv)
        if getattr(args, "session", "") is None:
            from rpoemu.session_config import default_session_path

            args.session = str(default_session_path())
        return args.func(args)
    except (InputError, NotArmedError, SessionBusyError) as err:
        return _fail(err, EXIT_BAD_INPUT)
    except Interrupted as err:
        return _fail(err, err.exit_code)
    except RpoemuError as err:
        return _fail(err, EXIT_CHECK_FAILED)
    except OSError as err:                # a file or directory it could not use
        if isinstance(err, BrokenPipeError):
            return _quiet_broken_pipe()
        return _fail(err, EXIT_CHECK_FAILED)
    except KeyboardInterrupt:             # before or after a session: nothing was moving
        print("rpoemu: interrupted", file=sys.stderr)
        return 130


def _quiet_broken_pipe() -> int:
    """The reader went away (``| head``): say nothing more (Python's own flush at exit would
    otherwise complain about stdout)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 141


def _fail(err: Exception, code: int) -> int:
    print(f"rpoemu: error: {err}", file=sys.stderr)
    if "--json" in _ARGV:
        print(json.dumps({"error": str(err), "exit": code}))
    return code


if __name__ == "__main__":
    sys.exit(main())
