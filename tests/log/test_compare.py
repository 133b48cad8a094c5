"""``rpoemu compare`` on logs of real sessions: identical lockstep runs, a run with another base
gain (its first divergence checked by an independent walk with mcap's own reader), a sweep of
three; the --fail-if language and the exit codes; and the side-by-side pass on made batches."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from rpoemu.cli import main
from rpoemu.errors import InputError
from rpoemu.log.compare import compare, evaluate, fail_if, parse
from rpoemu.log.decode import Columns
from rpoemu.log.scan import Batch, Channel
from rpoemu.log.sidebyside import Pair, provenance_diff
from tests.log.rewrite import decoded
from tests.runtime.conftest import PHYSICS, REPO, completed_session


def _run(out, **kw):
    return completed_session(out, 2.5, **kw)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """a, b: the same lockstep session twice; k: the base controller's K1 raised 20 %."""
    d = tmp_path_factory.mktemp("compare")
    rig = (REPO / "examples" / "rig.toml").read_text()
    stiffer = rig.replace("K1_per_s2 = [100.0, 100.0, 100.0]", "K1_per_s2 = [120.0, 120.0, 120.0]")
    assert stiffer != rig
    (d / "stiffer.toml").write_text(stiffer)
    return {"a": _run(d / "a.mcap"), "b": _run(d / "b.mcap"),
            "k": _run(d / "k.mcap", rig=str(d / "stiffer.toml"))}


