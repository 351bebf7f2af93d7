"""An identification folder (written by ``armtrack identify``): its files and their checks.

The folder holds ``identified.urdf`` (the input URDF with every moving link's ``<inertial>``
and every moving joint's ``<dynamics damping friction>`` replaced by the identified values; for
a robot loaded from MJCF, ``identified.xml``, the input MJCF with the bodies' ``<inertial>`` and
the joints' ``damping``, ``frictionloss`` and ``armature`` replaced)
and ``identification.json`` (everything else: the locked joints the identification ran with,
the rotor inertias, which URDF has no element for, and the friction law's velocity scale).
:func:`armtrack.parts.identified.load_identified` reads it back as

* the controller's :class:`~armtrack.robot.Robot`: ``identified.urdf`` with the same locked
  joints and ``model.armature`` = the identified I_a, so that M(q) is M_URDF(q) + diag(I_a);
* the identified joint friction as a :class:`~armtrack.models.friction.FrictionModel`
  (damping b, Coulomb level f_c, velocity scale v_s), for a feed-forward on q̇_d.

This is where ``[model] identified = "DIR"``, ``armtrack track --model DIR`` and
``armtrack drive --model DIR`` read it.
"""

from __future__ import annotations

import json
from pathlib import Path

from armtrack.errors import ArmtrackFileNotFoundError, ConfigError

#: the two files of an identification folder
IDENTIFIED_URDF = "identified.urdf"
#: the identified model of a robot loaded from MJCF
IDENTIFIED_MJCF = "identified.xml"
IDENTIFICATION_JSON = "identification.json"
#: the ``format`` entry of identification.json
FORMAT = "armtrack-identification"
#: the largest identification.json read (bytes)
MAX_JSON_BYTES = 16 * 2**20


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


def model_file(folder: Path) -> Path:
    """The folder's identified model: ``identified.xml`` when it has one (a robot loaded from MJCF),
    else ``identified.urdf``."""
    mjcf = Path(folder) / IDENTIFIED_MJCF
    return mjcf if mjcf.is_file() else Path(folder) / IDENTIFIED_URDF


__all__ = [
    "IDENTIFICATION_JSON",
    "IDENTIFIED_MJCF",
    "IDENTIFIED_URDF",
    "read_identification",
]
