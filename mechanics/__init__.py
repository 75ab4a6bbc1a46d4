"""Material and hinge mechanics, below design and fabrication: the sweep's printability filter and
the fabrication stage's fold check read the same model.

Modules: :mod:`mechanics.hinge` (crease width needed, strains, margins; pure NumPy),
:mod:`mechanics.hinges` (the registry of hinge kinds, one module each).
docs/fabrication_mechanics.md explains the model and its sources.
"""
