"""PNG renders for the report (pyvista, off-screen): both bodies flat on the tray
(:func:`render_tray`, drawn by pipeline.render) and the folded solid on the arm
(:func:`render_folded`).

Tray: left, top view of the whole tray (the crease network in dark grey between white panels);
right, oblique view of the part showing the sheet thickness.  Coordinates: tray frame, mm.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pipeline.io import atomic_path


def render_tray(path: str | Path, bodies: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int, int], str]],
                tray_mm: tuple[float, float, float], title: str = "", window_px: tuple[int, int] = (1600, 800)) -> Path:
    """Write a PNG of ``bodies`` [(vertices_mm (N, 3) tray frame, triangles (M, 3), rgba 0-255, label)]
    on a tray of ``tray_mm`` (x, y, z) mm.  Returns the path.

    The foundation's :func:`pipeline.render.render_bodies_on_tray_png` draws it (top view of the
    whole tray, oblique view of the part)."""
    from pipeline.render import render_bodies_on_tray_png

    return render_bodies_on_tray_png(bodies, tray_mm, path, title=title, window_px=window_px)


def render_folded(path: str | Path, folded, solid: dict, points_mm: np.ndarray | None,
                  rgba: tuple[int, int, int, int], title: str = "", window_px: tuple[int, int] = (1600, 800),
                  max_points: int = 60000) -> Path:
    """Write a PNG of the folded panel solids (fabrication.folded_solid.FoldedPanels, world mm) on
    the arm cloud (N, 3) world mm: front and side views.  Panels of a colliding pair and cloud
    points beyond the intrusion tolerance are drawn red."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
    import pyvista as pv

    bad_faces = {f for c in solid.get("collisions", []) for f in c["faces"]}
    plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=list(window_px), border=False)
    cloud = None
    if points_mm is not None and len(points_mm):
        step = max(1, int(np.ceil(len(points_mm) / max_points)))
        cloud = pv.PolyData(np.asarray(points_mm[::step], dtype=np.float64))
    meshes = []
    for f, s in zip(folded.face, folded.solids):
        m = s.to_mesh()
        v = np.asarray(m.vert_properties, dtype=np.float64)[:, :3]
        tri = np.asarray(m.tri_verts, dtype=np.int64)
        faces = np.column_stack([np.full(len(tri), 3), tri]).ravel()
        meshes.append((pv.PolyData(v, faces), int(f) in bad_faces))
    intr = getattr(folded, "intrusion_points_mm", None)
    views = [((0.0, -1.0, 0.15), "front (-y)"), ((1.0, 0.2, 0.25), "side (+x), thumb side")]
    for col, (direction, label) in enumerate(views):
        plotter.subplot(0, col)
        plotter.set_background("white")
        if cloud is not None:
            plotter.add_mesh(cloud, color=(0.85, 0.62, 0.52), point_size=2.0, render_points_as_spheres=False)
        for mesh, bad in meshes:
            plotter.add_mesh(mesh, color=(0.85, 0.1, 0.1) if bad else np.asarray(rgba[:3]) / 255.0,
                             smooth_shading=False, specular=0.1, show_edges=False)
        if intr is not None and len(intr):
            plotter.add_mesh(pv.PolyData(np.asarray(intr, dtype=np.float64)), color=(0.9, 0.0, 0.0), point_size=5.0)
        lo = np.min([m.points.min(axis=0) for m, _ in meshes], axis=0) if meshes else np.zeros(3)
        hi = np.max([m.points.max(axis=0) for m, _ in meshes], axis=0) if meshes else np.ones(3)
        centre, size = 0.5 * (lo + hi), float(np.max(hi - lo))
        plotter.camera_position = [(centre + np.asarray(direction) * 2.5 * size).tolist(), centre.tolist(), (0.0, 0.0, 1.0)]
        plotter.reset_camera(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
        plotter.add_text(title if col == 0 else label, font_size=9, color="black")
        if col == 0:
            plotter.add_text(f"{label}; white: rigid panels in their folded pose, skin: the arm cloud, red: collisions "
                             "and points outside the inner face", position="lower_left", font_size=8, color="black")
    path = Path(path)
    with atomic_path(path) as tmp:
        plotter.screenshot(str(tmp))
    plotter.close()
    return path
