"""``identify``: from logs of q and τ to the arm's parameters, in the order a user would check them.

1. every log is checked (:mod:`~armtrack.identify.log`) and prepared — filtered, differentiated,
   trimmed, decimated (:mod:`~armtrack.identify.filtering`);
2. the regressor (:mod:`~armtrack.identify.regressor`) of the robot's locked model is evaluated
   on the samples of all logs, stacked; its base parameters (:mod:`~armtrack.identify.base`)
   give Y_B, and a motion that does not excite them all is refused
   (:func:`~armtrack.identify.estimate.check_excitation`);
3. with ``friction_velocity = "auto"``, the Coulomb law f_c σ((q̇ + T q̈) / v_s), per joint: its
   v_s, lead T and shape σ (tanh or a ramp) are those whose OLS fit leaves the least residual,
   Σ_j RMS(r_j)² / RMS(τ_j)² (:mod:`~armtrack.identify.friction_search`: a real joint's dry
   friction is not exactly f_c tanh(q̇/v_s), its rise around rest differs from joint to joint,
   and the law's sharpness and timing matter at the velocity reversals);
4. OLS, then WLS with each joint weighted by its OLS residual, then (the default) the
   physically consistent fit on WLS's reduced problem (:mod:`~armtrack.identify.consistent`);
5. standard errors of β from the (weighted) residual covariance.

The result is an :class:`~armtrack.identify.result.Identification`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from armtrack.errors import ConfigError, UnsupportedRobotError
from armtrack.identify.base import base_parameters
from armtrack.identify.consistent import MARGIN, Consistency, check_consistency, consistent_fit, parameter_scale
from armtrack.identify.estimate import check_excitation, joint_weights, least_squares, triangular_factor
from armtrack.identify.filtering import Prepared, coulomb_columns, friction_columns, prepare
from armtrack.identify.fit_rows import row_thresholds
from armtrack.identify.friction_search import choose_friction_law
from armtrack.identify.log import MotionLog
from armtrack.identify.regressor import FRICTION_LEADS, FRICTION_VELOCITIES, ModelTerms, Regressor
from armtrack.identify.result import Identification
from armtrack.identify.urdf import moving_links
from armtrack.models.friction import DEFAULT_VELOCITY_SCALE
from armtrack.robot import Robot

#: the estimators, the default last
METHODS = ("ols", "wls", "consistent")
#: how q̇ and q̈ are obtained
DERIVATIVES = ("filter", "given")


@dataclass(frozen=True)
class IdentifySettings:
    """How to identify.

    Attributes:
        method: ``"ols"``, ``"wls"`` or ``"consistent"`` (default; see :data:`METHODS`).
        terms: the per-joint terms of the model (friction, armature, offset) and v_s.
        cutoff: the low-pass cut-off (Hz); default chosen from the excitation band.
        band: the excitation band (Hz) when known (H f₀ of an excitation); default estimated.
        derivatives: ``"filter"`` (default: from q alone) or ``"given"`` (the logs' own v and a).
        margin: ε of the consistency constraints.
        torque_shift: s (s): the logged torque acts at t + s (h/2 for a zero-order hold of period h).
        min_velocity: a joint's equation at a sample enters the fit only when the joint moves at
            least this fast (rad/s): near rest a real joint's dry friction is stiction, not
            the smooth law, and those samples would bias f_c (Gautier's practice); 0 keeps all;
            ``"auto"`` (the default): per joint and log, from the log's noise and its filter
            (:mod:`~armtrack.identify.fit_rows`).
    """

    method: str = "consistent"
    terms: ModelTerms = field(default_factory=ModelTerms)
    cutoff: float | None = None
    band: float | None = None
    derivatives: str = "filter"
    margin: float = MARGIN
    torque_shift: float = 0.0
    min_velocity: float | str = "auto"

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.derivatives not in DERIVATIVES:
            raise ConfigError(f"derivatives must be one of {', '.join(DERIVATIVES)}, got {self.derivatives!r}")
        for name in ("cutoff", "band"):
            x = getattr(self, name)
            if x is not None and not (isinstance(x, (int, float)) and np.isfinite(x) and x > 0):
                raise ConfigError(f"{name} must be a positive frequency in Hz, got {x!r}")
        if not (isinstance(self.torque_shift, (int, float)) and np.isfinite(self.torque_shift)):
            raise ConfigError(f"torque_shift must be a finite time in s, got {self.torque_shift!r}")
        v = self.min_velocity
        if v != "auto" and (isinstance(v, bool) or not (isinstance(v, (int, float)) and 0 <= v < np.inf)):
            raise ConfigError(f"min_velocity must be a speed ≥ 0 in rad/s or 'auto', got {v!r}")
        if not (isinstance(self.margin, (int, float)) and 0 <= self.margin < 1):
            raise ConfigError(f"margin must lie in [0, 1), got {self.margin!r}")


def require_urdf(robot: Robot) -> Path:
    """The URDF or MJCF file ``robot`` was loaded from (the identification writes its result
    back into that file); :class:`UnsupportedRobotError` when there is none."""
    source = robot.urdf_path if robot.urdf_path is not None else robot.mjcf_path
    if source is None:
        raise UnsupportedRobotError(
            f"robot '{robot.name}' was not loaded from a URDF or an MJCF file; armtrack identify writes the "
            "identified model back into the robot's file: give --urdf, --mjcf or --robot"
        )
    return Path(source)


def model_of(robot: Robot, terms: ModelTerms) -> tuple[Regressor, np.ndarray]:
    """The regressor of ``robot`` (bodies named by their URDF links or MJCF bodies) and the welded
    links' parameters F ``(nb, 10)`` (the body's nominal parameters minus its own link's).

    Raises:
        UnsupportedRobotError: the robot was loaded from neither file (the result is written into one).
    """
    source = require_urdf(robot)
    if robot.urdf_path is not None:
        links = moving_links(robot.urdf_path, robot.joint_names)
    else:
        from armtrack.identify.mjcf import moving_bodies

        links = moving_bodies(source, robot.joint_names)
    regressor = Regressor(robot, terms, body_links=tuple(link.link or link.joint for link in links))
    nominal = regressor.nominal[: regressor.n_inertial].reshape(regressor.nb, 10)
    fixed = nominal - np.stack([link.own for link in links])
    return regressor, fixed


def identify(
    logs: Sequence[MotionLog],
    robot: Robot,
    settings: IdentifySettings = IdentifySettings(),
    *,
    band: float | None = None,
) -> Identification:
    """Identify ``robot``'s parameters from ``logs`` (see the module).

    ``band`` (Hz) is the excitation band when the caller knows it (overrides ``settings.band``).

    Raises:
        ConfigError: a log whose joints are not the robot's, or that the filter cannot use.
        ConditionError: the motion does not excite every base parameter.
        MissingDependencyError: cvxpy/Clarabel missing for the consistent fit.
    """
    clock = time.perf_counter()
    _check_logs(logs, robot)
    terms = settings.terms
    auto = isinstance(terms.friction_velocity, str)
    candidates = FRICTION_VELOCITIES if auto and terms.friction else (DEFAULT_VELOCITY_SCALE,) if auto else None
    v_s = terms.velocity_scales(robot.nv) if candidates is None else (float(candidates[0]),) * robot.nv
    regressor, fixed = model_of(robot, replace(terms, friction_velocity=tuple(v_s)))
    continuous = np.array([j.kind == "continuous" for j in robot.joints])
    prepared = [prepare(log, cutoff=settings.cutoff, band=band or settings.band, continuous=continuous,
                        derivatives=settings.derivatives, friction_velocity=candidates or np.unique(v_s),
                        torque_shift=settings.torque_shift) for log in logs]  # fmt: skip
    t_prep = time.perf_counter()
    base = base_parameters(regressor)
    rows = _Rows(regressor, robot, prepared, settings.min_velocity)
    search = None
    if candidates is not None and len(candidates) > 1:
        law, search = _choose_friction_law(rows, base, candidates)
        regressor = Regressor(robot, replace(terms, **law), body_links=regressor.body_links)
        rows.set_coulomb(regressor)
    Yb = rows.Y[:, base.independent]
    kappa = check_excitation(Yb[rows.keep], base, ", ".join(log.source for log in logs))
    t_reg = time.perf_counter()
    fit = rows.fit(Yb, None)
    if settings.method != "ols":
        fit = rows.fit(Yb, joint_weights(fit, robot.nv, base.rank))
    pi, consistency = _standard(regressor, base, fit, Yb, rows, fixed, settings)
    beta = base.values(pi)
    timings = {"prepare_s": t_prep - clock, "regressor_s": t_reg - t_prep, "fit_s": time.perf_counter() - t_reg}
    nv = robot.nv
    return Identification(
        robot=robot, regressor=regressor, base=base, settings=settings, pi=pi, beta=beta, cov=fit.cov,
        weights=fit.weights, residual=(rows.tau - Yb @ beta).reshape(-1, nv), torque=rows.tau.reshape(-1, nv),
        condition=kappa, filters=[p.info for p in prepared], fixed=fixed, consistency=consistency,
        sources=[log.source for log in logs], t=rows.t, nominal_torque=(rows.Y @ regressor.nominal).reshape(-1, nv),
        timings=timings, friction_velocity_search=search, rows_used=int(rows.keep.sum()),
        row_thresholds=[thr.tolist() for thr in rows.thresholds],
    )  # fmt: skip


class _Rows:
    """Y ``(N nv, p)``, τ ``(N nv,)`` and the times ``(N,)`` of all logs, one after the other (row
    k nv + j: joint j at sample k), and which rows the fit uses: those whose joint moves at
    least ``min_velocity`` (rad/s; ``"auto"``: each log's own per-joint thresholds)."""

    def __init__(self, regressor: Regressor, robot: Robot, prepared: Sequence[Prepared], min_velocity):
        blocks, taus, times, end = [], [], [], 0.0
        law = (regressor.v_s, regressor.lead, regressor.ramp)
        for p in prepared:
            q = np.stack([robot.to_configuration(th) for th in p.q]) if robot.has_continuous_joints else p.q
            blocks.append(regressor.matrix(q, p.v, p.a, coulomb_columns(p, *law)))
            taus.append(p.tau.reshape(-1))
            times.append(p.t - p.t[0] + end)
            end = times[-1][-1] + (p.t[1] - p.t[0] if len(p.t) > 1 else 0.0)
        self.regressor, self.prepared, self.nv = regressor, prepared, regressor.nv
        self.Y, self.tau, self.t = np.vstack(blocks), np.concatenate(taus), np.concatenate(times)
        self.thresholds = [row_thresholds(p.info, min_velocity, self.nv) for p in prepared]
        speed = np.concatenate([np.abs(p.v) >= thr for p, thr in zip(prepared, self.thresholds, strict=True)])
        self.keep = speed.reshape(-1)
        self.joints = np.tile(np.arange(self.nv), len(self.t))[self.keep]

    def coulomb(self, v_s: float) -> np.ndarray:
        """Every joint's friction column for the velocity scale v_s ``(N, nv)``, all logs."""
        return np.concatenate([p.coulomb[v_s] for p in self.prepared])

    def law_columns(self, v_s, lead, ramp) -> np.ndarray:
        """Every joint's friction column for the law v_s, T, σ ``(nv,)`` each ``(N, nv)``, all logs
        (filtered by FFT: the search's trials)."""
        return np.concatenate([friction_columns(p, v_s, lead, ramp, fast=True) for p in self.prepared])

    def set_coulomb(self, regressor: Regressor) -> None:
        """Y's friction columns (in place) for ``regressor``'s law (v_s, T, σ per joint)."""
        C = np.concatenate([coulomb_columns(p, regressor.v_s, regressor.lead, regressor.ramp) for p in self.prepared])
        for j in range(self.nv):
            k = self.regressor.term_index("friction", j)
            if k is not None:
                self.Y[j :: self.nv, k] = C[:, j]

    def fit(self, Yb: np.ndarray, weights: np.ndarray | None):
        """(Weighted) least squares on the rows used."""
        return least_squares(Yb[self.keep], self.tau[self.keep], self.joints, self.nv, weights)


def _check_logs(logs: Sequence[MotionLog], robot: Robot) -> None:
    """Refuse no log, or a log whose joints are not the robot's."""
    if not logs:
        raise ConfigError("identify needs at least one log")
    for log in logs:
        if tuple(log.joint_names) != robot.joint_names:
            raise ConfigError(
                f"{log.source}: the log's joints {list(log.joint_names)} are not robot '{robot.name}''s "
                f"{list(robot.joint_names)}"
            )


def _choose_friction_law(rows: _Rows, base, candidates) -> tuple[dict, dict]:
    """The friction law per joint as ModelTerms fields (v_s, T, σ), and the search's record
    (:mod:`~armtrack.identify.friction_search`)."""
    position = {int(k): i for i, k in enumerate(base.independent)}
    columns = [position.get(i) if (i := rows.regressor.term_index("friction", j)) is not None else None
               for j in range(rows.nv)]  # fmt: skip
    coulomb = {v_s: rows.coulomb(v_s) for v_s in candidates}
    Yb = rows.Y[:, base.independent]
    v_s, lead, ramp, search = choose_friction_law(
        Yb, rows.tau, rows.keep, columns, coulomb, candidates, FRICTION_LEADS, rows.law_columns
    )
    law = {"friction_velocity": tuple(v_s.tolist()), "friction_lead": tuple(lead.tolist()),
           "friction_shape": tuple("ramp" if r else "tanh" for r in ramp)}  # fmt: skip
    return law, search


def _standard(regressor, base, fit, Yb, rows: _Rows, fixed, settings) -> tuple[np.ndarray, Consistency]:
    """π of the chosen method: the least-squares β completed with the URDF's values in the
    unidentifiable directions, or the consistent fit."""
    scale = parameter_scale(regressor, fixed, rows.Y, rows.tau)
    row_w = fit.weights[rows.joints]
    R, z = triangular_factor(Yb[rows.keep] * row_w[:, None], rows.tau[rows.keep] * row_w)
    if settings.method == "consistent":
        return consistent_fit(regressor, base, R, z, fixed, scale, settings.margin)
    pi0 = regressor.nominal
    delta = np.linalg.lstsq(R @ base.K * scale, z - R @ base.K @ pi0, rcond=None)[0]
    pi = pi0 + scale * delta
    return pi, check_consistency(regressor, pi, fixed, settings.margin)


__all__ = ["DERIVATIVES", "METHODS", "IdentifySettings", "identify", "model_of", "require_urdf"]
