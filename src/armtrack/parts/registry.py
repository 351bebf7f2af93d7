"""Named parts: what ``[controller] type = "…"``, ``[observer]``, ``[plant]``, ``[sensor]`` and
``[actuator]`` of an experiment file (and ``armtrack track --controller/--observer/--plant/
--sensor/--actuator``, a compare file's schemes and scenarios, a sweep's axes) may name.

Each entry is one line, ``"name": "module:Class"``; the class is imported only when used (an
optional extra such as ``armtrack[mujoco]`` is needed only by the runs that name it). The
parameters a file may give are those the class declares in ``PARAMETERS`` with their kinds
(:mod:`armtrack.parts.parameters`): exactly the keyword parameters of its constructor after
``robot`` (or of its ``from_parameters`` when it has one), with the constructor's defaults. A
class that declares none is refused. Values are read and checked by kind before the
constructor sees them; ranges (positive gains, ≥ 0 damping, known discretisations, …) are the
constructor's own checks, and their errors are re-raised with the file's section in front.

Adding a part: write its module (a :class:`~armtrack.parts.controllers.Controller`,
:class:`~armtrack.parts.observers.Observer`, :class:`~armtrack.parts.plants.Plant`, or a sensor
or actuator stage) with its ``PARAMETERS``, then add one line to the table here.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

from armtrack._validation import did_you_mean, with_context
from armtrack.errors import ArmtrackError, ConfigError, UnknownNameError
from armtrack.parts.parameters import GainReader, Kind, Parameter, builder, declared, read


class Registry:
    """Parts of one role (controller, observer, plant, sensor, actuator), by name.

    Args:
        role: ``"controller"``, ``"observer"``, ``"plant"``, ``"sensor"`` or ``"actuator"``:
            the section name in messages.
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

    def declared(self, name: str) -> dict[str, Parameter]:
        """Every parameter ``name``'s class declares (Python-only ones included), in constructor order.

        Raises:
            PartDeclarationError: the class declares no ``PARAMETERS`` or not its constructor's.
        """
        return declared(self.load(name), f"[{self.role}] type = {name!r}")

    def parameters(self, name: str) -> dict[str, Parameter]:
        """The parameters a file may set for ``name`` (the declared ones but Python-only)."""
        return {k: p for k, p in self.declared(name).items() if p.kind is not Kind.PYTHON}

    def check(self, name: str, values: Mapping[str, Any], *, required: bool = True) -> dict[str, Parameter]:
        """Check the keys of a table for ``name`` (no part is built): every key known, and the
        parameters without a default given (unless ``required`` is False). Returns the parameters.

        Raises:
            ConfigError: an unknown key (with the closest name and the valid ones) or a missing one.
        """
        params = self.parameters(name)
        where = f"[{self.role}] ({name})"
        for key in values:
            if key not in params:
                valid = ", ".join(params) or "none"
                raise ConfigError(f"{where}: unknown key '{key}'{did_you_mean(key, params)}; valid keys: {valid}")
        missing = [p for p in params.values() if p.required and p.name not in values]
        if required and missing:
            raise ConfigError(
                f"{where}: needs {', '.join(repr(p.name) for p in missing)} (no default); "
                f"valid keys: {', '.join(params)}"
            )
        return params

    def build(
        self,
        name: str,
        robot: Any,
        values: Mapping[str, Any],
        *,
        gain: GainReader,
        extra: Mapping[str, Any] | None = None,
    ) -> Any:
        """``Class(robot, **values)`` with every value checked against its declared kind first.

        Args:
            name: a registered name.
            robot: the robot the part is built on (the controller's model or the plant).
            values: the file's keys (without ``type``).
            gain: ``gain(param name, value, mass_scaled_allowed)`` → a validated gain.
            extra: keyword arguments set by armtrack itself, passed as they are to a part that
                declares them when the file does not give them (e.g. the loop's ``rate``).

        Raises:
            ConfigError: an unknown key (with the closest name and the valid ones), a value of
                the wrong type, or the constructor's own refusal (prefixed with the section).
        """
        known = self.parameters(name)
        extra = {k: v for k, v in (extra or {}).items() if k in known and k not in values}
        params = self.check(name, {**values, **extra})
        where = f"[{self.role}] ({name})"
        kwargs = {k: read(params[k], v, where, gain) for k, v in values.items()}
        kwargs.update(extra)
        try:
            return builder(self.load(name))(robot, **kwargs)
        except ArmtrackError as exc:
            raise with_context(exc, where) from exc
        except (TypeError, ValueError) as exc:  # a constructor that validates with a built-in
            raise ConfigError(f"{where}: {exc}") from exc


CONTROLLERS = Registry(
    "controller",
    {
        "backstepping": "armtrack.parts.controllers.backstepping:BacksteppingController",
        "computed_torque": "armtrack.parts.controllers.computed_torque:ComputedTorqueController",
        "pd_gravity": "armtrack.parts.controllers.computed_torque:PDGravityController",
        "slotine_li": "armtrack.parts.controllers.slotine_li:SlotineLiController",
        "friction_feedforward": "armtrack.parts.controllers.feedforward:BacksteppingFrictionFeedforward",
        "disturbance_observer": "armtrack.parts.controllers.disturbance_observer:DisturbanceObserverController",
        "integral_backstepping": "armtrack.parts.controllers.integral:IntegralBacksteppingController",
        "adaptive_backstepping": "armtrack.parts.controllers.adaptive:AdaptiveBacksteppingController",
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

SENSORS = Registry("sensor", {"encoder": "armtrack.parts.sensors.encoder:Encoder"})

ACTUATORS = Registry("actuator", {"actuator": "armtrack.parts.actuators.actuator:Actuator"})

#: every registry, by the section it fills
REGISTRIES: dict[str, Registry] = {r.role: r for r in (CONTROLLERS, OBSERVERS, PLANTS, SENSORS, ACTUATORS)}

__all__ = ["ACTUATORS", "CONTROLLERS", "OBSERVERS", "PLANTS", "REGISTRIES", "SENSORS", "Kind", "Parameter", "Registry"]
