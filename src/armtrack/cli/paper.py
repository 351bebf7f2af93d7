"""``armtrack paper``: the paper's Section 5 (two-link arm, Cases 1 and 2) reproduced.

For each case the closed loop of eqs. (1), (14), (15) is simulated on the paper's arm with the
paper's gains Λ1 = 2 I, K1 = 30 I, L_d = 30 I, from q(0) = q̇(0) = q̂(0) = 0, and these files
are written to the output folder (only these names; other files there are left alone):

* ``case1.csv``, ``case2.csv`` — every 0.01 s from 0 to T: ``t``, then per joint j
  ``q[j], q_ref[j], v[j], v_hat[j], tau[j]`` (rad, rad/s, N·m);
* ``fig1.png``/``fig3.png`` — Case 1/2 joint trajectories, one panel per joint, desired
  dotted, actual solid (the paper's Figs. 1 and 3);
* ``fig2.png``/``fig4.png`` — Case 1/2 velocity estimation error q̇ − q̂̇: its transient and,
  on a logarithmic axis, the whole run (the paper's Figs. 2 and 4);
* ``case1_error_norm.png``/``case2_…`` — ‖z1‖ on a logarithmic axis (its slope is the rate
  the table prints); ``case1_torque.png``/``case2_…`` — the applied torque per joint;
  (``--format pdf`` or ``svg`` writes the figures in that format instead);
* ``summary.json`` — the run settings and, per case, the metrics over t ≥ 5 s and wall time.

A file of one of these names that is already there is replaced only if an earlier
``armtrack paper`` wrote it (recognised by its content: the CSV header, the PNG's
``Software`` stamp, the summary's keys); anything else stops the run before it simulates,
unless ``--force`` is given.

References: Case 1 q_d(t) = 1.25 − 1.25 e^(−t), Case 2 q_d(t) = sin t (rad, both joints).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

import armtrack._validation as _validation
import armtrack.plotting as plotting
from armtrack._version import __version__
from armtrack.cli._console import tidy_path
from armtrack.cli._types import number, path
from armtrack.errors import ConfigError, OverwriteError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, PAPER_LD
from armtrack.io import outputs, provenance
from armtrack.io.formats import CSV_DT, dumps, jsonable
from armtrack.io.progress import ProgressLine
from armtrack.parts.controllers import BacksteppingController
from armtrack.parts.observers import LinearVelocityObserver
from armtrack.robot import Robot
from armtrack.simulation import MODES, SimulationResult, simulate
from armtrack.simulation._validate import check_size
from armtrack.simulation.result import csv_header
from armtrack.trajectories import PAPER_CASES, paper_case

DEFAULT_OUT = Path("armtrack-out/paper")
#: spacing of the CSV rows (s)
#: the metrics are taken over t ≥ SETTLE_TIME (s)
SETTLE_TIME = 5.0
#: continuous-mode solver tolerances (DOP853)
RTOL = ATOL = 1e-10
#: the reference of each case: plain text (JSON, table) and mathtext (figure titles)
REFERENCES = {1: "1.25 - 1.25 exp(-t)", 2: "sin t"}
REFERENCE_TEX = {1: r"$q_d(t) = 1.25 - 1.25\,e^{-t}$", 2: r"$q_d(t) = \sin t$"}
#: the paper's figure numbers of each case: (trajectories, velocity error)
FIGURES = {1: ("fig1", "fig2"), 2: ("fig3", "fig4")}
SUMMARY = "summary.json"


def case_files(case: int, fmt: str = "png") -> tuple[str, str, str, str, str]:
    """The names of the files written for ``case``: CSV, trajectories figure, velocity-error
    figure (the paper's numbering), ‖z1‖ figure and torque figure."""
    traj, verr = FIGURES[case]
    name = plotting.figure_name
    return (f"case{case}.csv", name(traj, fmt), name(verr, fmt), name(f"case{case}_error_norm", fmt),
            name(f"case{case}_torque", fmt))  # fmt: skip


def run_paper(
    out_dir: str | Path = DEFAULT_OUT,
    cases: tuple[int, ...] | list[int] = (1, 2),
    t_final: float = 10.0,
    mode: str = "continuous",
    rate: float = 1000.0,
    *,
    fmt: str = "png",
    progress: bool = False,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Simulate the paper's cases and write their CSV, figures and ``summary.json`` to ``out_dir``.

    Args:
        out_dir: output folder (created if missing). Only the files of :func:`case_files` and
            ``summary.json`` are (over)written; ``summary.json`` describes this run's cases only.
            Nothing is written unless every case has run; then every file is written to a
            temporary name and all take their names together (a killed run leaves none).
        cases: which of the paper's cases (1, 2) to run.
        t_final: duration (s); a multiple of 0.01 s, longer than the 5 s settling time.
        mode: ``"continuous"`` (DOP853, rtol = atol = 1e-10) or ``"sampled"`` (zero-order hold).
        rate: sampling rate in sampled mode (Hz); 0.01 s must be a whole number of periods.
        fmt: file format of the figures, ``"png"``, ``"pdf"`` or ``"svg"``.
        progress: show a progress line per case on stderr.
        overwrite: also replace files of those names that ``armtrack paper`` did not write.

    Returns:
        The summary written to ``summary.json`` (JSON-ready; NaN stored as ``None``).

    Raises:
        ConfigError: an unknown case or mode, or a duration/rate that does not fit the 0.01 s grid.
        OverwriteError: a file to be written exists and was not written by ``armtrack paper``
            (and ``overwrite`` is false).
    """
    cases, t_final, rate = _check_settings(cases, t_final, mode, rate)
    plotting.figure_name("fig1", fmt)  # an unknown format is refused before anything runs
    robot = Robot.paper_arm()
    check_size(robot, mode, t_final, rate, None)
    names = [name for case in cases for name in case_files(case, fmt)] + [SUMMARY]
    # writable (or creatable), no link, checked before any case runs; its own files are replaced
    out = outputs.check_output_folder(out_dir, files=names, overwrite=True)
    if not overwrite:
        _check_foreign_files(out, cases, robot, fmt)
    with outputs.output_folder(out, files=names, overwrite=True) as folder:
        return _run_cases(folder, robot, cases, t_final, mode, rate, fmt, progress)


def _run_cases(folder, robot: Robot, cases, t_final: float, mode: str, rate: float, fmt: str, progress: bool):
    """Simulate the cases, then write every file together (see :func:`run_paper`)."""
    controller = BacksteppingController(robot, Lambda1=PAPER_LAMBDA1, K1=PAPER_K1)
    observer = LinearVelocityObserver(robot, L_d=PAPER_LD)
    initial = {name: np.zeros(robot.nv) for name in ("q0", "v0", "q_hat0")}  # the documented default
    q0, v0, q_hat0 = initial["q0"], initial["v0"], initial["q_hat0"]
    settings = {
        "robot": robot.name,
        "joint_names": list(robot.joint_names),
        "mode": mode,
        "t_final": t_final,
        "gains": {
            "Lambda1": controller.Lambda1.to_list(),
            "K1": controller.K1.to_list(),
            "L_d": observer.L_d.to_list(),
        },
        "initial_state": {name: x.tolist() for name, x in initial.items()},
        "solver": (
            {"method": "DOP853", "rtol": RTOL, "atol": ATOL}
            if mode == "continuous"
            else {"rate": rate, "hold": "zero-order", "observer": observer.discretization, "plant": "RK4"}
        ),
        "settle_time": SETTLE_TIME,
        "csv_dt": CSV_DT,
    }
    results: dict[int, tuple[SimulationResult, float]] = {}
    wall0 = time.perf_counter()
    for case in cases:
        tick = time.perf_counter()
        result = simulate(
            robot,
            paper_case(case, robot.nv),
            controller,
            observer,
            t_final=t_final,
            mode=mode,
            rate=rate,
            q0=q0,
            v0=v0,
            q_hat0=q_hat0,
            rtol=RTOL,
            atol=ATOL,
            progress=ProgressLine(f"case {case} ({mode})") if progress else None,
        )
        results[case] = (result, time.perf_counter() - tick)
    # every case has run: only now replace the files of an earlier run, all together
    with folder.transaction():
        per_case = {
            str(case): {
                "reference": REFERENCES[case],
                "metrics": result.metrics(settle_time=SETTLE_TIME).to_dict(),
                "wall_time_s": wall,
                "files": _write_case(folder, case, result, fmt),
            }
            for case, (result, wall) in results.items()
        }
        summary = jsonable(build_summary(robot, settings, per_case, time.perf_counter() - wall0))
        folder.write_text(SUMMARY, dumps(summary, indent=2) + "\n")
    return summary


def build_summary(
    robot: Robot, settings: dict[str, Any], cases: dict[str, dict[str, Any]], wall_time: float
) -> dict[str, Any]:
    """The content of ``summary.json``: the settings, each case's metrics, the wall time (s) and
    the certificate of the paper's gains (its Section 4 conditions evaluated for this arm)."""
    from armtrack.analysis import paper_certificate_summary

    return {
        "armtrack_version": __version__,
        provenance.KEY: provenance.provenance(provenance.robot_file(robot)),
        "settings": settings,
        "cases": cases,
        "wall_time_s": wall_time,
        "certificate": paper_certificate_summary(),
    }


def format_table(summary: dict[str, Any]) -> str:
    """The summary's metrics as a short fixed-width table (one row per case)."""
    joints = summary["settings"]["joint_names"]
    settle = summary["settings"]["settle_time"]
    head = [
        "case",
        f"max‖z1‖ t≥{settle:g}s [rad]",
        "RMS ‖z1‖ [rad]",
        f"max‖q̇−q̂̇‖ t≥{settle:g}s [rad/s]",
        "rate λ [1/s]",
        *(f"peak|τ| {j} [N·m]" for j in joints),
        "wall [s]",
    ]
    rows = []
    for case, entry in summary["cases"].items():
        m = entry["metrics"]
        rate = m["convergence_rate"]
        rows.append(
            [
                case,
                f"{m['max_tracking_error']:.3e}",
                f"{m['rms_tracking_error']:.3e}",
                f"{m['max_velocity_error']:.3e}",
                "n/a" if rate is None else f"{rate:.3f}",
                *(f"{m['peak_torque'][j]:.2f}" for j in joints),
                f"{entry['wall_time_s']:.2f}",
            ]
        )
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)) for line in [head, *rows]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def format_certificate(cert: dict[str, Any]) -> str:
    """The certificate of ``summary.json`` as a few short lines: constants, then per case each
    condition with its margin and, where it fails, the gain it would need."""
    gains = cert["gains"]
    cases = [(key[4:], entry) for key, entry in cert.items() if key.startswith("case")]
    lines = [
        f"Stability certificate of the paper's gains (Λ1 = {gains['Lambda1']:g}, K1 = {gains['K1']:g}, "
        f"L_d = {gains['L_d']:g}): the sufficient conditions of its Section 4"
    ]
    if cases:
        c = cases[0][1]
        lines.append(f"  robot constants: m_m = {c['m_m']:.4g}, m_M = {c['m_M']:.4g}, c_M = {c['c_M']:.4g}")
    needs = {1: "", 2: f"k_m ≥ {{k:.4g}}, K1 = {gains['K1']:g}", 3: f"l_m ≥ {{l:.4g}}, L_d = {gains['L_d']:g}"}
    for case, c in cases:
        verdict = "certified" if c["certified"] else "not certified"
        lines.append(f"  Case {case} (V0 = {c['V0']:.4g}, v_M = {c['v_M']:.4g} rad/s): {verdict}")
        for k, (holds, margin) in enumerate(zip(c["conditions_hold"], c["margins"], strict=True), start=1):
            text = f"    condition {k}: {'holds' if holds else 'fails'}, margin {margin:.4g}"
            if not holds and needs[k]:
                text += " (needs " + needs[k].format(k=c["k_m_required"], l=c["l_m_required"]) + ")"
            lines.append(text)
    lines.append("  The conditions are sufficient, not necessary: compare with the simulated errors above.")
    return "\n".join(lines)


