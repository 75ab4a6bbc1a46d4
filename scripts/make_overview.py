#!/usr/bin/env python
"""The README picture: one input photo, the cropped cloud with the ellipse stack, the crease
pattern and the 3MF bodies, side by side, from a finished run.

    .venv/bin/python scripts/make_overview.py                       # default case, docs/img/overview.png
    .venv/bin/python scripts/make_overview.py --config my_case.yaml --workdir /path/to/run --out x.png

Reads results/{case}/ under --workdir: cropped.ply, ellipses.json, design/crease_pattern.fold,
fabrication/ticket.json and the two STLs it names.  The photo is --photo, or the config's
input.photos folder's first photo (sorted); with a scan the first panel renders the scan cloud.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pipeline import render  # noqa: E402
from pipeline.io import read_json, read_points_ply  # noqa: E402
from pipeline.report_figures import draw_crease_pattern, read_mesh  # noqa: E402

PHOTO_SUFFIXES = {".jpg", ".jpeg", ".png"}


def first_photo(folder: Path) -> Path | None:
    photos = sorted(p for p in folder.iterdir() if p.suffix.lower() in PHOTO_SUFFIXES) if folder.is_dir() else []
    return photos[len(photos) // 8] if photos else None   # not the very first: usually a flat, low view


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(REPO / "configs" / "config.yaml"), help="the case's config (case name, photos)")
    ap.add_argument("--workdir", default=str(REPO), help="folder holding results/{case}/ (default: the repository)")
    ap.add_argument("--photo", default=None, help="photo for the first panel (default: from input.photos)")
    ap.add_argument("--out", default=str(REPO / "docs" / "img" / "overview.png"))
    ap.add_argument("--dpi", type=int, default=110)
    args = ap.parse_args(argv)

    import yaml

    cfg = yaml.safe_load(Path(args.config).read_text())
    workdir = Path(args.workdir)
    res = workdir / "results" / cfg["case"]
    needed = [res / "cropped.ply", res / "ellipses.json", res / "design" / "crease_pattern.fold",
              res / "fabrication" / "ticket.json"]
    missing = [str(p) for p in needed if not p.is_file()]
    if missing:
        print(f"make_overview: missing {', '.join(missing)}; run the workflow first (make run)", file=sys.stderr)
        return 2

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tmp = Path(tempfile.mkdtemp(prefix="overview."))
    # 1: a photo (or, for a scan, the scan cloud)
    photo = Path(args.photo) if args.photo else None
    inp = cfg.get("input", {})
    if photo is None and inp.get("photos"):
        folder = Path(inp["photos"])
        photo = first_photo(folder if folder.is_absolute() else workdir / folder) or first_photo(REPO / folder)
    # 2: cropped cloud with every fourth ellipse
    cloud = read_points_ply(res / "cropped.ply")
    ell = read_json(res / "ellipses.json")["ellipses"]
    lines = [render.ellipse_polyline(e["center_mm"], e["theta_rad"], e["a_mm"], e["b_mm"]) for e in ell[::4]]
    cloud_png = render.render_cloud_png(cloud["points"], cloud.get("colors"), tmp / "cloud.png", polylines=lines,
                                        views=(render.OBLIQUE,), view_titles=("",), window_px=(700, 1000),
                                        point_size=3.0)
    if photo is None:
        rep = read_points_ply(res / "reconstruction" / "points.ply")
        photo = render.render_cloud_png(rep["points"], rep.get("colors"), tmp / "scan.png", views=(render.OBLIQUE,),
                                        view_titles=("",), window_px=(700, 1000))
    # 4: the two bodies of the 3MF, oblique, on the tray
    ticket = read_json(res / "fabrication" / "ticket.json")
    bodies = []
    colours = {"rigid panels": (235, 235, 228), "crease network": (45, 45, 45)}
    for m in ticket.get("materials", []):
        stl = res / "fabrication" / m["stl"]
        if stl.is_file():
            V, F = read_mesh(stl)
            bodies.append((V, F, colours.get(m.get("role"), (200, 120, 60)), m.get("material", m["stl"])))
    tray = ticket.get("printer", {}).get("tray_mm", [490, 390, 200])
    bodies_png = render.render_bodies_on_tray_png(bodies, tray, tmp / "bodies.png", views=("oblique",),
                                                  window_px=(1000, 800)) if bodies else None

    fig = plt.figure(figsize=(17, 5.2), dpi=args.dpi)
    widths = [0.75, 0.7, 1.5, 1.25]
    gs = fig.add_gridspec(1, 4, width_ratios=widths, wspace=0.06)
    titles = ["1  phone photos on a ChArUco board", "2  metric cloud, cropped, ellipse stack",
              "3  Yoshimura crease pattern (flat, mm)", "4  multi-material 3MF, flat on the tray"]
    for k, title in enumerate(titles):
        ax = fig.add_subplot(gs[0, k])
        if k == 0:
            ax.imshow(plt.imread(str(photo)))
            ax.axis("off")
        elif k == 1:
            ax.imshow(plt.imread(str(cloud_png)))
            ax.axis("off")
        elif k == 2:
            draw_crease_pattern(ax, read_json(res / "design" / "crease_pattern.fold"))
            ax.tick_params(labelsize=7)
            ax.xaxis.label.set_size(8)
            ax.yaxis.label.set_size(8)
        elif bodies_png is not None:
            img = plt.imread(str(bodies_png))
            ax.imshow(img)
            ax.axis("off")
        ax.set_title(title, fontsize=11, loc="left")
    fig.suptitle("Origami orthosis: phone photos of a forearm → patient-specific Yoshimura orthosis, ready to print",
                 fontsize=13, x=0.01, ha="left")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    print(f"make_overview: wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
