"""Friction fed forward on the reference velocity, added to any controller's torque.

    τ = τ_law(t, q, q̂̇, ref) + τ_f(q̇_d, q̈_d),   τ_f = b ⊙ q̇_d + f_c ⊙ σ((q̇_d + T ⊙ q̈_d) / v_s)

τ_f is the :class:`~armtrack.models.friction.FrictionModel` law evaluated on the reference
velocity and acceleration q̇_d, q̈_d ``(nv,)`` (T, the friction's lead, and the shape σ as identified),
never on a measured or estimated velocity, so it adds no feedback and
does not change the closed loop's structure (with q = q_d it cancels the friction torque the
arm loses, which eq. (14) does not model). This goes beyond the paper's eq. (14); it is how
an identified friction (``armtrack identify``) reaches the loop.
"""

from __future__ import annotations

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, Gain, GainLike
from armtrack.models.friction import DEFAULT_VELOCITY_SCALE, FrictionModel
from armtrack.parts.compiled import PLAIN_LAWS, FrictionFeedforwardForm, changes_rule
from armtrack.parts.controllers.backstepping import BacksteppingController
from armtrack.parts.controllers.base import Controller, ControllerRun
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


class FrictionCompensated(Controller):
    """``controller`` plus the friction model's torque at q̇_d (see the module).

    Args:
        controller: the torque law (e.g. :class:`~armtrack.parts.controllers.BacksteppingController`).
        friction: b, f_c (one per joint) and v_s; its joint count must be the controller's.

    Its compiled form (:meth:`native_form`) is the wrapped law's plus the same τ_f(q̇_d), when
    the wrapped law has one of its own and no state (eq. 14, Slotine–Li, computed torque, PD +
    gravity) and the friction law is plain (no lead, σ = tanh); otherwise a run takes the Python sample period and
    ``result.info["sample_period"]`` says why.
    """

    def __init__(self, controller: Controller, friction: FrictionModel) -> None:
        if not isinstance(controller, Controller):
            raise ConfigError(f"FrictionCompensated wraps a Controller, got {type(controller).__name__}")
        if not isinstance(friction, FrictionModel):
            raise ConfigError(f"FrictionCompensated needs a FrictionModel, got {type(friction).__name__}")
        robot = getattr(controller, "robot", None)
        if robot is not None:
            friction.check_size(robot.nv, f"the controller's robot '{robot.name}'")
        self.controller, self.friction, self.robot = controller, friction, robot

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        return self.controller.torque(t, q, v_hat, ref) + self.friction.torque(ref.v, ref.a)

    def start(self, h: float) -> ControllerRun:
        return _Run(self.controller.start(h), self.friction)

    def native_form(self) -> FrictionFeedforwardForm | None:
        """The wrapped law's compiled form plus b, f_c, v_s ``(nv,)`` of τ_f(q̇_d), or None when
        the wrapped law has none, is itself a wrapper or has a state, the friction law is not the
        plain b q̇_d + f_c tanh(q̇_d / v_s) (a lead or a ramp: the compiled τ_f has neither), or in
        a subclass that changes the rule."""
        inner = self.controller.native_form()
        if (
            not self.friction.is_plain
            or not isinstance(inner, PLAIN_LAWS)
            or changes_rule(self, FrictionCompensated, "torque", "start")
        ):
            return None
        f = self.friction
        v_s = np.broadcast_to(np.asarray(f.velocity_scale, dtype=float), (len(f.damping),))
        return FrictionFeedforwardForm(
            controller=inner, damping=np.asarray(f.damping), friction=np.asarray(f.coulomb), friction_velocity=v_s,
        )  # fmt: skip

    def describe(self) -> dict:
        return {**self.controller.describe(), "friction_feedforward": self.friction.to_dict()}


class BacksteppingFrictionFeedforward(FrictionCompensated):
    """Eq. (14) plus τ_f(q̇_d) (see the module), as one registered part (``friction_feedforward``).

    Args:
        robot: the controller's model of the arm.
        Lambda1, K1: the gains of eq. (14).
        damping: b (N·m·s/rad), one number or one per joint, or ``"model"``: the controller
            model's own (its URDF's ``<dynamics damping>``; an ``identified.urdf`` carries the
            identified values).
        friction: f_c (N·m), the same forms (``"model"``: ``<dynamics friction>``).
        friction_velocity: v_s (rad/s) of the smooth Coulomb law.
    """

    PARAMETERS = declare(
        Lambda1=Kind.GAIN,
        K1=Kind.MASS_GAIN,
        damping=Kind.PER_JOINT_OR_NAME,
        friction=Kind.PER_JOINT_OR_NAME,
        friction_velocity=Kind.NUMBER,
    )

    def __init__(
        self,
        robot: Robot,
        Lambda1: GainLike | Gain = PAPER_LAMBDA1,
        K1: GainLike | Gain = PAPER_K1,
        *,
        damping: object = "model",
        friction: object = "model",
        friction_velocity: float = DEFAULT_VELOCITY_SCALE,
    ) -> None:
        b = _per_joint(robot, damping, "damping", robot.model.damping)
        fc = _per_joint(robot, friction, "friction", robot.model.friction)
        model = FrictionModel(tuple(b.tolist()), tuple(fc.tolist()), friction_velocity)
        super().__init__(BacksteppingController(robot, Lambda1, K1), model)


def _per_joint(robot: Robot, value: object, name: str, from_model: np.ndarray) -> np.ndarray:
    if isinstance(value, str):
        if value != "model":
            raise ConfigError(
                f"friction_feedforward: {name} must be N·m values (one or one per joint) or 'model' (the "
                f"controller model's URDF values), got {value!r}"
            )
        return np.asarray(from_model, dtype=float).copy()
    return _validation.per_joint(value, robot.nv, name, labels=robot.joint_names)


class _Run:
    """Per-run form: the wrapped controller's per-run form plus τ_f(q̇_d)."""

    def __init__(self, run: ControllerRun, friction: FrictionModel) -> None:
        self.run, self.friction = run, friction

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        return self.run.torque(t, q, v_hat, ref) + self.friction.torque(ref.v, ref.a)


__all__ = ["BacksteppingFrictionFeedforward", "FrictionCompensated"]
