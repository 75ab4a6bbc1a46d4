"""Board alignment on rendered views with known cameras, and board-guided image pairs."""

import numpy as np
import pytest

from pipeline.errors import InputError
from reconstruction.board import BoardSpec
from reconstruction.board_alignment import align_to_board, transform_model
from reconstruction.board_pairs import board_guided_pairs
from reconstruction_helpers import SPEC, board_scene, ring_cameras


@pytest.mark.parametrize("spec", [SPEC, BoardSpec("DICT_6X6_250", 9, 6, 30.0, 22.0),
                                  BoardSpec("DICT_APRILTAG_36h11", 6, 8, 35.0, 25.0)])
def test_alignment_recovers_the_world_frame(tmp_path, spec):
    rec, image_dir, sfm_from_world = board_scene(tmp_path, spec=spec)
    result = align_to_board(rec, image_dir, spec, max_residual_mm=2.0, min_board_images=3)
    world_from_sfm = result.world_from_sfm
    assert world_from_sfm.scale * sfm_from_world.scale == pytest.approx(1.0, abs=1e-3)   # scale error < 0.1 %
    truth = sfm_from_world.inverse()
    np.testing.assert_allclose(world_from_sfm.rotation, truth.rotation, atol=2e-3)
    np.testing.assert_allclose(world_from_sfm.translation, truth.translation, atol=0.5)
    assert result.residual_rms_mm < 0.3 and result.n_images == 8 and result.n_corners >= 6
    # the model moves into the world frame: camera centres match the rendered ones
    transform_model(rec, world_from_sfm)
    for image_id, (r, t) in zip(sorted(rec.reg_image_ids()), ring_cameras(8)):
        np.testing.assert_allclose(rec.image(image_id).projection_center(), -r.T @ t, atol=0.5)


def test_alignment_with_the_wrong_dictionary_is_one_line(tmp_path):
    rec, image_dir, _ = board_scene(tmp_path, render_spec=BoardSpec("DICT_4X4_50", 7, 5, 40.0, 30.0))
    with pytest.raises(InputError, match=r"^board: only 0 of 8 registered photos show the board") as err:
        align_to_board(rec, image_dir, SPEC, 2.0, 3)
    assert "\n" not in str(err.value) and "DICT_5X5_100 7x5" in str(err.value)


def test_board_guided_pairs_are_nearest_views_and_connected():
    n = 24
    names = [f"img_{k:02d}.jpg" for k in range(n)]
    poses = {}
    for k, (r, t) in enumerate(ring_cameras(n)):
        poses[names[k]] = (-r.T @ t, r[2])
    pairs = board_guided_pairs(names, poses, neighbours=4)
    assert pairs is not None and len(pairs) < n * 4
    index = {nm: k for k, nm in enumerate(names)}
    gaps = [min(abs(index[a] - index[b]), n - abs(index[a] - index[b])) for a, b in pairs]
    assert max(gaps) <= 3                         # ring neighbours only
    # an image without a board pose is matched with everything
    del poses[names[5]]
    pairs = board_guided_pairs(names, poses, neighbours=4)
    assert sum(names[5] in p for p in pairs) == n - 1


def test_matcher_choice_and_sequential_pairs():
    from reconstruction.sfm import choose_pairs, image_pairs

    names = [f"p{k:02d}.jpg" for k in range(30)]
    poses = {nm: (-r.T @ t, r[2]) for nm, (r, t) in zip(names, ring_cameras(30))}
    matcher, pairs = choose_pairs(names, "auto", poses)
    assert matcher == "board" and len(pairs) < 30 * 29 / 2 / 2
    assert choose_pairs(names, "auto", {})[0] == "exhaustive"              # no board poses
    assert choose_pairs(names[:10], "auto", poses)[0] == "exhaustive"      # small set: all pairs are cheap
    assert choose_pairs(names * 3, "auto", {})[0] == "sequential"          # > 60 photos without poses
    assert len(image_pairs(names, "exhaustive")) == 435
    seq = image_pairs(names, "sequential")
    assert ("p00.jpg", "p29.jpg") in seq and ("p00.jpg", "p10.jpg") in seq  # wraps around; overlap 10
    assert ("p00.jpg", "p16.jpg") in seq and ("p00.jpg", "p11.jpg") not in seq
