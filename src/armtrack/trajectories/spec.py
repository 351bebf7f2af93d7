"""Reference trajectories described by text: ``FAMILY[:key=value,key=value,...]``.

The same families and keys serve the command line (``armtrack track --trajectory SPEC``) and
the ``[trajectory]`` table of an experiment file (``family = "..."`` plus the keys)::

    paper1                                   q_d = 1.25 − 1.25 e^(−t) on every joint
    paper2                                   q_d = sin t on every joint
    sinusoid:amplitude=0.2,frequency=0.25    about the robot's reference posture
    quintic:delta=0.3,duration=3             rest-to-rest, 0.3 rad on every joint
    quintic:goal=0.1;0.2;0.3,duration=2      one goal per joint, separated by ';'
    spline:csv=waypoints.csv                 through timed waypoints, columns named by joint
    exponential:delta=0.2,rate=1.5           exponential approach to reference + 0.2 rad
    fourier:file=excitation.json             the Fourier series of armtrack excite

A per-joint value is one number (the same on every joint) or exactly one number per moving
joint, separated by ``;`` (in an experiment file also a list). Angles are in rad (m for a
prismatic joint), times in s, frequencies in Hz. The "reference posture" is
``Robot.reference_configuration()`` in joint coordinates (its SRDF default if there is one).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armtrack._validation import did_you_mean, number
from armtrack.errors import ConfigError, TrajectoryError, UnknownNameError
from armtrack.robot import Robot
from armtrack.trajectories.analytic import ExponentialApproach, Sinusoid, paper_case
from armtrack.trajectories.base import Trajectory
from armtrack.trajectories.fourier import FourierSeries
from armtrack.trajectories.limits import (
    LIMIT_CHECK_DT,
    check_finite,
    check_limits,
    check_limits_at,
    check_position_limits,
    check_start_inside_limits,
    check_velocity_limits,
    unset_limits_hint,
)
from armtrack.trajectories.quintic import Quintic
from armtrack.trajectories.spline import END_VELOCITIES, Spline


@dataclass(frozen=True)
class Family:
    """One trajectory family of the text syntax: its keys (with their help text) and builder."""

    name: str
    summary: str
    keys: Mapping[str, str]
    build: Callable[[_Params], Trajectory]


class _Params:
    """The key → value pairs given for one family, read with the robot's joint count."""

    def __init__(self, family: str, values: Mapping[str, object], robot: Robot, base_dir: Path | None) -> None:
        self.family, self.values, self.robot, self.base_dir = family, values, robot, base_dir

    def _where(self, key: str) -> str:
        return f"trajectory '{self.family}', key '{key}'"

    def reference(self) -> np.ndarray:
        """The robot's reference posture in joint coordinates, ``(nv,)``."""
        return self.robot.to_coordinates(self.robot.reference_configuration())

    def has(self, key: str) -> bool:
        return key in self.values

    def vector(self, key: str, default: object) -> np.ndarray:
        """A per-joint value ``(nv,)``; ``default`` is used when the key is absent."""
        if key not in self.values:
            return np.array(np.broadcast_to(np.asarray(default, dtype=float), (self.robot.nv,)))
        return per_joint(self.values[key], self.robot, self._where(key))

    def scalar(self, key: str, default: float) -> float:
        if key not in self.values:
            return float(default)
        return number(self.values[key], self._where(key))

    def text(self, key: str, default: str | None = None) -> str:
        if key not in self.values:
            if default is None:
                raise ConfigError(
                    f"trajectory '{self.family}' needs the key '{key}' ({FAMILIES[self.family].keys[key]})"
                )
            return default
        value = self.values[key]
        if not isinstance(value, str) or not value.strip():
            raise ConfigError(f"{self._where(key)}: expected a non-empty string, got {_describe(value)}")
        return value.strip()

    def path(self, key: str) -> Path:
        """A file path; a relative one is taken relative to ``base_dir`` (the experiment file's folder)."""
        path = Path(self.text(key)).expanduser()
        if not path.is_absolute() and self.base_dir is not None:
            path = self.base_dir / path
        return path

    def goal(self, start: np.ndarray, goal_key: str) -> np.ndarray:
        """``goal_key`` (absolute) or ``delta`` (relative to ``start``): exactly one must be given."""
        given = [k for k in (goal_key, "delta") if k in self.values]
        if len(given) != 1:
            got = "both" if given else "neither"
            raise ConfigError(
                f"trajectory '{self.family}' needs exactly one of '{goal_key}' (absolute, rad or m) or 'delta' "
                f"(offset from the start, rad or m); got {got}"
            )
        if goal_key in self.values:
            return self.vector(goal_key, 0.0)
        return start + self.vector("delta", 0.0)


def _sinusoid(p: _Params) -> Trajectory:
    return Sinusoid(
        offset=p.vector("offset", p.reference()),
        amplitude=p.vector("amplitude", 0.2),
        frequency=p.vector("frequency", 0.25),
        phase=p.vector("phase", 0.0),
    )


