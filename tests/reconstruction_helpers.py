"""Small synthetic scenes for the reconstruction unit tests (no SfM needed).

Board views are rendered by warping the exact board image with the homography
of a pinhole camera; the pycolmap model holds those cameras in an SfM frame that
is a known similarity away from the world frame.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from reconstruction.board import BoardSpec, board_image, world_from_board_cv

SPEC = BoardSpec("DICT_5X5_100", 7, 5, 40.0, 30.0)


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """cam_from_world (R (3,3), t (3,)) of a camera at ``eye`` looking at ``target`` (OpenCV axes)."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r = np.vstack([x, y, z])
    return r, -r @ eye


def ring_cameras(n: int, radius_mm: float = 450.0, height_mm: float = 350.0,
                 target=(0.0, 0.0, 0.0), seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    poses = []
    for k in range(n):
        a = 2 * np.pi * k / n + rng.uniform(-0.1, 0.1)
        eye = np.array([radius_mm * np.cos(a), radius_mm * np.sin(a), height_mm + rng.uniform(-40, 40)])
        poses.append(look_at(eye, np.asarray(target, float) + rng.uniform(-20, 20, 3)))
    return poses


def render_board_view(spec: BoardSpec, r: np.ndarray, t: np.ndarray, focal: float, size=(640, 480),
                      supersample: int = 2) -> np.ndarray:
    """Grey image (h, w) uint8 of the board on a mid-grey table seen by a pinhole camera (cam_from_world R, t)."""
    ppm, margin = 8.0, 10.0
    tex = board_image(spec, ppm, margin)
    w, h = size
    s = supersample
    k_cv = np.array([[focal * s, 0, (w * s - 1) / 2.0], [0, focal * s, (h * s - 1) / 2.0], [0, 0, 1]])
    world_from_cv = world_from_board_cv(spec)
    cam_from_cv_r = r @ world_from_cv[:3, :3]
    cam_from_cv_t = r @ world_from_cv[:3, 3] + t
    plane = np.column_stack([cam_from_cv_r[:, 0], cam_from_cv_r[:, 1], cam_from_cv_t])
    tex_to_cv = np.array([[1 / ppm, 0, 0.5 / ppm - margin], [0, 1 / ppm, 0.5 / ppm - margin], [0, 0, 1]])
    hom = k_cv @ plane @ tex_to_cv
    big = cv2.warpPerspective(tex, hom, (w * s, h * s), flags=cv2.INTER_LINEAR, borderValue=128)
    return cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)


def board_scene(tmp: Path, spec: BoardSpec = SPEC, n: int = 8, focal: float = 700.0, size=(640, 480),
                render_spec: BoardSpec | None = None):
    """pycolmap model (SfM frame) + image folder of rendered board views.

    Returns (reconstruction, image_dir, sfm_from_world as (scale, R, t)).
    """
    import pycolmap

    from reconstruction.similarity import Similarity

    image_dir = Path(tmp) / "images"
    image_dir.mkdir(parents=True, exist_ok=True)
    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera.create_from_model_name(1, "SIMPLE_PINHOLE", focal, size[0], size[1])
    rec.add_camera_with_trivial_rig(cam)
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    sfm_from_world = Similarity(0.013, q, np.array([0.4, -1.2, 2.5]))
    for k, (r, t) in enumerate(ring_cameras(n)):
        name = f"view_{k:02d}.png"
        grey = render_board_view(render_spec or spec, r, t, focal, size)
        cv2.imwrite(str(image_dir / name), cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))   # RGB like a phone
        # cam_from_sfm = cam_from_world ∘ world_from_sfm; with x_w = (R_s^T (x_s - t_s)) / s
        s, rs, ts = sfm_from_world.scale, sfm_from_world.rotation, sfm_from_world.translation
        r_s = r @ rs.T
        t_s = s * t - r_s @ ts
        image = pycolmap.Image(name=name, camera_id=1, image_id=k + 1)
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(r_s), t_s.reshape(3, 1))
        rec.add_image_with_trivial_frame(image, pose)
    return rec, image_dir, sfm_from_world
