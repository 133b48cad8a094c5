"""What a metric is (:class:`Metric`) and what it is given: the log's :class:`Context`, the
:class:`Accumulator` it keeps as the log streams, and :class:`Kept`, every accumulator of
one analysis. The registry of them: :mod:`rpoemu.log.registry`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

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
