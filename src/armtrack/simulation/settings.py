"""How a simulation runs, validated once: the settings of :func:`armtrack.simulate` and of
:func:`armtrack.simulation.simulate_batch`.

The parts of a loop (controller, observer, plant, sensor, actuator) and its initial state are
the functions' arguments; everything else (duration, mode, rate, recording, tolerances,
integrator, divergence bound, checks, progress) is a frozen settings object, checked when it is
built::

    settings = SimulationSettings(mode="sampled", t_final=5.0, rate=500.0)
    simulate(robot, trajectory, settings=settings)
    simulate(robot, trajectory, mode="sampled", t_final=5.0, rate=500.0)  # the same run

The keywords of a call are the settings' fields (:meth:`SimulationSettings.of` merges them over
a given settings object), so every keyword call of earlier releases runs unchanged.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ArgumentError, ConfigError
from armtrack.parts.observers.linear import DISCRETIZATIONS
from armtrack.simulation.integrators import sample_grid

#: the modes of :func:`armtrack.simulate`
MODES = ("continuous", "sampled")

Progress = bool | Callable[[float], None] | None
S = TypeVar("S", bound="_Settings")


@dataclass(frozen=True, kw_only=True)
class _Settings:
    """The fields both entry points share (see :class:`SimulationSettings`)."""

    t_final: float = 10.0
    rate: float = 1000.0
    output_dt: float | None = None
    substeps: int = 1
    velocity_bound: float = 1e3
    progress: Progress = None

    #: the function whose settings these are, for messages
    _caller = "simulate"

    def _set(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)

    def _check_sampled(self) -> tuple[float, int, int]:
        """t_final, rate, substeps and velocity_bound checked, and the sample grid."""
        real = _validation.real
        self._set("t_final", real(self.t_final, "t_final", "a positive number of seconds", minimum=0.0))
        self._set("rate", real(self.rate, "rate", "a positive frequency in Hz", minimum=0.0))
        if self.output_dt is not None:
            dt = real(self.output_dt, "output_dt", "a positive number of seconds ≤ t_final", minimum=0.0)
            self._set("output_dt", dt)
        return sample_grid(self.t_final, self.rate, self.output_dt)

    def _check_common(self) -> None:
        steps = _validation.integer(self.substeps, "substeps", minimum=1, expected="an integer ≥ 1")
        self._set("substeps", steps)
        bound = _validation.real(
            self.velocity_bound, "velocity_bound", "a positive speed in rad/s", minimum=0.0, allow_inf=True
        )
        self._set("velocity_bound", bound)
        if not (self.progress is None or isinstance(self.progress, (bool, np.bool_)) or callable(self.progress)):
            raise ConfigError(
                f"progress must be True, False, None or a callable taking the fraction done, "
                f"got {_validation.describe(self.progress)}"
            )

    @property
    def grid(self) -> tuple[float, int, int]:
        """``(h, n_steps, every)`` of a sampled run: the period h = 1/rate (s), the number of
        periods in ``t_final`` and the recording stride (a row every ``every`` samples)."""
        return sample_grid(self.t_final, self.rate, self.output_dt)

    @classmethod
    def of(cls: type[S], settings: object = None, /, **options: Any) -> S:
        """``settings`` (default: the defaults) with the fields named in ``options`` replaced,
        validated. An unknown name is refused with the closest field and the valid ones."""
        fields = [f.name for f in dataclasses.fields(cls)]
        for name in options:
            if name not in fields:
                raise ArgumentError(
                    f"{cls._caller}() got an unexpected keyword argument '{name}'"
                    f"{_validation.did_you_mean(name, fields)}; its settings are {', '.join(fields)} "
                    f"(armtrack.simulation.{cls.__name__})"
                )
        if settings is None:
            return cls(**options)
        if not isinstance(settings, cls):
            raise ConfigError(
                f"{cls._caller}: settings must be a {cls.__name__} (or None), got {_validation.describe(settings)}"
            )
        return dataclasses.replace(settings, **options) if options else settings

    def replace(self: S, **changes: Any) -> S:
        """A copy with ``changes`` (validated as when built)."""
        return type(self).of(self, **changes)


@dataclass(frozen=True, kw_only=True)
class SimulationSettings(_Settings):
    """How :func:`armtrack.simulate` runs one closed loop (validated when built).

    Attributes:
        mode: ``"continuous"`` (the ODE, integrated by DOP853) or ``"sampled"`` (a digital
            controller at ``rate``, τ held over each period).
        t_final: duration (s), > 0; a whole number of periods in sampled mode.
        rate: sampling rate of the controller and observer in sampled mode (Hz), > 0.
        output_dt: spacing of the recorded samples (s), > 0; default 1 ms in continuous mode
            (where it must be ≤ ``t_final``) and every sample in sampled mode (where it must be
            a multiple of 1/rate).
        rtol, atol: the continuous-mode solver's tolerances (rtol > 0, atol ≥ 0).
        substeps: RK4 steps of the plant per sample in sampled mode, ≥ 1.
        velocity_bound: a joint speed above this (rad/s), or a displacement from q0 above 1000
            times it (rad), counts as divergence; > 0, may be ``inf``.
        check_stability: sampled mode, paper controller + observer: linearise the sampled loop
            first and warn (``SampledLoopWarning``) when its spectral radius is ≥ 1.
        check_limits: refuse a q0 outside the joint position limits, or a reference leaving
            the position or velocity limits on [0, t_final]; ``False`` simulates outside them.
        progress: ``True`` for a progress line on stderr, or a callable taking the fraction done.

    Raises:
        ConfigError: a field of the wrong type or range, naming it, what was received and what
            was expected.
    """

    mode: str = "continuous"
    rtol: float = 1e-10
    atol: float = 1e-10
    check_stability: bool = True
    check_limits: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.mode, str) or self.mode not in MODES:
            raise ConfigError(f"mode must be one of {MODES}, got {_validation.short(self.mode)}")
        if self.mode == "sampled":
            self._check_sampled()
        else:
            self._check_continuous()
        real = _validation.real
        self._set("rtol", real(self.rtol, "rtol", "a positive relative tolerance of the solver", minimum=0.0))
        atol = real(self.atol, "atol", "the solver's absolute tolerance")
        if atol < 0:
            raise ConfigError(f"atol must be ≥ 0, got {atol:g}")
        self._set("atol", atol)
        self._check_common()
        for name in ("check_stability", "check_limits"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ConfigError(f"{name} must be True or False, got {_validation.describe(getattr(self, name))}")
            self._set(name, bool(getattr(self, name)))

    def _check_continuous(self) -> None:
        """t_final and output_dt (≤ t_final); the rate, unused, is still a positive number."""
        real = _validation.real
        self._set("t_final", real(self.t_final, "t_final", "a positive number of seconds", minimum=0.0))
        self._set("rate", real(self.rate, "rate", "a positive frequency in Hz", minimum=0.0))
        if self.output_dt is not None:
            dt = real(self.output_dt, "output_dt", "a positive number of seconds ≤ t_final", minimum=0.0)
            if dt > self.t_final:
                raise ConfigError(f"output_dt must be a positive number of seconds ≤ t_final, got {self.output_dt!r}")
            self._set("output_dt", dt)


@dataclass(frozen=True, kw_only=True)
class BatchSettings(_Settings):
    """How :func:`armtrack.simulation.simulate_batch` runs N sampled loops in lockstep.

    Attributes:
        t_final: duration (s), a whole number of sample periods.
        rate: controller/observer sampling rate (Hz), > 0.
        output_dt: spacing of the recorded samples (s), a multiple of 1/rate; default every
            sample. Recording costs N × T × nv × 40 bytes: use a coarser spacing for big batches.
        substeps: RK4 steps of the plant per sample, ≥ 1.
        velocity_bound: a joint speed above this (rad/s) counts as divergence of that run.
        discretization: the rule of the default observers (built from ``gains=``),
            ``"euler"`` or ``"exact"``.
        num_threads: threads of the parallel RNEA/ABA (a positive integer, at most N is used);
            None: chosen while the batch runs (the results do not depend on it).
        progress: ``True`` for a progress line on stderr, or a callable taking the fraction done.

    Raises:
        ConfigError: a field of the wrong type or range.
    """

    discretization: str = "euler"
    num_threads: int | None = None

    _caller = "simulate_batch"

    def __post_init__(self) -> None:
        self._check_sampled()
        if self.discretization not in DISCRETIZATIONS:
            raise ConfigError(f"discretization must be one of {DISCRETIZATIONS}, got {self.discretization!r}")
        self._check_common()
        if self.num_threads is not None:
            self._set("num_threads", _validation.integer(self.num_threads, "num_threads", minimum=1))
