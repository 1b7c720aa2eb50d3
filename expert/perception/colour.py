"""Colour names of fitted primitives, and the target a scene description names (kind and colour).

A primitive's colour is the median RGB of the points assigned to it, named by its hue: the nearest
hue of the named colours (``toro_envs.scene.OBJECT_COLOURS``, the vocabulary the tasks name their
objects with) within ``HUE_TOLERANCE``. Points too grey (saturation below ``MIN_SATURATION``) or
too dark (value below ``MIN_VALUE``) have no colour name: shading changes a surface's brightness and
saturation much more than its hue.
"""

from __future__ import annotations

import colorsys

import numpy as np

from toro_envs.scene import OBJECT_COLOURS

#: Colour names and their hues [deg].
COLOUR_HUES = {name: 360.0 * colorsys.rgb_to_hsv(*rgb)[0] for name, rgb in OBJECT_COLOURS.items()}
#: Largest hue difference from a named colour that still carries its name [deg].
HUE_TOLERANCE = 20.0
#: Least saturation (HSV, [0, 1]) of a colour with a name.
MIN_SATURATION = 0.5
#: Least value (HSV, [0, 1]) of a colour with a name.
MIN_VALUE = 0.15
#: Fewest coloured points a primitive needs for its colour to be named.
MIN_COLOURED_POINTS = 10


def colour_name(rgb: np.ndarray) -> str | None:
    """The name of an RGB colour (3,) in [0, 255], or None (grey, dark, or no named hue near it)."""
    h, s, v = colorsys.rgb_to_hsv(*(np.asarray(rgb, dtype=float) / 255.0))
    if s < MIN_SATURATION or v < MIN_VALUE:
        return None
    hue = 360.0 * h
    diffs = {n: abs((hue - c + 180.0) % 360.0 - 180.0) for n, c in COLOUR_HUES.items()}
    name = min(diffs, key=diffs.get)
    return name if diffs[name] <= HUE_TOLERANCE else None


def points_colour(colours: np.ndarray) -> str | None:
    """The name of the median colour of points' RGB (N, 3) in [0, 255], or None (too few points)."""
    if len(colours) < MIN_COLOURED_POINTS:
        return None
    return colour_name(np.median(np.asarray(colours, dtype=float), axis=0))


def find_target(objects: list, kind: str, colour: str | None) -> tuple[object | None, str]:
    """The object a description names: of its ``kind`` and ``colour`` (the one with most points if
    several). A neighbour of the same colour but another kind is never taken for it (the target
    may be out of view). (object, "") or (None, why)."""
    both = [o for o in objects if o.kind == kind and (colour is None or o.colour == colour)]
    if both:
        return max(both, key=lambda o: len(o.points)), ""
    seen = ", ".join(f"{o.colour or 'uncoloured'} {o.kind}" for o in objects) or "nothing"
    return None, f"no {colour + ' ' if colour else ''}{kind} among the objects found ({seen})"
