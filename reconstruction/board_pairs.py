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

import dataclasses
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


def focal_from_board(images: list[WorkingImage], detections: dict[str, BoardDetection],
                     spec: BoardSpec) -> list[WorkingImage]:
    """Replace guessed focal priors (no EXIF, no config) by a calibration on the board corners.

    Per image size: cv2.calibrateCamera over the (up to 20) photos with the most corners, principal
    point at the centre, square pixels, no distortion — only f is free.  A phone photo without EXIF
    otherwise starts SfM from 1.2 x the longest side, which can be 30 % off.  Images whose prior came
    from EXIF or the config keep it.
    """
    import cv2

    world = chessboard_corners_in_world_mm(spec).astype(np.float32)
    out = list(images)
    sizes = {(im.width, im.height) for im in images if im.focal_source == "default"}
    for w, h in sizes:
        group = [k for k, im in enumerate(images) if (im.width, im.height) == (w, h) and im.focal_source == "default"]
        usable = sorted((k for k in group if images[k].name in detections
                         and len(detections[images[k].name].corner_ids) >= 6),
                        key=lambda k: -len(detections[images[k].name].corner_ids))[:20]
        if len(usable) < 3:
            continue
        obj = [world[detections[images[k].name].corner_ids] for k in usable]
        img = [detections[images[k].name].corners_px.astype(np.float32) for k in usable]
        f0 = images[usable[0]].focal_px
        k0 = np.array([[f0, 0, w / 2 - 0.5], [0, f0, h / 2 - 0.5], [0, 0, 1]])
        flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_PRINCIPAL_POINT | cv2.CALIB_FIX_ASPECT_RATIO
                 | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3)
        try:
            rms, k, *_ = cv2.calibrateCamera(obj, img, (w, h), k0, np.zeros(5), flags=flags)
        except cv2.error:
            continue
        f = float(k[0, 0])
        if not (np.isfinite(f) and 0.3 * max(w, h) < f < 5 * max(w, h)) or rms > tol.MAX_CORNER_REPROJ_PX * 2:
            continue
        log.info("focal length from the board for %dx%d photos: %.1f px (was %.1f px, %d photos, %.2f px RMS)",
                 w, h, f, f0, len(usable), rms)
        for k in group:
            out[k] = dataclasses.replace(images[k], focal_px=f, focal_source="board")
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
