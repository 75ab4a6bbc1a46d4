"""NumPy reference of design._mesh_kernel: the point-to-tube queries the fit makes, in array form.

The compiled kernels replaced these in design.fit (they make the same queries without the
(points x faces) temporaries); tests/test_design_fit.py checks the kernels against them on
random meshes and bench/bench_fit.py times both side by side.  Lengths in mm, points (N, 3),
triangles (F, 3, 3).
"""

from __future__ import annotations

import math

import numpy as np

from design.fit import RAY_ANGLE_RAD

PAIR_CHUNK = 1 << 20        # point-triangle pairs evaluated at once (memory ~ 30 arrays of this many floats)


def _closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest points (M, 3) on triangles (a, b, c) (M, 3 each) to points p (M, 3) (Ericson, 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        out = a + ab * (vb * denom)[:, None] + ac * (vc * denom)[:, None]           # interior
        w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        m = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        out[m] = b[m] + w_bc[m, None] * (c[m] - b[m])
        w_ac = d2 / (d2 - d6)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        out[m] = a[m] + w_ac[m, None] * ac[m]
        m = (d6 >= 0) & (d5 <= d6)
        out[m] = c[m]
        v_ab = d1 / (d1 - d3)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        out[m] = a[m] + v_ab[m, None] * ab[m]
        m = (d3 >= 0) & (d4 <= d3)
        out[m] = b[m]
        m = (d1 <= 0) & (d2 <= 0)
        out[m] = a[m]
    return out


def nearest_on_mesh_numpy(points_mm: np.ndarray, tri_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance (N,) mm, nearest face (N,) and foot point (N, 3) of points (N, 3) on triangles (F, 3, 3).

    Exact, with pruning: a face whose bounding sphere (centroid, farthest corner) lies farther from
    a point than that point's distance to the face nearest in that bound cannot hold the nearest
    point, so only the remaining (point, face) pairs are solved (in chunks of PAIR_CHUNK).
    """
    p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(tri_mm, dtype=np.float64).reshape(-1, 3, 3)
    n, f = len(p), len(tri)
    dist, face, foot = np.empty(n), np.empty(n, dtype=np.int64), np.empty((n, 3))
    if n == 0 or f == 0:
        return dist, face, foot
    centre = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)
    c2 = (centre * centre).sum(axis=1)
    step = max(1, PAIR_CHUNK // max(f, 1))
    for s in range(0, n, step):
        q = p[s:s + step]
        k = len(q)
        d2 = np.maximum((q * q).sum(axis=1)[:, None] + c2[None] - 2.0 * (q @ centre.T), 0.0)
        lower = np.sqrt(d2) - radius[None]                                   # (k, F) bound below
        first = np.argmin(lower, axis=1)
        t0 = tri[first]
        x0 = _closest_on_triangles(q, t0[:, 0], t0[:, 1], t0[:, 2])
        d0 = np.linalg.norm(q - x0, axis=1)
        pi, fi = np.nonzero(lower < d0[:, None])
        t = tri[fi]
        x = _closest_on_triangles(q[pi], t[:, 0], t[:, 1], t[:, 2])
        full = np.full((k, f), np.inf)
        full[pi, fi] = np.linalg.norm(q[pi] - x, axis=1)
        full[np.arange(k), first] = d0
        j = np.argmin(full, axis=1)                                          # ties: the lowest face
        where = np.full((k, f), -1, dtype=np.int64)
        where[pi, fi] = np.arange(len(pi))
        w = where[np.arange(k), j]
        dist[s:s + k] = full[np.arange(k), j]
        face[s:s + k] = j
        foot[s:s + k] = np.where((w >= 0)[:, None], x[np.maximum(w, 0)], x0)
    return dist, face, foot


def crossings_numpy(points_mm: np.ndarray, tri_mm: np.ndarray) -> np.ndarray:
    """(N,) crossings of the horizontal ray (RAY_ANGLE_RAD from +x) from each point with the triangles.

    Möller-Trumbore over every (point, triangle) pair, in chunks of PAIR_CHUNK pairs.
    """
    p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(tri_mm, dtype=np.float64).reshape(-1, 3, 3)
    d = np.array([math.cos(RAY_ANGLE_RAD), math.sin(RAY_ANGLE_RAD), 0.0])
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)                                            # (F, 3)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    n, f = len(p), len(tri)
    out = np.zeros(n, dtype=np.int64)
    step = max(1, PAIR_CHUNK // max(f, 1))
    for s in range(0, n, step):
        q = p[s:s + step]
        sv = q[:, None, :] - tri[None, :, 0]                       # (k, F, 3)
        u = np.einsum("kfi,fi->kf", sv, h) * inv
        qv = np.cross(sv, e1[None])
        v = (qv @ d) * inv
        t = np.einsum("kfi,fi->kf", qv, e2) * inv
        out[s:s + len(q)] = np.count_nonzero(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0), axis=1)
    return out
