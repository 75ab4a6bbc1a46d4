"""Bad photo input: one-line InputError, non-zero exit, no partial outputs."""

import logging

import cv2
import numpy as np
import pytest

from orthosis.cli import main
from pipeline.errors import InputError
from reconstruction.options import InputOptions, ReconstructionOptions
from reconstruction.reconstruct import run_reconstruction
from reconstruction_helpers import SPEC, board_scene


@pytest.fixture(autouse=True)
def _restore_log_handlers():
    """orthosis.cli.main() points the orthosis logger at pytest's captured stderr; undo that."""
    logger = logging.getLogger("orthosis")
    saved = list(logger.handlers), logger.propagate
    yield
    logger.handlers[:] = saved[0]
    logger.propagate = saved[1]


def _run(photos, out, **opts):
    inputs = InputOptions.from_dict({"photos": str(photos)})
    return run_reconstruction(photos, out, inputs, SPEC, ReconstructionOptions.from_dict(opts))


def _assert_no_outputs(out):
    assert not out.exists()
    assert [p.name for p in out.parent.iterdir() if p.name.startswith(".")] == []


def _noise_images(folder, n, size=(320, 240), seed=0):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for k in range(n):
        img = cv2.GaussianBlur(rng.integers(0, 255, (size[1], size[0]), dtype=np.uint8), (3, 3), 0)
        cv2.imwrite(str(folder / f"noise_{k:02d}.png"), img)


def test_missing_folder(tmp_path):
    out = tmp_path / "res" / "reconstruction"
    with pytest.raises(InputError, match=r"^input.photos: .*missing: folder not found"):
        _run(tmp_path / "missing", out)
    _assert_no_outputs(out)


def test_empty_folder_via_cli_exits_2(tmp_path, capsys):
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "notes.txt").write_text("no photos here")
    out = tmp_path / "res" / "reconstruction"
    rc = main(["reconstruct", "--input", f'{{"photos": "{tmp_path / "photos"}"}}',
               "--board", '{"dictionary": "DICT_5X5_100", "squares_x": 7, "squares_y": 5, "square_mm": 40, '
                          '"marker_mm": 30}', "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err[-1].startswith("error: input.photos:") and "no photos found" in err[-1]
    _assert_no_outputs(out)


def test_corrupt_images_are_named_and_too_few_remain(tmp_path, caplog):
    photos = tmp_path / "photos"
    _noise_images(photos, 2)
    (photos / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    good = cv2.imencode(".jpg", np.full((200, 200, 3), 128, np.uint8))[1].tobytes()
    (photos / "truncated.jpg").write_bytes(good[: len(good) // 2])
    out = tmp_path / "res" / "reconstruction"
    with caplog.at_level(logging.WARNING, logger="orthosis"):
        with pytest.raises(InputError, match=r"only 2 readable photo\(s\) \(2 unreadable: broken.jpg, truncated.jpg\)"):
            _run(photos, out)
    warning = " ".join(r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
    assert "broken.jpg" in warning and "truncated.jpg" in warning
    _assert_no_outputs(out)


def test_too_few_registered_images(tmp_path):
    """Three photos of the bare board and five unrelated textures: the board is seen, but SfM cannot
    register most photos."""
    from reconstruction_helpers import look_at, render_board_view

    photos = tmp_path / "photos"
    _noise_images(photos, 5)
    for k, eye in enumerate([(0, -300, 500), (60, -280, 500), (-60, -280, 500)]):
        r, t = look_at(np.asarray(eye, float), np.zeros(3))
        grey = render_board_view(SPEC, r, t, 700.0, (640, 480))
        cv2.imwrite(str(photos / f"board_{k}.png"), cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))
    out = tmp_path / "res" / "reconstruction"
    with pytest.raises(InputError, match=r"only \d+ of 8 photos could be registered"):
        _run(photos, out, max_num_features=1024)
    _assert_no_outputs(out)


@pytest.fixture()
def fake_sfm(monkeypatch, tmp_path):
    """Replace SfM by a known model of rendered board views (a board that does not match SPEC)."""
    from reconstruction import sfm
    from reconstruction.board import BoardSpec

    def install(render_spec):
        rec, image_dir, _ = board_scene(tmp_path / "scene", render_spec=render_spec)

        def run_sfm(image_dir_, images, work_dir, options, board_poses=None):
            assert sorted(im.name for im in images) == sorted(rec.image(i).name for i in rec.reg_image_ids())
            return sfm.SfmResult(rec, len(images), rec.num_reg_images(), 0, 0.0, {"matcher": "fake"})

        monkeypatch.setattr(sfm, "run_sfm", run_sfm)
        return image_dir

    install.BoardSpec = BoardSpec
    return install


def test_fewer_than_three_images_see_the_board(fake_sfm, tmp_path):
    photos = fake_sfm(fake_sfm.BoardSpec("DICT_4X4_50", 7, 5, 40.0, 30.0))   # a different dictionary
    out = tmp_path / "res" / "reconstruction"
    with pytest.raises(InputError, match=r"^board: only 0 of 8 (registered )?photos show the board; expected at least"):
        _run(photos, out)
    _assert_no_outputs(out)


def test_board_of_another_size(fake_sfm, tmp_path):
    photos = fake_sfm(fake_sfm.BoardSpec("DICT_5X5_100", 9, 6, 40.0, 30.0))  # same markers, other layout
    out = tmp_path / "res" / "reconstruction"
    with pytest.raises(InputError, match=r"^board: .*DICT_5X5_100 7x5"):
        _run(photos, out)
    _assert_no_outputs(out)


def test_cuda_dense_requested_without_cuda(fake_sfm, tmp_path):
    import pycolmap

    if pycolmap.has_cuda:
        pytest.skip("pycolmap has CUDA here")
    photos = fake_sfm(SPEC)
    out = tmp_path / "res" / "reconstruction"
    with pytest.raises(InputError, match=r"^reconstruction.dense: 'cuda' needs pycolmap built with CUDA"):
        _run(photos, out, dense="cuda")
    _assert_no_outputs(out)


@pytest.mark.parametrize("bad, match", [
    ({"matcher": "vocab"}, "reconstruction.matcher: 'vocab' is not accepted"),
    ({"max_board_residual_mm": 0}, "reconstruction.max_board_residual_mm"),
    ({"min_board_images": 2}, "reconstruction.min_board_images"),
    ({"threads": 2}, "reconstruction.threads: unknown key"),
])
def test_reconstruction_option_errors(bad, match):
    with pytest.raises(InputError, match=match):
        ReconstructionOptions.from_dict(bad)


def test_input_needs_exactly_one_source():
    with pytest.raises(InputError, match="exactly one of input.photos and input.scan"):
        InputOptions.from_dict({"photos": "a", "scan": "b.ply"})
