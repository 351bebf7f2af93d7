"""The paper's law (14) with a momentum-based disturbance observer on the velocity estimate q̂̇.

The controller's model of the arm is M̂ q̈ + Ĉ q̇ + Ĝ = τ + τ_d, with τ_d ``(nv,)`` (N·m) the
torque it does not model: friction, model error, an external push. With the generalized
momentum p̂ = M̂(q) q̂̇ (the observer's q̂̇ in place of q̇) the residual of De Luca and Mattone
(2003) is

    r(t) = K_O (p̂(t) − σ(t)),    σ̇ = τ + Ĉ(q, q̂̇)ᵀ q̂̇ − Ĝ(q) + r,    σ(0) = p̂(0)

with K_O = diag(ω_d) the observer's bandwidth (1/s). With q̂̇ = q̇ it is the first-order filter
ṙ = K_O (τ_d − r) of the lumped disturbance, whatever the motion (no acceleration is needed,
because Ṁ = Ĉ + Ĉᵀ); with the estimate, r also carries K_O M̂ (q̂̇ − q̇) and the terms it
drives, derived in docs/derivations.md (section "Disturbance observer"). It is used three ways:

* compensation: τ = τ₁₄ − dz_δ(r) (``compensate = true``, the default), eq. (14) plus the
  estimate, where dz_δ(r)_j = sign(r_j) max(|r_j| − δ_j, 0) leaves out the part of r within the
  ``deadband`` δ (N·m; default 0: all of r), the residual's own noise from a quantised q;
  with ``fade_in`` T_f > 0 (s) the compensation is φ(t) dz_δ(r), φ the smoothstep 3x² − 2x³,
  x = clip(t / T_f, 0, 1): the residual's response to the observer's start error (a momentum
  M̂(q₀) (q̂̇(0) − q̇(0)) that r feeds back as a torque impulse, docs/derivations.md §5.1) is
  left out while it lasts;
* collision detection: joint j is in contact when |r_j| exceeds ``threshold[j]`` (N·m); the
  first such sample (time, joint, residual) is in ``result.info["controller"]``;
* the payload at rest: :func:`payload_mass` fits a mass at a point of a frame to the residual.

Sampled form (period h), with τₖ the torque delivered over the period (held, so its integral is
exact) and the model's drift βₖ = Ĉ(qₖ, q̂̇ₖ)ᵀ q̂̇ₖ − Ĝ(qₖ) integrated by the two-step
Adams–Bashforth rule (the rectangle rule's error, h²/2 β̇ per period, is a bias of (h/2) β̇ in r,
of the order of the torques that set a 1 kHz loop's tracking error):

    σₖ₊₁ = σₖ + h (τₖ + rₖ) + (h/2) (3 βₖ − βₖ₋₁),    rₖ = K_O (p̂ₖ − σₖ)

so rₖ₊₁ = (1 − ω_d h) rₖ + ω_d h τ_d + O(h³); ω_d h ≤ 1 is required (1 is the dead-beat
estimate). The state is s = [σ, βₖ₋₁] ``(2 nv,)``; continuous mode integrates σ̇ and holds β.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, Gain, GainLike
from armtrack.parts.compiled import DisturbanceObserverForm, changes_rule
from armtrack.parts.controllers.backstepping import BacksteppingController
from armtrack.parts.controllers.stateful import StatefulController, StatefulRun
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


class DisturbanceObserverController(StatefulController):
    r"""Eq. (14) minus the momentum residual r (see the module); state [σ, β_prev] ``(2 nv,)``.

        τ = M̂ q̈_d + Ĉ(q, q̂̇) q̇_r − z1 − K1 (q̂̇ − q̇_r) + Ĝ − r          (14) − r
        r = K_O (M̂(q) q̂̇ − σ)

    Args:
        robot: the controller's model of the arm (M̂, Ĉ, Ĝ).
        Lambda1, K1: the gains of eq. (14) (as :class:`BacksteppingController`).
        bandwidth: ω_d (1/s), one number or one per joint, > 0.
        compensate: subtract r from the torque (False: observe and detect only).
        deadband: δ (N·m), one number or one per joint, ≥ 0: the torque subtracts dz_δ(r), r
            beyond δ (the residual itself, its detection and its series are r).
        threshold: |r_j| above which joint j is reported in contact (N·m), one number or one
            per joint; None: no detection.
        detect_after: the time (s) from which the threshold is watched (the observer's start
            transient, where q̂̇ has not yet met q̇, is not a contact).
        fade_in: T_f (s), ≥ 0: the compensation is faded in as φ(t) = 3x² − 2x³, x = t / T_f
            clipped to [0, 1] (0: no fade); t from the run's first sample. A Python-only rule:
            a controller with T_f > 0 has no compiled form.
    """

    PARAMETERS = declare(
        Lambda1=Kind.GAIN,
        K1=Kind.MASS_GAIN,
        bandwidth=Kind.PER_JOINT,
        compensate=Kind.BOOL,
        deadband=Kind.PER_JOINT,
        threshold=Kind.PER_JOINT,
        detect_after=Kind.NUMBER,
        fade_in=Kind.NUMBER,
    )

    def __init__(
        self,
        robot: Robot,
        Lambda1: GainLike | Gain = PAPER_LAMBDA1,
        K1: GainLike | Gain = PAPER_K1,
        *,
        bandwidth: float | np.ndarray = 50.0,
        compensate: bool = True,
        deadband: float | np.ndarray = 0.0,
        threshold: float | np.ndarray | None = None,
        detect_after: float = 0.0,
        fade_in: float = 0.0,
    ) -> None:
        names = robot.joint_names
        self.law = BacksteppingController(robot, Lambda1, K1, form="matrix")
        self.robot, self.Lambda1, self.K1 = robot, self.law.Lambda1, self.law.K1
        self.bandwidth = _validation.per_joint(bandwidth, robot.nv, "bandwidth", labels=names)
        if np.any(self.bandwidth <= 0):
            raise ConfigError(
                f"DisturbanceObserverController: bandwidth must be > 0 (1/s), got {self.bandwidth.tolist()}"
            )
        if not isinstance(compensate, bool):
            raise ConfigError(f"DisturbanceObserverController: compensate must be true or false, got {compensate!r}")
        self.compensate = compensate
        self.deadband = _validation.per_joint(deadband, robot.nv, "deadband", labels=names)
        if not np.all(self.deadband >= 0):
            raise ConfigError(
                f"DisturbanceObserverController: deadband must be ≥ 0 (N·m), got {self.deadband.tolist()}"
            )
        self.threshold = (
            None if threshold is None else _validation.per_joint(threshold, robot.nv, "threshold", labels=names)
        )
        if self.threshold is not None and np.any(self.threshold <= 0):
            raise ConfigError(
                f"DisturbanceObserverController: threshold must be > 0 (N·m), got {self.threshold.tolist()}"
            )
        self.detect_after = _validation.real(
            detect_after, "DisturbanceObserverController: detect_after", "a time ≥ 0 in s", minimum=0.0, strict=False
        )
        self.fade_in = _validation.real(
            fade_in, "DisturbanceObserverController: fade_in", "a time ≥ 0 in s", minimum=0.0, strict=False
        )
        self.state_size = 2 * robot.nv
        self._model, self._data = robot.model, robot.model.createData()

    # ------------------------------------------------------------------ the rule, once
    def momentum(self, q: np.ndarray, v_hat: np.ndarray) -> np.ndarray:
        """p̂ = M̂(q) q̂̇ ``(nv,)`` (N·m·s)."""
        return self.law.mass_matrix(q).dot(v_hat)

    def residual(self, q: np.ndarray, v_hat: np.ndarray, state: np.ndarray) -> np.ndarray:
        """r = K_O (p̂ − σ) ``(nv,)`` (N·m): the estimate of τ_d."""
        return self.bandwidth * (self.momentum(q, v_hat) - state[: self.robot.nv])

    def drift(self, q: np.ndarray, v_hat: np.ndarray) -> np.ndarray:
        """Ĉ(q, q̂̇)ᵀ q̂̇ − Ĝ(q) ``(nv,)`` (N·m): the model's part of ṗ besides τ."""
        model, data = self._model, self._data
        C = pin.computeCoriolisMatrix(model, data, q, v_hat)
        return C.T.dot(v_hat) - pin.computeGeneralizedGravity(model, data, q)

    def initial_state(self, q, v_hat):
        return np.concatenate([self.momentum(q, v_hat), self.drift(q, v_hat)])

    def torque_with(self, t, q, v_hat, ref, state):
        tau = self.law.torque(t, q, v_hat, ref)
        return tau - self.compensation(self.residual(q, v_hat, state), t) if self.compensate else tau

    def fade(self, t: float) -> float:
        """φ(t) = 3x² − 2x³, x = clip(t / T_f, 0, 1) (1 without a fade-in): the compensation's
        weight at t (s) from the run's first sample."""
        if self.fade_in <= 0.0:
            return 1.0
        x = min(max(t / self.fade_in, 0.0), 1.0)
        return x * x * (3.0 - 2.0 * x)

    def compensation(self, r: np.ndarray, t: float = float("inf")) -> np.ndarray:
        """φ(t) dz_δ(r) ``(nv,)`` (N·m): the part of the residual r beyond the dead band δ, faded
        in over T_f (t in s from the run's first sample; the default: after the fade)."""
        out = r if not np.any(self.deadband) else np.sign(r) * np.maximum(np.abs(r) - self.deadband, 0.0)
        return out if self.fade_in <= 0.0 else self.fade(t) * out

    def state_derivative(self, t, q, v_hat, ref, state, tau):
        d_sigma = tau + self.drift(q, v_hat) + self.residual(q, v_hat, state)
        return np.concatenate([d_sigma, np.zeros(self.robot.nv)])

    def state_step(self, t, q, v_hat, ref, state, tau, h):
        nv, beta = self.robot.nv, self.drift(q, v_hat)
        sigma = state[:nv] + h * (tau + self.residual(q, v_hat, state)) + (0.5 * h) * (3.0 * beta - state[nv:])
        return np.concatenate([sigma, beta])

    # ------------------------------------------------------------------ per-run form
    def start(self, h: float) -> StatefulRun:
        """One run at period h (s): M̂, Ĉ and Ĝ evaluated once per sample for the law and the
        residual together (the same numbers as the rule above); refuses ω_d h > 1."""
        worst = float(np.max(self.bandwidth)) * h
        if worst > 1.0 + 1e-12:
            raise ConfigError(
                f"DisturbanceObserverController: bandwidth × period = {worst:.3g} > 1 at h = {h:g} s: the sampled "
                f"residual would oscillate or diverge; lower bandwidth to ≤ {1.0 / h:g} 1/s or raise the rate"
            )
        return _Run(self, h)

    def native_form(self) -> DisturbanceObserverForm | None:
        """The law and the residual for the compiled sample period (sampled loop; continuous mode
        integrates the state in Python): Λ1, K1 ``(nv, nv)``, ω_d ``(nv,)``, compensate. None in
        a subclass that changes the rule. The compiled run records r at every sample, and
        :meth:`replay` turns that series into the run's report and ``result.extra``."""
        methods = ("torque_with", "state_step", "start", "initial_state", "residual", "drift", "momentum")
        if self.fade_in > 0.0 or changes_rule(self, DisturbanceObserverController, *methods):
            return None
        law = self.law
        return DisturbanceObserverForm(
            model=law._model, Lambda1=law._L1, K1=law._K, bandwidth=self.bandwidth, compensate=self.compensate,
            deadband=self.deadband,
        )  # fmt: skip

    def replay(self, h: float, residual: np.ndarray) -> StatefulRun:
        """A run of period h (s) whose residual at samples k = 0, 1, … was ``residual``
        ``(samples, nv)`` (N·m; a compiled run's): its peak, last value, first contact and series,
        as the Python run would have watched them (the same :meth:`_Run._watch`)."""
        run = _Run(self, h)
        for k, r in enumerate(np.asarray(residual, dtype=float)):
            run._watch(k * h, r)
        return run

    def describe(self) -> dict:
        d = {
            **self.law.describe(),
            "controller": "DisturbanceObserverController",
            "bandwidth": self.bandwidth.tolist(),
            "compensate": self.compensate,
            "deadband": self.deadband.tolist(),
        }
        if self.fade_in > 0.0:
            d["fade_in"] = self.fade_in
        if self.threshold is not None:
            d["threshold"] = self.threshold.tolist()
        return d

    def report(self, run: StatefulRun) -> dict | None:
        """The residual's peak per joint and the first sample over the threshold (if any)."""
        if not isinstance(run, _Run) or run.peak is None:
            return None
        out: dict = {
            "disturbance_observer": {"bandwidth": self.bandwidth.tolist(), "compensate": self.compensate},
            "residual_peak": run.peak.tolist(),
            "residual_last": run.last.tolist(),
        }
        if self.threshold is not None:
            hit = run.contact
            out["collision"] = {
                "threshold": self.threshold.tolist(),
                "watched_from": self.detect_after,
                "detected": hit is not None,
                "time": None if hit is None else hit[0],
                "joint": None if hit is None else self.robot.joint_names[hit[1]],
                "residual": None if hit is None else hit[2],
            }
        return out


