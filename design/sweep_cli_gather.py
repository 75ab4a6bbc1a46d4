"""`orthosis sweep-gather`: shards -> designs.csv, filter, automatic selection, figures.

    orthosis sweep-gather --shards-csv results/{case}/sweep/shards/*.csv \
        --ellipses results/{case}/ellipses.json --cloud results/{case}/cropped.ply \
        --options '<json as for sweep-shard>' --designs results/{case}/sweep/designs.csv \
        --selected results/{case}/sweep/selected.json [--fig-violations ... --fig-counts ... --fig-top ...]

Surface metrics (distance of the cloud to the folded surface, protruding
points) are computed for the designs that pass the paper's filter only.
Without --cloud they are left out of the score (and named in selected.json).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--shards-csv", nargs="+", required=True, help="all shard CSVs of the sweep")
    parser.add_argument("--ellipses", required=True, help="ellipses.json the shards were computed from")
    parser.add_argument("--cloud", default=None, help="cropped arm cloud (PLY) for the surface metrics")
    parser.add_argument("--options", default="{}", help="the same JSON the shards were given")
    parser.add_argument("--designs", required=True, help="designs.csv to write (one row per design)")
    parser.add_argument("--selected", required=True, help="selected.json to write (winner, runners-up, why)")
    parser.add_argument("--fig-violations", default=None, help="PNG: mean length vs developability violation (Fig. 8c)")
    parser.add_argument("--fig-counts", default=None, help="PNG: designs per number of cuts before/after the filter (Fig. 8d)")
    parser.add_argument("--fig-top", default=None, help="PNG: the winner and runners-up around the arm")
    parser.add_argument("--threads", type=int, default=1, help="threads for the ray casting")


def vertices_of(row, grid, ellipses, opts) -> np.ndarray:
    """(ζ, n, 3) mm vertices of a table row: from the shard, or re-optimised when the shard kept none."""
    from design.sweep import parse_numbers

    spec = grid.design(int(row["design_id"]))
    verts = parse_numbers(row["vertices_mm"])
    if verts.size != spec.zeta * spec.polygon_degree * 3:
        from design.optimize import optimize_design
        from design.sweep import design_options

        # e.g. shards run with other filter thresholds: the optimiser is deterministic
        verts = optimize_design(ellipses.take(list(spec.subset_idx)), design_options(spec, opts)).vertices_mm
    return np.asarray(verts, dtype=np.float64).reshape(spec.zeta, spec.polygon_degree, 3)


def run(args: argparse.Namespace) -> None:
    from design.ellipse_set import EllipseSet
    from design.select import SurfaceProbe, select
    from design.sweep import gather_tables, write_table
    from design.sweep_cli import parse_options
    from design.sweep_grid import SweepGrid
    from pipeline.io import read_points_ply, write_json
    from pipeline.log import get_logger

    log = get_logger("sweep")
    opts = parse_options(args.options)
    ellipses = EllipseSet.from_json(args.ellipses)
    grid = SweepGrid(ellipses.heights_mm, opts)
    df = gather_tables(args.shards_csv, grid)
    log.info("gathered %d designs from %d shards", len(df), len(args.shards_csv))
    cloud = read_points_ply(args.cloud)["points"] if args.cloud else None
    probe = SurfaceProbe(cloud, opts.surface_max_points, args.threads) if cloud is not None else None
    if probe is not None:
        z = probe.points[:, 2]
        if not np.any((z > ellipses.heights_mm[0]) & (z < ellipses.heights_mm[-1])):
            log.warning("%s: no points between %g and %g mm; surface metrics are not scored", args.cloud,
                        ellipses.heights_mm[0], ellipses.heights_mm[-1])
            probe = None
    if probe is None:
        log.warning("surface distance and protrusion are not scored (no usable --cloud)")

    surface = None
    if probe is not None:
        def surface(row):
            return probe.metrics(vertices_of(row, grid, ellipses, opts))
    t0 = time.perf_counter()
    selected, df = select(df, opts, grid.counts(), surface)
    log.info("selection: %d filtered designs, %d ray cast, %.1f s", selected["counts"]["passed"],
             selected["counts"].get("surface_evaluated", 0), time.perf_counter() - t0)
    selected["source"] = {"ellipses": str(args.ellipses), "cloud": args.cloud, "shards": len(args.shards_csv),
                          "options": opts.to_dict()}
    # vertices only where the score was computed in full: with a strong optimiser nearly
    # every design passes the filter, and 36,876 vertex lists would be ~40 MB of table
    df.loc[df["score"].isna(), "vertices_mm"] = ""
    write_table(df, args.designs)
    write_json(args.selected, selected)
    w = selected["winner"]
    log.info("winner: %s", "none" if w is None else
             f"design {w['design_id']} zeta={w['zeta']} n={w['polygon_degree']} S={w['heights_mm']} "
             f"w={w['weights']} score={w['score']:.4f}")

    from design import sweep_figures as figs

    if args.fig_violations:
        figs.plot_violations(df, opts, args.fig_violations)
    if args.fig_counts:
        figs.plot_counts(selected["counts"], args.fig_counts)
    if args.fig_top:
        recs = ([w] if w else []) + selected["runners_up"]
        by_id = df.set_index("design_id", drop=False)
        verts = [vertices_of(by_id.loc[r["design_id"]], grid, ellipses, opts) for r in recs]
        figs.plot_top(recs, verts, None if probe is None else probe.points, args.fig_top)
