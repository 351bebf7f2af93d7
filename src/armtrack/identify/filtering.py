"""From a log of q and τ to the samples the regression uses: q, q̇, q̈, τ, filtered and decimated.

Only positions and torques are measured. Velocities and accelerations are computed offline,
without phase lag:

1. the log is put on a uniform grid (linear interpolation) when its spacing varies by more than
   :data:`JITTER` (e.g. a drive that missed samples); continuous joints are unwrapped; a
   ``torque_shift`` s moves τ in time (τ(t) ← τ_log(t − s)): a torque held from its sample
   time over the period h (a zero-order hold, armtrack's sampled loop) acts on average at
   t + h/2, so s = h/2 there, and s = −h/2 for a torque averaged over the period before it;
2. the excitation band f_b is the frequency below which :data:`BAND_ENERGY` of the velocity
   spectrum |ω Q(ω)|² lies (largest over the joints), unless the caller knows it (an excitation
   file says H f₀);
3. q and τ go through the same zero-phase Butterworth low-pass (``scipy.signal.butter`` of
   order :data:`ORDER`, ``sosfiltfilt``: the magnitude response squared, no phase) with cut-off
   f_c = :data:`CUTOFF_FACTOR` f_b, at least :data:`MIN_CUTOFF`, at most :data:`MAX_CUTOFF_FRACTION`
   of the sampling rate — filtering τ with the filter of q keeps τ(t) and Y(q(t), q̇(t), q̈(t))
   attenuated alike, so the regression sees no filter-induced mismatch inside the band;
4. q̇ and q̈ are second-order central differences (``numpy.gradient``) of the filtered q; the
   Coulomb law's regressor column σ((q̇ + T q̈) / v_s), whose sign changes are sharper than the
   band, is computed at the full rate and filtered like τ (the "parallel" filtering of the
   observation matrix: τ and its model see the same filter, so a friction step in τ and in the
   column stay alike), for the v_s asked for and, on demand, for any law
   (:func:`friction_columns`);
5. :data:`EDGE_PERIODS`/f_c seconds are dropped at both ends (the filter's transients), and the
   samples are decimated to about :data:`DECIMATED_RATE_FACTOR` f_c, where the filtered noise
   is close to white: that keeps the standard errors of the fit honest and the regression small.

A log with ``derivatives="given"`` (exact q̇, q̈ of a synthetic motion) skips steps 2–5.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from armtrack.errors import ConfigError
from armtrack.identify import fit_rows
from armtrack.identify.log import MotionLog
from armtrack.models.friction import DEFAULT_VELOCITY_SCALE, smooth_sign

#: relative spread of the sample spacing above which a log is resampled on a uniform grid
JITTER = 0.01
#: share of the velocity spectrum's energy below the excitation band's edge
BAND_ENERGY = 0.995
#: Butterworth order, cut-off factor over the band, its floor (Hz) and ceiling (fraction of the rate)
ORDER = 4
CUTOFF_FACTOR = 40.0
MIN_CUTOFF = 2.0
MAX_CUTOFF_FRACTION = 0.1
#: seconds dropped at each end, in periods of the cut-off
EDGE_PERIODS = 3.0
#: the decimated rate, in multiples of the cut-off
DECIMATED_RATE_FACTOR = 2.5


@dataclass(frozen=True, eq=False)
class Prepared:
    """The samples of one log as the regression uses them, each ``(N, nv)`` (t ``(N,)``):
    q, q̇, q̈, τ and ``coulomb``, the filtered tanh(q̇ / v_s) for each v_s asked for (v_s → array);
    ``info``: how they were obtained (rate, band, cut-off, order, decimation, trimmed time);
    ``full``: what :func:`friction_columns` needs for any other law — q̇ and q̈ at the full rate
    ``(T, nv)``, the filter's second-order sections and the slice of the kept samples (None for
    given derivatives: the samples are then the full rate, unfiltered)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    coulomb: dict[float, np.ndarray]
    info: dict[str, Any]
    full: tuple[np.ndarray, np.ndarray, np.ndarray, slice] | None = None


def excitation_band(t: np.ndarray, q: np.ndarray, energy: float = BAND_ENERGY) -> float:
    """f_b (Hz): the smallest frequency below which ``energy`` of Σ|ω Q_j(ω)|² lies, for the
    joint where it is largest. ``t`` ``(T,)`` uniform, ``q`` ``(T, nv)``."""
    dt = float(np.median(np.diff(t)))
    x = q - q.mean(axis=0)
    x = x - np.linspace(0.0, 1.0, len(t))[:, None] * (x[-1] - x[0])  # no step from the ends' mismatch
    spectrum = np.abs(np.fft.rfft(x * np.hanning(len(t))[:, None], axis=0)) ** 2
    freqs = np.fft.rfftfreq(len(t), dt)
    power = spectrum * (2 * np.pi * freqs[:, None]) ** 2
    total = power.sum(axis=0)
    edges = []
    for j in np.flatnonzero(total > 0):
        cumulative = np.cumsum(power[:, j]) / total[j]
        edges.append(freqs[int(np.searchsorted(cumulative, energy))])
    if not edges:
        raise ConfigError("the log does not move: every joint holds still; record an excitation (armtrack excite)")
    return float(max(edges))


