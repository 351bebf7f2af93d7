"""Local stability of the sampled (digital) closed loop: the spectral radius of its one-period map.

Summary and reasoning: docs/derivations.md, section 3. Re-exported by
:mod:`armtrack.analysis.sampled`; it lives here because :func:`armtrack.simulate` runs it as
a pre-check (imports flow analysis → simulation, never back).

The sampled loop of :func:`armtrack.simulate` (``mode="sampled"``, period h = 1/rate) maps the
state (q, q̇, s) at tₖ to the state at tₖ₊₁ by one call of :class:`armtrack.simulation.period.Period`:
observer velocity, controller torque held over [tₖ, tₖ₊₁), the observer's discrete rule, and
the plant's step (``substeps`` classical RK4 steps of eq. 2 for the default plant).

This module evaluates exactly that map (the same per-run forms of the same controller,
observer and plant as the simulator) and linearises it around the reference, in the error
coordinates E = (q ⊖ q_d, q̇ − q̇_d, s) ∈ R^{2n+m}, by central finite differences, where s
``(m,)`` is the observer's tangent displacement (``Observer.retract``) from its state at the
reference, ``initial_state(q_d, q̇_d)`` (for eq. 15, m = n and s = q̂ ⊖ q_d):

    Eₖ₊₁ ≈ J(tₖ, h) Eₖ,   J ∈ R^{(2n+m)×(2n+m)}.

Any observer can be linearised this way; the difference of two observer states is taken by
the difference of their positions and, for the rest of the tangent, of the raw state vectors
(exact for the observers shipped here, whose extra states are plain vectors).

With the reference frozen at tₖ, the loop is locally stable iff the spectral radius
ρ(J) = max |eig J| < 1. ρ is evaluated at a few instants along the reference; the largest
stable period h_max (ρ(h) < 1 for all instants) is found by bracketing and bisection.

This frozen-time test is exact for a constant reference (a posture) and a good predictor for a
reference that dwells near the instants checked. For a moving reference ρ ≥ 1 at one instant
only means the errors grow while the reference is near there: a short passage may end in
recovery (e.g. the paper's Case 1 at 100 Hz, unstable for t ≲ 1.2 s only), so the verdict
separates "ρ < 1 everywhere checked", "ρ ≥ 1 everywhere checked" and the mixed case.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, PAPER_LD, Gain, GainLike
from armtrack.parts.controllers import BacksteppingController, Controller
from armtrack.parts.controllers.stateful import HeldState, is_stateful
from armtrack.parts.observers import LinearVelocityObserver, Observer
from armtrack.parts.plants import PinocchioPlant, Plant
from armtrack.reference import Reference
from armtrack.robot import Robot
from armtrack.simulation.period import Period
from armtrack.simulation.stability_result import H_CAP, H_MIN, SampledCheck
from armtrack.trajectories import Trajectory

#: By default the loop is linearised at this many instants spread evenly over [0, t_final].
DEFAULT_INSTANTS = 5
_EPS = 1e-6  # finite-difference step in the error coordinates (rad, rad/s)
_BISECT_RTOL = 1e-3


class SampledLoopWarning(UserWarning):
    """The linearised sampled loop is predicted unstable at the requested rate (ρ ≥ 1)."""


# ---------------------------------------------------------------------------- the one-period map
class _Map:
    """The sampled loop's one-period map in error coordinates: one :class:`~armtrack.simulation.period.Period`
    of the per-run forms of the controller, the observer and the plant."""

    def __init__(
        self,
        robot: Robot,
        controller: Controller,
        observer: Observer,
        trajectory: Trajectory,
        substeps,
        plant: Plant | None = None,
    ):
        self.robot, self.ctrl, self.obs, self.traj = robot, controller, observer, trajectory
        self.plant = PinocchioPlant.ideal(robot) if plant is None else plant
        self.model = robot.model
        self.neutral = pin.neutral(self.model)
        self.nv = robot.nv
        self.m = observer.tangent_size
        self.substeps = int(substeps)

    def reference(self, t: float) -> Reference:
        th, v, a = self.traj.evaluate(t)
        return Reference(pin.integrate(self.model, self.neutral, th), v, a)

    def jacobian(self, t: float, h: float, eps: float = _EPS) -> np.ndarray:
        """J = ∂Eₖ₊₁/∂Eₖ at E = 0, ``(2n + m, 2n + m)``, by central differences."""
        n, m, model, obs = self.nv, self.m, self.model, self.obs
        ref, ref_next = self.reference(t), self.reference(t + h)
        s_ref = obs.initial_state(ref.q, ref.v)
        s_next = obs.initial_state(ref_next.q, ref_next.v)
        nq_pos = len(obs.position(s_ref))
        plant = self.plant.start(h, self.substeps)
        # a controller with a state of its own is linearised with that state held at its start value
        ctrl = HeldState(self.ctrl) if is_stateful(self.ctrl) else self.ctrl.start(h)  # type: ignore[arg-type]

        def error_after(E: np.ndarray) -> np.ndarray:
            q = pin.integrate(model, ref.q, E[:n])
            v = ref.v + E[n : 2 * n]
            run = obs.start(ref.q, h, v_hat0=ref.v)
            run.state = obs.retract(s_ref, E[2 * n :])
            q1, v1, _dx, _vh, _tau = Period(observer=run, controller=ctrl, plant=plant)(t, q, v, ref, ref_next)
            s1 = run.state
            ds_pos = pin.difference(model, obs.position(s_next), obs.position(s1))
            ds_rest = (np.asarray(s1) - np.asarray(s_next))[nq_pos:]
            return np.concatenate([pin.difference(model, ref_next.q, q1), v1 - ref_next.v, ds_pos, ds_rest])

        J = np.empty((2 * n + m, 2 * n + m))
        for i in range(2 * n + m):
            d = np.zeros(2 * n + m)
            d[i] = eps
            J[:, i] = (error_after(d) - error_after(-d)) / (2 * eps)
        return J

    def rho(self, times: Sequence[float], h: float) -> list[float]:
        return [float(np.abs(np.linalg.eigvals(self.jacobian(t, h))).max()) for t in times]


# ---------------------------------------------------------------------------- checks
def _times(t_lin: float | Sequence[float] | None, t_final: float) -> tuple[float, ...]:
    if t_lin is None:
        t_final = _validation.real(t_final, "t_final", minimum=0.0, strict=False, expected="a finite time ≥ 0 (s)")
        return tuple(float(t) for t in np.linspace(0.0, t_final, DEFAULT_INSTANTS))
    try:
        times = tuple(float(t) for t in np.atleast_1d(np.asarray(t_lin, dtype=float)).ravel())
    except (TypeError, ValueError):
        times = ()
    if not times or not all(np.isfinite(times)):
        raise ConfigError(f"t_lin must be one or more finite times (s), got {t_lin!r}")
    return times


def _check_inputs(
    robot: Robot, observer: object, trajectory: Trajectory, rate: object, substeps: object
) -> tuple[float, float, int]:
    """Validate what the one-period map needs; returns ``(rate, h, substeps)``."""
    if not isinstance(observer, Observer):
        raise ConfigError(f"the sampled-loop check needs an armtrack Observer, got {type(observer).__name__}")
    rate = _validation.real(rate, "rate", minimum=0.0, expected="a positive frequency in Hz")
    steps = _validation.integer(substeps, "substeps", minimum=1)
    trajectory.check_size(robot.nv, f"robot '{robot.name}'")
    return rate, 1.0 / rate, steps


def largest_stable_period(loop: _Map, times: Sequence[float], h: float, rho_h: float | None = None) -> float:
    """The largest period with ρ < 1 at every instant, by bracketing from ``h`` (×2 or ÷2)
    and bisection in log h to a relative accuracy of 1e-3. ``inf`` if stable up to 1 s, ``0``
    if unstable down to 1e-7 s.

    ρ(h) need not be monotone; the value returned is a stable period next to an unstable one.
    """

    def stable(hh: float) -> bool:
        return max(loop.rho(times, hh)) < 1.0

    ok = (rho_h < 1.0) if rho_h is not None else stable(h)
    if ok:
        lo, hi = h, 2.0 * h
        while stable(hi):
            lo, hi = hi, 2.0 * hi
            if lo > H_CAP:
                return float("inf")
    else:
        lo, hi = 0.5 * h, h
        while not stable(lo):
            lo, hi = 0.5 * lo, lo
            if lo < H_MIN:
                return 0.0
    while hi / lo > 1.0 + _BISECT_RTOL:
        mid = np.sqrt(lo * hi)
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return float(lo)


def check_loop(
    robot: Robot,
    controller: Controller,
    observer: Observer,
    trajectory: Trajectory,
    rate: float,
    *,
    t_lin: float | Sequence[float] | None = None,
    t_final: float = 10.0,
    substeps: int = 1,
    find_h_max: bool = True,
    plant: Plant | None = None,
) -> SampledCheck:
    """ρ of the sampled loop of ``controller`` + ``observer`` at ``rate`` (Hz), and optionally
    its largest stable period. Any observer (linearised numerically, see the module); ``plant``
    default ``PinocchioPlant.ideal(robot)``."""
    rate, h, substeps = _check_inputs(robot, observer, trajectory, rate, substeps)
    times = _times(t_lin, t_final)
    loop = _Map(robot, controller, observer, trajectory, substeps, plant)
    rhos = loop.rho(times, h)
    rho = max(rhos)
    h_max = largest_stable_period(loop, times, h, rho) if find_h_max else None
    rate_min = None if h_max is None else (0.0 if np.isinf(h_max) else (np.inf if h_max == 0 else 1.0 / h_max))
    return SampledCheck(
        robot=robot.name,
        rate=rate,
        h=h,
        times=times,
        rho_per_time=tuple(rhos),
        rho=float(rho),
        stable=bool(rho < 1.0),
        unstable_everywhere=bool(min(rhos) >= 1.0),
        h_max=h_max,
        rate_min=None if rate_min is None else float(rate_min),
        discretization=str(observer.describe().get("discretization", "own rule")),
        substeps=int(substeps),
        controller=controller.describe(),
        observer=observer.describe(),
    )


def one_period_jacobian(
    robot: Robot,
    controller: Controller,
    observer: Observer,
    trajectory: Trajectory,
    t: float,
    rate: float,
    *,
    substeps: int = 1,
) -> np.ndarray:
    """J = ∂Eₖ₊₁/∂Eₖ, ``(2n + m, 2n + m)``, of the sampled loop's one-period map at time ``t`` (s),
    in the error coordinates E = (q ⊖ q_d, q̇ − q̇_d, s) about E = 0 (for eq. 15, m = n and
    s = q̂ ⊖ q_d, rad)."""
    _, h, substeps = _check_inputs(robot, observer, trajectory, rate, substeps)
    t = _validation.real(t, "t", expected="a finite time (s)")
    return _Map(robot, controller, observer, trajectory, substeps).jacobian(t, h)


def sampled_loop_check(
    robot: Robot,
    trajectory: Trajectory,
    Lambda1: GainLike | Gain = PAPER_LAMBDA1,
    K1: GainLike | Gain = PAPER_K1,
    L_d: GainLike | Gain = PAPER_LD,
    rate: float = 1000.0,
    *,
    t_lin: float | Sequence[float] | None = None,
    t_final: float = 10.0,
    discretization: str = "euler",
    substeps: int = 1,
    find_h_max: bool = True,
) -> SampledCheck:
    """Spectral radius of the linearised sampled loop (backstepping controller (14) + linear
    observer (15)) at ``rate`` (Hz), linearised about the reference at the instants ``t_lin``
    (s), and the largest stable period (see the module docstring).

    Args:
        robot, trajectory: the plant and its reference.
        Lambda1, K1, L_d: gains (scalar, diagonal or ``(n, n)``).
        rate: sampling rate (Hz).
        t_lin: instant(s) of the reference at which to linearise (s); default 5 instants
            spread evenly over [0, t_final].
        t_final: duration of the run the check is for (s), used for the default instants.
        discretization: the observer's rule, ``"euler"`` or ``"exact"``.
        substeps: RK4 steps of the plant per period, as in :func:`armtrack.simulate`.
        find_h_max: also search the largest stable period (bisection).
    """
    controller = BacksteppingController(robot, Lambda1, K1)
    observer = LinearVelocityObserver(robot, L_d, discretization=discretization)
    return check_loop(
        robot,
        controller,
        observer,
        trajectory,
        rate,
        t_lin=t_lin,
        t_final=t_final,
        substeps=substeps,
        find_h_max=find_h_max,
    )


def warn_if_unstable(
    robot: Robot,
    controller: Controller,
    observer: object,
    trajectory: Trajectory,
    rate: float,
    *,
    t_lin: float | Sequence[float] | None = None,
    t_final: float = 10.0,
    substeps: int = 1,
    stacklevel: int = 2,
    plant: Plant | None = None,
) -> SampledCheck | None:
    """Warn (:class:`SampledLoopWarning`) if the sampled loop at ``rate`` is predicted unstable.

    Only for the pair :class:`BacksteppingController` + :class:`LinearVelocityObserver`
    (anything else: returns ``None`` without checking). The check linearises at the instants
    ``t_lin`` (default 5 over [0, t_final]) and searches the largest stable rate only when
    ρ ≥ 1; for a 7-joint arm it costs about 0.02 s when stable, 0.3 s when not.

    Returns:
        The :class:`SampledCheck`, or ``None`` if the pair is not supported.
    """
    if not (isinstance(controller, BacksteppingController) and isinstance(observer, LinearVelocityObserver)):
        return None
    check = check_loop(
        robot, controller, observer, trajectory, rate, t_lin=t_lin, t_final=t_final, substeps=substeps,
        find_h_max=False, plant=plant,
    )  # fmt: skip
    if check.stable:
        return check
    loop = _Map(robot, controller, observer, trajectory, substeps, plant)
    h_max = largest_stable_period(loop, check.times, check.h, check.rho)
    from dataclasses import replace

    rate_min = np.inf if h_max == 0 else 1.0 / h_max
    check = replace(check, h_max=h_max, rate_min=float(rate_min))
    if h_max == 0.0:
        advice = "the continuous-time loop is itself unstable about this reference: change the gains"
    else:
        advice = (
            f"the largest stable rate found is {1.0 / h_max:.5g} Hz (h_max = {1e3 * h_max:.4g} ms); raise the rate, "
            "lower K1 or L_d, or use LinearVelocityObserver(discretization='exact')"
        )
    bad = [f"{t:g}" for t, r in zip(check.times, check.rho_per_time, strict=True) if r >= 1.0]
    where = "at every instant checked" if check.unstable_everywhere else f"at t = {', '.join(bad)} s"
    warnings.warn(
        f"sampled loop of robot '{robot.name}' predicted UNSTABLE at {rate:g} Hz: the one-period map linearised "
        f"about the reference has spectral radius ρ = {check.rho:.4g} ≥ 1 {where}; {advice}",
        SampledLoopWarning,
        stacklevel=stacklevel,
    )
    return check


__all__ = [
    "DEFAULT_INSTANTS",
    "SampledCheck",
    "SampledLoopWarning",
    "check_loop",
    "largest_stable_period",
    "one_period_jacobian",
    "sampled_loop_check",
    "warn_if_unstable",
]
