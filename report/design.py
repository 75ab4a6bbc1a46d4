"""The design's report figures: the folded design on the arm, the crease pattern, the gap map, a table."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.io import read_json, read_points_ply, write_text
from report.html import fmt, table, page, matplotlib_pyplot, save_fig
from pipeline.log import get_logger

log = get_logger("report")


# -- design ------------------------------------------------------------------------------------------
def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of a PLY/STL/OBJ mesh."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    mesh = trimesh.load(str(path), force="mesh", process=False)
    return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)


def draw_crease_pattern(ax, fold: dict) -> tuple[float, float]:
    """Draw the FOLD crease pattern (key frame, 2D mm) on a matplotlib axis; returns (width, height) mm."""
    xy = np.asarray(fold["vertices_coords"], dtype=float)[:, :2]
    faces = fold.get("faces_vertices") or []
    overlap = fold.get("orthosis:faces_overlap") or [False] * len(faces)
    for f, ov in zip(faces, overlap):
        ax.fill(*xy[list(f)].T, color="#e3e3e3" if ov else "#fbf3e6", linewidth=0)
    styles = {"M": dict(color="#d62728", ls="-.", lw=1.0), "V": dict(color="#1f4fb4", ls="--", lw=1.0),
              "B": dict(color="black", ls="-", lw=1.3), "F": dict(color="#999999", ls=":", lw=0.8),
              "U": dict(color="#999999", ls=":", lw=0.8)}
    names = {"M": "mountain", "V": "valley", "B": "outline", "F": "flat", "U": "unassigned"}
    seen = set()
    for (i, j), kind in zip(fold["edges_vertices"], fold.get("edges_assignment") or ["U"] * len(fold["edges_vertices"])):
        st = styles.get(kind, styles["U"])
        ax.plot(*xy[[i, j]].T, label=None if kind in seen else names.get(kind, kind), **st)
        seen.add(kind)
    ax.set_aspect("equal")
    ax.set_xlabel("along the circumference (mm)")
    ax.set_ylabel("along the arm (mm)")
    w, h = float(np.ptp(xy[:, 0])), float(np.ptp(xy[:, 1]))
    x0, y0 = xy[:, 0].min(), xy[:, 1].min()
    bar = 100.0 if w > 150 else 50.0
    ax.plot([x0, x0 + bar], [y0 - 0.06 * h] * 2, color="black", lw=3)
    ax.text(x0 + bar / 2, y0 - 0.09 * h, f"{bar:g} mm", ha="center", va="top", fontsize=8)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    return w, h


def design_rows(doc: dict) -> tuple[list[tuple], list[bool | None]]:
    par, m, flat = doc.get("parameters", {}), doc.get("metrics", {}), doc.get("flat", {})
    rows, fail = [], []

    def add(name, value, note="", bad=None):
        rows.append((name, value, note))
        fail.append(bad)

    add("selection", par.get("select"), "auto: the sweep's winner (sweep/selected.json)")
    add("cuts ζ / polygon degree n", f"{par.get('cuts', len(par.get('heights_mm', [])))} / {par.get('polygon_degree')}")
    add("cut heights S (mm)", par.get("heights_mm"))
    add("weights w (length, developability)", par.get("weights"))
    tol_l, tol_f = par.get("tol_length_mm"), par.get("tol_developability_deg")
    add("tolerances tol_L (mm) / tol_F (deg)", f"{fmt(tol_l)} / {fmt(tol_f)}")
    mlv = m.get("mean_length_violation_mm")
    add("mean / max length violation (mm)", f"{fmt(mlv)} / {fmt(m.get('max_length_violation_mm'))}",
        "paper filter: mean ≤ 0.5 mm", bad=None if mlv is None else mlv > 0.5)
    mdv = m.get("mean_developability_violation_deg")
    add("mean / max developability violation (deg)",
        f"{fmt(mdv)} / {fmt(m.get('max_developability_violation_deg'))}", "paper filter: mean ≤ 1°",
        bad=None if mdv is None else mdv > 1.0)
    add("within the paper's filter", m.get("within_paper_filter"), bad=None if m.get("within_paper_filter") is None
        else not m["within_paper_filter"])
    ae = m.get("area_excess_mm2")
    add("area excess per cut (mm²)", ae, "polygon area minus ellipse area")
    add("objective", m.get("objective"))
    add("optimiser", f"converged {fmt(m.get('converged'))}, {fmt(m.get('n_evaluations'))} evaluations",
        "run time: logs/{case}/design.log", bad=None if m.get("converged") is None else not m["converged"])
    if "flat_max_edge_strain" in m:
        add("flat vs folded (FOLD file): worst / mean edge strain (%)",
            f"{100 * m['flat_max_edge_strain']:.3f} / {100 * m.get('flat_mean_edge_strain', float('nan')):.3f}",
            "target ≤ 1 %", bad=m["flat_max_edge_strain"] > 0.01)
    if "designed_form_max_edge_strain" in m:
        add("designed form alone: worst edge strain of its best development (%)",
            f"{100 * m['designed_form_max_edge_strain']:.3f}", "what the angle defects would need")
        add("realised folded form: largest vertex move from the design (mm)", fmt(m.get("max_fold_deviation_mm")),
            "rigid panels fold into the flat pattern's nearest folded state", bad=m.get("max_fold_deviation_mm", 0) > 1.0)
    if "n_fold_sign_mismatch" in m:
        add("creases folding against the Yoshimura pattern's sense", m["n_fold_sign_mismatch"],
            "concave spots; assigned as they fold")
    if "n_assignment_disagreements" in m:
        add("crease assignments disagreeing with the folded form", m["n_assignment_disagreements"],
            "FOLD and SVG; a paper test fold needs 0", bad=m["n_assignment_disagreements"] > 0)
    if "max_fold_angle_deg" in m:
        add("largest fold angle (deg)", m["max_fold_angle_deg"])
    fit = doc.get("fit")
    if isinstance(fit, dict) and "mean_gap_mm" in fit:
        add("clearance asked for / mean gap arm to inner face (mm)", f"{fmt(fit.get('clearance_mm'))} / "
            f"{fmt(fit['mean_gap_mm'])}", "design.clearance_mm; within 1 mm wanted (docs/fit.md)",
            bad=not fit.get("clearance_ok", True))
        add("largest gap (mm)", fmt(fit.get("max_gap_mm")), "where the inner face stands farthest off the arm")
        add("largest protrusion of the arm through the inner face (mm)", fmt(fit.get("protrusion_max_mm")),
            f"design.max_protrusion_mm {fmt(fit.get('max_protrusion_mm'))}; every cloud point within the orthosis",
            bad=not fit.get("protrusion_ok", True))
        add("ellipses grown for the clearance by (mm)", fmt(fit.get("stack_offset_mm")),
            f"fitted to the {fit.get('arm', 'cloud')}, {fit.get('points')} points")
    if flat:
        add("flat pattern size (mm)", f"{fmt(flat.get('width_mm'), 1)} × {fmt(flat.get('height_mm'), 1)}",
            f"SVG sheet {fmt(flat.get('svg_sheet_mm'), 1)} mm")
        add("vertices / edges / faces", f"{flat.get('n_vertices')} / {flat.get('n_edges')} / {flat.get('n_faces')}")
    return rows, fail


def figure_design(design_json, folded_ply, fold_path, cloud_ply, on_arm_png, crease_png, metrics_html) -> None:
    from pipeline import render

    doc = read_json(design_json)
    V, F = read_mesh(folded_ply)
    cloud = read_points_ply(cloud_ply)["points"]
    par = doc.get("parameters", {})
    heights = par.get("heights_mm") or []
    title = (f"folded design on the arm: ζ={par.get('cuts', len(heights))}, n={par.get('polygon_degree')}, "
             f"w={par.get('weights')}")
    log.info("design: rendering %d faces on %d arm points", len(F), len(cloud))
    render.render_mesh_on_cloud_png(V, F, cloud, on_arm_png, title)

    fold = read_json(fold_path)
    if "vertices_coords" not in fold or "edges_vertices" not in fold:
        raise InputError(f"{fold_path}: no vertices_coords/edges_vertices; expected a FOLD 1.2 crease pattern")
    plt = matplotlib_pyplot()
    xy = np.asarray(fold["vertices_coords"], dtype=float)[:, :2]
    w, h = float(np.ptp(xy[:, 0])), float(np.ptp(xy[:, 1]))
    fig, ax = plt.subplots(figsize=(12, max(4.0, min(12.0, 12 * h / max(w, 1e-6) + 1.2))), dpi=110)
    draw_crease_pattern(ax, fold)
    ax.set_title(f"crease pattern, flat ({w:.0f} × {h:.0f} mm; grey: overlap column; "
                 "print design/crease_pattern.svg at 100 % for a paper test fold)", fontsize=10)
    fig.tight_layout()
    save_fig(fig, crease_png)

    rows, fail = design_rows(doc)
    body = table(rows, ("quantity", "value", "note"), fail)
    ell = doc.get("ellipses")
    if isinstance(ell, list) and ell and isinstance(ell[0], dict):
        body += "<h2>Cut ellipses S</h2>" + table(
            [(e.get("height_mm"), e.get("a_mm"), e.get("b_mm"), e.get("theta_rad")) for e in ell],
            ("H (mm)", "a (mm)", "b (mm)", "θ (rad)"))
    write_text(metrics_html, page("Design", body))


def figure_fit_map(design_json, cloud_ply, ellipses_json, out_png) -> None:
    """The distance from the arm to the inner face on the realised folded shell, two views:
    red where the arm presses through the inner face, blue where the shell gapes (design.fit.gap_map)."""
    from matplotlib.colors import LinearSegmentedColormap

    from design.ellipse_set import EllipseSet
    from design.fit import gap_map
    from design.stage import load_arm
    from pipeline import render

    doc = read_json(design_json)
    if "realised_vertices_mm" not in doc:
        raise InputError(f"{design_json}: no realised_vertices_mm; expected design.json of the design stage")
    tube = np.asarray(doc["realised_vertices_mm"], dtype=np.float64)
    arm = load_arm(cloud_ply, EllipseSet.from_json(ellipses_json))
    V, F, value = gap_map(tube, arm)
    fit = doc.get("fit") or {}
    press = max(0.5, float(fit.get("max_protrusion_mm", 0.5)), float(-value.min()))
    gape = max(2.0 * float(fit.get("clearance_mm", 3.0)), float(np.percentile(value, 95)))
    zero = press / (press + gape)
    cmap = LinearSegmentedColormap.from_list("presses_gapes", [(0.0, "#b2182b"), (0.6 * zero, "#ef8a62"),
                                                              (zero, "#f7f7f7"), (min(1.0, zero + 0.35 * (1 - zero)),
                                                                                  "#67a9cf"), (1.0, "#2166ac")])
    mesh = render.polydata(V, F)
    mesh["gap (mm)"] = value
    views, titles = (render.FRONT, (90.0, 8.0)), ("front", "back")
    window = render.WINDOW_PX
    p = render.plotter(window, shape=(1, len(views)))
    bounds = render.bounds_of(V)
    for k, view in enumerate(views):
        p.subplot(0, k)
        p.add_mesh(mesh, scalars="gap (mm)", cmap=cmap, clim=(-press, gape), smooth_shading=False,
                   ambient=0.55, diffuse=0.5, specular=0.0, show_scalar_bar=k == len(views) - 1,
                   scalar_bar_args={"title": "gap (mm)\n- presses\n+ gapes", "color": "black", "fmt": "%.1f",
                                    "vertical": True, "position_x": 0.86, "position_y": 0.15, "height": 0.7,
                                    "width": 0.08, "n_labels": 6})
        render.set_camera(p, bounds, view, zoom=0.92, aspect=window[0] / len(views) / window[1])
        title = (f"fit on the arm: mean gap {fit.get('mean_gap_mm', float('nan')):.2f} mm (clearance "
                 f"{fit.get('clearance_mm', float('nan')):g}), largest gap {fit.get('max_gap_mm', float('nan')):.1f} mm, "
                 f"largest protrusion {fit.get('protrusion_max_mm', float('nan')):.2f} mm") if k == 0 else ""
        render.corner_label(p, title, "upper_left", 10)
        render.corner_label(p, titles[k], "lower_left", 9)
    render.save_screenshot(p, out_png)


