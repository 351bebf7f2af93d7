"""A comparison described by a TOML file (``armtrack compare FILE.toml``)::

    [compare]
    robots = ["paper_arm"]                 # built-in cases: paper_arm, panda
    schemes = ["paper", "kalman", "mine"]  # built-in and the file's own; default: all built-in and the file's
    scenarios = ["ideal", "my_drive"]      # presets and the file's own; default: all presets and the file's
    same_bandwidth = 30.0                  # rad/s
    grid = [30.0, 100.0, 300.0, 1000.0]    # rad/s, the tuned column's ω values
    executor = "local"                     # "local" (processes) or "dask"
    workers = 2                            # processes (or a local Dask cluster's); default all cores
    scheduler = "tcp://10.0.0.5:8786"      # executor = "dask": a running scheduler instead

    [output]
    dir = "armtrack-out/compare"           # relative to the file

    [schemes.mine]                         # optional: schemes of your own (keys: armtrack.compare.schemes)
    label = "backstepping + Kalman, 4 samples of filter"
    controller = { type = "backstepping", Lambda1 = "case:Lambda1", K1 = "case:K1" }
    observer = { type = "kalman", measurement_variance = "encoder_variance" }
    tuned = { observer.bandwidth = "w" }

    [scenarios.my_drive]                   # optional: scenarios of your own (keys: armtrack.compare.scenarios)
    sensor = { bits = 12, delay = 2 }
    plant = { type = "mujoco" }

Every key is checked before anything runs (unknown key with a did-you-mean, wrong type, unknown
name, a part's unknown parameter).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from armtrack._validation import did_you_mean, integer, real, short
from armtrack.compare.comparison import Comparison
from armtrack.compare.robots import CASES
from armtrack.compare.scenarios import PRESETS, resolve_scenarios, scenario_from_table
from armtrack.compare.schemes import SCHEMES, resolve_schemes, scheme_from_table
from armtrack.errors import ConfigError, UnknownNameError
from armtrack.io.toml import read_toml
from armtrack.simulation.executors import EXECUTORS

TABLES = ("compare", "output", "schemes", "scenarios")
COMPARE_KEYS = ("robots", "schemes", "scenarios", "same_bandwidth", "grid", "executor", "workers", "scheduler")


def _names(value: object, key: str, where: str) -> tuple[str, ...]:
    if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
        raise ConfigError(f"{where}[compare] {key} must be a non-empty list of names, got {value!r}")
    return tuple(value)


def _positive(value: object, key: str, where: str) -> float:
    return real(value, f"{where}[compare] {key}", "a positive number", minimum=0.0)


def read_file(path: str | Path) -> dict[str, Any]:
    """The tables of a compare file, each table's name checked."""
    path = Path(path)
    where = f"{path}: "
    data = read_toml(path, "compare file")
    for key, value in data.items():
        if key not in TABLES:
            raise ConfigError(f"{where}unknown table [{key}]{did_you_mean(key, TABLES)}; valid: {', '.join(TABLES)}")
        if not isinstance(value, dict):
            many = f" of [{key}.NAME] tables" if key in ("schemes", "scenarios") else " with its keys"
            raise ConfigError(
                f"{where}[{key}] must be a table, got {type(value).__name__} {short(value)}; write it as a "
                f"[{key}] section{many}"
            )
    return data


def load_comparison(path: str | Path) -> tuple[Comparison, Path | None]:
    """The :class:`Comparison` of a compare file and its output folder (None if the file names none)."""
    path = Path(path)
    data = read_file(path)
    where = f"{path}: "
    own_schemes = {n: scheme_from_table(n, t, where) for n, t in data.get("schemes", {}).items()}
    own_scenarios = {n: scenario_from_table(n, t, where) for n, t in data.get("scenarios", {}).items()}
    for kind, own, builtin in (("scheme", own_schemes, SCHEMES), ("scenario", own_scenarios, PRESETS)):
        clash = sorted(set(own) & set(builtin))
        if clash:
            raise ConfigError(f"{where}[{kind}s.{clash[0]}] has the name of a built-in {kind}; choose another name")
    table = data.get("compare", {})
    for key in table:
        if key not in COMPARE_KEYS:
            raise ConfigError(f"{where}[compare] unknown key '{key}'{did_you_mean(key, COMPARE_KEYS)}")
    kw = _compare_keys(table, where)
    names = _names(table["schemes"], "schemes", where) if "schemes" in table else None
    kw["schemes"] = tuple(resolve_schemes(names, own_schemes))
    names = _names(table["scenarios"], "scenarios", where) if "scenarios" in table else None
    kw["scenarios"] = tuple(resolve_scenarios(names, own_scenarios))
    comparison = Comparison(**kw, base_dir=str(path.parent.resolve()), meta={"file": str(path.name)})
    return comparison, _out_dir(data.get("output", {}), path, where)


def _compare_keys(table: dict[str, Any], where: str) -> dict[str, Any]:
    kw: dict[str, Any] = {}
    if "robots" in table:
        kw["robots"] = _names(table["robots"], "robots", where)
        for r in kw["robots"]:
            if r not in CASES:
                raise UnknownNameError(
                    f"{where}[compare] unknown robot '{r}'{did_you_mean(r, CASES)}; known: {', '.join(CASES)}"
                )
    if "same_bandwidth" in table:
        kw["same_bandwidth"] = _positive(table["same_bandwidth"], "same_bandwidth", where)
    if "grid" in table:
        grid = table["grid"]
        if not (isinstance(grid, list) and grid):
            raise ConfigError(f"{where}[compare] grid must be a non-empty list of bandwidths (rad/s), got {grid!r}")
        kw["grid"] = tuple(sorted(_positive(g, "grid", where) for g in grid))
    if "workers" in table:
        kw["workers"] = integer(
            table["workers"], f"{where}[compare] workers", minimum=1, expected="a whole number ≥ 1", whole_floats=False
        )
    if "executor" in table:
        if table["executor"] not in EXECUTORS:
            raise ConfigError(
                f"{where}[compare] executor must be one of {', '.join(EXECUTORS)}, got {table['executor']!r}"
            )
        kw["executor"] = table["executor"]
    if "scheduler" in table:
        if not isinstance(table["scheduler"], str):
            raise ConfigError(f"{where}[compare] scheduler must be an address such as 'tcp://host:8786'")
        kw["scheduler"] = table["scheduler"]
    return kw


def _out_dir(out: dict[str, Any], path: Path, where: str) -> Path | None:
    for key in out:
        if key != "dir":
            raise ConfigError(f"{where}[output] unknown key '{key}'{did_you_mean(key, ['dir'])}")
    if "dir" not in out:
        return None
    if not isinstance(out["dir"], str):
        raise ConfigError(f"{where}[output] dir must be a path string, got {out['dir']!r}")
    return (path.parent / out["dir"]).resolve()


__all__ = ["load_comparison", "read_file"]
