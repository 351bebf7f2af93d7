"""The study file: one experiment and a ``[sweep]`` over its keys, checked before anything runs.

A study file is TOML::

    base = "panda.toml"              # an experiment file (paths inside are relative to it) …
    [simulation]                     # … and/or experiment sections inline (they override base)
    t_final = 5.0
    [sweep]
    method = "grid"                  # "grid" | "random" | "lhs" (the last two with n = …)
    seed = 1                         # seeds random/lhs draws and every run's seed
    chunk = 50                       # runs per task (batched runs share one simulate_batch)
    record_dt = 0.01                 # spacing (s) of the samples the metrics are computed on
    [sweep.axes]
    "simulation.rate" = [250, 500, 1000, 2000]
    "gains.K1" = { logspace = [0, 3, 7] }

Run i is the experiment with each axis key set to point i's value. Before anything runs,
:func:`validate_study` builds the base experiment, then one experiment per value of each axis
(the others at their base values), then every run when the study has at most
:data:`VALIDATE_ALL_MAX` of them; a larger study's combinations are checked again by the
workers, and a run that fails there gets status ``error`` with the message.

Runs are cut into chunks by the study alone (never by the number of workers): runs that share
robot, reference and sampled scheme (they differ only in ``[gains]`` and ``[initial_state]``)
form batches of ``chunk`` runs for :func:`armtrack.simulation.simulate_batch`; every other run is
simulated on its own, one to a task (``SERIAL_CHUNK``). The same study therefore always computes the
same numbers.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from armtrack._validation import did_you_mean, integer, real, with_context
from armtrack.errors import ArmtrackError, ConfigError, DivergenceError
from armtrack.experiment import Experiment, experiment_from_dict
from armtrack.io.toml import read_toml
from armtrack.study.axes import METHODS, Axis, draw_points, parse_axes, run_seed
from armtrack.study.checks import check_record_dt, check_study_size

SWEEP_KEYS = ("method", "n", "seed", "chunk", "record_dt", "axes")
#: every run is validated up front when the study has at most this many (about 15 ms each)
VALIDATE_ALL_MAX = 200
DEFAULT_CHUNK = 50
#: runs per task when they cannot share a batch (continuous mode, components without a batch form)
SERIAL_CHUNK = 1
#: sections the batch engine knows; a run with any other section is simulated on its own
BATCH_SECTIONS = frozenset(
    {"description", "robot", "trajectory", "gains", "initial_state", "simulation", "plant", "output"}
)
#: the keys runs of one batch may differ in (sections gains and initial_state)
PER_RUN_SECTIONS = ("gains", "initial_state")


@dataclass(frozen=True)
class Run:
    """One run of a study: its id (its index in run order), seed, axis values and experiment tables.

    The seed is drawn from the study's seed and the run id (:func:`~armtrack.study.axes.run_seed`)
    and given to the run's ``[sensor]`` as ``seed`` — unless the experiment sets one, which is
    then the run's seed.
    """

    run_id: int
    seed: int
    point: dict[str, Any]
    tables: dict[str, Any] = field(repr=False)


@dataclass(frozen=True)
class Chunk:
    """A task: runs simulated together (``batched``: one :func:`simulate_batch` call)."""

    chunk_id: int
    batched: bool
    runs: tuple[Run, ...]


@dataclass(frozen=True)
class Study:
    """A parsed study: the experiment tables, the axes and how points are drawn.

    Attributes:
        experiment: the experiment's tables (base file merged with the inline sections).
        base_dir: folder the experiment's relative paths are resolved from (absolute).
        axes: the swept keys.
        method, n, seed: how points are drawn (see :mod:`armtrack.study.axes`).
        chunk: runs per batched task.
        record_dt: spacing (s) of the samples the metrics are computed on; ``None``: every sample. A
            sampled run whose period does not divide it takes every m-th sample, m the whole number
            of periods nearest to it (:func:`armtrack.io.formats.stride`).
        source: the study file (or ``"python"``).
    """

    experiment: dict[str, Any]
    base_dir: Path
    axes: tuple[Axis, ...]
    method: str = "grid"
    n: int | None = None
    seed: int = 0
    chunk: int = DEFAULT_CHUNK
    record_dt: float | None = None
    source: str = "python"

    def __post_init__(self) -> None:
        keys = [a.key for a in self.axes]
        dup = next((k for k in keys if keys.count(k) > 1), None)
        if dup is not None:
            raise ConfigError(f"[sweep.axes] '{dup}' is given twice; give each key once")
        object.__setattr__(self, "base_dir", Path(self.base_dir).resolve())
        check_study_size(self.experiment, self.axes, self.method, self.n)  # before the points and the runs are made
        object.__setattr__(self, "_points", draw_points(self.axes, self.method, n=self.n, seed=self.seed))

    @property
    def points(self) -> list[dict[str, Any]]:
        """One ``{dotted key: value}`` per run, in run order."""
        return self._points  # type: ignore[attr-defined]

    @property
    def n_runs(self) -> int:
        return len(self.points)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: what the study computes (the hash covers exactly this)."""
        return {
            "experiment": self.experiment,
            "base_dir": str(self.base_dir),
            "sweep": {
                "method": self.method,
                "n": self.n,
                "seed": self.seed,
                "chunk": self.chunk,
                "record_dt": self.record_dt,
                "axes": {a.key: {a.spacing: list(a.values) if a.bounds is None else [*a.bounds, len(a.values)]}
                         for a in self.axes},
            },
        }  # fmt: skip

    @property
    def hash(self) -> str:
        """SHA-256 of :meth:`to_dict` (canonical JSON): it changes whenever the study does."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def run(self, run_id: int) -> Run:
        point = self.points[run_id]
        tables = copy.deepcopy(self.experiment)
        for key, value in point.items():
            set_dotted(tables, key, value)
        seed = run_seed(self.seed, run_id)
        sensor = tables.get("sensor")
        if isinstance(sensor, dict):  # a sensor draws its noise from the run's seed, unless one is given
            given = sensor.setdefault("seed", seed)
            seed = given if isinstance(given, int) and not isinstance(given, bool) else seed
        return Run(run_id, seed, dict(point), tables)

    def runs(self) -> list[Run]:
        return [self.run(i) for i in range(self.n_runs)]

    def chunks(self) -> list[Chunk]:
        """The study's tasks, fixed by the study alone (see the module docstring)."""
        groups: dict[str, list[Run]] = {}
        for run in self.runs():
            groups.setdefault(_group_key(run.tables), []).append(run)
        chunks: list[Chunk] = []
        for key, runs in groups.items():
            batched = key != ""
            size = self.chunk if batched else SERIAL_CHUNK
            for start in range(0, len(runs), size):
                chunks.append(Chunk(len(chunks), batched, tuple(runs[start : start + size])))
        return chunks

    def experiment_of(self, run: Run) -> Experiment:
        return experiment_from_dict(run.tables, base_dir=self.base_dir, source=f"{self.source} run {run.run_id}")


