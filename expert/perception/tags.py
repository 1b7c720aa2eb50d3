"""AprilTag detection in the head camera's RGB image, and the table frame from the tag (paper Sec. II).

The robot finds a table by its tag (``tag36h11``, :mod:`toro_envs.tags`); everything it stores
about the table is relative to the tag (:class:`toro_envs.scene.TableInfo`). :func:`detect_tag`
finds one tag id in an image and estimates its pose; :func:`locate_table` turns that into the
table frame in world, given the camera's pose from the robot's kinematics.

Frames: camera poses follow MuJoCo's camera convention (x right, y up, looking along -z), as
``data.cam_xpos``/``cam_xmat`` give them; the detectors work in OpenCV's (x right, y down, z
forward), converted here and nowhere else. Tag frame: :mod:`toro_envs.tags`. Intrinsics:
:func:`toro_envs.sensors.camera_intrinsics` from a MuJoCo camera's ``fovy`` and the image size.

Two detectors are wrapped: ``"pupil"`` (``pupil_apriltags``, the AprilTag 3 library) and
``"opencv"`` (``cv2.aruco`` with the AprilTag dictionary and subpixel corner refinement); both
give the tag's corners, and the pose comes from them in one way: ``cv2.solvePnP`` with
``SOLVEPNP_IPPE_SQUARE``, then :func:`face_up_fit` for a table's tag. ``benchmarks/bench_tags.py``
compares them on the same rendered images (640 x 480, 0.8-4 m, up to 60 deg off the normal): pupil
found the tag in 120 of 120 views with position errors at 1.5 m of at most 2.0 mm (opencv 118,
11.4 mm). The expert's default, ``"pupil+opencv"``, is pupil, and opencv on the same image where
pupil misses the tag: an object standing at the tag's outline in the image merges with its black
square in pupil's segmentation (GraspClutter-v0), where opencv's contours still close around it;
its pose is used for near tags only (:data:`FALLBACK_MAX_DISTANCE`), and a quad closed along an
object (a corner hidden) is rejected by its residual (:data:`MAX_REPROJECTION_PX`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pupil_apriltags
from scipy.optimize import least_squares

from toro_envs.scene import TableInfo
from toro_envs.spatial import rot_z
from toro_envs.tags import TAG_FAMILY, check_tag_id

BACKENDS = ("pupil", "opencv", "pupil+opencv")
#: A detected tag with a corner closer than this to the image border is treated as partly visible
#: (its quad may be cut by the border) [px].
BORDER_MARGIN_PX = 2.0
#: Weakest accepted decoding (pupil's ``decision_margin``: mean contrast of the data bits against
#: the decoding threshold, 0-255 grey levels); weaker decodes are likely misreads.
MIN_DECISION_MARGIN = 20.0
#: A table's tag lies face up: a measured normal further than this from world up is a wrong pose
#: (the flipped solution of a far, oblique tag), not a tilted table [deg]. In benchmarks/bench_tags.py
#: right poses were at most 6 deg off up to 2.5 m and 7 deg at 4 m; the rejected ones 29 and 60 deg.
MAX_TAG_TILT_DEG = 15.0
#: Corner refinement of the ``opencv`` backend. ``CORNER_REFINE_APRILTAG`` lost every tag that
#: pupil missed in GraspClutter-v0 (0 of 13 images of 8 seeds where an object stands at the tag's
#: outline in the image); subpixel refinement found them all, and is the most accurate of the
#: others (table frame at 1.5 m, 6 views: median 6.6 mm; none 23 mm, contour 26 mm; AprilTag's 0.3 mm).
OPENCV_CORNER_REFINEMENT = cv2.aruco.CORNER_REFINE_SUBPIX
#: The fallback's (opencv's, where pupil misses the tag) pose is used only for a tag this near [m]:
#: its corners are biased by the subpixel refinement, the table frame's error growing with the
#: distance (``benchmarks/bench_tags.py``, 30 views each: median / max 1.6 / 3.5 mm at 0.8 m,
#: 6.5 / 11.4 mm at 1.5 m, 27 / 49 mm at 2.5 m; pupil's 0.4 / 2.0 mm at 1.5 m). The clutter's
#: failed looks were 0.8-1.2 m from the tag.
FALLBACK_MAX_DISTANCE = 1.2
#: Largest RMS reprojection error [px] of the black square's corners under the face-up fit
#: (:func:`face_up_fit`): a larger one means a corner is not the tag's (hidden by an object, the
#: quad closed along the object's outline), and the pose is rejected rather than used. In
#: GraspClutter-v0 (seeds 314-447) whole tags fitted to 0.01-0.22 px (table frame within 2.5 mm);
#: tags with an object at a corner to 0.79 px (5.3 mm off), 1.45 px (55 mm), 1.9 and 2.2 px (10-11 mm).
MAX_REPROJECTION_PX = 1.0
#: OpenCV camera frame (x right, y down, z forward) in MuJoCo's camera frame (x right, y up, -z forward).
_CV_IN_MJ_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])


class _PupilDetector(pupil_apriltags.Detector):
    """``pupil_apriltags.Detector`` that frees the C detector before its tag family.

    pupil's own ``__del__`` frees the family first, and the detector's teardown then reads it
    (``quick_decode_uninit``): intermittent segfaults and heap corruption whenever a detector is
    collected (the fix of duckietown/lib-dt-apriltags#26 and #33 for the same code; reproduced here:
    1 in 3 runs of 300 create-detect-delete cycles crashed).
    """

    def __del__(self) -> None:
        if self.tag_detector_ptr is None:
            return
        self.libc.apriltag_detector_destroy.restype = None
        self.libc.apriltag_detector_destroy(self.tag_detector_ptr)
        self.libc.tag36h11_destroy.restype = None
        for tf in self.tag_families.values():  # only tag36h11 is ever created (TAG_FAMILY)
            self.libc.tag36h11_destroy(tf)
        self.tag_detector_ptr = None


@dataclass(frozen=True)
class TagDetection:
    """The result of looking for one tag id in one image.

    Attributes:
        found: whether the tag was seen whole and its pose estimated.
        reason: why not (empty when found), e.g. "no tag36h11 tag in the image".
        pose: the tag frame in the camera's frame (MuJoCo convention), or in world when
            :func:`detect_tag` got the camera's pose, (4, 4); None when not found.
        corners: the black square's corners in the image [px], (4, 2), in the order of
            :func:`square_corners`; None when not found.
        decision_margin: decoding strength (pupil's measure; the OpenCV backend reports nan).
        ids_seen: every tag id decoded in the image, found or not.
    """

    found: bool
    reason: str
    pose: np.ndarray | None = None
    corners: np.ndarray | None = None
    decision_margin: float = float("nan")
    ids_seen: tuple[int, ...] = ()


@dataclass(frozen=True)
class TableLocation:
    """The table found by its tag.

    Attributes:
        found: whether the table's tag was found.
        reason: why not (empty when found).
        pose: the table frame in world, (4, 4), level (z = world up; see :func:`locate_table`);
            None when not found.
        tag: the tag detection it came from (the full measured tag pose in world).
    """

    found: bool
    reason: str
    pose: np.ndarray | None
    tag: TagDetection


class TagDetector:
    """Finds ``tag36h11`` tags in RGB or grey images and estimates their poses.

    Args:
        backend: ``"pupil"``, ``"opencv"`` or ``"pupil+opencv"`` (pupil, then opencv on the same
            image where pupil does not find the tag; see the module docstring).
        quad_decimate: pupil's image decimation for quad finding; 1.0 (none) keeps small, far tags.
        threads: pupil's worker threads.
    """

    def __init__(self, backend: str = "pupil+opencv", quad_decimate: float = 1.0, threads: int = 1) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown tag detector backend {backend!r}; valid backends: {', '.join(BACKENDS)}")
        self.backend = backend
        if "pupil" in backend:
            # pupil_apriltags registers only the first family of a list: give exactly one
            self._pupil = _PupilDetector(families=TAG_FAMILY, nthreads=threads, quad_decimate=quad_decimate)
        if "opencv" in backend:
            params = cv2.aruco.DetectorParameters()
            params.cornerRefinementMethod = OPENCV_CORNER_REFINEMENT
            family = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
            self._aruco = cv2.aruco.ArucoDetector(family, params)

    def detect(self, image: np.ndarray, intrinsics: np.ndarray, tag_id: int, tag_size: float,
               camera_pose: np.ndarray | None = None) -> TagDetection:
        """Looks for tag ``tag_id`` of black-square width ``tag_size`` [m] in ``image``.

        Args:
            image: RGB (H, W, 3) or grey (H, W) uint8.
            intrinsics: K (3, 3) [px] (:func:`toro_envs.sensors.camera_intrinsics`).
            tag_id: the id wanted; other ids in the image give "not found".
            tag_size: width of the black square [m].
            camera_pose: the camera frame (MuJoCo convention) in world, (4, 4); None gives the
                pose in the camera frame.

        Returns:
            A :class:`TagDetection`; never a pose for a tag not seen whole.

        Raises:
            ValueError: an image that is not uint8 (H, W) or (H, W, 3), bad intrinsics or size.
        """
        grey = _grey(image)
        k = _check_intrinsics(intrinsics)
        tag_id = check_tag_id(tag_id)
        if not (np.isfinite(tag_size) and tag_size > 0):
            raise ValueError(f"tag_size is the black square's width in metres (> 0), got {tag_size!r}")
        found, fallback = self._found(grey, tag_id)
        ids = tuple(sorted(d[0] for d in found))
        if not found:
            return TagDetection(False, f"no {TAG_FAMILY} tag in the image")
        mine = [d for d in found if d[0] == tag_id]
        if not mine:
            return TagDetection(False, f"tag {tag_id} not in the image (saw ids {list(ids)})", ids_seen=ids)
        _, corners, margin = max(mine, key=lambda d: d[2] if np.isfinite(d[2]) else 0.0)
        h, w = grey.shape
        lo, hi = BORDER_MARGIN_PX, np.array([w - 1, h - 1]) - BORDER_MARGIN_PX
        if np.any(corners < lo) or np.any(corners > hi):
            return TagDetection(False, f"tag {tag_id} at the image border (partly visible)", ids_seen=ids)
        if np.isfinite(margin) and margin < MIN_DECISION_MARGIN:
            return TagDetection(False, f"tag {tag_id} decoded too weakly (decision margin {margin:.1f} < "
                                f"{MIN_DECISION_MARGIN})", ids_seen=ids)
        pose_cv = _square_pose(corners, k, tag_size)
        if pose_cv is None:
            return TagDetection(False, f"tag {tag_id}: no pose fits its corners", ids_seen=ids)
        if fallback and np.linalg.norm(pose_cv[:3, 3]) > FALLBACK_MAX_DISTANCE:
            return TagDetection(False, f"tag {tag_id} found only by opencv, {np.linalg.norm(pose_cv[:3, 3]):.1f} m "
                                f"away (its pose is used up to {FALLBACK_MAX_DISTANCE} m)", ids_seen=ids)
        pose = _CV_IN_MJ_CAMERA @ pose_cv
        if camera_pose is not None:
            pose = np.asarray(camera_pose, dtype=float) @ pose
        return TagDetection(True, "", pose=pose, corners=corners, decision_margin=margin, ids_seen=ids)

    def _found(self, grey: np.ndarray, tag_id: int) -> tuple[list[tuple], bool]:
        """The detections of the backend, and whether they are the fallback's: ``"pupil+opencv"``
        gives pupil's, and where they lack ``tag_id`` (an object at the tag's outline in the image,
        GraspClutter-v0 seed 402) those of opencv on the same image."""
        if self.backend == "opencv":
            return self._cv_detect(grey), False
        found = self._pupil_detect(grey)
        if self.backend == "pupil" or any(d[0] == tag_id for d in found):
            return found, False
        other = self._cv_detect(grey)
        return (other, True) if other else (found, False)

    def _pupil_detect(self, grey: np.ndarray) -> list[tuple]:
        """(id, corners (4, 2) in the order of :func:`square_corners`, decision margin) per detection.

        pupil's own pose estimate is not used: its ambiguity step ("more than one new minima
        found") is where the AprilTag library has corrupted the heap (AprilRobotics/apriltag#22,
        #130), and this process aborted twice in tests while it ran.
        """
        out = []
        for d in self._pupil.detect(grey):
            # pupil lists the corners from the drawn image's top-right, counter-clockwise in the image
            out.append((int(d.tag_id), np.asarray(d.corners, dtype=float)[[1, 0, 3, 2]], float(d.decision_margin)))
        return out

    def _cv_detect(self, grey: np.ndarray) -> list[tuple]:
        corners, ids, _ = self._aruco.detectMarkers(grey)
        if ids is None:
            return []
        return [(int(i), c.reshape(4, 2).astype(float), float("nan"))
                for c, i in zip(corners, ids.ravel(), strict=True)]


def _square_pose(corners: np.ndarray, k: np.ndarray, tag_size: float) -> np.ndarray | None:
    """The tag frame in the OpenCV camera frame (4, 4) from its corners (``SOLVEPNP_IPPE_SQUARE``),
    or None when the solver fails."""
    ok, rvec, tvec = cv2.solvePnP(square_corners(tag_size), corners, k, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return None
    pose = np.eye(4)
    pose[:3, :3] = cv2.Rodrigues(rvec)[0]
    pose[:3, 3] = tvec.ravel()
    return pose


def square_corners(tag_size: float) -> np.ndarray:
    """The black square's corners in the tag frame, (4, 3) [m]: the drawn image's top-left,
    top-right, bottom-right and bottom-left (the order of ``cv2.solvePnP``'s ``SOLVEPNP_IPPE_SQUARE``)."""
    h = tag_size / 2
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def _grey(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8 or not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise ValueError(f"image must be uint8 (H, W) grey or (H, W, 3) RGB, got {image.dtype} {image.shape}")
    return np.ascontiguousarray(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image)


def _check_intrinsics(k: np.ndarray) -> np.ndarray:
    k = np.asarray(k, dtype=float)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise ValueError(f"intrinsics must be a finite 3x3 pinhole matrix with positive focal lengths, got {k!r}")
    return k


def locate_table(detector: TagDetector, image: np.ndarray, intrinsics: np.ndarray, camera_pose: np.ndarray,
                 table: TableInfo) -> TableLocation:
    """The table frame in world from its tag in ``image``.

    Args:
        detector: a :class:`TagDetector`.
        image: the head camera's RGB image (H, W, 3) uint8.
        intrinsics: its K (3, 3) (:func:`toro_envs.sensors.camera_intrinsics`).
        camera_pose: the camera frame (MuJoCo convention) in world from the robot's kinematics, (4, 4).
        table: the table's stored semantics (tag id and size, the tag's pose in the table frame).

    Returns:
        A :class:`TableLocation`: found with the table frame in world, or not found with the reason.
        Tables stand level and their tags lie face up, so the frame comes from
        :func:`face_up_fit` (level, z = world up): the tilt is the least well measured part of a
        tag's full pose (up to 5.5 deg face on at 1.5 m, ``benchmarks/bench_tags.py``), and
        knowing it also improves the position. A tag whose full pose is more than
        :data:`MAX_TAG_TILT_DEG` from face up gives "not found".
    """
    tag = detector.detect(image, intrinsics, table.tag_id, table.tag_size, camera_pose=camera_pose)
    if not tag.found:
        return TableLocation(False, tag.reason, None, tag)
    tilt = float(np.degrees(np.arccos(np.clip(tag.pose[2, 2], -1.0, 1.0))))
    if tilt > MAX_TAG_TILT_DEG:
        return TableLocation(False, f"tag {table.tag_id} measured {tilt:.0f} deg from face up "
                             f"(> {MAX_TAG_TILT_DEG:.0f}): an unreliable pose", None, tag)
    face_up, rms = face_up_fit(tag.corners, intrinsics, camera_pose, table.tag_size, tag.pose)
    if rms > MAX_REPROJECTION_PX:
        return TableLocation(False, f"tag {table.tag_id}'s corners do not fit a face-up square (RMS {rms:.1f} px "
                             f"> {MAX_REPROJECTION_PX}): partly hidden", None, tag)
    return TableLocation(True, "", table.table_from_tag(face_up), tag)


def _face_up(x: np.ndarray) -> np.ndarray:
    """Pose (4, 4) at position x[:3] with heading x[3] [rad] about world z, z = world up."""
    pose = np.eye(4)
    pose[:3, :3] = rot_z(x[3])
    pose[:3, 3] = x[:3]
    return pose


def face_up_fit(corners: np.ndarray, intrinsics: np.ndarray, camera_pose: np.ndarray, tag_size: float,
                start: np.ndarray) -> tuple[np.ndarray, float]:
    """The pose (4, 4, world) of a tag lying face up (z = world up), fitted to its image corners.

    Position and heading (4 unknowns, 8 measurements) minimize the reprojection error [px] of the
    black square's corners, from the pose ``start`` (4, 4, world; the detector's full pose).
    Knowing the normal removes the tilt-depth coupling that dominates a far tag's error (median
    position error at 4 m 4.0 mm against 8.3 mm of the full pose, ``benchmarks/bench_tags.py``).

    Args:
        corners: detected corners (4, 2) [px] in the order of :func:`square_corners`.
        intrinsics: K (3, 3).
        camera_pose: the camera frame (MuJoCo convention) in world, (4, 4).
        tag_size: the black square's width [m].
        start: the pose to start from, (4, 4, world).

    Returns:
        The pose, and the RMS distance of the fitted corners from the detected ones [px].
    """
    world_in_cv = np.linalg.inv(np.asarray(camera_pose, dtype=float) @ _CV_IN_MJ_CAMERA)
    square = square_corners(tag_size)

    def residual(x: np.ndarray) -> np.ndarray:
        pose = world_in_cv @ _face_up(x)
        uvw = (square @ pose[:3, :3].T + pose[:3, 3]) @ np.asarray(intrinsics).T
        return (uvw[:, :2] / uvw[:, 2:] - corners).ravel()

    x0 = np.array([*start[:3, 3], np.arctan2(start[1, 0], start[0, 0])])
    fit = least_squares(residual, x0, x_scale=[0.01, 0.01, 0.01, 0.01])
    corner_errors = np.linalg.norm(fit.fun.reshape(4, 2), axis=1)
    return _face_up(fit.x), float(np.sqrt(np.mean(corner_errors ** 2)))
