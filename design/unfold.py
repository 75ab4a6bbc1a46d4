"""Flat development of the folded design, overlap column, creases and fold angles.

The folded tube (ζ rings of n vertices, design.yoshimura) is cut along a seam
of band diagonals and laid flat, with one more column of triangles, a copy of
the first, after the last so the two ends overlap when closed (paper §3.3,
Fig. 6a).  The sheet's connectivity (which flat vertex folds onto which, the
faces and their order) is design.yoshimura.flat_topology.

Flat frame: x along the circumference (column order), y along the arm (ring 0
at the bottom), millimetres; the layout is the least-squares development of
the folded triangles' edge lengths (exact where the folded form is developable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from design.fold_file import fold_angles
from design.realise import realise
from design.tolerances import FLAT_CREASE_TOL_DEG, FLAT_SLP_ITERATIONS, FLAT_SLP_RADIUS_MM, FLAT_STRAIN_BUDGET
from design.yoshimura import FlatTopology, flat_topology


@dataclass
class FlatPattern:
    """The crease pattern: flat and folded coordinates over the same vertices and edges.

    flat_mm (V, 2), folded_mm (V, 3) world; faces (F, 3) CCW from +z of the flat
    sheet; edges (E, 2); assignment (E,) 'B' | 'M' | 'V' | 'F', the sense in
    which folded_mm folds each crease (:func:`assign_creases`); fold_angle_deg
    (E,) in [-180, 180], valley positive, 0 on the border and on 'F' creases;
    yoshimura_assignment (E,) 'B' | 'M' | 'V', the pattern's nominal sense (rings
    valley, diagonals mountain), and n_fold_sign_mismatch the creases whose
    realised sense differs from it (concave spots); plus the topology's labels
    and quality numbers (max_edge_strain: max |l_flat - l_folded| / l_folded).
    folded_mm is the realised folded form (design.realise): the designed one
    where its development is within the strain budget, otherwise the nearest
    folded state whose development is; designed_max_edge_strain is the best
    development's strain against the designed form, max_fold_deviation_mm the
    largest distance between realised and designed vertices.
    """

    topology: FlatTopology
    flat_mm: np.ndarray
    folded_mm: np.ndarray
    assignment: np.ndarray
    fold_angle_deg: np.ndarray
    max_edge_strain: float
    mean_edge_strain: float
    n_fold_sign_mismatch: int
    min_flat_face_area_mm2: float
    designed_max_edge_strain: float = 0.0
    max_fold_deviation_mm: float = 0.0
    yoshimura_assignment: np.ndarray | None = None

    @property
    def faces(self) -> np.ndarray:
        return self.topology.faces

    @property
    def edges(self) -> np.ndarray:
        return self.topology.edges


# -- development ---------------------------------------------------------------------
def _place_third(p: np.ndarray, q: np.ndarray, d_p: float, d_q: float) -> np.ndarray:
    """The point at distances d_p from p and d_q from q, left of the directed line p -> q."""
    base = q - p
    ell = float(np.hypot(*base))
    e = base / ell
    x = (d_p ** 2 - d_q ** 2 + ell ** 2) / (2.0 * ell)
    h = np.sqrt(max(d_p ** 2 - x ** 2, 0.0))
    return p + x * e + h * np.array([-e[1], e[0]])


def bfs_layout(faces: np.ndarray, lengths: dict, n_vertices: int) -> np.ndarray:
    """Triangle-by-triangle unfolding (faces in strip order), each face CCW."""
    pos = np.full((n_vertices, 2), np.nan)
    a, b = faces[0][0], faces[0][1]
    pos[a] = (0.0, 0.0)
    pos[b] = (lengths[(min(a, b), max(a, b))], 0.0)
    known = np.zeros(n_vertices, dtype=bool)
    known[[a, b]] = True
    L = lambda u, v: lengths[(min(u, v), max(u, v))]  # noqa: E731
    pending = list(range(len(faces)))
    while pending:
        rest = []
        for f in pending:
            tri = faces[f]
            k = ~known[tri]
            if k.sum() == 0:
                continue
            if k.sum() > 1:
                rest.append(f)
                continue
            m = int(np.flatnonzero(k)[0])
            w, p, q = tri[m], tri[(m + 1) % 3], tri[(m + 2) % 3]
            # CCW (p, q, w): w lies left of p -> q
            pos[w] = _place_third(pos[p], pos[q], L(w, p), L(w, q))
            known[w] = True
        if len(rest) == len(pending):
            raise RuntimeError("flat pattern: faces not connected")  # cannot happen for the strip
        pending = rest
    return pos


def _strain_jacobian(p: np.ndarray, edges: np.ndarray, target: np.ndarray):
    """Edge strains r (E,) = |p_i - p_j| / L_ij - 1 and dr/dp (E, 2V)."""
    i, j = edges[:, 0], edges[:, 1]
    d = p[i] - p[j]
    ell = np.hypot(d[:, 0], d[:, 1])
    g = d / (ell * target)[:, None]
    rows = np.arange(len(edges))
    J = np.zeros((len(edges), 2 * len(p)))
    J[rows, 2 * i], J[rows, 2 * i + 1] = g[:, 0], g[:, 1]
    J[rows, 2 * j], J[rows, 2 * j + 1] = -g[:, 0], -g[:, 1]
    return ell / target - 1.0, J


def _refine(pos0: np.ndarray, edges: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Development that keeps every edge length as well as the folded form allows.

    A pure triangle-by-triangle unfolding pushes all of the folded form's
    residual non-developability into the last triangles placed.  First the
    sum of squared edge strains is minimised (Gauss-Newton via least_squares),
    then the worst strain itself (the quantity the target is on) by sequential
    linear programming with a trust region: min t s.t. |r + J dp| <= t.
    """
    from scipy.optimize import least_squares, linprog

    n_v = len(pos0)
    x = least_squares(lambda x: _strain_jacobian(x.reshape(n_v, 2), edges, target)[0], pos0.ravel(),
                      jac=lambda x: _strain_jacobian(x.reshape(n_v, 2), edges, target)[1],
                      method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200).x
    p = x.reshape(n_v, 2)
    r, J = _strain_jacobian(p, edges, target)
    worst, radius = float(np.abs(r).max()), FLAT_SLP_RADIUS_MM
    m = len(edges)
    c = np.zeros(2 * n_v + 1)
    c[-1] = 1.0
    ones = np.ones((m, 1))
    for _ in range(FLAT_SLP_ITERATIONS):
        if worst <= 1e-9 or radius < 1e-6:
            break
        bounds = [(-radius, radius)] * (2 * n_v) + [(0.0, None)]
        bounds[0] = bounds[1] = (0.0, 0.0)          # pin one vertex (gauge)
        lp = linprog(c, A_ub=np.block([[J, -ones], [-J, -ones]]), b_ub=np.concatenate([-r, r]),
                     bounds=bounds, method="highs")
        if lp.status != 0:
            break
        trial = p + lp.x[:-1].reshape(n_v, 2)
        r_t, J_t = _strain_jacobian(trial, edges, target)
        if np.abs(r_t).max() < worst:
            gain = worst - float(np.abs(r_t).max())
            p, r, J, worst = trial, r_t, J_t, float(np.abs(r_t).max())
            radius *= 1.5
            if gain < 1e-7:
                break
        else:
            radius *= 0.3
    return p


