"""The paper's law (14) with a momentum-based disturbance observer on the velocity estimate q̂̇.

The controller's model of the arm is M̂ q̈ + Ĉ q̇ + Ĝ = τ + τ_d, with τ_d ``(nv,)`` (N·m) the
torque it does not model: friction, model error, an external push. The residual of De Luca and
Mattone (2003) is τ_d seen through a first-order low-pass K_O/(s + K_O), K_O = diag(ω_d) the
bandwidth (1/s); with the observer's q̂̇ in place of q̇ it also carries the terms that the
observer's error drives (docs/derivations.md, section 5.1). In continuous time, with the
momentum p̂ = M̂(q) q̂̇ (no acceleration is needed: dM̂/dt = Ĉ + Ĉᵀ, with q̂̇ for q̇):

    r₁ = K_O (p̂ − σ),   σ̇ = τ + (Ĉ + Ĉᵀ)(q, q̂̇) q̂̇ − Ĉ(q, q̇_d) q̇_d − Ĝ(q) + r₁,   σ(0) = p̂(0)
    ṙ₂ = K_O (r₁ − r₂),  r₂(0) = 0                                   (a second filter stage)

so ṙ₁ = K_O (M̂(q) q̂̈ + Ĉ(q, q̇_d) q̇_d + Ĝ(q) − τ − r₁) up to the change of Ṁ̂ between q̇ and
q̂̇: τ_d, what the observer's error adds, and Ĉ(q, q̇) q̇ − Ĉ(q, q̇_d) q̇_d (zero on the reference).

Sampled (period h; τₖ₋₁ the torque delivered over [tₖ₋₁, tₖ), held): the first stage in its
increment form, the model's inertial terms at the period's midpoint on a smoothed
configuration q̄ and the reference's velocity, its gravity at the measured q averaged over the
period:

    uₖ = rnea₀(q̄_m, v_m, (q̂̇ₖ − q̂̇ₖ₋₁)/h) + ½ (Ĝ(qₖ) + Ĝ(qₖ₋₁)) − τₖ₋₁      (N·m)
    r₁,ₖ = r₁,ₖ₋₁ + ω_d h (uₖ − r₁,ₖ₋₁),   r₂,ₖ = r₂,ₖ₋₁ + ω_d h (r₁,ₖ − r₂,ₖ₋₁)
    q̄ₖ₊₁ = q̄ₖ ⊕ h (q̂̇ₖ + γ (qₖ ⊖ q̄ₖ)),   q̄₀ = q₀,   γ = 5 1/s

with q̄_m = q̄ₖ ⊕ (−h/2) q̂̇ₖ₋₁ and v_m = q̇_d − h/2 q̈_d at tₖ (r₁ = r₂ = 0 at the first
sample). uₖ is M̂ q̈ + Ĉ q̇ + Ĝ − τ with q̈ the observer's acceleration over the period: τ_d and
the observer's error terms. Why these arguments: with q̂̇ in the quadratic term, quantisation
noise has a non-zero mean in Ĉ(q, q̂̇) q̂̇, and M̂(qₖ) with the noisy qₖ is correlated with the
noise of Δq̂̇ (torque biases ∝ L_d² and L_d σ²/h); q̄, q̂̇ integrated and pulled to q at the slow
rate γ, carries γ h of the encoder's noise; the midpoint puts the model terms where the held
torque acts (at tₖ they lag it by h/2); rnea₀ is RNEA on the model without gravity
(M̂ a + ĉ(v, v)). One RNEA call and one of gravity per sample;
ω_d h ≤ 1 is required. It is used three ways:

* compensation: τ = τ₁₄ − φ(t) dz_δ(r₂) (``compensate = true``, the default), eq. (14) minus
  the second stage (quantisation noise at high frequency falls by another ω_d/ω), where
  dz_δ(r)_j = sign(r_j) max(|r_j| − δ_j, 0) leaves out the part within the ``deadband`` δ
  (N·m; default 0), and φ(t) = 3x² − 2x³, x = clip(t / T_f, 0, 1), fades it in over
  ``fade_in`` T_f (s; default 0: φ = 1): the residual's response to the observer's start error
  (a momentum M̂(q₀) (q̇(0) − q̂̇(0)) that r returns as a torque impulse) is left out;
* collision detection: joint j is in contact when |r₁,j| exceeds ``threshold[j]`` (N·m); or,
  given the residual's ``noise_covariance`` Σ ``(nv, nv)`` ((N·m)², from a run of normal
  tracking: :func:`noise_covariance`), when the whitened statistic r₁ᵀ Σ⁻¹ r₁ exceeds the single
  ``threshold`` (dimensionless), the joint then being the j of the likeliest single push a e_j,
  the largest (Σ⁻¹ r₁)_j² / (Σ⁻¹)_jj (the
  noise of r₁ is about M̂ times that of an acceleration, correlated across joints: whitened, a
  push on a heavy joint also counts through the light joints it moves). The first such sample
  (time, joint, residual) is in ``result.info["controller"]``;
* the payload at rest: :func:`payload_mass` fits a mass at a point of a frame to the residual.

The state ``(5 nv + nq + 1,)``: sampled, [q̂̇ₖ₋₁, τₖ₋₁, Ĝ(qₖ₋₁), r₁, r₂, q̄ₖ, h] (h = 0 before
the first sample); continuous, [0, 0, 0, σ, r₂, q₀, 0] (σ where r₁ is in the sampled form).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, Gain, GainLike
from armtrack.parts.compiled import DisturbanceObserverForm, changes_rule
from armtrack.parts.controllers.backstepping import BacksteppingController
from armtrack.parts.controllers.detection import checked_covariance, noise_covariance
from armtrack.parts.controllers.payload import payload_mass
from armtrack.parts.controllers.stateful import StatefulController, StatefulRun
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot

#: γ (1/s): the rate at which the smoothed configuration q̄ is pulled to the measured q
SMOOTHING = 5.0


class DisturbanceObserverController(StatefulController):
    r"""Eq. (14) minus the residual's second stage (see the module); state ``(5 nv + nq + 1,)``.

        τ = M̂ q̈_d + Ĉ(q, q̂̇) q̇_r − z1 − K1 (q̂̇ − q̇_r) + Ĝ − φ(t) dz_δ(r₂)      (14) − r₂

    Args:
        robot: the controller's model of the arm (M̂, Ĉ, Ĝ).
        Lambda1, K1: the gains of eq. (14) (as :class:`BacksteppingController`).
        bandwidth: ω_d (1/s), one number or one per joint, > 0 (both stages).
        compensate: subtract r₂ from the torque (False: observe and detect only).
        deadband: δ (N·m), one number or one per joint, ≥ 0: the torque subtracts dz_δ(r₂), r₂
            beyond δ (the residual itself, its detection and its series are unchanged).
        threshold: |r₁,j| above which joint j is reported in contact (N·m), one number or one
            per joint; None: no detection.
        detect_after: the time (s) from which the threshold is watched (the observer's start
            transient, where q̂̇ has not yet met q̇, is not a contact).
        fade_in: T_f (s), ≥ 0: the compensation is faded in as φ(t) = 3x² − 2x³, x = t / T_f
            clipped to [0, 1] (0: no fade); t the run's time (0 at its first sample).
        noise_covariance: Σ ``(nv, nv)`` ((N·m)², symmetric positive definite) of r₁ in normal
            tracking; with it, ``threshold`` is one number, the bound on r₁ᵀ Σ⁻¹ r₁.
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
        noise_covariance=Kind.ROWS,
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
        noise_covariance: np.ndarray | None = None,
    ) -> None:
        names, where = robot.joint_names, "DisturbanceObserverController"
        self.law = BacksteppingController(robot, Lambda1, K1, form="matrix")
        self.robot, self.Lambda1, self.K1 = robot, self.law.Lambda1, self.law.K1
        self.bandwidth = _validation.per_joint(bandwidth, robot.nv, "bandwidth", labels=names)
        if np.any(self.bandwidth <= 0):
            raise ConfigError(f"{where}: bandwidth must be > 0 (1/s), got {self.bandwidth.tolist()}")
        if not isinstance(compensate, bool):
            raise ConfigError(f"{where}: compensate must be true or false, got {compensate!r}")
        self.compensate = compensate
        self.deadband = _validation.per_joint(deadband, robot.nv, "deadband", labels=names)
        if not np.all(self.deadband >= 0):
            raise ConfigError(f"{where}: deadband must be ≥ 0 (N·m), got {self.deadband.tolist()}")
        self.noise_covariance, self._whiten = checked_covariance(noise_covariance, robot.nv, where)
        if self.noise_covariance is not None:
            if threshold is None or np.ndim(threshold) != 0:
                raise ConfigError(
                    f"{where}: with noise_covariance, threshold is one number (the bound on rᵀ Σ⁻¹ r), "
                    f"got {threshold!r}"
                )
            threshold = np.array([float(threshold)])
        else:
            threshold = (
                None if threshold is None else _validation.per_joint(threshold, robot.nv, "threshold", labels=names)
            )
        self.threshold = threshold
        if self.threshold is not None and not np.all(self.threshold > 0):
            raise ConfigError(f"{where}: threshold must be > 0, got {self.threshold.tolist()}")
        self.detect_after = _validation.real(
            detect_after, f"{where}: detect_after", "a time ≥ 0 in s", minimum=0.0, strict=False
        )
        self.fade_in = _validation.real(fade_in, f"{where}: fade_in", "a time ≥ 0 in s", minimum=0.0, strict=False)
        self.state_size = 5 * robot.nv + robot.nq + 1
        self._model, self._data = robot.model, robot.model.createData()
        self._model0 = pin.Model(robot.model)  # the model without gravity: rnea = M̂ a + ĉ(v, v)
        self._model0.gravity = pin.Motion.Zero()
        self._data0 = self._model0.createData()
        self._flat = robot.nq == robot.nv

    # ------------------------------------------------------------------ the rule, once
    def momentum(self, q: np.ndarray, v_hat: np.ndarray) -> np.ndarray:
        """M̂(q) q̂̇ ``(nv,)`` (N·m·s) (p̂ at q = q_d)."""
        return self.law.mass_matrix(q).dot(v_hat)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Ĝ(q) ``(nv,)`` (N·m)."""
        return pin.computeGeneralizedGravity(self._model, self._data, q).copy()

    def increment(self, q: np.ndarray, v_hat: np.ndarray, ref: Reference, state: np.ndarray, h: float) -> np.ndarray:
        """uₖ ``(nv,)`` (N·m) of the sampled form from the state of the previous sample (module)."""
        nv, model = self.robot.nv, self._model
        v_prev, q_bar = state[:nv], state[5 * nv : -1]
        q_m = q_bar - (0.5 * h) * v_prev if self._flat else pin.integrate(model, q_bar, -0.5 * h * v_prev)
        v_m = ref.v - (0.5 * h) * ref.a
        u = pin.rnea(self._model0, self._data0, q_m, v_m, (v_hat - v_prev) / h).copy()  # M̂ a + ĉ, no Ĝ
        return u + 0.5 * (self.gravity(q) + state[2 * nv : 3 * nv]) - state[nv : 2 * nv]

    def smoothed(self, q: np.ndarray, v_hat: np.ndarray, state: np.ndarray, h: float) -> np.ndarray:
        """q̄ₖ₊₁ = q̄ₖ ⊕ h (q̂̇ₖ + γ (qₖ ⊖ q̄ₖ)) ``(nq,)`` (q̄₀ = q₀ before the first step)."""
        q_bar = state[5 * self.robot.nv : -1]
        if self._flat:
            return q_bar + h * (v_hat + SMOOTHING * (q - q_bar))
        return pin.integrate(self._model, q_bar, h * (v_hat + SMOOTHING * pin.difference(self._model, q_bar, q)))

    def stages(
        self, q: np.ndarray, v_hat: np.ndarray, ref: Reference, state: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(r₁, r₂) ``(nv,)`` each (N·m) at this sample from the state of the previous one
        (sampled form; zeros at the first sample, whose state's last entry is 0)."""
        nv, h = self.robot.nv, float(state[-1])
        if h <= 0.0:
            return np.zeros(nv), np.zeros(nv)
        wh = self.bandwidth * h
        r1_prev, r2_prev = state[3 * nv : 4 * nv], state[4 * nv : 5 * nv]
        r1 = r1_prev + wh * (self.increment(q, v_hat, ref, state, h) - r1_prev)
        return r1, r2_prev + wh * (r1 - r2_prev)

    def initial_state(self, q, v_hat):
        nv = self.robot.nv
        state = np.zeros(self.state_size)
        state[3 * nv : 4 * nv] = self.momentum(q, v_hat)  # σ(0) = p̂(0) of the continuous form
        state[5 * nv : -1] = q  # q̄₀ = q₀ of the sampled form
        return state

    def torque_with(self, t, q, v_hat, ref, state):
        tau = self.law.torque(t, q, v_hat, ref)
        if not self.compensate:
            return tau
        nv = self.robot.nv
        r2 = self.stages(q, v_hat, ref, state)[1] if state[-1] > 0.0 else state[4 * nv : 5 * nv]
        return tau - self.compensation(r2, t)

    def fade(self, t: float) -> float:
        """φ(t) = 3x² − 2x³, x = clip(t / T_f, 0, 1) (1 without a fade-in): the compensation's
        weight at the run's time t (s)."""
        if self.fade_in <= 0.0:
            return 1.0
        x = min(max(t / self.fade_in, 0.0), 1.0)
        return x * x * (3.0 - 2.0 * x)

    def compensation(self, r: np.ndarray, t: float = float("inf")) -> np.ndarray:
        """φ(t) dz_δ(r) ``(nv,)`` (N·m): the part of the estimate r beyond the dead band δ, faded
        in over T_f (t the run's time in s; the default: after the fade)."""
        out = r if not np.any(self.deadband) else np.sign(r) * np.maximum(np.abs(r) - self.deadband, 0.0)
        return out if self.fade_in <= 0.0 else self.fade(t) * out

    def exceeds(self, r: np.ndarray) -> int | None:
        """The joint in contact by the residual r₁ ``(nv,)`` (N·m), or None (see the module)."""
        if self.threshold is None:
            return None
        if self._whiten is None:
            a = np.abs(r)
            return int(np.argmax(a / self.threshold)) if np.any(a > self.threshold) else None
        inv, diag = self._whiten
        w = inv @ r  # Σ⁻¹ r; the joint j of the likeliest single push a e_j: max (Σ⁻¹ r)_j² / (Σ⁻¹)_jj
        return int(np.argmax(w * w / diag)) if float(r @ w) > self.threshold[0] else None

    def state_derivative(self, t, q, v_hat, ref, state, tau):
        """[0, 0, 0, σ̇, ṙ₂, 0, 0] of the continuous form (module)."""
        nv, model, data, out = self.robot.nv, self._model, self._data, np.zeros(self.state_size)
        C = pin.computeCoriolisMatrix(model, data, q, v_hat).copy()
        c_d = pin.computeCoriolisMatrix(model, data, q, ref.v).dot(ref.v)
        r1 = self.bandwidth * (self.momentum(q, v_hat) - state[3 * nv : 4 * nv])
        out[3 * nv : 4 * nv] = tau + (C + C.T).dot(v_hat) - c_d - self.gravity(q) + r1
        out[4 * nv : 5 * nv] = self.bandwidth * (r1 - state[4 * nv : 5 * nv])
        return out

    def state_step(self, t, q, v_hat, ref, state, tau, h):
        r1, r2 = self.stages(q, v_hat, ref, state)
        return np.concatenate([v_hat, tau, self.gravity(q), r1, r2, self.smoothed(q, v_hat, state, h), [h]])

    # ------------------------------------------------------------------ per-run form
    def start(self, h: float) -> StatefulRun:
        """One run at period h (s): the stages computed once per sample for the torque, the
        report and (in :meth:`_Run.advance`) the state's step; refuses ω_d h > 1."""
        worst = float(np.max(self.bandwidth)) * h
        if worst > 1.0 + 1e-12:
            raise ConfigError(
                f"DisturbanceObserverController: bandwidth × period = {worst:.3g} > 1 at h = {h:g} s: the sampled "
                f"residual would oscillate or diverge; lower bandwidth to ≤ {1.0 / h:g} 1/s or raise the rate"
            )
        return _Run(self, h)

    def native_form(self) -> DisturbanceObserverForm | None:
        """The law and the residual for the compiled sample period (sampled loop; continuous mode
        integrates the state in Python): Λ1, K1 ``(nv, nv)``, ω_d ``(nv,)``, compensate, δ
        ``(nv,)``, T_f. None in a subclass that changes the rule. The compiled run records r₁ at
        every sample, and :meth:`replay` turns that series into the run's report and
        ``result.extra``."""
        methods = ("torque_with", "state_step", "start", "initial_state", "stages", "increment", "smoothed")
        if changes_rule(self, DisturbanceObserverController, *methods):
            return None
        law = self.law
        return DisturbanceObserverForm(
            model=law._model, Lambda1=law._L1, K1=law._K, bandwidth=self.bandwidth, compensate=self.compensate,
            deadband=self.deadband, fade_in=self.fade_in,
        )  # fmt: skip

    def replay(self, h: float, residual: np.ndarray) -> StatefulRun:
        """A run of period h (s) whose residual r₁ at samples k = 0, 1, … was ``residual``
        ``(samples, nv)`` (N·m; a compiled run's): its peak, last value, first contact and series,
        as the Python run would have watched them (the same :meth:`_Run._watch`)."""
        run = _Run(self, h)
        r = np.asarray(residual, dtype=float).reshape(-1, self.robot.nv)
        if len(r) == 0:
            return run
        run._trace, run.peak, run.last = r, np.abs(r).max(axis=0), r[-1]  # type: ignore[assignment]
        if self.threshold is not None:  # the first sample over the threshold, as _watch finds it
            if self._whiten is None:
                over = np.any(np.abs(r) > self.threshold, axis=1)
            else:
                over = np.einsum("ki,ij,kj->k", r, self._whiten[0], r) > self.threshold[0]
            over &= np.arange(len(r)) * h >= self.detect_after
            if over.any():
                k = int(np.argmax(over))
                run._watch(k * h, r[k], record=False)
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
        if self.noise_covariance is not None:
            d["noise_covariance"] = self.noise_covariance.tolist()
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
                "statistic": "whitened" if self.noise_covariance is not None else "per joint",
                "watched_from": self.detect_after,
                "detected": hit is not None,
                "time": None if hit is None else hit[0],
                "joint": None if hit is None else self.robot.joint_names[hit[1]],
                "residual": None if hit is None else hit[2],
            }
        return out


