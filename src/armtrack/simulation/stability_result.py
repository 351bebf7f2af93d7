"""The result of the sampled-loop check (:mod:`armtrack.simulation.stability`): the spectral
radius ρ of the one-period map at each instant checked, the verdict and the largest stable period."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: s: below this period the search for a stable one gives up
H_MIN = 1e-7
#: s: above this period the search for an unstable one stops
H_CAP = 1.0


@dataclass(frozen=True)
class SampledCheck:
    """Spectral-radius check of the sampled loop.

    Attributes:
        robot: robot name.
        rate: sampling rate checked (Hz); ``h = 1/rate`` (s).
        times: instants of the reference at which the map was linearised (s).
        rho_per_time: ρ(J(t, h)) at each instant; ``rho`` is their maximum.
        stable: ``rho < 1`` (ρ < 1 at every instant checked).
        unstable_everywhere: ρ ≥ 1 at every instant checked (divergence expected).
        h_max: the largest period found with ρ < 1 at every instant (s); ``inf`` if stable up
            to 1 s, ``0`` if unstable down to 1e-7 s; ``None`` if not searched.
        rate_min: ``1/h_max`` (Hz), the smallest stable rate found.
        discretization: the observer's discrete rule; ``substeps``: RK4 steps per period.
        controller, observer: their JSON descriptions (gains).
    """

    robot: str
    rate: float
    h: float
    times: tuple[float, ...]
    rho_per_time: tuple[float, ...]
    rho: float
    stable: bool
    unstable_everywhere: bool
    h_max: float | None
    rate_min: float | None
    discretization: str
    substeps: int
    controller: dict
    observer: dict

    def to_dict(self) -> dict:
        return {
            "robot": self.robot,
            "rate": self.rate,
            "h": self.h,
            "times": list(self.times),
            "rho_per_time": list(self.rho_per_time),
            "rho": self.rho,
            "stable": self.stable,
            "unstable_everywhere": self.unstable_everywhere,
            "h_max": _json_float(self.h_max),
            "rate_min": _json_float(self.rate_min),
            "discretization": self.discretization,
            "substeps": self.substeps,
            "controller": self.controller,
            "observer": self.observer,
        }

    def summary(self) -> str:
        """A few lines: ρ at the rate, verdict, the largest stable period."""
        where = ", ".join(f"{t:g} s: {r:.6g}" for t, r in zip(self.times, self.rho_per_time, strict=True))
        lines = [
            f"Sampled loop at {self.rate:g} Hz (h = {1e3 * self.h:.4g} ms; ZOH torque, RK4 x{self.substeps} plant, "
            f"{self.discretization} observer), linearised about the reference:",
            f"  spectral radius ρ of the one-period map: max {self.rho:.6g} (at t = {where})",
            f"  → {self.verdict()}",
        ]
        if self.h_max is not None:
            lines.append(f"  {_h_max_text(self.h_max)}")
        return "\n".join(lines)

    def verdict(self) -> str:
        if self.stable:
            return "locally stable (ρ < 1 at every instant checked)"
        if self.unstable_everywhere:
            return "UNSTABLE (ρ ≥ 1 at every instant checked): the errors grow; expect divergence"
        bad = [f"{t:g}" for t, r in zip(self.times, self.rho_per_time, strict=True) if r >= 1.0]
        return (
            f"UNSTABLE near t = {', '.join(bad)} s (ρ ≥ 1 there, < 1 elsewhere): errors grow while the "
            "reference is there; a brief passage may recover, a dwell diverges"
        )


def _json_float(x: float | None) -> float | str | None:
    if x is None:
        return None
    return "inf" if np.isinf(x) else float(x)


def _h_max_text(h_max: float) -> str:
    if np.isinf(h_max):
        return f"stable for every period up to {H_CAP:g} s"
    if h_max == 0.0:
        return (
            f"unstable for every period down to {H_MIN:g} s: the continuous-time loop itself is not "
            "locally stable about this reference"
        )
    return f"largest stable period h_max = {1e3 * h_max:.4g} ms, i.e. rate ≥ {1.0 / h_max:.5g} Hz"