def set_dotted(tables: dict[str, Any], key: str, value: Any) -> None:
    """``tables[a][b] = value`` for ``key = "a.b"`` (intermediate tables created as needed)."""
    parts = key.split(".")
    node = tables
    for i, part in enumerate(parts[:-1]):
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            where = ".".join(parts[: i + 1])
            raise ConfigError(f"[sweep.axes] '{key}': '{where}' is a value ({nxt!r}), not a table; check the key")
        node = nxt
    node[parts[-1]] = copy.deepcopy(value)


def _group_key(tables: Mapping[str, Any]) -> str:
    """Runs with equal keys share a batch; ``""``: the run cannot be batched."""
    mode = tables.get("simulation", {}).get("mode", "continuous")
    if mode != "sampled" or not set(tables) <= BATCH_SECTIONS:
        return ""
    shared = {k: v for k, v in tables.items() if k not in (*PER_RUN_SECTIONS, "description", "output")}
    return json.dumps(shared, sort_keys=True, default=str)


# ---------------------------------------------------------------------- loading
def load_study(path: str | Path) -> Study:
    """Read and parse a study file (see the module docstring); nothing is simulated.

    Raises:
        ArmtrackFileNotFoundError: the study or its base file does not exist.
        ConfigError: bad TOML, an unknown key in ``[sweep]``, a bad axis.
    """
    path = Path(path)
    data = _read_toml(path, "study file")
    return study_from_dict(data, base_dir=path.parent, source=str(path))


