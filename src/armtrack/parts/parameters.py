"""The parameters of a part and their kinds, declared by the part itself.

Every registered part (:mod:`armtrack.parts.registry`) states, next to its constructor, which
keyword parameters it takes and how each is written in a file::

    class DirtyDerivativeObserver(Observer):
        PARAMETERS = declare(bandwidth=Kind.GAIN)

        def __init__(self, robot, bandwidth=50.0): ...

The registry reads ``PARAMETERS`` (never the annotation text), checks that it names exactly the
constructor's keyword parameters after ``robot``, and refuses a part that declares none. The
kinds, and what a file (or ``--controller TYPE:key=value``) may write for each:

=====================  ==========================================================================
kind                   accepted value
=====================  ==========================================================================
``GAIN``               a gain matrix ``(nv, nv)``: a number (× I), a per-joint list or ``"a;b"``
                       text (diagonal), a matrix (list of lists); checked SPD when built
``MASS_GAIN``          a ``GAIN`` that may also be ``"mdiag:s"``: s·diag(M(q0)) of the part's model
``BOOL``               true or false
``INT``                a whole number (never a boolean)
``STR``                a string (the part checks it against its choices)
``NUMBER``             one real number
``PER_JOINT``          one real number, or one per joint (a list)
``NUMBERS``            a list of real numbers (the part checks how many)
``PER_JOINT_OR_NAME``  a name (e.g. ``"urdf"``, ``"none"``) or a ``PER_JOINT`` value
``ROWS``               a list of rows, each a list of real numbers (the part checks their meaning)
``PYTHON``             settable from Python only (e.g. a callable); refused in a file
=====================  ==========================================================================

Ranges (a positive bandwidth, a known discretisation, …) stay the constructor's own checks.
"""

from __future__ import annotations

import enum
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from armtrack._validation import number
from armtrack.errors import ConfigError, PartDeclarationError


class Kind(str, enum.Enum):
    """How a parameter is written in a file (see the module table)."""

    GAIN = "gain"
    MASS_GAIN = "mass_gain"
    BOOL = "bool"
    INT = "int"
    STR = "str"
    NUMBER = "number"
    PER_JOINT = "per_joint"
    NUMBERS = "numbers"
    PER_JOINT_OR_NAME = "per_joint_or_name"
    ROWS = "rows"
    PYTHON = "python"

    @property
    def is_gain(self) -> bool:
        return self in (Kind.GAIN, Kind.MASS_GAIN)


@dataclass(frozen=True)
class Parameter:
    """One settable parameter of a part: its name, :class:`Kind` and default."""

    name: str
    kind: Kind
    default: Any

    @property
    def required(self) -> bool:
        return self.default is inspect.Parameter.empty


def declare(**kinds: Kind) -> Mapping[str, Kind]:
    """A part's ``PARAMETERS``: each constructor parameter after ``robot`` and its :class:`Kind`
    (read-only)."""
    return MappingProxyType(dict(kinds))


#: ``gain(parameter name, value, mass_scaled_allowed)`` → a validated gain (built on the part's model)
GainReader = Callable[[str, Any, bool], Any]


def builder(cls: type) -> Callable[..., Any]:
    """What the registry calls with ``(robot, **parameters)``: the class's ``from_parameters``
    when it has one (a stage whose file keys differ from its fields), else the class."""
    return getattr(cls, "from_parameters", cls)


#: the checked declarations, by class (reading a signature costs more than building most parts)
_DECLARED: dict[type, dict[str, Parameter]] = {}


def declared(cls: type, where: str) -> dict[str, Parameter]:
    """The parameters ``cls`` declares in ``PARAMETERS``, in constructor order, with their defaults.

    Raises:
        PartDeclarationError: no ``PARAMETERS``, a kind that is not a :class:`Kind`, or a
            declaration that does not name exactly the constructor's keyword parameters.
    """
    if cls not in _DECLARED:
        _DECLARED[cls] = _declared(cls, where)
    return dict(_DECLARED[cls])


def _declared(cls: type, where: str) -> dict[str, Parameter]:
    kinds = getattr(cls, "PARAMETERS", None)
    name = getattr(cls, "__qualname__", repr(cls))
    if not isinstance(kinds, Mapping):
        raise PartDeclarationError(
            f"{where}: {name} declares no PARAMETERS; a registered part names each constructor parameter "
            "and its kind, e.g. PARAMETERS = declare(bandwidth=Kind.GAIN) (armtrack.parts.parameters)"
        )
    bad = {k: v for k, v in kinds.items() if not isinstance(v, Kind)}
    if bad:
        raise PartDeclarationError(f"{where}: {name}.PARAMETERS has kinds that are not a Kind: {bad}")
    params = _signature(builder(cls), cls is builder(cls))
    names = [p.name for p in params]
    if set(names) != set(kinds):
        missing, extra = sorted(set(names) - set(kinds)), sorted(set(kinds) - set(names))
        raise PartDeclarationError(
            f"{where}: {name}.PARAMETERS must name exactly the constructor's parameters after robot {names}; "
            f"undeclared: {missing or 'none'}, not in the constructor: {extra or 'none'}"
        )
    return {p.name: Parameter(p.name, Kind(kinds[p.name]), p.default) for p in params}


def _signature(fn: Callable[..., Any], is_class: bool) -> list[inspect.Parameter]:
    target = fn.__init__ if is_class else fn
    params = list(inspect.signature(target).parameters.values())[2 if is_class else 1 :]  # (self,) robot
    return [p for p in params if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def read(param: Parameter, value: Any, where: str, gain: GainReader) -> Any:
    """``value`` as written in a file, checked against ``param``'s kind (see the module table).

    Raises:
        ConfigError: a value of the wrong type, naming ``where`` and the parameter.
    """
    key = f"{where} {param.name}"
    kind = param.kind
    if kind.is_gain:
        return gain(param.name, value, kind is Kind.MASS_GAIN)
    if kind is Kind.BOOL:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {type(value).__name__} {value!r}")
        return value
    if kind is Kind.INT:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f"{key}: expected a whole number, got {type(value).__name__} {value!r}")
        return int(value)
    if kind is Kind.STR:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {type(value).__name__} {value!r}")
        return value
    if kind is Kind.PYTHON:
        raise ConfigError(f"{key}: set from Python only (e.g. a callable), not in a file")
    if kind is Kind.NUMBER:
        return number(value, key)
    if kind is Kind.ROWS:
        if not isinstance(value, (list, tuple)) or not all(isinstance(r, (list, tuple)) for r in value):
            raise ConfigError(
                f"{key}: expected a list of rows (lists of numbers), got {type(value).__name__} {value!r}"
            )
        return [[number(x, key) for x in row] for row in value]
    if kind is Kind.PER_JOINT_OR_NAME and isinstance(value, str):
        return value
    if kind is Kind.NUMBERS and not isinstance(value, (list, tuple)):
        raise ConfigError(f"{key}: expected a list of numbers, got {type(value).__name__} {value!r}")
    if isinstance(value, (list, tuple)):
        return np.array([number(x, key) for x in value])
    return number(value, key)


__all__ = ["GainReader", "Kind", "Parameter", "builder", "declare", "declared", "read"]
