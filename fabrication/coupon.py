"""``orthosis coupon``: a small multi-material 3MF of test strips for a case's most demanding creases.

    orthosis coupon --config my_case.yaml [--fold results/CASE/design/crease_pattern.fold]
                    [--out-dir results/CASE/coupon] [--count 3]

Each strip carries one crease of the case with the width, groove top width, hinge and sheet
thickness the orthosis gets for it (mechanics/hinge.py): two rigid panels PANEL_MM long
across the crease and CREASE_LENGTH_MM along it, a compliant rim of half the minimum crease
width around them, k small holes in the first panel of strip k (k = 1, 2, 3), and a label
engraved LABEL_DEPTH_MM deep into the top face of the second panel (fabrication/label.py's
stroke font): "E<edge>" over "M<angle>" or "V<angle>", the crease's edge index in the FOLD file
and its fold, mountain or valley, in whole degrees.  The engraving opens upwards, so the strip
still prints flat without supports.  The strips are the creases with the smallest margin at the minimum width
(the hardest folds), always including the worst valley when the case has valleys.  The
print shop folds them by hand before printing the orthosis; docs/fabrication_mechanics.md
says how to judge them and how to feed a measured allowable back into the config.
Writes coupon.3mf (strict lib3mf read-back), coupon.json and coupon.md into --out-dir.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from manifold3d import CrossSection, Manifold, OpType

from fabrication.embody import body_of, check_bodies
from fabrication.fold_check import crease_widths
from design.fold_file import read_fold
from mechanics.hinge import HingeSpec, crease_strains, margin
from mechanics.hinges import hinge_kind
from fabrication.label import block_size_mm, text_cross_section
from fabrication.tolerances import CIRCLE_SEGMENTS
from pipeline.errors import InputError
from pipeline.io import atomic_path, write_json

PANEL_MM = 25.0               # each panel's length across the crease: long enough to hold and fold by hand
CREASE_LENGTH_MM = 30.0       # the crease length of a strip
GAP_MM = 8.0                  # between strips on the tray
MARK_DIAMETER_MM = 2.0        # identification holes in the first panel
MARK_PITCH_MM = 4.0
LABEL_DEPTH_MM = 0.5          # engraving depth into the second panel's top face
LABEL_UNIT_MM = 1.2           # font unit: characters 2 units wide and 4 tall between stroke centres
LABEL_STROKE_MM = 1.0         # engraved line width (PolyJet resolves about 0.1 mm; 1 mm reads by eye)
LABEL_MARGIN_MM = 2.0         # from the label to the panel's top edges


def label_lines(edge: int, fold_angle_deg: float) -> list[str]:
    """The strip's label: ["E<edge>", "M<angle>" or "V<angle>"] (angle in whole degrees)."""
    return [f"E{edge}", f"{'V' if fold_angle_deg > 0 else 'M'}{int(round(abs(fold_angle_deg)))}"]


def label_depth_mm(spec: HingeSpec) -> float:
    """LABEL_DEPTH_MM, at most half the rigid panel's thickness (t - h for a membrane hinge, t for full)."""
    rigid = spec.hinge.rigid_thickness_mm(spec.thickness_mm, spec.hinge_thickness_mm)
    return min(LABEL_DEPTH_MM, 0.5 * rigid)


def place_label(lines: list[str], x_range_mm: tuple[float, float], y_range_mm: tuple[float, float]) -> dict:
    """The label centred in the rectangle x_range x y_range (a panel's top face, coupon frame, mm),
    scaled down where it would come closer than LABEL_MARGIN_MM to an edge.  Returns {"lines",
    "origin_mm" (lower-left corner of the block), "unit_mm", "stroke_mm", "size_mm"}."""
    unit, stroke = LABEL_UNIT_MM, LABEL_STROKE_MM
    size = np.array(block_size_mm(lines, unit, stroke))
    room = np.array([x_range_mm[1] - x_range_mm[0], y_range_mm[1] - y_range_mm[0]]) - 2 * LABEL_MARGIN_MM
    shrink = min(1.0, float(np.min(room / size)))
    if shrink <= 0.4:
        raise InputError(f"coupon: the label {' '.join(lines)!r} does not fit a {room[0] + 2 * LABEL_MARGIN_MM:.1f} x "
                         f"{room[1] + 2 * LABEL_MARGIN_MM:.1f} mm panel top; expected a narrower groove")
    unit, stroke, size = unit * shrink, stroke * shrink, size * shrink
    centre = np.array([0.5 * (x_range_mm[0] + x_range_mm[1]), 0.5 * (y_range_mm[0] + y_range_mm[1])])
    return {"lines": lines, "origin_mm": (centre - 0.5 * size).round(6).tolist(), "unit_mm": round(unit, 6),
            "stroke_mm": round(stroke, 6), "size_mm": size.round(6).tolist()}


