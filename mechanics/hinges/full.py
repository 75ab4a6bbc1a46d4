"""``full``: the paper's strained joint, compliant material through the whole thickness
0 <= z <= t between vertical panel walls.  H = H_c = t; no compliant layer under the panels."""

from __future__ import annotations

from mechanics.hinges.base import HingeKind
from pipeline.errors import InputError


def _whole_thickness(thickness_mm: float, hinge_thickness_mm: float) -> float:
    return thickness_mm


def _spec(thickness_mm: float, hinge_thickness_mm: float) -> None:
    if hinge_thickness_mm != thickness_mm:
        raise InputError("HingeSpec: a full hinge bends through the whole thickness; expected "
                         "hinge_thickness_mm == thickness_mm")


HINGE = HingeKind(
    name="full",
    description="compliant material through the whole thickness between vertical panel walls "
                "(the paper's strained joint)",
    bending_thickness_mm=_whole_thickness,
    collision_height_mm=_whole_thickness,
    compliant_layer_mm=lambda thickness_mm, hinge_thickness_mm: None,
    ticket_sentence=lambda embodiment: ("compliant material through the whole thickness between the panels "
                                        "(the paper's strained joint)"),
    validate_spec=_spec,
    width_hint=", or fabrication.hinge: membrane",
)
