"""Similarity transforms: Umeyama's closed form and a robust refit.

A similarity maps ``dst ≈ scale * rotation @ src + translation``; the
``Similarity`` holds it as ``tgt_from_src`` with explicit frame names at the
call sites (``world_from_sfm``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reconstruction import tolerances as tol


@dataclass(frozen=True)
class Similarity:
    """x_tgt = scale * rotation @ x_src + translation."""

    scale: float
    rotation: np.ndarray      # (3, 3) proper rotation
    translation: np.ndarray   # (3,)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """points (N, 3) in the source frame -> (N, 3) in the target frame."""
        return self.scale * np.asarray(points, float) @ self.rotation.T + self.translation

    def matrix(self) -> np.ndarray:
        """(3, 4) [s R | t]."""
        return np.hstack([self.scale * self.rotation, self.translation[:, None]])

    def inverse(self) -> "Similarity":
        r_inv = self.rotation.T
        return Similarity(1.0 / self.scale, r_inv, -(r_inv @ self.translation) / self.scale)


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> Similarity:
    """Least-squares similarity dst ≈ s R src + t (Umeyama 1991).

    src, dst: (N, 3) corresponding points, N >= 3 and not collinear.
    Minimises sum ||dst_i - (s R src_i + t)||^2; R is a proper rotation (det +1).
    """
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(f"umeyama needs two (N>=3, 3) arrays, got {src.shape} and {dst.shape}")
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)                      # (3, 3) cross-covariance dst x src
    u, d, vt = np.linalg.svd(cov)
    sign = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:    # reflection: flip the weakest axis
        sign[2] = -1.0
    rotation = u @ np.diag(sign) @ vt
    var_s = (xs ** 2).sum() / len(src)
    scale = float((d * sign).sum() / var_s) if with_scale else 1.0
    translation = mu_d - scale * rotation @ mu_s
    return Similarity(scale, rotation, translation)


def robust_umeyama(src: np.ndarray, dst: np.ndarray, iterations: int = 5) -> tuple[Similarity, np.ndarray]:
    """Umeyama with iterative rejection of gross outliers (e.g. a mis-detected corner).

    Returns the similarity and the (N,) boolean inlier mask it was fitted on.
    A point is an outlier when its residual exceeds
    max(ALIGNMENT_OUTLIER_FACTOR * median residual, ALIGNMENT_OUTLIER_FLOOR_MM), in dst units (mm).
    At least half of the points are always kept, so a wrong board cannot be
    "fitted" by discarding most of it: its residual stays large.
    """
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    inliers = np.ones(len(src), bool)
    sim = umeyama(src, dst)
    for _ in range(iterations):
        res = np.linalg.norm(sim.apply(src) - dst, axis=1)
        limit = max(tol.ALIGNMENT_OUTLIER_FACTOR * float(np.median(res)), tol.ALIGNMENT_OUTLIER_FLOOR_MM)
        new = res <= limit
        if new.sum() < max(3, (len(src) + 1) // 2):
            new = res <= np.sort(res)[(len(src) + 1) // 2 - 1]
        if np.array_equal(new, inliers):
            break
        inliers = new
        sim = umeyama(src[inliers], dst[inliers])
    return sim, inliers
