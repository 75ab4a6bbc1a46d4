"""Compiled point-to-tube queries of design.fit: nearest face and foot point, and ray crossings.

The fit measures every arm point (tens of thousands) against the folded tube's 2n(ζ-1)
triangles, a dozen times per build (design.fit.refine_to_arm) and in every realised check
of the sweep's gather; in NumPy that costs (points x faces) temporaries and most of a build's
time.  These loops do the same arithmetic per pair without them.  IEEE double operations
only (numba without fastmath: no fused multiply-add, no reordered sums), so a result is the
same on every x86-64 and ARM CPU.  The NumPy reference they are tested and benchmarked
against is design._mesh_reference.  Cached like design._lm_kernel (compiled once per CPU
into design/__pycache__).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _closest(px, py, pz, T, f):
    """Closest point (x, y, z) on triangle T[f] (3, 3) to p (Ericson, Real-Time Collision Detection 5.1.5)."""
    ax, ay, az = T[f, 0, 0], T[f, 0, 1], T[f, 0, 2]
    bx, by, bz = T[f, 1, 0], T[f, 1, 1], T[f, 1, 2]
    cx, cy, cz = T[f, 2, 0], T[f, 2, 1], T[f, 2, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
    denom = 1.0 / (va + vb + vc)
    v, w = vb * denom, vc * denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w


@njit(cache=True)
def nearest_on_triangles(P, T, dist, face, foot):
    """Fill dist (N,) mm, face (N,) and foot (N, 3) with each point P (N, 3)'s nearest point on the
    triangles T (F, 3, 3) (float64).  Ties go to the lowest face.

    Pruned by each face's bounding sphere (centroid, farthest corner): a face whose sphere lies
    farther than the best distance found so far cannot hold a nearer point.  The face of the nearest
    sphere is solved first, so the bound is small from the start; the answer is the exact minimum.
    """
    nf = T.shape[0]
    centre = np.empty((nf, 3))
    radius = np.empty(nf)
    for f in range(nf):
        for k in range(3):
            centre[f, k] = (T[f, 0, k] + T[f, 1, k] + T[f, 2, k]) / 3.0
        r = 0.0
        for v in range(3):
            dx, dy, dz = T[f, v, 0] - centre[f, 0], T[f, v, 1] - centre[f, 1], T[f, v, 2] - centre[f, 2]
            r = max(r, math.sqrt(dx * dx + dy * dy + dz * dz))
        radius[f] = r
    lower = np.empty(nf)
    for j in range(P.shape[0]):
        px, py, pz = P[j, 0], P[j, 1], P[j, 2]
        for f in range(nf):
            dx, dy, dz = px - centre[f, 0], py - centre[f, 1], pz - centre[f, 2]
            lower[f] = math.sqrt(dx * dx + dy * dy + dz * dz) - radius[f]
        f0 = np.argmin(lower)                   # the nearest sphere's face first: a small bound fast
        x, y, z = _closest(px, py, pz, T, f0)
        best, best_f = math.sqrt((px - x) * (px - x) + (py - y) * (py - y) + (pz - z) * (pz - z)), f0
        fx, fy, fz = x, y, z
        for f in range(nf):
            if f == f0 or lower[f] > best:
                continue
            x, y, z = _closest(px, py, pz, T, f)
            d = math.sqrt((px - x) * (px - x) + (py - y) * (py - y) + (pz - z) * (pz - z))
            if d < best or (d == best and f < best_f):
                best, best_f, fx, fy, fz = d, f, x, y, z
        dist[j], face[j] = best, best_f
        foot[j, 0], foot[j, 1], foot[j, 2] = fx, fy, fz


@njit(cache=True)
def ray_crossings(P, T, dx, dy, out):
    """Fill out (N,) with the crossings of the ray from each point P (N, 3) along (dx, dy, 0) with the
    triangles T (F, 3, 3): Möller-Trumbore, a crossing where u, v >= 0, u + v <= 1 and t > 0
    (|det| <= 1e-12: a face parallel to the ray, no crossing)."""
    nf = T.shape[0]
    for j in range(P.shape[0]):
        count = 0
        for f in range(nf):
            e1x, e1y, e1z = T[f, 1, 0] - T[f, 0, 0], T[f, 1, 1] - T[f, 0, 1], T[f, 1, 2] - T[f, 0, 2]
            e2x, e2y, e2z = T[f, 2, 0] - T[f, 0, 0], T[f, 2, 1] - T[f, 0, 1], T[f, 2, 2] - T[f, 0, 2]
            hx, hy, hz = dy * e2z, -dx * e2z, dx * e2y - dy * e2x          # d x e2 (d_z = 0)
            det = e1x * hx + e1y * hy + e1z * hz
            if abs(det) <= 1e-12:
                continue
            inv = 1.0 / det
            sx, sy, sz = P[j, 0] - T[f, 0, 0], P[j, 1] - T[f, 0, 1], P[j, 2] - T[f, 0, 2]
            u = (sx * hx + sy * hy + sz * hz) * inv
            if u < 0.0 or u > 1.0:
                continue
            qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
            v = (qx * dx + qy * dy) * inv
            if v < 0.0 or u + v > 1.0:
                continue
            if (qx * e2x + qy * e2y + qz * e2z) * inv > 0.0:
                count += 1
        out[j] = count


def warm() -> None:
    """Compile (or load) both kernels for the float64 arrays design.fit passes."""
    T = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    P = np.array([[0.2, 0.2, 1.0]])
    nearest_on_triangles(P, T, np.empty(1), np.empty(1, dtype=np.int64), np.empty((1, 3)))
    ray_crossings(P, T, 1.0, 0.0, np.empty(1, dtype=np.int64))
