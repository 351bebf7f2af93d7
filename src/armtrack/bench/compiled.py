"""Measurements of ``armtrack bench`` that concern the compiled sample period and continuous mode.

* ``floor`` — the floor of a sampled step: 4 ABA (the RK4 hold) + 2 RNEA (eq. 14 in the RNEA
  form), timed in C++ through the extension (:func:`armtrack.simulation.native.floor_seconds`);
  every other figure is also given as a fraction of it;
* ``continuous`` — :func:`armtrack.simulate` in continuous mode (DOP853, tolerance 1e-8, 1 ms
  output) against :func:`bare_continuous`, a plain ``solve_ivp`` RK45 loop at the same
  tolerance and output; key ``ratio_vs_bare``;
* ``mujoco`` — the single sampled run against MuJoCo stepping the same arm (its RK4, the torque
  held over the period) with the same controller and observer written in Python
  (:func:`mujoco_loop`); only when ``mujoco`` is installed;
* ``parts`` — a sampled run of every other scheme whose parts have compiled forms (the
  controllers and observers of a comparison and the compensating controllers: friction
  feed-forward, integral and adaptive backstepping, :data:`PART_SCHEMES`), compiled against the
  same run on the Python sample period, interleaved; key ``ratio_vs_python``;
* ``compensation`` — the sample period with the disturbance observer (eq. 14 minus the
  momentum residual, :class:`~armtrack.parts.controllers.disturbance_observer.DisturbanceObserverController`)
  against the paper scheme's (eq. 14 with eq. 15), both sampled runs on the compiled period,
  interleaved in one run; key ``ratio_vs_paper``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from armtrack.bench.setups import FRICTION
from armtrack.bench.timing import interleaved, stats
from armtrack.parts.controllers import ComputedTorqueController, PDGravityController, SlotineLiController, TorqueLimited
from armtrack.parts.controllers.adaptive import AdaptiveBacksteppingController
from armtrack.parts.controllers.disturbance_observer import DisturbanceObserverController
from armtrack.parts.controllers.feedforward import BacksteppingFrictionFeedforward
from armtrack.parts.controllers.integral import IntegralBacksteppingController
from armtrack.parts.observers import (
    BackwardDifferenceObserver,
    DirtyDerivativeObserver,
    HighGainObserver,
    KalmanVelocityObserver,
    LinearVelocityObserver,
    ModelBasedObserver,
    TrueVelocity,
)
from armtrack.simulation import native, simulate
from armtrack.trajectories import Trajectory

#: tolerance and output spacing of the continuous rows
CONTINUOUS_TOL = 1e-8
CONTINUOUS_DT = 1e-3


def _law(model, data, L1, K1, Ld, q, q_hat, th, vd, ad):
    """q̂̇ (eq. 15) and τ (eq. 14, matrix form) as a hand-written loop computes them (nq == nv)."""
    v_hat = vd + Ld * (q - q_hat)
    z1 = q - th
    v_r = vd - L1 * z1
    M = pin.crba(model, data, q)
    C = pin.computeCoriolisMatrix(model, data, q, v_hat)
    G = pin.computeGeneralizedGravity(model, data, q)
    return v_hat, M @ ad + C @ v_r - z1 - K1 * (v_hat - v_r) + G


def bare_continuous(model, trajectory: Trajectory, L1, K1, Ld, q0, t_final: float = 10.0) -> dict[str, np.ndarray]:
    """The continuous closed loop (eqs. 1, 14, 15) as a plain ``solve_ivp`` RK45 loop (nq == nv):
    state (q, q̇, q̂), tolerance :data:`CONTINUOUS_TOL`, output every :data:`CONTINUOUS_DT` s
    through ``t_eval``. Returns ``t, q, v, q_hat``."""
    data = model.createData()
    nv = model.nv

    def rhs(t, y):
        q, v, q_hat = y[:nv], y[nv : 2 * nv], y[2 * nv :]
        th, vd, ad = trajectory.evaluate(t)
        v_hat, tau = _law(model, data, L1, K1, Ld, q, q_hat, th, vd, ad)
        return np.concatenate([v, pin.aba(model, data, q, v, tau), v_hat])

    n = round(t_final / CONTINUOUS_DT)
    t_eval = np.arange(n + 1) * CONTINUOUS_DT
    y0 = np.concatenate([q0, np.zeros(nv), q0])
    sol = solve_ivp(rhs, (0.0, t_final), y0, t_eval=t_eval, rtol=CONTINUOUS_TOL, atol=CONTINUOUS_TOL)
    return {"t": sol.t, "q": sol.y[:nv].T, "v": sol.y[nv : 2 * nv].T, "q_hat": sol.y[2 * nv :].T}


def continuous_run(setup, *, t_final: float, repeats: int) -> dict[str, Any]:
    """Wall time of ``simulate(..., mode="continuous")`` against :func:`bare_continuous`, interleaved."""
    robot, traj = setup.robot, setup.trajectory
    L1, K1, Ld = setup.diagonal_gains()
    q0 = robot.to_configuration(setup.q0)

    def armtrack_run(t: float = t_final):
        return simulate(
            robot, traj, setup.controller(), setup.observer(), mode="continuous", t_final=t, q0=setup.q0,
            rtol=CONTINUOUS_TOL, atol=CONTINUOUS_TOL, output_dt=CONTINUOUS_DT,
        )  # fmt: skip

    def bare_run(t: float = t_final):
        return bare_continuous(robot.model, traj, L1, K1, Ld, q0, t)

    armtrack_run(0.1), bare_run(0.1)
    t_a, t_b, ratios, res, ref = interleaved(armtrack_run, bare_run, repeats)
    return {
        "robot": setup.name,
        "tolerance": CONTINUOUS_TOL,
        "output_dt": CONTINUOUS_DT,
        "t_final": t_final,
        "solver": "DOP853 (armtrack) / RK45 (bare)",
        "rhs": res.info["rhs"]["implementation"],
        **stats(t_a, "armtrack_s"),
        **stats(t_b, "bare_s"),
        **stats(ratios, "ratio_vs_bare"),
        "max_difference": float(np.max(np.abs(res.q - ref["q"]))),
    }


# ---------------------------------------------------------------------- MuJoCo
def _mujoco_model(robot, rate: float):
    """The robot's URDF compiled by MuJoCo: no visuals/collisions, RK4 at 1/rate, no contacts."""
    import mujoco

    root = ET.parse(robot.urdf_path).getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for e in list(root):
        if e.tag in ("transmission", "gazebo"):
            root.remove(e)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", discardvisual="true", fusestatic="false", balanceinertia="false")
    spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    for e in list(spec.equalities):  # mimic joints (the Panda's fingers) are locked here instead
        spec.delete(e)
    for name in robot.locked:  # a locked joint is welded: its bodies stay rigidly attached
        spec.delete(spec.joint(name))
    model = spec.compile()
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model.opt.timestep = 1.0 / rate
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_armature[:] = 0.0
    return model


