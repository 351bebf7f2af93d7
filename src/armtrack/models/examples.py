"""The example-robot-data arms armtrack knows by name.

The installed ``example-robot-data`` package ships its URDFs, SRDFs and meshes under its
installation prefix (``share/example-robot-data/robots``); mesh paths inside the URDFs are
``package://example-robot-data/robots/...``, resolved with ``share`` as the package
directory. Nothing is downloaded.

:data:`EXAMPLES` lists every fixed-base arm of the installed package (version 6.0: its other
robots are legged, humanoid, flying or hands), each with the joints it is usually run with
locked (a gripper, coupled ``<mimic>`` fingers) and the SRDF whose ``default`` state gives its
reference posture (``Robot.reference_configuration``; without one the neutral posture, moved
inside the limits). ``tests/test_examples.py`` loads each one with armtrack's model checks. A
name that is not listed gets an error naming the file to give with ``--urdf`` when the package
has one of that name.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

from armtrack._validation import did_you_mean
from armtrack.errors import ArmtrackFileNotFoundError, UnknownNameError


@dataclass(frozen=True)
class ExampleRobot:
    """One registry entry: URDF and optional SRDF, relative to the ``robots`` folder.

    Attributes:
        urdf, srdf: the files (the SRDF's ``default`` state is the reference posture).
        description: what the arm is, in a few words.
        suggested_lock: joints held at 0 unless kept (``--keep``): grippers, coupled fingers.
        dof: moving joints once those are locked (``nv``; the tests check it).
        posture: ``(joint, value)`` pairs (rad) of the reference posture of an arm without an
            SRDF whose neutral posture sits on a joint limit (the other joints at 0).
    """

    urdf: str
    srdf: str | None
    description: str
    suggested_lock: tuple[str, ...] = ()
    dof: int = 0
    posture: tuple[tuple[str, float], ...] = ()


_PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
_UR = "ur_description/urdf/"

EXAMPLES: dict[str, ExampleRobot] = {
    "panda": ExampleRobot(
        "panda_description/urdf/panda.urdf",
        "panda_description/srdf/panda.srdf",
        "Franka Emika Panda, 7 revolute joints + 2 prismatic fingers (coupled: locked)",
        _PANDA_FINGERS,
        7,
    ),
    "panda_collision": ExampleRobot(
        "panda_description/urdf/panda_collision.urdf",
        "panda_description/srdf/panda.srdf",
        "the Panda with collision geometry",
        _PANDA_FINGERS,
        7,
    ),
    "ur3": ExampleRobot(_UR + "ur3_robot.urdf", None, "Universal Robots UR3, 6 revolute joints", (), 6),
    "ur3_limited": ExampleRobot(_UR + "ur3_joint_limited_robot.urdf", None, "UR3, joint ranges ±π", (), 6),
    "ur3_gripper": ExampleRobot(
        _UR + "ur3_gripper.urdf", "ur_description/srdf/ur3_gripper.srdf", "UR3 with a (fixed) gripper", (), 6
    ),
    "ur5": ExampleRobot(
        _UR + "ur5_robot.urdf", "ur_description/srdf/ur5.srdf", "Universal Robots UR5, 6 revolute joints", (), 6
    ),
    "ur5_limited": ExampleRobot(
        _UR + "ur5_joint_limited_robot.urdf",
        "ur_description/srdf/ur5_joint_limited_robot.srdf",
        "UR5, joint ranges ±π",
        (),
        6,
    ),
    "ur5_gripper": ExampleRobot(
        _UR + "ur5_gripper.urdf", "ur_description/srdf/ur5_gripper.srdf", "UR5 with a (fixed) gripper", (), 6
    ),
    "ur10": ExampleRobot(_UR + "ur10_robot.urdf", None, "Universal Robots UR10, 6 revolute joints", (), 6),
    "ur10_limited": ExampleRobot(_UR + "ur10_joint_limited_robot.urdf", None, "UR10, joint ranges ±π", (), 6),
    "kinova": ExampleRobot(
        "kinova_description/robots/kinova.urdf",
        "kinova_description/srdf/kinova.srdf",
        "Kinova Jaco2 j2s6s200, 3 continuous + 3 revolute joints (nq = 9, nv = 6)",
        (),
        6,
    ),
    "z1": ExampleRobot(
        "z1_description/urdf/z1.urdf",
        "z1_description/srdf/z1.srdf",
        "Unitree Z1, 6 revolute joints + 1 gripper joint (locked)",
        ("jointGripper",),
        6,
    ),
    "xarm7": ExampleRobot(
        "xarm_description/urdf/xarm7.urdf", "xarm_description/srdf/xarm7.srdf", "UFactory xArm7, 7 revolute", (), 7
    ),
    "so100": ExampleRobot(
        "so_arm_description/urdf/so100.urdf",
        None,
        "SO-ARM100, 5 revolute joints + the jaw (revolute)",
        (),
        6,
        (("shoulder_lift", 1.5), ("elbow_flex", -1.5)),  # mid-range: 0 is a limit of both
    ),
    "so101": ExampleRobot(
        "so_arm_description/urdf/so101.urdf", None, "SO-ARM101, 5 revolute joints + the jaw (revolute)", (), 6
    ),
    "talos_arm": ExampleRobot(
        "talos_data/robots/talos_left_arm.urdf",
        None,
        "PAL Talos left arm, 6 revolute joints + the gripper (locked)",
        ("gripper_left_joint",),
        6,
        (("arm_left_2_joint", 0.173046), ("arm_left_4_joint", -0.525366), ("arm_left_7_joint", 0.1)),  # half sitting
    ),
    "baxter": ExampleRobot(
        "baxter_description/urdf/baxter.urdf",
        None,
        "Rethink Baxter, head pan + two 7-joint arms (the coupled gripper fingers locked)",
        tuple(f"{s}_gripper_{f}_finger_joint" for s in "lr" for f in "lr"),
        15,
    ),
    "finger_edu": ExampleRobot(
        "finger_edu_description/robots/finger_edu.urdf", None, "the ODRI FingerEdu, 3 revolute joints", (), 3
    ),
    "asr_twodof": ExampleRobot(
        "asr_twodof_description/urdf/TwoDofs.urdf", None, "a two-joint planar arm (ASR), 2 revolute joints", (), 2
    ),
    "double_pendulum": ExampleRobot(
        "double_pendulum_description/urdf/double_pendulum.urdf",
        None,
        "double pendulum, 2 revolute joints (its URDF leaves their limits unset, [0, 0])",
        (),
        2,
    ),
    "double_pendulum_continuous": ExampleRobot(
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
        None,
        "double pendulum, 2 continuous joints (nq = 4, nv = 2)",
        (),
        2,
    ),
    "double_pendulum_simple": ExampleRobot(
        "double_pendulum_description/urdf/double_pendulum_simple.urdf",
        None,
        "double pendulum without meshes, 2 revolute joints (limits unset, [0, 0])",
        (),
        2,
    ),
}


def share_dir() -> Path:
    """The ``share`` folder of the installed example-robot-data (its package directory)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise ArmtrackFileNotFoundError(
            "the example-robot-data package is not installed; pip install example-robot-data"
        ) from exc
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise ArmtrackFileNotFoundError(
            f"example-robot-data is installed but its robots folder is missing under {share}; "
            "reinstall it (pip install --force-reinstall example-robot-data)"
        )
    return share


def robots_dir() -> Path:
    """The installed example-robot-data's ``robots`` folder (the files of :data:`EXAMPLES`)."""
    return share_dir() / "example-robot-data" / "robots"


def package_version() -> str:
    """The installed example-robot-data's version (``"?"`` when its metadata has none)."""
    try:
        return importlib.metadata.version("example-robot-data")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - share_dir() refuses first
        return "?"


def example(name: str) -> ExampleRobot:
    """Registry entry for ``name``; an unknown name gets :func:`unknown_robot_message`."""
    try:
        return EXAMPLES[name]
    except KeyError:
        raise UnknownNameError(unknown_robot_message(name)) from None


def unknown_robot_message(name: str) -> str:
    """Why ``name`` is no robot armtrack knows, the names it knows, and what to do instead: the
    URDF files of the installed example-robot-data whose name contains ``name`` (to give with
    ``--urdf``), or, if it has none, that it does not ship that robot."""
    names = ["paper_arm", *EXAMPLES]
    text = f"unknown robot '{name}'{did_you_mean(name, names)}; armtrack knows {', '.join(names)} (armtrack robots)"
    try:
        robots = robots_dir()
    except ArmtrackFileNotFoundError as exc:
        return f"{text}. {exc}"
    key = name.lower().replace("-", "_")
    files = sorted(p for p in robots.rglob("*.urdf") if key and key in p.stem.lower())
    if files:
        listed = "; ".join(str(p) for p in files[:5]) + (" …" if len(files) > 5 else "")
        return (
            f"{text}. example-robot-data {package_version()} ships {listed}: give one with --urdf PATH "
            f"(and --package-dir {robots.parent.parent} for its meshes), urdf = PATH in [robot], or "
            "Robot.from_urdf(PATH) in Python"
        )
    return (
        f"{text}. The installed example-robot-data {package_version()} ships no file for '{name}' (its robots are "
        f"in {robots}); for any other arm give its URDF with --urdf PATH (urdf = PATH in [robot], "
        "Robot.from_urdf(PATH) in Python)"
    )


def example_paths(name: str) -> tuple[Path, Path | None, Path]:
    """``(urdf, srdf or None, package_dir)`` of an example robot."""
    entry = example(name)
    share = share_dir()
    robots = share / "example-robot-data" / "robots"
    srdf = robots / entry.srdf if entry.srdf and (robots / entry.srdf).is_file() else None
    return robots / entry.urdf, srdf, share
