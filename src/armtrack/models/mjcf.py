"""MuJoCo MJCF robots: checks, Pinocchio's parser, and a cross-check against MuJoCo.

:func:`build_mjcf_model` is what :meth:`armtrack.Robot.from_mjcf` calls. It holds an MJCF file
to the URDF's standard, in three passes:

1. on the text, before any parser (:mod:`~armtrack.models.mjcf_source`): size, encoding, no
   DTD, nesting depth (Pinocchio's parser crashes on deep files), and the joints counted so that
   a model whose Pinocchio workspace would not fit in memory is refused before the parser builds
   one (:func:`~armtrack.models.capacity.check_model_fits`);
2. on the XML (:mod:`~armtrack.models.mjcf_policy`, :mod:`~armtrack.models.mjcf_values`): every
   element and attribute known to MuJoCo and either modelled by armtrack or refused with the
   reason (springs, gravity compensation, fluid forces, tendons …); every number armtrack reads
   well-formed and physical (finite, the right count, no zero quaternion or axis, no negative
   mass); bodies and joints named uniquely; every joint a ``hinge`` (revolute) or ``slide``
   (prismatic), one per body — ``free``/``ball`` joints and ``<freejoint>`` are refused
   (armtrack controls fixed-base arms); ``<equality>`` constraints that close a loop
   (``connect``, ``weld``, ``flex``) are refused, since armtrack needs a kinematic tree, and
   joints coupled by ``<equality><joint>`` (a gripper's fingers) must be locked; at least one
   joint moves;
3. on the model Pinocchio builds from that same text: where Pinocchio's reading differs from
   MuJoCo's meaning of the file, armtrack's reading is applied (:func:`honour`: gravity from
   ``<option gravity>`` or ``<flag gravity="disable">``, which Pinocchio ignores; position limits
   with MuJoCo's ``limited`` rules, which Pinocchio ignores, and a slide's range in metres, which
   Pinocchio converts as an angle under ``angle="degree"``; effort limits); then the joints,
   their kinds, axes, damping, armature and friction loss and the bodies' masses are compared
   with the text (:func:`verify`) and every moving body must have a positive mass and a finite,
   positive semidefinite inertia satisfying the triangle inequality (:func:`check_model`).

MJCF states no joint velocity limits, so :attr:`Robot.velocity_limits` is infinite for an
MJCF robot; effort limits come from ``actuatorfrcrange``.

:func:`compare_with_mujoco` evaluates M(q) and the bias forces C(q, q̇) q̇ + G(q) with MuJoCo
(``mj_fullM`` and ``qfrc_bias``) at seeded random states and returns the largest differences
from Pinocchio's; it needs the ``mujoco`` package.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from armtrack.errors import (
    ArmtrackFileNotFoundError,
    UnsupportedRobotError,
    URDFParseError,
)
from armtrack.models._capture import captured_stderr
from armtrack.models.mjcf_policy import check_geom_inertia, check_one_arm, check_policy
from armtrack.models.mjcf_source import MjcfSource, read_mjcf_source
from armtrack.models.mjcf_values import bodies, default_classes, expected_gravity, expected_joints
from armtrack.models.mjcf_verify import check_model, expected_masses, honour, verify

#: MJCF joint types armtrack controls, and the URDF kind each one is
SUPPORTED_JOINTS = {"hinge": "revolute", "slide": "prismatic"}
_UNSUPPORTED_JOINTS = ("free", "ball")
#: <equality> constraints that close a kinematic loop or couple through a tendon (refused)
_LOOP_CONSTRAINTS = ("connect", "weld", "flex", "flexstrain", "tendon", "distance")


#: the file name of the paper's arm in MJCF, beside two_link_arm.urdf
PAPER_MJCF_NAME = "two_link_arm.xml"


def paper_arm_mjcf() -> Path:
    """Path of the paper's two-link arm as MJCF (``armtrack/_urdf`` in a wheel, ``urdf/`` in a checkout)."""
    here = Path(__file__).resolve().parent.parent
    for candidate in (here / "_urdf" / PAPER_MJCF_NAME, here.parent.parent / "urdf" / PAPER_MJCF_NAME):
        if candidate.is_file():
            return candidate
    raise ArmtrackFileNotFoundError(f"{PAPER_MJCF_NAME} is missing from the armtrack installation; reinstall armtrack")


