"""MJCF robot files held to the URDF's standard (issue 22, classes 1, 2, 5 and 12 for MJCF):
refused before any parser can crash or exhaust the machine, every number read as MuJoCo means
it or refused, every feature armtrack does not model refused, and the model checked against
the text after Pinocchio built it. MuJoCo itself (installed with the test extra) is the
reference for what the file means."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from armtrack import Robot
from armtrack.errors import ArmtrackError, DynamicsLintError, UnsupportedRobotError, URDFParseError
from armtrack.models.closed_form import PAPER_PARAMS, gravity
from armtrack.models.mjcf import compare_with_mujoco, paper_arm_mjcf
from armtrack.models.mjcf_policy import NOT_APPLICABLE, REFUSED_ELEMENTS, REFUSED_VALUES

ARM = """<mujoco model="arm">
  <compiler angle="radian" autolimits="true"/>
  OPTION
  DEFAULT
  <worldbody>
    <body name="b1" pos="0 0 0" BODY1>
      <joint name="j1" type="hinge" axis="1 0 0" JOINT1/>
      <inertial pos="0 0.25 0" mass="5" diaginertia="0.104 0.00104 0.104"/>
      <body name="b2" pos="0 0.5 0">
        <joint name="j2" type="hinge" axis="1 0 0" JOINT2/>
        <inertial pos="0 0.25 0" mass="5" diaginertia="0.104 0.00104 0.104"/>
      </body>
    </body>
  </worldbody>
  EXTRA
</mujoco>
"""


def _arm(tmp_path: Path, name: str = "arm.xml", **parts: str) -> Path:
    text = ARM
    for key in ("OPTION", "DEFAULT", "BODY1", "JOINT1", "JOINT2", "EXTRA"):
        text = text.replace(key, parts.get(key.lower(), ""))
    for old, new in parts.get("replace", {}).items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def pinocchio_calls(monkeypatch):
    """How often Pinocchio's MJCF parser was asked to read a file (the real parser, counted)."""
    calls: list[str] = []
    real = pin.buildModelFromMJCF

    def counted(*args, **kwargs):
        calls.append(str(args[0]))
        return real(*args, **kwargs)

    monkeypatch.setattr(pin, "buildModelFromMJCF", counted)
    return calls


def _chain(n: int) -> str:
    bodies = "".join(
        f'<body name="b{i}" pos="0 0 0.1"><joint name="j{i}" axis="0 1 0"/>'
        '<inertial pos="0 0 0.05" mass="1" diaginertia="0.01 0.01 0.01"/>'
        for i in range(n)
    )
    return f'<mujoco model="chain"><worldbody>{bodies}{"</body>" * n}</worldbody></mujoco>'


def _wide(n: int) -> str:
    kids = "".join(
        f'<body name="k{i}"><joint name="j{i}"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>'
        for i in range(n)
    )
    return f'<mujoco model="wide"><worldbody><body name="root">{kids}</body></worldbody></mujoco>'


NESTED = '<mujoco model="n"><worldbody/>' + "<default>" * 200_000 + "</default>" * 200_000 + "</mujoco>"


@pytest.mark.parametrize(
    ("content", "error", "match"),
    [
        # 200 000 nested elements: Pinocchio's parser dies of a stack overflow (SIGSEGV) from ~10 000
        (NESTED, URDFParseError, r"elements nested more than 250 levels deep \(line 1\); Pinocchio's MJCF parser"),
        # 500 nested bodies (68 kB): the parser's pin.Data alone takes 3.8 GB
        (_chain(500), URDFParseError, "nested more than 250 levels deep"),
        # 20 000 joints side by side (2 MB): nesting is shallow, the workspace would be 240 TB
        (_wide(20_000), UnsupportedRobotError, r"\(20000 joints\): a model with nv = 20000 joints needs about "
         r"240440\.0 GB per Pinocchio workspace .* before any joint can be locked"),
        (b"sparse 100 MiB", URDFParseError, r"is 100\.0 MiB; an MJCF file above 8 MiB is refused unread"),
        (b"sparse 9 MiB", URDFParseError, r"is 9\.0 MiB; an MJCF file above 8 MiB"),
        (b"\xff\xfe<mujoco/>", URDFParseError, r"not UTF-8 text \(byte 0 is b'\\xff'\)"),
        ('<!DOCTYPE m [<!ENTITY m "5">]><mujoco><worldbody/></mujoco>', URDFParseError, "has a <!DOCTYPE>"),
    ],
)  # fmt: skip
def test_files_that_would_crash_or_exhaust_the_parser_are_refused_before_it_runs(
    tmp_path, pinocchio_calls, content, error, match
):
    path = tmp_path / "hostile.xml"
    if isinstance(content, bytes) and content.startswith(b"sparse"):
        with path.open("wb") as fh:
            fh.truncate(int(content.split()[1]) * 2**20)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(error, match=match):
        Robot.from_mjcf(path)
    assert pinocchio_calls == []  # refused from the text: Pinocchio never saw it


