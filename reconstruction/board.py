"""ChArUco board definitions shared by the synthetic generator and the reconstruction.

Frames (see docs/CONTRACTS.md):

* **board_cv** -- OpenCV's board object frame (``CharucoBoard.getChessboardCorners``,
  ``getObjPoints``): origin at the top-left corner of the chessboard as drawn by
  ``generateImage``, x to the right, y *down*, z *into* the printed face; mm.
* **world** -- origin at the chessboard centre, x along the columns (left to right
  in ``generateImage``), y from the bottom row to the top row, z out of the printed
  face (towards the arm); mm.  ``world = (x_cv - W/2, H/2 - y_cv, -z_cv)`` with
  ``W = squares_x * square_mm`` and ``H = squares_y * square_mm``.

Pixel convention of :func:`detect_charuco` and :func:`board_image`: OpenCV's (the
centre of the top-left pixel is (0, 0)).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from pipeline.config import validate_section
from pipeline.errors import InputError

BOARD_KEYS = ("dictionary", "squares_x", "squares_y", "square_mm", "marker_mm")
INTEGRAL_TOLERANCE = 1e-6  # |v - round(v)| below this counts as a whole number of pixels


def dictionary_names() -> list[str]:
    """Names of OpenCV's predefined ArUco/AprilTag dictionaries (``DICT_*``), sorted."""
    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int))


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: OpenCV dictionary name, squares along x (columns) and y (rows), sizes in mm."""

    dictionary: str
    squares_x: int
    squares_y: int
    square_mm: float
    marker_mm: float

    def __post_init__(self) -> None:
        # the schema's board section checks types and ranges, the rules here what it cannot express
        checked = validate_section("board", {k: getattr(self, k) for k in BOARD_KEYS})
        for key in ("squares_x", "squares_y"):
            object.__setattr__(self, key, int(checked[key]))
        for key in ("square_mm", "marker_mm"):
            object.__setattr__(self, key, float(checked[key]))
        if self.dictionary not in dictionary_names():
            raise InputError(f"board.dictionary: {self.dictionary!r} is unknown; expected an OpenCV predefined "
                             f"dictionary such as DICT_5X5_100, DICT_6X6_250 or DICT_APRILTAG_36h11")
        available = len(aruco_dictionary(self.dictionary).bytesList)
        if self.n_markers > available:
            raise InputError(f"board: {self.squares_x}x{self.squares_y} squares need {self.n_markers} markers but "
                             f"{self.dictionary} has {available}; expected a larger dictionary or fewer squares")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "BoardSpec":
        """Build from a config mapping with exactly the keys of :data:`BOARD_KEYS`; InputError otherwise."""
        checked = validate_section("board", d)
        return cls(**{k: checked[k] for k in BOARD_KEYS})

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @property
    def width_mm(self) -> float:
        """Chessboard extent W along world x (mm)."""
        return self.squares_x * self.square_mm

    @property
    def height_mm(self) -> float:
        """Chessboard extent H along world y (mm)."""
        return self.squares_y * self.square_mm

    @property
    def n_markers(self) -> int:
        """Markers on the board (one in every white square): floor(squares_x * squares_y / 2)."""
        return self.squares_x * self.squares_y // 2

    @property
    def n_corners(self) -> int:
        """Inner chessboard (ChArUco) corners: (squares_x - 1) * (squares_y - 1)."""
        return (self.squares_x - 1) * (self.squares_y - 1)


def aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def make_charuco_board(spec: BoardSpec) -> cv2.aruco.CharucoBoard:
    """The OpenCV board of ``spec`` (object points in mm, board_cv frame, non-legacy pattern)."""
    return cv2.aruco.CharucoBoard((spec.squares_x, spec.squares_y), spec.square_mm, spec.marker_mm,
                                  aruco_dictionary(spec.dictionary))


def world_from_board_cv(spec: BoardSpec) -> np.ndarray:
    """(4, 4) rigid transform p_world = T @ [p_cv, 1]: x - W/2, H/2 - y, -z (a rotation of pi about x)."""
    return np.array([[1.0, 0.0, 0.0, -spec.width_mm / 2.0],
                     [0.0, -1.0, 0.0, spec.height_mm / 2.0],
                     [0.0, 0.0, -1.0, 0.0],
                     [0.0, 0.0, 0.0, 1.0]])


def _to_world(spec: BoardSpec, points_cv_mm: np.ndarray) -> np.ndarray:
    T = world_from_board_cv(spec)
    p = np.asarray(points_cv_mm, dtype=np.float64).reshape(-1, 3)
    return p @ T[:3, :3].T + T[:3, 3]


def chessboard_corners_in_world_mm(spec: BoardSpec) -> np.ndarray:
    """(M, 3) ChArUco corners in the world frame (mm, z = 0), row k = corner id k, M = spec.n_corners."""
    return _to_world(spec, make_charuco_board(spec).getChessboardCorners())


def marker_corners_in_world_mm(spec: BoardSpec) -> tuple[np.ndarray, np.ndarray]:
    """Marker ids (K,) and their corners (K, 4, 3) in the world frame (mm), in OpenCV's corner order
    (top-left, top-right, bottom-right, bottom-left as drawn by ``generateImage``)."""
    board = make_charuco_board(spec)
    ids = np.asarray(board.getIds(), dtype=np.int64).reshape(-1)
    corners = np.stack([_to_world(spec, c) for c in board.getObjPoints()])
    return ids, corners


def board_image(spec: BoardSpec, px_per_mm: float, margin_mm: float) -> np.ndarray:
    """(rows, cols) uint8 board exactly as ``CharucoBoard.generateImage`` draws it, with a white margin.

    rows = (H + 2 margin) px_per_mm, cols = (W + 2 margin) px_per_mm.  ``square_mm * px_per_mm`` and
    ``margin_mm * px_per_mm`` must be whole numbers (InputError otherwise), so that OpenCV's drawing is
    exact: pixel (col, row) (centre at col + 0.5, row + 0.5 from the image corner) covers board_cv
    x in [col, col + 1) / px_per_mm - margin_mm, y likewise.  See :func:`texture_px_per_mm`.
    """
    square_px = spec.square_mm * px_per_mm
    margin_px = margin_mm * px_per_mm
    for name, value in (("square_mm * px_per_mm", square_px), ("margin_mm * px_per_mm", margin_px)):
        if value < 0 or abs(value - round(value)) > INTEGRAL_TOLERANCE:
            raise InputError(f"board image: {name} = {value:g} px; expected a whole number of pixels")
    square_px, margin_px = int(round(square_px)), int(round(margin_px))
    cols = spec.squares_x * square_px + 2 * margin_px
    rows = spec.squares_y * square_px + 2 * margin_px
    img = make_charuco_board(spec).generateImage((cols, rows), marginSize=margin_px, borderBits=1)
    return np.ascontiguousarray(img, dtype=np.uint8)


def texture_px_per_mm(spec: BoardSpec, target_px_per_mm: float) -> float:
    """A scale near ``target_px_per_mm`` that gives a whole number of pixels per square (for board_image)."""
    return max(1, round(spec.square_mm * target_px_per_mm)) / spec.square_mm


def detect_charuco(image: np.ndarray, spec: BoardSpec) -> dict[str, np.ndarray]:
    """Detect the board in a grey or RGB uint8 image (OpenCV pixel convention).

    Returns {"corner_ids": (n,) int, "corners_px": (n, 2) float, "marker_ids": (k,) int,
    "marker_corners_px": (k, 4, 2) float}; empty arrays when nothing is found.
    """
    img = np.asarray(image)
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
    detector = cv2.aruco.CharucoDetector(make_charuco_board(spec))
    ch_corners, ch_ids, m_corners, m_ids = detector.detectBoard(gray)
    out = {
        "corner_ids": np.zeros(0, np.int64) if ch_ids is None else np.asarray(ch_ids, np.int64).reshape(-1),
        "corners_px": np.zeros((0, 2)) if ch_corners is None else np.asarray(ch_corners, np.float64).reshape(-1, 2),
        "marker_ids": np.zeros(0, np.int64) if m_ids is None else np.asarray(m_ids, np.int64).reshape(-1),
        "marker_corners_px": np.zeros((0, 4, 2)) if m_corners is None or len(m_corners) == 0
        else np.asarray(m_corners, np.float64).reshape(-1, 4, 2),
    }
    return out
