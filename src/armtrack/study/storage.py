"""The output folder of a study: results written as chunks finish, resumable.

Layout of ``DIR``:

* ``study.json`` — the study (experiment tables, axes, method, seeds), its hash, the versions
  of armtrack and its libraries, the machine, and one entry per session (start time, executor,
  workers, whether it resumed);
* ``parts/chunk-000012.parquet`` — the rows of one finished chunk, written to a temporary name
  and renamed, so a part is whole or absent: a crash or Ctrl-C loses only the chunks in flight;
* ``results.parquet`` — every finished row, sorted by ``run_id``, consolidated from the parts
  at most every :data:`CONSOLIDATE_EVERY` seconds and when the session ends (also on Ctrl-C);
* ``series/run-000012.parquet`` — with ``--save-series``, each run's time series (wide layout
  of :mod:`armtrack.io.tables`).

``--resume`` keeps the parts of the same study (same hash) and runs the other chunks;
it refuses when the study changed. Files are only replaced with ``--force``.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import socket
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from armtrack.errors import ConfigError, OverwriteError
from armtrack.study.axes import Axis
from armtrack.study.runner import METRIC_COLUMNS, ChunkResult
from armtrack.study.spec import Study

RESULTS = "results.parquet"
STUDY_JSON = "study.json"
PARTS = "parts"
SERIES = "series"
CONSOLIDATE_EVERY = 10.0
#: the columns that differ between two sessions of the same study (timings, not results)
TIMING_COLUMNS = ("wall_time_s",)


class ResultStore:
    """The files of one study in ``out_dir`` (see the module docstring)."""

    def __init__(self, out_dir: str | Path, study: Study) -> None:
        self.out = Path(out_dir)
        self.study = study
        self._last_consolidation = 0.0

    @property
    def parts(self) -> Path:
        return self.out / PARTS

    def open(self, *, resume: bool = False, force: bool = False, session: dict[str, Any] | None = None) -> set[int]:
        """Prepare the folder; returns the ids of the chunks already finished (``resume``).

        Raises:
            OverwriteError: the folder holds results and neither ``resume`` nor ``force``.
            ConfigError: ``resume`` on a changed study, or with nothing to resume.
        """
        meta_path = self.out / STUDY_JSON
        if self.out.exists() and not self.out.is_dir():
            raise ConfigError(f"--out {self.out} exists and is not a folder; choose another with --out DIR")
        if resume and force:
            raise ConfigError(
                "--resume and --force contradict each other: --resume keeps the results, --force drops them"
            )
        existing = [p for p in (meta_path, self.out / RESULTS, self.parts) if p.exists()]
        meta: dict[str, Any]
        if resume:
            if not meta_path.is_file():
                raise ConfigError(f"--resume: {meta_path} not found; there is no study to resume in {self.out}")
            meta = json.loads(meta_path.read_text())
            if meta.get("study_hash") != self.study.hash:
                stored = str(meta.get("study_hash", "?"))[:12]
                raise ConfigError(
                    f"--resume: the study changed since {self.out} was written (hash {stored}… "
                    f"there, {self.study.hash[:12]}… now); resume only the same study, or pass --force to start "
                    "over, or choose another folder with --out"
                )
        elif existing and not force:
            raise OverwriteError(
                f"{self.out} already holds a study ({', '.join(p.name for p in existing)}); pass --resume to "
                "continue it, --force to replace it, or choose another folder with --out"
            )
        else:
            self._clear()
            meta = self._meta()
        meta.setdefault("sessions", []).append({"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "resumed": resume,
                                                **(session or {})})  # fmt: skip
        self.parts.mkdir(parents=True, exist_ok=True)
        _write_atomic(meta_path, (json.dumps(meta, indent=2, default=str) + "\n").encode())
        for stale in self.parts.glob("*.tmp"):
            stale.unlink()
        return self.finished_chunks()

    def finished_chunks(self) -> set[int]:
        return {int(p.stem.split("-")[1]) for p in self.parts.glob("chunk-*.parquet")}

    def write(self, result: ChunkResult) -> None:
        """Store one finished chunk (and its series); consolidate if the last was long ago."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if result.series:  # before the part: a stored part means the chunk is complete
            (self.out / SERIES).mkdir(exist_ok=True)
            for run_id, series in result.series.items():
                series.to_parquet(self.out / SERIES / f"run-{run_id:06d}.parquet", index=False)
        frame = rows_frame(result.rows, self.study.axes)
        tmp = self.parts / f"chunk-{result.chunk_id:06d}.tmp"
        pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), tmp)
        os.replace(tmp, self.parts / f"chunk-{result.chunk_id:06d}.parquet")
        if time.monotonic() - self._last_consolidation > CONSOLIDATE_EVERY:
            self.consolidate()

    def consolidate(self):
        """Write ``results.parquet`` from the parts; returns the table."""
        frame = read_parts(self.out, self.study.axes)
        tmp = self.out / (RESULTS + ".tmp")
        frame.to_parquet(tmp, index=False)
        os.replace(tmp, self.out / RESULTS)
        self._last_consolidation = time.monotonic()
        return frame

    def _clear(self) -> None:
        for name in (STUDY_JSON, RESULTS):
            (self.out / name).unlink(missing_ok=True)
        for folder, pattern in ((self.parts, "chunk-*"), (self.out / SERIES, "run-*.parquet")):
            for p in folder.glob(pattern) if folder.is_dir() else ():
                p.unlink()

    def _meta(self) -> dict[str, Any]:
        return {
            "format": 1,
            "study_hash": self.study.hash,
            "source": self.study.source,
            "n_runs": self.study.n_runs,
            "axes": [a.key for a in self.study.axes],
            "study": self.study.to_dict(),
            "versions": versions(),
            "machine": machine(),
        }


