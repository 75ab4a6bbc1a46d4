"""The patient label is text, not markup, in ticket.md (as it is in the 3MF and the HTML)."""

from __future__ import annotations

import html
import re

import pytest
from markdown_it import MarkdownIt

from fabrication.ticket import markdown_text

HOSTILE = ["<script>alert(1)</script>", "**J. Doe** [link](http://evil.example)", "# heading\n- item", "a_b*c`d|e\\f",
           "<img src=x onerror=alert(1)>"]


@pytest.mark.parametrize("label", HOSTILE)
def test_a_label_renders_as_its_own_text(label):
    rendered = MarkdownIt("commonmark").enable("table").render(markdown_text(label))
    assert "<script" not in rendered and "<img" not in rendered and "<a " not in rendered and "<strong" not in rendered
    text = html.unescape(re.sub(r"</?p>", "", rendered)).strip()
    assert text == " ".join(label.split())
