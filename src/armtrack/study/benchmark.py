"""The ``sweep`` section of ``armtrack bench``: a study file of Panda runs on each executor.

The study (written to a temporary TOML file and read back, as a user's would be) is N runs of
the Panda (fingers locked, sinusoids about the SRDF posture, 1 kHz, K1 = 30 diag M(q0)) drawn
at random over Λ1 ∈ [1.5, 2.5] and L_d ∈ [20, 40]; they share robot, reference and rate, so
they run as batches of ``chunk`` runs. It runs with the local executor on every core, then on
a Dask ``LocalCluster`` of 1 and of 2 workers. Each row gives the wall time of
:func:`~armtrack.study.run_study` (validation, pool or cluster start-up and storage included)
and robot-s/s = simulated seconds / wall seconds; the Dask rows add the scaling efficiency
(throughput of w workers / throughput of 1 worker) / w.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from armtrack.simulation.executors import available_cores
from armtrack.study.spec import load_study
from armtrack.study.sweep import run_study

STUDY = """\
description = "armtrack bench: {n} Panda runs of {t_final:g} s"
[robot]
example = "panda"
lock = ["panda_finger_joint1", "panda_finger_joint2"]
[trajectory]
family = "sinusoid"
amplitude = 0.2
frequency = 0.25
[gains]
K1 = "mdiag:30"
[initial_state]
q0 = "offset:0.05"
[simulation]
mode = "sampled"
rate = 1000.0
t_final = {t_final}
[sweep]
method = "random"
n = {n}
seed = 1
chunk = {chunk}
record_dt = 0.01
[sweep.axes]
"gains.Lambda1" = {{ linspace = [1.5, 2.5, 2] }}
"gains.L_d" = {{ linspace = [20, 40, 2] }}
"""


def sweep_section(n_runs: int, t_final: float, chunk: int, log) -> list[dict[str, Any]]:
    """One row per executor configuration: local (all cores), Dask with 1 and with 2 workers."""
    configs = (("local", available_cores()), ("dask", 1), ("dask", 2))
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench_study.toml"
        path.write_text(STUDY.format(n=n_runs, t_final=t_final, chunk=chunk))
        study = load_study(path)
        for executor, workers in configs:
            out = Path(tmp) / f"{executor}-{workers}"
            done = run_study(study, out, executor=executor, workers=workers, progress=False, log=lambda _: None)
            rows.append(
                {
                    "executor": executor,
                    "workers": workers,
                    "n_runs": n_runs,
                    "t_final": t_final,
                    "chunk": chunk,
                    "wall_s": done.wall_time_s,
                    "robot_seconds": done.robot_seconds,
                    "robot_seconds_per_second": done.robot_seconds_per_second,
                    "ok": done.status_counts.get("ok", 0),
                }
            )
            log(f"  {executor} × {workers}: {done.wall_time_s:6.1f} s, {done.robot_seconds_per_second:7.1f} robot-s/s")
    one = next(r for r in rows if r["executor"] == "dask" and r["workers"] == 1)["robot_seconds_per_second"]
    for r in rows:
        if r["executor"] == "dask":
            r["scaling_efficiency"] = r["robot_seconds_per_second"] / one / r["workers"]
    return rows


def format_rows(rows: list[dict[str, Any]]) -> list[str]:
    """The section as lines of the bench's text table."""
    if not rows:
        return []
    r0 = rows[0]
    lines = [
        "",
        f"sweep ({r0['n_runs']} Panda runs of {r0['t_final']:g} s from a study file, chunks of {r0['chunk']}; "
        "wall time includes validation and start-up)",
        f"  {'executor':<8} {'workers':>7} {'wall (s)':>9} {'robot-s/s':>10} {'efficiency':>11}",
    ]
    for r in rows:
        eff = f"{r['scaling_efficiency']:.2f}" if "scaling_efficiency" in r else "-"
        lines.append(
            f"  {r['executor']:<8} {r['workers']:7d} {r['wall_s']:9.1f} {r['robot_seconds_per_second']:10.1f} {eff:>11}"
        )
    return lines
