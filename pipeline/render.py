"""Off-screen pyvista renders for the report, the same on a laptop, a headless server or a cluster node.

Every function here writes one PNG atomically and returns its path.  Nothing
opens a window: :func:`plotter` sets ``pyvista.OFF_SCREEN`` and, when there is
no X display, asks VTK for Mesa's OSMesa window (``libosmesa6``) or, without
it, EGL (``libegl1``/``libegl-mesa0``); ``scripts/setup.sh`` installs both.
Cameras are placed from the data's bounds and fixed angles, point clouds are
subsampled with a fixed seed, so the same input renders the same picture.

    render_cloud_png(points_mm, colors, out_png, title)            # a point cloud, two views
    render_mesh_on_cloud_png(vertices, faces, points, out_png)     # e.g. the folded orthosis on the arm
    render_bodies_on_tray_png([(V, F, colour, name), ...], tray_mm, out_png)

Coordinates are the world frame in mm (docs/config.md): z up along the arm.
"""

from __future__ import annotations

import ctypes.util
import os
from pathlib import Path
from collections.abc import Sequence

import numpy as np

from pipeline.io import atomic_path

WINDOW_PX = (1600, 900)
BACKGROUND = "white"
POINT_COLOR = (0.30, 0.30, 0.33)
MESH_COLOR = (0.95, 0.55, 0.20)
MAX_POINTS = 150_000          # more points only slow the software renderer down
SEED = 0

# (azimuth, elevation) in degrees of the camera direction seen from the target,
# azimuth from +x towards +y, elevation above the xy-plane
FRONT = (-90.0, 8.0)          # looking along +y, z up
OBLIQUE = (-55.0, 25.0)
TOP = (-90.0, 89.9)


def configure_headless() -> str | None:
    """Choose an off-screen OpenGL window for VTK when there is no display; returns the choice.

    VTK reads ``VTK_DEFAULT_OPENGL_WINDOW`` each time it creates a window, so this
    works even when pyvista was imported earlier.  A value already set is kept.
    """
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return os.environ.get("VTK_DEFAULT_OPENGL_WINDOW")
    if "VTK_DEFAULT_OPENGL_WINDOW" not in os.environ:
        if ctypes.util.find_library("OSMesa"):
            os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkOSOpenGLRenderWindow"
        elif ctypes.util.find_library("EGL"):
            os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    return os.environ.get("VTK_DEFAULT_OPENGL_WINDOW")


def plotter(window_px: Sequence[int] = WINDOW_PX, shape: tuple[int, int] = (1, 1)):
    """An off-screen ``pyvista.Plotter`` with a white background and a fixed light kit."""
    configure_headless()
    import pyvista as pv

    pv.OFF_SCREEN = True
    p = pv.Plotter(off_screen=True, window_size=[int(window_px[0]), int(window_px[1])], shape=shape,
                   border=False, lighting="light_kit")
    p.set_background(BACKGROUND)
    return p


