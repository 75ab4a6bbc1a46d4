"""A triangle-mesh scan: sampled uniformly by area (``SCAN_SAMPLES_PER_MM2``), with the colours and
normals of the faces the samples fall on."""

from __future__ import annotations

import numpy as np

from reconstruction import tolerances as tol
from reconstruction.inputs import InputKind


def accepts(geometry) -> bool:
    import trimesh

    return isinstance(geometry, trimesh.Trimesh) and len(geometry.faces) > 0 and float(geometry.area) > 0


def sample_mesh(mesh, scale_to_mm: float, seed: int) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Area-uniform samples of a mesh -> points (N,3) file units, colors (N,3) uint8|None, normals (N,3)."""
    import trimesh

    area_mm2 = float(mesh.area) * scale_to_mm ** 2
    count = int(np.clip(area_mm2 * tol.SCAN_SAMPLES_PER_MM2, tol.SCAN_MIN_POINTS, tol.SCAN_MAX_SAMPLES))
    has_color = getattr(mesh.visual, "kind", None) in ("vertex", "face")
    if has_color:
        points, face_index, colors = trimesh.sample.sample_surface(mesh, count, sample_color=True, seed=seed)
        colors = np.asarray(colors)[:, :3].astype(np.uint8)
    else:
        points, face_index = trimesh.sample.sample_surface(mesh, count, seed=seed)
        colors = None
    normals = np.asarray(mesh.face_normals)[face_index]
    return np.asarray(points, float), colors, normals


INPUT = InputKind(name="mesh", label="mesh", source_key="scan", order=10, accepts=accepts, points=sample_mesh)