def pick_creases(fold_angle_deg: np.ndarray, crease: np.ndarray, spec: HingeSpec, count: int = 3) -> np.ndarray:
    """Edge indices (<= count) of the most demanding creases: smallest margin at the minimum
    width, the worst valley always among them when there is one.  fold_angle_deg (E,),
    crease (E,) bool."""
    idx = np.flatnonzero(crease)
    if len(idx) == 0:
        return idx
    m = margin(fold_angle_deg[idx], spec.min_width_mm, spec)
    order = idx[np.lexsort((idx, m))]
    picked = list(order[:count])
    valleys = [e for e in order if fold_angle_deg[e] > 0]
    if valleys and not any(fold_angle_deg[e] > 0 for e in picked):
        picked[-1] = valleys[0]
    return np.asarray(sorted(picked, key=lambda e: (margin(fold_angle_deg[[e]], spec.min_width_mm, spec)[0], e)))


def strip_bodies(x0_mm: float, width_mm: float, top_width_mm: float, spec: HingeSpec, marks: int,
                 label: list[str] | None = None
                 ) -> tuple[CrossSection, list[CrossSection], list[np.ndarray], CrossSection, dict | None]:
    """One strip starting at x0: (sheet outline, [bottom panel rectangles], [(8, 3) hull points
    of each panel], cut-outs, the label's placement (:func:`place_label`) on the second panel's
    top face or None).  The crease runs along y at the strip's middle; panels left and right of
    it, each PANEL_MM long; the compliant rim is half the minimum width."""
    rim = 0.5 * spec.min_width_mm
    length = CREASE_LENGTH_MM
    total = 2 * rim + 2 * PANEL_MM + width_mm
    sheet = CrossSection.square((total, length + 2 * rim)).translate((x0_mm, 0.0))
    lo_y, hi_y = rim, rim + length
    xs = [(x0_mm + rim, x0_mm + rim + PANEL_MM), (x0_mm + rim + PANEL_MM + width_mm, x0_mm + total - rim)]
    set_back = 0.5 * (top_width_mm - width_mm)          # bevel of the wall along the crease
    z_bottom = spec.compliant_layer_mm or 0.0          # the panels sit on the compliant layer, if any
    panels, hulls = [], []
    for k, (a, b) in enumerate(xs):
        panels.append(CrossSection.square((b - a, hi_y - lo_y)).translate((a, lo_y)))
        ta, tb = (a, b - set_back) if k == 0 else (a + set_back, b)
        bottom = [(a, lo_y), (b, lo_y), (b, hi_y), (a, hi_y)]
        top = [(ta, lo_y), (tb, lo_y), (tb, hi_y), (ta, hi_y)]
        hulls.append(np.array([(x, y, z_bottom) for x, y in bottom] + [(x, y, spec.thickness_mm) for x, y in top]))
    cx = xs[0][0] + 0.25 * PANEL_MM
    marks_cs = [CrossSection.circle(0.5 * MARK_DIAMETER_MM, CIRCLE_SEGMENTS).translate(
        (cx, lo_y + 0.5 * length + (j - 0.5 * (marks - 1)) * MARK_PITCH_MM)) for j in range(marks)]
    cuts = CrossSection.batch_boolean(marks_cs, OpType.Add) if marks_cs else CrossSection()
    placed = place_label(label, (xs[1][0] + set_back, xs[1][1]), (lo_y, hi_y)) if label else None
    return sheet, panels, hulls, cuts, placed


