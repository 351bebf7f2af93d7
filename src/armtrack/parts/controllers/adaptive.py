"""Adaptive backstepping with the velocity observer: eq. (14) whose model is a parameter
estimate θ̂, updated on-line through the joint-torque regressor with q̂̇ in place of q̇.

The model part of eq. (14), τ_m = M q̈_r + C(q, q̂̇) q̇_r + G, with the feed-forward on
q̈_r = q̈_d − Λ1 (q̂̇ − q̇_d) as in Slotine and Li's adaptive law (the adaptation's Lyapunov
argument needs it; eq. (14) writes M q̈_d), is linear in the standard
parameters π (10 per body, Pinocchio's ``computeJointTorqueRegressor`` order m, mx, my, mz,
Ixx, Ixy, Iyy, Ixz, Iyz, Izz, the columns ``armtrack identify`` uses). With rnea(q, w, α) =
Y(q, w, α) π, the polarisation identity of the RNEA form (docs/derivations.md, section 1)
gives it as two regressor calls:

    Y_m = 2 Y(q, (q̂̇ + q̇_r)/(2√2), q̈_r/2) − Y(q, (q̂̇ − q̇_r)/2, 0)      so τ_m = Y_m π

Friction adds per joint b_j q̇_r,j + f_c,j tanh(q̇_r,j / v_s) (on q̇_r, known without noise;
the columns of identify's damping and friction). With θ = [π, b, f_c] ``(p,)``,

    τ   = Y_a(q, q̂̇, q̇_r, q̈_r) θ̂ − z1 − K1 (q̂̇ − q̇_r)            (14) with the model θ̂
    θ̂̇  = −Γ Y_aᵀ (q̂̇ − q̇_r) − σ (θ̂ − θ⁰)                        gradient law on ŝ = q̂̇ − q̇_r
    θ̂  ← Π(θ̂)                                                    after every step

Π projects onto the physically consistent set: each body's pseudo-inertia J(π_b) ``(4, 4)``
(Wensing et al. 2017) has its eigenvalues clipped to at least ε λ_max(J(π_b⁰)) (ε = 1e-6;
one batched ``eigvalsh`` per sample, an ``eigh`` only for a body outside), friction clipped
to ≥ 0. The Lyapunov argument (with q̇ it is Slotine–Li's) and what q̂̇ costs are in
docs/derivations.md (section "Adaptive backstepping"). Γ = γ diag(g_i²), g_i a scale of each
parameter (its nominal magnitude, at least 1e-2 of its kind's largest), so that one γ (1/(N·m·s))
adapts masses and inertias at comparable rates. σ ≥ 0 (1/s, ``leakage``; default 0) is the
σ-modification of Ioannou and Kokotović: a leak towards the model's parameters θ⁰ that bounds
θ̂ when the error ŝ carries what no θ explains (in a sampled loop, the hold's lag and the
observer's error correlate with the regressor and the plain gradient drifts); it trades the
convergence θ̂ → θ for that bound (at rest θ̂ settles where Γ Y_aᵀ ŝ = −σ (θ̂ − θ⁰)).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.errors import ConfigError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, Gain, GainLike
from armtrack.models.friction import DEFAULT_VELOCITY_SCALE
from armtrack.parts.compiled import AdaptiveBacksteppingForm, changes_rule
from armtrack.parts.controllers.stateful import StatefulController, StatefulRun
from armtrack.parts.gain_ops import gain_product
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot

_C_U = 0.5 / np.sqrt(2.0)
#: the floor of each body's pseudo-inertia eigenvalues, relative to its nominal largest one
EPSILON = 1e-6


def pseudo_inertias(p: np.ndarray) -> np.ndarray:
    """J ``(nb, 4, 4)`` of the bodies' parameters ``(nb, 10)`` (Pinocchio's order):
    J = [[½ tr(I) 𝟙 − I, h], [hᵀ, m]] with I the inertia about the body frame, h = m c."""
    nb = len(p)
    inertia = np.empty((nb, 3, 3))
    inertia[:, 0, 0], inertia[:, 1, 1], inertia[:, 2, 2] = p[:, 4], p[:, 6], p[:, 9]
    inertia[:, 0, 1] = inertia[:, 1, 0] = p[:, 5]
    inertia[:, 0, 2] = inertia[:, 2, 0] = p[:, 7]
    inertia[:, 1, 2] = inertia[:, 2, 1] = p[:, 8]
    J = np.zeros((nb, 4, 4))
    J[:, :3, :3] = 0.5 * np.trace(inertia, axis1=1, axis2=2)[:, None, None] * np.eye(3) - inertia
    J[:, :3, 3] = J[:, 3, :3] = p[:, 1:4]
    J[:, 3, 3] = p[:, 0]
    return J


def parameters_of(J: np.ndarray) -> np.ndarray:
    """The bodies' 10 parameters ``(nb, 10)`` of pseudo-inertias J ``(nb, 4, 4)``: m = J₄₄,
    h = J[:3, 3], I = tr(Σ) 𝟙 − Σ."""
    sigma = J[:, :3, :3]
    inertia = np.trace(sigma, axis1=1, axis2=2)[:, None, None] * np.eye(3) - sigma
    return np.stack(
        [J[:, 3, 3], J[:, 0, 3], J[:, 1, 3], J[:, 2, 3], inertia[:, 0, 0], inertia[:, 0, 1], inertia[:, 1, 1],
         inertia[:, 0, 2], inertia[:, 1, 2], inertia[:, 2, 2]], axis=1,
    )  # fmt: skip


class AdaptiveBacksteppingController(StatefulController):
    """Eq. (14) on an adapted model θ̂ = [π̂, b̂, f̂_c] (see the module); state θ̂ ``(p,)``.

    Args:
        robot: the controller's model of the arm; its inertias, damping and friction are θ̂(0).
        Lambda1, K1: the gains of eq. (14).
        gamma: γ > 0, the adaptation gain (scaled per parameter, see the module); 0 freezes θ̂.
        friction: adapt b and f_c per joint (columns q̇_r and tanh(q̇_r / v_s)).
        friction_velocity: v_s (rad/s) of the Coulomb columns.
        leakage: σ ≥ 0 (1/s), the σ-modification's leak towards the model's parameters θ⁰.
    """

    PARAMETERS = declare(
        Lambda1=Kind.GAIN,
        K1=Kind.MASS_GAIN,
        gamma=Kind.NUMBER,
        friction=Kind.BOOL,
        friction_velocity=Kind.NUMBER,
        leakage=Kind.NUMBER,
    )

    def __init__(
        self,
        robot: Robot,
        Lambda1: GainLike | Gain = PAPER_LAMBDA1,
        K1: GainLike | Gain = PAPER_K1,
        *,
        gamma: float = 1.0,
        friction: bool = True,
        friction_velocity: float = DEFAULT_VELOCITY_SCALE,
        leakage: float = 0.0,
    ) -> None:
        if isinstance(gamma, bool) or not np.isfinite(gamma) or gamma < 0:
            raise ConfigError(f"AdaptiveBacksteppingController: gamma must be a finite number ≥ 0, got {gamma!r}")
        if not isinstance(friction, bool):
            raise ConfigError(f"AdaptiveBacksteppingController: friction must be true or false, got {friction!r}")
        if isinstance(friction_velocity, bool) or not np.isfinite(friction_velocity) or friction_velocity <= 0:
            raise ConfigError(
                f"AdaptiveBacksteppingController: friction_velocity must be > 0 (rad/s), got {friction_velocity!r}"
            )
        if isinstance(leakage, bool) or not np.isfinite(leakage) or leakage < 0:
            raise ConfigError(
                f"AdaptiveBacksteppingController: leakage must be a finite number ≥ 0 (1/s), got {leakage!r}"
            )
        self.leakage = float(leakage)
        model = robot.model
        self.robot, self.gamma, self.friction, self.v_s = robot, float(gamma), friction, float(friction_velocity)
        self.Lambda1, self.K1 = Gain.of(Lambda1, robot.nv, "Lambda1"), Gain.of(K1, robot.nv, "K1")
        self._L1x, self._Kx = gain_product(self.Lambda1), gain_product(self.K1)
        self.nb, self.nv = model.njoints - 1, robot.nv
        inertial = np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)])
        joint = [np.asarray(model.damping, float), np.asarray(model.friction, float)] if friction else []
        self.nominal = np.concatenate([inertial, *joint])
        self.state_size = self.nominal.size
        effort = np.asarray(robot.effort_limits, dtype=float)
        self.rates = self.gamma * _scales(self.nominal, self.nb, effort if friction else None) ** 2
        J0 = pseudo_inertias(inertial.reshape(self.nb, 10))
        self.floor = EPSILON * np.linalg.eigvalsh(J0)[:, -1]
        self._model, self._data = model, model.createData()
        self._flat = robot.nq == robot.nv
        self._zero = np.zeros(self.nv)

    # ------------------------------------------------------------------ the rule, once
    def regressor(self, q: np.ndarray, v_hat: np.ndarray, v_r: np.ndarray, a_d: np.ndarray) -> np.ndarray:
        """Y_a ``(nv, p)``: M a + C(q, q̂̇) q̇_r + G + friction on q̇_r = Y_a θ (see the module;
        the law passes a = q̈_r)."""
        model, data = self._model, self._data
        u, d = (v_hat + v_r) * _C_U, 0.5 * (v_hat - v_r)
        Y1 = pin.computeJointTorqueRegressor(model, data, q, u, 0.5 * a_d).copy()
        Y2 = pin.computeJointTorqueRegressor(model, data, q, d, self._zero)
        Y = 2.0 * Y1 - Y2
        if not self.friction:
            return Y
        return np.hstack([Y, np.diag(v_r), np.diag(np.tanh(v_r / self.v_s))])

    def _errors(self, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> tuple[np.ndarray, ...]:
        """z1, q̇_r, ŝ = q̂̇ − q̇_r and q̈_r = q̈_d − Λ1 (q̂̇ − q̇_d) ``(nv,)`` each."""
        z1 = q - ref.q if self._flat else pin.difference(self._model, ref.q, q)
        v_r = ref.v - self._L1x(z1)
        return z1, v_r, v_hat - v_r, ref.a - self._L1x(v_hat - ref.v)

    def initial_state(self, q, v_hat):
        return self.nominal.copy()

    def torque_with(self, t, q, v_hat, ref, state):
        z1, v_r, s, a_r = self._errors(q, v_hat, ref)
        return self.regressor(q, v_hat, v_r, a_r).dot(state) - z1 - self._Kx(s)

    def state_derivative(self, t, q, v_hat, ref, state, tau):
        _z1, v_r, s, a_r = self._errors(q, v_hat, ref)
        return self.update(self.regressor(q, v_hat, v_r, a_r), s, state)

    def update(self, Y: np.ndarray, s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """θ̂̇ = −Γ Y_aᵀ ŝ − σ (θ̂ − θ⁰) ``(p,)`` from Y_a ``(nv, p)``, ŝ ``(nv,)`` and θ̂ ``(p,)``."""
        grad = -self.rates * Y.T.dot(s)
        return grad - self.leakage * (theta - self.nominal) if self.leakage > 0.0 else grad

    def state_step(self, t, q, v_hat, ref, state, tau, h):
        return self.project(state + h * self.state_derivative(t, q, v_hat, ref, state, tau))

    def project(self, theta: np.ndarray) -> np.ndarray:
        """Π(θ): each body's pseudo-inertia eigenvalues ≥ its floor, friction ≥ 0 (see the module)."""
        n = 10 * self.nb
        J = pseudo_inertias(theta[:n].reshape(self.nb, 10))
        low = np.linalg.eigvalsh(J)[:, 0] < self.floor
        out = theta
        if low.any():
            lam, V = np.linalg.eigh(J[low])
            lam = np.maximum(lam, self.floor[low, None])
            J[low] = np.einsum("bij,bj,bkj->bik", V, lam, V)
            out = theta.copy()
            out[:n] = parameters_of(J).reshape(-1)
        if self.friction and np.any(theta[n:] < 0):
            out = out.copy() if out is theta else out
            out[n:] = np.maximum(out[n:], 0.0)
        return out

    # ------------------------------------------------------------------ per-run form
    def start(self, h: float) -> StatefulRun:
        return _Run(self, h)

    def native_form(self) -> AdaptiveBacksteppingForm | None:
        """The law, the gradient step and the projection for the compiled sample period (sampled
        loop; continuous mode integrates θ̂ in Python): Λ1, K1 ``(nv, nv)``, friction and v_s, θ̂(0)
        (``nominal``), the rates γ g_i² and the bodies' eigenvalue floors. None in a subclass that
        changes the rule, and with a ``leakage`` σ > 0 (the compiled step has no σ-modification: the
        rule then runs in Python). The compiled run returns θ̂ after its last period (the report's
        ``parameters_end``)."""
        methods = ("regressor", "_errors", "torque_with", "state_step", "project", "start", "initial_state", "update")
        if self.leakage > 0.0 or changes_rule(self, AdaptiveBacksteppingController, *methods):
            return None
        return AdaptiveBacksteppingForm(
            model=self._model, Lambda1=self.Lambda1.matrix, K1=self.K1.matrix, friction=self.friction,
            friction_velocity=self.v_s, nominal=self.nominal, rates=self.rates, floor=self.floor,
        )  # fmt: skip

    def describe(self) -> dict:
        return {
            "controller": "AdaptiveBacksteppingController",
            "Lambda1": self.Lambda1.to_list(),
            "K1": self.K1.to_list(),
            "gamma": self.gamma,
            "friction": self.friction,
            "friction_velocity": self.v_s,
            "leakage": self.leakage,
            "parameters": self.state_size,
        }

    def report_state(self, state: np.ndarray) -> dict | None:
        return {"parameters_start": self.nominal.tolist(), "parameters_end": np.asarray(state).tolist()}


