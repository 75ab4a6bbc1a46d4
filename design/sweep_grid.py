"""The design-space grid of the paper's Table 1: subsets, canonical order, shards.

A design is (S, n, w): a subset S of E's heights (the cuts), a polygon degree n
and a weight pair w.  Table 1: zeta = |S| in {5, 6, 7, 8}; S contains the first
and the last ellipse of E and consecutive heights of S are at least
``min_gap_mm`` apart; n in {5, 6, 7}; w in {(1, 1), (10, 1)}.  With E every
5 mm from 30 to 250 mm this gives 6,146 subsets and 36,876 designs, the
paper's count (docs/method.md §4).

Canonical order (design id k = 0, 1, ...): by zeta ascending, then subset
lexicographically (by index into E, i.e. by height), then n ascending, then w
in config order.  Shard i of N holds the designs with (s + j) mod N == i, s the
design's subset and j its place in it (k = s P + j, P designs per subset): the grid is sorted by zeta, so
contiguous blocks would give one shard all the cheap 8-cut designs and another
the 6-cut bulk, and plain striding (k mod N) would give every even shard of an
even N one weight pair and every odd shard the other (whose designs take longer);
the shift by s interleaves zeta, n and w alike, for any N.

Sweep-wide tolerances live here, in one place (the optimiser's own live in
:mod:`design`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.errors import InputError

# -- tolerances of the sweep (one place) -------------------------------------
GAP_TOL_MM = 1e-6          # a gap of 29.9999999 mm between float heights counts as 30 mm
SCORE_DECIMALS = 9         # scores are rounded to this before ranking, so ties are exact
                           # and broken by design id rather than by float noise
CONCAVE_TOL_DEG = 1.0      # a mountain (zig-zag) fold bent the other way by more than this is concave
SURFACE_BAND_MM = 0.0      # cloud points within [H_first + band, H_last - band] are compared
                           # with the folded surface (it has no caps beyond its end rings)
SURFACE_VOXEL_MM = 4.0     # the cloud is averaged on this grid before the surface metrics, so
                           # they are means over the arm's surface, not over where the
                           # reconstruction happened to put many points (4 mm: finer than
                           # the paper's 5 mm slices; 3 mm changes the mean distance by ~0.01 mm)


# Printability (mechanics/hinge.py under the config's fabrication section).  The filter
# keeps designs whose creases all fit within sweep.max_crease_width_mm.  Its default (the config
# schema's) is 6 mm: a
# crease takes half its width from each panel beside it, so a triangle of inradius r keeps an
# inscribed circle of r - w/2 and (1 - w / (2 r))^2 of its area; the smallest panels of the
# Table 1 grid on a forearm (r about 7 mm) keep an 8 mm circle (a 5 mm closure hole and its
# 1.5 mm margin) and a third of their area at 6 mm, typical ones (r about 10 mm) half
# (docs/selection.md).
# the fabrication keys the hinge model reads (HingeSpec.from_fabrication); only these reach
# the sweep's gather, so other fabrication settings do not rerun it
HINGE_KEYS = ("hinge", "hinge_thickness_mm", "crease_width_mm", "thickness_mm")
HINGE_COMPLIANT_KEYS = ("elongation_at_break_pct", "safety_factor", "compression_allowable_pct")


def hinge_options(fabrication: dict | None) -> dict[str, Any]:
    """The part of a config's fabrication section the hinge model reads (JSON-ready)."""
    fab = fabrication or {}
    out: dict[str, Any] = {k: fab[k] for k in HINGE_KEYS if k in fab}
    comp = (fab.get("materials") or {}).get("compliant") or {}
    comp = {k: comp[k] for k in HINGE_COMPLIANT_KEYS if k in comp}
    if comp:
        out["materials"] = {"compliant": comp}
    return out


# the stiffness keys the sweep's reduced stiffness estimate reads (design/stiffness_estimate.py); only
# the gather reads them, so a new target re-ranks without rerunning the shards
STIFFNESS_KEYS = ("compliant_shore_a", "held_length_mm")
STIFFNESS_TARGET_KEYS = ("bending_moment_nm", "torsion_moment_nm")


def stiffness_options(stiffness: dict | None) -> dict[str, Any]:
    """The part of a config's stiffness section the sweep's estimate reads (JSON-ready)."""
    st = stiffness or {}
    out: dict[str, Any] = {k: st[k] for k in STIFFNESS_KEYS if k in st}
    tgt = {k: st["target"][k] for k in STIFFNESS_TARGET_KEYS if k in (st.get("target") or {})}
    if tgt:
        out["target"] = tgt
    return out


