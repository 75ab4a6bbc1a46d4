r"""Fold check: can every crease of the strained joint fold as far as the folded form needs?

Model (cross-section perpendicular to a crease).  Two rigid panels of thickness t flank a
compliant joint of width w; all three are flush, 0 <= z <= t, z = 0 the inner (arm) side.
The inner face is the joint's neutral surface: it is the surface whose folded shape the
design prescribes (the crease lines lie on the arm), so it keeps its length, and the
panels turn as rigid bodies about the crease line at its middle.  ψ is the FOLD fold
angle (deviation from flat, valley > 0).  The faces are counter-clockwise seen from +z,
so a valley fold turns the +z sides, i.e. the thickened sides, towards each other.

* Valley (ψ > 0, towards the thickness): each panel wall turns by ψ/2 towards the other
  about the hinge at (0, 0); the top corner of the left wall, (-w/2, t), moves to
  x = -(w/2) cos(ψ/2) + t sin(ψ/2).  The panels collide when that reaches the mid-plane
  x = 0, so the fold is collision-free iff

      w >= 2 t tan(ψ/2)      <=>   ψ <= ψ_max = 2 atan(w / (2 t))       (w = t = 3 mm: 53.13°)

  The outer fibre of the joint is compressed meanwhile (arc model below: ε = -t ψ / w).
* Mountain (ψ < 0, away from the thickness): the walls open, nothing collides below 180°,
  but the joint's outer fibre is stretched.  With the joint bent into a circular arc of
  length w on its neutral inner face (curvature |ψ| / w), the fibre at height z lengthens
  by z |ψ|, so the outer-fibre strain is

      ε = t |ψ| / w          (ψ in rad), allowed while ε <= ε_break  <=>  |ψ| <= ε_break w / t

  with ε_break the elongation at break of the crease material (Agilus30 about 220-270 %,
  an estimate from datasheet memory; config ``materials.compliant.elongation_at_break_pct``).
The crease width needed is 2 t tan(ψ/2) for a valley and t |ψ| / ε_break for a mountain.
The fold angle is also measured on the foldedForm geometry and compared with edges_foldAngle.
"""

from __future__ import annotations

import logging

import numpy as np

from fabrication.tolerances import FOLD_ANGLE_MISMATCH_DEG
from fabrication.fold_io import CreasePattern, folded_fold_angles_deg
from pipeline.errors import InputError
from pipeline.log import get_logger

log = get_logger("fabrication.fold_check")

ACTIONS = ("warn", "error")


def valley_limit_deg(crease_width_mm: float, thickness_mm: float) -> float:
    """Largest collision-free valley fold angle, deg: 2 atan(w / (2 t))."""
    return float(np.degrees(2.0 * np.arctan(crease_width_mm / (2.0 * thickness_mm))))


def mountain_limit_deg(crease_width_mm: float, thickness_mm: float, elongation_at_break: float) -> float:
    """Largest mountain fold angle, deg, before the outer fibre reaches ε_break: ε_break w / t (<= 180)."""
    return float(min(180.0, np.degrees(elongation_at_break * crease_width_mm / thickness_mm)))


def fold_check(pattern: CreasePattern, crease_width_mm: float, thickness_mm: float,
               elongation_at_break: float, action: str = "warn", logger: logging.Logger = log) -> dict:
    """Per-crease required vs. allowed fold angle; a summary dict with a ``creases`` list.

    elongation_at_break: fraction (2.2 = 220 %).  action "error" raises InputError when a
    crease fails, "warn" logs a warning.  Angles deg, widths mm, strains as fractions.
    """
    crease = pattern.assignment != "B"
    idx = np.flatnonzero(crease)
    psi = pattern.fold_angle_deg[idx]
    geom = folded_fold_angles_deg(pattern)[idx]
    psi_rad = np.radians(np.abs(psi))
    valley = psi > 0.0
    w, t = crease_width_mm, thickness_mm
    v_lim, m_lim = valley_limit_deg(w, t), mountain_limit_deg(w, t, elongation_at_break)
    allowed = np.where(valley, v_lim, m_lim)
    strain = t * psi_rad / w * np.where(valley, -1.0, 1.0)          # outer fibre, tension > 0
    need_w = np.where(valley, 2.0 * t * np.tan(0.5 * np.minimum(psi_rad, np.pi - 1e-9)),
                      t * psi_rad / elongation_at_break)
    ok = np.abs(psi) <= allowed + 1e-9
    mismatch = np.abs(geom - psi)
    rows = [{"edge": int(e), "vertices": pattern.edges[e].tolist(), "assignment": str(pattern.assignment[e]),
             "required_deg": round(float(p), 3), "folded_form_deg": round(float(g), 3),
             "towards": "thickness (collision limit)" if v else "away (strain limit)",
             "allowed_deg": round(float(a), 3), "outer_fibre_strain": round(float(s), 4),
             "crease_width_needed_mm": round(float(nw), 3), "ok": bool(k)}
            for e, p, g, v, a, s, nw, k in zip(idx, psi, geom, valley, allowed, strain, need_w, ok)]
    summary = {
        "model": "strained joint, neutral inner face; valley: w >= 2 t tan(psi/2); mountain: t |psi| / w <= elongation at break",
        "crease_width_mm": w, "thickness_mm": t,
        "elongation_at_break_estimate": elongation_at_break,
        "valley_limit_deg": round(v_lim, 3), "mountain_limit_deg": round(m_lim, 3),
        "creases": int(len(idx)), "failing": int((~ok).sum()),
        "max_valley_deg": round(float(psi[valley].max()), 3) if valley.any() else 0.0,
        "max_mountain_deg": round(float(-psi[~valley].min()), 3) if (~valley).any() else 0.0,
        "max_tensile_strain": round(float(max(strain.max(), 0.0)), 4) if len(strain) else 0.0,
        "crease_width_needed_mm": round(float(need_w.max()), 3) if len(need_w) else 0.0,
        "max_fold_angle_mismatch_deg": round(float(mismatch.max()), 3) if len(mismatch) else 0.0,
        "action": action, "ok": bool(ok.all()),
        "creases_detail": rows,
    }
    if len(mismatch) and mismatch.max() > FOLD_ANGLE_MISMATCH_DEG:
        k = int(np.argmax(mismatch))
        logger.warning("fold check: edges_foldAngle differs from the folded form by up to %.2f deg (edge %d: %.2f vs %.2f)",
                       mismatch[k], idx[k], psi[k], geom[k])
    if not ok.all():
        k = int(np.argmax(np.abs(psi) - allowed))
        why = "the panels collide" if valley[k] else "the crease material exceeds its elongation at break"
        msg = (f"fold check: {int((~ok).sum())} of {len(idx)} creases cannot fold as far as the design needs with "
               f"crease_width_mm {w:g} and thickness_mm {t:g}: edge {int(idx[k])} ({'valley' if valley[k] else 'mountain'}) "
               f"needs {abs(psi[k]):.1f} deg but {why} beyond {allowed[k]:.1f} deg; expected "
               f"fabrication.crease_width_mm >= {need_w.max():.2f} (or a thinner sheet)")
        if action == "error":
            raise InputError(msg)
        logger.warning("%s", msg)
    else:
        logger.info("fold check: all %d creases fold within limits (valley <= %.1f deg, mountain <= %.1f deg; "
                    "largest needed %.1f / %.1f deg)", len(idx), v_lim, m_lim,
                    summary["max_valley_deg"], summary["max_mountain_deg"])
    return summary