def mujoco_loop(robot, trajectory: Trajectory, L1, K1, Ld, q0, t_final: float = 10.0, rate: float = 1000.0, mj=None):
    """The sampled loop with MuJoCo as the plant (``mj_step``, RK4, τ held via ``qfrc_applied``)
    and eqs. (14), (15) in Python on Pinocchio, as a MuJoCo user would write it (nq == nv).
    Returns the recorded ``q`` ``(T, nv)``."""
    import mujoco

    mj = _mujoco_model(robot, rate) if mj is None else mj
    d = mujoco.MjData(mj)
    model, data = robot.model, robot.model.createData()
    h = 1.0 / rate
    n = round(t_final * rate)
    q_d, v_d, a_d = trajectory.evaluate_many(np.arange(n + 1) * h)
    d.qpos[:] = q0
    q_hat = q0.copy()
    out = np.empty((n + 1, model.nv))
    for k in range(n + 1):
        q = d.qpos.copy()
        v_hat, tau = _law(model, data, L1, K1, Ld, q, q_hat, q_d[k], v_d[k], a_d[k])
        out[k] = q
        if k == n:
            break
        q_hat = q_hat + h * v_hat
        d.qfrc_applied[:] = tau
        mujoco.mj_step(mj, d)
    return out


def mujoco_run(setup, *, t_final: float, repeats: int) -> dict[str, Any] | None:
    """The compiled (or Python) sampled ``simulate`` against :func:`mujoco_loop`, interleaved."""
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return None
    robot, traj = setup.robot, setup.trajectory
    L1, K1, Ld = setup.diagonal_gains()
    q0 = robot.to_configuration(setup.q0)
    mj = _mujoco_model(robot, 1000.0)

    def armtrack_run(t: float = t_final):
        return simulate(
            robot, traj, setup.controller(), setup.observer(), mode="sampled", t_final=t, q0=setup.q0,
            check_stability=False,
        )  # fmt: skip

    def mj_run(t: float = t_final):
        return mujoco_loop(robot, traj, L1, K1, Ld, q0, t, mj=mj)

    armtrack_run(0.1), mj_run(0.1)
    t_a, t_m, ratios, res, ref = interleaved(armtrack_run, mj_run, repeats)
    return {
        "robot": setup.name,
        "t_final": t_final,
        "implementation": res.info["sample_period"]["implementation"],
        **stats(t_a, "armtrack_s"),
        **stats(t_m, "mujoco_s"),
        **stats(ratios, "ratio_vs_mujoco"),
        "max_difference": float(np.max(np.abs(res.q - ref))),
    }


