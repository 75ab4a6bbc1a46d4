"""What a hinge kind decides: the :class:`HingeKind` record each module of mechanics/hinges defines.

Cross-section perpendicular to a crease (mechanics/hinge.py): t the sheet thickness, h the
configured compliant thickness (``fabrication.hinge_thickness_mm``), psi the fold angle (rad,
valley > 0), w the crease width at the groove bottom.  Every callable is pure; none imports a
geometry kernel.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

CONTACT_CLEARANCE_MM = 0.2   # valley walls are this much further apart than exact contact at the design angle:
                             # PolyJet feature tolerance and the foldable form's 0.5 % edge strain budget


def _no_check(thickness_mm: float, hinge_thickness_mm: float) -> None:
    return None


def _vertical_walls(psi_rad: np.ndarray, width_mm: np.ndarray, spec) -> np.ndarray:
    return np.array(width_mm, dtype=np.float64)


@dataclass(frozen=True)
class HingeKind:
    """One hinge cross-section.

    name: the value of ``fabrication.hinge``; description: one line for docs and the ticket.
    bending_thickness_mm(t, h): H, the compliant thickness that bends (the strain scales with it).
    collision_height_mm(t, H): H_c, the height of the wall corner that limits a valley's width.
    compliant_layer_mm(t, H): thickness of the compliant layer under the panels (z = 0 .. layer,
    the panels above it), or None when the compliant material fills the gap through the whole
    thickness between vertical walls (fabrication/embody.py's ``hinge_thickness_mm``).
    groove_top_width_mm(psi_rad, w, spec): (E,) gap between the panels' top edges (z = t).
    validate(t, h): raises pipeline.errors.InputError when the configured thicknesses cannot
    make this hinge (checked with the config: see config_layer in the schema, and by HingeSpec).
    validate_spec(t, H): the same for a HingeSpec built by hand (H the bending thickness).
    ticket_sentence(embodiment): the ticket's "Embodiment" line after "<name> hinge: ".
    coupon_note(hinge_thickness_mm): appended to the coupon's "sheet <t> mm" ("" for none).
    width_hint: appended to the fold check's crease-width advice (another kind to try, or "").
    """

    name: str
    description: str
    bending_thickness_mm: Callable[[float, float], float]
    collision_height_mm: Callable[[float, float], float]
    compliant_layer_mm: Callable[[float, float], float | None]
    ticket_sentence: Callable[[dict], str]
    groove_top_width_mm: Callable[[np.ndarray, np.ndarray, object], np.ndarray] = _vertical_walls
    validate: Callable[[float, float], None] = _no_check
    validate_spec: Callable[[float, float], None] = _no_check
    coupon_note: Callable[[float], str] = lambda hinge_thickness_mm: ""
    width_hint: str = ""

    def rigid_thickness_mm(self, thickness_mm: float, hinge_thickness_mm: float) -> float:
        """Thickness of the rigid panels: t less the compliant layer under them."""
        return thickness_mm - (self.compliant_layer_mm(thickness_mm, hinge_thickness_mm) or 0.0)
