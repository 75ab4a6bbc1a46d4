"""One design of the sweep: its row of the shard table (the per-design path; design.sweep_batch
computes the same rows to the bit for many designs at once), the number formatting of the table's
list columns, and the realised folded form's fold angles."""

from __future__ import annotations

import math
import time

import numpy as np

from design.select import GEOMETRY_METRICS, SURFACE_METRICS, SurfaceProbe, geometry_metrics
from design.sweep_grid import DesignSpec, SweepOptions
from design.unfold import crease_fold_angles_deg
from pipeline.log import get_logger

log = get_logger("sweep")

PAPER_COLUMNS = ("mean_length_violation_mm", "max_length_violation_mm", "mean_developability_violation_deg",
                 "max_developability_violation_deg", "min_side_mm", "area_excess_mm2", "objective_mm4",
                 "objective", "converged", "n_evaluations", "runtime_s")
# largest valley and mountain fold angle over the creases, deg (magnitudes, 0 where none):
# the designed form's dihedral angles (design.unfold.crease_fold_angles_deg); the gather
# turns them into crease width and margin under the config's hinge (design.select)
FOLD_COLUMNS = ("max_valley_fold_deg", "max_mountain_fold_deg")
SHARD_COLUMNS = (("design_id", "zeta", "heights_mm", "polygon_degree", "w_length", "w_developability")
                 + PAPER_COLUMNS + ("passes_filter",) + GEOMETRY_METRICS + FOLD_COLUMNS + SURFACE_METRICS
                 + ("error",))


def design_options(spec: DesignSpec, opts: SweepOptions):
    """The DesignOptions of one grid point (the sweep's tolerances and extra optimiser keys)."""
    from design.optimize import DesignOptions

    return DesignOptions.from_dict({**opts.design, "polygon_degree": spec.polygon_degree,
                                    "weights": tuple(spec.weights), "tol_length_mm": opts.tol_length_mm,
                                    "tol_developability_deg": opts.tol_developability_deg}, prefix="sweep.design")


def fold_extremes(fold_angle_deg: np.ndarray) -> dict[str, float]:
    """FOLD_COLUMNS of signed crease fold angles (k,) deg (valley > 0): the largest valley and mountain magnitudes."""
    a = np.asarray(fold_angle_deg, dtype=np.float64)
    return {"max_valley_fold_deg": float(max(a.max(initial=0.0), 0.0)),
            "max_mountain_fold_deg": float(max(-a.min(initial=0.0), 0.0))}


def realised_folds(ellipses, spec: DesignSpec, opts: SweepOptions) -> dict[str, float]:
    """FOLD_COLUMNS of the realised folded form (what the design stage writes) of grid point ``spec``.

    The design stage's own path (optimize_design, then design.unfold.develop with the
    strain budget), so the numbers are those its FOLD file will carry; about a second
    where the designed form needs realising, a few milliseconds elsewhere.
    """
    from design.optimize import optimize_design
    from design.unfold import develop

    res = optimize_design(ellipses.take(list(spec.subset_idx)), design_options(spec, opts))
    pattern = develop(res.vertices_mm)
    return fold_extremes(pattern.fold_angle_deg[pattern.assignment != "B"])


def format_numbers(values: np.ndarray, decimals: int | None = None) -> str:
    """';'-joined shortest round-trip numbers (optionally rounded first)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if decimals is not None:
        v = np.round(v, decimals) + 0.0          # + 0.0 turns -0.0 into 0.0
    return ";".join(repr(float(x)) for x in v)


def parse_numbers(text: str) -> np.ndarray:
    """Inverse of :func:`format_numbers` ((k,) float64; empty for '' or NaN)."""
    if not isinstance(text, str) or not text:
        return np.zeros(0)
    return np.array([float(x) for x in text.split(";")], dtype=np.float64)


def evaluate_design(ellipses, spec: DesignSpec, opts: SweepOptions, probe: SurfaceProbe | None = None,
                    solver: str = "batch") -> dict:
    """One row of the shard table for grid point ``spec`` (never raises for a failed optimisation).

    The per-design path: run_shard gives the same rows to the bit for many designs at
    once (design.sweep_batch).  solver "reference": design.optimize.optimize_design_reference,
    the per-design solver the batched one is checked and timed against.
    """
    from design.optimize import optimize_design, optimize_design_reference

    optimize = optimize_design_reference if solver == "reference" else optimize_design

    row = {"design_id": spec.design_id, "zeta": spec.zeta, "heights_mm": format_numbers(spec.heights_mm),
           "polygon_degree": spec.polygon_degree, "w_length": spec.weights[0], "w_developability": spec.weights[1]}
    row.update({c: math.nan for c in SURFACE_METRICS})
    t0 = time.perf_counter()
    rings = ellipses.take(list(spec.subset_idx))
    try:
        res = optimize(rings, design_options(spec, opts))
    except Exception as exc:  # noqa: BLE001 - one failed design must not lose the shard's other results
        log.warning("design %d (%s): %s: %s", spec.design_id, row["heights_mm"], type(exc).__name__, exc)
        row.update({c: math.nan for c in PAPER_COLUMNS + GEOMETRY_METRICS + FOLD_COLUMNS})
        row.update(runtime_s=time.perf_counter() - t0, passes_filter=False,
                   error=f"{type(exc).__name__}: {exc}".replace("\n", " "))
        return row
    m = res.metrics
    row.update({c: m.get(c, math.nan) for c in PAPER_COLUMNS})
    row["area_excess_mm2"] = float(np.sum(m.get("area_excess_mm2", math.nan)))
    row.update(geometry_metrics(res.vertices_mm, rings))
    row.update(fold_extremes(crease_fold_angles_deg(res.vertices_mm)))
    passes = (m["mean_length_violation_mm"] <= opts.max_mean_length_violation_mm
              and m["mean_developability_violation_deg"] <= opts.max_mean_developability_violation_deg)
    if passes and probe is not None:
        row.update(probe.metrics(res.vertices_mm))
    row.update(passes_filter=bool(passes), error="")
    return row
