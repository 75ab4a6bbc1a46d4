"""The bundled synthetic arm dataset (data/synthetic_arm) and its generator.

What is compared, exactly:
* regeneration: views 0 and 1 plus all geometry are regenerated into a temporary folder
  with the bundle's board, seed and options; ground_truth.json, arm_mesh.ply and README.md
  must have the same sha256 as the bundled files; img_000.jpg and img_001.jpg are compared
  as sha256 and, as a fallback (other CPUs may round single floats differently), as decoded
  pixels: at most 0.1 % of the 8-bit values may differ, by at most 4.  Run-to-run determinism
  is checked strictly: a second, independent build renders view 1 to exactly the JPEG bytes
  the generator run wrote.
* geometry: sections of the saved main-body mesh at every ground-truth height lie on the
  ground-truth ellipse (point-to-ellipse distance < 0.01 mm) and cover it (largest angular gap
  below 1 deg); between rings the mesh stays within 0.05 mm of the analytic model.
* cameras: ground-truth poses and intrinsics project the board's corners onto the ChArUco
  corners OpenCV detects in the bundled JPEGs (median < 0.3 px, max < 1 px).
* EXIF: FocalLengthIn35mmFilm/FocalLength/Make/Model present; pycolmap's EXIF focal length
  equals the ground-truth fx.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import ExifTags, Image

from pipeline.errors import InputError
from reconstruction.board import BoardSpec, chessboard_corners_in_world_mm, detect_charuco
from reconstruction.synthetic import arm_model as am
from reconstruction.synthetic.generate import (SyntheticArmOptions, build, encode_jpeg, generate_synthetic_arm,
                                               image_name, render_image)

DATA = Path(__file__).resolve().parents[1] / "data" / "synthetic_arm"
REGENERATED_VIEWS = (0, 1)
CHECKED_VIEWS = tuple(range(0, 40, 5))
SECTION_TOL_MM = 0.01
BETWEEN_RINGS_TOL_MM = 0.05
MAX_GAP_DEG = 1.0


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def gt() -> dict:
    path = DATA / "ground_truth.json"
    if not path.is_file():
        pytest.skip(f"bundled dataset missing: {path} (run `orthosis synthetic-arm`)")
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def board(gt) -> BoardSpec:
    return BoardSpec.from_dict({k: gt["board"][k] for k in ("dictionary", "squares_x", "squares_y", "square_mm",
                                                               "marker_mm")})


@pytest.fixture(scope="module")
def options(gt) -> SyntheticArmOptions:
    return SyntheticArmOptions.from_dict(gt["generator"]["options"])


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory, board, options) -> Path:
    out = tmp_path_factory.mktemp("regen") / "synthetic_arm"
    generate_synthetic_arm(out, board, options, view_indices=REGENERATED_VIEWS)
    return out


@pytest.fixture(scope="module")
def body_mesh(gt):
    import trimesh

    mesh = trimesh.load(DATA / gt["mesh"]["path"], process=False)
    fs, fe = gt["mesh"]["parts"]["body"]["faces"]
    vs, ve = gt["mesh"]["parts"]["body"]["vertices"]
    return trimesh.Trimesh(mesh.vertices[vs:ve], mesh.faces[fs:fe] - vs, process=False)


def point_to_ellipse_mm(xy: np.ndarray, center: np.ndarray, theta: float, a: float, b: float) -> np.ndarray:
    """(N,) Euclidean distance of points (N, 2) to an ellipse (Newton on the foot point's eccentric angle)."""
    d = xy - center
    c, s = np.cos(theta), np.sin(theta)
    x = np.abs(d[:, 0] * c + d[:, 1] * s)
    y = np.abs(-d[:, 0] * s + d[:, 1] * c)
    t = np.arctan2(a * y, b * x)
    for _ in range(30):
        f = (a * a - b * b) * np.cos(t) * np.sin(t) - x * a * np.sin(t) + y * b * np.cos(t)
        df = (a * a - b * b) * np.cos(2 * t) - x * a * np.cos(t) - y * b * np.sin(t)
        t = np.clip(t - f / np.where(np.abs(df) < 1e-12, -1e-12, df), 0.0, 0.5 * np.pi)
    return np.hypot(x - a * np.cos(t), y - b * np.sin(t))


# --- (a) the generator rebuilds the bundle -------------------------------------------------
@pytest.mark.parametrize("name", ["ground_truth.json", "arm_mesh.ply", "README.md"])
def test_regenerated_files_are_byte_identical(regenerated, name):
    assert sha256(regenerated / name) == sha256(DATA / name), name


@pytest.mark.parametrize("view", REGENERATED_VIEWS)
def test_regenerated_images_match_bundle(regenerated, view):
    new, old = regenerated / "images" / image_name(view), DATA / "images" / image_name(view)
    if sha256(new) == sha256(old):
        return
    a = np.asarray(Image.open(new), np.int16)
    b = np.asarray(Image.open(old), np.int16)
    assert a.shape == b.shape
    diff = np.abs(a - b)
    assert np.mean(diff > 0) <= 1e-3 and diff.max() <= 4, (np.mean(diff > 0), diff.max())


def test_render_is_deterministic_and_matches_written_file(regenerated, board, options):
    """A second, independent build renders view 1 to the very bytes the generator run wrote."""
    sa = build(board, options)
    pixels = render_image(sa, 1)
    data = encode_jpeg(pixels, sa.camera, options.jpeg_quality)
    assert data == encode_jpeg(pixels.copy(), sa.camera, options.jpeg_quality)
    assert data == (regenerated / "images" / image_name(1)).read_bytes()


# --- ground truth content -------------------------------------------------------------------
def test_ground_truth_layout(gt):
    heights = [e["height_mm"] for e in gt["ellipses"]]
    assert heights == [30.0 + 5.0 * k for k in range(45)]
    for e in gt["ellipses"]:
        assert e["center_mm"][2] == e["height_mm"]
        assert 0.0 <= e["theta_rad"] < np.pi and e["a_mm"] >= e["b_mm"] > 0
    assert gt["units"] == "mm" and gt["frame"].startswith("world")
    cam = gt["camera"]
    assert cam["model"] == "PINHOLE" and (cam["width"], cam["height"]) == (768, 1024)
    assert len(gt["images"]) == gt["generator"]["options"]["views"] == 40
    for img in gt["images"]:
        assert (DATA / img["name"]).is_file()
        T, Tinv = np.array(img["world_from_cam"]), np.array(img["cam_from_world"])
        np.testing.assert_allclose(T @ Tinv, np.eye(4), atol=1e-6)   # numbers are rounded to 1e-9
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-8)
        assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
        assert 0.0 < T[2, 3] and np.linalg.norm(T[:3, 3]) < 1000.0  # above the board, ~0.5 m away
    assert gt["crop"] == am.CROP
    parts = gt["mesh"]["parts"]
    assert parts["body"]["faces"][0] == 0 and parts["body"]["vertices"][0] == 0


