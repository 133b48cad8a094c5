"""``rpoemu analyze`` against values computed independently: the errors from the log read by
the ``mcap`` package and ``json``, a reference offset by a known amount (and what that is in
the orbital frame, from the session's mapping by hand), a known gap, a truncated log, a log
of another version's schema (the docking verdict: tests/log/test_docking.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rpoemu.cli import main
from rpoemu.errors import ConfigError
from rpoemu.log.metrics import analyze
from rpoemu.session_config import parse_session
from tests.conftest import REPO
from tests.log.rewrite import decoded, messages, rewrite


def _pairs(path, state: str, ref: str, width: int):
    """(stamps, state poses, reference poses) at equal stamps, read without rpoemu."""
    states, refs = {}, {}
    for _, name, _, _, m in decoded(path):
        if name == state:
            states[m["stamp_ns"]] = m["pose_m_rad"]
        elif name == ref:
            for i, p in enumerate(m["pose_m_rad"]):
                refs[m["stamp_ns"] + i * m["period_ns"]] = p
    stamps = sorted(set(states) & set(refs))
    return (np.array(stamps), np.array([states[s] for s in stamps]),
            np.array([refs[s] for s in stamps]))


def test_the_errors_are_the_log_s_own_computed_independently(session_log):
    r = analyze(session_log)
    assert r["complete"] and r["end"]["state"] == "done" and r["malformed"] == 0
    t, s, ref = _pairs(session_log, "rpoemu.PlatformState", "rpoemu.PlatformReference", 6)
    e = s - ref
    assert r["fidelity"]["lab"]["samples"] == len(t) == 3001
    for i, axis in enumerate(("x_m", "y_m", "z_m")):
        got = r["fidelity"]["lab"][axis]
        a = np.abs(e[:, i])
        assert got["rms"] == pytest.approx(np.sqrt(np.mean(a * a)), rel=1e-6, abs=1e-15)
        assert got["max"] == pytest.approx(a.max(), rel=1e-6, abs=1e-15)
        assert got["t_max_s"] == t[np.argmax(a)] * 1e-9
        assert got["p99"] == pytest.approx(np.percentile(a, 99), rel=1e-5, abs=1e-15)
    norm = np.linalg.norm(e[:, :3], axis=1)
    assert r["fidelity"]["lab"]["position_m"]["max"] == pytest.approx(norm.max(), rel=1e-6)
    bt, bs, bref = _pairs(session_log, "rpoemu.BaseState", "rpoemu.BaseReference", 3)
    assert r["base_tracking"]["position_m"]["rms"] == pytest.approx(
        np.sqrt(np.mean(np.sum((bs - bref)[:, :2] ** 2, 1))), rel=1e-6)


@pytest.mark.parametrize("rad", [1e-17, -1.19e-16, 3e-16, 1e-10, -2.5, 3.0, math.pi - 1e-12,
                                 -math.pi + 1e-12, 3.5, -7.0, 20.0, 1e6])
def test_an_angle_difference_wraps_as_ieee_remainder(rad):
    """As ``math.remainder(x, 2 pi)``, to the last bit: a difference far below pi's spacing
    (4e-16) stays itself (adding pi and taking it off rounded it to 0), and one of many turns
    keeps its bits."""
    from rpoemu.log.accumulate import wrapped

    assert float(wrapped(np.array([rad]))[0]) == math.remainder(rad, math.tau)


def test_angle_differences_of_every_size_wrap_as_ieee_remainder():
    from rpoemu.log.accumulate import wrapped

    rng = np.random.default_rng(18)
    x = np.concatenate([rng.uniform(-50, 50, 20_000), rng.normal(0, 1e-15, 2000),
                        rng.uniform(-1e5, 1e5, 2000)])
    assert wrapped(x).tolist() == [math.remainder(v, math.tau) for v in x.tolist()]


OFFSET_X_M, OFFSET_YAW_RAD = 1e-3, 0.01


def _offset(schema, m):
    """The plate's plan moved by a known amount: x +1 mm, yaw +0.01 rad."""
    if schema == "rpoemu.PlatformReference":
        m["pose_m_rad"] = [[p[0] + OFFSET_X_M, *p[1:5], p[5] + OFFSET_YAW_RAD]
                           for p in m["pose_m_rad"]]
    return m


