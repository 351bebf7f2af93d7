"""What of MuJoCo's MJCF armtrack models, what it refuses, and what does not apply to it.

armtrack builds an MJCF robot with Pinocchio's MJCF parser, which reads part of the format
and ignores the rest without a word. Every element and attribute of a file is therefore put in
one of three classes (docs/toml.rst lists them for users):

* **honoured** — it enters armtrack's model: bodies (``pos`` and one orientation), inertials,
  hinge and slide joints (``axis``, ``pos``, ``range``/``limited``, ``actuatorfrcrange``/
  ``actuatorfrclimited``, ``damping``, ``armature``, ``frictionloss``), the geoms a body without
  ``<inertial>`` takes its inertia from, default classes and ``childclass``, ``<compiler>``
  ``angle``/``eulerseq``/``autolimits``/``inertiafromgeom``, ``<option gravity>`` and
  ``<flag gravity>``;
* **refused** (:data:`REFUSED_ELEMENTS`, :data:`REFUSED_VALUES`) — it would change the
  dynamics and armtrack does not model it (springs, gravity compensation, fluid forces, tendons,
  mocap bodies, joint reference positions, MuJoCo's mass rescaling …): refused with the reason
  and the fix unless it has its neutral value;
* **not applicable** (:data:`NOT_APPLICABLE`, :data:`NOT_APPLICABLE_ATTRIBUTES`) — it belongs to
  MuJoCo's simulator (timestep, solver, contacts), to actuators and sensors, or to rendering; it
  does not enter M(q), C(q, q̇), G(q), the limits or the friction of armtrack's model.

An element or attribute MuJoCo 4.2 does not know either (:data:`ATTRIBUTES`, its schema for the
elements armtrack reads) is refused, with the closest valid name: a typo such as ``dampng``
would otherwise be dropped by Pinocchio.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from pathlib import Path

from armtrack._validation import did_you_mean
from armtrack.errors import UnsupportedRobotError, URDFParseError
from armtrack.models.mjcf_values import Classes, bodies, check_numbers, resolve, worldbody

_POSE = "pos quat axisangle euler xyaxes zaxis"
#: the attributes MuJoCo 4.2 knows for the elements armtrack reads (``mujoco.mj_printSchema``)
ATTRIBUTES: dict[str, frozenset[str]] = {
    tag: frozenset(names.split())
    for tag, names in {
        "body": f"{_POSE} name childclass mocap gravcomp user fuse simple sleep",
        "inertial": f"{_POSE} mass diaginertia fullinertia",
        "joint": "name class type group pos axis springdamper limited actuatorfrclimited solreflimit solimplimit "
        "solreffriction solimpfriction stiffness range actuatorfrcrange actuatorgravcomp margin ref springref "
        "armature damping frictionloss user springyield",
        "geom": f"{_POSE} name class type contype conaffinity condim group priority size material rgba friction "
        "mass density shellinertia solmix solref solimp margin gap fromto hfield mesh fitscale fluidshape "
        "fluidcoef user adhesion castshadow surfacevel",
        "site": f"{_POSE} name class type group size material rgba fromto user mesh",
        "compiler": "autolimits boundmass boundinertia settotalmass balanceinertia strippath coordinate angle "
        "fitaabb eulerseq meshdir texturedir discardvisual usethread fusestatic inertiafromgeom "
        "inertiagrouprange saveinertial assetdir alignfree conflict passthrough savecanonical savecompiled",
        "option": "timestep impratio tolerance ls_tolerance noslip_tolerance ccd_tolerance sleep_tolerance gravity "
        "wind magnetic density viscosity o_margin o_solref o_solimp o_friction integrator cone jacobian solver "
        "iterations ls_iterations noslip_iterations ccd_iterations sdf_iterations sdf_initpoints "
        "actuatorgroupdisable fricmix solmix",
        "flag": "constraint equality frictionloss limit contact spring damper gravity clampctrl warmstart "
        "filterparent actuation refsafe sensor midphase eulerdamp autoreset override energy fwdinv invdiscrete "
        "multiccd island nativeccd sleep diagexact ipc primalnoslip speculative",
    }.items()
}

#: top-level elements armtrack reads
HONOURED_ELEMENTS = ("compiler", "option", "default", "worldbody", "asset", "equality")
#: top-level elements that do not enter armtrack's model, and why
NOT_APPLICABLE = {
    "actuator": "armtrack applies joint torques itself; torque limits come from the joints' actuatorfrcrange",
    "sensor": "armtrack measures joint positions itself",
    "contact": "armtrack's Pinocchio model has no contacts",
    "keyframe": "initial states come from the experiment, not from keyframes",
    "visual": "rendering only",
    "statistic": "rendering only",
    "size": "MuJoCo's memory sizes",
    "custom": "user data",
}
#: top-level elements armtrack refuses, and the fix
REFUSED_ELEMENTS = {
    "include": "merge the included files into one MJCF file",
    "tendon": "tendons add forces and couplings armtrack does not model: remove them",
    "deformable": "deformable bodies are not rigid-body dynamics: remove them",
    "extension": "plugins can add forces armtrack does not model: remove them",
}
#: elements inside a <body> (or <worldbody>) that armtrack refuses, and the fix
REFUSED_IN_BODY = {
    "freejoint": "armtrack controls fixed-base arms: remove it so that the base is welded to the world",
    "frame": "Pinocchio's parser does not read <frame>: move its bodies out and give them the frame's pose",
    "replicate": "Pinocchio's parser does not read <replicate>: write the bodies out",
    "composite": "write the bodies out",
    "flexcomp": "deformable bodies are not rigid-body dynamics: remove it",
    "attach": "Pinocchio's parser does not read <attach>: merge the model into this file",
    "plugin": "plugins can add forces armtrack does not model: remove it",
    "include": "merge the included file into this one",
}
BODY_CHILDREN = ("body", "joint", "inertial", "geom", "site", "camera", "light")


def _zero(text: str) -> bool:
    return all(float(x) == 0 for x in text.split())


def _is(*allowed: str) -> Callable[[str], bool]:
    return lambda text: text.strip() in allowed


_FLUID = "fluid forces (MuJoCo's density, viscosity and wind) are not in armtrack's model"
#: (element, attribute) → (whether the value is allowed, why another value is refused and the fix)
REFUSED_VALUES: dict[tuple[str, str], tuple[Callable[[str], bool], str]] = {
    ("body", "mocap"): (_is("false"), "a mocap body is moved by the simulator's user, not by joint torques"),
    ("body", "gravcomp"): (_zero, "MuJoCo's gravity compensation forces are not in armtrack's model (the "
                           "controller compensates gravity itself): remove gravcomp"),
    ("joint", "stiffness"): (_zero, "joint springs are not in armtrack's model: remove stiffness"),
    ("joint", "springdamper"): (_zero, "joint springs are not in armtrack's model: remove springdamper"),
    ("joint", "ref"): (_zero, "armtrack measures a joint from the pose written in the file, MuJoCo from ref (and "
                       "Pinocchio shifts the range by it): write the body's pose at ref and remove ref"),
    ("geom", "shellinertia"): (_is("false"), "Pinocchio computes solid inertias only: give the body an <inertial>"),
    ("compiler", "coordinate"): (_is("local"), "global coordinates are no longer MJCF: convert to local"),
    ("compiler", "balanceinertia"): (_is("false"), "MuJoCo would change the inertias, Pinocchio would not: fix "
                                     "the inertias in the file"),
    ("compiler", "settotalmass"): (lambda t: float(t) <= 0, "MuJoCo would rescale the masses, Pinocchio would "
                                   "not: write the masses in the file"),
    ("compiler", "fitaabb"): (_is("false"), "MuJoCo would refit geom sizes to meshes, Pinocchio would not"),
    ("compiler", "inertiagrouprange"): (lambda t: t.split() == ["0", "5"], "Pinocchio counts every geom group: "
                                        "give the bodies <inertial> elements instead"),
    ("compiler", "boundmass"): (_zero, "Pinocchio and MuJoCo bound masses differently: write the masses"),
    ("compiler", "boundinertia"): (_zero, "Pinocchio and MuJoCo bound inertias differently: write the inertias"),
    ("option", "density"): (_zero, _FLUID),
    ("option", "viscosity"): (_zero, _FLUID),
    ("option", "wind"): (_zero, _FLUID),
    ("flag", "damper"): (_is("enable"), "remove the flag and set the joints' damping to 0 instead"),
    ("flag", "frictionloss"): (_is("enable"), "remove the flag and set the joints' frictionloss to 0 instead"),
    ("flag", "gravity"): (_is("enable", "disable"), 'write gravity="enable" or "disable"'),
}  # fmt: skip
#: attributes of the elements armtrack reads that do not enter its model (MuJoCo's solver, contacts, rendering)
NOT_APPLICABLE_ATTRIBUTES = {
    tag: ATTRIBUTES[tag] - frozenset(names.split()) - {a for t, a in REFUSED_VALUES if t == tag}
    for tag, names in {
        "body": f"{_POSE} name childclass",
        "inertial": f"{_POSE} mass diaginertia fullinertia",
        "joint": "name class type pos axis limited actuatorfrclimited range actuatorfrcrange armature damping "
        "frictionloss springref",
        "geom": f"{_POSE} name class type contype conaffinity group size mass density fromto mesh",
        "compiler": "autolimits angle eulerseq inertiafromgeom",
        "option": "gravity",
        "flag": "gravity",
    }.items()
}


def elements(root: ET.Element, path: Path) -> Iterator[tuple[ET.Element, str, str]]:
    """``(element, tag, where)`` of every element whose attributes armtrack checks: compiler,
    option and its flags, the joints, geoms and sites of default classes, and every body,
    inertial, joint, geom and site of the worldbody (``where`` names it for messages)."""
    for tag in ("compiler", "option"):
        for el in root.findall(tag):
            yield el, tag, f"<{tag}>"
    for flag in root.findall("option/flag"):
        yield flag, "flag", "<option><flag>"
    for default in root.iter("default"):
        cls = default.get("class", "main")
        for child in default:
            if child.tag in ("joint", "geom", "site"):
                yield child, child.tag, f"the <{child.tag}> of <default class='{cls}'>"
    stack = [(worldbody(root, path), "the worldbody")]
    while stack:
        parent, owner = stack.pop()
        for k, el in enumerate(parent, start=1):
            if el.tag in REFUSED_IN_BODY:
                raise UnsupportedRobotError(f"{path}: {owner} has a <{el.tag}>; {REFUSED_IN_BODY[el.tag]}")
            if el.tag not in BODY_CHILDREN:
                raise URDFParseError(
                    f"{path}: {owner} has an element <{el.tag}>, which MJCF does not allow there"
                    f"{did_you_mean(el.tag, BODY_CHILDREN)}; allowed: {', '.join(BODY_CHILDREN)}"
                )
            if parent.tag == "worldbody" and el.tag in ("joint", "inertial"):
                raise URDFParseError(f"{path}: the worldbody has a <{el.tag}>; it belongs inside a <body>")
            name = el.get("name")
            where = f"{el.tag} '{name}'" if name else f"<{el.tag}> number {k} of {owner}"
            if el.tag == "inertial":
                where = f"the <inertial> of {owner}"
            if el.tag == "body":
                stack.append((el, where))
            if el.tag in ATTRIBUTES:
                yield el, el.tag, where


def check_top_level(root: ET.Element, path: Path) -> None:
    """Refuse the top-level elements armtrack does not model and the ones MJCF does not have."""
    known = (*HONOURED_ELEMENTS, *NOT_APPLICABLE, *REFUSED_ELEMENTS)
    for el in root:
        if el.tag in REFUSED_ELEMENTS:
            raise UnsupportedRobotError(f"{path}: <{el.tag}> is not supported; {REFUSED_ELEMENTS[el.tag]}")
        if el.tag not in known:
            raise URDFParseError(
                f"{path}: <mujoco> has an element <{el.tag}>, which MJCF does not have{did_you_mean(el.tag, known)}"
            )


def check_element(el: ET.Element, tag: str, where: str, path: Path) -> None:
    """Every attribute of ``el`` known to MuJoCo, well-formed and not one armtrack refuses."""
    known = ATTRIBUTES[tag]
    for attr in el.attrib:
        if attr not in known:
            raise URDFParseError(
                f"{path}: {where} has an attribute {attr}=..., which MuJoCo does not know for <{tag}>"
                f"{did_you_mean(attr, known)}; Pinocchio would ignore it: fix or remove it"
            )
    check_numbers(el, tag, where, path)
    for attr, text in el.attrib.items():
        rule = REFUSED_VALUES.get((tag, attr))
        if rule is not None and not rule[0](text):
            raise UnsupportedRobotError(f"{path}: {where} has {attr}={text!r}; {rule[1]}")


def check_policy(root: ET.Element, path: Path) -> None:
    """Refuse what armtrack does not model (module docstring); the numbers checked on the way."""
    check_top_level(root, path)
    for el, tag, where in elements(root, path):
        check_element(el, tag, where, path)
        if tag == "inertial":
            _check_inertial(el, where, path)


def _check_inertial(el: ET.Element, where: str, path: Path) -> None:
    given = [a for a in ("diaginertia", "fullinertia") if a in el.attrib]
    if "mass" not in el.attrib or len(given) != 1:
        problem = (
            "has no mass" if "mass" not in el.attrib
            else "has neither diaginertia nor fullinertia (Pinocchio would use the identity)" if not given
            else "has both diaginertia and fullinertia"
        )  # fmt: skip
        raise URDFParseError(
            f"{path}: {where} {problem}; give its mass (kg) and one of diaginertia or fullinertia (kg·m²), as "
            "MuJoCo requires"
        )


#: geom types whose inertia Pinocchio does not compute as MuJoCo does (a mesh gets none)
_NO_PINOCCHIO_INERTIA = ("mesh", "sdf")


def check_geom_inertia(root: ET.Element, classes: Classes, path: Path) -> None:
    """A moving body that takes its inertia from its geoms (no ``<inertial>`` and
    ``inertiafromgeom`` auto, or ``inertiafromgeom="true"``) must have only geoms whose inertia
    Pinocchio computes as MuJoCo does: no mesh, and none with ``contype="0" conaffinity="0"``
    (Pinocchio leaves those out as visual-only, MuJoCo counts them). With
    ``inertiafromgeom="false"`` every body needs an ``<inertial>`` (Pinocchio stops otherwise)."""
    mode = next((c.get("inertiafromgeom") for c in root.findall("compiler") if c.get("inertiafromgeom")), "auto")
    for info in bodies(root, classes, path):
        body, name = info.element, info.element.get("name", "?")
        has_inertial = body.find("inertial") is not None
        if mode == "false" and not has_inertial:
            raise URDFParseError(
                f"{path}: body '{name}' has no <inertial> and the compiler's inertiafromgeom is false; give it one"
            )
        moving = bool(info.joints) or info.moved_by is not None
        if not moving or (has_inertial and mode != "true"):
            continue
        for geom in body.findall("geom"):
            g = resolve(geom, "geom", info.childclass, classes, path)
            kind = g.get("type", "sphere")
            visual = g.get("contype", "1").strip() == "0" and g.get("conaffinity", "1").strip() == "0"
            if kind in _NO_PINOCCHIO_INERTIA or visual:
                why = (f"a {kind} geom, which Pinocchio gives no inertia" if kind in _NO_PINOCCHIO_INERTIA
                       else "a geom with contype=0 and conaffinity=0, which Pinocchio leaves out of the inertia "
                       "(as visual only) while MuJoCo counts it")  # fmt: skip
                raise UnsupportedRobotError(
                    f"{path}: body '{name}' takes its mass and inertia from its geoms and has {why}; the two would "
                    "differ: give the body an <inertial> with its mass and inertia"
                )


def check_one_arm(root: ET.Element, path: Path) -> None:
    """Pinocchio's parser reads only the first ``<body>`` of the worldbody: the others must not move."""
    top = worldbody(root, path).findall("body")
    for other in top[1:]:
        joints = [j.get("name") or "?" for j in other.iter("joint")]
        if joints or other.find(".//freejoint") is not None:
            raise UnsupportedRobotError(
                f"{path}: the worldbody has several top-level bodies with joints ('{top[0].get('name')}', "
                f"'{other.get('name')}' with joints {joints}); Pinocchio's parser reads only the first, so the "
                "others would be dropped. armtrack models one arm: remove the others, or hang them below one body"
            )


__all__ = [
    "ATTRIBUTES",
    "HONOURED_ELEMENTS",
    "NOT_APPLICABLE",
    "NOT_APPLICABLE_ATTRIBUTES",
    "REFUSED_ELEMENTS",
    "REFUSED_IN_BODY",
    "REFUSED_VALUES",
    "check_element",
    "check_geom_inertia",
    "check_one_arm",
    "check_policy",
    "check_top_level",
    "elements",
]
