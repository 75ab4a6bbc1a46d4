"""The ellipse set E of §3.1: slice the cropped cloud and fit one ellipse per height.

Frame and units: world (board) frame, millimetres; heights H are world z.
For every H = from_mm, from_mm + step_mm, ..., <= to_mm the slice
P_H = {p : |p_z - H| <= band_mm} (Eq. 2) is projected onto z = H and fitted by
:func:`reconstruction.ellipse_fit.fit_ellipses` (Eq. 3, geometric distances, all slices in one batch).
A slice with fewer than ``min_points`` points, or whose fit fails (not
converged, degenerate, or pinned to an Eq. 3 bound), is reported in
``rejected`` with its reason and left out of E; nothing is dropped silently.

Band weighting (a deliberate change to Eq. 3's plain sum): a point at height
z counts with the Hann weight cos^2(pi |z - H| / (2 band_mm)).  Projecting a
band of a surface that curves along z biases the fitted section by about
a''(H) E[(z - H)^2] / 2; the Hann weights halve E[(z - H)^2] (0.52 mm^2 instead
of 1.33 for band 2 mm) at a cost of ~25 % in statistical efficiency.  On points
sampled from the synthetic arm's mesh this brings the worst semi-axis error at
the wrist from 0.06 to 0.04 mm.  BAND_WEIGHTING = "uniform" restores the
paper's unweighted sum.

Ellipse convention in ellipses.json: p(phi) = C + R(theta) (a cos phi, b sin phi, 0)
with ``a >= b`` and ``theta in [0, pi)`` the direction of the major axis from +x;
C = (cx, cy, H).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any
from collections.abc import Mapping

import numpy as np

from pipeline.config import section_defaults, validate_section
from pipeline.errors import InputError
from pipeline.options import typed
from reconstruction import ellipse_fit as ef
from reconstruction import tolerances as tol
from reconstruction.anthropometry import ellipse_circumference_mm

MIN_FITTED_SHARE = 0.5       # fewer fitted slices than this share of those tried: the stage stops (InputError)
UPRIGHT_MAX_TILT_DEG = 45.0   # a cloud whose long axis leans further from z is not standing along z
MAX_SLICES = 100_000          # guards against a step_mm typo producing millions of slices
HEIGHT_ROUND_DECIMALS = 6     # heights are from_mm + k * step_mm, rounded so 30.000000001 reads 30
COVERAGE_SECTORS = 72         # arc coverage = share of 5-degree eccentric-angle sectors holding a point
BAND_WEIGHTING = "hann"       # "hann": cos^2(pi |z - H| / (2 band)) per point; "uniform": the paper's Eq. 3
CONVENTION = ("world frame, mm; p(phi) = C + R(theta) (a cos phi, b sin phi, 0), a >= b, "
              "theta in [0, pi) = major-axis direction from +x; C = (cx, cy, H)")


_DEFAULTS = section_defaults("ellipses")


@dataclass(frozen=True)
class EllipseOptions:
    """Config section ``ellipses`` (defaults as in workflow/schemas/config.schema.yaml).

    from_mm, to_mm: first and last cutting height (mm, world z); step_mm > 0:
    spacing h; band_mm > 0: half-width of the slab of Eq. 2; enclose: weight
    outside points ENCLOSE_WEIGHT times (§5.2); min_points >= 5: smaller slices
    are rejected; size_check: anthropometric range E must lie in (adult, child)
    or off (reconstruction.anthropometry).
    """

    from_mm: float = 30.0       # the resolved range's ends when not given (the config's default is auto)
    to_mm: float = 250.0
    step_mm: float = _DEFAULTS["step_mm"]
    band_mm: float = _DEFAULTS["band_mm"]
    enclose: bool = _DEFAULTS["enclose"]
    min_points: int = _DEFAULTS["min_points"]
    size_check: str = _DEFAULTS["size_check"]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> "EllipseOptions":
        """A resolved section (from_mm / to_mm numbers: reconstruction.cli_landmarks.ellipses_section
        resolves auto); checked against the schema (pipeline.config.validate_section, which also
        gives step_mm, band_mm, ... their defaults).  A range end not given keeps the field's value."""
        given = dict(d or {}) if isinstance(d, Mapping) or d is None else d
        checked = validate_section("ellipses", given)
        for key in ("from_mm", "to_mm"):
            if key in given and checked[key] == "auto":
                raise InputError(f"ellipses.{key}: auto needs the landmarks (--landmarks results/{{case}}/landmarks.json); "
                                 "expected a number")
            if key not in given:
                checked[key] = getattr(cls, key)
        o = cls(**typed(cls, checked))
        if o.from_mm > o.to_mm:
            raise InputError(f"ellipses.from_mm: {o.from_mm:g} is above ellipses.to_mm = {o.to_mm:g}; "
                             "expected from_mm <= to_mm")
        n = math.floor((o.to_mm - o.from_mm) / o.step_mm + 1e-9) + 1
        if n > MAX_SLICES:
            raise InputError(f"ellipses.step_mm: {o.step_mm:g} gives {n} slices between {o.from_mm:g} and "
                             f"{o.to_mm:g} mm; expected at most {MAX_SLICES}")
        return o

    def heights_mm(self) -> np.ndarray:
        """(m,) cutting heights from_mm + k step_mm <= to_mm (mm); to_mm itself when it is on the grid."""
        n = math.floor((self.to_mm - self.from_mm) / self.step_mm + 1e-9) + 1
        return np.round(self.from_mm + self.step_mm * np.arange(n), HEIGHT_ROUND_DECIMALS)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class Slicer:
    """Bands |z - H| <= band of one cloud, found by binary search on z sorted once.

    points_mm: (N, 3) world frame.  ``xy(H, band)`` returns the (n, 2) x, y of
    the band's points (their projection onto z = H), in a deterministic order;
    ``dz(H, band)`` their (n,) heights above H.
    """

    def __init__(self, points_mm: np.ndarray):
        pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
        order = np.argsort(pts[:, 2], kind="stable")
        self._z = pts[order, 2]
        self._xy = np.ascontiguousarray(pts[order, :2])

    def _range(self, height_mm: float, band_mm: float) -> slice:
        lo = np.searchsorted(self._z, height_mm - band_mm, side="left")
        hi = np.searchsorted(self._z, height_mm + band_mm, side="right")
        return slice(lo, hi)

    def xy(self, height_mm: float, band_mm: float) -> np.ndarray:
        return self._xy[self._range(height_mm, band_mm)]

    def dz(self, height_mm: float, band_mm: float) -> np.ndarray:
        return self._z[self._range(height_mm, band_mm)] - height_mm


