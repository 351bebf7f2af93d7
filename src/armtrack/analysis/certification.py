"""The paper's Section 4 conditions checked for one robot tracking one reference
(:func:`certify`), the reference and initial state first held to the region the robot
constants bound, and the certificate of the paper's own example (:func:`paper_certificate_summary`).
"""

from __future__ import annotations

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, PAPER_LD, Gain, GainLike, GainSet, ValidatedGainSet, _num
from armtrack.robot import Robot
from armtrack.simulation.simulate import InitialState, initial_state
from armtrack.trajectories import Trajectory, paper_case
from armtrack.trajectories.spec import LIMIT_CHECK_DT

from .certificate import Certificate
from .conditions import _V, FORMS, check_conditions, error_coordinates, required_k_m, required_l_m
from .constants import DEFAULT_SAMPLES, RobotConstants, robot_constants


def _check_in_region(
    robot: Robot, constants: RobotConstants, trajectory: Trajectory, t_final: float, q0: np.ndarray | None
) -> None:
    """Raise unless q_d(t), t ∈ [0, t_final] (on a 1 ms grid), and q0 lie in the box the constants
    were searched over: outside it m_m, m_M, c_M are not bounds, and the certificate says nothing.

    Joints without effect on M and C are not checked, nor revolute/continuous joints whose box
    spans the full circle (M and C are 2π-periodic in them); other angles are compared modulo 2π.
    """
    box = constants.region
    free = set(constants.dropped.get("M", ())) & set(constants.dropped.get("C", ()))
    idx, periodic = [], []
    for j in robot.joints:
        i = j.idx_v
        rotary = j.kind in ("revolute", "continuous")
        if j.name in free or (rotary and box.upper[i] - box.lower[i] >= 2.0 * np.pi - 1e-9):
            continue
        idx.append(i)
        periodic.append(rotary)
    if not idx:
        return
    idx_a, per = np.array(idx), np.array(periodic)
    lo, hi = box.lower[idx_a], box.upper[idx_a]
    tol = 1e-9

    def outside(theta: np.ndarray) -> np.ndarray:
        th = theta[..., idx_a]
        th = np.where(per, lo + np.mod(th - lo + tol, 2.0 * np.pi) - tol, th)
        return (th < lo - tol) | (th > hi + tol)

    def where(col: int) -> tuple[str, str]:
        i = idx_a[col]
        return f"joint '{robot.joint_names[i]}'", f"[{_num(box.lower[i])}, {_num(box.upper[i])}]"

    ts = np.linspace(0.0, t_final, max(2, int(np.ceil(t_final / LIMIT_CHECK_DT)) + 1))
    th_d = trajectory.evaluate_many(ts)[0]
    bad = outside(th_d)
    if bad.any():
        k, col = np.argwhere(bad)[0]
        joint, interval = where(col)
        raise ConfigError(
            f"the reference leaves the region the robot constants were searched over ({box.source}): {joint} "
            f"has q_d = {th_d[k, idx_a[col]]:.6g} at t = {ts[k]:.4g} s, outside {interval}. m_m, m_M and c_M "
            "bound M and C only inside that region, so no certificate follows; change the reference (offset, "
            "amplitude, goal) or t_final, or give a region that contains it"
        )
    if q0 is not None:
        theta0 = robot.to_coordinates(q0)
        bad0 = outside(theta0)
        if bad0.any():
            col = int(np.flatnonzero(bad0)[0])
            joint, interval = where(col)
            raise ConfigError(
                f"the initial state leaves the region the robot constants were searched over ({box.source}): "
                f"{joint} starts at q0 = {theta0[idx_a[col]]:.6g}, outside {interval} (q0 defaults to 0 in every "
                "joint coordinate); start inside it (e.g. q0 = q_d(0) or robot.reference_configuration()) or give "
                "a region that contains it"
            )


