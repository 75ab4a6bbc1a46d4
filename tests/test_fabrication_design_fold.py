"""The fabrication stage on a FOLD file written by the design stage's own exporter
(design.unfold.develop + design.fold_file.fold_dict), where that code is present."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fabrication.fold_check import crease_widths, fold_check
from mechanics.hinge import HingeSpec
from design.fold_file import folded_fold_angles_deg, mate_faces, read_fold
from fabrication.stage import run_fabrication
from pipeline.io import write_json, write_points_ply
from test_fabrication_fixtures import A_MM, B_MM, CROP, DESIGN, HEIGHTS_MM, thumb_cloud

unfold = pytest.importorskip("design.unfold")
fold_file = pytest.importorskip("design.fold_file")


@pytest.fixture(scope="module")
def design_inputs(tmp_path_factory):
    """Polygon vertices P_{c,i} (ζ, n, 3) of tangent polygons around the fixture's elliptic
    tube (staggered half a step per ring), developed and exported by the design code."""
    n, zeta = 5, len(HEIGHTS_MM)
    mid = 2 * np.pi * np.arange(n) / n + np.arange(zeta)[:, None] * np.pi / n + np.pi / n
    sec = 1.0 / np.cos(np.pi / n)
    P = np.stack([A_MM * sec * np.cos(mid), B_MM * sec * np.sin(mid),
                  np.broadcast_to(np.asarray(HEIGHTS_MM)[:, None], (zeta, n))], axis=-1)
    folder = tmp_path_factory.mktemp("design_fold")
    (folder / "crease_pattern.fold").write_text(json.dumps(fold_file.fold_dict(unfold.develop(P))))
    write_json(folder / "design.json", DESIGN)
    write_points_ply(folder / "points.ply", thumb_cloud())
    return folder


def test_design_fold_reads_and_folds_within_limits(design_inputs):
    p = read_fold(design_inputs / "crease_pattern.fold")
    mate, _ = mate_faces(p)
    assert np.all(mate[p.face_overlap] >= 0)
    np.testing.assert_allclose(folded_fold_angles_deg(p), p.fold_angle_deg, atol=1e-3)
    spec = HingeSpec.from_fabrication({})
    res = fold_check(p, spec, crease_widths(p, spec)[0], 2.2, 4.0)
    assert res["ok"] and res["max_fold_angle_mismatch_deg"] < 1e-3


def test_design_fold_to_3mf(design_inputs, tmp_path):
    t = run_fabrication(design_inputs / "crease_pattern.fold", design_inputs / "design.json",
                        design_inputs / "points.ply", tmp_path, {"render": False}, crop=CROP)
    assert t["readback"]["warnings"] == 0 and t["thumb_hole"]["cut"]
    assert t["closure"]["pairs"] == len(HEIGHTS_MM) - 1
    assert t["embodiment"]["intersection_volume_mm3"] <= 1e-6 * t["embodiment"]["union_volume_mm3"]
