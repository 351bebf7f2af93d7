"""The controller's model from an identification folder (written by ``armtrack identify``).

:func:`load_identified` reads the folder (its files and checks: :mod:`armtrack.models.identified`)
and gives

* the controller's :class:`~armtrack.robot.Robot`: ``identified.urdf`` (or ``identified.xml``)
  with the same locked joints and ``model.armature`` = the identified I_a, so that M(q) is
  M_file(q) + diag(I_a);
* the identified joint friction as a :class:`~armtrack.models.friction.FrictionModel`
  (damping b, Coulomb level f_c, and the law's velocity scale v_s, lead T and shape σ; T = 0 and
  tanh for files written before they were identified), for a feed-forward on q̇_d, q̈_d.

This is where ``[model] identified = "DIR"``, ``armtrack track --model DIR`` and
``armtrack drive --model DIR`` read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from armtrack.errors import ConfigError
from armtrack.models.friction import FrictionModel
from armtrack.models.identified import IDENTIFICATION_JSON, IDENTIFIED_MJCF, model_file, read_identification
from armtrack.robot import Robot


@dataclass(frozen=True)
class IdentifiedModel:
    """The model an identification folder describes.

    Attributes:
        robot: ``identified.urdf`` (locked as identified) with ``model.armature`` set.
        friction: the identified b, f_c and v_s per joint.
        folder: the identification folder.
        info: the whole of identification.json.
    """

    robot: Robot
    friction: FrictionModel
    folder: Path
    info: dict = field(repr=False)

    @property
    def armature(self) -> list[float]:
        """I_a per joint (kg·m²)."""
        return [float(x) for x in self.robot.model.armature]


def load_identified(folder: str | Path) -> IdentifiedModel:
    """The controller's model and friction of an identification folder (see the module).

    Raises:
        ArmtrackFileNotFoundError / ConfigError: as :func:`read_identification`, or entries of
            the wrong size; the URDF loader's own errors for ``identified.urdf``.
    """
    folder = Path(folder).expanduser()
    info = read_identification(folder)
    robot_info, joints = info.get("robot", {}), info.get("joints", {})
    names = robot_info.get("joint_names")
    locked = robot_info.get("locked", {})
    if not isinstance(names, list) or not isinstance(locked, dict) or not isinstance(joints, dict):
        raise ConfigError(
            f"{folder / IDENTIFICATION_JSON}: 'robot' needs 'joint_names' (a list) and 'locked' (a table)"
        )
    path = model_file(folder)
    load = Robot.from_mjcf if path.name == IDENTIFIED_MJCF else Robot.from_urdf
    robot = load(path, locked_joints=locked, name=robot_info.get("name"))
    if list(robot.joint_names) != names:
        raise ConfigError(
            f"{folder}: {path.name} moves {list(robot.joint_names)} but {IDENTIFICATION_JSON} lists {names}; "
            "the two files come from different identifications"
        )
    values = {key: [_entry(joints, j, key, folder) for j in names] for key in ("damping", "friction", "armature")}
    law = info.get("friction_model", {})
    friction = FrictionModel(tuple(values["damping"]), tuple(values["friction"]), law.get("velocity_scale"),
                             lead=law.get("lead", 0.0), shape=law.get("shape", "tanh"))  # fmt: skip
    return IdentifiedModel(robot.with_armature(values["armature"]), friction, folder, info)


def _entry(joints: dict, joint: str, key: str, folder: Path) -> float:
    value = joints.get(joint, {}).get(key) if isinstance(joints.get(joint), dict) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            f"{folder / IDENTIFICATION_JSON}: joints.{joint}.{key} must be a number, got {value!r}; "
            "re-run armtrack identify"
        )
    return float(value)


__all__ = ["IdentifiedModel", "load_identified"]