def certify(
    robot: Robot,
    trajectory: Trajectory,
    Lambda1: GainLike | Gain = PAPER_LAMBDA1,
    K1: GainLike | Gain = PAPER_K1,
    L_d: GainLike | Gain = PAPER_LD,
    q0: object = None,
    v0: object = None,
    q_hat0: object = None,
    t_final: float = 10.0,
    region: tuple[object, object] | None = None,
    seed: int = 0,
    *,
    constants: RobotConstants | None = None,
    samples: int = DEFAULT_SAMPLES,
    trajectory_label: str | None = None,
    form: str = "paper",
    V0: float | None = None,
) -> Certificate:
    """Check the paper's sufficient conditions for ``robot`` tracking ``trajectory``.

    Args:
        robot, trajectory: the arm and its reference (joint coordinates, ``robot.nv`` of them).
        Lambda1, K1, L_d: gains; default the paper's 2, 30, 30 (times I).
        q0, v0, q_hat0: initial state (joint coordinates ``(nv,)`` or configurations ``(nq,)``);
            default the documented one (q0 = 0, q̇0 = 0, q̂0 = q0), as in :func:`armtrack.simulate`.
        t_final: v_M is the bound of ‖q̇_d‖ over [0, t_final] (s).
        region, seed, samples: passed to :func:`robot_constants` (unless ``constants`` is given).
        constants: precomputed robot constants (skips the search).
        trajectory_label: how the report names the reference (default: its class name).
        form: ``"paper"`` (default) or ``"lemma"``, see the module docstring.
        V0: check for this value of V (eq. 16) instead of the initial state's (e.g. a design
            bound: the certificate then covers every initial state with V ≤ V0).

    Raises:
        ConfigError: bad numbers, an initial state together with ``V0``, ``constants`` together
            with ``region``, or a reference q_d(t) on [0, t_final] or initial q0 outside the region
            the constants were searched over (there they bound nothing).
    """
    trajectory.check_size(robot.nv, f"robot '{robot.name}'")
    t_final = _validation.real(t_final, "t_final", minimum=0.0, expected="a positive number of seconds")
    gains = GainSet.of(robot.nv, Lambda1, K1, L_d)
    given = _checked_start(robot, form, (q0, v0, q_hat0), V0)  # the initial state, or V0
    constants = _resolved_constants(robot, constants, region, samples, seed)
    q0_checked = given.q if isinstance(given, InitialState) else None
    _check_in_region(robot, constants, trajectory, t_final, q0_checked)
    v_M = trajectory.velocity_bound(0.0, t_final)
    if isinstance(given, InitialState):
        V0_value, start, errors = _initial_V(robot, trajectory, gains, given)
    else:
        V0_value, start, errors = given, None, None
    label = trajectory_label or type(trajectory).__name__
    return _certificate(robot, constants, gains, (label, t_final, v_M), V0_value, (start, errors), form)


def _checked_start(
    robot: Robot, form: str, state: tuple[object, object, object], V0: float | None
) -> InitialState | float:
    """The initial state (when no V0 is given) or V0 checked, never both, and the form."""
    if form not in FORMS:
        raise ConfigError(f"form must be one of {FORMS}, got {form!r}")
    if V0 is None:
        return initial_state(robot, *state)
    V0 = _validation.real(V0, "V0", minimum=0.0, strict=False)
    if any(x is not None for x in state):
        raise ConfigError("give either an initial state (q0, v0, q_hat0) or V0, not both")
    return V0