def read_mjcf(path: str | Path) -> ET.Element:
    """Parse an MJCF file (:func:`~armtrack.models.mjcf_source.read_mjcf_source`); the ``<mujoco>`` element."""
    return read_mjcf_source(path).root


def lint_mjcf(path: str | Path | MjcfSource) -> list[str]:
    """The XML checks of an MJCF file (pass 2 of the module docstring). Returns the moving joints' names."""
    source = path if isinstance(path, MjcfSource) else read_mjcf_source(path)
    path, root = source.path, source.root
    check_policy(root, path)
    loops = sorted({c.tag for c in root.iterfind("equality/*") if c.tag in _LOOP_CONSTRAINTS})
    if loops:
        raise UnsupportedRobotError(
            f"{path}: <equality> constraints ({', '.join(loops)}) close kinematic loops; armtrack needs a "
            "kinematic tree: remove them"
        )
    classes = default_classes(root, path)
    check_one_arm(root, path)
    names: dict[str, list[str]] = {"body": [], "joint": []}
    moving: list[str] = []
    for info in bodies(root, classes, path):
        body = info.element
        names["body"].append(body.get("name", ""))
        if len(info.joints) > 1:
            raise UnsupportedRobotError(
                f"{path}: body '{body.get('name', '?')}' has {len(info.joints)} joints "
                f"{[j.get('name') for j in info.joints]}; armtrack needs one single-axis joint per body: "
                "split it into a chain of bodies, one joint each"
            )
        for joint in info.joints:
            moving.append(_check_joint(path, joint))
            names["joint"].append(moving[-1])
    for kind, found in names.items():
        dup = sorted(n for n, count in Counter(found).items() if n and count > 1)
        if dup:
            raise URDFParseError(f"{path}: {kind} names must be unique; {dup} appear more than once")
    if not moving:
        raise UnsupportedRobotError(f"{path}: the model has no hinge or slide joint to control")
    check_geom_inertia(root, classes, path)
    return moving


def coupled_joints(path: str | Path | MjcfSource) -> list[tuple[str, ...]]:
    """The joints that ``<equality><joint joint1=… joint2=…>`` couple (e.g. a gripper's fingers)."""
    root = path.root if isinstance(path, MjcfSource) else read_mjcf(path)
    pairs = []
    for c in root.iterfind("equality/joint"):
        pairs.append(tuple(n for n in (c.get("joint1"), c.get("joint2")) if n))
    return pairs


def build_mjcf_model(path: str | Path, locked_joints: Iterable[str] = ()) -> pin.Model:
    """Check ``path``, build its Pinocchio model, honour and verify it (see the module docstring).

    Joints coupled by an ``<equality><joint>`` constraint must be among ``locked_joints``: the
    simulator moves every joint independently.
    """
    source = read_mjcf_source(path)  # refuses, among others, a file whose model would not fit in memory
    path = source.path
    lint_mjcf(source)
    locked = set(locked_joints)
    for pair in coupled_joints(source):
        if not set(pair) <= locked:
            flags = " ".join(f"--lock {n}" for n in pair)
            raise UnsupportedRobotError(
                f"{path}: joints {list(pair)} are coupled by an <equality><joint> constraint, which armtrack "
                f"does not simulate; lock them (locked_joints={list(pair)}, CLI: {flags})"
            )
    model = _parse(source)
    classes = default_classes(source.root, path)
    joints = expected_joints(source.root, classes, path)
    honour(model, joints, expected_gravity(source.root))
    verify(model, joints, expected_masses(source, classes), path)
    check_model(model, path)
    return model


def _parse(source: MjcfSource) -> pin.Model:
    """Pinocchio's model of exactly the text that was checked (written to a private file: the
    parser takes a file name only), its C++ messages captured."""
    with tempfile.TemporaryDirectory(prefix="armtrack-mjcf-") as folder:
        copy = Path(folder) / source.path.name
        copy.write_text(source.text, encoding="utf-8")
        with captured_stderr() as messages:
            try:
                model = pin.buildModelFromMJCF(str(copy))
            except (RuntimeError, ValueError) as exc:
                error: Exception | None = exc
            else:
                error = None
    if error is not None:
        said = " | ".join(messages[:4]) or str(error)
        raise URDFParseError(f"Pinocchio could not build a model from the MJCF file {source.path}: {said}") from None
    return model[0] if isinstance(model, tuple) else model  # some overloads also return constraints


