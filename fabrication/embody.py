"""Embodiment of the flat crease pattern: rigid panels hinged by compliant creases.

Rigid panels = every face inset on each side by half the width of the crease along it
(widths per crease, mechanics/hinge.py), VeroWhitePlus.  Two hinge cross-sections
(docs/fabrication_mechanics.md): ``full``, the paper's strained joint (§3.3), where the
compliant network = sheet (union of all faces) minus the panels, extruded to the same
height as the panels; and ``membrane``, where the compliant body (Agilus30Black) is a thin
layer 0 <= z <= h under the whole sheet and the panels sit on it, h <= z <= t, with open
grooves between them (bevelled where a valley needs it).  The sheet occupies
0 <= z <= thickness in the pattern frame, z = 0 being the inner (arm) side: the
thickness grows towards the outer side, as the paper's modified strained joint does,
so the crease lines of the folded form stay on the arm.  Cut-outs (thumb hole,
closure features) are subtracted from both bodies in 2D before extrusion.

Everything is built with manifold3d: 2D CrossSections (Clipper2) and Manifold
extrusion; the checks (validity, genus, intersection and union volumes) are manifold
booleans too.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from manifold3d import CrossSection, JoinType, Manifold, OpType

from fabrication.tolerances import (CIRCLE_SEGMENTS, CUT_CLEARANCE_MM, INTERSECTION_REL, MIN_EDGE_MM, MIN_PANEL_AREA_MM2,
                                    MIN_RIM_MM, UNION_REL)
from design.fold_file import CreasePattern
from mechanics.hinges import hinge_kind, hinge_kinds
from pipeline.log import get_logger

log = get_logger("fabrication.embody")

MITER_LIMIT = 2.0       # closings: Clipper2's default; larger limits grow needle spikes at reflex corners


@dataclass
class Body:
    """One printed body: a closed, oriented triangle mesh in the pattern frame.

    vertices_mm (N, 3) float64, triangles (M, 3) int64 (counter-clockwise seen from outside).
    """

    name: str
    manifold: Manifold
    vertices_mm: np.ndarray
    triangles: np.ndarray
    volume_mm3: float
    genus: int
    components: int


@dataclass
class Embodiment:
    """The two bodies and the 2D regions they were extruded from (pattern frame, mm)."""

    sheet: CrossSection            # outline of the printed sheet, cut-outs removed
    panels_2d: CrossSection
    creases_2d: CrossSection
    panels: Body
    creases: Body
    checks: dict = field(default_factory=dict)
    hinge_thickness_mm: float | None = None   # compliant thickness that bends (= thickness for a full hinge)
    thickness_mm: float | None = None
    widths_mm: np.ndarray | None = None       # (E,) crease width per edge (groove bottom)
    top_widths_mm: np.ndarray | None = None   # (E,) groove width at the panels' top face


def rim_for(cut: CrossSection, rim_mm: float) -> CrossSection:
    """The panel cut that goes with a sheet cut crossing panel walls: ``cut`` grown by
    max(rim_mm, MIN_RIM_MM), so the crease material lines the cut-out."""
    return offset(cut, max(rim_mm, MIN_RIM_MM))


def triangles_to_cross_section(tri_mm: np.ndarray) -> CrossSection:
    """Union of counter-clockwise triangles (F, 3, 2) mm as one CrossSection."""
    if len(tri_mm) == 0:
        return CrossSection()
    return CrossSection([np.ascontiguousarray(t, dtype=np.float64) for t in tri_mm])


def inset_triangles(tri_mm: np.ndarray, inset_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Every triangle (F, 3, 2) offset inwards by ``inset_mm`` (each side moved in parallel).

    The inward offset of a triangle is its homothetic copy about the incentre with ratio
    (r - inset) / r, r the inradius: identical to a mitred polygon offset, but exact and
    vectorised.  Returns (inset triangles (F, 3, 2), keep (F,) bool: inradius > inset).
    """
    incentre = incentres_mm(tri_mm)
    inradius = inradius_mm(tri_mm)
    keep = inradius > inset_mm
    ratio = np.where(keep, (inradius - inset_mm) / np.maximum(inradius, 1e-300), 0.0)
    out = incentre[:, None, :] + ratio[:, None, None] * (tri_mm - incentre[:, None, :])
    return out, keep


