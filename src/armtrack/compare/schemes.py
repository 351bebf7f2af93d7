"""The schemes compared: a controller and a velocity source, built at one observer bandwidth ω.

Every scheme is one entry of :data:`SCHEMES`. Its ``build(case, model, scenario, ω)`` returns
``(controller, observer)`` on ``model`` (the controller's model of the arm). Same-bandwidth
rules (ω = 30 rad/s, the paper's L_d, unless stated): the paper's Λ1, K1 wherever a controller
has them; every observer or filter with its error poles at ω:

==================== ============================================= ==========================
scheme               controller + velocity source                  ω sets
==================== ============================================= ==========================
paper                backstepping (14) + linear observer (15)      L_d = ω
true_velocity        backstepping (14) + the plant's q̇             (none: the yardstick)
backward_difference  backstepping (14) + (qₖ − qₖ₋₁)/h             (none: Nyquist)
dirty_derivative     backstepping (14) + B/(s + B) difference      B = ω
kalman               backstepping (14) + steady-state Kalman       poles |s| = ω (q_a = ω⁴Rh)
high_gain            backstepping (14), saturated at the effort    ε = 1/ω, α = (2, 1)
                     limits + Khalil's high-gain observer
model_based          backstepping (14) + model-based observer      L_p = 2ω, L_v = ω²
slotine_li           Slotine–Li + linear observer (15)             L_d = ω; Λ = Λ1, K_D = K1
computed_torque      computed torque + dirty derivative            B = ω; poles −Λ1, −30
pd_gravity           PD + gravity + dirty derivative               B = ω; K_p = K1Λ1, K_d = K1
==================== ============================================= ==========================

The Kalman filter's measurement variance is the scenario's encoder error, Δ²/12 + σ² (a
floor of 1e-12 rad² for exact measurements); its gain depends on q_a/R only, so ω fixes it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from armtrack._validation import did_you_mean
from armtrack.compare.robots import RobotCase
from armtrack.compare.scenarios import Scenario
from armtrack.errors import UnknownNameError
from armtrack.parts.controllers import (
    BacksteppingController,
    ComputedTorqueController,
    Controller,
    PDGravityController,
    SlotineLiController,
    TorqueLimited,
)
from armtrack.parts.observers import (
    BackwardDifferenceObserver,
    DirtyDerivativeObserver,
    HighGainObserver,
    KalmanVelocityObserver,
    LinearVelocityObserver,
    ModelBasedObserver,
    Observer,
    TrueVelocity,
)
from armtrack.parts.observers.kalman import encoder_variance
from armtrack.robot import Robot

#: the same-bandwidth column's ω (rad/s): the paper's L_d
SAME_BANDWIDTH = 30.0
#: the tuned column's grid over ω (rad/s), for every scheme with an ω
BANDWIDTH_GRID = (30.0, 100.0, 300.0, 1000.0)

Builder = Callable[[RobotCase, Robot, Scenario, float], tuple[Controller, Observer]]


@dataclass(frozen=True)
class Scheme:
    """A compared scheme: ``build`` gives (controller, observer); ``tunable``: ω matters;
    ``sampled_only``: the velocity source exists only at a sample rate."""

    name: str
    label: str
    build: Builder
    tunable: bool = True
    sampled_only: bool = False


def _backstepping(case: RobotCase, model: Robot) -> BacksteppingController:
    return BacksteppingController(model, case.Lambda1, case.K1)


def _measurement_variance(scenario: Scenario) -> float:
    step = 2 * np.pi / 2**scenario.encoder_bits if scenario.encoder_bits else 0.0
    return max(encoder_variance(step, scenario.noise_std), 1e-12)


def _pd_gains(case: RobotCase, w: float) -> tuple[np.ndarray, np.ndarray]:
    """Computed-torque K_p = w Λ1, K_d = Λ1 + w I: error poles at −Λ1 and −w."""
    lam = case.Lambda1.matrix
    return lam * w, lam + w * np.eye(lam.shape[0])


SCHEMES: dict[str, Scheme] = {
    s.name: s
    for s in (
        Scheme(
            "paper",
            "paper: backstepping + linear observer",
            lambda c, m, s, w: (_backstepping(c, m), LinearVelocityObserver(m, w)),
        ),
        Scheme(
            "true_velocity",
            "backstepping + true q̇ (yardstick)",
            lambda c, m, s, w: (_backstepping(c, m), TrueVelocity(m)),
            tunable=False,
        ),
        Scheme(
            "backward_difference",
            "backstepping + backward difference",
            lambda c, m, s, w: (_backstepping(c, m), BackwardDifferenceObserver(m, s.rate)),
            tunable=False,
            sampled_only=True,
        ),
        Scheme(
            "dirty_derivative",
            "backstepping + dirty derivative",
            lambda c, m, s, w: (_backstepping(c, m), DirtyDerivativeObserver(m, w)),
        ),
        Scheme(
            "kalman",
            "backstepping + Kalman filter",
            lambda c, m, s, w: (
                _backstepping(c, m),
                KalmanVelocityObserver.with_bandwidth(m, s.rate, w, _measurement_variance(s)),
            ),
            sampled_only=True,
        ),
        Scheme(
            "high_gain",
            "saturated backstepping + high-gain observer",
            lambda c, m, s, w: (TorqueLimited(_backstepping(c, m), c.effort_limits), HighGainObserver(m, 1.0 / w)),
        ),
        Scheme(
            "model_based",
            "backstepping + model-based observer",
            lambda c, m, s, w: (_backstepping(c, m), ModelBasedObserver(m, 2 * w, w * w)),
        ),
        Scheme(
            "slotine_li",
            "Slotine–Li + linear observer",
            lambda c, m, s, w: (SlotineLiController(m, c.Lambda1, c.K1), LinearVelocityObserver(m, w)),
        ),
        Scheme(
            "computed_torque",
            "computed torque + dirty derivative",
            lambda c, m, s, w: (
                ComputedTorqueController(m, *_pd_gains(c, SAME_BANDWIDTH)),
                DirtyDerivativeObserver(m, w),
            ),
        ),
        Scheme(
            "pd_gravity",
            "PD + gravity + dirty derivative",
            lambda c, m, s, w: (
                PDGravityController(m, c.K1.matrix @ c.Lambda1.matrix, c.K1.matrix),
                DirtyDerivativeObserver(m, w),
            ),
        ),
    )
}


def resolve_schemes(names: object) -> list[Scheme]:
    """Schemes by name (all of :data:`SCHEMES` for ``None``)."""
    if names is None:
        return list(SCHEMES.values())
    out = []
    for name in names:  # type: ignore[union-attr]
        if name not in SCHEMES:
            raise UnknownNameError(f"unknown scheme '{name}'{did_you_mean(name, SCHEMES)}; known: {', '.join(SCHEMES)}")
        out.append(SCHEMES[name])
    return out
