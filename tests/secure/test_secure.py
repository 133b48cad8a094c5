"""The secured bus with a real router process and real certificates: who may put what (the
expected grants read from docs/keys.md, not from the ACL code), refusals with their cause,
the operator's e-stop, and a whole secure session against the embedded one."""

from __future__ import annotations

import datetime as dt
import json
import re
import shutil
import subprocess
import threading
import time

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from rpoemu.cli import main
from rpoemu.runtime.keys import Keys
from rpoemu.runtime.launch import cli, start_nodes, start_router, stop_all
from rpoemu.runtime.session import run_embedded
from rpoemu.secure import pki as pkis
from rpoemu.secure.tls import client_config
from tests.runtime.conftest import REPO, node_cli_args, physics_messages

RIG = "tamu-asoc"                        # examples/rig.toml's [rig] name
ROLES = ("supervisor", "reference", "base_controller", "stewart_controller", "backend",
         "recorder", "operator", "router")


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    return pkis.init(tmp_path_factory.mktemp("pki") / "lab", RIG)


@pytest.fixture(scope="module")
def router(lab):
    proc, endpoint = start_router(secure=str(lab.dir))
    yield endpoint
    stop_all({"router": proc})


def test_pki_init_writes_a_ca_and_a_private_key_and_certificate_per_role(lab):
    from cryptography.x509.oid import ExtendedKeyUsageOID

    ca = x509.load_pem_x509_certificate(lab.ca.read_bytes())
    assert (lab.dir / "ca.key").stat().st_mode & 0o777 == 0o600
    names = set()
    for role in ROLES:
        cert = x509.load_pem_x509_certificate(lab.cert(role).read_bytes())
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
        assert re.fullmatch(rf"{role}\.[0-9a-f]{{12}}", cn), cn
        assert f"{cert.serial_number:x}".startswith(cn.split(".")[1])
        names.add(cn)
        cert.verify_directly_issued_by(ca)
        usage = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        if role == "router":                 # the one server certificate, with its names
            assert list(usage) == [ExtendedKeyUsageOID.SERVER_AUTH]
            san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
            assert "127.0.0.1" in [str(ip) for ip in san.get_values_for_type(x509.IPAddress)]
        else:                                # client authentication only, no host names
            assert list(usage) == [ExtendedKeyUsageOID.CLIENT_AUTH]
            with pytest.raises(x509.ExtensionNotFound):
                cert.extensions.get_extension_for_class(x509.SubjectAlternativeName)
        assert lab.key(role).stat().st_mode & 0o777 == 0o600
    meta = json.loads((lab.dir / "pki.json").read_text())
    assert meta["rig"] == RIG
    assert {c["cn"] for c in meta["certificates"]} == names


def test_a_second_init_into_the_same_directory_is_refused(lab, capsys):
    assert main(["pki", "init", str(lab.dir), "--rig", RIG]) == 2
    assert "ca.pem: already there" in capsys.readouterr().err


def _documented_publishers() -> dict[str, set[str]]:
    """docs/keys.md's table: key -> the roles its publisher column names."""
    out = {}
    for line in (REPO / "docs" / "keys.md").read_text().splitlines():
        m = re.match(r"\| `rpoemu/<rig>/([^`]+)` \| [^|]+ \| ([^|]+) \|", line)
        if m:
            out[m.group(1)] = m.group(2).strip()
    return out


def _may_put(role: str, leaf: str) -> bool:
    """From the documented publisher column: a named role, "every node"/"each node" (not
    the operator), "anyone" (the e-stop); a node's heartbeat and events are its own."""
    per_node = next((p for p in ("heartbeat/", "session/event/") if leaf.startswith(p)), None)
    who = _documented_publishers()[f"{per_node}<node>" if per_node else leaf]
    if per_node:
        assert who.startswith("each node, its own"), who
        return role != "operator" and leaf == f"{per_node}{role}"
    if who.startswith("anyone"):
        return True
    if who.startswith(("every node", "each node")):
        return role != "operator"
    return role == who


LEAVES = ("base/ref", "platform/ref", "base/state", "platform/state", "base/cmd",
          "platform/cmd", "session/status", "session/event/backend", "session/event/recorder",
          "estop", "heartbeat/backend", "heartbeat/supervisor")


