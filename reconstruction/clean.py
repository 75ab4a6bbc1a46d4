"""Cleaning: remove the board/table plane, statistical outliers and detached clusters.

Input and output clouds are in the world frame (mm, z up from the board or
the scan's base).  Every step returns a keep-mask so the caller can show what
was removed; the steps are deterministic (seeded RANSAC, Open3D's outlier
filter and DBSCAN on a voxel grid).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.log import get_logger
from reconstruction import tolerances as tol

log = get_logger("reconstruction.clean")


@dataclass
class CleanResult:
    """keep (N,) bool over the input points; plane (4,) [n, d] with n·x + d = 0, n·z > 0, or None."""

    keep: np.ndarray
    plane: np.ndarray | None
    counts: dict = field(default_factory=dict)


def fit_support_plane(points_mm: np.ndarray, seed: int = 0, iterations: int = 500,
                      sample: int = 50_000) -> np.ndarray | None:
    """RANSAC plane of the board/table under the arm, or None when there is none.

    points_mm: (N, 3) world mm.  Only near-horizontal planes (normal within
    PLANE_MAX_TILT_DEG of +z) with at least PLANE_MIN_INLIER_REL of the points and
    most of the rest above them qualify: the arm stands on the board, so the
    support is at the bottom; a flat patch on the side of the arm is not horizontal.
    Returns (4,) [nx, ny, nz, d], unit normal pointing up (+z), refined by least
    squares on its inliers.
    """
    rng = np.random.default_rng(seed)
    pts = points_mm if len(points_mm) <= sample else points_mm[rng.choice(len(points_mm), sample, replace=False)]
    if len(pts) < 3:
        return None
    # hypotheses from the lowest points: the support is at the bottom, and a board that holds only
    # a few % of a dense arm cloud would almost never be drawn three times from all points
    n_low = min(len(pts), max(100, int(tol.PLANE_SAMPLE_LOW_REL * len(pts))))
    low = pts[np.argpartition(pts[:, 2], n_low - 1)[:n_low]]
    tri = low[rng.integers(0, len(low), size=(iterations, 3))]                 # (I, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    normals = normals[ok] / norm[ok, None]
    normals *= np.sign(normals[:, 2:3] + 1e-12)                               # up
    offsets = -(normals * tri[ok, 0]).sum(1)
    cos_tilt = np.cos(np.radians(tol.PLANE_MAX_TILT_DEG))
    horizontal = normals[:, 2] >= cos_tilt
    normals, offsets = normals[horizontal], offsets[horizontal]
    if not len(normals):
        return None
    best, best_score = None, 0
    for start in range(0, len(normals), 64):                                  # chunked to bound memory
        dist = pts @ normals[start:start + 64].T + offsets[start:start + 64]  # (P, 64)
        inl = np.abs(dist) <= tol.PLANE_DISTANCE_MM
        above = dist > tol.PLANE_DISTANCE_MM
        below = dist < -tol.PLANE_DISTANCE_MM
        score = inl.sum(0)
        # the support plane has (almost) everything else above it
        valid = above.sum(0) >= 9 * below.sum(0)
        score = np.where(valid, score, 0)
        k = int(np.argmax(score))
        if score[k] > best_score:
            best_score, best = int(score[k]), start + k
    if best is None or best_score < max(tol.PLANE_MIN_INLIERS, tol.PLANE_MIN_INLIER_REL * len(pts)):
        return None
    n, d = normals[best], offsets[best]
    for _ in range(3):                                                        # least-squares refinement
        inl = np.abs(points_mm @ n + d) <= tol.PLANE_DISTANCE_MM
        q = points_mm[inl]
        c = q.mean(0)
        n = np.linalg.svd(q - c, full_matrices=False)[2][2]
        n = n if n[2] > 0 else -n
        d = -float(n @ c)
    if not _wider_than_what_stands_on_it(points_mm, n, d):
        return None
    return np.concatenate([n, [d]])


def _wider_than_what_stands_on_it(points_mm: np.ndarray, n: np.ndarray, d: float) -> bool:
    """A board or table reaches beyond the arm standing on it; a plane through the arm's own bottom
    (the rim of a scan cut open, a slanted section) only touches a ring of the arm.  True when the
    in-plane bounding box of the inliers is PLANE_MIN_SPREAD times the area of the slab above
    (PLANE_MARGIN_MM to PLANE_MARGIN_MM + 20 mm)."""
    height = points_mm @ n + d
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    uv = np.stack([points_mm @ u, points_mm @ v], 1)
    on = np.abs(height) <= tol.PLANE_DISTANCE_MM
    above = (height > tol.PLANE_MARGIN_MM) & (height <= tol.PLANE_MARGIN_MM + 20.0)
    if above.sum() < 10:
        return True                      # nothing stands on it close by: nothing to compare with

    def area(mask):
        lo, hi = np.percentile(uv[mask], [1, 99], axis=0)
        return float(np.prod(np.maximum(hi - lo, 1e-6)))

    return area(on) >= tol.PLANE_MIN_SPREAD * area(above)


def remove_statistical_outliers(points_mm: np.ndarray) -> np.ndarray:
    """(N,) keep-mask of Open3D's statistical outlier removal (OUTLIER_NEIGHBOURS, OUTLIER_STD_RATIO)."""
    import open3d as o3d

    if len(points_mm) <= tol.OUTLIER_NEIGHBOURS:
        return np.ones(len(points_mm), bool)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_mm))
    _, idx = pc.remove_statistical_outlier(tol.OUTLIER_NEIGHBOURS, tol.OUTLIER_STD_RATIO)
    keep = np.zeros(len(points_mm), bool)
    keep[np.asarray(idx, int)] = True
    return keep


