"""reconstruction.board: specs, world-frame corners, the drawn board and its detection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipeline.errors import InputError
from reconstruction.board import (BoardSpec, board_image, chessboard_corners_in_world_mm, detect_charuco,
                                  make_charuco_board, marker_corners_in_world_mm, texture_px_per_mm,
                                  world_from_board_cv)

DEFAULT = {"dictionary": "DICT_5X5_100", "squares_x": 7, "squares_y": 5, "square_mm": 40, "marker_mm": 30}
BOARDS = [
    BoardSpec(**DEFAULT),
    BoardSpec("DICT_4X4_50", 5, 7, 30.0, 22.0),         # portrait, odd x odd
    BoardSpec("DICT_6X6_250", 8, 6, 25.0, 18.0),        # even x even
    BoardSpec("DICT_APRILTAG_36h11", 6, 4, 36.5, 27.0),  # AprilTag, non-integer mm per square
    BoardSpec("DICT_7X7_1000", 4, 3, 50.0, 40.0),
]


def test_from_dict_round_trip_and_errors():
    spec = BoardSpec.from_dict(DEFAULT)
    assert spec == BoardSpec.from_dict(spec.to_dict())
    assert (spec.width_mm, spec.height_mm, spec.n_markers, spec.n_corners) == (280.0, 200.0, 17, 24)
    with pytest.raises(InputError, match="expected an OpenCV predefined dictionary such as DICT_5X5_100"):
        BoardSpec.from_dict({**DEFAULT, "dictionary": "DICT_9X9_7"})
    with pytest.raises(InputError, match="unknown key 'colour'"):
        BoardSpec.from_dict({**DEFAULT, "colour": 1})
    with pytest.raises(InputError, match="missing key 'marker_mm'"):
        BoardSpec.from_dict({k: v for k, v in DEFAULT.items() if k != "marker_mm"})
    with pytest.raises(InputError, match="must be smaller than board.square_mm"):
        BoardSpec.from_dict({**DEFAULT, "marker_mm": 40})
    with pytest.raises(InputError, match="squares_x"):
        BoardSpec.from_dict({**DEFAULT, "squares_x": "seven"})
    with pytest.raises(InputError, match="markers but DICT_4X4_50 has 50"):
        BoardSpec.from_dict({**DEFAULT, "dictionary": "DICT_4X4_50", "squares_x": 11, "squares_y": 10})


@pytest.mark.parametrize("spec", BOARDS, ids=lambda s: f"{s.dictionary}-{s.squares_x}x{s.squares_y}")
def test_world_corners_match_opencv_object_points(spec):
    board = make_charuco_board(spec)
    cv_pts = np.asarray(board.getChessboardCorners(), float)
    world = chessboard_corners_in_world_mm(spec)
    assert world.shape == (spec.n_corners, 3)
    W, H = spec.width_mm, spec.height_mm
    np.testing.assert_allclose(world, np.c_[cv_pts[:, 0] - W / 2, H / 2 - cv_pts[:, 1], -cv_pts[:, 2]], atol=1e-9)
    # origin at the centre; corner 0 is the top-left inner corner (x < 0, y > 0); ids run along x first
    np.testing.assert_allclose(world[:, :2].mean(axis=0), 0.0, atol=1e-9)
    assert world[0, 0] < 0 < world[0, 1]
    np.testing.assert_allclose(world[1] - world[0], [spec.square_mm, 0, 0], atol=1e-9)
    np.testing.assert_allclose(world[spec.squares_x - 1] - world[0], [0, -spec.square_mm, 0], atol=1e-9)
    T = world_from_board_cv(spec)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    ids, corners = marker_corners_in_world_mm(spec)
    assert len(ids) == spec.n_markers and corners.shape == (spec.n_markers, 4, 3)
    side = np.linalg.norm(corners[:, 1] - corners[:, 0], axis=1)
    np.testing.assert_allclose(side, spec.marker_mm, atol=1e-9)


def _expected_px(spec: BoardSpec, ppm: float, margin_mm: float) -> np.ndarray:
    """(M, 2) OpenCV pixel positions of the corners in board_image (pixel centres on integers)."""
    w = chessboard_corners_in_world_mm(spec)
    return np.c_[(w[:, 0] + spec.width_mm / 2 + margin_mm) * ppm - 0.5,
                 (spec.height_mm / 2 - w[:, 1] + margin_mm) * ppm - 0.5]


@pytest.mark.parametrize("spec", BOARDS, ids=lambda s: f"{s.dictionary}-{s.squares_x}x{s.squares_y}")
def test_board_image_is_generate_image_and_detects_at_expected_pixels(spec):
    ppm = texture_px_per_mm(spec, 4.0)
    margin_px = 40
    margin = margin_px / ppm
    img = board_image(spec, ppm, margin)
    sq = round(spec.square_mm * ppm)
    assert img.shape == (spec.squares_y * sq + 2 * margin_px, spec.squares_x * sq + 2 * margin_px)
    direct = make_charuco_board(spec).generateImage((img.shape[1], img.shape[0]), marginSize=margin_px, borderBits=1)
    assert np.array_equal(img, direct)
    # the top-left square is black in OpenCV's (non-legacy) pattern
    assert img[margin_px + sq // 2, margin_px + sq // 2] == 0
    expected = _expected_px(spec, ppm, margin)
    det = detect_charuco(img, spec)
    assert sorted(det["corner_ids"]) == list(range(spec.n_corners))
    assert sorted(det["marker_ids"]) == sorted(marker_corners_in_world_mm(spec)[0])
    err = np.linalg.norm(det["corners_px"] - expected[det["corner_ids"]], axis=1)
    assert err.max() < 0.2, err.max()


@pytest.mark.parametrize("spec", BOARDS[:3], ids=lambda s: f"{s.dictionary}-{s.squares_x}x{s.squares_y}")
def test_detection_under_perspective_recovers_ids_and_positions(spec):
    """Warp the printed board by a known homography; corners must be found where H maps them."""
    ppm = texture_px_per_mm(spec, 4.0)
    img = board_image(spec, ppm, 10.0)
    h, w = img.shape
    src = np.float32([[0, 0], [w, 0], [w, h], [0, h]])
    dst = np.float32([[0.12 * w, 0.05 * h], [0.95 * w, 0.15 * h], [0.85 * w, 0.95 * h], [0.02 * w, 0.80 * h]])
    # cv2 maps pixel centres (OpenCV convention): map corner coordinates the same way
    H = cv2.getPerspectiveTransform(src - 0.5, dst - 0.5)
    warped = cv2.warpPerspective(img, H, (w, h), flags=cv2.INTER_LINEAR, borderValue=255)
    det = detect_charuco(warped, spec)
    assert len(det["corner_ids"]) >= spec.n_corners - 2
    exp = cv2.perspectiveTransform(_expected_px(spec, ppm, 10.0)[None].astype(np.float64), H)[0]
    err = np.linalg.norm(det["corners_px"] - exp[det["corner_ids"]], axis=1)
    assert np.median(err) < 0.3 and err.max() < 0.8, (np.median(err), err.max())


def test_board_image_rejects_fractional_pixels():
    spec = BoardSpec(**DEFAULT)
    with pytest.raises(InputError, match="whole number of pixels"):
        board_image(spec, 4.01, 10.0)
    assert texture_px_per_mm(spec, 4.01) == 4.0
