"""Reading an experiment: a TOML file or its tables (:func:`load_experiment`,
:func:`experiment_from_dict`) and the ``[robot]`` table (:func:`load_robot`), every key checked
(unknown names with the closest valid one, types, paths relative to the file).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import armtrack._validation as _validation
from armtrack._validation import did_you_mean, number
from armtrack.errors import (
    ArmtrackError,
    ArmtrackFileNotFoundError,
    ConfigError,
    DivergenceError,
    UnknownNameError,
)
from armtrack.experiment.schema import (
    FIGURE_FORMATS,
    GAIN_NAMES,
    PAPER_ARM,
    ROBOT_NAMES,
    SECTIONS,
    TOP_LEVEL_KEYS,
    Experiment,
)
from armtrack.io.toml import MAX_TOML_BYTES, read_toml
from armtrack.models.examples import EXAMPLES, unknown_robot_message
from armtrack.parts.build import SECTION_NAMES, Components
from armtrack.robot import Robot
from armtrack.simulation import MODES
from armtrack.trajectories.spec import (
    FAMILIES,
    build_trajectory,
)

_log = logging.getLogger(__name__)

#: the largest experiment file read (bytes)
MAX_EXPERIMENT_BYTES = MAX_TOML_BYTES


def parse_gains(text: str) -> dict[str, str]:
    """``"Lambda1=2,K1=mdiag:30,L_d=30"`` → ``{"Lambda1": "2", "K1": "mdiag:30", "L_d": "30"}``.

    Each value is read later by :func:`resolve_gain` (one number, ``"a;b;…"`` per joint, or
    ``"mdiag:s"`` for K1).

    Raises:
        ConfigError: a pair without ``=``, an unknown or repeated gain name.
    """
    gains: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in str(text).split(","))):
        name, eq, value = (s.strip() for s in item.partition("="))
        if not eq or not value:
            raise ConfigError(f"--gains: '{item}' is not NAME=VALUE; write e.g. 'Lambda1=2,K1=mdiag:30,L_d=30'")
        if name not in GAIN_NAMES:
            raise ConfigError(
                f"unknown gain '{name}'{did_you_mean(name, GAIN_NAMES)}; valid gains: {', '.join(GAIN_NAMES)}"
            )
        if name in gains:
            raise ConfigError(f"--gains: gain '{name}' is given twice")
        gains[name] = value
    return gains


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file (TOML; see the module docstring).

    Raises:
        ArmtrackFileNotFoundError: the file, a URDF or a CSV it names does not exist.
        ConfigError: invalid TOML, an unknown section or key (the closest valid name is
            suggested), a value of the wrong type, or any check of :class:`Experiment`.
        UnknownNameError: an unknown robot, joint or trajectory family.
    """
    path = Path(path).expanduser()
    data = read_toml(path, "experiment file", max_bytes=MAX_EXPERIMENT_BYTES)
    try:
        return experiment_from_dict(data, base_dir=path.parent, source=str(path))
    except DivergenceError:  # pragma: no cover - nothing is simulated while loading
        raise
    except ArmtrackError as exc:  # the same error, its message prefixed with the file name
        raise _validation.with_context(exc, path.name) from exc


def experiment_from_dict(data: Mapping[str, Any], *, base_dir: str | Path = ".", source: str = "python") -> Experiment:
    """An :class:`Experiment` from the tables of an experiment file (as ``tomllib`` reads them).

    Relative paths (URDF, SRDF, package_dirs, CSV, output dir) are taken relative to
    ``base_dir``. Raises as :func:`load_experiment`.
    """
    base = Path(base_dir)
    _check_sections(data)
    robot = load_robot(data["robot"], base)
    family, params, trajectory = _trajectory(data["trajectory"], robot, base)
    components = Components(**{name: data.get(name, {}) for name in SECTION_NAMES})
    identified = components.identified(robot, base)
    output = dict(data.get("output", {}))
    _check_keys(output, SECTIONS["output"], "[output]")
    out_dir = _get(output, "dir", str, "a string (a folder)", "[output]")
    figure_format = _get(output, "format", str, f"a string ({', '.join(FIGURE_FORMATS)})", "[output]", "png")
    return Experiment(
        robot=robot,
        trajectory=trajectory,
        gains=_gains(data.get("gains", {})),
        **_initial_state(data.get("initial_state", {})),
        **_simulation(data.get("simulation", {})),
        out_dir=None if out_dir is None else _relative(out_dir, base),
        description=_get(data, "description", str, "a string", "top level", ""),
        figure_format=figure_format,
        source=source,
        trajectory_spec={"family": family, **params},
        components=components,
        model=_model(components, identified, robot, base),
        model_friction=None if identified is None else identified.friction,
    )


def _model(components: Components, identified: Any, robot: Robot, base: Path) -> Robot | None:
    """The controller's robot of ``[model]``: the identified one, another robot, or None (the plant's)."""
    if identified is not None:
        return identified.robot
    return components.build_model(robot, load_robot, base) if components.model else None


