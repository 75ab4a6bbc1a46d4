"""Virtual phone camera: intrinsics from a 35 mm-equivalent focal length, poses, EXIF.

Conventions
-----------
* Camera axes (OpenCV and COLMAP): +x right, +y down, +z the viewing direction.
* ``world_from_cam`` (4, 4): p_world = world_from_cam @ [p_cam, 1]; its columns are the camera
  axes and centre in world coordinates (mm).  ``cam_from_world`` is its inverse, COLMAP's image
  pose (R, t): p_cam = R p_world + t.
* Pixels (COLMAP convention): the top-left image corner is (0, 0), the centre of pixel
  (col, row) is (col + 0.5, row + 0.5); the principal point is the image centre (W/2, H/2).
  OpenCV puts pixel centres on integers: cx_opencv = cx - 0.5, cy_opencv = cy - 0.5.
* Focal length: fx = fy = f35 * sqrt(W^2 + H^2) / 43.27 px, the diagonal (CIPA) definition of
  the 35 mm equivalent with the 43.27 mm diagonal of a 36 x 24 mm frame, which is exactly what
  pycolmap 4.2 / COLMAP read from EXIF ``FocalLengthIn35mmFilm`` (checked in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import ExifTags, Image
from PIL.TiffImagePlugin import IFDRational

FRAME_35MM_DIAGONAL_MM = 43.27     # COLMAP's constant (sqrt(36^2 + 24^2) = 43.2666)
NOMINAL_SENSOR_DIAGONAL_MM = 6.4   # only for the EXIF FocalLength tag (a ~1/2.8" phone sensor)
EXIF_MAKE = "OrthosisSynthetic"
EXIF_MODEL = "RaycastPhone"


@dataclass(frozen=True)
class PinholeCamera:
    """Pinhole intrinsics in pixels, COLMAP pixel convention (see module docstring)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    focal_35mm: int

    @classmethod
    def from_35mm(cls, width: int, height: int, focal_35mm: int) -> "PinholeCamera":
        f = focal_35mm * float(np.hypot(width, height)) / FRAME_35MM_DIAGONAL_MM
        return cls(width=width, height=height, fx=f, fy=f, cx=width / 2.0, cy=height / 2.0,
                   focal_35mm=int(focal_35mm))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix, COLMAP pixel convention."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def K_opencv(self) -> np.ndarray:
        """(3, 3) intrinsic matrix, OpenCV pixel convention (principal point shifted by -0.5 px)."""
        K = self.K
        K[0, 2] -= 0.5
        K[1, 2] -= 0.5
        return K

    @property
    def focal_length_mm(self) -> float:
        """Nominal physical focal length written to EXIF FocalLength (mm), 2 decimals."""
        return round(self.focal_35mm * NOMINAL_SENSOR_DIAGONAL_MM / FRAME_35MM_DIAGONAL_MM, 2)

    def project(self, cam_from_world: np.ndarray, points_world_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) (COLMAP convention) and depths (N,) mm of world points (N, 3)."""
        p = np.asarray(points_world_mm, dtype=np.float64).reshape(-1, 3) @ cam_from_world[:3, :3].T
        p += cam_from_world[:3, 3]
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy], axis=1)
        return uv, z

    def to_dict(self) -> dict:
        return {
            "model": "PINHOLE",
            "width": self.width, "height": self.height,
            "params": [self.fx, self.fy, self.cx, self.cy],
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "pixel_convention": "COLMAP: top-left image corner (0,0), pixel (col,row) centre at (col+0.5,row+0.5); "
                                "OpenCV K: cx-0.5, cy-0.5",
            "K_opencv": self.K_opencv,
            "focal_35mm": self.focal_35mm,
            "focal_rule": f"fx = fy = focal_35mm * hypot(width, height) / {FRAME_35MM_DIAGONAL_MM} "
                          "(35 mm-equivalent by the diagonal, as COLMAP/pycolmap read EXIF FocalLengthIn35mmFilm)",
            "exif": {"Make": EXIF_MAKE, "Model": EXIF_MODEL, "FocalLengthIn35mmFilm": self.focal_35mm,
                     "FocalLength": self.focal_length_mm},
        }


def rotation_about(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """(3, 3) rotation by angle about a unit axis (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1.0 - np.cos(angle_rad)) * (K @ K)


def look_at(center_mm: np.ndarray, target_mm: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) world_from_cam of a camera at center looking at target, image up ~ world ``up``."""
    c = np.asarray(center_mm, dtype=np.float64)
    forward = np.asarray(target_mm, dtype=np.float64) - c
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=np.float64))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    T = np.eye(4)
    T[:3, :3] = np.stack([right, down, forward], axis=1)
    T[:3, 3] = c
    return T


def invert_rigid(T: np.ndarray) -> np.ndarray:
    """Inverse (4, 4) of a rigid transform."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def exif_bytes(camera: PinholeCamera, software: str) -> bytes:
    """EXIF block for a rendered view: Make, Model, Software, Orientation, FocalLength,
    FocalLengthIn35mmFilm (0xA405), PixelX/YDimension."""
    exif = Image.Exif()
    exif[ExifTags.Base.Make] = EXIF_MAKE
    exif[ExifTags.Base.Model] = EXIF_MODEL
    exif[ExifTags.Base.Software] = software
    exif[ExifTags.Base.Orientation] = 1
    ifd = exif.get_ifd(ExifTags.IFD.Exif)
    ifd[ExifTags.Base.FocalLength] = IFDRational(int(round(camera.focal_length_mm * 100)), 100)
    ifd[ExifTags.Base.FocalLengthIn35mmFilm] = int(camera.focal_35mm)
    ifd[ExifTags.Base.ExifImageWidth] = int(camera.width)
    ifd[ExifTags.Base.ExifImageHeight] = int(camera.height)
    return exif.tobytes()
