"""What a user edits in the studio (:class:`State`), the config it stands for (:func:`config_for`)
and the fast preview of it (:class:`Live`).

The preview is the design stage's first build without its slow part: the Eq. 10 optimiser on
the cut ellipses, the clearance offset estimated as design.fit.fit_design estimates its first
one, the optimiser again on the grown ellipses, that designed form laid flat (:func:`quick_pattern`: no minimax
development, no realisation within the strain budget, no refinement out of the arm) and every crease's
fold-check margin (mechanics.hinge) at the width the fabrication stage gives it.  It takes
about 0.1 to 0.3 s; the exact design (studio.exact) replaces it a few seconds later.

A crop change refits the ellipse stack on the cleaned cloud cut by the new crop (the cleaning
does not depend on the crop and is computed once), with the ellipse range the landmarks give
that crop when the config leaves the range automatic.  World frame, mm; angles deg.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import threading
from dataclasses import dataclass, field, replace
from types import SimpleNamespace

import numpy as np

from pipeline.errors import InputError
from studio.case import AUTO, Case, range_is_auto

FAB_KEYS = ("crease_width_mm", "thickness_mm", "hinge", "hinge_thickness_mm")


@dataclass(frozen=True)
class State:
    """The studio's editable values.

    crop: {"base_mm", "planes": [{"name", "point_mm": [3], "normal": [3]}]}; crop_edited: the
    crop differs from the case's (Save then writes it, and the ellipse range, explicitly);
    heights_mm (ζ,) cut heights, heights of the ellipse stack; polygon_degree n; weights
    (w_length, w_developability); fabrication: the hinge keys FAB_KEYS.
    """

    crop: dict
    heights_mm: tuple
    polygon_degree: int
    weights: tuple
    fabrication: dict
    crop_edited: bool = False

    def key(self) -> str:
        return hashlib.sha1(json.dumps([self.crop, self.heights_mm, self.polygon_degree, self.weights,
                                        self.fabrication, self.crop_edited], sort_keys=True,
                                       default=float).encode()).hexdigest()[:12]

    def crop_key(self) -> str:
        return hashlib.sha1(json.dumps(self.crop, sort_keys=True).encode()).hexdigest()[:12]


def initial_state(case: Case, E) -> State:
    """The design the case's results hold (design.json), else the sweep's winner, else the
    config's design section (heights auto: spread over E as the design stage spreads them)."""
    from design.stage import StageOptions, spread_heights

    fab = {k: case.config["fabrication"][k] for k in FAB_KEYS}
    crop = case.crop_section()
    d = case.read_json("design/design.json")
    if isinstance(d, dict) and isinstance(d.get("parameters"), dict):
        p = d["parameters"]
        return State(crop, tuple(float(h) for h in p["heights_mm"]), int(p["polygon_degree"]),
                     tuple(float(w) for w in p["weights"]), fab)
    designs = case.sweep_designs(1)
    if designs:
        w = designs[0]
        return State(crop, tuple(float(h) for h in w["heights_mm"]), int(w["polygon_degree"]),
                     tuple(float(x) for x in w["weights"]), fab)
    cfg = case.config["design"]
    opts = StageOptions.from_dict(cfg)
    heights = opts.heights_mm if opts.heights_mm != AUTO else spread_heights(E, opts.cuts)
    return State(crop, tuple(float(h) for h in heights), int(opts.polygon_degree),
                 tuple(float(x) for x in opts.weights), fab)


