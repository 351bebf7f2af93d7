"""The pieces of the sampled loop that the simulator, the batch engine and the sampled-loop
analysis must share exactly: the sample grid and the plant's RK4 step with τ held."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.errors import ConfigError


def sample_grid(t_final: float, rate: float, output_dt: float | None) -> tuple[float, int, int]:
    """``(h, n_steps, every)``: the period h = 1/rate (s), the number of periods in
    ``t_final`` and the recording stride (one row every ``every`` samples).

    Raises:
        ConfigError: t_final is not a whole number of periods, or output_dt not a multiple of h.
    """
    h = 1.0 / rate
    n_steps = round(t_final * rate)
    if abs(n_steps * h - t_final) > 1e-9 * max(1.0, t_final):
        raise ConfigError(f"t_final = {t_final} s is not a whole number of sample periods (1/{rate:g} s)")
    every = 1 if output_dt is None else round(output_dt * rate)
    if every < 1 or abs(every * h - (output_dt or h)) > 1e-9:
        raise ConfigError(f"output_dt = {output_dt} s must be a multiple of the sample period 1/{rate:g} s")
    return h, n_steps, every


def rk4_hold(
    model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One classical RK4 step of q̈ = ABA(q, q̇, τ) (eq. 2) with τ held, in the tangent chart at q.

    Returns ``(q ⊕ dx, q̇ + dv, dx)``; q ``(nq,)``, q̇, τ, dx ``(nv,)``, dt in s. The chart is exact
    for the joints armtrack supports (revolute, prismatic, continuous: abelian groups).
    """
    a1 = pin.aba(model, data, q, v, tau)
    v2 = v + 0.5 * dt * a1
    a2 = pin.aba(model, data, pin.integrate(model, q, 0.5 * dt * v), v2, tau)
    v3 = v + 0.5 * dt * a2
    a3 = pin.aba(model, data, pin.integrate(model, q, 0.5 * dt * v2), v3, tau)
    v4 = v + dt * a3
    a4 = pin.aba(model, data, pin.integrate(model, q, dt * v3), v4, tau)
    dx = dt / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
    return pin.integrate(model, q, dx), v + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4), dx
