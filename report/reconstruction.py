"""The reconstruction's report figures: a render of the cloud and a table of report.json."""

from __future__ import annotations

from pathlib import Path


from pipeline.io import read_json, read_points_ply, write_text
from report.html import fmt, table, page, get
from pipeline.log import get_logger

log = get_logger("report")


# -- reconstruction ----------------------------------------------------------------------------------
def reconstruction_rows(rep: dict) -> tuple[list[tuple], list[bool | None]]:
    """(rows, fail flags) of the reconstruction report.json."""
    rows: list[tuple] = []
    fail: list[bool | None] = []

    def add(name, value, note="", bad=None):
        rows.append((name, value, note))
        fail.append(bad)

    src = rep.get("source", {})
    # report.json keeps input paths relative to the project, or none (reconstruction.reconstruct.project_path)
    where = src.get("path") if src.get("kind") == "photos" else src.get("source", src.get("path"))
    where = "outside the project folder (path not recorded)" if not where or Path(where).is_absolute() else where
    add("source", src.get("kind"), where if src.get("kind") == "photos" else f"scan: {where}")
    if src.get("kind") == "photos":
        add("photos usable / total", f"{src.get('photos_usable')} / {src.get('photos_total')}",
            ("skipped: " + ", ".join(src["skipped"])) if src.get("skipped") else "")
        priors = src.get("focal_priors") or []
        add("focal-length prior", ", ".join(src.get("focal_prior") or []) or None,
            "; ".join(f"{fmt(p.get('focal_px'))} px for {p.get('images')} {p.get('width_px')}x{p.get('height_px')} "
                      f"images ({p.get('source')})" for p in priors))
        sfm = rep.get("sfm", {})
        reg, tot = sfm.get("images_registered"), sfm.get("images_total")
        add("registered images / total", f"{reg} / {tot}",
            ("not registered: " + ", ".join(sfm["unregistered"])) if sfm.get("unregistered") else "all registered",
            bad=bool(reg is not None and tot and reg < 0.8 * tot))
        err = sfm.get("mean_reprojection_error_px")
        add("mean reprojection error (px)", err, "sparse model, after bundle adjustment",
            bad=bool(err is not None and err > 2.0))
        add("sparse 3D points", sfm.get("points3d"), f"matcher: {sfm.get('matcher')}" if sfm.get("matcher") else "")
        board = rep.get("board", {})
        limit = get(rep, "options", "reconstruction", "max_board_residual_mm")
        rms = board.get("residual_rms_mm")
        add("board (scale) residual RMS (mm)", rms, f"limit {fmt(limit)} mm (reconstruction.max_board_residual_mm)"
            if limit is not None else "", bad=bool(rms is not None and limit is not None and rms > limit))
        add("board residual max (mm)", board.get("residual_max_mm"))
        add("scale (mm per SfM unit)", board.get("scale_mm_per_sfm_unit"))
        add("board corners used / triangulated", f"{board.get('corners_used')} / {board.get('corners_triangulated')}")
        add("images that see the board", board.get("images_used"),
            f"at least {fmt(get(rep, 'options', 'reconstruction', 'min_board_images'))} needed")
        dense = rep.get("dense") or {}
        if dense:
            add("dense reconstruction", ", ".join(f"{k}: {fmt(v)}" for k, v in dense.items()
                                                  if not isinstance(v, (list, dict)))[:400])
    else:
        for k, v in src.items():
            if k not in ("kind", "path", "source"):
                add(f"scan {k}", v)
    add("points in points.ply", rep.get("points"))
    wall = {k.removesuffix("_s"): float(v) for k, v in (rep.get("timings_s") or {}).items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and not k.endswith("_cpu_s")}
    if wall:
        total = wall.pop("total", None)
        add("time (s)", ", ".join(f"{k.replace('_', ' ')} {v:.1f}" for k, v in wall.items())
            + (f"; total {total:.1f}" if total is not None else ""), "wall clock; CPU times in report.json")
    return rows, fail


def figure_reconstruction(report_json, points_ply, cloud_png, metrics_html, title: str = "") -> None:
    from pipeline import render

    rep = read_json(report_json)
    cloud = read_points_ply(points_ply)
    pts = cloud["points"]
    log.info("reconstruction: rendering %d points", len(pts))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    label = title or f"reconstruction: {len(pts):,} points, world frame (mm)"
    render.render_cloud_png(pts, cloud.get("colors"), cloud_png, label,
                            views=(render.FRONT, render.OBLIQUE, render.TOP),
                            view_titles=("front (x-z)", "oblique", "top (x-y), board plane"))
    rows, fail = reconstruction_rows(rep)
    rows.append(("cloud extent (mm)", f"x {lo[0]:.0f}..{hi[0]:.0f}, y {lo[1]:.0f}..{hi[1]:.0f}, z {lo[2]:.0f}..{hi[2]:.0f}", ""))
    fail.append(None)
    body = table(rows, ("quantity", "value", "note"), fail)
    body += ('<p class="note">World frame: origin at the centre of the ChArUco chessboard, z out of the board, mm '
             "(docs/config.md).  Highlighted rows are worth a look: few registered images, a reprojection error "
             "above 2 px, or a board residual above the configured limit.</p>")
    write_text(metrics_html, page("Reconstruction", body))


