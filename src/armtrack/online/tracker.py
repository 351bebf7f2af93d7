"""``Tracker``: the sampled closed loop turned inside out, one measurement at a time.

A driver (a robot's torque loop, or a simulated plant) owns time and the arm; at each sample
it hands the tracker the measured configuration and gets back the torque to apply::

    tracker.start(t0, q0)
    while running:
        tau = tracker.step(t, q)        # q measured at t, (nq,); tau (nv,) in N·m

Each step is the measurement half of the sample period (:class:`armtrack.simulation.period.Period`,
the one the sampled loop runs), on the same per-run forms of the observer and controller
(``Observer.start``, ``Controller.start``) and without a plant (the driver owns the arm)::

    q̂̇ₖ = observer.velocity(tₖ, qₖ, refₖ)            (eq. 15 for the linear observer)
    τₖ  = controller.torque(tₖ, qₖ, q̂̇ₖ, refₖ)        (eq. 14 for the backstepping law)
    observer.advance(tₖ, qₖ, refₖ, τₖ, refₖ₊₁, q̂̇ₖ)  (taken at the next call)

so driven by armtrack's own plant it gives the same numbers as ``simulate`` sample for sample.
Where the controller and observer have compiled forms (and the extension is built) the step
runs in C++ (``_armtrack_native.OnlineStep``, the same period as the compiled sampled loop;
the same numbers to round-off); :attr:`Tracker.step_info` and ``result().info["step"]`` say
which.
When the driver skips samples, the observer advances once per missing period with the last
measurement and torque held.
Only positions enter the loop; a velocity the driver measures may be passed for the record
(column ``v`` of the result, a diagnostic, never used by the controller or observer).

Allocation: the reference on the whole sample grid (as configurations and
:class:`~armtrack.reference.Reference` tuples) and the recording buffers are built with the
tracker; a step writes one preallocated row and allocates only the small arrays
the controller's and observer's numpy/Pinocchio calls return.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import ConfigError, NonFiniteError, ShapeError
from armtrack.parts.controllers import BacksteppingController, Controller
from armtrack.parts.controllers.stateful import is_stateful
from armtrack.parts.observers import LinearVelocityObserver, Observer
from armtrack.reference import Reference
from armtrack.robot import Robot
from armtrack.simulation import native
from armtrack.simulation._validate import check_size
from armtrack.simulation.period import Period
from armtrack.simulation.result import SimulationResult
from armtrack.trajectories import Trajectory

#: a sample time more than this fraction of a period off the grid t0 + k h is refused
GRID_TOLERANCE = 0.25


class Tracker:
    """Observer + controller stepped by an outside clock at a fixed ``rate``.

    Args:
        robot: the controller's model of the arm (``nq``, ``nv``; joint names for the record).
        trajectory: reference in joint coordinates ``(nv,)``; its time 0 is the ``t0`` of
            :meth:`start`.
        controller: default :class:`BacksteppingController` (paper gains).
        observer: default :class:`LinearVelocityObserver` (paper gain, Euler rule).
        rate: sample rate (Hz); samples are expected at t0 + k/rate.
        duration: length of the recording buffers (s); a step beyond ``t0 + duration`` is refused.

    After :meth:`start`, :meth:`step` returns τ ``(nv,)`` (N·m; gravity included, as the
    controller computes it). :meth:`result` gives the samples so far as a
    :class:`SimulationResult`, :attr:`latency` the wall time of each step (s).
    """

    def __init__(
        self,
        robot: Robot,
        trajectory: Trajectory,
        controller: Controller | None = None,
        observer: Observer | None = None,
        rate: float = 1000.0,
        *,
        duration: float = 10.0,
    ) -> None:
        rate = _validation.scalar(rate, "rate")
        duration = _validation.scalar(duration, "duration")
        if rate <= 0:
            raise ConfigError(f"Tracker: rate must be a positive frequency in Hz, got {rate:g}")
        if duration <= 0:
            raise ConfigError(f"Tracker: duration must be a positive number of seconds, got {duration:g}")
        try:  # the buffers of duration · rate samples, estimated as simulate() estimates a sampled run's
            check_size(robot, "sampled", duration, rate, None)
        except ConfigError as exc:
            raise ConfigError(f"Tracker: {str(exc).replace('t_final', 'duration')}") from None
        trajectory.check_size(robot.nv, f"robot '{robot.name}'")
        self.robot, self.trajectory = robot, trajectory
        self.controller = controller or BacksteppingController(robot)
        self.observer = observer or LinearVelocityObserver(robot)
        for part, what in ((self.controller, "controller"), (self.observer, "observer")):
            other = getattr(part, "robot", None)
            if isinstance(other, Robot) and (other.nq, other.nv) != (robot.nq, robot.nv):
                raise ShapeError(
                    f"Tracker: the {what} was built for robot '{other.name}' (nq = {other.nq}, nv = {other.nv}) "
                    f"but the tracker's robot '{robot.name}' has nq = {robot.nq}, nv = {robot.nv}"
                )
        if self.observer.needs_plant_velocity:
            raise ConfigError(
                f"Tracker: {type(self.observer).__name__} needs the plant's true velocity; the online loop "
                "measures positions only, use an observer that does not (e.g. LinearVelocityObserver)"
            )
        self.rate, self.h, self.duration = rate, 1.0 / rate, duration
        self.capacity = round(duration * rate) + 1
        self._model = robot.model
        self._same = robot.nq == robot.nv and not np.any(robot.neutral())
        self._started = False
        self.n, self.skipped, self.error_norm = 0, 0, 0.0
        self._build_reference()

    # ------------------------------------------------------------------ set-up (allocates)
    def _build_reference(self) -> None:
        """The reference on the grid k h, k = 0 … capacity − 1, and the record's buffers."""
        robot, nv, n = self.robot, self.robot.nv, self.capacity
        th_d, v_d, a_d = self.trajectory.evaluate_many(np.arange(n) * self.h)
        neutral = robot.neutral()
        q_d = th_d if self._same else np.array([pin.integrate(self._model, neutral, th) for th in th_d])
        self._th_d, self._v_d, self._a_d, self._q_d = th_d, v_d, a_d, q_d
        self._refs = [Reference(q_d[k], v_d[k], a_d[k]) for k in range(n)]
        self._t, self._lat = np.empty(n), np.empty(n)
        self._k = np.zeros(n, dtype=np.int64)
        self._q, self._v, self._q_hat, self._v_hat, self._tau = np.empty((5, n, nv))
        self._z = np.empty(nv)
        # the step in C++ when the controller and observer have compiled forms (same numbers to
        # round-off; the arrays it reads are the ones above, left unchanged)
        self._native, self.step_info = native.online_step(self.controller, self.observer, self.h, q_d, v_d, a_d)
        self._q_hat_conf = np.empty(robot.nq)

    def start(self, t0: float, q0: object, q_hat0: object = None) -> None:
        """Arm the tracker: the reference's time 0 is ``t0`` (s, the driver's clock) and the
        observer starts at q̂(t0) = ``q_hat0``, by default ``q0`` (the first measurement;
        either ``(nq,)`` or joint coordinates ``(nv,)``). Empties the record; the reference
        grid was built with the tracker, so this is cheap enough to call inside a driver's
        first control cycle."""
        robot = self.robot
        self.t0 = _validation.scalar(t0, "t0")
        q0 = self._configuration(q0, "q0")
        q_hat0 = q0 if q_hat0 is None else self._configuration(q_hat0, "q_hat0")
        self._v.fill(np.nan)
        if self._native is not None:
            self._native.start(q_hat0)
        else:
            self._period = Period(
                observer=self.observer.start(q_hat0, self.h), controller=self.controller.start(self.h)
            )
        self._q_prev, self._theta = q0.copy(), np.array(robot.to_coordinates(q0))
        self._k_prev, self._v_hat_prev, self._tau_prev = -1, np.zeros(robot.nv), np.zeros(robot.nv)
        self.n, self.skipped, self.error_norm = 0, 0, 0.0
        self._started = True

    def _configuration(self, q: _validation.UserValue, what: str) -> np.ndarray:
        """``q`` as a configuration ``(nq,)``, from a configuration or joint coordinates ``(nv,)``."""
        robot = self.robot
        if np.shape(q) == (robot.nq,):
            return robot.check_q(q, what)
        return robot.to_configuration(_validation.vector(q, robot.nv, what, labels=robot.joint_names))

    # ------------------------------------------------------------------ one sample
    def step(self, t: float, q: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        """τ ``(nv,)`` (N·m) for the configuration ``q`` ``(nq,)`` measured at time ``t`` (s).

        ``t`` must lie on the grid t0 + k h (within a quarter period) and advance; a sample
        index that jumps by more than one counts the missing ones in :attr:`skipped` (the
        observer then advances over the whole gap). ``v`` ``(nv,)``: the driver's own
        velocity measurement, recorded in column ``v`` only. The returned τ is also the
        tracker's record of the sample: read it, do not change it in place.

        Raises:
            ConfigError: not started, ``t`` off the grid, before ``t0``, not advancing, or past ``duration``.
            ShapeError, NonFiniteError: ``q`` (or ``v``) of the wrong shape, ``q`` or ``t`` with NaN or inf.
        """
        tick = time.perf_counter()
        k, q = self._checked(t, q, v)
        n, h, k0 = self.n, self.h, self._k_prev
        if k0 >= 0:
            self.skipped += k - k0 - 1
        tk = k * h
        if self._native is not None:  # the same periods in C++: advance, q̂̇_k, τ_k
            v_hat, tau, q_hat = self._v_hat[n], self._tau[n], self._q_hat_conf
            self._native.step(k, q, tau, v_hat, q_hat)
        else:
            v_hat, tau, q_hat = self._python_period(k, k0, tk, q)
        theta = self._theta
        if self._same:
            theta[:] = q
        else:  # unwrapped joint coordinates, continuous joints included
            theta += pin.difference(self._model, self._q_prev, q)
        self._t[n], self._k[n] = tk, k
        self._q[n], self._v_hat[n], self._tau[n] = theta, v_hat, tau
        if self._same:  # θ − (q − q̂) = q̂
            self._q_hat[n] = q_hat
        else:
            np.subtract(theta, pin.difference(self._model, q_hat, q), out=self._q_hat[n])
        if v is not None:
            self._v[n] = v
        self._q_prev[:] = q
        self._k_prev, self._v_hat_prev, self._tau_prev = k, v_hat, tau
        z = np.subtract(theta, self._th_d[k], out=self._z)
        self.error_norm = math.sqrt(z.dot(z))
        self.n = n + 1
        self._lat[n] = time.perf_counter() - tick
        return tau

    def _checked(self, t: Any, q: Any, v: Any) -> tuple[int, np.ndarray]:
        """The sample index k of ``t`` and ``q`` as a float array, or the refusal (see :meth:`step`)."""
        if not self._started:
            raise ConfigError("Tracker.step before Tracker.start(t0, q0)")
        try:
            x = float((t - self.t0) * self.rate)
        except (TypeError, ValueError):
            raise ShapeError(
                f"Tracker.step: t must be a time in s (one number), got {type(t).__name__} {t!r}"
            ) from None
        if not math.isfinite(x):  # NaN or inf in t
            raise NonFiniteError(
                f"Tracker.step: t = {t!r} is not a finite time in s; pass the driver's clock reading, "
                f"t0 + k/{self.rate:g} for sample k"
            )
        k = round(x)
        if abs(x - k) > GRID_TOLERANCE or k <= self._k_prev or k >= self.capacity:
            self._refuse_time(t, x, k)
        q = np.asarray(q, dtype=float)
        if q.shape != self._q_prev.shape:
            raise ShapeError(f"Tracker.step: q must have shape ({self.robot.nq},), got {q.shape}")
        if v is not None and np.shape(v) != (self.robot.nv,):
            raise ShapeError(
                f"Tracker.step: v (the driver's velocity, for the record) must have shape ({self.robot.nv},), "
                f"got {np.shape(v)}; pass one value per joint, or None"
            )
        if not math.isfinite(q.dot(q)):  # NaN and inf propagate into the sum of squares
            raise NonFiniteError(
                f"Tracker.step: the measured q at t = {t:.6g} s contains NaN or inf ({q!r}); no torque can be "
                "computed from it: stop the robot (the samples before this one are kept in the record)"
            )
        return k, q

    def _python_period(self, k: int, k0: int, tk: float, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q̂̇ₖ, τₖ and q̂ in Python, by the sample period's halves: the rest of sample k0's period
        and any missed ones (the last measurement and torque held), then the measurement half at
        sample k."""
        period, refs, h = self._period, self._refs, self.h
        if k0 >= 0:
            y, tau0 = self._q_prev, self._tau_prev
            period.advance(k0 * h, y, None, y, refs[k0], tau0, refs[k0 + 1], self._v_hat_prev)
            for j in range(k0 + 1, k):  # a missed sample: the last measurement held
                period.held(j * h, y, refs[j], tau0, refs[j + 1])
        _y, v_hat, tau = period.measure(tk, q, None, refs[k])
        return v_hat, tau, period.observer.position()

    def alarm(self) -> str | None:
        """The controller's request to stop (a stateful controller's ``alarm()``, e.g. a contact
        its disturbance observer detected), or None."""
        period = getattr(self, "_period", None)
        ctrl = None if period is None else period.controller
        return ctrl.alarm() if ctrl is not None and is_stateful(ctrl) else None

    def _refuse_time(self, t: float, x: float, k: int) -> None:
        if x < -GRID_TOLERANCE:
            raise ConfigError(
                f"Tracker.step: t = {t:.6g} s is {self.t0 - t:.6g} s before t0 = {self.t0:.6g} s, where the "
                "reference starts; step from t0 on (or call start again with an earlier t0)"
            )
        if k >= self.capacity:
            raise ConfigError(
                f"Tracker.step: t = {t:.6g} s is past the buffer's end t0 + {self.duration:g} s; "
                "build the tracker with a longer duration="
            )
        if k <= self._k_prev:
            raise ConfigError(
                f"Tracker.step: t = {t:.6g} s is sample {k}, but sample {self._k_prev} was already taken; "
                "time must advance by whole periods"
            )
        raise ConfigError(
            f"Tracker.step: t = {t:.6g} s is {x:.3f} periods after t0 = {self.t0:.6g} s, not on the grid "
            f"t0 + k/{self.rate:g}; call step once per period"
        )

    # ------------------------------------------------------------------ the record
    @property
    def reference(self) -> Reference:
        """The reference of the last sample taken (configuration ``(nq,)``, q̇_d, q̈_d)."""
        return self._refs[max(self._k_prev, 0)]

    @property
    def latency(self) -> np.ndarray:
        """Wall time of each step so far (s), ``(n,)``."""
        return self._lat[: self.n].copy()

    def latency_stats(self) -> dict[str, float]:
        """p50, p99 and max of the step latency (µs) and the number of samples."""
        lat = self._lat[: self.n] * 1e6
        if lat.size == 0:
            return {"samples": 0, "p50_us": float("nan"), "p99_us": float("nan"), "max_us": float("nan")}
        p50, p99 = np.percentile(lat, [50, 99])
        return {"samples": int(lat.size), "p50_us": float(p50), "p99_us": float(p99), "max_us": float(lat.max())}

    def result(self, info: dict[str, Any] | None = None) -> SimulationResult:
        """The samples taken so far in :class:`SimulationResult` layout (times from t0).

        ``v`` holds the driver's velocity measurement where one was given (NaN otherwise);
        ``info`` gains the rate, the controller and observer, the skipped samples and the
        latency statistics."""
        n, robot = self.n, self.robot
        ks = self._k[:n]
        full = {
            "robot": robot.name,
            "mode": "online",
            "rate": self.rate,
            **self.controller.describe(),
            **self.observer.describe(),
            "skipped_samples": int(self.skipped),
            "step": self.step_info,
            "step_latency_us": self.latency_stats(),
            **(info or {}),
        }
        cont = tuple(j.kind == "continuous" for j in robot.joints)
        return SimulationResult(
            t=self._t[:n],
            q=self._q[:n],
            v=self._v[:n],
            q_hat=self._q_hat[:n],
            v_hat=self._v_hat[:n],
            q_ref=self._th_d[ks],
            v_ref=self._v_d[ks],
            a_ref=self._a_d[ks],
            tau=self._tau[:n],
            joint_names=robot.joint_names,
            info=full,
            continuous_joints=cont,
            joint_kinds=tuple(j.kind for j in robot.joints),
        )
