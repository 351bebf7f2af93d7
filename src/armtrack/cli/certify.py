"""``armtrack certify``: the paper's sufficient stability conditions checked for any robot.

Prints the report of :func:`armtrack.analysis.certify` and writes ``certificate.json`` (and,
with ``--empirical``, ``empirical.json`` and ``region.png``) to the output folder, default
``armtrack-out/certify/<robot name>``. Existing files are never replaced without ``--force``.

Defaults: the paper's gains Λ1 = 2 I, K1 = 30 I, L_d = 30 I; the reference is the paper's
Case 1 started at the robot's reference posture, ``exponential:delta=1.25,rate=1``
(q_d(t) = θ_ref + 1.25 (1 − e^(−t)); for an arm whose reference posture is all zeros, such as
the paper's, this is exactly Case 1); the initial state is the reference at t = 0 at rest,
q0 = q̂0 = q_d(0), q̇0 = 0 — for the paper's arm the documented q0 = q̇0 = q̂0 = 0. Shifting
reference and initial state by the same posture leaves every error of the certificate
unchanged (only M(q0) in V0 moves), and keeps them inside the joint limits, which the
constants are computed over.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

import numpy as np

from armtrack._validation import integer, real, with_context
from armtrack.cli._console import EXIT_NOT_CERTIFIED, tidy_path
from armtrack.cli._robot_args import add_robot_arguments, robot_table
from armtrack.cli._types import number, path
from armtrack.errors import ConfigError
from armtrack.experiment import GAIN_NAMES, PAPER_GAINS, load_robot, parse_gains, resolve_gain
from armtrack.io import outputs, provenance
from armtrack.io.formats import dumps
from armtrack.plotting import FORMATS, figure_name
from armtrack.trajectories.spec import check_limits, check_start_inside_limits, parse_trajectory, spec_help

_log = logging.getLogger(__name__)

DEFAULT_OUT_ROOT = Path("armtrack-out/certify")
DEFAULT_TRAJECTORY = "exponential:delta=1.25,rate=1"
CERTIFICATE = "certificate.json"
EMPIRICAL_FILES = ("empirical.json", "region.png")

EPILOG = f"""\
{spec_help()}

