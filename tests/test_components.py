"""The registry of named components and the experiment file's part sections: every name
builds, every bad key, type or value is refused with the section named, and the command-line
options give the same experiment as the file."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from armtrack._validation import with_context
from armtrack.cli._component_args import add_component_arguments, component_tables, typed
from armtrack.errors import (
    ArmtrackError,
    ConfigError,
    DivergenceError,
    GainError,
    PartDeclarationError,
    ShapeError,
    UnknownNameError,
)
from armtrack.experiment import experiment_from_dict
from armtrack.parts.build import Components
from armtrack.parts.controllers import ComputedTorqueController, PDGravityController
from armtrack.parts.observers import DirtyDerivativeObserver, LinearVelocityObserver, ModelBasedObserver
from armtrack.parts.parameters import Kind, declare
from armtrack.parts.registry import ACTUATORS, CONTROLLERS, OBSERVERS, PLANTS, REGISTRIES, SENSORS, Registry

BASE = {
    "robot": {"example": "paper_arm"},
    "trajectory": {"family": "paper2"},
    "simulation": {"t_final": 1.0, "mode": "sampled"},
}


def _exp(**sections):
    return experiment_from_dict({**BASE, **sections})


# ---------------------------------------------------------------------- the registry
@pytest.mark.parametrize("registry", list(REGISTRIES.values()), ids=lambda r: r.role)
def test_every_registered_part_declares_its_parameters_and_kinds(registry: Registry) -> None:
    """``PARAMETERS`` is declared on the class itself (not inherited from the role's base) and
    names every keyword of the constructor (or ``from_parameters``) after ``robot``."""
    import inspect

    for name in registry.names:
        cls = registry.load(name)
        assert isinstance(cls, type)
        assert any("PARAMETERS" in vars(k) for k in cls.__mro__[:-1]), f"{name} declares no PARAMETERS"
        build = getattr(cls, "from_parameters", None)
        target = cls.__init__ if build is None else build
        skip = 2 if build is None else 1  # (self,) robot
        keywords = [p for p in list(inspect.signature(target).parameters)[skip:]]
        assert list(registry.declared(name)) == keywords
        assert all(isinstance(p.kind, Kind) for p in registry.declared(name).values())
        assert all(p.kind is not Kind.PYTHON for p in registry.parameters(name).values())


def test_the_kinds_are_the_declared_ones() -> None:
    assert list(CONTROLLERS.parameters("backstepping")) == ["Lambda1", "K1", "form"]  # not `coriolis`
    assert CONTROLLERS.declared("backstepping")["coriolis"].kind is Kind.PYTHON
    kinds = {k: p.kind for k, p in CONTROLLERS.parameters("backstepping").items()}
    assert kinds == {"Lambda1": Kind.GAIN, "K1": Kind.MASS_GAIN, "form": Kind.STR}  # only K1 takes "mdiag:s"
    assert list(OBSERVERS.parameters("linear")) == ["L_d", "discretization"]
    mujoco = PLANTS.parameters("mujoco")
    assert mujoco["contacts"].kind is Kind.BOOL and mujoco["check_states"].kind is Kind.INT
    assert mujoco["damping"].kind is Kind.PER_JOINT and mujoco["tolerance"].kind is Kind.NUMBER
    assert OBSERVERS.parameters("high_gain")["alpha"].kind is Kind.NUMBERS
    assert SENSORS.parameters("encoder")["bits"].kind is Kind.INT
    assert ACTUATORS.parameters("actuator")["limits"].kind is Kind.PER_JOINT_OR_NAME


class _Undeclared(DirtyDerivativeObserver):
    """A subclass with its own constructor that forgot to declare it."""

    def __init__(self, robot, bandwidth: float = 50.0, gain_scale: float = 1.0) -> None:
        super().__init__(robot, bandwidth * gain_scale)


class _NoDeclaration:
    def __init__(self, robot, bandwidth: float = 50.0) -> None:
        self.robot = robot


class _WrongKind(DirtyDerivativeObserver):
    PARAMETERS = {"bandwidth": "Gain"}  # noqa: RUF012 - a text, not a Kind: what the registry refuses


@pytest.mark.parametrize(
    ("cls", "match"),
    [
        ("_NoDeclaration", r"_NoDeclaration declares no PARAMETERS; .*declare\(bandwidth=Kind.GAIN\)"),
        ("_Undeclared", r"must name exactly the constructor's parameters after robot \['bandwidth', 'gain_scale'\]; "
                        r"undeclared: \['gain_scale'\]"),
        ("_WrongKind", r"_WrongKind.PARAMETERS has kinds that are not a Kind: \{'bandwidth': 'Gain'\}"),
    ],
)  # fmt: skip
def test_the_registry_refuses_a_part_that_does_not_declare_its_parameters(cls: str, match: str) -> None:
    registry = Registry("observer", {"mine": f"{__name__}:{cls}"})
    with pytest.raises(PartDeclarationError, match=match):
        registry.parameters("mine")
    with pytest.raises(TypeError):  # a programming error of the part, also a built-in TypeError
        registry.build("mine", _exp().robot, {}, gain=lambda n, v, m: v)


def test_a_kind_is_read_from_the_declaration_not_from_the_annotation() -> None:
    """An annotation that mentions no Gain (``object``) still reads as the declared gain kind."""

    class Plain(DirtyDerivativeObserver):
        PARAMETERS = declare(bandwidth=Kind.GAIN)

        def __init__(self, robot, bandwidth: object = 50.0) -> None:
            super().__init__(robot, bandwidth)

    import sys

    module = sys.modules[__name__]
    module.Plain = Plain  # type: ignore[attr-defined]
    try:
        registry = Registry("observer", {"plain": f"{__name__}:Plain"})
        seen = []
        obs = registry.build(
            "plain", _exp().robot, {"bandwidth": [40.0, 60.0]}, gain=lambda n, v, m: seen.append((n, m)) or v
        )
        assert seen == [("bandwidth", False)]  # handed to the gain reader, not mass-scalable
        np.testing.assert_array_equal(obs.bandwidth.matrix, np.diag([40.0, 60.0]))
    finally:
        del module.Plain  # type: ignore[attr-defined]


def test_a_new_component_is_one_line() -> None:
    registry = Registry(
        "observer", {"my_derivative": "armtrack.parts.observers.dirty_derivative:DirtyDerivativeObserver"}
    )
    robot = _exp().robot
    obs = registry.build("my_derivative", robot, {"bandwidth": 80.0}, gain=lambda n, v, m: v)
    assert isinstance(obs, DirtyDerivativeObserver)
    np.testing.assert_array_equal(obs.bandwidth.matrix, 80.0 * np.eye(2))


class _LimitError(ArmtrackError, ValueError):
    """An error whose constructor needs more than the message (as DivergenceError's does)."""

    def __init__(self, message: str, *, limit: float) -> None:
        super().__init__(message)
        self.limit = limit


class _StrictDerivative(DirtyDerivativeObserver):
    PARAMETERS = declare(bandwidth=Kind.GAIN)

    def __init__(self, robot, bandwidth: float = 50.0) -> None:
        if bandwidth > 60.0:
            raise _LimitError(f"bandwidth {bandwidth:g} rad/s is above 60 rad/s", limit=60.0)
        super().__init__(robot, bandwidth)


def test_an_error_with_required_arguments_is_raised_again_with_the_section_in_front() -> None:
    """Re-raising ``type(exc)(message)`` would fail for such a class (its ``limit`` is required);
    the error comes back whole: same class, same attributes, the section named first."""
    registry = Registry("observer", {"strict": f"{__name__}:_StrictDerivative"})
    robot = _exp().robot
    with pytest.raises(_LimitError, match=r"^\[observer\] \(strict\): bandwidth 80 rad/s is above 60 rad/s$") as info:
        registry.build("strict", robot, {"bandwidth": 80.0}, gain=lambda n, v, m: v)
    assert info.value.limit == 60.0
    assert isinstance(info.value.__cause__, _LimitError) and info.value.__cause__ is not info.value


def test_with_context_keeps_a_divergence_whole() -> None:
    partial = object()
    exc = DivergenceError("the state left its bound at t = 1.5 s", time=1.5, joint="joint2", partial=partial)
    with pytest.raises(TypeError):  # why the class itself cannot be called again with a message
        type(exc)(f"exp.toml: {exc}")
    again = with_context(exc, "exp.toml")
    assert type(again) is DivergenceError and str(again) == "exp.toml: the state left its bound at t = 1.5 s"
    assert (again.time, again.joint, again.partial) == (1.5, "joint2", partial)
    assert str(exc) == "the state left its bound at t = 1.5 s"  # the original is left as it was


def test_unknown_type_suggests_the_closest() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown controller 'backsteping' \(did you mean 'backstepping'\?\)"):
        _exp(controller={"type": "backsteping"})
    with pytest.raises(UnknownNameError, match="valid types: linear, dirty_derivative, model_based"):
        _exp(observer={"type": "kalmann"})
    with pytest.raises(UnknownNameError, match=r"unknown plant 'mujuco' \(did you mean 'mujoco'\?\)"):
        _exp(plant={"type": "mujuco"})


# ---------------------------------------------------------------------- sections build the parts
def test_controller_and_observer_by_name() -> None:
    parts = _exp(
        controller={"type": "computed_torque", "K_p": 100.0, "K_d": [20.0, 25.0]},
        observer={"type": "model_based", "L_p": 60.0},
    ).parts()
    ctrl, obs = parts["controller"], parts["observer"]
    assert isinstance(ctrl, ComputedTorqueController) and isinstance(obs, ModelBasedObserver)
    np.testing.assert_array_equal(ctrl.K_p.matrix, 100.0 * np.eye(2))
    np.testing.assert_array_equal(ctrl.K_d.matrix, np.diag([20.0, 25.0]))
    assert parts["plant"].is_ideal and parts["sensor"] is None and parts["actuator"] is None  # the paper's loop
    assert type(parts["plant"]).__name__ == "PinocchioPlant"  # the URDF's plant; the paper arm's has no <dynamics>
    assert isinstance(_exp(controller={"type": "pd_gravity"}).parts()["controller"], PDGravityController)


def test_the_gains_section_still_feeds_the_paper_parts() -> None:
    parts = _exp(gains={"Lambda1": 3.0, "L_d": 40.0}, simulation={**BASE["simulation"], "discretization": "exact"})
    ctrl, obs = parts.parts()["controller"], parts.parts()["observer"]
    np.testing.assert_array_equal(ctrl.Lambda1.matrix, 3.0 * np.eye(2))
    assert isinstance(obs, LinearVelocityObserver) and obs.discretization == "exact"
    np.testing.assert_array_equal(obs.L_d.matrix, 40.0 * np.eye(2))


def test_mdiag_and_the_model_section_use_the_controllers_model() -> None:
    exp = _exp(controller={"type": "backstepping", "K1": "mdiag:30"}, model={"inertia_scale": 1.2})
    q0 = exp.initial_state().q
    ctrl = exp.parts()["controller"]
    M = exp.robot.mass_matrix(q0)  # the plant's
    np.testing.assert_allclose(ctrl.robot.mass_matrix(q0), 1.2 * M, rtol=1e-12)
    np.testing.assert_allclose(ctrl.K1.matrix, 30.0 * 1.2 * np.diag(np.diag(M)), rtol=1e-12)


def test_model_section_with_a_second_robot_needs_the_same_joints(tmp_path) -> None:
    from armtrack.models import planar_arm

    exp = _exp(model={"example": "paper_arm"})
    assert exp.controller_model.joint_names == exp.robot.joint_names
    planar_arm(2, name="two_link_arm", masses=(6.0, 5.0), path=tmp_path / "heavier.urdf")  # a second URDF
    exp = experiment_from_dict({**BASE, "model": {"urdf": "heavier.urdf"}}, base_dir=tmp_path)  # relative to the file
    q = np.zeros(2)
    M, M_model = exp.robot.mass_matrix(q), exp.controller_model.mass_matrix(q)
    assert M_model[1, 1] == pytest.approx(M[1, 1]) and M_model[0, 0] > M[0, 0]  # only link 1 is heavier
    with pytest.raises(ConfigError, match=r"\[model\] the controller's robot moves .* the plant"):
        _exp(model={"example": "ur5"})
    with pytest.raises(ConfigError, match="inertia_scale scales the plant's robot; it cannot be combined"):
        _exp(model={"inertia_scale": 1.2, "example": "paper_arm"})


def test_plant_sensor_actuator_sections() -> None:
    parts = _exp(
        plant={"damping": [0.1, 0.2], "friction": 0.5, "armature": 0.01},
        sensor={"bits": 14, "noise": 1e-4, "delay": 1, "seed": 7},
        actuator={"limits": [50.0, 20.0], "rate_limit": 1e4, "delay": 2},
    ).parts()
    plant, sensor, actuator = parts["plant"], parts["sensor"], parts["actuator"]
    np.testing.assert_array_equal(plant.damping, [0.1, 0.2])
    np.testing.assert_array_equal(plant.friction, [0.5, 0.5])
    assert sensor.resolution == pytest.approx(2 * np.pi / 2**14) and sensor.delay == 1 and sensor.seed == 7
    assert sensor.noise_std == 1e-4
    assert actuator.limits == (50.0, 20.0) and actuator.delay == 2
    counts = _exp(sensor={"counts_per_rev": 4096}).parts()["sensor"]
    assert counts.resolution == pytest.approx(2 * np.pi / 4096)
    assert _exp(actuator={"limits": "none", "delay": 1}).parts()["actuator"].limits is None


def test_mujoco_plant_from_a_file() -> None:
    pytest.importorskip("mujoco")
    plant = _exp(plant={"type": "mujoco", "damping": 0.0, "friction": 0.0}).parts()["plant"]
    assert type(plant).__name__ == "MujocoPlant" and plant.consistency.mass_matrix < 1e-12


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("sections", "error", "match"),
    [
        (
            {"controller": {"type": "computed_torque", "Kp": 1.0}},
            ConfigError,
            r"unknown key 'Kp' \(did you mean 'K_p'\?\)",
        ),
        (
            {"observer": {"type": "linear", "discretization": 3}},
            ConfigError,
            r"\[observer\] \(linear\) discretization: expected a string",
        ),
        (
            {"observer": {"type": "linear", "discretization": "rk4"}},
            ConfigError,
            r"\[observer\] \(linear\): discretization must be one of",
        ),
        ({"controller": {"K1": -1.0}}, GainError, "positive definite"),
        ({"plant": {"damping": -1.0}}, ConfigError, r"\[plant\] \(pinocchio\).*damping"),
        ({"plant": {"damping": [0.1, 0.2, 0.3]}}, ShapeError, r"\[plant\] \(pinocchio\)"),
        ({"plant": {"dampin": 0.1}}, ConfigError, r"unknown key 'dampin' \(did you mean 'damping'\?\)"),
        ({"plant": {"disturbance": "big"}}, ConfigError, "cannot read 'big' as a number"),
        ({"sensor": {"bits": 0}}, ConfigError, r"\[sensor\] \(encoder\): bits must be a whole number ≥ 1"),
        ({"sensor": {"bits": 14, "resolution": 1e-3}}, ConfigError, "give one of bits, counts_per_rev or resolution"),
        ({"sensor": {"delay": 1.5}}, ConfigError, r"\[sensor\] \(encoder\) delay: expected a whole number, got float"),
        ({"sensor": {"bitz": 14}}, ConfigError, r"unknown key 'bitz' \(did you mean 'bits'\?\)"),
        ({"sensor": {"type": "camera"}}, UnknownNameError, "unknown sensor 'camera'; valid types: encoder"),
        ({"actuator": {"limits": "max"}}, ConfigError, "limits: expected 'urdf', 'none' or torques"),
        ({"actuator": {"delay": -1}}, ConfigError, r"\[actuator\] \(actuator\): delay must be a whole number ≥ 0"),
        ({"actuator": {"limits": [1.0, 2.0, 3.0]}}, ShapeError, r"\[actuator\] \(actuator\): Actuator limits"),
        ({"sensor": {"noise": [1e-4, 1e-4, 1e-4]}}, ShapeError, r"\[sensor\] \(encoder\): Encoder: noise_std has 3"),
        ({"model": {"inertia_scale": 0.0}}, ConfigError, r"\[model\] inertia_scale: .*> 0"),
        ({"model": {"scale": 1.2}}, ConfigError, r"unknown key 'scale'"),
        ({"controller": "backstepping"}, ConfigError, r"\[controller\] must be a table"),
        (
            {"controller": {"type": "computed_torque"}, "gains": {"K1": 30.0}},
            ConfigError,
            r"\[gains\] K1 is a gain of the backstepping",
        ),
        ({"controller": {"K1": 30.0}, "gains": {"K1": 30.0}}, ConfigError, r"gain K1 is given twice"),
    ],
)
def test_bad_sections_are_refused(sections, error, match) -> None:
    with pytest.raises(error, match=match):
        _exp(**sections)


def test_stages_need_the_sampled_loop() -> None:
    continuous = {"t_final": 1.0}
    with pytest.raises(ConfigError, match=r"\[sensor\] encoders are sampled"):
        experiment_from_dict({**BASE, "simulation": continuous, "sensor": {"bits": 12}})
    with pytest.raises(ConfigError, match=r"\[actuator\] a delay or rate limit acts per sample"):
        experiment_from_dict({**BASE, "simulation": continuous, "actuator": {"delay": 1}})
    saturated = experiment_from_dict({**BASE, "simulation": continuous, "actuator": {"limits": 50.0}})
    assert saturated.parts()["actuator"].limits == 50.0


def test_components_refuse_non_tables() -> None:
    with pytest.raises(ConfigError, match=r"\[sensor\] must be a table"):
        Components(sensor=[1, 2])


# ---------------------------------------------------------------------- command line
def _args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_component_arguments(parser)
    return parser.parse_args(argv)


def test_command_line_options_are_the_file_sections() -> None:
    argv = ["--plant", "mujoco:integrator=rk4", "--friction", "0.5", "--encoder-bits", "14", "--delay", "1"]
    argv += ["--torque-limits", "urdf", "--inertia-scale", "1.2", "--controller", "backstepping:K1=mdiag:30"]
    assert component_tables(_args(argv)) == {
        "controller": {"type": "backstepping", "K1": "mdiag:30"},
        "plant": {"type": "mujoco", "integrator": "rk4", "friction": 0.5},
        "sensor": {"bits": 14, "delay": 1},
        "actuator": {"limits": "urdf"},
        "model": {"inertia_scale": 1.2},
    }
    assert component_tables(_args(["--damping", "0.1;0.2"])) == {"plant": {"damping": [0.1, 0.2]}}
    stages = component_tables(_args(["--sensor", "encoder:bits=12", "--actuator", "actuator:delay=1", "--delay", "2"]))
    assert stages == {
        "sensor": {"type": "encoder", "bits": 12, "delay": 2},
        "actuator": {"type": "actuator", "delay": 1},
    }
    with pytest.raises(ConfigError, match=r"--damping: \[plant\] damping is also given in --plant"):
        component_tables(_args(["--plant", "pinocchio:damping=1", "--damping", "2"]))


def test_command_line_values_are_read_as_the_file_would_hold_them() -> None:
    assert typed("14") == 14 and typed("0.5") == 0.5 and typed("true") is True
    assert typed("1;2.5") == [1.0, 2.5] and typed("mdiag:30") == "mdiag:30" and typed("urdf") == "urdf"


def test_armtrack_track_runs_the_named_parts(tmp_path) -> None:
    pytest.importorskip("mujoco")
    import json

    from armtrack.cli import main

    out = tmp_path / "out"
    argv = ["track", "--robot", "paper_arm", "--trajectory", "paper2", "--mode", "sampled", "--t-final", "0.5"]
    argv += ["--plant", "mujoco", "--damping", "0.2", "--encoder-bits", "12", "--delay", "1"]
    argv += ["--torque-limits", "50", "--inertia-scale", "1.1", "--out", str(out)]
    assert main(argv) == 0
    settings = json.loads((out / "summary.json").read_text())["settings"]
    assert settings["components"]["plant"] == {"type": "mujoco", "damping": 0.2}
    assert settings["components"]["sensor"] == {"bits": 12, "delay": 1}
    assert settings["components"]["actuator"] == {"limits": 50}
    assert settings["model"].endswith("(inertia x[1.1, 1.1])")


def test_an_unknown_section_suggests_the_closest() -> None:
    with pytest.raises(ConfigError, match=r"unknown section \[plnat\] \(did you mean 'plant'\?\)"):
        experiment_from_dict({**BASE, "plnat": {"damping": 0.1}})


def test_a_part_gets_the_runs_rate_and_is_told_its_required_keys(tmp_path) -> None:
    """A component whose constructor takes ``rate`` receives the loop's; keys without a default are required."""
    module = tmp_path / "my_parts.py"
    module.write_text(
        "from armtrack.parts.observers.dirty_derivative import DirtyDerivativeObserver\n"
        "from armtrack.parts.parameters import Kind, declare\n"
        "class RateObserver(DirtyDerivativeObserver):\n"
        "    PARAMETERS = declare(variance=Kind.NUMBER, rate=Kind.NUMBER)\n"
        "    def __init__(self, robot, variance: float, rate: float = 0.0) -> None:\n"
        "        super().__init__(robot)\n"
        "        self.variance, self.rate = variance, rate\n"
    )
    import sys

    sys.path.insert(0, str(tmp_path))
    try:
        registry = Registry("observer", {"rated": "my_parts:RateObserver"})
        robot = _exp().robot
        obs = registry.build("rated", robot, {"variance": 1e-6}, gain=lambda n, v, m: v, extra={"rate": 500.0})
        assert obs.rate == 500.0 and obs.variance == 1e-6
        with pytest.raises(ConfigError, match=r"\[observer\] \(rated\): needs 'variance' \(no default\)"):
            registry.build("rated", robot, {}, gain=lambda n, v, m: v)
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("my_parts", None)
