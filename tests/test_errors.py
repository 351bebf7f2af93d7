"""Every error path of loading and using a Robot: specific class, meaningful message, and the
documented double inheritance (ArmtrackError and the matching built-in exception)."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from armtrack.errors import (
    ArmtrackError,
    ArmtrackFileNotFoundError,
    ConfigError,
    DynamicsLintError,
    InvalidConfigurationError,
    NonFiniteError,
    ShapeError,
    UnknownNameError,
    UnsupportedRobotError,
    URDFParseError,
)
from armtrack.models import paper_arm_urdf, planar_arm
from armtrack.models.examples import example_paths
from armtrack.robot import Robot

# link2 gets a mass and an ixx that occur nowhere else in the text, so that string
# replacement edits exactly that link
BASE = planar_arm(2, masses=[5.0, 3.0], inertias=[0.104, 0.2])
LINK2_INERTIAL = re.compile(r'(<link name="link2">\s*)<inertial>.*?</inertial>\s*', re.S)


def _raises(exc: type[BaseException], builtin: type[BaseException], match: str, call: Callable[[], object]):
    with pytest.raises(exc, match=match) as info:
        call()
    assert isinstance(info.value, ArmtrackError)
    assert isinstance(info.value, builtin)
    return info.value


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_base_text_edits_are_unique() -> None:
    assert BASE.count('<mass value="3.0"/>') == 1
    assert BASE.count('ixx="0.2"') == 1
    assert len(LINK2_INERTIAL.findall(BASE)) == 1
    assert BASE.count('name="joint1" type="revolute"') == 1


# ---------------------------------------------------------------------- files and XML
def test_missing_urdf_file(tmp_path: Path) -> None:
    path = tmp_path / "no_such_arm.urdf"
    err = _raises(
        ArmtrackFileNotFoundError,
        FileNotFoundError,
        r"URDF file not found: .*no_such_arm\.urdf",
        lambda: Robot.from_urdf(path),
    )
    assert "from_example" in str(err)  # the message says what to do instead


def test_malformed_xml(tmp_path: Path) -> None:
    path = _write(tmp_path, "broken.urdf", BASE[: len(BASE) // 2])
    err = _raises(
        URDFParseError,
        ValueError,
        r"broken\.urdf is not well-formed XML \(line \d+, column \d+\)",
        lambda: Robot.from_urdf(path),
    )
    assert isinstance(err.__cause__, Exception)


def test_empty_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "empty.urdf", "")
    _raises(URDFParseError, ValueError, r"empty\.urdf is not well-formed XML", lambda: Robot.from_urdf(path))


def test_root_is_not_robot(tmp_path: Path) -> None:
    path = _write(tmp_path, "sdf.urdf", "<sdf><model/></sdf>")
    _raises(
        URDFParseError,
        ValueError,
        r"sdf\.urdf: the root element is <sdf>, a URDF needs <robot>",
        lambda: Robot.from_urdf(path),
    )


def test_srdf_missing(tmp_path: Path) -> None:
    srdf = tmp_path / "nope.srdf"
    _raises(
        ArmtrackFileNotFoundError,
        FileNotFoundError,
        r"SRDF file not found: .*nope\.srdf",
        lambda: Robot.from_urdf(paper_arm_urdf(), srdf=srdf),
    )


# ---------------------------------------------------------------------- URDF structure
@pytest.mark.parametrize(
    ("label", "edit", "match"),
    [
        (
            "unknown_type",
            lambda t: t.replace('name="joint1" type="revolute"', 'name="joint1" type="hinge"'),
            r"joint 'joint1' has unknown type 'hinge'",
        ),
        (
            "undefined_link",
            lambda t: t.replace('<child link="link2"/>', '<child link="link9"/>'),
            r"joint 'joint2' refers to link 'link9', which is not defined",
        ),
        (
            "no_parent",
            lambda t: t.replace('<parent link="link1"/>', ""),
            r"joint 'joint2' lacks a <parent> or <child> element",
        ),
        (
            "non_numeric_mass",
            lambda t: t.replace('<mass value="3.0"/>', '<mass value="heavy"/>'),
            r"<mass> in the <inertial> of link 'link2' has value='heavy', which is not a finite number",
        ),
        # NaN/inf and missing entries: urdfdom would drop or zero the <inertial> without a word
        (
            "nan_mass",
            lambda t: t.replace('<mass value="3.0"/>', '<mass value="nan"/>'),
            r"<mass> in the <inertial> of link 'link2' has value='nan', which is not a finite number",
        ),
        (
            "inf_inertia",
            lambda t: t.replace('ixx="0.2"', 'ixx="inf"'),
            r"<inertia> in the <inertial> of link 'link2' has ixx='inf'",
        ),
        (
            "missing_inertia_entry",
            lambda t: t.replace('ixx="0.2" ixy="0.0"', 'ixx="0.2"'),
            r"<inertia> in the <inertial> of link 'link2' lacks the attribute ixy=",
        ),
        (
            "missing_mass",
            lambda t: t.replace('<mass value="3.0"/>', ""),
            r"the <inertial> of link 'link2' lacks <mass value=\.\.\.>",
        ),
        (
            "nan_centre_of_mass",
            lambda t: LINK2_INERTIAL.sub(lambda m: m.group(0).replace('xyz="0.0 0.25 0.0"', 'xyz="0.0 nan 0.0"'), t),
            r"the <origin> of the <inertial> of link 'link2' has xyz='0.0 nan 0.0'; it must be three finite",
        ),
        (
            "joint_origin_two_numbers",
            lambda t: t.replace('<origin xyz="0.0 0.5 0.0"', '<origin xyz="0.0 0.5"'),
            r"the <origin> of joint 'joint2' has xyz='0.0 0.5'; it must be three finite numbers",
        ),
        (
            "zero_axis",
            lambda t: t.replace('<axis xyz="1.0 0.0 0.0"/>', '<axis xyz="0 0 0"/>', 1),
            r"the <axis> of joint 'joint1' is the zero vector, so the joint would move nothing",
        ),
        (
            "axis_without_xyz",
            lambda t: t.replace('<axis xyz="1.0 0.0 0.0"/>', "<axis/>", 1),
            r"the <axis> of joint 'joint1' has no xyz attribute",
        ),
        (
            "revolute_without_limit",
            lambda t: re.sub(r"<limit [^>]*/>", "", t, count=1),
            r"joint 'joint1' is revolute but has no <limit>",
        ),
        (
            "limit_without_effort",
            lambda t: t.replace('effort="500.0" ', "", 1),
            r"the <limit> of joint 'joint1' lacks the attribute effort=",
        ),
        (
            "nan_limit",
            lambda t: t.replace(f'lower="{-np.pi!r}"', 'lower="nan"', 1),
            r"the <limit> of joint 'joint1' has lower='nan', which is not a finite number",
        ),
        (
            "robot_without_name",
            lambda t: re.sub(r'<robot name="[^"]*">', "<robot>", t),
            r"<robot> has no name",
        ),
        (
            "joint_without_name",
            lambda t: t.replace('name="joint1" ', ""),
            r"<joint> number 1 in the file has no name attribute",
        ),
        (
            "duplicate_joint",
            lambda t: t.replace('name="joint2"', 'name="joint1"'),
            r"joint names must be unique; \['joint1'\]",
        ),
        (
            "two_roots",
            lambda t: t.replace("</robot>", '<link name="orphan"/></robot>'),
            r"exactly one root link.*\['base_link', 'orphan'\]",
        ),
        (
            "cycle",
            lambda t: t.replace('<parent link="base_link"/>', '<parent link="link2"/>'),
            r"links \['link1', 'link2'\] are not connected to the root link 'base_link'",
        ),
        (
            "two_parents",
            lambda t: t.replace('<child link="link2"/>', '<child link="link1"/>'),
            r"link 'link1' is the child of several joints \['joint1', 'joint2'\]",
        ),
    ],
)
def test_malformed_urdf_structure(tmp_path: Path, label: str, edit: Callable[[str], str], match: str) -> None:
    text = edit(BASE)
    assert text != BASE
    path = _write(tmp_path, f"{label}.urdf", text)
    _raises(URDFParseError, ValueError, re.escape(str(path)) + ".*" + match, lambda: Robot.from_urdf(path))


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_unsupported_joint_types(tmp_path: Path, kind: str) -> None:
    path = _write(
        tmp_path, f"{kind}.urdf", BASE.replace('name="joint1" type="revolute"', f'name="joint1" type="{kind}"')
    )
    err = _raises(
        UnsupportedRobotError,
        ValueError,
        rf"{kind}\.urdf: joint 'joint1' is {kind}; armtrack controls fixed-base arms",
        lambda: Robot.from_urdf(path),
    )
    assert "revolute, continuous, prismatic" in str(err) and "fixed" in str(err)


def test_only_fixed_joints(tmp_path: Path) -> None:
    path = _write(tmp_path, "statue.urdf", BASE.replace('type="revolute"', 'type="fixed"'))
    _raises(
        UnsupportedRobotError,
        ValueError,
        r"statue\.urdf: the robot has no revolute, continuous or prismatic joint to control",
        lambda: Robot.from_urdf(path),
    )


def test_model_without_joints() -> None:
    _raises(UnsupportedRobotError, ValueError, r"no moving joint to control", lambda: Robot(pin.Model()))


# ---------------------------------------------------------------------- inertial data
def test_moving_link_without_inertial(tmp_path: Path) -> None:
    path = _write(tmp_path, "ghost.urdf", LINK2_INERTIAL.sub(r"\1", BASE))
    _raises(
        DynamicsLintError,
        ValueError,
        r"ghost\.urdf: link 'link2', moved by joint 'joint2', has no <inertial> element",
        lambda: Robot.from_urdf(path),
    )


def test_moving_link_with_zero_mass(tmp_path: Path) -> None:
    path = _write(tmp_path, "weightless.urdf", BASE.replace('<mass value="3.0"/>', '<mass value="0.0"/>'))
    _raises(
        DynamicsLintError,
        ValueError,
        r"weightless\.urdf: link 'link2', moved by joint 'joint2', has zero mass",
        lambda: Robot.from_urdf(path),
    )


def test_reversed_joint_limits(tmp_path: Path) -> None:
    # planar_arm writes lower="-3.14..." upper="3.14..." on both joints; reverse joint1's
    text = BASE.replace(f'lower="{-np.pi!r}" upper="{np.pi!r}"', 'lower="1.0" upper="-1.0"', 1)
    assert text != BASE
    path = _write(tmp_path, "reversed.urdf", text)
    _raises(
        URDFParseError,
        ValueError,
        r"reversed\.urdf: joint 'joint1' has lower limit 1\.0 > upper limit -1\.0",
        lambda: Robot.from_urdf(path),
    )


def test_negative_mass(tmp_path: Path) -> None:
    path = _write(tmp_path, "antimatter.urdf", BASE.replace('<mass value="3.0"/>', '<mass value="-3.0"/>'))
    _raises(
        DynamicsLintError,
        ValueError,
        r"antimatter\.urdf: link 'link2' has negative mass -3\.0 kg",
        lambda: Robot.from_urdf(path),
    )


def test_inertia_not_positive_semidefinite(tmp_path: Path) -> None:
    path = _write(tmp_path, "nonpsd.urdf", BASE.replace('ixx="0.2"', 'ixx="-1.0"'))
    _raises(
        DynamicsLintError,
        ValueError,
        r"nonpsd\.urdf: link 'link2' has an inertia tensor that is not positive semidefinite "
        r"\(eigenvalues \[-1\.0,",
        lambda: Robot.from_urdf(path),
    )


def test_point_mass_on_the_joint_axis_gives_singular_mass_matrix(tmp_path: Path) -> None:
    """Mass > 0 and PSD inertia pass the lint, but a point mass on joint 2's axis moves no inertia."""
    point_mass = (
        '<inertial><origin xyz="0 0 0"/><mass value="3.0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>\n'
    )
    path = _write(tmp_path, "point.urdf", LINK2_INERTIAL.sub(lambda m: m.group(1) + point_mass, BASE))
    _raises(
        DynamicsLintError,
        ValueError,
        r"mass matrix at the neutral configuration is singular",
        lambda: Robot.from_urdf(path),
    )


