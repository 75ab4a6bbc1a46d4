"""Fabrication (paper §3.3): embodiment of the flat crease pattern (rigid panels hinged by
compliant creases, each as wide as its fold needs), its check folded on the arm, and the
multi-material 3MF print handoff for a Stratasys PolyJet printer.

Frames: the *pattern frame* is the FOLD creasePattern frame: x along the
circumference, y along the arm, mm; the sheet occupies 0 <= z <= thickness with
z = 0 the inner side (touching the arm, carrying the crease lines of the folded
form) and +z the outer side.  The *tray frame* is the printer's build tray:
origin at a tray corner, z up, mm; the part lies flat with its lowest point at z = 0.

The FOLD file is read and validated by :mod:`design.fold_file`; the crease model (width
needed, strains, margin) is :mod:`mechanics.hinge`.  Modules: fold_check (does every crease fold
as far as it must within its allowables), thumb_hole, closure (holes or strap slots through the
overlap), embody (manifold3d bodies), folded_solid (panels in their folded pose: collisions, arm
intrusion), threemf (lib3mf writer, strict read-back, tray placement), writers (package: one
print-format writer per module, e.g. ``3mf`` and ``stl``), ticket, render (tray and folded-solid
PNGs), label (stroke font for engraved labels), stage (:func:`fabrication.stage.run_fabrication`),
cli (``orthosis fabricate``), coupon (``orthosis coupon``).
docs/fabrication_mechanics.md explains the crease mechanics.
All numerical tolerances live in :mod:`fabrication.tolerances`; the stage's options
(:class:`fabrication.stage.FabricationOptions`) are parsed in :mod:`fabrication.stage`.
"""
