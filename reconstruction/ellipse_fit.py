"""Geometric (orthogonal-distance) ellipse fitting of planar slices (§3.1, Eq. 3-4), batched.

Frame and units: points are 2-D ``(x, y)`` in millimetres in the slice plane
z = H of the world frame.  An ellipse is ``(cx, cy, theta, a, b)`` with

    p(phi) = C + R(theta) · (a cos phi, b sin phi),   R(theta) = [[cos, -sin], [sin, cos]]

(Eq. 4 read as "rotate the local point by theta, then translate by C",
docs/method.md §2.1).  Fitted ellipses are normalised to ``a >= b`` and
``theta in [0, pi)``, so theta is the direction of the major axis from +x.

Method (replaces the paper's phi-stepping + interior point, ~1000x faster):

* every point's exact signed orthogonal distance to the ellipse by Eberly's
  robust root finder ("Distance from a point to an ellipse", 2013), solved with
  a monotone Newton iteration vectorised over all points;
* Levenberg-Marquardt over (cx, cy, theta, a, b) on those distances, with the
  analytic Jacobian d(dist)/dp = n · d(u - q)/dp at the foot point q (the foot
  point's own motion is tangential, so it drops out: the classic Ahn et al.
  orthogonal distance fit without the nested foot-point Jacobian);
* a Cauchy loss with scale ``ROBUST_SCALE_MM`` so a few outliers do not pull;
* optional asymmetric weights (``enclose``): a point outside the ellipse counts
  ``ENCLOSE_WEIGHT`` times, so the ellipse envelopes the cloud (paper §5.2);
* start from the Halir-Flusser direct (algebraic) fit, with a circle fit as the
  fall-back for partial arcs where the direct fit is not an ellipse;
* the box bounds of Eq. 3 (C inside the points' bounding box, semi-axes up to
  sqrt(max|x|^2 + max|y|^2)) by projection.  theta is periodic: it is kept in
  [0, pi) with a >= b by re-labelling the axes after each step, which leaves
  the ellipse unchanged;
* all slices of a set are fitted together: their points are concatenated and
  every per-slice sum is one ``np.add.reduceat``, the 5x5 systems are solved as
  one stack, and slices leave the working set as they converge.  NumPy's
  per-call overhead, not arithmetic, dominates a single 1000-point slice, so
  this is what makes 45 ellipses take well under 0.3 s on one core.

All tolerances and tuning constants of the fit live in reconstruction/tolerances.py
(section "ellipse fit"; the stage's own few, e.g. the band weighting, head
reconstruction/ellipses.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reconstruction.tolerances import (
    FOOT_MAX_ITER, FOOT_REL_TOL, FOOT_AXIS_FLOOR, LM_MAX_ITER, LM_LAMBDA0, LM_LAMBDA_UP,
    LM_LAMBDA_DOWN, LM_LAMBDA_MIN, LM_LAMBDA_MAX, LM_COST_RTOL, LM_STEP_TOL_MM, ROBUST_SCALE_MM,
    START_SCALE_FACTOR, ENCLOSE_WEIGHT, OUTSIDE_TOL_MM, MIN_SEMI_AXIS_MM, BOUND_TOL_MM,
    MAX_FIT_POINTS, POLISH_MAX_POINTS, POLISH_MAX_ITER, POLISH_STEP_TOL_MM, CIRCLE_ELONGATION,
)


@dataclass(frozen=True)
class EllipseFit:
    """Result of one slice fit.  Lengths in mm, angles in rad, slice-plane (x, y) frame.

    ``center`` (2,), ``theta`` in [0, pi), ``a >= b``.  ``rms_mm``: RMS of the
    plain (unweighted) orthogonal distances of all points.  ``share_outside``:
    fraction of points with signed distance > ``OUTSIDE_TOL_MM``;
    ``max_outside_mm`` / ``p95_outside_mm``: largest and 95th-percentile distance
    of those outside points (0 when none).  ``at_bound``: names of the Eq. 3
    bounds that are active (empty when none).
    """

    center: np.ndarray
    theta: float
    a: float
    b: float
    n_points: int
    rms_mm: float
    share_outside: float
    max_outside_mm: float
    p95_outside_mm: float
    iterations: int
    converged: bool
    at_bound: tuple[str, ...]
    start: str
    work: int = 0     # point evaluations spent on this slice (to apportion a batch's runtime)

    @property
    def params(self) -> np.ndarray:
        """(5,) ``[cx, cy, theta, a, b]``."""
        return np.array([self.center[0], self.center[1], self.theta, self.a, self.b])


# --------------------------------------------------------------------------
# Exact point-to-ellipse distance
# --------------------------------------------------------------------------
def foot_points(ux: np.ndarray, uy: np.ndarray, a, b
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Signed orthogonal distance from points to an axis-aligned centred ellipse.

    ux, uy: (N,) point coordinates in the ellipse's local frame (mm); a, b > 0
    the semi-axes along local x and y (scalars, or (N,) arrays: one ellipse per
    point).  Returns ``(d, qx, qy, nx, ny)``, each (N,): the signed distance
    (mm, > 0 outside), the closest point q on the ellipse and the unit outward
    normal n there, so that ``u = q + d n``.  See :func:`_foot_ordered`.
    """
    ux, uy = np.asarray(ux, dtype=np.float64), np.asarray(uy, dtype=np.float64)
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), ux.shape)
    b = np.broadcast_to(np.asarray(b, dtype=np.float64), ux.shape)
    swap = b > a   # Eberly needs e0 >= e1: solve in swapped axes, swap back at the end
    e0, e1 = np.where(swap, b, a), np.where(swap, a, b)
    v0, v1 = np.where(swap, uy, ux), np.where(swap, ux, uy)
    d, n0, n1, _, _, x0, x1 = _foot_ordered(v0, v1, e0, e1, 1.0 / e0, 1.0 / e1)
    q0, q1 = np.copysign(x0, v0), np.copysign(x1, v1)   # back to the point's quadrant
    return d, np.where(swap, q1, q0), np.where(swap, q0, q1), np.where(swap, n1, n0), np.where(swap, n0, n1)