class _Run(StatefulRun):
    """Per-run form: the stages once per sample serve the torque, the watch and (in
    :meth:`advance`) the state's step; it tracks r₁'s peak and the first sample over the
    threshold."""

    def __init__(self, ctrl: DisturbanceObserverController, h: float) -> None:
        super().__init__(ctrl, h)
        self._nv = ctrl.robot.nv
        self._r1 = self._r2 = np.zeros(self._nv)
        self.peak: np.ndarray | None = None
        self._trace: list[np.ndarray] = []
        self.last = np.zeros(self._nv)
        self.contact: tuple[float, int, float] | None = None
        self._threshold, self._after = ctrl.threshold, ctrl.detect_after

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        ctrl: DisturbanceObserverController = self.controller  # type: ignore[assignment]
        if self.state is None:
            self.state = ctrl.initial_state(q, v_hat)
        self._r1, self._r2 = ctrl.stages(q, v_hat, ref, self.state)
        self._watch(t, self._r1)
        tau = ctrl.law.torque(t, q, v_hat, ref)
        return tau - ctrl.compensation(self._r2, t) if ctrl.compensate else tau

    def alarm(self) -> str | None:
        """The contact, once the residual crossed a threshold (see :meth:`_watch`)."""
        if self.contact is None:
            return None
        t, j, r = self.contact
        ctrl = self.controller
        names = ctrl.robot.joint_names  # type: ignore[attr-defined]
        beyond = (
            f"r ᵀ Σ⁻¹ r beyond its threshold {self._threshold[0]:g}"  # type: ignore[index]
            if ctrl.noise_covariance is not None  # type: ignore[attr-defined]
            else f"beyond its threshold {self._threshold[j]:g} N·m"  # type: ignore[index]
        )
        return f"contact on joint '{names[j]}' at t = {t:.3f} s: disturbance-observer residual {r:.3g} N·m, {beyond}"

    def series(self) -> dict[str, np.ndarray]:
        """``tau_d_hat``: the residual r₁ at every sample ``(samples, nv)`` (N·m)."""
        return {"tau_d_hat": np.asarray(self._trace).reshape(len(self._trace), self._nv)}

    def _watch(self, t: float, r: np.ndarray, record: bool = True) -> None:
        if record:
            self._trace.append(r)
            a = np.abs(r)
            self.peak = a if self.peak is None else np.maximum(self.peak, a)
            self.last = r
        if self.contact is None and t >= self._after:
            j = self.controller.exceeds(r)  # type: ignore[attr-defined]
            if j is not None:
                self.contact = (float(t), j, float(r[j]))

    def advance(self, t, y, ref, tau, ref_next, v_hat) -> None:
        ctrl: DisturbanceObserverController = self.controller  # type: ignore[assignment]
        q_bar = ctrl.smoothed(y, v_hat, self.state, self.h)  # type: ignore[arg-type]
        self.state = np.concatenate([v_hat, tau, ctrl.gravity(y), self._r1, self._r2, q_bar, [self.h]])
        self.t = t + self.h


__all__ = ["DisturbanceObserverController", "noise_covariance", "payload_mass"]
