"""The compiled forms of the parts: what a part hands to the compiled sample period.

A part that can run in C++ returns one of these frozen dataclasses from its ``native_form``
method (None when it cannot, e.g. a subclass that changes the rule). Each maps one-to-one onto
the struct of the same name in ``src/native/src/forms.hpp``, bound by nanobind in the extension
``_armtrack_native``: the same field names, in the same order, every field required (the bound
constructor takes them all as keywords and nothing else; :mod:`armtrack.simulation.native`
converts one into the other, and ``tests/test_native_contract.py`` checks that the two lists of
fields and the enums' members agree). Field names are those of the Python part (``Lambda1``,
``K1``, ``L_d``, ``damping``, ``friction``, …); a field a part derives (``exact_gain``,
``transition``) is named after what the part calls it.

* ``model`` is the Pinocchio model the part runs on (the controller's or observer's model of
  the arm, the plant's own model with its armature); the extension loads each model once.
* Enums are given by the name of the C++ enumerator: ``form`` ∈ :data:`TORQUE_FORMS`
  (``TorqueForm``), ``discretization`` ∈ :data:`DISCRETIZATIONS` (``Discretization``).
* Gains are ``(nv, nv)`` arrays, per-joint values ``(nv,)``; None where the part has no such
  effect. Units: rad, rad/s, N·m, s.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np
import pinocchio as pin

from armtrack.errors import ConfigError

#: the C++ enum TorqueForm: the two evaluations of eq. (14)'s model part
TORQUE_FORMS = ("matrix", "rnea")
#: the C++ enum Discretization: the linear observer's discrete-time rules
DISCRETIZATIONS = ("euler", "exact")


def _array(x: object, ndim: int) -> np.ndarray:
    arr = np.array(x, dtype=float, order="C")
    if arr.ndim != ndim:
        raise ConfigError(f"a compiled form needs a {ndim}-d array here, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


class _Form:
    """What every form shares: its arrays read-only float64, its enum names checked."""

    #: (field name, C++ enum name, the valid names) of each enum field
    ENUMS: ClassVar[tuple[tuple[str, str, tuple[str, ...]], ...]] = ()
    #: (field name, ndim) of each array field (None allowed)
    ARRAYS: ClassVar[tuple[tuple[str, int], ...]] = ()

    def __post_init__(self) -> None:
        for name, enum, names in self.ENUMS:
            if getattr(self, name) not in names:
                raise ConfigError(
                    f"{type(self).__name__}.{name} must be one of {names} (the C++ enum {enum}), "
                    f"got {getattr(self, name)!r}"
                )
        for name, ndim in self.ARRAYS:
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _array(value, ndim))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))  # type: ignore[arg-type]


# ---------------------------------------------------------------------- controllers
@dataclass(frozen=True, eq=False)
class BacksteppingForm(_Form):
    """Eq. (14) in the ``form`` "matrix" or "rnea"; Λ1 (1/s), K1 (N·m·s/rad) ``(nv, nv)``."""

    ENUMS = (("form", "TorqueForm", TORQUE_FORMS),)
    ARRAYS = (("Lambda1", 2), ("K1", 2))
    model: pin.Model
    form: str
    Lambda1: np.ndarray
    K1: np.ndarray


@dataclass(frozen=True, eq=False)
class SlotineLiForm(_Form):
    """Slotine–Li: Λ (1/s), K_D (N·m·s/rad) ``(nv, nv)``."""

    ARRAYS = (("Lambda", 2), ("K_D", 2))
    model: pin.Model
    Lambda: np.ndarray
    K_D: np.ndarray


@dataclass(frozen=True, eq=False)
class ComputedTorqueForm(_Form):
    """Computed torque: K_p (1/s²), K_d (1/s) ``(nv, nv)``."""

    ARRAYS = (("K_p", 2), ("K_d", 2))
    model: pin.Model
    K_p: np.ndarray
    K_d: np.ndarray


@dataclass(frozen=True, eq=False)
class PDGravityForm(_Form):
    """PD + gravity: K_p (N·m/rad), K_d (N·m·s/rad) ``(nv, nv)``."""

    ARRAYS = (("K_p", 2), ("K_d", 2))
    model: pin.Model
    K_p: np.ndarray
    K_d: np.ndarray


@dataclass(frozen=True, eq=False)
class DisturbanceObserverForm(_Form):
    """Eq. (14) (RNEA form) minus the second stage r₂ of a disturbance observer's residual
    (DisturbanceObserverController's sampled rule): Λ1 (1/s), K1 (N·m·s/rad) ``(nv, nv)``,
    bandwidth ω_d ``(nv,)`` (1/s), compensate (subtract r₂ beyond the dead band, faded in, from
    τ), deadband δ ``(nv,)`` (N·m), fade_in T_f (s, 0: none). Its state (q̂̇, τ, Ĝ of the last
    sample, r₁, r₂) is the run's (sampled loop only)."""

    ARRAYS = (("Lambda1", 2), ("K1", 2), ("bandwidth", 1), ("deadband", 1))
    model: pin.Model
    Lambda1: np.ndarray
    K1: np.ndarray
    bandwidth: np.ndarray
    compensate: bool
    deadband: np.ndarray
    fade_in: float = 0.0


@dataclass(frozen=True, eq=False)
class IntegralBacksteppingForm(_Form):
    """Eq. (14) (matrix form) on q̇_r = q̇_d − Λ1 z1 − Λ_I ξ with the integral ξ of z1: Λ1 (1/s),
    K1 (N·m·s/rad), Λ_I (1/s²) ``(nv, nv)``; limits τ_max ``(nv,)`` (N·m) of the conditional
    integration, or None (integrate always). Its state ξ is the run's (sampled loop only)."""

    ARRAYS = (("Lambda1", 2), ("K1", 2), ("Lambda_I", 2), ("limits", 1))
    model: pin.Model
    Lambda1: np.ndarray
    K1: np.ndarray
    Lambda_I: np.ndarray
    limits: np.ndarray | None


@dataclass(frozen=True, eq=False)
class AdaptiveBacksteppingForm(_Form):
    """Eq. (14) on the adapted parameters θ̂ ``(p,)`` through the joint-torque regressor:
    Λ1 (1/s), K1 (N·m·s/rad) ``(nv, nv)``; friction (b and f_c among the parameters) and its v_s
    (rad/s); nominal θ̂(0) ``(p,)``, the adaptation rates γ g_i² ``(p,)`` and each body's
    pseudo-inertia eigenvalue floor ``(bodies,)``. Its state θ̂ is the run's (sampled loop only)."""

    ARRAYS = (("Lambda1", 2), ("K1", 2), ("nominal", 1), ("rates", 1), ("floor", 1))
    model: pin.Model
    Lambda1: np.ndarray
    K1: np.ndarray
    friction: bool
    friction_velocity: float
    nominal: np.ndarray
    rates: np.ndarray
    floor: np.ndarray


ControlLawForm = BacksteppingForm | SlotineLiForm | ComputedTorqueForm | PDGravityForm
#: the control laws a wrapper form (limits, friction feed-forward) may hold
PLAIN_LAWS = (BacksteppingForm, SlotineLiForm, ComputedTorqueForm, PDGravityForm)


@dataclass(frozen=True, eq=False)
class TorqueLimitedForm(_Form):
    """A law behind effort limits ``(nv,)`` (N·m): τ_j = clip(τ_j, ±limits_j)."""

    ARRAYS = (("limits", 1),)
    controller: ControlLawForm
    limits: np.ndarray

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.controller, PLAIN_LAWS):
            raise ConfigError(f"TorqueLimitedForm wraps one of the control laws, got {type(self.controller).__name__}")


