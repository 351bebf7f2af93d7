"""C² cubic spline through timed waypoints, and its CSV loader.

The default ends (``end_velocities="smooth"``) start and stop the motion at rest with zero
acceleration, so holding the end waypoints keeps q̈_d, and hence the feedforward torque
M(q) q̈_d of eq. (14), continuous. A cubic spline has one free condition per end; the second
one (q̈_d = 0) is met by two extra knots whose values are solved for, in the middle of the
first and the last interval (the waypoints themselves are interpolated exactly).
"""

from __future__ import annotations

import csv
import functools
import io
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from armtrack._validation import decimal, is_non_finite_word, regular_file, short
from armtrack.errors import ConfigError, TrajectoryError
from armtrack.trajectories.base import Triple, _array, _interval, _padded, _Vectorised

#: end conditions: name -> scipy ``bc_type`` ("smooth" adds the two knots that give q̈_d = 0)
END_VELOCITIES = {"smooth": "clamped", "zero": "clamped", "natural": "natural"}
#: the largest waypoint CSV read (bytes): about 200 000 rows of a 7-joint arm
MAX_CSV_BYTES = 16 * 2**20
#: what a column name of a waypoint CSV may look like in an error message
_COLUMN_NAME = re.compile(r"[A-Za-z0-9_.\-]{1,40}")


@dataclass(frozen=True, eq=False)
class Spline(_Vectorised):
    """Cubic spline ``q_d`` through ``(times[k], waypoints[k])``, C² on ``[times[0], times[-1]]``.

    On each piece and for each joint, ``q_d`` is a cubic in ``t``
    (:class:`scipy.interpolate.CubicSpline`); ``q̇_d``, ``q̈_d`` are its derivatives.
    Outside ``[times[0], times[-1]]`` the end waypoint is held with zero velocity and
    acceleration.

    Args:
        times: shape ``(K,)``, s, strictly increasing, ``K >= 2``.
        waypoints: shape ``(K, n)`` (or ``(K,)`` for ``n = 1``), rad.
        end_velocities: ``"smooth"`` (default: ``q̇_d = q̈_d = 0`` at both ends, so holding
            the end points is C², no torque step), ``"zero"`` (clamped: ``q̇_d = 0`` at both
            ends, the acceleration jumps to zero when the end point is held) or ``"natural"``
            (``q̈_d = 0`` at both ends; the velocity jumps to zero when the end point is held).
        joint_names: optional names of the ``n`` columns.
    """

    times: np.ndarray
    waypoints: np.ndarray
    end_velocities: str = "smooth"
    joint_names: tuple[str, ...] | None = None
    _spline: CubicSpline = field(init=False, repr=False)

    def __post_init__(self) -> None:
        times = _array(self.times, "times", "Spline")
        waypoints = _array(self.waypoints, "waypoints", "Spline", ndim=2)
        if times.ndim != 1 or times.size < 2:
            raise TrajectoryError(f"Spline: times must have shape (K,) with K >= 2, got {times.shape}")
        if waypoints.ndim == 1:
            waypoints = waypoints[:, None]
        if waypoints.shape[0] != times.size:
            raise TrajectoryError(
                f"Spline: waypoints must have shape (K, n) = ({times.size}, n) to match times, got {waypoints.shape}"
            )
        steps = np.flatnonzero(np.diff(times) <= 0)
        if steps.size:
            k = int(steps[0]) + 1
            raise TrajectoryError(
                f"Spline: times must be strictly increasing, but times[{k}] = {times[k]} "
                f"<= times[{k - 1}] = {times[k - 1]}"
            )
        if self.end_velocities not in END_VELOCITIES:
            raise TrajectoryError(
                f"Spline: unknown end_velocities {self.end_velocities!r}; "
                f"valid values are {', '.join(map(repr, END_VELOCITIES))}"
            )
        names = self.joint_names
        if names is not None:
            names = tuple(str(x) for x in names)
            if len(names) != waypoints.shape[1]:
                raise TrajectoryError(f"Spline: {len(names)} joint_names for {waypoints.shape[1]} waypoint columns")
        for arr in (times, waypoints):
            arr.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "waypoints", waypoints)
        object.__setattr__(self, "joint_names", names)
        if self.end_velocities == "smooth":
            spline = _rest_to_rest(times, waypoints)
        else:
            spline = CubicSpline(times, waypoints, axis=0, bc_type=END_VELOCITIES[self.end_velocities])
        object.__setattr__(self, "_spline", spline)

    @property
    def n(self) -> int:
        return self.waypoints.shape[1]

    def _at(self, t: np.ndarray) -> Triple:
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, self.times[0], self.times[-1])
        outside = (t != tc)[..., None]
        q = self._spline(tc)
        qd = np.where(outside, 0.0, self._spline(tc, 1))
        qdd = np.where(outside, 0.0, self._spline(tc, 2))
        return q, qd, qdd

    def velocity_bound(self, t0: float, t1: float) -> float:
        """Max of ``‖q̇_d‖`` over ``[t0, t1]``, computed exactly piece by piece.

        On a piece, ``‖q̇_d(t)‖²`` is a quartic in ``t``; its maximum is at an end of the
        piece (clipped to ``[t0, t1]``) or at a real root of its cubic derivative. The
        norm is evaluated at those candidates and the largest value is widened by
        ``BOUND_MARGIN`` (round-off in the roots). Outside the knots the velocity is 0.
        """
        t0, t1 = _interval(t0, t1)
        x, c = self._spline.x, self._spline.c  # c: (4, K-1, n), powers 3..0 of (t - x_k)
        best = 0.0
        for k in range(x.size - 1):
            lo, hi = max(t0, x[k]), min(t1, x[k + 1])
            if lo > hi:
                continue
            vel = np.stack([3.0 * c[0, k], 2.0 * c[1, k], c[2, k]])  # (3, n), powers 2..0
            sq = functools.reduce(np.add, [np.polymul(vel[:, j], vel[:, j]) for j in range(self.n)])
            roots = np.roots(np.polyder(sq)) if np.any(sq[:-1]) else np.empty(0)
            tau = roots[np.abs(roots.imag) < 1e-9].real + x[k]
            cand = np.concatenate([[lo, hi], tau[(tau > lo) & (tau < hi)]])
            best = max(best, float(np.max(np.linalg.norm(self._spline(cand, 1), axis=1))))
        return _padded(best)

    @classmethod
    def from_csv(
        cls,
        path: str | Path,
        joint_names: Sequence[str] | None = None,
        end_velocities: str = "smooth",
    ) -> Spline:
        """Spline through the waypoints of a CSV file (see :func:`load_waypoints_csv`)."""
        times, waypoints, names = load_waypoints_csv(path, joint_names)
        try:
            return cls(times, waypoints, end_velocities=end_velocities, joint_names=names)
        except TrajectoryError as exc:
            raise TrajectoryError(f"{path}: {exc}") from exc


