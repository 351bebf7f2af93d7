"""Run a study: validate it, estimate its cost, run its chunks, store every row.

:func:`run_study` is what ``armtrack sweep`` calls. The order is fixed: parse and validate
the whole study (nothing runs on a bad study), print its size and a cost estimate, open the
output folder (refusing to overwrite without ``force``; with ``resume``, skipping the chunks
already stored), then run the remaining chunks on the chosen executor, storing each as it
finishes, with a progress line and ETA over the whole study.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable
from contextlib import closing
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from armtrack.errors import ArmtrackError
from armtrack.simulation.executors import make_executor
from armtrack.study.runner import run_chunk
from armtrack.study.spec import Chunk, Study, validate_study
from armtrack.study.storage import ResultStore

#: rough costs for the estimate (one worker of a 2-core EPYC, from `armtrack bench`): per sample
#: of a batch (its Python overhead), per sample and joint of a batched run, of an unbatched
#: sampled run, and wall s per simulated s and joint of a continuous (DOP853) run
COST_STEP = 1e-4
COST_BATCHED = 0.7e-6
COST_SERIAL = 6e-6
COST_CONTINUOUS_PER_S = 0.03  # s of wall per simulated second per joint

Log = Callable[[str], None]


@dataclass(frozen=True)
class Estimate:
    """Size and rough cost of a study (before it runs)."""

    n_runs: int
    n_chunks: int
    robot_seconds: float
    worker_seconds: float

    def text(self, workers: int | None) -> str:
        """One line; ``workers`` ``None``: a cluster of unknown size."""
        text = (
            f"{self.n_runs} runs in {self.n_chunks} chunks, {self.robot_seconds:g} robot-s to simulate; "
            f"rough estimate {_duration(self.worker_seconds)} of one core"
        )
        if workers:
            text += f", ≈ {_duration(self.worker_seconds / workers)} on {workers} worker{'s' if workers > 1 else ''}"
        return text


def estimate(study: Study, chunks: list[Chunk], nv: int) -> Estimate:
    """Sum of t_final over the runs, and a rough wall time from :data:`COST_BATCHED` & co."""
    robot_s, cost = 0.0, 0.0
    for chunk in chunks:
        sim0 = chunk.runs[0].tables.get("simulation", {})
        if chunk.batched:
            cost += COST_STEP * float(sim0.get("t_final", 10.0)) * float(sim0.get("rate", 1000.0))
        for run in chunk.runs:
            sim = run.tables.get("simulation", {})
            t_final = float(sim.get("t_final", 10.0))
            robot_s += t_final
            if sim.get("mode", "continuous") == "sampled":
                per = COST_BATCHED if chunk.batched else COST_SERIAL
                cost += per * t_final * float(sim.get("rate", 1000.0)) * nv
            else:
                cost += COST_CONTINUOUS_PER_S * t_final * nv
    return Estimate(study.n_runs, len(chunks), robot_s, cost)


@dataclass(frozen=True)
class StudyRun:
    """What :func:`run_study` did: rows stored, robot-seconds simulated and the wall time."""

    out_dir: Path
    n_runs: int
    n_skipped: int
    n_done: int
    robot_seconds: float
    wall_time_s: float
    status_counts: dict[str, int]

    @property
    def robot_seconds_per_second(self) -> float:
        return self.robot_seconds / self.wall_time_s if self.wall_time_s > 0 else float("nan")


def run_study(
    study: Study,
    out_dir: str | Path,
    *,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    force: bool = False,
    save_series: bool = False,
    progress: bool = True,
    log: Log | None = None,
) -> StudyRun:
    """Validate and run ``study``, writing ``out_dir/results.parquet`` (see :mod:`armtrack.study.storage`).

    Raises:
        ConfigError / the experiment's errors: a bad study, output folder, worker count or
            scheduler (all before anything runs or any file is written).
        OverwriteError: ``out_dir`` holds results and neither ``resume`` nor ``force``.
        FolderInUseError: another command writes to ``out_dir``.
        OutputError: a file could not be written (a full disk); every chunk stored is kept.
        KeyboardInterrupt: after storing every chunk finished so far.
    """
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    tick = time.perf_counter()
    store = ResultStore(out_dir, study)
    store.check(resume=resume, force=force)  # the output folder, before anything is built or run
    base = validate_study(study)
    chunks = store.chunks
    engine = make_executor(executor, workers=workers, scheduler=scheduler, tasks=len(chunks))
    finished = store.open(resume=resume, force=force, session=engine.describe())  # locked from here on
    try:
        log(f"{Path(study.source).name}: " + estimate(study, chunks, base.robot.nv).text(engine.workers))
        todo = [c for c in chunks if c.chunk_id not in finished]
        skipped = sum(len(c.runs) for c in chunks if c.chunk_id in finished)
        if resume:
            log(f"resuming: {skipped} runs already stored, {sum(len(c.runs) for c in todo)} to go")
        robot_s, done, counts = _run_chunks(study, engine, store, todo, save_series, progress)
    finally:
        store.close()
    return StudyRun(Path(out_dir), study.n_runs, skipped, done, robot_s, time.perf_counter() - tick, counts)


def _run_chunks(study: Study, engine, store: ResultStore, todo: list[Chunk], save_series: bool, progress: bool):
    """Run ``todo`` on ``engine``, storing each chunk as it finishes; ``(robot-s, runs, status counts)``."""
    bar = EtaLine(f"sweep ({engine.name})", total=sum(len(c.runs) for c in todo)) if progress else None
    robot_s, done = 0.0, 0
    counts: dict[str, int] = {}
    try:
        task = partial(run_chunk, base_dir=str(study.base_dir), record_dt=study.record_dt, save_series=save_series)
        with closing(engine.map(task, todo)) as results:
            for result in results:
                store.write(result)
                robot_s += result.robot_seconds
                done += len(result.rows)
                for row in result.rows:
                    counts[row["status"]] = counts.get(row["status"], 0) + 1
                if bar:
                    bar(done)
    except BaseException:  # also on Ctrl-C or a full disk: what finished is in results.parquet
        with contextlib.suppress(ArmtrackError):  # the first error is the one to report
            if store.finished_chunks():
                store.consolidate()
        raise
    if store.finished_chunks():
        store.consolidate()
    return robot_s, done, counts


class EtaLine:
    """``sweep [#####     ]  120/1000 runs  12.0 s, ETA 88 s`` on stderr (in place on a terminal)."""

    def __init__(self, label: str, total: int, *, width: int = 30, stream: Any = None) -> None:
        self.label, self.total, self.width = label, max(total, 1), width
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last = -1e9

    def __call__(self, done: int) -> None:
        now = time.perf_counter()
        final = done >= self.total
        if not final and now - self.last < (0.2 if self.tty else 5.0):
            return
        self.last = now
        elapsed = now - self.t0
        eta = elapsed / done * (self.total - done) if done else float("nan")
        filled = round(self.width * min(done / self.total, 1.0))
        bar = "#" * filled + " " * (self.width - filled)
        text = f"{self.label} [{bar}] {done}/{self.total} runs  {elapsed:6.1f} s, ETA {_duration(eta)}"
        start, end = ("\r", "\n" if final else "") if self.tty else ("", "\n")
        self.stream.write(start + text + end)
        self.stream.flush()


def _duration(s: float) -> str:
    if s != s:  # NaN
        return "?"
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"
