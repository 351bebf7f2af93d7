"""The closed loop: plant (eq. 1) + observer (eq. 15) + controller (eq. 14), with optional
sensor and actuator stages; the entry point :func:`simulate`.

The parts: a :class:`~armtrack.parts.plants.Plant` (default the ideal
:class:`~armtrack.parts.plants.PinocchioPlant` of ``robot``), an observer and a controller that keep
their own ``Robot`` (the model they believe), a sensor (:class:`~armtrack.parts.sensors.encoder.Encoder`) and
an actuator (:class:`~armtrack.parts.actuators.actuator.Actuator`). The sample period is defined once, in
:mod:`armtrack.simulation.loop`.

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

from collections.abc import Callable

import numpy as np

from armtrack.errors import ConfigError, ShapeError
from armtrack.io import progress as _progress
from armtrack.parts.actuators.actuator import Actuator
from armtrack.parts.controllers import BacksteppingController, Controller
from armtrack.parts.observers import LinearVelocityObserver, Observer
from armtrack.parts.plants import PinocchioPlant, Plant
from armtrack.parts.sensors.encoder import Encoder
from armtrack.robot import Robot
from armtrack.simulation import _validate
from armtrack.simulation.initial import InitialState, initial_state, start_coordinates
from armtrack.simulation.integrators import sample_grid
from armtrack.simulation.modes import Loop, continuous, sampled
from armtrack.simulation.result import SimulationResult
from armtrack.simulation.stability import warn_if_unstable
from armtrack.trajectories import Trajectory

MODES = ("continuous", "sampled")

__all__ = ["MODES", "InitialState", "initial_state", "simulate", "start_coordinates"]


def simulate(
    robot: Robot,
    trajectory: Trajectory,
    controller: Controller | None = None,
    observer: Observer | None = None,
    *,
    t_final: float = 10.0,
    mode: str = "continuous",
    rate: float = 1000.0,
    q0: object = None,
    v0: object = None,
    q_hat0: object = None,
    output_dt: float | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    substeps: int = 1,
    velocity_bound: float = 1e3,
    sensor: Encoder | None = None,
    check_stability: bool = True,
    progress: bool | Callable[[float], None] | None = None,
    check_limits: bool = True,
    plant: Plant | None = None,
    actuator: Actuator | None = None,
) -> SimulationResult:
    """Simulate the closed loop of ``robot`` tracking ``trajectory``.

    Args:
        robot: the plant (and, by default, the controller's model).
        trajectory: reference in joint coordinates; must have ``robot.nv`` coordinates.
        controller: default :class:`BacksteppingController` with the paper's Λ1 = 2, K1 = 30.
        observer: default :class:`LinearVelocityObserver` with the paper's L_d = 30.
        t_final: duration (s).
        mode: ``"continuous"`` or ``"sampled"`` (see the module docstring).
        rate: sampling rate of the controller and observer in sampled mode (Hz).
        q0, v0, q_hat0: initial state, see :func:`initial_state` (default: all zero).
        output_dt: spacing of the recorded samples (s); default 1 ms in continuous mode and
            every sample in sampled mode (where it must be a multiple of 1/rate).
        rtol, atol: tolerances of the continuous-mode solver.
        substeps: RK4 steps of the plant per sample in sampled mode.
        velocity_bound: a joint speed above this (rad/s), or a displacement from q0 above 1000
            times it (rad), counts as divergence.
        sensor: sampled mode only: an :class:`~armtrack.parts.sensors.encoder.Encoder` (quantisation, noise,
            delay) through which the controller and observer see q; the result records the
            true q and ``info["sensor"]`` what the encoder did.
        check_stability: sampled mode, paper controller + observer: linearise the sampled loop
            first (:func:`armtrack.analysis.warn_if_unstable`) and warn with
            ``SampledLoopWarning`` when its spectral radius is ≥ 1. It runs once per call
            (about 4 ms on the paper arm, 11 ms on the Panda when stable; more when it must
            search the largest stable rate).
        progress: ``True`` for a progress line on stderr, or a callable taking the
            completed fraction.
        check_limits: refuse a q0 outside the joint position limits, or a reference leaving
            the position or velocity limits on [0, t_final] (as ``armtrack track``/``run`` do);
            ``False`` simulates outside them on purpose.
        plant: the arm driven (:class:`~armtrack.parts.plants.Plant`, same joints as ``robot``);
            default ``PinocchioPlant.ideal(robot)``, the rigid body of eq. (1). Use
            ``PinocchioPlant(robot)`` for the URDF's damping and friction.
        actuator: an :class:`~armtrack.parts.actuators.actuator.Actuator` between controller and plant
            (saturation, rate limit, delay; continuous mode: saturation only);
            ``info["actuator"]`` records what it did.

    Returns:
        The :class:`SimulationResult`, sampled at ``output_dt``.

    Raises:
        DivergenceError: NaN/inf or a speed above ``velocity_bound``; its ``.partial`` holds
            the result up to then, its ``.joint`` names the first offending joint.
        ConfigError, ShapeError: bad settings (every check of
            :mod:`armtrack.simulation._validate`, before any work), or a controller/observer
            built for another robot.
        TrajectoryError: a reference of the wrong size or shape, or returning NaN/inf.
    """
    args = dict(t_final=t_final, mode=mode, rate=rate, output_dt=output_dt, rtol=rtol, atol=atol)
    checked = _validate.check_arguments(
        robot, trajectory, controller, observer, **args, substeps=substeps, velocity_bound=velocity_bound, sensor=sensor
    )
    t_final, rate, output_dt, rtol, atol = checked
    trajectory.check_size(robot.nv, f"robot '{robot.name}'")
    controller = controller or BacksteppingController(robot)
    observer = observer or LinearVelocityObserver(robot)
    _check_same_joints(robot, controller, "controller")
    _check_same_joints(robot, observer, "observer")
    plant = PinocchioPlant.ideal(robot) if plant is None else plant
    _check_same_joints(robot, plant, "plant")
    x0 = initial_state(robot, q0, v0, q_hat0)
    grid = None
    if mode == "sampled":  # rate and substeps were checked by check_arguments
        grid = sample_grid(t_final, rate, output_dt)  # checked before the (costlier) pre-check
    # the reference on the sampled run's own grid, evaluated once (checked there, used by the run)
    samples = _validate.check_start(
        robot, trajectory, controller, observer, x0.q, x0.q_hat, x0.v, checked, mode, check_limits, grid
    )
    info = {
        "robot": robot.name,
        "mode": mode,
        "t_final": float(t_final),
        **controller.describe(),
        **observer.describe(),
        "plant": plant.describe(),
        "initial_state": {"q0": x0.q.tolist(), "v0": x0.v.tolist(), "q_hat0": x0.q_hat.tolist()},
    }
    report = _progress.resolve(progress, f"simulate {robot.name} ({mode})")
    loop = Loop(robot, trajectory, controller, observer, x0, velocity_bound, plant)
    if mode == "continuous":
        if sensor is not None:
            raise ConfigError("a sensor models sampled encoders: use mode='sampled' with sensor=")
        if actuator is not None and (actuator.delay or actuator.rate_limit is not None):
            raise ConfigError(
                "an actuator delay or rate limit acts per sample: use mode='sampled' (continuous mode "
                "models the saturation only)"
            )
        if output_dt is not None and not (np.isfinite(output_dt) and 0 < output_dt <= t_final):
            raise ConfigError(f"output_dt must be a positive number of seconds ≤ t_final, got {output_dt!r}")
        info.update(solver="DOP853", rtol=rtol, atol=atol)
        result = continuous(loop, t_final, output_dt or 1e-3, rtol, atol, info, report, actuator)
    else:
        plant.check_step(grid[0], int(substeps), x0.q)
        info.update(rate=float(rate), plant_integrator=f"RK4 x{int(substeps)} per sample", hold="zero-order")
        if check_stability:
            check = warn_if_unstable(
                robot, controller, observer, trajectory, rate, t_final=t_final, substeps=substeps, stacklevel=3,
                plant=plant,
            )  # fmt: skip
            if check is not None:  # what the pre-check predicted, for the run's verdict
                info["sampled_check"] = {"rho": check.rho, "stable": check.stable, "verdict": check.verdict(),
                                         "rate_min": check.rate_min}  # fmt: skip
        result = sampled(loop, grid, float(rate), int(substeps), info, report, sensor, actuator, samples and samples[1])
    if report:
        report(1.0)
    return result


def _check_same_joints(robot: Robot, part: object, what: str) -> None:
    """A controller or observer that carries its own model must have the plant's joints."""
    other = getattr(part, "robot", None)
    if isinstance(other, Robot) and (other.nq, other.nv) != (robot.nq, robot.nv):
        raise ShapeError(
            f"the {what} was built for robot '{other.name}' (nq = {other.nq}, nv = {other.nv}) but the plant "
            f"'{robot.name}' has nq = {robot.nq}, nv = {robot.nv}; build the {what} with the plant's robot "
            "(or a model of it with the same joints, e.g. robot.with_scaled_inertia(...))"
        )