def inset_triangles_sides(tri_mm: np.ndarray, inset_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every triangle (F, 3, 2) with side k (corner k -> corner k+1) moved inwards in parallel by
    ``inset_mm[f, k]`` (F, 3) mm.  The result has sides parallel to the original, so it is a
    homothetic copy with ratio 1 - sum_k l_k d_k / (2 A) (l_k side lengths, A the area).
    Returns (inset triangles (F, 3, 2), keep (F,) bool: ratio > 0)."""
    tri = np.asarray(tri_mm, dtype=np.float64)
    d = np.broadcast_to(np.asarray(inset_mm, dtype=np.float64), tri.shape[:2])
    side = np.roll(tri, -1, axis=1) - tri                                   # (F, 3, 2): side k
    length = np.linalg.norm(side, axis=2)
    inward = np.stack([-side[..., 1], side[..., 0]], axis=-1) / np.maximum(length, 1e-300)[..., None]  # CCW: left
    c = np.einsum("fkj,fkj->fk", inward, tri) + d                           # offset lines n_k . x = c_k
    n_prev, c_prev = np.roll(inward, 1, axis=1), np.roll(c, 1, axis=1)      # side k-1 meets side k at corner k
    det = n_prev[..., 0] * inward[..., 1] - n_prev[..., 1] * inward[..., 0]
    x = (c_prev * inward[..., 1] - c * n_prev[..., 1]) / det
    y = (n_prev[..., 0] * c - inward[..., 0] * c_prev) / det
    area2 = np.abs(side[:, 0, 0] * side[:, 1, 1] - side[:, 0, 1] * side[:, 1, 0])
    ratio = 1.0 - (length * d).sum(axis=1) / np.maximum(area2, 1e-300)
    return np.stack([x, y], axis=-1), ratio > 1e-9


def face_edge_ids(pattern: CreasePattern) -> np.ndarray:
    """(F, 3) int: the edge index of side k (corner k -> corner k+1) of every face."""
    nv = len(pattern.flat_mm)
    key = np.minimum(pattern.edges[:, 0], pattern.edges[:, 1]) * nv + np.maximum(pattern.edges[:, 0], pattern.edges[:, 1])
    order = np.argsort(key)
    a, b = pattern.faces, np.roll(pattern.faces, -1, axis=1)
    he = np.minimum(a, b) * nv + np.maximum(a, b)
    return order[np.searchsorted(key[order], he)]


def side_insets_mm(pattern: CreasePattern, width_mm) -> np.ndarray:
    """(F, 3) mm: half the width of the crease along each face side; width_mm a scalar or (E,) per edge."""
    w = np.broadcast_to(np.asarray(width_mm, dtype=np.float64), (len(pattern.edges),))
    return 0.5 * w[face_edge_ids(pattern)]


def incentres_mm(tri_mm: np.ndarray) -> np.ndarray:
    """Incentres (F, 2) mm of triangles (F, 3, 2): corners weighted by the opposite side lengths."""
    p0, p1, p2 = tri_mm[:, 0], tri_mm[:, 1], tri_mm[:, 2]
    w = np.stack([np.linalg.norm(p2 - p1, axis=1), np.linalg.norm(p0 - p2, axis=1), np.linalg.norm(p1 - p0, axis=1)], 1)
    return np.einsum("fk,fkj->fj", w, tri_mm) / w.sum(axis=1, keepdims=True)


def inradius_mm(tri_mm: np.ndarray) -> np.ndarray:
    """Inradius (F,) mm of triangles (F, 3, 2): area / semi-perimeter."""
    p0, p1, p2 = tri_mm[:, 0], tri_mm[:, 1], tri_mm[:, 2]
    perimeter = (np.linalg.norm(p2 - p1, axis=1) + np.linalg.norm(p0 - p2, axis=1)
                 + np.linalg.norm(p1 - p0, axis=1))
    cross = (p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1]) - (p2[:, 0] - p0[:, 0]) * (p1[:, 1] - p0[:, 1])
    return np.abs(cross) / perimeter


def boundary_distance_mm(cs: CrossSection, points_mm: np.ndarray) -> float:
    """Smallest distance (mm) from points (K, 2) to the boundary of ``cs``."""
    segs = [np.asarray(c, dtype=np.float64) for c in cs.to_polygons()]
    if not segs or len(points_mm) == 0:
        return float("inf")
    a = np.concatenate(segs)
    b = np.concatenate([np.roll(c, -1, axis=0) for c in segs])
    ab = b - a
    t = np.einsum("ksj,sj->ks", points_mm[:, None, :] - a[None], ab) / np.maximum(np.einsum("sj,sj->s", ab, ab), 1e-300)
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return float(np.linalg.norm(points_mm[:, None, :] - closest, axis=-1).min())


def clear_of_points(cut: CrossSection, points_mm: np.ndarray, clearance_mm: float,
                    logger: logging.Logger = log, attempts: int = 6) -> CrossSection:
    """``cut`` grown by small steps until its boundary is at least ``clearance_mm`` from every
    point (K, 2).  A boundary a hair from a corner makes the booleans emit two vertices a hair
    apart, which float32 files then merge into a non-manifold edge."""
    grown = 0.0
    for _ in range(attempts):
        if boundary_distance_mm(cut, points_mm) >= clearance_mm:
            if grown:
                logger.info("embodiment: a cut-out passed within %.0e mm of a corner; grown by %.3f mm", clearance_mm, grown)
            return cut
        cut = cut.offset(2.0 * clearance_mm, JoinType.Miter, MITER_LIMIT)
        grown += 2.0 * clearance_mm
    raise RuntimeError(f"embodiment: a cut-out keeps passing within {clearance_mm} mm of a corner after growing "
                       f"it by {grown:.3f} mm")


def drop_small_islands(cs: CrossSection, min_area_mm2: float) -> tuple[CrossSection, CrossSection, int]:
    """Split ``cs`` into (pieces of at least ``min_area_mm2``, the smaller pieces, their count)."""
    pieces = cs.decompose()
    keep = [p for p in pieces if p.area() >= min_area_mm2]
    small = [p for p in pieces if p.area() < min_area_mm2]
    if not small:
        return cs, CrossSection(), 0
    union = lambda ps: CrossSection.batch_boolean(ps, OpType.Add) if ps else CrossSection()  # noqa: E731
    return union(keep), union(small), len(small)


def mesh_defects(vertices_mm: np.ndarray, triangles: np.ndarray) -> dict:
    """Defects of a triangle mesh as files store it (float32 positions, vertices merged by
    position, as an STL reader does): {"short_edges", "nonmanifold_edges", "degenerate_triangles"}.

    vertices_mm (N, 3), triangles (M, 3).  A mesh that is manifold by index can still fail
    here when two distinct vertices sit (almost) at the same place.
    """
    v32 = np.asarray(vertices_mm, dtype=np.float32)
    _, ids = np.unique(v32, axis=0, return_inverse=True)
    t = ids.reshape(-1)[np.asarray(triangles)]
    degenerate = (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 2] == t[:, 0])
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    he = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    length = np.linalg.norm(vertices_mm[he[:, 0]] - vertices_mm[he[:, 1]], axis=1)
    return {"short_edges": int((length < MIN_EDGE_MM).sum()), "nonmanifold_edges": int((counts != 2).sum()),
            "degenerate_triangles": int(degenerate.sum())}


def body_of(name: str, solid: Manifold, logger: logging.Logger = log) -> Body:
    status = solid.status()
    if status.name != "NoError":
        raise RuntimeError(f"embodiment: the {name} body is not a valid manifold ({status.name})")

    def arrays(s: Manifold):
        mesh = s.to_mesh()
        return np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64)

    verts, tris = arrays(solid)
    defects = mesh_defects(verts, tris)
    if any(defects.values()):
        # micro-edges from boolean intersection points a hair apart: collapse them (<= 1 um change)
        solid = solid.simplify(MIN_EDGE_MM)
        verts, tris = arrays(solid)
        after = mesh_defects(verts, tris)
        logger.info("embodiment: %s body: collapsed %d edge(s) shorter than %g mm (boolean crossings a hair "
                    "apart); now %s", name, defects["short_edges"], MIN_EDGE_MM, after)
        if after["nonmanifold_edges"] or after["degenerate_triangles"]:
            raise RuntimeError(f"embodiment: the {name} body has coincident vertices that make it non-manifold "
                               f"once written ({after})")
    return Body(name, solid, verts, tris, float(solid.volume()), int(solid.genus()),
                len(solid.decompose()))


def embody(pattern: CreasePattern, crease_width_mm, thickness_mm: float,
           sheet_cuts: CrossSection | None = None, panel_cuts: CrossSection | None = None,
           logger: logging.Logger = log, hinge_thickness_mm: float | None = None,
           top_width_mm=None, hinge: str | None = None) -> Embodiment:
    """Build the rigid panel body and the compliant crease body.

    crease_width_mm: width w of every crease, a scalar or (E,) per edge (border edges: the
    compliant rim along the sheet border is half their width).  Panels are inset from every
    face side by half the width of the crease along it.
    hinge_thickness_mm: the compliant layer under the panels, the hinge kind's
    compliant_layer_mm (mechanics/hinges): None for the paper's full-thickness joint (both
    bodies 0 <= z <= t, vertical walls); h < t for a membrane hinge: the compliant body is the
    whole sheet, 0 <= z <= h, and the panels sit on it, h <= z <= t, with open grooves between them.
    hinge: the kind's name for checks["hinge"]; None: the first registered kind (mechanics/hinges)
    with this cross-section (a compliant layer or none).
    top_width_mm: (E,) or scalar, membrane only: the groove width at the panels' top face
    (>= crease_width_mm); wider than the bottom, the panel walls are bevelled (each panel is
    the convex hull of its bottom and top inset triangles).
    sheet_cuts: 2D regions (pattern frame, mm) removed from both bodies (holes, slots).
    panel_cuts: regions removed from the panels only, e.g. a cut-out grown by a soft rim;
    the crease body fills them (within the sheet).  A sheet cut that crosses panel walls
    needs a panel cut grown beyond it by at least MIN_RIM_MM (:func:`rim_for`); cuts that lie
    inside one panel (closure holes) need none.  Raises RuntimeError if a body is not
    a valid manifold or the bodies overlap.
    """
    t = float(thickness_mm)
    membrane = hinge_thickness_mm is not None
    h = float(hinge_thickness_mm) if membrane else t
    if membrane and not 0.0 < h < t:
        raise ValueError(f"embody: membrane thickness {h} mm must lie in (0, {t}) mm")
    tri = pattern.flat_triangles()
    sheet = triangles_to_cross_section(tri)
    face_area = 0.5 * np.abs((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
                             - (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1])).sum()
    flat_overlap = float(face_area - sheet.area())      # > 0: faces overlap in the flat layout
    if flat_overlap > MIN_PANEL_AREA_MM2:
        logger.warning("embodiment: faces of the flat pattern overlap by %.1f mm^2 in total; the printed sheet "
                       "merges them", flat_overlap)
    widths = np.broadcast_to(np.asarray(crease_width_mm, dtype=np.float64), (len(pattern.edges),))
    tops = widths if (top_width_mm is None or not membrane) else np.maximum(
        np.broadcast_to(np.asarray(top_width_mm, dtype=np.float64), widths.shape), widths)
    inset, keep = inset_triangles_sides(tri, side_insets_mm(pattern, widths))
    bevel = bool(np.any(tops > widths + 1e-9))
    if bevel:
        inset_top, keep_top = inset_triangles_sides(tri, side_insets_mm(pattern, tops))
        keep &= keep_top
    if not np.all(keep):
        logger.warning("embodiment: %d of %d faces are too small for the widths of their creases "
                       "(inset triangle empty) and become crease material entirely", int((~keep).sum()), len(keep))
    panels = triangles_to_cross_section(inset[keep])
    corners = np.concatenate([pattern.flat_mm, inset[keep].reshape(-1, 2)])
    if sheet_cuts is not None and not sheet_cuts.is_empty():
        sheet_cuts = clear_of_points(sheet_cuts, corners, CUT_CLEARANCE_MM, logger)
    if panel_cuts is not None and not panel_cuts.is_empty():
        panel_cuts = clear_of_points(panel_cuts, corners, CUT_CLEARANCE_MM, logger)
    # Cut both regions with the very same polygons, then derive the creases from the final
    # panels: the crease walls are then made of the panels' own contour points, identical on
    # both sides.  A cut-out that crosses panels must come with a panel cut grown beyond it
    # (panel_cuts, at least MIN_RIM_MM wider), or the crease would be a zero-width strip
    # between a cut panel edge and the cut-out; re-offsetting one side instead leaves walls
    # 1e-8 mm apart.  Both kinds of needle sliver break the booleans and turn into
    # non-manifold edges in float32 files.
    if sheet_cuts is not None and not sheet_cuts.is_empty():
        sheet = sheet - sheet_cuts
        panels = panels - sheet_cuts
    if panel_cuts is not None and not panel_cuts.is_empty():
        panels = panels - panel_cuts
    panels, _, dropped = drop_small_islands(panels, MIN_PANEL_AREA_MM2)
    if dropped:                                          # cut-off rigid slivers turn compliant
        logger.info("embodiment: %d rigid slivers below %.1f mm^2 left to the crease material",
                    dropped, MIN_PANEL_AREA_MM2)
    creases = sheet - panels
    if not membrane:
        p_solid = Manifold.extrude(panels, t)
        c_solid = Manifold.extrude(creases, t)
    else:
        p_solid = Manifold.extrude(panels, t - h).translate((0.0, 0.0, h))
        if bevel:   # bevelled walls: per face the hull of its bottom (z = h) and top (z = t) inset triangles
            z_b, z_t = np.full((int(keep.sum()), 3, 1), h), np.full((int(keep.sum()), 3, 1), t)
            pts = np.concatenate([np.concatenate([inset[keep], z_b], 2), np.concatenate([inset_top[keep], z_t], 2)], 1)
            hulls = Manifold.compose([Manifold.hull_points(np.ascontiguousarray(q)) for q in pts])
            p_solid = p_solid ^ hulls
        c_solid = Manifold.extrude(sheet, h)
    body_p = body_of("panels", p_solid, logger)
    body_c = body_of("creases", c_solid, logger)
    checks = check_bodies(body_p.manifold, body_c.manifold)
    crease = pattern.assignment != "B"
    if hinge is None:
        hinge = next(k for k in hinge_kinds() if (hinge_kind(k).compliant_layer_mm(t, h) is not None) == membrane)
    checks.update({"hinge": hinge, "hinge_thickness_mm": h,
                   "crease_width_min_mm": float(widths[crease].min()) if crease.any() else float(widths.min()),
                   "crease_width_max_mm": float(widths[crease].max()) if crease.any() else float(widths.max()),
                   "bevelled_creases": int((tops > widths + 1e-9)[crease].sum()),
                   "sheet_area_mm2": float(sheet.area()), "panel_area_mm2": float(panels.area()),
                   "crease_area_mm2": float(creases.area()), "faces": int(len(tri)),
                   "faces_without_panel": int((~keep).sum()), "slivers_dropped": int(dropped),
                   "flat_face_overlap_mm2": flat_overlap,
                   "panels_genus": body_p.genus, "creases_genus": body_c.genus,
                   "panels_components": body_p.components, "creases_components": body_c.components})
    sheet_pieces = len(sheet.decompose())
    checks["sheet_pieces"] = sheet_pieces
    if sheet_pieces != 1:
        logger.warning("embodiment: the cut sheet falls into %d separate pieces", sheet_pieces)
    return Embodiment(sheet, panels, creases, body_p, body_c, checks, hinge_thickness_mm=h, thickness_mm=t,
                      widths_mm=np.array(widths), top_widths_mm=np.array(tops))


def check_bodies(a: Manifold, b: Manifold) -> dict:
    """Volumes of a, b, a ∩ b and a ∪ b (mm^3); RuntimeError if they overlap."""
    va, vb = float(a.volume()), float(b.volume())
    vi = float((a ^ b).volume())
    vu = float((a + b).volume())
    out = {"panels_volume_mm3": va, "creases_volume_mm3": vb,
           "intersection_volume_mm3": vi, "union_volume_mm3": vu}
    if vi > INTERSECTION_REL * max(vu, 1.0) or abs(vu - va - vb) > UNION_REL * max(vu, 1.0):
        raise RuntimeError(f"embodiment: the bodies overlap (intersection {vi:.3g} mm^3, "
                           f"union {vu:.6g} vs. sum {va + vb:.6g} mm^3)")
    return out


def closing(cs: CrossSection, delta_mm: float) -> CrossSection:
    """Morphological closing (grow then shrink by ``delta_mm``, mitred): merges pieces closer
    than 2 delta (e.g. per-face pieces of one hole)."""
    if cs.is_empty():
        return cs
    return cs.offset(delta_mm, JoinType.Miter, MITER_LIMIT).offset(-delta_mm, JoinType.Miter, MITER_LIMIT)


def offset(cs: CrossSection, delta_mm: float) -> CrossSection:
    """Round-joined offset of a CrossSection (grow > 0, shrink < 0)."""
    if delta_mm == 0 or cs.is_empty():
        return cs
    return cs.offset(delta_mm, JoinType.Round, 2.0, CIRCLE_SEGMENTS)