class _Run(StatefulRun):
    """Per-run form: one regressor evaluation per sample serves the torque and the update."""

    def __init__(self, ctrl: AdaptiveBacksteppingController, h: float) -> None:
        super().__init__(ctrl, h)
        self._Y: np.ndarray | None = None
        self._s: np.ndarray | None = None

    def torque(self, t, q, v_hat, ref):
        ctrl: AdaptiveBacksteppingController = self.controller  # type: ignore[assignment]
        if self.state is None:
            self.state = ctrl.nominal.copy()
        z1, v_r, s, a_r = ctrl._errors(q, v_hat, ref)
        Y = ctrl.regressor(q, v_hat, v_r, a_r)
        self._Y, self._s = Y, s
        return Y.dot(self.state) - z1 - ctrl._Kx(s)

    def advance(self, t, y, ref, tau, ref_next, v_hat) -> None:
        ctrl: AdaptiveBacksteppingController = self.controller  # type: ignore[assignment]
        if self._Y is None or self._s is None or self.state is None:
            raise RuntimeError("advance() before torque(): the Period computes the torque of a sample first")
        self.state = ctrl.project(self.state + self.h * ctrl.update(self._Y, self._s, self.state))
        self.t = t + self.h


def _scales(nominal: np.ndarray, nb: int, effort: np.ndarray | None) -> np.ndarray:
    """g_i: each body parameter's magnitude, at least 1e-2 of the largest of its kind (masses,
    first moments, inertias); damping and Coulomb friction: at least 1 % of the joint's effort
    limit τ_max,j, at most 1 (N·m, N·m·s/rad), since a URDF often gives no friction."""
    g = np.abs(nominal).astype(float)
    body = g[: 10 * nb].reshape(nb, 10)
    for cols in ((0,), (1, 2, 3), (4, 5, 6, 7, 8, 9)):
        kind = body[:, cols]
        body[:, cols] = np.maximum(kind, 1e-2 * kind.max())
    g[: 10 * nb] = body.reshape(-1)
    if effort is not None:
        nv = effort.size
        floor = np.where(np.isfinite(effort) & (effort > 0), np.minimum(0.01 * effort, 1.0), 1.0)
        for lo in (10 * nb, 10 * nb + nv):
            g[lo : lo + nv] = np.maximum(g[lo : lo + nv], floor)
    return np.maximum(g, 1e-6)


__all__ = ["AdaptiveBacksteppingController", "parameters_of", "pseudo_inertias"]
