"""``orthosis stiffness``: how well the print holds the wrist, computed on CalculiX.

:func:`run_stiffness` embodies the print exactly as the fabrication stage does (fabrication.stage.
prepare_print, with every candidate vent hole cut), builds the FE model of it folded on the arm
(fabrication/stiffness/build.py, model.py), runs the load cases and writes stiffness.json: the
stiffness per case, the wrist rotation under the hand's weight and under the test moments, the
peak crease strain and panel stress under load, whether the target holds, the vent holes the
fabrication stage is to cut and the frontier (the same design embodied with every other hinge
kind, ``compare_hinges``).  Without fold stops the model is linear, so flexion and extension,
radial and ulnar deviation, pronation and supination are one solve each; with stops (bevelled
valleys) their contact is settled in every case, at the hand's weight and at the test moment.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fabrication.stiffness.build import CONSTRAINT_ZONE_SHEETS, build
from fabrication.stiffness.model import CASES, assemble, load_frame, solve_many
from fabrication.vents import VentOptions, fe_outline, vent_candidates
from mechanics.fe import ccx
from mechanics.hinges import hinge_kinds
from mechanics.fe.materials import AGILUS_POISSON, VERO_POISSON, Elastic, shore_a_to_young_mpa
from pipeline.config import validate_section
from pipeline.errors import InputError
from pipeline.io import write_json
from pipeline.log import get_logger

log = get_logger("fabrication.stiffness")

# Published figures the ticket compares the print with (docs/stiffness.md gives the sources in full).
REFERENCES = (
    "the wrist joint itself (six cadaver wrists, ±2 N·m): 0.15 to 0.4 N·m/° (8.6 to 23 N·m/rad) depending on "
    "the direction (J Bone Joint Surg Am 2011, PMC3016043)",
    "the living wrist's own passive moment is near zero over the central 150° of flexion-extension "
    "(10 healthy adults; Delp et al. 1996, J Biomech 29(10)): the orthosis must carry what the muscles do not",
    "12 common prefabricated wrist orthoses on a wrist robot: only those with a volar stay (or volar and dorsal "
    "stays) added significant stiffness (Seegmiller et al. 2016, J Rehabil Res Dev 53(6))",
)

PAIRS = {"flexion": "extension", "radial": "ulnar", "pronation": "supination"}
BENDING = ("flexion", "extension", "radial", "ulnar")


def _sig(x: float, digits: int = 4) -> float:
    """Rounded to ``digits`` significant digits: the FE's last digits differ between CPUs."""
    if x == 0 or not math.isfinite(x):
        return float(x)
    return float(f"{x:.{digits}g}")


def excluded_vent_faces(prep) -> set[int]:
    """Faces that get no vent: closure features' faces and faces the thumb hole cuts."""
    out = set()
    for f in prep.closure_info.get("features") or []:
        out |= {int(f["overlap_face"]), int(f["mate_face"])}
    for f in prep.thumb_info.get("faces_cut", []) or []:
        out.add(int(f))
    return out


def _thumb_faces(prep) -> set[int]:
    """Faces whose printed triangle the thumb hole reaches (none without a hole)."""
    from fabrication.embody import triangles_to_cross_section

    hole = prep.emb.sheet
    tri = prep.pattern.flat_triangles()
    full = triangles_to_cross_section(tri)
    missing = full - hole           # every cut-out: thumb hole and closure features
    out = set()
    if missing.is_empty():
        return out
    for f in range(len(tri)):
        if not (triangles_to_cross_section(tri[f:f + 1]) ^ missing).is_empty():
            out.add(f)
    return out


