"""The CPU multi-view stereo on true cameras: accuracy against the exact arm surface.

SfM is bypassed: the pycolmap model is built from the bundled dataset's ground-truth poses,
with sparse points sampled on the true mesh (visible ones only), so the test isolates the
stereo and fusion and runs in seconds at reduced resolution.
"""

import json

import numpy as np
import pytest

from conftest import DATA

N_VIEWS = 12


def _gt_model(gt, n_views):
    import open3d as o3d
    import pycolmap

    cam = gt["camera"]
    rec = pycolmap.Reconstruction()
    rec.add_camera_with_trivial_rig(pycolmap.Camera.create_from_model_name(
        1, "PINHOLE", cam["fx"], cam["width"], cam["height"]))
    rec.camera(1).params = [cam["fx"], cam["fy"], cam["cx"], cam["cy"]]
    # the first views of the middle ring
    images = [im for im in gt["images"] if im["ring"] == 1][:n_views]
    mesh = o3d.io.read_triangle_mesh(str(DATA / gt["files"]["mesh"]))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    import trimesh

    tm = trimesh.load(str(DATA / gt["files"]["mesh"]), process=False)
    surface = trimesh.sample.sample_surface(tm, 4000, seed=1)[0]
    poses = []
    keypoints = np.zeros((len(surface), 2))              # placeholders: the stereo reads tracks, not pixels
    for k, im in enumerate(images):
        t = np.asarray(im["cam_from_world"], float)
        poses.append(t)
        rec.add_image_with_trivial_frame(
            pycolmap.Image(name=im["name"].split("/")[-1], keypoints=keypoints, camera_id=1, image_id=k + 1),
            pycolmap.Rigid3d(pycolmap.Rotation3d(t[:3, :3]), t[:3, 3].reshape(3, 1)))
    # visibility of each surface sample in each view (ray cast from the camera centre)
    seen = np.zeros((len(surface), len(poses)), bool)
    for k, t in enumerate(poses):
        c = -t[:3, :3].T @ t[:3, 3]
        d = surface - c
        dist = np.linalg.norm(d, axis=1)
        rays = np.hstack([np.broadcast_to(c, d.shape), d / dist[:, None]]).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        x = surface @ t[:3, :3].T + t[:3, 3]
        u, v = cam["fx"] * x[:, 0] / x[:, 2] + cam["cx"], cam["fy"] * x[:, 1] / x[:, 2] + cam["cy"]
        seen[:, k] = (hit >= dist - 0.5) & (u >= 0) & (u < cam["width"]) & (v >= 0) & (v < cam["height"])
    for idx in np.flatnonzero(seen.sum(1) >= 2):
        track = pycolmap.Track()
        for k in np.flatnonzero(seen[idx]):
            track.add_element(int(k) + 1, int(idx))
        rec.add_point3D(surface[idx], track)
    return rec


@pytest.mark.skipif(not (DATA / "ground_truth.json").is_file(), reason="bundled dataset missing (make dataset)")
def test_cpu_stereo_on_true_cameras_is_sub_millimetre():
    from reconstruction.accuracy import surface_distance_mm
    from reconstruction.dense_cpu import DenseCpuOptions, arm_box, dense_cpu

    gt = json.loads((DATA / "ground_truth.json").read_text())
    rec = _gt_model(gt, N_VIEWS)
    box = arm_box(rec, (gt["board"]["squares_x"] * gt["board"]["square_mm"] / 2,
                        gt["board"]["squares_y"] * gt["board"]["square_mm"] / 2))
    cloud = dense_cpu(rec, DATA / "images", DenseCpuOptions(max_image_size_px=512, pixel_stride=1), box)
    p = cloud.points_mm
    arm = p[(p[:, 2] >= 30) & (p[:, 2] <= 200)]
    dist = surface_distance_mm(arm, DATA / gt["files"]["mesh"])
    print(f"{len(arm)} points, median {np.median(dist):.3f} mm, p95 {np.percentile(dist, 95):.3f} mm")
    assert len(arm) > 5000
    assert np.median(dist) < 0.5 and np.percentile(dist, 95) < 2.0
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1, atol=1e-6)
    # normals face the cameras: the arm's normals point away from its axis
    radial = arm[:, :2] - np.median(arm[:, :2], axis=0)
    n_arm = cloud.normals[(p[:, 2] >= 30) & (p[:, 2] <= 200)]
    assert np.mean((n_arm[:, :2] * radial).sum(1) > 0) > 0.9
