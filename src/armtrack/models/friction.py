"""Joint friction as one law, shared by the controller's feed-forward, the drive and the
identification (:mod:`armtrack.identify`):

    τ_f(q̇, q̈) = b ⊙ q̇ + f_c ⊙ σ((q̇ + T ⊙ q̈) / v_s),   σ = tanh (default) or σ(x) = clip(x, −1, 1)

with b ``(nv,)`` the viscous damping (N·m·s/rad), f_c ``(nv,)`` the Coulomb friction level
(N·m), v_s the velocity scale of the smooth sign (rad/s), T the friction's lead (s) and σ the
sign's shape: each one value, or one per joint ``(nv,)`` (an identified arm's joints need not
share them). With σ = tanh and T = 0 (the defaults) it is the law of
:class:`~armtrack.parts.plants.PinocchioPlant` (same v_s by default, :data:`DEFAULT_VELOCITY_SCALE`).

* ``"ramp"``, σ(x) = clip(x, −1, 1): the friction rises linearly from −f_c to +f_c over
  |q̇| ≤ v_s and stays there (a dry friction with a viscous band around rest, as a soft
  friction constraint gives); tanh approaches f_c only slowly (0.76 f_c at v_s, 0.96 at 2 v_s).
* T ≠ 0: the friction reverses T seconds before the velocity does (T < 0: after it), since
  q̇ + T q̈ ≈ q̇(t + T), the velocity T later.

The identification chooses v_s, T and σ per joint and fits b and f_c with them, so a model
identified on an arm predicts the torque its friction takes away, and the controller can feed it
forward on the reference, τ_f(q̇_d, q̈_d).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from armtrack.errors import ConfigError

#: v_s (rad/s) of the smooth Coulomb law, the default of PinocchioPlant's friction_velocity
DEFAULT_VELOCITY_SCALE = 0.01
#: the shapes σ of the smooth sign
SHAPES = ("tanh", "ramp")
#: the law, as written in reports
LAW = "b q̇ + f_c tanh(q̇ / v_s)"
LAW_GENERAL = "b q̇ + f_c σ((q̇ + T q̈) / v_s), σ = tanh or clip(·, −1, 1) (shape)"


def smooth_sign(x: np.ndarray, ramp: np.ndarray | bool = False) -> np.ndarray:
    """σ(x): tanh(x), or clip(x, −1, 1) where ``ramp`` (a mask broadcast against x's last axis)."""
    if not np.any(ramp):
        return np.tanh(x)
    return np.where(ramp, np.clip(x, -1.0, 1.0), np.tanh(x))


@dataclass(frozen=True)
class FrictionModel:
    """τ_f(q̇, q̈) = b ⊙ q̇ + f_c ⊙ σ((q̇ + T ⊙ q̈) / v_s) (see the module), validated once.

    Attributes:
        damping: b, one value per joint (N·m·s/rad), ≥ 0.
        coulomb: f_c, one value per joint (N·m), ≥ 0.
        velocity_scale: v_s (rad/s), > 0: one number, or one per joint (a tuple ``(nv,)``).
        lead: T (s), finite, of either sign: one number, or one per joint (a tuple ``(nv,)``);
            0 (the default): the law of q̇ alone.
        shape: σ, ``"tanh"`` (the default) or ``"ramp"``, or one per joint (a tuple).
    """

    damping: tuple[float, ...]
    coulomb: tuple[float, ...]
    velocity_scale: float | tuple[float, ...] = DEFAULT_VELOCITY_SCALE
    lead: float | tuple[float, ...] = 0.0
    shape: str | tuple[str, ...] = "tanh"
    _b: np.ndarray = field(init=False, repr=False, compare=False)
    _fc: np.ndarray = field(init=False, repr=False, compare=False)
    _vs: np.ndarray = field(init=False, repr=False, compare=False)
    _T: np.ndarray = field(init=False, repr=False, compare=False)
    _ramp: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        b, fc = _nonnegative(self.damping, "damping"), _nonnegative(self.coulomb, "coulomb")
        if b.size != fc.size:
            raise ConfigError(
                f"FrictionModel: damping has {b.size} values and coulomb {fc.size}; give one per joint to both"
            )
        v_s, lead = _velocity_scale(self.velocity_scale, b.size), _lead(self.lead, b.size)
        shape, ramp = _shape(self.shape, b.size)
        object.__setattr__(self, "damping", tuple(b.tolist()))
        object.__setattr__(self, "coulomb", tuple(fc.tolist()))
        object.__setattr__(self, "velocity_scale", float(v_s) if v_s.ndim == 0 else tuple(v_s.tolist()))
        object.__setattr__(self, "lead", float(lead) if lead.ndim == 0 else tuple(lead.tolist()))
        object.__setattr__(self, "shape", shape)
        for name, arr in (("_b", b), ("_fc", fc), ("_vs", v_s), ("_T", lead), ("_ramp", ramp)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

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

    @property
    def is_plain(self) -> bool:
        """Whether the law is b q̇ + f_c tanh(q̇ / v_s): no lead, σ = tanh on every joint."""
        return not (np.any(self._T) or np.any(self._ramp))

    def torque(self, v: np.ndarray, a: np.ndarray | None = None) -> np.ndarray:
        """τ_f(q̇, q̈) = b ⊙ q̇ + f_c ⊙ σ((q̇ + T ⊙ q̈) / v_s), for q̇ and q̈ ``(nv,)`` or
        ``(N, nv)`` (rad/s, rad/s²); N·m. ``a`` may be left out when T = 0.

        Raises:
            ConfigError: T ≠ 0 and no q̈ given.
        """
        if self.is_plain:
            return self._b * v + self._fc * np.tanh(v / self._vs)
        if a is None and np.any(self._T):
            raise ConfigError(
                f"FrictionModel: the law has a lead T = {self.lead!r} s, so its torque needs q̈ as well as q̇; "
                "pass the acceleration (torque(v, a))"
            )
        x = v if a is None else v + self._T * a
        return self._b * v + self._fc * smooth_sign(x / self._vs, self._ramp)

    def check_size(self, nv: int, what: str) -> None:
        """Raise :class:`ConfigError` unless the model has ``nv`` joints (``what`` names the other side)."""
        if self.n != nv:
            raise ConfigError(f"the friction model has {self.n} joints but {what} has {nv}; give one value per joint")

    def to_dict(self) -> dict:
        """JSON-ready: the law, b, f_c and v_s (and T and σ unless the law is plain)."""
        out: dict[str, object] = {
            "law": LAW if self.is_plain else LAW_GENERAL,
            "damping": list(self.damping),
            "coulomb": list(self.coulomb),
            "velocity_scale": list(v_s) if isinstance(v_s := self.velocity_scale, tuple) else v_s,
        }
        if not self.is_plain:
            out["lead"] = list(T) if isinstance(T := self.lead, tuple) else T
            out["shape"] = list(sh) if isinstance(sh := self.shape, tuple) else sh
        return out


def _velocity_scale(value: object, nv: int) -> np.ndarray:
    """v_s as a 0-d array (one number) or ``(nv,)`` (one per joint), every entry finite and > 0."""
    bad = ConfigError(
        f"FrictionModel: velocity_scale must be a positive speed in rad/s, or one per joint ({nv}), got {value!r}"
    )
    arr = _one_or_per_joint(value, nv, bad)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise bad
    return arr


def _lead(value: object, nv: int) -> np.ndarray:
    """T as a 0-d array (one number) or ``(nv,)`` (one per joint), every entry finite (s)."""
    bad = ConfigError(
        f"FrictionModel: lead must be a finite time in s (of either sign), or one per joint ({nv}), got {value!r}"
    )
    arr = _one_or_per_joint(value, nv, bad)
    if not np.all(np.isfinite(arr)):
        raise bad
    return arr


def _shape(value: object, nv: int) -> tuple[str | tuple[str, ...], np.ndarray]:
    """σ as given (one name, or a tuple of nv names) and the ramp mask ``(nv,)``."""
    names = value if isinstance(value, (list, tuple)) else (value,)
    if not names or any(n not in SHAPES for n in names) or len(names) not in (1, nv):
        raise ConfigError(
            f"FrictionModel: shape must be one of {', '.join(SHAPES)}, or one per joint ({nv}), got {value!r}"
        )
    ramp = np.broadcast_to(np.array([n == "ramp" for n in names]), (nv,)).copy()
    return (tuple(names) if isinstance(value, (list, tuple)) else str(value)), ramp


def _one_or_per_joint(value: object, nv: int, bad: ConfigError) -> np.ndarray:
    """``value`` as a 0-d array (a number) or ``(nv,)`` (a sequence of nv numbers); else ``bad``."""
    if isinstance(value, bool):
        raise bad
    if isinstance(value, (int, float)):
        return np.array(float(value))
    if not isinstance(value, (list, tuple, np.ndarray)) or any(isinstance(x, bool) for x in np.ravel(value)):
        raise bad
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise bad from None
    if arr.size != nv:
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


__all__ = ["DEFAULT_VELOCITY_SCALE", "LAW", "LAW_GENERAL", "SHAPES", "FrictionModel", "smooth_sign"]
