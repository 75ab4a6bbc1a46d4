r"""Fold the solid print and look: every rigid panel, with its thickness, in its folded pose.

Each face f of the crease pattern moves from the flat pattern frame to the folded form by a
rigid motion x -> R_f x + T_f (R_f (3, 3), T_f (3,), mm), the least-squares (Kabsch) fit of
its flat corners (z = 0) onto its foldedForm corners.  The flat +z axis (the thickness,
towards the outer side) goes to the face's outward normal, so the panel's inner face lies
on the folded face and the panel stands outside it, as printed.  The overlap column is
worn over the column it closes onto, so its panels are lifted by one sheet thickness along
their normal (their inner face rests on the outer face of the layer below).  That second
layer cannot follow the first exactly (around a mountain it would need more length, in a
valley less): it stands off where it must, and its fit is the closure's.  So the overlap
panels are drawn but left out of the collision check; every panel of the sheet proper is
in it, including the faces on either side of the seam the overlap column continues.

Three checks of the folded solid (docs/fabrication_mechanics.md):

1. Panel collisions.  Every pair of panel pieces whose folded bounding boxes meet is
   tested: the penetration depth of their convex hulls by the separating-axis theorem
   (the smallest overlap of their projections over the hulls' face normals and the cross
   products of their edges: the exact minimum translation distance of two convex solids),
   and, where that is positive, the volume of the intersection of the pieces themselves
   (manifold3d).  A pair collides when both exceed PENETRATION_TOL_MM and
   INTERSECTION_VOLUME_TOL_MM3.  Pairs that share a crease are tested like any other: the
   crease material between them is compliant, the panels are not.  Overlap-column panels
   are not tested (see above).
2. Crease strains, from the hinge model (mechanics/hinge.py), at the widths printed.
3. Arm intrusion.  Every cloud point is written in the frame of each (non-overlap) folded
   face it is near: height z above the inner face along the outward normal and its flat
   position.  A point within the face's flat triangle, inside the printed sheet (not in a
   thumb hole or closure hole) and at 0 < z <= t lies inside the sheet's material: the
   inner face cuts z deep into the body there.  Points beyond the outer face (z > t) are
   not counted: they are body parts outside the orthosis (a thumb along its outside), and
   a body part that passes through the sheet crosses the layer 0 < z <= t on its way, so
   the depth reported is capped at t.  The whole cloud is used, thumb included: a thumb
   crossing the sheet where there is no hole shows as depths up to t.  The depth reported
   is that of the (STRAY_POINTS + 1)-th deepest point, so that a handful of stray
   reconstruction points do not decide it; the deepest is kept too.  The tolerance must be
   below t, or the check could not fail.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from manifold3d import CrossSection, Manifold

from fabrication.embody import Embodiment
from design.fold_file import CreasePattern
from pipeline.log import get_logger

log = get_logger("fabrication.folded_solid")

PENETRATION_TOL_MM = 0.05          # panels meeting at the design angle touch; deeper than this is a collision
INTERSECTION_VOLUME_TOL_MM3 = 1e-3
AABB_PAD_MM = 1e-3
STRAY_POINTS = 4                   # the intrusion reported is the depth of the (STRAY_POINTS + 1)-th deepest
                                   # point: a few stray points of a reconstructed cloud do not fail a design


@dataclass
class FoldedPanels:
    """Panel pieces in their folded pose (world mm).

    face (P,) int: the face each piece belongs to; solids: list of P Manifolds (world frame);
    hull_vertices: list of P (k, 3) arrays (convex hull vertices, world); R (F, 3, 3), T (F, 3):
    the rigid motion of every face (flat pattern frame -> world), lift_mm (F,): the offset
    along the normal already applied to overlap faces.
    """

    face: np.ndarray
    solids: list
    hull_vertices: list
    R: np.ndarray
    T: np.ndarray
    lift_mm: np.ndarray
    intrusion_points_mm: np.ndarray | None = None   # (K, 3) cloud points beyond the intrusion tolerance


def face_motions(pattern: CreasePattern) -> tuple[np.ndarray, np.ndarray]:
    """Rigid motions (R (F, 3, 3), T (F, 3)) taking each face's flat corners (z = 0) onto its
    folded corners in the least-squares sense (Kabsch, det R = +1)."""
    flat = np.concatenate([pattern.flat_triangles(), np.zeros((pattern.n_faces, 3, 1))], axis=2)   # (F, 3, 3)
    fold = pattern.folded_triangles()
    cf, cF = flat.mean(axis=1), fold.mean(axis=1)
    a, b = flat - cf[:, None], fold - cF[:, None]
    # a planar triangle leaves the normal free: add the normals (scaled) as a fourth point pair
    na = np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0])
    nb = np.cross(b[:, 1] - b[:, 0], b[:, 2] - b[:, 0])
    scale = np.sqrt(np.linalg.norm(na, axis=1) * np.linalg.norm(nb, axis=1))[:, None]
    na = na / np.maximum(np.linalg.norm(na, axis=1, keepdims=True), 1e-300) * np.sqrt(scale)
    nb = nb / np.maximum(np.linalg.norm(nb, axis=1, keepdims=True), 1e-300) * np.sqrt(scale)
    A = np.concatenate([a, na[:, None]], axis=1)
    B = np.concatenate([b, nb[:, None]], axis=1)
    H = np.einsum("fki,fkj->fij", A, B)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("fij,fjk->fik", U, Vt)))
    D = np.zeros_like(H)
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.einsum("fji,fjk,fkl->fil", Vt, D, np.transpose(U, (0, 2, 1)))
    T = cF - np.einsum("fij,fj->fi", R, cf)
    return R, T


def _points_in_triangles(xy: np.ndarray, tri: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """(K,) bool: point k (K, 2) inside triangle k (K, 3, 2) (closed, CCW)."""
    def cross(o, p, q):
        return (p[:, 0] - o[:, 0]) * (q[:, 1] - o[:, 1]) - (p[:, 1] - o[:, 1]) * (q[:, 0] - o[:, 0])
    return ((cross(tri[:, 0], tri[:, 1], xy) >= -eps) & (cross(tri[:, 1], tri[:, 2], xy) >= -eps)
            & (cross(tri[:, 2], tri[:, 0], xy) >= -eps))


def points_in_cross_section(cs: CrossSection, xy: np.ndarray) -> np.ndarray:
    """(K,) bool: points (K, 2) inside ``cs`` (even-odd over its contours, as its holes are)."""
    inside = np.zeros(len(xy), dtype=bool)
    if len(xy) == 0:
        return inside
    for c in cs.to_polygons():
        c = np.asarray(c, dtype=np.float64)
        a, b = c, np.roll(c, -1, axis=0)
        y = xy[:, 1][:, None]
        crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (b[None, :, 1] - a[None, :, 1])
        inside ^= (np.count_nonzero(crosses & (xy[:, 0][:, None] < x_at), axis=1) % 2).astype(bool)
    return inside


def _affine(R: np.ndarray, T: np.ndarray) -> np.ndarray:
    return np.concatenate([R, T[:, None]], axis=1)


def fold_panels(pattern: CreasePattern, emb: Embodiment) -> FoldedPanels:
    """Split the panel body into its pieces, assign each to its face and move it into its
    folded pose (overlap faces lifted by one sheet thickness)."""
    R, T = face_motions(pattern)
    t = float(emb.thickness_mm)
    lift = np.where(pattern.face_overlap, t, 0.0)
    T = T + R[:, :, 2] * lift[:, None]
    pieces = emb.panels.manifold.decompose()
    tri = pattern.flat_triangles()
    faces, solids, hulls = [], [], []
    probe = np.array([np.asarray(p.to_mesh().vert_properties)[0, :2] for p in pieces]) if pieces else np.zeros((0, 2))
    for k, piece in enumerate(pieces):
        inside = _points_in_triangles(np.repeat(probe[k][None], len(tri), 0), tri)
        f = int(np.flatnonzero(inside)[0]) if inside.any() else -1
        if f < 0:
            raise RuntimeError("folded solid: a panel piece lies outside every face of the flat pattern")
        moved = piece.transform(_affine(R[f], T[f]))
        faces.append(f)
        solids.append(moved)
        hulls.append(np.asarray(moved.hull().to_mesh().vert_properties, dtype=np.float64)[:, :3])
    return FoldedPanels(np.asarray(faces, dtype=np.int64), solids, hulls, R, T, lift)


def _hull_axes(verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(face normals (k, 3), edge directions (m, 3)) of the convex hull of ``verts``."""
    mesh = Manifold.hull_points(np.ascontiguousarray(verts)).to_mesh()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(mesh.tri_verts, dtype=np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    e = np.concatenate([v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 1]], v[f[:, 0]] - v[f[:, 2]]])
    e /= np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-300)
    return np.unique(np.round(n, 9), axis=0), np.unique(np.round(e * np.sign(e[:, :1] + 1e-12), 9), axis=0)


