"""The closed loop: plant (eq. 1) + observer (eq. 15) + controller (eq. 14), with optional
sensor and actuator stages; the entry point :func:`simulate`.

The parts: a :class:`~armtrack.parts.plants.Plant` (default the ideal
:class:`~armtrack.parts.plants.PinocchioPlant` of ``robot``), an observer and a controller that keep
their own ``Robot`` (the model they believe), a sensor (:class:`~armtrack.parts.sensors.encoder.Encoder`) and
an actuator (:class:`~armtrack.parts.actuators.actuator.Actuator`). The sample period is defined once, in
:mod:`armtrack.simulation.period`. How the loop runs (mode, duration, rate, recording, tolerances, checks)
is a :class:`~armtrack.simulation.SimulationSettings`, given whole (``settings=``) or field by field as
keywords.

Two modes:

* ``"continuous"`` — the paper's idealisation. Plant and observer form one ODE,
  integrated by scipy's DOP853 (explicit Runge–Kutta of order 8 with error control) at
  ``rtol = atol = 1e-10`` by default; outputs come from its dense output.
* ``"sampled"`` — a digital controller. At each sample tₖ = k h (h = 1/rate) the position
  is measured, the observer gives q̂̇ₖ and the controller τₖ; τ is held over [tₖ, tₖ₊₁)
  (zero-order hold); the observer advances by its discrete rule (forward Euler of eq. 15
  by default, see :class:`~armtrack.parts.observers.LinearVelocityObserver`); the plant is
  integrated over the period by ``substeps`` classical RK4 steps on the configuration
  manifold (one by default: at 1 kHz its local error is far below 1e-10 rad for the
  robots shipped here).

State layout: the plant's configuration q ``(nq,)`` is written as q0 ⊕ x with x ``(nv,)``,
so the ODE state is ``[x, q̇, s]`` where s is the observer's tangent displacement.
"""

from __future__ import annotations

from typing import Any

from armtrack.errors import ShapeError
from armtrack.io import progress as _progress
from armtrack.parts.actuators.actuator import Actuator
from armtrack.parts.controllers import BacksteppingController, Controller
from armtrack.parts.observers import LinearVelocityObserver, Observer
from armtrack.parts.plants import PinocchioPlant, Plant
from armtrack.parts.sensors.encoder import Encoder
from armtrack.robot import Robot
from armtrack.simulation import _validate
from armtrack.simulation.initial import InitialState, initial_state, start_coordinates
from armtrack.simulation.modes import Loop, continuous, sampled
from armtrack.simulation.result import SimulationResult
from armtrack.simulation.settings import MODES, SimulationSettings
from armtrack.simulation.stability import warn_if_unstable
from armtrack.trajectories import Trajectory

__all__ = ["MODES", "InitialState", "SimulationSettings", "initial_state", "simulate", "start_coordinates"]


def simulate(
    robot: Robot,
    trajectory: Trajectory,
    controller: Controller | None = None,
    observer: Observer | None = None,
    *,
    settings: SimulationSettings | None = None,
    q0: object = None,
    v0: object = None,
    q_hat0: object = None,
    plant: Plant | None = None,
    sensor: Encoder | None = None,
    actuator: Actuator | None = None,
    **options: Any,
) -> SimulationResult:
    """Simulate the closed loop of ``robot`` tracking ``trajectory``.

    Args:
        robot: the plant (and, by default, the controller's model).
        trajectory: reference in joint coordinates; must have ``robot.nv`` coordinates.
        controller: default :class:`BacksteppingController` (eq. 14) with Λ1 = 2, K1 = 30.
        observer: default :class:`LinearVelocityObserver` (eq. 15) with L_d = 30.
        settings: how the loop runs, a :class:`~armtrack.simulation.SimulationSettings`
            (default: a 10 s continuous run; every field documented there).
        q0, v0, q_hat0: initial state, see :func:`initial_state` (default: all zero).
        plant: the arm driven (same joints as ``robot``); default ``PinocchioPlant.ideal(robot)``,
            the rigid body of eq. (1); ``PinocchioPlant(robot)`` adds the URDF's damping and friction.
        sensor: sampled mode only: an :class:`~armtrack.parts.sensors.encoder.Encoder` through
            which controller and observer see q (``info["sensor"]`` records what it did).
        actuator: an :class:`~armtrack.parts.actuators.actuator.Actuator` between controller and
            plant (continuous mode: saturation only; ``info["actuator"]`` records what it did).
        **options: fields of the settings, over ``settings``: ``t_final`` (s), ``mode``
            (``"continuous"``/``"sampled"``), ``rate`` (Hz), ``output_dt`` (s), ``rtol``,
            ``atol``, ``substeps``, ``velocity_bound`` (rad/s), ``check_stability``,
            ``check_limits``, ``progress``.

    Returns:
        The :class:`SimulationResult`, sampled at ``output_dt``.

    Raises:
        DivergenceError: NaN/inf or a speed above ``velocity_bound``; ``.partial`` holds the
            result up to then, ``.joint`` names the first offending joint.
        ConfigError, ShapeError, ArgumentError: bad settings or parts (checked before any work),
            or a keyword that is neither an argument nor a settings field.
        TrajectoryError: a reference of the wrong size or shape, or returning NaN/inf.
    """
    s = SimulationSettings.of(settings, **options)
    loop, info, samples = _start(robot, trajectory, controller, observer, plant, sensor, actuator, (q0, v0, q_hat0), s)
    report = _progress.resolve(s.progress, f"simulate {robot.name} ({s.mode})")
    if s.mode == "continuous":
        info.update(solver="DOP853", rtol=s.rtol, atol=s.atol)
        output_dt = s.output_dt or _validate.CONTINUOUS_OUTPUT_DT
        result = continuous(loop, s.t_final, output_dt, s.rtol, s.atol, info, report, actuator)
    else:
        result = _sampled(loop, s, info, report, sensor, actuator, samples and samples[1])
    if report:
        report(1.0)
    return result


