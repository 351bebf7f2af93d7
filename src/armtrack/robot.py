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

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import (
    ArmtrackFileNotFoundError,
    ConfigError,
    DynamicsLintError,
    InvalidConfigurationError,
    NonFiniteError,
    ShapeError,
    UnknownNameError,
    UnsafePathError,
    UnsupportedRobotError,
    URDFParseError,
)
from armtrack.models import examples as _examples
from armtrack.models._capture import captured_stderr
from armtrack.models.capacity import check_model_fits
from armtrack.models.lint import mimic_joints
from armtrack.models.meshes import geometry_text
from armtrack.models.units import JointUnits
from armtrack.models.urdf_load import load_urdf_model
from armtrack.models.urdf_source import read_urdf_source, vector

LockedJoints = Sequence[str] | Mapping[str, float]


@dataclass(frozen=True)
class Joint:
    """A moving joint of the (reduced) model.

    ``kind`` is ``"revolute"``, ``"continuous"`` (unbounded revolute, two configuration
    entries ``(cos θ, sin θ)``) or ``"prismatic"``; ``idx_q``/``idx_v`` index the
    configuration and velocity vectors.
    """

    name: str
    kind: str
    idx_q: int
    nq: int
    idx_v: int


def _joint_kind(joint: pin.JointModel) -> str:
    short = joint.shortname()
    if joint.nv != 1:
        return "other"
    if joint.nq == 2:
        return "continuous"
    return "prismatic" if ("JointModelP" in short or "Prismatic" in short) else "revolute"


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
        self.package_dirs = tuple(Path(p) for p in package_dirs)
        self._full_model = full_model if full_model is not None else model
        self.locked: dict[str, float] = dict(locked or {})
        self._q_locked_full = q_locked_full
        self.joints: tuple[Joint, ...] = tuple(
            Joint(model.names[i], _joint_kind(j), j.idx_q, j.nq, j.idx_v) for i, j in enumerate(model.joints) if i > 0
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
        reference_full = _reference_from_srdf(full, srdf)
        model, locked, q_full = _reduce(full, locked_joints, path)
        _check_mimic(mimic_joints(source), locked, path)
        reference = None
        if reference_full is not None:  # keep the entries of the joints that remain
            kept = [full.joints[full.getJointId(model.names[i])] for i in range(1, model.njoints)]
            reference = np.concatenate([reference_full[j.idx_q : j.idx_q + j.nq] for j in kept])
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
        model, locked, q_full = _reduce(full, locked_joints, path)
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
        n_bodies = self._model.njoints - 1
        try:
            factors = np.broadcast_to(np.asarray(scale, dtype=float), (n_bodies,))
        except (TypeError, ValueError) as exc:
            raise ShapeError(
                f"with_scaled_inertia: scale must be one number or {n_bodies} numbers (one per joint "
                f"{list(self.joint_names)}), got {scale!r}"
            ) from exc
        if not np.all(np.isfinite(factors)) or np.any(factors <= 0):
            raise DynamicsLintError(f"with_scaled_inertia: scales must be finite and > 0, got {scale!r}")
        model = self._model.copy()
        for i, f in enumerate(factors, start=1):
            body = model.inertias[i]
            model.inertias[i] = pin.Inertia(body.mass * f, body.lever.copy(), body.inertia * f)
        clone = Robot.__new__(Robot)
        clone.__dict__.update(self.__dict__)
        clone._model, clone._data = model, model.createData()
        clone.locked = dict(self.locked)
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
        M = self.mass_matrix(self.neutral())
        if not np.all(np.isfinite(M)):
            raise DynamicsLintError(
                f"robot '{self.name}': the mass matrix at the neutral configuration overflows double precision "
                f"(largest body mass {max(b.mass for b in self._model.inertias):.3g} kg); check the units of the "
                "masses (kg) and inertias (kg·m²)"
            )
        eig = np.linalg.eigvalsh(M)
        # singular: M loses rank at the scale of its smallest diagonal entry (a joint moving no inertia,
        # two joints moving the same inertia); ill-conditioned: M has full rank, but the bodies' inertias
        # span more orders of magnitude than a double resolves
        if eig.min() <= 1e-12 * max(1.0, float(np.diag(M).min())):
            raise DynamicsLintError(
                f"robot '{self.name}': the mass matrix at the neutral configuration is singular "
                f"(eigenvalues {eig.tolist()}); some joint moves no inertia. Give its links mass "
                "and inertia, or lock it"
            )
        if eig.min() <= 1e-12 * eig.max():
            masses = {self._model.names[i]: self._model.inertias[i].mass for i in range(1, self._model.njoints)}
            heavy, light = max(masses, key=masses.get), min(masses, key=masses.get)
            raise DynamicsLintError(
                f"robot '{self.name}': the mass matrix at the neutral configuration is ill-conditioned: its "
                f"eigenvalues span {eig.min():.3g} to {eig.max():.3g} (condition number "
                f"{eig.max() / eig.min():.2g} > 1e12), "
                f"so double-precision dynamics lose every significant digit. The body of joint '{heavy}' weighs "
                f"{masses[heavy]:.3g} kg and that of '{light}' {masses[light]:.3g} kg; check the units of the masses "
                "(kg) and inertias (kg·m²)"
            )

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
        source = getattr(self, "_urdf_source", None) or read_urdf_source(self.urdf_path)
        text = geometry_text(source, self.package_dirs)  # every mesh checked; nothing opened yet
        allowed = {mesh.get("filename") for mesh in ET.fromstring(text).iter("mesh")}
        with captured_stderr() as messages:
            try:
                geom = pin.buildGeomFromUrdfString(self._full_model, text, pin.GeometryType.VISUAL, package_dirs=[])
                error = None
            except (RuntimeError, ValueError) as exc:
                error = exc
        if error is not None:
            raise URDFParseError(
                f"{self.urdf_path}: Pinocchio could not build the visual model: {' | '.join(messages[:3]) or error}"
            ) from None
        for g in geom.geometryObjects:
            if g.meshPath and g.meshPath not in allowed and Path(g.meshPath).suffix:
                raise UnsafePathError(
                    f"{self.urdf_path}: Pinocchio resolved a mesh to {g.meshPath}, which was not checked"
                )
        if self._q_locked_full is None:
            return geom
        lock_ids = [self._full_model.getJointId(n) for n in self.locked]
        _, reduced = pin.buildReducedModel(self._full_model, geom, lock_ids, self._q_locked_full)
        return reduced


def _reference_from_srdf(model: pin.Model, srdf: str | Path | None) -> np.ndarray | None:
    """The SRDF's ``default`` (or first) ``group_state`` as a configuration of ``model``, or None.

    The SRDF must be well-formed (no DTD), and every ``<joint name value>`` of its group states
    must name a joint of the model and hold a plain number; anything else is an error."""
    if srdf is None:
        return None
    srdf = Path(srdf).expanduser()
    if not srdf.is_file():
        raise ArmtrackFileNotFoundError(f"SRDF file not found: {srdf}")
    source = read_urdf_source(srdf)
    names = set(model.names)
    for state in source.root.iter("group_state"):
        for joint in state.iter("joint"):
            where = f"SRDF {srdf}: <group_state name='{state.get('name')}'> joint '{joint.get('name')}'"
            if joint.get("name") not in names:
                raise URDFParseError(f"{where} is not a joint of the URDF; valid names: {list(model.names)[1:]}")
            vector(joint, "value", srdf, where, size=len(joint.get("value", "").split()))
    with captured_stderr() as messages:
        try:
            pin.loadReferenceConfigurationsFromXML(model, source.text, False)
            error = None
        except (RuntimeError, ValueError) as exc:
            error = exc
    if error is not None:
        raise URDFParseError(f"SRDF {srdf} could not be read: {' | '.join(messages[:3]) or error}") from None
    refs = {e.key(): np.array(e.data(), dtype=float) for e in model.referenceConfigurations}
    if not refs:
        return None
    key = "default" if "default" in refs else sorted(refs)[0]
    return refs[key]


def _check_mimic(mimics: Mapping[str, tuple[str, float, float]], locked: Mapping[str, float], path: Path) -> None:
    """A ``<mimic>`` joint (q = multiplier · q_leader + offset) is honoured only by locking it and its
    leader at values that satisfy the coupling; Pinocchio's parser would make it independent."""
    for joint, (leader, multiplier, offset) in mimics.items():
        if joint not in locked or leader not in locked:
            raise UnsupportedRobotError(
                f"{path.name}: joint '{joint}' mimics joint '{leader}' (q = {multiplier:g}·q_{leader} + {offset:g}); "
                "armtrack does not simulate coupled joints, and Pinocchio would make it an independent joint. "
                f"Lock both (locked_joints=['{joint}', '{leader}'], CLI: --lock {joint} --lock {leader})"
            )
        want = multiplier * locked[leader] + offset
        if abs(locked[joint] - want) > 1e-9 * max(1.0, abs(want)):
            raise UnsupportedRobotError(
                f"{path.name}: joint '{joint}' mimics '{leader}' (q = {multiplier:g}·q_{leader} + {offset:g}), "
                "so locked "
                f"at {leader}={locked[leader]:g} it must be held at {want:g}, not {locked[joint]:g}"
            )


def _reduce(
    full: pin.Model, locked_joints: LockedJoints, path: Path
) -> tuple[pin.Model, dict[str, float], np.ndarray | None]:
    """Lock joints (hold them at a value) and return the reduced model."""
    if not locked_joints:
        return full, {}, None
    values = _validation.locked_joints(locked_joints)  # one name, names, or name -> value
    moving = [full.names[i] for i in range(1, full.njoints)]
    q_full = pin.neutral(full)
    ids = []
    for jname, value in values.items():
        if jname not in moving:
            raise UnknownNameError(
                f"cannot lock joint '{jname}' of {path.name}: no such moving joint; valid names: {moving}"
            )
        jid = full.getJointId(jname)
        joint = full.joints[jid]
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ConfigError(
                f"locked joint '{jname}': value {value!r} is not a number; give the angle (rad) or "
                "position (m) to hold it at"
            ) from None
        if not np.isfinite(value):
            raise NonFiniteError(f"locked joint '{jname}': value {value} is not finite")
        lo, hi = full.lowerPositionLimit[joint.idx_q], full.upperPositionLimit[joint.idx_q]
        if joint.nq == 1 and lo < hi and not lo - 1e-12 <= value <= hi + 1e-12:
            raise ConfigError(
                f"locked joint '{jname}': value {value:g} is outside its limits [{lo:g}, {hi:g}] in {path.name}; "
                f"give a value inside them (e.g. {jname}={0.5 * (lo + hi):g})"
            )
        if joint.nq == 2:
            q_full[joint.idx_q : joint.idx_q + 2] = (np.cos(value), np.sin(value))
        else:
            q_full[joint.idx_q] = value
        ids.append(jid)
    if len(ids) == len(moving):
        raise UnsupportedRobotError(f"{path.name}: locking {sorted(values)} leaves no joint to control")
    try:
        reduced = pin.buildReducedModel(full, ids, q_full)
    except ValueError as exc:  # e.g. a joint and a link of the same name
        raise UnsupportedRobotError(
            f"{path.name}: Pinocchio cannot lock {sorted(values)}: {exc}; a joint to lock must not share its "
            "name with a link: rename one in a copy of the URDF, or keep that joint moving"
        ) from None
    return reduced, {k: float(v) for k, v in values.items()}, q_full