def _quintic(p: _Params) -> Trajectory:
    start = p.vector("start", p.reference())
    return Quintic(start, p.goal(start, "goal"), duration=p.scalar("duration", 3.0), t_start=p.scalar("t_start", 0.0))


def _exponential(p: _Params) -> Trajectory:
    start = p.vector("start", p.reference())
    return ExponentialApproach(start=start, target=p.goal(start, "target"), rate=p.vector("rate", 1.0))


def _spline(p: _Params) -> Trajectory:
    ends = p.text("end_velocities", "smooth")
    if ends not in END_VELOCITIES:
        raise ConfigError(
            f"trajectory 'spline', key 'end_velocities': unknown value {ends!r}; "
            f"valid values: {', '.join(END_VELOCITIES)}"
        )
    return Spline.from_csv(p.path("csv"), joint_names=p.robot.joint_names, end_velocities=ends)


def _fourier(p: _Params) -> Trajectory:
    return FourierSeries.from_file(p.path("file"), joint_names=p.robot.joint_names)


_START = "start posture (default: the robot's reference posture)"

FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family(
            "paper1",
            "the paper's Case 1, q_d = 1.25 − 1.25 e^(−t) rad on every joint",
            {},
            lambda p: paper_case(1, p.robot.nv),
        ),
        Family("paper2", "the paper's Case 2, q_d = sin t rad on every joint", {}, lambda p: paper_case(2, p.robot.nv)),
        Family(
            "sinusoid",
            "q_d = offset + amplitude·sin(2π·frequency·t + phase), per joint",
            {
                "offset": "rad (default: the robot's reference posture)",
                "amplitude": "rad (default 0.2)",
                "frequency": "Hz (default 0.25)",
                "phase": "rad (default 0)",
            },
            _sinusoid,
        ),
        Family(
            "quintic",
            "rest-to-rest quintic from start to goal in duration seconds, then held",
            {
                "start": _START,
                "goal": "final posture, rad (give goal or delta)",
                "delta": "goal − start, rad (give goal or delta)",
                "duration": "s (default 3)",
                "t_start": "time the motion begins, s (default 0)",
            },
            _quintic,
        ),
        Family(
            "spline",
            "C² cubic spline through the timed waypoints of a CSV file (header: t,<joint>,...)",
            {
                "csv": "the CSV file; its columns after 't' are the moving joints' names, in any order",
                "end_velocities": "'smooth' (q̇_d = q̈_d = 0 at the ends, default), 'zero' (q̇_d = 0 only: "
                "the acceleration jumps at the hold) or 'natural'",
            },
            _spline,
        ),
        Family(
            "exponential",
            "q_d = target + (start − target)·e^(−rate·t), per joint",
            {
                "start": _START,
                "target": "the limit as t → ∞, rad (give target or delta)",
                "delta": "target − start, rad (give target or delta)",
                "rate": "1/s (default 1)",
            },
            _exponential,
        ),
        Family(
            "fourier",
            "periodic Fourier series from rest to rest, written by armtrack excite",
            {"file": "the excitation file (excitation.json of armtrack excite)"},
            _fourier,
        ),
    )
}


