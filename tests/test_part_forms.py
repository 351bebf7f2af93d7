"""Every registered part's forms held to one another: per run, batch and compiled.

A part (controller, observer, plant, sensor, actuator) has one rule and up to three forms of
it: the per-run form a single sampled run calls (``start``), the batch form that advances N
runs together (``start_batch``; by default the per-run form one run at a time) and the
compiled form (``native_form``, the C++ sample period). This test iterates the registry, so a
part added to it (identification, compensation, …) is covered without a new test: for each
registered part, with its default parameters and with one other set, a short sampled run on
the paper arm (1 kHz, 0.2 s) and on the Panda (10 kHz, 0.05 s; the registry's default gains
are per unit inertia and need that rate on the Panda's light wrist), the other parts being
the defaults, is computed

* by ``simulate`` on the Python sample period, from two initial states (the reference);
* by ``simulate_batch`` on the Python batch forms, both initial states in one batch;
* by ``simulate`` and ``simulate_batch`` on the compiled sample period, when every part of the
  loop has a compiled form (the result's ``info`` names why not otherwise).

A controller with a state of its own (an integral, adapted parameters, a disturbance estimate)
is advanced by each form after the observer; its own series (``result.extra``) and report
(``info["controller"]``) must agree too, between the Python and the compiled single run.

Every form must give the reference's joint positions q and position estimates q̂ to 1e-12 rad
(the forms differ only in the order of floating-point operations: the batch form of eq. 14 is
its RNEA form, the compiled plant calls ABA in another frame), and the same velocities,
estimates and torques to 1e-9 relative to each series' size (a backward difference divides a
round-off of q by h, so velocities carry 1/h times the positions' round-off).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator

import numpy as np
import pytest

from armtrack.experiment import experiment_from_dict
from armtrack.parts import registry
from armtrack.simulation import native, simulate, simulate_batch

#: the two arms, as experiment tables (every case adds the part under test to them)
ARMS: dict[str, dict] = {
    "paper": {
        "robot": {"example": "paper_arm"},
        "trajectory": {"family": "paper2"},
        "initial_state": {"q0": [0.1, -0.1]},
        "simulation": {"mode": "sampled", "rate": 1000.0, "t_final": 0.2},
    },
    "panda": {
        "robot": {"example": "panda", "lock": ["panda_finger_joint1", "panda_finger_joint2"]},
        "trajectory": {"family": "sinusoid", "amplitude": 0.2, "frequency": 0.25},
        "initial_state": {"q0": "offset:0.05"},
        "simulation": {"mode": "sampled", "rate": 10000.0, "t_final": 0.05},
    },
}


class PerJoint(float):
    """A parameter value written once and given as one entry per joint of the arm."""


#: parameters a part needs that have no default (given in both of its cases)
REQUIRED: dict[tuple[str, str], dict] = {
    ("observer", "kalman"): {"accel_density": 1e3, "measurement_variance": 1e-8},
}

#: the second parameter set of each part known today; a part added later without an entry
#: here gets every positive number among its defaults times 1.5 (:func:`other_parameters`)
OTHER: dict[tuple[str, str], dict] = {
    ("controller", "backstepping"): {"Lambda1": 3.0, "K1": 20.0, "form": "rnea"},
    ("controller", "computed_torque"): {"K_p": 64.0, "K_d": 16.0},
    ("controller", "pd_gravity"): {"K_p": 64.0, "K_d": 16.0},
    ("controller", "slotine_li"): {"Lambda": 3.0, "K_D": 20.0},
    ("controller", "friction_feedforward"): {"Lambda1": 3.0, "K1": 20.0, "damping": 0.05, "friction": 0.3},
    ("controller", "disturbance_observer"): dict(
        Lambda1=3.0, K1=20.0, bandwidth=80.0, deadband=0.02, threshold=0.5, detect_after=0.01, fade_in=0.05
    ),
    ("controller", "integral_backstepping"): {"Lambda1": 3.0, "K1": 20.0, "Lambda_I": 2.0, "limits": 80.0},
    ("controller", "adaptive_backstepping"): {"Lambda1": 3.0, "K1": 20.0, "gamma": 2.0, "friction": False},
    ("observer", "linear"): {"L_d": 45.0, "discretization": "exact"},
    ("observer", "dirty_derivative"): {"bandwidth": 80.0},
    ("observer", "model_based"): {"L_p": 40.0, "L_v": 400.0},
    ("observer", "kalman"): {"accel_density": 1e4, "measurement_variance": 1e-7},
    ("observer", "high_gain"): {"epsilon": 0.05, "alpha": [3.0, 2.0]},
    ("plant", "pinocchio"): {
        "damping": 0.05,
        "friction": 0.3,
        "friction_velocity": 0.05,
        "armature": 0.02,
        "disturbance": PerJoint(0.1),
    },
    ("plant", "mujoco"): {"damping": 0.05, "armature": 0.02},
    ("sensor", "encoder"): {"bits": 14, "noise": 1e-4, "delay": 1, "seed": 3},
    ("actuator", "actuator"): {"limits": 60.0, "rate_limit": 2e5, "delay": 1},
}

POSITION_TOL = 1e-12  # rad
SERIES_RTOL = 1e-9  # of each series' largest magnitude (and at least 1)


def registered() -> list[tuple[str, str]]:
    """Every registered part as (role, name): the registries of controllers, observers and
    plants, and those of sensors and actuators where the registry has them (today the
    experiment file's one type of each)."""
    out = [(r.role, n) for r in (registry.CONTROLLERS, registry.OBSERVERS, registry.PLANTS) for n in r.names]
    for role, only in (("sensor", "encoder"), ("actuator", "actuator")):
        table = getattr(registry, f"{role.upper()}S", None)
        out += [(role, n) for n in (table.names if table is not None else (only,))]
    return out


def other_parameters(role: str, name: str) -> dict | None:
    """The part's second parameter set: :data:`OTHER`'s entry, else its positive numeric
    defaults times 1.5 (None when it has none to change)."""
    if (role, name) in OTHER:
        return OTHER[(role, name)]
    table = getattr(registry, f"{role.upper()}S", None)
    if table is None:
        return None
    scaled = {}
    for key, param in table.parameters(name).items():
        value = param.default
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0 and param.kind != "int":
            scaled[key] = 1.5 * value
    return scaled or None


def cases() -> Iterator:
    for arm in ARMS:
        for role, name in registered():
            for which in ("default", "other"):
                marks = []
                if which == "other" and other_parameters(role, name) is None:
                    marks = [pytest.mark.skip(reason=f"{role} {name!r} has no parameter to set")]
                yield pytest.param(arm, role, name, which, id=f"{arm}-{role}-{name}-{which}", marks=marks)


def _runs(arm: str, role: str, name: str, which: str):
    """The experiment with the part under test, its parts, and two initial states (θ)."""
    tables = json.loads(json.dumps(ARMS[arm]))
    params = dict(REQUIRED.get((role, name), {}))
    if which == "other":
        params.update(other_parameters(role, name) or {})
    nv = experiment_from_dict(tables).robot.nv
    tables[role] = {"type": name, **{k: [float(v)] * nv if isinstance(v, PerJoint) else v for k, v in params.items()}}
    exp = experiment_from_dict(tables)
    robot, x0 = exp.robot, exp.initial_state()
    theta0 = robot.to_coordinates(x0.q)
    q0s = np.array([theta0, theta0 + np.linspace(-0.01, 0.01, robot.nv)])
    return exp, exp.parts(), q0s, x0.v


def _single(exp, parts, q0, v0):
    stages = {k: parts[k] for k in ("plant", "sensor", "actuator")}
    return simulate(
        exp.robot, exp.trajectory, parts["controller"], parts["observer"], **stages, mode="sampled",
        rate=exp.rate, t_final=exp.t_final, q0=q0, v0=v0, check_stability=False,
    )  # fmt: skip


def _batch(exp, parts, q0s, v0):
    return simulate_batch(
        exp.robot, exp.trajectory, q0s=q0s, v0s=np.array([v0] * len(q0s)), controllers=parts["controller"],
        observers=parts["observer"], plant=parts["plant"], sensor=parts["sensor"], actuator=parts["actuator"],
        rate=exp.rate, t_final=exp.t_final,
    )  # fmt: skip


def assert_same_run(got, want, what: str) -> None:
    assert got.t.shape == want.t.shape, what
    for key in ("q", "q_hat"):
        err = float(np.max(np.abs(getattr(got, key) - getattr(want, key))))
        assert err <= POSITION_TOL, f"{what}: {key} differs by {err:.3g} rad"
    for key in ("v", "v_hat", "tau"):
        a, b = getattr(got, key), getattr(want, key)
        scale = max(1.0, float(np.max(np.abs(b))))
        err = float(np.max(np.abs(a - b)))
        assert err <= SERIES_RTOL * scale, f"{what}: {key} differs by {err:.3g} (scale {scale:.3g})"


def assert_same_extras(got, want) -> None:
    """A stateful controller's series and report, the same from both forms."""
    assert set(got.extra) == set(want.extra)
    for key, series in want.extra.items():
        scale = max(1.0, float(np.max(np.abs(series))))
        err = float(np.max(np.abs(got.extra[key] - series)))
        assert err <= SERIES_RTOL * scale, f"extra {key} differs by {err:.3g} (scale {scale:.3g})"
    rep, ref = got.info.get("controller"), want.info.get("controller")
    assert (rep is None) == (ref is None)
    if ref is not None:
        _same_report(rep, ref)


def _same_report(got, want) -> None:
    if isinstance(want, dict):
        assert set(got) == set(want)
        for k in want:
            _same_report(got[k], want[k])
    elif isinstance(want, (list, tuple)):
        assert len(got) == len(want)
        for a, b in zip(got, want, strict=True):
            _same_report(a, b)
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=SERIES_RTOL, abs=SERIES_RTOL)
    else:
        assert got == want