def run_stiffness(fold_path, design_json, points, crop, fabrication: dict | None, stiffness: dict | None,
                  ellipses: list[dict], out_json: str | Path, figure_png: str | Path | None = None,
                  thumb_point_mm=None) -> dict:
    """Compute the stiffness of the print and write ``out_json`` (and the figure).

    fold_path: the crease pattern; points (N, 3) world mm (arm and thumb) or None; crop: the crop as
    applied; fabrication, stiffness: the config sections; ellipses: ellipses.json's "ellipses"
    (world mm: the arm's axes); thumb_point_mm: a point on the thumb (the radial side) or None.
    Returns the record written (plus "timings_s", kept out of the file).
    """
    from design.fold_file import read_fold
    from fabrication.stage import FabricationOptions

    t0 = time.perf_counter()
    st = validate_section("stiffness", stiffness)
    opts = FabricationOptions.from_dict(fabrication)
    vent_opts = VentOptions.from_dict((fabrication or {}).get("vents"))
    pattern = read_fold(fold_path)
    if len(ellipses) < 2:
        raise InputError("ellipses.json: the stiffness stage needs at least two ellipses (the arm's axis)")
    ccx.require_engine("stiffness")
    frame = load_frame(ellipses, thumb_point_mm, st["hand"])
    rigid = Elastic("VERO", float(st["rigid_young_mpa"]), VERO_POISSON, "config stiffness.rigid_young_mpa")
    compliant = Elastic("AGILUS", shore_a_to_young_mpa(float(st["compliant_shore_a"])), AGILUS_POISSON,
                        "config stiffness.compliant_shore_a, Ruess' relation")
    # this print, and (compare_hinges) the same design with every other hinge kind: all their load
    # cases go to CalculiX together, `threads` at a time
    variants = [opts] + ([replace(opts, hinge=k) for k in hinge_kinds() if k != opts.hinge]
                         if st["compare_hinges"] else [])
    t_build = time.perf_counter()
    models = [model_of(v, pattern, points, crop, vent_opts, st, frame, rigid, compliant) for v in variants]
    t_build = time.perf_counter() - t_build
    t_solve = time.perf_counter()
    moments = test_moments(st)
    probe = float(st["hand_weight_moment_nm"])
    jobs = [(k, m["asm"], c, moments[c], probe if m["unilateral"] else None)
            for k, m in enumerate(models) for c in m["solve"]]
    solved = solve_many(jobs, frame, int(st["threads"]), float(st["timeout_s"]))
    t_solve = time.perf_counter() - t_solve
    evals = [summarise(solved[k], m["unilateral"], st, m["built"].constraint_zone) for k, m in enumerate(models)]
    main, ev = models[0], evals[0]
    prep, candidates, built, asm = main["prep"], main["candidates"], main["built"], main["asm"]
    raw, cases = ev["raw"], ev["cases"]
    tgt = st["target"]
    checks, hand_weight_rot = ev["checks"], ev["hand_weight_rotation_deg"]
    allow = float(st["panel_allowable_mpa"])
    vents = choose_vents(candidates, raw, built, prep, allow * vent_opts.max_stress_share)
    stress_ok = all(c["max_panel_stress_mpa"] <= allow for c in cases)
    fasteners = fastener_check(raw, built, prep, allow)
    soft = opts.materials["compliant"]
    allow_strain = soft.elongation_at_break_pct / 100.0 / soft.safety_factor
    # the peak is an element's largest integration-point strain: at the groove's corners it grows with
    # mesh refinement (docs/stiffness.md), so this check is conservative rather than exact
    strain_ok = all(c["peak_crease_strain"] <= allow_strain for c in cases)
    record = {
        "engine": "CalculiX", "engine_version": ccx.version(),
        "target": {"hand_weight_moment_nm": st["hand_weight_moment_nm"], **tgt},
        "ok": bool(all(checks.values()) and stress_ok and strain_ok and fasteners["ok"]),
        "checks": {**checks, "panel_stress": stress_ok, "crease_strain": strain_ok, "fasteners": fasteners["ok"]},
        "allowables": {"panel_stress_mpa": allow, "crease_strain": _sig(allow_strain)},
        "cases": cases,
        "hand_weight_rotation_deg": _sig(hand_weight_rot),
        "hand": st["hand"],
        "model": {
            "analysis": ("linear elastic, fold stops as unilateral contact (active set)" if asm.unilateral
                         else "linear elastic"),
            "elements": int(len(built.model.wedges)), "element_type": "C3D15 (quadratic wedge)",
            "inverted_crease_elements_left_out": built.dropped_elements,
            "nodes": int(len(built.model.xyz)), "mesh_mm": st["mesh"],
            "held_nodes": asm.held_nodes, "hand_nodes": asm.hand_nodes, "closure_ties": asm.ties,
            "held_length_mm": st["held_length_mm"],
            "materials": {"rigid": {"name": opts.materials["rigid"].name, "young_mpa": rigid.young_mpa,
                                    "poisson": rigid.poisson, "estimate": True},
                          "compliant": {"name": opts.materials["compliant"].name,
                                        "young_mpa": _sig(compliant.young_mpa), "poisson": compliant.poisson,
                                        "shore_a": st["compliant_shore_a"], "estimate": True,
                                        "model": "linear elastic, E from Shore A by Ruess' relation"}},
            "axes": {"long": np.round(frame.long, 4).tolist(), "radial": np.round(frame.radial, 4).tolist(),
                     "dorsal": np.round(frame.dorsal, 4).tolist()},
        },
        "fold_stops": fold_stops_record(st, asm, raw),
        "ventilation": vents,
        "fasteners": fasteners,
        "panel_stress_zone": {"reach_mm": _sig(CONSTRAINT_ZONE_SHEETS * float(prep.emb.thickness_mm)),
                              "elements": int(built.constraint_zone.sum()) if built.constraint_zone is not None else 0,
                              "note": "max_panel_stress_mpa leaves out the elements at and within one sheet "
                                      "thickness of a tie, the held nodes and the hand's rigid body, whose "
                                      "stress is the idealised support's (singular in theory: its value "
                                      "depends on the mesh); "
                                      "the fasteners are checked by their forces instead"},
        "references": list(REFERENCES),
    }
    record["frontier"] = [{**frontier_point(opts.hinge, prep, record["ok"], cases, hand_weight_rot),
                           "fails": sorted(k for k, v in record["checks"].items() if not v)}]
    for v, m, e in zip(variants[1:], models[1:], evals[1:]):
        record["frontier"].append(alternative_point(v, m["prep"], e, st,
                                                    fastener_check(e["raw"], m["built"], m["prep"], allow)))
        log.info("stiffness: the same design with the %s hinge: flexion %.1f°, %s", v.hinge,
                 record["frontier"][-1]["flexion_deg"],
                 "holds the wrist" if record["frontier"][-1]["holds_the_wrist"] else "does not hold the wrist")
    record["sweep_estimate"] = sweep_estimate(design_json, opts, st, cases)
    record["verdict"] = verdict(record)
    out_json = Path(out_json)
    write_json(out_json, record)
    if figure_png is not None:
        from fabrication.stiffness.figure import render_strain

        worst = max((c for c in cases if c["name"] in BENDING), key=lambda c: c["rotation_deg"])["name"]
        render_strain(figure_png, built, raw[worst], worst, record, frame.moment_axis(worst), allow_strain)
    total = time.perf_counter() - t0
    log.info("stiffness: %s in %.1f s (model %.1f s, CalculiX %.1f s): %s", out_json, total, t_build, t_solve,
             record["verdict"])
    return {**record, "timings_s": {"build_s": t_build, "solve_s": t_solve, "total_s": total}}


