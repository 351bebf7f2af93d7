"""Validation at the boundary, one function per idea, each with ``raise``:

* numbers given in Python: :func:`real` (a finite real number, optionally above a bound),
  :func:`integer` (a whole number above a bound), :func:`seed`, :func:`scalar`;
* numbers written in files or on the command line: :func:`decimal` (text read strictly),
  :func:`number` (a number or such text);
* arrays: :func:`vector` (shape and finiteness), :func:`finite`;
* names and files: :func:`did_you_mean`, :func:`locked_joints`, :func:`regular_file`;
* quoting what was received in a message: :func:`short`, :func:`describe`; saying where an
  error happened: :func:`with_context`.

Every refusal says what was received, what was expected and, where it helps, how to fix it.
"""

from __future__ import annotations

import difflib
import math
import numbers
import re
import stat
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from armtrack.errors import ArmtrackError, ArmtrackFileNotFoundError, ConfigError, NonFiniteError, ShapeError

E = TypeVar("E", bound=ArmtrackError)
#: a value as the user gave it (a number, a list, an array, a string, None …), before a check here
#: turns it into what the code needs
UserValue = Any


def vector(x: object, size: int, name: str, *, labels: Sequence[str] | None = None) -> np.ndarray:
    """Return ``x`` as a fresh finite float vector of shape ``(size,)``.

    A scalar is *not* broadcast: a wrong length is an error, so that a 7-vector given to a
    2-joint robot is reported instead of silently truncated.

    Raises:
        ShapeError: ``x`` does not have shape ``(size,)``.
        NonFiniteError: ``x`` contains NaN or inf (the message names the entries).
    """
    try:
        arr = np.array(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric array of shape ({size},); got {x!r}") from exc
    if arr.shape != (size,):
        raise ShapeError(
            f"{name} must have shape ({size},), got shape {arr.shape}; "
            f"pass one value per {'coordinate' if labels is None else 'joint'}"
        )
    finite(arr, name, labels=labels)
    return arr


def per_joint(x: object, size: int, name: str, *, labels: Sequence[str] | None = None) -> np.ndarray:
    """:func:`vector` of ``x`` where one number stands for every joint (broadcast to ``(size,)``)."""
    if isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, bool):
        x = np.full(size, float(x))
    return vector(x, size, name, labels=labels)


def finite(arr: np.ndarray, name: str, *, labels: Sequence[str] | None = None) -> None:
    """Raise :class:`NonFiniteError` if ``arr`` holds NaN or inf, naming the bad entries."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = [int(i) for i in np.flatnonzero(bad)]
        where = [labels[i] for i in idx] if labels is not None and arr.ndim == 1 else idx
        raise NonFiniteError(
            f"{name} contains NaN or inf at {where}: {arr!r}; "
            "check the values you passed (a diverged simulation or an uninitialised array?)"
        )


def scalar(x: UserValue, name: str) -> float:
    """Return ``x`` as a finite float; an array, a string or NaN/inf is refused.

    Raises:
        ShapeError: ``x`` is not a single real number.
        NonFiniteError: ``x`` is NaN or inf.
    """
    if isinstance(x, (str, bytes)) or np.ndim(x) != 0:
        raise ShapeError(f"{name} must be a single number, got {x!r}")
    try:
        value = float(x)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a single number, got {x!r}") from exc
    if not np.isfinite(value):
        raise NonFiniteError(f"{name} must be finite, got {value}")
    return value


#: a decimal number as the URDF, TOML and CSV files mean it: ASCII digits, one optional sign,
#: point and exponent; no digit-group underscores (Python's ``float("0_1") == 1.0``), no
#: full-width or other Unicode digits, no ``nan``/``inf`` words
_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)


def decimal(text: str, where: str) -> float:
    """``text`` (surrounding whitespace allowed) read as one decimal number.

    Raises:
        ConfigError: anything but a plain decimal number (``"0_1"``, ``"５"``, ``"1,5"``,
            ``"nan"``, two numbers), quoting at most the first 32 characters of ``text``.
    """
    stripped = text.strip()
    if is_non_finite_word(stripped):
        raise ConfigError(f"{where}: {short(text)} is not a finite number")
    if not _DECIMAL.fullmatch(stripped):
        raise ConfigError(
            f"{where}: cannot read {short(text)} as a number; write a plain decimal number such as "
            "0.1, -2 or 1.5e-3 (ASCII digits, no '_' separators)"
        )
    value = float(stripped)
    if not math.isfinite(value):  # e.g. 1e999
        raise ConfigError(f"{where}: {short(text)} is not a finite number")
    return value


def is_non_finite_word(text: str) -> bool:
    """Whether ``text`` spells NaN or infinity (``nan``, ``-inf``, ``Infinity`` …)."""
    return text.strip().lower().lstrip("+-") in ("nan", "inf", "infinity")


def short(value: object, limit: int = 32) -> str:
    """``repr(value)`` cut to ``limit`` characters, for quoting user input in a message."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 4]}...{text[-1]}"


