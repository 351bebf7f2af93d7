"""Every example-robot-data arm by name (issue 23): each name ``armtrack robots`` lists loads as
``--robot NAME`` loads it (armtrack's URDF checks, its usual locks), with the joints the
registry states, a reference posture inside its limits and the dynamics identities of eq. (1)
at that posture; an unknown name says what to give ``--urdf``."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from armtrack.cli import main
from armtrack.errors import UnknownNameError, UnsupportedRobotError
from armtrack.experiment import ROBOT_NAMES, load_robot
from armtrack.models.examples import EXAMPLES, example, robots_dir


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_each_listed_arm_loads_with_its_checks(name: str) -> None:
    entry = EXAMPLES[name]
    assert (robots_dir() / entry.urdf).is_file() and (entry.srdf is None or (robots_dir() / entry.srdf).is_file())
    robot = load_robot({"example": name})
    assert robot.nv == entry.dof and not set(entry.suggested_lock) & set(robot.joint_names)
    assert set(robot.locked) == set(entry.suggested_lock)
    q = robot.reference_configuration()
    theta = robot.to_coordinates(q)
    lo, hi = robot.position_limits
    set_ = lo < hi  # a range [0, 0] is a URDF that left its limits unset (the double pendulums)
    assert np.all(theta[set_] - lo[set_] > 1e-6) and np.all(hi[set_] - theta[set_] > 1e-6), theta  # off the limits
    # eq. (1) at the reference posture with a random velocity: M symmetric positive definite, and
    # M q̈ + C q̇ + G equal to Pinocchio's RNEA (an independent algorithm)
    rng = np.random.default_rng(7)
    v, a = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
    M = robot.mass_matrix(q)
    np.testing.assert_allclose(M, M.T, atol=1e-12 * max(1.0, np.abs(M).max()))
    assert np.linalg.eigvalsh(M).min() > 0
    tau = M @ a + robot.coriolis_matrix(q, v) @ v + robot.gravity(q)
    rnea = pin.rnea(robot.model, robot.model.createData(), q, v, a)
    np.testing.assert_allclose(tau, rnea, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(rnea).max()))


def test_the_listing_names_every_robot_with_its_joints_and_file(capsys) -> None:
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    for name in ROBOT_NAMES:
        line = next(line for line in out.splitlines() if line.split()[:1] == [name])
        if name == "paper_arm":
            assert line.split()[1] == "2" and "two_link_arm.urdf" in line
            continue
        entry = EXAMPLES[name]
        assert line.split()[1] == str(entry.dof) and entry.urdf in line
        assert all(j in line for j in entry.suggested_lock)
    assert re.search(r"example-robot-data \d+\.\d+\.\d+; any other arm: --urdf PATH", out)


def test_robots_named_in_the_issue_track(tmp_path: Path, capsys) -> None:
    for name in ("ur3", "ur10", "so100"):
        out = tmp_path / name
        assert main(["-q", "track", "--robot", name, "--trajectory", "sinusoid:amplitude=0.05", "--t-final", "0.5",
                     "--out", str(out)]) == 0  # fmt: skip
        assert (out / "summary.json").is_file()


def test_an_unknown_name_says_what_to_give_urdf(capsys) -> None:
    with pytest.raises(UnknownNameError) as err:
        example("iiwa")
    text = str(err.value)
    assert text.startswith("unknown robot 'iiwa'; armtrack knows paper_arm, panda, panda_collision, ur3")
    assert "ships no file for 'iiwa'" in text and "give its URDF with --urdf PATH" in text
    # a name the package has files for: the exact files, to give with --urdf
    assert main(["track", "--robot", "talos", "--trajectory", "paper2"]) == 2
    err_text = capsys.readouterr().err
    assert "unknown robot 'talos' (did you mean 'talos_arm'?)" in err_text
    files = re.findall(r"(/\S+?\.urdf)", err_text)
    assert files and all(Path(f).is_file() and "talos" in Path(f).name for f in files)
    assert "give one with --urdf PATH (and --package-dir " in err_text


def test_mimic_on_a_fixed_joint_and_a_lock_pinocchio_cannot_apply() -> None:
    # Talos' fingers mimic its gripper joint but are fixed joints: only the gripper is locked
    talos = load_robot({"example": "talos_arm"})
    assert talos.joint_names == tuple(f"arm_left_{i}_joint" for i in range(2, 8))
    # SO-ARM100's jaw joint 'gripper' shares its name with a link: Pinocchio cannot lock it
    with pytest.raises(UnsupportedRobotError, match=r"so100\.urdf: Pinocchio cannot lock \['gripper'\]: .*must not "
                       r"share its name with a link"):  # fmt: skip
        load_robot({"example": "so100", "lock": ["gripper"]})
