"""Stage ``reconstruct``: photos (or a scan) -> metric point cloud in the board's world frame.

Writes, into ``out_dir`` (results/{case}/reconstruction):

* ``points.ply``  dense cloud, world mm, colours and normals (board/table still present);
* ``sparse/``     the COLMAP model (cameras, images, points3D; binary) in world mm,
                  readable by COLMAP's GUI; an empty model for a scan;
* ``images/``     the working images the model refers to (EXIF-rotated, at most
                  input.max_image_size_px): ``colmap gui --import_path sparse --image_path images``;
* ``report.json`` images registered/total, the focal prior and its source, reprojection
                  error, board residual, corners and images used, dense statistics, timings.
                  Input paths in it are relative to the working directory (the project)
                  or left out when outside it (:func:`project_path`): no user's folders.

Everything is built in a staging folder next to ``out_dir`` and moved into place
only when complete, so a failed run leaves no partial outputs; an existing ``out_dir``
is replaced only inside results/ (see :mod:`pipeline.outdirs`).
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.io import write_json, write_points_ply
from pipeline.outdirs import remove_dir, staged_dir
from pipeline.log import get_logger
from reconstruction.board import BoardSpec
from reconstruction.inputs import source_kind
from reconstruction.options import InputOptions, ReconstructionOptions

log = get_logger("reconstruction.reconstruct")


# What the stage writes into out_dir.  An existing out_dir is replaced only when it lies inside
# results/ or logs/ of the working directory and holds nothing else (pipeline.outdirs).
RECONSTRUCTION_ENTRIES = ("points.ply", "report.json", "sparse", "images")


def project_path(path: str | Path | None, project: str | Path | None = None) -> str | None:
    """``path`` as a POSIX path relative to ``project`` (default: the working directory), or None
    when it lies outside it (or is None).  For report.json: an absolute path names the user's
    folders (often a patient's name), so it is never written."""
    if path is None:
        return None
    root = Path(project if project is not None else os.getcwd()).resolve()
    try:
        return Path(path).resolve().relative_to(root).as_posix()
    except ValueError:
        return None


def _focal_priors(images) -> list[dict]:
    """The focal priors given to SfM, one per (width, height, focal, source) group of working images."""
    groups: dict[tuple, int] = {}
    for im in images:
        key = (im.width, im.height, round(float(im.focal_px), 3), im.focal_source)
        groups[key] = groups.get(key, 0) + 1
    return [{"width_px": w, "height_px": h, "focal_px": f, "source": src, "images": n}
            for (w, h, f, src), n in sorted(groups.items())]


def _versions() -> dict:
    import cv2
    import pycolmap

    return {"pycolmap": pycolmap.__version__, "opencv": cv2.__version__, "pycolmap_has_cuda": bool(pycolmap.has_cuda)}


def reconstruct_photos(photos_dir: Path, stage: Path, inputs: InputOptions, board: BoardSpec,
                        options: ReconstructionOptions) -> dict:
    import pycolmap

    from reconstruction.board_alignment import align_to_board, board_text, transform_model
    from reconstruction.board_pairs import board_poses, detect_board, focal_from_board
    from reconstruction.dense_cuda import cuda_available
    from reconstruction.photos import list_photos, prepare_images
    from reconstruction.sfm import run_sfm, stopwatch

    if options.dense == "cuda" and not cuda_available():     # fail before minutes of SfM
        raise InputError("reconstruction.dense: 'cuda' needs pycolmap built with CUDA (pip package pycolmap-cuda12); "
                         "expected auto or cpu on this machine")
    timings: dict[str, float] = {}
    pycolmap.set_random_seed(options.seed)
    with stopwatch(timings, "photos"):
        photos = list_photos(photos_dir)
        work = stage / "work"
        image_dir = stage / "images"          # kept: the COLMAP model refers to these images
        images = prepare_images(photos, image_dir, inputs.max_image_size_px, inputs.focal_length_px)
    # the board first: photos that do not show it fail here, before minutes of SfM
    with stopwatch(timings, "board_detection"):
        detections = detect_board(image_dir, images, board)
        if len(detections) < options.min_board_images:
            raise InputError(f"board: only {len(detections)} of {len(images)} photos show the board; expected at "
                             f"least {options.min_board_images} (reconstruction.min_board_images) — check "
                             f"{board_text(board)} against the printed board")
        images = focal_from_board(images, detections, board)
        poses = board_poses(images, detections, board)
    sfm = run_sfm(image_dir, images, work, options, poses, photos_dir)
    timings.update({k: v for k, v in sfm.timings_s.items() if k.endswith("_s")})
    rec = sfm.reconstruction
    with stopwatch(timings, "board_alignment"):
        alignment = align_to_board(rec, image_dir, board, options.max_board_residual_mm, options.min_board_images,
                                   detections)
        transform_model(rec, alignment.world_from_sfm)
    with stopwatch(timings, "dense"):
        dense = _dense(rec, image_dir, work, options, (board.width_mm / 2, board.height_mm / 2))
    if len(dense.points_mm) == 0:
        raise InputError(f"input.photos: {photos_dir}: the dense reconstruction produced no points; expected "
                         "sharp, overlapping photos of a textured arm")
    sparse_dir = stage / "sparse"
    sparse_dir.mkdir()
    rec.write_binary(str(sparse_dir))
    write_points_ply(stage / "points.ply", dense.points_mm, dense.colors, dense.normals)
    cams = {int(cid): {"model": cam.model_name if hasattr(cam, "model_name") else str(cam.model),
                       "width": cam.width, "height": cam.height, "params": list(map(float, cam.params))}
            for cid, cam in rec.cameras.items()}
    registered = {rec.image(i).name for i in rec.reg_image_ids()}
    source_of = {im.name: Path(im.source).name for im in images}
    return {
        "source": {"kind": "photos", "path": project_path(photos_dir), "photos_total": len(photos),
                   "photos_usable": len(images),
                   "skipped": sorted({p.name for p in photos} - {Path(im.source).name for im in images}),
                   "focal_prior": sorted({im.focal_source for im in images}),
                   "focal_priors": _focal_priors(images)},
        "sfm": {"images_total": sfm.n_images, "images_registered": sfm.n_registered,
                "unregistered": sorted(source_of[n] for n in set(source_of) - registered),
                "points3d": sfm.n_points3d, "mean_reprojection_error_px": sfm.mean_reprojection_error_px,
                "matcher": sfm.timings_s.get("matcher"), "cameras": cams},
        "board": {"spec": board.to_dict(), **alignment.report()},
        "dense": dense.stats,
        "points": int(len(dense.points_mm)),
        "timings_s": timings,
    }


def _dense(rec, image_dir: Path, work: Path, options: ReconstructionOptions, board_half_mm: tuple[float, float]):
    from reconstruction.dense_cpu import DenseCpuOptions, arm_box, dense_cpu
    from reconstruction.dense_cuda import cuda_available, dense_cuda

    use_cuda = options.dense == "cuda" or (options.dense == "auto" and cuda_available())
    box = arm_box(rec, board_half_mm)
    if box is None:
        log.warning("few sparse points stand on the board: dense stereo over the whole scene")
    if use_cuda:
        return dense_cuda(rec, image_dir, work / "dense", options.dense_max_image_size_px, options.num_threads, box)
    return dense_cpu(rec, image_dir, DenseCpuOptions(max_image_size_px=options.dense_max_image_size_px,
                                                     num_threads=options.num_threads), box)


def _reconstruct_scan(scan: Path, stage: Path, inputs: InputOptions, options: ReconstructionOptions) -> dict:
    import pycolmap

    from reconstruction.scan_import import import_scan

    t0 = time.perf_counter()
    cloud = import_scan(scan, inputs.scan_units, inputs.align, seed=options.seed)
    colors = cloud.colors if cloud.colors is not None else np.full((len(cloud.points_mm), 3), 200, np.uint8)
    write_points_ply(stage / "points.ply", cloud.points_mm, colors, cloud.normals)
    sparse_dir = stage / "sparse"
    sparse_dir.mkdir()
    pycolmap.Reconstruction().write_binary(str(sparse_dir))   # keeps the output layout of the photo path
    return {"source": {"kind": "scan", **cloud.info, "source": project_path(scan)},
            "points": int(len(cloud.points_mm)),
            "timings_s": {"scan_import_s": time.perf_counter() - t0}}


def run_reconstruction(source: str | Path, out_dir: str | Path, inputs: InputOptions, board: BoardSpec | None,
                       options: ReconstructionOptions) -> dict:
    """Photos folder or scan file -> ``out_dir`` with points.ply, sparse/, report.json.  Returns the report.

    source: the photos folder (inputs.photos) or scan file (inputs.scan).  board: required for photos.
    Raises InputError (one line) for bad input; nothing is written then.
    """
    source = Path(source)
    out_dir = Path(out_dir)
    t_start = time.perf_counter()
    with staged_dir(out_dir, RECONSTRUCTION_ENTRIES) as stage:
        if inputs.scan is not None:
            report = _reconstruct_scan(source, stage, inputs, options)
        else:
            if board is None:
                raise InputError("board: missing; photos need the ChArUco board's dictionary and size")
            report = source_kind("photos").reconstruct(source, stage, inputs, board, options)
        remove_dir(stage / "work", roots=[stage])
        report["timings_s"]["total_s"] = time.perf_counter() - t_start
        report["versions"] = _versions()
        given = dataclasses.asdict(inputs)
        given.update({k: project_path(given[k]) for k in ("photos", "scan") if given[k] is not None})
        report["options"] = {"input": given, "reconstruction": dataclasses.asdict(options)}
        write_json(stage / "report.json", report)
    log.info("reconstruction written to %s: %d points (%.1fs)", out_dir, report["points"],
             report["timings_s"]["total_s"])
    return report
