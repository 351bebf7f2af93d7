"""What a :class:`~armtrack.viz.Viewer` puts in the meshcat scene: a copy of the robot's visual
model per layer (the robot solid, the reference as a transparent ghost), meshes checked before
they are read (Collada textures only from the mesh's own folder), and the helpers of a replay.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from pinocchio.visualize import MeshcatVisualizer

from armtrack.errors import UnsafePathError
from armtrack.robot import Robot

#: opacity of the desired-robot ghost
GHOST_OPACITY = 0.3
#: RGBA colour of the ghost: light blue at GHOST_OPACITY
GHOST_COLOR = (0.45, 0.7, 1.0, GHOST_OPACITY)
#: scene nodes of the actual robot and of the ghost
ROBOT_NODE = "robot"
GHOST_NODE = "reference"

_COLLADA_IMAGES = "{http://www.collada.org/2005/11/COLLADASchema}library_images"


def check_collada_textures(mesh_path: str) -> None:
    """Refuse a Collada mesh whose texture images (``<library_images>/<init_from>``) resolve, after
    ``..`` and symbolic links, outside the mesh's own folder: Pinocchio's viewer would read them
    and embed their bytes in the scene and in the HTML export."""
    if Path(mesh_path).suffix.lower() != ".dae":
        return
    folder = Path(mesh_path).resolve().parent
    try:
        images = ET.parse(mesh_path).find(_COLLADA_IMAGES)
    except ET.ParseError as exc:
        raise UnsafePathError(f"mesh {mesh_path} is not well-formed Collada XML ({exc})") from None
    for el in [] if images is None else images.iter():
        if el.tag.endswith("init_from") and el.text:
            image = (folder / el.text.strip()).resolve()
            if not image.is_relative_to(folder) or not image.is_file():
                raise UnsafePathError(
                    f"mesh {mesh_path}: texture {el.text.strip()!r} resolves to {image}, which is not a file inside "
                    f"the mesh's folder {folder}; textures are read only from there"
                )


class _CheckedVisualizer(MeshcatVisualizer):
    """Pinocchio's meshcat visualizer, refusing Collada textures outside the mesh's folder."""

    def loadMeshFromFile(self, geometry_object: pin.GeometryObject):
        check_collada_textures(geometry_object.meshPath)
        return super().loadMeshFromFile(geometry_object)


class _GhostVisualizer(_CheckedVisualizer):
    """Pinocchio's meshcat visualizer, sending meshes as plain geometry so that the ghost's
    transparent material applies to them (a Collada file sent as a meshcat *object* keeps the
    materials written in the file)."""

    def loadMeshFromFile(self, geometry_object: pin.GeometryObject):
        loaders = {".dae": mg.DaeMeshGeometry, ".stl": mg.StlMeshGeometry, ".obj": mg.ObjMeshGeometry}
        loader = loaders.get(Path(geometry_object.meshPath).suffix.lower())
        if loader is None:
            return super().loadMeshFromFile(geometry_object)
        check_collada_textures(geometry_object.meshPath)
        return loader.from_file(geometry_object.meshPath)


class Layer:
    """One copy of the robot's visual model in the scene, under the node ``name``."""

    def __init__(self, vis: meshcat.Visualizer, robot: Robot, geom: pin.GeometryModel, name: str, ghost: bool):
        cls = _GhostVisualizer if ghost else _CheckedVisualizer
        self.viz = cls(robot.model, None, geom)
        self.viz.initViewer(viewer=vis)
        self.viz.loadViewerModel(rootNodeName=name, visual_color=list(GHOST_COLOR) if ghost else None)
        self.node = vis[name]
        self.paths = [self.viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in geom.geometryObjects]
        #: which geometries move with a joint (the others keep their static placement)
        self.moving = [g.parentJoint != 0 for g in geom.geometryObjects]

    def display(self, q: np.ndarray) -> None:
        self.viz.display(q)

    def poses(self, q: np.ndarray) -> list[np.ndarray]:
        """The 4×4 placement (world frame, m) of each geometry at configuration q, unscaled."""
        viz = self.viz
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        return [m.homogeneous for m in viz.visual_data.oMg]


def moving_geometry(geom: pin.GeometryModel) -> pin.GeometryModel:
    """The geometry objects that move with a joint (the ghost need not repeat the fixed base)."""
    moving = pin.GeometryModel()
    for g in geom.geometryObjects:
        if g.parentJoint != 0:
            moving.addGeometryObject(g)
    return moving


def interp_rows(t: np.ndarray, x: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """Linear interpolation of the columns of ``x`` ``(T, n)`` sampled at ``t`` onto ``ts``."""
    return np.stack([np.interp(ts, t, x[:, j]) for j in range(x.shape[1])], axis=1)