class _Run(StatefulRun):
    """Per-run form: one evaluation of M̂, Ĉ(q, q̂̇), Ĝ per sample serves eq. (14), the residual
    and (in :meth:`advance`) the state's step; it tracks the residual's peak and the first
    sample over the threshold."""

    def __init__(self, ctrl: DisturbanceObserverController, h: float) -> None:
        super().__init__(ctrl, h)
        law = ctrl.law
        self._model, self._data = ctrl.robot.model, ctrl.robot.model.createData()
        self._L1, self._K1, self._K = law._L1x, law._Kx, ctrl.bandwidth
        self._flat = ctrl.robot.nq == ctrl.robot.nv
        self._full = law._crba_is_full
        self._nv = ctrl.robot.nv
        self._drift = np.zeros(ctrl.robot.nv)
        self._r = np.zeros(ctrl.robot.nv)
        self.peak: np.ndarray | None = None
        self._trace: list[np.ndarray] = []
        self.last = np.zeros(ctrl.robot.nv)
        self.contact: tuple[float, int, float] | None = None
        self._threshold, self._compensate, self._after = ctrl.threshold, ctrl.compensate, ctrl.detect_after
        self._t0: float | None = None

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        model, data = self._model, self._data
        M = pin.crba(model, data, q)
        if not self._full:
            M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(model, data, q, v_hat)
        G = pin.computeGeneralizedGravity(model, data, q)
        p = M.dot(v_hat)
        drift = C.T.dot(v_hat) - G
        if self.state is None:
            self.state = np.concatenate([p, drift])
            self._t0 = t
        z1 = q - ref.q if self._flat else pin.difference(model, ref.q, q)
        v_r = ref.v - self._L1(z1)
        s = v_hat - v_r
        tau = M.dot(ref.a) + C.dot(v_r) + G - z1 - self._K1(s)
        r = self._K * (p - self.state[: self._nv])
        self._r, self._drift = r, drift
        self._watch(t, r)
        if not self._compensate:
            return tau
        return tau - self.controller.compensation(r, t - self._t0)  # type: ignore[attr-defined,operator]

    def alarm(self) -> str | None:
        """The contact, once the residual crossed a threshold (see :meth:`_watch`)."""
        if self.contact is None:
            return None
        t, j, r = self.contact
        names = self.controller.robot.joint_names  # type: ignore[attr-defined]
        return (
            f"contact on joint '{names[j]}' at t = {t:.3f} s: disturbance-observer residual {r:.3g} N·m beyond "
            f"its threshold {self._threshold[j]:g} N·m"  # type: ignore[index]
        )

    def series(self) -> dict[str, np.ndarray]:
        """``tau_d_hat``: r at every sample ``(samples, nv)`` (N·m)."""
        return {"tau_d_hat": np.array(self._trace).reshape(len(self._trace), self._nv)}

    def _watch(self, t: float, r: np.ndarray) -> None:
        self._trace.append(r)
        a = np.abs(r)
        self.peak = a if self.peak is None else np.maximum(self.peak, a)
        self.last = r
        if self._threshold is not None and self.contact is None and t >= self._after and np.any(a > self._threshold):
            j = int(np.argmax(a / self._threshold))
            self.contact = (float(t), j, float(r[j]))

    def advance(self, t, y, ref, tau, ref_next, v_hat) -> None:
        nv, h, beta = self._nv, self.h, self._drift
        sigma = self.state[:nv] + h * (tau + self._r) + (0.5 * h) * (3.0 * beta - self.state[nv:])  # type: ignore[index]
        self.state = np.concatenate([sigma, beta])
        self.t = t + h


