"""The sweep's report table: the top designs of selected.json."""

from __future__ import annotations

import html
import json


from pipeline.io import read_json, write_text
from report.html import fmt, table, page


# -- sweep -------------------------------------------------------------------------------------------
SWEEP_METRICS = ("mean_length_violation_mm", "mean_developability_violation_deg", "twist_deg",
                 "surface_distance_mm", "protrusion_share", "concave_share")


def figure_sweep(selected_json, table_html, top: int = 10) -> None:
    sel = read_json(selected_json)
    ranked = ([sel["winner"]] if sel.get("winner") else []) + list(sel.get("runners_up") or [])
    rows = []
    for d in ranked[:top]:
        m = d.get("metrics", {})
        rows.append((d.get("rank"), d.get("design_id"), d.get("zeta"), d.get("polygon_degree"), d.get("weights"),
                     d.get("heights_mm"), d.get("score"), *[m.get(k) for k in SWEEP_METRICS]))
    header = ("rank", "id", "ζ", "n", "w", "cuts S (mm)", "score", "mean length viol. (mm)",
              "mean developability viol. (deg)", "twist (deg)", "distance to arm (mm)", "protrusion share",
              "concave share")
    body = table(rows, header)
    counts = sel.get("counts")
    if isinstance(counts, dict) and counts:
        flat = {k: v for k, v in counts.items() if not isinstance(v, (dict, list))}
        nested = {k: v for k, v in counts.items() if isinstance(v, (dict, list))}
        body += "<h2>Counts</h2>" + table([(k, v) for k, v in flat.items()] + [(k, fmt(v)) for k, v in nested.items()])
    expl = sel.get("explanation")
    if expl:
        text = (expl if isinstance(expl, str) else "\n".join(map(str, expl)) if isinstance(expl, list)
                else json.dumps(expl, indent=1))
        body += f"<h2>Why the winner won</h2><p class=\"note\" style=\"white-space: pre-wrap\">{html.escape(text)}</p>"
    write_text(table_html, page("Design space: top designs", body))


