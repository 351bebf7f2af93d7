"""MuJoCo MJCF robots: checks, Pinocchio's parser, and a cross-check against MuJoCo.

:func:`build_mjcf_model` is what :meth:`armtrack.Robot.from_mjcf` calls. It applies the
URDF lint's checks to an MJCF file in two passes:

1. on the XML (standard library, before Pinocchio): the file exists and is XML with a
   ``<mujoco>`` root and a ``<worldbody>``; bodies and joints have unique names; every joint is
   a ``hinge`` (revolute) or ``slide`` (prismatic) — ``free``/``ball`` joints and
   ``<freejoint>`` are refused (armtrack controls fixed-base arms), as is a body with several
   joints; a joint ``range`` has lower ≤ upper; ``<equality>`` constraints that close a loop
   (``connect``, ``weld``) are refused, since armtrack needs a kinematic tree, and joints
   coupled by ``<equality><joint>`` (a gripper's fingers) must be locked; at least one joint
   moves;
2. on the model Pinocchio builds (MJCF defaults, classes and ``inertiafromgeom`` make the XML
   alone an unreliable source of masses): every moving body has a positive mass, every
   inertia tensor is finite, positive semidefinite and satisfies the triangle inequality
   (as MuJoCo requires), position limits have lower ≤ upper.

MJCF states no joint velocity limits, so :attr:`Robot.velocity_limits` is infinite for an
MJCF robot; effort limits come from ``actuatorfrcrange``.

:func:`compare_with_mujoco` evaluates M(q) and the bias forces C(q, q̇) q̇ + G(q) with MuJoCo
(``mj_fullM`` and ``qfrc_bias``) at seeded random states and returns the largest differences
from Pinocchio's; it needs the ``mujoco`` package.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from armtrack.errors import ArmtrackFileNotFoundError, DynamicsLintError, UnsupportedRobotError, URDFParseError

#: MJCF joint types armtrack controls, and the URDF kind each one is
SUPPORTED_JOINTS = {"hinge": "revolute", "slide": "prismatic"}
_UNSUPPORTED_JOINTS = ("free", "ball")
#: <equality> constraints that close a kinematic loop (refused); joint couplings are not loops
_LOOP_CONSTRAINTS = ("connect", "weld", "flex")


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
    """Parse an MJCF file; raise clear errors for a missing file, malformed XML or another format."""
    path = Path(path)
    if not path.is_file():
        raise ArmtrackFileNotFoundError(
            f"MJCF file not found: {path} (resolved to {path.resolve()}); check the path"
            " (CLI: --mjcf PATH; experiment file: [robot] mjcf = \"PATH\", relative to the file)"
        )
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        line, col = exc.position
        raise URDFParseError(
            f"{path} is not well-formed XML (line {line}, column {col}): {exc}; fix the file"
        ) from exc
    if root.tag != "mujoco":
        hint = " (this looks like a URDF: use --urdf / Robot.from_urdf)" if root.tag == "robot" else ""
        raise URDFParseError(f"{path}: the root element is <{root.tag}>, an MJCF file needs <mujoco>{hint}")
    if root.find("worldbody") is None:
        raise URDFParseError(f"{path}: no <worldbody>; an MJCF robot is a tree of <body> elements in <worldbody>")
    return root


def lint_mjcf(path: str | Path) -> list[str]:
    """The XML checks of an MJCF file (see the module docstring). Returns the moving joints' names."""
    path = Path(path)
    root = read_mjcf(path)
    if root.find("include") is not None or root.find(".//include") is not None:
        raise UnsupportedRobotError(
            f"{path}: <include> is not supported; merge the included files into one MJCF file"
        )
    if root.find("freejoint") is not None or root.find(".//freejoint") is not None:
        raise UnsupportedRobotError(
            f"{path}: the model has a <freejoint>; armtrack controls fixed-base arms: remove it so that "
            "the base is welded to the world"
        )
    loops = sorted({c.tag for c in root.iterfind("equality/*") if c.tag in _LOOP_CONSTRAINTS})
    if loops:
        raise UnsupportedRobotError(
            f"{path}: <equality> constraints ({', '.join(loops)}) close kinematic loops; armtrack needs a "
            "kinematic tree: remove them"
        )
    default_type = _default_joint_type(root)
    names: dict[str, list[str]] = {"body": [], "joint": []}
    moving: list[str] = []
    for body in root.find("worldbody").iter("body"):
        names["body"].append(body.get("name", ""))
        joints = body.findall("joint")
        if len(joints) > 1:
            raise UnsupportedRobotError(
                f"{path}: body '{body.get('name', '?')}' has {len(joints)} joints "
                f"{[j.get('name') for j in joints]}; armtrack needs one single-axis joint per body: "
                "split it into a chain of bodies, one joint each"
            )
        for joint in joints:
            moving.append(_check_joint(path, joint, default_type))
            names["joint"].append(moving[-1])
    for kind, found in names.items():
        dup = sorted({n for n in found if n and found.count(n) > 1})
        if dup:
            raise URDFParseError(f"{path}: {kind} names must be unique; {dup} appear more than once")
    if not moving:
        raise UnsupportedRobotError(f"{path}: the model has no hinge or slide joint to control")
    return moving


