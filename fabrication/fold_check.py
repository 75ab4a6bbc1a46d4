r"""Fold check: does every crease, at the width it is printed with, fold as far as the
folded form needs without its material passing an allowable or its panels colliding?

The hinge model and its equations are in mechanics/hinge.py (docs/fabrication_mechanics.md):
outer-fibre strain H |ψ| / w (tension on mountains, compression on valleys; H the
compliant thickness that bends: the sheet for a ``full`` hinge, the membrane for
``membrane``), against allowables ε_t,allow = elongation at break / safety factor and
ε_c,allow; valleys collision-free when w >= 2 H_c tan(ψ/2).  :func:`crease_widths` gives
every crease the width its fold needs (never below ``fabrication.crease_width_mm``), so a
failure here means no width can do it (a 180° valley) or a width forced from outside.
The fold angle is also measured on the foldedForm geometry and compared with edges_foldAngle.
"""

from __future__ import annotations

import logging

import numpy as np

from design.fold_file import CreasePattern, folded_fold_angles_deg
from mechanics.hinge import (HingeSpec, collision_width_mm, crease_strains, crease_width_needed_mm,
                               groove_top_width_mm, margin)
from fabrication.tolerances import FOLD_ANGLE_MISMATCH_DEG
from pipeline.errors import InputError
from pipeline.log import get_logger

log = get_logger("fabrication.fold_check")

ACTIONS = ("warn", "error")
STRAIN_TOL = 1e-9        # a strain equal to its allowable passes (widths are computed to meet it exactly)


def crease_widths(pattern: CreasePattern, spec: HingeSpec) -> tuple[np.ndarray, np.ndarray]:
    """(width (E,), groove top width (E,)) mm for every edge: creases get the width their fold
    needs (:func:`mechanics.hinge.crease_width_needed_mm`), border edges the minimum width
    (half of it is the compliant rim along the sheet border)."""
    crease = pattern.assignment != "B"
    width = np.where(crease, crease_width_needed_mm(pattern.fold_angle_deg, spec), spec.min_width_mm)
    finite = np.where(np.isfinite(width), width, spec.min_width_mm)
    top = np.where(crease, groove_top_width_mm(pattern.fold_angle_deg, finite, spec), finite)
    return width, top


