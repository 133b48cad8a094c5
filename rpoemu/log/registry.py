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

from collections.abc import Sequence

from rpoemu.errors import RpoemuError
from rpoemu.log.metric import Accumulator, Context, Kept, Metric
from rpoemu.log.metric_defs import BUILT_IN

__all__ = ["Accumulator", "Context", "Kept", "Metric", "MetricError", "metrics", "names",
           "register", "unregister"]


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