def _check_sections(data: Mapping[str, Any]) -> None:
    """Only known sections and top-level keys; tables where tables belong; [robot] and [trajectory] present."""
    for key, value in data.items():
        if key not in SECTIONS and key not in TOP_LEVEL_KEYS:
            kind, name = ("section", f"[{key}]") if isinstance(value, Mapping) else ("key", f"'{key}'")
            raise ConfigError(
                f"top level of the file: unknown {kind} {name}{did_you_mean(key, (*SECTIONS, *TOP_LEVEL_KEYS))}; "
                f"valid sections: {', '.join(SECTIONS)}; top-level keys: {', '.join(TOP_LEVEL_KEYS)}"
            )
    for name in SECTIONS:
        if name in data and not isinstance(data[name], Mapping):
            raise ConfigError(f"[{name}] must be a table, got {type(data[name]).__name__} {data[name]!r}")
    for name in ("robot", "trajectory"):
        if name not in data:
            raise ConfigError(f"the experiment needs a [{name}] section; sections: {', '.join(SECTIONS)}")


def _trajectory(table: Mapping[str, Any], robot: Robot, base: Path) -> tuple[str, dict[str, Any], Any]:
    """``(family, its keys, the Trajectory)`` of the [trajectory] table."""
    traj = dict(table)
    family = _get(traj, "family", str, f"a string (one of {', '.join(FAMILIES)})", "[trajectory]")
    if family is None:
        raise ConfigError(f"[trajectory] needs 'family', one of {', '.join(FAMILIES)}")
    params = {k: v for k, v in traj.items() if k != "family"}
    return family, params, build_trajectory(family, params, robot, base_dir=base)


def _gains(table: Mapping[str, Any]) -> dict[str, Any]:
    gains = dict(table)
    _check_keys(gains, GAIN_NAMES, "[gains]")
    for name, value in gains.items():
        _check_gain_type(name, value)
    return gains


def _initial_state(table: Mapping[str, Any]) -> dict[str, Any]:
    """``q0``, ``v0``, ``q_hat0`` of the [initial_state] table, with their defaults."""
    init = dict(table)
    _check_keys(init, SECTIONS["initial_state"], "[initial_state]")
    for key, value in init.items():
        if isinstance(value, bool) or not isinstance(value, (str, int, float, list)):
            raise ConfigError(
                f"[initial_state] {key}: expected a string ('reference', 'offset:0.1', …) or a list of joint "
                f"coordinates, got {type(value).__name__} {value!r}"
            )
    return {"q0": init.get("q0", "reference"), "v0": init.get("v0", "zero"), "q_hat0": init.get("q_hat0", "q0")}


def _simulation(table: Mapping[str, Any]) -> dict[str, Any]:
    """The [simulation] settings, type-checked, with their defaults."""
    sim, where = dict(table), "[simulation]"
    _check_keys(sim, SECTIONS["simulation"], where)
    return {
        "mode": _get(sim, "mode", str, f"a string ({' or '.join(MODES)})", where, "continuous"),
        "rate": _get(sim, "rate", float, "a number (Hz)", where, 1000.0),
        "t_final": _get(sim, "t_final", float, "a number (s)", where, 10.0),
        "settle_time": _get(sim, "settle_time", float, "a number (s)", where),
        "discretization": _get(sim, "discretization", str, "a string", where, "euler"),
        "substeps": sim.get("substeps", 1),  # a whole number ≥ 1, checked by Experiment
    }