def config_for(case: Case, state: State, ellipse_range: tuple[float, float] | None = None) -> dict:
    """The config YAML (as a dict) that makes the workflow build the state's design: the case's
    config as written, with design.select manual and the state's heights, n and weights, the
    fabrication's hinge keys, and, when the crop was edited, the crop and the ellipse range
    written out (ellipse_range: the range that crop gives, for a config whose range is auto)."""
    cfg = case.raw_copy()
    design = dict(cfg.get("design") or {})
    design.update({"select": "manual", "heights_mm": [float(h) for h in state.heights_mm],
                   "polygon_degree": int(state.polygon_degree), "weights": [float(w) for w in state.weights]})
    design.pop("cuts", None)
    cfg["design"] = design
    fab = dict(cfg.get("fabrication") or {})
    for k in FAB_KEYS:
        fab[k] = state.fabrication[k] if k == "hinge" else float(state.fabrication[k])
    cfg["fabrication"] = fab
    if state.crop_edited:
        cfg["crop"] = copy.deepcopy(state.crop)
        ell = dict(cfg.get("ellipses") or {})
        if range_is_auto({**case.config["ellipses"], **ell}):
            if ellipse_range is None:
                raise InputError("crop: the edited crop has no ellipse range yet; expected the preview to finish first")
            ell["from_mm"], ell["to_mm"] = float(ellipse_range[0]), float(ellipse_range[1])
        cfg["ellipses"] = ell
    return cfg


def validated(case: Case, cfg: dict) -> dict:
    """A copy of ``cfg`` validated as the workflow validates it (defaults filled); InputError."""
    from pipeline.config import validate_config

    return validate_config(copy.deepcopy(cfg), source="the studio's config", base_dir=case.workdir)


@dataclass
class Shown:
    """A design as drawn: folded tube vertices (ζ, n, 3) mm; the crease pattern (flat_mm (V, 2),
    folded_mm (V, 3), faces (F, 3), edges (E, 2), assignment (E,), fold_angle_deg (E,)); per
    edge the printed width (E,) mm and the fold-check margin (E,) (1 on the outline); what it
    is ("preview" or "exact") and a one-line summary."""

    vertices_mm: np.ndarray
    flat_mm: np.ndarray
    folded_mm: np.ndarray
    faces: np.ndarray
    edges: np.ndarray
    assignment: np.ndarray
    fold_angle_deg: np.ndarray
    width_mm: np.ndarray
    margin: np.ndarray
    kind: str
    summary: str
    metrics: dict = field(default_factory=dict)

    def digest(self) -> str:
        """12 hex digits of the vertices (what the page shows, so a test can see a change)."""
        return hashlib.sha1(np.round(self.vertices_mm, 4).tobytes()).hexdigest()[:12]


def margins(pattern, fabrication: dict) -> tuple[np.ndarray, np.ndarray]:
    """(width (E,) mm, margin (E,)) of every edge of a crease pattern (a design.unfold.FlatPattern
    or design.fold_file.CreasePattern) for the fabrication keys: the fold check's widths
    (fabrication.fold_check.crease_widths) and margins (mechanics.hinge.margin); 1 on the outline."""
    from fabrication.fold_check import crease_widths
    from mechanics.hinge import HingeSpec, margin

    spec = HingeSpec.from_fabrication(fabrication)
    width, _ = crease_widths(pattern, spec)
    finite = np.where(np.isfinite(width), width, spec.min_width_mm)
    m = np.where(pattern.assignment != "B", margin(pattern.fold_angle_deg, finite, spec), 1.0)
    return finite, m


def shown_from_pattern(vertices_mm, pattern, fabrication: dict, kind: str, extra: str = "",
                       metrics: dict | None = None) -> Shown:
    width, m = margins(pattern, fabrication)
    crease = pattern.assignment != "B"
    V = np.asarray(vertices_mm, dtype=np.float64)
    worst = float(m[crease].min()) if crease.any() else 1.0
    summary = (f"{kind}: ζ = {V.shape[0]}, n = {V.shape[1]}; smallest crease margin {worst:.2f} "
               f"({int((m[crease] < 0).sum())} below 0), creases {float(width[crease].min(initial=np.inf)):.2f} to "
               f"{float(width[crease].max(initial=0)):.2f} mm wide{extra}")
    return Shown(V, np.asarray(pattern.flat_mm), np.asarray(pattern.folded_mm), np.asarray(pattern.faces),
                 np.asarray(pattern.edges), np.asarray(pattern.assignment), np.asarray(pattern.fold_angle_deg),
                 width, m, kind, summary, dict(metrics or {}))


@dataclass
class Stack:
    """An ellipse stack with what it was fitted from: E (design.ellipse_set.EllipseSet), the
    range (from_mm, to_mm), the arm (design.fit.Arm) and the kept-points mask (N,) of the cloud."""

    E: object
    ellipse_range: tuple
    arm: object
    keep: np.ndarray | None
    rejected: list