def build_coupon(rows: list[dict], spec: HingeSpec):
    """The two coupon bodies (fabrication.embody.Body) for ``rows`` [{width_mm, groove_top_width_mm,
    label (lines) or absent}], their checks, and the labels' placements (coupon frame) per row."""
    sheets, panels, hulls, cuts, labels = [], [], [], [], []
    x0 = 0.0
    for k, r in enumerate(rows):
        s, p, h, c, lab = strip_bodies(x0, r["width_mm"], r["groove_top_width_mm"], spec, k + 1, r.get("label"))
        sheets.append(s)
        panels += p
        hulls += h
        cuts.append(c)
        labels.append(lab)
        x0 += s.bounds()[2] - s.bounds()[0] + GAP_MM
    sheet = CrossSection.batch_boolean(sheets, OpType.Add) - CrossSection.batch_boolean(cuts, OpType.Add)
    panel_2d = CrossSection.batch_boolean(panels, OpType.Add) - CrossSection.batch_boolean(cuts, OpType.Add)
    t, h = spec.thickness_mm, spec.hinge_thickness_mm
    if spec.compliant_layer_mm is None:                 # compliant through the whole thickness
        p_solid = Manifold.extrude(panel_2d, t)
        c_solid = Manifold.extrude(sheet - panel_2d, t)
    else:
        p_solid = Manifold.extrude(panel_2d, t - h).translate((0.0, 0.0, h))
        p_solid = p_solid ^ Manifold.compose([Manifold.hull_points(np.ascontiguousarray(q)) for q in hulls])
        c_solid = Manifold.extrude(sheet, h)
    depth = label_depth_mm(spec)
    engraved = [Manifold.extrude(text_cross_section(lab["lines"], lab["unit_mm"], lab["stroke_mm"]), depth + 1.0)
                .translate((lab["origin_mm"][0], lab["origin_mm"][1], t - depth)) for lab in labels if lab]
    if engraved:                                         # open upwards: the panel's top face down to t - depth
        p_solid = p_solid - Manifold.batch_boolean(engraved, OpType.Add)
    body_p, body_c = body_of("coupon panels", p_solid), body_of("coupon creases", c_solid)
    return body_p, body_c, check_bodies(body_p.manifold, body_c.manifold), labels


def run_coupon(fold_path: str | Path, fabrication: dict, out_dir: str | Path, count: int = 3) -> dict:
    """Write coupon.3mf, coupon.json, coupon.md into ``out_dir`` for the crease pattern at
    ``fold_path`` under the config's ``fabrication`` section; returns the coupon.json dict."""
    from fabrication.stage import FabricationOptions
    from fabrication.threemf import PrintBody, check_3mf, place_on_tray, write_3mf
    from pipeline import __version__

    opts = FabricationOptions.from_dict(fabrication)
    spec = opts.hinge_spec()
    pattern = read_fold(fold_path)
    widths, tops = crease_widths(pattern, spec)
    crease = (pattern.assignment != "B") & np.isfinite(widths)
    picked = pick_creases(pattern.fold_angle_deg, crease, spec, count)
    if len(picked) == 0:
        raise InputError(f"{fold_path}: the crease pattern has no crease that can be printed; nothing to test")
    psi = pattern.fold_angle_deg[picked]
    tens, comp = crease_strains(psi, widths[picked], spec)
    rows = [{"strip": k + 1, "marks": k + 1, "edge": int(e), "kind": "valley" if p > 0 else "mountain",
             "fold_angle_deg": round(float(p), 3), "width_mm": round(float(widths[e]), 4),
             "groove_top_width_mm": round(float(tops[e]), 4), "tensile_strain": round(float(a), 5),
             "compressive_strain": round(float(c), 5),
             "margin_at_min_width": round(float(margin(psi[[k]], spec.min_width_mm, spec)[0]), 4),
             "label": label_lines(int(e), float(p))}
            for k, (e, p, a, c) in enumerate(zip(picked, psi, tens, comp))]
    body_p, body_c, checks, labels = build_coupon(rows, spec)
    for r, lab in zip(rows, labels):
        r["label_placement"] = {k: v for k, v in lab.items() if k != "lines"}
    rigid, compliant = opts.materials["rigid"], opts.materials["compliant"]
    bodies = [PrintBody(f"coupon panels ({rigid.name})", rigid.name, (*rigid.display_color, 255),
                        body_p.vertices_mm, body_p.triangles),
              PrintBody(f"coupon creases ({compliant.name})", compliant.name, (*compliant.display_color, 255),
                        body_c.vertices_mm, body_c.triangles)]
    xy = np.concatenate([body_p.vertices_mm[:, :2], body_c.vertices_mm[:, :2]])
    placement, place_info = place_on_tray(xy, (0.0, spec.thickness_mm), opts.printer.tray_mm, opts.printer.margin_mm,
                                          opts.printer.name)
    out = Path(out_dir)
    meta = {"Application": f"orthosis {__version__}",
            "Description": f"fold test coupon: {len(rows)} strips with the case's most demanding creases",
            "coupon_strips": json.dumps(rows, sort_keys=True)}
    with atomic_path(out / "coupon.3mf") as tmp:
        write_3mf(tmp, bodies, placement, meta, title="coupon")
        readback = check_3mf(tmp, bodies, placement, opts.printer.tray_mm)
    result = {"software": f"orthosis {__version__}", "hinge": spec.kind, "thickness_mm": spec.thickness_mm,
              "hinge_thickness_mm": spec.hinge_thickness_mm, "min_crease_width_mm": spec.min_width_mm,
              "safety_factor": compliant.safety_factor,
              "elongation_at_break": compliant.elongation_at_break_pct / 100.0,
              "allowable_tensile_strain": round(spec.allowable_tensile_strain, 5),
              "allowable_compressive_strain": round(spec.allowable_compressive_strain, 5),
              "panel_mm": PANEL_MM, "crease_length_mm": CREASE_LENGTH_MM,
              "label_depth_mm": label_depth_mm(spec), "strips": rows,
              "bodies": {k: (round(v, 4) if isinstance(v, float) else v) for k, v in checks.items()},
              "placement": place_info, "readback": readback}
    write_json(out / "coupon.json", result)
    with atomic_path(out / "coupon.md") as tmp:
        tmp.write_text(coupon_markdown(result), encoding="utf-8")
    return result


