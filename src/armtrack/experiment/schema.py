"""What an experiment is: the :class:`Experiment` (robot, reference, parts, initial state,
settings), validated when it is built, the sections and keys of an experiment file, and the
gains' notation (``mdiag:s``, per-joint text).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from armtrack._validation import did_you_mean, integer, number
from armtrack.errors import ConfigError
from armtrack.gains import MDIAG, PAPER_K1, PAPER_LAMBDA1, PAPER_LD, Gain
from armtrack.io.formats import CSV_DT, jsonable, spacing, stride
from armtrack.models.examples import EXAMPLES
from armtrack.parts.build import SECTION_NAMES, Components
from armtrack.parts.observers.linear import DISCRETIZATIONS
from armtrack.robot import Robot
from armtrack.simulation import MODES, InitialState, SimulationResult, simulate
from armtrack.simulation._validate import check_size
from armtrack.trajectories import Trajectory
from armtrack.trajectories.spec import (
    check_limits,
    check_start_inside_limits,
    describe_trajectory,
    per_joint,
)

#: the robot name that loads the paper's two-link arm (the other names are example-robot-data's)
PAPER_ARM = "paper_arm"

#: robot names accepted by ``[robot] example`` and ``armtrack track --robot``
ROBOT_NAMES = (PAPER_ARM, *EXAMPLES)

#: gains of eqs. (14)–(15) and the paper's values (Section 5)
GAIN_NAMES = ("Lambda1", "K1", "L_d")
PAPER_GAINS: Mapping[str, float] = {"Lambda1": PAPER_LAMBDA1, "K1": PAPER_K1, "L_d": PAPER_LD}

#: the metrics are taken over t ≥ min(DEFAULT_SETTLE_TIME, t_final / 2) unless settle_time is given
DEFAULT_SETTLE_TIME = 5.0
DEFAULT_OUT_ROOT = Path("armtrack-out")
#: file formats of the figures ([output] format, --format)
FIGURE_FORMATS = ("png", "pdf", "svg")

#: sections of an experiment file and their keys ([trajectory] also takes its family's keys)
SECTIONS: Mapping[str, tuple[str, ...]] = {
    "robot": ("example", "urdf", "mjcf", "srdf", "package_dirs", "lock", "keep", "name"),
    "trajectory": ("family",),
    "gains": GAIN_NAMES,
    "initial_state": ("q0", "v0", "q_hat0"),
    "simulation": ("mode", "rate", "t_final", "settle_time", "discretization", "substeps"),
    "output": ("dir", "format"),
    **{name: () for name in SECTION_NAMES},  # their keys depend on the component: armtrack.parts.build
}

TOP_LEVEL_KEYS = ("description",)
GainValue = float | str | Sequence[float] | Sequence[Sequence[float]]
StateValue = str | float | Sequence[float]


@dataclass(frozen=True, eq=False)
class Experiment:
    """One closed-loop run: robot, reference, gains, initial state and simulation settings.

    Construction validates every field (see :meth:`__post_init__`); ``dataclasses.replace``
    validates again, so a shortened copy (``replace(exp, t_final=2.0)``) is checked too.

    Attributes:
        robot: the plant and the controller's model.
        trajectory: reference q_d(t) in joint coordinates, ``robot.nv`` of them (rad).
        gains: ``Lambda1`` (1/s), ``K1`` (N·m·s/rad), ``L_d`` (1/s), each a number (× I), a
            per-joint list or ``"a;b;…"`` text (diagonal), a matrix (list of lists), or for K1
            ``"mdiag:s"`` — K1 = s·diag(M(q0)) (s scalar or per joint). Missing ones take the
            paper's values Λ1 = 2, K1 = 30, L_d = 30.
        q0: initial configuration, as joint coordinates: ``"reference"`` (q_d(0), default),
            ``"neutral"`` (all zero), ``"offset:X"`` (q_d(0) + X, X per joint) or values.
        v0: initial velocity: ``"zero"`` (default), ``"reference"`` (q̇_d(0)) or values (rad/s).
        q_hat0: initial observer estimate: ``"q0"`` (default), ``"offset:X"`` (q0 + X), or as q0.
        mode: ``"continuous"`` or ``"sampled"`` (see :func:`armtrack.simulate`).
        rate: sampling rate in sampled mode (Hz); t_final ends on the nearest sample period. The
            CSV rows are 0.01 s apart when the period divides 0.01 s, else every m-th sample
            (m periods nearest to 0.01 s; :func:`armtrack.io.formats.stride`).
        t_final: duration (s).
        settle_time: the metrics cover t ≥ settle_time (s); default min(5, t_final / 2).
        discretization: the observer's discrete rule in sampled mode, ``"euler"`` or ``"exact"``.
        substeps: RK4 steps of the plant per sample in sampled mode (≥ 1; more for a stiff
            friction model, see :meth:`~armtrack.parts.plants.PinocchioPlant.check_step`).
        out_dir: output folder; default ``armtrack-out/<robot name>``.
        description: free text, copied to summary.json.
        figure_format: file format of the figures, ``"png"``, ``"pdf"`` or ``"svg"``.
        source: where the description came from (experiment file, ``"command line"``, …).
        trajectory_spec: the trajectory's family and keys as written, for summary.json.
        components: the tables of ``[controller]``, ``[observer]``, ``[plant]``, ``[sensor]``,
            ``[actuator]`` and ``[model]`` (:class:`~armtrack.parts.build.Components`).
        model: the controller's and observer's robot (``[model]``); default ``robot``.
        model_friction: a friction model the controller feeds forward on q̇_d
            (:class:`~armtrack.parts.controllers.FrictionCompensated`; ``[model] identified``); default none.
    """

    robot: Robot
    trajectory: Trajectory
    gains: Mapping[str, GainValue] = field(default_factory=dict)
    q0: StateValue = "reference"
    v0: StateValue = "zero"
    q_hat0: StateValue = "q0"
    mode: str = "continuous"
    rate: float = 1000.0
    t_final: float = 10.0
    settle_time: float | None = None
    discretization: str = "euler"
    substeps: int = 1
    out_dir: Path | None = None
    description: str = ""
    figure_format: str = "png"
    source: str = "python"
    trajectory_spec: Mapping[str, Any] = field(default_factory=dict)
    components: Components = field(default_factory=Components)
    model: Robot | None = None
    model_friction: Any = None

    def __post_init__(self) -> None:
        """Check everything a run needs, in the order a user would fix it.

        Raises:
            ConfigError: bad mode, rate, duration, settle time, initial state outside the
                joint limits, or a reference that leaves them anywhere on [0, t_final].
            TrajectoryError: the trajectory's size differs from the robot's.
            GainError / ConfigError: a gain of the wrong size or not positive definite.
        """
        self._check_timing()
        self._check_parts_and_names()
        self.trajectory.check_size(self.robot.nv, f"robot '{self.robot.name}'")
        state = self.initial_state()
        check_start_inside_limits(
            self.robot, self.robot.to_coordinates(state.q), "q0", "choose an initial state inside the limits"
        )
        check_limits(self.trajectory, self.robot, 0.0, self.t_final)
        self.parts()  # every component is built (and so checked) once here

    def _check_timing(self) -> None:
        """Mode, discretisation, t_final, rate (a whole number of periods per run), substeps, the
        run's size, settle_time; numbers normalised to floats."""
        if self.mode not in MODES:
            raise ConfigError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.figure_format not in FIGURE_FORMATS:
            raise ConfigError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}, got {self.figure_format!r}")
        if self.discretization not in DISCRETIZATIONS:
            raise ConfigError(
                f"discretization must be one of {', '.join(DISCRETIZATIONS)}, got {self.discretization!r}"
            )
        t_final = number(self.t_final, "t_final")
        if t_final <= 0:
            raise ConfigError(f"t_final must be a positive duration in s, got {t_final:g}")
        rate = number(self.rate, "rate")
        if rate <= 0:
            raise ConfigError(f"rate must be a positive frequency in Hz, got {rate:g}")
        if self.mode == "sampled" and not _whole(t_final * rate):
            t_final = _nearest_sample(t_final, rate)
        substeps = integer(self.substeps, "[simulation] substeps (CLI: --substeps)", minimum=1, whole_floats=False,
                           expected="a whole number of RK4 steps per sample ≥ 1")  # fmt: skip
        object.__setattr__(self, "t_final", t_final)
        object.__setattr__(self, "rate", rate)
        object.__setattr__(self, "substeps", substeps)
        check_size(self.robot, self.mode, t_final, rate, None)  # before any grid over [0, t_final]
        if self.settle_time is not None:
            settle = number(self.settle_time, "settle_time")
            if not 0 <= settle <= t_final:
                raise ConfigError(f"settle_time must lie in [0, t_final = {t_final:g}] s, got {settle:g}")
            object.__setattr__(self, "settle_time", settle)

    def _check_parts_and_names(self) -> None:
        """Components as a :class:`Components`, the model's joints, the [gains] names; copies of the mappings."""
        if not isinstance(self.components, Components):
            object.__setattr__(self, "components", Components(**dict(self.components)))
        if self.model is not None and self.model.joint_names != self.robot.joint_names:
            raise ConfigError(
                f"model: the controller's robot moves {list(self.model.joint_names)}, the plant "
                f"{list(self.robot.joint_names)}; give both the same joints"
            )
        unknown = [k for k in self.gains if k not in GAIN_NAMES]
        if unknown:
            raise ConfigError(
                f"unknown gain '{unknown[0]}'{did_you_mean(unknown[0], GAIN_NAMES)}; "
                f"valid gains: {', '.join(GAIN_NAMES)}"
            )
        object.__setattr__(self, "gains", dict(self.gains))
        object.__setattr__(self, "trajectory_spec", dict(self.trajectory_spec))
        if self.out_dir is not None:
            object.__setattr__(self, "out_dir", Path(self.out_dir))

    # ------------------------------------------------------------------ derived settings
    @property
    def output_dir(self) -> Path:
        """``out_dir``, or ``armtrack-out/<robot name>``."""
        return self.out_dir if self.out_dir is not None else DEFAULT_OUT_ROOT / self.robot.name

    @property
    def metrics_from(self) -> float:
        """Start (s) of the window of the metrics: ``settle_time`` or min(5, t_final / 2)."""
        return self.settle_time if self.settle_time is not None else min(DEFAULT_SETTLE_TIME, 0.5 * self.t_final)

    def initial_state(self) -> InitialState:
        """(q0 ``(nq,)``, q̇0 ``(nv,)``, q̂0 ``(nq,)``) resolved from :attr:`q0`, :attr:`v0`, :attr:`q_hat0`."""
        robot = self.robot
        theta_ref, v_ref, _ = self.trajectory.evaluate(0.0)
        theta0 = _coordinates(self.q0, robot, theta_ref, "q0", {"reference": theta_ref, "neutral": np.zeros(robot.nv)})
        named_v = {"zero": np.zeros(robot.nv), "reference": v_ref}
        v0 = _coordinates(self.v0, robot, None, "v0", named_v)
        named_hat = {"q0": theta0, "reference": theta_ref, "neutral": np.zeros(robot.nv)}
        theta_hat0 = _coordinates(self.q_hat0, robot, theta0, "q_hat0", named_hat)
        return InitialState(robot.to_configuration(theta0), v0, robot.to_configuration(theta_hat0))

    @property
    def controller_model(self) -> Robot:
        """The robot the controller and observer believe: ``model`` or the plant's ``robot``."""
        return self.robot if self.model is None else self.model

    def parts(self, *, friction_feedforward: bool = True) -> dict[str, Any]:
        """The built components: ``controller``, ``observer``, ``plant`` (without a ``[plant]``
        table the URDF's: damping and friction from its ``<dynamics>``, as ``type = "pinocchio"``),
        ``sensor`` and ``actuator`` (None when absent). With ``friction_feedforward=False`` the
        controller is left without ``model_friction`` (the drive adds that torque itself)."""
        comps, model = self.components, self.controller_model
        q0 = self.initial_state().q

        def gain(name: str, value: GainValue, mass_scaled: bool) -> Gain:
            return resolve_gain(name, value, model, q0, mass_scaled=mass_scaled)

        run = {"rate": self.rate, "discretization": self.discretization}  # for the parts that take them
        sensor, actuator = comps.build_sensor(self.robot), comps.build_actuator(self.robot)
        if self.mode == "continuous" and sensor is not None:
            raise ConfigError('[sensor] encoders are sampled: set [simulation] mode = "sampled"')
        if self.mode == "continuous" and actuator is not None and (actuator.delay or actuator.rate_limit is not None):
            raise ConfigError(
                '[actuator] a delay or rate limit acts per sample: set [simulation] mode = "sampled" '
                "(continuous mode models the saturation only)"
            )
        controller = comps.build_controller(model, self.gains, gain, run)
        if self.model_friction is not None and friction_feedforward:
            from armtrack.parts.controllers.feedforward import FrictionCompensated

            controller = FrictionCompensated(controller, self.model_friction)
        return {
            "controller": controller,
            "observer": comps.build_observer(model, self.gains, gain, run),
            "plant": comps.build_plant(self.robot, gain),
            "sensor": sensor,
            "actuator": actuator,
        }

    def given_gains(self) -> dict[str, GainValue]:
        """Λ1, K1, L_d as written: ``[gains]``, or ``[controller]``/``[observer]`` when they are the
        backstepping controller and the linear observer; the paper's values where none is given."""
        comps = self.components
        given = {k: self.gains.get(k, PAPER_GAINS[k]) for k in GAIN_NAMES}
        for role, kind, names in (("controller", "backstepping", ("Lambda1", "K1")), ("observer", "linear", ("L_d",))):
            if comps.type_of(role) == kind:
                given.update({k: v for k, v in comps.params(role).items() if k in names})
        return given

    def controller_gains(self) -> dict[str, Gain]:
        """Λ1, K1, L_d as validated :class:`Gain` matrices ``(nv, nv)``, as the backstepping controller
        and linear observer use them: K1 ``"mdiag:s"`` uses M(q0) of the controller's model."""
        q0 = self.initial_state().q
        return {
            name: resolve_gain(name, value, self.controller_model, q0) for name, value in self.given_gains().items()
        }

    def simulate(self, *, progress: bool = False) -> SimulationResult:
        """Run the closed loop (eqs. 1, 14, 15) and return its :class:`SimulationResult`."""
        parts = self.parts()
        state = self.initial_state()
        stages = {k: parts[k] for k in ("plant", "sensor", "actuator") if parts[k] is not None}
        return simulate(
            self.robot,
            self.trajectory,
            parts["controller"],
            parts["observer"],
            **stages,
            t_final=self.t_final,
            mode=self.mode,
            rate=self.rate,
            substeps=self.substeps,
            q0=state.q,
            v0=state.v,
            q_hat0=state.q_hat,
            progress=progress,
        )

    def settings(self) -> dict[str, Any]:
        """A JSON-ready description of the experiment, as written to summary.json."""
        robot, state, gains = self.robot, self.initial_state(), self.controller_gains()
        rate = self.rate if self.mode == "sampled" else None
        simulation: dict[str, Any] = {
            "mode": self.mode,
            "t_final": self.t_final,
            "settle_time": self.metrics_from,
            "csv_dt": spacing(CSV_DT, rate),  # the rows of trajectory.csv: CSV_DT, or m samples apart
            "csv_every_samples": stride(CSV_DT, rate),
        }
        if self.mode == "sampled":
            simulation.update(rate=self.rate, hold="zero-order", observer_discretization=self.discretization,
                              substeps=self.substeps)  # fmt: skip
        else:
            simulation.update(solver="DOP853", rtol=1e-10, atol=1e-10)
        return jsonable(
            {
                "description": self.description,
                "source": self.source,
                "robot": {
                    "name": robot.name,
                    "urdf": None if robot.urdf_path is None else str(robot.urdf_path),
                    "mjcf": None if robot.mjcf_path is None else str(robot.mjcf_path),
                    "package_dirs": [str(p) for p in robot.package_dirs],
                    "locked": robot.locked,
                    "joint_names": list(robot.joint_names),
                    "joint_types": list(robot.units.kinds),
                    "nq": robot.nq,
                    "nv": robot.nv,
                },
                "trajectory": {"spec": self.trajectory_spec, **describe_trajectory(self.trajectory)},
                "gains": {
                    "given": self.given_gains(),
                    **{k: g.to_list() for k, g in gains.items()},
                },
                "initial_state": {
                    "given": {"q0": self.q0, "v0": self.v0, "q_hat0": self.q_hat0},
                    "q0": robot.to_coordinates(state.q).tolist(),
                    "v0": state.v.tolist(),
                    "q_hat0": robot.to_coordinates(state.q_hat).tolist(),
                },
                "simulation": simulation,
                "components": self.components.describe(),
                "model": None if self.model is None else self.model.name,
                "model_friction": None if self.model_friction is None else self.model_friction.to_dict(),
            }
        )