def _foot_ordered(v0, v1, e0, e1, inv_e0, inv_e1):
    """Eberly's point-to-ellipse distance for e0 >= e1 (all arguments (N,) or scalars, mm).

    Returns ``(d, n0, n1, m0x0, m1x1, x0, x1)``: signed distance (> 0 outside),
    the unit outward normal at the foot point in the point's quadrant, the
    products |n_i| |x_i| that the Jacobian needs (so signed foot points are
    never formed there) and the foot point |x| in the first quadrant.

    With y = |v| in the first quadrant, z = y / e, r0 = (e0/e1)^2 and
    sigma = s + 1, the foot point is x = (r0 y0 / (sigma + r0 - 1), y1 / sigma)
    where sigma > 0 is the unique root of
    F(sigma) = (r0 z0 / (sigma + r0 - 1))^2 + (z1 / sigma)^2 - 1.  F is convex
    and decreasing on sigma > 0, so Newton started left of the root climbs to it
    monotonically without overshoot; the start is the larger of Eberly's bracket
    end max(z1, r0 z0 - r0 + 1) and one Newton step from sigma = 1 (the root for
    points on the ellipse), both of which lie left of the root.  Points near the
    ellipse converge in 3 steps.  (D. Eberly, "Distance from a point to an
    ellipse, an ellipsoid, or a hyperellipsoid", 2013.)
    """
    y0 = np.abs(v0)
    y1 = np.maximum(np.abs(v1), FOOT_AXIS_FLOOR * e1)   # y1 = 0 would need Eberly's special case
    r0 = (e0 * inv_e1) ** 2
    k = r0 - 1.0
    z0 = y0 * inv_e0
    z1 = y1 * inv_e1
    p = r0 * z0
    z0s = z0 * z0
    z1s = z1 * z1
    sigma = 1.0 + (z0s + z1s - 1.0) / (2.0 * (z0s / r0 + z1s))
    sigma = np.maximum(sigma, np.maximum(z1, p - k))
    for it in range(FOOT_MAX_ITER):
        i_sk = 1.0 / (sigma + k)
        i_sg = 1.0 / sigma
        t0 = p * i_sk
        t1 = z1 * i_sg
        t0 *= t0
        t1 *= t1
        # Newton: sigma -= F / F' with F = t0 + t1 - 1, F' = -2 (t0 / (sigma + k) + t1 / sigma)
        step = (t0 + t1 - 1.0) / (2.0 * (t0 * i_sk + t1 * i_sg))
        sigma += step
        if it >= 2 and np.max(np.abs(step) * i_sg) < FOOT_REL_TOL:
            break
    x0 = (r0 * y0) / (sigma + k)
    x1 = y1 / sigma
    m0 = x0 * inv_e0 * inv_e0
    m1 = x1 * inv_e1 * inv_e1
    inv = 1.0 / np.sqrt(m0 * m0 + m1 * m1)   # no overflow risk (|m| <= 1/e1), ~10x faster than hypot
    m0 *= inv
    m1 *= inv
    d = m0 * (y0 - x0) + m1 * (y1 - x1)
    # back to the point's own quadrant (copysign keeps -0.0 on the negative side)
    return d, np.copysign(m0, v0), np.copysign(m1, v1), m0 * x0, m1 * x1, x0, x1