def band_weights(dz: np.ndarray, band_mm: float) -> np.ndarray:
    """(n,) weights of points at heights dz (mm) above H in a band of half-width band_mm (BAND_WEIGHTING)."""
    if BAND_WEIGHTING == "uniform":
        return np.ones(len(dz))
    return np.cos((0.5 * np.pi / band_mm) * np.abs(dz)) ** 2


def arc_coverage(xy: np.ndarray, params: np.ndarray) -> float:
    """Share of COVERAGE_SECTORS equal eccentric-angle sectors of the ellipse that hold a point.

    xy: (N, 2) mm; params [cx, cy, theta, a, b].  1.0 for a complete ring, about
    0.6 for a 60 % arc: shows occlusion (e.g. the thumb cut) at a glance.
    """
    cx, cy, th, a, b = params
    c, s = math.cos(th), math.sin(th)
    dx, dy = xy[:, 0] - cx, xy[:, 1] - cy
    t = np.arctan2((c * dy - s * dx) / b, (c * dx + s * dy) / a)  # eccentric angle of the scaled point
    k = np.floor((t + np.pi) / (2.0 * np.pi) * COVERAGE_SECTORS).astype(np.intp) % COVERAGE_SECTORS
    return float(np.count_nonzero(np.bincount(k, minlength=COVERAGE_SECTORS)) / COVERAGE_SECTORS)


def _rejection(fit: ef.EllipseFit) -> str | None:
    """Why a fit does not go into E, or None when it is fine."""
    if not (np.all(np.isfinite(fit.params)) and math.isfinite(fit.rms_mm)):
        return "fit failed: non-finite parameters"
    if not fit.converged:
        return f"fit failed: not converged after {fit.iterations} iterations"
    if fit.b < tol.MIN_VALID_SEMI_AXIS_MM:
        return (f"fit failed: degenerate ellipse, minor semi-axis {fit.b:.3g} mm < "
                f"{tol.MIN_VALID_SEMI_AXIS_MM:g} mm")
    if any(name.startswith(("a_", "b_")) for name in fit.at_bound):
        return f"fit failed: semi-axis pinned to the Eq. 3 bound ({', '.join(fit.at_bound)}); points nearly straight"
    if fit.at_bound:
        return (f"fit failed: centre pinned to the points' bounding box ({', '.join(fit.at_bound)}); "
                "the arc covers less than half the ellipse")
    return None


