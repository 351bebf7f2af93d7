"""``armtrack drive``: the experiment's controller and observer on a Franka arm (or franky-sim).

The experiment file is an ``armtrack run`` file without ``[robot]`` (the model comes from the
robot) and with an optional ``[drive]`` table of safety settings
(:mod:`armtrack.drive.settings`). Everything is checked before the arm moves: the file and the
output folder before connecting, the model, the reference, the start and the sampled loop
before the first motion, and the space of the log is taken in the output folder then
(:func:`armtrack.drive.report.reserve_log`). Once the robot moved, whatever ends the drive
(t_final, an abort, Ctrl-C, SIGTERM, a full disk) is followed by the stop motion, then the log
(``drive.csv`` first, into its reserved space, ``summary.json`` last), then an exit code that
says the robot moved (:data:`EXIT_CODES`). The outputs are listed in :mod:`armtrack.drive.report`.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from armtrack.cli._drive_outputs import drive_summary, json_bytes, outputs_after, print_summary
from armtrack.errors import ArmtrackError, ConfigError

#: the clocks of --franka-sim (armtrack.drive.sim.CLOCKS, without importing it)
SIM_CLOCKS = ("lockstep", "realtime")

#: exit codes of ``armtrack drive``; every code but 2 means that the robot moved
EXIT_CODES = {
    0: "done: the reference was tracked to t_final; the log is written",
    1: "aborted by a safety condition or by the robot after moving; the robot stopped, the log is written",
    2: "refused or interrupted before the robot moved: nothing moved, nothing was written",
    5: "the robot moved and stopped, but an output could not be written (the message says which, and where the log is)",
    130: "interrupted by Ctrl-C after moving: stopped with the stop motion, the log is written",
    143: "terminated by SIGTERM after moving: stopped with the stop motion, the log is written",
}
EXIT_WRITE_FAILED = 5
_EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}

EPILOG = (
    """\
experiment file: as for armtrack run (see armtrack run --help), without [robot], plus
  [drive]   position_margin (rad, 0.05), velocity_fraction (0.5), torque_fraction (0.5),
            max_start_distance (rad, 0.3), max_tracking_error (rad, 0.05),
            max_saturation_time (s, 0.05), max_missed_deadlines (5), max_delta_tau (N·m, 1.0),
            move_speed (franky relative dynamics factor, 0.1);
            friction_feedforward (7 values, N·m per joint, off) and friction_velocity_scale
            (rad/s, 0.01): Coulomb friction fed forward from the reference, f_c tanh(q̇_d / ε); with an
            identified model, friction_velocity_scale alone sets ε of its feedforward (default: its v_s)
  [initial_state] q0: where the joint motion takes the arm before torque control (default q_d(0))
  [model]   identified = "DIR" (or --model DIR): the controller and observer use an identification
            of armtrack identify (its inertias and rotor inertias), and its damping and friction are
            fed forward on q̇_d; the robot's own URDF is still checked against the robot

A loop that armtrack's sampled-loop check predicts unstable (spectral radius ρ ≥ 1 on the
robot's model) is refused before moving unless --allow-unstable.

