"""The folded state of the flat pattern nearest to the design (a strain budget on the development).

The designed folded form (tangent polygons, design.optimize) is developable
only up to the angle defects the paper's tolerance tol_F admits: at 1 deg per
inner vertex the best flat development of a bundled-arm design needs up to
~2 % edge strain, which rigid panels cannot take.  What the printed sheet
folds into is an (almost) isometric image of the flat pattern.  This module
finds it: the folded vertices X and flat vertices F that stay closest to the
designed vertices P while every flat edge matches its folded edge within a
strain budget b,

    min_{X, F}  sum_v |X_v - P_v|^2        subject to   |l_F(e) / l_X(e) - 1| <= b   for every edge e,

solved as a penalised least-squares problem (hinge on the strain beyond b,
the penalty raised in steps).  X is what the FOLD file's foldedForm frame and
the fold angles use; the deviation |X - P| is reported with the design.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from design.tolerances import REALISE_BUDGET_MARGIN, REALISE_GAUGE_WEIGHT, REALISE_MAX_NFEV, REALISE_PENALTIES


@dataclass
class Realisation:
    """folded_mm (Vf, 3) realised folded vertices, world mm; flat_mm (V, 2) its development, mm;
    max_edge_strain: max |l_flat / l_folded - 1| between them; max_deviation_mm: max |X - P|."""

    folded_mm: np.ndarray
    flat_mm: np.ndarray
    max_edge_strain: float
    max_deviation_mm: float


def edge_strains(X: np.ndarray, F: np.ndarray, flat_edges: np.ndarray, folded_edges: np.ndarray):
    dF = F[flat_edges[:, 0]] - F[flat_edges[:, 1]]
    dX = X[folded_edges[:, 0]] - X[folded_edges[:, 1]]
    lf, lx = np.linalg.norm(dF, axis=1), np.linalg.norm(dX, axis=1)
    return lf / lx - 1.0, dF, dX, lf, lx


def realise(designed_mm: np.ndarray, flat0_mm: np.ndarray, flat_edges: np.ndarray, vertex_folded: np.ndarray,
            budget: float) -> Realisation:
    """Nearest folded form to ``designed_mm`` (Vf, 3) whose development needs at most ``budget`` strain.

    flat0_mm (V, 2): a development of the designed form (the start);
    flat_edges (E, 2) flat vertex pairs; vertex_folded (V,): the folded vertex
    of each flat vertex.  Returns the designed form itself when flat0 is
    already within the budget.
    """
    from scipy.optimize import least_squares      # here, not at import: the sweep shards never call this
    from scipy.sparse import csr_matrix

    P = np.asarray(designed_mm, dtype=np.float64)
    F0 = np.asarray(flat0_mm, dtype=np.float64)
    folded_edges = vertex_folded[flat_edges]
    r0 = edge_strains(P, F0, flat_edges, folded_edges)[0]
    if np.abs(r0).max() <= budget:
        return Realisation(P.copy(), F0.copy(), float(np.abs(r0).max()), 0.0)
    nX, nF, m = P.size, F0.size, len(flat_edges)
    rows = np.arange(m)
    fi, fj = flat_edges[:, 0], flat_edges[:, 1]
    xi, xj = folded_edges[:, 0], folded_edges[:, 1]
    # sparse Jacobian: strain rows (4 + 6 entries), then the identity blocks of deviation and gauge
    cols_strain = np.concatenate([3 * xi[:, None] + np.arange(3), 3 * xj[:, None] + np.arange(3),
                                  nX + 2 * fi[:, None] + np.arange(2), nX + 2 * fj[:, None] + np.arange(2)], axis=1)
    J_rows = np.concatenate([np.repeat(rows, 10), m + np.arange(nX + nF)])
    J_cols = np.concatenate([cols_strain.ravel(), np.arange(nX + nF)])
    J_diag = np.concatenate([np.ones(nX), np.full(nF, REALISE_GAUGE_WEIGHT)])
    shape = (m + nX + nF, nX + nF)

    def split(z):
        return z[:nX].reshape(-1, 3), z[nX:].reshape(-1, 2)

    bound = budget * (1.0 - REALISE_BUDGET_MARGIN)     # the penalty overshoots its bound slightly

    def fun(z, w):
        X, F = split(z)
        r = edge_strains(X, F, flat_edges, folded_edges)[0]
        hinge = np.maximum(0.0, np.abs(r) - bound)
        return np.concatenate([w * hinge, (X - P).ravel(), REALISE_GAUGE_WEIGHT * (F - F0).ravel()])

    def jac(z, w):
        X, F = split(z)
        r, dF, dX, lf, lx = edge_strains(X, F, flat_edges, folded_edges)
        k = w * np.sign(r) * (np.abs(r) > bound)
        gF = (k / (lf * lx))[:, None] * dF                 # d r / d F_i = dF / (lf lx)
        gX = (-k * lf / lx ** 3)[:, None] * dX             # d r / d X_a = -lf dX / lx^3
        vals = np.concatenate([gX, -gX, gF, -gF], axis=1).ravel()
        return csr_matrix((np.concatenate([vals, J_diag]), (J_rows, J_cols)), shape=shape)

    z = np.concatenate([P.ravel(), F0.ravel()])
    for w in REALISE_PENALTIES:
        z = least_squares(fun, z, jac=jac, args=(w,), method="trf", tr_solver="lsmr",
                          xtol=1e-12, ftol=1e-12, gtol=1e-10, max_nfev=REALISE_MAX_NFEV).x
    X, F = split(z)
    r = edge_strains(X, F, flat_edges, folded_edges)[0]
    return Realisation(X, F, float(np.abs(r).max()), float(np.linalg.norm(X - P, axis=1).max()))
