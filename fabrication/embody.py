"""Strained-joint embodiment of the flat crease pattern (paper §3.3, Lang et al. 2018).

Rigid panels = every face inset by half the crease width, extruded to the thickness
(VeroWhitePlus).  Compliant crease network = sheet (union of all faces) minus the
panels, extruded to the same height (Agilus30Black).  The sheet occupies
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
from fabrication.fold_io import CreasePattern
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


def _body(name: str, solid: Manifold, logger: logging.Logger = log) -> Body:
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


def embody(pattern: CreasePattern, crease_width_mm: float, thickness_mm: float,
           sheet_cuts: CrossSection | None = None, panel_cuts: CrossSection | None = None,
           logger: logging.Logger = log) -> Embodiment:
    """Build the rigid panel body and the compliant crease body.

    crease_width_mm: full width w of a crease (panels are inset by w / 2 on every side,
    so the sheet border and the cut-outs get a w / 2 compliant rim too).
    sheet_cuts: 2D regions (pattern frame, mm) removed from both bodies (holes, slots).
    panel_cuts: regions removed from the panels only, e.g. a cut-out grown by a soft rim;
    the crease body fills them (within the sheet).  A sheet cut that crosses panel walls
    needs a panel cut grown beyond it by at least MIN_RIM_MM (:func:`rim_for`); cuts that lie
    inside one panel (closure holes) need none.  Raises RuntimeError if a body is not
    a valid manifold or the bodies overlap.
    """
    tri = pattern.flat_triangles()
    sheet = triangles_to_cross_section(tri)
    face_area = 0.5 * np.abs((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
                             - (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1])).sum()
    flat_overlap = float(face_area - sheet.area())      # > 0: faces overlap in the flat layout
    if flat_overlap > MIN_PANEL_AREA_MM2:
        logger.warning("embodiment: faces of the flat pattern overlap by %.1f mm^2 in total; the printed sheet "
                       "merges them", flat_overlap)
    inset, keep = inset_triangles(tri, 0.5 * crease_width_mm)
    if not np.all(keep):
        logger.warning("embodiment: %d of %d faces are narrower than the crease width %.2f mm "
                       "(inradius <= w/2) and become crease material entirely",
                       int((~keep).sum()), len(keep), crease_width_mm)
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
    p_solid = Manifold.extrude(panels, thickness_mm)
    c_solid = Manifold.extrude(creases, thickness_mm)
    body_p = _body("panels", p_solid, logger)
    body_c = _body("creases", c_solid, logger)
    checks = check_bodies(body_p.manifold, body_c.manifold)
    checks.update({"sheet_area_mm2": float(sheet.area()), "panel_area_mm2": float(panels.area()),
                   "crease_area_mm2": float(creases.area()), "faces": int(len(tri)),
                   "faces_without_panel": int((~keep).sum()), "slivers_dropped": int(dropped),
                   "flat_face_overlap_mm2": flat_overlap,
                   "panels_genus": body_p.genus, "creases_genus": body_c.genus,
                   "panels_components": body_p.components, "creases_components": body_c.components})
    sheet_pieces = len(sheet.decompose())
    checks["sheet_pieces"] = sheet_pieces
    if sheet_pieces != 1:
        logger.warning("embodiment: the cut sheet falls into %d separate pieces", sheet_pieces)
    return Embodiment(sheet, panels, creases, body_p, body_c, checks)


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