def _wait_for(pred, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def test_each_role_puts_only_what_the_key_table_gives_it(lab, router):
    keys = Keys(RIG)
    got: list[tuple[str, str]] = []
    lock = threading.Lock()
    listener = zenoh.open(client_config(lab, "recorder", [router]))

    def on(sample):
        with lock:
            got.append((str(sample.key_expr), sample.payload.to_string()))

    sub = listener.declare_subscriber(keys.all, on)
    sessions = {role: zenoh.open(client_config(lab, role, [router]))
                for role in ROLES if role != "router"}
    try:
        time.sleep(0.5)
        sent = []
        for role, s in sessions.items():
            for leaf in LEAVES:
                s.put(f"{keys.prefix}/{leaf}", f"{role}:{leaf}")
                sent.append((role, leaf))
            for wild in ("rpoemu/**", f"{keys.prefix}/*/cmd", f"{keys.prefix}/base/*",
                         f"{keys.prefix}/**"):
                s.put(wild, f"{role}:wild:{wild}")
        expected = {(f"{keys.prefix}/{leaf}", f"{role}:{leaf}") for role, leaf in sent
                    if _may_put(role, leaf)}
        # the recorder's own puts loop back to it only if granted: included above
        assert _wait_for(lambda: expected <= set(got), 5.0), expected - set(got)
        time.sleep(0.5)                  # anything denied would have come by now too
        with lock:
            extra = set(got) - expected
        assert not extra, sorted(extra)
        assert not [p for _, p in got if ":wild:" in p]
        assert ("rpoemu/tamu-asoc/estop", "operator:estop") in got
        assert ("rpoemu/tamu-asoc/base/cmd", "operator:base/cmd") not in got
    finally:
        sub.undeclare()
        for s in (*sessions.values(), listener):
            s.close()


def _node(lab_dir, role: str, endpoint: str, *extra) -> subprocess.CompletedProcess:
    return subprocess.run(cli("node", role, *node_cli_args(1.0), "--connect", endpoint,
                              "--secure", str(lab_dir), *extra),
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("case", ["rogue CA", "expired", "missing", "wrong rig"])
def test_a_node_whose_link_is_refused_fails_at_start_with_the_cause(lab, router, tmp_path,
                                                                     case):
    where = tmp_path / "pki"
    if case == "rogue CA":
        pkis.init(where, RIG)                       # another lab's CA, same role names
        expect = "presented certificate 'router."      # the lab's router, to this host
        expect_too = "not signed by"
    elif case == "wrong rig":
        pkis.init(where, "other-rig")
        expect = "are for rig 'other-rig'"
    else:
        shutil.copytree(lab.dir, where)
        if case == "expired":
            pkis.issue(pkis.load(where), "backend", days=1,
                    not_before=dt.datetime.now(dt.UTC) - dt.timedelta(days=3))
            expect = "expired on"
        else:
            (where / "backend.key").unlink()
            expect = "backend.key: missing"
    t0 = time.monotonic()
    r = _node(where, "backend", router, "--out", str(tmp_path / "x.mcap"))
    took = time.monotonic() - t0
    assert r.returncode == (2 if case == "wrong rig" else 1), r.stderr
    assert expect in r.stderr, r.stderr
    if case == "rogue CA":
        assert expect_too in r.stderr, r.stderr
    assert took < 20                              # at start, not after a start timeout
    assert not (tmp_path / "x.mcap").exists()


def test_an_expired_certificate_is_refused_by_the_router_itself(lab, router, tmp_path):
    """Past this host's own check (clock skew, a forged file), the router refuses it."""
    where = tmp_path / "pki"
    shutil.copytree(lab.dir, where)
    stale = pkis.load(where)
    pkis.issue(stale, "operator", days=1,
            not_before=dt.datetime.now(dt.UTC) - dt.timedelta(days=3))
    later = dt.datetime.now(dt.UTC) - dt.timedelta(days=2.5)   # a host whose clock is behind
    pkis.check_identity(stale, "operator", now=later)
    import rpoemu.secure.tls as tls

    cfg = tls.zenoh_config("client", connect=[router])
    tls._tls(cfg, stale, "operator", "connect")
    with pytest.raises(zenoh.ZError):
        zenoh.open(cfg)


@pytest.mark.parametrize("argv, say", [
    (["node", "supervisor,reference", "--secure", "D"], "runs one node"),
    (["node", "backend", "--secure", "D", "--listen", "tls/127.0.0.1:0"], "no peer mesh"),
    (["node", "backend", "--secure", "D", "--connect", "tcp/127.0.0.1:7447"], "tls/HOST:PORT"),
    (["router", "--secure", "D", "--listen", "tcp/127.0.0.1:0"], "tls/HOST:PORT"),
])
def test_what_a_secured_bus_refuses(lab, argv, say, capsys):
    argv = [str(lab.dir) if a == "D" else a for a in argv]
    if argv[0] == "node":
        argv[2:2] = node_cli_args(1.0)
    assert main(argv) == 2
    assert say in capsys.readouterr().err


def test_acl_prints_what_the_router_applies(capsys):
    assert main(["acl", "--rig", RIG]) == 0
    acl = json.loads(capsys.readouterr().out)["access_control"]
    assert acl["default_permission"] == "deny"
    for rule in acl["rules"]:
        if "put" in rule["messages"] and "ingress" in rule["flows"]:
            assert not any("*" in k for k in rule["key_exprs"]), rule


def test_the_deployed_router_config_is_the_generated_one(capsys):
    """deploy/zenoh/secure/router.json5 is what `rpoemu acl --router-config` writes for the
    example rig and the deployed PKI path (regenerate it when the keys change)."""
    path = REPO / "deploy" / "zenoh" / "secure" / "router.json5"
    assert main(["acl", "--rig", RIG, "--router-config", "/etc/rpoemu/pki"]) == 0
    assert path.read_text() == capsys.readouterr().out
    cfg = zenoh.Config.from_file(str(path))          # zenoh's own parser takes it
    assert json.loads(cfg.get_json("access_control/default_permission")) == "deny"
    assert json.loads(cfg.get_json("transport/link/tls/enable_mtls")) is True


def test_a_secure_session_runs_and_its_physics_equal_the_embedded_run(lab, make_setup,
                                                                      tmp_path):
    one = run_embedded(make_setup("one.mcap", duration=1.5), progress=False)
    assert one.state == "done"
    out = tmp_path / "secure.mcap"

    def args_of(g: str) -> list[str]:
        return node_cli_args(1.5, "sim", *(["--out", out] if g in ("recorder", "backend")
                                           else []))

    procs = start_nodes(("supervisor", "recorder", "reference", "base_controller",
                         "stewart_controller", "backend"), args_of, False,
                        secure=str(lab.dir))
    try:
        assert procs["supervisor"].wait(240) == 0, procs["supervisor"].output
        for g, p in procs.items():
            if g != "router":
                assert p.wait(60) == 0, (g, p.output)
    finally:
        stop_all(procs)
    assert "session done" in procs["supervisor"].output
    assert physics_messages(out) == physics_messages(one.mcap)


def test_the_operator_stops_a_running_secure_session_from_another_terminal(lab, tmp_path):
    out = tmp_path / "stopped.mcap"

    def args_of(g: str) -> list[str]:
        # lockstep (a loaded machine cannot fault it): long enough to be running still
        return node_cli_args(300.0, "sim",
                             *(["--out", out] if g in ("recorder", "backend") else []))

    procs = start_nodes(("supervisor", "recorder", "reference", "base_controller",
                         "stewart_controller", "backend"), args_of, False,
                        secure=str(lab.dir))
    states: list[str] = []
    watcher = zenoh.open(client_config(lab, "operator", [procs["router"].endpoint]))
    try:
        watcher.declare_subscriber(Keys(RIG).status, lambda s: states.append(
            json.loads(s.payload.to_bytes())["state"]))
        assert _wait_for(lambda: "running" in states, 120), procs["supervisor"].output
        r = subprocess.run(cli("estop", "--rig", RIG, "--secure", str(lab.dir), "--connect",
                               procs["router"].endpoint, "--reason", "test bench clear"),
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stdout + r.stderr
        assert re.search(r"e-stop confirmed after .* session (stopping|stopped): e-stop from "
                         r"operator@\S+: test bench clear", r.stdout), r.stdout
        assert procs["supervisor"].wait(60) == 1
        assert "session stopped: e-stop from operator@" in procs["supervisor"].output
    finally:
        watcher.close()
        stop_all(procs)
    assert states[-1] == "stopped"
