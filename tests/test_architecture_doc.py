"""docs/architecture.md's layout is held to the tree: every module and package under rpoemu/
is named there, every path it names exists, and the cli.py line names every command. And
README's deadlines of the start are the code's."""

from __future__ import annotations

import re
from pathlib import Path

from rpoemu.cli import build_parser
from tests.conftest import REPO
from tests.test_cli_bad_input import _commands

DESCRIPTION_COLUMN = 20
"""A layout line indented this far or more continues the description above it."""
ENTRY = re.compile(r"((?:[\w-]+/)*[\w.-]+(?:\.py|/))(?:\s+|$)")
MODULE = re.compile(r"(?<![\w/.-])((?:[\w-]+/)*[\w-]+\.py)\b")


def _layout() -> list[tuple[Path, bool, str]]:
    """(path from the repository's root, is a directory, its description) per entry of the
    layout block. An entry line starts with its names (``codec.py keys.py``; a directory
    ends its names: ``nodes/ base.py ...`` is the folder and its description); two spaces
    of indent per folder level."""
    block = (REPO / "docs" / "architecture.md").read_text().split("## Layout", 1)[1]
    block = block.split("```", 2)[1]
    entries: list[list] = []
    folders: dict[int, Path] = {}
    for line in block.splitlines():
        indent = len(line) - len(line.lstrip())
        if not line.strip():
            continue
        if indent >= DESCRIPTION_COLUMN:
            entries[-1][2] += " " + line.strip()
            continue
        depth, rest, names = indent // 2, line.strip(), []
        while (m := ENTRY.match(rest)) and not (names and names[-1].endswith("/")):
            names.append(m.group(1))
            rest = rest[m.end():]
        assert names, f"a layout line that names nothing: {line!r}"
        folders = {d: p for d, p in folders.items() if d < depth}
        parent = folders[depth - 1] if depth else Path()
        entries += [[parent / n.rstrip("/"), n.endswith("/"), rest] for n in names]
        if names[-1].endswith("/"):
            folders[depth] = parent / names[-1].rstrip("/")
    return [(p, d, text) for p, d, text in entries]


def _named() -> tuple[set[Path], list[str]]:
    """The paths the layout names (entries, and modules its descriptions mention: relative
    to the entry's folder, else to rpoemu/ or the root), and those that do not exist."""
    named, absent = set(), []
    for path, is_dir, text in _layout():
        named.add(path)
        if not (REPO / path).exists():
            absent.append(str(path))
        for module in MODULE.findall(text):
            where = [b / module for b in (path if is_dir else path.parent, Path("rpoemu"),
                                          Path()) if (REPO / b / module).is_file()]
            named.update(where[:1])
            if not where:
                absent.append(f"{module} (in the description of {path})")
    return named, absent


def test_every_path_the_layout_names_exists():
    named, absent = _named()
    assert not absent, f"docs/architecture.md names paths that do not exist: {absent}"
    assert len(named) > 150


def test_every_module_and_package_is_in_the_layout():
    named, _ = _named()
    modules = {p.relative_to(REPO) for p in (REPO / "rpoemu").rglob("*.py")}
    unnamed = sorted(str(m) for m in modules if m.name != "__init__.py" and m not in named)
    assert not unnamed, f"modules docs/architecture.md's layout does not name: {unnamed}"
    packages = {m.parent for m in modules if m.name == "__init__.py"}
    unnamed = sorted(str(p) for p in packages
                     if not any(n == p or p in n.parents for n in named))
    assert not unnamed, f"packages docs/architecture.md's layout does not name: {unnamed}"


def test_the_layout_s_cli_line_names_every_command():
    cli = next(text for path, _, text in _layout() if path == Path("rpoemu/cli.py"))
    listed = {c.strip() for c in cli.split("rpoemu ", 1)[1].split("(exit")[0].split("|")}
    commands = {" ".join(path) for path, _ in _commands(build_parser())}
    assert listed == commands, (sorted(commands - listed), sorted(listed - commands))


def test_the_readme_says_the_start_deadlines_the_code_has():
    from rpoemu.runtime.multiprocess import _start_limit_s
    from rpoemu.runtime.nodes.supervisor import ARM_TIMEOUT_S
    from rpoemu.runtime.setup import START_TIMEOUT_S

    readme = " ".join((REPO / "README.md").read_text().split())
    assert (f"arming (an embedded session's nodes {ARM_TIMEOUT_S:g} s, fixed; node processes "
            f"`rpoemu node --start-timeout S`, default {START_TIMEOUT_S:g} s,") in readme
    assert "S + min(S, 10 s) for the session to start" in readme
    assert [_start_limit_s(s) for s in (5.0, 60.0)] == [10.0, 70.0]
    options = {path: {o for a in parser._actions for o in a.option_strings}
               for path, parser in _commands(build_parser())}
    assert "--start-timeout" in options[("node",)]
    assert "--start-timeout" not in options[("run",)]            # embedded: fixed
