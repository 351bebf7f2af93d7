"""argparse types of the ``armtrack`` options: numbers read strictly, paths with ``~`` expanded."""

from __future__ import annotations

import argparse
from pathlib import Path

from armtrack._validation import decimal
from armtrack.errors import ConfigError


def number(text: str) -> float:
    """A finite decimal number (``1_0``, ``５``, ``nan``, ``inf`` are refused, unlike ``float``)."""
    try:
        return decimal(text, "value")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("value: ")) from None


def path(text: str) -> Path:
    """A path with a leading ``~`` expanded (as the shell would, also when it was quoted)."""
    return Path(text).expanduser()
