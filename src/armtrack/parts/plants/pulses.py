"""External torque pulses on the plant: a push, a collision, a payload grasped for a while.

    τ_ext(t) = Σ_i τ_i e_{j_i} · 1[t_i ≤ t < t_i + T_i]      ``(nv,)`` (N·m)

each pulse i a rectangle of height τ_i (N·m) on joint j_i (its velocity index, 0-based) from
t_i for T_i seconds. A :class:`TorquePulses` is a function of time, so it is the plant's
``disturbance`` (:class:`~armtrack.parts.plants.PinocchioPlant`); in a file it is the plant's
``pulses`` key, one row ``[t_i, T_i, j_i, τ_i]`` per pulse::

    [plant]
    pulses = [[2.0, 0.05, 3, 10.0]]      # 10 N·m on joint index 3 from t = 2 s for 50 ms
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from armtrack.errors import ConfigError


@dataclass(frozen=True)
class TorquePulses:
    """Rectangular torque pulses ``(start s, duration s, joint index, torque N·m)`` on ``nv`` joints."""

    nv: int
    pulses: tuple[tuple[float, float, int, float], ...]

    @classmethod
    def from_rows(cls, rows: Sequence[Sequence[float]], nv: int, joint_names: Sequence[str] = ()) -> TorquePulses:
        """Pulses from rows ``[start, duration, joint, torque]``, each checked.

        Raises:
            ConfigError: a row that is not four finite numbers, a negative start, a duration
                ≤ 0, or a joint index outside 0 … nv − 1 (the message lists the joints).
        """
        out = []
        for i, row in enumerate(rows):
            vals = np.asarray(row, dtype=float).reshape(-1) if _numeric(row) else None
            if vals is None or vals.size != 4 or not np.all(np.isfinite(vals)):
                raise ConfigError(f"pulses[{i}]: expected [start s, duration s, joint index, torque N·m], got {row!r}")
            start, duration, joint, torque = vals
            if start < 0 or duration <= 0:
                raise ConfigError(
                    f"pulses[{i}]: start must be ≥ 0 and duration > 0 (s), got {start:g} and {duration:g}"
                )
            if joint != int(joint) or not 0 <= joint < nv:
                names = ", ".join(f"{k}: {n}" for k, n in enumerate(joint_names)) or f"0 … {nv - 1}"
                raise ConfigError(f"pulses[{i}]: joint must be an index 0 … {nv - 1} ({names}), got {joint:g}")
            out.append((float(start), float(duration), int(joint), float(torque)))
        return cls(nv, tuple(out))

    def __call__(self, t: float) -> np.ndarray:
        """τ_ext(t) ``(nv,)`` (N·m)."""
        out = np.zeros(self.nv)
        for start, duration, joint, torque in self.pulses:
            if start <= t < start + duration:
                out[joint] += torque
        return out

    @property
    def __name__(self) -> str:  # how the plant's describe() names a disturbance function
        return "pulses " + "; ".join(
            f"{tau:g} N·m on joint {j} at {t0:g} s for {d:g} s" for t0, d, j, tau in self.pulses
        )


def _numeric(row: object) -> bool:
    if isinstance(row, (str, bytes)) or not isinstance(row, Sequence | np.ndarray):
        return False
    return all(isinstance(x, (int, float, np.number)) and not isinstance(x, bool) for x in row)


__all__ = ["TorquePulses"]