--franka-sim clocks (--sim-clock):
  lockstep  (default) each 1 ms step of the simulated arm waits for the torque of the sample
            before it, never faster than the wall clock: a busy computer slows the drive down
            but never makes it miss, skip or delay a sample (late steps are counted, not
            aborted on)
  realtime  franky-sim's own 1 kHz wall clock, as a robot: a late torque is not waited for,
            the previous one is held; a busy computer can then skip samples or end the motion
            (franky's 50 ms torque watchdog, max_missed_deadlines)

An abort's reason is printed on stderr (also with -q).

exit status:
"""
    + "\n".join(f"  {code:>3}  {text}" for code, text in EXIT_CODES.items())
    + """

examples:
  armtrack drive examples/drive_fr3.toml --franka-sim
  armtrack drive examples/drive_fr3.toml --franka 172.16.0.2 --dry-run"""
)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "drive",
        help="run the controller and observer on a Franka arm (or the franky-sim simulator)",
        description="Connect to a Franka arm through franky, build armtrack's model from the robot's own URDF, "
        "check it and the reference, move to the start and track the reference with the backstepping "
        "controller and the velocity observer from measured joint positions in a 1 kHz torque loop.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("experiment", metavar="EXPERIMENT.toml", type=Path, help="the experiment file")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--franka", metavar="HOST", help="the robot's FCI address")
    where.add_argument("--franka-sim", action="store_true", help="start franky-sim on loopback and drive it")
    p.add_argument(
        "--sim-clock", choices=SIM_CLOCKS, help="with --franka-sim: the simulator's clock, see below (lockstep)"
    )
    p.add_argument("--dry-run", action="store_true", help="connect and check everything, do not move")
    p.add_argument("--out", metavar="DIR", type=Path, help="output folder (default armtrack-out/drive)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    p.add_argument("--no-realtime", action="store_true", help="do not require a real-time kernel (--franka)")
    p.add_argument(
        "--allow-unstable",
        action="store_true",
        help="drive even if the sampled-loop check predicts the loop unstable (ρ ≥ 1), e.g. to test the aborts",
    )
    p.add_argument("--model", metavar="DIR", type=Path, help="the controller's model: an armtrack identify folder")
    p.set_defaults(run=run)


class _Stopped(BaseException):
    """SIGTERM before the robot moved (raised in the main thread, like KeyboardInterrupt for Ctrl-C)."""


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    def on_sigterm(signum, frame) -> None:
        raise _Stopped

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run(args: argparse.Namespace) -> int:
    """``armtrack drive`` (the caller's scheduling policy kept: see :func:`armtrack.drive.franka.scheduling_kept`)."""
    from armtrack.drive.franka import scheduling_kept

    with scheduling_kept():
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from armtrack.drive import report
    from armtrack.drive.settings import DEFAULT_OUT, read_drive_file

    settings = _with_model(read_drive_file(args.experiment), args)
    if args.sim_clock is not None and not args.franka_sim:
        raise ConfigError("--sim-clock sets the clock of franky-sim: use it with --franka-sim")
    out = args.out or settings.out_dir or DEFAULT_OUT
    if not args.dry_run:
        out = report.check_drive_outputs(out, overwrite=args.force, fmt=settings.figure_format)
    try:
        with _sigterm_raises(), contextlib.ExitStack() as stack:
            # locked for the drive's life; removed at the end if the drive wrote nothing there
            folder = None if args.dry_run else stack.enter_context(report.open_drive_outputs(out, overwrite=args.force))
            if args.franka_sim:
                from armtrack.drive.sim import EmbeddedSim

                sim = stack.enter_context(EmbeddedSim(clock=_sim_clock(args)))
                host, realtime = sim.host, False
                print(f"franky-sim (MuJoCo) serving a simulated FR3 on {host}, {sim.clock} clock", file=sys.stderr)
            else:
                host, realtime = args.franka, not args.no_realtime
            return _drive(args, settings, folder, host, realtime, stack)
    except (KeyboardInterrupt, _Stopped) as exc:
        what = "Ctrl-C" if isinstance(exc, KeyboardInterrupt) else "SIGTERM"
        print(f"armtrack drive: {what} before the robot moved: nothing moved, nothing was written", file=sys.stderr)
        return 2


def _with_model(settings, args: argparse.Namespace):
    """The drive file with ``--model DIR`` as its ``[model] identified``; an identified model and a
    ``[drive] friction_feedforward`` (two sources of the same friction) are refused."""
    tables = dict(settings.tables)
    if args.model is not None:
        if "model" in tables:
            raise ConfigError(f"{args.experiment.name}: [model] is given in the file and as --model; keep one")
        tables["model"] = {"identified": str(args.model.expanduser().resolve())}
    if settings.coulomb and "identified" in tables.get("model", {}):
        raise ConfigError(
            f"{args.experiment.name}: [drive] friction_feedforward and an identified model both give the friction "
            "to feed forward; remove friction_feedforward (the identification's damping and friction are used)"
        )
    return dataclasses.replace(settings, tables=tables)


def _feedforward(settings, exp, nv: int):
    """The friction fed forward: the [drive] table's, else the identified model's (its ε from
    ``friction_velocity_scale`` when the file sets it), else none (None)."""
    from armtrack.drive import franka

    if settings.coulomb:
        return franka.FrictionFeedforward(settings.coulomb, settings.velocity_scale).model(nv)
    if exp.model_friction is not None and settings.velocity_scale_given:
        return dataclasses.replace(exp.model_friction, velocity_scale=settings.velocity_scale)
    return None


def _drive(args, settings, folder, host: str, realtime: bool, stack: contextlib.ExitStack) -> int:
    from armtrack.drive import franka, report
    from armtrack.experiment import experiment_from_dict

    handle = franka.connect(host, realtime=realtime)
    # robot.urdf is kept aside (inside the output folder, removed at the end) until the robot moves
    model_dir = (
        Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="armtrack-drive-")))
        if folder is None
        else folder.scratch()
    )
    robot, model_info = franka.model_from_robot(handle, model_dir)
    mc = model_info["model_check"]
    print(
        f"model: {robot.name} from the robot's URDF + {model_info['load']['mass']:.3f} kg flange load; "
        f"M(q) agrees to {mc['mass_rel_diff']:.1e}, G(q) to {mc['gravity_rel_diff']:.1e} at {mc['postures']} postures",
        file=sys.stderr,
    )
    data = {k: v for k, v in settings.tables.items() if k != "output"}
    tables = {**data, "robot": {"urdf": str((model_dir / "robot.urdf").resolve())}}
    tables.setdefault("simulation", {}).setdefault("mode", "sampled")
    exp = experiment_from_dict(tables, base_dir=args.experiment.parent, source=str(args.experiment))
    friction = _feedforward(settings, exp, robot.nv)
    if exp.model is not None:
        kind = "identified" if exp.model_friction is not None else "[model]"
        print(f"controller model: {exp.model.name} ({kind})", file=sys.stderr)

    def log(text: str) -> None:
        print(text, file=sys.stderr)

    plan = franka.prepare(handle, exp, robot, settings.limits, friction=friction,
                          allow_unstable=args.allow_unstable, log=log)  # fmt: skip
    if args.dry_run:
        print("dry run: all checks passed, nothing moved")
        return 0
    rows = plan.tracker.capacity
    report.reserve_log(
        folder, {"drive.csv": report.drive_csv_bytes(robot.joint_names, rows), "summary.json": report.SUMMARY_BYTES}
    )  # a refusal, or an error before the first motion command: the folder's close removes the space
    lockstep = args.franka_sim and _sim_clock(args) == "lockstep"  # a late step is waited for, not missed
    outcome = franka.execute(handle, plan, log=log, deadlines=not lockstep)  # the robot moves; nothing is raised
    if args.franka_sim:
        outcome.info["simulator"] = {"name": "franky-sim", "clock": _sim_clock(args)}
    return _finish(args, exp, tables, outcome, model_info, settings.limits, folder, model_dir)


