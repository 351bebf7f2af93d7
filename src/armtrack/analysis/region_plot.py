"""The figure of ``armtrack certify --empirical``: the observed region of attraction beside the
certified one (draws only, computes nothing new)."""

from __future__ import annotations

import numpy as np

from armtrack.analysis.empirical import LABELS, EmpiricalRegion


def plot_region(cert: object, empirical: EmpiricalRegion, ax=None):
    """Draw each sample's outcome (converged, still converging at T, diverged) against its V0
    (eq. 16, log axis; left axis: the outcome), the fraction converged per distance (right
    axis, 0 to 1, against the distance's median V0), and the certified V0_max as a vertical
    line. Draws only.

    ``cert`` is a :class:`~armtrack.analysis.Certificate` (or anything with
    ``max_certified_V0``). Draws into ``ax`` or a new plain ``Figure`` (no pyplot state);
    returns the matplotlib Axes of the outcomes (``ax.figure`` is the figure; the fraction's
    axis is its twin, ``ax.figure.axes[1]``).
    """
    from matplotlib.figure import Figure

    if ax is None:
        ax = Figure(figsize=(7.5, 4.8), layout="constrained").add_subplot()
    V0 = empirical.V0
    outcomes = (
        (empirical.converged, 1.0, "o", "tab:green", "converged"),
        (empirical.converging, 0.5, "^", "tab:orange", "converging"),
        (empirical.diverged, 0.0, "x", "tab:red", "diverged"),
    )
    for mask, level, marker, colour, key in outcomes:
        ax.scatter(V0[mask], np.full(int(mask.sum()), level), marker=marker, s=22, color=colour, label=LABELS[key])
    share = ax.twinx()
    median = np.median(V0, axis=1)
    order = np.argsort(median)
    share.plot(median[order], empirical.fraction[order], "-", color="tab:blue", label="fraction converged (right axis)")
    share.set_ylim(-0.1, 1.1)
    share.set_yticks([0.0, 0.25, 0.5, 0.75, 1.0])
    share.set_ylabel("fraction of the samples at one distance\nconverged at T (at their median V0)", color="tab:blue")
    share.tick_params(axis="y", colors="tab:blue")
    v0_max = float(cert.max_certified_V0)  # type: ignore[attr-defined]
    if v0_max > 0:
        ax.axvline(v0_max, color="black", linestyle="--", label=f"certified: V0 < {v0_max:.3g}")
    else:
        ax.text(0.02, 0.25, "certified region empty (V0_max = 0)", transform=ax.transAxes, fontsize=9, va="center")
    ax.set_xscale("log")
    ax.set_ylim(-0.1, 1.1)
    ax.set_yticks([0.0, 0.5, 1.0], ["diverged", "still\nconverging", "converged"])
    ax.set_xlabel(r"$V_0 = V(t = 0)$ of each initial state (eq. 16)")
    ax.set_ylabel("outcome of each sample at T")
    ax.grid(True, alpha=0.3)
    ax.figure.suptitle(f"{empirical.robot}: observed vs certified region (horizon T = {empirical.t_final:.3g} s)")
    handles, labels = (
        a + b for a, b in zip(ax.get_legend_handles_labels(), share.get_legend_handles_labels(), strict=True)
    )
    ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=8, ncol=2, frameon=False)
    return ax


__all__ = ["plot_region"]
