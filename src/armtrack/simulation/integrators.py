"""The sample grid shared by the simulator and the batch engine (the plant's RK4 step with τ
held is :class:`armtrack.parts.plants.PinocchioPlant`'s)."""

from __future__ import annotations

from armtrack.errors import ConfigError


def sample_grid(t_final: float, rate: float, output_dt: float | None) -> tuple[float, int, int]:
    """``(h, n_steps, every)``: the period h = 1/rate (s), the number of periods in
    ``t_final`` and the recording stride (one row every ``every`` samples).

    Raises:
        ConfigError: t_final is not a whole number of periods, or output_dt not a multiple of h
            in (0, t_final] (NaN, inf and 1e300 included).
    """
    if output_dt is not None and not (isinstance(output_dt, (int, float)) and 0 < output_dt <= t_final):
        raise ConfigError(
            f"output_dt = {output_dt!r} s must be a multiple of the sample period 1/{rate:g} s, at most "
            f"t_final = {t_final:g} s (e.g. {10 / rate:g} s)"
        )
    h = 1.0 / rate
    n_steps = round(t_final * rate)
    if abs(n_steps * h - t_final) > 1e-9 * max(1.0, t_final):
        raise ConfigError(f"t_final = {t_final} s is not a whole number of sample periods (1/{rate:g} s)")
    every = 1 if output_dt is None else round(output_dt * rate)
    if every < 1 or abs(every * h - (output_dt or h)) > 1e-9:
        raise ConfigError(f"output_dt = {output_dt} s must be a multiple of the sample period 1/{rate:g} s")
    return h, n_steps, every