def signed_distances(xy: np.ndarray, params: np.ndarray) -> np.ndarray:
    """(N,) signed orthogonal distances (mm, > 0 outside) of points xy (N, 2) to ellipse params (5,)."""
    xy_t = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2).T)
    p = normalise(np.asarray(params, dtype=np.float64).reshape(1, 5))
    return _evaluate(xy_t, np.array([xy_t.shape[1]]), p)[0]


def _evaluate(xy_t: np.ndarray, counts: np.ndarray, params: np.ndarray,
              jacobian: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distances (N,) and their Jacobian (5, N) wrt [cx, cy, theta, a, b] (None if not ``jacobian``).

    xy_t: (2 or 3, N) points (x, y[, weight]) of K consecutive slices with
    ``counts`` (K,) points each; params (K, 5) with a >= b (see :func:`normalise`).
    """
    a, b = params[:, 3], params[:, 4]
    per = np.stack((params[:, 0], params[:, 1], np.cos(params[:, 2]), np.sin(params[:, 2]), a, b,
                    1.0 / a, 1.0 / b))
    # per-slice constants to per-point rows: repeat of contiguous runs is ~10x faster than a gather
    cx, cy, c, s, a, b, ia, ib = np.repeat(per, counts, axis=1)
    dx = xy_t[0] - cx
    dy = xy_t[1] - cy
    ux = c * dx + s * dy   # u = R^T (x - C)
    uy = c * dy - s * dx
    d, nx, ny, nqx, nqy, _, _ = _foot_ordered(ux, uy, a, b, ia, ib)
    if not jacobian:
        return d, None
    jac = np.empty((5, len(d)))
    # d = n · (u - q(t)) with t held fixed (envelope theorem); du/dC = -R^T, du/dtheta = (u_y, -u_x)
    jac[0] = s * ny - c * nx
    jac[1] = -(s * nx + c * ny)
    jac[2] = nx * uy - ny * ux
    jac[3] = -nqx * ia   # dq/da = (cos t, 0): n_x q_x / a
    jac[4] = -nqy * ib   # dq/db = (0, sin t): n_y q_y / b
    return d, jac


# --------------------------------------------------------------------------
# Starting guesses, batched over slices through the points' moments
# --------------------------------------------------------------------------
# monomials x^i y^j (i + j <= 4) of the normalised points, in MOMENT order
MOMENT = {"x2": 0, "xy": 1, "y2": 2, "x3": 3, "x2y": 4, "xy2": 5, "y3": 6,
          "x4": 7, "x3y": 8, "x2y2": 9, "xy3": 10, "y4": 11, "n": 12}


def _starts(counts: np.ndarray) -> np.ndarray:
    """(K,) offset of each slice's first point in the concatenation."""
    return np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.intp)


def _moments(pts: np.ndarray, starts: np.ndarray, counts: np.ndarray):
    """Per-slice weighted mean (2, K), scale (K,) and moments (13, K) of the centred, scaled points.

    pts: (3, N) x, y, weight.  Centring and scaling each slice to unit RMS
    radius keeps the scatter matrices of the direct fit well conditioned
    (Halir & Flusser's advice).
    """
    wt = pts[2]
    total = np.add.reduceat(wt, starts)
    mean = np.add.reduceat(pts[:2] * wt, starts, axis=1) / total
    x = pts[0] - np.repeat(mean[0], counts)
    y = pts[1] - np.repeat(mean[1], counts)
    scale = np.sqrt(np.add.reduceat((x * x + y * y) * wt, starts) / total)
    inv = 1.0 / np.where(scale > 0, scale, 1.0)
    x *= np.repeat(inv, counts)
    y *= np.repeat(inv, counts)
    x2, xy, y2 = x * x, x * y, y * y
    mono = np.stack((x2, xy, y2, x2 * x, x2 * y, xy * y, y2 * y, x2 * x2, x2 * xy, x2 * y2, xy * y2, y2 * y2,
                     np.ones_like(x))) * wt
    return mean, scale, np.add.reduceat(mono, starts, axis=1)


