"""The output folder of a study: results written as chunks finish, resumable.

Layout of ``DIR`` (written through :func:`armtrack.io.outputs.output_folder`: checked before
any run, locked while the sweep runs, no file written or removed through a link, every file
written to a temporary name and renamed once whole):

* ``study.json`` — the study (experiment tables, axes, method, seeds), its hash, the schema
  version, the versions of armtrack and its libraries, the machine, and one entry per session
  (start time, executor, workers, whether it resumed);
* ``parts/chunk-000012.parquet`` — the rows of one finished chunk with the study's fingerprint
  (:mod:`armtrack.study.parts`), so a part is whole or absent: a crash, a kill -9 or Ctrl-C
  loses only the chunks in flight;
* ``results.parquet`` — every finished row, sorted by ``run_id``, consolidated from the parts
  at most every :data:`CONSOLIDATE_EVERY` seconds and when the session ends (also on Ctrl-C);
* ``series/run-000012.parquet`` — with ``--save-series``, each run's time series (wide layout
  of :mod:`armtrack.io.tables`).

``--resume`` keeps the parts of the same study only: ``study.json`` must be whole and agree
with its own hash and the study's, and every part in ``parts/`` must carry that hash and the
schema (:func:`armtrack.study.parts.check_part`); anything else is refused with the file named.
Files are only replaced with ``--force``. A session that ends (by an error or Ctrl-C) before
its first chunk is stored leaves nothing behind, so its rerun needs neither flag.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import platform
import re
import socket
import time
from pathlib import Path
from typing import Any

from armtrack.errors import ConfigError, OverwriteError
from armtrack.io import outputs
from armtrack.io.folder import OutputFolder
from armtrack.study.parts import SCHEMA, check_part, part_id, part_name, rows_frame, write_part
from armtrack.study.runner import METRIC_COLUMNS, ChunkResult
from armtrack.study.spec import Study

RESULTS = "results.parquet"
STUDY_JSON = "study.json"
PARTS = "parts"
SERIES = "series"
CONSOLIDATE_EVERY = 10.0
#: the columns that differ between two sessions of the same study (timings, not results)
TIMING_COLUMNS = ("wall_time_s",)
#: the largest study.json read back (bytes)
MAX_STUDY_JSON = 64 * 2**20
#: the largest results.parquet read back (bytes)
MAX_RESULTS = 4 * 2**30
_PART_NAME = re.compile(r"^chunk-\d{6}\.parquet$")
_START_OVER = "pass --force to start the study over, or choose another folder with --out"


class ResultStore:
    """The files of one study in ``out_dir`` (see the module docstring)."""

    def __init__(self, out_dir: str | Path, study: Study) -> None:
        self.out = Path(out_dir)
        self.study = study
        self.chunks = study.chunks()
        self._chunks = {c.chunk_id: c for c in self.chunks}
        self._last_consolidation = 0.0
        self._folder: OutputFolder | None = None
        self._parts: OutputFolder | None = None
        self._fresh = False

    @property
    def parts(self) -> Path:
        return self.out / PARTS

    def check(self, *, resume: bool = False, force: bool = False) -> None:
        """The checks of :meth:`open` that need no lock (nothing is created): before any work.

        Raises:
            OverwriteError: the folder holds a study and neither ``resume`` nor ``force``.
            ConfigError: ``resume`` with nothing to resume, both flags, or a bad folder.
        """
        if resume and force:
            raise ConfigError(
                "--resume and --force contradict each other: --resume keeps the results, --force drops them"
            )
        out = outputs.check_output_folder(self.out, files=[STUDY_JSON, RESULTS], folders=[PARTS, SERIES],
                                          overwrite=True, hint="choose another folder with --out")  # fmt: skip
        existing = [p for p in (out / STUDY_JSON, out / RESULTS, out / PARTS) if p.exists()]
        if resume and not (out / STUDY_JSON).is_file():
            raise ConfigError(f"--resume: {out / STUDY_JSON} not found; there is no study to resume in {out}")
        if existing and not (resume or force):
            raise OverwriteError(
                f"{out} already holds a study ({', '.join(p.name for p in existing)}); pass --resume to "
                "continue it, --force to replace it, or choose another folder with --out"
            )

    def open(self, *, resume: bool = False, force: bool = False, session: dict[str, Any] | None = None) -> set[int]:
        """Check, lock and prepare the folder; returns the ids of the chunks already finished
        (``resume``: every part checked whole and of this study).

        Raises:
            OverwriteError: the folder holds results and neither ``resume`` nor ``force``.
            ConfigError: ``resume`` on a changed or tampered study, or a part that is not this study's.
            FolderInUseError: another command writes to the folder.
        """
        self.check(resume=resume, force=force)
        folder = self._folder = outputs.output_folder(self.out, folders=[PARTS, SERIES], overwrite=True)
        try:
            if resume:
                meta = self._read_meta()
                self._parts = folder.subfolder(PARTS)
                stored = self._check_parts()
            else:
                self._clear()
                self._fresh, meta, stored = True, self._meta(), set()
                self._parts = folder.subfolder(PARTS)
            meta.setdefault("sessions", []).append({"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                                                    "resumed": resume, **(session or {})})  # fmt: skip
            folder.write_text(STUDY_JSON, json.dumps(meta, indent=2, default=str) + "\n")
        except BaseException:
            self.close()
            raise
        return stored

    def close(self) -> None:
        """Release the folder; a fresh session that stored no chunk removes what it wrote."""
        if self._folder is None:
            return
        if self._fresh and not self.finished_chunks():
            self._folder.remove(STUDY_JSON)
        self._folder.close()
        self._folder = self._parts = None

    def finished_chunks(self) -> set[int]:
        """The chunks whose part is in ``parts/`` (read from the folder: a part renamed into
        place counts even if an interrupt came before this session noted it)."""
        if self._parts is None:
            return set()
        return {int(n[6:12]) for n in self._parts.names() if _PART_NAME.match(n) and int(n[6:12]) in self._chunks}

    def write(self, result: ChunkResult) -> None:
        """Store one finished chunk (and its series); consolidate if the last was long ago."""
        folder, parts = self._opened()
        if result.series:  # before the part: a stored part means the chunk is complete
            series = folder.subfolder(SERIES)
            for run_id, frame in result.series.items():
                with series.file(f"run-{run_id:06d}.parquet") as fh:
                    frame.to_parquet(fh, index=False)
        write_part(parts, result.chunk_id, rows_frame(result.rows, self.study.axes), self.study.hash)
        if time.monotonic() - self._last_consolidation > CONSOLIDATE_EVERY:
            self.consolidate()

    def consolidate(self):
        """Write ``results.parquet`` from the parts; returns the table."""
        folder, parts = self._opened()
        frame = _ordered([check_part(parts, part_name(i), self._chunks[i], self.study.axes, self.study.hash)
                          for i in sorted(self.finished_chunks())], self.study)  # fmt: skip
        with folder.file(RESULTS) as fh:
            frame.to_parquet(fh, index=False)
        self._last_consolidation = time.monotonic()
        return frame

    def _opened(self) -> tuple[OutputFolder, OutputFolder]:
        if self._folder is None or self._parts is None:
            raise ConfigError(f"the results of {self.out} are not open: call ResultStore.open() first")
        return self._folder, self._parts

    def _read_meta(self) -> dict[str, Any]:
        """``study.json`` read back and checked: whole, of this schema, agreeing with its own
        hash (not edited) and with the study's."""
        meta = read_meta(self._folder, "--resume: ")  # type: ignore[arg-type]
        stored = meta["study_hash"]
        if stored != self.study.hash:
            raise ConfigError(
                f"--resume: the study changed since {self.out} was written (hash {stored[:12]}… "
                f"there, {self.study.hash[:12]}… now); resume only the same study, or pass --force to start "
                "over, or choose another folder with --out"
            )
        return meta

    def _check_parts(self) -> set[int]:
        _, parts = self._opened()
        return set(check_parts(parts, self._chunks, self.study.axes, self.study.hash))

    def _clear(self) -> None:
        """``--force``: remove the files of the study there (links themselves, never their targets)."""
        top = self._folder
        if top is None:
            raise ConfigError(f"the results of {self.out} are not open: call ResultStore.open() first")
        for name in (STUDY_JSON, RESULTS):
            top.remove(name)
        for sub, prefix in ((PARTS, "chunk-"), (SERIES, "run-")):
            if top.kind(sub) == "folder":
                folder = top.subfolder(sub)
                for name in folder.names():
                    if name.startswith(prefix) and folder.kind(name) in ("file", "link"):
                        folder.remove(name)

    def _meta(self) -> dict[str, Any]:
        return {
            "format": SCHEMA,
            "study_hash": self.study.hash,
            "source": self.study.source,
            "n_runs": self.study.n_runs,
            "axes": [a.key for a in self.study.axes],
            "study": self.study.to_dict(),
            "versions": versions(),
            "machine": machine(),
        }


