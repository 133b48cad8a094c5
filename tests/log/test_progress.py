"""A long reading says how far it has come, on a terminal only: ``analyze`` and ``compare``
of the demo log, said to a terminal (with the thresholds at 0, so that every round shows),
print a rising percentage of the file's bytes that ends at 100 % and is cleared; the
command line's stderr that is no terminal gets none of it, and stdout's JSON stays whole."""

from __future__ import annotations

import io
import json
import re

from rpoemu.cli import main
from rpoemu.log import progress
from rpoemu.log.compare import compare
from rpoemu.log.metrics import run_analysis


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _shown(text: str) -> list[int]:
    return [int(x) for x in re.findall(r"(\d+) % of \d+\.\d\d GB", text)]


def test_a_reading_says_how_far_it_has_come_on_a_terminal(demo_log, monkeypatch):
    monkeypatch.setattr(progress, "AFTER_S", 0.0)
    monkeypatch.setattr(progress, "EVERY_S", 0.0)
    size_gb = demo_log.stat().st_size / 1e9
    for read in (lambda t: run_analysis(demo_log, progress_to=t, figures=False),
                 lambda t: compare([demo_log, demo_log], progress_to=t)):
        term = Terminal()
        read(term)
        text = term.getvalue()
        shown = _shown(text)
        assert len(shown) >= 3 and shown == sorted(shown) and shown[-1] == 100, text[-300:]
        assert f"of {size_gb:.2f} GB" in text or f"of {2 * size_gb:.2f} GB" in text
        assert text.endswith("\r\x1b[K")                 # cleared: the output follows


def test_no_progress_where_stderr_is_no_terminal(demo_log, monkeypatch, capsys):
    monkeypatch.setattr(progress, "AFTER_S", 0.0)
    monkeypatch.setattr(progress, "EVERY_S", 0.0)
    for args in (["analyze", str(demo_log), "--json"],
                 ["compare", str(demo_log), str(demo_log), "--json"]):
        assert main(args) == 0
        got = capsys.readouterr()
        json.loads(got.out)
        assert not _shown(got.err) and "\x1b[K" not in got.err