def penetration_depth_mm(va: np.ndarray, vb: np.ndarray) -> float:
    """Penetration depth (mm) of the convex hulls of point sets va (n, 3), vb (m, 3): the
    smallest projection overlap over the separating-axis candidates (face normals of both,
    cross products of their edges); <= 0 when they are apart (minus the gap along that axis)."""
    na, ea = _hull_axes(va)
    nb, eb = _hull_axes(vb)
    cross = np.cross(ea[:, None, :], eb[None, :, :]).reshape(-1, 3)
    norm = np.linalg.norm(cross, axis=1)
    axes = np.concatenate([na, nb, cross[norm > 1e-6] / norm[norm > 1e-6, None]])
    pa, pb = va @ axes.T, vb @ axes.T
    overlap = np.minimum(pa.max(axis=0) - pb.min(axis=0), pb.max(axis=0) - pa.min(axis=0))
    return float(overlap.min())


def panel_collisions(pattern: CreasePattern, folded: FoldedPanels, which: str = "sheet") -> list[dict]:
    """Every colliding pair of folded panel pieces: [{faces, shared_edge, penetration_mm,
    volume_mm3}] (shared_edge: the crease between them, or None), deepest first.  which: "sheet"
    the pairs of the sheet proper (the check); "overlap" the pairs with an overlap piece in them
    (counted beside it, fabrication/crease_extras.py)."""
    boxes = np.array([np.concatenate([h.min(axis=0), h.max(axis=0)]) for h in folded.hull_vertices]).reshape(-1, 6)
    lo, hi = boxes[:, :3] - AABB_PAD_MM, boxes[:, 3:] + AABB_PAD_MM
    meet = np.all((lo[:, None] <= hi[None]) & (lo[None] <= hi[:, None]), axis=2)
    ii, jj = np.nonzero(np.triu(meet, 1))
    over = pattern.face_overlap[folded.face]
    either = over[ii] | over[jj]
    keep = (folded.face[ii] != folded.face[jj]) & (either if which == "overlap" else ~either)
    ii, jj = ii[keep], jj[keep]
    edge_of = {}
    for e, (f0, f1) in enumerate(pattern.edge_faces):
        if f1 >= 0:
            edge_of[(min(f0, f1), max(f0, f1))] = e
    out = []
    for i, j in zip(ii.tolist(), jj.tolist()):
        depth = penetration_depth_mm(folded.hull_vertices[i], folded.hull_vertices[j])
        if depth <= PENETRATION_TOL_MM:
            continue
        vol = float((folded.solids[i] ^ folded.solids[j]).volume())
        if vol <= INTERSECTION_VOLUME_TOL_MM3:
            continue
        fi, fj = int(folded.face[i]), int(folded.face[j])
        out.append({"faces": [min(fi, fj), max(fi, fj)], "shared_edge": edge_of.get((min(fi, fj), max(fi, fj))),
                    "penetration_mm": depth, "volume_mm3": vol})
    return sorted(out, key=lambda c: -c["penetration_mm"])


