"""Accuracy of a cloud against a ground-truth mesh (benchmark and tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def surface_distance_mm(points_mm: np.ndarray, mesh_path: str | Path) -> np.ndarray:
    """(N,) unsigned distance (mm) of points (N, 3) to the triangles of a mesh file (same frame, mm).

    Exact point-to-triangle distance with Open3D's RaycastingScene.compute_distance.
    """
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(mesh_path))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    query = o3d.core.Tensor(np.asarray(points_mm, np.float32).reshape(-1, 3))
    return scene.compute_distance(query).numpy().astype(np.float64)