def test_a_long_chain_within_the_limits_loads_and_matches_mujoco(tmp_path):
    pytest.importorskip("mujoco")
    path = tmp_path / "chain.xml"
    path.write_text(_chain(40))
    robot = Robot.from_mjcf(path)
    assert robot.nv == 40
    cmp = compare_with_mujoco(robot, path, states=5, seed=1)
    assert cmp.mass_matrix < 1e-10 * cmp.scale and cmp.bias < 1e-10 * cmp.scale


@pytest.mark.parametrize(
    ("parts", "error", "match", "mujoco_refuses"),
    [
        # numbers Pinocchio reads as arbitrary memory (measured: [-1, 0], [0, 6.95e-310], 1e-322, 2.2e243)
        ({"joint1": 'range="-1 nan"'}, URDFParseError, r"joint 'j1' has range='-1 nan': its range must be two "
         "numbers, each a plain finite decimal number", False),
        ({"joint1": 'range="-inf inf"'}, URDFParseError, r"joint 'j1' has range='-inf inf'", False),
        ({"default": '<default><joint range="-1 nan"/></default>'}, URDFParseError,
         r"the <joint> of <default class='main'> has range='-1 nan'", False),
        ({"joint1": 'range="-1"'}, URDFParseError, "its range must be two numbers", True),
        ({"replace": {'diaginertia="0.104 0.00104 0.104"/>\n      <body': 'diaginertia="nan 0.1 0.1"/>\n      <body'}},
         URDFParseError, r"the <inertial> of body 'b1' has diaginertia='nan 0.1 0.1'", True),
        ({"body1": 'quat="0 0 0 0"'}, URDFParseError, r"body 'b1' has quat=0 0 0 0, a zero .* \(MuJoCo refuses",
         True),
        ({"replace": {'"j2" type="hinge" axis="1 0 0"': '"j2" type="hinge" axis="0 0 0"'}}, URDFParseError,
         r"joint 'j2' has axis=0 0 0, a zero", True),
        # a NaN position is a position problem (it was reported as a mass problem)
        ({"replace": {'name="b2" pos="0 0.5 0"': 'name="b2" pos="0 nan 0"'}}, URDFParseError,
         r"body 'b2' has pos='0 nan 0': its position must be three numbers", False),
        ({"replace": {'name="b2" pos="0 0.5 0"': 'name="b2" pos="0,0.5,0"'}}, URDFParseError,
         "its position must be three numbers", True),
        # a negative mass with its value (it was reported as "0.0 kg")
        ({"replace": {'mass="5" diaginertia="0.104 0.00104 0.104"/>\n      <body':
                      'mass="-2" diaginertia="0.104 0.00104 0.104"/>\n      <body'}},
         DynamicsLintError, r"the <inertial> of body 'b1' has mass=-2: a negative mass \(-2\) is not physical", True),
        ({"joint1": 'damping="-1"'}, DynamicsLintError, r"joint 'j1' has damping=-1: a negative damping", False),
        ({"body1": 'quat="1 0 0 0" euler="0 0 1"'}, URDFParseError, r"several orientations \(quat, euler\)", True),
        ({"replace": {' diaginertia="0.104 0.00104 0.104"/>\n      <body': "/>\n      <body"}}, URDFParseError,
         r"the <inertial> of body 'b1' has neither diaginertia nor fullinertia \(Pinocchio would use the identity\)",
         True),
    ],
)  # fmt: skip
def test_numbers_pinocchio_would_misread_are_refused(tmp_path, monkeypatch, parts, error, match, mujoco_refuses):
    """Refused with the element, the attribute and the fix; where MuJoCo refuses the file too,
    that is checked against MuJoCo itself."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings (a NaN in the file) to MUJOCO_LOG.TXT here
    path = _arm(tmp_path, **parts)
    with pytest.raises(error, match=match):
        Robot.from_mjcf(path)
    if mujoco_refuses:
        mujoco = pytest.importorskip("mujoco")
        with pytest.raises(ValueError):
            mujoco.MjModel.from_xml_path(str(path))


@pytest.mark.parametrize(
    ("option", "scale"),
    [("", 1.0), ('<option gravity="0 0 0"/>', 0.0), ('<option gravity="0 0 -3.72"/>', 3.72 / 9.81),
     ('<option gravity="0 0 -9.81"><flag gravity="disable"/></option>', 0.0)],
)  # fmt: skip
def test_gravity_of_the_file_is_honoured(tmp_path, option, scale):
    """G(q) of the paper's arm (its closed form, independent of both parsers) scaled by the
    file's gravity; MuJoCo's bias forces agree (Pinocchio alone gave 49 N·m for gravity 0)."""
    path = _arm(tmp_path, option=option)
    robot = Robot.from_mjcf(path)
    rng = np.random.default_rng(22)
    for q in rng.uniform(-np.pi, np.pi, (10, 2)):
        np.testing.assert_allclose(robot.gravity(q), scale * gravity(q, PAPER_PARAMS), rtol=1e-12, atol=1e-12)
    pytest.importorskip("mujoco")
    cmp = compare_with_mujoco(robot, path, states=10, seed=5)
    assert cmp.mass_matrix < 1e-12 * cmp.scale and cmp.bias < 1e-12 * cmp.scale


LIMITS = [
    {"joint1": 'range="-1 1" limited="false"'},  # Pinocchio kept [-1, 1]
    {"joint1": 'range="-1 1" limited="true"', "joint2": 'range="-0.5 2"'},
    {"default": '<default><default class="c"><joint range="-0.5 0.5"/></default></default>',
     "joint1": 'class="c"'},
    {"default": '<default><default class="c"><joint range="-0.5 0.5" damping="3"/></default></default>',
     "body1": 'childclass="c"'},
    {"replace": {'angle="radian"': 'angle="degree"'}, "joint1": 'range="-90 45"'},
    {"joint1": 'actuatorfrcrange="-7 7"', "joint2": 'actuatorfrcrange="-3 3" actuatorfrclimited="false"'},
]  # fmt: skip


@pytest.mark.parametrize("parts", LIMITS)
def test_limits_are_read_as_mujoco_reads_them(tmp_path, parts):
    mujoco = pytest.importorskip("mujoco")
    path = _arm(tmp_path, **parts)
    robot = Robot.from_mjcf(path)
    mj = mujoco.MjModel.from_xml_path(str(path))
    for j, name in enumerate(robot.joint_names):
        k = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, name)
        lo, hi = mj.jnt_range[k] if mj.jnt_limited[k] else (-np.inf, np.inf)
        assert (robot.position_limits[0][j], robot.position_limits[1][j]) == pytest.approx((lo, hi), rel=1e-12)
        effort = mj.jnt_actfrcrange[k][1] if mj.jnt_actfrclimited[k] else np.inf
        assert robot.effort_limits[j] == pytest.approx(effort, rel=1e-12)
        assert robot.model.damping[j] == mj.dof_damping[mj.jnt_dofadr[k]]


def test_a_slide_range_is_in_metres_whatever_the_angle_unit(tmp_path):
    """Pinocchio converts a slide's range as an angle under angle="degree" (0.2 m became 3.5 mm)."""
    mujoco = pytest.importorskip("mujoco")
    path = tmp_path / "slide.xml"
    path.write_text(
        '<mujoco model="s"><compiler angle="degree"/><worldbody><body name="b"><joint name="j" type="slide" '
        'axis="1 0 0" range="0 0.2"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body></worldbody>'
        "</mujoco>"
    )
    robot = Robot.from_mjcf(path)
    assert robot.position_limits[1][0] == 0.2
    assert mujoco.MjModel.from_xml_path(str(path)).jnt_range[0][1] == 0.2


