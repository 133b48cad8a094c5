"""Walking every number of a TOML config schema (the rig's, the session's) for the range
contract: each has a plausible range, and a typo of several orders of magnitude is refused
naming its key and its own line. The tests' own reading of the TOML text (tomllib, header
and assignment lines found here), not the code under test's."""

from __future__ import annotations

import copy
import re
import tomllib

import msgspec

NUMBER = (msgspec.inspect.FloatType, msgspec.inspect.IntType)


def _unwrap(t):
    """An optional table's (or value's) type: the table (the value)."""
    if isinstance(t, msgspec.inspect.UnionType):
        return next(x for x in t.types if not isinstance(x, msgspec.inspect.NoneType))
    return t


def leaves(schema: type, text: str) -> list[tuple]:
    """(table, key, cell, the number's type, the field) for every number of ``schema`` in
    ``text``: a table is its names (and an array's element index: the last element, on its
    own lines), the cell the indexes into a vector or matrix (its first nonzero element; ()
    for a scalar)."""
    out: list = []
    _walk(msgspec.inspect.type_info(schema), (), tomllib.loads(text), out)
    return out


def _walk(info, table: tuple, data: dict | None, out: list) -> None:
    for f in info.fields:
        t = _unwrap(f.type)
        value = (data or {}).get(f.encode_name)
        if isinstance(t, msgspec.inspect.StructType):
            _walk(t, (*table, f.encode_name), value, out)
        elif isinstance(t, msgspec.inspect.ListType) and isinstance(t.item_type,
                                                                    msgspec.inspect.StructType):
            last = len(value) - 1
            _walk(t.item_type, (*table, f.encode_name, last), value[last], out)
        elif isinstance(t, NUMBER):
            out.append((table, f.encode_name, (), t, f))
        elif isinstance(t, msgspec.inspect.ListType) and value is not None:
            item, cell = t.item_type, ()
            while isinstance(item, msgspec.inspect.ListType):   # a matrix: its first row
                item, cell, value = item.item_type, (*cell, 0), value[0]
            if isinstance(item, NUMBER):
                k = next(i for i, x in enumerate(value) if x != 0)
                out.append((table, f.encode_name, (*cell, k), item, f))


def dotted(table: tuple, key: str, cell: tuple = ()) -> str:
    path = (*table, key, *cell)
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


def node(data: dict, path: tuple):
    for p in path:
        data = data[p]
    return data


def header_line(lines: list[str], table: tuple) -> int:
    """1-based line of a table's header (an array's element by its index)."""
    names = ".".join(p for p in table if isinstance(p, str))
    index = next((p for p in table if isinstance(p, int)), 0)
    seen = -1
    for n, line in enumerate(lines, 1):
        if line.split("#")[0].strip() in (f"[{names}]", f"[[{names}]]"):
            seen += 1
            if seen == index:
                return n
    raise AssertionError(f"no header for {table}")


def value_line(lines: list[str], table: tuple, key: str) -> int:
    """1-based line of a key's assignment: the first after its table's header."""
    for n in range(header_line(lines, table) + 1, len(lines) + 1):
        if re.match(rf"^{re.escape(key)}\s*=", lines[n - 1]):
            return n
    raise AssertionError(f"no line for {key} in {table}")


def with_defaults(schema: type, text: str, examples: dict[str, object] | None = None) -> str:
    """Each key a table leaves to its default written out after the table's header (a
    default of None: the value ``examples`` gives by dotted key)."""
    data = tomllib.loads(text)
    lines = text.splitlines()
    for table, key, _, _, field in reversed(leaves(schema, text)):
        if key not in node(data, table):
            value = field.default if field.default is not None else \
                (examples or {})[dotted(table, key)]
            lines.insert(header_line(lines, table), f"{key} = {value!r}")
    text = "\n".join(lines) + "\n"
    data = tomllib.loads(text)
    for name, value in (examples or {}).items():          # optional values left out
        table, key = tuple(name.split(".")[:-1]), name.split(".")[-1]
        if key not in node(data, table):
            lines.insert(header_line(lines, table), f"{key} = {value!r}")
    return "\n".join(lines) + "\n"


def _toml(v) -> str:
    return "[" + ", ".join(map(_toml, v)) + "]" if isinstance(v, list) else repr(v)


def set_value(text: str, table: tuple, key: str, cell: tuple, line: int, value) -> str:
    """``text`` with that number (on ``line``) replaced by ``value``."""
    new = copy.deepcopy(node(tomllib.loads(text), table)[key])
    if cell:
        target = new
        for i in cell[:-1]:
            target = target[i]
        target[cell[-1]] = value
    else:
        new = value
    lines = text.splitlines()
    lines[line - 1] = f"{key} = {_toml(new)}"
    return "\n".join(lines) + "\n"


def typos_refused(parse, text: str, table: tuple, key: str, cell: tuple, kind) -> None:
    """The contract for one number: a range declared; 1e300, -1e300 and 1000 times the
    example's value each refused as `file:line: `key` reason` on its own line."""
    name = dotted(table, key, cell)
    assert (kind.ge is not None or kind.gt is not None) and \
        (kind.le is not None or kind.lt is not None), f"{name} has no range"
    line = value_line(text.splitlines(), table, key)
    example = node(tomllib.loads(text), (*table, key, *cell))
    integer = isinstance(kind, msgspec.inspect.IntType)
    said = "Expected `int`, got `float`" if integer else "outside the plausible range"
    tries = [(1e300, said), (-1e300, said)]
    if example != 0:
        tries.append((example * 1000, "outside the plausible range"))
    from rpoemu.errors import ConfigError

    for value, reason in tries:
        try:
            parse(set_value(text, table, key, cell, line, value), "the.toml")
        except ConfigError as err:
            assert (err.key, err.line) == (name, line), (value, str(err))
            assert reason in err.reason, (value, str(err))
            assert str(err).startswith(f"the.toml:{line}: `{name}` "), str(err)
        else:
            raise AssertionError(f"{name} = {value!r} was accepted")
