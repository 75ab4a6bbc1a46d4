"""Structure from motion with pycolmap: features, matching, incremental mapping.

hloc-style plain functions over paths.  Images are the working images of
:mod:`reconstruction.photos`; photos of one size and focal prior share one
camera (a phone), so its intrinsics are refined jointly.  Pairs come from the
board poses (reconstruction.board_pairs), or exhaustive / sequential by file
order.  Matching and extraction run in chunks so progress reaches the log;
pycolmap's own glog output is kept to warnings.  Deterministic: images enter the
database in file order, RANSAC is seeded, the mapper runs on one thread.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from itertools import combinations
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.log import get_logger
from reconstruction import tolerances as tol
from reconstruction.options import ReconstructionOptions
from reconstruction.photos import WorkingImage

log = get_logger("reconstruction.sfm")


@dataclass
class SfmResult:
    """The largest SfM model (arbitrary frame and scale) and its statistics."""

    reconstruction: "object"          # pycolmap.Reconstruction
    n_images: int
    n_registered: int
    n_points3d: int
    mean_reprojection_error_px: float
    timings_s: dict = field(default_factory=dict)


@contextlib.contextmanager
def stopwatch(timings: dict, name: str):
    """Record wall time as timings[name + "_s"] and process CPU time (all threads) as [name + "_cpu_s"].

    The CPU time tells the cost of a step on a machine shared with other jobs, where wall time
    depends on the load."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        yield
    finally:
        timings[f"{name}_s"] = time.perf_counter() - t0
        timings[f"{name}_cpu_s"] = time.process_time() - c0


@contextlib.contextmanager
def _quiet_colmap():
    """Keep COLMAP's glog INFO lines (one per image and pair) out of stderr; warnings still show."""
    import pycolmap

    old = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = 1
    try:
        yield
    finally:
        pycolmap.logging.minloglevel = old


def _camera_params(model: str, focal: float, width: int, height: int) -> str:
    cx, cy = width / 2.0, height / 2.0
    params = {"SIMPLE_PINHOLE": [focal, cx, cy], "PINHOLE": [focal, focal, cx, cy],
              "SIMPLE_RADIAL": [focal, cx, cy, 0.0], "RADIAL": [focal, cx, cy, 0.0, 0.0],
              "OPENCV": [focal, focal, cx, cy, 0.0, 0.0, 0.0, 0.0]}[model]
    return ",".join(f"{p:.6f}" for p in params)


def extract_features(database: Path, image_dir: Path, images: list[WorkingImage], options: ReconstructionOptions,
                     chunk: int = 8) -> None:
    """SIFT features of every working image into ``database``; one camera per (size, focal prior) group."""
    import pycolmap

    ext = pycolmap.FeatureExtractionOptions()
    ext.num_threads = options.num_threads
    ext.sift.max_num_features = options.max_num_features
    ext.max_image_size = max(max(im.width, im.height) for im in images)
    ext.sift.first_octave = tol.SIFT_FIRST_OCTAVE
    groups: dict[tuple, list[WorkingImage]] = {}
    for im in images:
        groups.setdefault((im.width, im.height, round(im.focal_px, 1)), []).append(im)
    done, total, start = 0, len(images), time.perf_counter()
    database.parent.mkdir(parents=True, exist_ok=True)
    try:
        pycolmap.Database.open(database).close()
    except Exception:
        # COLMAP says only "No registered database factory succeeded" for a full or read-only disk
        from pipeline.room import MIB, check_room

        check_room(database.parent, 16 * MIB)
        raise
    for (w, h, f), members in groups.items():
        reader = pycolmap.ImageReaderOptions()
        reader.camera_model = options.camera_model
        reader.camera_params = _camera_params(options.camera_model, f, w, h)
        # Register the images in file order first: the extractor's threads would otherwise hand out
        # image ids in completion order, and the mapper's result depends (slightly) on the ids.
        with _quiet_colmap():
            pycolmap.import_images(database, image_dir, pycolmap.CameraMode.SINGLE, [m.name for m in members], reader)
        with pycolmap.Database.open(database) as db:
            reader.existing_camera_id = db.read_image_with_name(members[0].name).camera_id
        for k in range(0, len(members), chunk):
            names = [m.name for m in members[k:k + chunk]]
            with _quiet_colmap():
                pycolmap.extract_features(database, image_dir, image_names=names,
                                          camera_mode=pycolmap.CameraMode.SINGLE, reader_options=reader,
                                          extraction_options=ext, device=pycolmap.Device.cpu)
            done += len(names)
            log.info("features: %d/%d images (%.1fs)", done, total, time.perf_counter() - start)


