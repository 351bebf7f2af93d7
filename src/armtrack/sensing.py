"""What the controller actually gets from the encoders: quantised, noisy samples of q.

A :class:`Sensor` maps the true configuration at a sample to the measured one. It is used by
the sampled loop (``simulate(..., mode="sampled", sensor=...)``); the continuous mode is the
paper's idealisation and measures q exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from armtrack.errors import ConfigError, ShapeError
from armtrack.robot import Robot


@dataclass(frozen=True)
class Encoder:
    """Joint encoders: quantisation to ``resolution`` and additive Gaussian noise.

    The measured joint coordinate is ``θ_meas = Q(θ + n)``, with n ~ N(0, noise_std²) drawn
    independently per joint and sample from a generator seeded with ``seed``, and
    Q(x) = resolution · round(x / resolution) (no quantisation when resolution is 0).

    Attributes:
        resolution: quantisation step (rad, or m for prismatic joints); e.g. a 14-bit
            encoder has 2π / 2¹⁴ ≈ 3.8e-4 rad. Scalar or one per joint.
        noise_std: standard deviation of the noise (rad). Scalar or one per joint.
        seed: seed of the noise generator; the simulator draws a fresh generator from it
            at the start of every run, so runs are reproducible.
    """

    resolution: float | tuple[float, ...] = 0.0
    noise_std: float | tuple[float, ...] = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("resolution", "noise_std"):
            value = getattr(self, name)
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                arr = np.full(1, np.nan)
            if arr.ndim > 1 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ConfigError(f"Encoder: {name} must be finite and ≥ 0, one number or one per joint; got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ConfigError(f"Encoder: seed must be an integer, got {self.seed!r}")

    @classmethod
    def bits(cls, bits: int, noise_std: float = 0.0, seed: int = 0) -> Encoder:
        """An encoder of ``bits`` bits per revolution (resolution 2π / 2^bits)."""
        try:
            whole = not isinstance(bits, bool) and int(bits) == bits >= 1
        except (TypeError, ValueError, OverflowError):
            whole = False
        if not whole:
            raise ConfigError(f"Encoder.bits: bits must be a positive integer, got {bits!r}")
        return cls(resolution=2 * np.pi / 2 ** int(bits), noise_std=noise_std, seed=seed)

    def generator(self) -> np.random.Generator:
        """A fresh noise generator seeded with ``seed`` (one per run)."""
        return np.random.default_rng(self.seed)

    def measure(self, robot: Robot, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The measured configuration ``(nq,)`` for the true configuration ``q`` ``(nq,)``."""
        model = robot.model
        neutral = pin.neutral(model)
        theta = pin.difference(model, neutral, q)
        std = self._per_joint("noise_std", robot)
        if np.any(std > 0):
            theta = theta + std * rng.standard_normal(theta.shape)
        res = self._per_joint("resolution", robot)
        step = np.where(res > 0, res, 1.0)
        theta = np.where(res > 0, step * np.round(theta / step), theta)
        return pin.integrate(model, neutral, theta)

    def _per_joint(self, name: str, robot: Robot) -> np.ndarray:
        """``resolution`` or ``noise_std`` as an ``(nv,)`` array."""
        value = np.asarray(getattr(self, name), dtype=float)
        if value.ndim == 1 and value.shape != (robot.nv,):
            raise ShapeError(
                f"Encoder: {name} has {value.size} entries but robot '{robot.name}' has {robot.nv} joints "
                f"{list(robot.joint_names)}; give one number or one per joint"
            )
        return np.broadcast_to(value, (robot.nv,))

    def describe(self) -> dict:
        return {
            "sensor": "Encoder",
            "resolution": np.asarray(self.resolution).tolist(),
            "noise_std": np.asarray(self.noise_std).tolist(),
            "seed": self.seed,
        }
