"""CPU multi-view stereo on OpenCV: rectified pairs, StereoSGBM, geometric consistency, fusion.

For every registered view (the *reference*):

1. pick 1-2 stereo partners from the SfM model (shared sparse points, triangulation
   angle near 12°, partners on different sides preferred);
2. rectify each pair (shared rotation, baseline along x), run StereoSGBM over the
   disparity range the sparse points span, convert disparity to depth on the
   reference grid (undistorted pinhole image of the view); two partners must agree
   where both give a depth;
3. keep a pixel only where >= MIN_CONSISTENT_VIEWS other views' depth maps confirm
   its depth (relative error DEPTH_CONSISTENCY_REL): wrong matches rarely agree across
   independent pairs, while the surface does;
4. fuse: the point is the mean of its own and the confirming views' back-projections,
   then points of all views are merged on a FUSION_VOXEL_MM grid (mean position,
   colour and normal per voxel).

All geometry in world mm; depth maps are float32 (h, w) with 0 for "no depth".
Deterministic: OpenCV SGBM and NumPy only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.log import get_logger, progress
from reconstruction import tolerances as tol
from reconstruction.stereo_pairs import (RectifiedPair, View, consistency_neighbours, covisibility,
                                         rectify_pair, select_partners, views_from_model)

log = get_logger("reconstruction.dense_cpu")


@dataclass(frozen=True)
class DenseCpuOptions:
    max_image_size_px: int = 1024       # longest side of the depth maps
    partners: int = 2                   # stereo partners per reference view
    block_size: int = 5                 # SGBM matching window (odd)
    pixel_stride: int = 2               # fuse every n-th pixel of each depth map (views overlap a lot)
    num_threads: int = -1


@dataclass
class DenseCloud:
    """points_mm (N, 3) world, colors (N, 3) uint8, normals (N, 3) unit (towards the cameras)."""

    points_mm: np.ndarray
    colors: np.ndarray
    normals: np.ndarray
    stats: dict = field(default_factory=dict)


def _load_views(views: list[View], image_dir: Path):
    """Distorted grey images at dense size and undistorted RGB reference images."""
    import cv2

    grey, colour = [], []
    for v in views:
        img = cv2.imread(str(Path(image_dir) / v.name), cv2.IMREAD_COLOR)
        if img is None:
            raise FileNotFoundError(Path(image_dir) / v.name)
        if (img.shape[1], img.shape[0]) != v.size:
            img = cv2.resize(img, v.size, interpolation=cv2.INTER_AREA)
        grey.append(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
        colour.append(cv2.cvtColor(cv2.undistort(img, v.k, v.dist), cv2.COLOR_BGR2RGB))
    return grey, colour


def _sgbm(num_disparities: int, block: int):
    import cv2

    return cv2.StereoSGBM_create(minDisparity=0, numDisparities=num_disparities, blockSize=block,
                                 P1=8 * block * block, P2=32 * block * block, disp12MaxDiff=1,
                                 uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
                                 preFilterCap=63, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)


def pair_depth(ref: View, src: View, grey_ref: np.ndarray, grey_src: np.ndarray, pair: RectifiedPair,
               block: int) -> np.ndarray:
    """Depth (h, w) float32 mm on the reference grid of ``ref`` from one rectified pair (0 = none)."""
    import cv2

    w_r, h_r = pair.size
    rect_from_ref = pair.rect_from_world @ ref.r.T
    rect_from_src = pair.rect_from_world @ src.r.T
    m1 = cv2.initUndistortRectifyMap(ref.k, ref.dist, rect_from_ref, pair.k_ref, (w_r, h_r), cv2.CV_32FC1)
    m2 = cv2.initUndistortRectifyMap(src.k, src.dist, rect_from_src, pair.k_src, (w_r, h_r), cv2.CV_32FC1)
    left = cv2.remap(grey_ref, m1[0], m1[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    right = cv2.remap(grey_src, m2[0], m2[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    disp = _sgbm(pair.num_disparities, block).compute(left, right).astype(np.float32) / 16.0
    valid = (disp >= 0.0) & (left > 0)             # SGBM marks failures with minDisparity - 1
    # reference grid pixel -> rectified pixel: homography k_ref @ rect_from_ref @ k^-1 (pinhole grid)
    hom = pair.k_ref @ rect_from_ref @ np.linalg.inv(ref.k)
    w, h = ref.size
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    d_ref = cv2.warpPerspective(np.where(valid, disp, 0).astype(np.float32), hom, (w, h), flags=flags)
    v_ref = cv2.warpPerspective(valid.astype(np.float32), hom, (w, h), flags=flags)
    ok = v_ref > 0.999                              # all four interpolation neighbours valid
    d_true = d_ref + pair.shift_px
    ok &= d_true > 0.5
    # depth along the reference ray: Z_cam = f_r B / (d * (rect_from_ref @ K^-1 [u, v, 1])_z)
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    kinv = np.linalg.inv(ref.k)
    ray_z = rect_from_ref[2] @ kinv
    zfac = ray_z[0] * u + ray_z[1] * v + ray_z[2]
    depth = np.zeros((h, w), np.float32)
    depth[ok] = (pair.k_ref[0, 0] * pair.baseline_mm / (d_true[ok] * zfac[ok])).astype(np.float32)
    depth[depth < 0] = 0
    return depth


def _combine(depths: list[np.ndarray]) -> np.ndarray:
    """Merge a view's partner depth maps: mean where they agree, the single one where only one has depth."""
    if len(depths) == 1:
        return depths[0]
    stack = np.stack(depths)                            # (p, h, w)
    valid = stack > 0
    n = valid.sum(0)
    mean = np.where(n > 0, stack.sum(0) / np.maximum(n, 1), 0)
    spread = np.where(valid, np.abs(stack - mean[None]), 0).max(0)
    bad = (n > 1) & (spread > tol.DEPTH_CONSISTENCY_REL * mean)
    return np.where(bad, 0, mean).astype(np.float32)


