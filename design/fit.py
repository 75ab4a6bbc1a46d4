"""Fit of the orthosis to the arm: how far the arm lies from the inner face, everywhere.

The inner face of the orthosis is the folded tube itself (the sheet's z = 0 side, the side the
compliant layer of a hinge kind with one lies on; fabrication/folded_solid.py stands every panel outside it).  Between
two cuts its flat panels run straight, so an arm that bulges between the cuts pushes through
them, and a polygon corner stands off the arm: both are measured here against the arm cloud,
not against the ellipses.

Signed gap of an arm point q (mm): its distance to the nearest point of the tube's triangles,
positive when q lies inside the tube (the arm is clear of the inner face), negative when it lies
outside (the arm presses through the inner face by that much: a protrusion).  Inside/outside is
the parity of the crossings of a horizontal ray from q with the tube's triangles; only points
whose height lies within every ring's height range, [max z of ring 0, min z of the last ring],
are compared (elsewhere a horizontal ray could leave through an open end).

Largest gap: the distance from the inner face to the arm, taken at samples on every face of the
tube (its vertices included) as the distance to the nearest arm point; a polygon corner far off
the arm (a spike) is where it is largest.  The per-point map of both (:func:`gap_map`) is what
the report's figure shows.

Only the arm body is fitted: a cloud point lying more than BODY_BAND_MM outside the ellipse
stack at its height (interpolated between E's ellipses, which the robust ellipse fit keeps on
the body) is a thumb root or a stray point, left out and counted (:func:`body_points`).  The
thumb passes through the thumb hole the fabrication stage cuts.

Lengths are millimetres, world frame; points (N, 3), triangles (F, 3, 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from design.yoshimura import topology

BODY_BAND_MM = 3.0          # a cloud point farther than this outside the interpolated stack is not body
RAY_ANGLE_RAD = 0.3718      # direction of the horizontal inside/outside ray (off every axis the tube favours)
RAY_LIFT_MM = 1.2345e-5     # the ray runs this much above (or below) its point, off the planar rings' edges
FACE_SAMPLES = 4            # each face is sampled on a barycentric grid of this many steps per side (largest gap)
RIM_EDGE_MARGIN_MM = 0.5    # beyond the closed sections a point counts where its foot lies this far inside a face


# -- point-triangle geometry (compiled: design._mesh_kernel; NumPy reference: design._mesh_reference) --
def nearest_on_mesh(points_mm: np.ndarray, tri_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance (N,) mm, nearest face (N,) and foot point (N, 3) of points (N, 3) on triangles (F, 3, 3).

    Exact (Ericson's closest point on a triangle, every face a point's nearest could lie on: those
    whose bounding sphere is nearer than the best found so far); ties go to the lowest face.
    """
    from design._mesh_kernel import nearest_on_triangles

    p = np.ascontiguousarray(points_mm, dtype=np.float64).reshape(-1, 3)
    tri = np.ascontiguousarray(tri_mm, dtype=np.float64).reshape(-1, 3, 3)
    n = len(p)
    dist, face, foot = np.empty(n), np.empty(n, dtype=np.int64), np.empty((n, 3))
    if n and len(tri):
        nearest_on_triangles(p, tri, dist, face, foot)
    return dist, face, foot


def _ray_heights(z_mm: np.ndarray, tri_mm: np.ndarray) -> np.ndarray:
    """Heights (N,) the inside/outside rays run at: RAY_LIFT_MM above each point, or below it where
    that would leave the triangles' height range (a point exactly at a planar ring's height would
    otherwise run along the ring's edges, shared by two triangles)."""
    top = float(tri_mm[..., 2].max()) - RAY_LIFT_MM if len(tri_mm) else 0.0
    z = np.asarray(z_mm, dtype=np.float64)
    return np.where(z + RAY_LIFT_MM <= top, z + RAY_LIFT_MM, z - RAY_LIFT_MM)


def _crossings(points_mm: np.ndarray, tri_mm: np.ndarray) -> np.ndarray:
    """(N,) crossings of the horizontal ray (RAY_ANGLE_RAD from +x) from each point with the triangles
    (Möller-Trumbore, design._mesh_kernel.ray_crossings)."""
    from design._mesh_kernel import ray_crossings

    p = np.ascontiguousarray(points_mm, dtype=np.float64).reshape(-1, 3)
    tri = np.ascontiguousarray(tri_mm, dtype=np.float64).reshape(-1, 3, 3)
    out = np.zeros(len(p), dtype=np.int64)
    if len(p) and len(tri):
        ray_crossings(p, tri, math.cos(RAY_ANGLE_RAD), math.sin(RAY_ANGLE_RAD), out)
    return out