def test_ground_truth_values_are_the_analytic_model(gt):
    model = am.ground_truth_ellipses(np.array([e["height_mm"] for e in gt["ellipses"]]))
    for e, m in zip(gt["ellipses"], model):
        for key in ("theta_rad", "a_mm", "b_mm"):
            assert abs(e[key] - m[key]) < 1e-8
        np.testing.assert_allclose(e["center_mm"], m["center_mm"], atol=1e-8)
    # realistic proportions: elbow ~43 x 33, wrist ~30 x 20, palm ~42 x 16, twist 25..35 deg
    by_h = {e["height_mm"]: e for e in gt["ellipses"]}
    assert 40 <= by_h[30.0]["a_mm"] <= 45 and 30 <= by_h[30.0]["b_mm"] <= 35
    assert abs(by_h[205.0]["a_mm"] - 30) < 1 and abs(by_h[205.0]["b_mm"] - 20) < 1
    assert by_h[250.0]["a_mm"] > 40 and 15 <= by_h[250.0]["b_mm"] <= 18
    twist = np.degrees(by_h[250.0]["theta_rad"] - by_h[30.0]["theta_rad"])
    assert 25 <= twist <= 35


# --- (b) ground truth agrees with the saved mesh ----------------------------------------------
def test_mesh_sections_lie_on_ground_truth_ellipses(gt, body_mesh):
    from trimesh.intersections import mesh_plane

    for e in gt["ellipses"]:
        h = e["height_mm"]
        seg = mesh_plane(body_mesh, plane_normal=[0, 0, 1], plane_origin=[0, 0, h])    # (S, 2, 3)
        assert len(seg) >= 360, h
        assert np.abs(seg[..., 2] - h).max() < 1e-6
        s = np.linspace(0.0, 1.0, 5)[:, None, None]
        pts = (seg[None, :, 0, :2] * (1 - s) + seg[None, :, 1, :2] * s).reshape(-1, 2)  # ends and inner points
        c = np.array(e["center_mm"][:2])
        dist = point_to_ellipse_mm(pts, c, e["theta_rad"], e["a_mm"], e["b_mm"])
        assert dist.max() < SECTION_TOL_MM, (h, dist.max())
        d = pts - c
        ct, st = np.cos(e["theta_rad"]), np.sin(e["theta_rad"])
        t = np.sort(np.arctan2((-d[:, 0] * st + d[:, 1] * ct) / e["b_mm"], (d[:, 0] * ct + d[:, 1] * st) / e["a_mm"]))
        gaps = np.diff(np.concatenate([t, [t[0] + 2 * np.pi]]))
        assert np.degrees(gaps.max()) < MAX_GAP_DEG, (h, np.degrees(gaps.max()))


