"""Values a comparison's tables may write relative to the arm they run on.

A scheme's or scenario's tables are the ``[controller]``, ``[observer]``, ``[plant]``,
``[sensor]``, ``[actuator]`` and ``[model]`` tables of an experiment file, built by the same
registry. A comparison runs them on every robot, so a few values may be written for "the arm
at hand"; they are replaced, for each robot, before the tables are built:

==============================  ========================================================================
written                         value for the robot case (:class:`~armtrack.compare.robots.RobotCase`)
==============================  ========================================================================
``"case:EXPR"``                 the case's gains: ``EXPR`` of ``Lambda1`` (1/s), ``K1`` (N·m·s/rad), both ``(nv, nv)``,
                                numbers, ``*`` (matrix product, or scaling) and ``+`` (a number c in a
                                sum is c·I), e.g. ``"case:K1*Lambda1"``, ``"case:Lambda1 + 30"``
``"effort"``, ``"effort:s"``    s × the case's effort limits τ_max ``(nv,)`` (N·m; s = 1 by default)
``"cycle:a;b;…"``               a, b, … repeated over the joints (``"cycle:1.2;0.8"``: 1.2, 0.8, 1.2 …)
``"encoder_variance"``          the scenario sensor's reading-error variance Δ²/12 + σ² per joint
                                (rad²; at least 1e-12, 1e-12 without a sensor): for a Kalman filter's R
==============================  ========================================================================
"""

from __future__ import annotations

import ast
import re
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from armtrack.errors import ConfigError

#: the prefix of a case gain expression and the names it may use
CASE = "case:"
CASE_NAMES = ("Lambda1", "K1")
EFFORT = "effort"
CYCLE = "cycle:"
ENCODER_VARIANCE = "encoder_variance"
#: the smallest measurement variance (rad²) given to a filter, for exact measurements
VARIANCE_FLOOR = 1e-12

_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"


def is_notation(value: object) -> bool:
    """Whether ``value`` is written relative to the arm (see the module table)."""
    if not isinstance(value, str):
        return False
    text = value.strip()
    return text.startswith((CASE, CYCLE)) or text == ENCODER_VARIANCE or re.fullmatch(r"effort(:.*)?", text) is not None


def check(value: str, where: str) -> None:
    """Refuse a malformed notation before anything runs (nothing is evaluated).

    Raises:
        ConfigError: naming ``where``, what was written and the forms accepted.
    """
    text = value.strip()
    if text.startswith(CASE):
        _expression(text[len(CASE) :], where)
    elif text.startswith(CYCLE):
        _numbers(text[len(CYCLE) :], where)
    elif text.startswith(EFFORT) and text != EFFORT and not re.fullmatch(rf"effort:{_NUMBER}", text):
        raise ConfigError(f"{where}: {value!r}: write 'effort' or 'effort:s' with s a number (s × τ_max)")


def resolve(
    table: Mapping[str, Any], case: Any, where: str, variance: Callable[[], np.ndarray] | None = None
) -> dict[str, Any]:
    """``table`` with every notation replaced by its value for ``case``.

    Args:
        table: a part's table (``type`` and its keys).
        case: the :class:`~armtrack.compare.robots.RobotCase` the run is on.
        where: the table's place, for messages.
        variance: the scenario sensor's reading-error variance ``(nv,)`` (rad²), asked for only
            when the table writes ``"encoder_variance"``; None: no sensor.
    """
    out = {}
    for key, value in table.items():
        out[key] = _value(value, case, f"{where} {key}", variance) if is_notation(value) else value
    return out


def _value(value: str, case: Any, where: str, variance: Callable[[], np.ndarray] | None) -> Any:
    text = value.strip()
    nv = case.robot.nv
    if text.startswith(CASE):
        tree = _expression(text[len(CASE) :], where)
        if isinstance(tree, ast.Name):  # the case's own gain, as it is
            return getattr(case, tree.id)
        return _evaluate(tree, case, nv)
    if text.startswith(CYCLE):
        items = _numbers(text[len(CYCLE) :], where)
        return [items[i % len(items)] for i in range(len(case.robot.joint_names))]
    if text == ENCODER_VARIANCE:
        if variance is None:
            return [VARIANCE_FLOOR] * nv
        return np.maximum(variance(), VARIANCE_FLOOR).tolist()
    check(value, where)
    scale = 1.0 if text == EFFORT else float(text[len(EFFORT) + 1 :])
    return (scale * np.asarray(case.effort_limits, dtype=float)).tolist()


def _numbers(text: str, where: str) -> list[float]:
    items = [s.strip() for s in text.split(";")]
    if not items or not all(re.fullmatch(_NUMBER, s) for s in items):
        raise ConfigError(f"{where}: 'cycle:{text}': write numbers separated by ';', e.g. 'cycle:1.2;0.8'")
    return [float(s) for s in items]


def _expression(text: str, where: str) -> ast.expr:
    """The parsed expression of ``"case:EXPR"``, checked to use only the allowed names and operators."""
    try:
        tree = ast.parse(text.strip(), mode="eval").body
    except SyntaxError:
        tree = None
    if tree is None or not all(_allowed(node) for node in ast.walk(tree)):
        raise ConfigError(
            f"{where}: 'case:{text}': write an expression of {', '.join(CASE_NAMES)} and numbers with * and +, "
            "e.g. 'case:K1', 'case:K1*Lambda1', 'case:Lambda1 + 30'"
        )
    return tree


def _allowed(node: ast.AST) -> bool:
    if isinstance(node, ast.Name):
        return node.id in CASE_NAMES
    if isinstance(node, ast.Constant):
        return isinstance(node.value, (int, float)) and not isinstance(node.value, bool)
    return isinstance(node, (ast.BinOp, ast.Add, ast.Mult, ast.Load))


def _evaluate(node: ast.expr, case: Any, nv: int) -> Any:
    """A matrix ``(nv, nv)`` or a number: ``*`` is the matrix product (or scaling), ``+`` adds
    c·I for a number c."""
    if isinstance(node, ast.Name):
        return np.array(getattr(case, node.id).matrix)
    if isinstance(node, ast.Constant):
        return float(node.value)
    if not isinstance(node, ast.BinOp):  # _expression admits no other node
        raise ConfigError(f"case expression: unexpected {ast.dump(node)}")
    a, b = _evaluate(node.left, case, nv), _evaluate(node.right, case, nv)
    if isinstance(node.op, ast.Mult):
        return a @ b if isinstance(a, np.ndarray) and isinstance(b, np.ndarray) else a * b
    if isinstance(a, np.ndarray) and not isinstance(b, np.ndarray):
        return a + b * np.eye(nv)
    if isinstance(b, np.ndarray) and not isinstance(a, np.ndarray):
        return a * np.eye(nv) + b
    return a + b


__all__ = ["CASE", "ENCODER_VARIANCE", "VARIANCE_FLOOR", "check", "is_notation", "resolve"]
