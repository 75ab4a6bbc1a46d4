"""The input kinds' registry (reconstruction/inputs/): photos, mesh and point cloud, one module
each; a scan's kind follows from what its file holds; a new kind is one new module."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
import trimesh

import reconstruction.inputs as inputs
from pipeline.errors import InputError
from reconstruction.scan_import import import_scan


def test_the_three_kinds_are_registered_in_the_order_they_are_tried():
    assert inputs.input_kinds() == ("photos", "mesh", "point_cloud")
    assert inputs.source_kind("photos").name == "photos"
    with pytest.raises(InputError, match="input kind 'video' is not known; expected one of photos, mesh, point_cloud"):
        inputs.input_kind("video")


def _arm_mesh() -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=30.0, height=250.0, sections=48)


def test_a_mesh_is_sampled_by_area_and_a_cloud_taken_as_it_is(tmp_path):
    mesh = _arm_mesh()
    mesh.export(tmp_path / "mesh.ply")
    got = import_scan(tmp_path / "mesh.ply", seed=3)
    assert got.info["kind"] == "mesh" and got.normals is not None
    # every sample lies on the (48-sided) cylinder: on its side or on a cap ...
    p = got.points_mm
    r, on_cap = np.hypot(p[:, 0], p[:, 1]), np.isclose(np.abs(p[:, 2]), 125.0, atol=1e-6)
    apothem = 30.0 * np.cos(np.pi / 48)
    assert np.all(on_cap | ((r >= apothem - 1e-6) & (r <= 30.0 + 1e-6)))
    # ... and by area: the caps' share of the samples is their share of the area
    cap_area = 2 * 0.5 * 48 * 30.0 ** 2 * np.sin(2 * np.pi / 48)
    side_area = 48 * 2 * 30.0 * np.sin(np.pi / 48) * 250.0
    assert on_cap.mean() == pytest.approx(cap_area / (cap_area + side_area), abs=0.01)
    cloud = np.random.default_rng(0).normal(size=(5000, 3)) * [30, 30, 60]
    trimesh.PointCloud(cloud).export(tmp_path / "cloud.ply")
    got = import_scan(tmp_path / "cloud.ply")
    assert got.info["kind"] == "point cloud"
    assert np.allclose(got.points_mm, cloud)          # taken as it is (PLY float32 precision aside)


def test_a_new_kind_is_one_new_module(tmp_path, monkeypatch):
    """docs/extending.md's example: a module in the package's folder is all a kind takes."""
    extra = tmp_path / "kinds"
    extra.mkdir()
    (extra / "decimated_cloud.py").write_text(textwrap.dedent('''
        """A very dense point cloud, thinned to every k-th point before the stages see it."""
        import numpy as np

        from reconstruction.inputs import InputKind


        def accepts(geometry):
            return not hasattr(geometry, "faces") and len(geometry.vertices) > 20_000


        def every_fourth(geometry, scale_to_mm, seed):
            v = np.asarray(geometry.vertices, float)
            return v[np.isfinite(v).all(1)][::4], None, None


        INPUT = InputKind(name="decimated_cloud", label="decimated point cloud", source_key="scan", order=50,
                          accepts=accepts, points=every_fourth)
    '''))
    monkeypatch.setattr(inputs, "__path__", [*inputs.__path__, str(extra)])
    inputs._registry.cache_clear()
    try:
        assert inputs.input_kinds() == ("photos", "mesh", "decimated_cloud", "point_cloud")
        cloud = np.random.default_rng(1).normal(size=(40_000, 3)) * [30, 30, 60]
        trimesh.PointCloud(cloud).export(tmp_path / "dense.ply")
        got = import_scan(tmp_path / "dense.ply")
        assert got.info["kind"] == "decimated point cloud" and len(got.points_mm) == 10_000
    finally:
        monkeypatch.undo()
        inputs._registry.cache_clear()
    assert inputs.input_kinds() == ("photos", "mesh", "point_cloud")