def choose_cutoff(band: float, rate: float) -> float:
    """f_c = clip(:data:`CUTOFF_FACTOR` f_b, :data:`MIN_CUTOFF`, :data:`MAX_CUTOFF_FRACTION` × rate) (Hz)."""
    return float(min(max(CUTOFF_FACTOR * band, MIN_CUTOFF), MAX_CUTOFF_FRACTION * rate))


def prepare(
    log: MotionLog,
    *,
    cutoff: float | None = None,
    band: float | None = None,
    continuous: np.ndarray | None = None,
    derivatives: str = "filter",
    friction_velocity: float | Sequence[float] | np.ndarray = DEFAULT_VELOCITY_SCALE,
    torque_shift: float = 0.0,
) -> Prepared:
    """The regression's samples of ``log`` (see the module). ``cutoff`` (Hz) overrides the
    choice from the band; ``band`` (Hz) replaces the band estimated from the log;
    ``continuous`` ``(nv,)`` marks joints to unwrap; ``derivatives="given"`` uses the log's own
    v and a, unfiltered; ``friction_velocity`` is v_s of the Coulomb column (one, or several to
    compare); ``torque_shift`` (s) as in the module's step 1.

    Raises:
        ConfigError: a cut-off at or above the Nyquist frequency, or a log too short for the filter.
    """
    if derivatives == "given":
        return _given(log, friction_velocity)
    t, q, tau, gaps = _grid(log, torque_shift, continuous)
    rate = 1.0 / (t[1] - t[0])
    band = excitation_band(t, q) if band is None else float(band)
    f_c = choose_cutoff(band, rate) if cutoff is None else float(cutoff)
    if not 0 < f_c < 0.5 * rate:
        raise ConfigError(
            f"{log.source}: cut-off {f_c:g} Hz must lie in (0, {0.5 * rate:g}) Hz, below the Nyquist frequency of "
            f"the log's {rate:g} Hz sampling"
        )
    from scipy import signal

    sos = signal.butter(ORDER, f_c, btype="low", fs=rate, output="sos")
    q_f = signal.sosfiltfilt(sos, q, axis=0)
    tau_f = signal.sosfiltfilt(sos, tau, axis=0)
    dt = 1.0 / rate
    v = np.gradient(q_f, dt, axis=0, edge_order=2)
    a = np.gradient(v, dt, axis=0, edge_order=2)
    edge = int(np.ceil(EDGE_PERIODS / f_c * rate))
    step = max(1, int(np.floor(rate / (DECIMATED_RATE_FACTOR * f_c))))
    keep = slice(edge, len(t) - edge, step)
    if len(t) - 2 * edge < 10 * step:
        raise ConfigError(
            f"{log.source}: too short for a {f_c:g} Hz filter: {log.duration:.3g} s, of which {2 * edge / rate:.3g} s "
            "are the filter's transients at the ends; record a longer motion"
        )
    info = _info(rate, gaps, torque_shift, band, f_c, edge, step, len(range(*keep.indices(len(t)))))
    inner = slice(edge, len(t) - edge)
    info["min_velocity_auto"] = fit_rows.derivation(q[inner], q_f[inner], a[keep], fit_rows.filter_gains(sos, rate))
    coulomb = {
        float(v_s): signal.sosfiltfilt(sos, np.tanh(v / v_s), axis=0)[keep] for v_s in np.atleast_1d(friction_velocity)
    }
    return Prepared(t[keep], q_f[keep], v[keep], a[keep], tau_f[keep], coulomb, info, (v, a, sos, keep))


def coulomb_columns(prepared: Prepared, v_s, lead=None, ramp=None) -> np.ndarray:
    """The friction columns ``(N, nv)`` for the law v_s, T, σ ``(nv,)`` per joint (or one value
    each; T = 0 and tanh when left out): column j is the filtered σ((q̇_j + T_j q̈_j) / v_s,j).
    The plain law's columns come from those ``prepared`` was asked for, the others are
    computed (:func:`friction_columns`)."""
    nv = prepared.v.shape[1]
    scales = np.broadcast_to(np.asarray(v_s, dtype=float), (nv,))
    plain = not (np.any(lead) or np.any(ramp))
    if plain and all(float(x) in prepared.coulomb for x in scales):
        return np.column_stack([prepared.coulomb[float(x)][:, j] for j, x in enumerate(scales)])
    zero = np.zeros(nv)
    return friction_columns(prepared, scales, zero if lead is None else lead, zero if ramp is None else ramp)