def _walk(path) -> dict[tuple[str, int], list[bytes]]:
    """Every control-loop message by (topic, session time: the record's publish_time), read
    with mcap's own reader."""
    from mcap.reader import make_reader

    out: dict[tuple[str, int], list[bytes]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if schema is not None and schema.name.replace("::", ".") in PHYSICS:
                out.setdefault((channel.topic, message.publish_time), []).append(message.data)
    return out


def test_identical_lockstep_runs(logs, capsys):
    r = compare([logs["a"], logs["b"]])
    assert r["comparable"] and r["physics_identical"] and r["physics_expected_identical"]
    ph = r["pairs"][0]["physics"]
    assert ph["identical"] and ph["differing"] == 0 and ph["first_divergence"] is None
    assert ph["compared"] == sum(len(v) for v in _walk(logs["a"]).values())
    st = r["pairs"][0]["state_difference"]
    assert st["samples"]["plate"] > 2000 and st["unmatched"] == 0
    assert all(s["max"] == 0 for body in ("plate", "base") for s in st[body].values())
    assert r["provenance"]["differs"] == {}
    m = r["metrics"]["fidelity.lab.position_m.max"]
    assert m["values"][0] == m["values"][1] > 0 and m["delta"] == 0
    capsys.readouterr()
    assert main(["compare", str(logs["a"]), str(logs["b"]), "--fail-if",
                 "not physics_identical"]) == 0
    assert "IDENTICAL" in capsys.readouterr().out


def test_a_changed_gain_diverges_where_the_logs_really_do(logs, tmp_path, capsys):
    r = compare([logs["a"], logs["k"]])
    assert r["comparable"] and not r["physics_identical"]
    assert not r["physics_expected_identical"]
    assert r["provenance"]["differs"]["rig.base_controller.dynamic.K1_per_s2"] == \
        [[100.0] * 3, [120.0] * 3]
    first = r["pairs"][0]["physics"]["first_divergence"]
    # the independent walk: the earliest (topic, log time) whose bytes differ
    wa, wb = _walk(logs["a"]), _walk(logs["k"])
    bad = sorted((lt, PHYSICS.index(_schema(t)), t) for t, lt in wa.keys() | wb.keys()
                 if sorted(wa.get((t, lt), [])) != sorted(wb.get((t, lt), [])))
    lt, _, topic = bad[0]
    assert (first["stamp_ns"], first["topic"]) == (lt, topic)
    assert all(wa[k] == wb[k] for k in wa if k[1] < lt)              # identical before it
    ma, mb = (next(m for t, _, at, _, m in decoded(p) if (t, at) == (topic, lt))
              for p in (logs["a"], logs["k"]))
    field, i = re.fullmatch(r"(\w+)\[(\d+)\]", first["field"]).groups()
    assert (ma[field][int(i)], mb[field][int(i)]) == (first["a"], first["b"])
    assert first["difference"] == max(abs(x - y) for x, y in zip(ma[field], mb[field],
                                                                 strict=True)) > 0
    assert r["pairs"][0]["physics"]["differing"] == len(bad)
    # the deltas: a stiffer base follows its plan more closely
    m = r["metrics"]["base_tracking.position_m.rms"]
    assert m["delta"] == m["values"][1] - m["values"][0] < 0
    assert m["relative"] == pytest.approx(m["delta"] / m["values"][0])
    st = r["pairs"][0]["state_difference"]
    assert st["label"] == "run-to-run state difference"
    assert st["base"]["position_m"]["max"] > 0 and st["base"]["y_m"]["rms"] > 0
    assert 0 < st["base"]["y_m"]["t_max_s"] <= 2.5
    # the text, the JSON (one object) and the report
    capsys.readouterr()
    assert main(["compare", str(logs["a"]), str(logs["k"]), "--report", str(tmp_path)]) == 0
    assert f"DIVERGE at t = {lt * 1e-9:.6f} s on {topic}" in capsys.readouterr().out
    html = (tmp_path / "compare.html").read_text()
    assert "data:image/png;base64," in html and "K1_per_s2" in html
    assert not re.search(r"(src|href)=['\"]?(https?:|//)", html) and "<script" not in html
    assert main(["compare", str(logs["a"]), str(logs["k"]), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["exit"] == 0 and out["pairs"][0]["physics"]["first_divergence"]["stamp_ns"] == lt


def _schema(topic: str) -> str:
    return {"base/ref": "rpoemu.BaseReference", "platform/ref": "rpoemu.PlatformReference",
            "base/state": "rpoemu.BaseState", "platform/state": "rpoemu.PlatformState",
            "base/cmd": "rpoemu.WheelCommand", "platform/cmd": "rpoemu.LegCommand"}[
        topic.split("/", 2)[2]]


def test_three_logs_give_distributions(logs, capsys):
    r = compare([logs["a"], logs["k"], logs["b"]])
    assert [p["b"] for p in r["pairs"]] == [1, 2]
    assert [p["physics"]["identical"] for p in r["pairs"]] == [False, True]
    assert not r["physics_identical"]
    m = r["metrics"]["base_tracking.position_m.rms"]
    a, k, b = m["values"]
    assert a == b > k
    assert (m["min"], m["median"], m["max"]) == (k, a, a)
    assert (m["min_log"], m["max_log"]) == (1, 0)                    # ties: the first log
    capsys.readouterr()
    assert main(["compare", str(logs["a"]), str(logs["k"]), str(logs["b"]), "--fail-if",
                 "spread.base_tracking.position_m.rms > 0"]) == 1
    assert "physics A vs C: IDENTICAL" in capsys.readouterr().out


@pytest.mark.timeout(300)
def test_sim_against_can_is_a_consistency_check(tmp_path, capsys):
    """The same trajectory on the sim and on the CAN backend (virtual buses, simulated
    drives): comparable, labelled as software- against hardware-in-the-loop, and close; 6 s,
    longer than the side-by-side reading's lag bound, and no count above what was compared."""
    outs = [tmp_path / "sim.mcap", tmp_path / "can.mcap"]
    for out, backend in zip(outs, ("sim", "can"), strict=True):
        assert main(["run", str(REPO / "examples" / "flyaround.csv"), "--session",
                     str(REPO / "examples" / "session_can.toml"), "--duration", "6.0",
                     "--out", str(out), "--no-progress", "--backend", backend]) == 0
    r = compare(outs)
    assert r["comparable"] and r["provenance"]["differs"]["backend"] == ["sim", "can"]
    assert not r["physics_expected_identical"] and not r["physics_identical"]
    st = r["pairs"][0]["state_difference"]
    assert st["label"] == "software- vs hardware-in-the-loop consistency (sim against can)"
    assert st["samples"] == {"plate": 3001, "base": 3001} and st["unmatched"] == 0
    ph = r["pairs"][0]["physics"]
    assert 0 < ph["differing"] <= ph["compared"]
    assert all(c["differing"] <= c["compared"] for c in ph["channels"].values())
    walks = [_walk(p) for p in outs]          # each stamp's messages: the larger side's
    assert ph["compared"] == sum(max(len(walks[0].get(k, [])), len(walks[1].get(k, [])))
                                 for k in walks[0].keys() | walks[1].keys())
    assert 0 < st["base"]["position_m"]["max"] < 1e-5                 # 10 um over the run
    capsys.readouterr()
    assert main(["compare", *map(str, outs), "--fail-if", "state.base.position_m.max > 1e-5",
                 "--fail-if", "state.plate.position_m.max > 1e-6"]) == 0
    assert "software- vs hardware-in-the-loop" in capsys.readouterr().out


def test_fail_if_exit_codes(logs, capsys):
    a, k = str(logs["a"]), str(logs["k"])
    assert main(["compare", a, k, "--fail-if", "not physics_identical"]) == 1
    assert main(["compare", a, k, "--fail-if", "delta.base_tracking.position_m.rms > 0",
                 "--fail-if", "b.timing.deadline_misses > 0"]) == 0
    assert main(["compare", a, k, "--fail-if", "physics.first_divergence_s < 0.01 and "
                 "state.base.position_m.max > 1e-9"]) == 1
    capsys.readouterr()
    assert main(["compare", a, k, "--json", "--fail-if", "delta.no.such.metric > 1"]) == 2
    out = capsys.readouterr()
    assert json.loads(out.out)["fail_if"][0]["problem"] == "no such name: delta.no.such.metric"
    assert "delta.no.such.metric" in out.err
    assert main(["compare", a, k, "--fail-if", "a.x >"]) == 2            # before any reading
    assert main(["compare", a]) == 2
    assert main(["compare", a, str(logs["a"].parent / "missing.mcap")]) == 2
    with pytest.raises(InputError, match="two or more"):
        compare([a])


@pytest.mark.parametrize("text, value", [
    ("x > 1", 1.0), ("x > 2", 0.0), ("1 < x < 3", 1.0), ("not x", 0.0), ("not zero", 1.0),
    ("x == 2 and (y.z[1] <= -1e-3 or false)", 1.0), ("x != 2 or y.z[1] > inf", 0.0),
    ("t.rpoemu/tamu-asoc/base/state.count >= 3000", 1.0), ("true", 1.0)])
def test_the_expression_language(text, value):
    ns = {"x": 2.0, "zero": 0.0, "y.z[1]": -0.5, "t.rpoemu/tamu-asoc/base/state.count": 3001}
    tree, used = parse(text)
    assert evaluate(tree, ns) == value
    assert set(used) <= set(ns)


@pytest.mark.parametrize("text", ["", "x >", "(x", "x y", "x + 1", "__import__('os')",
                                  "x < and y", "not", "x = 1", "a.b()"])
def test_what_the_language_refuses(text):
    with pytest.raises(InputError):
        parse(text)


def test_logs_that_are_not_comparable():
    class P:
        def __init__(self, sha: str, R: float) -> None:
            self.metadata = {"trajectory_sha256": sha, "backend": "sim"}
            self.rig = {"base": {"geometry": {"R_m": R}}}
            self.session, self.options, self.problems, self.rig_name = None, {}, [], "r"

    same = provenance_diff([P("aa", 0.35), P("aa", 0.35)])
    assert same["comparable"] and same["differs"] == {}
    other = provenance_diff([P("aa", 0.35), P("bb", 0.36)])
    assert not other["comparable"]
    assert other["differs"]["rig.base.geometry.R_m"] == [0.35, 0.36]
    assert any("trajectories differ" in w for w in other["warnings"])
    assert any("rig geometry" in w for w in other["warnings"])
    result = {"comparable": False, "physics_identical": False, "unexpected_divergence": False,
              "pairs": [],
              "metrics": {"m": {"values": [1.0, 2.0], "delta": 1.0, "relative": 1.0}}}
    rows = fail_if(result, ["a.m > 5", "delta.m > 5"], [parse("a.m > 5"), parse("delta.m > 5")])
    assert rows[0]["holds"] is False                   # one log's number: comparability aside
    assert rows[1]["holds"] is True and "not comparable" in rows[1]["problem"]


def _batch(topic: str, schema: str, times: list[int], payloads: list[bytes]) -> tuple:
    return Batch(Channel(1, topic, schema, b""), np.array(times, np.int64),
                 np.array(range(len(times)), np.int64), payloads), Columns(len(times), {})


def test_the_pair_streams_and_finds_what_only_one_log_has():
    """Bytes out of order within a batch, messages at a stamp one log lacks, a log that goes on
    longer: the first divergence is the earliest, and nothing waits past both horizons."""
    p = Pair()
    cmd = "rpoemu/r/base/cmd"
    msg = [json.dumps({"values": [i, 0.5], "stamp_ns": i, "seq": i}).encode() for i in range(8)]
    p.add(0, *_batch(cmd, "rpoemu.WheelCommand", [1, 0, 2, 3], [msg[1], msg[0], msg[2], msg[3]]))
    p.add(1, *_batch(cmd, "rpoemu.WheelCommand", [0, 1, 3], [msg[0], msg[1], msg[3]]))
    p.settle((3, 3))
    assert sum(len(t) for c in p.raw["base/cmd"].chunks for t, _ in c) == 2    # the 3s wait
    p.add(0, *_batch(cmd, "rpoemu.WheelCommand", [4], [msg[4]]))
    p.add(1, *_batch(cmd, "rpoemu.WheelCommand", [4, 5, 6], [msg[4], msg[5], msg[6]]))
    p.settle((math.inf, math.inf))
    r = p.report()["physics"]
    assert r["first_divergence"]["stamp_ns"] == 2
    assert r["first_divergence"]["kind"] == "only in A"
    assert r["channels"][cmd]["differing"] == 3 and r["compared"] == 7
    assert not r["identical"]
