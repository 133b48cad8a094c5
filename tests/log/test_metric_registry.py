"""The metric registry's contract: every registered metric, in the JSON, the text summary,
the report and the ``--require`` vocabulary, on a real CAN session's log (faulted by an
EMCY drill: every built-in metric, the CAN buses' too); a requirement on an unknown metric is
bad input naming it; a metric a test registers reaches every output with no other edit.

The table below is written by hand from what each output shows; adding a metric is its
declaration and its row here."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rpoemu.cli import main
from rpoemu.log.registry import Accumulator, Metric, metrics, names, register, unregister
from tests.log.rewrite import decoded

# name -> (a line of the text summary starts with, the report holds, a number --require reads)
CONTRACT = {
    "states": (None, "<tr><td>states</td>", "states"),
    "non_finite_states": (None, "<tr><td>non_finite_states</td>", "non_finite_states"),
    "states_without_reference": (None, "<tr><td>states_without_reference</td>",
                                 "states_without_reference"),
    "fidelity": ("emulation fidelity (plate against its plan), lab frame: ",
                 "<h2>Emulation fidelity, lab frame</h2>", "fidelity.lab.position_m.max"),
    "base_tracking": ("base tracking: ", "<h2>Base tracking</h2>",
                      "base_tracking.position_m.max"),
    "phases": ("  phase leg 1 ", "<h2>Phases</h2>", "phases[0].end_s"),
    "effort": ("effort: wheel current RMS max ", "<h2>Effort</h2>",
               "effort.wheels.current_rms_A[0]"),
    "timing": ("timing: ", "<h2>Timing</h2>", "timing.session_s"),
    "events": ("  event t = ", "<h2>Events</h2>", "events[0].t_s"),
    "end": (None, None, "end.t_s"),
    "docking": ("docking: ", "<h2>Docking verdict</h2>", "docking.closest_approach_m"),
    "malformed": (None, "<tr><td>malformed</td>", "malformed"),
    "can": ("CAN bus base: ", None, "can.base.frames"),
}


def _outputs(log, tmp_path, capsys, *extra: str) -> tuple[dict, str, str]:
    """``analyze --json``, the text summary and the report page, of one log."""
    main(["analyze", str(log), "--json", "--allow-incomplete", *extra])
    result = json.loads(capsys.readouterr().out)
    main(["analyze", str(log), "--allow-incomplete", *extra])
    summary = capsys.readouterr().out
    main(["analyze", str(log), "--allow-incomplete", "--report", str(tmp_path / "rep"),
          *extra])
    capsys.readouterr()
    return result, summary, (tmp_path / "rep" / "report.html").read_text(encoding="utf-8")


def _requires(tmp_path, rows: list[tuple[str, str]]) -> str:
    """A requirements file: (metric, 'min = X' or 'max = X') a row."""
    path = tmp_path / "req.toml"
    path.write_text("".join(f'[[require]]\nmetric = "{m}"\n{bound}\n\n' for m, bound in rows))
    return str(path)


@pytest.mark.timeout(600)       # the CAN session of its log (the first to ask), analyses
def test_every_registered_metric_is_in_every_output_that_declares_it(faulted_log, tmp_path,
                                                                      capsys):
    registered = {m.name: m for m in metrics()}
    assert list(registered) == names() == list(CONTRACT)       # one row each, in that order
    req = _requires(tmp_path, [(path, "min = -1e300") for _, _, path in CONTRACT.values()])
    result, summary, page = _outputs(faulted_log, tmp_path, capsys, "--require", req)
    lines = summary.splitlines()
    for name, (line, html, _) in CONTRACT.items():
        assert name in result, name
        assert (line is None) == (registered[name].text is None), name
        if line is not None:
            assert any(x.startswith(line) for x in lines), (name, line)
        assert (html is None) == (registered[name].page is None and
                                  not registered[name].counted), name
        if html is not None:
            assert html in page, (name, html)
    rows = {r["metric"]: r for r in result["requirements"]["rows"]}
    assert set(rows) == {p for _, _, p in CONTRACT.values()}
    assert all(r["met"] and isinstance(r["value"], int | float) for r in rows.values()), rows
    assert (tmp_path / "rep" / "error.png").is_file()          # a metric's own figure


@pytest.mark.timeout(600)       # the CAN session of its log (the first to ask)
def test_a_requirement_on_an_unknown_metric_is_bad_input_naming_it(faulted_log, tmp_path,
                                                                   capsys):
    req = _requires(tmp_path, [("timing.session_s", "min = 0"),
                               ("fidelty.lab.position_m.max", "max = 1")])
    assert main(["analyze", str(faulted_log), "--require", req]) == 2
    err = capsys.readouterr().err
    assert f"{req}:6: `require[1].metric` 'fidelty.lab.position_m.max': no metric " \
        "'fidelty'" in err, err
    assert "fidelity" in err.split("no metric", 1)[1]          # the names it knows


class _Legs(Accumulator):
    """A test's accumulator: the platform states it is given and their largest leg speed."""

    def __init__(self, ctx, kept) -> None:
        super().__init__(ctx, kept)
        self.n, self.top = 0, 0.0

    def states(self, name, d) -> None:
        if name == "PlatformState":
            self.n += len(d["stamp_ns"])
            self.top = max(self.top, float(np.abs(d["leg_speeds_m_s"]).max()))