def _direct_starts(mean, scale, m) -> tuple[np.ndarray, np.ndarray]:
    """Halir-Flusser direct ellipse fits from moments: params (K, 5) and valid (K,).

    Invalid where the best conic is not a real ellipse (short noisy arcs) or the
    scatter matrices are singular (collinear points).
    """
    g = {k: m[i] for k, i in MOMENT.items()}
    zero = np.zeros_like(g["n"])  # first moments of centred points
    s1 = np.stack([np.stack([g["x4"], g["x3y"], g["x2y2"]], -1), np.stack([g["x3y"], g["x2y2"], g["xy3"]], -1),
                   np.stack([g["x2y2"], g["xy3"], g["y4"]], -1)], -2)
    s2 = np.stack([np.stack([g["x3"], g["x2y"], g["x2"]], -1), np.stack([g["x2y"], g["xy2"], g["xy"]], -1),
                   np.stack([g["xy2"], g["y3"], g["y2"]], -1)], -2)
    s3 = np.stack([np.stack([g["x2"], g["xy"], zero], -1), np.stack([g["xy"], g["y2"], zero], -1),
                   np.stack([zero, zero, g["n"]], -1)], -2)
    det = np.linalg.det(s3)
    ok = np.isfinite(det) & (np.abs(det) > 1e-12 * g["n"] ** 3)
    a1, t, ok = direct_conics(s1, s2, s3, ok)
    conic = np.concatenate((a1, np.einsum("kij,kj->ki", t, a1)), axis=1)
    params, valid = conic_to_params(conic)
    params[:, :2] = params[:, :2] * scale[:, None] + mean.T
    params[:, 3:] *= scale[:, None]
    return params, ok & valid