def friction_columns(prepared: Prepared, v_s, lead, ramp, *, fast: bool = False) -> np.ndarray:
    """The filtered σ((q̇ + T q̈) / v_s) ``(N, nv)`` of the samples, for v_s ``(nv,)`` (rad/s),
    T ``(nv,)`` (s) and the ramp mask ``(nv,)``: computed at the full rate and filtered like τ
    (step 4 of the module), or on the samples themselves for given derivatives. ``fast``: the
    zero-phase filter applied as its gain |H(f)|² on the FFT of the whole log (zero-padded, so it
    differs from ``sosfiltfilt`` only within the filter's reach of the ends, which are trimmed;
    about ten times cheaper), for the search's trials; the fit's own columns are not fast."""
    lead, v_s, ramp = np.asarray(lead, dtype=float), np.asarray(v_s, dtype=float), np.asarray(ramp, dtype=bool)
    if prepared.full is None:
        return smooth_sign((prepared.v + lead * prepared.a) / v_s, ramp)
    from scipy import signal

    v, a, sos, keep = prepared.full
    x = smooth_sign((v + lead * a) / v_s, ramp)
    if not fast:
        return signal.sosfiltfilt(sos, x, axis=0)[keep]
    from scipy import fft

    n = fft.next_fast_len(len(x), real=True)  # zero-padded to a fast length (less wrap-around, too)
    gain = np.abs(signal.sosfreqz(sos, worN=2 * np.pi * np.fft.rfftfreq(n))[1]) ** 2
    return fft.irfft(fft.rfft(x, n=n, axis=0) * gain[:, None], n=n, axis=0)[: len(x)][keep]


def _info(rate, gaps, torque_shift, band, f_c, edge, step, samples) -> dict[str, Any]:
    """How a log was prepared (JSON-ready; stored in identification.json's ``filter``)."""
    return {
        "derivatives": "zero-phase Butterworth low-pass of q and τ, then central differences of q",
        "rate_hz": rate,
        "resampled_gaps": gaps,
        "torque_shift_s": torque_shift,
        "band_hz": band,
        "band_energy": BAND_ENERGY,
        "cutoff_hz": f_c,
        "order": ORDER,
        "trimmed_s": edge / rate,
        "decimation": step,
        "decimated_rate_hz": rate / step,
        "samples": samples,
    }


def _given(log: MotionLog, friction_velocity) -> Prepared:
    """The log's own q, q̇, q̈ and τ, unfiltered (``derivatives="given"``)."""
    if log.v is None or log.a is None:
        raise ConfigError(f"{log.source}: derivatives='given' needs v[joint] and a[joint] columns")
    info = {"derivatives": "given (the log's v and a, no filter)", "rate_hz": log.rate, "samples": len(log.t)}
    zero = np.zeros(log.nv)
    info["min_velocity_auto"] = fit_rows.derivation(
        zero[None], zero[None], log.a, {"high_pass": 1.0, "velocity": 0.0, "acceleration": 0.0, "window_s": 0.0}
    )
    coulomb = {float(v_s): np.tanh(log.v / v_s) for v_s in np.atleast_1d(friction_velocity)}
    return Prepared(log.t, log.q, log.v, log.a, log.tau, coulomb, info)


def _grid(log: MotionLog, torque_shift: float, continuous: np.ndarray | None):
    """``(t, q, τ, gaps)`` on a uniform grid, τ moved by ``torque_shift``, continuous joints unwrapped."""
    t, q, tau, gaps = _uniform(log)
    if torque_shift:
        tau = np.column_stack([np.interp(t - torque_shift, t, tau[:, j]) for j in range(log.nv)])
    if continuous is not None and np.any(continuous):
        q = q.copy()
        q[:, continuous] = np.unwrap(q[:, continuous], axis=0)
    return t, q, tau, gaps


def _uniform(log: MotionLog) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``(t, q, τ, gaps)`` on a uniform grid of the log's median spacing (the log itself when
    its spacing varies by less than :data:`JITTER`); ``gaps`` counts spacings beyond it."""
    steps = np.diff(log.t)
    dt = float(np.median(steps))
    gaps = int(np.count_nonzero(np.abs(steps - dt) > JITTER * dt))
    if gaps == 0:
        return log.t, log.q, log.tau, 0
    t = log.t[0] + dt * np.arange(int(np.floor(log.duration / dt)) + 1)
    q = np.column_stack([np.interp(t, log.t, log.q[:, j]) for j in range(log.nv)])
    tau = np.column_stack([np.interp(t, log.t, log.tau[:, j]) for j in range(log.nv)])
    return t, q, tau, gaps


__all__ = ["Prepared", "choose_cutoff", "coulomb_columns", "excitation_band", "friction_columns", "prepare"]
