"""The report's HTML and figure helpers: short number formatting, tables, self-contained pages,
markdown, matplotlib (Agg) figures written atomically."""

from __future__ import annotations

import html
import math
import os
from typing import Any
from collections.abc import Iterable, Sequence


from pipeline.io import atomic_path


CSS = """
body { font-family: system-ui, -apple-system, "DejaVu Sans", sans-serif; margin: 1.2em; color: #222; }
h1 { font-size: 1.25em; margin: 0 0 .6em 0; } h2 { font-size: 1.05em; margin: 1.2em 0 .4em 0; }
table { border-collapse: collapse; margin: .3em 0 1em 0; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.fail td { background: #fde2e1; } tr.ok td.flag { color: #1a7f37; } tr.fail td.flag { color: #b42318; }
p.note { color: #555; font-size: .9em; max-width: 60em; } code { background: #f4f4f4; padding: 0 .2em; }
"""


# -- HTML helpers --------------------------------------------------------------------------------------
def fmt(value: Any, digits: int = 3) -> str:
    """A short human-readable string of a JSON value."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value:,}"
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        if value != 0 and (abs(value) >= 1e6 or abs(value) < 10 ** -digits):
            return f"{value:.{digits}g}"
        text = f"{value:,.{digits}f}"
        return text.rstrip("0").rstrip(".") if "." in text else text
    if isinstance(value, (list, tuple)):
        if len(value) > 12:
            return f"{len(value)} items: " + ", ".join(fmt(v, digits) for v in value[:12]) + ", …"
        return "[" + ", ".join(fmt(v, digits) for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {fmt(v, digits)}" for k, v in value.items())
    return str(value)


def table(rows: Iterable[Sequence[Any]], header: Sequence[str] = ("quantity", "value"),
          fail: Sequence[bool] | None = None) -> str:
    """An HTML table; numbers right-aligned; rows with ``fail[i]`` highlighted."""
    out = ["<table>", "<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"]
    for i, row in enumerate(rows):
        cls = ""
        if fail is not None and fail[i] is not None:
            cls = ' class="fail"' if fail[i] else ' class="ok"'
        cells = []
        for cell in row:
            num = isinstance(cell, (int, float)) and not isinstance(cell, bool)
            cells.append(f'<td{" class=num" if num else ""}>{html.escape(fmt(cell))}</td>')
        out.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def page(title: str, body: str) -> str:
    """A self-contained HTML page (inline CSS, no scripts, no external resources)."""
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
            f"<style>{CSS}</style></head><body>\n<h1>{html.escape(title)}</h1>\n{body}\n</body></html>\n")


def get(d: dict | None, *keys, default=None):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def matplotlib_pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_fig(fig, path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    matplotlib_pyplot().close(fig)



def markdown_to_html(text: str) -> str:
    """CommonMark with tables (markdown-it-py, in the locked environment); plain <pre> without it."""
    try:
        from markdown_it import MarkdownIt
    except ImportError:   # pragma: no cover - markdown-it-py is in requirements.lock
        return f"<pre>{html.escape(text)}</pre>"
    return MarkdownIt("commonmark", {"html": False}).enable("table").render(text)