def test_a_reference_offset_by_a_known_amount_reads_as_that_error_in_both_frames(
        session_log, tmp_path):
    shifted = tmp_path / "offset.mcap"
    rewrite(session_log, shifted, _offset)
    r = analyze(shifted)
    lab = r["fidelity"]["lab"]
    # the emulation tracks its plan to ~1e-8 m, so the error is the offset itself
    assert lab["x_m"]["rms"] == pytest.approx(OFFSET_X_M, rel=1e-4)
    assert lab["yaw_rad"]["max"] == pytest.approx(OFFSET_YAW_RAD, rel=1e-4)
    # by hand, from examples/session.toml: axes ["+T", "+R", "-N"] (lab x is +T),
    # distance_scale 0.2: a lab x error of 1 mm is 5 mm along T in orbit
    text = (REPO / "examples" / "session.toml").read_text()
    assert 'axes = ["+T", "+R", "-N"]' in text and "distance_scale = 0.2" in text
    orbit = r["fidelity"]["orbit"]
    assert orbit["T_m"]["rms"] == pytest.approx(OFFSET_X_M / 0.2, rel=1e-4)
    assert orbit["R_m"]["max"] < 1e-6 and orbit["N_m"]["max"] < 1e-6
    # a yaw error (about the plate's z) is, in the chaser's body axes, a rotation about
    # A^T e_z: lab z is -N, so body -z (the same axes mapping, applied to the body)
    assert orbit["rot_z_rad"]["rms"] == pytest.approx(OFFSET_YAW_RAD, rel=1e-3)
    assert orbit["attitude_rad"]["max"] == pytest.approx(OFFSET_YAW_RAD, rel=1e-3)


def test_a_known_gap_is_counted_and_the_rest_is_analysed(session_log, tmp_path):
    gap = set(range(1000_000_000, 1100_000_000, 1_000_000))          # 100 states

    def drop(schema, m):
        return None if schema == "rpoemu.BaseState" and m["stamp_ns"] in gap else m

    edited = tmp_path / "gap.mcap"
    rewrite(session_log, edited, drop)
    r = analyze(edited)
    ch = r["timing"]["channels"]["rpoemu/tamu-asoc/base/state"]
    assert ch["count"] == 3001 - 100 and ch["seq_gaps"] == 1 and ch["seq_lost"] == 100
    assert r["base_tracking"]["samples"] == 3001 - 100
    assert r["timing"]["channels"]["rpoemu/tamu-asoc/platform/state"]["seq_gaps"] == 0


def test_a_truncated_log_is_analysed_as_far_as_it_goes(session_log, tmp_path):
    cut = tmp_path / "cut.mcap"
    raw = session_log.read_bytes()
    cut.write_bytes(raw[: int(len(raw) * 0.6)])
    r = analyze(cut)
    assert not r["complete"] and "ends early" in r["truncated"]
    assert 0 < r["fidelity"]["lab"]["samples"] < 3001
    assert main(["analyze", str(cut), "--json"]) == 1      # read and flagged: not whole
    assert main(["analyze", str(cut), "--json", "--allow-incomplete"]) == 0


OLD_BASE_STATE = {"title": "rpoemu.BaseState", "type": "object",
                  "properties": {"stamp_ns": {"type": "integer"}, "seq": {"type": "integer"},
                                 "pose_m_rad": {"type": "array"},
                                 "velocity_m_s_rad_s": {"type": "array"},
                                 "motor_currents_A": {"type": "array"}}}


def test_a_log_of_another_version_reads_through_its_own_schema(session_log, tmp_path):
    """An older BaseState without motor voltages (and so with another stored schema): read
    field by field, the missing one reported, what needs it not a number but not a crash."""
    def old(schema, m):
        if schema == "rpoemu.BaseState":
            m = {k: m[k] for k in OLD_BASE_STATE["properties"]}
        return m

    def old_schema(name, data):
        return json.dumps(OLD_BASE_STATE).encode() if name == "rpoemu.BaseState" else data

    edited = tmp_path / "old.mcap"
    rewrite(session_log, edited, old, old_schema)
    r = analyze(edited)
    assert r["fields_missing"] == {"rpoemu.BaseState": ["motor_voltages_V"]}
    assert r["base_tracking"]["samples"] == 3001            # the rest is read as today
    assert r["effort"]["wheels"]["electrical_energy_J"] is None
    assert "effort.wheels.electrical_energy_J" in r["non_finite_metrics"]
    json.loads(json.dumps(r, allow_nan=False))              # valid JSON: no NaN