# the design keys of the fit (design.fit.FitOptions); only the gather reads them (its fit filter and
# the realised check), so a new clearance re-selects without rerunning the shards
FIT_KEYS = ("clearance_mm", "max_protrusion_mm")


def fit_options(design: dict | None) -> dict[str, Any]:
    """The part of a config's design section the sweep's fit check reads (JSON-ready)."""
    return {k: (design or {})[k] for k in FIT_KEYS if k in (design or {})}


def _score_defaults() -> dict[str, dict[str, float]]:
    """sweep.score's defaults, from the config schema (weight: importance; scale: the metric value
    that costs one point; docs/selection.md says how the scales were chosen)."""
    from pipeline.config import config_schema

    terms = config_schema()["properties"]["sweep"]["properties"]["score"]["properties"]
    return {m: {k: float(v) for k, v in t["default"].items()} for m, t in terms.items()}


SCORE_METRICS: tuple[str, ...] = tuple(_score_defaults())


def _section_defaults(section: str) -> dict:
    from pipeline.config import section_defaults

    return section_defaults(section)


_SWEEP, _DESIGN = _section_defaults("sweep"), _section_defaults("design")   # the schema's defaults


@dataclass(frozen=True)
class SweepOptions:
    """The config's ``sweep`` section plus the design tolerances (one JSON object).

    Lengths mm, angles deg.  ``score`` maps a metric (a designs.csv column) to
    ``{"weight": w >= 0, "scale": s > 0}``; the score of a design is
    sum_m w_m * metric_m / s_m (lower is better; docs/selection.md).
    """

    cuts: tuple[int, ...] = tuple(_SWEEP["cuts"])
    min_gap_mm: float = float(_SWEEP["min_gap_mm"])
    polygon_degrees: tuple[int, ...] = tuple(_SWEEP["polygon_degrees"])
    weights: tuple[tuple[float, float], ...] = tuple(tuple(float(x) for x in w) for w in _SWEEP["weights"])
    shards: int = _SWEEP["shards"]
    limit: int | None = _SWEEP["limit"]
    max_mean_length_violation_mm: float = float(_SWEEP["max_mean_length_violation_mm"])
    max_mean_developability_violation_deg: float = float(_SWEEP["max_mean_developability_violation_deg"])
    tol_length_mm: float = float(_DESIGN["tol_length_mm"])
    tol_developability_deg: float = float(_DESIGN["tol_developability_deg"])
    score: dict[str, dict[str, float]] = field(default_factory=_score_defaults)
    runners_up: int = _SWEEP["runners_up"]
    surface_max_points: int = _SWEEP["surface_max_points"]
    max_crease_width_mm: float = float(_SWEEP["max_crease_width_mm"])
    stiffness_candidates: int = int(_SWEEP["stiffness_candidates"])
    design: dict[str, Any] = field(default_factory=dict)   # extra DesignOptions keys (solver settings)
    fabrication: dict[str, Any] = field(default_factory=dict)   # hinge keys of the fabrication section (hinge_options)
    fit: dict[str, Any] = field(default_factory=dict)           # fit keys of the design section (fit_options)
    stiffness: dict[str, Any] = field(default_factory=dict)     # keys of the stiffness section (stiffness_options)

    def __post_init__(self):
        # canonical grid order whatever the construction path: zeta and n ascending,
        # w in the order given
        object.__setattr__(self, "cuts", tuple(sorted({int(z) for z in self.cuts})))
        object.__setattr__(self, "polygon_degrees", tuple(sorted({int(n) for n in self.polygon_degrees})))
        object.__setattr__(self, "weights", tuple((float(w[0]), float(w[1])) for w in self.weights))

    @classmethod
    def from_dict(cls, d: dict[str, Any], key: str = "sweep") -> "SweepOptions":
        """Parse the --options JSON: the config's sweep section, checked against its schema, plus the
        design keys the sweep optimises and fits with (tol_length_mm, tol_developability_deg and the
        solver keys under ``design``, clearance and protrusion under ``fit``, checked against the
        design section's schema) and the fabrication keys the hinge model reads (``fabrication``,
        against the fabrication schema).  One-line InputError naming the config key."""
        from pipeline.config import validate_section
        from pipeline.options import typed

        if not isinstance(d, dict):
            raise InputError(f"{key}: expected a mapping of sweep options, got {type(d).__name__}")
        extra = {"tol_length_mm", "tol_developability_deg", "design", "fabrication", "fit", "stiffness"}
        for name in ("design", "fit", "fabrication", "stiffness"):
            if name in d and not isinstance(d[name], dict):
                raise InputError(f"{key}.{name}: {d[name]!r} is not accepted; expected a mapping of the config's "
                                 f"{name if name in ('fabrication', 'stiffness') else 'design'} keys")
        checked = validate_section("sweep", {k: v for k, v in d.items() if k not in extra})
        tolerances = validate_section("design", {k: d[k] for k in ("tol_length_mm", "tol_developability_deg") if k in d})
        kw = typed(cls, {**checked, **{k: tolerances[k] for k in ("tol_length_mm", "tol_developability_deg")}})
        kw["score"] = {m: {**t, **{k: float(v) for k, v in checked["score"][m].items()}}
                       for m, t in _score_defaults().items()}
        if "design" in d:
            validate_section("design", d["design"])
            kw["design"] = dict(d["design"])
        if "fit" in d:
            validate_section("design", d["fit"])
            kw["fit"] = fit_options(d["fit"])
        if "fabrication" in d:
            validate_section("fabrication", d["fabrication"])
            kw["fabrication"] = hinge_options(d["fabrication"])
        if "stiffness" in d:
            validate_section("stiffness", d["stiffness"])
            kw["stiffness"] = stiffness_options(d["stiffness"])
        opts = cls(**kw)
        opts._check(key)
        return opts

    def _check(self, key: str) -> None:
        """What the schema cannot check: the crease width limit against the hinge's smallest width."""
        spec = self.hinge()                     # bad fabrication values: InputError naming the key
        self.fit_options()                      # bad clearance or protrusion: InputError naming the design key
        if not spec.min_width_mm <= self.max_crease_width_mm:
            raise InputError(f"{key}.max_crease_width_mm: {self.max_crease_width_mm:g} is below "
                             f"fabrication.crease_width_mm ({spec.min_width_mm:g}), so no design could pass; "
                             f"expected a width >= {spec.min_width_mm:g} mm")

    def fit_options(self):
        """The FitOptions (design.fit) of the fit keys given (defaults for the rest); InputError for bad values."""
        from design.fit import FitOptions

        return FitOptions(**self.fit)

    def hinge(self):
        """The HingeSpec (mechanics/hinge.py) of the fabrication keys given (schema defaults for the rest)."""
        from mechanics.hinge import HingeSpec

        return HingeSpec.from_fabrication(self.fabrication)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready; ``SweepOptions.from_dict(o.to_dict()) == o``."""
        d = dataclasses.asdict(self)
        d["cuts"], d["polygon_degrees"] = list(self.cuts), list(self.polygon_degrees)
        d["weights"] = [list(w) for w in self.weights]
        return d


# -- subsets -----------------------------------------------------------------
def enumerate_subsets(heights_mm: np.ndarray, zeta: int, min_gap_mm: float) -> np.ndarray:
    """All subsets of E of size ``zeta`` with the first and last ellipse and gaps >= min_gap_mm.

    heights_mm: (m,) increasing, mm.  Returns (count, zeta) int64 indices into
    E, rows in lexicographic order.  Level-by-level expansion: a partial subset
    ending at index j extends by every k with h[k] - h[j] >= gap from which the
    last ellipse is still reachable in the remaining number of picks.
    """
    h = np.asarray(heights_mm, dtype=np.float64).reshape(-1)
    m = len(h)
    if m < 2 or zeta < 2:
        return np.zeros((0, max(zeta, 0)), dtype=np.int64)
    if np.any(np.diff(h) <= 0):
        raise InputError("ellipses: heights of E are not strictly increasing; expected E sorted by height")
    gap = min_gap_mm - GAP_TOL_MM
    nxt = np.searchsorted(h, h + gap, side="left")          # (m,) first index a gap away (m if none)
    last_ok = int(np.searchsorted(h, h[-1] - gap, side="right")) - 1   # last index that can jump to m-1
    # earliest[r, k]: the smallest index reachable from k in r greedy steps (m = beyond E)
    nxt_ext = np.append(nxt, m)
    earliest = np.empty((zeta, m + 1), dtype=np.int64)
    earliest[0] = np.arange(m + 1)
    for r in range(1, zeta):
        earliest[r] = nxt_ext[earliest[r - 1]]
    rows = np.zeros((1, 1), dtype=np.int64)                  # every subset starts at index 0
    for level in range(1, zeta - 1):
        remaining = zeta - 1 - level                        # picks after this one, the last being m-1
        # k is feasible when k + (remaining - 1) greedy steps still allows the jump to m-1
        feasible = earliest[remaining - 1, :m] <= last_ok    # (m,)
        cand = np.flatnonzero(feasible)                      # (q,) increasing
        start = np.searchsorted(cand, nxt[rows[:, -1]])      # (p,) first candidate a gap away
        sizes = len(cand) - start                            # (p,) every later candidate is too
        total = int(sizes.sum())
        if total == 0:
            return np.zeros((0, zeta), dtype=np.int64)
        # ragged ranges cand[start_p:] flattened in row order (keeps lexicographic order)
        offs = np.arange(total) - np.repeat(np.cumsum(sizes) - sizes, sizes) + np.repeat(start, sizes)
        rows = np.concatenate([np.repeat(rows, sizes, axis=0), cand[offs][:, None]], axis=1)
    # final pick: the last ellipse, reachable only from rows ending at <= last_ok
    rows = rows[rows[:, -1] <= last_ok]
    return np.concatenate([rows, np.full((len(rows), 1), m - 1, dtype=np.int64)], axis=1)


@dataclass(frozen=True)
class DesignSpec:
    """One point of the grid: design id, cut indices into E and heights (mm), n, w."""

    design_id: int
    subset_idx: tuple[int, ...]
    heights_mm: tuple[float, ...]
    polygon_degree: int
    weights: tuple[float, float]

    @property
    def zeta(self) -> int:
        return len(self.subset_idx)


class SweepGrid:
    """The full grid in canonical order (module docstring) for one ellipse stack.

    heights_mm: (m,) heights of E, mm.  ``subsets``: list of (zeta,) int64
    index arrays, by zeta then lexicographically.  ``n_designs`` counts the
    whole grid; ``n_evaluated`` the designs a sweep with ``limit`` runs.
    """

    def __init__(self, heights_mm: np.ndarray, options: SweepOptions):
        self.heights_mm = np.asarray(heights_mm, dtype=np.float64).reshape(-1)
        self.options = options
        self.subsets: list[np.ndarray] = []
        self.subset_counts: dict[int, int] = {}
        for zeta in options.cuts:
            rows = enumerate_subsets(self.heights_mm, zeta, options.min_gap_mm)
            self.subset_counts[zeta] = len(rows)
            self.subsets.extend(rows)
        self.polygon_degrees = options.polygon_degrees
        self.weights = options.weights
        self._per_subset = len(self.polygon_degrees) * len(self.weights)
        self.n_designs = len(self.subsets) * self._per_subset
        self.n_evaluated = self.n_designs if options.limit is None else min(options.limit, self.n_designs)

    def design(self, k: int) -> DesignSpec:
        """Design id k (0 <= k < n_designs) -> its parameters."""
        if not 0 <= k < self.n_designs:
            raise IndexError(f"design id {k} outside the grid of {self.n_designs}")
        s, rem = divmod(int(k), self._per_subset)
        i_n, i_w = divmod(rem, len(self.weights))
        idx = self.subsets[s]
        return DesignSpec(int(k), tuple(int(i) for i in idx), tuple(float(x) for x in self.heights_mm[idx]),
                          int(self.polygon_degrees[i_n]), self.weights[i_w])

    def shard_ids(self, shard: int, shards: int | None = None) -> np.ndarray:
        """Design ids (p,) ascending of shard ``shard`` of ``shards``: (s + j) mod shards == shard for
        k = s P + j (P designs per subset), k < n_evaluated (the module docstring says why)."""
        shards = self.options.shards if shards is None else shards
        if not (shards >= 1 and 0 <= shard < shards):
            raise InputError(f"--shard {shard} --shards {shards}: expected 0 <= shard < shards")
        k = np.arange(self.n_evaluated, dtype=np.int64)
        return k[(k // self._per_subset + k % self._per_subset) % shards == shard]

    def counts(self) -> dict[str, Any]:
        """Subsets and designs per zeta (the whole grid, not limited)."""
        return {"subsets_per_zeta": {str(z): c for z, c in self.subset_counts.items()},
                "designs_per_zeta": {str(z): c * self._per_subset for z, c in self.subset_counts.items()},
                "subsets": len(self.subsets), "designs": self.n_designs, "evaluated": self.n_evaluated}