def test_moments(st: dict) -> dict[str, float]:
    """The test moment (N·m) of every load case from the target."""
    tgt = st["target"]
    return {c: float(tgt["torsion_moment_nm"] if c in ("pronation", "supination") else tgt["bending_moment_nm"])
            for c in CASES}


def model_of(opts, pattern, points, crop, vent_opts, st: dict, frame, rigid, compliant) -> dict:
    """The embodiment of the design under ``opts`` (crease widths, thumb hole, closure and every
    candidate vent, cut as the FE's outlines) and its FE model: {"prep", "candidates", "built",
    "asm", "unilateral" (fold stops bear), "solve": the load cases to run (without stops the
    linear model's mirror pairs once)}."""
    from fabrication.stage import prepare_print

    prep0 = prepare_print(pattern, points, crop, opts)
    excluded = excluded_vent_faces(prep0) | _thumb_faces(prep0)
    candidates = vent_candidates(pattern, prep0.widths, vent_opts, excluded)
    prep = (prepare_print(pattern, points, crop, opts, vents=[fe_outline(c) for c in candidates]) if candidates
            else prep0)
    built = build(prep, st, frame.long, bool(st["fold_stops"]))
    asm = assemble(built.model, rigid, compliant, built.held, built.hand, built.ties, built.stops, built.fasteners)
    return {"prep": prep, "candidates": candidates, "built": built, "asm": asm, "unilateral": asm.unilateral,
            "solve": CASES if asm.unilateral else tuple(PAIRS)}