def payload_mass(
    robot: Robot, frame: str, q: np.ndarray, residual: np.ndarray, *, point: np.ndarray | None = None
) -> float:
    """The mass m (kg) of a payload at ``point`` ``(3,)`` (m, in the frame ``frame``; default its
    origin) that explains the residual r ``(nv,)`` (N·m) measured at rest at q ``(nq,)``:

        r = m a,   a = J_c(q)ᵀ g₀,   m̂ = aᵀ r / aᵀ a

    with J_c ``(3, nv)`` the point's translational Jacobian in the world frame and g₀ the
    model's gravity (m/s²); the payload's weight m g₀ acts at the point, the controller's model
    does not know it (docs/derivations.md, section 5.1). ``residual`` may also be ``(k, nv)``
    at k postures ``q`` ``(k, nq)``: one least-squares fit over all.

    Raises:
        ConfigError: an unknown frame (with the closest names), or postures where gravity
            exerts no torque through the point (aᵀ a = 0).
    """
    from armtrack._validation import did_you_mean

    model = robot.model
    if not model.existFrame(frame):
        names = [f.name for f in model.frames]
        raise ConfigError(f"payload_mass: no frame '{frame}' in robot '{robot.name}'{did_you_mean(frame, names)}")
    fid = model.getFrameId(frame)
    data = model.createData()
    c = np.zeros(3) if point is None else _validation.vector(point, 3, "point")
    qs, rs = np.atleast_2d(q), np.atleast_2d(residual)
    a_all = []
    for qk in qs:
        J = pin.computeFrameJacobian(model, data, qk, fid, pin.LOCAL_WORLD_ALIGNED)
        arm = data.oMf[fid].rotation @ c
        J_c = J[:3] - pin.skew(arm) @ J[3:]
        a_all.append(J_c.T @ model.gravity.linear)
    a = np.concatenate(a_all)
    aa = float(a @ a)
    if aa == 0.0:
        raise ConfigError(f"payload_mass: gravity exerts no torque through frame '{frame}' at these postures")
    return float(a @ rs.reshape(-1) / aa)


__all__ = ["DisturbanceObserverController", "payload_mass"]
