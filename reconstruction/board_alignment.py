"""Metric scale and world frame from the ChArUco board.

1. detect ChArUco corners in every registered image (``reconstruction.board.detect_charuco``);
2. triangulate each corner from all registered views that see it, with the SfM
   cameras (rays in the SfM frame, least-squares closest point, reprojection check);
3. fit the similarity world_from_sfm (robust Umeyama) from the triangulated corners
   to the board's known corners (world frame of docs/CONTRACTS.md, mm);
4. apply it to the pycolmap model (poses and points) in place.

Pixel conventions: OpenCV (detector) puts the centre of the top-left pixel at
(0, 0), COLMAP at (0.5, 0.5); observations are shifted by +0.5 before they meet
COLMAP cameras.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.log import get_logger, progress
from reconstruction import tolerances as tol
from reconstruction.board import BoardSpec, chessboard_corners_in_world_mm, detect_charuco
from reconstruction.similarity import Similarity, robust_umeyama

log = get_logger("reconstruction.board_alignment")

OPENCV_TO_COLMAP_PX = 0.5


@dataclass
class CornerObservations:
    """ChArUco corners seen in registered images.

    image_ids (K,) int, corner_ids (K,) int, points_px (K, 2) COLMAP pixel convention.
    n_images_seeing_board: images with at least MIN_CHARUCO_CORNERS_PER_IMAGE corners.
    """

    image_ids: np.ndarray
    corner_ids: np.ndarray
    points_px: np.ndarray
    n_images_seeing_board: int


@dataclass
class BoardAlignment:
    """world_from_sfm maps SfM coordinates to world mm.  Residuals are world mm."""

    world_from_sfm: Similarity
    residual_rms_mm: float
    residual_max_mm: float
    n_corners: int                 # corners used in the final fit (inliers)
    n_corners_triangulated: int
    n_images: int                  # registered images that see the board
    n_observations: int            # corner observations behind the used corners
    details: dict = field(default_factory=dict)

    def report(self) -> dict:
        return {"residual_rms_mm": self.residual_rms_mm, "residual_max_mm": self.residual_max_mm,
                "corners_used": self.n_corners, "corners_triangulated": self.n_corners_triangulated,
                "images_used": self.n_images, "observations_used": self.n_observations,
                "scale_mm_per_sfm_unit": self.world_from_sfm.scale, **self.details}


def detect_corners(reconstruction, image_dir: Path, spec: BoardSpec,
                   detections: dict | None = None) -> CornerObservations:
    """Board corners in every registered image of ``reconstruction`` (pycolmap.Reconstruction).

    detections: optional name -> BoardDetection found earlier (reconstruction.board_pairs) on the
    same working images; images missing from it are detected here.
    """
    import cv2

    ids_img, ids_corner, pts = [], [], []
    seeing = 0
    reg = sorted(reconstruction.reg_image_ids())
    detections = detections or {}
    for image_id in progress(reg, len(reg), "board corners in registered images", log):
        image = reconstruction.image(image_id)
        if image.name in detections:
            corner_ids, corners_px = detections[image.name].corner_ids, detections[image.name].corners_px
        else:
            gray = cv2.imread(str(Path(image_dir) / image.name), cv2.IMREAD_GRAYSCALE)
            if gray is None:
                continue
            det = detect_charuco(gray, spec)
            corner_ids, corners_px = det["corner_ids"], det["corners_px"]
        n = len(corner_ids)
        if n < tol.MIN_CHARUCO_CORNERS_PER_IMAGE:
            continue
        seeing += 1
        ids_img.append(np.full(n, image_id))
        ids_corner.append(corner_ids)
        pts.append(corners_px + OPENCV_TO_COLMAP_PX)
    if not ids_img:
        return CornerObservations(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2)), 0)
    return CornerObservations(np.concatenate(ids_img), np.concatenate(ids_corner), np.vstack(pts), seeing)


def _rays(reconstruction, image_ids: np.ndarray, points_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera centres (K, 3) and unit ray directions (K, 3) in the SfM frame for pixel observations."""
    centres = np.empty((len(image_ids), 3))
    dirs = np.empty((len(image_ids), 3))
    for image_id in np.unique(image_ids):
        sel = image_ids == image_id
        image = reconstruction.image(int(image_id))
        cam_from_world = image.cam_from_world()
        r = cam_from_world.rotation.matrix()
        xy = image.camera.cam_from_img(points_px[sel])             # (k, 2) normalised, undistorted
        d_cam = np.hstack([xy, np.ones((len(xy), 1))])
        dirs[sel] = d_cam @ r                                      # R^T d for each row
        centres[sel] = image.projection_center()
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return centres, dirs