def _figure(result, series):
    fig = Figure(figsize=(3, 2))
    FigureCanvasAgg(fig)
    fig.subplots().bar([0], [result["test_legs"]["max_leg_speed_m_s"]])
    return fig


@pytest.fixture
def test_metric():
    acc = _Legs
    register(Metric(
        "test_legs", "m/s", "the platform states and their largest leg speed",
        lambda kept, ctx: {"states": kept[acc].n, "max_leg_speed_m_s": kept[acc].top}, acc,
        text=lambda v, r: [f"test legs: {v['states']} states"],
        page=lambda v, r, figs: [f"<h2>Test legs</h2><p>{v['states']}</p>",
                                 figs.get("test_legs", "")],
        figures=(("test_legs", "Test legs", _figure),)))
    yield
    unregister("test_legs")


@pytest.mark.timeout(600)       # the CAN session of its log (the first to ask), analyses
def test_a_metric_registered_by_a_test_reaches_every_output(test_metric, faulted_log,
                                                            tmp_path, capsys):
    speeds = [max(map(abs, m["leg_speeds_m_s"])) for _, name, _, _, m in decoded(faulted_log)
              if name == "rpoemu.PlatformState"]            # read by the mcap package
    req = _requires(tmp_path, [("test_legs.states", f"min = {len(speeds)}"),
                               ("test_legs.max_leg_speed_m_s", "max = 0")])
    result, summary, page = _outputs(faulted_log, tmp_path, capsys, "--require", req)
    assert result["test_legs"]["states"] == len(speeds) > 0
    assert result["test_legs"]["max_leg_speed_m_s"] == pytest.approx(max(speeds), rel=1e-12)
    assert f"test legs: {len(speeds)} states" in summary.splitlines()
    assert f"<h2>Test legs</h2><p>{len(speeds)}</p>" in page
    assert '<figure id="test_legs">' in page and (tmp_path / "rep" / "test_legs.png").is_file()
    met = {r["metric"]: r["met"] for r in result["requirements"]["rows"]}
    assert met == {"test_legs.states": True,
                   "test_legs.max_leg_speed_m_s": max(speeds) == 0}
    assert page.index("<h2>Docking verdict</h2>") < page.index("<h2>Test legs</h2>") < \
        page.index("<h2>Requirements</h2>")               # after the built-in ones


LAB_METRIC = '''
from rpoemu.log.registry import Accumulator, Metric


class Beats(Accumulator):
    SCHEMAS = frozenset({"Heartbeat"})

    def __init__(self, ctx, kept):
        super().__init__(ctx, kept)
        self.nodes = {}

    def message(self, name, d):
        for node in d["node"]:
            self.nodes[str(node)] = self.nodes.get(str(node), 0) + 1


METRIC = Metric("lab_beats", "", "heartbeats per node", lambda kept, ctx: kept[Beats].nodes,
                Beats, text=lambda v, r: [f"lab beats: {sum(v.values())}"])
'''


@pytest.mark.timeout(600)       # the CAN session of its log (the first to ask), analyses
def test_a_distribution_s_metric_is_found_by_its_entry_point(faulted_log, tmp_path):
    """A lab's package declares ``rpoemu.metrics`` (as pip leaves it): a fresh process's
    analyze has it in the JSON, the summary and ``--require``, with no edit of rpoemu."""
    import os
    import subprocess
    import sys

    from tests.conftest import REPO

    info = tmp_path / "lab_metrics-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lab-metrics\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[rpoemu.metrics]\nbeats = lab_metric:METRIC\n")
    (tmp_path / "lab_metric.py").write_text(LAB_METRIC)
    beats: dict[str, int] = {}
    for _, name, _, _, m in decoded(faulted_log):
        if name == "rpoemu.Heartbeat":
            beats[m["node"]] = beats.get(m["node"], 0) + 1
    req = _requires(tmp_path, [("lab_beats.backend", f"min = {beats['backend']}")])
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}"}

    def analyze(*args):
        return subprocess.run([sys.executable, "-m", "rpoemu.cli", "analyze", str(faulted_log),
                               "--allow-incomplete", "--require", req, *args],
                              capture_output=True, text=True, timeout=600, env=env)
    r = analyze("--json")
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout)
    assert got["lab_beats"] == beats and len(beats) >= 2
    assert got["requirements"]["rows"][0]["met"]
    r = analyze()
    assert f"lab beats: {sum(beats.values())}" in r.stdout.splitlines(), r.stdout


@pytest.mark.parametrize("name, says", [("timing", "declared twice: timing"),
                                        ("exit", "no --require path can start with"),
                                        ("log", "no --require path can start with"),
                                        ("two words", "no --require path can start with")])
def test_a_metric_under_a_taken_or_unusable_name_is_refused(name, says):
    from rpoemu.log.registry import MetricError

    with pytest.raises(MetricError, match=says):
        register(Metric(name, "", "", lambda kept, ctx: 0))
    assert names().count(name) == (name == "timing")
