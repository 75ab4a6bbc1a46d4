"""Print ticket: ``ticket.json`` (machine-readable) and ``ticket.md`` (for the print technician).

Volumes in mm^3 and cm^3, masses in g from config densities (estimates, docs/method.md §6),
extent and placement in the tray frame (mm), why no supports are needed, the design
parameters and metrics, the fold check (with the folded-solid check), thumb hole and closure summaries.
"""

from __future__ import annotations

from pathlib import Path

from mechanics.hinges import hinge_kind
from pipeline.io import atomic_path, write_json

SUPPORT_RATIONALE = (
    "No support material is needed: the part is a flat sheet lying on the tray. Every surface is "
    "the bottom face (resting on the tray at z = 0), a vertical wall (panel/crease interfaces, outline, "
    "holes), a bevelled groove wall that leans back over its own panel (valley grooves of the membrane "
    "hinge widen upwards) or an upward-facing face (the panels' tops; with the membrane hinge also the "
    "membrane at the bottom of the open grooves); there is no overhang and no enclosed cavity. "
    "(A PolyJet printer may still lay its usual thin release layer under the part; the glossy "
    "finish keeps support material off the top face.)")



MARKDOWN_SPECIAL = frozenset("\\`*_{}[]()<>#+-.!|~&")


def markdown_text(text: str) -> str:
    """``text`` as literal Markdown: every character that can start markup (emphasis, code, links,
    HTML, entities, headings, lists, tables) backslash-escaped, line breaks as spaces, so a label
    cannot become markup or HTML in whatever viewer opens ticket.md."""
    flat = " ".join(str(text).split())
    return "".join("\\" + ch if ch in MARKDOWN_SPECIAL else ch for ch in flat)

def material_rows(bodies: list[dict]) -> list[dict]:
    """Per-body volume and estimated mass.  bodies: [{role, name, material, volume_mm3, density_g_cm3, ...}]."""
    rows = []
    for b in bodies:
        cm3 = b["volume_mm3"] / 1000.0
        rows.append({**b, "volume_cm3": round(cm3, 3), "volume_mm3": round(b["volume_mm3"], 3),
                     "mass_g_estimate": round(cm3 * b["density_g_cm3"], 2)})
    return rows


def build_ticket(*, software: str, printer: dict, materials: list[dict], placement: dict,
                 embodiment: dict, fold_check: dict, thumb_hole: dict, closure: dict,
                 design: dict, readback: dict, files: dict, fabrication_options: dict,
                 patient_label: str | None, size_check: dict | None = None, fit: dict | None = None,
                 stiffness: dict | None = None) -> dict:
    """Assemble the ticket dict (all lengths mm, volumes mm^3/cm^3, masses g).

    No timings or machine facts: the same inputs give the same ticket, byte for byte.
    size_check: ellipses.json's ``size_check`` (the scale the arm rests on, its smallest and
    largest circumference), first in the ticket for a human check, or None.  fit: design.json's
    ``fit`` (docs/fit.md): the clearance asked for, the mean gap, the largest gap and the largest
    protrusion of the arm through the inner face of the realised folded form, or None.  stiffness:
    the stiffness stage's summary (fabrication.stage.stiffness_summary), or None.
    """
    rows = material_rows(materials)
    ticket = {
        "size_check": size_check,
        "software": software,
        "printer": printer,
        "files": files,
        "materials": rows,
        "total_volume_cm3": round(sum(r["volume_cm3"] for r in rows), 3),
        "total_mass_g_estimate": round(sum(r["mass_g_estimate"] for r in rows), 2),
        "mass_note": "estimate: volume x density from config (datasheet values from memory, not a checked source)",
        "placement": placement,
        "supports": {"needed": False, "why": SUPPORT_RATIONALE},
        "embodiment": embodiment,
        "fold_check": fold_check,
        "thumb_hole": thumb_hole,
        "closure": closure,
        "design": design,
        "fit": fit_record(fit, fold_check.get("folded_solid")),
        "stiffness": stiffness,
        "fabrication_options": fabrication_options,
        "readback": readback,
    }
    if patient_label:
        ticket["patient_label"] = patient_label
    return ticket