def sweep_estimate(design_json, opts, st: dict, cases: list[dict]) -> dict | None:
    """The sweep's reduced stiffness estimate (design/stiffness_estimate.py) of this design, beside
    the FE's figures: every run checks the estimate the sweep ranked with.  None without the
    design's vertices."""
    from design.stiffness_estimate import estimate_from_vertices
    from pipeline.io import read_json

    try:
        verts = np.asarray(read_json(design_json)["vertices_mm"], dtype=np.float64)
    except (KeyError, TypeError, ValueError, OSError):
        return None
    est = estimate_from_vertices(verts, opts.hinge_spec(), st)
    by = {c["name"]: c for c in cases}
    fe_b = max(by[c]["rotation_deg"] for c in BENDING)
    fe_t = max(by[c]["rotation_deg"] for c in ("pronation", "supination"))
    return {"model": "rigid panels and elastic crease strips (mechanics/rbsm.py), calibrated (docs/stiffness.md)",
            "bending_deg": _sig(est["wrist_bending_deg"]), "torsion_deg": _sig(est["wrist_torsion_deg"]),
            "fe_bending_deg": _sig(fe_b), "fe_torsion_deg": _sig(fe_t),
            "bending_error": _sig(est["wrist_bending_deg"] / fe_b - 1.0) if fe_b > 0 else None,
            "torsion_error": _sig(est["wrist_torsion_deg"] / fe_t - 1.0) if fe_t > 0 else None}


def fold_stops_record(st: dict, asm, raw: dict) -> dict:
    """stiffness.json's ``fold_stops``: the contact pairs modelled and, per load case, how many
    bear under the test moment and the largest and total force they carry (N)."""
    n = len(asm.stops) if asm.stops is not None else 0
    out = {"modelled": bool(st["fold_stops"]), "contact_pairs": n,
           "note": ("the valley walls are bevelled to bear at the design angle only where the fold needs the "
                    "bevel (mechanics/hinges/membrane.py); "
                    + ("none does in this design" if not n else "their contact is solved in every load case"))}
    if n:
        out["cases"] = [{"name": c, "bearing": int(raw[c]["stops_bearing"]),
                         "max_force_n": _sig(raw[c]["stop_force_max_n"]),
                         "total_force_n": _sig(raw[c]["stop_force_total_n"]),
                         "contact_rounds": int(raw[c]["contact_rounds"])} for c in CASES]
    return out


def panel_stress_outside(r: dict, zone: np.ndarray | None) -> float:
    """Peak panel von Mises stress (MPa) of one load case outside the constraint zone (build.
    constraint_zone): what the panels carry away from the idealised ties and supports."""
    vm = np.asarray(r["panel_stress"])
    if zone is None or not len(vm):
        return float(vm.max(initial=0.0))
    keep = ~zone[np.asarray(r["stress_elements"]) - 1]
    return float(vm[keep].max(initial=0.0))


