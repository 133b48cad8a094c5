"""``rpoemu pki init|issue``, ``rpoemu acl`` and ``rpoemu estop``: thin over
:mod:`rpoemu.secure`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rpoemu.cli_args import CONNECT_ENDPOINT, LISTEN_ENDPOINT, OUT_DIR, Number
from rpoemu.errors import EXIT_OK, InputError

ESTOP_WAIT_S = 5.0


def _rig_name(text: str) -> str:
    if not text or "/" in text or "*" in text or "$" in text or "#" in text:
        raise argparse.ArgumentTypeError(f"{text!r}: a rig name, as [rig] name gives it "
                                         "(no / * $ #)")
    return text


_rig_name.bad_examples = lambda: ["", "a/b", "lab*"]  # type: ignore[attr-defined]


def _host(text: str) -> str:
    if not text or any(c in text for c in "/ *\t"):
        raise argparse.ArgumentTypeError(f"{text!r}: a host name or an IP address")
    return text


_host.bad_examples = lambda: ["", "a/b", "x y"]  # type: ignore[attr-defined]


def add_commands(sub) -> None:
    from rpoemu.secure.pki import DEFAULT_DAYS, ROLES

    pki = sub.add_parser("pki")
    pki_sub = pki.add_subparsers(dest="pki_command", required=True)
    init = pki_sub.add_parser("init", help="a CA and one certificate per role: "
                              + ", ".join(ROLES) + " (private keys 0600)")
    init.add_argument("dir", type=OUT_DIR, help="a new directory (refused, exit 2, if it "
                      "holds any PKI file: a lab's CA or a host's certificates)")
    init.add_argument("--rig", required=True, type=_rig_name, help="the rig's name ([rig] "
                      "name of its rig file): the ACL's key prefix")
    init.add_argument("--host", action="append", default=[], type=_host, metavar="HOST",
                      help="a name or address the router is reached by, besides 127.0.0.1 "
                      "and localhost (repeatable; only the router's certificate names hosts)")
    init.add_argument("--days", type=Number(float, gt=0, unit="days"), default=DEFAULT_DAYS,
                      help=f"validity of the role certificates (default {DEFAULT_DAYS})")
    init.set_defaults(func=cmd_pki_init)
    iss = pki_sub.add_parser("issue", help="a new certificate for one role (e.g. one that "
                             "expired), from the directory's CA")
    iss.add_argument("dir", type=OUT_DIR)
    iss.add_argument("role", choices=ROLES)
    iss.add_argument("--host", action="append", default=[], type=_host, metavar="HOST",
                     help="router only: its names (default those of pki init)")
    iss.add_argument("--days", type=Number(float, gt=0, unit="days"), default=DEFAULT_DAYS)
    iss.set_defaults(func=cmd_pki_issue)
    rev = pki_sub.add_parser("revoke", help="revoke certificates (a leaked key): the "
                             "register in DIR/pki.json marks them, and the router's ACL, "
                             "generated from it, then grants them nothing; copy pki.json "
                             "to the router's host and restart the router")
    rev.add_argument("dir", type=OUT_DIR)
    rev.add_argument("which", nargs="+", metavar="SERIAL|ROLE|CN", help="a serial (8+ hex "
                     "digits of it), a role (every certificate of it) or a common name")
    rev.set_defaults(func=cmd_pki_revoke)

    acl = sub.add_parser("acl")
    acl.add_argument("--rig", required=True, type=_rig_name)
    acl.add_argument("--pki", metavar="DIR", help="the lab's register (DIR/pki.json): the "
                     "subjects are its certificates not revoked (without it: each role's "
                     "bare name, which no certificate of rpoemu pki carries: a template)")
    acl.add_argument("--router-config", metavar="PKI_DIR", help="print the whole secured "
                     "router configuration instead, its certificates in PKI_DIR on the "
                     "router's host (deploy/zenoh/secure/router.json5)")
    acl.add_argument("--listen", action="append", type=LISTEN_ENDPOINT, metavar="EP",
                     help="with --router-config: where it listens (default tls/0.0.0.0:7448, "
                     "every interface of the router's host)")
    acl.set_defaults(func=cmd_acl)

    es = sub.add_parser("estop")
    es.add_argument("--rig", required=True, type=_rig_name)
    es.add_argument("--connect", type=CONNECT_ENDPOINT, metavar="EP", help="the router "
                    "(default tcp/127.0.0.1:7447, or tls/127.0.0.1:7448 with --secure)")
    es.add_argument("--secure", metavar="DIR", help="the lab's PKI directory: link by "
                    "mutual TLS with its operator certificate")
    es.add_argument("--reason", default="operator e-stop", help="said in the session's log")
    es.add_argument("--timeout", type=Number(float, gt=0, unit="s"), default=ESTOP_WAIT_S,
                    help=f"how long to wait for the session to confirm (default "
                    f"{ESTOP_WAIT_S:g} s)")
    es.set_defaults(func=cmd_estop)


def cmd_pki_init(args) -> int:
    from rpoemu.secure.pki import ROLES, init

    pki = init(Path(args.dir), args.rig, tuple(args.host), args.days)
    print(f"{pki.dir}: CA ca.pem and {len(ROLES)} certificates ({', '.join(ROLES)}) for rig "
          f"{pki.rig!r}; keep ca.key offline, copy each host only its role's .pem and .key "
          "and ca.pem")
    return EXIT_OK


def cmd_pki_issue(args) -> int:
    from rpoemu.secure.pki import issue, load

    print(f"wrote {issue(load(args.dir), args.role, tuple(args.host), args.days)}")
    return EXIT_OK


def cmd_pki_revoke(args) -> int:
    from rpoemu.secure.pki import load
    from rpoemu.secure.register import revoke

    pki = load(args.dir)
    gone = revoke(pki.dir, args.which)
    for c in gone:
        print(f"revoked {c.cn} ({c.role}, serial {c.serial})")
    if not gone:
        print("nothing new to revoke: already revoked")
    print(f"now copy {pki.dir / 'pki.json'} to the router's host and restart its router "
          "(systemctl restart rpoemu-router): until then it still grants them")
    return EXIT_OK


def cmd_acl(args) -> int:
    from rpoemu.secure.acl import access_control
    from rpoemu.secure.pki import load
    from rpoemu.secure.register import names
    from rpoemu.secure.tls import router_settings

    if args.listen and not args.router_config:
        raise InputError("--listen", "applies with --router-config only")
    subjects = None
    if args.pki:
        pki = load(args.pki)
        if pki.rig != args.rig:
            raise InputError("--pki", f"{pki.dir} is the register of rig {pki.rig!r}")
        subjects = names(pki.dir)
    if not args.router_config:
        print(json.dumps({"access_control": access_control(args.rig, *(subjects or (None,)))},
                         indent=2))
        return EXIT_OK
    settings = router_settings(args.rig, args.router_config,
                               args.listen or ["tls/0.0.0.0:7448"], subjects)
    made = " ".join(["rpoemu acl --rig", args.rig, *(["--pki", args.pki] if args.pki else []),
                     "--router-config", args.router_config])
    print(f"// the secured router of rig {args.rig!r}: generated by {made}\n// (run it: "
          "zenohd -c this file, or rpoemu router --secure DIR, which builds the same)"
          + ("" if args.pki else "\n// a template: its subjects are the bare role names; "
             "a lab's is made with --pki DIR (its register of certificates)"))
    print(json.dumps(settings, indent=2))
    return EXIT_OK


def cmd_estop(args) -> int:
    """Put an EStop and tell what became of it (:mod:`rpoemu.secure.estop`)."""
    from rpoemu.runtime.setup import DEFAULT_ROUTER
    from rpoemu.runtime.zenoh_setup import zenoh_config
    from rpoemu.secure.estop import send

    if args.secure:
        from rpoemu.secure.pki import load
        from rpoemu.secure.tls import DEFAULT_SECURE_ROUTER, client_config

        pki = load(args.secure)
        if pki.rig != args.rig:
            raise InputError("--rig", f"{args.rig!r}: the certificates of {args.secure} are "
                             f"for rig {pki.rig!r}")
        cfg = client_config(pki, "operator", [args.connect or DEFAULT_SECURE_ROUTER])
    else:
        cfg = zenoh_config("client", connect=[args.connect or DEFAULT_ROUTER])
    code, said = send(cfg, args.rig, args.reason, args.timeout)
    print(said)
    return code
