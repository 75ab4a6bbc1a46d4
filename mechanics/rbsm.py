r"""A reduced stiffness model of the folded orthosis: rigid panels joined by elastic crease strips.

This is the rigid-body-spring model of Kawai (1978, Nucl. Eng. Des. 48:207-229) applied to a
thick origami tube, the reduced model the design sweep ranks designs with; the CalculiX model of
fabrication/stiffness is the reference it is validated against (docs/stiffness.md states its
error).  Each panel (a triangle of the crease pattern, overlap column included) is a rigid body
with six degrees of freedom, its displacement at a point x (mm, world) ``u(x) = t + r x x``.
Each crease is a strip of compliant material of thickness H (the hinge's bending thickness) and
width w between its two panels, lumped on the crease line and integrated along it by two-point
Gauss quadrature.  Per unit length of crease, with E' = E / (1 - nu^2) (plane strain: the strip
is long along its crease), the strip resists the relative displacement of its panels

* across the crease, in the sheet: ``E' H / w`` (the membrane's stretch, which governs),
* along the crease (in-plane shear): ``G H / w``,
* out of the sheet (a clamped-clamped strip in bending): ``E' H^3 / w^3``,

and their relative rotation about the crease line with ``E' H^3 / (12 w)``.  The overlap
column's panels are tied to the panels they lie on at their centroids (the closure's fasteners).
The panels within ``held_mm`` of the proximal end (centroid or an edge) are fixed, those within
``held_mm`` of the distal end form one rigid body (the hand), as in the FE model.  Units: mm, N, MPa; compliances in rad per N·mm.

Everything is vectorised over B designs of one (ζ, n) topology: a dense (B, N, N) system with
N = 6 (F + 1), solved for three unit moments at once.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

PENALTY = 1e6          # held and tied degrees of freedom: this many times the largest crease stiffness
GAUSS = np.array([0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0)])   # two-point rule on [0, 1]


def _skew(x: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) with skew(x) @ y = x x y."""
    z = np.zeros(x.shape[:-1])
    return np.stack([np.stack([z, -x[..., 2], x[..., 1]], -1), np.stack([x[..., 2], z, -x[..., 0]], -1),
                     np.stack([-x[..., 1], x[..., 0], z], -1)], -2)


def _scatter(pairs: np.ndarray, n_dof: int) -> sparse.csr_matrix:
    """(P, 2) body pairs -> sparse (P * 144, N^2): scatters each pair's 12 x 12 block into the flat matrix."""
    a, b = pairs[:, 0], pairs[:, 1]
    dof = np.concatenate([6 * a[:, None] + np.arange(6), 6 * b[:, None] + np.arange(6)], axis=1)   # (P, 12)
    rows = dof[:, :, None] * n_dof + dof[:, None, :]
    lin = rows.reshape(-1)
    return sparse.csr_matrix((np.ones(len(lin)), (np.arange(len(lin)), lin)), shape=(len(lin), n_dof * n_dof))


def _pair_blocks(k6: np.ndarray) -> np.ndarray:
    """(B, P, 6, 6) joint stiffness -> (B, P, 12, 12) [[k, -k], [-k, k]]."""
    return np.concatenate([np.concatenate([k6, -k6], -1), np.concatenate([-k6, k6], -1)], -2)