# ---------------------------------------------------------------------- CLI
def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "paper",
        help="reproduce the paper's Section 5 (two-link arm, Cases 1 and 2)",
        description="Simulate the paper's two-link arm with the paper's gains (Λ1 = 2, K1 = 30, L_d = 30) "
        "from q = q̇ = q̂ = 0, and write case1.csv, case2.csv, fig1-4 (the paper's numbering), the ‖z1‖ and "
        "torque figures of each case and summary.json to DIR "
        "(only those files; one that an earlier `armtrack paper` did not write is kept unless --force).",
    )
    parser.add_argument("--out", metavar="DIR", type=path, default=DEFAULT_OUT, help=f"output folder ({DEFAULT_OUT})")
    parser.add_argument("--case", choices=("1", "2", "all"), default="all", help="which case to run (all)")
    parser.add_argument("--t-final", metavar="T", type=number, default=10.0, help="duration in s (10)")
    parser.add_argument("--mode", choices=MODES, default="continuous", help="closed-loop model (continuous)")
    parser.add_argument("--rate", metavar="HZ", type=number, default=1000.0, help="sampling rate, sampled mode (1000)")
    parser.add_argument("--format", choices=plotting.FORMATS, default="png", help="file format of the figures (png)")
    parser.add_argument(
        "--force", action="store_true", help="also replace files of those names that armtrack paper did not write"
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    cases = PAPER_CASES if args.case == "all" else (int(args.case),)
    summary = run_paper(
        args.out, cases, args.t_final, args.mode, args.rate,
        fmt=args.format, progress=args.progress, overwrite=args.force,
    )  # fmt: skip
    print(format_table(summary))
    print("\n" + format_certificate(summary["certificate"]))
    written = [f for c in summary["cases"].values() for f in c["files"]] + [SUMMARY]
    print(f"wrote {', '.join(written)} to {tidy_path(args.out)} in {summary['wall_time_s']:.1f} s")
    return 0


# ---------------------------------------------------------------------- helpers
def _check_settings(cases, t_final, mode, rate) -> tuple[tuple[int, ...], float, float]:
    cases = tuple(cases)
    bad = [c for c in cases if isinstance(c, bool) or c not in PAPER_CASES]
    if not cases or bad:
        raise ConfigError(f"cases must be a non-empty selection of {PAPER_CASES}, got {list(cases)}")
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {MODES}, got {mode!r}")
    t_final = _validation.real(t_final, "t_final", "a duration in s")
    if not (math.isfinite(t_final) and t_final > SETTLE_TIME):
        raise ConfigError(
            f"t_final must be longer than the {SETTLE_TIME:g} s after which the metrics are taken, got {t_final:g} s"
        )
    if not _whole(t_final / CSV_DT):
        raise ConfigError(f"t_final must be a multiple of the CSV spacing {CSV_DT:g} s, got {t_final:g} s")
    rate = _validation.real(rate, "rate", "a sampling rate in Hz")
    if mode == "sampled" and not (math.isfinite(rate) and rate > 0 and _whole(rate * CSV_DT)):
        raise ConfigError(
            f"rate must be a positive frequency whose period divides the CSV spacing {CSV_DT:g} s "
            f"(e.g. 100, 500, 1000, 2000 Hz), got {rate:g} Hz"
        )
    return cases, t_final, rate


def _check_foreign_files(out: Path, cases: tuple[int, ...], robot: Robot, fmt: str = "png") -> None:
    """Raise :class:`OverwriteError` if a file this run would write exists and is not one that
    ``armtrack paper`` wrote (so the user's own ``fig1.png`` or ``summary.json`` survives)."""
    names = [name for case in cases for name in case_files(case, fmt)] + [SUMMARY]
    header = ",".join(csv_header(robot.joint_names))
    foreign = [name for name in names if (out / name).exists() and not _written_by_paper(out / name, header)]
    if foreign:
        raise OverwriteError(
            f"{out} holds {foreign}, which armtrack paper did not write; move them, choose another "
            "folder with --out DIR, or pass --force (overwrite=True) to replace them"
        )


def _written_by_paper(path: Path, csv_header_line: str) -> bool:
    """Whether ``path`` is a CSV, figure or summary of an earlier ``armtrack paper`` run."""
    if not path.is_file():
        return False
    if path.suffix.lstrip(".") in plotting.FORMATS:
        return plotting.saved_by_armtrack(path)
    try:
        with path.open(encoding="utf-8") as fh:
            if path.suffix == ".csv":
                return fh.readline().rstrip("\r\n") == csv_header_line
            summary = json.load(fh)
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(summary, dict) and {"armtrack_version", "settings", "cases"} <= summary.keys()


def _whole(x: float) -> bool:
    return abs(x - round(x)) <= 1e-9 * max(1.0, abs(x))


def _write_case(folder: outputs.OutputFolder, case: int, result: SimulationResult, fmt: str = "png") -> list[str]:
    """Write the CSV (0.01 s grid) and the four figures (every recorded sample) of one case."""
    names = case_files(case, fmt)
    with folder.file(names[0], "w") as fh:
        result.resample(CSV_DT).write_csv(fh)
    ref = REFERENCE_TEX[case]
    figures = (
        plotting.plot_tracking(result, title=f"Fig. {2 * case - 1}. Case {case}, {ref}: joint trajectories"),
        plotting.plot_velocity_error(result, title=f"Fig. {2 * case}. Case {case}, {ref}: velocity estimation error"),
        plotting.plot_tracking_error(result, log=True, title=f"Case {case}, {ref}: tracking error norm"),
        plotting.plot_torque(result, title=f"Case {case}, {ref}: applied torque"),
    )
    for fig, name in zip(figures, names[1:], strict=True):
        with folder.file(name) as fh:
            plotting.write_figure(fig, fh, fmt)
    return list(names)
