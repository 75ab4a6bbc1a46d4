"""Dense cloud with COLMAP's PatchMatch stereo and stereo fusion (needs pycolmap built with CUDA).

The model is already in the world frame (mm); COLMAP's depth ranges come from
the sparse points and its fusion thresholds are relative, so the metric scale
needs no special handling.  Progress: a watcher thread logs how many depth maps
PatchMatch has written, because the call itself reports nothing to Python.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from pipeline.log import get_logger
from reconstruction.dense_cpu import DenseCloud

log = get_logger("reconstruction.dense_cuda")


def cuda_available() -> bool:
    try:
        import pycolmap
    except ImportError:
        return False
    return bool(getattr(pycolmap, "has_cuda", False))


def _watch(folder: Path, total: int, stop: threading.Event, start: float) -> None:
    last = -1
    while not stop.wait(5.0):
        n = len(list(folder.glob("*.geometric.bin"))) if folder.is_dir() else 0
        if n != last:
            last = n
            log.info("dense (cuda) PatchMatch: %d/%d geometric depth maps (%.1fs)", n, total,
                     time.perf_counter() - start)


def dense_cuda(reconstruction, image_dir: Path, work_dir: Path, max_image_size_px: int = 1024,
               num_threads: int = -1, box: tuple[np.ndarray, np.ndarray] | None = None) -> DenseCloud:
    """Undistort, PatchMatch (photometric + geometric), fuse -> DenseCloud in world mm.

    box: optional (lo (3,), hi (3,)) region of interest in world mm; fusion keeps only points in it.
    """
    import open3d as o3d
    import pycolmap

    if not cuda_available():
        raise RuntimeError("pycolmap was built without CUDA; use the CPU dense path")
    t0 = time.perf_counter()
    sparse = work_dir / "sparse_world"
    sparse.mkdir(parents=True, exist_ok=True)
    reconstruction.write(sparse)
    mvs = work_dir / "mvs"
    undist = pycolmap.UndistortCameraOptions()
    undist.max_image_size = max_image_size_px
    pycolmap.undistort_images(mvs, sparse, image_dir, output_type="COLMAP", undistort_options=undist)
    log.info("dense (cuda): undistorted %d images (%.1fs)", reconstruction.num_reg_images(), time.perf_counter() - t0)
    pm = pycolmap.PatchMatchOptions()
    pm.max_image_size = max_image_size_px
    pm.geom_consistency = True
    pm.num_threads = num_threads
    stop = threading.Event()
    t1 = time.perf_counter()
    watcher = threading.Thread(target=_watch, args=(mvs / "stereo" / "depth_maps", reconstruction.num_reg_images(),
                                                    stop, t1), daemon=True)
    watcher.start()
    try:
        pycolmap.patch_match_stereo(mvs, workspace_format="COLMAP", pmvs_option_name="option-all", options=pm)
    finally:
        stop.set()
        watcher.join()
    t_pm = time.perf_counter() - t1
    log.info("dense (cuda) PatchMatch done (%.1fs)", t_pm)
    fo = pycolmap.StereoFusionOptions()
    fo.max_image_size = max_image_size_px
    fo.num_threads = num_threads
    if box is not None:
        fo.bounding_box = (np.asarray(box[0], float).reshape(3, 1), np.asarray(box[1], float).reshape(3, 1))
    fused = mvs / "fused.ply"
    t2 = time.perf_counter()
    pycolmap.stereo_fusion(fused, mvs, workspace_format="COLMAP", pmvs_option_name="option-all",
                           input_type="geometric", options=fo)
    pc = o3d.io.read_point_cloud(str(fused))
    points = np.asarray(pc.points, float)
    colors = (np.clip(np.asarray(pc.colors) * 255, 0, 255).round().astype(np.uint8) if pc.has_colors()
              else np.full((len(points), 3), 128, np.uint8))
    normals = np.asarray(pc.normals, float) if pc.has_normals() else np.zeros_like(points)
    t_fuse = time.perf_counter() - t2
    log.info("dense (cuda) fusion: %d points (%.1fs)", len(points), t_fuse)
    stats = {"method": "cuda-patchmatch", "views": reconstruction.num_reg_images(), "depth_maps_s": t_pm,
             "fusion_s": t_fuse, "points": len(points)}
    return DenseCloud(points, colors, normals, stats)
