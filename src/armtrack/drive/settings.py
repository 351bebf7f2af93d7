"""A drive's experiment file, every setting checked before anything connects or moves.

The file is an ``armtrack run`` experiment without ``[robot]`` (the robot brings its model),
plus a ``[drive]`` table: the safety limits (:class:`~armtrack.drive.safety.SafetyLimits`) and
the friction feedforward (:class:`~armtrack.drive.franka.FrictionFeedforward`). Refused here,
with the file, the key, the value and the fix: a section that is not a table
(``simulation = 5``), an unknown section or key, ``[plant]``, ``[sensor]`` or ``[actuator]``
(the robot's own arm, encoders and drives act), ``[simulation] mode`` other than sampled,
``[output] dir`` that is not a string, a ``[drive]`` value of the wrong type
(``friction_velocity_scale = "fast"``, ``friction_feedforward = 5``) or range, and a
``friction_feedforward`` without one value per joint of a Franka arm (:data:`FRANKA_JOINTS`).
The rest of the experiment (reference, gains, initial state, the ``[controller]`` and
``[observer]`` built by the registry) is checked on the robot's model once connected, before
the first motion (:func:`armtrack.drive.franka.prepare`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import armtrack._validation as _validation
from armtrack._validation import did_you_mean
from armtrack.drive.safety import SafetyLimits
from armtrack.errors import ConfigError
from armtrack.experiment.schema import SECTIONS, TOP_LEVEL_KEYS
from armtrack.io.toml import read_toml

#: moving joints of a Franka arm (FR3, Panda); the model the robot reports is checked to have them
FRANKA_JOINTS = 7
#: the keys of [drive] that are not safety limits
FRICTION_KEYS = ("friction_feedforward", "friction_velocity_scale")
DEFAULT_OUT = Path("armtrack-out/drive")


@dataclass(frozen=True)
class DriveFile:
    """A checked drive file: its ``tables`` (without ``[drive]``), the safety ``limits``, the
    friction feedforward f_c ``(7,)`` in N·m (empty: off) with its velocity scale ε in rad/s,
    and the output folder the file names (None: the default)."""

    path: Path
    tables: dict[str, Any]
    limits: SafetyLimits
    coulomb: tuple[float, ...] = ()
    velocity_scale: float = 0.01
    out_dir: Path | None = None
    figure_format: str = field(default="png")
    #: whether the file sets friction_velocity_scale (with an identified model: the feedforward's ε)
    velocity_scale_given: bool = False


#: the sections that describe a simulated loop's plant and stages, which a robot brings itself
SIMULATED = ("plant", "sensor", "actuator")


def read_drive_file(path: str | Path) -> DriveFile:
    """Read and check a drive's experiment file (module docstring); nothing connects.

    Raises:
        ArmtrackFileNotFoundError: no such file.
        ConfigError: any of the refusals of the module docstring.
    """
    path = Path(path).expanduser()
    data = read_toml(path, "experiment file")
    where = path.name
    if "robot" in data:
        raise ConfigError(f"{where}: remove [robot]: armtrack drive builds its model from the URDF the robot reports")
    simulated = [f"[{k}]" for k in SIMULATED if k in data]
    if simulated:
        raise ConfigError(
            f"{where}: remove {', '.join(simulated)}: on a robot the arm, its encoders and its drives are real "
            "(the drive's own limits are the [drive] table's)"
        )
    known = (*SECTIONS, "drive")
    for key, value in data.items():
        if key in TOP_LEVEL_KEYS:
            continue
        if key not in known:
            raise ConfigError(
                f"{where}: unknown section [{key}]{did_you_mean(key, known)}; a drive file has {', '.join(known)}"
            )
        if not isinstance(value, Mapping):
            raise ConfigError(
                f"{where}: [{key}] must be a table of keys, got {type(value).__name__} {_validation.short(value)}; "
                f"write it as a [{key}] section"
            )
    mode = data.get("simulation", {}).get("mode", "sampled")
    if mode != "sampled":
        raise ConfigError(f"{where}: [simulation] mode = {mode!r}; a drive is a sampled loop, use 'sampled'")
    table = dict(data.pop("drive", {}))
    friction = {key: table.pop(key) for key in FRICTION_KEYS if key in table}
    try:
        limits = SafetyLimits.from_table(table)
        coulomb, scale = _friction(friction)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    output = data.get("output", {})
    out_dir = output.get("dir")
    if out_dir is not None and not isinstance(out_dir, str):
        raise ConfigError(
            f"{where}: [output] dir must be a string (a folder, relative to the file), got "
            f"{type(out_dir).__name__} {_validation.short(out_dir)}"
        )
    fmt = output.get("format", "png")
    return DriveFile(
        path=path,
        tables=data,
        limits=limits,
        coulomb=coulomb,
        velocity_scale=scale,
        out_dir=None if out_dir is None else path.parent / out_dir,
        figure_format=fmt if isinstance(fmt, str) else "png",
        velocity_scale_given="friction_velocity_scale" in friction,
    )


def _friction(table: Mapping[str, Any]) -> tuple[tuple[float, ...], float]:
    """``friction_feedforward`` (a list of 7 numbers ≥ 0, N·m) and ``friction_velocity_scale``
    (a number > 0, rad/s) of the [drive] table."""
    values = table.get("friction_feedforward", [])
    if not isinstance(values, list) or _validation.is_bool(values):
        raise ConfigError(
            f"[drive] friction_feedforward must be a list of {FRANKA_JOINTS} numbers (N·m, one per joint), got "
            f"{type(values).__name__} {_validation.short(values)}; remove it to drive without friction feedforward"
        )
    if values and len(values) != FRANKA_JOINTS:
        raise ConfigError(
            f"[drive] friction_feedforward has {len(values)} values; a Franka arm has {FRANKA_JOINTS} joints: "
            "give one value per joint (N·m)"
        )
    what = "a friction torque in N·m"
    coulomb = tuple(_validation.real(v, f"[drive] friction_feedforward[{k}]", what) for k, v in enumerate(values))
    if any(c < 0 for c in coulomb):
        raise ConfigError(f"[drive] friction_feedforward must be ≥ 0 (N·m), got {list(coulomb)}")
    scale = _validation.real(
        table.get("friction_velocity_scale", 0.01), "[drive] friction_velocity_scale", "a speed in rad/s"
    )
    if not scale > 0:
        raise ConfigError(f"[drive] friction_velocity_scale must be positive (rad/s), got {scale:g}")
    return coulomb, scale


__all__ = ["DEFAULT_OUT", "FRANKA_JOINTS", "FRICTION_KEYS", "DriveFile", "read_drive_file"]
