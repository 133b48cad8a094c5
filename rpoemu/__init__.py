"""rpoemu: hardware-in-the-loop emulation of spacecraft proximity operations.

Data flows one way: trajectory file -> ``traj`` (plan) -> ``runtime`` (controllers, session)
-> bus -> backend (``plant_sim`` or ``drivers``) -> bus -> recorder -> analysis. The shared
equations of the rig live in ``model``; see ``docs/architecture.md``.
"""

from rpoemu.errors import ConfigError, RpoemuError, TrajectoryError

__version__ = "0.4.0"
__all__ = ["ConfigError", "RpoemuError", "TrajectoryError", "__version__"]
