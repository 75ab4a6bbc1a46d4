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
from report.design import draw_crease_pattern, read_mesh  # noqa: E402

PHOTO_SUFFIXES = {".jpg", ".jpeg", ".png"}


def first_photo(folder: Path) -> Path | None:
    photos = sorted(p for p in folder.iterdir() if p.suffix.lower() in PHOTO_SUFFIXES) if folder.is_dir() else []
    return photos[len(photos) // 8] if photos else None   # not the very first: usually a flat, low view


def autocrop(img: np.ndarray, pad: int = 12) -> np.ndarray:
    """The image without its white margins (renders), padded by ``pad`` pixels."""
    rgb = img[..., :3].astype(float)
    if rgb.max() > 1.0:
        rgb = rgb / 255.0
    ink = np.argwhere(rgb.min(axis=2) < 0.97)
    if len(ink) == 0:
        return img
    (r0, c0), (r1, c1) = ink.min(axis=0), ink.max(axis=0)
    return img[max(r0 - pad, 0):r1 + pad + 1, max(c0 - pad, 0):c1 + pad + 1]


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
    lines = [render.ellipse_polyline(e["center_mm"], e["theta_rad"], e["a_mm"], e["b_mm"], offset_mm=1.0)
             for e in ell[::4]]
    cloud_png = render.render_cloud_png(cloud["points"], cloud.get("colors"), tmp / "cloud.png", polylines=lines,
                                        views=(render.OBLIQUE,), view_titles=("",), window_px=(700, 1000),
                                        point_size=3.0, line_radius_mm=0.8)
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
                                                  window_px=(1000, 800), oblique_tray_opacity=0.0) if bodies else None

    images = {k: autocrop(plt.imread(str(path))) for k, path in ((0, photo), (1, cloud_png), (3, bodies_png))
              if path is not None}
    fold = read_json(res / "design" / "crease_pattern.fold")
    xy = np.asarray(fold["vertices_coords"], dtype=float)[:, :2]
    ratios = [images[k].shape[1] / images[k].shape[0] if k in images else 1.0 for k in range(4)]
    ratios = [min(r, 1.5) for r in ratios]                                      # a wide render shrinks instead
    ratios[2] = 1.12 * np.ptp(xy[:, 0]) / (1.15 * np.ptp(xy[:, 1]))          # axes, labels and scale bar
    fig = plt.figure(figsize=(3.6 * sum(ratios) + 1.0, 4.6), dpi=args.dpi)
    gs = fig.add_gridspec(1, 4, width_ratios=ratios, wspace=0.12, left=0.01, right=0.99, top=0.78, bottom=0.1)
    titles = ["1  phone photos of the arm\n    on a printed ChArUco board", "2  metric cloud, cropped,\n    ellipse stack",
              "3  Yoshimura crease pattern\n    (flat, mm; red mountain, blue valley)",
              "4  multi-material 3MF, flat on the tray\n    (rigid panels, compliant creases)"]
    for k, title in enumerate(titles):
        ax = fig.add_subplot(gs[0, k])
        if k == 2:
            draw_crease_pattern(ax, fold)
            ax.tick_params(labelsize=7)
            ax.xaxis.label.set_size(8)
            ax.yaxis.label.set_size(8)
            ax.legend(loc="upper right", fontsize=7, framealpha=0.9)
        else:
            if k in images:
                ax.imshow(images[k])
            ax.axis("off")
        ax.set_title(title, fontsize=10.5, loc="left")
    fig.suptitle("Origami orthosis: phone photos of a forearm → a patient-specific Yoshimura orthosis, ready to print",
                 fontsize=13, x=0.01, y=0.98, ha="left")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    print(f"make_overview: wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