def orient_flat(flat: np.ndarray, topo: FlatTopology) -> np.ndarray:
    """Rigid motion to the contract's frame: x along the columns, ring 0 at the bottom, min at 0."""
    left = flat[topo.vertex_column == 0].mean(axis=0)
    right = flat[topo.vertex_column == topo.n].mean(axis=0)
    ang = np.arctan2(*(right - left)[::-1])
    c, s = np.cos(-ang), np.sin(-ang)
    out = (flat - left) @ np.array([[c, s], [-s, c]])
    return out - out.min(axis=0)


def crease_fold_angles_deg(vertices_mm: np.ndarray) -> np.ndarray:
    """Signed fold angles (k,) deg of the creases of folded vertices (ζ, n, 3) mm, no development.

    The same dihedral angles :func:`develop` assigns, taken on the given folded
    form (the designed polygons in the sweep) instead of the realised one, and
    without the outline.  The seam's ring creases appear twice (column 0 and the
    overlap column), which leaves extremes unchanged.  About 0.2 ms a design.
    """
    P = np.asarray(vertices_mm, dtype=np.float64)
    topo = flat_topology(*P.shape[:2])
    angle = fold_angles(P.reshape(-1, 3)[topo.vertex_folded], topo.faces, topo.edges, topo.edge_faces)
    return angle[~topo.edge_border]


def yoshimura_assignment(topo: FlatTopology) -> np.ndarray:
    """The pattern's nominal senses (E,): rings 'V' (they rest on the arm), band diagonals 'M', outline 'B'."""
    return np.where(topo.edge_border, "B", np.where(topo.edge_ring, "V", "M"))


