"""Benchmark: photos -> cropped cloud, wall time and accuracy against the synthetic ground truth,
side by side with COLMAP's stock pipeline.

    .venv/bin/python bench/bench_reconstruction.py [--data data/synthetic_arm] [--out /tmp/bench_rec]
                                                   [--config configs/config.yaml] [--views N] [--repeat 1]
    .venv/bin/python bench/bench_reconstruction.py --views 20        # quicker: the first 20 photos
    .venv/bin/python bench/bench_reconstruction.py --no-baseline     # ours only

Baseline: COLMAP's stock sparse pipeline through pycolmap with default options on the same
working images ours made (EXIF-rotated, downsized): ``extract_features`` (one camera per image
size and EXIF, SIFT defaults), ``match_exhaustive``, ``incremental_mapping``; the model with the
most registered images is then scaled and placed on the board by the same code as ours
(reconstruction.board_alignment.align_to_board, which detects the board itself).  No dense step:
pycolmap's PatchMatch stereo needs CUDA.  So the side-by-side compares photos -> board-aligned
sparse model: time (ours: board detection, features, board-guided matching, mapping, alignment;
stock: features, exhaustive matching, mapping, board detection and alignment; ours' image
preparation, which the stock run reuses, is left out of both), registered photos, scale error,
camera-centre error against the true poses, and the distance to the true surface of the sparse
points inside the crop (z 30..200 mm; same crop for both).  Ours' dense cloud figures follow.
The two sides run one after the other in this one process (ours, stock, ours, ... with
--repeat); the machine's load average is printed with them.

Targets: photos -> cropped cloud in <= 180 s for 40 photos on the
2-core CI machine, CPU only; on the arm between z = 30 and 200 mm at least 20,000 points whose
distance to the true surface has median <= 0.5 mm and 95th percentile <= 2 mm; scale error <= 0.3 %.

Accuracy is measured against ``arm_mesh.ply`` (Open3D RaycastingScene.compute_distance, exact
point-to-triangle distance).  The scale error compares the reconstructed camera centres with
the true ones: the scale of the similarity (Umeyama) between them, minus one.  The frame error
is the RMS distance of the camera centres without any fit (board alignment vs. truth), in mm.
Writes ``bench.json`` into --out and prints a table.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from reconstruction.accuracy import surface_distance_mm  # noqa: E402

TARGETS = {"total_s": 180.0, "points_30_200": 20_000, "median_mm": 0.5, "p95_mm": 2.0, "scale_error_pct": 0.3}


def camera_errors(sparse_dir, ground_truth: dict) -> dict:
    """Scale error (%) of the reconstructed vs. true camera centres and their RMS offset (mm).

    sparse_dir: a COLMAP model folder, or a pycolmap.Reconstruction (world mm)."""
    import pycolmap

    from reconstruction.similarity import umeyama

    rec = pycolmap.Reconstruction(str(sparse_dir)) if isinstance(sparse_dir, (str, Path)) else sparse_dir
    truth = {Path(im["name"]).stem: np.asarray(im["world_from_cam"], float)[:3, 3] for im in ground_truth["images"]}
    est, ref = [], []
    for image_id in rec.reg_image_ids():
        image = rec.image(image_id)
        name = Path(image.name).stem
        if name in truth:
            est.append(image.projection_center())
            ref.append(truth[name])
    est, ref = np.asarray(est), np.asarray(ref)
    sim = umeyama(est, ref)
    err = np.linalg.norm(est - ref, axis=1)
    return {"cameras_compared": len(est), "scale_error_pct": 100.0 * (sim.scale - 1.0),
            "camera_centre_rms_mm": float(np.sqrt(np.mean(err ** 2))), "camera_centre_max_mm": float(err.max()),
            "camera_centre_rms_after_fit_mm": float(np.sqrt(np.mean(np.sum((sim.apply(est) - ref) ** 2, axis=1))))}


def bench_crop(config: dict, data: Path) -> dict:
    """The crop both sides are judged in: the config's crop section when it is a mapping, else the
    hand-set crop of the dataset's ground_truth.json (the default config leaves the crop to the
    landmarks step, which this benchmark does not run)."""
    crop = config.get("crop")
    if isinstance(crop, dict):
        return crop
    return json.loads((data / "ground_truth.json").read_text())["crop"]


def sparse_accuracy(rec, crop: dict, mesh_path: Path) -> dict:
    """Distance (mm) to the true surface of a model's 3D points inside the crop, z 30..200 mm."""
    from reconstruction.crop import crop_mask
    from reconstruction.options import CropOptions

    xyz = np.array([p.xyz for p in rec.points3D.values()], dtype=float).reshape(-1, 3)
    keep = crop_mask(xyz, CropOptions.from_dict(crop)) & (xyz[:, 2] >= 30.0) & (xyz[:, 2] <= 200.0)
    d = surface_distance_mm(xyz[keep], mesh_path) if keep.any() else np.zeros(0)
    return {"sparse_points": int(len(xyz)), "sparse_in_crop": int(keep.sum()),
            "sparse_median_mm": float(np.median(d)) if len(d) else float("nan"),
            "sparse_p95_mm": float(np.percentile(d, 95)) if len(d) else float("nan"),
            "sparse_within_2mm": float(np.mean(d <= 2.0)) if len(d) else float("nan")}


