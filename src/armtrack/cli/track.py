"""``armtrack track`` and ``armtrack run``: any URDF, any reference trajectory.

``track`` describes the experiment with options; ``run`` reads it from a TOML file (see
:mod:`armtrack.experiment`). Both validate everything before simulating, then write
``trajectory.csv``, ``summary.json``, ``tracking.png`` and ``errors.png`` to the output folder
and print the metrics. Existing files are never replaced without ``--force``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any

from armtrack.cli._component_args import COMPONENT_HELP, add_component_arguments, component_tables
from armtrack.cli._console import EXIT_GROWING, tidy_path
from armtrack.cli._robot_args import add_robot_arguments, robot_table
from armtrack.cli._types import number, path
from armtrack.experiment import (
    FIGURE_FORMATS,
    GAIN_NAMES,
    OUTPUT_FILES,
    Experiment,
    check_outputs,
    experiment_from_dict,
    load_experiment,
    open_outputs,
    parse_gains,
    run_experiment,
)
from armtrack.io import outputs
from armtrack.models.units import JointUnits
from armtrack.parts.observers.linear import DISCRETIZATIONS
from armtrack.simulation import MODES
from armtrack.trajectories.spec import spec_help, split_spec

_log = logging.getLogger(__name__)

TRACK_EPILOG = f"""\
{spec_help()}

