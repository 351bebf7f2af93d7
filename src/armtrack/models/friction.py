"""Joint friction as one law, shared by the controller's feed-forward, the drive and the
identification (:mod:`armtrack.identify`):

    τ_f(q̇) = b ⊙ q̇ + f_c ⊙ tanh(q̇ / v_s)

with b ``(nv,)`` the viscous damping (N·m·s/rad), f_c ``(nv,)`` the Coulomb friction level
(N·m) and v_s the velocity scale of the smooth sign (rad/s): one number, or one per joint
``(nv,)`` (an identified arm's joints need not share it). It is the law of
:class:`~armtrack.parts.plants.PinocchioPlant` (same v_s by default, :data:`DEFAULT_VELOCITY_SCALE`);
the identification fits b and f_c with that v_s, so a model identified on an arm predicts
the torque its friction takes away, and the controller can feed it forward on q̇_d.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from armtrack.errors import ConfigError

#: v_s (rad/s) of the smooth Coulomb law, the default of PinocchioPlant's friction_velocity
DEFAULT_VELOCITY_SCALE = 0.01


@dataclass(frozen=True)
class FrictionModel:
    """τ_f(q̇) = b ⊙ q̇ + f_c ⊙ tanh(q̇ / v_s) (see the module), validated once.

    Attributes:
        damping: b, one value per joint (N·m·s/rad), ≥ 0.
        coulomb: f_c, one value per joint (N·m), ≥ 0.
        velocity_scale: v_s (rad/s), > 0: one number, or one per joint (a tuple ``(nv,)``).
    """

    damping: tuple[float, ...]
    coulomb: tuple[float, ...]
    velocity_scale: float | tuple[float, ...] = DEFAULT_VELOCITY_SCALE
    _b: np.ndarray = field(init=False, repr=False, compare=False)
    _fc: np.ndarray = field(init=False, repr=False, compare=False)
    _vs: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        b, fc = _nonnegative(self.damping, "damping"), _nonnegative(self.coulomb, "coulomb")
        if b.size != fc.size:
            raise ConfigError(
                f"FrictionModel: damping has {b.size} values and coulomb {fc.size}; give one per joint to both"
            )
        v_s = _velocity_scale(self.velocity_scale, b.size)
        object.__setattr__(self, "damping", tuple(b.tolist()))
        object.__setattr__(self, "coulomb", tuple(fc.tolist()))
        object.__setattr__(self, "velocity_scale", float(v_s) if v_s.ndim == 0 else tuple(v_s.tolist()))
        for arr in (b, fc, v_s):
            arr.setflags(write=False)
        object.__setattr__(self, "_b", b)
        object.__setattr__(self, "_fc", fc)
        object.__setattr__(self, "_vs", v_s)

    @classmethod
    def zero(cls, nv: int) -> FrictionModel:
        """No friction on ``nv`` joints."""
        return cls((0.0,) * nv, (0.0,) * nv)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self._b.size

    @property
    def is_zero(self) -> bool:
        """Whether b = f_c = 0 (the law gives no torque)."""
        return not (np.any(self._b) or np.any(self._fc))

    def torque(self, v: np.ndarray) -> np.ndarray:
        """τ_f(q̇) = b ⊙ q̇ + f_c ⊙ tanh(q̇ / v_s), for q̇ ``(nv,)`` or ``(N, nv)`` (rad/s); N·m."""
        return self._b * v + self._fc * np.tanh(v / self._vs)

    def check_size(self, nv: int, what: str) -> None:
        """Raise :class:`ConfigError` unless the model has ``nv`` joints (``what`` names the other side)."""
        if self.n != nv:
            raise ConfigError(f"the friction model has {self.n} joints but {what} has {nv}; give one value per joint")

    def to_dict(self) -> dict:
        """JSON-ready: the law, b, f_c and v_s."""
        return {
            "law": "b q̇ + f_c tanh(q̇ / v_s)",
            "damping": list(self.damping),
            "coulomb": list(self.coulomb),
            "velocity_scale": list(v_s) if isinstance(v_s := self.velocity_scale, tuple) else v_s,
        }


def _velocity_scale(value: object, nv: int) -> np.ndarray:
    """v_s as a 0-d array (one number) or ``(nv,)`` (one per joint), every entry finite and > 0."""
    bad = ConfigError(
        f"FrictionModel: velocity_scale must be a positive speed in rad/s, or one per joint ({nv}), got {value!r}"
    )
    if isinstance(value, bool):
        raise bad
    if isinstance(value, (int, float)):
        arr = np.array(float(value))
    elif isinstance(value, (list, tuple, np.ndarray)) and not any(isinstance(x, bool) for x in np.ravel(value)):
        try:
            arr = np.array(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise bad from None
        if arr.size != nv:
            raise bad
    else:
        raise bad
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise bad
    return arr


def _nonnegative(values: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    try:
        arr = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"FrictionModel: {name} must be numbers, one per joint, got {values!r}") from None
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ConfigError(f"FrictionModel: {name} must be finite and ≥ 0 (one per joint), got {arr.tolist()}")
    return arr


__all__ = ["DEFAULT_VELOCITY_SCALE", "FrictionModel"]