def image_pairs(names: list[str], matcher: str) -> list[tuple[str, str]]:
    """Pairs to match by file order.  exhaustive: all; sequential: SEQUENTIAL_OVERLAP neighbours plus quadratic
    ones (i + 2^k), wrapping around because photos are taken walking around the arm."""
    n = len(names)
    if matcher == "exhaustive":
        return [(names[i], names[j]) for i, j in combinations(range(n), 2)]
    offsets = set(range(1, tol.SEQUENTIAL_OVERLAP + 1))
    offsets |= {2 ** k for k in range(tol.SEQUENTIAL_OVERLAP) if 2 ** k < n}
    pairs = set()
    for i in range(n):
        for o in offsets:
            j = (i + o) % n
            if j != i:
                pairs.add((min(i, j), max(i, j)))
    return [(names[i], names[j]) for i, j in sorted(pairs)]


def choose_pairs(names: list[str], matcher: str, board_poses: dict | None = None) -> tuple[str, list[tuple[str, str]]]:
    """The matcher actually used and its pairs.

    auto: pairs guided by the board poses (see reconstruction.board_pairs) when at least
    BOARD_PAIRS_MIN_IMAGES photos and half of them have a board pose; otherwise exhaustive up to
    EXHAUSTIVE_MAX_IMAGES photos and sequential beyond.  "board" falls back the same way when
    the poses are missing or the pairs would not connect all photos.
    """
    from reconstruction.board_pairs import board_guided_pairs

    n = len(names)
    poses = board_poses or {}
    if matcher in ("auto", "board"):
        enough = len(poses) >= max(3, n / 2) and (matcher == "board" or n >= tol.BOARD_PAIRS_MIN_IMAGES)
        pairs = board_guided_pairs(names, poses) if enough else None
        if pairs is not None:
            return "board", pairs
        matcher = "exhaustive" if n <= tol.EXHAUSTIVE_MAX_IMAGES else "sequential"
    return matcher, image_pairs(names, matcher)


def match_features(database: Path, work_dir: Path, names: list[str], options: ReconstructionOptions,
                   board_poses: dict | None = None, chunk: int = 50) -> str:
    """Match and geometrically verify image pairs; returns the matcher used."""
    import pycolmap

    matcher, pairs = choose_pairs(names, options.matcher, board_poses)
    mopts = pycolmap.FeatureMatchingOptions()
    # one thread: with more, two runs of the same photos gave models that differ in their last digits
    # (and then in the points); matching is a few seconds of the reconstruction
    mopts.num_threads = 1
    vopts = pycolmap.TwoViewGeometryOptions()
    vopts.ransac.random_seed = options.seed       # seeded RANSAC: the same inliers every run
    start = time.perf_counter()
    log.info("matching (%s): %d pairs of %d images", matcher, len(pairs), len(names))
    for k in range(0, len(pairs), chunk):
        pair_file = work_dir / f"pairs_{k:06d}.txt"
        pair_file.write_text("".join(f"{a} {b}\n" for a, b in pairs[k:k + chunk]))
        popts = pycolmap.ImportedPairingOptions()
        popts.match_list_path = str(pair_file)
        with _quiet_colmap():
            pycolmap.match_image_pairs(database, matching_options=mopts, pairing_options=popts,
                                       verification_options=vopts, device=pycolmap.Device.cpu)
        pair_file.unlink()
        log.info("matching (%s): %d/%d pairs (%.1fs)", matcher, min(k + chunk, len(pairs)), len(pairs),
                 time.perf_counter() - start)
    return matcher


