"""Running an experiment and writing its files: ``trajectory.csv``, ``summary.json``,
``tracking.png``, ``errors.png`` and ``torque.png`` (or PDF/SVG figures), never replacing a
file without ``overwrite``.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from armtrack._version import __version__
from armtrack.errors import (
    OverwriteError,
)
from armtrack.experiment.schema import Experiment
from armtrack.io import outputs, provenance
from armtrack.io.formats import CSV_DT, dumps, jsonable
from armtrack.simulation import SimulationResult, native

#: a run's error grows when its largest value over the last quarter of the run is more than
#: this factor times its largest over the quarter before
GROWTH_FACTOR = 2.0

#: the files run_experiment writes, in its output folder (figures as PNG; see output_files)
OUTPUT_FILES = ("trajectory.csv", "summary.json", "tracking.png", "errors.png", "torque.png")
#: the figures among them, by stem
FIGURE_STEMS = ("tracking", "errors", "torque")


def output_files(fmt: str = "png") -> tuple[str, ...]:
    """The names of the files :func:`run_experiment` writes, with figures in format ``fmt``."""
    return ("trajectory.csv", "summary.json", *(f"{stem}.{fmt}" for stem in FIGURE_STEMS))


def output_paths(out_dir: str | Path, fmt: str = "png") -> dict[str, Path]:
    """The files :func:`run_experiment` writes, keyed by their PNG name (``"tracking.png"``, …)."""
    out = Path(out_dir)
    return {name: out / actual for name, actual in zip(OUTPUT_FILES, output_files(fmt), strict=True)}


def check_outputs(
    out_dir: str | Path, *, overwrite: bool = False, extra: Sequence[str | Path] = (), fmt: str = "png"
) -> Path:
    """Raise before any work if the run could not write its files (the checks of
    :func:`armtrack.io.outputs.check_output_folder`; nothing is created).

    ``extra`` are further files the caller will write (e.g. an HTML replay).

    Raises:
        ConfigError: ``out_dir`` cannot be created or written (see :func:`armtrack.io.outputs.check_folder`).
        OverwriteError: listing the existing files; or an output file that is a symbolic link
            (never written through, even with ``overwrite``), or the folder itself a link.
    """
    out = outputs.check_output_folder(out_dir, files=output_files(fmt), overwrite=overwrite)
    outputs.check_no_links(map(Path, extra))
    existing = [p for p in map(Path, extra) if p.exists()]
    if existing and not overwrite:
        raise OverwriteError(
            f"{', '.join(str(p) for p in existing)} already exist{'s' if len(existing) == 1 else ''}; "
            "pass --force (overwrite=True) to replace, or choose another folder with --out DIR"
        )
    return out


def open_outputs(out_dir: str | Path, *, overwrite: bool = False, fmt: str = "png") -> outputs.OutputFolder:
    """The run's output folder checked (:func:`check_outputs`), opened and locked, for a caller
    that holds it longer than :func:`run_experiment` (``with open_outputs(out) as folder:``)."""
    return outputs.output_folder(out_dir, files=output_files(fmt), overwrite=overwrite)


def run_experiment(
    exp: Experiment,
    out_dir: str | Path | outputs.OutputFolder | None = None,
    *,
    overwrite: bool = False,
    progress: bool = True,
) -> tuple[SimulationResult, dict[str, Any]]:
    """Simulate ``exp`` and write its outputs to ``out_dir`` (default ``exp.output_dir``; or an
    :class:`~armtrack.io.folder.OutputFolder` the caller opened with :func:`open_outputs`).

    Files (nothing else in the folder is touched):

    * ``trajectory.csv`` — every 0.01 s (a sampled run whose period does not divide 0.01 s:
      every m-th sample, m periods nearest to 0.01 s; ``settings.simulation.csv_dt`` in
      summary.json gives the spacing): ``t``, then per joint j ``q[j], q_ref[j], v[j],
      v_hat[j], tau[j]`` (rad, rad/s, N·m; m, m/s, N for a prismatic joint);
    * ``summary.json`` — :meth:`Experiment.settings`, the metrics over t ≥ settle time
      (:meth:`SimulationResult.metrics`), what the plant, sensor and actuator stages did
      (``result.info``, e.g. how often the torque saturated), the sampled-loop verdict
      (:func:`sampled_loop_verdict`), which sample period this installation offers
      (``sample_period_available``), the wall time and the file names;
    * ``tracking.png`` — desired (dotted) and actual (solid) joint trajectories, a panel per joint;
    * ``errors.png`` — ‖z1‖ = ‖q − q_d‖ and |q̇_j − q̂̇_j| on logarithmic axes;
    * ``torque.png`` — the applied torque τ, a panel per joint;

    (figures in ``exp.figure_format``: PNG, PDF or SVG).

    Existing files are checked *before* the simulation starts, and the folder is locked while
    the run lasts (:func:`armtrack.io.outputs.output_folder`). The five files are written to
    temporary names and take their names together once all are whole: a run killed at any
    point leaves none of them (nor a truncated one), so its rerun needs no ``overwrite``.

    Returns:
        ``(result, summary)``: the full-rate result and the summary written to summary.json.

    Raises:
        OverwriteError: an output file exists and ``overwrite`` is false.
        FolderInUseError: another armtrack command writes to that folder now.
        DivergenceError: the closed loop diverged (nothing is written).
        OutputError: a file could not be written (a full disk): none of the five is replaced.
    """
    fmt = exp.figure_format
    names = dict(zip(OUTPUT_FILES, output_files(fmt), strict=True))
    folder: contextlib.AbstractContextManager[outputs.OutputFolder]
    if isinstance(out_dir, outputs.OutputFolder):  # the caller holds it (checked and locked)
        folder = contextlib.nullcontext(out_dir)
    else:
        out = exp.output_dir if out_dir is None else out_dir
        folder = outputs.output_folder(out, files=list(names.values()), overwrite=overwrite)
    with folder as opened:
        tick = time.perf_counter()
        result = exp.simulate(progress=progress)
        wall = time.perf_counter() - tick
        figures = _figures(exp, result)
        summary = _summary(exp, result, wall, fmt)
        _write(opened, names, exp, result, figures, summary)
    return result, summary


def _write(folder: Any, names: dict[str, str], exp: Experiment, result: SimulationResult, figures, summary) -> None:
    """The five files into the open output folder, in one transaction: they take their names
    together, or none does."""
    import armtrack.plotting as plotting

    with folder.transaction():
        with folder.file(names["trajectory.csv"], "w") as fh:
            result.thinned(CSV_DT, exp.rate if exp.mode == "sampled" else None).write_csv(fh)
        for name, fig in figures.items():
            with folder.file(names[name]) as fh:
                plotting.write_figure(fig, fh, exp.figure_format)
        folder.write_text(names["summary.json"], dumps(summary, indent=2) + "\n")


def _figures(exp: Experiment, result: SimulationResult) -> dict[str, Any]:
    """The three figures of a run (matplotlib figures by file name), titled with robot, reference and mode."""
    import armtrack.plotting as plotting  # matplotlib is imported only when figures are drawn

    title = f"{exp.robot.name}: {exp.trajectory_spec.get('family', type(exp.trajectory).__name__)}, {exp.mode}"
    return {
        "tracking.png": plotting.plot_tracking(result, title=f"{title}: joint trajectories"),
        "errors.png": plotting.plot_errors(result, title=f"{title}: tracking and velocity estimation errors"),
        "torque.png": plotting.plot_torque(result, title=f"{title}: applied torque"),
    }


def _summary(exp: Experiment, result: SimulationResult, wall: float, fmt: str) -> dict[str, Any]:
    """summary.json's content: versions and provenance, settings, metrics, what each stage did,
    the sampled-loop verdict, the sample period that ran and the files."""
    return jsonable(
        {
            "armtrack_version": __version__,
            provenance.KEY: provenance.provenance(provenance.robot_file(exp.robot)),
            "settings": exp.settings(),
            "metrics": result.metrics(exp.metrics_from).to_dict(),
            "stages": {k: result.info.get(k) for k in ("plant", "sensor", "actuator")},  # what each did
            "sampled_loop": sampled_loop_verdict(result),
            "sample_period": result.info.get("sample_period"),  # which ran, and why
            "sample_period_available": native.status(),  # what this installation offers, and why
            "wall_time_s": wall,
            "files": list(output_files(fmt)),
        }
    )


def sampled_loop_verdict(result: SimulationResult) -> dict[str, Any] | None:
    """What the sampled-loop check predicted before the run and what the run did (None when no
    check ran: continuous mode, or parts the check does not cover).

    ``diverging`` is true when the check predicted ρ ≥ 1 and the run's error grows: the largest
    ‖q − q_d‖ or ‖q̇ − q̂̇‖ over the last quarter of the run exceeds :data:`GROWTH_FACTOR` times
    its largest over the quarter before (an exponential growth, not yet a divergence the
    simulator stops at). ``growth`` gives both ratios."""
    check = result.info.get("sampled_check")
    if check is None or len(result.t) < 8:
        return None
    t = result.t - result.t[0]
    last, before = t >= 0.75 * t[-1], (t >= 0.5 * t[-1]) & (t < 0.75 * t[-1])
    growth = {}
    for name, err in (("tracking_error", result.tracking_error), ("velocity_error", result.velocity_error)):
        norm = np.linalg.norm(err, axis=1)
        late, early = float(norm[last].max()), float(norm[before].max())
        growth[name] = late / early if early > 0 else (np.inf if late > 0 else 1.0)
    diverging = (not check["stable"]) and max(growth.values()) > GROWTH_FACTOR
    return {**check, "growth": growth, "diverging": bool(diverging)}


__all__ = [
    "FIGURE_STEMS",
    "GROWTH_FACTOR",
    "OUTPUT_FILES",
    "check_outputs",
    "open_outputs",
    "output_files",
    "output_paths",
    "run_experiment",
    "sampled_loop_verdict",
]