def inside_by_ray(points_mm: np.ndarray, tri_mm: np.ndarray) -> np.ndarray:
    """(N,) bool: an odd number of crossings of the horizontal ray from each point with the triangles.

    The ray is horizontal, so for a point between a tube's end rings it cannot leave through an
    open end (:func:`_ray_heights` for its exact height).
    """
    p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(tri_mm, dtype=np.float64).reshape(-1, 3, 3)
    q = np.column_stack([p[:, :2], _ray_heights(p[:, 2], tri)])
    return _crossings(q, tri) % 2 == 1


# -- the tube -------------------------------------------------------------------------------------
def tube_triangles(vertices_mm: np.ndarray) -> np.ndarray:
    """Triangles (2 n (ζ-1), 3, 3) of the folded tube with vertices (ζ, n, 3) (design.yoshimura faces,
    band by band: the 2n faces of band c are rows 2nc .. 2n(c+1)-1)."""
    V = np.asarray(vertices_mm, dtype=np.float64)
    zeta, n = V.shape[:2]
    return V.reshape(-1, 3)[topology(zeta, n).faces]


def tube_range_mm(vertices_mm: np.ndarray) -> tuple[float, float]:
    """Heights (lo, hi) mm between which every horizontal plane cuts the tube in one closed loop."""
    V = np.asarray(vertices_mm, dtype=np.float64)
    return float(V[0, :, 2].max()), float(V[-1, :, 2].min())