def is_bool(value: object) -> bool:
    """Whether ``value`` is a boolean or holds one (``True``, ``np.bool_``, ``[1.0, True]``)."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, (list, tuple)):
        return any(is_bool(v) for v in value)
    return isinstance(value, np.ndarray) and value.dtype == bool


def describe(value: object) -> str:
    """``value`` as a message quotes it: a real number as itself (``-1``, ``0.5``, ``nan``),
    anything else with its type (``str '10'``, ``bool True``, ``ndarray array([1., 2.])``)."""
    if isinstance(value, np.generic) and np.ndim(value) == 0:
        value = value.item()
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return short(value)
    return f"{type(value).__name__} {short(value)}"


def real(
    x: object,
    name: str,
    expected: str | None = None,
    *,
    minimum: float | None = None,
    strict: bool = True,
    allow_inf: bool = False,
) -> float:
    """An argument ``x`` as a float: a real number (Python or numpy, or a 0-d array), not a
    boolean, string or array, not NaN (nor inf unless ``allow_inf``), and ``> minimum``
    (``strict``) or ``≥ minimum`` when a minimum is given.

    ``expected`` describes what the argument means, e.g. ``"a duration in s"`` (default: ``"a
    finite number"`` and the bound).

    Raises:
        ConfigError: naming ``name``, what was received and what was expected.
    """
    bound = "" if minimum is None else f" {'>' if strict else '≥'} {minimum:g}"
    expected = expected or f"a finite number{bound}"
    # a description of the meaning ("a duration in s") is followed by the kind of value it takes
    kind = "" if "number" in expected else " (a number)"
    finite = "," if "finite" in expected else ", a finite number;"
    got = describe(x)
    if is_bool(x) or isinstance(x, (str, bytes)) or np.ndim(x) != 0:  # type: ignore[arg-type]
        raise ConfigError(f"{name} must be {expected}{kind}, got {got}")
    try:
        value = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be {expected} (a real number), got {got}") from None
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ConfigError(f"{name} must be {expected}{finite} got {got}")
    if minimum is not None and not (value > minimum if strict else value >= minimum):
        raise ConfigError(f"{name} must be {expected}, got {got}")
    return value


def integer(
    x: UserValue, name: str, *, minimum: int = 0, expected: str | None = None, whole_floats: bool = True
) -> int:
    """``x`` as an int ``≥ minimum``: a Python or numpy integer, or (``whole_floats``) a whole
    float such as ``5.0``; never a boolean. A file's counts pass ``whole_floats=False`` (TOML
    writes ``5`` for a count, ``5.0`` is a float).

    ``expected`` describes it (default ``"a positive integer"`` or ``"an integer ≥ minimum"``).

    Raises:
        ConfigError: naming ``name``, what was received and what was expected.
    """
    if expected is None:
        expected = "a positive integer" if minimum == 1 else f"an integer ≥ {minimum}"
    kinds = (numbers.Real,) if whole_floats else (numbers.Integral,)
    value: Any = x  # checked as a number below; isinstance narrows x to numbers.Real, which int() does not take
    ok = not is_bool(x) and isinstance(x, kinds) and math.isfinite(value) and int(value) == value and value >= minimum
    if not ok:
        raise ConfigError(f"{name} must be {expected}, got {describe(x)}")
    return int(value)


def seed(x: object, name: str = "seed") -> int:
    """A seed for :func:`numpy.random.default_rng`: an integer ≥ 0."""
    return integer(x, name, minimum=0)


def number(value: object, where: str) -> float:
    """``value`` as a file or a command line gives it (a number, or text of one plain decimal
    number) as a finite float.

    Text is read strictly (:func:`decimal`): ``"0_1"`` or ``"５"`` are refused rather than read
    as Python's ``float`` would (1.0 and 5.0).

    Raises:
        ConfigError: ``"{where}: ..."``, quoting the value.
    """
    if isinstance(value, str):
        x = decimal(value, where)
    elif isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        x = float(value)
    else:
        raise ConfigError(f"{where}: expected a number, got {type(value).__name__} {value!r}")
    if not np.isfinite(x):
        raise ConfigError(f"{where}: {value!r} is not a finite number")
    return x


def did_you_mean(name: object, valid: Iterable[str]) -> str:
    """``" (did you mean 'X'?)"`` for the valid name closest to ``name`` (or one equal to it
    but for case), else ``""``; for the error messages of unknown names."""
    valid = list(valid)
    close = difflib.get_close_matches(str(name), valid, n=1, cutoff=0.6)
    if not close:
        close = [v for v in valid if v.lower() == str(name).lower()]
    return f" (did you mean '{close[0]}'?)" if close else ""


def locked_joints(value: object) -> dict[str, object]:
    """``Robot.from_urdf(locked_joints=...)`` as ``{name: value}``: one name, a sequence of
    names (held at 0) or a mapping name → value (rad or m).

    Raises:
        ConfigError: anything else (a number, a sequence holding non-strings).
    """
    if isinstance(value, str):
        return {value: 0.0}
    if isinstance(value, (Mapping, list, tuple, set, frozenset)):
        bad = [k for k in value if not isinstance(k, str)]
    else:
        raise ConfigError(
            f"locked_joints must be a joint name, a list of joint names or a mapping name -> value (rad or m), "
            f"got {type(value).__name__} {short(value)}"
        )
    if bad:
        raise ConfigError(f"locked_joints: joint names must be strings, got {type(bad[0]).__name__} {short(bad[0])}")
    return dict(value) if isinstance(value, Mapping) else dict.fromkeys(value, 0.0)


def regular_file(path: Path, what: str, max_bytes: int) -> int:
    """Raise unless ``path`` names an existing regular file of at most ``max_bytes`` bytes;
    return its size. Nothing is opened: a device (``/dev/zero``), a FIFO or a folder is
    refused from its ``stat``, before any read could block or never end.

    Raises:
        ArmtrackFileNotFoundError: nothing at ``path``.
        ConfigError: not a regular file, or larger than ``max_bytes``.
    """
    try:
        info = path.stat()
    except FileNotFoundError:
        raise ArmtrackFileNotFoundError(f"{what} {str(path)!r} does not exist; check the path") from None
    except OSError as exc:
        raise ConfigError(f"{what} {str(path)!r} cannot be read: {exc.strerror}") from None
    if stat.S_ISDIR(info.st_mode):
        raise ConfigError(f"{what} {str(path)!r} is a folder; give the file itself")
    if not stat.S_ISREG(info.st_mode):
        raise ConfigError(f"{what} {str(path)!r} is not a regular file (a device, pipe or socket); give a file on disk")
    if info.st_size > max_bytes:
        raise ConfigError(
            f"{what} {str(path)!r} is {info.st_size / 2**20:.1f} MiB; the limit is {max_bytes / 2**20:g} MiB "
            "(is it the right file?)"
        )
    return int(info.st_size)


def with_context(exc: E, where: str) -> E:
    """The same error as ``exc`` (same class, same attributes) with ``"{where}: "`` before its
    message, to re-raise it saying where it happened: ``raise with_context(exc, "exp.toml") from
    exc``. Built without calling the class's constructor, so it works for every error, also one
    whose constructor takes more than the message (:class:`~armtrack.errors.DivergenceError`)."""
    new = type(exc).__new__(type(exc))
    new.__dict__.update(exc.__dict__)
    new.args = (f"{where}: {exc}", *exc.args[1:])
    return new
