"""A point-cloud scan (or a mesh without usable faces): its finite vertices as they are, with their
colours when the file has one per vertex."""

from __future__ import annotations

import numpy as np

from reconstruction.inputs import InputKind


def accepts(geometry) -> bool:
    return len(getattr(geometry, "vertices", ())) > 0


def cloud_points(geometry, scale_to_mm: float, seed: int) -> tuple[np.ndarray, np.ndarray | None, None]:
    """The finite vertices (N, 3) file units and their colours (N, 3) uint8 (or None); no normals."""
    vertices = np.asarray(geometry.vertices, float)
    finite = np.isfinite(vertices).all(1)
    colors = None
    raw_colors = getattr(geometry, "colors", None)
    if raw_colors is not None and len(raw_colors) == len(geometry.vertices) and len(raw_colors):
        colors = np.asarray(raw_colors)[:, :3].astype(np.uint8)[finite]
    return vertices[finite], colors, None


INPUT = InputKind(name="point_cloud", label="point cloud", source_key="scan", order=90, accepts=accepts,
                  points=cloud_points)
