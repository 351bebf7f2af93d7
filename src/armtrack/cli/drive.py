"""``armtrack drive``: the experiment's controller and observer on a Franka arm (or franky-sim).

The experiment file is an ``armtrack run`` file without ``[robot]`` (the model comes from the
robot) and with an optional ``[drive]`` table of safety settings
(:class:`armtrack.drive.safety.SafetyLimits`). Everything is checked before the arm moves;
the outputs are listed in :mod:`armtrack.drive.report`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from armtrack.errors import ArmtrackFileNotFoundError, ConfigError, DivergenceError
from armtrack.experiment.loading import tomllib

EPILOG = """\
experiment file: as for armtrack run (see armtrack run --help), without [robot], plus
  [drive]   position_margin (rad, 0.05), velocity_fraction (0.5), torque_fraction (0.5),
            max_start_distance (rad, 0.3), max_tracking_error (rad, 0.05),
            max_saturation_time (s, 0.05), max_missed_deadlines (5), max_delta_tau (N·m, 1.0),
            move_speed (franky relative dynamics factor, 0.1);
            friction_feedforward (N·m per joint, off) and friction_velocity_scale (rad/s, 0.01):
            Coulomb friction fed forward from the reference, f_c tanh(q̇_d / ε)
  [initial_state] q0: where the joint motion takes the arm before torque control (default q_d(0))

exit status: 0 done, 1 aborted by a safety condition (the log is written), 2 refused, 130 Ctrl-C

examples:
  armtrack drive examples/drive_fr3.toml --franka-sim
  armtrack drive examples/drive_fr3.toml --franka 172.16.0.2 --dry-run"""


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
    p.add_argument("--dry-run", action="store_true", help="connect and check everything, do not move")
    p.add_argument("--out", metavar="DIR", type=Path, help="output folder (default armtrack-out/drive)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    p.add_argument("--no-realtime", action="store_true", help="do not require a real-time kernel (--franka)")
    p.set_defaults(run=run)


def read_table(path: Path) -> dict[str, Any]:
    """The experiment file's tables; ``[robot]`` is refused (the robot brings its model)."""
    if not path.is_file():
        raise ArmtrackFileNotFoundError(f"experiment file not found: {path} (resolved to {path.resolve()})")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: not a valid TOML file: {exc}") from exc
    if "robot" in data:
        raise ConfigError(
            f"{path.name}: remove [robot]: armtrack drive builds its model from the URDF the robot reports"
        )
    simulated = [f"[{k}]" for k in ("plant", "sensor", "actuator") if k in data]
    if simulated:
        raise ConfigError(
            f"{path.name}: remove {', '.join(simulated)}: on a robot the arm, its encoders and its drives are real "
            "(the drive's own limits are the [drive] table's)"
        )
    mode = data.get("simulation", {}).get("mode", "sampled")
    if mode != "sampled":
        raise ConfigError(f"{path.name}: [simulation] mode = {mode!r}; a drive is a sampled loop, use 'sampled'")
    return data


def run(args: argparse.Namespace) -> int:
    """``armtrack drive``."""
    from armtrack.drive import report
    from armtrack.drive.safety import SafetyLimits

    data = read_table(args.experiment)
    from armtrack.drive.franka import FrictionFeedforward

    table = dict(data.pop("drive", {}))
    friction = FrictionFeedforward(
        tuple(table.pop("friction_feedforward", ())), float(table.pop("friction_velocity_scale", 0.01))
    )
    limits = SafetyLimits.from_table(table)
    out_table = data.pop("output", {})
    out = args.out or (args.experiment.parent / out_table["dir"] if "dir" in out_table else Path("armtrack-out/drive"))
    if not args.dry_run:
        report.check_drive_outputs(out, overwrite=args.force)
    with contextlib.ExitStack() as stack:
        if args.franka_sim:
            from armtrack.drive.sim import EmbeddedSim

            sim = stack.enter_context(EmbeddedSim())
            host, realtime = sim.host, False
            print(f"franky-sim (MuJoCo) serving a simulated FR3 on {host}", file=sys.stderr)
        else:
            host, realtime = args.franka, not args.no_realtime
        return _drive(args, data, limits, friction, out, host, realtime, stack)


def _drive(args, data, limits, friction, out: Path, host: str, realtime: bool, stack: contextlib.ExitStack) -> int:
    from armtrack.drive import franka
    from armtrack.experiment import experiment_from_dict

    handle = franka.connect(host, realtime=realtime)
    model_dir = Path(stack.enter_context(tempfile.TemporaryDirectory())) if args.dry_run else out
    robot, model_info = franka.model_from_robot(handle, model_dir, overwrite=args.force)
    mc = model_info["model_check"]
    print(
        f"model: {robot.name} from the robot's URDF + {model_info['load']['mass']:.3f} kg flange load; "
        f"M(q) agrees to {mc['mass_rel_diff']:.1e}, G(q) to {mc['gravity_rel_diff']:.1e} at {mc['postures']} postures",
        file=sys.stderr,
    )
    urdf = (model_dir / "robot.urdf").resolve()
    tables = {**data, "robot": {"urdf": str(urdf)}}
    tables.setdefault("simulation", {}).setdefault("mode", "sampled")
    exp = experiment_from_dict(tables, base_dir=args.experiment.parent, source=str(args.experiment))
    outcome = franka.drive(
        handle, exp, robot, limits, friction=friction, dry_run=args.dry_run, log=lambda s: print(s, file=sys.stderr)
    )
    if outcome is None:
        print("dry run: all checks passed, nothing moved")
        return 0
    summary = _write(args, exp, tables, outcome, model_info, limits, out)
    _print(summary, out)
    if outcome.aborted and "Ctrl-C" in outcome.aborted:
        return 130
    return 1 if outcome.aborted else 0


