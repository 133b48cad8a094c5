"""``rpoemu analyze LOG --report DIR``: the figures decode and are drawn, the page holds the
analysis' numbers as it formats them, is self-contained and escapes what the log says; and a
real headless Chromium renders it without an error (its screenshot is kept as an artifact)."""

from __future__ import annotations

import base64
import contextlib
import copy
import io
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from rpoemu.cli import main
from rpoemu.log import figures, quantities, report
from rpoemu.log.metrics import analyze, run_analysis
from rpoemu.runtime.nodes.backend import LATENESS_EDGES_US
from tests.conftest import REPO
from tests.log.conftest import last_status

PNGS = ("pose", "error", "effort", "events")
"""A lockstep run's figures (timing.png is a realtime run's: its lateness)."""
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
ARTIFACT = REPO / "out" / "test-artifacts" / "report.png"


@pytest.fixture(scope="module")
def made(session_log, tmp_path_factory):
    """(report directory, what ``analyze --json --report`` printed) of the 3 s session."""
    out = tmp_path_factory.mktemp("report") / "rep"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["analyze", str(session_log), "--json", "--report", str(out)])
    assert code == 0
    return out, json.loads(printed.getvalue())


def test_the_report_writes_its_figures_and_page(made):
    out, printed = made
    assert printed["report"] == str(out / "report.html")
    assert (out / "report.html").is_file()
    for name in PNGS:
        img = imread(out / f"{name}.png")                    # decodes as a PNG
        h, w = img.shape[:2]
        assert h >= 200 and w >= 800, (name, img.shape)
        gray = img[..., :3].mean(axis=2)
        assert (gray < 0.5).mean() > 0.002, f"{name}.png has next to nothing drawn"
        rgb = (img[..., :3] * 255).astype(np.uint32)
        assert np.unique(rgb[..., 0] << 16 | rgb[..., 1] << 8 | rgb[..., 2]).size > 20, name


def test_the_page_is_self_contained_with_every_figure_inline(made):
    out, _ = made
    page = (out / "report.html").read_text(encoding="utf-8")
    inline = re.findall(r'<img alt="[^"]*" src="data:image/png;base64,([^"]+)"', page)
    assert len(inline) == len(PNGS)
    assert {base64.b64decode(x) for x in inline} == \
        {(out / f"{n}.png").read_bytes() for n in PNGS}          # the very files beside it
    assert "<script" not in page and "http://" not in page and "https://" not in page
    assert not re.search(r'(src|href)="(?!data:)', page)         # nothing loaded from elsewhere


def test_the_page_holds_the_analysis_numbers(made, session_log):
    out, _ = made
    page = (out / "report.html").read_text(encoding="utf-8")
    r = analyze(session_log)                        # computed again, apart from the CLI's run
    lab, orbit = r["fidelity"]["lab"], r["fidelity"]["orbit"]
    for block in (lab, orbit):
        for stat in ("rms", "p50", "p95", "p99", "max"):
            assert f"<td>{quantities.quantity(block['position_m'][stat], 'm')}</td>" in page, stat
        assert f"<td>{quantities.quantity(block['attitude_rad']['max'], 'rad')}</td>" in page
        assert f"<td>{quantities.quantity(block['position_m']['t_max_s'], 's')}</td>" in page
    assert lab["position_m"]["max"] > 0
    assert f"<td>{r['provenance']['git_commit']}</td>" in page
    assert f"<td>{r['provenance']['trajectory_sha256']}</td>" in page
    assert '<p class="banner good"><b>PASS</b>: the session ended done, the log is whole' \
        f"<br>session done ({r['end']['reason']}) at t = " in page
    w = r["effort"]["wheels"]
    assert f"<td>{quantities.quantity(w['current_rms_A'][0], 'A')}</td>" in page
    assert f"<td>{quantities.quantity(r['timing']['session_s'], 's')}</td>" in page
    for ph in r["phases"]:
        assert f"<td>{ph['phase']}</td>" in page
    assert "no requirements given" in page


def test_quantity_picks_a_prefix_for_lengths_and_angles_only():
    assert quantities.quantity(3.912082e-07, "m") == "391.2 nm"
    assert quantities.quantity(0.0123456, "rad") == "12.35 mrad"
    assert quantities.quantity(2.5, "m") == "2.5 m"
    assert quantities.quantity(0.0, "m") == "0 m"
    assert quantities.quantity(0.05, "m/s") == "0.05 m/s"
    assert quantities.quantity(7, "") == "7" and quantities.quantity(None, "m") == "-"
    assert quantities.unit_of("docking.closing_rate_m_s") == "m/s"
    assert quantities.unit_of("effort.wheels.current_rms_A[2]") == "A"