def summarise(raw: dict, unilateral: bool, st: dict, zone: np.ndarray | None = None) -> dict:
    """The load cases' records (moment, rotation, stiffness, peak crease strain, panel stress
    outside the constraint zone and at it, the largest fastener force), the rotation under the
    hand's weight and the target's checks, from one model's results."""
    raw = dict(raw)
    if not unilateral:              # linear: the opposite sense is the same solve, mirrored
        for a, b in PAIRS.items():
            raw[b] = raw[a]
    tgt = st["target"]
    cases, rot_hw = [], []
    for c in CASES:
        r = raw[c]
        m_end, th_end = r["moment_nm"][-1], r["rotation_rad"][-1]
        k = m_end / th_end if th_end > 0 else float("inf")
        hw = float(np.interp(float(st["hand_weight_moment_nm"]), [0.0, *r["moment_nm"]], [0.0, *r["rotation_rad"]]))
        if c in BENDING:
            rot_hw.append(math.degrees(hw))
        cases.append({"name": c, "moment_nm": _sig(m_end), "rotation_deg": _sig(math.degrees(th_end)),
                      "stiffness_nm_per_rad": _sig(k), "stiffness_nm_per_deg": _sig(k * math.pi / 180.0),
                      "peak_crease_strain": _sig(r["peak_crease_strain"]),
                      "max_panel_stress_mpa": _sig(panel_stress_outside(r, zone)),
                      "max_panel_stress_at_constraints_mpa": _sig(r["max_panel_stress_mpa"]),
                      "max_fastener_force_n": _sig(float(np.linalg.norm(r.get("fastener_force_n", np.zeros((0, 3))),
                                                                        axis=1).max(initial=0.0)))})
    hand_weight_rot = max(rot_hw)
    checks = {"hand_weight": hand_weight_rot <= tgt["hand_weight_max_deg"],
              "bending": all(c["rotation_deg"] <= tgt["bending_max_deg"] for c in cases if c["name"] in BENDING),
              "torsion": all(c["rotation_deg"] <= tgt["torsion_max_deg"] for c in cases
                             if c["name"] in ("pronation", "supination"))}
    return {"raw": raw, "cases": cases, "hand_weight_rotation_deg": hand_weight_rot, "checks": checks}


def frontier_point(hinge: str, prep, ok: bool, cases: list[dict], hand_weight_rot: float) -> dict:
    """One embodiment of the design: its stiffness against its worst crease margin."""
    by = {c["name"]: c for c in cases}
    inner = prep.pattern.assignment != "B"
    return {"hinge": hinge, "holds_the_wrist": bool(ok), "fold_check_ok": bool(prep.folds["ok"]),
            "min_crease_margin": _sig(float(prep.folds["min_margin"])),
            "crease_width_max_mm": _sig(float(prep.widths[inner].max(initial=0.0))),
            "flexion_deg": by["flexion"]["rotation_deg"], "radial_deg": by["radial"]["rotation_deg"],
            "pronation_deg": by["pronation"]["rotation_deg"], "hand_weight_deg": _sig(hand_weight_rot),
            "bending_stiffness_nm_per_rad": min(by[c]["stiffness_nm_per_rad"] for c in BENDING),
            "peak_crease_strain": max(c["peak_crease_strain"] for c in cases),
            "max_panel_stress_mpa": max(c["max_panel_stress_mpa"] for c in cases)}


def alternative_point(opts, prep, ev: dict, st: dict, fasteners: dict) -> dict:
    """The frontier point of the same design embodied under ``opts`` (another hinge kind), with
    every check this print gets: the target's, the crease strain, the panel stress, the fold check."""
    soft = opts.materials["compliant"]
    allow_strain = soft.elongation_at_break_pct / 100.0 / soft.safety_factor
    allow = float(st["panel_allowable_mpa"])
    checks = {**ev["checks"], "crease_strain": all(c["peak_crease_strain"] <= allow_strain for c in ev["cases"]),
              "fold_check": bool(prep.folds["ok"]),
              "panel_stress": all(c["max_panel_stress_mpa"] <= allow for c in ev["cases"]),
              "fasteners": bool(fasteners["ok"])}
    ok = all(checks.values())
    return {**frontier_point(opts.hinge, prep, ok, ev["cases"], ev["hand_weight_rotation_deg"]),
            "fails": sorted(k for k, v in checks.items() if not v)}