def coupon_markdown(c: dict) -> str:
    """The print shop's instructions for the coupon."""
    lines = ["# Fold test coupon", "",
             f"{len(c['strips'])} strips, {c['hinge']} hinge, sheet {c['thickness_mm']:g} mm"
             + hinge_kind(c["hinge"]).coupon_note(c["hinge_thickness_mm"])
             + ". Each strip's second panel carries an engraved label, two lines: E and the crease's edge "
             "index in the crease pattern's FOLD file, then M (mountain) or V (valley) and its fold angle in "
             "whole degrees; strip k also has k small holes in its first panel.", "",
             "| strip | label | crease (edge) | fold | width | groove top | strain at the design angle | allowed |",
             "|---:|---|---:|---|---:|---:|---:|---:|"]
    for r in c["strips"]:
        strain, allowed = ((r["tensile_strain"], c["allowable_tensile_strain"]) if r["kind"] == "mountain"
                           else (r["compressive_strain"], c["allowable_compressive_strain"]))
        lines.append(f"| {r['strip']} | {' / '.join(r['label'])} | {r['edge']} | {r['kind']} "
                     f"{abs(r['fold_angle_deg']):.1f}° | {r['width_mm']:.2f} mm "
                     f"| {r['groove_top_width_mm']:.2f} mm | {100 * strain:.0f} % "
                     f"({'tension' if r['kind'] == 'mountain' else 'compression'}) | {100 * allowed:.0f} % |")
    lines += ["", "Mountain: fold so that the panels' top faces (the side away from the tray) turn away from "
              "each other; valley: towards each other.", "",
              "How to test and judge it, and how to feed a result back into the config: "
              "docs/fabrication_mechanics.md, section \"The test coupon\".", ""]
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="the case's config (YAML)")
    parser.add_argument("--fold", default=None, help="crease pattern (default results/CASE/design/crease_pattern.fold)")
    parser.add_argument("--out-dir", default=None, help="output folder (default results/CASE/coupon)")
    parser.add_argument("--count", type=int, default=3, help="number of strips (most demanding creases), 1 to 10")


def run(args: argparse.Namespace) -> None:
    from pipeline.config import load_config

    config = load_config(args.config)
    if not 1 <= args.count <= 10:
        raise InputError(f"--count: {args.count} is not accepted; expected 1 to 10 strips")
    case = config["case"]
    fold = Path(args.fold) if args.fold else Path("results") / case / "design" / "crease_pattern.fold"
    if not fold.is_file():
        raise InputError(f"{fold}: crease pattern not found; expected the design stage's output (run the workflow "
                         "up to the design, or give --fold)")
    out = Path(args.out_dir) if args.out_dir else Path("results") / case / "coupon"
    result = run_coupon(fold, config["fabrication"], out, args.count)
    print(f"{out / 'coupon.3mf'}: {len(result['strips'])} strips (edges "
          f"{', '.join(str(r['edge']) for r in result['strips'])}); instructions in {out / 'coupon.md'}")