def stock_colmap(image_dir: Path, work: Path, config: dict, data: Path) -> dict:
    """COLMAP's stock pipeline (pycolmap defaults) on image_dir, then our board alignment; figures as run_once."""
    import pycolmap

    from reconstruction.board import BoardSpec
    from reconstruction.board_alignment import align_to_board, transform_model
    from reconstruction.options import ReconstructionOptions
    from reconstruction.sfm import _quiet_colmap, stopwatch

    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    db = work / "database.db"
    options = ReconstructionOptions.from_dict(config.get("reconstruction", {}))
    board = BoardSpec.from_dict(config["board"])
    t: dict = {}
    with _quiet_colmap():                          # log level only; every option is COLMAP's default
        with stopwatch(t, "features"):
            pycolmap.extract_features(db, image_dir)
        with stopwatch(t, "matching"):
            pycolmap.match_exhaustive(db)
        with stopwatch(t, "mapping"):
            models = pycolmap.incremental_mapping(db, image_dir, work / "sparse")
    n_images = len(list(image_dir.iterdir()))
    out = {"photos": n_images, "registered": 0, "timings_s": t}
    if not models:
        out["error"] = "incremental_mapping returned no model"
        return out
    rec = max(models.values(), key=lambda r: (r.num_reg_images(), r.num_points3D()))
    out.update(registered=rec.num_reg_images(), models=len(models),
               reprojection_error_px=float(rec.compute_mean_reprojection_error()))
    try:
        with stopwatch(t, "board_alignment"):
            alignment = align_to_board(rec, image_dir, board, options.max_board_residual_mm,
                                       options.min_board_images)
            transform_model(rec, alignment.world_from_sfm)
    except Exception as exc:  # noqa: BLE001 - the baseline failing is a result, not a crash
        out["error"] = f"board alignment: {exc}"
        return out
    gt = json.loads((data / "ground_truth.json").read_text())
    out.update(board_residual_mm=alignment.residual_rms_mm, board_corners=alignment.n_corners,
               board_images=alignment.n_images, **camera_errors(rec, gt),
               **sparse_accuracy(rec, bench_crop(config, data), data / gt["files"]["mesh"]))
    return out


def sfm_seconds(t: dict, cpu: bool = False) -> float:
    """photos (working images) -> board-aligned sparse model, from a timings dict."""
    suffix = "_cpu_s" if cpu else "_s"
    return sum(t.get(k + suffix, 0.0) for k in ("board_detection", "features", "matching", "mapping",
                                                 "board_alignment"))