@pytest.fixture(scope="module")
def analysis(session_log):
    return run_analysis(session_log)


def test_text_from_the_log_is_escaped(analysis, tmp_path):
    result, a = copy.deepcopy(analysis[0]), analysis[1]
    evil = "<script>alert(1)</script>"
    result["events"] = [{"t_s": 0.5, "node": "<b>node</b>", "kind": "fault & <i>",
                         "text": f"{evil} costs $5 and $x^2$ \\frac"},
                        {"t_s": 1.0, "node": "x\"onload=\"y", "kind": "info", "text": evil}]
    result["provenance"]["rig"] = '<img src=x onerror="alert(1)">'
    result.update(complete=False, truncated=f"cut short {evil}",
                  end={"state": "faulted", "reason": evil, "t_s": 1.0}, exit=1)
    result["requirements"] = {"file": f"{evil}.toml", "name": evil, "rows": [
        {"metric": "docking.range_m", "value": None, "min": None, "max": 1.0, "met": False,
         "why": evil, "problem": evil}]}
    page = report.write_report(result, a.series, tmp_path / "rep").read_text(encoding="utf-8")
    assert "<script" not in page and "<b>node" not in page and "<img src=x" not in page
    assert '"onload="' not in page and "<i>" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "fault &amp; &lt;i&gt;" in page
    assert '<p class="banner fail"><b>FAIL</b>: the session ended faulted: &lt;script&gt;' \
        "alert(1)&lt;/script&gt;; the log is cut short: cut short &lt;script&gt;" in page
    assert "NOT MET" in page and 'class="bad"' in page
    assert imread(tmp_path / "rep" / "events.png").shape[0] > 100   # $...$ drew as text


def _texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def test_a_lockstep_log_says_it_has_no_lateness_in_words_not_an_empty_box(analysis, made):
    result, a = analysis
    assert result["provenance"]["clock"] == "lockstep"
    assert "lateness_hist_us" not in result["timing"]
    assert figures.fig_timing(result, a.series) is None
    out, _ = made
    assert not (out / "timing.png").exists()
    page = (out / "report.html").read_text()
    timing = page[page.index("<h2>Timing</h2>"):page.index("<h2>Events</h2>")]
    assert "<p>lockstep: no realtime lateness (the loop steps without waiting on a clock)</p>" \
        in timing and "<img" not in timing


def test_the_backend_s_end_statistics_read_as_words_not_json(made, session_log):
    out, printed = made
    end = next(e for e in printed["events"] if e["kind"] == "finished")
    stats = json.loads(end["text"])                        # the log's event: the JSON
    page = (out / "report.html").read_text()
    row = page[page.index("<td>finished</td>"):].split("</tr>", 1)[0]
    assert "{" not in row and f"steps {stats['steps']}" in row
    assert all(f"{k.replace('_', ' ')} " in row for k, v in stats.items()
               if isinstance(v, int | float))


def test_a_realtime_lateness_histogram_is_drawn_with_its_beyond_bin(analysis):
    result, a = copy.deepcopy(analysis[0]), analysis[1]
    edges = list(LATENESS_EDGES_US)            # as the backend writes it: a count an edge,
    counts = [0] * len(edges)                  # the last one beyond the last edge
    counts[:4], counts[-1] = [900, 80, 15, 4], 1
    result["provenance"]["clock"] = "realtime"
    result["timing"].update(lateness_hist_us={"edges": edges, "counts": counts},
                            jitter_p50_us=2.0, jitter_p99_us=18.0, jitter_max_us=250.0)
    fig = figures.fig_timing(result, a.series)
    ax = fig.axes[0]
    assert len(ax.patches) == len(edges)
    assert [t.get_text() for t in ax.get_xticklabels()][-1] == f"> {edges[-1]:g}"
    assert "max 250 µs" in ax.get_title() and "1" in _texts(fig)