def read_meta(folder: OutputFolder, prefix: str = "") -> dict[str, Any]:
    """``study.json`` of ``folder`` read back and checked: whole JSON, of this schema, and
    agreeing with its own hash (not edited since armtrack wrote it).

    Raises:
        ConfigError: naming the file, what is wrong and the fix.
    """
    where = folder.path / STUDY_JSON
    try:
        meta = json.loads(folder.read_bytes(STUDY_JSON, MAX_STUDY_JSON))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{prefix}{where} is not valid JSON ({exc}); it was cut or edited: {_START_OVER}") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("study"), dict):
        raise ConfigError(f"{prefix}{where} does not describe a study (no 'study' table): {_START_OVER}")
    if meta.get("format") != SCHEMA:
        raise ConfigError(
            f"{prefix}{where} has format {meta.get('format')!r}; this armtrack writes format {SCHEMA}, whose parts "
            f"carry the study's fingerprint: {_START_OVER}"
        )
    stored = meta.get("study_hash")
    text = json.dumps(meta["study"], sort_keys=True, separators=(",", ":"), default=str)
    if not isinstance(stored, str) or hashlib.sha256(text.encode()).hexdigest() != stored:
        raise ConfigError(
            f"{prefix}{where} was edited: its study does not match its own hash ({str(stored)[:12]}…): {_START_OVER}"
        )
    return meta