def coupled_joints(path: str | Path) -> list[tuple[str, ...]]:
    """The joints that ``<equality><joint joint1=… joint2=…>`` couple (e.g. a gripper's fingers)."""
    pairs = []
    for c in read_mjcf(path).iterfind("equality/joint"):
        pairs.append(tuple(n for n in (c.get("joint1"), c.get("joint2")) if n))
    return pairs


def build_mjcf_model(path: str | Path, locked_joints: Iterable[str] = ()) -> pin.Model:
    """Lint ``path``, build its Pinocchio model and check masses, inertias and limits.

    Joints coupled by an ``<equality><joint>`` constraint must be among ``locked_joints``: the
    simulator moves every joint independently.
    """
    path = Path(path)
    lint_mjcf(path)
    locked = set(locked_joints)
    for pair in coupled_joints(path):
        if not set(pair) <= locked:
            flags = " ".join(f"--lock {n}" for n in pair)
            raise UnsupportedRobotError(
                f"{path}: joints {list(pair)} are coupled by an <equality><joint> constraint, which armtrack "
                f"does not simulate; lock them (locked_joints={list(pair)}, CLI: {flags})"
            )
    try:
        model = pin.buildModelFromMJCF(str(path))
    except (RuntimeError, ValueError) as exc:
        raise URDFParseError(f"Pinocchio could not build a model from the MJCF file {path}: {exc}") from exc
    if isinstance(model, tuple):  # some overloads also return the constraint list
        model = model[0]
    check_model(model, path)
    return model


def check_model(model: pin.Model, path: Path) -> None:
    """Masses, inertias and limits of the model Pinocchio built from ``path``."""
    for jid in range(1, model.njoints):
        name = model.names[jid]
        inertia = model.inertias[jid]
        body = np.asarray(inertia.inertia, dtype=float)
        if not (np.isfinite(inertia.mass) and np.all(np.isfinite(body))):
            raise DynamicsLintError(f"{path}: the body moved by joint '{name}' has a non-finite mass or inertia")
        if inertia.mass <= 0:
            raise DynamicsLintError(
                f"{path}: the body moved by joint '{name}' has mass {inertia.mass} kg, so the mass matrix would "
                "be singular; give it an <inertial> with its mass and inertia (or geoms with a density), or "
                "lock the joint"
            )
        eig = np.linalg.eigvalsh(0.5 * (body + body.T))
        if eig.min() < -1e-12 * max(1.0, float(np.abs(eig).max())):
            raise DynamicsLintError(
                f"{path}: the body moved by joint '{name}' has an inertia tensor that is not positive "
                f"semidefinite (eigenvalues {np.round(eig, 9).tolist()} kg·m²); check its <inertial>"
            )
        principal = np.sort(eig)
        if principal[0] + principal[1] < principal[2] * (1 - 1e-9) - 1e-12:
            raise DynamicsLintError(
                f"{path}: the body moved by joint '{name}' has principal moments {np.round(principal, 9).tolist()} "
                "kg·m², which violate the triangle inequality (A + B ≥ C) that every rigid body satisfies; "
                "check its <inertial>"
            )
        joint = model.joints[jid]
        lo, hi = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
        if lo > hi:
            raise URDFParseError(f"{path}: joint '{name}' has range [{lo}, {hi}] with lower > upper; swap them")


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


def _default_joint_type(root: ET.Element) -> str:
    """The joint type of the top-level ``<default><joint type=...>`` (MuJoCo's default: hinge)."""
    joint = root.find("default/joint")
    return joint.get("type", "hinge") if joint is not None else "hinge"


def _check_joint(path: Path, joint: ET.Element, default_type: str) -> str:
    name = joint.get("name")
    if not name:
        raise URDFParseError(f"{path}: a <joint> has no name attribute; name every joint (armtrack reports by name)")
    kind = joint.get("type", default_type)
    if kind in _UNSUPPORTED_JOINTS:
        raise UnsupportedRobotError(
            f"{path}: joint '{name}' is of type '{kind}'; armtrack controls fixed-base arms of single-axis "
            f"joints ({', '.join(SUPPORTED_JOINTS)}): remove it or replace it by hinge joints"
        )
    if kind not in SUPPORTED_JOINTS:
        raise URDFParseError(f"{path}: joint '{name}' has unknown type '{kind}'")
    text = joint.get("range")
    if text is not None:
        try:
            lower, upper = (float(x) for x in text.split())
        except ValueError:
            raise URDFParseError(f"{path}: joint '{name}' has range={text!r}; give two numbers 'lower upper'") from None
        if not (np.isfinite(lower) and np.isfinite(upper)):
            raise URDFParseError(f"{path}: joint '{name}' has a non-finite range {text!r}")
        if lower > upper:
            raise URDFParseError(f"{path}: joint '{name}' has range lower {lower} > upper {upper}; swap them")
    return name


__all__ = [
    "SUPPORTED_JOINTS",
    "MujocoComparison",
    "build_mjcf_model",
    "check_model",
    "compare_with_mujoco",
    "coupled_joints",
    "lint_mjcf",
    "paper_arm_mjcf",
    "read_mjcf",
]
