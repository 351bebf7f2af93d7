"""The parts of a study's output folder: one Parquet file per finished chunk, each carrying
the fingerprint of its study, checked whole before it is merged with any other.

A part is ``parts/chunk-NNNNNN.parquet`` (six digits: the chunk's id). Its Parquet metadata
hold, under the key ``armtrack``, the study's hash (:attr:`Study.hash
<armtrack.study.spec.Study.hash>`) and the table's schema version :data:`SCHEMA`. Before a part
is kept (``--resume``) or merged (``results.parquet``), :func:`check_part` refuses, naming the
file and the fix:

* a name that is not a part's (``chunk-abc.parquet``), a chunk id the study does not have, a
  link or a folder in a part's place;
* a file Parquet cannot read (corrupt or truncated);
* a part of another study or of another schema (no fingerprint, another hash or version);
* columns other than the study's (an axis, ``run_id`` … missing or of another type), run ids
  other than its chunk's, or a ``chunk`` column that disagrees with its name.
"""

from __future__ import annotations

import io
import json
import re
from collections.abc import Sequence
from typing import Any

from armtrack.errors import ConfigError
from armtrack.io.folder import OutputFolder
from armtrack.study.axes import Axis
from armtrack.study.runner import METRIC_COLUMNS
from armtrack.study.spec import Chunk

#: the version of the rows' table (and of study.json); a part of another version is refused
SCHEMA = 2
#: the key of the fingerprint in a part's Parquet metadata
FINGERPRINT_KEY = b"armtrack"
#: the largest part read (bytes); a chunk of 50 runs takes a few kB
MAX_PART_BYTES = 256 * 2**20
_PART = re.compile(r"^chunk-(\d{6})\.parquet$")
_FIX = "remove it (its chunk then runs again with --resume), or pass --force to start the study over"


def part_name(chunk_id: int) -> str:
    return f"chunk-{chunk_id:06d}.parquet"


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


def write_part(folder: OutputFolder, chunk_id: int, frame, study_hash: str) -> None:
    """Write one chunk's rows as its part, atomically, with the study's fingerprint."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, preserve_index=False)
    stamp = json.dumps({"study_hash": study_hash, "schema": SCHEMA}).encode()
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), FINGERPRINT_KEY: stamp})
    with folder.file(part_name(chunk_id)) as fh:
        pq.write_table(table, fh)


def part_id(folder: OutputFolder, name: str, n_chunks: int) -> int:
    """The chunk id of the entry ``name`` of ``parts/``, if it is a part's.

    Raises:
        ConfigError: not a part's name, an id the study does not have, not a regular file.
    """
    where = folder.path / name
    match = _PART.match(name)
    if match is None:
        raise ConfigError(f"{where} is not a part armtrack wrote (parts are chunk-NNNNNN.parquet): {_FIX}")
    chunk_id = int(match[1])
    if chunk_id >= n_chunks:
        raise ConfigError(f"{where}: this study has chunks 0 to {n_chunks - 1}, not {chunk_id}: {_FIX}")
    kind = folder.kind(name)
    if kind != "file":
        what = "a symbolic link" if kind == "link" else "a folder" if kind == "folder" else "not a regular file"
        raise ConfigError(f"{where} is {what}, not a part armtrack wrote: {_FIX}")
    return chunk_id


def check_part(folder: OutputFolder, name: str, chunk: Chunk, axes: Sequence[Axis], study_hash: str):
    """The rows of the part ``name`` (chunk ``chunk``) as a DataFrame, checked whole (see the
    module docstring).

    Raises:
        ConfigError: naming the file, what is wrong with it and the fix.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    where = folder.path / name
    try:
        table = pq.read_table(io.BytesIO(folder.read_bytes(name, MAX_PART_BYTES)))
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise ConfigError(f"{where} cannot be read as Parquet ({exc}); it is corrupt or truncated: {_FIX}") from None
    stamp = _fingerprint(table)
    if stamp.get("schema") != SCHEMA:
        got = "no fingerprint" if not stamp else f"schema {stamp.get('schema')!r}"
        raise ConfigError(
            f"{where} has {got}, this armtrack writes schema {SCHEMA}: it is not a part of this study: {_FIX}"
        )
    if stamp.get("study_hash") != study_hash:
        raise ConfigError(
            f"{where} belongs to another study (hash {str(stamp.get('study_hash'))[:12]}…, this one "
            f"{study_hash[:12]}…); armtrack never merges two studies: {_FIX}"
        )
    _check_columns(table, axes, where)
    frame = table.to_pandas()
    ids, expected = list(frame["run_id"]), [run.run_id for run in chunk.runs]
    if ids != expected or set(frame["chunk"]) != {chunk.chunk_id}:
        raise ConfigError(
            f"{where} holds runs {ids[:5]}{'…' if len(ids) > 5 else ''} of chunk(s) {sorted(set(frame['chunk']))}, "
            f"its name says chunk {chunk.chunk_id} with runs {expected[:5]}{'…' if len(expected) > 5 else ''}: {_FIX}"
        )
    return frame


def _fingerprint(table) -> dict[str, Any]:
    raw = (table.schema.metadata or {}).get(FINGERPRINT_KEY)
    try:
        stamp = json.loads(raw) if raw is not None else {}
    except ValueError:
        return {"schema": "unreadable"}
    return stamp if isinstance(stamp, dict) else {"schema": "unreadable"}


def _check_columns(table, axes: Sequence[Axis], where) -> None:
    import pyarrow as pa

    kinds = {"int": pa.types.is_integer, "float": pa.types.is_floating, "text": lambda t: pa.types.is_string(t)
             or pa.types.is_large_string(t)}  # fmt: skip
    expected = {"run_id": "int", "seed": "int", "chunk": "int", "status": "text", "message": "text",
                "diverged_at": "float", "wall_time_s": "float", **dict.fromkeys(METRIC_COLUMNS, "float"),
                **{a.key: "float" if a.numeric else "text" for a in axes}}  # fmt: skip
    fields = {f.name: f.type for f in table.schema}
    for column, kind in expected.items():
        if column not in fields or not (kinds[kind](fields[column]) or pa.types.is_null(fields[column])):
            got = "missing" if column not in fields else f"of type {fields[column]}"
            raise ConfigError(f"{where}: column '{column}' is {got}, this study's is {kind}: {_FIX}")
    extra = [c for c in fields if c not in expected and not (c.startswith("peak_torque[") and c.endswith("]"))]
    if extra:
        raise ConfigError(f"{where}: columns {extra} are not this study's: {_FIX}")


__all__ = ["SCHEMA", "check_part", "part_id", "part_name", "rows_frame", "write_part"]