def incremental_mapping(database: Path, image_dir: Path, out_dir: Path, n_images: int,
                        options: ReconstructionOptions):
    """pycolmap incremental mapping, single-threaded and seeded (deterministic); returns the model
    with the most registered images (or None)."""
    import pycolmap

    popts = pycolmap.IncrementalPipelineOptions()
    popts.random_seed = options.seed
    popts.mapper.random_seed = options.seed
    popts.triangulation.random_seed = options.seed
    # One thread: multi-threaded bundle adjustment (Ceres) sums residuals in a varying order, and the
    # last-bit differences grow into different models from run to run (measured: 1e-15 mm after 20
    # images, 0.05 % point-count changes downstream after 40).  Mapping is the cheapest SfM step.
    popts.num_threads = 1
    popts.mapper.num_threads = 1
    popts.extract_colors = True
    start = time.perf_counter()
    state = {"n": 0, "last": start}

    def on_next_image():
        state["n"] += 1
        now = time.perf_counter()
        if now - state["last"] >= 3.0 or state["n"] + 2 >= n_images:
            state["last"] = now
            log.info("mapping: %d/%d images registered (%.1fs)", min(state["n"] + 2, n_images), n_images,
                     now - start)

    def on_initial_pair():
        log.info("mapping: initial image pair found (%.1fs)", time.perf_counter() - start)

    out_dir.mkdir(parents=True, exist_ok=True)
    with _quiet_colmap():
        models = pycolmap.incremental_mapping(database, image_dir, out_dir, popts,
                                              initial_image_pair_callback=on_initial_pair,
                                              next_image_callback=on_next_image)
    if not models:
        return None
    return max(models.values(), key=lambda r: (r.num_reg_images(), r.num_points3D()))


def run_sfm(image_dir: Path, images: list[WorkingImage], work_dir: Path, options: ReconstructionOptions,
            board_poses: dict | None = None, photos_dir: Path | None = None) -> SfmResult:
    """Photos -> sparse model.  Raises InputError when too few images register.

    image_dir: working images.  work_dir: scratch folder (database, mapper output).
    board_poses: optional name -> (centre, axis) guesses from the board, to choose the pairs.
    photos_dir: the user's photo folder, named in error messages (default: image_dir).
    """
    work_dir.mkdir(parents=True, exist_ok=True)
    database = work_dir / "database.db"
    timings: dict = {}
    with stopwatch(timings, "features"):
        extract_features(database, image_dir, images, options)
    with stopwatch(timings, "matching"):
        matcher = match_features(database, work_dir, [im.name for im in images], options, board_poses)
    with stopwatch(timings, "mapping"):
        rec = incremental_mapping(database, image_dir, work_dir / "mapper", len(images), options)
    n_reg = rec.num_reg_images() if rec is not None else 0
    need = max(tol.MIN_REGISTERED_IMAGES, int(np.ceil(tol.MIN_REGISTERED_FRACTION * len(images))))
    if n_reg < need:
        raise InputError(f"input.photos: {photos_dir or image_dir}: only {n_reg} of {len(images)} photos could be "
                         f"registered by structure from motion; expected at least {need} (photos must overlap, be "
                         "sharp and show the arm and board from around it)")
    err = float(rec.compute_mean_reprojection_error())
    log.info("sfm: %d/%d images registered (%s matching), %d points, mean reprojection error %.3f px",
             n_reg, len(images), matcher, rec.num_points3D(), err)
    timings["matcher"] = matcher
    return SfmResult(rec, len(images), n_reg, rec.num_points3D(), err, timings)