def subsample(points: np.ndarray, colors: np.ndarray | None = None, max_points: int = MAX_POINTS,
              seed: int = SEED) -> tuple[np.ndarray, np.ndarray | None]:
    """At most ``max_points`` of ``points`` (and their colours), the same ones for the same input."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) <= max_points:
        return points, None if colors is None else np.asarray(colors)
    idx = np.sort(np.random.default_rng(seed).choice(len(points), max_points, replace=False))
    return points[idx], None if colors is None else np.asarray(colors)[idx]


def set_camera(p, bounds: Sequence[float], view: tuple[float, float], zoom: float = 1.0,
               parallel: bool = False, aspect: float = 1.0) -> None:
    """Look at the centre of ``bounds`` (xmin, xmax, ymin, ymax, zmin, zmax) from ``view`` (azimuth,
    elevation, degrees), z up, from just far enough that the box fills a viewport of ``aspect``
    (width / height)."""
    b = np.asarray(bounds, dtype=np.float64)
    lo, hi = b[0::2], b[1::2]
    centre = 0.5 * (lo + hi)
    az, el = np.radians(view[0]), np.radians(view[1])
    direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    up = np.array([0.0, 0.0, 1.0]) if abs(view[1]) < 80.0 else np.array([0.0, 1.0, 0.0])
    right = np.cross(up, direction)
    right /= np.linalg.norm(right)
    up_v = np.cross(direction, right)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - centre
    half_w = max(float(np.abs(corners @ right).max()), 1e-6)
    half_h = max(float(np.abs(corners @ up_v).max()), 1e-6)
    depth = float(np.abs(corners @ direction).max())
    half = max(half_h, half_w / max(aspect, 1e-6)) / zoom    # half the visible height
    angle = 30.0                                             # VTK's default view angle
    distance = depth + half / np.tan(np.radians(angle / 2))
    p.camera_position = [tuple(centre + distance * direction), tuple(centre), tuple(up)]
    p.camera.view_angle = angle
    if parallel:
        p.enable_parallel_projection()
        p.camera.parallel_scale = half
    p.reset_camera_clipping_range()


def bounds_of(*arrays: np.ndarray) -> tuple[float, ...]:
    pts = np.vstack([np.asarray(a, dtype=np.float64).reshape(-1, 3) for a in arrays if a is not None and len(a)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])


def _robust_box(points: np.ndarray, share: float = 0.002) -> np.ndarray:
    """Two corners of the box holding all but ``share`` of the points per axis (stray points do
    not pull the camera away); a few points may fall outside the frame."""
    if len(points) < 100:
        return np.asarray(points)
    return np.percentile(points, [100 * share / 2, 100 * (1 - share / 2)], axis=0)


def _cloud(points: np.ndarray):
    import pyvista as pv

    return pv.PolyData(np.ascontiguousarray(points, dtype=np.float32))


def _add_points(p, points: np.ndarray, colors: np.ndarray | None, point_size: float, opacity: float = 1.0,
                color=None) -> None:
    cloud = _cloud(points)
    kw = dict(point_size=point_size, render_points_as_spheres=True, opacity=opacity, show_scalar_bar=False,
              lighting=True, ambient=0.35, diffuse=0.75)
    if colors is not None and np.asarray(colors).reshape(-1, 3).astype(float).std(axis=0).max() < 2.0:
        colors = None                     # one colour for all (e.g. a scan without colours): show height instead
    if colors is not None and color is None:
        c = np.asarray(colors)
        if c.dtype != np.uint8:
            c = np.clip(np.round(c * 255.0), 0, 255).astype(np.uint8)
        cloud["rgb"] = c.reshape(-1, 3)
        p.add_mesh(cloud, scalars="rgb", rgb=True, **kw)
    elif color is None:
        cloud["z (mm)"] = points[:, 2]
        p.add_mesh(cloud, scalars="z (mm)", cmap="viridis", **kw)
    else:
        p.add_mesh(cloud, color=color, **kw)


def _add_polylines(p, polylines: Sequence[np.ndarray] | None, color=(0.85, 0.1, 0.1), width: float = 3.0,
                   radius_mm: float | None = None) -> None:
    """Curves as lines of ``width`` px, or as tubes of ``radius_mm`` (visible among big points)."""
    import pyvista as pv

    for line in polylines or ():
        line = np.asarray(line, dtype=np.float64).reshape(-1, 3)
        if len(line) >= 2:
            poly = pv.lines_from_points(line, close=False)
            if radius_mm:
                p.add_mesh(poly.tube(radius=radius_mm, n_sides=10), color=color, smooth_shading=True)
            else:
                p.add_mesh(poly, color=color, line_width=width, lighting=False)


def polydata(vertices: np.ndarray, faces: np.ndarray):
    import pyvista as pv

    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    cells = np.column_stack([np.full(len(faces), 3, dtype=np.int64), faces]).ravel()
    return pv.PolyData(np.asarray(vertices, dtype=np.float64).reshape(-1, 3), cells)


def save_screenshot(p, out_png: str | os.PathLike) -> Path:
    out = Path(out_png)
    with atomic_path(out) as tmp:
        p.screenshot(str(tmp))
    p.close()
    return out


def corner_label(p, text: str, position: str = "upper_left", size: int = 11) -> None:
    """Text in a corner; VTK's built-in font has no Greek, so a few symbols are spelled out."""
    for sym, word in (("ζ", "zeta"), ("θ", "theta"), ("φ", "phi"), ("×", "x"), ("…", "...")):
        text = text.replace(sym, word)
    if text:
        p.add_text(text, position=position, font_size=size, color="black")


