"""``armtrack excite``: an excitation trajectory for identification (see :mod:`armtrack.identify.excitation`).

Writes to ``--out DIR``:

* ``excitation.json`` — the Fourier series (the ``fourier`` trajectory family reads it:
  ``[trajectory] family = "fourier"``, ``file = "excitation.json"``, or
  ``--trajectory fourier:file=DIR/excitation.json``) and its design report (condition number
  before and after, the limits used, the peak share of each limit, the nominal torque's);
* ``experiment.toml`` — ``armtrack run`` of it on the robot's model (sampled at 1 kHz);
* ``drive.toml`` — the same for ``armtrack drive`` (no ``[robot]``; the ``[drive]`` safety
  defaults written out);
* ``excitation.png`` — q, q̇, q̈ per joint over one period against the limits.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from armtrack.cli._robot_args import add_robot_arguments, robot_table
from armtrack.cli._types import number, path

EPILOG = """\
the series: q_j(t) = s_j + Σ_l a_jl sin(2π l f0 t) + b_jl (cos(2π l f0 t) − 1), l = 1 … H, from rest
  at the start posture s back to rest at s after every period 1/f0; the coefficients minimise the
  condition number of the base regressor (inertial, friction and rotor-inertia columns) inside the
  position limits less a margin, a fraction of the URDF velocity limits and an acceleration limit,
  with the nominal torque below a fraction of the effort limits.

