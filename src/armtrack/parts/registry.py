"""Named components: what ``[controller] type = "…"``, ``[observer] type = "…"`` and
``[plant] type = "…"`` of an experiment file (and ``armtrack track --controller/--observer/
--plant``) may name.

Each entry is one line, ``"name": "module:Class"``; the class is imported only when used (an
optional extra such as ``armtrack[mujoco]`` is needed only by the runs that name it). The
parameters a file may give are the keyword parameters of the class's constructor after
``robot``; their annotations say how a value is read and checked before the constructor sees
it:

=====================================  ==============================================
annotation mentions                    accepted value
=====================================  ==============================================
``Gain``                               a gain: number (× I), per-joint list or ``"a;b"``
                                       text, matrix (list of lists), ``"mdiag:s"`` for
                                       the gains in ``MASS_SCALED_GAINS`` (K1 by default)
``bool`` / ``int`` / ``str``           that type (an ``int`` never a boolean)
``float``                              a number
anything else numeric (``object``,     a number or one number per joint
``Sequence[float]``, …)
only ``Callable``                      not settable from a file (Python only)
=====================================  ==============================================

Ranges (positive gains, ≥ 0 damping, known discretisations, …) are the constructor's own
checks; their errors are re-raised with the file's section in front.

Adding a component: write its module (a :class:`~armtrack.parts.controllers.Controller`,
:class:`~armtrack.parts.observers.Observer` or :class:`~armtrack.parts.plants.Plant` whose constructor takes
``robot`` first and keyword parameters after it), then add one line to the table here.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from armtrack._validation import did_you_mean, number, with_context
from armtrack.errors import ArmtrackError, ConfigError, UnknownNameError

#: value kinds of a constructor parameter, read from its annotation (see the module docstring)
KINDS = ("gain", "bool", "int", "str", "number", "numeric", "python")


@dataclass(frozen=True)
class Parameter:
    """One settable parameter of a component: its name, kind (:data:`KINDS`) and default."""

    name: str
    kind: str
    default: Any

    @property
    def required(self) -> bool:
        return self.default is inspect.Parameter.empty


class Registry:
    """Components of one role (controller, observer, plant), by name.

    Args:
        role: ``"controller"``, ``"observer"`` or ``"plant"``: the section name in messages.
        entries: name → ``"module:Class"``.
    """

    def __init__(self, role: str, entries: Mapping[str, str]) -> None:
        self.role = role
        self._entries = dict(entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def check_name(self, name: object) -> str:
        """``name`` if registered; else :class:`UnknownNameError` with the closest and all names."""
        if not isinstance(name, str) or name not in self._entries:
            raise UnknownNameError(
                f"[{self.role}] type: unknown {self.role} {name!r}{did_you_mean(name, self._entries)}; "
                f"valid types: {', '.join(self._entries)}"
            )
        return name

    def load(self, name: str) -> type:
        """The class registered as ``name`` (imported now)."""
        module, _, attr = self._entries[self.check_name(name)].partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except ImportError as exc:
            raise ConfigError(
                f"[{self.role}] type = {name!r} needs a package that is not installed ({exc.name}); "
                f"install the matching extra, e.g. pip install 'armtrack[{name}]'"
            ) from exc

    def parameters(self, name: str) -> dict[str, Parameter]:
        """The parameters a file may set for ``name``, in constructor order."""
        signature = inspect.signature(self.load(name).__init__)
        params = list(signature.parameters.values())[2:]  # self, robot
        out = {}
        for p in params:
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            kind = _kind(p.annotation)
            if kind != "python":
                out[p.name] = Parameter(p.name, kind, p.default)
        return out

    def build(
        self,
        name: str,
        robot: Any,
        values: Mapping[str, Any],
        *,
        gain: Callable[[str, Any, bool], Any],
        extra: Mapping[str, Any] | None = None,
    ) -> Any:
        """``Class(robot, **values)`` with every value checked against its parameter first.

        Args:
            name: a registered name.
            robot: the robot the component is built on (the controller's model or the plant).
            values: the file's keys (without ``type``).
            gain: ``gain(param name, value, mass_scaled_allowed)`` → a validated gain.
            extra: keyword arguments set by armtrack itself when the constructor takes them and
                the file does not give them (e.g. the loop's ``rate``), passed as they are.

        Raises:
            ConfigError: an unknown key (with the closest name and the valid ones), a value of
                the wrong type, or the constructor's own refusal (prefixed with the section).
        """
        cls = self.load(name)
        params = self.parameters(name)
        where = f"[{self.role}] ({name})"
        for key in values:
            if key not in params:
                valid = ", ".join(params) or "none"
                raise ConfigError(f"{where}: unknown key '{key}'{did_you_mean(key, params)}; valid keys: {valid}")
        missing = [p for p in params.values() if p.required and p.name not in values and p.name not in (extra or {})]
        if missing:
            raise ConfigError(
                f"{where}: needs {', '.join(repr(p.name) for p in missing)} (no default); "
                f"valid keys: {', '.join(params)}"
            )
        mass_scaled = getattr(cls, "MASS_SCALED_GAINS", ("K1",))
        kwargs = {k: _read(params[k], v, where, gain, k in mass_scaled) for k, v in values.items()}
        kwargs.update(extra or {})
        try:
            return cls(robot, **kwargs)
        except ArmtrackError as exc:
            raise with_context(exc, where) from exc
        except (TypeError, ValueError) as exc:  # a constructor that validates with a built-in
            raise ConfigError(f"{where}: {exc}") from exc


def _kind(annotation: object) -> str:
    text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))
    if annotation is inspect.Parameter.empty:
        return "numeric"
    parts = {s.strip() for s in str(text).replace("|", ",").split(",")}
    if "Gain" in text:
        return "gain"
    for simple in ("bool", "int", "str", "float"):
        if parts <= {simple, "None"}:
            return "number" if simple == "float" else simple
    if "Callable" in text or "Fn" in text:
        return "python"
    return "numeric"


def _read(param: Parameter, value: Any, where: str, gain: Callable, mass_scaled: bool) -> Any:
    key = f"{where} {param.name}"
    if param.kind == "gain":
        return gain(param.name, value, mass_scaled)
    if param.kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {type(value).__name__} {value!r}")
        return value
    if param.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected a whole number, got {type(value).__name__} {value!r}")
        return value
    if param.kind == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {type(value).__name__} {value!r}")
        return value
    if param.kind == "number":
        return number(value, key)
    if isinstance(value, list):
        return np.array([number(x, key) for x in value])
    return number(value, key)


CONTROLLERS = Registry(
    "controller",
    {
        "backstepping": "armtrack.parts.controllers.backstepping:BacksteppingController",
        "computed_torque": "armtrack.parts.controllers.computed_torque:ComputedTorqueController",
        "pd_gravity": "armtrack.parts.controllers.computed_torque:PDGravityController",
        "slotine_li": "armtrack.parts.controllers.slotine_li:SlotineLiController",
    },
)

OBSERVERS = Registry(
    "observer",
    {
        "linear": "armtrack.parts.observers.linear:LinearVelocityObserver",
        "dirty_derivative": "armtrack.parts.observers.dirty_derivative:DirtyDerivativeObserver",
        "model_based": "armtrack.parts.observers.model_based:ModelBasedObserver",
        "backward_difference": "armtrack.parts.observers.backward_difference:BackwardDifferenceObserver",
        "kalman": "armtrack.parts.observers.kalman:KalmanVelocityObserver",
        "high_gain": "armtrack.parts.observers.high_gain:HighGainObserver",
        "true_velocity": "armtrack.parts.observers.true_velocity:TrueVelocity",
    },
)

PLANTS = Registry(
    "plant",
    {
        "pinocchio": "armtrack.parts.plants.pinocchio:PinocchioPlant",
        "ideal": "armtrack.parts.plants.pinocchio:IdealPlant",
        "mujoco": "armtrack.parts.plants.mujoco:MujocoPlant",
    },
)

__all__ = ["CONTROLLERS", "KINDS", "OBSERVERS", "PLANTS", "Parameter", "Registry"]
