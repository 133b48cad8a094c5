"""The optional parts of rpoemu (``pyproject.toml``'s extras): a control host needs none of
them to run a session; a command that does says which one is missing, before it starts.

``need("live", "--live")`` imports the extra's modules and raises
:class:`~rpoemu.errors.MissingExtraError` (exit 2) naming the extra and the pip command, from
the ImportError. The names here are import names; the distributions are pyproject.toml's
(``tests/test_extras.py`` holds the two lists to each other)."""

from __future__ import annotations

import importlib

from rpoemu.errors import MissingExtraError

EXTRAS: dict[str, tuple[str, tuple[str, ...]]] = {
    "analysis": ("figures, reports and table export", ("matplotlib", "pyarrow")),
    "live": ("the live view in Foxglove", ("foxglove",)),
    "sweep": ("Monte Carlo sweeps on Dask", ("dask", "distributed", "tomli_w", "matplotlib",
                                             "pyarrow")),
}
"""Extra -> (what it serves, the modules it must make importable)."""


def need(extra: str, what: str, *modules: str) -> None:
    """:param what: the command or option that needs it (``rpoemu sweep``, ``--live``)
    :param modules: those of the extra's modules it uses (default all: an export imports
        pyarrow, not matplotlib)
    :raises MissingExtraError: one of them does not import"""
    purpose, provided = EXTRAS[extra]
    assert set(modules) <= set(provided), (extra, modules)
    for module in modules or provided:
        try:
            importlib.import_module(module)
        except ImportError as err:
            raise MissingExtraError(
                what, f"needs rpoemu's {extra!r} extra ({purpose}), and {module} does not "
                f"import ({err}): pip install 'rpoemu[{extra}]'") from err
