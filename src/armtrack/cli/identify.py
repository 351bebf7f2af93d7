"""``armtrack identify``: the arm's parameters from logs of its joint positions and torques.

Reads one or more logs (armtrack's ``trajectory.csv``, the drive's ``drive.csv``, Parquet or any
CSV with ``t``, ``q[joint]``, ``tau[joint]``), identifies the base parameters, friction and
rotor inertia of the robot given by ``--robot``/``--urdf``/``--mjcf`` (with its locks), and writes
the folder of :mod:`armtrack.identify.report` (``identified.urdf``, or ``identified.xml`` for an
MJCF robot, ``identification.json``, figures).
Everything is checked before any work; nothing is replaced without ``--force``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from armtrack.cli._robot_args import add_robot_arguments, robot_table
from armtrack.cli._types import number, path

EPILOG = """\
logs: armtrack's trajectory.csv (t, q[joint], tau[joint]), the drive's drive.csv (t, q[joint],
  tau_J[joint]: the joint torque the robot reports), Parquet, or any CSV with those columns;
  other columns are ignored. Only positions and torques are used: q̇ and q̈ come from a
  zero-phase Butterworth filter whose cut-off is chosen from the excitation's band (printed).

model: per body Pinocchio's 10 inertial parameters; per joint viscous damping b, Coulomb
  friction f_c tanh(q̇/v_s) and rotor inertia I_a (--no-friction, --no-armature), optionally a
  torque offset (--offset). Base parameters by pivoted QR; OLS, WLS, or (default) the
  physically consistent fit (every link a rigid body, b, f_c, I_a ≥ 0), which needs
  pip install 'armtrack[identify]'.

writes identified.urdf (identified.xml for an --mjcf robot: its MJCF with the bodies' <inertial>
  and the joints' damping, frictionloss, armature replaced; needs MuJoCo), identification.json,
  torque_validation.png (torque_fit.png without --validate) and parameters.png to --out DIR;
  give DIR to the loop as [model] identified = "DIR", armtrack track --model DIR or armtrack
  drive --model DIR.

examples:
  armtrack identify armtrack-out/excite/trajectory.csv --robot panda --out armtrack-out/identified
  armtrack identify drive/drive.csv --urdf drive/robot.urdf --validate check/drive.csv --out identified
  armtrack identify run/trajectory.csv --mjcf arm.xml --out identified"""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "identify",
        help="identify the arm's inertial parameters, friction and rotor inertia from position and torque logs",
        description="Identify the base parameters, friction and rotor inertia of a robot from logs of its joint "
        "positions and torques, and write the identified model as a URDF and a JSON report.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("logs", metavar="LOG", nargs="+", type=path, help="log files (CSV or Parquet)")
    add_robot_arguments(p)
    p.add_argument("--validate", metavar="LOG", type=path, help="a log of another motion to check the prediction on")
    p.add_argument("--method", choices=("consistent", "wls", "ols"), default="consistent",
                   help="estimator (consistent: physically consistent, the default)")  # fmt: skip
    p.add_argument("--no-friction", action="store_true", help="no damping or Coulomb friction terms")
    p.add_argument("--no-armature", action="store_true", help="no rotor-inertia terms")
    p.add_argument("--offset", action="store_true", help="a constant torque offset per joint")
    p.add_argument("--friction-velocity", metavar="VS", type=_velocity, default="auto",
                   help="v_s of f_c tanh(q̇/v_s), rad/s, or auto (default: per joint, least residual)")  # fmt: skip
    p.add_argument("--min-velocity", metavar="V", type=_min_velocity, default="auto",
                   help="fit a joint's equation only where it moves at least V rad/s (0 keeps all), or auto (the "
                        "default: per joint, from the log's noise and the filter's window)")  # fmt: skip
    p.add_argument("--cutoff", metavar="HZ", type=number, help="low-pass cut-off (default: from the band)")
    p.add_argument("--excitation", metavar="FILE", type=path,
                   help="the excitation file the logs played (its band H f0 sets the cut-off)")  # fmt: skip
    p.add_argument("--torque-shift", metavar="S", type=number, default=0.0,
                   help="the logged torque acts at t + S s (0; h/2 held after its sample, −h/2 before)")  # fmt: skip
    p.add_argument("--derivatives", choices=("filter", "given"), default="filter",
                   help="filter (default: from q alone) or given (the logs' v[joint], a[joint] columns)")  # fmt: skip
    p.add_argument("--out", metavar="DIR", type=path, default=Path("armtrack-out/identify"), help="output folder")
    p.add_argument("--format", choices=("png", "pdf", "svg"), default="png", help="figure format (png)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    p.set_defaults(run=run)


def _velocity(text: str) -> float | str:
    return "auto" if text.strip() == "auto" else number(text)


def _min_velocity(text: str) -> float | str:
    """``auto`` or a speed (rad/s); a refusal names both."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return number(text)
    except argparse.ArgumentTypeError as exc:
        hint = "or 'auto' (the default: a threshold per joint from the log)"
        raise argparse.ArgumentTypeError(f"{exc}; {hint}") from None


def run(args: argparse.Namespace) -> int:
    """``armtrack identify``."""
    from armtrack.experiment.loading import load_robot
    from armtrack.identify import IdentifySettings, ModelTerms, identify, read_log, report
    from armtrack.identify.pipeline import require_urdf
    from armtrack.trajectories.fourier import FourierSeries

    robot = load_robot(robot_table(args))
    terms = ModelTerms(friction=not args.no_friction, armature=not args.no_armature, offset=args.offset,
                       friction_velocity=args.friction_velocity)  # fmt: skip
    settings = IdentifySettings(method=args.method, terms=terms, cutoff=args.cutoff, derivatives=args.derivatives,
                                torque_shift=args.torque_shift, min_velocity=args.min_velocity)  # fmt: skip
    require_urdf(robot)  # before any log is read
    with report.open_outputs(args.out, overwrite=args.force, fmt=args.format) as folder:  # locked for the command
        band = None if args.excitation is None else FourierSeries.from_file(args.excitation, robot.joint_names).band
        given = args.derivatives == "given"
        logs = [read_log(p, robot.joint_names, derivatives=given) for p in args.logs]
        check = None if args.validate is None else read_log(args.validate, robot.joint_names, derivatives=given)
        result = identify(logs, robot, settings, band=band)
        validation = None if check is None else result.validate(check)
        files = report.write(result, folder, validation=validation, fmt=args.format)
    for line in report.summary_lines(result, validation):
        print(line)
    print(f"wrote {', '.join(files)} to {args.out}", file=sys.stdout)
    return 0
