"""The print ticket as an HTML page for the report."""

from __future__ import annotations

from pathlib import Path


from pipeline.errors import InputError
from pipeline.io import read_json, write_text
from report.html import fmt, page, markdown_to_html


def figure_fabrication(ticket_json, ticket_md, ticket_html) -> None:
    ticket = read_json(ticket_json)
    md_path = Path(ticket_md)
    if not md_path.is_file():
        raise InputError(f"{md_path}: file not found")
    text = md_path.read_text()
    lines = text.splitlines()
    title = "Print ticket"
    if lines and lines[0].startswith("# "):
        title, text = lines[0][2:].strip(), "\n".join(lines[1:])
    body = markdown_to_html(text)
    total = ticket.get("total_mass_g_estimate")
    if total is not None:
        body = f'<p class="note">Estimated total mass {fmt(float(total), 1)} g (see the materials table).</p>\n' + body
    write_text(ticket_html, page(title, body))