REFUSED = [
    ({"joint1": 'stiffness="10"'}, "joint 'j1' has stiffness='10'; joint springs are not in armtrack's model"),
    ({"joint1": 'ref="0.5"'}, "joint 'j1' has ref='0.5'; armtrack measures a joint from the pose written"),
    ({"body1": 'gravcomp="1"'}, "body 'b1' has gravcomp='1'; MuJoCo's gravity compensation forces"),
    ({"body1": 'mocap="true"'}, "a mocap body is moved by the simulator's user"),
    ({"option": '<option wind="1 0 0"/>'}, r"<option> has wind='1 0 0'; fluid forces"),
    ({"option": '<option density="1.2" viscosity="0"/>'}, r"<option> has density='1.2'; fluid forces"),
    ({"option": '<option><flag damper="disable"/></option>'}, r"<option><flag> has damper='disable'; remove the"),
    ({"replace": {'autolimits="true"': 'autolimits="true" settotalmass="3"'}}, "MuJoCo would rescale the masses"),
    ({"replace": {'autolimits="true"': 'autolimits="true" boundmass="0.1"'}}, "bound masses differently"),
    ({"extra": '<tendon><fixed name="t"><joint joint="j1" coef="1"/></fixed></tendon>'},
     r"<tendon> is not supported; tendons add forces"),
    ({"extra": "<extension/>"}, r"<extension> is not supported; plugins"),
    ({"replace": {'<body name="b2" pos="0 0.5 0">': '<frame><body name="b2" pos="0 0.5 0">', "</body>\n    </body>":
                  "</body></frame>\n    </body>"}}, r"body 'b1' has a <frame>; Pinocchio's parser does not read"),
    ({"extra": "<worldbody2/>"}, r"<mujoco> has an element <worldbody2>, which MJCF does not have \(did you mean"),
    ({"joint1": 'dampng="1"'}, r"joint 'j1' has an attribute dampng=\.\.\., which MuJoCo does not know for <joint> "
     r"\(did you mean 'damping'\?\); Pinocchio would ignore it"),
    ({"replace": {"</worldbody>": '<body name="c1"><joint name="k1"/><inertial pos="0 0 0" mass="1" '
                  'diaginertia="1 1 1"/></body></worldbody>'}}, r"several top-level bodies with joints \('b1', 'c1'"),
    ({"replace": {'<inertial pos="0 0.25 0" mass="5" diaginertia="0.104 0.00104 0.104"/>\n      <body':
                  '<geom type="box" size="0.05 0.25 0.05" pos="0 0.25 0" contype="0" conaffinity="0"/>\n      <body'}},
     "a geom with contype=0 and conaffinity=0, which Pinocchio leaves out of the inertia"),
    ({"replace": {'<inertial pos="0 0.25 0" mass="5" diaginertia="0.104 0.00104 0.104"/>\n      <body':
                  '<geom type="mesh" mesh="m"/>\n      <body'}}, "a mesh geom, which Pinocchio gives no inertia"),
]  # fmt: skip