def signed_gap(points_mm: np.ndarray, vertices_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed gap (K,) mm of the arm points the tube covers, their indices (K,) and nearest face (K,).

    vertices_mm (ζ, n, 3): the folded tube (designed or realised).  Gap > 0: the point lies inside
    the tube, that far from the inner face; < 0: it lies outside, pressing through it.  Between the
    heights where every horizontal plane cuts the tube in a closed loop (tube_range_mm) inside and
    outside are exact (:func:`nearest_on_mesh`, :func:`_crossings`).  Beyond them, up to the end
    rings' highest and lowest corners (a tilted or zig-zag end ring leaves a rim there, which the
    printed sheet's inner face still covers and the fabrication stage's folded-solid check
    measures), a point counts where its foot on the tube lies inside a face (RIM_EDGE_MARGIN_MM from
    its edges), with the side of that face's plane it lies on; a point beyond the rim is not covered.
    """
    p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    V = np.asarray(vertices_mm, dtype=np.float64)
    zeta, n = V.shape[:2]
    lo, hi = tube_range_mm(V)
    rim_lo, rim_hi = float(V[0, :, 2].min()), float(V[-1, :, 2].max())
    idx = np.flatnonzero((p[:, 2] >= rim_lo) & (p[:, 2] <= rim_hi))
    q = p[idx]
    tri = tube_triangles(V)
    per = 2 * n
    dist, face, foot = nearest_on_mesh(q, tri)
    closed = (q[:, 2] >= lo) & (q[:, 2] <= hi)
    crossings = np.zeros(len(q), dtype=np.int64)
    qc = np.flatnonzero(closed)
    ray = _ray_heights(q[qc, 2], tri)
    for c in range(zeta - 1):                       # a horizontal ray meets only the bands at its height
        band = tri[c * per:(c + 1) * per]
        cross = np.flatnonzero((ray >= band[..., 2].min()) & (ray <= band[..., 2].max()))
        if len(cross):
            crossings[qc[cross]] += _crossings(np.column_stack([q[qc[cross], :2], ray[cross]]), band)
    inside = crossings % 2 == 1
    keep = closed.copy()
    rim = np.flatnonzero(~closed)
    if len(rim):
        t = tri[face[rim]]
        normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])          # outward (faces CCW from outside)
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
        inside[rim] = np.einsum("ij,ij->i", q[rim] - foot[rim], normal) < 0.0
        keep[rim] = _foot_inside_face(foot[rim], t)
    gap = np.where(inside, dist, -dist)
    return gap[keep], idx[keep], face[keep]


def _foot_inside_face(foot_mm: np.ndarray, tri_mm: np.ndarray, margin_mm: float = RIM_EDGE_MARGIN_MM) -> np.ndarray:
    """(K,) bool: the foot points (K, 3) lie inside their triangles (K, 3, 3), at least margin_mm from
    every edge (a foot on or at an edge is a point beyond the rim, not under the sheet)."""
    e1, e2, d = tri_mm[:, 1] - tri_mm[:, 0], tri_mm[:, 2] - tri_mm[:, 0], foot_mm - tri_mm[:, 0]
    a, b, c = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    r1, r2 = (d * e1).sum(1), (d * e2).sum(1)
    det = np.maximum(a * c - b * b, 1e-300)
    u, v = (c * r1 - b * r2) / det, (a * r2 - b * r1) / det
    bary = np.stack([1.0 - u - v, u, v], axis=1)                         # weights of corners 0, 1, 2
    area2 = np.sqrt(det)                                                 # twice the triangle's area
    opposite = np.stack([np.linalg.norm(tri_mm[:, 2] - tri_mm[:, 1], axis=1), np.sqrt(c), np.sqrt(a)], axis=1)
    return np.all(bary * (area2[:, None] / np.maximum(opposite, 1e-300)) >= margin_mm, axis=1)


def face_samples(vertices_mm: np.ndarray, steps: int = FACE_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """Points (S, 3) on every face of the tube on a barycentric grid (corners included) and their face (S,)."""
    tri = tube_triangles(vertices_mm)
    i, j = np.meshgrid(np.arange(steps + 1), np.arange(steps + 1), indexing="ij")
    keep = (i + j) <= steps
    u, v = (i[keep] / steps), (j[keep] / steps)
    w = 1.0 - u - v
    pts = (w[None, :, None] * tri[:, None, 0] + u[None, :, None] * tri[:, None, 1]
           + v[None, :, None] * tri[:, None, 2])
    return pts.reshape(-1, 3), np.repeat(np.arange(len(tri)), len(u))


# -- the arm body ---------------------------------------------------------------------------------
def stack_radial_mm(points_mm: np.ndarray, stack) -> np.ndarray:
    """Signed radial distance (N,) mm of points outside the ellipse stack at their height (> 0: outside).

    stack: an EllipseSet (heights increasing); centre, axes and orientation interpolated linearly
    between the two nearest heights (orientation mod pi), clamped at the ends.  The distance is
    taken along the ray from the section's centre: |p - C| (1 - 1/rho), rho the point's
    normalised elliptic radius.
    """
    p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    h = np.asarray(stack.heights_mm, dtype=np.float64)
    z = np.clip(p[:, 2], h[0], h[-1])
    k = np.clip(np.searchsorted(h, z, side="right") - 1, 0, max(len(h) - 2, 0))
    k1 = np.minimum(k + 1, len(h) - 1)
    span = np.where(k1 > k, h[k1] - h[k], 1.0)
    t = np.where(k1 > k, (z - h[k]) / span, 0.0)
    lerp = lambda v: (1 - t) * v[k] + t * v[k1]  # noqa: E731
    cx, cy = lerp(stack.center_mm[:, 0]), lerp(stack.center_mm[:, 1])
    a, b = lerp(stack.a_mm), lerp(stack.b_mm)
    th0 = stack.theta_rad[k]
    dth = np.mod(stack.theta_rad[k1] - th0 + 0.5 * np.pi, np.pi) - 0.5 * np.pi   # an axis: mod pi
    th = th0 + t * dth
    dx, dy = p[:, 0] - cx, p[:, 1] - cy
    u = (np.cos(th) * dx + np.sin(th) * dy) / a
    v = (-np.sin(th) * dx + np.cos(th) * dy) / b
    rho = np.maximum(np.hypot(u, v), 1e-12)
    return np.hypot(dx, dy) * (1.0 - 1.0 / rho)


def body_points(points_mm: np.ndarray, stack, band_mm: float = BODY_BAND_MM) -> np.ndarray:
    """(N,) bool: cloud points within band_mm outside the ellipse stack (the arm body), see the module doc."""
    return stack_radial_mm(points_mm, stack) <= band_mm


# -- summary -------------------------------------------------------------------------------------
@dataclass
class FitReport:
    """Fit of one folded tube to the arm (all mm).

    protrusion_max_mm: deepest arm point outside the inner face (0 when none);
    protrusion_share: share of the compared points outside it; mean_gap_mm: mean signed gap;
    min_gap_mm: smallest signed gap (= -protrusion_max where something protrudes);
    max_gap_mm: largest distance from the inner face to the arm (face samples, the spikes);
    points: arm points compared (within the tube's range).
    """

    protrusion_max_mm: float
    protrusion_share: float
    mean_gap_mm: float
    min_gap_mm: float
    max_gap_mm: float
    points: int

    def to_dict(self, decimals: int = 4) -> dict:
        return {k: (round(float(v), decimals) if isinstance(v, float) else int(v)) for k, v in self.__dict__.items()}


def face_gap_mm(vertices_mm: np.ndarray, points_mm: np.ndarray, tree=None, steps: int = FACE_SAMPLES):
    """Distance (S,) mm from samples on the tube's faces (:func:`face_samples`) to the nearest arm point,
    the samples (S, 3) and the nearest arm point's index (S,).  tree: a cKDTree of points_mm (built if None)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(np.asarray(points_mm, dtype=np.float64)) if tree is None else tree
    s, _ = face_samples(vertices_mm, steps)
    d, j = tree.query(s)
    return d, s, j


def fit_report(vertices_mm: np.ndarray, points_mm: np.ndarray, tree=None) -> FitReport:
    """:class:`FitReport` of the tube (ζ, n, 3) against arm points (N, 3) (the body; see body_points)."""
    gap, idx, _ = signed_gap(points_mm, vertices_mm)
    if len(gap) == 0:
        return FitReport(math.nan, math.nan, math.nan, math.nan, math.nan, 0)
    fd, _, _ = face_gap_mm(vertices_mm, points_mm, tree)
    lo, hi = tube_range_mm(vertices_mm)
    return FitReport(protrusion_max_mm=float(max(0.0, -gap.min())), protrusion_share=float(np.mean(gap < 0)),
                     mean_gap_mm=float(gap.mean()), min_gap_mm=float(gap.min()), max_gap_mm=float(fd.max()),
                     points=int(len(gap)))


# -- the arm ---------------------------------------------------------------------------------------
@dataclass
class Arm:
    """The arm the orthosis is fitted to and measured against (world mm).

    points (N, 3): the body points (every cloud point within BODY_BAND_MM outside the ellipse
    stack); fit_points (M, 3): their means on a FIT_VOXEL_MM grid, which the refinement fits;
    excluded: cloud points left out (thumb root, stray points); source: "cloud" or "ellipse
    stack" (no cloud given: points on the stack's ellipses, interpolated every millimetre).
    """

    points: np.ndarray
    fit_points: np.ndarray
    excluded: int
    source: str
    _tree: object = None

    @property
    def tree(self):
        """cKDTree of ``points`` (built on first use)."""
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.points)
        return self._tree

    @classmethod
    def from_cloud(cls, points_mm: np.ndarray, stack) -> "Arm":
        from design.tolerances import FIT_VOXEL_MM

        p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
        keep = body_points(p, stack)
        body = p[keep]
        return cls(body, voxel_means(body, FIT_VOXEL_MM), int((~keep).sum()), "cloud")

    @classmethod
    def from_stack(cls, stack, step_mm: float = 1.0) -> "Arm":
        """Points on the ellipse stack (centre, axes and orientation interpolated as in
        :func:`stack_radial_mm`) every step_mm in height and about step_mm apart around."""
        h = np.asarray(stack.heights_mm, dtype=np.float64)
        z = np.arange(h[0], h[-1] + 0.5 * step_mm, step_mm)
        z = np.clip(z, h[0], h[-1])
        k = np.clip(np.searchsorted(h, z, side="right") - 1, 0, max(len(h) - 2, 0))
        k1 = np.minimum(k + 1, len(h) - 1)
        t = np.where(k1 > k, (z - h[k]) / np.where(k1 > k, h[k1] - h[k], 1.0), 0.0)
        lerp = lambda v: (1 - t) * v[k] + t * v[k1]  # noqa: E731
        a, b = lerp(stack.a_mm), lerp(stack.b_mm)
        dth = np.mod(stack.theta_rad[k1] - stack.theta_rad[k] + 0.5 * np.pi, np.pi) - 0.5 * np.pi
        th = stack.theta_rad[k] + t * dth
        cx, cy = lerp(stack.center_mm[:, 0]), lerp(stack.center_mm[:, 1])
        m = int(np.ceil(2.0 * np.pi * float(np.max(np.maximum(a, b))) / step_mm))
        e = np.linspace(0.0, 2.0 * np.pi, m, endpoint=False)
        u, v = a[:, None] * np.cos(e), b[:, None] * np.sin(e)
        x = cx[:, None] + np.cos(th)[:, None] * u - np.sin(th)[:, None] * v
        y = cy[:, None] + np.sin(th)[:, None] * u + np.cos(th)[:, None] * v
        pts = np.stack([x, y, np.broadcast_to(z[:, None], x.shape)], axis=-1).reshape(-1, 3)
        return cls(pts, pts, 0, "ellipse stack")