def direct_conics(s1: np.ndarray, s2: np.ndarray, s3: np.ndarray, ok: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Halir-Flusser direct ellipse fit (1998) from its scatter blocks: a1 (K, 3), t (K, 3, 3), ok (K,).

    With the design rows (x^2, xy, y^2 | x, y, 1) of K point sets, s1 (K, 3, 3) is the quadratic
    block, s2 (K, 3, 3) the quadratic-by-linear block and s3 (K, 3, 3) the linear block of the
    scatter matrix.  ``ok`` (K,): sets to solve (the others get an identity s3 and come back not
    ok).  The conic [A, B, C, D, E, F] (see :func:`conic_to_params`) is ``a1`` = [A, B, C] with
    [D, E, F] = t a1; the callers form that product themselves (a batched einsum here, one
    matrix-vector product in reconstruction.landmarks: the two round differently in the last bit).
    ok where a real eigenvector with 4AC - B^2 > 0 exists.  Raises numpy.linalg.LinAlgError
    where an ok s3 is singular.
    """
    s3 = np.where(ok[:, None, None], s3, np.eye(3))
    t = -np.linalg.solve(s3, np.swapaxes(s2, 1, 2))            # (K, 3, 3)
    mm = s1 + s2 @ t
    mm = np.stack((mm[:, 2] / 2.0, -mm[:, 1], mm[:, 0] / 2.0), axis=1)   # C1^-1 M
    ok = ok & np.all(np.isfinite(mm), axis=(1, 2))
    mm = np.where(ok[:, None, None], mm, np.eye(3))
    w, v = np.linalg.eig(mm)
    v_re = np.real(v)
    cond = 4.0 * v_re[:, 0, :] * v_re[:, 2, :] - v_re[:, 1, :] ** 2     # (K, 3) per eigenvector
    good = (cond > 0.0) & (np.abs(np.imag(w)) <= 1e-9 * (1.0 + np.abs(np.real(w))))
    ok &= good.any(axis=1)
    a1 = np.take_along_axis(v_re, np.argmax(good, axis=1)[:, None, None], axis=2)[:, :, 0]   # (K, 3)
    return a1, t, ok


def conic_to_params(conic: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Conics (K, 6) [A, B, C, D, E, F] of A x^2 + B xy + C y^2 + D x + E y + F = 0 -> params (K, 5), valid (K,).

    Valid where the conic is a real ellipse; params are then [cx, cy, theta, a, b]
    with a >= b and theta in [0, pi) the major-axis direction.
    """
    conic = np.where((conic[:, 0] + conic[:, 2] < 0)[:, None], -conic, conic)   # A + C > 0
    A, B, C, D, E, F = conic.T
    den = 4.0 * A * C - B * B
    with np.errstate(divide="ignore", invalid="ignore"):
        cx = (B * E - 2.0 * C * D) / den
        cy = (B * D - 2.0 * A * E) / den
        f0 = F + 0.5 * (D * cx + E * cy)
        half = np.hypot(0.5 * (A - C), 0.5 * B)
        lam_small, lam_big = 0.5 * (A + C) - half, 0.5 * (A + C) + half
        a = np.sqrt(-f0 / lam_small)
        b = np.sqrt(-f0 / lam_big)
    theta = np.mod(0.5 * np.arctan2(B, A - C) + 0.5 * np.pi, np.pi)   # direction of the smaller eigenvalue
    params = np.column_stack((cx, cy, theta, a, b))
    valid = (den > 0) & (lam_small > 0) & (f0 < 0) & np.all(np.isfinite(params), axis=1)
    return np.where(valid[:, None], params, 0.0), valid


def _circle_starts(mean, scale, m) -> np.ndarray:
    """Kasa algebraic circle fits from moments, elongated along the principal axis: params (K, 5).

    Always defined: the fall-back where the direct fit gives no ellipse.
    """
    g = {k: m[i] for k, i in MOMENT.items()}
    # minimise sum (x^2 + y^2 + D x + E y + F)^2 over centred points: first moments vanish
    det = g["x2"] * g["y2"] - g["xy"] ** 2
    rx, ry = -(g["x3"] + g["xy2"]), -(g["x2y"] + g["y3"])
    with np.errstate(divide="ignore", invalid="ignore"):
        dd = np.where(det > 0, (rx * g["y2"] - ry * g["xy"]) / det, 0.0)
        ee = np.where(det > 0, (ry * g["x2"] - rx * g["xy"]) / det, 0.0)
    ff = -(g["x2"] + g["y2"]) / g["n"]
    cx, cy = -dd / 2.0, -ee / 2.0
    r = np.sqrt(np.maximum(cx * cx + cy * cy - ff, 1e-12))
    theta = np.mod(0.5 * np.arctan2(2.0 * g["xy"], g["x2"] - g["y2"]), np.pi)
    return np.column_stack((cx * scale + mean[0], cy * scale + mean[1], theta,
                            (1.0 + CIRCLE_ELONGATION) * r * scale, (1.0 - CIRCLE_ELONGATION) * r * scale))


# --------------------------------------------------------------------------
# Levenberg-Marquardt on orthogonal distances, batched over slices
# --------------------------------------------------------------------------
def eq3_bounds(xy_t: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds of Eq. 3 for [cx, cy, theta, a, b] of K concatenated slices xy_t (2, N): lo, hi (K, 5).

    C inside each slice's bounding box; MIN_SEMI_AXIS_MM <= a, b <= sqrt(max|x|^2 + max|y|^2)
    (as printed, in world coordinates); theta unbounded here (periodic, kept in [0, pi)).
    """
    starts = _starts(counts)
    lo_xy = np.minimum.reduceat(xy_t, starts, axis=1)
    hi_xy = np.maximum.reduceat(xy_t, starts, axis=1)
    ab_max = np.hypot(np.maximum(-lo_xy[0], hi_xy[0]), np.maximum(-lo_xy[1], hi_xy[1]))   # max |x|, max |y|
    one = np.ones(len(counts))
    lo = np.column_stack((lo_xy[0], lo_xy[1], -np.inf * one, MIN_SEMI_AXIS_MM * one, MIN_SEMI_AXIS_MM * one))
    hi = np.column_stack((hi_xy[0], hi_xy[1], np.inf * one, ab_max, ab_max))
    return lo, hi


def normalise(params: np.ndarray) -> np.ndarray:
    """Canonical form of [cx, cy, theta, a, b] ((5,) or (K, 5)): a >= b and theta in [0, pi)."""
    p = np.array(params, dtype=np.float64)
    q = p.reshape(-1, 5)
    swap = q[:, 4] > q[:, 3]
    q[swap, 3], q[swap, 4] = q[swap, 4], q[swap, 3].copy()
    q[swap, 2] += np.pi / 2.0
    q[:, 2] = np.mod(q[:, 2], np.pi)
    q[q[:, 2] >= np.pi, 2] = 0.0  # mod can round up to pi
    return q.reshape(p.shape)


def _robust(d: np.ndarray, wt: np.ndarray, counts: np.ndarray, starts: np.ndarray, scale: np.ndarray,
            enclose: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per-slice Cauchy cost (K,) 0.5 sum W f^2 log(1 + (d/f)^2) and per-point IRLS weights (N,).

    d: (N,) signed distances (mm); wt: (N,) the points' own weights; f = scale
    (K,) mm of each point's slice.  W = wt, times ENCLOSE_WEIGHT^2 for points
    outside when ``enclose`` (a residual times
    ENCLOSE_WEIGHT in the least-squares regime), else 1.  The weight multiplies
    the loss rather than the residual inside it so that the outlier scale stays
    f in mm on both sides.  Cauchy rather than soft-L1: it redescends, so a few
    far outliers pull nothing (tests: 2-15 % outliers on 60 % arcs).
    """
    f = scale[0] if np.all(scale == scale[0]) else np.repeat(scale, counts)
    z = (d / f) ** 2
    w = 1.0 / (1.0 + z)
    lg = np.log(w)   # = -log(1 + z); log1p is twice as slow and its extra digits are far below 1e-6 mm
    lg *= -wt
    w *= wt
    if enclose:
        big = 1.0 + (ENCLOSE_WEIGHT ** 2 - 1.0) * (d > 0.0)   # arithmetic on the mask: faster than where
        lg *= big
        w *= big
    return 0.5 * scale * scale * np.add.reduceat(lg, starts), w


def _damped_steps(jac, w, d, starts, counts, lam) -> np.ndarray:
    """LM steps (K, 5): (H + lam diag(H)) step = -g per slice, H = J^T W J, g = J^T W d."""
    jw = jac * w
    K = len(starts)
    hess, g = np.empty((K, 5, 5)), np.empty((K, 5))
    for k in range(K):   # one small BLAS product per slice beats 15 reduceat rows of products
        sl = slice(starts[k], starts[k] + counts[k])
        hess[k] = jw[:, sl] @ jac[:, sl].T
        g[k] = jw[:, sl] @ d[sl]
    diag = np.einsum("kii->ki", hess)
    damp = diag + 1e-9 * diag.max(axis=1, keepdims=True)   # keeps theta damped for near-circles
    a = hess + (lam[:, None] * damp)[:, :, None] * np.eye(5)
    try:
        return np.linalg.solve(a, -g[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return np.einsum("kij,kj->ki", np.linalg.pinv(a), -g)


def _lm(xy_t: np.ndarray, counts: np.ndarray, p0: np.ndarray, lo: np.ndarray, hi: np.ndarray,
        enclose: bool, max_iter: int, graduated: bool, step_tol: float = LM_STEP_TOL_MM):
    """Projected LM with IRLS Cauchy weights for K slices at once.

    xy_t (3, N) concatenated points (x, y, weight) of slices with ``counts`` (K,) points each;
    p0, lo, hi (K, 5); a slice has converged when a step moves it less than
    ``step_tol`` mm (theta counted as theta * a).  Returns params (K, 5), robust cost (K,), signed distances
    (N,) at params, iterations (K,), converged (K,), point evaluations (K,).

    Marquardt's scale-invariant damping diag(J^T W J); a step leaving the Eq. 3
    box is projected back onto it.  The Cauchy loss is not convex: from a poor
    start (``graduated`` and START_SCALE_FACTOR x median |d| above
    ROBUST_SCALE_MM) it could lock onto part of the points, so such a slice first
    runs with that wider scale (graduated non-convexity), then with ROBUST_SCALE_MM.
    Converged slices leave the working set, so a slow one does not keep the
    others' points busy.
    """
    K = len(counts)
    p_out, cost_out = normalise(np.clip(p0, lo, hi)), np.zeros(K)
    iters_out, conv_out, work_out = np.zeros(K, np.intp), np.zeros(K, bool), np.zeros(K, np.intp)
    d_out = np.empty(xy_t.shape[1])
    ids, pidx = np.arange(K), np.arange(xy_t.shape[1])            # working set -> slices, points
    starts = _starts(counts)
    x, cnt, p = xy_t, counts.copy(), p_out.copy()
    lo_w, hi_w = lo, hi
    d, jac = _evaluate(x, cnt, p)
    scale = np.full(K, ROBUST_SCALE_MM)
    if graduated:
        med = np.array([np.median(np.abs(d[s:s + n])) for s, n in zip(starts, cnt)])
        scale = np.maximum(scale, START_SCALE_FACTOR * med)
    final = scale <= ROBUST_SCALE_MM
    cost, w = _robust(d, x[2], cnt, starts, scale, enclose)
    lam = np.full(K, LM_LAMBDA0)
    it = np.zeros(K, np.intp)
    while True:
        step = _damped_steps(jac, w, d, starts, cnt, lam)
        p_t = normalise(np.clip(p + step, lo_w, hi_w))
        ok_p = np.all(np.isfinite(p_t), axis=1)
        p_t = np.where(ok_p[:, None], p_t, p)
        d_t, jac_t = _evaluate(x, cnt, p_t)
        cost_t, w_t = _robust(d_t, x[2], cnt, starts, scale, enclose)
        ok = ok_p & np.isfinite(cost_t) & (cost_t <= cost)
        dp = np.abs(p_t - p)
        dth = np.abs(np.mod(p_t[:, 2] - p[:, 2] + np.pi / 2, np.pi) - np.pi / 2)
        moved = np.maximum(dp[:, [0, 1, 3, 4]].max(axis=1), dth * p_t[:, 3])
        decrease = cost - cost_t
        # take the trial state, then restore the (usually few) slices whose step was rejected
        for k in np.flatnonzero(~ok):
            sl = slice(starts[k], starts[k] + cnt[k])
            d_t[sl], jac_t[:, sl], w_t[sl] = d[sl], jac[:, sl], w[sl]
        d, jac, w = d_t, jac_t, w_t
        p = np.where(ok[:, None], p_t, p)
        cost = np.where(ok, cost_t, cost)
        it += 1
        lam = np.where(ok, np.maximum(lam * LM_LAMBDA_DOWN, LM_LAMBDA_MIN), lam * LM_LAMBDA_UP)
        # no descent left (lam huge) is a minimum to working precision
        stop = (ok & ((moved < step_tol) | (decrease <= LM_COST_RTOL * cost))) | (~ok & (lam > LM_LAMBDA_MAX))
        nxt = stop & ~final
        if nxt.any():   # the wide first pass has converged: go on with the final scale
            scale = np.where(nxt, ROBUST_SCALE_MM, scale)
            final = final | nxt
            lam = np.where(nxt, LM_LAMBDA0, lam)
            cost, w = _robust(d, x[2], cnt, starts, scale, enclose)
            stop = stop & ~nxt
        fin = stop | (it >= max_iter)
        if not fin.any():
            continue
        g = ids[fin]
        p_out[g], cost_out[g], iters_out[g], conv_out[g] = p[fin], cost[fin], it[fin], stop[fin]
        work_out[g] = 2 * it[fin] * cnt[fin]
        pts = np.repeat(fin, cnt)
        d_out[pidx[pts]] = d[pts]
        keep = ~fin
        if not keep.any():
            return p_out, cost_out, d_out, iters_out, conv_out, work_out
        pts = ~pts
        x, d, jac, w, pidx = x[:, pts], d[pts], jac[:, pts], w[pts], pidx[pts]
        ids, cnt, p, lo_w, hi_w = ids[keep], cnt[keep], p[keep], lo_w[keep], hi_w[keep]
        cost, scale, final, lam, it = cost[keep], scale[keep], final[keep], lam[keep], it[keep]
        starts = _starts(cnt)


def _active_bounds(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[str, ...]:
    """Names of the Eq. 3 bounds that p (5,) touches (a and b share one box, so labels survive a swap)."""
    names = ("cx", "cy", "theta", "a", "b")
    out = []
    for i in (0, 1, 3, 4):
        if p[i] - lo[i] <= BOUND_TOL_MM:
            out.append(f"{names[i]}_min")
        if hi[i] - p[i] <= BOUND_TOL_MM:
            out.append(f"{names[i]}_max")
    return tuple(out)


def _subset(n: int, limit: int) -> np.ndarray:
    """Deterministic evenly strided subset of ``limit`` of ``n`` indices (all when n <= limit)."""
    if n <= limit:
        return np.arange(n)
    return np.linspace(0, n - 1, limit).round().astype(np.intp)


def _concat(slices: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Slices (n_k, c) -> one (c, N) C-contiguous array and counts (K,)."""
    counts = np.array([len(s) for s in slices], dtype=np.intp)
    return np.ascontiguousarray(np.concatenate(slices).T), counts


def fit_ellipses(slices: list[np.ndarray], enclose: bool = False,
                 weights: list[np.ndarray] | None = None) -> list[EllipseFit]:
    """Orthogonal-distance ellipse fits (Eq. 3, with the paper's box bounds) of several slices at once.

    slices: list of K arrays (n_k, 2), mm (world x, y of each slice), n_k >= 5.
    weights: optional list of K arrays (n_k,) >= 0, each point's weight in the
    cost (e.g. from its height in the band); None: all 1.  ``enclose``: weight
    outside points ENCLOSE_WEIGHT times more (paper §5.2).  Deterministic; each
    slice's result is the same as fitting it alone.

    Each slice starts from its direct fit; slices where that is no ellipse, or
    whose fit does not converge inside the bounds, also start from a circle, and
    the lower cost wins.  The fit runs on an evenly strided subset of at most
    MAX_FIT_POINTS points, then takes up to POLISH_MAX_ITER steps on at most
    POLISH_MAX_POINTS; RMS and outside statistics use all points (unweighted).
    Raises ValueError for a slice with fewer than 5 points, non-finite
    coordinates or bad weights.
    """
    slices = [np.asarray(s, dtype=np.float64).reshape(-1, 2) for s in slices]
    if weights is None:
        weights = [np.ones(len(s)) for s in slices]
    weights = [np.asarray(w, dtype=np.float64).reshape(-1) for w in weights]
    if len(weights) != len(slices):
        raise ValueError(f"{len(weights)} weight arrays for {len(slices)} slices")
    for k, (s, w) in enumerate(zip(slices, weights)):
        if len(s) < 5:
            raise ValueError(f"slice {k}: {len(s)} points; an ellipse needs at least 5")
        if not np.all(np.isfinite(s)):
            raise ValueError(f"slice {k}: non-finite point coordinates")
        if len(w) != len(s) or not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
            raise ValueError(f"slice {k}: weights must be {len(s)} finite values >= 0, not all 0")
    if not slices:
        return []
    pts = [np.column_stack((s, w)) for s, w in zip(slices, weights)]
    full_t, counts = _concat(slices)
    lo, hi = eq3_bounds(full_t, counts)
    sub = [q[_subset(len(q), MAX_FIT_POINTS)] for q in pts]
    sub_t, sub_counts = _concat(sub)
    mean, scale, mom = _moments(sub_t, _starts(sub_counts), sub_counts)

    p_direct, valid = _direct_starts(mean, scale, mom)
    K = len(slices)
    p, cost = np.zeros((K, 5)), np.full(K, np.inf)
    iters, conv, work = np.zeros(K, np.intp), np.zeros(K, bool), np.zeros(K, np.intp)
    start = np.array(["circle"] * K, dtype=object)
    if valid.any():
        idx = np.flatnonzero(valid)
        xs, cs = _concat([sub[i] for i in idx])
        p[idx], cost[idx], _, iters[idx], conv[idx], work[idx] = _lm(xs, cs, p_direct[idx], lo[idx], hi[idx],
                                                                     enclose, LM_MAX_ITER, True)
        start[idx] = "direct"
    retry = np.array([not (valid[k] and conv[k] and not _active_bounds(p[k], lo[k], hi[k])) for k in range(K)])
    if retry.any():
        idx = np.flatnonzero(retry)
        p_circle = _circle_starts(mean[:, idx], scale[idx], mom[:, idx])
        xs, cs = _concat([sub[i] for i in idx])
        pc, cc, _, ic, vc, wc = _lm(xs, cs, p_circle, lo[idx], hi[idx], enclose, LM_MAX_ITER, True)
        better = cc < cost[idx]
        for j, k in enumerate(idx):
            work[k] += wc[j]
            if better[j]:
                p[k], cost[k], iters[k], conv[k], start[k] = pc[j], cc[j], iters[k] + ic[j], vc[j], "circle"
            else:
                iters[k] += ic[j]
    # a few steps on (nearly) all points recover the statistical efficiency of the full slice
    polish = [q[_subset(len(q), POLISH_MAX_POINTS)] for q in pts]
    pol_t, pol_counts = _concat(polish)
    p, _, d, ip, _, wp = _lm(pol_t, pol_counts, p, lo, hi, enclose, POLISH_MAX_ITER, False, POLISH_STEP_TOL_MM)
    if np.any(pol_counts < counts):   # statistics over every point of the slice
        d = _evaluate(full_t, counts, p, jacobian=False)[0]
        wp = wp + counts
    return _summarise(d, counts, p, lo, hi, iters + ip, conv, start, work + wp)


def fit_ellipse(xy: np.ndarray, enclose: bool = False) -> EllipseFit:
    """Orthogonal-distance fit of one slice xy (N, 2) mm: :func:`fit_ellipses` of a single slice."""
    return fit_ellipses([xy], enclose)[0]


def _percentile95(v: np.ndarray) -> float:
    """95th percentile with linear interpolation (NumPy's default), without np.percentile's overhead."""
    if len(v) == 0:
        return 0.0
    v = np.sort(v)
    pos = 0.95 * (len(v) - 1)
    i = int(pos)
    return float(v[i] + (pos - i) * (v[min(i + 1, len(v) - 1)] - v[i]))


def _summarise(d, counts, p, lo, hi, iters, conv, start, work) -> list[EllipseFit]:
    """EllipseFits from final params p (K, 5) and the signed distances d (N,) of all points."""
    starts = _starts(counts)
    outside = d > OUTSIDE_TOL_MM
    rms = np.sqrt(np.add.reduceat(d * d, starts) / counts)
    n_out = np.add.reduceat(outside.astype(np.intp), starts)
    d_max = np.maximum.reduceat(np.where(outside, d, 0.0), starts)
    fits = []
    for k, (s0, n) in enumerate(zip(starts, counts)):
        seg = d[s0:s0 + n]
        fits.append(EllipseFit(center=p[k, :2].copy(), theta=float(p[k, 2]), a=float(p[k, 3]), b=float(p[k, 4]),
                               n_points=int(n), rms_mm=float(rms[k]), share_outside=float(n_out[k] / n),
                               max_outside_mm=float(d_max[k]),
                               p95_outside_mm=_percentile95(seg[seg > OUTSIDE_TOL_MM]) if n_out[k] else 0.0,
                               iterations=int(iters[k]), converged=bool(conv[k]),
                               at_bound=_active_bounds(p[k], lo[k], hi[k]), start=str(start[k]), work=int(work[k])))
    return fits