@pytest.mark.parametrize(("arm", "role", "name", "which"), list(cases()))
def test_per_run_batch_and_compiled_forms_agree(arm: str, role: str, name: str, which: str) -> None:
    exp, parts, q0s, v0 = _runs(arm, role, name, which)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. the deprecation of a part is not what is tested here
        with native.disabled():
            singles = [_single(exp, parts, q0, v0) for q0 in q0s]
            batch = _batch(exp, parts, q0s, v0)
        compiled = _single(exp, parts, q0s[0], v0)
        compiled_batch = _batch(exp, parts, q0s, v0)
    assert singles[0].info["sample_period"]["implementation"] == "python"
    assert not batch.diverged.any() and batch.info["sample_period"]["implementation"] == "python"
    for i, single in enumerate(singles):
        assert len(single.t) == round(exp.t_final * exp.rate) + 1, "the reference run diverged"
        assert_same_run(batch.run(i), single, f"batch run {i} ({batch.info['batch_forms']})")
    implementation = compiled.info["sample_period"]["implementation"]
    assert compiled_batch.info["sample_period"]["implementation"] == implementation
    if implementation == "compiled":
        assert_same_run(compiled, singles[0], "compiled run")
        assert_same_extras(compiled, singles[0])
        for i, single in enumerate(singles):
            assert_same_run(compiled_batch.run(i), single, f"compiled batch run {i}")
    else:  # the Python path ran, and the result says why
        assert implementation == "python" and compiled.info["sample_period"]["reason"]


def test_the_cases_cover_every_registered_part() -> None:
    """Every role has parts, and each registered part has a case on both arms with both sets."""
    roles = {role for role, _ in registered()}
    assert roles == {"controller", "observer", "plant", "sensor", "actuator"}
    ids = {p.id for p in cases()}
    for role, name in registered():
        for arm in ARMS:
            assert f"{arm}-{role}-{name}-default" in ids and f"{arm}-{role}-{name}-other" in ids