def rows_frame(rows: Sequence[dict[str, Any]], axes: Sequence[Axis]):
    """The rows of a chunk as a table with fixed column types (axes: float64 or text)."""
    import pandas as pd

    frame = pd.DataFrame(list(rows))
    for axis in axes:
        if axis.numeric:
            frame[axis.key] = frame[axis.key].astype("float64")
        else:
            frame[axis.key] = [v if isinstance(v, str) else json.dumps(v) for v in frame[axis.key]]
    frame["run_id"] = frame["run_id"].astype("int64")
    frame["seed"] = frame["seed"].astype("int64")
    frame["chunk"] = frame["chunk"].astype("int64")
    return frame


def read_parts(out_dir: str | Path, axes: Sequence[Axis] | None = None):
    """Every finished row of the study in ``out_dir``, sorted by ``run_id``, in the column order
    ``run_id, <axes>, seed, status, message, diverged_at, <metrics>, peak_torque[…], wall_time_s, chunk``."""
    import pandas as pd

    parts = sorted(Path(out_dir, PARTS).glob("chunk-*.parquet"))
    if not parts:
        raise ConfigError(f"{out_dir}: no finished chunk yet ({PARTS}/chunk-*.parquet); run the study first")
    frames = [pd.read_parquet(p) for p in parts]
    frame = pd.concat(frames, ignore_index=True).sort_values("run_id", kind="stable").reset_index(drop=True)
    keys = [a.key for a in axes] if axes is not None else _axis_keys(out_dir)
    peaks = list(dict.fromkeys(c for f in frames for c in f.columns if c.startswith("peak_torque[")))
    order = [
        "run_id",
        *keys,
        "seed",
        "status",
        "message",
        "diverged_at",
        *METRIC_COLUMNS,
        *peaks,
        "wall_time_s",
        "chunk",
    ]
    return frame[order]


def read_results(out_dir: str | Path):
    """The results table of the study in ``out_dir`` (``results.parquet``, refreshed from the
    parts if some finished after it was written)."""
    import pandas as pd

    out = Path(out_dir)
    if not (out / STUDY_JSON).is_file():
        raise ConfigError(f"{out}: no {STUDY_JSON}; give the --out folder of an `armtrack sweep` run")
    results = out / RESULTS
    parts = list((out / PARTS).glob("chunk-*.parquet"))
    if results.is_file() and all(p.stat().st_mtime <= results.stat().st_mtime for p in parts):
        return pd.read_parquet(results)
    return read_parts(out)


def _axis_keys(out_dir: str | Path) -> list[str]:
    return list(json.loads(Path(out_dir, STUDY_JSON).read_text())["axes"])


def versions() -> dict[str, str]:
    """Versions of armtrack and the libraries that compute or store the results."""
    import importlib.metadata as md

    from armtrack._version import __version__

    out = {"armtrack": __version__, "python": platform.python_version()}
    for dist in ("numpy", "scipy", "pin", "pandas", "pyarrow", "dask", "distributed"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def machine() -> dict[str, Any]:
    """Where the session ran (host, processor, cores, OS)."""
    cpu = platform.processor() or "unknown"
    with contextlib.suppress(OSError, StopIteration):  # not on Linux: keep platform.processor()
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        cpu = next(ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name"))
    return {"host": socket.gethostname(), "cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform()}


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