def _backproject(view: View, depth: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Valid pixels (M, 2) [u, v] of every ``stride``-th row/column and their world points (M, 3)."""
    h, w = depth.shape
    vs, us = np.mgrid[0:h:stride, 0:w:stride]
    d = depth[vs, us]
    ok = d > 0
    us, vs, d = us[ok].astype(np.float64), vs[ok].astype(np.float64), d[ok].astype(np.float64)
    kinv = np.linalg.inv(view.k)
    rays = np.stack([us, vs, np.ones_like(us)], 1) @ kinv.T     # z = 1
    x_cam = rays * d[:, None]
    return np.stack([us, vs], 1), (x_cam - view.t) @ view.r     # R^T (x - t)


def _sample(depth: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear depth at (M, 2) pixel positions; 0 where any neighbour has no depth or outside."""
    h, w = depth.shape
    u, v = uv[:, 0], uv[:, 1]
    inside = (u >= 0) & (v >= 0) & (u <= w - 1.001) & (v <= h - 1.001)
    out = np.zeros(len(uv), np.float64)
    if not inside.any():
        return out
    u, v = u[inside], v[inside]
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    a, b = u - u0, v - v0
    d00, d01 = depth[v0, u0], depth[v0, u0 + 1]
    d10, d11 = depth[v0 + 1, u0], depth[v0 + 1, u0 + 1]
    ok = (d00 > 0) & (d01 > 0) & (d10 > 0) & (d11 > 0)
    val = (1 - b) * ((1 - a) * d00 + a * d01) + b * ((1 - a) * d10 + a * d11)
    out[np.flatnonzero(inside)] = np.where(ok, val, 0)
    return out


def fuse_view(i: int, views: list[View], depths: list[np.ndarray], neighbours: list[int], stride: int):
    """Consistent, multi-view averaged points of view i: (points (M,3), pixels (M,2), n_consistent (M,)).

    Samples every ``stride``-th pixel; on the board/table (world z <= BOARD_BAND_MM) only every
    (BOARD_SAMPLE_FACTOR * stride)-th: the plane needs far fewer points than the arm.
    """
    uv, x = _backproject(views[i], depths[i], stride)
    coarse = stride * tol.BOARD_SAMPLE_FACTOR
    on_grid = (uv[:, 0] % coarse == 0) & (uv[:, 1] % coarse == 0)
    sel = (x[:, 2] > tol.BOARD_BAND_MM) | on_grid
    uv, x = uv[sel], x[sel]
    total = x.copy()
    count = np.zeros(len(x), np.int32)
    for k in neighbours:
        vk = views[k]
        x_cam = x @ vk.r.T + vk.t
        z = x_cam[:, 2]
        front = z > 1e-6
        proj = np.zeros((len(x), 2))
        proj[front] = (x_cam[front, :2] / z[front, None]) @ vk.k[:2, :2].T + vk.k[:2, 2]
        dk = np.where(front, _sample(depths[k], proj), 0)
        good = (dk > 0) & (np.abs(dk - z) <= tol.DEPTH_CONSISTENCY_REL * z)
        if not good.any():
            continue
        # the confirming view's own estimate lies on its ray through the projection
        scale = dk[good] / z[good]
        xk_cam = x_cam[good] * scale[:, None]
        total[good] += (xk_cam - vk.t) @ vk.r
        count[good] += 1
    keep = count >= tol.MIN_CONSISTENT_VIEWS
    return total[keep] / (count[keep, None] + 1), uv[keep], count[keep]


def _voxel_merge(points: np.ndarray, colors: np.ndarray, towards: np.ndarray, voxel: np.ndarray):
    """Mean per voxel of points (N,3), colors (N,3) float and unit viewing directions (N,3).

    voxel: (N,) voxel edge per point (mm); points with different edges never share a voxel.
    """
    edge = np.asarray(voxel, float)
    key = np.floor(points / edge[:, None]).astype(np.int64)
    key -= key.min(0)
    dims = key.max(0) + 1
    lin = (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2]
    _, edge_id = np.unique(edge, return_inverse=True)
    lin = lin * (edge_id.max() + 1) + edge_id.reshape(-1)
    _, inverse, counts = np.unique(lin, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    m = len(counts)

    def mean(a):
        return np.stack([np.bincount(inverse, weights=a[:, c], minlength=m) for c in range(a.shape[1])], 1) \
            / counts[:, None]

    return mean(points), mean(colors), mean(towards), counts


def _normals(points: np.ndarray, towards: np.ndarray) -> np.ndarray:
    """PCA normals (16 neighbours, Open3D), flipped to face the cameras that saw the points."""
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
    n = np.asarray(pc.normals)
    flip = (n * towards).sum(1) < 0
    n[flip] *= -1
    return n


def scene_box(reconstruction) -> tuple[np.ndarray, np.ndarray]:
    """Box around the sparse points (0.5-99.5th percentiles, widened by 15 %): the whole scene."""
    xyz = np.array([p.xyz for p in reconstruction.points3D.values()])
    lo, hi = np.percentile(xyz, [0.5, 99.5], axis=0)
    pad = 0.15 * (hi - lo)
    return lo - pad, hi + pad


def arm_box(reconstruction, board_half_mm: tuple[float, float]) -> tuple[np.ndarray, np.ndarray] | None:
    """Region of interest of a board-aligned model: what stands on the board.

    Sparse points above the board (z > BOARD_BAND_MM) and over it (|x|, |y| within ROI_BOARD_FACTOR
    times the board's half size) give the box (robust percentiles, padded by ROI_PAD_MM); it reaches
    down to z = -ROI_BELOW_MM so the board right around the arm stays in the cloud.  None when too
    few points stand on the board.
    """
    xyz = np.array([p.xyz for p in reconstruction.points3D.values()])
    hx, hy = (tol.ROI_BOARD_FACTOR * h for h in board_half_mm)
    sel = (xyz[:, 2] > tol.BOARD_BAND_MM) & (np.abs(xyz[:, 0]) <= hx) & (np.abs(xyz[:, 1]) <= hy)
    if sel.sum() < tol.ROI_MIN_POINTS:
        return None
    lo, hi = np.percentile(xyz[sel], [0.5, 99.5], axis=0)
    lo, hi = lo - tol.ROI_PAD_MM, hi + tol.ROI_PAD_MM
    lo[2] = -tol.ROI_BELOW_MM
    return lo, hi


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def dense_cpu(reconstruction, image_dir: Path, options: DenseCpuOptions,
              box: tuple[np.ndarray, np.ndarray] | None = None) -> DenseCloud:
    """Dense cloud of a pycolmap model in the world frame (mm) from its working images.

    box: (lo (3,), hi (3,)) region of interest in world mm (see arm_box); None: the whole scene.
    Stereo runs only where the box projects and over the depths of the sparse points inside it.
    The model must be in the board's world frame: z <= BOARD_BAND_MM is taken as board/table and
    kept sparser (BOARD_SAMPLE_FACTOR, BOARD_VOXEL_MM).
    """
    import cv2

    if options.num_threads > 0:
        cv2.setNumThreads(options.num_threads)
    t0 = time.perf_counter()
    views = views_from_model(reconstruction, options.max_image_size_px)
    shared, angle = covisibility(reconstruction, views)
    partners = select_partners(views, shared, angle, options.partners)
    neighbours = consistency_neighbours(shared, tol.CONSISTENCY_VIEWS)
    grey, colour = _load_views(views, image_dir)
    lo, hi = box if box is not None else scene_box(reconstruction)
    corners = _box_corners(lo, hi) if box is not None else None
    track_sets: dict[int, set] = {}
    for pid, p in reconstruction.points3D.items():
        if np.all((p.xyz >= lo) & (p.xyz <= hi)):
            for e in p.track.elements:
                track_sets.setdefault(e.image_id, set()).add(pid)
    log.info("dense (cpu): %d views, %d stereo pairs, setup %.1fs", len(views), sum(map(len, partners)),
             time.perf_counter() - t0)
    depths: list[np.ndarray] = []
    n_pairs = 0
    t1 = last = time.perf_counter()
    for i, ref in enumerate(views):
        maps = []
        for j in partners[i]:
            common = track_sets.get(ref.image_id, set()) & track_sets.get(views[j].image_id, set())
            pts = np.array([reconstruction.point3D(pid).xyz for pid in common]).reshape(-1, 3)
            pair = rectify_pair(ref, views[j], pts, int(1.5 * max(ref.size)), corners)
            if pair is None:
                continue
            maps.append(pair_depth(ref, views[j], grey[i], grey[j], pair, options.block_size))
            n_pairs += 1
        depths.append(_combine(maps) if maps else np.zeros(ref.size[::-1], np.float32))
        now = time.perf_counter()
        if now - last >= 5.0 or i == len(views) - 1:
            last = now
            log.info("dense (cpu) depth maps: %d/%d views (%.1fs)", i + 1, len(views), now - t1)
    t_depth = time.perf_counter() - t1
    pts_all, col_all, dir_all = [], [], []
    t2 = time.perf_counter()
    for i, view in progress(enumerate(views), len(views), "dense (cpu) fusion", log):
        pts, uv, _ = fuse_view(i, views, depths, neighbours[i], options.pixel_stride)
        inside = np.all((pts >= lo) & (pts <= hi), axis=1)
        pts, uv = pts[inside], uv[inside]
        ui, vi = uv[:, 0].astype(int), uv[:, 1].astype(int)
        col_all.append(colour[i][vi, ui].astype(np.float64))
        towards = view.centre - pts
        dir_all.append(towards / np.linalg.norm(towards, axis=1, keepdims=True))
        pts_all.append(pts)
    points = np.vstack(pts_all) if pts_all else np.zeros((0, 3))
    colors = np.vstack(col_all) if col_all else np.zeros((0, 3))
    towards = np.vstack(dir_all) if dir_all else np.zeros((0, 3))
    n_raw = len(points)
    if n_raw == 0:
        log.warning("dense (cpu): no depth was confirmed by other views")
        empty = np.zeros((0, 3))
        return DenseCloud(empty, np.zeros((0, 3), np.uint8), empty, {"method": "cpu-sgbm", "points": 0})
    voxel = np.where(points[:, 2] > tol.BOARD_BAND_MM, tol.FUSION_VOXEL_MM, tol.BOARD_VOXEL_MM)
    points, colors, towards, _ = _voxel_merge(points, colors, towards, voxel)
    normals = _normals(points, towards) if len(points) >= 16 else np.zeros_like(points)
    t_fuse = time.perf_counter() - t2
    log.info("dense (cpu) fusion: %d consistent samples -> %d points (%.1fs)", n_raw, len(points), t_fuse)
    stats = {"method": "cpu-sgbm", "views": len(views), "pairs": n_pairs, "depth_maps_s": t_depth,
             "fusion_s": t_fuse, "fused_samples": n_raw, "points": len(points)}
    return DenseCloud(points, np.clip(np.round(colors), 0, 255).astype(np.uint8), normals, stats)