def test_a_log_naming_a_controller_not_installed_here_is_still_analysed(session_log,
                                                                       tmp_path):
    """A run of a lab's plugin controller, analysed on a machine without the plugin: the
    session text still reads (its lab mapping gives the orbital frame), nothing is lost."""
    def plugin_law(meta):
        text = meta["session_toml"]
        assert "[control]" not in text              # the default controllers, unnamed
        return {**meta, "session_toml": text + '\n[control]\nbase = "lab_only_law"\n'}

    edited = tmp_path / "plugin.mcap"
    rewrite(session_log, edited, meta_edit=plugin_law)
    r, ref = analyze(edited), analyze(session_log)
    assert r["provenance"]["problems"] == [] and "orbit" in r["fidelity"]
    assert r["fidelity"]["orbit"]["position_m"] == ref["fidelity"]["orbit"]["position_m"]
    with pytest.raises(ConfigError, match="lab_only_law.*no such controller"):   # a run: yes
        parse_session(edited_session(edited), "s.toml")


def edited_session(path) -> str:
    from rpoemu.runtime.mcap_log import metadata_of

    return metadata_of(path)["session_toml"]


def test_the_same_log_as_json_analyses_as_its_cdr(session_log, tmp_path):
    """The states and commands rewritten as the JSON of 0.3 (floats by repr, exact): the
    JSON path and the CDR path read the same numbers, so every metric is equal."""
    as_json = tmp_path / "json.mcap"
    rewrite(session_log, as_json, schema_of=lambda name, data: data)
    assert {e for _, _, _, e, *_ in _records_of(as_json)} == {"json"}
    a, b = analyze(session_log), analyze(as_json)
    assert a["malformed"] == b["malformed"] == 0
    fa, fb = _leaves(a), _leaves(b)
    numbers = [k for k in fa if k.split(".")[0] in ("fidelity", "base_tracking", "effort")
               and isinstance(fa[k], float)]
    assert len(numbers) > 100 and fa.keys() == fb.keys()
    for k in numbers:    # the same numbers, summed in other batches (chunks differ in size)
        assert fb[k] == pytest.approx(fa[k], rel=1e-12, abs=1e-300), k


def test_states_before_their_reference_are_counted_once(session_log, tmp_path):
    """Every reference window moved to the file's end: each state waits for its window and
    is tracked when it comes, but its effort and count were taken once, when it came (they
    were taken again: the wheel current integral was 1 % high whenever chunks put a state
    before its window)."""
    late = tmp_path / "late.mcap"
    rewrite(session_log, late, last=lambda name: name.endswith("Reference"))
    a, b = analyze(session_log), analyze(late)
    assert b["states"] == a["states"] == 2 * 3001
    assert b["states_without_reference"] == 0
    assert b["fidelity"]["lab"]["samples"] == a["fidelity"]["lab"]["samples"] > 2900
    assert b["effort"]["wheels"]["current_integral_As"] == pytest.approx(
        a["effort"]["wheels"]["current_integral_As"], rel=1e-12)
    assert b["fidelity"]["lab"]["x_m"]["rms"] == pytest.approx(
        a["fidelity"]["lab"]["x_m"]["rms"], rel=1e-9)


def _leaves(tree, prefix: str = "") -> dict:
    if isinstance(tree, dict):
        return {k: v for key, sub in tree.items()
                for k, v in _leaves(sub, f"{prefix}{key}.").items()}
    if isinstance(tree, list):
        return {k: v for i, sub in enumerate(tree)
                for k, v in _leaves(sub, f"{prefix}{i}.").items()}
    return {prefix[:-1]: tree}


def _records_of(path):
    from tests.log.rewrite import _records

    return _records(path)


