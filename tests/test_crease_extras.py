"""What the arc model leaves out, counted on the folded pose (fabrication/crease_extras.py).

Ground truth: closed forms of the misfit strain (a pure stretch, a pure shear: the golden ratio),
an SVD of random deformation gradients, and a Yoshimura tube's pattern (tests/fold_fixtures.py)
posed by motions of known misfit: one rigid motion for the whole sheet (none), the overlap column
lifted by one sheet thickness (the seam offset by exactly that), one face pulled off its neighbour.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from design.fold_file import read_fold
from fabrication.crease_extras import crease_line_misfit, misfit_strain
from fold_fixtures import yoshimura_fold


def test_misfit_strain_matches_the_closed_forms_and_an_svd():
    assert misfit_strain(0.0, 0.0, 3.0) == pytest.approx(0.0, abs=1e-15)
    assert misfit_strain(0.6, 0.0, 3.0) == pytest.approx(0.2, rel=1e-12)              # pure stretch d / w
    assert misfit_strain(0.0, 3.0, 3.0) == pytest.approx((1 + 5 ** 0.5) / 2 - 1, rel=1e-12)   # shear gamma = 1
    rng = np.random.default_rng(3)
    a, g, w = rng.uniform(0, 2, 200), rng.uniform(0, 4, 200), rng.uniform(1, 6, 200)
    ref = [np.linalg.svd(np.array([[1 + ai / wi, gi / wi], [0, 1]]), compute_uv=False)[0] - 1 for ai, gi, wi in
           zip(a, g, w)]
    assert misfit_strain(a, g, w) == pytest.approx(ref, rel=1e-12, abs=1e-12)


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_faces_that_share_their_crease_lines_have_no_misfit_and_a_lift_or_a_pull_is_measured(tmp_path):
    path = tmp_path / "tube.fold"
    path.write_text(json.dumps(yoshimura_fold()))
    pattern = read_fold(path)
    F = pattern.n_faces
    # one rigid motion for the whole flat sheet: every crease line is shared exactly
    Q = _rotation([1, 2, 3], 0.7)
    R, T = np.repeat(Q[None], F, 0), np.repeat(np.array([[5.0, -2.0, 7.0]]), F, 0)
    mf = crease_line_misfit(pattern, R, T)
    assert len(mf["edges"]) > 20 and mf["seam"].sum() >= 2
    assert np.abs(mf["total_mm"]).max() < 1e-9
    # the overlap column lifted by one sheet thickness along its normal: the seam is offset by it,
    # all of it shear (out of the sheet), none across; creases inside either layer stay exact
    lift_mm = 3.0
    mf = crease_line_misfit(pattern, R, T + Q[:, 2] * np.where(pattern.face_overlap, lift_mm, 0.0)[:, None])
    seam = mf["seam"]
    assert mf["total_mm"][seam] == pytest.approx(lift_mm, abs=1e-9)
    assert mf["shear_mm"][seam] == pytest.approx(lift_mm, abs=1e-9) and np.abs(mf["across_mm"][seam]).max() < 1e-9
    assert np.abs(mf["total_mm"][~seam]).max() < 1e-9
    # one face pulled 0.4 mm away from a neighbour, in the sheet and square to their crease
    k = int(np.flatnonzero(~seam)[0])
    e = int(mf["edges"][k])
    f, g = pattern.edge_faces[e]
    p0, p1 = pattern.flat_mm[pattern.edges[e]]
    n = np.array([-(p1 - p0)[1], (p1 - p0)[0]]) / np.linalg.norm(p1 - p0)
    n *= np.sign((pattern.flat_triangles()[g].mean(axis=0) - p0) @ n)
    T2 = T.copy()
    T2[g] += Q @ np.append(0.4 * n, 0.0)
    mf = crease_line_misfit(pattern, R, T2)
    assert mf["across_mm"][k] == pytest.approx(0.4, abs=1e-9) and mf["shear_mm"][k] == pytest.approx(0.0, abs=1e-9)
    assert misfit_strain(mf["across_mm"][k], mf["shear_mm"][k], 3.0) == pytest.approx(0.4 / 3.0, rel=1e-9)
