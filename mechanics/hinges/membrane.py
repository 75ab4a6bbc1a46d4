"""``membrane``: a compliant layer 0 <= z <= h under the whole sheet, the rigid panels on it
(h <= z <= t) and an open groove between them.  H = H_c = h; valley grooves get bevelled walls
(top width max(w, 2 t tan(psi / 2) + c)) so that the top corners meet at the design angle."""

from __future__ import annotations

import numpy as np

from mechanics.hinges.base import CONTACT_CLEARANCE_MM, HingeKind
from pipeline.errors import InputError


def _membrane(thickness_mm: float, hinge_thickness_mm: float) -> float:
    return hinge_thickness_mm


def _validate(thickness_mm: float, hinge_thickness_mm: float) -> None:
    if not hinge_thickness_mm < thickness_mm:
        raise InputError(f"fabrication.hinge_thickness_mm: {hinge_thickness_mm:g} is not accepted with "
                         f"hinge membrane; expected a membrane thinner than fabrication.thickness_mm "
                         f"({thickness_mm:g} mm)")


def _groove_top(psi_rad: np.ndarray, width_mm: np.ndarray, spec) -> np.ndarray:
    half = np.clip(0.5 * psi_rad, 0.0, 0.5 * np.pi * 0.999)     # a 180° valley is refused by the width check
    top = np.where(psi_rad > 0.0, 2.0 * spec.thickness_mm * np.tan(half) + CONTACT_CLEARANCE_MM, 0.0)
    return np.maximum(width_mm, top)


def _ticket(embodiment: dict) -> str:
    return (f"a {embodiment['hinge_thickness_mm']:g} mm compliant membrane on the inner (arm) side under "
            f"the whole sheet, rigid panels on it, open grooves between them (they open upwards: no support)")


HINGE = HingeKind(
    name="membrane",
    description="a thin compliant membrane on the inner (arm) side under the whole sheet, rigid panels on it, "
                "open grooves between them",
    bending_thickness_mm=_membrane,
    collision_height_mm=_membrane,
    compliant_layer_mm=_membrane,
    ticket_sentence=_ticket,
    groove_top_width_mm=_groove_top,
    validate=_validate,
    coupon_note=lambda hinge_thickness_mm: f", membrane {hinge_thickness_mm:g} mm",
)
