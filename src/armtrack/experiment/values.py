"""The values an experiment file writes for gains and states: the gains' notation (a number
× I, per-joint text ``"a;b"``, a matrix, ``"mdiag:s"``) and a state as a name, ``"offset:X"`` or
numbers, each turned into arrays for one robot.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from armtrack._validation import number
from armtrack.errors import ConfigError
from armtrack.gains import MDIAG, Gain
from armtrack.robot import Robot
from armtrack.trajectories.spec import per_joint

#: what a file may write for a gain: a number (× I), per-joint values or text, a matrix, "mdiag:s"
GainValue = float | str | Sequence[float] | Sequence[Sequence[float]]
#: what a file may write for a state: a name ("reference", "zero", …), "offset:X" or numbers
StateValue = str | float | Sequence[float]


def resolve_gain(name: str, value: GainValue, robot: Robot, q0: np.ndarray, *, mass_scaled: bool | None = None) -> Gain:
    """The gain matrix ``(nv, nv)`` that ``value`` describes for ``robot``.

    * a number s → s·I; a per-joint list or text ``"a;b;…"`` → diag(a, b, …);
    * a list of lists → that matrix;
    * ``"mdiag:s"`` (K1, or a part's gain declared ``Kind.MASS_GAIN``; ``mass_scaled``
      overrides) → K1 = s·diag(M_11(q0), …, M_nn(q0)), s a number or per joint.
      The product K1_jj / M_jj = s is then the same on every joint, which keeps light wrists
      (e.g. the Panda's, M_77 ≈ 0.007 kg·m²) stable in a sampled loop.

    Raises:
        ConfigError: ``mdiag`` on Λ1 or L_d, text that is not numbers, a wrong count.
        GainError: a matrix that is not symmetric positive definite of size nv.
    """
    where = f"gain {name}"
    if isinstance(value, str) and value.strip().startswith(MDIAG):
        if not (name == "K1" if mass_scaled is None else mass_scaled):
            raise ConfigError(
                f"{where}: '{MDIAG}' scales by the mass matrix and applies to K1 only (N·m·s/rad); "
                f"{name} is a rate in 1/s, give it a number or one value per joint"
            )
        scale = per_joint(value.strip()[len(MDIAG) :], robot, where)
        return Gain.of(np.diag(scale * np.diag(robot.mass_matrix(q0))), robot.nv, name)
    if isinstance(value, (list, tuple)) and value and all(isinstance(row, (list, tuple)) for row in value):
        rows = [[number(x, where) for x in row] for row in value]
        return Gain.of(rows, robot.nv, name)
    values = per_joint(value, robot, where)
    return Gain.of(values, robot.nv, name)


def state_coordinates(
    value: StateValue, robot: Robot, base: np.ndarray | None, name: str, named: Mapping[str, np.ndarray]
) -> np.ndarray:
    """Joint coordinates ``(nv,)`` from a state value: a name of ``named``, ``"offset:X"``
    (``base + X``) or numbers."""
    if isinstance(value, str):
        text = value.strip()
        if text in named:
            return np.array(named[text], dtype=float)
        if text.startswith("offset:") and base is not None:
            return base + per_joint(text[len("offset:") :], robot, f"{name} offset")
        if not text[:1].isdigit() and text[:1] not in "-+.":
            forms = [*map(repr, named), *(["'offset:X'"] if base is not None else []), "joint values 'a;b;…'"]
            raise ConfigError(f"{name}: unknown value {value!r}; valid: {', '.join(forms)}")
    return per_joint(value, robot, name)


def is_whole(x: float) -> bool:
    return abs(x - round(x)) <= 1e-9 * max(1.0, abs(x))