# ---------------------------------------------------------------------- public API
def split_spec(spec: str) -> tuple[str, dict[str, str]]:
    """``"FAMILY:key=value,key=value"`` → ``(FAMILY, {key: value})`` (values left as text).

    Raises:
        ConfigError: an empty spec, a pair without ``=``, an empty key or a repeated key.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"empty trajectory spec {spec!r}; expected FAMILY[:key=value,...], e.g. 'paper2'")
    family, _, rest = spec.strip().partition(":")
    params: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, value = (s.strip() for s in item.partition("="))
        if not eq or not key:
            raise ConfigError(
                f"trajectory spec {spec!r}: '{item}' is not key=value; "
                "write e.g. 'sinusoid:amplitude=0.2,frequency=0.25'"
            )
        if key in params:
            raise ConfigError(f"trajectory spec {spec!r}: key '{key}' is given twice")
        params[key] = value
    return family.strip(), params


def build_trajectory(
    family: str, params: Mapping[str, object], robot: Robot, *, base_dir: str | Path | None = None
) -> Trajectory:
    """The trajectory of ``family`` with ``params`` (see the module docstring), sized for ``robot``.

    Values may be numbers, lists of numbers or text (``"0.1;0.2"``). Relative file paths are
    taken relative to ``base_dir`` (default: the current directory).

    Raises:
        UnknownNameError: unknown family (the message lists the families).
        ConfigError: an unknown key (the valid keys are listed), a missing required key, a
            value that is not a number, or a per-joint value with the wrong count.
        TrajectoryError: parameters the family itself rejects (e.g. ``duration <= 0``).
        ArmtrackFileNotFoundError: the spline's CSV file does not exist.
    """
    if family not in FAMILIES:
        raise UnknownNameError(
            f"unknown trajectory family {family!r}{did_you_mean(family, FAMILIES)}; "
            f"valid families: {', '.join(FAMILIES)}"
        )
    fam = FAMILIES[family]
    for key in params:
        if key not in fam.keys:
            valid = ", ".join(fam.keys) if fam.keys else "none (this family takes no keys)"
            raise ConfigError(
                f"trajectory '{family}': unknown key '{key}'{did_you_mean(key, fam.keys)}; valid keys: {valid}"
            )
    base = None if base_dir is None else Path(base_dir)
    try:
        trajectory = fam.build(_Params(family, params, robot, base))
    except TrajectoryError as exc:
        raise TrajectoryError(f"trajectory '{family}': {exc}") from exc
    trajectory.check_size(robot.nv, f"robot '{robot.name}'")
    return trajectory


def parse_trajectory(spec: str, robot: Robot, *, base_dir: str | Path | None = None) -> Trajectory:
    """The trajectory written as ``FAMILY[:key=value,...]`` (see the module docstring) for ``robot``.

    Example: ``parse_trajectory("sinusoid:amplitude=0.1;0.2,frequency=0.5", robot)`` on a
    two-joint robot gives ``q_d,j(t) = ref_j + a_j sin(π t)`` with ``a = (0.1, 0.2)`` rad.
    Errors as :func:`build_trajectory`.
    """
    family, params = split_spec(spec)
    return build_trajectory(family, params, robot, base_dir=base_dir)


def describe_trajectory(trajectory: Trajectory) -> dict[str, Any]:
    """A JSON-ready description of a trajectory: its class name and its parameters."""
    out: dict[str, Any] = {"type": type(trajectory).__name__}
    if is_dataclass(trajectory):
        for f in fields(trajectory):
            if not f.init or f.name.startswith("_"):
                continue
            value = getattr(trajectory, f.name)
            out[f.name] = value.tolist() if isinstance(value, np.ndarray) else value
    return out


def spec_help() -> str:
    """The syntax, families and keys of a trajectory spec, as plain text for ``--help``."""
    lines = [
        "trajectory SPEC: FAMILY[:key=value,key=value,...]",
        "  per-joint values: one number for every joint, or one per moving joint separated by ';'",
        "  (the shell ends a command at ';': quote such a SPEC, e.g. 'quintic:goal=0.1;0.2,duration=3')",
        "  units: rad (m for prismatic joints), s, Hz",
        "",
    ]
    for fam in FAMILIES.values():
        lines.append(f"  {fam.name}: {fam.summary}")
        lines.extend(f"      {key:<15}{text}" for key, text in fam.keys.items())
    lines += [
        "",
        "  examples:",
        "    --trajectory paper2",
        "    --trajectory sinusoid:amplitude=0.2,frequency=0.25",
        "    --trajectory 'sinusoid:amplitude=0.1;0.2;0.1;0.2;0.1;0.2,phase=0.5'",
        "    --trajectory quintic:delta=0.3,duration=3",
        "    --trajectory spline:csv=waypoints.csv",
        "    --trajectory exponential:delta=0.2,rate=1.5",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------- value parsing
def per_joint(value: object, robot: Robot, where: str) -> np.ndarray:
    """A per-joint value as an ``(nv,)`` array.

    Accepts a number (the same on every joint), text ``"a;b;c"`` or a list, with either one
    entry or exactly ``nv`` entries.

    Raises:
        ConfigError: a non-numeric entry or a count that is neither 1 nor ``nv``.
    """
    if isinstance(value, str):
        items: list[object] = [s.strip() for s in value.split(";")]
    elif isinstance(value, (list, tuple, np.ndarray)):
        items = list(value)
    else:
        items = [value]
    if not items:
        raise ConfigError(f"{where}: empty list; give one value or {robot.nv} (one per joint)")
    arr = np.array([number(x, where) for x in items])
    if arr.size == 1:
        return np.full(robot.nv, arr[0])
    if arr.size != robot.nv:
        raise ConfigError(
            f"{where}: {arr.size} values given, but robot '{robot.name}' has {robot.nv} moving joints "
            f"{list(robot.joint_names)}; give one value for all joints or {robot.nv} separated by ';'"
        )
    return arr


def _describe(value: object) -> str:
    return f"{type(value).__name__} {value!r}"


__all__ = [
    "FAMILIES",
    "LIMIT_CHECK_DT",
    "Family",
    "build_trajectory",
    "check_finite",
    "check_limits",
    "check_limits_at",
    "check_position_limits",
    "check_start_inside_limits",
    "check_velocity_limits",
    "describe_trajectory",
    "parse_trajectory",
    "per_joint",
    "spec_help",
    "split_spec",
    "unset_limits_hint",
]