@pytest.mark.parametrize(("parts", "match"), REFUSED)
def test_features_armtrack_does_not_model_are_refused(tmp_path, pinocchio_calls, parts, match):
    """Pinocchio's parser ignored each of these (or dropped a body); MuJoCo honours them. All are
    refused from the text, before Pinocchio reads the file."""
    with pytest.raises(ArmtrackError, match=match):
        Robot.from_mjcf(_arm(tmp_path, **parts))
    assert pinocchio_calls == []


def test_the_documented_lists_are_the_code_s(tmp_path):
    """docs/robot-files.rst lists every refused and not-applicable MJCF element and refused attribute."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "robot-files.rst").read_text(encoding="utf-8")
    for name in (*REFUSED_ELEMENTS, *NOT_APPLICABLE):
        assert f"``<{name}>``" in doc, name
    for tag, attr in REFUSED_VALUES:
        assert f"``{attr}``" in doc, (tag, attr)


def test_the_shipped_file_and_an_arm_with_defaults_still_load(tmp_path):
    robot = Robot.from_mjcf(paper_arm_mjcf())
    assert robot.nv == 2 and np.all(robot.effort_limits == 500.0)
    path = _arm(tmp_path, default='<default><joint damping="0.5" armature="0.01" frictionloss="0.2"/></default>')
    robot = Robot.from_mjcf(path)
    np.testing.assert_array_equal(robot.model.damping, [0.5, 0.5])
    np.testing.assert_array_equal(robot.model.friction, [0.2, 0.2])
