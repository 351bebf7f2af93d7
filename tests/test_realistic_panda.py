"""examples/realistic_panda.toml: friction, rotor inertia, 14-bit encoders one sample late,
URDF torque limits and a controller model 20 % too heavy, run end to end.

The steady error is checked against a back-of-envelope bound computed here, independently of
the simulator: at the position stiffness 1 + K1_jj Λ1 of eq. (14) near the reference, joint j
is pushed off by the torque its controller does not know about,

    Δτ(t) = (RNEA_model − RNEA_plant)(q_d, q̇_d, q̈_d) − b q̇_d − f_c tanh(q̇_d / v_s) − I_a q̈_d,

so |e_j| ≲ max_t |Δτ_j| / (1 + K1_jj Λ1) + r / 2, with r the encoder resolution.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from armtrack.experiment import load_experiment, run_experiment

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the experiment runs once (its module fixture), not once per worker
pytestmark = pytest.mark.xdist_group("realistic_panda")

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "realistic_panda.toml"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory):
    exp = load_experiment(EXAMPLE)
    out = tmp_path_factory.mktemp("realistic_panda")
    result, summary = run_experiment(exp, out, progress=False)
    return exp, result, summary, out


def _bound(exp, t: np.ndarray) -> np.ndarray:
    """max_t |Δτ_j| / (1 + K1_jj Λ1) + r/2 per joint (see the module docstring)."""
    robot, model = exp.robot, exp.controller_model
    plant = exp.parts()["plant"]
    b, f_c, v_s, I_a = plant.damping, plant.friction, plant.friction_velocity, plant.armature
    th, v, a = exp.trajectory.evaluate_many(t)
    dtau = np.array(
        [
            model.inverse_dynamics(q, qd, qdd)
            - robot.inverse_dynamics(q, qd, qdd)
            - b * qd
            - f_c * np.tanh(qd / v_s)
            - I_a * qdd
            for q, qd, qdd in zip(map(robot.to_configuration, th), v, a, strict=True)
        ]
    )
    gains = exp.controller_gains()  # as the controller uses them: K1 = 100 diag M(q0) of its (heavier) model
    stiffness = 1.0 + np.diag(gains["K1"].matrix) * np.diag(gains["Lambda1"].matrix)
    resolution = 2 * np.pi / 2**14
    return np.abs(dtau).max(axis=0) / stiffness + resolution / 2


@pytest.mark.slow
def test_steady_error_matches_the_back_of_envelope_bound(run) -> None:
    exp, result, _, _ = run
    late = result.t >= 5.0
    error = np.abs(result.tracking_error[late]).max(axis=0)
    bound = _bound(exp, result.t[late][::10])
    assert np.all(error < 1.25 * bound), (error, bound)  # measured: 0.92–1.09 of the bound
    assert np.all(error > 0.75 * bound), (error, bound)  # the unmodelled torques are what limits it
    assert 5e-3 < np.linalg.norm(error) < 5e-2


@pytest.mark.slow
def test_the_run_records_its_parts(run) -> None:
    exp, result, summary, out = run
    info = result.info
    assert info["plant"]["type"] == "pinocchio" and info["plant"]["friction"] == [0.1] * 7
    assert info["sensor"]["delay"] == 1 and info["sensor"]["resolution"] == pytest.approx(2 * np.pi / 2**14)
    assert info["actuator"]["limits"] == [87.0] * 4 + [12.0] * 3  # the Panda URDF's effort limits
    assert 0 < info["actuator"]["saturated_fraction"] < 0.01  # only during the start transient
    assert np.all(np.abs(result.tau) <= np.array(info["actuator"]["limits"]) + 1e-12)
    settings = json.loads((out / "summary.json").read_text())["settings"]
    assert settings["components"]["model"] == {"inertia_scale": 1.2}
    assert settings["components"]["sensor"] == {"bits": 14, "delay": 1, "seed": 0}
    assert summary["settings"] == settings
    stages = json.loads((out / "summary.json").read_text())["stages"]
    assert stages["actuator"]["saturated_fraction"] == pytest.approx(info["actuator"]["saturated_fraction"])
    assert stages["sensor"]["delay"] == 1 and stages["plant"]["armature"] == [0.1] * 7
    assert exp.controller_model.mass_matrix(exp.robot.neutral()) == pytest.approx(
        1.2 * exp.robot.mass_matrix(exp.robot.neutral()), rel=1e-12
    )
