r"""Hinge model: how wide a crease must be for the fold it makes, and how strained it is.

Pure NumPy, vectorised over creases; no geometry kernel.  docs/fabrication_mechanics.md
explains the model, its sources and its limits; every material number is an estimate.

Cross-section perpendicular to a crease (the pattern frame, z = 0 the inner, arm side,
thickness t towards the outer side +z).  Two rigid panels are hinged by compliant material
bridging a gap of width w:

Each kind is one module of mechanics/hinges (:func:`mechanics.hinges.hinge_kind`); the two
there now:

* ``full`` (the paper's strained joint): compliant material through the whole thickness,
  0 <= z <= t, between vertical panel walls.  Hinge thickness H = t.
* ``membrane``: a compliant layer 0 <= z <= h (H = h, ``fabrication.hinge_thickness_mm``)
  under the whole sheet; the rigid panels sit on it, h <= z <= t, and the groove between
  them, above the membrane, is open (it opens upwards: printed flat, it needs no support).

ψ is the FOLD fold angle (``edges_foldAngle``, deviation from flat, valley > 0).  Faces are
counter-clockwise seen from +z, so a valley turns the +z (outer, thickened) sides towards
each other and a mountain turns them apart.

Strain (arc model).  The hinge is bent into a circular arc of length w.  Its neutral surface
is the inner face z = 0: the inner face is what the design fits to the arm, the flat pattern
is its isometric development, so the inner face keeps its length.  The fibre at height z
then changes length by z ψ, and the outermost fibre of the hinge (z = H) has the strain

    mountain (ψ < 0):  tensile      ε_t = H |ψ| / w,   compressive 0
    valley   (ψ > 0):  compressive  ε_c = H ψ / w,     tensile 0           (ψ in rad)

(a free strip would bend about its mid-plane, halving both: the inner-face model is the
conservative reading).  Allowables: ε_t <= ε_t,allow = elongation at break / safety factor,
ε_c <= ε_c,allow (``fabrication.materials.compliant``).

Collision (rigid panels turning about the crease line on the inner face, as the FOLD
folded form has them).  In a valley the wall corner at height z, at w_z / 2 from the crease
line, reaches the bisector plane when w_z / 2 = z tan(ψ / 2).  Collision-free therefore needs

    full:      w >= 2 t tan(ψ / 2) + c                   (vertical walls, top corner z = t)
    membrane:  w >= 2 h tan(ψ / 2) + c at the bottom (z = h), and a groove top width
               w_top = max(w, 2 t tan(ψ / 2) + c):  the panel walls are bevelled when
               w_top > w, so that the top corners meet at the design angle (the folded
               shape locks there) while the groove still opens upwards.
    c = CONTACT_CLEARANCE_MM (0.2 mm) keeps the corners that far apart at the design angle.

A mountain never collides below 180° (all panel material lies on the opening side).
The width needed is the largest of the width for the strain allowable, for collision and
``fabrication.crease_width_mm`` (the printable minimum): for a mountain
max(w_min, H |ψ| / ε_t,allow), for a valley max(w_min, H ψ / ε_c,allow, 2 H_c tan(ψ / 2)),
H_c = t (full) or h (membrane); np.inf when no width can do it (a valley of 180°).

The margin of a crease of width w is 1 - max(ε_t / ε_t,allow, ε_c / ε_c,allow, w_coll / w):
1 for an unfolded crease, 0 at an allowable, negative past it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mechanics.hinges import CONTACT_CLEARANCE_MM, HingeKind, hinge_kind, hinge_kinds
from pipeline.errors import InputError

__all__ = ["CONTACT_CLEARANCE_MM", "DEFAULTS", "HINGES", "HingeSpec", "collision_width_mm", "crease_strains",
           "crease_width_needed_mm", "groove_top_width_mm", "margin"]

HINGES = hinge_kinds()      # the registered kinds (mechanics/hinges)

def _schema_defaults() -> dict:
    """The hinge model's inputs as the config schema's fabrication section defaults them."""
    from pipeline.config import section_defaults

    fab = section_defaults("fabrication")
    comp = fab["materials"]["compliant"]
    return {"hinge": fab["hinge"], "hinge_thickness_mm": float(fab["hinge_thickness_mm"]),
            "crease_width_mm": float(fab["crease_width_mm"]), "thickness_mm": float(fab["thickness_mm"]),
            **{k: float(comp[k]) for k in ("elongation_at_break_pct", "safety_factor", "compression_allowable_pct")}}


DEFAULTS = _schema_defaults()


@dataclass(frozen=True)
class HingeSpec:
    """The hinge cross-section and the crease material's allowables.

    kind: a registered hinge kind's name (mechanics/hinges: 'full', 'membrane'); thickness_mm:
    sheet / panel thickness t (mm); hinge_thickness_mm: compliant thickness H that bends (the
    kind's bending_thickness_mm: membrane h, full t);
    min_width_mm: smallest crease width (``fabrication.crease_width_mm``);
    allowable_tensile_strain, allowable_compressive_strain: fractions (0.55 = 55 %).
    """

    kind: str
    thickness_mm: float
    hinge_thickness_mm: float
    min_width_mm: float
    allowable_tensile_strain: float
    allowable_compressive_strain: float

    def __post_init__(self):
        hinge = hinge_kind(self.kind)         # InputError naming the registered kinds
        for key, v in (("thickness_mm", self.thickness_mm), ("hinge_thickness_mm", self.hinge_thickness_mm),
                       ("crease_width_mm", self.min_width_mm)):
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"fabrication.{key}: {v!r} is not accepted; expected a positive number of mm")
        hinge.validate(self.thickness_mm, self.hinge_thickness_mm)
        hinge.validate_spec(self.thickness_mm, self.hinge_thickness_mm)
        for key, v in (("allowable tensile strain", self.allowable_tensile_strain),
                       ("allowable compressive strain", self.allowable_compressive_strain)):
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"fabrication.materials.compliant: {key} {v!r} is not accepted; expected > 0")

    @property
    def hinge(self) -> HingeKind:
        """The kind (mechanics/hinges) this spec's ``kind`` names."""
        return hinge_kind(self.kind)

    @property
    def collision_height_mm(self) -> float:
        """Height H_c of the wall corner that limits the crease width (t full, h membrane: bevelled walls)."""
        return self.hinge.collision_height_mm(self.thickness_mm, self.hinge_thickness_mm)

    @property
    def compliant_layer_mm(self) -> float | None:
        """Thickness of the compliant layer under the panels (membrane h), None when the compliant
        material fills the gap through the whole thickness (full): fabrication.embody's hinge_thickness_mm."""
        return self.hinge.compliant_layer_mm(self.thickness_mm, self.hinge_thickness_mm)

    @classmethod
    def from_fabrication(cls, section: dict | None) -> "HingeSpec":
        """From the config section ``fabrication`` (validated, or partial: missing keys take
        the schema defaults)."""
        from pipeline.config import validate_section

        s = validate_section("fabrication", section)
        comp = s["materials"]["compliant"]
        kind, t = s["hinge"], float(s["thickness_mm"])
        h = hinge_kind(kind).bending_thickness_mm(t, float(s["hinge_thickness_mm"]))
        eab = float(comp["elongation_at_break_pct"]) / 100.0
        return cls(kind, t, h, float(s["crease_width_mm"]), eab / float(comp["safety_factor"]),
                   float(comp["compression_allowable_pct"]) / 100.0)


def _psi_rad(fold_angle_deg) -> np.ndarray:
    return np.radians(np.asarray(fold_angle_deg, dtype=np.float64))


def collision_width_mm(fold_angle_deg, spec: HingeSpec) -> np.ndarray:
    """(E,) mm: gap width at the limiting wall corner for a collision-free fold, 2 H_c tan(ψ/2) + c
    for valleys (np.inf at 180°), 0 for mountains."""
    psi = _psi_rad(fold_angle_deg)
    half = 0.5 * np.clip(psi, 0.0, np.pi)
    with np.errstate(divide="ignore", over="ignore"):
        w = np.where(half < 0.5 * np.pi - 1e-12, 2.0 * spec.collision_height_mm * np.tan(half) + CONTACT_CLEARANCE_MM,
                     np.inf)
    return np.where(psi > 0.0, w, 0.0)


def crease_width_needed_mm(fold_angle_deg, spec: HingeSpec) -> np.ndarray:
    """(E,) mm: the width a crease needs for tension, compression and collision, never below
    spec.min_width_mm; np.inf where no width can do it (valley of 180°).  fold_angle_deg (E,)
    signed as edges_foldAngle (valley > 0).  For a membrane hinge this is the membrane's
    width (the groove bottom); :func:`groove_top_width_mm` gives the top."""
    psi = _psi_rad(fold_angle_deg)
    H = spec.hinge_thickness_mm
    strain_w = np.where(psi < 0.0, H * np.abs(psi) / spec.allowable_tensile_strain,
                        H * np.abs(psi) / spec.allowable_compressive_strain)
    return np.maximum(np.maximum(strain_w, collision_width_mm(fold_angle_deg, spec)), spec.min_width_mm)


def groove_top_width_mm(fold_angle_deg, width_mm, spec: HingeSpec) -> np.ndarray:
    """(E,) mm: the gap between the panels' top edges (z = t).  ``full``: the width itself
    (vertical walls).  ``membrane``: for a valley max(w, 2 t tan(ψ/2) + c), the bevel that lets
    the top corners meet at the design angle; for a mountain w.  (The kind's groove_top_width_mm.)"""
    w = np.broadcast_to(np.asarray(width_mm, dtype=np.float64), np.shape(fold_angle_deg))
    return spec.hinge.groove_top_width_mm(_psi_rad(fold_angle_deg), w, spec)


def crease_strains(fold_angle_deg, width_mm, spec: HingeSpec) -> tuple[np.ndarray, np.ndarray]:
    """(tensile (E,), compressive (E,)) outer-fibre strains of the hinge, fractions >= 0:
    H |ψ| / w on the mountain (tension) or valley (compression) side, 0 on the other."""
    psi = _psi_rad(fold_angle_deg)
    w = np.asarray(width_mm, dtype=np.float64)
    with np.errstate(divide="ignore"):
        strain = spec.hinge_thickness_mm * np.abs(psi) / w
    return np.where(psi < 0.0, strain, 0.0), np.where(psi > 0.0, strain, 0.0)


def margin(fold_angle_deg, width_mm, spec: HingeSpec) -> np.ndarray:
    """(E,) dimensionless: 1 - max(ε_t / ε_t,allow, ε_c / ε_c,allow, w_coll / w).  1 unfolded,
    0 at an allowable, < 0 past it (-inf for a 180° valley)."""
    tens, comp = crease_strains(fold_angle_deg, width_mm, spec)
    w = np.asarray(width_mm, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        coll = np.where(np.isinf(collision_width_mm(fold_angle_deg, spec)), np.inf,
                        collision_width_mm(fold_angle_deg, spec) / w)
    used = np.maximum(np.maximum(tens / spec.allowable_tensile_strain, comp / spec.allowable_compressive_strain), coll)
    return 1.0 - used
