"""``PinocchioPlant``: the rigid-body arm of eq. (1) plus joint friction, rotor inertia and a
disturbance, integrated by classical RK4 with the torque held.

Dynamics (joint space, n = nv):

    (M(q) + diag(I_a)) q̈ + C(q, q̇) q̇ + G(q) = τ + τ_ext(t) − b ⊙ q̇ − f_c ⊙ tanh(q̇ / v_s)

* b ``(nv,)`` (N·m·s/rad): viscous damping; f_c ``(nv,)`` (N·m): Coulomb friction level;
  both default to the URDF's ``<dynamics damping=… friction=…>`` (Pinocchio reads them into
  ``model.damping`` and ``model.friction``) unless given.
* I_a ``(nv,)`` (kg·m²): armature (rotor inertia reflected through the gearbox, J_rotor·N²).
  The URDF has no field for it; it is Pinocchio's ``model.armature``, which CRBA and ABA add
  to the diagonal of M.
* τ_ext(t) ``(nv,)`` (N·m): an external disturbance, a constant vector or a function of t.

Friction model: the smooth Coulomb law f_c tanh(q̇ / v_s), velocity scale v_s (rad/s,
default :data:`DEFAULT_FRICTION_VELOCITY`). It is chosen over an exact stick–slip model
because it keeps the plant an ordinary differential equation with a Lipschitz right-hand
side: one fixed-step RK4 per period, vectorisable across a batch, differentiable for the
sampled-loop linearisation, with no event detection or stuck/sliding state. The price: below
|q̇| ≈ v_s the joint creeps instead of sticking (the friction torque is a steep viscous one,
slope f_c / v_s), so a static hold against gravity drifts slowly instead of sticking.

Under the RK4 hold the steep slope makes the ODE stiff near q̇ = 0: the friction alone
decays a velocity error at the rate λ = (f_c / v_s + b) / m with m an eigenvalue of the
inertia, and explicit RK4 of step dt is stable only for λ dt < 2.78. :meth:`PinocchioPlant.check_step`
refuses a period whose λ dt exceeds :data:`RK4_STIFFNESS_LIMIT` (2.5) at the start, naming the
substeps or v_s that would do.

With b = f_c = I_a = 0 and no disturbance the plant is exactly the ideal one
(``pin.aba(model, data, q, q̇, τ)``), with the same RK4 arithmetic the sampled loop always used.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.parts.chart import JointChart
from armtrack.parts.compiled import PinocchioPlantForm, changes_rule
from armtrack.parts.parameters import Kind, declare
from armtrack.parts.plants.base import Plant, PlantBatch, PlantRun
from armtrack.parts.plants.pulses import TorquePulses
from armtrack.robot import Robot

#: default velocity scale v_s of the smooth Coulomb friction (rad/s)
DEFAULT_FRICTION_VELOCITY = 0.01
#: λ dt above which :meth:`PinocchioPlant.check_step` refuses the period (RK4's limit is 2.785)
RK4_STIFFNESS_LIMIT = 2.5

Disturbance = Callable[[float], np.ndarray]


class PinocchioPlant(Plant):
    """The arm of ``robot`` with damping, Coulomb friction, armature and a disturbance (see the module).

    Args:
        robot: the plant's model (its URDF gives the default damping and friction).
        damping: b ``(nv,)`` or scalar (N·m·s/rad); default the URDF's ``damping``.
        friction: f_c ``(nv,)`` or scalar (N·m); default the URDF's ``friction``.
        friction_velocity: v_s (rad/s) of f_c tanh(q̇ / v_s), > 0.
        armature: I_a ``(nv,)`` or scalar (kg·m²); default 0.
        disturbance: τ_ext, a constant ``(nv,)`` (N·m) or a callable t ↦ ``(nv,)``; default none.
        pulses: rectangular torque pulses added to τ_ext, rows ``[start s, duration s, joint
            index, torque N·m]`` (:class:`~armtrack.parts.plants.pulses.TorquePulses`).

    Use :meth:`ideal` for the rigid-body arm alone (all effects zero, whatever the URDF says).
    """

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(
        damping=Kind.PER_JOINT,
        friction=Kind.PER_JOINT,
        friction_velocity=Kind.NUMBER,
        armature=Kind.PER_JOINT,
        disturbance=Kind.PER_JOINT,
        pulses=Kind.ROWS,
    )

    def __init__(
        self,
        robot: Robot,
        *,
        damping: object = None,
        friction: object = None,
        friction_velocity: float = DEFAULT_FRICTION_VELOCITY,
        armature: object = None,
        disturbance: object = None,
        pulses: object = None,
    ) -> None:
        nv = robot.nv
        names = robot.joint_names
        if pulses is not None:
            disturbance = _with_pulses(disturbance, TorquePulses.from_rows(pulses, nv, names), nv, names)  # type: ignore[arg-type]
        urdf = robot.model
        self.damping = _nonneg(urdf.damping if damping is None else damping, nv, "damping", names)
        self.friction = _nonneg(urdf.friction if friction is None else friction, nv, "friction", names)
        self.armature = _nonneg(np.zeros(nv) if armature is None else armature, nv, "armature", names)
        _validation.real(
            friction_velocity, "PinocchioPlant: friction_velocity", "a positive speed in rad/s", minimum=0.0
        )
        self.friction_velocity = float(friction_velocity)
        if disturbance is None or callable(disturbance):
            self._tau_ext: Disturbance | None = disturbance
            self._tau_ext_const = None
        else:
            self._tau_ext = None
            self._tau_ext_const = _validation.vector(disturbance, nv, "disturbance", labels=names)
        self.disturbance = disturbance
        self.robot = robot
        model = robot.model.copy()
        model.armature = self.armature.copy()
        self.model = model
        self.data = model.createData()
        self.has_friction = bool(np.any(self.damping) or np.any(self.friction))
        self.is_ideal = not (self.has_friction or np.any(self.armature) or disturbance is not None)

    @classmethod
    def ideal(cls, robot: Robot) -> PinocchioPlant:
        """The rigid-body arm of eq. (1) only: b = f_c = I_a = 0, no disturbance (an :class:`IdealPlant`)."""
        return IdealPlant(robot)

    # ------------------------------------------------------------------ dynamics
    def tau_ext(self, t: float) -> np.ndarray | None:
        """τ_ext(t) ``(nv,)`` (N·m), or None when there is no disturbance."""
        if self._tau_ext_const is not None:
            return self._tau_ext_const
        if self._tau_ext is None:
            return None
        out = np.asarray(self._tau_ext(t), dtype=float)
        if out.shape != (self.robot.nv,):
            raise ConfigError(f"PinocchioPlant: disturbance(t) must return shape ({self.robot.nv},), got {out.shape}")
        return out

    def friction_torque(self, v: np.ndarray) -> np.ndarray:
        """b ⊙ q̇ + f_c ⊙ tanh(q̇ / v_s) ``(nv,)`` or ``(N, nv)`` (N·m), the torque friction takes away."""
        return self.damping * v + self.friction * np.tanh(v / self.friction_velocity)

    def joint_torque(self, t: float, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """What reaches the rigid body: τ + τ_ext(t) − friction(q̇)."""
        if self.has_friction:
            tau = tau - self.friction_torque(v)
        ext = self.tau_ext(t)
        return tau if ext is None else tau + ext

    def forward_dynamics(self, t, q, v, tau):
        if self.is_ideal:
            return pin.aba(self.model, self.data, q, v, tau)
        return pin.aba(self.model, self.data, q, v, self.joint_torque(t, v, tau))

    def step(self, t, q, v, tau, h, substeps=1):
        return self.start(h, substeps).step(t, q, v, tau)

    def start(self, h: float, substeps: int = 1) -> PlantRun:
        return _RK4Run(self, h, substeps)

    def start_batch(self, n_runs: int, h: float, substeps: int = 1) -> PlantBatch:
        return _RK4Batch(self, n_runs, h, substeps)

    def check_step(self, h: float, substeps: int = 1, q: np.ndarray | None = None) -> None:
        """Refuse an RK4 step whose friction stiffness λ dt exceeds :data:`RK4_STIFFNESS_LIMIT`.

        λ = (f_c / v_s + b) / m_min per joint, with m_min the smallest eigenvalue of
        M(q) + diag(I_a) at q (default the neutral configuration), dt = h / substeps."""
        if not self.has_friction:
            return
        q = self.robot.neutral() if q is None else q
        m_min = float(np.linalg.eigvalsh(pin.crba(self.model, self.data, q)).min())
        lam = float(np.max(self.friction / self.friction_velocity + self.damping)) / m_min
        dt = h / substeps
        if lam * dt > RK4_STIFFNESS_LIMIT:
            need = int(np.ceil(lam * h / RK4_STIFFNESS_LIMIT))
            room = RK4_STIFFNESS_LIMIT * m_min / dt - float(np.max(self.damping))
            v_s = float(np.max(self.friction)) / room if room > 0 else None
            slower = (
                f", or friction_velocity ≥ {v_s:.3g} rad/s (a key of the plant: [plant] friction_velocity)"
                if v_s is not None
                else " (the damping alone is too stiff for this step: a larger friction_velocity cannot help)"
            )
            raise ConfigError(
                f"PinocchioPlant: the friction model is too stiff for RK4 at dt = {dt:g} s: its rate "
                f"λ = (f_c/v_s + b)/m_min = {lam:.4g} 1/s gives λ·dt = {lam * dt:.3g} > {RK4_STIFFNESS_LIMIT} "
                f"(m_min = {m_min:.4g} kg·m² at the start). Use substeps ≥ {need} "
                "(simulate(..., substeps=N); [simulation] substeps = N in an experiment file)" + slower + "; or "
                'the MuJoCo plant, which integrates damping implicitly ([plant] type = "mujoco"), or the rigid '
                'body without the URDF\'s <dynamics> ([plant] type = "ideal")'
            )

    def native_form(self) -> PinocchioPlantForm | None:
        """The RK4 hold for the compiled sample period: the model (armature included), b, f_c,
        v_s and a constant τ_ext; None for a disturbance given as a function of time."""
        methods = ("step", "start", "start_batch", "forward_dynamics", "joint_torque", "friction_torque")
        if self._tau_ext is not None or changes_rule(self, PinocchioPlant, *methods):
            return None
        return PinocchioPlantForm(
            model=self.model,
            damping=self.damping,
            friction=self.friction,
            friction_velocity=self.friction_velocity,
            disturbance=self._tau_ext_const,
        )

    def describe(self) -> dict:
        d: dict = {"type": "pinocchio", "ideal": self.is_ideal}
        if not self.is_ideal:
            d.update(
                damping=self.damping.tolist(),
                friction=self.friction.tolist(),
                friction_model="f_c tanh(v / v_s)",
                friction_velocity=self.friction_velocity,
                armature=self.armature.tolist(),
            )
            if self.disturbance is not None:
                d["disturbance"] = (
                    getattr(self.disturbance, "__name__", type(self.disturbance).__name__)
                    if callable(self.disturbance)
                    else self._tau_ext_const.tolist()  # type: ignore[union-attr]
                )
        return d


class IdealPlant(PinocchioPlant):
    """The rigid-body arm of eq. (1) alone: b = f_c = I_a = 0 and no disturbance, whatever the
    URDF's ``<dynamics>`` says (``[plant] type = "ideal"``, ``--plant ideal``; the paper's plant).

    Args:
        robot: the plant's model; only its inertias are used.
    """

    PARAMETERS = declare()

    def __init__(self, robot: Robot) -> None:
        super().__init__(robot, damping=0.0, friction=0.0, armature=0.0)


def _nonneg(x: _validation.UserValue, n: int, name: str, names) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy() if np.ndim(x) == 0 else None
    if arr is None:
        arr = _validation.vector(x, n, f"PinocchioPlant {name}", labels=names)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ConfigError(f"PinocchioPlant: {name} must be finite and ≥ 0 per joint, got {arr.tolist()}")
    return arr


class _RK4Run(PlantRun):
    """Classical RK4 of q̈ = ABA(q, q̇, τ + τ_ext − friction) with τ held, ``substeps`` per period.

    In the tangent chart at q (exact for revolute, prismatic and continuous joints); for
    nq == nv, q ⊕ δ = q + δ and the chart costs nothing. Constants are kept as arrays
    (array × array is cheaper than Python float × array) and the ideal plant skips the
    torque terms entirely: there it is the arithmetic of a hand-written loop."""

    def __init__(self, plant: PinocchioPlant, h: float, substeps: int) -> None:
        self.plant = plant
        self.model, self.data = plant.model, plant.data
        self.substeps = int(substeps)
        nv = plant.robot.nv
        self.dt = dt = h / self.substeps
        self.c_dt, self.c_hdt, self.c_dt6, self.two = (np.full(nv, c) for c in (dt, 0.5 * dt, dt / 6.0, 2.0))
        self.integrate: Callable[[np.ndarray, np.ndarray], np.ndarray]
        if plant.robot.nq == nv:
            self.integrate = np.add
        else:
            model = self.model
            self.integrate = lambda q, d: pin.integrate(model, q, d)
        if plant.is_ideal or not (plant.has_friction or plant.disturbance is not None):
            self.torque = lambda t, v, tau: tau
        else:
            self.torque = plant.joint_torque
        if self.integrate is np.add and plant.is_ideal:
            self.step = self._flat_ideal_step()  # type: ignore[method-assign]

    def step(self, t, q, v, tau):
        model, data, aba, integ, f = self.model, self.data, pin.aba, self.integrate, self.torque
        c_dt, c_hdt, c_dt6, two, dt = self.c_dt, self.c_hdt, self.c_dt6, self.two, self.dt
        total = None
        for i in range(self.substeps):
            t0 = t + i * dt
            a1 = aba(model, data, q, v, f(t0, v, tau))
            v2 = v + c_hdt * a1
            a2 = aba(model, data, integ(q, c_hdt * v), v2, f(t0 + 0.5 * dt, v2, tau))
            v3 = v + c_hdt * a2
            a3 = aba(model, data, integ(q, c_hdt * v2), v3, f(t0 + 0.5 * dt, v3, tau))
            v4 = v + c_dt * a3
            a4 = aba(model, data, integ(q, c_dt * v3), v4, f(t0 + dt, v4, tau))
            dx = c_dt6 * ((v + v4) + two * (v2 + v3))
            q = integ(q, dx)
            v = v + c_dt6 * ((a1 + a4) + two * (a2 + a3))
            total = dx if total is None else total + dx
        return q, v, total

    def _flat_ideal_step(self):
        """:meth:`step` for the ideal plant with nq == nv (no torque terms, plain sums), as a
        closure over the model, data and array constants; one RK4 step unrolled."""
        model, data, aba = self.model, self.data, pin.aba
        c_dt, c_hdt, c_dt6, two = self.c_dt, self.c_hdt, self.c_dt6, self.two
        substeps = self.substeps

        def rk4(t, q, v, tau):
            a1 = aba(model, data, q, v, tau)
            v2 = v + c_hdt * a1
            a2 = aba(model, data, q + c_hdt * v, v2, tau)
            v3 = v + c_hdt * a2
            a3 = aba(model, data, q + c_hdt * v2, v3, tau)
            v4 = v + c_dt * a3
            a4 = aba(model, data, q + c_dt * v3, v4, tau)
            dx = c_dt6 * ((v + v4) + two * (v2 + v3))
            return q + dx, v + c_dt6 * ((a1 + a4) + two * (a2 + a3)), dx

        if substeps == 1:
            return rk4

        def step(t, q, v, tau):
            total = None
            for _ in range(substeps):
                q, v, dx = rk4(t, q, v, tau)
                total = dx if total is None else total + dx
            return q, v, total

        return step


class _RK4Batch(PlantBatch):
    """The RK4 hold of :class:`_RK4Run` for N runs, with ``pinocchio.abaInParallel``.

    Pinocchio takes batches column-major, ``(nq, N)``: states are C-ordered ``(N, nv)``
    arrays, whose transposes are exactly that layout, so nothing is copied on the way."""

    def __init__(self, plant: PinocchioPlant, n_runs: int, h: float, substeps: int) -> None:
        self.plant = plant
        self.chart = JointChart(plant.robot)
        self.substeps = int(substeps)
        self.dt = h / self.substeps
        self.num_threads = 1
        self.pool: pin.ModelPool | None = None
        self.max_threads = 1
        self._alloc(n_runs)

    def use_threads(self, num_threads: int, max_threads: int) -> None:
        """Run the parallel ABA on ``num_threads`` threads (pool sized for ``max_threads``)."""
        if self.pool is None or max_threads > self.max_threads:
            self.pool = pin.ModelPool(self.plant.model, max_threads)
            self.max_threads = max_threads
        self.num_threads = num_threads

    def _alloc(self, n: int) -> None:
        nv = self.plant.robot.nv
        self.acc = [np.empty((n, nv)) for _ in range(4)]

    def _aba(self, out, q, v, tau) -> None:
        if self.pool is None:
            self.use_threads(1, 1)
        pin.abaInParallel(self.num_threads, self.pool, q.T, v.T, tau.T, out.T)

    def step(self, t, theta, v, tau):
        plant, conf, dt = self.plant, self.chart.configuration, self.dt
        hdt, dt6 = 0.5 * dt, dt / 6.0
        ideal = not plant.has_friction and plant.tau_ext(t) is None
        jt = plant.joint_torque
        dtheta = None
        for i in range(self.substeps):
            t0 = t + i * dt
            a1, a2, a3, a4 = self.acc
            self._aba(a1, conf(theta), v, tau if ideal else jt(t0, v, tau))
            v2 = v + hdt * a1
            self._aba(a2, conf(theta + hdt * v), v2, tau if ideal else jt(t0 + hdt, v2, tau))
            v3 = v + hdt * a2
            self._aba(a3, conf(theta + hdt * v2), v3, tau if ideal else jt(t0 + hdt, v3, tau))
            v4 = v + dt * a3
            self._aba(a4, conf(theta + dt * v3), v4, tau if ideal else jt(t0 + dt, v4, tau))
            d = dt6 * ((v + v4) + 2.0 * (v2 + v3))
            theta = theta + d
            v = v + dt6 * ((a1 + a4) + 2.0 * (a2 + a3))
            dtheta = d if dtheta is None else dtheta + d
        return theta, v, dtheta

    def keep(self, mask: np.ndarray) -> None:
        self._alloc(int(np.count_nonzero(mask)))


def _with_pulses(disturbance: object, pulses: TorquePulses, nv: int, names) -> object:
    """τ_ext(t) = the given disturbance (none, constant or a function of t) + the pulses."""
    if disturbance is None:
        return pulses
    if callable(disturbance):
        return lambda t: np.asarray(disturbance(t), dtype=float) + pulses(t)
    const = _validation.vector(disturbance, nv, "disturbance", labels=names)
    return lambda t: const + pulses(t)