def study_from_dict(data: Mapping[str, Any], *, base_dir: str | Path = ".", source: str = "python") -> Study:
    """A :class:`Study` from the tables of a study file; ``base = …`` is relative to ``base_dir``."""
    data = dict(data)
    base_dir = Path(base_dir)
    sweep = data.pop("sweep", None)
    if not isinstance(sweep, Mapping):
        raise ConfigError(
            f'{source}: a study needs a [sweep] table with [sweep.axes] (e.g. "gains.K1" = [10, 30]); '
            + ("found none" if sweep is None else f"got {sweep!r}")
        )
    for key in sweep:
        if key not in SWEEP_KEYS:
            raise ConfigError(
                f"[sweep]: unknown key '{key}'{did_you_mean(key, SWEEP_KEYS)}; valid keys: {', '.join(SWEEP_KEYS)}"
            )
    experiment: dict[str, Any] = {}
    exp_dir = base_dir
    if "base" in data:
        base = data.pop("base")
        if not isinstance(base, str):
            raise ConfigError(f"base: expected a string (an experiment file), got {type(base).__name__} {base!r}")
        base_path = base_dir / base
        experiment = _read_toml(base_path, "base experiment file")
        exp_dir = base_path.parent
    _merge(experiment, data)
    method = sweep.get("method", "grid")
    if not isinstance(method, str):
        raise ConfigError(f"[sweep] method: expected a string ({', '.join(METHODS)}), got {method!r}")
    return Study(
        experiment=experiment,
        base_dir=exp_dir,
        axes=parse_axes(sweep.get("axes")),
        method=method,
        n=_count(sweep, "n", 0) if "n" in sweep else None,
        seed=_count(sweep, "seed", 0, minimum=0),
        chunk=_count(sweep, "chunk", DEFAULT_CHUNK),
        record_dt=_positive(sweep, "record_dt"),
        source=source,
    )


def _read_toml(path: Path, what: str) -> dict[str, Any]:
    return read_toml(path, what)


def _merge(into: dict[str, Any], over: Mapping[str, Any]) -> None:
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value)


def _count(table: Mapping[str, Any], key: str, default: int, *, minimum: int = 1) -> int:
    if key not in table:
        return default
    return integer(
        table[key], f"[sweep] {key}", minimum=minimum, expected=f"a whole number ≥ {minimum}", whole_floats=False
    )


def _positive(table: Mapping[str, Any], key: str) -> float | None:
    if key not in table:
        return None
    return real(table[key], f"[sweep] {key}", "a positive number of seconds", minimum=0.0)


# ---------------------------------------------------------------------- validation
def validate_study(study: Study, *, validate_all_max: int = VALIDATE_ALL_MAX) -> Experiment:
    """Check the study before anything runs; returns the base experiment.

    Raises:
        ConfigError (or the experiment's own error type): naming the axis and value (or the
        run) whose experiment is invalid, with the experiment's message.
    """
    try:
        base = experiment_from_dict(study.experiment, base_dir=study.base_dir, source=study.source)
    except ArmtrackError as exc:
        raise with_context(exc, f"{_name(study)}: the base experiment") from exc
    for axis in study.axes:
        for value in axis.values:
            tables = copy.deepcopy(study.experiment)
            set_dotted(tables, axis.key, value)
            _build(study, tables, f"axis '{axis.key}' = {value!r}")
    try:  # every rate and duration is a valid number now
        check_record_dt(study.record_dt, study.experiment, study.points)
    except ConfigError as exc:
        raise with_context(exc, _name(study)) from None
    if study.n_runs <= validate_all_max:
        for run in study.runs():
            _build(study, run.tables, f"run {run.run_id} ({_describe(run.point)})")
    return base


def _build(study: Study, tables: dict[str, Any], what: str) -> None:
    try:
        experiment_from_dict(tables, base_dir=study.base_dir, source=study.source)
    except ArmtrackError as exc:
        if isinstance(exc, DivergenceError):  # nothing runs here: report it as a bad setting
            raise ConfigError(f"{_name(study)}: {what}: {exc}") from exc
        raise with_context(exc, f"{_name(study)}: {what}") from exc


def _name(study: Study) -> str:
    return Path(study.source).name


def _describe(point: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in point.items())


__all__ = ["Chunk", "Run", "Study", "load_study", "set_dotted", "study_from_dict", "validate_study"]
