"""The two figures of an identification (draw only: every number comes from the result).

* :func:`torque_figure` — one panel per joint: the measured torque (filtered like the fit's
  samples), the identified model's prediction and the nominal URDF's, on the validation log when
  there is one, else on the fit's own samples;
* :func:`parameter_figure` — every base parameter with its ±2σ interval and its nominal value,
  each row scaled by the largest of |β̂|, |β_nominal| and 2σ so that all fit on one axis.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from armtrack.identify.result import Identification, Validation
from armtrack.plotting import T_LABEL

#: height (in) of one row of joint panels, of one base parameter's row
PANEL_HEIGHT = 1.9
PARAM_ROW = 0.24


def torque_figure(ident: Identification, validation: Validation | None = None) -> Figure:
    """Measured against predicted τ_j(t) per joint (N·m); see the module."""
    if validation is not None:
        t, meas, pred, nom = validation.t, validation.measured, validation.predicted, validation.nominal
        e = validation.to_dict()
        where = "validation log (not used by the fit)"
        err_i, err_n = e["identified"]["relative_rms_error"], e["nominal"]["relative_rms_error"]
    else:
        t, meas, nom = ident.t, ident.torque, ident.nominal_torque
        pred = meas - ident.residual
        where = "the fit's own samples"
        err_i = (np.sqrt(np.mean(ident.residual**2, axis=0)) / np.sqrt(np.mean(meas**2, axis=0))).tolist()
        err_n = (np.sqrt(np.mean((nom - meas) ** 2, axis=0)) / np.sqrt(np.mean(meas**2, axis=0))).tolist()
    n = ident.robot.nv
    cols = 2 if n > 3 else 1
    rows = (n + cols - 1) // cols
    fig = Figure(figsize=(11.0 if cols == 2 else 7.0, PANEL_HEIGHT * rows + 0.9), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False).ravel())
    for j in range(n):
        ax = axes[j]
        ax.plot(t, meas[:, j], "-", color="0.2", lw=1.4, label="measured")
        ax.plot(t, pred[:, j], "--", color="tab:red", lw=1.1, label="identified model")
        ax.plot(t, nom[:, j], ":", color="tab:blue", lw=1.1, label="nominal URDF")
        ax.set_ylabel(rf"$\tau$ {ident.robot.joint_names[j]} [N·m]", fontsize=8)
        ax.set_title(f"RMS error: identified {100 * err_i[j]:.2g} %, nominal {100 * err_n[j]:.2g} %", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[max(0, n - cols) : n]:
        ax.set_xlabel(T_LABEL)
    axes[0].legend(loc="upper right", fontsize=7)
    fig.suptitle(f"{ident.robot.name}: joint torque, measured and predicted, on {where}", fontsize=10)
    return fig


def parameter_figure(ident: Identification) -> Figure:
    """β̂_i ± 2σ_i and β_nominal,i per base parameter, each row scaled (see the module)."""
    beta, sigma, nominal = ident.beta, ident.sigma, ident.beta_nominal
    r = len(beta)
    scale = np.maximum.reduce([np.abs(beta), np.abs(nominal), 2 * sigma, np.full(r, 1e-300)])
    y = np.arange(r)[::-1]
    fig = Figure(figsize=(8.0, PARAM_ROW * r + 1.2), layout="constrained")
    ax = fig.subplots()
    ax.errorbar(beta / scale, y, xerr=2 * sigma / scale, fmt="o", ms=3, color="tab:red", ecolor="tab:red",
                capsize=2, lw=0.8, label=r"identified $\hat\beta_i \pm 2\sigma_i$")  # fmt: skip
    ax.plot(nominal / scale, y, "x", color="tab:blue", ms=4, label=r"nominal URDF $\beta_i$")
    labels = [f"{ident.base.label(i)} [{ident.regressor.unit(ident.base.label(i))}] ×{scale[i]:.2g}" for i in range(r)]
    ax.set_yticks(y, labels, fontsize=6)
    ax.axvline(0.0, color="0.6", lw=0.5)
    ax.set_xlim(-1.6, 1.6)
    ax.set_xlabel(r"base parameter / scale (scale = max($|\hat\beta_i|$, $|\beta_i^{nom}|$, $2\sigma_i$))")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(
        f"{ident.robot.name}: {r} base parameters ({ident.settings.method}); each is its leading standard parameter "
        "plus the combination in identification.json",
        fontsize=8,
    )
    return fig


def excitation_figure(series, report: dict, joint_names) -> Figure:
    """q, q̇ and q̈ of an excitation per joint (rows) against its limits (dashed), over one period."""
    from armtrack.identify.excitation import CHECK_DT

    t = np.arange(0.0, 1.0 / series.base_frequency + CHECK_DT / 2, CHECK_DT)
    q, v, a = series.evaluate_many(t)
    lim = report["limits"]
    n = series.n
    fig = Figure(figsize=(11.0, 1.5 * n + 0.9), layout="constrained")
    axes = fig.subplots(n, 3, sharex=True, squeeze=False)
    for j in range(n):
        bounds = ((lim["position_lower"][j], lim["position_upper"][j]), (-lim["velocity"][j], lim["velocity"][j]),
                  (-lim["acceleration"][j], lim["acceleration"][j]))  # fmt: skip
        for k, (x, unit, sym) in enumerate(((q, "rad", "q"), (v, "rad/s", r"\dot q"), (a, "rad/s²", r"\ddot q"))):
            ax = axes[j, k]
            ax.plot(t, x[:, j], color=f"C{j % 10}", lw=1.2)
            for b in bounds[k]:
                if np.isfinite(b):
                    ax.axhline(b, color="0.4", ls="--", lw=0.8)
            ax.set_ylabel(f"${sym}$ {joint_names[j]}\n[{unit}]", fontsize=7)
            ax.grid(alpha=0.3)
    for k in range(3):
        axes[-1, k].set_xlabel(T_LABEL)
    fig.suptitle(
        f"excitation, one period of {1 / series.base_frequency:g} s ({series.harmonics} harmonics of "
        f"{series.base_frequency:g} Hz), condition number {report['condition_number']:.3g}; dashed: the limits used",
        fontsize=10,
    )
    return fig


__all__ = ["excitation_figure", "parameter_figure", "torque_figure"]