def run_once(data: Path, out: Path, config: dict, views: int | None) -> dict:
    from pipeline.io import read_points_ply
    from pipeline.log import configure
    from reconstruction.board import BoardSpec
    from reconstruction.cli_crop import crop_cloud
    from reconstruction.options import CropOptions, InputOptions, ReconstructionOptions
    from pipeline.outdirs import remove_dir
    from reconstruction.reconstruct import RECONSTRUCTION_ENTRIES, run_reconstruction

    configure(str(out / "bench.log"))
    # each run starts from nothing; the guarded removal touches only folders inside --out
    # holding what this bench writes (a reconstruction, copies of photos)
    remove_dir(out / "reconstruction", RECONSTRUCTION_ENTRIES, roots=[out])
    photos = data / "images"
    if views is not None:
        subset = out / "photos"
        remove_dir(subset, roots=[out])
        subset.mkdir(parents=True)
        for p in sorted(photos.iterdir())[:views]:
            shutil.copy(p, subset / p.name)
        photos = subset
    inputs = InputOptions.from_dict({**config.get("input", {}), "photos": str(photos), "scan": None})
    options = ReconstructionOptions.from_dict(config.get("reconstruction", {}))
    board = BoardSpec.from_dict(config["board"])
    crop = CropOptions.from_dict(bench_crop(config, data))
    t0 = time.perf_counter()
    report = run_reconstruction(photos, out / "reconstruction", inputs, board, options)
    t1 = time.perf_counter()
    counts = crop_cloud(out / "reconstruction" / "points.ply", out / "cropped.ply", crop, out / "crop.png")
    t2 = time.perf_counter()
    gt = json.loads((data / "ground_truth.json").read_text())
    pts = read_points_ply(out / "cropped.ply")["points"]
    band = pts[(pts[:, 2] >= 30.0) & (pts[:, 2] <= 200.0)]
    dist = surface_distance_mm(band, data / gt["files"]["mesh"])
    all_dist = surface_distance_mm(read_points_ply(out / "reconstruction" / "points.ply")["points"],
                                   data / gt["files"]["mesh"])
    timings = dict(report["timings_s"])
    timings["crop_s"] = t2 - t1
    timings["photos_to_cropped_s"] = t2 - t0
    return {
        "photos": report["source"]["photos_total"],
        "registered": report["sfm"]["images_registered"],
        "reprojection_error_px": report["sfm"]["mean_reprojection_error_px"],
        "board_residual_mm": report["board"]["residual_rms_mm"],
        "board_corners": report["board"]["corners_used"], "board_images": report["board"]["images_used"],
        "dense_points": report["points"], "cropped_points": int(len(pts)), "crop_counts": counts,
        "points_30_200": int(len(band)),
        "median_mm": float(np.median(dist)) if len(dist) else float("nan"),
        "p95_mm": float(np.percentile(dist, 95)) if len(dist) else float("nan"),
        "share_within_1mm": float(np.mean(dist <= 1.0)) if len(dist) else float("nan"),
        "dense_arm_share_within_2mm": float(np.mean(all_dist <= 2.0)),
        **camera_errors(out / "reconstruction" / "sparse", gt),
        **sparse_accuracy(__import__("pycolmap").Reconstruction(str(out / "reconstruction" / "sparse")),
                          bench_crop(config, data), data / gt["files"]["mesh"]),
        "timings_s": timings,
        "sha256": {rel: hashlib.sha256((out / rel).read_bytes()).hexdigest()[:16]
                   for rel in ("reconstruction/points.ply", "reconstruction/sparse/images.bin", "cropped.ply")},
    }