def voxel_means(points_mm: np.ndarray, voxel_mm: float) -> np.ndarray:
    """Mean point (M, 3) of every occupied voxel of a voxel_mm grid, voxels in (z, y, x) key order."""
    p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return p
    keys = np.floor(p / voxel_mm).astype(np.int64)
    _, inv, cnt = np.unique(keys[:, ::-1], axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    return np.stack([np.bincount(inv, p[:, k]) for k in range(3)], axis=1) / cnt[:, None]


# -- refinement against the arm ---------------------------------------------------------------
def _plane_gap(X: np.ndarray, q: np.ndarray, fv: np.ndarray):
    """Gap (K,) of points q (K, 3) to the planes of faces fv (K, 3) of vertices X, inward positive,
    and its gradients (K, 3) with respect to the face's three vertices.

    gap = -n . (q - X_a), n = N / |N|, N = (X_b - X_a) x (X_c - X_a) (outward: the faces are
    counter-clockwise seen from outside).  With g = (I - n n^T)(q - X_a) / |N|:
    d gap / dX_b = -(X_c - X_a) x g, d gap / dX_c = -g x (X_b - X_a), d gap / dX_a = n - (both).
    """
    a, b, c = X[fv[:, 0]], X[fv[:, 1]], X[fv[:, 2]]
    u, v = b - a, c - a
    N = np.cross(u, v)
    nN = np.maximum(np.linalg.norm(N, axis=1), 1e-12)
    nrm = N / nN[:, None]
    w = q - a
    wn = np.einsum("ij,ij->i", nrm, w)
    g = (w - wn[:, None] * nrm) / nN[:, None]
    gb = -np.cross(v, g)
    gc = -np.cross(g, u)
    return -wn, nrm - gb - gc, gb, gc


def refine_to_arm(designed_mm: np.ndarray, folded_mm: np.ndarray, flat_mm: np.ndarray, flat_edges: np.ndarray,
                  vertex_folded: np.ndarray, shape: tuple[int, int], budget: float, arm: Arm,
                  tol_length_mm: float, floor_mm: float | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Push the realised folded form out where the arm presses through its inner face.

    designed_mm (Vf, 3): the designed polygons P (the anchor); folded_mm (Vf, 3), flat_mm (V, 2):
    the realised folded form X and its development F (design.realise), the start; flat_edges
    (E, 2), vertex_folded (V,): the flat pattern's edges and folded vertex of each flat vertex;
    shape: (ζ, n).  Solves, like design.realise,

        min_{X, F}  sum_v |X_v - P_v|^2 + W^2 sum_q max(0, floor - gap_q(X))^2
        subject to  |l_F(e) / l_X(e) - 1| <= budget  (every edge: the sheet stays developable)
                    and no ring side shorter than min(tol_L, its designed length) (the length limit),

    with gap_q the distance of a fitted arm point (arm.fit_points) to the plane of its nearest
    face (inward positive), as penalties (FIT_* in design/tolerances.py), in outer steps that
    recompute the exact signed gaps, the nearest faces and the points in reach.  Returns
    (X (Vf, 3), F (V, 2), info {"steps", "fitted_points", "min_fit_gap_mm", "max_edge_strain"}).
    """
    from scipy.optimize import least_squares
    from scipy.sparse import csr_matrix

    from design.realise import edge_strains
    from design.tolerances import (FIT_BAND_MM, FIT_BUDGET_MARGIN, FIT_FLOOR_MM, FIT_FLOOR_TOL_MM, FIT_MAX_NFEV,
                                   FIT_OUTER_STEPS, FIT_REACH_MM, FIT_ROWS_PER_FACE, FIT_STRAIN_WEIGHT,
                                   FIT_WEIGHT, REALISE_GAUGE_WEIGHT)

    zeta, n = shape
    floor = FIT_FLOOR_MM if floor_mm is None else float(floor_mm)
    P = np.asarray(designed_mm, dtype=np.float64).reshape(-1, 3)
    X = np.asarray(folded_mm, dtype=np.float64).reshape(-1, 3).copy()
    F0 = np.asarray(flat_mm, dtype=np.float64)
    F = F0.copy()
    topo = topology(zeta, n)
    faces, ring = topo.faces, topo.ring_edges
    Lmin = np.minimum(float(tol_length_mm), np.linalg.norm(P[ring[:, 0]] - P[ring[:, 1]], axis=1))
    folded_edges = vertex_folded[flat_edges]
    nX, nF, m = X.size, F.size, len(flat_edges)
    fi, fj = flat_edges[:, 0], flat_edges[:, 1]
    xi, xj = folded_edges[:, 0], folded_edges[:, 1]
    bound = budget * (1.0 - FIT_BUDGET_MARGIN)
    ws, wf, wl = FIT_STRAIN_WEIGHT, FIT_WEIGHT, FIT_WEIGHT          # wl: per mm of side below its limit
    cols_strain = np.concatenate([3 * xi[:, None] + np.arange(3), 3 * xj[:, None] + np.arange(3),
                                  nX + 2 * fi[:, None] + np.arange(2), nX + 2 * fj[:, None] + np.arange(2)], axis=1)
    cols_ring = np.concatenate([3 * ring[:, :1] + np.arange(3), 3 * ring[:, 1:] + np.arange(3)], axis=1).ravel()
    diag = np.concatenate([np.ones(nX), np.full(nF, REALISE_GAUGE_WEIGHT)])
    # the points that can reach the floor: within FIT_REACH_MM of it on the start (the panels move
    # out, and no further in than the deviation term lets them)
    # (and every point beyond the start's height range: the end rings move)
    gap, idx, _ = signed_gap(arm.fit_points, X.reshape(zeta, n, 3))
    near = np.ones(len(arm.fit_points), dtype=bool)
    near[idx] = gap < floor + FIT_REACH_MM
    pts = arm.fit_points[near]
    info = {"steps": 0, "fitted_points": 0, "min_fit_gap_mm": math.nan}

    def split(z):
        return z[:nX].reshape(-1, 3), z[nX:].reshape(-1, 2)

    for step in range(FIT_OUTER_STEPS + 1):
        gap, idx, face = signed_gap(pts, X.reshape(zeta, n, 3))
        info["min_fit_gap_mm"] = float(gap.min()) if len(gap) else math.nan
        short = np.linalg.norm(X[ring[:, 0]] - X[ring[:, 1]], axis=1) < Lmin - FIT_FLOOR_TOL_MM
        if (not len(gap) or gap.min() >= floor - FIT_FLOOR_TOL_MM) and not short.any() or step == FIT_OUTER_STEPS:
            break
        act = np.flatnonzero(gap < floor + FIT_BAND_MM)
        order = act[np.lexsort((gap[act], face[act]))]
        fa = face[order]
        keep = (np.arange(len(fa)) - np.searchsorted(fa, fa, side="left")) < FIT_ROWS_PER_FACE
        sel = order[keep]
        q, fv = pts[idx[sel]], faces[face[sel]]
        k = len(q)
        cols_fit = np.concatenate([3 * fv[:, :1] + np.arange(3), 3 * fv[:, 1:2] + np.arange(3),
                                   3 * fv[:, 2:] + np.arange(3)], axis=1).ravel()

        def fun(z, q=q, fv=fv):                  # this round's contact set, bound here
            Xz, Fz = split(z)
            r = edge_strains(Xz, Fz, flat_edges, folded_edges)[0]
            g = _plane_gap(Xz, q, fv)[0]
            L = np.linalg.norm(Xz[ring[:, 0]] - Xz[ring[:, 1]], axis=1)
            return np.concatenate([ws * np.maximum(0.0, np.abs(r) - bound), (Xz - P).ravel(),
                                   REALISE_GAUGE_WEIGHT * (Fz - F0).ravel(), wf * np.maximum(0.0, floor - g),
                                   wl * np.maximum(0.0, Lmin - L)])

        def jac(z, q=q, fv=fv, k=k, cols_fit=cols_fit):
            Xz, Fz = split(z)
            r, dF, dX, lf, lx = edge_strains(Xz, Fz, flat_edges, folded_edges)
            kk = ws * np.sign(r) * (np.abs(r) > bound)
            gF = (kk / (lf * lx))[:, None] * dF
            gX = (-kk * lf / lx ** 3)[:, None] * dX
            g, ga, gb, gc = _plane_gap(Xz, q, fv)
            on = -wf * (floor - g > 0)
            e = Xz[ring[:, 0]] - Xz[ring[:, 1]]
            L = np.linalg.norm(e, axis=1)
            ge = (-wl * (Lmin - L > 0) / L)[:, None] * e
            rows = np.concatenate([np.repeat(np.arange(m), 10), m + np.arange(nX + nF),
                                   m + nX + nF + np.repeat(np.arange(k), 9),
                                   m + nX + nF + k + np.repeat(np.arange(len(ring)), 6)])
            cols = np.concatenate([cols_strain.ravel(), np.arange(nX + nF), cols_fit, cols_ring])
            vals = np.concatenate([np.concatenate([gX, -gX, gF, -gF], axis=1).ravel(), diag,
                                   (np.concatenate([ga, gb, gc], axis=1) * on[:, None]).ravel(),
                                   np.concatenate([ge, -ge], axis=1).ravel()])
            return csr_matrix((vals, (rows, cols)), shape=(m + nX + nF + k + len(ring), nX + nF))

        z = least_squares(fun, np.concatenate([X.ravel(), F.ravel()]), jac=jac, method="trf", tr_solver="lsmr",
                          xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=FIT_MAX_NFEV).x
        X, F = split(z)
        info["steps"] = step + 1
        info["fitted_points"] = max(info["fitted_points"], int(k))
    strain = float(np.abs(edge_strains(X, F, flat_edges, folded_edges)[0]).max())
    if strain > budget:
        # the penalties left the strain beyond the budget (the side-length rows pulling against it):
        # the nearest form within it (design.realise keeps the budget exactly), a small move
        from design.realise import realise

        real = realise(X, F, flat_edges, vertex_folded, budget)
        X, F = real.folded_mm, real.flat_mm
        strain = real.max_edge_strain
        info["strain_polish_mm"] = real.max_deviation_mm
    info["max_edge_strain"] = strain
    return X, F, info


# -- clearance and the whole fit -------------------------------------------------------------
def _design_defaults() -> dict:
    from pipeline.config import section_defaults

    return section_defaults("design")


CLEARANCE_DEFAULT_MM = float(_design_defaults()["clearance_mm"])          # the schema's defaults
MAX_PROTRUSION_DEFAULT_MM = float(_design_defaults()["max_protrusion_mm"])


@dataclass(frozen=True)
class FitOptions:
    """design.clearance_mm: the mean gap wanted between the arm and the inner face;
    design.max_protrusion_mm: how far an arm point may lie outside the inner face (mm; ranges in
    the config schema, which checks them)."""

    clearance_mm: float = CLEARANCE_DEFAULT_MM
    max_protrusion_mm: float = MAX_PROTRUSION_DEFAULT_MM

    def __post_init__(self):
        from pipeline.config import validate_section

        checked = validate_section("design", {"clearance_mm": self.clearance_mm,
                                              "max_protrusion_mm": self.max_protrusion_mm})
        for key in ("clearance_mm", "max_protrusion_mm"):
            object.__setattr__(self, key, float(checked[key]))


def offset_stack(stack, delta_mm: float):
    """The ellipses of ``stack`` with both semi-axes grown by delta_mm (same centres and orientations).

    For the forearm's flattening (b/a >= 0.4) the grown ellipse lies within 0.1 delta of the
    true parallel curve at distance delta (equal at the four vertices).
    """
    from design.ellipse_set import EllipseSet

    d = float(delta_mm)
    return EllipseSet(stack.heights_mm, stack.center_mm, stack.theta_rad, stack.a_mm + d, stack.b_mm + d,
                      source=stack.source)


@dataclass
class FittedDesign:
    """What :func:`fit_design` built: the optimiser's result on the offset stack (res), the flat
    pattern whose folded form is the refined realised one (pattern), its fit (report), the
    realised tube vertices (ζ, n, 3), the offset of the stack (offset_mm) and every build tried."""

    res: object
    pattern: object
    report: FitReport
    realised_mm: np.ndarray
    offset_mm: float
    builds: list
    refine_info: dict


def realised_tube(pattern) -> np.ndarray:
    """The realised folded tube vertices (ζ, n, 3) of a FlatPattern (design.unfold)."""
    topo = pattern.topology
    X = np.empty((topo.zeta * topo.n, 3))
    X[topo.vertex_folded] = pattern.folded_mm
    return X.reshape(topo.zeta, topo.n, 3)


def fit_design(S, dopts, arm: Arm, fopts: FitOptions, strain_budget: float | None = None,
               solution: dict | None = None) -> FittedDesign:
    """Build the design of cuts S with options dopts fitted to the arm: the clearance and no pressure.

    Each build: the optimiser (Eq. 10) on S with both semi-axes grown by an offset delta >= 0,
    the flat development and the realised folded form within the strain budget (design.unfold,
    design.realise), refined out of the arm (:func:`refine_to_arm`), then measured against the
    arm's points (:func:`fit_report`).  The offset starts at clearance minus the mean gap of the
    design on S itself (protruding points counted as touching) and is corrected by the mean
    gap's miss (an offset moves the mean gap about one to one) until the mean gap is within
    FIT_MEAN_TOL_MM of the clearance, or the offset is 0 and the mean still above it (the
    polygons' own stand-off exceeds the clearance), at most FIT_BUILDS builds; the build whose
    mean gap is nearest the clearance is returned.

    solution: the :func:`solution_record` of a fit done before on the same S, options and arm (the
    sweep's, in selected.json): its chosen build is developed again, nothing is optimised, and the
    result is the same to the bit.
    """
    from design.optimize import optimize_design
    from design.tolerances import FIT_BUILDS, FIT_ESTIMATE_STRIDE, FIT_MEAN_TOL_MM, FLAT_STRAIN_BUDGET

    budget = FLAT_STRAIN_BUDGET if strain_budget is None else strain_budget
    c = fopts.clearance_mm
    if solution is not None:
        return _fit_from_solution(S, dopts, arm, budget, solution)
    base = optimize_design(S, dopts)
    # first offset: what the clearance leaves after the design's own stand-off, counting the points
    # it would press as touching (the refinement moves the panels out to them)
    gap0, _, _ = signed_gap(arm.fit_points[::FIT_ESTIMATE_STRIDE], base.vertices_mm)
    delta = max(0.0, c - float(np.maximum(gap0, 0.0).mean())) if len(gap0) else c
    builds, best = [], None
    for _ in range(FIT_BUILDS):
        res = base if delta == 0.0 else optimize_design(offset_stack(S, delta), dopts)
        pattern, tube, rep, info = _build(res, arm, budget, dopts.tol_length_mm)
        builds.append({"offset_mm": delta, "mean_gap_mm": rep.mean_gap_mm, "protrusion_max_mm": rep.protrusion_max_mm})
        if best is None or abs(rep.mean_gap_mm - c) < abs(best.report.mean_gap_mm - c):
            best = FittedDesign(res, pattern, rep, tube, delta, builds, info)
        miss = c - rep.mean_gap_mm
        nxt = max(0.0, delta + miss)
        if abs(miss) <= FIT_MEAN_TOL_MM or (nxt == 0.0 and delta == 0.0):
            break
        delta = nxt
    best.builds = builds
    return best


def _build(res, arm: Arm, budget: float, tol_length_mm: float):
    """One build of :func:`fit_design` from an optimiser result: the development with its realised
    form refined out of the arm -> (pattern, realised tube (ζ, n, 3), fit report, refine info)."""
    from design.unfold import develop

    zeta, n = res.phi_rad.shape
    info = {}

    def refine(P, X, F, topo, b):
        Xr, Fr, out = refine_to_arm(P, X, F, topo.edges, topo.vertex_folded, (zeta, n), b, arm, tol_length_mm)
        info.update(out)
        return Xr, Fr

    pattern = develop(res.vertices_mm, budget, refine=refine)
    tube = realised_tube(pattern)
    rep = fit_report(tube, arm.points, arm.tree)
    if rep.points == 0:
        from pipeline.errors import InputError

        lo, hi = tube_range_mm(tube)
        raise InputError(f"the arm cloud ({arm.source}, {len(arm.points)} body points) has no point within the "
                         f"orthosis' heights {lo:.0f} to {hi:.0f} mm; expected the cloud of the same case as the "
                         "ellipse stack")
    return pattern, tube, rep, info


def solution_record(fd: FittedDesign) -> dict:
    """JSON-ready record of a fitted design's chosen build (for selected.json): the stack offset,
    the optimiser's phi (ζ, n) rad and facts, and every build tried.  Floats are written with
    full precision (repr), so :func:`fit_design` rebuilds it bit for bit."""
    from design.optimize import OPTIMISER_FACTS

    return {"offset_mm": float(fd.offset_mm), "phi_rad": fd.res.phi_rad.tolist(),
            "optimiser": {k: fd.res.metrics[k] for k in OPTIMISER_FACTS},
            "builds": [{k: float(v) for k, v in b.items()} for b in fd.builds]}


def _fit_from_solution(S, dopts, arm: Arm, budget: float, solution: dict) -> FittedDesign:
    from design.optimize import result_from_solution
    from pipeline.errors import InputError

    try:
        delta = float(solution["offset_mm"])
        stack = S if delta == 0.0 else offset_stack(S, delta)
        res = result_from_solution(solution["phi_rad"], stack, dopts, solution["optimiser"])
        builds = [dict(b) for b in solution["builds"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"the winner's solution in selected.json is malformed ({exc}); expected the sweep "
                         "gather's record (offset_mm, phi_rad, optimiser, builds): rerun the sweep") from None
    pattern, tube, rep, info = _build(res, arm, budget, dopts.tol_length_mm)
    return FittedDesign(res, pattern, rep, tube, delta, builds, info)


# -- the map -------------------------------------------------------------------------------------
def gap_map(vertices_mm: np.ndarray, arm: Arm, steps: int = 8,
            press_radius_mm: float = 3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distance between the arm and the inner face, on the folded shell (the report's map).

    Every face of the tube (ζ, n, 3) is split into steps^2 triangles; at each of their corners s:
    minus the deepest protrusion (:func:`signed_gap`) of the arm points within press_radius_mm of
    s that lie outside the inner face (the arm presses through there), else the distance from s
    to the nearest arm point (the shell gapes by that much).  Returns the subdivided mesh
    V (S, 3) mm, F (T, 3) and the values (S,) mm.
    """
    from scipy.spatial import cKDTree

    tri = tube_triangles(vertices_mm)
    i, j = np.meshgrid(np.arange(steps + 1), np.arange(steps + 1), indexing="ij")
    keep = (i + j) <= steps
    ii, jj = i[keep], j[keep]
    lid = -np.ones((steps + 1, steps + 1), dtype=np.int64)
    lid[ii, jj] = np.arange(len(ii))
    u, v = ii / steps, jj / steps
    V = ((1 - u - v)[None, :, None] * tri[:, None, 0] + u[None, :, None] * tri[:, None, 1]
         + v[None, :, None] * tri[:, None, 2]).reshape(-1, 3)
    a = [(lid[x, y], lid[x + 1, y], lid[x, y + 1]) for x in range(steps) for y in range(steps - x)]
    b = [(lid[x + 1, y], lid[x + 1, y + 1], lid[x, y + 1]) for x in range(steps) for y in range(steps - x - 1)]
    local = np.array(a + b, dtype=np.int64)
    F = (local[None] + (np.arange(len(tri)) * len(ii))[:, None, None]).reshape(-1, 3)
    value, _ = arm.tree.query(V)
    gap, idx, _ = signed_gap(arm.points, vertices_mm)
    out = gap < 0
    if out.any():
        depth = -gap[out]
        d, k = cKDTree(arm.points[idx[out]]).query(V, k=min(16, int(out.sum())), distance_upper_bound=press_radius_mm)
        d, k = d.reshape(len(V), -1), k.reshape(len(V), -1)
        hit = np.isfinite(d)
        deepest = np.where(hit, depth[np.minimum(k, len(depth) - 1)], -np.inf).max(axis=1)
        value = np.where(hit.any(axis=1), -deepest, value)
    return V, F, value
