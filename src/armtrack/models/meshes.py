"""Where a URDF's meshes may be read from, decided before any mesh file is opened.

A ``<mesh filename>`` is accepted only when it resolves, after ``..`` and symbolic links are
resolved, to a regular file inside one allowed folder:

- ``package://NAME/REST``: inside ``DIR/NAME`` for the first ``DIR`` of ``package_dirs`` where
  ``DIR/NAME/REST`` exists (``ROS_PACKAGE_PATH`` is not consulted);
- ``file://PATH`` with an absolute ``PATH``, or a relative path: inside the URDF's own folder.

Absolute paths outside the URDF's folder, any other scheme (``http://``, ``model://``),
escapes with ``..`` or symbolic links, devices and FIFOs are refused with
:class:`~armtrack.errors.UnsafePathError`, naming the path. :func:`geometry_text` returns the
URDF text with every mesh filename replaced by its checked absolute path, so Pinocchio, the
meshcat viewer and the HTML export open exactly the files checked here and nothing else.
"""

from __future__ import annotations

import os
import stat
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from armtrack.errors import ArmtrackFileNotFoundError, UnsafePathError, URDFParseError
from armtrack.models._capture import captured_stderr
from armtrack.models.urdf_source import UrdfSource

#: largest mesh file accepted, bytes
MAX_MESH_BYTES = 256 * 1024 * 1024


def _inside(target: str, folder: str) -> bool:
    return os.path.commonpath([target, folder]) == folder


def _regular_file(target: str, filename: str, urdf: Path) -> Path:
    try:
        info = os.stat(target)
    except OSError:
        raise ArmtrackFileNotFoundError(f"{urdf}: mesh {filename!r} not found (looked for {target})") from None
    if not stat.S_ISREG(info.st_mode):
        raise UnsafePathError(f"{urdf}: mesh {filename!r} resolves to {target}, which is not a regular file")
    if info.st_size > MAX_MESH_BYTES:
        raise UnsafePathError(
            f"{urdf}: mesh {filename!r} is {info.st_size / 1e6:.0f} MB; meshes above {MAX_MESH_BYTES / 1e6:.0f} MB "
            "are refused"
        )
    return Path(target)


def resolve_mesh(filename: str, urdf: Path, package_dirs: Sequence[str | Path]) -> Path:
    """The checked absolute path of mesh ``filename`` named in the URDF at ``urdf``.

    Raises:
        UnsafePathError: the path leaves its allowed folder, is absolute, has an unknown
            scheme, or is not a regular file.
        ArmtrackFileNotFoundError: the mesh does not exist where it may be.
    """
    if "\x00" in filename:
        raise UnsafePathError(f"{urdf}: mesh filename {filename!r} holds a NUL character")
    own = os.path.realpath(urdf.parent)
    if filename.startswith("package://"):
        name, _, rest = filename[len("package://") :].partition("/")
        if not name or not rest or name in (".", ".."):
            raise UnsafePathError(f"{urdf}: mesh {filename!r} is not of the form package://NAME/PATH")
        if not package_dirs:
            raise ArmtrackFileNotFoundError(
                f"{urdf}: mesh {filename!r} names package '{name}', but no package folder was given; meshes named "
                "'package://NAME/...' are looked up as DIR/NAME/... for each DIR in package_dirs: pass "
                "package_dirs=[DIR] (CLI: --package-dir DIR)"
            )
        for folder in package_dirs:
            root = os.path.realpath(Path(folder).expanduser() / name)
            candidate = os.path.realpath(os.path.join(root, rest))
            if os.path.lexists(os.path.join(root, rest)) or os.path.exists(candidate):
                if not _inside(candidate, root):
                    raise UnsafePathError(
                        f"{urdf}: mesh {filename!r} resolves to {candidate}, outside its package folder {root}; "
                        "meshes are read only from inside their package"
                    )
                return _regular_file(candidate, filename, urdf)
        raise ArmtrackFileNotFoundError(
            f"{urdf}: mesh {filename!r} not found in package '{name}' under any of "
            f"{[str(p) for p in package_dirs]}; pass the folder that holds '{name}/' as package_dirs "
            "(CLI: --package-dir)"
        )
    if filename.startswith("file://"):
        path = filename[len("file://") :]
        if not os.path.isabs(path):
            raise UnsafePathError(f"{urdf}: mesh {filename!r}: a file:// URL needs an absolute path")
    elif "://" in filename:
        raise UnsafePathError(
            f"{urdf}: mesh {filename!r} has a scheme armtrack does not read; use package://NAME/PATH or a path "
            "relative to the URDF's folder"
        )
    elif os.path.isabs(filename):
        raise UnsafePathError(
            f"{urdf}: mesh {filename!r} is an absolute path; give it relative to the URDF's folder or as "
            "package://NAME/PATH"
        )
    else:
        path = os.path.join(own, filename)
    candidate = os.path.realpath(path)
    if not _inside(candidate, own):
        raise UnsafePathError(
            f"{urdf}: mesh {filename!r} resolves to {candidate}, outside the URDF's folder {own}; meshes are read "
            "only from inside the URDF's folder or a package folder"
        )
    return _regular_file(candidate, filename, urdf)


def geometry_text(source: UrdfSource, package_dirs: Sequence[str | Path]) -> str:
    """The URDF text with every ``<mesh filename>`` (visual and collision) replaced by its
    checked absolute path (:func:`resolve_mesh`); nothing is opened but ``stat``."""
    root = ET.fromstring(source.text)
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename")
        if filename is None:
            raise UnsafePathError(f"{source.path}: a <mesh> has no filename attribute")
        mesh.set("filename", str(resolve_mesh(filename, source.path, package_dirs)))
    return ET.tostring(root, encoding="unicode")


__all__ = ["MAX_MESH_BYTES", "geometry_text", "resolve_mesh"]


def visual_geometry(
    full_model: pin.Model,
    source: UrdfSource,
    package_dirs: Sequence[Path],
    locked: Mapping[str, float],
    q_locked_full: np.ndarray | None,
) -> pin.GeometryModel:
    """The visual geometry of a URDF for the viewer, every mesh checked before Pinocchio opens it
    (``package://`` resolved in ``package_dirs``), reduced like the model when joints are locked
    (``locked`` at ``q_locked_full`` ``(full_model.nq,)``)."""
    text = geometry_text(source, package_dirs)  # every mesh checked; nothing opened yet
    allowed = {mesh.get("filename") for mesh in ET.fromstring(text).iter("mesh")}
    with captured_stderr() as messages:
        try:
            geom = pin.buildGeomFromUrdfString(full_model, text, pin.GeometryType.VISUAL, package_dirs=[])
            error = None
        except (RuntimeError, ValueError) as exc:
            error = exc
    if error is not None:
        raise URDFParseError(
            f"{source.path}: Pinocchio could not build the visual model: {' | '.join(messages[:3]) or error}"
        ) from None
    for g in geom.geometryObjects:
        if g.meshPath and g.meshPath not in allowed and Path(g.meshPath).suffix:
            raise UnsafePathError(f"{source.path}: Pinocchio resolved a mesh to {g.meshPath}, which was not checked")
    if q_locked_full is None:
        return geom
    lock_ids = [full_model.getJointId(n) for n in locked]
    _, reduced = pin.buildReducedModel(full_model, geom, lock_ids, q_locked_full)
    return reduced