def _record(fit: ef.EllipseFit, xy: np.ndarray, height_mm: float, runtime_s: float) -> tuple[dict | None, dict | None]:
    """ellipses.json entry of one fit: (ellipse record, None) or (None, rejection)."""
    reason = _rejection(fit)
    if reason is not None:
        return None, {"height_mm": float(height_mm), "n_points": int(fit.n_points), "reason": reason}
    return {
        "height_mm": float(height_mm),
        "center_mm": [float(fit.center[0]), float(fit.center[1]), float(height_mm)],
        "theta_rad": fit.theta,
        "a_mm": fit.a,
        "b_mm": fit.b,
        "circumference_mm": float(ellipse_circumference_mm(fit.a, fit.b)),
        "n_points": int(fit.n_points),
        "rms_mm": fit.rms_mm,
        "share_outside": fit.share_outside,
        "max_outside_mm": fit.max_outside_mm,
        "p95_outside_mm": fit.p95_outside_mm,
        "arc_coverage": arc_coverage(xy, fit.params),
        "iterations": fit.iterations,
        "runtime_s": runtime_s,
    }, None


def fit_ellipse_set(points_mm: np.ndarray, options: EllipseOptions) -> dict[str, Any]:
    """E for a cloud: the ellipses.json document (see docs/CONTRACTS.md).

    points_mm: (N, 3) world frame, mm (non-finite rows are dropped and counted).
    Returns ``{"convention", "method", "options", "n_points_cloud",
    "n_points_nonfinite", "timing_s": {"slice", "fit", "fit_cpu"}, "ellipses": [...],
    "rejected": [...]}``, ellipses and rejections in increasing height.  All
    slices are fitted in one batch (:func:`reconstruction.ellipse_fit.fit_ellipses`),
    so an ellipse's ``runtime_s`` is its share of the batch's wall time, in
    proportion to the point evaluations spent on it; ``timing_s.fit`` is the
    measured wall time, ``fit_cpu`` this process's CPU time (the honest figure
    on a shared machine).
    """
    pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    finite = np.all(np.isfinite(pts), axis=1)
    t0 = time.perf_counter()
    slicer = Slicer(pts[finite])
    heights = options.heights_mm()
    slices = [slicer.xy(h, options.band_mm) for h in heights]
    weights = [band_weights(slicer.dz(h, options.band_mm), options.band_mm) for h in heights]
    t_slice = time.perf_counter() - t0
    entries: dict[int, tuple[dict | None, dict | None]] = {}
    todo = []
    for i, (h, xy) in enumerate(zip(heights, slices)):
        if len(xy) < options.min_points:
            entries[i] = (None, {"height_mm": float(h), "n_points": int(len(xy)),
                                 "reason": (f"too few points: {len(xy)} with |z - {h:g}| <= {options.band_mm:g} mm; "
                                            f"min_points is {options.min_points}")})
        else:
            todo.append(i)
    t1, c1 = time.perf_counter(), time.process_time()
    fits = ef.fit_ellipses([slices[i] for i in todo], enclose=options.enclose, weights=[weights[i] for i in todo])
    t_fit, c_fit = time.perf_counter() - t1, time.process_time() - c1
    total_work = max(1, sum(f.work for f in fits))
    for i, fit in zip(todo, fits):
        entries[i] = _record(fit, slices[i], float(heights[i]), t_fit * fit.work / total_work)
    ellipses = [entries[i][0] for i in range(len(heights)) if entries[i][0] is not None]
    rejected = [entries[i][1] for i in range(len(heights)) if entries[i][1] is not None]
    return {
        "convention": CONVENTION,
        "method": ("orthogonal-distance fit (exact Eberly foot points, Levenberg-Marquardt, Cauchy loss "
                   f"{tol.ROBUST_SCALE_MM:g} mm, {BAND_WEIGHTING} band weights"
                   + (f", outside points x{tol.ENCLOSE_WEIGHT:g}" if options.enclose else "")
                   + ") from a Halir-Flusser start; Eq. 3 box bounds"),
        "options": options.to_dict(),
        "n_points_cloud": int(len(pts)),
        "n_points_nonfinite": int(np.count_nonzero(~finite)),
        "timing_s": {"slice": t_slice, "fit": t_fit, "fit_cpu": c_fit},
        "ellipses": ellipses,
        "rejected": rejected,
    }


