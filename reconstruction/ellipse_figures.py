"""Figures of the ellipse set E: cuts at several heights (paper Fig. 7a) and a 3-D stack view.

Both read the cloud (N, 3) (world frame, mm) and the ellipses.json document of
:func:`reconstruction.ellipses.fit_ellipse_set`; both write PNGs atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pipeline.io import atomic_path

N_CUTS = 4                 # panels of the cuts figure, as in Fig. 7a
CURVE_SAMPLES = 361        # points per drawn ellipse
MAX_STACK_POINTS = 150_000  # the 3-D view shows at most this many cloud points (evenly strided)


def ellipse_curve(e: dict, n: int = CURVE_SAMPLES) -> np.ndarray:
    """(n, 3) points of an ellipses.json record, world frame, mm (closed: first == last)."""
    phi = np.linspace(0.0, 2.0 * np.pi, n)
    c, s = np.cos(e["theta_rad"]), np.sin(e["theta_rad"])
    lx, ly = e["a_mm"] * np.cos(phi), e["b_mm"] * np.sin(phi)
    cx, cy, h = e["center_mm"]
    return np.column_stack((cx + c * lx - s * ly, cy + s * lx + c * ly, np.full(n, h)))


def _pick(ellipses: list[dict], k: int) -> list[dict]:
    if len(ellipses) <= k:
        return list(ellipses)
    idx = np.unique(np.round(np.linspace(0, len(ellipses) - 1, k)).astype(int))
    return [ellipses[i] for i in idx]


def plot_cuts(points_mm: np.ndarray, result: dict, path: str | os.PathLike, n_cuts: int = N_CUTS) -> None:
    """Cuts at ``n_cuts`` heights spread over E: slice points, fitted ellipse, centre and axes."""
    from matplotlib.figure import Figure

    from reconstruction.ellipse_fit import signed_distances
    from reconstruction.tolerances import OUTSIDE_TOL_MM
    from reconstruction.ellipses import Slicer

    band = result["options"]["band_mm"]
    enclose = bool(result["options"].get("enclose", False))
    chosen = _pick(result["ellipses"], n_cuts)
    slicer = Slicer(points_mm)
    ncol = min(len(chosen), 2) or 1
    nrow = max(1, int(np.ceil(len(chosen) / ncol)))
    fig = Figure(figsize=(5.0 * ncol, 4.6 * nrow), dpi=110, layout="constrained")
    for i, e in enumerate(chosen):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        xy = slicer.xy(e["height_mm"], band)
        curve = ellipse_curve(e)
        params = [e["center_mm"][0], e["center_mm"][1], e["theta_rad"], e["a_mm"], e["b_mm"]]
        out = signed_distances(xy, params) > OUTSIDE_TOL_MM if enclose else np.zeros(len(xy), bool)
        ax.scatter(xy[~out, 0], xy[~out, 1], s=2, c="0.45", lw=0, label=f"P_H ({len(xy)} points)")
        if out.any():   # enclose: the points the ellipse still leaves outside
            ax.scatter(xy[out, 0], xy[out, 1], s=3, c="tab:orange", lw=0,
                       label=f"outside: {100 * e['share_outside']:.1f} %, max {e['max_outside_mm']:.2f} mm")
        ax.plot(curve[:, 0], curve[:, 1], c="tab:red", lw=1.6, label="fitted ellipse")
        cx, cy, _ = e["center_mm"]
        c, s = np.cos(e["theta_rad"]), np.sin(e["theta_rad"])
        for r, (ux, uy) in ((e["a_mm"], (c, s)), (e["b_mm"], (-s, c))):
            ax.plot([cx - r * ux, cx + r * ux], [cy - r * uy, cy + r * uy], c="tab:red", lw=0.7, ls="--")
        ax.plot([cx], [cy], "+", c="tab:red", ms=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_title(f"H = {e['height_mm']:g} mm: a = {e['a_mm']:.1f}, b = {e['b_mm']:.1f} mm, "
                     f"RMS {e['rms_mm']:.2f} mm", fontsize=9)
        ax.legend(loc="lower right", fontsize=7, markerscale=4)
        ax.grid(alpha=0.3)
    rejected = result.get("rejected", [])
    title = f"Ellipse set E: {len(result['ellipses'])} ellipses"
    if rejected:
        hs = ", ".join(f"{r['height_mm']:g}" for r in rejected[:8])
        title += f", {len(rejected)} slices left out (H = {hs}"
        title += ", ...)" if len(rejected) > 8 else ")"
    fig.suptitle(title, fontsize=10)
    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, format="png")


def render_stack(points_mm: np.ndarray, result: dict, path: str | os.PathLike,
                 window_size: tuple[int, int] = (1000, 1200)) -> None:
    """Off-screen pyvista render of the cloud (grey) with every ellipse of E (coloured by height)."""
    import pyvista as pv

    pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    if len(pts) > MAX_STACK_POINTS:
        pts = pts[np.linspace(0, len(pts) - 1, MAX_STACK_POINTS).round().astype(np.intp)]
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    plotter.set_background("white")
    plotter.add_points(pv.PolyData(pts), color="#9a9a9a", point_size=2.0, opacity=0.5)
    ellipses = result["ellipses"]
    if ellipses:
        curves = [ellipse_curve(e) for e in ellipses]
        n = CURVE_SAMPLES
        lines = np.hstack([np.r_[n, np.arange(n) + k * n] for k in range(len(curves))])
        poly = pv.PolyData(np.vstack(curves), lines=lines)
        poly["height_mm"] = np.repeat([e["height_mm"] for e in ellipses], n)
        plotter.add_mesh(poly, scalars="height_mm", cmap="viridis", line_width=3,
                         scalar_bar_args={"title": "H [mm]", "color": "black"})
    plotter.add_axes(color="black")
    plotter.camera_position = "iso"
    plotter.camera.elevation = -10.0
    plotter.reset_camera()
    with atomic_path(Path(path)) as tmp:
        plotter.screenshot(str(tmp))
    plotter.close()
