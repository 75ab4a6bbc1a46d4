"""Atomic outputs: a failed write leaves nothing behind; a good one reads back exactly."""

from __future__ import annotations

import os

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.io import atomic_path, read_json, read_points_ply, write_json, write_points_ply


def test_failed_write_leaves_no_file(tmp_path):
    target = tmp_path / "out" / "cloud.ply"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("stage failed half way")
    assert not target.exists()
    assert list(target.parent.iterdir()) == []


def test_outputs_get_normal_permissions(tmp_path):
    write_json(tmp_path / "a.json", {"x": np.float64(1.5), "v": np.arange(3)})
    mode = os.stat(tmp_path / "a.json").st_mode & 0o777
    assert mode & 0o044 == 0o044  # group/other readable like any plain file under a normal umask
    assert read_json(tmp_path / "a.json") == {"x": 1.5, "v": [0, 1, 2]}


def test_ply_round_trip_is_exact_and_deterministic(tmp_path):
    rng = np.random.default_rng(0)
    points = (rng.normal(size=(500, 3)) * 100).astype(np.float32).astype(np.float64)
    colors = rng.integers(0, 256, size=(500, 3), dtype=np.uint8)
    write_points_ply(tmp_path / "a.ply", points, colors)
    write_points_ply(tmp_path / "b.ply", points, colors)
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()
    back = read_points_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(back["points"], points)
    np.testing.assert_array_equal(back["colors"], colors)


def test_ply_reader_gives_what_open3d_reads(tmp_path):
    """The NumPy path (binary little-endian vertex PLYs) and the Open3D fallback (ASCII, faces)
    against Open3D itself, the independent reader."""
    import open3d as o3d

    from pipeline.io import _read_binary_vertex_ply

    rng = np.random.default_rng(1)
    points = rng.normal(size=(300, 3)) * 50
    normals = rng.normal(size=(300, 3))
    colors = rng.integers(0, 256, size=(300, 3), dtype=np.uint8)
    write_points_ply(tmp_path / "ours.ply", points, colors, normals)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pc.colors = o3d.utility.Vector3dVector(colors / 255.0)
    pc.normals = o3d.utility.Vector3dVector(normals)
    o3d.io.write_point_cloud(str(tmp_path / "o3d_binary.ply"), pc, write_ascii=False)
    o3d.io.write_point_cloud(str(tmp_path / "o3d_ascii.ply"), pc, write_ascii=True)
    assert _read_binary_vertex_ply(tmp_path / "ours.ply") is not None
    assert _read_binary_vertex_ply(tmp_path / "o3d_binary.ply") is not None
    assert _read_binary_vertex_ply(tmp_path / "o3d_ascii.ply") is None          # Open3D reads it
    for name in ("ours.ply", "o3d_binary.ply", "o3d_ascii.ply"):
        ref = o3d.io.read_point_cloud(str(tmp_path / name))
        back = read_points_ply(tmp_path / name)
        np.testing.assert_array_equal(back["points"], np.asarray(ref.points))
        np.testing.assert_array_equal(back["normals"], np.asarray(ref.normals))
        np.testing.assert_array_equal(back["colors"], np.round(np.asarray(ref.colors) * 255).astype(np.uint8))
    cut = (tmp_path / "ours.ply").read_bytes()
    (tmp_path / "cut.ply").write_bytes(cut[: len(cut) // 2])
    assert _read_binary_vertex_ply(tmp_path / "cut.ply") is None               # truncated: not read as fewer points
    (tmp_path / "empty.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 0\n"
                                         b"property float x\nproperty float y\nproperty float z\nend_header\n")
    with pytest.raises(InputError, match="empty.ply: no points could be read"):
        read_points_ply(tmp_path / "empty.ply")


def test_missing_and_malformed_inputs_name_the_file(tmp_path):
    with pytest.raises(InputError, match="nothere.json: file not found"):
        read_json(tmp_path / "nothere.json")
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(InputError, match="bad.json: not valid JSON"):
        read_json(tmp_path / "bad.json")
