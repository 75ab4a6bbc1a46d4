"""FOLD 1.2 export of the crease pattern (edemaine/fold doc/spec.md; docs/CONTRACTS.md).

Key frame: ``creasePattern`` with 2D ``vertices_coords`` (mm, x along the
circumference, y along the arm).  ``file_frames[0]``: ``foldedForm`` with 3D
world ``vertices_coords`` over the same vertices, edges and faces
(``frame_parent: 0``, ``frame_inherit: true``).  Origami Simulator needs
``edges_foldAngle`` and ``faces_vertices`` and knows only standard assignments,
so only B, M and V are written.
"""

from __future__ import annotations

import os

import numpy as np

from design.unfold import FlatPattern
from pipeline import __version__
from pipeline.io import write_json

FOLD_SPEC = 1.2
FILE_CREATOR = f"origami-orthosis {__version__} (design stage)"
COORD_DECIMALS = 6   # 1 nm: keeps files small and byte-identical for identical input


def fold_dict(pattern: FlatPattern, title: str = "Yoshimura orthosis") -> dict:
    """The FOLD object (a JSON-ready dict) of a flat pattern."""
    topo = pattern.topology
    r = lambda a: np.round(np.asarray(a, dtype=np.float64), COORD_DECIMALS).tolist()  # noqa: E731
    return {
        "file_spec": FOLD_SPEC,
        "file_creator": FILE_CREATOR,
        "file_title": title,
        "file_classes": ["singleModel"],
        "frame_title": "crease pattern (flat, as printed)",
        "frame_classes": ["creasePattern"],
        "frame_attributes": ["2D", "manifold", "orientable"],
        "frame_unit": "mm",
        "vertices_coords": r(pattern.flat_mm),
        "edges_vertices": topo.edges.tolist(),
        "edges_assignment": [str(a) for a in pattern.assignment],
        "edges_foldAngle": np.round(pattern.fold_angle_deg, 4).tolist(),
        "faces_vertices": topo.faces.tolist(),
        "orthosis:faces_band": topo.face_band.tolist(),
        "orthosis:faces_overlap": [bool(x) for x in topo.face_overlap],
        "orthosis:vertices_ring": topo.vertex_ring.tolist(),
        "orthosis:vertices_column": topo.vertex_column.tolist(),
        "orthosis:max_edge_strain": round(pattern.max_edge_strain, 8),
        "orthosis:designed_form_max_edge_strain": round(pattern.designed_max_edge_strain, 8),
        "orthosis:max_fold_deviation_mm": round(pattern.max_fold_deviation_mm, 6),
        "file_frames": [{
            "frame_title": "folded around the arm (world frame; the flat pattern's folded state nearest to the design)",
            "frame_classes": ["foldedForm"],
            "frame_attributes": ["3D"],
            "frame_parent": 0,
            "frame_inherit": True,
            "vertices_coords": r(pattern.folded_mm),
        }],
    }


def write_fold(path: str | os.PathLike, pattern: FlatPattern, title: str = "Yoshimura orthosis") -> None:
    """Write ``path`` (.fold, JSON) atomically."""
    write_json(path, fold_dict(pattern, title), indent=1)
