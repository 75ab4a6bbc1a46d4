"""The sweep's fast stiffness estimate of a design (mechanics/rbsm.py on its designed folded form).

:func:`wrist_rotation_deg` turns the designed vertices of B designs of one (ζ, n) into the
rotations the FE stage reports (2 N·m across the arm in the weakest direction, 1 N·m of torsion),
with each crease as wide as the fold check makes it under the fabrication hinge.
"""

from __future__ import annotations

import numpy as np

from mechanics.hinge import HingeSpec, crease_width_needed_mm
from mechanics.rbsm import wrist_compliance


def signed_fold_deg(v: np.ndarray, faces: np.ndarray, edges: np.ndarray, edge_faces: np.ndarray) -> np.ndarray:
    """(B, E) fold angles (valley > 0) of flat-topology edges on folded vertices v (B, V, 3); 0 on the border."""
    tri = v[:, faces]
    nrm = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    inner = edge_faces[:, 1] >= 0
    f1, f2 = edge_faces[inner, 0], edge_faces[inner, 1]
    n1, n2 = nrm[:, f1], nrm[:, f2]
    mag = np.degrees(np.arctan2(np.linalg.norm(np.cross(n1, n2), axis=2), np.einsum("bij,bij->bi", n1, n2)))
    e = edges[inner]
    f2v = faces[f2]
    far = f2v[(f2v != e[:, :1]) & (f2v != e[:, 1:])]
    side = np.einsum("bij,bij->bi", n1, v[:, far] - v[:, e[:, 0]])
    out = np.zeros((v.shape[0], len(edges)))
    out[:, inner] = np.where(side > 0, mag, -mag)
    return out


def wrist_rotation_deg(vertices_mm: np.ndarray, spec: HingeSpec, young_mpa: float, poisson: float,
                       bending_moment_nm: float = 2.0, torsion_moment_nm: float = 1.0,
                       held_mm: float = 30.0) -> dict[str, np.ndarray]:
    """vertices_mm (B, ζ, n, 3) designed folded forms -> {"bending_deg", "torsion_deg"} (B,):
    the rotation of the hand end under the test moments, the bending one about the weakest axis."""
    from design.yoshimura import flat_topology

    P = np.asarray(vertices_mm, dtype=np.float64)
    B, zeta, n = P.shape[:3]
    topo = flat_topology(zeta, n)
    v = P.reshape(B, -1, 3)[:, topo.vertex_folded]
    fold = signed_fold_deg(v, topo.faces, topo.edges, topo.edge_faces)
    width = crease_width_needed_mm(fold, spec)
    width = np.where(np.isfinite(width), width, 1e3)
    over = np.flatnonzero(topo.face_overlap)
    ties = np.stack([over, over - 2 * n], axis=1)       # the overlap column lies on column 0 of its band
    axis = P[:, -1].mean(axis=1) - P[:, 0].mean(axis=1)          # first to last ring's centroid
    c = wrist_compliance(v, topo.faces, topo.edges, topo.edge_faces, width, young_mpa, poisson,
                         spec.hinge_thickness_mm, ties, held_mm, long_axis=axis)
    return {"bending_deg": np.degrees(c["bending_max"] * bending_moment_nm * 1e3),
            "torsion_deg": np.degrees(c["torsion"] * torsion_moment_nm * 1e3),
            "bending_min_deg": np.degrees(c["bending_min"] * bending_moment_nm * 1e3)}


# FE / reduced-model rotation per hinge kind, (bending, torsion), each a + b (L - 30 mm) in the length L
# (mm) of the last band, the one the hand's rigid region grips.  The reduced model's rigid panels,
# lumped strips and centroid ties miss what the FE resolves (the membrane under the panels, the
# fasteners' rings, the grooves' corners: a); and the FE grips a long last band's panels over their last
# held_length_mm only, the rest of each panel twisting and bending as a 2 mm plate (b).  Least squares
# over the FE of five designs of the bundled arm (docs/stiffness.md: the fit and its error).
FE_OVER_REDUCED = {"membrane": ((1.3244, 0.00147), (1.1650, 0.00777)),
                   "full": ((0.6941, 0.00064), (0.7714, 0.00519))}
CALIBRATION_BAND_MM = 30.0


def calibrated(raw: dict[str, np.ndarray], hinge: str, last_band: np.ndarray) -> dict[str, np.ndarray]:
    """The reduced model's rotations (B,) scaled by FE_OVER_REDUCED for ``hinge`` at the designs'
    last band lengths (B,) mm (1 for a kind not calibrated)."""
    (ab, bb), (at, bt) = FE_OVER_REDUCED.get(hinge, ((1.0, 0.0), (1.0, 0.0)))
    dl = np.asarray(last_band, dtype=np.float64) - CALIBRATION_BAND_MM
    return {k: v * ((at + bt * dl) if k.startswith("torsion") else (ab + bb * dl)) for k, v in raw.items()}


