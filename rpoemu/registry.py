"""Implementations by name: a seam's built-in rows plus what installed distributions add by
entry point, so a lab's own backend, controller or trajectory reader is a package of its own
(as pytest finds its plugins).

Groups: ``rpoemu.backends`` (name -> a :class:`~rpoemu.backend.Backend` subclass),
``rpoemu.controllers`` (``base.NAME`` or ``platform.NAME`` -> a controller class),
``rpoemu.readers`` (format name -> a :class:`~rpoemu.traj.formats.base.TrajectoryReader`
subclass; files named ``*.NAME`` are read by it), ``rpoemu.metrics`` (name -> a
:class:`~rpoemu.log.registry.Metric` or a sequence of them: a backend's own analysis). A row
is ``(module, attribute)``: nothing is imported until its name is used.
"""

from __future__ import annotations

import importlib
from functools import cache
from importlib.metadata import entry_points

from rpoemu.errors import RpoemuError

GROUPS = ("rpoemu.backends", "rpoemu.backend_options", "rpoemu.controllers", "rpoemu.readers",
          "rpoemu.metrics")
METRICS: dict[str, tuple[str, str]] = {"can": ("rpoemu.log.can_side", "METRIC")}
"""The built-in backends' own analyses (:mod:`rpoemu.log.registry`)."""


class PluginError(RpoemuError):
    """An installed plugin cannot be used: a name that shadows a built-in one, or an entry
    point that does not import."""


@cache
def plugin_rows(group: str) -> dict[str, tuple[str, str, str]]:
    """name -> (module, attribute, distribution) of every entry point in ``group``."""
    rows = {}
    for ep in entry_points(group=group):
        dist = ep.dist.name if ep.dist is not None else "?"
        if ep.name in rows:
            if rows[ep.name][2] != dist:
                raise PluginError(f"{group} {ep.name!r} is registered by both "
                                  f"{rows[ep.name][2]!r} and {dist!r}: uninstall one")
            continue                     # one distribution seen twice on the path: the first
        module, _, attr = ep.value.partition(":")
        rows[ep.name] = (module.strip(), attr.strip(), dist)
    return rows


def merged(builtin: dict[str, tuple[str, str]], group: str, prefix: str = ""
           ) -> dict[str, tuple[str, str]]:
    """The built-in rows, then the plugins' (those named ``prefix + name`` when a prefix is
    given). :raises PluginError: a plugin named as a built-in (it would change what a
    session file or a log means without saying so)"""
    rows = dict(builtin)
    for name, (module, attr, dist) in plugin_rows(group).items():
        if prefix:
            if not name.startswith(prefix):
                continue
            name = name[len(prefix):]
        if name in builtin:
            raise PluginError(f"the distribution {dist!r} registers {group} {prefix}{name!r}, a "
                              "built-in name: rename its entry point")
        rows[name] = (module, attr)
    return rows


def plugin_distribution(group: str, name: str) -> str | None:
    """The distribution a plugin name comes from (None for a built-in)."""
    row = plugin_rows(group).get(name)
    return row[2] if row else None


def load_row(row: tuple[str, str], what: str) -> object:
    """The object a row names. :raises PluginError: its module or attribute is missing"""
    module, attr = row
    try:
        obj = importlib.import_module(module)
        for part in attr.split(".") if attr else ():
            obj = getattr(obj, part)
        return obj
    except (ImportError, AttributeError) as err:
        raise PluginError(f"{what} ({module}:{attr}) cannot be loaded: {err}") from err