@dataclass(frozen=True, eq=False)
class FrictionFeedforwardForm(_Form):
    """A law plus the friction model on q̇_d: damping b (N·m·s/rad), friction f_c (N·m) and
    friction_velocity v_s (rad/s), each ``(nv,)``, of τ_f = b ⊙ q̇_d + f_c ⊙ tanh(q̇_d ⊘ v_s)."""

    ARRAYS = (("damping", 1), ("friction", 1), ("friction_velocity", 1))
    controller: ControlLawForm
    damping: np.ndarray
    friction: np.ndarray
    friction_velocity: np.ndarray

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.controller, PLAIN_LAWS):
            raise ConfigError(
                f"FrictionFeedforwardForm wraps one of the control laws, got {type(self.controller).__name__}"
            )


#: the forms whose controller has a state of its own, advanced by the compiled sampled loop
STATEFUL_FORMS = (DisturbanceObserverForm, IntegralBacksteppingForm, AdaptiveBacksteppingForm)

ControllerForm = (
    BacksteppingForm
    | SlotineLiForm
    | ComputedTorqueForm
    | PDGravityForm
    | TorqueLimitedForm
    | DisturbanceObserverForm
    | FrictionFeedforwardForm
    | IntegralBacksteppingForm
    | AdaptiveBacksteppingForm
)