def _write(args, exp, tables, outcome, model_info, limits, out: Path) -> dict[str, Any]:
    import armtrack.plotting as plotting
    from armtrack.drive import report
    from armtrack.experiment import load_experiment, run_experiment

    force = args.force
    res = outcome.result
    if res is None or len(res.t) == 0:  # stopped before the first sample: only the summary
        summary = {"experiment": str(args.experiment), **model_info, "drive": {**outcome.info, "samples": 0},
                   "files": ["robot.urdf", "summary.json"]}  # fmt: skip
        (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2) + "\n")
        return summary
    report.decimate(res).to_csv(out / "trajectory.csv", overwrite=force)
    report.write_drive_csv(out / "drive.csv", outcome, overwrite=force)
    model_tables = {k: v for k, v in tables.items() if k != "robot"}
    model_tables = {"description": tables.get("description", ""), "robot": {"urdf": "robot.urdf"}, **model_tables}
    _resolved_gains(exp, model_tables)
    if len(res.t):  # the model starts where the robot did after the move to the start
        model_tables["initial_state"] = {"q0": [float(x) for x in res.q[0]]}
    header = (
        f"written by armtrack drive from {args.experiment.name}: the same experiment on the robot's model,\n"
        "from the posture the robot had when torque control began"
    )
    report.write_experiment_toml(out / "experiment.toml", model_tables, header, overwrite=force)
    model_exp = load_experiment(out / "experiment.toml")
    try:
        model_res, model_summary = run_experiment(model_exp, out / "model", overwrite=force, progress=False)
        model_metrics: dict[str, Any] | None = model_summary["metrics"]
        model_note = None
    except DivergenceError as exc:  # the model run of a deliberately bad experiment may diverge too
        model_res, model_metrics, model_note = exc.partial, None, str(exc)
    title = f"{exp.robot.name}: the drive (robot, solid) against armtrack run on its model (dashed)"
    fig = report.overlay_figure(res, model_res, title=title, aborted=outcome.aborted)
    plotting.save_figure(fig, out / "overlay.png", overwrite=force)
    settle = exp.metrics_from
    # an aborted or interrupted drive may end before the metrics window opens: no metrics then
    metrics = res.metrics(settle).to_dict() if len(res.t) and res.t[-1] >= settle else None
    summary = {
        "experiment": str(args.experiment),
        "settings": exp.settings(),
        "safety": limits.to_dict(),
        **model_info,
        "drive": {**outcome.info, "samples": len(res.t), "metrics": metrics},
        "model_run": {"metrics": model_metrics, "folder": "model", "diverged": model_note},
        "files": [*report.DRIVE_FILES, "model/"],
    }
    (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2) + "\n")
    return summary


def _resolved_gains(exp, tables: dict[str, Any]) -> None:
    """Λ1, K1 and L_d as the drive resolved them (K1 = "mdiag:..." would otherwise use the model
    run's new q0), in ``[gains]`` for the backstepping controller and the linear observer that
    take them (and out of their own tables); other parts keep their tables as written."""
    comps, gains = exp.components, exp.controller_gains()
    resolved: dict[str, Any] = {}
    for role, kind, names in (("controller", "backstepping", ("Lambda1", "K1")), ("observer", "linear", ("L_d",))):
        if comps.type_of(role) != kind:
            continue
        resolved.update({n: gains[n].to_list() for n in names})
        if role in tables:
            tables[role] = {k: v for k, v in tables[role].items() if k not in names}
    tables["gains"] = resolved


def _jsonable(x: Any) -> Any:
    import math

    import numpy as np

    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def _print(summary: dict[str, Any], out: Path) -> None:
    d, m = summary["drive"], summary.get("model_run", {}).get("metrics")
    lat, loop = d["step_latency_us"], d["loop_latency_us"]
    if d.get("metrics") is not None:
        settle = d["metrics"]["settle_time"]
        for key, what in (("max_tracking_error", "max"), ("rms_tracking_error", "RMS")):
            model = "diverged" if m is None else f"{m[key]:.3e} rad"
            print(f"{what} ‖q − q_d‖ over t ≥ {settle:g} s: robot {d['metrics'][key]:.3e} rad, model {model}")
    if lat.get("samples"):
        print(f"step latency p50/p99/max: {lat['p50_us']:.0f}/{lat['p99_us']:.0f}/{lat['max_us']:.0f} µs "
              f"(whole callback {loop['p50_us']:.0f}/{loop['p99_us']:.0f}/{loop['max_us']:.0f} µs), "
              f"{d['late_samples']} late samples")  # fmt: skip
    if d["aborted"]:
        print(d["aborted"])
    print(f"wrote {', '.join(summary['files'])} to {out}")