def resolve_gain(name: str, value: GainValue, robot: Robot, q0: np.ndarray, *, mass_scaled: bool | None = None) -> Gain:
    """The gain matrix ``(nv, nv)`` that ``value`` describes for ``robot``.

    * a number s → s·I; a per-joint list or text ``"a;b;…"`` → diag(a, b, …);
    * a list of lists → that matrix;
    * ``"mdiag:s"`` (K1, or a part's gain declared ``Kind.MASS_GAIN``; ``mass_scaled``
      overrides) → K1 = s·diag(M_11(q0), …, M_nn(q0)), s a number or per joint.
      The product K1_jj / M_jj = s is then the same on every joint, which keeps light wrists
      (e.g. the Panda's, M_77 ≈ 0.007 kg·m²) stable in a sampled loop.

    Raises:
        ConfigError: ``mdiag`` on Λ1 or L_d, text that is not numbers, a wrong count.
        GainError: a matrix that is not symmetric positive definite of size nv.
    """
    where = f"gain {name}"
    if isinstance(value, str) and value.strip().startswith(MDIAG):
        if not (name == "K1" if mass_scaled is None else mass_scaled):
            raise ConfigError(
                f"{where}: '{MDIAG}' scales by the mass matrix and applies to K1 only (N·m·s/rad); "
                f"{name} is a rate in 1/s, give it a number or one value per joint"
            )
        scale = per_joint(value.strip()[len(MDIAG) :], robot, where)
        return Gain.of(np.diag(scale * np.diag(robot.mass_matrix(q0))), robot.nv, name)
    if isinstance(value, (list, tuple)) and value and all(isinstance(row, (list, tuple)) for row in value):
        rows = [[number(x, where) for x in row] for row in value]
        return Gain.of(rows, robot.nv, name)
    values = per_joint(value, robot, where)
    return Gain.of(values, robot.nv, name)


