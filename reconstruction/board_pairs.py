"""Image pairs to match, guided by the board: a cheap stand-in for image retrieval.

Every photo shows the ChArUco board, so before SfM each photo's pose can be
guessed from the board alone (solvePnP with the focal-length prior).  The pose
only has to be good enough to rank neighbours: images whose viewing directions
onto the scene are close share the most surface.  Matching each image with its
BOARD_PAIR_NEIGHBOURS nearest views instead of all others cuts the pairs of a
40-photo set from 780 to about 250, the largest cost of SfM on a CPU.  Photos
without a board pose are matched with every other photo; a pair graph that
falls apart falls back to exhaustive matching.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.log import get_logger, progress
from reconstruction import tolerances as tol
from reconstruction.board import BoardSpec, chessboard_corners_in_world_mm, detect_charuco
from reconstruction.photos import WorkingImage

log = get_logger("reconstruction.board_pairs")


@dataclass
class BoardDetection:
    """ChArUco corners of one working image: corner_ids (n,), corners_px (n, 2) OpenCV pixel convention."""

    corner_ids: np.ndarray
    corners_px: np.ndarray


def detect_board(image_dir: Path, images: list[WorkingImage], spec: BoardSpec) -> dict[str, BoardDetection]:
    """Board corners of every working image (images with fewer than MIN_CHARUCO_CORNERS_PER_IMAGE are left out)."""
    import cv2

    out = {}
    for im in progress(images, len(images), "board detection", log):
        grey = cv2.imread(str(Path(image_dir) / im.name), cv2.IMREAD_GRAYSCALE)
        if grey is None:
            continue
        det = detect_charuco(grey, spec)
        if len(det["corner_ids"]) >= tol.MIN_CHARUCO_CORNERS_PER_IMAGE:
            out[im.name] = BoardDetection(det["corner_ids"], det["corners_px"])
    return out


def board_poses(images: list[WorkingImage], detections: dict[str, BoardDetection],
                spec: BoardSpec) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Rough world_from_cam guesses from the board: name -> (camera centre (3,), optical axis (3,)) in world mm."""
    import cv2

    world = chessboard_corners_in_world_mm(spec)
    out = {}
    for im in images:
        det = detections.get(im.name)
        if det is None or len(det.corner_ids) < 6:
            continue
        k = np.array([[im.focal_px, 0, im.width / 2 - 0.5], [0, im.focal_px, im.height / 2 - 0.5], [0, 0, 1]])
        ok, rvec, tvec = cv2.solvePnP(world[det.corner_ids].astype(np.float64), det.corners_px.astype(np.float64),
                                      k, None, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            continue
        r = cv2.Rodrigues(rvec)[0]
        centre = -r.T @ tvec.reshape(3)
        if centre[2] <= 0:          # behind the printed face: a mirrored solution
            continue
        out[im.name] = (centre, r[2].copy())
    return out


def _scene_centre(poses: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Least-squares point closest to all optical axes (what the photographer aimed at)."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for c, d in poses:
        p = np.eye(3) - np.outer(d, d)
        a += p
        b += p @ c
    return np.linalg.lstsq(a, b, rcond=None)[0]


def _connected(n: int, pairs: set[tuple[int, int]]) -> bool:
    parent = list(range(n))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for i, j in pairs:
        parent[find(i)] = find(j)
    return len({find(i) for i in range(n)}) == 1


def board_guided_pairs(names: list[str], poses: dict[str, tuple[np.ndarray, np.ndarray]],
                       neighbours: int = tol.BOARD_PAIR_NEIGHBOURS) -> list[tuple[str, str]] | None:
    """Each image with its ``neighbours`` closest views (angle between the directions from the scene
    centre to the cameras); images without a pose with all.  None when the pairs do not connect all images."""
    n = len(names)
    idx = [i for i, nm in enumerate(names) if nm in poses]
    if len(idx) < 3:
        return None
    centre = _scene_centre([poses[names[i]] for i in idx])
    dirs = np.array([poses[names[i]][0] - centre for i in idx])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    cosang = dirs @ dirs.T
    np.fill_diagonal(cosang, -np.inf)
    pairs: set[tuple[int, int]] = set()
    for row, i in enumerate(idx):
        for col in np.argsort(-cosang[row], kind="stable")[:neighbours]:
            j = idx[int(col)]
            pairs.add((min(i, j), max(i, j)))
    without = sorted(set(range(n)) - set(idx))
    for i in without:
        for j in range(n):
            if j != i:
                pairs.add((min(i, j), max(i, j)))
    if not _connected(n, pairs):
        return None
    return [(names[i], names[j]) for i, j in sorted(pairs)]