def long_axis_tilt(points_mm: np.ndarray) -> tuple[float, str]:
    """(angle in deg between the cloud's principal (PCA) long axis and world z, the world axis
    "x", "y" or "z" nearest to that long axis).  points_mm: (N, 3) world mm, non-finite rows ignored."""
    pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 3:
        return 0.0, "z"
    axis = np.linalg.eigh(np.cov((pts - pts.mean(axis=0)).T))[1][:, -1]   # eigenvector of the largest eigenvalue
    tilt = math.degrees(math.acos(min(1.0, abs(float(axis[2])))))
    return tilt, "xyz"[int(np.argmax(np.abs(axis)))]


def coverage_problem(points_mm: np.ndarray, result: dict[str, Any], options: EllipseOptions) -> str | None:
    """Why E from :func:`fit_ellipse_set` is not usable, or None.

    More than 1 - MIN_FITTED_SHARE of the slices rejected means the cloud is not an arm standing
    along z over from_mm..to_mm.  When the cloud's long axis leans more than UPRIGHT_MAX_TILT_DEG
    from z the message says the scan seems not to be upright (input.align: auto fixes a scan);
    otherwise it gives the cloud's z range to check the heights against.  None as well when no
    slice fits on an upright cloud: the caller's own message covers that case.
    """
    n_fit = len(result["ellipses"])
    n_all = n_fit + len(result["rejected"])
    if n_all == 0 or n_fit >= MIN_FITTED_SHARE * n_all:
        return None
    tilt, along = long_axis_tilt(points_mm)
    head = (f"only {n_fit} of {n_all} slices between {options.from_mm:g} and {options.to_mm:g} mm could be "
            f"fitted ({n_all - n_fit} rejected, e.g. H = {result['rejected'][0]['height_mm']:g} mm: "
            f"{result['rejected'][0]['reason']})")
    if tilt > UPRIGHT_MAX_TILT_DEG:
        return (f"{head}; the scan seems not to be upright: its long axis lies along {along}, {tilt:.0f} deg from z, "
                "but heights run along z; try input.align: auto (or turn the scan so the arm stands along +z)")
    if n_fit == 0:
        return None
    z = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)[:, 2]
    z = z[np.isfinite(z)]
    return (f"{head}; expected an arm cloud over that height range, but the cloud spans z = {z.min():.0f} to "
            f"{z.max():.0f} mm: check ellipses.from_mm, ellipses.to_mm and the crop")


def mesh_section_points(vertices: np.ndarray, faces: np.ndarray, height_mm: float,
                        spacing_mm: float = 0.25) -> np.ndarray:
    """Points every ``spacing_mm`` along the exact section of a triangle mesh with z = H.

    vertices (V, 3) mm, faces (F, 3) int.  Returns (n, 2) x, y (empty when the
    plane misses the mesh).  Evenly spaced in arc length, so an orthogonal-
    distance fit of them approximates the fit of the continuous section curve:
    the reference against which a scan's slice fit is checked.
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    lines = trimesh.intersections.mesh_plane(mesh, plane_normal=[0.0, 0.0, 1.0],
                                             plane_origin=[0.0, 0.0, float(height_mm)])
    if len(lines) == 0:
        return np.empty((0, 2))
    p0, p1 = lines[:, 0, :2], lines[:, 1, :2]
    length = np.linalg.norm(p1 - p0, axis=1)
    # samples at equal arc-length steps over all segments (their order does not matter)
    cum = np.concatenate(([0.0], np.cumsum(length)))
    s = np.arange(0.5 * spacing_mm, cum[-1], spacing_mm)
    seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lines) - 1)
    frac = ((s - cum[seg]) / np.maximum(length[seg], 1e-300))[:, None]
    return p0[seg] + frac * (p1[seg] - p0[seg])