def keep_main_cluster(points_mm: np.ndarray) -> np.ndarray:
    """(N,) keep-mask: the largest DBSCAN cluster and the big clusters stacked on it.

    DBSCAN (Open3D) runs on voxel centres (CLUSTER_VOXEL_MM) so it costs the same
    for any density; labels go back to the points through their voxel.  Besides
    the largest cluster we keep clusters with at least 5 % of its voxels whose
    xy-centre lies over its xy-footprint: a dense cloud can have a gap across the
    arm (a band with no texture), and both halves belong to the arm.
    """
    import open3d as o3d

    if len(points_mm) == 0:
        return np.zeros(0, bool)
    vox = np.floor(points_mm / tol.CLUSTER_VOXEL_MM).astype(np.int64)
    uniq, inverse = np.unique(vox, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    centres = (uniq + 0.5) * tol.CLUSTER_VOXEL_MM
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centres))
    labels = np.asarray(pc.cluster_dbscan(tol.CLUSTER_EPS_MM, tol.CLUSTER_MIN_POINTS, False), int)
    if labels.max(initial=-1) < 0:
        return np.ones(len(points_mm), bool)
    sizes = np.bincount(labels[labels >= 0])
    main = int(np.argmax(sizes))
    lo = centres[labels == main, :2].min(0) - tol.CLUSTER_EPS_MM
    hi = centres[labels == main, :2].max(0) + tol.CLUSTER_EPS_MM
    keep_label = np.zeros(len(sizes), bool)
    keep_label[main] = True
    for lab in np.flatnonzero(sizes >= 0.05 * sizes[main]):
        c = centres[labels == lab, :2].mean(0)
        keep_label[lab] |= bool(np.all((c >= lo) & (c <= hi)))
    voxel_keep = (labels >= 0) & keep_label[np.maximum(labels, 0)]
    return voxel_keep[inverse]


def clean_cloud(points_mm: np.ndarray, seed: int = 0) -> CleanResult:
    """Remove the support plane (+ PLANE_MARGIN_MM and everything below it), outliers, detached clusters.

    points_mm: (N, 3) world mm.  Returns the keep-mask over the input and the plane.
    """
    n0 = len(points_mm)
    keep = np.isfinite(points_mm).all(1)
    plane = fit_support_plane(points_mm[keep], seed=seed)
    counts = {"input": n0}
    if plane is not None:
        height = points_mm @ plane[:3] + plane[3]
        above = height > tol.PLANE_MARGIN_MM
        counts["plane"] = int((keep & ~above).sum())
        keep &= above
        log.info("support plane n=(%.3f, %.3f, %.3f) d=%.2f mm: removed %d points", *plane, counts["plane"])
    else:
        counts["plane"] = 0
        log.info("no board/table plane found under the cloud")
    idx = np.flatnonzero(keep)
    inl = remove_statistical_outliers(points_mm[idx])
    counts["outliers"] = int((~inl).sum())
    idx = idx[inl]
    main = keep_main_cluster(points_mm[idx])
    counts["clusters"] = int((~main).sum())
    idx = idx[main]
    keep = np.zeros(n0, bool)
    keep[idx] = True
    counts["kept"] = int(keep.sum())
    log.info("cleaning: %d -> %d points (plane %d, outliers %d, detached %d)", n0, counts["kept"],
             counts["plane"], counts["outliers"], counts["clusters"])
    return CleanResult(keep, plane, counts)
