"""The robots most tests share, loaded once per test session.

``Robot`` methods return fresh arrays and never change the model, so one instance can serve
every test; a test that needs a modified robot builds its own (``with_scaled_inertia`` returns
a copy).
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from armtrack import Robot

#: the Panda's finger joints, locked in every Panda test (the arm's 7 joints remain)
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")

#: an arm with a prismatic joint: a revolute shoulder about the vertical axis carrying a
#: horizontal slide of travel [0, 0.45] m (neither joint is loaded by gravity)
SLIDE_ARM = """<?xml version="1.0"?>
<robot name="slide_arm">
  <link name="base"/>
  <link name="boom">
    <inertial><origin xyz="0.2 0 0"/><mass value="2.0"/>
      <inertia ixx="0.01" iyy="0.05" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="carriage">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/>
      <inertia ixx="0.002" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="boom"/><axis xyz="0 0 1"/>
    <limit effort="50" velocity="2" lower="-2.9" upper="2.9"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="boom"/><child link="carriage"/><origin xyz="0.1 0 0"/><axis xyz="1 0 0"/>
    <limit effort="200" velocity="0.5" lower="0" upper="0.45"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="session")
def slide_arm_urdf(tmp_path_factory) -> Path:
    """:data:`SLIDE_ARM` written to a file."""
    path = tmp_path_factory.mktemp("slide") / "slide_arm.urdf"
    path.write_text(SLIDE_ARM)
    return path


@pytest.fixture(scope="session")
def paper() -> Robot:
    """The paper's two-link arm (Table 1), joints limited to [−π, π], reference posture 0."""
    return Robot.paper_arm()


@pytest.fixture(scope="session")
def panda() -> Robot:
    """Franka Panda, fingers locked at 0: 7 revolute joints."""
    return Robot.from_example("panda", locked_joints=list(PANDA_FINGERS))


@pytest.fixture(scope="session")
def kinova() -> Robot:
    """Kinova Jaco2: 3 continuous + 3 revolute joints (nq = 9, nv = 6)."""
    return Robot.from_example("kinova")


@pytest.fixture(autouse=True)
def _scheduling_restored():
    """Every test leaves the worker's scheduling policy as it found it.

    libfranka raises the thread that runs its control loop to ``SCHED_FIFO`` priority 99 where it
    is allowed to (as root, even with ``RealtimeConfig.Ignore``), and an in-process
    ``armtrack drive --franka-sim`` runs that loop in the calling thread: without this, every later
    test of that worker, and every process it starts (a study's pool, a CLI subprocess), would run
    at real-time priority and starve the other worker and the machine."""
    if not sys.platform.startswith("linux"):
        yield
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    yield
    if (os.sched_getscheduler(0), os.sched_getparam(0)) != (policy, param):
        os.sched_setscheduler(0, policy, param)


def _snapshot(root: Path) -> dict[str, str]:
    """Every entry under ``root``: a file's SHA-256, a link's target, ``"dir"`` for a folder."""
    tree: dict[str, str] = {}
    for path in sorted(root.rglob("*")):
        if path.is_symlink():
            tree[str(path)] = "-> " + os.readlink(path)
        elif path.is_dir():
            tree[str(path)] = "dir"
        else:
            tree[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
    return tree


@pytest.fixture
def snapshot() -> Callable[[Path], dict[str, str]]:
    """``snapshot(folder)``: names and bytes of everything under a folder, to show that a
    refused command created, changed or removed nothing there (compare two snapshots)."""
    return _snapshot
