"""What the controller actually gets from the encoders: quantised, noisy, delayed samples of q.

A sensor is a stage of the sampled loop (``simulate(..., mode="sampled", sensor=...)``): at
every sample it maps the true configuration to the measured one. The continuous mode is the
paper's idealisation and measures q exactly.

Stage interface (also used by :mod:`armtrack.parts.actuators.actuator`): a frozen description
(:class:`Encoder`) whose :meth:`Encoder.start` gives a per-run, stateful
:class:`SensorRun` (noise generator, delay line, counters) with ``measure(t, q)`` per sample
and ``report()`` — what the stage did, stored in ``result.info["sensor"]``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import ConfigError, ShapeError
from armtrack.parts.compiled import EncoderForm
from armtrack.parts.parameters import Kind, declare
from armtrack.robot import Robot


@dataclass(frozen=True)
class Encoder:
    """Joint encoders: quantisation to ``resolution``, additive Gaussian noise, a delay of k samples.

    The measured joint coordinate at sample k is ``θ_meas,k = Q(θ_{k−d} + n)``, with
    n ~ N(0, noise_std²) drawn independently per joint and sample from a generator seeded
    with ``seed``, Q(x) = resolution · round(x / resolution) (no quantisation when resolution
    is 0) and d = ``delay`` samples (before the first d samples the encoder repeats θ₀).

    Attributes:
        resolution: quantisation step (rad, or m for prismatic joints); e.g. a 14-bit
            encoder has 2π / 2¹⁴ ≈ 3.8e-4 rad. Scalar or one per joint.
        noise_std: standard deviation of the noise (rad, or m). Scalar or one per joint.
        seed: seed of the noise generator; the simulator draws a fresh generator from it
            at the start of every run, so runs are reproducible.
        delay: measurement delay in whole samples (≥ 0).
        full_scale: set by :meth:`bits` and :meth:`counts` (0 otherwise): the encoder's counts
            over its full scale, one revolution of a revolute or continuous joint and the whole
            travel of a prismatic joint. Then ``resolution`` = 2π / full_scale is the rotational
            step, and a prismatic joint's step is its travel (upper − lower limit, m) /
            full_scale — an absolute linear encoder of that many counts over its stroke.
            :meth:`resolution_for` gives each joint's step.
    """

    resolution: float | tuple[float, ...] = 0.0
    noise_std: float | tuple[float, ...] = 0.0
    seed: int = 0
    delay: int = 0
    full_scale: int = 0

    #: the keys of a ``[sensor]`` table (:meth:`from_parameters`) and how a file writes them
    PARAMETERS = declare(
        bits=Kind.INT,
        counts_per_rev=Kind.INT,
        resolution=Kind.PER_JOINT,
        noise=Kind.PER_JOINT,
        delay=Kind.INT,
        seed=Kind.INT,
    )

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
        if isinstance(self.delay, bool) or not isinstance(self.delay, (int, np.integer)) or self.delay < 0:
            raise ConfigError(f"Encoder: delay must be a whole number of samples ≥ 0, got {self.delay!r}")
        n = self.full_scale
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ConfigError(f"Encoder: full_scale must be a whole number of counts ≥ 0, got {n!r}")

    @classmethod
    def bits(cls, bits: int, noise_std: float = 0.0, seed: int = 0, delay: int = 0) -> Encoder:
        """An encoder of ``bits`` bits per revolution (resolution 2π / 2^bits rad), or over the
        travel of a prismatic joint (travel / 2^bits m); see ``full_scale``."""
        try:
            whole = not isinstance(bits, bool) and int(bits) == bits >= 1
        except (TypeError, ValueError, OverflowError):
            whole = False
        if not whole:
            raise ConfigError(f"Encoder.bits: bits must be a positive integer, got {bits!r}")
        return cls(
            resolution=2 * np.pi / 2 ** int(bits),
            noise_std=noise_std,
            seed=seed,
            delay=delay,
            full_scale=2 ** int(bits),
        )

    @classmethod
    def counts(cls, counts_per_rev: int, noise_std: float = 0.0, seed: int = 0, delay: int = 0) -> Encoder:
        """An encoder of ``counts_per_rev`` counts per revolution (resolution 2π / counts rad), or
        over the travel of a prismatic joint (travel / counts m); see ``full_scale``."""
        try:
            whole = not isinstance(counts_per_rev, bool) and int(counts_per_rev) == counts_per_rev >= 1
        except (TypeError, ValueError, OverflowError):
            whole = False
        if not whole:
            raise ConfigError(f"Encoder.counts: counts_per_rev must be a positive integer, got {counts_per_rev!r}")
        n = int(counts_per_rev)
        return cls(resolution=2 * np.pi / n, noise_std=noise_std, seed=seed, delay=delay, full_scale=n)

    def resolution_for(self, robot: Robot) -> np.ndarray:
        """Each joint's quantisation step ``(nv,)`` (rad, or m for a prismatic joint): ``resolution``,
        except, when ``full_scale`` is set, travel / full_scale on a prismatic joint.

        Raises:
            ConfigError: ``full_scale`` set and a prismatic joint without a finite travel.
            ShapeError: a per-joint ``resolution`` of the wrong length.
        """
        res = np.array(self._per_joint("resolution", robot), dtype=float)
        if not self.full_scale:
            return res
        lo, hi = robot.position_limits
        for j, kind in enumerate(robot.units.kinds):
            if kind != "prismatic":
                continue
            travel = hi[j] - lo[j]
            if not (np.isfinite(travel) and travel > 0):
                raise ConfigError(
                    f"Encoder: {self.full_scale} counts over the travel of prismatic joint '{robot.joint_names[j]}', "
                    f"but it has no travel (limits [{lo[j]:g}, {hi[j]:g}] m); give its step in metres instead "
                    "(resolution, one value per joint; [sensor] resolution)"
                )
            res[j] = travel / self.full_scale
        return res

    @classmethod
    def from_parameters(
        cls,
        robot: Robot,
        *,
        bits: int | None = None,
        counts_per_rev: int | None = None,
        resolution: object = None,
        noise: object = 0.0,
        delay: int = 0,
        seed: int = 0,
    ) -> Encoder:
        """The encoder of a ``[sensor]`` table: one of ``bits`` (per revolution),
        ``counts_per_rev`` or ``resolution`` (rad, one or per joint; none: exact), ``noise`` σ
        (rad, one or per joint), ``delay`` (samples) and ``seed``; sized for ``robot``'s joints."""
        given = [k for k, v in (("bits", bits), ("counts_per_rev", counts_per_rev), ("resolution", resolution))
                 if v is not None]  # fmt: skip
        if len(given) > 1:
            raise ConfigError(f"give one of bits, counts_per_rev or resolution, not {given}")
        common = {
            "noise_std": _as_field(noise),
            "seed": _validation.integer(seed, "seed", minimum=0, expected="a whole number ≥ 0", whole_floats=False),
            "delay": _validation.integer(
                delay, "delay", minimum=0, expected="a whole number ≥ 0 samples", whole_floats=False
            ),
        }
        if bits is not None:
            enc = cls.bits(_validation.integer(bits, "bits", minimum=1, expected="a whole number ≥ 1 bits"), **common)
        elif counts_per_rev is not None:
            counts = _validation.integer(counts_per_rev, "counts_per_rev", minimum=1, expected="a whole number ≥ 1")
            enc = cls.counts(counts, **common)
        else:
            enc = cls(resolution=0.0 if resolution is None else _as_field(resolution), **common)
        enc.start(robot)  # per-joint values sized for the robot's joints
        return enc

    def error_variance(self, robot: Robot) -> np.ndarray:
        """Variance of the reading error per joint ``(nv,)`` (rad²): quantisation Δ²/12 plus noise σ²."""
        return self._per_joint("resolution", robot) ** 2 / 12.0 + self._per_joint("noise_std", robot) ** 2

    def generator(self) -> np.random.Generator:
        """A fresh noise generator seeded with ``seed`` (one per run)."""
        return np.random.default_rng(self.seed)

    def measure(self, robot: Robot, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The measured configuration ``(nq,)`` for the true configuration ``q`` ``(nq,)``
        (quantisation and noise; the delay is the per-run :class:`SensorRun`'s)."""
        model = robot.model
        neutral = pin.neutral(model)
        theta = self.measure_coordinates(robot, pin.difference(model, neutral, q), rng)
        return pin.integrate(model, neutral, theta)

    def measure_coordinates(
        self, robot: Robot, theta: np.ndarray, rng: np.random.Generator, resolution: np.ndarray | None = None
    ) -> np.ndarray:
        """Quantised, noisy joint coordinates ``(nv,)`` or ``(N, nv)`` for the true ones
        (``resolution``: :meth:`resolution_for` of ``robot``, computed here when not given)."""
        std = self._per_joint("noise_std", robot)
        if np.any(std > 0):
            theta = theta + std * rng.standard_normal(theta.shape)
        res = self.resolution_for(robot) if resolution is None else resolution
        if np.any(res > 0):
            step = np.where(res > 0, res, 1.0)
            theta = np.where(res > 0, step * np.round(theta / step), theta)
        return theta

    def _per_joint(self, name: str, robot: Robot) -> np.ndarray:
        """``resolution`` or ``noise_std`` as an ``(nv,)`` array."""
        value = np.asarray(getattr(self, name), dtype=float)
        if value.ndim == 1 and value.shape != (robot.nv,):
            raise ShapeError(
                f"Encoder: {name} has {value.size} entries but robot '{robot.name}' has {robot.nv} joints "
                f"{list(robot.joint_names)}; give one number or one per joint"
            )
        return np.broadcast_to(value, (robot.nv,))

    def noise(self, robot: Robot, n_samples: int) -> np.ndarray | None:
        """σ ⊙ n for samples 0 … n_samples − 1 ``(n_samples, nv)``, drawn from a fresh generator
        exactly as a run draws them one sample at a time (None without noise)."""
        std = self._per_joint("noise_std", robot)
        if not np.any(std > 0):
            return None
        return std * self.generator().standard_normal((n_samples, robot.nv))

    def native_form(self, robot: Robot) -> EncoderForm:
        """The encoder for the compiled sample period: resolution ``(nv,)`` and delay (the noise
        comes from :meth:`noise`)."""
        return EncoderForm(resolution=self.resolution_for(robot), delay=int(self.delay))

    def start(self, robot: Robot) -> SensorRun:
        """A per-run encoder (fresh noise generator, empty delay line)."""
        self.resolution_for(robot)
        self._per_joint("noise_std", robot)
        return EncoderRun(self, robot)

    def start_batch(self, robot: Robot, n_runs: int) -> SensorRun:
        """N runs at once on joint coordinates ``(N, nv)``; each run has its own generator
        seeded with ``seed``, so run i measures what a single run with this encoder would."""
        return EncoderBatch(self, robot, n_runs)

    def describe(self) -> dict:
        return {
            "type": "encoder",
            "resolution": np.asarray(self.resolution).tolist(),
            "full_scale": self.full_scale,
            "noise_std": np.asarray(self.noise_std).tolist(),
            "seed": self.seed,
            "delay": self.delay,
        }


def _as_field(value: object) -> float | tuple[float, ...]:
    """A per-joint value as a frozen field: one float, or a tuple of floats."""
    arr = np.asarray(value, dtype=float)
    return float(arr) if arr.ndim == 0 else tuple(float(x) for x in arr)


class SensorRun:
    """One run of a sensor stage: ``measure(t, q) -> q_meas`` per sample, then ``report()``.

    Single runs measure configurations ``(nq,)``; batch forms joint coordinates ``(N, nv)``
    (and offer ``keep(mask)`` to drop diverged runs)."""

    def measure(self, t: float, q: np.ndarray) -> np.ndarray:
        """The measurement at sample time t of the true q."""
        raise NotImplementedError

    def report(self) -> dict:
        """What the stage did over the run (JSON-ready)."""
        return {}

    def keep(self, mask: np.ndarray) -> None:
        """Batch forms: drop the runs where ``mask`` is False."""


class EncoderRun(SensorRun):
    """An :class:`Encoder` over one run: quantise + noise in joint coordinates, then a FIFO of
    ``delay`` samples."""

    def __init__(self, encoder: Encoder, robot: Robot) -> None:
        self.encoder, self.robot = encoder, robot
        self.resolution = encoder.resolution_for(robot)
        self.rng = encoder.generator()
        self.model = robot.model
        self.neutral = pin.neutral(robot.model)
        self.line: deque[np.ndarray] = deque()
        self.samples = 0
        self.max_error = 0.0

    def measure(self, t, q):
        model = self.model
        theta = pin.difference(model, self.neutral, q)
        meas = self.encoder.measure_coordinates(self.robot, theta, self.rng, self.resolution)
        self.max_error = max(self.max_error, float(np.max(np.abs(meas - theta))))
        self.samples += 1
        self.line.append(meas)
        out = self.line[0] if len(self.line) <= self.encoder.delay else self.line.popleft()
        if len(self.line) > self.encoder.delay:
            self.line.popleft()
        return pin.integrate(model, self.neutral, out)

    def report(self) -> dict:
        return {
            **self.encoder.describe(),
            "resolution_per_joint": self.resolution.tolist(),
            "samples": self.samples,
            "max_quantisation_noise_error": self.max_error,
        }


class EncoderBatch(SensorRun):
    """An :class:`Encoder` over N runs, on joint coordinates ``(N, nv)``."""

    def __init__(self, encoder: Encoder, robot: Robot, n_runs: int) -> None:
        self.encoder, self.robot = encoder, robot
        self.resolution = encoder.resolution_for(robot)
        self.rngs = [encoder.generator() for _ in range(n_runs)]
        self.noisy = bool(np.any(np.asarray(encoder.noise_std) > 0))
        self.line: deque[np.ndarray] = deque()
        self.samples = 0

    def measure(self, t, theta):
        if self.noisy:
            meas = np.array(
                [
                    self.encoder.measure_coordinates(self.robot, th, g, self.resolution)
                    for th, g in zip(theta, self.rngs, strict=True)
                ]
            )
        else:
            meas = self.encoder.measure_coordinates(self.robot, theta, self.rngs[0], self.resolution)
        self.samples += 1
        d = self.encoder.delay
        self.line.append(meas)
        out = self.line[0] if len(self.line) <= d else self.line.popleft()
        if len(self.line) > d:
            self.line.popleft()
        return out

    def keep(self, mask: np.ndarray) -> None:
        self.rngs = [g for g, k in zip(self.rngs, mask, strict=True) if k]
        self.line = deque(x[mask] for x in self.line)

    def report(self) -> dict:
        return {**self.encoder.describe(), "samples": self.samples}