def quick_pattern(vertices_mm: np.ndarray) -> SimpleNamespace:
    """The crease pattern of folded vertices (ζ, n, 3) mm for the preview: design.unfold's
    topology, fold angles and crease assignment, laid flat by the development's own first step
    (faces placed one by one at their folded edge lengths) without its minimax refinement
    (0.4 s; the exact design has it).  flat_mm (V, 2), folded_mm (V, 3), faces, edges,
    assignment, fold_angle_deg as design.unfold.FlatPattern."""
    from design.unfold import bfs_layout, orient_flat, assign_creases
    from design.fold_file import fold_angles
    from design.yoshimura import flat_topology

    P = np.asarray(vertices_mm, dtype=np.float64)
    topo = flat_topology(*P.shape[:2])
    folded = P.reshape(-1, 3)[topo.vertex_folded]
    target = np.linalg.norm(folded[topo.edges[:, 0]] - folded[topo.edges[:, 1]], axis=1)
    lengths = {(int(a), int(b)): float(t) for (a, b), t in zip(topo.edges, target)}
    flat = orient_flat(bfs_layout(topo.faces, lengths, len(folded)), topo)
    assignment, angle = assign_creases(fold_angles(folded, topo.faces, topo.edges, topo.edge_faces),
                                       topo.edge_border)
    return SimpleNamespace(flat_mm=flat, folded_mm=folded, faces=topo.faces, edges=topo.edges,
                           assignment=assignment, fold_angle_deg=angle)


