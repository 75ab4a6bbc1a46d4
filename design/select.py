"""Filter the sweep (paper §4.2) and pick a design automatically (docs/selection.md).

The paper filtered 36,876 designs by their mean constraint violations and then
judged 143 by eye for twists, spikes, concave regions, uneven spacing of S and
how well the folded shell follows the arm (§4.2, §5.1).  Each of those is a
number here:

geometry (every design, from its vertices; :func:`geometry_metrics`)
    twist_deg          largest rigid rotation of a band away from the Yoshimura half-step
                       stagger, beyond what the ellipses' own orientation change explains, deg
    spike_excess       largest vertex radius over that of the regular n-gon, in the
                       ellipse's affine-normalised frame (0 = evenly spaced tangents)
    spike_mm           largest radial distance of a vertex outside its ellipse, mm (info)
    sharpest_corner_deg smallest polygon interior angle, deg (info)
    concave_share      share of zig-zag (mountain) folds bent the wrong way, i.e. locally concave
    max_concave_deg    the largest such wrong-way bend, deg (info)
    spacing_cv         coefficient of variation of the gaps of S
surface (designs passing the filter, against the cropped cloud; :class:`SurfaceProbe`)
    surface_distance_mm   mean distance of arm points to the folded surface, mm
    protrusion_share      share of arm points outside the closed folded shell
    protrusion_max_mm     deepest protrusion, mm (info)
printability (every design, from its largest fold angles and the hinge; :func:`crease_metrics`)
    crease_width_needed_mm  widest crease any of its folds needs (never below fabrication.crease_width_mm)
    crease_margin           smallest margin over its creases at sweep.max_crease_width_mm (>= 0: printable)
    crease_utilisation      1 - crease_margin: the share of an allowable the most loaded crease uses there
stiffness (the sweep.stiffness_candidates best-scored filtered designs; design/stiffness_estimate.py)
    wrist_bending_deg       estimated rotation under the bending test moment, weakest axis across the arm
    wrist_torsion_deg       estimated twist under the torsion test moment
    wrist_rotation_deg      the larger of the two: the score metric

The score is a weighted sum of metric / scale (lower is better), ranked with
ties broken by design id: deterministic for identical inputs.
"""

from __future__ import annotations

import math
from typing import Any, TYPE_CHECKING
from collections.abc import Callable

import numpy as np

from design.sweep_grid import CONCAVE_TOL_DEG, SCORE_DECIMALS, SURFACE_BAND_MM, SURFACE_VOXEL_MM, SweepOptions
from pipeline.lazy import LazyModule

if TYPE_CHECKING:
    import pandas as pd
else:
    pd = LazyModule("pandas")    # the shards never touch it (about 0.3 s of start-up each)

ORIENTATION_FLATTENING = 0.10   # 1 - b/a above which an ellipse's orientation is trusted fully;
                                # a near-circle's theta is fitting noise, not arm rotation
GEOMETRY_METRICS = ("twist_deg", "spike_excess", "spike_mm", "sharpest_corner_deg",
                    "concave_share", "max_concave_deg", "spacing_cv")
SURFACE_METRICS = ("surface_distance_mm", "protrusion_share", "protrusion_max_mm", "surface_points")
PAPER_METRICS = ("mean_length_violation_mm", "mean_developability_violation_deg")
CREASE_METRICS = ("crease_width_needed_mm", "crease_margin", "crease_utilisation")
STIFFNESS_METRICS = ("wrist_bending_deg", "wrist_torsion_deg", "wrist_rotation_deg")