def main() -> int:
    import yaml

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(REPO / "data" / "synthetic_arm"))
    ap.add_argument("--out", default="/tmp/bench_reconstruction")
    ap.add_argument("--config", default=str(REPO / "configs" / "config.yaml"))
    ap.add_argument("--views", type=int, default=None, help="use only the first N photos")
    ap.add_argument("--repeat", type=int, default=1, help="runs (to check determinism and timing spread)")
    ap.add_argument("--no-baseline", action="store_true", help="skip COLMAP's stock pipeline")
    args = ap.parse_args()
    config = yaml.safe_load(Path(args.config).read_text())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"crop: {'the config' if isinstance(config.get('crop'), dict) else 'ground_truth.json (hand-set)'}: "
          f"{json.dumps(bench_crop(config, Path(args.data)))}")
    runs, stock = [], []
    for k in range(args.repeat):
        load0 = os.getloadavg()
        runs.append(run_once(Path(args.data), out, config, args.views))
        r = runs[-1]
        t = r["timings_s"]
        print(f"run {k + 1} (load average {load0[0]:.2f} at the start): " + ", ".join(f"{name} {t[name]:.1f}s" for name in
                                          ("photos_s", "board_detection_s", "features_s", "matching_s", "mapping_s",
                                           "board_alignment_s", "dense_s", "crop_s") if name in t)
              + f" | photos->cropped {t['photos_to_cropped_s']:.1f}s (target <= {TARGETS['total_s']:.0f}s)")
        print(f"  registered {r['registered']}/{r['photos']}, reprojection {r['reprojection_error_px']:.3f}px, "
              f"board residual {r['board_residual_mm']:.3f}mm ({r['board_corners']} corners, "
              f"{r['board_images']} images)")
        print(f"  points z 30..200: {r['points_30_200']} (>= {TARGETS['points_30_200']}), distance to GT median "
              f"{r['median_mm']:.3f}mm (<= {TARGETS['median_mm']}), p95 {r['p95_mm']:.3f}mm (<= {TARGETS['p95_mm']}), "
              f"scale error {r['scale_error_pct']:+.4f}% (|.| <= {TARGETS['scale_error_pct']}), camera centres "
              f"{r['camera_centre_rms_mm']:.2f}mm RMS")
        if not args.no_baseline:
            load1 = os.getloadavg()
            stock.append(stock_colmap(out / "reconstruction" / "images", out / "stock", config, Path(args.data)))
            b, tb = stock[-1], stock[-1]["timings_s"]
            print(f"  stock COLMAP (load average {load1[0]:.2f} at the start): "
                  + ", ".join(f"{name} {tb[name]:.1f}s" for name in
                              ("features_s", "matching_s", "mapping_s", "board_alignment_s") if name in tb)
                  + (f" | ERROR {b['error']}" if "error" in b else ""), flush=True)
    if stock:
        b, r = stock[-1], runs[-1]
        med = lambda xs: float(np.median(xs))  # noqa: E731
        ours_w = med([sfm_seconds(x["timings_s"]) for x in runs])
        ours_c = med([sfm_seconds(x["timings_s"], True) for x in runs])
        base_w = med([sfm_seconds(x["timings_s"]) for x in stock])
        base_c = med([sfm_seconds(x["timings_s"], True) for x in stock])
        rows = [("photos -> board-aligned sparse, wall s (median of runs)", f"{ours_w:.1f}", f"{base_w:.1f}",
                 f"{base_w / ours_w:.1f}x"),
                ("  same, CPU s (all threads)", f"{ours_c:.1f}", f"{base_c:.1f}", f"{base_c / ours_c:.1f}x"),
                ("registered photos", f"{r['registered']}/{r['photos']}", f"{b['registered']}/{b['photos']}", "")]
        fmt = {"reprojection_error_px": ("mean reprojection error px", "{:.3f}"),
               "board_residual_mm": ("board residual RMS mm", "{:.3f}"),
               "scale_error_pct": ("scale error % (cameras vs truth)", "{:+.4f}"),
               "camera_centre_rms_mm": ("camera centre error RMS mm (no fit)", "{:.2f}"),
               "camera_centre_max_mm": ("camera centre error max mm", "{:.2f}"),
               "sparse_points": ("sparse points", "{:d}"),
               "sparse_in_crop": ("sparse points in crop, z 30..200", "{:d}"),
               "sparse_median_mm": ("  their distance to true surface, median mm", "{:.3f}"),
               "sparse_p95_mm": ("  p95 mm", "{:.3f}"),
               "sparse_within_2mm": ("  share within 2 mm", "{:.3f}")}
        for key, (label, f) in fmt.items():
            rows.append((label, f.format(r[key]) if key in r else "-", f.format(b[key]) if key in b else "-", ""))
        print("\nside by side (last run):")
        w = max(len(x[0]) for x in rows)
        print(f"  {'':{w}s}  {'ours':>10s}  {'stock':>10s}  {'stock/ours':>10s}")
        for label, o, s_, ratio in rows:
            print(f"  {label:{w}s}  {o:>10s}  {s_:>10s}  {ratio:>10s}")
        print(f"  ours only: dense cloud {r['dense_points']} points, cropped z 30..200 {r['points_30_200']}, "
              f"distance median {r['median_mm']:.3f} mm, p95 {r['p95_mm']:.3f} mm; photos -> cropped "
              f"{r['timings_s']['photos_to_cropped_s']:.1f} s (stock: no dense step without CUDA)")
    if args.repeat > 1:
        a = np.array([[r["points_30_200"], r["median_mm"], r["scale_error_pct"]] for r in runs])
        same = all(r["sha256"] == runs[0]["sha256"] for r in runs)
        print(f"outputs byte-identical across runs: {same} {[r['sha256'] for r in runs]}")
        print(f"repeatability: points {a[:, 0].min():.0f}..{a[:, 0].max():.0f}, median "
              f"{a[:, 1].min():.4f}..{a[:, 1].max():.4f} mm, scale {a[:, 2].min():+.5f}..{a[:, 2].max():+.5f} %")
    r = runs[-1]
    passed = {"total_s": r["timings_s"]["photos_to_cropped_s"] <= TARGETS["total_s"],
              "points_30_200": r["points_30_200"] >= TARGETS["points_30_200"],
              "median_mm": r["median_mm"] <= TARGETS["median_mm"], "p95_mm": r["p95_mm"] <= TARGETS["p95_mm"],
              "scale_error_pct": abs(r["scale_error_pct"]) <= TARGETS["scale_error_pct"]}
    print("targets: " + ", ".join(f"{k} {'ok' if v else 'MISSED'}" for k, v in passed.items()))
    (out / "bench.json").write_text(json.dumps({"runs": runs, "stock": stock, "targets": TARGETS, "passed": passed},
                                              indent=2))
    return 0 if all(passed.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
