"""The loop's parts as ``armtrack track`` options, turned into the sections of an experiment
file (``[controller]``, ``[observer]``, ``[plant]``, ``[sensor]``, ``[actuator]``, ``[model]``;
see :mod:`armtrack.parts.build`). Each option is one key of a section, checked there."""

from __future__ import annotations

import argparse
from typing import Any

from armtrack.errors import ConfigError
from armtrack.parts.registry import ACTUATORS, CONTROLLERS, OBSERVERS, PLANTS, SENSORS
from armtrack.trajectories.spec import split_spec

COMPONENT_HELP = f"""\
loop parts (each as TYPE[:key=value,...]; a value 'a;b;...' is one per joint):
  --controller  {" | ".join(CONTROLLERS.names)}   (default backstepping, the gains of --gains)
  --observer    {" | ".join(OBSERVERS.names)}   (default linear)
  --plant       {" | ".join(PLANTS.names)}   (default pinocchio: the arm the URDF describes,
                its <dynamics damping friction> simulated unless given; ideal: the rigid body alone)
  --sensor      {" | ".join(SENSORS.names)}   (default; its keys also as --encoder-bits, --delay, …)
  --actuator    {" | ".join(ACTUATORS.names)}   (default; its keys also as --torque-limits, …)
  e.g. --controller computed_torque:K_p=100,K_d=20 --observer dirty_derivative:bandwidth=50
       --plant mujoco --friction 0.5 --encoder-bits 14 --delay 1 --torque-limits urdf
sensor and actuator act in the sampled loop (--mode sampled). Units are those of a revolute
joint; for a prismatic joint read N·s/m, N, kg, m, N/s (the values in parentheses). An encoder
of N bits (or counts) resolves 2π/2^N rad on a revolute joint and travel/2^N m on a
prismatic one (travel = upper − lower limit of the URDF); --encoder-noise is rad (m)."""

#: option → (section, key); the value is read as in an experiment file
FLAGS: dict[str, tuple[str, str, str, str]] = {
    # dest: (section, key, metavar, help)
    "damping": ("plant", "damping", "B", "plant viscous damping, N·m·s/rad (N·s/m; one or 'a;b;...')"),
    "friction": ("plant", "friction", "FC", "plant Coulomb friction, N·m (N; one or per joint)"),
    "armature": ("plant", "armature", "IA", "plant rotor inertia, kg·m² (kg; one or per joint)"),
    "encoder_bits": ("sensor", "bits", "N", "encoder resolution, bits per revolution (over the travel: prismatic)"),
    "counts_per_rev": ("sensor", "counts_per_rev", "N", "encoder resolution, counts per revolution (or travel)"),
    "encoder_noise": ("sensor", "noise", "STD", "encoder noise standard deviation, rad (m)"),
    "delay": ("sensor", "delay", "K", "measurement delay, samples"),
    "sensor_seed": ("sensor", "seed", "SEED", "seed of the encoder noise (0)"),
    "torque_limits": ("actuator", "limits", "TAU", "saturation: 'urdf', 'none' or N·m (N; one or per joint)"),
    "rate_limit": ("actuator", "rate_limit", "RHO", "torque-rate limit, N·m/s (N/s)"),
    "actuator_delay": ("actuator", "delay", "K", "command delay, samples"),
    "inertia_scale": ("model", "inertia_scale", "S", "controller's model = plant with masses × S (e.g. 1.2)"),
    "model": ("model", "identified", "DIR", "controller's model = an identification folder (armtrack identify)"),
}


def add_component_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--controller``, ``--observer``, ``--plant`` and the options of :data:`FLAGS`."""
    group = parser.add_argument_group("loop parts (see below)")
    group.add_argument("--controller", metavar="SPEC", help="controller TYPE[:key=value,...]")
    group.add_argument("--observer", metavar="SPEC", help="velocity observer TYPE[:key=value,...]")
    group.add_argument("--plant", metavar="SPEC", help="plant TYPE[:key=value,...]")
    group.add_argument("--sensor", metavar="SPEC", help="sensor stage TYPE[:key=value,...] (default encoder)")
    group.add_argument("--actuator", metavar="SPEC", help="actuator stage TYPE[:key=value,...] (default actuator)")
    for dest, (_, _, metavar, text) in FLAGS.items():
        group.add_argument("--" + dest.replace("_", "-"), dest=dest, metavar=metavar, help=text)


def component_tables(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """The experiment-file sections the options describe (only those given)."""
    tables: dict[str, dict[str, Any]] = {}
    for role in ("controller", "observer", "plant", "sensor", "actuator"):
        spec = getattr(args, role, None)
        if spec is not None:
            tables[role] = part_table(spec)
    for dest, (section, key, _, _) in FLAGS.items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        table = tables.setdefault(section, {})
        if key in table:
            raise ConfigError(f"--{dest.replace('_', '-')}: [{section}] {key} is also given in --{section}; keep one")
        table[key] = value if key == "identified" else typed(value)
    return tables


def part_table(spec: str) -> dict[str, Any]:
    """A part's table from ``TYPE[:key=value,...]`` (values as :func:`typed` reads them)."""
    kind, params = split_spec(spec)
    return {"type": kind, **{k: typed(v) for k, v in params.items()}}


def plant_table(spec: str) -> dict[str, Any]:
    """``--plant TYPE[:key=value,...]`` as a ``[plant]`` table, its type and keys checked."""
    table = part_table(spec)
    PLANTS.check(PLANTS.check_name(table["type"]), {k: v for k, v in table.items() if k != "type"}, required=False)
    return table


def typed(text: str) -> Any:
    """A command-line value as the experiment file would hold it: an integer, a number, a
    boolean, a per-joint list (``"a;b;c"``), or the text itself."""
    text = text.strip()
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    if ";" in text:
        items = [typed(s) for s in text.split(";")]
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in items):
            return [float(x) for x in items]
    return text