def load_robot(table: Mapping[str, Any], base_dir: str | Path = ".") -> Robot:
    """The robot of a ``[robot]`` table: ``example`` (a name of :data:`ROBOT_NAMES`), ``urdf``
    or ``mjcf``.

    Keys: ``urdf``/``mjcf``/``srdf`` (paths), ``package_dirs`` (list of folders for
    ``package://`` meshes), ``lock`` (list of joint names held at 0, or a table name → value
    in rad/m), ``keep`` (joints of a named robot's usual locks to keep moving), ``name``. A
    named robot's usual locks (e.g. the Panda's fingers) are applied unless kept, and a note
    (logger ``armtrack.experiment``) says so.
    """
    base = Path(base_dir)
    _check_keys(table, SECTIONS["robot"], "[robot]")
    example = _get(table, "example", str, "a string (a robot name)", "[robot]")
    urdf = _get(table, "urdf", str, "a string (a path)", "[robot]")
    mjcf = _get(table, "mjcf", str, "a string (a path)", "[robot]")
    if sum(x is not None for x in (example, urdf, mjcf)) != 1:
        raise ConfigError(
            "[robot] needs exactly one of 'example' (one of " + ", ".join(ROBOT_NAMES) + "), 'urdf' (a path) "
            "or 'mjcf' (a path) (CLI: --robot, --urdf, --mjcf)"
        )
    lock = _lock_table(table.get("lock", []))
    keep = table.get("keep", [])
    if not isinstance(keep, list) or not all(isinstance(k, str) for k in keep):
        raise ConfigError(f"[robot] keep: expected a list of joint names, got {keep!r}")
    if keep and example is None:
        raise ConfigError("[robot] keep (CLI: --keep) applies to a named robot's usual locks (example = ...)")
    if mjcf is not None:
        for key in ("srdf", "package_dirs"):
            if key in table:
                raise ConfigError(f"[robot] '{key}' applies to urdf = ...; an MJCF robot needs no {key}")
        name = _get(table, "name", str, "a string", "[robot]")
        return Robot.from_mjcf(_relative(mjcf, base), locked_joints=lock, name=name)
    if example is not None:
        for key in ("srdf", "package_dirs", "name"):
            if key in table:
                raise ConfigError(f"[robot] '{key}' applies to urdf = ...; an example robot brings its own")
        if example == PAPER_ARM:
            if lock:
                raise ConfigError(f"[robot] the {PAPER_ARM} has only two joints; it cannot lock any")
            return Robot.paper_arm()
        if example not in EXAMPLES:
            raise UnknownNameError(unknown_robot_message(example))
        return Robot.from_example(example, locked_joints=_usual_locks(example, lock, keep))
    dirs = table.get("package_dirs", [])
    if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
        raise ConfigError(f"[robot] package_dirs: expected a list of strings (folders), got {dirs!r}")
    package_dirs = [_relative(d, base) for d in dirs]
    for folder in package_dirs:
        if not folder.is_dir():
            raise ArmtrackFileNotFoundError(
                f"[robot] package_dirs (CLI: --package-dir): {folder} is not a folder (resolved to "
                f"{folder.resolve()}); give the folder that holds the package named in the URDF's package:// paths"
            )
    srdf = _get(table, "srdf", str, "a string (a path)", "[robot]")
    return Robot.from_urdf(
        _relative(urdf, base),
        locked_joints=lock,
        package_dirs=package_dirs,
        srdf=None if srdf is None else _relative(srdf, base),
        name=_get(table, "name", str, "a string", "[robot]"),
    )


def _check_gain_type(name: str, value: object) -> None:
    ok = (isinstance(value, (int, float, str)) and not isinstance(value, bool)) or isinstance(value, list)
    if not ok:
        raise ConfigError(
            f"[gains] {name}: expected a number, a list (one per joint), a matrix (list of lists) or a "
            f"string ('mdiag:30'), got {type(value).__name__} {value!r}"
        )


def _usual_locks(example: str, lock: dict[str, float], keep: Sequence[str]) -> dict[str, float]:
    """``lock`` plus the robot's usual locks (:data:`EXAMPLES`) that are neither given nor kept."""
    usual = EXAMPLES[example].suggested_lock
    unknown = [k for k in keep if k not in usual]
    if unknown:
        raise ConfigError(
            f"[robot] keep (CLI: --keep): {unknown} are not among robot '{example}''s usual locks "
            f"{list(usual) or '(none)'}; keep names only those"
        )
    added = {name: 0.0 for name in usual if name not in lock and name not in keep}
    if added:
        _log.info(
            "robot '%s': locking %s at 0, as this robot usually runs (keep one moving with --keep JOINT, "
            "[robot] keep = [...])", example, ", ".join(added),
        )  # fmt: skip
    return {**lock, **added}


def _lock_table(lock: object) -> dict[str, float]:
    """``[robot] lock``: a list of names (held at 0) or a table name → value."""
    if isinstance(lock, Mapping):
        return {str(k): number(v, f"[robot] lock.{k}") for k, v in lock.items()}
    if isinstance(lock, list) and all(isinstance(x, str) for x in lock):
        return dict.fromkeys(lock, 0.0)
    raise ConfigError(
        f"[robot] lock: expected a list of joint names or a table joint = value, got {type(lock).__name__} {lock!r}"
    )


def _get(table: Mapping[str, Any], key: str, kind: type, expected: str, where: str, default: Any = None) -> Any:
    """``table[key]`` checked to be of ``kind`` (``float`` accepts ints, never booleans)."""
    if key not in table:
        return default
    value = table[key]
    if kind is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    else:
        ok = isinstance(value, kind)
    if not ok:
        raise ConfigError(f"{where} {key}: expected {expected}, got {type(value).__name__} {value!r}")
    return value


def _check_keys(table: Mapping[str, Any], valid: Sequence[str], where: str) -> None:
    for key in table:
        if key not in valid:
            raise ConfigError(f"{where}: unknown key '{key}'{did_you_mean(key, valid)}; valid keys: {', '.join(valid)}")


def _relative(path: str, base: Path) -> Path:
    """``path`` taken relative to ``base``, without ``..`` detours (``examples/../out`` is ``out``)."""
    p = Path(path).expanduser()
    return Path(os.path.normpath(p if p.is_absolute() else base / p))


__all__ = ["MAX_EXPERIMENT_BYTES", "experiment_from_dict", "load_experiment", "load_robot", "parse_gains"]
