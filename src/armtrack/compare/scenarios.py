"""The loops a comparison runs every scheme on: named, documented presets, each a partial
experiment (the simulation mode and rate, and ``[plant]``, ``[sensor]``, ``[actuator]``,
``[model]`` tables built by the registry, :mod:`armtrack.parts.build`).

A :class:`Scenario` says how the loop differs from the paper's idealisation. Presets
(:data:`PRESETS`), from the paper's setting to a realistic drive:

=================  =====================================================================
ideal              continuous time, exact q, the rigid-body plant of eq. (1) (the paper)
sampled            digital loop at 1 kHz, zero-order hold, otherwise ideal
encoder            1 kHz, 14-bit encoders (step 2π/2¹⁴ ≈ 3.8e-4 rad) + noise σ = 1e-4 rad
delay              1 kHz, one sample of measurement delay and one of actuator delay
friction           1 kHz, viscous + Coulomb friction in the plant that no controller models:
                   f_c = 2 % and b = 1 % (per rad/s) of each joint's effort limit,
                   smooth Coulomb law f_c tanh(q̇ / 0.05 rad/s)
mismatch           1 kHz, the controllers' and observers' model has its link masses and
                   inertias scaled by +20 %, −20 %, +20 %, … (alternating per link)
torque_limits      1 kHz, torques saturated at the robot's effort limits
realistic          all of the above at once (1 kHz)
=================  =====================================================================

A scenario file (or a compare file) is TOML with one table per scenario: ``description``,
``mode`` (``"continuous"`` | ``"sampled"``, default sampled), ``rate`` (Hz, default 1000) and
the part tables, whose values may be written relative to the arm
(:mod:`armtrack.compare.notation`: ``"effort:0.02"``, ``"cycle:1.2;0.8"``)::

    [scenarios.my_drive]
    description = "12-bit encoders, 2 samples of delay, MuJoCo's plant"
    rate = 1000.0
    sensor = { bits = 12, noise = 2e-4, delay = 2 }
    plant = { type = "mujoco" }
    actuator = { limits = "effort", delay = 1 }

``armtrack compare --plant TYPE[:key=value,…]`` sets the plant of every scenario (that table over
each scenario's own ``[plant]``; a cell whose scenario sets a key that plant does not take is
``refused``, with the reason in its note).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from armtrack._validation import did_you_mean, real, with_context
from armtrack.compare import notation
from armtrack.compare.robots import RobotCase
from armtrack.errors import ConfigError, UnknownNameError
from armtrack.io.toml import read_toml
from armtrack.parts.build import Components
from armtrack.parts.parameters import Kind, read
from armtrack.parts.registry import REGISTRIES

MODES = ("continuous", "sampled")
#: the part tables of a scenario, in the order a sample flows through them
TABLES = ("sensor", "actuator", "plant", "model")
#: the duration (s) of compare's shortest runs (the tuning runs of the built-in robot cases)
SHORTEST_RUN = min(RobotCase.t_final, RobotCase.tuning_t_final)  # the dataclass's defaults


@dataclass(frozen=True)
class Scenario:
    """One loop setting (see the module table).

    Attributes:
        name: identifier (letters, digits, ``_``).
        description: one line for tables.
        mode: ``"continuous"`` or ``"sampled"``.
        rate: sampling rate (Hz) in sampled mode.
        plant, sensor, actuator, model: the ``[plant]``, ``[sensor]``, ``[actuator]`` and
            ``[model]`` tables of an experiment file (empty: the ideal plant, exact q, no
            drive limits, the exact model), values possibly relative to the arm.
    """

    name: str
    description: str = ""
    mode: str = "sampled"
    rate: float = 1000.0
    plant: Mapping[str, Any] = field(default_factory=dict)
    sensor: Mapping[str, Any] = field(default_factory=dict)
    actuator: Mapping[str, Any] = field(default_factory=dict)
    model: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"scenario '{self.name}'"
        if not (isinstance(self.name, str) and self.name.replace("_", "").isalnum()):
            raise ConfigError(f"{where}: a name is letters, digits and '_', got {self.name!r}")
        if not isinstance(self.description, str):
            raise ConfigError(f"{where}: description must be a string, got {self.description!r}")
        if self.mode not in MODES:
            raise ConfigError(f"{where}: mode must be one of {MODES}, got {self.mode!r}")
        real(self.rate, f"{where}: rate", "a positive frequency in Hz", minimum=0.0)
        for key in TABLES:
            table = getattr(self, key)
            if not isinstance(table, Mapping):
                raise ConfigError(f"{where}: {key} must be a table of keys, got {table!r}")
            object.__setattr__(self, key, dict(table))
        check_tables(self.tables(), where)
        if self.mode == "continuous" and (self.sensor or self.actuator.get("delay") or "rate_limit" in self.actuator):
            raise ConfigError(f'{where}: encoders, noise and delays are sampled-loop effects; use mode = "sampled"')
        _check_delays(self, where)

    @property
    def sampled(self) -> bool:
        return self.mode == "sampled"

    def tables(self) -> dict[str, dict[str, Any]]:
        """The part tables as written."""
        return {key: dict(getattr(self, key)) for key in TABLES}

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description, "mode": self.mode, "rate": self.rate,
                **self.tables()}  # fmt: skip


def _check_delays(scenario: Scenario, where: str) -> None:
    """Each stage's ``delay`` (samples) must arrive within compare's shortest runs."""
    longest = round(SHORTEST_RUN * scenario.rate)  # a delayed sample must arrive within every run
    for role in ("sensor", "actuator"):
        delay = getattr(scenario, role).get("delay", 0)
        if isinstance(delay, int) and delay > longest:
            raise ConfigError(
                f"{where}: {role} delay = {delay} samples ({delay / scenario.rate:.4g} s at "
                f"{scenario.rate:g} Hz) is longer than compare's shortest runs ({SHORTEST_RUN:g} s, {longest} "
                f"samples), whose delayed samples would never arrive: at most {longest} fit"
            )


def check_tables(tables: Mapping[str, Mapping[str, Any]], where: str) -> None:
    """The tables' keys against the parts they name, and every literal value against its
    declared kind (values relative to the arm are checked for their form only); no part is built.

    Raises:
        ConfigError / UnknownNameError: naming ``where``, the table and the key.
    """
    try:
        comps = Components(**tables)
        comps.check()
        for role, registry in REGISTRIES.items():
            if role not in tables or not tables[role]:
                continue
            params = registry.parameters(comps.type_of(role))
            for key, value in comps.params(role).items():
                if notation.is_notation(value):
                    notation.check(value, f"[{role}] {key}")
                elif not params[key].kind.is_gain and params[key].kind is not Kind.PYTHON:
                    read(params[key], value, f"[{role}] ({comps.type_of(role)})", _no_gain)
    except (ConfigError, UnknownNameError) as exc:
        raise with_context(exc, where) from exc


def _no_gain(name: str, value: Any, mass_scaled: bool) -> Any:
    return value


_SAMPLED = Scenario("sampled", "digital loop at 1 kHz, zero-order hold")
_ENCODER = {"bits": 14, "noise": 1e-4}
_FRICTION = {"type": "pinocchio", "damping": "effort:0.01", "friction": "effort:0.02", "friction_velocity": 0.05}
_MISMATCH = {"inertia_scale": "cycle:1.2;0.8"}

#: the named presets, in the order of tables and figures
PRESETS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("ideal", "continuous time, exact q, rigid-body plant (the paper)", mode="continuous"),
        _SAMPLED,
        replace(_SAMPLED, name="encoder", description="1 kHz, 14-bit encoders + noise 1e-4 rad", sensor=_ENCODER),
        replace(
            _SAMPLED,
            name="delay",
            description="1 kHz, 1 sample sensor + 1 sample actuator delay",
            sensor={"delay": 1},
            actuator={"limits": "none", "delay": 1},
        ),
        replace(_SAMPLED, name="friction", description="1 kHz, unmodelled viscous + Coulomb friction", plant=_FRICTION),
        replace(
            _SAMPLED, name="mismatch", description="1 kHz, model masses ±20 % (alternating per link)", model=_MISMATCH
        ),
        replace(
            _SAMPLED,
            name="torque_limits",
            description="1 kHz, torque saturated at the effort limits",
            actuator={"limits": "effort"},
        ),
        replace(
            _SAMPLED,
            name="realistic",
            description="1 kHz, all of the above",
            sensor={**_ENCODER, "delay": 1},
            actuator={"limits": "effort", "delay": 1},
            plant=_FRICTION,
            model=_MISMATCH,
        ),
    )
}

KEYS = ("description", "mode", "rate", *TABLES)
#: keys of the flat scenario tables of earlier releases, and where they are written now
_MOVED = {
    "encoder_bits": "sensor = { bits = … }",
    "noise_std": "sensor = { noise = … }",
    "sensor_delay": "sensor = { delay = … }",
    "seed": "sensor = { seed = … }",
    "actuator_delay": 'actuator = { limits = "none", delay = … }',
    "torque_limits": 'actuator = { limits = "effort" }',
    "friction": 'plant = { friction = "effort:0.02", friction_velocity = 0.05 }',
    "damping": 'plant = { damping = "effort:0.01" }',
    "friction_velocity": "plant = { friction_velocity = … }",
    "mass_scale": 'model = { inertia_scale = "cycle:1.2;0.8" }',
}


def scenario_from_table(name: str, table: object, where: str = "") -> Scenario:
    """A :class:`Scenario` from a TOML table (``description``, ``mode``, ``rate`` and the part tables)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}scenario '{name}' must be a table of keys, got {table!r}")
    for key in table:
        if key in _MOVED:
            raise ConfigError(
                f"{where}scenario '{name}': '{key}' is now written in the part tables: {_MOVED[key]} "
                "(see armtrack.compare.scenarios)"
            )
        if key not in KEYS:
            raise ConfigError(
                f"{where}scenario '{name}': unknown key '{key}'{did_you_mean(key, KEYS)}; valid keys: {', '.join(KEYS)}"
            )
    return Scenario(name=name, **table)


def load_scenarios(path: str | Path) -> dict[str, Scenario]:
    """The scenarios of a TOML file (``[scenarios.NAME]`` tables)."""
    path = Path(path)
    data = read_toml(path, "scenario file")
    tables = data.get("scenarios")
    if not isinstance(tables, dict) or not tables:
        raise ConfigError(f"{path}: expected [scenarios.NAME] tables, found keys {sorted(data)}")
    return {name: scenario_from_table(name, t, f"{path}: ") for name, t in tables.items()}


def resolve_scenarios(names: Sequence[str] | None, extra: dict[str, Scenario] | None = None) -> list[Scenario]:
    """Scenarios by name, from the presets and ``extra`` (e.g. a file's)."""
    known = {**PRESETS, **(extra or {})}
    if names is None:
        return list(known.values())
    out = []
    for name in names:
        if name not in known:
            raise UnknownNameError(f"unknown scenario '{name}'{did_you_mean(name, known)}; known: {', '.join(known)}")
        out.append(known[name])
    return out
