"""Primitive shape fitting from point clouds (paper Sec. III-A).

``parse_scene(points, description=None)`` finds the dominant plane (the table) and approximates
what lies on it by spheres, boxes and cylinders, driven by a YAML scene description (the
analogue of the paper's Listing 1; the default is ``tabletop.yaml`` in this package).
``synthetic`` renders single-view test clouds with the Xtion noise model.
"""

from .description import SceneDescription, load_description, parse_description
from .primitives import KINDS, Plane, Primitive
from .scene import ParsedScene, parse_scene

__all__ = [
    "KINDS",
    "ParsedScene",
    "Plane",
    "Primitive",
    "SceneDescription",
    "load_description",
    "parse_description",
    "parse_scene",
]