def render_cloud_png(points_mm: np.ndarray, colors: np.ndarray | None, out_png: str | os.PathLike, title: str = "",
                     polylines: Sequence[np.ndarray] | None = None, views: Sequence[tuple[float, float]] = (FRONT, OBLIQUE),
                     view_titles: Sequence[str] = ("front (x-z)", "oblique"), window_px: Sequence[int] = WINDOW_PX,
                     point_size: float = 2.5, max_points: int = MAX_POINTS,
                     line_radius_mm: float | None = None) -> Path:
    """A point cloud from ``views`` side by side.

    points_mm: (N, 3) world mm.  colors: (N, 3) uint8 or float 0-1 (one colour for all: coloured by
    height instead), or None to colour by height z.  polylines: optional curves drawn with it (e.g.
    the fitted ellipses), each (K, 3) mm, as lines or, with ``line_radius_mm``, as tubes.
    """
    pts, cols = subsample(points_mm, colors, max_points)
    if len(pts) == 0:
        raise ValueError("render_cloud_png: no points")
    bounds = bounds_of(_robust_box(pts), *(polylines or ()))
    p = plotter(window_px, shape=(1, len(views)))
    for k, view in enumerate(views):
        p.subplot(0, k)
        _add_points(p, pts, cols, point_size)
        _add_polylines(p, polylines, radius_mm=line_radius_mm)
        set_camera(p, bounds, view, zoom=0.92, aspect=window_px[0] / len(views) / window_px[1])
        corner_label(p, title if k == 0 else "", "upper_left", 11)
        corner_label(p, view_titles[k] if k < len(view_titles) else "", "lower_left", 9)
    return save_screenshot(p, out_png)


def render_mesh_on_cloud_png(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, out_png: str | os.PathLike,
                             title: str = "", point_colors: np.ndarray | None = None,
                             views: Sequence[tuple[float, float]] = (FRONT, OBLIQUE, (90.0, 8.0)),
                             view_titles: Sequence[str] = ("front", "oblique", "back"),
                             window_px: Sequence[int] = WINDOW_PX, mesh_color=MESH_COLOR, mesh_opacity: float = 0.35,
                             point_size: float = 2.0, max_points: int = MAX_POINTS) -> Path:
    """A triangle mesh (e.g. the folded orthosis) drawn see-through with its edges over a point cloud (the arm).

    vertices: (V, 3) mm, faces: (F, 3) int; points: (N, 3) mm, grey unless ``point_colors`` is given.
    """
    pts, cols = subsample(points, point_colors, max_points)
    mesh = polydata(vertices, faces)
    edges = mesh.extract_all_edges()
    bounds = bounds_of(np.asarray(vertices).reshape(-1, 3), _robust_box(pts) if len(pts) else None)
    p = plotter(window_px, shape=(1, len(views)))
    for k, view in enumerate(views):
        p.subplot(0, k)
        if len(pts):
            _add_points(p, pts, cols, point_size, color=None if cols is not None else POINT_COLOR)
        p.add_mesh(mesh, color=mesh_color, opacity=mesh_opacity, smooth_shading=False)
        p.add_mesh(edges, color=(0.45, 0.2, 0.0), line_width=2.0, lighting=False)
        set_camera(p, bounds, view, zoom=0.92, aspect=window_px[0] / len(views) / window_px[1])
        corner_label(p, title if k == 0 else "", "upper_left", 11)
        corner_label(p, view_titles[k] if k < len(view_titles) else "", "lower_left", 9)
    return save_screenshot(p, out_png)


def _rgb(colour) -> tuple[float, float, float]:
    c = np.asarray(colour, dtype=np.float64).ravel()[:3]
    return tuple(float(x) for x in (c / 255.0 if c.max() > 1.0 else c))