def assign_creases(fold_angle_deg: np.ndarray, border: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Assignment (E,) and fold angle (E,) deg from the signed fold angles of the folded form.

    fold_angle_deg (E,): valley positive (design.fold_file.fold_angles); border (E,) bool.
    'V' where the angle is >= FLAT_CREASE_TOL_DEG, 'M' where <= -FLAT_CREASE_TOL_DEG,
    'F' (angle set to 0) in between, 'B' (angle 0) on the outline: the FOLD file's
    assignment, its edges_foldAngle sign and the SVG's groups then state the one
    sense in which the sheet really folds.
    """
    angle = np.where(border, 0.0, np.asarray(fold_angle_deg, dtype=np.float64))
    flat = ~border & (np.abs(angle) < FLAT_CREASE_TOL_DEG)
    angle = np.where(flat, 0.0, angle)
    assignment = np.where(border, "B", np.where(flat, "F", np.where(angle > 0, "V", "M")))
    return assignment, angle


def develop(vertices_mm: np.ndarray, strain_budget: float | None = FLAT_STRAIN_BUDGET,
            refine=None) -> FlatPattern:
    """Flat pattern with the overlap column for folded vertices (ζ, n, 3) mm.

    strain_budget: the largest edge strain left between the flat pattern and
    the folded form it reports (design.realise); None keeps the designed form
    and reports the best development's strain against it.  refine: None, or
    a callable (designed (Vf, 3), realised (Vf, 3), flat (V, 2), topology,
    budget) -> (folded (Vf, 3), flat (V, 2)) that moves the realised form
    further within the budget (design.fit.refine_to_arm: out of the arm);
    its result is the folded form reported, and max_fold_deviation_mm
    measures it against the design.

    Crease assignment: the sense in which the reported (realised) folded form
    folds each crease, from the sign of its dihedral angle (FOLD: valley
    positive; :func:`assign_creases`), so the FOLD file and the SVG fold the
    way the sheet does.  Nominally (yoshimura_assignment) ring edges are
    valleys (they rest on the arm) and band diagonals mountains, the
    diagonal between the last regular column and the overlap column included
    (it is the seam's crease once closed); where the optimised form is
    concave a crease folds the other way, counted in n_fold_sign_mismatch.
    The outline (rings 0 and ζ-1, the free seam diagonals of column 0 and of
    the overlap column's far side) is border.
    """
    P = np.asarray(vertices_mm, dtype=np.float64)
    zeta, n = P.shape[:2]
    topo = flat_topology(zeta, n)
    folded = P.reshape(-1, 3)[topo.vertex_folded]
    ei, ej = topo.edges[:, 0], topo.edges[:, 1]
    target = np.linalg.norm(folded[ei] - folded[ej], axis=1)
    lengths = {(int(a), int(b)): float(t) for (a, b), t in zip(topo.edges, target)}
    from design.optimize import single_blas_thread

    with single_blas_thread():   # small matrices: threads only wait for each other
        flat = _refine(bfs_layout(topo.faces, lengths, len(folded)), topo.edges, target)
        designed_strain = float(np.abs(np.linalg.norm(flat[ei] - flat[ej], axis=1) / target - 1.0).max())
        deviation = 0.0
        if strain_budget is not None and designed_strain > strain_budget:
            real = realise(P.reshape(-1, 3), flat, topo.edges, topo.vertex_folded, strain_budget)
            folded, flat, deviation = real.folded_mm[topo.vertex_folded], real.flat_mm, real.max_deviation_mm
            target = np.linalg.norm(folded[ei] - folded[ej], axis=1)
        if refine is not None:
            X = np.empty((zeta * n, 3))
            X[topo.vertex_folded] = folded
            X, flat = refine(P.reshape(-1, 3), X, flat, topo,
                             FLAT_STRAIN_BUDGET if strain_budget is None else strain_budget)
            folded = X[topo.vertex_folded]
            deviation = float(np.linalg.norm(X - P.reshape(-1, 3), axis=1).max())
            target = np.linalg.norm(folded[ei] - folded[ej], axis=1)
    flat = orient_flat(flat, topo)
    l_flat = np.linalg.norm(flat[ei] - flat[ej], axis=1)
    strain = np.abs(l_flat - target) / target
    tri = flat[topo.faces]
    area = 0.5 * ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
                  - (tri[:, 1, 1] - tri[:, 0, 1]) * (tri[:, 2, 0] - tri[:, 0, 0]))
    nominal = yoshimura_assignment(topo)
    assignment, angle = assign_creases(fold_angles(folded, topo.faces, topo.edges, topo.edge_faces),
                                       topo.edge_border)
    mismatch = int(np.sum((nominal != "B") & (assignment != nominal)))
    return FlatPattern(topology=topo, flat_mm=flat, folded_mm=folded, assignment=assignment,
                       fold_angle_deg=angle, max_edge_strain=float(strain.max()),
                       mean_edge_strain=float(strain.mean()), n_fold_sign_mismatch=mismatch,
                       min_flat_face_area_mm2=float(area.min()), designed_max_edge_strain=designed_strain,
                       max_fold_deviation_mm=float(deviation), yoshimura_assignment=nominal)
