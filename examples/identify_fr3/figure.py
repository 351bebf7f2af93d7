"""The before/after figure of the identification cycle: ‖q − q_d‖ of the FR3 drives.

Run from the repository root after the cycle of README.md (this folder):
    python examples/identify_fr3/figure.py [OUT.png]
Reads armtrack-out/identify_fr3/{before,after}/trajectory.csv (and, if present,
armtrack-out/drive_fr3/trajectory.csv, the drive of examples/drive_fr3.toml), writes OUT.png
(default armtrack-out/identify_fr3/before_after.png) and prints the max and RMS over t ≥ 5 s.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

ROOT = Path("armtrack-out")
RUNS = (
    (ROOT / "identify_fr3" / "before", "nominal URDF", "tab:blue", "-"),
    (ROOT / "drive_fr3", "nominal URDF + the simulator's own friction (examples/drive_fr3.toml)", "0.5", "--"),
    (ROOT / "identify_fr3" / "after", "identified model (armtrack identify)", "tab:red", "-"),
)
SETTLE = 5.0  # s


def error_norm(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    with (folder / "trajectory.csv").open() as fh:
        rows = list(csv.reader(fh))
    header, a = rows[0], np.array(rows[1:], dtype=float)
    cols = [i for i, h in enumerate(header) if h.startswith("q[")]
    return a[:, 0], np.linalg.norm(np.stack([a[:, i] - a[:, i + 1] for i in cols], axis=1), axis=1)


def main(out: Path) -> None:
    fig = Figure(figsize=(7.5, 4.6), layout="constrained")
    ax = fig.subplots()
    for folder, label, colour, style in RUNS:
        if not (folder / "trajectory.csv").is_file():
            continue
        t, e = error_norm(folder)
        after = t >= SETTLE
        print(
            f"{label}: max ‖q − q_d‖ over t ≥ {SETTLE:g} s {e[after].max():.3e} rad, RMS {np.sqrt(np.mean(e[after] ** 2)):.3e} rad"
        )
        ax.semilogy(
            t, e, style, color=colour, lw=1.2, label=f"{label}: max {e[after].max():.2g} rad over t ≥ {SETTLE:g} s"
        )
    ax.axvline(SETTLE, color="0.7", lw=0.8)
    ax.set_xlabel(r"$t$ [s]")
    ax.set_ylabel(r"$\|q - q_d\|$ [rad]")
    ax.set_title("Simulated FR3 (franky-sim), examples/drive_fr3.toml's reference: before and after identification",
                 fontsize=9)  # fmt: skip
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "identify_fr3" / "before_after.png")