def _rest_to_rest(times: np.ndarray, waypoints: np.ndarray) -> CubicSpline:
    """Clamped cubic spline (q̇ = 0 at both ends) through the waypoints and two extra knots,
    whose values are chosen so that q̈ = 0 at both ends too.

    The spline is affine in the two extra values ``y_a``, ``y_b`` (the same for every joint),
    so q̈(t_0) and q̈(t_K) are ``A [y_a, y_b] + b``: one 2×2 solve gives the values.
    """
    if times.size == 2:
        extra = times[0] + (times[1] - times[0]) * np.array([1.0, 2.0]) / 3.0
    else:
        extra = np.array([0.5 * (times[0] + times[1]), 0.5 * (times[-2] + times[-1])])
    knots = np.concatenate([times[:1], extra[:1], times[1:-1], extra[1:], times[-1:]])
    slot = np.array([1, knots.size - 2])  # where the extra knots sit among the knots
    given = np.setdiff1d(np.arange(knots.size), slot)

    def build(values_at_extra: np.ndarray, values_given: np.ndarray) -> CubicSpline:
        y = np.empty((knots.size, values_given.shape[1]))
        y[given], y[slot] = values_given, values_at_extra
        return CubicSpline(knots, y, axis=0, bc_type="clamped")

    def end_accelerations(s: CubicSpline) -> np.ndarray:  # (2, n)
        return s(knots[[0, -1]], 2)

    n = waypoints.shape[1]
    base = end_accelerations(build(np.zeros((2, n)), waypoints))  # (2, n)
    unit = np.zeros((waypoints.shape[0], 1))
    A = np.column_stack([end_accelerations(build(np.eye(2)[:, [k]], unit))[:, 0] for k in range(2)])
    return build(np.linalg.solve(A, -base), waypoints)


