"""The unit of every joint quantity, per joint type: the one place that knows them.

A revolute or continuous joint moves by an angle, a prismatic joint by a length, so each
quantity of eq. (1) has one unit per joint type:

==============  ===================  ==================
quantity        revolute/continuous  prismatic
==============  ===================  ==================
position        rad                  m
velocity        rad/s                m/s
acceleration    rad/s²               m/s²
effort          N·m                  N
effort_rate     N·m/s                N/s
damping         N·m·s/rad            N·s/m
inertia         kg·m²                kg
==============  ===================  ==================

(``damping`` is also the unit of K1 of eq. 14, which maps a velocity error to a torque;
``inertia`` that of a diagonal entry M_jj of the mass matrix and of an armature.) A quantity
over several joints — a norm ‖q − q_d‖, an axis shared by all joints — has the common unit
when every joint has the same one, and lists both otherwise (``"rad, m"``).

Everything that prints or draws a joint quantity asks :class:`JointUnits` (figures, the
command line's summaries, limit errors, the encoder's resolution).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

#: joint types of a fixed-base arm (as :class:`armtrack.robot.Joint` names them)
KINDS = ("revolute", "continuous", "prismatic")

#: quantity -> (unit of a rotational joint, unit of a prismatic joint)
UNITS: dict[str, tuple[str, str]] = {
    "position": ("rad", "m"),
    "velocity": ("rad/s", "m/s"),
    "acceleration": ("rad/s²", "m/s²"),
    "effort": ("N·m", "N"),
    "effort_rate": ("N·m/s", "N/s"),
    "damping": ("N·m·s/rad", "N·s/m"),
    "inertia": ("kg·m²", "kg"),
}


def unit(kind: str, quantity: str) -> str:
    """The unit of ``quantity`` (a key of :data:`UNITS`) on a joint of type ``kind``."""
    if quantity not in UNITS:
        raise KeyError(f"unknown joint quantity {quantity!r}; known: {', '.join(UNITS)}")
    return UNITS[quantity][1 if kind == "prismatic" else 0]


@dataclass(frozen=True)
class JointUnits:
    """The units of the joints of one arm, in velocity order.

    Attributes:
        kinds: the type of each joint, ``(nv,)`` entries of :data:`KINDS`.
    """

    kinds: tuple[str, ...]

    @classmethod
    def of(cls, source: object) -> JointUnits:
        """The units of a :class:`~armtrack.robot.Robot` (its ``joints``), of anything with
        ``joint_kinds`` (a result), or of a sequence of joint types."""
        joints = getattr(source, "joints", None)
        if joints is not None:
            return cls(tuple(j.kind for j in joints))
        kinds = getattr(source, "joint_kinds", source)
        if isinstance(kinds, str) or not isinstance(kinds, Sequence):
            raise TypeError(f"JointUnits.of: expected a robot, a result or joint types, got {source!r}")
        return cls(tuple(str(k) for k in kinds))

    @property
    def any_prismatic(self) -> bool:
        """Whether some joint is prismatic."""
        return "prismatic" in self.kinds

    def joint(self, j: int, quantity: str = "position") -> str:
        """The unit of ``quantity`` on joint ``j`` (velocity index)."""
        return unit(self.kinds[j], quantity)

    def per_joint(self, quantity: str = "position") -> tuple[str, ...]:
        """The unit of ``quantity`` on every joint."""
        return tuple(unit(k, quantity) for k in self.kinds)

    def common(self, quantity: str = "position", joints: Sequence[int] | None = None) -> str:
        """The unit of ``quantity`` shared by ``joints`` (default all): ``"rad"``, ``"m"``, or
        both (``"rad, m"``) when rotational and prismatic joints are mixed."""
        chosen = range(len(self.kinds)) if joints is None else joints
        found = list(dict.fromkeys(self.joint(j, quantity) for j in chosen))
        return ", ".join(found) if found else UNITS[quantity][0]

    def value(self, x: float, j: int, quantity: str = "position", fmt: str = ".6g") -> str:
        """``x`` with the unit of joint ``j``: ``"0.45 m"``, ``"1.2 rad"``."""
        return f"{x:{fmt}} {self.joint(j, quantity)}"


def joint_units(source: object) -> JointUnits:
    """:meth:`JointUnits.of` as a function."""
    return JointUnits.of(source)


__all__ = ["KINDS", "UNITS", "JointUnits", "joint_units", "unit"]
