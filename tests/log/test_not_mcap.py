"""A file that is no MCAP log (a trajectory, a TOML, random bytes, 0 bytes) is bad input for
every log command: exit 2, ``FILE: not an MCAP file``, one JSON object with ``--json``, and
nothing written where the command would write."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rpoemu.cli import main
from tests.conftest import REPO


def _files(d) -> dict[str, object]:
    rnd = d / "random.mcap"
    rnd.write_bytes(np.random.default_rng(28).bytes(4096))
    empty = d / "empty.mcap"
    empty.write_bytes(b"")
    half = d / "half_magic.mcap"
    half.write_bytes(b"\x89MCA")                      # not even the magic (8 bytes)
    return {"trajectory": REPO / "examples" / "vbar_final_approach.oem",
            "toml": REPO / "examples" / "rig.toml", "random": rnd, "empty": empty,
            "half_magic": half}


COMMANDS = {
    "analyze": lambda f, good, out: ["analyze", f],
    "analyze-report": lambda f, good, out: ["analyze", f, "--report", out],
    "log-info": lambda f, good, out: ["log", "info", f],
    "log-recover": lambda f, good, out: ["log", "recover", f, "-o", out],
    "log-foxglove": lambda f, good, out: ["log", "foxglove", f, "-o", out],
    "log-scene": lambda f, good, out: ["log", "scene", f, "-o", out],
    "export": lambda f, good, out: ["export", f, "-o", out],
    "compare-second": lambda f, good, out: ["compare", good, f],
    "compare-first": lambda f, good, out: ["compare", f, good],
    "replay": lambda f, good, out: ["replay", f],
}
JSON = ("analyze", "log-info", "compare-second", "replay")      # the commands with --json


@pytest.mark.parametrize("kind", ["trajectory", "toml", "random", "empty", "half_magic"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_file_that_is_no_mcap_log_is_refused_by_every_log_command(
        session_log, tmp_path, capsys, kind, command):
    bad = _files(tmp_path)[kind]
    out = tmp_path / "out"
    args = [str(a) for a in COMMANDS[command](bad, session_log, out)]
    assert main(args) == 2
    captured = capsys.readouterr()
    assert f"{bad}: not an MCAP file" in captured.err, captured.err
    assert not out.exists()                            # refused before writing anything
    if command in JSON:
        assert main([*args, "--json"]) == 2
        printed = json.loads(capsys.readouterr().out)  # exactly one object
        assert printed["exit"] == 2 and f"{bad}: not an MCAP file" in printed["error"]


def test_a_log_cut_inside_its_first_record_is_still_a_log(session_log, tmp_path, capsys):
    """The magic and then a few bytes: a recorder that died at once wrote an MCAP file (cut
    short), not some other file."""
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(session_log.read_bytes()[:12])
    assert main(["log", "info", str(cut), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert not info["complete"] and info["messages"] == 0 and "ends early" in info["truncated"]
