"""Reading a URDF's text exactly as Pinocchio's parser (urdfdom on TinyXML2) will read it.

Python's XML parser and urdfdom disagree on three things, and each disagreement would let a
file pass the lint with one set of numbers and load in Pinocchio with another:

- Document type declarations: expat expands ``<!ENTITY m "5.0">`` and ``&m;``; TinyXML2 does
  not. Any ``<!DOCTYPE`` is refused.
- Attribute whitespace: expat turns a tab or newline inside an attribute value into a space
  (XML's attribute-value normalisation); TinyXML2 keeps it, and urdfdom then fails to read
  the number and drops the element. Tabs, carriage returns and newlines inside attribute
  values are refused, naming the element and the attribute.
- Numbers: Python's ``float`` reads ``"5_0"``, ``"５"`` (full-width digit), ``"inf"`` and
  ``"5.0 "``; urdfdom reads a C++ ``double`` from a classic-locale stream and requires it to
  end the text. :func:`parse_number` accepts only what both read identically: optional
  leading white space, an ASCII decimal number, nothing after it.

The text returned by :func:`read_urdf_source` is the one handed to Pinocchio (as a string),
so the file is read once and the lint and the model see the same bytes.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
import xml.parsers.expat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armtrack.errors import ArmtrackFileNotFoundError, URDFParseError

#: largest URDF file read, bytes (a URDF of 10⁴ links is ~10 MB)
MAX_URDF_BYTES = 64 * 1024 * 1024

#: a number urdfdom's ``strToDouble`` reads fully: ASCII digits, optional sign, point, exponent
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_COUNT = {3: "three", 4: "four"}
_LEADING_SPACE = " \t\n\r\f\v"
_HIDDEN = re.compile(r"<!--.*?-->|<!\[CDATA\[.*?\]\]>|<\?.*?\?>", re.S)
_TAG = re.compile(r"<([A-Za-z_][\w:.-]*)([^>]*)>")
_ATTR = re.compile(r"([^\s=/]+)\s*=\s*(\"[^\"]*\"|'[^']*')")


@dataclass(frozen=True)
class UrdfSource:
    """A URDF file's text and its parsed XML tree (``root`` is the ``<robot>`` element)."""

    path: Path
    text: str
    root: ET.Element


