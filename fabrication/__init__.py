"""Fabrication (paper §3.3): strained-joint embodiment of the flat crease pattern
and the multi-material 3MF print handoff for a Stratasys PolyJet printer.

Frames: the *pattern frame* is the FOLD creasePattern frame: x along the
circumference, y along the arm, mm; the sheet occupies 0 <= z <= thickness with
z = 0 the inner side (touching the arm, carrying the crease lines of the folded
form) and +z the outer side.  The *tray frame* is the printer's build tray:
origin at a tray corner, z up, mm; the part lies flat with its lowest point at z = 0.

Modules: fold_io (FOLD reader/validator, synthetic test pattern), fold_check, thumb_hole,
closure, embody (manifold3d bodies), threemf (lib3mf writer, strict read-back, tray
placement), ticket, render, stage (:func:`fabrication.stage.run_fabrication`), cli.
All numerical tolerances live in :mod:`fabrication.tolerances`, option parsing helpers
in :mod:`fabrication.options`.
"""