def arm_intrusion(pattern: CreasePattern, emb: Embodiment, R: np.ndarray, T: np.ndarray, points_mm: np.ndarray,
                  search_mm: float | None = None) -> dict:
    """How far cloud points (N, 3) world mm lie outside the inner face of the folded sheet,
    within ``search_mm`` of it (default: the sheet thickness, i.e. inside its material).

    Returns {"max_mm", "face", "point_mm" (the deepest point), "depths" (K,), "faces" (K,),
    "index" (K,) (every point outside an inner face, deepest first; a point near two faces
    may appear twice)}; max_mm 0.0 when no point lies outside.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points_mm, dtype=np.float64)
    out = {"max_mm": 0.0, "face": None, "point_mm": None, "depths": np.zeros(0), "faces": np.zeros(0, dtype=np.int64),
           "index": np.zeros(0, dtype=np.int64)}
    if len(pts) == 0:
        return out
    search_mm = float(emb.thickness_mm) if search_mm is None else float(search_mm)
    tree = cKDTree(pts)
    tri = pattern.flat_triangles()
    centre = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)
    base = np.flatnonzero(~pattern.face_overlap)
    centre3 = np.einsum("fij,fj->fi", R[base], np.concatenate([centre[base], np.zeros((len(base), 1))], 1)) + T[base]
    near = tree.query_ball_point(centre3, radius[base] + search_mm)
    cand_p, cand_f = [], []
    for f, idx in zip(base, near):
        if not idx:
            continue
        idx = np.asarray(idx, dtype=np.int64)
        local = (pts[idx] - T[f]) @ R[f]                          # R^T (p - T): flat frame, z = height
        hit = (local[:, 2] > 0.0) & (local[:, 2] <= search_mm)
        hit[hit] = _points_in_triangles(local[hit, :2], np.repeat(tri[f][None], int(hit.sum()), 0))
        cand_p.append(np.column_stack([idx[hit], local[hit]]))
        cand_f.append(np.full(int(hit.sum()), f))
    if not cand_p or sum(len(c) for c in cand_p) == 0:
        return out
    cand = np.concatenate(cand_p)
    faces = np.concatenate(cand_f)
    in_sheet = points_in_cross_section(emb.sheet, cand[:, 1:3])
    cand, faces = cand[in_sheet], faces[in_sheet]
    if len(cand) == 0:
        return out
    order = np.argsort(-cand[:, 3])
    cand, faces = cand[order], faces[order]
    k = 0
    out.update({"max_mm": float(cand[k, 3]), "face": int(faces[k]), "point_mm": pts[int(cand[k, 0])].tolist(),
                "depths": cand[:, 3], "faces": faces, "index": cand[:, 0].astype(np.int64)})
    return out


def folded_solid_check(pattern: CreasePattern, emb: Embodiment, points_mm: np.ndarray | None,
                       intrusion_tolerance_mm: float, logger: logging.Logger = log) -> tuple[dict, FoldedPanels]:
    """Fold the panel body and check collisions and arm intrusion.  Returns (summary dict, FoldedPanels).

    summary: {"panel_collisions" (count), "max_penetration_mm", "max_arm_intrusion_mm" (None
    without a cloud), "arm_intrusion_tolerance_mm", "ok", "collisions" (up to 10 worst),
    "arm_intrusion" {...}}.
    """
    folded = fold_panels(pattern, emb)
    collisions = panel_collisions(pattern, folded)
    summary = {"panel_collisions": len(collisions),
               "panel_pieces": len(folded.solids),
               "overlap_pieces_not_checked": int(pattern.face_overlap[folded.face].sum()),
               "max_penetration_mm": round(max((c["penetration_mm"] for c in collisions), default=0.0), 4),
               "penetration_tolerance_mm": PENETRATION_TOL_MM,
               "collisions": [{**c, "penetration_mm": round(c["penetration_mm"], 4), "volume_mm3": round(c["volume_mm3"], 4)}
                              for c in collisions[:10]],
               "arm_intrusion_tolerance_mm": intrusion_tolerance_mm}
    if points_mm is not None:
        ai = arm_intrusion(pattern, emb, folded.R, folded.T, points_mm)
        depth = float(ai["depths"][STRAY_POINTS]) if len(ai["depths"]) > STRAY_POINTS else 0.0
        beyond = ai["depths"] > intrusion_tolerance_mm
        summary["max_arm_intrusion_mm"] = round(depth, 4)
        summary["arm_intrusion"] = {
            "deepest_point_mm": round(ai["max_mm"], 4), "stray_points_ignored": STRAY_POINTS,
            "points_checked": int(len(points_mm)), "points_outside_inner_face": int(len(ai["depths"])),
            "points_beyond_tolerance": int(beyond.sum()),
            "faces_beyond_tolerance": sorted({int(f) for f in ai["faces"][beyond]}),
            "worst_face": ai["face"], "worst_point_mm": None if ai["point_mm"] is None else np.round(ai["point_mm"], 3).tolist(),
            "search_mm": float(emb.thickness_mm)}
        arm_ok = depth <= intrusion_tolerance_mm
        folded.intrusion_points_mm = points_mm[ai["index"][beyond]] if len(ai["depths"]) else np.zeros((0, 3))
    else:
        summary["max_arm_intrusion_mm"] = None
        summary["arm_intrusion"] = {"points_checked": 0, "reason": "no cloud given"}
        arm_ok = True
    summary["ok"] = bool(not collisions and arm_ok)
    logger.info("folded solid: %d panel pieces, %d colliding pair(s) (deepest %.3f mm), arm intrusion %s",
                len(folded.solids), len(collisions), summary["max_penetration_mm"],
                "not checked" if points_mm is None else f"{summary['max_arm_intrusion_mm']:.2f} mm")
    return summary, folded
