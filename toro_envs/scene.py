"""Scenes: TORO on a floor, a table with its stored semantic information, parametric objects.

A scene is compiled from ``assets/toro/scene.xml`` (robot, floor, light) with MuJoCo's ``MjSpec``:
the table model of ``assets/scenes/<name>.xml`` is attached at a world pose with its height
rescaled, and objects (sphere, box, cylinder) are added with their size, mass and friction. Each
table has a YAML file with its stored semantic information (paper Sec. IV), read by
:func:`load_table`: its AprilTag (``tag36h11`` id and size), the table frame and the finite set of
candidate base (pelvis SE(2)) poses, all stored relative to the tag as a robot stores them offline
(paper Sec. II). The tag itself is a textured plate on the top, visual only, drawn from the YAML.

Object sizes follow ``expert.perception.Primitive``: sphere ``[radius]``; box full extents
``[x, y, z]``; cylinder ``[radius, height]`` with the axis along the object's z.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import yaml

from toro_envs.robot import ASSETS, TORO_SCENE_XML, add_self_contacts
from toro_envs.spatial import compose_se2, matrix_to_se2, se2_to_matrix
from toro_envs.tags import TAG_FAMILY, check_tag_id, sheet_width, tag_image

SCENES = ASSETS / "scenes"
TABLES = ("rect_table", "round_table")
#: The tables of the cluttered task (``TORO/GraspClutter-v0``): three sizes, sparser candidate bases.
CLUTTER_TABLES = ("cafe_table", "long_table", "round_cafe_table")
#: Every table :func:`load_table` knows.
KNOWN_TABLES = TABLES + CLUTTER_TABLES
OBJECT_KINDS = ("sphere", "box", "cylinder")
_TOP_THICKNESS = 0.04  # [m], as in the table XML files
#: Thickness of the plate the table's tag is printed on [m] (its face lies this high above the top).
TAG_PLATE_THICKNESS = 0.001
#: Least clear gap between an object's footprint and the tag's plate (its white margin included) [m]:
#: the scenes put no object on the tag (an object on it hides it from the head camera).
TAG_CLEARANCE = 0.01
#: Texture resolution of the tag [px per tag cell]: sharp at the closest view (0.8 m at 640 x 480).
_TAG_TEXTURE_PX_PER_CELL = 16
_OBJECT_RGBA = {"sphere": (0.75, 0.12, 0.10, 1.0), "box": (0.15, 0.45, 0.75, 1.0),
                "cylinder": (0.20, 0.62, 0.25, 1.0)}
#: Named object colours (RGB in [0, 1]) of the scenes that name their objects by colour; five hues
#: at least 50 deg apart (red 0, yellow 52, green 126, blue 223, purple 287 deg).
OBJECT_COLOURS = {"red": (0.80, 0.10, 0.10), "yellow": (0.85, 0.75, 0.10), "green": (0.15, 0.60, 0.20),
                  "blue": (0.12, 0.30, 0.80), "purple": (0.55, 0.20, 0.70)}


@dataclass(frozen=True)
class TableInfo:
    """A table's stored semantic information (paper Sec. IV).

    Attributes:
        name: table name, e.g. ``"rect_table"``.
        model_file: MJCF of the table, in ``assets/scenes/``.
        height: default height of the top surface above the floor [m].
        top_shape: ``"box"`` or ``"cylinder"``.
        top_size: extents (x, y) of a box top, or (radius,) of a round top [m].
        marker_in_table: pose of the table's AprilTag (tag frame of :mod:`toro_envs.tags`) in the
            table frame, (4, 4).
        base_candidates: candidate pelvis poses (x, y, yaw) in the table frame, (M, 3) [m, rad]
            (stored in the tag frame, see :attr:`base_candidates_in_tag`).
        tag_id: the tag's id in the ``tag36h11`` family.
        tag_size: width of the tag's black square [m].
    """

    name: str
    model_file: Path
    height: float
    top_shape: str
    top_size: tuple[float, ...]
    marker_in_table: np.ndarray
    base_candidates: np.ndarray
    tag_id: int
    tag_size: float

    def table_from_tag(self, tag_pose: np.ndarray) -> np.ndarray:
        """The table frame, (4, 4), in the frame that ``tag_pose`` (4, 4) gives the tag in."""
        return tag_pose @ np.linalg.inv(self.marker_in_table)

    @property
    def base_candidates_in_tag(self) -> np.ndarray:
        """Candidate pelvis poses (x, y, yaw) in the tag frame, (M, 3): as the YAML stores them."""
        return compose_se2(matrix_to_se2(np.linalg.inv(self.marker_in_table)), self.base_candidates)

    def contains_xy(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether points (N, 2) in the table frame lie on the top, at least ``margin`` inside."""
        xy = np.atleast_2d(xy)
        if self.top_shape == "box":
            hx, hy = self.top_size[0] / 2 - margin, self.top_size[1] / 2 - margin
            return (np.abs(xy[:, 0]) <= hx) & (np.abs(xy[:, 1]) <= hy)
        return np.linalg.norm(xy, axis=1) <= self.top_size[0] - margin

    def tag_gap(self, xy: np.ndarray) -> np.ndarray:
        """Clear distance of points (N, 2) in the table frame from the tag's plate (the printed
        sheet, :func:`toro_envs.tags.sheet_width` square; 0 on it) [m], (N,)."""
        xy = np.atleast_2d(np.asarray(xy, float))
        inv = np.linalg.inv(self.marker_in_table)
        local = xy @ inv[:2, :2].T + inv[:2, 3]
        return np.linalg.norm(np.maximum(np.abs(local) - sheet_width(self.tag_size) / 2, 0.0), axis=1)

    def clear_of_tag(self, xy: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
        """Whether footprints of ``radius`` [m] (one, or (N,)) centred at points (N, 2) in the table frame keep
        :data:`TAG_CLEARANCE` from the tag's plate, (N,) bool."""
        return self.tag_gap(xy) >= radius + TAG_CLEARANCE


def _require(d: dict, key: str, where: str):
    if key not in d:
        raise ValueError(f"{where}: missing key {key!r}")
    return d[key]


def load_table(name: str) -> TableInfo:
    """Reads ``assets/scenes/<name>.yaml`` (safe YAML) and validates it.

    Raises:
        ValueError: unknown table name, or a file that does not match the schema (names the key).
    """
    if name not in KNOWN_TABLES:
        raise ValueError(f"unknown table {name!r}; valid tables: {', '.join(KNOWN_TABLES)}")
    path = SCENES / f"{name}.yaml"
    with open(path) as f:
        raw = yaml.safe_load(f)
    where = str(path)
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: expected a mapping at the top level")
    top = _require(raw, "top", where)
    shape = _require(top, "shape", where + ": top")
    if shape not in ("box", "cylinder"):
        raise ValueError(f"{where}: top.shape must be 'box' or 'cylinder', got {shape!r}")
    size = tuple(float(s) for s in _require(top, "size", where + ": top"))
    if len(size) != (2 if shape == "box" else 1):
        raise ValueError(f"{where}: top.size must have {2 if shape == 'box' else 1} entries for a {shape}")
    tag_id, tag_size = _read_tag(_require(raw, "tag", where), where + ": tag")
    table_in_tag = _require(raw, "table_in_tag", where)
    xyz = [float(v) for v in _require(table_in_tag, "xyz", where + ": table_in_tag")]
    if len(xyz) != 3:
        raise ValueError(f"{where}: table_in_tag.xyz must be [x, y, z], got {xyz!r}")
    table_se2 = np.array([xyz[0], xyz[1], float(table_in_tag.get("yaw", 0.0))])
    marker = np.linalg.inv(se2_to_matrix(*table_se2, z=xyz[2]))
    bases = np.asarray(_require(raw, "base_candidates", where), dtype=float)
    if bases.ndim != 2 or bases.shape[1] != 3 or len(bases) == 0:
        raise ValueError(f"{where}: base_candidates must be a non-empty list of [x, y, yaw]")
    # the file stores the bases in the tag frame; the table frame is what the scene places
    bases = compose_se2(matrix_to_se2(marker), bases)
    return TableInfo(name=str(raw.get("name", name)), model_file=SCENES / _require(raw, "model", where),
                     height=float(_require(raw, "height", where)), top_shape=shape, top_size=size,
                     marker_in_table=marker, base_candidates=bases, tag_id=tag_id, tag_size=tag_size)


def _read_tag(tag: dict, where: str) -> tuple[int, float]:
    """The (id, size [m]) of a table's tag entry, validated."""
    family = _require(tag, "family", where)
    if family != TAG_FAMILY:
        raise ValueError(f"{where}: family must be {TAG_FAMILY!r} (the only one drawn), got {family!r}")
    try:
        tag_id = check_tag_id(_require(tag, "id", where))
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    size = float(_require(tag, "size", where))
    if not (0.0 < size < 1.0):
        raise ValueError(f"{where}: size is the black square's width in metres, in (0, 1), got {size!r}")
    return tag_id, size


@dataclass(frozen=True)
class ObjectSpec:
    """A parametric object placed in the scene.

    Attributes:
        kind: ``"sphere"``, ``"box"`` or ``"cylinder"``.
        size: sphere (radius,); box full extents (x, y, z); cylinder (radius, height) [m].
        mass: [kg].
        friction: sliding friction coefficient.
        pose: initial pose of the object's centre in world, (4, 4).
        colour: a name of :data:`OBJECT_COLOURS`, or None (the kind's default colour).
    """

    kind: str
    size: tuple[float, ...]
    mass: float = 0.2
    friction: float = 1.0
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    colour: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in OBJECT_KINDS:
            raise ValueError(f"unknown object kind {self.kind!r}; valid kinds: {', '.join(OBJECT_KINDS)}")
        n = {"sphere": 1, "box": 3, "cylinder": 2}[self.kind]
        size = np.asarray(self.size, dtype=float)
        if size.shape != (n,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise ValueError(f"{self.kind} size must be {n} positive finite numbers, got {self.size!r}")
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"object mass must be positive, got {self.mass!r}")
        if not (np.isfinite(self.friction) and self.friction > 0):
            raise ValueError(f"object friction must be positive, got {self.friction!r}")
        pose = np.asarray(self.pose, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError("object pose must be a finite 4x4 matrix")
        if self.colour is not None and self.colour not in OBJECT_COLOURS:
            raise ValueError(f"unknown object colour {self.colour!r}; valid colours: {', '.join(OBJECT_COLOURS)}")

    @property
    def rgba(self) -> tuple[float, float, float, float]:
        """The geom's colour: the named one, else the kind's default."""
        return (*OBJECT_COLOURS[self.colour], 1.0) if self.colour is not None else _OBJECT_RGBA[self.kind]

    @property
    def footprint_radius(self) -> float:
        """Radius of a circle around the object's centre that covers its footprint on the table [m]
        (a lying cylinder's axis lies flat, an upright one's is vertical)."""
        s = self.size
        if self.kind == "sphere":
            return float(s[0])
        if self.kind == "box":
            return float(np.hypot(s[0], s[1]) / 2)
        lying = abs(float(np.asarray(self.pose)[2, 2])) < 0.5
        return float(np.hypot(s[0], s[1] / 2)) if lying else float(s[0])

    @property
    def half_height(self) -> float:
        """Half the extent along the object's z axis [m] (its rest height above a support)."""
        s = self.size
        return s[0] if self.kind == "sphere" else (s[2] / 2 if self.kind == "box" else s[1] / 2)

    def mj_size(self) -> np.ndarray:
        """MuJoCo geom size (half-sizes), (3,)."""
        s = np.asarray(self.size, dtype=float)
        if self.kind == "sphere":
            return np.array([s[0], 0.0, 0.0])
        return s / 2 if self.kind == "box" else np.array([s[0], s[1] / 2, 0.0])


@dataclass(frozen=True)
class SceneConfig:
    """What to put around the robot.

    Attributes:
        table: table name (one of :data:`TABLES`) or None for the bare floor.
        table_pose: table frame in world as planar (x, y, yaw) [m, rad]; its z is the height.
        table_height: height of the top surface [m]; None takes the table's default.
        objects: the objects, with world poses.
    """

    table: str | None = "rect_table"
    table_pose: tuple[float, float, float] = (0.60, 0.0, 0.0)
    table_height: float | None = None
    objects: tuple[ObjectSpec, ...] = ()


@dataclass
class Scene:
    """A compiled scene.

    Attributes:
        model: the compiled MuJoCo model.
        config: what it was built from.
        table: the table's semantic information (None without a table).
        table_frame: table frame in world, (4, 4) (None without a table).
        table_height: height of the top surface [m].
        object_bodies: MuJoCo body names of the objects, in ``config.objects`` order.
    """

    model: mujoco.MjModel
    config: SceneConfig
    table: TableInfo | None
    table_frame: np.ndarray | None
    table_height: float
    object_bodies: tuple[str, ...]

    @property
    def marker_world(self) -> np.ndarray | None:
        """Marker pose in world, (4, 4)."""
        return None if self.table is None else self.table_frame @ self.table.marker_in_table

    def base_candidates_world(self) -> np.ndarray:
        """Candidate pelvis poses (x, y, yaw) in world, (M, 3)."""
        if self.table is None:
            return np.zeros((0, 3))
        out = np.empty_like(self.table.base_candidates)
        for i, (x, y, yaw) in enumerate(self.table.base_candidates):
            out[i] = matrix_to_se2(self.table_frame @ se2_to_matrix(x, y, yaw))
        return out


def _add_tag(tspec: mujoco.MjSpec, table: TableInfo) -> None:
    """Adds the table's AprilTag to its model: a plate of :data:`TAG_PLATE_THICKNESS`, face up at
    ``table.marker_in_table``, with the tag image as a texture on its top face (a 2-D texture maps
    cleanly only onto a box's +-z faces). Visual only: it never collides (contype and conaffinity 0)."""
    image = tag_image(table.tag_id, _TAG_TEXTURE_PX_PER_CELL)
    texture = tspec.add_texture(name="tag", type=mujoco.mjtTexture.mjTEXTURE_2D, width=image.shape[1],
                                height=image.shape[0], nchannel=3)
    texture.data = np.repeat(image[:, :, None], 3, axis=2).tobytes()
    material = tspec.add_material(name="tag")
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "tag"
    pose = table.marker_in_table
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, pose[:3, :3].flatten())
    half = sheet_width(table.tag_size) / 2
    tspec.body("table").add_geom(name="tag", type=mujoco.mjtGeom.mjGEOM_BOX, material="tag",
                                 size=[half, half, TAG_PLATE_THICKNESS / 2], quat=quat,
                                 pos=pose[:3, 3] - pose[:3, 2] * (TAG_PLATE_THICKNESS / 2),
                                 contype=0, conaffinity=0)


def _rescale_table(spec: mujoco.MjSpec, prefix: str, height: float) -> None:
    """Stretches legs, column and base of a table (modelled for 0.92 m) to the requested height."""
    for g in spec.geoms:
        if not g.name.startswith(prefix):
            continue
        part = g.name[len(prefix):]
        if part.startswith("leg") or part == "column":
            g.size[2] = (height - _TOP_THICKNESS) / 2
            g.pos[2] = -_TOP_THICKNESS - g.size[2]
        elif part == "base":
            g.pos[2] = -height + g.size[1]


def build_scene(config: SceneConfig = SceneConfig(), self_contacts: bool = True) -> Scene:
    """Compiles the MuJoCo model of a scene.

    The robot's ``stand`` keyframe stays valid: objects' free joints are appended after the
    robot's and the keyframe is padded with their initial poses. With ``self_contacts`` the robot's
    self-contact pairs (:data:`toro_envs.robot.SELF_CONTACT_PAIRS`) are added (without them, no two
    robot geoms collide: for measuring their cost, benchmarks/bench_controller_speed.py).

    Raises:
        ValueError: unknown table, non-positive height.
    """
    spec = mujoco.MjSpec.from_file(str(TORO_SCENE_XML))
    if self_contacts:
        add_self_contacts(spec)
    table, frame, height = None, None, 0.0
    if config.table is not None:
        table = load_table(config.table)
        height = table.height if config.table_height is None else float(config.table_height)
        if not (0.3 <= height <= 1.5):
            raise ValueError(f"table_height must lie in [0.3, 1.5] m, got {height!r}")
        frame = se2_to_matrix(*config.table_pose, z=height)
        tspec = mujoco.MjSpec.from_file(str(table.model_file))
        _add_tag(tspec, table)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, frame[:3, :3].flatten())
        attach_frame = spec.worldbody.add_frame(pos=frame[:3, 3], quat=quat)
        spec.attach(tspec, prefix="table_", frame=attach_frame)
        _rescale_table(spec, "table_", height)
    names = []
    for i, obj in enumerate(config.objects):
        name = f"object{i}"
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.asarray(obj.pose, dtype=float)[:3, :3].flatten())
        body = spec.worldbody.add_body(name=name, pos=np.asarray(obj.pose)[:3, 3], quat=quat)
        body.add_freejoint(name=f"{name}_free")
        gtype = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "box": mujoco.mjtGeom.mjGEOM_BOX,
                 "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}[obj.kind]
        body.add_geom(name=f"{name}_geom", type=gtype, size=obj.mj_size(), mass=obj.mass,
                      friction=[obj.friction, 0.02, 0.001], condim=4, rgba=obj.rgba)
        names.append(name)
    return Scene(model=spec.compile(), config=config, table=table, table_frame=frame, table_height=height,
                 object_bodies=tuple(names))


def place_on_table(kind: str, size, table_frame: np.ndarray, xy_in_table, yaw: float = 0.0,
                   lying: bool = False, **kwargs) -> ObjectSpec:
    """An :class:`ObjectSpec` resting on the table top at ``xy_in_table`` (table frame) [m].

    ``lying`` turns a cylinder on its side (axis along the table frame's rotated x).
    """
    probe = ObjectSpec(kind, tuple(size))
    local = se2_to_matrix(xy_in_table[0], xy_in_table[1], yaw)
    if lying and kind == "cylinder":
        tilt = np.eye(4)
        tilt[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]  # object z along the local x
        local = local @ tilt
        local[2, 3] = probe.size[0]
    else:
        local[2, 3] = probe.half_height
    return ObjectSpec(kind, tuple(size), pose=table_frame @ local, **kwargs)
