"""PNG render of both bodies flat on the tray (pyvista, off-screen) for the report.

Left: top view of the whole tray (the crease network in dark grey between white panels).
Right: oblique view of the part showing the sheet thickness.  Coordinates: tray frame, mm.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pipeline.io import atomic_path


def render_tray(path: str | Path, bodies: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int, int], str]],
                tray_mm: tuple[float, float, float], title: str = "", window_px: tuple[int, int] = (1600, 800)) -> Path:
    """Write a PNG of ``bodies`` [(vertices_mm (N, 3) tray frame, triangles (M, 3), rgba 0-255, label)]
    on a tray of ``tray_mm`` (x, y, z) mm.  Returns the path."""
    if not os.environ.get("DISPLAY"):
        # without an X server VTK's default window only warns and falls back; ask for OSMesa directly
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
    import pyvista as pv

    plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=list(window_px), border=False)
    tray = pv.Box(bounds=(0.0, tray_mm[0], 0.0, tray_mm[1], -2.0, 0.0))
    meshes = []
    for verts, tris, rgba, label in bodies:   # label: e.g. "white: panels (VeroWhitePlus)"
        faces = np.column_stack([np.full(len(tris), 3), tris]).ravel()
        meshes.append((pv.PolyData(np.asarray(verts, dtype=np.float64), faces), np.asarray(rgba[:3]) / 255.0, label))
    for col in (0, 1):
        plotter.subplot(0, col)
        plotter.set_background("white")
        plotter.add_mesh(tray, color=(0.72, 0.76, 0.80), opacity=1.0 if col == 0 else 0.5, show_edges=False)
        for mesh, color, label in meshes:
            plotter.add_mesh(mesh, color=color, smooth_shading=False, specular=0.1, label=label)
        if col == 0:
            plotter.view_xy()
            plotter.enable_parallel_projection()
            plotter.add_text(title or "flat on the tray (top view)", font_size=10, color="black")
            key = ",  ".join(label for _, _, label in meshes)
            plotter.add_text(key, position="lower_left", font_size=9, color="black")
            plotter.reset_camera(bounds=tray.bounds)
        else:
            lo = np.min([m.points.min(axis=0) for m, _, _ in meshes], axis=0)
            hi = np.max([m.points.max(axis=0) for m, _, _ in meshes], axis=0)
            centre = 0.5 * (lo + hi)
            size = float(np.max(hi - lo))
            plotter.camera_position = [(centre + np.array([0.25, -0.9, 0.6]) * size).tolist(), centre.tolist(),
                                       (0.0, 0.0, 1.0)]
            plotter.reset_camera(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))   # keeps the direction
            plotter.add_text("oblique view, true thickness", font_size=10, color="black")
    path = Path(path)
    with atomic_path(path) as tmp:
        plotter.screenshot(str(tmp))
    plotter.close()
    return path