class Live:
    """The case's cloud and ellipse stack, and the preview of a state.  Thread-safe: one
    preview at a time (the page asks again for the newest state when one finishes)."""

    def __init__(self, case: Case):
        from design.ellipse_set import EllipseSet
        from design.fit import Arm
        from studio.case import read_points

        self.case = case
        self.points = read_points(case.results / "reconstruction" / "points.ply")
        E = EllipseSet.from_json(case.results / "ellipses.json")
        ell = case.ellipses_section()
        self.base_crop = case.crop_section()
        self.base = Stack(E, (float(ell["from_mm"]), float(ell["to_mm"])), Arm.from_cloud(self.points, E), None,
                          (case.read_json("ellipses.json") or {}).get("rejected", []))
        self.landmarks = case.read_json("landmarks.json")
        self._lock = threading.Lock()
        self._clean = None
        self._landmark_result = None
        self._stacks: dict[str, Stack] = {}

    # -- crop -> ellipse stack ---------------------------------------------------------------
    def cleaned(self) -> np.ndarray:
        """(N,) keep-mask of the crop stage's cleaning (support plane, outliers, detached parts)."""
        if self._clean is None:
            from reconstruction.clean import clean_cloud

            self._clean = clean_cloud(self.points, seed=0).keep
        return self._clean

    def _range_for(self, crop: dict) -> tuple[float, float]:
        """The ellipse range the landmarks give this crop (reconstruction.cli_landmarks)."""
        ell = self.case.config["ellipses"]
        if not range_is_auto(ell):
            return float(ell["from_mm"]), float(ell["to_mm"])
        from reconstruction.landmarks import ellipse_range, find_landmarks

        step, band = float(ell["step_mm"]), float(ell["band_mm"])
        if self._landmark_result is None:
            self._landmark_result = find_landmarks(self.points, step_mm=step, band_mm=band, seed=0)
        res = self._landmark_result
        fingers = next((p for p in crop["planes"] if p["name"] == "fingers"), None)
        lo, hi = ellipse_range(res.body_rings_mm, res.body_s_mm, float(crop["base_mm"]), fingers, step, band)
        if hi is None:
            raise InputError(f"crop.base_mm: {crop['base_mm']:g} leaves no ellipse range on the arm; expected a "
                             "base below the wrist")
        return float(lo), float(hi)

    def stack_for(self, state: State) -> Stack:
        """The ellipse stack of the state's crop (the case's own when the crop is unchanged)."""
        if not state.crop_edited:
            return self.base
        key = state.crop_key()
        if key in self._stacks:
            return self._stacks[key]
        from design.ellipse_set import EllipseSet
        from design.fit import Arm
        from reconstruction.crop import crop_mask
        from reconstruction.ellipses import EllipseOptions, fit_ellipse_set
        from reconstruction.options import CropOptions

        opts = CropOptions.from_dict(state.crop)                           # InputError naming crop.*
        keep = self.cleaned() & crop_mask(self.points, opts)
        if not keep.any():
            raise InputError(f"crop: no points remain (base_mm={opts.base_mm:g}, {len(opts.planes)} plane(s)); "
                             "expected crop.base_mm and crop.planes that leave part of the arm")
        lo, hi = self._range_for(state.crop)
        ell = {k: v for k, v in self.case.config["ellipses"].items()}
        ell.update(from_mm=lo, to_mm=hi)
        result = fit_ellipse_set(self.points[keep], EllipseOptions.from_dict(ell))
        if not result["ellipses"]:
            raise InputError(f"crop: no slice from {lo:g} to {hi:g} mm can be fitted with this crop; expected a crop "
                             "that keeps the forearm")
        E = EllipseSet.from_records(result["ellipses"], source="the studio's crop")
        stack = Stack(E, (lo, hi), Arm.from_cloud(self.points, E), keep, result["rejected"])
        if len(self._stacks) > 8:
            self._stacks.clear()
        self._stacks[key] = stack
        return stack

    # -- the preview ------------------------------------------------------------------------
    def check(self, state: State, E):
        """(S, DesignOptions, FitOptions) of the state, or InputError (heights not in E, n < 3, ...)."""
        from design.fit import FitOptions
        from design.stage import StageOptions, validate
        from mechanics.hinge import HingeSpec

        d = dict(self.case.config["design"])
        d.update(select="manual", heights_mm=tuple(state.heights_mm), polygon_degree=state.polygon_degree,
                 weights=tuple(state.weights))
        opts = StageOptions.from_dict(d)
        fopts = FitOptions(opts.clearance_mm, opts.max_protrusion_mm)
        HingeSpec.from_fabrication(state.fabrication)                   # InputError naming fabrication.*
        S, dopts = validate(E, opts)
        return S, dopts, fopts

    def preview(self, state: State) -> tuple[Shown, Stack]:
        from design.fit import offset_stack, signed_gap
        from design.optimize import optimize_design, single_blas_thread
        from design.tolerances import FIT_ESTIMATE_STRIDE
        with self._lock:
            stack = self.stack_for(state)
            S, dopts, fopts = self.check(state, stack.E)
            with single_blas_thread():
                base = optimize_design(S, dopts)
                gap0, _, _ = signed_gap(stack.arm.fit_points[::FIT_ESTIMATE_STRIDE], base.vertices_mm)
                delta = max(0.0, fopts.clearance_mm - float(np.maximum(gap0, 0.0).mean())) if len(gap0) else 0.0
                res = base if delta == 0.0 else optimize_design(offset_stack(S, delta), dopts)
            pattern = quick_pattern(res.vertices_mm)
            m = res.metrics
            extra = (f"; length violation {m['mean_length_violation_mm']:.2f} mm, developability "
                     f"{m['mean_developability_violation_deg']:.2f} deg (means); ellipses grown {delta:.2f} mm")
            return shown_from_pattern(res.vertices_mm, pattern, state.fabrication, "preview", extra, m), stack


def exact_shown(design_json: dict, fold_path, fabrication: dict) -> Shown:
    """The exact design (design.json's realised vertices and the FOLD file's crease pattern)."""
    from design.fold_file import read_fold

    pattern = read_fold(fold_path)
    fit = design_json.get("fit") or {}
    extra = (f"; mean gap {fit.get('mean_gap_mm', math.nan):.2f} mm, largest protrusion "
             f"{fit.get('protrusion_max_mm', math.nan):.2f} mm" if fit else "")
    return shown_from_pattern(np.asarray(design_json["realised_vertices_mm"], dtype=np.float64), pattern,
                              fabrication, "exact", extra, design_json.get("metrics"))


def replace_state(state: State, **kw) -> State:
    return replace(state, **kw)
