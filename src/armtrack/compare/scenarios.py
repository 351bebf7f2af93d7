"""The plants, sensors and actuators a comparison runs every scheme on: named, documented presets.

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

A scenario file is TOML with one table per scenario, each key as in :class:`Scenario`::

    [scenarios.my_drive]
    description = "12-bit encoders, 2 samples of delay"
    rate = 1000.0
    encoder_bits = 12
    sensor_delay = 2
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path

from armtrack._validation import did_you_mean, integer, real
from armtrack.compare.robots import RobotCase
from armtrack.errors import ConfigError, UnknownNameError
from armtrack.io.toml import read_toml

MODES = ("continuous", "sampled")
#: the duration (s) of compare's shortest runs (the tuning runs of the built-in robot cases)
SHORTEST_RUN = min(f.default for f in fields(RobotCase) if f.name in ("t_final", "tuning_t_final"))


@dataclass(frozen=True)
class Scenario:
    """One loop setting (see the module table).

    Attributes:
        name: identifier (letters, digits, ``_``).
        description: one line for tables.
        mode: ``"continuous"`` or ``"sampled"``.
        rate: sampling rate (Hz) in sampled mode.
        encoder_bits: encoder resolution in bits per revolution (0: exact).
        noise_std: encoder noise σ (rad).
        sensor_delay, actuator_delay: delays in whole samples.
        friction: Coulomb level f_c,j as a fraction of joint j's effort limit (N·m per N·m).
        damping: viscous b_j as a fraction of joint j's effort limit, per rad/s.
        friction_velocity: v_s (rad/s) of the plant's smooth Coulomb law f_c tanh(q̇/v_s).
        mass_scale: the factors of the controller's model, cycled over the links
            (``(1.2, 0.8)``: +20 %, −20 %, +20 % …); ``(1.0,)``: the exact model.
        torque_limits: saturate the torque at the robot's effort limits.
        seed: seed of the encoder noise.
    """

    name: str
    description: str = ""
    mode: str = "sampled"
    rate: float = 1000.0
    encoder_bits: int = 0
    noise_std: float = 0.0
    sensor_delay: int = 0
    actuator_delay: int = 0
    friction: float = 0.0
    damping: float = 0.0
    friction_velocity: float = 0.05
    mass_scale: tuple[float, ...] = (1.0,)
    torque_limits: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        where = f"scenario '{self.name}'"
        if not (isinstance(self.name, str) and self.name.replace("_", "").isalnum()):
            raise ConfigError(f"{where}: a name is letters, digits and '_', got {self.name!r}")
        if self.mode not in MODES:
            raise ConfigError(f"{where}: mode must be one of {MODES}, got {self.mode!r}")
        _number(where, "rate", self.rate, minimum=0.0, strict=True)
        for key in ("encoder_bits", "sensor_delay", "actuator_delay", "seed"):
            integer(getattr(self, key), f"{where}: {key}", expected="a whole number ≥ 0", whole_floats=False)
        if self.encoder_bits > 32:
            raise ConfigError(f"{where}: encoder_bits must be ≤ 32, got {self.encoder_bits}")
        for key in ("noise_std", "friction", "damping"):
            _number(where, key, getattr(self, key), minimum=0.0)
        _number(where, "friction_velocity", self.friction_velocity, minimum=0.0, strict=True)
        scale = tuple(self.mass_scale) if isinstance(self.mass_scale, (list, tuple)) else (self.mass_scale,)
        if not scale:
            raise ConfigError(f"{where}: mass_scale needs at least one factor")
        for s in scale:
            _number(where, "mass_scale", s, minimum=0.0, strict=True)
        object.__setattr__(self, "mass_scale", tuple(float(s) for s in scale))
        if not isinstance(self.torque_limits, bool):
            raise ConfigError(f"{where}: torque_limits must be true or false, got {self.torque_limits!r}")
        if self.mode == "continuous" and (
            self.encoder_bits or self.noise_std or self.sensor_delay or self.actuator_delay
        ):
            raise ConfigError(f'{where}: encoders, noise and delays are sampled-loop effects; use mode = "sampled"')
        longest = round(SHORTEST_RUN * self.rate)  # a delayed sample must arrive within every run
        for key in ("sensor_delay", "actuator_delay"):
            if getattr(self, key) > longest:
                raise ConfigError(
                    f"{where}: {key} = {getattr(self, key)} samples ({getattr(self, key) / self.rate:.4g} s at "
                    f"{self.rate:g} Hz) is longer than compare's shortest runs ({SHORTEST_RUN:g} s, {longest} "
                    f"samples), whose delayed samples would never arrive: at most {longest} fit"
                )

    @property
    def sampled(self) -> bool:
        return self.mode == "sampled"

    @property
    def needs_plant_effects(self) -> bool:
        """Whether the plant differs from the rigid body (friction or damping)."""
        return bool(self.friction or self.damping)

    @property
    def needs_stages(self) -> bool:
        """Whether the loop needs the sensor/actuator stages beyond a plain encoder."""
        return bool(self.sensor_delay or self.actuator_delay or self.torque_limits)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["mass_scale"] = list(self.mass_scale)
        return d


def _number(where: str, key: str, value: object, *, minimum: float, strict: bool = False) -> None:
    real(value, f"{where}: {key}", minimum=minimum, strict=strict)


_SAMPLED = Scenario("sampled", "digital loop at 1 kHz, zero-order hold")
_FRICTION = dict(friction=0.02, damping=0.01)
_MISMATCH = dict(mass_scale=(1.2, 0.8))
_ENCODER = dict(encoder_bits=14, noise_std=1e-4)
_DELAY = dict(sensor_delay=1, actuator_delay=1)

#: the named presets, in the order of tables and figures
PRESETS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("ideal", "continuous time, exact q, rigid-body plant (the paper)", mode="continuous"),
        _SAMPLED,
        replace(_SAMPLED, name="encoder", description="1 kHz, 14-bit encoders + noise 1e-4 rad", **_ENCODER),
        replace(_SAMPLED, name="delay", description="1 kHz, 1 sample sensor + 1 sample actuator delay", **_DELAY),
        replace(_SAMPLED, name="friction", description="1 kHz, unmodelled viscous + Coulomb friction", **_FRICTION),
        replace(_SAMPLED, name="mismatch", description="1 kHz, model masses ±20 % (alternating per link)", **_MISMATCH),
        replace(
            _SAMPLED,
            name="torque_limits",
            description="1 kHz, torque saturated at the effort limits",
            torque_limits=True,
        ),
        replace(
            _SAMPLED,
            name="realistic",
            description="1 kHz, all of the above",
            torque_limits=True,
            **_ENCODER,
            **_DELAY,
            **_FRICTION,
            **_MISMATCH,
        ),
    )
}

KEYS = tuple(f.name for f in fields(Scenario) if f.name != "name")


def scenario_from_table(name: str, table: object, where: str = "") -> Scenario:
    """A :class:`Scenario` from a TOML table (keys as the dataclass fields)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}scenario '{name}' must be a table of keys, got {table!r}")
    for key in table:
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


def resolve_scenarios(names: object, extra: dict[str, Scenario] | None = None) -> list[Scenario]:
    """Scenarios by name, from the presets and ``extra`` (e.g. a file's)."""
    known = {**PRESETS, **(extra or {})}
    if names is None:
        return list(known.values())
    out = []
    for name in names:  # type: ignore[union-attr]
        if name not in known:
            raise UnknownNameError(f"unknown scenario '{name}'{did_you_mean(name, known)}; known: {', '.join(known)}")
        out.append(known[name])
    return out
