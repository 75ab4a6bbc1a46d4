"""Sweep rows for many designs at once: the batched solver and the row metrics over arrays of designs.

:func:`evaluate_designs` gives, for a list of grid points, the rows
:func:`design.sweep.evaluate_design` gives one at a time, with the same
numbers to the bit: the designs of one (ζ, n) are optimised in one call
(design.optimize_batch, which is what optimize_design runs on a batch of one),
and the paper's metrics (design.optimize.evaluate_metrics), the geometry
metrics (design.select.geometry_metrics), the fold extremes
(design.unfold.crease_fold_angles_deg) and the surface metrics
(design.select.SurfaceProbe) are the same operations with a leading design
axis (tests/test_sweep_batch.py checks every column against the per-design
path).  A design whose batch fails is evaluated alone, so a bad design still
gets its error row.

The solver and the surface distances are compiled kernels (design._lm_kernel,
design._surface_kernel); the other metrics are NumPy over the batch.
Memory: a batch of ``BATCH_DESIGNS`` designs holds (B, ζ, n, 3) vertices and
(B, points) distances and flags, a few MB; the kernel's matrices (56 x 56 at
most) exist for one design at a time.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict

import numpy as np

from design import yoshimura as yo
from design._surface_kernel import section_metrics_many
from design.sweep_grid import CONCAVE_TOL_DEG, SURFACE_BAND_MM, DesignSpec, SweepOptions

BATCH_DESIGNS = 512        # designs solved together (one (ζ, n) at a time)


# -- the paper's metrics ---------------------------------------------------------------
def polygon_vertices(phi_rad: np.ndarray, a, b, theta, center) -> np.ndarray:
    """design.yoshimura.polygon_vertices for B designs: phi (B, ζ, n), rings (B, ζ[, 3]) -> (B, ζ, n, 3) mm."""
    phi = np.asarray(phi_rad, dtype=np.float64)
    g = np.diff(phi, axis=-1, append=phi[..., :1] + yo.TWO_PI)
    m = phi + 0.5 * g
    sec = 1.0 / np.cos(0.5 * g)
    x, y = a[..., None] * np.cos(m) * sec, b[..., None] * np.sin(m) * sec
    ct, st = np.cos(theta)[..., None], np.sin(theta)[..., None]
    out = np.empty(phi.shape + (3,))
    out[..., 0] = ct * x - st * y + center[..., None, 0]
    out[..., 1] = st * x + ct * y + center[..., None, 1]
    out[..., 2] = center[..., None, 2]
    return out


def developability_error(P: np.ndarray) -> np.ndarray:
    """design.yoshimura.developability_error for B designs: (B, ζ, n, 3) -> (B, ζ-2, n) rad."""
    B, zeta, n = P.shape[:3]
    topo = yo.topology(zeta, n)
    flat = P.reshape(B, -1, 3)
    centre = flat.take(topo.inner, axis=1)[:, :, None, :]
    q0 = flat.take(topo.neighbours, axis=1)
    q1 = flat.take(np.roll(topo.neighbours, -1, axis=1), axis=1)
    d0 = np.linalg.norm(q0 - centre, axis=-1)
    d1 = np.linalg.norm(q1 - centre, axis=-1)
    d01 = np.linalg.norm(q1 - q0, axis=-1)
    cos = (d0 ** 2 + d1 ** 2 - d01 ** 2) / (2.0 * d0 * d1)
    return yo.TWO_PI - np.arccos(np.clip(cos, -1.0, 1.0)).reshape(B, zeta - 2, n, 6).sum(axis=-1)


def paper_metrics(phi_rad: np.ndarray, P: np.ndarray, a, b, tol_length_mm: float, tol_developability_deg: float) -> dict:
    """design.optimize.evaluate_metrics for B designs (arrays (B,); area_excess_mm2 (B, ζ))."""
    B, zeta, n = phi_rad.shape
    L = np.linalg.norm(np.roll(P, -1, axis=2) - P, axis=-1)               # (B, ζ, n)
    lv = np.maximum(0.0, tol_length_mm - L).reshape(B, -1)
    g = np.diff(phi_rad, axis=-1, append=phi_rad[..., :1] + yo.TWO_PI)
    excess = a * b * np.tan(0.5 * g).sum(axis=-1) - np.pi * a * b
    if zeta > 2:
        err = np.rad2deg(developability_error(P)).reshape(B, -1)
        dv = np.maximum(0.0, np.abs(err) - tol_developability_deg)
        dmean, dmax, emax = dv.mean(axis=1), dv.max(axis=1), np.abs(err).max(axis=1)
    else:
        dmean = dmax = emax = np.zeros(B)
    return {"mean_length_violation_mm": lv.mean(axis=1), "max_length_violation_mm": lv.max(axis=1),
            "mean_developability_violation_deg": dmean, "max_developability_violation_deg": dmax,
            "area_excess_mm2": excess, "objective_mm4": (excess ** 2).sum(axis=1),
            "min_side_mm": L.reshape(B, -1).min(axis=1), "max_abs_developability_error_deg": emax}


# -- geometry metrics (design.select.geometry_metrics) ------------------------------------
def _wrap(x: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - x, 2.0 * np.pi)


def geometry_metrics(P: np.ndarray, a, b, theta, center, heights) -> dict:
    """design.select.geometry_metrics for B designs: P (B, ζ, n, 3), rings (B, ζ[, 3]) -> arrays (B,)."""
    from design.select import ORIENTATION_FLATTENING

    B, zeta, n = P.shape[:3]
    C = center[:, :, None, :]
    ct, st = np.cos(theta)[..., None], np.sin(theta)[..., None]
    dx, dy = P[..., 0] - C[..., 0], P[..., 1] - C[..., 1]
    lx, ly = ct * dx + st * dy, -st * dx + ct * dy
    aa, bb = a[..., None], b[..., None]
    rho = np.hypot(lx / aa, ly / bb)
    spike_excess = np.maximum(0.0, rho.reshape(B, -1).max(axis=1) * math.cos(math.pi / n) - 1.0)
    spike_mm = (np.hypot(lx, ly) * (1.0 - 1.0 / rho)).reshape(B, -1).max(axis=1)
    e_prev = np.roll(P, 1, axis=2) - P
    e_next = np.roll(P, -1, axis=2) - P
    cos_corner = (e_prev * e_next).sum(-1) / (np.linalg.norm(e_prev, axis=-1) * np.linalg.norm(e_next, axis=-1))
    sharpest = np.degrees(np.arccos(np.clip(cos_corner, -1.0, 1.0))).reshape(B, -1).min(axis=1)
    psi = np.arctan2(dy, dx)
    mid = psi + 0.5 * _wrap(np.roll(psi, -1, axis=2) - psi)
    tau = _wrap(psi[:, 1:] - mid[:, :-1])
    rot = np.arctan2(np.sin(tau).mean(axis=2), np.cos(tau).mean(axis=2))
    ratio = np.minimum(a, b) / np.maximum(a, b)
    trust = np.minimum(1.0, (1.0 - ratio) / ORIENTATION_FLATTENING)
    th = theta + np.where(a < b, 0.5 * np.pi, 0.0)
    dtheta = 0.5 * _wrap(2.0 * np.diff(th, axis=1)) * np.minimum(trust[:, :-1], trust[:, 1:])
    excess = np.maximum.reduce([np.zeros_like(rot), np.minimum(0.0, dtheta) - rot, rot - np.maximum(0.0, dtheta)])
    twist = np.degrees(excess.max(axis=1)) if zeta > 1 else np.zeros(B)
    concave_share, max_concave = _concavity(P)
    g = np.diff(heights, axis=1)
    if g.shape[1] > 1:
        gm = g.mean(axis=1)
        spacing_cv = np.where(gm > 0, g.std(axis=1) / np.where(gm > 0, gm, 1.0), 0.0)
    else:
        spacing_cv = np.zeros(B)
    return {"twist_deg": twist, "spike_excess": spike_excess, "spike_mm": spike_mm, "sharpest_corner_deg": sharpest,
            "concave_share": concave_share, "max_concave_deg": max_concave, "spacing_cv": spacing_cv}


def _concavity(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """design.select._concavity for B designs: (B,) share and largest concave bend (deg)."""
    B = P.shape[0]
    if P.shape[1] < 2:
        return np.zeros(B), np.zeros(B)
    p0, p1 = P[:, :-1], np.roll(P[:, :-1], -1, axis=2)
    q0, q1 = P[:, 1:], np.roll(P[:, 1:], -1, axis=2)
    nA = np.cross(p1 - p0, q0 - p0)
    nB = np.cross(p1 - q0, q1 - q0)
    nA /= np.linalg.norm(nA, axis=-1, keepdims=True)
    nB /= np.linalg.norm(nB, axis=-1, keepdims=True)
    out = ((p0 + p1 + q0) / 3.0 - P.mean(axis=2, keepdims=True)[:, :-1])
    out[..., 2] = 0.0
    sign = np.where((nA * out).reshape(B, -1).sum(axis=1) < 0, -1.0, 1.0)[:, None, None, None]
    nA, nB = nA * sign, nB * sign
    nB_prev = np.roll(nB, 1, axis=2)
    q1_prev = np.roll(q0, 1, axis=2)
    side1 = ((q1 - p1) * nA).sum(-1)
    side2 = ((q1_prev - p0) * nA).sum(-1)
    bend1 = np.degrees(np.arccos(np.clip((nA * nB).sum(-1), -1.0, 1.0)))
    bend2 = np.degrees(np.arccos(np.clip((nA * nB_prev).sum(-1), -1.0, 1.0)))
    concave = np.concatenate([np.where(side1 > 0, bend1, 0.0).reshape(B, -1),
                              np.where(side2 > 0, bend2, 0.0).reshape(B, -1)], axis=1)
    return np.mean(concave > CONCAVE_TOL_DEG, axis=1), concave.max(axis=1)


# -- fold extremes (design.sweep.fold_extremes of design.unfold.crease_fold_angles_deg) ---
def fold_extremes(P: np.ndarray) -> dict:
    """max_valley_fold_deg, max_mountain_fold_deg (B,) of the designed folded forms P (B, ζ, n, 3)."""
    from design.yoshimura import flat_topology

    B, zeta, n = P.shape[:3]
    topo = flat_topology(zeta, n)
    v = np.take(P.reshape(B, -1, 3), topo.vertex_folded, axis=1)
    faces, edges, edge_faces = topo.faces, topo.edges, topo.edge_faces
    tri = v.take(faces, axis=1)
    nrm = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    inner = edge_faces[:, 1] >= 0
    f1, f2 = edge_faces[inner, 0], edge_faces[inner, 1]
    n1, n2 = nrm.take(f1, axis=1), nrm.take(f2, axis=1)
    mag = np.degrees(np.arctan2(np.linalg.norm(np.cross(n1, n2), axis=2), np.einsum("bij,bij->bi", n1, n2)))
    e = edges[inner]
    f2v = faces[f2]
    far = f2v[(f2v != e[:, :1]) & (f2v != e[:, 1:])]
    side = np.einsum("bij,bij->bi", n1, v.take(far, axis=1) - v.take(e[:, 0], axis=1))
    angle = np.zeros((B, len(edges)))
    angle[:, inner] = np.where(side > 0, mag, -mag)
    a = angle.take(np.flatnonzero(~topo.edge_border), axis=1)
    return {"max_valley_fold_deg": np.maximum(a.max(axis=1, initial=0.0), 0.0),
            "max_mountain_fold_deg": np.maximum(-a.min(axis=1, initial=0.0), 0.0)}


# -- surface metrics (design.select.SurfaceProbe.metrics) ----------------------------------
def surface_metrics(probe, P: np.ndarray) -> list[dict]:
    """probe.metrics of every design P (B, ζ, n, 3): one dict each.

    Designs whose first and last rings select the same cloud points (every design
    of a sweep: they share E's first and last ellipse) go to the compiled kernel
    (design._surface_kernel) together; its distances and inside flags are those of
    design.select.SurfaceProbe.metrics to the bit.
    """
    P = np.asarray(P, dtype=np.float64)
    B = len(P)
    out: list[dict | None] = [None] * B
    z0 = P[:, 0, :, 2].mean(axis=1) + SURFACE_BAND_MM
    z1 = P[:, -1, :, 2].mean(axis=1) - SURFACE_BAND_MM
    groups = defaultdict(list)
    for i in range(B):
        groups[(float(z0[i]), float(z1[i]))].append(i)
    pts = probe.points
    for (lo, hi), members in groups.items():
        sel = pts[(pts[:, 2] > lo) & (pts[:, 2] < hi)].astype(np.float32)
        if len(sel) == 0:
            for i in members:
                out[i] = probe._summary(np.zeros(0), np.zeros(0, bool))
            continue
        idx = np.asarray(members)
        dist = np.empty((len(idx), len(sel)), dtype=np.float32)
        inside = np.empty((len(idx), len(sel)), dtype=bool)
        section_metrics_many(np.ascontiguousarray(P[idx], dtype=np.float32), np.ascontiguousarray(sel), dist, inside)
        for i, rec in zip(idx, _summaries(dist.astype(np.float64), ~inside)):
            out[i] = rec
    return out


def _summaries(dist: np.ndarray, outside: np.ndarray) -> list[dict]:
    """SurfaceProbe._summary of every row of dist (G, p) float64 mm, outside (G, p) bool, p > 0, over
    arrays: NumPy sums each contiguous row pairwise as it sums a 1-D array, a bool mean counts
    exactly and a max is exact, so the numbers are _summary's to the bit."""
    mean = dist.mean(axis=1)
    share = outside.mean(axis=1)
    any_out = outside.any(axis=1)
    worst = np.where(outside, dist, -np.inf).max(axis=1)
    p = dist.shape[1]
    return [{"surface_distance_mm": float(m), "protrusion_share": float(s),
             "protrusion_max_mm": float(w) if a else 0.0, "surface_points": int(p)}
            for m, s, w, a in zip(mean.tolist(), share.tolist(), worst.tolist(), any_out.tolist())]


# -- rows --------------------------------------------------------------------------------
def _rings_ok(a, b, theta, center, heights) -> np.ndarray:
    """(B,) True where design.optimize.validate_rings would accept the ring set."""
    return (np.all(np.diff(heights, axis=1) > 0, axis=1) & np.all(np.isfinite(a) & (a > 0), axis=1)
            & np.all(np.isfinite(b) & (b > 0), axis=1) & np.all(np.isfinite(center), axis=(1, 2))
            & np.all(np.isfinite(theta), axis=1) & (heights.shape[1] >= 2))


def evaluate_designs(ellipses, specs: list[DesignSpec], opts: SweepOptions, probe=None,
                     batch_designs: int = BATCH_DESIGNS, progress=None) -> list[dict]:
    """The rows of design.sweep.evaluate_design for every grid point in specs (same order).

    progress: called with the number of designs finished after each batch (for logging).
    """
    from design.optimize_batch import RingBatch, optimize_batch
    from design.sweep_design import design_options, evaluate_design, format_numbers
    from design.select import SURFACE_METRICS

    rows: list[dict | None] = [None] * len(specs)
    groups = defaultdict(list)
    for i, s in enumerate(specs):
        groups[(s.zeta, s.polygon_degree)].append(i)
    checked = {}
    done = 0
    for (_, n), members in sorted(groups.items()):
        for k in range(0, len(members), batch_designs):
            part = members[k:k + batch_designs]
            t0 = time.perf_counter()
            sp = [specs[i] for i in part]
            try:
                for s in sp:                       # InputError for bad options, as evaluate_design records it
                    key = tuple(s.weights) + (s.polygon_degree,)
                    if key not in checked:
                        checked[key] = design_options(s, opts)
                dopts = checked[tuple(sp[0].weights) + (sp[0].polygon_degree,)]
                idx = np.array([s.subset_idx for s in sp], dtype=np.int64)
                a, b = ellipses.a_mm[idx], ellipses.b_mm[idx]
                theta, center, heights = ellipses.theta_rad[idx], ellipses.center_mm[idx], ellipses.heights_mm[idx]
                good = _rings_ok(a, b, theta, center, heights)
                gi = np.flatnonzero(good)
                if len(gi):
                    batch = RingBatch(a[gi], b[gi], theta[gi], center[gi], n, [sp[j].weights for j in gi],
                                      np.full(len(gi), opts.tol_length_mm), np.full(len(gi), opts.tol_developability_deg))
                    res = optimize_batch(batch, dopts.max_evaluations_per_cut, dopts.starts)
                    phi = res["phi_rad"]
                    a, b, theta, center, heights = a[gi], b[gi], theta[gi], center[gi], heights[gi]
                    P = polygon_vertices(phi, a, b, theta, center)
                    pm = paper_metrics(phi, P, a, b, opts.tol_length_mm, opts.tol_developability_deg)
                    gm = geometry_metrics(P, a, b, theta, center, heights)
                    fm = fold_extremes(P)
                    passes = ((pm["mean_length_violation_mm"] <= opts.max_mean_length_violation_mm)
                              & (pm["mean_developability_violation_deg"] <= opts.max_mean_developability_violation_deg))
                    pi = np.flatnonzero(passes)
                    surf = surface_metrics(probe, P[pi]) if probe is not None and len(pi) else []
                    surf_of = dict(zip(pi.tolist(), surf))
                    runtime = (time.perf_counter() - t0) / len(part)
                    for j, pos in enumerate(gi):
                        s = sp[pos]
                        row = {"design_id": s.design_id, "zeta": s.zeta, "heights_mm": format_numbers(s.heights_mm),
                               "polygon_degree": s.polygon_degree, "w_length": s.weights[0],
                               "w_developability": s.weights[1]}
                        row.update({c: math.nan for c in SURFACE_METRICS})
                        for c, val in pm.items():
                            row[c] = float(val[j].sum()) if c == "area_excess_mm2" else float(val[j])
                        row.update(objective=float(res["objective"][j]), converged=bool(res["converged"][j]),
                                   n_evaluations=int(res["n_evaluations"][j]), runtime_s=runtime)
                        row.update({c: float(val[j]) for c, val in gm.items()})
                        row.update({c: float(val[j]) for c, val in fm.items()})
                        if j in surf_of:
                            row.update(surf_of[j])
                        row.update(passes_filter=bool(passes[j]), error="")
                        row.pop("max_abs_developability_error_deg", None)
                        rows[part[pos]] = row
                for pos in np.flatnonzero(~good):         # the per-design path records the error
                    rows[part[pos]] = evaluate_design(ellipses, sp[pos], opts, probe)
            except Exception:  # noqa: BLE001 - a batch that fails is evaluated design by design
                for pos, i in enumerate(part):
                    rows[i] = evaluate_design(ellipses, sp[pos], opts, probe)
            done += len(part)
            if progress is not None:
                progress(done)
    return rows


def warm_kernels() -> float:
    """Compile (or load from numba's cache) the sweep's kernels, design._lm_kernel, design._surface_kernel
    and design._mesh_kernel (the fit's point-to-tube queries), for the argument types the sweep and the
    design stage pass; returns the seconds it took.

    A fresh clone compiles them once (tens of seconds of CPU; scripts/setup.sh calls this),
    later processes load them from design/__pycache__ in well under a second.
    """
    from design import _mesh_kernel
    from design.ellipse_set import demo_forearm
    from design.optimize import DesignOptions, optimize_design
    from design.select import SurfaceProbe

    t0 = time.perf_counter()
    rings = demo_forearm().take([0, 10, 20])
    res = optimize_design(rings, DesignOptions(polygon_degree=5, max_evaluations_per_cut=2))
    z = rings.heights_mm
    pts = np.stack([np.zeros(3), np.zeros(3), np.linspace(z[0], z[-1], 5)[1:4]], axis=1)
    surface_metrics(SurfaceProbe(pts, 100), res.vertices_mm[None])
    _mesh_kernel.warm()
    return time.perf_counter() - t0