# ---------------------------------------------------------------------- names and locking
def test_unknown_example_name() -> None:
    err = _raises(
        UnknownNameError,
        LookupError,
        r"unknown robot 'pandaa' \(did you mean 'panda'\?\); armtrack knows paper_arm, panda, ",
        lambda: Robot.from_example("pandaa"),
    )
    for name in ("panda", "ur5", "kinova", "z1", "xarm7"):
        assert name in str(err)


def test_unknown_locked_joint() -> None:
    err = _raises(
        UnknownNameError,
        LookupError,
        r"cannot lock joint 'panda_finger_joint3' of panda\.urdf: no such moving joint; valid names:",
        lambda: Robot.from_example("panda", locked_joints=["panda_finger_joint3"]),
    )
    for i in range(1, 8):
        assert f"'panda_joint{i}'" in str(err)
    assert "'panda_finger_joint1'" in str(err)


def test_locking_all_joints() -> None:
    _raises(
        UnsupportedRobotError,
        ValueError,
        r"two_link_arm\.urdf: locking \['joint1', 'joint2'\] leaves no joint to control",
        lambda: Robot.from_urdf(paper_arm_urdf(), locked_joints=["joint1", "joint2"]),
    )


def test_locked_value_outside_the_limits() -> None:
    # panda.urdf limits panda_finger_joint1 to [0, 0.04] m
    _raises(
        ConfigError,
        ValueError,
        r"locked joint 'panda_finger_joint1': value 5 is outside its limits \[0, 0\.04\]",
        lambda: Robot.from_example("panda", locked_joints={"panda_finger_joint1": 5.0, "panda_finger_joint2": 0.0}),
    )