def last_band_mm(vertices_mm: np.ndarray) -> np.ndarray:
    """(B,) mm: the last band's length along the arm (first to last ring centroid), of (B, ζ, n, 3)."""
    P = np.asarray(vertices_mm, dtype=np.float64)
    c = P.mean(axis=2)                                   # (B, ζ, 3) ring centroids
    axis = c[:, -1] - c[:, 0]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return np.einsum("bi,bi->b", c[:, -1] - c[:, -2], axis)


def designed_vertices(ellipses, specs, opts) -> dict[int, np.ndarray]:
    """{design id: designed folded vertices (ζ, n, 3) mm} of grid points ``specs``, optimised
    exactly as the sweep's shards do (design/sweep_batch.py: same batch kernel, same options)."""
    from collections import defaultdict

    from design.optimize_batch import RingBatch, optimize_batch
    from design.sweep_batch import polygon_vertices
    from design.sweep_design import design_options

    groups = defaultdict(list)
    for s in specs:
        groups[(s.zeta, s.polygon_degree)].append(s)
    out: dict[int, np.ndarray] = {}
    for (_, n), sp in sorted(groups.items()):
        dopts = design_options(sp[0], opts)
        idx = np.array([s.subset_idx for s in sp], dtype=np.int64)
        a, b = ellipses.a_mm[idx], ellipses.b_mm[idx]
        theta, center = ellipses.theta_rad[idx], ellipses.center_mm[idx]
        batch = RingBatch(a, b, theta, center, n, [s.weights for s in sp], np.full(len(sp), opts.tol_length_mm),
                          np.full(len(sp), opts.tol_developability_deg))
        res = optimize_batch(batch, dopts.max_evaluations_per_cut, dopts.starts)
        P = polygon_vertices(res["phi_rad"], a, b, theta, center)
        for s, p in zip(sp, P):
            out[int(s.design_id)] = p
    return out


def estimate_designs(ellipses, specs, opts) -> dict[int, dict[str, float]]:
    """{design id: {"wrist_bending_deg", "wrist_torsion_deg", "wrist_rotation_deg"}}: the calibrated
    reduced-model rotations of grid points ``specs`` under the stiffness target's test moments,
    under the options' hinge (opts.hinge()) and stiffness keys (opts.stiffness)."""
    from mechanics.fe.materials import AGILUS_POISSON, shore_a_to_young_mpa
    from pipeline.config import section_defaults

    st = {**section_defaults("stiffness"), **opts.stiffness}
    tgt = {**section_defaults("stiffness")["target"], **(opts.stiffness.get("target") or {})}
    spec = opts.hinge()
    young = shore_a_to_young_mpa(float(st["compliant_shore_a"]))
    verts = designed_vertices(ellipses, specs, opts)
    by_shape = defaultdict_list(verts)
    out: dict[int, dict[str, float]] = {}
    for ids in by_shape.values():
        P = np.stack([verts[k] for k in ids])
        r = calibrated(wrist_rotation_deg(P, spec, young, AGILUS_POISSON, float(tgt["bending_moment_nm"]),
                                          float(tgt["torsion_moment_nm"]), float(st["held_length_mm"])), spec.kind,
                       last_band_mm(P))
        for j, k in enumerate(ids):
            b, t = float(r["bending_deg"][j]), float(r["torsion_deg"][j])
            out[k] = {"wrist_bending_deg": b, "wrist_torsion_deg": t, "wrist_rotation_deg": max(b, t)}
    return out


def estimate_from_vertices(vertices_mm: np.ndarray, spec: HingeSpec, stiffness: dict | None = None) -> dict[str, float]:
    """STIFFNESS_METRICS of one design from its designed folded vertices (ζ, n, 3) mm (design.json's
    ``vertices_mm``), under ``spec`` and the stiffness section (schema defaults for keys not given)."""
    from mechanics.fe.materials import AGILUS_POISSON, shore_a_to_young_mpa
    from pipeline.config import section_defaults

    st = {**section_defaults("stiffness"), **(stiffness or {})}
    tgt = {**section_defaults("stiffness")["target"], **(st.get("target") or {})}
    P = np.asarray(vertices_mm, dtype=np.float64)[None]
    r = calibrated(wrist_rotation_deg(P, spec, shore_a_to_young_mpa(float(st["compliant_shore_a"])), AGILUS_POISSON,
                                      float(tgt["bending_moment_nm"]), float(tgt["torsion_moment_nm"]),
                                      float(st["held_length_mm"])), spec.kind, last_band_mm(P))
    b, t = float(r["bending_deg"][0]), float(r["torsion_deg"][0])
    return {"wrist_bending_deg": b, "wrist_torsion_deg": t, "wrist_rotation_deg": max(b, t)}


def defaultdict_list(verts: dict[int, np.ndarray]) -> dict[tuple, list[int]]:
    """Design ids grouped by their vertex array's shape (one topology per group), ids ascending."""
    groups: dict[tuple, list[int]] = {}
    for k in sorted(verts):
        groups.setdefault(verts[k].shape, []).append(k)
    return groups