def test_malformed_messages_are_counted_whatever_their_channel(session_log, tmp_path):
    """A command with a NaN (recorded on its channel, refused by its reader) and bytes with no
    readable stamp (the recorder's raw ``#malformed`` channel): both are malformed, in the
    analysis and in the summary ``rpoemu run`` prints."""
    from rpoemu.runtime.analysis import summarize

    seen = []

    def one_nan(schema, m):
        if schema == "rpoemu.WheelCommand" and not seen:
            seen.append(m["stamp_ns"])
            return {**m, "values": [math.nan, *m["values"][1:]]}
        return m

    edited = tmp_path / "bad.mcap"
    cmd = next(t for t, name, *_ in messages(session_log) if name == "rpoemu.WheelCommand")
    rewrite(session_log, edited, one_nan, raw=((cmd + "#malformed", 5, b"\x00garbage"),))
    assert seen and analyze(session_log)["malformed"] == summarize(session_log)["malformed"] == 0
    assert analyze(edited)["malformed"] == summarize(edited)["malformed"] == 2


def test_a_log_without_states_says_so_and_exits_1(session_log, tmp_path, capsys):
    edited = tmp_path / "empty.mcap"
    rewrite(session_log, edited, lambda s, m: None if s.endswith("State") else m)
    assert main(["analyze", str(edited)]) == 1
    assert "the log holds no states" in capsys.readouterr().out


def test_analyze_with_requirements_exits_1_naming_each_missed(session_log, tmp_path, capsys):
    req = tmp_path / "req.toml"
    req.write_text('[[require]]\nmetric = "fidelity.lab.position_m.max"\nmax = 1e-12\n\n'
                   '[[require]]\nmetric = "timing.deadline_misses"\nmax = 0\n')
    assert main(["analyze", str(session_log), "--require", str(req), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    rows = {r["metric"]: r for r in out["requirements"]["rows"]}
    assert not rows["fidelity.lab.position_m.max"]["met"]
    assert "above the maximum 1e-12" in rows["fidelity.lab.position_m.max"]["problem"]
    assert rows["timing.deadline_misses"]["met"] and out["exit"] == 1


def test_a_bad_requirements_file_is_bad_input_with_its_line(session_log, tmp_path, capsys):
    req = tmp_path / "bad.toml"
    req.write_text('[[require]]\nmetric = "docking.closing_rate_m_s"\nmin = 0.2\nmax = 0.1\n')
    assert main(["analyze", str(session_log), "--require", str(req)]) == 2
    assert f"{req}:3: `require[0]` min 0.2 above max 0.1" in capsys.readouterr().err


def test_log_info_and_recover(session_log, tmp_path, capsys):
    assert main(["log", "info", str(session_log), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    counted = len(messages(session_log))
    assert info["complete"] and info["messages"] == counted
    assert info["channels"]["rpoemu/tamu-asoc/base/state"]["count"] == 3001
    cut = tmp_path / "cut.mcap"
    raw = session_log.read_bytes()
    cut.write_bytes(raw[: len(raw) // 2])
    fixed = tmp_path / "fixed.mcap"
    assert main(["log", "recover", str(cut), "-o", str(fixed)]) == 0
    assert "was cut short" in capsys.readouterr().out
    assert 0 < len(messages(fixed)) < counted
    assert main(["log", "info", str(fixed), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["complete"]


def test_the_example_script_reads_a_log_through_the_api(session_log):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, str(REPO / "examples" / "analyze_log.py"),
                        str(session_log)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "3001 plate states over 3.0 s" in r.stdout and "session done" in r.stdout
    assert "3001 aligned plate samples (0 without a reference)" in r.stdout
    assert "  no contact (closest approach " in r.stdout        # a fly-around: never docks


def test_no_node_lags_the_backend_by_a_negative_time(session_log):
    """The controllers trail the backend's clock (they answer its states); the reference node
    publishes its windows ahead of them, which is a lead, not a negative lag."""
    from rpoemu.log import analyze

    lag = analyze(session_log)["timing"]["heartbeat_lag_s"]
    assert {"base_controller", "stewart_controller"} <= lag.keys()
    for node, v in lag.items():
        assert all(x >= 0 for x in v.values()), (node, v)
    assert "ahead_median" in lag["reference"] and lag["reference"]["ahead_median"] > 0