def fold_check(pattern: CreasePattern, spec: HingeSpec, width_mm, elongation_at_break: float,
               safety_factor: float, action: str = "warn", logger: logging.Logger = log) -> dict:
    """Per-crease strains and collision at the printed widths; the ticket's ``fold_check`` dict.

    width_mm: (E,) per edge or a scalar, mm.  elongation_at_break: fraction (2.2 = 220 %);
    safety_factor: the one that gave spec.allowable_tensile_strain.  action "error" raises a
    one-line InputError naming the worst crease and the config key to change, "warn" logs it.
    Strains are fractions, angles deg (signed as edges_foldAngle), widths mm.
    """
    crease = pattern.assignment != "B"
    idx = np.flatnonzero(crease)
    psi = pattern.fold_angle_deg[idx]
    w = np.broadcast_to(np.asarray(width_mm, dtype=np.float64), (len(pattern.edges),))[idx]
    geom = folded_fold_angles_deg(pattern)[idx]
    tens, comp = crease_strains(psi, w, spec)
    coll_w = collision_width_mm(psi, spec)
    need = crease_width_needed_mm(psi, spec)
    top = groove_top_width_mm(psi, np.where(np.isfinite(w), w, spec.min_width_mm), spec)
    marg = margin(psi, w, spec)
    ok_t = tens <= spec.allowable_tensile_strain + STRAIN_TOL
    ok_c = comp <= spec.allowable_compressive_strain + STRAIN_TOL
    ok_x = np.isfinite(coll_w) & (coll_w <= w + 1e-9)
    ok = ok_t & ok_c & ok_x & np.isfinite(w)
    valley = psi > 0.0
    against = np.where(valley, pattern.assignment[idx] == "M", pattern.assignment[idx] == "V") & (np.abs(psi) > 0)
    mismatch = np.abs(geom - psi)
    r = lambda v, n=4: None if not np.isfinite(v) else round(float(v), n)  # noqa: E731
    rows = [{"edge": int(e), "assignment": str(pattern.assignment[e]), "fold_angle_deg": r(p, 3),
             "width_mm": r(wi), "groove_top_width_mm": r(tp), "hinge_thickness_mm": spec.hinge_thickness_mm,
             "tensile_strain": r(st, 5), "compressive_strain": r(sc, 5),
             "allowable_tensile_strain": round(spec.allowable_tensile_strain, 5),
             "allowable_compressive_strain": round(spec.allowable_compressive_strain, 5),
             "width_needed_mm": r(nd), "margin": r(m), "vertices": pattern.edges[e].tolist(),
             "folded_form_deg": r(g, 3), "ok": bool(k)}
            for e, p, wi, tp, st, sc, nd, m, g, k in zip(idx, psi, w, top, tens, comp, need, marg, geom, ok)]
    worst = {}
    if len(idx):
        # ties (several creases exactly at their allowable): the largest fold among them
        for key, vals in (("tensile", tens), ("compressive", comp)):
            k = int(np.lexsort((-np.abs(psi), -np.round(vals, 9)))[0])
            worst[key] = {"edge": int(idx[k]), "fold_angle_deg": r(psi[k], 3), "width_mm": r(w[k]), "strain": r(vals[k], 5)}
        k = int(np.lexsort((-np.abs(psi), np.round(marg, 9)))[0])
        worst["margin"] = {"edge": int(idx[k]), "fold_angle_deg": r(psi[k], 3), "width_mm": r(w[k]),
                           "margin": r(marg[k])}
    summary = {
        "model": ("hinge bent into an arc with its neutral surface on the inner face: outer-fibre strain "
                  "H |psi| / w (tension on mountains, compression on valleys), H = compliant thickness; valley "
                  "collision-free when w >= 2 H_c tan(psi / 2) + 0.2 mm (docs/fabrication_mechanics.md)"),
        "hinge": spec.kind, "thickness_mm": spec.thickness_mm, "hinge_thickness_mm": spec.hinge_thickness_mm,
        "min_crease_width_mm": spec.min_width_mm,
        "safety_factor": safety_factor, "elongation_at_break": elongation_at_break,
        "allowable_tensile_strain": round(spec.allowable_tensile_strain, 5),
        "allowable_compressive_strain": round(spec.allowable_compressive_strain, 5),
        "estimates": "elongation at break, safety factor and compression allowable are estimates; calibrate "
                     "them with the coupon (orthosis coupon, docs/fabrication_mechanics.md)",
        "crease_count": int(len(idx)), "failing": int((~ok).sum()),
        "max_valley_deg": r(psi[valley].max(), 3) if valley.any() else 0.0,
        "max_mountain_deg": r(-psi[~valley].min(), 3) if (~valley).any() else 0.0,
        "max_tensile_strain": r(tens.max(), 5) if len(idx) else 0.0,
        "max_compressive_strain": r(comp.max(), 5) if len(idx) else 0.0,
        "min_margin": r(marg.min()) if len(idx) else 1.0,
        "crease_width_max_mm": r(w.max()) if len(idx) else spec.min_width_mm,
        "bevelled_creases": int((top > w + 1e-9).sum()) if len(idx) else 0,
        "worst": worst,
        "folded_against_assignment": [int(e) for e in idx[against]],
        "max_fold_angle_mismatch_deg": r(mismatch.max(), 3) if len(mismatch) else 0.0,
        "action": action, "ok": bool(ok.all()),
        "creases": rows,
    }
    if len(mismatch) and mismatch.max() > FOLD_ANGLE_MISMATCH_DEG:
        k = int(np.argmax(mismatch))
        logger.warning("fold check: edges_foldAngle differs from the folded form by up to %.2f deg (edge %d: %.2f vs %.2f)",
                       mismatch[k], idx[k], psi[k], geom[k])
    if against.any():
        logger.warning("fold check: %d crease(s) fold against their edges_assignment (e.g. edge %d, %s, %.1f deg); "
                       "the embodiment follows the fold angle", int(against.sum()), int(idx[against][0]),
                       pattern.assignment[idx[against][0]], psi[against][0])
    if not ok.all():
        msg = failure_message(idx, psi, w, tens, comp, coll_w, need, ok, spec, elongation_at_break, safety_factor)
        if action == "error":
            raise InputError(msg)
        logger.warning("%s", msg)
    else:
        logger.info("fold check: all %d creases within the allowables (%s hinge, tension <= %.0f %%, compression "
                    "<= %.0f %%); worst tension %.0f %%, compression %.0f %%, smallest margin %.2f; widths up to %.2f mm",
                    len(idx), spec.kind, 100 * spec.allowable_tensile_strain, 100 * spec.allowable_compressive_strain,
                    100 * summary["max_tensile_strain"], 100 * summary["max_compressive_strain"],
                    summary["min_margin"], summary["crease_width_max_mm"])
    return summary


def failure_message(idx, psi, w, tens, comp, coll_w, need, ok, spec: HingeSpec, eab: float, sf: float) -> str:
    """One line on the worst failing crease and the config key that fixes it."""
    with np.errstate(divide="ignore", invalid="ignore"):
        used = np.maximum.reduce([tens / spec.allowable_tensile_strain, comp / spec.allowable_compressive_strain,
                                  np.where(np.isfinite(coll_w), coll_w / w, np.inf)])
    used = np.where(ok, -np.inf, used)
    k = int(np.argmax(used))
    e, p = int(idx[k]), float(psi[k])
    kind = "valley" if p > 0 else "mountain"
    head = f"fold check: {int((~ok).sum())} of {len(idx)} creases fail; edge {e} ({kind} {abs(p):.1f} deg)"
    if not np.isfinite(coll_w[k]):
        return (f"{head} folds flat onto itself: its panels collide at any width; expected a design without "
                f"180 deg valleys (design.polygon_degree, design.heights_mm)")
    width_fix = (f"expected a crease width >= {need[k]:.2f} mm (fabrication.crease_width_mm, now {w[k]:.2f} mm here)"
                 + spec.hinge.width_hint)
    if tens[k] > spec.allowable_tensile_strain + STRAIN_TOL:
        return (f"{head} stretches the crease material to {100 * tens[k]:.0f} % at width {w[k]:.2f} mm, allowed "
                f"{100 * spec.allowable_tensile_strain:.0f} % (elongation at break {100 * eab:.0f} % / "
                f"fabrication.materials.compliant.safety_factor {sf:g}); {width_fix}")
    if comp[k] > spec.allowable_compressive_strain + STRAIN_TOL:
        return (f"{head} squeezes the crease material by {100 * comp[k]:.0f} % at width {w[k]:.2f} mm, allowed "
                f"{100 * spec.allowable_compressive_strain:.0f} % "
                f"(fabrication.materials.compliant.compression_allowable_pct); {width_fix}")
    return (f"{head}: its panels collide (width {w[k]:.2f} mm, collision-free from {coll_w[k]:.2f} mm); {width_fix}")