BEARING_CONCENTRATION = 3.0   # peak hoop stress at a loaded hole over its bearing stress F / (d t): about 1-1.5
                              # for a pin in a wide plate, 3 for an open hole in tension (Kirsch); 3 is kept


def fastener_check(raw: dict, built, prep, allow_mpa: float) -> dict:
    """What each closure fastener carries under the load cases, and what that does to its panels.

    raw: {case: solve_one's result}; built: the model (its fastener node sets); prep: the print
    (closure feature size, sheet and rigid thickness).  The forces are the summed nodal forces of
    each fastener's overlap-side node set: its shear (in the mate panel's plane) bears on the hole,
    stress BEARING_CONCENTRATION x F / (d t_rigid); its pull (along the panel normal) shears the
    panel round the head or washer (diameter d + 2 FASTENER_RING_MM), von Mises sqrt(3) F / (pi D t_rigid).
    """
    from fabrication.stiffness.model import FASTENER_RING_MM

    info = prep.closure_info
    n = len(built.fasteners)
    if n == 0:
        return {"count": 0, "ok": True}
    d = float(info.get("hole_diameter_mm") or info.get("slot_width_mm") or 0.0)
    layer = prep.spec.compliant_layer_mm
    t_rigid = float(prep.emb.thickness_mm) - float(layer or 0.0)
    xyz = built.model.xyz
    normals = []
    for _, mate in built.fasteners:
        p = xyz[mate] - xyz[mate].mean(axis=0)
        normals.append(np.linalg.svd(p, full_matrices=False)[2][-1])
    normals = np.array(normals)
    shear = np.zeros(n)
    pull = np.zeros(n)
    for r in raw.values():
        f = np.asarray(r["fastener_force_n"]).reshape(-1, 3)
        fn = np.einsum("ij,ij->i", f, normals)
        pull = np.maximum(pull, np.abs(fn))
        shear = np.maximum(shear, np.linalg.norm(f - fn[:, None] * normals, axis=1))
    head = d + 2.0 * FASTENER_RING_MM
    bearing = BEARING_CONCENTRATION * shear / (d * t_rigid) if d > 0 else np.zeros(n)
    pull_vm = math.sqrt(3.0) * pull / (math.pi * head * t_rigid)
    worst = float(max(bearing.max(), pull_vm.max()))
    return {"count": n, "feature_mm": _sig(d), "head_mm": _sig(head), "rigid_thickness_mm": _sig(t_rigid),
            "max_shear_n": _sig(float(shear.max())), "max_pull_n": _sig(float(pull.max())),
            "bearing_stress_mpa": _sig(float(bearing.max())), "pull_through_stress_mpa": _sig(float(pull_vm.max())),
            "bearing_concentration": BEARING_CONCENTRATION, "allowable_mpa": allow_mpa, "ok": bool(worst <= allow_mpa),
            "per_fastener": [{"shear_n": _sig(float(a)), "pull_n": _sig(float(b))} for a, b in zip(shear, pull)]}