@dataclass(frozen=True)
class MujocoComparison:
    """Largest differences between MuJoCo and Pinocchio over the sampled states.

    Attributes:
        states: how many random (q, q̇) were compared.
        mass_matrix: max |M_mujoco − M_pinocchio| (kg·m²).
        bias: max |(C q̇ + G)_mujoco − (C q̇ + G)_pinocchio| (N·m).
        scale: max |M| and |C q̇ + G| seen, for a relative reading.
    """

    states: int
    mass_matrix: float
    bias: float
    scale: float


def compare_with_mujoco(robot, path: str | Path, *, states: int = 20, seed: int = 0) -> MujocoComparison:
    """Compare ``robot``'s M(q) and C(q, q̇)q̇ + G(q) with MuJoCo's for the MJCF file ``path``.

    Joints are matched by name; ``robot`` must have no locked joints. States: q uniform inside
    the limits, q̇ standard normal (rad/s), seeded.

    Raises:
        ArmtrackFileNotFoundError: the ``mujoco`` package is not installed.
        UnsupportedRobotError: the joints of the two models differ.
    """
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - mujoco is in the test extra
        raise ArmtrackFileNotFoundError("compare_with_mujoco needs MuJoCo: pip install mujoco") from exc
    mj = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(mj)
    names = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(mj.njnt)]
    if sorted(names) != sorted(robot.joint_names) or mj.nv != robot.nv:
        raise UnsupportedRobotError(
            f"MuJoCo's joints {names} differ from the robot's {list(robot.joint_names)}; compare an unlocked robot"
        )
    order = [int(mj.jnt_dofadr[names.index(n)]) for n in robot.joint_names]  # robot index -> MuJoCo dof
    qadr = [int(mj.jnt_qposadr[names.index(n)]) for n in robot.joint_names]
    rng = np.random.default_rng(seed)
    lo, hi = robot.position_limits
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    worst_m = worst_b = scale = 0.0
    full = np.zeros((mj.nv, mj.nv))
    for _ in range(states):
        theta, v = rng.uniform(lo, hi), rng.normal(size=robot.nv)
        data.qpos[qadr], data.qvel[order] = theta, v
        mujoco.mj_forward(mj, data)
        _full_mass_matrix(mujoco, mj, data, full)
        m_mj, b_mj = full[np.ix_(order, order)], data.qfrc_bias[order]
        q = robot.to_configuration(theta)
        m_pin = robot.mass_matrix(q)
        b_pin = robot.coriolis_matrix(q, v) @ v + robot.gravity(q)
        worst_m = max(worst_m, float(np.abs(m_mj - m_pin).max()))
        worst_b = max(worst_b, float(np.abs(b_mj - b_pin).max()))
        scale = max(scale, float(np.abs(m_pin).max()), float(np.abs(b_pin).max()))
    return MujocoComparison(states, worst_m, worst_b, scale)


# ---------------------------------------------------------------------- helpers
def _full_mass_matrix(mujoco, mj, data, out: np.ndarray) -> None:
    """Dense M(q) into ``out``: ``mj_fullM(m, d, dst)`` (MuJoCo ≥ 3.3) or ``mj_fullM(m, dst, qM)``."""
    try:
        mujoco.mj_fullM(mj, data, out)
    except TypeError:  # pragma: no cover - older MuJoCo
        mujoco.mj_fullM(mj, out, data.qM)


def _check_joint(path: Path, joint: dict[str, str]) -> str:
    """A joint's name and type (its attributes with the defaults applied)."""
    name = joint.get("name")
    if not name:
        raise URDFParseError(f"{path}: a <joint> has no name attribute; name every joint (armtrack reports by name)")
    kind = joint.get("type", "hinge")
    if kind in _UNSUPPORTED_JOINTS:
        raise UnsupportedRobotError(
            f"{path}: joint '{name}' is of type '{kind}'; armtrack controls fixed-base arms of single-axis "
            f"joints ({', '.join(SUPPORTED_JOINTS)}): remove it or replace it by hinge joints"
        )
    if kind not in SUPPORTED_JOINTS:
        raise URDFParseError(f"{path}: joint '{name}' has unknown type '{kind}'; MJCF's are hinge, slide, ball, free")
    return name


__all__ = [
    "SUPPORTED_JOINTS",
    "MujocoComparison",
    "build_mjcf_model",
    "check_model",
    "compare_with_mujoco",
    "coupled_joints",
    "honour",
    "lint_mjcf",
    "paper_arm_mjcf",
    "read_mjcf",
    "verify",
]