def test_the_wheel_rating_and_the_requirement_bands_are_drawn(analysis):
    result, a = copy.deepcopy(analysis[0]), analysis[1]
    rating = result["effort"]["wheels"]["continuous_rating_A"]
    ax = figures.fig_effort(result, a.series).axes[0]
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    assert sorted(ln.get_ydata()[0] for ln in dashed) == [-rating, rating]
    result["requirements"] = {"file": "r.toml", "name": "", "rows": [
        {"metric": "fidelity.lab.position_m.max", "min": None, "max": 1e-4, "met": True,
         "value": 1e-6, "why": "", "problem": ""},
        {"metric": "fidelity.orbit.rot_x_rad.p99", "min": None, "max": 1e-3, "met": True,
         "value": 1e-6, "why": "", "problem": ""},
        {"metric": "docking.range_m", "min": None, "max": 1.0, "met": True, "value": 0.5,
         "why": "", "problem": ""}]}
    fig = figures.fig_error(result, a.series)
    labels = {(i, t.get_text()) for i, ax in enumerate(fig.axes)
              for t in ax.get_legend().get_texts()}
    assert (0, "required: position_m max <= 100 µm") in labels      # lab, position
    assert (3, "required: rot_x_rad p99 <= 1 mrad") in labels        # orbit, attitude
    assert not any("range" in t for _, t in labels)
    assert not any(t.startswith("required") for i, t in labels if i in (1, 2))
    assert figures._bands({}) == {}                                   # none: no band


def test_a_report_path_that_is_a_file_is_bad_input(session_log, tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(SystemExit) as exited:      # a usage error, found where it is parsed
        main(["analyze", str(session_log), "--report", str(tmp_path / "f")])
    assert exited.value.code == 2


def _browser() -> str:
    """Playwright driving Debian's Chromium: ``make test`` installs both, so a missing one
    is a broken set-up (a failure, never a skip)."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError as e:
        pytest.fail(f"playwright is not installed (make test installs it): {e}")
    exe = CHROMIUM if os.access(CHROMIUM, os.X_OK) else shutil.which("chromium")
    if not exe:
        pytest.fail(f"{CHROMIUM} is missing (make test installs Debian's chromium)")
    return exe


@pytest.mark.timeout(180)
def test_chromium_renders_the_page_without_an_error(made):
    exe = _browser()
    from playwright.sync_api import sync_playwright

    out, _ = made
    console, errors, requests = [], [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.on("console", lambda m: console.append(f"{m.type}: {m.text}"))
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto((out / "report.html").resolve().as_uri(), wait_until="load")
            images = page.evaluate("[...document.images].map(i => [i.alt, i.complete, "
                                   "i.naturalWidth, i.naturalHeight])")
            ARTIFACT.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTIFACT), full_page=True)
            title = page.title()
        finally:
            browser.close()
    assert not errors, errors
    assert not [c for c in console if c.startswith("error")], console
    assert len(images) == len(PNGS)
    assert all(done and w > 0 and h > 0 for _, done, w, h in images), images
    assert all(Path(u).suffix == ".html" and u.startswith("file://") or u.startswith("data:")
               for u in requests), requests                       # offline: nothing fetched
    assert title.startswith("rpoemu analysis")
    assert imread(ARTIFACT).shape[0] > 2000                       # the whole page, tall


@pytest.mark.timeout(240)
def test_the_banner_on_top_says_the_verdict_and_why(faulted_log, tmp_path):
    """A faulted run's page as Chromium lays it out: right under the title, the banner, red,
    says FAIL and the fault's reason (read from the log here by the mcap package)."""
    exe = _browser()
    from playwright.sync_api import sync_playwright

    reason = last_status(faulted_log)["reason"]
    assert "EMCY 0x2310" in reason
    assert main(["analyze", str(faulted_log), "--report", str(tmp_path / "rep")]) == 1
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto((tmp_path / "rep" / "report.html").resolve().as_uri(), wait_until="load")
            text, top, colour, index = page.evaluate(
                "() => { const b = document.querySelector('.banner'); return [b.innerText, "
                "b.getBoundingClientRect().top, getComputedStyle(b).backgroundColor, "
                "[...document.body.children].indexOf(b)]; }")
        finally:
            browser.close()
    assert index == 1 and top < 150                  # the first thing under the title
    assert text.startswith(f"FAIL: the session ended faulted: {reason}\n"), text
    assert colour == "rgb(251, 227, 227)"             # report.CSS's .fail (#fbe3e3)