gains SPEC: NAME=VALUE,... with NAME in {", ".join(GAIN_NAMES)} (default: the paper's 2, 30, 30)
  VALUE: one number (× identity), one per joint separated by ';', or for K1 'mdiag:S'
  (K1 = S·diag(M(q0)))

default reference: {DEFAULT_TRAJECTORY}, the paper's Case 1 started at the robot's
  reference posture (exactly Case 1 for the paper's arm); initial state q0 = q̂0 = q_d(0), q̇0 = 0.
  The reference must stay inside the joint position and velocity limits over [0, --t-final]
  (checked before the search, as armtrack track checks it); e.g. for a short prismatic joint
  give a smaller delta.

examples:
  armtrack certify --robot paper_arm
  armtrack certify --robot panda --lock panda_finger_joint1 panda_finger_joint2 --rate 1000
  armtrack certify --robot paper_arm --gains Lambda1=1.5,K1=90,L_d=1800 --empirical

writes {CERTIFICATE} (with --empirical also {", ".join(EMPIRICAL_FILES)}) to --out DIR
(default {DEFAULT_OUT_ROOT}/<robot name>)."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``certify``."""
    p = subparsers.add_parser(
        "certify",
        help="check the paper's sufficient stability conditions for a robot and gains",
        description="Compute the robot constants m_m, m_M, c_M over the joint limits, evaluate the three "
        "sufficient conditions of the paper's Section 4 with the numbers plugged in, and say whether "
        "(and for which initial states) stability is certified.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_arguments(p)
    p.add_argument("--gains", metavar="SPEC", help="Lambda1=..,K1=..,L_d=.. (default the paper's 2, 30, 30)")
    p.add_argument("--trajectory", metavar="SPEC", default=DEFAULT_TRAJECTORY, help="reference, see below")
    p.add_argument("--t-final", metavar="T", type=number, default=10.0, help="horizon for v_M, in s (10)")
    p.add_argument("--rate", metavar="HZ", type=number, help="also check the sampled loop at this rate")
    p.add_argument(
        "--empirical",
        action="store_true",
        help="also simulate initial states at growing distances from the reference (slow: one run each)",
    )
    p.add_argument(
        "--empirical-samples",
        metavar="N",
        type=int,
        default=8,
        help="random initial states per distance with --empirical (8)",
    )
    p.add_argument(
        "--horizon",
        metavar="T",
        type=float,
        help="simulated time per initial state with --empirical, s (default: chosen from the measured decay rate)",
    )
    p.add_argument("--samples", metavar="N", type=int, default=2000, help="random configurations per constant")
    p.add_argument("--seed", metavar="S", type=int, default=0, help="seed of the random searches (0)")
    p.add_argument("--out", metavar="DIR", type=path, help=f"output folder (default {DEFAULT_OUT_ROOT}/<robot>)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    p.add_argument("--format", choices=FORMATS, default="png", help="file format of the region figure (png)")
    p.add_argument(
        "--strict", action="store_true", help=f"exit with code {EXIT_NOT_CERTIFIED} when stability is not certified"
    )
    p.set_defaults(run=run)


def _check_numbers(args: argparse.Namespace) -> None:
    """Refuse bad numbers before the (slow) search, naming the option."""
    real(args.t_final, "--t-final", "a positive number of seconds", minimum=0.0)
    if args.rate is not None:
        real(args.rate, "--rate", "a positive sampling rate in Hz", minimum=0.0)
    integer(args.samples, "--samples", minimum=1, expected="a positive number of configurations")
    integer(args.empirical_samples, "--empirical-samples", minimum=1, expected="a positive number of initial states")
    if args.horizon is not None:
        real(args.horizon, "--horizon", "a positive number of seconds", minimum=0.0)
    integer(args.seed, "--seed", minimum=0)


def _check_reference(robot, trajectory, theta0: np.ndarray, args: argparse.Namespace) -> None:
    """The reference and its start inside the joint limits on [0, --t-final], as ``track``
    checks them, before the (slow) search: the constants are computed over the limits."""
    where = f"certify's reference --trajectory {args.trajectory}" + (
        " (the default)" if args.trajectory == DEFAULT_TRAJECTORY else ""
    )
    try:
        check_start_inside_limits(robot, theta0, "q_d(0)", "start the reference inside the limits")
        check_limits(trajectory, robot, 0.0, args.t_final)
    except ConfigError as exc:
        raise with_context(exc, where) from None


def _outputs(empirical: bool, fmt: str = "png") -> list[str]:
    """The names of the files certify writes in its folder."""
    return [CERTIFICATE, *([EMPIRICAL_FILES[0], figure_name("region", fmt)] if empirical else [])]


def run(args: argparse.Namespace) -> int:
    """``armtrack certify``."""
    _check_numbers(args)
    table = robot_table(args)
    robot = load_robot(table)
    out = args.out if args.out is not None else DEFAULT_OUT_ROOT / robot.name
    names = _outputs(args.empirical, args.format)
    # writable (or creatable), no link, nothing replaced without --force: before the search
    outputs.check_output_folder(out, files=names, overwrite=args.force)
    trajectory = parse_trajectory(args.trajectory, robot)
    with outputs.output_folder(out, files=names, overwrite=args.force) as folder:
        return _certify(args, robot, trajectory, folder, names)


def _certify(args: argparse.Namespace, robot, trajectory, folder: outputs.OutputFolder, names: list[str]) -> int:
    from armtrack.analysis import certify, empirical_region, plot_region, sampled_loop_check
    from armtrack.plotting import write_figure

    theta0, _, _ = trajectory.evaluate(0.0)
    _check_reference(robot, trajectory, theta0, args)
    q0 = robot.to_configuration(theta0)
    given = parse_gains(args.gains) if args.gains else {}
    gains = {name: resolve_gain(name, given.get(name, PAPER_GAINS[name]), robot, q0) for name in GAIN_NAMES}
    label = args.trajectory
    if args.trajectory == DEFAULT_TRAJECTORY:
        label += " (the paper's Case 1 started at the reference posture)"
    t0 = time.perf_counter()
    _log.info("certify %s: searching m_m, m_M, c_M over the joint limits …", robot.name)
    lam, k1, ld = gains["Lambda1"], gains["K1"], gains["L_d"]
    cert = certify(robot, trajectory, lam, k1, ld, q0=q0, v0=np.zeros(robot.nv), q_hat0=q0, t_final=args.t_final,
                   seed=args.seed, samples=args.samples, trajectory_label=label)  # fmt: skip
    if args.rate is not None:
        cert = cert.with_sampled(sampled_loop_check(robot, trajectory, lam, k1, ld, args.rate, t_final=args.t_final))
    print(cert.report())
    data = cert.to_dict()
    data["wall_time_s"] = time.perf_counter() - t0
    data[provenance.KEY] = provenance.provenance(provenance.robot_file(robot), seed=args.seed)
    written = folder.write_text(names[0], dumps(data, indent=2) + "\n")
    print(f"\nwrote {tidy_path(written)}")
    if args.empirical:
        emp = empirical_region(robot, trajectory, (lam, k1, ld), samples_per_distance=args.empirical_samples,
                               t_final=args.horizon, progress=args.progress, rtol=1e-8, atol=1e-8)  # fmt: skip
        print(emp.summary())
        v0_max = cert.max_certified_V0
        print(f"Certified region: V0 < {v0_max:.4g}" if v0_max > 0 else "Certified region: empty (V0_max = 0)")
        with folder.transaction():
            folder.write_text(names[1], dumps(emp.to_dict(), indent=2) + "\n")
            with folder.file(names[2]) as fh:
                write_figure(plot_region(cert, emp).figure, fh, args.format)
        print(f"wrote {tidy_path(folder.path / names[1])}, {tidy_path(folder.path / names[2])}")
    if args.strict and not cert.certified:
        print(f"not certified: exit code {EXIT_NOT_CERTIFIED} (--strict)", file=sys.stderr)
        return EXIT_NOT_CERTIFIED
    return 0
