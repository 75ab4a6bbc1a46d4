"""Eq. 10: tangent angles phi_{c,i} of every ring, optimised together.

The paper solves min sum_c (area(polygon_c) - area(e_c))^2 subject to
w1 max(0, tol_L - L_{c,i}) = 0 and w2 max(0, |2 pi - sum_k alpha_{c,i,k}| - tol_F) = 0
with MATLAB's interior point and numerical gradients (mean 34.9 s a design).
Here the same problem is a penalised least-squares problem in phi (ζ n unknowns):

    f = 1/2 sum_c r_A,c^2 + 1/2 (P w1)^2 sum max(0, tol_L - L_{c,i})^2          [mm]   Eq. 10c
                          + 1/2 (P w2)^2 sum max(0, |360 - sum_k alpha| - tol_F)^2  [deg]  Eq. 10d

with r_A,c = area excess / area of ellipse c (Eq. 10a, made scale-free) and
P = design.tolerances.PENALTY.  It is minimised by a Levenberg-Marquardt
method whose local model keeps the hinges exact on the linearised lengths and
angle sums (solved by a few semi-smooth Newton steps, Cholesky each), with the
analytic Jacobian and the exact Hessian of the area term, vectorised over all
rings and vertices.  Every iterate keeps each polygon around its ellipse
(gaps in [GAP_MIN, pi - GAP_MARGIN], Eq. 10b as read in docs/method.md §2.3): the
local model carries those bounds as stiff hinges, so a step slides along a
bound where the optimum lies on it (two tangent points merging), and a step
that would still leave the set is refused and the damping raised.

optimize_design runs this method compiled (design._lm_kernel, through
design.optimize_batch) on a batch of one, so a design solved in any batch of
the sweep has its exact numbers; the classes below are the NumPy
implementation, kept as the reference (optimize_design_reference) that the
compiled one is checked and timed against.

The initial guess is the minimum-area polygon of every ellipse (evenly spaced
eccentric angles), each ring turned so that its vertices sit, in world polar
angle, half a step after the ring below: the Yoshimura stagger.  The metrics
are the paper's (docs/method.md §2.3), computed independently of the solver from
design.yoshimura.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, fields
from functools import lru_cache

import numpy as np

from design.tolerances import (GAP_MARGIN_RAD, GAP_MIN_RAD, GAP_MODEL_MARGIN_RAD, GAP_MODEL_MIN_RAD, GAP_MODEL_WEIGHT,
                               GAP_REACH_RAD, LENGTH_REACH, LM_LAMBDA0, LM_LAMBDA_MAX, LM_STALL_FACTOR, MAX_INNER,
                               PENALTY, SIN_MIN, SOLVER_FTOL, SOLVER_GTOL, SOLVER_XTOL_RAD, START_AGAIN_DEG,
                               START_AGAIN_MM)
from design import yoshimura as yo
from design.problem_index import PHASE_SAMPLES, problem_index
from pipeline.errors import InputError

RAD2DEG = 180.0 / math.pi


def _design_defaults() -> dict:
    from pipeline.config import section_defaults

    return section_defaults("design")


_DEFAULTS = _design_defaults()      # the config schema's design section: its defaults are the optimiser's


@lru_cache(maxsize=4096)
def _check_design_values(prefix: str, values: tuple) -> None:
    """InputError unless the (name, type name, value) triples pass the schema's design section."""
    from pipeline.config import validate_section

    validate_section(prefix, {k: list(v) if isinstance(v, tuple) else v for k, _, v in values})