FIT_KEYS = ("clearance_mm", "mean_gap_mm", "max_gap_mm", "protrusion_max_mm", "protrusion_share", "min_gap_mm",
            "max_protrusion_mm", "points", "arm", "stack_offset_mm", "protrusion_ok", "clearance_ok", "ok")


def fit_record(fit: dict | None, folded_solid: dict | None) -> dict | None:
    """The ticket's ``fit``: how the orthosis sits on the arm (mm).

    From design.json's fit (the realised folded form against the cropped cloud): clearance asked
    for, mean gap, largest gap (the farthest the inner face stands off the arm) and largest
    protrusion (the deepest arm point outside the inner face); plus the folded-solid check's
    intrusion of the printed panels into the whole cloud, for comparison.
    """
    if not fit:
        return None
    out = {k: fit[k] for k in FIT_KEYS if k in fit}
    if folded_solid and folded_solid.get("max_arm_intrusion_mm") is not None:
        out["printed_panels_intrusion_mm"] = folded_solid["max_arm_intrusion_mm"]
    return out


def fit_markdown(fit: dict | None) -> list[str]:
    """Lines of the ticket's fit section."""
    if not fit:
        return ["## Fit on the arm", "", "- not measured (design.json has no fit record)", ""]
    lines = ["## Fit on the arm", "",
             f"- clearance asked for (design.clearance_mm): {fit['clearance_mm']:g} mm; mean gap between the arm and "
             f"the inner face: **{fit['mean_gap_mm']:.2f} mm**",
             f"- largest gap (where the inner face stands farthest off the arm, a polygon corner): "
             f"**{fit['max_gap_mm']:.1f} mm**",
             f"- largest protrusion (the deepest arm point outside the inner face, over {fit.get('points', 0)} "
             f"points of the {fit.get('arm', 'cloud')} within the orthosis): **{fit['protrusion_max_mm']:.2f} mm** "
             f"(allowed {fit.get('max_protrusion_mm', float('nan')):g} mm): "
             f"**{'ok' if fit.get('protrusion_ok', True) else 'CHECK'}**"]
    if "printed_panels_intrusion_mm" in fit:
        lines.append(f"- the printed panels folded (folded-solid check, whole cloud): inner face "
                     f"{fit['printed_panels_intrusion_mm']:.2f} mm into the arm")
    return lines + [""]


CASE_LABELS = {"flexion": "flexion", "extension": "extension", "radial": "radial deviation",
               "ulnar": "ulnar deviation", "pronation": "pronation", "supination": "supination"}