def load_waypoints_csv(
    path: str | Path, joint_names: Sequence[str] | None = None
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Read timed waypoints from a CSV file.

    The header row is ``t,<joint 1>,<joint 2>,...``: the first column is time (s), then
    one column per joint (rad). Blank lines are skipped. If ``joint_names`` is given, the
    joint columns must be exactly those names (in any order) and are returned in the
    order of ``joint_names``.

    Returns:
        ``(times, waypoints, names)`` of shapes ``(K,)``, ``(K, n)`` and length ``n``.

    Raises:
        ArmtrackFileNotFoundError: ``path`` does not exist.
        TrajectoryError: bad header, ragged or malformed row (with its number), or
            joint names that do not match the columns.
    """
    path = Path(path)
    rows = _read_rows(path)
    if not rows:
        raise TrajectoryError(f"{path}: empty CSV; expected a header row 't,<joint>,...'")
    header = [cell.strip() for cell in rows[0][1]]
    if len(header) < 2 or header[0] != "t":
        first = f"its first column is {_quoted(header[0])}" if header else "it is empty"
        raise TrajectoryError(
            f"{path}: the header must be 't' followed by one column per joint, but it has {len(header)} "
            f"column(s) and {first}; is this a waypoint CSV?"
        )
    columns = header[1:]
    if len(set(columns)) != len(columns) or "" in columns:
        raise TrajectoryError(f"{path}: joint column names must be non-empty and unique, got {_names(columns)}")
    data = _numbers(path, header, rows[1:])
    if joint_names is None:
        return data[:, 0], data[:, 1:], tuple(columns)
    names = tuple(str(x) for x in joint_names)
    if len(set(names)) != len(names):
        raise TrajectoryError(f"joint_names must be unique, got {list(names)}")
    missing = [x for x in names if x not in columns]
    unknown = [x for x in columns if x not in names]
    if missing or unknown:
        raise TrajectoryError(
            f"{path}: joint columns {_names(columns)} do not match joint_names {list(names)}"
            + (f"; not in the CSV: {missing}" if missing else "")
            + (f"; not in joint_names: {_names(unknown)}" if unknown else "")
        )
    order = [1 + columns.index(x) for x in names]
    return data[:, 0], data[:, order], names


def _read_rows(path: Path) -> list[tuple[int, list[str]]]:
    """The non-blank rows of the CSV at ``path`` with their line numbers; only a regular file of
    at most :data:`MAX_CSV_BYTES` is opened, and nothing of its content reaches an error message."""
    regular_file(path, "waypoint CSV file", MAX_CSV_BYTES)
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            text = fh.read(MAX_CSV_BYTES + 1)
    except UnicodeDecodeError as exc:
        raise TrajectoryError(f"{path}: not UTF-8 text (byte {exc.start}); a waypoint file is a text CSV") from None
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot be read: {exc.strerror}") from None
    if len(text) > MAX_CSV_BYTES:  # grew after the size check
        raise TrajectoryError(f"{path}: larger than {MAX_CSV_BYTES / 2**20:g} MiB; is it the right file?")
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        return [(reader.line_num, row) for row in reader if any(cell.strip() for cell in row)]
    except csv.Error as exc:  # a NUL byte, an unterminated quote
        raise TrajectoryError(f"{path}: not a valid CSV near line {reader.line_num}: {exc}") from None


def _quoted(cell: str) -> str:
    """A header cell for a message: quoted if it reads like a column name, else only its length."""
    if _COLUMN_NAME.fullmatch(cell):
        return repr(cell)
    return f"a {len(cell)}-character value that is not a column name"


def _names(cells: Sequence[str], limit: int = 12) -> str:
    """Header cells for a message: at most ``limit`` of them, each as :func:`_quoted` gives it."""
    shown = ", ".join(_quoted(c) for c in cells[:limit])
    return f"[{shown}{', ...' if len(cells) > limit else ''}]"


def _numbers(path: Path, header: list[str], rows: list) -> np.ndarray:
    """The rows ``(line number, cells)`` under the header as finite numbers ``(K, len(header))``."""
    data = np.empty((len(rows), len(header)))
    for i, (line, row) in enumerate(rows):
        if len(row) != len(header):
            raise TrajectoryError(f"{path}: row {i + 1} (line {line}) has {len(row)} fields, expected {len(header)}")
        for j, cell in enumerate(row):
            try:
                data[i, j] = np.nan if is_non_finite_word(cell) else decimal(cell, "")
            except ConfigError:
                raise TrajectoryError(
                    f"{path}: row {i + 1} (line {line}), column {_quoted(header[j])}: cannot read "
                    f"{short(cell)} as a number"
                ) from None
            if not np.isfinite(data[i, j]):
                raise TrajectoryError(
                    f"{path}: row {i + 1} (line {line}), column {_quoted(header[j])}: value {short(cell)} is not finite"
                )
    return data
