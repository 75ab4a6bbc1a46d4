r"""What the arc model of a crease leaves out, measured on the folded print.

The fold check (fabrication/fold_check.py) bends every crease into an arc between two panels
that meet its crease line exactly, and the folded-solid check leaves the overlap column out of
its collision test.  The print does not quite do that.  This module counts four effects on the
same folded pose (fabrication/folded_solid.py: one rigid motion per face, the overlap column
lifted by one sheet thickness) and reports them beside the check; docs/fabrication_mechanics.md
gives the model.

1. **Overlap panels in the collision test.**  Every pair of panel pieces with at least one
   overlap piece, tested as the sheet's pieces are (penetration depth, then intersection volume).
2. **The seam's offset.**  At a crease between an overlap face and a face of the sheet proper,
   the overlap face is lifted by one sheet thickness; the crease material between them is sheared
   by that offset over the crease width.
3. **Neighbour misfit.**  The two faces of a crease are posed by separate least-squares motions,
   so their images of the crease line differ by up to a fraction of a millimetre.  The crease
   material across the width w takes that difference: its component across the crease stretches
   it (d_across / w), the rest shears it (gamma = |d_along, d_normal| / w).  The strain added is
   the largest principal stretch of F = [[1 + d_across / w, gamma], [0, 1]], minus 1.
4. **Skin-side compression.**  The arc model puts the neutral surface on the inner (skin) face,
   so a mountain's inner face is not strained at all.  A strip bent about its own mid-surface is
   the other bound: its inner face is compressed by H |psi| / (2 w) on a mountain (H the compliant
   thickness).  That figure is checked against the compression allowable.

Each crease's strain with the misfit added (the arc model's tension plus item 3, an upper bound
that adds the two) is compared with the tension allowable; the result is counted, not gated: the
fold check and its coupon-calibrated allowable stay the print's gate.
"""

from __future__ import annotations

import numpy as np

from design.fold_file import CreasePattern
from fabrication.folded_solid import FoldedPanels, panel_collisions


def misfit_strain(d_across_mm: np.ndarray, d_shear_mm: np.ndarray, width_mm: np.ndarray) -> np.ndarray:
    """(E,) strain a crease of width w (mm) takes from a misfit of its two sides: d_across (mm,
    signed, > 0 pulling the sides apart) and d_shear (mm, >= 0, along and normal to the sheet):
    the largest singular value of F = [[1 + d_across / w, d_shear / w], [0, 1]] minus 1 (0 for no
    misfit; d_across / w for a pure stretch; gamma/2 + sqrt(1 + gamma^2/4) - 1 for a pure shear)."""
    w = np.asarray(width_mm, dtype=np.float64)
    a = 1.0 + np.asarray(d_across_mm, dtype=np.float64) / w
    g = np.asarray(d_shear_mm, dtype=np.float64) / w
    # singular values of [[a, g], [0, 1]]: s^2 = (T +- sqrt(T^2 - 4 D^2)) / 2, T = a^2 + g^2 + 1, D = a
    tr = a * a + g * g + 1.0
    s_max = np.sqrt(0.5 * (tr + np.sqrt(np.maximum(tr * tr - 4.0 * a * a, 0.0))))
    return s_max - 1.0


def crease_line_misfit(pattern: CreasePattern, R: np.ndarray, T: np.ndarray) -> dict:
    """Per interior crease, how far the images of its crease line under its two faces' motions
    differ (the larger of its two end points): {"edges" (K,), "across_mm" (K,), "shear_mm" (K,),
    "total_mm" (K,), "seam" (K,) bool}.  across: in the sheet, perpendicular to the crease, > 0 when
    the sides are pulled apart; shear: along the crease and out of the sheet."""
    ef = pattern.edge_faces
    crease = np.flatnonzero((pattern.assignment != "B") & (ef[:, 1] >= 0))
    f, g = ef[crease, 0], ef[crease, 1]
    p = pattern.flat_mm[pattern.edges[crease]]                             # (K, 2 ends, 2)
    p3 = np.concatenate([p, np.zeros((*p.shape[:2], 1))], axis=2)
    a = np.einsum("kij,kej->kei", R[f], p3) + T[f][:, None]
    b = np.einsum("kij,kej->kei", R[g], p3) + T[g][:, None]
    d = b - a                                                               # (K, 2, 3) world mm
    # frame of face f at the crease: along u, across n (pointing into face g's side), normal z
    u2 = p[:, 1] - p[:, 0]
    u2 /= np.maximum(np.linalg.norm(u2, axis=1, keepdims=True), 1e-300)
    n2 = np.stack([-u2[:, 1], u2[:, 0]], axis=1)
    g_centre = pattern.flat_triangles()[g].mean(axis=1)
    n2 *= np.sign(np.einsum("ki,ki->k", g_centre - p[:, 0], n2))[:, None]
    to3 = lambda v2: np.einsum("kij,kj->ki", R[f][:, :, :2], v2)           # noqa: E731
    u, n, z = to3(u2), to3(n2), R[f][:, :, 2]
    across = np.einsum("kei,ki->ke", d, n)
    shear = np.hypot(np.einsum("kei,ki->ke", d, u), np.einsum("kei,ki->ke", d, z))
    total = np.linalg.norm(d, axis=2)
    worst = np.argmax(total, axis=1)
    pick = lambda v: v[np.arange(len(crease)), worst]                       # noqa: E731
    seam = pattern.face_overlap[f] != pattern.face_overlap[g]
    return {"edges": crease, "across_mm": pick(across), "shear_mm": pick(shear), "total_mm": pick(total), "seam": seam}