# ---------------------------------------------------------------------- observers
@dataclass(frozen=True, eq=False)
class LinearObserverForm(_Form):
    """Eq. (15): L_d (1/s) ``(nv, nv)``, the ``discretization`` and, for the exact rule at a
    period h, ``exact_gain`` = I − e^{−L_d h} ``(nv, nv)`` (None otherwise)."""

    ENUMS = (("discretization", "Discretization", DISCRETIZATIONS),)
    ARRAYS = (("L_d", 2), ("exact_gain", 2))
    model: pin.Model
    L_d: np.ndarray
    discretization: str
    exact_gain: np.ndarray | None


@dataclass(frozen=True, eq=False)
class DirtyDerivativeForm(_Form):
    """The filtered difference: bandwidth B (1/s) ``(nv, nv)``."""

    ARRAYS = (("bandwidth", 2),)
    model: pin.Model
    bandwidth: np.ndarray


@dataclass(frozen=True, eq=False)
class BackwardDifferenceForm(_Form):
    """(y ⊖ w)/h with the observer's own period h (s)."""

    model: pin.Model
    h: float


@dataclass(frozen=True, eq=False)
class KalmanForm(_Form):
    """The steady-state Kalman filter of period h (s), gains K_q (1), K_v (1/s) ``(nv,)``."""

    ARRAYS = (("K_q", 1), ("K_v", 1))
    model: pin.Model
    h: float
    K_q: np.ndarray
    K_v: np.ndarray


@dataclass(frozen=True, eq=False)
class HighGainForm(_Form):
    """The high-gain observer: ε (s), α = (α₁, α₂) and, at a period h, its per-joint sampled map
    ``transition`` = e^{A h} ``(2, 2)`` (None in continuous time)."""

    ARRAYS = (("alpha", 1), ("transition", 2))
    model: pin.Model
    epsilon: float
    alpha: np.ndarray
    transition: np.ndarray | None


@dataclass(frozen=True, eq=False)
class TrueVelocityForm(_Form):
    """The plant's own q̇ (the loop passes it)."""

    model: pin.Model


@dataclass(frozen=True, eq=False)
class ModelBasedForm(_Form):
    """The model-based observer: L_p (1/s), L_v (1/s²) ``(nv, nv)``."""

    ARRAYS = (("L_p", 2), ("L_v", 2))
    model: pin.Model
    L_p: np.ndarray
    L_v: np.ndarray


ObserverForm = (
    LinearObserverForm
    | DirtyDerivativeForm
    | BackwardDifferenceForm
    | KalmanForm
    | HighGainForm
    | TrueVelocityForm
    | ModelBasedForm
)


# ---------------------------------------------------------------------- plant, sensor, actuator
@dataclass(frozen=True, eq=False)
class PinocchioPlantForm(_Form):
    """The RK4 hold of ABA on ``model`` (armature included): damping b (N·m·s/rad), friction
    f_c (N·m) ``(nv,)``, friction_velocity v_s (rad/s), a constant disturbance (N·m) or None."""

    ARRAYS = (("damping", 1), ("friction", 1), ("disturbance", 1))
    model: pin.Model
    damping: np.ndarray
    friction: np.ndarray
    friction_velocity: float
    disturbance: np.ndarray | None


@dataclass(frozen=True, eq=False)
class EncoderForm(_Form):
    """Quantisation step per joint ``(nv,)`` (rad, 0 = exact) and delay (samples); the noise is
    drawn in Python (:meth:`armtrack.parts.sensors.encoder.Encoder.noise`)."""

    ARRAYS = (("resolution", 1),)
    resolution: np.ndarray
    delay: int


@dataclass(frozen=True, eq=False)
class ActuatorForm(_Form):
    """Effort limits (N·m) and rate limit (N·m/s) ``(nv,)`` or None, delay (samples)."""

    ARRAYS = (("limits", 1), ("rate_limit", 1))
    limits: np.ndarray | None
    rate_limit: np.ndarray | None
    delay: int


#: every form, by the name it has on both sides
FORMS: tuple[type[_Form], ...] = (
    BacksteppingForm,
    SlotineLiForm,
    ComputedTorqueForm,
    PDGravityForm,
    TorqueLimitedForm,
    DisturbanceObserverForm,
    FrictionFeedforwardForm,
    IntegralBacksteppingForm,
    AdaptiveBacksteppingForm,
    LinearObserverForm,
    DirtyDerivativeForm,
    BackwardDifferenceForm,
    KalmanForm,
    HighGainForm,
    TrueVelocityForm,
    ModelBasedForm,
    PinocchioPlantForm,
    EncoderForm,
    ActuatorForm,
)


def changes_rule(part: object, cls: type, *methods: str) -> bool:
    """Whether ``type(part)`` replaces any of ``cls``'s ``methods``: a subclass that changes the
    rule has no compiled form (the C++ form is ``cls``'s rule, not the subclass's)."""
    return any(getattr(type(part), m) is not getattr(cls, m) for m in methods)
