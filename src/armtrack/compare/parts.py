"""The parts of one comparison run, built from the scheme's and the scenario's tables by the
registry (:class:`~armtrack.parts.build.Components`), as an experiment file's are.

For robot case c, scheme S at bandwidth ω and scenario X: S's controller and observer tables
(ω set by S's rules), X's plant, sensor and model tables, and the actuator table of X and S
together (the lower torque limit per joint wins, as two saturations in a row would); values
written relative to the arm (:mod:`armtrack.compare.notation`) take c's values first. The
controller and observer are built on the controller's model (X's ``[model]``, else the
plant's robot), and get the loop's ``rate`` when they take one.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armtrack.compare import notation
from armtrack.compare.robots import RobotCase
from armtrack.compare.scenarios import Scenario
from armtrack.compare.schemes import Scheme
from armtrack.errors import ConfigError
from armtrack.gains import Gain
from armtrack.parts.build import Components

#: the most RK4 substeps per period a plant with friction is given
MOST_SUBSTEPS = 16


@dataclass(frozen=True)
class RunParts:
    """The built parts of a run: ``model`` the controller's robot; ``plant`` the scenario's
    (:class:`~armtrack.parts.plants.IdealPlant`, the rigid body of eq. (1), when it has no
    ``[plant]`` table); ``sensor``, ``actuator`` None when the scenario has none; ``substeps``
    the plant's RK4 steps per period (sampled mode); ``limits`` the drives' τ_max ``(nv,)`` (N·m) or None."""

    model: Any
    controller: Any
    observer: Any
    plant: Any
    sensor: Any
    actuator: Any
    substeps: int
    limits: np.ndarray | None

    def stages(self) -> dict[str, Any]:
        """The ``simulate`` keywords of the plant, sensor and actuator stages."""
        names = ("plant", "sensor", "actuator")
        out = {k: getattr(self, k) for k in names if getattr(self, k) is not None}
        return {**out, "substeps": self.substeps} if self.plant is not None else out


def components(
    case: RobotCase, scheme: Scheme, scenario: Scenario, w: float, plant: Mapping[str, Any] | None = None
) -> tuple[Components, Any]:
    """The six tables of the run, with the arm-relative values of ``case`` (the observer's
    ``"encoder_variance"`` too, from the scenario's sensor built on ``case.robot``), and that
    sensor (None without one)."""
    where = f"{case.name} × {scheme.name} × {scenario.name}:"
    tables = scheme.tables(w)
    plant_table = {**scenario.plant, **(plant or {})}
    sensor = notation.resolve(scenario.sensor, case, f"{where} [sensor]")
    built = Components(sensor=sensor).build_sensor(case.robot)

    def variance() -> np.ndarray | None:
        if built is None:
            return None
        if not hasattr(built, "error_variance"):
            raise ConfigError(f"{where} the sensor {type(built).__name__} states no reading-error variance")
        return built.error_variance(case.robot)

    comps = Components(
        controller=notation.resolve(tables["controller"], case, f"{where} [controller]"),
        observer=notation.resolve(tables["observer"], case, f"{where} [observer]", variance if built else None),
        plant=notation.resolve(plant_table, case, f"{where} [plant]"),
        sensor=sensor,
        actuator=_actuator(case, scenario.actuator, tables["actuator"], where),
        model=notation.resolve(scenario.model, case, f"{where} [model]"),
    )
    return comps, built


def build(
    case: RobotCase,
    scheme: Scheme,
    scenario: Scenario,
    w: float,
    q0: np.ndarray,
    *,
    plant: Mapping[str, Any] | None = None,
    base_dir: str | Path = ".",
    model: Any = None,
) -> RunParts:
    """The run's parts, each built by its registry (see the module docstring).

    Args:
        case, scheme, scenario: what runs.
        w: the bandwidth ω (rad/s).
        q0: the run's initial joint coordinates ``(nv,)`` (``"mdiag:s"`` gains use M(q0)).
        plant: a plant table over the scenario's own (``armtrack compare --plant``).
        base_dir: folder a ``[model]`` table's files are relative to.
        model: the controller's robot when already built from the same scenario (runs of one
            batch share it, as the compiled period needs).

    Raises:
        ConfigError (or the part's own error): a table a part refuses.
    """
    from armtrack.experiment.loading import load_robot
    from armtrack.experiment.schema import resolve_gain
    from armtrack.parts.plants import IdealPlant

    comps, sensor = components(case, scheme, scenario, w, plant)
    robot = case.robot
    if model is None:
        model = comps.build_model(robot, load_robot, Path(base_dir))
    q_model = model.to_configuration(q0)

    def gain(name: str, value: object, mass_scaled: bool) -> Gain:
        if isinstance(value, (Gain, np.ndarray, int, float)) and not isinstance(value, bool):
            return Gain.of(value, model.nv, name)  # as the part's constructor would take it
        return resolve_gain(name, value, model, q_model, mass_scaled=mass_scaled)  # type: ignore[arg-type]

    run = {"rate": scenario.rate}
    parts = {
        "controller": comps.build_controller(model, {}, gain, run),
        "observer": comps.build_observer(model, {}, gain, run),
        # no [plant] table: the rigid body of eq. (1), not the URDF's plant an experiment file defaults to
        "plant": comps.build_plant(robot, gain) if comps.plant else IdealPlant(robot),
        "sensor": sensor,
        "actuator": comps.build_actuator(robot),
    }
    substeps = 1
    if comps.plant and scenario.sampled:
        substeps = fewest_substeps(parts["plant"], 1.0 / scenario.rate, q0)
    limits = None if parts["actuator"] is None else parts["actuator"].torque_limits(robot)
    return RunParts(model, **parts, substeps=substeps, limits=limits)


def fewest_substeps(plant: Any, h: float, q0: np.ndarray, most: int = MOST_SUBSTEPS) -> int:
    """The fewest RK4 substeps per period h (s) that the plant's stiffness check accepts at
    the joint coordinates q0 ``(nv,)``."""
    q = plant.robot.to_configuration(q0)
    for n in range(1, most + 1):
        try:
            plant.check_step(h, n, q)
        except ConfigError:
            continue
        return n
    return most


def _actuator(case: RobotCase, own: Mapping[str, Any], scheme: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The scenario's actuator table with the scheme's: limits act in turn (the lower τ_max per
    joint), every other key given by one of them only."""
    a = notation.resolve(own, case, f"{where} [actuator]")
    b = notation.resolve(scheme, case, f"{where} scheme's [actuator]")
    both = sorted(set(a) & set(b) - {"limits"})
    if both:
        raise ConfigError(f"{where} the scheme and the scenario both set [actuator] {', '.join(both)}; keep one")
    out = {**a, **b}
    if "limits" in a and "limits" in b:
        low = np.minimum(_limits(a["limits"], case), _limits(b["limits"], case))
        out["limits"] = "none" if np.all(np.isinf(low)) else low.tolist()
    return out


def _limits(value: object, case: RobotCase) -> np.ndarray:
    """An actuator's ``limits`` value as τ_max ``(nv,)`` (N·m; inf for ``"none"``)."""
    nv = case.robot.nv
    if isinstance(value, str):
        if value == "none":
            return np.full(nv, np.inf)
        if value == "urdf":
            return np.asarray(case.robot.effort_limits, dtype=float)
        raise ConfigError(f"[actuator] limits: expected 'urdf', 'none' or torques in N·m, got {value!r}")
    return np.broadcast_to(np.asarray(value, dtype=float), (nv,)).copy()
