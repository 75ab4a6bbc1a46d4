"""``orthosis figure``: the report's figures and metric tables that the stages do not draw themselves.

Each subcommand reads one stage's outputs and writes PNGs (pyvista off screen,
matplotlib Agg) and a small self-contained HTML table for Snakemake's report
(workflow/rules/report.smk):

    orthosis figure reconstruction --report R.json --points points.ply --cloud-png C.png --metrics-html M.html
    orthosis figure ellipses --ellipses ellipses.json --residuals-png R.png --metrics-html M.html
    orthosis figure design --design design.json --folded folded.ply --fold crease_pattern.fold \\
        --cloud cropped.ply --on-arm-png A.png --crease-png C.png --metrics-html M.html \\
        [--ellipses ellipses.json --fit-png F.png --fit-cloud reconstruction/points.ply]
    orthosis figure sweep --selected selected.json --table-html T.html
    orthosis figure fabrication --ticket ticket.json --ticket-md ticket.md --ticket-html T.html

Figures only read stage outputs; they never change them.
"""

from __future__ import annotations

import argparse


from pipeline.errors import InputError
from pipeline.log import get_logger
from report.design import figure_design, figure_fit_map
from report.ellipses import figure_ellipses
from report.fabrication import figure_fabrication
from report.reconstruction import figure_reconstruction
from report.sweep import figure_sweep

log = get_logger("report")


# -- command line ------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="figure", required=True, metavar="FIGURE")
    p = sub.add_parser("reconstruction", help="render of the cloud and a table of report.json")
    p.add_argument("--report", required=True, help="reconstruction/report.json")
    p.add_argument("--points", required=True, help="reconstruction/points.ply")
    p.add_argument("--cloud-png", required=True)
    p.add_argument("--metrics-html", required=True)
    p = sub.add_parser("ellipses", help="residuals per height and a table of ellipses.json")
    p.add_argument("--ellipses", required=True, help="ellipses.json")
    p.add_argument("--residuals-png", required=True)
    p.add_argument("--metrics-html", required=True)
    p.add_argument("--size-check-rst", default=None,
                   help="also write the scale and size check as reStructuredText (the report's first page)")
    p = sub.add_parser("design", help="folded design on the arm cloud, crease pattern, table of design.json")
    p.add_argument("--design", required=True, help="design/design.json")
    p.add_argument("--folded", required=True, help="design/folded.ply")
    p.add_argument("--fold", required=True, help="design/crease_pattern.fold")
    p.add_argument("--cloud", required=True, help="cropped.ply (the arm points)")
    p.add_argument("--on-arm-png", required=True)
    p.add_argument("--crease-png", required=True)
    p.add_argument("--metrics-html", required=True)
    p.add_argument("--ellipses", default=None, help="ellipses.json (the stack the arm's body is told apart by)")
    p.add_argument("--fit-png", default=None, help="also the map of the gap between arm and inner face (needs --ellipses)")
    p.add_argument("--fit-cloud", default=None, help="the cloud the design was fitted to (reconstruction/points.ply; "
                   "default --cloud)")
    p = sub.add_parser("sweep", help="table of the top designs of sweep/selected.json")
    p.add_argument("--selected", required=True, help="sweep/selected.json")
    p.add_argument("--table-html", required=True)
    p.add_argument("--top", type=int, default=10, help="designs listed (default 10)")
    p = sub.add_parser("fabrication", help="the print ticket as HTML")
    p.add_argument("--ticket", required=True, help="fabrication/ticket.json")
    p.add_argument("--ticket-md", required=True, help="fabrication/ticket.md")
    p.add_argument("--ticket-html", required=True)


def run(args: argparse.Namespace) -> None:
    kind = args.figure
    if kind == "reconstruction":
        figure_reconstruction(args.report, args.points, args.cloud_png, args.metrics_html)
        outs = [args.cloud_png, args.metrics_html]
    elif kind == "ellipses":
        figure_ellipses(args.ellipses, args.residuals_png, args.metrics_html, args.size_check_rst)
        outs = [args.residuals_png, args.metrics_html] + ([args.size_check_rst] if args.size_check_rst else [])
    elif kind == "design":
        figure_design(args.design, args.folded, args.fold, args.cloud, args.on_arm_png, args.crease_png,
                      args.metrics_html)
        outs = [args.on_arm_png, args.crease_png, args.metrics_html]
        if args.fit_png:
            if not args.ellipses:
                raise InputError("figure design: --fit-png needs --ellipses (ellipses.json)")
            figure_fit_map(args.design, args.fit_cloud or args.cloud, args.ellipses, args.fit_png)
            outs.append(args.fit_png)
    elif kind == "sweep":
        figure_sweep(args.selected, args.table_html, args.top)
        outs = [args.table_html]
    elif kind == "fabrication":
        figure_fabrication(args.ticket, args.ticket_md, args.ticket_html)
        outs = [args.ticket_html]
    else:   # pragma: no cover - argparse rejects other values
        raise InputError(f"figure: {kind!r} is not accepted")
    log.info("figure %s: wrote %s", kind, ", ".join(map(str, outs)))
