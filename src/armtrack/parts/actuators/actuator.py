"""What the joints actually receive: the commanded torque after the drives.

An actuator is a stage of the sampled loop between the controller and the plant
(``simulate(..., actuator=...)``). :class:`Actuator` describes the drives; per sample k, with
the controller's command u_k ``(nv,)`` (N·m):

    w_k = u_{k−d}                                   delay of d samples (u₋ⱼ = u₀)
    r_k = clip(w_k, τ_{k−1} − ρ h, τ_{k−1} + ρ h)   rate limit ρ (N·m/s), h = sample period
    τ_k = clip(r_k, −τ_max, τ_max)                  saturation at the effort limits

and τ_k is held over [t_k, t_{k+1}). The controller is unaware of all three (no anti-windup),
as on a real drive. The stage counts what it did (fraction of samples and of joint-samples
where the saturation or the rate limit was active), recorded in ``result.info["actuator"]``.

Stage interface as in :mod:`armtrack.parts.sensors.encoder`: :meth:`Actuator.start` gives a per-run
:class:`ActuatorRun` with ``apply(t, u) -> τ`` per sample and ``report()``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.parts.compiled import ActuatorForm
from armtrack.parts.parameters import Kind, declare
from armtrack.robot import Robot

#: ``limits="urdf"``: the robot's URDF effort limits
URDF_LIMITS = "urdf"


@dataclass(frozen=True)
class Actuator:
    """Joint drives: saturation, torque-rate limit and delay (see the module).

    Attributes:
        limits: ``"urdf"`` (default, the plant robot's effort limits), ``None`` (no
            saturation), or τ_max per joint / one number (N·m).
        rate_limit: ρ, the largest change of torque per second (N·m/s), one number or one
            per joint; ``None`` for none.
        delay: d, the command delay in whole samples (≥ 0).
    """

    limits: object = URDF_LIMITS
    rate_limit: object = None
    delay: int = 0

    #: the keys of an ``[actuator]`` table (:meth:`from_parameters`) and how a file writes them
    PARAMETERS = declare(limits=Kind.PER_JOINT_OR_NAME, rate_limit=Kind.PER_JOINT, delay=Kind.INT)

    def __post_init__(self) -> None:
        if isinstance(self.delay, bool) or not isinstance(self.delay, (int, np.integer)) or self.delay < 0:
            raise ConfigError(f"Actuator: delay must be a whole number of samples ≥ 0, got {self.delay!r}")
        if self.rate_limit is not None:
            r = np.asarray(self.rate_limit, dtype=float)
            if r.ndim > 1 or not np.all(r > 0):
                raise ConfigError(
                    "Actuator: rate_limit must be > 0 (N·m/s, N/s), one number or one per joint; "
                    f"got {self.rate_limit!r}"
                )
        if not (self.limits is None or (isinstance(self.limits, str) and self.limits == URDF_LIMITS)):
            lim = np.asarray(self.limits, dtype=float)
            if lim.ndim > 1 or not np.all(lim > 0):
                raise ConfigError(
                    f"Actuator: limits must be 'urdf', None or positive torques (N·m, N), got {self.limits!r}"
                )

    @classmethod
    def from_parameters(
        cls, robot: Robot, *, limits: object = URDF_LIMITS, rate_limit: object = None, delay: int = 0
    ) -> Actuator:
        """The drives of an ``[actuator]`` table: ``limits`` = ``"urdf"`` (default), ``"none"`` or
        τ_max in N·m (one or per joint), ``rate_limit`` ρ (N·m/s, one or per joint), ``delay``
        (samples); checked against ``robot``'s joints."""
        if isinstance(limits, str):
            if limits not in (URDF_LIMITS, "none"):
                raise ConfigError(
                    "limits: expected 'urdf', 'none' or torques in N·m (N for a prismatic joint; one or per "
                    f"joint), got {limits!r}"
                )
            limits = None if limits == "none" else limits
        else:
            limits = _as_field(limits)
        act = cls(
            limits=limits,
            rate_limit=None if rate_limit is None else _as_field(rate_limit),
            delay=_validation.integer(
                delay, "delay", minimum=0, expected="a whole number ≥ 0 samples", whole_floats=False
            ),
        )
        act.torque_limits(robot)  # per-joint values sized for the robot's joints
        return act

    def torque_limits(self, robot: Robot) -> np.ndarray | None:
        """τ_max ``(nv,)`` (N·m) for ``robot``, or None without saturation."""
        if self.limits is None:
            return None
        if isinstance(self.limits, str):
            lim = robot.effort_limits
            if np.any(lim <= 0):
                raise ConfigError(
                    f"Actuator: robot '{robot.name}' has effort limits {lim.tolist()} in its URDF; a limit of 0 "
                    "means 'unset' in many files: pass limits= explicitly"
                )
            return lim
        return np.broadcast_to(_per_joint(self.limits, robot, "limits"), (robot.nv,)).copy()

    def start(self, robot: Robot, h: float) -> ActuatorRun:
        """A per-run actuator for a loop of period h (s)."""
        return ActuatorRun(self, robot, h)

    def start_batch(self, robot: Robot, n_runs: int, h: float) -> ActuatorRun:
        """N runs at once: the same arithmetic on ``(N, nv)`` arrays."""
        return ActuatorRun(self, robot, h)

    def native_form(self, robot: Robot) -> ActuatorForm:
        """The drives for the compiled sample period: τ_max ``(nv,)`` (N·m) or None, the rate
        limit ρ ``(nv,)`` (N·m/s) or None, and the delay (samples)."""
        rate = None if self.rate_limit is None else _per_joint(self.rate_limit, robot, "rate_limit")
        return ActuatorForm(limits=self.torque_limits(robot), rate_limit=rate, delay=int(self.delay))

    @property
    def is_identity(self) -> bool:
        return self.limits is None and self.rate_limit is None and self.delay == 0

    def describe(self, robot: Robot | None = None) -> dict:
        lim = self.limits if robot is None or self.limits is None else self.torque_limits(robot)
        return {
            "type": "actuator",
            "limits": lim.tolist() if isinstance(lim, np.ndarray) else lim,
            "rate_limit": None if self.rate_limit is None else np.asarray(self.rate_limit).tolist(),
            "delay": self.delay,
        }


