"""The names a user reaches for are importable from armtrack (issue 13, §4)."""

from __future__ import annotations

import numpy as np
import pytest

import armtrack
from armtrack import Robot
from armtrack.errors import ConfigError, UnknownNameError


@pytest.mark.parametrize(
    ("name", "module"),
    [
        ("DirtyDerivativeObserver", "armtrack.parts.observers.dirty_derivative"),
        ("ModelBasedObserver", "armtrack.parts.observers.model_based"),
        ("ComputedTorqueController", "armtrack.parts.controllers.computed_torque"),
        ("PDGravityController", "armtrack.parts.controllers.computed_torque"),
        ("TorqueLimited", "armtrack.parts.controllers.saturation"),
        ("Encoder", "armtrack.parts.sensors.encoder"),
        ("SampledLoopWarning", "armtrack.simulation.stability"),
    ],
)
def test_exported_from_the_package(name: str, module: str) -> None:
    obj = getattr(armtrack, name)
    assert obj.__module__ == module and name in armtrack.__all__


def test_from_example_knows_the_paper_arm() -> None:
    robot = Robot.from_example("paper_arm")
    rng = np.random.default_rng(1)
    q = rng.uniform(-1, 1, 2)
    np.testing.assert_array_equal(robot.mass_matrix(q), Robot.paper_arm().mass_matrix(q))
    with pytest.raises(ConfigError, match="paper_arm has only two joints"):
        Robot.from_example("paper_arm", locked_joints=["joint1"])
    with pytest.raises(UnknownNameError, match=r"unknown robot 'paper-arm' \(did you mean 'paper_arm'\?\); armtrack"):
        Robot.from_example("paper-arm")
