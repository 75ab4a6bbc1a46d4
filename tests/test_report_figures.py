"""Off-screen renders (pipeline/render.py) and the report's figures and tables (report/*.py).

Small synthetic inputs; no workflow run.  The renders must work without a display
(they pick OSMesa/EGL) and be deterministic; the tables must say what the stage
outputs say.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from pipeline import render
import report.cli as rf
import report.design
import report.ellipses
import report.fabrication
import report.html
import report.reconstruction
import report.sweep
from pipeline.errors import InputError
from pipeline.io import write_json, write_points_ply


def _png(path: Path) -> np.ndarray:
    from PIL import Image

    assert path.is_file() and path.stat().st_size > 1000, path
    return np.asarray(Image.open(path).convert("RGB"), dtype=float)


def _not_blank(img: np.ndarray) -> None:
    assert img.std() > 5.0
    assert (img.min(axis=2) < 200).mean() > 0.01       # some non-white content


def _arm_points(n: int = 6000, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 250, n)
    a, b = 40 - 0.05 * z, 30 - 0.03 * z
    return np.column_stack([a * np.cos(t), b * np.sin(t), z])


def _cylinder_mesh(n: int = 5, rings=(30.0, 140.0, 250.0)) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = np.array([[45 * np.cos(a), 35 * np.sin(a), z] for z in rings for a in t])
    F = []
    for c in range(len(rings) - 1):
        for i in range(n):
            p, q, r, s = c * n + i, c * n + (i + 1) % n, (c + 1) * n + i, (c + 1) * n + (i + 1) % n
            F += [[p, q, s], [p, s, r]]
    return V, np.array(F)


def test_headless_window_is_chosen_without_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("VTK_DEFAULT_OPENGL_WINDOW", raising=False)
    choice = render.configure_headless()
    assert choice in ("vtkOSOpenGLRenderWindow", "vtkEGLRenderWindow"), choice


def test_render_cloud_is_deterministic_and_not_blank(tmp_path):
    pts = _arm_points()
    lines = [render.ellipse_polyline([0, 0, z], 0.1, 38, 28) for z in (50, 150)]
    a = render.render_cloud_png(pts, None, tmp_path / "a.png", "test cloud", polylines=lines, window_px=(600, 400))
    b = render.render_cloud_png(pts, None, tmp_path / "b.png", "test cloud", polylines=lines, window_px=(600, 400))
    ia, ib = _png(a), _png(b)
    assert ia.shape == (400, 600, 3)
    _not_blank(ia)
    assert np.abs(ia - ib).mean() < 1.0


def test_render_mesh_on_cloud_and_bodies_on_tray(tmp_path):
    V, F = _cylinder_mesh()
    out = render.render_mesh_on_cloud_png(V, F, _arm_points(), tmp_path / "m.png", "zeta=3", window_px=(600, 300))
    _not_blank(_png(out))
    flat = np.array([[100, 100, 0], [300, 100, 0], [300, 200, 0], [100, 200, 0]], float)
    top = flat + [0, 0, 3]
    Vb = np.vstack([flat, top])
    Fb = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5],
                   [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    out = render.render_bodies_on_tray_png([(Vb, Fb, (240, 240, 235), "panels"), (Vb + [0, 120, 0], Fb, (45, 45, 45),
                                            "creases")], (490, 390, 200), tmp_path / "t.png", window_px=(800, 400))
    _not_blank(_png(out))
    with pytest.raises(ValueError):
        render.render_bodies_on_tray_png([(Vb, Fb, (1, 1, 1), "x")], (490, 390), tmp_path / "x.png", views=("side",))


def test_set_camera_frames_the_box():
    class _Cam:
        view_angle = 30.0
        parallel_scale = 1.0

    class _P:
        camera = _Cam()
        camera_position = None

        def enable_parallel_projection(self):
            pass

        def reset_camera_clipping_range(self):
            pass

    p = _P()
    render.set_camera(p, (-50, 50, -40, 40, 0, 250), render.FRONT)
    eye, centre, up = map(np.asarray, p.camera_position)
    np.testing.assert_allclose(centre, [0, 0, 125])
    assert up[2] == 1.0
    # the full height (250 mm) fits in the 30° view angle from that distance
    dist = np.linalg.norm(eye - centre)
    assert 125 / np.tan(np.radians(15)) <= dist + 1e-6 <= 1.2 * 125 / np.tan(np.radians(15))


def test_reconstruction_table_flags_a_large_board_residual():
    rep = {"source": {"kind": "photos", "path": "x", "photos_total": 40, "photos_usable": 40, "skipped": [],
                      "focal_prior": ["exif"]},
           "sfm": {"images_total": 40, "images_registered": 39, "unregistered": ["img_007.jpg"], "points3d": 9000,
                   "mean_reprojection_error_px": 0.8, "matcher": "exhaustive"},
           "board": {"residual_rms_mm": 3.1, "residual_max_mm": 6.0, "corners_used": 20, "corners_triangulated": 24,
                     "images_used": 30, "scale_mm_per_sfm_unit": 101.5},
           "points": 120000, "timings_s": {"sfm_s": 100.0, "total_s": 300.0},
           "options": {"reconstruction": {"max_board_residual_mm": 2.0, "min_board_images": 3}}}
    rows, fail = report.reconstruction.reconstruction_rows(rep)
    named = {r[0]: (r, f) for r, f in zip(rows, fail)}
    assert named["registered images / total"][0][1] == "39 / 40"
    assert "img_007.jpg" in named["registered images / total"][0][2]
    assert named["board (scale) residual RMS (mm)"][1] is True
    assert named["mean reprojection error (px)"][1] is False
    html = report.html.table(rows, ("quantity", "value", "note"), fail)
    assert html.count('class="fail"') == 1


def test_figures_of_ellipses_design_sweep_fabrication(tmp_path):
    ell = [{"height_mm": float(h), "center_mm": [0.0, 0.0, float(h)], "theta_rad": 0.1, "a_mm": 40 - 0.05 * h,
            "b_mm": 30 - 0.03 * h, "n_points": 300, "rms_mm": 0.2, "share_outside": 0.5, "runtime_s": 0.01}
           for h in range(30, 255, 5)]
    write_json(tmp_path / "ellipses.json", {"ellipses": ell, "rejected": [{"height_mm": 255.0, "reason": "too few points"}]})
    report.ellipses.figure_ellipses(tmp_path / "ellipses.json", tmp_path / "res.png", tmp_path / "ell.html")
    _not_blank(_png(tmp_path / "res.png"))
    text = (tmp_path / "ell.html").read_text()
    # size check (header + "not recorded"), fit summary (header + 8), one row per ellipse (header + 45)
    assert "too few points" in text and text.count("<tr") == 2 + 8 + 1 + len(ell) + 1
    assert "not recorded (no size check from the ellipses stage" in text

    V, F = _cylinder_mesh()
    import trimesh

    trimesh.Trimesh(V, F, process=False).export(tmp_path / "folded.ply")
    write_points_ply(tmp_path / "cropped.ply", _arm_points())
    xy = [[0, 0], [100, 0], [100, 80], [0, 80]]
    fold = {"file_spec": 1.2, "frame_unit": "mm", "vertices_coords": xy, "edges_vertices": [[0, 1], [1, 2], [2, 3],
            [3, 0], [0, 2]], "edges_assignment": ["B", "B", "B", "B", "M"], "faces_vertices": [[0, 1, 2], [0, 2, 3]],
            "orthosis:faces_overlap": [False, True]}
    write_json(tmp_path / "cp.fold", fold)
    design = {"parameters": {"select": "manual", "heights_mm": [30, 140, 250], "cuts": 3, "polygon_degree": 5,
                             "weights": [10, 1], "tol_length_mm": 20, "tol_developability_deg": 1},
              "metrics": {"mean_length_violation_mm": 0.0, "max_length_violation_mm": 0.0,
                          "mean_developability_violation_deg": 1.5, "max_developability_violation_deg": 3.0,
                          "within_paper_filter": False, "converged": True, "n_evaluations": 12, "runtime_s": 0.1},
              "ellipses": ell[:3]}
    write_json(tmp_path / "design.json", design)
    report.design.figure_design(tmp_path / "design.json", tmp_path / "folded.ply", tmp_path / "cp.fold", tmp_path / "cropped.ply",
                     tmp_path / "arm.png", tmp_path / "cp.png", tmp_path / "design.html")
    _not_blank(_png(tmp_path / "arm.png"))
    _not_blank(_png(tmp_path / "cp.png"))
    text = (tmp_path / "design.html").read_text()
    assert text.count('class="fail"') == 2            # developability above the paper's filter, not within it

    sel = {"winner": {"design_id": 3, "rank": 1, "zeta": 7, "polygon_degree": 5, "weights": [10, 1],
                      "heights_mm": [30, 65, 250], "score": 7.5, "metrics": {"twist_deg": 10.0}},
           "runners_up": [{"design_id": 4, "rank": 2, "zeta": 6, "polygon_degree": 6, "weights": [1, 1],
                           "heights_mm": [30, 250], "score": 8.0, "metrics": {}}],
           "counts": {"evaluated": 24, "passed": 20}, "explanation": "lowest score"}
    write_json(tmp_path / "selected.json", sel)
    report.sweep.figure_sweep(tmp_path / "selected.json", tmp_path / "sweep.html")
    text = (tmp_path / "sweep.html").read_text()
    assert re.search(r"<td class=num>1</td><td class=num>3</td>", text) and "lowest score" in text

    (tmp_path / "ticket.md").write_text("# Print ticket: test\n\n| body | mass |\n|---|---:|\n| panels | 10 |\n")
    write_json(tmp_path / "ticket.json", {"total_mass_g_estimate": 10.0})
    report.fabrication.figure_fabrication(tmp_path / "ticket.json", tmp_path / "ticket.md", tmp_path / "ticket.html")
    text = (tmp_path / "ticket.html").read_text()
    assert "<title>Print ticket: test</title>" in text and "<table>" in text
    assert "<script" not in text and "http" not in text     # self-contained


def test_missing_input_is_one_line_input_error(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        report.sweep.figure_sweep(tmp_path / "nope.json", tmp_path / "x.html")
    write_json(tmp_path / "e.json", {"ellipses": []})
    with pytest.raises(InputError, match="no ellipses"):
        report.ellipses.figure_ellipses(tmp_path / "e.json", tmp_path / "x.png", tmp_path / "x.html")


def test_command_line(tmp_path):
    import argparse

    parser = argparse.ArgumentParser()
    rf.add_arguments(parser)
    write_json(tmp_path / "selected.json", {"winner": {"rank": 1, "metrics": {}}, "runners_up": []})
    args = parser.parse_args(["sweep", "--selected", str(tmp_path / "selected.json"), "--table-html",
                              str(tmp_path / "t.html"), "--top", "3"])
    rf.run(args)
    assert (tmp_path / "t.html").is_file()
    with pytest.raises(SystemExit):
        parser.parse_args(["nonsense"])


def test_fmt():
    assert report.html.fmt(None) == "–"
    assert report.html.fmt(True) == "yes"
    assert report.html.fmt(12345) == "12,345"
    assert report.html.fmt(0.1234567) == "0.123"
    assert report.html.fmt(2.0) == "2"
    assert report.html.fmt(2.5e-7) == "2.5e-07"
    assert report.html.fmt([1.0, 2.25]) == "[1, 2.25]"
    assert json.loads(json.dumps(report.html.fmt({"a": 1})))
