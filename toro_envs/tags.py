"""AprilTag images (family ``tag36h11``) for the tables' markers, drawn with OpenCV's ``aruco`` module.

A tag36h11 tag is 6 x 6 data cells inside a one-cell black border (8 x 8 cells, the "black square"
whose width is the tag size of detectors such as ``pupil_apriltags``), printed on a white margin.
:func:`tag_image` draws the printed sheet: the black square with a white margin of
:data:`WHITE_MARGIN_CELLS` cells on every side.

Frames. The tag frame has its origin at the centre of the black square on the printed surface, x
to the right and y up of the image as drawn, z out of the printed side (toward a viewer). A sheet
lying face up on a table has z up.
"""

from __future__ import annotations

import cv2
import numpy as np

TAG_FAMILY = "tag36h11"
#: Number of tags in the family (valid ids 0 .. TAG_COUNT - 1).
TAG_COUNT = 587
#: Cells across the black square: 6 data cells plus a one-cell black border.
BLACK_SQUARE_CELLS = 8
#: White margin around the black square [cells]; the detector needs at least one.
WHITE_MARGIN_CELLS = 1


def check_tag_id(tag_id: int) -> int:
    """The id as an int, or a ValueError that names the valid range."""
    if isinstance(tag_id, bool) or not isinstance(tag_id, (int, np.integer)) or not 0 <= tag_id < TAG_COUNT:
        raise ValueError(f"tag id must be an integer in [0, {TAG_COUNT - 1}] ({TAG_FAMILY}), got {tag_id!r}")
    return int(tag_id)


def sheet_width(tag_size: float) -> float:
    """Width of the printed sheet [m] (black square plus white margin) of a tag of ``tag_size`` [m]."""
    return tag_size * (BLACK_SQUARE_CELLS + 2 * WHITE_MARGIN_CELLS) / BLACK_SQUARE_CELLS


def tag_image(tag_id: int, px_per_cell: int = 16) -> np.ndarray:
    """The printed tag: black square and white margin, (N, N) uint8 with N = 10 ``px_per_cell``.

    Row 0 is the top of the image (the tag frame's +y side), column 0 its left (-x side).

    Raises:
        ValueError: an id outside the family, or ``px_per_cell`` < 1.
    """
    tag_id = check_tag_id(tag_id)
    if int(px_per_cell) < 1:
        raise ValueError(f"px_per_cell must be a positive integer, got {px_per_cell!r}")
    ppc = int(px_per_cell)
    family = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    square = cv2.aruco.generateImageMarker(family, tag_id, BLACK_SQUARE_CELLS * ppc, borderBits=1)
    return np.pad(square, WHITE_MARGIN_CELLS * ppc, constant_values=255)