def test_mesh_between_rings_follows_the_model(body_mesh):
    from trimesh.intersections import mesh_plane

    for h in (31.25, 101.25, 206.25, 226.25, 246.25):   # half way between rings
        seg = mesh_plane(body_mesh, plane_normal=[0, 0, 1], plane_origin=[0, 0, h])
        prof = am.body_profile(np.array([h]))
        dist = point_to_ellipse_mm(seg[:, 0, :2], prof["center_mm"][0], prof["theta_rad"][0], prof["a_mm"][0],
                                   prof["b_mm"][0])
        assert dist.max() < BETWEEN_RINGS_TOL_MM, (h, dist.max())


def test_mesh_parts_are_closed_and_sized(gt):
    import trimesh

    mesh = trimesh.load(DATA / gt["mesh"]["path"], process=False)
    assert len(mesh.faces) == gt["mesh"]["n_faces"] <= 200_000
    for name, r in gt["mesh"]["parts"].items():
        part = trimesh.Trimesh(mesh.vertices[r["vertices"][0]:r["vertices"][1]],
                               mesh.faces[r["faces"][0]:r["faces"][1]] - r["vertices"][0], process=False)
        assert part.is_watertight and part.is_winding_consistent and part.volume > 0, name
    bundle_mb = sum(p.stat().st_size for p in DATA.rglob("*") if p.is_file()) / 1e6
    assert bundle_mb < 15.0


def test_crop_margins_thumb_leaves_through_the_orthosis_wall():
    """The thumb crosses the orthosis side wall between the rings at 220 and 250 (paper: H ~ 23 cm);
    the fixed thumb plane removes it as far as the geometry allows (arm_model docstring)."""
    r = am.crop_report()
    # GT sections up to 220 with their +-2 mm bands: untouched by the thumb plane and by the thumb
    assert r["body_to_thumb_plane_max_mm_z<=222"] < -10.0
    lo, hi = r["thumb_exit_z_range_mm"]
    assert 225.0 < lo < 230.0 and 245.0 < hi < 250.0, (lo, hi)
    assert 236.0 <= r["thumb_exit_axis_z_mm"] <= 242.0
    assert r["thumb_outside_body_min_z_mm"] > 222.0 + 3.0
    # the plane cuts the body only at the top of the thumb's band (partial arcs at 250), shallowly
    shares = r["body_cut_share_by_height"]
    assert shares["230"] == shares["235"] == shares["240"] == 0.0
    assert 245.0 < r["body_cut_from_z_mm"] < 247.5
    assert shares["245"] == 0.0 and 0.15 < shares["250"] < 0.35
    assert r["body_sliver_depth_mm_z<=252"] < 5.0
    # what the crop keeps of the thumb outside the body: a collar at its root, next to the body surface
    assert 0 < r["thumb_outside_body_kept_side_count"] and r["thumb_outside_body_kept_side_share"] < 0.1
    assert r["thumb_kept_side_max_distance_mm"] < 9.0
    assert r["thumb_kept_side_area_share"] < 0.1 and r["thumb_kept_side_area_mm2"] < 350.0
    z0, z1 = r["thumb_kept_side_z_range_mm"]
    assert lo - 0.5 <= z0 and z1 < r["body_cut_from_z_mm"] + 0.5
    assert r["finger_min_z_mm"] > 262.0 + 2.0


