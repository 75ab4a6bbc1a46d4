"""Fabrication (paper §3.3): strained-joint embodiment of the flat crease pattern
and the multi-material 3MF print handoff for a Stratasys PolyJet printer.

Frames: the *pattern frame* is the FOLD creasePattern frame: x along the
circumference, y along the arm, mm; the sheet occupies 0 <= z <= thickness with
z = 0 the inner side (touching the arm, carrying the crease lines of the folded
form) and +z the outer side.  The *tray frame* is the printer's build tray:
origin at a tray corner, z up, mm; the part lies flat with its lowest point at z = 0.

All numerical tolerances of the package live here, so they are chosen in one place.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pipeline.errors import InputError

# -- tolerances (mm, mm^2, mm^3, deg) --------------------------------------------
COINCIDENT_MM = 1e-3            # folded vertices closer than this are the same point (seam / overlap)
MIN_FACE_AREA_MM2 = 1e-6        # a flat face with less signed area is degenerate or clockwise
MIN_PANEL_AREA_MM2 = 1.0        # rigid islands smaller than this (cut slivers) become crease material
SLIVER_MM = 0.01                # per-face pieces of the thumb hole closer than 2x this are merged (a closing):
                                # the hairline gaps between them would break the booleans
MIN_EDGE_MM = 1e-3              # mesh edges shorter than this (1 um, far below printer resolution) are
                                # collapsed: after float32 rounding they would be degenerate in 3MF/STL
CUT_CLEARANCE_MM = 0.01         # a cut-out boundary passing closer than this to a pattern or panel corner is
                                # grown a little: boolean crossings a hair from a corner leave coincident vertices
MIN_RIM_MM = 0.05               # crease film left along a cut-out through panels even without a soft rim,
                                # so the panel edge never lies on the cut-out's own boundary
INTERSECTION_REL = 1e-6         # |panels ∩ creases| <= INTERSECTION_REL * |panels ∪ creases|
UNION_REL = 1e-6                # | |P ∪ C| - |P| - |C| | <= UNION_REL * |P ∪ C|
FOLD_ANGLE_MISMATCH_DEG = 2.0   # edges_foldAngle vs. the fold angle of the foldedForm geometry
CIRCLE_SEGMENTS = 96            # polygon segments of round cut-outs (holes, thumb ellipses)
PLACEMENT_Z_MM = 1e-6           # lowest point of the placed part must be within this of the tray
FLOAT32_REL = 1e-6              # relative precision of 3MF float vertex coordinates (read-back checks)


# -- option parsing shared by the option dataclasses of this package -----------------
def check_keys(section: str, d: Any, cls: type) -> dict:
    """``d`` as a dict after checking that every key is a field of dataclass ``cls``."""
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise InputError(f"{section}: expected a mapping of options, got {type(d).__name__}")
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise InputError(f"{section}.{unknown[0]}: unknown key; expected one of {', '.join(names)}")
    return dict(d)


def enum(section: str, key: str, value: Any, allowed: tuple) -> Any:
    if value not in allowed:
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected one of {', '.join(map(str, allowed))}")
    return value


def number(section: str, key: str, value: Any, minimum: float | None = None, exclusive: bool = False,
           maximum: float | None = None, integer: bool = False) -> float | int:
    """Check a config number; returns it as float (or int)."""
    ok = isinstance(value, (int, np.integer)) if integer else isinstance(value, (int, float, np.number))
    if isinstance(value, bool) or not ok or not np.isfinite(value):
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected {'an integer' if integer else 'a number'}")
    if minimum is not None and (value <= minimum if exclusive else value < minimum):
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected a value {'>' if exclusive else '>='} {minimum}")
    if maximum is not None and value > maximum:
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected a value <= {maximum}")
    return int(value) if integer else float(value)


def boolean(section: str, key: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected true or false")
    return bool(value)


def vector(section: str, key: str, value: Any, length: int, positive: bool = False) -> tuple[float, ...]:
    """A list of ``length`` finite numbers (all > 0 when ``positive``)."""
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected a list of {length} numbers")
    return tuple(number(section, f"{key}[{k}]", v, 0 if positive else None, exclusive=positive)
                 for k, v in enumerate(value))