def _start(robot, trajectory, controller, observer, plant, sensor, actuator, state, s: SimulationSettings):
    """Every check before any work; ``(loop, info, samples)``: the parts and initial state of
    the run, its ``info`` so far, and the sampled run's reference on its grid (or None)."""
    _validate.check_arguments(robot, trajectory, controller, observer, sensor, s)
    trajectory.check_size(robot.nv, f"robot '{robot.name}'")
    controller = controller or BacksteppingController(robot)
    observer = observer or LinearVelocityObserver(robot)
    plant = PinocchioPlant.ideal(robot) if plant is None else plant
    for part, what in ((controller, "controller"), (observer, "observer"), (plant, "plant")):
        _check_same_joints(robot, part, what)
    x0 = initial_state(robot, *state)
    if s.mode == "sampled":  # delays and substeps that cannot fit, before the (costlier) pre-check
        _validate.check_stage_sizes(robot, s.t_final, s.rate, substeps=s.substeps, sensor=sensor, actuator=actuator)
    # the reference on the sampled run's own grid, evaluated once (checked there, used by the run)
    samples = _validate.check_start(robot, trajectory, x0.q, s)
    _validate.check_stages(s.mode, sensor, actuator)
    info = {
        "robot": robot.name,
        "mode": s.mode,
        "t_final": float(s.t_final),
        **controller.describe(),
        **observer.describe(),
        "plant": plant.describe(),
        "initial_state": {"q0": x0.q.tolist(), "v0": x0.v.tolist(), "q_hat0": x0.q_hat.tolist()},
    }
    return Loop(robot, trajectory, controller, observer, x0, s.velocity_bound, plant), info, samples


def _sampled(loop: Loop, s: SimulationSettings, info: dict, report, sensor, actuator, refs) -> SimulationResult:
    """Sampled mode: the plant's step checked, the stability pre-check, the loop."""
    grid = s.grid
    loop.plant.check_step(grid[0], s.substeps, loop.x0.q)
    info.update(rate=float(s.rate), plant_integrator=f"RK4 x{s.substeps} per sample", hold="zero-order")
    if s.check_stability:
        check = warn_if_unstable(
            loop.robot, loop.ctrl, loop.obs, loop.traj, s.rate, t_final=s.t_final, substeps=s.substeps,
            stacklevel=4, plant=loop.plant,
        )  # fmt: skip
        if check is not None:  # what the pre-check predicted, for the run's verdict
            info["sampled_check"] = {"rho": check.rho, "stable": check.stable, "verdict": check.verdict(),
                                     "rate_min": check.rate_min}  # fmt: skip
    return sampled(loop, grid, s.rate, s.substeps, info, report, sensor, actuator, refs)


def _check_same_joints(robot: Robot, part: object, what: str) -> None:
    """A controller or observer that carries its own model must have the plant's joints."""
    other = getattr(part, "robot", None)
    if isinstance(other, Robot) and (other.nq, other.nv) != (robot.nq, robot.nv):
        raise ShapeError(
            f"the {what} was built for robot '{other.name}' (nq = {other.nq}, nv = {other.nv}) but the plant "
            f"'{robot.name}' has nq = {robot.nq}, nv = {robot.nv}; build the {what} with the plant's robot "
            "(or a model of it with the same joints, e.g. robot.with_scaled_inertia(...))"
        )