def _closest_point(centres: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Least-squares point closest to K rays: solve sum (I - d d^T)(X - c) = 0.  (K,3),(K,3) -> (3,)."""
    proj = np.eye(3)[None] - dirs[:, :, None] * dirs[:, None, :]   # (K, 3, 3)
    a = proj.sum(0)
    b = (proj @ centres[:, :, None]).sum(0)[:, 0]
    return np.linalg.solve(a, b)


def _reprojection_px(reconstruction, image_ids: np.ndarray, points_px: np.ndarray, x_sfm: np.ndarray) -> np.ndarray:
    err = np.full(len(image_ids), np.inf)
    for k, image_id in enumerate(image_ids):
        image = reconstruction.image(int(image_id))
        p_cam = image.cam_from_world() * x_sfm
        if p_cam[2] <= 0:
            continue
        uv = image.camera.img_from_cam(p_cam.reshape(1, 3))
        err[k] = float(np.linalg.norm(uv[0] - points_px[k]))
    return err


def triangulate_corners(reconstruction, obs: CornerObservations) -> dict[str, np.ndarray]:
    """Triangulate every corner seen in >= MIN_CORNER_VIEWS images.

    Returns {"corner_ids": (M,), "points_sfm": (M, 3), "n_views": (M,), "max_reproj_px": (M,)}.
    Observations reprojecting worse than MAX_CORNER_REPROJ_PX are dropped and the corner is
    re-triangulated once; corners whose rays span less than MIN_CORNER_TRIANGULATION_DEG are dropped.
    """
    centres, dirs = _rays(reconstruction, obs.image_ids, obs.points_px)
    out = {"corner_ids": [], "points_sfm": [], "n_views": [], "max_reproj_px": []}
    cos_min = np.cos(np.radians(tol.MIN_CORNER_TRIANGULATION_DEG))
    for cid in np.unique(obs.corner_ids):
        sel = np.flatnonzero(obs.corner_ids == cid)
        for _ in range(2):
            if len(sel) < tol.MIN_CORNER_VIEWS:
                break
            x = _closest_point(centres[sel], dirs[sel])
            err = _reprojection_px(reconstruction, obs.image_ids[sel], obs.points_px[sel], x)
            good = err <= tol.MAX_CORNER_REPROJ_PX
            if good.all():
                break
            sel = sel[good]
        if len(sel) < tol.MIN_CORNER_VIEWS:
            continue
        rays = (x[None] - centres[sel])
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        if (rays @ rays.T).min() > cos_min:          # widest pair of rays too narrow: depth ill-defined
            continue
        out["corner_ids"].append(int(cid))
        out["points_sfm"].append(x)
        out["n_views"].append(len(sel))
        out["max_reproj_px"].append(float(err[np.isfinite(err)].max()) if np.isfinite(err).any() else np.inf)
    return {"corner_ids": np.asarray(out["corner_ids"], int),
            "points_sfm": np.asarray(out["points_sfm"], float).reshape(-1, 3),
            "n_views": np.asarray(out["n_views"], int),
            "max_reproj_px": np.asarray(out["max_reproj_px"], float)}


def board_text(spec: BoardSpec) -> str:
    return (f"board {spec.dictionary} {spec.squares_x}x{spec.squares_y} squares of {spec.square_mm:g} mm, "
            f"markers {spec.marker_mm:g} mm")


def fit_board_similarity(corner_ids: np.ndarray, points_sfm: np.ndarray, spec: BoardSpec,
                         max_residual_mm: float) -> tuple[Similarity, np.ndarray, np.ndarray]:
    """Robust Umeyama world_from_sfm from triangulated corners to the board's corners.

    Returns (similarity, inlier mask (M,), residuals (M,) mm).  Raises InputError when the
    corners are too few, too many are outliers or the inlier RMS exceeds ``max_residual_mm``:
    all three mean the board in the photos is not the configured one.
    """
    if len(corner_ids) < tol.MIN_ALIGNMENT_CORNERS:
        raise InputError(f"board: only {len(corner_ids)} board corners could be triangulated; expected at least "
                         f"{tol.MIN_ALIGNMENT_CORNERS} ({board_text(spec)}: check the dictionary and size)")
    world = chessboard_corners_in_world_mm(spec)
    if corner_ids.max() >= len(world):
        raise InputError(f"board: corner id {int(corner_ids.max())} does not exist on {board_text(spec)}")
    target = world[corner_ids]
    sim, inliers = robust_umeyama(points_sfm, target)
    residuals = np.linalg.norm(sim.apply(points_sfm) - target, axis=1)
    rms = float(np.sqrt(np.mean(residuals[inliers] ** 2)))
    share = float(inliers.mean())
    if rms > max_residual_mm or share < tol.MIN_ALIGNMENT_INLIER_REL:
        raise InputError(f"board: alignment residual {rms:.2f} mm RMS with {share:.0%} of {len(inliers)} corners "
                         f"consistent; expected <= {max_residual_mm:g} mm (reconstruction.max_board_residual_mm) "
                         f"and >= {tol.MIN_ALIGNMENT_INLIER_REL:.0%}: the photos do not show {board_text(spec)}")
    return sim, inliers, residuals


def align_to_board(reconstruction, image_dir: Path, spec: BoardSpec, max_residual_mm: float,
                   min_board_images: int, detections: dict | None = None) -> BoardAlignment:
    """Detect, triangulate and fit; raises InputError for a board that is missing or does not match."""
    obs = detect_corners(reconstruction, image_dir, spec, detections)
    if obs.n_images_seeing_board < min_board_images:
        raise InputError(f"board: only {obs.n_images_seeing_board} of {reconstruction.num_reg_images()} registered "
                         f"photos show the board; expected at least {min_board_images} "
                         f"(reconstruction.min_board_images) — check {board_text(spec)} against the printed board")
    tri = triangulate_corners(reconstruction, obs)
    sim, inliers, residuals = fit_board_similarity(tri["corner_ids"], tri["points_sfm"], spec, max_residual_mm)
    used_ids = set(tri["corner_ids"][inliers].tolist())
    used_obs = int(np.isin(obs.corner_ids, list(used_ids)).sum())
    used_images = int(len(np.unique(obs.image_ids[np.isin(obs.corner_ids, list(used_ids))])))
    result = BoardAlignment(
        world_from_sfm=sim,
        residual_rms_mm=float(np.sqrt(np.mean(residuals[inliers] ** 2))),
        residual_max_mm=float(residuals[inliers].max()),
        n_corners=int(inliers.sum()), n_corners_triangulated=int(len(inliers)),
        n_images=used_images, n_observations=used_obs,
        details={"images_seeing_board": obs.n_images_seeing_board, "corners_on_board": spec.n_corners,
                 "residual_all_rms_mm": float(np.sqrt(np.mean(residuals ** 2)))})
    log.info("board alignment: %d corners from %d images (%d observations), residual %.3f mm RMS "
             "(max %.3f mm), scale %.4g mm per SfM unit", result.n_corners, result.n_images, used_obs,
             result.residual_rms_mm, result.residual_max_mm, sim.scale)
    return result


def to_pycolmap_sim3d(sim: Similarity):
    """pycolmap.Sim3d of a Similarity (new_from_old)."""
    import pycolmap

    return pycolmap.Sim3d(float(sim.scale), pycolmap.Rotation3d(np.asarray(sim.rotation, float)),
                          np.asarray(sim.translation, float).reshape(3, 1))


def transform_model(reconstruction, world_from_sfm: Similarity) -> None:
    """Move a pycolmap model (camera poses and points) into the world frame, in place."""
    reconstruction.transform(to_pycolmap_sim3d(world_from_sfm))