def stiffness_markdown(st: dict | None) -> list[str]:
    """Lines of the ticket's stiffness section: does the print hold the wrist (FE, docs/stiffness.md)."""
    if not st:
        return ["## Does it hold the wrist?", "", "- not computed (no stiffness stage record)", ""]
    tgt = st["target"]
    lines = ["## Does it hold the wrist?", "",
             f"**{'Yes' if st['ok'] else 'No'}**: {st['verdict']}.", "",
             f"Finite elements on {st['engine']} {st['engine_version']}, the print folded on the arm with its closure "
             "fastened, the forearm end held and a moment on the hand end (docs/stiffness.md: model, materials, "
             "sources, margins).", "",
             "| load case | moment (N·m) | wrist rotation (°) | stiffness (N·m/rad) | stiffness (N·m/°) | "
             "peak crease strain | peak panel stress (MPa) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for c in st["cases"]:
        lines.append(f"| {CASE_LABELS.get(c['name'], c['name'])} | {c['moment_nm']:g} | {c['rotation_deg']:.2f} | "
                     f"{c['stiffness_nm_per_rad']:.3g} | {c['stiffness_nm_per_deg']:.3g} | "
                     f"{100 * c['peak_crease_strain']:.1f} % | {c['max_panel_stress_mpa']:.2f} |")
    lines += ["", f"- the hand's weight ({tgt['hand_weight_moment_nm']:g} N·m) turns the wrist "
                  f"**{st['hand_weight_rotation_deg']:.2f}°** (target ≤ {tgt['hand_weight_max_deg']:g}°)",
              f"- target: {tgt['bending_moment_nm']:g} N·m of flexion-extension or radial-ulnar deviation ≤ "
              f"{tgt['bending_max_deg']:g}°, {tgt['torsion_moment_nm']:g} N·m of pronation-supination ≤ "
              f"{tgt['torsion_max_deg']:g}° (config `stiffness.target`)"]
    frontier = st.get("frontier") or []
    if len(frontier) > 1:
        lines += ["", "The same design embodied with each hinge kind (each with its own crease widths from the fold "
                  "check), on the same model and loads: stiffness against the worst crease margin.", "",
                  "| hinge | flexion (°) | radial (°) | pronation (°) | hand's weight (°) | bending stiffness (N·m/rad) "
                  "| worst crease margin | widest crease (mm) | fold check | holds the wrist |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---|---|"]
        for k, p in enumerate(frontier):
            name = f"**{p['hinge']}** (this print)" if k == 0 else p["hinge"]
            lines.append(f"| {name} | {p['flexion_deg']:.1f} | {p['radial_deg']:.1f} | {p['pronation_deg']:.1f} | "
                         f"{p['hand_weight_deg']:.2f} | {p['bending_stiffness_nm_per_rad']:.3g} | "
                         f"{p['min_crease_margin']:.3f} | {p['crease_width_max_mm']:.1f} | "
                         f"{'passes' if p['fold_check_ok'] else 'FAILS'} | {'yes' if p['holds_the_wrist'] else 'no'} |")
        lines.append("")
    se = st.get("sweep_estimate")
    if se:
        lines.append(f"- the sweep ranked designs by a reduced model's estimate: {se['bending_deg']:.1f}° in bending and "
                     f"{se['torsion_deg']:.1f}° in torsion for this design, against the FE's {se['fe_bending_deg']:.1f}° "
                     f"and {se['fe_torsion_deg']:.1f}° (docs/stiffness.md: its calibration and error)")
    for ref in st.get("references", []):
        lines.append(f"- for comparison: {ref}")
    fa = st.get("fasteners") or {}
    if fa.get("count"):
        lines.append(f"- closure: {fa['count']} fastener(s) carry up to {fa['max_shear_n']:.1f} N of shear and "
                     f"{fa['max_pull_n']:.1f} N of pull under these moments: bearing on the Ø {fa['feature_mm']:g} mm hole "
                     f"{fa['bearing_stress_mpa']:.1f} MPa ({fa['bearing_concentration']:g}× concentration counted), "
                     f"allowed {fa['allowable_mpa']:g} MPa: **{'ok' if fa['ok'] else 'CHECK'}**; use a fastener rated "
                     f"for at least {2 * max(fa['max_shear_n'], fa['max_pull_n']):.0f} N (twice that)")
    zone = st.get("panel_stress_zone") or {}
    if zone:
        worst = max((c.get("max_panel_stress_at_constraints_mpa", 0.0) for c in st["cases"]), default=0.0)
        lines.append(f"- panel stress is read outside {zone['reach_mm']:g} mm of the model's ties and supports, whose "
                     f"idealised rigid rings peak at {worst:.0f} MPa, a value of the mesh, not of the print "
                     "(docs/stiffness.md)")
    v = st.get("ventilation") or {}
    if v:
        lines.append(f"- ventilation: {v.get('count', 0)} vent hole(s), "
                     f"{v.get('open_area_mm2', 0):.0f} mm² open ({100 * v.get('open_share', 0):.1f} % of the sheet); "
                     f"{len(v.get('dropped', []))} of {v.get('candidates', 0)} candidate(s) left out where the FE "
                     "panel stress was too high")
    return lines + [""]


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list) and len(v) <= 8:
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def size_check_markdown(check: dict | None) -> list[str]:
    """Lines of the ticket's first section: the scale the arm rests on and its circumferences."""
    from reconstruction.size_report import size_check_lines

    lines = ["## Check the scale before printing", "",
             "The photos cannot show the arm's true size: it rests entirely on the scale assumed below.", ""]
    lines += [f"- **{label}**: {text}" for label, text in size_check_lines(check)]
    return lines + [""]


