"""The fabrication stage: crease pattern (FOLD) -> strained-joint bodies -> 3MF, STLs (fabrication/writers), ticket, render.

:func:`run_fabrication` is what ``orthosis fabricate`` and the Snakemake rule run.
Options come from the config section ``fabrication`` (:class:`FabricationOptions`).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from manifold3d import CrossSection, OpType

from fabrication.closure import ClosureOptions, closure_cutouts
from fabrication.embody import embody, mesh_defects, rim_for
from fabrication.fold_check import crease_widths, fold_check
from fabrication.crease_extras import crease_extras
from fabrication.crease_fe import CREASE_FE_PROCESSES, crease_fe_check
from fabrication.folded_solid import PENETRATION_TOL_MM, folded_solid_check
from mechanics.hinge import HingeSpec
from design.fold_file import read_fold
from fabrication.thumb_hole import ThumbHoleOptions, thumb_hole
from fabrication.threemf import PrintBody, place_on_tray
from fabrication.ticket import build_ticket, write_ticket
from fabrication.writers import PrintJob, writer, writers
from fabrication.writers.stl import names as stl_names
from pipeline import __version__
from pipeline.config import section_defaults, validate_section
from pipeline.errors import InputError
from pipeline.options import typed
from pipeline.io import read_json, without_run_facts
from pipeline.log import get_logger

log = get_logger("fabrication")

# keys of design.json that may identify a patient or a local path; never copied into outputs
PRIVATE_KEYS = {"case", "patient", "patient_id", "patient_name", "name", "subject", "input", "photos", "scan",
                "path", "paths", "file", "files", "source", "sources"}


_FAB = section_defaults("fabrication")     # the config schema's fabrication section: the one place of its defaults


@dataclass(frozen=True)
class PrinterOptions:
    """Config ``fabrication.printer``: name, build volume tray_mm (x, y, z), margin_mm kept free along the edges."""

    name: str = _FAB["printer"]["name"]
    tray_mm: tuple[float, float, float] = tuple(float(x) for x in _FAB["printer"]["tray_mm"])
    margin_mm: float = float(_FAB["printer"]["margin_mm"])

    @classmethod
    def from_dict(cls, d: dict | None, section: str = "fabrication.printer") -> "PrinterOptions":
        return _printer(validate_section(section, d))


@dataclass(frozen=True)
class MaterialOptions:
    """One material of ``fabrication.materials`` (rigid or compliant).  Densities and
    elongation at break are datasheet estimates (docs/fabrication_mechanics.md)."""

    name: str
    density_g_cm3: float
    display_color: tuple[int, int, int]
    elongation_at_break_pct: float | None = None
    safety_factor: float | None = None              # compliant only: tension allowed = elongation at break / this
    compression_allowable_pct: float | None = None  # compliant only: compressive strain allowed on valley folds

    @classmethod
    def from_dict(cls, d: dict | None, section: str) -> "MaterialOptions":
        """``section``: fabrication.materials.rigid or fabrication.materials.compliant."""
        return _material(validate_section(section, d))


def _printer(v: dict) -> PrinterOptions:
    return PrinterOptions(**typed(PrinterOptions, v))


def _material(v: dict) -> MaterialOptions:
    kw = typed(MaterialOptions, v)
    kw["display_color"] = tuple(int(c) for c in kw["display_color"])
    return MaterialOptions(**kw)


RIGID = _material(_FAB["materials"]["rigid"])
COMPLIANT = _material(_FAB["materials"]["compliant"])


@dataclass(frozen=True)
class FabricationOptions:
    """Config section ``fabrication`` (workflow/schemas/config.schema.yaml, which checks it and holds
    its defaults).  crease_width_mm: the smallest crease width (each crease gets what its fold
    needs); hinge: a kind of mechanics/hinges (full | membrane) with membrane thickness hinge_thickness_mm;
    arm_intrusion_tolerance_mm None: the design's max_protrusion_mm; fold_check warn | error;
    patient_label: written to the 3MF and ticket only when set; render: write the renders."""

    crease_width_mm: float = float(_FAB["crease_width_mm"])
    thickness_mm: float = float(_FAB["thickness_mm"])
    hinge: str = _FAB["hinge"]
    hinge_thickness_mm: float = float(_FAB["hinge_thickness_mm"])
    arm_intrusion_tolerance_mm: float | None = _FAB["arm_intrusion_tolerance_mm"]
    printer: PrinterOptions = field(default_factory=PrinterOptions)
    materials: dict = field(default_factory=lambda: {"rigid": RIGID, "compliant": COMPLIANT})
    closure: ClosureOptions = field(default_factory=ClosureOptions)
    thumb_hole: ThumbHoleOptions = field(default_factory=ThumbHoleOptions)
    fold_check: str = _FAB["fold_check"]
    crease_fe: bool = _FAB["crease_fe"]
    patient_label: str | None = _FAB["patient_label"]
    render: bool = _FAB["render"]

    @classmethod
    def from_dict(cls, d: dict | None) -> "FabricationOptions":
        v = validate_section("fabrication", d)
        kw = typed(cls, {k: x for k, x in v.items() if k not in ("printer", "materials", "closure", "thumb_hole")})
        kw["patient_label"] = v["patient_label"] or None
        return cls(**kw, printer=_printer(v["printer"]),
                   materials={"rigid": _material(v["materials"]["rigid"]),
                              "compliant": _material(v["materials"]["compliant"])},
                   closure=ClosureOptions(**typed(ClosureOptions, v["closure"])),
                   thumb_hole=ThumbHoleOptions(**typed(ThumbHoleOptions, v["thumb_hole"])))

    def as_dict(self) -> dict:
        """The config section these options are (FabricationOptions.from_dict(o.as_dict()) == o)."""
        out = asdict(self)
        out["printer"]["tray_mm"] = list(self.printer.tray_mm)
        for name, material in out["materials"].items():   # the rigid material has no allowables
            keys = _FAB["materials"][name]
            out["materials"][name] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in material.items() if k in keys}
        return out

    def hinge_spec(self) -> HingeSpec:
        """The hinge model's inputs (mechanics/hinge.py)."""
        return HingeSpec.from_fabrication(self.as_dict())


