"""Umeyama similarity: exact recovery, reflections, robustness, and the board fit's errors."""

import numpy as np
import pytest

from pipeline.errors import InputError
from reconstruction.board import chessboard_corners_in_world_mm
from reconstruction.board_alignment import fit_board_similarity
from reconstruction.similarity import Similarity, robust_umeyama, umeyama
from reconstruction_helpers import SPEC


def _random_similarity(seed: int) -> Similarity:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    return Similarity(float(rng.uniform(0.01, 100)), q, rng.normal(scale=50, size=3))


@pytest.mark.parametrize("seed", range(5))
def test_umeyama_recovers_exact_similarity(seed):
    sim = _random_similarity(seed)
    src = np.random.default_rng(seed + 10).normal(size=(20, 3))
    est = umeyama(src, sim.apply(src))
    assert est.scale == pytest.approx(sim.scale, rel=1e-10)
    np.testing.assert_allclose(est.rotation, sim.rotation, atol=1e-10)
    np.testing.assert_allclose(est.translation, sim.translation, atol=1e-8 * max(1, sim.scale))
    assert np.linalg.det(est.rotation) == pytest.approx(1.0)


def test_umeyama_planar_points_and_inverse():
    """Board corners are coplanar: still exact, and inverse() undoes apply()."""
    sim = _random_similarity(7)
    src = chessboard_corners_in_world_mm(SPEC)
    est = umeyama(src, sim.apply(src))
    np.testing.assert_allclose(est.matrix(), sim.matrix(), atol=1e-8)
    np.testing.assert_allclose(est.inverse().apply(est.apply(src)), src, atol=1e-9)


def test_umeyama_never_returns_a_reflection():
    src = np.random.default_rng(0).normal(size=(10, 3))
    mirrored = src * np.array([1, 1, -1])
    est = umeyama(src, mirrored)
    assert np.linalg.det(est.rotation) == pytest.approx(1.0)


def test_robust_umeyama_ignores_a_gross_outlier():
    sim = _random_similarity(3)
    src = np.random.default_rng(1).normal(size=(30, 3)) * 100
    dst = sim.apply(src)
    dst[4] += 500.0
    est, inliers = robust_umeyama(src, dst)
    assert not inliers[4] and inliers.sum() == 29
    assert est.scale == pytest.approx(sim.scale, rel=1e-9)


def test_board_fit_scale_and_errors():
    world = chessboard_corners_in_world_mm(SPEC)
    ids = np.arange(len(world))
    sfm_from_world = _random_similarity(11)
    sim, inliers, res = fit_board_similarity(ids, sfm_from_world.apply(world), SPEC, 2.0)
    assert sim.scale * sfm_from_world.scale == pytest.approx(1.0, rel=1e-9)
    assert res.max() < 1e-6 and inliers.all()
    # a board whose corners do not match the configured layout: large residual -> one-line error
    shuffled = np.random.default_rng(0).permutation(ids)
    with pytest.raises(InputError, match=r"^board: alignment residual .* expected <= 2 mm") as err:
        fit_board_similarity(shuffled, sfm_from_world.apply(world), SPEC, 2.0)
    assert "\n" not in str(err.value)
    with pytest.raises(InputError, match="only 3 board corners"):
        fit_board_similarity(ids[:3], sfm_from_world.apply(world[:3]), SPEC, 2.0)
