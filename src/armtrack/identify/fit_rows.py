"""Which rows the fit uses: a joint's equation at a sample enters only when the joint moves fast
enough, ``min_velocity`` (rad/s), a number or ``"auto"``: per joint and per log,

    v_min,j = max(K σ_v,j, RMS(q̈_j) t_w)

derived from the log and its filter (:mod:`~armtrack.identify.filtering`), for the two reasons a
slow sample misleads the fit:

* **noise**: the filtered velocity's noise σ_v,j makes the sign of a slow q̇_j, and so the
  friction column, unreliable. With q_f = h ∗ q the zero-phase low-pass and q̇ = d ∗ q_f the
  central difference, white encoder noise of standard deviation σ_q gives
  σ_v = σ_q ‖d ∗ h‖₂; σ_q itself is estimated from what the filter removes,
  σ_q = RMS(q − q_f) / ‖δ − h‖₂ (the motion lies below the cut-off, the noise does not).
  K = :data:`NOISE_MULTIPLE`: |q̇| ≥ 3 σ_v has the right sign with probability 0.9987.
* **reversals**: the filter spreads what happens at a reversal of q̇ — the dry friction's step,
  which no smooth law follows exactly — over its window t_w, the half-width holding
  :data:`WINDOW_SHARE` of |h ∗ h̃|'s area (zero-phase: the filter applied twice); a sample is
  clear of the joint's reversals when the time to reach rest at the joint's typical
  acceleration, |q̇| / RMS(q̈_j), is longer than t_w (RMS(q̈_j) of the motion: the filtered
  noise's share, σ_q² ‖d ∗ d ∗ h‖₂², taken out of the mean square).

Both are computed from the impulse responses of the filter the log went through, so a lower
cut-off (a longer window, less noise) moves them together.
"""

from __future__ import annotations

import numpy as np

#: K: the noise term's multiple of the filtered velocity's standard deviation
NOISE_MULTIPLE = 3.0
#: the share of the zero-phase filter's |impulse response| inside ± t_w
WINDOW_SHARE = 0.95


def filter_gains(sos: np.ndarray, rate: float) -> dict[str, float]:
    """The filter's gains for white noise and its window (see the module), from its impulse
    responses on a grid of ``rate`` (Hz): ``high_pass`` ‖δ − h‖₂, ``velocity`` ‖d ∗ h‖₂
    (s⁻¹), ``acceleration`` ‖d ∗ d ∗ h‖₂ (s⁻²), ``window_s`` t_w (s)."""
    from scipy import signal

    n = int(4 * rate)  # ±2 s: the responses of any cut-off at or above armtrack's 2 Hz floor fit
    x = np.zeros(2 * n + 1)
    x[n] = 1.0
    h = signal.sosfiltfilt(sos, x)
    d = np.gradient(h, 1.0 / rate)
    share = np.cumsum(np.abs(h)) / np.sum(np.abs(h))
    lag = (np.arange(2 * n + 1) - n) / rate
    lo, hi = (
        lag[int(np.searchsorted(share, (1 - WINDOW_SHARE) / 2))],
        lag[int(np.searchsorted(share, (1 + WINDOW_SHARE) / 2))],
    )
    dd = np.gradient(d, 1.0 / rate)
    return {"high_pass": float(np.linalg.norm(x - h)), "velocity": float(np.linalg.norm(d)),
            "acceleration": float(np.linalg.norm(dd)), "window_s": float((hi - lo) / 2)}  # fmt: skip


def derivation(
    q: np.ndarray, q_f: np.ndarray, a: np.ndarray, gains: dict[str, float]
) -> dict[str, list[float] | float]:
    """The per-joint terms of ``min_velocity = "auto"`` for one log: q and q_f ``(T, nv)`` the
    raw and filtered positions (rad), a ``(N, nv)`` the fitted samples' q̈ (rad/s²)."""
    sigma_q = np.sqrt(np.mean((q - q_f) ** 2, axis=0)) / gains["high_pass"]
    sigma_v = sigma_q * gains["velocity"]
    a_rms = np.sqrt(np.maximum(np.mean(a**2, axis=0) - (sigma_q * gains["acceleration"]) ** 2, 0.0))
    threshold = np.maximum(NOISE_MULTIPLE * sigma_v, a_rms * gains["window_s"])
    return {
        "rule": "max(K sigma_v, RMS(a) t_w)",
        "noise_multiple": NOISE_MULTIPLE,
        "position_noise_rad": sigma_q.tolist(),
        "velocity_noise_rad_s": sigma_v.tolist(),
        "acceleration_rms_rad_s2": a_rms.tolist(),
        "window_s": gains["window_s"],
        "window_share": WINDOW_SHARE,
        "min_velocity_rad_s": threshold.tolist(),
    }


def row_thresholds(info: dict, min_velocity: float | str, nv: int) -> np.ndarray:
    """The fit's speed threshold per joint ``(nv,)`` (rad/s) for a log prepared with ``info``
    (its ``min_velocity_auto`` for ``"auto"``, else the number for every joint)."""
    if min_velocity == "auto":
        return np.asarray(info["min_velocity_auto"]["min_velocity_rad_s"], dtype=float)
    return np.full(nv, float(min_velocity))


__all__ = ["NOISE_MULTIPLE", "WINDOW_SHARE", "derivation", "filter_gains", "row_thresholds"]
