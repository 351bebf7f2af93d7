"""What an identification found, and how well it predicts torque on another motion.

:class:`Identification` holds the standard parameters π ``(p,)`` (the consistent or
least-squares fit, the URDF's values in the unidentifiable directions), the base parameters
β = K π ``(r,)`` with their covariance, the fit's residuals, and how each log was prepared.
:meth:`Identification.validate` predicts the torque of another log — prepared with the same
filter — and compares it with the measured one:

    e_j = RMS_t(τ̂_j − τ_j) / RMS_t(τ_j)  per joint,   e = ‖τ̂ − τ‖_F / ‖τ‖_F  overall

beside the same numbers for the nominal model (the URDF as given, no rotor inertia).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from armtrack.identify.base import BaseParameters
from armtrack.identify.consistent import Consistency
from armtrack.identify.filtering import coulomb_columns, prepare
from armtrack.identify.fit_rows import row_thresholds
from armtrack.identify.log import MotionLog
from armtrack.identify.regressor import JOINT_TERMS, Regressor
from armtrack.models.friction import FrictionModel
from armtrack.robot import Robot


@dataclass(frozen=True, eq=False)
class Validation:
    """Torque prediction on a log the fit did not use.

    Attributes:
        source: the log.
        t: sample times ``(N,)`` (s); measured, predicted, nominal: τ ``(N, nv)`` (N·m).
        joint_names: the joints.
        moving: ``(N, nv)``, where the joint moves at least the fit's ``min_velocity`` (the
            errors are on every sample; ``to_dict`` adds them on these alone).
    """

    source: str
    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    nominal: np.ndarray
    joint_names: tuple[str, ...]
    moving: np.ndarray | None = None

    @staticmethod
    def _errors(pred: np.ndarray, meas: np.ndarray, mask: np.ndarray | None = None) -> dict[str, Any]:
        if mask is not None:  # the other samples count as exact: each joint's sums over its moving samples
            pred, meas = np.where(mask, pred, 0.0), np.where(mask, meas, 0.0)
        rms = np.sqrt(np.mean((pred - meas) ** 2, axis=0))
        scale = np.sqrt(np.mean(meas**2, axis=0))
        return {
            "rms_error": rms.tolist(),
            "relative_rms_error": (rms / np.maximum(scale, 1e-300)).tolist(),
            "overall_relative_rms_error": float(np.linalg.norm(pred - meas) / max(np.linalg.norm(meas), 1e-300)),
        }

    def to_dict(self) -> dict[str, Any]:
        ident, nom = self._errors(self.predicted, self.measured), self._errors(self.nominal, self.measured)
        return {
            "log": self.source,
            "samples": len(self.t),
            "joint_names": list(self.joint_names),
            "measured_rms": np.sqrt(np.mean(self.measured**2, axis=0)).tolist(),
            "identified": ident,
            "nominal": nom,
            "worst_joint_relative_rms_error": max(ident["relative_rms_error"]),
            "moving_samples": None if self.moving is None else {
                "share": self.moving.mean(axis=0).tolist(),
                "identified": self._errors(self.predicted, self.measured, self.moving)["relative_rms_error"],
            },
        }  # fmt: skip


@dataclass(frozen=True, eq=False)
class Identification:
    """The result of :func:`armtrack.identify.identify` (see the module). ``torque``, ``residual``
    and ``nominal_torque`` are ``(N, nv)`` on the fit's samples, at times ``t`` ``(N,)`` (the logs
    one after the other)."""

    robot: Robot
    regressor: Regressor
    base: BaseParameters
    settings: Any
    pi: np.ndarray
    beta: np.ndarray
    cov: np.ndarray
    weights: np.ndarray
    residual: np.ndarray
    torque: np.ndarray
    condition: float
    filters: list[dict[str, Any]]
    fixed: np.ndarray
    consistency: Consistency
    sources: list[str]
    t: np.ndarray
    nominal_torque: np.ndarray
    timings: dict[str, float] = field(default_factory=dict)
    friction_velocity_search: dict[str, Any] | None = None
    rows_used: int = 0
    row_thresholds: list[list[float]] = field(default_factory=list)

    @property
    def sigma(self) -> np.ndarray:
        """σ(β̂_i) ``(r,)`` from the residual covariance."""
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    @property
    def beta_nominal(self) -> np.ndarray:
        """β of the URDF as given ``(r,)``."""
        return self.base.values(self.regressor.nominal)

    def joint_terms(self) -> dict[str, np.ndarray]:
        """Per joint ``(nv,)``: damping b, friction f_c, armature I_a, offset (zeros for absent terms)."""
        split = self.regressor.split(self.pi)
        return {k: split[k] for k in JOINT_TERMS}

    def friction_model(self) -> FrictionModel:
        """The identified b and f_c with the fit's law (v_s, T, σ)."""
        terms, reg = self.joint_terms(), self.regressor
        shape = _scales(np.where(reg.ramp, "ramp", "tanh"))
        return FrictionModel(
            tuple(terms["damping"]), tuple(terms["friction"]), _scales(reg.v_s), _scales(reg.lead), shape
        )

    def own_links(self) -> np.ndarray:
        """Each moving link's own identified 10 parameters ``(nb, 10)`` (π_b − F_b)."""
        return self.pi[: self.regressor.n_inertial].reshape(self.regressor.nb, 10) - self.fixed

    def predict(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, *, nominal: bool = False, coulomb=None):
        """τ̂ ``(N, nv)`` (N·m) of the identified (or nominal) model at configurations q ``(N, nq)``
        (``coulomb``: the friction columns, as in :meth:`Regressor.matrix`)."""
        return self.regressor.torque(self.regressor.nominal if nominal else self.pi, q, v, a, coulomb)

    def residual_rms(self) -> np.ndarray:
        """RMS of the fit's residual per joint ``(nv,)`` (N·m), on the filtered, decimated samples."""
        return np.sqrt(np.mean(self.residual**2, axis=0))

    def validate(self, log: MotionLog) -> Validation:
        """Predict ``log``'s torque (prepared with this fit's cut-off) and compare (see the module)."""
        info = self.filters[0]
        cutoff = info.get("cutoff_hz")
        continuous = np.array([j.kind == "continuous" for j in self.robot.joints])
        v_s = self.regressor.v_s
        p = prepare(log, cutoff=cutoff, continuous=continuous, derivatives=self.settings.derivatives,
                    friction_velocity=np.unique(v_s), torque_shift=self.settings.torque_shift)  # fmt: skip
        q = np.stack([self.robot.to_configuration(th) for th in p.q]) if self.robot.has_continuous_joints else p.q
        coulomb = coulomb_columns(p, v_s, self.regressor.lead, self.regressor.ramp)
        nominal = self.predict(q, p.v, p.a, nominal=True, coulomb=coulomb)
        return Validation(
            log.source,
            p.t,
            p.tau,
            self.predict(q, p.v, p.a, coulomb=coulomb),
            nominal,
            self.robot.joint_names,
            np.abs(p.v) >= row_thresholds(p.info, self.settings.min_velocity, p.v.shape[1]),
        )


def _scales(values: np.ndarray):
    """v_s, T or σ ``(nv,)`` as FrictionModel takes them: one value when every joint has the same."""
    items = values.tolist()
    return items[0] if all(x == items[0] for x in items) else tuple(items)


__all__ = ["Identification", "Validation"]
