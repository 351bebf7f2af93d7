"""The one reader of every TOML file armtrack reads: experiment (``run``, ``drive``), sweep,
compare and scenario files.

:func:`read_toml` refuses, before ``tomllib`` parses anything and with the file's name and
the fix:

* a missing path, a folder, a device, pipe or socket (from its ``stat``, nothing opened);
* a file larger than :data:`MAX_TOML_BYTES` (1 MiB; armtrack's own files are a few kB);
* bytes that are not UTF-8 (a byte-order mark is accepted), naming the line and byte;
* tables, arrays, inline tables and dotted keys nested deeper than :data:`MAX_TOML_DEPTH`
  levels. ``tomllib`` recurses on nested arrays and inline tables (``RecursionError`` at
  about a thousand levels) and keeps a key path per level of a dotted key (memory quadratic
  in its length: ``a.a.a…`` 100 000 deep exhausts the machine), so the depth is measured on
  the text by :func:`nesting_depth`, one pass of a regular expression over it;
* text that is not valid TOML, with ``tomllib``'s line and column.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import armtrack._validation as _validation
from armtrack.errors import ArmtrackFileNotFoundError, ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: the largest TOML file read (bytes)
MAX_TOML_BYTES = 2**20
#: the deepest nesting of tables, arrays and key parts accepted (armtrack's files use 4)
MAX_TOML_DEPTH = 32

#: strings (all four kinds) and comments as whole tokens, else one structural character
_TOKEN = re.compile(
    r'"""(?:[^\\]|\\.)*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|[\[\]{}.=,\n]'
)


def nesting_depth(text: str, limit: int = MAX_TOML_DEPTH) -> tuple[int, int]:
    """``(depth, line)``: the deepest nesting in ``text`` and the line where it is first
    reached, or where it first passes ``limit`` (then the scan stops there).

    A level is an open array ``[`` or inline table ``{``, a table header's bracket, or a part of
    a dotted key (``a.b.c = 1`` is three levels, inside whatever encloses it). Dots inside
    strings and in values (``1.5``) are not key parts.
    """
    stack: list[str] = []
    key_parts, in_key, deepest, where, line = 1, True, 0, 1, 1
    for match in _TOKEN.finditer(text):
        token = match.group(0)
        if token == "\n":
            line += 1
            if not stack:
                key_parts, in_key = 1, True
            continue
        line += token.count("\n")
        if token in "[{":
            stack.append(token)
            in_key = token == "{" or (len(stack) == 1 and in_key)  # a header's name is a key
            key_parts = 1
        elif token in "]}":
            if stack:
                stack.pop()
            in_key = False
        elif token == "." and in_key:
            key_parts += 1
        elif token == "=":
            in_key = False
        elif token == "," and stack and stack[-1] == "{":
            in_key, key_parts = True, 1
        depth = len(stack) + key_parts
        if depth > deepest:
            deepest, where = depth, line
            if deepest > limit:
                break
    return deepest, where


def read_toml(path: str | Path, what: str = "experiment file", *, max_bytes: int = MAX_TOML_BYTES) -> dict[str, Any]:
    """The tables of the TOML file at ``path``; ``what`` names it in messages (``"sweep file"``).

    Raises:
        ArmtrackFileNotFoundError: nothing at ``path``.
        ConfigError: a folder, a device, larger than ``max_bytes``, not UTF-8, nested deeper
            than :data:`MAX_TOML_DEPTH`, or not valid TOML (see the module docstring).
    """
    path = Path(path).expanduser()
    if path.is_dir():
        raise ConfigError(f"{path} is a folder; give the {what} itself, e.g. {path / 'experiment.toml'}")
    if not path.exists():
        raise ArmtrackFileNotFoundError(f"{what} not found: {path} (resolved to {path.resolve()}); check the path")
    _validation.regular_file(path, what, max_bytes)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ConfigError(
            f"{path}: not a text file in UTF-8 (byte {exc.start} cannot be decoded), on line {line}; armtrack reads "
            f"every {what} as TOML text in UTF-8: save it as UTF-8"
        ) from None
    depth, line = nesting_depth(text)
    if depth > MAX_TOML_DEPTH:
        raise ConfigError(
            f"{path}: tables, arrays or dotted keys nested more than {MAX_TOML_DEPTH} levels deep (line {line}); "
            f"a {what} needs a few levels: flatten the nesting"
        )
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        unquoted = str(exc).startswith("Invalid value")
        hint = ' (text values need double quotes, e.g. family = "paper2")' if unquoted else ""
        raise ConfigError(f"{path}: not a valid TOML file: {exc}{hint}") from exc
    except RecursionError:  # pragma: no cover - the depth scan refuses such files first
        raise ConfigError(f"{path}: nested too deeply for the TOML reader; flatten the nesting") from None


__all__ = ["MAX_TOML_BYTES", "MAX_TOML_DEPTH", "nesting_depth", "read_toml", "tomllib"]