def crease_fe_lines(fe: dict | None) -> list[str]:
    """The ticket.md line on the crease cross-section FE (fabrication/crease_fe.py): its result, or
    that it did not run and what the arc model's check leaves open then."""
    if not fe:
        return ["- crease cross-section FE: not run (`fabrication.crease_fe: false`); the widths above come from "
                "the arc model's mean strain, and the strain at the groove's bonded corners can exceed it: run it "
                "before printing a new design (docs/fabrication_mechanics.md)"]
    if not fe.get("applicable"):
        return [f"- crease cross-section FE: not run ({fe['reason']})"]
    cal = fe["calibration"]
    return [f"- crease cross-section FE (CalculiX, large deformation, neo-Hookean Agilus30): {fe['classes_count']} "
            f"classes in {fe['fe_runs']} runs; strain averaged over 0.25 mm at its peak up to "
            f"{100 * fe['max_tension']:.0f} % tension (allowed {100 * fe['allowable_tension']:.0f} %) and "
            f"{-100 * fe['max_compression']:.0f} % compression (allowed {100 * fe['allowable_compression']:.0f} %); "
            f"peel at the groove edge up to {fe['max_peel_mpa']:.2f} MPa; FE / arc model {cal['fe_over_arc_min']:.2f} to "
            f"{cal['fe_over_arc_max']:.2f} (corner peak up to {cal['fe_over_arc_corner_max']:.2f}); smallest margin "
            f"{fe['min_margin']:.3f}: **{'ok' if fe['ok'] else 'FAILS'}**"]


def crease_extras_lines(ex: dict | None) -> list[str]:
    """The ticket.md lines on what the arc model leaves out (fabrication/crease_extras.py)."""
    if not ex:
        return []
    sm, nm, sk, ov = ex["seam"], ex["neighbour_misfit"], ex["skin_side_compression"], ex["overlap_panels"]
    return [f"- not in the fold check's arc model, counted on the folded pose (not gated; "
            f"docs/fabrication_mechanics.md): {ex['findings']} finding(s)",
            f"  - seam: the lifted overlap column stands off its neighbour by up to {sm['max_offset_mm']:.2f} mm at "
            f"{sm['creases']} seam crease(s), a shear of {100 * sm['max_shear_strain']:.0f} % over the crease width; "
            f"{sm['over_allowable']} over the tension allowable with it",
            f"  - neighbour misfit: posed neighbours miss each other's crease line by up to "
            f"{nm['max_misfit_mm']:.2f} mm (up to {100 * nm['max_misfit_strain']:.0f} % more strain); "
            f"{nm['over_allowable']} crease(s) over the tension allowable with it",
            f"  - skin-side compression (strip bent about its mid-surface): up to {100 * sk['max_strain']:.0f} %, "
            f"{sk['over_allowable']} crease(s) over the {100 * sk['allowable_compressive_strain']:.0f} % allowed",
            f"  - overlap panels in the collision test: {ov['colliding_pairs']} colliding pair(s) of "
            f"{ov['pieces']} overlap piece(s), deepest {ov['max_penetration_mm']:.2f} mm"]