def _wrap(x: np.ndarray) -> np.ndarray:
    """Angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - x, 2.0 * np.pi)


# -- geometry metrics -----------------------------------------------------------
def geometry_metrics(vertices_mm: np.ndarray, rings) -> dict[str, float]:
    """Twist, spikes, concavity and spacing of one design.

    vertices_mm: (ζ, n, 3) polygon vertices P_{c,i}, world mm; rings: the ζ cut
    ellipses (EllipseSet-like: heights_mm, center_mm (ζ,3), theta_rad, a_mm, b_mm).
    """
    P = np.asarray(vertices_mm, dtype=np.float64)
    zeta, n = P.shape[:2]
    C = rings.center_mm[:, None, :]                                  # (ζ,1,3)
    ct, st = np.cos(rings.theta_rad)[:, None], np.sin(rings.theta_rad)[:, None]
    dx, dy = P[..., 0] - C[..., 0], P[..., 1] - C[..., 1]            # (ζ,n)
    lx, ly = ct * dx + st * dy, -st * dx + ct * dy                   # ellipse-local coordinates
    a, b = rings.a_mm[:, None], rings.b_mm[:, None]

    # spikes: the tangent polygon is the affine image of one about the unit circle,
    # where a vertex between tangents a gap g apart sits at radius sec(g/2) >= sec(pi/n)
    rho = np.hypot(lx / a, ly / b)                                   # (ζ,n)
    spike_excess = max(0.0, float(rho.max() * math.cos(math.pi / n) - 1.0))
    # the ellipse crosses the vertex's ray at 1/rho of the vertex's distance from the centre
    spike_mm = float((np.hypot(lx, ly) * (1.0 - 1.0 / rho)).max())
    e_prev = np.roll(P, 1, axis=1) - P
    e_next = np.roll(P, -1, axis=1) - P
    cos_corner = (e_prev * e_next).sum(-1) / (np.linalg.norm(e_prev, axis=-1) * np.linalg.norm(e_next, axis=-1))
    sharpest = float(np.degrees(np.arccos(np.clip(cos_corner, -1.0, 1.0))).min())

    # twist: P_{c+1,i} is the apex over side P_{c,i} P_{c,i+1} (docs/method.md §3), so an
    # unsheared band puts it at the circular midpoint of their polar angles.  The band's
    # rotation is the circular mean of the offsets; a rotation between 0 and the
    # ellipses' own orientation change (trusted in proportion to their flattening) is
    # the shell following the arm, anything beyond it is twist.
    psi = np.arctan2(dy, dx)                                         # (ζ,n) polar angle about the ring centre
    mid = psi + 0.5 * _wrap(np.roll(psi, -1, axis=1) - psi)
    tau = _wrap(psi[1:] - mid[:-1])                                  # (ζ-1,n)
    rot = np.arctan2(np.sin(tau).mean(axis=1), np.cos(tau).mean(axis=1))   # (ζ-1,)
    ratio = np.minimum(rings.a_mm, rings.b_mm) / np.maximum(rings.a_mm, rings.b_mm)
    trust = np.minimum(1.0, (1.0 - ratio) / ORIENTATION_FLATTENING)
    theta = rings.theta_rad + np.where(rings.a_mm < rings.b_mm, 0.5 * np.pi, 0.0)   # major-axis direction
    dtheta = 0.5 * _wrap(2.0 * np.diff(theta)) * np.minimum(trust[:-1], trust[1:])  # mod pi (an axis, not a vector)
    excess = np.maximum.reduce([np.zeros_like(rot), np.minimum(0.0, dtheta) - rot, rot - np.maximum(0.0, dtheta)])
    twist = float(np.degrees(excess.max())) if zeta > 1 else 0.0

    # concavity of the zig-zag folds (mountains in a Yoshimura band)
    concave_share, max_concave = _concavity(P)

    h = np.asarray(rings.heights_mm, dtype=np.float64)
    g = np.diff(h)
    spacing_cv = float(g.std() / g.mean()) if len(g) > 1 and g.mean() > 0 else 0.0
    return {"twist_deg": twist, "spike_excess": spike_excess, "spike_mm": spike_mm,
            "sharpest_corner_deg": sharpest, "concave_share": concave_share,
            "max_concave_deg": max_concave, "spacing_cv": spacing_cv}


def _concavity(P: np.ndarray) -> tuple[float, float]:
    """Share of zig-zag folds bent concave by more than CONCAVE_TOL_DEG, and the largest bend (deg).

    Faces A_{c,i} = (P_{c,i}, P_{c,i+1}, P_{c+1,i}), B_{c,i} = (P_{c+1,i}, P_{c,i+1}, P_{c+1,i+1}).
    Zig-zag edges: P_{c,i+1}P_{c+1,i} (between A_{c,i} and B_{c,i}) and P_{c,i}P_{c+1,i}
    (between A_{c,i} and B_{c,i-1}).  An edge is concave seen from outside when the far
    vertex of one face lies on the outer side of the other face's plane.
    """
    if P.shape[0] < 2:
        return 0.0, 0.0
    p0, p1 = P[:-1], np.roll(P[:-1], -1, axis=1)                    # P_{c,i}, P_{c,i+1}
    q0, q1 = P[1:], np.roll(P[1:], -1, axis=1)                      # P_{c+1,i}, P_{c+1,i+1}
    nA = np.cross(p1 - p0, q0 - p0)
    nB = np.cross(p1 - q0, q1 - q0)
    nA /= np.linalg.norm(nA, axis=-1, keepdims=True)
    nB /= np.linalg.norm(nB, axis=-1, keepdims=True)
    # orientation: outward when A's normal points away from its ring's centroid
    out = ((p0 + p1 + q0) / 3.0 - P.mean(axis=1, keepdims=True)[:-1])
    out[..., 2] = 0.0
    if (nA * out).sum() < 0:
        nA, nB = -nA, -nB
    nB_prev = np.roll(nB, 1, axis=1)                                # B_{c,i-1}
    q1_prev = np.roll(q0, 1, axis=1)                                # far vertex of B_{c,i-1}: P_{c+1,i-1}
    side1 = ((q1 - p1) * nA).sum(-1)                                # > 0: B's far vertex outside A's plane
    side2 = ((q1_prev - p0) * nA).sum(-1)
    bend1 = np.degrees(np.arccos(np.clip((nA * nB).sum(-1), -1.0, 1.0)))
    bend2 = np.degrees(np.arccos(np.clip((nA * nB_prev).sum(-1), -1.0, 1.0)))
    concave = np.concatenate([np.where(side1 > 0, bend1, 0.0).ravel(), np.where(side2 > 0, bend2, 0.0).ravel()])
    return float(np.mean(concave > CONCAVE_TOL_DEG)), float(concave.max())


# -- surface approximation -------------------------------------------------------
def band_sections(vertices_mm: np.ndarray, z_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cross-sections of the folded tube at heights z: x and y (p, 2n) of one polygon per point, mm.

    Between rings c and c+1 every plane z = const cuts the band's 2n zig-zag edges,
    P_{c,i}P_{c+1,i} and P_{c,i+1}P_{c+1,i} in turn (faces A_{c,i} then B_{c,i}), so
    the section is the 2n-gon of those crossings.  Rings are planar (z = H_c).
    """
    P = np.asarray(vertices_mm)
    zr = P[:, :, 2].mean(axis=1)                                   # (ζ,)
    c = np.clip(np.searchsorted(zr, z_mm, side="right") - 1, 0, len(zr) - 2)   # (p,)
    t = ((z_mm - zr[c]) / (zr[c + 1] - zr[c]))[:, None]            # (p,1)
    out = []
    for k in (0, 1):
        lo = np.stack([P[:-1, :, k], np.roll(P[:-1, :, k], -1, axis=1)], axis=2).reshape(len(zr) - 1, -1)
        hi = np.repeat(P[1:, :, k], 2, axis=1)                     # P_{c+1,i} for both edges of i
        out.append(lo[c] + t * (hi[c] - lo[c]))
    return out[0], out[1]