def render_bodies_on_tray_png(bodies: Sequence[tuple[np.ndarray, np.ndarray, object, str]],
                              tray_mm: Sequence[float], out_png: str | os.PathLike, title: str = "",
                              window_px: Sequence[int] = WINDOW_PX,
                              views: Sequence[str] = ("top", "oblique"), oblique_tray_opacity: float = 0.5) -> Path:
    """Printable bodies lying on the printer tray: top view of the whole tray and an oblique close-up
    (the fabrication stage's render.png; docs' overview figure).

    bodies: [(vertices (N, 3) tray-frame mm, triangles (M, 3), colour rgb(a) 0-255 or 0-1, name)];
    tray_mm: (x, y[, z]) build plate size, the tray spans [0, x] x [0, y] at z = 0;
    views: any of "top" (whole tray, parallel projection) and "oblique" (the part, true thickness);
    oblique_tray_opacity: 0 leaves the tray out of the oblique view.
    """
    if not bodies:
        raise ValueError("render_bodies_on_tray_png: no bodies")
    bad = [v for v in views if v not in ("top", "oblique")]
    if bad:
        raise ValueError(f"render_bodies_on_tray_png: unknown view {bad[0]!r}; expected 'top' or 'oblique'")
    if not os.environ.get("DISPLAY"):
        # without an X server VTK's default window only warns and falls back; ask for OSMesa directly
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
    import pyvista as pv

    p = pv.Plotter(off_screen=True, shape=(1, len(views)), window_size=list(window_px), border=False)
    tray = pv.Box(bounds=(0.0, float(tray_mm[0]), 0.0, float(tray_mm[1]), -2.0, 0.0))
    meshes = []
    for verts, tris, colour, name in bodies:
        faces = np.column_stack([np.full(len(tris), 3), tris]).ravel()
        meshes.append((pv.PolyData(np.asarray(verts, dtype=np.float64), faces), np.asarray(_rgb(colour)), name))
    for k, view in enumerate(views):
        p.subplot(0, k)
        p.set_background("white")
        opacity = 1.0 if view == "top" else oblique_tray_opacity
        if opacity > 0:
            p.add_mesh(tray, color=(0.72, 0.76, 0.80), opacity=opacity, show_edges=False)
        for mesh, colour, name in meshes:
            p.add_mesh(mesh, color=colour, smooth_shading=False, specular=0.1, label=name)
        if view == "top":
            p.view_xy()
            p.enable_parallel_projection()
            p.add_text(title or "flat on the tray (top view)", font_size=10, color="black")
            p.add_text(",  ".join(name for _, _, name in meshes), position="lower_left", font_size=9, color="black")
            p.reset_camera(bounds=tray.bounds)
        else:
            lo = np.min([m.points.min(axis=0) for m, _, _ in meshes], axis=0)
            hi = np.max([m.points.max(axis=0) for m, _, _ in meshes], axis=0)
            centre, size = 0.5 * (lo + hi), float(np.max(hi - lo))
            p.camera_position = [(centre + np.array([0.25, -0.9, 0.6]) * size).tolist(), centre.tolist(), (0.0, 0.0, 1.0)]
            p.reset_camera(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))   # keeps the direction
            p.add_text(title if (k == 0 and title) else "oblique view, true thickness", font_size=10, color="black")
    out = Path(out_png)
    with atomic_path(out) as tmp:
        p.screenshot(str(tmp))
    p.close()
    return out


def ellipse_polyline(center_mm: Sequence[float], theta_rad: float, a_mm: float, b_mm: float, n: int = 96,
                     offset_mm: float = 0.0) -> np.ndarray:
    """A closed (n + 1, 3) polyline of the ellipse at height center_mm[2] (for ``polylines``);
    ``offset_mm`` enlarges both semi-axes (to draw it just outside the cloud)."""
    t = np.linspace(0.0, 2.0 * np.pi, n + 1)
    x, y = (a_mm + offset_mm) * np.cos(t), (b_mm + offset_mm) * np.sin(t)
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.column_stack([center_mm[0] + c * x - s * y, center_mm[1] + s * x + c * y, np.full_like(t, center_mm[2])])