@dataclass(frozen=True)
class DesignOptions:
    """Parameters of one optimisation (config section ``design``, less the cut heights).

    polygon_degree n >= 3; weights (w1, w2) >= 0 scale the length and
    developability violations (w1 per mm, w2 per degree, so (1, 1) weighs 1 mm
    like 1 deg); tol_length_mm: shortest allowed polygon side; tol_developability_deg:
    allowed |360 deg - sum of sector angles|; max_evaluations_per_cut: the
    evaluation budget of one start is this times ζ (the paper's 300 ζ);
    starts: at most this many initial guesses (ring 0 turned by k/starts of a
    step); another is tried only while the best result still exceeds a
    tolerance by more than START_AGAIN_* (design/tolerances.py), and the lowest
    cost wins.  One start takes about 20 ms; on 120 designs of the bundled arm's
    grid, 1 start put 112 within the paper's filter, up to 4 starts 119.
    """

    polygon_degree: int = _DEFAULTS["polygon_degree"]
    weights: tuple[float, float] = tuple(float(w) for w in _DEFAULTS["weights"])
    tol_length_mm: float = float(_DEFAULTS["tol_length_mm"])
    tol_developability_deg: float = float(_DEFAULTS["tol_developability_deg"])
    max_evaluations_per_cut: int = _DEFAULTS["max_evaluations_per_cut"]
    starts: int = _DEFAULTS["starts"]

    def __post_init__(self):
        object.__setattr__(self, "weights", tuple(self.weights) if np.ndim(self.weights) else self.weights)
        self.validate()

    def validate(self, prefix: str = "design") -> None:
        """InputError naming the config key for any value the schema's design section refuses."""
        # with each value's type: 5.0 == 5 would otherwise hit the cache of a valid integer
        values = tuple((f.name, type(getattr(self, f.name)).__name__, getattr(self, f.name)) for f in fields(self))
        try:
            _check_design_values(prefix, values)      # cached: the sweep builds one per design
        except TypeError:                             # an unhashable (so invalid) value
            _check_design_values.__wrapped__(prefix, values)

    @classmethod
    def from_dict(cls, d: dict, prefix: str = "design") -> "DesignOptions":
        """From a dict of this dataclass's keys; unknown keys raise InputError."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError(f"{prefix}.{unknown[0]}: unknown key {', '.join(map(repr, unknown))}; accepted keys: "
                             f"{', '.join(sorted(known))}")
        return cls(**d)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["weights"] = [float(x) for x in self.weights]
        return out


@dataclass
class DesignResult:
    """Outcome of :func:`optimize_design`.

    phi_rad (ζ, n) tangent eccentric angles, increasing per ring (phi_{c,0} in [0, 2 pi));
    vertices_mm (ζ, n, 3) polygon vertices P_{c,i}, world frame; metrics: see
    :func:`evaluate_metrics` plus objective, converged, n_evaluations, runtime_s.
    """

    phi_rad: np.ndarray
    vertices_mm: np.ndarray
    metrics: dict
    options: DesignOptions
    heights_mm: np.ndarray


OPTIMISER_FACTS = ("objective", "converged", "n_evaluations", "n_starts")   # what a solution carries besides phi


def result_from_solution(phi_rad, rings, opts: DesignOptions, facts: dict) -> DesignResult:
    """The DesignResult of an optimisation done before (the sweep's, carried in selected.json):
    phi_rad (ζ, n) and the optimiser's OPTIMISER_FACTS; vertices and metrics are recomputed from
    phi exactly as :func:`optimize_design` computes them, runtime_s is 0 (nothing was optimised)."""
    phi = np.asarray(phi_rad, dtype=np.float64).reshape(len(rings), int(opts.polygon_degree))
    metrics = evaluate_metrics(phi, rings, opts)
    metrics.update(objective=float(facts["objective"]), converged=bool(facts["converged"]),
                   n_evaluations=int(facts["n_evaluations"]), n_starts=int(facts["n_starts"]), runtime_s=0.0)
    return DesignResult(phi_rad=phi, vertices_mm=yo.polygon_vertices(phi, rings), metrics=metrics,
                        options=opts, heights_mm=np.asarray(rings.heights_mm, dtype=np.float64).copy())


def validate_rings(rings, prefix: str = "design") -> None:
    """InputError for fewer than two cuts, heights not increasing, or degenerate ellipses."""
    h = rings.heights_mm
    if len(h) < 2:
        raise InputError(f"{prefix}.heights_mm: {len(h)} cut(s); expected at least 2 ellipses to span a band")
    if np.any(np.diff(h) <= 0):
        raise InputError(f"{prefix}.heights_mm: {[float(x) for x in h]} is not strictly increasing; "
                         "expected cut heights from bottom to top")
    if not (np.all(np.isfinite(rings.a_mm)) and np.all(rings.a_mm > 0) and np.all(np.isfinite(rings.b_mm))
            and np.all(rings.b_mm > 0) and np.all(np.isfinite(rings.center_mm)) and np.all(np.isfinite(rings.theta_rad))):
        raise InputError(f"{rings.source}: an ellipse at heights {[float(x) for x in h]} has non-finite values "
                         "or semi-axes <= 0; expected fitted ellipses")


# -- the penalised problem --------------------------------------------------------
class _Problem:
    """Penalised Eq. 10 for one ring set: values, analytic first derivatives, cost.

    Unknowns x = phi.ravel() (N = ζ n,) rad, vertex u = c n + i.  Quantities:
    relative area excess r_A (ζ,), sides L (N,) mm, developability error
    d = 360 - sum alpha (n(ζ-2),) deg.  Cost

        f = 1/2 |r_A|^2 + 1/2 wL^2 sum max(0, tol_L - L)^2 + 1/2 wD^2 sum max(0, |d| - tol_F)^2,

    wL = penalty w1, wD = penalty w2.  Arrays are kept per coordinate (x, y
    separately) because NumPy's per-call overhead, not arithmetic, dominates at
    these sizes (N <= 56).
    """

    def __init__(self, rings, opts: DesignOptions, penalty: float = PENALTY):
        self.zeta, self.n = zeta, n = len(rings), int(opts.polygon_degree)
        self.N = zeta * n
        self.__dict__.update(problem_index(zeta, n).__dict__)      # index arrays shared by all designs of (ζ, n)
        rep = lambda v: np.repeat(np.asarray(v, dtype=np.float64), n)  # noqa: E731
        self.a, self.b = rep(rings.a_mm), rep(rings.b_mm)
        self.ct, self.st = rep(np.cos(rings.theta_rad)), rep(np.sin(rings.theta_rad))
        self.cx, self.cy = rep(rings.center_mm[:, 0]), rep(rings.center_mm[:, 1])
        cz = rep(rings.center_mm[:, 2])
        self.wL = penalty * float(opts.weights[0])
        self.wD = penalty * float(opts.weights[1])
        self.tol_len = float(opts.tol_length_mm)
        self.tol_dev = float(opts.tol_developability_deg)
        self.e1z, self.e2z = cz[self.cp] - cz[self.cv], cz[self.cq] - cz[self.cv]   # rings are planar
        self._six = np.empty((len(self.cv), 6))
        self._last = None
        self.rows_l = np.zeros(0, dtype=np.int64)

    def values(self, x: np.ndarray):
        """(r_A (ζ,), L (N,) mm, d (n_inner,) deg) at x; keeps intermediates for derivatives()."""
        h = 0.5 * (x[self.nxt] - x + self.wrap)
        self.gap = 2.0 * h
        m = x + h
        sec = 1.0 / np.cos(h)
        th = np.tan(h)
        cm, sm = np.cos(m), np.sin(m)
        lx, ly = self.a * cm * sec, self.b * sm * sec                 # P' (Eq. 6)
        px = self.ct * lx - self.st * ly + self.cx                    # P (Eq. 8)
        py = self.st * lx + self.ct * ly + self.cy
        r_area = th.reshape(self.zeta, self.n).sum(axis=1) * (1.0 / np.pi) - 1.0
        ex, ey = px[self.nxt] - px, py[self.nxt] - py
        L = np.sqrt(ex * ex + ey * ey)
        pxv, pyv = px[self.cv], py[self.cv]
        e1x, e1y, e2x, e2y = px[self.cp] - pxv, py[self.cp] - pyv, px[self.cq] - pxv, py[self.cq] - pyv
        e1z, e2z = self.e1z, self.e2z
        crx, cry, crz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        sn = np.sqrt(crx * crx + cry * cry + crz * crz)
        cs = e1x * e2x + e1y * e2y + e1z * e2z
        S = np.bincount(self.crow, np.arctan2(sn, cs), minlength=self.n_inner)
        d = (2.0 * np.pi - S) * RAD2DEG
        self._last = (lx, ly, sm, cm, sec, th, r_area, ex, ey, L, e1x, e1y, e2x, e2y, sn, cs)
        return r_area, L, d

    def cost(self, vals) -> float:
        r_area, L, d = vals
        vl = np.maximum(0.0, self.tol_len - L)
        vd = np.maximum(0.0, np.abs(d) - self.tol_dev)
        return 0.5 * (float(r_area @ r_area) + self.wL ** 2 * float(vl @ vl) + self.wD ** 2 * float(vd @ vd))

    def derivatives(self):
        """At the last values() point: J_A (ζ, N), H_A = sum_c r_A,c hess(r_A,c) (N, N),
        dL/dphi (k, N) mm/rad for the k sides in reach (self.rows_l) and dd/dphi (n_inner, N) deg/rad."""
        lx, ly, sm, cm, sec, th, r_area, ex, ey, L, e1x, e1y, e2x, e2y, sn, cs = self._last
        zeta, N = self.zeta, self.N
        ct, st, vid, nxt, prv = self.ct, self.st, self.vid, self.nxt, self.prv
        # dP'/dm = (-a sin m, b cos m) sec h, dP'/dh = P' tan h; phi_i: dm = dh... = (1/2, -1/2), phi_i+1: (1/2, 1/2)
        dmx, dmy = -self.a * sm * sec, self.b * cm * sec
        dhx, dhy = lx * th, ly * th
        sx, sy, qx, qy = 0.5 * (dmx - dhx), 0.5 * (dmy - dhy), 0.5 * (dmx + dhx), 0.5 * (dmy + dhy)
        dsx, dsy = ct * sx - st * sy, st * sx + ct * sy                # dP/dphi_u      (world)
        dnx, dny = ct * qx - st * qy, st * qx + ct * qy                # dP/dphi_nxt(u) (world)
        # area: d/dphi_{c,i} sum tan h = (sec^2 h_{i-1} - sec^2 h_i) / 2
        sec2 = sec * sec
        J_area = np.zeros((zeta, N))
        J_area[self.ring_of, vid] = (0.5 / np.pi) * (sec2[prv] - sec2)
        # The area residual stays well above 0 at the optimum (a polygon is
        # larger than its ellipse), so Gauss-Newton's J^T J alone misses the
        # curvature that locates the minimum-area polygon: add r_A hess(r_A),
        # PSD as tan is convex on (0, pi/2).  hess sum_i tan h_i =
        # sum_i sec^2 h_i tan h_i / 2 d_i d_i^T with d_i = e_nxt(i) - e_i.
        k = (0.5 / np.pi) * sec2 * th * r_area[self.ring_of]
        H_area = np.zeros((N, N))
        H_area[vid, vid] = k + k[prv]
        H_area[vid, nxt] = -k
        H_area[nxt, vid] = -k
        # sides: L_u = |P_nxt(u) - P_u|, only for the sides within reach of the
        # tolerance (L < 1.5 tol_L): the others cannot switch the hinge on in a step
        inv_L = 1.0 / np.maximum(L, SIN_MIN)
        ux, uy = ex * inv_L, ey * inv_L
        rows = np.flatnonzero(L < LENGTH_REACH * self.tol_len)
        dL = np.zeros((len(rows), N))
        if len(rows):
            k = np.arange(len(rows))
            nr = nxt[rows]
            dL[k, rows] = -(ux[rows] * dsx[rows] + uy[rows] * dsy[rows])
            dL[k, nr] = ux[rows] * (dsx[nr] - dnx[rows]) + uy[rows] * (dsy[nr] - dny[rows])
            dL[k, nxt[nr]] = ux[rows] * dnx[nr] + uy[rows] * dny[nr]
        self.rows_l = rows
        # corner angle alpha = atan2(|e1 x e2|, e1.e2), e1 = p - v, e2 = q - v:
        # d alpha/dp = -(u2 - cos u1) / (l1 sin), d alpha/dq = -(u1 - cos u2) / (l2 sin)
        e1z, e2z = self.e1z, self.e2z
        l1s = e1x * e1x + e1y * e1y + e1z * e1z
        l2s = e2x * e2x + e2y * e2y + e2z * e2z
        inv_sn = 1.0 / np.maximum(sn, SIN_MIN)
        # -(u2 - cos u1) / (l1 sin) = -(e2 - (e1.e2 / l1^2) e1) / |e1 x e2|, and symmetrically
        c1, c2 = cs / l1s, cs / l2s
        gpx, gpy = -(e2x - c1 * e1x) * inv_sn, -(e2y - c1 * e1y) * inv_sn
        gqx, gqy = -(e1x - c2 * e2x) * inv_sn, -(e1y - c2 * e2y) * inv_sn
        gvx, gvy = -gpx - gqx, -gpy - gqy
        cv, cp, cq = self.cv, self.cp, self.cq
        six = self._six
        six[:, 0] = gvx * dsx[cv] + gvy * dsy[cv]
        six[:, 1] = gvx * dnx[cv] + gvy * dny[cv]
        six[:, 2] = gpx * dsx[cp] + gpy * dsy[cp]
        six[:, 3] = gpx * dnx[cp] + gpy * dny[cp]
        six[:, 4] = gqx * dsx[cq] + gqy * dsy[cq]
        six[:, 5] = gqx * dnx[cq] + gqy * dny[cq]
        dS = np.bincount(self.cflat, six.ravel(), minlength=self.n_inner * N).reshape(self.n_inner, N)
        return J_area, H_area, dL, (-RAD2DEG) * dS


def _valid(x: np.ndarray, prob: _Problem) -> bool:
    g = x[prob.nxt] - x + prob.wrap
    return bool(g.min() >= GAP_MIN_RAD and g.max() <= np.pi - GAP_MARGIN_RAD)


class _Model:
    """Local model of the cost at x, exact in the hinges, linear in L, d and the gaps:

    q(s) = c0 + g0.s + 1/2 s^T H0 s + 1/2 sum_r max(0, c_r + R_r s)^2,

    H0 = J_A^T J_A + H_A.  Every hinge is one row r of (R, c), one-sided
    (active when c_r + R_r s > 0):

      wD (d0 + B s - tol_F),  wD (-d0 - B s - tol_F)      developability (B = dd/dphi), Eq. 10d
      wL (tol_L - L0 - dL s)                               sides within reach, Eq. 10c
      wG (lo - gap0 - G s),   wG (gap0 + G s - hi)        the envelope, kept by a stiff hinge

    Because the hinges act on the linearised quantities, a step sees the
    constraints it would switch on (plain Gauss-Newton on the hinge residuals
    does not, and crawls), and it slides along the envelope's bounds instead of
    being refused there.  The last step's active rows warm-start the next model.
    """

    def __init__(self, prob: _Problem, vals, ders, sets=None):
        self.prob = prob
        r_area, L, d0 = vals
        J_area, H_area, dL, B = ders
        self.H0 = J_area.T @ J_area + H_area
        self.g0 = J_area.T @ r_area
        self.c0 = 0.5 * float(r_area @ r_area)
        wD, wL, wG, tol = prob.wD, prob.wL, GAP_MODEL_WEIGHT, prob.tol_dev
        gap, G = prob.gap, prob.gap_matrix
        n_inner, N = len(d0), prob.N
        # gap rows only near their bound (like the sides): a step that jumps a far
        # bound is refused by _valid and the damping raised
        lo = np.flatnonzero(gap < GAP_REACH_RAD)
        hi = np.flatnonzero(gap > np.pi - GAP_REACH_RAD)
        wB = wD * B
        # rows: [d+ (n_inner), d- (n_inner), gap lo, gap hi, sides]; the warm start
        # (self.sets) keeps the developability rows and the gaps' states by gap index
        self.R = np.concatenate([wB, -wB, -wG * G[lo], wG * G[hi], -wL * dL])
        self.c = np.concatenate([wD * (d0 - tol), wD * (-d0 - tol), wG * (GAP_MODEL_MIN_RAD - gap[lo]),
                                 wG * (gap[hi] - (np.pi - GAP_MODEL_MARGIN_RAD)), wL * (prob.tol_len - L[prob.rows_l])])
        self.split = (2 * n_inner, 2 * n_inner + len(lo), 2 * n_inner + len(lo) + len(hi))
        self.gap_rows = (lo, hi, N)
        self.sets = sets
        self.q0 = self.value(np.zeros_like(self.g0))
        self.q_last = self.q0   # q at the step minimise() returned last

    def value(self, s: np.ndarray) -> float:
        v = np.maximum(0.0, self.c + self.R @ s)
        return self.c0 + float(self.g0 @ s) + 0.5 * float(s @ (self.H0 @ s)) + 0.5 * float(v @ v)

    def minimise(self, damping: float) -> np.ndarray:
        """argmin_s q(s) + damping/2 |s|^2 by semi-smooth Newton on the active rows.

        Each inner step solves the quadratic of the current active rows (by
        Cholesky: the matrix is positive definite) until they stop changing,
        starting from the rows of the previous step (usually already right).
        If the result does not lower q, a cold start from s = 0 follows, and if
        that fails too its first step, a descent direction of the convex
        q + damping, is halved until it does.  A zero step means no progress
        (the caller then raises the damping).
        """
        zero = np.zeros_like(self.g0)
        q0 = self.q0
        Hd = self.H0.copy()
        Hd.flat[::len(self.g0) + 1] += damping
        starts = (self.sets, None) if self.sets is not None else (None,)
        first = None
        for warm in starts:
            s, first_k, sets = self._newton(Hd, warm)
            if s is None:
                return zero
            if warm is None:
                first = first_k
            q = self.value(s)
            if q + 0.5 * damping * float(s @ s) < q0:
                self.sets, self.q_last = sets, q
                return s
        s = first
        for _ in range(12):
            q = self.value(s)
            if q + 0.5 * damping * float(s @ s) < q0:
                self.q_last = q
                return s
            s = 0.5 * s
        self.q_last = q0
        return zero

    def _newton(self, Hd: np.ndarray, warm):
        """Semi-smooth Newton from s = 0 (or from the active rows ``warm``) -> (s, first step, active rows)."""
        from scipy.linalg.lapack import dposv as _dposv     # the reference solver's; not loaded by the compiled path

        R, c = self.R, self.c
        s = first = None
        prev = None
        act = c > 0
        a, b, e = self.split
        lo, hi, N = self.gap_rows
        if warm is not None:
            act[:a] = warm[0]
            act[a:b] = warm[1][lo]
            act[b:e] = warm[2][hi]
        for _ in range(MAX_INNER):
            key = act.tobytes()
            if key == prev:
                break
            prev = key
            Ra = R[act]
            H = Ra.T @ Ra
            H += Hd
            rhs = -(Ra.T @ c[act]) - self.g0
            _, s, info = _dposv(H.T, rhs, overwrite_a=1)   # H.T: the same symmetric matrix, Fortran order
            if info != 0:
                return None, None, None
            if first is None:
                first = s
            act = (c + R @ s) > 0
        gl, gh = np.zeros(N, dtype=bool), np.zeros(N, dtype=bool)
        gl[lo], gh[hi] = act[a:b], act[b:e]
        return s, first, (act[:a].copy(), gl, gh)


def _solve(prob: _Problem, x0: np.ndarray, max_evaluations: int):
    """Minimise prob's cost from x0 without leaving the envelope set.

    Levenberg-Marquardt globalisation (isotropic damping, Nielsen's update) of
    the model steps of :class:`_Model`.  A step that would leave the envelope
    set is refused and the damping raised.  Stops when an accepted step gains
    less than SOLVER_FTOL of the cost and the model predicts no more, or when
    no damping up to LM_STALL_FACTOR times the smallest used gives model progress.  Returns x, cost, n_evaluations (value
    evaluations; each accepted one also costs one derivative evaluation), converged.
    """
    x = x0.copy()
    vals = prob.values(x)
    ders = prob.derivatives()
    cost = prob.cost(vals)
    n_eval = 1
    model = _Model(prob, vals, ders)
    lam, nu = LM_LAMBDA0 * max(1.0, float(np.abs(np.diag(model.H0)).max())), 2.0
    converged = False
    lam_start = lam
    while n_eval < max_evaluations:
        step = model.minimise(lam)
        predicted = cost - model.q_last if np.all(np.isfinite(step)) else -1.0
        if predicted <= SOLVER_FTOL * cost or np.max(np.abs(step)) <= SOLVER_XTOL_RAD:
            # no model progress: at a minimum, or the damping is too small for the
            # model's active-set changes; the latter is settled by raising it
            if lam >= LM_STALL_FACTOR * lam_start or predicted <= 1e-15 * cost:
                converged = True
                break
            lam, nu = lam * nu, nu * 2.0
            continue
        if not _valid(x + step, prob):
            lam, nu = lam * nu, nu * 2.0
            if lam > LM_LAMBDA_MAX:
                converged = True
                break
            continue
        x_new = x + step
        vals_new = prob.values(x_new)
        n_eval += 1
        cost_new = prob.cost(vals_new)
        rho = (cost - cost_new) / predicted
        if rho > 0:
            reduction_small = (cost - cost_new) <= SOLVER_FTOL * cost and predicted <= 2.0 * SOLVER_FTOL * cost
            x, vals, cost = x_new, vals_new, cost_new
            model = _Model(prob, vals, prob.derivatives(), sets=model.sets)
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            lam_start = min(lam_start, lam)
            if cost <= SOLVER_GTOL or reduction_small:
                converged = True
                break
        else:
            lam, nu = lam * nu, nu * 2.0
            if lam > LM_LAMBDA_MAX:
                converged = True
                break
    return x, cost, n_eval, converged


def _settled(prob: _Problem, x: np.ndarray) -> bool:
    """True when x violates no tolerance by more than START_AGAIN_* (no further start is needed)."""
    _, L, d = prob.values(x)
    return bool(np.all(np.abs(d) <= prob.tol_dev + START_AGAIN_DEG) and np.all(L >= prob.tol_len - START_AGAIN_MM))


# -- BLAS threads ----------------------------------------------------------------
@lru_cache(maxsize=1)
def _thread_controller():
    """threadpoolctl's view of the BLAS and OpenMP libraries loaded in this process (scanned once:
    NumPy's and SciPy's OpenBLAS are loaded by the time this module is)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def blas_threads(n: int = 1):
    """Limit the BLAS libraries of this process to ``n`` threads (threadpoolctl): the one thread-limit mechanism.

    As a context manager the former limits come back at exit; called alone the limit
    stays (what a one-core sweep shard wants).  OPENBLAS_NUM_THREADS would act only
    before NumPy loads, which the ``orthosis`` command has done by the time a stage runs.
    """
    return _thread_controller().limit(limits=int(n), user_api="blas")


class single_blas_thread:
    """Context: BLAS on one thread (:func:`blas_threads`), restored afterwards.

    The per-design solver's matrices are at most 56 x 56; OpenBLAS threads each
    product and factorisation of that size, and on a shared machine the threads
    wait for each other: three times the CPU time, measured.  (The compiled solver,
    optimize_design, calls no BLAS.)
    """

    def __enter__(self):
        self._limits = blas_threads(1)
        return self

    def __exit__(self, *exc):
        self._limits.restore_original_limits()
        return False


# -- initial guess ---------------------------------------------------------------


def _vertex_polar(phase: np.ndarray, a_mm: float, b_mm: float, theta_rad: float, n: int) -> np.ndarray:
    """World polar angle (..., n) rad of the vertices of evenly spaced tangent polygons with phases (...).

    Vertex i lies at eccentric angle phase + (2 i + 1) pi / n (between tangents i and i+1).
    """
    m = np.asarray(phase)[..., None] + (2.0 * np.arange(n) + 1.0) * np.pi / n
    return theta_rad + np.arctan2(b_mm * np.sin(m), a_mm * np.cos(m))


def initial_guess(rings, n: int, phase0_rad: float = 0.0) -> np.ndarray:
    """Deterministic start phi (ζ, n) rad: minimum-area polygons, Yoshimura-staggered.

    Every ring gets evenly spaced eccentric angles (the minimum-area tangent
    polygon of an ellipse is the affine image of the regular one).  Ring 0 starts
    at phase0; ring c takes the phase (of PHASE_SAMPLES over the full turn, so
    the labelling is chosen too) whose vertices' world polar angles are closest
    to ring c-1's plus half a step (pi / n): P_{c+1,i} above the middle of
    side P_{c,i} P_{c,i+1}, as the connectivity of docs/method.md §3 expects.
    """
    zeta = len(rings)
    phases = np.empty(zeta)
    phases[0] = phase0_rad
    cand = np.linspace(0.0, 2.0 * np.pi, PHASE_SAMPLES, endpoint=False)
    prev = _vertex_polar(phases[0], rings.a_mm[0], rings.b_mm[0], rings.theta_rad[0], n)
    for c in range(1, zeta):
        ang = _vertex_polar(cand, rings.a_mm[c], rings.b_mm[c], rings.theta_rad[c], n)   # (K, n)
        diff = np.mod(ang - (prev + np.pi / n) + np.pi, 2.0 * np.pi) - np.pi
        k = int(np.argmin((diff * diff).sum(axis=1)))
        phases[c] = cand[k]
        prev = ang[k]
    return phases[:, None] + 2.0 * np.pi * np.arange(n)[None, :] / n


# -- metrics ------------------------------------------------------------------------
def evaluate_metrics(phi_rad: np.ndarray, rings, opts: DesignOptions) -> dict:
    """The paper's metrics (docs/method.md §2.3) for tangent angles phi (ζ, n).

    mean/max_length_violation_mm: max(0, tol_L - L_{c,i}) over the ζ n sides;
    mean/max_developability_violation_deg: max(0, |360 - sum alpha| - tol_F) over the
    n(ζ-2) inner vertices (0 when there are none); area_excess_mm2 (ζ,) per cut;
    objective_mm4: the paper's Eq. 10a, sum_c area_excess_c^2; min_side_mm;
    max_abs_developability_error_deg: max |360 - sum alpha|.
    """
    P = yo.polygon_vertices(phi_rad, rings)
    lv = yo.length_violation_mm(P, opts.tol_length_mm)
    excess = yo.polygon_area(phi_rad, rings.a_mm, rings.b_mm) - yo.ellipse_area(rings.a_mm, rings.b_mm)
    if len(rings) > 2:
        err = np.rad2deg(yo.developability_error(P))
        dv = np.maximum(0.0, np.abs(err) - opts.tol_developability_deg)
        dmean, dmax, emax = float(dv.mean()), float(dv.max()), float(np.abs(err).max())
    else:
        dmean = dmax = emax = 0.0
    return {
        "mean_length_violation_mm": float(lv.mean()),
        "max_length_violation_mm": float(lv.max()),
        "mean_developability_violation_deg": dmean,
        "max_developability_violation_deg": dmax,
        "area_excess_mm2": [float(x) for x in excess],
        "objective_mm4": float(np.sum(excess ** 2)),
        "min_side_mm": float(yo.side_lengths(P).min()),
        "max_abs_developability_error_deg": emax,
    }


def _checked_start(rings, opts: DesignOptions, phi0_rad) -> np.ndarray | None:
    """Validate options, rings and a given start phi0 (ζ, n) (None: the default starts)."""
    opts.validate()
    validate_rings(rings)
    if phi0_rad is None:
        return None
    phi0 = np.asarray(phi0_rad, dtype=np.float64).reshape(len(rings), int(opts.polygon_degree))
    if not yo.is_enveloping(phi0):
        raise InputError("phi0_rad: the initial tangent angles do not envelope their ellipses; "
                         "expected increasing angles with gaps below pi")
    return phi0


def ring_batch(ring_sets: list, opts: list[DesignOptions]):
    """design.optimize_batch.RingBatch of ring sets of one (ζ, n) with their options (one each)."""
    from design.optimize_batch import RingBatch

    return RingBatch(np.stack([r.a_mm for r in ring_sets]), np.stack([r.b_mm for r in ring_sets]),
                     np.stack([r.theta_rad for r in ring_sets]), np.stack([r.center_mm for r in ring_sets]),
                     int(opts[0].polygon_degree), [o.weights for o in opts], [o.tol_length_mm for o in opts],
                     [o.tol_developability_deg for o in opts])


def optimize_design(rings, opts: DesignOptions, phi0_rad: np.ndarray | None = None) -> DesignResult:
    """Solve Eq. 10 for the ring set ``rings`` (an EllipseSet of the ζ cuts, bottom to top).

    Deterministic.  phi0_rad (ζ, n) overrides the initial guess (it must envelope).
    Returns a DesignResult; metrics also hold objective (the least-squares cost),
    converged, n_evaluations, runtime_s.  The solver is design.optimize_batch (the
    compiled kernel design._lm_kernel) on a batch of one: a design solved in any batch
    of the sweep has these exact numbers.  About 2.5 ms a design (5x the reference).
    """
    from design.optimize_batch import optimize_batch

    t0 = time.perf_counter()
    phi0 = _checked_start(rings, opts, phi0_rad)
    out = optimize_batch(ring_batch([rings], [opts]), opts.max_evaluations_per_cut, opts.starts,
                         None if phi0 is None else phi0[None])
    phi = out["phi_rad"][0]
    metrics = evaluate_metrics(phi, rings, opts)
    metrics.update(objective=float(out["objective"][0]), converged=bool(out["converged"][0]),
                   n_evaluations=int(out["n_evaluations"][0]), n_starts=int(out["n_starts"][0]),
                   runtime_s=time.perf_counter() - t0)
    return DesignResult(phi_rad=phi, vertices_mm=yo.polygon_vertices(phi, rings), metrics=metrics,
                        options=opts, heights_mm=rings.heights_mm.copy())


def optimize_design_reference(rings, opts: DesignOptions, phi0_rad: np.ndarray | None = None) -> DesignResult:
    """The per-design solver (:class:`_Problem`, :class:`_Model`, :func:`_solve`): the same method as
    :func:`optimize_design`, one design at a time with its own matrices.

    The batched solver sums in other orders, so the two agree to solver tolerance
    (docs/selection.md, tests/test_sweep_batch.py), not to the bit; kept as the
    reference the batched one is checked and timed against (bench/bench_sweep.py).
    """
    t0 = time.perf_counter()
    phi0 = _checked_start(rings, opts, phi0_rad)
    zeta, n = len(rings), int(opts.polygon_degree)
    if phi0 is None:
        phi0 = initial_guess(rings, n)
    prob = _Problem(rings, opts)
    budget = opts.max_evaluations_per_cut * zeta
    with single_blas_thread():
        x, cost, n_eval, converged = _solve(prob, phi0.ravel(), budget)
        # more starts: ring 0 turned by fractions of a step (the problem has many
        # local minima; the lowest cost wins, so more starts are never worse)
        # more starts: only while the best result still violates a tolerance by
        # more than START_AGAIN_* (a start that lands in such a local minimum,
        # typically two tangent points merged, is the exception, not the rule)
        n_starts = 1
        for k in range(1, opts.starts if phi0_rad is None else 1):
            if _settled(prob, x):
                break
            xk, ck, ek, convk = _solve(prob, initial_guess(rings, n, 2.0 * np.pi / n * k / opts.starts).ravel(), budget)
            n_eval += ek
            n_starts += 1
            if ck < cost:
                x, cost, converged = xk, ck, convk
    phi = x.reshape(zeta, n)
    # canonical form: phi_{c,0} in [0, 2 pi) (the same polygon, only the labels' 2 pi)
    phi = phi - 2.0 * np.pi * np.floor(phi[:, :1] / (2.0 * np.pi))
    metrics = evaluate_metrics(phi, rings, opts)
    metrics.update(objective=float(cost), converged=bool(converged), n_evaluations=int(n_eval), n_starts=n_starts,
                   runtime_s=time.perf_counter() - t0)
    return DesignResult(phi_rad=phi, vertices_mm=yo.polygon_vertices(phi, rings), metrics=metrics,
                        options=opts, heights_mm=rings.heights_mm.copy())
