"""The arm's torque as a linear function of its parameters: τ = Y(q, q̇, q̈) π.

Columns of Y ``(nv, p)`` per sample, p = 10 n_b + (terms) · nv:

* 10 per body b (Pinocchio's ``computeJointTorqueRegressor`` of the locked model, in its
  order ``m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz``: the mass (kg), the first moment m·c
  of the centre of mass c (kg·m) and the inertia about the body-frame origin (kg·m²), in the
  frame of the joint that moves the body — the frame of its child link in the URDF);
* per joint j, when asked for: ``damping`` (column q̇_j; b_j in N·m·s/rad), ``friction``
  (σ((q̇_j + T_j q̈_j) / v_s,j); the Coulomb level f_c,j in N·m, the smooth law of
  :class:`~armtrack.models.friction.FrictionModel`: σ = tanh and T = 0 by default, the law of
  :class:`~armtrack.parts.plants.PinocchioPlant`),
  ``armature`` (q̈_j; the rotor inertia I_a,j in kg·m², Pinocchio's ``model.armature``) and
  ``offset`` (1; a constant torque o_j in N·m, e.g. a sensor's bias).

So τ_j = [RNEA(q, q̇, q̈)]_j + b_j q̇_j + f_c,j σ((q̇_j + T_j q̈_j) / v_s,j) + I_a,j q̈_j + o_j. Stacked over N
samples, Y has N nv rows, sample-major (row k nv + j is joint j at sample k).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from armtrack.errors import ConfigError
from armtrack.models.friction import FrictionModel, smooth_sign
from armtrack.robot import Robot

#: the v_s (rad/s) compared when ``friction_velocity = "auto"``: 1e-3.5 … 1e-0.5, ratio 10^0.125
FRICTION_VELOCITIES = tuple(float(x) for x in np.logspace(-3.5, -0.5, 25))
#: the friction leads T (s) compared when ``friction_velocity = "auto"``: −10 ms … 20 ms by 2.5 ms
FRICTION_LEADS = tuple(0.0025 * k for k in range(-4, 9))
#: the 10 standard parameters of a body, in Pinocchio's order
INERTIAL = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
#: the per-joint terms a model may have, in column order
JOINT_TERMS = ("damping", "friction", "armature", "offset")
#: units of each parameter, for reports
UNITS = {"m": "kg", "mx": "kg·m", "my": "kg·m", "mz": "kg·m", "damping": "N·m·s/rad", "friction": "N·m",
         "armature": "kg·m²", "offset": "N·m"}  # fmt: skip


def _check_entries(value, name: str, expected: str, key: str) -> None:
    """Each entry of ``value`` (one, or a tuple) checked by FrictionModel as its ``key``."""
    entries = value if isinstance(value, (list, tuple)) else (value,)
    try:
        if not entries:
            raise ConfigError("empty")
        for x in entries:
            FrictionModel((0.0,), (0.0,), **{key: x})
    except ConfigError:
        raise ConfigError(f"{name} must be {expected}, or a tuple of one per joint, got {value!r}") from None


def _per_joint(value, nv: int):
    """``value`` as a tuple of nv entries (one value broadcast); a wrong length is left to FrictionModel."""
    return tuple(value) if isinstance(value, (list, tuple)) else (value,) * nv


@dataclass(frozen=True)
class ModelTerms:
    """Which per-joint terms the model has, and the Coulomb law's velocity scale.

    Attributes:
        friction: viscous damping b and Coulomb friction f_c per joint.
        armature: rotor inertia I_a per joint.
        offset: a constant torque per joint.
        friction_velocity: v_s (rad/s) of f_c σ((q̇ + T q̈) / v_s), > 0: one for every joint, a
            tuple with one per joint ``(nv,)``, or ``"auto"``: the identification chooses the law
            per joint, v_s, T and σ (among :data:`FRICTION_VELOCITIES`, :data:`FRICTION_LEADS`
            and tanh/ramp, those whose fit leaves the least residual; ``friction_lead`` and
            ``friction_shape`` are then not used).
        friction_lead: T (s) with a given v_s: one number or one per joint (default 0).
        friction_shape: σ with a given v_s, ``"tanh"`` (default) or ``"ramp"``, or one per joint.
    """

    friction: bool = True
    armature: bool = True
    offset: bool = False
    friction_velocity: float | tuple[float, ...] | str = "auto"
    friction_lead: float | tuple[float, ...] = 0.0
    friction_shape: str | tuple[str, ...] = "tanh"

    def __post_init__(self) -> None:
        v_s = self.friction_velocity
        _check_entries(self.friction_lead, "friction_lead", "a finite time in s", "lead")
        _check_entries(self.friction_shape, "friction_shape", "'tanh' or 'ramp'", "shape")
        for name in ("friction_lead", "friction_shape"):
            if isinstance(getattr(self, name), list):
                object.__setattr__(self, name, tuple(getattr(self, name)))
        if isinstance(v_s, str) and v_s == "auto":
            return
        values = v_s if isinstance(v_s, tuple) and v_s else (v_s,)
        for x in values:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not np.isfinite(x) or x <= 0:
                raise ConfigError(
                    f"friction_velocity must be a positive speed in rad/s or 'auto' (or a tuple of one speed per "
                    f"joint), got {v_s!r}"
                )
        if isinstance(v_s, tuple):
            object.__setattr__(self, "friction_velocity", tuple(float(x) for x in v_s))

    def velocity_scales(self, nv: int) -> np.ndarray:
        """v_s per joint ``(nv,)`` (rad/s).

        Raises:
            ConfigError: ``"auto"`` (resolved by identify()), or a tuple whose length is not ``nv``.
        """
        v_s = self.friction_velocity
        if isinstance(v_s, str):
            raise ConfigError("the regressor needs numbers for friction_velocity; 'auto' is resolved by identify()")
        if isinstance(v_s, tuple) and len(v_s) != nv:
            raise ConfigError(f"friction_velocity has {len(v_s)} values for {nv} joints; give one, or one per joint")
        return np.broadcast_to(np.asarray(v_s, dtype=float), (nv,)).copy()

    def friction_law(self, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """v_s ``(nv,)`` (rad/s), T ``(nv,)`` (s) and the ramp mask ``(nv,)`` of σ.

        Raises:
            ConfigError: as :meth:`velocity_scales`, or T or σ of a length other than 1 or ``nv``.
        """
        v_s = self.velocity_scales(nv)
        model = FrictionModel((0.0,) * nv, (0.0,) * nv, tuple(v_s), _per_joint(self.friction_lead, nv),
                              _per_joint(self.friction_shape, nv))  # fmt: skip
        return v_s, np.array(model._T, dtype=float), np.array(model._ramp)

    @property
    def joint_terms(self) -> tuple[str, ...]:
        on = {"damping": self.friction, "friction": self.friction, "armature": self.armature, "offset": self.offset}
        return tuple(k for k in JOINT_TERMS if on[k])


class Regressor:
    """Y(q, q̇, q̈) of ``robot`` (its locked model) with the per-joint ``terms`` (see the module).

    Attributes:
        names: the p parameter names, ``"<link>.<m|mx|…>"`` and ``"<joint>.<term>"``.
        body_links: the name used for each body (its URDF child link, else the joint).
        nominal: π of the robot as loaded ``(p,)``: URDF inertias, URDF damping and friction,
            the model's armature, zero offsets.
        v_s: the Coulomb law's velocity scale per joint ``(nv,)`` (rad/s).
        lead: its lead T per joint ``(nv,)`` (s).
        ramp: where its σ is the ramp clip(·, −1, 1) rather than tanh ``(nv,)``.
    """

    def __init__(self, robot: Robot, terms: ModelTerms = ModelTerms(), body_links: tuple[str, ...] | None = None):
        self.v_s, self.lead, self.ramp = terms.friction_law(robot.nv)
        self.robot, self.terms = robot, terms
        model = robot.model
        self.model, self.data = model, model.createData()
        self.nb, self.nv = model.njoints - 1, robot.nv
        self.body_links = tuple(body_links) if body_links is not None else tuple(model.names[1:])
        if len(self.body_links) != self.nb:
            raise ConfigError(f"{self.nb} bodies but {len(self.body_links)} link names")
        self.names = tuple(f"{link}.{k}" for link in self.body_links for k in INERTIAL) + tuple(
            f"{j}.{term}" for term in terms.joint_terms for j in robot.joint_names
        )
        inertial = np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)])
        values = {"damping": model.damping, "friction": model.friction, "armature": model.armature,
                  "offset": np.zeros(self.nv)}  # fmt: skip
        joint = [np.asarray(values[t], dtype=float) for t in terms.joint_terms]
        self.nominal = np.concatenate([inertial, *joint])

    @property
    def p(self) -> int:
        """Number of parameters."""
        return len(self.names)

    @property
    def n_inertial(self) -> int:
        return 10 * self.nb

    def term_columns(self, term: str) -> list[int] | None:
        """The columns of ``term`` for joints 0 … nv − 1, or None when the model lacks it."""
        idx = [self.term_index(term, j) for j in range(self.nv)]
        return None if any(i is None for i in idx) else [int(i) for i in idx if i is not None]

    def term_index(self, term: str, joint: int) -> int | None:
        """Column of ``term`` of joint ``joint`` (velocity index), or None when the model lacks it."""
        terms = self.terms.joint_terms
        if term not in terms:
            return None
        return self.n_inertial + terms.index(term) * self.nv + joint

    def unit(self, name: str) -> str:
        key = name.rsplit(".", 1)[1]
        return UNITS.get(key, "kg·m²")

    def matrix(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, coulomb: np.ndarray | None = None) -> np.ndarray:
        """Y stacked over N samples ``(N nv, p)``: q ``(N, nq)`` configurations, v, a ``(N, nv)``;
        ``coulomb`` ``(N, nv)`` replaces the friction columns σ((q̇ + T q̈) / v_s) (e.g. filtered like τ)."""
        n, nv = len(q), self.nv
        Y = np.zeros((n, nv, self.p))
        model, data = self.model, self.data
        for k in range(n):
            Y[k, :, : self.n_inertial] = pin.computeJointTorqueRegressor(model, data, q[k], v[k], a[k])
        diag = np.arange(nv)
        friction = smooth_sign((v + self.lead * a) / self.v_s, self.ramp) if coulomb is None else coulomb
        columns = {"damping": v, "friction": friction, "armature": a, "offset": np.ones_like(v)}
        for i, term in enumerate(self.terms.joint_terms):
            Y[:, diag, self.n_inertial + i * nv + diag] = columns[term]
        return Y.reshape(n * nv, self.p)

    def torque(self, pi: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray, coulomb=None) -> np.ndarray:
        """τ = Y π ``(N, nv)`` (N·m) at N samples (``coulomb`` as in :meth:`matrix`)."""
        return (self.matrix(q, v, a, coulomb) @ pi).reshape(len(q), self.nv)

    def random_samples(self, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``count`` seeded states (q inside the limits, q̇ and q̈ standard normal), for the structure of Y."""
        rng = np.random.default_rng(seed)
        q = np.stack([self.robot.random_configuration(rng) for _ in range(count)])
        return q, rng.standard_normal((count, self.nv)), rng.standard_normal((count, self.nv))

    def split(self, pi: np.ndarray) -> dict[str, np.ndarray]:
        """π's per-joint terms by name (``(nv,)`` each; zeros for the terms the model lacks) and
        ``"inertial"`` ``(nb, 10)``."""
        out: dict[str, np.ndarray] = {"inertial": pi[: self.n_inertial].reshape(self.nb, 10)}
        for term in JOINT_TERMS:
            idx = self.term_columns(term)
            out[term] = np.zeros(self.nv) if idx is None else pi[idx]
        return out


__all__ = ["FRICTION_LEADS", "INERTIAL", "JOINT_TERMS", "ModelTerms", "Regressor"]
