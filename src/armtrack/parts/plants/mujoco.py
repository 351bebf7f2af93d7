"""``MujocoPlant``: the robot's URDF compiled by MuJoCo, as a second, independent plant.

Install with ``pip install armtrack[mujoco]``. The controller and observer keep their own
Pinocchio :class:`~armtrack.robot.Robot`; this plant integrates eq. (1) with MuJoCo's
dynamics (its own CRBA/RNE, its own joint-limit and dry-friction constraints):

    (M(q) + diag(a)) q̈ + C(q, q̇) q̇ + G(q) = τ + τ_ext(t) − b ⊙ q̇ − τ_f + τ_limits

with a = ``armature`` ``(nv,)`` (kg·m²), b = ``damping`` ``(nv,)`` (N·m·s/rad), τ_f MuJoCo's
``frictionloss`` (a soft dry-friction constraint of size ``friction`` (nv,) N·m, solved by
MuJoCo's constraint solver — not the same model as :class:`PinocchioPlant`'s Coulomb term)
τ_limits MuJoCo's soft joint-limit forces (zero inside the URDF's limits) and τ_ext an optional
disturbance ``(nv,)`` (N·m): a constant, or a function of t held over each MuJoCo step at the
step's start (MuJoCo applies ``qfrc_applied`` unchanged through its RK4 stages; with a
constant disturbance the plant is exact, with a varying one refine by ``substeps``).

How the URDF is compiled (MuJoCo's URDF importer, driven through :class:`mujoco.MjSpec`):

* ``<visual>`` elements are removed, and ``<collision>`` too unless ``contacts=True`` (then
  ``package://`` mesh paths are resolved in ``robot.package_dirs``; MuJoCo reads STL/OBJ, not
  Collada). ``<transmission>``, ``<gazebo>`` and any ``<mujoco>`` block are replaced by
  ``<compiler discardvisual="true" fusestatic="false" balanceinertia="false"
  inertiafromgeom="false" strippath="false"/>``: every URDF link stays a body, inertias are
  taken exactly as written (MuJoCo would otherwise "balance" tensors that break the triangle
  inequality, or infer them from geometry), and nothing is guessed.
* the robot's locked joints are deleted from the spec and their child bodies moved to the
  locked value, so they are welded exactly where Pinocchio's reduced model holds them;
  equality constraints (MuJoCo's form of URDF ``<mimic>``) are dropped: :class:`Robot` accepts
  a mimic joint only when it is locked with its leader, so they only ever tie welded joints.
* contacts are disabled (``mjDSBL_CONTACT``) unless ``contacts=True``; gravity is copied
  from the Pinocchio model; joint limits stay on (``joint_limits=False`` removes them).
* damping, frictionloss and armature are set on every moving joint from the arguments;
  ``None`` keeps what MuJoCo read from the URDF's ``<dynamics damping friction>``
  (armature 0: URDF has no field for it).

At load the plant checks MuJoCo against Pinocchio at ``check_states`` seeded random states:
``mj_fullM`` against Pinocchio's M(q) + diag(armature), ``qfrc_bias`` against RNEA(q, q̇, 0)
= C(q, q̇) q̇ + G(q), and ``qfrc_passive`` against −b ⊙ q̇. A relative difference above
``tolerance`` raises :class:`~armtrack.errors.PlantMismatchError` with the numbers.

Integration over one held torque: ``integrator="rk4"`` (default) uses MuJoCo's classical
4-stage Runge–Kutta (``mjINT_RK4``, i.e. ``mj_RungeKutta``), ``substeps`` steps per period
(an argument of :meth:`MujocoPlant.step`). With the same dynamics this is the scheme of
:class:`~armtrack.parts.plants.PinocchioPlant`'s RK4 hold, so the closed loop on this plant and on the
ideal Pinocchio plant agree to round-off (4e-15 to 2e-14 rad over 10 s at 1 kHz on the Panda,
``tests/test_mujoco_plant.py``). MuJoCo's first-order integrators (``"euler"``,
``"implicitfast"``, ``"implicit"``) are offered for comparison; they do not reach that
agreement (6.2e-4 rad from the Pinocchio plant after the same 10 s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import (
    ConfigError,
    MissingDependencyError,
    PlantMismatchError,
    UnknownNameError,
    URDFParseError,
)
from armtrack.parts.parameters import Kind, declare
from armtrack.parts.plants.base import Plant, PlantRun
from armtrack.parts.plants.mujoco_model import COMPILER, compile_urdf, joint_addresses
from armtrack.robot import Robot

try:  # the optional extra armtrack[mujoco]
    import mujoco
except ImportError:  # pragma: no cover - exercised only without the extra
    mujoco = None

#: MuJoCo integrators by the names armtrack accepts
INTEGRATORS = ("rk4", "euler", "implicitfast", "implicit")


@dataclass(frozen=True)
class ConsistencyReport:
    """Largest differences MuJoCo − Pinocchio found by :meth:`MujocoPlant.check_consistency`.

    ``mass_matrix`` and ``bias`` are relative (max |Δ| / max(1, max |Pinocchio value|));
    ``passive`` is absolute in N·m; ``states`` is the number of random states compared.
    """

    mass_matrix: float
    bias: float
    passive: float
    states: int


class MujocoPlant(Plant):
    """The arm of ``robot`` (its URDF, its locked joints) simulated by MuJoCo.

    Args:
        robot: the plant's Pinocchio robot (loaded from a URDF); joint order, locked joints
            and gravity are taken from it.
        damping: viscous damping b per joint ``(nv,)`` or one number (N·m·s/rad); ``None``:
            the URDF's ``<dynamics damping>``.
        friction: MuJoCo ``frictionloss`` per joint ``(nv,)`` or one number (N·m); ``None``:
            the URDF's ``<dynamics friction>``.
        armature: rotor inertia added to M's diagonal ``(nv,)`` or one number (kg·m²);
            ``None``: 0.
        disturbance: τ_ext, a constant ``(nv,)`` (N·m) or a callable t ↦ ``(nv,)``; default none.
        integrator: one of :data:`INTEGRATORS` (default ``"rk4"``, see the module docstring).
        contacts: keep the URDF's collision geometry and MuJoCo's contacts (off by default).
        joint_limits: keep MuJoCo's joint-limit constraints at the URDF limits.
        check_states: random states of the load-time check (0 skips it); seeded by ``seed``.
        tolerance: largest relative difference the check accepts.

    Raises:
        MissingDependencyError: ``mujoco`` is not installed.
        URDFParseError: MuJoCo refuses the URDF (its message is quoted).
        PlantMismatchError: MuJoCo's M(q), bias or passive forces differ from Pinocchio's.
    """

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(
        damping=Kind.PER_JOINT,
        friction=Kind.PER_JOINT,
        armature=Kind.PER_JOINT,
        disturbance=Kind.PER_JOINT,
        integrator=Kind.STR,
        contacts=Kind.BOOL,
        joint_limits=Kind.BOOL,
        check_states=Kind.INT,
        seed=Kind.INT,
        tolerance=Kind.NUMBER,
    )

    def __init__(
        self,
        robot: Robot,
        *,
        damping: float | Sequence[float] | None = None,
        friction: float | Sequence[float] | None = None,
        armature: float | Sequence[float] | None = None,
        disturbance: object = None,
        integrator: str = "rk4",
        contacts: bool = False,
        joint_limits: bool = True,
        check_states: int = 8,
        seed: int = 0,
        tolerance: float = 1e-9,
    ) -> None:
        if mujoco is None:  # pragma: no cover - exercised only without the extra
            raise MissingDependencyError("MujocoPlant needs MuJoCo: pip install 'armtrack[mujoco]' (or mujoco)")
        if integrator not in INTEGRATORS:
            raise UnknownNameError(f"unknown MuJoCo integrator {integrator!r}; valid: {', '.join(INTEGRATORS)}")
        if robot.urdf_path is None and robot.mjcf_path is None:
            raise URDFParseError(
                f"robot '{robot.name}' was loaded from neither a URDF nor an MJCF file; MuJoCo needs the robot's file"
            )
        self.robot = robot
        self.integrator = integrator
        self.contacts = bool(contacts)
        self._model = compile_urdf(robot, contacts=self.contacts, joint_limits=joint_limits)
        self._data = mujoco.MjData(self._model)
        self._qpos_adr, self._dof_adr = joint_addresses(self._model, robot)
        dofs = self._dof_adr
        self.damping = self._set(self._model.dof_damping, dofs, damping, "damping")
        self.friction = self._set(self._model.dof_frictionloss, dofs, friction, "friction")
        self.armature = self._set(self._model.dof_armature, dofs, armature, "armature")
        self.disturbance = disturbance
        if disturbance is None or callable(disturbance):
            self._tau_ext, self._tau_ext_const = disturbance, None
        else:
            self._tau_ext = None
            self._tau_ext_const = _validation.vector(disturbance, robot.nv, "disturbance", labels=robot.joint_names)
        self._model.opt.integrator = {
            "rk4": mujoco.mjtIntegrator.mjINT_RK4,
            "euler": mujoco.mjtIntegrator.mjINT_EULER,
            "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
            "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        }[integrator]
        self._model.opt.gravity[:] = np.asarray(robot.model.gravity.linear, dtype=float)
        self._continuous = robot.has_continuous_joints
        self.consistency = (
            self.check_consistency(check_states, seed=seed, tolerance=tolerance) if check_states else None
        )

    # ------------------------------------------------------------------ description
    @property
    def model(self) -> mujoco.MjModel:
        """The compiled ``mujoco.MjModel`` (read it; changing it voids the load-time check)."""
        return self._model

    def describe(self) -> dict[str, object]:
        """A JSON-ready description for a result's ``info``."""
        report = self.consistency
        return {
            "type": "mujoco",
            "mujoco_version": mujoco.__version__,
            "integrator": self.integrator,
            "contacts": self.contacts,
            "damping": self.damping.tolist(),
            "friction": self.friction.tolist(),
            "armature": self.armature.tolist(),
            "disturbance": None
            if self._tau_ext_const is None and self._tau_ext is None
            else "function of t"
            if self._tau_ext_const is None
            else self._tau_ext_const.tolist(),
            "consistency": None if report is None else report.__dict__.copy(),
        }

    def __repr__(self) -> str:
        return f"MujocoPlant('{self.robot.name}', nv={self.nv}, integrator={self.integrator!r})"

    # ------------------------------------------------------------------ dynamics
    def tau_ext(self, t: float) -> np.ndarray | None:
        """τ_ext(t) ``(nv,)`` (N·m), or None without a disturbance."""
        if self._tau_ext is None:
            return self._tau_ext_const
        out = np.asarray(self._tau_ext(t), dtype=float)
        if out.shape != (self.nv,) or not np.all(np.isfinite(out)):
            raise ConfigError(f"MujocoPlant: disturbance({t:g}) must return {self.nv} finite numbers, got {out!r}")
        return out

    def mass_matrix(self, q: object) -> np.ndarray:
        """MuJoCo's M(q) + diag(armature), ``(nv, nv)`` (kg·m²), in the robot's joint order."""
        self._load(q, np.zeros(self.nv))
        mujoco.mj_forward(self._model, self._data)
        full = np.zeros((self._model.nv, self._model.nv))
        mujoco.mj_fullM(self._model, self._data, full)
        return full[np.ix_(self._dof_adr, self._dof_adr)]

    def bias(self, q: object, v: object) -> np.ndarray:
        """MuJoCo's ``qfrc_bias`` = C(q, q̇) q̇ + G(q), ``(nv,)`` (N·m)."""
        self._load(q, v)
        mujoco.mj_forward(self._model, self._data)
        return self._data.qfrc_bias[self._dof_adr].copy()

    def forward_dynamics(self, t: float, q: object, v: object, tau: object) -> np.ndarray:
        """q̈ ``(nv,)`` (rad/s²) from MuJoCo's forward dynamics with τ ``(nv,)`` (N·m) applied at
        (q ``(nq,)``, q̇ ``(nv,)``): damping, frictionloss and limit constraints included; t unused."""
        self._load(q, v, tau)
        ext = self.tau_ext(t)
        if ext is not None:
            self._data.qfrc_applied[self._dof_adr] += ext
        mujoco.mj_forward(self._model, self._data)
        return self._data.qacc[self._dof_adr].copy()

    def step(
        self, t: float, q: object, v: object, tau: object, h: float, substeps: int = 1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The state one period h (s) after t with τ ``(nv,)`` held (zero-order hold):
        ``(q⁺ (nq,), q̇⁺ (nv,), dx (nv,))``, dx = q⁺ ⊖ q, by ``substeps`` MuJoCo steps of h / substeps."""
        h = _validation.scalar(h, "h")
        _validation.integer(substeps, "substeps", minimum=1, expected="a whole number ≥ 1", whole_floats=False)
        theta0 = self._load(q, v, tau)
        tau = self._data.qfrc_applied[self._dof_adr].copy()
        dt = h / int(substeps)
        self._model.opt.timestep = dt
        for i in range(int(substeps)):
            ext = self.tau_ext(t + i * dt)
            if ext is not None:
                self._data.qfrc_applied[self._dof_adr] = tau + ext
            mujoco.mj_step(self._model, self._data)
        theta = self._data.qpos[self._qpos_adr].copy()
        q_next = self.robot.to_configuration(theta) if self._continuous else theta
        return q_next, self._data.qvel[self._dof_adr].copy(), theta - theta0

    def start(self, h: float, substeps: int = 1) -> PlantRun:
        """The per-run form for a loop of period h (s): :meth:`step`'s numbers without its
        input checks (the loop hands it arrays it built) and with the time step set once."""
        self.step(0.0, self.robot.neutral(), np.zeros(self.nv), np.zeros(self.nv), h, substeps)  # checks h, substeps
        return _MujocoRun(self, h, int(substeps))

    # ------------------------------------------------------------------ load-time check
    def check_consistency(self, states: int = 8, *, seed: int = 0, tolerance: float = 1e-9) -> ConsistencyReport:
        """Compare MuJoCo with Pinocchio at ``states`` seeded random (q, q̇) (see the module docstring).

        Raises:
            PlantMismatchError: the worst relative difference of M or of the bias exceeds
                ``tolerance``, or the passive force differs from −b ⊙ q̇ by more than
                ``tolerance`` × max(1, ‖b ⊙ q̇‖∞); the message names the state, the joints and
                the values.
        """
        robot, rng = self.robot, np.random.default_rng(seed)
        worst = {"mass_matrix": 0.0, "bias": 0.0, "passive": 0.0}
        for k in range(states):
            q = robot.random_configuration(rng)
            v = rng.uniform(-1.0, 1.0, robot.nv) * np.minimum(robot.velocity_limits, 2.0)
            # the robot's own armature (an MJCF file's, or identified) is in its M(q) already
            M_pin = robot.mass_matrix(q) + np.diag(self.armature - np.asarray(robot.model.armature))
            b_pin = robot.inverse_dynamics(q, v, np.zeros(robot.nv))
            M_mj, b_mj = self.mass_matrix(q), self.bias(q, v)
            passive = self._data.qfrc_passive[self._dof_adr]
            errors = {
                "mass_matrix": (M_mj, M_pin, "M(q) + diag(armature)"),
                "bias": (b_mj, b_pin, "C(q, q̇) q̇ + G(q)"),
                "passive": (passive, -self.damping * v, "−damping ⊙ q̇"),
            }
            for name, (mine, theirs, what) in errors.items():
                scale = max(1.0, float(np.abs(theirs).max()))
                err = float(np.abs(mine - theirs).max()) / scale
                worst[name] = max(worst[name], err)
                if err > tolerance:
                    raise PlantMismatchError(_mismatch_message(robot, k, what, mine, theirs, err, tolerance, q, v))
        return ConsistencyReport(states=states, **worst)

    # ------------------------------------------------------------------ helpers
    def _set(self, field: np.ndarray, dofs: np.ndarray, value: _validation.UserValue, name: str) -> np.ndarray:
        if value is None:
            return np.array(field[dofs], dtype=float)
        arr = np.broadcast_to(np.asarray(value, dtype=float), (self.nv,)) if np.ndim(value) == 0 else value
        arr = _validation.vector(arr, self.nv, name, labels=self.robot.joint_names)
        if np.any(arr < 0):
            raise ConfigError(f"{name} must be ≥ 0 on every joint, got {arr.tolist()}")
        field[dofs] = arr
        return arr.copy()

    def _load(self, q: object, v: object, tau: object | None = None) -> np.ndarray:
        robot, d = self.robot, self._data
        q = robot.check_q(q)
        theta = robot.to_coordinates(q) if self._continuous else q
        d.qpos[self._qpos_adr] = theta
        d.qvel[self._dof_adr] = robot.check_v(v)
        d.qfrc_applied[:] = 0.0
        if tau is not None:
            d.qfrc_applied[self._dof_adr] = robot.check_v(tau, "tau")
        d.time = 0.0
        return theta


class _MujocoRun(PlantRun):
    """:meth:`MujocoPlant.step` bound to one period, on the plant's MjData (one run at a time)."""

    def __init__(self, plant: MujocoPlant, h: float, substeps: int) -> None:
        self.plant, self.substeps = plant, substeps
        self.model, self.data = plant._model, plant._data
        self.qpos, self.dofs = plant._qpos_adr, plant._dof_adr
        self.dt = h / substeps

    def step(
        self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        plant, d = self.plant, self.data
        theta0 = plant.robot.to_coordinates(q) if plant._continuous else q
        d.qpos[self.qpos] = theta0
        d.qvel[self.dofs] = v
        self.model.opt.timestep = self.dt  # another run of the same plant may have changed it
        for i in range(self.substeps):
            ext = plant.tau_ext(t + i * self.dt)
            d.qfrc_applied[self.dofs] = tau if ext is None else tau + ext
            mujoco.mj_step(self.model, d)
        theta = d.qpos[self.qpos]
        q_next = plant.robot.to_configuration(theta) if plant._continuous else theta.copy()
        return q_next, d.qvel[self.dofs].copy(), theta - theta0


def _mismatch_message(
    robot: Robot, k: int, what: str, mine: np.ndarray, theirs: np.ndarray, err: float, tol: float, q, v
) -> str:
    idx = np.unravel_index(int(np.argmax(np.abs(mine - theirs))), mine.shape)
    joints = ", ".join(robot.joint_names[i] for i in idx)
    return (
        f"MuJoCo and Pinocchio disagree on {what} of '{robot.name}' at random state {k} "
        f"(q = {np.round(q, 4).tolist()}, q̇ = {np.round(v, 4).tolist()}): entry [{joints}] is "
        f"{float(mine[idx]):.10g} in MuJoCo and {float(theirs[idx]):.10g} in Pinocchio (relative difference "
        f"{err:.3e} > {tol:.1e}); the two compilers read the URDF differently — check its inertias "
        "(MuJoCo refuses or rebalances tensors that violate the triangle inequality), mimic joints and fixed links"
    )


__all__ = ["COMPILER", "INTEGRATORS", "ConsistencyReport", "MujocoPlant"]
