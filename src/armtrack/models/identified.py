"""An identification folder (written by ``armtrack identify``) read back as a model of the arm.

The folder holds ``identified.urdf`` (the input URDF with every moving link's ``<inertial>``
and every moving joint's ``<dynamics damping friction>`` replaced by the identified values; for
a robot loaded from MJCF, ``identified.xml``, the input MJCF with the bodies' ``<inertial>`` and
the joints' ``damping``, ``frictionloss`` and ``armature`` replaced)
and ``identification.json`` (everything else: the locked joints the identification ran with,
the rotor inertias, which URDF has no element for, and the friction law's velocity scale).
:func:`load_identified` gives

* the controller's :class:`~armtrack.robot.Robot`: ``identified.urdf`` with the same locked
  joints and ``model.armature`` = the identified I_a, so that M(q) is M_URDF(q) + diag(I_a);
* the identified joint friction as a :class:`~armtrack.models.friction.FrictionModel`
  (damping b, Coulomb level f_c, velocity scale v_s), for a feed-forward on q̇_d.

This is where ``[model] identified = "DIR"``, ``armtrack track --model DIR`` and
``armtrack drive --model DIR`` read it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from armtrack.errors import ArmtrackFileNotFoundError, ConfigError
from armtrack.models.friction import FrictionModel

#: the two files of an identification folder
IDENTIFIED_URDF = "identified.urdf"
#: the identified model of a robot loaded from MJCF
IDENTIFIED_MJCF = "identified.xml"
IDENTIFICATION_JSON = "identification.json"
#: the ``format`` entry of identification.json
FORMAT = "armtrack-identification"
#: the largest identification.json read (bytes)
MAX_JSON_BYTES = 16 * 2**20


@dataclass(frozen=True)
class IdentifiedModel:
    """The model an identification folder describes.

    Attributes:
        robot: ``identified.urdf`` (locked as identified) with ``model.armature`` set.
        friction: the identified b, f_c and v_s per joint.
        folder: the identification folder.
        info: the whole of identification.json.
    """

    robot: Any
    friction: FrictionModel
    folder: Path
    info: dict = field(repr=False)

    @property
    def armature(self) -> list[float]:
        """I_a per joint (kg·m²)."""
        return [float(x) for x in self.robot.model.armature]


def read_identification(folder: str | Path) -> dict:
    """``identification.json`` of ``folder``, checked to be armtrack's.

    Raises:
        ArmtrackFileNotFoundError: no such folder, or it lacks identification.json or identified.urdf.
        ConfigError: the JSON is malformed or not an armtrack identification.
    """
    folder = Path(folder).expanduser()
    if not folder.is_dir():
        raise ArmtrackFileNotFoundError(
            f"identification folder not found: {folder} (resolved to {folder.resolve()}); give the --out DIR of "
            "an earlier armtrack identify"
        )
    for name in (IDENTIFICATION_JSON, model_file(folder).name):
        if not (folder / name).is_file():
            raise ArmtrackFileNotFoundError(
                f"{folder} has no {name}; an identification folder holds {IDENTIFIED_URDF} (or {IDENTIFIED_MJCF}) and "
                f"{IDENTIFICATION_JSON} (written by armtrack identify --out DIR)"
            )
    path = folder / IDENTIFICATION_JSON
    if path.stat().st_size > MAX_JSON_BYTES:
        raise ConfigError(f"{path} is larger than {MAX_JSON_BYTES} bytes; it is not an identification file")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc}); re-run armtrack identify to write it again") from None
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise ConfigError(f"{path}: not an armtrack identification (its 'format' is not {FORMAT!r})")
    return info


def load_identified(folder: str | Path) -> IdentifiedModel:
    """The controller's model and friction of an identification folder (see the module).

    Raises:
        ArmtrackFileNotFoundError / ConfigError: as :func:`read_identification`, or entries of
            the wrong size; the URDF loader's own errors for ``identified.urdf``.
    """
    from armtrack.robot import Robot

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
    v_s = info.get("friction_model", {}).get("velocity_scale")
    friction = FrictionModel(tuple(values["damping"]), tuple(values["friction"]), velocity_scale=v_s)
    return IdentifiedModel(robot.with_armature(values["armature"]), friction, folder, info)


def model_file(folder: Path) -> Path:
    """The folder's identified model: ``identified.xml`` when it has one (a robot loaded from MJCF),
    else ``identified.urdf``."""
    mjcf = Path(folder) / IDENTIFIED_MJCF
    return mjcf if mjcf.is_file() else Path(folder) / IDENTIFIED_URDF


def _entry(joints: dict, joint: str, key: str, folder: Path) -> float:
    value = joints.get(joint, {}).get(key) if isinstance(joints.get(joint), dict) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            f"{folder / IDENTIFICATION_JSON}: joints.{joint}.{key} must be a number, got {value!r}; "
            "re-run armtrack identify"
        )
    return float(value)


__all__ = [
    "IDENTIFICATION_JSON",
    "IDENTIFIED_MJCF",
    "IDENTIFIED_URDF",
    "IdentifiedModel",
    "load_identified",
    "read_identification",
]
