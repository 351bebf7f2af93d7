"""``Robot``: the one object that owns a Pinocchio model and its data.

Callers never see ``pin.Data``. Every method validates its inputs once (shape, finiteness)
and returns fresh arrays, never views into Pinocchio's workspace.

Dynamics (eq. 1 of the paper), with n = nv joints:

    M(q) q̈ + C(q, q̇) q̇ + G(q) = τ

``q`` has shape ``(nq,)`` (a continuous joint stores ``(cos θ, sin θ)``, so ``nq ≥ nv``);
``q̇``, ``q̈``, ``τ`` have shape ``(nv,)``. Units: rad (m for prismatic joints), rad/s, rad/s²,
N·m (N). Gravity is the world's −z axis, 9.81 m/s².
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import (
    ArmtrackFileNotFoundError,
    ConfigError,
    DynamicsLintError,
    InvalidConfigurationError,
    UnknownNameError,
    UnsupportedRobotError,
)
from armtrack.models import examples as _examples
from armtrack.models.capacity import check_model_fits
from armtrack.models.joints import Joint, joint_kind, scaled_inertia_model
from armtrack.models.lint import mimic_joints
from armtrack.models.mass_check import check_mass_matrix
from armtrack.models.meshes import visual_geometry
from armtrack.models.reduction import LockedJoints, check_mimic, kept_entries, reduce_model, reference_from_srdf
from armtrack.models.units import JointUnits
from armtrack.models.urdf_load import load_urdf_model
from armtrack.models.urdf_source import UrdfSource, read_urdf_source


class Robot:
    """A fixed-base arm: Pinocchio model, data and the dynamics terms of eq. (1).

    Build one with :meth:`from_urdf`, :meth:`from_example` or :meth:`paper_arm`.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str | None = None,
        urdf_path: Path | None = None,
        package_dirs: Sequence[str | Path] = (),
        full_model: pin.Model | None = None,
        locked: Mapping[str, float] | None = None,
        q_locked_full: np.ndarray | None = None,
        reference: np.ndarray | None = None,
    ) -> None:
        check_model_fits(model.nv, f"robot '{name or model.name}'")
        self._model = model
        self._data = model.createData()
        self.name = name or model.name
        self.urdf_path = urdf_path
        #: the MJCF file of a robot loaded by :meth:`from_mjcf` (else ``None``)
        self.mjcf_path: Path | None = None
        #: the URDF :meth:`from_urdf` parsed (else ``None``: parsed from ``urdf_path`` when needed)
        self._urdf_source: UrdfSource | None = None
        self.package_dirs = tuple(Path(p) for p in package_dirs)
        self._full_model = full_model if full_model is not None else model
        self.locked: dict[str, float] = dict(locked or {})
        self._q_locked_full = q_locked_full
        self.joints: tuple[Joint, ...] = tuple(
            Joint(model.names[i], joint_kind(j), j.idx_q, j.nq, j.idx_v) for i, j in enumerate(model.joints) if i > 0
        )
        unsupported = [j.name for j in self.joints if j.kind == "other"]
        if unsupported:
            raise UnsupportedRobotError(
                f"robot '{self.name}': joints {unsupported} are not single-axis joints; armtrack "
                "supports fixed-base arms of revolute, continuous and prismatic joints"
            )
        if model.nv == 0:
            raise UnsupportedRobotError(
                f"robot '{self.name}': the model has no moving joint to control; armtrack "
                "supports fixed-base arms of revolute, continuous and prismatic joints"
            )
        self._srdf_reference = None if reference is None else np.array(reference, dtype=float)
        self._check_mass_matrix()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        locked_joints: LockedJoints = (),
        package_dirs: Sequence[str | Path] | None = None,
        srdf: str | Path | None = None,
        name: str | None = None,
    ) -> Robot:
        """Load a fixed-base arm from a URDF file.

        Args:
            path: the URDF file. It is checked by :func:`armtrack.models.lint.lint_urdf`
                before Pinocchio parses it.
            locked_joints: joints to hold fixed (a reduced model is built): a sequence of
                names, held at their neutral value, or a mapping name → value (rad or m).
            package_dirs: folders in which ``package://`` mesh paths are resolved (only the
                viewer needs meshes; dynamics never does).
            srdf: optional SRDF whose first ``group_state`` (``default`` if present) becomes
                :meth:`reference_configuration`.
            name: robot name; default the URDF's.
        """
        path = Path(path).expanduser()
        full, source = load_urdf_model(path)
        reference_full = reference_from_srdf(full, srdf)
        model, locked, q_full = reduce_model(full, locked_joints, path)
        check_mimic(mimic_joints(source), locked, path)
        reference = None if reference_full is None else kept_entries(full, model, reference_full)
        robot = cls(
            model,
            name=name or full.name,
            urdf_path=path,
            package_dirs=tuple(package_dirs or ()),
            full_model=full,
            locked=locked,
            q_locked_full=q_full,
            reference=reference,
        )
        robot._urdf_source = source
        return robot

    @classmethod
    def from_mjcf(cls, path: str | Path, *, locked_joints: LockedJoints = (), name: str | None = None) -> Robot:
        """Load a fixed-base arm from a MuJoCo MJCF file, through Pinocchio's MJCF parser.

        The file gets the same checks as a URDF (see :mod:`armtrack.models.mjcf`);
        ``locked_joints`` and ``name`` are as in :meth:`from_urdf`.
        """
        from armtrack.models.mjcf import build_mjcf_model

        path = Path(path)
        full = build_mjcf_model(path, locked_joints)
        model, locked, q_full = reduce_model(full, locked_joints, path)
        robot = cls(model, name=name or full.name, full_model=full, locked=locked, q_locked_full=q_full)
        robot.mjcf_path = path
        return robot

    @classmethod
    def from_example(cls, name: str, *, locked_joints: LockedJoints = ()) -> Robot:
        """Load one of example-robot-data's arms by name (``panda``, ``ur5``, ``kinova``, …),
        or the paper's arm as ``"paper_arm"`` (the name the command line uses).

        The URDF, SRDF and meshes come from the installed ``example-robot-data`` package.
        See :data:`armtrack.models.examples.EXAMPLES` for the names and, for each, the
        joints one usually locks (e.g. the Panda's fingers) and, for an arm whose neutral
        posture sits on a joint limit, the reference posture (:meth:`reference_configuration`).
        """
        if name == "paper_arm":  # the name --robot and [robot] example accept for the paper's arm
            if locked_joints:
                raise ConfigError("the paper_arm has only two joints; it cannot lock any")
            return cls.paper_arm()
        urdf, srdf, share = _examples.example_paths(name)
        robot = cls.from_urdf(urdf, locked_joints=locked_joints, package_dirs=[share], srdf=srdf, name=name)
        posture = dict(_examples.example(name).posture)  # the registry's posture, where no SRDF gives one
        if posture and robot._srdf_reference is None:
            theta = np.array([posture.get(n, 0.0) for n in robot.joint_names])
            robot._srdf_reference = robot.to_configuration(theta)
        return robot

    @classmethod
    def paper_arm(cls) -> Robot:
        """The paper's two-link arm (Table 1), from ``urdf/two_link_arm.urdf``."""
        from armtrack.models import paper_arm_urdf

        return cls.from_urdf(paper_arm_urdf())

    def with_scaled_inertia(self, scale: float | Sequence[float]) -> Robot:
        """A copy whose link masses and inertias are multiplied by ``scale`` (model mismatch).

        ``scale`` is one factor for every body, or one per joint (the body that joint moves).
        Centres of mass are kept, so M, C and G of the copy are exactly ``scale`` times the
        original's when ``scale`` is a scalar. Use it as the controller's (wrong) model of the
        plant: ``BacksteppingController(robot.with_scaled_inertia(1.1))``.
        """
        model, factors = scaled_inertia_model(self._model, scale, self.joint_names)
        clone = self._with_model(model)
        clone.name = f"{self.name} (inertia x{np.round(factors, 3).tolist()})"
        return clone

    def with_armature(self, armature: Sequence[float] | np.ndarray) -> Robot:
        """A copy whose model carries rotor inertia I_a ``(nv,)`` (kg·m², ≥ 0), Pinocchio's
        ``model.armature``: CRBA gives M(q) + diag(I_a), RNEA adds I_a ⊙ q̈ and ABA solves with
        M + diag(I_a); C(q, q̇) and G(q) are unchanged (I_a is constant)."""
        arr = _validation.vector(armature, self.nv, "armature", labels=self.joint_names)
        if np.any(arr < 0):
            raise DynamicsLintError(f"with_armature: rotor inertias must be ≥ 0 kg·m², got {arr.tolist()}")
        model = self._model.copy()
        model.armature = arr
        return self._with_model(model)

    def _with_model(self, model: pin.Model) -> Robot:
        """A copy of this robot on another (modified) copy of its model."""
        clone = Robot.__new__(Robot)
        clone.__dict__.update(self.__dict__)
        clone._model, clone._data = model, model.createData()
        clone.locked = dict(self.locked)
        return clone

    # ------------------------------------------------------------------ description
    @property
    def model(self) -> pin.Model:
        """The (reduced) Pinocchio model. Read it; do not modify it."""
        return self._model

    @property
    def nq(self) -> int:
        """Size of a configuration vector q."""
        return int(self._model.nq)

    @property
    def nv(self) -> int:
        """Number of degrees of freedom n (size of q̇, q̈, τ)."""
        return int(self._model.nv)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the moving joints, in velocity order."""
        return tuple(j.name for j in self.joints)

    @property
    def has_continuous_joints(self) -> bool:
        """Whether some joint is continuous (then ``nq > nv``)."""
        return self.nq != self.nv

    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint-coordinate limits, each ``(nv,)`` (±inf for continuous joints)."""
        lo, hi = np.full(self.nv, -np.inf), np.full(self.nv, np.inf)
        for j in self.joints:
            if j.kind != "continuous":
                lo[j.idx_v] = self._model.lowerPositionLimit[j.idx_q]
                hi[j.idx_v] = self._model.upperPositionLimit[j.idx_q]
        return lo, hi

    @property
    def velocity_limits(self) -> np.ndarray:
        """Joint velocity limits, ``(nv,)`` (rad/s or m/s) as stated in the URDF."""
        return np.array(self._model.velocityLimit, dtype=float)

    @property
    def effort_limits(self) -> np.ndarray:
        """Joint effort limits, ``(nv,)`` (N·m or N) as stated in the URDF."""
        return np.array(self._model.effortLimit, dtype=float)

    @property
    def units(self) -> JointUnits:
        """The unit of each joint's quantities: rad, rad/s, N·m, or m, m/s, N for a prismatic joint."""
        return JointUnits.of(self)

    def joint_index(self, name: str) -> int:
        """Velocity index of joint ``name``; unknown names list the valid ones."""
        for j in self.joints:
            if j.name == name:
                return j.idx_v
        raise UnknownNameError(
            f"robot '{self.name}' has no moving joint '{name}'; its joints are {list(self.joint_names)}"
        )

    def __repr__(self) -> str:
        locked = f", locked={sorted(self.locked)}" if self.locked else ""
        return f"Robot('{self.name}', nq={self.nq}, nv={self.nv}, joints={list(self.joint_names)}{locked})"

    # ------------------------------------------------------------------ validation
    def check_q(self, q: object, name: str = "q") -> np.ndarray:
        """``q`` as a fresh ``(nq,)`` array; continuous joints must hold a unit (cos, sin)."""
        arr = _validation.vector(q, self.nq, name)
        for j in self.joints:
            if j.kind == "continuous":
                c, s = arr[j.idx_q : j.idx_q + 2]
                if abs(c * c + s * s - 1.0) > 1e-6:
                    raise InvalidConfigurationError(
                        f"{name}: continuous joint '{j.name}' stores (cos θ, sin θ) = ({c}, {s}), "
                        "which is not a unit vector; build q with Robot.to_configuration(angles)"
                    )
        return arr

    def check_v(self, v: object, name: str = "v") -> np.ndarray:
        """``v`` as a fresh ``(nv,)`` array (velocities, accelerations, torques)."""
        return _validation.vector(v, self.nv, name, labels=self.joint_names)

    def _check_mass_matrix(self) -> None:
        check_mass_matrix(self.name, self._model, self.mass_matrix(self.neutral()))

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: object) -> np.ndarray:
        """M(q), ``(nv, nv)``, symmetric positive definite (Property 1, eq. 3) (kg·m²), by CRBA."""
        q = self.check_q(q)
        M = pin.crba(self._model, self._data, q)
        return np.triu(M) + np.triu(M, 1).T

    def coriolis_matrix(self, q: object, v: object) -> np.ndarray:
        """C(q, q̇), ``(nv, nv)`` (N·m·s), Pinocchio's Christoffel-consistent form.

        Ṁ − 2C is skew-symmetric (Property 2, eq. 4) and C(q, x) y = C(q, y) x (Property 3, eq. 5).
        """
        q, v = self.check_q(q), self.check_v(v)
        return np.array(pin.computeCoriolisMatrix(self._model, self._data, q, v))

    def gravity(self, q: object) -> np.ndarray:
        """G(q), ``(nv,)`` (N·m): the torque that holds the arm still against gravity, ∂U/∂q."""
        return np.array(pin.computeGeneralizedGravity(self._model, self._data, self.check_q(q)))

    def forward_dynamics(self, q: object, v: object, tau: object) -> np.ndarray:
        """q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − G(q)) (eq. 2), ``(nv,)``, by ABA."""
        q, v, tau = self.check_q(q), self.check_v(v), self.check_v(tau, "tau")
        return np.array(pin.aba(self._model, self._data, q, v, tau))

    def inverse_dynamics(self, q: object, v: object, a: object) -> np.ndarray:
        """τ = M(q) q̈ + C(q, q̇) q̇ + G(q) (eq. 1), ``(nv,)``, by RNEA."""
        q, v, a = self.check_q(q), self.check_v(v), self.check_v(a, "a")
        return np.array(pin.rnea(self._model, self._data, q, v, a))

    # ------------------------------------------------------------------ configuration space
    def integrate(self, q: object, v: object, dt: float = 1.0) -> np.ndarray:
        """q ⊕ v·dt on the configuration manifold, ``(nq,)``; ``dt`` in s (any finite sign)."""
        q, v = self.check_q(q), self.check_v(v)
        return np.array(pin.integrate(self._model, q, v * _validation.scalar(dt, "dt")))

    def difference(self, q0: object, q1: object) -> np.ndarray:
        """The velocity that takes q0 to q1 in unit time (q1 ⊖ q0), ``(nv,)``.

        For revolute and prismatic joints this is ``q1 − q0``; for continuous joints the
        angle difference wrapped to (−π, π].
        """
        q0, q1 = self.check_q(q0, "q0"), self.check_q(q1, "q1")
        return np.array(pin.difference(self._model, q0, q1))

    def neutral(self) -> np.ndarray:
        """The neutral configuration (all joint coordinates zero), ``(nq,)``."""
        return np.array(pin.neutral(self._model))

    def reference_configuration(self) -> np.ndarray:
        """A sensible posture inside the joint limits, ``(nq,)``.

        The SRDF's ``default`` (or first) state if one was given, else the neutral
        configuration. A revolute joint outside its limits is moved by ±2π when that brings it
        inside (SRDFs often write angles in another range), and to mid-range otherwise.
        """
        base = self.neutral() if self._srdf_reference is None else self._srdf_reference
        theta = self.to_coordinates(base)
        lo, hi = self.position_limits
        for j in self.joints:
            i = j.idx_v
            if lo[i] <= theta[i] <= hi[i]:
                continue
            shifted = [theta[i] + k * 2 * np.pi for k in (-1, 1)] if j.kind == "revolute" else []
            inside = [x for x in shifted if lo[i] <= x <= hi[i]]
            theta[i] = inside[0] if inside else 0.5 * (lo[i] + hi[i])
        return self.to_configuration(theta)

    def to_configuration(self, theta: object) -> np.ndarray:
        """Joint coordinates θ ``(nv,)`` → configuration q = neutral ⊕ θ ``(nq,)``."""
        theta = _validation.vector(theta, self.nv, "theta", labels=self.joint_names)
        return np.array(pin.integrate(self._model, pin.neutral(self._model), theta))

    def to_coordinates(self, q: object) -> np.ndarray:
        """Configuration q ``(nq,)`` → joint coordinates θ = q ⊖ neutral ``(nv,)``."""
        return np.array(pin.difference(self._model, pin.neutral(self._model), self.check_q(q)))

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the joint limits, ``(nq,)``.

        Continuous joints draw θ uniformly in [−π, π); joints with infinite limits draw in
        [−π, π] (rad) or [−1, 1] (m). Uses ``rng`` (not Pinocchio's global generator), so
        results are reproducible from a seed.
        """
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(
                f"random_configuration needs a numpy Generator, got {rng!r}; "
                "pass np.random.default_rng(seed) with a fixed seed"
            )
        lo, hi = self.position_limits
        default = np.array([1.0 if j.kind == "prismatic" else np.pi for j in self.joints])
        lo = np.where(np.isfinite(lo), lo, -default)
        hi = np.where(np.isfinite(hi), hi, default)
        return self.to_configuration(rng.uniform(lo, hi))

    # ------------------------------------------------------------------ geometry (viewer)
    def visual_model(self) -> pin.GeometryModel:
        """The visual geometry of the (reduced) model, for the viewer.

        Meshes given as ``package://`` are resolved in ``package_dirs``.
        """
        if self.urdf_path is None:
            raise ArmtrackFileNotFoundError(f"robot '{self.name}' was not loaded from a URDF; it has no geometry")
        source = self._urdf_source or read_urdf_source(self.urdf_path)
        return visual_geometry(self._full_model, source, self.package_dirs, self.locked, self._q_locked_full)
