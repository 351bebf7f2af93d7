"""The default plant is the one the URDF describes (issue 23, item 2).

An experiment without ``[plant]`` (``armtrack track`` without ``--plant``) simulates the
damping and Coulomb friction of the URDF's ``<dynamics>`` tags, by the same code as
``[plant] type = "pinocchio"``; ``type = "ideal"`` is the rigid body of eq. (1). The damping
is read here from the URDF's text (ElementTree), not from Pinocchio, and the plant's
acceleration is checked against M(q)⁻¹ (τ − b ⊙ q̇ − C(q, q̇) q̇ − G(q)) in plain numpy.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from armtrack.cli import main
from armtrack.errors import ConfigError
from armtrack.experiment import experiment_from_dict
from armtrack.parts.plants import IdealPlant, PinocchioPlant
from armtrack.robot import Robot

LOCK = ["panda_finger_joint1", "panda_finger_joint2"]


def _panda(**tables) -> dict:
    base = {
        "robot": {"example": "panda", "lock": LOCK},
        "trajectory": {"family": "sinusoid", "amplitude": 0.2, "frequency": 0.25},
        "initial_state": {"q0": "offset:0.05"},
        "gains": {"K1": "mdiag:30"},
        "simulation": {"mode": "sampled", "rate": 1000.0, "t_final": 0.3},
    }
    base.update(tables)
    return base


def _urdf_damping(robot: Robot) -> dict[str, float]:
    root = ET.parse(robot.urdf_path).getroot()
    out = {}
    for joint in root.iter("joint"):
        dyn = joint.find("dynamics")
        if joint.get("name") in robot.joint_names:
            out[joint.get("name")] = 0.0 if dyn is None else float(dyn.get("damping", "0"))
    return out


@pytest.fixture(scope="module")
def panda() -> Robot:
    return Robot.from_example("panda", locked_joints=LOCK)


def test_without_a_plant_table_the_plant_has_the_urdfs_damping(panda) -> None:
    plant = experiment_from_dict(_panda()).parts()["plant"]
    expected = _urdf_damping(panda)
    assert isinstance(plant, PinocchioPlant) and not isinstance(plant, IdealPlant)
    assert set(expected.values()) == {0.003}  # every arm joint of example-robot-data's Panda
    np.testing.assert_array_equal(plant.damping, [expected[j] for j in panda.joint_names])
    np.testing.assert_array_equal(plant.friction, np.zeros(7))
    assert not plant.is_ideal


def test_the_default_plant_accelerates_as_m_inverse_of_tau_minus_damping(panda) -> None:
    plant = experiment_from_dict(_panda()).parts()["plant"]
    b = np.array([_urdf_damping(panda)[j] for j in panda.joint_names])
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = panda.to_configuration(rng.uniform(-0.5, 0.5, 7))
        v, tau = rng.uniform(-2, 2, 7), rng.uniform(-5, 5, 7)
        M, C, G = panda.mass_matrix(q), panda.coriolis_matrix(q, v), panda.gravity(q)
        expected = np.linalg.solve(M, tau - b * v - C @ v - G)
        np.testing.assert_allclose(plant.forward_dynamics(0.0, q, v, tau), expected, rtol=1e-9, atol=1e-9)
        ideal = np.linalg.solve(M, tau - C @ v - G)
        assert np.max(np.abs(expected - ideal)) > 1e-4  # the damping is there, not a rounding


def test_no_plant_table_and_type_pinocchio_are_one_path_and_ideal_is_the_rigid_body(panda) -> None:
    default = experiment_from_dict(_panda()).simulate()
    named = experiment_from_dict(_panda(plant={"type": "pinocchio"})).simulate()
    ideal = experiment_from_dict(_panda(plant={"type": "ideal"})).simulate()
    np.testing.assert_array_equal(default.q, named.q)
    np.testing.assert_array_equal(default.tau, named.tau)
    assert default.info["plant"] == named.info["plant"] and default.info["plant"]["ideal"] is False
    assert ideal.info["plant"] == {"type": "pinocchio", "ideal": True}
    assert np.max(np.abs(default.q - ideal.q)) > 0  # the damping changes the run ...
    from armtrack import simulate

    exp = experiment_from_dict(_panda(plant={"type": "ideal"}))
    parts, state = exp.parts(), exp.initial_state()
    plain = simulate(panda, exp.trajectory, parts["controller"], parts["observer"], t_final=0.3, mode="sampled",
                     rate=1000.0, q0=state.q, v0=state.v, q_hat0=state.q_hat)  # fmt: skip
    np.testing.assert_array_equal(ideal.q, plain.q)  # ... and "ideal" is simulate()'s own default


def test_the_ideal_plant_takes_no_key() -> None:
    with pytest.raises(ConfigError, match=r"\[plant\] \(ideal\): unknown key 'damping'; valid keys: none"):
        experiment_from_dict(_panda(plant={"type": "ideal", "damping": 0.1}))


def test_on_the_paper_arm_the_default_plant_is_the_ideal_one() -> None:
    tables = {"robot": {"example": "paper_arm"}, "trajectory": {"family": "paper2"},
              "simulation": {"mode": "sampled", "rate": 1000.0, "t_final": 0.5}}  # fmt: skip
    plant = experiment_from_dict(tables).parts()["plant"]
    assert plant.is_ideal and not np.any(plant.damping) and not np.any(plant.friction)
    exp = experiment_from_dict(tables)
    assert exp.components.urdf_effects_note(exp.robot) is None


TRACK = ["track", "--robot", "panda", "--trajectory", "sinusoid:amplitude=0.2,frequency=0.25", "--q0", "offset:0.05",
         "--gains", "K1=mdiag:30", "--mode", "sampled", "--t-final", "0.2"]  # fmt: skip


@pytest.mark.parametrize(
    ("extra", "noted"),
    [([], True), (["-q"], False), (["--plant", "ideal"], False), (["--damping", "0.01"], False),
     (["--plant", "pinocchio"], True), (["--friction", "0.1"], True)],
)  # fmt: skip
def test_track_notes_the_urdfs_damping_in_one_line(tmp_path, capsys, extra, noted) -> None:
    flags, quiet = [e for e in extra if e != "-q"], ["-q"] if "-q" in extra else []
    assert main([*quiet, *TRACK, *flags, "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "<dynamics>" in line]
    if not noted:
        assert not lines, err
        return
    assert len(lines) == 1, err
    assert lines[0].startswith("note: plant: the URDF's <dynamics> gives damping panda_joint1 0.003 N·m·s/rad")
    assert "--plant ideal" in lines[0] and "panda_joint7 0.003 N·m·s/rad" in lines[0]
    assert ("friction" in lines[0].split("gives", 1)[1]) is False  # the Panda's friction is 0, or given


def test_a_urdf_whose_damping_is_too_stiff_for_rk4_names_every_way_out(tmp_path, capsys) -> None:
    # The Z1's URDF damps a wrist of ~7.6e-4 kg·m² (smallest eigenvalue of M at the start): b/m_min
    # makes λ·dt ≫ 2.5 at 1 kHz, so the default (URDF) plant is refused before any step, with the
    # substeps that would do, and the plants that need none.
    argv = ["track", "--robot", "z1", "--trajectory", "quintic:delta=0.1", "--mode", "sampled", "--t-final", "0.1",
            "--out", str(tmp_path / "z1")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "too stiff for RK4 at dt = 0.001 s" in err and "Use substeps ≥ " in err and "(--substeps N," in err
    assert "(--plant mujoco)" in err and "(--plant ideal)" in err and "[plant] type" not in err
    assert not (tmp_path / "z1").exists()