def crease_extras(pattern: CreasePattern, folded: FoldedPanels, widths_mm: np.ndarray, fold_check: dict,
                  bending_mm: float, penetration_tol_mm: float) -> dict:
    """The four effects, for the ticket's ``fold_check.extras``.

    widths_mm (E,) the printed crease widths; fold_check: the fold check's dict (its per-crease
    ``tensile_strain`` and allowables); bending_mm: the compliant thickness H that bends (the
    hinge spec's: membrane h, full joint t).
    """
    r = lambda v, n=4: round(float(v), n)                                   # noqa: E731
    allow_t = float(fold_check["allowable_tensile_strain"])
    allow_c = float(fold_check["allowable_compressive_strain"])
    rows = {int(c["edge"]): c for c in fold_check["creases"]}
    # 1. overlap panels
    coll = panel_collisions(pattern, folded, which="overlap")
    overlap = {"pieces": int(pattern.face_overlap[folded.face].sum()), "colliding_pairs": len(coll),
               "max_penetration_mm": r(max((c["penetration_mm"] for c in coll), default=0.0)),
               "penetration_tolerance_mm": penetration_tol_mm,
               "worst": [{**c, "penetration_mm": r(c["penetration_mm"]), "volume_mm3": r(c["volume_mm3"])}
                         for c in coll[:5]]}
    # 2., 3. misfit of the crease lines (the seam's offset is the seam creases' misfit)
    mf = crease_line_misfit(pattern, folded.R, folded.T)
    e = mf["edges"]
    w = np.asarray(widths_mm, dtype=np.float64)[e]
    extra = misfit_strain(np.maximum(mf["across_mm"], 0.0), mf["shear_mm"], w)
    arc = np.array([float(rows[int(k)]["tensile_strain"]) for k in e]) if len(e) else np.zeros(0)
    combined = arc + extra
    seam, inner = mf["seam"], ~mf["seam"]

    def worst_of(mask):
        if not mask.any():
            return None
        k = int(np.flatnonzero(mask)[np.argmax(combined[mask])])
        return {"edge": int(e[k]), "misfit_mm": r(mf["total_mm"][k]), "width_mm": r(w[k]),
                "misfit_strain": r(extra[k], 5), "arc_strain": r(arc[k], 5), "strain_with_misfit": r(combined[k], 5)}

    seams = {"creases": int(seam.sum()),
             "max_offset_mm": r(mf["total_mm"][seam].max()) if seam.any() else 0.0,
             "max_shear_strain": r((mf["shear_mm"][seam] / w[seam]).max(), 5) if seam.any() else 0.0,
             "max_misfit_strain": r(extra[seam].max(), 5) if seam.any() else 0.0,
             "over_allowable": int((combined[seam] > allow_t + 1e-9).sum()),
             "worst": worst_of(seam)}
    misfit = {"creases": int(inner.sum()),
              "max_misfit_mm": r(mf["total_mm"][inner].max()) if inner.any() else 0.0,
              "max_misfit_strain": r(extra[inner].max(), 5) if inner.any() else 0.0,
              "over_allowable": int((combined[inner] > allow_t + 1e-9).sum()),
              "worst": worst_of(inner)}
    # 4. skin-side compression of mountains, neutral surface at the strip's mid-surface
    idx = np.array(sorted(rows), dtype=np.int64)
    psi = np.radians(pattern.fold_angle_deg[idx]) if len(idx) else np.zeros(0)
    h = float(bending_mm)
    wi = np.asarray(widths_mm, dtype=np.float64)[idx] if len(idx) else np.zeros(0)
    mountain = psi < 0
    skin = np.where(mountain, h * np.abs(psi) / (2.0 * wi), 0.0)
    k = int(np.argmax(skin)) if len(skin) else -1
    skin_rec = {"model": "strip bent about its mid-surface: inner-face compression H |psi| / (2 w) on mountains",
                "compliant_mm": h, "max_strain": r(skin.max(), 5) if len(skin) else 0.0,
                "allowable_compressive_strain": allow_c, "over_allowable": int((skin > allow_c + 1e-9).sum()),
                "worst": ({"edge": int(idx[k]), "fold_angle_deg": r(pattern.fold_angle_deg[idx[k]], 3),
                           "width_mm": r(wi[k]), "strain": r(skin[k], 5)} if k >= 0 and skin[k] > 0 else None)}
    over = seams["over_allowable"] + misfit["over_allowable"] + skin_rec["over_allowable"] + overlap["colliding_pairs"]
    return {"counted_not_gated": ("the fold check's arc model and its coupon-calibrated allowables gate the print; "
                                  "these are what that model leaves out, counted on the folded pose"),
            "overlap_panels": overlap, "seam": seams, "neighbour_misfit": misfit, "skin_side_compression": skin_rec,
            "findings": int(over)}