gains SPEC: NAME=VALUE,... with NAME in {", ".join(GAIN_NAMES)} (default: the paper's 2, 30, 30)
  VALUE: one number (× identity) or one per joint separated by ';' (quote it in the shell)
  K1=mdiag:S   K1 = S·diag(M(q0)), the gain scaled by the joint inertias at the start
               (keeps K1/M_jj = S on every joint; needed on light wrists in sampled mode)
  e.g. --gains Lambda1=2,K1=mdiag:30,L_d=30

initial state --q0: 'reference' (q_d(0), default), 'neutral' (all zero), 'offset:X'
  (q_d(0) + X, X one number or one per joint), or joint coordinates 'a;b;...' (rad);
  write --q0='-0.1;0.2;...' when the first value is negative

{COMPONENT_HELP}

examples:
  armtrack track --robot panda --lock panda_finger_joint1 --lock panda_finger_joint2 \\
      --trajectory sinusoid:amplitude=0.2,frequency=0.25 --q0 offset:0.05 --t-final 8
  armtrack track --robot ur5 --trajectory quintic:delta=0.5,duration=3 --mode sampled \\
      --gains K1=mdiag:30
  armtrack track --urdf my_arm.urdf --package-dir ~/ws/src --trajectory spline:csv=waypoints.csv --html replay.html

writes {", ".join(OUTPUT_FILES)} to --out DIR (default armtrack-out/<robot name>)."""

RUN_EPILOG = """\
experiment file (TOML; paths are relative to the file):
  description = "..."
  [robot]          example = "panda"  |  urdf = "arm.urdf", package_dirs = [...], srdf = "..."
                   lock = ["joint", ...]  or  lock = {joint = value}
  [trajectory]     family = "sinusoid" and the family's keys (see armtrack track --help)
  [gains]          Lambda1, K1, L_d: number, list, matrix or "mdiag:30" (K1)
  [initial_state]  q0 = "reference" | "neutral" | "offset:0.05" | [values];  v0; q_hat0
  [simulation]     mode = "continuous" | "sampled", rate (Hz), t_final (s), settle_time (s),
                   discretization = "euler" | "exact", substeps (RK4 steps of the plant per sample)
  [output]         dir = "...", format = "png" | "pdf" | "svg"
  [controller] [observer] [plant] [sensor] [actuator] [model]: the loop's parts, e.g.
                   [controller] type = "computed_torque", K_p = 100, K_d = 20
                   [plant] type = "mujoco", friction = 0.5   [sensor] bits = 14, delay = 1
                   [actuator] limits = "urdf"   [model] inertia_scale = 1.2
                   (see armtrack track --help and examples/realistic_panda.toml)

examples:
  armtrack run examples/panda.toml
  armtrack run examples/ur5.toml --out /tmp/ur5 --force"""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``track`` and ``run``."""
    track = subparsers.add_parser(
        "track",
        help="track a reference trajectory on any URDF (options on the command line)",
        description="Simulate the backstepping controller (eq. 14) with the velocity observer (eq. 15) on a "
        "robot of your choice tracking a reference trajectory, and write the results.",
        epilog=TRACK_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_arguments(track)
    track.add_argument("--trajectory", metavar="SPEC", required=True, help="reference trajectory, see below")
    track.add_argument("--gains", metavar="SPEC", help="controller and observer gains, see below")
    track.add_argument("--mode", choices=MODES, default="continuous", help="closed-loop model (continuous)")
    track.add_argument("--rate", metavar="HZ", type=number, default=1000.0, help="sampling rate, sampled mode (1000)")
    track.add_argument(
        "--discretization", choices=DISCRETIZATIONS, default="euler", help="the observer's rule, sampled mode (euler)"
    )
    track.add_argument(
        "--substeps", metavar="N", type=int, default=1, help="RK4 steps of the plant per sample, sampled mode (1)"
    )
    track.add_argument("--t-final", metavar="T", type=number, default=10.0, help="duration in s (10)")
    track.add_argument("--settle-time", metavar="T", type=number, help="metrics over t ≥ T s (min(5, t_final/2))")
    track.add_argument("--q0", metavar="STATE", help="initial configuration (reference), see below")
    add_component_arguments(track)
    _output_arguments(track)
    track.set_defaults(run=run_track)

    run = subparsers.add_parser(
        "run",
        help="run an experiment described in a TOML file",
        description="Load and check an experiment file, simulate it and write the results.",
        epilog=RUN_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("experiment", metavar="EXPERIMENT.toml", type=Path, help="the experiment file")
    _output_arguments(run)
    run.set_defaults(run=run_file)


def _output_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", metavar="DIR", type=path, help="output folder (default armtrack-out/<robot name>)")
    parser.add_argument("--force", action="store_true", help="replace existing output files")
    parser.add_argument(
        "--format", choices=FIGURE_FORMATS, help="file format of the figures (png, or the file's [output] format)"
    )
    parser.add_argument("--view", action="store_true", help="replay the run in a meshcat viewer (until Ctrl-C)")
    parser.add_argument("--html", metavar="FILE", type=path, help="write a standalone HTML replay of the run")


def run_track(args: argparse.Namespace) -> int:
    """``armtrack track``: build the experiment from the options, then run it."""
    return _execute(experiment_from_args(args), args)


def run_file(args: argparse.Namespace) -> int:
    """``armtrack run EXPERIMENT.toml``."""
    return _execute(load_experiment(args.experiment), args)


def experiment_from_args(args: argparse.Namespace) -> Experiment:
    """The :class:`Experiment` that the options of ``armtrack track`` describe."""
    robot = robot_table(args)
    family, params = split_spec(args.trajectory)
    simulation: dict[str, Any] = {
        "mode": args.mode, "rate": args.rate, "t_final": args.t_final, "discretization": args.discretization,
        "substeps": args.substeps,
    }  # fmt: skip
    if args.settle_time is not None:
        simulation["settle_time"] = args.settle_time
    data: dict[str, Any] = {
        "robot": robot,
        "trajectory": {"family": family, **params},
        "gains": parse_gains(args.gains) if args.gains else {},
        "initial_state": {} if args.q0 is None else {"q0": args.q0},
        "simulation": simulation,
        **component_tables(args),
    }
    return experiment_from_dict(data, base_dir=".", source="command line: armtrack track")


def _execute(exp: Experiment, args: argparse.Namespace) -> int:
    """Check the outputs and the viewer's needs, run, write, print, then replay if asked."""
    if args.format is not None:
        exp = replace(exp, figure_format=args.format)
    out = args.out if args.out is not None else exp.output_dir
    viz: ModuleType | None = None
    if args.view or args.html is not None:
        import armtrack.viz  # meshcat is imported only when a replay is asked for

        viz = armtrack.viz
        if args.html is not None:  # a path that cannot be written is reported now, not after the run
            outputs.check_file(args.html, overwrite=args.force, what="HTML replay", hint="choose another --html FILE")
            viz.check_html_path(args.html, overwrite=args.force)
    check_outputs(out, overwrite=args.force, extra=[args.html] if args.html is not None else [], fmt=exp.figure_format)
    if viz is not None:
        exp.robot.visual_model()  # so are missing meshes
    with open_outputs(out, overwrite=args.force, fmt=exp.figure_format) as folder:  # locked while the run lasts
        _log.info("%s", _headline(exp))
        note = exp.components.urdf_effects_note(exp.robot)
        if note is not None:
            _log.info("%s", note)
        result, summary = run_experiment(exp, folder, progress=args.progress)
        for line in debug_lines(exp, result.info):
            _log.debug("%s", line)
    print(format_summary(summary, out))
    if viz is not None and args.html is not None:
        path = viz.export_html(exp.robot, result, args.html, overwrite=args.force)
        print(f"wrote {tidy_path(path)}")
    if viz is not None and args.view:
        viz.serve_replay(exp.robot, result)
    verdict = summary["sampled_loop"]
    if verdict is not None and verdict["diverging"]:
        print(growing_text(verdict, args.command), file=sys.stderr)
        return EXIT_GROWING
    return 0


def growing_text(verdict: dict[str, Any], command: str) -> str:
    """The line printed when a run predicted unstable grows (exit code EXIT_GROWING)."""
    growth = verdict["growth"]
    return (
        f"armtrack {command}: the sampled loop was predicted unstable (ρ = {verdict['rho']:.4g} ≥ 1: "
        f"{verdict['verdict']}) and the run's error grows: over the last quarter of the run ‖q − q_d‖ reached "
        f"{growth['tracking_error']:.3g}× and ‖q̇ − q̂̇‖ {growth['velocity_error']:.3g}× their largest over the "
        f"quarter before; the results were written, but they do not converge (exit code {EXIT_GROWING})"
    )


def debug_lines(exp: Experiment, info: dict[str, Any]) -> list[str]:
    """What ``-v`` shows after a run: the parts chosen, which implementation ran and why, the
    solver's statistics and the sampled-loop check."""
    parts = {k: v for k, v in exp.parts().items() if v is not None}
    lines = ["parts: " + ", ".join(f"{role} {type(part).__name__}" for role, part in parts.items())]
    lines.append(f"plant: {_entries(info.get('plant') or {}, 'type')}")
    for key, what in (("sample_period", "sample period"), ("rhs", "continuous right-hand side")):
        if key in info:
            lines.append(f"{what}: {_entries(info[key], 'implementation')}")
    if exp.mode == "continuous":
        stats = info.get("solver_stats", {})
        lines.append(
            f"solver: {info.get('solver')} (rtol {info.get('rtol'):g}, atol {info.get('atol'):g}), "
            f"{stats.get('steps')} steps, {stats.get('rhs_evaluations')} evaluations of the right-hand side"
        )
    else:
        lines.append(
            f"solver: {round(exp.t_final * exp.rate)} periods of {1e3 / exp.rate:.6g} ms, "
            f"{info.get('plant_integrator')}"
        )
    if "sampled_check" in info:
        lines.append(f"sampled-loop check: ρ = {info['sampled_check']['rho']:.6g}, {info['sampled_check']['verdict']}")
    return lines


def _headline(exp: Experiment) -> str:
    family = exp.trajectory_spec.get("family", type(exp.trajectory).__name__)
    rate = f" at {exp.rate:g} Hz" if exp.mode == "sampled" else ""
    return f"{exp.robot.name} ({exp.robot.nv} joints), {family}, {exp.mode}{rate}, {exp.t_final:g} s"


def _entries(d: dict[str, Any], head: str) -> str:
    """``{"type": "pinocchio", "ideal": True}`` → ``"pinocchio (ideal: True)"``."""
    rest = ", ".join(f"{k}: {v}" for k, v in d.items() if k != head)
    return f"{d.get(head, '?')} ({rest})" if rest else str(d.get(head, "?"))


def format_summary(summary: dict[str, Any], out: Path) -> str:
    """The metrics of a summary as a few lines of text, in each joint's units."""
    m = summary["metrics"]
    settle = m["settle_time"]
    rate = m["convergence_rate"]
    units = JointUnits.of(summary["settings"]["robot"]["joint_types"])
    peaks = ", ".join(f"{j} {v:.3g} {units.joint(i, 'effort')}" for i, (j, v) in enumerate(m["peak_torque"].items()))
    lines = [
        f"max ‖q − q_d‖ over t ≥ {settle:g} s:    {m['max_tracking_error']:.3e} {units.common()}",
        f"RMS ‖q − q_d‖ over t ≥ {settle:g} s:    {m['rms_tracking_error']:.3e} {units.common()}",
        f"max ‖q̇ − q̂̇‖ over t ≥ {settle:g} s:    {m['max_velocity_error']:.3e} {units.common('velocity')}",
        f"convergence rate of ‖q − q_d‖:      {'n/a' if rate is None else f'{rate:.3f} 1/s'}",
        f"peak |τ|: {peaks}",
        f"wrote {', '.join(summary['files'])} to {tidy_path(out)} (simulation {summary['wall_time_s']:.1f} s)",
    ]
    return "\n".join(lines)
