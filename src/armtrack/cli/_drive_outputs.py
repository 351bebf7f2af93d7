"""The files ``armtrack drive`` writes after the motion, each on its own: the decimated
trajectory, the experiment, the model run and its overlay, then ``summary.json`` (what moved,
what was written, what failed) and the lines printed at the end (:mod:`armtrack.cli.drive`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from armtrack.errors import DivergenceError


def outputs_after(args, exp, tables, outcome, folder, attempt) -> dict[str, Any]:
    """trajectory.csv, experiment.toml, the model run (model/) and overlay.png; their metrics."""
    import armtrack.plotting as plotting
    from armtrack.drive import report
    from armtrack.experiment import load_experiment, run_experiment

    res, force, out = outcome.result, args.force, folder.path

    def trajectory() -> None:
        with folder.file("trajectory.csv", "w") as fh:
            report.decimate(res).write_csv(fh)

    attempt("trajectory.csv", trajectory)
    model_tables = {k: v for k, v in tables.items() if k != "robot"}
    model_tables = {"description": tables.get("description", ""), "robot": {"urdf": "robot.urdf"}, **model_tables}
    _resolved_gains(exp, model_tables)
    model_tables["trajectory"] = _absolute_paths(tables["trajectory"], args.experiment.parent)
    # "its model" is the rigid body the controller's eq. (14) assumes: without a [plant] table the
    # model run is ideal (the URDF's own <dynamics> friction would be stiff for RK4 at the drive's dt)
    model_tables.setdefault("plant", {"type": "ideal"})
    if len(res.t):  # the model starts where the robot did after the move to the start
        model_tables["initial_state"] = {"q0": [float(x) for x in res.q[0]]}
    header = (
        f"written by armtrack drive from {args.experiment.name}: the same experiment on the robot's model\n"
        "(the rigid body of eq. (1) unless the drive's file names a [plant]),\n"
        "from the posture the robot had when torque control began"
    )
    attempt(
        "experiment.toml",
        lambda: folder.write_text("experiment.toml", report.experiment_toml_text(model_tables, header)),
    )
    model: dict[str, Any] = {"metrics": None, "folder": "model", "diverged": None, "result": None}

    def model_run() -> None:
        try:
            model["result"], model_summary = run_experiment(load_experiment(out / "experiment.toml"), out / "model",
                                                            overwrite=force, progress=False)  # fmt: skip
            model["metrics"] = model_summary["metrics"]
        except DivergenceError as exc:  # the model run of a deliberately bad experiment may diverge too
            model["result"], model["diverged"] = exc.partial, str(exc)

    def overlay() -> None:
        if model["result"] is None:
            raise RuntimeError("not drawn: the model run failed (see model/)")
        title = f"{exp.robot.name}: the drive (robot, solid) against armtrack run on its model (dashed)"
        fig = report.overlay_figure(res, model.pop("result"), title=title, aborted=outcome.aborted)
        with folder.file("overlay.png") as fh:
            plotting.write_figure(fig, fh, "png")

    attempt("model/", model_run)
    attempt("overlay.png", overlay)
    model.pop("result", None)
    settle = exp.metrics_from
    # an aborted or interrupted drive may end before the metrics window opens: no metrics then
    metrics = res.metrics(settle).to_dict() if len(res.t) and res.t[-1] >= settle else None
    return {"model_run": model, "metrics": metrics}


def drive_summary(args, exp, outcome, model_info, limits, extra, written, failed, noted) -> dict[str, Any]:
    samples = 0 if outcome.result is None else len(outcome.result.t)
    return {
        "experiment": str(args.experiment),
        "settings": exp.settings(),
        "safety": limits.to_dict(),
        **model_info,
        "drive": {**outcome.info, "samples": samples, "metrics": extra.get("metrics")},
        "model_run": extra.get("model_run"),
        "files": [*written, "summary.json"],
        "write_errors": failed,
        "signals_while_writing": noted,
    }


def json_bytes(summary: dict[str, Any]) -> bytes:
    return (json.dumps(_jsonable(summary), indent=2) + "\n").encode()


def _absolute_paths(table: dict[str, Any], base: Path) -> dict[str, Any]:
    """The [trajectory] table with its files (``csv``, ``file``) made absolute, as the experiment
    file meant them, so that the copy written into the output folder still finds them."""
    out = dict(table)
    for key in ("csv", "file"):
        if isinstance(out.get(key), str):
            out[key] = str((base / Path(out[key]).expanduser()).resolve())
    return out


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


def print_summary(summary: dict[str, Any], out: Path, failed: dict[str, str]) -> None:
    d, m = summary["drive"], (summary.get("model_run") or {}).get("metrics")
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
    print(f"wrote {', '.join(summary['files'])} to {out}")
    if d["aborted"]:  # on stderr, so that -q and a caller reading only stderr see why
        print(f"armtrack drive: {d['aborted']}", file=sys.stderr)
    if failed:
        kept_in = next((f for f in ("drive.csv", "drive.rescue.csv") if f in summary["files"]), None)
        kept = f"{kept_in} holds all {d['samples']} samples recorded" if kept_in else "the samples could not be saved"
        print(
            f"armtrack drive: error: the robot moved and stopped, but {len(failed)} output(s) could not be written "
            f"({'; '.join(f'{k}: {v}' for k, v in failed.items())}); {kept}, in {out}",
            file=sys.stderr,
        )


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