def _as_field(value: object) -> float | tuple[float, ...]:
    """A per-joint value as a frozen field: one float, or a tuple of floats."""
    arr = np.asarray(value, dtype=float)
    return float(arr) if arr.ndim == 0 else tuple(float(x) for x in arr)


def _per_joint(x: object, robot: Robot, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0:
        return np.full(robot.nv, float(arr))
    return _validation.vector(arr, robot.nv, f"Actuator {name}", labels=robot.joint_names)


class ActuatorRun:
    """One run (or a batch of runs: arrays ``(N, nv)``) of an :class:`Actuator`."""

    def __init__(self, actuator: Actuator, robot: Robot, h: float) -> None:
        self.actuator, self.robot = actuator, robot
        self.tau_max = actuator.torque_limits(robot)
        self.step_max = (
            None if actuator.rate_limit is None else _per_joint(actuator.rate_limit, robot, "rate_limit") * h
        )
        self.line: deque[np.ndarray] = deque()
        self.last: np.ndarray | None = None
        self.samples = 0
        self.saturated_samples = 0
        self.saturated_entries = 0
        self.rate_limited_samples = 0
        self.entries = 0

    def apply(self, t: float, u: np.ndarray) -> np.ndarray:
        """τ_k for the command u_k (see the module)."""
        d = self.actuator.delay
        self.samples += 1
        self.entries += u.size
        if d:
            self.line.append(u)
            w = self.line[0] if len(self.line) <= d else self.line.popleft()
        else:
            w = u
        if self.step_max is not None and self.last is not None:
            r = np.clip(w, self.last - self.step_max, self.last + self.step_max)
            if np.any(r != w):
                self.rate_limited_samples += 1
            w = r
        if self.tau_max is not None:
            tau = np.clip(w, -self.tau_max, self.tau_max)
            hit = np.count_nonzero(tau != w)
            if hit:
                self.saturated_samples += 1
                self.saturated_entries += hit
            w = tau
        self.last = w
        return w

    def keep(self, mask: np.ndarray) -> None:
        self.line = deque(x[mask] for x in self.line)
        if self.last is not None:
            self.last = self.last[mask]

    def report(self) -> dict:
        n = max(self.samples, 1)
        return {
            **self.actuator.describe(self.robot),
            "samples": self.samples,
            "saturated_fraction": self.saturated_samples / n,
            "saturated_joint_fraction": self.saturated_entries / max(self.entries, 1),
            "rate_limited_fraction": self.rate_limited_samples / n,
        }
