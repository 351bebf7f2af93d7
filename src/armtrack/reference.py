"""The reference at one instant, as controllers and observers receive it."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Reference(NamedTuple):
    """Desired motion at time t.

    Attributes:
        q: desired configuration q_d, shape ``(nq,)``.
        v: desired velocity q̇_d, shape ``(nv,)`` (rad/s).
        a: desired acceleration q̈_d, shape ``(nv,)`` (rad/s²).
    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