def test_locked_value_not_finite() -> None:
    _raises(
        NonFiniteError,
        ValueError,
        r"locked joint 'joint2': value nan is not finite",
        lambda: Robot.from_urdf(paper_arm_urdf(), locked_joints={"joint2": float("nan")}),
    )


def test_locked_value_not_a_number() -> None:
    _raises(
        ConfigError,
        ValueError,
        r"locked joint 'joint2': value 'straight' is not a number",
        lambda: Robot.from_urdf(paper_arm_urdf(), locked_joints={"joint2": "straight"}),
    )


def test_one_locked_joint_given_as_a_string() -> None:
    """A bare name is one joint, not a sequence of one-letter names."""
    robot = Robot.from_urdf(paper_arm_urdf(), locked_joints="joint2")
    assert robot.joint_names == ("joint1",) and robot.locked == {"joint2": 0.0}


def test_unknown_joint_index(paper: Robot) -> None:
    _raises(
        UnknownNameError,
        LookupError,
        r"no moving joint 'elbow'; its joints are \['joint1', 'joint2'\]",
        lambda: paper.joint_index("elbow"),
    )
    assert paper.joint_index("joint2") == 1


def test_panda_locked_with_a_mapping() -> None:
    values = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
    panda = Robot.from_example("panda", locked_joints=values)
    assert (panda.nq, panda.nv) == (7, 7)
    assert panda.locked == values
    assert not any("finger" in n for n in panda.joint_names)
    # The locked values reach the dynamics. In panda.urdf each finger (0.015 kg) has its centre
    # of mass at its joint origin, on joint 7's axis; opening both by 0.02 m in opposite
    # directions adds 2 · 0.015 · 0.02² kg·m² to M77 (parallel axes) and, the pair's centre of
    # mass staying put, leaves G unchanged.
    closed = Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    assert closed.locked == dict.fromkeys(values, 0.0)
    rng = np.random.default_rng(21)
    for _ in range(5):
        q = panda.random_configuration(rng)
        dM = panda.mass_matrix(q) - closed.mass_matrix(q)
        assert dM[6, 6] == pytest.approx(2 * 0.015 * 0.02**2, rel=1e-9)
        np.testing.assert_allclose(panda.gravity(q), closed.gravity(q), rtol=0, atol=1e-12)