def section_distance(px: np.ndarray, py: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (p,) mm of each point to its polygon's boundary and whether it is inside (p,) bool.

    px, py (p,) the points; xs, ys (p, k) one polygon per point; even-odd rule.
    Components kept apart: (p, k) arrays are several times faster than (p, k, 2).
    """
    qx, qy = px[:, None], py[:, None]
    bx, by = np.roll(xs, -1, axis=1), np.roll(ys, -1, axis=1)
    ex, ey = bx - xs, by - ys
    wx, wy = qx - xs, qy - ys
    L2 = ex * ex + ey * ey
    u = np.clip((wx * ex + wy * ey) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    dx, dy = wx - u * ex, wy - u * ey
    d = np.sqrt((dx * dx + dy * dy).min(axis=1))
    crosses = (ys > qy) != (by > qy)                                # half-open: zero-length edges never cross
    x_at = xs + (qy - ys) / np.where(crosses, ey, 1.0) * ex
    inside = np.count_nonzero(crosses & (x_at > qx), axis=1) % 2 == 1
    return d, inside


class SurfaceProbe:
    """Compares folded surfaces with the arm cloud.

    points_mm: (N, 3) cropped arm cloud, world mm.  The cloud is averaged on a
    ``voxel_mm`` grid (one point per occupied voxel: the metrics become means over
    the arm's surface), and at most ``max_points`` of those are kept, at an even
    stride over a fixed (z, x, y) order.  Deterministic.
    A point is compared with the tube's cross-section in its own plane z (the
    paper's slices, Eq. 2): distance to the section's boundary and inside/outside.
    Inside/outside is exact; the in-plane distance is an upper bound of the 3D
    distance, a few per cent above it where the nearest surface lies across a
    ring crease (the walls themselves are near vertical).  The open3d ray-casting
    reference (:meth:`metrics_raycast`) agrees in tests; this is 2-3x faster and
    single-threaded.
    """

    def __init__(self, points_mm: np.ndarray, max_points: int = 6000, threads: int = 1,
                 voxel_mm: float = SURFACE_VOXEL_MM):
        pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
        if voxel_mm > 0 and len(pts):
            # mean point per occupied voxel, voxels in lexicographic (z, y, x) key order
            keys = np.floor(pts / voxel_mm).astype(np.int64)
            keys -= keys.min(axis=0)
            span = keys.max(axis=0) + 1
            if float(span[0]) * float(span[1]) * float(span[2]) < 2.0 ** 62:
                # one int64 per voxel, ordered as the (z, y, x) rows: np.unique of rows sorts
                # them lexicographically, ten times slower than of a 1-D key
                flat = (keys[:, 2] * span[1] + keys[:, 1]) * span[0] + keys[:, 0]
                _, inv, cnt = np.unique(flat, return_inverse=True, return_counts=True)
            else:
                _, inv, cnt = np.unique(keys[:, ::-1], axis=0, return_inverse=True, return_counts=True)
            inv = inv.ravel()
            pts = np.stack([np.bincount(inv, pts[:, k]) for k in range(3)], axis=1) / cnt[:, None]
        order = np.lexsort((pts[:, 1], pts[:, 0], pts[:, 2]))
        if len(order) > max_points:
            order = order[np.linspace(0, len(order) - 1, max_points).round().astype(np.int64)]
        self.points = pts[order]
        self.threads = int(threads)

    def _between(self, P: np.ndarray) -> np.ndarray:
        z0, z1 = P[0, :, 2].mean() + SURFACE_BAND_MM, P[-1, :, 2].mean() - SURFACE_BAND_MM
        return self.points[(self.points[:, 2] > z0) & (self.points[:, 2] < z1)]

    @staticmethod
    def _summary(dist: np.ndarray, outside: np.ndarray) -> dict[str, float]:
        if len(dist) == 0:
            return {"surface_distance_mm": math.nan, "protrusion_share": math.nan,
                    "protrusion_max_mm": math.nan, "surface_points": 0}
        return {"surface_distance_mm": float(dist.mean()), "protrusion_share": float(outside.mean()),
                "protrusion_max_mm": float(dist[outside].max()) if outside.any() else 0.0,
                "surface_points": int(len(dist))}

    def metrics(self, vertices_mm: np.ndarray) -> dict[str, float]:
        """surface_distance_mm, protrusion_share, protrusion_max_mm, surface_points of one design (ζ, n, 3)."""
        P = np.asarray(vertices_mm, dtype=np.float64)
        sel = self._between(P).astype(np.float32)
        # float32 halves the cost; its ~1e-5 mm rounding is far below any metric's resolution
        xs, ys = band_sections(P.astype(np.float32), sel[:, 2])
        dist, inside = section_distance(sel[:, 0], sel[:, 1], xs, ys)
        return self._summary(dist.astype(np.float64), ~inside)

    def metrics_raycast(self, vertices_mm: np.ndarray) -> dict[str, float]:
        """The same metrics from open3d ray casting: 3D distance to the tube, occupancy of the capped shell."""
        import open3d as o3d

        from design.yoshimura import folded_mesh

        P = np.asarray(vertices_mm, dtype=np.float64)
        V, F = folded_mesh(P)
        sel = self._between(P)
        if len(sel) == 0:
            return self._summary(np.zeros(0), np.zeros(0, bool))
        q = o3d.core.Tensor(sel.astype(np.float32))
        tube = o3d.t.geometry.RaycastingScene(nthreads=self.threads)
        tube.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
        dist = tube.compute_distance(q, nthreads=self.threads).numpy().astype(np.float64)
        # occupancy needs a closed shell: cap both end rings with fans to their centroids
        zeta, n = P.shape[:2]
        Vc = np.vstack([V, P[0].mean(axis=0), P[-1].mean(axis=0)])
        i = np.arange(n)
        bottom = np.stack([np.full(n, zeta * n), (i + 1) % n, i], axis=1)
        top = np.stack([np.full(n, zeta * n + 1), (zeta - 1) * n + i, (zeta - 1) * n + (i + 1) % n], axis=1)
        shell = o3d.t.geometry.RaycastingScene(nthreads=self.threads)
        shell.add_triangles(o3d.core.Tensor(Vc.astype(np.float32)),
                            o3d.core.Tensor(np.vstack([F, bottom, top]).astype(np.uint32)))
        inside = shell.compute_occupancy(q, nthreads=self.threads, nsamples=3).numpy() > 0.5
        return self._summary(dist, ~inside)


# -- printability -------------------------------------------------------------------
def crease_metrics(max_valley_deg, max_mountain_deg, spec, width_mm: float) -> dict[str, np.ndarray]:
    """CREASE_METRICS (rows,) of designs from their largest valley and mountain fold angles (rows,) deg.

    spec: mechanics.hinge.HingeSpec; width_mm: the crease width the margin is
    taken at (the sweep's sweep.max_crease_width_mm, so the margin is >= 0 exactly
    for the designs printable within it).  The hinge model's width needed and
    margin are monotone in |ψ| within each sense (strain H |ψ| / w, collision
    2 H_c tan(ψ/2)), so a design's widest crease and smallest margin are those of
    its largest valley and largest mountain fold.  NaN angles (a failed design) give NaN.
    """
    from mechanics.hinge import crease_width_needed_mm, margin

    v = np.asarray(max_valley_deg, dtype=np.float64)
    m = -np.abs(np.asarray(max_mountain_deg, dtype=np.float64))          # signed as edges_foldAngle
    width = np.maximum(crease_width_needed_mm(v, spec), crease_width_needed_mm(m, spec))
    reserve = np.minimum(margin(v, width_mm, spec), margin(m, width_mm, spec))
    bad = np.isnan(v) | np.isnan(m)
    width, reserve = np.where(bad, np.nan, width), np.where(bad, np.nan, reserve)
    return {"crease_width_needed_mm": width, "crease_margin": reserve, "crease_utilisation": 1.0 - reserve}


def with_crease_metrics(df: pd.DataFrame, opts: SweepOptions) -> pd.DataFrame:
    """df with CREASE_METRICS columns under the options' hinge (opts.hinge())."""
    out = df.copy()
    cm = crease_metrics(pd.to_numeric(df["max_valley_fold_deg"], errors="coerce").to_numpy(float),
                        pd.to_numeric(df["max_mountain_fold_deg"], errors="coerce").to_numpy(float), opts.hinge(),
                        opts.max_crease_width_mm)
    for k, v in cm.items():
        out[k] = v
    return out


# -- filter ------------------------------------------------------------------------
def paper_filter_mask(df: pd.DataFrame, opts: SweepOptions) -> np.ndarray:
    """(rows,) bool: the paper's filter (mean length violation, mean developability violation)."""
    ok = df["error"].fillna("").astype(str).eq("") if "error" in df else pd.Series(True, index=df.index)
    return (ok & (df["mean_length_violation_mm"] <= opts.max_mean_length_violation_mm)
            & (df["mean_developability_violation_deg"] <= opts.max_mean_developability_violation_deg)).to_numpy()


def fit_reach_mask(df: pd.DataFrame, opts: SweepOptions) -> np.ndarray:
    """(rows,) bool: the design's mean gap can come within CLEARANCE_REACH_MM of design.clearance_mm.

    The fit only grows the ellipses (never below the arm) and pushes panels out, so a designed
    form whose mean distance to the arm (surface_distance_mm, on the ellipses themselves) already
    exceeds clearance + CLEARANCE_REACH_MM cannot reach the clearance.  Rows without a surface
    measurement (no cloud) pass.
    """
    from design.tolerances import CLEARANCE_REACH_MM

    mean = pd.to_numeric(df["surface_distance_mm"], errors="coerce").to_numpy(float) if "surface_distance_mm" in df \
        else np.full(len(df), np.nan)
    return ~(mean > opts.fit_options().clearance_mm + CLEARANCE_REACH_MM)


def filter_mask(df: pd.DataFrame, opts: SweepOptions) -> np.ndarray:
    """(rows,) bool: the paper's filter, printability (every crease within sweep.max_crease_width_mm)
    and the fit's reach (:func:`fit_reach_mask`).

    df needs the CREASE_METRICS columns (:func:`with_crease_metrics`).
    """
    width = pd.to_numeric(df["crease_width_needed_mm"], errors="coerce").to_numpy(float)
    return paper_filter_mask(df, opts) & (width <= opts.max_crease_width_mm) & fit_reach_mask(df, opts)


def filter_counts(df: pd.DataFrame, mask: np.ndarray, cuts, paper: np.ndarray | None = None) -> dict[str, Any]:
    """Designs evaluated and passing per ζ (Fig. 8d), plus totals and failures.

    mask: the whole filter; paper: the paper's filter alone (passed_paper_filter), if given.
    """
    z = df["zeta"].to_numpy()
    failed = (~df["error"].fillna("").astype(str).eq("")).to_numpy() if "error" in df else np.zeros(len(df), bool)
    per = {str(c): {"evaluated": int((z == c).sum()), "passed": int(((z == c) & mask).sum()),
                    "failed": int(((z == c) & failed).sum())} for c in cuts}
    out = {"evaluated": int(len(df)), "passed": int(mask.sum()), "failed": int(failed.sum()), "per_zeta": per}
    if paper is not None:
        out["passed_paper_filter"] = int(paper.sum())
        for c in cuts:
            per[str(c)]["passed_paper_filter"] = int(((z == c) & paper).sum())
    return out


# -- score and selection -------------------------------------------------------------
class Scorer:
    """score = sum_m weight_m * metric_m / scale_m over the filtered candidates (lower is better).

    cand: the filtered rows of the sweep table, with every metric of the score as a
    column.  A metric with no values at all (e.g. no cloud) is dropped and named; a
    value missing for some rows counts as the worst value present, so a design
    cannot win by lacking a measurement.
    """

    def __init__(self, cand: pd.DataFrame, opts: SweepOptions):
        self.ids = cand["design_id"].to_numpy(dtype=np.int64)
        self.dropped = [m for m, s in opts.score.items() if s["weight"] > 0 and (
            m not in cand or pd.to_numeric(cand[m], errors="coerce").isna().all())]
        self.spec = {m: s for m, s in opts.score.items() if s["weight"] > 0 and m not in self.dropped}
        self.values = {}
        for m in self.spec:
            col = pd.to_numeric(cand[m], errors="coerce")
            self.values[m] = col.fillna(col.max()).to_numpy(dtype=np.float64)

    def terms(self, perturb: tuple[str, float] | None = None) -> dict[str, np.ndarray]:
        """Weighted terms (rows,) per metric, optionally with one weight scaled."""
        out = {m: s["weight"] / s["scale"] * self.values[m] for m, s in self.spec.items()}
        if perturb is not None:
            out[perturb[0]] = out[perturb[0]] * perturb[1]
        return out

    def score(self, perturb: tuple[str, float] | None = None) -> np.ndarray:
        """(rows,) scores rounded to SCORE_DECIMALS."""
        t = self.terms(perturb)
        total = np.zeros(len(self.ids))
        for m in self.spec:                                     # fixed order: reproducible sums
            total += t[m]
        return np.round(total, SCORE_DECIMALS)


def rank(score: np.ndarray, design_id: np.ndarray) -> np.ndarray:
    """Order (rows,) best first: score rounded to SCORE_DECIMALS, then design id (canonical order)."""
    return np.lexsort((np.asarray(design_id), np.round(np.asarray(score, dtype=np.float64), SCORE_DECIMALS)))


def _stability(scorer: Scorer, winner_id: int) -> dict[str, Any]:
    """How often the winner stays first when one score weight is halved or doubled."""
    kept, total, changes = 0, 0, []
    for metric in scorer.spec:
        for factor in (0.5, 2.0):
            first = int(scorer.ids[rank(scorer.score((metric, factor)), scorer.ids)[0]])
            total += 1
            kept += first == winner_id
            if first != winner_id:
                changes.append(f"{metric} x{factor:g} -> design {first}")
    return {"perturbations": total, "winner_kept": kept, "changes": changes}


def _design_record(row: pd.Series, terms: dict | None, score: float | None, rank_no: int | None) -> dict[str, Any]:
    metrics = {}
    for c in RECORD_METRICS:
        v = row.get(c, np.nan)
        if pd.isna(v):
            metrics[c] = None
        elif c in ("n_evaluations", "surface_points"):
            metrics[c] = int(v)
        elif c == "converged":
            metrics[c] = bool(v)
        else:
            metrics[c] = float(v)
    rec = {"design_id": int(row["design_id"]), "zeta": int(row["zeta"]),
           "heights_mm": [float(x) for x in str(row["heights_mm"]).split(";")],
           "polygon_degree": int(row["polygon_degree"]),
           "weights": [float(row["w_length"]), float(row["w_developability"])],
           "metrics": metrics}
    if score is not None:
        rec.update(score=float(score), rank=int(rank_no),
                   score_terms={k: round(float(v), SCORE_DECIMALS) for k, v in terms.items()})
    return rec


RECORD_METRICS = (("mean_length_violation_mm", "max_length_violation_mm", "mean_developability_violation_deg",
                   "max_developability_violation_deg", "min_side_mm", "area_excess_mm2", "objective_mm4",
                   "converged", "n_evaluations") + GEOMETRY_METRICS
                  + ("max_valley_fold_deg", "max_mountain_fold_deg") + CREASE_METRICS + SURFACE_METRICS
                  + STIFFNESS_METRICS)   # no timings
_UNITS = {"twist_deg": "°", "surface_distance_mm": " mm", "mean_length_violation_mm": " mm",
          "mean_developability_violation_deg": "°", "max_developability_violation_deg": "°"}


def _label(rec: dict) -> str:
    w = rec["weights"]
    return (f"design {rec['design_id']} (ζ = {rec['zeta']}, n = {rec['polygon_degree']}, "
            f"S = {{{', '.join(f'{h:g}' for h in rec['heights_mm'])}}} mm, w = ({w[0]:g}, {w[1]:g}))")


def _filter_text(opts: SweepOptions, counts: dict) -> str:
    spec = opts.hinge()
    return (f"the paper's filter (mean length violation <= {opts.max_mean_length_violation_mm:g} mm, mean "
            f"developability violation <= {opts.max_mean_developability_violation_deg:g}°; "
            f"{counts.get('passed_paper_filter', counts['passed'])} pass it) and printability (every crease "
            f"within {opts.max_crease_width_mm:g} mm wide under the {spec.kind} hinge, t = {spec.thickness_mm:g} mm, "
            f"at safety factor {_safety_factor(opts):g})")


def _safety_factor(opts: SweepOptions) -> float:
    from mechanics.hinge import DEFAULTS

    comp = (opts.fabrication.get("materials") or {}).get("compliant") or {}
    return float(comp.get("safety_factor", DEFAULTS["safety_factor"]))


def explain(winner: dict, runners: list[dict], counts: dict, opts: SweepOptions, stability: dict,
            dropped: list[str], realised: dict | None = None) -> str:
    """Plain-language reasons for the choice (selected.json 'explanation')."""
    per = ", ".join(f"ζ = {z}: {c['passed']}" for z, c in counts["per_zeta"].items())
    parts = [f"{counts['passed']} of {counts['evaluated']} evaluated designs pass the filter: "
             f"{_filter_text(opts, counts)}; {per}."]
    terms = winner["score_terms"]
    made = "; ".join(f"{m} {winner['metrics'][m]:.3g}{_UNITS.get(m, '')} -> {terms[m]:.3f}" for m in terms)
    parts.append(f"The winner is {_label(winner)} with the lowest score, {winner['score']:.3f} "
                 f"(weight x metric / scale: {made}).")
    if realised:
        rej = [c for c in realised["checked"] if not c.get("crease_ok", c["ok"])]
        misfit = [c for c in realised["checked"] if c.get("crease_ok", c["ok"]) and not c["ok"]]
        w = realised["checked"][-1]
        text = (f"Its realised folded form (what the design stage writes) needs creases up to "
                f"{w['crease_width_needed_mm']:.2f} mm wide (largest valley {w['max_valley_fold_deg']:.1f}°, "
                f"mountain {w['max_mountain_fold_deg']:.1f}°; margin {w['crease_margin']:.2f} at "
                f"{opts.max_crease_width_mm:g} mm)")
        if "protrusion_max_mm" in w:
            f = opts.fit_options()
            text += (f"; fitted to the arm, its mean gap is {w['mean_gap_mm']:.2f} mm (clearance "
                     f"{f.clearance_mm:g} mm), its largest gap {w['max_gap_mm']:.1f} mm and no arm point lies "
                     f"more than {w['protrusion_max_mm']:.2f} mm outside its inner face (allowed "
                     f"{f.max_protrusion_mm:g} mm)")
        if rej:
            text += (f"; {len(rej)} better-scored design(s) were dropped because theirs need more than "
                     f"{opts.max_crease_width_mm:g} mm (design {', '.join(str(c['design_id']) for c in rej)})")
        if misfit:
            text += (f"; {len(misfit)} better-scored design(s) were dropped because their fitted form presses "
                     f"into the arm or misses the clearance by more than 1 mm "
                     f"(design {', '.join(str(c['design_id']) for c in misfit)})")
        parts.append(text + ".")
    if runners:
        r = runners[0]
        diffs = {m: r["score_terms"][m] - terms[m] for m in terms}
        gain = max(sorted(diffs), key=lambda m: diffs[m])
        loss = min(sorted(diffs), key=lambda m: diffs[m])
        text = (f"The runner-up, {_label(r)}, scores {r['score']:.3f} (margin {r['score'] - winner['score']:.3f}); "
                f"the winner is better most on {gain} ({winner['metrics'][gain]:.3g} vs {r['metrics'][gain]:.3g})")
        if diffs[loss] < 0:
            text += f" and worse most on {loss} ({winner['metrics'][loss]:.3g} vs {r['metrics'][loss]:.3g})"
        parts.append(text + ".")
    else:
        parts.append("No other design passed the filter.")
    parts.append(f"The winner stays first in {stability['winner_kept']} of {stability['perturbations']} "
                 "re-rankings with one score weight halved or doubled.")
    if dropped:
        parts.append(f"Not scored (no values): {', '.join(dropped)}.")
    return " ".join(parts)


REALISED_CHECKS_MAX = 25   # candidates whose realised form is checked, best first, before giving up


def realised_fit_ok(checked: dict, opts: SweepOptions) -> bool:
    """True when a realised check's fit (if it has one) keeps the arm within design.max_protrusion_mm
    of the inner face and its mean gap within CLEARANCE_REACH_MM of design.clearance_mm."""
    from design.tolerances import CLEARANCE_REACH_MM

    if "protrusion_max_mm" not in checked:
        return True
    f = opts.fit_options()
    return bool(checked["protrusion_max_mm"] <= f.max_protrusion_mm
                and abs(checked["mean_gap_mm"] - f.clearance_mm) <= CLEARANCE_REACH_MM)


def select(df: pd.DataFrame, opts: SweepOptions, grid_counts: dict,
           realise: Callable[[int], dict] | None = None,
           plan: Callable[[list[int]], None] | None = None,
           estimate: Callable[[list[int]], dict[int, dict]] | None = None) -> tuple[dict[str, Any], pd.DataFrame]:
    """Filter, score and pick; returns (selected.json dict, df with the selection columns).

    df: one row per evaluated design (paper, geometry, fold-angle and, for the
    filtered rows, surface metrics).  Added columns: the CREASE_METRICS under
    opts.hinge(); passes_filter; score and rank (1 = best) for the filtered rows,
    empty elsewhere; realised_crease_width_mm for the designs checked below.

    realise: design id -> the realised folded form's max_valley_fold_deg and
    max_mountain_fold_deg (design.sweep.realised_folds) and, when it fits the
    design to the arm (design.fit.fit_design, what the design stage writes), its
    protrusion_max_mm, mean_gap_mm and max_gap_mm, and optionally the build itself
    (``solution``), which the winner's record carries into selected.json.  The sweep's fold angles and
    fit are the designed form's; the form the design stage writes differs, so the
    best-scored candidates are checked in rank order with it (at most
    REALISED_CHECKS_MAX) and the first whose creases fit within
    sweep.max_crease_width_mm, whose arm stays within design.max_protrusion_mm of
    the inner face and whose mean gap is within CLEARANCE_REACH_MM of
    design.clearance_mm wins; the ones before it leave the filter.  None: no such check.
    plan: called once, before the first realise call, with the ids realise may be asked for, in
    the order it will be (so a caller can compute them ahead, in parallel: design.sweep_cli_gather).
    estimate: design ids -> {id: STIFFNESS_METRICS} (design.stiffness_estimate.estimate_designs):
    the sweep.stiffness_candidates best-scored filtered designs get it before the final ranking,
    so that wrist_rotation_deg can enter the score; None, or a zero weight: no stiffness ranking.
    """
    df = with_crease_metrics(df, opts)
    paper = paper_filter_mask(df, opts)
    mask = filter_mask(df, opts)
    df["realised_crease_width_mm"] = np.nan
    df["score"] = np.nan
    df["rank"] = pd.array([pd.NA] * len(df), dtype="Int64")
    spec = opts.hinge()
    out: dict[str, Any] = {"winner": None, "runners_up": [], "explanation": "", "counts": {},
                           "filter": {"max_mean_length_violation_mm": opts.max_mean_length_violation_mm,
                                      "max_mean_developability_violation_deg": opts.max_mean_developability_violation_deg,
                                      "max_crease_width_mm": opts.max_crease_width_mm,
                                      "hinge": {"kind": spec.kind, "thickness_mm": spec.thickness_mm,
                                                "hinge_thickness_mm": spec.hinge_thickness_mm,
                                                "crease_width_mm": spec.min_width_mm,
                                                "allowable_tensile_strain": spec.allowable_tensile_strain,
                                                "allowable_compressive_strain": spec.allowable_compressive_strain}},
                           "score": {"formula": "sum over metrics of weight * value / scale; lower is better; "
                                                "ties broken by design id (docs/selection.md)",
                                     "metrics": opts.score}}
    realised, accepted_solution = None, None
    for c in STIFFNESS_METRICS:
        df[c] = np.nan
    stiffness_ranked = 0
    if mask.any():
        cand = df[mask]
        scorer = Scorer(cand, opts)
        score = scorer.score()
        order = rank(score, scorer.ids)
        k_est = int(opts.stiffness_candidates)
        if estimate is not None and k_est > 0 and opts.score.get("wrist_rotation_deg", {}).get("weight", 0) > 0:
            ids = [int(scorer.ids[p]) for p in order[:k_est]]
            est = estimate(ids)
            pos = {int(d): i for i, d in zip(df.index, df["design_id"].to_numpy(dtype=np.int64))}
            for d, rec in est.items():
                for c in STIFFNESS_METRICS:
                    df.loc[pos[d], c] = float(rec[c])
            stiffness_ranked = len(est)
            cand = df[mask]
            scorer = Scorer(cand, opts)
            score = scorer.score()
            order = rank(score, scorer.ids)
        if realise is not None:
            realised = {"checked": []}
            if plan is not None:
                plan([int(scorer.ids[p]) for p in order[:REALISED_CHECKS_MAX]])
            for p in order[:REALISED_CHECKS_MAX]:
                k = int(scorer.ids[p])
                folds = dict(realise(k))
                solution = folds.pop("solution", None)
                cm = crease_metrics(folds["max_valley_fold_deg"], folds["max_mountain_fold_deg"], spec,
                                    opts.max_crease_width_mm)
                crease_ok = bool(cm["crease_width_needed_mm"] <= opts.max_crease_width_mm)
                fit_ok = realised_fit_ok(folds, opts)
                ok = crease_ok and fit_ok
                realised["checked"].append({"design_id": k, **{c: float(folds[c]) for c in folds},
                                            **{c: float(v) for c, v in cm.items()}, "crease_ok": crease_ok,
                                            "fit_ok": fit_ok, "ok": ok})
                accepted_solution = solution
                df.loc[cand.index[p], "realised_crease_width_mm"] = float(cm["crease_width_needed_mm"])
                if ok:
                    break
                mask[df.index.get_loc(cand.index[p])] = False
            else:
                mask[:] = False                       # none of the best REALISED_CHECKS_MAX folds within the limit
    df["passes_filter"] = mask
    counts = filter_counts(df, mask, opts.cuts, paper)
    counts["grid"] = grid_counts
    out["counts"] = counts
    out["stiffness_ranking"] = {
        "candidates": stiffness_ranked, "metric": "wrist_rotation_deg",
        "model": ("rigid panels joined by elastic crease strips (mechanics/rbsm.py) on the designed folded form, "
                  "calibrated on the CalculiX model (design/stiffness_estimate.py, docs/stiffness.md)"),
        "note": (f"the {stiffness_ranked} best-scored printable designs were estimated; the others count as the "
                 "worst of them" if stiffness_ranked else "not ranked by stiffness (sweep.stiffness_candidates 0, "
                 "a zero weight, or no estimate)")}
    if realised is not None:
        out["realised_check"] = realised
    if not mask.any():
        from design.select_rejections import rejections

        out["rejections"] = rejections(df, opts, realised)
        out["explanation"] = (f"No design of {counts['evaluated']} passes the filter: {_filter_text(opts, counts)}"
                              + (f"; the realised form of the {len(realised['checked'])} best-scored ones needs "
                                 "wider creases or misses the fit" if realised and realised["checked"] else "")
                              + f"; nothing selected.  {out['rejections']['summary']}.")
        return out, df
    cand = df[mask]
    scorer = Scorer(cand, opts)               # the same scores (fixed scales): only rejected rows leave
    score = scorer.score()
    order = rank(score, scorer.ids)
    ranks = np.empty(len(cand), dtype=np.int64)
    ranks[order] = np.arange(1, len(cand) + 1)
    df.loc[cand.index, "score"] = score
    df.loc[cand.index, "rank"] = ranks
    terms = scorer.terms()
    recs = [_design_record(cand.iloc[p], {m: t[p] for m, t in terms.items()}, score[p], k + 1)
            for k, p in enumerate(order[: 1 + opts.runners_up])]
    if realised is not None:
        recs[0]["realised"] = {k: v for k, v in realised["checked"][-1].items()
                               if k not in ("design_id", "ok", "crease_ok", "fit_ok")}
        if accepted_solution is not None:      # the design stage builds exactly this (design.fit.fit_design)
            recs[0]["solution"] = accepted_solution
    stability = _stability(scorer, recs[0]["design_id"])
    out.update(winner=recs[0], runners_up=recs[1:], stability=stability, dropped_metrics=scorer.dropped,
               explanation=explain(recs[0], recs[1:], counts, opts, stability, scorer.dropped, realised))
    return out, df