def floor(setups, *, steps: int = 20000) -> list[dict[str, Any]]:
    """µs per step of 4 ABA + 2 RNEA, in C++ (empty without the extension)."""
    rows = []
    for s in setups:
        sec = native.floor_seconds(s.robot, steps)
        if sec is not None:
            rows.append({"robot": s.name, "floor_us": sec * 1e6})
    return rows


#: the other schemes with compiled parts (a comparison's, at ω = 30 rad/s): name → (controller, observer)
PART_SCHEMES = {
    "slotine_li": lambda s: (SlotineLiController(s.robot, s.Lambda1, s.K1), LinearVelocityObserver(s.robot, 30.0)),
    "computed_torque": lambda s: (
        ComputedTorqueController(s.robot, 60.0, 32.0),
        DirtyDerivativeObserver(s.robot, 30.0),
    ),
    "pd_gravity": lambda s: (
        PDGravityController(s.robot, np.asarray(s.K1) * s.Lambda1, s.K1),
        DirtyDerivativeObserver(s.robot, 30.0),
    ),
    "kalman": lambda s: (s.controller(), KalmanVelocityObserver.with_bandwidth(s.robot, 1000.0, 300.0, 1e-8)),
    "backward_difference": lambda s: (s.controller(), BackwardDifferenceObserver(s.robot, 1000.0)),
    "high_gain": lambda s: (TorqueLimited(s.controller(), s.robot.effort_limits), HighGainObserver(s.robot, 1 / 30)),
    "true_velocity": lambda s: (s.controller(), TrueVelocity(s.robot)),
    "model_based": lambda s: (s.controller(), ModelBasedObserver(s.robot, 60.0, 900.0)),
    # the compensating controllers with eq. (15) (the friction that of the bench's friction rows)
    "friction_feedforward": lambda s: (
        BacksteppingFrictionFeedforward(s.robot, s.Lambda1, s.K1, **FRICTION),
        s.observer(),
    ),
    "integral_backstepping": lambda s: (
        IntegralBacksteppingController(s.robot, s.Lambda1, s.K1, Lambda_I=1.0, limits=s.robot.effort_limits),
        s.observer(),
    ),
    "adaptive_backstepping": lambda s: (AdaptiveBacksteppingController(s.robot, s.Lambda1, s.K1), s.observer()),
}


def parts_run(setup, *, t_final: float, repeats: int) -> list[dict[str, Any]]:
    """Per scheme of :data:`PART_SCHEMES`: the sampled ``simulate`` run (1 kHz) on the compiled
    sample period against the same run on the Python one, interleaved."""
    rows = []
    for name, build in PART_SCHEMES.items():

        def run(t: float = t_final, build=build):
            ctrl, obs = build(setup)
            return simulate(
                setup.robot, setup.trajectory, ctrl, obs, mode="sampled", t_final=t, q0=setup.q0,
                check_stability=False,
            )  # fmt: skip

        def python_run(t: float = t_final, run=run):
            with native.disabled():
                return run(t)

        run(0.1), python_run(0.1)
        t_c, t_p, ratios, res, ref = interleaved(run, python_run, repeats)
        rows.append({
            "robot": setup.name,
            "scheme": name,
            "t_final": t_final,
            "implementation": res.info["sample_period"]["implementation"],
            **stats(t_c, "compiled_s"),
            **stats(t_p, "python_s"),
            **stats(ratios, "ratio_vs_python"),
            "max_difference": float(np.max(np.abs(res.q - ref.q))),
        })  # fmt: skip
    return rows


def compensation_run(setup, *, t_final: float, repeats: int) -> dict[str, Any]:
    """The disturbance observer's sampled run (1 kHz, ω_d = 10/s, a third of the observer's
    L_d = 30: above L_d the loop oscillates, docs/derivations.md §5.1; the paper scheme's gains
    and observer) against the paper scheme's, interleaved, both on the sample period the
    installation offers (``implementation`` names it)."""
    obs = setup.observer()

    def run(ctrl, t: float = t_final):
        return simulate(
            setup.robot, setup.trajectory, ctrl, obs, mode="sampled", t_final=t, q0=setup.q0, check_stability=False
        )

    dob = DisturbanceObserverController(setup.robot, setup.Lambda1, setup.K1, bandwidth=10.0)
    paper = setup.controller()
    run(dob, 0.1), run(paper, 0.1)
    t_d, t_p, ratios, res, ref = interleaved(lambda: run(dob), lambda: run(paper), repeats)
    return {
        "robot": setup.name,
        "t_final": t_final,
        "implementation": res.info["sample_period"]["implementation"],
        "paper_implementation": ref.info["sample_period"]["implementation"],
        **stats(t_d, "disturbance_observer_s"),
        **stats(t_p, "paper_s"),
        **stats(ratios, "ratio_vs_paper"),
    }
