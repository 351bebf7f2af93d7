"""A comparison described by a TOML file (``armtrack compare FILE.toml``)::

    [compare]
    robots = ["paper_arm"]                 # built-in cases: paper_arm, panda
    schemes = ["paper", "kalman"]          # default: all
    scenarios = ["ideal", "my_drive"]      # presets and the file's own; default: all presets
    same_bandwidth = 30.0                  # rad/s
    grid = [30.0, 100.0, 300.0, 1000.0]    # rad/s, the tuned column's ω values
    workers = 2                            # processes; default all cores

    [output]
    dir = "armtrack-out/compare"           # relative to the file

    [scenarios.my_drive]                   # optional: scenarios of your own (keys: Scenario)
    encoder_bits = 12
    sensor_delay = 2

Every key is checked (unknown key with a did-you-mean, wrong type, unknown name).
"""

from __future__ import annotations

from pathlib import Path

from armtrack._validation import did_you_mean, integer, real, short
from armtrack.compare.robots import CASES
from armtrack.compare.scenarios import resolve_scenarios, scenario_from_table
from armtrack.compare.schemes import resolve_schemes
from armtrack.compare.study import Study
from armtrack.errors import ConfigError, UnknownNameError
from armtrack.io.toml import read_toml

TABLES = ("compare", "output", "scenarios")
COMPARE_KEYS = ("robots", "schemes", "scenarios", "same_bandwidth", "grid", "workers")


def _names(value: object, key: str, where: str) -> tuple[str, ...]:
    if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
        raise ConfigError(f"{where}[compare] {key} must be a non-empty list of names, got {value!r}")
    return tuple(value)


def _positive(value: object, key: str, where: str) -> float:
    return real(value, f"{where}[compare] {key}", "a positive number", minimum=0.0)


def load_study(path: str | Path) -> tuple[Study, Path | None]:
    """The :class:`Study` of a compare file and its output folder (None if the file names none)."""
    path = Path(path)
    where = f"{path}: "
    data = read_toml(path, "compare file")
    for key, value in data.items():
        if key not in TABLES:
            raise ConfigError(f"{where}unknown table [{key}]{did_you_mean(key, TABLES)}; valid: {', '.join(TABLES)}")
        if not isinstance(value, dict):
            raise ConfigError(
                f"{where}[{key}] must be a table, got {type(value).__name__} {short(value)}; write it as a "
                f"[{key}] section{' of [scenarios.NAME] tables' if key == 'scenarios' else ' with its keys'}"
            )
    own = {n: scenario_from_table(n, t, where) for n, t in data.get("scenarios", {}).items()}
    table = data.get("compare", {})
    for key in table:
        if key not in COMPARE_KEYS:
            raise ConfigError(f"{where}[compare] unknown key '{key}'{did_you_mean(key, COMPARE_KEYS)}")
    kw: dict = {}
    if "robots" in table:
        kw["robots"] = _names(table["robots"], "robots", where)
        for r in kw["robots"]:
            if r not in CASES:
                raise UnknownNameError(
                    f"{where}[compare] unknown robot '{r}'{did_you_mean(r, CASES)}; known: {', '.join(CASES)}"
                )
    if "schemes" in table:
        kw["schemes"] = tuple(s.name for s in resolve_schemes(_names(table["schemes"], "schemes", where)))
    names = _names(table["scenarios"], "scenarios", where) if "scenarios" in table else None
    if names is None and own:
        names = None
    kw["scenarios"] = tuple(resolve_scenarios(names, own))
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
    out = data.get("output", {})
    for key in out:
        if key != "dir":
            raise ConfigError(f"{where}[output] unknown key '{key}'{did_you_mean(key, ['dir'])}")
    out_dir = None
    if "dir" in out:
        if not isinstance(out["dir"], str):
            raise ConfigError(f"{where}[output] dir must be a path string, got {out['dir']!r}")
        out_dir = (path.parent / out["dir"]).resolve()
    return Study(**kw, meta={"file": str(path.name)}), out_dir