def check_parts(parts: OutputFolder, chunks: dict[int, Any], axes, study_hash: str) -> dict[int, Any]:
    """Every entry of ``parts/`` checked as a part of this study (see :mod:`armtrack.study.parts`);
    their rows by chunk id."""
    frames = {}
    for name in parts.names():
        chunk_id = part_id(parts, name, len(chunks))
        frames[chunk_id] = check_part(parts, name, chunks[chunk_id], axes, study_hash)
    return frames


def _ordered(frames: list, study: Study):
    """The rows of every part, sorted by ``run_id``, in the column order ``run_id, <axes>,
    seed, status, message, diverged_at, <metrics>, peak_torque[…], wall_time_s, chunk``."""
    import pandas as pd

    frame = pd.concat(frames, ignore_index=True).sort_values("run_id", kind="stable").reset_index(drop=True)
    peaks = list(dict.fromkeys(c for f in frames for c in f.columns if c.startswith("peak_torque[")))
    order = ["run_id", *(a.key for a in study.axes), "seed", "status", "message", "diverged_at", *METRIC_COLUMNS,
             *peaks, "wall_time_s", "chunk"]  # fmt: skip
    return frame[order]


def read_results(out_dir: str | Path):
    """The results table of the study in ``out_dir``: ``results.parquet``, or the parts when
    some finished after it was written (each checked as the study's); nothing is changed there.

    Raises:
        ConfigError: not a study's folder, a changed ``study.json``, a part not the study's.
    """
    import pandas as pd

    out = Path(out_dir)
    if not (out / STUDY_JSON).is_file():
        raise ConfigError(f"{out}: no {STUDY_JSON}; give the --out folder of an `armtrack sweep` run")
    with OutputFolder.open(out, lock=None, create=False, clean=False) as folder:
        meta = read_meta(folder)
        study = stored_study(meta)
        parts = folder.subfolder(PARTS) if folder.kind(PARTS) == "folder" else None
        names = parts.names() if parts is not None else []
        stats = [parts.stat(n) for n in names] if parts is not None else []
        results = folder.stat(RESULTS)
        if (
            results is not None
            and folder.kind(RESULTS) == "file"
            and all(s is not None and s.st_mtime <= results.st_mtime for s in stats)
        ):
            return pd.read_parquet(io.BytesIO(folder.read_bytes(RESULTS, MAX_RESULTS)))
        if parts is None or not names:
            raise ConfigError(f"{out}: no finished chunk yet ({PARTS}/chunk-*.parquet); run the study first")
        frames = check_parts(parts, {c.chunk_id: c for c in study.chunks()}, study.axes, meta["study_hash"])
        return _ordered(list(frames.values()), study)


def stored_study(meta: dict[str, Any]) -> Study:
    """The :class:`Study` that ``study.json``'s ``study`` table describes (its axes and chunks)."""
    from armtrack.study.axes import parse_axes

    d, sweep = meta["study"], meta["study"].get("sweep", {})
    try:
        return Study(experiment=d["experiment"], base_dir=d["base_dir"], axes=parse_axes(sweep["axes"]),
                     method=sweep["method"], n=sweep["n"], seed=sweep["seed"], chunk=sweep["chunk"],
                     record_dt=sweep["record_dt"], source=str(meta.get("source", "study.json")))  # fmt: skip
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"{STUDY_JSON}: its study lacks {exc}; {_START_OVER}") from None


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