def output_names(options: FabricationOptions) -> dict[str, str]:
    """File names written into the output folder (the 3MF's and the STLs' are their writers', fabrication/writers)."""
    stl_rigid, stl_compliant = stl_names(options)
    return {"3mf": writer("3mf").files(options)[0], "ticket_json": "ticket.json", "ticket_md": "ticket.md",
            "stl_rigid": stl_rigid, "stl_compliant": stl_compliant, "render": "render.png",
            "folded_render": "folded_on_arm.png"}


def scrub(obj, dropped: list[str], where: str = ""):
    """Copy of a JSON-like ``obj`` without PRIVATE_KEYS and without path-like strings."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if str(k).lower() in PRIVATE_KEYS:
                dropped.append(f"{where}{k}")
                continue
            out[k] = scrub(v, dropped, f"{where}{k}.")
        return out
    if isinstance(obj, list):
        return [scrub(v, dropped, where) for v in obj]
    if isinstance(obj, str) and ("/" in obj or "\\" in obj):
        dropped.append(where.rstrip(".") or "(value)")
        return "(path removed)"
    return obj


def _read_design(path: str | Path) -> dict:
    d = read_json(path)
    if not isinstance(d, dict) or not isinstance(d.get("parameters"), dict) or not isinstance(d.get("metrics"), dict):
        raise InputError(f"{path}: expected a JSON object with 'parameters' and 'metrics' objects (design.json)")
    return d


def _read_size_check(path: str | Path) -> dict | None:
    """The ``size_check`` record of ellipses.json (None when the file predates it)."""
    d = read_json(path)
    check = d.get("size_check") if isinstance(d, dict) else None
    if check is not None and not (isinstance(check, dict) and {"smallest", "largest", "passed"} <= set(check)):
        raise InputError(f"{path}: size_check is malformed; expected the ellipses stage's record "
                         "(smallest, largest, passed, ...)")
    if check is not None and check["passed"] is False:
        raise InputError(f"{path}: the arm failed the size check (ellipses.size_check); expected an ellipse set "
                         "of human size: rerun the ellipses stage after fixing the scale")
    return check


def read_points(path: str | Path, allow_empty: bool = False) -> np.ndarray:
    """Cloud points (N, 3) world mm of a PLY (pipeline.io.read_points_ply).
    allow_empty: a PLY of no points gives (0, 3) (the crop's thumb.ply without a thumb), not an error."""
    from pipeline.io import read_points_ply

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found (the point cloud)")
    return read_points_ply(path, allow_empty=allow_empty)["points"]


@dataclass
class PreparedPrint:
    """The print as embodied, before any check of the folded solid: what the fabrication stage
    writes and the stiffness stage models (fabrication/stiffness).  widths, tops (E,) mm: crease
    widths at the groove bottom and top; folds: the fold check's record; emb: the two bodies."""

    pattern: object
    spec: HingeSpec
    widths: np.ndarray
    tops: np.ndarray
    folds: dict
    thumb_info: dict
    closure_info: dict
    vents_info: dict
    emb: object


def prepare_print(pattern, points: np.ndarray | None, crop: dict | None, opts: FabricationOptions,
                  vents: list[dict] | None = None) -> PreparedPrint:
    """Crease widths, fold check, thumb hole, closure features, vent holes and the embodiment.

    pattern: the CreasePattern; points (N, 3) world mm, thumb included, or None; crop: the crop as
    applied; vents: the vent holes to cut ([{"face", "centre_mm" [x, y], "diameter_mm"}], flat
    pattern frame), as the stiffness stage chose them (fabrication/vents.py), or None for none."""
    from fabrication.vents import vent_cutouts

    spec = opts.hinge_spec()
    w, t = opts.crease_width_mm, opts.thickness_mm
    compliant = opts.materials["compliant"]
    widths, tops = crease_widths(pattern, spec)
    eab = compliant.elongation_at_break_pct / 100.0
    folds = fold_check(pattern, spec, widths, eab, compliant.safety_factor, opts.fold_check)
    widths = np.where(np.isfinite(widths), widths, w)        # "warn": embody what can be embodied
    wants_thumb = opts.thumb_hole.enabled and any(p.get("name") == "thumb" for p in (crop or {}).get("planes", []) or [])
    wants_thumb |= opts.thumb_hole.enabled and any(g.get("name") == "thumb" for g in (crop or {}).get("segments", []) or [])
    hole, thumb_info = thumb_hole(pattern, points if wants_thumb else None, crop, opts.thumb_hole)
    if hole is not None:
        thumb_info["soft_rim_mm"] = 0.5 * w if opts.thumb_hole.soft_rim else 0.0
    panel_cuts = rim_for(hole, 0.5 * w if opts.thumb_hole.soft_rim else 0.0) if hole is not None else None
    closure, closure_info = closure_cutouts(pattern, tops, opts.closure, avoid=panel_cuts)
    vent_cut, vents_info = vent_cutouts(vents or [])
    cuts = [c for c in (hole, closure, vent_cut) if c is not None]
    sheet_cuts = CrossSection.batch_boolean(cuts, OpType.Add) if cuts else None
    emb = embody(pattern, widths, t, sheet_cuts, panel_cuts,
                 hinge_thickness_mm=spec.compliant_layer_mm, top_width_mm=tops, hinge=spec.kind)
    return PreparedPrint(pattern, spec, widths, tops, folds, thumb_info, closure_info, vents_info, emb)


def run_fabrication(fold_path: str | Path, design_json: str | Path, points_ply: str | Path | np.ndarray | None,
                    out_dir: str | Path, options: FabricationOptions | dict | None = None,
                    crop: dict | None = None, ellipses_json: str | Path | None = None,
                    stiffness: dict | None = None) -> dict:
    """Embody the crease pattern and write the print handoff into ``out_dir``.

    fold_path: FOLD 1.2 crease pattern (docs/CONTRACTS.md); design_json: design.json with
    "parameters" and "metrics"; points_ply: the arm's cloud (world mm; a PLY or an (N, 3) array),
    thumb included, or None: the thumb hole is fitted to its points beyond the "thumb" plane and
    the folded-solid check measures the orthosis against all of it (the workflow gives the crop
    stage's cropped.ply and thumb.ply); crop: the crop as applied (base_mm, planes: the crop
    stage's crop.json or the config's resolved crop section);
    ellipses_json: ellipses.json, whose ``size_check`` (the scale the cloud rests on and the
    arm's circumferences) opens the ticket, or None; stiffness: the stiffness stage's record
    (stiffness.json): its vent holes are cut and its summary goes into the ticket, or None.
    Writes what every print-format writer of fabrication/writers writes (orthosis.3mf first,
    then panels_<rigid>.stl, creases_<compliant>.stl), ticket.json, ticket.md and (when
    options.render) render.png and folded_on_arm.png.  Returns the ticket dict plus ``timings_s``
    ({"to_3mf_s", "folded_solid_s", "total_s"}, wall clock), which is logged but kept out of the
    written files.  Bad input raises InputError; a 3MF failing its strict read-back raises ThreeMFError.
    """
    t0 = time.perf_counter()
    opts = options if isinstance(options, FabricationOptions) else FabricationOptions.from_dict(options)
    out_dir = Path(out_dir)
    names = output_names(opts)
    pattern = read_fold(fold_path)
    design = _read_design(design_json)
    size_check = _read_size_check(ellipses_json) if ellipses_json is not None else None
    dropped: list[str] = []
    design_out = {"parameters": scrub(design["parameters"], dropped),
                  "metrics": scrub(without_run_facts(design["metrics"]), dropped)}
    fit = scrub(design["fit"], dropped) if isinstance(design.get("fit"), dict) else None
    if dropped:
        log.info("design.json: left out of the outputs (may identify a patient or a local path): %s", ", ".join(dropped))
    rigid, compliant = opts.materials["rigid"], opts.materials["compliant"]
    w, t = opts.crease_width_mm, opts.thickness_mm
    spec = opts.hinge_spec()
    log.info("crease pattern %s: %d faces (%d overlap), %d edges; %s hinge (compliant %.2f mm), crease width >= %.2f mm, "
             "thickness %.2f mm", fold_path, pattern.n_faces, int(pattern.face_overlap.sum()), len(pattern.edges),
             spec.kind, spec.hinge_thickness_mm, w, t)

    tol, tol_key = intrusion_tolerance(opts, design)
    points = (None if points_ply is None else np.asarray(points_ply, dtype=np.float64).reshape(-1, 3)
              if isinstance(points_ply, np.ndarray) else read_points(points_ply))
    vents = ((stiffness or {}).get("ventilation") or {}).get("holes")
    prep = prepare_print(pattern, points, crop, opts, vents=vents)
    widths, folds, thumb_info, closure_info, emb = prep.widths, prep.folds, prep.thumb_info, prep.closure_info, prep.emb
    t_fs = time.perf_counter()
    solid, folded = folded_solid_check(pattern, emb, points, tol)
    solid["arm_intrusion_tolerance_key"] = tol_key
    t_fs = time.perf_counter() - t_fs
    folds["folded_solid"] = solid
    folds["extras"] = crease_extras(pattern, folded, widths, folds, spec.hinge_thickness_mm, PENETRATION_TOL_MM)
    if opts.crease_fe:
        folds["crease_fe"] = crease_fe_check(pattern, spec, widths, prep.tops, CREASE_FE_PROCESSES)
        if folds["crease_fe"].get("applicable") and not folds["crease_fe"]["ok"]:
            folds["ok"] = False
            if opts.fold_check == "error":
                raise InputError(folds["crease_fe"]["message"])
            log.warning("%s", folds["crease_fe"]["message"])
    folds["ok"] = bool(folds["ok"] and solid["ok"])
    if not solid["ok"]:
        msg = folded_solid_message(pattern, solid, opts, tol_key)
        if opts.fold_check == "error":
            raise InputError(msg)
        log.warning("%s", msg)

    fab_params = {"crease_width_mm": w, "thickness_mm": t, "thickened_towards": "outer side (+z, top on the tray)",
                  "hinge": spec.kind, "hinge_thickness_mm": spec.hinge_thickness_mm,
                  "crease_width_max_mm": round(float(widths[pattern.assignment != "B"].max(initial=w)), 4),
                  "rigid_material": rigid.name, "compliant_material": compliant.name, "printer": opts.printer.name,
                  "closure": closure_info["kind"], "thumb_hole": bool(thumb_info.get("cut"))}
    job, place_info = print_job(emb, opts, _metadata(opts, design_out, fab_params, fold_path))
    files, t_3mf = write_print_files(job, out_dir, t0)
    if opts.render:
        files["render"] = names["render"]
        files["folded_render"] = names["folded_render"]
    materials = _materials(emb, job, names)
    embodiment = {k: (round(v, 4) if isinstance(v, float) else v) for k, v in emb.checks.items()}
    ticket = build_ticket(
        software=f"orthosis {__version__}",
        printer=asdict(opts.printer) | {"tray_mm": list(opts.printer.tray_mm)},
        materials=materials, placement=place_info, embodiment=embodiment, fold_check=folds,
        thumb_hole=thumb_info, closure=closure_info, design=design_out, readback=job.facts["3mf"]["readback"],
        files=files, fabrication_options=opts.as_dict(), patient_label=opts.patient_label, size_check=size_check,
        fit=fit, stiffness=stiffness_summary(stiffness))
    write_ticket(out_dir, ticket)
    if opts.render:   # last: the print handoff above is complete even if rendering fails
        _render(out_dir, names, job, opts, place_info, folded, solid, points, tol)
    log.info("fabrication: %.1f cm^3 %s + %.1f cm^3 %s, about %.0f g (estimate); %s in %.2f s",
             materials[0]["volume_mm3"] / 1e3, rigid.name, materials[1]["volume_mm3"] / 1e3, compliant.name,
             ticket["total_mass_g_estimate"], out_dir, time.perf_counter() - t0)
    # timings for callers (bench, log), never written into the ticket or the 3MF
    return {**ticket, "timings_s": {"to_3mf_s": t_3mf, "folded_solid_s": t_fs, "total_s": time.perf_counter() - t0}}


def stiffness_summary(record: dict | None) -> dict | None:
    """The ticket's ``stiffness`` section from the stiffness stage's record (stiffness.json)."""
    if record is None:
        return None
    keys = ("engine", "engine_version", "target", "ok", "checks", "allowables", "cases", "hand_weight_rotation_deg",
            "verdict", "frontier", "references", "panel_stress_zone", "sweep_estimate")
    out = {k: record[k] for k in keys if k in record}
    fa = record.get("fasteners") or {}
    out["fasteners"] = {k: v for k, v in fa.items() if k != "per_fastener"}
    vent = record.get("ventilation") or {}
    out["ventilation"] = {k: vent[k] for k in ("count", "open_area_mm2", "open_share", "diameter_mm", "candidates",
                                                "dropped") if k in vent}
    return out


def _metadata(opts: FabricationOptions, design_out: dict, fab_params: dict, fold_path: str | Path) -> dict[str, str]:
    """The 3MF's metadata strings: software, what it is, the design and fabrication parameters,
    the crease pattern's SHA-256 and (when set) the patient label."""
    rigid, compliant = opts.materials["rigid"], opts.materials["compliant"]
    software = f"orthosis {__version__}"
    metadata = {
        "Application": software,
        "Description": (f"Origami (Yoshimura) hand orthosis, strained-joint embodiment: rigid panels {rigid.name}, "
                        f"creases {compliant.name}; print flat on the tray, no supports"),
        "software_version": software,
        "design_parameters": json.dumps(design_out["parameters"], sort_keys=True),
        "design_metrics": json.dumps(design_out["metrics"], sort_keys=True),
        "fabrication_parameters": json.dumps(fab_params, sort_keys=True),
        "crease_pattern_sha256": hashlib.sha256(Path(fold_path).read_bytes()).hexdigest(),
    }
    if opts.patient_label:
        metadata["patient_label"] = opts.patient_label
    return metadata


def print_job(emb, opts: FabricationOptions, metadata: dict[str, str]) -> tuple[PrintJob, dict]:
    """The embodiment placed on the printer's tray, as the writers take it, and the placement's
    record.  RuntimeError if a placed body is not manifold once rounded to float32."""
    rigid, compliant = opts.materials["rigid"], opts.materials["compliant"]
    xy = np.concatenate([emb.panels.vertices_mm[:, :2], emb.creases.vertices_mm[:, :2]])
    placement, place_info = place_on_tray(xy, (0.0, opts.thickness_mm), opts.printer.tray_mm, opts.printer.margin_mm,
                                          opts.printer.name)
    bodies = [PrintBody(f"panels ({rigid.name})", rigid.name, (*rigid.display_color, 255),
                        emb.panels.vertices_mm, emb.panels.triangles),
              PrintBody(f"creases ({compliant.name})", compliant.name, (*compliant.display_color, 255),
                        emb.creases.vertices_mm, emb.creases.triangles)]
    placed = [(b.vertices_mm @ placement[:, :3].T + placement[:, 3], b.triangles) for b in (emb.panels, emb.creases)]
    for (v, tri), b in zip(placed, bodies):
        defects = mesh_defects(v, tri)
        if defects["nonmanifold_edges"] or defects["degenerate_triangles"]:
            raise RuntimeError(f"fabrication: {b.name} is not manifold once placed on the tray and rounded to "
                               f"float32 ({defects})")
    return PrintJob(bodies, placement, placed, metadata, opts), place_info


def write_print_files(job: PrintJob, out_dir: Path, t0: float) -> tuple[dict, float]:
    """Run every registered writer (fabrication/writers, the 3MF first) into ``out_dir``.
    Returns (ticket.json's "files" entries by writer name, seconds from ``t0`` to the 3MF written)."""
    files, t_3mf = {}, None
    for w in writers():
        paths = w.write(job, out_dir)
        elapsed = time.perf_counter() - t0
        if w.name == "3mf":
            t_3mf = elapsed
        line = w.summary(job, paths)
        if line:
            log.info("%s in %.2f s", line, elapsed)
        files[w.name] = w.ticket_entry(job, paths)
    return files, t_3mf


def _materials(emb, job: PrintJob, names: dict[str, str]) -> list[dict]:
    """The ticket's rows of the two bodies: role, material, volume, density, triangles, pieces, STL."""
    rigid, compliant = job.options.materials["rigid"], job.options.materials["compliant"]
    return [
        {"role": "rigid panels", "name": job.bodies[0].name, "material": rigid.name, "volume_mm3": emb.panels.volume_mm3,
         "density_g_cm3": rigid.density_g_cm3, "triangles": int(len(emb.panels.triangles)),
         "pieces": emb.panels.components, "genus": emb.panels.genus, "stl": names["stl_rigid"]},
        {"role": "crease network", "name": job.bodies[1].name, "material": compliant.name,
         "volume_mm3": emb.creases.volume_mm3, "density_g_cm3": compliant.density_g_cm3,
         "triangles": int(len(emb.creases.triangles)), "pieces": emb.creases.components,
         "genus": emb.creases.genus, "stl": names["stl_compliant"],
         "elongation_at_break_pct_estimate": compliant.elongation_at_break_pct},
    ]


def _render(out_dir: Path, names: dict[str, str], job: PrintJob, opts: FabricationOptions, place_info: dict,
            folded, solid: dict, points, tol: float) -> None:
    """render.png (the tray) and folded_on_arm.png (the folded solid on the arm's cloud)."""
    from fabrication.render import render_folded, render_tray

    rigid, compliant = opts.materials["rigid"], opts.materials["compliant"]
    placed = job.placed
    render_tray(out_dir / names["render"],
                [(placed[0][0], placed[0][1], (*rigid.display_color, 255), f"light: panels ({rigid.name})"),
                 (placed[1][0], placed[1][1], (*compliant.display_color, 255), f"dark: creases ({compliant.name})")],
                opts.printer.tray_mm, title=f"{opts.printer.name} tray, {place_info['extent_mm'][0]:.0f} x "
                                            f"{place_info['extent_mm'][1]:.0f} x {opts.thickness_mm:g} mm")
    render_folded(out_dir / names["folded_render"], folded, solid, points, (*rigid.display_color, 255),
                  title=f"folded solid on the arm: {solid['panel_collisions']} panel collision(s), inner face "
                        + (f"{solid['max_arm_intrusion_mm']:.2f} mm" if solid["max_arm_intrusion_mm"] is not None
                           else "(no cloud)")
                        + f" into the arm (tolerance {tol:g} mm)")


def intrusion_tolerance(opts: FabricationOptions, design: dict) -> tuple[float, str]:
    """The folded-solid check's arm intrusion tolerance (mm) and the key it comes from.

    fabrication.arm_intrusion_tolerance_mm when set, else the design's own limit
    (design.json parameters.max_protrusion_mm, design.max_protrusion_mm: the fit the design stage
    built, measured here on the printed panels), else design.fit's default.  It must be below
    the sheet thickness, inside which the intrusion is measured.
    """
    from design.fit import MAX_PROTRUSION_DEFAULT_MM

    if opts.arm_intrusion_tolerance_mm is not None:
        return float(opts.arm_intrusion_tolerance_mm), "fabrication.arm_intrusion_tolerance_mm"
    value = design.get("parameters", {}).get("max_protrusion_mm", MAX_PROTRUSION_DEFAULT_MM)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
        raise InputError(f"design.json: parameters.max_protrusion_mm {value!r} is not accepted; expected a number >= 0")
    if value >= opts.thickness_mm:
        raise InputError(f"design.max_protrusion_mm: {value:g} (design.json) is not accepted by the folded-solid "
                         f"check; expected less than fabrication.thickness_mm ({opts.thickness_mm:g} mm), or set "
                         "fabrication.arm_intrusion_tolerance_mm")
    return float(value), "design.max_protrusion_mm"


def folded_solid_message(pattern, solid: dict, opts: FabricationOptions, tol_key: str | None = None) -> str:
    """One line on the worst failure of the folded-solid check and the config key to change."""
    if solid["panel_collisions"]:
        c = solid["collisions"][0]
        where = (f"across crease edge {c['shared_edge']}" if c["shared_edge"] is not None
                 else "that share no crease")
        return (f"folded solid: {solid['panel_collisions']} pair(s) of panels interpenetrate; the panels of faces "
                f"{c['faces'][0]} and {c['faces'][1]} {where} by {c['penetration_mm']:.2f} mm (tolerance "
                f"{solid['penetration_tolerance_mm']:g} mm); expected a wider fabrication.crease_width_mm or a "
                f"thinner fabrication.thickness_mm")
    ai = solid["arm_intrusion"]
    return (f"folded solid: the inner face of face {ai['worst_face']} cuts {solid['max_arm_intrusion_mm']:.1f} mm into "
            f"the arm at {ai['worst_point_mm']} mm ({ai['points_beyond_tolerance']} cloud points beyond "
            f"{tol_key or 'fabrication.arm_intrusion_tolerance_mm'} {solid['arm_intrusion_tolerance_mm']:g}); "
            f"expected a thumb hole there "
            f"(fabrication.thumb_hole, crop.planes 'thumb') or a design that encloses the arm")
