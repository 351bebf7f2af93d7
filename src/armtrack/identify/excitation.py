"""Excitation design (``armtrack excite``): a periodic Fourier series per joint
(:class:`~armtrack.trajectories.fourier.FourierSeries`, Swevers, Ganseman, Tükel, De Schutter &
Van Brussel, IEEE T-RA 1997) whose base regressor is as well conditioned as the limits allow.

Decision variables: the coefficients a_jl, b_jl (2 H nv numbers; the start posture s and the
base frequency f₀ are given). Problem, solved by SLSQP (``scipy.optimize.minimize``)::

    minimise   log κ(Y_B(q(t), q̇(t), q̈(t)) D⁻¹)          over one period, :data:`OBJECTIVE_POINTS` times
    subject to Σₗ l a_jl = 0,  Σₗ l² b_jl = 0               (at rest at t = 0 and after every period)
               q_min,j + m ≤ q_j(t) ≤ q_max,j − m           (position limits with margin m,
               |q_j(t) − s_j| ≤ A_j                          and an optional range A about the start)
               |q̇_j(t)| ≤ α v_max,j,  |q̈_j(t)| ≤ a_max,j    (velocity fraction α, acceleration limit)
               |τ_j(t)| ≤ β τ_max,j                         (the nominal model's RNEA, effort fraction β)

κ is the condition number of the base regressor (inertial, friction and rotor-inertia columns of
:mod:`~armtrack.identify.regressor`, reduced to the base parameters of
:mod:`~armtrack.identify.base`) with unit-norm columns D, so it does not depend on units. q, q̇
and q̈ are linear in the coefficients, so every kinematic limit is a linear inequality, imposed
on a grid of :data:`CONSTRAINT_POINTS_PER_HARMONIC` H points per period; the torque limit is a
nonlinear one on the same grid, with its exact Jacobian from Pinocchio's RNEA derivatives
(∂τ/∂x = ∂τ/∂q ∂q/∂x + ∂τ/∂q̇ ∂q̇/∂x + M ∂q̈/∂x). The result is checked on a 1 ms grid
afterwards and shrunk towards s until no limit is crossed between grid points. The initial
coefficients are seeded random numbers decaying like 1/l, projected onto the rest conditions
and scaled inside the limits.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from armtrack.errors import ConfigError
from armtrack.identify.base import base_parameters
from armtrack.identify.estimate import condition
from armtrack.identify.regressor import ModelTerms, Regressor
from armtrack.models.friction import DEFAULT_VELOCITY_SCALE
from armtrack.robot import Robot
from armtrack.trajectories.fourier import FourierSeries

#: times per period at which κ is evaluated, per harmonic
OBJECTIVE_POINTS = 12
#: times per period, per harmonic, at which the limits are imposed
CONSTRAINT_POINTS_PER_HARMONIC = 10
#: spacing of the final check of the limits (s)
CHECK_DT = 1e-3
#: the optimiser's torque bound, as a share of the one asked for (the rest absorbs its round-off)
TORQUE_SAFETY = 0.98


@dataclass(frozen=True)
class ExcitationSettings:
    """The excitation's settings (units: s, Hz, rad, rad/s, rad/s²).

    Attributes:
        duration: at least this long (s); rounded up to whole periods 1/f₀.
        harmonics: H ≥ 1; base_frequency: f₀ (Hz).
        start: s ``(nv,)``, the posture at rest at the start and end (default the robot's reference posture).
        position_margin: m (rad) kept from each position limit.
        amplitude: A, the largest |q_j − s_j| (rad), one value or one per joint; default none (the
            limits alone). A box about a posture known to be free keeps the arm away from
            obstacles and from itself, which the excitation does not model.
        velocity_fraction: α of the URDF velocity limits, in (0, 1].
        max_acceleration: a_max, one value or one per joint (rad/s²).
        torque_fraction: the nominal model's torque stays below this fraction of the effort limits.
        terms: the model's per-joint terms (friction, armature) whose columns count in κ.
        iterations: SLSQP's iteration limit; seed: of the initial coefficients.
    """

    duration: float = 40.0
    harmonics: int = 5
    base_frequency: float = 0.1
    start: tuple[float, ...] | None = None
    position_margin: float = 0.1
    amplitude: float | tuple[float, ...] | None = None
    velocity_fraction: float = 0.5
    max_acceleration: float | tuple[float, ...] = 3.0
    torque_fraction: float = 0.5
    terms: ModelTerms = field(default_factory=ModelTerms)
    iterations: int = 100
    seed: int = 0

    def __post_init__(self) -> None:
        positive = {"duration": self.duration, "base_frequency": self.base_frequency,
                    "velocity_fraction": self.velocity_fraction, "torque_fraction": self.torque_fraction}  # fmt: skip
        for name, x in positive.items():
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not np.isfinite(x) or x <= 0:
                raise ConfigError(f"excitation {name} must be a positive number, got {x!r}")
        if self.velocity_fraction > 1 or self.torque_fraction > 1:
            raise ConfigError("excitation velocity_fraction and torque_fraction must lie in (0, 1]")
        if self.duration * self.base_frequency < 1 - 1e-9:
            raise ConfigError(
                f"excitation duration {self.duration:g} s is shorter than one period 1/f0 = "
                f"{1 / self.base_frequency:g} s; lengthen it or raise --base-frequency"
            )
        for name, x in (("harmonics", self.harmonics), ("iterations", self.iterations), ("seed", self.seed)):
            if isinstance(x, bool) or not isinstance(x, int) or x < (1 if name != "seed" else 0):
                raise ConfigError(f"excitation {name} must be a whole number ≥ {1 if name != 'seed' else 0}, got {x!r}")
        if not (np.isfinite(self.position_margin) and self.position_margin >= 0):
            raise ConfigError(f"excitation position_margin must be ≥ 0 rad, got {self.position_margin!r}")
        if self.amplitude is not None:
            amp = np.atleast_1d(np.asarray(self.amplitude, dtype=float))
            if not np.all(np.isfinite(amp)) or np.any(amp <= 0):
                raise ConfigError(f"excitation amplitude must be positive (rad), got {self.amplitude!r}")
        acc = np.atleast_1d(np.asarray(self.max_acceleration, dtype=float))
        if not np.all(np.isfinite(acc)) or np.any(acc <= 0):
            raise ConfigError(f"excitation max_acceleration must be positive (rad/s²), got {self.max_acceleration!r}")

    @property
    def periods(self) -> int:
        return int(np.ceil(self.duration * self.base_frequency - 1e-9))


class _Bases:
    """The linear maps from one joint's coefficients [a; b] ``(2H,)`` to q − s, q̇, q̈ at times t."""

    def __init__(self, t: np.ndarray, f0: float, H: int) -> None:
        w = 2 * np.pi * f0 * np.arange(1, H + 1)
        s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))
        self.q = np.hstack([s, c - 1.0])
        self.v = np.hstack([w * c, -w * s])
        self.a = np.hstack([-(w**2) * s, -(w**2) * c])

    def states(self, x: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ ``(T, nv)`` for the stacked coefficients ``x`` ``(nv, 2H)``."""
        return start + self.q @ x.T, self.v @ x.T, self.a @ x.T


def _limits(robot: Robot, s: ExcitationSettings, start: np.ndarray) -> dict[str, np.ndarray]:
    lo, hi = robot.position_limits
    lo, hi = lo + s.position_margin, hi - s.position_margin
    bad = np.flatnonzero((start < lo) | (start > hi))
    if s.amplitude is not None and not bad.size:
        amp = np.broadcast_to(np.asarray(s.amplitude, dtype=float), (robot.nv,))
        lo, hi = np.maximum(lo, start - amp), np.minimum(hi, start + amp)
    if bad.size:
        j = int(bad[0])
        raise ConfigError(
            f"excitation start: joint '{robot.joint_names[j]}' starts at {start[j]:.4g} rad, not inside its limits "
            f"less the {s.position_margin:g} rad margin [{lo[j]:.4g}, {hi[j]:.4g}]; choose --start inside them or a "
            "smaller --position-margin"
        )
    vmax = robot.velocity_limits
    if np.any(vmax <= 0):
        j = int(np.argmax(vmax <= 0))
        raise ConfigError(
            f"joint '{robot.joint_names[j]}' has no velocity limit in the URDF (0); excite needs one to bound the "
            "motion"
        )
    acc = np.broadcast_to(np.asarray(s.max_acceleration, dtype=float), (robot.nv,)).copy()
    return {"lower": lo, "upper": hi, "velocity": s.velocity_fraction * vmax, "acceleration": acc}


def _constraint_matrix(basis: _Bases, lim: dict[str, np.ndarray], start: np.ndarray, H: int):
    """G, h with G x + h ≥ 0 for the stacked coefficients x ``(nv 2H,)`` (limits on the grid)."""
    nv = len(start)
    rows, rhs = [], []
    for j in range(nv):
        for P, upper, lower in ((basis.q, lim["upper"][j] - start[j], start[j] - lim["lower"][j]),
                                (basis.v, lim["velocity"][j], lim["velocity"][j]),
                                (basis.a, lim["acceleration"][j], lim["acceleration"][j])):  # fmt: skip
            finite = np.isfinite(upper) and np.isfinite(lower)
            if not finite:
                continue
            block = np.zeros((P.shape[0], nv * 2 * H))
            block[:, 2 * H * j : 2 * H * (j + 1)] = P
            rows += [-block, block]
            rhs += [np.full(P.shape[0], upper), np.full(P.shape[0], lower)]
    return np.vstack(rows), np.concatenate(rhs)


def _equality_matrix(nv: int, H: int) -> np.ndarray:
    k = np.arange(1, H + 1, dtype=float)
    E = np.zeros((2 * nv, 2 * H * nv))
    for j in range(nv):
        E[2 * j, 2 * H * j : 2 * H * j + H] = k
        E[2 * j + 1, 2 * H * j + H : 2 * H * (j + 1)] = k**2
    return E


def _initial(nv: int, H: int, seed: int, E: np.ndarray, G: np.ndarray, h: np.ndarray) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = (rng.standard_normal((nv, 2 * H)) / np.tile(np.arange(1, H + 1), 2)).reshape(-1)
    x -= E.T @ np.linalg.solve(E @ E.T, E @ x)  # onto the rest conditions
    Gx = G @ x
    need = -Gx > 0
    ratio = np.min(h[need] / -Gx[need]) if need.any() else 1.0
    return 0.8 * min(ratio, 1.0) * x


def design_excitation(robot: Robot, settings: ExcitationSettings = ExcitationSettings()) -> tuple[FourierSeries, dict]:
    """The optimised series and its report (κ before and after, the limits used, peak use of
    each limit, the nominal torque's peak fraction of the effort limits, timings).

    Raises:
        ConfigError: a start outside the limits less the margin, a joint without velocity limit,
            or a motion that cannot respect the torque limit.
    """
    clock = time.perf_counter()
    s, nv, H = settings, robot.nv, settings.harmonics
    start = robot.to_coordinates(robot.reference_configuration()) if s.start is None else np.asarray(s.start, float)
    if start.shape != (nv,):
        raise ConfigError(
            f"excitation start needs {nv} values (one per joint {list(robot.joint_names)}), got {start.shape}"
        )
    lim = _limits(robot, s, start)
    v_s = DEFAULT_VELOCITY_SCALE if s.terms.friction_velocity == "auto" else s.terms.friction_velocity
    regressor = Regressor(robot, replace(s.terms, friction_velocity=v_s))  # the Coulomb column's v_s: the plant's
    base = base_parameters(regressor)
    period = 1.0 / s.base_frequency
    points = max(OBJECTIVE_POINTS * H, 2 * base.rank // nv + 4)  # enough rows for every base parameter
    obj = _Bases(np.arange(points) * period / points, s.base_frequency, H)
    con = _Bases(np.linspace(0, period, CONSTRAINT_POINTS_PER_HARMONIC * H), s.base_frequency, H)
    G, h = _constraint_matrix(con, lim, start, H)
    E = _equality_matrix(nv, H)

    def log_kappa(x: np.ndarray) -> float:
        q, v, a = obj.states(x.reshape(nv, 2 * H), start)
        conf = np.stack([robot.to_configuration(th) for th in q]) if robot.has_continuous_joints else q
        return _log_condition(regressor.matrix(conf, v, a)[:, base.independent])

    x0 = _initial(nv, H, s.seed, E, G, h)
    torque = _TorqueLimit(robot, con, start, TORQUE_SAFETY * s.torque_fraction)
    x = _optimise(log_kappa, x0, G, h, E, torque, s.iterations)
    series, shrink = _within_limits(robot, x.reshape(nv, 2 * H), start, lim, s)
    kappas = [_kappa(regressor, base, robot, obj, z, start) for z in (x0, series_x(series))]
    report = _report(robot, series, s, lim, kappas, regressor, base, shrink, time.perf_counter() - clock)
    return series, report


def _log_condition(Yb: np.ndarray) -> float:
    """log κ of ``Yb`` with unit-norm columns, from the eigenvalues of its Gram matrix (r × r:
    cheaper than an SVD of the tall matrix, and exact enough for κ below 1e7)."""
    norms = np.linalg.norm(Yb, axis=0)
    Yn = Yb / np.where(norms > 0, norms, 1.0)
    eig = np.linalg.eigvalsh(Yn.T @ Yn)
    return 0.5 * float(np.log(eig[-1] / eig[0])) if eig[0] > 1e-14 * eig[-1] else 0.5 * float(np.log(1e14))


def series_x(series: FourierSeries) -> np.ndarray:
    """The stacked coefficients ``(nv 2H,)`` of ``series`` (the optimiser's variables)."""
    return np.hstack([series.a, series.b]).reshape(-1)


class _TorqueLimit:
    """β τ_max,j ∓ τ_j(t_i) ≥ 0 on the grid of ``basis``, with the nominal model's RNEA, and its Jacobian."""

    def __init__(self, robot: Robot, basis: _Bases, start: np.ndarray, fraction: float) -> None:
        import pinocchio as pin

        self.pin, self.robot, self.basis, self.start = pin, robot, basis, start
        self.model, self.data = robot.model, robot.model.createData()
        effort = robot.effort_limits
        self.bound = np.where(effort > 0, fraction * effort, np.inf)
        self.checked = np.isfinite(self.bound)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        nv = self.robot.nv
        q, v, a = self.basis.states(x.reshape(nv, -1), self.start)
        tau = np.stack([self.pin.rnea(self.model, self.data, self.robot.to_configuration(q[i]), v[i], a[i])
                        for i in range(len(q))])[:, self.checked]  # fmt: skip
        b = self.bound[self.checked]
        return np.concatenate([(b - tau).ravel(), (b + tau).ravel()])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        nv, B = self.robot.nv, self.basis
        q, v, a = B.states(x.reshape(nv, -1), self.start)
        rows = []
        for i in range(len(q)):
            dq, dv, M = self.pin.computeRNEADerivatives(
                self.model, self.data, self.robot.to_configuration(q[i]), v[i], a[i]
            )
            M = np.triu(M) + np.triu(M, 1).T
            # ∂τ/∂x[:, block j] = dq[:, j] Pq_i + dv[:, j] Pv_i + M[:, j] Pa_i
            d = dq[:, :, None] * B.q[i] + dv[:, :, None] * B.v[i] + M[:, :, None] * B.a[i]
            rows.append(d.reshape(nv, -1)[self.checked])
        J = np.stack(rows).reshape(-1, x.size)
        return np.vstack([-J, J])


def _optimise(fun, x0: np.ndarray, G: np.ndarray, h: np.ndarray, E: np.ndarray, torque, iterations: int) -> np.ndarray:
    from scipy.optimize import minimize

    constraints = [
        {"type": "eq", "fun": lambda x: E @ x, "jac": lambda x: E},
        {"type": "ineq", "fun": lambda x: G @ x + h, "jac": lambda x: G},
        {"type": "ineq", "fun": torque, "jac": torque.jacobian},
    ]
    x0 = _torque_feasible(x0, torque)
    res = minimize(fun, x0, method="SLSQP", constraints=constraints, options={"maxiter": iterations, "ftol": 1e-6})
    ok = np.all(G @ res.x + h >= -1e-6) and np.all(torque(res.x) >= -1e-3)
    x = res.x if ok and fun(res.x) <= fun(x0) else x0
    return x - E.T @ np.linalg.solve(E @ E.T, E @ x)  # exactly at rest at the ends


def _torque_feasible(x: np.ndarray, torque) -> np.ndarray:
    """``x`` shrunk (×0.8 at a time) until the torque limit holds on the grid.

    Raises:
        ConfigError: not even a small motion about the start fits.
    """
    for _ in range(40):
        if np.all(torque(x) >= 0):
            return x
        x = 0.8 * x
    raise ConfigError(
        "the nominal model needs more than the allowed fraction of the effort limits even at rest at the start "
        "posture; choose another --start (one the arm holds easily) or a larger --torque-fraction"
    )


def _within_limits(robot: Robot, x: np.ndarray, start: np.ndarray, lim: dict, s: ExcitationSettings):
    """The series, shrunk towards ``start`` until every limit holds on a 1 ms grid and the
    nominal torque stays within ``torque_fraction`` of the effort limits; and the factor used."""
    H = s.harmonics
    t = np.arange(0.0, 1.0 / s.base_frequency + CHECK_DT / 2, CHECK_DT)
    fine = _Bases(t, s.base_frequency, H)
    q, v, a = fine.states(x, start)
    dev = np.abs(q - start)
    room = np.where(q > start, lim["upper"] - start, start - lim["lower"])
    ratios = [1.0, *(room[dev > 0] / dev[dev > 0]).tolist(),
              *(lim["velocity"] / np.maximum(np.abs(v).max(axis=0), 1e-300)).tolist(),
              *(lim["acceleration"] / np.maximum(np.abs(a).max(axis=0), 1e-300)).tolist()]  # fmt: skip
    factor = min(ratios)
    effort = robot.effort_limits
    for _ in range(100):
        qs, vs, acs = fine.states(factor * x, start)
        conf = np.stack([robot.to_configuration(th) for th in qs[::10]])
        tau = np.stack([robot.inverse_dynamics(c, vv, aa) for c, vv, aa in zip(conf, vs[::10], acs[::10], strict=True)])
        use = np.abs(tau).max(axis=0) / np.where(effort > 0, effort, np.inf)
        if use.max() <= s.torque_fraction:
            break
        factor *= 0.98
    else:
        raise ConfigError(
            f"the nominal model needs more than {s.torque_fraction:.0%} of the effort limits even for a small motion "
            "about the start; choose another --start (closer to a posture the arm holds easily)"
        )
    xs = factor * x
    series = FourierSeries(start, xs[:, :H], xs[:, H:], s.base_frequency, s.periods, robot.joint_names)
    return series, factor


def _kappa(regressor, base, robot, basis: _Bases, x: np.ndarray, start: np.ndarray) -> float:
    """κ (by SVD) of the unit-column base regressor over the grid of ``basis``."""
    q, v, a = basis.states(x.reshape(robot.nv, -1), start)
    conf = np.stack([robot.to_configuration(th) for th in q])
    return condition(regressor.matrix(conf, v, a)[:, base.independent])


def _report(robot, series, s, lim, kappas, regressor, base, shrink, elapsed) -> dict[str, Any]:
    t = np.arange(0.0, series.duration + CHECK_DT / 2, CHECK_DT * 10)
    q, v, a = series.evaluate_many(t)
    tau = np.stack(
        [robot.inverse_dynamics(robot.to_configuration(qq), vv, aa) for qq, vv, aa in zip(q, v, a, strict=True)]
    )
    effort = robot.effort_limits
    return {
        "condition_number": kappas[1],
        "initial_condition_number": kappas[0],
        "base_parameters": base.rank,
        "columns": list(regressor.terms.joint_terms),
        "duration_s": series.duration,
        "periods": series.periods,
        "band_hz": series.band,
        "limits": {
            "position_lower": lim["lower"].tolist(),
            "position_upper": lim["upper"].tolist(),
            "position_margin": s.position_margin,
            "amplitude": s.amplitude,
            "velocity": lim["velocity"].tolist(),
            "velocity_fraction": s.velocity_fraction,
            "acceleration": lim["acceleration"].tolist(),
            "torque_fraction": s.torque_fraction,
        },
        "peak_velocity_fraction": (np.abs(v).max(axis=0) / lim["velocity"]).tolist(),
        "peak_acceleration_fraction": (np.abs(a).max(axis=0) / lim["acceleration"]).tolist(),
        "peak_torque_fraction_nominal": (np.abs(tau).max(axis=0) / np.where(effort > 0, effort, np.inf)).tolist(),
        "range": (q.max(axis=0) - q.min(axis=0)).tolist(),
        "shrink_factor": shrink,
        "seed": s.seed,
        "design_time_s": elapsed,
    }


__all__ = ["ExcitationSettings", "design_excitation"]