def _coordinates(
    value: StateValue, robot: Robot, base: np.ndarray | None, name: str, named: Mapping[str, np.ndarray]
) -> np.ndarray:
    """Joint coordinates ``(nv,)`` from a state value: a name of ``named``, ``"offset:X"``
    (``base + X``) or numbers."""
    if isinstance(value, str):
        text = value.strip()
        if text in named:
            return np.array(named[text], dtype=float)
        if text.startswith("offset:") and base is not None:
            return base + per_joint(text[len("offset:") :], robot, f"{name} offset")
        if not text[:1].isdigit() and text[:1] not in "-+.":
            forms = [*map(repr, named), *(["'offset:X'"] if base is not None else []), "joint values 'a;b;…'"]
            raise ConfigError(f"{name}: unknown value {value!r}; valid: {', '.join(forms)}")
    return per_joint(value, robot, name)


def _nearest_sample(t_final: float, rate: float) -> float:
    """t_final on the nearest sample period (s), noted in the log; refused when that moves it by
    more than 1 % (fewer than about 50 periods: the user should choose the duration)."""
    n = round(t_final * rate)
    if n < 1 or abs(n / rate - t_final) > 0.01 * t_final:
        raise ConfigError(
            f"t_final = {t_final:g} s is not a whole number of sample periods 1/{rate:g} s and the nearest "
            f"({max(n, 1) / rate:.6g} s) is more than 1 % away: choose t_final = k/{rate:g} s"
        )
    logging.getLogger(__name__).info("t_final = %g s ends on the nearest sample, %.9g s", t_final, n / rate)
    return n / rate


def _whole(x: float) -> bool:
    return abs(x - round(x)) <= 1e-9 * max(1.0, abs(x))


__all__ = [
    "DEFAULT_OUT_ROOT",
    "DEFAULT_SETTLE_TIME",
    "FIGURE_FORMATS",
    "GAIN_NAMES",
    "MDIAG",
    "PAPER_ARM",
    "PAPER_GAINS",
    "ROBOT_NAMES",
    "SECTIONS",
    "TOP_LEVEL_KEYS",
    "Experiment",
    "GainValue",
    "StateValue",
    "resolve_gain",
]
