"""The analysis' metrics, each one declaration (:class:`Metric`): its name (its key in
``rpoemu analyze --json`` and the head of its requirement paths), its unit, what it keeps as
the log streams (an :class:`Accumulator`, shared by the metrics that name the same one),
how that is summarised into its value, and its lines in the text summary, its section and
figures in the HTML report. The JSON, the summary, the report and ``--require`` all read
this list (:func:`metrics`), in its order.

The built-in metrics (:mod:`rpoemu.log.metric_defs`) come first; then those another part of
rpoemu or an installed distribution declares by name (``rpoemu.registry.METRICS`` and the
``rpoemu.metrics`` entry point group: a Metric or a sequence of them), so a backend's own
analysis (the CAN buses') is its own declaration, which the core does not name."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from rpoemu.errors import RpoemuError

if TYPE_CHECKING:
    from rpoemu.log.accumulate import Series
    from rpoemu.log.frames import LabMap
    from rpoemu.log.model import Log, Provenance


@dataclass(frozen=True)
class Context:
    """What every accumulator and summary may read of the log being analysed."""

    log: Log
    prov: Provenance
    lab: LabMap | None
    """The lab-to-orbit map (None: the log has no rig platform or session)."""
    period_ns: int
    """One control period (0: the log gives no control rate)."""
    window_ns: tuple[int, int] | None


class Accumulator:
    """What one or more metrics keep as the log streams through the analysis, in bounded
    memory. The analysis calls ``batch`` with every batch, ``message`` with the decoded
    columns of every schema in ``SCHEMAS`` (the name without ``rpoemu.``), and ``states``
    with the states it kept (inside ``--window``, finite), in log order."""

    SCHEMAS: frozenset[str] = frozenset()

    def __init__(self, ctx: Context, kept: Kept) -> None:
        self.ctx = ctx

    def batch(self, batch, cols) -> None:
        return

    def message(self, name: str, d: dict) -> None:
        return

    def states(self, name: str, d: dict) -> None:
        return


A = TypeVar("A", bound=Accumulator)


class Kept:
    """The accumulators of one analysis, one of each class (``kept[Tracking]``), and the
    thinned series the report's figures draw (``series``)."""

    def __init__(self, series: Series) -> None:
        self.series = series
        self.by_class: dict[type, Accumulator] = {}

    def __getitem__(self, cls: type[A]) -> A:
        return self.by_class[cls]   # type: ignore[return-value]


@dataclass(frozen=True)
class Metric:
    """One metric. ``summary(kept, ctx)`` is its value in the analysis (None: absent, as the
    docking verdict of a log without a target); ``text(value, result)`` its lines in the
    text summary; ``page(value, result, figures)`` its HTML (``figures``: name -> the
    figure's HTML, of those this log has); ``figures``: (name, title, function or
    ``"module:attribute"`` of ``f(result, series) -> Figure | None``), drawn by ``--report``
    and placed by ``page``. ``counted``: a row of the report's session table.
    ``beside_log``: read from files beside the log, after its messages (``summary`` gets no
    accumulator; compare reads only the log)."""

    name: str
    unit: str
    what: str
    summary: Callable[[Kept, Context], Any]
    accumulator: type[Accumulator] | None = None
    text: Callable[[Any, dict], list[str]] | None = None
    page: Callable[[Any, dict, dict[str, str]], list[str]] | None = None
    figures: tuple[tuple[str, str, Callable | str], ...] = ()
    counted: bool = False
    beside_log: bool = False


class MetricError(RpoemuError):
    """A metric declared twice, under a name that is no identifier or one of the analysis'
    own keys, or a declaration that is no Metric."""


HEAD = ("log", "provenance", "complete", "truncated", "damaged_chunks", "damaged_records",
        "fields_missing", "non_finite_metrics", "requirements", "verdict", "exit", "report")
"""The analysis' keys that are no metric's (the log's head; what analyze adds)."""
_ADDED: list[Metric] = []
_FOUND: list[Metric] | None = None


def register(metric: Metric) -> Metric:
    """Adds ``metric`` after the registered ones (a lab's own, at run time); returns it.
    :raises MetricError: its name is taken"""
    _check([*metrics(), metric])
    _ADDED.append(metric)
    return metric


def unregister(name: str) -> None:
    """Takes a metric added by :func:`register` away again (a test's)."""
    _ADDED[:] = [m for m in _ADDED if m.name != name]


def metrics() -> list[Metric]:
    """Every registered metric, in the order of the analysis."""
    global _FOUND
    if _FOUND is None:
        from rpoemu.log.metric_defs import BUILT_IN

        found = [*BUILT_IN, *_declared()]
        _check(found)
        _FOUND = found
    return [*_FOUND, *_ADDED]


def _check(found: list[Metric]) -> None:
    taken = [m.name for m in found]
    twice = sorted({n for n in taken if taken.count(n) > 1})
    if twice:
        raise MetricError(f"metrics declared twice: {', '.join(twice)}")
    bad = [n for n in taken if not n.isidentifier() or n in HEAD]
    if bad:
        raise MetricError(f"metric names that no --require path can start with (an "
                          f"identifier, not one of {', '.join(HEAD)}): {', '.join(bad)}")


def names() -> list[str]:
    """The ``--require`` vocabulary: the first part of every requirement's path."""
    return [m.name for m in metrics()]


def _declared() -> list[Metric]:
    from rpoemu.registry import METRICS, load_row, merged

    out: list[Metric] = []
    for name, row in merged(METRICS, "rpoemu.metrics").items():
        got = load_row(row, f"the metrics {name!r}")
        for m in got if isinstance(got, Sequence) else (got,):
            if not isinstance(m, Metric):
                raise MetricError(f"the metrics {name!r} ({row[0]}:{row[1]}) hold {m!r}, "
                                  "not a rpoemu.log.registry.Metric")
            out.append(m)
    return out

