"""`orthosis sweep-figures`: the sweep's figures from what the gather wrote.

    orthosis sweep-figures --designs results/{case}/sweep/designs.csv \
        --selected results/{case}/sweep/selected.json --ellipses results/{case}/ellipses.json \
        [--cloud results/{case}/cropped.ply] --options '<json as for sweep-gather>' \
        [--fig-violations ... --fig-counts ... --fig-top ...]

Fig. 8c (mean length vs developability violation of every design), Fig. 8d (designs per
number of cuts before and after the filter) and the winner with its runners-up around the arm.
The winner is drawn as the build the gather's realised check accepted (selected.json's
``solution``), the runners-up as the (deterministic) optimiser designs them; --cloud puts the
arm points in the picture.  A job of its own, beside the design stage, which needs only
selected.json.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--designs", required=True, help="designs.csv of sweep-gather")
    parser.add_argument("--selected", required=True, help="selected.json of sweep-gather")
    parser.add_argument("--ellipses", required=True, help="ellipses.json the sweep was computed from")
    parser.add_argument("--cloud", default=None, help="cropped arm cloud (PLY), shown in --fig-top")
    parser.add_argument("--options", default="{}", help="the same JSON the gather was given")
    parser.add_argument("--fig-violations", default=None, help="PNG: mean length vs developability violation (Fig. 8c)")
    parser.add_argument("--fig-counts", default=None, help="PNG: designs per number of cuts before/after the filter (Fig. 8d)")
    parser.add_argument("--fig-top", default=None, help="PNG: the winner and runners-up around the arm")


def top_vertices(selected: dict, ellipses, grid, opts) -> tuple[list[dict], list]:
    """The pictured records (winner first, then the runners-up) and their folded vertices (ζ, n, 3) mm."""
    import numpy as np

    from design.fit import offset_stack
    from design.optimize import optimize_design
    from design.sweep import design_options
    from design.yoshimura import polygon_vertices

    w = selected["winner"]
    recs = ([w] if w else []) + list(selected["runners_up"])
    verts = []
    for r in recs:
        spec = grid.design(r["design_id"])
        S = ellipses.take(list(spec.subset_idx))
        sol = r.get("solution")
        if sol:              # the winner: the build the realised check accepted, not optimised again
            stack = S if sol["offset_mm"] == 0.0 else offset_stack(S, sol["offset_mm"])
            verts.append(polygon_vertices(np.asarray(sol["phi_rad"], dtype=np.float64), stack))
        else:
            verts.append(optimize_design(S, design_options(spec, opts)).vertices_mm)
    return recs, verts


def run(args: argparse.Namespace) -> None:
    import pandas as pd

    from design import sweep_figures as figs
    from design.ellipse_set import EllipseSet
    from design.select import SurfaceProbe
    from design.sweep_cli import parse_options
    from design.sweep_grid import SweepGrid
    from pipeline.errors import InputError
    from pipeline.io import read_json, read_points_ply

    opts = parse_options(args.options)
    selected = read_json(args.selected)
    if "counts" not in selected or "runners_up" not in selected:
        raise InputError(f"{args.selected}: lacks 'counts' or 'runners_up'; expected selected.json of sweep-gather")
    if args.fig_violations:
        try:
            df = pd.read_csv(args.designs)
        except (FileNotFoundError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise InputError(f"{args.designs}: not a readable designs table ({exc}); expected designs.csv of "
                             "sweep-gather") from None
        figs.plot_violations(df, opts, args.fig_violations)
    if args.fig_counts:
        figs.plot_counts(selected["counts"], args.fig_counts)
    if args.fig_top:
        ellipses = EllipseSet.from_json(args.ellipses)
        recs, verts = top_vertices(selected, ellipses, SweepGrid(ellipses.heights_mm, opts), opts)
        points = None
        if args.cloud:
            points = SurfaceProbe(read_points_ply(args.cloud)["points"], opts.surface_max_points).points
        figs.plot_top(recs, verts, points, args.fig_top)
