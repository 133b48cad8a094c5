"""Session logs as data: what ``rpoemu analyze``, ``compare``, ``export`` and ``log`` are thin
over (docs/analysis.md).

::

    import rpoemu.log
    log = rpoemu.log.open("out/demo/session.mcap")
    log.provenance.to_dict()                    # rig, version, commit, options, start
    states = log.table("rpoemu.BaseState", ("pose_m_rad", "motor_currents_A"))
    result = rpoemu.log.analyze(log.path)       # the dict ``rpoemu analyze --json`` prints
    table, unmatched = rpoemu.log.tracking(log.path, "platform")   # state, reference, error
    every = rpoemu.log.channel_tables(log.path)         # every channel as a pyarrow Table
"""

from rpoemu.log.export import tracking
from rpoemu.log.metrics import analyze, run_analysis
from rpoemu.log.model import Log
from rpoemu.log.model import open_log as open  # noqa: A001 (rpoemu.log.open, as io.open)


def channel_tables(log, topics=None):
    """Every channel (or ``topics``) as a lossless pyarrow Table: :func:`rpoemu.log.tables.
    tables` (imported here on first use: pyarrow and numba take a while to import)."""
    from rpoemu.extras import need

    need("analysis", "rpoemu.log.channel_tables", "pyarrow")
    from rpoemu.log.tables import tables as _tables

    return _tables(log, topics)   # (not named tables: the submodule would shadow it)


__all__ = ["Log", "analyze", "open", "run_analysis", "channel_tables", "tracking"]