def _sim_clock(args: argparse.Namespace) -> str:
    return args.sim_clock or "lockstep"


@contextlib.contextmanager
def _signals_noted(noted: list[str]) -> Iterator[None]:
    """While the log is written after the motion, Ctrl-C and SIGTERM are noted, not obeyed."""

    def note(signum, frame) -> None:
        noted.append(signal.Signals(signum).name)

    previous = {s: signal.signal(s, note) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _finish(args, exp, tables, outcome, model_info, limits, folder, model_dir: Path) -> int:
    """Write the log and the outputs after the motion, each on its own (each atomic, through the
    drive's output folder), and choose the exit code."""
    from armtrack.drive import report

    out = folder.path
    noted: list[str] = []
    written: list[str] = []
    failed: dict[str, str] = {}

    def attempt(name: str, write: Callable[[], object]) -> bool:
        try:
            write()
        except (OSError, ArmtrackError, ValueError, RuntimeError) as exc:
            failed[name] = f"{type(exc).__name__}: {exc}"
            return False
        written.append(name)
        return True

    with _signals_noted(noted):
        csv_text = report.drive_csv_text(outcome).encode()
        if not attempt("drive.csv", lambda: folder.write_bytes("drive.csv", csv_text)):  # into its reserved space
            attempt("drive.rescue.csv", lambda: folder.write_bytes("drive.rescue.csv", csv_text))
        urdf = (model_dir / "robot.urdf").read_bytes()
        attempt("robot.urdf", lambda: folder.write_bytes("robot.urdf", urdf))
        extra = outputs_after(args, exp, tables, outcome, folder, attempt) if outcome.result is not None else {}
        summary = drive_summary(args, exp, outcome, model_info, limits, extra, written, failed, noted)
        if not attempt("summary.json", lambda: folder.write_bytes("summary.json", json_bytes(summary))):
            summary["files"] = written
    print_summary(summary, out, failed)
    if failed:
        return EXIT_WRITE_FAILED
    if outcome.info.get("signal") in _EXIT_SIGNAL:
        return _EXIT_SIGNAL[outcome.info["signal"]]
    return 1 if outcome.aborted else 0