def choose_vents(candidates: list[dict], raw: dict, built, prep, limit_mpa: float) -> dict:
    """Keep the candidate vents whose panel's peak von Mises stress (any case, vents cut) is below
    ``limit_mpa``: the model had every candidate cut, so the print, with fewer holes, is at least
    as stiff as computed."""
    from fabrication.vents import vent_cutouts

    if not candidates:
        info = vent_cutouts([])[1]
        return {**info, "candidates": 0, "dropped": [], "open_share": 0.0}
    # element -> face: the dominant face of its first corner node
    model = built.model
    elem_face = built.weights_face[model.node2d[model.wedges[:, 0]]]
    peak = np.zeros(prep.pattern.n_faces)
    zone = built.constraint_zone
    for r in raw.values():
        el = np.asarray(r["stress_elements"]) - 1
        keep = ~zone[el] if zone is not None else np.ones(len(el), dtype=bool)
        np.maximum.at(peak, elem_face[el[keep]], np.asarray(r["panel_stress"])[keep])
    keep = [c for c in candidates if peak[c["face"]] <= limit_mpa]
    dropped = [{"face": c["face"], "stress_mpa": _sig(float(peak[c["face"]]))} for c in candidates
               if peak[c["face"]] > limit_mpa]
    info = vent_cutouts(keep)[1]
    sheet_area = float(prep.emb.sheet.area()) + info["open_area_mm2"]
    return {**info, "candidates": len(candidates), "dropped": dropped, "stress_limit_mpa": _sig(limit_mpa),
            "open_share": round(info["open_area_mm2"] / sheet_area, 4) if sheet_area > 0 else 0.0}


def verdict(record: dict) -> str:
    """One sentence: does the print hold the wrist, and if not, by how much it misses."""
    cases = {c["name"]: c for c in record["cases"]}
    tgt = record["target"]
    worst_b = max((cases[c] for c in BENDING), key=lambda c: c["rotation_deg"])
    worst_t = max((cases[c] for c in ("pronation", "supination")), key=lambda c: c["rotation_deg"])
    text = (f"{tgt['bending_moment_nm']:g} N·m turns the wrist {worst_b['rotation_deg']:.1f}° in {worst_b['name']} "
            f"(target ≤ {tgt['bending_max_deg']:g}°), {tgt['torsion_moment_nm']:g} N·m twists it "
            f"{worst_t['rotation_deg']:.1f}° (≤ {tgt['torsion_max_deg']:g}°), the hand's weight "
            f"{record['hand_weight_rotation_deg']:.1f}° (≤ {tgt['hand_weight_max_deg']:g}°)")
    peak = max(c["peak_crease_strain"] for c in record["cases"])
    allow = record["allowables"]["crease_strain"]
    text += f"; the creases strain up to {100 * peak:.0f} % under these moments (allowed {100 * allow:.0f} %)"
    if record["ok"]:
        return "holds the wrist: " + text
    need = worst_b["rotation_deg"] / tgt["bending_max_deg"]
    if need <= 1.0:
        return f"holds the wrist's rotation, but not every check: {text}"
    alts = sorted(record.get("frontier", [])[1:], key=lambda p: (not p["holds_the_wrist"], p["flexion_deg"]))
    hint = " (docs/stiffness.md: what raises it)"
    if alts:
        p = alts[0]
        said = (f"; the same design with the {p['hinge']} hinge turns {p['flexion_deg']:.1f}° in flexion "
                f"(creases up to {p['crease_width_max_mm']:.1f} mm wide, fold check "
                f"{'passed' if p['fold_check_ok'] else 'FAILED'}")
        if p["holds_the_wrist"]:
            hint = said + (f") and holds it: set fabrication.hinge: {p['hinge']} and sweep.max_crease_width_mm to at "
                           f"least {math.ceil(p['crease_width_max_mm'])} mm, and check its creases with "
                           "fabrication.crease_fe: true first (docs/fabrication_mechanics.md)")
        else:
            why = {"panel_stress": f"a panel peaks at {p['max_panel_stress_mpa']:.0f} MPa "
                                   f"(allowed {record['allowables']['panel_stress_mpa']:g})",
                   "crease_strain": f"the creases strain to {100 * p['peak_crease_strain']:.0f} %",
                   "fold_check": "the fold check fails", "fasteners": "a fastener overloads its hole",
                   "hand_weight": "the hand's weight turns it too far",
                   "bending": "bending is not held", "torsion": "torsion is not held"}
            hint = said + "), but " + ", ".join(why.get(f, f) for f in p.get("fails", [])) + \
                " (docs/stiffness.md: what raises it)"
    return (f"does NOT immobilise the wrist: {text}; it would need about {need:.1f}x its bending stiffness" + hint)
