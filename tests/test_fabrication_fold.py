"""FOLD reading/validation, folded fold angles, overlap mates and the fold check on known cases."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from fabrication.fold_check import fold_check, mountain_limit_deg, valley_limit_deg
from fabrication.fold_io import folded_fold_angles_deg, mate_faces, read_fold
from pipeline.errors import InputError
from test_fabrication_fixtures import fold_dict, pattern


def _write(tmp_path, d) -> str:
    path = tmp_path / "cp.fold"
    path.write_text(json.dumps(d))
    return str(path)


def test_read_fold_round_trip(tmp_path):
    p = read_fold(_write(tmp_path, json.loads(fold_dict("ellipse"))))
    assert p.faces.shape[1] == 3 and p.edge_faces.shape == (len(p.edges), 2)
    assert set(np.unique(p.assignment)) == {"B", "M", "V"}
    assert np.all((p.edge_faces[:, 1] < 0) == (p.assignment == "B"))


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.pop("faces_vertices"), "faces_vertices"),
    (lambda d: d.__setitem__("frame_unit", "m"), "frame_unit"),
    (lambda d: d["faces_vertices"][0].reverse(), "clockwise"),
    (lambda d: d["faces_vertices"].__setitem__(0, d["faces_vertices"][0] + [0]), "triangles"),
    (lambda d: d["edges_assignment"].__setitem__(0, "C"), "edges_assignment"),
    (lambda d: d.__setitem__("edges_foldAngle", d["edges_foldAngle"][:-1]), "edges_foldAngle"),
    (lambda d: d["file_frames"][0].__setitem__("vertices_coords", d["file_frames"][0]["vertices_coords"][:-1]), "file_frames"),
    (lambda d: d.pop("orthosis:faces_overlap"), "orthosis:faces_overlap"),
    (lambda d: d["vertices_coords"].__setitem__(0, [float("nan"), 0.0]), "NaN"),
])
def test_malformed_fold_raises_input_error(tmp_path, mutate, message):
    d = json.loads(fold_dict("ellipse"))
    mutate(d)
    with pytest.raises(InputError, match=message):
        read_fold(_write(tmp_path, d))


def test_not_json_raises_input_error(tmp_path):
    path = tmp_path / "cp.fold"
    path.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        read_fold(path)


def test_fold_angles_of_a_circular_yoshimura_are_analytic():
    """Ring edges of a circular tube (apothem 40 mm, n = 5, rings 35 mm apart): each face
    leans out by atan((R_v - 40) / 35), R_v = 40 / cos(36°), so the valley angle is twice that."""
    p = pattern("circle")
    ring = (p.vertex_ring[p.edges[:, 0]] == p.vertex_ring[p.edges[:, 1]]) & (p.assignment != "B")
    expected = np.degrees(2 * np.arctan((40.0 / np.cos(np.pi / 5) - 40.0) / 35.0))   # 30.197°
    np.testing.assert_allclose(p.fold_angle_deg[ring], expected, atol=1e-6)
    assert np.all(p.assignment[ring] == "V")
    diag = ~ring & (p.assignment != "B")
    assert np.all(p.fold_angle_deg[diag] < 0) and np.all(p.assignment[diag] == "M")
    np.testing.assert_allclose(folded_fold_angles_deg(p), p.fold_angle_deg, atol=1e-6)


def test_overlap_faces_find_their_mates():
    p = pattern("ellipse")
    mate, corner = mate_faces(p)
    over = np.flatnonzero(p.face_overlap)
    assert np.all(mate[over] >= 0) and np.all(mate[~p.face_overlap] == -1)
    assert not np.any(p.face_overlap[mate[over]])
    for f in over:
        np.testing.assert_allclose(p.folded_mm[p.faces[f]], p.folded_mm[p.faces[mate[f]][corner[f]]], atol=1e-9)


def test_fold_check_limits_and_numbers_on_the_circle():
    p = pattern("circle")
    assert valley_limit_deg(3.0, 3.0) == pytest.approx(53.130102, abs=1e-6)      # 2 atan(1/2)
    assert mountain_limit_deg(3.0, 3.0, 2.2) == pytest.approx(np.degrees(2.2), abs=1e-9)
    res = fold_check(p, 3.0, 3.0, 2.2, "warn")
    psi = np.degrees(2 * np.arctan((40.0 / np.cos(np.pi / 5) - 40.0) / 35.0))
    assert res["ok"] and res["failing"] == 0
    assert res["max_valley_deg"] == pytest.approx(psi, abs=1e-3)
    row = next(r for r in res["creases_detail"] if r["assignment"] == "V")
    assert row["crease_width_needed_mm"] == pytest.approx(2 * 3.0 * np.tan(np.radians(psi) / 2), abs=1e-3)
    assert row["outer_fibre_strain"] == pytest.approx(-3.0 * np.radians(psi) / 3.0, abs=1e-4)
    m = next(r for r in res["creases_detail"] if r["assignment"] == "M")
    assert m["outer_fibre_strain"] == pytest.approx(np.radians(-m["required_deg"]), abs=1e-4)   # t |psi| / w, t = w


def test_fold_check_narrow_creases_error_or_warn(caplog):
    p = pattern("circle")
    with pytest.raises(InputError, match=r"panels collide.*crease_width_mm >= 1\.6"):
        fold_check(p, 1.0, 3.0, 2.2, "error")          # valley limit 2 atan(1/6) = 18.9° < 30.2°
    with caplog.at_level(logging.WARNING, logger="fabtest"):
        res = fold_check(p, 1.0, 3.0, 2.2, "warn", logger=logging.getLogger("fabtest"))
    assert not res["ok"] and res["failing"] > 0
    assert any("cannot fold" in r.message for r in caplog.records)
