"""The printable board: 1:1 SVG whose rasterisation OpenCV detects as the configured board."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest

from reconstruction.board import BoardSpec, make_charuco_board
from reconstruction.board_print import PAGE_MARGIN_MM, board_rects, board_svg, write_board_svg
from pipeline.errors import InputError


def _rasterise(spec: BoardSpec, px_per_mm: int = 4, margin_mm: float = 10.0) -> np.ndarray:
    size = (int((spec.height_mm + 2 * margin_mm) * px_per_mm), int((spec.width_mm + 2 * margin_mm) * px_per_mm))
    image = np.full(size, 255, np.uint8)
    for r in board_rects(spec):
        x0, y0 = round((r.x_mm + margin_mm) * px_per_mm), round((r.y_mm + margin_mm) * px_per_mm)
        x1, y1 = round((r.x_mm + r.w_mm + margin_mm) * px_per_mm), round((r.y_mm + r.h_mm + margin_mm) * px_per_mm)
        image[y0:y1, x0:x1] = 0
    return image


@pytest.mark.parametrize("spec", [
    BoardSpec("DICT_5X5_100", 7, 5, 40, 30),
    BoardSpec("DICT_4X4_50", 6, 8, 25, 18),
    BoardSpec("DICT_APRILTAG_36h11", 5, 5, 30, 22),
])
def test_rasterised_svg_is_detected_as_the_board(spec):
    px_per_mm = 4
    image = _rasterise(spec, px_per_mm)
    reference = make_charuco_board(spec).generateImage((image.shape[1], image.shape[0]), marginSize=10 * px_per_mm)
    # same drawing as OpenCV's own image, up to edge pixels
    assert np.mean(image != reference) < 0.01
    detector = cv2.aruco.CharucoDetector(make_charuco_board(spec))
    corners, ids, _, _ = detector.detectBoard(image)
    assert ids is not None and len(ids) == spec.n_corners
    # corner k of the board sits at its object point (mm) -> page pixels
    obj = make_charuco_board(spec).getChessboardCorners()[ids.ravel(), :2]
    expected = (obj + 10.0) * px_per_mm - 0.5
    assert np.max(np.abs(corners.reshape(-1, 2) - expected)) < 1.0


def test_svg_is_one_to_one_in_mm(tmp_path):
    spec = BoardSpec("DICT_5X5_100", 7, 5, 40, 30)
    path = write_board_svg(spec, tmp_path / "board.svg")
    root = ET.parse(path).getroot()
    assert root.get("width").endswith("mm")
    width = float(root.get("width")[:-2])
    assert width == pytest.approx(280 + 2 * PAGE_MARGIN_MM)
    assert root.get("viewBox").split()[2] == root.get("width")[:-2]
    assert "100 mm" in board_svg(spec)


def test_svg_path_must_end_in_svg(tmp_path):
    with pytest.raises(InputError, match="board.pdf: the board is written as SVG"):
        write_board_svg(BoardSpec("DICT_5X5_100", 7, 5, 40, 30), tmp_path / "board.pdf")
