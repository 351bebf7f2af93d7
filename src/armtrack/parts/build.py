"""The parts of a closed-loop run described by an experiment file, and how they are built.

Sections (all optional; without them a run is the paper's controller and observer,
backstepping + linear observer, on the arm the URDF describes: the Pinocchio plant with the
damping and friction of its ``<dynamics>`` tags (none on the paper's arm, so its runs are the
paper's), exact measurements, no actuator limits). Every part is built by its registry
(:mod:`armtrack.parts.registry`), its keys read by the kinds the part declares::

    [controller]    type = "backstepping" | "computed_torque" | "pd_gravity" | …  (armtrack.parts.registry)
                    and that controller's parameters, e.g. Lambda1 = 2.0, K1 = "mdiag:30"
    [observer]      type = "linear" | "dirty_derivative" | "model_based" | …, and its parameters
    [plant]         type = "pinocchio" (default) | "ideal" | "mujoco"; ideal: the rigid body of
                    eq. (1) alone, no key; pinocchio and mujoco: damping (N·m·s/rad; N·s/m), friction (N·m; N),
                    armature (kg·m²; kg): one number or one per joint (the second unit: a prismatic
                    joint); pinocchio: friction_velocity (rad/s), disturbance (constant N·m);
                    mujoco: integrator, contacts, …
    [sensor]        type = "encoder" (default); bits | counts_per_rev (per revolution; over the
                    travel of a prismatic joint) | resolution (rad, m); noise (rad, m, standard
                    deviation); delay (samples); seed
    [actuator]      type = "actuator" (default); limits = "urdf" | "none" | N·m (N) one or per
                    joint; rate_limit (N·m/s, N/s); delay (samples)
    [model]         the controller's and observer's model of the arm: inertia_scale (one number
                    or per joint, e.g. 1.2 for a 20 % heavier model), a second robot
                    (example = … | urdf = …, with lock, package_dirs, srdf as in [robot]), or
                    identified = "DIR": the folder of ``armtrack identify`` (its URDF, rotor
                    inertias, and its damping and friction fed forward on q̇_d)

The ``[gains]`` section of the paper's gains keeps its meaning: Λ1 and K1 go to the
backstepping controller, L_d to the linear observer (giving the same gain in both places is
an error). Sensors and actuators act in the sampled loop only (continuous mode refuses them).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from armtrack._validation import did_you_mean, number
from armtrack.errors import ArmtrackError, ConfigError
from armtrack.models.units import JointUnits
from armtrack.parts.registry import ACTUATORS, CONTROLLERS, OBSERVERS, PLANTS, REGISTRIES, SENSORS, Registry
from armtrack.robot import Robot

#: the sections this module reads, and the keys of the fixed ones
SECTION_NAMES = ("controller", "observer", "plant", "sensor", "actuator", "model")
MODEL_KEYS = ("inertia_scale", "identified", "example", "urdf", "srdf", "package_dirs", "lock", "name")
#: the [gains] entries each default component takes
LEGACY_GAINS = {"controller": ("backstepping", ("Lambda1", "K1")), "observer": ("linear", ("L_d",))}
DEFAULT_TYPES = {
    "controller": "backstepping",
    "observer": "linear",
    "plant": "pinocchio",
    "sensor": "encoder",
    "actuator": "actuator",
}
#: the plants that read damping and friction from the URDF's <dynamics> unless given
URDF_DYNAMICS_PLANTS = ("pinocchio", "mujoco")

GainResolver = Callable[[str, Any, bool], Any]


@dataclass(frozen=True)
class Components:
    """The six tables as written (each a mapping; empty = the default part)."""

    controller: Mapping[str, Any] = field(default_factory=dict)
    observer: Mapping[str, Any] = field(default_factory=dict)
    plant: Mapping[str, Any] = field(default_factory=dict)
    sensor: Mapping[str, Any] = field(default_factory=dict)
    actuator: Mapping[str, Any] = field(default_factory=dict)
    model: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in SECTION_NAMES:
            table = getattr(self, name)
            if not isinstance(table, Mapping):
                raise ConfigError(f"[{name}] must be a table, got {type(table).__name__} {table!r}")
            object.__setattr__(self, name, dict(table))
        _check_keys(self.model, MODEL_KEYS, "[model]")
        for role, registry in REGISTRIES.items():
            registry.check_name(self.type_of(role))

    def type_of(self, role: str) -> str:
        """The ``type`` of ``[controller]``, ``[observer]``, ``[plant]``, ``[sensor]`` or
        ``[actuator]`` (or its default)."""
        value = getattr(self, role).get("type", DEFAULT_TYPES[role])
        if not isinstance(value, str):
            raise ConfigError(f"[{role}] type: expected a string, got {type(value).__name__} {value!r}")
        return value

    def params(self, role: str) -> dict[str, Any]:
        return {k: v for k, v in getattr(self, role).items() if k != "type"}

    # ------------------------------------------------------------------ building
    def build_model(self, robot: Robot, load_robot: Callable[[Mapping, Path], Robot], base: Path) -> Robot:
        """The controller's model: ``robot`` itself, scaled, identified or a second robot with the same joints."""
        table = self.model
        if not table:
            return robot
        if "identified" in table:
            return self.identified(robot, base).robot
        if "inertia_scale" in table:
            others = [k for k in table if k != "inertia_scale"]
            if others:
                raise ConfigError(
                    f"[model] inertia_scale scales the plant's robot; it cannot be combined with {others}"
                )
            scale = table["inertia_scale"]
            where = "[model] inertia_scale"
            scale = [number(x, where) for x in scale] if isinstance(scale, list) else number(scale, where)
            try:
                return robot.with_scaled_inertia(scale)
            except ArmtrackError as exc:
                raise ConfigError(f"{where}: {exc}") from exc
        model = load_robot(table, base)
        if model.joint_names != robot.joint_names:
            raise ConfigError(
                f"[model] the controller's robot moves {list(model.joint_names)}, the plant {list(robot.joint_names)}; "
                "they must have the same joints in the same order (lock the same joints in both)"
            )
        return model

    def identified(self, robot: Robot, base: Path) -> Any:
        """``[model] identified = "DIR"`` read (:func:`~armtrack.parts.identified.load_identified`),
        its joints checked against the plant's ``robot``; None without that key."""
        from armtrack.parts.identified import load_identified

        folder = self.model.get("identified")
        if folder is None:
            return None
        others = [k for k in self.model if k != "identified"]
        if others or not isinstance(folder, str):
            raise ConfigError(
                f'[model] identified = "DIR" (a folder written by armtrack identify) stands alone; got '
                f"{folder!r}{f' with {others}' if others else ''}"
            )
        path = Path(folder).expanduser()
        ident = load_identified(path if path.is_absolute() else base / path)
        if ident.robot.joint_names != robot.joint_names:
            raise ConfigError(
                f"[model] identified: {folder} moves {list(ident.robot.joint_names)}, the plant "
                f"{list(robot.joint_names)}; identify the arm with the same locked joints"
            )
        return ident

    def build_controller(self, model: Robot, gains: Mapping[str, Any], gain: GainResolver, extra: Mapping) -> Any:
        """The controller, built on the controller's model ``model``; ``extra`` as for the observer."""
        return self._build("controller", CONTROLLERS, model, gains, gain, extra)

    def build_observer(self, model: Robot, gains: Mapping[str, Any], gain: GainResolver, extra: Mapping) -> Any:
        """The observer, built on ``model``. ``extra``: settings of the run a constructor may take
        (``rate``, the loop's sampling rate in Hz; ``discretization`` of [simulation]), passed
        to it when it has a parameter of that name the section does not set."""
        return self._build("observer", OBSERVERS, model, gains, gain, extra)

    def build_plant(self, robot: Robot, gain: GainResolver) -> Any:
        """The plant (default :class:`~armtrack.parts.plants.PinocchioPlant` with the URDF's effects)."""
        return PLANTS.build(self.type_of("plant"), robot, self.params("plant"), gain=gain)

    def urdf_effects_note(self, robot: Robot) -> str | None:
        """One line naming the damping and Coulomb friction the plant takes from the URDF's
        ``<dynamics damping friction>`` (``model.damping``, ``model.friction``, ``(nv,)``), or
        None when they are zero, given in ``[plant]``, or not read (``type = "ideal"``)."""
        if self.type_of("plant") not in URDF_DYNAMICS_PLANTS:
            return None
        given = self.params("plant")
        units = JointUnits.of(robot)
        read = []
        for key, quantity in (("damping", "damping"), ("friction", "effort")):
            values = getattr(robot.model, key)
            if key in given or not any(values):
                continue
            per_joint = ", ".join(
                f"{name} {units.value(float(x), j, quantity, '.3g')}"
                for j, (name, x) in enumerate(zip(robot.joint_names, values, strict=True))
                if x
            )
            read.append(f"{key} {per_joint}")
        if not read:
            return None
        return (
            f"plant: the URDF's <dynamics> gives {'; '.join(read)} (simulated, as in MuJoCo or Gazebo); "
            '--plant ideal ([plant] type = "ideal") for the rigid body alone'
        )

    def build_sensor(self, robot: Robot) -> Any:
        """The sensor stage (default :class:`~armtrack.parts.sensors.encoder.Encoder`) for
        ``robot``'s joints, or None without a [sensor] section."""
        return self._stage("sensor", SENSORS, robot)

    def build_actuator(self, robot: Robot) -> Any:
        """The actuator stage (default :class:`~armtrack.parts.actuators.actuator.Actuator`) for
        ``robot``'s joints, or None without an [actuator] section."""
        return self._stage("actuator", ACTUATORS, robot)

    def _stage(self, role: str, registry: Registry, robot: Robot) -> Any:
        if not getattr(self, role):
            return None
        return registry.build(self.type_of(role), robot, self.params(role), gain=_no_gain(role))

    def check(self) -> None:
        """Check every table's keys against its part's declared parameters (nothing is built).

        Raises:
            ConfigError: an unknown key, with the closest name and the valid ones.
        """
        for role, registry in REGISTRIES.items():
            if role in ("sensor", "actuator") and not getattr(self, role):
                continue
            registry.check(self.type_of(role), self.params(role), required=False)

    def _build(self, role: str, registry: Registry, model: Robot, gains: Mapping, gain: GainResolver, extra=None):
        kind, values = self.type_of(role), self.params(role)
        default_kind, legacy = LEGACY_GAINS[role]
        for name in legacy:
            if name not in gains:
                continue
            if kind != default_kind:
                raise ConfigError(
                    f"[gains] {name} is a gain of the {default_kind} {role}, but [{role}] type = {kind!r}; "
                    f"give that {role}'s parameters in [{role}] ({', '.join(registry.parameters(kind))})"
                )
            if name in values:
                raise ConfigError(f"gain {name} is given twice, in [gains] and in [{role}]; keep one")
            values[name] = gains[name]
        return registry.build(kind, model, values, gain=gain, extra=extra)

    def describe(self) -> dict[str, Any]:
        """The tables with their defaults named, for summary.json."""
        out: dict[str, Any] = {role: {"type": self.type_of(role), **self.params(role)} for role in DEFAULT_TYPES}
        out.update(
            sensor=dict(self.sensor) or None, actuator=dict(self.actuator) or None, model=dict(self.model) or None
        )
        return out


def _check_keys(table: Mapping[str, Any], valid: tuple[str, ...], where: str) -> None:
    for key in table:
        if key not in valid:
            raise ConfigError(f"{where}: unknown key '{key}'{did_you_mean(key, valid)}; valid keys: {', '.join(valid)}")


def _no_gain(role: str) -> GainResolver:
    def gain(name: str, value: Any, mass_scaled: bool) -> Any:
        raise ConfigError(f"[{role}] {name}: a {role} stage takes no gains")

    return gain


__all__ = ["DEFAULT_TYPES", "SECTION_NAMES", "URDF_DYNAMICS_PLANTS", "Components"]