examples:
  armtrack excite --robot panda --duration 40 --out armtrack-out/excite
  armtrack run armtrack-out/excite/experiment.toml
  armtrack track --robot panda --trajectory fourier:file=armtrack-out/excite/excitation.json --mode sampled \\
      --gains K1=mdiag:10,Lambda1=5 --t-final 40"""

#: gains written into the experiment files (those of examples/drive_fr3.toml: stable at 1 kHz on light wrists)
GAINS = {"Lambda1": 5.0, "K1": "mdiag:10", "L_d": 30.0}
FILES = ("excitation.json", "experiment.toml", "drive.toml", "excitation.png")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "excite",
        help="design an excitation trajectory for identification (a Fourier series of best condition)",
        description="Design a periodic Fourier-series trajectory, from rest to rest, that keeps within the joint, "
        "velocity, acceleration and torque limits and minimises the condition number of the identification's base "
        "regressor; write it as a trajectory file and experiment files that play it.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_arguments(p)
    p.add_argument("--duration", metavar="T", type=number, default=40.0, help="at least T s, whole periods (40)")
    p.add_argument("--harmonics", metavar="H", type=int, default=5, help="harmonics per joint (5)")
    p.add_argument("--base-frequency", metavar="HZ", type=number, default=0.1, help="f0, Hz (0.1: 10 s period)")
    p.add_argument("--start", metavar="Q", help="start posture 'a;b;...' rad (default the robot's reference posture)")
    p.add_argument("--position-margin", metavar="RAD", type=number, default=0.1, help="kept from limits (0.1)")
    p.add_argument("--amplitude", metavar="RAD", help="largest |q − start| per joint, one or 'a;b;...' (none)")
    p.add_argument("--velocity-fraction", metavar="F", type=number, default=0.45, help="of the URDF limits (0.45)")
    p.add_argument("--max-acceleration", metavar="A", default="3", help="rad/s², one or 'a;b;...' (3)")
    p.add_argument("--torque-fraction", metavar="F", type=number, default=0.45, help="of the effort limits (0.45)")
    p.add_argument("--no-friction", action="store_true", help="leave the friction columns out of the condition")
    p.add_argument("--no-armature", action="store_true", help="leave the rotor-inertia columns out")
    p.add_argument("--iterations", metavar="N", type=int, default=100, help="optimiser iterations (100)")
    p.add_argument("--seed", metavar="SEED", type=int, default=0, help="seed of the initial coefficients (0)")
    p.add_argument("--out", metavar="DIR", type=path, default=Path("armtrack-out/excite"), help="output folder")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    p.set_defaults(run=run)


def _settings(args: argparse.Namespace, robot) -> Any:
    from armtrack.identify.excitation import ExcitationSettings
    from armtrack.identify.regressor import ModelTerms
    from armtrack.trajectories.spec import per_joint

    start = None if args.start is None else tuple(per_joint(args.start, robot, "--start"))
    acc = per_joint(args.max_acceleration, robot, "--max-acceleration")
    amp = None if args.amplitude is None else tuple(per_joint(args.amplitude, robot, "--amplitude").tolist())
    return ExcitationSettings(
        duration=args.duration, harmonics=args.harmonics, base_frequency=args.base_frequency, start=start,
        position_margin=args.position_margin, amplitude=amp, velocity_fraction=args.velocity_fraction,
        max_acceleration=tuple(acc.tolist()), torque_fraction=args.torque_fraction,
        terms=ModelTerms(friction=not args.no_friction, armature=not args.no_armature),
        iterations=args.iterations, seed=args.seed,
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """``armtrack excite``."""
    from armtrack.experiment.loading import load_robot
    from armtrack.identify.excitation import design_excitation
    from armtrack.io import outputs as _outputs

    table = robot_table(args)
    robot = load_robot(table)
    settings = _settings(args, robot)
    with _outputs.output_folder(args.out, files=FILES, overwrite=args.force) as folder:  # locked for the command
        series, report = design_excitation(robot, settings)
        if "urdf" in table:
            table = {**table, "urdf": str(Path(table["urdf"]).resolve())}
        with folder.transaction():  # the four files take their names together, or none does
            _write(folder, series, report, robot, table)
    _print(report, robot, folder.path)
    return 0


def _write(folder, series, report: dict[str, Any], robot, table: dict[str, Any]) -> None:
    """The excitation, the two experiment files that play it and its figure, through ``folder``."""
    from armtrack.drive.report import experiment_toml_text
    from armtrack.drive.safety import SafetyLimits
    from armtrack.identify.figures import excitation_figure
    from armtrack.io.formats import dumps
    from armtrack.plotting import write_figure

    folder.write_text(FILES[0], dumps({**series.to_dict(), "design": report}, indent=2) + "\n")
    tables = _tables(series.duration, table)
    header = f"written by armtrack excite: the excitation {FILES[0]} on the robot's model (armtrack run)"
    folder.write_text(FILES[1], experiment_toml_text(tables, header))
    drive = {k: v for k, v in tables.items() if k not in ("robot", "output")}
    drive["drive"] = SafetyLimits().to_dict()
    drive["output"] = {"dir": "drive"}
    header = (f"written by armtrack excite: the excitation {FILES[0]} on a Franka arm (armtrack drive); the [drive]\n"
              "settings are the defaults: the tracking error of a fast excitation on a nominal model may need a "
              "larger max_tracking_error")  # fmt: skip
    folder.write_text(FILES[2], experiment_toml_text(drive, header))
    with folder.file(FILES[3]) as fh:
        write_figure(excitation_figure(series, report, robot.joint_names), fh, "png")


def _tables(duration: float, robot: dict[str, Any]) -> dict[str, Any]:
    return {
        "description": "excitation for identification (armtrack excite)",
        "robot": {k: v for k, v in robot.items() if v not in ([], {})},
        "trajectory": {"family": "fourier", "file": FILES[0]},
        "gains": dict(GAINS),
        "simulation": {"mode": "sampled", "rate": 1000.0, "t_final": float(duration), "settle_time": 0.0},
        "output": {"dir": "run"},
    }


def _print(report: dict[str, Any], robot, out: Path) -> None:
    lim = report["limits"]
    print(
        f"excitation: {report['periods']} periods of {report['duration_s'] / report['periods']:g} s "
        f"({report['duration_s']:g} s), band {report['band_hz']:g} Hz; condition number of the base regressor "
        f"({report['base_parameters']} base parameters) {report['condition_number']:.3g} "
        f"(random start: {report['initial_condition_number']:.3g}); designed in {report['design_time_s']:.1f} s"
    )
    print(
        f"limits: positions less {lim['position_margin']:g} rad, {lim['velocity_fraction']:g} of the velocity limits, "
        f"accelerations ≤ {max(lim['acceleration']):g} rad/s², nominal torque ≤ {lim['torque_fraction']:g} of the "
        "effort limits"
    )
    for j, name in enumerate(robot.joint_names):
        print(
            f"  {name}: range {report['range'][j]:.3f} rad, peak {report['peak_velocity_fraction'][j]:.0%} of the "
            f"velocity, {report['peak_acceleration_fraction'][j]:.0%} of the acceleration and "
            f"{report['peak_torque_fraction_nominal'][j]:.0%} of the effort limit"
        )
    print(f"wrote {', '.join(FILES)} to {out}")
