"""Time series of closed-loop runs as pandas tables, and Parquet files of them.

Two layouts, both with the joint names written out:

* ``"wide"`` (default): one row per sample; columns ``t`` then, per series s and joint j,
  ``s[j]`` (the names of the CSV header: ``q[panda_joint1]``, ``tau[panda_joint1]``, …);
* ``"long"`` (tidy): one row per sample and joint; columns ``t``, ``joint`` and one per series.

Series, in order: ``q, q_ref, v, v_hat, q_hat, v_ref, a_ref, tau`` (rad, rad/s, rad/s², N·m;
positions are joint coordinates). A batch adds a leading ``run`` column (its batch index); a
diverged run contributes its samples up to its divergence. These functions back
``SimulationResult.to_pandas``/``to_parquet`` and ``BatchResult.to_pandas``/``to_parquet``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from armtrack.errors import ConfigError
from armtrack.io.outputs import atomic_file

LAYOUTS = ("wide", "long")
#: the per-joint series of a table, in column order
TABLE_SERIES = ("q", "q_ref", "v", "v_hat", "q_hat", "v_ref", "a_ref", "tau")


def result_frame(result: Any, layout: str = "wide"):
    """A :class:`pandas.DataFrame` of one :class:`~armtrack.simulation.SimulationResult`."""
    return _frame(np.asarray(result.t), {s: np.asarray(getattr(result, s)) for s in TABLE_SERIES},
                  tuple(result.joint_names), _check_layout(layout))  # fmt: skip


def batch_frame(batch: Any, layout: str = "wide"):
    """A :class:`pandas.DataFrame` of a :class:`~armtrack.simulation.BatchResult`, ``run`` first."""
    import pandas as pd

    layout = _check_layout(layout)
    frames = []
    for i in range(batch.n_runs):
        n = int(batch.n_samples[i])
        series = {s: np.asarray(getattr(batch, s)[i, :n]) for s in TABLE_SERIES}
        frame = _frame(np.asarray(batch.t[:n]), series, tuple(batch.joint_names), layout)
        frame.insert(0, "run", np.full(len(frame), i, dtype=np.int64))
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def write_parquet(frame: Any, path: str | Path, *, overwrite: bool = False) -> Path:
    """Write ``frame`` to ``path`` (Parquet, pyarrow), atomically; an existing file needs ``overwrite=True``."""
    path = Path(path)
    with atomic_file(path, overwrite=overwrite) as fh:
        frame.to_parquet(fh, index=False)
    return path


def _frame(t: np.ndarray, series: dict[str, np.ndarray], joints: tuple[str, ...], layout: str):
    import pandas as pd

    if layout == "wide":
        columns: dict[str, np.ndarray] = {"t": t}
        for s in TABLE_SERIES:
            for j, name in enumerate(joints):
                columns[f"{s}[{name}]"] = series[s][:, j]
        return pd.DataFrame(columns)
    n_t, n_j = len(t), len(joints)
    columns = {"t": np.repeat(t, n_j), "joint": pd.Categorical(np.tile(np.array(joints, dtype=object), n_t),
                                                              categories=list(joints))}  # fmt: skip
    for s in TABLE_SERIES:
        columns[s] = series[s].reshape(n_t * n_j)
    return pd.DataFrame(columns)


def _check_layout(layout: str) -> str:
    if layout not in LAYOUTS:
        raise ConfigError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    return layout