def ticket_markdown(t: dict) -> str:
    """Human-readable summary of a ticket dict."""
    p, fc, th, cl = t["placement"], t["fold_check"], t["thumb_hole"], t["closure"]
    lines = [f"# Print ticket: origami orthosis ({t['software']})", ""]
    if t.get("patient_label"):
        lines += [f"Label: {markdown_text(t['patient_label'])}", ""]
    lines += size_check_markdown(t.get("size_check"))
    lines += [f"Printer: **{t['printer']['name']}**, tray {_fmt(t['printer']['tray_mm'])} mm. "
              f"File: `{t['files']['3mf']['name']}` (sha256 {t['files']['3mf']['sha256'][:16]}...).", "",
              "## Materials (masses are estimates)", "",
              "| body | material | volume (cm³) | density (g/cm³, est.) | mass (g, est.) | file |",
              "|---|---|---:|---:|---:|---|"]
    for r in t["materials"]:
        lines.append(f"| {r['role']} | {r['material']} | {r['volume_cm3']:.2f} | {r['density_g_cm3']:.3f} | "
                     f"{r['mass_g_estimate']:.1f} | `{r['stl']}` |")
    lines += [f"| **total** | | **{t['total_volume_cm3']:.2f}** | | **{t['total_mass_g_estimate']:.1f}** | |", "",
              t["mass_note"] + ".", "",
              "## Placement", "",
              f"- extent {_fmt(p['extent_mm'])} mm (x, y, z), rotated {p['rotation_deg']:.1f}° about z, "
              f"centred on the tray, lowest point at z = 0",
              f"- bounds {_fmt(p['bounds_min_mm'])} .. {_fmt(p['bounds_max_mm'])} mm in the tray frame "
              f"(margin {p['margin_mm']:g} mm)", "",
              "## Supports", "", t["supports"]["why"], "",
              "## Embodiment", "",
              f"- {t['embodiment'].get('hinge', 'full')} hinge: "
              + hinge_kind(t["embodiment"].get("hinge", "full")).ticket_sentence(t["embodiment"]),
              f"- sheet thickness {t['fabrication_options']['thickness_mm']:g} mm, thickened towards the outer side "
              f"(top = outer side); crease widths {t['embodiment']['crease_width_min_mm']:.2f} to "
              f"{t['embodiment']['crease_width_max_mm']:.2f} mm, each as wide as its fold needs "
              f"(never below {t['fabrication_options']['crease_width_mm']:g} mm); "
              f"{t['embodiment']['bevelled_creases']} valley groove(s) with bevelled walls",
              f"- {t['embodiment']['faces']} faces; panels {t['embodiment']['panels_components']} pieces, crease body "
              f"{t['embodiment']['creases_components']} piece(s); intersection of the two bodies "
              f"{t['embodiment']['intersection_volume_mm3']:.3g} mm³", "",
              "## Fold check", "",
              f"- model: {fc['model']}",
              f"- allowables (estimates, calibrate with `orthosis coupon`): tension "
              f"{100 * fc['allowable_tensile_strain']:.0f} % = elongation at break {100 * fc['elongation_at_break']:.0f} % "
              f"/ safety factor {fc['safety_factor']:g}; compression {100 * fc['allowable_compressive_strain']:.0f} %",
              f"- {fc['crease_count']} creases, {fc['failing']} failing; largest valley {fc['max_valley_deg']:.1f}°, "
              f"largest mountain {fc['max_mountain_deg']:.1f}°",
              f"- worst tension {100 * fc['max_tensile_strain']:.1f} % (edge {fc['worst'].get('tensile', {}).get('edge')}), "
              f"worst compression {100 * fc['max_compressive_strain']:.1f} % "
              f"(edge {fc['worst'].get('compressive', {}).get('edge')}), smallest margin {fc['min_margin']:.3f} "
              f"(edge {fc['worst'].get('margin', {}).get('edge')})"]
    fs = fc.get("folded_solid")
    if fs:
        arm = ("not checked (no cloud)" if fs["max_arm_intrusion_mm"] is None else
               f"{fs['max_arm_intrusion_mm']:.2f} mm (tolerance {fs['arm_intrusion_tolerance_mm']:g} mm; "
               f"{fs['arm_intrusion']['points_checked']} cloud points checked)")
        lines += [f"- folded solid (every panel, with its thickness, in its folded pose): "
                  f"{fs['panel_collisions']} colliding panel pair(s), deepest {fs['max_penetration_mm']:.3f} mm "
                  f"(tolerance {fs['penetration_tolerance_mm']:g} mm); inner face into the arm {arm}: "
                  f"**{'ok' if fs['ok'] else 'FAILS'}**"]
    lines += crease_extras_lines(fc.get("extras")) + crease_fe_lines(fc.get("crease_fe"))
    failing = [r for r in fc["creases"] if not r["ok"]]
    if failing:
        lines += [f"- **{'error' if fc['action'] == 'error' else 'warning'}: these creases fail at their width** "
                  "(crease material past its allowable, or panels colliding):", "",
                  "| edge | fold angle | width | tension | compression | width needed |", "|---:|---:|---:|---:|---:|---:|"]
        lines += [f"| {r['edge']} | {r['fold_angle_deg']:.1f}° | {_fmt(r['width_mm'])} mm | "
                  f"{100 * r['tensile_strain']:.0f} % | {100 * r['compressive_strain']:.0f} % | "
                  f"{_fmt(r['width_needed_mm'])} mm |" for r in failing[:20]]
    lines += [""] + fit_markdown(t.get("fit")) + stiffness_markdown(t.get("stiffness"))
    lines += ["## Thumb hole", ""]
    if th.get("cut") and th.get("from") == "segment":
        lines.append(f"- cut automatically along the thumb lying against the hand (crop segment): tube radius up to "
                     f"{max(th['hole_radius_mm']) - th['clearance_mm']:.1f} mm + clearance {th['clearance_mm']:g} mm, "
                     f"{th['area_mm2']:.0f} mm² over {len(th['faces'])} faces ({th['pieces']} piece(s) in the flat "
                     "pattern)")
    elif th.get("cut"):
        lines.append(f"- cut automatically: thumb radius {th['thumb_radius_mm']:.1f} mm + clearance "
                     f"{th['clearance_mm']:g} mm, {th['area_mm2']:.0f} mm² over {len(th['faces'])} faces "
                     f"({th['pieces']} piece(s) in the flat pattern)")
    else:
        lines.append(f"- none: {th.get('reason', 'not requested')}")
    lines += ["", "## Closure", ""]
    if cl["kind"] == "none" or not cl.get("pairs"):
        lines.append(f"- none ({cl.get('reason', cl['kind'])})")
    else:
        size = (f"Ø {cl['hole_diameter_mm']:g} mm" if cl["kind"] == "holes"
                else f"{cl['slot_length_mm']:g} x {cl['slot_width_mm']:g} mm")
        lines.append(f"- {cl['pairs']} {cl['kind'][:-1]} pair(s), {size}, through the overlap column and the column "
                     "it closes onto (aligned when folded)")
    lines += ["", "## Design", "", "| parameter | value |", "|---|---|"]
    for k, v in t["design"].get("parameters", {}).items():
        lines.append(f"| {k} | {_fmt(v)} |")
    lines += ["", "| metric | value |", "|---|---|"]
    for k, v in t["design"].get("metrics", {}).items():
        lines.append(f"| {k} | {_fmt(v)} |")
    rb = t["readback"]
    lines += ["", "## Checks", "",
              f"- {rb['reader']}: {rb['warnings']} warnings; "
              + ", ".join(f"{o['name']}: {o['material']}, manifold and oriented = {o['manifold_oriented']}"
                          for o in rb["objects"])]
    if rb.get("assembly"):
        lines.append(f"- load {t['files']['3mf']['name']}: one object ({rb['assembly']['name']}) holding both bodies, "
                     f"{rb['build_items']} build item, so arranging the tray moves them together; the STL files only "
                     "where the software cannot read 3MF, both loaded at once with their positions kept "
                     "(docs/print_handoff.md)")
    lines.append("")
    return "\n".join(lines)


def write_ticket(out_dir: str | Path, ticket: dict) -> tuple[Path, Path]:
    """Write ticket.json and ticket.md atomically into ``out_dir``."""
    out_dir = Path(out_dir)
    write_json(out_dir / "ticket.json", ticket)
    with atomic_path(out_dir / "ticket.md") as tmp:
        tmp.write_text(ticket_markdown(ticket), encoding="utf-8")   # the summary uses ³, °, Ø
    return out_dir / "ticket.json", out_dir / "ticket.md"
