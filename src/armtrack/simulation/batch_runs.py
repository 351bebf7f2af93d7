"""The arguments of :func:`armtrack.simulation.simulate_batch` resolved into N runs: the
references, the number of runs, the initial states, the gains (Λ1, K1, L_d) of the default pair
and the controller and observer of each run, every one checked with a message naming the run."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from armtrack.errors import ConfigError, ShapeError
from armtrack.gains import MDIAG, Gain, GainSet
from armtrack.parts.controllers import BacksteppingController, Controller
from armtrack.parts.observers import LinearVelocityObserver, Observer
from armtrack.robot import Robot
from armtrack.simulation.initial import InitialState, initial_state
from armtrack.trajectories import Trajectory

GainsArg = GainSet | Mapping[str, object] | tuple | Sequence[GainSet | tuple] | np.ndarray | None


@dataclass(frozen=True)
class Runs:
    """The N runs of a batch, resolved from the arguments: references, initial states, gains
    and the controller and observer of each run."""

    n: int
    trajs: list[Trajectory]
    states: list[InitialState]
    gain_sets: list[tuple[Gain, Gain, Gain]]
    ctrls: list[Controller]
    obss: list[Observer]

    @classmethod
    def build(cls, robot: Robot, discretization: str, trajectory, trajectories, q0s, v0s, q_hat0s, gains,
              controllers, observers, check: Callable[[int, int], None] | None = None) -> Runs:  # fmt: skip
        """The runs of these arguments (see :func:`~armtrack.simulation.simulate_batch`);
        ``check(n_runs, n_references)``, when given, is called once the batch's size is known and
        before its N runs are built (so a batch that cannot fit is refused by arithmetic)."""
        trajs = _trajectories(robot, trajectory, trajectories)
        if gains is not None and (controllers is not None or observers is not None):
            raise ConfigError("simulate_batch: give gains= or controllers=/observers=, not both")
        n = _batch_size(
            robot, q0s=q0s, v0s=v0s, q_hat0s=q_hat0s, gains=gains, trajectories=trajectories,
            controllers=_per_run(controllers), observers=_per_run(observers),
        )  # fmt: skip
        if check is not None:
            check(n, len(trajs))
        states = _initial_states(robot, n, q0s, v0s, q_hat0s)
        gain_sets = _gain_sets(robot, gains, n, [st.q for st in states])
        ctrls = _members(controllers, n, "controllers") or _controllers(robot, gain_sets, n)
        obss = _members(observers, n, "observers") or _observers(robot, gain_sets, n, discretization)
        return cls(n, trajs, states, gain_sets, ctrls, obss)


def _per_run(x: object) -> object:
    """A sequence of components counts as per-run (its length is N); one component does not."""
    return x if isinstance(x, (list, tuple)) else None


def _members(x: object, n: int, name: str) -> list | None:
    if x is None:
        return None
    members = list(x) if isinstance(x, (list, tuple)) else [x] * n
    for i, m in enumerate(members):
        want = Controller if name == "controllers" else Observer
        if not isinstance(m, want):
            raise ConfigError(f"simulate_batch: {name}[{i}] is a {type(m).__name__}, not an armtrack {want.__name__}")
    return members


def _controllers(robot: Robot, gain_sets, n: int) -> list[Controller]:
    """One BacksteppingController per distinct (Λ1, K1); runs with the same gains share it."""
    made: dict[tuple[int, int], Controller] = {}
    return [made.setdefault((id(g[0]), id(g[1])), BacksteppingController(robot, g[0], g[1])) for g in gain_sets]


def _observers(robot: Robot, gain_sets, n: int, discretization: str) -> list[Observer]:
    made: dict[int, Observer] = {}
    return [
        made.setdefault(id(g[2]), LinearVelocityObserver(robot, g[2], discretization=discretization)) for g in gain_sets
    ]


def _trajectories(robot: Robot, trajectory, trajectories) -> list[Trajectory]:
    if (trajectory is None) == (trajectories is None):
        raise ConfigError(
            "simulate_batch needs exactly one of trajectory (shared by all runs) and trajectories "
            "(one per run); got " + ("neither" if trajectory is None else "both")
        )
    trajs = [trajectory] if trajectories is None else list(trajectories)
    if not trajs:
        raise ConfigError("simulate_batch: trajectories is empty; give one trajectory per run")
    for i, tr in enumerate(trajs):
        if not isinstance(tr, Trajectory):
            raise ConfigError(f"simulate_batch: trajectory {i} is a {type(tr).__name__}, not an armtrack Trajectory")
        tr.check_size(robot.nv, f"robot '{robot.name}'")
    return trajs


def _length(x: object, name: str) -> int | None:
    if x is None or isinstance(x, (GainSet, Mapping)) or (name == "gains" and _one_triple(x)):
        return None
    try:
        return len(x)  # type: ignore[arg-type]
    except TypeError:
        hint = (
            "one GainSet for all runs, or one GainSet / (Lambda1, K1, L_d) per run"
            if name == "gains"
            else "an (N, n) array, one row per run"
        )
        raise ShapeError(f"simulate_batch: {name} must be {hint}; got {x!r}") from None


def _batch_size(robot: Robot, **per_run: object) -> int:
    lengths = {name: _length(value, name) for name, value in per_run.items()}
    sizes = {k: n for k, n in lengths.items() if n is not None}
    if not sizes:
        return 1
    if len(set(sizes.values())) > 1:
        raise ShapeError(
            "simulate_batch: the per-run arguments disagree on the number of runs: "
            + ", ".join(f"{k} has {n}" for k, n in sizes.items())
            + "; give each one entry per run"
        )
    n = next(iter(sizes.values()))
    if n < 1:
        raise ShapeError(f"simulate_batch: {next(iter(sizes))} is empty; give at least one run")
    return n


def _one_triple(x: object) -> bool:
    """A tuple ``(Lambda1, K1, L_d)`` of gains (not a sequence of per-run entries)."""
    return isinstance(x, tuple) and len(x) == 3 and not any(isinstance(g, (GainSet, tuple, Mapping)) for g in x)


def _gain_sets(robot: Robot, gains: GainsArg, n: int, q0s: Sequence[np.ndarray]) -> list[tuple[Gain, Gain, Gain]]:
    """``(Λ1, K1, L_d)`` of each of the n runs from ``gains`` (see :func:`simulate_batch`);
    runs with the same gains share the same objects."""

    def build(L1: Any, K1: Any, Ld: Any, i: int | None) -> tuple[Gain, Gain, Gain]:
        return _gain(robot, L1, "Lambda1", i, q0s), _gain(robot, K1, "K1", i, q0s), _gain(robot, Ld, "L_d", i, q0s)

    if gains is None:
        gains = GainSet()
    if isinstance(gains, Mapping):
        unknown = sorted(set(gains) - {"Lambda1", "K1", "L_d"})
        if unknown:
            raise ConfigError(f"simulate_batch: unknown gains {unknown}; the gains are Lambda1, K1, L_d")
        given: dict[str, Any] = dict(gains)  # each gain is checked by _gain, run by run
        gains = GainSet(**given)
    if isinstance(gains, tuple) and _one_triple(gains):
        gains = GainSet(*gains)
    if isinstance(gains, GainSet):
        if isinstance(gains.K1, str):  # "mdiag:s": K1 scaled by each run's own M(q0)
            return [build(gains.Lambda1, gains.K1, gains.L_d, i) for i in range(n)]
        return [build(gains.Lambda1, gains.K1, gains.L_d, None)] * n
    if isinstance(gains, np.ndarray):
        nv = robot.nv
        if gains.ndim not in (3, 4) or gains.shape[1] != 3 or gains.shape[2:] not in ((nv,), (nv, nv)):
            raise ShapeError(
                f"simulate_batch: a gains array must have shape (N, 3, {nv}) (diagonals of Λ1, K1, L_d) "
                f"or (N, 3, {nv}, {nv}); got {gains.shape}"
            )
        return [build(g[0], g[1], g[2], i) for i, g in enumerate(gains)]
    triples = [_triple_of(g, i) for i, g in enumerate(gains)]
    return [build(L1, K1, Ld, i) for i, (L1, K1, Ld) in enumerate(triples)]


def _triple_of(g: object, i: int) -> tuple[Any, Any, Any]:
    """Entry i of a per-run list of gains as ``(Lambda1, K1, L_d)``."""
    if isinstance(g, GainSet):
        return g.Lambda1, g.K1, g.L_d
    if isinstance(g, (tuple, list)) and len(g) == 3:
        return g[0], g[1], g[2]
    raise ConfigError(
        f"simulate_batch: gains[{i}] must be a GainSet or a (Lambda1, K1, L_d) triple, got {g!r}; for "
        "the same gains in every run pass one tuple (Lambda1, K1, L_d), a GainSet or a mapping"
    )


def _gain(robot: Robot, value: Any, name: str, i: int | None, q0s: Sequence[np.ndarray]) -> Gain:
    """One gain of run i (None: of every run) for ``robot``; K1 = ``"mdiag:s"`` is s·diag(M(q0))."""
    tag = "" if i is None else f"[{i}]"
    if isinstance(value, str) and value.strip().startswith(MDIAG):
        if name != "K1":
            raise ConfigError(f"simulate_batch: {name}{tag} = {value!r}: '{MDIAG}' applies to K1 only")
        try:
            scale = float(value.strip()[len(MDIAG) :])
        except ValueError:
            raise ConfigError(f"simulate_batch: K1{tag} = {value!r}: write 'mdiag:S' with S a number") from None
        q0 = q0s[0 if i is None else i]
        return Gain.of(np.diag(scale * np.diag(robot.mass_matrix(q0))), robot.nv, f"K1{tag}")
    return Gain.of(value, robot.nv, f"{name}{tag}")


def _rows(x: object, n: int, name: str) -> list[object]:
    if x is None:
        return [None] * n
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 2:
        raise ShapeError(f"simulate_batch: {name} must be an (N, n) array, one row per run; got shape {arr.shape}")
    return list(arr)


def _initial_states(robot: Robot, n: int, q0s, v0s, q_hat0s):
    rows = zip(_rows(q0s, n, "q0s"), _rows(v0s, n, "v0s"), _rows(q_hat0s, n, "q_hat0s"), strict=True)
    return [initial_state(robot, q0, v0, qh0, tag=f"s[{i}]") for i, (q0, v0, qh0) in enumerate(rows)]