# ---------------------------------------------------------------------- meshes
def test_visual_model_without_package_dirs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH"):
        monkeypatch.delenv(var, raising=False)
    urdf = example_paths("panda")[0]
    robot = Robot.from_urdf(urdf, locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    err = _raises(ArmtrackFileNotFoundError, FileNotFoundError, r"package_dirs", robot.visual_model)
    assert "package://" in str(err) and urdf.name in str(err)
    # and with the package folder, the same robot has its geometry
    ok = Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    assert ok.visual_model().ngeoms > 0


def test_visual_model_of_a_robot_not_from_urdf(paper: Robot) -> None:
    bare = Robot(paper.model, name="bare")
    _raises(ArmtrackFileNotFoundError, FileNotFoundError, r"robot 'bare' was not loaded from a URDF", bare.visual_model)


# ---------------------------------------------------------------------- shapes and values
def _calls(robot: Robot) -> dict[str, tuple[Callable[..., object], list[tuple[str, int]]]]:
    """method → (function, [(argument name, required size), ...])."""
    nq, nv = robot.nq, robot.nv
    return {
        "mass_matrix": (robot.mass_matrix, [("q", nq)]),
        "gravity": (robot.gravity, [("q", nq)]),
        "coriolis_matrix": (robot.coriolis_matrix, [("q", nq), ("v", nv)]),
        "forward_dynamics": (robot.forward_dynamics, [("q", nq), ("v", nv), ("tau", nv)]),
        "inverse_dynamics": (robot.inverse_dynamics, [("q", nq), ("v", nv), ("a", nv)]),
        "integrate": (robot.integrate, [("q", nq), ("v", nv)]),
        "difference": (robot.difference, [("q0", nq), ("q1", nq)]),
        "to_configuration": (robot.to_configuration, [("theta", nv)]),
        "to_coordinates": (robot.to_coordinates, [("q", nq)]),
    }


def _valid_args(robot: Robot, spec: list[tuple[str, int]]) -> list[np.ndarray]:
    q = robot.neutral()
    return [q.copy() if size == robot.nq and name.startswith("q") else np.zeros(size) for name, size in spec]


METHODS = [
    "mass_matrix",
    "gravity",
    "coriolis_matrix",
    "forward_dynamics",
    "inverse_dynamics",
    "integrate",
    "difference",
    "to_configuration",
    "to_coordinates",
]


@pytest.mark.parametrize("method", METHODS)
def test_wrong_shapes(paper: Robot, method: str) -> None:
    func, spec = _calls(paper)[method]
    good = _valid_args(paper, spec)
    func(*good)  # the valid call works
    for k, (name, size) in enumerate(spec):
        for bad in (np.zeros(size + 1), np.zeros(size - 1), np.zeros((size, 1)), np.zeros((1, size)), 0.0):
            args = [a.copy() for a in good]
            args[k] = bad
            _raises(
                ShapeError,
                ValueError,
                rf"^{name} must have shape \({size},\), got shape {re.escape(str(np.shape(bad)))}",
                lambda args=args: func(*args),
            )
        args = [a.copy() for a in good]
        args[k] = ["one", "two"]
        _raises(
            ShapeError,
            ValueError,
            rf"^{name} must be a numeric array of shape \({size},\)",
            lambda args=args: func(*args),
        )


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_values(paper: Robot, method: str, value: float) -> None:
    func, spec = _calls(paper)[method]
    good = _valid_args(paper, spec)
    for k, (name, _) in enumerate(spec):
        args = [a.copy() for a in good]
        args[k][1] = value
        # velocities, accelerations, torques and joint coordinates name the joint
        where = r"\[1\]" if name.startswith("q") else r"\['joint2'\]"
        _raises(NonFiniteError, ValueError, rf"^{name} contains NaN or inf at {where}", lambda args=args: func(*args))


@pytest.mark.parametrize(
    ("dt", "exc", "match"),
    [
        (float("nan"), NonFiniteError, r"^dt must be finite"),
        (np.inf, NonFiniteError, r"^dt must be finite"),
        ("0.1", ShapeError, r"^dt must be a single number"),
        ([0.1, 0.2], ShapeError, r"^dt must be a single number"),
    ],
)
def test_integrate_time_step(paper: Robot, dt: object, exc: type[Exception], match: str) -> None:
    _raises(exc, ValueError, match, lambda: paper.integrate(np.zeros(2), np.ones(2), dt))


def test_random_configuration_needs_a_generator(paper: Robot) -> None:
    _raises(
        ConfigError,
        ValueError,
        r"needs a numpy Generator, got 3.*default_rng\(seed\)",
        lambda: paper.random_configuration(3),
    )


def test_scaled_inertia_needs_one_factor_per_joint(paper: Robot) -> None:
    _raises(
        ShapeError,
        ValueError,
        r"scale must be one number or 2 numbers \(one per joint \['joint1', 'joint2'\]\), got \[1\.0, 2\.0, 3\.0\]",
        lambda: paper.with_scaled_inertia([1.0, 2.0, 3.0]),
    )
    _raises(ShapeError, ValueError, r"scale must be one number", lambda: paper.with_scaled_inertia("heavy"))


def test_kinova_shapes_distinguish_nq_and_nv(kinova: Robot) -> None:
    assert (kinova.nq, kinova.nv) == (9, 6)
    theta = np.zeros(kinova.nv)
    # joint angles (nv) given where a configuration (nq) is expected
    _raises(ShapeError, ValueError, r"^q must have shape \(9,\), got shape \(6,\)", lambda: kinova.mass_matrix(theta))
    # a configuration given where a velocity is expected
    q = kinova.neutral()
    _raises(
        ShapeError, ValueError, r"^v must have shape \(6,\), got shape \(9,\)", lambda: kinova.coriolis_matrix(q, q)
    )
    _raises(
        ShapeError, ValueError, r"^theta must have shape \(6,\), got shape \(9,\)", lambda: kinova.to_configuration(q)
    )


def test_kinova_continuous_joint_not_unit(kinova: Robot) -> None:
    q = kinova.to_configuration(np.full(kinova.nv, 0.3))
    joint = next(j for j in kinova.joints if j.kind == "continuous")
    bad = q.copy()
    bad[joint.idx_q : joint.idx_q + 2] *= 2.0
    for call in (
        lambda: kinova.mass_matrix(bad),
        lambda: kinova.gravity(bad),
        lambda: kinova.coriolis_matrix(bad, np.zeros(kinova.nv)),
        lambda: kinova.forward_dynamics(bad, np.zeros(kinova.nv), np.zeros(kinova.nv)),
        lambda: kinova.integrate(bad, np.zeros(kinova.nv)),
        lambda: kinova.to_coordinates(bad),
    ):
        err = _raises(
            InvalidConfigurationError,
            ValueError,
            rf"continuous joint '{joint.name}' stores \(cos θ, sin θ\) = .*not a unit vector",
            call,
        )
        assert "to_configuration" in str(err)
    _raises(ArmtrackError, ValueError, rf"^q1: continuous joint '{joint.name}'", lambda: kinova.difference(q, bad))
    # raw angles in the (cos, sin) slots are refused, the unit pair is accepted
    raw = q.copy()
    raw[joint.idx_q : joint.idx_q + 2] = (0.3, 0.3)
    _raises(ArmtrackError, ValueError, r"not a unit vector", lambda: kinova.gravity(raw))
    kinova.gravity(q)
