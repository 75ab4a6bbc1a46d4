"""The scale and size check of ellipses.json in words: for the report's first page, the ellipse
table and the print ticket (plain text and reStructuredText, no markup beyond that)."""

from __future__ import annotations

from reconstruction.anthropometry import describe_scale_source

SIZE_CHECK_MISSING = ("not recorded (no size check from the ellipses stage: none given, or an ellipses.json from "
                      "before it): check the board's 100 mm bar and the arm's size by hand")


def size_check_lines(check: dict | None) -> list[tuple[str, str]]:
    """(label, text) of the scale and size check of ellipses.json (``size_check``), for the report's
    first page, the ellipse table and the ticket.  Plain text, no markup."""
    if not check:
        return [("scale", SIZE_CHECK_MISSING)]
    s, l_ = check["smallest"], check["largest"]
    src = check.get("scale_source") or {}
    if src.get("kind") == "scan":
        scale = (describe_scale_source(src) + ": the scan's own scale; check that the scanner or app measures "
                 "in real units")
    else:
        scale = (describe_scale_source(src) + ": measure the printed board's 100 mm bar and a square with a "
                 "ruler; they must match")
    if check["passed"] is None:
        verdict = "not checked (ellipses.size_check: off)"
    else:
        lo, hi = check["accepted_mm"]
        verdict = (f"{'passed' if check['passed'] else 'FAILED'}: ellipses.size_check: {check['group']} accepts "
                   f"{lo:g} to {hi:g} mm ({check['source']})")
    return [("scale assumed", scale),
            ("smallest circumference (usually the wrist)", f"{s['circumference_mm']:.1f} mm at H = {s['height_mm']:g} mm"),
            ("largest circumference (usually the upper forearm)",
             f"{l_['circumference_mm']:.1f} mm at H = {l_['height_mm']:g} mm"),
            ("human check", "measure the patient's wrist and the thickest part of the forearm with a tape: they "
                            "should be close to these (a few mm more over a sleeve)"),
            ("size check", verdict)]


def size_check_rst(check: dict | None) -> str:
    """reStructuredText block of :func:`size_check_lines` (included at the top of the report)."""
    lines = ["**Check the scale before printing.**  The photos cannot show the arm's true size: it rests "
             "entirely on the scale assumed below.", ""]
    for label, text in size_check_lines(check):
        esc = text.replace("\\", "\\\\").replace("*", "\\*").replace("`", "\\`").replace("_", "\\_")
        lines.append(f"* **{label}**: {esc}")
    return "\n".join(lines) + "\n"
