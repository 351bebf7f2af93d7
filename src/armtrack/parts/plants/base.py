"""The plant interface: the arm the controller drives, as the closed loop sees it.

A plant owns its dynamics and nothing else: no observer, no controller, no sensor. Its state
is the pair (q, q̇): configuration ``(nq,)`` and velocity ``(nv,)``. The loop
(:mod:`armtrack.simulation.period`) uses it in two ways:

* sampled mode: :meth:`Plant.step` advances (q, q̇) over one sample period with the torque
  held (zero-order hold), the last stage of :class:`~armtrack.simulation.period.Period`;
* continuous mode: :meth:`Plant.forward_dynamics` is q̈ in the ODE
  (:class:`~armtrack.simulation.period.ContinuousRhs`).

A plant may offer a vectorised form for many runs at once (:meth:`Plant.start_batch`); a plant
without one still runs in a batch, one run at a time (:class:`LoopedPlantBatch`).

Joint coordinates and configurations: a batch form works on joint coordinates θ ``(N, nv)``
(one unwrapped angle per continuous joint, see ``Robot.to_configuration``), the single-run
form on configurations ``(nq,)``; for revolute and prismatic joints about a zero neutral the
two are the same numbers.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from armtrack.parts.compiled import PinocchioPlantForm
from armtrack.robot import Robot


class Plant(ABC):
    """The arm being controlled: joints, state (q, q̇), forward dynamics and a held-torque step.

    Attributes:
        robot: the plant's :class:`~armtrack.Robot` (its joints: ``nq``, ``nv``,
            ``joint_names``). It need not be the controller's model (model mismatch): the
            controller and observer keep their own ``Robot``.
    """

    robot: Robot

    @property
    def nq(self) -> int:
        return self.robot.nq

    @property
    def nv(self) -> int:
        return self.robot.nv

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.robot.joint_names

    @abstractmethod
    def forward_dynamics(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ ``(nv,)`` (rad/s²) at time t (s) for configuration q ``(nq,)``, velocity q̇ ``(nv,)``
        and applied torque τ ``(nv,)`` (N·m): the continuous-mode ODE is (q̇, q̈)."""

    @abstractmethod
    def step(
        self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float, substeps: int = 1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The state at t + h with τ ``(nv,)`` held over [t, t + h): ``(q⁺ (nq,), q̇⁺ (nv,), dx (nv,))``
        where dx = q⁺ ⊖ q is the tangent displacement (the loop sums it into unwrapped joint
        coordinates). ``substeps``: integrator steps inside the period (the plant's own
        integrator; for :class:`~armtrack.parts.plants.PinocchioPlant` classical RK4)."""

    def start(self, h: float, substeps: int = 1) -> PlantRun:
        """A per-run form of this plant for a sampled loop of period h (s).

        The sampled loop calls ``start`` once per run and then only ``PlantRun.step`` per sample.
        The default binds :meth:`step` to h; a plant may return a form with constants
        precomputed for h (same numbers). Stateful plants (e.g. one that keeps a simulator's
        own data between steps) return a fresh object per run."""
        return _BoundStep(self, h, substeps)

    def start_batch(self, n_runs: int, h: float, substeps: int = 1) -> PlantBatch:
        """A form of this plant advancing ``n_runs`` runs together (see :class:`PlantBatch`).
        Default: :class:`LoopedPlantBatch`, one run at a time through :meth:`start`."""
        return LoopedPlantBatch(self, n_runs, h, substeps)

    def check_step(self, h: float, substeps: int = 1, q: np.ndarray | None = None) -> None:
        """Raise :class:`~armtrack.errors.ConfigError` if the plant cannot be stepped by h (s) in
        ``substeps`` steps near configuration q (e.g. explicit RK4 unstable for a stiff friction
        model). Default: nothing to check."""
        return None

    def native_form(self) -> PinocchioPlantForm | None:
        """This plant's compiled form (:mod:`armtrack.parts.compiled`, run by
        :mod:`armtrack.simulation.native`), or None when it has none (the default)."""
        return None

    def describe(self) -> dict:
        """A JSON-ready description (type and parameters), recorded in ``result.info["plant"]``."""
        return {"type": type(self).__name__}


class PlantRun(ABC):
    """One run of a plant in a sampled loop at a fixed period (made by :meth:`Plant.start`)."""

    @abstractmethod
    def step(
        self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q⁺, q̇⁺, dx)`` one period after t with τ held, as :meth:`Plant.step`."""


class _BoundStep(PlantRun):
    def __init__(self, plant: Plant, h: float, substeps: int) -> None:
        self.plant, self.h, self.substeps = plant, h, substeps

    def step(self, t, q, v, tau):
        return self.plant.step(t, q, v, tau, self.h, self.substeps)


class PlantBatch(ABC):
    """N runs of one plant advanced together; states in joint coordinates θ ``(N, nv)``."""

    @abstractmethod
    def step(
        self, t: float, theta: np.ndarray, v: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(θ⁺, q̇⁺, dθ)``, each ``(N, nv)``, over one period with τ ``(N, nv)`` held."""

    @abstractmethod
    def keep(self, mask: np.ndarray) -> None:
        """Drop the runs where ``mask`` ``(N,)`` is False (they diverged)."""

    def use_threads(self, num_threads: int, max_threads: int) -> None:
        """Threads for parallel Pinocchio calls, if the form uses any (default: ignored)."""
        return None


class LoopedPlantBatch(PlantBatch):
    """The batch form of any plant: one :meth:`Plant.step` per run."""

    def __init__(self, plant: Plant, n_runs: int, h: float, substeps: int = 1) -> None:
        self.plant = plant
        self.runs: list[PlantRun] = [plant.start(h, substeps) for _ in range(n_runs)]
        self.robot = plant.robot

    def step(self, t, theta, v, tau):
        out_th, out_v, out_dx = np.empty_like(theta), np.empty_like(v), np.empty_like(theta)
        for i, run in enumerate(self.runs):
            q = self.robot.to_configuration(theta[i])
            _q, out_v[i], out_dx[i] = run.step(t, q, v[i], tau[i])
            out_th[i] = theta[i] + out_dx[i]
        return out_th, out_v, out_dx

    def keep(self, mask: np.ndarray) -> None:
        self.runs = [r for r, k in zip(self.runs, mask, strict=True) if k]
