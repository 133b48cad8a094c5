"""Bad input on the command line exits 2 naming its option (or file:line), before anything is
opened or moves. Which values each typed option must refuse is written here, by option, from
its documented range (``OPTION_KINDS``), not taken from the parser's types; an option with no
row, or with a bare ``float``/``int`` type, fails, so a new option cannot skip validation."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys

import pytest

from rpoemu.cli import COMMANDS, build_parser, main
from tests.cli_option_kinds import BY_COMMAND, OPTION_KINDS, WRITING, kind
from tests.conftest import REPO

TRAJ = str(REPO / "examples" / "flyaround.csv")
SESSION_CAN = str(REPO / "examples" / "session_can.toml")
POSITIONALS = {("rig", "check"): [str(REPO / "examples" / "rig.toml")], ("check",): [TRAJ],
               ("run",): [TRAJ], ("node",): ["backend", TRAJ], ("gen",): ["vbar", "--out", "x.oem"],
               ("router",): [], ("schema",): [], ("can-budget",): [],
               ("validate", "base"): [], ("validate", "stewart"): [],
               ("analyze",): ["x.mcap"], ("log", "info"): ["x.mcap"],
               ("log", "recover"): ["x.mcap", "-o", "y.mcap"],
               ("export",): ["x.mcap", "-o", "d"], ("compare",): ["x.mcap", "y.mcap"],
               ("pki", "init"): ["d", "--rig", "lab"], ("pki", "issue"): ["d", "backend"],
               ("pki", "revoke"): ["d", "backend"],
               ("acl",): ["--rig", "lab"], ("estop",): ["--rig", "lab"],
               ("view",): [TRAJ], ("log", "foxglove"): ["x.mcap", "-o", "y.mcap"],
               ("log", "scene"): ["x.mcap", "-o", "y.png"], ("replay",): ["x.mcap"],
               ("sweep",): ["x.toml", "--out", "d"]}
"""What each command needs besides the option under test (nothing here opens anything)."""


def _commands(parser: argparse.ArgumentParser, path=()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
    for action in subs:
        for name, sub in action.choices.items():
            yield from _commands(sub, (*path, name))


def _typed_options():
    for path, parser in _commands(build_parser()):
        for action in parser._actions:
            if action.option_strings and action.type is not None:
                yield path, action


def test_every_command_has_positionals_in_the_table():
    assert {path for path, _ in _commands(build_parser())} == set(POSITIONALS)
    assert set(COMMANDS) == {path[0] for path in POSITIONALS}
    for name in COMMANDS:                           # what main builds one of, by name
        built = {p for p, _ in _commands(build_parser(name))}
        assert {p for p in POSITIONALS if p[0] == name} <= built, name
        assert len(built) <= 5, (name, built)               # not all 25


def test_no_option_takes_a_bare_number_type():
    """A bare float/int would take nan, inf, 0 or -5 where a positive number is meant."""
    plain = [(path, a.option_strings[0]) for path, a in _typed_options()
             if a.type in (int, float)]
    assert not plain, f"options with an unchecked type: {plain}"


def test_every_typed_option_has_a_row_and_every_row_an_option():
    typed = {(path, a.option_strings[0]) for path, a in _typed_options()}
    missing = sorted(k for k in typed if kind(*k) is None)
    assert not missing, f"typed options without a row in OPTION_KINDS: {missing}"
    assert {o for _, o in typed} >= set(OPTION_KINDS), set(OPTION_KINDS) - {o for _, o in typed}
    assert typed >= set(BY_COMMAND)
    assert len(typed) >= 60


BAD_VALUES = [(path, action.option_strings[0], value) for path, action in _typed_options()
              if kind(path, action.option_strings[0]) is not None
              for value in kind(path, action.option_strings[0]).bad()]
GOOD_VALUES = [(path, action, value) for path, action in _typed_options()
               if kind(path, action.option_strings[0]) is not None
               for value in kind(path, action.option_strings[0]).good()]


@pytest.mark.parametrize(("path", "option", "value"), BAD_VALUES,
                         ids=[f"{' '.join(p)} {o} {v}" for p, o, v in BAD_VALUES])
def test_the_parser_refuses_a_bad_value_naming_its_option(path, option, value, capsys):
    with pytest.raises(SystemExit) as exited:
        main([*path, *POSITIONALS[path], option, value])
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}" in err and "Traceback" not in err, err


def test_the_types_take_the_values_at_their_documented_bounds():
    """The other side of the table: a bound stricter than documented is caught too."""
    refused = []
    for path, action, value in GOOD_VALUES:
        try:
            action.type(value)
        except argparse.ArgumentTypeError as err:
            refused.append((path, action.option_strings[0], value, str(err)))
    assert not refused
    assert len(GOOD_VALUES) >= 60


def _gen(profile, *extra):
    return ["gen", profile, "--out", "{tmp}/g.oem", *extra]


def _run(*extra):
    return ["run", TRAJ, "--out", "{tmp}/r.mcap", "--no-progress", *extra]


CROSS = [
    # numbers that do not fit the session or the plan
    (_run("--plant-rate", "500"), "--plant-rate: 500 Hz is not an integer multiple of the "
                                  "control rate 1000 Hz"),
    (_run("--plant-rate", "1500"), "--plant-rate: 1500 Hz is not an integer multiple"),
    (_run("--duration", "5000"), "--duration: 5000 s is longer than the plan"),
    # options of a backend not chosen
    (_run("--can-fault", "emcy:wheel1"), "--can-fault: applies to --backend can only"),
    (_run("--can-interface", "virtual"), "--can-interface: applies to --backend can only"),
    (_run("--arm"), "--arm: applies to --backend can only"),
    (_run("--metrology", "plant"), "--metrology: applies to --backend can only"),
    # CAN options that do not fit the rig, the plan or the interface
    (_run("--backend", "can", "--session", SESSION_CAN, "--can-fault", "emcy:wheel9"),
     "--can-fault: emcy:wheel9: the rig has no drive 'wheel9'"),
    (_run("--backend", "can", "--session", SESSION_CAN, "--can-fault", "buserror:wheel1"),
     "--can-fault: buserror:wheel1: the rig has no bus 'wheel1'"),
    (_run("--backend", "can", "--session", SESSION_CAN, "--duration", "1",
          "--can-fault", "emcy:wheel1@500"), "--can-fault: emcy:wheel1@500: the session ends"),
    (_run("--backend", "can", "--session", SESSION_CAN, "--arm"),
     "--arm: virtual CAN buses need no arming"),
    (_run("--backend", "can", "--session", SESSION_CAN, "--can-interface", "pcan"),
     "--realtime: lockstep on real CAN interfaces"),
    (_run("--backend", "can", "--session", SESSION_CAN, "--can-interface", "pcan", "--realtime",
          "--can-fault", "emcy:wheel1"), "--can-fault: fault drills run on the virtual bus"),
    (_run("--backend", "can", "--session", SESSION_CAN, "--can-interface", "pcan", "--realtime",
          "--plant-rate", "1000"), "--plant-rate: there is no simulated plant"),
    (_run("--backend", "can", "--session", SESSION_CAN, "--can-interface", "pcan", "--realtime",
          "--metrology", "plant"), "--metrology: 'plant' needs the simulated plant"),
    # node processes
    (["node", "supervisor", TRAJ, "--backend", "can", "--session", SESSION_CAN,
      "--can-fault", "emcy:wheel1"], "--can-fault: applies to the process of the backend node"),
    (["node", "backend", TRAJ, "--zenoh-config", str(REPO / "deploy/zenoh/client.json5"),
      "--connect", "tcp/127.0.0.1:7447"], "--connect: --zenoh-config gives the endpoints"),
    (["router", "--zenoh-config", str(REPO / "deploy/zenoh/router.json5"),
      "--listen", "tcp/127.0.0.1:7447"], "--listen: --zenoh-config gives the endpoints"),
    # the generator: other profiles' options, endless files
    (_gen("flyaround", "--start-m", "5"), "--start-m: does not apply to the flyaround profile"),
    (_gen("vbar", "--radius-m", "5"), "--radius-m: does not apply to the vbar profile"),
    (_gen("vbar", "--step-s", "1e-6"), "--step-s: 1e-06 s over"),
    (_gen("drift", "--step-s", "1e-5", "--duration-s", "600"), "--step-s: 1e-05 s over 600 s"),
    (_gen("vbar", "--schedule", "10:0"), "--schedule: 10:0: ranges must be >= 0 and speeds > 0"),
    (_gen("vbar", "--holds", "3:-5"), "--holds: 3:-5: ranges must be >= 0 and hold times >= 0"),
    (_gen("vbar", "--end-m", "0", "--holds", "3:10,0:5"),
     "--holds: 0: a contact approach (--end-m 0) does not stop at the port"),
    (_gen("drift", "--state", "0,0,0,0,nan,0"), "--state: expected six finite numbers"),
]


@pytest.mark.parametrize(("argv", "said"), CROSS, ids=[" ".join(a[:4]) + " " + a[-1]
                                                        for a, _ in CROSS])
def test_an_option_that_does_not_fit_is_bad_input_and_nothing_opens(argv, said, tmp_path,
                                                                      capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"rpoemu: error: {said}" in err or ("--out" in argv and said in err), err
    assert list(tmp_path.iterdir()) == []              # no log, no raw frames, no file


OUTPUT_DESTS = {"out", "report", "plots", "json_out", "attitude_out"}


def _arguments(parser):
    for action in parser._actions:
        if not isinstance(action, argparse._SubParsersAction) and action.dest != "help":
            yield (action.option_strings[0] if action.option_strings else action.dest), action


def test_every_writing_argument_checks_its_path_where_it_is_parsed():
    from rpoemu.cli_args import OutputPath

    found = {}
    for path, parser in _commands(build_parser()):
        for name, action in _arguments(parser):
            if isinstance(action.type, OutputPath):
                found.setdefault(path, {})[name] = "dir" if action.type.directory else "file"
            else:
                assert action.dest not in OUTPUT_DESTS, (path, name)   # an unchecked output
    assert found == WRITING


CASES_OUT = [(path, name, kind) for path, args in WRITING.items() for name, kind in args.items()]


def _argv(path, name, value):
    """The command with ``value`` for the argument under test (a positional in its place)."""
    rest = list(POSITIONALS[path])
    if not name.startswith("-"):
        return [*path, value, *rest[1:]]
    return [*path, *rest, name, value]


@pytest.mark.parametrize(("path", "name", "kind"), CASES_OUT,
                         ids=[f"{' '.join(p)} {n}" for p, n, _ in CASES_OUT])
def test_an_output_that_cannot_be_written_is_a_usage_error_before_any_work(path, name, kind,
                                                                           tmp_path, capsys):
    """A path under a regular file (nobody, root included, can make a directory there), and
    a path of the other kind (a directory where a file is written, a file where a
    directory is): exit 2 naming the argument, nothing made, nothing printed."""
    plain = tmp_path / "file.txt"
    plain.write_text("x")
    bad = [(str(plain / "out.x"), f"cannot make {plain}: {plain} is a file, not a directory"),
           (str(plain / "a" / "b"), f"cannot make {plain / 'a'}: {plain} is a file, not a "
                                    "directory")]
    bad.append((str(tmp_path), f"{tmp_path} is a directory; give a file name") if kind == "file"
               else (str(plain), f"{plain} is a file, not a directory"))
    for value, said in bad:
        with pytest.raises(SystemExit) as exited:
            main(_argv(path, name, value))
        assert exited.value.code == 2
        out, err = capsys.readouterr()
        assert re.search(rf"argument {name}(/--\w+)?: {re.escape(said)}", err), err
        assert out == "" and "Traceback" not in err
        assert sorted(tmp_path.iterdir()) == [plain]            # no probe, no directory


def test_a_missing_directory_that_can_be_made_passes_and_nothing_is_left(tmp_path):
    from rpoemu.cli_args import output_problem

    assert output_problem(tmp_path / "a" / "b" / "log.mcap") is None
    assert output_problem(tmp_path / "new", directory=True) is None
    assert list(tmp_path.iterdir()) == []
    assert output_problem("/proc/nonexistent/r.mcap") == \
        "cannot make /proc/nonexistent: No such file or directory"   # root may not, either


def test_a_script_s_request_is_checked_before_its_plan(tmp_path):
    """``build_setup`` (a RunRequest, no parser) refuses the output before loading anything:
    with a trajectory that does not exist, the --out error is the one said."""
    from rpoemu.errors import InputError
    from rpoemu.runtime.request import RunRequest
    from rpoemu.runtime.run import build_setup

    plain = tmp_path / "file.txt"
    plain.write_text("x")
    request = RunRequest(trajectory=str(tmp_path / "missing.csv"), out=str(plain / "r.mcap"))
    with pytest.raises(InputError) as info:
        build_setup(request)
    assert str(info.value) == f"--out: cannot make {plain}: {plain} is a file, not a directory"


def test_a_duplicated_node_id_names_the_line_of_the_duplicate(tmp_path, capsys):
    text = (REPO / "examples" / "rig.toml").read_text()
    first = text.index('node_id = 4\nkind = "smartmotor"')
    text = text[:first] + text[first:].replace("node_id = 4", "node_id = 2", 1)
    rig = tmp_path / "dup.toml"
    rig.write_text(text)
    line = text[:first].count("\n") + 1                 # the fourth wheel's node_id
    assert main(["rig", "check", str(rig)]) == 2
    err = capsys.readouterr().err
    assert f"{rig}:{line}: `can.drive[3].node_id` node id 2 used twice on base" in err, err


@pytest.mark.parametrize("argv", [
    ["run", TRAJ, "--json", "--duration", "0"],                       # argparse's own error
    ["run", TRAJ, "--json", "--plant-rate", "500"],                   # a check of ours
    ["check", TRAJ, "--json", "--rig", "/nonexistent/rig.toml"],       # a file
    ["validate", "base", "--json", "--duration", "0.5"],
], ids=["parser", "plant-rate", "file", "validate"])
def test_json_is_one_object_on_stdout_even_for_an_error(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exited:
        code = exited.code
    out = capsys.readouterr().out
    assert code == 2
    assert json.loads(out) == {"error": json.loads(out)["error"], "exit": 2}
    assert json.loads(out)["error"]


def test_an_infeasible_run_with_json_prints_one_object(tmp_path, capsys):
    """A lab scale that puts the plate below the floor (as in the preflight tests)."""
    text = (REPO / "examples" / "session.toml").read_text().replace("distance_scale = 0.2",
                                                                   "distance_scale = 0.5")
    session = tmp_path / "big.toml"
    session.write_text(text)
    code = main(["run", str(REPO / "examples" / "vbar_final_approach.oem"), "--session",
                 str(session), "--json", "--out", str(tmp_path / "f.mcap")])
    out = capsys.readouterr().out
    assert code == 1
    got = json.loads(out)
    assert got["state"] == "infeasible" and got["exit"] == 1 and not got["preflight"]["feasible"]
    assert got["preflight"]["first_violation"]["constraint"] == "floor_m"
    assert not (tmp_path / "f.mcap").exists()


def test_a_node_with_an_infeasible_plan_says_so_and_opens_no_bus(tmp_path, capsys):
    text = (REPO / "examples" / "session.toml").read_text().replace("distance_scale = 0.2",
                                                                   "distance_scale = 0.5")
    session = tmp_path / "big.toml"
    session.write_text(text)
    code = main(["node", "backend", str(REPO / "examples" / "vbar_final_approach.oem"),
                 "--session", str(session), "--connect", "tcp/127.0.0.1:1",
                 "--out", str(tmp_path / "n.mcap")])
    out = capsys.readouterr().out
    assert code == 1      # the router's endpoint is never tried: no "cannot open" error
    assert "preflight: INFEASIBLE, first violation at t = 0.000 s: floor_m by" in out
    assert "nothing moved" in out and list(tmp_path.iterdir()) == [session]


def test_a_reader_that_goes_away_ends_the_output_quietly():
    """``rpoemu check ... | head``: the pipe closes before the output is written."""
    p = subprocess.Popen([sys.executable, "-m", "rpoemu.cli", "check", TRAJ],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()                                   # the reader is gone at once
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141
    assert err == "", err
