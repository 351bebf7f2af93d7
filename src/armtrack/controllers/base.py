"""The controller interface: a torque law τ(t, q, q̂̇, reference)."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from armtrack.reference import Reference


class Controller(ABC):
    """Torque law. Inputs: time t (s), measured configuration q ``(nq,)``, velocity
    estimate q̂̇ ``(nv,)`` (rad/s) and the reference; output τ ``(nv,)`` (N·m)."""

    @abstractmethod
    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        """The joint torque τ ``(nv,)``."""

    def describe(self) -> dict:
        """A JSON-ready description (name and gains) for results and summaries."""
        return {"controller": type(self).__name__}