def read_urdf_source(path: str | Path) -> UrdfSource:
    """Read and parse a URDF file, refusing what Python and urdfdom would read differently.

    Raises:
        ArmtrackFileNotFoundError: ``path`` is not an existing regular file.
        URDFParseError: the file is too large, not UTF-8, not well-formed XML, has a DTD or
            entity, a tab or newline inside an attribute value, or no ``<robot>`` root.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise ArmtrackFileNotFoundError(
            f"URDF file not found: {path} (resolved to {path.resolve()}); "
            "check the path, or use Robot.from_example(name) for example-robot-data robots"
        )
    size = path.stat().st_size
    if size > MAX_URDF_BYTES:
        raise URDFParseError(f"{path} is {size / 1e6:.0f} MB; a URDF above {MAX_URDF_BYTES / 1e6:.0f} MB is refused")
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise URDFParseError(
            f"{path} is not UTF-8 text (byte {exc.start} is {data[exc.start : exc.start + 1]!r}); "
            "Pinocchio's parser reads UTF-8 only: save the file as UTF-8"
        ) from None
    refuse_dtd(path, text)
    _refuse_raw_whitespace(path, text)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise URDFParseError(
            f"{path} is not well-formed XML (line {line}, column {col}): {exc}; "
            "fix the file (an unclosed tag or a stray character?)"
        ) from exc
    if root.tag != "robot":
        raise URDFParseError(f"{path}: the root element is <{root.tag}>, a URDF needs <robot>")
    return UrdfSource(path=path, text=text, root=root)


def refuse_dtd(path: Path, text: str) -> None:
    """Refuse document type declarations and entity declarations (expat would expand them)."""

    def refuse(*_: object) -> None:
        raise URDFParseError(
            f"{path}: the file has a <!DOCTYPE> (document type declaration) at line {parser.CurrentLineNumber}; "
            "Pinocchio's parser ignores DTDs and their entities, so the numbers would differ from what "
            "you wrote. Remove the <!DOCTYPE ...> and write the values out"
        )

    parser = xml.parsers.expat.ParserCreate()
    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    try:
        parser.Parse(text, True)
    except xml.parsers.expat.ExpatError:
        return  # not well-formed: ElementTree reports it with line and column


def _refuse_raw_whitespace(path: Path, text: str) -> None:
    """Refuse a literal tab, carriage return or newline inside an attribute value."""
    visible = _HIDDEN.sub(lambda m: " " * len(m.group(0)), text)
    for tag in _TAG.finditer(visible):
        for attr in _ATTR.finditer(tag.group(2)):
            value = attr.group(2)[1:-1]
            bad = next((c for c in value if c in "\t\r\n"), None)
            if bad is not None:
                kind = {"\t": "tab", "\r": "carriage return", "\n": "newline"}[bad]
                line = text.count("\n", 0, tag.start()) + 1
                raise URDFParseError(
                    f"{path}: line {line}: <{tag.group(1)}> has {attr.group(1)}={value!r}, which holds a "
                    f"{kind} character; Pinocchio's "
                    "parser keeps it and then fails to read the value. Separate numbers with spaces only"
                )


def parse_number(text: str) -> float | None:
    """The number urdfdom reads from ``text``, or None if urdfdom (or Python) would not read it.

    Accepted: optional leading white space, then ``[+-]digits[.digits][e[+-]digits]`` in ASCII
    digits, then nothing. Refused: trailing white space, ``_`` separators, non-ASCII digits,
    ``nan``/``inf``, hexadecimal, a decimal comma, and values that overflow a double.
    """
    body = text.lstrip(_LEADING_SPACE)
    if not _NUMBER.fullmatch(body):
        return None
    value = float(body)
    return value if np.isfinite(value) else None


def number(el: ET.Element, attr: str, path: Path, where: str, default: float | None = None) -> float:
    """The finite number in attribute ``attr`` of ``el``; ``default`` when absent (None: required)."""
    text = el.get(attr)
    if text is None:
        if default is None:
            raise URDFParseError(f'{path}: {where} lacks the attribute {attr}="..."; add it (SI units)')
        return default
    value = parse_number(text)
    if value is None:
        raise URDFParseError(
            f"{path}: {where} has {attr}={text!r}, which is not a finite number as Pinocchio's parser reads it "
            '(one plain decimal number in ASCII digits, e.g. "5.0" or "1e-3", with nothing after it); fix the value'
        )
    return value


def child(el: ET.Element, tag: str, path: Path, where: str) -> ET.Element:
    """The first ``<tag>`` element inside ``el`` (refused, naming ``where``, when there is none)."""
    found = el.find(tag)
    if found is None:
        raise URDFParseError(f"{path}: {where} has no <{tag}>; add it")
    return found


def attribute(el: ET.Element, name: str, path: Path, where: str) -> str:
    """The text of attribute ``name`` of ``el`` (refused, naming ``where``, when it is absent)."""
    value = el.get(name)
    if value is None:
        raise URDFParseError(f'{path}: {where} lacks the attribute {name}="..."; add it')
    return value


def vector(el: ET.Element | None, attr: str, path: Path, where: str, size: int = 3) -> np.ndarray | None:
    """The ``size`` finite numbers of attribute ``attr`` (``xyz``, ``rpy``, ``rgba``…), or None
    when absent. urdfdom splits on spaces only and skips empty pieces."""
    if el is None or el.get(attr) is None:
        return None
    text = el.get(attr, "")
    values = [parse_number(piece) for piece in text.split(" ") if piece]
    if len(values) != size or any(v is None for v in values):
        raise URDFParseError(
            f"{path}: {where} has {attr}={text!r}; it must be {_COUNT.get(size, size)} finite numbers "
            "separated by spaces"
        )
    return np.array(values, dtype=float)


__all__ = ["MAX_URDF_BYTES", "UrdfSource", "attribute", "child", "number", "parse_number", "read_urdf_source", "vector"]
