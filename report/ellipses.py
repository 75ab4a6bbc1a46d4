"""The ellipse stack's report figures: residuals per height, a table of ellipses.json and the size check."""

from __future__ import annotations


import numpy as np

from pipeline.errors import InputError
from pipeline.io import read_json, write_text
from reconstruction.size_report import size_check_lines, size_check_rst
from report.html import fmt, table, page, matplotlib_pyplot, save_fig


# -- ellipses ----------------------------------------------------------------------------------------
def figure_ellipses(ellipses_json, residuals_png, metrics_html, size_check_rst_path=None) -> None:
    data = read_json(ellipses_json)
    ell = data.get("ellipses") or []
    rej = data.get("rejected") or []
    if not ell:
        raise InputError(f"{ellipses_json}: no ellipses; expected the ellipses stage's output")
    h = np.array([e["height_mm"] for e in ell], dtype=float)

    def col(key):
        return np.array([e.get(key, np.nan) if e.get(key) is not None else np.nan for e in ell], dtype=float)

    a, b, rms, out, npts = col("a_mm"), col("b_mm"), col("rms_mm"), col("share_outside"), col("n_points")
    plt = matplotlib_pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.6), dpi=110, sharey=True)
    axes[0].plot(a, h, "-o", ms=3, label="a (major)")
    axes[0].plot(b, h, "-o", ms=3, label="b (minor)")
    axes[0].set_xlabel("semi-axis (mm)")
    axes[0].legend(fontsize=8)
    axes[1].plot(rms, h, "-o", ms=3, color="#d62728")
    axes[1].set_xlabel("RMS distance of P_H to the ellipse (mm)")
    axes[2].plot(100 * out, h, "-o", ms=3, color="#9467bd")
    axes[2].set_xlabel("points outside the ellipse (%)")
    axes[3].plot(npts, h, "-o", ms=3, color="#7f7f7f")
    axes[3].set_xlabel("points in the slice")
    axes[0].set_ylabel("height H (mm)")
    for ax in axes:
        ax.grid(alpha=0.3)
        for r in rej:
            ax.axhline(r.get("height_mm", np.nan), color="#b42318", lw=0.8, ls=":")
    fig.suptitle(f"ellipse set E: {len(ell)} ellipses from {h.min():g} to {h.max():g} mm"
                 + (f", {len(rej)} slice(s) left out (dotted)" if rej else ""))
    fig.tight_layout()
    save_fig(fig, residuals_png)

    def stat(x, f, scale=1.0):
        return float(f(x[np.isfinite(x)]) * scale) if np.isfinite(x).any() else None

    summary = [("ellipses in E", len(ell), ""), ("heights (mm)", f"{h.min():g} … {h.max():g}", ""),
               ("slices left out", len(rej), "; ".join(f"{r.get('height_mm')} mm: {r.get('reason')}" for r in rej)),
               ("RMS residual mean (mm)", stat(rms, np.mean), "orthogonal distance of P_H to the ellipse"),
               ("RMS residual max (mm)", stat(rms, np.max), ""),
               ("points outside, mean (%)", stat(out, np.mean, 100.0), "ellipses.enclose: true lowers it"),
               ("semi-axis a min / max (mm)", f"{fmt(stat(a, np.min), 1)} / {fmt(stat(a, np.max), 1)}", ""),
               ("semi-axis b min / max (mm)", f"{fmt(stat(b, np.min), 1)} / {fmt(stat(b, np.max), 1)}", "")]
    per = [(e["height_mm"], e.get("a_mm"), e.get("b_mm"), e.get("circumference_mm"), e.get("theta_rad"), e.get("rms_mm"),
            None if e.get("share_outside") is None else 100 * e["share_outside"], e.get("n_points")) for e in ell]
    check = data.get("size_check")
    checks = size_check_lines(check)
    verdict_fails = None if not check or check["passed"] is None else not check["passed"]
    body = "<h2>Scale and size check</h2>" + table(checks, ("check", "value"), [None] * (len(checks) - 1) + [verdict_fails])
    body += "<h2>Fit</h2>" + table(summary, ("quantity", "value", "note"))
    body += "<h2>Per ellipse</h2>" + table(per, ("H (mm)", "a (mm)", "b (mm)", "C (mm)", "θ (rad)", "RMS (mm)",
                                                 "outside (%)", "points"))
    write_text(metrics_html, page("Ellipses", body))
    if size_check_rst_path is not None:
        write_text(size_check_rst_path, size_check_rst(check))


