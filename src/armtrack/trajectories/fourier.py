"""A periodic finite Fourier series per joint (the excitation family of Swevers et al. 1997),
which ``armtrack excite`` designs and writes to a file, and ``[trajectory] family =
"fourier"`` (``--trajectory fourier:file=…``) plays.

With ω = 2π f₀ (f₀ the base frequency, Hz) and H harmonics, per joint j, for 0 ≤ t ≤ T:

    q_d,j(t)  = s_j + Σₗ [a_jl sin(l ω t) + b_jl (cos(l ω t) − 1)]
    q̇_d,j(t)  = Σₗ l ω [a_jl cos(l ω t) − b_jl sin(l ω t)]
    q̈_d,j(t)  = −Σₗ (l ω)² [a_jl sin(l ω t) + b_jl cos(l ω t)]          l = 1 … H

so q_d(0) = s (the start posture). With Σₗ l a_jl = 0 and Σₗ l² b_jl = 0 the motion starts at
rest (q̇_d = q̈_d = 0), and, being periodic, is at rest at s again after every period 1/f₀; the
duration T is a whole number of periods and the reference holds s before 0 and after T.
Units: rad (s_j, a_jl, b_jl), Hz (f₀), s (T).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armtrack.errors import ArmtrackFileNotFoundError, ConfigError, TrajectoryError
from armtrack.trajectories.base import Triple, _interval, _padded, _scalar, _Vectorised

#: the ``format`` entry of an excitation file
FORMAT = "armtrack-fourier"
#: the largest excitation file read (bytes)
MAX_FILE_BYTES = 2**20
#: |q̇_d(0)|, |q̈_d(0)| accepted as "at rest", relative to the series' peak rates
REST_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class FourierSeries(_Vectorised):
    """The series of the module docstring.

    Args:
        start: s ``(n,)`` (rad), the posture at t = 0 and at the end.
        a, b: coefficients ``(n, H)`` (rad).
        base_frequency: f₀ (Hz), > 0.
        periods: the number of periods played (T = periods / f₀); the reference holds s outside [0, T].
        joint_names: optional names of the n joints.

    Raises:
        TrajectoryError: shapes that differ, f₀ ≤ 0, fewer than one period, or coefficients that
            do not start at rest (Σₗ l a_jl ≠ 0 or Σₗ l² b_jl ≠ 0).
    """

    start: np.ndarray
    a: np.ndarray
    b: np.ndarray
    base_frequency: float
    periods: int = 1
    joint_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        owner = type(self).__name__
        start = np.atleast_1d(np.array(self.start, dtype=float))
        a, b = np.atleast_2d(np.array(self.a, dtype=float)), np.atleast_2d(np.array(self.b, dtype=float))
        if start.ndim != 1 or a.shape != b.shape or a.shape[0] != start.size:
            raise TrajectoryError(
                f"{owner}: start must be (n,) and a, b (n, H) with the same n; got {start.shape}, {a.shape}, {b.shape}"
            )
        if not (np.all(np.isfinite(start)) and np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise TrajectoryError(f"{owner}: start, a and b must be finite numbers")
        f0 = _scalar(self.base_frequency, "base_frequency", owner)
        if f0 <= 0:
            raise TrajectoryError(f"{owner}: base_frequency must be > 0 Hz, got {f0:g}")
        if isinstance(self.periods, bool) or not isinstance(self.periods, (int, np.integer)) or self.periods < 1:
            raise TrajectoryError(f"{owner}: periods must be a whole number ≥ 1, got {self.periods!r}")
        k = np.arange(1, a.shape[1] + 1)
        rates = np.abs(a) @ k + np.abs(b) @ k**2 + 1e-300
        if np.any(np.abs(a @ k) > REST_TOLERANCE * rates) or np.any(np.abs(b @ k**2) > REST_TOLERANCE * rates):
            raise TrajectoryError(
                f"{owner}: the coefficients do not start at rest (they need Σ l·a_l = 0 and Σ l²·b_l = 0 on every "
                "joint); write the series with armtrack excite"
            )
        for name, value in (("start", start), ("a", a), ("b", b)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "base_frequency", f0)
        object.__setattr__(self, "periods", int(self.periods))
        if self.joint_names is not None:
            object.__setattr__(self, "joint_names", tuple(self.joint_names))

    @property
    def n(self) -> int:
        return self.start.shape[0]

    @property
    def harmonics(self) -> int:
        """H, the number of harmonics."""
        return self.a.shape[1]

    @property
    def duration(self) -> float:
        """T = periods / f₀ (s)."""
        return self.periods / self.base_frequency

    @property
    def band(self) -> float:
        """The highest frequency in the series, H f₀ (Hz)."""
        return self.harmonics * self.base_frequency

    def _at(self, t: np.ndarray) -> Triple:
        t = np.asarray(t, dtype=float)
        inside = (t >= 0.0) & (t <= self.duration)
        tt = np.where(inside, t, 0.0)[..., None]
        w = 2.0 * np.pi * self.base_frequency * np.arange(1, self.harmonics + 1)
        s, c = np.sin(tt[..., None] * w), np.cos(tt[..., None] * w)  # (..., 1, H)
        a, b = self.a, self.b
        q = self.start + np.sum(a * s + b * (c - 1.0), axis=-1)
        v = np.sum(w * (a * c - b * s), axis=-1)
        acc = -np.sum(w**2 * (a * s + b * c), axis=-1)
        hold = ~inside[..., None]
        return np.where(hold, self.start, q), np.where(hold, 0.0, v), np.where(hold, 0.0, acc)

    def velocity_bound(self, t0: float, t1: float) -> float:
        """``sqrt(Σ_j (Σₗ l ω √(a_jl² + b_jl²))²)``, a bound of ‖q̇_d‖ at every time."""
        _interval(t0, t1)
        w = 2.0 * np.pi * self.base_frequency * np.arange(1, self.harmonics + 1)
        return _padded(np.linalg.norm(np.hypot(self.a, self.b) @ w))

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """The series as written to an excitation file (``format`` ``armtrack-fourier``)."""
        return {
            "format": FORMAT,
            "law": "q_j(t) = s_j + Σ_l a_jl sin(2π l f0 t) + b_jl (cos(2π l f0 t) − 1), 0 ≤ t ≤ periods/f0",
            "joint_names": None if self.joint_names is None else list(self.joint_names),
            "base_frequency": self.base_frequency,
            "harmonics": self.harmonics,
            "periods": self.periods,
            "duration": self.duration,
            "start": self.start.tolist(),
            "a": self.a.tolist(),
            "b": self.b.tolist(),
        }

    @classmethod
    def from_file(cls, path: str | Path, joint_names: Sequence[str] | None = None) -> FourierSeries:
        """Read an excitation file; with ``joint_names`` its joints are put in that order.

        Raises:
            ArmtrackFileNotFoundError: no such file.
            ConfigError: not an excitation file, or its joints are not ``joint_names``.
        """
        data = _read_json(Path(path).expanduser())
        names = data.get("joint_names")
        try:
            series = cls(
                start=data["start"], a=data["a"], b=data["b"], base_frequency=data["base_frequency"],
                periods=data.get("periods", 1), joint_names=None if names is None else tuple(names),
            )  # fmt: skip
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"{path}: an excitation file needs start, a, b and base_frequency ({exc})") from None
        if joint_names is None or names is None:
            return series
        if sorted(names) != sorted(joint_names):
            raise ConfigError(
                f"{path}: the excitation moves {names}, the robot {list(joint_names)}; design it for this robot "
                "(armtrack excite with the same robot and locked joints)"
            )
        order = [names.index(j) for j in joint_names]
        return cls(series.start[order], series.a[order], series.b[order], series.base_frequency, series.periods,
                   tuple(joint_names))  # fmt: skip


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ArmtrackFileNotFoundError(
            f"excitation file not found: {path} (resolved to {path.resolve()}); write one with armtrack excite"
        )
    if path.stat().st_size > MAX_FILE_BYTES:
        raise ConfigError(f"{path} is larger than {MAX_FILE_BYTES} bytes; it is not an excitation file")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc}); an excitation file is written by armtrack excite") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ConfigError(
            f"{path}: not an excitation file (its 'format' is not {FORMAT!r}); write one with armtrack excite"
        )
    return data


__all__ = ["FORMAT", "FourierSeries"]