def _certificate(
    robot: Robot,
    constants: RobotConstants,
    gains: ValidatedGainSet,
    reference: tuple[str, float, float],
    V0: float,
    start: tuple[dict | None, dict | None],
    form: str,
) -> Certificate:
    """The conditions (as stated and in the Lemma's reading) for V0, with the K1 and L_d they
    require; ``reference`` is (label, t_final s, v_M rad/s), ``start`` (initial state, errors)."""
    label, t_final, v_M = reference
    cond = check_conditions(constants, gains.Lambda1, gains.K1, gains.L_d, v_M, V0, form=form)
    lemma = check_conditions(constants, gains.Lambda1, gains.K1, gains.L_d, v_M, V0, form="lemma")
    k_req = required_k_m(constants, cond.lambda_M, v_M, V0, form=form)
    l_req = required_l_m(constants, max(cond.k_m, k_req), max(cond.k_M, k_req), cond.lambda_M, v_M, V0, form=form)
    return Certificate(
        robot=robot.name,
        joint_names=robot.joint_names,
        constants=constants,
        gains=gains,
        trajectory=label,
        t_final=t_final,
        initial_state=start[0],
        errors=start[1],
        conditions=cond,
        k_m_required=float(k_req),
        l_m_required=float(l_req),
        lemma=lemma,
    )


def _resolved_constants(
    robot: Robot, constants: RobotConstants | None, region: tuple[object, object] | None, samples: int, seed: int
) -> RobotConstants:
    """The given constants (checked against the robot) or those searched over ``region``."""
    if constants is None:
        return robot_constants(robot, region, samples=samples, seed=seed)
    if region is not None:
        raise ConfigError("give either constants or a region to search them over, not both (constants.region is used)")
    if constants.nv != robot.nv:
        raise ConfigError(f"constants are for {constants.nv} joints, robot '{robot.name}' has {robot.nv}")
    return constants


def _initial_V(
    robot: Robot, trajectory: Trajectory, gains: ValidatedGainSet, x0: InitialState
) -> tuple[float, dict, dict]:
    """V0 of eq. (16) at the initial state, the state in joint coordinates and the errors z1, z2, q̃̇
    (eqs. 7, 10, 15), each ``(nv,)``."""
    z1, z2, qt = error_coordinates(robot, trajectory, gains.Lambda1, gains.L_d, x0.q, x0.v, x0.q_hat)
    start = {
        "q0": robot.to_coordinates(x0.q).tolist(),
        "v0": x0.v.tolist(),
        "q_hat0": robot.to_coordinates(x0.q_hat).tolist(),
    }
    errors = {"z1": z1.tolist(), "z2": z2.tolist(), "qt_dot": qt.tolist()}
    return _V(robot.mass_matrix(x0.q), z1, z2, qt), start, errors


def paper_certificate_summary(*, samples: int = DEFAULT_SAMPLES, seed: int = 0) -> dict:
    """The certificate of the paper's own example: the two-link arm, Λ1 = 2 I, K1 = 30 I,
    L_d = 30 I, Cases 1 and 2, the documented initial state q0 = q̇0 = q̂0 = 0, 10 s.

    Returns ``{"case1": {...}, "case2": {...}, "verdict": "..."}``; each case holds the main
    numbers of :meth:`Certificate.to_dict` and its own ``verdict``.
    """
    robot = Robot.paper_arm()
    constants = robot_constants(robot, samples=samples, seed=seed)
    keys = (
        "certified",
        "m_m",
        "m_M",
        "c_M",
        "v_M",
        "V0",
        "beta",
        "margins",
        "conditions_hold",
        "max_certified_V0",
        "eta",
        "S",
        "k_m_required",
        "l_m_required",
        "verdict",
    )
    out: dict = {"gains": {"Lambda1": PAPER_LAMBDA1, "K1": PAPER_K1, "L_d": PAPER_LD}}
    verdicts = []
    for case in (1, 2):
        cert = certify(robot, paper_case(case, robot.nv), constants=constants, trajectory_label=f"paper Case {case}")
        d = cert.to_dict()
        out[f"case{case}"] = {k: d[k] for k in keys}
        verdicts.append(f"Case {case}: {cert.verdict()}")
    out["verdict"] = ". ".join(verdicts) + "."
    return out


# ---------------------------------------------------------------------------- formatting
