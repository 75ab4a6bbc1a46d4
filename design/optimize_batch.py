"""Eq. 10 for many designs at once: the Levenberg-Marquardt solver of design.optimize over a batch of designs.

One call solves B designs of the same (ζ, n) (their ellipses, weights and
tolerances may all differ).  :class:`RingBatch` holds their data with a leading
design axis; the solve itself is the compiled kernel design._lm_kernel (the
per-design reference's method, design.optimize._Problem/_Model/_solve, as
scalar loops: the model matrix is banded, half-bandwidth 3 n - 1, and factorised
by a band Cholesky), one design after the other inside one compiled call, so
there is no per-design interpreter or NumPy overhead.  The initial guesses
(:func:`initial_guess`), the further starts and the canonical form are NumPy over
the batch.

Batch independence.  The kernel solves each design alone, and the NumPy parts
are elementwise, per-design gathers or reductions over a design's own trailing
axis, so a design's floating-point results do not depend on which other
designs share its batch, nor on their number:
:func:`design.optimize.optimize_design` is this solver on a batch of one, and
the sweep's rows rebuild bit for bit (tests/test_sweep_batch.py).  Summation
orders differ from the per-design reference solver
(:func:`design.optimize.optimize_design_reference`), so the two agree to solver
tolerance, not to the bit (docs/selection.md states the tolerances).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from design._phase_kernel import MAX_TERMS, best_phases
from design.problem_index import PHASE_SAMPLES, problem_index
from design.tolerances import PENALTY, START_AGAIN_DEG, START_AGAIN_MM

RAD2DEG = 180.0 / math.pi


class RingBatch:
    """Ellipses, weights and tolerances of B designs of one (ζ, n); arrays with a leading design axis.

    a_mm, b_mm, theta_rad (B, ζ); center_mm (B, ζ, 3); weights (B, 2) (w1 per mm,
    w2 per deg); tol_length_mm, tol_developability_deg (B,).
    """

    def __init__(self, a_mm, b_mm, theta_rad, center_mm, n: int, weights, tol_length_mm, tol_developability_deg,
                 penalty: float = PENALTY):
        self.a_rings = np.ascontiguousarray(a_mm, dtype=np.float64)
        self.b_rings = np.ascontiguousarray(b_mm, dtype=np.float64)
        self.theta_rings = np.ascontiguousarray(theta_rad, dtype=np.float64)
        self.center_rings = np.ascontiguousarray(center_mm, dtype=np.float64)
        B, zeta = self.a_rings.shape
        self.B, self.zeta, self.n = B, zeta, int(n)
        self.N = zeta * self.n
        self.st = problem_index(zeta, self.n)
        rep = lambda v: np.repeat(v, self.n, axis=1)  # noqa: E731
        self.a, self.b = rep(self.a_rings), rep(self.b_rings)
        self.ct, self.sn = rep(np.cos(self.theta_rings)), rep(np.sin(self.theta_rings))
        self.cx, self.cy = rep(self.center_rings[:, :, 0]), rep(self.center_rings[:, :, 1])
        cz = rep(self.center_rings[:, :, 2])
        w = np.asarray(weights, dtype=np.float64).reshape(B, 2)
        self.wL = penalty * w[:, 0]
        self.wD = penalty * w[:, 1]
        self.tol_len = np.asarray(tol_length_mm, dtype=np.float64).reshape(B)
        self.tol_dev = np.asarray(tol_developability_deg, dtype=np.float64).reshape(B)
        self.e1z = cz.take(self.st.cp, axis=1) - cz.take(self.st.cv, axis=1)
        self.e2z = cz.take(self.st.cq, axis=1) - cz.take(self.st.cv, axis=1)

    def take(self, idx: np.ndarray) -> "RingBatch":
        """The designs idx (k,) of this batch, in that order."""
        out = object.__new__(RingBatch)
        out.__dict__.update(self.__dict__)
        for key in ("a_rings", "b_rings", "theta_rings", "center_rings", "a", "b", "ct", "sn", "cx", "cy",
                    "wL", "wD", "tol_len", "tol_dev", "e1z", "e2z"):
            setattr(out, key, getattr(self, key)[idx])
        out.B = len(idx)
        return out

    # -- values and cost ------------------------------------------------------------
    def values(self, X: np.ndarray) -> dict:
        """r_A (B, ζ), L (B, N) mm, d (B, n_inner) deg at X (B, N) (design.optimize._Problem.values per design)."""
        st = self.st
        Bn = X.shape[0]
        h = 0.5 * (X.take(st.nxt, axis=1) - X + st.wrap)
        m = X + h
        sec = 1.0 / np.cos(h)
        lx, ly = self.a * np.cos(m) * sec, self.b * np.sin(m) * sec
        px = self.ct * lx - self.sn * ly + self.cx
        py = self.sn * lx + self.ct * ly + self.cy
        r_area = np.tan(h).reshape(Bn, self.zeta, self.n).sum(axis=2) * (1.0 / np.pi) - 1.0
        ex, ey = px.take(st.nxt, axis=1) - px, py.take(st.nxt, axis=1) - py
        pxv, pyv = px.take(st.cv, axis=1), py.take(st.cv, axis=1)
        e1x, e1y = px.take(st.cp, axis=1) - pxv, py.take(st.cp, axis=1) - pyv
        e2x, e2y = px.take(st.cq, axis=1) - pxv, py.take(st.cq, axis=1) - pyv
        e1z, e2z = self.e1z, self.e2z
        crx, cry, crz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        angle = np.arctan2(np.sqrt(crx * crx + cry * cry + crz * crz), e1x * e2x + e1y * e2y + e1z * e2z)
        ni = st.n_inner
        rows = (st.crow[None, :] + (np.arange(Bn, dtype=np.int64) * ni)[:, None]).ravel()
        S = np.bincount(rows, angle.ravel(), minlength=Bn * ni).reshape(Bn, ni)
        return {"r": r_area, "L": np.sqrt(ex * ex + ey * ey), "d": (2.0 * np.pi - S) * RAD2DEG}


def settled(batch: RingBatch, X: np.ndarray) -> np.ndarray:
    """(B,) True where X violates no tolerance by more than START_AGAIN_* (no further start needed)."""
    v = batch.values(X)
    return (np.all(np.abs(v["d"]) <= batch.tol_dev[:, None] + START_AGAIN_DEG, axis=1)
            & np.all(v["L"] >= batch.tol_len[:, None] - START_AGAIN_MM, axis=1))


# -- initial guess ---------------------------------------------------------------
def initial_guess(batch: RingBatch, phase0_rad: float = 0.0, compiled: bool = True) -> np.ndarray:
    """design.optimize.initial_guess for every design of the batch: phi (B, ζ, n) rad (the same numbers).

    compiled: the phase search in design._phase_kernel (for n < 8; the same numbers as the
    NumPy search, which False forces).
    """

    n, zeta, B = batch.n, batch.zeta, batch.B
    a, b, th = batch.a_rings, batch.b_rings, batch.theta_rings
    steps = (2.0 * np.arange(n) + 1.0) * np.pi / n
    phases = np.empty((B, zeta))
    phases[:, 0] = phase0_rad
    cand = np.linspace(0.0, 2.0 * np.pi, PHASE_SAMPLES, endpoint=False)
    mc = cand[:, None] + steps                                       # (K, n)
    cm, sm = np.cos(mc), np.sin(mc)
    m0 = np.asarray(phase0_rad)[..., None] + steps
    prev = th[:, :1] + np.arctan2(b[:, :1] * np.sin(m0), a[:, :1] * np.cos(m0))      # (B, n)
    rows = np.arange(B)
    for c in range(1, zeta):
        # the candidates' polar angles depend on the ellipse alone: once per distinct ellipse
        # (the same elementwise numbers either way; np.unique only pays off for many designs)
        if B >= 8:
            keys, inv = np.unique(np.stack([a[:, c], b[:, c], th[:, c]], axis=1), axis=0, return_inverse=True)
        else:
            keys, inv = np.stack([a[:, c], b[:, c], th[:, c]], axis=1), rows
        ang_keys = keys[:, 2, None, None] + np.arctan2(keys[:, 1, None, None] * sm, keys[:, 0, None, None] * cm)
        inv = inv.ravel()
        if compiled and n <= MAX_TERMS and np.isfinite(ang_keys).all() and np.isfinite(prev).all():
            # the compiled search: the same numbers as the NumPy lines below, without the
            # (B, K, n) temporaries and with early exits (design._phase_kernel)
            k = np.empty(B, dtype=np.int64)
            best_phases(ang_keys, inv.astype(np.int64), np.ascontiguousarray(prev), np.pi / n, 2.0 * np.pi, np.pi, k)
        else:
            ang = ang_keys[inv]
            diff = np.mod(ang - (prev + np.pi / n)[:, None, :] + np.pi, 2.0 * np.pi) - np.pi
            k = np.argmin((diff * diff).sum(axis=2), axis=1)
        phases[:, c] = cand[k]
        prev = ang_keys[inv, k]
    return phases[:, :, None] + 2.0 * np.pi * np.arange(n)[None, None, :] / n


def optimize_batch(batch: RingBatch, max_evaluations_per_cut, starts, phi0_rad: np.ndarray | None = None) -> dict:
    """design.optimize.optimize_design for every design of the batch.

    max_evaluations_per_cut, starts: (B,) or scalars (DesignOptions keys).
    phi0_rad (B, ζ, n): given starts (then a single start each).  Returns
    phi_rad (B, ζ, n) in canonical form, objective (B,), converged (B,),
    n_evaluations (B,), n_starts (B,).
    """
    B, zeta, n, N = batch.B, batch.zeta, batch.n, batch.N
    budget = np.broadcast_to(np.asarray(max_evaluations_per_cut, dtype=np.int64), (B,)) * zeta
    starts = np.broadcast_to(np.asarray(starts, dtype=np.int64), (B,))
    X0 = (initial_guess(batch) if phi0_rad is None else np.asarray(phi0_rad, dtype=np.float64)).reshape(B, N)
    X, cost, n_eval, conv = kernel_solve(batch, X0, budget)
    n_starts = np.ones(B, dtype=np.int64)
    if phi0_rad is None and starts.max() > 1:
        for k in range(1, int(starts.max())):
            cand = np.flatnonzero(starts > k)
            if len(cand) == 0:
                break
            sub = batch.take(cand)
            cand = cand[~settled(sub, X[cand])]
            if len(cand) == 0:
                break
            sub = batch.take(cand)
            # each design's own k / starts of a step (designs with other ``starts`` share no phase)
            xk = np.empty((len(cand), N))
            for s_val in np.unique(starts[cand]):
                sel = np.flatnonzero(starts[cand] == s_val)
                xk[sel] = initial_guess(sub.take(sel), 2.0 * np.pi / n * k / int(s_val)).reshape(len(sel), N)
            Xk, ck, ek, convk = kernel_solve(sub, xk, budget[cand])
            n_eval[cand] += ek
            n_starts[cand] += 1
            better = ck < cost[cand]
            bi = cand[better]
            X[bi], cost[bi], conv[bi] = Xk[better], ck[better], convk[better]
    phi = X.reshape(B, zeta, n)
    phi = phi - 2.0 * np.pi * np.floor(phi[:, :, :1] / (2.0 * np.pi))
    return {"phi_rad": phi, "objective": cost, "converged": conv, "n_evaluations": n_eval, "n_starts": n_starts}


# -- the compiled kernel ---------------------------------------------------------------
@lru_cache(maxsize=32)
def kernel_topology(zeta: int, n: int) -> tuple:
    """Index arrays of design._lm_kernel for (ζ, n): st (5, N), ci (4, K), cslot (6, K), dcols (n_inner, w), p.

    dcols: each developability row's columns (its non-zeros, ascending; rows with fewer are
    padded with their first column, whose coefficient stays 0); cslot: the slot of each corner
    derivative's column in its row; p: the half-bandwidth of the model matrix.
    """

    s = problem_index(zeta, n)
    N = zeta * n
    st = np.zeros((5, N), dtype=np.int64)
    st[0], st[1], st[2], st[3] = s.nxt, s.prv, s.nn, s.ring_of
    st[4, 0] = s.n_inner
    ci = np.stack([s.cv, s.cp, s.cq, s.crow]).astype(np.int64)
    cols = np.stack([s.cv, s.nxt[s.cv], s.cp, s.nxt[s.cp], s.cq, s.nxt[s.cq]])        # (6, K)
    rows = [np.unique(cols[:, s.crow == i]) for i in range(s.n_inner)]
    width = max([len(r) for r in rows], default=1)
    dcols = np.zeros((s.n_inner, width), dtype=np.int64)
    for i, r in enumerate(rows):
        dcols[i] = np.concatenate([r, np.full(width - len(r), r[0])])
    cslot = np.zeros((6, len(s.crow)), dtype=np.int64)
    for i, r in enumerate(rows):
        k = np.flatnonzero(s.crow == i)
        cslot[:, k] = np.searchsorted(r, cols[:, k])
    spread = max([int(r[-1] - r[0]) for r in rows], default=0)
    p = min(N - 1, max(n - 1, spread))
    out = (st, ci, cslot, dcols, p)
    for arr in out[:4]:
        arr.setflags(write=False)
    return out


def kernel_solve(batch: RingBatch, X0: np.ndarray, max_evaluations) -> tuple:
    """Minimise every design's cost from X0 (B, N) with design._lm_kernel (one design at a time).

    Returns X (B, N), cost (B,), n_evaluations (B,), converged (B,).
    """
    from design import _lm_kernel

    st, ci, cslot, dcols, p = kernel_topology(batch.zeta, batch.n)
    B, N = X0.shape
    G = np.ascontiguousarray(np.stack([batch.a, batch.b, batch.ct, batch.sn, batch.cx, batch.cy], axis=1))
    EV = np.zeros((B, 8, ci.shape[1]))
    EV[:, 6], EV[:, 7] = batch.e1z, batch.e2z
    max_eval = np.array(np.broadcast_to(np.asarray(max_evaluations, dtype=np.int64), (B,)))   # writable: one signature
    return _lm_kernel.solve_many(np.ascontiguousarray(X0, dtype=np.float64), max_eval, G, EV,
                                 np.ascontiguousarray(batch.wL), np.ascontiguousarray(batch.wD),
                                 np.ascontiguousarray(batch.tol_len), np.ascontiguousarray(batch.tol_dev),
                                 st, ci, cslot, dcols, p)
