"""Session logs as data: what ``rpoemu analyze``, ``compare``, ``export`` and ``log`` are thin
over (docs/analysis.md).

::

    import rpoemu.log
    log = rpoemu.log.open("out/demo/session.mcap")
    log.provenance.to_dict()                    # rig, version, commit, options, start
    states = log.table("rpoemu.BaseState", ("pose_m_rad", "motor_currents_A"))
    result = rpoemu.log.analyze(log.path)       # the dict ``rpoemu analyze --json`` prints
"""

from rpoemu.log.metrics import analyze, run_analysis
from rpoemu.log.model import Log
from rpoemu.log.model import open_log as open  # noqa: A001 (rpoemu.log.open, as io.open)

__all__ = ["Log", "analyze", "open", "run_analysis"]