def wrist_compliance(vertices_mm: np.ndarray, faces: np.ndarray, edges: np.ndarray, edge_faces: np.ndarray,
                     width_mm: np.ndarray, young_mpa: float, poisson: float, hinge_thickness_mm: float,
                     overlap_ties: np.ndarray, held_mm: float = 30.0,
                     long_axis: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Rotation of the hand end under unit moments, for B designs of one topology.

    vertices_mm (B, V, 3): the folded positions of the pattern's vertices (world mm); faces (F, 3);
    edges (E, 2) and edge_faces (E, 2) (-1: border, not a crease); width_mm (B, E) crease widths;
    overlap_ties (T, 2) face pairs (overlap face, face under it) tied at the first's centroid;
    long_axis (B, 3): the arm's axis (unit; default: the vertices' principal axis, right only
    for a tube longer than it is wide).
    Returns ``bending_max`` (B,) the largest bending compliance over all axes across the arm,
    ``bending_min`` (B,) the smallest, ``torsion`` (B,) about the long axis (rad per N·mm), and
    ``long_axis`` (B, 3).
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    B, F = v.shape[0], len(faces)
    N = 6 * (F + 1)                                # the faces, then the hand's rigid body
    cent = v[:, faces].mean(axis=2)                # (B, F, 3)
    # the long axis: first to last ring (the vertices' extreme ends along the tube's principal axis)
    mean = v.mean(axis=1, keepdims=True)
    if long_axis is None:
        _, _, vt = np.linalg.svd(v - mean, full_matrices=False)
        axis = vt[:, 0]
    else:
        axis = np.asarray(long_axis, dtype=np.float64).reshape(B, 3)
        axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    s_v = np.einsum("bvi,bi->bv", v - mean, axis)
    s_f = np.einsum("bfi,bi->bf", cent - mean, axis)
    lo, hi = s_v.min(axis=1, keepdims=True), s_v.max(axis=1, keepdims=True)
    # a face is held (or the hand's) when its centroid, or one of its edges, lies within held_mm of
    # the end: the FE holds the nodes there, and an end band longer than held_mm still has its
    # faces on the end ring held
    near_lo = (s_v <= lo + held_mm)[:, faces].sum(axis=2) >= 2
    near_hi = (s_v >= hi - held_mm)[:, faces].sum(axis=2) >= 2
    held = (s_f <= lo + held_mm) | near_lo
    hand = ((s_f >= hi - held_mm) | near_hi) & ~held

    crease = np.flatnonzero(edge_faces[:, 1] >= 0)
    f, g = edge_faces[crease, 0], edge_faces[crease, 1]
    p0, p1 = v[:, edges[crease, 0]], v[:, edges[crease, 1]]             # (B, C, 3)
    d = p1 - p0
    L = np.linalg.norm(d, axis=2)
    s = d / L[..., None]
    nf = np.cross(v[:, faces[f, 1]] - v[:, faces[f, 0]], v[:, faces[f, 2]] - v[:, faces[f, 0]])
    ng = np.cross(v[:, faces[g, 1]] - v[:, faces[g, 0]], v[:, faces[g, 2]] - v[:, faces[g, 0]])
    m = nf / np.linalg.norm(nf, axis=2, keepdims=True) + ng / np.linalg.norm(ng, axis=2, keepdims=True)
    m -= s * np.einsum("bci,bci->bc", m, s)[..., None]
    m /= np.linalg.norm(m, axis=2, keepdims=True)
    nrm = np.cross(s, m)
    w = np.asarray(width_mm, dtype=np.float64)[:, crease]
    H = float(hinge_thickness_mm)
    e_plane = young_mpa / (1.0 - poisson ** 2)
    shear = young_mpa / (2.0 * (1.0 + poisson))
    k_n, k_s, k_z = e_plane * H / w, shear * H / w, e_plane * H ** 3 / w ** 3
    k_rot = e_plane * H ** 3 / (12.0 * w)
    D = (k_n[..., None, None] * np.einsum("bci,bcj->bcij", nrm, nrm)
         + k_s[..., None, None] * np.einsum("bci,bcj->bcij", s, s)
         + k_z[..., None, None] * np.einsum("bci,bcj->bcij", m, m))      # (B, C, 3, 3) per length
    k6 = np.zeros(D.shape[:2] + (6, 6))
    for q in GAUSS:
        x = p0 + q * d
        Bq = np.concatenate([np.broadcast_to(np.eye(3), x.shape[:2] + (3, 3)), -_skew(x)], axis=-1)   # (B, C, 3, 6)
        k6 += 0.5 * L[..., None, None] * np.einsum("bcki,bckl,bclj->bcij", Bq, D, Bq)
    k6[..., 3:, 3:] += (k_rot * L)[..., None, None] * np.einsum("bci,bcj->bcij", s, s)
    big = PENALTY * float(np.max(k6[..., :3, :3]))

    # overlap ties at the overlap face's centroid: translations and rotations (a fastener's clamped ring)
    ot = np.asarray(overlap_ties, dtype=np.int64).reshape(-1, 2)
    xt = cent[:, ot[:, 0]]
    Bt = np.concatenate([np.broadcast_to(np.eye(3), xt.shape[:2] + (3, 3)), -_skew(xt)], axis=-1)
    kt = big * np.einsum("btki,btkj->btij", Bt, Bt)
    kt[..., 3:, 3:] += big * 1e2 * np.eye(3)

    pairs = np.concatenate([np.stack([f, g], 1), ot])
    blocks = np.concatenate([_pair_blocks(k6), _pair_blocks(kt)], axis=1)            # (B, P, 12, 12)
    K = (_scatter(pairs, N).T @ blocks.reshape(B, -1).T).T.reshape(B, N, N)
    # held faces to the ground, the hand's faces to its rigid body (the last six dofs)
    dof = 6 * np.arange(F)[:, None] + np.arange(6)
    hb = 6 * F + np.arange(6)
    bi, fi = np.nonzero(held)
    rows = dof[fi]                                                            # (H, 6)
    np.add.at(K, (bi[:, None], rows, rows), big)
    bi, fi = np.nonzero(hand)
    i6, h6 = dof[fi], np.broadcast_to(hb, (len(fi), 6))
    for r, c, sign in ((i6, i6, 1.0), (h6, h6, 1.0), (i6, h6, -1.0), (h6, i6, -1.0)):
        np.add.at(K, (bi[:, None], r, c), sign * big)
    # unit moments (N·mm) on the hand's rotation about two axes across the arm and the long axis
    e1 = np.cross(axis, np.where(np.abs(axis[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(axis, e1)
    frame = np.stack([e1, e2, axis], axis=2)                                          # (B, 3, 3) columns
    rhs = np.zeros((B, N, 3))
    rhs[:, 6 * F + 3:, :] = frame
    u = np.linalg.solve(K, rhs)
    C = np.einsum("bik,bij->bkj", frame, u[:, 6 * F + 3:, :])                          # (B, 3, 3) frame compliance
    Cb = 0.5 * (C[:, :2, :2] + np.transpose(C[:, :2, :2], (0, 2, 1)))
    ev = np.linalg.eigvalsh(Cb)
    return {"bending_max": ev[:, -1], "bending_min": ev[:, 0], "torsion": C[:, 2, 2], "long_axis": axis,
            "held_faces": held.sum(1), "hand_faces": hand.sum(1)}
