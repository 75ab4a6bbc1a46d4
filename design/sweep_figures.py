"""Figures of the design-space sweep (PNG, matplotlib Agg; deterministic).

plot_violations  Fig. 8c-like: mean length violation vs mean developability violation,
                 one panel per polygon degree n, colour by number of cuts ζ, filter box.
plot_counts      Fig. 8d-like: designs per ζ evaluated and passing the filter.
plot_top         the winner and runners-up folded around the arm cloud.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MAX_CLOUD_POINTS_SHOWN = 4000
SYMLOG_LINEAR_MM = 1e-4      # Fig. 8c axes: linear up to these, logarithmic beyond
SYMLOG_LINEAR_DEG = 1e-4


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 110, "font.size": 9})
    return plt


def _save(fig, path: str | Path) -> None:
    from pipeline.io import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight", metadata={"Software": None})


def plot_violations(df, opts, path: str | Path) -> None:
    """Scatter of the two mean violations of every evaluated design (df: designs.csv table)."""
    plt = _pyplot()
    ok = df["error"].fillna("").astype(str).eq("").to_numpy()
    d = df[ok]
    degrees = sorted(int(n) for n in d["polygon_degree"].unique()) or [opts.polygon_degrees[0]]
    fig, axes = plt.subplots(1, len(degrees), figsize=(4.2 * len(degrees), 3.8), sharex=True, sharey=True,
                             squeeze=False)
    cmap = plt.get_cmap("viridis")
    cuts = list(opts.cuts)
    colours = {z: cmap(k / max(len(cuts) - 1, 1)) for k, z in enumerate(cuts)}
    x_all, y_all = d["mean_length_violation_mm"].to_numpy(float), d["mean_developability_violation_deg"].to_numpy(float)
    # linear below these, logarithmic above: our optimiser often meets the constraints to
    # 1e-3 or better, so the axes resolve small violations and keep exact zeros visible
    lin_x, lin_y = SYMLOG_LINEAR_MM, SYMLOG_LINEAR_DEG
    for ax, n in zip(axes[0], degrees):
        sub = d[d["polygon_degree"] == n]
        for z in cuts:
            s = sub[sub["zeta"] == z]
            if len(s):
                ax.scatter(s["mean_length_violation_mm"], s["mean_developability_violation_deg"], s=8, alpha=0.6,
                           color=colours[z], label=f"ζ = {z} ({len(s)})", rasterized=True, linewidths=0, zorder=3)
        ax.add_patch(plt.Rectangle((0, 0), opts.max_mean_length_violation_mm, opts.max_mean_developability_violation_deg,
                                   fill=False, ls="--", lw=1.2, color="crimson", zorder=2))
        passed = ((sub["mean_length_violation_mm"] <= opts.max_mean_length_violation_mm)
                  & (sub["mean_developability_violation_deg"] <= opts.max_mean_developability_violation_deg)).sum()
        ax.set_title(f"n = {n}: {passed} of {len(sub)} pass the filter")
        ax.set_xscale("symlog", linthresh=lin_x)
        ax.set_yscale("symlog", linthresh=lin_y)
        ax.set_xlabel("mean length violation (mm)")
        ax.grid(alpha=0.3, lw=0.5)
        ax.legend(loc="upper left", fontsize=7, markerscale=2, frameon=True, framealpha=0.8)
    axes[0][0].set_ylabel("mean developability violation (°)")
    if len(x_all):
        axes[0][0].set_xlim(-0.5 * lin_x, max(1.5 * x_all.max(), 2 * opts.max_mean_length_violation_mm))
        axes[0][0].set_ylim(-0.5 * lin_y, max(1.5 * y_all.max(), 2 * opts.max_mean_developability_violation_deg))
    fig.suptitle(f"Design space: {len(d)} designs; dashed box = filter "
                 f"(≤ {opts.max_mean_length_violation_mm:g} mm, ≤ {opts.max_mean_developability_violation_deg:g}°)")
    _save(fig, path)
    plt.close(fig)


def plot_counts(counts: dict, path: str | Path) -> None:
    """Bars per ζ: evaluated and passing the filter (counts: selected.json 'counts')."""
    plt = _pyplot()
    per = counts["per_zeta"]
    zs = list(per)
    ev = np.array([per[z]["evaluated"] for z in zs])
    ok = np.array([per[z]["passed"] for z in zs])
    x = np.arange(len(zs))
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    b1 = ax.bar(x - 0.2, ev, 0.4, color="0.75", label="evaluated")
    b2 = ax.bar(x + 0.2, ok, 0.4, color="tab:blue", label="pass the filter")
    for bars in (b1, b2):
        for r in bars:
            ax.annotate(f"{int(r.get_height())}", (r.get_x() + r.get_width() / 2, max(r.get_height(), 1)),
                        ha="center", va="bottom", fontsize=8)
    ax.set_yscale("log")
    ax.set_ylim(0.8, max(ev.max() if len(ev) else 1, 1) * 3)
    ax.set_xticks(x, [f"ζ = {z}" for z in zs])
    ax.set_ylabel("designs")
    ax.set_title(f"{counts['passed']} of {counts['evaluated']} designs pass the filter")
    ax.legend(frameon=False)
    _save(fig, path)
    plt.close(fig)


def plot_top(records: list[dict], vertices: list[np.ndarray], cloud_mm: np.ndarray | None, path: str | Path) -> None:
    """The ranked designs (records from selected.json, vertices (ζ, n, 3) mm each) around the arm."""
    plt = _pyplot()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from design.yoshimura import folded_mesh

    k = max(len(records), 1)
    fig = plt.figure(figsize=(3.4 * k, 4.6))
    pts = None
    if cloud_mm is not None and len(cloud_mm):
        idx = np.linspace(0, len(cloud_mm) - 1, min(len(cloud_mm), MAX_CLOUD_POINTS_SHOWN)).round().astype(int)
        pts = np.asarray(cloud_mm)[idx]
    if not records:
        ax = fig.add_subplot(1, 1, 1)
        ax.text(0.5, 0.5, "no design passes the filter", ha="center", va="center")
        ax.axis("off")
    for j, (rec, P) in enumerate(zip(records, vertices)):
        ax = fig.add_subplot(1, k, j + 1, projection="3d")
        V, F = folded_mesh(P)
        ax.add_collection3d(Poly3DCollection(V[F], facecolor="tab:orange", edgecolor="0.25", linewidths=0.4,
                                             alpha=0.35))
        if pts is not None:
            from design.select import band_sections, section_distance

            sel = pts[(pts[:, 2] > P[0, 0, 2]) & (pts[:, 2] < P[-1, 0, 2])]
            _, inside = section_distance(sel[:, 0], sel[:, 1], *band_sections(P, sel[:, 2]))
            ax.scatter(*sel[inside].T, s=0.3, color="0.35", alpha=0.5, rasterized=True)
            ax.scatter(*sel[~inside].T, s=1.5, color="crimson", alpha=0.9, rasterized=True)   # protruding
        lo, hi = V.min(axis=0), V.max(axis=0)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(np.maximum(hi - lo, 1e-6))
        ax.view_init(elev=12, azim=-60)
        ax.set_axis_off()
        m = rec["metrics"]
        sd = m.get("surface_distance_mm")
        wr = m.get("wrist_rotation_deg")
        ax.set_title(f"#{rec.get('rank', j + 1)}: design {rec['design_id']}\nζ = {rec['zeta']}, n = {rec['polygon_degree']}, "
                     f"w = ({rec['weights'][0]:g}, {rec['weights'][1]:g})\nS = {', '.join(f'{h:g}' for h in rec['heights_mm'])}\n"
                     f"score {rec.get('score', float('nan')):.3f}, twist {m.get('twist_deg', float('nan')):.1f}°"
                     + (f", dist {sd:.1f} mm" if sd is not None else "")
                     + (f"\nwrist ≈ {wr:.1f}° (estimate)" if wr is not None else ""), fontsize=7)
    _save(fig, path)
    plt.close(fig)
