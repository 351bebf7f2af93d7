"""The controller interface: a torque law τ(t, q, q̂̇, reference).

Per-sample and batch forms (what the sample period, :class:`armtrack.simulation.period.Period`, calls):

* :meth:`Controller.start` gives the object whose ``torque`` the sampled loop calls once per
  sample (default: the controller itself; a controller may return a leaner or compiled form
  with the same numbers, or a per-run object if it has internal state);
* :meth:`Controller.start_batch` gives a :class:`ControllerBatch` for N runs on ``(N, nv)``
  arrays. The default, :class:`LoopedControllerBatch`, calls each member's ``torque`` one run
  at a time, so every controller runs in a batch; a controller may return a vectorised form.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from armtrack.parts.compiled import ControllerForm
from armtrack.reference import Reference
from armtrack.robot import Robot


class ControllerRun(Protocol):
    """What the sampled loop calls once per sample: ``torque(t, q, v_hat, ref) -> τ (nv,)``."""

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray: ...


class Controller(ABC):
    """Torque law. Inputs: time t (s), measured configuration q ``(nq,)``, velocity
    estimate q̂̇ ``(nv,)`` (rad/s) and the reference; output τ ``(nv,)`` (N·m)."""

    @abstractmethod
    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        """The joint torque τ ``(nv,)``."""

    def describe(self) -> dict:
        """A JSON-ready description (name and gains) for results and summaries."""
        return {"controller": type(self).__name__}

    def start(self, h: float) -> ControllerRun:
        """This controller over one sampled run of period h (s). Default: the controller itself."""
        return self

    def native_form(self) -> ControllerForm | None:
        """This controller's compiled form for the C++ sample period (one of the dataclasses of
        :mod:`armtrack.parts.compiled`, run by :mod:`armtrack.simulation.native`), or None when
        it has none (the default): the loop then runs this controller in Python."""
        return None

    def start_batch(self, members: Sequence[Controller], robot: Robot, h: float) -> ControllerBatch:
        """The controllers ``members`` over N runs of ``robot`` (joint coordinates, ``(N, nv)``).
        Default: :class:`LoopedControllerBatch`; a controller class may return a vectorised
        form when every member is of its kind."""
        return LoopedControllerBatch(members, robot, h)


class ControllerBatch(ABC):
    """N runs of controllers: measurements Y (joint coordinates) and q̂̇ ``(N, nv)``; ``ref.q``
    holds θ_d, ``(nv,)`` shared or ``(N, nv)``."""

    @abstractmethod
    def torque(self, t: float, Y: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        """τ ``(N, nv)``; ``t`` is the common time (s) or ``(N,)`` one time per run."""

    @abstractmethod
    def keep(self, mask: np.ndarray) -> None:
        """Drop the runs where ``mask`` ``(N,)`` is False."""

    def use_threads(self, num_threads: int, max_threads: int) -> None:
        """Threads for parallel Pinocchio calls, if the form uses any (default: ignored)."""
        return None


class LoopedControllerBatch(ControllerBatch):
    """Any controllers in a batch, one ``torque`` call per run."""

    def __init__(self, members: Sequence[Controller], robot: Robot, h: float) -> None:
        self.robot = robot
        self.runs = [m.start(h) for m in members]
        #: some member has a state of its own: the loop calls :meth:`advance` after each sample
        self.stateful = any(getattr(r, "stateful", False) for r in self.runs)

    def torque(self, t, Y, v_hat, ref):
        conf = self.robot.to_configuration
        out = np.empty_like(v_hat)
        for i, run in enumerate(self.runs):
            th = ref.q if ref.q.ndim == 1 else ref.q[i]
            v = ref.v if ref.v.ndim == 1 else ref.v[i]
            a = ref.a if ref.a.ndim == 1 else ref.a[i]
            ti = t if np.ndim(t) == 0 else float(t[i])
            out[i] = run.torque(ti, conf(Y[i]), v_hat[i], Reference(conf(th), v, a))
        return out

    def advance(self, t, Y, ref, tau, ref_next, v_hat) -> None:
        """The stateful members' discrete rule over one period (τ ``(N, nv)`` as delivered)."""
        conf = self.robot.to_configuration
        for i, run in enumerate(self.runs):
            if getattr(run, "stateful", False):
                ti = t if np.ndim(t) == 0 else float(t[i])
                run.advance(ti, conf(Y[i]), _one(ref, i, conf), tau[i], _one(ref_next, i, conf), v_hat[i])  # type: ignore[attr-defined]  # a StatefulRun

    def keep(self, mask):
        self.runs = [r for r, k in zip(self.runs, mask, strict=True) if k]


def _one(ref: Reference, i: int, conf) -> Reference:
    """Run i's reference (configuration form) from a batch reference of θ_d."""
    th = ref.q if ref.q.ndim == 1 else ref.q[i]
    v = ref.v if ref.v.ndim == 1 else ref.v[i]
    a = ref.a if ref.a.ndim == 1 else ref.a[i]
    return Reference(conf(th), v, a)
