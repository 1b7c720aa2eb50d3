"""Scene descriptions: the YAML analogue of the paper's Listing 1, loaded and validated.

A description names a dominant ``plane``, a ``volume`` outside that plane (along its normal,
bounded by its contour), and an ``object`` search in that volume with candidate shapes, the
pre-clustering parameters and the constraints common to all shapes. ``fitting`` holds the
numerical parameters of the fit. See ``tabletop.yaml`` (the default) for every key.

Files are data, never code: YAML is read with ``yaml.safe_load``, and every key is checked; an
error names the bad key and the allowed values.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from .primitives import KINDS

DEFAULT_DESCRIPTION = "tabletop.yaml"
# the default tuned for clouds decimated to about 4000 points per view
SPARSE_DESCRIPTION = "tabletop_sparse.yaml"

_UNITS = {"m": 1.0, "cm": 100.0, "mm": 1000.0}  # divisors: 35 / 100 is 0.35 exactly, 35 * 0.01 is not
_LENGTH = re.compile(r"^\s*([-+]?\d*\.?\d+(?:[eE][-+]?\d+)?)\s*(m|cm|mm)?\s*$")

_SCHEMA: dict[str, tuple[str, ...]] = {
    "": ("plane", "volume", "object", "fitting", "target"),
    "target": ("kind", "colour"),
    "plane": ("name", "distance", "min_points"),
    "volume": ("name", "outside_of", "clearance", "max_height"),
    "object": ("name", "shapes", "in", "precluster", "constraints"),
    "object.precluster": ("distance", "min_points"),
    "object.constraints": ("bs_diameter", "extents"),
    "object.constraints.extents": ("x", "y", "z"),
    "fitting": ("inlier_distance", "coverage_distance", "min_coverage", "hypotheses", "seed"),
}


@dataclass(frozen=True)
class Range:
    """Closed interval [lo, hi], [m]."""

    lo: float
    hi: float

    def __contains__(self, value: float) -> bool:
        return self.lo <= value <= self.hi


@dataclass(frozen=True)
class SceneDescription:
    """A validated scene description (all lengths in metres).

    Attributes:
        plane_name: name of the dominant plane, e.g. "table".
        plane_distance: RANSAC inlier distance of the plane, [m].
        plane_min_points: fewest plane inliers that count as a plane.
        volume_name: name of the search volume.
        clearance: points closer to the plane than this are the plane's, [m].
        max_height: points higher above the plane than this are outside the volume, [m].
        object_name: name of the object search.
        shapes: candidate shapes, a subset of ("sphere", "box", "cylinder").
        precluster_distance: Euclidean cluster tolerance, [m].
        precluster_min_points: smallest cluster that is fitted; smaller ones are obstacles.
        bs_diameter: allowed bounding-sphere diameter, [m].
        extents: allowed full extents along the primitive's x, y, z axes, [m].
        inlier_distance: a point within this distance of a surface is its inlier, [m].
        coverage_distance: a surface sample with a point this close counts as seen, [m].
        min_coverage: least fraction of the visible surface that must be seen.
        hypotheses: RANSAC hypotheses per shape and cluster.
        seed: seed of the random sampling, for repeatable results.
        target_kind: the kind of the object the task names (``target.kind``), or None: no target.
        target_colour: its colour name (``target.colour``, one of
            ``expert.perception.colour.COLOUR_HUES``), or None (any colour).
    """

    plane_name: str = "table"
    plane_distance: float = 0.01
    plane_min_points: int = 500
    volume_name: str = "tabletop"
    clearance: float = 0.008
    max_height: float = 0.40
    object_name: str = "object"
    shapes: tuple[str, ...] = KINDS
    precluster_distance: float = 0.03
    precluster_min_points: int = 50
    bs_diameter: Range = Range(0.02, 0.35)
    extents: tuple[Range, Range, Range] = (Range(0.02, 0.30), Range(0.02, 0.30), Range(0.02, 0.30))
    inlier_distance: float = 0.006
    coverage_distance: float = 0.012
    min_coverage: float = 0.45
    hypotheses: int = 96
    seed: int = 0
    target_kind: str | None = None
    target_colour: str | None = None


def _check_keys(section: str, mapping: Any) -> dict:
    """Return ``mapping`` if it is a dict with only known keys, else raise a ValueError."""
    allowed = _SCHEMA[section]
    where = section or "the top level"
    if not isinstance(mapping, dict):
        raise ValueError(
            f"scene description: {where} must be a mapping with keys {list(allowed)}, "
            f"got {type(mapping).__name__}"
        )
    for key in mapping:
        if key not in allowed:
            name = f"{section}.{key}" if section else str(key)
            raise ValueError(f"scene description: unknown key {name!r}; allowed keys: {list(allowed)}")
    return mapping


def _length(key: str, value: Any, positive: bool = True) -> float:
    """Parse a length: a number in metres or a string with a unit ("3cm")."""
    if isinstance(value, bool):
        value = None  # bool is an int subclass; "true" is never a length
    if isinstance(value, (int, float)):
        out = float(value)
    elif isinstance(value, str) and (m := _LENGTH.match(value)):
        out = float(m.group(1)) / _UNITS[m.group(2) or "m"]
    else:
        raise ValueError(
            f"scene description: {key} must be a length (a number in m, or a string "
            f"with a unit in {list(_UNITS)}, e.g. '3cm'), got {value!r}"
        )
    if not out == out or out in (float("inf"), float("-inf")) or (positive and out <= 0.0):
        raise ValueError(f"scene description: {key} must be a finite length > 0, got {value!r}")
    return out


def _int(key: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"scene description: {key} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _fraction(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
        raise ValueError(f"scene description: {key} must be a number in [0, 1], got {value!r}")
    return float(value)


def _name(key: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"scene description: {key} must be a non-empty string, got {value!r}")
    return value


def _range(key: str, value: Any) -> Range:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"scene description: {key} must be a range [min, max] of two lengths, got {value!r}")
    lo, hi = _length(f"{key}[0]", value[0]), _length(f"{key}[1]", value[1])
    if lo > hi:
        raise ValueError(f"scene description: {key} must have min <= max, got {value!r}")
    return Range(lo, hi)


def parse_description(data: Any) -> SceneDescription:
    """Validate a description given as Python data (as ``yaml.safe_load`` returns it).

    Missing keys take the defaults of ``SceneDescription`` (which equal ``tabletop.yaml``).

    Args:
        data: the mapping.

    Returns:
        the validated description.

    Raises:
        ValueError: naming the bad key and its allowed keys or values.
    """
    top = _check_keys("", data)
    d = SceneDescription()
    kw: dict[str, Any] = {}
    plane = _check_keys("plane", top.get("plane", {}))
    if "name" in plane:
        kw["plane_name"] = _name("plane.name", plane["name"])
    if "distance" in plane:
        kw["plane_distance"] = _length("plane.distance", plane["distance"])
    if "min_points" in plane:
        kw["plane_min_points"] = _int("plane.min_points", plane["min_points"], 3)
    plane_name = kw.get("plane_name", d.plane_name)

    volume = _check_keys("volume", top.get("volume", {}))
    if "name" in volume:
        kw["volume_name"] = _name("volume.name", volume["name"])
    if "outside_of" in volume and volume["outside_of"] != plane_name:
        raise ValueError(
            f"scene description: volume.outside_of must name a plane; allowed values: "
            f"[{plane_name!r}], got {volume['outside_of']!r}"
        )
    if "clearance" in volume:
        kw["clearance"] = _length("volume.clearance", volume["clearance"], positive=False)
        if kw["clearance"] < 0.0:
            raise ValueError(f"scene description: volume.clearance must be >= 0, got {volume['clearance']!r}")
    if "max_height" in volume:
        kw["max_height"] = _length("volume.max_height", volume["max_height"])
    if kw.get("clearance", d.clearance) >= kw.get("max_height", d.max_height):
        raise ValueError("scene description: volume.clearance must be smaller than volume.max_height")
    volume_name = kw.get("volume_name", d.volume_name)

    obj = _check_keys("object", top.get("object", {}))
    if "name" in obj:
        kw["object_name"] = _name("object.name", obj["name"])
    if "shapes" in obj:
        shapes = obj["shapes"]
        if isinstance(shapes, str):
            shapes = shapes.split()  # Listing 1 writes them as words: "sphere box cylinder"
        if not isinstance(shapes, (list, tuple)) or not shapes:
            raise ValueError(
                f"scene description: object.shapes must be a non-empty list of shapes; "
                f"allowed values: {list(KINDS)}, got {obj['shapes']!r}"
            )
        for s in shapes:
            if s not in KINDS:
                raise ValueError(
                    f"scene description: object.shapes has unknown shape {s!r}; allowed values: {list(KINDS)}"
                )
        kw["shapes"] = tuple(dict.fromkeys(shapes))  # keep order, drop repeats
    if "in" in obj and obj["in"] != volume_name:
        raise ValueError(
            f"scene description: object.in must name a volume; allowed values: "
            f"[{volume_name!r}], got {obj['in']!r}"
        )
    pre = _check_keys("object.precluster", obj.get("precluster", {}))
    if "distance" in pre:
        kw["precluster_distance"] = _length("object.precluster.distance", pre["distance"])
    if "min_points" in pre:
        kw["precluster_min_points"] = _int("object.precluster.min_points", pre["min_points"], 4)
    con = _check_keys("object.constraints", obj.get("constraints", {}))
    if "bs_diameter" in con:
        kw["bs_diameter"] = _range("object.constraints.bs_diameter", con["bs_diameter"])
    if "extents" in con:
        ext = _check_keys("object.constraints.extents", con["extents"])
        kw["extents"] = tuple(
            _range(f"object.constraints.extents.{a}", ext[a]) if a in ext else d.extents[i]
            for i, a in enumerate("xyz")
        )

    fit = _check_keys("fitting", top.get("fitting", {}))
    if "inlier_distance" in fit:
        kw["inlier_distance"] = _length("fitting.inlier_distance", fit["inlier_distance"])
    if "coverage_distance" in fit:
        kw["coverage_distance"] = _length("fitting.coverage_distance", fit["coverage_distance"])
    if "min_coverage" in fit:
        kw["min_coverage"] = _fraction("fitting.min_coverage", fit["min_coverage"])
    if "hypotheses" in fit:
        kw["hypotheses"] = _int("fitting.hypotheses", fit["hypotheses"], 1)
    if "seed" in fit:
        kw["seed"] = _int("fitting.seed", fit["seed"], 0)
    if "target" in top:
        kw.update(_target(top["target"]))
    return SceneDescription(**{**d.__dict__, **kw})


def _target(section: Any) -> dict[str, str | None]:
    """The ``target`` section: the object the task names, by ``kind`` (required) and ``colour``."""
    from .colour import COLOUR_HUES

    tgt = _check_keys("target", section)
    kind = tgt.get("kind")
    if kind not in KINDS:
        raise ValueError(f"scene description: target.kind must be one of {list(KINDS)}, got {kind!r}")
    colour = tgt.get("colour")
    if colour is not None and colour not in COLOUR_HUES:
        raise ValueError(f"scene description: target.colour must be one of {list(COLOUR_HUES)}, got {colour!r}")
    return {"target_kind": kind, "target_colour": colour}


@functools.lru_cache(maxsize=1)
def _default_description() -> SceneDescription:
    # parsed once: the description is frozen and parse_scene runs at camera rate
    text = resources.files(__package__).joinpath(DEFAULT_DESCRIPTION).read_text(encoding="utf-8")
    return parse_description(yaml.safe_load(text))


def packaged(name: str = DEFAULT_DESCRIPTION) -> Path:
    """Path of a description shipped in this package (``tabletop.yaml``, ``tabletop_sparse.yaml``)."""
    path = Path(str(resources.files(__package__).joinpath(name)))
    if not path.is_file():
        raise ValueError(
            f"scene description: no packaged description {name!r}; allowed values: "
            f"{[DEFAULT_DESCRIPTION, SPARSE_DESCRIPTION]}"
        )
    return path


def load_description(source: str | Path | dict | SceneDescription | None = None) -> SceneDescription:
    """Load and validate a scene description.

    Args:
        source: None for the shipped default (``tabletop.yaml``); a path to a YAML file; a
            string of YAML text (anything that is not an existing file path); a mapping; or an
            already validated ``SceneDescription``.

    Returns:
        the validated description.

    Raises:
        ValueError: the YAML does not parse or a key or value is wrong (the message names it).
    """
    if isinstance(source, SceneDescription):
        return source
    if isinstance(source, dict):
        return parse_description(source)
    if source is None:
        return _default_description()
    if isinstance(source, Path) or (
        isinstance(source, str) and "\n" not in source and source.endswith((".yaml", ".yml"))
    ):
        text = Path(source).read_text(encoding="utf-8")
    elif isinstance(source, str):
        text = source
    else:
        raise ValueError(
            f"scene description: expected None, a path, YAML text, a mapping or a "
            f"SceneDescription, got {type(source).__name__}"
        )
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"scene description: not valid YAML: {err}") from err
    return parse_description({} if data is None else data)