def test_bundled_thumb_against_the_crop(gt):
    """On the saved mesh: the thumb surface outside the body lies above the 220 band; what the
    crop keeps of it stays within 9 mm of the body (point-to-ellipse distance in its section);
    beyond the thumb plane, plenty of it lies between the rings at 220 and 250 (the thumb hole)."""
    import trimesh

    mesh = trimesh.load(DATA / gt["mesh"]["path"], process=False)
    vs, ve = gt["mesh"]["parts"]["thumb"]["vertices"]
    v = np.asarray(mesh.vertices[vs:ve], np.float64)
    rho, _, _ = am.to_section_coords(v)
    out = v[rho > 1.0]
    assert out[:, 2].min() > 222.0 + 3.0
    crop = gt["crop"]
    side = {p["name"]: (out - p["point_mm"]) @ (np.array(p["normal"]) / np.linalg.norm(p["normal"]))
            for p in crop["planes"]}
    kept = out[(side["thumb"] <= 0.0) & (side["fingers"] <= 0.0) & (out[:, 2] >= crop["base_mm"])]
    assert len(kept) > 0
    prof = am.body_profile(kept[:, 2])
    dist = np.array([point_to_ellipse_mm(p[None, :2], prof["center_mm"][i], prof["theta_rad"][i], prof["a_mm"][i],
                                         prof["b_mm"][i])[0] for i, p in enumerate(kept)])
    assert dist.max() < 9.0, (len(kept), dist.max())
    beside = (side["thumb"] > 0.0) & (out[:, 2] > 220.0) & (out[:, 2] < 250.0)
    assert np.count_nonzero(beside) >= 200


# --- (c) ground-truth cameras against detected ChArUco corners ----------------------------------
def test_cameras_project_board_corners_onto_detections(gt, board):
    K = np.array(gt["camera"]["K_opencv"])
    corners_world = chessboard_corners_in_world_mm(board)
    errors = []
    for k in CHECKED_VIEWS:
        image = np.asarray(Image.open(DATA / gt["images"][k]["name"]).convert("RGB"))
        det = detect_charuco(image, board)
        assert len(det["marker_ids"]) >= 6, k
        T = np.array(gt["images"][k]["cam_from_world"])
        p = corners_world[det["corner_ids"]] @ T[:3, :3].T + T[:3, 3]
        uv = p @ K.T
        errors.append(np.linalg.norm(uv[:, :2] / uv[:, 2:] - det["corners_px"], axis=1))
    err = np.concatenate(errors)
    assert len(err) >= 4 * len(CHECKED_VIEWS)
    assert np.median(err) < 0.3 and err.max() < 1.0, (np.median(err), err.max())


def test_report_every_view_sees_enough_markers(gt):
    report = json.loads((DATA / gt["files"]["report"]).read_text())
    assert len(report["images"]) == len(gt["images"])
    assert report["min_markers_detected"] >= gt["generator"]["options"]["min_markers"]
    margins, model = report["crop_margins_mm"], am.crop_report()
    assert set(margins) == set(model)
    for key in ("thumb_exit_axis_z_mm", "thumb_kept_side_max_distance_mm", "body_cut_from_z_mm"):
        assert abs(margins[key] - model[key]) < 1e-6, key


# --- (d) EXIF ------------------------------------------------------------------------------------
def test_exif_focal_length_matches_intrinsics(gt):
    cam = gt["camera"]
    path = DATA / gt["images"][0]["name"]
    exif = Image.open(path).getexif()
    sub = exif.get_ifd(ExifTags.IFD.Exif)
    assert sub[ExifTags.Base.FocalLengthIn35mmFilm] == cam["focal_35mm"]
    assert abs(float(sub[ExifTags.Base.FocalLength]) - cam["exif"]["FocalLength"]) < 1e-9
    assert exif[ExifTags.Base.Make] == cam["exif"]["Make"] and exif[ExifTags.Base.Model] == cam["exif"]["Model"]
    f = cam["focal_35mm"] * np.hypot(cam["width"], cam["height"]) / 43.27
    assert abs(cam["fx"] - f) < 1e-6 and cam["fx"] == cam["fy"]
    assert (cam["cx"], cam["cy"]) == (cam["width"] / 2, cam["height"] / 2)
    pycolmap = pytest.importorskip("pycolmap")
    bitmap = pycolmap.Bitmap.read(str(path), False)
    assert abs(bitmap.exif_focal_length() - cam["fx"]) < 1e-6 * cam["fx"]


# --- options and CLI -----------------------------------------------------------------------------
def test_options_and_cli_config(repo):
    from reconstruction.synthetic.cli import board_from_config

    with pytest.raises(InputError, match="unknown key 'view'"):
        SyntheticArmOptions.from_dict({"view": 3})
    with pytest.raises(InputError, match="jpeg_quality"):
        SyntheticArmOptions(jpeg_quality=101)
    spec = board_from_config(repo / "configs" / "config.yaml")
    assert spec == BoardSpec("DICT_5X5_100", 7, 5, 40.0, 30.0)
    with pytest.raises(InputError, match="config file not found"):
        board_from_config(repo / "configs" / "missing.yaml")
